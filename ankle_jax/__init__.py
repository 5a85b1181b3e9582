"""ankle-jax: a JAX design-space explorer for the actuators of active ankle prostheses.

Physics: T. Verstraten et al., "On the electrical energy consumption of active ankle
prostheses with series and parallel elastic elements" (equation numbers in the docstrings are
the paper's). Importing the package changes no global state: the float64 paths (``evaluate``,
re-scoring, refinement's exact check, Table II) run in a thread-local float64 context of their
own, and the sweep kernels compute in float32.

The public API, one name per line; the modules behind it are importable too
(``ankle_jax.physics.model``, ``ankle_jax.engine.grid``, ``ankle_jax.engine.pareto``, ``ankle_jax.present.plots``, ...).
"""

from ankle_jax import quantities as quantities
from ankle_jax._cache import enable_compilation_cache as enable_compilation_cache
from ankle_jax._precision import float64 as float64
from ankle_jax._version import __version__ as __version__
from ankle_jax.physics.catalog import Catalog as Catalog
from ankle_jax.physics.catalog import load_catalog as load_catalog
from ankle_jax.store.cube import Cube as Cube
from ankle_jax.engine.drive_sweep import DriveSweep as DriveSweep
from ankle_jax.store.dataset import open_dataset as open_dataset
from ankle_jax.store.cube import open as open_cube
from ankle_jax.errors import DifferentSweepError as DifferentSweepError
from ankle_jax.errors import InputError as InputError
from ankle_jax.errors import StorageError as StorageError
from ankle_jax.errors import InputWarning as InputWarning
from ankle_jax.physics.gait import Gait as Gait
from ankle_jax.physics.gait import load as load_gait
from ankle_jax.physics.gaitset import GaitSet as GaitSet
from ankle_jax.physics.gaitset import SetMetrics as SetMetrics
from ankle_jax.physics.gaitset import evaluate_set as evaluate_set
from ankle_jax.physics.gaitset import load as load_gait_set
from ankle_jax.physics.trials import C3DTrial as C3DTrial
from ankle_jax.physics.trials import Strides as Strides
from ankle_jax.physics.trials import Trial as Trial
from ankle_jax.physics.trials import evaluate_strides as evaluate_strides
from ankle_jax.physics.trials import import_trials as import_trials
from ankle_jax.physics.trials import load_strides as load_strides
from ankle_jax.space import GridSpec as GridSpec
from ankle_jax.space import SweepSpec as SweepSpec
from ankle_jax.physics.model import Design as Design
from ankle_jax.physics.model import Metrics as Metrics
from ankle_jax.physics.model import ModelOptions as ModelOptions
from ankle_jax.physics.model import DriveMetrics as DriveMetrics
from ankle_jax.physics.model import evaluate as evaluate
from ankle_jax.physics.model import evaluate_drive as evaluate_drive
from ankle_jax.physics.model import evaluate_many as evaluate_many
from ankle_jax.physics.model import timeseries as timeseries
from ankle_jax.physics.mgdb import MgdbCatalog as MgdbCatalog
from ankle_jax.physics.mgdb import load as load_mgdb
from ankle_jax.physics.motor import Gearing as Gearing
from ankle_jax.physics.motor import Motor as Motor
from ankle_jax.engine.pareto import Front as Front
from ankle_jax.engine.refinement import Bounds as Bounds
from ankle_jax.engine.refinement import Objective as Objective
from ankle_jax.engine.refinement import RefineOptions as RefineOptions
from ankle_jax.engine.refinement import RefineResult as RefineResult
from ankle_jax.engine.refinement import refine as refine
from ankle_jax.engine.reproduce import reproduce as reproduce_table2
from ankle_jax.workflows import Answer as Answer
from ankle_jax.workflows import BestDesigns as BestDesigns
from ankle_jax.workflows import Interrupted as Interrupted
from ankle_jax.workflows import ParetoFront as ParetoFront
from ankle_jax.workflows import RefinedCube as RefinedCube
from ankle_jax.workflows import SetSweepResult as SetSweepResult
from ankle_jax.workflows import SweepResult as SweepResult
from ankle_jax.workflows import DriveBest as DriveBest
from ankle_jax.workflows import SetAnswers as SetAnswers
from ankle_jax.workflows import feasibility_slice as feasibility_slice
from ankle_jax.workflows import recommend as recommend
from ankle_jax.workflows import best as best
from ankle_jax.workflows import pareto as pareto
from ankle_jax.workflows import refine as refine_cube
from ankle_jax.workflows import sweep as sweep

__all__ = [
    "Answer",
    "BestDesigns",
    "Bounds",
    "C3DTrial",
    "Catalog",
    "Cube",
    "Design",
    "DifferentSweepError",
    "DriveMetrics",
    "DriveSweep",
    "Front",
    "Gait",
    "GaitSet",
    "Gearing",
    "GridSpec",
    "InputError",
    "StorageError",
    "Strides",
    "Trial",
    "InputWarning",
    "Interrupted",
    "Metrics",
    "MgdbCatalog",
    "ModelOptions",
    "Motor",
    "Objective",
    "ParetoFront",
    "RefineOptions",
    "RefineResult",
    "RefinedCube",
    "SetMetrics",
    "ReportFiles",
    "SetSweepResult",
    "SweepResult",
    "SweepSpec",
    "DriveBest",
    "SetAnswers",
    "best",
    "enable_compilation_cache",
    "evaluate",
    "evaluate_drive",
    "evaluate_many",
    "evaluate_set",
    "evaluate_strides",
    "explore",
    "ExplorePage",
    "feasibility_slice",
    "float64",
    "import_trials",
    "load_catalog",
    "load_gait",
    "load_gait_set",
    "load_mgdb",
    "load_strides",
    "open_cube",
    "recommend",
    "pareto",
    "quantities",
    "refine",
    "refine_cube",
    "report",
    "reproduce_table2",
    "sweep",
    "timeseries",
]


_LAZY = {"report": "report", "ReportFiles": "ReportFiles"}  # report_html pulls in matplotlib (~0.5 s)
_LAZY_EXPLORE = {"explore": "explore", "ExplorePage": "ExplorePage"}  # present.explore pulls in Bokeh when used


def __getattr__(name: str):
    """``report`` and ``ReportFiles`` import ``ankle_jax.present.report_html`` (and matplotlib) on first
    use; ``explore`` and ``ExplorePage`` import ``ankle_jax.present.explore``."""
    if name in _LAZY or name in _LAZY_EXPLORE:
        if name in _LAZY:
            from ankle_jax.present import report_html as mod
        else:
            from ankle_jax.present import explore as mod

        value = getattr(mod, {**_LAZY, **_LAZY_EXPLORE}[name])
        globals()[name] = value
        return value
    raise AttributeError(f"module 'ankle_jax' has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(_LAZY) | set(_LAZY_EXPLORE))

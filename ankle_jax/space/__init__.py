"""The design space: what a sweep covers, validated at the boundary (TOML, CLI, Python).

Lowest of the sweep layers (physics → space → engine → store → workflows → presentation → CLI):
it names the axes, motors, conditions, model options and reduction of a sweep and checks them,
one line per bad field; it computes nothing.
"""

from ankle_jax.space._drives import DRIVE_OBJECTIVES as DRIVE_OBJECTIVES
from ankle_jax.space._drives import DriveSpec as DriveSpec
from ankle_jax.space._drives import select_pairs as select_pairs
from ankle_jax.space._drives import spring_configs as spring_configs
from ankle_jax.space._space import KINDS as KINDS
from ankle_jax.space._space import Conditions as Conditions
from ankle_jax.space._space import SweepSpec as SweepSpec
from ankle_jax.space._spec import DAY_MASS_OBJECTIVES as DAY_MASS_OBJECTIVES
from ankle_jax.space._spec import DEFAULT_CHUNK_CELLS as DEFAULT_CHUNK_CELLS
from ankle_jax.space._spec import DEFAULT_GRIDS as DEFAULT_GRIDS
from ankle_jax.space._spec import DEFAULT_SAMPLES as DEFAULT_SAMPLES
from ankle_jax.space._spec import MAX_AXIS_VALUES as MAX_AXIS_VALUES
from ankle_jax.space._spec import MAX_CHUNK_CELLS as MAX_CHUNK_CELLS
from ankle_jax.space._spec import PEAK_OBJECTIVES as PEAK_OBJECTIVES
from ankle_jax.space._spec import SPRING_AXES as SPRING_AXES
from ankle_jax.space._spec import GridSpec as GridSpec
from ankle_jax.space._spec import check_thermal as check_thermal
from ankle_jax.space._spec import parse_axis as parse_axis
from ankle_jax.space._spec import parse_spec_gait as parse_spec_gait
from ankle_jax.space._spec import parse_spec_model as parse_spec_model

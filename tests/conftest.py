"""Shared fixtures for every layer's tests (one conftest).

Strict dtype and rank promotion make silent broadcasting bugs fail loudly. JAX stays in its
default precision: tests of the public API run as a user's code does; tests that do their own
float64 array math (physics and kernel oracles) ask for the ``x64`` fixture.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import tempfile
import uuid

import jax
import pytest
from click.testing import CliRunner

import ankle_jax as aj

# One compilation cache for the whole run, never the user's: the workers (xdist's children inherit
# this environment) and every command they start compile each kernel once between them.
_RUN_CACHE = "ANKLE_JAX_TEST_RUN_CACHE"
if "ANKLE_JAX_CACHE_DIR" not in os.environ:
    os.environ["ANKLE_JAX_CACHE_DIR"] = os.environ[_RUN_CACHE] = tempfile.mkdtemp(prefix="ankle-jax-tests-")
aj.enable_compilation_cache()

jax.config.update("jax_numpy_dtype_promotion", "strict")
jax.config.update("jax_numpy_rank_promotion", "raise")


def pytest_unconfigure(config):
    """The run's compilation cache goes with the run (in the process that made it, after its workers)."""
    if not hasattr(config, "workerinput") and os.environ.get(_RUN_CACHE) == os.environ.get("ANKLE_JAX_CACHE_DIR"):
        shutil.rmtree(os.environ.pop(_RUN_CACHE), ignore_errors=True)

#: The small PEA grid most cube-reading tests use (2 motors × 24 n × 16 k_p × 4 θ_eq).
PEA_AXES = {"n": {"logspace": [50, 800, 24]}, "k_p": {"linspace": [0, 1500, 16]}, "theta_eq_deg": [-5, -1, 0, 5]}
#: A grid where every design over-speeds the motor: no feasible cell.
INFEASIBLE_AXES = {"n": [780, 800], "k_p": [0, 100], "theta_eq_deg": [0]}


@pytest.fixture
def x64():
    """Float64 for the test's own JAX array math (the library's API needs no such context)."""
    with aj.float64():
        yield


@pytest.fixture(scope="session")
def gait():
    return aj.load_gait()


@pytest.fixture(scope="session")
def g400():
    return aj.load_gait(samples=400)


@pytest.fixture(scope="session")
def catalog():
    return aj.load_catalog()


class CliResult:
    """What a command did: exit code, stdout+stderr, and the one-line error check."""

    def __init__(self, result):
        self.exit_code = result.exit_code
        self.output = result.output
        self.exception = result.exception

    @property
    def lines(self) -> list[str]:
        return [ln for ln in self.output.splitlines() if ln.strip()]

    def one_line_error(self, *words) -> bool:
        """Exit 2 with exactly one line 'error: …' holding every word, and no traceback."""
        return (self.exit_code == 2 and len(self.lines) == 1 and self.lines[0].startswith("error: ")
                and "Traceback" not in self.output and all(w in self.output for w in words))


@pytest.fixture(scope="session")
def run_cli():
    """run_cli(*args) -> CliResult: the ``ankle-jax`` command in process (arguments str()-ed)."""
    from ankle_jax.cli import main

    def run(*args) -> CliResult:
        return CliResult(CliRunner().invoke(main, [str(a) for a in args]))

    return run


def _sweep_to(path, topology, axes, motors, samples=200, **extra):
    spec = aj.GridSpec.from_dict({"topology": topology, "motors": list(motors), "axes": axes,
                                  "gait": {"samples": samples}, **extra})
    aj.sweep(spec, path)
    return path


@pytest.fixture(scope="session")
def make_cube(tmp_path_factory):
    """make_cube(topology="pea", axes=PEA_AXES, motors=("RE40", "RE50"), **spec) -> path of a finished cube.

    Cubes are built once per session per arguments, through the public API; a test that
    changes a cube copies it first (``copy_cube``).
    """
    cache = {}

    def make(topology="pea", axes=None, motors=("RE40", "RE50"), **extra):
        axes = PEA_AXES if axes is None else axes
        key = hashlib.sha256(repr((topology, axes, motors, sorted(extra.items()))).encode()).hexdigest()[:12]
        if key not in cache:
            path = tmp_path_factory.mktemp("cubes") / f"{topology}_{key}.h5"
            cache[key] = _sweep_to(path, topology, axes, motors, **extra)
        return cache[key]

    return make


@pytest.fixture
def copy_cube(tmp_path):
    """copy_cube(path) -> a private copy of a cube in the test's tmp_path."""
    def copy(path):
        out = tmp_path / f"copy_{path.name}"
        out.write_bytes(path.read_bytes())
        return out
    return copy


@pytest.fixture(scope="session")
def pea_cube(make_cube):
    return make_cube()


@pytest.fixture(scope="session")
def infeasible_cube(make_cube):
    return make_cube("pea", INFEASIBLE_AXES, ("RE40",))


#: A day of two conditions, and catalog drives over it keeping each (drive, stage ratio)'s (energy, mass) front
#: (the three-motor catalog of ``catalogs.py``), swept at a set-level mass: a few dozen feasible points.
DAY_SET = ('[[condition]]\nname = "nat"\ngait = "bovi2011/level_natural"\nweight = 1000\nsamples = 100\n'
           '[[condition]]\nname = "medium"\ngait = "bovi2011/level_medium"\nweight = 100\nsamples = 100\n')
DAY_DRIVES = """catalog = "{cat}"
[conditions]
gait_set = "day.toml"
mass = 70
[reduce]
keep = ["front", "E_elec_J", "actuator_mass_kg"]
front_size = 12
[axes]
stage_ratio = [1.0, 1.6, 2.5, 4.0, 6.0]
k_s = [200.0, 350.0, 600.0, 1000.0, "inf"]
k_p = [0.0, 60.0, 120.0, 200.0, 300.0]
theta_eq_deg = [-3.0, 0.0, 3.0]
[model]
driver_current = 60.0
u_max = {u_max}
"""


@pytest.fixture(scope="session")
def day_drives(tmp_path_factory, run_cli):
    """{"ok": a drive file over a 2-condition day with fronts, "none": the same swept at a 3 V supply
    (nothing feasible)}, written by ``ankle-jax drives`` once per session."""
    from catalogs import COMPAT3, GEARS3, MOTORS3, folder

    tmp = tmp_path_factory.mktemp("daydrives")
    (tmp / "cat").mkdir()
    folder(tmp / "cat", MOTORS3, GEARS3, COMPAT3)
    (tmp / "day.toml").write_text(DAY_SET)
    out = {}
    for key, u_max in (("ok", 120.0), ("none", 3.0)):
        spec = tmp / f"{key}.toml"
        spec.write_text(DAY_DRIVES.format(cat=tmp / "cat", u_max=u_max))
        out[key] = tmp / f"{key}.h5"
        r = run_cli("drives", spec, "-o", out[key], "--quiet")
        assert r.exit_code == 0, r.output  # nothing feasible is a result: the file is written, the sweep says so
        assert out[key].exists()
    return out


@pytest.fixture
def small_disk(tmp_path):
    """A freshly mounted 8 MiB tmpfs, to fill up (root only; skipped where mounting is not permitted)."""
    mnt = tmp_path / f"disk-{uuid.uuid4().hex[:6]}"
    mnt.mkdir()
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=8m", "tmpfs", str(mnt)], capture_output=True, text=True)
    if r.returncode != 0:
        pytest.skip(f"cannot mount a small tmpfs to fill it (needs root): {r.stderr.strip() or r.returncode}")
    try:
        yield mnt
    finally:
        subprocess.run(["umount", str(mnt)], check=False)

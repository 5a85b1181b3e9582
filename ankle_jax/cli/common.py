"""Options shared by several subcommands (gait, motor catalog, model), defined once."""

from __future__ import annotations

import json
import math
import os
import tempfile
from pathlib import Path

import click

from ankle_jax import gait as gait_mod
from ankle_jax import model, motor as motor_mod
from ankle_jax.errors import InputError


def design_options(f):
    """--topology, --n, --ks, --kp, --theta-eq, --motor: one design in catalog units."""
    opts = [
        click.option("--topology", type=click.Choice(model.TOPOLOGIES), default="sea", show_default=True),
        click.option("--n", "n", type=float, required=True, help="Gear ratio."),
        click.option("--ks", type=float, default=math.inf, show_default=True,
                     help="Series stiffness, N·m/rad (inf = rigid)."),
        click.option("--kp", type=float, default=0.0, show_default=True, help="Parallel stiffness, N·m/rad."),
        click.option("--theta-eq", type=float, default=0.0, show_default=True,
                     help="Parallel spring equilibrium angle, deg."),
        click.option("--motor", "motor_name", default="RE40", show_default=True, help="Motor name from the catalog."),
    ]
    for o in reversed(opts):
        f = o(f)
    return f


def check_design(topology, n, ks, kp, theta_eq):
    """Boundary checks for one design, in catalog units; the message names the option."""
    if not (math.isfinite(n) and n > 0):
        raise InputError(f"--n: gear ratio must be a finite number > 0, got {n}")
    if math.isnan(ks) or ks <= 0:
        raise InputError(f"--ks: series stiffness must be > 0 N·m/rad (inf for rigid), got {ks}")
    if not (math.isfinite(kp) and kp >= 0):
        raise InputError(f"--kp: parallel stiffness must be a finite number >= 0, got {kp}")
    if not math.isfinite(theta_eq):
        raise InputError(f"--theta-eq: must be a finite angle in degrees, got {theta_eq}")
    free = model.FREE[topology]
    if "compliance" not in free and math.isfinite(ks):
        raise InputError(f"--ks: topology {topology} has no series spring (leave --ks at inf)")
    if "k_p" not in free and kp != 0:
        raise InputError(f"--kp: topology {topology} has no parallel spring (leave --kp at 0)")


def gait_options(f):
    """--gait, --mass, --stride-time, --harmonics, --samples."""
    opts = [
        click.option("--gait", "gait_src", default=gait_mod.DEFAULT_GAIT, show_default=True,
                     help="Built-in dataset (winter1991, winter2009) or a gait CSV (see README)."),
        click.option("--mass", type=float, default=gait_mod.DEFAULT_MASS, show_default=True, help="Body mass, kg."),
        click.option("--stride-time", type=float, default=None,
                     help="Stride time, s (needed for percent_gait files; built-ins know theirs)."),
        click.option("--harmonics", type=int, default=gait_mod.DEFAULT_HARMONICS, show_default=True,
                     help="Fourier harmonics of the smooth stride (the smoothing)."),
        click.option("--samples", type=int, default=gait_mod.DEFAULT_SAMPLES, show_default=True,
                     help="Time samples per stride."),
    ]
    for o in reversed(opts):
        f = o(f)
    return f


def load_gait(gait_src, mass, stride_time, harmonics, samples):
    return gait_mod.load(gait_src, mass=mass, stride_time=stride_time, harmonics=harmonics, samples=samples)


def model_options(f):
    """--u-max, --smoothing, --parallel, --switch-width, --motors-file."""
    opts = [
        click.option("--u-max", type=float, default=48.0, show_default=True, help="Supply voltage limit, V (eq. 11)."),
        click.option("--smoothing", type=float, default=0.01, show_default=True,
                     help="Unidirectional spring smoothing s, rad (eq. 3 corrected)."),
        click.option("--parallel", type=click.Choice(["unidirectional", "bidirectional"]), default="unidirectional",
                     show_default=True, help="Parallel spring kind."),
        click.option("--switch-width", type=float, default=0.0, show_default=True,
                     help="Smooth gearbox efficiency switch width, W (0 = hard switch, eq. 5)."),
        click.option("--motors-file", "motors_files", multiple=True, type=click.Path(),
                     help="Extra motor catalog TOML (repeatable); same fields as data/motors.toml."),
    ]
    for o in reversed(opts):
        f = o(f)
    return f


def make_options(u_max, smoothing, parallel, switch_width) -> model.ModelOptions:
    for name, v, ok in (("u-max", u_max, u_max > 0), ("smoothing", smoothing, smoothing > 0),
                        ("switch-width", switch_width, switch_width >= 0)):
        if not (math.isfinite(v) and ok):
            raise InputError(f"{name}: out of range: {v}")
    return model.ModelOptions(u_max=u_max, smoothing=smoothing, parallel=parallel, switch_width=switch_width)


def load_catalog(motors_files) -> motor_mod.Catalog:
    return motor_mod.load_catalog(*motors_files)


def write_json(path: str | os.PathLike, payload) -> None:
    """Write JSON atomically (temp file + rename), so a failure never leaves a half file."""
    path = Path(path)
    if path.is_dir():
        raise InputError(f"--json: {path} is a directory")
    try:
        fd, tmp = tempfile.mkstemp(dir=path.parent if str(path.parent) else ".", prefix=f".{path.name}.")
    except OSError as e:
        raise InputError(f"--json: cannot write to {path.parent}: {e.strerror}") from None
    with os.fdopen(fd, "w") as f:
        json.dump(payload, f, indent=2, allow_nan=True)
        f.write("\n")
    os.replace(tmp, path)


def jsonable(x):
    """Floats for JSON: inf/nan become null, bools stay bools."""
    if isinstance(x, bool):
        return x
    x = float(x)
    return x if math.isfinite(x) else None

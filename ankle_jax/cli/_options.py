"""Options shared by several commands (design, gait, model), the flag names of library fields,
and the helpers every command uses to write JSON and show progress."""

from __future__ import annotations

import contextlib
import functools
import json
import math
import os
import sys
import tempfile
import time
from pathlib import Path

import click

from ankle_jax._json import json_number
from ankle_jax.physics import gait as gait_mod
from ankle_jax.physics import gaitset as gaitset_mod
from ankle_jax.physics import model
from ankle_jax.errors import InputError
from ankle_jax.workflows import drive_flags

#: a number for a command's JSON output (inf and nan as null)
jsonable = json_number

#: Library field -> flag, for the option groups below (a command adds its own).
GAIT_FLAGS = {"gait": "--gait", "gait.mass": "--mass", "gait.stride_time": "--stride-time",
              "gait.harmonics": "--harmonics", "gait.samples": "--samples"}
MODEL_FLAGS = {"model.u_max": "--u-max", "model.smoothing": "--smoothing", "model.parallel": "--parallel",
               "model.switch_width": "--switch-width", "motor catalog": "--motors-file"}
DESIGN_FLAGS = {"motor": "--motor"}


def flags(mapping: dict):
    """Decorator: an ``InputError`` on a library field of ``mapping`` is re-raised naming the flag."""
    def deco(f):
        @functools.wraps(f)
        def wrapper(*args, **kwargs):
            try:
                return f(*args, **kwargs)
            except InputError as e:
                flag = mapping.get(e.field) or mapping.get(e.field.split("[")[0])
                if flag is None:
                    raise
                raise InputError(flag, e.message) from None
        return wrapper
    return deco


def _stack(opts):
    def deco(f):
        for o in reversed(opts):
            f = o(f)
        return f
    return deco


design_options = _stack([
    click.option("--topology", type=click.Choice(model.TOPOLOGIES), default="sea", show_default=True),
    click.option("--n", "n", type=float, default=None,
                 help="Gear ratio (required, except for a catalog drive: n = gearbox ratio × --stage-ratio)."),
    click.option("--ks", type=float, default=math.inf, show_default=True, help="Series stiffness, N·m/rad (inf = rigid)."),
    click.option("--kp", type=float, default=0.0, show_default=True, help="Parallel stiffness, N·m/rad."),
    click.option("--theta-eq", type=float, default=0.0, show_default=True, help="Parallel spring equilibrium angle, deg."),
    click.option("--motor", "motor_name", default="RE40", show_default=True, help="Motor name from the catalog."),
])
gait_options = _stack([
    click.option("--gait", "gait_src", default=gait_mod.DEFAULT_GAIT, show_default=True,
                 help="Built-in dataset (winter1991, winter2009, bovi2011/level_natural, ..., bovi2011/step_descent) "
                      "or a gait CSV (see the docs)."),
    click.option("--mass", type=float, default=gait_mod.DEFAULT_MASS, show_default=True, help="Body mass, kg."),
    click.option("--stride-time", type=float, default=None,
                 help="Stride time, s (needed for percent_gait files; built-ins know theirs)."),
    click.option("--harmonics", type=int, default=gait_mod.DEFAULT_HARMONICS, show_default=True,
                 help="Fourier harmonics of the smooth stride (the smoothing)."),
    click.option("--samples", type=int, default=gait_mod.DEFAULT_SAMPLES, show_default=True,
                 help="Time samples per stride."),
    click.option("--force", "force_gait", is_flag=True,
                 help="Accept a gait file outside the plausible ranges of a human stride (see the docs, gait data)."),
])
model_options = _stack([
    click.option("--u-max", type=float, default=48.0, show_default=True, help="Supply voltage limit, V (eq. 11)."),
    click.option("--smoothing", type=float, default=0.01, show_default=True,
                 help="Unidirectional spring smoothing s, rad (eq. 3 corrected)."),
    click.option("--parallel", type=click.Choice(["unidirectional", "bidirectional"]), default="unidirectional",
                 show_default=True, help="Parallel spring kind."),
    click.option("--switch-width", type=float, default=0.0, show_default=True,
                 help="Smooth gearbox efficiency switch width, W (0 = hard switch, eq. 5)."),
    click.option("--motors-file", "motors_files", multiple=True, type=click.Path(),
                 help="Extra motor catalog TOML (repeatable); same fields as data/motors.toml."),
])

#: Catalog drives (``--catalog mgdb|DIR``): the gearbox, final stage and the drive's limits.
DRIVE_FLAGS = {"catalog": "--catalog", "gearbox": "--gearbox", "stage_efficiency": "--stage-efficiency",
               "model.driver_current": "--driver-current", "model.gearbox_efficiency": "--gearbox-efficiency",
               "model.thermal_limit": "--thermal-limit", "model.ambient_C": "--ambient",
               "model.max_winding_C": "--max-winding"}
drive_options = _stack([
    click.option("--catalog", "catalog_src", default=None,
                 help="'mgdb' (the shipped Motor-Gearbox Database), a folder of MGDB-format CSV files, or a motor "
                      "TOML file (as --motors-file). With mgdb or a folder, --motor is a catalog key."),
    click.option("--gearbox", "gearbox_key", default=None,
                 help="Gearbox key of an MGDB catalog, compatible with --motor (none: direct drive)."),
    click.option("--stage-ratio", type=float, default=1.0, show_default=True,
                 help="Final stage ratio r_s between gearbox and joint (belt, screw, linkage); n = r_g·r_s."),
    click.option("--stage-efficiency", type=float, default=1.0, show_default=True,
                 help="Final stage efficiency η_s (eq. 5 with η = η_g·η_s)."),
    click.option("--driver-current", type=float, default=math.inf, show_default=True,
                 help="Motor driver current limit, A (peak current ≤ min(this, max_int_torque/k_t))."),
    click.option("--gearbox-efficiency", type=click.Choice(["switch", "constant"]), default="switch",
                 show_default=True, help="switch: eq. (5); constant: divide by η in both directions (peer models)."),
    click.option("--thermal-limit", is_flag=True,
                 help="The winding temperature ≤ --max-winding replaces the RMS-current limit in 'feasible'."),
    click.option("--ambient", "ambient_C", type=float, default=25.0, show_default=True, help="Ambient temperature, °C."),
    click.option("--max-winding", "max_winding_C", type=float, default=125.0, show_default=True,
                 help="Maximum winding temperature, °C."),
])


#: ``--scheduler`` and ``--cluster``: who computes a sweep's chunks (this process stays the only writer).
dask_options = _stack([
    click.option("--scheduler", metavar="tcp://HOST:PORT",
                 help="Run the chunks on an existing Dask scheduler (this process stays the only writer)."),
    click.option("--cluster", metavar="local:N", help="Run the chunks on a Dask LocalCluster of N worker processes."),
])
#: the library's names of the Dask settings -> the flags
DASK_FLAGS = {"cluster": "--cluster", "scheduler": "--scheduler", "scheduler/cluster": "--scheduler/--cluster"}


def chunk_source(scheduler, cluster):
    """In process (a null context giving None) or a Dask chunk source with its client and cluster,
    started when entered and closed after (the flags are checked now, before any work)."""
    if not (scheduler or cluster):
        return contextlib.nullcontext()
    from ankle_jax.workflows import dask_sweep

    dask_sweep.check_source(scheduler=scheduler, cluster=cluster)
    return dask_sweep.chunk_source_for(scheduler=scheduler, cluster=cluster)


def load_gait(gait_src, mass, stride_time, harmonics, samples, force=False):
    return gait_mod.load(gait_src, mass=mass, stride_time=stride_time, harmonics=harmonics, samples=samples,
                         force=force)


def check_design(topology, n, ks, kp, theta_eq):
    """Boundary checks for one design, in catalog units; the message names the option."""
    if n is None:
        raise InputError("--n", "missing: give the gear ratio (or a catalog drive: --catalog, --gearbox)")
    if not (math.isfinite(n) and n > 0):
        raise InputError("--n", f"gear ratio must be a finite number > 0, got {n}")
    if math.isnan(ks) or ks <= 0:
        raise InputError("--ks", f"series stiffness must be > 0 N·m/rad (inf for rigid), got {ks}")
    if not (math.isfinite(kp) and kp >= 0):
        raise InputError("--kp", f"parallel stiffness must be a finite number >= 0, got {kp}")
    if not math.isfinite(theta_eq):
        raise InputError("--theta-eq", f"must be a finite angle in degrees, got {theta_eq}")
    free = model.FREE[topology]
    if "compliance" not in free and math.isfinite(ks):
        raise InputError("--ks", f"topology {topology} has no series spring (leave --ks at inf)")
    if "k_p" not in free and kp != 0:
        raise InputError("--kp", f"topology {topology} has no parallel spring (leave --kp at 0)")


def _same_file(a, b) -> bool:
    try:
        return os.path.samefile(a, b)
    except (OSError, TypeError, ValueError):
        return False


#: parameters of a command that name its outputs (not inputs)
_OUTPUT_PARAMS = {"json_path", "out_path", "output", "outdir", "out", "strides_out"}


def check_not_input(path: str | os.PathLike, field: str, inputs=()) -> None:
    """InputError when ``path`` (an output) is one of the command's input files: a path argument or
    option of the running command, or one of ``inputs`` (files a spec names: gait CSV, catalogs)."""
    ctx = click.get_current_context(silent=True)
    candidates = list(inputs)
    if ctx is not None:
        for k, v in ctx.params.items():
            if k not in _OUTPUT_PARAMS:
                candidates += list(v) if isinstance(v, (list, tuple)) else [v]
    for v in candidates:
        if isinstance(v, (str, os.PathLike)) and os.path.isfile(v) and _same_file(v, path):
            raise InputError(field, f"{path} is an input of this command ({v}); choose another file")


def outputs_checked(callback):
    """A command's callback that first refuses a ``--json`` path equal to one of its inputs (before any
    work; ``write_json`` checks again when it writes)."""
    @functools.wraps(callback)
    def run(*args, **kwargs):
        if kwargs.get("json_path"):
            check_not_input(kwargs["json_path"], "--json")
        return callback(*args, **kwargs)

    run.outputs_checked = True
    return run


def write_json(path: str | os.PathLike, payload) -> None:
    """Write JSON atomically (temp file + rename), so a failure never leaves a half file. A path
    that is one of the command's inputs (its cube, spec, ...) is refused, before anything is written."""
    write_texts({path: json.dumps(payload, indent=2, allow_nan=True) + "\n"}, "--json")


def write_texts(files: dict, field: str) -> None:
    """Write text files all or none: every temp file is made first (an unwritable place fails before
    any file is touched), then each is renamed onto its path. A path that is one of the command's
    inputs is refused first."""
    for path in files:
        check_not_input(Path(path), field)
    staged = []
    try:
        for path, text in files.items():
            path = Path(path)
            if path.is_dir():
                raise InputError(field, f"{path} is a directory")
            try:
                fd, tmp = tempfile.mkstemp(dir=path.parent if str(path.parent) else ".", prefix=f".{path.name}.")
            except OSError as e:
                raise InputError(field, f"cannot write to {path.parent}: {e.strerror}") from None
            staged.append((tmp, path))
            umask = os.umask(0)
            os.umask(umask)
            os.fchmod(fd, 0o666 & ~umask)  # as open() would create it (mkstemp makes 0600)
            with os.fdopen(fd, "w") as f:
                f.write(text)
    except BaseException:
        for tmp, _ in staged:
            with contextlib.suppress(OSError):
                os.unlink(tmp)
        raise
    for tmp, path in staged:
        os.replace(tmp, path)


#: Without a terminal (nohup, SLURM, a pipe): a progress line at least this often, and every 10 %.
LINE_EVERY_S = 10.0


def _fmt_eta(seconds: float) -> str:
    if not math.isfinite(seconds):
        return "?"
    seconds = int(round(seconds))
    return f"{seconds // 3600}:{seconds // 60 % 60:02d}:{seconds % 60:02d}" if seconds >= 3600 else \
        f"{seconds // 60:02d}:{seconds % 60:02d}"


class _Lines:
    """Progress as plain lines on stderr (for logs): percent, cells, rate and ETA, every ~10 s or 10 %."""

    def __init__(self, label: str, total: int, every: float = LINE_EVERY_S, unit: str = "cells"):
        self.label, self.total, self.every, self.unit = label, max(int(total), 1), every, unit
        self.t0 = self.first = None
        self.last_t, self.last_pct = 0.0, -1

    def __enter__(self):
        click.echo(f"{self.label}: started", err=True)
        return self

    def __exit__(self, *exc):
        return False

    def __call__(self, done, total=None):
        now = time.perf_counter()
        if self.first is None:  # the rate counts from the first report (a resumed sweep starts part done)
            self.first, self.t0 = done, now - 1e-9
        pct = int(100 * done / self.total)
        if done < self.total and now - self.last_t < self.every and pct // 10 == self.last_pct // 10:
            return
        rate = (done - self.first) / (now - self.t0) if now > self.t0 and done > self.first else float("nan")
        eta = (self.total - done) / rate if rate > 0 else float("nan")
        click.echo(f"{self.label}: {pct:3d}% ({done:.4g}/{self.total:.4g}), "
                   f"{f'{rate:.3g}' if math.isfinite(rate) else '?'} {self.unit}/s, ETA {_fmt_eta(eta)}", err=True)
        self.last_t, self.last_pct = now, pct


def progress_bar(label: str, total: int, quiet: bool, *, unit: str = "cells"):
    """(context, progress callback): on a terminal a click bar with percent, ETA and rate; otherwise
    plain lines every ~10 s or 10 % (logs of nohup or batch jobs); nothing if quiet."""
    if quiet:
        return contextlib.nullcontext(), None
    if not sys.stderr.isatty():
        lines = _Lines(label, total, unit=unit)
        return lines, lines
    bar = click.progressbar(length=int(total), label=label, show_eta=True, show_percent=True, file=sys.stderr,
                            width=24, item_show_func=lambda r: r)
    state = {"last": 0.0, "first": None}

    def progress(done_cells, total_cells):
        now = time.perf_counter()
        if state["first"] is None:
            state["first"] = (now, done_cells)
        t1, d1 = state["first"]
        rate = (done_cells - d1) / (now - t1) if now > t1 else float("nan")
        bar.update(int(done_cells - state["last"]), f"{rate:.3g} {unit}/s" if math.isfinite(rate) else "")
        state["last"] = done_cells

    return bar, progress


@contextlib.contextmanager
def phase(label: str):
    """'label: done in X s' on stderr when the step ends (nothing on failure: the error line says it)."""
    t0 = time.perf_counter()
    yield
    click.echo(f"{label}: done in {time.perf_counter() - t0:.1f} s", err=True)


# --- gait sets: --gait-set and its companions ---------------------------------------------------

#: The plain gait options; with --gait-set each condition sets its own in the file.
_GAIT_PARAMS = {"gait_src": "--gait", "mass": "--mass", "stride_time": "--stride-time", "harmonics": "--harmonics",
                "samples": "--samples"}

gait_set_option = click.option(
    "--gait-set", "gait_set", default=None,
    help=f"A gait-set TOML (conditions with weights in strides/day; see the docs, gait sets) or a shipped set "
         f"({', '.join(gaitset_mod.BUILTIN_SETS)}). Replaces --gait, --mass, --stride-time, --harmonics, --samples "
         "(evaluate takes --mass as the set's default mass).")
battery_option = click.option(
    "--battery-wh-per-kg", "battery_wh_per_kg", type=float, default=gaitset_mod.DEFAULT_SPECIFIC_ENERGY_WH_PER_KG,
    show_default=True, help="Battery specific energy for the battery-mass estimate of a gait set, Wh/kg (cells).")


#: The plain gait options that ``evaluate --gait-set`` takes as the set's defaults (the subject's mass, the
#: harmonics and samples, for every condition that gives none of its own, as a sweep spec's [conditions] does;
#: a set file giving another is refused).
SET_DEFAULT_PARAMS = ("mass", "harmonics", "samples")


def given_set_defaults(**values) -> dict:
    """Of ``values`` (parameter -> value, among ``SET_DEFAULT_PARAMS``), those given on the command line."""
    ctx = click.get_current_context()
    return {k: v for k, v in values.items() if ctx.get_parameter_source(k) == click.core.ParameterSource.COMMANDLINE}


def check_no_gait_flags(allow=()) -> None:
    """With --gait-set, a plain gait flag given on the command line is an error (one line naming it);
    ``allow``: the parameters the command takes as the set's defaults."""
    ctx = click.get_current_context()
    for param, flag in _GAIT_PARAMS.items():
        if param not in allow and ctx.get_parameter_source(param) == click.core.ParameterSource.COMMANDLINE:
            raise InputError("--gait-set", f"conflicts with {flag}: each condition of a gait set gives its own "
                                           "(set it in the file)")


def load_gait_set(source: str, force: bool = False, defaults: dict | None = None,
                  strides_per_day: float | None = None) -> gaitset_mod.GaitSet:
    """The set of --gait-set; ``defaults``: its set-level mass, harmonics and samples where the command takes
    them (``given_set_defaults``); ``strides_per_day``: a strides file's day (default ``STRIDES_PER_DAY``)."""
    check_no_gait_flags(allow=tuple(defaults or ()))
    per_day = {} if strides_per_day is None else {"strides_per_day": strides_per_day}
    try:
        return gaitset_mod.load(source, force=force, defaults=defaults or None, **per_day)
    except InputError as e:
        field = f"--{e.field}" if e.field in SET_DEFAULT_PARAMS and defaults and e.field in defaults else e.field
        raise InputError("--gait-set" if e.field == "gait_set" else field,
                         e.message if e.field == "gait_set" else f"{source}: {e.message}") from None


def set_design_text(row) -> str:
    """A set cube's design in one line: motor, n and the springs the row has."""
    ks = row.get("k_s")
    parts = [row["motor"], f"n={row['n']:.4g}"]
    if ks is not None:
        parts.append("k_s=rigid" if not math.isfinite(ks) else f"k_s={ks:.4g}")
    if "k_p" in row:
        parts += [f"k_p={row['k_p']:.4g}", f"θ_eq={row['theta_eq_deg']:+.3g}°"]
    return " ".join(parts)


# --- drive files: one line per design ----------------------------------------------------------

def drive_design_text(r) -> str:
    """A drive design in one line: drive, stage ratio, n and springs (a paper motor: n alone)."""
    ks = "rigid" if math.isinf(r["k_s"]) else f"{r['k_s']:.4g}"
    ratio = f"n {r['n']:.4g}" if r.get("gearbox") == "" else f"stage {r['stage_ratio']:.4g} (n {r['n']:.4g})"
    return (f"{r['drive']}  {ratio}  k_s {ks} k_p {r['k_p']:.4g} "
            f"θ_eq {r['theta_eq_deg']:+.3g}°")


def echo_drive_names(rows) -> None:
    """Under 'drives:', each catalog key of ``rows`` once, in a buyer's words (``drive_name``; a paper
    motor, named by its key, is not listed)."""
    named = {r["drive"]: r["drive_name"] for r in rows if r.get("drive_name", r["drive"]) != r["drive"]}
    if named:
        click.echo("  drives:")
        for key, name in named.items():
            click.echo(f"    {key} = {name}")


def drive_metrics_text(r) -> str:
    """A drive design's float64 energy, masses and winding temperature (the day's over a gait set), and
    its flags: infeasible, the winding over its limit, at a limit, at an edge of the swept axes."""
    bad = "".join(f"  {f}" for f in drive_flags(r))
    if "conditions" in r:  # over a gait set: the day's energy, masses and the binding condition
        return (f"E {r['E_elec_weighted_J'] / 3600:.4g} Wh/day  actuator {r['actuator_mass_kg']:.4g} kg  "
                f"system {r['system_mass_kg']:.4g} kg  {_winding(r)}  "
                f"binding {r['binding_condition']} ({r['binding_constraint']})" + bad)
    return f"E {r['E_elec_J']:.4g} J  mass {r['actuator_mass_kg']:.4g} kg  {_winding(r)}" + bad


def _winding(r) -> str:
    """'winding 120.7 °C', or where the catalog gives the motor no thermal data, 'winding: no thermal data'."""
    t = r["winding_temperature_C"]
    return "winding: no thermal data" if math.isnan(t) else f"winding {t:.4g} °C"

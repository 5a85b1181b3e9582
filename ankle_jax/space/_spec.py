"""Grid specifications: the validated description of one sweep (TOML at the boundary).

A ``GridSpec`` holds the topology, the grid axes in catalog units (k_s inf = rigid, θ_eq in
degrees), the motors, the gait settings, the model options, the objective (regeneration or
not), the reduced axes and the chunking. ``GridSpec.from_dict`` / ``GridSpec.load`` /
``GridSpec.default`` build one; every bad field is a one-line ``InputError`` naming it.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any

import numpy as np

from ankle_jax import quantities
from ankle_jax.physics import catalog as catalog_mod
from ankle_jax.physics import gait as gait_mod
from ankle_jax.physics import model, springs
from ankle_jax.errors import InputError, read_toml

SPRING_AXES = ("k_s", "k_p", "theta_eq_deg")
#: Sweep default: fewer samples than evaluate's 1000 (Table II moves < 0.2 % in E_elec at 400).
DEFAULT_SAMPLES = 400
DEFAULT_CHUNK_CELLS = 1 << 18
#: Largest work chunk (a chunk holds every motor and n, and the whole of each reduced axis):
#: keeps the peak memory of a sweep bounded (~1 GB at this size) whatever the grid size.
MAX_CHUNK_CELLS = 1 << 21
#: Most values on one axis (checked before any array is made; 1e6 float64 values = 8 MB).
MAX_AXIS_VALUES = 1_000_000


@dataclasses.dataclass(frozen=True)
class GridSpec:
    """A validated sweep: topology, axes (catalog units; k_s inf = rigid), gait, motors, model."""

    topology: str
    axes: dict[str, np.ndarray]  # present grid axes (storage order, no motor) -> float64 array
    motors: tuple[str, ...]
    motors_files: tuple[str, ...] = ()
    gait: dict[str, Any] = dataclasses.field(default_factory=dict)  # source, mass, stride_time, harmonics, samples
    options: model.ModelOptions = model.ModelOptions()
    regen: bool = True
    reduce: tuple[str, ...] = ()
    metric: str | None = None  # an objective other than the energy (``PEAK_OBJECTIVES``, ``DAY_MASS_OBJECTIVES``)
    # over a gait set: "weighted" (the day's Σ w_c·x_c), "worst" (the largest over conditions) or a condition's name
    over: str = "weighted"
    # a cap on the energy the sweep counts (J per stride; over a gait set J per day): a reduced sweep's
    # design over it is not feasible (``feasible`` / ``feasible_all`` stored so)
    max_energy_J: float = math.inf
    chunk_cells: int = DEFAULT_CHUNK_CELLS
    compression: str = "lzf"
    source: dict[str, Any] = dataclasses.field(default_factory=dict)  # the TOML document as given

    @property
    def energy(self) -> str:
        """The energy the sweep counts, per stride: without regeneration where ``regen`` is false (what
        its cap caps, and its objective unless ``metric`` names another)."""
        return quantities.energy(self.regen)

    @property
    def objective(self) -> str:
        """What each reduction minimizes: ``metric``, else ``energy``."""
        return self.metric or self.energy

    @property
    def objective_name(self) -> str:
        """What a sweep over a gait set minimizes, in words a cube stores: 'weighted E_elec_J' (the day's),
        'worst P_elec_peak_W' (its largest condition's), 'E_elec_J in stairs_up' (one condition's), or
        a mass for the day ('system_mass_kg')."""
        if self.objective in DAY_MASS_OBJECTIVES:
            return self.objective
        return f"{self.objective} in {self.over}" if self.over not in ("weighted", "worst") \
            else f"{self.over} {self.objective}"

    def check_over(self, names) -> None:
        """``over`` naming a condition names one of the set's (``names``): checked once the set is loaded,
        before any work."""
        if self.over not in ("weighted", "worst") and self.over not in names:
            raise InputError("objective.over", f"{self.over!r} is not a condition of the set ({', '.join(names)}): "
                                               "'weighted', 'worst' or one of them")

    @property
    def cells(self) -> int:
        return len(self.motors) * int(np.prod([len(v) for v in self.axes.values()]))

    @classmethod
    def from_dict(cls, doc: dict, *, base_dir: str | Path | None = None) -> "GridSpec":
        """Validate a parsed TOML document (paths in it relative to ``base_dir``)."""
        return _from_dict(doc, base_dir=None if base_dir is None else Path(base_dir))

    @classmethod
    def load(cls, path: str | Path) -> "GridSpec":
        """Read and validate a grid TOML file."""
        return _from_dict(read_toml(path, "config"), base_dir=Path(path).parent)

    @classmethod
    def default(cls, topology: str) -> "GridSpec":
        """The built-in default grid of a topology (``DEFAULT_GRIDS``, both catalog motors)."""
        if topology not in DEFAULT_GRIDS:
            raise InputError("topology", f"no default grid for {topology!r} (one of {', '.join(DEFAULT_GRIDS)})")
        return _from_dict({"topology": topology, "axes": DEFAULT_GRIDS[topology]})


def _number(field, v):
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise InputError(field, f"must be a number, got {v!r}")
    return float(v)


def parse_axis(name: str, value) -> np.ndarray:
    """A list, or {linspace|logspace = [lo, hi, count]} (logspace: geometric between lo and hi).

    k_s may hold "inf"/"rigid" in a list, or ``rigid = true`` beside a range.
    """
    field = f"axes.{name}"
    rigid = False
    if isinstance(value, dict):
        value = dict(value)
        if name == "k_s" and "rigid" in value:
            rigid = value.pop("rigid")
            if not isinstance(rigid, bool):
                raise InputError(f"{field}.rigid", "must be true or false")
        kinds = [k for k in value if k in ("linspace", "logspace")]
        extra = [k for k in value if k not in ("linspace", "logspace")]
        if extra or len(kinds) != 1:
            raise InputError(field, "give a list or exactly one of linspace/logspace = [lo, hi, count]"
                             + (f" (unknown key {extra[0]!r})" if extra else ""))
        kind = kinds[0]
        r = value[kind]
        if not isinstance(r, list) or len(r) != 3:
            raise InputError(f"{field}.{kind}", "must be [lo, hi, count]")
        lo, hi = _number(f"{field}.{kind} lo", r[0]), _number(f"{field}.{kind} hi", r[1])
        count = r[2]
        if isinstance(count, bool) or not isinstance(count, int) or count < 1:
            raise InputError(f"{field}.{kind}", f"count must be an integer >= 1, got {count!r}")
        if count > MAX_AXIS_VALUES:
            raise InputError(f"{field}.{kind}", f"count must be <= {MAX_AXIS_VALUES}, got {count!r}")
        if not (math.isfinite(lo) and math.isfinite(hi)):
            raise InputError(f"{field}.{kind}", f"bounds must be finite numbers, got [{lo}, {hi}]")
        if hi < lo or (hi == lo and count > 1):
            raise InputError(f"{field}.{kind}", f"bounds reversed or equal: lo={lo} must be < hi={hi}")
        if kind == "logspace" and lo <= 0:
            raise InputError(f"{field}.logspace", f"bounds must be > 0, got lo={lo}")
        vals = (np.geomspace if kind == "logspace" else np.linspace)(lo, hi, count)
        vals = np.asarray(vals, dtype=np.float64)
        if count > 1:
            vals[0], vals[-1] = lo, hi  # exact end points (geomspace rounds them)
    elif isinstance(value, list):
        if not value:
            raise InputError(field, "empty axis")
        if len(value) > MAX_AXIS_VALUES:
            raise InputError(field, f"more than {MAX_AXIS_VALUES} values")
        out = []
        for v in value:
            if name == "k_s" and isinstance(v, str) and v.lower() in ("inf", "rigid"):
                out.append(math.inf)
            else:
                out.append(_number(field, v))
        vals = np.asarray(out, dtype=np.float64)
    else:
        raise InputError(field, "must be a list or a {linspace|logspace = [lo, hi, count]} table")
    if rigid:
        vals = np.concatenate([vals, [math.inf]])
    if np.any(np.isnan(vals)):
        raise InputError(field, "NaN value")
    checks = {
        "n": (lambda v: np.isfinite(v) & (v > 0), "gear ratios must be finite and > 0"),
        "k_s": (lambda v: v > 0, "series stiffness must be > 0 (inf or 'rigid' for no spring)"),
        "k_p": (lambda v: np.isfinite(v) & (v >= 0), "parallel stiffness must be finite and >= 0"),
        "theta_eq_deg": (lambda v: np.isfinite(v), "angles must be finite (degrees)"),
    }
    ok, what = checks[name]
    bad = ~ok(vals)
    if bad.any():
        raise InputError(field, f"{what}, got {vals[bad][0]:g}")
    if len(np.unique(vals)) != len(vals):
        raise InputError(field, "repeated value")
    return vals


_TOP_KEYS = {"topology", "motors", "motors_files", "regen", "objective", "reduce", "gait", "model", "axes", "run"}
#: Objectives of a grid beside its energy (``regen``): the peak electrical power (eq. 13's peak of U·I),
#: which sizes the battery's and driver's current; a reduction then takes every cell's peaks.
PEAK_OBJECTIVES = ("P_elec_peak_W",)
#: Objectives of a sweep over a gait set only: the actuator's mass for the day (the motor's and the springs
#: sized for the heaviest condition) and the system mass (that and the battery for the day's energy).
DAY_MASS_OBJECTIVES = ("actuator_mass_kg", "system_mass_kg")
_GAIT_KEYS = {"source", "mass", "stride_time", "harmonics", "samples"}
_MODEL_KEYS = {"u_max", "smoothing", "parallel", "switch_width",
               "driver_current", "gearbox_efficiency", "thermal_limit", "ambient_C", "max_winding_C"}
_RUN_KEYS = {"chunk_cells", "compression"}


def parse_spec_model(m) -> model.ModelOptions:
    """The ``[model]`` table of a spec (a grid's or a drive sweep's) as ``ModelOptions``."""
    _check_keys("model", m, _MODEL_KEYS)
    return model.ModelOptions(u_max=_number("model.u_max", m.get("u_max", 48.0)),
                              smoothing=_number("model.smoothing", m.get("smoothing", springs.DEFAULT_SMOOTHING)),
                              parallel=m.get("parallel", springs.UNIDIRECTIONAL),
                              switch_width=_number("model.switch_width", m.get("switch_width", 0.0)),
                              driver_current=_number("model.driver_current", m.get("driver_current", math.inf)),
                              gearbox_efficiency=m.get("gearbox_efficiency", "switch"),
                              thermal_limit=m.get("thermal_limit", False),
                              ambient_C=_number("model.ambient_C", m.get("ambient_C", 25.0)),
                              max_winding_C=_number("model.max_winding_C", m.get("max_winding_C", 125.0)))


def _check_keys(where, d, allowed):
    if not isinstance(d, dict):
        raise InputError(where, "must be a table")
    for k in d:
        if k not in allowed:
            raise InputError(where, f"unknown key {k!r} (known: {', '.join(sorted(allowed))})")


def parse_spec_gait(g, base_dir: Path | None = None, *, default_samples: int = DEFAULT_SAMPLES) -> dict:
    """A spec's ``[gait]`` table, validated: source (a CSV path relative to ``base_dir``), mass,
    stride_time, harmonics, samples; the keyword arguments of ``gait.load``."""
    _check_keys("gait", g, _GAIT_KEYS)
    src = g.get("source", gait_mod.DEFAULT_GAIT)
    if not isinstance(src, str):
        raise InputError("gait.source", "must be a built-in name or a CSV path")
    if base_dir is not None and src not in gait_mod.BUILTIN and not Path(src).is_absolute():
        src = str(Path(base_dir, src).resolve())
    gait = dict(source=src, mass=_number("gait.mass", g.get("mass", gait_mod.DEFAULT_MASS)),
                stride_time=None if g.get("stride_time") is None else _number("gait.stride_time", g["stride_time"]),
                harmonics=g.get("harmonics", gait_mod.DEFAULT_HARMONICS), samples=g.get("samples", default_samples))
    for k in ("harmonics", "samples"):
        if isinstance(gait[k], bool) or not isinstance(gait[k], int):
            raise InputError(f"gait.{k}", "must be an integer")
    if not 1 <= gait["samples"] <= gait_mod.MAX_SAMPLES:  # before anything is allocated
        raise InputError("gait.samples", f"must be in [1, {gait_mod.MAX_SAMPLES}], got {gait['samples']}")
    return gait


def _from_dict(doc: dict, *, base_dir: Path | None = None) -> GridSpec:
    """Validate a parsed TOML document into a GridSpec; InputError (one line, names the field)."""
    _check_keys("sweep config", doc, _TOP_KEYS)
    topology = doc.get("topology", "sea")
    if topology not in model.TOPOLOGIES:
        raise InputError("topology", f"unknown topology {topology!r} (one of {', '.join(model.TOPOLOGIES)})")
    free = list(model.free_axes(topology))
    axes_doc = doc.get("axes", {})
    _check_keys("axes", axes_doc, set(model.AXIS_OF.values()))
    for a in axes_doc:
        if a not in free:
            raise InputError(f"axes.{a}", f"not a free parameter of topology {topology} (free: {', '.join(free)})")
    axes = {}
    for a in free:
        if a not in axes_doc:
            raise InputError(f"axes.{a}", f"required for topology {topology}")
        axes[a] = parse_axis(a, axes_doc[a])
    motors_files = doc.get("motors_files", [])
    if not isinstance(motors_files, list) or not all(isinstance(x, str) for x in motors_files):
        raise InputError("motors_files", "must be a list of paths")
    if base_dir is not None:
        motors_files = [str(Path(base_dir, p).resolve()) for p in motors_files]  # relative to the config file
    try:
        catalog = catalog_mod.load_catalog(*motors_files)
    except InputError as e:
        raise InputError("motors_files" if e.field == "motor catalog" else e.field, e.message) from None
    motors = doc.get("motors", list(catalog.names))
    if not isinstance(motors, list) or not motors or not all(isinstance(m, str) for m in motors):
        raise InputError("motors", "must be a non-empty list of catalog names")
    if len(set(motors)) != len(motors):
        raise InputError("motors", "repeated motor")
    for m in motors:
        if m not in catalog.names:
            raise InputError("motors", f"unknown motor {m!r} (catalog has {', '.join(catalog.names)})")
    motors = [m for m in catalog.names if m in motors]  # catalog order: smallest first
    gait = parse_spec_gait(doc.get("gait", {}), base_dir)
    options = parse_spec_model(doc.get("model", {}))
    regen = doc.get("regen", True)
    if not isinstance(regen, bool):
        raise InputError("regen", "must be true or false")
    metric = doc.get("objective")
    if metric is not None and metric not in PEAK_OBJECTIVES + DAY_MASS_OBJECTIVES:
        raise InputError("objective", f"one of {', '.join(PEAK_OBJECTIVES + DAY_MASS_OBJECTIVES)} (the energy is the "
                                      f"default; regen = false for the energy without regeneration), got {metric!r}")
    if metric is not None and "regen" in doc:  # regen names the energy objective: one objective, given once
        raise InputError("regen", f"an energy objective, not with objective = {metric!r}")
    reduce = doc.get("reduce", [])
    if not isinstance(reduce, list) or not all(isinstance(x, str) for x in reduce):
        raise InputError("reduce", "must be a list of axis names")
    for a in reduce:
        if a not in axes:
            raise InputError("reduce", f"{a!r} is not an axis of this sweep (axes: {', '.join(axes)})")
    if len(set(reduce)) != len(reduce):
        raise InputError("reduce", "repeated axis")
    run_doc = doc.get("run", {})
    _check_keys("run", run_doc, _RUN_KEYS)
    chunk_cells = run_doc.get("chunk_cells", DEFAULT_CHUNK_CELLS)
    if isinstance(chunk_cells, bool) or not isinstance(chunk_cells, int) or not 1 <= chunk_cells <= MAX_CHUNK_CELLS:
        raise InputError("run.chunk_cells", f"must be an integer in [1, {MAX_CHUNK_CELLS}], got {chunk_cells!r}")
    compression = run_doc.get("compression", "lzf")
    if compression not in ("lzf", "gzip", "none"):
        raise InputError("run.compression", f"one of lzf, gzip, none, got {compression!r}")
    per_chunk = len(motors) * len(axes["n"]) * int(np.prod([len(axes[a]) for a in reduce]))
    if per_chunk > MAX_CHUNK_CELLS:
        what = f"motors x n x {' x '.join(reduce)}" if reduce else "motors x n"
        raise InputError("reduce" if reduce else "axes.n", f"one work chunk ({what}) would hold {per_chunk} cells, "
                         f"more than {MAX_CHUNK_CELLS} (bounded memory); use fewer values or reduce over fewer axes")
    return GridSpec(topology=topology, axes=axes, motors=tuple(motors), motors_files=tuple(motors_files), gait=gait,
                options=options, regen=regen, reduce=tuple(a for a in axes if a in reduce),
                chunk_cells=chunk_cells, compression=compression, source=doc, metric=metric)


#: The built-in default grids (the paper's ranges, >= 1e7 cells per topology with both motors).
DEFAULT_GRIDS = {
    "sea": {"n": {"logspace": [50, 800, 2000]}, "k_s": {"logspace": [100, 2000, 2500], "rigid": True}},
    "pea": {"n": {"logspace": [50, 800, 250]}, "k_p": {"linspace": [0, 1500, 1001]},
            "theta_eq_deg": {"linspace": [-10, 10, 21]}},
    "sea_ups": {"n": {"logspace": [50, 800, 100]}, "k_s": {"logspace": [100, 2000, 24], "rigid": True},
                "k_p": {"linspace": [0, 1500, 101]}, "theta_eq_deg": {"linspace": [-10, 10, 21]}},
}


def check_thermal(spec: GridSpec, catalog) -> None:
    """A grid sweep's argmin runs on the grid engine, whose limits are eqs. (8)–(11): with
    ``thermal_limit`` a motor whose TOML gives a winding's thermal resistance would be judged by a
    limit it does not model, so it is refused in one line, before any work (a motor without one
    keeps its RMS limit, as on every path)."""
    if not spec.options.thermal_limit:
        return
    hot = [m for m in spec.motors if "thermal_resistance_K_per_W" in catalog.entries[catalog.names.index(m)]]
    if hot:
        raise InputError("model.thermal_limit", f"{', '.join(hot)} give{'s' if len(hot) == 1 else ''} a winding "
                                                "thermal resistance, whose temperature limit a grid sweep's argmin "
                                                "does not model: keep each (motor, n)'s front ([reduce] keep = "
                                                "[\"front\", \"E_elec_J\", \"actuator_mass_kg\"]: each motor then "
                                                "runs as a drive, its winding limit honoured) or set thermal_limit "
                                                "= false")

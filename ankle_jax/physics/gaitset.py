"""Gait sets: a day of walking as weighted conditions (speeds, steps, ...) instead of one stride.

A ``GaitSet`` is a tuple of ``Condition`` (a name, a ``gait.Gait`` and a weight in strides per
day), read from a TOML file (docs: gait sets). A design is feasible for the set iff it is feasible
in every condition (eqs. 8–11 in each); its objective is the day's electrical energy
Σ_c w_c·E_elec,c (eq. 13 per stride, J per day); the binding condition is the one with the
largest constraint ratio. ``evaluate_set`` runs ``model.evaluate`` once per condition, so a set
of one condition gives the plain gait's numbers bit for bit; ``evaluate_stacked`` vmaps one
batch of designs over the conditions of a set whose strides have equal sample counts.

Battery estimate: mass = daily energy / specific energy (``DEFAULT_SPECIFIC_ENERGY_WH_PER_KG``,
cells only, see the docs).
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
import tomllib
from collections.abc import Mapping, Sequence
from pathlib import Path

import jax
import numpy as np

from ankle_jax.physics import gait as gait_mod
from ankle_jax.physics import model
from ankle_jax import quantities
from ankle_jax._data import data_path
from ankle_jax._precision import in_float64
from ankle_jax.errors import InputError, quote, token
from ankle_jax.physics.gait import Gait

J_PER_WH = quantities.J_PER_WH
#: Li-ion cell specific energy, Wh/kg: Panasonic NCR18650B datasheet, 3.6 V nominal, 3.2-3.35 Ah,
#: at most 48.5 g: 238-249 Wh/kg; 240 taken. Cells only: a pack (casing, protection, wiring) weighs more.
DEFAULT_SPECIFIC_ENERGY_WH_PER_KG = 240.0
#: The shipped gait sets (``data/gaitsets/<name>.toml``); ``day`` is the default day.
BUILTIN_SETS = ("day", "speeds", "all_conditions", "natural")
DEFAULT_SET = "day"
_TOP_KEYS = {"name", "description", "source", "mass", "harmonics", "samples", "force", "condition"}
_COND_KEYS = {"name", "gait", "weight", "stride_time", "mass", "harmonics", "samples", "angle_offset_deg", "periodic",
              "force"}
#: gait.load's field -> the condition's key.
#: Longest condition name (it names an HDF5 group and a column of the tables).
MAX_NAME_CHARS = 200
#: A day's total strides: above ``PLAUSIBLE_STRIDES_PER_DAY`` the weights are most likely in other
#: units (strides per year, a typo) and are refused unless ``force``; above ``MAX_STRIDES_PER_DAY``
#: always (weighted energies must stay finite, float32 sweeps included).
PLAUSIBLE_STRIDES_PER_DAY = 1e6
MAX_STRIDES_PER_DAY = 1e12
#: The strides of one prosthetic ankle in a day (5,929 steps a day, two steps a stride, rounded: the
#: shipped ``day`` and ``natural`` sets' total), the day of a subject's strides file by default.
STRIDES_PER_DAY = 2970.0
_GAIT_FIELD = {"gait": "gait", "gait.mass": "mass", "gait.stride_time": "stride_time", "gait.harmonics": "harmonics",
               "gait.samples": "samples", "gait.angle_offset_deg": "angle_offset_deg", "gait.periodic": "periodic"}


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Condition:
    """One activity of the day: ``gait`` (one stride) done ``weight`` times a day (strides/day, ≥ 0)."""

    gait: Gait
    name: str = dataclasses.field(metadata=dict(static=True))
    weight: float = dataclasses.field(metadata=dict(static=True))


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class GaitSet:
    """Conditions of a day, in file order; ``source`` names the set (a built-in or the TOML's file name)."""

    conditions: tuple[Condition, ...]
    source: str = dataclasses.field(default="", metadata=dict(static=True))
    sha256: str = dataclasses.field(default="", metadata=dict(static=True))
    description: str = dataclasses.field(default="", metadata=dict(static=True))

    def __post_init__(self):
        check_conditions(self.conditions, force=True)  # the plausible total is the parser's check (force)

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(c.name for c in self.conditions)

    @property
    def weights(self) -> np.ndarray:
        """Strides per day of each condition, (C,) float64."""
        return np.array([c.weight for c in self.conditions], np.float64)

    @property
    def gaits(self) -> tuple[Gait, ...]:
        return tuple(c.gait for c in self.conditions)

    def __len__(self) -> int:
        return len(self.conditions)

    def __getitem__(self, name: str) -> Condition:
        for c in self.conditions:
            if c.name == name:
                return c
        raise KeyError(name)

    def stacked(self) -> Gait:
        """The strides on a leading condition axis: angle, torque (C, 4, N), dt (C,); for ``jax.vmap``.

        Needs the same ``samples`` in every condition (the stride times may differ: each keeps its dt).
        """
        n = {c.gait.samples for c in self.conditions}
        if len(n) != 1:
            raise InputError("condition.samples", f"stacking needs one sample count in every condition, got {sorted(n)}")
        return Gait(angle=np.stack([np.asarray(c.gait.angle, np.float64) for c in self.conditions]),
                    torque=np.stack([np.asarray(c.gait.torque, np.float64) for c in self.conditions]),
                    dt=np.array([float(c.gait.dt) for c in self.conditions]),
                    source=self.source, sha256=self.sha256)  # NumPy float64 (any precision context)


def check_name(field: str, name) -> str:
    """A condition name: a non-empty string of at most ``MAX_NAME_CHARS`` printable characters,
    without ``/`` and other than ``.`` and ``..`` (it names an HDF5 group of a set cube)."""
    if not isinstance(name, str) or not name.strip():
        raise InputError(field, "must be a non-empty string")
    if len(name) > MAX_NAME_CHARS:
        raise InputError(field, f"{len(name)} characters long; at most {MAX_NAME_CHARS}")
    if not name.isprintable():  # NUL, newlines, tabs and other control characters
        raise InputError(field, f"must be printable characters only, got {quote(name)}")
    if "/" in name or name.strip() in (".", ".."):
        raise InputError(field, f"must not contain '/' or be '.' or '..', got {quote(name)}")
    return name


def check_conditions(conditions: Sequence[Condition], *, force: bool = False) -> None:
    """Names valid (``check_name``) and unique; weights finite ≥ 0, not all 0, and at most
    ``MAX_STRIDES_PER_DAY`` in total (``PLAUSIBLE_STRIDES_PER_DAY`` unless ``force``); one line
    naming the field."""
    if not conditions:
        raise InputError("condition", "a gait set needs at least one [[condition]]")
    seen: dict[str, int] = {}
    for i, c in enumerate(conditions):
        check_name(f"condition[{i}].name", c.name)
        if c.name in seen:
            raise InputError(f"condition[{i}].name", f"duplicate name {quote(c.name)} (also condition[{seen[c.name]}])")
        seen[c.name] = i
        w = c.weight
        if isinstance(w, bool) or not isinstance(w, (int, float)) or not math.isfinite(w):
            raise InputError(f"condition[{i}].weight", f"must be a finite number of strides per day, got {token(repr(w))}")
        if w < 0:
            raise InputError(f"condition[{i}].weight", f"must be >= 0 strides per day, got {w:g}")
    if all(c.weight == 0 for c in conditions):
        raise InputError("condition.weight", "every weight is 0 (a day without strides); give at least one > 0")
    total = sum(float(c.weight) for c in conditions)  # inf when finite weights overflow
    limit = MAX_STRIDES_PER_DAY if force else PLAUSIBLE_STRIDES_PER_DAY
    if not total <= limit:
        hint = "" if force else " (pass force=True / --force if the weights are right)"
        raise InputError("condition.weight", f"the weights add up to {total:.4g} strides per day, more than the "
                                             f"{'most' if force else 'plausible'} {limit:g}{hint}")


def single(gait: Gait, weight: float = 1.0, name: str | None = None) -> GaitSet:
    """A one-condition set of a plain gait (its results equal the gait's, bit for bit)."""
    name = name or gait_mod.display_name(gait.source).replace("/", "_") or "gait"  # a valid condition name
    return GaitSet((Condition(gait=gait, name=name, weight=float(weight)),), source=name, sha256=gait.sha256)


def is_strides_file(path_or_name) -> bool:
    """Whether ``load`` reads ``path_or_name`` as a subject's strides file (a ``*.csv``, not a shipped set)."""
    key = str(path_or_name)
    return key not in BUILTIN_SETS and key.lower().endswith(".csv")


def check_strides_per_day(value, field: str = "strides_per_day") -> float:
    """A strides file's day: a number of strides in (0, ``PLAUSIBLE_STRIDES_PER_DAY``]; one line otherwise."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not (
            0 < value <= PLAUSIBLE_STRIDES_PER_DAY):
        raise InputError(field, f"must be a number of strides per day in (0, {PLAUSIBLE_STRIDES_PER_DAY:.0e}], "
                                f"got {value!r}")
    return float(value)


def builtin_path(name: str) -> Path:
    return data_path(f"gaitsets/{name}.toml")


def load(path_or_name: str | Path = DEFAULT_SET, *, force: bool = False, defaults: Mapping | None = None,
         strides_per_day: float = STRIDES_PER_DAY) -> GaitSet:
    """A shipped set by name (``BUILTIN_SETS``), a gait-set TOML file (format in the docs, gait sets),
    or a subject's strides file (``ankle-jax gait import``'s ``*.csv``): a day of that walking, each of
    its S strides a condition of weight ``strides_per_day``/S (``trials.Strides.as_set``).

    ``defaults``: the set-level ``mass``, ``harmonics`` or ``samples`` given elsewhere (a sweep
    spec, ``--mass``); they apply to every condition that gives none of its own, and a set file
    (a strides file: its mass) that gives another value is refused (one line), never silently overridden.
    """
    key = str(path_or_name)
    if is_strides_file(key):
        return _strides_set(Path(key), force, dict(defaults or {}), strides_per_day)
    path = builtin_path(key) if key in BUILTIN_SETS else Path(key)
    try:
        text = path.read_text(encoding="utf-8-sig")
    except (OSError, UnicodeDecodeError) as e:
        raise InputError("gait_set", f"cannot read {path}: {e.strerror if isinstance(e, OSError) else e}") from None
    return from_toml(text, name=key if key in BUILTIN_SETS else path.name, base_dir=path.parent, force=force,
                     defaults=defaults)


def _strides_set(path: Path, force: bool, defaults: dict, strides_per_day: float) -> GaitSet:
    from ankle_jax.physics import trials  # builds on this module

    st, sha = trials.load_strides(path)
    _check_defaults(defaults, {"mass": st.mass}, path.name)  # the file holds the subject's mass
    return st.as_set(harmonics=defaults.get("harmonics", gait_mod.DEFAULT_HARMONICS),
                     samples=defaults.get("samples", gait_mod.DEFAULT_SAMPLES), name=path.name, sha256=sha, force=force,
                     strides_per_day=strides_per_day)


def _check_defaults(defaults: Mapping, given: Mapping, name: str) -> None:
    """``load``'s ``defaults``: set-level keys only, and none that the set file ``name`` (``given``: what
    it sets at its top) gives with another value."""
    for k, v in defaults.items():
        if k not in ("mass", "harmonics", "samples"):
            raise InputError("gait_set", f"{name}: {k!r} is not a set-level default")
        if k in given and given[k] != v:
            raise InputError(k, f"given twice with different values: {quote(v)} in the spec and {quote(given[k])} in "
                                f"{name}")


def _number(field: str, v, *, integer: bool = False):
    if isinstance(v, bool) or not isinstance(v, int if integer else (int, float)):
        raise InputError(field, f"must be {'an integer' if integer else 'a number'}, got {token(repr(v))}")
    return v if integer else float(v)


@in_float64
def from_toml(text: str, *, name: str, base_dir: str | Path | None = None, force: bool = False,
              defaults: Mapping | None = None) -> GaitSet:
    """Parse and load a gait set; CSV paths are relative to ``base_dir`` (the file's folder);
    ``defaults`` as in ``load``."""
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise InputError("gait_set", f"{name}: invalid TOML: {e}") from None
    for k in doc:
        if k not in _TOP_KEYS:
            raise InputError("gait_set", f"{name}: unknown key {quote(k)} (known: {', '.join(sorted(_TOP_KEYS))})")
    _check_defaults(defaults or {}, doc, name)
    doc = {**doc, **(defaults or {})}
    defaults = dict(mass=_number("mass", doc.get("mass", gait_mod.DEFAULT_MASS)),
                    harmonics=_number("harmonics", doc.get("harmonics", gait_mod.DEFAULT_HARMONICS), integer=True),
                    samples=_number("samples", doc.get("samples", gait_mod.DEFAULT_SAMPLES), integer=True))
    set_force = doc.get("force", False)
    if not isinstance(set_force, bool):
        raise InputError("force", "must be true or false")
    conds = doc.get("condition", [])
    if not isinstance(conds, list) or not all(isinstance(c, dict) for c in conds):
        raise InputError("condition", "must be an array of tables ([[condition]])")
    # Names and weights first: a bad weight is reported before any gait file is read.
    pre = []
    for i, c in enumerate(conds):
        for k in c:
            if k not in _COND_KEYS:
                raise InputError(f"condition[{i}]", f"unknown key {quote(k)} (known: {', '.join(sorted(_COND_KEYS))})")
        for k in ("name", "gait", "weight"):
            if k not in c:
                raise InputError(f"condition[{i}].{k}", "required")
        if not isinstance(c["gait"], str) or not c["gait"]:
            raise InputError(f"condition[{i}].gait", "must be a built-in gait name or a CSV path")
        pre.append(Condition(gait=None, name=c["name"], weight=c["weight"]))  # type: ignore[arg-type]
    check_conditions(pre, force=bool(set_force or force))
    out = []
    for i, c in enumerate(conds):
        src = c["gait"]
        if src not in gait_mod.BUILTIN:
            p = Path(src)
            if base_dir is not None and not p.is_absolute():
                p = Path(base_dir, p)
            if not p.is_file():
                raise InputError(f"condition[{i}].gait", f"{quote(src)} is neither a built-in gait "
                                 f"({', '.join(gait_mod.BUILTIN)}) nor a CSV file (paths are relative to the set's file)")
            src = str(p.resolve())
        kw = dict(mass=_number(f"condition[{i}].mass", c.get("mass", defaults["mass"])),
                  harmonics=_number(f"condition[{i}].harmonics", c.get("harmonics", defaults["harmonics"]), integer=True),
                  samples=_number(f"condition[{i}].samples", c.get("samples", defaults["samples"]), integer=True),
                  stride_time=None if c.get("stride_time") is None else _number(f"condition[{i}].stride_time",
                                                                                  c["stride_time"]),
                  angle_offset_deg=None if c.get("angle_offset_deg") is None else
                  _number(f"condition[{i}].angle_offset_deg", c["angle_offset_deg"]),
                  periodic=c.get("periodic"), force=bool(c.get("force", set_force) or force))
        if not 1 <= kw["samples"] <= gait_mod.MAX_SAMPLES:
            raise InputError(f"condition[{i}].samples", f"must be in [1, {gait_mod.MAX_SAMPLES}], got {kw['samples']}")
        try:
            g = gait_mod.load(src, **kw)
        except InputError as e:
            key = _GAIT_FIELD.get(e.field)
            raise InputError(f"condition[{i}].{key}" if key else e.field, e.message) from None
        out.append(Condition(gait=g, name=c["name"], weight=float(c["weight"])))
    return GaitSet(tuple(out), source=name, sha256=hashlib.sha256(text.encode()).hexdigest(),
                   description=str(doc.get("description", "")))


# --- aggregates over conditions (arrays with a leading condition axis) ------------------------


def weighted_sum(values, weights) -> np.ndarray:
    """Σ_c w_c·v_c over the leading axis, float64, conditions in order (J per day for E_elec_J)."""
    values = np.asarray(values, np.float64)
    out = np.zeros(values.shape[1:], np.float64)
    for w, v in zip(np.asarray(weights, np.float64), values):
        out = out + w * v
    return out


def worst_ratio(ratios: Mapping[str, np.ndarray]) -> np.ndarray:
    """max over the given constraint ratios (name -> (C, ...) array; ``quantities.CONSTRAINTS`` for a
    motor of the TOML catalog, a drive's own limits added for a catalog drive) of each condition."""
    return np.max(np.stack([np.asarray(v, np.float64) for v in ratios.values()]), axis=0)


def binding_index(ratios: Mapping[str, np.ndarray]) -> np.ndarray:
    """Index of the condition with the largest constraint ratio (the first on ties; NaN counts as largest)."""
    worst = worst_ratio(ratios)
    return np.argmax(np.where(np.isnan(worst), np.inf, worst), axis=0)


def feasible_all(feasible) -> np.ndarray:
    """A design is feasible for the set iff feasible in every condition (AND over the leading axis)."""
    return np.all(np.asarray(feasible, bool), axis=0)


def battery_mass_kg(energy_J_per_day, specific_energy_Wh_per_kg: float = DEFAULT_SPECIFIC_ENERGY_WH_PER_KG):
    """Cell mass for one day, kg: E_day / specific energy (positive part of the energy)."""
    if not (math.isfinite(specific_energy_Wh_per_kg) and specific_energy_Wh_per_kg > 0):
        raise InputError("battery_specific_energy", f"must be > 0 Wh/kg, got {specific_energy_Wh_per_kg}")
    return np.maximum(np.asarray(energy_J_per_day, np.float64), 0.0) / J_PER_WH / specific_energy_Wh_per_kg


@dataclasses.dataclass(frozen=True)
class SetMetrics:
    """Metrics of one design in every condition of a set, and the aggregates.

    conditions: name -> the ``model.Metrics`` keys (``ankle-jax evaluate``'s), floats and a bool.
    E_elec_weighted_J: Σ w·E_elec_J, J per day; E_elec_noregen_weighted_J likewise.
    feasible: feasible in every condition. binding_condition: the largest constraint ratio's
    condition; binding_constraint: which ratio it is.
    """

    names: tuple[str, ...]
    weights: tuple[float, ...]
    conditions: dict[str, dict[str, float | bool]]
    E_elec_weighted_J: float
    E_elec_noregen_weighted_J: float
    feasible: bool
    binding_condition: str
    binding_constraint: str
    constraints: tuple[str, ...] = quantities.CONSTRAINTS  # the ratios in the table and the binding choice

    @property
    def E_elec_weighted_Wh(self) -> float:
        return self.E_elec_weighted_J / J_PER_WH

    def battery_mass_kg(self, specific_energy_Wh_per_kg: float = DEFAULT_SPECIFIC_ENERGY_WH_PER_KG, *,
                        regen: bool = True) -> float:
        e = self.E_elec_weighted_J if regen else self.E_elec_noregen_weighted_J
        return float(battery_mass_kg(e, specific_energy_Wh_per_kg))

    @staticmethod
    def energy_columns(regen: bool = True) -> tuple[str, str]:
        """The keys of ``table``'s energy per stride and on the day: with regeneration, or without."""
        return ("E_elec_J", "E_elec_day_J") if regen else ("E_elec_noregen_J", "E_elec_noregen_day_J")

    def table(self, *, regen: bool = True) -> list[dict]:
        """The robustness table: one row per condition (weight, energy per stride and per day, each
        ratio, the worst ratio and its constraint, feasible). ``regen=False``: the energy without
        regeneration (``E_elec_noregen_J``, ``E_elec_noregen_day_J``) in place of ``E_elec_J`` and
        ``E_elec_day_J``, as a battery that takes no charge back counts it."""
        e, e_day = self.energy_columns(regen)
        rows = []
        for name, w in zip(self.names, self.weights):
            m = self.conditions[name]
            ratios = {k: m[k] for k in self.constraints}
            worst = max(ratios, key=lambda k: (math.inf if math.isnan(ratios[k]) else ratios[k]))
            rows.append({"condition": name, "weight": w, e: m[e], e_day: w * m[e],
                         **ratios, "worst_ratio": ratios[worst], "worst_constraint": worst, "feasible": m["feasible"]})
        return rows

    def format_table(self, *, regen: bool = True) -> str:
        """The robustness table as text (one line per condition); ``regen`` as ``table``'s."""
        short = {"speed_ratio": "speed", "rms_torque_ratio": "rms_T", "peak_current_ratio": "I_peak",
                 "voltage_ratio": "U", "winding_temperature_ratio": "heat", "gearbox_torque_ratio": "gb_T",
                 "gearbox_peak_torque_ratio": "gb_Tpk"}
        e, e_day = self.energy_columns(regen)
        head = (f"  {'condition':18s} {'strides/d':>9s} {'E_elec J' if regen else 'E nreg J':>9s} {'J/day':>9s} "
                + " ".join(f"{short[k]:>7s}" for k in self.constraints) + "  feasible")
        lines = [head]
        for r in self.table(regen=regen):
            mark = "  <- binding" if r["condition"] == self.binding_condition else ""
            lines.append(f"  {r['condition']:18s} {r['weight']:9.4g} {r[e]:9.4g} {r[e_day]:9.4g} "
                         + " ".join(f"{r[k]:7.3f}" for k in self.constraints)
                         + f"  {'yes' if r['feasible'] else 'NO':>8s}{mark}")
        return "\n".join(lines)


def aggregate(per_condition: Mapping[str, Mapping[str, float]], weights: Mapping[str, float],
              constraints: tuple[str, ...] = quantities.CONSTRAINTS) -> SetMetrics:
    """The aggregates of per-condition metrics (name -> metric keys), conditions in mapping order;
    ``constraints``: the ratios that decide the binding condition (a catalog drive adds its own)."""
    names = tuple(per_condition)
    w = np.array([weights[n] for n in names], np.float64)
    col = {k: np.array([float(per_condition[n][k]) for n in names]) for k in constraints}
    b = int(binding_index(col))
    worst = {k: col[k][b] for k in constraints}
    return SetMetrics(
        names=names, weights=tuple(float(x) for x in w), conditions={n: dict(per_condition[n]) for n in names},
        E_elec_weighted_J=float(weighted_sum([per_condition[n]["E_elec_J"] for n in names], w)),
        E_elec_noregen_weighted_J=float(weighted_sum([per_condition[n]["E_elec_noregen_J"] for n in names], w)),
        feasible=bool(feasible_all([bool(per_condition[n]["feasible"]) for n in names])),
        binding_condition=names[b],
        binding_constraint=max(worst, key=lambda k: math.inf if math.isnan(worst[k]) else worst[k]),
        constraints=tuple(constraints),
    )


def evaluate_set(design: model.Design, motor, gait_set: GaitSet,
                 options: model.ModelOptions = model.ModelOptions(), *, gearing=None) -> SetMetrics:
    """One design in every condition (``model.evaluate`` each, float64) and the aggregates.

    With ``gearing`` (a catalog drive, ``mgdb`` ``drive``) each condition is ``model.evaluate_drive``:
    its feasibility includes the gearbox limits (and the winding temperature with
    ``options.thermal_limit``), and the drive's metrics join each condition's keys.
    """
    per = {}
    constraints = quantities.CONSTRAINTS
    for c in gait_set.conditions:
        if gearing is None:
            m, extra = model.evaluate(design, motor, c.gait, options), {}
        else:
            m, dm = model.evaluate_drive(design, motor, gearing, c.gait, options)
            extra = {k: float(v) for k, v in dm._asdict().items()}
        per[c.name] = {k: (bool(v) if k == "feasible" else float(v)) for k, v in m._asdict().items() if k != "valid"}
        per[c.name] |= extra
    if gearing is not None:
        constraints = drive_constraints(options, [per[n]["winding_temperature_ratio"] for n in gait_set.names])
    return aggregate(per, dict(zip(gait_set.names, gait_set.weights)), constraints)


def drive_constraints(options: model.ModelOptions, heat) -> tuple[str, ...]:
    """A catalog drive's limit ratios (as ``model.drive_feasible``): eqs. (8)–(11), the winding
    temperature in place of the RMS limit with ``thermal_limit`` where ``heat`` (its ratios) is
    known (nan: no thermal data), and the gearbox's continuous and peak torque."""
    known = not np.any(np.isnan(np.asarray(heat, float)))
    rms = "winding_temperature_ratio" if options.thermal_limit and known else "rms_torque_ratio"
    return tuple(rms if k == "rms_torque_ratio" else k for k in quantities.CONSTRAINTS) + (
        "gearbox_torque_ratio", "gearbox_peak_torque_ratio")


def _evaluate_stacked(design, motor, gaits, options):
    per_gait = jax.vmap(model.evaluate, in_axes=(None, None, 0, None))
    return jax.vmap(per_gait, in_axes=(0, None, None, None), out_axes=1)(design, motor, gaits, options)


_evaluate_stacked_jit = jax.jit(_evaluate_stacked, static_argnums=3)
#: A catalog drive in every condition of ``GaitSet.stacked()``: (Metrics, DriveMetrics), leaves (C,).
evaluate_drive_stacked = jax.jit(jax.vmap(model.evaluate_drive, in_axes=(None, None, None, 0, None)),
                                 static_argnums=4)


@in_float64
def evaluate_stacked(design: model.Design, motor, stacked: Gait,
                     options: model.ModelOptions = model.ModelOptions()) -> model.Metrics:
    """Metrics of a batch of designs (leading axis B) in every condition of ``GaitSet.stacked()``
    at once, float64: leaves (C, B). One compilation, vmapped over designs and conditions."""
    return _evaluate_stacked_jit(design, motor, stacked, options)

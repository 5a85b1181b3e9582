"""One description of a design space: drives × ratio × springs × conditions, one TOML schema.

``SweepSpec`` is what every kind of sweep is made from: the drives (the paper's motors with an
ideal gearbox whose ratio ``n`` is an axis, or MGDB motor–gearbox pairs whose n = r_g·r_s follows
a ``stage_ratio`` axis), the spring axes, the conditions (one gait, or a gait set of weighted
conditions), the model options, the objective and the reduction. Its ``kind`` is derived:
``plain``, ``set``, ``drives`` or ``drives_set``.

The schema (docs: architecture) has tables ``[drives]``, ``[conditions]``, ``[axes]``,
``[objective]``, ``[reduce]``, ``[model]``, ``[run]``. Today's spellings are aliases of it and
keep working: a grid spec's top-level ``motors``, ``motors_files``, ``regen``, ``reduce = [...]``
and ``[gait]``; a drive spec's top-level ``catalog``, ``motor_filter``, ``gearbox_filter``,
``stage_efficiency``, ``objective``, ``max_energy_J``. A value given twice (two spellings, or the
spec and the command line, or the spec and the set file) with different values is refused with
one line naming both: the subject's mass is never silently replaced.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any


from ankle_jax.physics import gait as gait_mod
from ankle_jax.physics import catalog as catalog_mod
from ankle_jax.physics import gaitset as gaitset_mod
from ankle_jax.physics import model
from ankle_jax.errors import InputError, quote, read_toml
from ankle_jax.space import _spec
from ankle_jax.space._drives import DriveSpec

KINDS = ("plain", "set", "drives", "drives_set")
#: Objectives each kind of sweep can minimize today (``[objective] metric``).
OBJECTIVES = {"paper": ("E_elec_J", "E_elec_noregen_J", *_spec.PEAK_OBJECTIVES, *_spec.DAY_MASS_OBJECTIVES),
              "catalog": ("E_elec_J", "actuator_mass_kg")}

_TOP = {"topology", "drives", "conditions", "axes", "objective", "reduce", "model", "run", "chunk_drives",
        # aliases (today's spellings)
        "motors", "motors_files", "catalog", "motor_filter", "gearbox_filter", "stage_efficiency", "pairs",
        "regen", "max_energy_J", "gait"}
_DRIVE_KEYS = {"motors", "motors_files", "catalog", "motor_filter", "gearbox_filter", "pairs", "stage_efficiency"}
_COND_KEYS = {"gait", "gait_set", "strides", "strides_per_day", "feasible_at", "mass", "stride_time", "harmonics",
              "samples"}
_OBJ_KEYS = {"metric", "over", "max_energy_J", "max_energy_Wh_per_day"}
#: The front a sweep over catalog drives can keep per drive and stage ratio (either order).
FRONT = ("E_elec_J", "actuator_mass_kg")
_REDUCE_KEYS = {"axes", "keep", "front_size"}
#: Points kept per (drive, stage ratio) front unless [reduce] front_size says otherwise.
FRONT_SIZE = 32
#: [gait] keys that a gait set takes as its defaults (per condition unless the set gives its own).
_SET_DEFAULTS = ("mass", "harmonics", "samples")


@dataclasses.dataclass(frozen=True)
class Conditions:
    """The walking a sweep is for: ``gait`` (gait.load's keyword arguments) or a gait set.

    ``gait_set``: a shipped set's name or a TOML path; ``given``: the [gait] keys given
    explicitly (mass, harmonics, samples), which the set takes as defaults for every condition.
    """

    gait: dict[str, Any]
    gait_set: str | None = None
    given: dict[str, Any] = dataclasses.field(default_factory=dict)
    strides: str | None = None  # a strides file (``gait import``): one condition per stride, weight N/S
    strides_per_day: float = gaitset_mod.STRIDES_PER_DAY  # N: the day of a strides file

    @property
    def set_path(self) -> str | None:
        """The file the conditions come from (a strides file or a gait-set TOML), None for a shipped set or one gait."""
        path = self.strides or (self.gait_set if self.gait_set not in (None, *gaitset_mod.BUILTIN_SETS) else None)
        return None if path is None else str(Path(path).resolve())

    def load_set(self, *, force: bool = False) -> gaitset_mod.GaitSet:
        """The gait set, every condition loaded (the spec's mass etc. as its defaults)."""
        if self.strides is not None:  # the spec's samples whether given or not, as for one gait
            try:
                return gaitset_mod.load(self.strides, force=force, strides_per_day=self.strides_per_day,
                                        defaults={**self.given, "samples": self.given.get("samples", self.gait["samples"])})
            except InputError as e:
                raise InputError(f"conditions.{e.field}" if e.field in _SET_DEFAULTS else e.field, e.message) from None
        try:
            return gaitset_mod.load(self.gait_set, force=force, defaults=self.given)
        except InputError as e:
            raise InputError("conditions.gait_set" if e.field == "gait_set" else e.field,
                             e.message if e.field == "gait_set" else f"{self.gait_set}: {e.message}") from None

    def load_gait(self, *, force: bool = False) -> gait_mod.Gait:
        g = self.gait
        return gait_mod.load(g["source"], mass=g["mass"], stride_time=g["stride_time"], harmonics=g["harmonics"],
                             samples=g["samples"], force=force)


@dataclasses.dataclass(frozen=True)
class SweepSpec:
    """A validated design space and what to do with it (one for every kind of sweep)."""

    drives: str  # "paper" | "catalog"
    conditions: Conditions
    grid: _spec.GridSpec | None = None  # paper drives: motors, n and spring axes, options, reduction, run
    drive: DriveSpec | None = None  # catalog drives: pairs or filters, stage ratios, springs, objective
    # "argmin" | "front": the (E_elec_J, actuator_mass_kg) front per drive and ratio (catalog drives and
    # stage ratio, or a paper motor and n: the paper's motors as ideal-gearbox drives of the drive engine)
    # | "all": catalog drives reduced over no axis (``[reduce] axes = []``), every design stored
    keep: str = "argmin"
    front_size: int = FRONT_SIZE  # points kept per front (a longer one keeps its lowest-energy points, flagged)
    source: dict = dataclasses.field(default_factory=dict)

    @property
    def kind(self) -> str:
        many = self.conditions.gait_set is not None or self.conditions.strides is not None
        return ("set" if many else "plain") if self.drives == "paper" else ("drives_set" if many else "drives")

    @property
    def options(self) -> model.ModelOptions:
        return (self.grid or self.drive).options

    @classmethod
    def from_dict(cls, doc: dict, *, base_dir: str | Path | None = None, gait_set: str | None = None,
                  mass: float | None = None) -> "SweepSpec":
        """Validate a parsed TOML document; ``gait_set`` and ``mass`` as the command line gives them."""
        return _from_dict(doc, None if base_dir is None else Path(base_dir), gait_set, mass)

    @classmethod
    def load(cls, path: str | Path, *, gait_set: str | None = None, mass: float | None = None) -> "SweepSpec":
        """Read and validate a spec file (paths in it relative to its folder)."""
        return _from_dict(read_toml(path, "spec"), Path(path).resolve().parent, gait_set, mass)


def _table(doc: dict, key: str, allowed: set) -> dict:
    t = doc.get(key, {})
    if not isinstance(t, dict):
        raise InputError(key, "must be a table")
    for k in t:
        if k not in allowed:
            raise InputError(f"{key}.{k}", f"unknown key (known: {', '.join(sorted(allowed))})")
    return t


def _merge(out: dict, key: str, value, where: str, seen: dict) -> None:
    """Set ``out[key]`` from one spelling; the same key from another with another value is refused."""
    if key in out and out[key] != value:
        raise InputError(where, f"given twice with different values: {quote(value)} here and {quote(out[key])} "
                                f"in {seen[key]}")
    out[key], seen[key] = value, where


def _from_dict(doc: dict, base: Path | None, cli_set: str | None, cli_mass: float | None) -> SweepSpec:
    if not isinstance(doc, dict):
        raise InputError("spec", "must be a table")
    for k in doc:
        if k not in _TOP:
            raise InputError(k, f"unknown key (known: {', '.join(sorted(_TOP))})")
    seen: dict[str, str] = {}
    drives: dict[str, Any] = {}
    for k, v in _table(doc, "drives", _DRIVE_KEYS).items():
        _merge(drives, k, v, f"drives.{k}", seen)
    for k in _DRIVE_KEYS & set(doc):
        _merge(drives, k, doc[k], k, seen)
    catalog = bool({"catalog", "motor_filter", "gearbox_filter", "pairs", "stage_efficiency"} & set(drives))
    if catalog and {"motors", "motors_files"} & set(drives):
        k = "motors" if "motors" in drives else "motors_files"
        raise InputError(seen[k], "paper motors and catalog drives do not mix: give either motors / motors_files "
                                  "or catalog / motor_filter / gearbox_filter / pairs")

    cond = _table(doc, "conditions", _COND_KEYS)
    gait_doc = doc.get("gait", {})
    if not isinstance(gait_doc, dict):
        raise InputError("gait", "must be a table")
    gait_in: dict[str, Any] = {}
    for k, v in gait_doc.items():
        _merge(gait_in, k, v, f"gait.{k}", seen)
    strides = cond.get("strides")
    if strides is not None:
        if not (isinstance(strides, str) and strides):
            raise InputError("conditions.strides", "must be the path of a strides file (ankle-jax gait import)")
        if "gait_set" in cond or cli_set is not None:
            raise InputError("conditions.strides", "give either a gait set or a strides file")
        strides = str(Path(strides) if base is None or Path(strides).is_absolute() else (base / strides).resolve())
    per_day = cond.get("strides_per_day", gaitset_mod.STRIDES_PER_DAY)
    if "strides_per_day" in cond and strides is None:
        raise InputError("conditions.strides_per_day", "only with conditions.strides (a gait set's conditions give "
                                                       "their own strides per day)")
    per_day = gaitset_mod.check_strides_per_day(per_day, "conditions.strides_per_day")
    if cond.get("feasible_at", "worst") != "worst":
        raise InputError("conditions.feasible_at", "a sweep is feasible at the worst stride only ('worst'); "
                                                   "evaluate a design with --feasible-at for a percentile")
    for k, v in cond.items():
        if k not in ("gait_set", "strides", "strides_per_day", "feasible_at"):
            _merge(gait_in, "source" if k == "gait" else k, v, f"conditions.{k}", seen)
    if cli_mass is not None:
        _merge(gait_in, "mass", float(cli_mass), "--mass", seen)
    set_src = cond.get("gait_set")
    if set_src is not None and not (isinstance(set_src, str) and set_src):
        raise InputError("conditions.gait_set", "must be a shipped set's name or a path")
    if cli_set is not None:
        if set_src is not None and _set_path(set_src, base) != _set_path(cli_set, None):
            raise InputError("--gait-set", f"given twice with different values: {quote(cli_set)} here and "
                                           f"{quote(set_src)} in conditions.gait_set")
        set_src = cli_set
    elif set_src is not None:
        set_src = _set_path(set_src, base)
    if set_src is not None or strides is not None:
        for k in ("source", "stride_time"):
            if k in gait_in:
                raise InputError(seen[k], "not with a gait set or strides: each condition (stride) has its own gait "
                                          "and stride time")
    try:
        gait = _spec.parse_spec_gait(gait_in, base)
    except InputError as e:
        raise InputError(seen.get(e.field.removeprefix("gait."), e.field), e.message) from None
    given = {k: gait[k] for k in _SET_DEFAULTS if k in gait_in}
    conditions = Conditions(gait=gait, gait_set=set_src, given=given, strides=strides, strides_per_day=per_day)
    set_src = set_src or strides  # below: many conditions

    obj: dict[str, Any] = {}
    if isinstance(doc.get("objective"), str):  # a drive spec's objective = "..."
        _merge(obj, "metric", doc["objective"], "objective", seen)
    else:
        for k, v in _table(doc, "objective", _OBJ_KEYS).items():
            _merge(obj, k, v, f"objective.{k}", seen)
    if "max_energy_J" in doc:
        _merge(obj, "max_energy_J", doc["max_energy_J"], "max_energy_J", seen)
    if "regen" in doc:
        if not isinstance(doc["regen"], bool):
            raise InputError("regen", "must be true or false")
        _merge(obj, "metric", "E_elec_J" if doc["regen"] else "E_elec_noregen_J", "regen", seen)
    metric = obj.get("metric", "E_elec_J")
    if metric == "battery_mass_kg":
        raise InputError(seen.get("metric", "objective.metric"),
                         f"the battery's mass is the day's energy at {gaitset_mod.DEFAULT_SPECIFIC_ENERGY_WH_PER_KG:g} "
                         "Wh/kg, so its designs are the energy's: give metric = 'E_elec_J' (best states the battery), "
                         "or 'system_mass_kg' for the actuator and battery together")
    allowed = OBJECTIVES["catalog" if catalog else "paper"]
    if metric not in allowed:
        raise InputError(seen.get("metric", "objective.metric"),
                         f"{metric!r} is not an objective of a sweep over {'catalog' if catalog else 'paper'} "
                         f"drives (one of {', '.join(allowed)})")

    over = _over(obj, metric, set_src is not None, seen)

    red, keep, front_size = doc.get("reduce", []), "argmin", FRONT_SIZE
    # reduce.axes given (even empty), or left out: a kind that reduces over every spring axis takes
    # those or nothing, and an empty list (reduce nothing) is refused there, not ignored
    red_field = ("reduce.axes" if "axes" in red else None) if isinstance(red, dict) else "reduce" if "reduce" in doc \
        else None
    if isinstance(red, dict):
        _table(doc, "reduce", _REDUCE_KEYS)
        keep = red.get("keep", "argmin")
        if keep != "argmin" and not (isinstance(keep, list) and len(keep) == 3 and keep[0] == "front"
                                     and sorted(keep[1:]) == sorted(FRONT)):
            raise InputError("reduce.keep", f"'argmin' or [\"front\", \"{FRONT[0]}\", \"{FRONT[1]}\"], got {keep!r}")
        keep = "front" if keep != "argmin" else keep
        front_size = red.get("front_size", FRONT_SIZE)
        if "front_size" in red and keep != "front":
            raise InputError("reduce.front_size", "only with keep = [\"front\", ...]")
        if isinstance(front_size, bool) or not isinstance(front_size, int) or not 1 <= front_size <= 1024:
            raise InputError("reduce.front_size", f"must be an integer in [1, 1024], got {front_size!r}")
        red = red.get("axes", [])
    if "max_energy_J" in obj and set_src is not None:  # over paper and catalog drives alike
        raise InputError(seen["max_energy_J"], "a cap per stride does not apply to a gait set "
                                               "(objective.max_energy_Wh_per_day)")
    if "max_energy_Wh_per_day" in obj:
        cap = obj["max_energy_Wh_per_day"]
        if set_src is None:
            raise InputError(seen["max_energy_Wh_per_day"], "a cap per day needs a gait set (conditions.gait_set)")
        if isinstance(cap, bool) or not isinstance(cap, (int, float)) or not cap > 0:
            raise InputError(seen["max_energy_Wh_per_day"], f"must be a number > 0, got {cap!r}")

    axes = doc.get("axes", {})
    if not isinstance(axes, dict):
        raise InputError("axes", "must be a table")
    if catalog:
        if "n" in axes:
            raise InputError("axes.n", "catalog drives take stage_ratio (n = gearbox ratio x stage ratio)")
        springs_ = [a for a in _spec.SPRING_AXES if a in axes]
        if red_field and isinstance(red, list) and not red and springs_:  # reduce nothing: every design stored
            if keep == "front":
                raise InputError("reduce.keep", "a front is kept over the axes reduced; with reduce.axes = [] "
                                                "every design is stored (leave keep out)")
            for k in ("max_energy_J", "max_energy_Wh_per_day"):
                if k in obj:
                    raise InputError(seen[k], "a cap picks each reduction's optimum; with reduce.axes = [] every "
                                              "design is stored (give the cap to `ankle-jax best --max-energy`)")
            keep = "all"
        elif red_field and (not isinstance(red, list) or len(set(map(str, red))) != len(red)
                            or not set(map(str, red)) <= set(springs_)):  # [] without spring axes: nothing to keep
            raise InputError(red_field, "a sweep over catalog drives reduces over spring axes it sweeps (one "
                                        "optimum or front per drive, stage ratio and value of the others) or over "
                                        f"none (every design stored): give some of "
                                        f"[{', '.join(repr(a) for a in springs_)}], [] or leave it out, got {red!r}")
        kept = tuple(a for a in springs_ if red_field and keep != "all" and a not in red)
        ddoc = dict(drives)
        if "chunk_drives" in doc:
            ddoc["chunk_drives"] = doc["chunk_drives"]
        ddoc.update(axes=dict(axes), model=doc.get("model", {}), objective=metric,
                    gait={k: v for k, v in gait_in.items() if k not in ("source", "stride_time")} if set_src
                    else gait_in)
        if "max_energy_J" in obj:
            ddoc["max_energy_J"] = obj["max_energy_J"]
        if "max_energy_Wh_per_day" in obj:  # the engine's cap is on its objective's energy: J per day here
            ddoc["max_energy_J"] = float(obj["max_energy_Wh_per_day"]) * gaitset_mod.J_PER_WH
        for k in ("topology", "run"):
            if k in doc:
                raise InputError(k, "does not apply to a sweep over catalog drives")
        drive = dataclasses.replace(DriveSpec.from_dict(ddoc, base), kept=kept)
        if over != "weighted":  # the drive engine's names: the worst condition's energy, or one condition's
            if keep != "argmin":
                raise InputError("objective.over", f"over = {over!r} picks each reduction's optimum; "
                                                   + ("a front is of the day's energy against the mass" if keep ==
                                                      "front" else "with reduce.axes = [] every design is stored"))
            drive = dataclasses.replace(drive, objective="E_elec_J_worst" if over == "worst" else f"E_elec_J@{over}")
        return SweepSpec("catalog", conditions, drive=drive, keep=keep, front_size=front_size, source=doc)
    if "stage_ratio" in axes:
        raise InputError("axes.stage_ratio", "paper drives take n (the gear ratio); stage_ratio is for catalog "
                                             "drives")
    cap = _paper_cap(obj, seen, red, keep)
    if metric in _spec.DAY_MASS_OBJECTIVES and set_src is None:
        raise InputError(seen.get("metric", "objective.metric"),
                         f"{metric} is the day's (the springs sized for its heaviest condition): sweep it over a "
                         "gait set (conditions.gait_set); over one gait sweep the energy and rank by mass with "
                         "`ankle-jax best --by actuator_mass_kg`")
    if "chunk_drives" in doc:
        raise InputError("chunk_drives", "applies to sweeps over catalog drives (a grid's chunks: [run] chunk_cells)")
    if keep == "front":
        if metric != "E_elec_J":
            raise InputError(seen.get("metric", "objective.metric"),
                             f"the front kept is of {FRONT[0]} (with regeneration) against {FRONT[1]}; "
                             f"{metric} does not apply to it")
        if over != "weighted":
            raise InputError("objective.over", f"the front kept is of the day's (weighted) energy against the "
                                               f"actuator's mass; over = {over!r} does not apply to it")
        if "run" in doc:
            raise InputError("run", "does not apply to a front over paper drives (a drive file, written by blocks "
                                    "of one motor)")
    gdoc = {k: doc[k] for k in ("topology", "axes", "model", "run") if k in doc}
    gdoc.update({k: drives[k] for k in ("motors", "motors_files") if k in drives})
    gdoc.update(reduce=[] if keep == "front" else red, gait=gait_in)
    gdoc.update({"objective": metric} if metric in _spec.PEAK_OBJECTIVES + _spec.DAY_MASS_OBJECTIVES
                else {"regen": metric == "E_elec_J"})
    if set_src is not None:
        gdoc["gait"] = {k: v for k, v in gait_in.items() if k not in ("source", "stride_time")}
    try:
        grid = _spec.GridSpec.from_dict(gdoc, base_dir=base)
    except InputError as e:
        raise InputError(seen.get(e.field.removeprefix("gait."), e.field), e.message) from None
    grid = dataclasses.replace(grid, source=doc, over=over, max_energy_J=cap)
    if keep == "front":
        _paper_front(grid, red, red_field is not None)
    elif grid.options.thermal_limit:  # the grid engine's argmin: a winding limit it does not model
        _spec.check_thermal(grid, catalog_mod.load_catalog(*grid.motors_files))
    return SweepSpec("paper", conditions, grid=grid, keep=keep, front_size=front_size, source=doc)


def _paper_cap(obj: dict, seen: dict, red, keep: str) -> float:
    """A reduced sweep's cap on the energy over paper drives, in J (per stride; over a set per day), or inf:
    ``max_energy_J`` over one gait, ``max_energy_Wh_per_day`` over a set."""
    given = [k for k in ("max_energy_J", "max_energy_Wh_per_day") if k in obj]
    if not given:
        return math.inf
    field = seen[given[0]]
    if keep == "front":
        raise InputError(field, "a front keeps every energy of its designs; give the cap to `ankle-jax best "
                                "--max-energy`")
    if not red:
        raise InputError(field, "a cap picks each reduction's optimum; a sweep reduced over no axis stores every "
                                "design (give the cap to `ankle-jax best --max-energy`)")
    cap = obj[given[0]]
    if isinstance(cap, bool) or not isinstance(cap, (int, float)) or not cap > 0 or not math.isfinite(cap):
        raise InputError(field, f"must be a number > 0, got {cap!r}")
    return float(cap) * (gaitset_mod.J_PER_WH if given[0] == "max_energy_Wh_per_day" else 1.0)


def _over(obj: dict, metric: str, many: bool, seen: dict) -> str:
    """``[objective] over``, checked against the metric and the conditions: "weighted" (the default for
    an energy), "worst" (the default for a peak, which a day does not sum) or a condition's name (checked
    against the set when it is loaded, before any work)."""
    over = obj.get("over")
    field = seen.get("over", "objective.over")
    if over is not None and (not isinstance(over, str) or not over):
        raise InputError(field, f"'weighted', 'worst' or a condition's name, got {over!r}")
    if over is None or (over == "weighted" and metric not in _spec.PEAK_OBJECTIVES):
        return "worst" if metric in _spec.PEAK_OBJECTIVES and many else "weighted"
    if not many:
        raise InputError(field, "applies to a gait set (conditions.gait_set): one gait is its only condition")
    if metric in _spec.DAY_MASS_OBJECTIVES:
        battery = " and the battery for the weighted day" if "system" in metric else ""
        raise InputError(field, f"{metric} is the day's already (the heaviest condition's springs{battery}): "
                                "leave over out")
    if over == "weighted":
        raise InputError(field, f"{metric} is a peak, which a day does not sum: 'worst' (the day's peak, the "
                                "default) or a condition's name")
    return over


def _paper_front(grid: _spec.GridSpec, red, given: bool) -> None:
    """A front over paper drives runs on the drive engine (each motor a drive with an ideal gearbox,
    its ratio axis n): it reduces over every spring axis, as a sweep over catalog drives does."""
    from ankle_jax.space._drives import MAX_CONFIGS

    springs_ = [a for a in grid.axes if a != "n"]
    if not isinstance(red, list) or not all(isinstance(a, str) for a in red):
        raise InputError("reduce.axes", "must be a list of axis names")
    if given and sorted(red) != sorted(springs_):
        raise InputError("reduce.axes", f"a front is kept over every spring axis of topology {grid.topology}: "
                                        f"give [{', '.join(repr(a) for a in springs_)}] or leave axes out, "
                                        f"got {red!r}")
    n_cfg = math.prod(len(grid.axes[a]) for a in springs_)
    if n_cfg > MAX_CONFIGS:
        raise InputError("axes", f"{n_cfg:.3g} spring configurations, more than {MAX_CONFIGS:.0e} (bounded memory: "
                                 "each keeps its stride's samples); use fewer values")


def _set_path(src: str, base: Path | None) -> str:
    if src in gaitset_mod.BUILTIN_SETS or base is None or Path(src).is_absolute():
        return src
    return str((base / src).resolve())

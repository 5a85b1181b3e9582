"""Refining the best cells of a file of every kind, stored as its ``refined`` group.

Plain cubes (``refine_cube``): for each motor the ``top`` best feasible cells (and, with
``nearly_feasible``, the ``top`` best cells whose largest constraint ratio is within ``slack`` of
1) start one batched ``refinement.refine``; every refined design is re-evaluated with the cube's
exact float64 model and only the feasible ones are stored. Gait-set cubes (``refine_set``): the
day's energy with every condition's limits, optax then the exact pattern search. Drive files
(``refine_drives``): each drive fixed, its stage ratio and springs polished exactly (over a day,
``refinement.refine`` over the set with the drive's gearing).
"""

from __future__ import annotations

import dataclasses
import datetime as _dt
import math
import time
from typing import NamedTuple

import jax
import numpy as np

from ankle_jax._precision import in_float64
from ankle_jax._version import __version__
from ankle_jax.errors import InputError, check_count
from ankle_jax.physics import catalog as catalog_mod
from ankle_jax.physics import model
from ankle_jax.physics.gaitset import GaitSet
from ankle_jax.space import SPRING_AXES
from ankle_jax.store import cube
from ankle_jax.store import dataset as store
from ankle_jax.engine import refinement as rf
from ankle_jax.engine.drive_sweep import evaluate_row
from ankle_jax.workflows._best import (CAP_SLACK, check_by, check_cap, drive_best, drive_context, energy_names,
                                      gearbox_key, of_conditions, set_by_words, set_row, set_row_design, stored_cells,
                                      swept_cap)


class NotStoredError(InputError):
    """The refinement ran but its results could not be written into the cube (``result`` holds them)."""

    def __init__(self, field: str, message: str, result: "RefinedCube"):
        super().__init__(field, message)
        self.result = result


class RefinedCube(NamedTuple):
    """What ``refine_cube`` did: one row per start (motor name, start cell) and the result."""

    path: str
    motors: np.ndarray  # (B,) motor name of each start
    start_index: np.ndarray  # (B,) flat index of each start cell
    result: rf.RefineResult
    objective: rf.Objective
    seconds: float
    stored: bool


def _top(keys: np.ndarray, idx: np.ndarray, k: int):
    if keys.size <= k:
        return keys, idx
    part = np.argpartition(keys, k - 1)[:k]
    return keys[part], idx[part]


def starting_cells(c: cube.Cube, objective: rf.Objective, top: int, *, nearly_feasible: bool = False,
                   slack: float = 0.05, max_energy: float | None = None) -> dict[int, np.ndarray]:
    """Flat indices of the starting cells per motor coordinate (sorted by the stored objective).

    Feasible cells (with ``max_energy``, those whose stored E_elec is at most it): the ``top`` best.
    With ``nearly_feasible`` also the ``top`` best of the other cells whose largest constraint
    ratio is ≤ 1 + slack. Streams the cube in blocks.
    """
    names = [k for k, _ in objective.terms]
    missing = [n for n in names + ["feasible"] if n not in c.metric_names]
    if missing:
        raise InputError("objective", f"metric {missing[0]!r} is not stored in {c.path}")
    needed = sorted(set(names) | {"feasible"} | (set(model.CONSTRAINTS) if nearly_feasible else set())
                    | ({"E_elec_J"} if max_energy is not None else set()))
    motor_axis = list(c.axes).index("motor") if "motor" in c.axes else None
    best: dict[tuple[int, bool], tuple[np.ndarray, np.ndarray]] = {}
    for flat, vals in c.iter_blocks(needed):
        value = np.asarray(objective.value({k: vals[k].astype(np.float64) for k in names}))
        value = np.where(np.isfinite(value), value, np.inf)
        feasible = vals["feasible"].astype(bool) & np.isfinite(value)
        if max_energy is not None:  # the stored float32 energy, with the slack of best's cap
            feasible &= np.asarray(vals["E_elec_J"], np.float64) <= max_energy * (1 + CAP_SLACK)
        groups = np.unravel_index(flat, c.shape)[motor_axis] if motor_axis is not None else np.zeros(flat.size, int)
        kinds = [(True, feasible)]
        if nearly_feasible:
            worst = np.max(np.stack([vals[k] for k in model.CONSTRAINTS]), axis=0)
            kinds.append((False, ~feasible & (worst <= 1.0 + slack) & np.isfinite(value)))
        for kind, sel in kinds:
            for gi in np.unique(groups[sel]):
                s = sel & (groups == gi)
                old_k, old_i = best.get((int(gi), kind), (np.zeros(0), np.zeros(0, np.int64)))
                best[(int(gi), kind)] = _top(np.concatenate([old_k, value[s]]), np.concatenate([old_i, flat[s]]), top)
    out: dict[int, np.ndarray] = {}
    for (gi, kind), (keys, idx) in sorted(best.items(), key=lambda kv: (kv[0][0], not kv[0][1])):
        out[gi] = np.concatenate([out.get(gi, np.zeros(0, np.int64)), idx[np.argsort(keys, kind="stable")]])
    return out


def bounds_of(grid: dict, override: str | rf.Bounds | None) -> tuple[rf.Bounds, dict]:
    """A grid's span per free axis (``grid``: axis -> values, the reduced axes' too; k_s up to inf
    when the grid holds rigid), then ``override`` ("n=50:800,k_s=100:inf" on top of the span, or a
    whole ``Bounds``).

    Returns the bounds and which parameters can move (an axis with a single value cannot).
    """
    spans, movable = {}, {}
    for axis, param in model.PARAM_OF.items():
        vals = np.asarray(grid.get(axis, np.zeros(0)), float)
        vals = vals[~np.isnan(vals)]
        movable[param] = np.unique(vals).size > 1
        if movable[param]:
            finite = vals[np.isfinite(vals)]
            hi = math.inf if np.isinf(vals).any() else float(finite.max())
            spans[axis] = (float(finite.min()), hi)
    b = rf.Bounds(**spans)
    if isinstance(override, rf.Bounds):
        return override, {p: True for p in movable}
    if override:
        b = rf.Bounds.parse(override, b)
        for axis in override.replace(" ", "").split(","):
            movable[model.PARAM_OF[axis.partition("=")[0]]] = True
    return b, movable


def check_storable(path) -> None:
    """Before the work: the file (any kind) can take a 'refined' group now (writable, no sweep's lock)."""
    try:
        cube.check_writable(path)
    except InputError as e:
        raise InputError("cube", f"{e.message}: the refined designs could not be stored "
                                 "(refine with store=False to only compute them)") from None


@in_float64
def refine_cube(path, *, top: int = 8, objective=None, nearly_feasible: bool = False, slack: float = 0.05,
                integer_n: bool = False, gear_ratios=None, bounds: str | rf.Bounds | None = None,
                options: rf.RefineOptions = rf.RefineOptions(), iterations: int = 0, max_energy: float | None = None,
                store: bool = True) -> RefinedCube:
    """Refine the best cells of the cube at ``path``; the feasible results go into its ``refined`` group.

    objective: a metric, {metric: weight}, "a=1,b=0.01" or ``Objective`` (default: the cube's
    battery energy). bounds: beyond the cube's grid span (see ``bounds_of``). integer_n /
    gear_ratios: as ``refinement.refine``. iterations: steps of the exact pattern search after the
    optimizer's exact choice (``refinement.refine``'s ``search``; 0, the default, none, as the
    release's refinement). max_energy: a cap on E_elec, J per stride (``refinement.refine``'s
    ``energy_cap``: the starts under it, a constraint of the optimizer and of every exact check),
    e.g. the least peak power under an energy budget. With ``store`` the cube must be writable and free of a
    sweep's lock (checked before any work); should storing still fail at the end,
    ``NotStoredError`` carries the computed result.
    """
    check_count("top", top)
    if integer_n and gear_ratios is not None:
        raise InputError("gear_ratios", "give either integer_n or gear_ratios, not both")
    if not (math.isfinite(slack) and slack >= 0):
        raise InputError("slack", f"must be a finite number >= 0, got {slack}")
    ratios = None if gear_ratios is None else np.asarray(gear_ratios, float)
    if iterations < 0:
        raise InputError("iterations", f"must be >= 0, got {iterations}")
    check_cap(max_energy, "J per stride")
    if iterations and (integer_n or gear_ratios is not None):
        raise InputError("iterations", "the pattern search moves n continuously: not with integer_n or gear_ratios")
    t0 = time.perf_counter()
    with cube.open(path):
        pass
    if store:
        check_storable(path)
    with cube.open(path) as c:
        max_energy = swept_cap(max_energy, c.meta, "J per stride")  # the sweep's own cap holds for the polish too
        own = c.meta.get("objective") or c.energy  # what the sweep minimized
        obj = rf.Objective.of(objective if objective is not None else own)
        starts_by_motor = starting_cells(c, obj, top, nearly_feasible=nearly_feasible, slack=slack,
                                         max_energy=max_energy)
        flat = np.concatenate(list(starts_by_motor.values())) if starts_by_motor else np.zeros(0, np.int64)
        if flat.size == 0:
            if not c.complete:
                raise c.nothing_found()
            if max_energy is not None:
                raise InputError("max_energy", f"{path} has no feasible cell under {max_energy:g} J per stride to "
                                               "start from")
            hint = "" if nearly_feasible else " (start from nearly feasible cells too)"
            raise InputError("cube", f"{path} has no {'feasible ' if not nearly_feasible else ''}"
                                     f"finished cell to start from{hint}")
        cells = c.designs(flat)
        bounds, movable = bounds_of(c.grid, bounds)
        topology = c.topology
        catalog, gait, model_options = c.catalog(), c.gait(), c.options()
        metric_names = c.metric_names
    names = [str(m) for m in cells["motor"]]
    motors = catalog.subset(sorted(set(names), key=catalog.names.index))
    stacked = jax.tree_util.tree_map(lambda x: x[np.asarray([motors.names.index(m) for m in names])], motors.motors)
    starts = model.Design.from_axes(cells)
    mask = rf.free_mask(topology) & np.array([movable[p] for p in rf.PARAMS])
    res = rf.refine(starts, stacked, gait, options, free=mask, objective=obj, bounds=bounds,
                    model_options=model_options, integer_n=integer_n, gear_ratios=ratios, search=iterations,
                    energy_cap=max_energy)
    elapsed = time.perf_counter() - t0
    if store:
        arrays, attrs = _refined_group(res, names, flat, metric_names, obj, options, bounds, mask, gait, elapsed,
                                       topology=topology, top=top, nearly_feasible=nearly_feasible, slack=slack,
                                       integer_n=integer_n, gear_ratios=ratios, search=iterations,
                                       max_energy=max_energy)
        try:
            cube.write_group(path, "refined", arrays, attrs)
        except InputError as e:
            out = RefinedCube(str(path), np.asarray(names), flat, res, obj, elapsed, False)
            raise NotStoredError("cube", f"refined designs not stored: {e.message}", out) from None
    return RefinedCube(str(path), np.asarray(names), flat, res, obj, elapsed, store)


def _refined_group(res, names, flat, metric_names, obj, options, bounds, mask, gait, elapsed, *, topology, top,
                   nearly_feasible, slack, integer_n, gear_ratios, search=0, max_energy=None):
    """The 'refined' group's arrays (feasible rows only) and attributes."""
    keep = np.flatnonzero(res.feasible)
    out = res.select(keep)
    arrays = {
        "motor": np.asarray(names, dtype=np.str_)[keep],
        **{k: np.asarray(v, np.float64) for k, v in out.design.items()},
        **{m: (out.metrics[m].astype(bool) if m == "feasible" else np.asarray(out.metrics[m], np.float64))
           for m in metric_names},
        "start_flat_index": flat[keep].astype(np.int64),
        "start_objective": out.start_objective, "objective": out.objective, "improvement": out.improvement,
        "start_feasible": out.start_feasible, "source": out.source.astype(np.str_), "smooth_gap": out.smooth_gap,
        "objective_history": out.objective_history, "max_violation_history": out.max_violation_history,
    }
    taus = options.taus()
    attrs = {
        "objective": obj.label, "objective_terms": [list(t) for t in obj.terms], "topology": topology,
        "top": top, "nearly_feasible": nearly_feasible, "slack": slack, "integer_n": integer_n,
        "gear_ratios": [] if gear_ratios is None else gear_ratios.tolist(),
        "bounds": {k: list(getattr(bounds, k)) for k in ("n", "k_s", "k_p", "theta_eq_deg")},
        "free": [p for p, m in zip(rf.PARAMS, mask) if m],
        "refine_options": dataclasses.asdict(options),
        "smooth_max_bound_final": float(taus[-1] * math.log(2 * gait.samples)),
        "starts": int(flat.size), "reported": int(keep.size), "seconds": elapsed,
        "version": __version__, "created": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
    }
    if out.evaluations is not None:  # after the pattern search (a refinement without one stores as before)
        arrays["evaluations"] = np.asarray(out.evaluations, np.int64)
        attrs["search_iterations"] = search
    if max_energy is not None:  # a refinement without a cap stores as before
        attrs["max_energy_J"] = max_energy
    return arrays, attrs


@dataclasses.dataclass(frozen=True)
class SetRefined:
    """One refined start: the grid cell it started from, the refined design and both exact results."""

    motor: str
    start: dict  # n, k_s, k_p, theta_eq_deg
    design: dict
    start_result: object  # gaitset.SetMetrics, float64, every condition
    result: object
    evaluations: int
    energy: str = "E_elec_weighted_J"  # the day's energy refined: the cube's (``energy_names``)

    def day_J(self, result) -> float:
        """``result``'s day energy in the one refined (J/day)."""
        return getattr(result, self.energy)

    @property
    def improvement(self) -> float:
        a, b = self.day_J(self.start_result), self.day_J(self.result)
        return (a - b) / abs(a) if a else 0.0


def _starts(ds, top: int) -> list[dict]:
    """The best ``top`` stored cells feasible in every condition (by the day's energy the cube counts,
    ``energy_names``), per motor."""
    e = np.where(ds["feasible_all"].values, ds[energy_names(ds)[0]].values, np.inf)
    out = []
    for m in range(e.shape[0]):
        flat = np.argsort(e[m].reshape(-1), kind="stable")[:top]
        for f in flat:
            if np.isfinite(e[m].reshape(-1)[f]):
                idx = int(np.ravel_multi_index((m,) + np.unravel_index(f, e.shape[1:]), e.shape))
                out.append(set_row(ds, idx, str(ds["condition"].values[0])))
    return out


@in_float64
def refine_set(ds, gait_set: GaitSet, *, top: int = 4, bounds=None, options=None, iterations: int = 60,
               catalog=None, refine_options=None) -> list[SetRefined]:
    """Refine the best cells of a set sweep for the day's energy with every condition's constraints.

    The starts are each motor's best ``top`` stored cells feasible in every condition; the box is
    the cube's grid span, ``bounds`` on top of it ("k_s=100:inf,..." or a whole ``Bounds``:
    ``bounds_of``), as a plain cube's.
    ``refinement.refine`` over the set: the optax augmented Lagrangian on the smoothed problem (the
    day's Σ_c w_c·E_elec,c, J per day, without regeneration where the cube was swept without it,
    ``energy_names``; the constraints of eqs. (8)–(11) in every condition), the
    exact float64 choice among its candidates (the start included, so never worse), then up to
    ``iterations`` steps of the exact pattern search from the chosen design. Within ``bounds``
    over the topology's free parameters that the grid moves; every result is
    rechecked with ``gaitset.evaluate_set`` in every condition.
    """
    from ankle_jax.physics.gaitset import evaluate_set

    topology = ds.attrs["topology"]
    grid = {cube.axis_of(a): ds[a].values for a in ds["E_elec_weighted_J"].dims if a != "drive"}
    grid |= {cube.axis_of(a): ds[f"grid_{a}"].values for a in ds.attrs["reduced_over"]}
    bounds, movable = bounds_of(grid, bounds)
    options = options or model.ModelOptions()
    catalog = catalog or catalog_mod.load_catalog()
    rows = _starts(ds, top)
    if not rows:
        return []
    day, one = energy_names(ds)
    names = [r["motor"] for r in rows]
    starts = model.Design.make(np.array([r["n"] for r in rows]),
                               **{k: np.array([r.get(k, dflt) for r in rows])
                                  for k, dflt in (("k_s", np.inf), ("k_p", 0.0), ("theta_eq_deg", 0.0))})
    res = rf.refine(starts, catalog.subset(names).motors, gait_set,
                    refine_options or rf.RefineOptions(),
                    free=rf.free_mask(topology) & np.array([movable[p] for p in rf.PARAMS]), objective=one,
                    bounds=bounds, model_options=options, search=iterations)
    out = []
    for i, row in enumerate(rows):
        motor = catalog[row["motor"]]
        start = set_row_design(row)
        final = model.Design.make(float(res.design["n"][i]),
                                  **{k: float(res.design[k][i]) for k in ("k_s", "k_p", "theta_eq_deg")})
        axes = {k: float(v) for k, v in final.to_axes().items() if k in model.free_axes(topology)}
        out.append(SetRefined(row["motor"], {k: row[k] for k in ("n", "k_s", "k_p", "theta_eq_deg") if k in row},
                              axes, evaluate_set(start, motor, gait_set, options),
                              evaluate_set(final, motor, gait_set, options),
                              0 if res.evaluations is None else int(res.evaluations[i]), day))
    return out


def refuse_swept_for(path, swept: str, named: str) -> None:
    """``refine`` minimizes the day's energy: a set cube or drive file swept for another objective
    (``swept``, as ``best --by`` names it; ``named``, as the file does) is refused in one line."""
    raise InputError("cube", f"{path} was swept for {set_by_words(swept)} ({named}), and refine minimizes the "
                             "day's energy: `ankle-jax best` answers the file's objective")


def _drive_starts(path, **kw):
    """``drive_best``'s rows, the refinement's starts; a file with none feasible is refused in one line."""
    best = drive_best(path, **kw)
    if not best.rows:
        raise InputError("cube", f"{path} has no feasible stored design to start from (`ankle-jax best` lists the "
                                 "least overloaded designs)")
    return best


def _drive_box(ds, start: dict, r_g: float, bounds):
    """A drive's box and which of (n, compliance, k_p, θ_eq) move: ``bounds_of`` the file's axes (n =
    r_g times each stage ratio, the springs' configurations), ``bounds`` on top; of those, the ones
    the start's topology has (a series spring where its k_s is finite, a parallel one where its k_p
    > 0). A drive's n follows its stage ratio, within the file's: an n range is refused."""
    if isinstance(bounds, str) and "n" in (part.partition("=")[0].strip() for part in bounds.split(",")):
        raise InputError("bounds", "n does not apply to a drive file: its stage ratio stays within the file's stage "
                                   "ratios (give k_s, k_p or theta_eq_deg ranges)")
    grid = {"n": r_g * np.asarray(ds.ratio.values, np.float64), **store.spring_configs(ds)}
    box, movable = bounds_of(grid, bounds)
    if isinstance(bounds, rf.Bounds):  # a whole box: the file's stage ratios still hold n
        box = dataclasses.replace(box, n=(float(grid["n"].min()), float(grid["n"].max())) if len(ds.ratio) > 1
                                  else rf.Bounds().n)
        movable["n"] = len(ds.ratio) > 1
    has = {"n": True, "compliance": math.isfinite(start["k_s"]), "k_p": start["k_p"] > 0,
           "theta_eq": start["k_p"] > 0}
    return box, np.array([movable[p] and has[p] for p in rf.PARAMS])


@in_float64
def refine_drives(path, *, top: int = 3, objective: str = "E_elec_J", max_energy: float | None = None,
                  bounds=None, iterations: int = 80, options=None) -> list[dict]:
    """Refine the best ``top`` drives of a drive file, each drive (motor, gearbox) fixed and its stage
    ratio and springs moving: one gait, or a gait set (the day's energy, every condition's limits).

    Each drive's best stored cell by ``objective`` (``DRIVE_BY``: E_elec per stride or the actuator
    mass over one gait; over a day the day's energy Σ_c w_c·E_elec,c, J per day), feasible and
    under ``max_energy`` (by default the sweep pass's cap), starts ``refinement.refine`` with the
    drive's gearing (its own limits, and the cap, too): the optax augmented Lagrangian on the smoothed problem
    (``options``: its ``refinement.RefineOptions``), the exact float64 choice among its candidates,
    then up to ``iterations`` steps of the exact pattern search from the chosen design. The stage
    ratio and springs move within the file's axes, as a plain cube's within its grid's span;
    ``bounds`` ("k_p=0:1500,k_s=100:inf" or a ``refinement.Bounds``) on top of them
    (``_drive_box``). Each refined
    design is re-evaluated by ``evaluate_row`` (over a day in every condition); one that fails a
    limit or the cap is reported infeasible and claims nothing, and one no better than its stored
    cell leaves the cell standing. ``improvement``: against the stored cell's value.
    """

    ds, meta = stored_cells(path)
    day = "weights" in meta
    if of_conditions(meta.get("objective")):  # as a set cube swept so
        refuse_swept_for(path, meta["objective"], meta["objective"])
    if day and objective == "E_elec_weighted_J":  # the day's energy by its own name
        objective = "E_elec_J"
    check_by(objective, "objective")
    if day and objective != "E_elec_J":
        raise InputError("objective", f"a drive file over a gait set is refined for the day's energy (E_elec_J, "
                                      f"J per day); {objective} does not apply")
    if max_energy is None and math.isfinite(float(meta.get("max_energy_J", math.inf))):
        max_energy = float(meta["max_energy_J"])  # the pass's own cap holds for the polish too
    best = _drive_starts(path, by=objective, max_energy=max_energy, top=top)
    cat, gait, model_options = drive_context(path)
    eff = meta.get("stage_efficiency", 1.0)
    cap = math.inf if max_energy is None else max_energy
    energy = "E_elec_weighted_J" if day else "E_elec_J"
    name = energy if objective == "E_elec_J" else objective  # the refined value; over a day, J per day
    pairs = [(r["motor"], gearbox_key(r["gearbox"])) for r in best.rows]
    motors, gearing = cat.drives(pairs, stage_efficiency=eff)
    boxes, masks = zip(*(_drive_box(ds, r, float(g), bounds) for r, g in zip(best.rows, gearing.gearbox_ratio)))
    stages = np.asarray(ds.ratio.values, np.float64)
    starts = model.Design.make(np.array([r["n"] for r in best.rows]),
                               **{k: np.array([r[k] for r in best.rows]) for k in SPRING_AXES})
    res = rf.refine(starts, motors, gait, options or rf.RefineOptions(), free=np.stack(masks),
                    objective=objective, bounds=list(boxes), model_options=model_options,
                    gearing=gearing, search=iterations, energy_cap=None if math.isinf(cap) else cap)
    out = []
    for i, start in enumerate(best.rows):
        d = {k: float(v[i]) for k, v in res.design.items()}
        stage = float(np.clip(d["n"] / float(gearing.gearbox_ratio[i]), stages.min(), stages.max()))
        rx = evaluate_row(cat, start["motor"], pairs[i][1], stage, d, gait, model_options,
                          stage_efficiency=eff)  # the recheck (over a day, in every condition)
        rx = {"drive": start["drive"], **rx}
        stored = start["stored"][name]
        good = bool(res.feasible[i]) and rx["feasible"] == 1.0 and rx[energy] <= cap
        source, value = str(res.source[i]), rx[name]
        if good and not value <= stored:
            # not better than the stored cell (a rounding of r_s = n / r_g at the box's end): the cell stands,
            # with its stored value (its re-evaluation may differ in the last digit)
            rx, source, value = {k: v for k, v in start.items() if k not in ("stored", "front_point")}, "start", stored
        gain = (1.0 - value / stored if stored else 0.0) if good else None
        row = {"drive": start["drive"], "objective": name, "start": start, "refined": rx, "feasible": good,
               "start_value": stored, "value": value if good else None, "improvement": gain, "source": source,
               "evaluations": 0 if res.evaluations is None else int(res.evaluations[i])}
        if day:
            row |= {"binding_condition": rx["binding_condition"], "binding_constraint": rx["binding_constraint"]}
        out.append(row)
    return out

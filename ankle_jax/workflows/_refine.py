"""Refining a cube: its best cells polished with gradients, stored as the cube's ``refined`` group.

For each motor of the cube the ``top`` best feasible cells (and, with ``nearly_feasible``, the
``top`` best cells whose largest constraint ratio is within ``slack`` of 1) start one batched
``refinement.refine``; every refined design is re-evaluated with the cube's exact float64 model
and only the feasible ones are stored.
"""

from __future__ import annotations

import dataclasses
import datetime as _dt
import math
import time
from typing import NamedTuple

import jax
import numpy as np

from ankle_jax.store import cube
from ankle_jax.physics import model
from ankle_jax.engine import refinement as rf
from ankle_jax._precision import in_float64
from ankle_jax._version import __version__
from ankle_jax.errors import InputError, check_count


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
                   slack: float = 0.05) -> dict[int, np.ndarray]:
    """Flat indices of the starting cells per motor coordinate (sorted by the stored objective).

    Feasible cells: the ``top`` best. With ``nearly_feasible`` also the ``top`` best of the
    infeasible cells whose largest constraint ratio is ≤ 1 + slack. Streams the cube in blocks.
    """
    names = [k for k, _ in objective.terms]
    missing = [n for n in names + ["feasible"] if n not in c.metric_names]
    if missing:
        raise InputError("objective", f"metric {missing[0]!r} is not stored in {c.path}")
    needed = sorted(set(names) | {"feasible"} | (set(model.CONSTRAINTS) if nearly_feasible else set()))
    motor_axis = list(c.axes).index("motor") if "motor" in c.axes else None
    best: dict[tuple[int, bool], tuple[np.ndarray, np.ndarray]] = {}
    for flat, vals in c.iter_blocks(needed):
        value = np.asarray(objective.value({k: vals[k].astype(np.float64) for k in names}))
        value = np.where(np.isfinite(value), value, np.inf)
        feasible = vals["feasible"].astype(bool) & np.isfinite(value)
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


def bounds_of(c: cube.Cube, override: str | rf.Bounds | None) -> tuple[rf.Bounds, dict]:
    """The cube's grid span per free axis (k_s up to inf when the grid holds rigid), then ``override``
    ("n=50:800,k_s=100:inf" on top of the span, or a whole ``Bounds``).

    Returns the bounds and which parameters can move (an axis with a single value cannot).
    """
    spans, movable = {}, {}
    for axis, param in model.PARAM_OF.items():
        vals = np.asarray(c.grid.get(axis, np.zeros(0)), float)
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
                options: rf.RefineOptions = rf.RefineOptions(), store: bool = True) -> RefinedCube:
    """Refine the best cells of the cube at ``path``; the feasible results go into its ``refined`` group.

    objective: a metric, {metric: weight}, "a=1,b=0.01" or ``Objective`` (default: the cube's
    battery energy). bounds: beyond the cube's grid span (see ``bounds_of``). integer_n /
    gear_ratios: as ``refinement.refine``. With ``store`` the cube must be writable and free of a
    sweep's lock (checked before any work); should storing still fail at the end,
    ``NotStoredError`` carries the computed result.
    """
    check_count("top", top)
    if integer_n and gear_ratios is not None:
        raise InputError("gear_ratios", "give either integer_n or gear_ratios, not both")
    if not (math.isfinite(slack) and slack >= 0):
        raise InputError("slack", f"must be a finite number >= 0, got {slack}")
    ratios = None if gear_ratios is None else np.asarray(gear_ratios, float)
    t0 = time.perf_counter()
    with cube.open(path):
        pass
    if store:
        check_storable(path)
    with cube.open(path) as c:
        obj = rf.Objective.of(objective if objective is not None else ("E_elec_J" if c.regen else "E_elec_noregen_J"))
        starts_by_motor = starting_cells(c, obj, top, nearly_feasible=nearly_feasible, slack=slack)
        flat = np.concatenate(list(starts_by_motor.values())) if starts_by_motor else np.zeros(0, np.int64)
        if flat.size == 0:
            if not c.complete:
                raise c.nothing_found()
            hint = "" if nearly_feasible else " (start from nearly feasible cells too)"
            raise InputError("cube", f"{path} has no {'feasible ' if not nearly_feasible else ''}"
                                     f"finished cell to start from{hint}")
        cells = c.designs(flat)
        bounds, movable = bounds_of(c, bounds)
        topology = c.topology
        catalog, gait, model_options = c.catalog(), c.gait(), c.options()
        metric_names = c.metric_names
    names = [str(m) for m in cells["motor"]]
    motors = catalog.subset(sorted(set(names), key=catalog.names.index))
    stacked = jax.tree_util.tree_map(lambda x: x[np.asarray([motors.names.index(m) for m in names])], motors.motors)
    starts = model.Design.from_axes(cells)
    mask = rf.free_mask(topology) & np.array([movable[p] for p in rf.PARAMS])
    res = rf.refine(starts, stacked, gait, options, free=mask, objective=obj, bounds=bounds,
                    model_options=model_options, integer_n=integer_n, gear_ratios=ratios)
    elapsed = time.perf_counter() - t0
    if store:
        arrays, attrs = _refined_group(res, names, flat, metric_names, obj, options, bounds, mask, gait, elapsed,
                                       topology=topology, top=top, nearly_feasible=nearly_feasible, slack=slack,
                                       integer_n=integer_n, gear_ratios=ratios)
        try:
            cube.write_group(path, "refined", arrays, attrs)
        except InputError as e:
            out = RefinedCube(str(path), np.asarray(names), flat, res, obj, elapsed, False)
            raise NotStoredError("cube", f"refined designs not stored: {e.message}", out) from None
    return RefinedCube(str(path), np.asarray(names), flat, res, obj, elapsed, store)


def _refined_group(res, names, flat, metric_names, obj, options, bounds, mask, gait, elapsed, *, topology, top,
                   nearly_feasible, slack, integer_n, gear_ratios):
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
    return arrays, attrs

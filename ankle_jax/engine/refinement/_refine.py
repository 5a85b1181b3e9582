"""``refine``: the optimization of a batch of starts, then the exact float64 choice per start."""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Sequence
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ankle_jax.physics import gaitset as gaitset_mod
from ankle_jax.physics import model
from ankle_jax._precision import in_float64
from ankle_jax.errors import InputError
from ankle_jax.physics.gait import Gait
from ankle_jax.physics.gaitset import GaitSet
from ankle_jax.physics.motor import Gearing, Motor
from ankle_jax.engine.refinement._optimizer import RefineOptions, Run, _optimize
from ankle_jax.engine.refinement._problem import PARAMS, Bounds, Objective, free_mask, from_unit, natural, to_unit
from ankle_jax.engine.refinement._smooth import Scales


class RefineResult(NamedTuple):
    """Per start (NumPy arrays, leading axis B). Report only rows with ``feasible``."""

    design: dict[str, np.ndarray]  # n, k_s (inf = rigid), k_p, theta_eq_deg of the chosen design
    metrics: dict[str, np.ndarray]  # exact float64 metrics of the chosen design (model.Metrics fields, and
    #                                 model.DriveMetrics for a catalog drive); over a gait set (B, C): each condition
    feasible: np.ndarray  # exact feasibility of the chosen design (over a set: in every condition)
    objective: np.ndarray  # exact objective of the chosen design (over a set: Σ_c w_c·objective_c)
    start_objective: np.ndarray  # exact objective of the start as given
    start_feasible: np.ndarray
    improvement: np.ndarray  # (start − refined) / |start|; ≥ 0 for feasible starts, continuous n
    source: np.ndarray  # which candidate was kept: end, best-iterate, bisection, start, none
    objective_history: np.ndarray  # (B, iterations)
    max_violation_history: np.ndarray  # (B, iterations)
    smooth_gap: np.ndarray  # (B,) final max_j (smoothed − true-max ratio), ≤ τ_end·log(2N)
    objective_name: str
    evaluations: np.ndarray | None = None  # (B,) exact evaluations of the pattern search (``search``), else None

    def select(self, rows) -> "RefineResult":
        take = lambda x: x[rows]  # noqa: E731
        return self._replace(
            design={k: take(v) for k, v in self.design.items()},
            metrics={k: take(v) for k, v in self.metrics.items()},
            **{f: take(getattr(self, f)) for f in ("feasible", "objective", "start_objective", "start_feasible",
                                                   "improvement", "source", "objective_history",
                                                   "max_violation_history", "smooth_gap")},
            evaluations=None if self.evaluations is None else take(self.evaluations),
        )


def _exact_one(design, motors, gearing, gait, options):
    if gearing is None:
        return jax.vmap(model.evaluate, in_axes=(0, 0, None, None))(design, motors, gait, options)._asdict()
    m, dm = jax.vmap(model.evaluate_drive, in_axes=(0, 0, 0, None, None))(design, motors, gearing, gait, options)
    return m._asdict() | dm._asdict()


def _exact_impl(design, motors, gait, options, gearing=None):
    return _exact_one(design, motors, gearing, gait, options)


def _exact_stacked_impl(design, motors, gaits, options, gearing=None):
    out = jax.vmap(lambda g: _exact_one(design, motors, gearing, g, options))(gaits)  # (C, B) leaves
    return {k: jnp.moveaxis(v, 0, 1) for k, v in out.items()}


_exact = jax.jit(_exact_impl, static_argnums=3)
_exact_stacked = jax.jit(_exact_stacked_impl, static_argnums=3)


@in_float64
def exact_metrics(design: model.Design, motors: Motor, gait: Gait, options: model.ModelOptions,
                  gearing: Gearing | None = None) -> dict[str, np.ndarray]:
    """Exact float64 metrics of a batch of designs, each with its own motor (NumPy dict).

    ``gearing`` (stacked, one per design): catalog drives, by ``model.evaluate_drive`` (``feasible``
    over all of the drive's limits, the ``model.DriveMetrics`` added).
    """
    g = None if gearing is None else gearing.astype(jnp.float64)
    m = _exact(design.astype(jnp.float64), motors.astype(jnp.float64), gait, options, g)
    return {k: np.asarray(v) for k, v in m.items()}


class _Exact(NamedTuple):
    """The exact float64 judge of a batch of designs: one gait, or every condition of a set."""

    motors: Motor
    gearing: Gearing | None
    gait: Gait  # one stride, or a set's strides stacked (``GaitSet.stacked``)
    weights: np.ndarray | None  # (C,) strides per day over a set, else None
    options: model.ModelOptions
    objective: Objective
    cap: float = np.inf  # on E_elec, J per stride (over a set the day's, J per day): over it is infeasible

    @in_float64
    def __call__(self, design: model.Design) -> tuple[dict, np.ndarray, np.ndarray]:
        """(metrics, feasible, objective): over a set the metrics are (B, C), feasible in every
        condition and the objective Σ_c w_c·objective_c (``gaitset.weighted_sum``); feasible only
        at most ``cap``."""
        if self.weights is None:
            m = exact_metrics(design, self.motors, self.gait, self.options, self.gearing)
            ok = np.asarray(m["feasible"], bool) & (np.asarray(m["E_elec_J"], np.float64) <= self.cap)
            return m, ok, np.asarray(self.objective.value(m), np.float64)
        g = None if self.gearing is None else self.gearing.astype(jnp.float64)
        m = _exact_stacked(design.astype(jnp.float64), self.motors.astype(jnp.float64), self.gait, self.options, g)
        m = {k: np.asarray(v) for k, v in m.items()}
        per = np.moveaxis(np.asarray(self.objective.value(m), np.float64), 1, 0)  # (C, B)
        day = gaitset_mod.weighted_sum(np.moveaxis(np.asarray(m["E_elec_J"], np.float64), 1, 0), self.weights)
        ok = gaitset_mod.feasible_all(np.moveaxis(m["feasible"], 1, 0)) & (day <= self.cap)
        return m, ok, gaitset_mod.weighted_sum(per, self.weights)


def _broadcast_motors(motors: Motor, count: int) -> Motor:
    k_t = jnp.asarray(motors.k_t)
    if k_t.ndim == 0:
        return jax.tree_util.tree_map(lambda x: jnp.broadcast_to(jnp.asarray(x), (count,)), motors)
    if k_t.shape != (count,):
        raise InputError("motors", f"need one motor or {count} stacked motors, got {k_t.shape[0]}")
    return motors


def _masks(free, count) -> np.ndarray:
    if isinstance(free, str):
        return np.broadcast_to(free_mask(free), (count, 4)).copy()
    if isinstance(free, (tuple, list)) and all(isinstance(f, str) for f in free):
        if all(f in model.FREE for f in free):
            if len(free) != count:
                raise InputError("free", f"need one topology per start ({count}), got {len(free)}")
            return np.stack([free_mask(f) for f in free])
        unknown = [f for f in free if f not in PARAMS]
        if unknown:
            raise InputError("free", f"unknown parameter {unknown[0]!r} (choose from {', '.join(PARAMS)})")
        return np.broadcast_to(np.array([p in free for p in PARAMS]), (count, 4)).copy()
    mask = np.asarray(free, bool)
    return np.broadcast_to(mask, (count, 4)).copy()


class _Stage(NamedTuple):
    """One optimization over all rows, with the exact choice per row."""

    chosen: model.Design  # NumPy leaves
    metrics: dict  # exact float64 metrics of the chosen designs
    feasible: np.ndarray
    score: np.ndarray  # exact objective per row, inf where infeasible
    source: np.ndarray  # which candidate was kept per row
    run: Run

    def where(self, take: np.ndarray, other: "_Stage") -> "_Stage":
        """Rows of ``self`` where ``take``, else of ``other``."""
        def pick(a, b):
            a, b = np.asarray(a), np.asarray(b)
            return np.where(take.reshape((-1,) + (1,) * (a.ndim - 1)), a, b)
        return jax.tree_util.tree_map(pick, self, other)


def _stage(z0, mask, lo, hi, motors, scales, gait, smooth_opts, exact: _Exact, ropts, start_exact,
           weights=None, gearing=None, cap=None) -> _Stage:
    """One optimization over all rows, then the exact choice among the candidates per row."""
    u0 = np.clip(np.asarray(to_unit(z0, lo, hi)), 0.0, 1.0)
    u0 = np.where(mask, u0, 0.0)  # fixed parameters are not read from u (log of k_p=0 etc.)
    # the optimizer runs in ropts.dtype (float32 by default: the fast path); everything it returns
    # is cast back, and the designs are rebuilt in float64 from z0 and the bounds
    dt = jnp.dtype(ropts.dtype)
    cast = lambda t: jax.tree_util.tree_map(lambda x: jnp.asarray(x, dt), t)  # noqa: E731
    run = _optimize(cast(jnp.asarray(u0)), cast(z0), jnp.asarray(mask), cast(lo), cast(hi), cast(motors),
                    cast(scales), cast(gait), smooth_opts, exact.objective, ropts, cast(weights), cast(gearing),
                    cast(cap))
    run = jax.tree_util.tree_map(lambda x: np.asarray(x, np.float64), run)
    mask_j = jnp.asarray(mask)
    des = lambda u: from_unit(jnp.asarray(u), z0, mask_j, lo, hi)  # noqa: E731
    start_design = model.Design(n=z0[:, 0], compliance=z0[:, 1], k_p=z0[:, 2], theta_eq=z0[:, 3])
    cands = {"end": des(run.u), "best-iterate": des(run.best_u)}
    ev = {k: exact(d) for k, d in cands.items()}
    # bisection from the start (when exactly feasible) towards the final iterate, in unit coordinates
    u_start, u_end = u0, np.asarray(run.u)
    t_lo, t_hi = np.zeros(len(u0)), np.ones(len(u0))
    anchor = start_exact[1] & ~ev["end"][1]
    if anchor.any():
        for _ in range(ropts.bisection):
            t = 0.5 * (t_lo + t_hi)
            ok = exact(des(u_start + t[:, None] * (u_end - u_start)))[1]
            t_lo, t_hi = np.where(ok, t, t_lo), np.where(ok, t_hi, t)
    t_lo = np.where(anchor, t_lo, 0.0)
    cands["bisection"] = des(u_start + t_lo[:, None] * (u_end - u_start))
    ev["bisection"] = exact(cands["bisection"])
    cands["start"] = start_design
    ev["start"] = start_exact
    names = list(cands)
    obj = np.stack([np.where(ev[k][1], ev[k][2], np.inf) for k in names])
    pick = np.argmin(obj, axis=0)
    rows = np.arange(len(u0))
    chosen = jax.tree_util.tree_map(lambda *xs: np.stack([np.asarray(x) for x in xs])[pick, rows],
                                    *[cands[k] for k in names])
    metrics = {m: np.stack([ev[k][0][m] for k in names])[pick, rows] for m in ev["end"][0]}
    score = obj[pick, rows]
    feasible = np.isfinite(score)
    source = np.where(feasible, np.asarray(names)[pick], "none")
    return _Stage(chosen, metrics, feasible, score, source, run)


def _neighbours(n: np.ndarray, gear_ratios) -> tuple[np.ndarray, np.ndarray]:
    """The admissible gear ratios just below and just above n (integers without a list)."""
    if gear_ratios is not None:
        g = np.unique(np.asarray(gear_ratios, float))
        i = np.clip(np.searchsorted(g, n), 0, len(g) - 1)
        above = g[i]
        below = g[np.clip(np.where(g[i] > n, i - 1, i), 0, len(g) - 1)]
        return below, above
    return np.floor(n), np.ceil(n)


_SEARCH_ROWS = 8  # a pattern search's batch (2 per free parameter) padded: one compilation


def _search(result: _Stage, mask, lo, hi, exact: _Exact, iterations: int) -> tuple[_Stage, np.ndarray]:
    """The exact pattern search (``pattern_search``) from each row's chosen design, in the unit
    coordinates of its box over its free parameters; a point scores its exact objective (inf where
    infeasible, over a set in any condition), so every accepted point is exactly feasible and a row
    is never made worse. Rows without a feasible design are left alone."""
    from ankle_jax.engine.refinement._pattern import pattern_search

    z = np.asarray(natural(result.chosen), np.float64)
    lo, hi = np.asarray(lo, np.float64), np.asarray(hi, np.float64)
    out = {f: np.array(getattr(result, f), copy=True) for f in ("feasible", "score")}
    out["source"] = np.array(result.source, dtype=object)  # "+search" must not be cut to the names' width
    chosen = {f.name: np.array(getattr(result.chosen, f.name), copy=True) for f in dataclasses.fields(model.Design)}
    metrics = {k: np.array(v, copy=True) for k, v in result.metrics.items()}
    evals = np.zeros(len(z), np.int64)
    for b in np.flatnonzero(result.feasible & mask.any(axis=1)):
        one = lambda x: jax.tree_util.tree_map(lambda a: np.broadcast_to(np.asarray(a)[b], (_SEARCH_ROWS,)), x)  # noqa: E731
        judge = exact._replace(motors=one(exact.motors), gearing=None if exact.gearing is None else one(exact.gearing))
        z_b = np.broadcast_to(z[b], (_SEARCH_ROWS, 4))

        def design(us):
            pad = np.concatenate([us, np.repeat(us[-1:], _SEARCH_ROWS - len(us), axis=0)])
            return from_unit(jnp.asarray(pad), jnp.asarray(z_b), jnp.asarray(mask[b]), jnp.asarray(lo[b]),
                             jnp.asarray(hi[b]))

        def score(us):
            _, ok, v = judge(design(us))
            return np.where(ok, v, np.inf)[:len(us)]

        u0 = np.where(mask[b], np.clip(np.asarray(to_unit(z[b], lo[b], hi[b])), 0.0, 1.0), 0.0)
        u, value, evals[b] = pattern_search(score, u0, np.flatnonzero(mask[b]), lo=0.0, hi=1.0, step=0.05,
                                            min_step=1e-4, iterations=iterations)
        if not value < out["score"][b]:  # the chosen design itself re-coded may sit a rounding off a limit
            continue
        m, _, _ = judge(design(u[None, :]))
        d = design(u[None, :])
        for k in chosen:
            chosen[k][b] = np.asarray(getattr(d, k))[0]
        for k in metrics:
            metrics[k][b] = np.asarray(m[k])[0]
        out["score"][b] = value
        out["source"][b] = f"{out['source'][b]}+search"
    out["source"] = np.array([str(x) for x in out["source"]], dtype=str)
    return result._replace(chosen=model.Design(**chosen), metrics=metrics, **out), evals


def _boxes(bounds, count) -> tuple[np.ndarray, np.ndarray]:
    """(B, 4) lower and upper ends of the optimizer's box: one ``Bounds`` for all, or one per start."""
    if isinstance(bounds, Bounds):
        lo, hi = bounds.box()
        return np.broadcast_to(lo, (count, 4)).copy(), np.broadcast_to(hi, (count, 4)).copy()
    bounds = list(bounds)
    if len(bounds) != count or not all(isinstance(b, Bounds) for b in bounds):
        raise InputError("bounds", f"need one Bounds or one per start ({count}), got {len(bounds)}")
    boxes = [b.box() for b in bounds]
    return np.stack([b[0] for b in boxes]), np.stack([b[1] for b in boxes])


@in_float64
def refine(
    starts: model.Design,
    motors: Motor,
    gait: Gait | GaitSet,
    options: RefineOptions = RefineOptions(),
    *,
    free: str | Sequence[str] | np.ndarray = "sea_ups",
    objective: Objective | str | dict | None = None,
    bounds: Bounds | Sequence[Bounds] = Bounds(),
    model_options: model.ModelOptions = model.ModelOptions(),
    integer_n: bool = False,
    gear_ratios: Sequence[float] | np.ndarray | None = None,
    gearing: Gearing | None = None,
    search: int = 0,
    energy_cap: float | None = None,
) -> RefineResult:
    """Refine a batch of starting designs (1-D leaves, B of them); see the module note.

    motors: one Motor or B stacked motors (one per start). gait: one stride, or a ``GaitSet``
    (one sample count in every condition): then the objective is the day's Σ_c w_c·objective_c
    (J per day for E_elec_J) and the constraints hold in every condition, smoothed while
    optimizing and exactly at the end. gearing: B stacked ``Gearing`` of catalog drives
    (design.n = r_g·r_s): the drive's own limits (``model.drive_feasible``) join the constraints
    and the exact judge is ``model.evaluate_drive``. free: a topology name (its ``model.FREE``
    parameters), a tuple of B topology names, a tuple of PARAMS names, or a (B, 4) bool mask.
    objective: metric name, {metric: weight}, "a=1,b=0.01" or Objective. bounds: one box, or one
    per start. model_options: the exact model of the re-evaluation (the optimizer uses the same
    with ``options.switch_width`` if that is wider). integer_n / gear_ratios: round n to integers
    or to the nearest available ratios below and above, re-optimizing the rest at each. search:
    after the exact choice, up to this many steps of the exact pattern search (``pattern_search``)
    from each chosen design, in its box over its free parameters (continuous n only). energy_cap:
    E_elec at most this (J per stride; over a set the day's, J per day), one more constraint of the
    optimizer and of every exact check (a start over it is infeasible, as any design).
    """
    objective = Objective.of(objective)
    if energy_cap is not None and not energy_cap > 0:
        raise InputError("energy_cap", f"must be > 0, got {energy_cap}")
    if gear_ratios is not None:
        gear_ratios = np.asarray(gear_ratios, float)
        if gear_ratios.size == 0 or not np.all(np.isfinite(gear_ratios) & (gear_ratios > 0)):
            raise InputError("gear_ratios", "need a list of finite ratios > 0")
    if objective.masses and gearing is None:
        raise InputError("objective", f"{objective.label}: a mass is an objective of a catalog drive (its gearing "
                                      "holds the motor's and gearbox's mass)")
    if objective.masses and isinstance(gait, GaitSet):
        raise InputError("objective", f"{objective.label}: the actuator's mass for the day is the largest over the "
                                      "conditions, not a weighted sum; refine over a set for an energy")
    if search and (integer_n or gear_ratios is not None):
        raise InputError("search", "the pattern search moves n continuously: not with integer_n or gear_ratios")
    count = int(np.size(starts.n))
    if count == 0:
        raise InputError("starts", "no starting designs")
    starts = jax.tree_util.tree_map(lambda x: jnp.reshape(x, (count,)), starts.astype(jnp.float64))
    motors = _broadcast_motors(motors, count).astype(jnp.float64)
    if gearing is not None:
        gearing = gearing.astype(jnp.float64)
        if np.shape(gearing.gearbox_ratio) != (count,):
            raise InputError("gearing", f"need {count} stacked gearings (one per start), "
                                        f"got {np.shape(gearing.gearbox_ratio)}")
    weights = None
    if isinstance(gait, GaitSet):  # the strides on a condition axis: one compilation for every condition
        gait, weights = gait.stacked(), gait.weights
    mask = _masks(free, count)
    lo, hi = (jnp.asarray(a) for a in _boxes(bounds, count))
    smooth_opts = dataclasses.replace(model_options, switch_width=max(model_options.switch_width, options.switch_width))
    exact = _Exact(motors, gearing, gait, weights, model_options, objective,
                   np.inf if energy_cap is None else float(energy_cap))
    start_exact = exact(starts)
    peak = lambda k: np.asarray(start_exact[0][k]).reshape(count, -1).max(axis=1)  # noqa: E731  (largest condition)
    scales = Scales(jnp.maximum(jnp.asarray(peak("P_mech_peak_W")), 1.0),
                    jnp.maximum(jnp.asarray(peak("P_elec_peak_W")), 1.0))
    stage = functools.partial(_stage, lo=lo, hi=hi, motors=motors, scales=scales, gait=gait, smooth_opts=smooth_opts,
                              exact=exact, ropts=options, weights=weights, gearing=gearing,
                              cap=None if energy_cap is None else jnp.asarray(float(energy_cap)))
    result = stage(natural(starts), mask, start_exact=start_exact)
    runs = [result.run]
    if integer_n or gear_ratios is not None:  # re-optimize the rest at the admissible n below and above
        fixed_mask = mask.copy()
        fixed_mask[:, 0] = False
        best = None
        for n_fix in _neighbours(np.asarray(result.chosen.n), gear_ratios):
            z_fix = np.asarray(natural(result.chosen)).copy()
            z_fix[:, 0] = n_fix
            fixed = model.Design(*(jnp.asarray(z_fix[:, i]) for i in range(4)))
            out = stage(jnp.asarray(z_fix), fixed_mask, start_exact=exact(fixed))
            best = out if best is None else out.where(out.score < best.score, best)
        result = best
        runs.append(best.run)
    evaluations = None
    if search:
        result, evaluations = _search(result, mask, lo, hi, exact, int(search))
    obj = np.asarray(result.score)
    start_obj = np.asarray(start_exact[2])
    feasible = np.asarray(result.feasible, bool)
    return RefineResult(
        design=result.chosen.to_axes(),
        metrics=result.metrics,
        feasible=feasible,
        objective=np.where(feasible, obj, np.nan),
        start_objective=start_obj,
        start_feasible=np.asarray(start_exact[1], bool),
        improvement=np.where(feasible, (start_obj - obj) / np.maximum(np.abs(start_obj), 1e-300), np.nan),
        source=np.asarray(result.source),
        objective_history=np.concatenate([np.asarray(r.objective_history) for r in runs], axis=1),
        max_violation_history=np.concatenate([np.asarray(r.max_violation_history) for r in runs], axis=1),
        smooth_gap=np.asarray(runs[-1].smooth_gap),
        objective_name=objective.label,
        evaluations=evaluations,
    )

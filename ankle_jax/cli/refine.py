"""``ankle-jax refine``: polish the best cells of a cube with gradients (ankle_jax.refine).

For each motor of the cube the K best feasible cells (and, with ``--nearly-feasible``, the K
best cells whose largest constraint ratio is within ``--slack`` of 1) start one batched
refinement; every refined design is re-evaluated with the cube's exact float64 model and only
the feasible ones are written, into the cube's ``refined`` group (cube.write_group).
"""

from __future__ import annotations

import dataclasses
import datetime as _dt
import math
import time

import click
import jax
import numpy as np

from ankle_jax import __version__, cube, model, refine as rf
from ankle_jax.errors import InputError

_AXIS_PARAM = {"n": "n", "k_s": "compliance", "k_p": "k_p", "theta_eq_deg": "theta_eq"}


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
        raise InputError(f"objective: metric {missing[0]!r} is not stored in {c.path}")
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


def bounds_of(c: cube.Cube, override: str | None) -> tuple[rf.Bounds, dict]:
    """The cube's grid span per free axis (k_s up to inf when the grid holds rigid), then --bounds.

    Returns the bounds and which parameters can move (an axis with a single value cannot).
    """
    spans, movable = {}, {}
    for axis, param in _AXIS_PARAM.items():
        vals = np.asarray(c.grid.get(axis, np.zeros(0)), float)
        vals = vals[~np.isnan(vals)]
        movable[param] = np.unique(vals).size > 1
        if movable[param]:
            finite = vals[np.isfinite(vals)]
            hi = math.inf if np.isinf(vals).any() else float(finite.max())
            spans[axis] = (float(finite.min()), hi)
    b = rf.Bounds(**spans)
    if override:
        b = rf.Bounds.parse(override, b)
        for axis in override.replace(" ", "").split(","):
            movable[_AXIS_PARAM[axis.partition("=")[0]]] = True
    return b, movable


def parse_ratios(text: str) -> np.ndarray:
    try:
        vals = np.asarray([float(x) for x in text.split(",") if x.strip()])
    except ValueError:
        raise InputError(f"--gear-ratios: comma-separated numbers, got {text!r}") from None
    if vals.size == 0 or not np.all(np.isfinite(vals) & (vals > 0)):
        raise InputError(f"--gear-ratios: need finite ratios > 0, got {text!r}")
    return vals


def _fmt(v):
    return "inf" if math.isinf(v) else f"{v:.4g}"


@click.command("refine")
@click.argument("cube_path", metavar="CUBE", type=click.Path())
@click.option("--top", "top", type=int, default=8, show_default=True, help="Starting cells per motor.")
@click.option("--objective", default=None, help="Metric to minimize (default: the cube's battery energy).")
@click.option("--weights", default=None, help='Weighted sum to minimize, e.g. "E_elec_J=1,P_elec_peak_W=0.01".')
@click.option("--nearly-feasible", is_flag=True, help="Also start from the best slightly infeasible cells.")
@click.option("--slack", type=float, default=0.05, show_default=True,
              help="Nearly feasible: largest constraint ratio at most 1 + slack.")
@click.option("--integer-n", is_flag=True, help="Restrict the gear ratio to integers.")
@click.option("--gear-ratios", default=None, help="Restrict the gear ratio to these values, e.g. 100,150,231.")
@click.option("--bounds", "bounds_spec", default=None,
              help='Parameter box beyond the grid span, e.g. "n=50:800,k_s=100:inf" (k_s, k_p in N·m/rad, θ in °).')
@click.option("--rounds", type=int, default=rf.RefineOptions.rounds, show_default=True,
              help="Augmented-Lagrangian rounds.")
@click.option("--steps", type=int, default=rf.RefineOptions.steps, show_default=True, help="Adam steps per round.")
def refine_cmd(cube_path, top, objective, weights, nearly_feasible, slack, integer_n, gear_ratios, bounds_spec,
               rounds, steps):
    """Refine the best cells of CUBE with gradients; results go into its 'refined' group."""
    for flag, v in (("--top", top), ("--rounds", rounds), ("--steps", steps)):
        if v < 1:
            raise InputError(f"{flag}: must be >= 1, got {v}")
    if objective is not None and weights is not None:
        raise InputError("--weights: give either --objective or --weights, not both")
    if integer_n and gear_ratios is not None:
        raise InputError("--gear-ratios: give either --integer-n or --gear-ratios, not both")
    if not (math.isfinite(slack) and slack >= 0):
        raise InputError(f"--slack: must be a finite number >= 0, got {slack}")
    if weights is not None and "=" not in weights:
        raise InputError(f"--weights: expected METRIC=WEIGHT pairs, got {weights!r}")
    ratios = parse_ratios(gear_ratios) if gear_ratios is not None else None
    options = rf.RefineOptions(rounds=rounds, steps=steps)
    t0 = time.perf_counter()
    with cube.open(cube_path) as c:
        obj = rf.Objective.of(weights if weights is not None else objective if objective is not None
                              else ("E_elec_J" if c.regen else "E_elec_noregen_J"))
        starts_by_motor = starting_cells(c, obj, top, nearly_feasible=nearly_feasible, slack=slack)
        flat = np.concatenate(list(starts_by_motor.values())) if starts_by_motor else np.zeros(0, np.int64)
        if flat.size == 0:
            hint = "" if nearly_feasible else " (try --nearly-feasible)"
            raise InputError(f"cube: {cube_path} has no {'feasible ' if not nearly_feasible else ''}"
                             f"finished cell to start from{hint}")
        cells = c.designs(flat)
        bounds, movable = bounds_of(c, bounds_spec)
        topology = c.topology
        catalog, gait, model_options = c.catalog(), c.gait(), c.options()
        metric_names = c.metric_names
    names = [str(m) for m in cells["motor"]]
    motors = catalog.subset(sorted(set(names), key=catalog.names.index))
    stacked = jax.tree_util.tree_map(lambda x: x[np.asarray([motors.names.index(m) for m in names])], motors.motors)
    starts = model.Design.make(cells["n"], k_s=cells["k_s"], k_p=cells["k_p"], theta_eq_deg=cells["theta_eq_deg"])
    mask = rf.free_mask(topology) & np.array([movable[p] for p in rf.PARAMS])
    res = rf.refine(starts, stacked, gait, options, free=mask, objective=obj, bounds=bounds,
                    model_options=model_options, integer_n=integer_n, gear_ratios=ratios)
    elapsed = time.perf_counter() - t0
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
        "gear_ratios": [] if ratios is None else ratios.tolist(),
        "bounds": {k: list(getattr(bounds, k)) for k in ("n", "k_s", "k_p", "theta_eq_deg")},
        "free": [p for p, m in zip(rf.PARAMS, mask) if m],
        "refine_options": dataclasses.asdict(options),
        "smooth_max_bound_final": float(taus[-1] * math.log(2 * gait.samples)),
        "starts": int(flat.size), "reported": int(keep.size), "seconds": elapsed,
        "version": __version__, "created": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
    }
    cube.write_group(cube_path, "refined", arrays, attrs)
    _print_table(names, flat, res, obj, elapsed, cube_path)


def _print_table(names, flat, res: rf.RefineResult, obj: rf.Objective, elapsed, path):
    click.echo(f"refined {len(flat)} starts in {elapsed:.1f} s; objective {obj.label}; "
               f"{int(res.feasible.sum())} feasible under the exact model, written to {path}:/refined")
    click.echo(f"{'motor':6s} {'start':>10s} {'refined':>10s} {'impr.':>7s} {'n':>8s} {'k_s':>8s} {'k_p':>8s} "
               f"{'θ_eq°':>6s}  from")
    names = np.asarray(names)
    for m in dict.fromkeys(names):
        rows = np.flatnonzero(names == m)
        ok = rows[res.feasible[rows]]
        if ok.size == 0:
            click.echo(f"{m:6s} {'-':>10s} {'none':>10s}  (no start led to an exactly feasible design)")
            continue
        order = ok[np.argsort(res.objective[ok])][:5]
        for i in order:
            d = {k: float(v[i]) for k, v in res.design.items()}
            click.echo(f"{m:6s} {res.start_objective[i]:10.5g} {res.objective[i]:10.5g} "
                       f"{100 * res.improvement[i]:6.2f}% {d['n']:8.2f} {_fmt(d['k_s']):>8s} {d['k_p']:8.1f} "
                       f"{d['theta_eq_deg']:6.2f}  {res.source[i]}")


COMMANDS = (refine_cmd,)

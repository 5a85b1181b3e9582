"""Chunk planning: the pure per-chunk function of a sweep (chunk id -> NumPy arrays), over one
gait or a gait set.

A chunk is a fixed-shape tile of spring configurations (k_s, k_p, θ_eq) times all motors and
gear ratios, decoded from the tile origin inside jit, so each topology compiles once. The
product of the axes is never materialized. ``make_plan`` builds the jitted chunk function;
``compute_chunk(plan, cid)`` is pure (no file access), so any process can run it.

Over a gait set the plan is one gait's layout (grid, tile, chunk ids) with a tile of
``chunk_cells / C`` cells, so a chunk's memory is about that of one gait's, and a chunk function
that runs the same tile kernel once per condition (``lax.map`` over the stacked strides: one
compilation, C times the work of one gait), then forms the aggregates of ``gaitset``: the
weighted energy Σ w_c·E_c (J per day), feasibility in every condition, and the binding condition
(largest constraint ratio). A reduced set sweep takes the argmin of the *weighted* objective among
designs feasible in every condition, and keeps each condition's metrics at that design.
"""

from __future__ import annotations

import copy
import dataclasses
from collections.abc import Callable

import jax
import jax.numpy as jnp
import numpy as np
from jax.typing import DTypeLike

from ankle_jax import quantities
from ankle_jax.physics import springs
from ankle_jax._precision import in_float64
from ankle_jax.errors import InputError
from ankle_jax.physics.catalog import Catalog
from ankle_jax.physics.gait import Gait
from ankle_jax.physics.gaitset import DEFAULT_SPECIFIC_ENERGY_WH_PER_KG, GaitSet
from ankle_jax.engine.grid._argmin import argmin_feasible, flatten, reduce_exact
from ankle_jax.engine.grid._kernels import (KERNELS, Arrays, _decode, _fast_parts, cell_constraint_peaks, electrical_peaks,
                                     internal_axes, peak_ratios, signal_rows)
from ankle_jax.space import DAY_MASS_OBJECTIVES, PEAK_OBJECTIVES, SPRING_AXES, GridSpec, check_thermal
from ankle_jax.engine.grid._tiles import tile_grid


def choose_tile(spec: GridSpec) -> tuple[int, int, int]:
    """Tile over the internal spring axes (k_s, k_p, θ_eq): ~chunk_cells cells, reduced axes whole."""
    internal = internal_axes(spec)
    sizes = [len(internal[a]) for a in SPRING_AXES]
    per_config = len(spec.motors) * len(internal["n"])
    budget = max(1, spec.chunk_cells // per_config)
    tile = [1, 1, 1]
    for i, a in enumerate(SPRING_AXES):
        if a in spec.reduce:
            tile[i] = sizes[i]
    budget = max(1, budget // int(np.prod(tile)))
    for i in reversed(range(3)):
        if SPRING_AXES[i] in spec.reduce:
            continue
        tile[i] = max(1, min(sizes[i], budget))
        budget = max(1, budget // tile[i])
    return tuple(tile)


@dataclasses.dataclass
class Plan:
    """Everything a chunk needs; ``compute_chunk(plan, cid)`` is pure (no file access). A set plan's
    ``spec`` is the one its tile was chosen for (``chunk_cells / C``)."""

    spec: GridSpec
    grid: dict[str, np.ndarray]  # cube grid axes (storage order, motor first) -> values
    tile: tuple[int, int, int]  # internal spring tile (ts, tp, tq)
    cube_tile: tuple[int, ...]  # tile over the cube's grid axes
    n_chunks: int
    fn: Callable[[np.ndarray], dict]  # jitted: tile origin -> dict of device arrays
    kernel: str
    gait: Gait | GaitSet | None = None  # what the plan was built from, so a remote worker can rebuild it
    catalog: Catalog | None = None
    shard_dir: str | None = None  # absolute; set by ankle_jax.sweep for sharded cubes (chunk writers write there)


def _reduce(metrics: dict, reduce_dims: tuple[int, ...], objective: str):
    """Min of the objective among feasible designs over ``reduce_dims`` of (M, G, ts, tp, tq) arrays.

    Where no design is feasible, the min over all designs (feasible stays False). Returns the
    metrics at the argmin and the argmin's index along each reduced dim.
    """
    best, _ = argmin_feasible(flatten(metrics[objective], reduce_dims), flatten(metrics["feasible"], reduce_dims))
    return _take(metrics, best, reduce_dims), _unravel(best, metrics[objective].shape, reduce_dims)


def _take(metrics: dict, best, reduce_dims):
    """Each metric at the kept cells ``best`` (flat index over ``reduce_dims``)."""
    return {k: jnp.take_along_axis(flatten(v, reduce_dims), best[..., None], axis=-1)[..., 0] for k, v in metrics.items()}


def _unravel(best, shape, reduce_dims):
    return dict(zip(reduce_dims, jnp.unravel_index(best, [shape[d] for d in reduce_dims])))


#: Axis of each grid axis in a tile's metrics (motor, n, k_s, k_p, θ_eq), for the reduction.
DIM_OF = {"n": 1, "k_s": 2, "k_p": 3, "theta_eq_deg": 4}


def is_lazy(spec: GridSpec, kernel: str) -> bool:
    """Reduced E_elec sweeps need only the constraint peaks to pick the argmin; the electrical peak
    and positive part are then computed for the kept designs only (~1.8x less work)."""
    return kernel == "fast" and bool(spec.reduce) and spec.objective == "E_elec_J"


def tile_metrics(origin, tile, arr: Arrays, options, kernel: str, lazy: bool):
    """One tile's metrics (less ``valid``), each (M, G, ts, tp, tq), and the lazy path's signal rows."""
    if lazy:
        met, rows = _fast_parts(origin, tile, arr, options, False)
    else:
        met, rows = KERNELS[kernel](origin, tile, arr, options), None
    m = met._asdict()
    m.pop("valid")
    return {k: v.reshape(v.shape[:2] + tile) for k, v in m.items()}, rows


def kept_cells(idx: dict, kept_shape, reduce_dims, tile) -> tuple[jax.Array, jax.Array, jax.Array]:
    """Signal row, n index and motor index (K,) each of the kept designs, from the argmin's index
    along each reduced dim (``idx``, each of ``kept_shape``) and the kept dims' own positions."""
    keep = [d for d in range(5) if d not in reduce_dims]
    at = {d: jax.lax.broadcasted_iota(jnp.int32, kept_shape, i) for i, d in enumerate(keep)}
    at.update({d: idx[d].astype(jnp.int32) for d in reduce_dims})
    row = at[0] * int(np.prod(tile)) + (at[2] * tile[1] + at[3]) * tile[2] + at[4]
    return row.reshape(-1), at[1].reshape(-1), at[0].reshape(-1)


#: Cells per reduced group from which a reduced E_elec sweep takes the argmin by ``_argmin``
#: (bounds and candidates) rather than from every cell's peaks: measured on 2 cores, 1.9x faster
#: with 260 and 1,000 cells per group, slower with 12 (many tiny groups: the fixed-size checks
#: and bookkeeping outweigh the peaks they save). Both give the same argmin.
PRUNE_MIN_CELLS = 64


def uses_bounds(spec: GridSpec, kernel: str) -> bool:
    """Whether a sweep's chunks take the reduced argmin by ``_argmin`` (a reduced E_elec sweep with
    at least PRUNE_MIN_CELLS designs per group) rather than from every cell's peaks."""
    sizes = {a: len(v) for a, v in internal_axes(spec).items()}
    return is_lazy(spec, kernel) and int(np.prod([sizes[a] for a in spec.reduce])) >= PRUNE_MIN_CELLS


def _lazy_reduced(origin, tile, arr: Arrays, options, reduce, reduce_dims, objective):
    """A reduced E_elec tile by the fast path: the argmin from the closed forms, the peak bounds and
    the candidates checked exactly (``_argmin.reduce_exact``), then every peak of the kept designs."""
    met, _ = _fast_parts(origin, tile, arr, options, False, rows=False, native=True)  # the closed forms (M, C, G)
    spring = _decode(origin, tile, arr)
    rows_of = lambda idx: signal_rows(idx, *spring, arr, options)  # noqa: E731  the rows asked for, only
    best, _ = reduce_exact(met, rows_of, tile, reduce_dims, arr, options, objective)
    M, C, G = met.E_elec_J.shape
    idx = _unravel(best, (M, G) + tuple(tile), reduce_dims)
    shape = best.shape
    row, ig, mi = kept_cells(idx, shape, reduce_dims, tile)
    later = ("peak_current_ratio", "voltage_ratio", "feasible", "P_elec_peak_W", "E_elec_noregen_J")  # kept cells only
    m = {k: v.reshape(M * C, G)[row, ig].reshape(shape) for k, v in met._asdict().items() if k not in later}
    kept_valid = m.pop("valid")
    kept = rows_of(row)
    mot = jax.tree_util.tree_map(lambda v: v[mi], arr.motor)
    ri, ru = peak_ratios(*cell_constraint_peaks(*kept, arr.n[ig]), mot, options)
    m["peak_current_ratio"], m["voltage_ratio"] = ri.reshape(shape), ru.reshape(shape)
    m["feasible"] = (kept_valid & (m["speed_ratio"] <= 1.0) & (m["rms_torque_ratio"] <= 1.0)
                     & (m["peak_current_ratio"] <= 1.0) & (m["voltage_ratio"] <= 1.0))
    pk, ep = electrical_peaks(*kept, arr.n[ig], arr.dt)
    m["P_elec_peak_W"], m["E_elec_noregen_J"] = pk.reshape(shape), ep.reshape(shape)
    m.update({f"argmin_{a}": idx[d].astype(jnp.int32) for a, d in zip(reduce, reduce_dims)})
    return m


#: Aggregate outputs of a set chunk (no condition axis); the per-condition ones are METRIC_NAMES.
AGGREGATES = ("E_elec_weighted_J", "E_elec_noregen_weighted_J", "feasible_all", "binding_condition", "binding_ratio",
              "actuator_mass_day_kg")


def tile_spring_mass(origin, tile, arr: Arrays, options) -> jax.Array:
    """The springs' mass of a tile's configurations in one condition (``springs.spring_mass``: each
    spring sized for its peak stored energy), kg, (ts, tp, tq)."""
    compliance, k_p, theta = _decode(origin, tile, arr)

    def one(c, kp, th):
        load = springs.load_torque(arr.torque, arr.angle, kp, th, kind=options.parallel, smoothing=options.smoothing)
        return springs.spring_mass(load[0], arr.torque[0], c, kp)

    return jax.vmap(one)(compliance, k_p, theta).reshape(tile)


@in_float64
def make_plan(spec: GridSpec, gait: Gait | GaitSet, catalog: Catalog, *, kernel: str = "fast",
              dtype: DTypeLike = jnp.float32) -> Plan:
    """The plan of ``spec`` over one gait, or over every condition of a ``GaitSet`` (``_set_plan``)."""
    check_thermal(spec, catalog)  # a GridSpec built in Python meets the spec's check here
    if isinstance(gait, GaitSet):
        return _set_plan(spec, gait, catalog, kernel, dtype)
    if spec.metric in DAY_MASS_OBJECTIVES or spec.over != "weighted":  # the spec's checks, for a GridSpec of Python
        raise InputError("objective", f"{spec.objective_name} is an objective over a gait set, not one gait")
    arr = Arrays(spec, gait, catalog, dtype)
    tile = choose_tile(spec)
    internal = internal_axes(spec)
    grid = {"motor": np.asarray(spec.motors, dtype=np.str_), **spec.axes}
    itile = {"motor": len(spec.motors), "n": len(internal["n"]), **dict(zip(SPRING_AXES, tile))}
    cube_tile = tuple(itile[a] for a in grid)
    n_chunks = int(np.prod(tile_grid([len(v) for v in grid.values()], cube_tile)))
    options = spec.options
    reduce_dims = tuple(DIM_OF[a] for a in spec.reduce)
    objective = spec.objective
    lazy = is_lazy(spec, kernel)

    prune = uses_bounds(spec, kernel)
    energy, capped = capped_energy(spec)
    after = capped and objective == energy  # the energy's own argmin: the cap then only marks it

    @jax.jit
    def fn(origin):
        if prune:
            m = _lazy_reduced(origin, tile, arr, options, spec.reduce, reduce_dims, objective)
        else:
            m, rows = tile_metrics(origin, tile, arr, options, kernel, lazy)
        if reduce_dims and not prune:
            if capped and not after:  # the least objective among the designs feasible under the cap
                m["feasible"] = m["feasible"] & (m[energy] <= spec.max_energy_J)
            m, idx = _reduce(m, reduce_dims, objective)
            if lazy:
                shape = m[objective].shape
                row, ig, _ = kept_cells(idx, shape, reduce_dims, tile)
                pk, ep = electrical_peaks(*(r[row] for r in rows), arr.n[ig], arr.dt)
                m["P_elec_peak_W"], m["E_elec_noregen_J"] = pk.reshape(shape), ep.reshape(shape)
            m.update({f"argmin_{a}": idx[d].astype(jnp.int32) for a, d in zip(spec.reduce, reduce_dims)})
        if after:
            m["feasible"] = m["feasible"] & (m[energy] <= spec.max_energy_J)
        return m

    return Plan(spec, grid, tile, cube_tile, n_chunks, fn, kernel, gait, catalog)


def capped_energy(spec: GridSpec) -> tuple[str, bool]:
    """(the energy a sweep counts, whether its cap applies): a reduced sweep's designs over
    ``max_energy_J`` are not feasible for it. A cap without a reduction (a GridSpec of Python) is refused."""
    capped = bool(np.isfinite(spec.max_energy_J))
    if capped and not spec.reduce:
        raise InputError("max_energy_J", "a cap picks each reduction's optimum; a sweep reduced over no axis "
                                         "stores every design (give the cap to `ankle-jax best --max-energy`)")
    return spec.energy, capped


def _set_plan(spec: GridSpec, gait_set: GaitSet, catalog: Catalog, kernel: str, dtype: DTypeLike) -> Plan:
    """One gait's layout (a tile of ``chunk_cells / C`` cells) and the set's chunk function:
    tile origin -> (per-condition metrics, each with a leading condition axis; the aggregates)."""
    C = len(gait_set)
    day_objective = _day_objective(spec, gait_set)
    stacked = gait_set.stacked()  # one sample count in every condition
    per_spec = dataclasses.replace(spec, chunk_cells=max(1, spec.chunk_cells // C))
    one = dataclasses.replace(per_spec, over="weighted", max_energy_J=np.inf,  # one gait's layout; its fn unused
                              metric=None if spec.metric in DAY_MASS_OBJECTIVES else spec.metric)
    energy, capped = capped_energy(spec)
    day_energy = "E_elec_weighted_J" if energy == "E_elec_J" else "E_elec_noregen_weighted_J"
    base = make_plan(one, gait_set.gaits[0], catalog, kernel=kernel, dtype=dtype)
    arr0 = Arrays(per_spec, gait_set.gaits[0], catalog, dtype)
    # motor + gearbox mass per motor (the TOML's mass_kg, 0 where it gives none: the springs' alone)
    drive_kg = jnp.asarray(catalog.drives([(m, None) for m in spec.motors])[1].mass, dtype)
    strides = (jnp.asarray(stacked.angle, dtype), jnp.asarray(stacked.torque, dtype), jnp.asarray(stacked.dt, dtype))
    weights = jnp.asarray(gait_set.weights, dtype)
    tile, options = base.tile, spec.options
    reduce_dims = tuple(DIM_OF[a] for a in spec.reduce)
    lazy = is_lazy(spec, kernel)

    @jax.jit
    def fn(origin):
        def one(args):
            arr = copy.copy(arr0)
            arr.angle, arr.torque, arr.dt = args
            return tile_metrics(origin, tile, arr, options, kernel, lazy), tile_spring_mass(origin, tile, arr, options)

        (per, rows), spring = jax.lax.map(one, strides)  # each (C, M, G, ts, tp, tq); spring (C, ts, tp, tq)
        worst = jnp.max(jnp.stack([per[k] for k in quantities.CONSTRAINTS]), axis=0)
        shape = per["E_elec_J"].shape[1:]
        agg = {
            "E_elec_weighted_J": jnp.tensordot(weights, per["E_elec_J"], axes=1),
            "E_elec_noregen_weighted_J": jnp.tensordot(weights, per["E_elec_noregen_J"], axes=1),
            "feasible_all": jnp.all(per["feasible"], axis=0),
            "binding_condition": jnp.argmax(jnp.where(jnp.isnan(worst), jnp.inf, worst), axis=0).astype(jnp.int32),
            "binding_ratio": jnp.max(worst, axis=0),  # the binding condition's largest ratio (NaN: unknown)
            # the springs sized for the heaviest condition, and the motor (+ gearbox) each carries
            "actuator_mass_day_kg": jnp.broadcast_to(
                drive_kg[:, None, None, None, None] + jnp.max(spring, axis=0)[None, None], shape),
        }
        if not reduce_dims:
            return per, agg
        stored, value = day_objective  # an aggregate the chunk stores anyway, or a value of its own
        objective = stored or "objective"
        ok = agg["feasible_all"] & (agg[day_energy] <= spec.max_energy_J) if capped else agg["feasible_all"]
        m = {**agg, "feasible": ok, **({} if stored else {objective: value(per, agg)})}
        m.update({f"{k}@{c}": per[k][c] for k in per for c in range(C)})
        m, idx = _reduce(m, reduce_dims, objective)
        m["feasible_all"] = m.pop("feasible")  # under the cap too, where there is one
        if not stored:
            m.pop(objective)
        per_out = {k: jnp.stack([m.pop(f"{k}@{c}") for c in range(C)]) for k in per}
        if lazy:
            shape = m["E_elec_weighted_J"].shape
            row, ig, _ = kept_cells(idx, shape, reduce_dims, tile)
            n_kept = arr0.n[ig]

            def peaks(r, dt):
                return electrical_peaks(*(x[row] for x in r), n_kept, dt)

            pk, ep = jax.vmap(peaks)(rows, strides[2])  # (C, K)
            per_out["P_elec_peak_W"] = pk.reshape((C,) + shape)
            per_out["E_elec_noregen_J"] = ep.reshape((C,) + shape)
            m["E_elec_noregen_weighted_J"] = jnp.tensordot(weights, per_out["E_elec_noregen_J"], axes=1)
        m.update({f"argmin_{a}": idx[d].astype(jnp.int32) for a, d in zip(spec.reduce, reduce_dims)})
        return per_out, m

    return dataclasses.replace(base, spec=per_spec, fn=fn, gait=gait_set)


def _day_objective(spec: GridSpec, gait_set: GaitSet) -> tuple[str | None, Callable]:
    """What a reduced set sweep minimizes among the designs feasible in every condition: (the name of the
    day's aggregate that it is, or None; its value as a function of a tile's per-condition metrics (C, ...)
    and the day's aggregates): the day's weighted energy (J/day); a metric's largest value over the
    conditions (``over = "worst"``) or one condition's; the actuator's mass for the day; the system mass
    (that and the battery for the day's energy, at ``gaitset.DEFAULT_SPECIFIC_ENERGY_WH_PER_KG``). A
    GridSpec of Python meets the spec's checks here."""
    metric, over, names = spec.objective, spec.over, list(gait_set.names)
    spec.check_over(names)
    if metric in DAY_MASS_OBJECTIVES and over != "weighted":
        raise InputError("objective.over", f"{metric} is the day's already: leave over out")
    if metric in PEAK_OBJECTIVES and over == "weighted":
        raise InputError("objective.over", f"{metric} is a peak, which a day does not sum: 'worst' or a condition")
    per_wh = quantities.J_PER_WH * DEFAULT_SPECIFIC_ENERGY_WH_PER_KG  # J per kg of cells

    def value(per: dict, agg: dict) -> jax.Array:
        if metric == "actuator_mass_kg":
            return agg["actuator_mass_day_kg"]
        if metric == "system_mass_kg":
            return agg["actuator_mass_day_kg"] + jnp.maximum(agg["E_elec_weighted_J"], 0.0) / per_wh
        if over == "weighted":
            return agg["E_elec_weighted_J" if metric == "E_elec_J" else "E_elec_noregen_weighted_J"]
        return jnp.max(per[metric], axis=0) if over == "worst" else per[metric][names.index(over)]

    stored = ("actuator_mass_day_kg" if metric == "actuator_mass_kg" else None if metric == "system_mass_kg"
              or over != "weighted" else "E_elec_weighted_J" if metric == "E_elec_J" else "E_elec_noregen_weighted_J")
    return stored, value


def chunk_origin(plan: Plan, cid: int) -> np.ndarray:
    internal = internal_axes(plan.spec)
    counts = tile_grid([len(internal[a]) for a in SPRING_AXES], plan.tile)
    pos = np.unravel_index(int(cid), counts)
    return np.asarray([p * t for p, t in zip(pos, plan.tile)], dtype=np.int32)


def finish_chunk(plan: Plan, cid: int, raw: dict) -> dict[str, np.ndarray]:
    """Trim a tile's arrays to the grid, drop absent axes: the chunk's storage slab."""
    internal = internal_axes(plan.spec)
    origin = chunk_origin(plan, cid)
    ext = [min(t, len(internal[a]) - o) for a, t, o in zip(SPRING_AXES, plan.tile, origin)]
    present = [a for a in ("n", *SPRING_AXES) if a in plan.spec.axes and a not in plan.spec.reduce]
    out = {}
    for k, v in raw.items():
        v = np.asarray(v)
        full = v.ndim == 5
        dims = ["motor", "n", *SPRING_AXES] if full else ["motor"] + [a for a in ("n", *SPRING_AXES)
                                                                     if a not in plan.spec.reduce]
        sl = tuple(slice(0, ext[SPRING_AXES.index(a)]) if a in SPRING_AXES else slice(None) for a in dims)
        v = v[sl]
        keep = [i for i, a in enumerate(dims) if a == "motor" or a in present]
        v = v.reshape([v.shape[i] for i in keep])
        out[k] = v.astype(np.uint8) if k == "feasible" else v
    return out


@in_float64
def compute_chunk(plan: Plan, cid: int) -> dict[str, np.ndarray]:
    """The pure per-chunk function: chunk id -> {dataset name: NumPy slab} (storage order); a set
    plan's per-condition slabs carry a leading condition axis, followed by the day's aggregates."""
    raw = jax.device_get(plan.fn(chunk_origin(plan, cid)))
    if not isinstance(plan.gait, GaitSet):
        return finish_chunk(plan, cid, raw)
    per, agg = raw
    per_c = [finish_chunk(plan, cid, {k: np.asarray(v)[c] for k, v in per.items()}) for c in range(len(plan.gait))]
    out = {k: np.stack([p[k] for p in per_c]) for k in per_c[0]}
    out |= finish_chunk(plan, cid, {k: np.asarray(v) for k, v in agg.items()})
    out["feasible_all"] = out["feasible_all"].astype(np.uint8)
    return out

"""What ``ankle-jax explore`` shows of a cube: one small, format-independent *exploration table*.

``exploration_table(path)`` reads a plain cube, a gait-set cube or a drive file (one small
reader function per kind below; nothing else in the package's presentation knows a file
format) and returns an ``ExplorationTable``: the points to draw (design axes, label columns
such as the motor, the metrics by their ``quantities`` names), which of them are on the exact
Pareto front of the default objectives, the recommendation of ``best``, the down-sampling rule
that chose the points, the ``ankle-jax evaluate`` command of each point, and the float64 stride
curves (paper eqs. 1–7: joint and spring torque, motor current and voltage, electrical power
U·I) of the front, the recommendation and the designs asked for.

Down-sampling: at most ``max_points`` points. Where the feasible designs are more, the front,
the recommendation and the included designs are kept, and of the others every k-th in storage
order (k the smallest power of two that fits), so the sample is even over the grid and the
same on every run. A plain cube is read work chunk by work chunk (``Cube.iter_blocks``), twice:
once for the front, once for the sample; memory stays at one block plus the sample.
Where nothing is feasible, the table holds the ``CLOSEST`` least overloaded designs (smallest
largest constraint ratio) and says so; a drive file stores only feasible designs, so there its
swept grid is re-evaluated in float64 (``GRID_EVAL`` designs at most) to find them. A drive file
(over one gait or a day, one optimum or the (energy, mass) front per drive and stage ratio) is read
whole only for its cells' energy, mass and feasibility; the rest at the drawn points
(``store.read_cells``).
"""

from __future__ import annotations

import dataclasses
import math
import os

import numpy as np

from ankle_jax import quantities
from ankle_jax.errors import InputError
from ankle_jax.physics import model
from ankle_jax.store import cube
from ankle_jax.workflows._best import TOPOLOGY_NAMES, cell_words

#: at most this many points drawn (the front, the recommendation and the included designs first)
MAX_POINTS = 20_000
#: designs shown where none is feasible: the least overloaded
CLOSEST = 2_000
#: at most this many designs get stride curves (the front thinned evenly along its first objective)
MAX_CURVES = 300
#: at most this many samples per stride curve (every k-th of the gait's samples; peaks stated exactly)
CURVE_SAMPLES = 100
_BLOCK_CELLS = 1 << 20


@dataclasses.dataclass(frozen=True)
class ExplorationTable:
    """The points of an exploration page and what the page says about them (no file format inside).

    ``columns``: name -> (rows,) array for every name in ``axes`` (numeric design axes),
    ``labels`` (categorical: motor, drive, binding condition, ...) and ``metrics`` (numeric, by
    quantity name); ``quantities``: name -> {"label", "unit", "sense"} for each of those;
    ``ids``: the point's id (its flat index in the file, what ``--include`` takes);
    ``nondominated``: on the exact front of ``front`` over every feasible design of the file;
    ``recommended``: row of the recommendation (None: none); ``curves``: row -> stride curves
    (``percent`` per condition, series ``T``, ``T_s``, ``T_l`` in N·m, ``I`` in A, ``U`` in V,
    ``P`` in W, limits ``I_max`` A and ``U_max`` V, exact peaks); ``commands``: per row, the
    ``ankle-jax evaluate`` command that re-evaluates the design.
    """

    path: str
    kind: str  # "cube", "set" or "drives"
    title: str
    summary: str
    axes: tuple[str, ...]
    labels: tuple[str, ...]
    metrics: tuple[str, ...]
    quantities: dict
    columns: dict
    ids: np.ndarray
    nondominated: np.ndarray
    front: tuple[str, str]
    recommended: int | None
    recommendation: str
    feasible: bool  # False: nothing feasible, the rows are the least overloaded designs
    cells: int
    feasible_count: int
    rule: str  # the down-sampling rule applied, one sentence
    curves: dict
    commands: list
    conditions: tuple[str, ...] = ()

    @property
    def rows(self) -> int:
        return len(self.ids)


# --- quantities ----------------------------------------------------------------------------------

def quantity_info(name: str) -> dict:
    """{"label", "unit", "sense", "compact"} of a column, from the registry (``compact``: its few-word
    axis label with the unit, for the parallel coordinates), and "symbol" where it has one (a design
    axis: n, k_s, k_p, θ_eq, r_s) (``<metric>_worst``: the metric's worst condition of a gait set)."""
    if name in quantities.REGISTRY:
        q = quantities.get(name)
        return {"label": q.label, "unit": q.unit, "sense": q.sense, "compact": q.compact,
                **({"symbol": q.symbol} if q.symbol else {})}
    metric, cond = quantities.per_condition(name) or (None, "")
    if metric is not None and cond is None:  # '<metric>_worst'
        q = quantities.get(metric)
        short = q.short or q.symbol or q.label
        return {"label": f"{q.label}, worst condition", "unit": q.unit, "sense": q.sense,
                "compact": f"{short}, worst" + (f" [{q.unit}]" if q.unit else "")}
    label = _LABELS.get(name, name)
    return {"label": label, "unit": "", "sense": "min", "compact": _SHORT.get(name, label)}


_LABELS = {"motor": "motor", "drive": "drive (motor + gearbox)", "gearbox": "gearbox",
           "drive_name": "catalog name (maker, part, description, ratio)",
           "drive_family": "drive family (motor type + gearbox type)",
           "binding_condition": "condition with the largest constraint ratio",
           "binding_limit": "largest constraint ratio's limit"}
#: The label columns' few words on a parallel-coordinates axis
_SHORT = {"drive": "drive", "drive_name": "catalog name", "drive_family": "drive family",
          "binding_condition": "binding condition", "binding_limit": "binding limit"}


def _check_front(objectives, metrics: tuple[str, ...], path) -> tuple[str, str]:
    """The two front objectives, each a metric of the table; else one line naming the ones it has."""
    names = [s.strip() for s in (objectives.split(",") if isinstance(objectives, str) else objectives) if s.strip()]
    if len(names) != 2 or names[0] == names[1]:
        raise InputError("objectives", f"give two different objectives, got {','.join(names) or 'none'}")
    for n in names:
        if n not in metrics:
            raise InputError("objectives", f"{n!r} is not in {path} (it has: {', '.join(metrics)})")
    return names[0], names[1]


def _senses(front) -> tuple[str, str]:
    return tuple(quantity_info(n)["sense"] for n in front)


def _binding_limit(ratios: dict) -> np.ndarray:
    """Per design, the limit of its largest constraint ratio (the constraint that binds)."""
    names = list(ratios)
    stack = np.stack([np.nan_to_num(np.asarray(ratios[n], np.float64), nan=-np.inf) for n in names])
    lim = np.array([quantities.get(n).limit for n in names], dtype=object)
    return lim[np.argmax(stack, axis=0)].astype(str)


# --- down-sampling ---------------------------------------------------------------------------------

class _Sampler:
    """Every k-th feasible design in storage order, k doubling whenever the sample outgrows ``budget``."""

    def __init__(self, budget: int):
        self.budget, self.stride, self.seen = max(1, budget), 1, 0
        self.parts: list[tuple[np.ndarray, dict]] = []
        self.size = 0

    def add(self, index: np.ndarray, cols: dict) -> None:
        rank = self.seen + np.arange(len(index))
        self.seen += len(index)
        take = rank % self.stride == 0
        if take.any():
            self.parts.append((rank[take], index[take], {k: v[take] for k, v in cols.items()}))
            self.size += int(take.sum())
        while self.size > self.budget:
            self.stride *= 2
            self.parts = [(r[r % self.stride == 0], i[r % self.stride == 0],
                           {k: v[r % self.stride == 0] for k, v in c.items()}) for r, i, c in self.parts]
            self.size = sum(len(r) for r, _, _ in self.parts)

    def rule(self, kept: int, limit: int, what: str, total: int) -> str:
        """The rule applied, one sentence (``total``: the distinct points drawn)."""
        if self.stride == 1:
            return f"All {self.seen:,} {what} are drawn."
        return (f"The {self.seen:,} {what} are more than {limit:,}: drawn are the {kept:,} on the front, recommended "
                f"or asked for, and one in every {self.stride:,} of the {what} in storage order, {total:,} distinct "
                f"designs in all.")


def _sample(pool: np.ndarray, kept: np.ndarray, max_points: int, feasible: bool) -> tuple[_Sampler, np.ndarray]:
    """The sampler over ``pool`` (the feasible designs' ids, storage order; none where nothing is
    feasible) and the ids drawn: its sample and the ``kept`` designs, each once, sorted."""
    sampler = _Sampler(max_points - len(kept) if feasible else 0)
    if feasible:
        sampler.add(pool, {})
    ids = np.unique(np.concatenate([*(p[1] for p in sampler.parts), np.asarray(kept, np.int64)])).astype(np.int64)
    return sampler, ids


def _least_overloaded(worst: np.ndarray) -> np.ndarray:
    """Rows of the ``CLOSEST`` designs with the smallest largest constraint ratio ``worst`` (finite ones
    only), least overloaded first."""
    w = np.where(np.isnan(worst), np.inf, worst)
    pool = np.argsort(w, kind="stable")[:CLOSEST]
    return pool[np.isfinite(w[pool])]


def _merge(parts, extra_index, extra_cols, names):
    """Rows of the sample and of the kept designs, by id, each once (sorted by id)."""
    idx = np.concatenate([p[1] for p in parts] + [extra_index])
    cols = {n: np.concatenate([p[2][n] for p in parts] + [extra_cols[n]]) for n in names}
    idx, first = np.unique(idx, return_index=True)
    return idx, {n: v[first] for n, v in cols.items()}


def _thin_front(values: np.ndarray, limit: int) -> np.ndarray:
    """Rows of a front to give curves: all, or ``limit`` spread evenly along the first objective."""
    order = np.argsort(values, kind="stable")
    if len(order) <= limit:
        return order
    return order[np.unique(np.linspace(0, len(order) - 1, limit).round().astype(int))]


# --- stride curves ---------------------------------------------------------------------------------

def design_curves(designs: dict, motors, gaits, options: model.ModelOptions) -> list[dict]:
    """Float64 stride curves of designs (axes dict of (m,) arrays) on motors (a batched ``Motor``,
    leaves (m,)) for each (condition name, gait): one dict per design, its current limit ``I_max`` the
    smaller of the motor's and the driver's."""
    import jax

    from ankle_jax._precision import float64

    m = len(designs["n"])
    if m == 0:
        return []
    chunk = max(8, 1 << int(math.ceil(math.log2(min(m, 64)))))
    out = [{"conditions": [c for c, _ in gaits], "percent": [], "T": [], "T_s": [], "T_l": [], "I": [], "U": [],
            "P": [], "peak_I": [], "peak_U": [], "peak_P": []} for _ in range(m)]

    def series(d, mot, gait):
        tr = model.simulate(d, mot, gait, options)
        return (tr.torque, tr.spring_torque, tr.load_torque, tr.drive.current, tr.drive.voltage,
                model.electrical_power(tr.drive, mot))

    run = jax.jit(jax.vmap(series, in_axes=(0, 0, None)))
    with float64():
        for name, gait in gaits:
            step = max(1, int(math.ceil(gait.samples / CURVE_SAMPLES)))
            pct = np.round(np.asarray(gait.percent, np.float64)[::step], 3)
            for start in range(0, m, chunk):
                sel = np.minimum(np.arange(start, start + chunk), m - 1)
                d = model.Design.make(designs["n"][sel], k_s=designs["k_s"][sel], k_p=designs["k_p"][sel],
                                      theta_eq_deg=designs["theta_eq_deg"][sel])
                mot = jax.tree_util.tree_map(lambda x: np.asarray(x)[sel], motors)
                res = [np.asarray(x) for x in run(d, mot, gait)]
                for j in range(min(chunk, m - start)):
                    o = out[start + j]
                    o["percent"].append(pct)
                    for key, arr in zip(("T", "T_s", "T_l", "I", "U", "P"), res):
                        o[key].append(arr[j, ::step])
                    o["peak_I"].append(float(np.max(np.abs(res[3][j]))))
                    o["peak_U"].append(float(np.max(np.abs(res[4][j]))))
                    o["peak_P"].append(float(np.max(np.abs(res[5][j]))))
    for j, o in enumerate(out):
        o["I_max"] = float(min(float(np.asarray(motors.current_max)[j]), options.driver_current))
        o["U_max"] = float(options.u_max)
    return out


def _condition_gaits(gait) -> list:
    """(condition name, gait) of each condition a file was swept over: a gait set's, or one "stride"."""
    from ankle_jax.physics.gaitset import GaitSet

    return [(c.name, c.gait) for c in gait.conditions] if isinstance(gait, GaitSet) else [("stride", gait)]


def _batched_motors(catalog, names) -> object:
    """A ``Motor`` whose leaves are (m,) arrays: the catalog motor of each name."""
    import jax

    ms = [catalog[str(n)] for n in names]
    return jax.tree_util.tree_map(lambda *xs: np.stack([np.asarray(x, np.float64) for x in xs]), *ms)


# --- evaluate commands ------------------------------------------------------------------------------

def _num(v: float) -> str:
    v = float(v)
    return "inf" if math.isinf(v) else repr(v)


def _topology_of(k_s: float, k_p: float) -> str:
    series, parallel = math.isfinite(k_s), k_p != 0
    return {(True, True): "sea_ups", (True, False): "sea", (False, True): "pea", (False, False): "rigid"}[(series,
                                                                                                           parallel)]


def _options_flags(options: model.ModelOptions) -> list[str]:
    d = model.ModelOptions()
    out = []
    for field, flag in (("u_max", "--u-max"), ("smoothing", "--smoothing"), ("parallel", "--parallel"),
                        ("switch_width", "--switch-width"), ("driver_current", "--driver-current"),
                        ("gearbox_efficiency", "--gearbox-efficiency"), ("ambient_C", "--ambient-c"),
                        ("max_winding_C", "--max-winding-c")):
        v = getattr(options, field)
        if v != getattr(d, field):
            out += [flag, _num(v) if isinstance(v, float) else str(v)]
    if options.thermal_limit:
        out.append("--thermal-limit")
    return out


def _design_flags(topology, row, paper: bool = False) -> list[str]:
    out = ["--topology", topology]
    if "stage_ratio" not in row or paper:
        out += ["--n", _num(row["n"])]
    if topology in ("sea", "sea_ups"):
        out += ["--ks", _num(row["k_s"])]
    if topology in ("pea", "sea_ups"):
        out += ["--kp", _num(row["k_p"]), "--theta-eq", _num(row["theta_eq_deg"])]
    return out


def _command(words) -> str:
    import shlex

    return " ".join(["ankle-jax", "evaluate", *(shlex.quote(str(w)) for w in words)])


# --- one reader per kind ------------------------------------------------------------------------------

def _plain(path, objectives, include, max_points) -> ExplorationTable:
    """A plain sweep cube ("1"), read chunk by chunk."""
    from ankle_jax.engine import pareto
    from ankle_jax.workflows._best import LeastOverloaded, best_designs, cell_mass
    from ankle_jax.workflows._pareto import default_objectives

    with cube.open(path) as c:
        stored = tuple(m for m in c.metric_names if m != "feasible")
        metrics = (*stored, "actuator_mass_kg")  # the mass formed when read (``cell_mass``), not stored
        front = _check_front(objectives or default_objectives(path), metrics, path)
        cells = int(np.prod(c.shape))
        include = _check_include(include, cells)
        names = c.metric_names
        mass = cell_mass(c)
        argmins = tuple(f"argmin_{a}" for a in mass.reduced)
        # pass 1: the exact front of the feasible designs (and the least overloaded, for none)
        closest = LeastOverloaded(CLOSEST)

        def kg_at(index, vals, sel):
            return mass(np.unravel_index(index[sel], c.shape), {a: vals[f"argmin_{a}"][sel] for a in mass.reduced})

        def front_blocks():
            for index, vals in c.iter_blocks(names + argmins, block_cells=_BLOCK_CELLS):
                feas = vals["feasible"].astype(bool)
                closest.add(index, {k: vals[k] for k in quantities.CONSTRAINTS})
                if feas.any():
                    yield index[feas], np.stack([kg_at(index, vals, feas) if n == "actuator_mass_kg" else
                                                 vals[n][feas].astype(np.float64) for n in front], 1)

        f = pareto.front_of_blocks(front_blocks(), _senses(front))
        feasible = len(f.index) > 0
        rec_index, recommendation = None, ""
        if feasible:
            best = best_designs(path, top=1)
            rows = [r for rs in best.motors.values() for r in rs]
            if rows:
                rec_index = int(min(rows, key=lambda r: r[best.objective])["flat_index"])
            recommendation = best.recommendation
            kept = np.unique(np.concatenate([f.index, include, [] if rec_index is None else [rec_index]])
                             ).astype(np.int64)
        else:
            kept = np.unique(np.concatenate([closest.index(), include])).astype(np.int64)
            rec_index = int(closest.index()[0]) if len(closest.index()) else None
            recommendation = (f"No feasible design: no motor meets every limit anywhere on the grid. Shown are the "
                              f"{len(closest.index()):,} least overloaded designs (smallest largest constraint "
                              f"ratio); the least overloaded is marked.")
        # pass 2: every metric of the sample and of the kept designs
        sampler = _Sampler(max_points - len(kept) if feasible else 0)
        got_i, got_c = [], {n: [] for n in (*names, "actuator_mass_kg")}
        for index, vals in c.iter_blocks(names + argmins, block_cells=_BLOCK_CELLS):
            feas = vals["feasible"].astype(bool)
            if feasible:
                sampler.add(index[feas], {**{n: vals[n][feas] for n in names},
                                          "actuator_mass_kg": kg_at(index, vals, feas)})
            want = np.isin(index, kept)
            if want.any():
                got_i.append(index[want])
                for n in names:
                    got_c[n].append(vals[n][want])
                got_c["actuator_mass_kg"].append(kg_at(index, vals, want))
        missing = np.setdiff1d(include, np.concatenate(got_i) if got_i else np.zeros(0, np.int64))
        if len(missing):
            raise InputError("include", f"design {int(missing[0])} of {path} is not computed yet ({c.progress})")
        ids, cols = _merge(sampler.parts, np.concatenate(got_i), {n: np.concatenate(v) for n, v in got_c.items()},
                           (*names, "actuator_mass_kg"))
        des = c.designs(ids)
        gait, catalog, options = c.gait(), c.catalog(), c.options()
        topology, meta = c.topology, c.meta
        axes = tuple(a for a in ("n", "k_s", "k_p", "theta_eq_deg") if a in model.free_axes(topology))
        feasible_count = sampler.seen if feasible else 0
    columns = {a: np.asarray(des[a], np.float64) for a in axes}
    columns["motor"] = np.asarray(des["motor"]).astype(str)
    columns["binding_limit"] = _binding_limit({k: cols[k] for k in quantities.CONSTRAINTS})
    for n in metrics:
        columns[n] = np.asarray(cols[n], np.float64)
    nd = np.isin(ids, f.index) if feasible else _nondominated(columns, front)
    rec_row = None if rec_index is None else int(np.searchsorted(ids, rec_index))
    rule = sampler.rule(len(kept), max_points, "feasible designs", len(ids)) if feasible else (
        f"No design is feasible: drawn are the {len(kept):,} least overloaded of the {cells:,} "
        "(smallest largest constraint ratio).")
    # curves: the front, the recommendation, the included designs
    curve_rows = _curve_rows(ids, nd, columns[front[0]], rec_row, include)
    curves = _grid_curves(columns, curve_rows, catalog, gait, options)
    base = _gait_flags(meta) + _options_flags(options) + _motor_flags(meta)
    commands = []
    for i in range(len(ids)):
        row = {a: columns[a][i] if a in columns else model.ABSENT[a] for a in ("n", "k_s", "k_p", "theta_eq_deg")}
        commands.append(_command([*_design_flags(topology, row), "--motor", columns["motor"][i], *base]))
    motors_all = ", ".join(catalog.names)
    summary = (f"{TOPOLOGY_NAMES.get(topology, topology)} cube, motors {motors_all}, {cells:,} designs, "
               f"{feasible_count:,} feasible; gait {meta['gait']['source']} ({meta['gait']['mass']:g} kg).")
    return ExplorationTable(str(path), "cube", f"{os.path.basename(str(path))}: {TOPOLOGY_NAMES.get(topology, topology)}",
                            summary, axes, ("motor", "binding_limit"), metrics,
                            {n: quantity_info(n) for n in (*axes, "motor", "binding_limit", *metrics)}, columns, ids,
                            nd, front, rec_row, recommendation, feasible, cells, feasible_count, rule, curves, commands)




def _nondominated(columns, front) -> np.ndarray:
    from ankle_jax.engine import pareto

    vals = np.stack([columns[n] for n in front], axis=1)
    return pareto.nondominated(vals, _senses(front))


def _grid_curves(columns: dict, rows: np.ndarray, catalog, gait, options) -> dict:
    """The float64 stride curves of the table rows ``rows`` of a plain or set cube, keyed by row."""
    cur = {a: columns[a][rows] if a in columns else np.full(len(rows), model.ABSENT[a])
           for a in ("n", "k_s", "k_p", "theta_eq_deg")}
    motors = _batched_motors(catalog, columns["motor"][rows])
    return dict(zip(rows.tolist(), design_curves(cur, motors, _condition_gaits(gait), options)))


def _curve_rows(ids, nd, first, rec_row, include) -> np.ndarray:
    rows = np.flatnonzero(nd)
    rows = rows[_thin_front(first[rows], MAX_CURVES)]
    extra = [] if rec_row is None else [rec_row]
    extra += np.searchsorted(ids, include).tolist()
    return np.unique(np.concatenate([rows, np.asarray(extra, dtype=np.int64)])).astype(np.int64)


def _check_include(include, cells: int) -> np.ndarray:
    out = []
    for v in include or ():
        try:
            i = int(v)
        except (TypeError, ValueError):
            raise InputError("include", f"a design id (an integer, as the page and 'best --json' show), got {v!r}"
                             ) from None
        if not 0 <= i < cells:
            raise InputError("include", f"design {i} is outside 0..{cells - 1}")
        out.append(i)
    return np.asarray(sorted(set(out)), dtype=np.int64)


def _gait_flags(meta) -> list[str]:
    g = meta["gait"]
    out = ["--gait", g["source"], "--mass", _num(g["mass"]), "--harmonics", str(g["harmonics"]),
           "--samples", str(g["samples"])]
    if g.get("stride_time_arg") is not None:
        out += ["--stride-time", _num(g["stride_time_arg"])]
    return out


def _motor_flags(meta) -> list[str]:
    spec = meta.get("grid_spec") or meta.get("spec") or {}  # a set cube's grid spec, a paper drive file's spec
    drives = spec.get("drives") if isinstance(spec.get("drives"), dict) else {}
    files = spec.get("motors_files") or spec.get("motors_file") or drives.get("motors_files") or []
    if isinstance(files, str):
        files = [files]
    return [w for f in files for w in ("--motors-file", f)]


def _set(path, objectives, include, max_points) -> ExplorationTable:
    """A gait-set cube: per-condition metrics and the day's aggregates."""
    from ankle_jax.store import dataset as store
    from ankle_jax.workflows._pareto import default_objectives
    from ankle_jax.workflows._best import best_for_set, set_objective, set_recommendation, stored_worst

    ds = store.open_dataset(path)
    day = [n for n in ("actuator_mass_day_kg", "binding_ratio") if n in ds.data_vars]  # cubes of earlier releases: none
    metrics = ("E_elec_weighted_J", "E_elec_noregen_weighted_J", *day,
               *(["system_mass_kg"] if "actuator_mass_day_kg" in day else []),
               *(f"{m}_worst" for m in quantities.OBJECTIVE_METRICS))
    front = _check_front(objectives or default_objectives(path), metrics, path)
    shape = ds["E_elec_weighted_J"].shape
    cells = int(np.prod(shape))
    include = _check_include(include, cells)
    dims = ds["E_elec_weighted_J"].dims
    grid = np.indices(shape).reshape(len(shape), -1)
    flat_cols = {n: set_objective(ds, n)[0].reshape(-1) for n in metrics}
    feas = ds["feasible_all"].values.reshape(-1).astype(bool)
    conditions = tuple(str(x) for x in ds["condition"].values)
    binding = np.asarray(conditions)[np.clip(ds["binding_condition"].values.reshape(-1), 0, None)]
    worst = stored_worst(ds).reshape(-1)
    feasible = bool(feas.any())
    best = best_for_set(ds)
    if feasible:
        f_mask = _nondominated({n: np.where(feas, flat_cols[n], np.nan) for n in front}, front)
        kept_ids = np.flatnonzero(f_mask)
        rec = best.day
        rec_index = _flat_of(ds, rec, dims) if rec else None
        pool = np.flatnonzero(feas)
        recommendation = set_recommendation(best, ds.attrs["topology"])
    else:
        pool = _least_overloaded(worst)
        kept_ids = pool
        rec_index = int(pool[0]) if len(pool) else None
        recommendation = (f"No design is feasible in every condition of the day. Shown are the {len(pool):,} least "
                          f"overloaded designs (smallest largest constraint ratio over every condition); the least "
                          f"overloaded is marked ({worst[rec_index]:.3g}×)." if len(pool) else "No valid design.")
    kept = np.unique(np.concatenate([kept_ids, include, [] if rec_index is None else [rec_index]])).astype(np.int64)
    sampler, ids = _sample(pool, kept, max_points, feasible)
    topology = ds.attrs["topology"]
    columns = {}
    for a in ("n", "k_s", "k_p", "theta_eq_deg"):
        d = cube.dim(a)  # the dim of the one layout (n: ratio)
        if a not in model.free_axes(topology):
            continue
        if d in dims:
            columns[a] = ds[d].values.astype(np.float64)[grid[dims.index(d)][ids]]
        elif d in ds.attrs["reduced_over"]:
            arg = ds[f"argmin_{d}"].values.reshape(-1)[ids]
            columns[a] = np.where(arg >= 0, ds[f"grid_{d}"].values[np.clip(arg, 0, None)], np.nan).astype(np.float64)
    axes = tuple(columns)
    columns["motor"] = ds["motor"].values.astype(str)[grid[dims.index("drive")][ids]]
    columns["binding_condition"] = binding[ids]
    for n in metrics:
        columns[n] = flat_cols[n][ids]
    nd = np.isin(ids, kept_ids) if feasible else _nondominated(columns, front)
    rec_row = None if rec_index is None else int(np.searchsorted(ids, rec_index))
    rule = sampler.rule(len(kept), max_points, "designs feasible all day", len(ids)) if feasible else (
        f"No design is feasible all day: drawn are the {len(kept):,} least overloaded of the {cells:,}.")
    gs = store.gait_set(path)
    meta_ = store.meta(path)
    options = store.options(meta_)
    catalog = store.set_catalog(meta_)
    curve_rows = _curve_rows(ids, nd, columns[front[0]], rec_row, include)
    curves = _grid_curves(columns, curve_rows, catalog, gs, options)
    set_words, note = _set_source(meta_, gs)  # as a drive file's: the set's file, its defaults
    base = [*set_words, *_options_flags(options)]
    commands = []
    for i in range(len(ids)):
        row = {a: columns[a][i] if a in columns else model.ABSENT[a] for a in ("n", "k_s", "k_p", "theta_eq_deg")}
        commands.append(_command([*_design_flags(topology, row), "--motor", columns["motor"][i], *base]))
    summary = (f"{TOPOLOGY_NAMES.get(topology, topology)} gait-set cube over "
               f"{quantities.count(len(conditions), 'condition')} "
               f"({', '.join(conditions)}), motors {', '.join(ds['motor'].values.astype(str))}, {cells:,} designs, "
               f"{int(feas.sum()):,} feasible in every condition.{note}")
    return ExplorationTable(str(path), "set", f"{os.path.basename(str(path))}: {TOPOLOGY_NAMES.get(topology, topology)}, "
                            f"gait set {gs.source}", summary, axes, ("motor", "binding_condition"), metrics,
                            {n: quantity_info(n) for n in (*axes, "motor", "binding_condition", *metrics)},
                            columns, ids, nd, front, rec_row, recommendation, feasible, cells, int(feas.sum()), rule,
                            curves, commands, conditions)


def _flat_of(ds, row, dims) -> int:
    idx = []
    for d in dims:
        vals, v = ds[d].values, row[cube.axis_of(d)]
        idx.append(int(np.flatnonzero(vals.astype(str) == v)[0]) if d == "drive"
                   else int(np.argmin(np.abs(vals.astype(np.float64) - v))))
    return int(np.ravel_multi_index(idx, ds["E_elec_weighted_J"].shape))


#: the day's aggregates a table of a drive file over a gait set shows (registry names)
_DAY_METRICS = ("E_elec_weighted_Wh", "E_elec_noregen_weighted_Wh", "actuator_mass_day_kg", "system_mass_kg")
_DAY_FRONT = "E_elec_weighted_Wh,actuator_mass_day_kg"
#: per-condition metrics a day's table does not show at their worst condition: the day's energy and mass say them
_NOT_WORST = ("E_elec_J", "E_elec_noregen_J", "actuator_mass_kg")
#: where a drive file stores no feasible design: at most this many of its swept designs re-evaluated in float64
GRID_EVAL = 16_384


def _drive_ratios(options: model.ModelOptions) -> tuple[str, ...]:
    """The constraint ratios of a catalog drive (``model.evaluate_drive``; the winding temperature's
    only with the thermal limit)."""
    return (*quantities.CONSTRAINTS, "gearbox_torque_ratio", "gearbox_peak_torque_ratio",
            *(("winding_temperature_ratio",) if options.thermal_limit else ()))


def _worst_condition(values: np.ndarray, name: str) -> np.ndarray:
    """A metric at its worst condition (axis 0): the largest for a 'min' quantity, the smallest for 'max'."""
    return np.max(values, axis=0) if quantity_info(name)["sense"] == "min" else np.min(values, axis=0)


def _every_cell(path, name: str, view: dict) -> np.ndarray:
    """A table metric of a drive file over every stored cell (flat), from the view ``_drives.cell_view``
    read, or read for it alone (a metric at its worst condition: one variable, every condition)."""
    from ankle_jax.store import dataset as store

    if view["many"]:
        if name == "E_elec_weighted_Wh":
            return view["energy"] / 3600.0
        if name == "E_elec_noregen_weighted_Wh":
            return store.open_dataset(path, variables=["E_elec_noregen_weighted_J"])[
                "E_elec_noregen_weighted_J"].values.reshape(-1) / 3600.0
        if name in ("actuator_mass_day_kg", "system_mass_kg"):
            return view["actuator_mass_kg" if name == "actuator_mass_day_kg" else name]
        base = name.removesuffix("_worst")
        return _worst_condition(store.open_dataset(path, variables=[base])[base].values, base).reshape(-1)
    if name in ("E_elec_J", "actuator_mass_kg"):
        return view["energy" if name == "E_elec_J" else name]
    return store.open_dataset(path, variables=[name])[name].values.reshape(-1)


def _drive_metrics(vals: dict, many: bool, metrics) -> dict:
    """The table's metric columns of some drive cells from their values (stored or re-evaluated):
    over a set ``vals`` holds each condition's metrics (conditions, m) and the day's aggregates (m,)."""
    from ankle_jax.physics import gaitset as gaitset_mod

    out = {}
    for n in metrics:
        if n in ("E_elec_weighted_Wh", "E_elec_noregen_weighted_Wh"):
            out[n] = np.asarray(vals[n.replace("_Wh", "_J")], np.float64) / 3600.0
        elif n == "actuator_mass_day_kg":
            out[n] = np.asarray(vals[n], np.float64)
        elif n == "system_mass_kg":
            e = np.nan_to_num(np.asarray(vals["E_elec_weighted_J"], np.float64))
            out[n] = np.asarray(vals["actuator_mass_day_kg"], np.float64) + gaitset_mod.battery_mass_kg(e)
        elif many:
            base = n.removesuffix("_worst")
            out[n] = _worst_condition(np.asarray(vals[base], np.float64), base)
        else:
            out[n] = np.asarray(vals[n], np.float64)
    return out


def _drive_labels(ds, dd, meta: dict, paper: bool) -> dict:
    """Label columns of some drives (indices ``dd`` into the file's ``drive``): drive, its name in words,
    motor, gearbox and the drive family (motor type + gearbox type, from the catalog rows the file's
    ``meta`` stores; a paper motor's is its ideal gearbox)."""
    from ankle_jax.store import dataset as store

    rows = meta["catalog_rows"]
    motor, gearbox = ds["motor"].values.astype(str)[dd], ds["gearbox"].values.astype(str)[dd]
    labels = {"drive": ds["drive"].values.astype(str)[dd], "motor": motor, "gearbox": gearbox}
    if paper:  # a paper motor's name is its key: no name column
        return labels | {"drive_family": np.asarray(["paper motor + ideal gearbox"] * len(motor))}
    fam = [f"{rows['motors'][m].get('type', '?')} + "
           f"{rows['gearboxes'][g].get('type', '?') if g != 'None' else 'direct'}" for m, g in zip(motor, gearbox)]
    return labels | {"drive_family": np.asarray(fam),
                     "drive_name": np.asarray([store.drive_name(meta, m, g) for m, g in zip(motor, gearbox)])}


def _drive_grid(ds, pairs, stage, gait, cat, options, eff, include, ratios):
    """Nothing feasible stored: a drive file keeps only feasible designs, so its swept grid (every drive ×
    stage ratio × spring configuration, one in every k in storage order above ``GRID_EVAL``; the
    included ids always) is re-evaluated in float64 (``drive_sweep.block_cells``, as the file's
    cells). Returns the ``CLOSEST`` least overloaded and the included: (their ids into that grid, drive
    and stage of each, values, springs, the grid's size, k, the row of the least overloaded and its
    largest constraint ratio)."""
    from ankle_jax.engine import drive_sweep
    from ankle_jax.store import dataset as store

    configs = store.spring_configs(ds)
    D, S, C = len(pairs), len(stage), len(configs["k_s"])
    total = D * S * C
    k = 1 << max(0, int(math.ceil(math.log2(max(total / GRID_EVAL, 1.0)))))
    ids = np.unique(np.concatenate([np.arange(0, total, k), include])).astype(np.int64)
    dd, ss, cc = np.unravel_index(ids, (D, S, C))
    which = np.full((len(ids), S), -1, np.int64)
    which[np.arange(len(ids)), ss] = cc
    out = drive_sweep.block_cells(cat, [pairs[d] for d in dd], stage, configs, which, gait, options,
                                  stage_efficiency=eff)
    pick = np.arange(len(ids)), ss
    vals = {n: (a[(slice(None), *pick)] if a.ndim == 3 else a[pick]) for n, a in out.items()}
    worst = np.max(np.stack([np.atleast_2d(vals[r]) for r in ratios]), axis=(0, 1))
    pool = _least_overloaded(worst)
    keep = np.unique(np.concatenate([pool, np.searchsorted(ids, include)])).astype(np.int64)
    springs = {a: np.asarray(vals[a], np.float64)[keep] for a in ("n", "k_s", "k_p", "theta_eq_deg")}
    least = int(np.searchsorted(ids[keep], ids[pool[0]])) if len(pool) else None
    return (ids[keep], dd[keep], ss[keep], {n: (a[..., keep]) for n, a in vals.items()}, springs, total, k, least,
            float(worst[pool[0]]) if len(pool) else math.nan)


def _set_source(meta, stored) -> tuple[list[str], str]:
    """The ``--gait-set`` (and ``--mass``) words that reload the day a file was swept over, and '' or a
    sentence saying that they no longer give its stored strides (the set file moved or was edited)."""
    from ankle_jax.physics import gaitset as gaitset_mod
    from ankle_jax.workflows._sweep import samples_hash

    spec = meta.get("spec") or meta.get("grid_spec") or {}  # a drive file's spec, a set cube's grid spec
    cond = {**(spec.get("gait") or {}), **(spec.get("conditions") or {})}
    src = str(meta.get("gait_set_path") or cond.get("gait_set") or cond.get("strides") or meta.get("gait_set")
              or stored.source)
    if src not in gaitset_mod.BUILTIN_SETS and not os.path.isabs(src) and meta.get("spec_path"):
        src = os.path.join(os.path.dirname(os.path.abspath(meta["spec_path"])), src)
    defaults = {k: cond[k] for k in ("mass", "harmonics", "samples") if k in cond}
    per_day = {}
    if gaitset_mod.is_strides_file(src):  # a strides file, fitted at the spec's harmonics and samples, given or not
        first = stored.conditions[0].gait
        defaults |= {"harmonics": int(first.harmonics), "samples": int(first.samples)}
        if "strides_per_day" in cond:  # its day, where the spec gave one
            per_day = {"strides_per_day": float(cond["strides_per_day"])}

    def gives_stored(defaults) -> bool:
        try:
            loaded = gaitset_mod.load(src, defaults=defaults or None, **per_day)
        except InputError:
            return False
        return ([(c.name, c.weight, samples_hash(c.gait)) for c in loaded.conditions]
                == [(c.name, c.weight, samples_hash(c.gait)) for c in stored.conditions])

    same = gives_stored(defaults)
    masses = {float(c.gait.mass) for c in stored.conditions}
    if not same and len(masses) == 1 and "mass" not in defaults:  # a --mass the file's spec does not record
        mass = masses.pop()
        same = gives_stored({**defaults, "mass": mass})
        if same:
            defaults["mass"] = mass
    words = ["--gait-set", src, *(w for k, v in defaults.items() for w in (f"--{k}", _num(v) if k == "mass"
                                                                           else str(int(v)))),
             *(w for v in per_day.values() for w in ("--strides-per-day", _num(v)))]
    note = "" if same else (f" The evaluate commands load the day from {src}, which no longer gives the strides this "
                            "file was swept over (moved or edited since): they do not re-evaluate it exactly.")
    return words, note


def _drives(path, objectives, include, max_points) -> ExplorationTable:
    """A drive file: per (drive, stage ratio) the optimum of one catalog sweep, or every point of its
    (energy, actuator mass) front (``keep = "front"``); over one gait or a gait set (the day: its
    energy in Wh and the actuator's mass for the day, each condition's metrics at their worst
    condition, the binding condition, stride curves per condition)."""
    from ankle_jax.store import dataset as store
    from ankle_jax.workflows._pareto import DEFAULT_DRIVE_OBJECTIVES
    from ankle_jax.workflows._best import answer_cells, cell_view, drive_best

    meta = store.meta(path)
    many, fronts = "weights" in meta, meta.get("keep") == "front"
    stored = store.variables(path)
    per = tuple(n for n in (*quantities.METRIC_NAMES, *quantities.DRIVE_METRIC_NAMES) if n in stored
                and n != "feasible")
    metrics = (*_DAY_METRICS, *(f"{n}_worst" for n in per if n not in _NOT_WORST)) if many else per
    front = _check_front(objectives or (_DAY_FRONT if many else ",".join(DEFAULT_DRIVE_OBJECTIVES)), metrics, path)
    # best's recommendation, word for word, asked before the cells are read here: the peak memory is then
    # the larger of the two reads, not their sum (2.3 GB against 1.6 GB on the catalog × day file)
    ok_name = "feasible_all" if many else "feasible"
    ok = store.open_dataset(path, variables=[ok_name])[ok_name]
    best = drive_best(path, top=1) if ok.values.any() else None
    # every cell's energy, mass and feasibility (the day's over a set); the rest only at the cells drawn
    ds = store.open_dataset(path, variables=["E_elec_weighted_J", "actuator_mass_day_kg"] if many
                            else ["E_elec_J", "actuator_mass_kg"]).assign({ok_name: ok})
    v = cell_view(ds)
    feas = v["feasible"]
    cat, gait, options = store.drive_catalog(path), store.gait(path), store.options(meta)
    eff = float(meta.get("stage_efficiency", 1.0))
    pairs = [(m, None if g is None else str(g)) for m, g in meta["pairs"]]
    paper = meta.get("drives") == "paper"  # paper motors as ideal-gearbox drives: the ratio axis is n
    stage = ds["ratio"].values.astype(np.float64)
    conditions = tuple(str(c) for c in ds["condition"].values) if many else ()
    ratios = _drive_ratios(options)
    feasible = bool(feas.any())
    D, S = len(pairs), len(stage)
    kept_dims = [a for a in ("k_s", "k_p", "theta_eq_deg") if a in ds.dims]  # spring axes along the file's dims
    cell = cell_words(meta, ds.dims)
    every = meta.get("keep") == "all"  # every design stored, nothing reduced
    cell_what = "designs" if every else f"points of the ({cell}) fronts" if fronts else f"({cell}) optima"
    day = " all day" if many else ""
    if feasible:
        cells = feas.size
        include = _check_include(include, cells)
        bad = include[~feas[include]]
        if len(bad):
            raise InputError("include", f"design {int(bad[0])} of {path} has no feasible design stored")
        pool = np.flatnonzero(feas)
        f_ids = pool[_nondominated({n: _every_cell(path, n, v)[pool] for n in front}, front)]
        rec_index, recommendation = answer_cells(v)["lowest_energy"], best.recommendation
        kept = np.unique(np.concatenate([f_ids, include, [rec_index]])).astype(np.int64)
        sampler, ids = _sample(pool, kept, max_points, True)
        want = [*per, *(("E_elec_weighted_J", "E_elec_noregen_weighted_J", "actuator_mass_day_kg",
                         "binding_condition") if many else ())]
        vals = store.read_cells(path, [*want, "n", "k_s", "k_p", "theta_eq_deg"], ids)
        at = np.unravel_index(ids, v["shape"])
        dd, ss = at[0], at[1]
        springs = {a: np.asarray(vals.pop(a), np.float64) for a in ("n", "k_s", "k_p", "theta_eq_deg")}
        rule = sampler.rule(len(kept), max_points, f"feasible {cell_what}{day}", len(ids))
        feasible_count, rec_row = int(feas.sum()), int(np.searchsorted(ids, rec_index))
    else:
        include = _check_include(include, D * S * len(store.spring_configs(ds)["k_s"]))
        ids, dd, ss, vals, springs, cells, k, rec_row, least = _drive_grid(ds, pairs, stage, gait, cat, options,
                                                                           eff, include, ratios)
        f_ids, feasible_count = None, 0
        sampled = f", one in every {k:,} in storage order" if k > 1 else ""
        rule = (f"Nothing is feasible{day}: the file stores no design, so its swept designs ({cells:,}: drives × "
                f"stage ratios × spring configurations{sampled}) were re-evaluated in float64; drawn are the "
                f"{len(ids):,} least overloaded (smallest largest constraint ratio{' over every condition' if many else ''}"
                "); ids index that grid.")
        recommendation = (f"No design is feasible{day}: no drive meets every limit at any swept stage ratio and "
                          f"spring. Shown are the least overloaded re-evaluated designs; the least overloaded is "
                          f"marked ({least:.3g}×)." if rec_row is not None else "No valid design.")
    columns = {"stage_ratio": stage[ss], **springs}
    axes = tuple(columns)
    columns |= _drive_labels(ds, dd, meta, paper)
    labels = ("drive", *(() if paper else ("drive_name",)), "motor", "drive_family", "gearbox")
    if many:
        columns["binding_condition"] = np.asarray(conditions)[np.clip(np.asarray(vals["binding_condition"]), 0, None)]
        labels += ("binding_condition",)
    worst = {r: np.max(np.atleast_2d(vals[r]), axis=0) for r in ratios}
    columns["binding_limit"] = _binding_limit(worst)
    labels += ("binding_limit",)
    columns |= _drive_metrics(vals, many, metrics)
    nd = np.isin(ids, f_ids) if feasible else _nondominated(columns, front)
    curve_rows = _curve_rows(ids, nd, columns[front[0]], rec_row, include)
    pairs_c = [(str(columns["motor"][i]), None if columns["gearbox"][i] in ("", "None") else str(columns["gearbox"][i]))
               for i in curve_rows]
    curves = {}
    if pairs_c:
        motors, _ = cat.drives(pairs_c, stage_efficiency=eff)
        cur = {a: columns[a][curve_rows] for a in ("n", "k_s", "k_p", "theta_eq_deg")}
        curves = dict(zip(curve_rows.tolist(), design_curves(cur, motors, _condition_gaits(gait), options)))
    # a paper motor: by name (and its motor TOML), at n itself
    base = _motor_flags(meta) if paper else ["--catalog", str(meta.get("catalog", "mgdb"))]
    if eff != 1.0:
        base += ["--stage-efficiency", _num(eff)]
    base += _options_flags(options)
    note = ""
    if many:
        words, note = _set_source(meta, gait)
        base += words
    else:
        base += _gait_flags({"gait": _drive_gait(meta, gait)})
    commands = []
    for i in range(len(ids)):
        row = {a: columns[a][i] for a in axes}
        g = columns["gearbox"][i]
        ratio = ["--stage-ratio", _num(row["stage_ratio"])] if not paper else []
        commands.append(_command([*_design_flags(_topology_of(row["k_s"], row["k_p"]), row, paper), "--motor",
                                  columns["motor"][i], *(["--gearbox", g] if g not in ("", "None") else []),
                                  *ratio, *base]))
    over = (f"gait set {gait.source} ({quantities.count(len(conditions), 'condition')}: {', '.join(conditions)})"
            if many else f"gait {gait.source} ({gait.mass:g} kg)")
    kept_text = ("every design swept, nothing reduced" if every else
                 f"each cell a point of the (energy, actuator mass) front of its ({cell}) over the reduced springs"
                 if fronts else f"each cell the best spring design of the sweep pass by {meta['objective']}")
    points = "".join(f" × {ds.sizes[a]} {quantities.get(a).symbol}" for a in kept_dims) + (
        f" × up to {ds.sizes['front']} front points" if fronts else "")
    what = (f"Drive file of paper motors (an ideal gearbox each): {D:,} motors × {S} gear ratios n" if paper else
            f"Drive file over the {meta.get('catalog', '')} catalog: {D:,} drives × {S} stage ratios")
    summary = f"{what}{points}, {feasible_count:,} feasible{day} ({kept_text}); {over}.{note}"
    if paper and meta.get("actuator_mass"):
        summary += f" Actuator mass: {meta['actuator_mass']}."
    title = (f"{os.path.basename(str(path))}: {'paper motors' if paper else 'catalog drives'}"
             + (f" over {gait.source}" if many else ""))
    return ExplorationTable(str(path), "drives", title, summary, axes, labels, metrics,
                            {n: quantity_info(n) for n in (*axes, *labels, *metrics)}, columns, ids, nd, front,
                            rec_row, recommendation, feasible, cells, feasible_count, rule, curves, commands,
                            conditions)


def _drive_gait(meta, gait) -> dict:
    g = (meta.get("spec") or {}).get("gait") or {}
    return {"source": gait.source, "mass": gait.mass, "harmonics": gait.harmonics, "samples": gait.samples,
            "stride_time_arg": g.get("stride_time")}


def cube_kind(path) -> str:
    """'cube', 'set' or 'drives': which reader a file needs (one-line InputError for anything else)."""
    from ankle_jax.store import dataset as store

    if not os.path.exists(path):
        raise InputError("cube", f"{path}: no such file")
    k = store.kind(path)
    return {"set": "set", "drive": "drives"}.get(k, "cube")  # the plain reader names what is wrong with the rest


def exploration_table(path, *, objectives: str | None = None, include=(), max_points: int = MAX_POINTS
                      ) -> ExplorationTable:
    """The exploration table of a cube, a gait-set cube or a drive file (see the module).

    objectives: the default front, two metric names ("A,B"; default the file kind's usual front);
    include: design ids (flat indices) to keep and give curves; max_points: at most this many points.
    """
    if not (isinstance(max_points, int) and max_points >= 100):
        raise InputError("max_points", f"must be an integer >= 100, got {max_points!r}")
    reader = {"cube": _plain, "set": _set, "drives": _drives}[cube_kind(path)]
    return reader(path, objectives, include, max_points)

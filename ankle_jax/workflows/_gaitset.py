"""Sweeps over a gait set: per-condition metrics along a ``condition`` dimension and the day's aggregates.

``sweep_set(spec, gait_set)`` runs the chunks of ``grid.make_plan`` over the set into an
``xarray.Dataset`` (grids that fit in memory): every metric of ``quantities.METRICS`` with
dimensions (condition, motor, <axes>), and the aggregates ``E_elec_weighted_J`` (Σ w·E_elec_J,
J per day), ``E_elec_noregen_weighted_J``, ``feasible_all`` (feasible in every condition) and
``binding_condition`` (index into the ``condition`` coordinate of the condition with the largest
constraint ratio). A reduced spec reduces on the weighted objective among designs feasible in
every condition. ``best_for_set`` picks the best design for the day and the best for one
condition only, with what the latter costs on the day.
"""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path
from typing import NamedTuple

import numpy as np

from ankle_jax.physics import catalog as catalog_mod
from ankle_jax.physics import gait as gait_mod
from ankle_jax import space
from ankle_jax.engine import grid
from ankle_jax import quantities
from ankle_jax._precision import in_float64
from ankle_jax.errors import InputError
from ankle_jax.physics import gaitset as gaitset_mod
from ankle_jax.physics import model
from ankle_jax.physics.gaitset import GaitSet


#: units and comments of the day's aggregates (the per-condition metrics carry quantities' units)
_AGG_ATTRS = {"E_elec_weighted_J": {"units": "J/day"}, "E_elec_noregen_weighted_J": {"units": "J/day"},
              "feasible_all": {"units": "1", "bool": True},
              "binding_condition": {"units": "1", "comment": "index into the condition coordinate: the largest "
                                                             "constraint ratio's condition"}}


def sweep_set(spec: space.GridSpec, gait_set: GaitSet, *, kernel: str = "fast", max_cells: int = 20_000_000,
              progress=None):
    """Sweep ``spec`` over every condition of ``gait_set`` into an ``xarray.Dataset`` (``spec.gait``
    is not used): ``sweep_set_to`` a temporary set cube, read back by ``store.open_dataset``.

    ``progress(done_cells, total_cells)`` after each chunk. Grids over ``max_cells`` stored cells
    times conditions (about 52 bytes each) are refused before any work.
    """
    import tempfile

    from ankle_jax.store import dataset as store

    stored = spec.cells // int(np.prod([len(spec.axes[a]) for a in spec.reduce] or [1]))
    if stored * len(gait_set) > max_cells:  # ~13 float32 arrays per stored cell and condition
        raise InputError("spec", f"{stored} stored cells x {len(gait_set)} conditions is more than "
                                 f"max_cells={max_cells} for an in-memory set sweep (reduce over more axes, "
                                 f"use a coarser grid, or write a set cube)")
    with tempfile.TemporaryDirectory(prefix="ankle-jax-set-") as d:
        path = Path(d) / "set.h5"
        sweep_set_to(path, spec, gait_set, kernel=kernel, progress=progress)
        return store.open_dataset(path).load()


class SetSweepResult(NamedTuple):
    """Summary of one ``sweep_set_to`` call."""

    path: str
    chunks: int
    computed_chunks: int  # by this call (a resumed sweep computes only the missing chunks)
    seconds: float
    complete: bool


def set_identity(spec: space.GridSpec, gait_set: GaitSet, catalog, plan, kernel: str) -> dict:
    """What must match for a set cube to be resumed, each part hashed (named when it differs):
    each condition's samples (angle, torque, dt, mass) and weight, the motors' catalog rows, the
    grid, the model options, the objective and reduction, and the chunking."""
    from ankle_jax.workflows._sweep import hash_parts, samples_hash

    sub = catalog.subset(list(spec.motors))
    parts = {f"condition {c.name!r} (gait samples)": samples_hash(c.gait) for c in gait_set.conditions}
    parts |= {"conditions and weights": dict(zip(gait_set.names, gait_set.weights.tolist())),
              "topology": spec.topology, "grid": {a: np.asarray(v).tolist() for a, v in plan.grid.items()},
              "motors (catalog rows)": {"names": list(sub.names), "entries": list(sub.entries)},
              "model": spec.options.asdict() | {"regen": spec.regen},
              "objective": spec.objective, "reduction": list(spec.reduce),
              "chunking": [kernel, list(plan.tile), list(plan.cube_tile)]}
    return hash_parts(parts)


def set_estimate(spec: space.GridSpec, n_conditions: int):
    """``grid.estimate`` of one gait, scaled to a set: per-condition metrics plus the day's aggregates
    on disk, C times the compute (a chunk's memory is that of one gait's: its tile is 1/C)."""
    est = grid.estimate(spec)
    scale = n_conditions + 1
    return dataclasses.replace(est, cells=est.cells * n_conditions, raw_bytes=est.raw_bytes * scale,
                               disk_bytes=est.disk_bytes * scale, seconds=est.seconds * n_conditions)


def _set_state(spec: space.GridSpec, gait_set: GaitSet, catalog, kernel: str):
    return grid.make_plan(spec, gait_set, catalog, kernel=kernel)


def _set_chunk(plan, cid: int):
    """One chunk of a set cube: every condition's slabs and the day's aggregates."""
    return cid, grid.compute_chunk(plan, cid)


@in_float64
def sweep_set_to(path, spec: space.GridSpec, gait_set: GaitSet, *, meta: dict | None = None, kernel: str = "fast",
                 overwrite: bool = False, progress=None, force: bool = False, source=None,
                 on_estimate=None) -> SetSweepResult:
    """Sweep ``spec`` over every condition of ``gait_set`` into the set cube at ``path``, chunk by chunk,
    through the one cube writer (format "2": lock, checksums, disk reservation, resume).

    The lock is taken before anything is opened or replaced. A rerun of the same sweep
    (``set_identity``) resumes an unfinished cube, recomputing only missing chunks and those
    that fail their checksums; another sweep is refused naming what differs, unless
    ``overwrite``. The estimate is checked first (``force`` skips it) and given to
    ``on_estimate(estimate)`` before any work. SIGINT/SIGTERM stop it
    after the chunk in flight (``Interrupted``). ``progress(done_cells, total_cells)``.
    ``meta``: extra metadata to store (e.g. the grid spec as given). ``source``: who computes the
    chunks (default this process; ``dask_sweep.chunk_source`` a cluster), this process writing
    them: the same file either way.
    """
    from ankle_jax.store import cube
    from ankle_jax.workflows._sweep import (check_output_path, chunk_cells, chunk_task, identity_fingerprint,
                                            write_sweep)

    path = Path(path)
    check_output_path(path)
    catalog = catalog_mod.load_catalog(*spec.motors_files)
    plan = grid.make_plan(spec, gait_set, catalog, kernel=kernel)
    ident = set_identity(spec, gait_set, catalog, plan, kernel)
    motors = catalog.subset(list(spec.motors))
    full_meta = {**(meta or {}), "gait_set": gait_set.source, "gait_set_sha256": gait_set.sha256,
                 "motors": list(spec.motors), "options": spec.options.asdict(),
                 "motor_tables": dict(zip(motors.names, motors.entries)), "regen": spec.regen,
                 "topology": spec.topology, "objective": f"weighted {spec.objective}",
                 "reduced_over": list(spec.reduce), "weights": dict(zip(gait_set.names, gait_set.weights.tolist())),
                 "kernel": kernel, "identity": ident}
    est = set_estimate(spec, len(gait_set))
    grid.check_estimate(est, path, force=force)
    axes = tuple(a for a in plan.grid if a not in spec.reduce)
    coords = {a: ((a,), np.asarray(plan.grid[a]), {"units": "" if a == "motor" else quantities.get(a).storage_unit})
              for a in axes}
    coords |= {"condition": (("condition",), np.asarray(gait_set.names), {"units": ""}),
               "weight": (("condition",), gait_set.weights, {"units": "strides/day"})}
    coords |= {f"grid_{a}": ((f"grid_{a}",), np.asarray(plan.grid[a]), {"units": quantities.get(a).storage_unit})
               for a in spec.reduce}
    variables = {m.name: (("condition", *axes), np.uint8 if m.name == "feasible" else np.float32,
                          0 if m.name == "feasible" else np.nan,
                          {"units": m.storage_unit} | ({"bool": True} if m.name == "feasible" else {}))
                 for m in quantities.METRICS}
    variables |= {n: (axes, np.uint8 if n == "feasible_all" else np.int32 if n == "binding_condition" else np.float32,
                      0 if n == "feasible_all" else -1 if n == "binding_condition" else np.nan, _AGG_ATTRS[n])
                  for n in grid.AGGREGATES}
    variables |= {f"argmin_{a}": (axes, np.int32, -1, {"units": "1", "comment": f"index into grid_{a}"})
                  for a in spec.reduce}
    grid_shape = [len(v) for v in plan.grid.values()]
    chunking = {"tile": {"grid_shape": grid_shape, "tile": list(map(int, plan.cube_tile)),
                         "grid_axes": list(plan.grid), "reduced_over": list(spec.reduce)}}

    def create(tmp):
        return cube.CubeWriter.create_dataset(
            tmp, kind="set", coords=coords, variables=variables, chunking=chunking, meta=full_meta, identity=ident,
            attrs={"topology": spec.topology}, gaits={c.name: c.gait for c in gait_set.conditions},
            compression=spec.compression)

    task = chunk_task(identity_fingerprint(ident), _set_state,
                      (spec, gait_set, catalog, kernel), _set_chunk, here=plan)
    t0 = time.perf_counter()
    w = write_sweep(path, ident, create, task, overwrite=overwrite, source=source,
                    cells_of=chunk_cells(plan.grid, plan.cube_tile),
                    on_start=None if on_estimate is None else lambda: on_estimate(est),
                    progress=None if progress is None else lambda done: progress(done, spec.cells))
    return SetSweepResult(str(path), plan.n_chunks, w.chunks, time.perf_counter() - t0, w.complete)


@dataclasses.dataclass(frozen=True)
class SetBest:
    """The best design of a set sweep for the day, and for one condition only.

    Each of ``day`` and ``only`` is a dict: the design axes (motor, n, k_s, k_p, theta_eq_deg),
    ``E_elec_weighted_J`` and ``E_elec_weighted_Wh`` (its day), ``feasible_all``,
    ``binding_condition``, and the chosen condition's ``E_elec_J`` and ``feasible``; None where no
    design qualifies (``day``: feasible in every condition; ``only``: feasible in that condition).
    ``closest``: where no design is feasible all day, the least overloaded one (the least largest
    constraint ratio over every condition), so the answer says how far the swept designs fall short.
    """

    condition: str
    day: dict | None
    only: dict | None
    closest: dict | None = None

    @property
    def extra_J_per_day(self) -> float | None:
        """What designing for ``condition`` only costs on the day (J/day), where both are feasible."""
        if self.day is None or self.only is None or not self.only["feasible_all"]:
            return None
        return self.only["E_elec_weighted_J"] - self.day["E_elec_weighted_J"]


def _row(ds, flat: int, condition: str) -> dict:
    axes = [d for d in ds["E_elec_weighted_J"].dims]
    idx = np.unravel_index(flat, ds["E_elec_weighted_J"].shape)
    out = {}
    for a, i in zip(axes, idx):
        v = ds[a].values[i]
        out[a] = str(v) if a == "motor" else float(v)
    for a in ds.attrs["reduced_over"]:
        out[a] = float(ds[f"grid_{a}"].values[int(ds[f"argmin_{a}"].values[idx])])
    sel = dict(zip(axes, idx))
    e = float(ds["E_elec_weighted_J"].values[idx])
    names = list(ds["condition"].values)
    c = names.index(condition)
    out.update(E_elec_weighted_J=e, E_elec_weighted_Wh=e / 3600.0, feasible_all=bool(ds["feasible_all"].values[idx]),
               binding_condition=names[int(ds["binding_condition"].values[idx])],
               E_elec_J=float(ds["E_elec_J"].values[(c,) + tuple(sel.values())]),
               feasible=bool(ds["feasible"].values[(c,) + tuple(sel.values())]))
    return out


def energy_names(ds) -> tuple[str, str]:
    """(the day's, one condition's) energy a set cube ranks by: with regeneration (``E_elec_weighted_J``,
    ``E_elec_J``) or, where its sweep's objective is the energy without it, ``E_elec_noregen_*``."""
    noregen = "noregen" in str(ds.attrs.get("objective", ""))
    return ("E_elec_noregen_weighted_J", "E_elec_noregen_J") if noregen else ("E_elec_weighted_J", "E_elec_J")


def stored_worst(ds) -> np.ndarray:
    """Each cell's largest stored constraint ratio over every constraint and condition, on a set cube's
    day grid (motor, <axes>): how far a design is from feasible all day (float64; NaN where a ratio is NaN)."""
    return np.max(gaitset_mod.worst_ratio({k: ds[k].values for k in quantities.CONSTRAINTS}), axis=0)


def best_for_set(ds, condition: str | None = None) -> SetBest:
    """Best for the day (min weighted energy among designs feasible in every condition) next to the
    best for ``condition`` only (min of its energy per stride among designs feasible there; default
    the condition named ``level_natural``, else the heaviest-weighted), from a ``sweep_set``
    dataset; the energy is the sweep's own objective's, with or without regeneration
    (``energy_names``)."""
    names = [str(x) for x in ds["condition"].values]
    if condition is None:
        condition = "level_natural" if "level_natural" in names else names[int(np.argmax(ds["weight"].values))]
    if condition not in names:
        raise InputError("condition", f"{condition!r} is not a condition of the set ({', '.join(names)})")
    c = names.index(condition)
    day_key, one_key = energy_names(ds)
    e_day = np.where(ds["feasible_all"].values, ds[day_key].values, np.inf).reshape(-1)
    e_one = np.where(ds["feasible"].values[c], ds[one_key].values[c], np.inf).reshape(-1)
    day = _row(ds, int(np.argmin(e_day)), condition) if np.isfinite(e_day).any() else None
    only = _row(ds, int(np.argmin(e_one)), condition) if np.isfinite(e_one).any() else None
    closest = None
    if day is None:
        worst = stored_worst(ds).reshape(-1)
        worst = np.where(np.isnan(worst), np.inf, worst)
        if np.isfinite(worst).any():
            closest = _row(ds, int(np.argmin(worst)), condition) | {"worst_ratio": float(np.min(worst))}
    return SetBest(condition, day, only, closest)


def _cell_designs(ds, flat: np.ndarray) -> tuple[dict, np.ndarray]:
    """The design of each flat cell of a set cube's day grid (motor, n, k_s, k_p, theta_eq_deg, the
    reduced axes' from their argmin) and its index on every axis but the motor (``_best.distinct``)."""
    dims = list(ds["E_elec_weighted_J"].dims)
    at = np.unravel_index(np.asarray(flat, np.int64), ds["E_elec_weighted_J"].shape)
    out, index = {}, []
    for a, i in zip(dims, at):
        v = ds[a].values[i]
        out[a] = v.astype(str) if a == "motor" else np.asarray(v, np.float64)
        if a != "motor":
            index.append(i)
    for a in ds.attrs["reduced_over"]:
        j = ds[f"argmin_{a}"].values[at].astype(np.int64)
        out[a] = np.asarray(ds[f"grid_{a}"].values[j], np.float64)
        index.append(j)
    return {**{k: np.full(len(flat), v) for k, v in model.ABSENT.items()}, **out}, np.stack(index, axis=1)


def set_designs(ds, gait_set: GaitSet, catalog, options, top: int) -> dict[str, list[dict]]:
    """Each motor's ``top`` best distinct designs for the day, re-evaluated in float64 in every condition;
    where no design of the cube is feasible in every condition, each motor's ``top`` least overloaded.

    As ``best`` on a plain cube: the candidates are the cells feasible in every condition with the
    least stored (float32) energy for the day (``energy_names``), as many as ``_best.best_designs``
    examines; each is evaluated in every condition at once (``gaitset.evaluate_stacked``), ranked
    by its float64 energy for the day among those feasible in every condition, and thinned to
    distinct designs (none within one grid step on every axis of a better one). Where nothing is
    feasible all day the candidates are the cells of least stored largest constraint ratio (over
    every constraint and condition), ranked by their float64 one (``worst_ratio``). A row: the
    design, its day (``E_elec_weighted_J``, ``E_elec_noregen_weighted_J``, J/day, and in Wh),
    ``feasible_all``, the binding condition and constraint, ``at_limit`` (constraint ratios ≥
    ``LIMIT_RATIO``, with the condition of the largest) and ``at_edge``.
    """
    from ankle_jax.workflows._best import LIMIT_RATIO, MAX_CANDIDATES, axis_edges, distinct

    day_key, _ = energy_names(ds)
    names, w = list(gait_set.names), np.asarray(gait_set.weights, np.float64)
    stacked = gait_set.stacked()
    M = len(ds["motor"])
    key = np.where(ds["feasible_all"].values, ds[day_key].values.astype(np.float64), np.inf)
    key = np.where(np.isnan(key), np.inf, key).reshape(M, -1)
    overloaded = not np.isfinite(key).any()
    if overloaded:  # nothing feasible all day: rank by the largest stored constraint ratio instead
        worst = stored_worst(ds)
        key = np.where(np.isnan(worst), np.inf, worst).reshape(M, -1)
    axes = [a for a in ds["E_elec_weighted_J"].dims if a != "motor"]
    grid_axes = {**{a: ds[a].values for a in axes}, **{a: ds[f"grid_{a}"].values for a in ds.attrs["reduced_over"]}}
    near = 3 ** sum(1 for v in grid_axes.values() if len(v) > 1)  # a cell and its neighbours
    want = min(max(4 * top, top + 8) * near, max(MAX_CANDIDATES, 4 * top))
    per = key.shape[1]
    out = {}
    for m, motor in enumerate(ds["motor"].values.astype(str)):
        ok = np.flatnonzero(np.isfinite(key[m]))
        cand = ok[np.argsort(key[m, ok], kind="stable")[:want]] + m * per
        if not cand.size:
            out[motor] = []
            continue
        d, index = _cell_designs(ds, cand)
        pad = np.minimum(np.arange(1 << int(np.ceil(np.log2(len(cand))))), len(cand) - 1)  # one compile per 2^k
        met = gaitset_mod.evaluate_stacked(model.Design.make(d["n"][pad], k_s=d["k_s"][pad], k_p=d["k_p"][pad],
                                                             theta_eq_deg=d["theta_eq_deg"][pad]),
                                           catalog[motor], stacked, options)
        cols = {k: np.asarray(getattr(met, k), np.float64)[:, :len(cand)]
                for k in (*quantities.CONSTRAINTS, "E_elec_J", "E_elec_noregen_J")}  # (C, B)
        feas = gaitset_mod.feasible_all(np.asarray(met.feasible)[:, :len(cand)])
        e_day = {"E_elec_weighted_J": gaitset_mod.weighted_sum(cols["E_elec_J"], w),
                 "E_elec_noregen_weighted_J": gaitset_mod.weighted_sum(cols["E_elec_noregen_J"], w)}
        ratios = {k: cols[k] for k in quantities.CONSTRAINTS}
        per_condition = gaitset_mod.worst_ratio(ratios)  # (C, B)
        largest = np.max(np.where(np.isnan(per_condition), np.inf, per_condition), axis=0)  # (B,)
        bind = gaitset_mod.binding_index(ratios)
        rows = []
        for j in (np.flatnonzero(np.isfinite(largest)) if overloaded else np.flatnonzero(feas)):
            r = {"flat_index": int(cand[j]), "motor": motor, **{a: float(d[a][j]) for a in grid_axes},
                 **{k: float(v[j]) for k, v in e_day.items()},
                 "E_elec_weighted_Wh": float(e_day["E_elec_weighted_J"][j]) / gaitset_mod.J_PER_WH,
                 "feasible_all": bool(feas[j]), "binding_condition": names[int(bind[j])]}
            worst = {k: v[int(bind[j]), j] for k, v in ratios.items()}
            r["binding_constraint"] = max(worst, key=lambda k: -np.inf if np.isnan(worst[k]) else worst[k])
            if overloaded:
                r["worst_ratio"] = float(largest[j])
            limits = []
            for k, v in ratios.items():
                c = int(np.argmax(np.where(np.isnan(v[:, j]), -np.inf, v[:, j])))
                if v[c, j] >= LIMIT_RATIO:
                    limits.append(f"{k} ({names[c]})")
            rows.append((float(largest[j] if overloaded else e_day[day_key][j]), r, index[j], limits))
        rows.sort(key=lambda t: t[0])
        if not rows:  # every candidate fails in float64 (or none has a finite ratio)
            out[motor] = []
            continue
        keep = distinct([t[1] for t in rows], np.asarray([t[2] for t in rows]).reshape(len(rows), -1), top)
        flags = {id(t[1]): t[3] for t in rows}
        out[motor] = [{**r, "at_limit": flags[id(r)], "at_edge": axis_edges(grid_axes, r)} for r in keep]
    return out


def set_row_design(row: dict):
    """The ``model.Design`` of a set cube's row (``best_for_set``'s, a front's): the axes the topology
    lacks take their neutral values (rigid series spring, no parallel spring)."""
    return model.Design.make(row["n"], k_s=row.get("k_s", np.inf), k_p=row.get("k_p", 0.0),
                             theta_eq_deg=row.get("theta_eq_deg", 0.0))


class SetAnswers(NamedTuple):
    """``best`` of a set cube: ``best_for_set``'s rows, each rechecked in float64 in every condition.

    ``results``: "day", "closest", "only" -> ``gaitset.SetMetrics`` of that row (absent where
    ``best`` has no such row); ``options`` and ``catalog`` as stored; ``regen`` whether the sweep
    counted regeneration; ``dataset`` the cube as ``store.open_dataset`` reads it."""

    path: str
    topology: str
    objective: str
    gait_set: GaitSet
    best: SetBest
    results: dict
    options: object
    catalog: object
    regen: bool
    dataset: object
    refined: tuple | list = ()  # the cube's 'refined' group (``refine``), as rows
    designs: dict | None = None  # motor -> its best distinct designs for the day (``set_designs``)

    @property
    def day_energy(self) -> str:
        """The day's energy the cube ranks by (``energy_names``): ``designs`` are ordered by it."""
        return energy_names(self.dataset)[0]

    @property
    def recommendation(self) -> str:
        """One paragraph: ``set_recommendation`` of the answer."""
        return set_recommendation(self.best, self.topology)

    def as_dict(self, battery_wh_per_kg: float = gaitset_mod.DEFAULT_SPECIFIC_ENERGY_WH_PER_KG) -> dict:
        """The answer as ``best --json`` writes it: each row (None where none qualifies) with its float64
        recheck in every condition (``set_json``), the refined designs and the recommendation."""
        from ankle_jax._json import json_number

        out = {"path": self.path, "topology": self.topology, "condition": self.best.condition}
        for key, row in self.rows():
            out[key] = None if row is None else {
                **{k: json_number(v) if isinstance(v, float) else v for k, v in row.items()},
                **set_json(self.results[key], self.gait_set, regen=self.regen, battery_wh_per_kg=battery_wh_per_kg)}
        designs = {m: [{k: json_number(v) if isinstance(v, float) else v for k, v in r.items()} for r in rows]
                   for m, rows in (self.designs or {}).items()}
        return out | {"designs": designs, "refined": list(self.refined), "recommendation": self.recommendation}

    def rows(self) -> list[tuple[str, dict | None]]:
        """(key, row) in the order they are shown: the day's best, the least overloaded where nothing
        is feasible all day, the best for one condition only."""
        b = self.best
        return [("day", b.day), *([("closest", b.closest)] if b.closest is not None else []), ("only", b.only)]


def set_recommendation(best: SetBest, topology: str) -> str:
    """One paragraph from a set cube's best rows: the lowest energy for the day (Wh per day, binding condition)
    and what designing for ``best.condition`` only costs on the day, or the least overloaded design."""
    from ankle_jax.workflows._best import TOPOLOGY_NAMES, design_text

    day, only, name = best.day, best.only, TOPOLOGY_NAMES.get(topology, topology)
    if day is None:
        c = best.closest
        return ("No design is feasible in every condition." if c is None else
                f"No design is feasible in every condition: the least overloaded is {name} with {c['motor']} "
                f"({design_text({**model.ABSENT, **c})}), its largest constraint "
                f"ratio {c['worst_ratio']:.3g}x its limit.")
    row = {**model.ABSENT, **day}
    text = (f"Lowest energy for the day: {name} with {day['motor']} ({design_text(row)}), "
            f"{day['E_elec_weighted_Wh']:.4g} Wh per day; binding condition {day['binding_condition']}.")
    if best.extra_J_per_day is not None:
        text += f" The best design for {best.condition} only costs {best.extra_J_per_day / 3600:+.3g} Wh per day more."
    elif only is not None:
        text += f" The best design for {best.condition} only is not feasible all day."
    return text


def set_answers(path, condition: str | None = None, top: int = 5) -> SetAnswers:
    """Open a set cube and answer ``best_for_set(ds, condition)``, every row rechecked in float64
    (``gaitset.evaluate_set``) in every condition with the stored options and catalog, and each
    motor's ``top`` best distinct designs for the day (``set_designs``)."""
    import json

    from ankle_jax.errors import check_count
    from ankle_jax.physics.gaitset import evaluate_set
    from ankle_jax.store import dataset as store

    check_count("top", top)
    ds = store.open_dataset(path)
    gs = store.gait_set(path)
    meta = json.loads(ds.attrs["meta"])
    b = best_for_set(ds, condition)
    cat, options = store.set_catalog(meta), store.options(meta)
    results = {key: evaluate_set(set_row_design(row), cat[row["motor"]], gs, options)
               for key, row in (("day", b.day), ("closest", b.closest), ("only", b.only)) if row is not None}
    designs = set_designs(ds, gs, cat, options, top)
    return SetAnswers(str(path), ds.attrs["topology"], ds.attrs["objective"], gs, b, results, options, cat,
                      bool(meta.get("regen", True)), ds, designs=designs)


def set_json(result, gait_set: GaitSet, *, regen: bool, battery_wh_per_kg: float) -> dict:
    """A ``gaitset.SetMetrics`` as JSON (the aggregates, each condition's metrics, the battery and the set's
    inputs), as ``evaluate --json``, ``best --json`` and ``refine --json`` write it."""
    from ankle_jax._json import json_number as jsonable

    battery = result.battery_mass_kg(battery_wh_per_kg, regen=regen)
    return {
        "conditions": {n: {k: jsonable(v) for k, v in m.items()} for n, m in result.conditions.items()},
        "weights": dict(zip(result.names, result.weights)),
        "E_elec_weighted_J": jsonable(result.E_elec_weighted_J),
        "E_elec_weighted_Wh": jsonable(result.E_elec_weighted_Wh),
        "E_elec_noregen_weighted_J": jsonable(result.E_elec_noregen_weighted_J),
        "feasible": result.feasible,
        "binding_condition": result.binding_condition,
        "binding_constraint": result.binding_constraint,
        "battery": {"specific_energy_Wh_per_kg": battery_wh_per_kg, "mass_kg": jsonable(battery),
                    "energy": "E_elec_weighted_J" if regen else "E_elec_noregen_weighted_J"},
        "gait_set": {"source": gait_set.source, "sha256": gait_set.sha256, "conditions": {
            c.name: {"gait": c.gait.source if c.gait.source in gait_mod.BUILTIN else c.gait.source.rsplit("/", 1)[-1],
                     "sha256": c.gait.sha256, "weight": c.weight, "mass_kg": c.gait.mass,
                     "harmonics": c.gait.harmonics, "samples": c.gait.samples, "stride_time_s": c.gait.stride_time,
                     "angle_offset_deg": c.gait.angle_offset_deg, "periodic": c.gait.periodic}
            for c in gait_set.conditions}},
    }


#: Objectives of a set front: the day's aggregates, or ``<metric>_worst`` (the worst condition's value).
SET_DEFAULT_OBJECTIVES = ("E_elec_weighted_J", "P_elec_peak_W_worst")


def set_objective(ds, name: str) -> tuple[np.ndarray, str]:
    """(values over the stored cells, sense) of a set objective: ``E_elec_weighted_J``,
    ``E_elec_noregen_weighted_J`` (J/day, min), or ``<metric>_worst``: the metric's worst condition
    (max over conditions for a 'min' metric, min for a 'max' one)."""
    if name in ("E_elec_weighted_J", "E_elec_noregen_weighted_J"):
        return ds[name].values.astype(np.float64), "min"
    if name.endswith("_worst") and name[:-6] in quantities.OBJECTIVE_METRICS:
        q = quantities.get(name[:-6])
        v = ds[q.name].values.astype(np.float64)
        return (np.max(v, axis=0) if q.sense == "min" else np.min(v, axis=0)), q.sense
    known = ["E_elec_weighted_J", "E_elec_noregen_weighted_J"] + [f"{m}_worst" for m in quantities.OBJECTIVE_METRICS]
    raise InputError("objectives", f"unknown set objective {name!r} (known: {', '.join(known)})")


def set_pareto_front(ds, objectives=SET_DEFAULT_OBJECTIVES, *, duplicates: str = "first") -> list[dict]:
    """The exact Pareto front of the designs feasible in every condition, on set objectives; one
    dict per front design (its axes, objective values and flat index), sorted by the first objective.
    ``duplicates``: designs with identical objective values, the lowest flat index or all
    (``pareto.nondominated``)."""
    from ankle_jax.engine import pareto

    names = list(objectives)
    if not 2 <= len(names) <= 4 or len(set(names)) != len(names):
        raise InputError("objectives", f"2 to 4 distinct objectives, got {names}")
    cols = [set_objective(ds, n) for n in names]
    feas = ds["feasible_all"].values.reshape(-1)
    vals = np.stack([c[0].reshape(-1) for c in cols], axis=1)
    rows = np.flatnonzero(feas)
    mask = pareto.nondominated(vals[rows], [c[1] for c in cols], duplicates=duplicates, index=rows)
    front = rows[mask]
    front = front[np.argsort(vals[front, 0], kind="stable")]
    out = []
    for flat in front:
        r = _row(ds, int(flat), str(ds["condition"].values[0]))
        out.append({**{k: r[k] for k in r if k in ("motor", "n", "k_s", "k_p", "theta_eq_deg")},
                    **{n: float(vals[flat, i]) for i, n in enumerate(names)},
                    "binding_condition": r["binding_condition"], "flat_index": int(flat)})
    return out


# --- refinement of a set sweep's best cells ------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class SetRefined:
    """One refined start: the grid cell it started from, the refined design and both exact results."""

    motor: str
    start: dict  # n, k_s, k_p, theta_eq_deg
    design: dict
    start_result: object  # gaitset.SetMetrics, float64, every condition
    result: object
    evaluations: int

    @property
    def improvement(self) -> float:
        a, b = self.start_result.E_elec_weighted_J, self.result.E_elec_weighted_J
        return (a - b) / abs(a) if a else 0.0


def _starts(ds, top: int) -> list[dict]:
    """The best ``top`` stored cells feasible in every condition (by the day's energy), per motor."""
    e = np.where(ds["feasible_all"].values, ds["E_elec_weighted_J"].values, np.inf)
    out = []
    for m in range(e.shape[0]):
        flat = np.argsort(e[m].reshape(-1), kind="stable")[:top]
        for f in flat:
            if np.isfinite(e[m].reshape(-1)[f]):
                idx = int(np.ravel_multi_index((m,) + np.unravel_index(f, e.shape[1:]), e.shape))
                out.append(_row(ds, idx, str(ds["condition"].values[0])))
    return out


@in_float64
def refine_set(ds, gait_set: GaitSet, *, top: int = 4, bounds=None, options=None, iterations: int = 60,
               catalog=None, refine_options=None) -> list[SetRefined]:
    """Refine the best cells of a set sweep for the day's energy with every condition's constraints.

    The starts are each motor's best ``top`` stored cells feasible in every condition.
    ``refinement.refine`` over the set: the optax augmented Lagrangian on the smoothed problem (the
    day's Σ_c w_c·E_elec,c, J per day; the constraints of eqs. (8)–(11) in every condition), the
    exact float64 choice among its candidates (the start included, so never worse), then up to
    ``iterations`` steps of the exact pattern search from the chosen design. Within ``bounds``
    (default ``refinement.Bounds()``) over the topology's free parameters; every result is
    rechecked with ``gaitset.evaluate_set`` in every condition.
    """
    from ankle_jax.engine import refinement
    from ankle_jax.physics.gaitset import evaluate_set

    topology = ds.attrs["topology"]
    bounds = bounds or refinement.Bounds()
    options = options or model.ModelOptions()
    catalog = catalog or catalog_mod.load_catalog()
    rows = _starts(ds, top)
    if not rows:
        return []
    names = [r["motor"] for r in rows]
    starts = model.Design.make(np.array([r["n"] for r in rows]),
                               **{k: np.array([r.get(k, dflt) for r in rows])
                                  for k, dflt in (("k_s", np.inf), ("k_p", 0.0), ("theta_eq_deg", 0.0))})
    res = refinement.refine(starts, catalog.subset(names).motors, gait_set,
                            refine_options or refinement.RefineOptions(), free=topology, objective="E_elec_J",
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
                              0 if res.evaluations is None else int(res.evaluations[i])))
    return out

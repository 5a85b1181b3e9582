"""What a file's report shows, gathered in one pass over the workflows (no drawing, no HTML).

A plain cube's (``report_contents``): ``best_designs``, the front, a feasibility slice. A drive
file's (``drive_report_contents``), over one gait or a day, argmin or fronts kept: ``drive_best``'s
answers and ``drive_pareto``'s front as ``best`` and ``pareto`` give them; the binding map counts
the stored ``binding_condition`` of the feasible cells; the stride curves of the recommended
design are the explorer's float64 ``design_curves`` (paper eqs. 1–7). A drive file keeps only
feasible optima, so where none is feasible ``drive_best`` answers the least overloaded designs of
every (drive, stage ratio, spring configuration) swept (or an even sample). A gait-set cube's
page is drawn from ``set_answers`` (``present.report_html``).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import NamedTuple

import numpy as np

from ankle_jax.errors import InputError
from ankle_jax.store import cube as cube_mod
from ankle_jax.store import dataset as store
from ankle_jax.engine import pareto
from ankle_jax.physics.catalog import Catalog
from ankle_jax.physics.gait import Gait
from ankle_jax.physics.model import ModelOptions
from ankle_jax.workflows._best import (RATIO_VALUES, BestDesigns, DriveBest, best_designs, cell_values, cell_view,
                                      drive_best, gearbox_key, stored_cells, stored_what)
from ankle_jax.workflows._explore import design_curves
from ankle_jax.workflows._feasibility import default_y, feasibility_slice
from ankle_jax.workflows._pareto import (check_objectives_in_cube, default_objectives, drive_pareto, objective_blocks,
                                        kg_prices, parse_drive_objectives, pareto_front, stored_front)

#: at most this many feasible points drawn behind the front
BACKGROUND_POINTS = 20000


class ReportContents(NamedTuple):
    """Everything ``ankle_jax.report`` draws and tabulates for one cube."""

    path: str
    topology: str
    axes: dict  # stored axis -> length
    best: BestDesigns
    objectives: tuple[str, ...]
    senses: tuple[str, ...]
    front: dict | None  # the Pareto table (stored group when it matches, else computed); None: nothing feasible
    background: np.ndarray  # (b, k) sample of the feasible designs' objective values
    feasibility: dict  # feasibility_slice over (x, y) (nothing feasible: the binding limits alone)
    gait: Gait
    catalog: Catalog
    options: ModelOptions


def _background(c, names) -> np.ndarray:
    """An evenly strided sample (≤ 2·BACKGROUND_POINTS) of the feasible designs' objective values.

    The stride doubles whenever the sample outgrows its budget, so memory stays bounded."""
    stride, offset = 1, 0
    sample = np.empty((0, len(names)))
    for _, vals in objective_blocks(c, names):
        take = vals[(-offset) % stride::stride]
        offset = (offset + len(vals)) % stride
        sample = np.concatenate([sample, take])
        while len(sample) > 2 * BACKGROUND_POINTS:
            sample, stride = sample[::2], stride * 2
    return sample


def report_contents(path, *, objectives: str | None = None, top: int = 5) -> ReportContents:
    """Best designs, Pareto front and background, feasibility slice and model inputs of a cube
    (``objectives``: the front's, default ``default_objectives``)."""
    names, senses = pareto.parse_objectives(objectives or default_objectives(path))
    with cube_mod.open(path) as c:
        check_objectives_in_cube(c, names)
        best = best_designs(path, top)
        feasible = best.smallest_feasible_motor is not None
        if not (feasible or best.closest):  # an unfinished cube, or no valid cell at all
            raise c.nothing_found()
        table, background = None, np.empty((0, len(names)))
        if feasible:
            table = stored_front(path, names, senses)
            if table is None:
                table = pareto_front(path, names, store=False).table
            table = {**table, **kg_prices(table, names, senses)}  # a front stored before it was priced, too
            background = _background(c, names)
        x = "n" if "n" in c.axes else next(iter(c.axes))
        objective = best.objective if best.objective in c.metric_names else "E_elec_J"
        sl = feasibility_slice(c, x, default_y(c, x), objective)  # nothing feasible: the binding limits alone
        return ReportContents(str(path), c.topology, {k: len(v) for k, v in c.axes.items()}, best, names, senses,
                              table, background, sl, c.gait(), c.catalog(), c.options())


#: drives listed in the binding map (those with the most feasible cells)
BINDING_DRIVES = 40


class DriveReportContents(NamedTuple):
    """Everything the drive-file report draws and tabulates."""

    path: str
    many: bool  # over a gait set
    swept: dict  # what was swept (catalog, drives, axes, model, mass, units, what was kept)
    conditions: list  # over a set: {"name", "weight", "stride_time", "source", "mass"} per condition
    best: DriveBest | None  # drive_best's answers; None: nothing feasible
    objectives: tuple[str, ...]
    senses: tuple[str, ...]
    front: dict | None  # drive_pareto's front; None: nothing feasible
    background: np.ndarray  # (b, k) sample of the feasible cells' objective values
    binding: dict | None  # over a set: counts of the binding condition, in all and per drive
    recommended: dict | None  # the row whose stride curves are drawn
    recommended_as: str  # what it is ("lowest energy", "least overloaded")
    curves: dict | None  # ``design_curves``'s dict of it, one entry per condition
    closest: list  # nothing feasible: the least overloaded designs (float64 rows + worst_ratio, binding_constraint)
    closest_note: str  # which designs ``closest`` was chosen from


def _drive_swept(ds, meta, gait) -> dict:
    """What was swept, from the file's coordinates and ``meta``."""
    rows = meta.get("catalog_rows", {})
    spec = meta.get("spec") or {}
    explicit = spec.get("pairs") or (spec.get("drives") if isinstance(spec.get("drives"), dict) else {}).get("pairs")
    if meta.get("drives") == "paper":
        selection = "paper motors, each with an ideal gearbox (r_g = 1, no limits)"
    elif explicit:  # at the top of a drive spec, or in a sweep spec's [drives] table
        selection = f"{len(explicit)} explicit (motor, gearbox) pairs"
    else:
        f = [f"{k.split('_')[0]} filter {meta[k]!r}" for k in ("motor_filter", "gearbox_filter") if meta.get(k)]
        selection = "every compatible pair passing the " + " and ".join(f) if f else "every compatible pair"
    configs = store.spring_configs(ds)
    springs = {k: np.unique(v) for k, v in configs.items()}
    many = "weights" in meta
    mass = sorted({c.gait.mass for c in gait.conditions}) if many else [gait.mass]
    cap = float(meta.get("max_energy_J", math.inf))
    return {"catalog": Path(str(meta.get("catalog", ""))).name or str(meta.get("catalog", "")),
            "drives": ds.sizes["drive"], "motors": len(rows.get("motors", {})),
            "gearboxes": len(rows.get("gearboxes", {})), "selection": selection,
            "stage_ratio": np.asarray(ds.ratio.values, np.float64), "springs": springs,
            "configs": len(configs["k_s"]), "options": dict(meta.get("options", {})),
            "objective": meta.get("objective", ""), "max_energy_J": cap,
            "stage_efficiency": float(meta.get("stage_efficiency", 1.0)), "keep": meta.get("keep", "argmin"),
            "stored": stored_what(meta, ds.dims),
            "front_size": ds.sizes.get("front", 0), "body_mass_kg": mass,
            "energy_unit": "J per day" if many else "J per stride", "gait": None if many else str(gait.source),
            "gait_set": str(meta.get("gait_set", "")) if many else None,
            "paper": meta.get("drives") == "paper", "actuator_mass": meta.get("actuator_mass", "")}


def _drive_background(path, ds, v, names) -> np.ndarray:
    """The feasible stored cells' values on the objectives, an even sample of at most BACKGROUND_POINTS."""
    idx = np.flatnonzero(v["feasible"])
    idx = idx[::max(1, math.ceil(len(idx) / BACKGROUND_POINTS))]
    read = [n for n in names if n not in (*RATIO_VALUES, "system_mass_kg") and n not in ds.data_vars]
    extra = store.open_dataset(path, variables=read) if read else None
    cols = [cell_values(extra if n in read else ds, v, n)[idx] for n in names]
    return np.stack(cols, axis=1) if cols else np.empty((0, len(names)))


def _drive_binding_map(path, ds, v, names) -> dict:
    """How often each condition binds (has the largest constraint ratio) among the feasible cells,
    in all and per drive (drives with the most feasible cells first)."""
    bc = store.open_dataset(path, variables=["binding_condition"])["binding_condition"].values.reshape(-1)
    ok = v["feasible"]
    K = v["per_drive"]
    per = np.zeros((v["shape"][0], len(names)), np.int64)
    d = np.flatnonzero(ok) // K
    np.add.at(per, (d, bc[ok]), 1)
    order = np.argsort(-per.sum(axis=1), kind="stable")
    order = order[per[order].sum(axis=1) > 0]
    return {"conditions": list(names), "total": per.sum(axis=0).tolist(),
            "per_drive": [(str(ds.drive.values[i]), per[i].tolist()) for i in order[:BINDING_DRIVES]],
            "drives_with_feasible": len(order)}


def drive_binding(path) -> dict:
    """A drive file over a gait set: how often each condition binds among its feasible stored cells, in all and
    per drive (``drive_report_contents``'s ``binding``). One gait, or nothing feasible: a one-line error."""
    ds, meta = stored_cells(path)
    v = cell_view(ds)
    if not v["many"]:
        raise InputError("cube", f"{path} is a drive file over one gait: no condition binds (sweep a gait set)")
    if not v["feasible"].any():
        raise InputError("cube", f"{path}: no stored design is feasible in every condition, so none binds")
    return _drive_binding_map(path, ds, v, store.gait(path).names)


def drive_report_contents(path, *, objectives: str | None = None, top: int = 5) -> DriveReportContents:
    """The answers, front, binding map, curves and sweep description of a drive file.

    ``objectives``: the front's (``drive_pareto``; default ``default_objectives``); ``top``: the
    drives ``drive_best`` lists."""
    if not (isinstance(top, int) and top >= 1):
        raise InputError("top", f"must be an integer >= 1, got {top!r}")
    spec = objectives or default_objectives(path)
    # one read of the cells, with the variables the objectives name (checked as drive_pareto checks them)
    ds, meta = stored_cells(path, extra=[x.strip().partition(":")[0] for x in spec.split(",")])
    names, senses = parse_drive_objectives(spec, ds)
    v = cell_view(ds)
    many = v["many"]
    cat, gait, options = store.drive_catalog(path), store.gait(path), store.options(meta)
    conditions = ([{"name": c.name, "weight": float(c.weight), "stride_time": float(c.gait.stride_time),
                    "source": str(c.gait.source), "mass": float(c.gait.mass)} for c in gait.conditions]
                  if many else [])
    swept = _drive_swept(ds, meta, gait)
    gaits = [(c.name, c.gait) for c in gait.conditions] if many else [("stride", gait)]
    feasible = bool(v["feasible"].any())
    background = _drive_background(path, ds, v, names) if feasible else np.empty((0, len(names)))
    binding = _drive_binding_map(path, ds, v, gait.names) if many and feasible else None
    ds = ds.drop_vars(list(ds.data_vars))  # the coordinates only: drive_pareto and drive_best read the cells again
    del v
    res = drive_best(path, top=top)  # where nothing is feasible: the least overloaded designs
    closest, note = res.closest, res.closest_note
    if feasible:
        front, best = drive_pareto(path, spec), res
        rec, rec_as = best.answers["lowest_energy"], "lowest energy"
    else:
        front, best = None, None
        rec, rec_as = (closest[0], "least overloaded") if closest else (None, "")
    curves = None
    if rec is not None:
        motors, _ = cat.drives([(rec["motor"], gearbox_key(rec["gearbox"]))],
                               stage_efficiency=float(meta.get("stage_efficiency", 1.0)))
        axes = {k: np.asarray([rec[k]], np.float64) for k in ("n", "k_s", "k_p", "theta_eq_deg")}
        curves = design_curves(axes, motors, gaits, options)[0]
    return DriveReportContents(str(path), many, swept, conditions, best, names, senses, front, background, binding,
                               rec, rec_as, curves, closest, note)

"""Drive files: the sweep over catalog drives written chunk by chunk (``sweep_drives_to``), and the
answers from it: the best drives, their front, their polish.

A drive file stores, per (drive, stage ratio), the optimum of one sweep pass (its objective and
energy cap) re-evaluated in float64. ``drive_best`` ranks drives by their best stored cell (by
energy or mass, optionally under an energy per stride) and re-evaluates the winners with
``model.evaluate_drive``; ``drive_pareto`` is the exact front of the stored optima (not of every
spring design); ``refine_drives`` polishes the best drives' springs and stage ratio exactly.
"""

from __future__ import annotations

import dataclasses
import math
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from ankle_jax.store import cube, dataset as store
from ankle_jax.physics import catalog as catalog_mod
from ankle_jax.physics import gaitset as gaitset_mod
from ankle_jax.physics import model
from ankle_jax.engine import drive_sweep, grid, pareto, refinement
from ankle_jax import quantities
from ankle_jax._precision import float64
from ankle_jax.engine.drive_sweep import DriveSweep, evaluate_row
from ankle_jax.errors import InputError

#: at most this many designs evaluated for the least overloaded where no feasible design is stored
OVERLOADED_BUDGET = 4096
#: least overloaded designs listed
CLOSEST_ROWS = 5
#: the ratios of a catalog drive's limits (``model.drive_feasible``)
_LIMITS = (*quantities.CONSTRAINTS, "gearbox_torque_ratio", "gearbox_peak_torque_ratio")
#: What ``best --by`` and ``refine --objective`` rank drives by.
DRIVE_BY = ("E_elec_J", "actuator_mass_kg")
DEFAULT_DRIVE_OBJECTIVES = ("E_elec_J", "actuator_mass_kg")
_batched = jax.jit(jax.vmap(model.evaluate_drive, in_axes=(0, None, None, None, None)), static_argnums=4)
_AXES = ("stage_ratio", "n", "k_s", "k_p", "theta_eq_deg")


_SPRINGS = ("k_s", "k_p", "theta_eq_deg")
_UNITS = {"n": "1", "k_s": "N m rad-1", "k_p": "N m rad-1", "theta_eq_deg": "degree", "stage_ratio": "1",
          "best_config": "1", "config": "1"}


def units(name: str) -> str:
    """The ``units`` attribute of a stored variable (UDUNITS spelling; "" for labels and flags)."""
    base = name.removeprefix("spring_")
    if base in _UNITS:
        return _UNITS[base]
    return quantities.REGISTRY[name].storage_unit if name in quantities.REGISTRY else ""


def _file_state(catalog, pairs, stage, configs, gait, options, sweep: dict, timing: dict):
    """What each block of a drive file needs: the sweep's plan (its blocks' ``timing`` summed into
    the dict given: the caller's where the blocks run in its process) and the float64
    re-evaluation's inputs."""
    plan = drive_sweep.drive_plan(catalog, pairs, stage, configs, gait, options, timing=timing, **sweep)
    return plan, (catalog, pairs, stage, configs, gait, options, sweep)


def _file_chunk(state, b: int):
    """One block of a drive file: its optima (or fronts) and every stored cell re-evaluated in float64."""
    plan, (catalog, pairs, stage, configs, gait, options, sweep) = state
    arrays = drive_sweep.drive_block(plan, b)
    chunk, front = sweep["chunk"], sweep["keep"] == "front"
    c = arrays["best_config"]
    cells = drive_sweep.block_cells(catalog, pairs[b * chunk:b * chunk + len(c)], stage, configs,
                                    arrays["front"] if front else c, gait, options,
                                    stage_efficiency=sweep["stage_efficiency"])
    out = {"best_config": c, "objective_value": arrays["best_value"]}
    if front:
        out |= {"front_config": arrays["front"], "front_truncated": arrays["front_truncated"]}
    return b, {k: x.astype(np.uint8) if x.dtype == bool else x for k, x in (out | cells).items()}


#: The ``catalog`` a drive file of paper motors records (its rows: the motors' TOML tables).
PAPER = "paper"


def _massless(names) -> str:
    return (f"{', '.join(names)}: no mass_kg in the motor TOML, so the actuator mass is the springs' alone "
            "(a constant motor mass leaves each (drive, n) front unchanged)")


def sweep_drives_to(path, catalog, pairs, stage_ratios, configs: dict, gait, options: model.ModelOptions, *,
                    objective: str = "E_elec_J", energy_cap: float = math.inf, stage_efficiency: float = 1.0,
                    chunk: int = 64, meta: dict | None = None, overwrite: bool = False, force: bool = False,
                    progress=None, keep: str = "argmin", front_size: int = 32, on_estimate=None,
                    source=None) -> DriveSweep:
    """``drive_sweep.drive_blocks`` into the drive file at ``path``, each chunk of drives (× every stage
    ratio) re-evaluated in float64 (``block_cells``) and written by the one cube writer when done.

    ``gait``: one gait, or a gait set (the limits in every condition, the day's energy; each
    condition's metrics along ``condition``, the day's aggregates beside them). ``keep="front"``:
    every point of each (drive, stage ratio)'s (energy, actuator mass) front along ``front``.
    The writer's lock is taken before anything is computed or opened (a second writer is refused
    at once); the same call resumes an unfinished file (identity: the strides' samples and weights,
    the catalog rows, drives, stage ratios, springs, model, objective, cap, stage efficiency, what
    is kept and chunking; another is refused naming what differs unless ``overwrite``). The
    estimate (file size, a chunk's memory, time) is checked first (``force`` skips it) and given to
    ``on_estimate(estimate)`` before any work. ``source``:
    who computes the blocks (default this process; ``dask_sweep.chunk_source`` a cluster), this
    process writing them: the same file either way (``timing`` counts the blocks computed here
    only). Returns the sweep read back from the file.
    """
    from ankle_jax.physics.gaitset import GaitSet
    from ankle_jax.workflows._sweep import (check_output_path, chunk_task, hash_parts, identity_fingerprint,
                                            samples_hash, write_sweep)

    path = Path(path)
    check_output_path(path)
    pairs, stage = tuple(tuple(p) for p in pairs), np.asarray(stage_ratios, np.float64)
    drive_sweep.check_drive_sweep(stage, objective=objective, keep=keep)  # before any file is touched
    D, S, C = len(pairs), len(stage), len(configs["k_s"])
    many = isinstance(gait, GaitSet)
    gaits = {c.name: c.gait for c in gait.conditions} if many else {"gait": gait}
    F = front_size if keep == "front" else 0
    n_samples = sum(int(g.samples) for g in gaits.values())
    est = drive_sweep.estimate(D, S * max(F, 1) * len(gaits), C, n_samples, chunk)
    est = dataclasses.replace(est, cells=D * S * C * len(gaits),
                              seconds=drive_sweep.sweep_seconds(D, S, C, n_samples, len(gaits), chunk, keep))
    grid.check_estimate(est, path, force=force)
    paper = isinstance(catalog, catalog_mod.Catalog)
    if paper:  # the motors' TOML tables: the file rebuilds each ideal-gearbox drive from them
        rows = {"motors": {m: dict(catalog.entries[catalog.names.index(m)]) for m in sorted({m for m, _ in pairs})},
                "gearboxes": {}}
    else:
        rows = {"motors": {m: catalog.motors[m] for m in sorted({m for m, _ in pairs})},
                "gearboxes": {g: catalog.gearboxes[g] for g in sorted({g for _, g in pairs if g is not None})}}
    opts = dataclasses.asdict(options)
    values = {t: {k: {f: v for f, v in r.items() if f != "where"} for k, r in rs.items()}  # not the file's path
              for t, rs in rows.items()}
    strides = {n: samples_hash(g) for n, g in gaits.items()} if many else samples_hash(gait)
    parts = {"gait samples": strides, "catalog rows": values, "drives": pairs, "stage_ratio": stage,
             "springs": configs, "model": opts, "objective": [objective, energy_cap, stage_efficiency],
             "chunking": chunk}
    if many:
        parts["weights"] = gait.weights
    if F:
        parts["keep"] = ["front", F]
    ident = hash_parts(parts)
    full_meta = {**(meta or {}), "objective": objective, "max_energy_J": energy_cap,
                 "stage_efficiency": stage_efficiency, "options": opts,
                 "catalog": PAPER if paper else catalog.source, "catalog_rows": rows, "pairs": pairs,
                 "cells": D * S * C, "identity": ident, "keep": "front" if F else "argmin"}
    massless = [m for m in rows["motors"] if paper and "mass_kg" not in rows["motors"][m]]
    if paper:
        full_meta |= {"drives": "paper", "ratio": "n (an ideal gearbox: r_g = 1, stage_ratio holds n)"}
    if massless:
        full_meta["actuator_mass"] = _massless(massless)
    if many:
        full_meta |= {"gait_set": gait.source, "gait_set_sha256": gait.sha256,
                      "weights": dict(zip(gait.names, gait.weights.tolist()))}
    cell = ("drive", "stage_ratio", *(("front",) if F else ()))
    per = (("condition",) if many else ()) + cell
    names = ("n", *_SPRINGS, *model.Metrics._fields, *model.DriveMetrics._fields)
    what = "each front point" if F else "the optimum"
    variables = {"best_config": (("drive", "stage_ratio"), np.int64, -1,
                                 {"units": "1", "comment": "index into config (-1: none feasible)"}),
                 "objective_value": (("drive", "stage_ratio"), np.float64, np.inf,
                                     {"units": units(objective),
                                      "comment": f"the sweep's {objective}{' per day' if many else ''} at its "
                                                 "optimum (inf: none feasible)"})}
    if F:
        variables["front_config"] = (cell, np.int64, -1, {"units": "1", "comment": "index into config of each point "
                                                          "of the (energy, actuator mass) front, by energy (-1: none)"})
        variables["front_truncated"] = (("drive", "stage_ratio"), np.uint8, 0,
                                        {"units": "", "bool": True, "comment": f"the front had more than {F} points "
                                                                               "(the lowest-energy ones kept)"})
    for k in names:
        flag = k in ("feasible", "valid")
        variables[k] = (cell if k in ("n", *_SPRINGS) else per, np.uint8 if flag else np.float64,
                        0 if flag else np.nan,
                        {"units": units(k), "comment": f"{what} re-evaluated in float64 (evaluate_drive)"
                         + (" in each condition" if many and k not in ("n", *_SPRINGS) else "")
                         + (f"; {_massless(massless)}" if massless and k == "actuator_mass_kg" else "")}
                        | ({"bool": True} if flag else {}))
    if many:
        for k, dt, fill, unit, comment in (
                ("E_elec_weighted_J", np.float64, np.nan, "J day-1", "the day's energy, sum of weight x E_elec_J"),
                ("E_elec_noregen_weighted_J", np.float64, np.nan, "J day-1", "the day's energy without regeneration"),
                ("feasible_all", np.uint8, 0, "", "within every limit in every condition"),
                ("actuator_mass_day_kg", np.float64, np.nan, "kg", "the actuator's mass for the day: the largest "
                                                                  "over conditions (the springs sized for each)"
                 + (f"; {_massless(massless)}" if massless else "")),
                ("binding_condition", np.int64, -1, "1", "index into condition of the largest constraint ratio")):
            variables[k] = (cell, dt, fill, {"units": unit, "comment": comment} | ({"bool": True} if dt == np.uint8
                                                                                   else {}))
    if paper:  # a paper motor is its own drive: no gearbox to name, its ratio axis is n itself
        labels = {"drive": ([m for m, _ in pairs], "motor name (an ideal gearbox)"),
                  "motor": ([m for m, _ in pairs], "motor name in the motor TOML"),
                  "gearbox": (["" for _ in pairs], "none: an ideal gearbox (r_g = 1, no limits)")}
        ratio = "the gear ratio n (an ideal gearbox: r_g = 1, n = stage_ratio)"
    else:
        labels = {"drive": ([f"{m}+{g}" for m, g in pairs], "motor key + gearbox key"),
                  "motor": ([m for m, _ in pairs], "catalog motor key"),
                  "gearbox": ([str(g) for _, g in pairs], "catalog gearbox key")}
        ratio = "final stage ratio r_s"
    coords = {k: (("drive",), np.asarray(v), {"units": "", "comment": c}) for k, (v, c) in labels.items()}
    coords |= {"stage_ratio": (("stage_ratio",), stage, {"units": "1", "comment": ratio}),
              "config": (("config",), np.arange(C, dtype=np.int64), {"units": "1",
                                                                     "comment": "spring configuration index"})}
    coords |= {f"spring_{k}": (("config",), np.asarray(configs[k], np.float64),
                               {"units": units(k), "comment": "spring axis of the configurations swept"})
               for k in _SPRINGS}
    if many:
        coords["condition"] = (("condition",), np.asarray(gait.names), {"units": "", "comment": "condition name"})
        coords["weight"] = (("condition",), gait.weights, {"units": "day-1", "comment": "strides per day"})
    if F:
        coords["front"] = (("front",), np.arange(F, dtype=np.int64), {"units": "1", "comment": "point of the front, "
                                                                                              "lowest energy first"})

    def create(tmp):
        return cube.CubeWriter.create_dataset(tmp, kind="drive", coords=coords, variables=variables,
                                              chunking={"blocks": {"dim": "drive", "size": int(chunk)}},
                                              meta=full_meta, identity=ident, gaits=gaits)

    sweep = dict(objective=objective, energy_cap=energy_cap, stage_efficiency=stage_efficiency, chunk=chunk,
                 force=force, keep=keep, front_size=max(F, 1))
    timing: dict = {}  # of the blocks computed in this process
    task = chunk_task(identity_fingerprint(ident), _file_state,
                      (catalog, pairs, stage, configs, gait, options, sweep, timing), _file_chunk)
    t0 = time.perf_counter()
    write_sweep(path, ident, create, task, overwrite=overwrite, source=source,
                on_start=None if on_estimate is None else lambda: on_estimate(est),
                cells_of=lambda cid: chunk, progress=None if progress is None else lambda n: progress(min(n, D), D))
    ds = store.open_dataset(path, variables=["best_config", "objective_value", "front_config", "front_truncated"])
    return DriveSweep(pairs, stage, configs, objective, ds.best_config.values, ds.objective_value.values,
                      time.perf_counter() - t0, D * S * C, timing, tuple(gait.names) if many else (),
                      tuple(gait.weights.tolist()) if many else (), ds.front_config.values if F else None,
                      ds.front_truncated.values.astype(bool) if F else None)


@dataclasses.dataclass(frozen=True)
class DriveBest:
    """The best drives of a drive file: ``rows`` (each drive's best stored cell by ``by``, re-evaluated
    in float64, best first) and ``answers`` (lowest_energy, lightest, and lightest_under with a cap)."""

    path: str
    objective: str  # the sweep pass's own objective
    by: str
    max_energy_J: float | None
    drives: int
    stage_ratios: int
    feasible_cells: int
    rows: list
    answers: dict
    condition: dict | None = None  # over a set, with ``condition``: ``best_for_condition``'s answer
    closest: list = dataclasses.field(default_factory=list)  # nothing feasible: the least overloaded designs
    closest_note: str = ""  # which designs ``closest`` was chosen from
    refined: list = dataclasses.field(default_factory=list)  # the file's 'refined' group (``refine``), as rows

    @property
    def recommendation(self) -> str:
        """One paragraph from the float64 answers: the lowest-energy drive, the lightest feasible one (and
        over a day the least system mass), or where nothing is feasible the least overloaded design."""
        rows = [*self.rows, *self.closest]
        day = bool(rows) and "E_elec_weighted_J" in rows[0]  # a file over a gait set
        if not self.answers or self.answers.get("lowest_energy") is None:
            if not self.closest:
                return "No feasible design stored."
            r = self.closest[0]
            where = f" in {r['binding_condition']}" if day else ""
            return (f"No feasible design{' in every condition' if day else ''}: the least overloaded is "
                    f"{drive_text(r)}, its {r['binding_constraint']} {r['worst_ratio']:.3g}x its limit{where}.")
        low = self.answers["lowest_energy"]
        text = f"Lowest energy{' for the day' if day else ''}: {drive_text(low)}, {_amounts(low, day)}."
        names = [("lightest", f"Lightest feasible{' all day' if day else ''}"),
                 ("least_system_mass", "Least system mass (actuator + the day's battery)")]
        if self.max_energy_J is not None:
            names.insert(1, ("lightest_under", f"Lightest under {self.max_energy_J:g} J per {'day' if day else 'stride'}"))
        said = [("lowest-energy design", low)]
        for key, name in names:
            r = self.answers.get(key)
            if r is None:
                continue
            same = next((who for who, x in said if all(r[k] == x[k] for k in
                                                       ("drive", "stage_ratio", "k_s", "k_p", "theta_eq_deg"))), None)
            text += f" {name}: the {same}." if same else f" {name}: {drive_text(r)}, {_amounts(r, day)}."
            said.append((f"{name[0].lower()}{name[1:].split(' (')[0]}", r))
        return text + _kg_price(low, self.answers.get("lightest"), day)

    def as_dict(self) -> dict:
        return {**dataclasses.asdict(self), "recommendation": self.recommendation}


def _kg_price(low: dict, light: dict | None, day: bool) -> str:
    """What the mass between the lightest and the lowest-energy design buys in energy: the sentence
    (empty where they are one design or the lighter one also spends less)."""
    if light is None:
        return ""
    e = "E_elec_weighted_J" if day else "E_elec_J"
    kg = low["actuator_mass_kg"] - light["actuator_mass_kg"]
    saved = light[e] - low[e]
    if not (kg > 0 and saved > 0):
        return ""
    if day:
        wh = saved / gaitset_mod.J_PER_WH
        return (f" The {kg:.3g} kg the lowest-energy drive adds to the lightest save {wh:.3g} Wh per day "
                f"({wh / kg:.3g} Wh per day per kg).")
    return f" The {kg:.3g} kg the lowest-energy drive adds to the lightest save {saved:.3g} J per stride " \
           f"({saved / kg:.3g} J per stride per kg)."


def drive_text(r: dict) -> str:
    """'DRIVE at stage ratio 9.75 (n=..., k_s=..., ...)' of a drive row, for the answers' text (a paper
    motor, gearbox "": n alone)."""
    from ankle_jax.workflows._best import design_text

    where = "" if r.get("gearbox") == "" else f" at stage ratio {r['stage_ratio']:.4g}"
    return f"{r['drive']}{where} ({design_text(r)})"


def _winding_over(r: dict) -> bool:
    """Whether a drive row's steady winding temperature passes its limit (NaN, no thermal data: no)."""
    return r.get("winding_temperature_ratio", 0.0) > 1.0


def drive_flags(r: dict) -> list[str]:
    """What a drive row's numbers do not say at a glance: not feasible in float64, its winding over its
    temperature limit (flagged also where ``thermal_limit`` is off and the limit is no constraint), a
    constraint at its limit (``at_limit``), an axis at its edge (``at_edge``). Shared by ``best``'s
    lines, the report's tables and the recommendation."""
    from ankle_jax.workflows._best import limit_edge_words

    out = [] if r["feasible"] == 1.0 else ["INFEASIBLE in float64"]
    if _winding_over(r):
        out.append("WINDING OVER ITS LIMIT" + (" (thermal_limit off: not a constraint)" if r["feasible"] == 1.0 else ""))
    return out + limit_edge_words(r)


def _amounts(r: dict, day: bool) -> str:
    """A drive row's energy and masses (the day's: Wh per day, the actuator and with the battery), and a
    winding over its temperature limit where the thermal limit is off."""
    hot = ""
    if _winding_over(r) and r["feasible"] == 1.0:
        hot = (f"; its winding would reach {r['winding_temperature_C']:.4g} °C, over its limit "
               "(thermal_limit is off, so not a constraint)")
    if day:
        return (f"{r['E_elec_weighted_J'] / gaitset_mod.J_PER_WH:.4g} Wh per day, actuator {r['actuator_mass_kg']:.3g} "
                f"kg, system {r['system_mass_kg']:.3g} kg; binding {r['binding_condition']} ({r['binding_constraint']})"
                + hot)
    return f"{r['E_elec_J']:.4g} J per stride, actuator {r['actuator_mass_kg']:.3g} kg" + hot


def _check_by(by: str, field: str = "by") -> None:
    if by not in DRIVE_BY:
        raise InputError(field, f"one of {', '.join(DRIVE_BY)}, got {by!r}")


#: What best and pareto read whole of a drive file (not every metric of every condition and front point;
#: the design's n and springs are read at the cells answered, ``store.read_cells``).
_READ = ("feasible", "feasible_all", "E_elec_J", "E_elec_weighted_J", "actuator_mass_kg", "actuator_mass_day_kg")


def stored_cells(path, extra=()):
    if store.kind(path) not in ("drive", "drive-1"):
        raise InputError("cube", f"{path} is not a drive file (ankle-jax drives SPEC -o FILE.h5 writes one)")
    meta = store.meta(path)
    names = [*_READ, *extra]
    if "weights" in meta:  # over a set: the day's aggregates, not each condition's metrics
        names = [n for n in names if n not in ("feasible", "E_elec_J", "actuator_mass_kg")]
    ds = store.open_dataset(path, variables=names)
    return ds, meta


def cell_view(ds) -> dict:
    """A drive file's stored cells, flat (drive slowest, then stage ratio, then front point): the
    energy (J per stride; over a gait set J per day), the actuator mass (over a set, the day's),
    feasibility (over a set, in every condition), the system mass (actuator + the day's battery,
    over a set) and the cells' shape (a flat index's (drive, stage, front point): ``np.unravel_index``)."""
    many = "condition" in ds.dims
    e = ds["E_elec_weighted_J" if many else "E_elec_J"].values
    m = ds["actuator_mass_day_kg" if many else "actuator_mass_kg"].values
    ok = ds["feasible_all" if many else "feasible"].values.astype(bool)
    out = {"many": many, "energy": e.ravel(), "actuator_mass_kg": m.ravel(), "feasible": ok.ravel(),
           "shape": e.shape, "per_drive": int(np.prod(e.shape[1:]))}
    if many:
        with np.errstate(invalid="ignore"):
            out["system_mass_kg"] = out["actuator_mass_kg"] + gaitset_mod.battery_mass_kg(np.nan_to_num(out["energy"]))
    return out


def _row(path, ds, meta, at, context) -> dict:
    """One stored cell re-evaluated in float64 (over every condition of a set), with what was stored
    and its limit and edge flags (``_flags``)."""
    cat, gait, options = context
    at = tuple(int(i) for i in at)
    d, s = at[0], at[1]
    shape = ds["feasible_all" if "condition" in ds.dims else "feasible"].shape
    got = store.read_cells(path, _SPRINGS, [np.ravel_multi_index(at, shape)])
    springs = {k: float(got[k][0]) for k in _SPRINGS}
    row = evaluate_row(cat, str(ds.motor.values[d]), str(ds.gearbox.values[d]), float(ds.stage_ratio.values[s]),
                       springs, gait, options, stage_efficiency=meta.get("stage_efficiency", 1.0))
    names = ("E_elec_weighted_J", "actuator_mass_day_kg") if "condition" in ds.dims else ("E_elec_J",
                                                                                           "actuator_mass_kg")
    return {"drive": str(ds.drive.values[d]), **({"front_point": at[2]} if len(at) > 2 else {}), **row,
            "stored": {k: float(ds[k].values[at]) for k in names}, **_flags(ds, row, options)}


def _flags(ds, row: dict, options: model.ModelOptions) -> dict:
    """A drive row's flags, as ``best``'s on a grid: ``at_limit`` (the constraint ratios ≥
    ``LIMIT_RATIO``, over a set with the condition where the largest is, the gearbox's and, with
    ``thermal_limit``, the winding's included) and ``at_edge`` ('axis low|high' on the first or last
    value of the stage ratio or a spring axis swept with more than one value)."""
    from ankle_jax.workflows._best import LIMIT_RATIO, axis_edges

    names = [*quantities.CONSTRAINTS, *quantities.DRIVE_CONSTRAINTS]
    if not options.thermal_limit:
        names.remove("winding_temperature_ratio")  # no constraint then; metrics_text flags it apart
    per = row.get("conditions") or {"": row}
    limits = []
    for k in names:
        vals = {c: m.get(k, math.nan) for c, m in per.items()}
        if k == "rms_torque_ratio" and options.thermal_limit:  # the winding's limit replaces it where known
            vals = {c: v if math.isnan(per[c].get("winding_temperature_ratio", math.nan)) else math.nan
                    for c, v in vals.items()}
        c = max(vals, key=lambda c: -math.inf if math.isnan(vals[c]) else vals[c])
        if vals[c] >= LIMIT_RATIO:
            limits.append(f"{k} ({c})" if c else k)
    axes = {"stage_ratio": ds.stage_ratio.values, **{k: ds[f"spring_{k}"].values for k in _SPRINGS}}
    edges = axis_edges(axes, row)
    return {"at_limit": limits, "at_edge": edges}


def _context(path):
    return store.drive_catalog(path), store.gait(path), store.options(store.meta(path))


def _best_cell(value, ok, tie) -> int | None:
    """The flat cell of the least ``value`` where ``ok``; among equal values the least ``tie`` (the
    lightest of several equal-mass designs is the one of lowest energy, not the first stored)."""
    v = np.where(ok, value, np.inf)
    if not np.isfinite(v).any():
        return None
    at = np.flatnonzero(v == v.min())
    return int(at[np.argmin(np.asarray(tie).reshape(-1)[at])])


def answer_cells(view: dict, ok=None) -> dict:
    """The flat cells of the answers a designer asks of a drive file (``view``: its ``cell_view``): the
    lowest energy, the lightest, with ``ok`` (the feasible cells under a cap) the lightest under it,
    and over a set the least system mass (actuator + the day's battery); None where nothing is feasible."""
    feas, energy, mass = view["feasible"], view["energy"], view["actuator_mass_kg"]
    cells = {"lowest_energy": _best_cell(energy, feas, mass), "lightest": _best_cell(mass, feas, energy)}
    if ok is not None:
        cells["lightest_under"] = _best_cell(mass, ok, energy)
    if view["many"]:
        cells["least_system_mass"] = _best_cell(view["system_mass_kg"], feas, energy)
    return cells


def _least_overloaded(ds, meta, cat, gait, options) -> tuple[list, str]:
    """The CLOSEST_ROWS designs with the smallest largest limit ratio (over the conditions of a set)
    among every swept design, or an even sample of OVERLOADED_BUDGET of them, float64."""
    D, S, C = ds.sizes["drive"], ds.sizes["stage_ratio"], ds.sizes["config"]
    total = D * S * C
    step = max(1, math.ceil(total / OVERLOADED_BUDGET))
    flat = np.arange(0, total, step)
    d, s, c = np.unravel_index(flat, (D, S, C))
    group = d * S + s
    first = np.searchsorted(group, group)  # flat is sorted: each (drive, stage) group is contiguous
    j = np.arange(len(flat)) - first
    which = np.full((D, S, int(j.max()) + 1), -1, np.int64)
    which[d, s, j] = c
    pairs = [(str(m), gearbox_key(str(g))) for m, g in zip(ds.motor.values, ds.gearbox.values)]
    configs = {k: np.asarray(ds[f"spring_{k}"].values, np.float64) for k in ("k_s", "k_p", "theta_eq_deg")}
    stage = np.asarray(ds.stage_ratio.values, np.float64)
    eff = float(meta.get("stage_efficiency", 1.0))
    cells = drive_sweep.block_cells(cat, pairs, stage, configs, which, gait, options, stage_efficiency=eff)
    ratios = {k: np.asarray(cells[k], np.float64) for k in _LIMITS}
    if options.thermal_limit:  # as drive_feasible: the winding temperature in place of the RMS limit where known
        heat = np.asarray(cells["winding_temperature_ratio"], np.float64)
        ratios["rms_torque_ratio"] = np.where(np.isnan(heat), ratios["rms_torque_ratio"], heat)
    stack = np.stack(list(ratios.values()))  # (limit, [condition,] D, S, F)
    stack = np.where(np.isnan(stack), np.inf, stack)
    worst = stack.max(axis=0)
    if "condition" in ds.dims:
        worst = worst.max(axis=0)
    worst = np.where(which >= 0, worst, np.inf)
    order = np.argsort(worst, axis=None, kind="stable")[:CLOSEST_ROWS]
    names = list(ratios)
    rows = []
    for flat_at in order:
        at = np.unravel_index(int(flat_at), worst.shape)
        if not np.isfinite(worst[at]):
            break
        cfg = int(which[at])
        springs = {k: float(v[cfg]) for k, v in configs.items()}
        dd = int(at[0])
        row = drive_sweep.evaluate_row(cat, pairs[dd][0], pairs[dd][1], float(stage[at[1]]), springs, gait, options,
                                       stage_efficiency=eff)
        per = stack[(slice(None), slice(None), *at)] if "condition" in ds.dims else stack[(slice(None), *at)]
        if "condition" in ds.dims:
            cond = int(np.argmax(per.max(axis=0)))
            row["binding_condition"] = str(ds.condition.values[cond])
            per = per[:, cond]
        row["binding_constraint"] = names[int(np.argmax(per))]
        row["worst_ratio"] = float(worst[at])
        rows.append({"drive": str(ds.drive.values[dd]), **row})
    what = (f"every one of the {total:,} designs swept" if step == 1 else
            f"an even sample of {len(flat):,} of the {total:,} designs swept (one in {step})")
    return rows, what


def drive_best(path, *, by: str = "E_elec_J", max_energy: float | None = None, top: int = 10,
               condition: str | None = None, progress=None) -> DriveBest:
    """Each drive's best stored cell by ``by`` (feasible, its energy ≤ ``max_energy`` when given: J
    per stride, or J per day for a file over a gait set), the ``top`` best drives re-evaluated in
    float64, and the answers a designer asks: the lowest-energy drive, the lightest, the lightest
    under ``max_energy``, and over a set the least system mass (actuator + the day's battery).

    ``condition`` (a file over a set only): also the drive best for that condition alone and what
    it costs on the day (``best_for_condition``; ``progress`` as ``drive_sweep.sweep_drives``'s)."""
    ds, meta = stored_cells(path)
    v = cell_view(ds)
    unit = "J per day" if v["many"] else "J per stride"
    if condition is not None and not v["many"]:
        raise InputError("condition", f"{path} was swept over one gait, not a gait set: there is no condition to "
                                      "compare the day's best with")
    if condition is not None and condition not in meta["weights"]:
        raise InputError("condition", f"{condition!r} is not a condition of {path} ({', '.join(meta['weights'])})")
    if by not in DRIVE_BY and not (v["many"] and by == "system_mass_kg"):
        raise InputError("by", f"one of {', '.join(DRIVE_BY + (('system_mass_kg',) if v['many'] else ()))}, "
                               f"got {by!r}")
    if top < 1:
        raise InputError("top", f"must be >= 1, got {top}")
    if max_energy is not None and not max_energy > 0:
        raise InputError("max_energy", f"must be > 0 {unit}, got {max_energy}")
    feas, energy = v["feasible"], v["energy"]
    if not feas.any():  # the least overloaded of the swept designs instead, as on every kind of cube
        if condition is not None or max_energy is not None:
            raise InputError("condition" if condition is not None else "max_energy",
                             f"{path}: no feasible design stored ({ds.sizes['drive']} drives) to compare with")
        ds = ds.drop_vars(list(ds.data_vars))
        cat, gait, options = _context(path)
        closest, note = _least_overloaded(ds, meta, cat, gait, options)
        return DriveBest(str(path), meta["objective"], by, max_energy, ds.sizes["drive"], ds.sizes["stage_ratio"], 0,
                         [], {}, None, closest, note)
    ok = feas & (energy <= max_energy) if max_energy is not None else feas
    if not ok.any():
        raise InputError("max_energy", f"no feasible stored design under {max_energy:g} {unit} in {path} "
                                       f"(lowest {np.nanmin(np.where(feas, energy, np.nan)):.4g})")
    K = v["per_drive"]
    vals = np.where(ok, v["energy" if by == "E_elec_J" else by], np.inf).reshape(-1, K)
    arg = np.argmin(vals, axis=1)
    per = vals[np.arange(len(vals)), arg]
    order = np.argsort(per, kind="stable")
    order = order[np.isfinite(per[order])][:top]
    ctx = _context(path)
    rows = [_row(path, ds, meta, np.unravel_index(d * K + arg[d], v["shape"]), ctx) for d in order]
    answers = {name: _row(path, ds, meta, np.unravel_index(cell, v["shape"]), ctx) if cell is not None else None
               for name, cell in answer_cells(v, ok if max_energy is not None else None).items()}
    alone = None
    if condition is not None:
        alone = best_for_condition(path, condition, ctx, progress=progress)
        day = answers["lowest_energy"]
        if alone["best"] is not None and alone["best"]["feasible"] == 1.0:
            alone["costs_on_day_J"] = alone["best"]["E_elec_weighted_J"] - day["E_elec_weighted_J"]
    return DriveBest(str(path), meta["objective"], by, max_energy, ds.sizes["drive"], ds.sizes["stage_ratio"],
                     int(feas.sum()), rows, answers, alone)


def best_for_condition(path, condition: str, context=None, *, progress=None) -> dict:
    """The drive best for one condition of a day's drive file alone, and what it costs on the day.

    The day's file keeps each (drive, stage ratio)'s designs for the day, not for one condition;
    so the file's drives, stage ratios, springs, model and stage efficiency are swept again over
    that condition's stride alone (``drive_sweep.sweep_drives``, the argmin of its E_elec per
    stride, no cap: the file's cap is per day). The winner is re-evaluated in float64 over the
    day (``evaluate_row`` over the set: feasible all day or not, the binding condition, Wh/day).
    Returns ``condition``, ``drives`` swept, ``seconds``, ``best`` (that row, with ``E_elec_J``
    and ``feasible`` in the condition alone under ``alone``; None where no drive is feasible in it);
    ``drive_best`` adds ``costs_on_day_J`` where that design is feasible all day: its J/day beyond
    the day's lowest-energy design.
    """
    cat, gait_set, options = context or _context(path)
    meta = store.meta(path)
    ds = store.open_dataset(path, variables=["best_config"])
    configs = {k: ds[f"spring_{k}"].values for k in _SPRINGS}
    pairs = tuple((str(m), gearbox_key(str(g))) for m, g in zip(ds.motor.values, ds.gearbox.values))
    stage, eff = ds.stage_ratio.values, meta.get("stage_efficiency", 1.0)
    one = gait_set.conditions[list(gait_set.names).index(condition)].gait
    res = drive_sweep.sweep_drives(cat, pairs, stage, configs, one, options, objective="E_elec_J",
                                   stage_efficiency=eff, progress=progress)
    s_best, c_best, v_best = res.per_drive()
    out = {"condition": condition, "drives": len(pairs), "seconds": res.seconds, "best": None}
    if not np.isfinite(v_best).any():
        return out
    d = int(np.argmin(v_best))
    (mk, gk), r_s = pairs[d], float(stage[s_best[d]])
    springs = {k: float(configs[k][c_best[d]]) for k in _SPRINGS}
    row = evaluate_row(cat, mk, gk, r_s, springs, gait_set, options, stage_efficiency=eff)
    alone = evaluate_row(cat, mk, gk, r_s, springs, one, options, stage_efficiency=eff)
    out["best"] = {"drive": f"{mk}+{gk}", **row, "alone": {"E_elec_J": alone["E_elec_J"],
                                                           "feasible": alone["feasible"]}}
    return out


def parse_drive_objectives(spec: str, ds) -> tuple[tuple[str, ...], tuple[str, ...]]:
    cell = ds["feasible_all" if "condition" in ds.dims else "feasible"].dims
    allowed = [k for k, v in ds.data_vars.items() if v.dims == cell and v.dtype.kind == "f"
               and k != "objective_value"] + ["stage_ratio"] + (["system_mass_kg"] if "condition" in ds.dims else [])
    names, senses = [], []
    for i, item in enumerate(s.strip() for s in spec.split(",") if s.strip()):
        name, _, sense = item.partition(":")
        if name not in allowed:
            raise InputError(f"objectives[{i}]", f"unknown objective {name!r} for a drive file "
                                                 f"(choose from {', '.join(sorted(allowed))})")
        sense = sense or (quantities.get(name).sense if name in quantities.REGISTRY else "min")
        if sense not in pareto.SENSES:
            raise InputError(f"objectives[{i}]", f"sense of {name} must be 'min' or 'max', got {sense!r}")
        if name in names:
            raise InputError(f"objectives[{i}]", f"{name} given twice")
        names.append(name)
        senses.append(sense)
    if not 2 <= len(names) <= 4:
        raise InputError("objectives", f"give 2 to 4 objectives, got {len(names)}")
    return tuple(names), tuple(senses)


def default_objectives(path) -> str:
    """A drive file's usual front: energy against actuator mass (the day's, over a gait set)."""
    return ("E_elec_weighted_J,actuator_mass_day_kg" if "weights" in store.meta(path)
            else ",".join(DEFAULT_DRIVE_OBJECTIVES))


def drive_pareto(path, objectives: str | None = None, *, duplicates: str = "first") -> dict:
    """The exact Pareto front (``pareto.front``) of the feasible stored cells on ``objectives``
    (stored float64 values; default ``default_objectives``). The cells are the (drive, stage ratio)
    optima of the file's pass, or every point of their fronts where it kept them: over the fronts
    of energy against mass, the front on those two is the exact front of every spring design.
    ``duplicates``: cells with identical objective values, the lowest flat index or all."""
    spec = objectives or default_objectives(path)
    ds, meta = stored_cells(path, extra=[s.strip().partition(":")[0] for s in spec.split(",")])
    names, senses = parse_drive_objectives(spec, ds)
    v = cell_view(ds)
    feas = v["feasible"]
    shape = ds["feasible_all" if v["many"] else "feasible"].shape
    cols = []
    for n in names:
        if n == "stage_ratio":
            cols.append(np.broadcast_to(ds.stage_ratio.values.reshape((1, -1) + (1,) * (len(shape) - 2)),
                                        shape).reshape(-1))
        else:
            cols.append(v[n] if n == "system_mass_kg" else ds[n].values.reshape(-1))
    values = np.stack(cols, axis=1)
    idx = np.flatnonzero(feas)
    f = pareto.front(values[idx], senses, index=idx, duplicates=duplicates)
    rows = []
    got = store.read_cells(path, _AXES[1:], f.index)
    for p, flat in enumerate(f.index):
        at = tuple(int(i) for i in np.unravel_index(int(flat), v["shape"]))
        d, s = at[0], at[1]
        rows.append({"flat_index": int(flat), "drive": str(ds.drive.values[d]), "motor": str(ds.motor.values[d]),
                     "gearbox": str(ds.gearbox.values[d]), "stage_ratio": float(ds.stage_ratio.values[s]),
                     **{k: float(got[k][p]) for k in _AXES[1:]},
                     **{n: float(values[flat, j]) for j, n in enumerate(names)}})
    rows.sort(key=lambda r: (r[names[0]] * (1 if senses[0] == "min" else -1), r["drive"]))
    return {"cube": str(path), "pass_objective": meta["objective"], "objectives": list(names),
            "senses": list(senses), "cells": int(feas.size), "feasible_cells": int(feas.sum()), "kept": meta.get("keep", "argmin"),
            "designs": rows}


def refine_drives(path, *, top: int = 3, objective: str = "E_elec_J", max_energy: float | None = None,
                  bounds=None, iterations: int = 80, options=None) -> list[dict]:
    """Polish the best ``top`` drives' stage ratio and springs exactly (float64 ``evaluate_drive``),
    each drive (motor, gearbox) fixed; the start is its best stored cell (over fronts, the best point).

    One gait: a pattern search from each drive's best stored cell in (log r_s, 1/k_s, k_p, θ_eq):
    each step tries ± the step on every free coordinate (k_s only where the start has a series
    spring, k_p and θ_eq only where it has a parallel one), moves to the best feasible neighbour
    (E_elec ≤ ``max_energy`` too, by default the sweep pass's own cap) if it improves
    ``objective``, else halves the step. Every accepted design is feasible by
    ``model.evaluate_drive``; the result is never worse than the start. The box: the swept stage
    ratios' range, and ``bounds`` (``refinement.Bounds``, default the paper's search ranges; its n
    range is not used) for the springs, widened to hold the start.

    Over a gait set: see ``_refine_day`` (the day's energy, every condition's limits; ``options``:
    its ``refinement.RefineOptions``, not used over one gait).
    """
    from ankle_jax.engine.refinement import Bounds

    ds, meta = stored_cells(path)
    if "weights" in meta:
        return _refine_day(path, ds, meta, top=top, objective=objective, max_energy=max_energy, bounds=bounds,
                           iterations=iterations, options=options)
    _check_by(objective, "objective")
    if options is not None:
        raise InputError("refine options", "the optimizer's options do not apply to a drive file over one gait "
                                           "(an exact pattern search)")
    if max_energy is None and math.isfinite(float(meta.get("max_energy_J", math.inf))):
        max_energy = float(meta["max_energy_J"])  # the pass's own cap holds for the polish too
    best = drive_best(path, by=objective, max_energy=max_energy, top=top)
    cat, gait, options = _context(path)
    eff = meta.get("stage_efficiency", 1.0)
    cap = math.inf if max_energy is None else max_energy
    b = bounds or Bounds()
    stages = ds.stage_ratio.values
    out = []
    for start in best.rows:
        x0 = np.array([math.log(start["stage_ratio"]), 0.0 if math.isinf(start["k_s"]) else 1.0 / start["k_s"],
                       start["k_p"], start["theta_eq_deg"]])
        lo = np.minimum(x0, [math.log(stages.min()), 1.0 / b.k_s[1], b.k_p[0], b.theta_eq_deg[0]])
        hi = np.maximum(x0, [math.log(stages.max()), 1.0 / b.k_s[0], b.k_p[1], b.theta_eq_deg[1]])
        free = [0] + ([1] if x0[1] > 0 else []) + ([2, 3] if start["k_p"] > 0 else [])
        scale = np.array([0.25, max(x0[1], 1e-4) * 0.5, max(start["k_p"], 10.0) * 0.5, 4.0])

        m, g = cat.drive(start["motor"], start["gearbox"], stage_efficiency=eff)
        r_g = float(g.gearbox_ratio)

        def score(xs):
            """Objective (inf where infeasible or over the cap) of each row of xs, exact float64."""
            xs = np.atleast_2d(xs)
            with float64():
                design = model.Design(jnp.asarray(r_g * np.exp(xs[:, 0])), jnp.asarray(xs[:, 1]),
                                      jnp.asarray(xs[:, 2]), jnp.asarray(np.deg2rad(xs[:, 3])))
                met, extra = _batched(design, m, g, gait, options)
                vals = {**met._asdict(), **extra._asdict()}
                v = np.asarray(vals[objective], np.float64)
                ok = (np.asarray(met.feasible) & (np.asarray(met.E_elec_J) <= cap)) & np.isfinite(v)
            return np.where(ok, v, np.inf)

        x, _, evals = refinement.pattern_search(score, x0, free, scale=scale, lo=lo, hi=hi, step=1.0, min_step=1e-3,
                                                iterations=iterations)
        springs = {"k_s": math.inf if x[1] == 0 else 1.0 / x[1], "k_p": float(x[2]), "theta_eq_deg": float(x[3])}
        rx = evaluate_row(cat, start["motor"], start["gearbox"], float(math.exp(x[0])), springs, gait, options,
                          stage_efficiency=eff)  # the recheck
        good = rx["feasible"] == 1.0 and rx["E_elec_J"] <= cap and rx[objective] <= start[objective]
        final = rx if good else start
        final = {"drive": start["drive"], **final}
        out.append({"drive": start["drive"], "objective": objective, "start": start, "refined": final,
                    "start_value": start[objective], "value": final[objective],
                    "improvement": 1.0 - final[objective] / start[objective] if start[objective] else 0.0,
                    "evaluations": evals})
    return out


def gearbox_key(key: str):
    """A stored gearbox key as the catalog's: a catalog drive without a gearbox is stored as "None",
    a paper motor's ideal gearbox as ""."""
    return None if key in ("", "None") else key


def _day_box(ds, start: dict, r_g: float):
    """A start's box from the file's axes (the stage ratio's range times r_g; each spring axis's
    range, the series compliance from 1/max k_s, 0 where the axis holds rigid, to 1/min k_s) and
    which of (n, compliance, k_p, θ_eq) move: those the design's topology has (a series spring
    where k_s is finite, a parallel one where k_p > 0) over an axis with more than one value."""
    from ankle_jax.engine.refinement import Bounds

    def span(values):
        v = np.asarray(values, np.float64)
        return float(v.min()), float(v.max())

    stage = span(ds.stage_ratio.values)
    ks, kp, th = (span(ds[f"spring_{k}"].values) for k in _SPRINGS)
    free = np.array([stage[1] > stage[0], math.isfinite(start["k_s"]) and ks[1] > ks[0],
                     start["k_p"] > 0 and kp[1] > kp[0], start["k_p"] > 0 and th[1] > th[0]])
    dflt = Bounds()  # a fixed coordinate keeps its start value: its (valid) range is never read
    box = Bounds(n=(r_g * stage[0], r_g * stage[1]) if free[0] else dflt.n,
                 k_s=ks if free[1] else dflt.k_s, k_p=kp if free[2] else dflt.k_p,
                 theta_eq_deg=th if free[3] else dflt.theta_eq_deg)
    return box, free, stage


def _refine_day(path, ds, meta, *, top, objective, max_energy, bounds, iterations, options) -> list[dict]:
    """Refine the best ``top`` drives of a drive file over a gait set for the day's energy.

    Each drive's best stored cell (by the day's energy Σ_c w_c·E_elec,c, J per day, feasible in
    every condition and under ``max_energy``, by default the sweep pass's cap) starts
    ``refinement.refine`` over the set with the drive fixed (``gearing``: its own limits too): the
    optax augmented Lagrangian on the smoothed problem with every condition's constraints, the
    exact float64 choice among its candidates, then the exact pattern search from the chosen
    design (``search``). The stage ratio and springs move within the file's axes (``_day_box``).
    Each refined design is re-evaluated in every condition by ``gaitset.evaluate_set`` (float64
    ``evaluate_drive``); one that fails any condition, or the cap, is reported infeasible and
    claims nothing. ``improvement``: against the stored cell's day energy.
    """
    from ankle_jax.engine.refinement import RefineOptions

    if objective not in ("E_elec_J", "E_elec_weighted_J"):
        raise InputError("objective", f"a drive file over a gait set is refined for the day's energy (E_elec_J, "
                                      f"J per day); {objective} does not apply")
    if bounds is not None:
        raise InputError("bounds", "does not apply to a drive file over a gait set: the stage ratio and springs "
                                   "stay within the file's axes")
    if max_energy is None and math.isfinite(float(meta.get("max_energy_J", math.inf))):
        max_energy = float(meta["max_energy_J"])  # the pass's own cap holds for the polish too
    best = drive_best(path, by="E_elec_J", max_energy=max_energy, top=top)
    cat, gs, model_options = _context(path)
    eff = meta.get("stage_efficiency", 1.0)
    cap = math.inf if max_energy is None else max_energy
    pairs = [(r["motor"], gearbox_key(r["gearbox"])) for r in best.rows]
    motors, gearing = cat.drives(pairs, stage_efficiency=eff)
    boxes, masks, stages = zip(*(_day_box(ds, r, float(g)) for r, g in zip(best.rows, gearing.gearbox_ratio)))
    starts = model.Design.make(np.array([r["n"] for r in best.rows]),
                               **{k: np.array([r[k] for r in best.rows]) for k in _SPRINGS})
    res = refinement.refine(starts, motors, gs, options or RefineOptions(), free=np.stack(masks),
                            objective="E_elec_J", bounds=list(boxes), model_options=model_options,
                            gearing=gearing, search=iterations)
    out = []
    for i, start in enumerate(best.rows):
        d = {k: float(v[i]) for k, v in res.design.items()}
        stage = float(np.clip(d["n"] / float(gearing.gearbox_ratio[i]), *stages[i]))
        rx = evaluate_row(cat, start["motor"], pairs[i][1], stage, d, gs, model_options,
                          stage_efficiency=eff)  # the recheck, every condition
        rx = {"drive": start["drive"], **rx}
        stored = start["stored"]["E_elec_weighted_J"]
        good = bool(res.feasible[i]) and rx["feasible"] == 1.0 and rx["E_elec_weighted_J"] <= cap
        source, value = str(res.source[i]), rx["E_elec_weighted_J"]
        if good and not value <= stored:
            # not better than the stored cell (a rounding of r_s = n / r_g at the box's end): the cell stands,
            # with its stored energy (its re-evaluation may differ in the last digit)
            rx, source, value = {k: v for k, v in start.items() if k not in ("stored", "front_point")}, "start", stored
        gain = (1.0 - value / stored if stored else 0.0) if good else None
        out.append({"drive": start["drive"], "objective": "E_elec_weighted_J", "start": start, "refined": rx,
                    "feasible": good, "start_value": stored, "value": value if good else None,
                    "improvement": gain,
                    "binding_condition": rx["binding_condition"], "binding_constraint": rx["binding_constraint"],
                    "source": source,
                    "evaluations": 0 if res.evaluations is None else int(res.evaluations[i])})
    return out

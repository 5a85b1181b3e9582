"""Exact Pareto fronts of files of every kind: objective columns from stored metrics, axes and
derived quantities.

Plain cubes: ``pareto_front(path, objectives)`` streams the feasible cells into
``pareto.front_of_blocks`` (exact, bounded memory). Gait-set cubes: ``set_pareto_front`` over
the designs feasible in every condition, on the day's aggregates or a metric's worst condition
(``set_objective``). Drive files: ``drive_pareto`` over the stored (drive, stage ratio) optima or
every point of their fronts. ``workflows.pareto`` chooses among them and stores the front as the
file's ``pareto`` group.
"""

from __future__ import annotations

from typing import Iterator, NamedTuple

import numpy as np

from ankle_jax import quantities
from ankle_jax.errors import InputError
from ankle_jax.store import cube as cube_mod
from ankle_jax.store import dataset
from ankle_jax.engine import pareto
from ankle_jax.workflows._best import (RATIO_VALUES, cell_mass, cell_values, cell_view, set_objective, set_row,
                                      stored_cells, stored_what)

AXES = tuple(q.name for q in quantities.AXES)
DEFAULT_OBJECTIVES = ("E_elec_J", "P_elec_peak_W")


class ParetoFront(NamedTuple):
    """A cube's exact front: objective names and senses, the table of designs, and the cube's state."""

    objectives: tuple[str, ...]
    senses: tuple[str, ...]
    table: dict  # flat_index, motor, n, k_s, k_p, theta_eq_deg, one column per objective
    cells: int  # of the cube (stored cells: a reduced cube's, a drive file's optima or front points)
    complete: bool  # False while a sweep is unfinished: finished cells only
    kind: str = "plain"  # of the file: "plain" (every feasible cell), "set" (feasible in every condition), "drive"
    stored: str = ""  # a drive file's stored cells in words (``_best.stored_what``)

    def __len__(self) -> int:
        return len(self.table["flat_index"])


def needed_metrics(objectives) -> tuple[str, ...]:
    """Stored metrics to read for the objectives (feasible always)."""
    need = ["feasible"]
    for o in objectives:
        if o == "motor_speed_peak_rpm":
            need.append("speed_ratio")
        elif o not in AXES and o not in pareto.MASSES:
            need.append(o)
    return tuple(dict.fromkeys(need))


def check_objectives_in_cube(cube, objectives) -> None:
    """One-line InputError for objectives the cube cannot provide."""
    for i, o in enumerate(objectives):
        if o in pareto.MASSES:
            continue  # formed from the cell's motor and springs
        if o in AXES:
            if o not in cube.axes and o not in cube.reduced_over:
                raise InputError(f"objectives[{i}]", f"axis {o!r} is not in the cube (axes: {', '.join(cube.axes)})")
            continue
        m = "speed_ratio" if o == "motor_speed_peak_rpm" else o
        if m not in cube.metric_names:
            raise InputError(f"objectives[{i}]", f"metric {m!r} is not stored in {cube.path}")


def objective_blocks(cube, objectives, *, block_cells: int = 1 << 21) -> Iterator[tuple[np.ndarray, np.ndarray]]:
    """(flat_index, values (b, k)) over the cube's feasible cells, one block at a time; a mass
    (``pareto.MASSES``) formed from each cell's motor and springs (``cell_mass``), its springs' alone
    less the motor's."""
    check_objectives_in_cube(cube, objectives)
    mass = cell_mass(cube) if any(o in pareto.MASSES for o in objectives) else None
    extra = tuple(f"argmin_{a}" for a in mass.reduced) if mass is not None else ()
    need_design = any(o in AXES or o == "motor_speed_peak_rpm" for o in objectives)
    speed_max = None
    if "motor_speed_peak_rpm" in objectives:
        cat = cube.catalog()
        speed_max = {name: float(cat[name].speed_max) * quantities.RAD_S_TO_RPM for name in cat.names}
    for index, vals in cube.iter_blocks(needed_metrics(objectives) + extra, block_cells=block_cells):
        feas = np.asarray(vals["feasible"]).astype(bool)
        if not feas.any():
            continue
        index = np.asarray(index)[feas]
        if mass is not None:
            at = np.unravel_index(index, cube.shape), {a: vals[f"argmin_{a}"][feas] for a in mass.reduced}
            kg = {o: mass(*at, motor=o == "actuator_mass_kg") for o in pareto.MASSES if o in objectives}
        des = cube.designs(index) if need_design else None
        cols = []
        for o in objectives:
            if o in AXES:
                cols.append(np.asarray(des[o], dtype=np.float64))
            elif o in pareto.MASSES:
                cols.append(kg[o])
            elif o == "motor_speed_peak_rpm":
                smax = np.array([speed_max[str(m)] for m in des["motor"]])
                cols.append(np.asarray(vals["speed_ratio"], dtype=np.float64)[feas] * smax)
            else:
                cols.append(np.asarray(vals[o], dtype=np.float64)[feas])
        yield index, np.stack(cols, axis=1)


def cube_front(cube, objectives, senses, *, duplicates: str = "first", block_cells: int = 1 << 21) -> pareto.Front:
    """Exact front of a cube's feasible designs; InputError when the cube has no feasible design."""
    f = pareto.front_of_blocks(objective_blocks(cube, objectives, block_cells=block_cells), senses, duplicates=duplicates)
    if len(f.index) == 0:
        raise cube.nothing_found()
    return f


def front_table(cube, objectives, f: pareto.Front) -> dict[str, np.ndarray]:
    """The 'pareto' group's columns: flat_index, the design (motor, n, k_s, k_p, theta_eq_deg), each objective."""
    des = cube.designs(f.index)
    table = {"flat_index": np.asarray(f.index, dtype=np.int64)}
    for k in ("motor", "n", "k_s", "k_p", "theta_eq_deg"):
        table[k] = np.asarray(des[k]).astype(str) if k == "motor" else np.asarray(des[k], dtype=np.float64)
    for j, o in enumerate(objectives):
        if o not in table:
            table[o] = f.values[:, j]
    return table


def pareto_front(path, objectives=DEFAULT_OBJECTIVES, *, duplicates: str = "first", store: bool = True,
                 block_cells: int = 1 << 21) -> ParetoFront:
    """Exact front of a cube's feasible designs; stored as its ``pareto`` group unless ``store=False``.

    objectives: 2 to 4 names (or "NAME:min|max", or one comma-separated string); senses default
    to each quantity's. Values are the cube's stored (float32) metrics. ``block_cells``: cells
    read per block (memory), which does not change the front.
    """
    names, senses = pareto.parse_objectives(objectives)
    with cube_mod.open(path) as c:
        front = cube_front(c, names, senses, duplicates=duplicates, block_cells=block_cells)
        table = front_table(c, names, front)
        table |= kg_prices(table, names, senses)
        cells, complete = int(np.prod(c.shape)), c.complete
    if store:
        cube_mod.write_group(path, "pareto", table,
                             {"objectives": list(names), "senses": list(senses), "duplicates": duplicates})
    return ParetoFront(names, senses, table, cells, complete)


def stored_front(path, names, senses) -> dict | None:
    """The cube's stored ``pareto`` table when it holds these objectives and senses, else None."""
    got = cube_mod.read_group(path, "pareto")
    if got is None:
        return None
    arrays, attrs = got
    if list(attrs.get("objectives", [])) != list(names) or list(attrs.get("senses", [])) != list(senses):
        return None
    return arrays


#: Objectives of a set front: the day's aggregates, or ``<metric>_worst`` (the worst condition's value).
SET_DEFAULT_OBJECTIVES = ("E_elec_weighted_J", "P_elec_peak_W_worst")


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
        r = set_row(ds, int(flat), str(ds["condition"].values[0]))
        out.append({**{k: r[k] for k in r if k in ("motor", "n", "k_s", "k_p", "theta_eq_deg")},
                    **{n: float(vals[flat, i]) for i, n in enumerate(names)},
                    "binding_condition": r["binding_condition"], "flat_index": int(flat)})
    return priced(out, names, [c[1] for c in cols])


DEFAULT_DRIVE_OBJECTIVES = ("E_elec_J", "actuator_mass_kg")


_AXES = ("stage_ratio", "n", "k_s", "k_p", "theta_eq_deg")


def parse_drive_objectives(spec: str, ds) -> tuple[tuple[str, ...], tuple[str, ...]]:
    cell = ds["feasible_all" if "condition" in ds.dims else "feasible"].dims
    allowed = [k for k, v in ds.data_vars.items() if v.dims == cell and v.dtype.kind == "f"
               and k != "objective_value"] + list(RATIO_VALUES) + (["system_mass_kg"] if "condition" in ds.dims else [])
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


#: The (energy, mass) pairs of a front whose steps ``kg_prices`` prices: what each kg added buys in energy.
_ENERGIES = ("E_elec_J", "E_elec_noregen_J", "E_elec_weighted_J", "E_elec_noregen_weighted_J")
_MASSES = ("actuator_mass_kg", "actuator_mass_day_kg", "system_mass_kg", "spring_mass_kg")


def kg_prices(values: dict, names, senses) -> dict[str, np.ndarray]:
    """On a front of energy against mass (both minimized; ``values``: each objective's column), what
    each step buys: ``kg_more`` (each point's mass above the next lighter point's) and
    ``energy_saved_per_kg`` (the energy it saves against that point per kg added: J per stride per
    kg, or J per day per kg over a gait set), NaN for the lightest (and the price where the masses
    are equal); {} for any other front. On every kind of file (``pareto``)."""
    if len(names) != 2 or set(senses) != {"min"}:
        return {}
    energy = next((n for n in names if n in _ENERGIES), None)
    mass = next((n for n in names if n in _MASSES), None)
    if energy is None or mass is None:
        return {}
    e, m = (np.asarray(values[n], np.float64) for n in (energy, mass))
    order = np.lexsort((e, m))  # by mass, of equal masses by energy
    lighter, heavier = order[:-1], order[1:]
    kg, price = np.full(len(e), np.nan), np.full(len(e), np.nan)
    kg[heavier] = m[heavier] - m[lighter]
    with np.errstate(divide="ignore", invalid="ignore"):
        price[heavier] = np.where(kg[heavier] > 0, (e[lighter] - e[heavier]) / kg[heavier], np.nan)
    return {"kg_more": kg, "energy_saved_per_kg": price}


def priced(rows: list[dict], names, senses) -> list[dict]:
    """``rows`` (a front's points as dicts) with ``kg_prices``' two values added to each, where they apply."""
    prices = kg_prices({n: [r[n] for r in rows] for n in names}, names, senses)
    return [r | {k: float(v[i]) for k, v in prices.items()} for i, r in enumerate(rows)]


def default_objectives(path) -> str:
    """The front a file of any kind shows when none is asked for. A plain cube: the energy it counts
    (without regeneration where it was swept without it) against the peak electrical power; a
    gait-set cube: the day's energy it counts against the worst condition's peak power; a drive
    file: the energy against the actuator's mass (the day's, over a gait set)."""
    k = dataset.kind(path)
    if k in ("drive", "drive-1"):
        return ("E_elec_weighted_J,actuator_mass_day_kg" if "weights" in dataset.meta(path)
                else ",".join(DEFAULT_DRIVE_OBJECTIVES))
    if k == "set":
        regen = dataset.meta(path).get("regen", True)
        return ",".join(SET_DEFAULT_OBJECTIVES if regen else ("E_elec_noregen_weighted_J", *SET_DEFAULT_OBJECTIVES[1:]))
    if k == "plain":
        with cube_mod.open(path) as c:
            if not c.regen:
                return ",".join(("E_elec_noregen_J", *DEFAULT_OBJECTIVES[1:]))
    return ",".join(DEFAULT_OBJECTIVES)


def _points(view: dict, meta: dict) -> int:
    """The stored cells of a drive file: every cell, or of a front file the slots that hold a point (a
    front shorter than ``front_size`` leaves the rest empty)."""
    if meta.get("keep") == "front":
        return int(np.isfinite(view["energy"]).sum())
    return int(view["feasible"].size)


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
    values = np.stack([cell_values(ds, v, n) for n in names], axis=1)
    idx = np.flatnonzero(feas)
    f = pareto.front(values[idx], senses, index=idx, duplicates=duplicates)
    rows = []
    got = dataset.read_cells(path, _AXES[1:], f.index)
    named = {}
    for p, flat in enumerate(f.index):
        at = tuple(int(i) for i in np.unravel_index(int(flat), v["shape"]))
        d, s = at[0], at[1]
        motor, gearbox = str(ds.motor.values[d]), str(ds.gearbox.values[d])
        if d not in named:
            named[d] = dataset.drive_name(meta, motor, gearbox)
        rows.append({"flat_index": int(flat), "drive": str(ds.drive.values[d]), "drive_name": named[d],
                     "motor": motor, "gearbox": gearbox, "stage_ratio": float(ds.ratio.values[s]),
                     **{k: float(got[k][p]) for k in _AXES[1:]},
                     **{n: float(values[flat, j]) for j, n in enumerate(names)}})
    rows.sort(key=lambda r: (r[names[0]] * (1 if senses[0] == "min" else -1), r["drive"]))
    rows = priced(rows, names, senses)
    return {"cube": str(path), "pass_objective": meta["objective"], "objectives": list(names),
            "senses": list(senses), "cells": _points(v, meta), "feasible_cells": int(feas.sum()),
            "kept": meta.get("keep", "argmin"),
            "stored": stored_what(meta, ds.dims), "designs": rows}

"""Pareto fronts of cubes: objective columns from stored metrics, axes and derived quantities.

``pareto_front(path, objectives)`` streams a cube's feasible cells into ``pareto.front_of_blocks``
(exact, bounded memory) and stores the front as the cube's ``pareto`` group.
"""

from __future__ import annotations

from typing import Iterator, NamedTuple

import numpy as np

from ankle_jax.store import cube as cube_mod
from ankle_jax.engine import pareto
from ankle_jax import quantities
from ankle_jax.errors import InputError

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

    def __len__(self) -> int:
        return len(self.table["flat_index"])


def needed_metrics(objectives) -> tuple[str, ...]:
    """Stored metrics to read for the objectives (feasible always)."""
    need = ["feasible"]
    for o in objectives:
        if o == "motor_speed_peak_rpm":
            need.append("speed_ratio")
        elif o not in AXES:
            need.append(o)
    return tuple(dict.fromkeys(need))


def check_objectives_in_cube(cube, objectives) -> None:
    """One-line InputError for objectives the cube cannot provide."""
    for i, o in enumerate(objectives):
        if o in AXES:
            if o not in cube.axes and o not in cube.reduced_over:
                raise InputError(f"objectives[{i}]", f"axis {o!r} is not in the cube (axes: {', '.join(cube.axes)})")
            continue
        m = "speed_ratio" if o == "motor_speed_peak_rpm" else o
        if m not in cube.metric_names:
            raise InputError(f"objectives[{i}]", f"metric {m!r} is not stored in {cube.path}")


def objective_blocks(cube, objectives, *, block_cells: int = 1 << 21) -> Iterator[tuple[np.ndarray, np.ndarray]]:
    """(flat_index, values (b, k)) over the cube's feasible cells, one block at a time."""
    check_objectives_in_cube(cube, objectives)
    need_design = any(o in AXES or o == "motor_speed_peak_rpm" for o in objectives)
    speed_max = None
    if "motor_speed_peak_rpm" in objectives:
        cat = cube.catalog()
        speed_max = {name: float(cat[name].speed_max) * quantities.RAD_S_TO_RPM for name in cat.names}
    for index, vals in cube.iter_blocks(needed_metrics(objectives), block_cells=block_cells):
        feas = np.asarray(vals["feasible"]).astype(bool)
        if not feas.any():
            continue
        index = np.asarray(index)[feas]
        des = cube.designs(index) if need_design else None
        cols = []
        for o in objectives:
            if o in AXES:
                cols.append(np.asarray(des[o], dtype=np.float64))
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

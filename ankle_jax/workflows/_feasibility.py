"""Feasible regions of a cube: 2-D slices with the best objective and the binding constraint."""

from __future__ import annotations

import math

import numpy as np

from ankle_jax import quantities
from ankle_jax.errors import InputError, quote
from ankle_jax.store.cube import axis_of


def default_y(c, x) -> str:
    """The second axis of a slice over ``x``: k_s, k_p, theta_eq_deg, motor or n, whichever the cube has."""
    for a in ("k_s", "k_p", "theta_eq_deg", "motor", "n"):
        if a in c.axes and a != x:
            return a
    raise InputError("y", f"the cube has no second axis besides {x}")


def parse_fix(items) -> dict[str, str]:
    """['k_p=564', 'motor=RE40'] -> {'k_p': '564', 'motor': 'RE40'}."""
    out = {}
    for it in items:
        name, eq, value = it.partition("=")
        if not eq or not name.strip():
            raise InputError("fix", f"expected AXIS=VALUE, got {quote(it)}")
        out[name.strip()] = value.strip()
    return out


def axis_index(name: str, vals, value) -> int:
    """The index in the axis ``name`` (values ``vals``) of ``value`` (text): a motor by name, a number at its
    nearest value, "inf" at the rigid value; a one-line error on the field 'fix' otherwise."""
    value = str(value)
    if name == "motor":
        if value not in list(vals):
            raise InputError("fix", f"motor {quote(value)} is not in the cube (motors: {', '.join(map(str, vals))})")
        return list(vals).index(value)
    try:
        v = float(value)
    except ValueError:
        raise InputError("fix", f"{name}={quote(value)} is not a number") from None
    if math.isinf(v):
        hit = np.flatnonzero(np.isinf(vals))
        if not hit.size:
            raise InputError("fix", f"{name} has no rigid (inf) value in the cube")
        return int(hit[0])
    finite = np.where(np.isfinite(vals), vals, np.nan)
    return int(np.nanargmin(np.abs(finite - v)))


def feasibility_slice(cube, x: str, y: str | None = None, objective: str = "E_elec_J", fix: dict | None = None, *,
                      block_cells: int = 1 << 21) -> dict:
    """A 2-D slice of a cube: per (x, y) cell the best feasible objective over the other axes
    (fixed ones held at the nearest grid value), and for cells without a feasible design the
    binding constraint of the least-violating design (the largest ratio). Streams over blocks.
    Where nothing is feasible in a finished cube every cell has its binding constraint (``best``
    all inf), which is what a designer needs to see then.

    ``cube`` is an open cube; ``y`` defaults to ``default_y``; ``fix`` maps axes to values
    (strings as on a command line, or numbers); an axis by its design name (motor, n) or its dim
    in the file (drive, ratio).
    """
    # the axes by their design names (motor, n) or the one layout's dims (drive, ratio)
    x, y = axis_of(x), y and axis_of(y)
    fix = {axis_of(a): v for a, v in (fix or {}).items()}
    y = y or default_y(cube, x)
    names = list(cube.axes)
    for a in (x, y):
        if a not in cube.axes:
            raise InputError("x/y", f"axis {quote(a)} is not in the cube (axes: {', '.join(names)})")
    if x == y:
        raise InputError("x/y", "choose two different axes")
    for a in fix:
        if a not in cube.axes:
            raise InputError("fix", f"axis {quote(a)} is not in the cube (axes: {', '.join(names)})")
        if a in (x, y):
            raise InputError("fix", f"{a} is a plotted axis")
    if objective not in cube.metric_names:
        raise InputError("objective", f"metric {quote(objective)} is not stored in the cube")
    fixed = {a: axis_index(a, cube.axes[a], v) for a, v in fix.items()}
    ix, iy = names.index(x), names.index(y)
    nx, ny = len(cube.axes[x]), len(cube.axes[y])
    best = np.full(nx * ny, np.inf)
    arg = np.full(nx * ny, -1, dtype=np.int64)
    viol = np.full(nx * ny, np.inf)
    binding = np.full(nx * ny, -1, dtype=np.int64)
    cons = [c for c in quantities.CONSTRAINTS if c in cube.metric_names]
    for idx, vals in cube.iter_blocks([objective, "feasible", *cons], block_cells=block_cells):
        coords = np.unravel_index(idx, cube.shape)
        keep = np.ones(len(idx), dtype=bool)
        for a, i in fixed.items():
            keep &= coords[names.index(a)] == i
        if not keep.any():
            continue
        cell = (coords[ix] * ny + coords[iy])[keep]
        sub = idx[keep]
        obj = np.asarray(vals[objective], dtype=np.float64)[keep]
        feas = np.asarray(vals["feasible"]).astype(bool)[keep] & np.isfinite(obj)
        # best feasible per cell: sort by (cell, objective), first of each cell
        f_cell, f_obj, f_idx = cell[feas], obj[feas], sub[feas]
        if f_cell.size:
            o = np.lexsort((f_obj, f_cell))
            first = np.ones(o.size, dtype=bool)
            first[1:] = f_cell[o][1:] != f_cell[o][:-1]
            c, v, i = f_cell[o][first], f_obj[o][first], f_idx[o][first]
            better = v < best[c]
            best[c[better]], arg[c[better]] = v[better], i[better]
        ratios = np.stack([np.asarray(vals[n], dtype=np.float64)[keep] for n in cons], axis=1)
        ratios = np.where(np.isnan(ratios), np.inf, ratios)
        worst = np.max(ratios, axis=1)
        o = np.lexsort((worst, cell))
        first = np.ones(o.size, dtype=bool)
        first[1:] = cell[o][1:] != cell[o][:-1]
        c, w, b = cell[o][first], worst[o][first], np.argmax(ratios[o][first], axis=1)
        better = w < viol[c]
        viol[c[better]], binding[c[better]] = w[better], b[better]
    if not np.isfinite(best).any() and not (cube.complete and (binding >= 0).any()):
        raise cube.nothing_found("no feasible design in this slice")  # unfinished: "none yet"
    return {"x": x, "y": y, "objective": objective, "fix": fix, "constraints": cons,
            "x_values": cube.axes[x], "y_values": cube.axes[y],
            "best": best.reshape(nx, ny), "best_flat_index": arg.reshape(nx, ny),
            "binding": binding.reshape(nx, ny), "max_ratio": viol.reshape(nx, ny),
            "minimized_over": [a for a in names if a not in (x, y) and a not in fixed]}

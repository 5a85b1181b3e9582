"""Which design to build, from a file of every kind: its best designs re-evaluated in float64.

Plain cubes (``best_designs``): each motor's best *distinct* designs. Ranked by the exact
(float64) objective, a candidate is dropped when it lies within one grid step, on every grid
axis, of a better feasible candidate of the same motor (kept or not). So each listed design is
a local optimum of the grid: better than every feasible neighbour, and the next row is another
optimum, not the same design one step of resolution away (or a slope leading to it).
Gait-set cubes (``set_answers``): the best design for the day beside the best for one condition
and what it costs on the day, and each motor's best distinct designs for the day
(``set_designs``), each rechecked in every condition. Drive files (``drive_best``): each drive's
best stored cell, and the answers a designer asks (lowest energy, lightest, lightest under a
cap, over a day the least system mass, the best for one condition alone).
Every kind's rows carry the same flags: ``at_limit`` (the constraint ratios ≥ ``LIMIT_RATIO``:
the design sits on that limit) and ``at_edge`` (the axes on which it is the first or last
value: the optimum may lie beyond them); where nothing is feasible, every kind answers the
least overloaded designs. ``recommend``, ``set_recommendation`` and ``DriveBest.recommendation``
turn each kind's answer into one paragraph.
"""

from __future__ import annotations

import dataclasses
import math
import os
import time
from typing import ClassVar

import numpy as np

from ankle_jax import quantities
from ankle_jax._precision import in_float64
from ankle_jax.errors import InputError, check_count
from ankle_jax.physics import gait as gait_mod
from ankle_jax.physics import gaitset as gaitset_mod
from ankle_jax.physics import model
from ankle_jax.physics.gaitset import GaitSet
from ankle_jax.space import SPRING_AXES
from ankle_jax.store import cube
from ankle_jax.store import dataset as store
from ankle_jax.engine import drive_sweep
from ankle_jax.engine.drive_sweep import evaluate_row

#: A constraint ratio at least this is flagged as "at the limit" (within 0.5 % of it).
LIMIT_RATIO = 0.995
#: At most this many float32 candidates per motor are re-scored to find the distinct designs.
MAX_CANDIDATES = 2048


class Answer:
    """What ``best`` answers from a file of every kind, whichever it is: ``BestDesigns`` (a plain
    cube), ``SetAnswers`` (a gait-set cube) or ``DriveBest`` (a drive file, over one gait or a day).

    Each has ``kind`` ("plain", "set" or "drive", as ``workflows.kind_of`` names the file),
    ``recommendation`` (one paragraph), ``closest`` (where nothing is feasible, the least overloaded
    designs, least first; else empty), ``refined`` (the rows of the file's ``refined`` group),
    ``table()`` and ``as_dict()`` (the document ``best --json`` writes); beside them, what its kind
    holds.
    """

    kind: ClassVar[str]

    def _listed(self) -> list[tuple[str, list[dict]]]:
        """(group, its rows best first) of the designs listed."""
        raise NotImplementedError

    def table(self) -> list[dict]:
        """The designs listed, one dict each, best first within each group (a motor; on a drive file,
        the drives in the order ranked): ``group`` (the motor, or the drive), ``rank`` (from 1 within
        the group; on a drive file among the drives), the design's axes (``motor``, ``n``, ``k_s``,
        ``k_p``, ``theta_eq_deg``, the neutral value where the topology has no such spring; a drive
        file's ``drive``, ``gearbox``, ``stage_ratio`` too), its float64 metrics as its kind gives them
        and its flags (``at_limit``, ``at_edge``): e.g. ``pandas.DataFrame(aj.best(path).table())``."""
        return [{"group": g, "rank": i, **model.ABSENT, **r} for g, rows in self._listed()
                for i, r in enumerate(rows, 1)]


@dataclasses.dataclass(frozen=True)
class BestDesigns(Answer):
    """Best designs of one cube. Rows are dicts: flat_index, motor, the design axes, every metric,
    and the flags ``at_limit`` (constraint names) and ``at_edge`` ('axis low' / 'axis high')."""

    path: str
    topology: str
    objective: str  # what the cube's reductions minimize: its energy (E_elec_J, E_elec_noregen_J) or P_elec_peak_W
    regen: bool
    complete: bool
    cells: int
    reduced_over: list[str]
    motors: dict[str, list[dict]]  # motor -> rows, best first (empty: no feasible design)
    smallest_feasible_motor: str | None
    refined: list[dict]  # rows of the cube's 'refined' group
    refined_attrs: dict | None
    progress: str = ""  # of an unfinished cube: "k of N chunks done" (empty when complete)
    motor_power_W: dict[str, float] = dataclasses.field(default_factory=dict)  # rated power: motor size
    examined: dict[str, int] = dataclasses.field(default_factory=dict)  # feasible candidates re-scored per motor
    recommendation: str = ""  # ``recommend([self])``
    #: where no design is feasible in a complete cube: the least overloaded (float64 rows with
    #: ``worst_ratio`` and ``binding_constraint``), least first
    closest: list[dict] = dataclasses.field(default_factory=list)
    by: str = "E_elec_J"  # what the designs are ranked by: the objective, or actuator_mass_kg
    max_energy_J: float | None = None  # the cap on the energy (``energy``, J per stride) the designs meet
    mass_note: str = ""  # motors without mass_kg: their actuator mass is the springs' alone

    kind: ClassVar[str] = "plain"

    def _listed(self) -> list[tuple[str, list[dict]]]:
        return list(self.motors.items())

    @property
    def energy(self) -> str:
        """The energy the cube counts (with or without regeneration): what ``max_energy_J`` caps."""
        return quantities.energy(self.regen)

    def as_dict(self) -> dict:
        d = dataclasses.asdict(self)
        for k in ("progress", "closest"):  # only where they say something (an unfinished cube, nothing feasible)
            if not d[k]:
                del d[k]
        return d

    def none_found(self) -> str:
        """What a motor without a feasible design shows: final, or 'none yet' while the sweep runs."""
        return f"none yet ({self.progress})" if self.progress else "no feasible design"


#: A cap on the stored (float32) energy lets candidates this far over it through (relative): the cap is
#: applied exactly to their float64 re-evaluation.
CAP_SLACK = 1e-3


def spring_mass_grid(grid: dict, gait, options) -> np.ndarray:
    """The springs' mass (kg, float64, ``model.spring_mass_many``) of every spring configuration of a
    grid (axis name -> values; a spring axis it lacks takes its neutral value), shaped
    (k_s, k_p, theta_eq_deg)."""
    vals = [np.asarray(grid.get(a, [model.ABSENT[a]]), np.float64) for a in SPRING_AXES]
    mesh = [m.reshape(-1) for m in np.meshgrid(*vals, indexing="ij")]
    design = model.Design.make(np.ones_like(mesh[0]), **dict(zip(SPRING_AXES, mesh)))
    return model.spring_mass_many(design, gait, options).reshape(tuple(len(v) for v in vals))


def motor_masses(catalog, names) -> np.ndarray:
    """Each paper motor's mass as a drive, kg, float64: its TOML's mass_kg, 0 where none (``Catalog.drives``)."""
    return np.asarray(catalog.drives([(str(m), None) for m in names])[1].mass, np.float64)


#: What a plain cube's actuator mass at a cell needs beyond the cell: the argmins of these reduced axes.
MASS_AXES = ("motor", *SPRING_AXES)


def cell_mass(c: cube.Cube):
    """``mass(coords, argmin)``: the actuator mass (kg) of a plain cube's cells, formed when read: its
    motor's (the TOML's mass_kg, 0 where none) and its springs' (``spring_mass_grid``). ``coords``:
    the cells' indices along each of ``c.axes`` (broadcastable arrays); ``argmin``: the stored argmin
    at those cells of each reduced axis of ``MASS_AXES`` (``mass.reduced``); ``motor=False``: the
    springs' alone. NaN where an argmin is not computed (-1)."""
    drive_kg = motor_masses(c.catalog(), c.grid["motor"])
    springs_kg = spring_mass_grid(c.grid, c.gait(), c.options())
    axes = list(c.axes)

    def mass(coords, argmin, *, motor: bool = True) -> np.ndarray:
        at = {a: np.asarray(coords[axes.index(a)] if a in c.axes else argmin[a] if a in c.reduced_over else 0,
                            np.int64) for a in MASS_AXES}
        kg = (drive_kg[np.clip(at["motor"], 0, len(drive_kg) - 1)] if motor else 0.0) + springs_kg[
            tuple(np.clip(at[a], 0, n - 1) for a, n in zip(SPRING_AXES, springs_kg.shape))]
        bad = np.any(np.stack(np.broadcast_arrays(*(at[a] < 0 for a in MASS_AXES))), axis=0)
        return np.where(bad, np.nan, kg)

    mass.reduced = tuple(a for a in MASS_AXES if a in c.reduced_over)
    return mass


def _slab_mass(c: cube.Cube, mass, sl) -> np.ndarray:
    """``cell_mass``'s mass of every cell of a storage slab (slices along ``c.axes``)."""
    shape = tuple(s.stop - s.start for s in sl)
    coords = [np.arange(s.start, s.stop).reshape([-1 if i == p else 1 for i in range(len(shape))])
              for p, s in enumerate(sl)]
    return np.broadcast_to(mass(coords, {a: c._read(f"argmin_{a}", sl) for a in mass.reduced}), shape)


def top_candidates(c: cube.Cube, objective: str, per_motor: int, *, by: str = "E_elec_J",
                   max_energy: float | None = None, energy: str | None = None,
                   block_cells: int = 1 << 22) -> dict[int, np.ndarray]:
    """Flat indices of the ``per_motor`` best feasible cells (float32 objective) for each motor index.

    Reads only the objective and the feasible flags, work chunk by work chunk, and merges every
    ~``block_cells`` cells (the blocks of ``Cube.iter_blocks``) into each motor's best so far; a
    motor's candidates of a block are its cells in chunk order, C order within a chunk (so the
    selection, ties included, is that of one pass of ``np.argpartition`` over those scores).
    ``by="actuator_mass_kg"``: the lightest cells instead (``cell_mass``), of equal masses the lowest
    objective. ``max_energy``: only cells whose stored ``energy`` (default the objective) is at most
    it (``CAP_SLACK`` over).
    """
    energy = energy or objective
    shape = c.shape
    block = int(np.prod(shape[1:]))
    strides = np.cumprod((1,) + shape[:0:-1])[::-1]  # of the axes after the motor, in cells
    rel: dict[tuple, np.ndarray] = {}  # slab shape -> flat offsets of its cells within one motor
    best: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
    parts: dict[int, tuple[list, list, list]] = {}
    mass = cell_mass(c) if by == "actuator_mass_kg" else None
    count = 0

    def merge():
        for m, (ss, tt, ii) in parts.items():
            s, t, i = np.concatenate(ss), np.concatenate(tt), np.concatenate(ii)
            if m in best:
                s, t, i = (np.concatenate([b, x]) for b, x in zip(best[m], (s, t, i)))
            k = min(per_motor, s.size)
            part = np.argpartition(s, k - 1)[:k] if mass is None else np.lexsort((t, s))[:k]
            keep = part[np.isfinite(s[part])]
            best[m] = (s[keep], t[keep], i[keep])
        parts.clear()

    for cid in np.flatnonzero(c.done):
        sl = c._chunk_storage_slices(cid)
        obj, feas = c._read(objective, sl), c._read("feasible", sl)
        ok = feas.astype(bool) & ~np.isnan(obj)
        if max_energy is not None:
            ok &= (obj if energy == objective else c._read(energy, sl)) <= max_energy * (1 + CAP_SLACK)
        tie = np.where(ok, obj, np.inf)
        score = tie if mass is None else np.where(ok, _slab_mass(c, mass, sl), np.inf)
        score = np.where(np.isnan(score), np.inf, score)
        sub = score.shape[1:]
        if sub not in rel:
            rel[sub] = np.ravel_multi_index(np.indices(sub).reshape(len(sub), -1), shape[1:]).astype(np.int64)
        start = int(np.dot([s.start for s in sl[1:]], strides[1:] if len(shape) > 1 else []))
        for j, m in enumerate(range(sl[0].start, sl[0].stop)):
            ss, tt, ii = parts.setdefault(m, ([], [], []))
            ss.append(score[j].reshape(-1))
            tt.append(tie[j].reshape(-1))
            ii.append(rel[sub] + (m * block + start))
        count += score.size
        if count >= block_cells:
            merge()
            count = 0
    merge()
    return {m: i for m, (s, t, i) in best.items()}


def rescore(c: cube.Cube, flat: np.ndarray, gait, catalog, options):
    """Full metrics of cube cells in float64 with model.evaluate, and each design's ``spring_mass_kg``
    and ``actuator_mass_kg`` (the motor's mass_kg, 0 where none, and the springs')."""
    d = c.designs(flat)
    out = []
    for name in np.unique(d["motor"]):
        sel = np.flatnonzero(d["motor"] == name)
        design = model.Design.from_axes({a: d[a][sel] for a in model.PARAM_OF})
        chunk = max(8, 1 << int(np.ceil(np.log2(len(sel)))))
        m = model.evaluate_many(design, catalog[str(name)], gait, options, chunk=chunk)
        cols = {k: np.asarray(getattr(m, k)) for k in cube.METRICS}
        cols["spring_mass_kg"] = model.spring_mass_many(design, gait, options, chunk=chunk)
        cols["actuator_mass_kg"] = motor_masses(catalog, [name])[0] + cols["spring_mass_kg"]
        cols |= winding_cols(catalog, str(name), cols["rms_torque_ratio"], options)
        for j, i in enumerate(sel):
            row = {"flat_index": int(flat[i]), "motor": str(name), "n": float(d["n"][i]), "k_s": float(d["k_s"][i]),
                   "k_p": float(d["k_p"][i]), "theta_eq_deg": float(d["theta_eq_deg"][i])}
            for k, v in cols.items():
                row[k] = bool(v[j]) if k == "feasible" else float(v[j])
            out.append(row)
    return out


def _grid_index(c: cube.Cube, rows: list[dict]) -> np.ndarray:
    """(rows, axes) index of each row's value on every grid axis but the motor (reduced ones too):
    the first equal value's; -10 where none is equal (off the grid, or NaN)."""
    axes = [a for a in c.grid if a != "motor"]
    out = np.zeros((len(rows), len(axes)), dtype=np.int64)
    for j, a in enumerate(axes):
        first: dict[float, int] = {}
        for i, v in enumerate(np.asarray(c.grid[a], dtype=np.float64).tolist()):
            if v == v:  # NaN equals nothing
                first.setdefault(v, i)
        out[:, j] = [first.get(r[a], -10) for r in rows]
    return out


def distinct(rows: list[dict], index: np.ndarray, top: int, *, block: int = 128) -> list[dict]:
    """The first ``top`` rows (best first) that are not within one grid step on every axis of any
    better row (the local optima among the rows)."""
    kept: list[int] = []
    index = np.asarray(index)
    for b0 in range(0, len(rows), block):
        blk = index[b0:b0 + block]
        before = np.arange(b0 + len(blk))[None, :] < (b0 + np.arange(len(blk)))[:, None]  # j better than i
        near = np.all(np.abs(blk[:, None, :] - index[None, :b0 + len(blk), :]) <= 1, axis=2)
        for i in np.flatnonzero(~np.any(near & before, axis=1)):
            kept.append(b0 + int(i))
            if len(kept) == top:
                return [rows[i] for i in kept]
    return [rows[i] for i in kept]


def _flags(c: cube.Cube, row: dict) -> dict:
    """``at_limit``: constraint ratios >= LIMIT_RATIO; ``at_edge``: 'axis low|high' where the
    value is the first or last finite value of a grid axis with more than one value."""
    limits = [k for k in quantities.CONSTRAINTS if row[k] >= LIMIT_RATIO]
    return {"at_limit": limits, "at_edge": axis_edges({a: v for a, v in c.grid.items() if a != "motor"}, row)}


def axis_edges(axes: dict, row: dict) -> list[str]:
    """'axis low|high' for each axis (name -> values swept, repeats allowed: a drive file's spring
    values per configuration) on whose first or last finite value the row's value sits, axes of
    fewer than two distinct finite values left out."""
    edges = []
    for a, vals in axes.items():
        finite = np.unique(np.asarray(vals, dtype=np.float64))
        finite = finite[np.isfinite(finite)]
        v = row[a]
        if finite.size < 2 or not np.isfinite(v):
            continue
        if v == finite.min():
            edges.append(f"{a} low")
        elif v == finite.max():
            edges.append(f"{a} high")
    return edges


#: How a topology is named in the answers' text.
TOPOLOGY_NAMES = {"sea": "SEA", "pea": "PEA", "sea_ups": "SEA+UPS", "rigid": "rigid"}


def design_text(row: dict) -> str:
    """'n=231, k_s=rigid, k_p=564 N·m/rad, θ_eq=-1°' (only the parameters a topology uses)."""
    parts = [f"n={row['n']:.4g}"]
    if not np.isinf(row["k_s"]):
        parts.append(f"k_s={row['k_s']:.4g} {quantities.get('k_s').unit}")
    if row["k_p"] != 0 or row["theta_eq_deg"] != 0:
        parts.append(f"k_p={row['k_p']:.4g} {quantities.get('k_p').unit}")
        parts.append(f"θ_eq={row['theta_eq_deg']:+.3g}{quantities.get('theta_eq_deg').unit}")
    return ", ".join(parts)


def limit_edge_words(row: dict) -> list[str]:
    """'WINDING OVER ITS LIMIT', 'limit: a, b' and 'edge: c low' of a row (what it has of them: its
    steady winding temperature over its limit, flagged also where ``thermal_limit`` is off and it is
    no constraint; ``at_limit``; ``at_edge``): the flags of ``best``'s lines and tables on every kind."""
    hot = []
    if _winding_over(row):
        ok = row.get("feasible", row.get("feasible_all")) in (True, 1.0)
        hot = ["WINDING OVER ITS LIMIT" + (" (thermal_limit off: not a constraint)" if ok else "")]
    return hot + ([f"limit: {', '.join(row['at_limit'])}"] if row.get("at_limit") else []) + \
        ([f"edge: {', '.join(row['at_edge'])}"] if row.get("at_edge") else [])


def winding_cols(catalog, motor: str, rms_torque_ratio, options) -> dict:
    """A paper motor's steady winding temperature (°C) and its ratio to the limit at the designs of eq.
    (9)'s ``rms_torque_ratio`` (``model.winding_of_rms``), where its TOML gives a thermal resistance;
    else {} (no thermal data: no winding temperature, as on a drive file)."""
    rth = catalog.entries[catalog.names.index(motor)].get("thermal_resistance_K_per_W")
    if rth is None:
        return {}
    temp, ratio = model.winding_of_rms(rms_torque_ratio, catalog[motor], rth, options)
    return {"winding_temperature_C": temp, "winding_temperature_ratio": ratio}


def flag_text(row: dict) -> str:
    """'at the RMS (continuous) torque limit (0.998); at the grid's high end of k_s', or ''."""
    out = []
    if _winding_over(row):
        out.append(f"over its winding's temperature limit ({row['winding_temperature_C']:.4g} °C; thermal_limit "
                   "is off, so not a constraint)")
    if row.get("at_limit"):
        out.append("at the " + " and ".join(f"{quantities.get(k).limit} limit ({row[k]:.3f})"
                                            for k in row["at_limit"]))
    if row.get("at_edge"):
        out.append("at the grid's " + " and ".join(f"{e.split()[1]} end of {e.split()[0]}" for e in row["at_edge"]))
    return "; ".join(out)


class LeastOverloaded:
    """The ``k`` designs with the smallest largest constraint ratio (the least overloaded), over blocks."""

    def __init__(self, k: int):
        self.k = k
        self.worst = np.empty(0)
        self.idx = np.empty(0, np.int64)

    def add(self, index, ratios: dict) -> None:
        w = np.max(np.stack([np.asarray(v, np.float64) for v in ratios.values()]), axis=0)
        w = np.where(np.isnan(w), np.inf, w)
        worst, idx = np.concatenate([self.worst, w]), np.concatenate([self.idx, index])
        if len(worst) > self.k:
            part = np.argpartition(worst, self.k - 1)[: self.k]
            worst, idx = worst[part], idx[part]
        self.worst, self.idx = worst, idx

    def index(self) -> np.ndarray:
        """Their ids, least overloaded first (finite ratios only)."""
        ok = np.isfinite(self.worst)
        order = np.lexsort((self.idx[ok], self.worst[ok]))
        return self.idx[ok][order]



def least_overloaded(c: cube.Cube, k: int, *, block_cells: int = 1 << 22) -> np.ndarray:
    """Flat indices of the ``k`` least overloaded cells of a cube, least first (its constraint ratios read
    chunk by chunk)."""
    lo = LeastOverloaded(k)
    for index, vals in c.iter_blocks(quantities.CONSTRAINTS, block_cells=block_cells):
        lo.add(index, vals)
    return lo.index()


def recommend(results: list["BestDesigns"]) -> str:
    """One paragraph: the lowest-energy design overall, the smallest feasible motor and its energy
    cost against the best, and the limit and edge flags of both."""
    cands = [(res, m, rows[0]) for res in results for m, rows in res.motors.items() if rows]
    if not cands:
        close = [(res, r) for res in results for r in res.closest[:1]]
        text = "No feasible design: no motor meets every limit anywhere on the grid."
        if close:
            res, r = min(close, key=lambda x: x[1]["worst_ratio"])
            text += (f" The least overloaded is {TOPOLOGY_NAMES.get(res.topology, res.topology)} with {r['motor']} "
                     f"({design_text(r)}): its {r['binding_constraint']} is {r['worst_ratio']:.3g}x its limit.")
        return text
    objs = {res.objective for res, _, _ in cands}
    obj = next(iter(objs)) if len(objs) == 1 else "E_elec_J"
    unit = quantities.get(obj).unit
    per = f"{unit} per stride" if unit == "J" else unit  # an energy is per stride, a peak power is not
    by_mass = all(res.by == "actuator_mass_kg" for res, _, _ in cands)
    caps = {res.max_energy_J for res, _, _ in cands} - {None}
    cap = f" under {min(caps):g} J per stride" if caps else ""

    def where(res, m, r):
        return f"{TOPOLOGY_NAMES.get(res.topology, res.topology)} with {m} ({design_text(r)})"

    def rank(x):
        return (x[2]["actuator_mass_kg"], x[2][obj]) if by_mass else x[2][obj]

    best = min(cands, key=rank)
    power = {m: p for res in results for m, p in res.motor_power_W.items()}
    smallest_m = min({m for _, m, _ in cands}, key=lambda m: (power.get(m, np.inf), m))
    small = min((x for x in cands if x[1] == smallest_m), key=rank)
    if by_mass:
        kg, e = best[2]["actuator_mass_kg"], best[2][obj]
        text = [f"Lightest feasible design{cap}: {where(*best)}, actuator {kg:.4g} kg, {e:.4g} {per}."]
    else:
        text = [f"Lowest {obj} overall{cap}: {where(*best)}, {best[2][obj]:.4g} {per}."]
    if small is best or small[2] is best[2]:
        text.append(f"It also uses the smallest motor with a feasible design ({smallest_m}).")
    elif by_mass:
        d = small[2]["actuator_mass_kg"] - best[2]["actuator_mass_kg"]
        text.append(f"The smallest motor with a feasible design, {smallest_m}, weighs "
                    f"{small[2]['actuator_mass_kg']:.4g} kg at least, as {where(*small)}: {d:+.3g} kg against the "
                    "lightest.")
    else:
        d = small[2][obj] - best[2][obj]
        text.append(f"The smallest motor with a feasible design, {smallest_m}, needs {small[2][obj]:.4g} {unit} "
                    f"at best, as {where(*small)}: {d:+.3g} {unit} ({100 * d / best[2][obj]:+.1f} %) against the "
                    f"lowest.")
    said = None
    first = "The lightest design" if by_mass else "The lowest-energy design" if unit == "J" else f"The design of least {obj}"
    for label, (res, m, r) in ((first, best), (f"The best {smallest_m} design", small)):
        f = flag_text(r)
        if not f or (label != first and r is best[2]):
            continue
        if f == said:
            text.append(f"So is {label[0].lower()}{label[1:]}.")
        else:
            text.append(f"{label} is {f}" + ("; refine it (ankle-jax refine) or widen the grid" if r.get("at_edge")
                                             else "") + ".")
        said = f
    if len(objs) > 1:
        text.append(f"(The cubes have different objectives, {', '.join(sorted(objs))}: compared on {obj}.)")
    notes = sorted({res.mass_note for res, _, _ in cands if res.mass_note}) if by_mass else []
    text += [f"{n[0].upper()}{n[1:]}." for n in notes]
    return " ".join(text)


def refined_rows(path) -> tuple[list[dict], dict | None]:
    """The rows (one value per 1-D column) and attributes of any file's 'refined' group (``refine``'s stored
    designs), or ([], None)."""
    got = cube.read_group(path, "refined")
    if got is None:
        return [], None
    arrays, attrs = got
    count = len(next(iter(arrays.values()))) if arrays else 0
    return [{k: v[i].item() for k, v in arrays.items() if np.ndim(v) == 1} for i in range(count)], attrs


def check_cap(max_energy: float | None, unit: str) -> None:
    """A cap on the energy must be a number > 0 (``unit``: 'J per stride' or 'J per day')."""
    if max_energy is not None and not (isinstance(max_energy, (int, float)) and max_energy > 0):
        raise InputError("max_energy", f"must be > 0 {unit}, got {max_energy!r}")


def swept_cap(max_energy: float | None, meta: dict, unit: str) -> float | None:
    """The cap an answer of a cube keeps: ``max_energy`` (``check_cap``-ed by the caller, before the cube
    is opened) where given, else the sweep's own (a capped grid sweep's ``max_energy_J``: its designs over
    it are not feasible in the file); one above the sweep's is refused, since the designs over that were
    not kept."""
    swept = float(meta.get("max_energy_J", math.inf))
    if not math.isfinite(swept):
        return max_energy
    if max_energy is not None and max_energy > swept:
        raise InputError("max_energy", f"the cube was swept under {swept:g} {unit}, so its designs over that were "
                                       f"not kept: give at most {swept:g}")
    return swept if max_energy is None else max_energy


@in_float64
def best_designs(path: str | os.PathLike, top: int = 5, *, by: str = "E_elec_J",
                 max_energy: float | None = None) -> BestDesigns:
    """The ``top`` best feasible designs of each motor of a cube, re-scored in float64.

    Candidates are the best cells by the stored (float32) objective; each is re-evaluated with
    ``model.evaluate_many`` on the cube's gait, motors and model, ranked by the exact objective
    and thinned to distinct designs (see the module). ``by="actuator_mass_kg"`` ranks by the
    actuator mass instead (the motor's mass_kg and the springs', of equal masses the lowest
    objective); ``max_energy`` (J per stride) keeps the designs whose float64 objective is at most
    it ("the lightest design under X J"). Rows carry the ``at_limit`` and ``at_edge`` flags;
    ``recommendation`` is ``recommend([result])``. Also returns the cube's refined designs, if any.
    """
    check_count("top", top)
    check_by(by)
    check_cap(max_energy, "J per stride")
    with cube.open(path) as c:
        max_energy = swept_cap(max_energy, c.meta, "J per stride")
        objective = c.meta.get("objective", "E_elec_J")
        energy = c.energy  # the cap's, whatever the objective
        gait, catalog, options = c.gait(), c.catalog(), c.options()
        near = 3 ** sum(1 for a in c.grid if a != "motor" and len(c.grid[a]) > 1)  # a cell and its neighbours
        want = min(max(4 * top, top + 8) * near, max(MAX_CANDIDATES, 4 * top))
        cand = top_candidates(c, objective, want, by=by, max_energy=max_energy, energy=energy)
        key = (lambda r: r[objective]) if by == "E_elec_J" else (lambda r: (r[by], r[objective]))
        motors, examined = {}, {}
        for m_idx, name in enumerate(c.axes["motor"]):
            rows = rescore(c, cand[m_idx], gait, catalog, options) if m_idx in cand and cand[m_idx].size else []
            rows = sorted((r for r in rows if r["feasible"] and (max_energy is None or r[energy] <= max_energy)),
                          key=key)
            examined[str(name)] = len(rows)
            rows = distinct(rows, _grid_index(c, rows), top)
            motors[str(name)] = [{**r, **_flags(c, r)} for r in rows]
        smallest = next((m for m in catalog.names if motors.get(m)), None)
        closest = []
        if smallest is None and max_energy is not None:
            low = top_candidates(c, energy, 1)
            lows = [rescore(c, i, gait, catalog, options)[0][energy] for i in low.values() if i.size]
            raise InputError("max_energy", f"no feasible design under {max_energy:g} J per stride in {path}"
                                           + (f" (lowest {min(lows):.4g})" if lows else " (none is feasible)"))
        if smallest is None and c.complete:  # nothing feasible: the least overloaded, as for a gait set
            rows = rescore(c, least_overloaded(c, top), gait, catalog, options)
            for r in rows:
                ratios = {k: r[k] for k in quantities.CONSTRAINTS}
                r["binding_constraint"] = max(ratios, key=lambda k: -np.inf if np.isnan(ratios[k]) else ratios[k])
                r["worst_ratio"] = ratios[r["binding_constraint"]]
            closest = sorted(rows, key=lambda r: r["worst_ratio"])
        ref_rows, ref_attrs = refined_rows(path)
        power = {n: float(np.asarray(catalog[n].rated_power)) for n in catalog.names}
        res = BestDesigns(path=str(path), topology=c.topology, objective=objective, regen=c.regen,
                          complete=c.complete, cells=int(np.prod(c.shape)), reduced_over=list(c.reduced_over),
                          motors=motors, smallest_feasible_motor=smallest, refined=ref_rows,
                          refined_attrs=ref_attrs,
                          progress="" if c.complete else c.progress, motor_power_W=power, examined=examined,
                          closest=closest, by=by, max_energy_J=max_energy,
                          mass_note=catalog.mass_note([str(m) for m in c.axes["motor"]]))
        return dataclasses.replace(res, recommendation=recommend([res]))


@dataclasses.dataclass(frozen=True)
class SetBest:
    """The best design of a set sweep for the day, and for one condition only.

    Each of ``day`` and ``only`` is a dict: the design axes (motor, n, k_s, k_p, theta_eq_deg),
    ``E_elec_weighted_J``, ``E_elec_noregen_weighted_J`` and ``E_elec_weighted_Wh`` (its day, with
    regeneration and without), ``feasible_all``, ``binding_condition``, and the chosen condition's
    ``E_elec_J`` and ``feasible``; None where no design qualifies (``day``: feasible in every
    condition; ``only``: feasible in that condition). ``closest``: where no design is feasible all
    day, the least overloaded one (the least largest constraint ratio over every condition), so the
    answer says how far the swept designs fall short. ``energy``: the day's energy the cube ranks by
    (``energy_names``), in which ``extra_J_per_day`` and the recommendation count too.
    """

    condition: str
    day: dict | None
    only: dict | None
    closest: dict | None = None
    energy: str = "E_elec_weighted_J"
    # where the cube stores the actuator's mass for the day: the lightest design feasible all day and
    # the one of least system mass (actuator + the day's battery); None where none (or no mass stored)
    lightest: dict | None = None
    least_system_mass: dict | None = None
    # with a cap on the day's energy (J/day): the lightest design feasible all day under it
    lightest_under: dict | None = None
    max_energy_J: float | None = None
    # what the sweep minimized (``swept_objective``) and, where that is neither the day's energy nor a
    # mass for the day (answered above), the design of its least value feasible all day
    objective: str = "E_elec_J"
    least: dict | None = None

    def rows(self) -> list[tuple[str, dict | None]]:
        """(key, row) in the order they are shown: the day's best, the least of the sweep's objective
        where that is another, the least overloaded where nothing is feasible all day, the lightest
        feasible all day and the least system mass where the cube stores the day's mass, the best for
        one condition only."""
        return [("day", self.day), *([("least", self.least)] if self.least is not None else []),
                *([("closest", self.closest)] if self.closest is not None else []),
                *((k, getattr(self, k)) for k in SET_MASS_LABELS if getattr(self, k) is not None),
                ("only", self.only)]

    @property
    def labels(self) -> dict[str, str]:
        """Each row's name, as ``best`` and the report show it."""
        out = {"day": "best for the day", "only": f"best for {self.condition} only", **SET_MASS_LABELS}
        if self.least is not None:
            out["least"] = f"least of the sweep's objective, {set_by_words(self.objective)} (feasible all day)"
        if self.closest is not None:
            out["closest"] = f"least overloaded on the day (largest ratio {self.closest['worst_ratio']:.3g})"
        if self.max_energy_J is not None:
            out["lightest_under"] = (f"lightest feasible all day under {self.max_energy_J:g} J per day "
                                     f"({self.max_energy_J / gaitset_mod.J_PER_WH:.4g} Wh)")
        return out

    @property
    def extra_J_per_day(self) -> float | None:
        """What designing for ``condition`` only costs on the day (J/day of ``energy``), where both are
        feasible."""
        if self.day is None or self.only is None or not self.only["feasible_all"]:
            return None
        return self.only[self.energy] - self.day[self.energy]


def set_row(ds, flat: int, condition: str) -> dict:
    axes = [d for d in ds["E_elec_weighted_J"].dims]
    idx = np.unravel_index(flat, ds["E_elec_weighted_J"].shape)
    out = {}
    for a, i in zip(axes, idx):
        v = ds[a].values[i]
        out[cube.axis_of(a)] = str(v) if a == "drive" else float(v)
    for a in ds.attrs["reduced_over"]:
        out[cube.axis_of(a)] = float(ds[f"grid_{a}"].values[int(ds[f"argmin_{a}"].values[idx])])
    sel = dict(zip(axes, idx))
    e = float(ds["E_elec_weighted_J"].values[idx])
    names = list(ds["condition"].values)
    c = names.index(condition)
    out.update(E_elec_weighted_J=e, E_elec_noregen_weighted_J=float(ds["E_elec_noregen_weighted_J"].values[idx]),
               E_elec_weighted_Wh=e / 3600.0, feasible_all=bool(ds["feasible_all"].values[idx]),
               binding_condition=names[int(ds["binding_condition"].values[idx])],
               E_elec_J=float(ds["E_elec_J"].values[(c,) + tuple(sel.values())]),
               feasible=bool(ds["feasible"].values[(c,) + tuple(sel.values())]))
    for k in ("binding_ratio", "actuator_mass_day_kg"):  # cubes of earlier releases hold neither
        if k in ds.data_vars:
            out[k] = float(ds[k].values[idx])
    if "actuator_mass_day_kg" in out:
        out["system_mass_kg"] = float(set_system_mass(ds, idx))
    return out


def set_system_mass(ds, at=Ellipsis):
    """A set cube's system mass at ``at`` (default every cell), kg: its stored actuator mass for the day
    and the battery cells for the day's energy it counts (``energy_names``)."""
    kg = np.asarray(ds["actuator_mass_day_kg"].values[at], np.float64)
    return kg + gaitset_mod.battery_mass_kg(ds[energy_names(ds)[0]].values[at])


def energy_names(ds) -> tuple[str, str]:
    """(the day's, one condition's) energy a set cube ranks by: with regeneration (``E_elec_weighted_J``,
    ``E_elec_J``) or, where its sweep's objective is the energy without it, ``E_elec_noregen_*``."""
    noregen = "noregen" in str(ds.attrs.get("objective", ""))
    return ("E_elec_noregen_weighted_J", "E_elec_noregen_J") if noregen else ("E_elec_weighted_J", "E_elec_J")


def swept_objective(ds) -> str:
    """What a set cube's sweep minimized (its ``objective`` attribute), as ``best --by`` names it:
    'E_elec_J' (the day's energy it counts), 'actuator_mass_kg' or 'system_mass_kg' (the day's),
    '<metric>_worst' (its worst condition's) or '<metric>@<condition>' (one condition's)."""
    text = str(ds.attrs.get("objective", "weighted E_elec_J"))
    if text.startswith("weighted ") or text in ("actuator_mass_kg", "system_mass_kg"):
        return "E_elec_J" if text.startswith("weighted ") else text
    if text.startswith("worst "):
        return f"{text.removeprefix('worst ')}_worst"
    metric, _, cond = text.partition(" in ")
    return f"{metric}@{cond}"


def set_by(ds, by: str) -> tuple[str, str | int]:
    """(metric, over) of a set cube's ``by``: over "day" for the day's energy (the one it counts) and
    masses, "worst" for '<metric>_worst', a condition's index for '<metric>@<condition>' (a metric
    minimized); anything else is one line naming the choices."""
    names = [str(x) for x in ds["condition"].values]
    if by in (*DRIVE_BY, "system_mass_kg"):
        return by, "day"
    metric, cond = quantities.per_condition(by) or (None, None)
    if metric in quantities.OBJECTIVE_METRICS and quantities.get(metric).sense == "min" and cond in (None, *names):
        return metric, "worst" if cond is None else names.index(cond)
    raise InputError("by", f"one of {', '.join((*DRIVE_BY, 'system_mass_kg'))}, <metric>_worst (the worst "
                           f"condition's) or <metric>@<condition> (e.g. P_elec_peak_W_worst, E_elec_J@{names[0]}; "
                           f"conditions: {', '.join(names)}), got {by!r}")


def set_by_metric(by: str) -> str:
    """The metric of a '<metric>_worst' or '<metric>@<condition>' ``by`` (``quantities.per_condition``)."""
    return quantities.per_condition(by)[0]


def set_values(ds, by: str) -> np.ndarray:
    """A set cube's stored value of ``by`` (``set_by``) at every cell of its day grid (drive, <axes>),
    float64, NaN where unknown."""
    set_by(ds, by)
    if by == "E_elec_J":
        return np.asarray(ds[energy_names(ds)[0]].values, np.float64)
    return set_objective(ds, "actuator_mass_day_kg" if by == "actuator_mass_kg" else by)[0]


def set_objective(ds, name: str) -> tuple[np.ndarray, str]:
    """(values over the stored cells, sense) of a set objective: ``E_elec_weighted_J``,
    ``E_elec_noregen_weighted_J`` (J/day, min), the day's ``actuator_mass_day_kg`` and
    ``binding_ratio`` and ``system_mass_kg`` (the actuator and the battery cells for the day's
    energy the cube counts, ``energy_names``, at ``gaitset.DEFAULT_SPECIFIC_ENERGY_WH_PER_KG``;
    min; cubes of earlier releases hold none of these), ``<metric>_worst``: the metric's worst
    condition (max over conditions for a 'min' metric, min for a 'max' one), or
    ``<metric>@<condition>``: one condition's."""
    day = [n for n in ("E_elec_weighted_J", "E_elec_noregen_weighted_J", "actuator_mass_day_kg", "binding_ratio")
           if n in ds.data_vars]
    if name in day:
        return ds[name].values.astype(np.float64), "min"
    massed = "actuator_mass_day_kg" in ds.data_vars
    if name == "system_mass_kg" and massed:
        return set_system_mass(ds), "min"
    metric, cond = quantities.per_condition(name) or (None, None)
    names = [str(x) for x in ds["condition"].values]
    if metric in quantities.OBJECTIVE_METRICS and cond in (None, *names):
        q = quantities.get(metric)
        v = ds[metric].values.astype(np.float64)
        if cond is not None:
            return v[names.index(cond)], q.sense
        return (np.max(v, axis=0) if q.sense == "min" else np.min(v, axis=0)), q.sense
    known = day + (["system_mass_kg"] if massed else []) + [f"{m}_worst" for m in quantities.OBJECTIVE_METRICS]
    raise InputError("objectives", f"unknown set objective {name!r} (known: {', '.join(known)}, or "
                                   f"<metric>@<condition> of {', '.join(names)})")


def set_by_words(by: str) -> str:
    """'the worst condition's energy per stride', 'the peak electrical power in stairs_up': a set cube's
    ``by`` in words."""
    if by in ("E_elec_J", "actuator_mass_kg", "system_mass_kg"):
        return {"E_elec_J": "the day's energy", "actuator_mass_kg": "the actuator's mass for the day",
                "system_mass_kg": "the system mass (actuator + the day's battery)"}[by]
    what = quantities.get(set_by_metric(by)).label
    return f"the {what} in {by.partition('@')[2]}" if "@" in by else f"the worst condition's {what}"


def set_by_value(by: str, value: float) -> str:
    """'31.2 J per stride', '412 W': a value of a set cube's ``by`` (``set_by``) as a person reads it."""
    if by in ("actuator_mass_kg", "system_mass_kg"):
        return f"{value:.4g} kg"
    if by == "E_elec_J":
        return f"{value / gaitset_mod.J_PER_WH:.4g} Wh per day"
    unit = quantities.get(set_by_metric(by)).unit
    return f"{value:.4g}" + (f" {unit}" if unit else "") + (" per stride" if unit == "J" else "")


def stored_worst(ds) -> np.ndarray:
    """Each cell's largest stored constraint ratio over every constraint and condition, on a set cube's
    day grid (drive, <axes>): how far a design is from feasible all day (float64; NaN where a ratio is NaN)."""
    return np.max(gaitset_mod.worst_ratio({k: ds[k].values for k in quantities.CONSTRAINTS}), axis=0)


def best_for_set(ds, condition: str | None = None, max_energy: float | None = None) -> SetBest:
    """Best for the day (min weighted energy among designs feasible in every condition) next to the
    best for ``condition`` only (min of its energy per stride among designs feasible there; default
    the condition named ``level_natural``, else the heaviest-weighted), from a ``sweep_set``
    dataset; the energy is the sweep's own objective's, with or without regeneration
    (``energy_names``). Where the cube stores the day's mass, also the lightest design feasible all
    day, the one of least system mass and, with ``max_energy`` (J/day), the lightest under it."""
    names = [str(x) for x in ds["condition"].values]
    if condition is None:
        condition = "level_natural" if "level_natural" in names else names[int(np.argmax(ds["weight"].values))]
    if condition not in names:
        raise InputError("condition", f"{condition!r} is not a condition of the set ({', '.join(names)})")
    c = names.index(condition)
    day_key, one_key = energy_names(ds)
    view = cell_view(ds)
    e_day = np.where(view["feasible"], view["energy"], np.inf)
    e_one = np.where(ds["feasible"].values[c], ds[one_key].values[c], np.inf).reshape(-1)
    only = set_row(ds, int(np.argmin(e_one)), condition) if np.isfinite(e_one).any() else None
    if max_energy is not None:
        if not np.isfinite(e_day).any():
            raise InputError("max_energy", "no design is feasible in every condition, so none under a cap")
        if view["actuator_mass_kg"] is None:
            raise InputError("max_energy", "the cube stores no actuator mass for the day (an earlier release wrote "
                                           "it): sweep it again to rank by mass under a cap")
        if not (e_day <= max_energy).any():
            raise InputError("max_energy", f"no design feasible all day under {max_energy:g} J per day "
                                           f"({max_energy / gaitset_mod.J_PER_WH:.4g} Wh; the lowest is "
                                           f"{np.min(e_day):.6g} J)")
    cells = answer_cells(view, None if max_energy is None else e_day <= max_energy)  # as a drive file's
    day, lightest, least_system, under = (None if cells.get(k) is None else set_row(ds, cells[k], condition)
                                          for k in ("lowest_energy", "lightest", "least_system_mass", "lightest_under"))
    objective = swept_objective(ds)
    least = None
    if objective not in ("E_elec_J", "actuator_mass_kg", "system_mass_kg"):  # else answered above
        value = set_values(ds, objective).reshape(-1)
        at = _best_cell(value, view["feasible"], view["energy"])  # of equal values the lower energy
        least = None if at is None else set_row(ds, at, condition) | {objective: float(value[at])}
    closest = None
    if day is None:
        worst = stored_worst(ds).reshape(-1)
        worst = np.where(np.isnan(worst), np.inf, worst)
        if np.isfinite(worst).any():
            closest = set_row(ds, int(np.argmin(worst)), condition) | {"worst_ratio": float(np.min(worst))}
    return SetBest(condition, day, only, closest, day_key, lightest, least_system, under, max_energy, objective, least)


def _cell_designs(ds, flat: np.ndarray) -> tuple[dict, np.ndarray]:
    """The design of each flat cell of a set cube's day grid (motor, n, k_s, k_p, theta_eq_deg, the
    reduced axes' from their argmin) and its index on every axis but the drive (``_best.distinct``)."""
    dims = list(ds["E_elec_weighted_J"].dims)
    at = np.unravel_index(np.asarray(flat, np.int64), ds["E_elec_weighted_J"].shape)
    out, index = {}, []
    for a, i in zip(dims, at):
        v = ds[a].values[i]
        out[cube.axis_of(a)] = v.astype(str) if a == "drive" else np.asarray(v, np.float64)
        if a != "drive":
            index.append(i)
    for a in ds.attrs["reduced_over"]:
        j = ds[f"argmin_{a}"].values[at].astype(np.int64)
        out[cube.axis_of(a)] = np.asarray(ds[f"grid_{a}"].values[j], np.float64)
        index.append(j)
    return {**{k: np.full(len(flat), v) for k, v in model.ABSENT.items()}, **out}, np.stack(index, axis=1)


def set_designs(ds, gait_set: GaitSet, catalog, options, top: int, *, by: str = "E_elec_J",
                max_energy: float | None = None) -> dict[str, list[dict]]:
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
    ``LIMIT_RATIO``, with the condition of the largest) and ``at_edge``; its float64 actuator mass
    for the day (``actuator_mass_day_kg``: the motor's and the largest springs' over the conditions)
    and ``system_mass_kg`` (that and the battery for the day's energy). ``by`` ranks by the day's
    energy (``E_elec_J``), its actuator mass (``actuator_mass_kg``) or system mass
    (``system_mass_kg``), of equal masses the lowest energy; ``max_energy`` (J/day) keeps the designs
    under it.
    """

    day_key, _ = energy_names(ds)
    metric, over = set_by(ds, by)
    names, w = list(gait_set.names), np.asarray(gait_set.weights, np.float64)
    stacked = gait_set.stacked()
    M = len(ds["motor"])
    e_stored = ds[day_key].values.astype(np.float64)
    ok = ds["feasible_all"].values.astype(bool) & ~np.isnan(e_stored)
    if max_energy is not None:
        ok &= e_stored <= max_energy * (1 + CAP_SLACK)
    tie = np.where(ok, e_stored, np.inf).reshape(M, -1)
    key = tie
    if by != "E_elec_J":
        key = np.where(ok, set_values(ds, by), np.inf).reshape(M, -1)
        key = np.where(np.isnan(key), np.inf, key)
    overloaded = not (ds["feasible_all"].values.astype(bool) & ~np.isnan(e_stored)).any()
    if overloaded:  # nothing feasible all day: rank by the largest stored constraint ratio instead
        worst = stored_worst(ds)
        key = np.where(np.isnan(worst), np.inf, worst).reshape(M, -1)
    drive_kg = motor_masses(catalog, ds["motor"].values)
    axes = [a for a in ds["E_elec_weighted_J"].dims if a != "drive"]
    grid_axes = {**{cube.axis_of(a): ds[a].values for a in axes},
                 **{cube.axis_of(a): ds[f"grid_{a}"].values for a in ds.attrs["reduced_over"]}}
    near = 3 ** sum(1 for v in grid_axes.values() if len(v) > 1)  # a cell and its neighbours
    want = min(max(4 * top, top + 8) * near, max(MAX_CANDIDATES, 4 * top))
    per = key.shape[1]
    out = {}
    for m, motor in enumerate(ds["motor"].values.astype(str)):
        ok = np.flatnonzero(np.isfinite(key[m]))
        order = (np.argsort(key[m, ok], kind="stable") if key is tie or overloaded
                 else np.lexsort((tie[m, ok], key[m, ok])))
        cand = ok[order[:want]] + m * per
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
        design = model.Design.make(d["n"], k_s=d["k_s"], k_p=d["k_p"], theta_eq_deg=d["theta_eq_deg"])
        kg_day = drive_kg[m] + np.max([model.spring_mass_many(design, g, options) for g in gait_set.gaits], axis=0)
        sys_kg = kg_day + gaitset_mod.battery_mass_kg(e_day[day_key])
        if max_energy is not None:
            feas = feas & (e_day[day_key] <= max_energy)
        if over == "day":
            rank = {"E_elec_J": e_day[day_key], "actuator_mass_kg": kg_day, "system_mass_kg": sys_kg}[by]
        else:  # a metric's worst condition, or one condition's
            per_c = np.asarray(getattr(met, metric), np.float64)[:, :len(cand)]
            rank = np.max(per_c, axis=0) if over == "worst" else per_c[over]
        ratios = {k: cols[k] for k in quantities.CONSTRAINTS}
        hot = {k: np.max(v, axis=0) for k, v in winding_cols(catalog, motor, cols["rms_torque_ratio"],
                                                             options).items()}  # the hottest condition's
        per_condition = gaitset_mod.worst_ratio(ratios)  # (C, B)
        largest = np.max(np.where(np.isnan(per_condition), np.inf, per_condition), axis=0)  # (B,)
        bind = gaitset_mod.binding_index(ratios)
        rows = []
        for j in (np.flatnonzero(np.isfinite(largest)) if overloaded else np.flatnonzero(feas)):
            r = {"flat_index": int(cand[j]), "motor": motor, **{a: float(d[a][j]) for a in grid_axes},
                 **{k: float(v[j]) for k, v in e_day.items()},
                 "E_elec_weighted_Wh": float(e_day["E_elec_weighted_J"][j]) / gaitset_mod.J_PER_WH,
                 "actuator_mass_day_kg": float(kg_day[j]), "system_mass_kg": float(sys_kg[j]),
                 "feasible_all": bool(feas[j]), "binding_condition": names[int(bind[j])],
                 **{k: float(v[j]) for k, v in hot.items()}, **({} if over == "day" else {by: float(rank[j])})}
            worst = {k: v[int(bind[j]), j] for k, v in ratios.items()}
            r["binding_constraint"] = max(worst, key=lambda k: -np.inf if np.isnan(worst[k]) else worst[k])
            if overloaded:
                r["worst_ratio"] = float(largest[j])
            limits = []
            for k, v in ratios.items():
                c = int(np.argmax(np.where(np.isnan(v[:, j]), -np.inf, v[:, j])))
                if v[c, j] >= LIMIT_RATIO:
                    limits.append(f"{k} ({names[c]})")
            rows.append(((float(largest[j]),) if overloaded else (float(rank[j]), float(e_day[day_key][j])), r,
                         index[j], limits))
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


#: How ``best`` names a set cube's answers by mass (``SetAnswers.rows``).
SET_MASS_LABELS = {"lightest": "lightest feasible all day (the actuator's mass for the day)",
                   "lightest_under": "lightest feasible all day under the cap on the day's energy",
                   "least_system_mass": "least system mass (actuator + the day's battery)"}


@dataclasses.dataclass(frozen=True)
class SetAnswers(Answer):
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
    mass_note: str = ""  # motors without mass_kg: their actuator mass is the springs' alone
    by: str = "E_elec_J"  # what ``designs`` are ranked by (``set_by``)

    kind: ClassVar[str] = "set"

    def _listed(self) -> list[tuple[str, list[dict]]]:
        return list((self.designs or {}).items())

    @property
    def closest(self) -> list[dict]:
        """Where no design is feasible all day: each motor's least overloaded distinct designs
        (``designs``, ``worst_ratio`` the largest float64 constraint ratio over every condition), least
        first; else empty."""
        rows = [r for rs in (self.designs or {}).values() for r in rs if "worst_ratio" in r]
        return sorted(rows, key=lambda r: r["worst_ratio"])

    @property
    def day_energy(self) -> str:
        """The day's energy the cube ranks by (``energy_names``, as ``best`` chose it): ``designs`` are
        ordered by it."""
        return self.best.energy

    def day_J(self, result) -> float:
        """A row's float64 recheck (``gaitset.SetMetrics``) in the day's energy the cube counts: with
        regeneration, or without where its sweep's objective is the energy without it."""
        return getattr(result, self.day_energy)

    @property
    def recommendation(self) -> str:
        """One paragraph: ``set_recommendation`` of the answer."""
        return set_recommendation(self.best, self.topology, self.mass_note)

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
        return out | {"designs": designs, "refined": list(self.refined), "mass_note": self.mass_note,
                      "recommendation": self.recommendation}

    def rows(self) -> list[tuple[str, dict | None]]:
        """``SetBest.rows``."""
        return self.best.rows()


def answers_text(low: dict, answers, same, describe) -> str:
    """The answers' sentences of a recommendation, after its lowest-energy design ``low``: ' Name:
    <describe(row)>.' for each (name, row) of ``answers`` (None rows left out), or ' Name: the <earlier
    answer>.' where ``same(earlier, row)`` (one design answering twice is named once)."""
    said, text = [("lowest-energy design", low)], ""
    for name, r in answers:
        if r is None:
            continue
        who = next((w for w, x in said if same(x, r)), None)
        text += f" {name}: the {who}." if who else f" {name}: {describe(r)}."
        said.append((name[0].lower() + name[1:].split(" (")[0], r))
    return text


def set_recommendation(best: SetBest, topology: str, mass_note: str = "") -> str:
    """One paragraph from a set cube's best rows: the lowest energy for the day (Wh per day, binding condition)
    and what designing for ``best.condition`` only costs on the day, or the least overloaded design;
    ``mass_note`` (motors without a mass) where it names a mass."""

    day, only, name = best.day, best.only, TOPOLOGY_NAMES.get(topology, topology)
    if day is None:
        c = best.closest
        return ("No design is feasible in every condition." if c is None else
                f"No design is feasible in every condition: the least overloaded is {name} with {c['motor']} "
                f"({design_text({**model.ABSENT, **c})}), its largest constraint "
                f"ratio {c['worst_ratio']:.3g}x its limit.")
    row = {**model.ABSENT, **day}
    noregen = " (without regeneration)" if "noregen" in best.energy else ""
    text = (f"Lowest energy for the day{noregen}: {name} with {day['motor']} ({design_text(row)}), "
            f"{day[best.energy] / gaitset_mod.J_PER_WH:.4g} Wh per day; binding condition "
            f"{day['binding_condition']}.")
    if best.least is not None:  # what the sweep minimized, where it is neither the day's energy nor a mass
        r = best.least
        same = all(day.get(a) == r.get(a) for a in ("motor", *model.PARAM_OF))
        text += (f" The sweep's objective, {set_by_words(best.objective)}, is least at "
                 + ("the same design" if same else f"{r['motor']} ({design_text({**model.ABSENT, **r})})")
                 + f": {set_by_value(best.objective, r[best.objective])}"
                 + ("" if same else f", {r[best.energy] / gaitset_mod.J_PER_WH:.4g} Wh per day") + ".")
    cap = "" if best.max_energy_J is None else f" under {best.max_energy_J / gaitset_mod.J_PER_WH:.4g} Wh per day"
    text += answers_text(day, [("Lightest feasible all day", best.lightest),
                               (f"Lightest feasible all day{cap}", best.lightest_under),
                               ("Least system mass (actuator + the day's battery)", best.least_system_mass)],
                         lambda x, r: all(x.get(a) == r.get(a) for a in ("motor", *model.PARAM_OF)),
                         lambda r: (f"{r['motor']} ({design_text({**model.ABSENT, **r})}), actuator "
                                    f"{r['actuator_mass_day_kg']:.4g} kg for the day, "
                                    f"{r[best.energy] / gaitset_mod.J_PER_WH:.4g} Wh per day"))
    if mass_note and best.lightest is not None:  # the masses just named count an unknown motor mass as 0
        text += f" {mass_note[0].upper()}{mass_note[1:]}."
    if best.extra_J_per_day is not None:
        text += f" The best design for {best.condition} only costs {best.extra_J_per_day / 3600:+.3g} Wh per day more."
    elif only is not None:
        text += f" The best design for {best.condition} only is not feasible all day."
    return text


def set_answers(path, condition: str | None = None, top: int = 5, *, by: str | None = None,
                max_energy: float | None = None) -> SetAnswers:
    """Open a set cube and answer ``best_for_set(ds, condition, max_energy)``, every row rechecked in
    float64 (``gaitset.evaluate_set``) in every condition with the stored options and catalog, and
    each motor's ``top`` best distinct designs for the day by ``by`` (``set_designs``; default what the
    sweep minimized, ``set_objective``)."""
    import json

    from ankle_jax.errors import check_count
    from ankle_jax.physics.gaitset import evaluate_set
    from ankle_jax.store import dataset as store

    check_count("top", top)
    check_cap(max_energy, "J per day")
    ds = store.open_dataset(path)
    by = swept_objective(ds) if by is None else by
    set_by(ds, by)
    if by in ("actuator_mass_kg", "system_mass_kg") and "actuator_mass_day_kg" not in ds.data_vars:
        raise InputError("by", f"{path} stores no actuator mass for the day (an earlier release wrote it): sweep "
                               "it again to rank by mass")
    gs = store.gait_set(path)
    meta = json.loads(ds.attrs["meta"])
    max_energy = swept_cap(max_energy, meta, "J per day")
    b = best_for_set(ds, condition, max_energy)
    cat, options = store.set_catalog(meta), store.options(meta)
    results = {key: evaluate_set(set_row_design(row), cat[row["motor"]], gs, options)
               for key, row in b.rows() if row is not None}
    designs = set_designs(ds, gs, cat, options, top, by=by, max_energy=max_energy)
    return SetAnswers(str(path), ds.attrs["topology"], ds.attrs["objective"], gs, b, results, options, cat,
                      bool(meta.get("regen", True)), ds, designs=designs, by=by,
                      mass_note=cat.mass_note([str(m) for m in ds["motor"].values]))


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


#: at most this many designs evaluated for the least overloaded where no feasible design is stored
OVERLOADED_BUDGET = 4096


#: least overloaded designs listed
CLOSEST_ROWS = 5


#: the ratios of a catalog drive's limits (``model.drive_feasible``)
_LIMITS = (*quantities.CONSTRAINTS, "gearbox_torque_ratio", "gearbox_peak_torque_ratio")


#: What ``best --by`` and ``refine --objective`` rank drives by.
DRIVE_BY = ("E_elec_J", "actuator_mass_kg")




@dataclasses.dataclass(frozen=True)
class DriveBest(Answer):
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
    axes: tuple[str, str] = ("drives", "stage ratios")  # what the file's two axes hold, in words
    mass_note: str = ""  # paper motors without mass_kg: their actuator mass is the springs' alone
    kept: str = "argmin"  # what the file stores per (drive, stage ratio): "argmin", "front" or "all" (every design)
    stored: str = ""  # each stored cell in words (``stored_what``)

    kind: ClassVar[str] = "drive"

    def table(self) -> list[dict]:
        return [{"group": r["drive"], "rank": i, **model.ABSENT, **r} for i, r in enumerate(self.rows, 1)]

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
            cap = (f"{self.max_energy_J:g} J per day ({self.max_energy_J / gaitset_mod.J_PER_WH:.4g} Wh)" if day
                   else f"{self.max_energy_J:g} J per stride")
            names.insert(1, ("lightest_under", f"Lightest under {cap}"))
        text += answers_text(low, [(name, self.answers.get(key)) for key, name in names],
                             lambda x, r: drive_design(x) == drive_design(r),
                             lambda r: f"{drive_text(r)}, {_amounts(r, day)}")
        if of_conditions(self.by) and self.rows:  # the drives ranked by the worst or one condition's value
            r, own = self.rows[0], " (the sweep's objective)" if self.by == self.objective else ""
            text += (f" By {set_by_words(self.by)}{own}: {drive_text(r)}, {set_by_value(self.by, r[self.by])}, "
                     f"{_amounts(r, day)}.")
        light = self.answers.get("lightest")
        if self.mass_note:  # a motor's unknown mass counts as 0: no price per kg across motors
            text += f" {self.mass_note[0].upper()}{self.mass_note[1:]}."
        if not self.mass_note or (light is not None and light["drive"] == low["drive"]):
            text += _kg_price(low, light, day)
        return text + (_alone_text(self.condition) if self.condition is not None else "")

    def as_dict(self) -> dict:
        return {**dataclasses.asdict(self), "recommendation": self.recommendation}


def drive_design(r: dict) -> tuple:
    """What makes a drive row one design: its drive, stage ratio and springs (answers that share it
    are one design, said once)."""
    return tuple(r[k] for k in ("drive", "stage_ratio", *SPRING_AXES))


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
    """'DRIVE — its name in words — at stage ratio 9.75 (n=..., k_s=..., ...)' of a drive row, for the
    answers' text (a paper motor, gearbox "": its name and n alone)."""

    where = "" if r.get("gearbox") == "" else f" at stage ratio {r['stage_ratio']:.4g}"
    name = r.get("drive_name", r["drive"])
    return f"{r['drive']}{'' if name == r['drive'] else f' — {name} —'}{where} ({design_text(r)})"


def _winding_over(r: dict) -> bool:
    """Whether a drive row's steady winding temperature passes its limit (NaN, no thermal data: no)."""
    return r.get("winding_temperature_ratio", 0.0) > 1.0


def drive_flags(r: dict) -> list[str]:
    """What a drive row's numbers do not say at a glance: not feasible in float64, its winding over its
    temperature limit (flagged also where ``thermal_limit`` is off and the limit is no constraint), a
    constraint at its limit (``at_limit``), an axis at its edge (``at_edge``). Shared by ``best``'s
    lines, the report's tables and the recommendation."""

    return ([] if r["feasible"] == 1.0 else ["INFEASIBLE in float64"]) + limit_edge_words(r)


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


def check_by(by: str, field: str = "by") -> None:
    if by not in DRIVE_BY:
        raise InputError(field, f"one of {', '.join(DRIVE_BY)}, got {by!r}")


#: What best and pareto read whole of a drive file (not every metric of every condition and front point;
#: the design's n and springs are read at the cells answered, ``store.read_cells``).
_READ = ("feasible", "feasible_all", "E_elec_J", "E_elec_weighted_J", "actuator_mass_kg", "actuator_mass_day_kg")


def drive_meta(path) -> dict:
    """A drive file's metadata; any other file is one line."""
    if store.kind(path) not in ("drive", "drive-1"):
        raise InputError("cube", f"{path} is not a drive file (ankle-jax drives SPEC -o FILE.h5 writes one)")
    return store.meta(path)


def stored_cells(path, extra=(), meta: dict | None = None):
    """(a drive file's ``_READ`` variables and ``extra``, its metadata): ``meta`` where the caller read it."""
    meta = drive_meta(path) if meta is None else meta
    names = [*_READ, *extra]
    if "weights" in meta:  # over a set: the day's aggregates, not each condition's metrics (unless asked)
        names = [n for n in names if n not in ("feasible", "E_elec_J", "actuator_mass_kg") or n in extra]
    ds = store.open_dataset(path, variables=names)
    return ds, meta


def cell_view(ds) -> dict:
    """The stored cells of a drive file or a set cube, flat (drive slowest, then the ratio, then the
    kept spring dims or front point): the energy (J per stride; over a gait set J per day, the one
    the file counts, ``energy_names``), the actuator mass (over a set, the day's; None where a set
    cube of an earlier release stores none), feasibility (over a set, in every condition), the
    system mass (actuator + the day's battery, over a set) and the cells' shape (a flat index's
    cell: ``np.unravel_index``)."""
    many = "condition" in ds.dims
    e = ds[energy_names(ds)[0] if many else "E_elec_J"].values
    mass = "actuator_mass_day_kg" if many else "actuator_mass_kg"
    m = np.asarray(ds[mass].values, np.float64).ravel() if mass in ds.data_vars else None
    ok = ds["feasible_all" if many else "feasible"].values.astype(bool)
    out = {"many": many, "energy": np.asarray(e, np.float64).ravel(), "actuator_mass_kg": m, "feasible": ok.ravel(),
           "shape": e.shape, "per_drive": int(np.prod(e.shape[1:]))}
    if many and m is not None:
        with np.errstate(invalid="ignore"):
            out["system_mass_kg"] = m + gaitset_mod.battery_mass_kg(np.nan_to_num(out["energy"]))
    return out


#: ``stored_what`` of a drive file that stores every design (``[reduce] axes = []``)
EVERY_DESIGN = "every design swept"


def cell_words(meta: dict, dims) -> str:
    """A drive file's cell, in words: 'drive, stage ratio' and its kept spring dims by their symbols
    ('drive, stage ratio, k_s'); paper motors (an ideal gearbox each): 'motor, n'."""
    return ", ".join([*(("motor", "n") if meta.get("drives") == "paper" else ("drive", "stage ratio")),
                      *(quantities.get(a).symbol or a for a in SPRING_AXES if a in dims)])


def stored_what(meta: dict, dims) -> str:
    """What each stored cell of a drive file is, in words, from what its sweep kept (``meta["keep"]``)
    and its dims: 'each (drive, stage ratio, k_s)'s optimum of the pass', 'every point of each (drive,
    stage ratio)'s energy–mass front' or ``EVERY_DESIGN`` (paper motors: (motor, n))."""
    kept = meta.get("keep", "argmin")
    if kept == "all":
        return EVERY_DESIGN
    cell = cell_words(meta, dims)
    return (f"every point of each ({cell})'s energy–mass front" if kept == "front" else
            f"each ({cell})'s optimum of the pass")


#: A drive file's values along (drive, ratio) that answers take as per-cell ones (objectives, columns).
RATIO_VALUES = ("stage_ratio", "n")


def cell_values(ds, view: dict, name: str) -> np.ndarray:
    """A drive file's ``name`` at every stored cell, flat as ``cell_view``'s: a stored variable, the
    system mass, or the stage ratio or ``n(drive, ratio)`` repeated over the front points."""
    shape = view["shape"]
    if name == "system_mass_kg":
        return view[name]
    if name in RATIO_VALUES:
        v = np.asarray(ds.ratio.values[None, :] if name == "stage_ratio" else ds["n"].values, np.float64)
        return np.broadcast_to(v.reshape(v.shape + (1,) * (len(shape) - 2)), shape).reshape(-1)
    return np.asarray(ds[name].values, np.float64).reshape(-1)


def _drive_row(path, ds, meta, at, context) -> dict:
    """One stored cell re-evaluated in float64 (over every condition of a set), with what was stored
    and its limit and edge flags (``_drive_limits_edges``)."""
    cat, gait, options = context
    at = tuple(int(i) for i in at)
    d, s = at[0], at[1]
    shape = ds["feasible_all" if "condition" in ds.dims else "feasible"].shape
    got = store.read_cells(path, SPRING_AXES, [np.ravel_multi_index(at, shape)])
    springs = {k: float(got[k][0]) for k in SPRING_AXES}
    row = evaluate_row(cat, str(ds.motor.values[d]), str(ds.gearbox.values[d]), float(ds.ratio.values[s]),
                       springs, gait, options, stage_efficiency=meta.get("stage_efficiency", 1.0))
    names = ("E_elec_weighted_J", "actuator_mass_day_kg") if "condition" in ds.dims else ("E_elec_J",
                                                                                           "actuator_mass_kg")
    return {"drive": str(ds.drive.values[d]), **({"front_point": at[-1]} if "front" in ds.dims else {}), **row,
            "stored": {k: float(ds[k].values[at]) for k in names}, **_drive_limits_edges(ds, row, options)}


def _drive_limits_edges(ds, row: dict, options: model.ModelOptions) -> dict:
    """A drive row's flags, as ``best``'s on a grid: ``at_limit`` (the constraint ratios ≥
    ``LIMIT_RATIO``, over a set with the condition where the largest is, the gearbox's and, with
    ``thermal_limit``, the winding's included) and ``at_edge`` ('axis low|high' on the first or last
    value of the stage ratio or a spring axis swept with more than one value)."""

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
    axes = {"stage_ratio": ds.ratio.values, **store.spring_configs(ds)}
    edges = axis_edges(axes, row)
    return {"at_limit": limits, "at_edge": edges}


def drive_context(path):
    return store.drive_catalog(path), store.gait(path), store.options(store.meta(path))


def _best_cell(value, ok, tie) -> int | None:
    """The flat cell of the least ``value`` where ``ok``; among equal values the least ``tie`` (the
    lightest of several equal-mass designs is the one of lowest energy, not the first stored)."""
    v = np.where(ok & ~np.isnan(value), value, np.inf)
    if not np.isfinite(v).any():
        return None
    at = np.flatnonzero(v == v.min())
    return int(at[np.argmin(np.asarray(tie).reshape(-1)[at])])


def answer_cells(view: dict, ok=None) -> dict:
    """The flat cells of the answers a designer asks of a drive file or a set cube (``view``: its
    ``cell_view``): the lowest energy, the lightest, with ``ok`` (the feasible cells under a cap) the
    lightest under it, and over a set the least system mass (actuator + the day's battery); None
    where nothing is feasible. Without a stored mass, the lowest energy alone."""
    feas, energy, mass = view["feasible"], view["energy"], view["actuator_mass_kg"]
    if mass is None:
        return {"lowest_energy": _best_cell(energy, feas, np.arange(len(energy)))}
    cells = {"lowest_energy": _best_cell(energy, feas, mass), "lightest": _best_cell(mass, feas, energy)}
    if ok is not None:
        cells["lightest_under"] = _best_cell(mass, ok, energy)
    if view["many"]:
        cells["least_system_mass"] = _best_cell(view["system_mass_kg"], feas, energy)
    return cells


def _drive_least_overloaded(path, ds, meta, cat, gait, options) -> tuple[list, str]:
    """The CLOSEST_ROWS designs with the smallest largest limit ratio (over the conditions of a set)
    among every swept design, float64: a file of every design ranks its stored ratios; a reduced one
    re-evaluates every swept design, or an even sample of OVERLOADED_BUDGET of them."""
    configs = store.spring_configs(ds)
    D, S, C = ds.sizes["drive"], ds.sizes["ratio"], len(configs["k_s"])
    total = D * S * C
    pairs = [(str(m), gearbox_key(str(g))) for m, g in zip(ds.motor.values, ds.gearbox.values)]
    stage = np.asarray(ds.ratio.values, np.float64)
    eff = float(meta.get("stage_efficiency", 1.0))
    if meta.get("keep") == "all":  # every design's ratios are in the file: read, not evaluated again
        step, n_read = 1, total
        which = np.ascontiguousarray(np.broadcast_to(np.arange(C), (D, S, C)))
        full = store.open_dataset(path, variables=[*_LIMITS, "winding_temperature_ratio"])
        lead = lambda k: full[k].shape[:full[k].dims.index("ratio") + 1]  # noqa: E731  ([condition,] drive, ratio)
        cells = {k: np.asarray(full[k].values, np.float64).reshape(lead(k) + (C,))  # the spring dims: one config axis
                 for k in (*_LIMITS, "winding_temperature_ratio")}
    else:
        step = max(1, math.ceil(total / OVERLOADED_BUDGET))
        flat = np.arange(0, total, step)
        n_read = len(flat)
        d, s, c = np.unravel_index(flat, (D, S, C))
        group = d * S + s
        first = np.searchsorted(group, group)  # flat is sorted: each (drive, stage) group is contiguous
        j = np.arange(len(flat)) - first
        which = np.full((D, S, int(j.max()) + 1), -1, np.int64)
        which[d, s, j] = c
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
        if (row["binding_constraint"] == "rms_torque_ratio" and options.thermal_limit
                and np.isfinite(row.get("winding_temperature_ratio", math.nan))):
            row["binding_constraint"] = "winding_temperature_ratio"  # its ratio stood in for the RMS one
        row["worst_ratio"] = float(worst[at])
        rows.append({"drive": str(ds.drive.values[dd]), **row, "gearbox": str(ds.gearbox.values[dd])})  # as stored
    what = (f"every one of the {total:,} designs swept" if step == 1 else
            f"an even sample of {n_read:,} of the {total:,} designs swept (one in {step})")
    return rows, what


def _drive_words(meta: dict) -> dict:
    """A drive file's ``DriveBest.axes`` and ``mass_note``: paper motors (an ideal gearbox each) are
    motors × gear ratios n, and their actuator mass may be the springs' alone."""
    if meta.get("drives") != "paper":
        return {}
    return {"axes": ("motors", "gear ratios n"), "mass_note": meta.get("actuator_mass", "")}


def of_conditions(by: str | None) -> bool:
    """Whether ``by`` names a metric's worst condition or one condition's (``set_by``)."""
    return by is not None and quantities.per_condition(by) is not None


def drive_best(path, *, by: str | None = None, max_energy: float | None = None, top: int = 10,
               condition: str | None = None, progress=None) -> DriveBest:
    """Each drive's best stored cell by ``by`` (feasible, its energy ≤ ``max_energy`` when given: J
    per stride, or J per day for a file over a gait set), the ``top`` best drives re-evaluated in
    float64, and the answers a designer asks: the lowest-energy drive, the lightest, the lightest
    under ``max_energy``, and over a set the least system mass (actuator + the day's battery).
    ``by``: ``DRIVE_BY``, over a set also ``system_mass_kg``, '<metric>_worst' or
    '<metric>@<condition>' (``set_by``); default the energy, or the sweep's own objective where it
    is the worst condition's or one condition's.

    ``condition`` (a file over a set only): also the drive best for that condition alone and what
    it costs on the day (``best_for_condition``; ``progress`` as ``drive_sweep.sweep_drives``'s)."""
    meta = drive_meta(path)
    swept = str(meta.get("objective", "E_elec_J"))
    by = by if by is not None else swept if of_conditions(swept) else "E_elec_J"
    metric = set_by_metric(by) if of_conditions(by) else None
    ds, meta = stored_cells(path, () if metric is None else (metric,), meta)
    v = cell_view(ds)
    unit = "J per day" if v["many"] else "J per stride"
    if condition is not None and not v["many"]:
        raise InputError("condition", f"{path} was swept over one gait, not a gait set: there is no condition to "
                                      "compare the day's best with")
    if condition is not None and condition not in meta["weights"]:
        raise InputError("condition", f"{condition!r} is not a condition of {path} ({', '.join(meta['weights'])})")
    if v["many"]:
        set_by(ds, by)
    elif by not in DRIVE_BY:
        raise InputError("by", f"one of {', '.join(DRIVE_BY)}, got {by!r}")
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
        cat, gait, options = drive_context(path)
        closest, note = _drive_least_overloaded(path, ds, meta, cat, gait, options)
        return DriveBest(str(path), meta["objective"], by, max_energy, ds.sizes["drive"], ds.sizes["ratio"], 0,
                         [], {}, None, closest, note, **_drive_words(meta), kept=meta.get("keep", "argmin"),
                         stored=stored_what(meta, ds.dims))
    ok = feas & (energy <= max_energy) if max_energy is not None else feas
    if not ok.any():
        raise InputError("max_energy", f"no feasible stored design under {max_energy:g} {unit} in {path} "
                                       f"(lowest {np.nanmin(np.where(feas, energy, np.nan)):.4g})")
    K = v["per_drive"]
    ranked = set_objective(ds, by)[0].reshape(-1) if metric is not None else v["energy" if by == "E_elec_J" else by]
    vals = np.where(ok, ranked, np.inf).reshape(-1, K)
    # each drive's least value; of equal ones the lowest energy (as answer_cells), then the first stored
    arg = np.lexsort((np.broadcast_to(np.arange(K), vals.shape), energy.reshape(-1, K), vals), axis=1)[:, 0]
    per = vals[np.arange(len(vals)), arg]
    order = np.argsort(per, kind="stable")
    order = order[np.isfinite(per[order])][:top]
    ctx = drive_context(path)
    rows = [_drive_row(path, ds, meta, np.unravel_index(d * K + arg[d], v["shape"]), ctx) for d in order]
    if metric is not None:  # what the drives are ranked by: the stored float64 value of each row
        rows = [{**r, by: float(per[d])} for r, d in zip(rows, order)]
    answers = {name: _drive_row(path, ds, meta, np.unravel_index(cell, v["shape"]), ctx) if cell is not None else None
               for name, cell in answer_cells(v, ok if max_energy is not None else None).items()}
    alone = None
    if condition is not None:
        alone = best_for_condition(path, condition, ctx, progress=progress)
        day = answers["lowest_energy"]
        if alone["best"] is not None and alone["best"]["feasible"] == 1.0:
            alone["costs_on_day_J"] = alone["best"]["E_elec_weighted_J"] - day["E_elec_weighted_J"]
        if alone["best"] is not None:
            alone["against"] = {name: against_alone(r, alone["best"]) for name, r in answers.items() if r is not None}
    return DriveBest(str(path), meta["objective"], by, max_energy, ds.sizes["drive"], ds.sizes["ratio"],
                     int(feas.sum()), rows, answers, alone, **_drive_words(meta), kept=meta.get("keep", "argmin"),
                     stored=stored_what(meta, ds.dims))


def against_alone(r: dict, alone: dict) -> dict:
    """What a day's answer ``r`` spends and weighs beyond the best design for one condition alone
    (``alone``, re-evaluated over the day): the day's energy (Wh per day), the actuator's and the
    system's mass (kg); negative where the day's answer needs less."""
    return {"Wh_per_day": (r["E_elec_weighted_J"] - alone["E_elec_weighted_J"]) / gaitset_mod.J_PER_WH,
            "actuator_mass_kg": r["actuator_mass_kg"] - alone["actuator_mass_kg"],
            "system_mass_kg": r["system_mass_kg"] - alone["system_mass_kg"]}


def _alone_text(c: dict) -> str:
    """The recommendation's sentence on the best drive for one condition alone: whether it holds all
    day, what it costs on the day, or the limit it fails there."""
    name, r = c["condition"], c["best"]
    if r is None:
        return f" No drive of the file is feasible in {name} alone."
    head = f" The best drive for {name} alone, {drive_text(r)},"
    if r["feasible"] == 1.0:
        return (f"{head} holds all day and spends {c['costs_on_day_J'] / gaitset_mod.J_PER_WH:+.3g} Wh per day "
                "against the lowest-energy drive for the day.")
    ratio = r["conditions"][r["binding_condition"]][r["binding_constraint"]]
    return (f"{head} fails the day: its {r['binding_constraint']} is {ratio:.3g}x its limit in "
            f"{r['binding_condition']}; designing for {name} alone is not enough.")


def best_for_condition(path, condition: str, context=None, *, progress=None) -> dict:
    """The drive best for one condition of a day's drive file alone, and what it costs on the day.

    A day's file reduced over the springs keeps each (drive, stage ratio)'s designs for the day, not
    for one condition; so the file's drives, stage ratios, springs, model and stage efficiency are
    swept again over that condition's stride alone (``drive_sweep.sweep_drives``, the argmin of its
    E_elec per stride, no cap: the file's cap is per day). A file of every design (``[reduce] axes
    = []``) holds each condition's metrics of each design: the least stored E_elec of the designs
    feasible in the condition is read instead (``stored`` True). The winner is re-evaluated in float64 over the
    day (``evaluate_row`` over the set: feasible all day or not, the binding condition, Wh/day).
    Returns ``condition``, ``drives`` swept, ``seconds``, ``best`` (that row, with ``E_elec_J``
    and ``feasible`` in the condition alone under ``alone``; None where no drive is feasible in it);
    ``drive_best`` adds ``costs_on_day_J`` where that design is feasible all day (its J/day beyond
    the day's lowest-energy design) and ``against``: for each of its answers, what it spends and
    weighs beyond this design over the day (``against_alone``).
    """
    cat, gait_set, options = context or drive_context(path)
    meta = store.meta(path)
    t0 = time.perf_counter()
    stored = meta.get("keep") == "all"  # every design of every condition is in the file: read, not swept
    ds = store.open_dataset(path, variables=["E_elec_J", "feasible"] if stored else [])
    configs = store.spring_configs(ds)
    pairs = tuple((str(m), gearbox_key(str(g))) for m, g in zip(ds.motor.values, ds.gearbox.values))
    stage, eff = ds.ratio.values, meta.get("stage_efficiency", 1.0)
    one = gait_set.conditions[list(gait_set.names).index(condition)].gait
    if stored:
        c = [str(x) for x in ds.condition.values].index(condition)
        e = np.where(ds["feasible"].values[c].astype(bool), ds["E_elec_J"].values[c].astype(np.float64), np.inf)
        e = np.where(np.isnan(e), np.inf, e).reshape(len(pairs), len(stage), -1)  # (drive, ratio, config)
        at = np.argmin(e.reshape(len(pairs), -1), axis=1)  # each drive's least, the first of equal ones
        s_best, c_best = np.unravel_index(at, e.shape[1:])
        v_best, seconds = e.reshape(len(pairs), -1)[np.arange(len(pairs)), at], time.perf_counter() - t0
    else:
        res = drive_sweep.sweep_drives(cat, pairs, stage, configs, one, options, objective="E_elec_J",
                                       stage_efficiency=eff, progress=progress)
        (s_best, c_best, v_best), seconds = res.per_drive(), res.seconds
    out = {"condition": condition, "drives": len(pairs), "seconds": seconds, "best": None, "stored": stored}
    if not np.isfinite(v_best).any():
        return out
    d = int(np.argmin(v_best))
    (mk, gk), r_s = pairs[d], float(stage[s_best[d]])
    springs = {k: float(configs[k][c_best[d]]) for k in SPRING_AXES}
    row = evaluate_row(cat, mk, gk, r_s, springs, gait_set, options, stage_efficiency=eff)
    alone = evaluate_row(cat, mk, gk, r_s, springs, one, options, stage_efficiency=eff)
    out["best"] = {"drive": f"{mk}+{gk}", **row, "alone": {"E_elec_J": alone["E_elec_J"],
                                                           "feasible": alone["feasible"]}}
    return out


def gearbox_key(key: str):
    """A stored gearbox key as the catalog's: a catalog drive without a gearbox is stored as "None",
    a paper motor's ideal gearbox as ""."""
    return None if key in ("", "None") else key

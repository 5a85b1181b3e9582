"""Which design to build: the best feasible designs of a cube per motor, re-scored in float64.

The designs listed are *distinct*: ranked by the exact (float64) objective, a candidate is
dropped when it lies within one grid step, on every grid axis, of a better feasible candidate of
the same motor (kept or not). So each listed design is a local optimum of the grid: better than
every feasible neighbour, and the next row is another optimum, not the same design one step of
resolution away (or a slope leading to it).
Each row carries flags: ``at_limit`` (the constraint ratios ≥ ``LIMIT_RATIO``: the design sits
on that motor limit) and ``at_edge`` (the grid axes on which it is the first or last value: the
optimum may lie beyond the grid). ``recommend`` turns one or more results into one paragraph.
"""

from __future__ import annotations

import dataclasses
import os

import numpy as np

from ankle_jax.store import cube
from ankle_jax.physics import model
from ankle_jax import quantities
from ankle_jax._precision import in_float64
from ankle_jax.errors import check_count

#: A constraint ratio at least this is flagged as "at the limit" (within 0.5 % of it).
LIMIT_RATIO = 0.995
#: At most this many float32 candidates per motor are re-scored to find the distinct designs.
MAX_CANDIDATES = 2048


@dataclasses.dataclass(frozen=True)
class BestDesigns:
    """Best designs of one cube. Rows are dicts: flat_index, motor, the design axes, every metric,
    and the flags ``at_limit`` (constraint names) and ``at_edge`` ('axis low' / 'axis high')."""

    path: str
    topology: str
    objective: str  # the cube's battery energy: E_elec_J or E_elec_noregen_J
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

    def as_dict(self) -> dict:
        d = dataclasses.asdict(self)
        for k in ("progress", "closest"):  # only where they say something (an unfinished cube, nothing feasible)
            if not d[k]:
                del d[k]
        return d

    def none_found(self) -> str:
        """What a motor without a feasible design shows: final, or 'none yet' while the sweep runs."""
        return f"none yet ({self.progress})" if self.progress else "no feasible design"


def top_candidates(c: cube.Cube, objective: str, per_motor: int, *, block_cells: int = 1 << 22
                   ) -> dict[int, np.ndarray]:
    """Flat indices of the ``per_motor`` best feasible cells (float32 objective) for each motor index.

    Reads only the objective and the feasible flags, work chunk by work chunk, and merges every
    ~``block_cells`` cells (the blocks of ``Cube.iter_blocks``) into each motor's best so far; a
    motor's candidates of a block are its cells in chunk order, C order within a chunk (so the
    selection, ties included, is that of one pass of ``np.argpartition`` over those scores).
    """
    shape = c.shape
    block = int(np.prod(shape[1:]))
    strides = np.cumprod((1,) + shape[:0:-1])[::-1]  # of the axes after the motor, in cells
    rel: dict[tuple, np.ndarray] = {}  # slab shape -> flat offsets of its cells within one motor
    best: dict[int, tuple[np.ndarray, np.ndarray]] = {}
    parts: dict[int, tuple[list, list]] = {}
    count = 0

    def merge():
        for m, (ss, ii) in parts.items():
            s, i = np.concatenate(ss), np.concatenate(ii)
            if m in best:
                s, i = np.concatenate([best[m][0], s]), np.concatenate([best[m][1], i])
            k = min(per_motor, s.size)
            part = np.argpartition(s, k - 1)[:k]
            keep = part[np.isfinite(s[part])]
            best[m] = (s[keep], i[keep])
        parts.clear()

    for cid in np.flatnonzero(c.done):
        sl = c._chunk_storage_slices(cid)
        obj, feas = c._read(objective, sl), c._read("feasible", sl)
        score = np.where(feas.astype(bool), obj, np.inf)
        score = np.where(np.isnan(score), np.inf, score)
        sub = score.shape[1:]
        if sub not in rel:
            rel[sub] = np.ravel_multi_index(np.indices(sub).reshape(len(sub), -1), shape[1:]).astype(np.int64)
        start = int(np.dot([s.start for s in sl[1:]], strides[1:] if len(shape) > 1 else []))
        for j, m in enumerate(range(sl[0].start, sl[0].stop)):
            ss, ii = parts.setdefault(m, ([], []))
            ss.append(score[j].reshape(-1))
            ii.append(rel[sub] + (m * block + start))
        count += score.size
        if count >= block_cells:
            merge()
            count = 0
    merge()
    return {m: i for m, (s, i) in best.items()}


def rescore(c: cube.Cube, flat: np.ndarray, gait, catalog, options):
    """Full metrics of cube cells in float64 with model.evaluate."""
    d = c.designs(flat)
    out = []
    for name in np.unique(d["motor"]):
        sel = np.flatnonzero(d["motor"] == name)
        design = model.Design.from_axes({a: d[a][sel] for a in model.PARAM_OF})
        m = model.evaluate_many(design, catalog[str(name)], gait, options, chunk=max(8, 1 << int(np.ceil(np.log2(len(sel))))))
        cols = {k: np.asarray(getattr(m, k)) for k in cube.METRICS}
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
    """'limit: a, b' and 'edge: c low' of a row's ``at_limit`` and ``at_edge`` (what it has of them): the
    flags of ``best``'s lines and tables on every kind."""
    return ([f"limit: {', '.join(row['at_limit'])}"] if row.get("at_limit") else []) + \
        ([f"edge: {', '.join(row['at_edge'])}"] if row.get("at_edge") else [])


def flag_text(row: dict) -> str:
    """'at the RMS (continuous) torque limit (0.998); at the grid's high end of k_s', or ''."""
    out = []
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

    def where(res, m, r):
        return f"{TOPOLOGY_NAMES.get(res.topology, res.topology)} with {m} ({design_text(r)})"

    best = min(cands, key=lambda x: x[2][obj])
    power = {m: p for res in results for m, p in res.motor_power_W.items()}
    smallest_m = min({m for _, m, _ in cands}, key=lambda m: (power.get(m, np.inf), m))
    small = min((x for x in cands if x[1] == smallest_m), key=lambda x: x[2][obj])
    text = [f"Lowest {obj} overall: {where(*best)}, {best[2][obj]:.4g} {unit} per stride."]
    if small is best or small[2] is best[2]:
        text.append(f"It also uses the smallest motor with a feasible design ({smallest_m}).")
    else:
        d = small[2][obj] - best[2][obj]
        text.append(f"The smallest motor with a feasible design, {smallest_m}, needs {small[2][obj]:.4g} {unit} "
                    f"at best, as {where(*small)}: {d:+.3g} {unit} ({100 * d / best[2][obj]:+.1f} %) against the "
                    f"lowest.")
    said = None
    for label, (res, m, r) in (("The lowest-energy design", best), (f"The best {smallest_m} design", small)):
        f = flag_text(r)
        if not f or (label != "The lowest-energy design" and r is best[2]):
            continue
        if f == said:
            text.append(f"So is {label[0].lower()}{label[1:]}.")
        else:
            text.append(f"{label} is {f}" + ("; refine it (ankle-jax refine) or widen the grid" if r.get("at_edge")
                                             else "") + ".")
        said = f
    if len(objs) > 1:
        text.append(f"(The cubes have different objectives, {', '.join(sorted(objs))}: compared on {obj}.)")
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


@in_float64
def best_designs(path: str | os.PathLike, top: int = 5) -> BestDesigns:
    """The ``top`` best feasible designs of each motor of a cube, re-scored in float64.

    Candidates are the best cells by the stored (float32) objective; each is re-evaluated with
    ``model.evaluate_many`` on the cube's gait, motors and model, ranked by the exact objective
    and thinned to distinct designs (see the module). Rows carry the ``at_limit`` and
    ``at_edge`` flags; ``recommendation`` is ``recommend([result])``. Also returns the cube's
    refined designs, if any.
    """
    check_count("top", top)
    with cube.open(path) as c:
        objective = c.meta.get("objective", "E_elec_J")
        gait, catalog, options = c.gait(), c.catalog(), c.options()
        near = 3 ** sum(1 for a in c.grid if a != "motor" and len(c.grid[a]) > 1)  # a cell and its neighbours
        cand = top_candidates(c, objective, min(max(4 * top, top + 8) * near, max(MAX_CANDIDATES, 4 * top)))
        motors, examined = {}, {}
        for m_idx, name in enumerate(c.axes["motor"]):
            rows = rescore(c, cand[m_idx], gait, catalog, options) if m_idx in cand and cand[m_idx].size else []
            rows = sorted((r for r in rows if r["feasible"]), key=lambda r: r[objective])
            examined[str(name)] = len(rows)
            rows = distinct(rows, _grid_index(c, rows), top)
            motors[str(name)] = [{**r, **_flags(c, r)} for r in rows]
        smallest = next((m for m in catalog.names if motors.get(m)), None)
        closest = []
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
                          closest=closest)
        return dataclasses.replace(res, recommendation=recommend([res]))

"""Which design to build: the best feasible designs of a cube per motor, re-scored in float64."""

from __future__ import annotations

import dataclasses
import os

import numpy as np

from ankle_jax import cube, model
from ankle_jax._precision import in_float64
from ankle_jax.errors import InputError


@dataclasses.dataclass(frozen=True)
class BestDesigns:
    """Best designs of one cube. Rows are dicts: flat_index, motor, the design axes, every metric."""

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

    def as_dict(self) -> dict:
        d = dataclasses.asdict(self)
        if not self.progress:
            del d["progress"]
        return d

    def none_found(self) -> str:
        """What a motor without a feasible design shows: final, or 'none yet' while the sweep runs."""
        return f"none yet ({self.progress})" if self.progress else "no feasible design"


def top_candidates(c: cube.Cube, objective: str, per_motor: int) -> dict[int, np.ndarray]:
    """Flat indices of the ``per_motor`` best feasible cells (float32 objective) for each motor index."""
    block = int(np.prod(c.shape[1:]))
    best: dict[int, tuple[np.ndarray, np.ndarray]] = {}
    for idx, vals in c.iter_blocks([objective, "feasible"]):
        score = np.where(vals["feasible"].astype(bool), vals[objective], np.inf)
        score = np.where(np.isnan(score), np.inf, score)
        motor = idx // block
        for m in np.unique(motor):
            sel = motor == m
            s, i = score[sel], idx[sel]
            if m in best:
                s, i = np.concatenate([best[m][0], s]), np.concatenate([best[m][1], i])
            k = min(per_motor, s.size)
            part = np.argpartition(s, k - 1)[:k]
            keep = part[np.isfinite(s[part])]
            best[int(m)] = (s[keep], i[keep])
    return {m: i for m, (s, i) in best.items()}


def rescore(c: cube.Cube, flat: np.ndarray, gait, catalog, options):
    """Full metrics of cube cells in float64 with model.evaluate."""
    d = c.designs(flat)
    out = []
    for name in np.unique(d["motor"]):
        sel = np.flatnonzero(d["motor"] == name)
        design = model.Design.from_axes({a: d[a][sel] for a in model.PARAM_OF})
        m = model.evaluate_many(design, catalog[str(name)], gait, options, chunk=max(8, 1 << int(np.ceil(np.log2(len(sel))))))
        for j, i in enumerate(sel):
            row = {"flat_index": int(flat[i]), "motor": str(name), "n": float(d["n"][i]), "k_s": float(d["k_s"][i]),
                   "k_p": float(d["k_p"][i]), "theta_eq_deg": float(d["theta_eq_deg"][i])}
            for k in cube.METRICS:
                v = np.asarray(getattr(m, k))[j]
                row[k] = bool(v) if k == "feasible" else float(v)
            out.append(row)
    return out


@in_float64
def best_designs(path: str | os.PathLike, top: int = 5) -> BestDesigns:
    """The ``top`` best feasible designs of each motor of a cube, re-scored in float64.

    Candidates are the best cells by the stored (float32) objective; each is re-evaluated with
    ``model.evaluate_many`` on the cube's gait, motors and model, and ranked by the exact
    objective. Also returns the cube's refined designs, if any.
    """
    if isinstance(top, bool) or not isinstance(top, int) or top < 1:
        raise InputError("top", f"must be an integer >= 1, got {top!r}")
    with cube.open(path) as c:
        objective = c.meta.get("objective", "E_elec_J")
        gait, catalog, options = c.gait(), c.catalog(), c.options()
        cand = top_candidates(c, objective, max(4 * top, top + 8))
        motors = {}
        for m_idx, name in enumerate(c.axes["motor"]):
            rows = rescore(c, cand[m_idx], gait, catalog, options) if m_idx in cand and cand[m_idx].size else []
            rows = sorted((r for r in rows if r["feasible"]), key=lambda r: r[objective])[:top]
            motors[str(name)] = rows
        smallest = next((m for m in catalog.names if motors.get(m)), None)
        refined = cube.read_group(path, "refined")
        ref_rows = []
        if refined is not None:
            arrays, attrs = refined
            count = len(next(iter(arrays.values()))) if arrays else 0
            for i in range(count):
                ref_rows.append({k: (v[i].item() if np.ndim(v[i]) == 0 else None) for k, v in arrays.items()
                                 if np.ndim(v) == 1})
        return BestDesigns(path=str(path), topology=c.topology, objective=objective, regen=c.regen,
                           complete=c.complete, cells=int(np.prod(c.shape)), reduced_over=list(c.reduced_over),
                           motors=motors, smallest_feasible_motor=smallest, refined=ref_rows,
                           refined_attrs=refined[1] if refined is not None else None,
                           progress="" if c.complete else c.progress)

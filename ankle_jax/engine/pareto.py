"""Exact Pareto fronts over design cubes, streamed in blocks with bounded memory.

A design is on the front when no other feasible design *strictly dominates* it: at least as
good in every objective and better in one (each objective minimized or maximized). The front
of a union is the front of the union of the per-block fronts (strict dominance is a strict
partial order, so a dominated point is always dominated by a front point), which is what
``front_of_blocks`` exploits: it keeps only the running front, never the cube.

Ties and duplicates (documented rule): designs with identical objective vectors do not dominate
each other. ``duplicates="first"`` (the default) keeps one representative per distinct
objective vector, the one with the lowest flat index; ``duplicates="all"`` keeps every copy.
Rows with a NaN objective are not designs (they are dropped); ±inf compares as usual.

Objectives (``OBJECTIVES``, from ``quantities``) are stored metrics, cube axes (gear ratio,
stiffnesses as "spring size") and derived quantities (peak motor speed). Fronts of a cube are
``ankle_jax.pareto_front`` (workflows); this module works on arrays.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from numpy.typing import ArrayLike

from ankle_jax import quantities
from ankle_jax._precision import in_float64
from ankle_jax.errors import InputError

#: Objectives a front can use (stored metrics, derived quantities, design axes): ``quantities``.
#: Masses a plain cube's front can use, formed when it is read (``workflows.cell_mass``), not stored.
MASSES = ("spring_mass_kg", "actuator_mass_kg")
OBJECTIVES = (*quantities.OBJECTIVES, *MASSES)
SENSES = ("min", "max")
DUPLICATES = ("first", "all")


def parse_objectives(spec: str | Iterable[str]) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """'E_elec_J,k_s:max' -> (names, senses); unknown names or senses raise a one-line InputError.

    Senses default to the quantity's (``quantities.Quantity.sense``).
    """
    items = [s.strip() for s in (spec.split(",") if isinstance(spec, str) else spec) if s.strip()]
    names, senses = [], []
    for i, item in enumerate(items):
        field = f"objectives[{i}]"
        name, _, sense = item.partition(":")
        if name not in OBJECTIVES:
            raise InputError(field, f"unknown objective {name!r} (choose from {', '.join(OBJECTIVES)})")
        sense = sense or quantities.get(name).sense
        if sense not in SENSES:
            raise InputError(field, f"sense of {name} must be 'min' or 'max', got {sense!r}")
        if name in names:
            raise InputError(field, f"{name} given twice")
        names.append(name)
        senses.append(sense)
    if not 2 <= len(names) <= 4:
        raise InputError("objectives", f"give 2 to 4 objectives, got {len(names)}")
    return tuple(names), tuple(senses)


def _as_min(values, senses) -> np.ndarray:
    """Objective matrix (N, k) in minimization form (max objectives negated), float64."""
    g = np.array(values, dtype=np.float64, copy=True)
    if g.ndim != 2 or g.shape[1] != len(senses):
        raise InputError("objectives", f"expected an (N, {len(senses)}) array, got shape {g.shape}")
    for j, s in enumerate(senses):
        if s not in SENSES:
            raise InputError("senses", f"must be 'min' or 'max', got {s!r}")
        if s == "max":
            g[:, j] = -g[:, j]
    return g


@jax.jit
def _dominated_kernel(a, b):
    """(A,) mask: row of ``a`` strictly dominated by a row of ``b``; fused by XLA, no (A, B, k) temporary."""
    le = lt = None
    for j in range(a.shape[1]):
        x, y = b[None, :, j] <= a[:, None, j], b[None, :, j] < a[:, None, j]
        le = x if le is None else le & x
        lt = y if lt is None else lt | y
    return jnp.any(le & lt, axis=1)


_ROWS, _COLS = 1024, 16384  # kernel tile; b is padded to a power of two (few compilations)


def _sum_key(g: np.ndarray, nan_as: float) -> np.ndarray:
    """Row sums: a strict dominator's (rounded) sum is never larger (fl. addition is monotone)."""
    with np.errstate(invalid="ignore"):
        key = np.sum(g, axis=1)
    return np.where(np.isnan(key), nan_as, key)  # +inf−inf mixes: compare against everything


@in_float64
def dominated_by(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Mask over rows of ``a``: strictly dominated by some row of ``b`` (both minimization form, float64).

    Rows are visited in order of their sum, and each tile of ``a`` is compared only with the
    rows of ``b`` whose sum is not larger than the tile's largest (the only possible
    dominators). Padding rows of ``b`` are +inf, which never strictly dominate anything.
    """
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    out = np.zeros(len(a), dtype=bool)
    if len(a) == 0 or len(b) == 0:
        return out
    k = a.shape[1]
    ka = _sum_key(a, np.inf)
    oa = np.argsort(ka, kind="stable")
    a, ka = a[oa], ka[oa]
    kb = _sum_key(b, -np.inf)
    ob = np.argsort(kb, kind="stable")
    b, kb = b[ob], kb[ob]
    rows = min(_ROWS, max(128, 1 << (len(a) - 1).bit_length()))
    res = np.zeros(len(a), dtype=bool)
    for s in range(0, len(a), rows):
        part = a[s:s + rows]
        ap = np.zeros((rows, k))
        ap[:len(part)] = part
        aj = jnp.asarray(ap)
        limit = int(np.searchsorted(kb, ka[s:s + rows].max(), side="right"))
        for c in range(0, limit, _COLS):
            bc = b[c:min(c + _COLS, limit)]
            cols = max(128, 1 << (len(bc) - 1).bit_length())
            bp = np.full((cols, k), np.inf)
            bp[:len(bc)] = bc
            res[s:s + rows] |= np.asarray(_dominated_kernel(aj, jnp.asarray(bp)))[:len(part)]
    out[oa] = res
    return out


def _order(g: np.ndarray) -> np.ndarray:
    """Order by (sum, f0, f1, ...): any strict dominator comes strictly earlier (fl. sums are monotone)."""
    with np.errstate(invalid="ignore"):
        total = np.sum(g, axis=1)
    total = np.where(np.isnan(total), 0.0, total)  # +inf−inf mixes: the lexicographic keys still order them
    return np.lexsort(tuple(g[:, j] for j in reversed(range(g.shape[1]))) + (total,))


def _front_mask_2d(g: np.ndarray) -> np.ndarray:
    """Exact non-dominated mask for two objectives by one lexicographic sort, O(N log N).

    Sorted by (f0, f1), a row is strictly dominated iff some row before its group of duplicates
    has f1 ≤ its f1.
    """
    order = np.lexsort((g[:, 1], g[:, 0]))
    gs = g[order]
    new = np.ones(len(gs), dtype=bool)
    new[1:] = np.any(gs[1:] != gs[:-1], axis=1)
    start = np.maximum.accumulate(np.where(new, np.arange(len(gs)), 0))
    prev_min = np.concatenate([[np.inf], np.minimum.accumulate(gs[:, 1])])[start]
    mask = np.zeros(len(g), dtype=bool)
    mask[order] = ~(prev_min <= gs[:, 1])
    return mask


def _front_mask(g: np.ndarray, *, block: int = _ROWS) -> np.ndarray:
    """Exact non-dominated mask of ``g`` (minimization form, no NaN), in blocks along the dominance order."""
    if g.shape[1] == 2:
        return _front_mask_2d(g)
    order = _order(g)
    gs = g[order]
    keep = np.zeros(len(g), dtype=bool)
    front = np.empty((0, g.shape[1]))
    for s in range(0, len(gs), block):
        part = gs[s:s + block]
        ok = ~dominated_by(part, front)  # earlier blocks: only their front matters (transitivity)
        ok[ok] = ~dominated_by(part[ok], part[ok])  # later rows of a block cannot dominate earlier ones, harmless
        keep[s:s + block] = ok
        front = np.concatenate([front, part[ok]])
    mask = np.zeros(len(g), dtype=bool)
    mask[order[keep]] = True
    return mask


def _first_of_duplicates(index: np.ndarray, g: np.ndarray) -> np.ndarray:
    """Mask keeping, per distinct row of ``g``, the row with the lowest ``index``."""
    if len(g) == 0:
        return np.zeros(0, dtype=bool)
    order = np.lexsort((index,) + tuple(g[:, j] for j in reversed(range(g.shape[1]))))
    gs = g[order]
    new = np.ones(len(g), dtype=bool)
    new[1:] = np.any(gs[1:] != gs[:-1], axis=1)
    mask = np.zeros(len(g), dtype=bool)
    mask[order[new]] = True
    return mask


@in_float64
def nondominated(values: ArrayLike, senses: Sequence[str] | None = None, *, duplicates: str = "first",
                 index: ArrayLike | None = None) -> np.ndarray:
    """Boolean mask of the exact Pareto front of ``values`` (N, k); senses default to all 'min'.

    NaN rows are never on the front. ``duplicates`` as in the module docstring (``index``
    gives the tie-break order for 'first'; default the row number).
    """
    values = np.asarray(values)
    senses = tuple(senses) if senses is not None else ("min",) * values.shape[-1]
    if duplicates not in DUPLICATES:
        raise InputError("duplicates", f"must be 'first' or 'all', got {duplicates!r}")
    g = _as_min(values, senses)
    rows = np.flatnonzero(~np.any(np.isnan(g), axis=1))
    g = g[rows]
    m = _front_mask(g)
    if duplicates == "first":
        idx = np.arange(len(values)) if index is None else np.asarray(index)
        sub = np.flatnonzero(m)
        m[sub] = _first_of_duplicates(idx[rows][sub], g[sub])
    mask = np.zeros(len(values), dtype=bool)
    mask[rows[m]] = True
    return mask


class Front(NamedTuple):
    """A Pareto front: flat indices (int64, ascending) and objective values (m, k) in user units."""

    index: np.ndarray
    values: np.ndarray


#: grid resolution of the prefilter per number of objectives (≤ ~1e6 cells)
_BINS = {2: 1024, 3: 160, 4: 40}


def _grid_filter(g: np.ndarray, others: np.ndarray, *, passes: int = 3) -> np.ndarray:
    """Indices of rows of ``g`` that survive a cheap, exact grid test against ``g`` ∪ ``others``.

    Each objective is cut into bins over the block's range (clipped, so the binning is
    monotone); a row whose bin is strictly above an occupied bin in every objective is
    strictly dominated by a real point there, so dropping it is exact. Occupancy of "some
    bin strictly below in every coordinate" is a prefix-OR along each axis, shifted by one.
    Repeated on the survivors' (narrower) range.
    """
    k = g.shape[1]
    bins = _BINS.get(k, max(2, int(1e6 ** (1.0 / k))))
    alive = np.arange(len(g))
    for _ in range(passes):
        x = g[alive]
        finite = np.where(np.isfinite(x), x, np.nan)
        if len(x) < 4096 or np.all(np.isnan(finite)):
            break
        with np.errstate(all="ignore"):
            lo, hi = np.nanmin(finite, axis=0), np.nanmax(finite, axis=0)
        lo, hi = np.nan_to_num(lo), np.nan_to_num(hi)
        width = np.where(hi > lo, (hi - lo) / bins, 1.0)

        def cell(y):
            idx = np.zeros(len(y), dtype=np.int64)
            for j in range(k):
                with np.errstate(invalid="ignore"):
                    b = np.clip((y[:, j] - lo[j]) / width[j], 0, bins - 1)  # truncation = floor for b >= 0
                idx = idx * bins + b.astype(np.int64)
            return idx

        occ = np.zeros(bins ** k, dtype=bool)
        occ[cell(x)] = True
        if len(others):
            occ[cell(others)] = True
        cum = occ.reshape((bins,) * k)
        for ax in range(k):
            cum = np.maximum.accumulate(cum, axis=ax)
        dom = np.zeros_like(cum)
        dom[(slice(1, None),) * k] = cum[(slice(None, -1),) * k]
        alive = alive[~dom.ravel()[cell(x)]]
    return alive


@in_float64
def front_of_blocks(blocks: Iterable[tuple[np.ndarray, np.ndarray]], senses: Sequence[str], *,
                    duplicates: str = "first") -> Front:
    """Exact front over a stream of (flat_index (b,), values (b, k)) blocks; memory ~ one block + the front."""
    senses = tuple(senses)
    if duplicates not in DUPLICATES:
        raise InputError("duplicates", f"must be 'first' or 'all', got {duplicates!r}")
    k = len(senses)
    f_idx = np.empty(0, dtype=np.int64)
    f_g = np.empty((0, k))
    for index, values in blocks:
        index = np.asarray(index, dtype=np.int64)
        g = _as_min(values, senses)
        ok = ~np.any(np.isnan(g), axis=1)
        index, g = index[ok], g[ok]
        if len(g) == 0:
            continue
        alive = _grid_filter(g, f_g)
        index, g = index[alive], g[alive]
        if k == 2:  # one sort of the union is cheapest
            f_idx, f_g = np.concatenate([f_idx, index]), np.concatenate([f_g, g])
            m = _front_mask(f_g)
            f_idx, f_g = f_idx[m], f_g[m]
        else:  # the old front is already mutually non-dominated: test only across
            ok = ~dominated_by(g, f_g)
            index, g = index[ok], g[ok]
            m = _front_mask(g)
            index, g = index[m], g[m]
            old = ~dominated_by(f_g, g)
            f_idx, f_g = np.concatenate([f_idx[old], index]), np.concatenate([f_g[old], g])
        if duplicates == "first":
            keep = _first_of_duplicates(f_idx, f_g)
            f_idx, f_g = f_idx[keep], f_g[keep]
    order = np.argsort(f_idx, kind="stable")
    f_idx, f_g = f_idx[order], f_g[order]
    values = f_g.copy()
    for j, s in enumerate(senses):
        if s == "max":
            values[:, j] = -values[:, j]
    return Front(f_idx, values)


@in_float64
def front(values: ArrayLike, senses: Sequence[str] | None = None, *, index: ArrayLike | None = None,
          duplicates: str = "first", block: int = 1 << 20) -> Front:
    """``front_of_blocks`` over an in-memory array, cut into blocks of ``block`` rows."""
    values = np.asarray(values, dtype=np.float64)
    senses = tuple(senses) if senses is not None else ("min",) * values.shape[1]
    index = np.arange(len(values), dtype=np.int64) if index is None else np.asarray(index, dtype=np.int64)
    blocks = ((index[s:s + block], values[s:s + block]) for s in range(0, len(values), block))
    return front_of_blocks(blocks, senses, duplicates=duplicates)

"""The exact argmin of a reduced sweep without the constraint peaks of every cell.

A reduced E_elec sweep keeps, per group of cells (the kept axes), the design of least E_elec
among the feasible ones. E_elec, the speed and the RMS-torque ratio are closed forms; only the
peak current and voltage (eqs. 10, 11) need the samples, O(N·G) per configuration by the scan.
Here they are computed only where they can change the answer:

1. **Active rows.** Only the (motor, configuration) rows with a cell inside the closed-form
   limits can hold a feasible design; their signal rows are computed (gathered up to
   ACTIVE_SHARE of the chunk's rows, else every row) and kept for what follows.
2. **Bounds.** For a row, E(x) = max_t |a_t·x + b_t| is convex in x = n² (the upper envelope
   of the lines ±(a_t, b_t)). At K probe gear ratios (the first and last among them) E is exact
   (the scan's expression, one reduction over the samples each); between two probes the chord
   bounds E from above and the neighbouring chords' extensions from below (convexity), each
   widened by the rounding of the float expressions (8 ulps of x·max|a| + max|b|, scaled for
   extrapolation). A cell is *surely feasible* if the upper bounds pass every limit with 1e-6
   to spare, *surely infeasible* if a lower bound or a closed-form limit fails, else *unknown*.
3. **Candidates.** Per group, the unknown cells that could still come before the best surely
   feasible one (all unknown cells where none is) are checked exactly
   (``_kernels.cell_constraint_peaks``: the scan's expressions): the first 2,048 of the chunk,
   then 16,384 where that did not settle every group.
4. **Verification.** The answer is the least (E_elec, index) among the surely feasible and the
   checked feasible cells; it stands only if no unchecked unknown cell comes before it (and none
   is left where nothing is feasible). Groups it cannot certify — or an objective that is not
   finite — send the whole chunk to the full computation (every cell's peaks, the plain argmin),
   so the result never depends on the bounds: it is ``_plan._reduce``'s, cell for cell.

Fixed shapes throughout (``lax.cond`` picks the level); it runs inside jit and never raises.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from ankle_jax.engine.grid._envelope import _probe_index
from ankle_jax.engine.grid._kernels import _peaks_blocked, cell_constraint_peaks, peak_ratios

PROBES = 6  # probe gear ratios per row for the bounds
LEVELS = (2048, 16384)  # unknown cells checked exactly per chunk, level by level, before the full computation
PRUNE = True  # False: every cell's peaks (the full computation), for comparison and benchmarks
MARGIN = 1e-6  # relative room of the bounds' decisions against the limit 1
ACTIVE_SHARE = 0.35  # bounds for the active rows gathered up to this share of a chunk's rows
CELL_BLOCK = 2048  # cells per exact check block (bounded memory: CELL_BLOCK × N × 4 floats)


def flatten(x, reduce_dims: tuple[int, ...]):
    """(M, G, ts, tp, tq) -> (kept dims..., R): the reduced dims last, merged."""
    keep = [d for d in range(x.ndim) if d not in reduce_dims]
    x = jnp.transpose(x, keep + list(reduce_dims))
    return x.reshape(x.shape[: len(keep)] + (-1,))


def argmin_feasible(obj, feas):
    """Index of the least ``obj`` among feasible cells along the last axis, first on ties; where
    none is feasible, of the least ``obj`` overall (NaN counts as +inf). Returns (index, any feasible)."""
    any_feas = jnp.any(feas, axis=-1, keepdims=True)
    score = jnp.where(feas | ~any_feas, obj, jnp.inf)
    score = jnp.where(jnp.isnan(score), jnp.inf, score)
    return jnp.argmin(score, axis=-1), any_feas[..., 0]


def _sort_order(n):
    """The ascending order of n (G,): None when it is already sorted (known at trace time)."""
    try:
        x = np.asarray(n)
    except jax.errors.TracerArrayConversionError:
        return jnp.argsort(n * n)
    return None if np.all(np.diff(x * x) >= 0) else np.argsort(x * x, kind="stable")


def _probes(n, probes: int):
    """The sort order of n², the sorted x = n², the probe indices into it and the probes z (K,)."""
    order = _sort_order(n)
    xs = n * n if order is None else (n * n)[order]
    pidx = _probe_index(n.shape[0], max(2, probes))  # the first and the last query at least
    return order, xs, pidx, xs[pidx]


def probe_values(a, b, z):
    """What ``chord_bounds`` needs of rows a, b (B, N): max_t |a·z_k + b| at the probes z (K,) (the
    scan's expression), max|a|, max|b| (B, 1) each, and whether every input is finite (B, 1)."""
    v = jnp.stack([jnp.max(jnp.abs(a * z[k] + b), axis=1) for k in range(z.shape[0])], axis=1)  # (B, K)
    amax, bmax = jnp.max(jnp.abs(a), axis=1, keepdims=True), jnp.max(jnp.abs(b), axis=1, keepdims=True)
    finite = jnp.isfinite(jnp.sum(a, axis=1, keepdims=True) + jnp.sum(b, axis=1, keepdims=True))  # sums carry NaN
    return v, amax, bmax, finite


def peak_bounds(a, b, n, *, probes: int = PROBES):
    """Lower and upper bounds (B, G) on the scan's max_t |a[:, t]·n² + b[:, t]| at every n (G,).

    E(x) = max_t |a_t·x + b_t| is convex in x = n². It is evaluated at K probes z_0 < … < z_K-1
    (the first and the last query among them; reductions over the samples, the fast axis). On
    [z_k, z_k+1] the chord is above E, and the neighbouring chords' extensions are below it
    (convexity: the slope of E grows), so are 0 and the probe values themselves. Each bound is
    widened by the rounding of the float expressions (the scan's |a·x + b| is within 2 ulps of
    x·max|a| + max|b| of the exact envelope, and that grows with x; extrapolation scales it by the
    distance ratio).
    """
    at = _probes(n, probes)
    return chord_bounds(*probe_values(a, b, at[3]), at)


def chord_bounds(v, amax, bmax, finite, at):
    """``peak_bounds`` from the rows' ``probe_values`` and the probes ``at`` (``_probes``)."""
    order, xs, pidx, z = at
    B, K = v.shape
    G = xs.shape[0]
    eps = jnp.finfo(v.dtype).eps
    slack = lambda k: 8.0 * eps * (z[k] * amax + bmax)  # noqa: E731  (B, 1): ≥ the rounding up to z_k
    if K == 1:  # one gear ratio: the probe is the query
        lo, hi = jnp.broadcast_to(v[:, :1] - slack(0), (B, G)), jnp.broadcast_to(v[:, :1] + slack(0), (B, G))
    else:
        safe = lambda d: jnp.where(d > 0, d, 1.0)  # noqa: E731
        col = lambda k: v[:, k:k + 1]  # noqa: E731
        los, his = [], []
        for k in range(K - 1):  # queries pidx[k] <= j < pidx[k+1] (the last segment keeps its end)
            q = xs[pidx[k]:(pidx[k + 1] + 1 if k == K - 2 else pidx[k + 1])][None, :]
            z0, z1 = z[k], z[k + 1]
            w = jnp.where(z1 > z0, (q - z0) / safe(z1 - z0), 0.0)
            chord = col(k) * (1.0 - w) + col(k + 1) * w
            his.append(chord + slack(k + 1) + 8.0 * eps * jnp.abs(chord))
            lo = jnp.zeros_like(chord)
            if k >= 1:  # the left chord's extension
                r = (q - z0) / safe(z0 - z[k - 1])
                ext = col(k) + (col(k) - col(k - 1)) * r - slack(k + 1) * (1.0 + 2.0 * r)
                lo = jnp.where(z0 > z[k - 1], jnp.maximum(lo, ext), lo)  # (coincident probes: no slope)
            if k <= K - 3:  # the right chord's extension
                r = (z1 - q) / safe(z[k + 2] - z1)
                ext = col(k + 1) + (col(k + 1) - col(k + 2)) * r - slack(k + 2) * (1.0 + 2.0 * r)
                lo = jnp.where(z[k + 2] > z1, jnp.maximum(lo, ext), lo)
            lo = jnp.where(q == z0, jnp.maximum(lo, col(k) - slack(k)), lo)
            lo = jnp.where(q == z1, jnp.maximum(lo, col(k + 1) - slack(k + 1)), lo)
            los.append(lo)
        lo, hi = jnp.concatenate(los, axis=1), jnp.concatenate(his, axis=1)
    ok = finite & jnp.isfinite(amax * z[-1])
    lo, hi = jnp.where(ok, jnp.maximum(lo, 0.0), 0.0), jnp.where(ok, hi, jnp.inf)  # no bound where an input is not finite
    if order is None:
        return lo, hi
    inv = jnp.argsort(order) if isinstance(order, jax.Array) else np.argsort(order)
    return lo[:, inv], hi[:, inv]


def _cell_ratios(rows_of, row, g, n, motor_idx, motor, options):
    """Exact peak-current and voltage ratios of cells (K,) given by signal row, n index and motor
    index, in blocks of CELL_BLOCK cells (their signal rows from ``rows_of``)."""
    K = row.shape[0]
    nb = -(-K // CELL_BLOCK)
    pad = nb * CELL_BLOCK - K
    blocks = [jnp.pad(v, (0, pad)).reshape(nb, CELL_BLOCK) for v in (row, g, motor_idx)]

    def one(blk):
        r, gi, mi = blk
        i_pk, u_pk = cell_constraint_peaks(*rows_of(r), n[gi])
        mot = jax.tree_util.tree_map(lambda v: v[mi], motor)
        return peak_ratios(i_pk, u_pk, mot, options)

    if nb == 1:
        ri, ru = one([x[0] for x in blocks])
    else:
        ri, ru = jax.lax.map(one, blocks)
    return ri.reshape(-1)[:K], ru.reshape(-1)[:K]


def reduce_exact(met, rows_of, tile, reduce_dims, arr, options, objective: str):
    """Per group of the kept dims, the index (flat over ``reduce_dims``) of the argmin of ``objective``
    among feasible cells and whether any is feasible — ``argmin_feasible`` of the full computation.

    ``met``: the fast path's metrics in the rows' layout (M, C, G) (``_fast_parts(native=True)``),
    whose peak ratios and ``feasible`` are not used; ``rows_of(idx)``: its signal rows a, b, p, q
    (K, N) for flat row indices idx (K,) = motor·C + configuration (``_kernels.signal_rows``: rows
    are computed only where needed). Returns (index, feasible), each of the kept shape (in the
    order motor, n, k_s, k_p, θ_eq).
    """
    M, C, G = met.E_elec_J.shape
    B = M * C
    cheap = met.valid & (met.speed_ratio <= 1.0) & (met.rms_torque_ratio <= 1.0)  # the closed-form limits (M, C, G)
    if not PRUNE:
        return every_cell(met, cheap, rows_of, tile, reduce_dims, arr, options, objective)
    active = jnp.any(cheap, axis=2).reshape(-1)  # rows with a cell that can be feasible
    cap = min(B, -(-max(1, int(B * ACTIVE_SHARE)) // ROW_BLOCK) * ROW_BLOCK)  # whole blocks of rows
    solve = lambda idx: _solve(idx, met, cheap, rows_of, tile, reduce_dims, arr, options, objective)  # noqa: E731
    if cap >= B:
        return solve(jnp.arange(B, dtype=jnp.int32))
    return jax.lax.cond(jnp.sum(active) <= cap,
                        lambda _: solve(jnp.nonzero(active, size=cap, fill_value=B)[0].astype(jnp.int32)),
                        lambda _: solve(jnp.arange(B, dtype=jnp.int32)), None)


def every_cell(met, cheap, rows_of, tile, reduce_dims, arr, options, objective):
    """The full computation: every cell's exact peaks (``_kernels._peaks_blocked``), the plain argmin
    (``met`` and ``cheap`` in the rows' layout (M, C, G), as ``reduce_exact`` takes them)."""
    M, C, G = met.E_elec_J.shape
    met = jax.tree_util.tree_map(lambda x: jnp.swapaxes(x, 1, 2), met)
    cheap_mgc = jnp.swapaxes(cheap, 1, 2)
    mot = jax.tree_util.tree_map(lambda v: jnp.repeat(v, C)[:, None], arr.motor)
    i_pk, u_pk, _, _ = _peaks_blocked(rows_of(jnp.arange(M * C, dtype=jnp.int32)), arr.n, arr.dt, False)
    ri, ru = peak_ratios(i_pk, u_pk, mot, options)
    fl = lambda x: flatten(_to_tile(x, M, G, C, tile), reduce_dims)  # noqa: E731
    best, found = argmin_feasible(fl(getattr(met, objective)), fl(cheap_mgc) & fl((ri <= 1.0) & (ru <= 1.0)))
    return best.astype(jnp.int32), found


def _to_tile(x, M, G, C, tile):
    """(M*C, G) rows or (M, G, C) metrics -> (M, G, ts, tp, tq)."""
    if x.shape == (M * C, G):
        x = jnp.swapaxes(x.reshape(M, C, G), 1, 2)
    return x.reshape((M, G) + tuple(tile))


ROW_BLOCK = 512  # active rows per block of ``_rows_and_probes``: computed and probed while in cache


def _rows_and_probes(rows_of, idx, z, count):
    """The signal rows a, b, p, q (S, N) of flat row indices idx (S,) and the ``probe_values`` of
    (a, b) and (p, q) at z, block by block while in cache, for the first ``count`` slots only (a
    loop of as many blocks as they need: a chunk with few active rows does little work; the other
    slots are zeros, which nothing reads)."""
    def one(i):
        rows = rows_of(i)
        return rows, (probe_values(rows[0], rows[1], z), probe_values(rows[2], rows[3], z))

    S = idx.shape[0]
    if S <= ROW_BLOCK:
        return one(idx)
    nb = -(-S // ROW_BLOCK)
    idx = jnp.pad(idx, (0, nb * ROW_BLOCK - S), mode="edge")
    zeros = lambda sd: jnp.zeros((nb * ROW_BLOCK,) + sd.shape[1:], sd.dtype)  # noqa: E731
    init = jax.tree_util.tree_map(zeros, jax.eval_shape(one, idx[:ROW_BLOCK]))

    def block(k, acc):
        out = one(jax.lax.dynamic_slice_in_dim(idx, k * ROW_BLOCK, ROW_BLOCK))
        return jax.tree_util.tree_map(lambda a, o: jax.lax.dynamic_update_slice_in_dim(a, o, k * ROW_BLOCK, 0), acc, out)

    out = jax.lax.fori_loop(0, (jnp.minimum(count, S) + ROW_BLOCK - 1) // ROW_BLOCK, block, init)
    return out if nb * ROW_BLOCK == S else jax.tree_util.tree_map(lambda x: x[:S], out)


def _least(key, red, pos, first_min):
    """The first position of the least key per group (keepdims): one argmin over the merged reduced
    axes where they are adjacent and in the order of ``pos`` (its flat index is then ``pos``'s),
    else ``first_min``'s two passes."""
    if list(red) != list(range(red[0], red[0] + len(red))):
        return first_min(key)[1]
    lead, tail = key.shape[:red[0]], key.shape[red[-1] + 1:]
    merged = key.reshape(lead + (-1,) + tail)
    i = jnp.argmin(merged, axis=len(lead)).astype(jnp.int32)
    return i.reshape(lead + (1,) * len(red) + tail)


NATIVE = (0, 4, 1, 2, 3)
"""The axis of each tile dim (motor, n, k_s, k_p, θ_eq) in the rows' own layout (M, ts, tp, tq, G),
a free reshape of (M·C, G): ``_solve`` works there, so no array of the chunk is transposed."""


def _solve(idx, met, cheap, rows_of, tile, reduce_dims, arr, options, objective):
    """``reduce_exact`` with the rows idx (S,) (every active row; B marks an empty slot) computed once
    and kept: the bounds and the exact checks read them. Every array of the chunk stays in the
    rows' layout (``NATIVE``); the groups are reductions over the reduced axes there, and the tie
    rule (the first index over ``reduce_dims``, in their order) is ``argmin_feasible``'s."""
    M, C, G = met.E_elec_J.shape
    B = M * C
    S = idx.shape[0]
    ns = (M, *tile, G)
    red = tuple(NATIVE[d] for d in reduce_dims)
    sizes = [ns[a] for a in red]
    R = int(np.prod(sizes))
    at = _probes(arr.n, PROBES)
    store, probed = _rows_and_probes(rows_of, jnp.minimum(idx, B - 1), at[3], jnp.sum(idx < B, dtype=jnp.int32))
    slot = jnp.full((B,), S, jnp.int32).at[idx].set(jnp.arange(S, dtype=jnp.int32), mode="drop")  # S: inactive
    at_slot = jnp.minimum(slot, S - 1)
    stored = lambda r: tuple(x[at_slot[r]] for x in store)  # noqa: E731  rows of active rows

    mot = jax.tree_util.tree_map(lambda v: jnp.repeat(v, C)[:, None], arr.motor)  # per row (M*C, 1)
    ninv = (1.0 / arr.n)[None, :]
    part = (*chord_bounds(*probed[0], at), *chord_bounds(*probed[1], at))  # (S, G) each
    active = (slot < S)[:, None]
    lo_i, hi_i, lo_u, hi_u = (jnp.where(active, v[at_slot], f) for v, f in zip(part, (0.0, jnp.inf) * 2))  # inactive: (0, inf)
    lo_ri, lo_ru = peak_ratios(lo_i * ninv, lo_u * ninv, mot, options)
    hi_ri, hi_ru = peak_ratios(hi_i * ninv, hi_u * ninv, mot, options)
    nat = lambda x: x.reshape(ns)  # noqa: E731
    cheap_n = nat(cheap)
    sure = cheap_n & nat((hi_ri <= 1.0 - MARGIN) & (hi_ru <= 1.0 - MARGIN))
    unknown = cheap_n & ~sure & nat((lo_ri <= 1.0 + MARGIN) & (lo_ru <= 1.0 + MARGIN))
    obj = nat(getattr(met, objective))
    key = jnp.where(jnp.isnan(obj), jnp.inf, obj)
    strides = [int(np.prod(sizes[i + 1:])) for i in range(len(sizes))]
    pos = sum(jax.lax.broadcasted_iota(jnp.int32, ns, a) * st for a, st in zip(red, strides))  # flat over reduce_dims
    gmin = lambda x: jnp.min(x, axis=red, keepdims=True)  # noqa: E731  per group
    gany = lambda x: jnp.any(x, axis=red, keepdims=True)  # noqa: E731

    def first_min(x):
        """The least x per group and the first position reaching it (NaN-free x)."""
        m = gmin(x)
        return m, gmin(jnp.where(x == m, pos, R))

    def settle(checked, ok):
        """(settled, answer, found) per group, and the unchecked cells that could still come first."""
        known = sure | ok
        found = gany(known)
        fe, fi = first_min(jnp.where(known, key, jnp.inf))
        pend = unknown & ~checked
        before = pend & ((key < fe) | ((key == fe) & (pos < fi)) | ~found)
        settled = jnp.where(found, jnp.isfinite(fe), True) & ~gany(before)
        return settled, jnp.where(found, fi, least), found, before

    def check(k, checked, ok, before):
        """Check exactly the first k cells of ``before`` in the chunk (fixed work, wherever they are)."""
        k = min(k, before.size)
        cum = jnp.cumsum(before.reshape(-1), dtype=jnp.int32)
        slots = jnp.arange(1, k + 1, dtype=jnp.int32)
        real = slots <= cum[-1]  # slots beyond the count repeat the last cell: not counted
        flat_at = jnp.minimum(jnp.searchsorted(cum, slots, side="left"), before.size - 1).astype(jnp.int32)
        pick = lambda x: x.reshape(-1)[flat_at]  # noqa: E731
        row, g = flat_at // G, flat_at % G  # the layout is (M·C, G)
        ri, ru = _cell_ratios(stored, row, g, arr.n, row // C, arr.motor, options)
        good = real & (ri <= 1.0) & (ru <= 1.0)
        checked = checked.reshape(-1).at[flat_at].set(pick(checked) | real).reshape(checked.shape)
        ok = ok.reshape(-1).at[flat_at].set(pick(ok) | good).reshape(ok.shape)
        return checked, ok

    def full(_):
        return every_cell(met, cheap, rows_of, tile, reduce_dims, arr, options, objective)

    kept = [a for a in range(5) if a not in red]  # native axes of the kept dims, in native order
    order = [kept.index(NATIVE[d]) for d in range(5) if d not in reduce_dims]

    def out(best, found):
        """Group results in the kept shape, in the tile's order of dims."""
        return tuple(jnp.transpose(jnp.squeeze(x, red), order) for x in (best.astype(jnp.int32), found))

    least = _least(key, red, pos, first_min)  # the answer where nothing is feasible
    state = (jnp.zeros_like(cheap_n), jnp.zeros_like(cheap_n))
    done, best, found, before = settle(*state)
    for k in LEVELS:
        def deeper(op, k=k):
            checked, ok = check(k, *op)
            return (checked, ok), settle(checked, ok)

        state, (done, best, found, before) = jax.lax.cond(
            jnp.all(done), lambda op: (op[:2], (done, best, found, before)), deeper, (*state, before))
    return jax.lax.cond(jnp.all(done), lambda _: out(best, found), full, None)

"""Sweep kernels: the metrics of a tile of designs, fast (closed forms) and reference.

The product of the axes is never materialized: a chunk is a fixed-shape tile of spring
configurations (k_s, k_p, θ_eq) times all motors and gear ratios, decoded from the tile origin
inside jit, so each topology compiles once. The fast path (``fast_tile``) uses the model's
structure: for one spring configuration the load trajectory T_l, the gearbox kinematics
θ̇_g, θ̈_g, θ⃛_g (eq. 6/14), P_mech = T_l·θ̇_g and the efficiency switch C (eq. 5) do not depend
on n or the motor, and eq. (7) becomes I = n·a + b/n, U = n·p + q/n with
a = (J θ̈_g + ν θ̇_g)/k_t, b = C T_l/k_t, p = R a + L ȧ + k_t θ̇_g, q = R b + L ḃ. Hence
E_elec = n²A + B + D/n², the RMS torque, the rotor work (mean efficiency), the speed, E_mech,abs
and P_mech are closed forms from a few stride integrals per configuration; only the peaks of
|I|, |U|, |U·I| and the positive part of U·I need the samples, and those are evaluated from the
per-configuration a, b, p, q with two fused multiply-adds per sample and gear ratio.
``reference_tile`` is the straightforward kernel (vmap of model.evaluate over decoded cells),
kept as the reference the fast path is tested against.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from ankle_jax.physics import model, springs
from ankle_jax.physics.gait import Gait
from ankle_jax.engine.grid._envelope import line_peaks_sorted
from ankle_jax.space._spec import GridSpec
from ankle_jax.physics.motor import efficiency_factor


class Arrays:
    """Device inputs of a plan (one dtype): gait, stacked motors, internal axes (5 of them)."""

    def __init__(self, spec: GridSpec, gait, catalog, dtype):
        c = lambda x: jnp.asarray(x, dtype)  # noqa: E731
        self.angle, self.torque, self.dt = c(gait.angle), c(gait.torque), c(gait.dt)
        self.motor = catalog.subset(list(spec.motors)).motors.astype(dtype)
        internal = internal_axes(spec)
        self.n = c(internal["n"])
        ks = internal["k_s"]
        self.compliance = c(np.where(np.isinf(ks), 0.0, 1.0 / ks))
        self.k_p = c(internal["k_p"])
        self.theta = c(np.deg2rad(internal["theta_eq_deg"]))


def internal_axes(spec: GridSpec) -> dict:
    """All four design axes, absent ones at their ``model.ABSENT`` (rigid) value."""
    return {**{a: np.array([v]) for a, v in model.ABSENT.items()}, **spec.axes}


def _decode(origin, tile, arr: Arrays):
    """Spring parameters of a tile's configurations, (C,) each, C = prod(tile); clipped at the edges."""
    ts, tp, tq = tile
    i = jnp.minimum(origin[0] + jnp.arange(ts, dtype=origin.dtype), arr.compliance.shape[0] - 1)
    j = jnp.minimum(origin[1] + jnp.arange(tp, dtype=origin.dtype), arr.k_p.shape[0] - 1)
    k = jnp.minimum(origin[2] + jnp.arange(tq, dtype=origin.dtype), arr.theta.shape[0] - 1)
    ii, jj, kk = (x.reshape(-1) for x in jnp.meshgrid(i, j, k, indexing="ij"))
    return arr.compliance[ii], arr.k_p[jj], arr.theta[kk]


def _spring_signals(compliance, k_p, theta, arr: Arrays, options):
    """Per configuration: load torque (4, N) and gearbox kinematics (3, N) (eqs. 1-3, 6, 14)."""
    load = springs.load_torque(arr.torque, arr.angle, k_p, theta, kind=options.parallel, smoothing=options.smoothing)
    return load, springs.gearbox_kinematics(load, arr.angle, compliance)


def _motor_signals(load, kin, motor, dt, options):
    """Per configuration and motor: a, b, p, q (N,) and the stride integrals of the closed forms."""
    w1, w2, w3 = kin[0], kin[1], kin[2]
    p_mech = load[0] * w1  # gearbox power, independent of n (eq. 5)
    c = efficiency_factor(p_mech, motor.eta_tr, options.switch_width, options.constant_efficiency)
    kt, J, R, L, nu = motor.k_t, motor.inertia, motor.R, motor.L, motor.nu
    a = (J * w2 + nu * w1) / kt
    b = c * load[0] / kt
    p = R * a + L * (J * w3 + nu * w2) / kt + kt * w1
    q = R * b + L * (c * load[1] / kt)
    sums = dict(
        A=jnp.sum(R * a * a + kt * w1 * a) * dt,  # E_elec = n²A + B + D/n² (metrics_of's ∑(R I + k_t θ̇_m) I dt)
        B=jnp.sum(2.0 * R * a * b + kt * w1 * b) * dt,
        D=jnp.sum(R * b * b) * dt,
        Saa=jnp.mean(a * a), Sab=jnp.mean(a * b), Sbb=jnp.mean(b * b),  # mean I² = n²Saa + 2Sab + Sbb/n²
        rot2=jnp.sum((kt * a - nu * w1) * w1) * dt,  # rotor work = n² rot2 + rot0
        rot0=jnp.sum(kt * b * w1) * dt,
        wmax=jnp.max(jnp.abs(w1)),
        pm_peak=jnp.max(jnp.abs(p_mech)),
        em_abs=jnp.sum(jnp.abs(p_mech)) * dt,
    )
    return (a, b, p, q), sums


def _peaks(a, b, p, q, n, dt, full=True):
    """max|I|, max|U|, max|U I| and ∑ max(U I, 0) dt for I = n a + b/n, U = n p + q/n; (B, N) -> (B, G).

    Works with x = n²: n I = x a + b and n U = x p + q are one multiply-add per sample, and
    n² U I their product; the 1/n, 1/n² factors are applied once after the reductions. A scan
    over the samples with (B, G) carries keeps the reductions on the major axis, which XLA
    vectorizes (about 9x faster than reducing the minor axis of a (B, G, N) array).
    """
    x = (n * n)[None, :]

    def step(carry, s):
        at, bt, pt, qt = s
        cur = at[:, None] * x + bt[:, None]  # n I
        volt = pt[:, None] * x + qt[:, None]  # n U
        if not full:  # the constraints only (reduced sweeps pick the argmin first)
            return (jnp.maximum(carry[0], jnp.abs(cur)), jnp.maximum(carry[1], jnp.abs(volt))), None
        pel = cur * volt  # n² U I
        ci, cu, cp, ce = carry
        return (jnp.maximum(ci, jnp.abs(cur)), jnp.maximum(cu, jnp.abs(volt)), jnp.maximum(cp, jnp.abs(pel)),
                ce + jnp.maximum(pel, 0.0)), None

    zero = jnp.zeros((a.shape[0], n.shape[0]), a.dtype)
    carry, _ = jax.lax.scan(step, (zero,) * (4 if full else 2), (a.T, b.T, p.T, q.T), unroll=8)
    ninv = (1.0 / n)[None, :]
    xinv = ninv * ninv
    if not full:
        return carry[0] * ninv, carry[1] * ninv, None, None
    i_pk, u_pk, p_pk, e_pos = carry
    return i_pk * ninv, u_pk * ninv, p_pk * xinv, e_pos * xinv * dt


def _line_scan(a, b, n):
    """max_t |a·n² + b| by the scan (the reference the envelope is tested against): (B, N) -> (B, G)."""
    x = (n * n)[None, :]

    def step(carry, s):
        at, bt = s
        return jnp.maximum(carry, jnp.abs(at[:, None] * x + bt[:, None])), None

    carry, _ = jax.lax.scan(step, jnp.zeros((a.shape[0], n.shape[0]), a.dtype), (a.T, b.T), unroll=8)
    return carry


def line_peaks(a, b, n):
    """max_t |a·n² + b| for rows (B, N) at every gear ratio n (G,), exact: (B, G).

    The envelope of ``_envelope.line_peaks_sorted`` at the sorted x = n²; rows it cannot certify
    are recomputed by the scan (up to B/16 of them gathered, else the whole block), so the result
    equals the scan's, bit for bit, whatever the data.
    """
    B = a.shape[0]
    x = n * n
    order = jnp.argsort(x)
    vals, ok = line_peaks_sorted(a, b, x[order])
    vals = vals[:, jnp.argsort(order)]
    bad = ~ok
    nbad = jnp.sum(bad, dtype=jnp.int32)
    F = max(1, min(B, B // 16))

    def some(v):
        slots = jnp.arange(1, F + 1, dtype=jnp.int32)
        idx = jnp.searchsorted(jnp.cumsum(bad, dtype=jnp.int32), slots, side="left")
        idx = jnp.minimum(jnp.where(slots <= nbad, idx, idx[0]), B - 1)
        return v.at[idx].set(_line_scan(a[idx], b[idx], n))

    def fix(v):
        return jax.lax.cond(nbad <= F, some, lambda _: _line_scan(a, b, n), v)

    return jax.lax.cond(nbad == 0, lambda v: v, fix, vals)


ENVELOPE_MIN_G = 200
"""The constraint peaks use the envelope from this many gear ratios on, and from N/2 (below, the
scan is faster on a 2-core AVX-512 CPU; both give the same bits; ``benchmarks/sweep_bench.py
--scaling`` measures the crossover)."""


def _use_envelope(G: int, N: int) -> bool:
    return G >= max(ENVELOPE_MIN_G, N // 2)


def _constraint_peaks(a, b, p, q, n, dt):
    """max|I| and max|U| only (the reduced path), by the envelope where it pays: (B, N) -> (B, G)."""
    if not _use_envelope(n.shape[0], a.shape[1]):
        return _peaks(a, b, p, q, n, dt, False)
    ninv = (1.0 / n)[None, :]
    return line_peaks(a, b, n) * ninv, line_peaks(p, q, n) * ninv, None, None


def electrical_peaks(a, b, p, q, n, dt):
    """max|U I| and ∑ max(U I, 0) dt of single cells: rows (K, N) with their gear ratio n (K,)."""
    x = (n * n)[:, None]
    pel = (a * x + b) * (p * x + q)  # n² U I
    xinv = 1.0 / (n * n)
    return jnp.max(jnp.abs(pel), axis=1) * xinv, jnp.sum(jnp.maximum(pel, 0.0), axis=1) * xinv * dt


def signal_rows(idx, compliance, k_p, theta, arr: Arrays, options):
    """The rows a, b, p, q (K, N) of ``_fast_parts`` for flat row indices idx (K,) = motor·C +
    configuration, recomputed from the tile's spring parameters (C,) each: only the rows asked for."""
    C = compliance.shape[0]
    mi, ci = idx // C, idx % C
    load, kin = jax.vmap(_spring_signals, in_axes=(0, 0, 0, None, None))(compliance[ci], k_p[ci], theta[ci], arr, options)
    motor = jax.tree_util.tree_map(lambda v: v[mi], arr.motor)
    sig, _ = jax.vmap(_motor_signals, in_axes=(0, 0, 0, None, None))(load, kin, motor, arr.dt, options)
    return sig


def cell_constraint_peaks(a, b, p, q, n):
    """max|I| and max|U| of single cells: rows (K, N) with their gear ratio n (K,), by the scan's
    own expressions (n·I = a·n² + b, then the 1/n factor), so the scan's values."""
    x = (n * n)[:, None]
    ninv = 1.0 / n
    return jnp.max(jnp.abs(a * x + b), axis=1) * ninv, jnp.max(jnp.abs(p * x + q), axis=1) * ninv


def peak_ratios(i_pk, u_pk, motor, options):
    """Peak-current and voltage ratios (limits of eqs. (10), (11)): max|I| / min(I_max, driver), max|U| / U_max.

    The current limit is a reciprocal times max|I|: XLA compiles a division by a broadcast
    per-motor limit so, and cells taken one by one must give the same bits."""
    return i_pk * (1.0 / jnp.minimum(motor.current_max, options.driver_current)), u_pk / options.u_max


PEAK_ROWS = 512  # rows per scan block: keeps the (rows, G) carries in cache for big chunks


def _peaks_blocked(rows, n, dt, full=True):
    """``_peaks`` over blocks of PEAK_ROWS rows (lax.map), padding the last block."""
    B = rows[0].shape[0]
    if B <= PEAK_ROWS:
        return _peaks(*rows, n, dt, True) if full else _constraint_peaks(*rows, n, dt)
    nb = -(-B // PEAK_ROWS)
    pad = nb * PEAK_ROWS - B
    blocks = [jnp.pad(r, ((0, pad), (0, 0))).reshape(nb, PEAK_ROWS, -1) for r in rows]
    out = jax.lax.map(lambda blk: tuple(o for o in (_peaks(*blk, n, dt, True) if full else _constraint_peaks(*blk, n, dt))
                                        if o is not None), blocks)
    out = tuple(o.reshape(nb * PEAK_ROWS, -1)[:B] for o in out)
    return out if full else (*out, None, None)


def fast_tile(origin, tile, arr: Arrays, options) -> model.Metrics:
    """Fast path: metrics of a tile, each (M, G, C)."""
    return _fast_parts(origin, tile, arr, options, True)[0]


CONFIG_BLOCK = 256
"""Spring configurations per block of the fast path: their signals (all motors × N samples) stay in
cache through the stride integrals and the peaks instead of going through memory as (M·C, N)
arrays (the closed forms 3x faster on a 2-core CPU). The values are those of one block up to the
order XLA sums a stride integral's terms in (``tests/engines/test_grid.py``)."""


def _config_block(compliance, k_p, theta, arr: Arrays, options, peaks: str | None, rows: bool):
    """Signals, stride integrals and (``peaks``: "all", "constraints" or None) the peaks of a block
    of configurations (Cb,): (sums {k: (M, Cb)}, peaks ((M, Cb, G) each), rows ((M, Cb, N) each or ()))."""
    load, kin = jax.vmap(_spring_signals, in_axes=(0, 0, 0, None, None))(compliance, k_p, theta, arr, options)
    per_config = jax.vmap(_motor_signals, in_axes=(0, 0, None, None, None))
    sig, s = jax.vmap(per_config, in_axes=(None, None, 0, None, None))(load, kin, arr.motor, arr.dt, options)
    M, Cb = s["A"].shape
    pk = ()
    if peaks is not None:
        flat = [x.reshape(M * Cb, -1) for x in sig]
        out = _peaks(*flat, arr.n, arr.dt, True) if peaks == "all" else _constraint_peaks(*flat, arr.n, arr.dt)
        pk = tuple(x.reshape(M, Cb, -1) for x in out if x is not None)
    return s, pk, (tuple(sig) if rows else ())


def _config_blocks(compliance, k_p, theta, arr: Arrays, options, peaks: str | None, rows: bool):
    """``_config_block`` over blocks of CONFIG_BLOCK configurations (lax.map; the last block padded
    with the last configuration), its outputs put back together along the configurations (M, C, …)."""
    C = compliance.shape[0]
    if C <= CONFIG_BLOCK:
        return _config_block(compliance, k_p, theta, arr, options, peaks, rows)
    nb = -(-C // CONFIG_BLOCK)
    at = jnp.minimum(jnp.arange(nb * CONFIG_BLOCK), C - 1).reshape(nb, CONFIG_BLOCK)
    out = jax.lax.map(lambda i: _config_block(compliance[i], k_p[i], theta[i], arr, options, peaks, rows), at)
    join = lambda x: jnp.moveaxis(x, 0, 1).reshape((x.shape[1], nb * CONFIG_BLOCK) + x.shape[3:])[:, :C]  # noqa: E731
    return jax.tree_util.tree_map(join, out)


def _fast_parts(origin, tile, arr: Arrays, options, full: bool, rows: bool = True, native: bool = False):
    """Fast path metrics (M, G, C) and the rows a, b, p, q (M*C, N) they came from.

    ``full=False`` leaves P_elec_peak_W and E_elec_noregen_J as NaN (not needed to choose
    the argmin of E_elec among feasible designs; computed afterwards for the argmin only);
    ``rows=False`` (with ``full=False``) computes no peaks and keeps no rows: the closed forms only,
    the peak ratios NaN and nothing feasible (the bounded argmin computes what it needs);
    ``native=True`` gives the metrics in the rows' own layout (M, C, G), without the transpose.
    """
    compliance, k_p, theta = _decode(origin, tile, arr)
    closed_only = not full and not rows
    s, pk, sig = _config_blocks(compliance, k_p, theta, arr, options,
                                None if closed_only else "all" if full else "constraints", rows and not full)
    M, C = s["A"].shape
    G = arr.n.shape[0]
    flat = [x.reshape(M * C, -1) for x in sig] or None
    if closed_only:
        i_pk = u_pk = jnp.full((M, C, G), jnp.nan, s["A"].dtype)
    else:
        i_pk, u_pk = pk[:2]
    p_pk, e_pos = pk[2:] if full else (jnp.full((M, C, G), jnp.nan, i_pk.dtype),) * 2
    mot = jax.tree_util.tree_map(lambda x: x[:, None, None], arr.motor)  # (M, 1, 1)
    s = {k: v[:, :, None] for k, v in s.items()}  # (M, C, 1)
    n = arr.n[None, None, :]
    n2 = n * n
    e_elec = n2 * s["A"] + s["B"] + s["D"] / n2
    rms = mot.k_t * jnp.sqrt(jnp.maximum(n2 * s["Saa"] + 2.0 * s["Sab"] + s["Sbb"] / n2, 0.0))
    ratios = (n * s["wmax"] / mot.speed_max, rms / mot.torque_cont, *peak_ratios(i_pk, u_pk, mot, options))
    shape = (M, C, G)
    design = model.Design(*(jnp.broadcast_to(x, shape) for x in
                            (n, compliance[None, :, None], k_p[None, :, None], theta[None, :, None])))
    valid = model.is_valid(design)
    feasible = valid & (ratios[0] <= 1.0) & (ratios[1] <= 1.0) & (ratios[2] <= 1.0) & (ratios[3] <= 1.0)
    full = lambda x: jnp.broadcast_to(x, shape)  # noqa: E731
    m = model.Metrics(
        P_mech_peak_W=full(s["pm_peak"]),
        E_mech_abs_J=full(s["em_abs"]),
        P_elec_peak_W=p_pk,
        E_elec_J=e_elec,
        E_elec_noregen_J=e_pos,
        speed_ratio=ratios[0],
        rms_torque_ratio=ratios[1],
        peak_current_ratio=ratios[2],
        voltage_ratio=ratios[3],
        feasible=feasible,
        reflected_inertia_kgm2=full(mot.inertia * n2),
        mean_motor_efficiency=(n2 * s["rot2"] + s["rot0"]) / e_elec,
        valid=valid,
    )
    return (m if native else jax.tree_util.tree_map(lambda x: jnp.swapaxes(x, 1, 2), m)), flat


def reference_tile(origin, tile, arr: Arrays, options) -> model.Metrics:
    """Straightforward kernel: model.evaluate per decoded cell, each (M, G, C)."""
    compliance, k_p, theta = _decode(origin, tile, arr)

    def cell(n, c, kp, th, motor):
        return model.evaluate(model.Design(n, c, kp, th), motor,
                              Gait(arr.angle, arr.torque, arr.dt), options)

    over_c = jax.vmap(cell, in_axes=(None, 0, 0, 0, None))
    over_n = jax.vmap(over_c, in_axes=(0, None, None, None, None))
    over_m = jax.vmap(over_n, in_axes=(None, None, None, None, 0))
    return over_m(arr.n, compliance, k_p, theta, arr.motor)


KERNELS = {"fast": fast_tile, "reference": reference_tile}

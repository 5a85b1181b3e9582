"""A prototype measured, not part of the package: a plain grid's sweep reduced over (k_p, θ_eq) on
the drive engine's quadratic forms (``quadform_bench.py`` runs it against the grid engine).

A paper motor is a drive with an ideal gearbox (``physics.catalog.Catalog.drives``: r_g = 1, no
gearbox limits, stage efficiency 1), so its ratio axis is n itself. For one series spring k_s (a kept
value) the configurations are k_p × θ_eq (k_p major, as the grid's flattened reduced axes), and
per (motor, n) the energy of every configuration is one quadratic form (eq. 7 as k_t·I = c·s,
``drive_sweep``): E_elec = dt·(R/k_t²·cᵀGc + n·c·g), with the 4×4 Gram matrix G of
s = (θ̈_g, θ̇_g, T_l⁺, T_l⁻) per configuration. The configuration terms are computed samples-major
((N, C) arrays, the stride integrals reductions over the major axis, which XLA vectorizes).

Per group (motor, n, k_s) every design within the closed-form limits (speed, RMS current) and
the peaks' lower bounds at the samples where each signal peaks (``drive_sweep._bounds_ok``) is a
candidate; candidates are checked exactly (every sample, the drive engine's expressions) in
order of energy, the K best first, then 256, 2048, ... up to every candidate where all failed.
So the answer is the exact argmin of the quadratic forms' float32 values. Where nothing is
feasible the group keeps the least E_elec over all its designs (NaN as +inf), as the grid does.

Float32 rounding differs from the grid's closed forms in n (n·a + b/n, n²A + B + D/n²): a design
within rounding of a limit, or two designs within rounding in E_elec, may be decided differently
by the two formulations; and cᵀGc, a sum of terms of opposite signs, carries float32 errors well
above the closed forms' (3e-5 relative measured), enough to reorder two feasible designs. So the
argmins equal the grid engine's on most groups but not on every grid (``quadform_bench.py`` lists
the groups that differ, each rechecked in float64). Slower than the grid
engine on paper grids (benchmarks/README.md); not used by the sweeps.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

from ankle_jax._precision import in_float64
from ankle_jax.engine.drive_sweep import _PAIRS, DriveArrays, _bounds_ok, _coeffs
from ankle_jax.engine.grid._kernels import internal_axes
from ankle_jax.physics import springs
from ankle_jax.physics.motor import TIE_EPS

K = 8  # candidates per group checked exactly in the first pass
GROUPS = 8  # groups per deeper check call (padded)
KS_BLOCK = 1  # series-spring values per jitted call


def supports(spec) -> bool:
    """Whether a plain spec's reduced sweep can run on the quadratic forms: the argmin of E_elec
    over exactly (k_p, θ_eq), with the hard gearbox switch (the 4-signal form needs it)."""
    return (set(spec.reduce) == {"k_p", "theta_eq_deg"} and spec.objective == "E_elec_J"
            and spec.options.switch_width == 0.0)


def _signals(comp, kp, th, angle, torque, options):
    """Samples-major signals of configurations (C,): s (4, N, C), its rate ṡ (4, N, C) and θ̇_g (N, C)."""
    A, T = angle[:, :, None], torque[:, :, None]
    load = springs.load_torque(T, A, kp[None, :], th[None, :], kind=options.parallel, smoothing=options.smoothing)
    w1, w2, w3 = springs.gearbox_kinematics(load, A, comp)
    power = load[0] * w1
    if options.constant_efficiency:
        drv = jnp.ones(power.shape, bool)
    else:  # motor.driving over the stride (axis 0 here)
        eps = jnp.finfo(power.dtype).eps
        drv = (power > 0) | (jnp.abs(power) <= TIE_EPS * eps * jnp.max(jnp.abs(power), axis=0, keepdims=True))
    zero = jnp.zeros_like(power)
    s = jnp.stack([w2, w1, jnp.where(drv, load[0], zero), jnp.where(drv, zero, load[0])])
    ds = jnp.stack([w3, w2, jnp.where(drv, load[1], zero), jnp.where(drv, zero, load[1])])
    return s, ds, w1


def _exact_ok(c, n, d, s, ds, w1, options):
    """The peak limits, every sample: c (..., 4), s and ds (..., 4, N), w1 (..., N); d's leaves broadcast to (...)."""
    kt = d["k_t"]
    cur = jnp.einsum("...i,...in->...n", c, s) / kt[..., None]
    volt = (d["L"][..., None] * jnp.einsum("...i,...in->...n", c, ds) / kt[..., None] + d["R"][..., None] * cur
            + (kt * n)[..., None] * w1)
    return (jnp.max(jnp.abs(cur), axis=-1) <= d["i_max"]) & (jnp.max(jnp.abs(volt), axis=-1) <= options.u_max)


@functools.lru_cache(maxsize=16)
def _main_fn(options, k):
    """jit: a block of series springs (Gk,) -> per (Gk, M, S): the k best candidates (config index,
    -1 past the last), whether each passes the peaks exactly, the number of candidates, the energy
    of every design (Gk, M, S, C) and the candidate mask."""

    def one(comp, kp, th, angle, torque, dt, d, n):
        s, ds, w1 = _signals(comp, kp, th, angle, torque, options)
        gram = jnp.stack([jnp.sum(s[i] * s[j], axis=0) for i, j in _PAIRS], axis=-1)  # (C, 10)
        g = jnp.sum(w1[None] * s, axis=1).T  # (C, 4)
        wmax = jnp.max(jnp.abs(w1), axis=0)
        samples = jnp.concatenate([s, ds[:1], ds[2:]])  # (7, N, C): θ̈, θ̇, T⁺, T⁻, θ⃛, Ṫ⁺, Ṫ⁻
        reps = jnp.concatenate([jnp.argmax(jnp.abs(samples), axis=1), jnp.argmax(jnp.abs(s[2] + s[3]), axis=0)[None]])
        rv = jnp.take_along_axis(samples, jnp.broadcast_to(reps[None], (7,) + reps.shape), axis=1)  # (7, R, C)
        M, S = d["k_t"].shape[0], n.shape[0]
        nn = jnp.broadcast_to(n[None, :], (M, S))
        c = _coeffs(d, nn, options)  # (M, S, 4)
        prods = jnp.stack([c[..., i] * c[..., j] * (1.0 if i == j else 2.0) for i, j in _PAIRS], axis=-1)
        kt2 = (d["k_t"] * d["k_t"])[:, None, None]
        quad = jnp.einsum("dsp,cp->dsc", prods, gram)
        e = dt * (d["R"][:, None, None] / kt2 * quad + nn[..., None] * jnp.einsum("dsi,ci->dsc", c, g))
        i2 = quad / (angle.shape[1] * kt2)
        ok = ((nn[..., None] * wmax[None, None, :] <= d["speed_max"][:, None, None])
              & (i2 <= jnp.square(d["i_cont"])[:, None, None])
              & (i2 <= jnp.square(d["i_max"])[:, None, None]) & jnp.isfinite(e))
        ok = ok & _bounds_ok(c, nn, d, jnp.moveaxis(rv, -1, 0), options)  # lower bounds of the peaks, every cell
        neg, cand = jax.lax.top_k(-jnp.where(ok, e, jnp.inf), k)  # ties: the lower index first
        cand = jnp.where(jnp.isfinite(neg), cand, -1)

        def check(ik):  # one candidate per (M, S)
            at = jnp.maximum(ik, 0)
            sm, dsm = (jnp.transpose(jnp.take(x, at, axis=-1), (2, 3, 0, 1)) for x in (s, ds))  # (M, S, 4, N)
            wm = jnp.transpose(jnp.take(w1, at, axis=-1), (1, 2, 0))  # (M, S, N)
            dd = {kk: v[:, None] for kk, v in d.items()}
            return _exact_ok(c, nn, dd, sm, dsm, wm, options) & (ik >= 0)

        passed = jnp.moveaxis(jax.lax.map(check, jnp.moveaxis(cand, -1, 0)), 0, -1)
        return cand, passed, jnp.sum(ok, axis=-1), e, ok

    return jax.jit(jax.vmap(one, in_axes=(0, None, None, None, None, None, None, None)))


@functools.lru_cache(maxsize=16)
def _dense_fn(options):
    """jit: one series spring, GROUPS groups (motor index, gear-ratio index) -> the peak limits of every
    configuration of each group, exactly (GROUPS, C): the deeper check where the K best all failed."""

    def run(comp, mi, si, kp, th, angle, torque, d, n):
        s, ds, w1 = _signals(comp, kp, th, angle, torque, options)  # (4, N, C), (N, C)
        s, ds, w1 = jnp.moveaxis(s, -1, 0), jnp.moveaxis(ds, -1, 0), w1.T  # (C, 4, N), (C, N)

        def group(m_s):
            m, j = m_s
            dm = {kk: v[m][None] for kk, v in d.items()}  # (1,) each
            c = _coeffs(dm, n[j][None, None], options)[0, 0]  # (4,)
            return _exact_ok(jnp.broadcast_to(c, (s.shape[0], 4)), n[j], dm, s, ds, w1, options)

        return jax.lax.map(group, (mi, si))

    return jax.jit(run)


@in_float64
def reduced_argmin(spec, gait, catalog, *, ks_block: int = KS_BLOCK, dtype=jnp.float32, stats: dict | None = None
                   ) -> dict[str, np.ndarray]:
    """The reduced sweep's argmin over (k_p, θ_eq) per (motor, n, k_s) of a plain spec (``supports``):
    ``argmin_k_p``, ``argmin_theta_eq_deg`` (int32) and ``feasible`` (bool), each (M, G, Ks) over the
    internal axes (k_s rigid where the topology has none). ``stats`` receives the deeper checks' count."""
    options = spec.options
    ax = internal_axes(spec)
    ks, kpv, thv = ax["k_s"], ax["k_p"], np.deg2rad(ax["theta_eq_deg"])
    Cq = len(thv)
    comp = np.where(np.isinf(ks), 0.0, 1.0 / ks)
    kp_c, th_c = np.repeat(kpv, Cq), np.tile(thv, len(kpv))  # k_p major: the grid's flat reduced index
    C = len(kp_c)
    drives = DriveArrays.of(catalog, [(m, None) for m in spec.motors], 1.0, options.driver_current)
    cast = lambda x: jnp.asarray(x, dtype)  # noqa: E731
    d = {f: cast(getattr(drives, f)) for f in ("k_t", "R", "L", "J", "nu", "eta", "speed_max", "i_cont", "i_max")}
    n = cast(ax["n"])
    gargs = (cast(gait.angle), cast(gait.torque))
    kp_j, th_j = cast(kp_c), cast(th_c)
    M, S, Ks = len(spec.motors), len(n), len(ks)
    best = np.full((Ks, M, S), -1, np.int64)
    fallback = np.zeros((Ks, M, S), np.int64)
    k0 = min(K, C)
    main = _main_fn(options, k0)
    deeper = 0
    for start in range(0, Ks, ks_block):
        sel = np.minimum(np.arange(start, start + ks_block), Ks - 1)  # padded: one compiled shape
        m = min(ks_block, Ks - start)
        cand, passed, n_ok, e, ok = (np.asarray(x)[:m] for x in main(cast(comp[sel]), kp_j, th_j, *gargs,
                                                                   cast(gait.dt), d, n))
        fallback[start:start + m] = np.argmin(np.where(np.isnan(e), np.inf, e), axis=-1)
        hit = passed.any(-1)
        pick = np.take_along_axis(cand, np.argmax(passed, -1)[..., None], -1)[..., 0]
        best[start:start + m] = np.where(hit, pick, -1)
        todo = np.argwhere(~hit & (n_ok > k0))  # (g, m, s): all K failed, more candidates remain
        deeper += len(todo)
        for g_ in np.unique(todo[:, 0]):
            rows = todo[todo[:, 0] == g_]
            for r0 in range(0, len(rows), GROUPS):
                part = rows[r0:r0 + GROUPS]
                pad = np.resize(np.arange(len(part)), GROUPS)  # one compiled shape
                exact = np.asarray(_dense_fn(options)(cast(comp[start + g_]), jnp.asarray(part[pad, 1]),
                                                      jnp.asarray(part[pad, 2]), kp_j, th_j, *gargs, d, n))
                for j, (_, mm, ss) in enumerate(part):
                    good = ok[g_, mm, ss] & exact[j]
                    if good.any():  # the first in order of energy, then index (top_k's order)
                        score = np.where(good, e[g_, mm, ss], np.inf)
                        best[start + g_, mm, ss] = int(np.argmin(score))
    if stats is not None:
        stats["deeper_groups"] = stats.get("deeper_groups", 0) + deeper
    feasible = best >= 0
    flat = np.moveaxis(np.where(feasible, best, fallback), 0, -1)  # (M, S, Ks)
    return {"argmin_k_p": (flat // Cq).astype(np.int32), "argmin_theta_eq_deg": (flat % Cq).astype(np.int32),
            "feasible": np.moveaxis(feasible, 0, -1)}

"""Reduced sweeps over catalog drives: every motor–gearbox pair × spring configurations × final-stage ratios.

For a catalog drive the gear ratio differs per drive (n = r_g·r_s), so the cube's shared n axis
does not apply; this engine reduces over the spring configurations instead and answers, per
drive and stage ratio, the design that minimizes an objective (``E_elec_J`` or
``actuator_mass_kg``) among those within every limit of ``model.drive_feasible``.

It keeps the fast path's structure (docs: the kernel). For one spring configuration the load
T_l, the gearbox kinematics θ̇_g, θ̈_g, θ⃛_g (eq. 6/14) and the sign of the gearbox power do not
depend on the drive, and eq. (7) is linear in four signals with per-drive coefficients:
k_t·I = c·s, s = (θ̈_g, θ̇_g, T_l⁺, T_l⁻), c = (n·J, n·ν, 1/(η·n), η/n), where T_l⁺ is T_l where
the gearbox drives (eq. 5's 1/η branch, ties included) and T_l⁻ elsewhere (with
``gearbox_efficiency = "constant"`` the last coefficient is 1/(η·n) too). With the smooth switch
(``switch_width`` w > 0, C = C̄ + ΔC·tanh(P/w)) the last two signals are T_l and tanh(P/w)·T_l with
coefficients C̄/n and ΔC/n (P = T_l·θ̇_g does not depend on the drive either). So every stride
integral is a quadratic form: E_elec = dt·(R/k_t²·cᵀGc + n·c·g), ⟨I²⟩ = cᵀGc/(N·k_t²), with the
4×4 Gram matrix G = Σ s sᵀ and g = Σ θ̇_g·s per configuration: one small matrix product per
(drive, stage ratio) against all configurations. The peak speed, the gearbox output torque
(RMS and peak, T_l through the final stage) and the spring mass are per-configuration constants
scaled per drive. Only the peak current and voltage need the samples: for each (drive, stage
ratio) the K best candidates by the objective among those within the other limits are checked
sample by sample, in order (first the peaks' lower bounds at the samples where each signal peaks,
on the 64 best, then the exact peaks on the K best left); where all fail and more remain, deeper
passes check 256, 2048, ... up to every candidate in order, so the answer is the exact argmin,
not a heuristic. The winners are
re-evaluated by ``model.evaluate_drive`` in float64 (``evaluate_winners``).

With ``ModelOptions.thermal_limit`` the winding temperature limit replaces the RMS-current one
(as in ``model.drive_feasible``): the steady winding temperature is a closed form of the stride's
⟨I²⟩ (``motor.winding_temperature``), which the quadratic form gives per candidate, so it is a
per-configuration check like the RMS limit; drives whose thermal resistance is unknown keep the
RMS limit. ``cell_metrics`` re-evaluates every (drive, stage ratio) optimum in float64 (what a
drive file stores, ``workflows.sweep_drives_to``).
"""

from __future__ import annotations

import dataclasses
import functools
import math
import time
from collections.abc import Callable

import jax
import jax.numpy as jnp
import numpy as np

from ankle_jax import quantities
from ankle_jax.physics import model, motor as motor_mod, springs
from ankle_jax._precision import in_float64
from ankle_jax.errors import InputError
from ankle_jax.physics.gait import Gait
from ankle_jax.physics import gaitset as gaitset_mod
from ankle_jax.physics.gaitset import GaitSet
from ankle_jax.physics.mgdb import MgdbCatalog
from ankle_jax.space import DRIVE_OBJECTIVES as OBJECTIVES



_PAIRS = [(i, j) for i in range(4) for j in range(i, 4)]  # the 10 products of the quadratic form


def _smooth(options) -> bool:
    """The smooth efficiency switch of eq. (5) (``switch_width`` > 0), where it applies."""
    return options.switch_width > 0 and not options.constant_efficiency


def _config_terms(compliance, k_p, theta, angle, torque, options, stage_efficiency=1.0):
    """Per configuration: Gram terms, the samples of s and ṡ, and the per-configuration constants.

    With the smooth switch ``tp2`` and ``tpmax`` are the mean square and peak of the gearbox output
    torque C_s·T_l (r_s = 1), C_s the final stage's factor of eq. (5) at ``stage_efficiency`` (one
    for every drive of a sweep), and ``tm2``, ``tmmax`` zero."""
    load = springs.load_torque(torque, angle, k_p, theta, kind=options.parallel, smoothing=options.smoothing)
    kin = springs.gearbox_kinematics(load, angle, compliance)
    w1, w2, w3 = kin[0], kin[1], kin[2]
    power = load[0] * w1
    if _smooth(options):  # C·T_l = C̄·T_l + ΔC·tanh(P/w)·T_l, and likewise Ṫ_l (C held, as motor.drive)
        tanh = jnp.tanh(power / options.switch_width)
        tp, tm, tp1, tm1 = load[0], tanh * load[0], load[1], tanh * load[1]
        out = motor_mod.gearbox_output_torque(load[0], power, 1.0, stage_efficiency,
                                              switch_width=options.switch_width)
        zero = jnp.zeros((), w1.dtype)
        gb = dict(tp2=jnp.mean(out * out), tm2=zero, tpmax=jnp.max(jnp.abs(out)), tmmax=zero)
    else:
        drv = motor_mod.driving(power)
        if options.constant_efficiency:
            drv = jnp.ones_like(drv)
        tp, tm = jnp.where(drv, load[0], 0.0), jnp.where(drv, 0.0, load[0])
        tp1, tm1 = jnp.where(drv, load[1], 0.0), jnp.where(drv, 0.0, load[1])
        gb = dict(tp2=jnp.mean(tp * tp), tm2=jnp.mean(tm * tm), tpmax=jnp.max(jnp.abs(tp)), tmmax=jnp.max(jnp.abs(tm)))
    s = jnp.stack([w2, w1, tp, tm])
    samples = jnp.stack([w2, w1, tp, tm, w3, tp1, tm1])
    reps = jnp.concatenate([jnp.argmax(jnp.abs(samples), axis=1), jnp.argmax(jnp.abs(load[0]))[None]])
    gram = jnp.stack([jnp.sum(s[i] * s[j]) for i, j in _PAIRS])
    return dict(
        gram=gram, g=jnp.sum(w1[None, :] * s, axis=1), w1sq=jnp.sum(w1 * w1),
        wmax=jnp.max(jnp.abs(w1)), **gb,
        spring_kg=springs.spring_mass(load[0], torque[0], compliance, k_p),
        pm_peak=jnp.max(jnp.abs(load[0] * w1)), em_abs=jnp.sum(jnp.abs(load[0] * w1)),
        samples=samples,
        reps=samples[:, reps],  # (7, R): the samples where each signal peaks, for the peaks' lower bounds
    )


@dataclasses.dataclass(frozen=True)
class DriveArrays:
    """Per-drive parameters (D,) for the sweep, from ``MgdbCatalog.drives``."""

    k_t: np.ndarray
    R: np.ndarray
    L: np.ndarray
    J: np.ndarray
    nu: np.ndarray
    eta: np.ndarray
    speed_max: np.ndarray
    i_cont: np.ndarray
    i_max: np.ndarray
    r_g: np.ndarray
    gb_cont: np.ndarray
    gb_int: np.ndarray
    mass: np.ndarray
    eta_s: np.ndarray
    rth: np.ndarray  # winding-to-ambient thermal resistance, K/W (nan = unknown)

    @classmethod
    def of(cls, catalog: MgdbCatalog, pairs, stage_efficiency: float, driver_current: float) -> "DriveArrays":
        m, g = catalog.drives(pairs, stage_efficiency=stage_efficiency)
        return cls(k_t=m.k_t, R=m.R, L=m.L, J=m.J_m + m.J_tr, nu=m.nu, eta=m.eta_tr, speed_max=m.speed_max,
                   i_cont=m.torque_cont / m.k_t, i_max=np.minimum(m.current_max, driver_current),
                   r_g=g.gearbox_ratio, gb_cont=g.gearbox_torque_cont, gb_int=g.gearbox_torque_int, mass=g.mass,
                   eta_s=g.stage_efficiency, rth=g.thermal_resistance)

    def take(self, idx) -> "DriveArrays":
        return DriveArrays(**{f.name: getattr(self, f.name)[idx] for f in dataclasses.fields(self)})


def _coeffs(d, n, options):
    """c of k_t·I = c·s, (Dc, S, 4); with the smooth switch (C̄/n, ΔC/n) on (T_l, tanh(P/w)·T_l)."""
    eta = d["eta"][:, None]
    if _smooth(options):
        third, last = 0.5 * (1.0 / eta + eta) / n, 0.5 * (1.0 / eta - eta) / n
    else:
        third, last = 1.0 / (eta * n), 1.0 / (eta * n) if options.constant_efficiency else eta / n
    return jnp.stack([n * d["J"][:, None], n * d["nu"][:, None], third, last], axis=-1)


def _bounds_ok(c, n, d, reps, options, cand=False):
    """|I| ≤ I_max and |U| ≤ U_max at the representative samples (necessary for the peak limits).

    c (Dc, S, 4), n (Dc, S); reps: (C, 7, R), s at the samples where each signal peaks, or with
    ``cand`` the candidates' (Dc, S, K, 7, R). Returns (Dc, S, C or K).
    """
    ex = (slice(None), None, None, None)  # a drive parameter to (Dc, 1, 1, 1)
    kt = d["k_t"][ex]
    rate_s = jnp.stack([reps[..., 4, :], reps[..., 0, :], reps[..., 5, :], reps[..., 6, :]], axis=-2)
    spec = "dsi,dskir->dskr" if cand else "dsi,kir->dskr"
    cur = jnp.einsum(spec, c, reps[..., :4, :]) / kt
    rate = jnp.einsum(spec, c, rate_s) / kt
    w1 = reps[..., 1, :] if cand else reps[None, None, :, 1, :]
    volt = d["L"][ex] * rate + d["R"][ex] * cur + kt * n[:, :, None, None] * w1
    return (jnp.max(jnp.abs(cur), axis=-1) <= d["i_max"][:, None, None]) & \
        (jnp.max(jnp.abs(volt), axis=-1) <= options.u_max)


def _chunk_fn(terms, stage, conds, options, objective, energy_cap, K, *, dense=False, Kp=64, group_size=None):
    """jit: (a chunk of drives, a group of configurations) -> (objective, candidate config indices) of
    the K best per (drive, stage), and how many candidates are left beyond them (the deeper check's
    trigger).

    ``terms``: per condition (leading axis) and configuration; ``conds``: the conditions' (dt,
    samples, weight). Limits hold in every condition; the energy is Σ w_c·E_c (one condition: E
    itself) and the spring mass the largest over conditions. The group (``group_size`` config
    indices, an argument; None: every configuration) is what one reduction runs over: the
    indices returned are into every configuration, the front's cells into the group's.
    """
    constant, smooth = options.constant_efficiency, _smooth(options)
    C = terms["gram"].shape[1] if group_size is None else group_size
    Kp = max(K, min(Kp, C))

    def phase1(d, group=None):
        take = (lambda v: v) if group is None else (lambda v: jnp.take(v, group, axis=0))  # noqa: E731
        glob = (lambda i: i) if group is None else (lambda i: group[i])  # noqa: E731
        per = [{k: take(v[c]) for k, v in terms.items()} for c in range(len(conds))]
        cfgs = [{k: v[None, None, :] for k, v in t.items() if v.ndim == 1} for t in per]  # (1, 1, C) each
        n = d["r_g"][:, None] * stage[None, :]  # (Dc, S)
        c = _coeffs(d, n, options)
        prods = jnp.stack([c[..., i] * c[..., j] * (1.0 if i == j else 2.0) for i, j in _PAIRS], axis=-1)
        kt2 = (d["k_t"] * d["k_t"])[:, None, None]
        rs = stage[None, :, None]
        a_plus = 1.0 if smooth else 1.0 / d["eta_s"][:, None, None]  # smooth: the terms hold C_s·T_l
        a_minus = a_plus if constant or smooth else d["eta_s"][:, None, None]
        energy = spring = ok = None
        each = []  # every condition's energy, for an objective of the worst or one condition
        for (dt, nsamp, w), t, cfg in zip(conds, per, cfgs):
            quad = jnp.einsum("dsp,cp->dsc", prods, t["gram"])  # cᵀGc (Dc, S, C)
            lin = jnp.einsum("dsi,ci->dsc", c, t["g"])
            e = dt * (d["R"][:, None, None] / kt2 * quad + n[..., None] * lin)
            each.append(e)
            i2 = quad / (nsamp * kt2)
            gb_rms2 = (cfg["tp2"] * a_plus * a_plus + cfg["tm2"] * a_minus * a_minus) / (rs * rs)
            gb_peak = jnp.maximum(cfg["tpmax"] * a_plus, cfg["tmmax"] * a_minus) / rs
            rms_ok = i2 <= jnp.square(d["i_cont"])[:, None, None]
            if options.thermal_limit:  # the winding temperature in place of the RMS current (model.drive_feasible)
                rth = d["rth"][:, None, None]
                temp = motor_mod.winding_temperature(i2, d["R"][:, None, None], rth, options.ambient_C)
                heat = (temp - options.ambient_C) / (options.max_winding_C - options.ambient_C) <= 1.0
                rms_ok = jnp.where(jnp.isnan(rth), rms_ok, heat)
            ok_c = ((n[..., None] * cfg["wmax"] <= d["speed_max"][:, None, None])
                    & rms_ok
                    & (i2 <= jnp.square(d["i_max"])[:, None, None])  # RMS ≤ peak: necessary for the peak limit
                    & (gb_rms2 <= jnp.square(d["gb_cont"])[:, None, None]) & (gb_peak <= d["gb_int"][:, None, None]))
            if len(conds) == 1:  # one gait: its own energy, unweighted
                energy, spring, ok = e, cfg["spring_kg"], ok_c
            else:
                energy = w * e if energy is None else energy + w * e
                spring = cfg["spring_kg"] if spring is None else jnp.maximum(spring, cfg["spring_kg"])
                ok = ok_c if ok is None else ok & ok_c
        ok = ok & (energy <= energy_cap)
        mass = d["mass"][:, None, None] + spring
        if objective == "E_elec_J_worst":
            obj = functools.reduce(jnp.maximum, each)
        elif "@" in objective:  # "E_elec_J@<condition index>"
            obj = each[int(objective.partition("@")[2])]
        else:
            obj = mass if objective == "actuator_mass_kg" else energy  # a front's order too
        ok = ok & jnp.isfinite(obj)
        if objective == "front":  # every cell's energy and mass, within the bounds of the peaks
            ok = ok & jnp.isfinite(energy) & jnp.isfinite(mass)
            for t in per:
                ok = ok & _bounds_ok(c, n, d, t["reps"], options)
            return energy, jnp.broadcast_to(mass, energy.shape), ok
        if dense:  # the peaks' lower bounds on every cell
            for t in per:
                ok = ok & _bounds_ok(c, n, d, t["reps"], options)  # reps (C, 7, R)
            neg, idx = jax.lax.top_k(-jnp.where(ok, obj, jnp.inf), K)
            return -neg, glob(idx), jnp.sum(ok, axis=-1)
        # the Kp best by the objective, then the peaks' lower bounds on those, then the K best left
        neg1, idx1 = jax.lax.top_k(-jnp.where(ok, obj, jnp.inf), Kp)
        alive = jnp.isfinite(neg1)
        for t in per:
            alive = alive & _bounds_ok(c, n, d, t["reps"][idx1], options, cand=True)
        neg2, pos = jax.lax.top_k(jnp.where(alive, neg1, -jnp.inf), K)
        n_ok = jnp.sum(ok, axis=-1)
        more = jnp.where(n_ok > Kp, C, jnp.sum(alive, axis=-1))  # candidates beyond the K returned
        return -neg2, glob(jnp.take_along_axis(idx1, pos, axis=-1)), more

    return jax.jit(phase1)


def _peaks_fn(samples, stage, options):
    """jit: drives (Dc,) × stage (S) × candidates (Dc, S, K) -> peak-limit pass flags (Dc, S, K), in
    every condition (``samples``: (conditions, C, 7, N))."""

    def check(d, idx):
        n = d["r_g"][:, None] * stage[None, :]
        c = _coeffs(d, n, options)  # (Dc, S, 4); k_t·İ has the same on (θ⃛_g, θ̈_g, Ṫ_l⁺, Ṫ_l⁻)
        c1 = c

        def one(ik):
            ok = None
            for k in range(samples.shape[0]):
                sm = samples[k][ik]  # (Dc, S, 7, N)
                kti = jnp.einsum("dsi,dsin->dsn", c, sm[:, :, :4])
                ktdi = jnp.einsum("dsi,dsin->dsn", c1,
                                  jnp.stack([sm[:, :, 4], sm[:, :, 0], sm[:, :, 5], sm[:, :, 6]], 2))
                kt = d["k_t"][:, None, None]
                cur = kti / kt
                volt = d["L"][:, None, None] * ktdi / kt + d["R"][:, None, None] * cur + kt * n[..., None] * sm[:, :, 1]
                ok_k = ((jnp.max(jnp.abs(cur), axis=-1) <= d["i_max"][:, None])
                        & (jnp.max(jnp.abs(volt), axis=-1) <= options.u_max))
                ok = ok_k if ok is None else ok & ok_k
            return ok

        return jnp.moveaxis(jax.lax.map(one, jnp.moveaxis(idx, -1, 0)), 0, -1)

    return jax.jit(check)


@dataclasses.dataclass(frozen=True)
class DriveSweep:
    """Per drive and stage ratio: the best spring configuration (-1: none feasible) and its objective."""

    pairs: tuple[tuple[str, str], ...]
    stage_ratios: np.ndarray
    configs: dict[str, np.ndarray]
    objective: str
    best_config: np.ndarray  # (D, S) int; (D, S, G) where the sweep kept spring axes (``config_groups``)
    best_value: np.ndarray  # as best_config, inf where none is feasible
    seconds: float
    cells: int
    timing: dict = dataclasses.field(default_factory=dict)  # main pass, deeper checks (seconds, cells)
    conditions: tuple[str, ...] = ()  # a gait set's condition names (best_value: J per day); () one gait
    weights: tuple[float, ...] = ()  # strides per day of each condition
    front: np.ndarray | None = None  # keep="front": (D, S, F) config indices on the (E, mass) front, -1 padded
    front_truncated: np.ndarray | None = None  # (D, S) the front had more than F points (the F lowest-E kept)

    @property
    def labels(self) -> tuple[str, ...]:
        return tuple(f"{m}+{g}" for m, g in self.pairs)

    def per_drive(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(best stage index, config index, value) per drive (D,): the best over the stage ratios (and
        the kept spring axes' groups, where the sweep kept some)."""
        D = len(self.pairs)
        v, c = self.best_value.reshape(D, -1), self.best_config.reshape(D, -1)
        j = np.argmin(v, axis=1)
        rows = np.arange(D)
        return j // (v.shape[1] // len(self.stage_ratios)), c[rows, j], v[rows, j]


@in_float64
def _terms(configs, gaits, options, stage_efficiency=1.0):
    """Every configuration's terms in every condition, (conditions, C, ...) each."""
    comp = np.where(np.isinf(configs["k_s"]), 0.0, 1.0 / configs["k_s"])
    f = jax.jit(jax.vmap(functools.partial(_config_terms, options=options, stage_efficiency=stage_efficiency),
                         in_axes=(0, 0, 0, None, None)))
    per = [f(jnp.asarray(comp), jnp.asarray(configs["k_p"]), jnp.asarray(np.deg2rad(configs["theta_eq_deg"])),
             jnp.asarray(g.angle), jnp.asarray(g.torque)) for g in gaits]
    return {k: np.stack([np.asarray(p[k]) for p in per]) for k in per[0]}


def _conditions(gait: Gait | GaitSet) -> tuple[list[Gait], tuple[str, ...], tuple[float, ...]]:
    """One gait, or a gait set's strides, names and weights (one sample count in every condition)."""
    if isinstance(gait, Gait):
        return [gait], (), ()
    gaits = [c.gait for c in gait.conditions]
    if len({g.samples for g in gaits}) != 1:
        raise InputError("conditions", "every condition of a set swept over catalog drives needs the same number "
                                       f"of samples, got {sorted({g.samples for g in gaits})}")
    return gaits, tuple(gait.names), tuple(float(w) for w in gait.weights)


#: Bytes per (drive of a chunk, stage ratio) and spring configuration of the main pass (about 16
#: float32 arrays of that shape), and per candidate (up to 64) of the peaks' lower bounds (7 signals
#: at 8 samples, float32, a few copies: 72 GB measured for 64 drives x 10^6 stage ratios x 2); per
#: (configuration, sample) of the configuration terms (float64 signals while computed).
BYTES_PER_DRIVE_CELL = 64
BYTES_PER_CANDIDATE = 1120
BYTES_PER_CONFIG_SAMPLE = 320


def estimate(n_drives: int, n_stage: int, n_configs: int, samples: int, chunk: int = 64, *, conditions: int = 1,
             front: int = 0, every: bool = False):
    """``grid.estimate``'s ``Estimate`` of a drive sweep: the drive file's bytes (about 45 float64 values
    per (drive, stage ratio) and condition, each of ``front`` points where fronts are kept), the peak
    memory of one chunk and the time (``sweep_seconds``), from the sizes alone (``samples``: summed
    over the conditions).

    The computation is per (drive, stage ratio) whatever is kept: the conditions and front points
    count in the bytes stored, not in the passes' memory. A front's slots without a point are not
    stored (chunks of nothing but the fill value), so the file is expected at one point per (drive,
    stage ratio); every slot filled is the bound (``bound_bytes``, which the summary states).
    ``every``: no reduction, every design stored and evaluated in float64, a chunk's designs held
    at once."""
    from ankle_jax.engine.grid._estimate import BASE_MEMORY, Estimate

    if every:
        designs = n_drives * n_stage * n_configs
        raw = designs * 45 * 8 * conditions
        memory = int(BASE_MEMORY + 2 * min(chunk, n_drives) * n_stage * n_configs * 45 * 8 * conditions)
        seconds = sweep_seconds(n_drives, n_stage, n_configs, samples, conditions, chunk, "all")
        return Estimate(designs * conditions, designs, -(-n_drives // chunk), raw, raw, memory, seconds, 0)

    cells = n_drives * n_stage * n_configs * conditions
    per_cell = 45 * 8 * conditions
    configs = n_configs * 3 * 8
    raw = n_drives * n_stage * per_cell + configs
    memory = int(BASE_MEMORY + chunk * n_stage * (n_configs * BYTES_PER_DRIVE_CELL  # chunks are padded
                                                  + min(64, n_configs) * BYTES_PER_CANDIDATE
                                                  + max(front, 1) * per_cell)  # the chunk's stored arrays
                 + n_configs * samples * BYTES_PER_CONFIG_SAMPLE)
    bound = n_drives * n_stage * front * per_cell + configs if front else 0
    seconds = sweep_seconds(n_drives, n_stage, n_configs, samples, conditions, chunk, "front" if front else "argmin")
    return Estimate(cells, n_drives * n_stage * max(front, 1), -(-n_drives // chunk), raw, raw, memory, seconds,
                    bound)


#: Seconds of a drive sweep on 2 CPU cores, measured from 12 designs to 6.7e9, and 3e8 designs x 7
#: conditions (within about ±15 %, a 1 kg-motor day +2 %, ``benchmarks/README.md``): compilation; the
#: configuration terms (per configuration and sample of every condition, float64); then the larger of
#: the designs' cost (per design and condition: the argmin's, or keeping fronts) and the chunks' (per
#: chunk, and per chunk and stage ratio: the peaks' candidates, the float64 re-evaluation of the optima).
COMPILE_SECONDS = 4.0
SECONDS_PER_CONFIG_SAMPLE = 3.8e-6
SECONDS_PER_DESIGN = {"argmin": 5e-8, "front": 1e-7}
#: Seconds per design and stride sample of the float64 evaluation that stores every design (4.9e4
#: designs/s at 1,000 samples on 2 cores)
SECONDS_PER_DESIGN_SAMPLE_F64 = 2.1e-8
SECONDS_PER_CHUNK = 0.015
SECONDS_PER_CHUNK_STAGE = 0.0045


def sweep_seconds(n_drives: int, n_stage: int, n_configs: int, samples: int, conditions: int = 1, chunk: int = 64,
                  keep: str = "argmin") -> float:
    """The estimated seconds of a drive sweep on 2 CPU cores (``samples``: summed over the conditions)."""
    if keep == "all":  # no configuration terms: every design through the float64 model
        return COMPILE_SECONDS + n_drives * n_stage * n_configs * samples * SECONDS_PER_DESIGN_SAMPLE_F64
    designs = n_drives * n_stage * n_configs * conditions * SECONDS_PER_DESIGN[keep]
    chunks = -(-n_drives // chunk) * (SECONDS_PER_CHUNK + SECONDS_PER_CHUNK_STAGE * n_stage)
    return COMPILE_SECONDS + n_configs * samples * SECONDS_PER_CONFIG_SAMPLE + max(designs, chunks)


@dataclasses.dataclass
class DrivePlan:
    """What every block of a drive sweep needs, built once per process (``drive_plan``): the
    drives' parameters, the configurations' terms and the jitted passes. ``drive_block(plan, b)``
    is then a pure function of the block id (no file, no state but ``timing``)."""

    drives: DriveArrays
    terms: dict
    samples: object
    conds: list
    stage: np.ndarray
    p1: object
    p2: object
    n_drives: int
    chunk: int
    K: int
    dtype: object
    options: model.ModelOptions
    objective: str
    energy_cap: float
    keep: str
    front_size: int
    timing: dict  # main pass, deeper checks (seconds, cells), summed over the blocks computed here
    groups: np.ndarray | None = None  # (G, Cr) config indices reduced over together; None: all of them

    @property
    def n_blocks(self) -> int:
        return -(-self.n_drives // self.chunk)


def config_groups(spring_axes: dict, kept) -> np.ndarray | None:
    """The configurations one reduction runs over, (G, Cr) indices into the product of the spring axes
    swept (``spring_axes``: name -> values; the product in k_s, k_p, theta_eq_deg order, an axis not
    swept one value, as ``space.spring_configs`` lists them): one row per value of the ``kept`` axes
    (G = their product, in the product's order), the reduced axes' values along it. None where
    nothing is kept (every configuration one group)."""
    if not kept:
        return None
    sizes = {a: len(spring_axes.get(a, [0])) for a in ("k_s", "k_p", "theta_eq_deg")}
    names = list(sizes)
    idx = np.arange(math.prod(sizes.values())).reshape(tuple(sizes.values()))
    kept_at = [names.index(k) for k in names if k in kept]
    moved = np.moveaxis(idx, kept_at, list(range(len(kept_at))))
    G = math.prod(sizes[names[i]] for i in kept_at)
    return moved.reshape(G, -1)


#: What a drive sweep keeps per drive and stage ratio: the optimum over the springs, the (energy,
#: mass) front over them, or every design (no reduction: each evaluated in float64).
KEEP = ("argmin", "front", "all")


def check_drive_sweep(stage_ratios, *, objective: str = "E_elec_J", keep: str = "argmin",
                      names: tuple[str, ...] | None = None) -> np.ndarray:
    """The arguments of a drive sweep that are checked before any work; the stage ratios as an array.
    ``names``: the conditions of a gait set, for an objective of its worst condition or one condition's
    (``engine_objective``)."""
    if objective not in OBJECTIVES:
        engine_objective(objective, names or (), keep)
    if keep not in KEEP:
        raise InputError("keep", f"one of {', '.join(KEEP)}, got {keep!r}")
    stage = np.asarray(stage_ratios, float)
    if stage.ndim != 1 or not len(stage) or not np.all(np.isfinite(stage) & (stage > 0)):
        raise InputError("stage_ratio", "must be a non-empty list of finite ratios > 0")
    return stage


def engine_objective(objective: str, names: tuple[str, ...], keep: str = "argmin") -> str:
    """What the passes minimize: ``E_elec_J`` (over a set the day's Σ w_c·E_c), ``actuator_mass_kg``, or
    over a gait set of ``names`` the energy per stride of its worst condition (``E_elec_J_worst``) or of
    one (``E_elec_J@<name>``, which the passes read as its index)."""
    if objective in OBJECTIVES:
        return objective
    metric, cond = quantities.per_condition(objective) or (None, None)
    if metric != "E_elec_J" or not names:
        raise InputError("objective", f"one of {', '.join(OBJECTIVES)}, or over a gait set E_elec_J_worst or "
                                      f"E_elec_J@<condition>, got {objective!r}")
    if keep != "argmin":
        raise InputError("objective", f"{objective} is an optimum's objective (the front and every design stored "
                                      "are kept whatever it is)")
    if cond is not None and cond not in names:
        raise InputError("objective", f"{cond!r} is not a condition of the set ({', '.join(names)})")
    return "E_elec_J_worst" if cond is None else f"E_elec_J@{names.index(cond)}"


def drive_plan(catalog: MgdbCatalog, pairs, stage_ratios, configs: dict, gait: Gait | GaitSet,
               options: model.ModelOptions = model.ModelOptions(), *, objective: str = "E_elec_J",
               energy_cap: float = math.inf, stage_efficiency: float = 1.0, chunk: int = 64, K: int = 8,
               dtype=jnp.float32, force: bool = False, timing: dict | None = None, keep: str = "argmin",
               front_size: int = 32, groups=None) -> DrivePlan:
    """The ``DrivePlan`` of a drive sweep (arguments as ``drive_blocks``). Sizes whose chunk would not
    fit the available memory are refused before any work (one line; ``force`` skips the check)."""
    from ankle_jax.engine.grid._estimate import _size, available_memory

    gaits, names, weights = _conditions(gait)
    stage = check_drive_sweep(stage_ratios, objective=objective, keep=keep, names=names)
    if keep == "all":  # no reduction to plan: each design is evaluated in float64 as it is stored
        raise InputError("keep", "'all' stores every design: sweep to a drive file (workflows.sweep_drives_to)")
    pairs = tuple(pairs)
    objective = engine_objective(objective, names, keep)
    C, S, D = len(configs["k_s"]), len(stage), len(pairs)
    groups = None if groups is None else np.asarray(groups, np.int64)
    G = 1 if groups is None else len(groups)
    est = estimate(D, S * G, C // G, int(gaits[0].samples) * len(gaits), chunk)
    mem = available_memory()
    if not force and mem is not None and est.memory_bytes > mem:
        raise InputError("drives", f"{S} stage ratios x {C} spring configurations x {chunk} drives per chunk "
                                   f"need ~{_size(est.memory_bytes)} of memory but {_size(mem)} is available; use "
                                   "fewer stage ratios or spring values (or --force to try anyway)")
    timing = {} if timing is None else timing
    timing.update(main_s=0.0, deeper_s=0.0, deeper_cells=0)
    t0 = time.perf_counter()
    drives = DriveArrays.of(catalog, pairs, stage_efficiency, options.driver_current)
    terms = {k: jnp.asarray(v, dtype) for k, v in _terms(configs, gaits, options, stage_efficiency).items()}
    samples = terms.pop("samples")
    conds = [(jnp.asarray(g.dt, dtype), float(g.samples), w) for g, w in zip(gaits, weights or (1.0,))]
    K = min(K, C // G)
    st = jnp.asarray(stage, dtype)
    p1 = _chunk_fn(terms, st, conds, options, "front" if keep == "front" else objective, energy_cap, K,
                   group_size=None if groups is None else groups.shape[1])
    p2 = _peaks_fn(samples, st, options)
    timing["main_s"] += time.perf_counter() - t0
    return DrivePlan(drives, terms, samples, conds, stage, p1, p2, D, chunk, K, dtype, options, objective,
                     energy_cap, keep, front_size, timing, groups)


def drive_block(plan: DrivePlan, b: int) -> dict:
    """One block of ``plan.chunk`` drives, final (its deeper checks done): ``best_config`` (d, S)
    int64 and ``best_value`` (d, S); with ``keep="front"`` also ``front`` (d, S, front_size) and
    ``front_truncated`` (d, S) (``_front_block``). Where the plan has ``groups``, each array has a
    group axis after S: one reduction per group of configurations."""
    chunk, D = plan.chunk, plan.n_drives
    start = int(b) * chunk
    m = min(chunk, D - start)
    idx = np.minimum(np.arange(start, start + chunk), D - 1)
    dc = {f.name: jnp.asarray(getattr(plan.drives, f.name)[idx], plan.dtype) for f in dataclasses.fields(plan.drives)}
    if plan.groups is None:
        return _reduce_block(plan, dc, start, m, None)
    outs = [_reduce_block(plan, dc, start, m, jnp.asarray(g)) for g in plan.groups]
    return {k: np.stack([o[k] for o in outs], axis=2) for k in outs[0]}


def _reduce_block(plan: DrivePlan, dc: dict, start: int, m: int, group) -> dict:
    """``drive_block``'s arrays for the block's drives ``dc`` over one group of configurations (None:
    every configuration)."""
    timing, chunk, S = plan.timing, plan.chunk, len(plan.stage)
    drives, p1, p2, K, dtype = plan.drives, plan.p1, plan.p2, plan.K, plan.dtype
    t1 = time.perf_counter()
    if plan.keep == "front":
        out = _front_block(p1, p2, dc, m, plan.front_size, group)
        timing["main_s"] += time.perf_counter() - t1
        return out
    best_c = np.full((m, S), -1, dtype=np.int64)
    best_v = np.full((m, S), np.inf)
    vals, cand, n_ok = p1(dc, group)
    passed = np.asarray(p2(dc, cand))
    vals, cand, n_ok = np.asarray(vals), np.asarray(cand), np.asarray(n_ok)
    finite = np.isfinite(vals) & passed
    first = np.argmax(finite, axis=-1)
    hit = finite.any(axis=-1)
    rows, cols = np.nonzero(hit[:m])
    best_c[rows, cols] = cand[rows, cols, first[rows, cols]]
    best_v[rows, cols] = vals[rows, cols, first[rows, cols]]
    more = (~hit[:m]) & (n_ok[:m] > K)  # all K failed the peaks and more candidates remain
    unresolved = [(int(r), int(s_)) for r, s_ in zip(*np.nonzero(more))]
    t2 = time.perf_counter()
    timing["main_s"] += t2 - t1
    if unresolved:
        _resolve(unresolved, drives.take(np.arange(start, start + m)), plan.terms, plan.samples, plan.stage,
                 plan.conds, plan.options, plan.objective, plan.energy_cap, dtype, K, min(chunk, 16), best_c, best_v,
                 group)
        timing["deeper_cells"] += len(unresolved)
    timing["deeper_s"] += time.perf_counter() - t2
    return {"best_config": best_c, "best_value": best_v}


def drive_blocks(catalog: MgdbCatalog, pairs, stage_ratios, configs: dict, gait: Gait | GaitSet,
                 options: model.ModelOptions = model.ModelOptions(), *, objective: str = "E_elec_J",
                 energy_cap: float = math.inf, stage_efficiency: float = 1.0, chunk: int = 64, K: int = 8,
                 dtype=jnp.float32, blocks=None, force: bool = False, timing: dict | None = None,
                 keep: str = "argmin", front_size: int = 32, groups=None):
    """The reduced sweep of the module note, one block of ``chunk`` drives at a time: yields
    (block id, arrays) for each block of ``blocks`` (default all), each final (``drive_block`` of
    ``drive_plan``). Sizes whose chunk would not fit the available memory are refused before any
    work (one line; ``force`` skips the check).

    Over a gait set the design must be within every limit in every condition; ``E_elec_J`` is
    then the day's Σ w_c·E_c (J per day; ``energy_cap`` likewise) and the actuator mass takes the
    largest spring mass over the conditions.
    """
    plan = drive_plan(catalog, pairs, stage_ratios, configs, gait, options, objective=objective,
                      energy_cap=energy_cap, stage_efficiency=stage_efficiency, chunk=chunk, K=K, dtype=dtype,
                      force=force, timing=timing, keep=keep, front_size=front_size, groups=groups)
    for b in (range(plan.n_blocks) if blocks is None else blocks):
        yield int(b), drive_block(plan, b)


def sweep_drives(catalog: MgdbCatalog, pairs, stage_ratios, configs: dict, gait: Gait | GaitSet,
                 options: model.ModelOptions = model.ModelOptions(), *, objective: str = "E_elec_J",
                 energy_cap: float = math.inf, stage_efficiency: float = 1.0, chunk: int = 64, K: int = 8,
                 dtype=jnp.float32, progress: Callable[[int, int], None] | None = None,
                 force: bool = False, keep: str = "argmin", front_size: int = 32, groups=None) -> DriveSweep:
    """The reduced sweep of the module note, in memory (``drive_blocks`` assembled);
    ``progress(done_cells, total_cells)`` after each chunk.

    ``keep="front"``: per drive and stage ratio, every feasible spring configuration on the
    (energy, actuator mass) front instead of one optimum (``DriveSweep.front``; exact, see
    ``_front_block``); ``best_config`` is then its lowest-energy point.
    """
    pairs = tuple(pairs)
    stage = np.asarray(stage_ratios, float)
    _, names, weights = _conditions(gait)
    t0 = time.perf_counter()
    D, S, C = len(pairs), len(stage), len(configs["k_s"])
    cell = (D, S) if groups is None else (D, S, len(groups))
    out = {"best_config": np.full(cell, -1, dtype=np.int64), "best_value": np.full(cell, np.inf)}
    if keep == "front":
        out |= {"front": np.full(cell + (front_size,), -1, dtype=np.int64), "front_truncated": np.zeros(cell, bool)}
    timing: dict = {}
    for b, arrays in drive_blocks(catalog, pairs, stage, configs, gait, options, objective=objective,
                                  energy_cap=energy_cap, stage_efficiency=stage_efficiency, chunk=chunk, K=K,
                                  dtype=dtype, force=force, timing=timing, keep=keep, front_size=front_size,
                                  groups=groups):
        for k, v in arrays.items():
            out[k][b * chunk:b * chunk + len(v)] = v
        if progress is not None:
            progress(min((b + 1) * chunk, D) * S * C, D * S * C)
    return DriveSweep(pairs, stage, configs, objective, out["best_config"], out["best_value"],
                      time.perf_counter() - t0, D * S * C, timing, names, weights, out.get("front"),
                      out.get("front_truncated"))


def _front_block(p1, p2, dc, m: int, F: int, group=None) -> dict:
    """One block's (energy, actuator mass) front per (drive, stage), exactly (``keep="front"``).

    In order of energy (then mass, then index), a feasible design is on the front iff its mass is
    below that of every feasible design before it. So the peaks are checked in waves, in that
    order, and only for the candidates lighter than the lightest design already found feasible
    (the others are dominated whatever their peaks); candidates outside the closed-form limits or
    the peaks' lower bounds are infeasible without a check.
    """
    B = 4  # candidates checked per cell and wave
    energy, mass, ok = (np.asarray(x) for x in p1(dc, group))  # (Dc, S, C): C the group's
    glob = (lambda i: i) if group is None else (lambda i: np.asarray(group)[i])  # noqa: E731
    C = energy.shape[-1]
    order = np.lexsort((np.broadcast_to(np.arange(C), energy.shape), mass, energy), axis=-1)
    m_o, ok_o = (np.take_along_axis(a, order, -1) for a in (mass, ok))
    state = np.zeros(energy.shape, np.int8)  # in energy order: 0 unknown, 1 feasible, -1 not / dominated

    def lighter_than_before():
        run = np.minimum.accumulate(np.where(state == 1, m_o, np.inf), axis=-1)
        before = np.concatenate([np.full(energy.shape[:2] + (1,), np.inf), run[..., :-1]], axis=-1)
        return m_o < before

    state[~ok_o] = -1
    while True:
        state[(state == 0) & ~lighter_than_before()] = -1  # dominated by a feasible design before it
        todo = state == 0
        if not todo.any():
            break
        pick = todo & (np.cumsum(todo, axis=-1) <= B)  # the next B unknown candidates of each cell, in order
        slots = np.argsort(~pick, axis=-1, kind="stable")[..., :B]  # their positions (padded)
        valid = np.take_along_axis(pick, slots, -1)
        passed = np.asarray(p2(dc, jnp.asarray(glob(np.take_along_axis(order, slots, -1)))))
        np.put_along_axis(state, slots, np.where(valid, np.where(passed, 1, -1),
                                                 np.take_along_axis(state, slots, -1)), -1)
    on = (state == 1) & lighter_than_before()
    count = on.sum(-1)[:m]
    slots = np.argsort(~on, axis=-1, kind="stable")[:m, :, :F]
    kept = np.where(np.take_along_axis(on[:m], slots, -1), np.take_along_axis(order[:m], slots, -1), -1)
    front = np.full(kept.shape[:2] + (F,), -1, dtype=np.int64)
    front[..., :kept.shape[-1]] = kept  # into the group's configurations here
    first = front[..., 0]
    best_v = np.where(first >= 0, np.take_along_axis(energy[:m], np.maximum(first, 0)[..., None], -1)[..., 0], np.inf)
    front = np.where(front >= 0, glob(np.maximum(front, 0)), -1)
    return {"best_config": front[..., 0].copy(), "best_value": best_v, "front": front, "front_truncated": count > F}


def _resolve(cells, drives, terms, samples, stage, conds, options, objective, energy_cap, dtype, K, chunk,
             best_c, best_v, group=None):
    """The (drive, stage) cells whose K best candidates all failed the peaks: 256, 2048, ... up to every
    candidate (of the group, where one is given), in order."""
    C = samples.shape[1] if group is None else len(group)
    st = jnp.asarray(stage, dtype)
    p2 = _peaks_fn(samples, st, options)
    todo = set(cells)
    k = K
    while todo and k < C:
        k = min(max(256, 8 * k), C)  # deeper, up to every candidate, in order
        p1 = _chunk_fn(terms, st, conds, options, objective, energy_cap, k, dense=True,
                       group_size=None if group is None else C)
        ds_ = sorted({d for d, _ in todo})
        left = set()
        for start in range(0, len(ds_), chunk):
            part = ds_[start:start + chunk]
            idx = np.asarray(part + [part[-1]] * (chunk - len(part)))
            dc = {f.name: jnp.asarray(getattr(drives, f.name)[idx], dtype) for f in dataclasses.fields(drives)}
            vals, cand, n_ok = (np.asarray(x) for x in p1(dc, group))
            finite = np.isfinite(vals) & np.asarray(p2(dc, cand))
            for j, d in enumerate(part):
                for s in range(len(stage)):
                    if (d, s) not in todo:
                        continue
                    if finite[j, s].any():
                        f = int(np.argmax(finite[j, s]))
                        best_c[d, s], best_v[d, s] = cand[j, s, f], vals[j, s, f]
                    elif n_ok[j, s] > k:
                        left.add((d, s))
        todo = left


@in_float64
def evaluate_winners(catalog: MgdbCatalog, result: DriveSweep, gait: Gait, options: model.ModelOptions,
                     drive_index, *, stage_efficiency: float = 1.0) -> list[dict]:
    """Full float64 metrics (``model.evaluate_drive``) of each drive's best design, for the given drives."""
    s_best, c_best, _ = result.per_drive()
    out = []
    for d in np.atleast_1d(drive_index):
        if c_best[d] < 0:
            continue
        mk, gk = result.pairs[d]
        cfg = {k: float(v[c_best[d]]) for k, v in result.configs.items()}
        out.append({"drive": f"{mk}+{gk}", **evaluate_row(catalog, mk, gk, float(result.stage_ratios[s_best[d]]), cfg,
                                                         gait, options, stage_efficiency=stage_efficiency)})
    return out


@in_float64
def evaluate_row(catalog: MgdbCatalog, motor_key: str, gearbox_key: str, stage_ratio: float, springs_: dict,
                 gait: Gait, options: model.ModelOptions, *, stage_efficiency: float = 1.0) -> dict:
    """One drive design (stage ratio, springs k_s, k_p, theta_eq_deg) by ``model.evaluate_drive`` in
    float64: its keys and name in words (``drive_name``), axes, every metric and drive metric, as a flat
    dict of Python floats."""
    m, g = catalog.drive(motor_key, gearbox_key, stage_efficiency=stage_efficiency)
    cfg = {k: float(springs_[k]) for k in ("k_s", "k_p", "theta_eq_deg")}
    design = model.Design.make(float(g.gearbox_ratio) * stage_ratio, **cfg)
    head = {"motor": motor_key, "gearbox": gearbox_key, "drive_name": catalog.drive_name(motor_key, gearbox_key),
            "stage_ratio": float(stage_ratio), "n": float(design.n), **cfg}
    if isinstance(gait, GaitSet):
        return head | _set_row(gaitset_mod.evaluate_set(design, m, gait, options, gearing=g))
    met, extra = model.evaluate_drive(design, m, g, gait, options)
    return head | {k: float(v) for k, v in met._asdict().items()} | {k: float(v) for k, v in extra._asdict().items()}


def _set_row(sm: gaitset_mod.SetMetrics) -> dict:
    """A drive design over a set, flat: the day's aggregates (J/day; the actuator mass of the day, the
    largest over conditions; the system mass, that and the day's battery cells) and each condition's
    metrics under ``conditions``."""
    per = sm.conditions
    return {"E_elec_weighted_J": sm.E_elec_weighted_J, "E_elec_noregen_weighted_J": sm.E_elec_noregen_weighted_J,
            "feasible": float(sm.feasible), "binding_condition": sm.binding_condition,
            "binding_constraint": sm.binding_constraint,
            "actuator_mass_kg": max(per[n]["actuator_mass_kg"] for n in sm.names),
            "system_mass_kg": max(per[n]["actuator_mass_kg"] for n in sm.names) + sm.battery_mass_kg(),
            "winding_temperature_C": max(per[n]["winding_temperature_C"] for n in sm.names),
            "winding_temperature_ratio": float(np.nanmax([per[n]["winding_temperature_ratio"] for n in sm.names]))
            if any(np.isfinite(per[n]["winding_temperature_ratio"]) for n in sm.names) else float("nan"),
            "conditions": {n: dict(per[n]) for n in sm.names}}


_CELL_CHUNK = 256
#: the float64 re-evaluation of a padded block of cells (one compilation for every block)
_EVAL_CELLS = jax.jit(jax.vmap(model.evaluate_drive, in_axes=(0, 0, 0, None, None)), static_argnums=4)


@in_float64
def cell_metrics(catalog: MgdbCatalog, result: DriveSweep, gait: Gait | GaitSet, options: model.ModelOptions, *,
                 stage_efficiency: float = 1.0, front: bool = False) -> dict[str, np.ndarray]:
    """Every (drive, stage ratio) optimum re-evaluated by ``model.evaluate_drive`` in float64.

    Returns (D, S) arrays: ``n``, the springs (``k_s``, ``k_p``, ``theta_eq_deg``), every
    ``model.Metrics`` and ``model.DriveMetrics`` field (nan where the sweep found no feasible
    design; ``feasible`` and ``valid`` False there). Over a gait set the metrics are
    (conditions, D, S), and the day's aggregates (D, S) join them: ``E_elec_weighted_J`` and
    ``E_elec_noregen_weighted_J`` (J/day), ``feasible_all``, ``actuator_mass_day_kg`` (the
    largest over conditions), ``binding_condition`` (index of the condition with the largest
    constraint ratio; -1 where no design was found) and ``binding_ratio`` (that ratio). With
    ``front`` every point of the sweep's fronts (``DriveSweep.front``) instead: (D, S, F) arrays,
    nan past each front's end.
    """
    return block_cells(catalog, result.pairs, result.stage_ratios, result.configs,
                       result.front if front else result.best_config, gait, options, stage_efficiency=stage_efficiency)


@in_float64
def block_cells(catalog: MgdbCatalog, pairs, stage_ratios, configs, which, gait: Gait | GaitSet,
                options: model.ModelOptions, *, stage_efficiency: float = 1.0) -> dict[str, np.ndarray]:
    """``cell_metrics`` of some drives (``pairs``) and configurations ``which`` ((len(pairs), S) or
    (len(pairs), S, F) indices into ``configs``, -1 none)."""
    if isinstance(gait, Gait):
        return _cells(catalog, pairs, stage_ratios, configs, which, gait, options, stage_efficiency)
    per = [_cells(catalog, pairs, stage_ratios, configs, which, c.gait, options, stage_efficiency)
           for c in gait.conditions]
    springs_ = ("n", "k_s", "k_p", "theta_eq_deg")
    out = {k: per[0][k] for k in springs_}
    out.update({k: np.stack([p[k] for p in per]) for k in per[0] if k not in springs_})
    w = gait.weights.reshape((-1,) + (1,) * which.ndim)
    out["E_elec_weighted_J"] = np.sum(w * out["E_elec_J"], axis=0)
    out["E_elec_noregen_weighted_J"] = np.sum(w * out["E_elec_noregen_J"], axis=0)
    out["feasible_all"] = np.all(out["feasible"], axis=0)
    out["actuator_mass_day_kg"] = np.max(out["actuator_mass_kg"], axis=0)
    ratios = {k: out[k] for k in (*quantities.CONSTRAINTS, "gearbox_torque_ratio", "gearbox_peak_torque_ratio")}
    if options.thermal_limit:  # as evaluate_set: the winding temperature in place of the RMS limit where known
        heat = out["winding_temperature_ratio"]
        ratios["rms_torque_ratio"] = np.where(np.isnan(heat), ratios["rms_torque_ratio"], heat)
    out["binding_condition"] = np.where(which >= 0, gaitset_mod.binding_index(ratios), -1)
    out["binding_ratio"] = np.max(gaitset_mod.worst_ratio(ratios), axis=0)  # NaN where no design (or unknown)
    return out


def _cells(catalog, pairs, stage_ratios, configs, which, gait, options, stage_efficiency):
    """float64 metrics of the configurations ``which`` ((D, S) or (D, S, F) indices, -1 none) in one gait."""
    motors, gearing = catalog.drives(tuple(pairs), stage_efficiency=stage_efficiency)
    at = np.nonzero(which >= 0)
    dd, ss = at[0], at[1]
    names = ("n", "k_s", "k_p", "theta_eq_deg", *model.Metrics._fields, *model.DriveMetrics._fields)
    out = {k: np.full(which.shape, np.nan) for k in names}
    for k in ("feasible", "valid"):
        out[k] = np.zeros(which.shape, bool)
    if not len(dd):
        return out
    f = _EVAL_CELLS
    for start in range(0, len(dd), _CELL_CHUNK):
        sel = np.minimum(np.arange(start, start + _CELL_CHUNK), len(dd) - 1)  # padded: one compiled shape
        d, s = dd[sel], ss[sel]
        c = which[tuple(a[sel] for a in at)]
        cfg = {k: v[c] for k, v in configs.items()}
        n = gearing.gearbox_ratio[d] * np.asarray(stage_ratios)[s]
        design = model.Design.make(n, **cfg)
        pick = lambda x: jnp.asarray(np.asarray(x)[d])  # noqa: E731
        met, extra = f(design, jax.tree_util.tree_map(pick, motors), jax.tree_util.tree_map(pick, gearing),
                       gait, options)
        m = min(_CELL_CHUNK, len(dd) - start)
        cells = tuple(a[start:start + m] for a in at)
        vals = {"n": n, **cfg, **met._asdict(), **extra._asdict()}
        for k in names:
            out[k][cells] = np.asarray(vals[k])[:m]
    return out


def best_drives(result: DriveSweep, top: int) -> np.ndarray:
    """Indices of the ``top`` drives with the best objective (their best stage ratio), feasible ones only."""
    _, _, v = result.per_drive()
    order = np.argsort(v, kind="stable")
    return order[np.isfinite(v[order])][:top]

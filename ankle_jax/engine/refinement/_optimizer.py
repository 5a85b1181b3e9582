"""The optimizer: an augmented Lagrangian with Adam inner loops, all starts vmapped in one jit."""

from __future__ import annotations

import dataclasses
import functools
import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ankle_jax.physics import model
from ankle_jax.physics import motor as motor_mod
from ankle_jax.physics import springs
from ankle_jax.errors import InputError
from ankle_jax.engine.refinement._problem import Objective, from_unit
from ankle_jax.engine.refinement._smooth import smooth_max_abs, smooth_metrics


@dataclasses.dataclass(frozen=True)
class RefineOptions:
    """Settings of the optimizer (static under jit).

    rounds × steps Adam steps in all; the augmented-Lagrangian multipliers update after each
    round. Learning rate and smoothing τ decay geometrically from their first to their last
    value (τ: log-sum-exp temperature relative to each quantity's scale; ε of |·| is τ·scale).
    switch_width: gearbox efficiency switch width used while optimizing, W (the exact
    re-evaluation uses the caller's ModelOptions). margin: constraint target 1 − margin.
    dtype: of the optimizer; float32 is about 2.5× faster on CPU than float64, and the exact
    float64 re-evaluation decides what is reported either way.
    """

    rounds: int = 12
    steps: int = 50
    learning_rate: tuple[float, float] = (0.03, 3e-4)
    tau: tuple[float, float] = (0.02, 1e-4)
    penalty: float = 10.0
    penalty_growth: float = 3.0
    penalty_max: float = 1e5
    switch_width: float = 0.5
    margin: float = 2e-4  # covers the smoothed-vs-hard switch gap of the ratios (~1e-4 at 0.5 W)
    bisection: int = 30
    dtype: str = "float32"  # of the optimizer (the exact re-evaluation is always float64)

    def __post_init__(self):
        if self.rounds < 1 or self.steps < 1:
            raise InputError("refine options", f"rounds and steps must be >= 1, got {self.rounds}, {self.steps}")
        for name in ("learning_rate", "tau"):
            a, b = getattr(self, name)
            if not (a > 0 and b > 0 and math.isfinite(a) and math.isfinite(b)):
                raise InputError("refine options", f"{name} must be two positive numbers, got {a}, {b}")
        if self.dtype not in ("float32", "float64"):
            raise InputError("refine options", f"dtype must be float32 or float64, got {self.dtype!r}")
        if not self.switch_width > 0:
            raise InputError("refine options", f"switch_width must be > 0 W, got {self.switch_width}")

    @property
    def iterations(self) -> int:
        return self.rounds * self.steps

    def taus(self) -> np.ndarray:
        a, b = self.tau
        return a * (b / a) ** (np.arange(self.rounds) / max(self.rounds - 1, 1))


class Run(NamedTuple):
    """Output of the jitted optimizer, per start (leading axis)."""

    u: jax.Array  # (B, 4) final unit coordinates
    best_u: jax.Array  # (B, 4) best iterate feasible in the smoothed-switch model (or u0)
    objective_history: jax.Array  # (B, iterations) objective at each iterate, physical units
    max_violation_history: jax.Array  # (B, iterations) max_j (r_j − 1) with the true maximum
    multipliers: jax.Array  # (B, G) final λ: 4 per condition (6 for a catalog drive: its gearbox limits too)
    smooth_gap: jax.Array  # (B,) max_j (smoothed − true-max) ratio at the end: the bound in use


def _drive_ratios(traj, design, motor, gearing, options, tau):
    """A catalog drive's own limits, smoothed and true: the continuous limit (the winding temperature
    in place of the RMS current with ``thermal_limit`` where it is known, as ``model.drive_feasible``)
    and the gearbox output torque's RMS and peak (``model.drive_metrics_of``); (3,) each."""
    d = traj.drive
    t_out = motor_mod.gearbox_output_torque(traj.load_torque, d.gearbox_power, design.n / gearing.gearbox_ratio,
                                            gearing.stage_efficiency, switch_width=options.switch_width,
                                            constant_efficiency=options.constant_efficiency)
    rms = jnp.sqrt(jnp.mean(t_out * t_out)) / gearing.gearbox_torque_cont
    rth = gearing.thermal_resistance
    known = jnp.isfinite(rth)
    # nan-free on both branches: a nan in the branch jnp.where drops would still poison the gradient
    temp = motor_mod.winding_temperature(jnp.mean(d.current * d.current), motor.R, jnp.where(known, rth, 0.0),
                                         options.ambient_C)
    heat = (temp - options.ambient_C) / (options.max_winding_C - options.ambient_C)
    cont = jnp.sqrt(jnp.mean(jnp.square(motor.k_t * d.current))) / motor.torque_cont
    cont = jnp.where(known, heat, cont) if options.thermal_limit else cont
    smooth = jnp.stack([cont, rms, smooth_max_abs(t_out / gearing.gearbox_torque_int, tau)])
    true = jnp.stack([cont, rms, jnp.max(jnp.abs(t_out)) / gearing.gearbox_torque_int])
    return smooth, true


def _smoothed_one(design, motor, gait, options, objective, tau, scales, gearing):
    traj = model.simulate(design, motor, gait, options)
    sm = smooth_metrics(traj, design, motor, gait, options, tau, scales)
    g = jnp.stack([sm[c] for c in model.CONSTRAINTS])
    peak = model.constraint_ratios(traj.drive, motor, options)
    if gearing is not None:  # the continuous limit may be the winding temperature; the gearbox's two limits
        springs_kg = springs.spring_mass(traj.load_torque, traj.torque, design.compliance, design.k_p)
        sm |= {"spring_mass_kg": springs_kg, "actuator_mass_kg": gearing.mass + springs_kg}  # as drive_metrics_of
        smooth, true = _drive_ratios(traj, design, motor, gearing, options, tau)
        g = jnp.concatenate([g.at[1].set(smooth[0]), smooth[1:]])
        peak = jnp.concatenate([peak.at[1].set(true[0]), true[1:]])
    return objective.value(sm), g - 1.0, peak - 1.0, sm["E_elec_J"]


def smoothed_problem(u, z0, mask, lo, hi, motor, gait, options, objective: Objective, tau, scales, weights=None,
                     gearing=None, cap=None):
    """Smoothed objective f, constraints g = r − 1 (≤ 0 feasible) and true-max g of unit coordinates u.

    One gait: f and the 4 constraints (8)–(11). ``weights`` (C,): ``gait`` holds C strides on a
    leading axis (``GaitSet.stacked``), f = Σ_c w_c·f_c (the day's energy for E_elec_J) and the
    constraints of every condition, (4·C,). ``gearing``: a catalog drive (design.n = r_g·r_s), its
    limits of ``model.drive_feasible`` added (6 per condition). ``cap``: a cap on E_elec (J per
    stride; over a set the day's Σ_c w_c·E_elec,c, J per day), one more constraint E / cap − 1 (the
    energy of eq. 13 is smooth as it stands).
    """
    design = from_unit(u, z0, mask, lo, hi)
    if weights is None:
        f, g, peak, energy = _smoothed_one(design, motor, gait, options, objective, tau, scales, gearing)
    else:
        f, g, peak, energy = jax.vmap(
            lambda gt: _smoothed_one(design, motor, gt, options, objective, tau, scales, gearing))(gait)
        f, g, peak, energy = jnp.sum(weights * f), g.reshape(-1), peak.reshape(-1), jnp.sum(weights * energy)
    if cap is not None:
        over = jnp.reshape(energy / cap - 1.0, (1,))
        g, peak = jnp.concatenate([g, over]), jnp.concatenate([peak, over])
    return f, g, peak


def _optimize_one(u0, z0, mask, lo, hi, motor, scales, gait, options, objective, ropts: RefineOptions, weights=None,
                  gearing=None, cap=None):
    """Augmented Lagrangian with Adam inner loops for one start (vmapped by ``_optimize``)."""
    taus = jnp.asarray(ropts.taus(), u0.dtype)
    problem = functools.partial(smoothed_problem, z0=z0, mask=mask, lo=lo, hi=hi, motor=motor, gait=gait,
                                options=options, objective=objective, scales=scales, weights=weights, gearing=gearing,
                                cap=cap)
    f0, g0, _ = problem(u0, tau=taus[0])
    f_scale = jnp.abs(f0)
    f_scale = jnp.maximum(f_scale, 1e-12)
    target = 1.0 - ropts.margin
    lr0, lr1 = ropts.learning_rate
    decay = (lr1 / lr0) ** (1.0 / ropts.iterations)
    import optax  # here, not at import: ~0.2 s that every other command would pay at start-up

    opt = optax.adam(lambda count: lr0 * decay ** jnp.asarray(count, u0.dtype))  # geometric lr0 -> lr1
    fmask = mask.astype(u0.dtype)

    def lagrangian(u, lam, rho, tau):
        f, g, peak = problem(u, tau=tau)
        g = g + (1.0 - target)
        pen = jnp.sum(jnp.square(jnp.maximum(0.0, lam + rho * g)) - lam * lam) / (2.0 * rho)
        return f / f_scale + pen, (f, g, jnp.max(peak))  # history: the true r − 1, whatever the target

    grad_fn = jax.value_and_grad(lagrangian, has_aux=True)

    def step(carry, _):
        u, state, lam, rho, tau, best_u, best_f = carry
        (_, (f, g, viol)), grad = grad_fn(u, lam, rho, tau)
        better = (viol <= 0.0) & (f < best_f)
        best_u = jnp.where(better, u, best_u)
        best_f = jnp.where(better, f, best_f)
        with jax.numpy_dtype_promotion("standard"):  # optax's bias correction raises a float to an int count
            upd, state = opt.update(grad * fmask, state, u)
        u = jnp.where(mask, jnp.clip(u + upd, 0.0, 1.0), u)  # projection onto the box
        return (u, state, lam, rho, tau, best_u, best_f), (f, viol)

    def round_(carry, tau):
        u, state, lam, rho, prev, best_u, best_f = carry
        (u, state, lam, rho, _, best_u, best_f), hist = jax.lax.scan(
            step, (u, state, lam, rho, tau, best_u, best_f), None, length=ropts.steps)
        _, (_, g, _) = lagrangian(u, lam, rho, tau)
        lam = jnp.maximum(0.0, lam + rho * g)
        worst = jnp.max(jnp.maximum(g, 0.0))
        rho = jnp.where(worst > 0.25 * prev, jnp.minimum(rho * ropts.penalty_growth, ropts.penalty_max), rho)
        return (u, state, lam, rho, worst, best_u, best_f), hist

    lam0 = jnp.zeros(g0.shape, u0.dtype)
    carry0 = (u0, opt.init(u0), lam0, jnp.asarray(ropts.penalty, u0.dtype), jnp.asarray(jnp.inf, u0.dtype),
              u0, jnp.asarray(jnp.inf, u0.dtype))
    (u, _, lam, _, _, best_u, _), (f_hist, v_hist) = jax.lax.scan(round_, carry0, taus)
    f_end, g_end, peak_end = problem(u, tau=taus[-1])
    return Run(u, best_u, f_hist.reshape(-1), v_hist.reshape(-1), lam, jnp.max(g_end - peak_end))


def _optimize_impl(u0, z0, mask, lo, hi, motors, scales, gait, options, objective, ropts, weights=None, gearing=None,
                   cap=None):
    """All starts at once; per start its box (lo, hi (B, 4)), motor, scales and, for a catalog drive, gearing;
    ``cap`` (one for all) a cap on the energy."""
    fn = jax.vmap(_optimize_one, in_axes=(0, 0, 0, 0, 0, 0, 0, None, None, None, None, None, 0, None))
    return fn(u0, z0, mask, lo, hi, motors, scales, gait, options, objective, ropts, weights, gearing, cap)


_optimize = jax.jit(_optimize_impl, static_argnums=(8, 9, 10))

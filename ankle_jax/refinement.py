"""Gradient refinement of designs: continuous optimization with optax.

A grid is only as good as its spacing. ``refine`` takes starting designs (the best cells of a
cube) and optimizes the free design parameters — gear ratio n, series compliance 1/k_s,
parallel stiffness k_p and θ_eq — with Adam, all starts in parallel (``vmap``) inside one
``jit``, to minimize E_elec (eq. 13), any other metric, or a weighted sum of metrics.

The smoothed problem. The physics is ``model.simulate`` with the smooth efficiency switch of
eq. (5) (``ModelOptions.switch_width``); the unidirectional parallel spring (eq. 2–3) is
smooth already. Maxima over the stride (constraints 8, 10, 11 and the peak powers) become a
log-sum-exp over ±x at temperature τ, an upper bound with
``max|x| ≤ smax_τ|x| ≤ max|x| + τ·log(2N)``; |p| and max(p, 0) in the energies (eq. 12) become
``√(p² + ε²)`` and ``½(p + √(p² + ε²))`` (errors ≤ ε and ε/2 per sample). τ and ε shrink
geometrically from round to round, so the bound tightens as the run converges.

Constraints (8)–(11) are handled by an augmented Lagrangian (PHR form) on the smoothed ratios
g_j = r_j − 1 ≤ 0; after each round of Adam steps the multipliers are updated,
λ ← max(0, λ + ρ·g), and ρ grows when the violation did not shrink. Parameters live in the unit
box: u = (log n, 1/k_s, k_p, θ_eq) mapped linearly onto [0, 1] by the bounds (one learning rate
fits all), projected back after each step, so compliance 0 (rigid) is reachable when the
bounds allow k_s = ∞. Parameters a topology does not free keep their start values exactly.

Ending feasible. Every refined design is re-evaluated with the exact float64 model (the
caller's ``ModelOptions``, hard switch by default). Per start the candidates are: the final
iterate, the best iterate that was feasible in the smoothed model, the last feasible point
of a bisection from the start towards the final iterate, and the start itself; the best
candidate feasible under the exact model is kept, so a feasible start is never made worse.
A row with no exactly feasible candidate is marked ``feasible = False`` (callers report
feasible rows only). With ``gear_ratios`` or ``integer_n`` the continuous optimum's n is
rounded to its two neighbours, the other parameters re-optimized at each, and the better
exactly feasible one kept.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optax

from ankle_jax import model, quantities
from ankle_jax._precision import in_float64
from ankle_jax.errors import InputError
from ankle_jax.gait import Gait
from ankle_jax.motor import Motor

#: The design parameters, in ``Design`` order (the optimizer's coordinates).
PARAMS = tuple(model.AXIS_OF)
#: Metrics that can be objectives.
OBJECTIVE_METRICS = quantities.OBJECTIVE_METRICS
#: Metrics where larger is better: a single-metric objective on them is maximized.
MAXIMIZE = tuple(m for m in OBJECTIVE_METRICS if quantities.get(m).sense == "max")
DEFAULT_OBJECTIVE = "E_elec_J"


# --------------------------------------------------------------------------- objective


@dataclasses.dataclass(frozen=True)
class Objective:
    """Weighted sum Σ w_k·metric_k to minimize (hashable, static under jit)."""

    terms: tuple[tuple[str, float], ...]

    @classmethod
    def of(cls, spec: "Objective | str | dict | None") -> "Objective":
        """From a metric name, a ``{metric: weight}`` dict, a "a=1,b=0.01" string, or None (E_elec)."""
        if isinstance(spec, Objective):
            return spec
        if spec is None:
            spec = DEFAULT_OBJECTIVE
        if isinstance(spec, str):
            if "=" not in spec:
                name = spec.strip()
                return cls._checked({name: -1.0 if name in MAXIMIZE else 1.0})
            weights = {}
            for part in spec.split(","):
                name, sep, w = part.partition("=")
                name = name.strip()
                try:
                    weight = float(w)
                except ValueError:
                    raise InputError("weights", f"{name!r} needs a number after '=', got {w.strip()!r}") from None
                if not sep or not name:
                    raise InputError("weights", f"expected METRIC=WEIGHT, got {part.strip()!r}")
                if name in weights:
                    raise InputError("weights", f"metric {name!r} given twice")
                weights[name] = weight
            return cls._checked(weights)
        return cls._checked(dict(spec))

    @classmethod
    def _checked(cls, weights: dict) -> "Objective":
        if not weights:
            raise InputError("objective", "no metric given")
        for name, w in weights.items():
            if name not in OBJECTIVE_METRICS:
                raise InputError("objective", f"unknown metric {name!r} (choose from {', '.join(OBJECTIVE_METRICS)})")
            if not math.isfinite(w):
                raise InputError("weights", f"weight of {name!r} must be finite, got {w}")
        if all(w == 0 for w in weights.values()):
            raise InputError("weights", "all weights are zero")
        return cls(tuple((k, float(v)) for k, v in weights.items()))

    @property
    def label(self) -> str:
        if len(self.terms) == 1 and abs(self.terms[0][1]) == 1.0:
            name, w = self.terms[0]
            return name if w > 0 else f"-{name}"
        return ",".join(f"{k}={w:g}" for k, w in self.terms)

    def value(self, metrics) -> jax.Array:
        """Σ w_k·metric_k from anything indexable by name or with metric attributes."""
        get = metrics.__getitem__ if isinstance(metrics, dict) else lambda k: getattr(metrics, k)
        return sum(w * get(k) for k, w in self.terms)


# --------------------------------------------------------------------------- bounds


@dataclasses.dataclass(frozen=True)
class Bounds:
    """Box of the design parameters in catalog units (k_s in N·m/rad, θ_eq in degrees).

    k_s may reach ``inf`` (rigid, compliance 0); n and k_s must be > 0; all others finite.
    The defaults are the paper's search ranges (``reproduce.RANGES``) with rigid allowed.
    """

    n: tuple[float, float] = (50.0, 800.0)
    k_s: tuple[float, float] = (100.0, math.inf)
    k_p: tuple[float, float] = (0.0, 1500.0)
    theta_eq_deg: tuple[float, float] = (-10.0, 10.0)

    def __post_init__(self):
        for name in ("n", "k_s", "k_p", "theta_eq_deg"):
            lo, hi = getattr(self, name)
            finite_hi = math.isfinite(hi) or name == "k_s"
            if not (math.isfinite(lo) and finite_hi and lo < hi) or (name in ("n", "k_s") and lo <= 0) \
                    or (name == "k_p" and lo < 0) or math.isnan(hi):
                raise InputError("bounds", f"{name} range {lo}..{hi} is not a valid interval")

    @classmethod
    def parse(cls, spec: str, base: "Bounds | None" = None) -> "Bounds":
        """"n=50:800,k_s=100:inf" on top of ``base``."""
        base = base or cls()
        over = {}
        for part in spec.split(","):
            name, sep, rng = part.partition("=")
            name = name.strip()
            lo, sep2, hi = rng.partition(":")
            if not sep or not sep2 or name not in ("n", "k_s", "k_p", "theta_eq_deg"):
                raise InputError("bounds", f"expected NAME=LO:HI with NAME in n, k_s, k_p, theta_eq_deg, got {part.strip()!r}")
            try:
                over[name] = (float(lo), float(hi))
            except ValueError:
                raise InputError("bounds", f"{name} needs numbers, got {rng.strip()!r}") from None
        return dataclasses.replace(base, **over)

    def box(self) -> tuple[np.ndarray, np.ndarray]:
        """Lower and upper ends in the optimizer's coordinates z = (log n, 1/k_s, k_p, θ_eq[rad])."""
        lo = np.array([math.log(self.n[0]), 1.0 / self.k_s[1], self.k_p[0], math.radians(self.theta_eq_deg[0])])
        hi = np.array([math.log(self.n[1]), 1.0 / self.k_s[0], self.k_p[1], math.radians(self.theta_eq_deg[1])])
        return lo, hi


def natural(design: model.Design) -> jax.Array:
    """z coordinates (..., 4) without the log: (n, 1/k_s, k_p, θ_eq)."""
    return jnp.stack([design.n, design.compliance, design.k_p, design.theta_eq], axis=-1)


def to_unit(z_nat, lo, hi):
    """Unit-box coordinates of natural parameters (..., 4)."""
    z = jnp.concatenate([jnp.log(z_nat[..., :1]), z_nat[..., 1:]], axis=-1)
    lo, hi = jnp.broadcast_to(lo, z.shape), jnp.broadcast_to(hi, z.shape)  # explicit: batches of rows
    return (z - lo) / (hi - lo)


def from_unit(u, z_nat0, mask, lo, hi) -> model.Design:
    """Design of unit coordinates ``u``; parameters outside ``mask`` keep ``z_nat0`` exactly."""
    lo, hi = jnp.broadcast_to(lo, u.shape), jnp.broadcast_to(hi, u.shape)
    z = lo + u * (hi - lo)
    z = jnp.concatenate([jnp.exp(z[..., :1]), z[..., 1:]], axis=-1)
    z = jnp.where(mask, z, z_nat0)
    return model.Design(n=z[..., 0], compliance=z[..., 1], k_p=z[..., 2], theta_eq=z[..., 3])


def free_mask(topology: str) -> np.ndarray:
    """(4,) bool: which of PARAMS the topology frees (model.FREE)."""
    if topology not in model.FREE:
        raise InputError("topology", f"unknown {topology!r} (choose from {', '.join(model.TOPOLOGIES)})")
    return np.array([p in model.FREE[topology] for p in PARAMS])


# --------------------------------------------------------------------------- smoothed metrics


def smooth_max_abs(x, tau):
    """Log-sum-exp maximum of |x| over the stride: max|x| ≤ value ≤ max|x| + τ·log(2N).

    Over ±x, so no kink of |x| at 0; shifted by the (gradient-free) true maximum so the
    exponentials never overflow; the shift does not change the value or its gradient.
    """
    m = jax.lax.stop_gradient(jnp.max(jnp.abs(x)))
    z = jnp.concatenate([x, -x])
    return m + tau * jnp.log(jnp.sum(jnp.exp((z - m) / tau)))


def smooth_abs(x, eps):
    """√(x² + ε²): |x| ≤ value ≤ |x| + ε."""
    return jnp.sqrt(x * x + eps * eps)


def smooth_relu(x, eps):
    """½(x + √(x² + ε²)): max(x, 0) ≤ value ≤ max(x, 0) + ε/2."""
    return 0.5 * (x + smooth_abs(x, eps))


class Scales(NamedTuple):
    """Reference magnitudes that turn the relative smoothing τ into physical units (W)."""

    power_mech: jax.Array  # for P_mech: max-temperature and ε of |P_mech| are τ·power_mech
    power_elec: jax.Array  # same for U·I and the rotor power


def smooth_constraints(traj: model.Trajectory, motor: Motor, options: model.ModelOptions, tau):
    """Smoothed constraint ratios of eqs. (8)–(11), shape (4,), each ≥ its exact counterpart
    on the same signals by at most τ·log(2N) (the RMS of eq. 9 is smooth as it stands)."""
    return model.constraint_ratios(traj.drive, motor, options, peak=lambda x, limit: smooth_max_abs(x / limit, tau))


def smooth_metrics(traj: model.Trajectory, design: model.Design, motor: Motor, gait: Gait,
                   options: model.ModelOptions, tau, scales: Scales) -> dict:
    """Differentiable stand-ins for every objective metric (eqs. 8–13), by name.

    Each tends to its ``model.metrics_of`` counterpart as τ → 0 (and the switch width → 0),
    from the signals of ``model.simulate``; the maxima and |·|, max(·, 0) are smoothed as in
    the module note, with temperatures τ·scale.
    """
    d, dt = traj.drive, gait.dt
    p_mech = d.gearbox_power
    p_elec = model.electrical_power(d, motor)
    p_out = model.motor_output_power(d, motor)
    e_mech, e_elec = tau * scales.power_mech, tau * scales.power_elec
    ratios = smooth_constraints(traj, motor, options, tau)
    energy = model.electrical_energy(d, motor, dt)
    return dict(
        P_mech_peak_W=scales.power_mech * smooth_max_abs(p_mech / scales.power_mech, tau),
        E_mech_abs_J=jnp.sum(smooth_abs(p_mech, e_mech)) * dt,
        P_elec_peak_W=scales.power_elec * smooth_max_abs(p_elec / scales.power_elec, tau),
        E_elec_J=energy,
        E_elec_noregen_J=jnp.sum(smooth_relu(p_elec, e_elec)) * dt,
        speed_ratio=ratios[0],
        rms_torque_ratio=ratios[1],
        peak_current_ratio=ratios[2],
        voltage_ratio=ratios[3],
        reflected_inertia_kgm2=motor.inertia * design.n * design.n,
        mean_motor_efficiency=jnp.sum(p_out) * dt / energy,  # net rotor work / net electrical energy (smooth)
    )


# --------------------------------------------------------------------------- options and results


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
    multipliers: jax.Array  # (B, 4) final λ
    smooth_gap: jax.Array  # (B,) max_j (smoothed − true-max) ratio at the end: the bound in use


class RefineResult(NamedTuple):
    """Per start (NumPy arrays, leading axis B). Report only rows with ``feasible``."""

    design: dict  # n, k_s (inf = rigid), k_p, theta_eq_deg of the chosen design
    metrics: dict  # exact float64 metrics of the chosen design (model.Metrics fields)
    feasible: np.ndarray  # exact feasibility of the chosen design
    objective: np.ndarray  # exact objective of the chosen design
    start_objective: np.ndarray  # exact objective of the start as given
    start_feasible: np.ndarray
    improvement: np.ndarray  # (start − refined) / |start|; ≥ 0 for feasible starts, continuous n
    source: np.ndarray  # which candidate was kept: end, best-iterate, bisection, start, none
    objective_history: np.ndarray  # (B, iterations)
    max_violation_history: np.ndarray  # (B, iterations)
    smooth_gap: np.ndarray  # (B,) final max_j (smoothed − true-max ratio), ≤ τ_end·log(2N)
    objective_name: str

    def select(self, rows) -> "RefineResult":
        take = lambda x: x[rows]  # noqa: E731
        return self._replace(
            design={k: take(v) for k, v in self.design.items()},
            metrics={k: take(v) for k, v in self.metrics.items()},
            **{f: take(getattr(self, f)) for f in ("feasible", "objective", "start_objective", "start_feasible",
                                                   "improvement", "source", "objective_history",
                                                   "max_violation_history", "smooth_gap")},
        )


# --------------------------------------------------------------------------- the optimizer


def smoothed_problem(u, z0, mask, lo, hi, motor, gait, options, objective: Objective, tau, scales):
    """Smoothed objective f, constraints g = r − 1 (≤ 0 feasible, 4,) and true-max g of unit coordinates u."""
    design = from_unit(u, z0, mask, lo, hi)
    traj = model.simulate(design, motor, gait, options)
    sm = smooth_metrics(traj, design, motor, gait, options, tau, scales)
    g = jnp.stack([sm[c] for c in model.CONSTRAINTS]) - 1.0
    peak = model.constraint_ratios(traj.drive, motor, options) - 1.0
    return objective.value(sm), g, peak


def _optimize_one(u0, z0, mask, lo, hi, motor, scales, gait, options, objective, ropts: RefineOptions):
    """Augmented Lagrangian with Adam inner loops for one start (vmapped by ``_optimize``)."""
    taus = jnp.asarray(ropts.taus(), u0.dtype)
    f_scale = jnp.abs(smoothed_problem(u0, z0, mask, lo, hi, motor, gait, options, objective, taus[0], scales)[0])
    f_scale = jnp.maximum(f_scale, 1e-12)
    target = 1.0 - ropts.margin
    lr0, lr1 = ropts.learning_rate
    decay = (lr1 / lr0) ** (1.0 / ropts.iterations)
    opt = optax.adam(lambda count: lr0 * decay ** jnp.asarray(count, u0.dtype))  # geometric lr0 -> lr1
    fmask = mask.astype(u0.dtype)

    def lagrangian(u, lam, rho, tau):
        f, g, peak = smoothed_problem(u, z0, mask, lo, hi, motor, gait, options, objective, tau, scales)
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

    lam0 = jnp.zeros(4, u0.dtype)
    carry0 = (u0, opt.init(u0), lam0, jnp.asarray(ropts.penalty, u0.dtype), jnp.asarray(jnp.inf, u0.dtype),
              u0, jnp.asarray(jnp.inf, u0.dtype))
    (u, _, lam, _, _, best_u, _), (f_hist, v_hist) = jax.lax.scan(round_, carry0, taus)
    f_end, g_end, peak_end = smoothed_problem(u, z0, mask, lo, hi, motor, gait, options, objective, taus[-1], scales)
    return Run(u, best_u, f_hist.reshape(-1), v_hist.reshape(-1), lam, jnp.max(g_end - peak_end))


def _optimize_impl(u0, z0, mask, lo, hi, motors, scales, gait, options, objective, ropts):
    fn = jax.vmap(_optimize_one, in_axes=(0, 0, 0, None, None, 0, 0, None, None, None, None))
    return fn(u0, z0, mask, lo, hi, motors, scales, gait, options, objective, ropts)


_optimize = jax.jit(_optimize_impl, static_argnums=(8, 9, 10))


def _exact_impl(design, motors, gait, options):
    return jax.vmap(model.evaluate, in_axes=(0, 0, None, None))(design, motors, gait, options)


_exact = jax.jit(_exact_impl, static_argnums=3)


@in_float64
def exact_metrics(design: model.Design, motors: Motor, gait: Gait, options: model.ModelOptions) -> dict:
    """Exact float64 metrics of a batch of designs, each with its own motor (NumPy dict)."""
    m = _exact(design.astype(jnp.float64), motors.astype(jnp.float64), gait, options)
    return {k: np.asarray(v) for k, v in m._asdict().items()}


def _broadcast_motors(motors: Motor, count: int) -> Motor:
    k_t = jnp.asarray(motors.k_t)
    if k_t.ndim == 0:
        return jax.tree_util.tree_map(lambda x: jnp.broadcast_to(jnp.asarray(x), (count,)), motors)
    if k_t.shape != (count,):
        raise InputError("motors", f"need one motor or {count} stacked motors, got {k_t.shape[0]}")
    return motors


def _masks(free, count) -> np.ndarray:
    if isinstance(free, str):
        return np.broadcast_to(free_mask(free), (count, 4)).copy()
    if isinstance(free, (tuple, list)) and all(isinstance(f, str) for f in free):
        if all(f in model.FREE for f in free):
            if len(free) != count:
                raise InputError("free", f"need one topology per start ({count}), got {len(free)}")
            return np.stack([free_mask(f) for f in free])
        unknown = [f for f in free if f not in PARAMS]
        if unknown:
            raise InputError("free", f"unknown parameter {unknown[0]!r} (choose from {', '.join(PARAMS)})")
        return np.broadcast_to(np.array([p in free for p in PARAMS]), (count, 4)).copy()
    mask = np.asarray(free, bool)
    return np.broadcast_to(mask, (count, 4)).copy()


class _Stage(NamedTuple):
    """One optimization over all rows, with the exact choice per row."""

    chosen: model.Design  # NumPy leaves
    metrics: dict  # exact float64 metrics of the chosen designs
    feasible: np.ndarray
    source: np.ndarray  # which candidate was kept per row
    run: Run

    def value(self, objective: "Objective") -> np.ndarray:
        """Exact objective per row, inf where infeasible."""
        return np.where(self.feasible, np.asarray(objective.value(self.metrics)), np.inf)

    def where(self, take: np.ndarray, other: "_Stage") -> "_Stage":
        """Rows of ``self`` where ``take``, else of ``other``."""
        def pick(a, b):
            a, b = np.asarray(a), np.asarray(b)
            return np.where(take.reshape((-1,) + (1,) * (a.ndim - 1)), a, b)
        return jax.tree_util.tree_map(pick, self, other)


def _stage(z0, mask, lo, hi, motors, scales, gait, smooth_opts, exact_opts, objective, ropts, start_exact) -> _Stage:
    """One optimization over all rows, then the exact choice among the candidates per row."""
    u0 = np.clip(np.asarray(to_unit(z0, lo, hi)), 0.0, 1.0)
    u0 = np.where(mask, u0, 0.0)  # fixed parameters are not read from u (log of k_p=0 etc.)
    # the optimizer runs in ropts.dtype (float32 by default: the fast path); everything it returns
    # is cast back, and the designs are rebuilt in float64 from z0 and the bounds
    dt = jnp.dtype(ropts.dtype)
    cast = lambda t: jax.tree_util.tree_map(lambda x: jnp.asarray(x, dt), t)  # noqa: E731
    run = _optimize(cast(jnp.asarray(u0)), cast(z0), jnp.asarray(mask), cast(lo), cast(hi), cast(motors),
                    cast(scales), cast(gait), smooth_opts, objective, ropts)
    run = jax.tree_util.tree_map(lambda x: np.asarray(x, np.float64), run)
    mask_j = jnp.asarray(mask)
    des = lambda u: from_unit(jnp.asarray(u), z0, mask_j, lo, hi)  # noqa: E731
    start_design = model.Design(n=z0[:, 0], compliance=z0[:, 1], k_p=z0[:, 2], theta_eq=z0[:, 3])
    cands = {"end": des(run.u), "best-iterate": des(run.best_u)}
    ev = {k: exact_metrics(d, motors, gait, exact_opts) for k, d in cands.items()}
    # bisection from the start (when exactly feasible) towards the final iterate, in unit coordinates
    u_start, u_end = u0, np.asarray(run.u)
    t_lo, t_hi = np.zeros(len(u0)), np.ones(len(u0))
    anchor = start_exact["feasible"] & ~ev["end"]["feasible"]
    if anchor.any():
        for _ in range(ropts.bisection):
            t = 0.5 * (t_lo + t_hi)
            ok = exact_metrics(des(u_start + t[:, None] * (u_end - u_start)), motors, gait, exact_opts)["feasible"]
            t_lo, t_hi = np.where(ok, t, t_lo), np.where(ok, t_hi, t)
    t_lo = np.where(anchor, t_lo, 0.0)
    cands["bisection"] = des(u_start + t_lo[:, None] * (u_end - u_start))
    ev["bisection"] = exact_metrics(cands["bisection"], motors, gait, exact_opts)
    cands["start"] = start_design
    ev["start"] = start_exact
    names = list(cands)
    obj = np.stack([np.where(ev[k]["feasible"], np.asarray(objective.value(ev[k])), np.inf) for k in names])
    pick = np.argmin(obj, axis=0)
    rows = np.arange(len(u0))
    chosen = jax.tree_util.tree_map(lambda *xs: np.stack([np.asarray(x) for x in xs])[pick, rows],
                                    *[cands[k] for k in names])
    metrics = {m: np.stack([ev[k][m] for k in names])[pick, rows] for m in ev["end"]}
    feasible = np.isfinite(obj[pick, rows])
    source = np.where(feasible, np.asarray(names)[pick], "none")
    return _Stage(chosen, metrics, feasible, source, run)


def _neighbours(n: np.ndarray, gear_ratios) -> tuple[np.ndarray, np.ndarray]:
    """The admissible gear ratios just below and just above n (integers without a list)."""
    if gear_ratios is not None:
        g = np.unique(np.asarray(gear_ratios, float))
        i = np.clip(np.searchsorted(g, n), 0, len(g) - 1)
        above = g[i]
        below = g[np.clip(np.where(g[i] > n, i - 1, i), 0, len(g) - 1)]
        return below, above
    return np.floor(n), np.ceil(n)


@in_float64
def refine(
    starts: model.Design,
    motors: Motor,
    gait: Gait,
    options: RefineOptions = RefineOptions(),
    *,
    free="sea_ups",
    objective: Objective | str | dict | None = None,
    bounds: Bounds = Bounds(),
    model_options: model.ModelOptions = model.ModelOptions(),
    integer_n: bool = False,
    gear_ratios=None,
) -> RefineResult:
    """Refine a batch of starting designs (1-D leaves, B of them); see the module note.

    motors: one Motor or B stacked motors (one per start). free: a topology name (its
    ``model.FREE`` parameters), a tuple of B topology names, a tuple of PARAMS names, or a
    (B, 4) bool mask. objective: metric name, {metric: weight}, "a=1,b=0.01" or Objective.
    model_options: the exact model of the re-evaluation (the optimizer uses the same with
    ``options.switch_width`` if that is wider). integer_n / gear_ratios: round n to integers
    or to the nearest available ratios below and above, re-optimizing the rest at each.
    """
    objective = Objective.of(objective)
    if gear_ratios is not None:
        gear_ratios = np.asarray(gear_ratios, float)
        if gear_ratios.size == 0 or not np.all(np.isfinite(gear_ratios) & (gear_ratios > 0)):
            raise InputError("gear_ratios", "need a list of finite ratios > 0")
    count = int(np.size(starts.n))
    if count == 0:
        raise InputError("starts", "no starting designs")
    starts = jax.tree_util.tree_map(lambda x: jnp.reshape(x, (count,)), starts.astype(jnp.float64))
    motors = _broadcast_motors(motors, count).astype(jnp.float64)
    mask = _masks(free, count)
    lo, hi = (jnp.asarray(a) for a in bounds.box())
    smooth_opts = dataclasses.replace(model_options, switch_width=max(model_options.switch_width, options.switch_width))
    start_exact = exact_metrics(starts, motors, gait, model_options)
    scales = Scales(jnp.maximum(jnp.asarray(start_exact["P_mech_peak_W"]), 1.0),
                    jnp.maximum(jnp.asarray(start_exact["P_elec_peak_W"]), 1.0))
    stage = functools.partial(_stage, lo=lo, hi=hi, motors=motors, scales=scales, gait=gait, smooth_opts=smooth_opts,
                              exact_opts=model_options, objective=objective, ropts=options)
    result = stage(natural(starts), mask, start_exact=start_exact)
    runs = [result.run]
    if integer_n or gear_ratios is not None:  # re-optimize the rest at the admissible n below and above
        fixed_mask = mask.copy()
        fixed_mask[:, 0] = False
        best = None
        for n_fix in _neighbours(np.asarray(result.chosen.n), gear_ratios):
            z_fix = np.asarray(natural(result.chosen)).copy()
            z_fix[:, 0] = n_fix
            fixed = model.Design(*(jnp.asarray(z_fix[:, i]) for i in range(4)))
            out = stage(jnp.asarray(z_fix), fixed_mask, start_exact=exact_metrics(fixed, motors, gait, model_options))
            best = out if best is None else out.where(out.value(objective) < best.value(objective), best)
        result = best
        runs.append(best.run)
    obj = np.asarray(objective.value(result.metrics))
    start_obj = np.asarray(objective.value(start_exact))
    feasible = np.asarray(result.feasible, bool)
    return RefineResult(
        design=result.chosen.to_axes(),
        metrics=result.metrics,
        feasible=feasible,
        objective=np.where(feasible, obj, np.nan),
        start_objective=start_obj,
        start_feasible=np.asarray(start_exact["feasible"], bool),
        improvement=np.where(feasible, (start_obj - obj) / np.maximum(np.abs(start_obj), 1e-300), np.nan),
        source=np.asarray(result.source),
        objective_history=np.concatenate([np.asarray(r.objective_history) for r in runs], axis=1),
        max_violation_history=np.concatenate([np.asarray(r.max_violation_history) for r in runs], axis=1),
        smooth_gap=np.asarray(runs[-1].smooth_gap),
        objective_name=objective.label,
    )

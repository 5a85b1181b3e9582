"""Inverse dynamics over one stride (paper §II): designs, options, trajectories, metrics.

``simulate`` composes the pieces: gait → parallel offload (springs.load_torque, eq. 1–3) →
series path (springs.gearbox_kinematics, eq. 6/14) → gearbox and motor (motor.drive,
eq. 4–7). ``evaluate`` reduces a trajectory to the metrics and constraint ratios (eqs. 8–13).
Both are pure and jit/vmap-able; nothing here raises: a design outside its domain (n ≤ 0,
negative stiffness, NaN) yields ``valid = False`` and ``feasible = False``.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping
from typing import NamedTuple

import jax
import jax.numpy as jnp
from jax.typing import ArrayLike, DTypeLike

import numpy as np

from ankle_jax import quantities
from ankle_jax.physics import springs
from ankle_jax._precision import in_float64
from ankle_jax.errors import InputError
from ankle_jax.physics.gait import Gait
from ankle_jax.physics import motor as motor_mod
from ankle_jax.physics.motor import Drive, Gearing, Motor, drive

TOPOLOGIES = ("rigid", "sea", "pea", "sea_ups")
#: Gearbox efficiency models: eq. (5)'s directional switch, or 1/η in both directions.
GEARBOX_EFFICIENCY = ("switch", "constant")
_DRIVE_OPTION_FIELDS = ("driver_current", "gearbox_efficiency", "thermal_limit", "ambient_C", "max_winding_C")
#: Which design parameters each topology frees (the others stay at their rigid values).
FREE = {
    "rigid": ("n",),
    "sea": ("n", "compliance"),
    "pea": ("n", "k_p", "theta_eq"),
    "sea_ups": ("n", "compliance", "k_p", "theta_eq"),
}
#: Design parameter (SI, as in ``Design``) -> grid axis (catalog units), the one map between them.
AXIS_OF = {"n": "n", "compliance": "k_s", "k_p": "k_p", "theta_eq": "theta_eq_deg"}
PARAM_OF = {a: p for p, a in AXIS_OF.items()}
#: Axis values of the parameters a topology does not free (rigid: no series, no parallel spring).
ABSENT = {"k_s": math.inf, "k_p": 0.0, "theta_eq_deg": 0.0}


def free_axes(topology: str) -> tuple[str, ...]:
    """The grid axes a topology frees, in ``Design`` order."""
    return tuple(AXIS_OF[p] for p in FREE[topology])


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Design:
    """Actuator design. compliance = 1/k_s in rad/(N·m) (0 = rigid); k_p in N·m/rad; θ_eq in rad.

    Leaves may be batched (same shape each), e.g. for ``jax.vmap``.
    """

    n: jax.Array
    compliance: jax.Array
    k_p: jax.Array
    theta_eq: jax.Array

    @classmethod
    @in_float64
    def make(cls, n: ArrayLike, *, k_s: ArrayLike = math.inf, k_p: ArrayLike = 0.0, theta_eq_deg: ArrayLike = 0.0,
             dtype: DTypeLike = jnp.float64) -> "Design":
        """Constructor in catalog units (k_s in N·m/rad, ``inf`` = rigid; θ_eq in degrees); float64 by default."""
        n, k_s, k_p, th = jnp.broadcast_arrays(*(jnp.asarray(v, dtype) for v in (n, k_s, k_p, theta_eq_deg)))
        return cls(
            n=n,
            compliance=jnp.where(jnp.isinf(k_s), jnp.zeros_like(k_s), 1.0 / k_s),
            k_p=k_p,
            theta_eq=jnp.deg2rad(th),
        )

    @classmethod
    def from_axes(cls, axes: Mapping[str, ArrayLike], *, dtype: DTypeLike = jnp.float64) -> "Design":
        """``make`` from a mapping of axis values (n required; absent axes as ``ABSENT``)."""
        return cls.make(axes["n"], **{a: axes.get(a, v) for a, v in ABSENT.items()}, dtype=dtype)

    def to_axes(self) -> dict[str, np.ndarray]:
        """The inverse of ``make``: NumPy arrays n, k_s (inf = rigid), k_p, theta_eq_deg."""
        c = np.asarray(self.compliance)
        with np.errstate(divide="ignore"):
            k_s = np.where(c > 0, 1.0 / np.where(c > 0, c, 1.0), np.inf)
        return dict(n=np.asarray(self.n), k_s=k_s, k_p=np.asarray(self.k_p),
                    theta_eq_deg=np.rad2deg(np.asarray(self.theta_eq)))

    def astype(self, dtype: DTypeLike) -> "Design":
        return jax.tree_util.tree_map(lambda x: jnp.asarray(x, dtype), self)


@dataclasses.dataclass(frozen=True)
class ModelOptions:
    """Static model settings (hashable, so jit specializes on them).

    u_max: supply voltage limit of eq. (11), V. smoothing: s of the unidirectional spring,
    rad. parallel: 'unidirectional' (eq. 2/3) or 'bidirectional' (linear). switch_width:
    gearbox power width of the smooth efficiency switch, W (0 = hard switch, eq. 5).
    """

    u_max: float = 48.0
    smoothing: float = springs.DEFAULT_SMOOTHING
    parallel: str = springs.UNIDIRECTIONAL
    switch_width: float = 0.0
    #: Catalog drives (docs: the catalog). driver_current: the motor driver's current limit, A
    #: (inf = none; the peak current limit is the smaller of it and the motor's);
    #: gearbox_efficiency: 'switch' (eq. 5) or 'constant' (1/η both ways, for peer models);
    #: thermal_limit: the winding temperature ≤ max_winding_C replaces the RMS-current limit
    #: (for drives whose thermal resistance is known); ambient_C, max_winding_C in °C.
    driver_current: float = math.inf
    gearbox_efficiency: str = "switch"
    thermal_limit: bool = False
    ambient_C: float = 25.0
    max_winding_C: float = 125.0

    def __post_init__(self):
        self._check_drive_options()
        for name, ok in (("u_max", lambda v: v > 0), ("smoothing", lambda v: v > 0),
                         ("switch_width", lambda v: v >= 0)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (math.isfinite(v) and ok(v)):
                bound = ">= 0" if name == "switch_width" else "> 0"
                raise InputError(f"model.{name}", f"must be a finite number {bound}, got {v!r}")
        if self.parallel not in springs.PARALLEL_KINDS:
            raise InputError("model.parallel", f"one of {', '.join(springs.PARALLEL_KINDS)}, got {self.parallel!r}")

    def _check_drive_options(self):
        num = lambda v: not isinstance(v, bool) and isinstance(v, (int, float))  # noqa: E731
        if not (num(self.driver_current) and self.driver_current > 0 and not math.isnan(self.driver_current)):
            raise InputError("model.driver_current", f"must be a number > 0 (inf = no limit), got {self.driver_current!r}")
        if self.gearbox_efficiency not in GEARBOX_EFFICIENCY:
            raise InputError("model.gearbox_efficiency",
                             f"one of {', '.join(GEARBOX_EFFICIENCY)}, got {self.gearbox_efficiency!r}")
        if not isinstance(self.thermal_limit, bool):
            raise InputError("model.thermal_limit", f"must be true or false, got {self.thermal_limit!r}")
        if not (num(self.ambient_C) and math.isfinite(self.ambient_C) and -100 <= self.ambient_C <= 200):
            raise InputError("model.ambient_C", f"must be a temperature in -100..200 °C, got {self.ambient_C!r}")
        if not (num(self.max_winding_C) and math.isfinite(self.max_winding_C) and self.max_winding_C > self.ambient_C):
            raise InputError("model.max_winding_C",
                             f"must be a finite temperature above the ambient {self.ambient_C} °C, got {self.max_winding_C!r}")

    def asdict(self) -> dict:
        """The fields, leaving out the catalog-drive ones at their defaults (so the metadata and
        fingerprints of sweeps that do not use them stay as they were)."""
        out = dataclasses.asdict(self)
        for f in dataclasses.fields(self):
            if f.name in _DRIVE_OPTION_FIELDS and out[f.name] == f.default:
                del out[f.name]
        return out

    @property
    def constant_efficiency(self) -> bool:
        return self.gearbox_efficiency == "constant"


class Trajectory(NamedTuple):
    """Time series of one design over one stride, each (N,)."""

    angle: jax.Array  # θ, rad
    torque: jax.Array  # T, required actuator torque on the foot, N·m
    spring_torque: jax.Array  # T_s, N·m
    load_torque: jax.Array  # T_l = T + T_s, N·m
    output_power: jax.Array  # T·θ̇, W (required biological power)
    drive: Drive


Metrics = NamedTuple("Metrics", [(name, jax.Array) for name in quantities.METRIC_NAMES] + [("valid", jax.Array)])
Metrics.__doc__ = """Per-design results: the ``quantities.METRICS`` (names are the JSON keys of ``ankle-jax
evaluate``) and ``valid`` (the design is inside the model's domain)."""

CONSTRAINTS = quantities.CONSTRAINTS


def _peak_ratio(x: jax.Array, limit: ArrayLike) -> jax.Array:
    return jnp.max(jnp.abs(x)) / limit


def constraint_ratios(d: Drive, motor: Motor, options: "ModelOptions",
                      peak: Callable[[jax.Array, ArrayLike], jax.Array] = _peak_ratio) -> jax.Array:
    """Constraint ratios of eqs. (8)–(11) in ``CONSTRAINTS`` order, (4,); feasible iff all ≤ 1.

    Peak speed / max speed, RMS motor torque k_t·I / continuous torque (eq. 9), peak current /
    max current (the smaller of the motor's and ``options.driver_current``), peak |U| / supply voltage. ``peak(signal, limit)`` is the maximum of
    |signal| / limit; refinement passes a smooth upper bound of it.
    """
    return jnp.stack([
        peak(d.speed, motor.speed_max),
        jnp.sqrt(jnp.mean(jnp.square(motor.k_t * d.current))) / motor.torque_cont,
        peak(d.current, jnp.minimum(motor.current_max, options.driver_current)),
        peak(d.voltage, options.u_max),
    ])


def simulate(design: Design, motor: Motor, gait: Gait, options: ModelOptions = ModelOptions()) -> Trajectory:
    """Load-side and motor-side signals of one design (eqs. 1–7)."""
    load = springs.load_torque(
        gait.torque, gait.angle, design.k_p, design.theta_eq,
        kind=options.parallel, smoothing=options.smoothing,
    )
    kin = springs.gearbox_kinematics(load, gait.angle, design.compliance)
    d = drive(load, kin, design.n, motor, switch_width=options.switch_width,
              constant_efficiency=options.constant_efficiency)
    return Trajectory(
        angle=gait.angle[0],
        torque=gait.torque[0],
        spring_torque=load[0] - gait.torque[0],
        load_torque=load[0],
        output_power=gait.torque[0] * gait.angle[1],
        drive=d,
    )


def electrical_power(d: Drive, motor: Motor) -> jax.Array:
    """Terminal power U·I, W (eq. 13's integrand)."""
    return d.voltage * d.current


def electrical_energy(d: Drive, motor: Motor, dt: ArrayLike) -> jax.Array:
    """E_elec of eq. (13), J: ∫(R·I + k_t·θ̇_m)·I dt; ∫L·İ·I dt = 0 over a periodic stride (motor.py)."""
    return jnp.sum((motor.R * d.current + motor.k_t * d.speed) * d.current) * dt


def inertial_power(d: Drive, motor: Motor) -> jax.Array:
    """Power into the reflected drivetrain inertia, (J_m + J_tr)·θ̈_m·θ̇_m, W (Fig. 2)."""
    return motor.inertia * d.accel * d.speed


def motor_output_power(d: Drive, motor: Motor) -> jax.Array:
    """Rotor mechanical power (k_t·I − v_m·θ̇_m)·θ̇_m = (T_m + J·θ̈_m)·θ̇_m, W (Fig. 3)."""
    return (motor.k_t * d.current - motor.nu * d.speed) * d.speed


def losses(d: Drive, motor: Motor, dt: ArrayLike) -> tuple[jax.Array, jax.Array, jax.Array, jax.Array]:
    """Stride energies of each loss and of the work, J: (joule, viscous, gearbox, mech work)."""
    joule = jnp.sum(motor.R * d.current * d.current) * dt
    viscous = jnp.sum(motor.nu * d.speed * d.speed) * dt
    gearbox = jnp.sum((d.factor - 1.0) * d.gearbox_power) * dt
    work = jnp.sum(d.gearbox_power) * dt
    return joule, viscous, gearbox, work


def is_valid(design: Design) -> jax.Array:
    """Design inside the model's domain: n > 0, compliance ≥ 0, k_p ≥ 0, all finite."""
    leaves = (design.n, design.compliance, design.k_p, design.theta_eq)
    finite = jnp.all(jnp.stack([jnp.isfinite(x) for x in leaves]), axis=0)
    return finite & (design.n > 0) & (design.compliance >= 0) & (design.k_p >= 0)


def metrics_of(traj: Trajectory, design: Design, motor: Motor, gait: Gait, options: ModelOptions) -> Metrics:
    """Reduce a trajectory to metrics (eqs. 8–13); integrals are periodic rectangle rules."""
    d, dt = traj.drive, gait.dt
    p_mech = d.gearbox_power
    p_elec = electrical_power(d, motor)
    e_elec = electrical_energy(d, motor, dt)
    # Paper §III-C "actual efficiency": net rotor work over net electrical energy per stride.
    e_rotor = jnp.sum(motor_output_power(d, motor)) * dt
    ratios = constraint_ratios(d, motor, options)
    valid = is_valid(design)
    feasible = valid & jnp.all(ratios <= 1.0)
    return Metrics(
        P_mech_peak_W=jnp.max(jnp.abs(p_mech)),
        E_mech_abs_J=jnp.sum(jnp.abs(p_mech)) * dt,
        P_elec_peak_W=jnp.max(jnp.abs(p_elec)),
        E_elec_J=e_elec,
        E_elec_noregen_J=jnp.sum(jnp.maximum(p_elec, 0.0)) * dt,
        speed_ratio=ratios[0],
        rms_torque_ratio=ratios[1],
        peak_current_ratio=ratios[2],
        voltage_ratio=ratios[3],
        feasible=feasible,
        reflected_inertia_kgm2=motor.inertia * design.n * design.n,
        mean_motor_efficiency=e_rotor / e_elec,
        valid=valid,
    )


@in_float64
def timeseries(design: Design, motor: Motor, gait: Gait, options: ModelOptions = ModelOptions()) -> dict[str, np.ndarray]:
    """Named time series of one design over the stride (material of Figs. 2–4), SI units."""
    tr = simulate(design, motor, gait, options)
    d = tr.drive
    return {
        "time_s": gait.time, "percent_gait": gait.percent, "angle_rad": tr.angle,
        "torque_Nm": tr.torque, "spring_torque_Nm": tr.spring_torque, "load_torque_Nm": tr.load_torque,
        "motor_speed_rad_s": d.speed, "motor_accel_rad_s2": d.accel, "shaft_torque_Nm": d.shaft_torque,
        "current_A": d.current, "voltage_V": d.voltage,
        "output_power_W": tr.output_power, "gearbox_power_W": d.gearbox_power,
        "electrical_power_W": electrical_power(d, motor), "inertial_power_W": inertial_power(d, motor),
    }


@in_float64
def evaluate(design: Design, motor: Motor, gait: Gait, options: ModelOptions = ModelOptions()) -> Metrics:
    """Metrics of one design (vmap it for many). Called eagerly it runs in float64; under a
    caller's jit/vmap its dtype follows the inputs."""
    return metrics_of(simulate(design, motor, gait, options), design, motor, gait, options)


def _evaluate_batch(design, motor, gait, options):
    return jax.vmap(evaluate, in_axes=(0, None, None, None))(design, motor, gait, options)


evaluate_batch = jax.jit(_evaluate_batch, static_argnums=3)
evaluate_batch.__doc__ = "jit(vmap(evaluate)) over a batch of designs (leading axis) for one motor."


def _in_chunks(fn, design: Design, args: tuple, chunk: int):
    """``fn(part, *args)`` over fixed-size chunks of a batch of designs (1-D leaves), concatenated as
    NumPy arrays; the last chunk is padded by repeating its final design, so one compilation serves all."""
    total = int(jnp.size(design.n))
    out = []
    for start in range(0, total, chunk):
        stop = min(start + chunk, total)
        idx = np.minimum(np.arange(start, start + chunk), stop - 1)
        part = jax.tree_util.tree_map(lambda x: jnp.asarray(x)[idx], design)
        res = fn(part, *args)
        out.append(jax.tree_util.tree_map(lambda x: np.asarray(x)[: stop - start], res))
    return jax.tree_util.tree_map(lambda *xs: np.concatenate(xs), *out)


@in_float64
def evaluate_many(design: Design, motor: Motor, gait: Gait, options: ModelOptions = ModelOptions(), *,
                  chunk: int = 4096) -> Metrics:
    """``evaluate_batch`` over any number of designs (1-D leaves), in fixed-size chunks.

    The last chunk is padded by repeating its final design, so one compilation serves all.
    Returns NumPy arrays.
    """
    return _in_chunks(evaluate_batch, design, (motor, gait, options), chunk)


def _spring_mass(design: Design, gait: Gait, options: ModelOptions) -> jax.Array:
    load = springs.load_torque(gait.torque, gait.angle, design.k_p, design.theta_eq, kind=options.parallel,
                               smoothing=options.smoothing)
    return springs.spring_mass(load[0], gait.torque[0], design.compliance, design.k_p)


_spring_mass_batch = jax.jit(jax.vmap(_spring_mass, in_axes=(0, None, None)), static_argnums=2)


@in_float64
def spring_mass_many(design: Design, gait: Gait, options: ModelOptions = ModelOptions(), *, chunk: int = 4096
                     ) -> np.ndarray:
    """The springs' mass of each design on one stride, kg, float64 (``springs.spring_mass`` of its load
    torque, eq. 1: each spring sized for its peak stored energy; n plays no part). The
    ``spring_mass_kg`` of ``evaluate_drive``, without the drive."""
    return _in_chunks(_spring_mass_batch, design, (gait, options), chunk)


@in_float64
def winding_of_rms(rms_torque_ratio, motor: Motor, thermal_resistance: float, options: ModelOptions
                   ) -> tuple[np.ndarray, np.ndarray]:
    """(steady winding temperature, °C; its ratio (T − T_a)/(T_max − T_a)) of designs whose eq. (9)
    ratio is ``rms_torque_ratio``, float64: the stride's ⟨I²⟩ = (ratio·T_cont/k_t)², through
    ``motor.winding_temperature`` (as ``drive_metrics_of`` forms them from the current itself). The
    metrics of a paper motor whose TOML gives a thermal resistance, read from what a grid stores."""
    i2 = np.square(np.asarray(rms_torque_ratio, np.float64) * float(motor.torque_cont) / float(motor.k_t))
    temp = np.asarray(motor_mod.winding_temperature(i2, float(motor.R), float(thermal_resistance),
                                                    options.ambient_C), np.float64)
    return temp, (temp - options.ambient_C) / (options.max_winding_C - options.ambient_C)


DriveMetrics = NamedTuple("DriveMetrics", [(name, jax.Array) for name in quantities.DRIVE_METRIC_NAMES])
DriveMetrics.__doc__ = """What a catalog drive adds to ``Metrics``: the ``quantities.DRIVE_METRICS`` (gearbox torque
ratios, winding temperature, masses)."""


def drive_metrics_of(traj: Trajectory, design: Design, motor: Motor, gearing: Gearing, options: ModelOptions
                     ) -> DriveMetrics:
    """Gearbox torque ratios, winding temperature and masses of a catalog drive (docs: the catalog).

    The gearbox output torque is T_l through the final stage (r_s = n / r_g,
    ``motor.gearbox_output_torque``); RMS / max continuous and peak / max intermittent output
    torque (inf limits give 0). The winding temperature is ``motor.winding_temperature`` of the
    stride's mean I²; its ratio is (T − T_a)/(T_max − T_a) (inf at thermal runaway).
    """
    d = traj.drive
    stage = design.n / gearing.gearbox_ratio
    t_out = motor_mod.gearbox_output_torque(traj.load_torque, d.gearbox_power, stage, gearing.stage_efficiency,
                                            switch_width=options.switch_width,
                                            constant_efficiency=options.constant_efficiency)
    temp = motor_mod.winding_temperature(jnp.mean(d.current * d.current), motor.R, gearing.thermal_resistance,
                                         options.ambient_C)
    springs_kg = springs.spring_mass(traj.load_torque, traj.torque, design.compliance, design.k_p)
    return DriveMetrics(
        gearbox_torque_ratio=jnp.sqrt(jnp.mean(t_out * t_out)) / gearing.gearbox_torque_cont,
        gearbox_peak_torque_ratio=jnp.max(jnp.abs(t_out)) / gearing.gearbox_torque_int,
        winding_temperature_C=temp,
        winding_temperature_ratio=(temp - options.ambient_C) / (options.max_winding_C - options.ambient_C),
        spring_mass_kg=springs_kg,
        actuator_mass_kg=gearing.mass + springs_kg,
    )


def drive_feasible(m: Metrics, dm: DriveMetrics, options: ModelOptions) -> jax.Array:
    """All limits of a catalog drive ≤ 1: eqs. (8)–(11) and the gearbox's two torque limits.

    With ``options.thermal_limit`` the winding temperature replaces the RMS-current limit
    where it is known (a drive without thermal resistances keeps the RMS limit).
    """
    heat = jnp.where(jnp.isnan(dm.winding_temperature_ratio), m.rms_torque_ratio, dm.winding_temperature_ratio)
    continuous = heat if options.thermal_limit else m.rms_torque_ratio
    return (m.valid & (m.speed_ratio <= 1.0) & (continuous <= 1.0) & (m.peak_current_ratio <= 1.0)
            & (m.voltage_ratio <= 1.0) & (dm.gearbox_torque_ratio <= 1.0) & (dm.gearbox_peak_torque_ratio <= 1.0))


@in_float64
def evaluate_drive(design: Design, motor: Motor, gearing: Gearing, gait: Gait,
                   options: ModelOptions = ModelOptions()) -> tuple[Metrics, DriveMetrics]:
    """``evaluate`` of a catalog drive (design.n = r_g·r_s): its metrics, ``feasible`` over all of
    the drive's limits (``drive_feasible``), and its ``DriveMetrics``."""
    traj = simulate(design, motor, gait, options)
    m = metrics_of(traj, design, motor, gait, options)
    dm = drive_metrics_of(traj, design, motor, gearing, options)
    return m._replace(feasible=drive_feasible(m, dm, options)), dm

"""Gearbox (eqs. 4–5) and DC motor (eq. 7), and the motor catalog (Table I).

A ``Motor`` is a frozen pytree of arrays; a catalog is one stacked ``Motor`` (leading
axis = motor) with its names beside it, so sweeps ``vmap`` over motors.

Position on the efficiency switch (NOTES.md): C in eq. (5) is a hard switch on the sign of
the gearbox power by default (``switch_width = 0``), or ``C̄ + ΔC·tanh(P/width)`` for a
differentiable path (refinement, gradient tests). Either way the current jumps where the
gearbox power changes sign. ``dI/dt`` is taken between those instants (C held constant):
the L·dI/dt impulse of an instantaneous jump is left out of the voltage constraint (a real
drive spreads it over microseconds), and the stride energy is computed as
∫(R·I + k_t·θ̇_m)·I dt, since the magnetic energy ½·L·I² returns to its start value over a
periodic stride (∫ L·İ·I dt = 0, jumps included).
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ankle_jax.errors import InputError, read_toml

RPM = 2.0 * math.pi / 60.0

#: TOML field -> (Motor attribute, factor to SI, check, description of the check)
_FIELDS = {
    "rated_power_W": ("rated_power", 1.0, "pos"),
    "torque_constant_Nm_per_A": ("k_t", 1.0, "pos"),
    "viscous_friction_Nms_per_rad": ("nu", 1.0, "nonneg"),
    "resistance_ohm": ("R", 1.0, "pos"),
    "inductance_H": ("L", 1.0, "nonneg"),
    "rotor_inertia_kgm2": ("J_m", 1.0, "nonneg"),
    "gearbox_inertia_kgm2": ("J_tr", 1.0, "nonneg"),
    "max_speed_rpm": ("speed_max", RPM, "pos"),
    "max_continuous_torque_Nm": ("torque_cont", 1.0, "pos"),
    "max_current_A": ("current_max", 1.0, "pos"),
    "motor_efficiency": ("eta_m", 1.0, "eff"),
    "gearbox_efficiency": ("eta_tr", 1.0, "eff"),
}
_CHECKS = {
    "pos": (lambda v: v > 0, "must be > 0"),
    "nonneg": (lambda v: v >= 0, "must be >= 0"),
    "eff": (lambda v: 0 < v <= 1, "must be in (0, 1]"),
}


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Motor:
    """DC motor with its gearbox, SI units (speed_max in rad/s). Leaves may carry a motor axis."""

    k_t: jax.Array
    nu: jax.Array
    R: jax.Array
    L: jax.Array
    J_m: jax.Array
    J_tr: jax.Array
    speed_max: jax.Array
    torque_cont: jax.Array
    current_max: jax.Array
    eta_m: jax.Array
    eta_tr: jax.Array
    rated_power: jax.Array

    @property
    def inertia(self):
        """Motor plus gearbox inertia at the motor shaft, J_m + J_tr."""
        return self.J_m + self.J_tr

    def astype(self, dtype) -> "Motor":
        return jax.tree_util.tree_map(lambda x: jnp.asarray(x, dtype), self)


@dataclasses.dataclass(frozen=True)
class Catalog:
    """Named motors, stacked into one ``Motor`` pytree along axis 0, smallest first."""

    names: tuple[str, ...]
    motors: Motor
    entries: tuple[dict, ...]  # the raw TOML tables, for cube metadata

    def __getitem__(self, name: str) -> Motor:
        if name not in self.names:
            raise InputError(f"motor: unknown motor {name!r} (catalog has {', '.join(self.names)})")
        i = self.names.index(name)
        return jax.tree_util.tree_map(lambda x: x[i], self.motors)

    def subset(self, names) -> "Catalog":
        for n in names:
            self[n]  # raises on unknown names
        idx = np.asarray([self.names.index(n) for n in names])
        return Catalog(
            tuple(names),
            jax.tree_util.tree_map(lambda x: x[idx], self.motors),
            tuple(self.entries[i] for i in idx),
        )


def motor_from_table(name: str, table: dict) -> Motor:
    """Validate one catalog entry; the message names the motor and the field."""
    values = {}
    for field, (attr, factor, check) in _FIELDS.items():
        if field not in table:
            raise InputError(f"motor {name}: missing field {field!r}")
        v = table[field]
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise InputError(f"motor {name}: field {field!r} must be a finite number, got {v!r}")
        ok, what = _CHECKS[check]
        if not ok(v):
            raise InputError(f"motor {name}: field {field!r} {what}, got {v!r}")
        values[attr] = jnp.asarray(float(v) * factor)
    unknown = set(table) - set(_FIELDS) - {"part_number", "note"}
    if unknown:
        raise InputError(f"motor {name}: unknown field {sorted(unknown)[0]!r}")
    return Motor(**values)


def load_catalog(*paths: str | Path) -> Catalog:
    """The built-in catalog (``data/motors.toml``) plus any user files; later names override."""
    from ankle_jax.gait import data_path

    tables: dict[str, dict] = {}
    for p in (data_path("motors.toml"), *paths):
        doc = read_toml(p, "motor catalog")
        for name, table in doc.items():
            if not isinstance(table, dict):
                raise InputError(f"motor catalog: {p}: {name!r} is not a [motor] table")
            tables[name] = table
    motors = {n: motor_from_table(n, t) for n, t in tables.items()}
    names = tuple(sorted(motors, key=lambda n: (float(motors[n].rated_power), n)))
    stacked = jax.tree_util.tree_map(lambda *xs: jnp.stack(xs), *(motors[n] for n in names))
    return Catalog(names, stacked, tuple(tables[n] for n in names))


def efficiency_factor(power, eta, width: float = 0.0):
    """C of eq. (5): 1/η_tr when the gearbox transmits power to the load, η_tr when it is driven back."""
    if width == 0.0:
        return jnp.where(power > 0, 1.0 / eta, eta)
    mid, half = 0.5 * (1.0 / eta + eta), 0.5 * (1.0 / eta - eta)
    return mid + half * jnp.tanh(power / width)


class Drive(NamedTuple):
    """Motor-side signals over the stride, each (N,)."""

    speed: jax.Array  # θ̇_m, rad/s (eq. 6)
    accel: jax.Array  # θ̈_m, rad/s² (eq. 14)
    shaft_torque: jax.Array  # T_m = C·T_l/n, N·m (eq. 4)
    current: jax.Array  # I, A (eq. 7)
    current_rate: jax.Array  # dI/dt between switch instants, A/s
    voltage: jax.Array  # U = L·İ + R·I + k_t·θ̇_m, V (eq. 7)
    gearbox_power: jax.Array  # P_mech = T_l·θ̇_m/n, W (eq. 5)
    factor: jax.Array  # C (eq. 5)


def drive(load, kinematics, n, motor: Motor, *, switch_width: float = 0.0) -> Drive:
    """Gearbox and DC motor (eqs. 4–7) for a load torque (4, N) and gearbox kinematics (3, N)."""
    speed, accel, jerk = n * kinematics[0], n * kinematics[1], n * kinematics[2]
    power = load[0] * kinematics[0]
    c = efficiency_factor(power, motor.eta_tr, switch_width)
    shaft = c * load[0] / n
    j = motor.inertia
    current = (j * accel + shaft + motor.nu * speed) / motor.k_t
    rate = (j * jerk + c * load[1] / n + motor.nu * accel) / motor.k_t
    voltage = motor.L * rate + motor.R * current + motor.k_t * speed
    return Drive(speed, accel, shaft, current, rate, voltage, power, c)

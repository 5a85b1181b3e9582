"""Gearbox (eqs. 4–5) and DC motor (eq. 7).

A ``Motor`` is a frozen pytree of arrays (leaves may carry a motor axis, see
``catalog.Catalog``), so sweeps ``vmap`` over motors.

Position on the efficiency switch (docs: the model): C in eq. (5) is a hard switch on the sign of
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
from typing import NamedTuple

import jax
import jax.numpy as jnp
from jax.typing import ArrayLike, DTypeLike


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
    def inertia(self) -> jax.Array:
        """Motor plus gearbox inertia at the motor shaft, J_m + J_tr."""
        return self.J_m + self.J_tr

    def astype(self, dtype: DTypeLike) -> "Motor":
        return jax.tree_util.tree_map(lambda x: jnp.asarray(x, dtype), self)


def efficiency_factor(power: ArrayLike, eta: ArrayLike, width: float = 0.0) -> jax.Array:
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


def drive(load: jax.Array, kinematics: jax.Array, n: ArrayLike, motor: Motor, *, switch_width: float = 0.0) -> Drive:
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

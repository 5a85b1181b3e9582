"""Motor catalogs (Table I): validated TOML entries stacked into one ``Motor`` pytree.

A catalog is one stacked ``Motor`` (leading axis = motor, smallest rated power first) with
its names and raw entries beside it, so sweeps ``vmap`` over motors and cubes can store the
entries they used.
"""

from __future__ import annotations

import dataclasses
import math
import warnings
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from ankle_jax._data import data_path
from ankle_jax._precision import in_float64
from ankle_jax.errors import InputError, InputWarning, quote, read_toml, token
from ankle_jax.physics.motor import Gearing, Motor
from ankle_jax.quantities import RPM_TO_RAD_S

#: TOML field -> (Motor attribute, factor to SI, check, description of the check)
_FIELDS = {
    "rated_power_W": ("rated_power", 1.0, "pos"),
    "torque_constant_Nm_per_A": ("k_t", 1.0, "pos"),
    "viscous_friction_Nms_per_rad": ("nu", 1.0, "nonneg"),
    "resistance_ohm": ("R", 1.0, "pos"),
    "inductance_H": ("L", 1.0, "nonneg"),
    "rotor_inertia_kgm2": ("J_m", 1.0, "nonneg"),
    "gearbox_inertia_kgm2": ("J_tr", 1.0, "nonneg"),
    "max_speed_rpm": ("speed_max", RPM_TO_RAD_S, "pos"),
    "max_continuous_torque_Nm": ("torque_cont", 1.0, "pos"),
    "max_current_A": ("current_max", 1.0, "pos"),
    "motor_efficiency": ("eta_m", 1.0, "eff"),
    "gearbox_efficiency": ("eta_tr", 1.0, "eff"),
}
#: Optional TOML fields -> (Gearing attribute, check, value when absent): what a paper motor adds as
#: a drive of the drive engine (``Catalog.drives``). mass_kg: motor + gearbox, kg (absent: 0, the
#: actuator mass is then the springs' alone); thermal_resistance_K_per_W: winding to ambient
#: Rth1 + Rth2 (absent: unknown, the RMS limit stays).
_OPTIONAL = {
    "mass_kg": ("mass", "nonneg", 0.0),
    "thermal_resistance_K_per_W": ("thermal_resistance", "pos", math.nan),
}
_CHECKS = {
    "pos": (lambda v: v > 0, "must be > 0"),
    "nonneg": (lambda v: v >= 0, "must be >= 0"),
    "eff": (lambda v: 0 < v <= 1, "must be in (0, 1]"),
}

#: Plausible ranges of DC-motor catalog values (TOML units), for the warnings on user files:
#: a value outside is most likely in other units (mN·m/A, g·cm², mH, ...).
PLAUSIBLE = {
    "rated_power_W": (1.0, 1e4),
    "torque_constant_Nm_per_A": (1e-3, 1.0),
    "viscous_friction_Nms_per_rad": (0.0, 1e-2),
    "resistance_ohm": (1e-3, 100.0),
    "inductance_H": (0.0, 0.1),
    "rotor_inertia_kgm2": (0.0, 1e-2),
    "gearbox_inertia_kgm2": (0.0, 1e-2),
    "max_speed_rpm": (100.0, 1e5),
    "max_continuous_torque_Nm": (1e-3, 20.0),
    "max_current_A": (0.05, 1000.0),
    "motor_efficiency": (0.3, 1.0),
    "gearbox_efficiency": (0.3, 1.0),
    "mass_kg": (0.01, 20.0),
    "thermal_resistance_K_per_W": (0.1, 100.0),
}


def implausible(table: Mapping[str, Any], labels: Mapping[str, str] | None = None) -> list[str]:
    """'field = value (plausible lo-hi)' for each finite value of an entry outside ``PLAUSIBLE``
    (``table`` in the TOML fields and units); ``labels`` names a field as another format's file
    does (an MGDB column), the field's own name otherwise."""
    out = []
    for field, (lo, hi) in PLAUSIBLE.items():
        v = table.get(field)
        if isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) and not lo <= v <= hi:
            out.append(f"{(labels or {}).get(field, field)} = {v:g} (plausible {lo:g}-{hi:g})")
    return out


@dataclasses.dataclass(frozen=True)
class Catalog:
    """Named motors, stacked into one ``Motor`` pytree along axis 0, smallest first."""

    names: tuple[str, ...]
    motors: Motor
    entries: tuple[dict[str, Any], ...]  # the raw TOML tables, for cube metadata

    def __getitem__(self, name: str) -> Motor:
        if name not in self.names:
            raise InputError("motor", f"unknown motor {quote(name)} (catalog has {', '.join(self.names)})")
        i = self.names.index(name)
        return jax.tree_util.tree_map(lambda x: x[i], self.motors)

    def subset(self, names: Iterable[str]) -> "Catalog":
        for n in names:
            self[n]  # raises on unknown names
        idx = np.asarray([self.names.index(n) for n in names])
        return Catalog(
            tuple(names),
            jax.tree_util.tree_map(lambda x: x[idx], self.motors),
            tuple(self.entries[i] for i in idx),
        )

    def drives(self, pairs, *, stage_efficiency: float = 1.0) -> tuple[Motor, Gearing]:
        """Stacked ``Motor`` and ``Gearing`` of (motor name, None) pairs, NumPy float64: each paper
        motor as a drive with an ideal gearbox, the interface of ``mgdb.MgdbCatalog.drives``.

        The motor's own ``gearbox_efficiency`` is its η_tr (eq. 5) and its gearbox inertia its
        J_tr, as ``model.evaluate`` takes them; the ideal gearbox adds r_g = 1 (so n = the ratio
        axis itself), no torque limits (inf), stage efficiency ``stage_efficiency`` (1: η_tr
        unchanged), the thermal resistance of the entry's ``thermal_resistance_K_per_W`` (nan:
        unknown) and the mass of its ``mass_kg`` (motor + gearbox, kg; 0 where the entry has none,
        so the actuator mass is the springs' alone).
        """
        if isinstance(stage_efficiency, bool) or not (isinstance(stage_efficiency, (int, float))
                                                      and 0 < stage_efficiency <= 1):
            raise InputError("stage_efficiency", f"must be in (0, 1], got {stage_efficiency!r}")
        for m, g in pairs:
            self[m]  # raises on unknown names
            if g not in (None, ""):
                raise InputError("gearbox", f"motor {token(m)} of a motor TOML has an ideal gearbox (none to name), "
                                            f"got {quote(g)}")
        idx = np.asarray([self.names.index(m) for m, _ in pairs], dtype=np.int64)
        motor = jax.tree_util.tree_map(lambda x: np.asarray(x, np.float64)[idx], self.motors)
        motor = dataclasses.replace(motor, eta_tr=motor.eta_tr * float(stage_efficiency))
        opt = {attr: np.asarray([float(self.entries[i].get(field, none)) for i in idx], np.float64)
               for field, (attr, _, none) in _OPTIONAL.items()}
        ones = np.ones(len(idx))
        gearing = Gearing(gearbox_ratio=ones, stage_efficiency=ones * float(stage_efficiency),
                          gearbox_torque_cont=ones * math.inf, gearbox_torque_int=ones * math.inf, **opt)
        return motor, gearing

    def mass_note(self, names: Iterable[str] | None = None) -> str:
        """What an answer says of the motors (default every one) whose table gives no ``mass_kg``: their
        actuator mass is the springs' alone; "" where each gives one."""
        return massless_note([n for n in (self.names if names is None else names)
                              if "mass_kg" not in self.entries[self.names.index(n)]])

    def drive_name(self, motor_key: str, gearbox_key: str | None = None) -> str:
        """A paper motor's drive in words: the motor's name (its gearbox is ideal, unnamed)."""
        return motor_key

    def drive(self, motor_key: str, gearbox_key: str | None = None, *, stage_efficiency: float = 1.0
              ) -> tuple[Motor, Gearing]:
        """The ``Motor`` and ``Gearing`` of one paper motor as a drive (``drives``), float64."""
        motors, gearing = self.drives([(motor_key, gearbox_key)], stage_efficiency=stage_efficiency)
        return jax.tree_util.tree_map(lambda x: x[0], motors), jax.tree_util.tree_map(lambda x: x[0], gearing)


@in_float64
def motor_from_table(name: str, table: Mapping[str, Any]) -> Motor:
    """Validate one catalog entry; the message names the motor and the field."""
    values = {}
    for field, (attr, factor, check) in _FIELDS.items():
        if field not in table:
            raise InputError("motor catalog", f"motor {token(name)}: missing field {field!r}")
        v = table[field]
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise InputError("motor catalog", f"motor {token(name)}: field {field!r} must be a finite number, got {token(repr(v))}")
        ok, what = _CHECKS[check]
        if not ok(v):
            raise InputError("motor catalog", f"motor {token(name)}: field {field!r} {what}, got {v!r}")
        values[attr] = jnp.asarray(float(v) * factor)
    for field, (_, check, _) in _OPTIONAL.items():
        if field in table:
            v = table[field]
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise InputError("motor catalog", f"motor {token(name)}: field {field!r} must be a finite number, "
                                                  f"got {token(repr(v))}")
            ok, what = _CHECKS[check]
            if not ok(v):
                raise InputError("motor catalog", f"motor {token(name)}: field {field!r} {what}, got {v!r}")
    unknown = set(table) - set(_FIELDS) - set(_OPTIONAL) - {"part_number", "note"}
    if unknown:
        raise InputError("motor catalog", f"motor {token(name)}: unknown field {quote(sorted(unknown)[0])}")
    return Motor(**values)


@in_float64
def from_tables(tables: Mapping[str, Mapping[str, Any]]) -> Catalog:
    """A catalog of validated entries (name -> TOML table), ordered by rated power, then name."""
    motors = {n: motor_from_table(n, t) for n, t in tables.items()}
    names = tuple(sorted(motors, key=lambda n: (float(motors[n].rated_power), n)))
    stacked = jax.tree_util.tree_map(lambda *xs: np.stack(xs), *(motors[n] for n in names))
    return Catalog(names, stacked, tuple(tables[n] for n in names))


def load_catalog(*paths: str | Path) -> Catalog:
    """The built-in catalog (``data/motors.toml``) plus any user files; later names override.

    A user file's motor that replaces one of the same name, and a user value outside the
    ``PLAUSIBLE`` range, are accepted with an ``InputWarning`` naming the motor (and field).
    """
    tables: dict[str, dict] = {}
    origin: dict[str, str] = {}
    for i, p in enumerate((data_path("motors.toml"), *paths)):
        doc = read_toml(p, "motor catalog")
        for name, table in doc.items():
            if not isinstance(table, dict):
                raise InputError("motor catalog", f"{p}: {quote(name)} is not a [motor] table")
            if i and name in tables:
                warnings.warn(f"{p}: motor {token(name)} replaces the {origin[name]} motor of that name",
                              InputWarning, stacklevel=2)
            tables[name], origin[name] = table, "built-in" if i == 0 else str(p)
    catalog = from_tables(tables)  # errors first: a warning only for entries that are valid
    for name, where in origin.items():
        if where != "built-in":
            for what in implausible(tables[name]):
                warnings.warn(f"{where}: motor {token(name)}: {what}; check its units", InputWarning, stacklevel=2)
    return catalog


def massless_note(names: Iterable[str]) -> str:
    """The note on paper motors without ``mass_kg`` (``Catalog.mass_note``); "" for none."""
    names = list(names)
    if not names:
        return ""
    return (f"{', '.join(names)}: no mass_kg in the motor TOML, so the actuator mass is the springs' alone "
            "(the motor's own, unknown, counts as 0)")

"""The one registry of quantities: every metric, design axis and derived objective, with its unit.

Cube datasets, ``evaluate`` output, Pareto objectives, refinement objectives, plot labels and
report tables all read their names, units, senses and labels here. Adding a metric is one
``Quantity`` line in ``METRICS`` plus its computation in ``model.metrics_of`` (and the sweep
kernel's closed form).

Unit conversions, one constant per direction: ``RPM_TO_RAD_S`` and ``RAD_S_TO_RPM``; ``J_PER_WH``.
"""

from __future__ import annotations

import dataclasses
import math

RPM_TO_RAD_S = 2.0 * math.pi / 60.0
RAD_S_TO_RPM = 60.0 / (2.0 * math.pi)
J_PER_WH = 3600.0


@dataclasses.dataclass(frozen=True)
class Quantity:
    """A named quantity.

    unit: for people (tables, axis labels; "" for ratios); storage_unit: the HDF5 ``units``
    attribute (UDUNITS spelling, "1" for ratios); sense: "min" or "max" as an objective;
    label: a short description; limit: for a constraint ratio, the limit it measures (the
    design is feasible when every ratio is ≤ 1); dtype: how a cube stores it (None: not
    stored, derived when read); symbol: the paper's symbol, for axis labels; short: a few
    characters naming it where many axes share a figure (``compact``).
    """

    name: str
    unit: str
    storage_unit: str
    sense: str
    label: str
    limit: str | None = None
    dtype: str | None = "float32"
    symbol: str = ""
    short: str = ""

    @property
    def compact(self) -> str:
        """'short [unit]' (the symbol where no short name is given): an axis of a parallel-coordinates plot."""
        text = self.short or self.symbol or self.label
        return f"{text} [{self.unit}]" if self.unit else text

    @property
    def axis_label(self) -> str:
        """'label symbol [unit]' for figure axes and table headers."""
        text = f"{self.label} {self.symbol}".strip()
        return f"{text} [{self.unit}]" if self.unit else text


_Q = Quantity
#: Per-design metrics in ``model.Metrics`` order (paper eqs. 8–13), as stored in cubes.
METRICS = (
    _Q("P_mech_peak_W", "W", "W", "min", "peak mechanical power", short="peak P_mech"),
    _Q("E_mech_abs_J", "J", "J", "min", "absolute mechanical energy per stride", short="|E_mech|"),
    _Q("P_elec_peak_W", "W", "W", "min", "peak electrical power", short="peak P_elec"),
    _Q("E_elec_J", "J", "J", "min", "electrical energy per stride", short="E_elec"),
    _Q("E_elec_noregen_J", "J", "J", "min", "electrical energy per stride, no regeneration", short="E_elec, no regen"),
    _Q("speed_ratio", "", "1", "min", "peak speed / max speed", limit="speed limit", short="speed / max"),
    _Q("rms_torque_ratio", "", "1", "min", "RMS torque / continuous torque", limit="RMS (continuous) torque",
       short="RMS torque / cont."),
    _Q("peak_current_ratio", "", "1", "min", "peak current / max current", limit="peak current", short="peak I / max"),
    _Q("voltage_ratio", "", "1", "min", "peak voltage / supply voltage", limit="supply voltage",
       short="peak U / supply"),
    _Q("feasible", "", "1", "max", "all constraint ratios ≤ 1", dtype="uint8", short="feasible"),
    _Q("reflected_inertia_kgm2", "kg·m²", "kg*m^2", "min", "reflected inertia", short="J_reflected"),
    _Q("mean_motor_efficiency", "", "1", "max", "mean motor efficiency", short="mean η_motor"),
)
#: Design axes of a grid (catalog units: k_s in N·m/rad with inf = rigid, θ_eq in degrees).
AXES = (
    _Q("n", "", "1", "min", "gear ratio", dtype=None, symbol="n"),
    _Q("k_s", "N·m/rad", "N*m/rad", "max", "series stiffness", dtype=None, symbol="k_s"),  # stiffer = smaller
    _Q("k_p", "N·m/rad", "N*m/rad", "min", "parallel stiffness", dtype=None, symbol="k_p"),
    _Q("theta_eq_deg", "°", "degree", "min", "equilibrium angle", dtype=None, symbol="θ_eq"),
)
#: Objectives derived from stored metrics when a cube is read.
DERIVED = (
    _Q("motor_speed_peak_rpm", "rpm", "rpm", "min", "peak motor speed", dtype=None, short="peak motor speed"),
)

#: Metrics of a catalog drive (gearbox limits, heat, mass), beside ``METRICS``, in
#: ``model.DriveMetrics`` order (docs: the catalog).
DRIVE_METRICS = (
    _Q("gearbox_torque_ratio", "", "1", "min", "RMS gearbox output torque / continuous torque",
       limit="gearbox continuous torque", short="RMS gearbox T / cont."),
    _Q("gearbox_peak_torque_ratio", "", "1", "min", "peak gearbox output torque / intermittent torque",
       limit="gearbox intermittent torque", short="peak gearbox T / int."),
    _Q("winding_temperature_C", "°C", "degC", "min", "steady winding temperature", short="T_winding"),
    _Q("winding_temperature_ratio", "", "1", "min", "winding temperature rise / allowed rise",
       limit="winding temperature", short="winding rise / allowed"),
    _Q("spring_mass_kg", "kg", "kg", "min", "spring mass estimate", short="spring mass"),
    _Q("actuator_mass_kg", "kg", "kg", "min", "motor + gearbox + spring mass", short="actuator mass"),
)
#: Design axes of a catalog-drive sweep beside the spring axes (the drive itself is a label axis).
DRIVE_AXES = (
    _Q("stage_ratio", "", "1", "min", "final stage ratio", dtype=None, symbol="r_s"),
)
DRIVE_METRIC_NAMES = tuple(q.name for q in DRIVE_METRICS)
#: The day's aggregates of a gait-set sweep (Σ over conditions of strides per day × energy per stride).
SET_METRICS = (
    _Q("E_elec_weighted_J", "J/day", "J/day", "min", "electrical energy per day", short="E_day"),
    _Q("E_elec_noregen_weighted_J", "J/day", "J/day", "min", "electrical energy per day, no regeneration",
       short="E_day, no regen"),
    _Q("binding_ratio", "", "1", "min", "largest constraint ratio of the day", short="largest ratio"),
)
#: What a day's catalog drive is judged by (a drive file over a gait set): the day's energy in Wh
#: (``E_elec_weighted_J`` / 3600), the actuator's mass for the day (the largest over conditions,
#: the springs sized for each) and that plus the day's battery cells.
DAY_DRIVE_METRICS = (
    _Q("E_elec_weighted_Wh", "Wh/day", "W*h/day", "min", "electrical energy per day", dtype=None, short="E_day"),
    _Q("E_elec_noregen_weighted_Wh", "Wh/day", "W*h/day", "min", "electrical energy per day, no regeneration",
       dtype=None, short="E_day, no regen"),
    _Q("actuator_mass_day_kg", "kg", "kg", "min", "actuator mass for the day", short="actuator mass, day"),
    _Q("system_mass_kg", "kg", "kg", "min", "actuator + the day's battery mass", dtype=None, short="system mass"),
)
#: A catalog drive's constraint ratios beside ``CONSTRAINTS`` (the winding temperature's only
#: with ``ModelOptions.thermal_limit``, in place of the RMS one).
DRIVE_CONSTRAINTS = tuple(q.name for q in DRIVE_METRICS if q.limit is not None)

REGISTRY: dict[str, Quantity] = {q.name: q for q in (*METRICS, *AXES, *DERIVED, *DRIVE_METRICS, *DRIVE_AXES,
                                                     *SET_METRICS, *DAY_DRIVE_METRICS)}
METRIC_NAMES = tuple(q.name for q in METRICS)
#: The constraint ratios of eqs. (8)–(11), in order.
CONSTRAINTS = tuple(q.name for q in METRICS if q.limit is not None)
#: Metrics a refinement or Pareto front can optimize (all but the flag).
OBJECTIVE_METRICS = tuple(q.name for q in METRICS if q.name != "feasible")
#: Everything a Pareto front can use as an objective.
OBJECTIVES = (*OBJECTIVE_METRICS, *(q.name for q in DERIVED), *(q.name for q in AXES))


def get(name: str) -> Quantity:
    """The registry entry of ``name`` (KeyError for unknown names)."""
    return REGISTRY[name]


def label(name: str) -> str:
    """'name [unit]', e.g. 'E_elec_J [J]' (names as the tools print them)."""
    q = REGISTRY.get(name)
    return f"{name} [{q.unit}]" if q is not None and q.unit else name


def per_condition(name: str) -> tuple[str, str | None] | None:
    """A gait set's value of a metric over its conditions, by name: '<metric>_worst' -> (metric, None),
    its worst condition's; '<metric>@<condition>' -> (metric, condition), one condition's; None for
    any other name (a registered one among them). The one reading of these names."""
    if name in REGISTRY:
        return None
    metric, at, cond = name.partition("@")
    if at:
        return (metric, cond) if metric in REGISTRY and cond else None
    base = name.removesuffix("_worst")
    return (base, None) if base != name and base in REGISTRY else None


def _of_conditions(name: str) -> tuple[Quantity | None, str]:
    """A set objective's metric and words (``per_condition``): ', worst condition' or ', in <condition>';
    (None, "") for any other name."""
    got = per_condition(name)
    if got is None:
        return None, ""
    return REGISTRY[got[0]], ", worst condition" if got[1] is None else f", in {got[1]}"


def axis_label(name: str) -> str:
    """The registry's 'label symbol [unit]' for a figure axis (``name`` itself where not registered)."""
    q = REGISTRY.get(name)
    base, words = _of_conditions(name)
    if base is not None:  # a set objective: the metric's worst condition, or one condition's
        return f"{base.label}{words}" + (f" [{base.unit}]" if base.unit else "")
    return q.axis_label if q is not None else name


def _shown_as(name: str) -> tuple[str, str, float]:
    """(short name, unit, scale) a stored value is shown with: the registry's short name (its symbol,
    else its name), a metric's worst condition or one condition's so named, the day's energies (J/day)
    in Wh/day."""
    base, words = _of_conditions(name)
    q = base or REGISTRY.get(name)
    if q is None:
        return name, "", 1.0
    scale = 1.0
    if q.unit == "J/day" and f"{q.name[:-2]}_Wh" in REGISTRY:
        q, scale = REGISTRY[f"{q.name[:-2]}_Wh"], 1.0 / J_PER_WH
    return (q.short or q.symbol or q.name) + words, q.unit, scale


def shown(name: str, value: float) -> str:
    """'E_day 22.96 Wh/day', 'actuator mass, day 0.6737 kg': a stored value as a person reads it
    (``_shown_as``; 4 significant digits)."""
    text, unit, scale = _shown_as(name)
    return f"{text} {value * scale:.4g}" + (f" {unit}" if unit else "")


def heading(name: str) -> tuple[str, float]:
    """('E_day [Wh/day]', scale): a table column's heading of a stored quantity and the factor its
    stored values are shown with (``_shown_as``)."""
    text, unit, scale = _shown_as(name)
    return (f"{text} [{unit}]" if unit else text), scale


def figure_axis(name: str) -> tuple[str, float]:
    """(figure axis label, scale): ``axis_label`` of the quantity a stored value is shown as, the
    day's energies (J/day) in Wh/day (``_shown_as``), and the factor its stored values are drawn with."""
    _, _, scale = _shown_as(name)
    return (axis_label(name), 1.0) if scale == 1.0 else (axis_label(f"{name[:-2]}_Wh"), scale)


def energy(regen: bool = True) -> str:
    """The electrical energy per stride a sweep, a cube or an answer counts: ``E_elec_J`` (eq. 13, with
    regeneration) or ``E_elec_noregen_J`` (its positive part only)."""
    return "E_elec_J" if regen else "E_elec_noregen_J"


def count(k: int, noun: str) -> str:
    """'1 condition', '7 conditions': a count in words, as every layer's text says one."""
    return f"{k} {noun}{'' if k == 1 else 's'}"

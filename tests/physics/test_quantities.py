"""The registry of quantities is the one source of metric names, units and senses."""

import math

import numpy as np

import ankle_jax as aj
from ankle_jax.store import cube
from ankle_jax.physics import model
from ankle_jax import quantities


def test_metrics_come_from_the_registry():
    assert model.Metrics._fields == (*quantities.METRIC_NAMES, "valid")
    assert cube.METRICS == quantities.METRIC_NAMES
    assert model.CONSTRAINTS == ("speed_ratio", "rms_torque_ratio", "peak_current_ratio", "voltage_ratio")
    assert aj.quantities is quantities


def test_every_quantity_has_units_sense_and_label():
    for q in quantities.REGISTRY.values():
        assert q.sense in ("min", "max") and q.label and q.storage_unit, q
        assert (q.limit is not None) == (q.name in quantities.CONSTRAINTS + quantities.DRIVE_CONSTRAINTS)
    assert quantities.get("mean_motor_efficiency").sense == "max" and quantities.get("k_s").sense == "max"
    assert quantities.label("E_elec_J") == "E_elec_J [J]" and quantities.label("speed_ratio") == "speed_ratio"


def test_one_conversion_constant_per_direction():
    assert math.isclose(quantities.RPM_TO_RAD_S * quantities.RAD_S_TO_RPM, 1.0, rel_tol=1e-15)
    assert quantities.RPM_TO_RAD_S == 2 * math.pi / 60


def test_axis_map_and_inverse_of_make(x64):
    assert set(model.AXIS_OF) == set(model.Design.__dataclass_fields__)
    d = model.Design.make([250.0, 300.0], k_s=[400.0, math.inf], k_p=[560.0, 0.0], theta_eq_deg=[-1.0, 2.0])
    back = d.to_axes()
    assert back["k_s"][1] == math.inf and abs(back["k_s"][0] - 400.0) < 1e-9
    assert abs(back["theta_eq_deg"][0] + 1.0) < 1e-12
    again = model.Design.from_axes(back)
    for field in model.AXIS_OF:
        np.testing.assert_allclose(getattr(again, field), getattr(d, field), rtol=1e-12, atol=0)


def test_every_quantity_has_a_compact_axis_label_that_is_not_its_name():
    """A parallel-coordinates axis reads the registry's few words and unit, never a raw name."""
    for name, q in quantities.REGISTRY.items():
        # a name shows only where it is the paper's symbol (k_s) or a word (feasible)
        assert q.compact and (name not in q.compact or name in (q.symbol, "feasible")), (name, q.compact)
        assert q.compact.endswith(f"[{q.unit}]") == bool(q.unit), (name, q.compact)
        assert len(q.compact) <= 26, (name, q.compact)  # fits one axis of a crowded figure


def test_a_stored_value_is_shown_by_its_short_name_and_unit_the_days_energy_in_wh():
    """What ``pareto`` prints: no raw names; J per day as Wh per day (the factor a table applies)."""
    assert quantities.shown("E_elec_weighted_J", 82661.2) == "E_day 22.96 Wh/day"
    assert quantities.heading("E_elec_noregen_weighted_J") == ("E_day, no regen [Wh/day]", 1 / quantities.J_PER_WH)
    assert quantities.shown("actuator_mass_day_kg", 0.673672) == "actuator mass, day 0.6737 kg"
    assert quantities.shown("speed_ratio", 0.5) == "speed / max 0.5"
    assert quantities.heading("P_elec_peak_W_worst") == ("peak P_elec, worst condition [W]", 1.0)
    assert quantities.heading("k_s") == ("k_s [N·m/rad]", 1.0)
    assert quantities.shown("colour", 2.0) == "colour 2"  # not registered: its name
    for name in quantities.REGISTRY:
        text, scale = quantities.heading(name)
        assert scale in (1.0, 1 / quantities.J_PER_WH) and "J/day" not in text, name

"""A paper motor (motor TOML) as a drive of the drive engine: an ideal gearbox (r_g = 1, no torque
limits, stage efficiency 1, thermal resistance and mass from the optional TOML fields). Its
``evaluate_drive`` is ``evaluate`` of the same design in float64, metric for metric."""

import math

import jax
import numpy as np
import pytest

import ankle_jax as aj
from ankle_jax.physics import catalog as catalog_mod
from ankle_jax.physics import model


DESIGNS = [  # (n, k_s, k_p, theta_eq_deg): rigid, series, parallel, both; feasible and not
    (120.0, math.inf, 0.0, 0.0), (80.0, 450.0, 0.0, 0.0), (200.0, math.inf, 300.0, -4.0),
    (150.0, 700.0, 250.0, 3.0), (700.0, 300.0, 0.0, 0.0), (60.0, math.inf, 0.0, 0.0)]


_EVAL = jax.jit(jax.vmap(model.evaluate, in_axes=(0, None, None, None)), static_argnums=3)
_DRIVE = jax.jit(jax.vmap(model.evaluate_drive, in_axes=(0, None, None, None, None)), static_argnums=4)


@pytest.mark.parametrize("options", [model.ModelOptions(), model.ModelOptions(u_max=40.0, driver_current=30.0,
                                                                              gearbox_efficiency="constant")])
def test_evaluate_drive_of_a_paper_motor_is_evaluate(catalog, gait, options):
    """Every shared metric, float64, over designs feasible and not (rigid, series, parallel, both)."""
    seen = set()
    with aj.float64():
        motors, gearing = catalog.drives([(name, None) for name in catalog.names])
        n, ks, kp, th = (np.asarray(c, np.float64) for c in zip(*DESIGNS))
        design = model.Design.make(n, k_s=ks, k_p=kp, theta_eq_deg=th)
        for name in catalog.names:
            m, g = catalog.drive(name)
            want = _EVAL(design, catalog[name], gait, options)
            got, extra = _DRIVE(design, m, g, gait, options)
            for k in model.Metrics._fields:
                a, b = np.asarray(getattr(got, k)), np.asarray(getattr(want, k))
                assert a.dtype == b.dtype == (bool if k in ("feasible", "valid") else np.float64), k
                np.testing.assert_array_equal(a, b, err_msg=f"{name} {k}")
            seen |= set(np.asarray(want.feasible).tolist())
            np.testing.assert_array_equal(extra.gearbox_torque_ratio, 0.0)
            np.testing.assert_array_equal(extra.gearbox_peak_torque_ratio, 0.0)
            assert np.isnan(extra.winding_temperature_C).all()  # no thermal resistance in Table I
            np.testing.assert_array_equal(extra.actuator_mass_kg, extra.spring_mass_kg)  # no mass in Table I
    assert seen == {True, False}
    assert np.all(gearing.gearbox_ratio == 1.0) and np.all(np.isinf(gearing.gearbox_torque_cont))
    assert np.all(gearing.stage_efficiency == 1.0) and np.all(gearing.mass == 0.0)
    np.testing.assert_array_equal(motors.eta_tr, [float(catalog[n].eta_tr) for n in catalog.names])
    np.testing.assert_array_equal(motors.J_tr, [float(catalog[n].J_tr) for n in catalog.names])


@pytest.mark.parametrize("options", [model.ModelOptions(), model.ModelOptions(parallel="bidirectional", smoothing=0.05)])
def test_spring_mass_many_is_evaluate_drives_spring_mass(gait, options):
    """``spring_mass_many`` (the springs alone, as best ranks a plain or set cube by mass) equals the
    ``spring_mass_kg`` of ``evaluate_drive`` to rounding (the compiled sums may differ in order): the
    designs above and random ones, rigid and no parallel spring among them."""
    rng = np.random.default_rng(7)
    n, ks, kp, th = (np.asarray(c, np.float64) for c in zip(*DESIGNS))
    ks = np.concatenate([ks, rng.uniform(50, 3000, 40), [np.inf] * 3])
    kp = np.concatenate([kp, rng.uniform(0, 1500, 40), [0.0, 800.0, 1e-9]])
    th = np.concatenate([th, rng.uniform(-10, 10, 40), [0.0, -10.0, 10.0]])
    n = np.concatenate([n, rng.uniform(20, 900, 43)])
    cat = aj.load_catalog()
    m, g = cat.drive(cat.names[0])
    got = model.spring_mass_many(model.Design.make(n, k_s=ks, k_p=kp, theta_eq_deg=th), gait, options, chunk=16)
    assert got.dtype == np.float64 and got.shape == n.shape and (got[:len(DESIGNS)] > 0).any()
    with aj.float64():
        design = model.Design.make(n, k_s=ks, k_p=kp, theta_eq_deg=th)
        want = _DRIVE(design, m, g, gait, options)[1].spring_mass_kg
    np.testing.assert_allclose(got, np.asarray(want), rtol=1e-13, atol=0)
    assert got[len(DESIGNS) + 40] == 0.0  # rigid, no parallel spring: nothing stored


def _table(**extra):
    t = dict(aj.load_catalog().entries[0])
    return {**t, **extra}


def test_optional_mass_and_thermal_resistance_are_the_drives_own():
    cat = catalog_mod.from_tables({"A": _table(mass_kg=0.48, thermal_resistance_K_per_W=6.5), "B": _table()})
    _, g = cat.drives([("B", None), ("A", "")])
    np.testing.assert_array_equal(g.mass, [0.0, 0.48])
    assert math.isnan(g.thermal_resistance[0]) and g.thermal_resistance[1] == 6.5
    m, g = cat.drive("A", stage_efficiency=0.9)
    assert float(m.eta_tr) == pytest.approx(0.9 * float(cat["A"].eta_tr)) and float(g.stage_efficiency) == 0.9


@pytest.mark.parametrize("field, value, words", [
    ("mass_kg", -0.1, "must be >= 0"), ("mass_kg", "1 kg", "finite number"), ("mass_kg", math.inf, "finite number"),
    ("thermal_resistance_K_per_W", 0.0, "must be > 0"), ("thermal_resistance_K_per_W", True, "finite number")])
def test_bad_optional_fields_are_one_line_naming_them(field, value, words):
    with pytest.raises(aj.InputError) as e:
        catalog_mod.from_tables({"A": _table(**{field: value})})
    assert field in str(e.value) and words in str(e.value) and "\n" not in str(e.value)


def test_a_paper_motor_names_no_gearbox_and_no_unknown_motor(catalog):
    with pytest.raises(aj.InputError) as e:
        catalog.drive("RE40", "MM_223097")
    assert e.value.field == "gearbox" and "ideal gearbox" in e.value.message
    with pytest.raises(aj.InputError) as e:
        catalog.drives([("RE99", None)])
    assert e.value.field == "motor"
    with pytest.raises(aj.InputError) as e:
        catalog.drives([("RE40", None)], stage_efficiency=1.5)
    assert e.value.field == "stage_efficiency"

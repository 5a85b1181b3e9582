"""Gait sets: TOML validation, aggregates against a plain-Python oracle, one-condition identity."""

from __future__ import annotations

import dataclasses
import math

import jax
import numpy as np
import pytest

import ankle_jax as aj
from ankle_jax.physics import gait as gait_mod
from ankle_jax.physics import gaitset as gs_mod
from ankle_jax.physics import model
from ankle_jax import quantities
from ankle_jax.physics.catalog import load_catalog
from ankle_jax.errors import InputError
from gaitsets import set_toml, NATURAL, FAST

RE40 = load_catalog()["RE40"]
PEA = model.Design.make(248.0, k_p=528.0, theta_eq_deg=-2.0)

SET = set_toml(NATURAL, FAST, ("up", "bovi2011/step_ascent", 30), mass=75.0, samples=200)


@pytest.fixture(scope="module")
def small():
    return gs_mod.from_toml(SET, name="small.toml")


def test_set_fields_and_defaults(small):
    assert small.names == ("nat", "fast", "up")
    np.testing.assert_array_equal(small.weights, [1000.0, 100.0, 30.0])
    assert all(c.gait.samples == 200 and c.gait.mass == 75.0 and c.gait.harmonics == 8 for c in small.conditions)
    assert small["up"].gait.stride_time == pytest.approx(1.6687) and not small["up"].gait.periodic
    assert small["nat"].gait.angle_offset_deg == 19.2


def _oracle_aggregates(per, weights):
    """Plain Python: Σ w·E, AND of feasible, argmax of the largest ratio (first on ties)."""
    e = 0.0
    for name in per:
        e += weights[name] * per[name]["E_elec_J"]
    worst = {n: max(per[n][k] for k in quantities.CONSTRAINTS) for n in per}
    binding = max(per, key=lambda n: worst[n])  # max() keeps the first of equal keys
    return e, all(per[n]["feasible"] for n in per), binding


def test_aggregates_equal_the_oracle(small):
    r = gs_mod.evaluate_set(PEA, RE40, small)
    e, feas, binding = _oracle_aggregates(r.conditions, dict(zip(r.names, r.weights)))
    assert r.E_elec_weighted_J == pytest.approx(e, rel=1e-14)
    assert r.feasible == feas and r.binding_condition == binding
    for c in small.conditions:  # each condition is the plain evaluate of its gait, bit for bit
        m = model.evaluate(PEA, RE40, c.gait)
        assert r.conditions[c.name]["E_elec_J"] == float(m.E_elec_J)
        assert r.conditions[c.name]["rms_torque_ratio"] == float(m.rms_torque_ratio)


def test_aggregates_on_random_and_adversarial_tables():
    rng = np.random.default_rng(3)
    for trial in range(200):
        c = int(rng.integers(1, 6))
        names = [f"c{i}" for i in range(c)]
        per = {}
        for n in names:
            ratios = {k: float(rng.choice([rng.uniform(0, 2), 1.0, 0.0])) for k in quantities.CONSTRAINTS}
            per[n] = dict(E_elec_J=float(rng.normal(40, 30)), E_elec_noregen_J=float(rng.uniform(0, 90)),
                          feasible=bool(all(v <= 1 for v in ratios.values())), **ratios)
        w = {n: float(rng.choice([0.0, rng.uniform(0, 3000)])) for n in names}
        r = gs_mod.aggregate(per, w)
        e, feas, binding = _oracle_aggregates(per, w)
        assert r.E_elec_weighted_J == pytest.approx(e, rel=1e-12, abs=1e-9)
        assert r.feasible == feas and r.binding_condition == binding


def test_weights_scale_linearly_and_feasibility_is_the_and(small):
    r = gs_mod.evaluate_set(PEA, RE40, small)
    scaled = gs_mod.GaitSet(tuple(dataclasses.replace(c, weight=3.0 * c.weight) for c in small.conditions))
    r3 = gs_mod.evaluate_set(PEA, RE40, scaled)
    assert r3.E_elec_weighted_J == pytest.approx(3.0 * r.E_elec_weighted_J, rel=1e-14)
    assert r3.feasible == r.feasible and r3.binding_condition == r.binding_condition
    # the paper's PEA optimum: feasible at natural speed, not at fast speed or on the step -> not for the set
    assert r.conditions["nat"]["feasible"] and not r.conditions["fast"]["feasible"] and not r.feasible
    only_nat = gs_mod.GaitSet((small["nat"],))
    assert gs_mod.evaluate_set(PEA, RE40, only_nat).feasible


def test_one_condition_set_equals_the_plain_gait_bit_for_bit():
    g = gait_mod.load("winter1991", samples=300)
    r = gs_mod.evaluate_set(PEA, RE40, gs_mod.single(g))
    m = model.evaluate(PEA, RE40, g)
    for k, v in m._asdict().items():
        if k != "valid":
            assert r.conditions["winter1991"][k] == (bool(v) if k == "feasible" else float(v)), k
    assert r.E_elec_weighted_J == float(m.E_elec_J) and r.feasible == bool(m.feasible)


def test_stacked_vmap_matches_the_loop(small):
    designs = model.Design.make(np.array([150.0, 248.0, 400.0]), k_p=np.array([0.0, 528.0, 300.0]),
                                theta_eq_deg=np.array([0.0, -2.0, 3.0]))
    out = gs_mod.evaluate_stacked(designs, RE40, small.stacked(), model.ModelOptions())
    assert out.E_elec_J.shape == (3, 3)
    for i, c in enumerate(small.conditions):
        ref = model.evaluate_many(designs, RE40, c.gait)
        np.testing.assert_allclose(np.asarray(out.E_elec_J[i]), ref.E_elec_J, rtol=1e-10)
        np.testing.assert_array_equal(np.asarray(out.feasible[i]), ref.feasible)
    assert jax.tree_util.tree_leaves(small)  # a pytree of the gaits' arrays


def test_battery_mass():
    assert gs_mod.battery_mass_kg(3600.0 * 240.0) == pytest.approx(1.0)
    with pytest.raises(InputError, match="battery_specific_energy"):
        gs_mod.battery_mass_kg(1.0, 0.0)


def test_robustness_table(small):
    r = gs_mod.evaluate_set(PEA, RE40, small)
    rows = r.table()
    assert [x["condition"] for x in rows] == ["nat", "fast", "up"]
    assert rows[1]["E_elec_day_J"] == pytest.approx(100 * r.conditions["fast"]["E_elec_J"])
    assert rows[2]["worst_constraint"] == "rms_torque_ratio" and not rows[2]["feasible"]
    text = r.format_table()
    assert "<- binding" in text and len(text.splitlines()) == 4


@pytest.mark.parametrize("name", gs_mod.BUILTIN_SETS)
def test_shipped_sets_load(name):
    s = gs_mod.load(name)
    assert len(s) >= 1 and s.weights.sum() > 0


def _bad(text):
    with pytest.raises(InputError) as e:
        gs_mod.from_toml(text, name="bad.toml")
    return e.value


COND = '[[condition]]\nname = "{name}"\ngait = "{gait}"\nweight = {w}\n'


@pytest.mark.parametrize("text, field, words", [
    (COND.format(name="a", gait="bovi2011/level_fastest", w=1), "condition[0].gait", "neither a built-in"),
    (COND.format(name="a", gait="winter1991", w=-1), "condition[0].weight", ">= 0"),
    (COND.format(name="a", gait="winter1991", w=0) + COND.format(name="b", gait="winter1991", w=0),
     "condition.weight", "every weight is 0"),
    (COND.format(name="a", gait="winter1991", w=1) + COND.format(name="a", gait="winter1991", w=2),
     "condition[1].name", "duplicate"),
    (COND.format(name="a", gait="winter1991", w='"many"'), "condition[0].weight", "finite number"),
    ("", "condition", "at least one"),
    ('[[condition]]\nname = "a"\ngait = "winter1991"\n', "condition[0].weight", "required"),
    (COND.format(name="a", gait="winter1991", w=1) + "speed = 3\n", "condition[0]", "unknown key 'speed'"),
    ("mass = -3\n" + COND.format(name="a", gait="winter1991", w=1), "condition[0].mass", "> 0"),
    (COND.format(name=".", gait="winter1991", w=1), "condition[0].name", "must not contain '/' or be '.'"),
    (COND.format(name="ok", gait="winter1991", w=1) + COND.format(name="..", gait="winter1991", w=1),
     "condition[1].name", "be '.' or '..'"),
    (COND.format(name="walk/fast", gait="winter1991", w=1), "condition[0].name", "must not contain '/'"),
    (COND.format(name="a\\u0000b", gait="winter1991", w=1), "condition[0].name", "printable characters only, got 'a?b'"),
    (COND.format(name="a\\nb", gait="winter1991", w=1), "condition[0].name", "printable"),
    (COND.format(name="n" * 201, gait="winter1991", w=1), "condition[0].name", "201 characters long; at most 200"),
    (COND.format(name="a", gait="winter1991", w=1e308) + COND.format(name="b", gait="winter1991", w=1e308),
     "condition.weight", "add up to inf strides per day"),
    (COND.format(name="a", gait="winter1991", w=2e6), "condition.weight", "more than the plausible 1e+06 "
                                                                          "(pass force=True / --force"),
    ("force = true\n" + COND.format(name="a", gait="winter1991", w=2e12), "condition.weight", "more than the most 1e+12"),
    ("mass = 1e300\n" + COND.format(name="a", gait="winter1991", w=1), "condition[0].mass", "at most 100000 kg"),
    (COND.format(name="a", gait="winter1991", w=1) + "mass = 750\n", "condition[0].mass", "plausible 20-300 kg"),
    (COND.format(name="a", gait="winter1991", w=1) + "angle_offset_deg = 1e308\n", "condition[0].angle_offset_deg",
     "within ±90°"),
], ids=lambda v: v if isinstance(v, str) and len(v) < 30 and "\n" not in v else None)
def test_bad_sets_name_the_field(text, field, words):
    e = _bad(text)
    assert e.field == field and words in e.message and "\n" not in str(e) and len(str(e)) < 400


def test_a_name_of_200_printable_characters_and_a_forced_big_day_load():
    name = "é " * 100  # printable, any script
    s = gs_mod.from_toml("samples = 80\n" + COND.format(name=name, gait="winter1991", w=2e6), name="big.toml",
                         force=True)
    assert s.names == (name,) and s.weights[0] == 2e6
    s = gs_mod.from_toml("force = true\nsamples = 80\n" + COND.format(name="x", gait="winter1991", w=3e6),
                         name="big.toml")
    assert s.weights[0] == 3e6


def test_percent_csv_needs_a_stride_time(tmp_path):
    csv = tmp_path / "mine.csv"
    rows = "\n".join(f"{p},{20 * math.sin(2 * math.pi * p / 100):.3f},{1.2 * math.sin(math.pi * p / 100):.3f}"
                     for p in range(0, 101, 2))
    csv.write_text("percent_gait,ankle_angle_deg,ankle_moment_Nm_per_kg\n" + rows + "\n")
    toml = tmp_path / "set.toml"
    toml.write_text(COND.format(name="mine", gait="mine.csv", w=10))  # relative to the set's file
    with pytest.raises(InputError) as e:
        gs_mod.load(toml)
    assert e.value.field == "condition[0].stride_time"
    toml.write_text(COND.format(name="mine", gait="mine.csv", w=10) + "stride_time = 1.1\nangle_offset_deg = 5.0\n")
    s = gs_mod.load(toml)
    assert s["mine"].gait.stride_time == pytest.approx(1.1) and s["mine"].gait.angle_offset_deg == 5.0


def test_public_api():
    assert aj.GaitSet is gs_mod.GaitSet and aj.load_gait_set is gs_mod.load and aj.evaluate_set is gs_mod.evaluate_set


def test_condition_periodic_and_offset_keys(tmp_path):
    from ankle_jax._data import data_path

    csv = tmp_path / "descent.csv"
    csv.write_text(data_path("bovi2011/bovi2011_adult_step_descent.csv").read_text())
    toml = tmp_path / "s.toml"
    toml.write_text('samples = 100\n' + COND.format(name="down", gait="descent.csv", w=5)
                    + "stride_time = 1.3795\nperiodic = false\nangle_offset_deg = 19.2\n"
                    + COND.format(name="raw_named", gait="bovi2011/step_descent", w=5) + "angle_offset_deg = 0.0\n")
    s = gs_mod.load(toml)
    named = gait_mod.load("bovi2011/step_descent", samples=100)
    assert not s["down"].gait.periodic
    np.testing.assert_array_equal(s["down"].gait.angle, named.angle)  # the file + 19.2° = the named gait
    np.testing.assert_allclose(np.rad2deg(named.angle[0] - s["raw_named"].gait.angle[0]), 19.2, atol=1e-9)
    toml.write_text(COND.format(name="x", gait="winter1991", w=1) + 'periodic = "no"\n')
    with pytest.raises(InputError) as e:
        gs_mod.load(toml)
    assert e.value.field == "condition[0].periodic"


def test_a_catalog_drive_in_every_condition_is_evaluate_drive_and_its_limits_bind(small):
    """``evaluate_set(..., gearing=)``: each condition is ``model.evaluate_drive`` (its keys, its
    feasibility with the gearbox limits), and the binding choice counts the gearbox ratios."""
    from ankle_jax.physics import mgdb

    motor, gearing = mgdb.load("mgdb").drive("MM_148867", "MM_223097", stage_efficiency=0.9)
    design = model.Design.make(float(gearing.gearbox_ratio) * 1.667, k_p=528.0, theta_eq_deg=-2.0)
    options = model.ModelOptions(driver_current=23.4)
    r = gs_mod.evaluate_set(design, motor, small, options, gearing=gearing)
    ratios = ("speed_ratio", "rms_torque_ratio", "peak_current_ratio", "voltage_ratio", "gearbox_torque_ratio",
              "gearbox_peak_torque_ratio")
    assert r.constraints == ratios
    for c in small.conditions:
        m, dm = model.evaluate_drive(design, motor, gearing, c.gait, options)
        got = r.conditions[c.name]
        assert got["feasible"] == bool(m.feasible)
        for k, v in {**m._asdict(), **dm._asdict()}.items():
            if k not in ("valid", "feasible"):
                assert got[k] == float(v), (c.name, k)
    worst = {n: max(r.conditions[n][k] for k in ratios) for n in small.names}
    assert r.binding_condition == max(worst, key=worst.get)
    assert r.feasible == all(r.conditions[n]["feasible"] for n in small.names)
    assert r.conditions["up"]["gearbox_peak_torque_ratio"] > 1.0 and not r.feasible
    hot = gs_mod.evaluate_set(design, motor, small, dataclasses.replace(options, thermal_limit=True), gearing=gearing)
    assert "winding_temperature_ratio" in hot.constraints and "rms_torque_ratio" not in hot.constraints
    assert "gb_Tpk" in r.format_table() and "heat" in hot.format_table()

"""Set sweeps: per-condition metrics along ``condition``, aggregates, reduction on the sweep's objective (the
day's energy, the worst or one condition's, the day's masses), under a cap."""

from __future__ import annotations

import json

import jax
import numpy as np
import pytest

import ankle_jax as aj
from ankle_jax.physics import gait as gait_mod
from ankle_jax.physics import gaitset as gs_mod
from ankle_jax.workflows import best_for_set, sweep_set
from gaitsets import set_toml, NATURAL, FAST

AXES = {"n": {"logspace": [100, 400, 10]}, "k_p": {"linspace": [0, 900, 7]}, "theta_eq_deg": {"linspace": [-6, 6, 4]}}
SET = set_toml(NATURAL, FAST, ("down", "bovi2011/step_descent", 30), samples=160)


def _spec(source="bovi2011/level_natural", **extra):
    return aj.GridSpec.from_dict({"topology": "pea", "motors": ["RE40", "RE50"], "axes": AXES,
                                  "gait": {"source": source, "samples": 160}, **extra})


@pytest.fixture(scope="module")
def day():
    return gs_mod.from_toml(SET, name="t.toml")


@pytest.fixture(scope="module")
def full(day):
    return sweep_set(_spec(), day)


@pytest.mark.parametrize("reduce", [[], ["k_p", "theta_eq_deg"]])
def test_one_condition_set_equals_the_plain_sweep_bit_for_bit(reduce):
    spec = _spec("bovi2011/level_fast", reduce=reduce)
    plain = aj.sweep(spec)
    one = sweep_set(spec, gs_mod.single(gait_mod.load("bovi2011/level_fast", samples=160)))
    for k in plain.data_vars:
        got = one[k].values if k.startswith("argmin_") else one[k].values[0]
        np.testing.assert_array_equal(got, plain[k].values, err_msg=k)
    np.testing.assert_array_equal(one["E_elec_weighted_J"].values, plain["E_elec_J"].values)
    np.testing.assert_array_equal(one["feasible_all"].values, plain["feasible"].values)


def test_each_condition_is_its_plain_sweep_and_aggregates_match_the_oracle(day, full):
    assert full["E_elec_J"].dims[0] == "condition" and list(full["condition"].values) == ["nat", "fast", "down"]
    for i, c in enumerate(day.conditions):
        plain = aj.sweep(_spec(c.gait.source))
        for k in ("E_elec_J", "rms_torque_ratio", "voltage_ratio", "feasible"):
            np.testing.assert_allclose(full[k].values[i], plain[k].values, rtol=2e-6, err_msg=f"{c.name} {k}")
    e = full["E_elec_J"].values.astype(np.float64)
    w = day.weights
    np.testing.assert_allclose(full["E_elec_weighted_J"].values, np.tensordot(w, e, axes=1), rtol=1e-5)
    np.testing.assert_array_equal(full["feasible_all"].values, np.all(full["feasible"].values, axis=0))
    worst = np.max(np.stack([full[k].values for k in aj.quantities.CONSTRAINTS]), axis=0)
    np.testing.assert_array_equal(full["binding_condition"].values, np.argmax(worst, axis=0))
    np.testing.assert_array_equal(full["binding_ratio"].values, np.max(worst, axis=0))  # the binding condition's


def test_the_days_actuator_mass_is_the_heaviest_conditions_springs(day, full):
    """The actuator's mass for the day: the motor's (no mass_kg in the paper's TOML: 0) and the springs
    sized for the heaviest condition, as evaluate_drive gives each condition's in float64."""
    from ankle_jax.physics import catalog as catalog_mod, model
    from ankle_jax.workflows._best import set_row

    assert full["actuator_mass_day_kg"].dims == full["E_elec_weighted_J"].dims
    assert "springs' alone" in full["actuator_mass_day_kg"].attrs["comment"]
    motors, gearing = catalog_mod.load_catalog().drives([("RE40", None), ("RE50", None)])
    pick = lambda tree, i: jax.tree_util.tree_map(lambda x: x[i], tree)  # noqa: E731
    rng = np.random.default_rng(3)
    opts = _spec().options
    for flat in rng.choice(full["actuator_mass_day_kg"].size, 10, replace=False):
        row = set_row(full, int(flat), "nat")
        i = ["RE40", "RE50"].index(row["motor"])
        design = model.Design.make(row["n"], **{k: row.get(k, v) for k, v in model.ABSENT.items()})
        with aj.float64():
            kg = [float(model.evaluate_drive(design, pick(motors, i), pick(gearing, i), c.gait, opts)[1]
                        .actuator_mass_kg) for c in day.conditions]
        assert row["actuator_mass_day_kg"] == pytest.approx(max(kg), rel=2e-6)
        assert row["system_mass_kg"] == pytest.approx(max(kg) + gs_mod.battery_mass_kg(row["E_elec_weighted_J"]),
                                                      rel=2e-6)
        assert row["binding_ratio"] >= 0


def test_reduced_set_sweep_is_the_argmin_of_the_day(day, full):
    red = sweep_set(_spec(reduce=["k_p", "theta_eq_deg"]), day)
    feas = full["feasible_all"].values
    e = np.where(feas, full["E_elec_weighted_J"].values, np.inf)
    flat = e.reshape(e.shape[:2] + (-1,))
    any_feas = np.isfinite(flat).any(-1)
    best = np.where(any_feas, np.argmin(flat, -1),
                    np.argmin(full["E_elec_weighted_J"].values.reshape(flat.shape), -1))
    ip, iq = np.unravel_index(best, e.shape[2:])
    np.testing.assert_array_equal(red["argmin_k_p"].values, ip)
    np.testing.assert_array_equal(red["argmin_theta_eq_deg"].values, iq)
    np.testing.assert_array_equal(red["feasible_all"].values, any_feas)
    m, g = np.indices(best.shape)
    for k in ("E_elec_J", "P_elec_peak_W", "E_elec_noregen_J", "rms_torque_ratio"):  # the lazy peaks too
        np.testing.assert_allclose(red[k].values, full[k].values[:, m, g, ip, iq], rtol=1e-6, err_msg=k)
    for k in ("binding_ratio", "actuator_mass_day_kg"):  # the day's aggregates at the argmin
        np.testing.assert_allclose(red[k].values, full[k].values[m, g, ip, iq], rtol=1e-6, err_msg=k)


def test_the_objective_over_a_set_is_refused_where_it_does_not_apply(tmp_path):
    from ankle_jax.errors import InputError

    base = {"topology": "pea", "drives": {"motors": ["RE40"]}, "axes": AXES, "reduce": {"axes": ["k_p"]}}
    (tmp_path / "t.toml").write_text(SET)
    day_ = {"gait_set": str(tmp_path / "t.toml")}
    cases = [
        ({"objective": {"over": "worst"}}, "objective.over", "gait set"),  # one gait
        ({"conditions": day_, "objective": {"metric": "P_elec_peak_W", "over": "weighted"}}, "objective.over", "peak"),
        ({"conditions": day_, "objective": {"metric": "actuator_mass_kg", "over": "worst"}}, "objective.over",
         "leave over out"),
        ({"objective": {"metric": "system_mass_kg"}}, "objective.metric", "gait set"),
        ({"conditions": day_, "objective": {"metric": "battery_mass_kg"}}, "objective.metric", "E_elec_J"),
        ({"conditions": day_, "objective": {"over": 3}}, "objective.over", "condition"),
        ({"conditions": day_, "objective": {"over": "worst"}, "reduce": {
            "axes": ["k_p", "theta_eq_deg"], "keep": ["front", "E_elec_J", "actuator_mass_kg"]}}, "objective.over",
         "front"),
    ]
    for extra, field, word in cases:
        with pytest.raises(InputError) as e:
            aj.SweepSpec.from_dict({**base, **extra})
        assert e.value.field == field and word in e.value.message, (extra, e.value)
    spec = aj.SweepSpec.from_dict({**base, "conditions": day_, "objective": {"over": "uphill"}})
    with pytest.raises(InputError) as e:  # a condition's name is checked against the set, before any work
        sweep_set(spec.grid, gs_mod.load(str(tmp_path / "t.toml")))
    assert e.value.field == "objective.over" and "nat, fast, down" in e.value.message
    peak = aj.SweepSpec.from_dict({**base, "conditions": day_, "objective": {"metric": "P_elec_peak_W"}})
    assert peak.grid.over == "worst" and peak.grid.objective_name == "worst P_elec_peak_W"


def test_best_for_the_day_next_to_best_for_natural_only(full):
    b = best_for_set(full)
    assert b.condition == "nat" and b.only["feasible"]
    e_nat = np.where(full["feasible"].values[0], full["E_elec_J"].values[0], np.inf)
    assert b.only["E_elec_J"] == pytest.approx(float(e_nat.min()))
    if b.day is None:  # nothing in this small grid survives the step descent
        assert not full["feasible_all"].values.any() and not b.only["feasible_all"] and b.extra_J_per_day is None
        worst = np.max(np.stack([full[k].values for k in aj.quantities.CONSTRAINTS]), axis=(0, 1))
        assert b.closest["worst_ratio"] == pytest.approx(float(np.nanmin(worst))) and b.closest["worst_ratio"] > 1.0
    else:
        assert b.day["feasible_all"] and b.only["E_elec_J"] <= b.day["E_elec_J"] and b.closest is None
    with pytest.raises(aj.InputError, match="condition"):
        best_for_set(full, "nowhere")


def test_too_big_for_memory_refused_before_work(day):
    with pytest.raises(aj.InputError, match="max_cells"):
        sweep_set(_spec(), day, max_cells=100)


def _assert_same_dataset(a, b):
    assert set(a.data_vars) == set(b.data_vars) and set(a.coords) == set(b.coords)
    for k in list(a.data_vars) + list(a.coords):
        assert a[k].dims == b[k].dims, k
        np.testing.assert_array_equal(a[k].values, b[k].values, err_msg=k)


def test_set_cube_chunk_by_chunk_resumes_after_a_signal_to_the_in_memory_arrays(tmp_path, day, monkeypatch):
    """A set cube written chunk by chunk equals the in-memory sweep; a SIGINT after the second
    chunk keeps two finished chunks, readers refuse the unfinished file, and a rerun computes only
    the rest and gives the same arrays. Another sweep into the same file is refused untouched."""
    import os
    import signal

    import h5py

    from ankle_jax.store import dataset as store
    from ankle_jax.engine import grid
    from ankle_jax.workflows import _sweep as wg

    spec = _spec(reduce=["theta_eq_deg"], run={"chunk_cells": 200})
    mem = sweep_set(spec, day)
    path = tmp_path / "day.h5"
    orig, calls, killed = grid.compute_chunk, [], []

    def compute(plan, cid):
        calls.append(cid)
        if len(calls) == 2 and not killed:
            killed.append(True)
            os.kill(os.getpid(), signal.SIGINT)  # recorded by the sweep's handler; it stops after this chunk
        return orig(plan, cid)

    monkeypatch.setattr(grid, "compute_chunk", compute)  # the set writer computes through it
    with pytest.raises(aj.workflows.Interrupted, match="2 of"):
        wg.sweep_set_to(path, spec, day, meta={"objective": "weighted E_elec_J", "reduced_over": ["theta_eq_deg"]})
    with h5py.File(path, "r") as f:
        assert f["done"][...].sum() == 2
    with pytest.raises(aj.InputError, match="unfinished set sweep"):
        store.open_dataset(path)
    calls.clear()
    res = wg.sweep_set_to(path, spec, day, meta={"objective": "weighted E_elec_J", "reduced_over": ["theta_eq_deg"]})
    assert res.complete and res.computed_chunks == res.chunks - 2 and len(calls) == res.chunks - 2
    _assert_same_dataset(store.open_dataset(path), mem)
    before = path.read_bytes()
    with pytest.raises(aj.DifferentSweepError, match="different sweep"):
        wg.sweep_set_to(path, _spec(reduce=["k_p"], run={"chunk_cells": 200}), day, meta={})
    assert path.read_bytes() == before


@pytest.fixture(scope="module")
def easy_day():
    """A day whose designs are feasible in every condition: natural and slow walking."""
    return gs_mod.from_toml(set_toml(NATURAL, ("slow", "bovi2011/level_slow", 300), samples=160), name="easy.toml")


@pytest.fixture(scope="module")
def easy(easy_day):
    return sweep_set(_spec(), easy_day)


@pytest.mark.parametrize("mass", ["actuator_mass_day_kg", "system_mass_kg"])
def test_the_days_energy_against_its_mass_is_the_exact_front(easy, mass):
    """``pareto`` on a set cube: the day's energy against the actuator's mass for the day (or that and
    the day's battery) over the designs feasible in every condition, the brute force's front."""
    from drives_oracle import front
    from ankle_jax.workflows._pareto import set_pareto_front

    full = easy

    e = full["E_elec_weighted_J"].values.astype(np.float64).reshape(-1)
    m = full["actuator_mass_day_kg"].values.astype(np.float64).reshape(-1)
    if mass == "system_mass_kg":
        m = m + gs_mod.battery_mass_kg(e)
    want = front(full["feasible_all"].values.reshape(-1), e, m)
    got = set_pareto_front(full, ("E_elec_weighted_J", mass))
    assert {r["flat_index"] for r in got} == want and len(want) >= 2


def test_the_lightest_design_and_the_least_system_mass_for_the_day(easy):
    """``best`` on a set cube that stores the day's mass answers the lightest design feasible all day and
    the one of least system mass (of equal masses the lowest energy), beside the day's best."""
    b = best_for_set(easy)
    ok = easy["feasible_all"].values.reshape(-1)
    e = easy["E_elec_weighted_J"].values.astype(np.float64).reshape(-1)
    kg = easy["actuator_mass_day_kg"].values.astype(np.float64).reshape(-1)
    light = np.flatnonzero(ok & (kg == kg[ok].min()))
    assert b.lightest["actuator_mass_day_kg"] == pytest.approx(kg[ok].min(), rel=1e-6)
    assert b.lightest["E_elec_weighted_J"] == pytest.approx(e[light].min(), rel=1e-6)
    system = kg + gs_mod.battery_mass_kg(e)
    assert b.least_system_mass["system_mass_kg"] == pytest.approx(system[ok].min(), rel=1e-6)
    assert b.day["E_elec_weighted_J"] == pytest.approx(e[ok].min(), rel=1e-6)


def _objective_of(full, metric, over):
    """The objective a set sweep minimizes, from the full cube in float64 (the engine's is float32)."""
    names = list(full["condition"].values)
    if metric == "actuator_mass_kg":
        return full["actuator_mass_day_kg"].values.astype(np.float64)
    if metric == "system_mass_kg":
        return (full["actuator_mass_day_kg"].values.astype(np.float64)
                + gs_mod.battery_mass_kg(full["E_elec_weighted_J"].values))
    per = full[metric].values.astype(np.float64)
    return np.max(per, axis=0) if over == "worst" else per[names.index(over)]


@pytest.fixture(scope="module")
def climb_day():
    """Natural walking and stairs: the stairs' stride costs more than natural walking's, and the day's
    weights favour natural walking, so the day's, the worst and one condition's optima differ."""
    return gs_mod.from_toml(set_toml(NATURAL, ("up", "bovi2011/step_ascent", 300), samples=160), name="climb.toml")


@pytest.mark.parametrize("metric, over", [("E_elec_J", "worst"), ("E_elec_J", "up"), ("P_elec_peak_W", "worst"),
                                          ("P_elec_peak_W", "nat"), ("actuator_mass_kg", "weighted"),
                                          ("system_mass_kg", "weighted")])
def test_a_reduced_set_sweep_keeps_the_least_of_its_objective_feasible_all_day(climb_day, metric, over):
    """Over the day's worst condition, one condition, or the day's masses: each (motor, n) keeps the
    design of least objective among those feasible in every condition (float32 ties aside: its value
    is the least to 1e-6), and every condition's metrics there."""
    import dataclasses

    spec = _spec(reduce=["k_p", "theta_eq_deg"], **({} if metric == "E_elec_J" else {"objective": metric}))
    red, full = sweep_set(dataclasses.replace(spec, over=over), climb_day), sweep_set(_spec(), climb_day)
    assert red.attrs["objective"] == dataclasses.replace(spec, over=over).objective_name
    value = _objective_of(full, metric, over)
    feas = full["feasible_all"].values.astype(bool)
    flat = lambda a: a.reshape(a.shape[:2] + (-1,))  # noqa: E731  (motor, n, k_p x theta_eq)
    ok = flat(feas)
    least = np.min(np.where(ok, flat(value), np.inf), -1)
    ip, iq = red["argmin_k_p"].values, red["argmin_theta_eq_deg"].values
    m, g = np.indices(ip.shape)
    chosen = value[m, g, ip, iq]
    np.testing.assert_array_equal(red["feasible_all"].values.astype(bool), ok.any(-1))
    assert ok.any(-1).sum() >= 5  # the groups with a design feasible all day
    day = np.argmin(np.where(ok, flat(full["E_elec_weighted_J"].values), np.inf), -1)
    assert (day != np.ravel_multi_index((ip, iq), value.shape[2:]))[ok.any(-1)].any()  # not the day's energy's
    np.testing.assert_array_equal(feas[m, g, ip, iq], ok.any(-1))
    np.testing.assert_allclose(chosen[ok.any(-1)], least[ok.any(-1)], rtol=1e-6)
    for k in ("E_elec_J", "P_elec_peak_W", "E_elec_noregen_J", "voltage_ratio"):
        np.testing.assert_allclose(red[k].values, full[k].values[:, m, g, ip, iq], rtol=1e-6, err_msg=k)
    np.testing.assert_allclose(red["E_elec_weighted_J"].values, full["E_elec_weighted_J"].values[m, g, ip, iq],
                               rtol=1e-6)


def test_best_of_a_set_cube_answers_what_its_sweep_minimized(tmp_path, climb_day, run_cli):
    """A set cube swept for the day's peak power: best ranks each motor's designs by their float64 worst
    condition's peak, answers the stored design of least peak feasible all day beside the day's lowest
    energy, says so in the recommendation; another --by ranks by it; refine, which minimizes the day's
    energy, is refused in one line."""
    (tmp_path / "climb.toml").write_text(set_toml(NATURAL, ("up", "bovi2011/step_ascent", 300), samples=160))
    doc = {"topology": "pea", "drives": {"motors": ["RE40", "RE50"]}, "axes": AXES,
           "conditions": {"gait_set": str(tmp_path / "climb.toml")}, "objective": {"metric": "P_elec_peak_W"},
           "reduce": {"axes": ["k_p", "theta_eq_deg"]}}
    path = tmp_path / "peak.h5"
    aj.sweep(aj.SweepSpec.from_dict(doc), path)
    ds = aj.open_dataset(path)
    assert ds.attrs["objective"] == "worst P_elec_peak_W"
    a = aj.best(path, top=3)
    assert a.by == a.best.objective == "P_elec_peak_W_worst"
    peak, ok = ds["P_elec_peak_W"].values.max(0), ds["feasible_all"].values.astype(bool)
    least = a.best.least
    assert least["P_elec_peak_W_worst"] == pytest.approx(float(np.min(peak[ok])), rel=1e-7)
    assert max(a.results["least"].conditions[c]["P_elec_peak_W"] for c in ("nat", "up")) == pytest.approx(
        least["P_elec_peak_W_worst"], rel=1e-5)  # the stored (float32) value, rechecked in float64
    assert (least["n"], least["k_p"]) != (a.best.day["n"], a.best.day["k_p"])  # another design than the day's
    rows = [r for rs in a.designs.values() for r in rs]
    assert rows and all(r["feasible_all"] for r in rows)
    for rs in a.designs.values():
        assert [r["P_elec_peak_W_worst"] for r in rs] == sorted(r["P_elec_peak_W_worst"] for r in rs)
    assert "The sweep's objective, the worst condition's peak electrical power, is least at" in a.recommendation
    assert a.as_dict()["least"]["P_elec_peak_W_worst"] == least["P_elec_peak_W_worst"]
    one = aj.best(path, top=3, by="E_elec_J@nat")
    for rs in one.designs.values():
        assert [r["E_elec_J@nat"] for r in rs] == sorted(r["E_elec_J@nat"] for r in rs)
    r = run_cli("best", path, "--by", "E_elec_J@stairs")
    assert r.one_line_error("--by", "conditions: nat, up"), r.output
    r = run_cli("best", path)
    assert r.exit_code == 0, r.output
    assert "least of the sweep's objective, the worst condition's peak electrical power" in r.output
    r = run_cli("refine", path, "--no-store")
    assert r.one_line_error("cube", "refine minimizes the day's energy"), r.output
    page = (aj.report(path, tmp_path / "report").html).read_text()  # the objective named, its section and column
    assert "objective: the worst condition&#x27;s peak electrical power (worst P_elec_peak_W)" in page
    assert "Least of the sweep&#x27;s objective" in page and "peak electrical power, worst condition<br>[W]" in page


def test_a_capped_set_sweep_keeps_the_lightest_design_under_the_cap(tmp_path, climb_day, run_cli):
    """objective.max_energy_Wh_per_day with the day's actuator mass: each (motor, n) keeps its lightest
    design feasible all day under the cap, the brute force's over the full set cube; best answers under it."""
    full = sweep_set(_spec(), climb_day)
    e, kg = full["E_elec_weighted_J"].values.astype(np.float64), full["actuator_mass_day_kg"].values.astype(np.float64)
    ok = full["feasible_all"].values.astype(bool)
    cap = float(np.quantile(e[ok], 0.5, method="nearest"))  # a stored float32 value: exact in either precision
    (tmp_path / "climb.toml").write_text(set_toml(NATURAL, ("up", "bovi2011/step_ascent", 300), samples=160))
    doc = {"topology": "pea", "drives": {"motors": ["RE40", "RE50"]}, "axes": AXES,
           "conditions": {"gait_set": str(tmp_path / "climb.toml")}, "reduce": {"axes": ["k_p", "theta_eq_deg"]},
           "objective": {"metric": "actuator_mass_kg", "max_energy_Wh_per_day": cap / 3600.0}}
    spec = aj.SweepSpec.from_dict(doc)
    assert spec.grid.max_energy_J == pytest.approx(cap, rel=1e-15)
    path = tmp_path / "light.h5"
    aj.sweep(spec, path)
    red = aj.open_dataset(path)
    cap = json.loads(red.attrs["meta"])["max_energy_J"]
    flat = lambda a: a.reshape(a.shape[:2] + (-1,))  # noqa: E731
    under = flat(ok & (e <= cap))
    got = red["feasible_all"].values.astype(bool)
    np.testing.assert_array_equal(got, under.any(-1))
    assert got.any() and (flat(ok).any(-1) & ~got).any()  # some groups are feasible, but none under the cap
    m, g = np.indices(got.shape)
    at = kg[m, g, red["argmin_k_p"].values, red["argmin_theta_eq_deg"].values]
    np.testing.assert_allclose(at[got], np.min(np.where(under, flat(kg), np.inf), -1)[got], rtol=1e-6)
    assert (red["E_elec_weighted_J"].values[got] <= cap).all()
    a = aj.best(path, top=2)
    assert a.best.max_energy_J == cap and a.by == "actuator_mass_kg"
    assert all(r["E_elec_weighted_J"] <= cap for rs in a.designs.values() for r in rs)
    r = run_cli("best", path, "--max-energy", f"{2 * cap:g}")
    assert r.one_line_error("--max-energy", "swept under"), r.output
    for extra, field in (({"reduce": {"axes": []}}, "objective.max_energy_Wh_per_day"),
                         ({"objective": {"max_energy_J": 30.0}}, "objective.max_energy_J")):
        with pytest.raises(aj.InputError) as err:
            aj.SweepSpec.from_dict({**doc, **extra} if "reduce" in extra else
                                   {**doc, "objective": {**extra["objective"]}})
        assert err.value.field == field, err.value

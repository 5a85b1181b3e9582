"""The reduced sweep over catalog drives against a brute force of ``model.evaluate_drive`` (float64)."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import ankle_jax as aj
from ankle_jax import space
from ankle_jax.engine import drive_sweep as ds
from ankle_jax.physics import mgdb, model

from catalogs import COMPAT3, GEARS3, MOTORS3, folder
from drives_oracle import day as _day, front

@pytest.fixture(scope="module")
def setup(tmp_path_factory):
    cat = mgdb.load(folder(tmp_path_factory.mktemp("cat"), MOTORS3, GEARS3, COMPAT3))
    configs = space.spring_configs([250.0, 600.0, math.inf], [0.0, 150.0, 350.0], [-4.0, 0.0, 4.0])
    return cat, configs, aj.load_gait(samples=200)


_batch = jax.jit(jax.vmap(model.evaluate_drive, in_axes=(0, None, None, None, None)), static_argnums=4)


def _brute(cat, pairs, stage, configs, gait, opts, objective, cap):
    best_v = np.full((len(pairs), len(stage)), np.inf)
    with aj.float64():
        for d, (mk, gk) in enumerate(pairs):
            m, g = cat.drive(mk, gk)
            for s, st in enumerate(stage):
                des = model.Design.make(np.full(len(configs["k_s"]), float(g.gearbox_ratio) * st), **configs)
                met, ex = _batch(des, m, g, gait, opts)
                v = np.asarray(met.E_elec_J if objective == "E_elec_J" else ex.actuator_mass_kg)
                ok = np.asarray(met.feasible) & (np.asarray(met.E_elec_J) <= cap)
                if ok.any():
                    best_v[d, s] = v[ok].min()
    return best_v


@pytest.mark.parametrize("objective, cap", [("E_elec_J", math.inf), ("actuator_mass_kg", 60.0)])
def test_reduced_drive_sweep_is_the_exact_argmin(setup, objective, cap):
    cat, configs, gait = setup
    pairs = space.select_pairs(cat, "mass_kg <= 1")
    stage = [1.0, 2.5, 6.0, 15.0]
    opts = model.ModelOptions(driver_current=40.0, u_max=60.0)
    with aj.float64():
        r = ds.sweep_drives(cat, pairs, stage, configs, gait, opts, objective=objective, energy_cap=cap,
                            dtype=jnp.float64, K=1, chunk=4)  # K = 1: the deeper checks run too
    want = _brute(cat, pairs, stage, configs, gait, opts, objective, cap)
    assert np.isfinite(want).sum() >= 4 and (~np.isfinite(want)).sum() >= 1
    np.testing.assert_allclose(r.best_value, want, rtol=1e-9)
    assert r.cells == len(pairs) * len(stage) * len(configs["k_s"])
    # float32, the sweep's default, finds the same designs here
    r32 = ds.sweep_drives(cat, pairs, stage, configs, gait, opts, objective=objective, energy_cap=cap)
    np.testing.assert_array_equal(r32.best_config, r.best_config)
    win = ds.evaluate_winners(cat, r, gait, opts, range(len(pairs)))
    assert all(w["feasible"] == 1.0 for w in win)


def test_filters_select_pairs(setup):
    cat = setup[0]
    assert {m for m, _ in space.select_pairs(cat, "mass_kg <= 0.6")} == {"CU_A", "CU_B"}
    assert {g for _, g in space.select_pairs(cat, None, "ratio >= 35")} == {"CU_G35", "CU_G80"}
    with pytest.raises(aj.InputError):
        space.select_pairs(cat, "mass_kg > 5")
    # both filters keep rows, but no compatible pair (CU_B takes CU_G35 and CU_G80 only): said so, not "none passes"
    with pytest.raises(aj.InputError, match=r"drives.motor_filter: motor_filter .* keeps 1 motors and gearbox_filter "
                                            r".* 1 gearboxes, but .* pairs none of them"):
        space.select_pairs(cat, 'key == "CU_B"', "ratio < 20")


def test_thermal_limit_is_the_exact_argmin(setup):
    """With thermal_limit the winding temperature replaces the RMS-current limit, as in evaluate_drive."""
    cat, configs, gait = setup
    pairs = space.select_pairs(cat, "mass_kg <= 1")
    stage = [1.0, 2.5, 6.0, 15.0]
    plain = model.ModelOptions(driver_current=40.0, u_max=60.0)
    hot = model.ModelOptions(driver_current=40.0, u_max=60.0, thermal_limit=True, ambient_C=25.0, max_winding_C=32.0)
    with aj.float64():
        r = ds.sweep_drives(cat, pairs, stage, configs, gait, hot, dtype=jnp.float64, K=1, chunk=4)
        r0 = ds.sweep_drives(cat, pairs, stage, configs, gait, plain, dtype=jnp.float64, K=1, chunk=4)
    want = _brute(cat, pairs, stage, configs, gait, hot, "E_elec_J", math.inf)
    np.testing.assert_allclose(r.best_value, want, rtol=1e-9)
    assert (np.isfinite(r0.best_value) != np.isfinite(r.best_value)).any()  # the limit binds somewhere
    cells = ds.cell_metrics(cat, r, gait, hot)
    ok = r.best_config >= 0
    assert cells["feasible"][ok].all() and not cells["feasible"][~ok].any()
    np.testing.assert_allclose(cells["E_elec_J"][ok], r.best_value[ok], rtol=1e-9)
    assert (cells["winding_temperature_C"][ok] <= 32.0 + 1e-9).all()


def test_the_built_in_drive_spec_is_the_documented_sweep():
    """``ankle-jax drives`` without SPEC: every MGDB pair with a motor ≤ 1 kg, 8 stage ratios,
    441 spring configurations (rigid series included), a 23.4 A driver."""
    from ankle_jax._data import data_path
    from ankle_jax.errors import read_toml

    spec = space.DriveSpec.from_dict(read_toml(data_path("drives.toml"), "spec"))
    assert spec.catalog == "mgdb" and spec.motor_filter == "mass_kg <= 1" and spec.objective == "E_elec_J"
    assert len(spec.stage_ratio) == 8 and len(spec.configs["k_s"]) == 441 and np.isinf(spec.configs["k_s"]).any()
    assert spec.options.driver_current == 23.4
    pairs = space.select_pairs(mgdb.load("mgdb"), spec.motor_filter)
    assert 80_000 < len(pairs) < 84_392


def test_a_drive_spec_reads_its_gait_as_a_grid_spec_does(tmp_path):
    """[gait] of a drive spec: a grid spec's validation and paths relative to the spec's folder."""
    axes = {"stage_ratio": [1.0]}
    spec = space.DriveSpec.from_dict({"axes": axes, "gait": {"source": "mine.csv", "samples": 120}}, tmp_path)
    assert spec.gait["source"] == str((tmp_path / "mine.csv").resolve()) and spec.gait["samples"] == 120
    assert space.DriveSpec.from_dict({"axes": axes}).gait["samples"] == aj.physics.gait.DEFAULT_SAMPLES
    for bad, field in (({"samples": True}, "gait.samples"), ({"sample": 100}, "gait"), ({"mass": "75"}, "gait.mass")):
        with pytest.raises(aj.InputError) as e:
            space.DriveSpec.from_dict({"axes": axes, "gait": bad})
        assert e.value.field == field


def _two_conditions(samples=200):
    from ankle_jax.physics import gaitset

    return gaitset.GaitSet((gaitset.Condition(aj.load_gait(samples=samples), "natural", 1000.0),
                            gaitset.Condition(aj.load_gait("bovi2011/level_slow", samples=samples), "slow", 150.0)),
                           source="test")


def _brute_set(cat, pairs, stage, configs, gait_set, opts, objective, cap):
    """Per (drive, stage): the least Σ w·E (or actuator mass of the day) among configurations feasible in
    every condition."""
    best_v = np.full((len(pairs), len(stage)), np.inf)
    for d, s, ok, day, mass in _day(cat, pairs, stage, configs, gait_set, opts):
        ok = ok & (day <= cap)
        v = day if objective == "E_elec_J" else mass
        if ok.any():
            best_v[d, s] = v[ok].min()
    return best_v


@pytest.mark.parametrize("objective, cap", [("E_elec_J", math.inf), ("actuator_mass_kg", 60_000.0)])
def test_drives_over_a_set_are_the_exact_argmin_of_the_day(setup, objective, cap):
    """Limits in every condition, the day's Σ w·E (J/day) or the day's actuator mass: the brute force's."""
    cat, configs, _ = setup
    day = _two_conditions()
    pairs = space.select_pairs(cat, "mass_kg <= 1")
    stage = [1.0, 2.5, 6.0, 15.0]
    opts = model.ModelOptions(driver_current=40.0, u_max=60.0)
    with aj.float64():
        r = ds.sweep_drives(cat, pairs, stage, configs, day, opts, objective=objective, energy_cap=cap,
                            dtype=jnp.float64, K=1, chunk=4)
    want = _brute_set(cat, pairs, stage, configs, day, opts, objective, cap)
    assert np.isfinite(want).sum() >= 2 and (~np.isfinite(want)).sum() >= 1
    np.testing.assert_allclose(r.best_value, want, rtol=1e-9)
    assert r.conditions == ("natural", "slow") and r.weights == (1000.0, 150.0)
    # the day is harder than natural walking alone somewhere
    one = ds.sweep_drives(cat, pairs, stage, configs, day.conditions[0].gait, opts, objective=objective,
                          dtype=jnp.float32)
    assert (np.isfinite(one.best_value) & ~np.isfinite(r.best_value)).any()


@pytest.mark.parametrize("one", [True, False])
def test_the_smooth_efficiency_switch_is_the_exact_argmin_and_front(setup, one):
    """switch_width > 0 (C = C̄ + ΔC·tanh(P/w), eq. 5) with a lossy final stage and tight limits, over one
    gait and over a day: the energy and mass argmins and the front are the brute force's with the same
    options, and differ from the hard switch's."""
    from ankle_jax.physics import gaitset

    cat, configs, gait = setup
    day = gaitset.single(gait) if one else _two_conditions()
    pairs = space.select_pairs(cat, "mass_kg <= 1")
    stage, eff = [1.0, 2.5, 6.0, 15.0], 0.8
    hard = model.ModelOptions(driver_current=40.0, u_max=48.0)
    smooth = model.ModelOptions(driver_current=40.0, u_max=48.0, switch_width=20.0)
    rows = list(_day(cat, pairs, stage, configs, day, smooth, stage_efficiency=eff))
    kw = dict(stage_efficiency=eff, dtype=jnp.float64, chunk=4)
    with aj.float64():
        for objective in ("E_elec_J", "actuator_mass_kg"):
            r = ds.sweep_drives(cat, pairs, stage, configs, day, smooth, objective=objective, K=1, **kw)
            want = np.full(r.best_value.shape, np.inf)
            for d, s, ok, e, ms in rows:
                if ok.any():
                    want[d, s] = (e if objective == "E_elec_J" else ms)[ok].min()
            assert np.isfinite(want).sum() >= 4 and (~np.isfinite(want)).sum() >= 1
            np.testing.assert_allclose(r.best_value, want, rtol=1e-9)
            if objective == "E_elec_J":
                h = ds.sweep_drives(cat, pairs, stage, configs, day, hard, K=1, **kw).best_value
                ok = np.isfinite(h) & np.isfinite(want)
                assert (np.abs(h[ok] / want[ok] - 1) > 1e-4).any()
        f = ds.sweep_drives(cat, pairs, stage, configs, day, smooth, keep="front", **kw)
    got = {(d, s): {int(i) for i in f.front[d, s] if i >= 0} for d in range(len(pairs)) for s in range(len(stage))}
    assert got == {(d, s): front(ok, e, ms) for d, s, ok, e, ms in rows}
    cells = ds.cell_metrics(cat, r, day, smooth, stage_efficiency=eff)
    found = r.best_config >= 0
    assert cells["feasible_all"][found].all()


def test_a_set_of_one_condition_is_the_plain_drive_sweep(setup):
    from ankle_jax.physics import gaitset

    cat, configs, gait = setup
    pairs = space.select_pairs(cat, "mass_kg <= 1")
    opts = model.ModelOptions(driver_current=40.0, u_max=60.0)
    plain = ds.sweep_drives(cat, pairs, [1.0, 6.0], configs, gait, opts, K=1, chunk=4)
    one = ds.sweep_drives(cat, pairs, [1.0, 6.0], configs, gaitset.single(gait), opts, K=1, chunk=4)
    np.testing.assert_array_equal(one.best_config, plain.best_config)
    np.testing.assert_allclose(one.best_value, plain.best_value, rtol=1e-6)


def test_the_days_optima_are_re_evaluated_in_every_condition(setup):
    """cell_metrics over a set: each condition's float64 metrics and the day's aggregates, as evaluate_set."""
    cat, configs, _ = setup
    day = _two_conditions()
    pairs = space.select_pairs(cat, "mass_kg <= 1")
    opts = model.ModelOptions(driver_current=40.0, u_max=60.0)
    r = ds.sweep_drives(cat, pairs, [2.5, 6.0], configs, day, opts, K=1, chunk=4)
    cells = ds.cell_metrics(cat, r, day, opts)
    found = r.best_config >= 0
    assert found.any() and cells["E_elec_J"].shape == (2, *r.best_config.shape)
    assert cells["feasible_all"][found].all() and not cells["feasible_all"][~found].any()
    np.testing.assert_allclose(cells["E_elec_weighted_J"][found], r.best_value[found], rtol=1e-5)
    d, s = map(int, np.argwhere(found)[0])
    row = ds.evaluate_row(cat, *pairs[d], [2.5, 6.0][s], {k: v[r.best_config[d, s]] for k, v in configs.items()},
                          day, opts)
    assert row["feasible"] == 1.0 and row["conditions"].keys() == {"natural", "slow"}
    assert row["E_elec_weighted_J"] == pytest.approx(cells["E_elec_weighted_J"][d, s], rel=1e-12)
    assert row["actuator_mass_kg"] == pytest.approx(cells["actuator_mass_day_kg"][d, s], rel=1e-12)
    assert row["binding_condition"] == day.names[cells["binding_condition"][d, s]]
    assert (cells["binding_condition"][~found] == -1).all()


def _brute_front(cat, pairs, stage, configs, gait_set, opts):
    """Per (drive, stage): the set of configurations on the (day's energy, day's mass) front."""
    return {(d, s): front(ok, e, ms) for d, s, ok, e, ms in _day(cat, pairs, stage, configs, gait_set, opts)}


@pytest.mark.parametrize("one, u_max, i_max", [(False, 60.0, 40.0), (True, 30.0, 12.0)])
def test_the_front_per_drive_is_the_exact_non_dominated_set(setup, one, u_max, i_max):
    """keep="front": per (drive, stage) the feasible configurations on the (energy, mass) front, as a brute force
    (with a tight supply and driver the peaks decide some of the front)."""
    from ankle_jax.physics import gaitset

    cat, configs, gait = setup
    day = gaitset.single(gait) if one else _two_conditions()
    pairs = space.select_pairs(cat, "mass_kg <= 1")
    stage = [1.0, 2.5, 6.0, 15.0]
    opts = model.ModelOptions(driver_current=i_max, u_max=u_max)
    with aj.float64():
        r = ds.sweep_drives(cat, pairs, stage, configs, day, opts, keep="front", dtype=jnp.float64, chunk=4)
    want = _brute_front(cat, pairs, stage, configs, day, opts)
    got = {(d, s): {int(i) for i in r.front[d, s] if i >= 0} for d in range(len(pairs)) for s in range(len(stage))}
    assert got == want
    assert sum(len(v) > (1 if u_max > 50 else 0) for v in want.values()) >= 2 and not r.front_truncated.any()
    # the front's first point is the energy argmin
    with aj.float64():
        best = ds.sweep_drives(cat, pairs, stage, configs, day, opts, dtype=jnp.float64, K=1, chunk=4)
    np.testing.assert_allclose(r.best_value, best.best_value, rtol=1e-12)
    small = ds.sweep_drives(cat, pairs, stage, configs, day, opts, keep="front", front_size=1, chunk=4)
    assert small.front_truncated.any() and small.front.shape[-1] == 1


def test_every_front_point_is_re_evaluated_in_float64(setup):
    cat, configs, _ = setup
    day = _two_conditions()
    pairs = space.select_pairs(cat, "mass_kg <= 1")
    opts = model.ModelOptions(driver_current=40.0, u_max=60.0)
    r = ds.sweep_drives(cat, pairs, [2.5, 6.0], configs, day, opts, keep="front", chunk=4, front_size=8)
    cells = ds.cell_metrics(cat, r, day, opts, front=True)
    on = r.front >= 0
    assert cells["E_elec_weighted_J"].shape == r.front.shape and on.sum() > on[..., 0].sum()
    assert cells["feasible_all"][on].all() and np.isnan(cells["E_elec_weighted_J"][~on]).all()
    e, m = cells["E_elec_weighted_J"], cells["actuator_mass_day_kg"]
    for d, s in zip(*np.nonzero(on[..., 0])):  # along each front: energy up, mass down
        k = on[d, s].sum()
        assert (np.diff(e[d, s, :k]) >= 0).all() and (np.diff(m[d, s, :k]) < 0).all()


def test_the_estimate_counts_conditions_and_front_points_in_bytes_not_in_memory():
    """A chunk's passes are per (drive, stage ratio) whatever is kept: conditions and front slots add to the
    file, not to the memory. The day's catalog front sweep (84,242 drives x 8 x 441 x 7 conditions, 40
    points per front) was estimated at 15.2 GB of memory and a 67.9 GB file, and refused on less free disk;
    it peaked at 0.75 GB and wrote 8.8 MB (a front's empty slots are not stored)."""
    day = dict(conditions=7)
    argmin = ds.estimate(84242, 8, 441, 7 * 400, 64, **day)
    front = ds.estimate(84242, 8, 441, 7 * 400, 64, **day, front=40)
    one = ds.estimate(84242, 8, 441, 400, 64)
    assert front.disk_bytes == argmin.disk_bytes < 2e9 and front.bound_bytes > 35 * front.disk_bytes
    assert argmin.bound_bytes == 0 and "if every front slot holds one" in front.summary()
    assert "if every front slot" not in argmin.summary()
    assert one.memory_bytes < argmin.memory_bytes < front.memory_bytes < 1.5e9  # the samples of 7 conditions
    assert front.cells == argmin.cells == 7 * one.cells == 7 * 84242 * 8 * 441

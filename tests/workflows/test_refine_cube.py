"""Refining a cube (``refine_cube``): feasible rows stored, objectives and restrictions honoured."""

import numpy as np
import pytest

import ankle_jax as aj
from ankle_jax.store import cube
from ankle_jax.physics import model
from ankle_jax.engine import refinement as rf

PEA = {"n": {"logspace": [50, 800, 6]}, "k_p": {"linspace": [0, 1500, 6]}, "theta_eq_deg": {"linspace": [-10, 10, 6]}}
SEA = {"n": {"logspace": [50, 800, 8]}, "k_s": {"logspace": [100, 2000, 8], "rigid": True}}


@pytest.fixture
def pea(make_cube, copy_cube):
    return copy_cube(make_cube("pea", PEA, samples=400))


@pytest.fixture
def sea(make_cube, copy_cube):
    return copy_cube(make_cube("sea", SEA, samples=400))


def check_group(path, objective):
    arrays, attrs = cube.read_group(path, "refined")
    with cube.open(path) as c:
        g, cat, opts = c.gait(), c.catalog(), c.options()
        rows = len(arrays["motor"])
        assert rows > 0 and attrs["objective"] == objective
        for k in ("n", "k_s", "k_p", "theta_eq_deg", "start_flat_index", "start_objective", "objective",
                  "improvement", *c.metric_names):
            assert arrays[k].shape == (rows,), k
        assert arrays["objective_history"].shape[0] == rows and arrays["max_violation_history"].shape[0] == rows
        assert arrays["objective_history"].shape == arrays["max_violation_history"].shape
        o = rf.Objective.of(objective)
        for i in range(rows):  # each reported design, independently re-evaluated
            m = aj.evaluate(aj.Design.from_axes({k: arrays[k][i] for k in model.PARAM_OF}),
                            cat[str(arrays["motor"][i])], g, opts)
            assert bool(m.feasible)
            np.testing.assert_allclose(float(o.value(m)), arrays["objective"][i], rtol=1e-9)
        # never worse than the best feasible grid cell of its motor
        for mi, name in enumerate(c.axes["motor"]):
            sel = arrays["motor"] == name
            feas = np.asarray(c["feasible"][mi]).astype(bool)
            if feas.any() and sel.any():
                grid_best = float(np.min(np.asarray(o.value({k: np.asarray(c[k][mi], np.float64)
                                                             for k, _ in o.terms}))[feas]))
                assert arrays["objective"][sel].min() <= grid_best * (1 + 1e-5), name
    return arrays, attrs


def test_refine_cube_stores_feasible_rows(pea):
    out = aj.refine_cube(pea, top=3, options=aj.RefineOptions(rounds=6, steps=30))
    assert out.stored and set(out.motors) == {"RE40", "RE50"} and len(out.start_index) == len(out.motors)
    arrays, attrs = check_group(pea, "E_elec_J")
    assert np.all(arrays["improvement"][arrays["start_feasible"]] >= 0)
    assert attrs["top"] == 3 and attrs["free"] == ["n", "k_p", "theta_eq"]
    assert np.all(np.isinf(arrays["k_s"]))
    assert arrays["objective_history"].shape[1] == 6 * 30
    assert aj.best(pea, top=1).refined_attrs["objective"] == "E_elec_J"


def test_the_least_peak_power_under_an_energy_cap_stays_under_it(pea, run_cli):
    """``max_energy`` on a plain cube: the starts under it, a constraint of the optimizer and of the exact
    check: every stored design is under it (re-evaluated here), and the group records it."""
    with cube.open(pea) as c:
        e = np.where(np.asarray(c["feasible"][...]).astype(bool), np.asarray(c["E_elec_J"][...], np.float64), np.inf)
    cap = float(np.min(e)) * 1.05  # binds: the least peak power of the grid lies far above it
    r = run_cli("refine", pea, "--top", "2", "--objective", "P_elec_peak_W", "--max-energy", cap,
                "--rounds", "4", "--steps", "20")
    assert r.exit_code == 0, r.output
    arrays, attrs = cube.read_group(pea, "refined")
    assert attrs["max_energy_J"] == cap and len(arrays["motor"]) > 0
    with cube.open(pea) as c:
        g, cat, opts = c.gait(), c.catalog(), c.options()
        peak = np.asarray(c["P_elec_peak_W"][...], np.float64)
        for i, name in enumerate(arrays["motor"]):  # each stored design, re-evaluated: under the cap, feasible
            m = aj.evaluate(aj.Design.from_axes({k: arrays[k][i] for k in model.PARAM_OF}), cat[str(name)], g, opts)
            assert bool(m.feasible) and float(m.E_elec_J) <= cap
            assert float(m.P_elec_peak_W) == pytest.approx(arrays["objective"][i], rel=1e-9)
        for mi, name in enumerate(c.axes["motor"]):  # each motor's best: never worse than its best cell under the cap
            sel = arrays["motor"] == name
            if sel.any():
                assert arrays["objective"][sel].min() <= np.min(np.where(e[mi] <= cap, peak[mi], np.inf)) * (1 + 1e-5)
    r = run_cli("refine", pea, "--max-energy", "0.5")
    assert r.one_line_error("--max-energy", "no feasible cell under 0.5 J per stride"), r.output


def test_the_pattern_search_after_the_optimizer_never_does_worse(pea, copy_cube):
    """``iterations`` adds the exact pattern search to a plain cube's refinement, as on every kind: each row
    at most the optimizer's alone, exactly feasible, its evaluations stored; without it the group is as
    the release stored it."""
    opts = aj.RefineOptions(rounds=4, steps=20)
    alone = aj.refine_cube(copy_cube(pea), top=2, options=opts, store=False).result
    searched = aj.refine_cube(pea, top=2, options=opts, iterations=30).result
    both = alone.feasible & searched.feasible
    assert both.any() and np.all(searched.feasible >= alone.feasible)
    assert np.all(searched.objective[both] <= alone.objective[both])
    assert any("+search" in str(s) for s in searched.source)
    # a row the search improved names the optimizer's pick in full, then "+search" (none cut short)
    picks = ("end", "best-iterate", "bisection", "start")
    assert all(str(s) in picks or str(s).removesuffix("+search") in picks for s in searched.source[searched.feasible])
    arrays, attrs = check_group(pea, "E_elec_J")
    assert attrs["search_iterations"] == 30 and np.all(arrays["evaluations"] > 0)
    assert alone.evaluations is None


def test_weights_gear_ratios_nearly_feasible(sea):
    aj.refine_cube(sea, top=2, nearly_feasible=True, objective="E_elec_J=1,P_elec_peak_W=0.01",
                   gear_ratios=[150, 200, 230, 250, 270, 300], options=aj.RefineOptions(rounds=6, steps=30))
    arrays, attrs = check_group(sea, "E_elec_J=1,P_elec_peak_W=0.01")
    assert set(arrays["n"]) <= {150.0, 200.0, 230.0, 250.0, 270.0, 300.0}
    assert attrs["nearly_feasible"] is True and attrs["gear_ratios"][0] == 150.0


def test_no_store_leaves_the_cube_alone(pea):
    out = aj.refine_cube(pea, top=2, store=False, options=aj.RefineOptions(rounds=2, steps=10))
    assert not out.stored and out.result.feasible.any()
    assert cube.read_group(pea, "refined") is None


@pytest.mark.parametrize("kwargs, field", [
    (dict(objective="E_elec"), "objective"),
    (dict(integer_n=True, gear_ratios=[100.0]), "gear_ratios"),
    (dict(top=0), "top"),
    (dict(slack=-1.0), "slack"),
    (dict(bounds="n=9:1"), "bounds"),
])
def test_bad_input_names_the_field_and_leaves_the_cube_alone(pea, kwargs, field):
    with pytest.raises(aj.InputError) as e:
        aj.refine_cube(pea, **kwargs)
    assert e.value.field == field and "\n" not in str(e.value)
    assert cube.read_group(pea, "refined") is None


def test_without_feasible_cells(make_cube):
    path = make_cube("pea", {"n": [100, 200], "k_p": [0, 500], "theta_eq_deg": [0]}, ("RE40",), samples=400,
                     model={"u_max": 1.0})  # nothing is feasible at 1 V
    with pytest.raises(aj.InputError, match="no feasible finished cell"):
        aj.refine_cube(path)
    assert cube.read_group(path, "refined") is None

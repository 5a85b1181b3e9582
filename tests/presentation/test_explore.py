"""``ankle-jax explore``'s exploration table (every kind of file) and the page written from it, without a browser."""

from __future__ import annotations

import json
import math
import shlex
import subprocess
import sys

import numpy as np
import pytest

import ankle_jax as aj
from ankle_jax import workflows
from ankle_jax.physics import gaitset
from ankle_jax import quantities
from ankle_jax.workflows import exploration_table, pareto_front

pytest.importorskip("bokeh", reason="bokeh is not installed (pip install -e '.[explore]')")


@pytest.fixture(scope="module")
def pea_table(pea_cube):
    return exploration_table(pea_cube)


def _feasible_ids(path):
    with aj.open_cube(path) as c:
        idx = [i[v["feasible"].astype(bool)] for i, v in c.iter_blocks(["feasible"])]
    return np.sort(np.concatenate(idx))


def test_plain_cube_table_front_recommendation_and_commands(pea_cube, pea_table, run_cli, tmp_path):
    t = pea_table
    feasible = _feasible_ids(pea_cube)
    assert t.kind == "cube" and t.feasible and t.rows == len(feasible) == t.feasible_count  # all drawn
    np.testing.assert_array_equal(t.ids, feasible)
    assert t.rule.startswith(f"All {len(feasible):,} feasible designs")
    front = pareto_front(pea_cube, ("E_elec_J", "P_elec_peak_W"), store=False)
    np.testing.assert_array_equal(t.ids[t.nondominated], np.sort(front.table["flat_index"]))
    best = aj.best(pea_cube, top=1)
    low = min((r for rs in best.motors.values() for r in rs), key=lambda r: r["E_elec_J"])
    assert t.ids[t.recommended] == low["flat_index"] and t.recommendation == best.recommendation
    for n in t.metrics:  # labels and units come from the registry
        assert t.quantities[n]["unit"] == quantities.get(n).unit and t.quantities[n]["label"] == quantities.get(n).label
    # the evaluate command of the recommendation re-evaluates it
    words = shlex.split(t.commands[t.recommended])
    assert words[:2] == ["ankle-jax", "evaluate"]
    r = run_cli(*words[1:], "--json", tmp_path / "e.json")
    assert r.exit_code == 0, r.output
    got = json.loads((tmp_path / "e.json").read_text())
    assert math.isclose(got["E_elec_J"], t.columns["E_elec_J"][t.recommended], rel_tol=1e-5)
    assert got["E_elec_J"] == pytest.approx(low["E_elec_J"], rel=1e-12)  # float64 both ways
    # the curves are float64 model.timeseries of the design
    c = t.curves[t.recommended]
    with aj.open_cube(pea_cube) as cube:
        gait, cat, opt = cube.gait(), cube.catalog(), cube.options()
    d = aj.Design.make(low["n"], k_p=low["k_p"], theta_eq_deg=low["theta_eq_deg"])
    ts = aj.timeseries(d, cat[low["motor"]], gait, opt)
    assert c["peak_I"][0] == pytest.approx(float(np.max(np.abs(ts["current_A"]))), rel=1e-12)
    assert c["I_max"] == float(cat[low["motor"]].current_max) and c["U_max"] == opt.u_max
    step = math.ceil(gait.samples / 100)
    np.testing.assert_allclose(c["T_s"][0], np.asarray(ts["spring_torque_Nm"])[::step], rtol=1e-12, atol=1e-12)
    assert set(t.curves) >= set(np.flatnonzero(t.nondominated).tolist())


def test_a_plain_cube_is_explored_on_its_actuator_mass_too(pea_cube):
    """A plain cube stores no mass; the explorer forms each drawn design's (as best and pareto do) and
    takes it as a front objective: the front is pareto's on (E_elec_J, actuator_mass_kg)."""
    t = exploration_table(pea_cube, objectives="E_elec_J,actuator_mass_kg")
    assert "actuator_mass_kg" in t.metrics and t.quantities["actuator_mass_kg"]["compact"] == "actuator mass [kg]"
    f = aj.pareto(pea_cube, "E_elec_J,actuator_mass_kg", store=False)
    assert sorted(t.ids[t.nondominated].tolist()) == sorted(f.table["flat_index"].tolist())
    at = {int(i): k for i, k in zip(f.table["flat_index"], f.table["actuator_mass_kg"])}
    for i, kg in zip(t.ids, t.columns["actuator_mass_kg"]):
        if int(i) in at:
            assert kg == at[int(i)]
    best = aj.best(pea_cube, top=1, by="actuator_mass_kg")
    row = best.motors["RE50"][0]
    assert np.nanmin(t.columns["actuator_mass_kg"]) <= row["actuator_mass_kg"] * (1 + 1e-12)


def test_down_sampling_keeps_the_front_and_the_recommendation_and_states_its_rule(pea_cube, pea_table):
    small = exploration_table(pea_cube, max_points=100)
    feasible = _feasible_ids(pea_cube)
    assert small.rows <= 100
    kept = set(pea_table.ids[pea_table.nondominated]) | {pea_table.ids[pea_table.recommended]}
    assert kept <= set(small.ids.tolist())
    k = 2 ** math.ceil(math.log2(len(feasible) / (100 - len(kept))))
    assert set(feasible[::k].tolist()) | kept == set(small.ids.tolist())
    assert f"one in every {k:,} of the feasible designs in storage order" in small.rule
    assert f"{small.rows:,} distinct designs in all" in small.rule


def test_nothing_feasible_shows_the_least_overloaded_and_says_so(infeasible_cube, tmp_path, run_cli):
    t = exploration_table(infeasible_cube)
    assert not t.feasible and t.feasible_count == 0
    with aj.open_cube(infeasible_cube) as c:
        (idx, v), = list(c.iter_blocks(quantities.CONSTRAINTS))
    worst = np.max(np.stack([v[k] for k in quantities.CONSTRAINTS]), axis=0)
    assert set(t.ids.tolist()) == set(idx[np.isfinite(worst)].tolist())  # fewer than CLOSEST: all of them
    assert t.ids[t.recommended] == idx[np.nanargmin(worst)]
    assert t.recommendation.startswith("No feasible design") and "least overloaded" in t.rule
    out = tmp_path / "x.html"
    r = run_cli("explore", infeasible_cube, "-o", out)
    assert r.exit_code == 0, r.output
    assert "Nothing is feasible: the points are the least overloaded designs" in out.read_text()


def test_an_objective_the_cube_lacks_is_one_line_naming_the_ones_it_has(pea_cube, run_cli, tmp_path):
    out = tmp_path / "e.html"
    r = run_cli("explore", pea_cube, "-o", out, "--objectives", "E_elec_J,winding_temperature_C")  # a drive's
    assert r.one_line_error("--objectives", "'winding_temperature_C' is not in", "it has: P_mech_peak_W", "E_elec_J",
                            "actuator_mass_kg")
    assert not out.exists()
    r = run_cli("explore", pea_cube, "-o", out, "--include", "99999999")
    assert r.one_line_error("--include", "outside") and not out.exists()
    r = run_cli("explore", tmp_path / "none.h5", "-o", out)
    assert r.one_line_error("no such file") and not out.exists()


def test_include_gets_curves_and_the_page_is_self_contained(pea_cube, pea_table, run_cli, tmp_path):
    other = int(pea_table.ids[np.flatnonzero(~pea_table.nondominated)[0]])
    out = tmp_path / "e.html"
    r = run_cli("explore", pea_cube, "-o", out, "--include", other, "--objectives", "E_elec_J,reflected_inertia_kgm2")
    assert r.exit_code == 0, r.output
    page = out.read_text()
    data = json.loads(page.split('id="explore-data">')[1].split("</script>")[0].replace("<\\/", "</"))
    t = exploration_table(pea_cube, include=[other], objectives="E_elec_J,reflected_inertia_kgm2")
    assert int(np.searchsorted(t.ids, other)) in t.curves and str(int(np.searchsorted(t.ids, other))) in data["curves"]
    assert data["front"] == ["E_elec_J", "reflected_inertia_kgm2"]
    assert "<script src=" not in page and "<link rel=\"stylesheet\" href=" not in page  # nothing to fetch


def test_gait_set_cube_and_drive_file(tmp_path, run_cli):
    grid, s = tmp_path / "g.toml", tmp_path / "s.toml"
    grid.write_text('topology = "pea"\nmotors = ["RE40", "RE50"]\n[gait]\nmass = 82\n[axes]\nn = {logspace = [100, 400, 8]}\n'
                    'k_p = {linspace = [0, 900, 6]}\ntheta_eq_deg = [-4, 0]\n')
    s.write_text('samples = 120\n[[condition]]\nname = "nat"\ngait = "bovi2011/level_natural"\nweight = 1000\n'
                 '[[condition]]\nname = "medium"\ngait = "bovi2011/level_medium"\nweight = 100\n')
    cube = tmp_path / "set.h5"
    assert run_cli("sweep", grid, "--gait-set", s, "-o", cube, "--quiet").exit_code == 0
    t = exploration_table(cube)
    assert t.kind == "set" and t.conditions == ("nat", "medium") and t.front == ("E_elec_weighted_J",
                                                                                "P_elec_peak_W_worst")
    assert t.quantities["P_elec_peak_W_worst"]["label"] == "peak electrical power, worst condition"
    assert t.quantities["E_elec_weighted_J"] == {"label": "electrical energy per day", "unit": "J/day", "sense": "min",
                                                 "compact": "E_day [J/day]"}
    # the day's stored mass and binding ratio, and the system mass from them, as columns to plot and brush
    assert {"actuator_mass_day_kg", "system_mass_kg", "binding_ratio"} <= set(t.columns)
    np.testing.assert_allclose(t.columns["system_mass_kg"], np.asarray(t.columns["actuator_mass_day_kg"], float)
                               + gaitset.battery_mass_kg(np.asarray(t.columns["E_elec_weighted_J"], float)), rtol=1e-6)
    if t.feasible:
        c = t.curves[t.recommended]
        assert c["conditions"] == ["nat", "medium"] and len(c["I"]) == 2
        assert t.recommendation.startswith("Lowest energy for the day")
    else:
        assert "least overloaded" in t.rule
    # each command reloads this day: the set's file, the grid spec's subject mass (82 kg, not the set's 75)
    words = shlex.split(t.commands[0])
    assert words[words.index("--gait-set") + 1] == str(s) and words[words.index("--mass") + 1] == "82.0"
    assert "the strides this file was swept over" not in t.summary
    out = tmp_path / "e.json"
    assert run_cli(*words[1:], "--json", out).exit_code == 0
    assert json.loads(out.read_text())["E_elec_weighted_J"] == pytest.approx(
        float(t.columns["E_elec_weighted_J"][0]), rel=1e-5)
    r = run_cli("explore", cube, "-o", tmp_path / "set.html")
    assert r.exit_code == 0, r.output
    # a mass given only as --mass, which the spec does not record: the commands still give the stored strides
    bare, by_flag = tmp_path / "bare.toml", tmp_path / "flag.h5"
    bare.write_text(grid.read_text().replace("[gait]\nmass = 82\n", ""))
    assert run_cli("sweep", bare, "--gait-set", s, "--mass", "77", "-o", by_flag, "--quiet").exit_code == 0
    t = exploration_table(by_flag)
    words = shlex.split(t.commands[0])
    assert words[words.index("--mass") + 1] == "77.0" and "the strides this file was swept over" not in t.summary

    from catalogs import COMPAT3, GEARS3, MOTORS3, folder

    (tmp_path / "cat").mkdir()
    cat_dir = folder(tmp_path / "cat", MOTORS3, GEARS3, COMPAT3)
    spec = tmp_path / "drives.toml"
    spec.write_text(f'catalog = "{cat_dir}"\nmotor_filter = "mass_kg <= 1"\n[axes]\nstage_ratio = [1.0, 2.0, 3.5, 6.0]\n'
                    'k_s = [400.0, "inf"]\nk_p = [0.0, 200.0]\ntheta_eq_deg = [0.0]\n[gait]\nsamples = 100\n'
                    '[model]\ndriver_current = 40.0\nu_max = 60.0\n')
    drives = tmp_path / "d.h5"
    assert run_cli("drives", spec, "-o", drives, "--quiet").exit_code == 0
    t = exploration_table(drives)
    ds = aj.open_dataset(drives)
    assert t.kind == "drives" and t.front == ("E_elec_J", "actuator_mass_kg")
    assert t.rows == int(ds.feasible.values.sum())
    e = np.where(ds.feasible.values, ds.E_elec_J.values, np.inf).reshape(-1)
    assert t.ids[t.recommended] == int(np.argmin(e))
    words = shlex.split(t.commands[t.recommended])
    r = run_cli(*words[1:], "--json", tmp_path / "d.json")
    assert r.exit_code == 0, r.output
    assert json.loads((tmp_path / "d.json").read_text())["E_elec_J"] == pytest.approx(float(np.min(e)), rel=1e-9)
    assert t.curves[t.recommended]["I_max"] <= 40.0  # the driver's current limit binds the motor's
    assert run_cli("explore", drives, "-o", tmp_path / "d.html").exit_code == 0


def test_import_ankle_jax_does_not_import_bokeh():
    code = "import sys, ankle_jax as aj; aj.explore; print('bokeh' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "False"


def test_python_api_returns_the_page(pea_cube, tmp_path):
    page = aj.explore(pea_cube, max_points=150)
    assert isinstance(page, aj.ExplorePage) and page.table.rows <= 150 and "explore" in aj.__all__
    assert page.html.startswith("<!DOCTYPE html>") and 'id="explore-data"' in page.html
    assert page._repr_html_().startswith("<iframe srcdoc=")  # a notebook shows the page apart from its own scripts
    out = page.save(tmp_path / "p.html")
    assert out.read_text(encoding="utf-8") == page.html
    with pytest.raises(aj.InputError, match="does not exist"):
        page.save(tmp_path / "missing" / "p.html")


def _cell_metrics(path):
    """A drive file's stored front points re-evaluated by ``drive_sweep.cell_metrics(front=True)`` (float64)."""
    from ankle_jax.engine.drive_sweep import DriveSweep, cell_metrics
    from ankle_jax.store import dataset as store

    ds, m = aj.open_dataset(path), store.meta(path)
    cfg = {k: ds[f"spring_{k}"].values for k in ("k_s", "k_p", "theta_eq_deg")}
    res = DriveSweep(tuple(tuple(p) for p in m["pairs"]), ds.ratio.values, cfg, m["objective"],
                     ds.best_config.values, ds.objective_value.values, 0.0, 0, front=ds.front_config.values)
    return cell_metrics(store.drive_catalog(path), res, store.gait(path), store.options(m),
                        stage_efficiency=m["stage_efficiency"], front=True)


def test_day_drive_file_table_is_its_float64_cells_and_each_command_re_evaluates_the_day(day_drives, run_cli,
                                                                                        tmp_path):
    path = day_drives["ok"]
    t = exploration_table(path)
    cm = _cell_metrics(path)
    feas = cm["feasible_all"].reshape(-1)

    def at(k):  # a cell_metrics array at the table's rows: (conditions, rows) or (rows,)
        return cm[k].reshape(2, -1)[:, t.ids] if cm[k].ndim == 4 else cm[k].reshape(-1)[t.ids]

    assert t.kind == "drives" and t.conditions == ("nat", "medium") and t.feasible
    assert t.front == ("E_elec_weighted_Wh", "actuator_mass_day_kg")
    assert t.quantities["E_elec_weighted_Wh"] == {"label": "electrical energy per day", "unit": "Wh/day",
                                                  "sense": "min", "compact": "E_day [Wh/day]"}
    assert t.quantities["actuator_mass_day_kg"]["unit"] == "kg"
    np.testing.assert_array_equal(t.ids, np.flatnonzero(feas))  # every feasible stored design is a point
    n_ok = int(feas.sum())
    assert t.rows == t.feasible_count == n_ok > 20 and t.rule.startswith(f"All {n_ok} feasible points")
    np.testing.assert_array_equal(t.columns["E_elec_weighted_Wh"], at("E_elec_weighted_J") / 3600)
    np.testing.assert_array_equal(t.columns["actuator_mass_day_kg"], at("actuator_mass_day_kg"))
    for n in ("P_elec_peak_W", "speed_ratio", "voltage_ratio", "winding_temperature_C", "gearbox_torque_ratio"):
        np.testing.assert_array_equal(t.columns[f"{n}_worst"], at(n).max(axis=0))
    np.testing.assert_array_equal(t.columns["mean_motor_efficiency_worst"], at("mean_motor_efficiency").min(axis=0))
    np.testing.assert_array_equal(t.columns["binding_condition"], np.array(["nat", "medium"])[at("binding_condition")])
    for a in ("n", "k_s", "k_p", "theta_eq_deg"):
        np.testing.assert_array_equal(t.columns[a], at(a))
    d, s, _ = np.unravel_index(t.ids, cm["feasible_all"].shape)
    ds = aj.open_dataset(path)
    np.testing.assert_array_equal(t.columns["stage_ratio"], ds.ratio.values[s])
    np.testing.assert_array_equal(t.columns["drive"], ds.drive.values[d])
    assert set(t.columns["drive_family"]) <= {"BLDC + planetary", "DC + planetary"}
    # the non-dominated: the exact front of every feasible point on the day's energy and mass (drive_pareto)
    front = workflows.drive_pareto(path, "E_elec_weighted_J,actuator_mass_day_kg")["designs"]
    got = sorted(zip(t.columns["E_elec_weighted_Wh"][t.nondominated], t.columns["actuator_mass_day_kg"][t.nondominated]))
    assert len(got) == len(front) >= 2
    for (e, m), r in zip(got, sorted(front, key=lambda r: r["E_elec_weighted_J"])):
        assert e == pytest.approx(r["E_elec_weighted_J"] / 3600, rel=1e-14) and m == r["actuator_mass_day_kg"]
    # the recommendation: best's lowest energy for the day
    best = aj.best(path)
    low = best.answers["lowest_energy"]
    assert t.recommendation == best.recommendation  # best's paragraph, word for word
    r = t.recommended
    assert (t.columns["drive"][r], t.columns["stage_ratio"][r]) == (low["drive"], low["stage_ratio"])
    assert t.columns["E_elec_weighted_Wh"][r] * 3600 == pytest.approx(low["E_elec_weighted_J"], rel=1e-12)
    assert t.recommendation.startswith(f"Lowest energy for the day: {low['drive']}")
    # curves: one line per condition of the day, for the front and the recommendation
    c = t.curves[r]
    assert c["conditions"] == ["nat", "medium"] and len(c["I"]) == len(c["T"]) == 2 and c["I_max"] <= 60.0
    assert set(t.curves) >= set(np.flatnonzero(t.nondominated).tolist()) | {r}
    # the evaluate command re-evaluates the design over the day, at the spec's set-level mass
    words = shlex.split(t.commands[r])
    assert words[words.index("--gait-set") + 1].endswith("day.toml") and words[words.index("--mass") + 1] == "70.0"
    assert words[words.index("--gearbox") + 1] == t.columns["gearbox"][r] and "--stage-ratio" in words
    out = tmp_path / "e.json"
    res = run_cli(*words[1:], "--json", out)
    assert res.exit_code == 0, res.output
    e = json.loads(out.read_text())
    assert e["E_elec_weighted_J"] == pytest.approx(low["E_elec_weighted_J"], rel=1e-9) and e["feasible"] is True
    assert e["binding_condition"] == t.columns["binding_condition"][r]
    assert "the strides this file was swept over" not in t.summary  # the commands give its strides
    page = tmp_path / "day.html"
    res = run_cli("explore", path, "-o", page)
    assert res.exit_code == 0, res.output
    assert "Wh/day" in page.read_text() and "drive family" in page.read_text()


def test_day_drive_file_down_samples_keeping_the_front_and_the_recommendation(day_drives):
    from ankle_jax.workflows._explore import _drives

    path = day_drives["ok"]
    full = exploration_table(path)
    small = _drives(path, None, (), 20)  # below the public minimum of 100: the rule on a small file
    kept = set(full.ids[full.nondominated]) | {full.ids[full.recommended]}
    k = 2 ** math.ceil(math.log2(len(full.ids) / (20 - len(kept))))
    assert set(full.ids[::k].tolist()) | kept == set(small.ids.tolist()) and small.rows <= 20
    assert f"one in every {k:,} of the feasible points of the (drive, stage ratio) fronts all day" in small.rule
    assert small.ids[small.recommended] == full.ids[full.recommended]


def test_day_drive_file_with_nothing_feasible_shows_the_least_overloaded(day_drives, run_cli, tmp_path):
    from ankle_jax.workflows._explore import CLOSEST

    path = day_drives["none"]
    assert not aj.open_dataset(path).feasible_all.values.any()
    t = exploration_table(path)
    assert not t.feasible and t.feasible_count == 0 and t.cells == 8 * 5 * 75
    assert t.rows == CLOSEST and "least overloaded" in t.rule and "re-evaluated in float64" in t.rule
    assert t.recommendation.startswith("No design is feasible all day")
    ratios = ("speed_ratio", "rms_torque_ratio", "peak_current_ratio", "voltage_ratio", "gearbox_torque_ratio",
              "gearbox_peak_torque_ratio")
    worst = np.max([t.columns[f"{n}_worst"] for n in ratios], axis=0)
    assert worst[t.recommended] == worst.min() > 1
    words = shlex.split(t.commands[t.recommended])
    out = tmp_path / "e.json"
    r = run_cli(*words[1:], "--json", out)
    assert r.exit_code == 0, r.output
    e = json.loads(out.read_text())
    assert e["feasible"] is False
    assert max(c[n] for c in e["conditions"].values() for n in ratios) == pytest.approx(worst[t.recommended],
                                                                                          rel=1e-9)
    from ankle_jax.present.explore import build

    assert "Nothing is feasible: the points are the least overloaded designs" in build(t)


def test_an_objective_a_day_drive_file_lacks_is_one_line_naming_the_ones_it_has(day_drives, run_cli, tmp_path):
    out = tmp_path / "e.html"
    for key in ("ok", "none"):
        r = run_cli("explore", day_drives[key], "-o", out, "--objectives", "E_elec_J,actuator_mass_kg")
        assert r.one_line_error("--objectives", "'E_elec_J' is not in", "it has: E_elec_weighted_Wh, "
                                "E_elec_noregen_weighted_Wh, actuator_mass_day_kg, system_mass_kg")
        assert r.exit_code == 2 and not out.exists()
    r = run_cli("explore", day_drives["ok"], "-o", out, "--include", "0")
    assert r.one_line_error("--include", "no feasible design stored") and not out.exists()


def test_one_gait_drive_file_with_fronts(tmp_path, run_cli):
    """A drive file over one gait that keeps each (drive, stage ratio)'s (energy, mass) front: every feasible
    point drawn, best's lowest energy recommended, its command re-evaluating it."""
    from catalogs import COMPAT3, GEARS3, MOTORS3, folder

    (tmp_path / "cat").mkdir()
    folder(tmp_path / "cat", MOTORS3, GEARS3, COMPAT3)
    spec = tmp_path / "f.toml"
    spec.write_text(f'catalog = "{tmp_path / "cat"}"\n[gait]\nsamples = 100\n[reduce]\nkeep = ["front", "E_elec_J", '
                    '"actuator_mass_kg"]\nfront_size = 12\n[axes]\nstage_ratio = [1.6, 2.5, 4.0, 6.0]\n'
                    'k_s = [350.0, 1000.0, "inf"]\nk_p = [0.0, 120.0, 300.0]\ntheta_eq_deg = [0.0]\n'
                    '[model]\ndriver_current = 60.0\nu_max = 120.0\n')
    path = tmp_path / "f.h5"
    assert run_cli("drives", spec, "-o", path, "--quiet").exit_code == 0
    ds = aj.open_dataset(path)
    assert "front" in ds.dims
    t = exploration_table(path)
    np.testing.assert_array_equal(t.ids, np.flatnonzero(ds.feasible.values.reshape(-1)))
    np.testing.assert_array_equal(t.columns["E_elec_J"], ds.E_elec_J.values.reshape(-1)[t.ids])
    e = np.where(ds.feasible.values, ds.E_elec_J.values, np.inf).reshape(-1)
    assert t.ids[t.recommended] == int(np.argmin(e)) and t.front == ("E_elec_J", "actuator_mass_kg")
    r = run_cli(*shlex.split(t.commands[t.recommended])[1:], "--json", tmp_path / "e.json")
    assert r.exit_code == 0, r.output
    assert json.loads((tmp_path / "e.json").read_text())["E_elec_J"] == pytest.approx(float(e.min()), rel=1e-9)

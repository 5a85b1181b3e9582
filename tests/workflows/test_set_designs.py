"""best on a gait-set cube lists each motor's best distinct designs for the day, each rechecked in
float64 in every condition: checked against every stored cell evaluated condition by condition
(``gaitset.evaluate_set``, ``model.evaluate`` per condition)."""

from __future__ import annotations

import json

import h5py
import numpy as np
import pytest

import ankle_jax as aj
from ankle_jax import workflows
from ankle_jax.physics import gaitset as gs_mod
from ankle_jax.physics import model
from ankle_jax.workflows import set_designs, sweep_set
from gaitsets import NATURAL, set_toml

AXES = {"n": {"logspace": [60, 600, 7]}, "k_p": {"linspace": [0, 900, 4]}, "theta_eq_deg": [-4.0, 0.0, 4.0]}
SET = set_toml(NATURAL, ("slow", "bovi2011/level_slow", 300), samples=120)


def _spec(**extra):
    return aj.GridSpec.from_dict({"topology": "pea", "motors": ["RE40", "RE50"], "axes": AXES,
                                  "gait": {"samples": 120}, **extra})


@pytest.fixture(scope="module")
def day():
    return gs_mod.from_toml(SET, name="t.toml")


class _Day:
    """One design's day from its conditions' float64 metrics, aggregated here by hand."""

    def __init__(self, per: dict, weights: dict):
        self.conditions = per
        self.E_elec_weighted_J = sum(weights[c] * m["E_elec_J"] for c, m in per.items())
        self.feasible = all(m["feasible"] for m in per.values())
        worst = {c: max(m[k] for k in aj.quantities.CONSTRAINTS) for c, m in per.items()}
        self.binding_condition = max(worst, key=worst.get)
        m = per[self.binding_condition]
        self.binding_constraint = max(aj.quantities.CONSTRAINTS, key=lambda k: m[k])


def _oracle(ds, day, reduced=(), options=model.ModelOptions()):
    """Every stored cell in float64, each condition on its own (``model.evaluate_many``):
    {motor: [(E_day, design, day)]}."""
    cat = aj.load_catalog()
    dims = list(ds["E_elec_weighted_J"].dims)
    at = np.unravel_index(np.arange(ds["E_elec_weighted_J"].size), ds["E_elec_weighted_J"].shape)
    d = {{"drive": "motor", "ratio": "n"}.get(a, a): ds[a].values[i] for a, i in zip(dims, at)}  # design names
    for a in reduced:
        d[a] = ds[f"grid_{a}"].values[ds[f"argmin_{a}"].values[at].astype(int)]
    weights = dict(zip(day.names, day.weights))
    out = {}
    for m in np.unique(d["motor"]):
        sel = np.flatnonzero(d["motor"] == m)
        design = model.Design.make(d["n"][sel], k_p=d["k_p"][sel], theta_eq_deg=d["theta_eq_deg"][sel])
        per = {c.name: model.evaluate_many(design, cat[str(m)], c.gait, options) for c in day.conditions}
        out[str(m)] = [(r.E_elec_weighted_J, {a: float(d[a][i]) for a in ("n", "k_p", "theta_eq_deg")}, r)
                       for j, i in enumerate(sel)
                       for r in [_Day({c: {k: float(np.asarray(v)[j]) for k, v in met._asdict().items()}
                                       for c, met in per.items()}, weights)]]
    return out


def test_each_motors_best_designs_for_the_day_are_the_float64_oracles(day):
    """Over a sweep reduced over θ_eq: each stored cell's θ_eq is its argmin's, and an axis reduced
    counts for distinctness as a kept one (the CLI test below lists a full grid's)."""
    reduce = ["theta_eq_deg"]
    ds = sweep_set(_spec(reduce=reduce), day)
    got = set_designs(ds, day, aj.load_catalog(), model.ModelOptions(), 4)
    oracle = _oracle(ds, day, reduce)
    assert set(got) == {"RE40", "RE50"}
    def index(a, v):  # the value's position on its grid axis (a reduced one: its grid_ coordinate)
        a = {"n": "ratio"}.get(a, a)  # the one layout's dim of n
        return int(np.flatnonzero(np.asarray(ds[a].values if a in ds.dims else ds[f"grid_{a}"].values) == v)[0])

    for motor, rows in got.items():
        feasible = sorted((e, d, r) for e, d, r in oracle[motor] if r.feasible)
        assert feasible, motor  # the space is chosen so that each motor has designs feasible all day
        assert 1 <= len(rows) <= 4
        assert rows[0]["E_elec_weighted_J"] == pytest.approx(feasible[0][0], rel=1e-12)  # the motor's best
        assert {k: rows[0][k] for k in ("n", "k_p", "theta_eq_deg")} == feasible[0][1]
        energies = [r["E_elec_weighted_J"] for r in rows]
        assert energies == sorted(energies)
        by_design = {tuple(d.values()): res for e, d, res in oracle[motor]}
        for i, r in enumerate(rows):
            res = by_design[(r["n"], r["k_p"], r["theta_eq_deg"])]
            assert res.feasible and r["feasible_all"]
            assert r["E_elec_weighted_J"] == pytest.approx(res.E_elec_weighted_J, rel=1e-12)
            assert r["binding_condition"] == res.binding_condition
            assert r["binding_constraint"] == res.binding_constraint
            want = [f"{k} ({c})" for k in aj.quantities.CONSTRAINTS
                    for c in [max(res.conditions, key=lambda c: res.conditions[c][k])]
                    if res.conditions[c][k] >= workflows.LIMIT_RATIO]  # the condition of the largest
            assert r["at_limit"] == want
            for earlier in rows[:i]:  # distinct: not within one grid step on every axis of a better one
                assert not all(abs(index(k, r[k]) - index(k, earlier[k])) <= 1 for k in ("n", "k_p", "theta_eq_deg"))


def _swept(tmp_path, run_cli, model_table: str = "") -> object:
    """The test grid swept over SET on the command line: the cube's path."""
    grid = tmp_path / "g.toml"
    grid.write_text('topology = "pea"\nmotors = ["RE40", "RE50"]\n' + model_table + '[axes]\n'
                    'n = {logspace = [60, 600, 7]}\nk_p = {linspace = [0, 900, 4]}\ntheta_eq_deg = [-4, 0, 4]\n')
    (tmp_path / "s.toml").write_text(SET)
    cube = tmp_path / "s.h5"
    assert run_cli("sweep", grid, "--gait-set", tmp_path / "s.toml", "-o", cube, "--quiet").exit_code == 0
    return cube


def test_best_on_a_set_cube_lists_them_and_json_is_the_answer(tmp_path, run_cli):
    cube = _swept(tmp_path, run_cli)
    out = tmp_path / "b.json"
    r = run_cli("best", cube, "--top", "2", "--json", out)
    assert r.exit_code == 0, r.output
    assert "the 2 best distinct designs for the day per motor" in r.output
    doc = json.loads(out.read_text())["set_cubes"][0]
    assert set(doc["designs"]) == {"RE40", "RE50"} and all(1 <= len(v) <= 2 for v in doc["designs"].values())
    a = aj.best(cube, top=2)
    assert json.loads(json.dumps(a.as_dict(), default=float)) == doc
    best_day = min((v[0] for v in doc["designs"].values()), key=lambda r: r["E_elec_weighted_J"])
    assert best_day["E_elec_weighted_J"] == pytest.approx(doc["day"]["E_elec_weighted_J"], rel=1e-12)
    assert run_cli("best", cube, "--top", "0").one_line_error("top")
    # the paper's motors give no mass_kg: every mass shown is the springs' alone, and best says so
    note = "RE40, RE50: no mass_kg in the motor TOML, so the actuator mass is the springs' alone"
    assert doc["mass_note"].startswith(note) and f"actuator mass: {note}" in r.output
    assert (note in a.recommendation) == (a.best.lightest is not None)
    report = tmp_path / "report"
    assert run_cli("report", cube, "-o", report).exit_code == 0
    import html

    assert note in html.unescape((report / "index.html").read_text())


def test_a_set_cube_of_motors_with_a_mass_has_no_mass_note(tmp_path, run_cli):
    cat = aj.load_catalog()
    motors = tmp_path / "m.toml"
    motors.write_text("".join(f"[{m}]\n" + "".join(f"{k} = {v!r}\n" for k, v in t.items()) + "mass_kg = 0.48\n"
                              for m, t in zip(cat.names, cat.entries)))
    grid = tmp_path / "g.toml"
    grid.write_text(f'topology = "pea"\nmotors = ["RE40", "RE50"]\nmotors_files = ["{motors}"]\n[axes]\n'
                    'n = {logspace = [60, 600, 7]}\nk_p = {linspace = [0, 900, 4]}\ntheta_eq_deg = [-4, 0, 4]\n')
    (tmp_path / "s.toml").write_text(SET)
    cube = tmp_path / "s.h5"
    assert run_cli("sweep", grid, "--gait-set", tmp_path / "s.toml", "-o", cube, "--quiet").exit_code == 0
    a = aj.best(cube, top=2)
    assert a.mass_note == "" and "no mass_kg" not in a.recommendation
    assert all(r["actuator_mass_day_kg"] > 0.48 for rows in a.designs.values() for r in rows)


def test_a_set_swept_without_regeneration_ranks_by_that_energy(day):
    ds = sweep_set(_spec(regen=False), day)
    assert "noregen" in ds.attrs["objective"]
    b = workflows.best_for_set(ds, "nat")
    e = np.where(ds["feasible_all"].values, ds["E_elec_noregen_weighted_J"].values, np.inf)
    assert b.day["E_elec_weighted_J"] == float(ds["E_elec_weighted_J"].values.reshape(-1)[np.argmin(e)])
    rows = set_designs(ds, day, aj.load_catalog(), model.ModelOptions(), 3)
    for v in rows.values():
        energies = [r["E_elec_noregen_weighted_J"] for r in v]
        assert energies == sorted(energies)
    # what it costs and the recommendation count in that energy too, not in the one with regeneration
    assert b.energy == "E_elec_noregen_weighted_J"
    assert b.day["E_elec_noregen_weighted_J"] == float(np.min(e))
    if b.extra_J_per_day is not None:
        assert b.extra_J_per_day == b.only["E_elec_noregen_weighted_J"] - b.day["E_elec_noregen_weighted_J"]
    from ankle_jax.workflows._best import set_recommendation

    text = set_recommendation(b, "pea")
    assert "for the day (without regeneration)" in text and f"{float(np.min(e)) / 3600:.4g} Wh per day" in text


def test_a_set_cube_without_regeneration_states_that_energy_everywhere(tmp_path, run_cli):
    """best and the report give the day's energy without regeneration (the cube's objective) and what
    one condition's design costs in it, rechecked in float64."""
    cube = _swept(tmp_path, run_cli, "regen = false\n")
    a = aj.best(cube)
    day, only = a.results["day"], a.results["only"]
    assert a.day_J(day) == day.E_elec_noregen_weighted_J != day.E_elec_weighted_J
    r = run_cli("best", cube)
    assert r.exit_code == 0, r.output
    assert f"{day.E_elec_noregen_weighted_J:.5g} J/day" in r.output
    assert "E nreg J" in r.output and "E_elec J" not in r.output  # each condition's table: the same energy
    for name, m in day.conditions.items():
        assert f"{m['E_elec_noregen_J']:9.4g}" in r.output
    if only.feasible:
        d = only.E_elec_noregen_weighted_J - day.E_elec_noregen_weighted_J
        assert f"only costs {d:+.4g} J/day" in r.output
    r = run_cli("report", cube, "-o", tmp_path / "rep")
    assert r.exit_code == 0, r.output
    page = (tmp_path / "rep" / "index.html").read_text()
    assert f"{day.E_elec_noregen_weighted_J:.5g} J/day = " in page and "Wh/day without regeneration" in page
    assert "electrical energy on the day, no regeneration" in page


def test_a_set_cube_without_regeneration_is_refined_for_that_energy(tmp_path, run_cli):
    """refine starts from the cells best without regeneration, lowers that energy (never raising it)
    and stores it as the refined designs' objective."""
    from ankle_jax.store import cube as cube_mod

    cube = _swept(tmp_path, run_cli, "regen = false\n")
    rows = aj.refine_cube(cube, top=1, iterations=10, options=aj.RefineOptions(rounds=2, steps=5))
    assert rows and all(r.energy == "E_elec_noregen_weighted_J" for r in rows)
    ds = aj.open_dataset(cube)
    e = np.where(ds["feasible_all"].values, ds["E_elec_noregen_weighted_J"].values, np.inf)
    for m, r in zip(ds["motor"].values.astype(str), rows):  # each motor's start: its stored best
        assert r.motor == m
        assert r.start_result.E_elec_noregen_weighted_J == pytest.approx(float(np.min(e[list(ds["motor"].values).index(m)])),
                                                                        rel=1e-5)
        assert r.result.E_elec_noregen_weighted_J <= r.start_result.E_elec_noregen_weighted_J * (1 + 1e-12)
        a, b = r.start_result.E_elec_noregen_weighted_J, r.result.E_elec_noregen_weighted_J
        assert r.improvement == pytest.approx((a - b) / a, rel=1e-12)
    arrays, attrs = cube_mod.read_group(cube, "refined")
    assert attrs["objective"] == "E_elec_noregen_weighted_J"
    assert sorted(arrays["objective"].tolist()) == sorted(r.result.E_elec_noregen_weighted_J for r in rows
                                                          if r.result.feasible)
    out = run_cli("refine", cube, "--top", "1", "--rounds", "2", "--steps", "5", "--no-store")
    assert out.exit_code == 0 and "without regeneration" in out.output and "E nreg J" in out.output, out.output


def test_where_nothing_is_feasible_all_day_each_motors_least_overloaded_designs(day, tmp_path, run_cli):
    """A 2 V supply: no design is feasible. Each motor's rows are its least overloaded distinct
    designs, ranked by the float64 largest constraint ratio over every condition, the first the
    oracle's least; ``best`` and the report say so."""
    options = model.ModelOptions(u_max=2.0)
    ds = sweep_set(_spec(model={"u_max": 2.0}), day)
    assert not ds["feasible_all"].values.any()
    got = set_designs(ds, day, aj.load_catalog(), options, 3)
    oracle = _oracle(ds, day, options=options)

    def largest(res):
        return max(m[k] for m in res.conditions.values() for k in aj.quantities.CONSTRAINTS)

    for motor, rows in got.items():
        assert 1 <= len(rows) <= 3
        ratios = [r["worst_ratio"] for r in rows]
        assert ratios == sorted(ratios) and ratios[0] > 1.0
        assert ratios[0] == pytest.approx(min(largest(res) for _, _, res in oracle[motor]), rel=1e-12)
        by_design = {tuple(d.values()): res for _, d, res in oracle[motor]}
        for r in rows:
            res = by_design[(r["n"], r["k_p"], r["theta_eq_deg"])]
            assert not r["feasible_all"] and r["worst_ratio"] == pytest.approx(largest(res), rel=1e-12)
            assert r["binding_condition"] == res.binding_condition
            assert r["E_elec_weighted_J"] == pytest.approx(res.E_elec_weighted_J, rel=1e-12)
    cube = _swept(tmp_path, run_cli, "[model]\nu_max = 2.0\n")
    r = run_cli("best", cube, "--top", "3")
    assert r.exit_code == 0, r.output
    assert "the 3 least overloaded distinct designs per motor" in r.output and "largest ratio" in r.output
    a = aj.best(cube, top=3)  # the Answer's closest: every motor's of them, least first
    ratios = [x["worst_ratio"] for x in a.closest]
    assert ratios == sorted(ratios) and len(a.closest) == sum(len(v) for v in a.designs.values())
    assert run_cli("report", cube, "-o", tmp_path / "rep", "--top", "3").exit_code == 0
    page = (tmp_path / "rep" / "index.html").read_text()
    assert "Least overloaded distinct designs, per motor" in page and "largest limit ratio" in page
    r = run_cli("refine", cube)  # nothing to start from, as on every kind: one line, nothing stored
    assert r.one_line_error("cube", "no stored design feasible in every condition to start from"), r.output
    assert "refined" not in h5py.File(cube, "r")


@pytest.mark.parametrize("by", ["actuator_mass_kg", "system_mass_kg"])
def test_by_the_days_mass_and_under_a_cap_the_lightest_are_the_float64_oracles(day, by, x64):
    """best --by the day's actuator mass (the motor's and the largest springs' over the conditions, each
    a drive evaluated in float64 by ``model.evaluate_drive``) or system mass (that and the battery for
    the day's energy), under a cap on the day's energy: each motor's first design is the brute force's
    lightest feasible all day, of equal masses the lowest energy; the answers add the lightest under the cap."""
    import jax

    cat = aj.load_catalog()
    ds = sweep_set(_spec(), day)
    oracle = _oracle(ds, day)
    cap = 1.15 * float(np.nanmin(np.where(ds["feasible_all"].values, ds["E_elec_weighted_J"].values, np.nan)))
    got = set_designs(ds, day, cat, model.ModelOptions(), 3, by=by, max_energy=cap)
    assert any(got.values())
    for motor, rows in got.items():
        _, gearing = cat.drives([(motor, None)])
        gearing = jax.tree_util.tree_map(lambda v: v[0], gearing)
        want = []
        for e, d, r in oracle[motor]:
            if not (r.feasible and e <= cap):
                continue
            design = model.Design.make(d["n"], k_p=d["k_p"], theta_eq_deg=d["theta_eq_deg"])
            kg = max(float(model.evaluate_drive(design, cat[motor], gearing, c.gait)[1].actuator_mass_kg)
                     for c in day.conditions)
            key = kg + gs_mod.battery_mass_kg(e) if by == "system_mass_kg" else kg
            want.append((key, e, d))
        want.sort(key=lambda t: (t[0], t[1]))
        if not want:
            assert rows == [], motor
            continue
        key, e, d = want[0]
        col = "system_mass_kg" if by == "system_mass_kg" else "actuator_mass_day_kg"
        assert rows[0][col] == pytest.approx(key, rel=1e-12), motor
        assert rows[0]["E_elec_weighted_J"] == pytest.approx(e, rel=1e-12), motor
        assert {k: rows[0][k] for k in ("n", "k_p", "theta_eq_deg")} == d, motor
        keys = [(r[col], r["E_elec_weighted_J"]) for r in rows]
        assert keys == sorted(keys) and all(r["feasible_all"] and r["E_elec_weighted_J"] <= cap for r in rows)
    b = workflows.best_for_set(ds, max_energy=cap)
    kg = ds["actuator_mass_day_kg"].values
    ok = ds["feasible_all"].values & (ds["E_elec_weighted_J"].values <= cap)
    assert b.lightest_under["actuator_mass_day_kg"] == pytest.approx(float(np.min(kg[ok])), rel=1e-7)
    assert b.lightest_under["E_elec_weighted_J"] <= cap
    with pytest.raises(aj.InputError, match="max_energy: no design feasible all day under"):
        workflows.best_for_set(ds, max_energy=cap / 10)

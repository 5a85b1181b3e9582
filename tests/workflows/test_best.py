"""Which design to build: distinct designs, limit and edge flags, and one recommendation."""

from __future__ import annotations

import json

import numpy as np
import pytest

import ankle_jax as aj
import drives_oracle
from ankle_jax import quantities

#: SEA+UPS whose stiffest finite k_s (2000 N·m/rad) is the best: the optimum lies beyond the grid.
SEA_UPS_AXES = {"n": {"logspace": [50, 800, 12]}, "k_s": {"logspace": [100, 2000, 4], "rigid": True},
                "k_p": {"linspace": [0, 1500, 7]}, "theta_eq_deg": [-5, 0, 5]}


def _index(path, rows):
    with aj.open_cube(path) as c:
        axes = [a for a in c.grid if a != "motor"]
        return np.asarray([[int(np.flatnonzero(c.grid[a] == r[a])[0]) for a in axes] for r in rows])


def test_best_rows_are_distinct_local_optima(pea_cube):
    res = aj.best(pea_cube, top=5)
    for motor, rows in res.motors.items():
        assert rows, motor
        idx = _index(pea_cube, rows)
        energies = [r[res.objective] for r in rows]
        assert energies == sorted(energies)
        for i in range(len(rows)):
            for j in range(i):  # no listed design is a grid neighbour (<= 1 step on every axis) of a better one
                assert np.any(np.abs(idx[i] - idx[j]) > 1), (motor, rows[i], rows[j])


def test_flags_limit_and_edge(make_cube):
    path = make_cube("sea_ups", SEA_UPS_AXES)
    res = aj.best(path, top=5)
    rows = [r for rows in res.motors.values() for r in rows]
    for r in rows:
        assert r["at_limit"] == [k for k in quantities.CONSTRAINTS if r[k] >= 0.995]
    best = res.motors["RE50"][0]
    assert best["k_s"] == 2000.0 and "k_s high" in best["at_edge"]  # the last finite k_s, before rigid
    assert any(r["at_limit"] for r in rows)
    text = res.recommendation
    assert "at the grid's high end of k_s" in text and "refine" in text


def test_recommendation_across_cubes_and_motors(pea_cube, make_cube):
    a, b = aj.best(pea_cube), aj.best(make_cube("sea_ups", SEA_UPS_AXES))
    text = aj.recommend([a, b])
    cands = [(res.topology, m, rows[0]["E_elec_J"]) for res in (a, b) for m, rows in res.motors.items()]
    low = min(cands, key=lambda x: x[2])
    small = min((x for x in cands if x[1] == "RE40"), key=lambda x: x[2])
    assert text.startswith(f"Lowest E_elec_J overall: {'SEA+UPS' if low[0] == 'sea_ups' else 'PEA'} with {low[1]}")
    assert f"{low[2]:.4g} J per stride" in text
    assert f"smallest motor with a feasible design, RE40, needs {small[2]:.4g} J" in text
    assert f"({100 * (small[2] - low[2]) / low[2]:+.1f} %)" in text


def test_best_cli_labels_every_column(pea_cube, run_cli):
    r = run_cli("best", pea_cube, "--top", "3")
    assert r.exit_code == 0, r.output
    header = next(ln for ln in r.lines if ln.strip().startswith("#"))
    for name in ("n", "k_s", "k_p", "theta_eq_deg", "E_elec_J", "E_mech_abs_J", "P_elec_peak_W",
                 *quantities.CONSTRAINTS):
        assert quantities.label(name) in header, name
    assert "rms=" not in r.output and "I=" not in r.output
    assert any(ln.startswith("Recommendation: Lowest E_elec_J overall") for ln in r.lines)
    assert any(ln.startswith("best: [1/1] ") and "done in" in ln for ln in r.lines)
    res = aj.best(pea_cube, top=3)
    # the actuator_mass_kg column of motors whose TOML gives no mass is the springs' alone, and says so
    assert res.mass_note and f"  actuator mass: {res.mass_note}" in r.lines
    for motor, rows in res.motors.items():
        note = f"({len(rows)} distinct of the {res.examined[motor]} best feasible cells"
        assert (note in r.output) == (len(rows) < 3), (motor, r.output)


def test_nothing_feasible_answers_with_the_least_overloaded(make_cube, run_cli, tmp_path):
    """A plain cube with no feasible design: best, its recommendation and the report show the least
    overloaded designs (smallest largest constraint ratio), as a gait set's best does."""
    from ankle_jax.store import cube

    path = make_cube("pea", model={"u_max": 2.0})  # 2 V: nothing meets the voltage limit
    res = aj.best(path, top=3)
    assert res.smallest_feasible_motor is None and len(res.closest) == 3
    worst = [r["worst_ratio"] for r in res.closest]
    assert worst == sorted(worst) and worst[0] > 1 and res.closest[0]["binding_constraint"] in quantities.CONSTRAINTS
    with cube.open(path) as c:  # the brute force over the stored float32 ratios
        stored = np.max(np.stack([c[k][...].ravel() for k in quantities.CONSTRAINTS]), axis=0)
    assert worst[0] == pytest.approx(float(np.nanmin(stored)), rel=1e-5)
    assert "least overloaded" in res.recommendation and res.closest[0]["motor"] in res.recommendation
    r = run_cli("best", path)
    assert r.exit_code == 0 and "least overloaded" in r.output, r.output
    r = run_cli("report", path, "-o", tmp_path / "rep")
    assert r.exit_code == 0, r.output
    page = (tmp_path / "rep" / "index.html").read_text()
    assert "None feasible: the least overloaded designs" in page and (tmp_path / "rep" / "power.png").exists()


@pytest.mark.parametrize("call, words", [
    (lambda p: aj.best(p, condition="level_fast"), "condition: does not apply to a plain cube"),
    (lambda p: aj.best(p, by="system_mass_kg"), "by: one of E_elec_J, actuator_mass_kg"),  # no day's battery
    (lambda p: aj.best(p, max_energy=-1.0), "max_energy: must be > 0 J per stride"),
    (lambda p: aj.best(p, max_energy=1.0), "max_energy: no feasible design under 1 J per stride"),
    (lambda p: aj.pareto(p, duplicates="some"), "duplicates: must be 'first' or 'all'"),
    (lambda p: aj.refine_cube(p, iterations=10, integer_n=True), "iterations: the pattern search moves n"),
    (lambda p: aj.refine_cube(p, max_energy=-1.0), "max_energy: must be > 0 J per stride"),
    (lambda p: aj.refine_cube(p, max_energy=1.0), "max_energy: "),  # no cell under 1 J to start from
])
def test_one_entry_per_answer_refuses_what_does_not_apply(pea_cube, call, words):
    """aj.best / aj.pareto / aj.refine_cube take every kind of file and name the option that does not apply
    (or the bad value)."""
    with pytest.raises(aj.InputError) as e:
        call(pea_cube)
    assert str(e.value).startswith(words), str(e.value)


def test_by_mass_and_under_a_cap_the_lightest_are_the_float64_oracles(pea_cube, run_cli):
    """best --by actuator_mass_kg lists each motor's lightest feasible designs (of equal masses the lowest
    energy), --max-energy only those at most that energy: the first of each is the brute force's over
    every stored cell evaluated as a drive in float64."""
    oracle = drives_oracle.plain_cells(pea_cube)
    low = aj.best(pea_cube, top=3)
    cap = 1.1 * min(rows[0]["E_elec_J"] for rows in low.motors.values())
    for max_energy in (None, cap):
        res = aj.best(pea_cube, top=3, by="actuator_mass_kg", max_energy=max_energy)
        assert res.by == "actuator_mass_kg" and res.max_energy_J == max_energy
        for motor, rows in res.motors.items():
            ok = sorted((kg, e, d) for _, kg, _, e, f, d in oracle[motor]
                        if f and (max_energy is None or e <= max_energy))
            if not ok:
                assert rows == [], motor
                continue
            kg, e, d = ok[0]
            assert rows[0]["actuator_mass_kg"] == pytest.approx(kg, rel=1e-12, abs=1e-15), motor
            assert rows[0]["E_elec_J"] == pytest.approx(e, rel=1e-12), motor
            assert (rows[0]["n"], rows[0]["k_p"], rows[0]["theta_eq_deg"]) == d, motor
            keys = [(r["actuator_mass_kg"], r["E_elec_J"]) for r in rows]
            assert keys == sorted(keys) and all(r["feasible"] for r in rows)
            assert max_energy is None or all(r["E_elec_J"] <= max_energy for r in rows)
    assert res.recommendation.startswith(f"Lightest feasible design under {cap:g} J per stride: ")
    assert "no mass_kg in the motor TOML" in res.recommendation  # the paper's motors: the springs' mass alone
    r = run_cli("best", pea_cube, "--by", "actuator_mass_kg", "--max-energy", str(cap))
    assert r.exit_code == 0 and f"ranked by actuator_mass_kg, E_elec_J ≤ {cap:g} J per stride" in r.output, r.output
    assert quantities.label("actuator_mass_kg") in r.output


def test_a_cap_one_cube_of_several_does_not_meet_is_said_for_that_cube(pea_cube, make_cube, run_cli, tmp_path):
    """best over several cubes under --max-energy: a cube with nothing under it says so and the others answer;
    a cap no cube meets is one line naming --max-energy."""
    other = make_cube("sea_ups", SEA_UPS_AXES)
    low = {p: min(rows[0]["E_elec_J"] for rows in aj.best(p, top=1).motors.values() if rows) for p in (pea_cube, other)}
    (hi, lo) = sorted(low, key=low.get, reverse=True)
    cap = (low[hi] + low[lo]) / 2
    out = tmp_path / "b.json"
    r = run_cli("best", pea_cube, other, "--max-energy", f"{cap:.6g}", "--json", out)
    assert r.exit_code == 0, r.output
    assert f"No feasible design under {cap:.6g} J per stride in {hi}" in r.output
    doc = json.loads(out.read_text())
    assert [c["path"] for c in doc["cubes"]] == [str(lo)] and doc["none_under_cap"][0]["path"] == str(hi)
    r = run_cli("best", pea_cube, other, "--max-energy", f"{low[lo] / 2:.6g}")
    assert r.one_line_error("--max-energy", "no feasible design under"), r.output

"""``evaluate --gait-set``: the JSON interface, one-condition identity, one-line errors."""

from __future__ import annotations

import json

import numpy as np
import pytest
from gaitsets import set_toml, NATURAL

PEA = ("--topology", "pea", "--n", "248", "--kp", "528", "--theta-eq", "-2")


def _set(tmp_path, body, name="set.toml"):
    p = tmp_path / name
    p.write_text(body)
    return p


DAYLIKE = set_toml(("level_natural", "bovi2011/level_natural", 1900), ("level_fast", "bovi2011/level_fast", 100),
                   ("step_descent", "bovi2011/step_descent", 60), samples=200)


def test_evaluate_gait_set_json(run_cli, tmp_path):
    out = tmp_path / "out.json"
    r = run_cli("evaluate", *PEA, "--gait-set", _set(tmp_path, DAYLIKE), "--json", out)
    assert r.exit_code == 0, r.output
    assert "<- binding" in r.output and "Wh" in r.output and "battery" in r.output
    doc = json.loads(out.read_text())
    assert list(doc["conditions"]) == ["level_natural", "level_fast", "step_descent"]
    assert doc["E_elec_weighted_J"] == pytest.approx(
        sum(doc["weights"][n] * m["E_elec_J"] for n, m in doc["conditions"].items()), rel=1e-14)
    assert doc["feasible"] is False and doc["conditions"]["level_natural"]["feasible"] is True
    assert doc["binding_condition"] == "step_descent" and doc["binding_constraint"] == "rms_torque_ratio"
    assert doc["E_elec_weighted_Wh"] == pytest.approx(doc["E_elec_weighted_J"] / 3600)
    assert doc["battery"]["mass_kg"] == pytest.approx(doc["E_elec_weighted_Wh"] / 240.0)


def test_one_condition_set_equals_plain_gait_bit_for_bit(run_cli, tmp_path):
    s = _set(tmp_path, '[[condition]]\nname = "fast"\ngait = "bovi2011/level_fast"\nweight = 1\nsamples = 1000\n')
    a, b = tmp_path / "a.json", tmp_path / "b.json"
    assert run_cli("evaluate", *PEA, "--gait", "bovi2011/level_fast", "--json", a).exit_code == 0
    assert run_cli("evaluate", *PEA, "--gait-set", s, "--json", b).exit_code == 0
    plain, in_set = json.loads(a.read_text()), json.loads(b.read_text())
    for k, v in in_set["conditions"]["fast"].items():
        assert plain[k] == v, k
    assert in_set["E_elec_weighted_J"] == plain["E_elec_J"] and in_set["feasible"] == plain["feasible"]


def test_evaluate_gait_set_takes_the_subjects_mass_for_every_condition(run_cli, tmp_path):
    """--mass with --gait-set is the set's default mass (as a sweep spec's [conditions] mass): a one-condition
    set evaluates as the plain gait at that mass; a set giving its own mass refuses another."""
    body = '[[condition]]\nname = "fast"\ngait = "bovi2011/level_fast"\nweight = 1\nsamples = 1000\n'
    s = _set(tmp_path, body)
    a, b, c = tmp_path / "a.json", tmp_path / "b.json", tmp_path / "c.json"
    assert run_cli("evaluate", *PEA, "--gait", "bovi2011/level_fast", "--mass", "60", "--json", a).exit_code == 0
    assert run_cli("evaluate", *PEA, "--gait-set", s, "--mass", "60", "--json", b).exit_code == 0
    assert run_cli("evaluate", *PEA, "--gait-set", s, "--json", c).exit_code == 0
    plain, in_set, default = (json.loads(p.read_text()) for p in (a, b, c))
    for k, v in in_set["conditions"]["fast"].items():
        assert plain[k] == v, k
    assert in_set["E_elec_weighted_J"] != default["E_elec_weighted_J"]
    r = run_cli("evaluate", *PEA, "--gait-set", _set(tmp_path, "mass = 80\n" + body, "own.toml"), "--mass", "60")
    assert r.one_line_error("--mass", "given twice")
    r = run_cli("evaluate", *PEA, "--gait-set", s, "--stride-time", "1.2")
    assert r.one_line_error("--gait-set", "--stride-time")


@pytest.mark.parametrize("body, words", [
    ('[[condition]]\nname = "a"\ngait = "nowhere"\nweight = 1\n', ["condition[0].gait", "neither"]),
    ('[[condition]]\nname = "a"\ngait = "winter1991"\nweight = -2\n', ["condition[0].weight", ">= 0"]),
    ('[[condition]]\nname = "a"\ngait = "winter1991"\nweight = 0\n', ["condition.weight", "every weight is 0"]),
    ('[[condition]]\nname = "a"\ngait = "winter1991"\nweight = 1\n' * 2, ["condition[1].name", "duplicate"]),
    ('[[condition]]\nname = "a"\ngait = "p.csv"\nweight = 1\n', ["condition[0].stride_time"]),
    ('[[condition]\n', ["--gait-set", "invalid TOML"]),
])
def test_bad_gait_sets_one_line_exit_2_nothing_written(run_cli, tmp_path, body, words):
    (tmp_path / "p.csv").write_text("percent_gait,ankle_angle_deg,ankle_moment_Nm_per_kg\n" + "\n".join(
        f"{p},{(p % 30) - 15},{1.2 if 20 < p < 60 else 0.1}" for p in range(0, 101, 4)) + "\n")
    out = tmp_path / "out.json"
    r = run_cli("evaluate", *PEA, "--gait-set", _set(tmp_path, body), "--json", out)
    assert r.one_line_error(*words), r.output
    assert not out.exists()


def test_gait_flags_conflict_with_a_gait_set(run_cli, tmp_path):
    r = run_cli("evaluate", *PEA, "--gait-set", "natural", "--stride-time", "1.2")
    assert r.one_line_error("--gait-set", "--stride-time")
    # --mass, --harmonics and --samples are the set's defaults, as a sweep spec's [conditions] gives them
    r = run_cli("evaluate", *PEA, "--gait-set", "natural", "--harmonics", "10", "--samples", "400")
    assert r.exit_code == 0, r.output
    r = run_cli("evaluate", *PEA, "--gait-set", "natural", "--samples", "300")  # the set gives 400: never overridden
    assert r.one_line_error("--samples", "given twice", "400"), r.output
    r = run_cli("evaluate", *PEA, "--gait-set", "natural", "--battery-wh-per-kg", "0")
    assert r.one_line_error("--battery-wh-per-kg")
    r = run_cli("evaluate", *PEA, "--gait-set", tmp_path / "missing.toml")
    assert r.one_line_error("--gait-set", "cannot read")


GRID = """topology = "pea"
[gait]
samples = 120
[axes]
n = {logspace = [100, 400, 8]}
k_p = {linspace = [0, 900, 6]}
theta_eq_deg = {linspace = [-6, 6, 3]}
"""
SET = set_toml(NATURAL, ("medium", "bovi2011/level_medium", 100), samples=120)


def test_sweep_and_best_on_a_gait_set(run_cli, tmp_path):
    from ankle_jax.store import dataset as store

    cfg, s, out, js = tmp_path / "g.toml", _set(tmp_path, SET), tmp_path / "set.h5", tmp_path / "b.json"
    cfg.write_text(GRID)
    r = run_cli("sweep", cfg, "--gait-set", s, "-o", out, "--quiet")
    assert r.exit_code == 0, r.output
    assert f"{out}: estimate " in r.output and "on 2 CPU cores" in r.output  # printed before the work
    ds = store.open_dataset(out)
    assert ds["E_elec_J"].dims[:2] == ("condition", "drive") and list(ds["condition"].values) == ["nat", "medium"]
    assert store.gait_set(out).names == ("nat", "medium")
    r = run_cli("best", out, "--json", js)
    assert r.exit_code == 0, r.output
    assert "best for the day" in r.output and "best for nat only" in r.output
    doc_rec = json.loads(js.read_text())["set_cubes"][0]["recommendation"]
    assert f"Recommendation: {doc_rec}" in r.output
    assert doc_rec.startswith("Lowest energy for the day: ") or doc_rec.startswith("No design is feasible")
    doc = json.loads(js.read_text())["set_cubes"][0]
    import ankle_jax as aj

    assert json.loads(json.dumps(aj.best(out).as_dict())) == doc  # the API's answer is the command's document
    assert doc["condition"] == "nat" and (doc["day"] is None or doc["day"]["feasible"] is True)
    pj = tmp_path / "p.json"
    r = run_cli("pareto", out, "--json", pj)  # day's energy against the worst condition's peak power
    assert r.exit_code == 0, r.output
    front = json.loads(pj.read_text())["designs"]
    e = np.where(ds["feasible_all"].values, ds["E_elec_weighted_J"].values, np.nan).reshape(-1)
    p = np.max(ds["P_elec_peak_W"].values, axis=0).reshape(-1)
    ok = np.flatnonzero(np.isfinite(e))
    brute = [i for i in ok if not np.any((e[ok] <= e[i]) & (p[ok] <= p[i]) & ((e[ok] < e[i]) | (p[ok] < p[i])))]
    assert len(front) == len({(e[i], p[i]) for i in brute})
    assert {round(d["E_elec_weighted_J"], 3) for d in front} == {round(float(e[i]), 3) for i in brute}
    from ankle_jax import workflows
    from ankle_jax.store import cube as cube_mod

    arrays, attrs = cube_mod.read_group(out, "pareto")  # stored in the set cube, as in a plain cube
    assert attrs["duplicates"] == "first" and len(arrays["flat_index"]) == len(front)
    assert sorted(arrays["flat_index"].tolist()) == sorted(d["flat_index"] for d in front)
    r = run_cli("pareto", out, "--duplicates", "all", "--no-store", "--json", pj)
    assert r.exit_code == 0, r.output
    assert sorted(d["flat_index"] for d in json.loads(pj.read_text())["designs"]) == sorted(int(i) for i in brute)
    assert cube_mod.read_group(out, "pareto")[1]["duplicates"] == "first"  # --no-store: the stored front stands
    # a copy of a front design's day (another feasible design given its values): kept only with "all"
    dup = ds.load().copy(deep=True)
    f0, f1 = front[0]["flat_index"], next(int(i) for i in ok if int(i) not in {d["flat_index"] for d in front})
    for name in ("E_elec_weighted_J", "P_elec_peak_W"):
        v = dup[name].values.reshape(dup[name].shape[:1] + (-1,) if name == "P_elec_peak_W" else (-1,))
        v[..., f1] = v[..., f0]
    first = workflows.set_pareto_front(dup, duplicates="first")
    every = workflows.set_pareto_front(dup, duplicates="all")
    assert len(first) == len(front) and len(every) == len(front) + 1
    assert {f0, f1} <= {d["flat_index"] for d in every} and {min(f0, f1)} <= {d["flat_index"] for d in first}
    rj = tmp_path / "r.json"
    r = run_cli("refine", out, "--top", "1", "--json", rj)  # constraints in every condition, exact
    assert r.exit_code == 0, r.output
    refined = json.loads(rj.read_text())["refined"]
    assert refined and all(x["feasible"] and all(c["feasible"] for c in x["conditions"].values()) for x in refined)
    assert all(x["E_elec_weighted_J"] <= x["start_E_elec_weighted_J"] for x in refined)
    grid = {a: ds[a].values if a in ds.dims else ds[f"grid_{a}"].values for a in ("ratio", "k_p", "theta_eq_deg")}
    for x in refined:  # within the cube's grid span, as a plain cube is refined
        n = {**x["start"], **x["design"]}["n"]
        assert grid["ratio"].min() * (1 - 1e-9) <= n <= grid["ratio"].max() * (1 + 1e-9)
        for a in ("k_p", "theta_eq_deg"):
            v = {**x["start"], **x["design"]}.get(a)
            assert v is None or grid[a].min() - 1e-9 <= v <= grid[a].max() + 1e-9, (a, v)
    arrays, attrs = cube_mod.read_group(out, "refined")  # the set cube keeps them, as a plain cube does
    assert attrs["objective"] == "E_elec_weighted_J" and len(arrays["motor"]) == len(refined)
    assert sorted(arrays["objective"].tolist()) == sorted(x["E_elec_weighted_J"] for x in refined)
    r = run_cli("best", out)
    assert r.exit_code == 0 and "refined (ankle-jax refine):" in r.output and "J/day" in r.output, r.output
    r = run_cli("refine", out, "--top", "1", "--rounds", "2", "--steps", "5", "--no-store")  # the optimizer's settings
    assert r.exit_code == 0 and "optimizer, then the exact pattern search" in r.output, r.output
    assert cube_mod.read_group(out, "refined")[1]["created"] == attrs["created"]  # --no-store: left as it was
    for flag in (["--weights", "E_elec_J=1"], ["--objective", "P_elec_peak_W"], ["--integer-n"]):
        r = run_cli("refine", out, *flag)  # what does not apply to a set cube is refused, not ignored
        assert r.one_line_error(flag[0], "does not apply to a gait-set cube"), r.output
    r = run_cli("best", out, "--by", "actuator_mass_kg")  # the designs listed by the day's mass
    assert r.exit_code == 0 and "per motor by the actuator's mass for the day (actuator_mass_kg)" in r.output, r.output
    r = run_cli("best", out, "--by", "voltage_ratio")  # not a mass or the energy
    assert r.one_line_error("--by", "one of E_elec_J, actuator_mass_kg, system_mass_kg"), r.output
    r = run_cli("pareto", out, "--objectives", "E_elec_weighted_J,actuator_mass_day_kg", "--no-store", "--json", pj)
    assert r.exit_code == 0, r.output  # the day's energy against its mass: what each kg buys in Wh per day
    import drives_oracle

    points = json.loads(pj.read_text())["designs"]
    if drives_oracle.check_kg_prices(points, "E_elec_weighted_J", "actuator_mass_day_kg"):
        assert "kg over the next lighter saves" in r.output and "Wh/day per kg" in r.output, r.output
    r = run_cli("report", out, "-o", tmp_path / "no" / "such" / "rep")  # only the last folder is created
    assert r.one_line_error("-o", "does not exist") and not (tmp_path / "no").exists(), r.output
    r = run_cli("report", out, "-o", tmp_path / "rep1", "--objectives", "E_elec_J,P_elec_peak_W")  # the day's front
    assert r.one_line_error("--objectives", "does not apply") and not (tmp_path / "rep1").exists(), r.output
    r = run_cli("report", out, "-o", tmp_path / "rep")
    assert r.exit_code == 0, r.output
    page = (tmp_path / "rep" / "index.html").read_text()
    assert "Best for the day" in page and "binding.png" in page and (tmp_path / "rep" / "conditions.png").exists()
    assert "Best distinct designs for the day, per motor" in page or "No stored design is feasible" in page
    # the one-condition design: its cost on the day where it is feasible all day, else that it is not
    assert ("only costs" in page) != ("only is not feasible in every condition (binding" in page)
    # the reports' one page: conditions with body mass, registry headers, figures with their PDF
    assert "Conditions of the day" in page and "body mass<br>[kg]" in page and 'href="binding.pdf"' in page
    assert "peak electrical power, worst condition<br>[W]" in page and "P_elec_peak_W_worst" not in page
    assert "electrical energy per stride<br>[J]" in page and "<th>E_elec_J</th>" not in page
    import ankle_jax as aj

    other = aj.report(out, tmp_path / "rep2", condition="medium")  # the API's condition: the day against it
    assert "Best for medium only" in other.html.read_text()
    with pytest.raises(aj.InputError, match="objectives: does not apply to a gait-set cube"):
        aj.report(out, tmp_path / "rep3", objectives="E_elec_J,P_elec_peak_W")
    assert not (tmp_path / "rep3").exists()
    # plot takes every kind: a set cube's front (feasible in every condition); a plain cube's figure refused
    r = run_cli("plot", "pareto", out, "-o", tmp_path / "front")
    assert r.exit_code == 0 and (tmp_path / "front.png").exists(), r.output
    r = run_cli("plot", "feasibility", out, "-o", tmp_path / "bad")
    assert r.one_line_error("cube", "gait-set cube", "plot binding") and not (tmp_path / "bad.png").exists()
    r = run_cli("plot", "binding", out, "--x", "n", "--y", "k_p", "--fix", "motor=RE50", "-o", tmp_path / "bind")
    assert r.exit_code == 0 and (tmp_path / "bind.png").exists(), r.output
    r = run_cli("plot", "binding", out, "--x", "k_s", "-o", tmp_path / "bad")
    assert r.one_line_error("--x", "k_s") and not (tmp_path / "bad.png").exists()
    r = run_cli("plot", "binding", out, "--x", "n", "--y", "n", "-o", tmp_path / "bad")
    assert r.one_line_error("--y", "must differ") and not (tmp_path / "bad.png").exists()
    r = run_cli("plot", "binding", out, "--fix", "motor=NOPE", "-o", tmp_path / "bad")
    assert r.one_line_error("--fix", "'NOPE' is not in the cube", "RE40") and not (tmp_path / "bad.png").exists()
    r = run_cli("plot", "binding", out, "--fix", "theta_eq_deg=soft", "-o", tmp_path / "bad")
    assert r.one_line_error("--fix", "theta_eq_deg='soft' is not a number") and not (tmp_path / "bad.png").exists()
    r = run_cli("plot", "conditions", *PEA, "--gait-set", s, "-o", tmp_path / "cond")
    assert r.exit_code == 0 and (tmp_path / "cond.png").exists(), r.output
    before = out.read_bytes()
    r = run_cli("sweep", cfg, "--gait-set", s, "-o", out, "--quiet")  # the same sweep again: already complete
    assert r.exit_code == 0 and "computed 0 of" in r.output, r.output
    other = tmp_path / "other.toml"
    other.write_text(GRID.replace("[0, 900, 6]", "[0, 900, 7]"))
    r = run_cli("sweep", other, "--gait-set", s, "-o", out, "--quiet")  # another sweep: refused, file kept
    assert r.one_line_error("-o", "--overwrite") and out.read_bytes() == before
    r = run_cli("sweep", "--gait-set", s)
    assert r.one_line_error("--gait-set", "CONFIG")

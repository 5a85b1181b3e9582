"""Plain and set specs keeping each (motor, n)'s (energy, actuator mass) front: the paper's motors as
ideal-gearbox drives on the drive engine, written by the one writer as a drive file. Every stored
front is the non-dominated filter of the full grid evaluated in float64 by ``model.evaluate``
(the oracle: not the engine); best, pareto and report read the file; what does not apply is one line."""

import dataclasses
import json

import jax
import numpy as np
import pytest

import ankle_jax as aj
from ankle_jax import workflows
from ankle_jax.physics import model, springs
from ankle_jax.store import dataset as store
from drives_oracle import front

AXES = """[axes]
n = {logspace = [80, 400, 10]}
k_s = [250, 500, "rigid"]
k_p = [0, 150, 300]
theta_eq_deg = [-5, 5]
"""
KEEP = '[reduce]\nkeep = ["front", "E_elec_J", "actuator_mass_kg"]\n'
PLAIN = 'topology = "sea_ups"\nmotors = ["RE50", "RE50kg"]\nmotors_files = ["mine.toml"]\n' \
        '[conditions]\nsamples = 100\nmass = 60\n' + AXES + KEEP
SET = 'topology = "sea_ups"\n[conditions]\ngait_set = "day.toml"\nmass = 60\n' + AXES + KEEP
DAY = ('samples = 100\n[[condition]]\nname = "nat"\ngait = "bovi2011/level_natural"\nweight = 1000\n'
       '[[condition]]\nname = "slow"\ngait = "bovi2011/level_slow"\nweight = 500\n')
MOTOR_MASS = 0.3  # RE50kg: RE50 with a motor + gearbox mass


@pytest.fixture(scope="module")
def files(tmp_path_factory, run_cli):
    d = tmp_path_factory.mktemp("paper_front")
    ref = dict(aj.load_catalog().entries[aj.load_catalog().names.index("RE50")])
    (d / "mine.toml").write_text("[RE50kg]\n" + "".join(
        f"{k} = {json.dumps(v)}\n" for k, v in {**ref, "mass_kg": MOTOR_MASS}.items()))
    (d / "day.toml").write_text(DAY)
    (d / "plain.toml").write_text(PLAIN)
    (d / "set.toml").write_text(SET)
    out = {}
    for kind in ("plain", "set"):
        out[kind] = d / f"{kind}.h5"
        r = run_cli("sweep", d / f"{kind}.toml", "-o", out[kind], "--quiet")
        assert r.exit_code == 0, r.output
        assert "front of each motor and n kept" in r.output
    return d, out


_EVAL = jax.jit(jax.vmap(model.evaluate, in_axes=(0, None, None, None)), static_argnums=3)


@jax.jit
def _spring_mass(design, motor, gait):
    traj = jax.vmap(model.simulate, in_axes=(0, None, None))(design, motor, gait)
    return jax.vmap(springs.spring_mass)(traj.load_torque, traj.torque, design.compliance, design.k_p)


def _oracle(spec, motor, n, configs, motor_mass):
    """(feasible, energy, mass) of every configuration at (motor, n), float64 ``model.evaluate``: over a
    set feasible in every condition, Σ w·E_elec, the largest spring mass over the conditions."""
    conds = ([(c.gait, c.weight) for c in spec.conditions.load_set().conditions] if spec.kind == "set"
             else [(spec.conditions.load_gait(), 1.0)])
    with aj.float64():
        design = model.Design.make(np.full(len(configs["k_s"]), n), **configs)
        runs = [(_EVAL(design, motor, g, spec.options), np.asarray(_spring_mass(design, motor, g)), w) for g, w in conds]
    ok = np.all([np.asarray(m.feasible) for m, _, _ in runs], axis=0)
    e = sum(w * np.asarray(m.E_elec_J) for m, _, w in runs)
    return ok, e, motor_mass + np.max([ms for _, ms, _ in runs], axis=0)


@pytest.mark.parametrize("kind", ["plain", "set"])
def test_each_motor_and_n_keeps_the_exact_front_of_the_full_grid(files, kind):
    d, out = files
    spec = aj.SweepSpec.load(d / f"{kind}.toml")
    ds = aj.open_dataset(out[kind])
    many = kind == "set"
    assert ds["E_elec_J"].dims == (("condition",) if many else ()) + ("drive", "ratio", "front")
    np.testing.assert_array_equal(ds.ratio.values, spec.grid.axes["n"])  # the ratio axis is n itself
    assert list(ds.gearbox.values) == ["", ""] and list(ds.drive.values) == list(spec.grid.motors)
    configs = {k: ds[f"spring_{k}"].values for k in ("k_s", "k_p", "theta_eq_deg")}
    assert sorted(zip(*configs.values())) == sorted(
        (a, b, c) for a in spec.grid.axes["k_s"] for b in spec.grid.axes["k_p"] for c in spec.grid.axes["theta_eq_deg"])
    cat = aj.load_catalog(*spec.grid.motors_files)
    energy = ds["E_elec_weighted_J" if many else "E_elec_J"].values
    mass = ds["actuator_mass_day_kg" if many else "actuator_mass_kg"].values
    fc = ds.front_config.values
    multi = 0
    for i, name in enumerate(ds.drive.values):
        for s, n in enumerate(ds.ratio.values):
            ok, e, ms = _oracle(spec, cat[str(name)], float(n), configs, MOTOR_MASS if name == "RE50kg" else 0.0)
            want = front(ok, e, ms)
            on = fc[i, s] >= 0
            assert {int(c) for c in fc[i, s, on]} == want, (name, n)
            np.testing.assert_allclose(energy[i, s, on], e[fc[i, s, on]], rtol=1e-12)
            np.testing.assert_allclose(mass[i, s, on], ms[fc[i, s, on]], rtol=1e-12)
            multi += len(want) > 1
    assert multi >= 5 and not ds.front_truncated.values.any()
    assert store.options(store.meta(out[kind])) == spec.options  # driver_current = inf, stored as "inf"
    if kind == "plain":  # a constant motor mass moves no front point
        np.testing.assert_array_equal(fc[0], fc[1])
        assert "RE50:" in store.meta(out[kind])["actuator_mass"] and "RE50kg" not in store.meta(out[kind])[
            "actuator_mass"]
    else:
        assert "springs' alone" in ds["actuator_mass_day_kg"].attrs["comment"]


@pytest.mark.parametrize("kind", ["plain", "set"])
def test_best_and_pareto_read_a_paper_drive_file(files, run_cli, kind):
    _, out = files
    r = run_cli("best", out[kind], "--top", "2")
    assert r.exit_code == 0, r.output
    assert "lowest-energy drive: RE" in r.output and "stage" not in r.output.split("lowest-energy")[1].split("\n")[0]
    assert " 2 motors × 10 gear ratios n, " in r.output and "stage ratio" not in r.output
    res = aj.best(out[kind])
    assert res.axes == ("motors", "gear ratios n")
    massless = "RE50: no mass_kg" if kind == "plain" else "RE40, RE50: no mass_kg"  # RE50kg has a mass
    assert res.mass_note.startswith(massless) and massless in res.recommendation
    low, light = res.answers["lowest_energy"], res.answers["lightest"]
    # a motor without a mass weighs 0 here: no price per kg between two motors
    assert ("per kg" in res.recommendation) == (low["drive"] == light["drive"] and low != light)
    other = dataclasses.replace(res, answers={**res.answers, "lightest": {**light, "drive": "another motor"}})
    assert "per kg" not in other.recommendation and massless in other.recommendation
    assert "per kg" in dataclasses.replace(other, mass_note="").recommendation
    r = run_cli("pareto", out[kind])
    assert r.exit_code == 0, r.output
    assert "Pareto-optimal" in r.output


def test_report_reads_a_paper_drive_file(files, run_cli):
    d, out = files
    r = run_cli("report", out["set"], "-o", d / "report")
    assert r.exit_code == 0, r.output
    page = (d / "report" / "index.html").read_text()
    assert "gear ratio n" in page and "ideal gearbox" in page


@pytest.mark.parametrize("change, words", [
    ('[reduce]\naxes = ["k_p", "theta_eq_deg"]\nkeep = ["front", "E_elec_J", "actuator_mass_kg"]\n',
     ["reduce.axes", "every spring axis", "'k_s', 'k_p', 'theta_eq_deg'"]),
    ('[reduce]\nkeep = ["front", "E_elec_J", "P_elec_peak_W"]\n', ["reduce.keep", "actuator_mass_kg"]),
    (KEEP + "[objective]\nmetric = \"E_elec_noregen_J\"\n", ["objective.metric", "with regeneration"]),
    (KEEP + "[run]\nchunk_cells = 100\n", ["run", "does not apply"]),
])
def test_what_a_front_over_paper_drives_cannot_do_is_one_line(files, run_cli, change, words):
    d, _ = files
    spec = d / "bad.toml"
    spec.write_text(PLAIN.replace(KEEP, change))
    r = run_cli("sweep", spec, "-o", d / "bad.h5", "--quiet")
    assert r.one_line_error(*words), r.output
    assert not (d / "bad.h5").exists()


def test_flags_of_a_plain_grid_are_refused_with_a_front(files, run_cli, tmp_path):
    d, _ = files
    r = run_cli("sweep", d / "plain.toml", "-o", tmp_path / "x.h5", "--shards", tmp_path / "s", "--quiet")
    assert r.one_line_error("--shards", "front"), r.output
    with pytest.raises(aj.InputError) as e:
        aj.sweep(d / "plain.toml", tmp_path / "x.h5", max_chunks=1)
    assert e.value.field == "max_chunks"
    assert not list(tmp_path.iterdir())


def test_explore_labels_paper_drives_and_its_commands_evaluate_them(files, run_cli):
    """The table names each paper motor as its own drive; each design's command is `evaluate` of that
    motor at n (its motor TOML by name), which gives the stored energy."""
    import shlex

    d, out = files
    t = workflows.exploration_table(out["plain"])
    assert set(t.columns["drive"]) <= {"RE50", "RE50kg"} and set(t.columns["gearbox"]) == {""}
    assert set(t.columns["drive_family"]) == {"paper motor + ideal gearbox"} and "paper motors" in t.title
    i = int(np.flatnonzero(t.columns["drive"] == "RE50kg")[0])
    words = shlex.split(t.commands[i])
    assert "--n" in words and "--stage-ratio" not in words and "--catalog" not in words
    assert words[words.index("--motors-file") + 1] == "mine.toml"
    words[words.index("--motors-file") + 1] = str(d / "mine.toml")  # the file's name, as for a set cube
    r = run_cli(*words[1:], "--json", d / "one.json")
    assert r.exit_code == 0, r.output
    got = json.loads((d / "one.json").read_text())
    assert got["E_elec_J"] == pytest.approx(float(t.columns["E_elec_J"][i]), rel=1e-9)
    # a motor with a mass is evaluated as the drive it is in the file: its actuator mass is the stored one
    assert got["actuator_mass_kg"] == pytest.approx(float(t.columns["actuator_mass_kg"][i]), rel=1e-9)


def test_a_winding_limit_the_grid_engine_does_not_model_is_refused_and_evaluate_honours_it(tmp_path, run_cli):
    """A motor whose TOML gives a thermal resistance, with thermal_limit: a grid sweep's argmin (eqs. 8-11
    alone) refuses it in one line and writes nothing; a front (each motor as a drive) honours it, and so does
    evaluate, which reports the winding temperature and judges by it."""
    ref = dict(aj.load_catalog().entries[aj.load_catalog().names.index("RE50")])
    (tmp_path / "hot.toml").write_text("[RE50hot]\n" + "".join(
        f"{k} = {json.dumps(v)}\n" for k, v in {**ref, "thermal_resistance_K_per_W": 6.0}.items()))
    spec = PLAIN.replace('["RE50", "RE50kg"]', '["RE50hot"]').replace("mine.toml", "hot.toml").replace(KEEP, "")
    spec += "[model]\nthermal_limit = true\nmax_winding_C = 60\n"
    (tmp_path / "argmin.toml").write_text(spec)
    r = run_cli("sweep", tmp_path / "argmin.toml", "-o", tmp_path / "a.h5")
    assert r.one_line_error("model.thermal_limit", "RE50hot gives a winding thermal resistance"), r.output
    assert not (tmp_path / "a.h5").exists()
    (tmp_path / "front.toml").write_text(spec + KEEP)
    assert run_cli("sweep", tmp_path / "front.toml", "-o", tmp_path / "f.h5", "--quiet").exit_code == 0
    design = ["--topology", "sea_ups", "--n", "150", "--ks", "500", "--kp", "150", "--theta-eq", "0"]
    hot = ["--motors-file", tmp_path / "hot.toml", "--motor", "RE50hot"]
    docs = {}
    for name, extra in (("plain", ["--motor", "RE50"]), ("off", hot), ("on", [*hot, "--thermal-limit",
                                                                            "--max-winding", "40"])):
        r = run_cli("evaluate", *design, *extra, "--json", tmp_path / f"{name}.json")
        assert r.exit_code == 0, r.output
        docs[name] = json.loads((tmp_path / f"{name}.json").read_text())
    assert docs["off"]["E_elec_J"] == docs["plain"]["E_elec_J"] and "winding_temperature_C" not in docs["plain"]
    assert docs["off"]["feasible"] == docs["plain"]["feasible"]  # the limit is off: eqs. (8)-(11) alone
    heat = docs["on"]["winding_temperature_ratio"]
    assert docs["on"]["winding_temperature_C"] > 25.0 and docs["on"]["feasible"] == (docs["plain"]["feasible"]
                                                                                    and heat <= 1.0)


def test_refine_a_paper_drive_file_keeps_each_motor_and_improves_in_float64(files, run_cli):
    """Each motor fixed, n and the springs polished from its best stored design; the refined design
    rechecked here by model.evaluate (the oracle, not the refinement's own evaluation)."""
    d, out = files
    js = d / "refined.json"
    r = run_cli("refine", out["plain"], "--top", "2", "--json", js)
    assert r.exit_code == 0, r.output
    rows = json.loads(js.read_text())["refined"]
    assert len(rows) == 2 and {row["refined"]["motor"] for row in rows} == {"RE50", "RE50kg"}
    cat, gait = store.drive_catalog(out["plain"]), store.gait(out["plain"])
    opts = store.options(store.meta(out["plain"]))
    for row in rows:
        x = row["refined"]
        assert row["value"] <= row["start_value"]
        motor, _ = cat.drive(x["motor"], None)
        with aj.float64():
            met = model.evaluate(model.Design.make(x["n"], k_s=x["k_s"], k_p=x["k_p"], theta_eq_deg=x["theta_eq_deg"]),
                                 motor, gait, opts)
        assert bool(met.feasible) and float(met.E_elec_J) == pytest.approx(row["value"], rel=1e-9)


@pytest.mark.parametrize("kind", ["plain", "set"])
def test_a_winding_over_its_limit_is_flagged_with_the_thermal_limit_off(tmp_path, run_cli, kind):
    """A motor whose TOML gives a thermal resistance, swept with thermal_limit off: best's rows carry its steady
    winding temperature, the drive oracle's (model.evaluate_drive of the motor as a drive; over a day the hottest
    condition's), and flag it where it passes its limit, as a drive file's rows do."""
    ref = dict(aj.load_catalog().entries[aj.load_catalog().names.index("RE50")])
    (tmp_path / "hot.toml").write_text("[RE50hot]\n" + "".join(
        f"{k} = {json.dumps(v)}\n" for k, v in {**ref, "thermal_resistance_K_per_W": 6.0}.items()))
    (tmp_path / "day.toml").write_text(DAY)
    spec = (PLAIN if kind == "plain" else SET.replace('topology = "sea_ups"\n', 'topology = "sea_ups"\nmotors = '
                                                      '["RE50hot"]\nmotors_files = ["hot.toml"]\n'))
    spec = spec.replace('["RE50", "RE50kg"]', '["RE50hot"]').replace("mine.toml", "hot.toml").replace(KEEP, "")
    (tmp_path / "s.toml").write_text(spec + "[model]\nmax_winding_C = 45\n")
    path = tmp_path / "s.h5"
    assert run_cli("sweep", tmp_path / "s.toml", "-o", path, "--quiet").exit_code == 0
    res = aj.best(path, top=3)
    rows = [r for rs in (res.motors if kind == "plain" else res.designs).values() for r in rs]
    cat = aj.load_catalog(str(tmp_path / "hot.toml"))
    m, g = (jax.tree_util.tree_map(lambda x: x[0], t) for t in cat.drives([("RE50hot", None)]))
    opts = model.ModelOptions(max_winding_C=45.0)
    if kind == "plain":
        from ankle_jax.store import cube as cube_mod

        with cube_mod.open(path) as c:
            gaits = [c.gait()]
    else:
        gaits = [c.gait for c in res.gait_set.conditions]
    assert rows
    for r in rows:
        design = model.Design.make(r["n"], k_s=r["k_s"], k_p=r["k_p"], theta_eq_deg=r["theta_eq_deg"])
        hot = max(float(model.evaluate_drive(design, m, g, gt, opts)[1].winding_temperature_C) for gt in gaits)
        assert r["winding_temperature_C"] == pytest.approx(hot, rel=1e-9)
        over = r["winding_temperature_ratio"] > 1.0
        assert over == any("WINDING OVER ITS LIMIT" in w for w in workflows.limit_edge_words(r))
    assert any(r["winding_temperature_ratio"] > 1.0 for r in rows)  # the premise: 45 °C is passed
    r = run_cli("best", path)
    assert r.exit_code == 0 and "WINDING OVER ITS LIMIT (thermal_limit off: not a constraint)" in r.output, r.output

"""``ankle-jax sweep`` reads every spelling through one SweepSpec: the subject's mass is given once."""

from __future__ import annotations

import numpy as np
import pytest

SET = """
[[condition]]
name = "nat"
gait = "winter1991"
weight = 100
samples = 80
"""
GRID = """
topology = "sea"
motors = ["RE40"]
[gait]
mass = 80
[axes]
n = {logspace = [100, 300, 3]}
k_s = [400, "inf"]
"""


@pytest.fixture
def files(tmp_path):
    (tmp_path / "s.toml").write_text(SET)
    (tmp_path / "g.toml").write_text(GRID)
    return tmp_path


def test_the_specs_mass_reaches_every_condition_of_the_set(run_cli, files):
    from ankle_jax.store import dataset as store

    out = files / "set.h5"
    r = run_cli("sweep", files / "g.toml", "--gait-set", files / "s.toml", "-o", out, "--quiet")
    assert r.exit_code == 0, r.output
    assert [c.gait.mass for c in store.gait_set(out).conditions] == [80.0]


def test_the_mass_on_the_command_line_reaches_the_set_too(run_cli, files):
    from ankle_jax.store import dataset as store

    (files / "g2.toml").write_text(GRID.replace("mass = 80", ""))
    out = files / "set.h5"
    r = run_cli("sweep", files / "g2.toml", "--gait-set", files / "s.toml", "--mass", 62, "-o", out, "--quiet")
    assert r.exit_code == 0, r.output
    assert [c.gait.mass for c in store.gait_set(out).conditions] == [62.0]


@pytest.mark.parametrize("args, words", [
    (["--mass", 75], ["--mass", "given twice", "80"]),
    (["--gait-set", "day"], ["samples", "given twice"]),  # the spec's samples differ from the day's 400
])
def test_a_value_given_twice_is_refused_and_nothing_is_written(run_cli, files, args, words):
    (files / "g3.toml").write_text(GRID + "\n" if "--mass" in args else GRID.replace("[gait]", "[gait]\nsamples = 200"))
    out = files / "x.h5"
    r = run_cli("sweep", files / "g3.toml", *args, "-o", out, "--quiet")
    assert r.one_line_error(*words), r.output
    assert not out.exists()


def test_sweep_runs_a_catalog_spec_as_drives_does_and_refuses_what_does_not_apply(run_cli, files):
    from catalogs import COMPAT3, GEARS3, MOTORS3, folder

    (files / "cat").mkdir()
    cat = folder(files / "cat", MOTORS3, GEARS3, COMPAT3)
    drives = files / "d.toml"
    drives.write_text(f'catalog = "{cat}"\nmotor_filter = "mass_kg <= 1"\n[axes]\nstage_ratio = [1, 2.5, 6]\n'
                      'k_s = [400, "inf"]\n[gait]\nsamples = 100\n[model]\ndriver_current = 40.0\nu_max = 60.0\n')
    a, b = files / "a.h5", files / "b.h5"
    assert run_cli("sweep", drives, "-o", a, "--quiet").exit_code == 0
    assert run_cli("drives", drives, "-o", b, "--quiet").exit_code == 0
    from ankle_jax.store import dataset as store

    assert np.array_equal(store.open_dataset(a)["E_elec_J"].values, store.open_dataset(b)["E_elec_J"].values,
                          equal_nan=True)
    r = run_cli("sweep", drives, "--shards", files / "sh", "-o", files / "c.h5")
    assert r.one_line_error("--shards", "catalog drives") and not (files / "c.h5").exists()
    r = run_cli("sweep", "--mass", 80, "-o", files / "dir")
    assert r.one_line_error("--mass", "CONFIG")


def test_a_sweep_over_a_subjects_strides_is_a_set_of_one_condition_per_stride(run_cli, tmp_path):
    """[conditions] strides: every accepted stride a condition of weight N/S, N the strides per day (by
    default the shipped day's 2,970: the weighted energy is J per day, as every set's), feasible only where
    the worst stride is."""
    import numpy as np

    import json
    import shlex

    from ankle_jax import space
    from ankle_jax._data import data_path
    from ankle_jax.physics import gaitset
    from ankle_jax.workflows import exploration_table
    from ankle_jax.store import dataset as store

    real = data_path("opensim_subject01_walk")
    r = run_cli("gait", "import", "--ik", real / "subject01_walk_IK.mot", "--id", real / "subject01_walk_ID.sto",
                "--grf", real / "subject01_walk_grf.mot", "--side", "both", "--mass", "72.6", "-o", tmp_path / "s.csv")
    assert r.exit_code == 0, r.output
    strides = tmp_path / "s_strides.csv"
    assert strides.exists(), r.output
    cfg = tmp_path / "g.toml"
    cfg.write_text(GRID.replace("[gait]\nmass = 80", f'[conditions]\nstrides = "{strides.name}"\nsamples = 120'))
    spec = space.SweepSpec.load(cfg)
    assert spec.kind == "set"
    gs = spec.conditions.load_set()
    assert gs.names == ("stride_1", "stride_2") and np.allclose(gs.weights, 2970 / 2) and gs.gaits[0].mass == 72.6
    assert gaitset.load("day").weights.sum() == gaitset.load("natural").weights.sum() == gaitset.STRIDES_PER_DAY
    out = tmp_path / "st.h5"
    r = run_cli("sweep", cfg, "-o", out, "--quiet")
    assert r.exit_code == 0, r.output
    ds = store.open_dataset(out)
    np.testing.assert_allclose(ds["E_elec_weighted_J"].values, 2970 * ds["E_elec_J"].values.mean(axis=0), rtol=1e-6)
    per_day = tmp_path / "pd.toml"
    per_day.write_text(cfg.read_text().replace("samples = 120", "samples = 120\nstrides_per_day = 1000"))
    assert np.allclose(space.SweepSpec.load(per_day).conditions.load_set().weights, 500.0)
    for value, field in (("0", "conditions.strides_per_day"), ('"many"', "conditions.strides_per_day"),
                         ("2e6", "conditions.strides_per_day")):
        per_day.write_text(cfg.read_text().replace("samples = 120", f"samples = 120\nstrides_per_day = {value}"))
        r = run_cli("sweep", per_day, "-o", tmp_path / "pd.h5", "--quiet")
        assert r.one_line_error(field, "strides per day") and not (tmp_path / "pd.h5").exists(), r.output
    per_day.write_text(GRID.replace("[gait]\nmass = 80", "[conditions]\nmass = 80\nstrides_per_day = 1000"))
    r = run_cli("sweep", per_day, "-o", tmp_path / "pd.h5", "--quiet")
    assert r.one_line_error("conditions.strides_per_day", "only with conditions.strides"), r.output
    assert (ds["feasible_all"].values == ds["feasible"].values.all(axis=0)).all()
    # a strides file is a gait set everywhere: explore's evaluate command reloads this day, at the spec's samples
    t = exploration_table(out)
    r = t.recommended
    words = shlex.split(t.commands[r])
    assert words[words.index("--gait-set") + 1] == str(strides) and words[words.index("--samples") + 1] == "120"
    assert "the strides this file was swept over" not in t.summary  # the commands give its strides
    res = run_cli(*words[1:], "--json", tmp_path / "e.json")
    assert res.exit_code == 0, res.output
    e = json.loads((tmp_path / "e.json").read_text())
    assert e["E_elec_weighted_J"] == pytest.approx(float(t.columns["E_elec_weighted_J"][r]), rel=1e-5)
    # another day of the same strides: the commands give it (--strides-per-day), so they re-evaluate it exactly
    per_day.write_text(cfg.read_text().replace("samples = 120", "samples = 120\nstrides_per_day = 1000"))
    r = run_cli("sweep", per_day, "-o", tmp_path / "pd.h5", "--quiet")
    assert r.exit_code == 0, r.output
    t = exploration_table(tmp_path / "pd.h5")
    r = t.recommended
    words = shlex.split(t.commands[r])
    assert words[words.index("--strides-per-day") + 1] == "1000.0"
    assert "the strides this file was swept over" not in t.summary
    res = run_cli(*words[1:], "--json", tmp_path / "e.json")
    assert res.exit_code == 0, res.output
    day = json.loads((tmp_path / "e.json").read_text())["E_elec_weighted_J"]
    assert day == pytest.approx(float(t.columns["E_elec_weighted_J"][r]), rel=1e-5)
    assert day == pytest.approx(e["E_elec_weighted_J"] * 1000 / 2970, rel=1e-5)  # the same design, a shorter day
    design = ("evaluate", "--topology", "sea", "--n", "200", "--ks", "400")
    for args, words_ in ((("--strides-per-day", "1000"), ["--strides-per-day", "only with --gait-set of a strides"]),
                         (("--gait-set", "day", "--strides-per-day", "1000"), ["--strides-per-day", "strides file"]),
                         (("--gait-set", strides, "--strides-per-day", "0"), ["--strides-per-day", "strides per day"])):
        r = run_cli(*design, *args)
        assert r.one_line_error(*words_), (args, r.output)
    r = run_cli(*design, "--gait-set", strides, "--mass", "80")
    assert r.one_line_error("--mass", "given twice", "72.6"), r.output
    bad = tmp_path / "b.toml"
    bad.write_text(GRID.replace("[gait]\nmass = 80", f'[conditions]\nstrides = "{strides.name}"\nmass = 80'))
    r = run_cli("sweep", bad, "-o", tmp_path / "b.h5", "--quiet")
    assert r.one_line_error("conditions.mass", "given twice", "72.6") and not (tmp_path / "b.h5").exists()
    bad.write_text(GRID.replace("[gait]\nmass = 80", f'[conditions]\nstrides = "{strides.name}"\nfeasible_at = "p95"'))
    r = run_cli("sweep", bad, "-o", tmp_path / "b.h5", "--quiet")
    assert r.one_line_error("conditions.feasible_at", "worst") and not (tmp_path / "b.h5").exists()

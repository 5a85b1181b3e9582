"""Catalog drives over a day, reduced over the springs to each (drive, stage ratio)'s (energy, mass)
front, into one drive file: its layout, and the day's answers against a float64 brute force."""

import json

import numpy as np
import pytest
import xarray as xr

from ankle_jax import space
from ankle_jax.physics import gaitset, mgdb
from ankle_jax.store import dataset as store

from catalogs import AXES3, COMPAT3, GEARS3, MOTORS3, folder
from drives_oracle import day, front

SET = """
[[condition]]
name = "natural"
gait = "winter1991"
weight = 1000
samples = 100
[[condition]]
name = "slow"
gait = "bovi2011/level_slow"
weight = 150
samples = 100
"""
SPEC = """motor_filter = "mass_kg <= 1"
[conditions]
gait_set = "day.toml"
mass = 80
[reduce]
keep = ["front", "E_elec_J", "actuator_mass_kg"]
""" + AXES3


@pytest.fixture(scope="module")
def day_file(tmp_path_factory, run_cli):
    tmp = tmp_path_factory.mktemp("drivesday")
    (tmp / "cat").mkdir()
    cat_dir = folder(tmp / "cat", MOTORS3, GEARS3, COMPAT3)
    (tmp / "day.toml").write_text(SET)
    spec = tmp / "spec.toml"
    spec.write_text(f'catalog = "{cat_dir}"\n' + SPEC)
    out = tmp / "day.h5"
    r = run_cli("drives", spec, "-o", out, "--quiet")
    assert r.exit_code == 0, r.output
    assert "x 2 conditions" in r.output and "front" in r.output
    return out, spec


def _oracle(spec_path):
    s = space.SweepSpec.load(spec_path)
    cat = mgdb.load(s.drive.catalog)
    pairs = s.drive.select(cat)
    gs = s.conditions.load_set()
    return list(day(cat, pairs, s.drive.stage_ratio, s.drive.configs, gs, s.options)), pairs, gs


def test_the_file_reads_with_named_dims_and_holds_the_day(day_file):
    path, _ = day_file
    ds = xr.open_dataset(path, engine="h5netcdf")
    assert not any(d.startswith("phony_dim") for d in ds.dims)
    assert ds["E_elec_J"].dims == ("condition", "drive", "ratio", "front")
    assert ds["E_elec_weighted_J"].dims == ("drive", "ratio", "front")
    assert list(ds["condition"].values) == ["natural", "slow"] and list(ds["weight"].values) == [1000.0, 150.0]
    ds.close()
    gs = store.gait_set(path)
    assert gs.names == ("natural", "slow") and {c.gait.mass for c in gs.conditions} == {80.0}


def test_each_cells_front_and_the_days_front_are_the_brute_forces(day_file, run_cli, tmp_path):
    path, spec = day_file
    cells, pairs, gs = _oracle(spec)
    ds = store.open_dataset(path)
    fc = ds["front_config"].values
    for d, s, ok, e, ms in cells:  # every (drive, stage) front, exactly
        assert {int(i) for i in fc[d, s] if i >= 0} == front(ok, e, ms), (d, s)
    # the day's energy-mass front over the whole file = the front of every spring design of every drive
    pts = [(e[i], ms[i], str(ds.drive.values[d]), float(ds.ratio.values[s]))
           for d, s, ok, e, ms in cells for i in np.flatnonzero(ok)]
    E, M = np.array([p[0] for p in pts]), np.array([p[1] for p in pts])
    want = {(pts[i][2], pts[i][3], round(pts[i][0], 6)) for i in front(np.ones(len(pts), bool), E, M)}
    out = tmp_path / "p.json"
    r = run_cli("pareto", path, "--json", out)
    assert r.exit_code == 0, r.output
    # the points the fronts hold are counted, not their slots; values in Wh/day and kg, not raw names
    points = sum(len(front(ok, e, ms)) for _, _, ok, e, ms in cells)
    assert f"Pareto-optimal of {points} stored optima" in r.output and int(fc.size) > points
    assert " Wh/day  actuator mass, day " in r.output and "E_elec_weighted_J=" not in r.output
    doc = json.loads(out.read_text())
    assert doc["objectives"] == ["E_elec_weighted_J", "actuator_mass_day_kg"]
    got = {(x["drive"], x["stage_ratio"], round(x["E_elec_weighted_J"], 6)) for x in doc["designs"]}
    assert got == want and len(want) >= 2


def test_the_days_answers(day_file, run_cli, tmp_path):
    """Lowest energy for the day, lightest feasible all day, lightest under a budget, least system mass."""
    path, spec = day_file
    cells, _, gs = _oracle(spec)
    E = np.concatenate([e[ok] for *_, ok, e, ms in cells])
    M = np.concatenate([ms[ok] for *_, ok, e, ms in cells])
    sysm = M + gaitset.battery_mass_kg(E)
    budget = float(np.median(E))
    out = tmp_path / "b.json"
    r = run_cli("best", path, "--max-energy", budget, "--json", out)
    assert r.exit_code == 0, r.output
    assert "Wh/day" in r.output and "least system mass" in r.output
    a = json.loads(out.read_text())["drive_files"][0]["answers"]
    assert a["lowest_energy"]["E_elec_weighted_J"] == pytest.approx(E.min(), rel=1e-9)
    assert a["lightest"]["actuator_mass_kg"] == pytest.approx(M.min(), rel=1e-9)
    assert a["lightest_under"]["actuator_mass_kg"] == pytest.approx(M[E <= budget].min(), rel=1e-9)
    assert a["lightest_under"]["E_elec_weighted_J"] <= budget * (1 + 1e-9)
    assert a["least_system_mass"]["system_mass_kg"] == pytest.approx(sysm.min(), rel=1e-9)
    assert all(x["feasible"] == 1.0 and set(x["conditions"]) == {"natural", "slow"} for x in a.values())
    rec = json.loads(out.read_text())["drive_files"][0]["recommendation"]  # the paragraph best prints, from these
    low, light = a["lowest_energy"], a["lightest"]
    assert rec.startswith(f"Lowest energy for the day: {low['drive']} — {low['drive_name']} — at stage ratio "
                          f"{low['stage_ratio']:.4g}")
    assert f"{low['E_elec_weighted_J'] / 3600:.4g} Wh per day" in rec and f"Recommendation: {rec}" in r.output
    assert f"Lightest feasible all day: {'the lowest-energy design' if light == low else light['drive']}" in rec
    assert f"Lightest under {budget:g} J per day" in rec and "Least system mass" in rec
    r = run_cli("best", path, "--by", "system_mass_kg")
    assert r.exit_code == 0, r.output
    r = run_cli("refine", path, "--objective", "actuator_mass_kg")  # refined for the day's energy alone
    assert r.one_line_error("--objective", "does not apply")


def test_best_for_one_condition_alone_and_what_it_costs_on_the_day(day_file):
    """The day's file keeps designs for the day; the best for one condition alone is swept again and
    must be the float64 brute force over that condition's stride, then re-evaluated over the day."""
    from ankle_jax import workflows
    from ankle_jax.physics import model
    from drives_oracle import _batch

    path, spec = day_file
    s = space.SweepSpec.load(spec)
    cat, gs = mgdb.load(s.drive.catalog), s.conditions.load_set()
    pairs, stage, configs = s.drive.select(cat), s.drive.stage_ratio, s.drive.configs
    nat = gs.conditions[0].gait
    best = (np.inf, None)
    import ankle_jax as aj
    with aj.float64():
        for mk, gk in pairs:
            m, g = cat.drive(mk, gk)
            for st in stage:
                des = model.Design.make(np.full(len(configs["k_s"]), float(g.gearbox_ratio) * st), **configs)
                met, _ = _batch(des, m, g, nat, s.options)
                e = np.where(np.asarray(met.feasible), np.asarray(met.E_elec_J), np.inf)
                if e.min() < best[0]:
                    best = (float(e.min()), f"{mk}+{gk}")
    res = workflows.drive_best(path, condition="natural")
    alone = res.condition
    assert alone["condition"] == "natural" and alone["drives"] == len(pairs)
    b = alone["best"]
    assert b["drive"] == best[1] and b["alone"]["feasible"] == 1.0
    assert b["alone"]["E_elec_J"] == pytest.approx(best[0], rel=1e-9)
    assert set(b["conditions"]) == {"natural", "slow"}  # re-evaluated over the day
    assert b["conditions"]["natural"]["E_elec_J"] == pytest.approx(best[0], rel=1e-9)
    if b["feasible"] == 1.0:  # it cannot beat the day's best on the day
        assert alone["costs_on_day_J"] >= -1e-9 * b["E_elec_weighted_J"]
    else:
        assert "costs_on_day_J" not in alone
    # each of the day's answers against it, over the day: the differences of the float64 rows
    assert set(alone["against"]) == {k for k, r in res.answers.items() if r is not None}
    for k, d in alone["against"].items():
        r = res.answers[k]
        assert d["Wh_per_day"] == pytest.approx((r["E_elec_weighted_J"] - b["E_elec_weighted_J"]) / 3600, abs=1e-12)
        assert d["actuator_mass_kg"] == pytest.approx(r["actuator_mass_kg"] - b["actuator_mass_kg"], abs=1e-15)
        assert d["system_mass_kg"] == pytest.approx(r["system_mass_kg"] - b["system_mass_kg"], abs=1e-15)
    assert "The best drive for natural alone, " in res.recommendation
    assert ("holds all day" if b["feasible"] == 1.0 else "fails the day") in res.recommendation
    with pytest.raises(aj.InputError, match="'stairs' is not a condition"):
        workflows.drive_best(path, condition="stairs")


def test_best_for_one_condition_cli(day_file, run_cli):
    path, _ = day_file
    r = run_cli("best", path, "--condition", "slow")
    assert r.exit_code == 0, r.output
    assert "best for slow alone (" in r.output and "drives swept again over slow" in r.output
    assert "designing for slow alone costs" in r.output or "NOT feasible on the day" in r.output
    assert "the day's answers against the best for slow alone, over the day:" in r.output
    assert "    lowest-energy drive" in r.output and " Wh/day, actuator " in r.output, r.output
    assert "The best drive for slow alone, " in r.output
    r = run_cli("best", path, "--condition", "stairs")
    assert r.one_line_error("--condition", "natural, slow"), r.output

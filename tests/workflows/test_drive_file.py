"""Drive files (``drives SPEC -o FILE.h5``): round trip, best / pareto / refine against brute force."""

import json
import math

import h5py
import re

import numpy as np
import pytest

import ankle_jax as aj
from ankle_jax import workflows
from ankle_jax.store import dataset as store
from ankle_jax.physics import mgdb, model
from ankle_jax._json import dumps

import drives_oracle
from catalogs import COMPAT3, GEARS3, MOTORS3, folder

SPEC = ('motor_filter = "mass_kg <= 1"\n[axes]\nstage_ratio = [1.0, 2.0, 3.5, 6.0, 10.0]\nk_s = [400.0, "inf"]\n'
        'k_p = [0.0, 200.0, 400.0]\ntheta_eq_deg = [0.0]\n[gait]\nsamples = 100\n'
        '[model]\ndriver_current = 40.0\nu_max = 60.0\n')


@pytest.fixture(scope="module")
def drive_file(tmp_path_factory, run_cli):
    tmp = tmp_path_factory.mktemp("drives")
    (tmp / "cat").mkdir()
    cat_dir = folder(tmp / "cat", MOTORS3, GEARS3, COMPAT3)
    spec = tmp / "drives.toml"
    spec.write_text(f'catalog = "{cat_dir}"\n' + SPEC)
    out = tmp / "d.h5"
    r = run_cli("drives", spec, "-o", out, "--json", tmp / "best.json", "--quiet")
    assert r.exit_code == 0, r.output
    assert re.search(r"estimate .* cells in \d+ chunks?; cube ~.*, peak memory ~.*, ~.* on 2 CPU cores", r.output)
    return out, spec, cat_dir


def test_a_drive_file_of_the_earlier_layout_reads_in_the_one_layout(drive_file, tmp_path):
    """An earlier release named the ratio dim ``stage_ratio`` and stored each design's n (nan where none): the one
    reader names the dim ``ratio`` and gives n(drive, ratio), as it is written now."""
    from ankle_jax.store import cube

    path, _, _ = drive_file
    old = tmp_path / "old.h5"
    old.write_bytes(path.read_bytes())
    new = aj.open_dataset(path)
    with h5py.File(old, "r+") as f:  # the ratio dim named stage_ratio; no gearbox_ratio; each design's n
        ok = f["best_config"][...] >= 0
        for name in ("n", "gearbox_ratio"):
            for i, d in enumerate(f[name].dims):
                for scale in list(d.values()):
                    f[name].dims[i].detach_scale(scale)
            del f[name]
        f.move("ratio", "stage_ratio")
        f.create_dataset("n", data=np.where(ok, new.n.values, np.nan))
        spec = json.loads(f.attrs["variables"])
        spec["n"] = {"dims": ["drive", "ratio"], "data": True, "bool": False}
        spec = {("stage_ratio" if k == "ratio" else k): {**v, "dims": ["stage_ratio" if d == "ratio" else d
                                                                       for d in v["dims"]]}
                for k, v in spec.items() if k != "gearbox_ratio"}
        cube._put_json(f, "variables", spec)
    was = aj.open_dataset(old)
    assert was.E_elec_J.dims == new.E_elec_J.dims == ("drive", "ratio") and "stage_ratio" not in was.variables
    np.testing.assert_array_equal(was.ratio.values, new.ratio.values)
    np.testing.assert_array_equal(was.E_elec_J.values, new.E_elec_J.values)
    # the one layout's coordinates: r_g from the stored catalog rows, n(drive, ratio) = r_g x ratio
    assert "n" in was.coords and was.n.dims == ("drive", "ratio") and "n" not in aj.store.dataset.variables(old)
    np.testing.assert_array_equal(was.gearbox_ratio.values, new.gearbox_ratio.values)
    np.testing.assert_array_equal(was.n.values, new.n.values)
    a, b = aj.best(old), aj.best(path)
    assert a.table() == b.table() and a.recommendation == b.recommendation


def _stored(path):
    with h5py.File(path, "r") as f:
        return {k: f[k][...] for k in ("feasible", "E_elec_J", "actuator_mass_kg", "ratio")}, \
            [x.decode() for x in f["drive"][...]]


def test_drive_file_round_trip(drive_file, run_cli):
    path, spec, cat_dir = drive_file
    ds = aj.open_dataset(path)
    assert dict(ds.sizes) == {"drive": 8, "ratio": 5, "config": 6}
    assert ds.E_elec_J.dims == ("drive", "ratio") and ds.E_elec_J.attrs["units"] == "J"
    assert ds.actuator_mass_kg.attrs["units"] == "kg" and ds.feasible.dtype == bool
    assert list(ds.drive.values[:2]) == ["CU_A+CU_G10", "CU_A+CU_G35"] and ds.motor.values[0] == "CU_A"
    ok = ds.best_config.values >= 0
    assert ok.sum() >= 6 and (ds.feasible.values == ok).all()
    np.testing.assert_allclose(ds.E_elec_J.values[ok], ds.objective_value.values[ok], rtol=1e-5)  # float32 sweep
    with h5py.File(path, "r") as f:  # plain h5py: dimension scales and units
        assert f["E_elec_J"].dims[1][0].name == "/ratio" and f["k_s"].dims[0][0].name == "/drive"
    # n(drive, ratio) = gearbox ratio x ratio, a coordinate as on every kind (the gearbox ratio along drive)
    assert ds.n.dims == ("drive", "ratio") and "n" in ds.coords
    np.testing.assert_array_equal(ds.n.values, ds.gearbox_ratio.values[:, None] * ds.ratio.values[None, :])
    with h5py.File(path, "r") as f:
        assert [d[0].name for d in f["n"].dims] == ["/drive", "/ratio"]
    # what it was swept with, rebuilt from the file alone
    cat = mgdb.load(cat_dir)
    stored = store.drive_catalog(path)
    assert dumps(stored.motors["CU_A"]) == dumps(cat.motors["CU_A"]) and set(stored.gearboxes) == set(cat.gearboxes)
    gait = aj.load_gait(samples=100)
    np.testing.assert_array_equal(np.asarray(store.gait(path).torque), np.asarray(gait.torque))
    meta = store.meta(path)
    assert store.options(meta) == model.ModelOptions(driver_current=40.0, u_max=60.0)
    assert meta["objective"] == "E_elec_J" and meta["spec"]["axes"]["k_p"] == [0.0, 200.0, 400.0]
    # a stored cell is evaluate_drive's answer for its design
    d, s = np.argwhere(ok)[0]
    want = aj.engine.drive_sweep.evaluate_row(cat, str(ds.motor.values[d]), str(ds.gearbox.values[d]),
                                       float(ds.ratio.values[s]),
                                       {k: float(ds[k].values[d, s]) for k in ("k_s", "k_p", "theta_eq_deg")},
                                       gait, model.ModelOptions(driver_current=40.0, u_max=60.0))
    assert want["E_elec_J"] == pytest.approx(float(ds.E_elec_J.values[d, s]), rel=1e-12)
    # the same command finds the file complete (nothing touched); another sweep is refused, untouched
    before = path.read_bytes()
    r = run_cli("drives", spec, "-o", path, "--quiet")
    assert r.exit_code == 0, r.output
    assert path.read_bytes() == before
    other = spec.with_name("other.toml")
    other.write_text(spec.read_text().replace("u_max = 60.0", "u_max = 50.0"))
    r = run_cli("drives", other, "-o", path, "--quiet")
    assert r.one_line_error("--output", "model differs", "--overwrite"), r.output
    assert path.read_bytes() == before


@pytest.mark.parametrize("by, cap", [("E_elec_J", None), ("actuator_mass_kg", None), ("actuator_mass_kg", "median")])
def test_best_per_drive_is_the_brute_force(drive_file, by, cap):
    path = drive_file[0]
    c, labels = _stored(path)
    feas = c["feasible"].astype(bool)
    if cap == "median":
        cap = float(np.median(c["E_elec_J"][feas]))
    ok = feas & (c["E_elec_J"] <= cap) if cap is not None else feas
    want = []
    for d, lab in enumerate(labels):
        # the least value; of equal ones (a mass is the same at every stage ratio) the lowest energy
        vals = [(c[by][d, s], c["E_elec_J"][d, s], s) for s in range(c["feasible"].shape[1]) if ok[d, s]]
        if vals:
            v, _, s = min(vals)
            want.append((v, lab, float(c["ratio"][s])))
    want.sort()
    res = aj.best(path, by=by, max_energy=cap, top=20)
    assert [(r["drive"], r["stage_ratio"]) for r in res.rows] == [(w[1], w[2]) for w in want]
    np.testing.assert_allclose([r[by] for r in res.rows], [w[0] for w in want], rtol=1e-12)
    assert all(r["feasible"] == 1.0 for r in res.rows)
    low = res.answers["lowest_energy"]  # one paragraph from the float64 answers, as best prints it
    assert res.recommendation.startswith(f"Lowest energy: {low['drive']} — {low['drive_name']} — at stage ratio "
                                         f"{low['stage_ratio']:.4g}")
    assert f"{low['E_elec_J']:.4g} J per stride" in res.recommendation
    lightest = min(zip(c["actuator_mass_kg"][ok], c["E_elec_J"][ok]))
    key = "lightest_under" if cap is not None else "lightest"
    assert res.answers[key]["actuator_mass_kg"] == pytest.approx(lightest[0], rel=1e-12)
    if cap is not None:
        assert res.answers["lightest_under"]["E_elec_J"] <= cap
        assert res.answers["lightest_under"]["drive"] != res.answers["lightest"]["drive"] or \
            res.answers["lightest"]["E_elec_J"] <= cap
    assert res.answers["lowest_energy"]["E_elec_J"] == pytest.approx(c["E_elec_J"][feas].min(), rel=1e-12)


def test_pareto_is_the_brute_force_front(drive_file, run_cli, tmp_path):
    path = drive_file[0]
    c, labels = _stored(path)
    pts = [(c["E_elec_J"][d, s], c["actuator_mass_kg"][d, s], labels[d], float(c["ratio"][s]))
           for d, s in np.argwhere(c["feasible"].astype(bool))]
    want = {(p[2], p[3]) for p in pts
            if not any(q[0] <= p[0] and q[1] <= p[1] and (q[0] < p[0] or q[1] < p[1]) for q in pts)}
    out = tmp_path / "front.json"
    r = run_cli("pareto", path, "--json", out)
    assert r.exit_code == 0, r.output
    assert "stored optima" in r.output and "not every spring design" in r.output
    doc = json.loads(out.read_text())
    assert {(x["drive"], x["stage_ratio"]) for x in doc["designs"]} == want and len(want) >= 2
    e = [x["E_elec_J"] for x in doc["designs"]]
    assert e == sorted(e)
    # what each kg buys: every step of the front against the next lighter point (the lightest: none)
    assert drives_oracle.check_kg_prices(doc["designs"], "E_elec_J", "actuator_mass_kg") >= 1
    by_mass = sorted(doc["designs"], key=lambda x: x["actuator_mass_kg"])
    for lighter, x in zip(by_mass, by_mass[1:]):
        kg, saved = x["actuator_mass_kg"] - lighter["actuator_mass_kg"], lighter["E_elec_J"] - x["E_elec_J"]
        assert f"+{kg:.3g} kg over the next lighter saves {saved:.3g} J per stride ({saved / kg:.3g} J per stride " \
               "per kg)" in r.output
    page = aj.report(path, tmp_path / "rep").html.read_text()
    assert "What each kg buys" in page and "energy it saves per kg added" in page
    r = run_cli("pareto", path, "--objectives", "E_elec_J,P_elec_peak_W", "--no-store", "--json", out)
    assert r.exit_code == 0 and "kg over the next lighter" not in r.output, r.output  # not a front against mass
    assert all("energy_saved_per_kg" not in x for x in json.loads(out.read_text())["designs"])


def test_best_and_refine_cli(drive_file, run_cli, tmp_path):
    path = drive_file[0]
    out = tmp_path / "b.json"
    r = run_cli("best", path, "--by", "actuator_mass_kg", "--max-energy", "40", "--top", "3", "--json", out)
    assert r.exit_code == 0, r.output
    assert "lightest feasible drive under 40 J per stride" in r.output
    doc = json.loads(out.read_text())["drive_files"][0]
    assert len(doc["rows"]) == 3 and doc["by"] == "actuator_mass_kg"
    out = tmp_path / "r.json"
    r = run_cli("refine", path, "--top", "1", "--objective", "E_elec_J", "--json", out)
    assert r.exit_code == 0, r.output
    row = json.loads(out.read_text())["refined"][0]
    assert row["refined"]["feasible"] == 1.0 and 0.0 <= row["improvement"] < 0.01  # within the file's axes (θ_eq = 0)
    assert row["refined"]["theta_eq_deg"] == 0.0
    paper = "k_s=100:inf,k_p=0:1500,theta_eq_deg=-10:10"  # the springs beyond the file's axes
    r = run_cli("refine", path, "--top", "1", "--objective", "E_elec_J", "--bounds", paper, "--json", out)
    assert r.exit_code == 0 and "within --bounds" in r.output, r.output
    row = json.loads(out.read_text())["refined"][0]
    assert row["refined"]["feasible"] == 1.0 and row["value"] <= row["start_value"]
    assert row["improvement"] > 0.01  # the springs and stage between the grid's values do better
    lo, hi = 1.0, 10.0
    assert lo <= row["refined"]["stage_ratio"] <= hi and math.isfinite(row["value"])
    from ankle_jax.store import cube as cube_mod

    arrays, attrs = cube_mod.read_group(path, "refined")  # stored in the drive file, as refine does on every kind
    assert attrs["objective"] == "E_elec_J" and list(arrays["drive"]) == [row["drive"]]
    assert arrays["objective"][0] == row["value"] and arrays["stage_ratio"][0] == row["refined"]["stage_ratio"]
    r = run_cli("best", path)
    assert r.exit_code == 0 and "refined (ankle-jax refine):" in r.output and row["drive"] in r.output, r.output
    r = run_cli("refine", path, "--top", "2", "--no-store")
    assert r.exit_code == 0 and "not stored" in r.output, r.output
    assert cube_mod.read_group(path, "refined")[1]["created"] == attrs["created"]  # --no-store: left as it was


def test_refine_by_mass_under_a_cap_is_the_optimizer_then_the_exact_search(drive_file):
    """By the actuator's mass under an energy cap over one gait: the optimizer with the drive's limits, then
    the pattern search; each refined design rechecked here by model.evaluate_drive (the oracle)."""
    path = drive_file[0]
    cap = 40.0
    paper = "k_s=100:inf,k_p=0:1500,theta_eq_deg=-10:10"
    rows = aj.refine_cube(path, top=2, objective="actuator_mass_kg", max_energy=cap, bounds=paper, store=False,
                          options=aj.RefineOptions(rounds=4, steps=20))
    cat, gait, opts = store.drive_catalog(path), store.gait(path), store.options(store.meta(path))
    assert len(rows) == 2 and all(r["feasible"] for r in rows)
    for r in rows:
        x = r["refined"]
        assert r["objective"] == "actuator_mass_kg" and r["value"] <= r["start_value"]
        m, g = cat.drive(x["motor"], x["gearbox"])
        met, dm = model.evaluate_drive(model.Design.make(float(g.gearbox_ratio) * x["stage_ratio"],
                                                         k_s=float(x["k_s"]), k_p=x["k_p"],
                                                         theta_eq_deg=x["theta_eq_deg"]), m, g, gait, opts)
        assert bool(met.feasible) and float(met.E_elec_J) <= cap
        assert float(dm.actuator_mass_kg) == pytest.approx(r["value"], rel=1e-12)
    assert any(r["improvement"] > 0 for r in rows)  # the springs' mass falls between the grid's values
    # a cap that binds: each start's own energy, so no lighter design of more energy may be claimed
    tight = min(r["start"]["E_elec_J"] for r in rows)
    capped = aj.refine_cube(path, top=2, objective="actuator_mass_kg", max_energy=tight, bounds=paper, store=False,
                            options=aj.RefineOptions(rounds=4, steps=20))
    assert capped and all(r["feasible"] and r["refined"]["E_elec_J"] <= tight for r in capped)
    assert all(r["value"] <= r["start_value"] for r in capped)
    picks = ("end", "best-iterate", "bisection", "start")  # the optimizer's pick, "+search" where the search improved it
    assert all(r["source"].removesuffix("+search") in picks for r in rows + capped), [r["source"] for r in rows + capped]


def test_answers_name_each_drive_in_a_buyers_words(drive_file, run_cli, tmp_path):
    """A catalog key says nothing to a buyer: every answer carries the maker, part number, description and
    gearbox ratio (``drive_name``), in best's lines, its JSON, the report's tables and explore's labels."""
    shipped = mgdb.load()
    assert shipped.drive_name("MM_148867", "MM_223097") == (  # Table I's RE40 on a 150:1 planetary gearhead
        "Maxon 148867 (RE 40 Ø40 mm) + Maxon 223097 (Planetary Gearhead GP 52 C Ø52 mm) 150:1")
    assert shipped.drive_name("MM_148867") == "Maxon 148867 (RE 40 Ø40 mm)"
    assert shipped.drive_name("AM_MF0150025_150V") == "Allied Motion MF0150025_150V"  # no description in MGDB
    path = drive_file[0]
    out = tmp_path / "b.json"
    r = run_cli("best", path, "--json", out)
    assert r.exit_code == 0, r.output
    doc = json.loads(out.read_text())["drive_files"][0]
    cat = store.drive_catalog(path)
    for row in (*doc["rows"], *doc["answers"].values()):
        assert row["drive_name"] == cat.drive_name(row["motor"], row["gearbox"]), row
        assert f"    {row['drive']} = {row['drive_name']}" in r.output
    assert re.fullmatch(r"Me [ABC] \+ Me G(10|35|80) \d+:1", doc["rows"][0]["drive_name"])  # maker Me, parts A, G10
    r = run_cli("pareto", path, "--no-store", "--json", tmp_path / "f.json")
    front = json.loads((tmp_path / "f.json").read_text())["designs"]
    assert r.exit_code == 0 and front, r.output
    for row in front:
        assert row["drive_name"] == cat.drive_name(row["motor"], row["gearbox"])
        assert f"    {row['drive']} = {row['drive_name']}" in r.output
    page = aj.report(path, tmp_path / "rep").html.read_text()
    assert "catalog name" in page and doc["rows"][0]["drive_name"] in page
    t = workflows.exploration_table(path)
    assert "drive_name" in t.labels
    assert {str(x) for x in t.columns["drive_name"]} == {cat.drive_name(str(m), str(g))
                                                          for m, g in zip(t.columns["motor"], t.columns["gearbox"])}


def test_drive_file_errors_are_one_line(drive_file, run_cli, tmp_path):
    path, spec, _ = drive_file
    r = run_cli("best", path, "--by", "E_mech_abs_J")
    assert r.one_line_error("--by", "actuator_mass_kg"), r.output
    r = run_cli("best", path, "--max-energy", "1")
    assert r.one_line_error("--max-energy", "no feasible", "1 J per stride"), r.output
    r = run_cli("best", spec, "--by", "E_elec_J")  # the spec, not its file: no cube to rank
    assert r.one_line_error("cube", "not a readable HDF5 file"), r.output
    r = run_cli("refine", path, "--objective", "P_elec_peak_W")
    assert r.one_line_error("--objective"), r.output
    r = run_cli("pareto", path, "--objectives", "E_elec_J,colour")
    assert r.one_line_error("--objectives", "colour"), r.output
    r = run_cli("best", path, "--condition", "natural")  # one gait: no condition to compare with
    assert r.one_line_error("--condition", "one gait"), r.output
    with pytest.raises(aj.InputError, match="cube: .*not a readable HDF5 file"):
        aj.best(spec, by="E_elec_J")
    bad = tmp_path / "nofolder" / "x.h5"
    r = run_cli("drives", spec, "-o", bad, "--quiet")
    assert r.one_line_error("--output") and not bad.exists(), r.output


def test_nothing_feasible_is_a_result_a_cap_nothing_meets_is_bad_input(drive_file, run_cli, tmp_path):
    """As a plain or set sweep: a sweep where no design is feasible exits 0 with its file (best lists the
    least overloaded); a cap that nothing meets is one line naming it, exit 2, and the file it made is not kept."""
    _, spec, _ = drive_file
    none = tmp_path / "none.toml"
    none.write_text(spec.read_text().replace("u_max = 60.0", "u_max = 2.0"))
    r = run_cli("drives", none, "-o", tmp_path / "none.h5", "--quiet")
    assert r.exit_code == 0 and "none is feasible" in r.output and (tmp_path / "none.h5").is_file(), r.output
    assert "least overloaded" in run_cli("best", tmp_path / "none.h5").output
    def after_the_sweep(r, *words):  # the estimate came before the sweep, then one line of error
        return (r.exit_code == 2 and r.lines[-1].startswith("error: ") and "Traceback" not in r.output
                and all(w in r.lines[-1] for w in words) and len(r.lines) == 2 and "estimate" in r.lines[0])

    r = run_cli("drives", spec, "-o", tmp_path / "cap.h5", "--max-energy", "1e-6", "--quiet")
    assert after_the_sweep(r, "--max-energy", "feasible under 1e-06 J per stride", "nothing written"), r.output
    assert not (tmp_path / "cap.h5").exists()
    capped = tmp_path / "capped.toml"
    capped.write_text(spec.read_text().replace('motor_filter', 'max_energy_J = 1e-6\nobjective = '
                                               '"actuator_mass_kg"\nmotor_filter'))
    r = run_cli("sweep", capped, "-o", tmp_path / "cap2.h5", "--quiet")
    assert after_the_sweep(r, "max_energy_J", "nothing written") and not (tmp_path / "cap2.h5").exists(), r.output


def test_answers_among_equal_values_take_the_better_other_objective():
    """The lightest of equal-mass designs is the one of lowest energy (not the first stored), the
    lowest energy of equal-energy ones the lightest; infeasible cells never answer."""
    from ankle_jax.workflows._best import answer_cells

    view = {"many": True, "feasible": np.array([True, True, True, False]),
            "energy": np.array([30.0, 25.0, 25.0, 1.0]), "actuator_mass_kg": np.array([0.5, 0.5, 0.4, 0.1]),
            "system_mass_kg": np.array([0.7, 0.6, 0.6, 0.2])}
    cells = answer_cells(view, ok=np.array([True, True, False, False]))
    assert cells == {"lowest_energy": 2, "lightest": 2, "lightest_under": 1, "least_system_mass": 1}
    assert answer_cells({**view, "feasible": np.zeros(4, bool)}, ok=np.zeros(4, bool))["lightest"] is None


def test_best_rows_flag_limits_and_edges_the_stage_ratio_included(drive_file, run_cli):
    """Every row's flags from its own float64 ratios and the spec's axes (k_s's rigid value is no edge;
    theta_eq_deg has one value: no edge), and the CLI shows them."""
    path = drive_file[0]
    axes = {"stage_ratio": [1.0, 2.0, 3.5, 6.0, 10.0], "k_s": [400.0], "k_p": [0.0, 200.0, 400.0]}
    res = aj.best(path, by="actuator_mass_kg", top=20)
    rows = res.rows + [r for r in res.answers.values() if r is not None]
    for r in rows:
        want = [f"{a} {'low' if r[a] == v[0] else 'high'}" for a, v in axes.items()
                if len(v) > 1 and r[a] in (v[0], v[-1])]
        assert r["at_edge"] == want
        names = [*aj.quantities.CONSTRAINTS, "gearbox_torque_ratio", "gearbox_peak_torque_ratio"]
        assert r["at_limit"] == [k for k in names if r[k] >= workflows.LIMIT_RATIO]
    assert any(r["at_edge"] for r in rows)  # the lightest designs sit on the small stage ratios or k_p = 0
    r = run_cli("best", path, "--by", "actuator_mass_kg")
    assert r.exit_code == 0 and "edge: " in r.output, r.output


def test_limit_flags_follow_the_limits_that_apply():
    """With thermal_limit the winding's ratio replaces the RMS one where the thermal data is known (as
    model.drive_feasible does), so an RMS ratio at 1 is no limit flag there; over a set the flag names
    the condition of the largest ratio. Edges: the first and last value swept, a single value none."""
    import xarray as xr
    from ankle_jax.workflows import _best

    ds = xr.Dataset(coords={"ratio": [2.0, 5.0, 9.0], "spring_k_s": ("config", [300.0, np.inf]),
                            "spring_k_p": ("config", [0.0, 200.0]), "spring_theta_eq_deg": ("config", [0.0, 0.0])})
    ratios = {"speed_ratio": 0.5, "rms_torque_ratio": 0.999, "peak_current_ratio": 0.2, "voltage_ratio": 0.997,
              "gearbox_torque_ratio": 0.1, "gearbox_peak_torque_ratio": 0.1, "winding_temperature_ratio": 0.6}
    row = {"stage_ratio": 9.0, "k_s": np.inf, "k_p": 0.0, "theta_eq_deg": 0.0, **ratios}
    off, on = model.ModelOptions(), model.ModelOptions(thermal_limit=True)
    assert _best._drive_limits_edges(ds, row, off) == {"at_limit": ["rms_torque_ratio", "voltage_ratio"],
                                            "at_edge": ["stage_ratio high", "k_p low"]}
    assert _best._drive_limits_edges(ds, row, on)["at_limit"] == ["voltage_ratio"]
    unknown = {**row, "winding_temperature_ratio": float("nan")}  # no thermal data: the RMS limit stands
    assert _best._drive_limits_edges(ds, unknown, on)["at_limit"] == ["rms_torque_ratio", "voltage_ratio"]
    hot = {**row, "winding_temperature_ratio": 1.2}
    assert _best._drive_limits_edges(ds, hot, on)["at_limit"] == ["voltage_ratio", "winding_temperature_ratio"]
    assert "winding_temperature_ratio" not in _best._drive_limits_edges(ds, hot, off)["at_limit"]  # said apart, not a limit
    day = {**row, "conditions": {"slow": {**ratios, "voltage_ratio": 0.5}, "fast": ratios}}
    assert _best._drive_limits_edges(ds, day, off)["at_limit"] == ["rms_torque_ratio (slow)", "voltage_ratio (fast)"]


def test_a_winding_over_its_limit_is_said_in_the_flags_and_the_recommendation():
    """With thermal_limit off the winding's temperature is no constraint, but a recommended drive whose
    winding would pass its limit says so, in best's flags, the report's and the paragraph."""
    row = {"drive": "M+G", "gearbox": "G", "stage_ratio": 9.75, "n": 243.8, "k_s": 1956.0, "k_p": 300.0,
           "theta_eq_deg": -3.0, "E_elec_J": 41.0, "actuator_mass_kg": 0.67, "feasible": 1.0,
           "winding_temperature_C": 175.5, "winding_temperature_ratio": 1.5, "at_limit": [],
           "at_edge": ["stage_ratio high"]}
    cool = {**row, "drive": "M2+G", "winding_temperature_C": 60.0, "winding_temperature_ratio": 0.35, "at_edge": []}
    assert workflows.drive_flags(row) == ["WINDING OVER ITS LIMIT (thermal_limit off: not a constraint)",
                                          "edge: stage_ratio high"]
    assert workflows.drive_flags(cool) == []
    assert workflows.drive_flags({**row, "feasible": 0.0})[:2] == ["INFEASIBLE in float64", "WINDING OVER ITS LIMIT"]
    best = workflows.DriveBest("f.h5", "E_elec_J", "E_elec_J", None, 2, 1, 2, [row, cool],
                               {"lowest_energy": row, "lightest": cool})
    rec = best.recommendation
    assert "its winding would reach 175.5 °C, over its limit (thermal_limit is off, so not a constraint)" in rec
    assert rec.count("winding") == 1  # the cool lightest drive: nothing to say


def test_the_recommendation_prices_the_mass_between_the_lightest_and_the_lowest_energy_drive():
    """What each kg buys: the lowest-energy drive's extra mass over the lightest, and the energy it saves."""
    base = {"gearbox": "G", "stage_ratio": 9.75, "n": 243.8, "k_s": 1956.0, "k_p": 300.0, "theta_eq_deg": -3.0,
            "feasible": 1.0, "winding_temperature_ratio": 0.5, "binding_condition": "fast",
            "binding_constraint": "voltage_ratio", "system_mass_kg": 1.0}
    low = {**base, "drive": "A+G", "E_elec_weighted_J": 21.41 * 3600, "actuator_mass_kg": 0.674}
    light = {**base, "drive": "B+G", "E_elec_weighted_J": 25.25 * 3600, "actuator_mass_kg": 0.398}
    rec = workflows.DriveBest("f.h5", "E_elec_J", "E_elec_J", None, 2, 1, 2, [low, light],
                              {"lowest_energy": low, "lightest": light}).recommendation
    assert rec.endswith("The 0.276 kg the lowest-energy drive adds to the lightest save 3.84 Wh per day "
                        "(13.9 Wh per day per kg).")
    same = workflows.DriveBest("f.h5", "E_elec_J", "E_elec_J", None, 1, 1, 1, [low],
                               {"lowest_energy": low, "lightest": low}).recommendation
    assert "per kg" not in same
    one = {k: v for k, v in low.items() if k != "E_elec_weighted_J"} | {"E_elec_J": 30.0}
    lone = {k: v for k, v in light.items() if k != "E_elec_weighted_J"} | {"E_elec_J": 36.0}
    rec = workflows.DriveBest("f.h5", "E_elec_J", "E_elec_J", None, 2, 1, 2, [one, lone],
                              {"lowest_energy": one, "lightest": lone}).recommendation
    assert "save 6 J per stride (21.7 J per stride per kg)" in rec

"""Catalog drives reduced over no axis (``[reduce] axes = []``): every design stored along the spring
dims, as a grid's cube stores them, each the float64 model's; the reduced files (the argmin, the
kept fronts) are filters of it, and every answer reads it."""

import json

import numpy as np
import pytest
import xarray as xr

import ankle_jax as aj
from ankle_jax.engine import drive_sweep
from ankle_jax.store import cube
from ankle_jax.store import dataset as store

from catalogs import AXES3, COMPAT3, GEARS3, MOTORS3, folder
from drives_oracle import front
from gaitsets import set_toml

SET = set_toml(("natural", "winter1991", 1000), ("slow", "bovi2011/level_slow", 150), samples=100)
CONDITIONS = {"gait": "[gait]\nsamples = 100\n", "day": '[conditions]\ngait_set = "day.toml"\nmass = 80\n'}
FRONT = 'keep = ["front", "E_elec_J", "actuator_mass_kg"]\n'
#: each reduction's [reduce] table: none, every spring axis (argmin or fronts), some of them (the others kept)
KEEP = {"all": "[reduce]\naxes = []\n", "argmin": "", "front": "[reduce]\n" + FRONT,
        "ks": '[reduce]\naxes = ["k_p", "theta_eq_deg"]\n', "kpth_front": '[reduce]\naxes = ["k_s"]\n' + FRONT}
#: the spring axes each reduction keeps as dims
KEPT = {"argmin": (), "front": (), "ks": ("k_s",), "kpth_front": ("k_p", "theta_eq_deg")}


@pytest.fixture(scope="module")
def files(tmp_path_factory, run_cli):
    """Per conditions (one gait, a day): the spec and file of each reduction (all, argmin, front)."""
    tmp = tmp_path_factory.mktemp("every")
    (tmp / "cat").mkdir()
    cat_dir = folder(tmp / "cat", MOTORS3, GEARS3, COMPAT3)
    (tmp / "day.toml").write_text(SET)
    out = {}
    for cond, ctext in CONDITIONS.items():
        for keep, ktext in KEEP.items():
            spec = tmp / f"{cond}_{keep}.toml"
            spec.write_text(f'catalog = "{cat_dir}"\nmotor_filter = "mass_kg <= 1"\nchunk_drives = 3\n'
                            + ctext + ktext + AXES3)
            path = tmp / f"{cond}_{keep}.h5"
            r = run_cli("drives", spec, "-o", path, "--quiet", "--top", "3")
            assert r.exit_code == 0, r.output
            out[cond, keep] = spec, path
    return out


def _per_cell(path):
    """(feasible, energy, actuator mass) of every design, (drive, ratio, configuration) each (the day's
    over a set), in the order of ``store.spring_configs``."""
    ds = aj.open_dataset(path)
    many = "condition" in ds.dims
    names = ("feasible_all", "E_elec_weighted_J", "actuator_mass_day_kg") if many else \
        ("feasible", "E_elec_J", "actuator_mass_kg")
    D, S = ds.sizes["drive"], ds.sizes["ratio"]
    return ds, [np.asarray(ds[n].values).reshape(D, S, -1) for n in names]


@pytest.mark.parametrize("cond", CONDITIONS)
def test_every_design_lies_along_the_spring_dims_as_the_float64_model_gives_it(files, cond):
    spec, path = files[cond, "all"]
    with xr.open_dataset(path, engine="h5netcdf") as ds:
        dims = {k: v.dims for k, v in ds.variables.items()}
        assert not any(d.startswith("phony_dim") for v in dims.values() for d in v)
        cell = ("drive", "ratio", "k_s", "k_p", "theta_eq_deg")
        assert dims["E_elec_J"] == (("condition",) if cond == "day" else ()) + cell
        assert "config" not in ds.dims and not {f"spring_{a}" for a in ("k_s", "k_p", "theta_eq_deg")} & set(ds.variables)
        assert list(ds.k_s.values) == [250.0, 600.0, np.inf]
        assert {a: ds[a].attrs["units"] for a in ("k_s", "theta_eq_deg")} == {  # as a grid's dims
            a: cube.dim_attrs(a)["units"] for a in ("k_s", "theta_eq_deg")}
        assert dims["n"] == ("drive", "ratio")
        if cond == "day":
            assert dims["E_elec_weighted_J"] == dims["feasible_all"] == dims["binding_condition"] == cell
    ds = aj.open_dataset(path)
    s = aj.space.SweepSpec.load(spec)
    assert s.keep == "all"
    if cond == "day":  # the binding condition's ratio: the largest of every limit in every condition
        limits = (*aj.quantities.CONSTRAINTS, *aj.quantities.DRIVE_CONSTRAINTS)
        worst = np.max(np.stack([ds[k].values for k in limits if k != "winding_temperature_ratio"]), axis=(0, 1))
        np.testing.assert_array_equal(ds.binding_ratio.values, worst)
        assert ds.binding_ratio.dims == ds.feasible_all.dims
    cat, gait = store.drive_catalog(path), store.gait(path)
    rng = np.random.default_rng(0)
    name = "E_elec_weighted_J" if cond == "day" else "E_elec_J"
    for flat in rng.choice(ds[name].size, 12, replace=False):  # the float64 model's values, design by design
        d, r, i, j, k = np.unravel_index(flat, ds[name].shape)
        springs = {"k_s": ds.k_s.values[i], "k_p": ds.k_p.values[j], "theta_eq_deg": ds.theta_eq_deg.values[k]}
        row = drive_sweep.evaluate_row(cat, str(ds.motor.values[d]), str(ds.gearbox.values[d]),
                                       float(ds.ratio.values[r]), springs, gait, s.options)
        assert float(ds[name].values[d, r, i, j, k]) == pytest.approx(row[name], rel=1e-12, nan_ok=True)
        ok = ds["feasible_all" if cond == "day" else "feasible"].values[d, r, i, j, k]
        assert bool(ok) == (row["feasible"] == 1.0)
        got = store.read_cells(path, ["n", "k_s", "k_p", "theta_eq_deg"], [flat])
        assert {a: float(v[0]) for a, v in got.items()} == {"n": row["n"], **{a: float(v) for a, v in springs.items()}}


@pytest.mark.parametrize("cond", CONDITIONS)
@pytest.mark.parametrize("keep", KEPT)
def test_the_argmin_and_the_fronts_are_filters_of_every_design(files, cond, keep):
    """Each stored optimum (per drive, stage ratio and value of the kept spring axes) is the least energy of
    its feasible designs, and each kept front their non-dominated filter, exactly: the reduced files are
    the full file's filters, over every spring axis or some."""
    ds, (ok, e, m) = _per_cell(files[cond, "all"][1])
    red = aj.open_dataset(files[cond, keep][1])
    assert ok.any() and not ok.all()
    kept = KEPT[keep]
    cell = ("drive", "ratio", *kept)
    assert red.best_config.dims == cell
    assert red.E_elec_J.dims == (("condition",) if cond == "day" else ()) + cell + (("front",) if "front" in keep else ())
    assert red.attrs["reduced_over"] == ([a for a in ("k_s", "k_p", "theta_eq_deg") if a not in kept] if kept else [])
    for a in kept:  # a kept axis is a dim (its values the full file's), not a stored variable
        np.testing.assert_array_equal(red[a].values, ds[a].values)
        assert a not in store.variables(files[cond, keep][1])
    configs = store.spring_configs(ds)
    for a, v in store.spring_configs(red).items():  # one order of the designs in every file
        np.testing.assert_array_equal(configs[a], v)
    axes = {a: ds[a].values for a in ("k_s", "k_p", "theta_eq_deg")}
    groups = drive_sweep.config_groups(axes, kept)
    groups = np.arange(len(configs["k_s"]))[None, :] if groups is None else groups
    D, S = ds.sizes["drive"], ds.sizes["ratio"]
    best = red.best_config.values.reshape(D, S, len(groups))
    fronts = red.front_config.values.reshape(D, S, len(groups), -1) if "front" in red.dims else None
    for d in range(D):
        for s in range(S):
            for g, grp in enumerate(groups):
                least = np.where(ok[d, s, grp], e[d, s, grp], np.inf)
                if fronts is None:
                    want = int(grp[np.argmin(least)]) if np.isfinite(least).any() else -1
                    assert int(best[d, s, g]) == want, (d, s, g)
                else:
                    got = {int(i) for i in fronts[d, s, g] if i >= 0}
                    assert got == {int(grp[i]) for i in front(ok[d, s, grp], e[d, s, grp], m[d, s, grp])}, (d, s, g)


#: denser springs than AXES3's, so that the day's, the worst condition's and one condition's optima part
CLIMB_AXES = """[axes]
stage_ratio = [1.0, 2.5, 6.0, 15.0]
k_s = [250.0, 400.0, 600.0, 1000.0, "inf"]
k_p = [0.0, 75.0, 150.0, 250.0, 350.0]
theta_eq_deg = [-4.0, -2.0, 0.0, 2.0, 4.0]
"""


@pytest.fixture(scope="module")
def climb(files, tmp_path_factory, run_cli):
    """Every design of the catalog over a day of natural walking and stairs (whose stride costs more),
    and the spec that swept it (its [reduce] table last)."""
    spec, _ = files["day", "all"]
    tmp = tmp_path_factory.mktemp("climb")
    (tmp / "climb.toml").write_text(set_toml(("natural", "winter1991", 1000), ("up", "bovi2011/step_ascent", 300),
                                             samples=100))
    text = spec.read_text().replace('gait_set = "day.toml"', 'gait_set = "climb.toml"').replace(
        AXES3.split("[model]")[0], CLIMB_AXES)
    (tmp / "all.toml").write_text(text)
    r = run_cli("drives", tmp / "all.toml", "-o", tmp / "all.h5", "--quiet", "--top", "3")
    assert r.exit_code == 0, r.output
    return tmp, text.replace(KEEP["all"], ""), tmp / "all.h5"


@pytest.mark.parametrize("over", ["worst", "up"])
def test_an_optimum_of_the_worst_or_one_condition_is_a_filter_of_every_design(climb, run_cli, over):
    """[objective] over = "worst" (or a condition's name) over catalog drives: each stored optimum is the
    design of least energy per stride in its worst condition (in that condition), among those feasible
    all day, exactly the full file's; best ranks the drives by it, and refine refuses such a file."""
    tmp, text, full = climb
    (tmp / f"{over}.toml").write_text(text + f'[objective]\nover = "{over}"\n')
    path = tmp / f"{over}.h5"
    r = run_cli("drives", tmp / f"{over}.toml", "-o", path, "--quiet", "--top", "3")
    assert r.exit_code == 0, r.output
    ds = aj.open_dataset(full)
    D, S = ds.sizes["drive"], ds.sizes["ratio"]
    per = ds.E_elec_J.values.reshape(ds.sizes["condition"], D, S, -1)
    value = per.max(axis=0) if over == "worst" else per[list(ds.condition.values).index(over)]
    ok = ds.feasible_all.values.astype(bool).reshape(D, S, -1)
    least = np.where(ok, value, np.inf)
    want = np.where(np.isfinite(least).any(-1), np.argmin(least, -1), -1)
    red = aj.open_dataset(path)
    name = "E_elec_J_worst" if over == "worst" else f"E_elec_J@{over}"
    assert json.loads(red.attrs["meta"])["objective"] == name
    np.testing.assert_array_equal(red.best_config.values, want)
    day = np.argmin(np.where(ok, ds.E_elec_weighted_J.values.reshape(D, S, -1), np.inf), -1)
    assert (day != want)[want >= 0].any()  # another optimum than the day's energy's
    b = aj.best(path, top=3)
    assert b.by == name and [r[name] for r in b.rows] == sorted(r[name] for r in b.rows)
    assert b.rows[0][name] == pytest.approx(float(np.min(least)), rel=1e-9)
    assert "(the sweep's objective)" in b.recommendation
    r = run_cli("refine", path, "--no-store")
    assert r.one_line_error("cube", "refine minimizes the day's energy"), r.output
    r = run_cli("best", path, "--top", "2")
    assert r.exit_code == 0 and f"best 2 drives by {name}" in r.output, r.output
    if over == "up":  # the drives' table shows what ranks them
        page = aj.report(path, tmp / "report").html.read_text()
        assert "The best 5 drives by electrical energy per stride, in up [J]" in page and "in up<br>[J]" in page


@pytest.mark.parametrize("cond", CONDITIONS)
def test_the_answers_read_every_design(files, run_cli, tmp_path, cond):
    spec, path = files[cond, "all"]
    ds, (ok, e, m) = _per_cell(path)
    res = aj.best(path)
    low = res.answers["lowest_energy"]
    energy = "E_elec_weighted_J" if cond == "day" else "E_elec_J"
    assert low[energy] == pytest.approx(np.min(np.where(ok, e, np.inf)), rel=1e-12)
    assert res.kept == "all" and len(res.rows) == len({r["drive"] for r in res.rows})
    r = run_cli("best", path, "--top", "2")
    assert r.exit_code == 0 and f"{int(ok.sum())} feasible stored designs (every design swept)" in r.output, r.output
    # the front of every stored design on (energy, mass): the brute force over every drive and design
    out = tmp_path / "p.json"
    r = run_cli("pareto", path, "--json", out, "--no-store")
    assert r.exit_code == 0 and "stored designs (every design swept)" in r.output, r.output
    flat = np.flatnonzero(ok.reshape(-1))
    want = {int(flat[i]) for i in front(np.ones(len(flat), bool), e.reshape(-1)[flat], m.reshape(-1)[flat])}
    assert {x["flat_index"] for x in json.loads(out.read_text())["designs"]} == want
    r = run_cli("report", path, "-o", tmp_path / "r")
    assert r.exit_code == 0, r.output
    page = (tmp_path / "r" / "index.html").read_text()
    assert "every design (nothing reduced)" in page and "(every design swept)" in page


def test_the_best_for_one_condition_is_read_from_every_design(files, run_cli):
    """best --condition on a day's file of every design reads the condition's stored metrics (no sweep):
    the same drive and design as the drive engine sweeping the argmin file's drives over that condition
    alone, and the least stored E_elec of the designs feasible there."""
    _, path = files["day", "all"]
    _, argmin = files["day", "argmin"]
    got = aj.best(path, condition="slow").condition
    swept = aj.best(argmin, condition="slow").condition
    assert got["stored"] and not swept["stored"]
    keys = ("drive", "stage_ratio", "k_s", "k_p", "theta_eq_deg")
    assert {k: got["best"][k] for k in keys} == {k: swept["best"][k] for k in keys}
    ds = aj.open_dataset(path)
    c = list(ds.condition.values).index("slow")
    e = np.where(ds["feasible"].values[c], ds["E_elec_J"].values[c], np.inf)
    assert got["best"]["alone"]["E_elec_J"] == pytest.approx(float(np.min(e)), rel=1e-5)
    r = run_cli("best", path, "--condition", "slow")
    assert r.exit_code == 0 and "(read from the file's every design in slow)" in r.output, r.output


@pytest.mark.parametrize("keep", ["ks", "kpth_front"])
def test_the_answers_read_a_file_that_keeps_spring_axes(files, run_cli, tmp_path, keep):
    """``best``, ``pareto`` and ``report`` on a file with kept spring dims: the same best drives as the
    file reduced over every spring axis (the best of a drive's optima over the kept values is its best)."""
    _, path = files["gait", keep]
    _, whole = files["gait", "argmin" if keep == "ks" else "front"]
    a, b = aj.best(path, top=4), aj.best(whole, top=4)
    design = lambda r: (r["drive"], r["stage_ratio"], r["k_s"], r["k_p"], r["theta_eq_deg"])  # noqa: E731
    assert [design(r) for r in a.rows] == [design(r) for r in b.rows] and a.recommendation == b.recommendation
    assert "(drive, stage ratio, k_" in a.stored
    r = run_cli("pareto", path, "--no-store")
    assert r.exit_code == 0 and "(drive, stage ratio, k_" in r.output, r.output
    r = run_cli("report", path, "-o", tmp_path / "r")
    assert r.exit_code == 0, r.output
    # in memory (drives without -o): the same best drives as the file's
    spec, _ = files["gait", keep]
    r = run_cli("drives", spec, "--top", "3", "--quiet")
    assert r.exit_code == 0, r.output
    lines = [x.split()[0] for x in r.output.splitlines() if x.startswith("  CU_")]
    assert lines == [x["drive"] for x in b.rows[:3]]


def test_a_file_of_every_design_resumes_only_as_one(files, run_cli, tmp_path):
    """The reduction is part of the file's identity: an argmin spec does not resume it."""
    spec, path = files["gait", "all"]
    argmin_spec, _ = files["gait", "argmin"]
    out = tmp_path / "f.h5"
    out.write_bytes(path.read_bytes())
    r = run_cli("drives", argmin_spec, "-o", out, "--quiet")
    assert r.exit_code == 2 and "keep" in r.output, r.output
    assert out.read_bytes() == path.read_bytes()


@pytest.mark.parametrize("top, table, args, field", [
    ("", '[reduce]\naxes = []\nkeep = ["front", "E_elec_J", "actuator_mass_kg"]\n', ["-o", "x.h5"], "reduce.keep"),
    ("max_energy_J = 30\n", "[reduce]\naxes = []\n", ["-o", "x.h5"], "max_energy_J"),
    ("", "[reduce]\naxes = []\n", [], "--output"),
    ("", "[reduce]\naxes = []\n", ["-o", "x.h5", "--max-energy", "30"], "--max-energy"),
    ("", '[reduce]\naxes = ["k_p", "stage_ratio"]\n', ["-o", "x.h5"], "reduce.axes"),
])
def test_what_does_not_apply_to_every_design_is_one_line(files, run_cli, tmp_path, top, table, args, field):
    spec, _ = files["gait", "argmin"]
    bad = tmp_path / "bad.toml"
    bad.write_text(top + spec.read_text() + table)
    r = run_cli("drives", bad, *[str(tmp_path / a) if a.endswith(".h5") else a for a in args], "--quiet")
    assert r.exit_code == 2 and r.output.startswith(f"error: {field}:") and r.output.count("\n") == 1, r.output
    assert not (tmp_path / "x.h5").exists()


@pytest.mark.parametrize("cond", ["gait", "day"])
def test_nothing_feasible_ranks_every_stored_design(tmp_path, run_cli, monkeypatch, cond):
    """Where no design is feasible, a file of every design lists the least overloaded from its stored ratios
    (every design, none evaluated again): the brute force's over them, largest ratio (over the conditions)
    first."""
    (tmp_path / "cat").mkdir()
    cat_dir = folder(tmp_path / "cat", MOTORS3, GEARS3, COMPAT3)
    (tmp_path / "day.toml").write_text(SET)
    spec = tmp_path / "s.toml"
    spec.write_text(f'catalog = "{cat_dir}"\nmotor_filter = "mass_kg <= 1"\n' + CONDITIONS[cond] + KEEP["all"]
                    + AXES3.replace("u_max = 60.0", "u_max = 2.0"))  # no drive reaches its speed on 2 V
    path = tmp_path / "none.h5"
    assert run_cli("drives", spec, "-o", path, "--quiet").exit_code == 0

    def evaluated_again(*a, **k):
        raise AssertionError("the stored ratios are read, not evaluated again")

    monkeypatch.setattr(drive_sweep, "block_cells", evaluated_again)
    res = aj.best(path)
    ds = aj.open_dataset(path)
    D, S = ds.sizes["drive"], ds.sizes["ratio"]
    limits = ("speed_ratio", "rms_torque_ratio", "peak_current_ratio", "voltage_ratio", "gearbox_torque_ratio",
              "gearbox_peak_torque_ratio")
    lead = ds["speed_ratio"].shape[:ds["speed_ratio"].dims.index("ratio") + 1]
    worst = np.max([np.nan_to_num(ds[k].values.reshape(lead + (-1,)), nan=np.inf) for k in limits], axis=0)
    if cond == "day":
        worst = worst.max(axis=0)
    assert not ds["feasible_all" if cond == "day" else "feasible"].values.any()
    want = np.sort(worst, axis=None)[:len(res.closest)]
    assert [r["worst_ratio"] for r in res.closest] == pytest.approx(want.tolist(), rel=1e-12)
    assert res.closest_note == f"every one of the {D * S * 27:,} designs swept"

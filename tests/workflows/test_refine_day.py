"""``refine`` on drive files over a gait set (a day), kept as argmin or as fronts: each drive fixed, its
stage ratio and springs refined for the day's energy within the file's axes, every condition's limits
rechecked in float64 by the model itself."""

import json
import math

import numpy as np
import pytest

import ankle_jax as aj
from ankle_jax.engine import refinement as rf
from ankle_jax.physics import gaitset, model
from ankle_jax.store import dataset as store

from catalogs import COMPAT3, GEARS3, MOTORS3, folder
from gaitsets import set_toml

#: A light day and a rare heavy one: the heavy condition's limits bind where the day's energy is least.
SET = set_toml(("natural", "winter1991", 1000), ("heavy", "winter1991", 50, {"mass": 100}), samples=100)
SPEC = """[conditions]
gait_set = "{set}"
mass = 80
{keep}[axes]
stage_ratio = [1.0, 2.5, 6.0, 15.0]
k_s = [250.0, "inf"]
k_p = [0.0, 150.0, 350.0]
theta_eq_deg = [-4.0, 0.0, 4.0]
[model]
driver_current = 40.0
u_max = 60.0
"""
FRONT = '[reduce]\nkeep = ["front", "E_elec_J", "actuator_mass_kg"]\n'
#: The optimizer's settings of every refine here (one compilation for all: the same shapes and options).
OPTS = rf.RefineOptions(rounds=2, steps=10)


@pytest.fixture(scope="module")
def day_files(tmp_path_factory, run_cli):
    tmp = tmp_path_factory.mktemp("refineday")
    (tmp / "cat").mkdir()
    cat = folder(tmp / "cat", MOTORS3, GEARS3, COMPAT3)
    (tmp / "day.toml").write_text(SET)
    out = {}
    one_gait = SPEC.replace('[conditions]\ngait_set = "{set}"\nmass = 80\n', '[gait]\nsamples = 100\n')
    for kind, keep in (("argmin", ""), ("front", FRONT), ("front_one_gait", FRONT)):
        spec = tmp / f"{kind}.toml"
        text = one_gait if kind == "front_one_gait" else SPEC
        spec.write_text(f'catalog = "{cat}"\n' + text.format(set=tmp / "day.toml", keep=keep))
        out[kind] = tmp / f"{kind}.h5"
        r = run_cli("drives", spec, "-o", out[kind], "--quiet")
        assert r.exit_code == 0, r.output
    return out


def _stored_day_energy(path, row) -> float:
    """The file's own E_elec_weighted_J at the refined row's start cell."""
    ds = store.open_dataset(path, variables=["E_elec_weighted_J"])
    d = list(ds.drive.values).index(row["drive"])
    s = list(ds.ratio.values).index(row["start"]["stage_ratio"])
    at = (d, s) + ((row["start"]["front_point"],) if "front_point" in row["start"] else ())
    return float(ds["E_elec_weighted_J"].values[at])


def _check_rows(path, rows):
    """Every refined design feasible in every condition by ``model.evaluate_drive`` (float64), its day's
    energy what is reported and no more than the stored cell's, its stage ratio and springs on the file's axes."""
    cat, gs, opts = store.drive_catalog(path), store.gait(path), store.options(store.meta(path))
    ds = store.open_dataset(path, variables=[])
    span = {k: (np.nanmin(ds[f"spring_{k}"].values), np.nanmax(ds[f"spring_{k}"].values))
            for k in ("k_s", "k_p", "theta_eq_deg")}
    assert rows and all(r["feasible"] for r in rows)
    for r in rows:
        x = {k: float(v) if k in ("k_s", "k_p", "theta_eq_deg") else v for k, v in r["refined"].items()}  # JSON: "inf"
        assert r["start_value"] == _stored_day_energy(path, r)
        assert r["value"] <= r["start_value"] and r["improvement"] == pytest.approx(1 - r["value"] / r["start_value"])
        assert ds.ratio.values.min() <= x["stage_ratio"] <= ds.ratio.values.max()
        for k, (lo, hi) in span.items():
            assert lo <= x[k] <= hi, k
        if math.isinf(float(r["start"]["k_s"])):  # a spring the design does not have stays absent
            assert math.isinf(x["k_s"])
        if r["start"]["k_p"] == 0:
            assert x["k_p"] == 0 and x["theta_eq_deg"] == r["start"]["theta_eq_deg"]
        m, g = cat.drive(x["motor"], x["gearbox"])
        design = model.Design.make(float(g.gearbox_ratio) * x["stage_ratio"], k_s=x["k_s"], k_p=x["k_p"],
                                   theta_eq_deg=x["theta_eq_deg"])
        day = 0.0
        for c in gs.conditions:
            met, _ = model.evaluate_drive(design, m, g, c.gait, opts)
            assert bool(met.feasible), (r["drive"], c.name)
            day += c.weight * float(met.E_elec_J)
        assert day == pytest.approx(r["value"], rel=1e-9)
        assert r["binding_condition"] in gs.names and set(x["conditions"]) == set(gs.names)
    assert any(r["improvement"] > 1e-3 for r in rows)  # the stored grid is not already the optimum


def test_refine_a_day_file_lowers_the_days_energy_and_holds_every_condition(day_files):
    path = day_files["argmin"]
    rows = aj.refine_cube(path, top=2, options=OPTS, iterations=30)
    assert [r["drive"] for r in rows] == [r["drive"] for r in aj.best(path, top=2).rows]
    _check_rows(path, rows)


def test_refine_a_day_file_that_keeps_fronts(day_files, run_cli, tmp_path):
    path = day_files["front"]
    out = tmp_path / "r.json"
    r = run_cli("refine", path, "--top", "2", "--rounds", OPTS.rounds, "--steps", OPTS.steps, "--json", out)
    assert r.exit_code == 0, r.output
    assert "Wh/day" in r.output and "binding" in r.output and "improvement" in r.output
    doc = json.loads(out.read_text())
    assert doc["objective"] == "E_elec_weighted_J"
    _check_rows(path, doc["refined"])


def test_a_condition_that_binds_keeps_the_refined_design_feasible(day_files):
    """Refined with only the light condition's limits, a drive's design breaks the heavy condition's;
    refined over the day it does not, and the heavy condition is what binds it."""
    path = day_files["argmin"]
    cat, gs, opts = store.drive_catalog(path), store.gait(path), store.options(store.meta(path))
    pairs = [("CU_A", "CU_G10"), ("CU_A", "CU_G35")]
    ds = store.open_dataset(path, variables=["E_elec_weighted_J", "feasible_all", "n", "k_s", "k_p", "theta_eq_deg"])
    cells = []
    for m, g in pairs:  # each drive's best stored cell
        d = list(ds.drive.values).index(f"{m}+{g}")
        s = int(np.argmin(np.where(ds.feasible_all.values[d], ds.E_elec_weighted_J.values[d], np.inf)))
        cells.append({k: float(ds[k].values[d, s]) for k in ("n", "k_s", "k_p", "theta_eq_deg")})
    motors, gearing = cat.drives(pairs)
    starts = model.Design.make(np.array([c["n"] for c in cells]),
                               **{k: np.array([c[k] for c in cells]) for k in ("k_s", "k_p", "theta_eq_deg")})
    boxes = [rf.Bounds(n=(r_g * 1.0, r_g * 15.0), k_s=(250.0, math.inf), k_p=(0.0, 350.0), theta_eq_deg=(-4.0, 4.0))
             for r_g in gearing.gearbox_ratio]
    free = np.array([[True, math.isfinite(c["k_s"]), c["k_p"] > 0, c["k_p"] > 0] for c in cells])
    light = gs.conditions[0]
    # the light condition twice: the same shapes as the day (one compilation), only its limits
    light_only = gaitset.GaitSet((light, gaitset.Condition(light.gait, "light_again", 50.0)), source=gs.source,
                                 sha256=gs.sha256)
    out = {}
    for name, g in (("day", gs), ("light", light_only)):
        res = rf.refine(starts, motors, g, OPTS, free=free, objective="E_elec_J", bounds=boxes, model_options=opts,
                        gearing=gearing, search=30)
        assert res.feasible.all() and (res.objective <= res.start_objective).all()
        out[name] = []
        for i, (mk, gk) in enumerate(pairs):
            m, gb = cat.drive(mk, gk)
            design = model.Design.make(res.design["n"][i], k_s=res.design["k_s"][i], k_p=res.design["k_p"][i],
                                       theta_eq_deg=res.design["theta_eq_deg"][i])
            out[name].append(gaitset.evaluate_set(design, m, gs, opts, gearing=gb))
    heavy = gs.names[1]
    broken = [i for i, s in enumerate(out["light"]) if not s.conditions[heavy]["feasible"]]
    assert broken  # the premise: the light condition's optimum breaks the heavy one's limit
    for i in broken:
        s = out["day"][i]
        assert s.feasible and s.binding_condition == heavy
        assert s.conditions[heavy][s.binding_constraint] > 0.99  # the heavy limit is what stops it


def test_flags_that_do_not_apply_to_a_day_file_are_refused(day_files, run_cli):
    path = day_files["argmin"]
    for args, words in ((["--integer-n"], ["--integer-n", "does not apply"]),
                        (["--weights", "E_elec_J=1"], ["--weights", "does not apply"]),
                        (["--objective", "actuator_mass_kg"], ["--objective", "day's energy"]),
                        (["--bounds", "n=50:800"], ["--bounds", "stage ratio stays within the file's"])):
        r = run_cli("refine", path, *args)
        assert r.one_line_error(*words), (args, r.output)


def test_a_design_that_fails_the_recheck_is_reported_and_not_claimed(day_files, monkeypatch, run_cli):
    """Should the refinement hand back a design that breaks a limit, the float64 recheck reports it
    infeasible: no value, no improvement, the stored design standing."""
    from ankle_jax.workflows import _refine

    real = rf.refine

    def overloaded(*args, **kw):  # a 5000 N·m/rad parallel spring more: far over every drive's torque
        res = real(*args, **kw)
        return res._replace(design={**res.design, "k_p": res.design["k_p"] + 5000.0})

    monkeypatch.setattr(_refine.rf, "refine", overloaded)
    path = day_files["argmin"]
    rows = aj.refine_cube(path, top=2, options=OPTS, iterations=30)
    assert rows and not any(r["feasible"] for r in rows)
    assert all(r["value"] is None and r["improvement"] is None and r["refined"]["feasible"] == 0.0 for r in rows)
    r = run_cli("refine", path, "--top", "2", "--rounds", OPTS.rounds, "--steps", OPTS.steps)
    assert r.exit_code == 0 and r.output.count("not claimed") == 2 and "INFEASIBLE" in r.output, r.output


def test_refine_a_one_gait_file_that_keeps_fronts(day_files, run_cli, tmp_path):
    """Over one gait a front file is refined from each drive's best front point (the optimizer, then the
    pattern search), as over a day."""
    path = day_files["front_one_gait"]
    out = tmp_path / "r.json"
    r = run_cli("refine", path, "--top", "2", "--json", out)
    assert r.exit_code == 0, r.output
    rows = json.loads(out.read_text())["refined"]
    cat, gait, opts = store.drive_catalog(path), store.gait(path), store.options(store.meta(path))
    ds = store.open_dataset(path, variables=["E_elec_J"])
    assert len(rows) == 2
    for row in rows:
        x, start = row["refined"], row["start"]
        d, s = list(ds.drive.values).index(row["drive"]), list(ds.ratio.values).index(start["stage_ratio"])
        # over one gait the start is the stored cell re-evaluated (to the last digits)
        assert row["start_value"] == pytest.approx(float(ds.E_elec_J.values[d, s, start["front_point"]]), rel=1e-12)
        assert row["value"] <= row["start_value"]
        m, g = cat.drive(x["motor"], x["gearbox"])
        met, _ = model.evaluate_drive(model.Design.make(float(g.gearbox_ratio) * x["stage_ratio"], k_s=float(x["k_s"]),
                                                        k_p=x["k_p"], theta_eq_deg=x["theta_eq_deg"]), m, g, gait, opts)
        assert bool(met.feasible) and float(met.E_elec_J) == pytest.approx(row["value"], rel=1e-12)
    r = run_cli("refine", path, "--bounds", "n=50:800")  # a drive's n follows its stage ratio
    assert r.one_line_error("--bounds", "n does not apply to a drive file")

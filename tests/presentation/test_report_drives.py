"""``ankle-jax report`` on drive files: over one gait (argmin kept) and over a 2-condition set (fronts
kept), and where nothing is feasible; the page's sections follow the file, its values are
``drive_best``'s and ``drive_pareto``'s, its figures are labelled from the registry, and it renders
in headless Chromium without a console error."""

import json
import re
import shutil
from pathlib import Path

import h5py
import numpy as np
import pytest

import ankle_jax as aj
from ankle_jax import quantities, workflows
from ankle_jax.present import plots
from ankle_jax.present.report_html import _fmt
from ankle_jax.store import dataset as store
from browser import check_page, chromium_or_skip
from catalogs import COMPAT3, GEARS3, MOTORS3, folder
from gaitsets import MINE_AND_NATURAL

ROOT = Path(__file__).resolve().parents[2]
WINTER = ROOT / "data" / "winter1991_natural_cadence_ankle.csv"
SPEC = """catalog = "{cat}"
pairs = [["CU_A", "CU_G35"], ["CU_C", "CU_G10"], ["CU_C", "CU_G35"]]
[axes]
stage_ratio = {{logspace = [1, 10, 6]}}
k_s = [400.0, "inf"]
k_p = [0.0, 200.0, 400.0]
{gait}
[model]
driver_current = 40.0
u_max = {u_max}
"""
ONE = '[gait]\nsource = "{csv}"\nstride_time = 1.1396\nsamples = 100\n'
SET = MINE_AND_NATURAL
DAY = '[conditions]\ngait_set = "{set}"\n[reduce]\nkeep = ["front", "E_elec_J", "actuator_mass_kg"]\n'


@pytest.fixture(scope="module")
def files(tmp_path_factory, run_cli):
    """Drive files over one gait and over the set, feasible (u_max 60 V) and not (u_max 2 V), and their
    reports (made by the command)."""
    d = tmp_path_factory.mktemp("drive_reports")
    csv = d / "mine.csv"
    shutil.copy(WINTER, csv)
    folder(d, MOTORS3, GEARS3, COMPAT3)
    (d / "set.toml").write_text(SET.format(csv=csv))
    out = {}
    for name, gait, u_max in (("one", ONE.format(csv=csv), 60.0), ("day", DAY.format(set=d / "set.toml"), 60.0),
                              ("none", ONE.format(csv=csv), 2.0), ("none_day", DAY.format(set=d / "set.toml"), 2.0)):
        spec = d / f"{name}.toml"
        spec.write_text(SPEC.format(cat=d, gait=gait, u_max=u_max))
        r = run_cli("drives", spec, "-o", d / f"{name}.h5", "--quiet")
        assert (d / f"{name}.h5").is_file(), r.output
        if name != "none":  # its contents only (a page takes seconds of drawing; none_day's is the page)
            r = run_cli("report", d / f"{name}.h5", "-o", d / f"rep_{name}")
            assert r.exit_code == 0 and r.lines[-1].startswith("wrote "), r.output
        out[name] = (d / f"{name}.h5", d / f"rep_{name}")
    return out


def _page(files, name) -> str:
    return (files[name][1] / "index.html").read_text(encoding="utf-8")


def _rows(page: str, cls: str) -> list[list[str]]:
    """The body cells of the table of class ``cls``, row by row."""
    body = re.search(rf"<table class='{cls}'>.*?<tbody>(.*?)</tbody>", page, re.S).group(1)
    return [re.findall(r"<td>(.*?)</td>", tr) for tr in re.findall(r"<tr>(.*?)</tr>", body)]


def _local_files(page: str, outdir: Path) -> None:
    refs = re.findall(r'(?:src|href)="([^"]+)"', page)
    assert refs
    for ref in refs:
        assert "/" not in ref and ":" not in ref and (outdir / ref).is_file(), ref


def test_one_gait_page_holds_the_sweep_the_answers_the_front_and_the_curves(files):
    path, out = files["one"]
    page = _page(files, "one")
    for section in ("What was swept", "Answers (best)", "Pareto front (", "Figures of the lowest-energy design"):
        assert section in page, section
    assert "Binding map" not in page and "Conditions of the day" not in page and "Nothing is feasible" not in page
    assert "3 drives from 2 motors and 2 gearboxes (3 explicit (motor, gearbox) pairs)" in page
    assert "6 values: 1, 1.585, 2.512, 3.981, 6.31, 10" in page and "75 kg" in page and "J per stride" in page
    best = workflows.drive_best(path)
    rows = {r[0]: r for r in _rows(page, "answers")}
    assert set(rows) == {"lowest energy", "lightest feasible"}
    for key, label in (("lowest_energy", "lowest energy"), ("lightest", "lightest feasible")):
        a = best.answers[key]
        assert rows[label][1:4] == [a["drive"], _fmt(a["stage_ratio"]), _fmt(a["n"])]
        assert _fmt(a["E_elec_J"]) in rows[label] and _fmt(a["actuator_mass_kg"]) in rows[label]
    assert f"Recommendation:</strong> {best.recommendation}" in page  # best's own paragraph
    assert f"{best.answers['lowest_energy']['E_elec_J']:.4g} J per stride" in best.recommendation
    front = workflows.drive_pareto(path)
    got = _rows(page, "front")
    assert len(got) == len(front["designs"]) > 0
    assert [r[0] for r in got] == [d["drive"] for d in front["designs"]]
    assert [r[-4] for r in got] == [_fmt(d["E_elec_J"]) for d in front["designs"]]  # then mass, kg_more, price
    assert [r[-1] for r in got] == [_fmt(d["energy_saved_per_kg"]) for d in front["designs"]]
    # headers and figure axes from the registry, never raw names such as "E_elec_J [J]"
    assert "E_elec_J [J]" not in page and "electrical energy per stride<br>[J]" in page
    names = tuple(front["objectives"])
    fig = plots.pareto_front(np.asarray([[d[n] for n in names] for d in front["designs"]]), names)
    assert fig.axes[0].get_xlabel() == quantities.axis_label("E_elec_J") == "electrical energy per stride [J]"
    assert fig.axes[0].get_ylabel() == "motor + gearbox + spring mass [kg]"
    _local_files(page, out)
    assert {p.name for p in out.iterdir()} == {"index.html", *(f"{s}.{e}" for s in ("pareto", "curves")
                                                              for e in ("png", "pdf"))}
    assert str(path.parent) not in page


def test_the_selection_is_read_from_either_spelling_of_the_spec(files):
    from ankle_jax.workflows._report import _drive_swept as _swept

    path = files["one"][0]
    ds, meta, gait = store.open_dataset(path, variables=[]), store.meta(path), store.gait(path)
    pairs = meta["spec"].pop("pairs")
    assert _swept(ds, meta, gait)["selection"] == "every compatible pair"
    meta["spec"]["drives"] = {"pairs": pairs}  # a sweep spec's [drives] table
    assert _swept(ds, meta, gait)["selection"] == "3 explicit (motor, gearbox) pairs"
    meta["spec"]["drives"], meta["motor_filter"] = {}, "mass_kg <= 0.5"
    assert _swept(ds, meta, gait)["selection"] == "every compatible pair passing the motor filter 'mass_kg <= 0.5'"


def test_day_page_holds_the_conditions_the_days_answers_and_the_binding_map(files):
    path, out = files["day"]
    page = _page(files, "day")
    for section in ("What was swept", "Conditions of the day", "Answers (best)", "Pareto front (", "Binding map",
                    "Figures of the lowest-energy design for the day"):
        assert section in page, section
    conds = _rows(page, "facts")[-2:]
    assert [c[:3] for c in conds] == [["mine", "500", "1.14"], ["nat", "1000", "1.101"]]
    best = workflows.drive_best(path)
    rows = {r[0]: r for r in _rows(page, "answers")}
    assert set(rows) == {"lowest energy", "lightest feasible", "least system mass (actuator + the day&#x27;s battery)"}
    for key, r in zip(("lowest_energy", "lightest", "least_system_mass"), rows.values()):
        a = best.answers[key]
        assert r[1] == a["drive"] and _fmt(a["E_elec_weighted_J"]) in r and _fmt(a["system_mass_kg"]) in r
        assert f"{a['binding_condition']} ({a['binding_constraint']})" in r
    front = workflows.drive_pareto(path)
    got = _rows(page, "front")
    assert [r[-4] for r in got] == [_fmt(d["E_elec_weighted_J"]) for d in front["designs"]]
    assert [r[-1] for r in got] == [_fmt(d["energy_saved_per_kg"] / 3600) for d in front["designs"]]  # Wh/day/kg
    # the binding map: the stored binding condition of the feasible cells, counted in all and per drive
    ds = store.open_dataset(path, variables=["binding_condition", "feasible_all"])
    ok, bc = ds["feasible_all"].values.astype(bool), ds["binding_condition"].values
    table = _rows(page, "binding")
    assert table[0] == ["all feasible cells", *(str(int(np.sum(bc[ok] == i))) for i in range(2)), str(int(ok.sum()))]
    for r in table[1:]:
        d = list(ds.drive.values).index(r[0])
        assert r[1:3] == [str(int(np.sum(bc[d][ok[d]] == i))) for i in range(2)]
    rc = workflows.drive_report_contents(path)
    assert rc.curves["conditions"] == ["mine", "nat"]  # one line per condition
    assert rc.recommended == best.answers["lowest_energy"]
    _local_files(page, out)
    assert (out / "binding.png").is_file() and (out / "curves.pdf").is_file()


@pytest.mark.parametrize("name", ["none", "none_day"])
def test_nothing_feasible_says_so_and_shows_the_least_overloaded(files, name):
    path, out = files[name]
    rc = workflows.drive_report_contents(path)
    assert rc.best is None and rc.front is None and rc.recommended_as == "least overloaded"
    assert rc.closest_note == "every one of the 108 designs swept"
    worst = [r["worst_ratio"] for r in rc.closest]
    assert len(worst) == 5 and worst == sorted(worst) and worst[0] > 1
    for r in rc.closest:  # the largest limit ratio of its float64 re-evaluation (every condition's over a set)
        per = r["conditions"].values() if name == "none_day" else [r]
        ratios = [c[k] for c in per for k in (*quantities.CONSTRAINTS, "gearbox_torque_ratio",
                                              "gearbox_peak_torque_ratio")]
        assert r["worst_ratio"] == pytest.approx(max(ratios), rel=1e-12) and r["feasible"] == 0.0
    assert rc.curves is not None and rc.recommended == rc.closest[0]
    if name == "none_day":
        page = _page(files, name)
        assert "Nothing is feasible" in page and "Recommendation:</strong> none: no design is feasible" in page
        assert "Answers (best)" not in page and "Pareto front (" not in page and "Binding map" not in page
        assert "every one of the 108 designs swept" in page
        assert "Figures of the least overloaded design (not feasible)" in page
        rows = _rows(page, "closest")
        assert [row[6] for row in rows] == [_fmt(w) for w in worst]
        assert [row[8] for row in rows] == [r["binding_condition"] for r in rc.closest]
        _local_files(page, out)


@pytest.mark.parametrize("name", ["none", "none_day"])
def test_best_on_a_drive_file_with_nothing_feasible_answers_the_least_overloaded(files, name, run_cli, tmp_path):
    """As on a grid or a set cube: not an error, the least overloaded designs, said to be infeasible."""
    path = files[name][0]
    out = tmp_path / "b.json"
    r = run_cli("best", path, "--json", out)
    assert r.exit_code == 0, r.output
    assert "none feasible; the least overloaded" in r.output and "every one of the 108 designs swept" in r.output
    doc = json.loads(out.read_text())["drive_files"][0]  # the report's least overloaded (checked above) are these
    worst = [c["worst_ratio"] for c in doc["closest"]]
    assert len(worst) == 5 and worst == sorted(worst) and worst[0] > 1
    assert all(c["feasible"] == 0.0 for c in doc["closest"])
    assert doc["rows"] == [] and doc["feasible_cells"] == 0
    r = run_cli("best", path, "--max-energy", "1")
    assert r.one_line_error("--max-energy", "no feasible design"), r.output
    r = run_cli("refine", path)  # nothing to start from: one line, no traceback, nothing stored
    assert r.one_line_error("cube", "no feasible stored design to start from"), r.output
    assert "refined" not in h5py.File(path, "r")


def test_least_overloaded_of_a_sample_says_so(files, monkeypatch):
    from ankle_jax.workflows import _best

    monkeypatch.setattr(_best, "OVERLOADED_BUDGET", 50)
    rc = workflows.drive_report_contents(files["none"][0])
    assert rc.closest_note == "an even sample of 36 of the 108 designs swept (one in 3)"
    assert len(rc.closest) == 5


def test_flags_that_do_not_fit_a_drive_file_are_one_line(files, run_cli, tmp_path):
    day, one = files["day"][0], files["one"][0]
    r = run_cli("report", day, "-o", tmp_path / "a", "--objectives", "E_elec_J,actuator_mass_kg")
    assert r.one_line_error("--objectives", "unknown objective 'E_elec_J' for a drive file"), r.output
    r = run_cli("report", files["none"][0], "-o", tmp_path / "b", "--objectives", "E_elec_J,bogus")
    assert r.one_line_error("--objectives", "bogus"), r.output
    assert not (tmp_path / "a").exists() and not (tmp_path / "b").exists()
    # the flags that apply: the front's objectives and the drives listed
    rc = workflows.drive_report_contents(one, objectives="E_elec_J,P_elec_peak_W", top=2)
    assert rc.objectives == ("E_elec_J", "P_elec_peak_W") and len(rc.best.rows) == 2
    assert rc.front == workflows.drive_pareto(one, "E_elec_J,P_elec_peak_W")
    with pytest.raises(aj.InputError, match="top"):
        aj.report(one, tmp_path / "d", top=0)
    assert not (tmp_path / "d").exists()


def test_drive_reports_render_in_chromium(files, tmp_path):
    binary = chromium_or_skip()
    for name in ("day", "none_day"):
        state = check_page(binary, files[name][1] / "index.html", screenshot=tmp_path / f"{name}.png")
        assert state["h1"] == ["ankle-jax drive report"]
        assert state["images"] and not state["broken_images"], state["broken_images"]
        assert not state["errors"], "console errors:\n" + "\n".join(state["errors"])
        assert state["scrollWidth"] <= state["innerWidth"], name
        assert state["recommendation"].startswith("Recommendation: ")



def test_plot_takes_a_drive_file(files, run_cli, tmp_path):
    """plot pareto draws a drive file's front, plot binding a day's counts per drive; the grid flags and a
    file over one gait are refused in one line, and nothing is written."""
    day, one = files["day"][0], files["one"][0]
    r = run_cli("plot", "pareto", day, "-o", tmp_path / "front")
    assert r.exit_code == 0 and (tmp_path / "front.png").is_file(), r.output
    r = run_cli("plot", "binding", day, "-o", tmp_path / "bind")
    assert r.exit_code == 0 and (tmp_path / "bind.pdf").is_file(), r.output
    for args, words in ((("binding", day, "--x", "n"), ("--x", "does not apply to a drive file")),
                        (("binding", day, "--fix", "k_p=0"), ("--fix", "does not apply")),
                        (("binding", one), ("cube", "over one gait")),
                        (("feasibility", one), ("cube", "drive file")),
                        (("pareto", files["none"][0]), ("cube", "no feasible design"))):
        r = run_cli("plot", *args, "-o", tmp_path / "bad")
        assert r.one_line_error(*words), r.output
    assert not (tmp_path / "bad.png").exists()


"""The report: all figures and an HTML page that references only files it wrote."""

import re
from html.parser import HTMLParser

import numpy as np
import pytest

import ankle_jax as aj


class Refs(HTMLParser):
    def __init__(self):
        super().__init__()
        self.refs = []

    def handle_starttag(self, tag, attrs):
        for k, v in attrs:
            if k in ("src", "href", "data", "poster", "srcset"):
                self.refs.append(v)


def test_report_writes_figures_and_self_contained_html(pea_cube, tmp_path):
    out = tmp_path / "rep"
    res = aj.report(pea_cube, out, objectives="E_elec_J,P_elec_peak_W")
    written = {p.name for p in out.iterdir()}
    assert res.html == out / "index.html" and {p.name for p in res.files} == written
    for stem in ("feasibility", "pareto", "power", "efficiency", "torque_angle"):
        assert f"{stem}.png" in written and f"{stem}.pdf" in written
    page = (out / "index.html").read_text()
    p = Refs()
    p.feed(page)
    assert len(p.refs) >= 10
    for ref in p.refs:
        assert "/" not in ref and ":" not in ref, f"non-local reference {ref!r}"
        assert ref in written, f"{ref} was not written by the report"
    assert not re.search(r"url\(", page)  # no external CSS resources
    assert str(pea_cube.parent) not in page  # the cube by name: no user directories in a report
    # the page holds the best designs and the Pareto table, matching the cube's front
    f = aj.pareto(pea_cube, ("E_elec_J", "P_elec_peak_W"), store=False)
    assert f"Pareto front ({len(f)} designs; min electrical energy per stride [J], min peak electrical power [W])" \
        in page  # the registry's words, as on every kind's page, not raw names
    assert "smallest motor with a feasible design" in page
    assert "Feasible region over n × k_p (motor, θ_eq minimized over)" in page  # symbols, not raw names
    best = f"{np.min(f.table['E_elec_J']):.4g}"
    assert best in page


def test_a_plain_reports_energy_mass_front_says_what_each_kg_buys(pea_cube, tmp_path):
    """On a front of the energy against the actuator mass the page prices each step, as pareto does (and as a
    drive file's page does): its mass above the next lighter point and the energy that saves per kg."""
    f = aj.pareto(pea_cube, ("E_elec_J", "actuator_mass_kg"), store=False)
    page = aj.report(pea_cube, tmp_path / "rep", objectives="E_elec_J,actuator_mass_kg").html.read_text()
    assert "What each kg buys" in page and "energy it saves per kg added<br>[J per stride per kg]" in page
    price = f.table["energy_saved_per_kg"]
    assert len(f) >= 2 and np.isfinite(price).sum() == len(f) - 1
    for v in price[np.isfinite(price)]:
        assert f"<td>{v:.4g}</td>" in page
    other = aj.report(pea_cube, tmp_path / "rep2", objectives="E_elec_J,P_elec_peak_W").html.read_text()
    assert "What each kg buys" not in other  # not a front against a mass


def test_report_bad_input(pea_cube, infeasible_cube, tmp_path):
    with pytest.raises(aj.InputError, match="unknown objective 'bogus'"):
        aj.report(pea_cube, tmp_path / "a", objectives="E_elec_J,bogus")
    assert not (tmp_path / "a").exists()
    # nothing feasible: the page shows the least overloaded designs instead of refusing the cube
    page = aj.report(infeasible_cube, tmp_path / "b").html.read_text()
    assert "None feasible: the least overloaded designs" in page and "no Pareto front" in page
    (tmp_path / "file").write_text("x")
    with pytest.raises(aj.InputError, match="not a directory"):
        aj.report(pea_cube, tmp_path / "file")


def test_report_creates_its_own_folder_only(pea_cube, tmp_path, run_cli):
    with pytest.raises(aj.InputError, match="does not exist") as e:
        aj.report(pea_cube, tmp_path / "a" / "b" / "c")
    assert e.value.field == "outdir" and not (tmp_path / "a").exists()
    r = run_cli("report", pea_cube, "-o", f"{tmp_path / 'x' / 'y' / 'z'}/")
    assert r.one_line_error("-o", "directory", "does not exist"), r.output
    assert not (tmp_path / "x").exists()

"""``ankle-jax report``: all figures and an HTML page that references only files it wrote."""

import re
from html.parser import HTMLParser

import numpy as np
import pytest
from click.testing import CliRunner

from ankle_jax import cube as cube_mod
from ankle_jax.cli import main

from cubes import infeasible, make


def run(*args):
    return CliRunner().invoke(main, [str(a) for a in args], catch_exceptions=False)


class Refs(HTMLParser):
    def __init__(self):
        super().__init__()
        self.refs = []

    def handle_starttag(self, tag, attrs):
        for k, v in attrs:
            if k in ("src", "href", "data", "poster", "srcset"):
                self.refs.append(v)


@pytest.fixture(scope="module")
def pea_cube(tmp_path_factory):
    return make(tmp_path_factory.mktemp("report") / "pea.h5")


def test_report_writes_figures_and_self_contained_html(pea_cube, tmp_path):
    out = tmp_path / "rep"
    before = set()
    r = run("report", pea_cube, "-o", out, "--objectives", "E_elec_J,P_elec_peak_W")
    assert r.exit_code == 0, r.output
    written = {p.name for p in out.iterdir()} - before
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
    # the page holds the best designs and the Pareto table, matching the cube's front
    with cube_mod.open(pea_cube) as c:
        from ankle_jax import pareto

        f = pareto.cube_front(c, ("E_elec_J", "P_elec_peak_W"), ("min", "min"))
    assert f"Pareto front ({len(f.index)} designs" in page
    assert "smallest motor with a feasible design" in page
    best = f"{np.min(f.values[:, 0]):.4g}"
    assert best in page


def test_report_bad_input(pea_cube, tmp_path):
    r = run("report", pea_cube, "-o", tmp_path / "a", "--objectives", "E_elec_J,bogus")
    assert r.exit_code == 2 and "unknown objective 'bogus'" in r.output
    none = infeasible(tmp_path / "none.h5")
    r = run("report", none, "-o", tmp_path / "b")
    assert r.exit_code == 2 and "no feasible design" in r.output and len(r.output.strip().splitlines()) == 1
    assert not (tmp_path / "b").exists()
    for args in (("plot", "feasibility", none), ("plot", "pareto", none)):  # the plots say so too
        r = run(*args, "-o", tmp_path / "fig")
        assert r.exit_code == 2 and "no feasible design" in r.output and len(r.output.strip().splitlines()) == 1
    assert not (tmp_path / "fig.png").exists()
    (tmp_path / "file").write_text("x")
    r = run("report", pea_cube, "-o", tmp_path / "file")
    assert r.exit_code == 2 and "not a directory" in r.output

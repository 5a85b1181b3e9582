"""``ankle-jax explore``'s page driven in headless Chromium over the DevTools Protocol.

``check_explore`` opens a page and checks what a user does with it: no console error and no
network request while it loads and is used; the number of points drawn equals the number the
page states; a brush dragged with the mouse along one parallel-coordinates axis changes the
count of selected designs in the other views; a click on a point fills the curve panel with that
design's curves; the JSON export (a real download) holds that design's parameters. A second test
runs the same checker on a page broken on purpose (one fault per check) and shows each check
failing. Hovering a point must show its id and its metrics under the registry's labels and units. ``test_default_job_pages`` (opt-in: ``ANKLE_JAX_EXPLORE_BENCH=1``, it sweeps the default
job, ~1 min) measures the size and the time to interactive of the default job's three pages and
takes the screenshots of docs/explore.md (into ``EXPLORE_SCREENSHOTS``, a folder).
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
import time
from pathlib import Path

import pytest

from browser import chromium_or_skip, Browser, console_errors

#: the page is interactive when its script has wired every view (``explore.ready``); seconds
READY_TIMEOUT = 20.0


@pytest.fixture(scope="module")
def chromium():
    return chromium_or_skip(("bokeh", "bokeh is not installed (pip install -e '.[explore]')"))


@pytest.fixture(scope="module")
def page(chromium, pea_cube, run_cli, tmp_path_factory):
    out = tmp_path_factory.mktemp("explore") / "explore.html"
    r = run_cli("explore", pea_cube, "-o", out)
    assert r.exit_code == 0, r.output
    return out


def _mouse(b: Browser, kind: str, x: float, y: float, **kw) -> None:
    b.send("Input.dispatchMouseEvent", type=kind, x=x, y=y, button="left",
           clickCount=0 if kind == "mouseMoved" else 1, **kw)


def _drag(b: Browser, p0: dict, p1: dict, steps: int = 8) -> None:
    _mouse(b, "mousePressed", p0["x"], p0["y"])
    for k in range(1, steps + 1):
        _mouse(b, "mouseMoved", p0["x"] + (p1["x"] - p0["x"]) * k / steps, p0["y"] + (p1["y"] - p0["y"]) * k / steps,
               buttons=1)
    _mouse(b, "mouseReleased", p1["x"], p1["y"])


def _click(b: Browser, p: dict) -> None:
    _mouse(b, "mousePressed", p["x"], p["y"])
    _mouse(b, "mouseReleased", p["x"], p["y"])


def _visible(b: Browser, plot: str, x: float, y: float) -> dict:
    """Scroll so that data point (x, y) of ``plot`` is in the window; its page coordinates."""
    p = b.evaluate(f"window.explore.toPage({json.dumps(plot)}, {x}, {y})")
    b.evaluate(f"window.scrollBy(0, {p['y'] - 450})")
    time.sleep(0.1)
    return b.evaluate(f"window.explore.toPage({json.dumps(plot)}, {x}, {y})")


STATE_JS = """(() => {
  const doc = Bokeh.documents[0], E = window.explore;
  const n = (name) => doc.get_model_by_name(name).data;
  const pts = n('points');
  return {
    stated: Number(document.getElementById('sampling').dataset.shown),
    drawn: pts._x.length,
    count: Number(document.getElementById('count').dataset.selected),
    front_title: doc.get_model_by_name('front').title.text,
    pc_title: doc.get_model_by_name('pc').title.text,
    table_rows: n('table')._id.length,
    curve_row: document.getElementById('curve-title').dataset.row || '',
    curve_lines: n('curve_I').xs.length, curve_points: n('curve_I').xs.length ? n('curve_I').xs[0].length : 0,
    curve_text: document.getElementById('curve-title').textContent,
  };
})()"""


#: the non-dominated design (not the recommendation) farthest on screen from every other point: a click hits it
ISOLATED_JS = """(() => {
  const m = window.explore.meta, d = Bokeh.documents[0].get_model_by_name('points').data;
  const sx = (v) => window.explore.toPage('front', v, 0).x, sy = (v) => window.explore.toPage('front', 0, v).y;
  const X = Array.from(d._x, sx), Y = Array.from(d._y, sy);
  let best = null, far = -1;
  for (const i of m.nondominated) {
    if (i === m.recommended) continue;
    let near = Infinity;
    for (let j = 0; j < X.length; j++) if (j !== i) near = Math.min(near, Math.hypot(X[i] - X[j], Y[i] - Y[j]));
    if (near > far) { far = near; best = i; }
  }
  return best;
})()"""


#: the text of every Bokeh tooltip shown (they live in the plots' shadow roots)
TOOLTIP_JS = """(() => {
  const out = [];
  const walk = (root) => {
    for (const e of root.querySelectorAll('*')) {
      if (e.shadowRoot) walk(e.shadowRoot);
      if (String(e.className).split(' ').includes('bk-tooltip-content')) out.push(e.textContent);
    }
  };
  walk(document);
  return out;
})()"""


def check_explore(binary: str, html: Path, *, screenshot: Path | None = None) -> dict:
    """Open, use and check an exploration page; the dict says what held (each check a bool)."""
    downloads = Path(tempfile.mkdtemp(prefix="ankle-jax-downloads-"))
    out: dict = {}
    try:
        with Browser(binary, height=1000) as b:
            b.send("Network.enable")
            b.send("Browser.setDownloadBehavior", behavior="allow", downloadPath=str(downloads))
            start = len(b.events)
            t0 = time.monotonic()
            b.send("Page.navigate", url=html.resolve().as_uri())
            b.wait_event("Page.loadEventFired", since=start)
            while not b.evaluate("!!(window.explore && window.explore.ready)"):
                if time.monotonic() - t0 > READY_TIMEOUT:
                    raise AssertionError(f"the page was not interactive after {READY_TIMEOUT} s")
                time.sleep(0.02)
            out["ready_s"] = b.evaluate("window.explore.readyAt") / 1000.0
            out["ready_wall_s"] = time.monotonic() - t0
            s0 = b.evaluate(STATE_JS)
            out["points_match"] = s0["drawn"] == s0["stated"] and s0["count"] == s0["stated"] and s0["stated"] > 0
            if screenshot is not None:
                b.screenshot(screenshot)
            # a brush along the E_elec_J axis of the parallel coordinates, dragged with the mouse
            axes = b.evaluate("window.explore.pcAxes()")
            j = axes.index(b.evaluate("window.explore.meta.front[0]"))
            p0, p1 = _visible(b, "pc", j, 0.55), b.evaluate(f"window.explore.toPage('pc', {j}, 0.0)")
            _drag(b, p0, p1)
            time.sleep(0.3)
            s1 = b.evaluate(STATE_JS)
            sel = s1["count"]
            brushed = b.evaluate("Object.keys(window.explore.brushes)")
            out["brush_changes_counts"] = (brushed == [axes[j]] and 0 < sel < s0["count"]  # the axis dragged along
                                           and f"{sel} of" in s1["front_title"]
                                           and f"{sel} selected" in s1["pc_title"]
                                           and s1["table_rows"] == min(sel, 1000) and s1["drawn"] == s0["drawn"])
            out["brushes"] = b.evaluate("JSON.stringify(window.explore.brushes)")
            if screenshot is not None:
                b.screenshot(screenshot.with_name(screenshot.stem + "_brush.png"))
            # a click on a non-dominated point of the front
            b.evaluate("window.scrollTo(0, 0)")
            row = b.evaluate(ISOLATED_JS)
            xy = b.evaluate(f"(() => {{ const d = Bokeh.documents[0].get_model_by_name('points').data; "
                            f"return [d._x[{row}], d._y[{row}], d._id[{row}]]; }})()")
            at = _visible(b, "front", xy[0], xy[1])
            for k in range(5):  # hover: a few moves onto the point
                _mouse(b, "mouseMoved", at["x"] - 4 + k, at["y"])
                time.sleep(0.05)
            time.sleep(0.4)
            tip = " ".join(b.evaluate(TOOLTIP_JS))
            label = b.evaluate("(() => { const q = window.explore.meta.quantities[window.explore.meta.front[0]]; "
                               "return q.label + ' [' + q.unit + ']'; })()")
            out["tooltip"] = tip[:300]
            out["hover_shows_design"] = f"id: {xy[2]} " in tip and f"{label}:" in tip
            _click(b, at)
            time.sleep(0.3)
            s2 = b.evaluate(STATE_JS)
            out["row"], out["id"], out["s2"] = row, xy[2], s2
            out["click_fills_curves"] = (s2["curve_row"] == str(row) and s2["curve_lines"] >= 1
                                         and s2["curve_points"] > 10 and f"id {xy[2]}" in s2["curve_text"])
            if screenshot is not None:
                b.screenshot(screenshot.with_name(screenshot.stem + "_curves.png"), width=1280)
            # the JSON export, downloaded by a click on its button
            btn = b.evaluate("(() => { const e = document.getElementById('export-json'); "
                             "e.scrollIntoView({block: 'center'}); const r = e.getBoundingClientRect(); "
                             "return {x: r.left + r.width / 2, y: r.top + r.height / 2}; })()")
            _click(b, btn)
            target = downloads / "explore_selection.json"
            deadline = time.monotonic() + 10
            while not target.exists() and time.monotonic() < deadline:
                time.sleep(0.05)
            expected = b.evaluate(f"(() => {{ const E = window.explore, D = Bokeh.documents[0]"
                                  f".get_model_by_name('points').data, o = {{}}; for (const n of E.meta.axes) "
                                  f"o[n] = D[n][{row}]; o.motor = (D.motor || [])[{row}]; "
                                  f"o.command = E.command({row}); return o; }})()")
            out["export_holds_design"] = False
            if target.exists():
                doc = json.loads(target.read_text())
                mine = [d for d in doc["designs"] if d["id"] == xy[2]]
                out["export_holds_design"] = bool(mine) and mine[0]["picked"] and all(
                    mine[0].get(k) == v for k, v in expected.items() if v is not None)
            b.drain(0.3)
            events = b.events[start:]
            out["errors"] = console_errors(events)
            page_url = html.resolve().as_uri()
            out["requests"] = [e["params"]["request"]["url"] for e in events
                               if e["method"] == "Network.requestWillBeSent"
                               and e["params"]["request"]["url"] != page_url
                               and not e["params"]["request"]["url"].startswith(("blob:", "data:"))]
    finally:
        shutil.rmtree(downloads, ignore_errors=True)
    out["no_errors"] = not out["errors"]
    out["no_requests"] = not out["requests"]
    return out


CHECKS = ("no_errors", "no_requests", "points_match", "brush_changes_counts", "hover_shows_design",
          "click_fills_curves", "export_holds_design")


def test_explore_page_in_chromium(chromium, page, tmp_path):
    state = check_explore(chromium, page)
    print(f"interactive {state['ready_s']:.2f} s after navigation; brushes {state['brushes']}")
    failed = {k: state[k] for k in CHECKS if not state[k]}
    assert not failed, f"{failed}; errors {state['errors']}; requests {state['requests']}; tooltip {state['tooltip']!r}"


def test_day_drive_page_in_chromium(chromium, day_drives, run_cli, tmp_path):
    """A drive file over a day with fronts: every check of the plain page (points drawn = points stated, a brush
    changes the counts, hover, click fills the curves with one line per condition, the export holds the design)."""
    out = tmp_path / "day.html"
    r = run_cli("explore", day_drives["ok"], "-o", out)
    assert r.exit_code == 0, r.output
    state = check_explore(chromium, out)
    failed = {k: state[k] for k in CHECKS if not state[k]}
    assert not failed, f"{failed}; errors {state['errors']}; requests {state['requests']}; tooltip {state['tooltip']!r}"
    assert state["s2"]["curve_lines"] == 2 and "nat" in state["s2"]["curve_text"]  # one line per condition
    assert "drive family" in state["tooltip"]  # hover_shows_design: the day's energy under its label in Wh/day


def test_catalog_words_are_text_not_markup(chromium, run_cli, tmp_path):
    """A user's MGDB folder may describe a part with any characters: the page shows its words as text (the
    picked design's line, the condition names, the colour legend), never as markup of the page."""
    import sys

    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    from catalogs import COMPAT3, GEARS3, MOTORS3, folder
    from conftest import DAY_DRIVES, DAY_SET

    (tmp_path / "cat").mkdir()
    cat = folder(tmp_path / "cat", MOTORS3, GEARS3, COMPAT3)
    evil = "<img src=x id=injected>&amp"  # then ', more': the name keeps the description's first clause
    (cat / "motors_catalog.csv").write_text("key,description\n" + "".join(f'CU_{m},"{evil}, more"\n' for m in "ABC"))
    (tmp_path / "day.toml").write_text(DAY_SET.replace('name = "nat"', 'name = "<b id=\'cond\'>nat"'))
    spec = tmp_path / "s.toml"
    spec.write_text(DAY_DRIVES.format(cat=cat, u_max=120.0))
    r = run_cli("drives", spec, "-o", tmp_path / "d.h5", "--quiet")
    assert r.exit_code == 0, r.output
    out = tmp_path / "e.html"
    assert run_cli("explore", tmp_path / "d.h5", "-o", out).exit_code == 0
    with Browser(chromium, height=1000) as b:
        start = len(b.events)
        b.send("Page.navigate", url=out.resolve().as_uri())
        b.wait_event("Page.loadEventFired", since=start)
        t0 = time.monotonic()
        while not b.evaluate("!!(window.explore && window.explore.ready)"):
            assert time.monotonic() - t0 < READY_TIMEOUT
            time.sleep(0.02)
        rec = b.evaluate("window.explore.meta.recommended")
        b.evaluate(f"window.explore.onPick([{rec}])")
        pick = b.evaluate("document.getElementById('curve-title').textContent")
        b.evaluate("(() => { const s = document.getElementById('pick-colour'); s.value = 'drive_name';"
                   " s.dispatchEvent(new Event('change')); })()")
        legend = b.evaluate("document.getElementById('colour-legend').textContent")
        injected = b.evaluate("document.querySelectorAll('#injected, #cond').length")
    assert injected == 0, (pick, legend)  # no element made of the catalog's or the set's words
    assert evil in pick and "<b id='cond'>nat" in pick, pick  # shown as they were written
    assert evil in legend, legend


#: one fault per check, injected after the page's own script
BREAK_JS = """<script>
console.error('injected console error');
fetch('http://127.0.0.1:9/injected.json').catch(() => {});
document.getElementById('sampling').dataset.shown = '7';
(function wait() {
  const E = window.explore;
  if (!E || !E.ready) { setTimeout(wait, 10); return; }
  for (const m of Bokeh.documents[0].all_models)  // the hover shows no labels
    if (m.type === 'HoverTool') m.tooltips = [['?', '@_id']];
  E.onBox = function () {};                    // brushes do nothing
  E.showCurves = function () {};               // clicks fill no curves
  const rows = E.exportRows; E.exportRows = () => rows().map((r) => ({...r, n: -1, k_p: -1, command: ''}));
})();
</script>
</body>"""


def test_checker_catches_a_broken_page(chromium, page, tmp_path):
    broken = tmp_path / "broken.html"
    text = page.read_text(encoding="utf-8")
    assert text.rstrip().endswith("</body>\n</html>")
    head, _, _ = text.rpartition("</body>")
    broken.write_text(head + BREAK_JS + "\n</html>\n", encoding="utf-8")
    state = check_explore(chromium, broken)
    assert {k: state[k] for k in CHECKS} == dict.fromkeys(CHECKS, False), state
    assert any("injected console error" in e for e in state["errors"])
    assert any("127.0.0.1:9/injected.json" in u for u in state["requests"])


@pytest.mark.skipif(os.environ.get("ANKLE_JAX_EXPLORE_BENCH") != "1",
                    reason="opt-in (ANKLE_JAX_EXPLORE_BENCH=1): sweeps the default job (~1 min)")
def test_default_job_pages(chromium, run_cli, tmp_path):
    """The default job's three cubes: each page ≤ 15 MB and interactive within 3 s (2 cores)."""
    shots = os.environ.get("EXPLORE_SCREENSHOTS")
    os.chdir(tmp_path)
    r = run_cli("sweep", "--quiet")
    assert r.exit_code == 0, r.output
    rows = []
    for topology in ("sea", "pea", "sea_ups"):
        out = tmp_path / f"explore_{topology}.html"
        t0 = time.monotonic()
        r = run_cli("explore", f"out/sweep_{topology}.h5", "-o", out)
        build = time.monotonic() - t0
        assert r.exit_code == 0, r.output
        shot = Path(shots) / f"explore_{topology}.png" if shots and topology == "pea" else None
        state = check_explore(chromium, out, screenshot=shot)
        size = out.stat().st_size / 1e6
        rows.append((topology, size, build, state["ready_s"]))
        print(f"{topology}: {size:.1f} MB, built in {build:.1f} s, interactive {state['ready_s']:.2f} s "
              f"after navigation; {r.output.strip().splitlines()[-1]}")
        failed = {k: state[k] for k in CHECKS if not state[k]}
        assert not failed, failed
        assert size <= 15.0 and state["ready_s"] <= 3.0, rows[-1]


#: the catalog × day drive file the opt-in benchmark opens where it is present (``ankle-jax drives
#: data/drives_day.toml -o day_drives.h5``, ~11 min on 2 cores); ANKLE_JAX_EXPLORE_DAY names another path
DAY_FILE = os.environ.get("ANKLE_JAX_EXPLORE_DAY", "day_drives.h5")


@pytest.mark.skipif(os.environ.get("ANKLE_JAX_EXPLORE_BENCH") != "1" or not Path(DAY_FILE).exists(),
                    reason="opt-in (ANKLE_JAX_EXPLORE_BENCH=1) and needs the catalog x day drive file "
                           "(ANKLE_JAX_EXPLORE_DAY, default day_drives.h5)")
def test_day_drive_file_page(chromium, run_cli, tmp_path):
    """The MGDB catalog × the default day, every (drive, stage ratio)'s front kept: the page ≤ 15 MB and
    interactive within 3 s, every check of the browser test holding."""
    shots = os.environ.get("EXPLORE_SCREENSHOTS")
    out = tmp_path / "explore_day_drives.html"
    t0 = time.monotonic()
    r = run_cli("explore", DAY_FILE, "-o", out)
    build = time.monotonic() - t0
    assert r.exit_code == 0, r.output
    state = check_explore(chromium, out, screenshot=Path(shots) / "explore_day_drives.png" if shots else None)
    size = out.stat().st_size / 1e6
    print(f"day drives: {size:.1f} MB, built in {build:.1f} s, interactive {state['ready_s']:.2f} s after "
          f"navigation; {r.output.strip().splitlines()[-1]}")
    failed = {k: state[k] for k in CHECKS if not state[k]}
    assert not failed, failed
    assert size <= 15.0 and state["ready_s"] <= 3.0, (size, build, state["ready_s"])

"""The command line: what each command writes and prints, exit codes, and one-line errors that
name the command's flags (library fields mapped) or the TOML field of a config file."""

import json
import os
import stat
import math
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import ankle_jax as aj
from ankle_jax.store import cube
from ankle_jax import quantities
from grids import SEA_TOML

ROOT = Path(__file__).resolve().parents[2]


def test_evaluate_json_and_timeseries(tmp_path, gait, catalog, run_cli):
    out, ts = tmp_path / "m.json", tmp_path / "ts.csv"
    r = run_cli("evaluate", "--topology", "pea", "--n", "251", "--kp", "564", "--theta-eq", "-1", "--motor", "RE40",
            "--json", str(out), "--timeseries", str(ts))
    assert r.exit_code == 0, r.output
    data = json.loads(out.read_text())
    for k in quantities.METRIC_NAMES:
        assert k in data
    ref = aj.evaluate(aj.Design.make(251.0, k_p=564.0, theta_eq_deg=-1.0), catalog["RE40"], gait)
    assert data["E_elec_J"] == pytest.approx(float(ref.E_elec_J), rel=1e-12)
    assert data["feasible"] is True
    table = np.genfromtxt(ts, delimiter=",", names=True)
    assert table.shape == (gait.samples,) and "current_A" in table.dtype.names


def test_rigid_infinite_ks_and_no_regen(tmp_path, run_cli):
    out = tmp_path / "m.json"
    r = run_cli("evaluate", "--topology", "rigid", "--n", "375", "--ks", "inf", "--no-regen", "--json", str(out))
    assert r.exit_code == 0, r.output
    data = json.loads(out.read_text())
    assert data["design"]["k_s"] is None and data["regeneration"] is False
    assert data["E_elec_noregen_J"] > data["E_elec_J"]


def _bad_csv(tmp_path, kind):
    p = tmp_path / f"{kind}.csv"
    rows = [(t, 10 * math.sin(2 * math.pi * t), math.cos(2 * math.pi * t)) for t in np.arange(31) / 30]
    if kind == "missing":
        text = "time_s,ankle_angle_deg\n" + "\n".join(f"{t},{a}" for t, a, _ in rows)
    elif kind == "nan":
        rows[4] = (rows[4][0], float("nan"), 0.0)
    elif kind == "order":
        rows[4] = (0.0, 1.0, 0.0)
    elif kind == "short":
        rows = rows[:10]
    if kind != "missing":
        text = "time_s,ankle_angle_deg,ankle_moment_Nm_per_kg\n" + "\n".join(f"{t},{a},{m}" for t, a, m in rows)
    p.write_text(text)
    return str(p)


@pytest.mark.parametrize("case", ["missing", "nan", "order", "short", "n0", "nneg", "ksneg", "kpneg", "motor",
                                  "unreadable", "dir", "topology_mismatch", "badfloat", "motorsfile"])
def test_bad_input_one_line_nonzero(tmp_path, case, run_cli):
    base = ["evaluate", "--topology", "sea_ups", "--n", "250"]
    args = {
        "n0": ["evaluate", "--n", "0"],
        "nneg": ["evaluate", "--n", "-3"],
        "ksneg": base + ["--ks", "-10"],
        "kpneg": base + ["--kp", "-1"],
        "motor": base + ["--motor", "RE99"],
        "unreadable": base + ["--gait", str(tmp_path / "none.csv")],
        "dir": base + ["--gait", str(tmp_path)],
        "topology_mismatch": ["evaluate", "--topology", "pea", "--n", "250", "--ks", "300"],
        "badfloat": ["evaluate", "--n", "abc"],
        "motorsfile": base + ["--motors-file", str(tmp_path / "none.toml")],
    }.get(case) or base + ["--gait", _bad_csv(tmp_path, case)]
    r = run_cli(*args)
    assert r.one_line_error(), r.output
    assert r.exception is None or isinstance(r.exception, SystemExit)


def test_subprocess_error_is_one_line(tmp_path):
    """The installed console script: one line on stderr, nothing on stdout, exit 2."""
    p = subprocess.run([sys.executable, "-m", "ankle_jax", "evaluate", "--n", "-1"], capture_output=True, text=True)
    assert p.returncode == 2
    assert p.stdout == "" and len(p.stderr.strip().splitlines()) == 1 and "--n" in p.stderr


@pytest.mark.parametrize("args, flag", [
    (("--u-max", "-1"), "--u-max"), (("--smoothing", "0"), "--smoothing"), (("--switch-width", "-2"), "--switch-width"),
    (("--mass", "0"), "--mass"), (("--harmonics", "0"), "--harmonics"), (("--samples", "10"), "--samples"),
    (("--motor", "RE99"), "--motor"), (("--mass", "1e300"), "--mass"), (("--mass", "500"), "--mass"),
])
def test_library_fields_are_named_as_flags(run_cli, args, flag):
    r = run_cli("evaluate", "--n", "250", *args)
    assert r.one_line_error(f"error: {flag}: "), r.output


# --- sweep ------------------------------------------------------------------------------------

BASE = SEA_TOML


@pytest.mark.parametrize("text, expect", [
    (BASE.replace("{logspace = [50, 800, 4]}", "[]"), "error: axes.n: empty axis"),
    ('motors = ["RE99"]\n' + BASE, "error: motors: unknown motor 'RE99'"),
    (BASE + "[model]\nu_max = -1.0\n", "error: model.u_max: "),  # the TOML field, not a flag
    (BASE + "[gait]\nmass = 0.0\n", "error: gait.mass: "),
    (BASE + "n = [\n", "is not valid TOML"),
    ('motors_files = ["none.toml"]\n' + BASE, "error: motors_files: cannot read"),
    (BASE + '[gait]\nsource = "none.csv"\n', "error: gait.source: cannot read"),
    (BASE + "[gait]\nharmonics = 0\n", "error: gait.harmonics: "),
    (BASE + "[gait]\nstride_time = -1.0\n", "error: gait.stride_time: "),
    (BASE + "[model]\nsmoothing = 0.0\n", "error: model.smoothing: "),
    (BASE + '[model]\nparallel = "sideways"\n', "error: model.parallel: "),
    (BASE + "[run]\nchunk_cells = 0\n", "error: run.chunk_cells: "),
])
def test_sweep_bad_config_one_line_nothing_written(tmp_path, run_cli, text, expect):
    cfg = tmp_path / "bad.toml"
    cfg.write_text(text)
    r = run_cli("sweep", cfg, "-o", tmp_path / "x.h5", "--quiet")
    assert r.one_line_error(expect), r.output
    assert not (tmp_path / "x.h5").exists()


def test_sweep_prints_and_refuses_another_sweep(tmp_path, run_cli):
    cfg, other = tmp_path / "a.toml", tmp_path / "b.toml"
    cfg.write_text(BASE)
    other.write_text(BASE.replace("[50, 800, 4]", "[50, 800, 5]"))
    r = run_cli("sweep", cfg, "-o", tmp_path / "c.h5", "--quiet")
    assert r.exit_code == 0 and re.search(r"c\.h5: sea, 16 cells \(complete\); computed 16 cells", r.output), r.output
    r = run_cli("sweep", other, "-o", tmp_path / "c.h5", "--quiet")
    assert r.one_line_error("different sweep (grid differs)", "--overwrite"), r.output
    for args, words in ((("--topology", "sea"), "--topology"), (("--shards", tmp_path / "s"), "--shards"),
                        (("--cluster", "local:0"), "--cluster")):
        cmd = ("sweep", cfg, "-o", tmp_path / "d.h5", *args) if words != "--shards" else ("sweep", *args)
        r = run_cli(*cmd)
        assert r.one_line_error(words), (args, r.output)


def test_best_prints_each_motor(pea_cube, run_cli, tmp_path):
    r = run_cli("best", pea_cube, "--top", "2", "--json", tmp_path / "b.json")
    assert r.exit_code == 0 and "smallest motor with a feasible design" in r.output, r.output
    assert 1 <= len(json.loads((tmp_path / "b.json").read_text())["cubes"][0]["motors"]["RE40"]) <= 2
    assert run_cli("best", pea_cube, "--top", "0").one_line_error("--top")
    assert run_cli("best", tmp_path / "none.h5").one_line_error("no such file")


# --- refine -----------------------------------------------------------------------------------

@pytest.mark.parametrize("args, word", [
    (["--objective", "E_elec"], "--objective"),
    (["--objective", "E_elec_J", "--weights", "E_elec_J=1"], "--weights"),
    (["--integer-n", "--gear-ratios", "100"], "--gear-ratios"),
    (["--gear-ratios", "100,x"], "--gear-ratios"),
    (["--top", "0"], "--top"),
    (["--steps", "0"], "--steps"),
    (["--slack", "-1"], "--slack"),
    (["--bounds", "n=9:1"], "--bounds"),
])
def test_refine_bad_flags_leave_the_cube_alone(pea_cube, copy_cube, run_cli, args, word):
    path = copy_cube(pea_cube)
    r = run_cli("refine", path, *args)
    assert r.one_line_error(f"error: {word}"), r.output
    assert cube.read_group(path, "refined") is None


def test_refine_prints_and_stores(pea_cube, copy_cube, run_cli):
    path = copy_cube(pea_cube)
    r = run_cli("refine", path, "--top", "2", "--rounds", "2", "--steps", "10")
    assert r.exit_code == 0 and "written to" in r.output and "RE40" in r.output, r.output
    assert any(ln.startswith("refine: ") and "done in" in ln for ln in r.lines), r.output  # progress on stderr
    assert cube.read_group(path, "refined") is not None


def test_refine_files_without_a_start(tmp_path, infeasible_cube, run_cli):
    assert run_cli("refine", tmp_path / "nope.h5").one_line_error("no such file")
    (tmp_path / "x.h5").write_text("not hdf5")
    assert run_cli("refine", tmp_path / "x.h5").one_line_error("error: cube")
    assert run_cli("refine", infeasible_cube).one_line_error("no feasible finished cell")


# --- pareto, plot, report ---------------------------------------------------------------------

@pytest.mark.parametrize("objectives, words", [
    ("E_elec_J,bogus", "--objectives: unknown objective 'bogus'"),
    ("E_elec_J", "--objectives: give 2 to 4"),
    ("E_elec_J,n:sideways", "sense"),
    ("E_elec_J,k_s", "axis 'k_s' is not in the cube"),
])
def test_pareto_bad_objectives(pea_cube, run_cli, objectives, words):
    assert run_cli("pareto", pea_cube, "--objectives", objectives, "--no-store").one_line_error(words)


def test_pareto_prints_and_writes_json(pea_cube, copy_cube, run_cli, tmp_path, infeasible_cube):
    path = copy_cube(pea_cube)
    r = run_cli("pareto", path, "--objectives", "E_elec_J,P_elec_peak_W", "--json", tmp_path / "f.json",
                "--limit", "3")
    assert r.exit_code == 0 and "Pareto-optimal feasible designs" in r.output and "more (see --json" in r.output
    data = json.loads((tmp_path / "f.json").read_text())
    assert data["senses"] == ["min", "min"] and len(data["designs"]) > 3
    assert cube.read_group(path, "pareto") is not None
    assert run_cli("pareto", infeasible_cube).one_line_error("no feasible design")
    assert run_cli("pareto", tmp_path / "missing.h5").one_line_error("no such file")


@pytest.mark.parametrize("args, words", [
    (("feasibility", "{cube}", "--x", "k_s"), "axis 'k_s' is not in the cube"),
    (("feasibility", "{cube}", "--x", "n", "--y", "n"), "two different axes"),
    (("feasibility", "{cube}", "--fix", "k_s=100"), "axis 'k_s' is not in the cube"),
    (("feasibility", "{cube}", "--fix", "motor=RE99"), "motor 'RE99'"),
    (("feasibility", "{cube}", "--objective", "bogus"), "metric 'bogus'"),
    (("pareto", "{cube}", "--objectives", "E_elec_J,nope"), "unknown objective 'nope'"),
    (("power", "--topology", "pea", "--n", "-3"), "--n"),
    (("efficiency", "--topology", "sea", "--n", "200", "--motor", "RE99"), "unknown motor"),
])
def test_plot_cli_bad_input(pea_cube, tmp_path, run_cli, args, words):
    args = [a.format(cube=pea_cube) for a in args]
    r = run_cli("plot", *args, "-o", tmp_path / "x")
    assert r.one_line_error(words), r.output
    assert not (tmp_path / "x.png").exists()


def test_report_cli(pea_cube, infeasible_cube, run_cli, tmp_path):
    r = run_cli("report", pea_cube, "-o", tmp_path / "rep")
    assert r.exit_code == 0 and "index.html" in r.output, r.output
    assert any(ln.startswith("report: ") and "done in" in ln for ln in r.lines), r.output
    assert run_cli("report", pea_cube, "-o", tmp_path / "a", "--objectives", "E_elec_J,bogus").one_line_error(
        "--objectives: unknown objective 'bogus'")
    r = run_cli("report", infeasible_cube, "-o", tmp_path / "b")  # nothing feasible: the least overloaded
    assert r.exit_code == 0 and "least overloaded" in (tmp_path / "b" / "index.html").read_text(), r.output
    # no front to draw; the feasible region draws where each limit binds (tests/presentation/test_plots.py)
    assert run_cli("plot", "pareto", infeasible_cube, "-o", tmp_path / "fig").one_line_error("no feasible design")
    assert not (tmp_path / "fig.png").exists()
    (tmp_path / "file").write_text("x")
    assert run_cli("report", pea_cube, "-o", tmp_path / "file").one_line_error("-o: ", "not a directory")


# --- sizes, units and names at the boundary ---------------------------------------------------

HUGE = """
topology = "sea_ups"
[axes]
n = {logspace = [50, 800, 100]}
k_s = {logspace = [100, 2000, 1000]}
k_p = {linspace = [0, 1500, 1000]}
theta_eq_deg = {linspace = [-10, 10, 1000]}
"""


def test_sweep_prints_its_estimate(tmp_path, run_cli):
    cfg = tmp_path / "a.toml"
    cfg.write_text(BASE)
    r = run_cli("sweep", cfg, "-o", tmp_path / "a.h5", "--quiet")
    assert r.exit_code == 0, r.output
    assert re.search(r"a\.h5: estimate 16 cells in 1 chunk; cube ~[\d.]+ \w*B \([\d.]+ \w*B raw\), "
                     r"peak memory ~[\d.]+ \wB, ~[\d.]+ s", r.output), r.output


@pytest.mark.parametrize("text, words", [
    (HUGE, ["error: -o: the cube needs ~", "TB", "free", "--force"]),
    (BASE.replace("[50, 800, 4]", "[50, 800, 1]").replace('[300, "inf"]', "{logspace = [100, 2000, 262144]}")
     + "[gait]\nsamples = 100000\n", ["error: memory: the sweep needs ~", "gait.samples", "--force"]),
    (BASE + "[gait]\nsamples = 100000000\n", ["error: gait.samples: must be in [1, 100000]"]),
    (BASE.replace("[50, 800, 4]", "[50, 800, 100000000000]"), ["error: axes.n.logspace: count must be <= 1000000"]),
])
def test_sweep_too_big_refused_before_any_work(tmp_path, run_cli, text, words):
    cfg = tmp_path / "big.toml"
    cfg.write_text(text)
    r = run_cli("sweep", cfg, "-o", tmp_path / "big.h5", "--quiet")
    assert r.one_line_error(*words), r.output
    assert not (tmp_path / "big.h5").exists() and list(tmp_path.iterdir()) == [cfg]


def test_force_skips_the_size_check(tmp_path):
    est = aj.engine.grid.estimate(aj.GridSpec.from_dict({"topology": "sea_ups", "axes": {
        "n": {"logspace": [50, 800, 100]}, "k_s": {"logspace": [100, 2000, 1000]},
        "k_p": {"linspace": [0, 1500, 1000]}, "theta_eq_deg": {"linspace": [-10, 10, 1000]}}}))
    assert est.cells == 2 * 10 ** 11 and est.raw_bytes == est.cells * 45 and est.disk_bytes < est.raw_bytes
    with pytest.raises(aj.InputError, match="force=True"):
        aj.engine.grid.check_estimate(est, tmp_path / "c.h5")
    aj.engine.grid.check_estimate(est, tmp_path / "c.h5", force=True)


def test_gait_in_wrong_units_needs_force(tmp_path, run_cli):
    p = tmp_path / "rad.csv"
    rows = [(t, math.radians(15 * math.sin(2 * math.pi * t)), 1.5 * math.cos(2 * math.pi * t))
            for t in np.arange(31) / 30]
    p.write_text("time_s,ankle_angle_deg,ankle_moment_Nm_per_kg\n" + "\n".join(f"{t},{a},{m}" for t, a, m in rows))
    r = run_cli("evaluate", "--n", "250", "--gait", p)
    assert r.one_line_error("error: --gait: ", "radians?", "--force"), r.output
    assert run_cli("evaluate", "--n", "250", "--gait", p, "--force").exit_code == 0
    cfg = tmp_path / "g.toml"
    cfg.write_text(BASE + f'[gait]\nsource = "{p}"\n')
    r = run_cli("sweep", cfg, "-o", tmp_path / "g.h5", "--quiet")
    assert r.one_line_error("error: gait.source: ", "radians?"), r.output
    assert not (tmp_path / "g.h5").exists()
    assert run_cli("sweep", cfg, "-o", tmp_path / "g.h5", "--quiet", "--force").exit_code == 0
    assert run_cli("best", tmp_path / "g.h5").exit_code == 0  # the cube re-reads the gait it accepted


def test_byte_order_mark_csv_is_read(tmp_path, run_cli):
    src = (ROOT / "data" / "winter2009_appendix_stride_ankle.csv").read_bytes()
    (tmp_path / "bom.csv").write_bytes(b"\xef\xbb\xbf" + src)
    a = run_cli("evaluate", "--n", "250", "--gait", tmp_path / "bom.csv", "--stride-time", "0.987")
    b = run_cli("evaluate", "--n", "250", "--gait", "winter2009")
    assert a.exit_code == 0, a.output
    assert a.lines[1:] == b.lines[1:]


def test_memory_error_is_one_line(run_cli, monkeypatch):
    def boom(*a, **k):
        raise MemoryError
    monkeypatch.setattr(aj.physics.gait, "from_table", boom)
    assert run_cli("evaluate", "--n", "250").one_line_error("error: out of memory")


def test_cluster_without_dask_is_one_line(tmp_path):
    cfg = tmp_path / "a.toml"
    cfg.write_text(BASE)
    code = ("import sys; sys.modules['distributed'] = None\n"  # as if Dask were not installed
            "from ankle_jax.cli import main\n"
            f"main(['sweep', {str(cfg)!r}, '-o', {str(tmp_path / 'a.h5')!r}, '--cluster', 'local:2'])")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT)
    assert p.returncode == 2 and p.stderr.strip().splitlines() == [
        "error: --scheduler/--cluster: Dask is not installed (pip install 'ankle-jax[dask]')"], p.stderr
    assert not (tmp_path / "a.h5").exists()


def test_motors_file_shadowing_and_implausible_values_warn(tmp_path, run_cli):
    entry = (ROOT / "data" / "motors.toml").read_text()
    re40 = entry[entry.index("[RE40]"):entry.index("[RE50]")]
    (tmp_path / "same.toml").write_text(re40)
    r = run_cli("evaluate", "--n", "250", "--motors-file", tmp_path / "same.toml")
    assert r.exit_code == 0 and r.lines[0] == (f"warning: {tmp_path / 'same.toml'}: motor RE40 replaces the built-in "
                                               "motor of that name"), r.output
    (tmp_path / "kt.toml").write_text(re40.replace("[RE40]", "[RE40X]").replace("30.2e-3", "30.2"))
    r = run_cli("evaluate", "--n", "250", "--motors-file", tmp_path / "kt.toml", "--motor", "RE40X")
    assert r.exit_code == 0 and ("warning: " in r.lines[0] and "motor RE40X: torque_constant_Nm_per_A = 30.2"
                                 in r.lines[0]) and "replaces" not in r.output, r.output
    assert not any("warning" in ln for ln in run_cli("evaluate", "--n", "250").lines)


def test_sweep_config_default_output_is_named_after_it(tmp_path, run_cli, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "grid.toml").write_text(BASE)
    r = run_cli("sweep", "grid.toml", "--quiet")
    assert r.exit_code == 0 and (tmp_path / "out" / "grid.h5").exists(), r.output
    assert not (tmp_path / "out" / "sweep_sea.h5").exists()
    (tmp_path / "other.toml").write_text(BASE.replace("[50, 800, 4]", "[50, 800, 5]"))
    r = run_cli("sweep", "other.toml", "-o", "out/grid.h5", "--quiet")
    assert r.lines[-1].endswith("holds a different sweep (grid differs); choose another -o (or --overwrite to "
                                "replace that cube)"), r.output


def test_json_outputs_respect_the_umask(tmp_path, run_cli):
    old = os.umask(0o022)
    try:
        assert run_cli("evaluate", "--n", "250", "--json", tmp_path / "m.json").exit_code == 0
    finally:
        os.umask(old)
    assert stat.S_IMODE((tmp_path / "m.json").stat().st_mode) == 0o644


def test_progress_lines_without_a_terminal(tmp_path, run_cli):
    """stderr redirected (nohup, SLURM): plain progress lines, not a bar that prints only its label."""
    cfg = tmp_path / "a.toml"
    cfg.write_text(BASE)
    r = run_cli("sweep", cfg, "-o", tmp_path / "a.h5")
    assert r.exit_code == 0, r.output
    assert "sea 16 cells: started" in r.lines
    assert any(re.fullmatch(r"sea 16 cells: 100% \(16/16\), [\d.e+?]+ cells/s, ETA [\d:?]+", ln) for ln in r.lines), r.output

"""Sweep engine: fast path vs reference and oracle, cube vs evaluate, resume after a kill, bad input, best."""

import dataclasses
import hashlib
import json
import math
import os
import signal
import subprocess
import sys
import time

import jax.numpy as jnp
import numpy as np
import pytest
from click.testing import CliRunner

from ankle_jax import cube, model, sweep
from ankle_jax import gait as gait_mod
from ankle_jax.cli import main
from oracle import oracle

METRICS = cube.METRICS
ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def run(*args):
    return CliRunner().invoke(main, [str(a) for a in args], catch_exceptions=False)


def write_toml(path, text):
    path.write_text(text)
    return path


@pytest.fixture(scope="module")
def g400():
    return gait_mod.load(samples=400)


def random_spec(rng, topology, options):
    def axis(lo, hi, count, log=False):
        v = np.sort(rng.uniform(lo, hi, count)) if not log else np.sort(np.exp(rng.uniform(np.log(lo), np.log(hi), count)))
        return [float(x) for x in np.unique(v)]

    axes = {"n": axis(40, 900, 5, log=True)}
    if "compliance" in model.FREE[topology]:
        axes["k_s"] = axis(80, 3000, 3, log=True) + ["inf"]
    if "k_p" in model.FREE[topology]:
        axes["k_p"] = [0.0] + axis(1, 1600, 3)
        axes["theta_eq_deg"] = axis(-12, 12, 3)
    return sweep.spec_from_dict({"topology": topology, "axes": axes, "gait": {"samples": 400},
                                 "model": dataclasses.asdict(options), "run": {"chunk_cells": 48}})


OTHER = model.ModelOptions(u_max=36.0, smoothing=0.02, parallel="bidirectional", switch_width=2.0)


@pytest.mark.parametrize("topology,options,seed", [
    ("sea_ups", model.ModelOptions(), 7), ("sea_ups", OTHER, 8), ("sea", model.ModelOptions(), 9), ("pea", OTHER, 10),
])
def test_fast_path_equals_reference_float64(g400, catalog, topology, options, seed):
    """Every metric of the fast path agrees with vmap(model.evaluate) to 1e-6 relative, on random grids."""
    rng = np.random.default_rng(seed)
    if True:
        spec = random_spec(rng, topology, options)
        fast = sweep.make_plan(spec, g400, catalog, kernel="fast", dtype=jnp.float64)
        ref = sweep.make_plan(spec, g400, catalog, kernel="reference", dtype=jnp.float64)
        for cid in range(fast.n_chunks):
            a, b = sweep.compute_chunk(fast, cid), sweep.compute_chunk(ref, cid)
            for k in METRICS:
                if k == "feasible":
                    near = np.zeros(a[k].shape, bool)
                    for r in model.CONSTRAINTS:
                        near |= np.abs(b[r] - 1.0) < 1e-6
                    assert np.array_equal(a[k][~near], b[k][~near]), (topology, k)
                else:
                    np.testing.assert_allclose(a[k], b[k], rtol=1e-6, atol=1e-12, err_msg=f"{topology} {k}")


def test_fast_path_matches_oracle_on_random_cells(g400, catalog):
    spec = random_spec(np.random.default_rng(3), "sea_ups", model.ModelOptions())
    plan = sweep.make_plan(spec, g400, catalog, kernel="fast", dtype=jnp.float64)
    angle, torque = np.asarray(g400.angle), np.asarray(g400.torque)
    rng = np.random.default_rng(4)
    for cid in rng.choice(plan.n_chunks, 3, replace=False):
        out = sweep.compute_chunk(plan, int(cid))
        sl = cube.tile_slices(int(cid), [len(v) for v in plan.grid.values()], plan.cube_tile)
        m, i, s, p, q = (int(rng.integers(x.stop - x.start)) for x in sl)
        name = spec.motors[m]
        mot = catalog[name]
        ks = plan.grid["k_s"][sl[2].start + s]
        design = dict(n=plan.grid["n"][i], compliance=0.0 if math.isinf(ks) else 1.0 / ks,
                      k_p=plan.grid["k_p"][sl[3].start + p], theta_eq=math.radians(plan.grid["theta_eq_deg"][sl[4].start + q]))
        want = oracle(design, {f.name: float(getattr(mot, f.name)) for f in dataclasses.fields(mot)}, angle, torque,
                      float(g400.dt))
        for k in METRICS:
            got = out[k][m, i, s, p, q]
            if k == "feasible":
                assert bool(got) == want[k]
            else:
                np.testing.assert_allclose(got, want[k], rtol=1e-9, err_msg=k)


SMALL = """
topology = "sea_ups"
motors = ["RE40", "RE50"]
[gait]
samples = 400
[axes]
n = {logspace = [50, 800, 12]}
k_s = {logspace = [100, 2000, 4], rigid = true}
k_p = {linspace = [0, 1500, 7]}
theta_eq_deg = [-10, -2, 0, 5]
[run]
chunk_cells = 700
"""


@pytest.fixture(scope="module")
def small_cube(tmp_path_factory):
    d = tmp_path_factory.mktemp("sweep")
    cfg = write_toml(d / "small.toml", SMALL)
    r = run("sweep", cfg, "-o", d / "small.h5", "--quiet")
    assert r.exit_code == 0, r.output
    return d / "small.h5", cfg


def test_cube_equals_evaluate_on_random_cells(small_cube, g400, catalog):
    path, _ = small_cube
    with cube.open(path) as c:
        assert c.complete and c.topology == "sea_ups" and c.shape == (2, 12, 5, 7, 4)
        assert c.meta["gait"]["samples"] == 400 and c.meta["gait"]["harmonics"] == 8
        flat = np.random.default_rng(0).choice(int(np.prod(c.shape)), 12, replace=False)
        d = c.designs(flat)
        coords = np.unravel_index(flat, c.shape)
        gait, options = c.gait(), c.options()
        assert gait.sha256 == g400.sha256
        for j in range(flat.size):
            design = model.Design.make(d["n"][j], k_s=d["k_s"][j], k_p=d["k_p"][j], theta_eq_deg=d["theta_eq_deg"][j])
            want = model.evaluate(design, catalog[str(d["motor"][j])], gait, options)
            for k in METRICS:
                got = c[k][tuple(int(x[j]) for x in coords)]
                if k == "feasible":
                    assert bool(got) == bool(want.feasible)
                else:
                    np.testing.assert_allclose(float(got), float(getattr(want, k)), rtol=2e-4, atol=1e-6, err_msg=k)


def test_cube_equals_evaluate_command(small_cube, tmp_path):
    """The literal acceptance check: a random cell against `ankle-jax evaluate --json`."""
    path, _ = small_cube
    with cube.open(path) as c:
        rng = np.random.default_rng(5)
        coords = tuple(int(rng.integers(s)) for s in c.shape)
        d = c.designs([np.ravel_multi_index(coords, c.shape)])
        stored = {k: c[k][coords] for k in METRICS}
    ks = d["k_s"][0]
    r = run("evaluate", "--topology", "sea_ups", "--n", repr(float(d["n"][0])), "--ks", "inf" if np.isinf(ks) else repr(float(ks)),
            "--kp", repr(float(d["k_p"][0])), "--theta-eq", repr(float(d["theta_eq_deg"][0])), "--motor", str(d["motor"][0]),
            "--samples", "400", "--json", tmp_path / "e.json")
    assert r.exit_code == 0, r.output
    want = json.loads((tmp_path / "e.json").read_text())
    for k in METRICS:
        if k == "feasible":
            assert bool(stored[k]) == want[k]
        else:
            np.testing.assert_allclose(float(stored[k]), want[k], rtol=2e-4, atol=1e-6, err_msg=k)


def test_cube_opens_as_labelled_arrays(small_cube):
    import h5py
    import xarray as xr

    path, _ = small_cube
    with h5py.File(path, "r") as f:
        assert [dim[0].name for dim in f["E_elec_J"].dims] == ["/motor", "/n", "/k_s", "/k_p", "/theta_eq_deg"]
        assert f["theta_eq_deg"].attrs["units"] == "degree" and f["E_elec_J"].attrs["units"] == "J"
        meta = json.loads(f.attrs["meta"])
        assert {"gait", "options", "motors", "grid_spec", "version", "created"} <= set(meta)
    with xr.open_dataset(path, engine="h5netcdf") as ds:
        e = ds["E_elec_J"]
        assert e.dims == ("motor", "n", "k_s", "k_p", "theta_eq_deg")
        assert np.isinf(ds["k_s"].values[-1]) and list(ds["motor"].values) == ["RE40", "RE50"]
        v = e.sel(motor="RE40", theta_eq_deg=-2.0).isel(n=3, k_s=0, k_p=2)
        assert np.isfinite(float(v))


def test_reduced_sweep_is_min_over_feasible(small_cube, tmp_path):
    path, cfg = small_cube
    red = write_toml(tmp_path / "red.toml", SMALL + '\n' .join([""]) + "")
    red.write_text(SMALL.replace('motors = ["RE40", "RE50"]', 'motors = ["RE40", "RE50"]\nreduce = ["k_p", "theta_eq_deg"]'))
    r = run("sweep", red, "-o", tmp_path / "red.h5", "--quiet")
    assert r.exit_code == 0, r.output
    with cube.open(path) as full, cube.open(tmp_path / "red.h5") as c:
        assert c.reduced_over == ("k_p", "theta_eq_deg") and c.shape == (2, 12, 5)
        e = full["E_elec_J"][...]
        feas = full["feasible"][...].astype(bool)
        score = np.where(feas, e, np.inf).reshape(2, 12, 5, -1)
        anyf = np.isfinite(score).any(-1)
        want = np.where(anyf, score.min(-1), e.reshape(2, 12, 5, -1).min(-1))
        np.testing.assert_allclose(c["E_elec_J"][...], want, rtol=1e-6)
        np.testing.assert_array_equal(c["feasible"][...].astype(bool), anyf)
        d = c.designs(np.arange(int(np.prod(c.shape))))
        j = np.argmin(np.where(anyf[..., None], score, e.reshape(2, 12, 5, -1)), axis=-1).reshape(-1)
        kp, th = np.unravel_index(j, (7, 4))
        np.testing.assert_array_equal(d["k_p"], full.axes["k_p"][kp])
        np.testing.assert_array_equal(d["theta_eq_deg"], full.axes["theta_eq_deg"][th])


RESUME = """
topology = "pea"
motors = ["RE40", "RE50"]
[gait]
samples = 400
[axes]
n = {logspace = [50, 800, 40]}
k_p = {linspace = [0, 1500, 151]}
theta_eq_deg = {linspace = [-10, 10, 41]}
[run]
chunk_cells = 1600
"""


def _cli(*args):
    return [sys.executable, "-m", "ankle_jax", *map(str, args)]


def _env():
    return {**os.environ, "PYTHONPATH": ROOT}


def _interrupt(cmd, sig, path, min_done):
    p = subprocess.Popen(cmd, env=_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    deadline = time.time() + 120
    try:
        while time.time() < deadline and p.poll() is None:
            if path.exists():
                try:
                    with cube.open(path) as c:
                        if c.done.sum() >= min_done:
                            break
                except Exception:
                    pass
            time.sleep(0.02)
        assert p.poll() is None, f"sweep finished before it could be interrupted: {p.communicate()[1].decode()}"
        p.send_signal(sig)
        out, err = p.communicate(timeout=60)
    finally:
        if p.poll() is None:
            p.kill()
    return p.returncode, err.decode()


def test_kill_and_resume_equals_uninterrupted(tmp_path):
    cfg = write_toml(tmp_path / "r.toml", RESUME)
    a, b = tmp_path / "a.h5", tmp_path / "b.h5"
    rc, _ = _interrupt(_cli("sweep", cfg, "-o", a, "--quiet"), signal.SIGKILL, a, 2)
    assert rc == -signal.SIGKILL
    with cube.open(a) as c:
        first = int(c.done.sum())
        assert 2 <= first < len(c.done)
    rc, err = _interrupt(_cli("sweep", cfg, "-o", a, "--quiet"), signal.SIGINT, a, first + 3)
    assert rc == 130 and "rerun the same command to resume" in err, err
    import h5py

    with h5py.File(a, "r") as f:  # Ctrl-C closes the file cleanly: a plain HDF5 reader opens it
        assert first + 3 <= f["done"][...].sum() < f["done"].shape[0]
    r = subprocess.run(_cli("sweep", cfg, "-o", a, "--quiet"), env=_env(), capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    r = run("sweep", cfg, "-o", b, "--quiet")  # the uninterrupted sweep, in-process
    assert r.exit_code == 0, r.output
    with h5py.File(a, "r") as fa, h5py.File(b, "r") as fb:
        assert fa["done"][...].all()
        for k in (*METRICS, "n", "k_p", "theta_eq_deg", "done"):
            assert fa[k][...].tobytes() == fb[k][...].tobytes(), k
        assert list(fa["motor"][...]) == list(fb["motor"][...])
    assert not (tmp_path / "a.h5.lock").exists()


def _sha(p):
    return hashlib.sha256(p.read_bytes()).hexdigest()


def test_different_grid_refuses_unless_overwrite(small_cube, tmp_path):
    path, cfg = small_cube
    before = _sha(path)
    r = run("sweep", cfg, "-o", path, "--quiet")  # same sweep: nothing to do, file unchanged in values
    assert r.exit_code == 0 and "computed 0 cells" in r.output
    other = write_toml(tmp_path / "o.toml", SMALL.replace("[50, 800, 12]", "[50, 800, 13]"))
    before = _sha(path)
    r = run("sweep", other, "-o", path, "--quiet")
    assert r.exit_code == 2 and "different sweep (grid differs)" in r.output and "--overwrite" in r.output
    assert len(r.output.strip().splitlines()) == 1 and _sha(path) == before
    model_change = write_toml(tmp_path / "m.toml", SMALL + "[model]\nu_max = 36.0\n")
    r = run("sweep", model_change, "-o", path, "--quiet")
    assert r.exit_code == 2 and "model differs" in r.output and _sha(path) == before
    copy = tmp_path / "copy.h5"
    copy.write_bytes(path.read_bytes())
    r = run("sweep", other, "-o", copy, "--quiet", "--overwrite")
    assert r.exit_code == 0, r.output
    with cube.open(copy) as c:
        assert c.shape[1] == 13 and c.complete


BASE = """
topology = "sea"
[axes]
n = {logspace = [50, 800, 4]}
k_s = [300, "inf"]
"""


@pytest.mark.parametrize("case,expect", [
    ("empty", "axes.n: empty axis"),
    ("nan", "axes.n.linspace: bounds must be finite"),
    ("reversed", "axes.n.linspace: bounds reversed"),
    ("n0", "axes.n: gear ratios must be finite and > 0"),
    ("count0", "count must be an integer >= 1"),
    ("motor", "motors: unknown motor 'RE99'"),
    ("topology", "topology: unknown topology 'spring'"),
    ("notfree", "axes.k_p: not a free parameter of topology sea"),
    ("missing", "axes.k_s: required for topology sea"),
    ("ksneg", "axes.k_s: series stiffness must be > 0"),
    ("unknown", "sweep config: unknown key 'axis'"),
    ("toml", "is not valid TOML"),
    ("reduce", "reduce: 'k_p' is not an axis"),
])
def test_bad_config_one_line(tmp_path, case, expect):
    text = {
        "empty": BASE.replace("{logspace = [50, 800, 4]}", "[]"),
        "nan": BASE.replace("{logspace = [50, 800, 4]}", "{linspace = [nan, 800, 4]}"),
        "reversed": BASE.replace("{logspace = [50, 800, 4]}", "{linspace = [800, 50, 4]}"),
        "n0": BASE.replace("{logspace = [50, 800, 4]}", "[0, 100]"),
        "count0": BASE.replace("[50, 800, 4]", "[50, 800, 0]"),
        "motor": 'motors = ["RE99"]\n' + BASE,
        "topology": BASE.replace('"sea"', '"spring"'),
        "notfree": BASE + "k_p = [0, 100]\n",
        "missing": BASE.replace('k_s = [300, "inf"]', ""),
        "ksneg": BASE.replace('[300, "inf"]', "[-5, 300]"),
        "unknown": "axis = 3\n" + BASE,
        "toml": BASE + "n = [\n",
        "reduce": 'reduce = ["k_p"]\n' + BASE,
    }[case]
    cfg = write_toml(tmp_path / "bad.toml", text)
    r = run("sweep", cfg, "-o", tmp_path / "x.h5", "--quiet")
    assert r.exit_code == 2, r.output
    assert len(r.output.strip().splitlines()) == 1 and expect in r.output, r.output
    assert not (tmp_path / "x.h5").exists()


@pytest.mark.parametrize("kind", ["foreign", "corrupt", "unwritable"])
def test_bad_output_untouched(tmp_path, kind):
    import h5py

    cfg = write_toml(tmp_path / "ok.toml", BASE)
    out = tmp_path / "x.h5"
    if kind == "foreign":
        with h5py.File(out, "w") as f:
            f["data"] = np.arange(10)
    elif kind == "corrupt":
        out.write_bytes(b"\x89HDF\r\n\x1a\n" + bytes(range(256)) * 4)
    else:
        (tmp_path / "file").write_text("x")
        out = tmp_path / "file" / "x.h5"
    before = _sha(out) if out.exists() else None
    r = run("sweep", cfg, "-o", out, "--quiet")
    assert r.exit_code == 2 and len(r.output.strip().splitlines()) == 1 and r.output.startswith("error: output"), r.output
    if before is not None:
        assert _sha(out) == before
        r = run("best", out)
        assert r.exit_code == 2 and len(r.output.strip().splitlines()) == 1 and "error: cube" in r.output, r.output


@pytest.mark.parametrize("topology,motor,grid", [
    ("pea", "RE40", '[axes]\nn = {logspace = [200, 320, 25]}\nk_p = {linspace = [450, 700, 26]}\n'
                    'theta_eq_deg = {linspace = [-4, 2, 13]}\n'),
    ("sea", "RE50", '[axes]\nn = {logspace = [200, 320, 41]}\nk_s = {logspace = [250, 450, 41]}\n'),
])
def test_best_matches_reproduce(tmp_path, gait, catalog, topology, motor, grid):
    """On a small grid around the paper's EEC optimum, `best` finds reproduce's optimum."""
    from ankle_jax import reproduce

    opt = reproduce.optimize(topology, "eec", motor, catalog, gait)
    cfg = write_toml(tmp_path / "p.toml", f'topology = "{topology}"\nmotors = ["{motor}"]\n'
                                          f'[gait]\nsamples = {gait.samples}\n' + grid)
    r = run("sweep", cfg, "-o", tmp_path / "p.h5", "--quiet")
    assert r.exit_code == 0, r.output
    r = run("best", tmp_path / "p.h5", "--top", "3", "--json", tmp_path / "b.json")
    assert r.exit_code == 0, r.output
    assert "smallest motor with a feasible design" in r.output
    res = json.loads((tmp_path / "b.json").read_text())["cubes"][0]
    assert res["smallest_feasible_motor"] == motor
    top = res["motors"][motor][0]
    assert top["feasible"] is True
    assert top["E_elec_J"] == pytest.approx(opt.metrics["E_elec_J"], rel=3e-3)
    assert top["n"] == pytest.approx(opt.params["n"], rel=0.03)
    for q, tol in (("k_p", 0.06), ("k_s", 0.06)):
        if q in opt.params:
            assert top[q] == pytest.approx(opt.params[q], rel=tol), q
    if "theta_eq_deg" in opt.params:
        assert abs(top["theta_eq_deg"] - opt.params["theta_eq_deg"]) <= 1.0
    # float64 re-score is model.evaluate itself
    want = model.evaluate(model.Design.make(top["n"], k_s=top["k_s"] if top["k_s"] is not None else math.inf,
                                            k_p=top["k_p"], theta_eq_deg=top["theta_eq_deg"]), catalog[motor], gait)
    assert top["E_elec_J"] == pytest.approx(float(want.E_elec_J), rel=1e-12)


def test_best_shows_refined_group(small_cube, tmp_path):
    path, _ = small_cube
    copy = tmp_path / "c.h5"
    copy.write_bytes(path.read_bytes())
    cube.write_group(copy, "refined", {"motor": np.array(["RE40"]), "n": np.array([240.0]), "k_s": np.array([2000.0]),
                                       "k_p": np.array([560.0]), "theta_eq_deg": np.array([-1.2]),
                                       "objective": np.array([35.1]), "start_objective": np.array([35.6]),
                                       "improvement": np.array([0.014])}, {"objective": "E_elec_J"})
    r = run("best", copy, "--top", "1")
    assert r.exit_code == 0, r.output
    assert "refined (E_elec_J)" in r.output and "improvement 1.40 %" in r.output

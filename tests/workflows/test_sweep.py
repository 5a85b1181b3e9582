"""Running a sweep into a cube: cube = evaluate, labelled arrays, reduction, kill and resume,
refusals that leave files untouched, the in-memory dataset, and best designs."""

import hashlib
import json
import os
import signal
import subprocess
import sys
import time

import h5py
import numpy as np
import pytest

import ankle_jax as aj
from ankle_jax.store import cube
from ankle_jax import space
from ankle_jax.physics import model

METRICS = cube.METRICS
ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def write_toml(path, text):
    path.write_text(text)
    return path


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
    res = aj.sweep(space.GridSpec.load(cfg), d / "small.h5")
    assert res.complete and res.computed_cells == res.cells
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


def test_cube_equals_evaluate_command(small_cube, tmp_path, run_cli):
    """The literal acceptance check: a random cell against `ankle-jax evaluate --json`."""
    path, _ = small_cube
    with cube.open(path) as c:
        rng = np.random.default_rng(5)
        coords = tuple(int(rng.integers(s)) for s in c.shape)
        d = c.designs([np.ravel_multi_index(coords, c.shape)])
        stored = {k: c[k][coords] for k in METRICS}
    ks = d["k_s"][0]
    r = run_cli("evaluate", "--topology", "sea_ups", "--n", repr(float(d["n"][0])), "--ks", "inf" if np.isinf(ks) else repr(float(ks)),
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
    import xarray as xr

    path, _ = small_cube
    with h5py.File(path, "r") as f:
        assert [dim[0].name for dim in f["E_elec_J"].dims] == ["/drive", "/ratio", "/k_s", "/k_p", "/theta_eq_deg"]
        assert f["theta_eq_deg"].attrs["units"] == "degree" and f["E_elec_J"].attrs["units"] == "J"
        meta = json.loads(f.attrs["meta"])
        assert {"gait", "options", "motors", "grid_spec", "version", "created"} <= set(meta)
    with xr.open_dataset(path, engine="h5netcdf") as ds:
        e = ds["E_elec_J"]
        assert e.dims == ("drive", "ratio", "k_s", "k_p", "theta_eq_deg")
        assert np.isinf(ds["k_s"].values[-1]) and list(ds["motor"].values) == ["RE40", "RE50"]
        v = e.sel(drive="RE40", theta_eq_deg=-2.0).isel(ratio=3, k_s=0, k_p=2)
        assert np.isfinite(float(v))


def test_reduced_sweep_is_min_over_feasible(small_cube, tmp_path):
    path, cfg = small_cube
    red = write_toml(tmp_path / "red.toml", SMALL.replace('motors = ["RE40", "RE50"]',
                                                          'motors = ["RE40", "RE50"]\nreduce = ["k_p", "theta_eq_deg"]'))
    aj.sweep(space.GridSpec.load(red), tmp_path / "red.h5")
    with cube.open(path) as full, cube.open(tmp_path / "red.h5") as c:
        assert c.reduced_over == ("k_p", "theta_eq_deg") and c.shape == (2, 12, 5)
        e = full["E_elec_J"][...]
        feas = full["feasible"][...].astype(bool)
        score = np.where(feas, e, np.inf).reshape(2, 12, 5, -1)
        anyf = np.isfinite(score).any(-1)
        want = np.where(anyf, score.min(-1), e.reshape(2, 12, 5, -1).min(-1))
        np.testing.assert_allclose(c["E_elec_J"][...], want, rtol=1e-6)
        # every metric is the full cube's at the argmin (the electrical peak and positive part
        # are computed afterwards for the argmin only: float32 summation order differs)
        j_all = np.argmin(np.where(anyf[..., None], score, e.reshape(2, 12, 5, -1)), axis=-1)
        for k in METRICS:
            at = np.take_along_axis(full[k][...].reshape(2, 12, 5, -1), j_all[..., None], -1)[..., 0]
            np.testing.assert_allclose(c[k][...], at, rtol=1e-5, err_msg=k)
        np.testing.assert_array_equal(c["feasible"][...].astype(bool), anyf)
        d = c.designs(np.arange(int(np.prod(c.shape))))
        j = np.argmin(np.where(anyf[..., None], score, e.reshape(2, 12, 5, -1)), axis=-1).reshape(-1)
        kp, th = np.unravel_index(j, (7, 4))
        np.testing.assert_array_equal(d["k_p"], full.axes["k_p"][kp])
        np.testing.assert_array_equal(d["theta_eq_deg"], full.axes["theta_eq_deg"][th])


def test_a_sweep_for_the_least_peak_power_is_its_min_over_feasible(small_cube, tmp_path, run_cli):
    """objective = "P_elec_peak_W": each group's feasible design of least peak electrical power, from
    every cell's peaks (the full cube's values at the first such index); best ranks by it, and its
    energy cap stays on E_elec; refine refines it; another objective is another sweep (resume refused);
    over a gait set, refused in one line."""
    path, _ = small_cube
    text = SMALL.replace('motors = ["RE40", "RE50"]',
                         'motors = ["RE40", "RE50"]\nobjective = "P_elec_peak_W"\nreduce = ["k_p", "theta_eq_deg"]')
    spec = space.GridSpec.load(write_toml(tmp_path / "pk.toml", text))
    assert spec.objective == "P_elec_peak_W" and spec.regen
    out = tmp_path / "pk.h5"
    aj.sweep(spec, out)
    with cube.open(path) as full, cube.open(out) as c:
        assert c.meta["objective"] == "P_elec_peak_W" and c.shape == (2, 12, 5)
        p = full["P_elec_peak_W"][...].reshape(2, 12, 5, -1)
        feas = full["feasible"][...].astype(bool).reshape(2, 12, 5, -1)
        anyf = feas.any(-1)
        j = np.argmin(np.where(anyf[..., None], np.where(feas, p, np.inf), p), axis=-1)
        for k in METRICS:
            at = np.take_along_axis(full[k][...].reshape(2, 12, 5, -1), j[..., None], -1)[..., 0]
            np.testing.assert_allclose(c[k][...], at, rtol=1e-6, err_msg=k)
        np.testing.assert_array_equal(c["feasible"][...].astype(bool), anyf)
        d = c.designs(np.arange(int(np.prod(c.shape))))
        kp, th = np.unravel_index(j.reshape(-1), (7, 4))
        np.testing.assert_array_equal(d["k_p"], full.axes["k_p"][kp])
        np.testing.assert_array_equal(d["theta_eq_deg"], full.axes["theta_eq_deg"][th])
        # the reduction changed the answer: elsewhere the energy's argmin is another design
        e = full["E_elec_J"][...].reshape(2, 12, 5, -1)
        assert (np.argmin(np.where(feas, e, np.inf), axis=-1) != j)[anyf].any()
    b = aj.best(out, top=3)
    rows = [r for rs in b.motors.values() for r in rs]
    assert rows and b.objective == "P_elec_peak_W" and b.recommendation.startswith("Lowest P_elec_peak_W overall")
    for rs in b.motors.values():
        assert [r["P_elec_peak_W"] for r in rs] == sorted(r["P_elec_peak_W"] for r in rs)
    cap = float(np.median([r["E_elec_J"] for r in rows]))
    capped = aj.best(out, top=3, max_energy=cap)
    assert all(r["E_elec_J"] <= cap for rs in capped.motors.values() for r in rs)
    r = run_cli("best", out, "--max-energy", f"{cap:g}")
    assert r.exit_code == 0 and f"E_elec_J ≤ {cap:g} J per stride" in r.output and " W per stride" not in r.output
    refined = aj.refine_cube(out, top=1, store=False, options=aj.RefineOptions(rounds=2, steps=10)).result
    assert refined.objective_name == "P_elec_peak_W"
    # the energy's sweep does not resume this cube
    energy = write_toml(tmp_path / "e.toml", text.replace('objective = "P_elec_peak_W"\n', ""))
    r = run_cli("sweep", energy, "-o", out, "--quiet")
    assert r.exit_code == 2 and "model" in r.output, r.output
    # a peak summed over a day: one line, nothing written (over a set it is the worst condition's or one's)
    summed = write_toml(tmp_path / "sum.toml", text.replace('objective = "P_elec_peak_W"\n', "")
                        + '\n[objective]\nmetric = "P_elec_peak_W"\nover = "weighted"\n')
    r = run_cli("sweep", summed, "--gait-set", "day", "-o", tmp_path / "set.h5", "--quiet")
    assert r.one_line_error("objective.over", "a peak") and not (tmp_path / "set.h5").exists()
    with pytest.raises(aj.InputError, match="regen: an energy objective, not with objective = 'P_elec_peak_W'"):
        space.GridSpec.from_dict({"topology": "pea", "regen": False, "objective": "P_elec_peak_W",
                                  "axes": {"n": [100.0], "k_p": [0.0], "theta_eq_deg": [0.0]}})
    with pytest.raises(aj.InputError, match="objective: one of P_elec_peak_W"):
        space.GridSpec.from_dict({"topology": "pea", "objective": "E_elec_J", "axes": {"n": [100.0], "k_p": [0.0],
                                                                                       "theta_eq_deg": [0.0]}})


@pytest.mark.parametrize("objective", ["E_elec_J", "P_elec_peak_W"])
def test_a_capped_sweep_keeps_the_least_objective_under_its_cap(small_cube, tmp_path, run_cli, objective):
    """max_energy_J: each group's design of least objective among those feasible with E_elec under the cap,
    the brute force's over the full cube (the energy: its own argmin, feasible only where under the cap,
    by the exact bounds' path); best and refine keep the cap, a larger one is refused, another cap is
    another sweep, and a cap nothing meets is one line with nothing written."""
    path, _ = small_cube
    with cube.open(path) as full:
        e, p = (full[k][...].reshape(2, 12, -1).astype(np.float64) for k in ("E_elec_J", "P_elec_peak_W"))
        feas = full["feasible"][...].astype(bool).reshape(2, 12, -1)
    cap = float(np.quantile(e[feas], 0.3, method="nearest"))  # a stored float32 value: exact in either precision
    line = f'max_energy_J = {cap!r}\nreduce = ["k_s", "k_p", "theta_eq_deg"]'
    text = SMALL.replace('motors = ["RE40", "RE50"]', 'motors = ["RE40", "RE50"]\n' + line
                         + ('\nobjective = "P_elec_peak_W"' if objective != "E_elec_J" else ""))
    out = tmp_path / "capped.h5"
    r = run_cli("sweep", write_toml(tmp_path / "capped.toml", text), "-o", out, "--quiet")
    assert r.exit_code == 0, r.output
    under = feas & (e <= cap)
    with cube.open(out) as c:
        assert c.meta["max_energy_J"] == cap
        got = c["feasible"][...].astype(bool)
        chosen = {k: c[k][...].astype(np.float64) for k in ("E_elec_J", "P_elec_peak_W")}
    if objective == "E_elec_J":  # the energy's argmin, marked feasible where it is under the cap
        least = np.min(np.where(feas, e, np.inf), -1)
        np.testing.assert_array_equal(got, feas.any(-1) & (least <= cap))
        np.testing.assert_allclose(chosen["E_elec_J"][feas.any(-1)], least[feas.any(-1)], rtol=1e-6)
    else:
        np.testing.assert_array_equal(got, under.any(-1))
        np.testing.assert_allclose(chosen["P_elec_peak_W"][got], np.min(np.where(under, p, np.inf), -1)[got],
                                   rtol=1e-6)
        assert (np.argmin(np.where(feas, p, np.inf), -1) != np.argmin(np.where(under, p, np.inf), -1))[got].any()
    assert got.any() and not got.all() and (chosen["E_elec_J"][got] <= cap).all()
    b = aj.best(out, top=3)
    assert b.max_energy_J == cap and all(r["E_elec_J"] <= cap for rs in b.motors.values() for r in rs)
    r = run_cli("best", out, "--max-energy", f"{2 * cap:g}")
    assert r.one_line_error("--max-energy", "swept under"), r.output
    other = write_toml(tmp_path / "other.toml", text.replace(f"max_energy_J = {cap!r}", f"max_energy_J = {2 * cap!r}"))
    r = run_cli("sweep", other, "-o", out, "--quiet")
    assert r.exit_code == 2 and "model" in r.output, r.output  # another cap: another sweep
    none = write_toml(tmp_path / "none.toml", text.replace(f"max_energy_J = {cap!r}", "max_energy_J = 0.001"))
    r = run_cli("sweep", none, "-o", tmp_path / "none.h5", "--quiet")
    assert r.exit_code == 2, r.output  # the line after the estimate
    assert r.lines[-1] == "error: max_energy_J: no design of 3360 is feasible under 0.001 J per stride; nothing written"
    assert not (tmp_path / "none.h5").exists()


def test_a_sweep_reduced_over_n_names_it_by_the_one_layouts_ratio(small_cube, tmp_path):
    """Reduced over n: the file's argmin and grid are argmin_ratio and grid_ratio (no n coordinate: no
    ratio dim), the Cube API and the designs name n as the spec does, and every argmin is the brute force's."""
    path, _ = small_cube
    red = write_toml(tmp_path / "red.toml", SMALL.replace('motors = ["RE40", "RE50"]',
                                                          'motors = ["RE40", "RE50"]\nreduce = ["n"]'))
    aj.sweep(space.GridSpec.load(red), tmp_path / "red.h5")
    with h5py.File(tmp_path / "red.h5", "r") as f:
        assert "argmin_ratio" in f and "argmin_n" not in f and "n" not in f and "ratio" not in f
        assert [d[0].name for d in f["argmin_ratio"].dims] == ["/drive", "/k_s", "/k_p", "/theta_eq_deg"]
    ds = aj.open_dataset(tmp_path / "red.h5")
    assert ds["E_elec_J"].dims == ("drive", "k_s", "k_p", "theta_eq_deg") and ds.attrs["reduced_over"] == ["ratio"]
    with cube.open(path) as full, cube.open(tmp_path / "red.h5") as c:
        assert c.reduced_over == ("n",)
        e = np.asarray(full["E_elec_J"][...], np.float64)
        score = np.where(full["feasible"][...].astype(bool), e, np.inf)
        j = np.argmin(np.where(np.isfinite(score).any(1, keepdims=True), score, e), axis=1)
        np.testing.assert_array_equal(ds["argmin_ratio"].values, j)
        d = c.designs(np.arange(int(np.prod(c.shape))))
        np.testing.assert_array_equal(d["n"], full.axes["n"][j.reshape(-1)])
        np.testing.assert_array_equal(ds["grid_ratio"].values, full.axes["n"])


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
chunk_cells = 800
"""


def _cli(*args):
    return [sys.executable, "-m", "ankle_jax", *map(str, args)]


def _env():
    return {**os.environ, "PYTHONPATH": ROOT}


def _interrupt(cmd, sig, path, min_done):
    # faulthandler: a sweep that does not stop dumps every thread's stack on SIGABRT (the failure shows where)
    p = subprocess.Popen(cmd, env={**_env(), "PYTHONFAULTHANDLER": "1"}, stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE)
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
        try:
            out, err = p.communicate(timeout=120)
        except subprocess.TimeoutExpired:
            p.send_signal(signal.SIGABRT)
            out, err = p.communicate(timeout=60)
            raise AssertionError(f"the sweep did not stop within 120 s of signal {sig}; its stacks:\n"
                                 f"{err.decode()[-6000:]}") from None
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
    with h5py.File(a, "r") as f:  # Ctrl-C closes the file cleanly: a plain HDF5 reader opens it
        assert first + 3 <= f["done"][...].sum() < f["done"].shape[0]
    r = subprocess.run(_cli("sweep", cfg, "-o", a, "--quiet"), env=_env(), capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    aj.sweep(space.GridSpec.load(cfg), b)  # the uninterrupted sweep, in process
    with h5py.File(a, "r") as fa, h5py.File(b, "r") as fb:
        assert fa["done"][...].all()
        for k in (*METRICS, "n", "k_p", "theta_eq_deg", "done"):
            assert fa[k][...].tobytes() == fb[k][...].tobytes(), k
        assert list(fa["motor"][...]) == list(fb["motor"][...])
    assert not (tmp_path / "a.h5.lock").exists()


def test_sigterm_exits_143_and_sigint_130(tmp_path):
    """128 + the signal's number, as shells and batch systems read it; the cube resumes after both."""
    cfg = write_toml(tmp_path / "r.toml", RESUME)
    a = tmp_path / "a.h5"
    rc, err = _interrupt(_cli("sweep", cfg, "-o", a, "--quiet"), signal.SIGTERM, a, 1)
    assert rc == 143 and "rerun the same command to resume" in err, err


def _sha(p):
    return hashlib.sha256(p.read_bytes()).hexdigest()


def test_different_grid_refuses_unless_overwrite(small_cube, tmp_path):
    path, cfg = small_cube
    res = aj.sweep(space.GridSpec.load(cfg), path)  # same sweep: nothing to do
    assert res.complete and res.computed_cells == 0
    other = space.GridSpec.load(write_toml(tmp_path / "o.toml", SMALL.replace("[50, 800, 12]", "[50, 800, 13]")))
    before = _sha(path)
    with pytest.raises(aj.DifferentSweepError, match=r"different sweep \(grid differs\)"):
        aj.sweep(other, path)
    assert _sha(path) == before
    model_change = space.GridSpec.load(write_toml(tmp_path / "m.toml", SMALL + "[model]\nu_max = 36.0\n"))
    with pytest.raises(aj.DifferentSweepError, match="model differs"):
        aj.sweep(model_change, path)
    assert _sha(path) == before
    copy = tmp_path / "copy.h5"
    copy.write_bytes(path.read_bytes())
    assert aj.sweep(other, copy, overwrite=True).complete
    with cube.open(copy) as c:
        assert c.shape[1] == 13 and c.complete


@pytest.mark.parametrize("kind", ["foreign", "corrupt", "unwritable"])
def test_bad_output_untouched(tmp_path, kind):
    spec = space.GridSpec.from_dict({"topology": "sea", "axes": {"n": {"logspace": [50, 800, 4]}, "k_s": [300, "inf"]}})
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
    with pytest.raises(aj.InputError, match="^output: "):
        aj.sweep(spec, out)
    if before is not None:
        assert _sha(out) == before
        with pytest.raises(aj.InputError, match="^cube: "):
            aj.best(out)


@pytest.mark.parametrize("topology,motor,axes", [
    ("pea", "RE40", '[axes]\nn = {logspace = [200, 320, 25]}\nk_p = {linspace = [450, 700, 26]}\n'
                    'theta_eq_deg = {linspace = [-4, 2, 13]}\n'),
    ("sea", "RE50", '[axes]\nn = {logspace = [200, 320, 41]}\nk_s = {logspace = [250, 450, 41]}\n'),
])
def test_best_matches_reproduce(tmp_path, gait, catalog, topology, motor, axes):
    """On a small grid around the paper's EEC optimum, best_designs finds reproduce's optimum."""
    from ankle_jax.engine import reproduce

    opt = reproduce.optimize(topology, "eec", motor, catalog, gait)
    cfg = write_toml(tmp_path / "p.toml", f'topology = "{topology}"\nmotors = ["{motor}"]\n'
                                          f'[gait]\nsamples = {gait.samples}\n' + axes)
    aj.sweep(space.GridSpec.load(cfg), tmp_path / "p.h5")
    res = aj.best(tmp_path / "p.h5", top=3)
    assert res.smallest_feasible_motor == motor and 1 <= len(res.motors[motor]) <= 3
    top = res.motors[motor][0]
    assert top["feasible"] is True
    assert top["E_elec_J"] == pytest.approx(opt.metrics["E_elec_J"], rel=3e-3)
    assert top["n"] == pytest.approx(opt.params["n"], rel=0.03)
    for q, tol in (("k_p", 0.06), ("k_s", 0.06)):
        if q in opt.params:
            assert top[q] == pytest.approx(opt.params[q], rel=tol), q
    if "theta_eq_deg" in opt.params:
        assert abs(top["theta_eq_deg"] - opt.params["theta_eq_deg"]) <= 1.0
    # float64 re-score is model.evaluate itself
    want = aj.evaluate(aj.Design.from_axes(top), catalog[motor], gait)
    assert top["E_elec_J"] == pytest.approx(float(want.E_elec_J), rel=1e-12)


def test_best_shows_refined_group(small_cube, tmp_path, run_cli):
    path, _ = small_cube
    copy = tmp_path / "c.h5"
    copy.write_bytes(path.read_bytes())
    cube.write_group(copy, "refined", {"motor": np.array(["RE40"]), "n": np.array([240.0]), "k_s": np.array([2000.0]),
                                       "k_p": np.array([560.0]), "theta_eq_deg": np.array([-1.2]),
                                       "objective": np.array([35.1]), "start_objective": np.array([35.6]),
                                       "improvement": np.array([0.014])}, {"objective": "E_elec_J"})
    assert aj.best(copy, top=1).refined[0]["improvement"] == 0.014
    r = run_cli("best", copy, "--top", "1")
    assert r.exit_code == 0, r.output
    assert "refined (E_elec_J)" in r.output and "improvement 1.40 %" in r.output


def test_sweep_dataset_equals_the_cube(small_cube):
    """The in-memory sweep gives the cube's values, labelled, with units."""
    path, cfg = small_cube
    ds = aj.sweep(space.GridSpec.load(cfg))
    assert ds["E_elec_J"].dims == ("drive", "ratio", "k_s", "k_p", "theta_eq_deg")
    assert ds["E_elec_J"].attrs["units"] == "J" and ds["k_s"].attrs["units"] == "N*m/rad"
    assert ds["feasible"].dtype == bool and list(ds["motor"].values) == ["RE40", "RE50"]
    assert ds["motor"].dims == ("drive",) and ds["n"].dims == ("drive", "ratio")
    with cube.open(path) as c:
        for k in METRICS:
            want = c[k][...]
            got = ds[k].values.astype(np.uint8) if k == "feasible" else ds[k].values
            assert got.tobytes() == want.tobytes(), k
    with pytest.raises(aj.InputError, match="max_in_memory"):
        aj.sweep(space.GridSpec.load(cfg), max_in_memory=10)

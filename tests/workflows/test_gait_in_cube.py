"""A cube carries its gait: after the user's CSV is moved, edited or deleted, best, refine and report
still work on the cube and give the same numbers; no user directory is written into the cube."""

import os
import shutil

import h5py
import numpy as np
import pytest

import ankle_jax as aj

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
CSV = os.path.join(ROOT, "data", "winter2009_appendix_stride_ankle.csv")
AXES = {"n": {"logspace": [50, 800, 16]}, "k_p": {"linspace": [0, 1500, 8]}, "theta_eq_deg": [-5, 0, 5]}


def _spec(source):
    return aj.GridSpec.from_dict({"topology": "pea", "motors": ["RE40", "RE50"], "axes": AXES,
                                  "gait": {"source": str(source), "mass": 70.0, "harmonics": 7, "samples": 240}})


def _refined(path):
    out = aj.refine_cube(path, top=2, store=False, options=aj.RefineOptions(rounds=2, steps=20))
    return out.result.objective, out.result.design["n"]


@pytest.fixture(scope="module")
def user_gait_cube(tmp_path_factory):
    d = tmp_path_factory.mktemp("user_gait") / "my data folder"
    d.mkdir()
    csv = d / "subject 7.csv"
    shutil.copy(CSV, csv)
    cube = d / "c.h5"
    aj.sweep(_spec(csv), cube)
    original = aj.load_gait(str(csv), mass=70.0, harmonics=7, samples=240)
    before = aj.best(cube, top=3), _refined(cube)
    return d, csv, cube, original, before


def test_cube_works_after_the_csv_is_gone(user_gait_cube, tmp_path, run_cli):
    d, csv, cube, original, (best, refined) = user_gait_cube
    moved = tmp_path / "moved.h5"
    shutil.copy(cube, moved)
    csv.write_text("# a comment line added later\n" + csv.read_text())  # edited ...
    csv.rename(d / "renamed.csv")  # ... renamed ...
    (d / "renamed.csv").unlink()  # ... and deleted
    with aj.open_cube(moved) as c:
        g = c.gait()
    for k in ("angle", "torque", "dt"):
        assert np.asarray(getattr(g, k)).tobytes() == np.asarray(getattr(original, k)).tobytes(), k
    assert (g.mass, g.harmonics, g.samples, g.sha256) == (original.mass, original.harmonics, original.samples,
                                                         original.sha256)
    assert g.source == "subject 7.csv"
    again = aj.best(moved, top=3)
    assert again.motors == best.motors
    obj, n = _refined(moved)
    assert obj.tobytes() == refined[0].tobytes() and n.tobytes() == refined[1].tobytes()
    r = run_cli("report", moved, "-o", tmp_path / "report")
    assert r.exit_code == 0, r.output
    assert "subject 7.csv" in (tmp_path / "report" / "index.html").read_text()


def test_no_user_directory_in_the_cube(user_gait_cube):
    d, _, cube, _, _ = user_gait_cube
    raw = cube.read_bytes()
    assert str(d).encode() not in raw and b"my data folder" not in raw
    with h5py.File(cube, "r") as f:
        assert f["gait"].attrs["source"] == "subject 7.csv"


def test_builtin_gait_also_comes_from_the_stored_samples(pea_cube, tmp_path):
    p = tmp_path / "c.h5"
    shutil.copy(pea_cube, p)
    with h5py.File(p, "r+") as f:  # prove it is the stored copy that is used
        f["gait"].attrs["source"] = "winter1991"
        f["gait"]["torque"][0, 0] = 123.0
    with aj.open_cube(p) as c:
        g = c.gait()
    assert float(g.torque[0, 0]) == 123.0 and g.samples == 200
    with aj.open_cube(pea_cube) as c:
        ref = c.gait()
    built = aj.load_gait("winter1991", samples=200)
    assert np.asarray(ref.angle).tobytes() == np.asarray(built.angle).tobytes()

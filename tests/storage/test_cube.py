"""The cube format on synthetic data: read API, h5py and xarray views, groups, bad files."""

import os
import subprocess
import sys
import textwrap

import h5py
import numpy as np
import pytest

from ankle_jax.store import cube
from ankle_jax.engine.grid import tile_slices
from ankle_jax.errors import InputError


def make(path, *, reduced=(), finish=None, tile=(2, 3, 1, 2, 5)):
    grid = {"motor": np.array(["RE40", "RE50"]), "n": np.geomspace(50, 800, 3), "k_s": np.array([300.0, np.inf]),
            "k_p": np.linspace(0, 1500, 4), "theta_eq_deg": np.linspace(-10, 10, 5)}
    meta = {"gait": {"source": "winter1991", "sha256": "x", "mass": 75.0, "harmonics": 8, "samples": 400},
            "grid": {"n": grid["n"]}}
    w = cube.CubeWriter.create(path, topology="sea_ups", grid=grid, tile=tile, reduced_over=reduced, meta=meta,
                               fingerprint="f0")
    shape = tuple(len(v) for v in grid.values())
    full = np.arange(np.prod(shape), dtype=np.float32).reshape(shape)
    n_chunks = len(w.done)
    for cid in range(n_chunks if finish is None else finish):
        sl = tile_slices(cid, shape, tile)
        arrays = {}
        for name in cube.METRICS:
            v = full[sl]
            if reduced:
                v = v.min(axis=tuple(list(grid).index(a) for a in reduced))
            arrays[name] = (v > 50).astype(np.uint8) if name == "feasible" else v
        for a in reduced:
            arrays[f"argmin_{a}"] = np.zeros(arrays["E_elec_J"].shape, np.int32)
        w.write_chunk(cid, arrays)
    w.close()
    return grid, full


def test_roundtrip_h5py_and_xarray(tmp_path):
    p = tmp_path / "c.h5"
    grid, full = make(p)
    with cube.open(p) as c:
        assert c.topology == "sea_ups" and c.complete and c.shape == full.shape and c.reduced_over == ()
        assert list(c.axes) == list(cube.AXES) and c.axes["motor"].dtype.kind == "U"
        assert set(c.metric_names) == set(cube.METRICS)
        seen = np.zeros(full.size, int)
        for idx, vals in c.iter_blocks(["E_elec_J", "feasible"], block_cells=7):
            seen[idx] += 1
            np.testing.assert_array_equal(vals["E_elec_J"], full.reshape(-1)[idx])
        assert (seen == 1).all()
        d = c.designs([0, full.size - 1])
        assert list(d["motor"]) == ["RE40", "RE50"] and d["k_s"][1] == np.inf and d["theta_eq_deg"][1] == 10
    with h5py.File(p, "r") as f:
        assert f["E_elec_J"].dims[1][0].name == "/ratio" and f["k_s"].attrs["units"] == "N*m/rad"
        assert f["n"].dims[0][0].name == "/drive" and f["n"].dims[1][0].name == "/ratio"
        assert f["E_elec_J"].compression is not None and f["E_elec_J"].chunks is not None
    xr = pytest.importorskip("xarray")
    with xr.open_dataset(p, engine="h5netcdf") as ds:
        assert ds["E_elec_J"].dims == tuple(map(cube.dim, cube.AXES)) == ("drive", "ratio", "k_s", "k_p", "theta_eq_deg")
        np.testing.assert_array_equal(ds["E_elec_J"].values, full)
        assert list(ds["drive"].values) == list(ds["motor"].values) == ["RE40", "RE50"]
        assert float(ds["E_elec_J"].sel(drive="RE50", k_s=np.inf, theta_eq_deg=10.0, k_p=1500.0).isel(ratio=2)) == full[-1, -1, -1, -1, -1]


def test_partial_cube_reads_nan_and_skips_unfinished(tmp_path):
    p = tmp_path / "c.h5"
    _, full = make(p, finish=3)
    with cube.open(p) as c:
        assert not c.complete and c.done.sum() == 3
        idx = np.concatenate([i for i, _ in c.iter_blocks(["E_elec_J"])])
        assert len(np.unique(idx)) == idx.size < full.size
        e = c["E_elec_J"][...].reshape(-1)
        assert np.isnan(np.delete(e, idx)).all()


def test_reduced_cube_designs(tmp_path):
    p = tmp_path / "c.h5"
    make(p, reduced=("k_p", "theta_eq_deg"), tile=(2, 3, 1, 4, 5))
    with cube.open(p) as c:
        assert c.reduced_over == ("k_p", "theta_eq_deg") and c.shape == (2, 3, 2)
        d = c.designs(np.arange(12))
        assert (d["k_p"] == 0).all() and (d["theta_eq_deg"] == -10).all()


def test_groups(tmp_path):
    p = tmp_path / "c.h5"
    make(p)
    assert cube.read_group(p, "refined") is None
    arrays = {"motor": np.array(["RE40"]), "n": np.array([250.0]), "objective_history": np.ones((1, 3))}
    cube.write_group(p, "refined", arrays, {"objective": "E_elec_J", "settings": {"lr": 0.1}, "objectives": ["a", "b"]})
    cube.write_group(p, "refined", {"n": np.array([1.0, 2.0])}, {"objective": "E_elec_J"})  # replaces
    arrs, attrs = cube.read_group(p, "refined")
    assert list(arrs) == ["n"] and attrs == {"objective": "E_elec_J"}
    cube.write_group(p, "pareto", arrays, {"objectives": ["E_elec_J", "P_elec_peak_W"], "senses": ["min", "min"]})
    arrs, attrs = cube.read_group(p, "pareto")
    assert arrs["motor"][0] == "RE40" and attrs["objectives"] == ["E_elec_J", "P_elec_peak_W"]
    with cube.open(p) as c:
        assert c.complete and c["E_elec_J"][0, 0, 0, 0, 0] == 0
    with pytest.raises(InputError):
        cube.write_group(p, "E_elec_J", {}, {})


def test_bad_files_one_line(tmp_path):
    with pytest.raises(InputError, match="no such file"):
        cube.open(tmp_path / "missing.h5")
    junk = tmp_path / "junk.h5"
    junk.write_bytes(b"not hdf5 at all" * 10)
    with pytest.raises(InputError, match="not a readable HDF5"):
        cube.open(junk)
    foreign = tmp_path / "foreign.h5"
    with h5py.File(foreign, "w") as f:
        f["x"] = np.arange(3)
    with pytest.raises(InputError, match="not an ankle-jax cube"):
        cube.open(foreign)
    p = tmp_path / "c.h5"
    make(p)
    with h5py.File(p, "r+") as f:
        del f["grid"]
    with pytest.raises(InputError, match="corrupted") as e:
        cube.open(p)
    assert "\n" not in str(e.value)


def test_killed_writer_file_stays_readable_and_resumable(tmp_path):
    """A SIGKILLed writer leaves the HDF5 'open for write' flag; open() reads it, resume() clears it."""
    p = tmp_path / "c.h5"
    make(p, finish=2)
    code = textwrap.dedent(f"""
        import os, numpy as np
        from ankle_jax.store import cube
        w = cube.CubeWriter.resume({str(p)!r})
        w.write_chunk(2, {{"E_elec_J": np.ones((2, 3, 1, 2, 5), np.float32)}})
        os.kill(os.getpid(), 9)
    """)
    r = subprocess.run([sys.executable, "-c", code], env={**os.environ, "PYTHONPATH": os.getcwd()})
    assert r.returncode == -9
    with pytest.raises(OSError):
        h5py.File(p, "r")
    with cube.open(p) as c:
        assert c.done.sum() == 3 and c.done[2] and (c["E_elec_J"][...][:, :, 1, :2, :] == 1).all()
    w = cube.CubeWriter.resume(p)
    w.close()
    with h5py.File(p, "r") as f:
        assert f["done"][...].sum() == 3


def test_open_while_xarray_holds_the_file(tmp_path):
    xr = pytest.importorskip("xarray")
    p = tmp_path / "c.h5"
    _, full = make(p)
    with xr.open_dataset(p, engine="h5netcdf", phony_dims="sort") as ds:
        with cube.open(p) as c:  # the same process, other HDF5 locking flags
            assert c.complete and c.shape == full.shape
        np.testing.assert_array_equal(ds["E_elec_J"].values, full)

"""Damaged cube bytes are detected (Fletcher-32 on every metric), reported in one line, and a resumed
sweep recomputes the damaged chunks; the checksums need no plugin in h5py or xarray."""

import shutil

import h5py
import numpy as np
import pytest

import ankle_jax as aj
from ankle_jax.store import cube

AXES = {"n": {"logspace": [50, 800, 24]}, "k_p": {"linspace": [0, 1500, 16]}, "theta_eq_deg": [-5, -1, 0, 5]}


def _spec():
    return aj.GridSpec.from_dict({"topology": "pea", "motors": ["RE40", "RE50"], "axes": AXES,
                                  "gait": {"samples": 200}, "run": {"chunk_cells": 700}})


@pytest.fixture(scope="module")
def checked_cube(tmp_path_factory):
    path = tmp_path_factory.mktemp("checksums") / "c.h5"
    aj.sweep(_spec(), path)
    return path


def _damage(path, name, chunk_indices):
    """Flip bytes inside stored chunks of dataset ``name`` (as random disk damage would)."""
    with h5py.File(path, "r") as f:
        ds = f[name]
        spots = [ds.id.get_chunk_info(i) for i in chunk_indices]
    with open(path, "r+b") as f:
        for info in spots:
            f.seek(info.byte_offset + info.size // 2)
            b = f.read(1)
            f.seek(info.byte_offset + info.size // 2)
            f.write(bytes([b[0] ^ 0x5A]))


def test_metrics_carry_checksums_and_open_without_plugins(checked_cube):
    xr = pytest.importorskip("xarray")
    with h5py.File(checked_cube, "r") as f:
        for name in cube.METRICS:
            assert f[name].fletcher32, name
        e = f["E_elec_J"][...]
    ds = xr.open_dataset(checked_cube, engine="h5netcdf", phony_dims="sort")
    try:
        assert np.array_equal(ds.E_elec_J.values, e, equal_nan=True)
    finally:
        ds.close()


def test_damaged_chunk_is_one_line_and_a_resume_recomputes_it(checked_cube, tmp_path, run_cli):
    bad = tmp_path / "bad.h5"
    shutil.copy(checked_cube, bad)
    with h5py.File(bad, "r") as f:
        n_stored = f["E_elec_J"].id.get_num_chunks()
    _damage(bad, "E_elec_J", [1, n_stored - 1])  # an inner chunk and the last (edge) chunk
    _damage(bad, "peak_current_ratio", [3])

    with pytest.raises(aj.StorageError) as e:
        aj.best(bad)
    assert "bad.h5" in str(e.value) and "'E_elec_J'" in str(e.value) and "damaged" in str(e.value)
    assert "\n" not in str(e.value)
    r = run_cli("best", bad)
    assert r.one_line_error("damaged", "E_elec_J", "rerun the sweep"), r.output

    res = aj.sweep(_spec(), bad)  # the resume reads every chunk back and recomputes the damaged ones
    assert res.recomputed_damaged == 3 and res.complete
    assert 0 < res.computed_cells < res.cells
    with h5py.File(bad, "r") as fa, h5py.File(checked_cube, "r") as fb:
        for k in (*cube.METRICS, "done"):
            assert fa[k][...].tobytes() == fb[k][...].tobytes(), k
    assert aj.sweep(_spec(), bad).recomputed_damaged == 0

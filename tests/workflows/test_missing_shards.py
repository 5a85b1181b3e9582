"""A sharded cube copied without (some of) its shard folder is an error naming the missing shards,
never an answer computed from fill values."""

import shutil

import pytest

import ankle_jax as aj

AXES = {"n": {"logspace": [50, 800, 12]}, "k_p": {"linspace": [0, 1500, 8]}, "theta_eq_deg": [-5, 0, 5]}


def _spec():
    return aj.GridSpec.from_dict({"topology": "pea", "motors": ["RE40", "RE50"], "axes": AXES,
                                  "gait": {"samples": 200}, "run": {"chunk_cells": 150}})


@pytest.fixture(scope="module")
def sharded(tmp_path_factory):
    d = tmp_path_factory.mktemp("sharded")
    res = aj.sweep(_spec(), d / "x.h5", shards=d / "shards")
    assert res.complete and res.chunks > 3
    return d / "x.h5", res.chunks


def test_cube_without_its_shard_folder_names_what_is_missing(sharded, tmp_path, run_cli):
    path, chunks = sharded
    assert aj.best(path).smallest_feasible_motor is not None
    lone = tmp_path / "x.h5"
    shutil.copy(path, lone)  # copied without shards/
    with pytest.raises(aj.InputError) as e:
        aj.open_cube(lone)
    msg = str(e.value)
    assert f"{chunks} of {chunks} shard files missing under shards/" in msg and "chunk_0000000.h5" in msg
    for cmd in (("best", lone), ("pareto", lone, "--no-store"), ("refine", lone), ("report", lone, "-o", tmp_path / "r")):
        r = run_cli(*cmd)
        assert r.one_line_error("shard files missing", "first: chunk_0000000.h5"), (cmd, r.output)


def test_some_shards_missing(sharded, tmp_path):
    path, chunks = sharded
    shutil.copy(path, tmp_path / "x.h5")
    shutil.copytree(path.parent / "shards", tmp_path / "shards")
    for cid in (2, 3):
        (tmp_path / "shards" / f"chunk_{cid:07d}.h5").unlink()
    with pytest.raises(aj.InputError, match=f"2 of {chunks} shard files missing under shards/ "
                                            r"\(first: chunk_0000002.h5\)"):
        aj.best(tmp_path / "x.h5")


def test_resuming_a_sharded_cube_recomputes_only_a_damaged_shard(sharded, tmp_path):
    """The resume reads each finished chunk's shard file back: whole shards are kept, a damaged one is
    recomputed (its chunk alone), and the cube reads as before."""
    import h5py
    import numpy as np

    path, chunks = sharded
    shutil.copy(path, tmp_path / "x.h5")
    shutil.copytree(path.parent / "shards", tmp_path / "shards")
    cube, shard = tmp_path / "x.h5", tmp_path / "shards" / "chunk_0000001.h5"
    res = aj.sweep(_spec(), cube, shards=tmp_path / "shards")
    assert res.complete and res.recomputed_damaged == 0 and res.computed_cells == 0
    before = shard.read_bytes()
    with h5py.File(shard, "r") as f:
        offset = f["E_elec_J"].id.get_offset() or f["E_elec_J"].id.get_chunk_info(0).byte_offset
    raw = bytearray(before)
    raw[offset + 8:offset + 24] = bytes(16)  # inside the stored chunk: its Fletcher-32 no longer matches
    shard.write_bytes(bytes(raw))
    res = aj.sweep(_spec(), cube, shards=tmp_path / "shards")
    assert res.recomputed_damaged == 1 and 0 < res.computed_cells < res.cells and res.complete
    with h5py.File(shard, "r") as f, h5py.File(path.parent / "shards" / shard.name, "r") as g:
        for k in g:
            np.testing.assert_array_equal(f[k][()], g[k][()])

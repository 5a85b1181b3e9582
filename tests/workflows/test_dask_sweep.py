"""Distributed sweeps on a real LocalCluster (2 worker processes, loopback): same cube, bit for bit."""

import os
import signal

import h5py
import pytest

distributed = pytest.importorskip("distributed")

import ankle_jax as aj  # noqa: E402
from ankle_jax.store import cube
from ankle_jax.workflows import dask_sweep
from ankle_jax import space

SPEC = {
    "topology": "sea_ups",
    "axes": {"n": {"logspace": [100, 500, 12]}, "k_s": {"logspace": [200, 2000, 5], "rigid": True},
             "k_p": {"linspace": [0, 1200, 6]}, "theta_eq_deg": {"linspace": [-6, 4, 4]}},
    "gait": {"samples": 200},
    "run": {"chunk_cells": 200},
}


def spec():
    return space.GridSpec.from_dict(SPEC)


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    path = tmp_path_factory.mktemp("ref") / "in_process.h5"
    aj.sweep(spec(), path)
    return path


@pytest.fixture(scope="module")
def client():
    c, lc = dask_sweep.client_for(cluster="local:2")
    yield c
    c.close()
    lc.close()


def assert_same_cube(a, b):
    with h5py.File(a, "r") as fa, h5py.File(b, "r") as fb:
        for name in cube.METRICS + ("done",):
            x, y = fa[name][...], fb[name][...]
            assert x.dtype == y.dtype and x.shape == y.shape
            assert x.tobytes() == y.tobytes(), name


def test_local_cluster_equals_in_process(reference, client, tmp_path):
    out = tmp_path / "dask.h5"
    res = aj.sweep(spec(), out, source=dask_sweep.chunk_source(client))
    assert res.complete and res.chunks > 4
    assert_same_cube(reference, out)
    # every chunk ran on a worker process, never in the client
    assert os.getpid() not in set(client.run(os.getpid).values())


def test_lost_worker_is_retried_and_cube_complete(reference, client, tmp_path):
    out = tmp_path / "killed.h5"
    pids = list(client.run(os.getpid).values())
    written = []

    def progress(done, total):
        written.append(done)
        if len(written) == 2:  # mid-sweep: kill one worker process outright
            os.kill(pids[0], signal.SIGKILL)

    res = aj.sweep(spec(), out, source=dask_sweep.chunk_source(client), progress=progress)
    assert res.complete
    assert_same_cube(reference, out)
    client.wait_for_workers(2, timeout=60)  # the nanny restarted it


def test_chunks_whose_inputs_are_lost_are_resubmitted_with_fresh_ones(reference, client, tmp_path, monkeypatch):
    """Mid-sweep the scattered inputs go (as when their last copy dies with a worker: Dask cancels
    every chunk that needs them): those chunks are resubmitted with re-scattered inputs and the cube
    is the in-process one. Where a chunk may not be resubmitted, one line names it and the cube
    keeps what was written (the same call resumes it)."""
    from ankle_jax.errors import InputError

    real, scattered = client.scatter, []

    def scatter(*a, **k):
        scattered.append(real(*a, **k))
        return scattered[-1]

    monkeypatch.setattr(client, "scatter", scatter)

    def lose_inputs_at(n):
        written = []

        def progress(done, total):
            written.append(done)
            if len(written) == n:
                client.cancel(scattered[-1], force=True)
        return progress

    out = tmp_path / "lost.h5"
    with pytest.raises(InputError, match=r"scheduler/cluster: chunk \d+ was lost 1 time \(.*rerun"):
        aj.sweep(spec(), out, source=dask_sweep.chunk_source(client, resubmits=0), progress=lose_inputs_at(1))
    with h5py.File(out, "r") as f:
        assert 0 < int(f["done"][...].sum()) < f["done"].size
    scattered.clear()
    res = aj.sweep(spec(), out, source=dask_sweep.chunk_source(client), progress=lose_inputs_at(1))
    assert res.complete and len(scattered) == 2  # scattered again, once
    assert_same_cube(reference, out)


def test_bad_cluster_argument():
    from ankle_jax.errors import InputError

    for bad in ("local", "local:0", "k8s:3", "local:x"):
        with pytest.raises(InputError, match="cluster"):
            dask_sweep.parse_cluster(bad)


def test_sharded_cube_is_a_virtual_view_equal_to_in_process(reference, client, tmp_path, monkeypatch):
    """Workers write shard files; the cube's metrics are virtual datasets over them."""
    out, shards = tmp_path / "cube" / "sharded.h5", tmp_path / "cube" / "shards"
    out.parent.mkdir()
    # first half in process (the client writes the shards), then resumed on the cluster
    half = aj.sweep(spec(), out, shards=shards, max_chunks=5)
    assert not half.complete
    res = aj.sweep(spec(), out, shards=shards, source=dask_sweep.chunk_source(client))
    assert res.complete
    assert len(list(shards.glob("chunk_*.h5"))) == res.chunks
    with h5py.File(out, "r") as f:
        assert f["E_elec_J"].is_virtual
    monkeypatch.chdir(tmp_path)  # relative shard paths resolve from the cube's folder
    assert_same_cube(reference, out)
    import xarray as xr

    with xr.open_dataset(out, engine="h5netcdf", phony_dims="sort") as ds:
        ref = xr.open_dataset(reference, engine="h5netcdf", phony_dims="sort")
        assert float(ds.E_elec_J.sum()) == float(ref.E_elec_J.sum())
        ref.close()
    with pytest.raises(aj.DifferentSweepError, match="different sweep"):  # a contiguous run into it refuses
        aj.sweep(spec(), out)


# --- every kind of sweep file on the cluster: the in-process file, dataset for dataset ------------

@pytest.fixture(scope="module")
def kinds(tmp_path_factory, run_cli):
    """test_one_writer's tiny inputs of each kind and their in-process files."""
    from storage.test_one_writer import _inputs, command

    d = tmp_path_factory.mktemp("kinds")
    inp = _inputs(d / "in")
    ref = {}
    for kind in ("set", "drive", "drive_set", "set_front", "drive_all"):
        ref[kind] = d / f"ref_{kind}.h5"
        r = run_cli(*command(kind, inp, ref[kind]))
        assert r.exit_code == 0, r.output
    return inp, ref


def _never_here(*a, **k):
    raise AssertionError("a chunk was computed in the writing process")


@pytest.mark.parametrize("kind", ["set", "drive", "set_front", "drive_all"])
def test_every_kind_on_the_cluster_is_the_in_process_file(kinds, client, run_cli, tmp_path, monkeypatch, kind):
    """``--scheduler ADDRESS`` (the shared LocalCluster) for a set sweep, a drive file over one gait (its
    optima, and every design), and the paper motors' fronts over a set (a grid spec keeping the front):
    every dataset byte-identical to the in-process file (a drive file over a set with fronts kept:
    the last test, through a lost worker)."""
    from storage.test_one_writer import _same_as, command
    from ankle_jax.workflows import _sweep

    inp, ref = kinds
    monkeypatch.setattr(_sweep, "run_here", _never_here)
    out = tmp_path / f"{kind}.h5"
    r = run_cli(*command(kind, inp, out), "--scheduler", client.scheduler.address)
    assert r.exit_code == 0, r.output
    _same_as(out, ref[kind])


def test_flags_that_do_not_apply_are_refused_in_one_line(kinds, run_cli, tmp_path):
    inp, _ = kinds
    for args, words in (
            (["sweep", inp["setgrid"], "--gait-set", inp["set"], "--shards", tmp_path / "s"], ["--shards", "gait set"]),
            (["sweep", inp["drives"], "--shards", tmp_path / "s"], ["--shards", "catalog drives"]),
            (["drives", inp["drives"], "--cluster", "local:2"], ["--cluster", "-o"]),
            (["drives", inp["drives"], "-o", tmp_path / "x.h5", "--cluster", "k8s:2"], ["--cluster", "local:N"]),
            (["sweep", inp["setgrid"], "--gait-set", inp["set"], "--cluster", "local:1", "--scheduler", "tcp://x:1"],
             ["--scheduler/--cluster", "not both"])):
        r = run_cli(*args, "--quiet")
        assert r.one_line_error(*words), r.output
    assert not list(tmp_path.iterdir())


def test_lost_worker_during_a_drive_sweep_still_gives_the_in_process_file(kinds, client, run_cli, tmp_path,
                                                                          monkeypatch):
    """A drive file over a set, fronts kept, on the cluster (``sweep`` on the drive spec takes the
    flags as ``drives`` does), one worker killed after the first block is stored: its blocks are
    recomputed elsewhere, and every dataset is byte-identical to the in-process file."""
    from storage.test_one_writer import _same_as
    from ankle_jax.workflows import _sweep

    inp, ref = kinds
    monkeypatch.setattr(_sweep, "run_here", _never_here)
    client.wait_for_workers(2, timeout=60)
    pids = list(client.run(os.getpid).values())
    real = cube.CubeWriter.write_chunk
    stored = []

    def write_chunk(self, cid, arrays):
        real(self, cid, arrays)
        stored.append(cid)
        if len(stored) == 1:
            os.kill(pids[0], signal.SIGKILL)

    monkeypatch.setattr(cube.CubeWriter, "write_chunk", write_chunk)
    out = tmp_path / "killed.h5"
    r = run_cli("sweep", inp["drivesset"], "-o", out, "--quiet", "--scheduler", client.scheduler.address)
    assert r.exit_code == 0, r.output
    assert len(stored) == 8  # one block per drive
    _same_as(out, ref["drive_set"])

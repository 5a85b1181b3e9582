"""The cube's writes run in one writer thread behind the computation (``_sweep.WRITE_BEHIND``):
the cube equals a serial sweep's dataset for dataset, a signal during a write keeps that chunk and
stops cleanly, and an exception on either side surfaces as the same error, with no thread left."""

import faulthandler
import json
import os
import signal
import threading
import time

import h5py
import numpy as np
import pytest

import ankle_jax as aj
from ankle_jax.store import cube
from ankle_jax import space
from ankle_jax.errors import StorageError
from ankle_jax.workflows import _sweep
from grids import PEA_CHUNKED_TOML

#: 2 motors × 40 n × 100 k_p × 25 θ_eq cut into 25 chunks (8000 cells each): a few seconds.
GRID = PEA_CHUNKED_TOML.format(chunk_cells=8000)
REDUCED = GRID.replace('topology = "pea"', 'topology = "pea"\nreduce = ["theta_eq_deg"]')


@pytest.fixture(autouse=True)
def no_hang():
    """A hang (a writer never joined) fails the test with the threads' stacks instead of stalling CI."""
    faulthandler.dump_traceback_later(120, exit=True)
    yield
    faulthandler.cancel_dump_traceback_later()
    assert not [t for t in threading.enumerate() if t.name == "ankle-jax cube writer"]


def _spec(tmp_path, text=GRID):
    cfg = tmp_path / "grid.toml"
    cfg.write_text(text)
    return space.GridSpec.load(cfg)


def _sweep_with(monkeypatch, behind: bool, spec, path, **kw):
    monkeypatch.setattr(_sweep, "WRITE_BEHIND", behind)
    return aj.sweep(spec, path, **kw)


def assert_same_cube(a, b):
    """Every dataset equal (values, dtype, shape, chunking, filters) and every attribute equal,
    but the cube's ``created`` and ``version``."""
    with h5py.File(a, "r") as fa, h5py.File(b, "r") as fb:
        names_a, names_b = [], []
        fa.visit(names_a.append)
        fb.visit(names_b.append)
        assert names_a == names_b
        for name in names_a:
            x, y = fa[name], fb[name]
            attrs_x, attrs_y = dict(x.attrs), dict(y.attrs)
            if isinstance(x, h5py.Dataset):
                assert (x.dtype, x.shape, x.chunks, x.compression, x.shuffle, x.fletcher32) == \
                       (y.dtype, y.shape, y.chunks, y.compression, y.shuffle, y.fletcher32), name
                vx, vy = x[()], y[()]
                same = vx.tolist() == vy.tolist() if x.dtype.kind == "O" else np.asarray(vx).tobytes() == np.asarray(vy).tobytes()
                assert same, name
                attrs_x.pop("DIMENSION_LIST", None), attrs_y.pop("DIMENSION_LIST", None)  # object references
                attrs_x.pop("REFERENCE_LIST", None), attrs_y.pop("REFERENCE_LIST", None)
            assert attrs_x.keys() == attrs_y.keys(), name
            for k in attrs_x:
                assert np.array_equal(attrs_x[k], attrs_y[k]), (name, k)
        top_a, top_b = dict(fa.attrs), dict(fb.attrs)
        meta_a, meta_b = json.loads(top_a.pop("meta")), json.loads(top_b.pop("meta"))
        top_a.pop("meta_sha256"), top_b.pop("meta_sha256")  # of the text, creation time included (checked on read)
        for m in (meta_a, meta_b):
            m.pop("created"), m.pop("version")
        assert meta_a == meta_b and top_a.keys() == top_b.keys()
        assert all(np.array_equal(top_a[k], top_b[k]) for k in top_a)


@pytest.mark.parametrize("text", [GRID, REDUCED], ids=["full", "reduced"])
def test_write_behind_equals_serial(tmp_path, monkeypatch, text):
    spec = _spec(tmp_path, text)
    a, b = tmp_path / "behind.h5", tmp_path / "serial.h5"
    seen = []
    ra = _sweep_with(monkeypatch, True, spec, a, progress=lambda d, t: seen.append((d, t)))
    rb = _sweep_with(monkeypatch, False, spec, b)
    assert ra.complete and rb.complete and ra.computed_cells == rb.computed_cells == spec.cells
    assert seen[-1] == (spec.cells, spec.cells) and len(seen) == ra.chunks  # progress after every chunk
    assert [d for d, _ in seen] == sorted(d for d, _ in seen)
    assert_same_cube(a, b)


def _slow_writes(monkeypatch, on_write):
    """Wrap ``CubeWriter.write_chunk``: ``on_write(k)`` runs in the writer before the k-th write (0-based)."""
    orig, count = cube.CubeWriter.write_chunk, [0]

    def write_chunk(self, cid, arrays):
        k, count[0] = count[0], count[0] + 1
        on_write(k)
        return orig(self, cid, arrays)

    monkeypatch.setattr(cube.CubeWriter, "write_chunk", write_chunk)
    return count


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_signal_during_a_write_keeps_that_chunk(tmp_path, monkeypatch, sig):
    """The signal comes while the writer thread is inside chunk 3's write: that chunk is completed,
    no later one is written, the file closes cleanly, and a rerun resumes to the serial cube."""
    spec = _spec(tmp_path)
    a, b = tmp_path / "a.h5", tmp_path / "b.h5"

    def on_write(k):
        if k == 3:
            assert threading.current_thread().name == "ankle-jax cube writer"
            os.kill(os.getpid(), sig)  # handled in the main thread while this write goes on
            time.sleep(0.3)

    count = _slow_writes(monkeypatch, on_write)
    monkeypatch.setattr(_sweep, "WRITE_BEHIND", True)
    with pytest.raises(_sweep.Interrupted) as e:
        aj.sweep(spec, a)
    assert e.value.signum == sig and "4 of 25 chunks" in str(e.value)
    assert count[0] == 4
    with h5py.File(a, "r") as f:  # closed cleanly: a plain HDF5 reader opens it
        assert int(f["done"][...].sum()) == 4
    monkeypatch.undo()
    res = _sweep_with(monkeypatch, True, spec, a)
    assert res.complete and res.computed_cells == spec.cells - 4 * 8000
    _sweep_with(monkeypatch, False, spec, b)
    assert_same_cube(a, b)


def test_writer_error_surfaces_as_the_same_error(tmp_path, monkeypatch):
    """A write failing in the writer thread: the sweep raises that StorageError, the chunks written
    before it stay done, and nothing hangs."""
    spec = _spec(tmp_path)
    a = tmp_path / "a.h5"

    def on_write(k):
        if k == 5:
            raise StorageError("output", f"no space left on device while writing {a}; 5 of 25 chunks are stored "
                                         f"and kept; rerun to resume once space is freed")

    _slow_writes(monkeypatch, on_write)
    monkeypatch.setattr(_sweep, "WRITE_BEHIND", True)
    with pytest.raises(StorageError, match="5 of 25 chunks are stored"):
        aj.sweep(spec, a)
    with cube.open(a) as c:
        assert int(c.done.sum()) == 5


def test_compute_error_surfaces_and_keeps_what_was_computed(tmp_path, monkeypatch):
    """The chunk source raising (a failed computation): the chunks it yielded before are written,
    the error propagates unchanged, and a rerun resumes."""
    spec = _spec(tmp_path)
    a = tmp_path / "a.h5"

    class Boom(RuntimeError):
        pass

    def failing(task, todo):  # a source is given the sweep's ChunkTask
        for i, item in enumerate(_sweep.run_here(task, todo)):
            if i == 6:
                raise Boom("XLA ran out of memory")
            yield item

    monkeypatch.setattr(_sweep, "WRITE_BEHIND", True)
    with pytest.raises(Boom, match="out of memory"):
        aj.sweep(spec, a, source=failing)
    with cube.open(a) as c:
        assert int(c.done.sum()) == 6
    assert aj.sweep(spec, a).complete


def test_default_writes_behind_only_where_the_chunks_are_computed_elsewhere(monkeypatch):
    """In process on the CPU, XLA already computes the next chunk on every core during a write;
    a writer thread beside it measured slower there. A chunk source (Dask) gets the writer thread."""
    monkeypatch.setattr(_sweep, "WRITE_BEHIND", None)
    assert _sweep._write_behind(None) is False
    assert _sweep._write_behind(lambda plan, todo: iter(())) is True
    monkeypatch.setattr(_sweep, "WRITE_BEHIND", True)
    assert _sweep._write_behind(None) is True

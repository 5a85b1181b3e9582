"""Running a plain grid sweep: the single, resumable writer of a cube.

``sweep(spec, path)`` computes the chunks of ``grid.make_plan`` (in process, or from any chunk
source such as Dask) into a plain cube; ``write_sweep`` is the one writer loop of every kind
(plain, set and drive files): resume, progress, interruption live there, the plain cube's
metadata here. The public entry point for every kind, in memory too, is
``workflows._space.sweep``.
"""

from __future__ import annotations

import contextlib
import dataclasses
import datetime as _dt
import hashlib
import os
import signal
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import NamedTuple

import jax
import numpy as np

from ankle_jax.physics import catalog as catalog_mod
from ankle_jax.store import cube
from ankle_jax.physics import gait as gait_mod
from ankle_jax import space
from ankle_jax.engine import grid
from ankle_jax._json import dumps
from ankle_jax._precision import in_float64, precision, x64_enabled
from ankle_jax._version import __version__
from ankle_jax.errors import DifferentSweepError, InputError


class Interrupted(Exception):
    """A sweep stopped by SIGINT/SIGTERM between chunks; the cube holds every finished chunk.

    ``signum`` is the signal that stopped it (the CLI exits 128 + signum: 130 or 143).
    """

    def __init__(self, message: str, signum: int = signal.SIGINT):
        super().__init__(message)
        self.signum = signum


class SweepResult(NamedTuple):
    """Summary of one ``sweep`` call."""

    path: str
    topology: str
    cells: int  # of the whole grid
    chunks: int
    computed_cells: int  # by this call (a resumed sweep computes only the missing chunks)
    seconds: float
    complete: bool
    recomputed_damaged: int = 0  # finished chunks of a resumed cube that failed their checksums, recomputed

    @property
    def rate(self) -> float:
        """Cells computed per second by this call."""
        return self.computed_cells / self.seconds if self.seconds > 0 else float("nan")


# ---------------------------------------------------------------------------------------------
# what a cube records about its sweep

def identity(spec: space.GridSpec, gait, catalog, plan: grid.Plan) -> dict:
    """What must match for a cube to be resumed (each part hashed separately, named on mismatch)."""
    sub = catalog.subset(list(spec.motors))
    parts = {
        "topology": spec.topology,
        "grid": {a: v for a, v in spec.axes.items()},
        "gait": dict(source=gait_mod.display_name(gait.source), sha256=gait.sha256, mass=gait.mass,
                     harmonics=gait.harmonics, samples=gait.samples, stride_time=gait.stride_time),
        "model": spec.options.asdict() | {"regen": spec.regen},
        "motors": {"names": list(sub.names), "entries": list(sub.entries)},
        "reduction": list(spec.reduce),
        "chunking": list(plan.tile),
        "layout": "shards" if plan.shard_dir else "contiguous",
    }
    return {k: hashlib.sha256(dumps(v).encode()).hexdigest()[:16] for k, v in parts.items()}


def metadata(spec: space.GridSpec, gait, catalog, plan: grid.Plan) -> dict:
    sub = catalog.subset(list(spec.motors))
    return {
        "gait": dict(source=gait_mod.display_name(gait.source), sha256=gait.sha256, mass=gait.mass,
                     harmonics=gait.harmonics, samples=gait.samples, stride_time=gait.stride_time,
                     stride_time_arg=spec.gait["stride_time"],
                     smoothing=f"Fourier series, {gait.harmonics} harmonics"),
        "options": spec.options.asdict(),
        "motors": {"names": list(sub.names), "entries": list(sub.entries)},
        "regen": spec.regen,
        "objective": spec.objective,
        "reduce": list(spec.reduce),
        "grid_spec": without_directories(spec.source),
        "grid": {a: v for a, v in spec.axes.items()},
        "kernel": plan.kernel,
        "dtype": "float32",
        "version": __version__,
        "created": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        "identity": identity(spec, gait, catalog, plan),
    }


def without_directories(doc: dict) -> dict:
    """The grid spec as given, with file names in place of the user's paths (gait CSV, motor catalogs)."""
    doc = dict(doc)
    if isinstance(doc.get("gait"), dict) and isinstance(doc["gait"].get("source"), str):
        doc["gait"] = {**doc["gait"], "source": gait_mod.display_name(doc["gait"]["source"])}
    if isinstance(doc.get("motors_files"), list):
        doc["motors_files"] = [Path(p).name if isinstance(p, str) else p for p in doc["motors_files"]]
    return doc


def identity_fingerprint(ident: dict) -> str:
    return hashlib.sha256(dumps(ident).encode()).hexdigest()


def plan_key(plan: grid.Plan) -> str:
    """The sweep's fingerprint (what a cube must match to be resumed), e.g. to key remote caches."""
    return identity_fingerprint(identity(plan.spec, plan.gait, plan.catalog, plan))


# ---------------------------------------------------------------------------------------------
# the pieces of a run

def plan_of(spec: space.GridSpec, *, kernel: str = "fast", force: bool = False) -> grid.Plan:
    """The gait, catalog and compiled plan of a spec (``force``: accept an implausible gait)."""
    catalog = catalog_mod.load_catalog(*spec.motors_files)
    g = spec.gait
    try:
        gait = gait_mod.load(g["source"], mass=g["mass"], stride_time=g["stride_time"], harmonics=g["harmonics"],
                             samples=g["samples"], force=force)
    except InputError as e:  # the spec's field: gait.source (the file), not the evaluate flag's name
        raise InputError("gait.source" if e.field == "gait" else e.field, e.message) from None
    return grid.make_plan(spec, gait, catalog, kernel=kernel)


@dataclasses.dataclass(frozen=True)
class ChunkTask:
    """A sweep's chunks as pure work that any process can run, for every kind of sweep file.

    ``build(*inputs)`` makes the state every chunk needs (a compiled plan; once per process),
    then ``chunk(state, cid)`` gives ``(cid, arrays)`` (arrays None where the chunk function
    wrote the chunk's shard itself). Both are module-level functions and ``inputs`` small and
    picklable, so a chunk source can run them anywhere (``dask_sweep.chunk_source``); nothing
    in them touches the sweep's file. ``key`` names the sweep (what a process caches its built
    state under); ``x64`` is ``x64_enabled()`` where the task was made: the work runs in that
    precision wherever it runs, so a chunk's values do not depend on who computed it.
    """

    key: str
    build: Callable
    inputs: tuple
    chunk: Callable
    x64: bool
    here: object = dataclasses.field(default=None, compare=False, repr=False)  # the state, if built here already


def chunk_task(key: str, build: Callable, inputs: tuple, chunk: Callable, *, here=None) -> ChunkTask:
    """A ``ChunkTask`` in the caller's precision (``here``: ``build(*inputs)``, where the caller has it)."""
    return ChunkTask(key, build, tuple(inputs), chunk, x64_enabled(), here)


def run_here(task: ChunkTask, todo: list[int]):
    """The chunk source of a ``ChunkTask`` in this process: build once, then each chunk in order."""
    state = task.here
    if state is None:
        with precision(task.x64):
            state = task.build(*task.inputs)
    for cid in todo:
        with precision(task.x64):
            out = task.chunk(state, cid)
        yield out


def _plain_state(spec: space.GridSpec, gait, catalog, kernel: str, shard_dir: str | None) -> grid.Plan:
    plan = grid.make_plan(spec, gait, catalog, kernel=kernel)
    plan.shard_dir = shard_dir
    return plan


def _plain_chunk(plan: grid.Plan, cid: int):
    """One chunk of a plain grid; for a sharded cube written to its shard file (shared storage) and None."""
    arrays = grid.compute_chunk(plan, cid)
    if plan.shard_dir is None:
        return cid, arrays
    cube.write_shard(Path(plan.shard_dir) / cube.shard_name(cid), arrays, plan.spec.compression)
    return cid, None


def plain_task(plan: grid.Plan) -> ChunkTask:
    """The ``ChunkTask`` of a plain grid's plan (keyed by the sweep's fingerprint and shard folder)."""
    key = hashlib.sha256(f"{plan_key(plan)}|{plan.shard_dir}".encode()).hexdigest()
    return chunk_task(key, _plain_state, (plan.spec, plan.gait, plan.catalog, plan.kernel, plan.shard_dir),
                      _plain_chunk)


def in_process(plan: grid.Plan, todo: list[int]):
    """The default chunk source: computes here, dispatching the next chunk before storing the last."""
    pending = None
    for cid in todo + [None]:
        nxt = (cid, plan.fn(grid.chunk_origin(plan, cid))) if cid is not None else None  # async dispatch
        if pending is not None:
            pcid, raw = pending
            yield pcid, grid.finish_chunk(plan, pcid, jax.device_get(raw))
        pending = nxt


def chunk_cells(axes: dict, cube_tile) -> Callable[[int], int]:
    """Chunk id -> the grid cells of its tile (``grid.tile_slices`` over the grid ``axes``), for progress."""
    shape = [len(v) for v in axes.values()]
    return lambda cid: int(np.prod([s.stop - s.start for s in grid.tile_slices(cid, shape, cube_tile)]))


def check_output_path(path: Path):
    parent = path.parent if str(path.parent) else Path(".")
    if path.is_dir():
        raise InputError("output", f"{path} is a directory")
    if not parent.is_dir():
        raise InputError("output", f"directory {parent} does not exist")
    if not os.access(parent, os.W_OK) or (path.exists() and not os.access(path, os.W_OK)):
        raise InputError("output", f"cannot write {path}: permission denied")


def _shard_dir(shards) -> str:
    d = Path(shards)
    try:
        d.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise InputError("shards", f"cannot create directory {d}: {e.strerror}") from None
    if not os.access(d, os.W_OK):
        raise InputError("shards", f"cannot write to {d}")
    return str(d.resolve())


def temp_name(path: Path) -> Path:
    """A temporary file beside ``path``, unique to this process (pid and random), hidden."""
    return path.with_name(f".{path.name}.{os.getpid()}.{os.urandom(4).hex()}.new")


def samples_hash(gait) -> str:
    """sha256 of what a gait gives the model: its float64 samples (values and derivatives), dt, mass."""
    h = hashlib.sha256()
    for a in (gait.angle, gait.torque, np.asarray(gait.dt), np.asarray(gait.mass)):
        h.update(np.ascontiguousarray(np.asarray(a, np.float64)).tobytes())
    return h.hexdigest()[:16]


def hash_parts(parts: dict) -> dict:
    """part -> 16 hex digits of the sha256 of its canonical JSON (what ``open_writer`` compares)."""
    return {k: hashlib.sha256(dumps(v).encode()).hexdigest()[:16] for k, v in parts.items()}


def open_writer(path: Path, identity: dict, create, *, overwrite: bool) -> cube.CubeWriter:
    """The one writer of a sweep file: resume the one at ``path`` if its identity matches (else
    ``DifferentSweepError`` naming the first part that differs), or ``create(tmp)`` a new one in a
    temporary file renamed onto ``path`` once created (an old file is replaced only by a valid new
    one). Call it holding ``cube.writer_lock(path)``."""
    if path.exists() and not overwrite:
        try:
            theirs = cube.stored_identity(path)
        except InputError as e:
            raise InputError("output", f"{path} exists and is not a resumable cube ({e.message}); "
                                       "use --overwrite to replace it") from None
        diff = [k for k, v in identity.items() if theirs.get(k) != v] + [k for k in theirs if k not in identity]
        if diff:
            raise DifferentSweepError("output", f"{path} holds a different sweep ({diff[0]} differs); choose another "
                                                "-o (or --overwrite to replace that cube)")
        return cube.CubeWriter.resume(path)
    tmp = temp_name(path)
    try:
        writer = create(tmp)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    os.replace(tmp, path)  # the old file is replaced only by a valid new one
    writer.path = path
    return writer


class Written(NamedTuple):
    """What one ``write_sweep`` call did."""

    chunks: int  # written by this call
    cells: int  # in the chunks written by this call (``cells_of``)
    complete: bool
    damaged: int  # finished chunks of a resumed file that failed their checksums, recomputed
    seconds: float  # from the first chunk's computation to the file's close


def write_sweep(path: Path, identity: dict, create, task: ChunkTask, *, overwrite: bool, source=None, here=None,
                on_start=None, progress=None, cells_of=None, max_chunks: int | None = None,
                plan: grid.Plan | None = None) -> Written:
    """The one writer loop of every kind. Holding the lock: open the one writer (``open_writer``),
    verify a resumed file's chunks (the damaged ones are recomputed), write the first ``max_chunks``
    (default all) chunks not done, computed by ``source(task, todo)`` (default ``here``, else
    ``run_here``; e.g. ``dask_sweep.chunk_source``, whose chunks are written behind their
    computation, ``_write_behind``), a sharded ``plan``'s to their shard files, stop after the chunk
    in which SIGINT/SIGTERM came (``Interrupted``), close. ``on_start()`` once the file is open and
    verified (its inputs accepted), before the first chunk; ``progress(done)`` after each chunk is
    stored, ``done`` the cells of the file's finished chunks (``cells_of(cid)``, default 1 a chunk)."""
    cells_of = cells_of or (lambda cid: 1)
    with cube.writer_lock(path):
        writer = open_writer(path, identity, create, overwrite=overwrite)
        counts = [0, 0, None]  # chunks and cells written, the file's finished cells (for progress)

        def stored(cid):
            counts[0] += 1
            counts[1] += cells_of(cid)
            if progress is not None:
                counts[2] += cells_of(cid)
                progress(counts[2])

        try:
            damaged = writer.verify()
            if on_start is not None:
                on_start()
            todo = [int(c) for c in np.flatnonzero(~writer.done)][:max_chunks]
            if progress is not None:
                counts[2] = sum(cells_of(c) for c in np.flatnonzero(writer.done))
            t0 = time.perf_counter()
            with _stop_on_signals() as stop:
                if todo:
                    chunks = (source or here or run_here)(task, todo)
                    _store(writer, chunks, stop, stored, behind=_write_behind(source), plan=plan)
        finally:
            writer.close()  # everything flushed so far stays valid
    if stop:
        raise Interrupted(f"interrupted: {int(writer.done.sum())} of {writer.done.size} chunks are in {path}; "
                          "rerun the same command to resume", stop[0])
    return Written(counts[0], counts[1], bool(writer.done.all()), len(damaged), time.perf_counter() - t0)


@contextlib.contextmanager
def _stop_on_signals():
    """A list that SIGINT/SIGTERM append to (checked between chunks, so a signal never lands mid-write)."""
    stop: list[int] = []
    handlers = {}
    if threading.current_thread() is threading.main_thread():
        for sig in (signal.SIGINT, signal.SIGTERM):
            handlers[sig] = signal.signal(sig, lambda signum, frame: stop.append(signum))
    try:
        yield stop
    finally:
        for sig, h in handlers.items():
            signal.signal(sig, h)


#: Write behind compute: True, the cube's writes (compression, checksums, HDF5) run in one writer
#: thread while the next chunk is computed or fetched; False, in the calling thread between chunks.
#: None (default): behind for chunks computed elsewhere (a Dask source) or on an accelerator; in
#: this process on the CPU the in-process source already computes the next chunk during a write,
#: XLA using every core, and a writer thread beside it only adds contention (benchmarks/README.md).
WRITE_BEHIND: bool | None = None


def _write_behind(source) -> bool:
    if WRITE_BEHIND is not None:
        return WRITE_BEHIND
    return source is not None or jax.default_backend() != "cpu"


def _store(writer: cube.CubeWriter, chunks, stop: list, on_chunk, *, behind: bool = False,
           plan: grid.Plan | None = None) -> None:
    """Write every (chunk id, arrays) of ``chunks``, stopping after the chunk in which a signal came
    (``behind``: from a writer thread, ``_WriteBehind``); a sharded ``plan``'s chunks go to their
    shard files (unless the source wrote them: arrays None)."""

    def write(cid, arrays):
        if plan is not None and plan.shard_dir and arrays is not None:
            cube.write_shard(Path(plan.shard_dir) / cube.shard_name(cid), arrays, plan.spec.compression)
            arrays = None
        writer.write_chunk(cid, arrays)
        on_chunk(cid)

    try:
        if not behind:
            for cid, arrays in chunks:
                write(cid, arrays)
                if stop:
                    break
            return
        behind = _WriteBehind(write, stop)
        try:
            for item in chunks:
                if stop or not behind.hand(item):
                    break
        except BaseException:
            behind.finish(raise_error=False)  # the chunk being written is completed; then the compute error
            raise
        behind.finish()
    finally:
        chunks.close()  # drop work in flight


class _WriteBehind:
    """The cube's single writer thread: takes one chunk at a time from the computing thread.

    ``hand`` returns once the writer has taken the chunk (so at most one computed chunk waits
    beside the one being written, and the chunk source's own look-ahead keeps the next one
    computing). All HDF5 access of the sweep happens in this thread while it runs (h5py is not
    thread-parallel; compression and checksums release the GIL for most of their time, and JAX
    releases it while computing). After a signal (``stop``) the chunk being written is finished
    and no other is taken. An exception in the writer ends it; ``hand`` then returns False and
    ``finish`` raises that exception in the calling thread.
    """

    def __init__(self, write, stop: list):
        self._write, self._stop = write, stop
        self._cv = threading.Condition()
        self._slot = None  # the chunk handed over and not yet taken
        self._closing = False
        self.error: BaseException | None = None
        self._thread = threading.Thread(target=self._run, name="ankle-jax cube writer", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while True:
            with self._cv:
                while self._slot is None and not self._closing:
                    self._cv.wait()
                if self._closing or self._stop:  # finished, or a signal came: a chunk handed over is dropped
                    self._closing = True
                    self._cv.notify_all()
                    return
                item, self._slot = self._slot, None
                self._cv.notify_all()
            try:
                self._write(*item)
            except BaseException as e:  # handed to the computing thread, raised there
                with self._cv:
                    self.error = e
                    self._cv.notify_all()
                return

    def hand(self, item) -> bool:
        """Give the writer the next chunk; wait until it takes it. False: the writer failed or stopped."""
        with self._cv:
            self._slot = item
            self._cv.notify_all()
            while self._slot is not None:
                if self.error is not None or self._closing or not self._thread.is_alive():
                    self._slot = None  # dropped: the writer will not take it
                    return False
                self._cv.wait(0.05)  # a signal's handler runs in between
        return self.error is None

    def finish(self, *, raise_error: bool = True) -> None:
        """Let the writer complete what it took, end the thread; raise its error, if any."""
        with self._cv:
            self._closing = True
            self._cv.notify_all()
        while self._thread.is_alive():
            self._thread.join(0.05)  # wakes for signals' handlers (which only record the signal)
        if raise_error and self.error is not None:
            raise self.error


# ---------------------------------------------------------------------------------------------
# entry points

@in_float64
def sweep(spec: space.GridSpec, path, *, overwrite: bool = False, progress=None, kernel: str = "fast",
          max_chunks: int | None = None, source=None, shards=None, force: bool = False,
          on_estimate=None) -> SweepResult:
    """Sweep ``spec`` into the cube at ``path``, resuming a matching cube.

    ``progress(done_cells, total_cells)`` is called after each chunk is stored (from the writer
    thread where the cube's writes run behind the computation of the next chunk, ``WRITE_BEHIND``).
    SIGINT (Ctrl-C) or SIGTERM stops between chunks (a chunk being written is completed), closes
    the cube cleanly with every finished chunk and raises ``Interrupted``; rerunning resumes.
    ``source(task, todo)`` yields ``(chunk id, arrays)`` in any order for the ``ChunkTask`` of the
    plan (``plain_task``; default ``in_process``; ``dask_sweep.chunk_source`` farms them to a cluster):
    whoever computes, this process is the only writer of the cube. With ``shards`` (a
    directory) each chunk goes to its own shard file there (written by whoever computed it; a
    source yields None for a chunk whose shard it wrote) and the cube's metrics are HDF5
    virtual datasets over the shards, so the cube writer moves no bulk data. An existing cube
    of another sweep raises ``DifferentSweepError`` unless ``overwrite``.

    Before any work the cost is estimated (``grid.estimate``): a sweep whose cube would not fit
    the free space at ``path``, or whose chunks would not fit the available memory, is refused
    with the estimate unless ``force``; ``force`` also accepts a gait outside the plausible
    ranges of a human stride (``gait.load``). ``on_estimate(estimate)`` is called once the
    inputs are accepted and the cube is open, before the first chunk.
    """
    path = Path(path)
    check_output_path(path)
    est = grid.estimate(spec)
    grid.check_estimate(est, path, force=force)
    plan = plan_of(spec, kernel=kernel, force=force)
    if shards is not None:
        plan.shard_dir = _shard_dir(shards)
    meta = metadata(spec, plan.gait, plan.catalog, plan)
    shards = os.path.relpath(plan.shard_dir, path.resolve().parent) if plan.shard_dir else None
    create = lambda tmp: cube.CubeWriter.create(  # noqa: E731
        tmp, topology=plan.spec.topology, grid=plan.grid, tile=plan.cube_tile, reduced_over=plan.spec.reduce,
        meta=meta, fingerprint=identity_fingerprint(meta["identity"]), compression=plan.spec.compression, shards=shards,
        gait=plan.gait)
    w = write_sweep(path, meta["identity"], create, plain_task(plan), overwrite=overwrite, source=source,
                    here=lambda task, todo: in_process(plan, todo), plan=plan, max_chunks=max_chunks,
                    on_start=None if on_estimate is None else lambda: on_estimate(est),
                    cells_of=chunk_cells(plan.grid, plan.cube_tile),
                    progress=None if progress is None else lambda done: progress(done, spec.cells))
    return SweepResult(str(path), spec.topology, spec.cells, plan.n_chunks, w.cells, w.seconds, w.complete, w.damaged)


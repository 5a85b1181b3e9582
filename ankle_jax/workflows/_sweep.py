"""Sweeps into files of every kind, all written by the one resumable writer loop.

``write_sweep`` is the one writer loop (lock, open or resume, verify, the chunks not done from
any chunk source, stop on SIGINT/SIGTERM between chunks, close), fed by a ``ChunkTask`` that this
process (``run_here``) or Dask (``dask_sweep.chunk_source``) computes. Each kind's layout and
identity sit beside it: ``sweep`` (plain cubes: the chunks of ``grid.make_plan``, shards),
``sweep_set_to`` (gait-set cubes: a ``condition`` dimension and the day's aggregates) and
``sweep_drives_to`` (drive files: catalog drives, or paper motors keeping fronts, over one gait
or a day). The public entry point for every kind, in memory too, is ``workflows._space.sweep``.
"""

from __future__ import annotations

import contextlib
import dataclasses
import datetime as _dt
import hashlib
import math
import os
import signal
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import NamedTuple

import jax
import numpy as np

from ankle_jax import quantities, space
from ankle_jax._json import dumps
from ankle_jax._precision import in_float64, precision, x64_enabled
from ankle_jax._version import __version__
from ankle_jax.errors import DifferentSweepError, InputError
from ankle_jax.physics import catalog as catalog_mod
from ankle_jax.physics import gait as gait_mod
from ankle_jax.physics import model
from ankle_jax.physics.gaitset import GaitSet
from ankle_jax.space import DRIVE_OBJECTIVES, SPRING_AXES
from ankle_jax.store import cube
from ankle_jax.store import dataset as store
from ankle_jax.engine import drive_sweep, grid
from ankle_jax.engine.drive_sweep import DriveSweep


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
        # the objective beside regen only where it is not the energy: earlier cubes keep their identity
        "model": spec.options.asdict() | {"regen": spec.regen} | ({"objective": spec.metric} if spec.metric else {})
        | cap_meta(spec),
        "motors": {"names": list(sub.names), "entries": list(sub.entries)},
        "reduction": list(spec.reduce),
        "chunking": list(plan.tile),
        "layout": "shards" if plan.shard_dir else "contiguous",
    }
    return {k: hashlib.sha256(dumps(v).encode()).hexdigest()[:16] for k, v in parts.items()}


def cap_meta(spec: space.GridSpec) -> dict:
    """``{"max_energy_J": cap}`` of a capped grid sweep (J per stride; over a set J per day), else nothing:
    cubes swept without one keep their metadata and identity."""
    return {"max_energy_J": float(spec.max_energy_J)} if math.isfinite(spec.max_energy_J) else {}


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
        **cap_meta(spec),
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


def set_meta(spec: space.GridSpec, set_path: str | None) -> dict:
    """What a set cube records of how it was asked for: the grid spec as given (file names only) and,
    for a set from a file, the file's path (explore's evaluate commands reload the day from it)."""
    return {"grid_spec": without_directories(spec.source), **({"gait_set_path": set_path} if set_path else {})}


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
# plain cubes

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
    existed = path.exists()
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
    if w.complete:
        check_cap_met(path, spec, existed, "feasible", "max_energy_J", "J per stride")
    return SweepResult(str(path), spec.topology, spec.cells, plan.n_chunks, w.cells, w.seconds, w.complete, w.damaged)


def check_cap_met(path: Path, spec: space.GridSpec, existed: bool, flag: str, field: str, unit: str) -> None:
    """A capped sweep that stores no design feasible under its cap is bad input: one line naming the cap,
    and the file this call made is not kept (as a drive sweep's)."""
    from ankle_jax.store import cube, dataset as store

    if not math.isfinite(spec.max_energy_J):
        return
    if flag == "feasible":  # a plain cube: its one reader
        with cube.open(path) as c:
            met = bool(np.asarray(c["feasible"][...]).any())
    else:
        met = bool(store.open_dataset(path, variables=[flag])[flag].values.any())
    if not met:
        if not existed:
            path.unlink(missing_ok=True)
        raise InputError(field, f"no design of {spec.cells:.4g} is feasible under {spec.max_energy_J:g} {unit}"
                                + ("; nothing written" if not existed else ""))


# ---------------------------------------------------------------------------------------------
# gait-set cubes

#: The day's aggregates of every file swept over a gait set (a set cube, a drive file over a day), their
#: comments; their units are the registry's (``units``). Each kind stores them at its own precision.
DAY_AGGREGATES = {
    "E_elec_weighted_J": "the day's energy: the sum over conditions of weight x E_elec_J",
    "E_elec_noregen_weighted_J": "the day's energy without regeneration",
    "feasible_all": "within every limit in every condition",
    "binding_condition": "index into condition of the largest constraint ratio",
    "binding_ratio": "the largest constraint ratio over every limit and condition, the binding condition's "
                     "(1: at its limit)",
    "actuator_mass_day_kg": "the actuator's mass for the day: its drive's and the springs sized for the heaviest "
                            "condition"}


def day_attrs(name: str, note: str = "") -> dict:
    """The attributes of one of ``DAY_AGGREGATES``: units, comment (and ``note`` after it, e.g. which
    motors have no mass), and the flag's ``bool``."""
    comment = DAY_AGGREGATES[name] + (f"; {note}" if note else "")
    return {"units": units(name), "comment": comment} | ({"bool": True} if name == "feasible_all" else {})


def sweep_set(spec: space.GridSpec, gait_set: GaitSet, *, kernel: str = "fast", max_cells: int = 20_000_000,
              progress=None):
    """Sweep ``spec`` over every condition of ``gait_set`` into an ``xarray.Dataset`` (``spec.gait``
    is not used): ``sweep_set_to`` a temporary set cube, read back by ``store.open_dataset``.

    ``progress(done_cells, total_cells)`` after each chunk. Grids over ``max_cells`` stored cells
    times conditions (about 52 bytes each) are refused before any work.
    """
    import tempfile

    from ankle_jax.store import dataset as store

    stored = spec.cells // int(np.prod([len(spec.axes[a]) for a in spec.reduce] or [1]))
    if stored * len(gait_set) > max_cells:  # ~13 float32 arrays per stored cell and condition
        raise InputError("spec", f"{stored} stored cells x {len(gait_set)} conditions is more than "
                                 f"max_cells={max_cells} for an in-memory set sweep (reduce over more axes, "
                                 f"use a coarser grid, or write a set cube)")
    with tempfile.TemporaryDirectory(prefix="ankle-jax-set-") as d:
        path = Path(d) / "set.h5"
        sweep_set_to(path, spec, gait_set, kernel=kernel, progress=progress)
        return store.open_dataset(path).load()


class SetSweepResult(NamedTuple):
    """Summary of one ``sweep_set_to`` call."""

    path: str
    chunks: int
    computed_chunks: int  # by this call (a resumed sweep computes only the missing chunks)
    seconds: float
    complete: bool


def conditions_coords(gait_set: GaitSet) -> dict:
    """The ``condition`` (names) and ``weight`` (strides per day, UDUNITS "day-1") coordinates of every
    file swept over a set."""
    return {"condition": (("condition",), np.asarray(gait_set.names), {"units": "", "comment": "condition name"}),
            "weight": (("condition",), gait_set.weights, {"units": "day-1", "comment": "strides per day"})}


def set_identity(spec: space.GridSpec, gait_set: GaitSet, catalog, plan, kernel: str) -> dict:
    """What must match for a set cube to be resumed, each part hashed (named when it differs):
    each condition's samples (angle, torque, dt, mass) and weight, the motors' catalog rows, the
    grid, the model options, the objective and reduction, and the chunking."""

    sub = catalog.subset(list(spec.motors))
    parts = {f"condition {c.name!r} (gait samples)": samples_hash(c.gait) for c in gait_set.conditions}
    parts |= {"conditions and weights": dict(zip(gait_set.names, gait_set.weights.tolist())),
              "topology": spec.topology, "grid": {a: np.asarray(v).tolist() for a, v in plan.grid.items()},
              "motors (catalog rows)": {"names": list(sub.names), "entries": list(sub.entries)},
              "model": spec.options.asdict() | {"regen": spec.regen},
              # the day's energy by its earlier name, so that cubes of earlier releases resume
              "objective": spec.objective if spec.objective_name.startswith("weighted ") else spec.objective_name,
              "reduction": list(spec.reduce), "chunking": [kernel, list(plan.tile), list(plan.cube_tile)],
              **{f"cap ({k}, J per day)": v for k, v in cap_meta(spec).items()}}
    return hash_parts(parts)


def set_estimate(spec: space.GridSpec, n_conditions: int):
    """``grid.estimate`` of one gait, scaled to a set: per-condition metrics plus the day's aggregates
    on disk, C times the compute (a chunk's memory is that of one gait's: its tile is 1/C)."""
    est = grid.estimate(spec)
    scale = n_conditions + 1
    return dataclasses.replace(est, cells=est.cells * n_conditions, raw_bytes=est.raw_bytes * scale,
                               disk_bytes=est.disk_bytes * scale, seconds=est.seconds * n_conditions)


def _set_state(spec: space.GridSpec, gait_set: GaitSet, catalog, kernel: str):
    return grid.make_plan(spec, gait_set, catalog, kernel=kernel)


def _set_chunk(plan, cid: int):
    """One chunk of a set cube: every condition's slabs and the day's aggregates."""
    return cid, grid.compute_chunk(plan, cid)


@in_float64
def sweep_set_to(path, spec: space.GridSpec, gait_set: GaitSet, *, meta: dict | None = None, kernel: str = "fast",
                 overwrite: bool = False, progress=None, force: bool = False, source=None,
                 on_estimate=None) -> SetSweepResult:
    """Sweep ``spec`` over every condition of ``gait_set`` into the set cube at ``path``, chunk by chunk,
    through the one cube writer (format "2": lock, checksums, disk reservation, resume).

    The lock is taken before anything is opened or replaced. A rerun of the same sweep
    (``set_identity``) resumes an unfinished cube, recomputing only missing chunks and those
    that fail their checksums; another sweep is refused naming what differs, unless
    ``overwrite``. The estimate is checked first (``force`` skips it) and given to
    ``on_estimate(estimate)`` before any work. SIGINT/SIGTERM stop it
    after the chunk in flight (``Interrupted``). ``progress(done_cells, total_cells)``.
    ``meta``: extra metadata to store (e.g. the grid spec as given). ``source``: who computes the
    chunks (default this process; ``dask_sweep.chunk_source`` a cluster), this process writing
    them: the same file either way.
    """
    from ankle_jax.store import cube

    path = Path(path)
    check_output_path(path)
    existed = path.exists()
    catalog = catalog_mod.load_catalog(*spec.motors_files)
    plan = grid.make_plan(spec, gait_set, catalog, kernel=kernel)
    ident = set_identity(spec, gait_set, catalog, plan, kernel)
    motors = catalog.subset(list(spec.motors))
    full_meta = {**(meta or {}), "gait_set": gait_set.source, "gait_set_sha256": gait_set.sha256,
                 "motors": list(spec.motors), "options": spec.options.asdict(),
                 "motor_tables": dict(zip(motors.names, motors.entries)), "regen": spec.regen,
                 "topology": spec.topology, "objective": spec.objective_name, **cap_meta(spec),
                 "reduced_over": list(spec.reduce), "weights": dict(zip(gait_set.names, gait_set.weights.tolist())),
                 "kernel": kernel, "identity": ident}
    est = set_estimate(spec, len(gait_set))
    grid.check_estimate(est, path, force=force)
    axes = tuple(cube.dim(a) for a in plan.grid if a not in spec.reduce)  # the one layout's dims
    coords = {cube.dim(a): ((cube.dim(a),), np.asarray(plan.grid[a]), cube.dim_attrs(a))
              for a in plan.grid if a not in spec.reduce}
    coords |= cube.paper_drive_coords(plan.grid["motor"], None if "n" in spec.reduce else plan.grid["n"])
    coords |= conditions_coords(gait_set)
    coords |= {cube.dim(f"grid_{a}"): ((cube.dim(f"grid_{a}"),), np.asarray(plan.grid[a]),
                                       {"units": quantities.get(a).storage_unit}) for a in spec.reduce}
    variables = {m.name: (("condition", *axes), np.uint8 if m.name == "feasible" else np.float32,
                          0 if m.name == "feasible" else np.nan,
                          {"units": m.storage_unit} | ({"bool": True} if m.name == "feasible" else {}))
                 for m in quantities.METRICS}
    note = catalog_mod.massless_note(m for m in spec.motors if "mass_kg" not in full_meta["motor_tables"][m])
    variables |= {n: (axes, np.uint8 if n == "feasible_all" else np.int32 if n == "binding_condition" else np.float32,
                      0 if n == "feasible_all" else -1 if n == "binding_condition" else np.nan,
                      day_attrs(n, note if n == "actuator_mass_day_kg" else ""))
                  for n in grid.AGGREGATES}
    variables |= {cube.dim(f"argmin_{a}"): (axes, np.int32, -1, {"units": "1",
                                                                 "comment": f"index into {cube.dim(f'grid_{a}')}"})
                  for a in spec.reduce}
    grid_shape = [len(v) for v in plan.grid.values()]
    chunking = {"tile": {"grid_shape": grid_shape, "tile": list(map(int, plan.cube_tile)),
                         "grid_axes": [cube.dim(a) for a in plan.grid], "reduced_over": [cube.dim(a) for a in spec.reduce]}}

    def create(tmp):
        return cube.CubeWriter.create_dataset(
            tmp, kind="set", coords=coords, variables=variables, chunking=chunking, meta=full_meta, identity=ident,
            attrs={"topology": spec.topology}, gaits={c.name: c.gait for c in gait_set.conditions},
            compression=spec.compression)

    task = chunk_task(identity_fingerprint(ident), _set_state,
                      (spec, gait_set, catalog, kernel), _set_chunk, here=plan)
    t0 = time.perf_counter()
    w = write_sweep(path, ident, create, task, overwrite=overwrite, source=source,
                    cells_of=chunk_cells(plan.grid, plan.cube_tile),
                    on_start=None if on_estimate is None else lambda: on_estimate(est),
                    progress=None if progress is None else lambda done: progress(done, spec.cells))
    if w.complete:
        check_cap_met(path, spec, existed, "feasible_all", "objective.max_energy_Wh_per_day", "J per day "
                      f"({spec.max_energy_J / quantities.J_PER_WH:.4g} Wh) in every condition")
    return SetSweepResult(str(path), plan.n_chunks, w.chunks, time.perf_counter() - t0, w.complete)


# ---------------------------------------------------------------------------------------------
# drive files

_UNITS = {"ratio": "1", "best_config": "1", "config": "1", "binding_condition": "1", "feasible_all": "1"}


def units(name: str) -> str:
    """The ``units`` attribute of a stored variable (the registry's UDUNITS spelling, as a grid's cube has
    it: a spring configuration's ``spring_k_s`` is in N*m/rad as the ``k_s`` dim is; "" for labels and
    flags)."""
    if name in _UNITS:
        return _UNITS[name]
    q = quantities.REGISTRY.get(name) or quantities.REGISTRY.get(name.removeprefix("spring_"))  # spring_k_s: k_s
    return q.storage_unit if q is not None else ""


def _file_state(catalog, pairs, stage, configs, gait, options, sweep: dict, timing: dict):
    """What each block of a drive file needs: the sweep's plan (its blocks' ``timing`` summed into
    the dict given: the caller's where the blocks run in its process; none where every design is
    stored) and the float64 re-evaluation's inputs."""
    plan = None if sweep["keep"] == "all" else drive_sweep.drive_plan(
        catalog, pairs, stage, configs, gait, options, timing=timing,
        **{k: v for k, v in sweep.items() if k != "dims"})
    return plan, (catalog, pairs, stage, configs, gait, options, sweep)


def _every_design(state, b: int):
    """One block of a file that stores every design: each (drive, stage ratio, spring configuration)
    evaluated in float64, the configurations unravelled onto the spring dims."""
    _, (catalog, pairs, stage, configs, gait, options, sweep) = state
    chunk, sizes = sweep["chunk"], sweep["dims"]
    part = pairs[b * chunk:(b + 1) * chunk]
    which = np.broadcast_to(np.arange(len(configs["k_s"])), (len(part), len(stage), len(configs["k_s"])))
    cells = drive_sweep.block_cells(catalog, part, stage, configs, np.ascontiguousarray(which), gait, options,
                                    stage_efficiency=sweep["stage_efficiency"])
    out = {}
    for k, x in cells.items():
        if k in ("n", *SPRING_AXES):  # coordinates of the file
            continue
        x = x.reshape(x.shape[:-1] + tuple(sizes.values()))
        out[k] = x.astype(np.uint8) if x.dtype == bool else x
    return b, out


def _file_chunk(state, b: int):
    """One block of a drive file: its optima (or fronts) and every stored cell re-evaluated in float64."""
    plan, (catalog, pairs, stage, configs, gait, options, sweep) = state
    if sweep["keep"] == "all":
        return _every_design(state, b)
    arrays = drive_sweep.drive_block(plan, b)
    chunk, front, kept = sweep["chunk"], sweep["keep"] == "front", sweep["dims"]  # the kept spring dims' sizes
    if kept:  # each group's reduction on the kept spring dims
        arrays = {k: v.reshape(v.shape[:2] + tuple(kept.values()) + v.shape[3:]) for k, v in arrays.items()}
    c = arrays["best_config"]
    cells = drive_sweep.block_cells(catalog, pairs[b * chunk:b * chunk + len(c)], stage, configs,
                                    arrays["front"] if front else c, gait, options,
                                    stage_efficiency=sweep["stage_efficiency"])
    out = {"best_config": c, "objective_value": arrays["best_value"]}
    if front:
        out |= {"front_config": arrays["front"], "front_truncated": arrays["front_truncated"]}
    return b, {k: x.astype(np.uint8) if x.dtype == bool else x for k, x in (out | cells).items()
               if k not in kept}  # a kept axis's values: the file's coordinates


#: The ``catalog`` a drive file of paper motors records (its rows: the motors' TOML tables).
PAPER = "paper"


def sweep_drives_to(path, catalog, pairs, stage_ratios, configs: dict, gait, options: model.ModelOptions, *,
                    objective: str = "E_elec_J", energy_cap: float = math.inf, stage_efficiency: float = 1.0,
                    chunk: int = 64, meta: dict | None = None, overwrite: bool = False, force: bool = False,
                    progress=None, keep: str = "argmin", front_size: int = 32, on_estimate=None,
                    source=None, spring_axes: dict | None = None, kept=()) -> DriveSweep:
    """``drive_sweep.drive_blocks`` into the drive file at ``path``, each chunk of drives (× every stage
    ratio) re-evaluated in float64 (``block_cells``) and written by the one cube writer when done.

    ``gait``: one gait, or a gait set (the limits in every condition, the day's energy; each
    condition's metrics along ``condition``, the day's aggregates beside them). ``keep="front"``:
    every point of each (drive, stage ratio)'s (energy, actuator mass) front along ``front``.
    ``keep="all"``: no reduction, every design evaluated in float64 and stored along the dims of
    ``spring_axes`` (the spring axes swept, name -> values, in ``SPRING_AXES`` order; ``configs``
    is their product), as a grid's cube stores them. ``kept`` (with ``spring_axes``): spring axes
    not reduced over, each a dim of the file after ``ratio``: one optimum (or front) per drive,
    stage ratio and value of the kept axes.
    The writer's lock is taken before anything is computed or opened (a second writer is refused
    at once); the same call resumes an unfinished file (identity: the strides' samples and weights,
    the catalog rows, drives, stage ratios, springs, model, objective, cap, stage efficiency, what
    is kept and chunking; another is refused naming what differs unless ``overwrite``). The
    estimate (file size, a chunk's memory, time) is checked first (``force`` skips it) and given to
    ``on_estimate(estimate)`` before any work. ``source``:
    who computes the blocks (default this process; ``dask_sweep.chunk_source`` a cluster), this
    process writing them: the same file either way (``timing`` counts the blocks computed here
    only). Returns the sweep read back from the file.
    """
    from ankle_jax.physics.gaitset import GaitSet

    path = Path(path)
    check_output_path(path)
    pairs, stage = tuple(tuple(p) for p in pairs), np.asarray(stage_ratios, np.float64)
    drive_sweep.check_drive_sweep(stage, objective=objective, keep=keep,  # before any file is touched
                                  names=tuple(gait.names) if hasattr(gait, "names") else None)
    D, S, C = len(pairs), len(stage), len(configs["k_s"])
    every = keep == "all"
    kept = tuple(a for a in SPRING_AXES if a in kept)
    if kept and every:
        raise InputError("kept", "keep='all' keeps every spring axis already")
    axes = _spring_dims(configs, spring_axes) if every or kept else {}
    if set(kept) - set(axes):
        raise InputError("kept", f"{sorted(set(kept) - set(axes))} are not spring axes of this sweep")
    dims = axes if every else {k: axes[k] for k in kept}
    groups = drive_sweep.config_groups(axes, kept)
    G = 1 if groups is None else len(groups)
    many = isinstance(gait, GaitSet)
    gaits = {c.name: c.gait for c in gait.conditions} if many else {"gait": gait}
    F = front_size if keep == "front" else 0
    n_samples = sum(int(g.samples) for g in gaits.values())
    est = drive_sweep.estimate(D, S * G, C // G, n_samples, chunk, conditions=len(gaits), front=F, every=every)
    grid.check_estimate(est, path, force=force)
    paper = isinstance(catalog, catalog_mod.Catalog)
    if paper:  # the motors' TOML tables: the file rebuilds each ideal-gearbox drive from them
        rows = {"motors": {m: dict(catalog.entries[catalog.names.index(m)]) for m in sorted({m for m, _ in pairs})},
                "gearboxes": {}}
    else:
        rows = {"motors": {m: catalog.motors[m] for m in sorted({m for m, _ in pairs})},
                "gearboxes": {g: catalog.gearboxes[g] for g in sorted({g for _, g in pairs if g is not None})}}
    opts = dataclasses.asdict(options)
    values = {t: {k: {f: v for f, v in r.items() if f != "where"} for k, r in rs.items()}  # not the file's path
              for t, rs in rows.items()}
    strides = {n: samples_hash(g) for n, g in gaits.items()} if many else samples_hash(gait)
    parts = {"gait samples": strides, "catalog rows": values, "drives": pairs, "stage_ratio": stage,
             "springs": configs, "model": opts, "objective": [objective, energy_cap, stage_efficiency],
             "chunking": chunk}
    if many:
        parts["weights"] = gait.weights
    if F:
        parts["keep"] = ["front", F]
    if every:
        parts["keep"] = ["all", list(dims)]
    if kept:
        parts["reduce"] = [a for a in SPRING_AXES if a not in kept]
    ident = hash_parts(parts)
    full_meta = {**(meta or {}), "objective": objective, "max_energy_J": energy_cap,
                 "stage_efficiency": stage_efficiency, "options": opts,
                 "catalog": PAPER if paper else catalog.source, "catalog_rows": rows, "pairs": pairs,
                 "cells": D * S * C, "identity": ident, "keep": keep}
    massless = [m for m in rows["motors"] if paper and "mass_kg" not in rows["motors"][m]]
    if paper:
        full_meta |= {"drives": "paper", "ratio": "n (an ideal gearbox: r_g = 1, ratio holds n)"}
    if massless:
        full_meta["actuator_mass"] = catalog_mod.massless_note(massless)
    if kept:
        full_meta["reduced_over"] = [a for a in SPRING_AXES if a not in kept]
    if many:
        full_meta |= {"gait_set": gait.source, "gait_set_sha256": gait.sha256,
                      "weights": dict(zip(gait.names, gait.weights.tolist()))}
    cell = ("drive", "ratio", *dims, *(("front",) if F else ()))
    optimum = ("drive", "ratio", *dims)  # one optimum (or front) per drive, stage ratio and kept value
    per = (("condition",) if many else ()) + cell
    # n, and the springs stored or kept along a dim: coordinates
    names = (*(a for a in SPRING_AXES if a not in dims), *model.Metrics._fields, *model.DriveMetrics._fields)
    what = "each front point" if F else "each design" if every else "the optimum"
    variables = {} if every else {
        "best_config": (optimum, np.int64, -1, {"units": "1", "comment": "index into config (-1: none feasible)"}),
        "objective_value": (optimum, np.float64, np.inf,
                            {"units": units((quantities.per_condition(objective) or (objective,))[0]),
                             "comment": f"the sweep's {objective}"
                                        f"{' per day' if many and objective in DRIVE_OBJECTIVES else ''}"
                                        " at its optimum (inf: none feasible)"})}
    if F:
        variables["front_config"] = (cell, np.int64, -1, {"units": "1", "comment": "index into config of each point "
                                                          "of the (energy, actuator mass) front, by energy (-1: none)"})
        variables["front_truncated"] = (optimum, np.uint8, 0,
                                        {"units": "", "bool": True, "comment": f"the front had more than {F} points "
                                                                               "(the lowest-energy ones kept)"})
    for k in names:
        flag = k in ("feasible", "valid")
        variables[k] = (cell if k in SPRING_AXES else per, np.uint8 if flag else np.float64,
                        0 if flag else np.nan,
                        {"units": units(k), "comment": f"{what} re-evaluated in float64 (evaluate_drive)"
                         + (" in each condition" if many and k not in SPRING_AXES else "")
                         + (f"; {catalog_mod.massless_note(massless)}" if massless and k == "actuator_mass_kg" else "")}
                        | ({"bool": True} if flag else {}))
    if many:
        note = catalog_mod.massless_note(massless) if massless else ""
        variables |= {k: (cell, np.uint8 if k == "feasible_all" else np.int64 if k == "binding_condition" else np.float64,
                          0 if k == "feasible_all" else -1 if k == "binding_condition" else np.nan,
                          day_attrs(k, note if k == "actuator_mass_day_kg" else ""))
                      for k in DAY_AGGREGATES}
    if paper:  # a paper motor is its own drive: no gearbox to name, its ratio axis is n itself (as a grid's)
        motors = [m for m, _ in pairs]
        coords = {"drive": (("drive",), np.asarray(motors), cube.dim_attrs("motor")),
                  **cube.paper_drive_coords(motors, stage)}
        ratio = cube.DIM_COMMENTS["ratio"]
    else:
        labels = {"drive": ([f"{m}+{g}" for m, g in pairs], "motor key + gearbox key"),
                  "motor": ([m for m, _ in pairs], "catalog motor key"),
                  "gearbox": ([str(g) for _, g in pairs], "catalog gearbox key")}
        ratio = "final stage ratio r_s"
        coords = {k: (("drive",), np.asarray(v), {"units": "", "comment": c}) for k, (v, c) in labels.items()}
        r_g = np.asarray(catalog.drives(pairs)[1].gearbox_ratio, np.float64)
        coords["gearbox_ratio"] = (("drive",), r_g, {"units": "1", "comment": "r_g: n = gearbox_ratio x ratio"})
        coords["n"] = (("drive", "ratio"), cube.gear_ratios(r_g, stage), cube.N_ATTRS)
    coords["ratio"] = (("ratio",), stage, {"units": "1", "comment": ratio})
    # the spring axes kept (every one where every design is stored) are dims, as a grid's
    coords |= {k: ((k,), np.asarray(v, np.float64), cube.dim_attrs(k)) for k, v in dims.items()}
    if not every:
        coords["config"] = (("config",), np.arange(C, dtype=np.int64), {"units": "1",
                                                                        "comment": "spring configuration index"})
        coords |= {f"spring_{k}": (("config",), np.asarray(configs[k], np.float64),
                                   {"units": units(k), "comment": "spring axis of the configurations swept"})
                   for k in SPRING_AXES}
    if many:
        coords |= conditions_coords(gait)
    if F:
        coords["front"] = (("front",), np.arange(F, dtype=np.int64), {"units": "1", "comment": "point of the front, "
                                                                                              "lowest energy first"})

    def create(tmp):
        return cube.CubeWriter.create_dataset(tmp, kind="drive", coords=coords, variables=variables,
                                              chunking={"blocks": {"dim": "drive", "size": int(chunk)}},
                                              meta=full_meta, identity=ident, gaits=gaits)

    sweep = dict(objective=objective, energy_cap=energy_cap, stage_efficiency=stage_efficiency, chunk=chunk,
                 force=force, keep=keep, front_size=max(F, 1))
    sweep["dims"] = {k: len(v) for k, v in dims.items()}  # the spring dims' sizes (every one, or the kept)
    if kept:
        sweep["groups"] = groups
    timing: dict = {}  # of the blocks computed in this process
    task = chunk_task(identity_fingerprint(ident), _file_state,
                      (catalog, pairs, stage, configs, gait, options, sweep, timing), _file_chunk)
    t0 = time.perf_counter()
    write_sweep(path, ident, create, task, overwrite=overwrite, source=source,
                on_start=None if on_estimate is None else lambda: on_estimate(est),
                cells_of=lambda cid: chunk, progress=None if progress is None else lambda n: progress(min(n, D), D))
    if every:
        best_c, best_v = _stored_optima(path, objective, many, (D, S, C))
    else:
        ds = store.open_dataset(path, variables=["best_config", "objective_value", "front_config", "front_truncated"])
        best_c, best_v = ds.best_config.values, ds.objective_value.values
    return DriveSweep(pairs, stage, configs, objective, best_c, best_v,
                      time.perf_counter() - t0, D * S * C, timing, tuple(gait.names) if many else (),
                      tuple(gait.weights.tolist()) if many else (), ds.front_config.values if F else None,
                      ds.front_truncated.values.astype(bool) if F else None)


def _spring_dims(configs: dict, spring_axes: dict | None) -> dict[str, np.ndarray]:
    """The spring dims of a file that stores every design: ``spring_axes`` (name -> values), checked
    to be the axes whose product ``configs`` is (the others at ``model.ABSENT``)."""
    if spring_axes is None:
        raise InputError("spring_axes", "the spring axes swept are the dims of a file that keeps some or stores "
                                        "every design: give them")
    axes = {k: np.asarray(spring_axes[k], np.float64) for k in SPRING_AXES if k in spring_axes}
    want = space.spring_configs(*(axes.get(k, [model.ABSENT[k]]) for k in SPRING_AXES))
    if set(spring_axes) - set(axes) or any(not np.array_equal(want[k], np.asarray(configs[k], np.float64))
                                           for k in SPRING_AXES):
        raise InputError("spring_axes", "must be the spring axes whose product the configurations are")
    return axes


def _stored_optima(path, objective: str, many: bool, shape) -> tuple[np.ndarray, np.ndarray]:
    """Per (drive, stage ratio) of a file that stores every design: the configuration of the least
    ``objective`` (over a day, the day's) among the feasible designs (-1: none) and its value (inf)."""
    name = {"E_elec_J": "E_elec_weighted_J", "actuator_mass_kg": "actuator_mass_day_kg"}[objective] if many \
        else objective
    ok_name = "feasible_all" if many else "feasible"
    ds = store.open_dataset(path, variables=[name, ok_name])
    v = np.where(ds[ok_name].values.astype(bool), ds[name].values, np.inf).reshape(shape)
    best = np.argmin(v, axis=-1)
    val = np.take_along_axis(v, best[..., None], -1)[..., 0]
    return np.where(np.isfinite(val), best, -1), val

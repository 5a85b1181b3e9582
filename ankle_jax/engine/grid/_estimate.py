"""What a sweep will cost before it starts: cells, chunks, bytes on disk, peak memory, time.

``estimate(spec)`` is arithmetic on the spec (nothing is allocated, compiled or read); ``check_estimate``
compares it with the free space where the cube goes and the memory available, and refuses (a
one-line ``InputError`` quoting the estimate) when either cannot hold the sweep. The constants
were measured with the fast kernel on 2 CPU cores (float32); they are estimates, not bounds:
compression depends on the data, and a GPU computes many times faster.
"""

from __future__ import annotations

import dataclasses
import os
import shutil
from pathlib import Path

import numpy as np

from ankle_jax import quantities
from ankle_jax.errors import InputError
from ankle_jax.engine.grid._kernels import internal_axes
from ankle_jax.engine.grid._plan import choose_tile, uses_bounds
from ankle_jax.space._spec import SPRING_AXES, GridSpec

#: Bytes of one stored cell: every stored metric (float32; feasible uint8).
CELL_BYTES = sum(np.dtype(q.dtype).itemsize for q in quantities.METRICS if q.dtype)
#: Stored size over raw size, as measured on the default grids (lzf 0.73: it is kept only on the chunks
#: it shrinks to <= 1/4, cube.LZF_KEEP_RATIO, and chunks cut by the grid's edge are stored whole;
#: gzip level 1 0.32).
COMPRESSION_RATIO = {"lzf": 0.75, "gzip": 0.35, "none": 1.0}
#: Device memory per (motor x spring configuration x time sample) of a chunk, bytes (measured ~60).
BYTES_PER_SIGNAL = 64
#: The process itself (JAX, XLA, NumPy, h5py), bytes.
BASE_MEMORY = 500e6
#: Seconds per cell and sample (the peak search over the gear ratios), and per motor, spring
#: configuration and sample (the spring and motor signals), on 2 CPU cores, the cube written
#: (``benchmarks/sweep_bench.py --e2e 1e8``: 28.4 s).
SECONDS_PER_CELL_SAMPLE = 5.5e-10
SECONDS_PER_SIGNAL = 1.6e-8
#: A reduced E_elec sweep (``_argmin``: no peak search over every cell) costs per motor, spring
#: configuration and sample about this, all included, on 2 CPU cores (``--e2e 2e8r`` and ``1e9r``:
#: 12.9 s and 68.6 s computing).
SECONDS_PER_SIGNAL_REDUCED = 1.7e-8


@dataclasses.dataclass(frozen=True)
class Estimate:
    """The cost of one sweep (bytes and seconds are estimates; see the module)."""

    cells: int  # computed
    stored_cells: int  # in the cube (fewer with reduce)
    chunks: int
    raw_bytes: int  # the cube's datasets uncompressed
    disk_bytes: int  # the cube as compressed with the spec's compression
    memory_bytes: int  # peak memory of the process
    seconds: float  # computing on 2 CPU cores
    bound_bytes: int = 0  # a drive file's fronts: the file if every front slot held a point (0: no bound)

    def summary(self) -> str:
        """One line: 'cells, chunks, ~disk (raw[; the bound]), ~peak memory, ~time'."""
        bound, expected = "", ""
        if self.bound_bytes:  # a front's empty slots are not stored: expected one point per cell
            bound = f"; a cell with none stores nothing, up to {_size(self.bound_bytes)} if every front slot holds one"
            expected = " at one front point per cell"
        return (f"{self.cells:.3g} cells in {quantities.count(self.chunks, 'chunk')}; "
                f"cube ~{_size(self.disk_bytes)}{expected} "
                f"({_size(self.raw_bytes)} raw{bound}), peak memory ~{_size(self.memory_bytes)}, "
                f"~{_duration(self.seconds)} on 2 CPU cores")


def _size(b: float) -> str:
    for unit, f in (("TB", 1e12), ("GB", 1e9), ("MB", 1e6), ("kB", 1e3)):
        if b >= f:
            return f"{b / f:.3g} {unit}"
    return f"{b:.0f} B"


def _duration(s: float) -> str:
    for unit, f in (("days", 86400.0), ("h", 3600.0), ("min", 60.0)):
        if s >= f:
            return f"{s / f:.3g} {unit}"
    return f"{s:.2g} s" if s >= 0.01 else "0.01 s"  # no exponents for what takes no time


def estimate(spec: GridSpec) -> Estimate:
    """Cells, chunks, bytes (raw and compressed), peak memory and time of sweeping ``spec``."""
    internal = internal_axes(spec)
    tile = choose_tile(spec)
    sizes = [len(internal[a]) for a in SPRING_AXES]
    chunks = int(np.prod([-(-s // t) for s, t in zip(sizes, tile)]))
    motors, gears, samples = len(spec.motors), len(internal["n"]), int(spec.gait["samples"])
    cells = spec.cells
    reduced = int(np.prod([len(spec.axes[a]) for a in spec.reduce])) if spec.reduce else 1
    stored = cells // reduced
    raw = stored * (CELL_BYTES + 4 * len(spec.reduce))  # + an int32 argmin per reduced axis
    disk = int(raw * COMPRESSION_RATIO[spec.compression])
    configs = int(np.prod(tile))  # spring configurations of one chunk
    chunk_cells = motors * gears * configs
    memory = int(BASE_MEMORY + motors * configs * samples * BYTES_PER_SIGNAL + 3 * chunk_cells * CELL_BYTES)
    if uses_bounds(spec, "fast"):
        seconds = (cells / gears) * samples * SECONDS_PER_SIGNAL_REDUCED
    else:
        seconds = cells * samples * SECONDS_PER_CELL_SAMPLE + (cells / gears) * samples * SECONDS_PER_SIGNAL
    return Estimate(cells, stored, chunks, raw, disk, memory, float(seconds))


def available_memory() -> int | None:
    """Bytes of memory available to a new process (Linux ``MemAvailable``), or None if unknown."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return None


def check_estimate(est: Estimate, path: str | os.PathLike, *, force: bool = False) -> None:
    """Refuse (InputError quoting the estimate) if the disk at ``path`` or the memory cannot hold it.

    A cube already at ``path`` counts as space the sweep can reuse. ``force`` skips the check.
    """
    if force:
        return
    path = Path(path)
    parent = path.parent if str(path.parent) else Path(".")
    hint = "pass force=True (--force) to start anyway"
    try:
        free = shutil.disk_usage(parent).free
    except OSError:
        free = None
    if free is not None:
        reuse = path.stat().st_size if path.is_file() else 0
        if est.disk_bytes > free + reuse:
            raise InputError("output", f"the cube needs ~{_size(est.disk_bytes)} ({_size(est.raw_bytes)} raw, "
                                       f"{est.cells:.3g} cells, ~{_duration(est.seconds)}) but {parent} has "
                                       f"{_size(free)} free; use fewer values, reduce over axes, or {hint}")
    mem = available_memory()
    if mem is not None and est.memory_bytes > mem:
        raise InputError("memory", f"the sweep needs ~{_size(est.memory_bytes)} of memory per chunk but "
                                   f"{_size(mem)} is available; lower gait.samples or run.chunk_cells, or {hint}")

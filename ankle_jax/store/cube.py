"""Sweep cubes: one HDF5 file per sweep (one topology, one gait, one or more motors).

Layout (format "1.2", the one layout's names: a paper motor is a drive with an ideal gearbox and
its gear ratio n the drive's ratio, ``DIMS``):
  /                 attrs: ankle_jax_cube = "1.2", topology, fingerprint, and the JSON attributes meta,
                    tile, grid_axes, reduced_over (JSON lists of the spec's axis names: motor, n,
                    k_s, k_p, theta_eq_deg), each with its sha256 beside it (``meta_sha256``, ...;
                    ``_put_json``), checked on every read
  /drive, /ratio, /k_s, /k_p, /theta_eq_deg   the stored dims (the motors, n and the topology's
                    spring axes, less the reduced ones), HDF5 dimension scales with a ``units`` attribute
  /motor, /gearbox, /gearbox_ratio   along drive: the motor's name, "" and 1 (an ideal gearbox)
  /n                (drive, ratio) where ratio is stored: n = gearbox_ratio x ratio
  /<metric>         one dataset per metric (``quantities.METRICS``), float32, NaN where
                    not computed yet; ``feasible`` is uint8 (0/1); chunked, compressed and
                    Fletcher-32 checksummed (a damaged chunk reads as a StorageError)
  /argmin_<dim>     reduced cubes only: index into /grid/<axis> of the best design over the
                    reduced axes (-1 where not computed); argmin_ratio for a reduced n
  /grid/<axis>      the full values of every grid axis (reduced ones included)
  /grid_<dim>       a reduced axis's values at the root (a dimension scale, as a set file has them)
  /chunk            the work chunk ids (0..N-1), the dimension scale of /done
  /done             uint8 per work chunk (tile), written after the chunk's data and flushed;
                    Fletcher-32 checksummed
  /gait             the gait swept (angle, torque: (4, samples) float64; dt; source name, sha256,
                    mass, harmonics, samples, stride_time), so ``Cube.gait()`` needs no file
  /refined, /pareto extra groups written by other tools (write_group; set cubes and drive files too)

Crash safety: the writer keeps the file in HDF5 SWMR mode, so a killed writer leaves a file
whose datasets are readable up to the last flush; ``done`` is set only after the chunk's data
is flushed. A killed writer leaves HDF5's "open for write" superblock flag set; ``open`` then
reads in SWMR mode, and the resuming writer (holding the cube's lock file) clears the flag,
as h5clear would. Before HDF5 writes a chunk, the writer reserves its disk space, so a full disk
stops the sweep cleanly between chunks (HDF5 does not survive a failed write of its own). The
file opens with h5py and with xarray (engine="h5netcdf"), every dataset along named dims.

Format "1.1" (earlier releases) names the dims by the spec's axes (/motor, /n; argmin_n) and
has no /gearbox, /gearbox_ratio or 2-D /n; format "1" is "1.1" less /chunk, the checksum of /done
and the JSON attributes' sha256. Both are read (format "1"'s JSON unchecked) and resumed in their
own layout; ``store.open_dataset`` shows every one in the one layout.
"""

from __future__ import annotations

import contextlib
import errno
import hashlib
import itertools
import json
import os
import time
from collections.abc import Iterable, Iterator, Sequence
from pathlib import Path

import h5py
import numpy as np
from numpy.typing import ArrayLike

from ankle_jax.store import _hdf5
from ankle_jax.physics import catalog as catalog_mod, gait as gait_mod, model
from ankle_jax import quantities
from ankle_jax._json import dumps
from ankle_jax.errors import InputError, StorageError
from ankle_jax.engine.grid._tiles import storage_slices, tile_grid

#: plain cubes: format "1.1" in the one layout's dim names (drive, ratio) with the drives' coordinates
FORMAT = "1.2"
#: plain cubes of earlier releases, read and resumed in their own layout: "1.1" (dims named by the
#: spec's axes, motor and n) and "1" (besides, no /chunk scale and no sha256 of the JSON attributes)
FORMAT11 = "1.1"
FORMAT1 = "1"
PLAIN_FORMATS = (FORMAT, FORMAT11, FORMAT1)
#: set and drive sweeps (``CubeWriter.create_dataset``): named dims, JSON attributes checksummed
FORMAT2 = "2"
#: The groups ``write_group`` may add to any ankle-jax file: a front (``pareto``), refined designs (``refined``).
EXTRA_GROUPS = ("pareto", "refined")
AXES = ("motor", *(q.name for q in quantities.AXES))
#: The one layout's dim of each design axis the spec names otherwise: a paper motor is a drive (an
#: ideal gearbox, r_g = 1) and its gear ratio n the drive's ratio; the spring axes keep their names.
DIMS = {"motor": "drive", "n": "ratio"}
#: The design axis of each such dim (the columns of a design row: motor, n).
AXIS_OF = {d: a for a, d in DIMS.items()}


def dim(name: str) -> str:
    """The one layout's name of a design axis or of a variable named after one (``argmin_n`` ->
    ``argmin_ratio``, ``grid_n`` -> ``grid_ratio``); other names unchanged."""
    for prefix in ("argmin_", "grid_"):
        if name.startswith(prefix):
            return prefix + DIMS.get(name[len(prefix):], name[len(prefix):])
    return DIMS.get(name, name)


def axis_of(name: str) -> str:
    """The design axis (a design row's column: motor, n, or a spring's) of a dim of the one layout."""
    return AXIS_OF.get(name, name)


def paper_drive_coords(motors, ratio=None) -> dict:
    """The coordinates of paper motors as drives: name -> (dims, values, attrs) for ``motor``,
    ``gearbox`` and ``gearbox_ratio`` along ``drive`` and, with the ratio axis (n), ``n`` along
    (drive, ratio). The drive files of paper motors store the same."""
    motors = [str(m) for m in motors]
    out = {"motor": (("drive",), np.asarray(motors, dtype=np.str_), {"units": "", "comment": "motor name in the motor TOML"}),
           "gearbox": (("drive",), np.asarray(["" for _ in motors], dtype=np.str_),
                       {"units": "", "comment": "none: an ideal gearbox (r_g = 1, no limits)"}),
           "gearbox_ratio": (("drive",), np.ones(len(motors)), {"units": "1", "comment": "r_g: n = gearbox_ratio x ratio"})}
    if ratio is not None:
        out["n"] = (("drive", "ratio"), gear_ratios(np.ones(len(motors)), ratio), N_ATTRS)
    return out


#: The attributes of the ``n(drive, ratio)`` coordinate.
N_ATTRS = {"units": "1", "comment": "the gear ratio: gearbox_ratio x ratio"}


def gear_ratios(gearbox_ratio, ratio) -> np.ndarray:
    """n(drive, ratio) = r_g(drive) · ratio (float64), as the float64 re-evaluation forms each design's n."""
    return np.asarray(gearbox_ratio, np.float64)[:, None] * np.asarray(ratio, np.float64)[None, :]


#: What a paper drive's dims say (their ``comment``).
DIM_COMMENTS = {"drive": "motor name (an ideal gearbox)", "ratio": "the gear ratio n (an ideal gearbox: r_g = 1, n = ratio)",
                "k_s": "inf = rigid (no series spring)"}


def dim_attrs(axis: str) -> dict:
    """The ``units`` (and ``comment``) of the one layout's dim of a grid axis (motor, n, a spring's),
    as every writer of a grid's dims stores them."""
    units = "" if axis == "motor" else quantities.get(axis).storage_unit
    return {"units": units} | ({"comment": DIM_COMMENTS[dim(axis)]} if dim(axis) in DIM_COMMENTS else {})
METRICS = quantities.METRIC_NAMES
writer_lock = _hdf5.writer_lock
_STR = h5py.string_dtype("utf-8")
#: HDF5's Fletcher-32 checksum filter on every metric dataset (a standard filter: h5py and xarray read it)
_CHECKSUM = {"fletcher32": True}
#: bytes reserved on disk per chunk beyond its data (HDF5's metadata of the chunk and the done flag)
_RESERVE_MARGIN = 1 << 20
#: lzf cubes: a dataset's chunks stay lzf-compressed where lzf leaves at most this fraction of their
#: bytes (metrics constant along an axis, the feasible flags: 1-6 %); where it leaves more (the
#: float32 energies, powers and ratios: 40-80 %, their mantissas do not compress) they are stored
#: raw with their checksum, for ~1/10 of the CPU (benchmarks/README.md, "Writing the cube")
LZF_KEEP_RATIO = 0.25
#: a dataset stored raw is lzf-compressed again every this many chunks of a writer, to re-measure
LZF_PROBE_EVERY = 64
_SHUFFLE, _LZF, _FLETCHER32 = h5py.h5z.FILTER_SHUFFLE, h5py.h5z.FILTER_LZF, h5py.h5z.FILTER_FLETCHER32


# ---------------------------------------------------------------------------------------------
# reading

class Cube:
    """Read-only view of a sweep cube (see module docstring). Use ``cube.open(path)``."""

    def __init__(self, path):
        self.path = Path(path)
        if not self.path.exists():
            raise InputError("cube", f"{path}: no such file")
        try:
            self._f = _hdf5.h5open(self.path)
        except OSError as e:
            if _hdf5.being_written(self.path):
                raise InputError("cube", f"{path} is being written by a sweep and could not be opened for "
                                         f"{_hdf5.READ_RETRY_S:g} s; try again") from None
            raise InputError("cube", f"{path}: not a readable HDF5 file ({str(e).split('(')[0].strip()})") from None
        try:
            f = self._f
            if f.attrs.get("ankle_jax_cube") == FORMAT2:
                raise InputError("cube", f"{path} is a {f.attrs.get('kind')} file, not a plain cube (read it with "
                                         "ankle_jax.open_dataset or the commands that take one)")
            fmt = f.attrs.get("ankle_jax_cube")
            if fmt not in PLAIN_FORMATS:
                raise InputError("cube", f"{path}: not an ankle-jax cube (no ankle_jax_cube={FORMAT!r} attribute)")
            if "meta" not in f.attrs:
                raise InputError("cube", f"{path}: incomplete cube (no 'meta' attribute); remake it with the sweep")
            #: "1.2", or "1.1" / "1" for a cube of an earlier release (format "1": its JSON attributes
            #: carry no sha256)
            self.format = str(fmt)
            #: each design axis's dataset: the one layout's dim (format "1.2"), else the axis's name
            self._stored = dim if self.format == FORMAT else (lambda name: name)
            self.topology = str(f.attrs["topology"])
            self.meta, grid_axes, tile, reduced_over = _plain_json(f, path)
            self.fingerprint = str(f.attrs["fingerprint"])
            self.grid_axes, self.tile, self.reduced_over = tuple(grid_axes), tuple(tile), tuple(reduced_over)
            self.grid = {a: _read_axis(f["grid"][a]) for a in self.grid_axes}
            self.axes = {a: self.grid[a] for a in self.grid_axes if a not in self.reduced_over}
            for a, v in self.axes.items():  # two copies of each stored axis (their datasets carry no checksum)
                if not np.array_equal(_read_axis(f[self._stored(a)]), v):
                    raise StorageError("cube", f"{path}: dataset {self._stored(a)!r} is damaged (differs from "
                                               f"/grid/{a}); rerun the sweep with --overwrite")
            for a in self.reduced_over if self.format == FORMAT else ():  # the root copy of a reduced axis
                if dim(f"grid_{a}") in f and not np.array_equal(_read_axis(f[dim(f"grid_{a}")]), self.grid[a]):
                    raise StorageError("cube", f"{path}: dataset {dim(f'grid_{a}')!r} is damaged (differs from "
                                               f"/grid/{a}); rerun the sweep with --overwrite")
            self.metric_names = tuple(m for m in METRICS if m in f)
            self._done = self._read_done()
            self.grid_shape = tuple(len(self.grid[a]) for a in self.grid_axes)
            for name in self.metric_names:
                if f[name].shape != self.shape:
                    raise InputError("cube", f"{path}: dataset {name!r} has shape {f[name].shape}, expected {self.shape}")
            self._check_shards()
        except InputError:
            self._f.close()
            raise
        except (KeyError, ValueError, TypeError, OSError) as e:
            self._f.close()
            if _hdf5.being_written(self.path):
                raise InputError("cube", f"{path} is being written and could not be read yet "
                                         f"({type(e).__name__}: {e}); try again") from None
            raise InputError("cube", f"{path}: corrupted or incomplete cube ({type(e).__name__}: {e})") from None

    def _read_done(self) -> np.ndarray:
        """The done flags; StorageError when they fail their checksum (retried for ``READ_RETRY_S``
        while a writer holds the lock: it may be rewriting the chunk being read)."""
        deadline = time.monotonic() + _hdf5.READ_RETRY_S
        while True:
            try:
                return self._f["done"][...].astype(bool)
            except OSError:
                if not _hdf5.being_written(self.path) or time.monotonic() > deadline:
                    raise StorageError("cube", f"{self.path}: dataset 'done' is damaged (checksum mismatch or "
                                               "unreadable chunk); remake the cube with the sweep and --overwrite"
                                       ) from None
                time.sleep(0.05)
                with contextlib.suppress(Exception):
                    self._f["done"].refresh()

    def _check_shards(self) -> None:
        """A sharded cube's finished chunks need their shard files (a cube copied without its
        shard folder would otherwise read as all fill values, i.e. no feasible design)."""
        ds = next((self._f[n] for n in self.metric_names if self._f[n].is_virtual), None)
        if ds is None:
            return
        by_cid = _shard_files(ds, self.path)
        needed = [by_cid[c] for c in np.flatnonzero(self._done) if c in by_cid]
        missing = [p for p in needed if not p.is_file()]
        if missing:
            folder = missing[0].parent
            with contextlib.suppress(ValueError):  # named as the cube names it: beside it, or absolute
                folder = folder.relative_to(self.path.resolve().parent)
            raise InputError("cube", f"{self.path}: {len(missing)} of {len(needed)} shard files missing under "
                                     f"{folder}/ (first: {missing[0].name}); copy the shard folder along with "
                                     f"the cube")

    # -- basics
    @property
    def shape(self) -> tuple[int, ...]:
        return tuple(len(v) for v in self.axes.values())

    @property
    def complete(self) -> bool:
        return bool(self._done.all())

    @property
    def done(self) -> np.ndarray:
        return self._done.copy()

    @property
    def progress(self) -> str:
        """'k of N chunks done'."""
        return f"{int(self._done.sum())} of {self._done.size} chunks done"

    def nothing_found(self, what: str = "no feasible design in the cube") -> InputError:
        """The error for an empty answer: final for a complete cube, 'none yet' while a sweep is unfinished."""
        if self.complete:
            return InputError("cube", f"{self.path}: {what}")
        return InputError("cube", f"{self.path}: none yet ({self.progress}); rerun once the sweep has finished")

    @property
    def regen(self) -> bool:
        return bool(self.meta.get("regen", True))

    @property
    def energy(self) -> str:
        """The energy per stride the cube counts: E_elec_J, or E_elec_noregen_J where swept without
        regeneration (its objective, unless the sweep minimized another metric)."""
        return quantities.energy(self.regen)

    def close(self) -> None:
        self._f.close()

    def __enter__(self) -> "Cube":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __getitem__(self, name) -> h5py.Dataset:
        """The dataset of a metric, ``argmin_<axis>`` or a stored axis, by the spec's axis names
        (``argmin_n``, ``n``), whatever the format names it."""
        return self._f[self._stored(name)]

    # -- rebuilding the model inputs
    def gait(self) -> gait_mod.Gait:
        """The sweep's gait: from the samples stored in the cube (``/gait``), equal bit for bit to the
        gait swept; cubes written before the gait was stored rebuild it from its source."""
        if "gait" in self._f and isinstance(self._f["gait"], h5py.Group):
            g = self._f["gait"]
            a = {k: (v.decode() if isinstance(v, bytes) else v) for k, v in g.attrs.items()}
            if float(g["dt"][()]) != float(a["stride_time"]) / int(a["samples"]):  # dt carries no checksum
                raise StorageError("cube", f"{self.path}: dataset 'gait/dt' is damaged (not stride_time / samples)")
            try:
                return gait_mod.from_arrays(g["angle"][...], g["torque"][...], g["dt"][()], source=a["source"],
                                            sha256=a["sha256"], mass=a["mass"], harmonics=a["harmonics"])
            except (KeyError, OSError) as e:
                raise InputError("cube", f"{self.path}: stored gait is damaged ({type(e).__name__}: {e})") from None
        g = self.meta["gait"]
        out = gait_mod.load(g["source"], mass=g["mass"], stride_time=g.get("stride_time_arg"),
                            harmonics=g["harmonics"], samples=g["samples"], force=True)  # accepted by the sweep
        if out.sha256 != g["sha256"]:
            raise InputError("cube", f"gait {g['source']!r} changed since the sweep (sha256 differs)")
        return out

    def catalog(self) -> catalog_mod.Catalog:
        names, entries = self.meta["motors"]["names"], self.meta["motors"]["entries"]
        return catalog_mod.from_tables(dict(zip(names, entries)))

    def options(self) -> model.ModelOptions:
        return model.ModelOptions(**self.meta["options"])

    # -- iteration
    def _chunk_storage_slices(self, cid):
        return storage_slices(cid, self.grid_shape, self.tile, self.grid_axes, self.reduced_over)

    def iter_blocks(self, names: Iterable[str], *, block_cells: int = 1 << 22
                    ) -> Iterator[tuple[np.ndarray, dict[str, np.ndarray]]]:
        """Yield (flat_index int64, {name: 1-D array}) over the finished cells, each once.

        Blocks are whole work chunks, merged until about ``block_cells`` cells.
        """
        names = tuple(names)
        for n in names:
            if self._stored(n) not in self._f:
                raise InputError("cube", f"no dataset {n!r} in {self.path}")
        idx_parts, val_parts, count = [], {n: [] for n in names}, 0
        for cid in np.flatnonzero(self._done):
            sl = self._chunk_storage_slices(cid)
            sub = tuple(s.stop - s.start for s in sl)
            grids = np.meshgrid(*[np.arange(s.start, s.stop) for s in sl], indexing="ij")
            idx_parts.append(np.ravel_multi_index([g.ravel() for g in grids], self.shape).astype(np.int64))
            for n in names:
                val_parts[n].append(self._read(n, sl).reshape(-1))
            count += int(np.prod(sub))
            if count >= block_cells:
                yield np.concatenate(idx_parts), {n: np.concatenate(v) for n, v in val_parts.items()}
                idx_parts, val_parts, count = [], {n: [] for n in names}, 0
        if idx_parts:
            yield np.concatenate(idx_parts), {n: np.concatenate(v) for n, v in val_parts.items()}

    def _read(self, name: str, sl) -> np.ndarray:
        """``self[name][sl]``; a chunk failing its checksum (or unreadable) is a one-line StorageError."""
        try:
            return np.asarray(self[name][sl])
        except OSError:
            where = ", ".join(f"{a}[{s.start}:{s.stop}]" for a, s in zip(self.axes, sl)) if isinstance(sl, tuple) else ""
            raise StorageError("cube", f"{self.path}: dataset {name!r} is damaged (checksum mismatch or unreadable "
                                       f"chunk{' at ' + where if where else ''}); rerun the sweep to recompute it"
                               ) from None

    def designs(self, flat_index: ArrayLike) -> dict[str, np.ndarray]:
        """Design parameters of cells (flat indices in storage order); reduced axes: the argmin."""
        flat = np.asarray(flat_index, dtype=np.int64).reshape(-1)
        coords = np.unravel_index(flat, self.shape) if flat.size else tuple(np.zeros(0, int) for _ in self.shape)
        by_axis = dict(zip(self.axes, coords))
        out = {}
        for a in AXES:
            if a in by_axis:
                out[a] = self.axes[a][by_axis[a]]
            elif a in self.reduced_over:
                idx = _gather(self, f"argmin_{a}", coords)
                vals = self.grid[a]
                out[a] = np.where(idx >= 0, vals[np.clip(idx, 0, len(vals) - 1)], np.nan) if a != "motor" else vals[idx]
            else:
                out[a] = np.full(flat.size, model.ABSENT[a], dtype=np.float64)
        return out


def _plain_json(f: h5py.File, path) -> tuple:
    """(meta, grid_axes, tile, reduced_over) of a plain cube, checked against their sha256 (formats
    "1.2" and "1.1"; format "1" stored none)."""
    checked = f.attrs.get("ankle_jax_cube") != FORMAT1
    return tuple(_get_json(f, k, path, checked=checked) for k in ("meta", "grid_axes", "tile", "reduced_over"))


def _read_axis(ds):
    v = ds[...]
    if v.dtype.kind in "OS":
        return np.asarray([x.decode() if isinstance(x, bytes) else str(x) for x in v], dtype=np.str_)
    return np.asarray(v, dtype=np.float64)


def _gather(c: Cube, name: str, coords):
    """c[name][coords] for point coordinates, in bounded memory."""
    if c[name].size <= 1 << 24:
        return c._read(name, ())[coords]
    return np.asarray([c._read(name, tuple(int(x[i]) for x in coords)) for i in range(len(coords[0]))])


def open(path: str | os.PathLike) -> Cube:  # noqa: A001  (as builtins.open: the cube module's reader)
    """Open a cube read-only; InputError for missing, unreadable, foreign or corrupted files."""
    return Cube(path)


# ---------------------------------------------------------------------------------------------
# writing

class CubeWriter:
    """Create or resume a cube; ``write_chunk`` stores one finished chunk then marks it done."""

    def __init__(self, f: h5py.File, grid_shape=(), tile=(), grid_axes=(), reduced_over=()):
        self._f = f
        self.path = Path(f.filename)  # the file (the sweep sets the final name of a new cube it renamed)
        self.grid_shape, self.tile = tuple(grid_shape), tuple(tile)
        self.grid_axes, self.reduced_over = tuple(grid_axes), tuple(reduced_over)
        #: format "2": each variable's dims, the dims' sizes and the chunking (None: format "1", one slab)
        self._layout2 = _layout2(f) if f.attrs.get("ankle_jax_cube") == FORMAT2 else None
        self.done = f["done"][...].astype(bool)
        self._datasets: dict[str, h5py.Dataset] = {}  # kept open: a closing dataset's write error is lost
        self.failed: str | None = None  # the write error that stopped this writer
        self.damaged: set[int] = set()  # chunks found damaged by ``verify`` (rewritten whole, not read)
        self._scratch: h5py.File | None = None
        self._raw_mask: dict[str, int | None] = {}  # per dataset: filter mask of a raw chunk, None: never raw
        self._layout: dict[str, tuple] = {}  # per dataset: (chunks, shape, dtype, fill value), read once
        self._raw: dict[str, bool] = {}  # per lzf dataset: store its chunks raw (lzf measured not to pay)
        self._written = 0  # chunks written by this writer
        #: the file's name of each chunk array named by the spec's axes (argmin_n: argmin_ratio in the
        #: one layout; a file of an earlier layout keeps its names)
        self._names = {n: dim(n) for n in (f"argmin_{a}" for a in DIMS) if n not in f and dim(n) in f}

    @classmethod
    def create(cls, path: str | os.PathLike, *, topology: str, grid: dict[str, np.ndarray], tile: Sequence[int],
               reduced_over: Sequence[str] = (), meta: dict, fingerprint: str, metrics: Sequence[str] = METRICS,
               compression: str = "lzf", shards: str | None = None,
               gait: gait_mod.Gait | None = None) -> "CubeWriter":
        """New cube at ``path`` (the caller removed or renamed any old file). ``grid``: full axes, storage order.

        With ``shards`` (a directory, relative to the cube's or absolute) every metric is an HDF5
        virtual dataset over one shard file per work chunk (``shard_name``), written by whoever
        computes the chunk; unwritten shards read as the fill value, and ``done`` says which exist.
        ``gait``: stored as the ``gait`` group (its samples, float64), so the cube is self-contained.
        """
        grid_axes = tuple(grid)
        grid_shape = tuple(len(v) for v in grid.values())
        axes = [a for a in grid_axes if a not in reduced_over]
        shape = tuple(len(grid[a]) for a in axes)
        chunks = tuple(1 if a == "motor" else min(t, s) for a, t, s in zip(grid_axes, tile, grid_shape)
                       if a not in reduced_over) or None
        comp = _compression(compression)
        f = h5py.File(path, "w", libver="latest")
        try:
            f.attrs.update(ankle_jax_cube=FORMAT, topology=topology, fingerprint=fingerprint)
            for key, value in (("meta", meta), ("tile", list(map(int, tile))), ("grid_axes", list(grid_axes)),
                               ("reduced_over", list(reduced_over))):
                _put_json(f, key, value)
            g = f.create_group("grid")
            for a, v in grid.items():
                g.create_dataset(a, data=_axis_data(v))
            scales = []
            for a in axes:
                ds = f.create_dataset(dim(a), data=_axis_data(grid[a]))
                ds.attrs.update(dim_attrs(a))
                ds.make_scale(dim(a))
                scales.append(ds)
            for a in reduced_over:  # a reduced axis's values at the root too, as a set file has them
                ds = f.create_dataset(dim(f"grid_{a}"), data=_axis_data(grid[a]))
                ds.attrs.update(units=quantities.get(a).storage_unit, comment=f"the values argmin_{dim(a)} indexes")
                ds.make_scale(dim(f"grid_{a}"))
            by_dim = {s.name[1:]: s for s in scales}
            drive_coords = paper_drive_coords(grid["motor"], grid["n"] if "n" in axes else None)
            for name, (dims, v, attrs) in drive_coords.items():
                ds = f.create_dataset(name, data=_axis_data(v))
                ds.attrs.update(attrs)
                for i, d in enumerate(dims):
                    ds.dims[i].attach_scale(by_dim[d])
            names = list(metrics) + [f"argmin_{a}" for a in reduced_over]  # as the chunks (and shards) name them
            for name in names:
                if name == "feasible":
                    dt, fill = np.uint8, 0
                elif name.startswith("argmin_"):
                    dt, fill = np.int32, -1
                else:
                    dt, fill = np.float32, np.nan
                if shards is None:
                    ds = f.create_dataset(dim(name), shape=shape, dtype=dt, chunks=chunks if shape else None,
                                          fillvalue=fill, **(comp | _CHECKSUM if shape else {}))
                else:
                    ds = _virtual(f, name, shape, dt, fill, shards, grid_shape, tile, grid_axes, reduced_over)
                ds.attrs["units"] = quantities.get(name).storage_unit if name in METRICS else "1"
                if name.startswith("argmin_"):
                    ds.attrs["comment"] = f"index into /grid/{name[7:]} of the best design over the reduced axes"
                ds.attrs["coordinates"] = " ".join(drive_coords)  # CF: xarray reads them as coordinates
                for i, s in enumerate(scales):
                    ds.dims[i].attach_scale(s)
            if gait is not None:
                _write_gait(f, gait)
            n_chunks = int(np.prod(tile_grid(grid_shape, tile)))
            _put_done(f, _put_chunk_scale(f, n_chunks),
                      "1 where the work chunk (tile) is written; C order over the tiles")
            f.swmr_mode = True
        except BaseException:
            f.close()
            raise
        return cls(f, grid_shape, tile, grid_axes, reduced_over)

    @classmethod
    def create_dataset(cls, path: str | os.PathLike, *, kind: str, coords: dict, variables: dict, chunking: dict,
                       meta: dict, identity: dict, attrs: dict | None = None, gaits: dict | None = None,
                       compression: str = "lzf") -> "CubeWriter":
        """New cube of format "2" at ``path`` (set and drive sweeps): named dims, chunk by chunk.

        ``coords``: name -> (dims, values, attrs), written now (a 1-D coordinate named as its dim
        is that dim's scale); ``variables``: name -> (dims, dtype, fill, attrs), each dim a
        coordinate, filled as chunks arrive; ``chunking``: how chunk ids map to slices
        (``_chunk_slices``); ``identity``: part -> hash, compared on resume; ``gaits``: name ->
        ``Gait``, stored under /gaits; ``attrs``: plain root attributes (topology, kind).
        """
        comp = _compression(compression)
        f = h5py.File(path, "w", libver="latest")
        try:
            f.attrs.update(ankle_jax_cube=FORMAT2, kind=kind, **(attrs or {}))
            sizes = {}
            for name, (dims, v, a) in coords.items():
                ds = _put(f, name, v, a)
                sizes.update(zip(dims, ds.shape))
                if tuple(dims) == (name,):
                    ds.make_scale(name)
            n_chunks = _n_chunks(chunking, sizes)
            chunk = _put_chunk_scale(f, n_chunks)
            sizes["chunk"] = n_chunks
            all_dims = {n: list(d) for n, (d, *_) in coords.items()}
            for name, (dims, dt, fill, a) in variables.items():
                shape = tuple(sizes[d] for d in dims)
                probe = _chunk_slices(chunking, sizes, 0)
                chunks = tuple(max(1, min(n, probe[d].stop - probe[d].start)) for d, n in zip(dims, shape))
                ds = f.create_dataset(name, shape=shape, dtype=dt, chunks=chunks, fillvalue=fill,
                                      **comp, **_CHECKSUM)
                ds.attrs.update(a)
                aux = [c for c, (cd, *_) in coords.items() if tuple(cd) != (c,) and set(cd) <= set(dims)]
                if aux:  # CF: xarray reads them as coordinates of this variable (the drives' along drive, n)
                    ds.attrs["coordinates"] = " ".join(aux)
                all_dims[name] = list(dims)
            _put_done(f, chunk, "1 where the work chunk is written (after its data, flushed)")
            for name, dims in all_dims.items():
                for i, dim in enumerate(dims):
                    if name != dim:
                        f[name].dims[i].attach_scale(f[dim])
            all_dims["done"] = ["chunk"]
            _put_json(f, "variables", {n: {"dims": d, "data": n in variables,
                                           "bool": n in variables and bool(variables[n][3].get("bool"))}
                                       for n, d in all_dims.items()})
            _put_json(f, "chunking", chunking)
            _put_json(f, "meta", meta)
            _put_json(f, "identity", identity)
            if gaits:
                g = f.create_group("gaits")
                for name, gait in gaits.items():
                    h = g.create_group(name)
                    _put(h, "angle", np.asarray(gait.angle, np.float64), {})
                    _put(h, "torque", np.asarray(gait.torque, np.float64), {})
                    _put_json(h, "gait", dict(source=gait_mod.display_name(gait.source), sha256=gait.sha256,
                                              dt=float(np.asarray(gait.dt)), mass=float(gait.mass),
                                              harmonics=int(gait.harmonics), periodic=bool(gait.periodic),
                                              angle_offset_deg=float(gait.angle_offset_deg)))
                _put_json(g, "order", list(gaits))
            f.swmr_mode = True
        except BaseException:
            f.close()
            raise
        return cls(f)

    @classmethod
    def resume(cls, path: str | os.PathLike) -> "CubeWriter":
        """Reopen an existing cube for writing (clearing a killed writer's flags)."""
        _hdf5.clear_write_flags(path)
        f = _hdf5.h5write(path, libver="latest")
        try:
            if f.attrs.get("ankle_jax_cube") == FORMAT2:
                w = cls(f)
            else:
                _, grid_axes, tile, reduced_over = _plain_json(f, path)
                w = cls(f, [len(f["grid"][a]) for a in grid_axes], tile, grid_axes, reduced_over)
            f.swmr_mode = True
        except BaseException:
            f.close()
            raise
        return w

    def chunk_slices(self, cid: int) -> tuple[slice, ...]:
        return storage_slices(cid, self.grid_shape, self.tile, self.grid_axes, self.reduced_over)

    def slab(self, cid: int, name: str) -> tuple[slice, ...]:
        """Where chunk ``cid`` of variable ``name`` goes (format "1": every metric the same slab)."""
        if self._layout2 is None:
            return self.chunk_slices(cid)
        dims, sizes, chunking, _ = self._layout2
        by_dim = _chunk_slices(chunking, sizes, cid)
        return tuple(by_dim[d] for d in dims[name])

    def _chunked_names(self) -> list[str]:
        if self._layout2 is None:
            return [n for n in (*METRICS, *(self._names.get(f"argmin_{a}", f"argmin_{a}") for a in self.reduced_over))
                    if n in self._f]
        return list(self._layout2[3])

    def write_chunk(self, cid: int, arrays: dict[str, np.ndarray] | None) -> None:
        """Store one chunk (arrays shaped like its storage slab), flush, then mark it done, flush.

        ``arrays`` None: the chunk's shard file is already complete (sharded cubes); only mark it.
        A write error (no space left on device, an I/O error) raises ``StorageError`` before
        the chunk is marked done; the writer then refuses further chunks (close it).
        """
        if self.failed:
            raise StorageError("output", self.failed)
        try:
            self._reserve(sum(np.asarray(v).nbytes for v in (arrays or {}).values()))
        except OSError as e:  # nothing written yet: the file is as consistent as after the last chunk
            raise StorageError("output", _write_failure(self.path, e, int(self.done.sum()), self.done.size)) from None
        try:
            probes, filtered = [], []
            for name, v in (arrays or {}).items():
                name = self._names.get(name, name)
                if self._layout2 is not None and name in self._f and name not in self._layout2[3]:
                    continue  # a coordinate (a drive file's n): written whole when the file was made
                if self._layout2 is not None and name not in self._f:
                    continue  # a variable added since the file was made (resumed in its own layout)
                ds = self._datasets.get(name)
                if ds is None:
                    ds = self._datasets[name] = self._f[name]
                sl = self.slab(cid, name)
                if int(cid) in self.damaged and ds.chunks:
                    self._overwrite(ds, sl, np.asarray(v, dtype=ds.dtype))
                    continue
                if self._unstored_fill(ds, sl, v):
                    continue  # HDF5 reads an unwritten chunk as the fill value: nothing to store
                how = self._how(name, ds, sl)
                if how == "raw" and self._write_raw(name, ds, sl, v):
                    continue  # written to the file by HDF5 at once (no chunk cache); indexed at the file's flush
                ds[sl] = v
                filtered.append(ds)
                if how == "probe":
                    probes.append((name, ds, sl))
            for ds in filtered:
                ds.flush()  # raises on a failed write (a dataset closed later would only warn)
            for name, ds, sl in probes:
                self._measure(name, ds, sl)
            self._written += 1
            self._f.flush()
            done = self._datasets.get("done")
            if done is None:
                done = self._datasets["done"] = self._f["done"]
            done[int(cid)] = 1
            done.flush()
            self._f.flush()
        except (OSError, RuntimeError) as e:
            self.failed = _write_failure(self.path, e, int(self.done.sum()), self.done.size)
            raise StorageError("output", self.failed) from None
        self.done[int(cid)] = True
        self.damaged.discard(int(cid))

    def verify(self) -> list[int]:
        """Read every finished chunk back (checksums verified); mark the damaged ones not done.

        Returns their ids; ``write_chunk`` then rewrites them whole (a damaged chunk is never
        read again, not even to merge the part of an edge chunk outside the grid).
        """
        datasets = {n: self._f[n] for n in self._chunked_names()}
        # a sharded cube's chunks are their shard files, read there (HDF5 cannot read virtual sources
        # through a file open for SWMR writing)
        sharded = [n for n, ds in datasets.items() if ds.is_virtual]
        source = {v: k for k, v in self._names.items()}  # a shard names its arrays as the chunks do
        shards = _shard_files(datasets[sharded[0]], self.path) if sharded else {}
        datasets = {n: ds for n, ds in datasets.items() if not ds.is_virtual}
        stored = {n: self._checksummed_last(ds) for n, ds in datasets.items()}
        bad = []
        for cid in np.flatnonzero(self.done):
            if sharded and not _shard_readable(shards.get(int(cid)), [source.get(n, n) for n in sharded]):
                bad.append(int(cid))
                continue
            for n, ds in datasets.items():
                sl = self.slab(cid, n)
                try:
                    if not (stored[n] and self._checksums_match(ds, sl)):
                        ds[sl]  # HDF5 decodes the slab, verifying its checksums
                except OSError:
                    bad.append(int(cid))
                    break
        if bad:
            d = self._f["done"]
            for cid in bad:
                d[cid] = 0
                self.done[cid] = False
            self._f.flush()
            self.damaged.update(bad)
        return bad

    @staticmethod
    def _unstored_fill(ds: h5py.Dataset, sl, v) -> bool:
        """Whether the slab ``sl`` holds only the fill value and none of its stored chunks exists yet.

        Such a slab is not written: HDF5 (and every reader on it) reads an unwritten chunk as the
        fill value, so a front file whose drives mostly keep no design stores only the ones that
        do. A chunk written before (a rewrite after an interruption) is written again as usual.
        """
        if not ds.chunks or ds.is_virtual or ds.fillvalue is None:
            return False
        v, fill = np.asarray(v), ds.fillvalue
        is_fill = np.isnan if np.asarray(fill).dtype.kind == "f" and np.isnan(fill) else (lambda x: x == fill)
        if v.size == 0 or not (is_fill(v.flat[0]) and is_fill(v).all()):  # the first cell settles most slabs
            return False
        for origin in itertools.product(*(range(s.start - s.start % c, s.stop, c) for s, c in zip(sl, ds.chunks))):
            if ds.id.get_chunk_info_by_coord(origin).byte_offset is not None:
                return False
        return True

    # -- raw chunks: the bytes HDF5 would store with every filter but the checksum skipped
    def _mask(self, name: str, ds: h5py.Dataset) -> int | None:
        """Filter mask of a raw chunk of ``ds`` (every filter skipped but Fletcher-32, which must
        come last), or None when its chunks are never written raw (not chunked, another filter)."""
        if name not in self._raw_mask:
            mask = None
            self._layout[name] = (ds.chunks, ds.shape, ds.dtype, ds.fillvalue)
            if ds.chunks and not ds.is_virtual:
                plist = ds.id.get_create_plist()
                ids = [plist.get_filter(i)[0] for i in range(plist.get_nfilters())]
                if set(ids) <= {_SHUFFLE, _LZF, _FLETCHER32} and ids.count(_FLETCHER32) == 1 \
                        and ids[-1] == _FLETCHER32:
                    mask = (1 << (len(ids) - 1)) - 1
            self._raw_mask[name] = mask
        return self._raw_mask[name]

    def _how(self, name: str, ds: h5py.Dataset, sl) -> str:
        """How to write this chunk of ``name``: "raw" (checksum only), "filters" (HDF5's), or
        "probe" (HDF5's, then measure what lzf kept of it: the first whole chunk of each dataset
        and every ``LZF_PROBE_EVERY``-th chunk after it)."""
        mask = self._mask(name, ds)
        if mask is None:
            return "filters"
        if mask == 0:  # no compressor (compression = "none"): only the checksum to add
            return "raw"
        if (name not in self._raw or self._written % LZF_PROBE_EVERY == 0) and self._aligned(name, sl, full=True):
            return "probe"
        return "raw" if self._raw.get(name) else "filters"

    def _measure(self, name: str, ds: h5py.Dataset, sl) -> None:
        """Record whether lzf pays for ``name`` from the chunks of ``sl`` just written (and flushed)."""
        ch = ds.chunks
        stored = raw = 0
        for origin in itertools.product(*(range(s.start, s.stop, c) for s, c in zip(sl, ch))):
            info = ds.id.get_chunk_info_by_coord(origin)
            if info.byte_offset is None:  # not written (an empty slab): nothing measured
                return
            stored += info.size
            raw += int(np.prod(ch)) * ds.dtype.itemsize
        if raw:
            self._raw[name] = stored > LZF_KEEP_RATIO * raw

    def _aligned(self, name: str, sl, *, full: bool = False) -> bool:
        """Whether ``sl`` covers whole stored chunks of dataset ``name`` (those at its end may be cut
        by its edge; ``full``: none is)."""
        chunks, shape = self._layout[name][:2]
        for s, c, n in zip(sl, chunks, shape):
            if s.start % c or ((s.stop - s.start) % c and (full or s.stop != n)):
                return False
        return bool(sl)

    def _write_raw(self, name: str, ds: h5py.Dataset, sl, v) -> bool:
        """Write the slab ``sl`` as raw stored chunks with HDF5's Fletcher-32 appended (the chunk
        mask says which filters are skipped, so any HDF5 reader decodes it without a plugin);
        chunks cut by the dataset's edge are padded with the fill value, as HDF5 pads them.
        False (nothing written) when ``sl`` is not made of whole stored chunks."""
        if not self._aligned(name, sl):
            return False
        v = np.asarray(v)
        ch, _, dt, fill = self._layout[name]
        mask = self._raw_mask[name]
        nbytes = int(np.prod(ch)) * dt.itemsize
        for origin in itertools.product(*(range(s.start, s.stop, c) for s, c in zip(sl, ch))):
            part = tuple(slice(o - s.start, min(o + c, s.stop) - s.start) for o, s, c in zip(origin, sl, ch))
            buf = np.empty(nbytes + 4, dtype=np.uint8)
            block = buf[:nbytes].view(dt).reshape(ch)
            src = v[part]
            if src.shape != ch:
                block[...] = fill
                block = block[tuple(slice(0, k) for k in src.shape)]
            block[...] = src
            buf[nbytes:] = np.frombuffer(_hdf5.fletcher32(buf[:nbytes]).to_bytes(4, "little"), np.uint8)
            ds.id.write_direct_chunk(origin, buf, filter_mask=mask)
        return True

    @staticmethod
    def _checksummed_last(ds: h5py.Dataset) -> bool:
        """Whether every stored chunk of ``ds`` ends with the Fletcher-32 of its stored bytes (the
        checksum is the last filter), so a chunk can be checked without decoding it."""
        if not ds.chunks or ds.is_virtual:
            return False
        plist = ds.id.get_create_plist()
        n = plist.get_nfilters()
        return n > 0 and plist.get_filter(n - 1)[0] == _FLETCHER32

    @staticmethod
    def _checksums_match(ds: h5py.Dataset, sl) -> bool:
        """Whether the stored chunks under ``sl`` match their Fletcher-32 (read as stored: neither
        decompressed nor copied to an array). False also where a chunk cannot be read as stored or
        its checksum is not the form this HDF5 writes (the caller then lets HDF5 decode and judge).
        A chunk never stored (``_unstored_fill``) has nothing to check."""
        for origin in itertools.product(*(range(s.start - s.start % c, s.stop, c) for s, c in zip(sl, ds.chunks))):
            try:
                if ds.id.get_chunk_info_by_coord(origin).byte_offset is None:
                    continue  # not stored: read as the fill value, nothing to check
                mask, data = ds.id.read_direct_chunk(origin)
            except (OSError, ValueError, KeyError):
                return False
            if len(data) < 4 or (mask >> (ds.id.get_create_plist().get_nfilters() - 1)) & 1:
                return False
            if _hdf5.fletcher32(memoryview(data)[:-4]) != int.from_bytes(data[-4:], "little"):
                return False
        return True

    def _overwrite(self, ds: h5py.Dataset, sl: tuple[slice, ...], v: np.ndarray) -> None:
        """Write the slab ``sl`` chunk by chunk as whole stored chunks, filters applied by HDF5 on a scratch copy."""
        if self._scratch is None:
            self._scratch = h5py.File(f"ankle-jax-scratch-{id(self)}", "w", driver="core", backing_store=False)
        ch = ds.chunks
        key = ds.name.strip("/")
        if key not in self._scratch:
            space = h5py.h5s.create_simple(ch)
            h5py.h5d.create(self._scratch.id, key.encode(), ds.id.get_type(), space, dcpl=ds.id.get_create_plist())
        scratch = self._scratch[key]
        starts = [range(s.start, s.stop, c) for s, c in zip(sl, ch)]
        for origin in itertools.product(*starts):
            block = v[tuple(slice(o - s.start, min(o + c, s.stop) - s.start) for o, s, c in zip(origin, sl, ch))]
            full = np.full(ch, ds.fillvalue, dtype=ds.dtype)
            full[tuple(slice(0, n) for n in block.shape)] = block
            scratch[...] = full
            scratch.flush()
            mask, data = scratch.id.read_direct_chunk((0,) * len(ch))
            ds.id.write_direct_chunk(origin, data, mask)

    def _reserve(self, nbytes: int) -> None:
        """Allocate room on disk for a chunk of ``nbytes`` raw bytes (plus metadata) before HDF5 writes it.

        HDF5 appends new data at the end of the file, inside the reserved range, and trims the
        file to what it uses at the next flush. HDF5 does not survive a failed write of its own
        (closing such a file can crash the process), so running out of space must happen here.
        """
        try:
            fd = self._f.id.get_vfd_handle()
        except Exception:  # a driver without a file descriptor: nothing to reserve
            return
        if not isinstance(fd, int):
            return
        need = int(nbytes * 1.25) + _RESERVE_MARGIN
        try:
            os.posix_fallocate(fd, int(self._f.id.get_filesize()), need)  # from HDF5's end of allocation
        except OSError as e:
            if e.errno in (errno.EOPNOTSUPP, errno.EINVAL, errno.ENOSYS):
                return  # the file system cannot reserve: write unguarded
            raise

    def close(self) -> None:
        """Close the file (then give back the disk space reserved but not used); after a write
        error, close what can be closed without raising."""
        datasets, self._datasets = self._datasets, {}
        if self._scratch is not None:
            _quiet(self._scratch.close)
        try:
            for ds in datasets.values():
                ds.id.close() if self.failed is None else _quiet(ds.id.close)
            datasets.clear()
            if self.failed is None:
                self._f.close()
            else:
                _quiet(self._f.close)
        except (OSError, RuntimeError) as e:
            self.failed = _write_failure(self.path, e, int(self.done.sum()), self.done.size)
            _quiet(self._f.close)
            raise StorageError("output", self.failed) from None
        with contextlib.suppress(OSError):
            _hdf5.trim_to_eoa(self.path)


def _quiet(fn) -> None:
    with contextlib.suppress(Exception):
        fn()


def _write_failure(path, e: BaseException, done: int, total: int) -> str:
    """One line for a failed cube write: what happened, what is safe, what to do."""
    text = str(e)
    if "errno = 28" in text or getattr(e, "errno", None) == errno.ENOSPC or "No space left" in text:
        what, then = "no space left on device", "rerun to resume once space is freed"
    else:
        what = f"write failed ({text.splitlines()[0].split('(')[0].strip() or type(e).__name__})"
        then = "rerun to resume"
    return f"{what} while writing {path}; {done} of {total} chunks are stored and kept; {then}"


def _write_gait(f: h5py.File, gait: gait_mod.Gait) -> None:
    """The gait swept, as its float64 samples (what ``Cube.gait`` rebuilds it from) and settings."""
    g = f.create_group("gait")
    g.create_dataset("angle", data=np.asarray(gait.angle, np.float64), **_CHECKSUM)
    g.create_dataset("torque", data=np.asarray(gait.torque, np.float64), **_CHECKSUM)
    g.create_dataset("dt", data=np.float64(np.asarray(gait.dt)))
    g["angle"].attrs["comment"] = "ankle angle θ and its 1st-3rd time derivatives, rad, rad/s, rad/s², rad/s³"
    g["torque"].attrs["comment"] = "actuator torque T on the foot and its 1st-3rd time derivatives, N·m, N·m/s, ..."
    g.attrs.update(source=gait_mod.display_name(gait.source), sha256=gait.sha256, mass=float(gait.mass),
                   harmonics=int(gait.harmonics), samples=int(gait.samples), stride_time=float(gait.stride_time),
                   comment="one stride, Fourier-smoothed and sampled uniformly (dt apart); sha256 of the source table")


def shard_name(cid: int) -> str:
    """File name of work chunk ``cid``'s shard in a sharded cube."""
    return f"chunk_{int(cid):07d}.h5"


def _compression(compression: str) -> dict:
    """h5py filter keywords for the sweep's ``compression`` setting (lzf, gzip level 1, none)."""
    comp = dict(compression=None if compression == "none" else compression, shuffle=compression != "none")
    if compression == "gzip":
        comp["compression_opts"] = 1
    return comp


def write_shard(path: str | os.PathLike, arrays: dict[str, np.ndarray], compression: str = "lzf") -> None:
    """Write one chunk's arrays as a shard file, atomically (temp file, then rename).

    A write error (no space left on device) removes the temp file and raises ``StorageError``.
    """
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    try:
        with h5py.File(tmp, "w") as f:
            for name, v in arrays.items():
                f.create_dataset(name, data=v, **(_compression(compression) | _CHECKSUM if np.ndim(v) else {}))
            f.flush()
        os.replace(tmp, path)
    except (OSError, RuntimeError) as e:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise StorageError("shards", _write_failure(path, e, 0, 0).replace("; 0 of 0 chunks are stored and kept", "")
                           ) from None


def _shard_files(ds: h5py.Dataset, cube_path) -> dict[int, Path]:
    """Chunk id -> the shard file (resolved against the cube's folder) of a sharded cube's virtual dataset."""
    base = Path(cube_path).resolve().parent
    out = {}
    for src in ds.virtual_sources():
        name = Path(src.file_name)
        if name.name.startswith("chunk_") and name.suffix == ".h5":
            out[int(name.stem[6:])] = name if name.is_absolute() else base / name
    return out


def _shard_readable(path: Path | None, names) -> bool:
    """Whether a shard file holds every one of ``names``, read whole with its checksums verified."""
    if path is None or not path.is_file():
        return False
    try:
        with h5py.File(path, "r") as f:
            for n in names:
                f[n][()]
    except (OSError, KeyError):
        return False
    return True


def _virtual(f, name, shape, dt, fill, shards, grid_shape, tile, grid_axes, reduced_over):
    """A virtual dataset assembling ``name`` from every chunk's shard (missing shards read as fill)."""
    layout = h5py.VirtualLayout(shape=shape, dtype=dt)
    for cid in range(int(np.prod(tile_grid(grid_shape, tile)))):
        sl = storage_slices(cid, grid_shape, tile, grid_axes, reduced_over)
        slab = tuple(x.stop - x.start for x in sl)
        layout[sl] = h5py.VirtualSource(str(Path(shards) / shard_name(cid)), name, shape=slab)
    return f.create_virtual_dataset(dim(name), layout, fillvalue=fill)


#: a whole array written at once above this size is deflated (gzip 4): the coordinates of many drives
_COMPRESS_WHOLE_BYTES = 1 << 16


def _put(g, name: str, v, attrs: dict) -> h5py.Dataset:
    """A whole array as a chunked, Fletcher-32 checksummed dataset (strings as fixed-length UTF-8;
    deflated above ``_COMPRESS_WHOLE_BYTES``)."""
    v = np.asarray(v)
    if v.dtype.kind in "UO":
        enc = [str(x).encode() for x in v.reshape(-1)]
        n = max([len(b) for b in enc] + [1])
        v = np.asarray(enc, dtype=f"S{n}").reshape(v.shape)
        dt = h5py.string_dtype("utf-8", n)
    else:
        dt = np.uint8 if v.dtype == bool else v.dtype
    big = v.nbytes > _COMPRESS_WHOLE_BYTES  # e.g. 84k drive names: 8 MB as they are, ~0.2 MB deflated
    ds = g.create_dataset(name, shape=v.shape, dtype=dt, chunks=v.shape if v.size else None,
                          **(_CHECKSUM if v.size else {}), **(dict(compression="gzip", compression_opts=4) if big else {}))
    if v.size:  # bytes written as they are, the file's UTF-8 type their memory type
        ds.id.write(h5py.h5s.ALL, h5py.h5s.ALL, np.ascontiguousarray(v.astype(dt) if v.dtype.kind != "S" else v),
                    mtype=ds.id.get_type())
    ds.attrs.update(attrs)
    if v.dtype.kind == "S":  # xarray (CF decoding) reads these as str, not bytes
        ds.attrs["_Encoding"] = "utf-8"
    return ds


def _put_chunk_scale(f: h5py.File, n_chunks: int) -> h5py.Dataset:
    """The ``chunk`` dimension scale (work chunk ids 0..n_chunks-1) that ``done`` lies along."""
    ds = _put(f, "chunk", np.arange(n_chunks, dtype=np.int64), {"units": "1", "comment": "work chunk id"})
    ds.make_scale("chunk")
    return ds


def _put_done(f: h5py.File, chunk: h5py.Dataset, comment: str) -> h5py.Dataset:
    """The ``done`` flags (uint8, Fletcher-32) along the ``chunk`` scale; each is set after its chunk's
    data is flushed (``CubeWriter.write_chunk``)."""
    n = chunk.shape[0]
    d = f.create_dataset("done", shape=(n,), dtype=np.uint8, fillvalue=0, chunks=(min(n, 1 << 16),), **_CHECKSUM)
    d.attrs.update(units="1", comment=comment)
    d.dims[0].attach_scale(chunk)
    return d


def _put_json(obj, key: str, value) -> None:
    """A JSON attribute and the sha256 of its text beside it (``key``_sha256), checked by ``_get_json``."""
    text = dumps(value)
    obj.attrs[key] = text
    obj.attrs[f"{key}_sha256"] = hashlib.sha256(text.encode()).hexdigest()


def _get_json(obj, key: str, path, *, checked: bool = True):
    """A JSON attribute written by ``_put_json``; StorageError naming file and attribute when it does
    not match its sha256 or has none (``checked`` False: a file of a format that stored none)."""
    text = obj.attrs.get(key)
    if text is None:
        raise InputError("cube", f"{path}: incomplete ankle-jax file (no {key!r} attribute at {obj.name}); "
                                 "remake it with the command that wrote it")
    text = text.decode() if isinstance(text, bytes) else str(text)
    want = obj.attrs.get(f"{key}_sha256")
    if want is None and checked:
        raise StorageError("cube", f"{path}: attribute {key!r} of {obj.name} is damaged (its {key}_sha256 is "
                                   "missing); rerun the command that wrote it")
    if want is not None and hashlib.sha256(text.encode()).hexdigest() != (want.decode() if isinstance(want, bytes)
                                                                           else str(want)):
        raise StorageError("cube", f"{path}: attribute {key!r} of {obj.name} is damaged (sha256 mismatch); "
                                   "rerun the command that wrote it")
    try:
        return json.loads(text)
    except ValueError:
        raise StorageError("cube", f"{path}: attribute {key!r} of {obj.name} is damaged (not JSON)") from None


def _layout2(f):
    """(dims per name, dim sizes, chunking, chunked variables) of a format "2" file."""
    path = f.filename
    variables = _get_json(f, "variables", path)
    dims = {n: tuple(v["dims"]) for n, v in variables.items()}
    sizes = {}
    for n, d in dims.items():
        sizes.update(zip(d, f[n].shape))
    return dims, sizes, _get_json(f, "chunking", path), tuple(n for n, v in variables.items() if v["data"])


def _n_chunks(chunking: dict, sizes: dict) -> int:
    if "blocks" in chunking:
        b = chunking["blocks"]
        return -(-sizes[b["dim"]] // b["size"])
    t = chunking["tile"]
    return int(np.prod(tile_grid(t["grid_shape"], t["tile"])))


def _chunk_slices(chunking: dict, sizes: dict, cid: int) -> dict[str, slice]:
    """Slices of every dim for chunk ``cid``: ``{"blocks": {dim, size}}`` cuts one dim into blocks;
    ``{"tile": {grid_shape, tile, grid_axes, reduced_over}}`` tiles the grid as a plain cube does.
    Dims not cut are whole."""
    out = {d: slice(0, n) for d, n in sizes.items()}
    if "blocks" in chunking:
        b = chunking["blocks"]
        out[b["dim"]] = slice(cid * b["size"], min((cid + 1) * b["size"], sizes[b["dim"]]))
        return out
    t = chunking["tile"]
    sl = storage_slices(cid, t["grid_shape"], t["tile"], t["grid_axes"], t["reduced_over"])
    out.update(zip([a for a in t["grid_axes"] if a not in t["reduced_over"]], sl))
    return out


def _axis_data(v):
    v = np.asarray(v)
    if v.dtype.kind in "US":
        return np.asarray([str(x) for x in v], dtype=object).astype(_STR)
    return v.astype(np.float64)


# ---------------------------------------------------------------------------------------------
# extra groups ("refined", "pareto")

def stored_identity(path) -> dict:
    """The identity (part -> hash) a cube was written with (a plain cube's: that of its fingerprint);
    InputError for any other file, StorageError when the attribute fails its checksum."""
    with contextlib.suppress(OSError), _hdf5.h5open(path) as f:
        if f.attrs.get("ankle_jax_cube") == FORMAT2:
            return _get_json(f, "identity", path)
    with Cube(path) as old:
        ident = old.meta.get("identity", {})
    if hashlib.sha256(dumps(ident).encode()).hexdigest() != old.fingerprint:
        raise InputError("cube", f"{path}: its fingerprint does not match its identity")
    return ident


def check_writable(path: str | os.PathLike, field: str = "cube") -> None:
    """InputError unless a group could be written into the cube now: the file is writable and no
    sweep holds its lock (so a long computation can check before it starts)."""
    path = Path(path)
    if not os.access(path, os.W_OK):
        raise InputError(field, f"{path} is read-only")
    try:
        with writer_lock(path):
            pass
    except InputError as e:
        raise InputError(field, e.message) from None


def _group_file(path, mode: str = "r"):
    """The open h5py file of any ankle-jax file (plain cube, set cube, drive file) for its extra groups."""
    if mode == "r":
        try:
            f = _hdf5.h5open(path)
        except OSError:  # the plain reader names what is wrong
            return Cube(path)._f
        if f.attrs.get("ankle_jax_cube") == FORMAT2:
            return f
        f.close()
        return Cube(path)._f  # a plain cube, checked as its reader checks it
    try:
        return _hdf5.h5write(path)
    except OSError as e:
        raise InputError("cube", f"{path}: cannot open for writing ({str(e).split('(')[0].strip()})") from None


def write_group(path: str | os.PathLike, name: str, arrays: dict[str, ArrayLike], attrs: dict) -> None:
    """(Re)write the top-level group ``name`` (``EXTRA_GROUPS``) of an existing cube, set cube or drive
    file; nothing else in the file is touched."""
    if name not in EXTRA_GROUPS:
        raise InputError("cube group", f"{name!r} is reserved (extra groups: {', '.join(EXTRA_GROUPS)})")
    _group_file(path).close()  # a readable ankle-jax file, else its one-line error
    with writer_lock(path):
        _hdf5.clear_write_flags(path)
        with _group_file(path, "w") as f:
            _write_group(f, name, arrays, attrs)


def _write_group(f, name, arrays, attrs):
    if name in f:
        del f[name]
    g = f.create_group(name)
    for k, v in arrays.items():
        v = np.asarray(v)
        if v.dtype.kind in "UO":
            v = np.asarray([str(x) for x in v.reshape(-1)], dtype=object).astype(_STR).reshape(v.shape)
        g.create_dataset(k, data=v)
    json_keys = []
    for k, v in attrs.items():
        if isinstance(v, (dict, list, tuple)) and not (
                isinstance(v, (list, tuple)) and all(isinstance(x, str) for x in v) and v):
            g.attrs[k] = dumps(v)
            json_keys.append(k)
        else:
            g.attrs[k] = v
    g.attrs["_json_attrs"] = json.dumps(json_keys)


def read_group(path: str | os.PathLike, name: str) -> tuple[dict[str, np.ndarray], dict] | None:
    """(arrays, attrs) of an extra group, or None when the cube has no such group."""
    with _group_file(path) as f:
        if name not in f or not isinstance(f[name], h5py.Group):
            return None
        g = f[name]
        arrays = {}
        for k, ds in g.items():
            v = ds[...]
            if v.dtype.kind in "OS":
                v = np.asarray([x.decode() if isinstance(x, bytes) else str(x) for x in v.reshape(-1)],
                               dtype=np.str_).reshape(v.shape)
            arrays[k] = v
        json_keys = set(json.loads(g.attrs.get("_json_attrs", "[]")))
        attrs = {}
        for k, v in g.attrs.items():
            if k == "_json_attrs":
                continue
            if k in json_keys:
                v = json.loads(v)
            elif isinstance(v, np.ndarray):
                v = [x.decode() if isinstance(x, bytes) else x for x in v.tolist()]
            elif isinstance(v, bytes):
                v = v.decode()
            elif isinstance(v, np.generic):
                v = v.item()
            attrs[k] = v
        return arrays, attrs

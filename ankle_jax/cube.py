"""Sweep cubes: one HDF5 file per sweep (one topology, one gait, one or more motors).

Layout (format "1"):
  /                 attrs: ankle_jax_cube = "1", topology, meta (JSON), fingerprint, tile (JSON),
                    grid_axes (JSON), reduced_over (JSON list)
  /motor, /n, /k_s, /k_p, /theta_eq_deg   the stored axes (those of the topology, less the
                    reduced ones), HDF5 dimension scales with a ``units`` attribute
  /<metric>         one dataset per metric (``quantities.METRICS``), float32, NaN where
                    not computed yet; ``feasible`` is uint8 (0/1); chunked and compressed
  /argmin_<axis>    reduced cubes only: index into /grid/<axis> of the best design over the
                    reduced axes (-1 where not computed)
  /grid/<axis>      the full values of every grid axis (reduced ones included)
  /done             uint8 per work chunk (tile), written after the chunk's data and flushed
  /refined, /pareto extra groups written by other tools (write_group)

Crash safety: the writer keeps the file in HDF5 SWMR mode, so a killed writer leaves a file
whose datasets are readable up to the last flush; ``done`` is set only after the chunk's data
is flushed. A killed writer leaves HDF5's "open for write" superblock flag set; ``open`` then
reads in SWMR mode, and the resuming writer (holding the cube's lock file) clears the flag,
as h5clear would. The file opens with h5py and with xarray (engine="h5netcdf").
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterable, Iterator, Sequence
from pathlib import Path

import h5py
import numpy as np
from numpy.typing import ArrayLike

from ankle_jax import _hdf5, catalog as catalog_mod, gait as gait_mod, model, quantities
from ankle_jax._json import dumps
from ankle_jax.errors import InputError
from ankle_jax.grid._tiles import storage_slices, tile_grid

FORMAT = "1"
AXES = ("motor", *(q.name for q in quantities.AXES))
METRICS = quantities.METRIC_NAMES
writer_lock = _hdf5.writer_lock
_STR = h5py.string_dtype("utf-8")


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
            raise InputError("cube", f"{path}: not a readable HDF5 file ({str(e).split('(')[0].strip()})") from None
        try:
            f = self._f
            if f.attrs.get("ankle_jax_cube") != FORMAT:
                raise InputError("cube", f"{path}: not an ankle-jax cube (no ankle_jax_cube={FORMAT!r} attribute)")
            self.topology = str(f.attrs["topology"])
            self.meta = json.loads(f.attrs["meta"])
            self.fingerprint = str(f.attrs["fingerprint"])
            self.grid_axes = tuple(json.loads(f.attrs["grid_axes"]))
            self.tile = tuple(json.loads(f.attrs["tile"]))
            self.reduced_over = tuple(json.loads(f.attrs["reduced_over"]))
            self.grid = {a: _read_axis(f["grid"][a]) for a in self.grid_axes}
            self.axes = {a: self.grid[a] for a in self.grid_axes if a not in self.reduced_over}
            self.metric_names = tuple(m for m in METRICS if m in f)
            self._done = f["done"][...].astype(bool)
            self.grid_shape = tuple(len(self.grid[a]) for a in self.grid_axes)
            for name in self.metric_names:
                if f[name].shape != self.shape:
                    raise InputError("cube", f"{path}: dataset {name!r} has shape {f[name].shape}, expected {self.shape}")
        except InputError:
            self._f.close()
            raise
        except (KeyError, ValueError, TypeError, OSError) as e:
            self._f.close()
            raise InputError("cube", f"{path}: corrupted or incomplete cube ({type(e).__name__}: {e})") from None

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
    def regen(self) -> bool:
        return bool(self.meta.get("regen", True))

    def close(self) -> None:
        self._f.close()

    def __enter__(self) -> "Cube":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __getitem__(self, name) -> h5py.Dataset:
        return self._f[name]

    # -- rebuilding the model inputs
    def gait(self) -> gait_mod.Gait:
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
            if n not in self._f:
                raise InputError("cube", f"no dataset {n!r} in {self.path}")
        idx_parts, val_parts, count = [], {n: [] for n in names}, 0
        for cid in np.flatnonzero(self._done):
            sl = self._chunk_storage_slices(cid)
            sub = tuple(s.stop - s.start for s in sl)
            grids = np.meshgrid(*[np.arange(s.start, s.stop) for s in sl], indexing="ij")
            idx_parts.append(np.ravel_multi_index([g.ravel() for g in grids], self.shape).astype(np.int64))
            for n in names:
                val_parts[n].append(np.asarray(self._f[n][sl]).reshape(-1))
            count += int(np.prod(sub))
            if count >= block_cells:
                yield np.concatenate(idx_parts), {n: np.concatenate(v) for n, v in val_parts.items()}
                idx_parts, val_parts, count = [], {n: [] for n in names}, 0
        if idx_parts:
            yield np.concatenate(idx_parts), {n: np.concatenate(v) for n, v in val_parts.items()}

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
                idx = _gather(self._f[f"argmin_{a}"], coords)
                vals = self.grid[a]
                out[a] = np.where(idx >= 0, vals[np.clip(idx, 0, len(vals) - 1)], np.nan) if a != "motor" else vals[idx]
            else:
                out[a] = np.full(flat.size, model.ABSENT[a], dtype=np.float64)
        return out


def _read_axis(ds):
    v = ds[...]
    if v.dtype.kind in "OS":
        return np.asarray([x.decode() if isinstance(x, bytes) else str(x) for x in v], dtype=np.str_)
    return np.asarray(v, dtype=np.float64)


def _gather(ds, coords):
    """ds[coords] for point coordinates, in bounded memory."""
    if ds.size <= 1 << 24:
        return np.asarray(ds[...])[coords]
    return np.asarray([ds[tuple(int(c[i]) for c in coords)] for i in range(len(coords[0]))])


def open(path: str | os.PathLike) -> Cube:  # noqa: A001  (as builtins.open: the cube module's reader)
    """Open a cube read-only; InputError for missing, unreadable, foreign or corrupted files."""
    return Cube(path)


# ---------------------------------------------------------------------------------------------
# writing

class CubeWriter:
    """Create or resume a cube; ``write_chunk`` stores one finished chunk then marks it done."""

    def __init__(self, f: h5py.File, grid_shape, tile, grid_axes, reduced_over):
        self._f = f
        self.grid_shape, self.tile = tuple(grid_shape), tuple(tile)
        self.grid_axes, self.reduced_over = tuple(grid_axes), tuple(reduced_over)
        self.done = f["done"][...].astype(bool)

    @classmethod
    def create(cls, path: str | os.PathLike, *, topology: str, grid: dict[str, np.ndarray], tile: Sequence[int],
               reduced_over: Sequence[str] = (), meta: dict, fingerprint: str, metrics: Sequence[str] = METRICS,
               compression: str = "lzf", shards: str | None = None) -> "CubeWriter":
        """New cube at ``path`` (the caller removed or renamed any old file). ``grid``: full axes, storage order.

        With ``shards`` (a directory, relative to the cube's or absolute) every metric is an HDF5
        virtual dataset over one shard file per work chunk (``shard_name``), written by whoever
        computes the chunk; unwritten shards read as the fill value, and ``done`` says which exist.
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
            f.attrs.update(ankle_jax_cube=FORMAT, topology=topology, meta=dumps(meta), fingerprint=fingerprint,
                           tile=json.dumps(list(map(int, tile))), grid_axes=json.dumps(list(grid_axes)),
                           reduced_over=json.dumps(list(reduced_over)))
            g = f.create_group("grid")
            for a, v in grid.items():
                g.create_dataset(a, data=_axis_data(v))
            scales = []
            for a in axes:
                ds = f.create_dataset(a, data=_axis_data(grid[a]))
                ds.attrs["units"] = "" if a == "motor" else quantities.get(a).storage_unit
                if a == "k_s":
                    ds.attrs["comment"] = "inf = rigid (no series spring)"
                ds.make_scale(a)
                scales.append(ds)
            names = list(metrics) + [f"argmin_{a}" for a in reduced_over]
            for name in names:
                if name == "feasible":
                    dt, fill = np.uint8, 0
                elif name.startswith("argmin_"):
                    dt, fill = np.int32, -1
                else:
                    dt, fill = np.float32, np.nan
                if shards is None:
                    ds = f.create_dataset(name, shape=shape, dtype=dt, chunks=chunks if shape else None,
                                          fillvalue=fill, **(comp if shape else {}))
                else:
                    ds = _virtual(f, name, shape, dt, fill, shards, grid_shape, tile, grid_axes, reduced_over)
                ds.attrs["units"] = quantities.get(name).storage_unit if name in METRICS else "1"
                if name.startswith("argmin_"):
                    ds.attrs["comment"] = f"index into /grid/{name[7:]} of the best design over the reduced axes"
                for i, s in enumerate(scales):
                    ds.dims[i].attach_scale(s)
            n_chunks = int(np.prod(tile_grid(grid_shape, tile)))
            d = f.create_dataset("done", shape=(n_chunks,), dtype=np.uint8, fillvalue=0,
                                 chunks=(min(n_chunks, 1 << 16),))
            d.attrs["comment"] = "1 where the work chunk (tile) is written; C order over the tiles"
            f.swmr_mode = True
        except BaseException:
            f.close()
            raise
        return cls(f, grid_shape, tile, grid_axes, reduced_over)

    @classmethod
    def resume(cls, path: str | os.PathLike) -> "CubeWriter":
        """Reopen an existing cube for writing (clearing a killed writer's flags)."""
        _hdf5.clear_write_flags(path)
        f = _hdf5.h5write(path, libver="latest")
        try:
            w = cls(f, [len(f["grid"][a]) for a in json.loads(f.attrs["grid_axes"])], json.loads(f.attrs["tile"]),
                    json.loads(f.attrs["grid_axes"]), json.loads(f.attrs["reduced_over"]))
            f.swmr_mode = True
        except BaseException:
            f.close()
            raise
        return w

    def chunk_slices(self, cid: int) -> tuple[slice, ...]:
        return storage_slices(cid, self.grid_shape, self.tile, self.grid_axes, self.reduced_over)

    def write_chunk(self, cid: int, arrays: dict[str, np.ndarray] | None) -> None:
        """Store one chunk (arrays shaped like its storage slab), flush, then mark it done, flush.

        ``arrays`` None: the chunk's shard file is already complete (sharded cubes); only mark it.
        """
        sl = self.chunk_slices(cid)
        for name, v in (arrays or {}).items():
            self._f[name][sl] = v
        self._f.flush()
        self._f["done"][int(cid)] = 1
        self._f.flush()
        self.done[int(cid)] = True

    def close(self) -> None:
        self._f.close()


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
    """Write one chunk's arrays as a shard file, atomically (temp file, then rename)."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    with h5py.File(tmp, "w") as f:
        for name, v in arrays.items():
            f.create_dataset(name, data=v, **(_compression(compression) if np.ndim(v) else {}))
    os.replace(tmp, path)


def _virtual(f, name, shape, dt, fill, shards, grid_shape, tile, grid_axes, reduced_over):
    """A virtual dataset assembling ``name`` from every chunk's shard (missing shards read as fill)."""
    layout = h5py.VirtualLayout(shape=shape, dtype=dt)
    for cid in range(int(np.prod(tile_grid(grid_shape, tile)))):
        sl = storage_slices(cid, grid_shape, tile, grid_axes, reduced_over)
        slab = tuple(x.stop - x.start for x in sl)
        layout[sl] = h5py.VirtualSource(str(Path(shards) / shard_name(cid)), name, shape=slab)
    return f.create_virtual_dataset(name, layout, fillvalue=fill)


def _axis_data(v):
    v = np.asarray(v)
    if v.dtype.kind in "US":
        return np.asarray([str(x) for x in v], dtype=object).astype(_STR)
    return v.astype(np.float64)


# ---------------------------------------------------------------------------------------------
# extra groups ("refined", "pareto")

def _check_cube(path):
    with Cube(path):
        pass


def write_group(path: str | os.PathLike, name: str, arrays: dict[str, ArrayLike], attrs: dict) -> None:
    """(Re)write the top-level group ``name`` of an existing cube; the metrics are not touched."""
    if name in AXES or name in METRICS or name in ("grid", "done") or name.startswith("argmin_") or "/" in name:
        raise InputError("cube group", f"{name!r} is reserved")
    _check_cube(path)
    with writer_lock(path):
        _hdf5.clear_write_flags(path)
        try:
            f = _hdf5.h5write(path)
        except OSError as e:
            raise InputError("cube", f"{path}: cannot open for writing ({str(e).split('(')[0].strip()})") from None
        with f:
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
    with Cube(path) as c:
        f = c._f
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

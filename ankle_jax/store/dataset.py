"""The one reader: any ankle-jax file (plain cube "1.2" or an earlier release's "1.1" or "1", set or drive
file "2") as an ``xarray.Dataset``.

``open_dataset(path)`` checks what it reads: the JSON attributes against their sha256 (all but
those of a format "1" cube), every dataset against its Fletcher-32 (a mismatch is a one-line
``StorageError`` naming the file and the dataset or attribute); an unfinished file says how far
its writer got. Files of the retired formats "set-1" and "drive-1" are refused with the command
that remakes them.
``gait_set``, ``gait``, ``options`` and ``catalog`` rebuild what a file was swept with from the
file alone.
"""

from __future__ import annotations

import dataclasses

import json
import os

import numpy as np

from ankle_jax.errors import InputError, StorageError
from ankle_jax.physics import catalog as catalog_mod, gait as gait_mod, gaitset as gaitset_mod, model
from ankle_jax.physics.mgdb import MgdbCatalog, drive_name as mgdb_drive_name
from ankle_jax import space
from ankle_jax.store import _hdf5
from ankle_jax.store.cube import (FORMAT2, N_ATTRS, PLAIN_FORMATS, Cube, _get_json, dim, dim_attrs, gear_ratios,
                                  paper_drive_coords)

#: Retired layouts: their root attribute, and the command that writes the current one.
LEGACY = {"ankle_jax_set_cube": ("set-1", "ankle-jax sweep SPEC --gait-set SET -o FILE --overwrite"),
          "ankle_jax_drive_cube": ("drive-1", "ankle-jax drives SPEC -o FILE --overwrite")}


#: Dims an earlier layout named otherwise, as the one reader names them: a drive file's ratio axis
#: (the final stage's, or n itself for paper motors) was ``stage_ratio``; a set cube's (and a plain
#: cube's) motor and n dims were named by the spec's axes (``cube.dim`` names them now).
RENAMED = {"stage_ratio": "ratio"}


def _renamed(f, spec: dict) -> dict:
    """Old name -> the one layout's, for the variables and dims of the format "2" file ``f``
    (``spec``: its ``variables`` JSON): a set cube written before the one layout had dims ``motor``
    and ``n`` (and ``argmin_n``, ``grid_n``)."""
    if spec.get("motor", {}).get("dims") == ["motor"]:
        return {n: dim(n) for n in spec if dim(n) != n}
    return RENAMED


def _drive_coords(coords: dict) -> dict:
    """The paper drives' coordinates a set cube of an earlier layout lacks (motor, gearbox,
    gearbox_ratio along drive, n along (drive, ratio)), from its drive and ratio dims."""
    if "drive" not in coords or "gearbox" in coords:
        return {}
    ratio = coords["ratio"][1] if "ratio" in coords else None
    return paper_drive_coords(coords["drive"][1], ratio)


def kind(path) -> str | None:
    """"plain", "set" or "drive" for an ankle-jax file of the current formats, else None."""
    try:
        with _hdf5.h5open(path) as f:
            fmt = f.attrs.get("ankle_jax_cube")
            if fmt in PLAIN_FORMATS:
                return "plain"
            if fmt == FORMAT2:
                k = f.attrs.get("kind")
                return k.decode() if isinstance(k, bytes) else str(k)
            for attr, (name, _) in LEGACY.items():
                if attr in f.attrs:
                    return name
    except (OSError, TypeError):
        return None
    return None


def _open2(path, want: str | None = None):
    """The open h5py file of a finished format "2" file (of kind ``want``), else a one-line error."""
    if not os.path.exists(path):
        raise InputError("cube", f"{path}: no such file")
    try:
        f = _hdf5.h5open(path)
    except OSError as e:
        if _hdf5.being_written(path):
            raise InputError("cube", f"{path} is being written and could not be opened yet; try again") from None
        raise InputError("cube", f"{path}: not a readable HDF5 file ({str(e).split('(')[0].strip()})") from None
    try:
        for attr, (name, command) in LEGACY.items():
            if attr in f.attrs:
                raise InputError("cube", f"{path} is an old {name!r} file, no longer read; remake it with "
                                         f"`{command}`")
        if f.attrs.get("ankle_jax_cube") != FORMAT2:
            what = {"set": "a gait-set cube (ankle-jax sweep SPEC --gait-set SET -o FILE writes one)",
                    "drive": "a drive file (ankle-jax drives SPEC -o FILE.h5 writes one)"}.get(want, "an ankle-jax file")
            raise InputError("cube", f"{path} is not {what}")
        k = f.attrs.get("kind")
        k = k.decode() if isinstance(k, bytes) else str(k)
        if want is not None and k != want:
            raise InputError("cube", f"{path} is a {k} file, not a {want} file")
        _get_json(f, "meta", path)
        done = _read(f, "done", path).astype(bool)
        if not done.all():
            n = f"{int(done.sum())} of {done.size} chunks"
            raise InputError("cube", f"{path} is being written ({n}); read it once the sweep has finished"
                             if _hdf5.being_written(path) else
                             f"{path} is an unfinished {k} sweep ({n}); rerun the same command to resume it")
        return f
    except BaseException:
        f.close()
        raise


def _read(g, name: str, path) -> np.ndarray:
    """A whole dataset; a failed checksum (or unreadable chunk) is a one-line StorageError."""
    try:
        v = g[name][()]
    except (OSError, KeyError) as e:
        if isinstance(e, KeyError):
            raise InputError("cube", f"{path}: dataset {name!r} is missing") from None
        raise StorageError("cube", f"{path}: dataset {name!r} is damaged (checksum mismatch or unreadable "
                                   "chunk); rerun the sweep to recompute it") from None
    if isinstance(v, np.ndarray) and v.dtype.kind in "OS":
        v = np.asarray([x.decode() if isinstance(x, bytes) else str(x) for x in v.reshape(-1)],
                       dtype=np.str_).reshape(v.shape)
    return v


def open_dataset(path, variables=None):
    """Any finished ankle-jax file as an ``xarray.Dataset`` (dims named, ``units`` kept, flags bool).

    ``variables``: read only these data variables of a format "2" file (its coordinates always),
    for files too large to hold whole in memory (a day's drive fronts hold every metric in every
    condition).

    Every kind in the one layout (dims ``[condition,] drive, ratio`` and the stored spring axes;
    ``motor``, ``gearbox``, ``gearbox_ratio`` along ``drive``): a plain cube, its metrics and
    ``argmin_<dim>`` (``grid_<dim>`` coordinates) over (drive, ratio, <springs>), a paper motor a
    drive with an ideal gearbox and ``n(drive, ratio)`` its gear ratio; a set cube, (condition,
    drive, ratio, <springs>) metrics and the day's aggregates without ``condition``; a drive file,
    (drive, ratio) optima (``ratio`` the final stage's, ``n(drive, ratio)`` = ``gearbox_ratio`` x
    ``ratio``), the spring configurations along ``config`` (or, where it stores every design, metrics
    over (drive, ratio, <springs>) as a grid's). Files of earlier releases (dims
    ``motor``, ``n`` or ``stage_ratio``) are named so too. Attributes: topology, objective, reduced_over and
    ``meta`` (the sweep's metadata, JSON text).
    """
    import xarray as xr

    k = kind(path)
    if k == "plain":
        return _plain(path)
    f = _open2(path)
    with f:
        meta = _get_json(f, "meta", path)
        coords, data = {}, {}
        want = None if variables is None else set(variables)
        spec = _get_json(f, "variables", path)
        renamed = _renamed(f, spec)
        for name, v in spec.items():
            if name in ("done", "chunk") or (want is not None and v["data"] and renamed.get(name, name) not in want):
                continue
            values = _read(f, name, path)
            if v["bool"]:
                values = values.astype(bool)
            attrs = {a: (x.decode() if isinstance(x, bytes) else x) for a, x in f[name].attrs.items()
                     if a in ("units", "comment")}
            (data if v["data"] else coords)[renamed.get(name, name)] = (
                [renamed.get(d, d) for d in v["dims"]], values, attrs)
        coords |= _drive_coords(coords)
        if f.attrs["kind"] in ("drive", b"drive"):
            _n_coordinate(path, meta, coords, data)
        attrs = {"kind": str(f.attrs["kind"]), "meta": json.dumps(meta)}
        for a in ("topology", "objective", "gait_set"):
            if a in meta:
                attrs[a] = meta[a]
        attrs["reduced_over"] = [dim(a) for a in meta.get("reduced_over", [])]
    return xr.Dataset(data, coords=coords, attrs=attrs)


def _n_coordinate(path, meta: dict, coords: dict, data: dict) -> None:
    """A drive file's ``n(drive, ratio)`` coordinate (r_g · ratio). Files of earlier releases stored each
    stored design's n instead (nan where none, along the cell dims): it is replaced by the coordinate,
    and a file without ``gearbox_ratio`` (it named its ratio dim ``stage_ratio``) gets its drives' r_g
    from the catalog rows it stores."""
    data.pop("n", None)
    if "n" in coords:
        return
    if "gearbox_ratio" not in coords:
        pairs = [(str(m), None if str(g) in ("", "None") else str(g))
                 for m, g in zip(coords["motor"][1], coords["gearbox"][1])]
        r_g = np.ones(len(pairs)) if meta.get("drives") == "paper" else \
            np.asarray(drive_catalog(path).drives(pairs)[1].gearbox_ratio, np.float64)
        coords["gearbox_ratio"] = (("drive",), r_g, {"units": "1", "comment": "r_g: n = gearbox_ratio x ratio"})
    coords["n"] = (("drive", "ratio"), gear_ratios(coords["gearbox_ratio"][1], coords["ratio"][1]), dict(N_ATTRS))


def variables(path) -> dict[str, tuple[str, ...]]:
    """The data variables of a finished format "2" file and their dims (no values read)."""
    with _open2(path) as f:
        spec = _get_json(f, "variables", path)
        renamed = _renamed(f, spec)
        drive = f.attrs["kind"] in ("drive", b"drive")  # a drive file's n is a coordinate in the one layout
        return {renamed.get(n, n): tuple(renamed.get(d, d) for d in v["dims"]) for n, v in spec.items()
                if v["data"] and n not in ("done", "chunk") and not (drive and n == "n")}


def read_cells(path, names, index) -> dict[str, np.ndarray]:
    """Some cells of a finished format "2" file, without reading its variables whole.

    ``index``: flat cell indices (C order over a variable's dims other than ``condition``, e.g.
    (drive, ratio[, <springs>][, front]) of a drive file). A coordinate along the cells (``n``, a
    spring dim) gives its value at each, and a spring axis the file does not sweep its
    ``model.ABSENT`` value. Returns, per name, the values at those cells:
    (len(index),), or (conditions, len(index)) for a variable along ``condition``. Read one stored
    chunk's slab along the first cell dim at a time (only the slabs that hold a wanted cell), so
    memory stays at a slab: a day's drive fronts hold every metric of every condition, too much
    to read whole. A failed checksum is a one-line ``StorageError``, as ``open_dataset``.
    """
    index = np.asarray(index, dtype=np.int64).reshape(-1)
    out = {}
    with _open2(path) as f:
        spec = _get_json(f, "variables", path)
        for name in names:
            coordinate = name in spec and not spec[name]["data"] and (
                "drive" in spec[name]["dims"] or (spec[name]["dims"] == [name] and name in model.ABSENT))
            if coordinate:  # n(drive, ratio), a drive's motor or gearbox, a spring dim's value
                out[name] = _cells_of_coordinate(f, spec, name, names, index)
                continue
            if name in model.ABSENT and name not in spec:  # an axis not swept: at its absent (rigid) value
                out[name] = np.full(len(index), model.ABSENT[name], np.float64)
                continue
            if name not in spec or not spec[name]["data"]:
                raise InputError("cube", f"{path}: dataset {name!r} is missing")
            dims, d = list(spec[name]["dims"]), f[name]
            cond = dims.index("condition") if "condition" in dims else None
            cell_axes = [i for i in range(len(dims)) if i != cond]
            at = np.unravel_index(index, tuple(d.shape[i] for i in cell_axes)) if len(index) else \
                tuple(np.zeros(0, np.int64) for _ in cell_axes)
            step = d.chunks[cell_axes[0]] if d.chunks else d.shape[cell_axes[0]]
            lead = tuple(d.shape[cond:cond + 1]) if cond is not None else ()
            vals = np.empty(lead + (len(index),), dtype=np.uint8 if d.dtype == np.uint8 else d.dtype)
            block = at[0] // max(step, 1)
            for b in np.unique(block):
                rows = np.flatnonzero(block == b)
                lo, hi = int(b) * step, min((int(b) + 1) * step, d.shape[cell_axes[0]])
                sel = [slice(None)] * len(dims)
                sel[cell_axes[0]] = slice(lo, hi)
                try:
                    slab = d[tuple(sel)]
                except OSError:
                    raise StorageError("cube", f"{path}: dataset {name!r} is damaged (checksum mismatch or "
                                               "unreadable chunk); rerun the sweep to recompute it") from None
                if cond is not None:
                    slab = np.moveaxis(slab, cond, 0)
                    vals[:, rows] = slab[(slice(None), at[0][rows] - lo, *(a[rows] for a in at[1:]))]
                else:
                    vals[rows] = slab[(at[0][rows] - lo, *(a[rows] for a in at[1:]))]
            out[name] = vals.astype(bool) if spec[name]["bool"] else vals
    return out


def _cells_of_coordinate(f, spec: dict, name: str, names, index: np.ndarray) -> np.ndarray:
    """A coordinate's value at each flat cell of the cell dims the other ``names`` (or the file's
    feasibility) lie along: a drive file's n(drive, ratio), or a spring dim's value, at its stored designs."""
    ref = next(n for n in (*names, "feasible_all", "feasible") if spec.get(n, {}).get("data"))
    dims = [d for d in spec[ref]["dims"] if d != "condition"]
    shape = tuple(f[ref].shape[i] for i, d in enumerate(spec[ref]["dims"]) if d != "condition")
    at = np.unravel_index(index, shape) if len(index) else (np.zeros(0, np.int64),) * len(shape)
    return np.asarray(_read(f, name, f.filename))[tuple(at[dims.index(d)] for d in spec[name]["dims"])]


def spring_configs(ds) -> dict[str, np.ndarray]:
    """A drive file's spring configurations, flat, (C,) each (k_s, k_p, theta_eq_deg): its ``config``
    coordinates, or where it stores every design the product of its spring dims (an axis not swept at
    its ``model.ABSENT`` value), in the order of the designs along those dims."""
    if "config" in ds.dims:
        return {k: np.asarray(ds[f"spring_{k}"].values, np.float64) for k in space.SPRING_AXES}
    return space.spring_configs(*(ds[k].values if k in ds.dims else [model.ABSENT[k]] for k in space.SPRING_AXES))


def _plain(path):
    import xarray as xr

    from ankle_jax import quantities

    with Cube(path) as c:
        if not c.complete:
            n = f"{int(c.done.sum())} of {c.done.size} chunks"
            raise InputError("cube", f"{path} is being written ({n}); read it once the sweep has finished"
                             if _hdf5.being_written(path) else
                             f"{path} is an unfinished sweep ({n}); rerun the same command to resume it")
        coords = {dim(a): (dim(a), v, {**dim_attrs(a), "units": c[a].attrs.get("units", "")})  # the file's units
                  for a, v in c.axes.items()}
        coords |= paper_drive_coords(c.axes["motor"], c.axes.get("n"))
        coords.update({dim(f"grid_{a}"): (dim(f"grid_{a}"), c.grid[a]) for a in c.reduced_over})
        data = {}
        for name in (*c.metric_names, *(f"argmin_{a}" for a in c.reduced_over)):
            v = c._read(name, ())
            attrs = {"units": quantities.get(name).storage_unit} if name in quantities.REGISTRY else {}
            data[dim(name)] = (tuple(map(dim, c.axes)), v.astype(bool) if name == "feasible" else v, attrs)
        return xr.Dataset(data, coords=coords, attrs={"kind": "plain", "topology": c.topology,
                                                      "objective": c.meta.get("objective", ""),
                                                      "reduced_over": [dim(a) for a in c.reduced_over],
                                                      "gait": c.meta.get("gait", {}).get("source", ""),
                                                      "meta": json.dumps(c.meta)})


def meta(path) -> dict:
    """The metadata a format "2" file was written with (spec, options, catalog rows, ...)."""
    with _open2(path) as f:
        return _get_json(f, "meta", path)


def _gaits(f, path) -> dict[str, tuple[gait_mod.Gait, dict]]:
    g = f["gaits"]
    out = {}
    for name in _get_json(g, "order", path):
        h = g[name]
        a = _get_json(h, "gait", path)
        gait = gait_mod.from_arrays(_read(h, "angle", path), _read(h, "torque", path), np.float64(a["dt"]),
                                    source=a["source"], sha256=a["sha256"], mass=a["mass"], harmonics=a["harmonics"],
                                    periodic=a["periodic"], angle_offset_deg=a["angle_offset_deg"])
        out[name] = (gait, a)
    return out


def gait_set(path) -> gaitset_mod.GaitSet:
    """The gait set a set cube (or a drive file over a set) was swept with, rebuilt bit for bit from
    its stored strides."""
    with _open2(path) as f:
        m = _get_json(f, "meta", path)
        if "weights" not in m:
            raise InputError("cube", f"{path} was not swept over a gait set")
        conds = tuple(gaitset_mod.Condition(gait=g, name=n, weight=float(m["weights"][n]))
                      for n, (g, _) in _gaits(f, path).items())
    return gaitset_mod.GaitSet(conds, source=m["gait_set"], sha256=m["gait_set_sha256"])


def gait(path) -> gait_mod.Gait | gaitset_mod.GaitSet:
    """The gait a drive file was swept with, from its stored samples (bit for bit); over a gait set,
    the set (``gait_set``)."""
    with _open2(path, "drive") as f:
        if "weights" in _get_json(f, "meta", path):
            return gait_set(path)
        return next(iter(_gaits(f, path).values()))[0]


def options(meta_: dict) -> model.ModelOptions:
    """The model options of a file's ``meta`` (a non-finite number is stored as "inf"/"nan", as JSON has none)."""
    numeric = {f.name for f in dataclasses.fields(model.ModelOptions) if isinstance(f.default, float)}
    return model.ModelOptions(**{k: float(v) if k in numeric and v in ("inf", "-inf", "nan") else v
                                 for k, v in meta_["options"].items()})


def set_catalog(meta_: dict) -> catalog_mod.Catalog:
    """The motors a set cube was swept with, from the rows it stores (user motors included)."""
    return catalog_mod.from_tables(meta_["motor_tables"])


def drive_name(meta: dict, motor: str, gearbox: str) -> str:
    """A drive of a drive file in words (``mgdb.drive_name``) from the catalog rows its ``meta`` stores; a
    paper motor's is its name."""
    if meta.get("drives") == "paper":
        return motor
    rows = meta["catalog_rows"]
    return mgdb_drive_name(rows["motors"][motor], rows["gearboxes"][gearbox] if gearbox not in ("", "None") else None)


def drive_catalog(path) -> MgdbCatalog | catalog_mod.Catalog:
    """The catalog rows a drive file was swept with, as an ``MgdbCatalog`` of just those drives; a
    file of paper motors (``meta["drives"] == "paper"``) as the ``catalog.Catalog`` of their stored
    TOML tables, whose ``drives`` are the same ideal-gearbox drives."""
    m = meta(path)
    rows = m["catalog_rows"]
    if m.get("drives") == "paper":
        return catalog_mod.from_tables(rows["motors"])
    fix = lambda row: {k: (float(v) if v in ("inf", "-inf", "nan") else v) for k, v in row.items()}  # noqa: E731
    pairs = tuple(sorted(tuple(p) for p in m["pairs"]))
    return MgdbCatalog(source=m["catalog"], motors={k: fix(r) for k, r in rows["motors"].items()},
                       gearboxes={k: fix(r) for k, r in rows["gearboxes"].items()}, pairs=pairs, entries=len(pairs),
                       skipped=(), load_seconds=0.0)


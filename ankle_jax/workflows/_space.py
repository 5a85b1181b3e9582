"""One entry point for a sweep of any kind: ``sweep(space, path=None)``.

``space`` is a ``space.SweepSpec`` (or a spec file, or a ``GridSpec`` over one gait); its kind
chooses the engine (plain and set: the grid kernels; drives and drives_set, and a plain or set
space that keeps the (energy, mass) front: the drive engine, each paper motor a drive with an
ideal gearbox),
and every kind is written by the one cube writer. Without ``path`` the file is written to a
temporary folder and read back as an in-memory ``xarray.Dataset`` (small spaces only).
"""

from __future__ import annotations

import math
import tempfile
from pathlib import Path

from ankle_jax import space as space_mod
from ankle_jax.errors import InputError
from ankle_jax.physics import gait as gait_mod
from ankle_jax.physics import catalog as catalog_mod
from ankle_jax.physics import mgdb, model
from ankle_jax.store import dataset as store
from ankle_jax.workflows import _sweep

#: Paper motors per block of a drive file (each block: one motor x every n x every spring configuration).
PAPER_CHUNK = 1
#: The largest space ``sweep(space)`` (no path) computes into memory: stored cells × conditions.
MAX_IN_MEMORY = 20_000_000


def as_space(space, *, gait_set: str | None = None, mass: float | None = None) -> space_mod.SweepSpec:
    """A ``SweepSpec`` from a spec, a spec file's path, or a ``GridSpec`` (one gait); ``gait_set`` and
    ``mass`` as the command line gives them (only with a spec file: a spec object already holds them)."""
    if isinstance(space, (str, Path)):
        return space_mod.SweepSpec.load(space, gait_set=gait_set, mass=mass)
    for name, v in (("gait_set", gait_set), ("mass", mass)):
        if v is not None:
            raise InputError(name, "only with a spec file (a SweepSpec holds its conditions and mass)")
    if isinstance(space, space_mod.SweepSpec):
        return space
    if isinstance(space, space_mod.GridSpec):
        return space_mod.SweepSpec("paper", space_mod.Conditions(dict(space.gait)), grid=space, source=space.source)
    raise InputError("space", f"expected a SweepSpec, a GridSpec or a spec file, got {type(space).__name__}")


def _drive_inputs(spec: space_mod.SweepSpec, force: bool):
    """The catalog, the (motor, gearbox) pairs and the gait (or set) of a sweep over catalog drives."""
    d = spec.drive
    catalog = mgdb.load(d.catalog)
    if spec.kind == "drives_set":
        return catalog, d.select(catalog), spec.conditions.load_set(force=force)
    g = d.gait
    gait = gait_mod.load(g["source"], mass=g["mass"], stride_time=g["stride_time"], harmonics=g["harmonics"],
                         samples=g["samples"], force=force)
    return catalog, d.select(catalog), gait


def _paper_drive_inputs(spec: space_mod.SweepSpec, force: bool):
    """A front over paper drives on the drive engine: the motors (a ``catalog.Catalog``, each an
    ideal-gearbox drive), their (motor, None) pairs, the spring configurations (every product of
    the topology's spring axes, absent ones at ``model.ABSENT``) and the gait (or set)."""
    grid = spec.grid
    cat = catalog_mod.load_catalog(*grid.motors_files).subset(grid.motors)
    configs = space_mod.spring_configs(*(grid.axes.get(a, [model.ABSENT[a]]) for a in model.ABSENT))
    conditions = spec.conditions.load_set(force=force) if spec.kind == "set" else spec.conditions.load_gait(force=force)
    return cat, [(m, None) for m in grid.motors], configs, conditions


def _stored_cells(spec: space_mod.SweepSpec, force: bool) -> int:
    """Cells the file stores per condition: the grid's, or drives x stage ratios (x front points)."""
    if spec.drive is None:
        if spec.keep == "front":
            return len(spec.grid.motors) * len(spec.grid.axes["n"]) * spec.front_size
        return int(spec.grid.cells)
    _, pairs, _ = _drive_inputs(spec, force)
    per = {"front": spec.front_size, "all": len(spec.drive.configs["k_s"])}.get(spec.keep, 1)
    kept = math.prod(len(spec.drive.spring_axes[a]) for a in spec.drive.kept)
    return len(pairs) * len(spec.drive.stage_ratio) * per * (1 if spec.keep == "all" else kept)


def sweep(space, path=None, *, overwrite: bool = False, progress=None, force: bool = False,
          gait_set: str | None = None, mass: float | None = None, kernel: str = "fast", source=None,
          on_estimate=None, meta: dict | None = None, max_in_memory: int = MAX_IN_MEMORY, **plain):
    """Sweep a design space of any kind into the file at ``path`` (resuming a matching one), or
    into memory.

    ``space``: a ``SweepSpec``, the path of a spec file (``gait_set``/``mass`` as ``--gait-set`` and
    ``--mass``), or a ``GridSpec`` over one gait. Kinds: ``plain`` and ``set`` sweep the paper's
    motors (n an axis) over one gait or every condition of a set; ``drives`` and ``drives_set``
    sweep catalog drives (n = r_g·r_s) reduced over the springs (or, with ``[reduce] axes = []``,
    every design stored along the spring dims). ``path=None``: the file goes to a
    temporary folder and comes back as an ``xarray.Dataset`` (refused above ``max_in_memory``
    stored cells × conditions). With a path: returns ``SweepResult`` (plain), ``SetSweepResult``
    (set) or ``DriveSweep`` (catalog drives). ``progress(done, total)`` after each chunk;
    ``on_estimate(estimate)`` once before any work; ``source`` who computes the chunks (default
    this process, ``dask_sweep.chunk_source`` a cluster). ``meta``: extra metadata of a set or
    drive file. The plain grid's own options (``shards``, ``max_chunks``) are refused for the
    other kinds.
    """
    spec = as_space(space, gait_set=gait_set, mass=mass)
    if path is None:
        n = _stored_cells(spec, force) * (1 if spec.kind in ("plain", "drives") else
                                          len(spec.conditions.load_set(force=force)))
        if n > max_in_memory:
            raise InputError("path", f"{n:.3g} stored cells x conditions is more than max_in_memory="
                                     f"{max_in_memory:.3g}; give a path to sweep it to a file")
        with tempfile.TemporaryDirectory(prefix="ankle-jax-sweep-") as d:
            out = Path(d) / "sweep.h5"
            sweep(spec, out, overwrite=overwrite, progress=progress, force=force, kernel=kernel, source=source,
                  on_estimate=on_estimate, meta=meta, **plain)
            return store.open_dataset(out).load()
    if (spec.kind != "plain" or spec.keep == "front") and plain:
        raise InputError(next(iter(plain)), f"only for a plain grid sweep (this space is of kind {spec.kind!r}"
                                            f"{', keeping a front' if spec.keep == 'front' else ''})")
    common = dict(overwrite=overwrite, progress=progress, force=force, source=source, on_estimate=on_estimate)
    if spec.drives == "paper" and spec.keep == "front":
        if kernel != "fast":
            raise InputError("kernel", "a front over paper drives runs on the drive engine (one kernel)")
        cat, pairs, configs, conditions = _paper_drive_inputs(spec, force)
        full = {"spec": _sweep.without_directories(spec.source), **(meta or {})}
        return _sweep.sweep_drives_to(path, cat, pairs, spec.grid.axes["n"], configs, conditions, spec.grid.options,
                                      objective="E_elec_J", chunk=PAPER_CHUNK, meta=full, keep="front",
                                      front_size=spec.front_size, **common)
    if spec.kind == "plain":
        if meta is not None:
            raise InputError("meta", "a plain cube records its own metadata (meta is for set and drive files)")
        return _sweep.sweep(spec.grid, path, kernel=kernel, **common, **plain)
    if spec.kind == "set":
        grid = spec.grid
        full = {**_sweep.set_meta(grid, spec.conditions.set_path), **(meta or {})}
        return _sweep.sweep_set_to(path, grid, spec.conditions.load_set(force=force), meta=full, kernel=kernel,
                                    **common)
    if kernel != "fast":
        raise InputError("kernel", "only for the paper's motors (catalog drives have one engine)")
    d = spec.drive
    catalog, pairs, conditions = _drive_inputs(spec, force)
    full = {"spec": _sweep.without_directories(spec.source), "motor_filter": d.motor_filter,
            "gearbox_filter": d.gearbox_filter, **(meta or {})}
    return _sweep.sweep_drives_to(path, catalog, pairs, d.stage_ratio, d.configs, conditions, d.options,
                                  objective=d.objective, energy_cap=d.max_energy_J,
                                  stage_efficiency=d.stage_efficiency, chunk=d.chunk_drives, meta=full,
                                  keep=spec.keep, front_size=spec.front_size, spring_axes=d.spring_axes, kept=d.kept,
                                  **common)

"""``ankle-jax sweep``: a grid sweep into a resumable HDF5 cube (in process or on Dask)."""

from __future__ import annotations

import signal
import sys
from pathlib import Path

import click

from ankle_jax import space
from ankle_jax.engine import grid
from ankle_jax import workflows
from ankle_jax.cli._options import (DASK_FLAGS, check_not_input, chunk_source, dask_options, flags, gait_set_option,
                                    progress_bar)
from ankle_jax.errors import InputError

DEFAULT_DIR = "out"
ELASTIC = ("sea", "pea", "sea_ups")
FLAGS = {"output": "-o", "shards": "--shards", **DASK_FLAGS}


def _run_one(spec, output, overwrite, quiet, kernel="fast", source=None, shards=None, force=False):
    check_not_input(output, "output", [spec.gait["source"], *spec.motors_files])
    bar, progress = progress_bar(f"{spec.topology} {spec.cells:.3g} cells", spec.cells, quiet)
    try:
        with bar:
            res = workflows.sweep(spec, output, overwrite=overwrite, progress=progress, kernel=kernel, source=source,
                                  shards=shards, force=force,
                                  on_estimate=lambda est: click.echo(f"{output}: estimate {est.summary()}", err=True))
    except workflows.Interrupted as e:
        click.echo(f"\n{e}", err=True)
        sys.exit(143 if e.signum == signal.SIGTERM else 130)  # 128 + the signal's number
    if res.recomputed_damaged:
        click.echo(f"{res.path}: {res.recomputed_damaged} damaged chunks (checksum mismatch) were recomputed", err=True)
    click.echo(f"{res.path}: {spec.topology}, {res.cells} cells ({'complete' if res.complete else 'incomplete'}); "
               f"computed {res.computed_cells:.0f} cells in {res.seconds:.1f} s ({res.rate:.3g} cells/s)")


def _runs(config, output, topologies, mass=None) -> list:
    """(spec, cube path) of each sweep: CONFIG's, or the default grids' into a directory."""
    if config is not None:
        spec = _plain(space.SweepSpec.load(config, mass=mass)).grid
        if output:
            return [(spec, Path(output))]
        Path(DEFAULT_DIR).mkdir(exist_ok=True)  # named after the config: never the default grids' cubes
        return [(spec, Path(DEFAULT_DIR) / f"{Path(config).stem}.h5")]
    outdir = Path(output or DEFAULT_DIR)
    if outdir.suffix == ".h5":
        raise InputError("-o", f"without CONFIG, -o is a directory for one cube per topology, got {outdir}")
    try:
        outdir.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise InputError("-o", f"cannot create directory {outdir}: {e.strerror}") from None
    if mass is not None:
        raise InputError("--mass", "only with CONFIG (the default grids are for the default subject)")
    return [(space.GridSpec.default(t), outdir / f"sweep_{t}.h5") for t in topologies or ELASTIC]


def _plain(spec: space.SweepSpec) -> space.SweepSpec:
    """A spec that ``sweep`` runs as a grid over paper drives (catalog drives go to ``_drives``)."""
    if spec.drives != "paper":
        raise InputError("drives", "a sweep over catalog drives takes no --topology or default grids")
    return spec


def _drives(config, output, gait_set, mass, overwrite, quiet, force, scheduler, cluster, given):
    """A spec over catalog drives (its kind ``drives`` or ``drives_set``): the drive sweep into a drive file."""
    from ankle_jax.cli.drives import drives_cmd

    for flag, value in given.items():
        if value:
            raise InputError(flag, "does not apply to a sweep over catalog drives (a drive file is one file, "
                                   "written by blocks of drives: chunk_drives)")
    if not output:
        Path(DEFAULT_DIR).mkdir(exist_ok=True)
        output = Path(DEFAULT_DIR) / f"{Path(config).stem}.h5"
    click.get_current_context().invoke(drives_cmd, spec_path=config, out_path=str(output), overwrite=overwrite,
                                       quiet=quiet, force=force, gait_set=gait_set, mass=mass, top=5,
                                       scheduler=scheduler, cluster=cluster)


def _paper_front(config, output, gait_set, mass, overwrite, quiet, force, scheduler, cluster, given):
    """A plain or set spec keeping the (energy, mass) front: the paper's motors as ideal-gearbox drives on
    the drive engine, into a drive file (its ratio axis n; ``workflows.sweep``, the one writer)."""
    for flag, value in given.items():
        if value:
            raise InputError(flag, "does not apply to a kept front (a drive file, written by blocks of one motor)")
    spec = space.SweepSpec.load(config, gait_set=gait_set, mass=mass)
    dask = chunk_source(scheduler, cluster)  # checked now, started once the inputs are read
    if not output:
        Path(DEFAULT_DIR).mkdir(exist_ok=True)
        output = Path(DEFAULT_DIR) / f"{Path(config).stem}.h5"
    grid, conds = spec.grid, spec.conditions
    many = spec.kind == "set"
    gs = conds.load_set(force=force) if many else None
    sources = [c.gait.source for c in gs.conditions] if many else [grid.gait["source"]]
    check_not_input(output, "-o", [*sources, *grid.motors_files,
                                       *([conds.gait_set or conds.strides] if many else [])])
    D = len(grid.motors)
    bar, progress = progress_bar(f"{grid.topology} front ({D} motors) -> {output}", D, quiet, unit="motors")
    try:
        with dask as source, bar:
            res = workflows.sweep(spec, output, overwrite=overwrite, progress=progress, force=force, source=source,
                                  on_estimate=lambda est: click.echo(f"{output}: estimate {est.summary()}", err=True))
    except InputError as e:
        raise InputError("-o" if e.field == "output" else e.field, e.message) from None
    except workflows.Interrupted as e:
        click.echo(f"\n{e}", err=True)
        sys.exit(143 if e.signum == signal.SIGTERM else 130)
    if res.front_truncated.any():
        click.echo(f"warning: {int(res.front_truncated.sum())} fronts had more than {spec.front_size} points; their "
                   "lowest-energy points are kept (raise [reduce] front_size for every point)", err=True)
    S, C = len(res.stage_ratios), len(res.configs["k_s"])
    click.echo(f"{output}: {grid.topology}, {D} motors x {S} n x {C} spring configurations"
               + (f" x {len(gs)} conditions" if many else "") + f", the (energy, mass) front of each motor and n "
               f"kept ({int((res.front >= 0).sum())} points, {int((res.front[..., 0] >= 0).sum())} of {D * S} "
               f"(motor, n) with a feasible design); {res.seconds:.1f} s")


@click.command("sweep")
@click.argument("config", required=False, type=click.Path())
@click.option("-o", "--output", type=click.Path(),
              help="Cube file (with CONFIG; default out/<CONFIG name>.h5); without CONFIG the output directory "
                   "for the default grids (default out/).")
@click.option("--topology", "topologies", multiple=True, type=click.Choice(ELASTIC),
              help="Without CONFIG: run only these default grids (repeatable; default all three).")
@click.option("--overwrite", is_flag=True, help="Replace an existing cube holding a different sweep.")
@click.option("--quiet", is_flag=True, help="No progress bar.")
@click.option("--force", is_flag=True, help="Start even if the estimated cube does not fit the free disk space or "
                                            "memory, and accept a gait outside the plausible ranges of a stride.")
@click.option("--kernel", type=click.Choice(list(grid.KERNELS)), default="fast", hidden=True,
              help="Kernel (reference: vmap of model.evaluate; for checks and benchmarks).")
@dask_options
@click.option("--shards", type=click.Path(file_okay=False),
              help="With CONFIG: each chunk is written to its own shard file in this directory (shared storage "
                   "for Dask workers) and the cube is an HDF5 virtual dataset over them.")
@gait_set_option
@click.option("--mass", type=float, default=None,
              help="The subject's body mass, kg, for every condition (with CONFIG; refused where the spec or the "
                   "gait set gives another).")
@flags(FLAGS)
def sweep_cmd(config, output, topologies, overwrite, quiet, kernel, scheduler, cluster, shards, force, gait_set=None,
              mass=None):
    """Evaluate every cell of a grid over (motor, n, k_s, k_p, θ_eq) into an HDF5 cube.

    CONFIG is a TOML spec (see the docs, "Grid sweeps"): a grid over the paper's motors, over one gait
    or a gait set, or a sweep over catalog drives (as `ankle-jax drives CONFIG -o FILE`). A grid spec with
    [reduce] keep = ["front", "E_elec_J", "actuator_mass_kg"] keeps each (motor, n)'s (energy, mass) front
    over every spring design, in a drive file (the paper's motors as ideal-gearbox drives). Without it, the built-in default grids
    (the paper's ranges, >= 1e7 cells per topology, both catalog motors) run for sea, pea and
    sea_ups, one cube each. Rerunning the same command resumes an interrupted sweep. The estimated
    size, memory and time are printed first; a sweep that would not fit is refused unless --force.
    With --scheduler or --cluster the chunks run on Dask workers (pip install 'ankle-jax[dask]'), for
    every kind of spec; this process stays the only writer and the file is the same bit for bit.
    """
    if shards and config is None:
        raise InputError("--shards", "only with CONFIG (one sweep, one shard directory)")
    if config is not None and topologies:
        raise InputError("--topology", "only without CONFIG (the config names its topology)")
    whole = space.SweepSpec.load(config, gait_set=gait_set, mass=mass) if config is not None else None
    kind = whole.kind if whole is not None else "plain"
    if whole is not None and whole.drives == "paper" and whole.keep == "front":
        return _paper_front(config, output, gait_set, mass, overwrite, quiet, force, scheduler, cluster,
                            {"--shards": shards, "--kernel": kernel != "fast"})
    if kind in ("drives", "drives_set"):
        return _drives(config, output, gait_set, mass, overwrite, quiet, force, scheduler, cluster,
                       {"--shards": shards, "--kernel": kernel != "fast"})
    if gait_set is not None or kind != "plain":
        return _set_sweep(config, output, gait_set, overwrite, quiet, kernel, scheduler, cluster, shards, force, mass)
    dask = chunk_source(scheduler, cluster)  # starts nothing until entered
    runs = _runs(config, output, topologies, mass)
    with dask as source:
        for spec, out in runs:
            if config is None:
                click.echo(f"default grid {spec.topology}: {spec.cells:.3g} cells -> {out}", err=True)
            _run_one(spec, out, overwrite, quiet, kernel, source, shards, force)


def _set_sweep(config, output, gait_set, overwrite, quiet, kernel, scheduler, cluster, shards, force, mass):
    """A gait set (``--gait-set`` or the spec's ``[conditions] gait_set``): one CONFIG grid over every
    condition of the set, into one set cube; the spec's mass (or ``--mass``) applies to every condition."""
    if config is None:
        raise InputError("--gait-set", "needs CONFIG (a grid spec; its [gait] mass, harmonics and samples apply to "
                                       "every condition of the set)")
    spec = _plain(space.SweepSpec.load(config, gait_set=gait_set, mass=mass))
    if shards:
        raise InputError("--shards", "does not apply to a gait set (a set cube is one file)")
    dask = chunk_source(scheduler, cluster)  # checked now, started once the inputs are read
    if not output:
        Path(DEFAULT_DIR).mkdir(exist_ok=True)
        output = Path(DEFAULT_DIR) / f"{Path(config).stem}_set.h5"
    conds = spec.conditions
    set_path = conds.set_path
    gs = conds.load_set(force=force)
    spec.grid.check_over(gs.names)
    with dask as source:
        _run_set_sweep(spec.grid, output, gs, overwrite=overwrite, quiet=quiet, force=force, kernel=kernel,
                      set_path=set_path, source=source)


def _run_set_sweep(spec, out, gait_set, *, overwrite: bool, quiet: bool, force: bool, kernel: str = "fast",
                  set_path: str | None = None, source=None) -> None:
    """``sweep CONFIG --gait-set SET``: every condition, chunk by chunk, into one resumable set cube
    (``source``: a Dask chunk source, or None for this process)."""
    from ankle_jax.store import dataset as store

    out = Path(out)
    check_not_input(out, "output", [*([set_path] if set_path else []), *(c.gait.source for c in gait_set.conditions),
                                    *spec.motors_files])
    meta = workflows.set_meta(spec, set_path)
    bar, progress = progress_bar(f"{spec.topology} {spec.cells:.3g} designs x {len(gait_set)} conditions",
                                 spec.cells, quiet, unit="designs")
    try:
        with bar:
            res = workflows.sweep_set_to(out, spec, gait_set, meta=meta, kernel=kernel, overwrite=overwrite,
                                         progress=progress, force=force, source=source,
                                         on_estimate=lambda est: click.echo(f"{out}: estimate {est.summary()}",
                                                                            err=True))
    except workflows.Interrupted as e:
        click.echo(f"\n{e}", err=True)
        sys.exit(143 if e.signum == signal.SIGTERM else 130)
    ds = store.open_dataset(out, variables=["feasible_all"])
    n_feas = int(ds["feasible_all"].values.sum())
    rate = spec.cells * len(gait_set) * res.computed_chunks / max(res.chunks, 1) / res.seconds if res.seconds else 0
    click.echo(f"{out}: {spec.topology}, {spec.cells} designs x {len(gait_set)} conditions ({gait_set.source}); "
               f"computed {res.computed_chunks} of {res.chunks} chunks in {res.seconds:.1f} s "
               f"({rate:.3g} design-conditions/s); {n_feas} stored cells feasible in every condition")


COMMANDS = (sweep_cmd,)

"""``ankle-jax drives SPEC``: the reduced sweep over catalog drives and the best drives it finds."""

from __future__ import annotations

import math
from pathlib import Path

import click

from ankle_jax.engine import drive_sweep
from ankle_jax import space
from ankle_jax.physics import mgdb
from ankle_jax.physics import gait as gait_mod
from ankle_jax._data import data_path
from ankle_jax.cli._options import (DASK_FLAGS, check_not_input, chunk_source, dask_options, drive_design_text,
                                    drive_metrics_text, echo_drive_names, flags, jsonable, phase, progress_bar,
                                    write_json)
from ankle_jax.errors import InputError, read_toml


@click.command("drives")
@click.argument("spec_path", type=click.Path(), required=False)
@click.option("--top", type=int, default=10, show_default=True, help="How many drives to list.")
@click.option("--by", "objective", type=click.Choice(space.DRIVE_OBJECTIVES), default=None,
              help="Objective (overrides the spec's): E_elec_J or actuator_mass_kg.")
@click.option("--max-energy", type=float, default=None, help="Only designs with E_elec ≤ this, J per stride.")
@click.option("--json", "json_path", type=click.Path(), help="Write the best drives (with their catalog rows) here.")
@click.option("-o", "--output", "out_path", type=click.Path(),
              help="Write every (drive, stage ratio) optimum, float64 re-evaluated, to this HDF5 drive file.")
@click.option("--overwrite", is_flag=True, help="Replace an existing --output file (of another sweep).")
@click.option("--force", is_flag=True, help="Start even if the estimated file or a chunk's memory does not fit.")
@click.option("--quiet", is_flag=True, help="No progress bar.")
@click.option("--gait-set", "gait_set", default=None,
              help="Sweep the drives over a gait set (a shipped set's name or a TOML): the limits in every condition, "
                   "the day's energy (J/day); as [conditions] gait_set in the spec.")
@click.option("--mass", type=float, default=None, help="The subject's body mass, kg, for every condition.")
@dask_options
@flags(DASK_FLAGS)
def drives_cmd(spec_path, top, objective, max_energy, json_path, quiet, out_path=None, overwrite=False, force=False,
               gait_set=None, mass=None, scheduler=None, cluster=None):
    """Every drive of a catalog (motor–gearbox pairs passing the spec's filters) × stage ratios × spring
    configurations, reduced to each drive's best design; lists the best drives, re-evaluated in float64.
    Without SPEC, the built-in sweep (data/drives.toml: every pair with a motor ≤ 1 kg, 8 stage
    ratios, 441 spring configurations).

    \b
    SPEC (TOML):  catalog = "mgdb"; motor_filter = "mass_kg <= 1"; objective = "actuator_mass_kg";
                  max_energy_J = 30; stage_efficiency = 0.95
                  [axes] stage_ratio = {logspace = [0.5, 32, 8]}, k_s, k_p, theta_eq_deg
                  [gait] / [model] as in a grid spec; chunk_drives = 64 (drives per chunk)

    With -o the sweep goes to a drive file chunk by chunk (a killed run resumes with the same
    command; a second writer of the same file is refused at once); with --scheduler or --cluster
    its blocks run on Dask workers, this process writing the same file bit for bit.
    """
    if top < 1:
        raise InputError("--top", f"must be >= 1, got {top}")
    if max_energy is not None and not max_energy > 0:
        raise InputError("--max-energy", f"must be > 0, got {max_energy}")
    if overwrite and not out_path:
        raise InputError("--overwrite", "only with -o (a drive file to replace)")
    for flag, given in (("--scheduler", scheduler), ("--cluster", cluster)):
        if given and not out_path:
            raise InputError(flag, "only with -o (the blocks of a drive file; without it the sweep runs here, "
                                   "in memory)")
    dask = chunk_source(scheduler, cluster)  # checked now, started once the inputs are read
    if spec_path is None:
        spec_path = data_path("drives.toml")
    doc = read_toml(spec_path, "spec")
    whole = space.SweepSpec.from_dict(doc, base_dir=Path(spec_path).resolve().parent, gait_set=gait_set, mass=mass)
    if whole.drives != "catalog":
        raise InputError("spec", f"{spec_path} sweeps the paper's motors (n an axis): run it with `ankle-jax sweep`")
    spec, many, keep = whole.drive, whole.kind == "drives_set", whole.keep
    if keep == "all":  # nothing reduced: every design goes to the file, none is held here
        if not out_path:
            raise InputError("--output", f"{spec_path} reduces over no axis ([reduce] axes = []), so every design "
                                         "is stored: give -o FILE.h5")
        if max_energy is not None:
            raise InputError("--max-energy", "a cap picks each reduction's optimum; with [reduce] axes = [] every "
                                             "design is stored (give the cap to `ankle-jax best --max-energy`)")
    g = spec.gait  # validated by DriveSpec as a grid spec's [gait]
    if many:
        gait = whole.conditions.load_set(force=force)
    else:
        gait = gait_mod.load(g["source"], mass=g["mass"], stride_time=g["stride_time"], harmonics=g["harmonics"],
                             samples=g["samples"])
    cat = mgdb.load(spec.catalog)
    pairs = spec.select(cat)
    objective = objective or spec.objective
    cap = spec.max_energy_J if max_energy is None else max_energy
    total = len(pairs) * len(spec.stage_ratio) * len(spec.configs["k_s"])
    kw = dict(objective=objective, energy_cap=cap, stage_efficiency=spec.stage_efficiency, chunk=spec.chunk_drives,
              keep=keep, front_size=whole.front_size)
    if out_path:
        import signal
        import sys

        from ankle_jax.workflows import Interrupted
        from ankle_jax.workflows._sweep import sweep_drives_to

        existed = Path(out_path).exists()  # a file made here with nothing under a cap is removed again
        sources = [c.gait.source for c in gait.conditions] if many else [g["source"]]
        set_file = [whole.conditions.gait_set or whole.conditions.strides] if many else []
        inputs = [spec_path, *sources, *set_file, *(p for p in Path(spec.catalog).glob("*") if spec.catalog != "mgdb")]
        check_not_input(out_path, "--output", inputs)
        ctx, cb = progress_bar(f"drives ({len(pairs)} pairs) -> {out_path}", len(pairs), quiet, unit="drives")
        meta = {"spec": doc, "spec_path": str(spec_path), "motor_filter": spec.motor_filter,
                "gearbox_filter": spec.gearbox_filter}
        try:
            with dask as source, ctx:
                result = sweep_drives_to(out_path, cat, pairs, spec.stage_ratio, spec.configs, gait, spec.options,
                                         meta=meta, overwrite=overwrite, force=force, progress=cb, source=source,
                                         spring_axes=spec.spring_axes, kept=spec.kept,
                                         on_estimate=lambda est: click.echo(f"{out_path}: estimate {est.summary()}",
                                                                            err=True), **kw)
        except InputError as e:
            raise InputError("--output" if e.field == "output" else e.field, e.message) from None
        except Interrupted as e:
            click.echo(f"\n{e}", err=True)
            sys.exit(143 if e.signum == signal.SIGTERM else 130)
    else:
        ctx, cb = progress_bar(f"drives ({len(pairs)} pairs)", total, quiet)
        with ctx:
            result = drive_sweep.sweep_drives(cat, pairs, spec.stage_ratio, spec.configs, gait, spec.options,
                                              progress=cb, force=force,
                                              groups=drive_sweep.config_groups(spec.spring_axes, spec.kept), **kw)
    per = "day" if many else "stride"
    best = drive_sweep.best_drives(result, top)
    if not len(best):
        where = f" in every condition of {gait.source}" if many else ""
        if math.isfinite(cap):  # a cap nothing meets is bad input: the file this call made is not kept
            if out_path and not existed:
                Path(out_path).unlink(missing_ok=True)
            raise InputError("--max-energy" if max_energy is not None else "max_energy_J",
                             f"no design among {total:.4g} ({len(pairs)} drives) is feasible under {cap:g} J per "
                             f"{per}{where}" + ("; nothing written" if out_path and not existed else ""))
        click.echo(f"{total:.4g} designs, {len(pairs)} drives: none is feasible{where}"
                   + (f"; `ankle-jax best {out_path}` lists the least overloaded" if out_path else ""))
        return
    with phase("float64 re-evaluation"):
        rows = drive_sweep.evaluate_winners(cat, result, gait, spec.options, best,
                                            stage_efficiency=spec.stage_efficiency)
    cell = f"drive, stage ratio and {', '.join(spec.kept)} value" if spec.kept else "drive and stage ratio"
    kept = (f"; kept the (energy, mass) front of each {cell} ({int((result.front >= 0).sum())} points)"
            if result.front is not None else "")
    if result.front is not None and result.front_truncated.any():
        click.echo(f"warning: {int(result.front_truncated.sum())} fronts had more than {whole.front_size} points; "
                   "their lowest-energy points are kept (raise [reduce] front_size for every point)", err=True)
    click.echo(f"{total:.4g} designs, {len(pairs)} drives" + (f" x {len(gait)} conditions" if many else "")
               + f", {result.seconds:.1f} s ({total / result.seconds:.3g} designs/s){kept}; best {len(rows)} by "
               + f"{objective}" + (f" under {cap:g} J per {per}" if math.isfinite(cap) else "") + ":")
    for r in rows:
        click.echo(f"  {drive_design_text(r)}  {drive_metrics_text(r)}")
    echo_drive_names(rows)
    if json_path:
        used_m = sorted({r["motor"] for r in rows})
        used_g = sorted({r["gearbox"] for r in rows})
        clean = lambda row: {k: jsonable(v) if isinstance(v, float) else v for k, v in row.items()}  # noqa: E731
        write_json(json_path, {
            "catalog": cat.source, "objective": objective, "max_energy_J": jsonable(cap),
            "motor_filter": spec.motor_filter, "gearbox_filter": spec.gearbox_filter, "drives": len(pairs),
            "designs": total, "seconds": result.seconds, "best": [clean(r) for r in rows],
            "catalog_rows": {"motors": {k: clean(cat.motor(k)) for k in used_m},
                             "gearboxes": {k: clean(cat.gearbox(k)) for k in used_g}},
        })


COMMANDS = (drives_cmd,)

"""``ankle-jax evaluate``: metrics and constraint ratios of one design over one stride."""

from __future__ import annotations

import csv

import click
import numpy as np

from ankle_jax import catalog as catalog_mod
from ankle_jax import model, quantities
from ankle_jax.cli._options import (DESIGN_FLAGS, GAIT_FLAGS, MODEL_FLAGS, check_design, design_options, flags,
                                    gait_options, jsonable, load_gait, model_options, write_json)
from ankle_jax.errors import InputError


@click.command("evaluate")
@design_options
@gait_options
@model_options
@click.option("--no-regen", is_flag=True, help="Battery energy counts only positive electrical power.")
@click.option("--json", "json_path", type=click.Path(), help="Write metrics as JSON here.")
@click.option("--timeseries", type=click.Path(), help="Write the stride's time series as CSV here.")
@flags(DESIGN_FLAGS | GAIT_FLAGS | MODEL_FLAGS)
def evaluate_cmd(topology, n, ks, kp, theta_eq, motor_name, gait_src, mass, stride_time, harmonics, samples, force_gait,
                 u_max, smoothing, parallel, switch_width, motors_files, no_regen, json_path, timeseries):
    """Metrics and constraint ratios of one design over one stride."""
    check_design(topology, n, ks, kp, theta_eq)
    options = model.ModelOptions(u_max=u_max, smoothing=smoothing, parallel=parallel, switch_width=switch_width)
    motor = catalog_mod.load_catalog(*motors_files)[motor_name]
    gait = load_gait(gait_src, mass, stride_time, harmonics, samples, force_gait)
    design = model.Design.make(n, k_s=ks, k_p=kp, theta_eq_deg=theta_eq)
    metrics = model.evaluate(design, motor, gait, options)
    values = {k: (bool(v) if k == "feasible" else float(v)) for k, v in metrics._asdict().items() if k != "valid"}
    energy_key = "E_elec_noregen_J" if no_regen else "E_elec_J"
    click.echo(f"{topology} n={n:g} k_s={ks:g} N·m/rad k_p={kp:g} N·m/rad θ_eq={theta_eq:g}° motor={motor_name} "
               f"gait={gait.source} ({gait.mass:g} kg, {gait.harmonics} harmonics)")
    for k, v in values.items():
        mark, unit = ("  <- battery energy" if k == energy_key else ""), quantities.get(k).unit
        click.echo(f"  {k:24s} {v!s:>12} {unit}{mark}" if isinstance(v, bool) else f"  {k:24s} {v:12.4g} {unit}{mark}")
    if json_path:
        write_json(json_path, {
            **{k: jsonable(v) for k, v in values.items()},
            "design": {"topology": topology, "n": n, "k_s": jsonable(ks), "k_p": kp, "theta_eq_deg": theta_eq},
            "motor": motor_name, "regeneration": not no_regen,
            "gait": {"source": gait.source, "sha256": gait.sha256, "mass_kg": gait.mass,
                     "harmonics": gait.harmonics, "samples": gait.samples, "stride_time_s": gait.stride_time},
        })
    if timeseries:
        _write_timeseries(timeseries, model.timeseries(design, motor, gait, options))


def _write_timeseries(path, series: dict):
    table = {k: np.asarray(v) for k, v in series.items()}
    try:
        with open(path, "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(table)
            w.writerows(np.stack(list(table.values()), axis=1).tolist())
    except OSError as e:
        raise InputError("--timeseries", f"cannot write {path}: {e.strerror}") from None


COMMANDS = (evaluate_cmd,)

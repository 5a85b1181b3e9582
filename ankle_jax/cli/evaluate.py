"""``ankle-jax evaluate`` (one design) and ``ankle-jax reproduce`` (the paper's Table II)."""

from __future__ import annotations

import csv
import math
import time

import click
import numpy as np

from ankle_jax import model, reproduce as repro
from ankle_jax.cli.common import (check_design, design_options, gait_options, jsonable, load_catalog, load_gait,
                                  make_options, model_options, write_json)
from ankle_jax.errors import InputError

UNITS = {
    "P_mech_peak_W": "W", "E_mech_abs_J": "J", "P_elec_peak_W": "W", "E_elec_J": "J", "E_elec_noregen_J": "J",
    "speed_ratio": "", "rms_torque_ratio": "", "peak_current_ratio": "", "voltage_ratio": "",
    "feasible": "", "reflected_inertia_kgm2": "kg·m²", "mean_motor_efficiency": "",
}


@click.command("evaluate")
@design_options
@gait_options
@model_options
@click.option("--no-regen", is_flag=True, help="Battery energy counts only positive electrical power.")
@click.option("--json", "json_path", type=click.Path(), help="Write metrics as JSON here.")
@click.option("--timeseries", type=click.Path(), help="Write the stride's time series as CSV here.")
def evaluate_cmd(topology, n, ks, kp, theta_eq, motor_name, gait_src, mass, stride_time, harmonics, samples,
                 u_max, smoothing, parallel, switch_width, motors_files, no_regen, json_path, timeseries):
    """Metrics and constraint ratios of one design over one stride."""
    check_design(topology, n, ks, kp, theta_eq)
    options = make_options(u_max, smoothing, parallel, switch_width)
    catalog = load_catalog(motors_files)
    motor = catalog[motor_name]
    gait = load_gait(gait_src, mass, stride_time, harmonics, samples)
    design = model.Design.make(n, k_s=ks, k_p=kp, theta_eq_deg=theta_eq)
    metrics = model.evaluate(design, motor, gait, options)
    values = {k: (bool(v) if k in ("feasible", "valid") else float(v)) for k, v in metrics._asdict().items()}
    values.pop("valid")
    energy_key = "E_elec_noregen_J" if no_regen else "E_elec_J"
    click.echo(f"{topology} n={n:g} k_s={ks:g} N·m/rad k_p={kp:g} N·m/rad θ_eq={theta_eq:g}° motor={motor_name} "
               f"gait={gait.source} ({gait.mass:g} kg, {gait.harmonics} harmonics)")
    for k, v in values.items():
        mark = "  <- battery energy" if k == energy_key else ""
        click.echo(f"  {k:24s} {v!s:>12} {UNITS[k]}{mark}" if isinstance(v, bool)
                   else f"  {k:24s} {v:12.4g} {UNITS[k]}{mark}")
    if json_path:
        write_json(json_path, {
            **{k: jsonable(v) for k, v in values.items()},
            "design": {"topology": topology, "n": n, "k_s": jsonable(ks), "k_p": kp, "theta_eq_deg": theta_eq},
            "motor": motor_name, "regeneration": not no_regen,
            "gait": {"source": gait.source, "sha256": gait.sha256, "mass_kg": gait.mass,
                     "harmonics": gait.harmonics, "samples": gait.samples, "stride_time_s": gait.stride_time},
        })
    if timeseries:
        write_timeseries(timeseries, design, motor, gait, options)


def write_timeseries(path, design, motor, gait, options):
    table = {k: np.asarray(v) for k, v in model.timeseries(design, motor, gait, options).items()}
    try:
        with open(path, "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(table)
            w.writerows(np.stack(list(table.values()), axis=1).tolist())
    except OSError as e:
        raise InputError(f"--timeseries: cannot write {path}: {e.strerror}") from None


def _fmt(v, feasible=True):
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "N/A"
    s = "inf" if math.isinf(v) else f"{v:.4g}" if abs(v) < 1e4 else f"{v:.0f}"
    return s if feasible else f"({s})"


@click.command("reproduce")
@gait_options
@model_options
@click.option("--no-regen", is_flag=True, help="Optimize battery energy without regeneration.")
@click.option("--json", "json_path", type=click.Path(), help="Write the table rows as JSON here.")
def reproduce_cmd(gait_src, mass, stride_time, harmonics, samples, u_max, smoothing, parallel, switch_width,
                  motors_files, no_regen, json_path):
    """Reproduce the paper's Table II (MEC and EEC optima of SEA, PEA, SEA+UPS, and rigid)."""
    options = make_options(u_max, smoothing, parallel, switch_width)
    catalog = load_catalog(motors_files)
    gait = load_gait(gait_src, mass, stride_time, harmonics, samples)
    t0 = time.perf_counter()
    _, rows = repro.reproduce(catalog, gait, options, regen=not no_regen)
    click.echo(f"Table II, gait={gait.source} ({gait.mass:g} kg, {gait.harmonics} harmonics, {gait.samples} samples); "
               f"values in brackets violate a motor constraint")
    click.echo(f"{'topology':8s} {'criterion':9s} {'motor':5s} {'quantity':15s} {'paper':>9s} {'ours':>9s} {'dev':>8s}")
    for r in rows:
        paper, ours = r["paper"], r["value"]
        if r["quantity"] == "theta_eq_deg" or paper == 0:
            dev = f"{ours - paper:+.1f}" + ("°" if r["quantity"] == "theta_eq_deg" else "") if math.isfinite(ours) else ""
        else:
            dev = f"{100 * (ours - paper) / paper:+.1f}%" if math.isfinite(ours) else ""
        click.echo(f"{r['topology']:8s} {r['criterion']:9s} {r['motor'] or '-':5s} {r['quantity']:15s} "
                   f"{_fmt(paper):>9s} {_fmt(ours, r['feasible'] is not False):>9s} {dev:>8s}")
    click.echo(f"({time.perf_counter() - t0:.1f} s)")
    if json_path:
        write_json(json_path, {"rows": [{**r, "paper": jsonable(r["paper"]), "value": jsonable(r["value"])}
                                        for r in rows],
                               "gait": {"source": gait.source, "sha256": gait.sha256, "harmonics": gait.harmonics,
                                        "samples": gait.samples, "mass_kg": gait.mass},
                               "regeneration": not no_regen})


COMMANDS = (evaluate_cmd, reproduce_cmd)

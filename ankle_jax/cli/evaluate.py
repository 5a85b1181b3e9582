"""``ankle-jax evaluate``: metrics and constraint ratios of one design over one stride."""

from __future__ import annotations

import csv

import math
from pathlib import Path

import click
import jax
import numpy as np

from ankle_jax.physics import catalog as catalog_mod
from ankle_jax.physics import gaitset as gaitset_mod
from ankle_jax.physics import mgdb, model
from ankle_jax.physics import trials as trials_mod
from ankle_jax import quantities
from ankle_jax.cli._options import (DESIGN_FLAGS, DRIVE_FLAGS, GAIT_FLAGS, MODEL_FLAGS, battery_option, check_design,
                                    design_options, drive_options, flags, gait_options, gait_set_option,
                                    given_set_defaults, jsonable, load_gait, load_gait_set, model_options, write_json)
from ankle_jax.workflows import set_json
from ankle_jax.errors import InputError


def _catalog_drive(catalog_src, motor_name, gearbox_key, stage_ratio, stage_efficiency, n):
    """(catalog, motor, gearing, n, description) of a catalog drive; one-line errors naming the flag."""
    if n is not None:
        raise InputError("--n", "a catalog drive's gear ratio is the gearbox ratio × --stage-ratio; leave --n out")
    if not (math.isfinite(stage_ratio) and stage_ratio > 0):
        raise InputError("--stage-ratio", f"must be a finite number > 0, got {stage_ratio}")
    if not (0 < stage_efficiency <= 1):
        raise InputError("--stage-efficiency", f"must be in (0, 1], got {stage_efficiency}")
    cat = mgdb.load(catalog_src)
    try:
        motor, gearing = cat.drive(motor_name, gearbox_key, stage_efficiency=stage_efficiency)
    except InputError as e:
        raise InputError({"motor": "--motor", "gearbox": "--gearbox"}.get(e.field, e.field), e.message) from None
    return cat, motor, gearing, float(gearing.gearbox_ratio) * stage_ratio


@click.command("evaluate")
@design_options
@gait_options
@model_options
@drive_options
@click.option("--no-regen", is_flag=True, help="Battery energy counts only positive electrical power.")
@click.option("--json", "json_path", type=click.Path(), help="Write metrics as JSON here.")
@click.option("--timeseries", type=click.Path(), help="Write the stride's time series as CSV here.")
@gait_set_option
@click.option("--strides-per-day", "strides_per_day", type=float, default=None,
              help="With --gait-set of a strides file: the strides of the day it stands for, shared equally among "
                   f"its strides [default: {gaitset_mod.STRIDES_PER_DAY:,.0f}, as a spec's [conditions] "
                   "strides_per_day].")
@battery_option
@click.option("--strides", "strides_path", type=click.Path(), default=None,
              help="Evaluate over every stride of a strides file ('ankle-jax gait import'): mean, SD, worst.")
@click.option("--feasible-at", default=None,
              help="With --strides: 'worst' (feasible in every stride, the default) or a percentile of each "
                   "constraint ratio over the strides, e.g. p95.")
@flags(DESIGN_FLAGS | GAIT_FLAGS | MODEL_FLAGS | DRIVE_FLAGS | {"strides": "--strides", "feasible_at": "--feasible-at",
                                                                "strides_per_day": "--strides-per-day"})
def evaluate_cmd(topology, n, ks, kp, theta_eq, motor_name, gait_src, mass, stride_time, harmonics, samples, force_gait,
                 u_max, smoothing, parallel, switch_width, motors_files, catalog_src, gearbox_key, stage_ratio,
                 stage_efficiency, driver_current, gearbox_efficiency, thermal_limit, ambient_C, max_winding_C,
                 no_regen, json_path, timeseries, gait_set=None, strides_per_day=None, battery_wh_per_kg=None,
                 strides_path=None, feasible_at=None):
    """Metrics and constraint ratios of one design over one stride (or every condition of a --gait-set,
    a gait-set TOML or a strides file; with it --mass, --harmonics and --samples are the set's defaults
    for the conditions that give none, as a sweep spec's [conditions] mass, harmonics and samples).

    With --catalog mgdb (or a folder of MGDB-format files) the design is a catalog drive:
    --motor and --gearbox are catalog keys, n = gearbox ratio × --stage-ratio, and the output adds
    the gearbox torque ratios, the winding temperature and the actuator mass.
    """
    if feasible_at is not None and strides_path is None:
        raise InputError("--feasible-at", "only with --strides")
    if strides_per_day is not None:
        if gait_set is None or not gaitset_mod.is_strides_file(gait_set):
            raise InputError("--strides-per-day", "only with --gait-set of a strides file (a gait set's conditions "
                                                  "give their own strides per day)")
        gaitset_mod.check_strides_per_day(strides_per_day, "--strides-per-day")
    drive = catalog_src is not None and mgdb.is_mgdb(catalog_src)
    if strides_path is not None:
        _refuse_with_strides(gait_set, timeseries)
    if gearbox_key is not None and not drive:
        raise InputError("--gearbox", "needs an MGDB catalog (--catalog mgdb or a folder)")
    gearing = None
    if drive:
        cat, motor, gearing, n = _catalog_drive(catalog_src, motor_name, gearbox_key, stage_ratio, stage_efficiency, n)
    check_design(topology, n, ks, kp, theta_eq)
    options = model.ModelOptions(u_max=u_max, smoothing=smoothing, parallel=parallel, switch_width=switch_width,
                                 driver_current=driver_current, gearbox_efficiency=gearbox_efficiency,
                                 thermal_limit=thermal_limit, ambient_C=ambient_C, max_winding_C=max_winding_C)
    if not drive:
        files = (*motors_files, *(() if catalog_src is None else (catalog_src,)))
        paper = catalog_mod.load_catalog(*files)
        motor = paper[motor_name]
        if {"mass_kg", "thermal_resistance_K_per_W"} & set(paper.entries[paper.names.index(motor_name)]):
            # the two numbers that make a paper motor a drive: evaluated as one (an ideal gearbox), so that
            # its mass and winding temperature are reported and --thermal-limit is honoured, as a sweep does
            motor, gearing = (jax.tree_util.tree_map(lambda x: x[0], t) for t in paper.drives([(motor_name, None)]))
    if strides_path is not None:
        return _evaluate_strides(topology, n, ks, kp, theta_eq, motor_name, motor, options, strides_path,
                                 feasible_at or "worst", harmonics, samples, force_gait, no_regen, json_path,
                                 gearing=gearing, gearbox_key=gearbox_key)
    if gait_set is not None:
        return _evaluate_set(topology, n, ks, kp, theta_eq, motor_name, motor, options, gait_set, force_gait,
                             no_regen, json_path, timeseries, battery_wh_per_kg,
                             gearing=gearing, gearbox_key=gearbox_key,
                             defaults=given_set_defaults(mass=mass, harmonics=harmonics, samples=samples),
                             strides_per_day=strides_per_day)
    gait = load_gait(gait_src, mass, stride_time, harmonics, samples, force_gait)
    design = model.Design.make(n, k_s=ks, k_p=kp, theta_eq_deg=theta_eq)
    if gearing is not None:
        metrics, extra = model.evaluate_drive(design, motor, gearing, gait, options)
    else:
        metrics, extra = model.evaluate(design, motor, gait, options), None
    values = {k: (bool(v) if k == "feasible" else float(v)) for k, v in metrics._asdict().items() if k != "valid"}
    if extra is not None:
        values |= {k: float(v) for k, v in extra._asdict().items()}
    energy_key = "E_elec_noregen_J" if no_regen else "E_elec_J"
    click.echo(f"{topology} n={n:g} k_s={ks:g} N·m/rad k_p={kp:g} N·m/rad θ_eq={theta_eq:g}° motor={motor_name} "
               f"gait={gait.source} ({gait.mass:g} kg, {gait.harmonics} harmonics)")
    for k, v in values.items():
        mark, unit = ("  <- battery energy" if k == energy_key else ""), quantities.get(k).unit
        click.echo(f"  {k:24s} {v!s:>12} {unit}{mark}" if isinstance(v, bool) else f"  {k:24s} {v:12.4g} {unit}{mark}")
    if drive:
        click.echo(f"  {'n':24s} {n:12.4g}   (gearbox {float(gearing.gearbox_ratio):g} × stage {stage_ratio:g})")
        click.echo(f"  drive: {cat.drive_name(motor_name, gearbox_key)}")
        click.echo(f"catalog {cat.summary()}", err=True)
    if json_path:
        payload = {
            **{k: jsonable(v) for k, v in values.items()},
            "design": {"topology": topology, "n": n, "k_s": jsonable(ks), "k_p": kp, "theta_eq_deg": theta_eq},
            "motor": motor_name, "regeneration": not no_regen,
            "gait": {"source": gait.source, "sha256": gait.sha256, "mass_kg": gait.mass,
                     "harmonics": gait.harmonics, "samples": gait.samples, "stride_time_s": gait.stride_time},
        }
        if drive:
            payload |= {"n": n, "gearbox": gearbox_key, "drive": {
                "catalog": cat.source, "motor": motor_name, "gearbox": gearbox_key,
                "name": cat.drive_name(motor_name, gearbox_key),
                "gearbox_ratio": float(gearing.gearbox_ratio), "stage_ratio": stage_ratio,
                "stage_efficiency": stage_efficiency, "efficiency": float(motor.eta_tr),
                "driver_current_A": jsonable(driver_current), "gearbox_efficiency": gearbox_efficiency,
                "thermal_limit": thermal_limit, "ambient_C": ambient_C, "max_winding_C": max_winding_C,
                "motor_row": {k: (jsonable(v) if isinstance(v, float) else v) for k, v in cat.motor(motor_name).items()},
                "gearbox_row": None if gearbox_key is None else
                {k: (jsonable(v) if isinstance(v, float) else v) for k, v in cat.gearbox(gearbox_key).items()},
            }}
        write_json(json_path, payload)
    if timeseries:
        _write_timeseries(timeseries, model.timeseries(design, motor, gait, options))


def _evaluate_set(topology, n, ks, kp, theta_eq, motor_name, motor, options, source, force, no_regen, json_path,
                  timeseries, battery_wh_per_kg, *, gearing=None, gearbox_key=None, defaults=None,
                  strides_per_day=None):
    if timeseries:
        raise InputError("--timeseries", "one stride's series: not with --gait-set (use --gait for one condition)")
    try:
        gaitset_mod.battery_mass_kg(0.0, battery_wh_per_kg)
    except InputError as e:
        raise InputError("--battery-wh-per-kg", e.message) from None
    gait_set = load_gait_set(source, force, defaults, strides_per_day)
    design = model.Design.make(n, k_s=ks, k_p=kp, theta_eq_deg=theta_eq)
    result = gaitset_mod.evaluate_set(design, motor, gait_set, options, gearing=gearing)
    drive = "" if gearbox_key is None else f" gearbox={gearbox_key}"  # a paper motor, or no gearbox: none
    click.echo(f"{topology} n={n:g} k_s={ks:g} N·m/rad k_p={kp:g} N·m/rad θ_eq={theta_eq:g}° motor={motor_name}{drive}")
    _echo_set(result, gait_set, regen=not no_regen, battery_wh_per_kg=battery_wh_per_kg)
    if json_path:
        write_json(json_path, {
            **set_json(result, gait_set, regen=not no_regen, battery_wh_per_kg=battery_wh_per_kg),
            "design": {"topology": topology, "n": n, "k_s": jsonable(ks), "k_p": kp, "theta_eq_deg": theta_eq},
            "motor": motor_name, "regeneration": not no_regen,
            **({} if gearing is None else {"gearbox": gearbox_key, "n": n}),
        })


def _refuse_with_strides(gait_set, timeseries):
    """--strides replaces the one stride: the flags that choose it (or that need one stride) are refused."""
    ctx = click.get_current_context()
    for param, flag in (("gait_src", "--gait"), ("mass", "--mass"), ("stride_time", "--stride-time")):
        if ctx.get_parameter_source(param) != click.core.ParameterSource.DEFAULT:
            raise InputError(flag, "not with --strides (the strides file holds the strides, their times and the mass)")
    if gait_set is not None:
        raise InputError("--gait-set", "not with --strides")
    if timeseries:
        raise InputError("--timeseries", "one stride's series: not with --strides")


def _evaluate_strides(topology, n, ks, kp, theta_eq, motor_name, motor, options, path, feasible_at, harmonics,
                      samples, force, no_regen, json_path, *, gearing=None, gearbox_key=None):
    strides, sha = trials_mod.load_strides(path)
    gaits = strides.gaits(harmonics=harmonics, samples=samples, name=Path(path).name, sha256=sha, force=force)
    design = model.Design.make(n, k_s=ks, k_p=kp, theta_eq_deg=theta_eq)
    result = trials_mod.evaluate_strides(design, motor, gaits, options, feasible_at=feasible_at, gearing=gearing)
    summary = result.summary()
    energy_key = "E_elec_noregen_J" if no_regen else "E_elec_J"
    drive = "" if gearbox_key is None else f" gearbox={gearbox_key}"  # a paper motor, or no gearbox: none
    click.echo(f"{topology} n={n:g} k_s={ks:g} N·m/rad k_p={kp:g} N·m/rad θ_eq={theta_eq:g}° motor={motor_name}{drive} "
               f"strides={Path(path).name} ({quantities.count(len(strides), 'stride')}, {strides.mass:g} kg, "
               f"{harmonics} harmonics)")
    click.echo(f"  {'':24s} {'mean':>12} {'SD':>12} {'worst':>12}")
    for k, v in summary.items():
        mark, unit = ("  <- battery energy" if k == energy_key else ""), quantities.get(k).unit
        click.echo(f"  {k:24s} {v['mean']:12.4g} {v['sd']:12.4g} {v['worst']:12.4g} {unit}{mark}")
    per = result.per_stride
    worst = int(np.nanargmax(per[energy_key]))
    click.echo(f"  {'feasible':24s} {result.feasible!s:>12}   (at {result.feasible_at}; feasible in "
               f"{int(np.sum(per['feasible']))} of {len(strides)} strides)")
    click.echo(f"  most energy: stride {worst} ({strides.trial[worst]}, {strides.duration_s[worst]:.4f} s)")
    if json_path:
        write_json(json_path, {
            "strides_file": {"name": Path(path).name, "sha256": sha, "strides": len(strides), "mass_kg": strides.mass,
                             "harmonics": harmonics, "samples": samples},
            "summary": {k: {s: jsonable(x) for s, x in v.items()} for k, v in summary.items()},
            "feasible": result.feasible, "feasible_at": result.feasible_at,
            "per_stride": {k: [bool(x) if k in ("feasible", "valid") else jsonable(x) for x in v]
                           for k, v in per.items()},
            "stride": [{"trial": t, "start_s": jsonable(a), "duration_s": float(d)}
                       for t, a, d in zip(strides.trial, strides.start_s, strides.duration_s)],
            "design": {"topology": topology, "n": n, "k_s": jsonable(ks), "k_p": kp, "theta_eq_deg": theta_eq},
            "motor": motor_name, "regeneration": not no_regen,
            **({} if gearing is None else {"gearbox": gearbox_key}),
        })


def _write_timeseries(path, series: dict):
    table = {k: np.asarray(v) for k, v in series.items()}
    try:
        with open(path, "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(table)
            w.writerows(np.stack(list(table.values()), axis=1).tolist())
    except OSError as e:
        raise InputError("--timeseries", f"cannot write {path}: {e.strerror}") from None


def _echo_set(result: gaitset_mod.SetMetrics, gait_set: gaitset_mod.GaitSet, *, regen: bool,
             battery_wh_per_kg: float) -> None:
    """The robustness table and the day's aggregates, for people."""
    click.echo(f"gait set {gait_set.source}: {quantities.count(len(gait_set), 'condition')}, "
               f"{sum(result.weights):g} strides/day")
    click.echo(result.format_table())
    e = result.E_elec_weighted_J if regen else result.E_elec_noregen_weighted_J
    click.echo(f"  E_elec per day {e:.5g} J = {e / gaitset_mod.J_PER_WH:.4g} Wh"
               f"{'' if regen else ' (no regeneration)'}; battery (cells, {battery_wh_per_kg:g} Wh/kg) "
               f"{1000 * result.battery_mass_kg(battery_wh_per_kg, regen=regen):.4g} g")
    click.echo(f"  feasible in every condition: {'yes' if result.feasible else 'no'}; binding: "
               f"{result.binding_condition} ({result.binding_constraint} "
               f"{result.conditions[result.binding_condition][result.binding_constraint]:.3f})")


COMMANDS = (evaluate_cmd,)

"""``best``, ``pareto`` and ``refine`` on a drive file (``ankle-jax drives SPEC -o FILE.h5``)."""

from __future__ import annotations

import math

import click

from ankle_jax import workflows
from ankle_jax.store import dataset as store
from ankle_jax._json import jsonable
from ankle_jax.cli._options import phase, progress_bar, write_json


def design_text(r) -> str:
    """A drive design in one line: drive, stage ratio, n and springs (a paper motor: n alone)."""
    ks = "rigid" if math.isinf(r["k_s"]) else f"{r['k_s']:.4g}"
    ratio = f"n {r['n']:.4g}" if r.get("gearbox") == "" else f"stage {r['stage_ratio']:.4g} (n {r['n']:.4g})"
    return (f"{r['drive']}  {ratio}  k_s {ks} k_p {r['k_p']:.4g} "
            f"θ_eq {r['theta_eq_deg']:+.3g}°")


def metrics_text(r) -> str:
    """A drive design's float64 energy, masses and winding temperature (the day's over a gait set), and
    its flags: infeasible, the winding over its limit, at a limit, at an edge of the swept axes."""
    bad = "" if r["feasible"] == 1.0 else "  INFEASIBLE in float64"
    if r.get("winding_temperature_ratio", 0.0) > 1.0:  # NaN (no thermal data) compares False
        bad += "  WINDING OVER ITS LIMIT" + (" (thermal_limit off: not a constraint)" if r["feasible"] == 1.0 else "")
    if r.get("at_limit"):
        bad += f"  limit: {', '.join(r['at_limit'])}"
    if r.get("at_edge"):
        bad += f"  edge: {', '.join(r['at_edge'])}"
    if "conditions" in r:  # over a gait set: the day's energy, masses and the binding condition
        return (f"E {r['E_elec_weighted_J'] / 3600:.4g} Wh/day  actuator {r['actuator_mass_kg']:.4g} kg  "
                f"system {r['system_mass_kg']:.4g} kg  winding {r['winding_temperature_C']:.4g} °C  "
                f"binding {r['binding_condition']} ({r['binding_constraint']})" + bad)
    return (f"E {r['E_elec_J']:.4g} J  mass {r['actuator_mass_kg']:.4g} kg  "
            f"winding {r['winding_temperature_C']:.4g} °C" + bad)


def best_drives(paths, by, max_energy, top, json_path, condition=None) -> None:
    out = []
    for p in paths:
        if condition is None:
            with phase(f"best: {p} re-evaluated in float64"):
                res = workflows.drive_best(p, by=by, max_energy=max_energy, top=top)
        else:  # a sweep over the condition alone: a progress bar, as a sweep has, once the inputs are accepted
            bar: dict = {}

            def progress(done, total):
                if not bar:
                    bar["ctx"], bar["cb"] = progress_bar(f"best: {p}'s drives over {condition} alone", total, False,
                                                         unit="designs")
                    bar["ctx"].__enter__()
                bar["cb"](done, total)

            try:
                res = workflows.drive_best(p, by=by, max_energy=max_energy, top=top, condition=condition,
                                           progress=progress)
            finally:
                if bar:
                    bar["ctx"].__exit__(None, None, None)
        out.append(res)
        day = res.answers.get("least_system_mass", 0) != 0  # a file over a gait set
        cap = f" under {max_energy:g} J per {'day' if day else 'stride'}" if max_energy is not None else ""
        click.echo(f"{p}: {res.drives} drives × {res.stage_ratios} stage ratios, {res.feasible_cells} feasible "
                   f"stored optima (of the sweep's {res.objective} pass); best {len(res.rows)} drives by {by}{cap} "
                   f"(float64 re-evaluated):")
        for i, r in enumerate(res.rows, 1):
            click.echo(f"  {i:<2d} {design_text(r)}  {metrics_text(r)}")
        names = {"lowest_energy": "lowest-energy drive", "lightest": "lightest feasible drive",
                 "lightest_under": f"lightest feasible drive{cap}",
                 "least_system_mass": "least system mass (actuator + the day's battery)"}
        for k, r in res.answers.items():
            if r is not None:
                click.echo(f"  {names[k]}: {design_text(r)}  {metrics_text(r)}")
        if res.condition is not None:
            _echo_alone(res.condition)
        if res.closest:
            click.echo(f"  none feasible; the least overloaded (largest limit ratio, of {res.closest_note}):")
            for i, r in enumerate(res.closest, 1):
                where = f" in {r['binding_condition']}" if "conditions" in r else ""
                click.echo(f"  {i:<2d} {design_text(r)}  {r['binding_constraint']} {r['worst_ratio']:.3g}x{where}  "
                           f"{metrics_text(r)}")
    if json_path:
        write_json(json_path, {"drive_files": jsonable([r.as_dict() for r in out])})


def _echo_alone(c) -> None:
    """The drive best for one condition alone, over the day."""
    name, r = c["condition"], c["best"]
    if r is None:
        click.echo(f"  best for {name} alone: no drive of the file is feasible in {name} ({c['drives']} swept again)")
        return
    click.echo(f"  best for {name} alone ({c['drives']} drives swept again over {name}, {c['seconds']:.0f} s): "
               f"{design_text(r)}  E {r['alone']['E_elec_J']:.4g} J per {name} stride; over the day: {metrics_text(r)}")
    if "costs_on_day_J" in c:
        d = c["costs_on_day_J"]
        click.echo(f"  designing for {name} alone costs {d / 3600:+.3g} Wh/day on the day")
    else:
        click.echo(f"  the best drive for {name} alone is NOT feasible on the day "
                   f"(binding {r['binding_condition']}, {r['binding_constraint']})")


def pareto_drives(path, objectives, limit, json_path) -> None:
    f = workflows.drive_pareto(path, objectives)
    names = f["objectives"]
    click.echo(f"{path}: {len(f['designs'])} Pareto-optimal of {f['feasible_cells']} feasible stored optima "
               f"(per drive and stage ratio, of the sweep's {f['pass_objective']} pass; not every spring design); "
               + ", ".join(f"{s} {o}" for o, s in zip(names, f["senses"])))
    for r in f["designs"][:limit]:
        click.echo(f"  {design_text(r)}  " + "  ".join(f"{n}={r[n]:.6g}" for n in names))
    if len(f["designs"]) > limit:
        click.echo(f"  ... {len(f['designs']) - limit} more (see --json)")
    if json_path:
        write_json(json_path, jsonable(f))


def refine_drives(path, top, objective, max_energy, json_path, bounds=None, options=None) -> None:
    day = "weights" in store.meta(path)
    how = "the optimizer, then an exact pattern search" if day else "exact pattern search"
    with phase(f"refine: {path}, {how} of the {top} best drives"):
        rows = workflows.refine_drives(path, top=top, objective=objective, max_energy=max_energy, bounds=bounds,
                                       options=options)
    if day:
        click.echo(f"{path}: {len(rows)} drives refined for the day's energy (each drive fixed; stage ratio and "
                   f"springs within the file's axes; rechecked in float64 in every condition):")
    else:
        click.echo(f"{path}: {len(rows)} drives polished by {objective} (float64 evaluate_drive, every step feasible):")
    for r in rows:
        if not day:
            tail = (f"(stored start {r['start_value']:.5g}, improvement {100 * r['improvement']:.2f} %, "
                    f"{r['evaluations']} evaluations)")
        elif r["feasible"]:
            tail = (f"(stored {r['start_value'] / 3600:.5g} Wh/day, improvement {100 * r['improvement']:.2f} %, "
                    f"from {r['source']}, {r['evaluations']} evaluations)")
        else:
            tail = "(not claimed: infeasible in the float64 recheck; the stored design stands)"
        click.echo(f"  {design_text(r['refined'])}  {metrics_text(r['refined'])}  {tail}")
    if json_path:
        write_json(json_path, {"cube": str(path), "objective": rows[0]["objective"] if rows else objective,
                               "refined": jsonable(rows)})

"""``ankle-jax best``: which design to build, per cube and motor (float64 re-scored)."""

from __future__ import annotations

import contextlib
import math

import click
import numpy as np

from ankle_jax import _json
from ankle_jax import quantities, workflows
from ankle_jax.physics import gaitset as gaitset_mod
from ankle_jax.cli._options import (drive_design_text, drive_metrics_text, echo_drive_names, flags, jsonable, phase,
                                    progress_bar, set_design_text, write_json)
from ankle_jax.errors import InputError


#: Columns of a best-design table: (quantity name, width, format); headers are quantities.label(name).
_COLUMNS = (("n", 8, ".4g"), ("k_s", 15, ".4g"), ("k_p", 15, ".4g"), ("theta_eq_deg", 16, "+.3g"),
            (None, 14, ".4g"),  # the cube's objective
            ("E_mech_abs_J", 16, ".4g"), ("P_elec_peak_W", 17, ".4g"), ("rms_torque_ratio", 16, ".3f"),
            ("peak_current_ratio", 18, ".3f"), ("voltage_ratio", 13, ".3f"), ("speed_ratio", 11, ".3f"),
            ("actuator_mass_kg", 18, ".4g"))


def _cols(objective):
    """The columns, the cube's objective in the first slot; a cube minimizing a peak also shows its energy."""
    out = []
    for name, w, f in _COLUMNS:
        if name is None:
            out.append((objective, max(w, len(quantities.label(objective))), f))
            if not objective.startswith("E_elec"):
                out.append(("E_elec_J", w, f))
        elif name != objective:
            out.append((name, w, f))
    return out


def _header(objective):
    return "    #  " + " ".join(f"{quantities.label(n):>{w}s}" for n, w, _ in _cols(objective)) + "  flags"


def _fmt_row(r, objective):
    cells = []
    for name, w, f in _cols(objective):
        v = r[name]
        cells.append(f"{'rigid' if name == 'k_s' and math.isinf(v) else format(v, f):>{w}s}")
    flags = workflows.limit_edge_words(r)
    return " ".join(cells) + ("  " + "; ".join(flags) if flags else "")


def _fmt_refined(r):
    ks = r.get("k_s")
    ks = "rigid" if ks is not None and math.isinf(ks) else f"{ks:.4g}" if ks is not None else "-"
    nan = float("nan")
    return (f"{r.get('motor')}: n={r.get('n', nan):.4g} k_s={ks} k_p={r.get('k_p', nan):.4g} "
            f"θ_eq={r.get('theta_eq_deg', nan):+.3g} objective={r.get('objective', nan):.4g} "
            f"(grid start {r.get('start_objective', nan):.4g}, improvement {100 * r.get('improvement', nan):.2f} %)")


def _clean(x):
    if isinstance(x, dict):
        return {k: _clean(v) for k, v in x.items()}
    if isinstance(x, list):
        return [_clean(v) for v in x]
    if isinstance(x, (float, np.floating)):
        return jsonable(x)
    return x.item() if isinstance(x, np.generic) else x


@click.command("best")
@click.argument("cubes", nargs=-1, required=True, type=click.Path())
@click.option("--top", type=int, default=None,
              help="At most this many distinct designs per motor (for the day on a gait-set cube), or drives of a "
                   "drive file  [default: 5].")
@click.option("--json", "json_path", type=click.Path(), help="Write the designs as JSON here.")
@click.option("--condition", default=None,
              help="Gait-set cubes: the condition to compare the day's best with (default the heaviest-weighted). "
                   "Drive files over a day: the best drive for this condition alone (the file's drives swept again "
                   "over it; read from a file of every design) and what it costs on the day.")
@click.option("--by", default=None,
              help=f"Rank the designs (on a drive file the drives) by {' or '.join(workflows.DRIVE_BY)} (the energy "
                   "the file counts, per stride or for the day; the actuator mass, for the day over a gait set), "
                   "over a gait set also system_mass_kg (actuator + the day's battery), <metric>_worst (the worst "
                   "condition's, e.g. P_elec_peak_W_worst) or <metric>@<condition> (one condition's)  [default: "
                   "E_elec_J; a gait-set cube: what its sweep minimized].")
@click.option("--max-energy", type=float, default=None,
              help="Only designs with E_elec ≤ this, J per stride, or J per day over a gait set; also answers the "
                   "lightest feasible design under it ('the lightest drive under X J').")
@flags({"top": "--top", "by": "--by", "max_energy": "--max-energy", "condition": "--condition"})
def best_cmd(cubes, top, json_path, condition=None, by=None, max_energy=None):
    """Top distinct feasible designs per topology and motor, re-scored in float64, with a recommendation.

    Designs within one grid step on every axis of a better one are not listed (the same design);
    'limit' flags a constraint ratio >= 0.995, 'edge' a design on the first or last value of an axis.
    Every kind of file: plain cubes, gait-set cubes, drive files (``workflows.best``).
    """
    kinds = {workflows.kind_of(p) for p in cubes}
    if len(kinds) > 1:
        raise InputError("cubes", "plain cubes, gait-set cubes and drive files cannot be mixed in one call "
                                  f"({', '.join(str(p) for p in cubes)})")
    kind = kinds.pop()
    given = {"top": top, "condition": condition, "by": by, "max_energy": max_energy}
    if kind == "drive":
        return _best_drives(cubes, given, json_path)
    if kind == "set":
        return _best_sets(cubes, given, json_path)
    results, capped = [], []  # capped: (path, why) of cubes with nothing under --max-energy
    for i, p in enumerate(cubes, 1):
        with _unless_capped(p, len(cubes), capped):
            with phase(f"best: [{i}/{len(cubes)}] {p} re-scored in float64"):
                results.append(workflows.best(p, **given))
    _say_capped(results, capped)
    for res in results:
        obj = res.objective
        click.echo(f"{res.path}: {res.topology}, {res.cells} cells{'' if res.complete else ' (INCOMPLETE)'}, "
                   f"objective {obj} (float64 re-scored)"
                   + (f", reduced over {', '.join(res.reduced_over)}" if res.reduced_over else "")
                   + (f"; ranked by {res.by}" if res.by != "E_elec_J" else "")
                   + (f", {res.energy} ≤ {res.max_energy_J:g} J per stride" if res.max_energy_J is not None else ""))
        top = 5 if top is None else top
        for name, rows in res.motors.items():
            flag = "  <- smallest motor with a feasible design" if name == res.smallest_feasible_motor else ""
            click.echo(f"  {name}:{flag}" if rows else f"  {name}: {res.none_found()}")
            if rows:
                click.echo(_header(obj))
            for i, r in enumerate(rows, 1):
                click.echo(f"    {i:<2d} {_fmt_row(r, obj)}")
            if rows and len(rows) < top:
                click.echo(f"    ({len(rows)} distinct of the {res.examined.get(name, 0)} best feasible cells: "
                           f"the others are grid neighbours of a better one)")
        if res.closest:
            click.echo("  none feasible; the least overloaded (largest constraint ratio over its limit):")
            for i, r in enumerate(res.closest, 1):
                click.echo(f"    {i:<2d} {r['motor']}  {_fmt_row(r, obj)}  {r['binding_constraint']} "
                           f"{r['worst_ratio']:.3g}x")
        if res.mass_note and any(res.motors.values()):  # the rows' actuator_mass_kg column
            click.echo(f"  actuator mass: {res.mass_note}")
        if res.refined:
            click.echo(f"  refined ({(res.refined_attrs or {}).get('objective', obj)}):")
            for r in res.refined:
                click.echo(f"    {_fmt_refined(r)}")
    click.echo("")
    click.echo("Recommendation: " + workflows.recommend(results))
    if json_path:
        write_json(json_path, {"cubes": _clean([r.as_dict() for r in results]),
                               "recommendation": workflows.recommend(results), **_capped_json(capped)})


@contextlib.contextmanager
def _unless_capped(path, count: int, capped: list):
    """Over several files, one with nothing under ``--max-energy`` is kept in ``capped`` (path, error) and
    the others answer; a single file's, or any other error, is the call's one line (a bad cap, refused by
    every file, is the first file's line)."""
    try:
        yield
    except InputError as e:
        if e.field != "max_energy" or count == 1:
            raise
        capped.append((path, e))


def _say_capped(results: list, capped: list) -> None:
    """A line per file with nothing under the cap; none of the files meeting it is the first one's error."""
    if not results:
        raise capped[0][1]
    for p, e in capped:
        click.echo(f"{p}: {e.message}" if str(p) not in e.message else e.message[0].upper() + e.message[1:])


def _capped_json(capped: list) -> dict:
    return {"none_under_cap": [{"path": str(p), "why": e.message} for p, e in capped]} if capped else {}


def _best_sets(cubes, given, json_path):
    """Gait-set cubes: the best design for the day next to the best for one condition only."""
    out, capped = [], []
    for p in cubes:
        with _unless_capped(p, len(cubes), capped):
            with phase(f"best: {p} rechecked in float64 in every condition"):
                out.append(_best_set(p, given))
    _say_capped(out, capped)
    if json_path:
        write_json(json_path, {"set_cubes": _clean(out), **_capped_json(capped)})


def _best_set(path, given, *, battery_wh_per_kg=gaitset_mod.DEFAULT_SPECIFIC_ENERGY_WH_PER_KG) -> dict:
    """Best for the day next to the best for one condition only (float64 rechecked in every condition)."""
    a = workflows.best(path, **given)
    b, gs = a.best, a.gait_set
    click.echo(f"{path}: {a.topology}, gait set {gs.source} ({len(gs)} conditions, "
               f"{sum(gs.weights):g} strides/day), objective {a.objective} (float64 rechecked)")
    out = a.as_dict(battery_wh_per_kg)
    labels = b.labels
    for key, row in a.rows():
        if row is None:
            click.echo(f"  {labels[key]}: no design in the cube is feasible "
                       f"{'in every condition' if key == 'day' else 'in ' + b.condition}")
            continue
        res = a.results[key]
        e = a.day_J(res)
        mass = (f"actuator {row['actuator_mass_day_kg']:.4g} kg, system {row['system_mass_kg']:.4g} kg; "
                if "actuator_mass_day_kg" in row else "")
        value = f"{workflows.set_by_value(b.objective, row[b.objective])}, " if key == "least" else ""
        battery = 1000 * res.battery_mass_kg(battery_wh_per_kg, regen=a.regen)
        click.echo(f"  {labels[key]}: {set_design_text(row)}  ->  {value}{e:.5g} J/day = "
                   f"{e / gaitset_mod.J_PER_WH:.4g} Wh/day, battery {battery:.4g} g; {mass}"
                   f"feasible in every condition: {'yes' if res.feasible else 'NO'} (binding {res.binding_condition})")
        click.echo(res.format_table(regen=a.regen))
    top = 5 if given["top"] is None else given["top"]
    day = a.day_energy
    by, cap = a.by, given["max_energy"]
    if b.day is None:
        click.echo(f"  the {top} least overloaded distinct designs per motor (float64; none is feasible in every "
                   "condition):")
    else:
        what = workflows.set_by_words(by) + ("" if by == "E_elec_J" else f" ({by})")
        click.echo(f"  the {top} best distinct designs for the day per motor by {what}"
                   + ("" if cap is None else f" under {cap:g} J per day ({cap / gaitset_mod.J_PER_WH:.4g} Wh)")
                   + " (float64, feasible in every condition):")
    for motor, rows in a.designs.items():
        if not rows:
            click.echo(f"    {motor}: no design feasible in every condition")
        for i, r in enumerate(rows, 1):
            marks = workflows.limit_edge_words(r)
            over = f"  largest ratio {r['worst_ratio']:.3g}x" if "worst_ratio" in r else ""
            over += f"  {workflows.set_by_value(by, r[by])}" if workflows.of_conditions(by) else ""
            click.echo(f"    {i:<2d} {set_design_text(r)}  {r[day]:.5g} J/day = {r[day] / gaitset_mod.J_PER_WH:.4g} "
                       f"Wh/day, actuator {r['actuator_mass_day_kg']:.4g} kg, system {r['system_mass_kg']:.4g} kg"
                       f"{over}  binding {r['binding_condition']} ({r['binding_constraint']})"
                       + ("  " + "; ".join(marks) if marks else ""))
    if a.mass_note:
        click.echo(f"  actuator mass: {a.mass_note}")
    _echo_refined(a.refined, lambda r: f"{set_design_text(r)}  {r['objective']:.6g} J/day")
    if b.only is not None and out["only"]["feasible"] and b.day is not None:
        d = a.day_J(a.results["only"]) - a.day_J(a.results["day"])
        click.echo(f"  designing for {b.condition} only costs {d:+.4g} J/day ({d / gaitset_mod.J_PER_WH:+.3g} Wh) "
                   "on the day")
    elif b.only is not None and not out["only"]["feasible"]:
        click.echo(f"  the best design for {b.condition} only is NOT feasible on the day "
                   f"(binding {out['only']['binding_condition']}, {out['only']['binding_constraint']})")
    click.echo(f"  Recommendation: {a.recommendation}")
    return out


def _best_drives(paths, given, json_path) -> None:
    max_energy, condition = given["max_energy"], given["condition"]
    out, capped = [], []
    for p in paths:
        res = None
        if condition is None:
            with _unless_capped(p, len(paths), capped):
                with phase(f"best: {p} re-evaluated in float64"):
                    res = workflows.best(p, **given)
        else:  # a sweep over the condition alone: a progress bar, as a sweep has, once the inputs are accepted
            bar: dict = {}

            def progress(done, total):
                if not bar:
                    bar["ctx"], bar["cb"] = progress_bar(f"best: {p}'s drives over {condition} alone", total, False,
                                                         unit="designs")
                    bar["ctx"].__enter__()
                bar["cb"](done, total)

            try:
                with _unless_capped(p, len(paths), capped):
                    res = workflows.best(p, **given, progress=progress)
            finally:
                if bar:
                    bar["ctx"].__exit__(None, None, None)
        if res is None:  # nothing under the cap: said after the others
            continue
        out.append(res)
        day = res.answers.get("least_system_mass", 0) != 0  # a file over a gait set
        cap = "" if max_energy is None else (f" under {max_energy:g} J per day ({max_energy / 3600:.4g} Wh)" if day
                                             else f" under {max_energy:g} J per stride")
        stored = ("stored designs (every design swept)" if res.kept == "all" else
                  f"stored optima ({res.stored} by {res.objective})")
        click.echo(f"{p}: {res.drives} {res.axes[0]} × {res.stage_ratios} {res.axes[1]}, {res.feasible_cells} feasible "
                   f"{stored}; best {len(res.rows)} {res.axes[0]} by {res.by}{cap} (float64 re-evaluated):")
        ranked = workflows.of_conditions(res.by)  # the worst or one condition's value, before the day's
        for i, r in enumerate(res.rows, 1):
            click.echo(f"  {i:<2d} {drive_design_text(r)}  "
                       + (f"{quantities.shown(res.by, r[res.by])}  " if ranked else "") + drive_metrics_text(r))
        for k, r in res.answers.items():
            if r is not None:
                click.echo(f"  {_ANSWER_NAMES[k]}{cap if k == 'lightest_under' else ''}: {drive_design_text(r)}  "
                           f"{drive_metrics_text(r)}")
        if res.condition is not None:
            _echo_alone(res.condition, res.answers, cap)
        _echo_refined(res.refined, lambda r: f"{drive_design_text(r)}  objective {r['objective']:.6g}")
        if res.closest:
            click.echo(f"  none feasible; the least overloaded (largest limit ratio, of {res.closest_note}):")
            for i, r in enumerate(res.closest, 1):
                where = f" in {r['binding_condition']}" if "conditions" in r else ""
                click.echo(f"  {i:<2d} {drive_design_text(r)}  {r['binding_constraint']} {r['worst_ratio']:.3g}x"
                           f"{where}  {drive_metrics_text(r)}")
        echo_drive_names((*res.rows, *(a for a in res.answers.values() if a), *res.closest))
        click.echo(f"  Recommendation: {res.recommendation}")
    _say_capped(out, capped)
    if json_path:
        write_json(json_path, {"drive_files": _json.jsonable([r.as_dict() for r in out]), **_capped_json(capped)})


#: How ``best`` names a drive file's answers (``lightest_under`` followed by its cap).
_ANSWER_NAMES = {"lowest_energy": "lowest-energy drive", "lightest": "lightest feasible drive",
                 "lightest_under": "lightest feasible drive", "least_system_mass": "least system mass (actuator + "
                                                                                  "the day's battery)"}


def _echo_refined(rows, text) -> None:
    """The file's refined designs (``refine``'s 'refined' group), one line each, with the start's value."""
    if rows:
        click.echo("  refined (ankle-jax refine):")
    for r in rows:
        click.echo(f"    {text(r)} (stored start {r['start_objective']:.6g}, improvement "
                   f"{100 * r['improvement']:.2f} %)")


def _echo_alone(c, answers: dict, cap: str) -> None:
    """The drive best for one condition of a day's file alone, and what it costs on the day."""
    name, r = c["condition"], c["best"]
    if r is None:
        click.echo(f"  best for {name} alone: no drive of the file is feasible in {name} ({c['drives']} swept again)")
        return
    how = (f"read from the file's every design in {name}" if c.get("stored") else
           f"{c['drives']} drives swept again over {name}, {c['seconds']:.0f} s")
    click.echo(f"  best for {name} alone ({how}): "
               f"{drive_design_text(r)}  E {r['alone']['E_elec_J']:.4g} J per {name} stride; over the day: "
               f"{drive_metrics_text(r)}")
    if "costs_on_day_J" in c:
        click.echo(f"  designing for {name} alone costs {c['costs_on_day_J'] / 3600:+.3g} Wh/day on the day")
    else:
        click.echo(f"  the best drive for {name} alone is NOT feasible on the day "
                   f"(binding {r['binding_condition']}, {r['binding_constraint']})")
    said: dict = {}  # one line per design, naming every answer it is
    for key, d in c.get("against", {}).items():
        names, _ = said.setdefault(workflows.drive_design(answers[key]), ([], d))
        names.append(_ANSWER_NAMES[key] + (cap if key == "lightest_under" else ""))
    if said:
        click.echo(f"  the day's answers against the best for {name} alone, over the day:")
    for names, d in said.values():
        click.echo(f"    {', '.join(names)}: {d['Wh_per_day']:+.3g} Wh/day, actuator {d['actuator_mass_kg']:+.3g} kg, "
                   f"system {d['system_mass_kg']:+.3g} kg")


COMMANDS = (best_cmd,)

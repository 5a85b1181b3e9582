"""``ankle-jax refine``: polish the best cells of a cube with gradients (``workflows.refine_cube``)."""

from __future__ import annotations

import math
import os
from pathlib import Path

import click
import numpy as np

from ankle_jax.engine import refinement as rf
from ankle_jax import _json
from ankle_jax import quantities
from ankle_jax.store import dataset as store
from ankle_jax import workflows
from ankle_jax.physics import gaitset as gaitset_mod
from ankle_jax.cli._options import (drive_design_text, drive_metrics_text, echo_drive_names, flags, jsonable, phase,
                                    set_design_text, write_json)
from ankle_jax.errors import InputError

FLAGS = {"top": "--top", "slack": "--slack", "gear_ratios": "--gear-ratios", "bounds": "--bounds",
         "objective": "--objective", "weights": "--weights", "refine options": "--rounds/--steps",
         "integer_n": "--integer-n", "nearly_feasible": "--nearly-feasible", "iterations": "--iterations",
         "search": "--iterations", "max_energy": "--max-energy", "energy_cap": "--max-energy"}


def _ratios(text: str) -> np.ndarray:
    try:
        vals = np.asarray([float(x) for x in text.split(",") if x.strip()])
    except ValueError:
        raise InputError("--gear-ratios", f"comma-separated numbers, got {text!r}") from None
    if vals.size == 0 or not np.all(np.isfinite(vals) & (vals > 0)):
        raise InputError("--gear-ratios", f"need finite ratios > 0, got {text!r}")
    return vals


def _fmt(v):
    return "inf" if math.isinf(v) else f"{v:.4g}"


@click.command("refine")
@click.argument("cube_path", metavar="CUBE", type=click.Path())
@click.option("--top", "top", type=int, default=8, show_default=True,
              help="Starting cells per motor, or drives of a drive file.")
@click.option("--objective", default=None, help="Metric to minimize (default: the cube's battery energy).")
@click.option("--weights", default=None, help='Weighted sum to minimize, e.g. "E_elec_J=1,P_elec_peak_W=0.01".')
@click.option("--nearly-feasible", is_flag=True, help="Also start from the best slightly infeasible cells.")
@click.option("--slack", type=float, default=0.05, show_default=True,
              help="Nearly feasible: largest constraint ratio at most 1 + slack.")
@click.option("--integer-n", is_flag=True, help="Restrict the gear ratio to integers.")
@click.option("--gear-ratios", default=None, help="Restrict the gear ratio to these values, e.g. 100,150,231.")
@click.option("--bounds", "bounds_spec", default=None,
              help='Parameter box beyond the grid span, e.g. "n=50:800,k_s=100:inf" (k_s, k_p in N·m/rad, θ in °).')
@click.option("--rounds", type=int, default=rf.RefineOptions.rounds, show_default=True,
              help="Augmented-Lagrangian rounds.")
@click.option("--steps", type=int, default=rf.RefineOptions.steps, show_default=True, help="Adam steps per round.")
@click.option("--max-energy", "max_energy", type=float, default=None,
              help="A cap on E_elec, a constraint of the refinement: J per stride (J per day on a drive file over a "
                   "day; default a drive file's own pass cap). Not on a gait-set cube, refined for its energy.")
@click.option("--iterations", type=int, default=None,
              help="Steps of the exact pattern search after the optimizer (default 0 on a plain cube, 60 on a "
                   "gait-set cube, 80 on a drive file).")
@click.option("--no-store", is_flag=True, help="Only print (and --json): leave the cube unchanged.")
@click.option("--json", "json_path", type=click.Path(), help="Write every start and its refined design as JSON here.")
@flags(FLAGS)
def refine_cmd(cube_path, top, objective, weights, nearly_feasible, slack, integer_n, gear_ratios, bounds_spec,
               rounds, steps, max_energy, iterations, no_store, json_path):
    """Refine the best designs of CUBE (any kind of file); the feasible results go into its 'refined' group
    (unless --no-store), which ``best`` lists.

    On a plain cube: each motor's best cells, the optimizer (--rounds, --steps) with the exact
    float64 choice, then with --iterations N the exact pattern search.

    On a gait-set cube (``sweep --gait-set``): from the best cells feasible in every condition, the
    optimizer (--rounds, --steps) on the day's energy with every condition's constraints, then the
    exact float64 pattern search, every condition rechecked.
    On a drive file (``drives SPEC -o``): the best --top drives, each drive fixed, its stage ratio
    and springs moving within the file's axes (or --bounds' spring ranges): the optimizer
    (--rounds, --steps) with the drive's own limits, then the exact float64 pattern search. Over
    one gait by --objective (E_elec_J or actuator_mass_kg); over a gait set the day's energy,
    every condition's limits rechecked."""
    for flag, v in (("--top", top), ("--rounds", rounds), ("--steps", steps)):
        if v is not None and v < 1:
            raise InputError(flag, f"must be >= 1, got {v}")
    if iterations is not None and iterations < 0:
        raise InputError("--iterations", f"must be >= 0, got {iterations}")
    if json_path is not None:
        _check_json_path(Path(json_path))
    kind = workflows.kind_of(cube_path)
    if kind in ("drive", "set"):
        given = _given(click.get_current_context())
        if weights is not None:  # a weighted sum is the plain cube's objective
            what = "a drive file" if kind == "drive" else "a gait-set cube"
            raise InputError("--weights", f"does not apply to {what} ({cube_path}): one objective is refined")
        opts = rf.RefineOptions(rounds=rounds, steps=steps) if {"--rounds", "--steps"} & given else None
        kw = dict(top=top, objective=objective, nearly_feasible=nearly_feasible,
                  slack=slack if "--slack" in given else None, integer_n=integer_n,
                  gear_ratios=None if gear_ratios is None else _ratios(gear_ratios), bounds=bounds_spec, options=opts,
                  iterations=iterations, max_energy=max_energy, store=not no_store)
        return (_refine_drives if kind == "drive" else _refine_set)(cube_path, kw, json_path)
    if objective is not None and weights is not None:
        raise InputError("--weights", "give either --objective or --weights, not both")
    if weights is not None and "=" not in weights:
        raise InputError("--weights", f"expected METRIC=WEIGHT pairs, got {weights!r}")
    if integer_n and gear_ratios is not None:
        raise InputError("--gear-ratios", "give either --integer-n or --gear-ratios, not both")
    not_stored = None
    try:
        search = f", then {iterations} steps of the exact pattern search" if iterations else ""
        with phase(f"refine: {cube_path}, {rounds} rounds x {steps} steps{search}"):
            out = workflows.refine(cube_path, top=top, objective=weights if weights is not None else objective,
                                   nearly_feasible=nearly_feasible, slack=slack, integer_n=integer_n,
                                   gear_ratios=None if gear_ratios is None else _ratios(gear_ratios),
                                   bounds=bounds_spec, options=rf.RefineOptions(rounds=rounds, steps=steps),
                                   iterations=iterations, max_energy=max_energy, store=not no_store)
    except workflows.NotStoredError as e:  # the work is done: show it, then say why it is not in the cube
        out, not_stored = e.result, e
    except InputError as e:
        if not no_store and "could not be stored" in e.message:
            raise InputError(e.field, e.message.replace("store=False", "--no-store")) from None
        raise
    res, names = out.result, out.motors
    where = f"written to {cube_path}:/refined" if out.stored else "not stored in the cube"
    click.echo(f"refined {len(names)} starts in {out.seconds:.1f} s; objective {out.objective.label}; "
               f"{int(res.feasible.sum())} feasible under the exact model, {where}")
    click.echo(f"{'motor':6s} {'start':>10s} {'refined':>10s} {'impr.':>7s} {'n':>8s} {'k_s':>8s} {'k_p':>8s} "
               f"{'θ_eq°':>6s}  from")
    for m in dict.fromkeys(names):
        rows = np.flatnonzero(names == m)
        ok = rows[res.feasible[rows]]
        if ok.size == 0:
            click.echo(f"{m:6s} {'-':>10s} {'none':>10s}  (no start led to an exactly feasible design)")
        for i in ok[np.argsort(res.objective[ok])][:5]:
            d = {k: float(v[i]) for k, v in res.design.items()}
            click.echo(f"{m:6s} {res.start_objective[i]:10.5g} {res.objective[i]:10.5g} "
                       f"{100 * res.improvement[i]:6.2f}% {d['n']:8.2f} {_fmt(d['k_s']):>8s} {d['k_p']:8.1f} "
                       f"{d['theta_eq_deg']:6.2f}  {res.source[i]}")
    if json_path is not None:
        write_json(json_path, _payload(out))
    if not_stored is not None:
        raise InputError(not_stored.field, f"{not_stored.message} (the table above is all there is; "
                                           f"--json PATH keeps it)")


def _given(ctx) -> set[str]:
    """The flags given on the command line (not left at their defaults)."""
    names = {p.name: p.opts[0] for p in ctx.command.params if p.opts}
    return {names[n] for n in ctx.params if ctx.get_parameter_source(n) is not click.core.ParameterSource.DEFAULT}


def _check_json_path(path: Path) -> None:
    """Refuse an unwritable --json before the work, not after it."""
    parent = path.parent if str(path.parent) else Path(".")
    if path.is_dir():
        raise InputError("--json", f"{path} is a directory")
    if not parent.is_dir():
        raise InputError("--json", f"directory {parent} does not exist")
    if not os.access(parent, os.W_OK):
        raise InputError("--json", f"cannot write to {parent}: permission denied")


def _payload(out) -> dict:
    """Every start (feasible or not) with its refined design, exact metrics and objective."""
    res = out.result
    rows = []
    for i in range(len(out.motors)):
        rows.append({
            "motor": str(out.motors[i]), "start_flat_index": int(out.start_index[i]),
            "feasible": bool(res.feasible[i]), "start_feasible": bool(res.start_feasible[i]),
            "objective": jsonable(res.objective[i]), "start_objective": jsonable(res.start_objective[i]),
            "improvement": jsonable(res.improvement[i]), "source": str(res.source[i]),
            "design": {k: jsonable(v[i]) for k, v in res.design.items()},
            "metrics": {k: (bool(v[i]) if k == "feasible" else jsonable(v[i])) for k, v in res.metrics.items()},
        })
    return {"cube": str(out.path), "objective": out.objective.label, "stored": bool(out.stored),
            "seconds": out.seconds, "starts": rows}


def _refine_set(path, kw, json_path) -> None:
    """``refine SETCUBE``: the day's energy refined with every condition's constraints (optimizer, then
    the exact pattern search), every result rechecked in float64."""
    ds = store.open_dataset(path)
    gs = store.gait_set(path)
    rows, not_stored = _refined(path, kw)
    click.echo(f"{path}: {ds.attrs['topology']}, gait set {gs.source}: {len(rows)} start(s) feasible in every "
               "condition, refined for the day's energy with every condition's constraints (optimizer, then the "
               "exact pattern search; rechecked in float64)")
    regen = all(r.energy == "E_elec_weighted_J" for r in rows)
    if rows and not regen:
        click.echo("  (the day's energy without regeneration, as the cube was swept)")
    for r in rows:
        start, design = set_design_text({'motor': r.motor, **r.start}), set_design_text({'motor': r.motor, **r.design})
        e = r.day_J(r.result)
        click.echo(f"  {r.motor}: {start} ({r.day_J(r.start_result):.6g}"
                   f" J/day) -> {design}: {e:.6g} J/day "
                   f"({e / gaitset_mod.J_PER_WH:.4g} Wh, {100 * r.improvement:.2f} % better), feasible in every "
                   f"condition: {'yes' if r.result.feasible else 'NO'}, binding {r.result.binding_condition}")
    if rows:
        best = min(rows, key=lambda r: r.day_J(r.result) if r.result.feasible else np.inf)
        click.echo("  the best refined design in every condition:")
        click.echo(best.result.format_table(regen=regen))
    if json_path:
        write_json(json_path, {"set_cube": str(path), "refined": [
            {"motor": r.motor, "start": {k: jsonable(v) for k, v in r.start.items()},
             "design": {k: jsonable(v) for k, v in r.design.items()}, "evaluations": r.evaluations,
             "start_E_elec_weighted_J": r.start_result.E_elec_weighted_J, "objective": r.energy,
             "start_objective_J": r.day_J(r.start_result),
             **workflows.set_json(r.result, gs, regen=regen,
                                  battery_wh_per_kg=gaitset_mod.DEFAULT_SPECIFIC_ENERGY_WH_PER_KG)}
            for r in rows]})
    _stored_or_not(path, kw, not_stored)


def _refine_drives(path, kw, json_path) -> None:
    day = "weights" in store.meta(path)
    objective = kw["objective"] or "E_elec_J"
    with phase(f"refine: {path}, the optimizer then an exact pattern search of the {kw['top']} best drives"):
        rows, not_stored = _refined(path, kw)
    what = "the day's energy" if day else objective
    box = "within the file's axes" if kw["bounds"] is None else "within --bounds"
    click.echo(f"{path}: {len(rows)} drives refined for {what} (each drive fixed; stage ratio and springs "
               f"{box}; the optimizer, then the "
               f"exact pattern search; rechecked in float64{' in every condition' if day else ''}):")
    for r in rows:
        if r["feasible"]:
            stored = (f"{r['start_value'] / 3600:.5g} Wh/day" if day else
                      f"{r['start_value']:.5g} {quantities.get(r['objective']).unit}")
            tail = (f"(stored {stored}, improvement {100 * r['improvement']:.2f} %, from {r['source']}, "
                    f"{r['evaluations']} evaluations)")
        else:
            tail = "(not claimed: infeasible in the float64 recheck; the stored design stands)"
        click.echo(f"  {drive_design_text(r['refined'])}  {drive_metrics_text(r['refined'])}  {tail}")
    echo_drive_names([r["refined"] for r in rows])
    if json_path:
        write_json(json_path, {"cube": str(path), "objective": rows[0]["objective"] if rows else objective,
                               "refined": _json.jsonable(rows)})
    _stored_or_not(path, kw, not_stored)


def _refined(path, kw):
    """(rows, None), or (rows, the NotStoredError) where the work is done but could not be stored."""
    try:
        return workflows.refine(path, **kw), None
    except workflows.NotStoredError as e:
        return e.result, e


def _stored_or_not(path, kw, not_stored) -> None:
    """The line saying where the feasible refined designs went; an error after the table if they could not."""
    if not_stored is not None:
        raise InputError(not_stored.field, f"{not_stored.message} (the table above is all there is; "
                                           f"--json PATH keeps it)")
    where = f"written to {path}:/refined" if kw["store"] else "not stored in the file"
    click.echo(f"  the feasible refined designs: {where}")


COMMANDS = (refine_cmd,)

"""``ankle-jax best``: which design to build, per cube and motor (float64 re-scored)."""

from __future__ import annotations

import math

import click
import numpy as np

from ankle_jax.store import dataset as store
from ankle_jax import quantities, workflows
from ankle_jax.cli._drivefile import best_drives
from ankle_jax.cli._gaitset import best_set
from ankle_jax.cli._options import flags, jsonable, phase, write_json
from ankle_jax.errors import InputError


#: Columns of a best-design table: (quantity name, width, format); headers are quantities.label(name).
_COLUMNS = (("n", 8, ".4g"), ("k_s", 15, ".4g"), ("k_p", 15, ".4g"), ("theta_eq_deg", 16, "+.3g"),
            (None, 14, ".4g"),  # the cube's objective
            ("E_mech_abs_J", 16, ".4g"), ("P_elec_peak_W", 17, ".4g"), ("rms_torque_ratio", 16, ".3f"),
            ("peak_current_ratio", 18, ".3f"), ("voltage_ratio", 13, ".3f"), ("speed_ratio", 11, ".3f"))


def _cols(objective):
    return [(objective if name is None else name, w, f) for name, w, f in _COLUMNS]


def _header(objective):
    return "    #  " + " ".join(f"{quantities.label(n):>{w}s}" for n, w, _ in _cols(objective)) + "  flags"


def _fmt_row(r, objective):
    cells = []
    for name, w, f in _cols(objective):
        v = r[name]
        cells.append(f"{'rigid' if name == 'k_s' and math.isinf(v) else format(v, f):>{w}s}")
    flags = [f"limit: {', '.join(r['at_limit'])}"] if r.get("at_limit") else []
    flags += [f"edge: {', '.join(r['at_edge'])}"] if r.get("at_edge") else []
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
@click.option("--top", type=int, default=5, show_default=True, help="At most this many distinct designs per motor.")
@click.option("--json", "json_path", type=click.Path(), help="Write the designs as JSON here.")
@click.option("--condition", default=None,
              help="Gait-set cubes: the condition to compare the day's best with (default the heaviest-weighted). "
                   "Drive files over a day: sweep the file's drives again over this condition alone and compare.")
@click.option("--by", default=None,
              help=f"Drive files: rank drives by {' or '.join(workflows.DRIVE_BY)} (default E_elec_J).")
@click.option("--max-energy", type=float, default=None,
              help="Drive files: only designs with E_elec ≤ this, J per stride, or J per day for a drive file "
                   "over a gait set ('lightest drive under X J').")
@flags({"top": "--top", "by": "--by", "max_energy": "--max-energy", "condition": "--condition"})
def best_cmd(cubes, top, json_path, condition=None, by=None, max_energy=None):
    """Top distinct feasible designs per topology and motor, re-scored in float64, with a recommendation.

    Designs within one grid step on every axis of a better one are not listed (the same design);
    'limit' flags a constraint ratio >= 0.995, 'edge' a design on the first or last value of an axis.
    """
    kinds = [store.kind(p) for p in cubes]
    if any(k in ("drive", "drive-1") for k in kinds):
        if not all(k in ("drive", "drive-1") for k in kinds):
            raise InputError("cubes", "drive files and other cubes cannot be mixed in one call")
        return best_drives(cubes, by or "E_elec_J", max_energy, top, json_path, condition)
    if by is not None or max_energy is not None:
        raise InputError("--by" if by is not None else "--max-energy",
                         f"only for drive files, and {cubes[0]} is not a drive file (ankle-jax drives SPEC -o FILE.h5)")
    if any(k in ("set", "set-1") for k in kinds):
        return _best_sets(cubes, condition, json_path)
    results = []
    for i, p in enumerate(cubes, 1):
        with phase(f"best: [{i}/{len(cubes)}] {p} re-scored in float64"):
            results.append(workflows.best_designs(p, top))
    for res in results:
        obj = res.objective
        click.echo(f"{res.path}: {res.topology}, {res.cells} cells{'' if res.complete else ' (INCOMPLETE)'}, "
                   f"objective {obj} (float64 re-scored)"
                   + (f", reduced over {', '.join(res.reduced_over)}" if res.reduced_over else ""))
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
        if res.refined:
            click.echo(f"  refined ({(res.refined_attrs or {}).get('objective', obj)}):")
            for r in res.refined:
                click.echo(f"    {_fmt_refined(r)}")
    click.echo("")
    click.echo("Recommendation: " + workflows.recommend(results))
    if json_path:
        write_json(json_path, {"cubes": _clean([r.as_dict() for r in results]),
                               "recommendation": workflows.recommend(results)})


def _best_sets(cubes, condition, json_path):
    """Gait-set cubes: the best design for the day next to the best for one condition only."""
    if not all(store.kind(p) in ("set", "set-1") for p in cubes):
        raise InputError("cubes", "gait-set cubes and plain cubes cannot be mixed in one call")
    out = []
    for p in cubes:
        with phase(f"best: {p} rechecked in float64 in every condition"):
            out.append(best_set(p, condition))
    if json_path:
        write_json(json_path, {"set_cubes": _clean(out)})


COMMANDS = (best_cmd,)

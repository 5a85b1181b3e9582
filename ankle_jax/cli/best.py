"""``ankle-jax best``: which design to build, per cube and motor (float64 re-scored)."""

from __future__ import annotations

import math

import click
import numpy as np

from ankle_jax import workflows
from ankle_jax.cli._options import flags, jsonable, write_json


def _fmt_row(r, objective):
    ks = "rigid" if math.isinf(r["k_s"]) else f"{r['k_s']:.4g}"
    return (f"n={r['n']:<7.4g} k_s={ks:<7s} k_p={r['k_p']:<7.4g} θ_eq={r['theta_eq_deg']:<+6.3g} "
            f"{objective}={r[objective]:.4g} E_mech_abs={r['E_mech_abs_J']:.4g} P_elec_peak={r['P_elec_peak_W']:.4g} "
            f"rms={r['rms_torque_ratio']:.3f} I={r['peak_current_ratio']:.3f} U={r['voltage_ratio']:.3f} "
            f"speed={r['speed_ratio']:.3f}")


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
@click.option("--top", type=int, default=5, show_default=True, help="Designs shown per motor.")
@click.option("--json", "json_path", type=click.Path(), help="Write the designs as JSON here.")
@flags({"top": "--top"})
def best_cmd(cubes, top, json_path):
    """Top feasible designs per topology and motor, re-scored in float64; smallest feasible motor flagged."""
    results = [workflows.best_designs(p, top) for p in cubes]
    for res in results:
        obj = res.objective
        click.echo(f"{res.path}: {res.topology}, {res.cells} cells{'' if res.complete else ' (INCOMPLETE)'}, "
                   f"objective {obj} (float64 re-scored)"
                   + (f", reduced over {', '.join(res.reduced_over)}" if res.reduced_over else ""))
        for name, rows in res.motors.items():
            flag = "  <- smallest motor with a feasible design" if name == res.smallest_feasible_motor else ""
            click.echo(f"  {name}:{flag}" if rows else f"  {name}: {res.none_found()}")
            for i, r in enumerate(rows, 1):
                click.echo(f"    {i}. {_fmt_row(r, obj)}")
        if res.refined:
            click.echo(f"  refined ({(res.refined_attrs or {}).get('objective', obj)}):")
            for r in res.refined:
                click.echo(f"    {_fmt_refined(r)}")
    if json_path:
        write_json(json_path, {"cubes": _clean([r.as_dict() for r in results])})


COMMANDS = (best_cmd,)

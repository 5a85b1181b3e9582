"""``ankle-jax pareto``: the exact front of a cube, printed and stored as its 'pareto' group."""

from __future__ import annotations

import math

import click
import numpy as np

from ankle_jax import _json
from ankle_jax.store import dataset as store
from ankle_jax.engine import pareto
from ankle_jax import quantities, workflows
from ankle_jax.cli._options import drive_design_text, flags, jsonable, write_json

FLAGS = {"objectives": "--objectives", "duplicates": "--duplicates"}


def format_table(table, names, *, limit: int | None = None) -> list[str]:
    """Rows sorted by the first objective, one line each."""
    order = np.argsort(table[names[0]], kind="stable")[:limit]
    lines = [f"{'motor':6s} {'n':>7s} {'k_s':>7s} {'k_p':>7s} {'θ_eq':>6s} " + " ".join(f"{o:>22s}" for o in names)]
    for i in order:
        ks = table["k_s"][i]
        lines.append(f"{table['motor'][i]:6s} {table['n'][i]:7.4g} {'rigid' if math.isinf(ks) else f'{ks:.4g}':>7s} "
                     f"{table['k_p'][i]:7.4g} {table['theta_eq_deg'][i]:+6.3g} "
                     + " ".join(f"{table[o][i]:22.6g}" for o in names))
    return lines


def _rows(table) -> list[dict]:
    return [{k: (str(v[i]) if k == "motor" else int(v[i]) if k == "flat_index" else jsonable(v[i]))
             for k, v in table.items()} for i in range(len(table["flat_index"]))]


@click.command("pareto")
@click.argument("cube_path", type=click.Path())
@click.option("--objectives", default=",".join(workflows.DEFAULT_OBJECTIVES), show_default=True,
              help="2 to 4 comma-separated objectives, each optionally NAME:min or NAME:max "
                   f"({', '.join(quantities.OBJECTIVES)}).")
@click.option("--duplicates", type=click.Choice(pareto.DUPLICATES), default="first", show_default=True,
              help="Designs with identical objective values: keep the lowest flat index, or all.")
@click.option("--limit", type=click.IntRange(min=0), default=40, show_default=True, help="Rows printed (all are stored).")
@click.option("--no-store", is_flag=True, help="Do not write the 'pareto' group into the cube.")
@click.option("--json", "json_path", type=click.Path(), help="Write the front as JSON here.")
@flags(FLAGS)
def pareto_cmd(cube_path, objectives, duplicates, limit, no_store, json_path):
    """Exact Pareto front of a cube's feasible designs (streamed; works on 1e9-cell cubes).

    On a gait-set cube (``sweep --gait-set``) the designs feasible in every condition, on set
    objectives (default E_elec_weighted_J,P_elec_peak_W_worst: the day's energy against the worst
    condition's peak power). On a drive file (``drives SPEC -o``): the front of the stored
    per-(drive, stage ratio) optima (default E_elec_J,actuator_mass_kg), not of every spring design."""
    kind = store.kind(cube_path)
    if kind in ("drive", "drive-1"):
        if objectives == ",".join(workflows.DEFAULT_OBJECTIVES):
            objectives = None  # the file's usual front (the day's energy and mass over a set)
        return _pareto_drives(cube_path, objectives, limit, json_path)
    if kind in ("set", "set-1"):
        return _set_front(cube_path, objectives, limit, json_path)
    f = workflows.pareto_front(cube_path, objectives, duplicates=duplicates, store=not no_store)
    names, senses, table, count = f.objectives, f.senses, f.table, len(f)
    note = "" if f.complete else " (INCOMPLETE cube: finished cells only)"
    click.echo(f"{cube_path}: {count} Pareto-optimal feasible designs of {f.cells} cells{note}; "
               + ", ".join(f"{s} {o}" for o, s in zip(names, senses)) + " (stored values)")
    for line in format_table(table, names, limit=limit):
        click.echo("  " + line)
    if count > limit:
        click.echo(f"  ... {count - limit} more (see --json or the cube's 'pareto' group)")
    if json_path:
        write_json(json_path, {"cube": str(cube_path), "objectives": list(names), "senses": list(senses),
                               "duplicates": duplicates, "designs": _rows(table)})


def _set_front(cube_path, objectives, limit, json_path):
    ds = store.open_dataset(cube_path)
    if objectives == ",".join(workflows.DEFAULT_OBJECTIVES):
        objectives = ",".join(workflows.SET_DEFAULT_OBJECTIVES)
    names = [o.strip() for o in objectives.split(",")]
    rows = workflows.set_pareto_front(ds, names)
    click.echo(f"{cube_path}: {len(rows)} Pareto-optimal designs feasible in every condition "
               f"({ds.attrs['gait_set']}); " + ", ".join(f"{workflows.set_objective(ds, n)[1]} {n}" for n in names) + " (stored values)")
    for r in rows[:limit]:
        design = " ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}" for k, v in r.items()
                          if k in ("motor", "n", "k_s", "k_p", "theta_eq_deg"))
        click.echo("  " + design + "  " + "  ".join(f"{n}={r[n]:.5g}" for n in names)
                   + f"  binding={r['binding_condition']}")
    if len(rows) > limit:
        click.echo(f"  ... {len(rows) - limit} more (see --json)")
    if json_path:
        write_json(json_path, {"cube": str(cube_path), "objectives": names,
                               "designs": [{k: jsonable(v) if isinstance(v, float) else v for k, v in r.items()}
                                           for r in rows]})


def _pareto_drives(path, objectives, limit, json_path) -> None:
    f = workflows.drive_pareto(path, objectives)
    names = f["objectives"]
    click.echo(f"{path}: {len(f['designs'])} Pareto-optimal of {f['feasible_cells']} feasible stored optima "
               f"(per drive and stage ratio, of the sweep's {f['pass_objective']} pass; not every spring design); "
               + ", ".join(f"{s} {o}" for o, s in zip(names, f["senses"])))
    for r in f["designs"][:limit]:
        click.echo(f"  {drive_design_text(r)}  " + "  ".join(f"{n}={r[n]:.6g}" for n in names))
    if len(f["designs"]) > limit:
        click.echo(f"  ... {len(f['designs']) - limit} more (see --json)")
    if json_path:
        write_json(json_path, _json.jsonable(f))


COMMANDS = (pareto_cmd,)

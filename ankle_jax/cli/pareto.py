"""``ankle-jax pareto`` (exact fronts of a cube, stored as its 'pareto' group) and ``ankle-jax report``."""

from __future__ import annotations

import math

import click
import numpy as np

from ankle_jax import cube as cube_mod
from ankle_jax import pareto
from ankle_jax.cli.common import jsonable, write_json
from ankle_jax.errors import InputError

DEFAULT_OBJECTIVES = "E_elec_J,P_elec_peak_W"


def compute(path, objectives: str, duplicates: str = "first"):
    """(names, senses, table, info) of a cube's exact front; InputError for bad objectives or no feasible design.

    info: cells (of the cube) and complete (False while a sweep is unfinished: finished cells only)."""
    names, senses = pareto.parse_objectives(objectives)
    with cube_mod.open(path) as c:
        front = pareto.cube_front(c, names, senses, duplicates=duplicates)
        table = pareto.front_table(c, names, front)
        info = {"cells": int(np.prod(c.shape)), "complete": c.complete}
    return names, senses, table, info


def stored_front(path, names, senses):
    """The cube's stored 'pareto' group when it holds these objectives and senses, else None."""
    got = cube_mod.read_group(path, "pareto")
    if got is None:
        return None
    arrays, attrs = got
    if list(attrs.get("objectives", [])) != list(names) or list(attrs.get("senses", [])) != list(senses):
        return None
    return arrays


def format_table(table, names, *, limit: int | None = None) -> list[str]:
    """Rows sorted by the first objective, one line each."""
    order = np.argsort(table[names[0]], kind="stable")
    if limit is not None:
        order = order[:limit]
    head = f"{'motor':6s} {'n':>7s} {'k_s':>7s} {'k_p':>7s} {'θ_eq':>6s} " + " ".join(f"{o:>22s}" for o in names)
    lines = [head]
    for i in order:
        ks = table["k_s"][i]
        lines.append(f"{table['motor'][i]:6s} {table['n'][i]:7.4g} {'rigid' if math.isinf(ks) else f'{ks:.4g}':>7s} "
                     f"{table['k_p'][i]:7.4g} {table['theta_eq_deg'][i]:+6.3g} "
                     + " ".join(f"{table[o][i]:22.6g}" for o in names))
    return lines


def table_rows(table) -> list[dict]:
    count = len(table["flat_index"])
    return [{k: (str(v[i]) if k == "motor" else int(v[i]) if k == "flat_index" else jsonable(v[i]))
             for k, v in table.items()} for i in range(count)]


@click.command("pareto")
@click.argument("cube_path", type=click.Path())
@click.option("--objectives", default=DEFAULT_OBJECTIVES, show_default=True,
              help="2 to 4 comma-separated objectives, each optionally NAME:min or NAME:max "
                   f"({', '.join(pareto.OBJECTIVES)}).")
@click.option("--duplicates", type=click.Choice(pareto.DUPLICATES), default="first", show_default=True,
              help="Designs with identical objective values: keep the lowest flat index, or all.")
@click.option("--limit", type=int, default=40, show_default=True, help="Rows printed (all are stored).")
@click.option("--no-store", is_flag=True, help="Do not write the 'pareto' group into the cube.")
@click.option("--json", "json_path", type=click.Path(), help="Write the front as JSON here.")
def pareto_cmd(cube_path, objectives, duplicates, limit, no_store, json_path):
    """Exact Pareto front of a cube's feasible designs (streamed; works on 1e9-cell cubes)."""
    if limit < 0:
        raise InputError(f"--limit: must be >= 0, got {limit}")
    names, senses, table, info = compute(cube_path, objectives, duplicates)
    count = len(table["flat_index"])
    note = "" if info["complete"] else " (INCOMPLETE cube: finished cells only)"
    click.echo(f"{cube_path}: {count} Pareto-optimal feasible designs of {info['cells']} cells{note}; "
               + ", ".join(f"{s} {o}" for o, s in zip(names, senses)) + " (stored values)")
    for line in format_table(table, names, limit=limit):
        click.echo("  " + line)
    if count > limit:
        click.echo(f"  ... {count - limit} more (see --json or the cube's 'pareto' group)")
    if not no_store:
        cube_mod.write_group(cube_path, "pareto", table,
                             {"objectives": list(names), "senses": list(senses), "duplicates": duplicates})
    if json_path:
        write_json(json_path, {"cube": str(cube_path), "objectives": list(names), "senses": list(senses),
                               "duplicates": duplicates, "designs": table_rows(table)})


@click.command("report")
@click.argument("cube_path", type=click.Path())
@click.option("-o", "--output", "outdir", type=click.Path(), required=True, help="Directory for the figures and HTML.")
@click.option("--objectives", default=DEFAULT_OBJECTIVES, show_default=True, help="Objectives of the Pareto front.")
@click.option("--top", type=int, default=5, show_default=True, help="Best designs listed per motor.")
def report_cmd(cube_path, outdir, objectives, top):
    """All figures of a cube plus a self-contained HTML page (best designs, Pareto table, figures)."""
    from ankle_jax import report

    if top < 1:
        raise InputError(f"--top: must be >= 1, got {top}")
    out = report.build(cube_path, outdir, objectives=objectives, top=top)
    click.echo(f"wrote {out['html']} and {len(out['files']) - 1} figure files")


COMMANDS = (pareto_cmd, report_cmd)

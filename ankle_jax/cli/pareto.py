"""``ankle-jax pareto``: the exact front of a cube, printed and stored as its 'pareto' group."""

from __future__ import annotations

import math

import click
import numpy as np

from ankle_jax.engine import pareto
from ankle_jax import quantities, workflows
from ankle_jax.cli._options import drive_design_text, echo_drive_names, flags, jsonable, write_json

FLAGS = {"objectives": "--objectives", "duplicates": "--duplicates"}


def format_table(table, names, *, limit: int | None = None, kind: str = "plain") -> list[str]:
    """Rows sorted by the first objective, one line each; a drive file's rows name the drive (and come sorted)."""
    if kind == "drive":
        rows = [{k: v[i].item() for k, v in table.items()} for i in range(len(table["flat_index"]))[:limit]]
        return [f"{drive_design_text(r)}  " + "  ".join(quantities.shown(n, r[n]) for n in names) + _price(r, names)
                for r in rows]
    order = np.argsort(table[names[0]], kind="stable")[:limit]
    count = len(table["flat_index"])
    table = {"k_s": np.full(count, np.inf), "k_p": np.zeros(count), "theta_eq_deg": np.zeros(count), **table}
    heads = [quantities.heading(o) for o in names]
    lines = [f"{'motor':6s} {'n':>7s} {'k_s':>7s} {'k_p':>7s} {'θ_eq':>6s} " + " ".join(f"{h:>22s}" for h, _ in heads)]
    for i in order:
        ks = table["k_s"][i]
        lines.append(f"{table['motor'][i]:6s} {table['n'][i]:7.4g} {'rigid' if math.isinf(ks) else f'{ks:.4g}':>7s} "
                     f"{table['k_p'][i]:7.4g} {table['theta_eq_deg'][i]:+6.3g} "
                     + " ".join(f"{table[o][i] * scale:22.6g}" for o, (_, scale) in zip(names, heads))
                     + (f"  binding {table['binding_condition'][i]}" if "binding_condition" in table else "")
                     + _price({k: table[k][i] for k in ("kg_more", "energy_saved_per_kg") if k in table}, names))
    return lines


def _price(r: dict, names) -> str:
    """'  +0.02 kg over the next lighter saves 0.822 Wh/day (40.5 Wh/day per kg)' of a front point
    (``workflows.kg_prices``), or '' (the lightest, or a front not of energy against mass)."""
    price = r.get("energy_saved_per_kg", math.nan)
    if not math.isfinite(price):
        return ""
    day = any("weighted" in n for n in names)
    scale, unit = (quantities.J_PER_WH, "Wh/day") if day else (1.0, "J per stride")
    return (f"  +{r['kg_more']:.3g} kg over the next lighter saves {price * r['kg_more'] / scale:.3g} {unit} "
            f"({price / scale:.3g} {unit} per kg)")


def _rows(table) -> list[dict]:
    return [{k: (str(v[i]) if v.dtype.kind in "US" else int(v[i]) if k == "flat_index" else jsonable(v[i]))
             for k, v in table.items()} for i in range(len(table["flat_index"]))]


@click.command("pareto")
@click.argument("cube_path", type=click.Path())
@click.option("--objectives", default=None,
              help="2 to 4 comma-separated objectives, each optionally NAME:min or NAME:max "
                   f"({', '.join(quantities.OBJECTIVES)}). Default: {','.join(workflows.DEFAULT_OBJECTIVES)} on a "
                   f"plain cube, {','.join(workflows.SET_DEFAULT_OBJECTIVES)} on a gait-set cube (the energy "
                   "without regeneration on a cube swept without it), the energy against the actuator mass on a "
                   "drive file.")
@click.option("--duplicates", type=click.Choice(pareto.DUPLICATES), default="first", show_default=True,
              help="Designs with identical objective values: keep the lowest flat index, or all.")
@click.option("--limit", type=click.IntRange(min=0), default=40, show_default=True, help="Rows printed (all are stored).")
@click.option("--no-store", is_flag=True, help="Do not write the 'pareto' group into the file.")
@click.option("--json", "json_path", type=click.Path(), help="Write the front as JSON here.")
@flags(FLAGS)
def pareto_cmd(cube_path, objectives, duplicates, limit, no_store, json_path):
    """Exact Pareto front of a file's feasible designs, stored as its 'pareto' group (streamed; works on
    1e9-cell cubes).

    On a gait-set cube (``sweep --gait-set``): the designs feasible in every condition, on the day's
    aggregates or a metric's worst condition (``NAME_worst``). On a drive file: the front of the
    stored cells, per (drive, stage ratio) optima or every point of their kept fronts."""
    f = workflows.pareto(cube_path, objectives, duplicates=duplicates, store=not no_store)
    names, senses, table, count = f.objectives, f.senses, f.table, len(f)
    of = {"plain": f"feasible designs of {f.cells} cells" + ("" if f.complete else
                                                             " (INCOMPLETE cube: finished cells only)"),
          "set": f"designs feasible in every condition, of {f.cells} stored cells",
          "drive": f"of {f.cells} stored designs (every design swept)" if f.stored == workflows.EVERY_DESIGN else
                   f"of {f.cells} stored optima ({f.stored}; not every spring design)"}
    click.echo(f"{cube_path}: {count} Pareto-optimal {of[f.kind]}; "
               + ", ".join(f"{s} {o}" for o, s in zip(names, senses)) + " (stored values)")
    for line in format_table(table, names, limit=limit, kind=f.kind):
        click.echo("  " + line)
    if count > limit:
        click.echo(f"  ... {count - limit} more (see --json or the file's 'pareto' group)")
    if f.kind == "drive":
        echo_drive_names({"drive": str(d), "drive_name": str(n)}
                         for d, n in zip(table["drive"][:limit], table["drive_name"][:limit]))
    if json_path:
        write_json(json_path, {"cube": str(cube_path), "objectives": list(names), "senses": list(senses),
                               "duplicates": duplicates, "designs": _rows(table)})


COMMANDS = (pareto_cmd,)

"""``ankle-jax plot {feasibility,pareto,power,efficiency,torque-angle}``: PNG and PDF figures."""

from __future__ import annotations

from pathlib import Path

import click
import numpy as np

from ankle_jax import catalog as catalog_mod
from ankle_jax import cube as cube_mod
from ankle_jax import model, plots, workflows
from ankle_jax.cli._options import (DESIGN_FLAGS, GAIT_FLAGS, MODEL_FLAGS, check_design, design_options, flags,
                                    gait_options, load_gait, model_options)
from ankle_jax.errors import InputError

CUBE_FLAGS = {"x/y": "--x/--y", "y": "--y", "fix": "--fix", "objective": "--objective", "objectives": "--objectives"}
output_option = click.option("-o", "--output", required=True, type=click.Path(),
                             help="Output file stem; STEM.png and STEM.pdf are written.")


def _stem(output) -> Path:
    """The file stem of -o, checked before any work."""
    p = Path(output)
    p = p.with_suffix("") if p.suffix.lower() in (".png", ".pdf") else p
    if p.is_dir():
        raise InputError("-o", f"{output} is a directory; give a file stem such as {Path(output) / 'figure'}")
    if p.parent and not p.parent.exists():
        raise InputError("-o", f"directory {p.parent} does not exist")
    return p


def _save(fig, stem: Path):
    click.echo("wrote " + ", ".join(str(x) for x in plots.save(fig, stem)))


@click.group("plot")
def plot_group():
    """Figures: cube-based (feasibility, pareto) and design-based (power, efficiency, torque-angle)."""


@plot_group.command("feasibility")
@click.argument("cube_path", type=click.Path())
@click.option("--x", "x", default="n", show_default=True, help="Horizontal axis (an axis of the cube).")
@click.option("--y", "y", default=None, help="Vertical axis (default: k_s, k_p or motor, whichever the cube has).")
@click.option("--objective", default="E_elec_J", show_default=True, help="Stored metric colouring feasible cells.")
@click.option("--fix", multiple=True, help="AXIS=VALUE: hold an axis at its nearest grid value (repeatable); "
                                           "other axes are minimized over.")
@output_option
@flags(CUBE_FLAGS)
def feasibility_cmd(cube_path, x, y, objective, fix, output):
    """Feasible region over two cube axes; infeasible cells shaded by the binding constraint."""
    stem = _stem(output)
    with cube_mod.open(cube_path) as c:
        sl = workflows.feasibility_slice(c, x, y, objective, workflows.parse_fix(fix))
        title = f"{c.topology.upper().replace('_', '+')} feasible region"
    _save(plots.feasibility(sl, title=title), stem)


@plot_group.command("pareto")
@click.argument("cube_path", type=click.Path())
@click.option("--objectives", default=",".join(workflows.DEFAULT_OBJECTIVES), show_default=True,
              help="2 to 4 objectives (NAME or NAME:min/max); uses the stored 'pareto' group when it matches.")
@output_option
@flags(CUBE_FLAGS)
def pareto_plot_cmd(cube_path, objectives, output):
    """Pareto front (2-D) or its pairwise projections (3-4 objectives)."""
    stem = _stem(output)
    names, senses, table = workflows.front_values(cube_path, objectives)
    values = np.stack([np.asarray(table[o], dtype=np.float64) for o in names], axis=1)
    with cube_mod.open(cube_path) as c:
        title = f"{c.topology.upper().replace('_', '+')} Pareto front, {len(values)} designs"
    _save(plots.pareto_front(values, names, senses=senses, title=title), stem)


_DESIGN_FIGURES = {"power": (plots.power_flows, "power flows over the gait cycle", 2),
                   "efficiency": (plots.efficiency_map, "four-quadrant motor efficiency map with the operating points", 3),
                   "torque-angle": (plots.torque_angle, "ankle torque-angle plot with the spring characteristic", 4)}


def _design_cmd(kind):
    draw, short, fig = _DESIGN_FIGURES[kind]

    @plot_group.command(kind, help=f"{short[0].upper()}{short[1:]} (the paper's Fig. {fig}) for one design.",
                        short_help=f"Fig. {fig}: {short}")
    @design_options
    @gait_options
    @model_options
    @output_option
    @flags(DESIGN_FLAGS | GAIT_FLAGS | MODEL_FLAGS)
    def cmd(topology, n, ks, kp, theta_eq, motor_name, gait_src, mass, stride_time, harmonics, samples, u_max,
            smoothing, parallel, switch_width, motors_files, output):
        check_design(topology, n, ks, kp, theta_eq)
        stem = _stem(output)
        options = model.ModelOptions(u_max=u_max, smoothing=smoothing, parallel=parallel, switch_width=switch_width)
        motor = catalog_mod.load_catalog(*motors_files)[motor_name]
        gait = load_gait(gait_src, mass, stride_time, harmonics, samples)
        design = model.Design.make(n, k_s=ks, k_p=kp, theta_eq_deg=theta_eq)
        title = plots.design_title(topology, motor_name, dict(n=n, k_s=ks, k_p=kp, theta_eq_deg=theta_eq))
        extra = {"topology": topology} if kind == "torque-angle" else {}
        _save(draw(design, motor, gait, options, title=title, **extra), stem)

    return cmd


for _kind in _DESIGN_FIGURES:
    _design_cmd(_kind)

COMMANDS = (plot_group,)

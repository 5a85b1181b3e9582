"""``ankle-jax plot {feasibility,pareto,power,efficiency,torque-angle}``: PNG and PDF figures."""

from __future__ import annotations

from pathlib import Path

import click
import numpy as np

from ankle_jax import cube as cube_mod
from ankle_jax import model, pareto
from ankle_jax.cli.common import (check_design, design_options, gait_options, load_catalog, load_gait, make_options,
                                  model_options)
from ankle_jax.errors import InputError


def _stem(output) -> Path:
    p = Path(output)
    if p.suffix.lower() in (".png", ".pdf"):
        p = p.with_suffix("")
    if p.is_dir():
        raise InputError(f"-o: {output} is a directory; give a file stem such as {Path(output) / 'figure'}")
    if p.parent and not p.parent.exists():
        raise InputError(f"-o: directory {p.parent} does not exist")
    return p


def _written(paths):
    click.echo("wrote " + ", ".join(str(p) for p in paths))


@click.group("plot")
def plot_group():
    """Figures: cube-based (feasibility, pareto) and design-based (power, efficiency, torque-angle)."""


output_option = click.option("-o", "--output", required=True, type=click.Path(),
                             help="Output file stem; STEM.png and STEM.pdf are written.")


@plot_group.command("feasibility")
@click.argument("cube_path", type=click.Path())
@click.option("--x", "x", default="n", show_default=True, help="Horizontal axis (an axis of the cube).")
@click.option("--y", "y", default=None, help="Vertical axis (default: k_s, k_p or motor, whichever the cube has).")
@click.option("--objective", default="E_elec_J", show_default=True, help="Stored metric colouring feasible cells.")
@click.option("--fix", multiple=True, help="AXIS=VALUE: hold an axis at its nearest grid value (repeatable); "
                                           "other axes are minimized over.")
@output_option
def feasibility_cmd(cube_path, x, y, objective, fix, output):
    """Feasible region over two cube axes; infeasible cells shaded by the binding constraint."""
    from ankle_jax import plots

    stem = _stem(output)
    with cube_mod.open(cube_path) as c:
        y = y or default_y(c, x)
        sl = plots.feasibility_slice(c, x, y, objective, plots.parse_fix(fix))
        title = f"{c.topology.upper().replace('_', '+')} feasible region"
    _written(plots.save(plots.feasibility(sl, title=title), stem))


def default_y(c, x) -> str:
    for a in ("k_s", "k_p", "theta_eq_deg", "motor", "n"):
        if a in c.axes and a != x:
            return a
    raise InputError(f"--y: the cube has no second axis besides {x}")


@plot_group.command("pareto")
@click.argument("cube_path", type=click.Path())
@click.option("--objectives", default="E_elec_J,P_elec_peak_W", show_default=True,
              help="2 to 4 objectives (NAME or NAME:min/max); uses the stored 'pareto' group when it matches.")
@output_option
def pareto_plot_cmd(cube_path, objectives, output):
    """Pareto front (2-D) or its pairwise projections (3-4 objectives)."""
    from ankle_jax import plots
    from ankle_jax.cli.pareto import compute, stored_front

    stem = _stem(output)
    names, senses = pareto.parse_objectives(objectives)
    table = stored_front(cube_path, names, senses)
    if table is None:
        names, senses, table, _ = compute(cube_path, objectives)
    values = np.stack([np.asarray(table[o], dtype=np.float64) for o in names], axis=1)
    with cube_mod.open(cube_path) as c:
        title = f"{c.topology.upper().replace('_', '+')} Pareto front, {len(values)} designs"
    _written(plots.save(plots.pareto_front(values, names, senses=senses, title=title), stem))


def design_figure_options(f):
    """One design plus the gait and model options."""
    return design_options(gait_options(model_options(f)))


def _design_figure(kind, topology, n, ks, kp, theta_eq, motor_name, gait_src, mass, stride_time, harmonics, samples,
                   u_max, smoothing, parallel, switch_width, motors_files, output):
    from ankle_jax import plots

    check_design(topology, n, ks, kp, theta_eq)
    stem = _stem(output)
    options = make_options(u_max, smoothing, parallel, switch_width)
    motor = load_catalog(motors_files)[motor_name]
    gait = load_gait(gait_src, mass, stride_time, harmonics, samples)
    design = model.Design.make(n, k_s=ks, k_p=kp, theta_eq_deg=theta_eq)
    title = plots.design_title(topology, motor_name, dict(n=n, k_s=ks, k_p=kp, theta_eq_deg=theta_eq))
    if kind == "power":
        fig = plots.power_flows(design, motor, gait, options, title=title)
    elif kind == "efficiency":
        fig = plots.efficiency_map(design, motor, gait, options, title=title)
    else:
        fig = plots.torque_angle(design, motor, gait, options, topology=topology, title=title)
    _written(plots.save(fig, stem))


def _make_design_cmd(kind, short, fig):
    @plot_group.command(kind, help=f"{short[0].upper()}{short[1:]} (the paper's Fig. {fig}) for one design.", short_help=f"Fig. {fig}: {short}")
    @design_figure_options
    @output_option
    def cmd(**kw):
        _design_figure(kind, **kw)

    return cmd


_make_design_cmd("power", "power flows over the gait cycle", 2)
_make_design_cmd("efficiency", "four-quadrant motor efficiency map with the operating points", 3)
_make_design_cmd("torque-angle", "ankle torque-angle plot with the spring characteristic", 4)

COMMANDS = (plot_group,)

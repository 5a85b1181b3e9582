"""``ankle-jax plot power|efficiency|torque-angle``: the paper's Figs. 2–4 for one design;
``ankle-jax plot conditions``: one design in every condition of a gait set."""

from __future__ import annotations

import click

from ankle_jax.physics import catalog as catalog_mod
from ankle_jax.physics import model
from ankle_jax.cli._options import (DESIGN_FLAGS, GAIT_FLAGS, MODEL_FLAGS, check_design, design_options, flags,
                                    gait_options, load_gait, load_gait_set, model_options)
from ankle_jax.cli.plot import figure_stem, output_option, plot_group, save_figure

_DESIGN_FIGURES = {"power": ("power_flows", "power flows over the gait cycle", 2),
                   "efficiency": ("efficiency_map", "four-quadrant motor efficiency map with the operating points", 3),
                   "torque-angle": ("torque_angle", "ankle torque-angle plot with the spring characteristic", 4)}


def _design_cmd(kind):
    draw_name, short, fig = _DESIGN_FIGURES[kind]  # plots (matplotlib) is imported when a figure is drawn

    @plot_group.command(kind, help=f"{short[0].upper()}{short[1:]} (the paper's Fig. {fig}) for one design.",
                        short_help=f"Fig. {fig}: {short}")
    @design_options
    @gait_options
    @model_options
    @output_option
    @flags(DESIGN_FLAGS | GAIT_FLAGS | MODEL_FLAGS)
    def cmd(topology, n, ks, kp, theta_eq, motor_name, gait_src, mass, stride_time, harmonics, samples, force_gait, u_max,
            smoothing, parallel, switch_width, motors_files, output):
        from ankle_jax.present import plots

        check_design(topology, n, ks, kp, theta_eq)
        draw = getattr(plots, draw_name)
        stem = figure_stem(output)
        options = model.ModelOptions(u_max=u_max, smoothing=smoothing, parallel=parallel, switch_width=switch_width)
        motor = catalog_mod.load_catalog(*motors_files)[motor_name]
        gait = load_gait(gait_src, mass, stride_time, harmonics, samples, force_gait)
        design = model.Design.make(n, k_s=ks, k_p=kp, theta_eq_deg=theta_eq)
        title = plots.design_title(topology, motor_name, dict(n=n, k_s=ks, k_p=kp, theta_eq_deg=theta_eq))
        extra = {"topology": topology} if kind == "torque-angle" else {}
        save_figure(draw(design, motor, gait, options, title=title, **extra), stem)

    return cmd


@plot_group.command("conditions")
@design_options
@model_options
@click.option("--gait-set", "gait_set", default="day", show_default=True,
              help="A gait-set TOML or a shipped set (day, speeds, all_conditions, natural).")
@click.option("--force", "force_gait", is_flag=True, help="Accept gaits outside the plausible ranges of a stride.")
@output_option
@flags(DESIGN_FLAGS | MODEL_FLAGS)
def conditions_cmd(topology, n, ks, kp, theta_eq, motor_name, u_max, smoothing, parallel, switch_width, motors_files,
                   gait_set, force_gait, output):
    """Electrical power and torque-angle of one design in every condition of a gait set."""
    from ankle_jax.present import plots

    check_design(topology, n, ks, kp, theta_eq)
    stem = figure_stem(output)
    options = model.ModelOptions(u_max=u_max, smoothing=smoothing, parallel=parallel, switch_width=switch_width)
    motor = catalog_mod.load_catalog(*motors_files)[motor_name]
    gs = load_gait_set(gait_set, force_gait)
    design = model.Design.make(n, k_s=ks, k_p=kp, theta_eq_deg=theta_eq)
    title = plots.design_title(topology, motor_name, dict(n=n, k_s=ks, k_p=kp, theta_eq_deg=theta_eq))
    save_figure(plots.condition_overlay(design, motor, gs, options, title=f"{title}; gait set {gs.source}"),
                stem)


#: Nothing at the top level: the commands are subcommands of ``ankle-jax plot``.
COMMANDS = ()
for _kind in _DESIGN_FIGURES:
    _design_cmd(_kind)

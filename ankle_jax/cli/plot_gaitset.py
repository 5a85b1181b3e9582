"""``ankle-jax plot conditions|binding``: a design in every condition of a gait set, and a set
cube's feasibility map shaded by the binding condition."""

from __future__ import annotations

import click

from ankle_jax.physics import catalog as catalog_mod
from ankle_jax.physics import model
from ankle_jax.cli._gaitset import load_gait_set
from ankle_jax.cli._options import DESIGN_FLAGS, MODEL_FLAGS, check_design, design_options, flags, model_options
from ankle_jax.cli.plot import figure_stem, output_option, plot_group, save_figure
from ankle_jax.errors import InputError, quote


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


@plot_group.command("binding")
@click.argument("cube_path", type=click.Path())
@click.option("--x", "x", default="n", show_default=True, help="Horizontal axis (a stored axis of the set cube).")
@click.option("--y", "y", default=None, help="Vertical axis (default: the next stored axis).")
@click.option("--fix", multiple=True, help="AXIS=VALUE: hold a stored dimension (motor included) at its nearest value "
                                           "(repeatable); default: the day's best design.")
@output_option
@flags({"x": "--x", "y": "--y", "fix": "--fix"})
def binding_cmd(cube_path, x, y, fix, output):
    """A set cube's grid shaded by the binding condition; designs feasible all day outlined."""
    from ankle_jax.present import plots
    from ankle_jax.store import dataset as store

    stem = figure_stem(output)
    if store.kind(cube_path) not in ("set", "set-1"):
        raise InputError("cube", f"{cube_path} is not a gait-set cube (ankle-jax sweep CONFIG --gait-set SET)")
    fixed = {}
    for item in fix:
        name, sep, value = item.partition("=")
        if not sep:
            raise InputError("--fix", f"expected AXIS=VALUE, got {quote(item)}")
        fixed[name.strip()] = value.strip()  # binding_map checks each (a motor of the cube, a number)
    ds = store.open_dataset(cube_path)
    save_figure(plots.binding_map(ds, x, y, fix=fixed), stem)


COMMANDS = ()  # subcommands of ``ankle-jax plot``

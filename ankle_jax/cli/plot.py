"""``ankle-jax plot feasibility|pareto|binding``: figures of a file (PNG and PDF), whichever kind it
is (a plain cube, a gait-set cube, a drive file); the design figures (power, efficiency,
torque-angle, conditions) join the group from ``plot_design``. A figure or flag that does not
apply to the file's kind is refused in one line."""

from __future__ import annotations

from pathlib import Path

import click

from ankle_jax.store import cube as cube_mod
from ankle_jax import workflows
from ankle_jax.cli._options import flags
from ankle_jax.errors import InputError

CUBE_FLAGS = {"x/y": "--x/--y", "y": "--y", "fix": "--fix", "objective": "--objective", "objectives": "--objectives"}
output_option = click.option("-o", "--output", required=True, type=click.Path(),
                             help="Output file stem; STEM.png and STEM.pdf are written.")


def figure_stem(output) -> Path:
    """The file stem of -o, checked before any work."""
    p = Path(output)
    p = p.with_suffix("") if p.suffix.lower() in (".png", ".pdf") else p
    if p.is_dir():
        raise InputError("-o", f"{output} is a directory; give a file stem such as {Path(output) / 'figure'}")
    if p.parent and not p.parent.exists():
        raise InputError("-o", f"directory {p.parent} does not exist")
    return p


def file_kind(path) -> str:
    """"plain", "set" or "drive": the kind of the file a figure is drawn from (not an ankle-jax file: "plain",
    whose reader says what is wrong)."""
    from ankle_jax.store import dataset as store

    return (store.kind(path) or "plain").split("-")[0]


_KIND_NAMES = {"plain": "plain cube", "set": "gait-set cube", "drive": "drive file"}


def save_figure(fig, stem: Path):
    from ankle_jax.present import plots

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
    """Feasible region over two cube axes; infeasible cells shaded by the binding constraint (a plain cube;
    a gait-set cube's is ``plot binding``)."""
    kind = file_kind(cube_path)
    if kind != "plain":
        raise InputError("cube", f"{cube_path} is a {_KIND_NAMES[kind]}: the feasible region over two axes is a "
                                 "plain cube's figure" + (" (a set cube's is ankle-jax plot binding)" if kind == "set"
                                                          else " (ankle-jax report draws a drive file's figures)"))
    stem = figure_stem(output)
    with cube_mod.open(cube_path) as c:
        sl = workflows.feasibility_slice(c, x, y, objective, workflows.parse_fix(fix))
        title = f"{c.topology.upper().replace('_', '+')} feasible region"
    from ankle_jax.present import plots

    save_figure(plots.feasibility(sl, title=title), stem)


@plot_group.command("pareto")
@click.argument("cube_path", type=click.Path())
@click.option("--objectives", default=None,
              help="2 to 4 objectives (NAME or NAME:min/max); uses the stored 'pareto' group when it matches "
                   f"[default: {','.join(workflows.DEFAULT_OBJECTIVES)}; a gait-set cube "
                   f"{','.join(workflows.SET_DEFAULT_OBJECTIVES)}; the energy without regeneration on a cube "
                   "swept without it; a drive file energy against actuator mass, "
                   "the day's over a gait set].")
@output_option
@flags(CUBE_FLAGS)
def pareto_plot_cmd(cube_path, objectives, output):
    """Pareto front (2-D) or its pairwise projections (3-4 objectives), of any file's feasible designs
    (a set cube's: feasible in every condition; a drive file's: of its stored optima, or of every spring
    design where it kept each (drive, stage ratio)'s energy–mass front)."""
    stem = figure_stem(output)
    names, senses, values = workflows.front_values(cube_path, objectives)
    kind = file_kind(cube_path)
    from ankle_jax.store import dataset as store

    if kind == "drive":
        front = store.meta(cube_path).get("keep") == "front"  # every spring design, or one per (drive, ratio)
        title = f"Pareto front of {'every drive and spring design' if front else 'the stored drive optima'}"
    elif kind == "set":  # the coordinates only
        topology = store.open_dataset(cube_path, variables=[]).attrs["topology"]
        title = f"{topology.upper().replace('_', '+')} Pareto front (every condition)"
    else:
        with cube_mod.open(cube_path) as c:
            title = f"{c.topology.upper().replace('_', '+')} Pareto front"
    from ankle_jax.present import plots

    save_figure(plots.pareto_front(values, names, senses=senses, title=f"{title}, {len(values)} designs"), stem)


@plot_group.command("binding")
@click.argument("cube_path", type=click.Path())
@click.option("--x", "x", default=None, help="Horizontal axis (a stored axis of the set cube) [default: n].")
@click.option("--y", "y", default=None, help="Vertical axis (default: the next stored axis).")
@click.option("--fix", multiple=True, help="AXIS=VALUE: hold a stored dimension (motor included) at its nearest value "
                                           "(repeatable); default: the day's best design.")
@output_option
@flags({"x": "--x", "y": "--y", "fix": "--fix"})
def binding_cmd(cube_path, x, y, fix, output):
    """Which condition binds: a set cube's grid shaded by the binding condition (designs feasible all day
    outlined); a drive file over a gait set, the feasible designs' binding condition counted per drive."""
    from ankle_jax.present import plots

    stem = figure_stem(output)
    kind = file_kind(cube_path)
    if kind == "drive":
        given = next((flag for flag, v in (("--x", x), ("--y", y), ("--fix", fix)) if v), None)
        if given:
            raise InputError(given, "does not apply to a drive file (its binding figure counts per drive)")
        return save_figure(plots.binding_counts(workflows.drive_binding(cube_path)), stem)
    if kind != "set":
        raise InputError("cube", f"{cube_path} is not a gait-set cube (ankle-jax sweep CONFIG --gait-set SET)")
    from ankle_jax.store import dataset as store

    fixed = workflows.parse_fix(fix)  # binding_map checks each (a motor of the cube, a number)
    save_figure(plots.binding_map(store.open_dataset(cube_path), x or "n", y, fix=fixed), stem)


COMMANDS = (plot_group,)

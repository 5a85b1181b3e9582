"""``ankle-jax report``: every figure of a cube, set cube or drive file plus one self-contained HTML page."""

from __future__ import annotations

import click

from ankle_jax import workflows
from ankle_jax.cli._options import flags, phase

#: what each kind's page holds, for the progress line
_WHAT = {"set": "gait set: best for the day, robustness, front, figures",
         "drive": "drive file: what was swept, best, front, curves"}


@click.command("report")
@click.argument("cube_path", type=click.Path())
@click.option("-o", "--output", "outdir", type=click.Path(), required=True, help="Directory for the figures and HTML.")
@click.option("--objectives", default=None,
              help="Objectives of the Pareto front [default: " + ",".join(workflows.DEFAULT_OBJECTIVES)
                   + " (E_elec_noregen_J on a cube swept without regeneration); for a drive file energy against "
                     "actuator mass, the day's over a gait set].")
@click.option("--top", type=click.IntRange(min=1), default=None,
              help="Best designs listed per motor (for a drive file: the best drives listed) [default: 5].")
@flags({"outdir": "-o", "objectives": "--objectives", "top": "--top"})
def report_cmd(cube_path, outdir, objectives, top):
    """All figures of a cube plus a self-contained HTML page (best designs, Pareto table, figures).

    A gait-set cube gets the day's report: best for the day next to best for natural walking,
    robustness tables, the set's Pareto front, per-condition overlays and the binding-condition map.
    A drive file (``ankle-jax drives SPEC -o FILE.h5``, over one gait or a gait set) gets its own:
    what was swept, the answers of ``best``, the front of ``pareto``, over a set the binding map,
    and the stride curves of the recommended design."""
    from ankle_jax.present import report_html
    from ankle_jax.store import dataset as store

    kind = (store.kind(cube_path) or "plain").split("-")[0]
    with phase(f"report: {cube_path} ({_WHAT.get(kind, 'best designs, Pareto front, figures')})"):
        out = report_html.report(cube_path, outdir, objectives=objectives, top=top)
    click.echo(f"wrote {out.html} and {len(out.files) - 1} figure files")


COMMANDS = (report_cmd,)

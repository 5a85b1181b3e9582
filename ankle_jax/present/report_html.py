"""A file's report: its figures (PNG + PDF) and one self-contained HTML page, for every kind a sweep
writes. ``report(path, outdir)`` reads the file's kind; the sections follow what it holds:

plain cube   the recommendation of ``best_designs`` (the text of ``ankle-jax best``), the distinct
             best feasible designs per motor (float64 re-scored, limit and edge flags), the exact
             Pareto front (the stored 'pareto' group when it matches), the refined designs, and the
             figures: the feasibility region, the front, Figs. 2–4 of the best design of the
             smallest motor with a feasible design (``workflows.report_contents``);
set cube     the conditions of the day, the day's best beside the best for one condition only with
             each one's robustness table (every condition rechecked in float64) and what the
             latter costs on the day, the set's front (feasible in every condition), the design in
             every condition and the binding-condition map (``workflows.set_answers``);
drive file   what was swept (catalog rows, axes, model options, body mass, units; over a set the
             conditions), ``best``'s answers, ``pareto``'s front, over a set the binding map, the
             float64 stride curves of the recommended design, and the least overloaded designs
             where nothing is feasible (``workflows.drive_report_contents``).

The page skeleton, the conditions table, tables (headers from the quantity registry) and the
figures are written once here. The page links only to files written into the output directory
(relative names), so the directory can be moved.
"""

from __future__ import annotations

import datetime as _dt
import html
import math
from pathlib import Path
from typing import NamedTuple

import numpy as np

from ankle_jax.physics import gaitset as gaitset_mod
from ankle_jax.physics import model
from ankle_jax.present import plots
from ankle_jax import quantities, workflows
from ankle_jax.errors import InputError
from ankle_jax.workflows import flag_text, report_contents


class ReportFiles(NamedTuple):
    """The page and every file ``report`` wrote."""

    html: Path
    files: list[Path]


def _fmt(v) -> str:
    if isinstance(v, (bool, np.bool_)):
        return "yes" if v else "no"
    if isinstance(v, str):
        return html.escape(v)
    v = float(v)
    if math.isinf(v):
        return "rigid" if v > 0 else "-inf"
    return "–" if math.isnan(v) else f"{v:.4g}"


#: headers of the columns the registry does not name
_LABELS = {"kg_more": "mass above the next lighter point [kg]",
           "Wh_day_per_kg": "energy it saves per kg added [Wh/day per kg]",
           "J_stride_per_kg": "energy it saves per kg added [J per stride per kg]",
           "drive": "drive (motor + gearbox)", "drive_name": "catalog name (maker, part, description, ratio)",
           "answer": "answer", "#": "#", "feasible": "feasible (float64)",
           "E_day_Wh": "electrical energy per day [Wh]", "binding": "binding condition (limit)",
           "worst_ratio": "largest limit ratio", "binding_constraint": "binding limit",
           "binding_condition": "binding condition", "condition": "condition", "total": "all conditions",
           "motor": "motor", "weight": "weight [strides/day]", "stride_time": "stride time [s]", "source": "gait",
           "mass": "body mass [kg]", "E_elec_day_J": "electrical energy on the day [J/day]",
           "E_elec_noregen_day_J": "electrical energy on the day, no regeneration [J/day]", "flags": "flags",
           "objective": "objective", "start_objective": "objective at the grid start", "improvement": "improvement"}


def _head(name: str) -> str:
    """A column's header: the registry's 'label symbol [unit]' (units on their own line)."""
    text = _LABELS.get(name) or quantities.axis_label(name)
    return html.escape(text).replace(" [", "<br>[")


#: columns of words, not numbers, and the class that left-aligns them wide enough to read
_TEXT_COLS = {"drive_name": "name", "flags": "flags"}
#: the columns that say which design a row is: its flags follow them, read with them (not scrolled off the end)
_DESIGN_COLS = {"#", "answer", "motor", "drive", "drive_name", "stage_ratio", "n", "k_s", "k_p", "theta_eq_deg"}


def _table_html(rows: list[dict], cols: list[str], cls: str = "", header=_head, marked=None) -> str:
    """A table of ``rows`` (dicts) on ``cols``, each header by ``header(name)`` (HTML), each value by ``_fmt``;
    the rows where ``marked(row)`` holds get the class 'bind'; a 'flags' column follows the design's columns."""
    if "flags" in cols:
        cols = [c for c in cols if c != "flags"]
        at = max((i + 1 for i, c in enumerate(cols) if c in _DESIGN_COLS), default=0)
        cols = [*cols[:at], "flags", *cols[at:]]
    head = "".join(f"<th>{header(c)}</th>" for c in cols)
    body = "".join(("<tr class=\"bind\">" if marked is not None and marked(r) else "<tr>")
                   + "".join((f"<td class=\"{_TEXT_COLS[c]}\">" if c in _TEXT_COLS else "<td>")
                             + f"{_fmt(r.get(c, float('nan')))}</td>" for c in cols) + "</tr>" for r in rows)
    # in a scrolling box: a wide table (many conditions, long drive names) scrolls, the page keeps its width
    return (f"<div class=\"scroll\"><table{f' class={cls!r}' if cls else ''}><thead><tr>{head}</tr></thead>"
            f"<tbody>{body}</tbody></table></div>")


#: the reports' one style sheet (no external resources)
_CSS = """body{font-family:sans-serif;max-width:1100px;margin:2em auto;padding:0 1em}
table{border-collapse:collapse;font-size:0.8em;margin:0.5em 0;max-width:100%}td,th{border:1px solid #ccc;
padding:2px 4px;text-align:right}th{font-weight:600;vertical-align:bottom}
table.facts td,table.facts th{text-align:left;vertical-align:top}tr.bind{background:#fde0dc}
p.recommendation{background:#eef5ee;border-left:4px solid #4a8a4a;padding:0.6em 1em}
p.notice{background:#fdf1dc;border-left:4px solid #c58a1a;padding:0.6em 1em}
figure{margin:1.5em 0}img{max-width:100%}figcaption{font-size:0.9em;color:#444}div.scroll{overflow-x:auto}
td.name{text-align:left;min-width:18em}td.flags{text-align:left;min-width:9em}"""


def _generated() -> str:
    return _dt.datetime.now(_dt.timezone.utc).strftime('%Y-%m-%d %H:%M UTC')


def _figures_html(figs) -> str:
    """Each (caption, png name, pdf name[, width in CSS px]) as a figure: the PNG shown (at most that
    wide), the PDF linked (names relative)."""
    def img(f):
        width = f' style="width:{int(f[3])}px"' if len(f) > 3 else ""
        return f'<img src="{f[1]}" alt="{html.escape(f[0])}"{width}>'
    return "".join(f'<figure>{img(f)}<figcaption>{html.escape(f[0])} (<a href="{f[2]}">PDF</a>)</figcaption></figure>'
                   for f in figs)


class _Figures:
    """The files of one page: each figure saved as PNG + PDF into ``out`` (every path kept in ``files``),
    then the page."""

    def __init__(self, out: Path):
        self.out, self.files = out, []

    def add(self, fig, stem: str, caption: str, *, sized: bool = True) -> tuple:
        """Save ``fig`` as ``stem``.png/.pdf: (caption, png, pdf[, width]) for ``_figures_html``; ``sized``: shown
        at 100 dpi, the figure's own size (the PNG's IHDR width)."""
        paths = plots.save(fig, self.out / stem)
        self.files.extend(paths)
        if not sized:
            return caption, paths[0].name, paths[1].name
        width = int.from_bytes(paths[0].read_bytes()[16:20], "big")
        return caption, paths[0].name, paths[1].name, width * 100 / plots.STYLE["savefig.dpi"]

    def page(self, title: str, body: str) -> ReportFiles:
        """``out``/index.html: ``body`` (HTML) in the reports' page, written whole or not at all."""
        page = f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>{html.escape(title)}</title>
<style>{_CSS}</style>
</head><body>
{body}
</body></html>
"""
        page_path, tmp = self.out / "index.html", self.out / ".index.html.tmp"
        tmp.write_text(page, encoding="utf-8")
        tmp.replace(page_path)
        return ReportFiles(page_path, [*self.files, page_path])


def _conditions_html(rows: list[dict]) -> str:
    """The conditions of a day: name, weight (strides/day), stride time (s), gait and body mass (kg) each."""
    head = {"condition": "condition", "weight": "weight<br>[strides/day]", "stride_time": "stride time<br>[s]",
            "source": "gait", "mass": "body mass<br>[kg]"}
    return "<h3>Conditions of the day</h3>" + _table_html(rows, list(head), "facts", header=lambda c: head[c])


def check_outdir(outdir: str | Path) -> Path:
    """A report's folder, checked before any work: an existing folder, or a new one in an existing
    folder (only the last level is created, so that a typo in the path creates nothing)."""
    out = Path(outdir)
    if out.exists() and not out.is_dir():
        raise InputError("outdir", f"{out} exists and is not a directory")
    if not out.exists() and not out.parent.is_dir():
        raise InputError("outdir", f"directory {out.parent} does not exist (only the report's own folder is created)")
    return out



def report(cube_path: str | Path, outdir: str | Path, *, objectives: str | None = None, top: int | None = None,
           condition: str | None = None) -> ReportFiles:
    """Write a file's figures (PNG + PDF) and ``index.html`` into ``outdir`` (``check_outdir``), the
    sections as the file's kind asks (module docstring).

    ``objectives``: the Pareto front's (default "E_elec_J,P_elec_peak_W"; for a drive file
    ``workflows.default_objectives``); ``top``: the designs listed per motor (for the day on a set cube),
    the drives listed for a drive file (default 5); ``condition``: a set cube's condition compared with the day (default
    ``best_for_set``'s). A flag that does not apply to the file's kind is refused."""
    from ankle_jax.store import dataset as store

    out = check_outdir(outdir)
    kind = (store.kind(cube_path) if Path(cube_path).is_file() else None) or "plain"
    given = {"objectives": objectives, "top": top, "condition": condition}
    allowed = {"set": ("condition", "top"), "drive": ("objectives", "top")}.get(kind.split("-")[0], ("objectives", "top"))
    for name, value in given.items():
        if value is not None and name not in allowed:
            what = {"set": "a gait-set cube's report (its front is on the day's energy and the worst "
                           "condition's peak power)"}.get(kind.split("-")[0], f"the report of a {kind.split('-')[0]} file")
            raise InputError(name, f"does not apply to {what}")
    if kind in ("set", "set-1"):
        return _set_report(cube_path, out, condition, 5 if top is None else top)
    if kind in ("drive", "drive-1"):
        return _drive_report(cube_path, out, objectives=objectives, top=5 if top is None else top)
    return _plain_report(cube_path, out, objectives=objectives, top=5 if top is None else top)


# ---------------------------------------------------------------------------------------------
# a plain cube

def _plain_report(cube_path, out: Path, *, objectives: str | None, top: int) -> ReportFiles:
    rc = report_contents(cube_path, objectives=objectives, top=top)
    best, names, senses, table, sl = rc.best, rc.objectives, rc.senses, rc.front, rc.feasibility
    gait, catalog, options, topology, axes = rc.gait, rc.catalog, rc.options, rc.topology, rc.axes
    objective, background = best.objective, rc.background
    out.mkdir(exist_ok=True)
    saved = _Figures(out)
    figs = []  # (title, png name, pdf name)
    label = topology.upper().replace("_", "+")

    def add(fig, stem, caption):
        figs.append(saved.add(fig, stem, caption, sized=False))

    x, y = sl["x"], sl["y"]
    add(plots.feasibility(sl, title=f"{label} feasible region"), "feasibility",
        f"Feasible region over {plots.axis_text(x)} × {plots.axis_text(y)} "
        f"({', '.join(map(plots.axis_text, sl['minimized_over'])) or 'no other axes'} minimized over); "
        "infeasible cells shaded by the binding constraint"
        + ("; ★ the optimum." if np.isfinite(sl["best"]).any() else " of their least overloaded design: "
                                                                     "nothing is feasible."))
    if table is not None:
        values = np.stack([np.asarray(table[o], dtype=np.float64) for o in names], axis=1)
        add(plots.pareto_front(values, names, senses=senses, background=background,
                               title=f"{label} Pareto front, {len(values)} designs"), "pareto",
            "Exact Pareto front of the feasible designs (grey: a sample of all feasible designs).")
    motor_name = best.smallest_feasible_motor
    # the figures show the smallest motor's best design, or the least overloaded where none is feasible
    r = best.motors[motor_name][0] if motor_name is not None else best.closest[0]
    motor_name = motor_name or r["motor"]
    params = {k: r[k] for k in model.PARAM_OF}
    design = model.Design.from_axes(params)
    motor = catalog[motor_name]
    title = plots.design_title(topology, motor_name, params)
    which = "best" if best.smallest_feasible_motor else "least overloaded"
    add(plots.power_flows(design, motor, gait, options, title=title), "power",
        f"Fig. 2: power flows of the {which} design ({title}).")
    add(plots.efficiency_map(design, motor, gait, options, title=title), "efficiency",
        "Fig. 3: motor efficiency map with the operating points with and without drivetrain inertia.")
    add(plots.torque_angle(design, motor, gait, options, topology=topology, title=title), "torque_angle",
        "Fig. 4: torque-angle characteristic with the spring characteristic.")

    design_cols = list(model.PARAM_OF)
    metric_cols = ["E_elec_J", "E_elec_noregen_J", "actuator_mass_kg", "E_mech_abs_J", "P_elec_peak_W",
                   "P_mech_peak_W", "rms_torque_ratio", "speed_ratio", "peak_current_ratio", "voltage_ratio",
                   "reflected_inertia_kgm2", "mean_motor_efficiency"]
    sections = []
    for m, rows in best.motors.items():
        flag = " (smallest motor with a feasible design)" if m == motor_name else ""
        rows = [{"#": i, **r, "flags": flag_text(r) or "–"} for i, r in enumerate(rows, 1)]
        sections.append(f"<h3>{html.escape(m)}{flag}</h3>" + (_table_html(rows, ["#", *design_cols, *metric_cols,
                                                                                   "flags"], "best")
                                                                if rows else f"<p>{html.escape(best.none_found())}</p>"))
    if best.closest:
        sections.append("<h3>None feasible: the least overloaded designs</h3>" + _table_html(
            [{"#": i, **r, "flags": f"{r['binding_constraint']} {r['worst_ratio']:.3g}x"}
             for i, r in enumerate(best.closest, 1)], ["#", "motor", *design_cols, *metric_cols, "flags"], "best"))
    if table is None:
        front_html = "<p>No design is feasible, so there is no Pareto front of feasible designs.</p>"
    else:
        count = len(table["flat_index"])
        order = np.argsort(np.asarray(table[names[0]], dtype=np.float64), kind="stable")
        prow = [{k: (table[k][i]) for k in table} for i in order]
        what = ", ".join(f"{s} {quantities.axis_label(o)}" for o, s in zip(names, senses))  # the registry's words
        prow, cols, priced = _priced(prow, ['motor', *design_cols, *[o for o in names if o not in design_cols]], False)
        front_html = f"""<h2>Pareto front ({quantities.count(count, 'design')}; {html.escape(what)})</h2>
{"<p>What each kg buys: every point's mass above the next lighter point, and the energy that saves per kg added.</p>"
 if priced else ""}<details{' open' if count <= 50 else ''}><summary>{quantities.count(count, 'row')}, sorted by
{html.escape(quantities.axis_label(names[0]))}</summary>
{_table_html(prow, cols)}
</details>"""
    refined = ""
    if best.refined:
        refined = "<h2>Refined designs</h2>" + _table_html(best.refined, ["motor", *design_cols, "objective",
                                                                            "start_objective", "improvement"])
    body = f"""<h1>ankle-jax design report</h1>
<p class="recommendation"><strong>Recommendation:</strong> {html.escape(best.recommendation)}</p>
<p>Cube <code>{html.escape(Path(cube_path).name)}</code>: topology {html.escape(label)}, {best.cells} cells
{'' if best.complete else '(INCOMPLETE) '}over {html.escape(', '.join(f'{k} ({v})' for k, v in axes.items()))};
gait {html.escape(str(gait.source))} ({gait.mass:g} kg, {gait.harmonics} harmonics, {gait.samples} samples);
objective {html.escape(objective)}, regeneration {'on' if best.regen else 'off'}.
Actuator mass: {html.escape(best.mass_note or "the motor's mass_kg from the motor TOML and the springs'")}.
Generated {_generated()}.</p>
<h2>Best feasible designs per motor (float64 re-scored, distinct)</h2>
<p>Distinct designs: a design within one grid step, on every axis, of a better one is not listed
(the same design at the grid's resolution). Flags: a constraint ratio ≥ 0.995 (at that motor
limit), a value at the first or last value of a grid axis (the optimum may lie beyond the grid).</p>
{''.join(sections)}
{refined}
{front_html}
<h2>Figures</h2>
{_figures_html(figs)}"""
    return saved.page(f"ankle-jax report: {Path(cube_path).name}", body)


# ---------------------------------------------------------------------------------------------
# a gait-set cube

def _robustness_html(res: gaitset_mod.SetMetrics, regen: bool = True) -> str:
    """One row per condition: its weight, energy per stride and on the day (without regeneration where
    ``regen`` is off), constraint ratios, feasibility (the binding condition's row marked)."""
    cols = ["condition", "weight", *res.energy_columns(regen), *quantities.CONSTRAINTS, "feasible"]
    return _table_html(res.table(regen=regen), cols, marked=lambda r: r["condition"] == res.binding_condition)


def _set_report(path, out: Path, condition: str | None, top: int) -> ReportFiles:
    a = workflows.set_answers(path, condition, top)
    b, gs, topology = a.best, a.gait_set, a.topology
    noregen = "" if a.regen else " without regeneration"
    out.mkdir(exist_ok=True)  # after the checks: a refused report creates nothing
    saved = _Figures(out)

    def title(row):
        return plots.design_title(topology, row["motor"], row)

    labels = {k: v[0].upper() + v[1:] for k, v in b.labels.items()}
    sections = []
    for key, row in a.rows():
        if row is None:
            sections.append(f"<h2>{html.escape(labels[key])}</h2><p>"
                            + ("No stored design is feasible in every condition." if key == "day" else
                               "No stored design qualifies.") + "</p>")
            continue
        res = a.results[key]
        value = f"{workflows.set_by_value(b.objective, row[b.objective])} (stored), " if key == "least" else ""
        sections.append(
            f"<h2>{html.escape(labels[key])}</h2><p>{html.escape(title(row))}: {html.escape(value)}"
            f"{a.day_J(res):.5g} J/day = {a.day_J(res) / gaitset_mod.J_PER_WH:.4g} Wh/day{noregen}, battery "
            f"{1000 * res.battery_mass_kg(regen=a.regen):.4g} g ({gaitset_mod.DEFAULT_SPECIFIC_ENERGY_WH_PER_KG:g} "
            "Wh/kg cells); "
            + (f"actuator {row['actuator_mass_day_kg']:.4g} kg for the day, system {row['system_mass_kg']:.4g} kg "
               "(stored); " if "actuator_mass_day_kg" in row else "") +
            f"feasible in every condition: <b>{'yes' if res.feasible else 'no'}</b>; binding "
            f"{html.escape(res.binding_condition)} ({html.escape(res.binding_constraint)}). Rechecked in float64.</p>"
            + _robustness_html(res, a.regen))
    if b.day is not None and b.only is not None:
        only = a.results["only"]
        d = a.day_J(only) - a.day_J(a.results["day"])
        sections.append(f"<p>Designing for {html.escape(b.condition)} only costs {d:+.4g} J/day on the day.</p>"
                        if only.feasible else
                        f"<p>The best design for {html.escape(b.condition)} only is not feasible in every "
                        f"condition (binding {html.escape(only.binding_condition)}), whatever it saves "
                        f"({d:+.4g} J/day).</p>")
    listed = {m: rows for m, rows in (a.designs or {}).items() if rows}
    if listed:
        day = a.day_energy
        over = b.day is None  # nothing feasible all day: the least overloaded designs
        ranked = [a.by] if workflows.of_conditions(a.by) else []  # what the rows are ranked by, where not below
        cols = ["#", *[c for c in model.free_axes(topology) if c in next(iter(listed.values()))[0]], *ranked, day,
                "E_day_Wh", "actuator_mass_day_kg", "system_mass_kg", *(["worst_ratio"] if over else []), "binding",
                "flags"]
        tables = "".join(
            f"<h3>{html.escape(m)}</h3>" + _table_html(
                [{**r, "#": i, "E_day_Wh": r[day] / gaitset_mod.J_PER_WH,
                  "binding": f"{r['binding_condition']} ({r['binding_constraint']})",
                  "flags": "; ".join(workflows.limit_edge_words(r)) or "–"} for i, r in enumerate(rows, 1)], cols, "best")
            for m, rows in listed.items())
        sections.append(("<h2>Least overloaded distinct designs, per motor</h2><p>No design is feasible in every "
                         "condition: these have the smallest largest constraint ratio over every condition"
                         if over else
                         "<h2>Best distinct designs for the day, per motor</h2><p>Each feasible in every condition")
                        + ", rechecked in float64 there; a design within one grid step on every axis of a better one "
                        "is not listed (as <code>ankle-jax best</code>). Actuator mass: "
                        + html.escape(a.mass_note or "the motor's mass_kg from the motor TOML and the springs'")
                        + ".</p>" + tables)
    ds = a.dataset
    names = workflows.default_objectives(path).split(",")
    front = workflows.set_pareto_front(ds, names) if ds["feasible_all"].values.any() else []
    if front:
        rows, cols, _ = _priced(front[:40], [c for c in ("motor", *model.free_axes(topology)) if c in front[0]]
                                + names + ["binding_condition"], True)
        sections.append("<h2>Pareto front (feasible in every condition)</h2>" + _table_html(rows, cols, "front"))
    figs = []
    shown = next((row for key, row in a.rows() if row is not None), None)
    if shown is not None:
        fig = plots.condition_overlay(workflows.set_row_design(shown), a.catalog[shown["motor"]], gs, a.options,
                                      title=title(shown))
        figs.append(saved.add(fig, "conditions", "The design in every condition: electrical power and "
                                                 "torque-angle"))
    axes = [d for d in ds["E_elec_weighted_J"].dims if d != "drive"]
    if len(axes) >= 2:
        figs.append(saved.add(plots.binding_map(ds, axes[0], axes[1]), "binding", "Binding condition over the grid"))
    conds = [{"condition": c.name, "weight": c.weight, "stride_time": c.gait.stride_time, "source": c.gait.source,
              "mass": c.gait.mass} for c in gs.conditions]
    body = f"""<h1>{html.escape(topology)} over the gait set {html.escape(gs.source)}</h1>
<p class="recommendation"><strong>Recommendation:</strong> {html.escape(a.recommendation)}</p>
<p>Set cube <code>{html.escape(Path(path).name)}</code>; {len(gs)} conditions, {sum(gs.weights):g} strides/day;
objective: {html.escape(workflows.set_by_words(b.objective))} ({html.escape(a.objective)}); a design is feasible
iff feasible in every condition. Generated
{_generated()}.</p>
{_conditions_html(conds)}
{''.join(sections)}
<h2>Figures</h2>
{_figures_html(figs)}"""
    return saved.page(f"ankle-jax gait-set report: {Path(path).name}", body)


# ---------------------------------------------------------------------------------------------
# a drive file

_DESIGN = ["drive", "stage_ratio", "n", "k_s", "k_p", "theta_eq_deg"]


def _named(rows: list[dict], cols: list[str]) -> list[str]:
    """``cols`` with the drives' names in words after their keys, where the rows have names other than the keys
    (catalog drives; a paper motor's name is its key)."""
    if not any(r.get("drive_name", r.get("drive")) != r.get("drive") for r in rows):
        return cols
    at = cols.index("drive") + 1
    return [*cols[:at], "drive_name", *cols[at:]]
_ANSWERS = {"lowest_energy": "lowest energy", "lightest": "lightest feasible", "lightest_under": "lightest under the cap",
            "least_system_mass": "least system mass (actuator + the day's battery)"}


def _design(r: dict) -> str:
    ks = "rigid" if math.isinf(r["k_s"]) else f"{r['k_s']:.4g} N·m/rad"
    return (f"{r['drive']} at stage ratio {r['stage_ratio']:.4g} (n = {r['n']:.4g}), k_s = {ks}, "
            f"k_p = {r['k_p']:.4g} N·m/rad, θ_eq = {r['theta_eq_deg']:+.3g}°")


def _row(r: dict, many: bool, **extra) -> dict:
    """A drive_best row for a table: over a set the day's actuator mass and energy in Wh beside it."""
    out = {**r, **extra, "feasible": bool(r["feasible"]), "flags": "; ".join(workflows.drive_flags(r)) or "–"}
    if many:
        out |= {"actuator_mass_day_kg": r["actuator_mass_kg"], "E_day_Wh": r["E_elec_weighted_J"] / gaitset_mod.J_PER_WH,
                "binding": f"{r['binding_condition']} ({r['binding_constraint']})"}
    return out


def _metric_cols(many: bool) -> list[str]:
    if many:
        return ["E_elec_weighted_J", "E_day_Wh", "actuator_mass_day_kg", "system_mass_kg", "winding_temperature_C",
                "binding", "feasible", "flags"]
    return ["E_elec_J", "actuator_mass_kg", "P_elec_peak_W", "winding_temperature_C", "feasible", "flags"]


def _axis(v: np.ndarray) -> str:
    v = np.asarray(v, np.float64)
    shown = ", ".join(_fmt(x) for x in v) if len(v) <= 8 else f"{_fmt(v[0])} … {_fmt(v[-1])}"
    return f"{quantities.count(len(v), 'value')}: {shown}"


def _swept_html(rc) -> str:
    s = rc.swept
    o = s["options"]
    cap = "none" if math.isinf(s["max_energy_J"]) else f"{s['max_energy_J']:g} {s['energy_unit']}"
    kept = {"front": f"{s['stored']}, exact, up to {s['front_size']} points",
            "all": "every design (nothing reduced)"}.get(s["keep"], f"{s['stored']} by its objective")
    mass = ", ".join(f"{m:g}" for m in s["body_mass_kg"])
    facts = [
        ("catalog", f"{s['catalog']}: {s['drives']} drives from {s['motors']} motors and {s['gearboxes']} gearboxes "
                    f"({s['selection']})"),
        *((("gear ratio n", _axis(s["stage_ratio"]) + " (an ideal gearbox: r_g = 1)"),
           ("actuator mass", s["actuator_mass"] or "motor mass_kg from the motor TOML + springs"))
          if s.get("paper") else (("stage ratio r_s", _axis(s["stage_ratio"]) + " (n = gearbox ratio × r_s)"),)),
        *((f"spring axis {quantities.axis_label(k)}", _axis(v)) for k, v in s["springs"].items()),
        ("spring configurations", f"{s['configs']} (the product of the spring axes)"),
        ("sweep pass", f"objective {s['objective']}, energy cap {cap}, final-stage efficiency "
                       f"{s['stage_efficiency']:g}; kept: {kept}"),
        ("model options", ", ".join(f"{k} = {v}" for k, v in o.items())),
        ("gait", f"gait set {s['gait_set']} ({quantities.count(len(rc.conditions), 'condition')}, below)" if rc.many else s["gait"]),
        ("body mass", f"{mass} kg"),
        ("units", f"energy in {s['energy_unit']}{' (and Wh per day)' if rc.many else ''}, masses in kg, "
                  "stiffness in N·m/rad, angles in degrees, torque in N·m; every value re-evaluated in float64"),
    ]
    out = "<h2>What was swept</h2><table class=\"facts\"><tbody>" + "".join(
        f"<tr><th>{html.escape(k)}</th><td>{html.escape(str(v))}</td></tr>" for k, v in facts) + "</tbody></table>"
    if rc.many:
        out += _conditions_html([{"condition": c["name"], **c} for c in rc.conditions])
    return out


def _answers_html(rc) -> str:
    b = rc.best
    rows = [_row(r, rc.many, answer=_ANSWERS.get(k, k)) for k, r in b.answers.items() if r is not None]
    cols = ["answer", *_DESIGN, *_metric_cols(rc.many)]
    per = "all day (feasible in every condition)" if rc.many else "feasible"
    out = (f"<h2>Answers (best)</h2><p>{b.feasible_cells} feasible stored cells of {b.drives} {b.axes[0]} × "
           f"{b.stage_ratios} {b.axes[1]}; each answer is the stored design that is best {per}, re-evaluated in "
           f"float64 (as <code>ankle-jax best</code>).</p>" + _table_html(rows, _named(rows, cols), "answers"))
    ranked = [_row(r, rc.many, **{"#": i}) for i, r in enumerate(b.rows, 1)]
    by = quantities.get("E_elec_weighted_J" if rc.many else "E_elec_J").label if b.by == "E_elec_J" else \
        quantities.axis_label(b.by)  # drive_best's energy is the day's over a set
    out += (f"<h3>The best {quantities.count(len(ranked), 'drive')} by {html.escape(by)}</h3>"
            "<p>Each drive's best stored design.</p>"
            + _table_html(ranked, _named(ranked, ["#", *_DESIGN, *([b.by] if workflows.of_conditions(b.by) else []),
                                                  *_metric_cols(rc.many)])))
    return out


def _priced(rows: list[dict], cols: list[str], day: bool) -> tuple[list[dict], list[str], bool]:
    """A front's rows and columns with what each step's kg buys (``workflows.kg_prices``: the mass above
    the next lighter point, and the energy that saves per kg, in Wh/day over a day), where it is priced."""
    if not any(math.isfinite(r.get("energy_saved_per_kg", math.nan)) for r in rows):
        return rows, cols, False
    price = "Wh_day_per_kg" if day else "J_stride_per_kg"
    rows = [{**r, price: r["energy_saved_per_kg"] / (gaitset_mod.J_PER_WH if day else 1.0)} for r in rows]
    return rows, [*cols, "kg_more", price], True


def _front_html(rc, figure: tuple | None) -> str:
    f = rc.front
    names = list(rc.objectives)
    what = ", ".join(f"{s} {quantities.axis_label(o)}" for o, s in zip(names, rc.senses))
    count = len(f["designs"])
    rows, cols, priced = _priced(f["designs"], [*_DESIGN, *[n for n in names if n not in _DESIGN]], rc.many)
    return (f"<h2>Pareto front ({quantities.count(count, 'design')}; {html.escape(what)})</h2>"
            f"<p>The exact front of the {f['feasible_cells']} feasible stored cells"
            + (f" ({f['stored']}: on those two objectives the exact front of every spring design)"
               if f["kept"] == "front" else f" ({f['stored']})" if f["kept"] == "all" else
               f" ({f['stored']}, not every spring design)")
            + ", as <code>ankle-jax pareto</code>."
            + (" What each kg buys: every point's mass above the next lighter point, and the energy that saves per "
               "kg added." if priced else "") + f"</p>{_figures_html([figure]) if figure else ''}"
            f"<details{' open' if count <= 50 else ''}><summary>{quantities.count(count, 'row')}, sorted by "
            f"{html.escape(quantities.axis_label(names[0]))}</summary>"
            f"{_table_html(rows, _named(rows, cols), 'front')}</details>")


def _binding_html(rc, figure) -> str:
    b = rc.binding
    conds = b["conditions"]
    rows = [{"drive": "all feasible cells", **dict(zip(conds, b["total"])), "total": sum(b["total"])}]
    rows += [{"drive": d, **dict(zip(conds, c)), "total": sum(c)} for d, c in b["per_drive"]]
    more = b["drives_with_feasible"] - len(b["per_drive"])
    head = {"drive": _head("drive"), **{c: html.escape(c) for c in conds}, "total": "all<br>conditions"}
    return ("<h2>Binding map</h2><p>Which condition binds (holds the largest constraint ratio) for the feasible "
            "stored designs: counts of the feasible cells per condition, in all and per drive (the drives with "
            f"the most feasible cells first{f'; {more} more not listed' if more > 0 else ''}).</p>"
            + (_figures_html([figure]) if figure else "")
            + _table_html(rows, list(head), "binding", header=lambda c: head[c]))


def _closest_html(rc) -> str:
    where = "in every condition" if rc.many else "within every limit"
    cols = [*_DESIGN, "worst_ratio", "binding_constraint", *(["binding_condition"] if rc.many else []),
            *(["E_elec_weighted_J", "actuator_mass_day_kg"] if rc.many else ["E_elec_J", "actuator_mass_kg"])]
    rows = [{**r, "actuator_mass_day_kg": r["actuator_mass_kg"]} for r in rc.closest]
    stores = "stores every design, none of them feasible" if rc.swept["keep"] == "all" else "keeps only feasible optima"
    return (f"<h2>Nothing is feasible</h2><p class=\"notice\">No stored design is feasible ({where}): a drive file "
            f"{stores}, so there are no answers and no Pareto front. The least overloaded designs "
            f"(the smallest largest limit ratio; 1 is at the limit), of {html.escape(rc.closest_note)}, re-evaluated "
            "in float64:</p>" + (_table_html(rows, _named(rows, cols), "closest") if rows
                                 else "<p>None of them has a finite ratio.</p>"))


def _peaks_html(c) -> str:
    rows = [{"condition": name, "I": c["peak_I"][i], "I_max": c["I_max"], "U": c["peak_U"][i], "U_max": c["U_max"],
             "P": c["peak_P"][i]} for i, name in enumerate(c["conditions"])]
    head = {"condition": "condition", "I": "peak |current|<br>[A]", "I_max": "current limit<br>[A]",
            "U": "peak |voltage|<br>[V]", "U_max": "supply voltage<br>[V]", "P": "peak |power|<br>[W]"}
    return _table_html(rows, list(head), "peaks", header=lambda k: head[k])


def _drive_report(path, out: Path, *, objectives: str | None, top: int) -> ReportFiles:
    rc = workflows.drive_report_contents(path, objectives=objectives, top=top)
    out.mkdir(exist_ok=True)  # after the checks: a refused report creates nothing
    saved = _Figures(out)
    fig = saved.add

    name = html.escape(Path(path).name)
    over = f"over the gait set {rc.swept['gait_set']} ({quantities.count(len(rc.conditions), 'condition')})" if rc.many else \
        f"over one gait ({rc.swept['gait']})"
    parts = ["<h1>ankle-jax drive report</h1>"]
    if rc.best is not None:  # best's own paragraph, as `ankle-jax best` prints it
        parts.append(f'<p class="recommendation"><strong>Recommendation:</strong> '
                     f'{html.escape(rc.best.recommendation)}</p>')
    else:
        parts.append('<p class="recommendation"><strong>Recommendation:</strong> none: no design is feasible'
                     f'{" in every condition" if rc.many else ""}; the least overloaded designs are listed below.</p>')
    parts.append(f"<p>Drive file <code>{name}</code> {html.escape(over)}. Generated {_generated()}.</p>")
    parts.append(_swept_html(rc))
    if rc.best is not None:
        parts.append(_answers_html(rc))
        values = np.asarray([[r[n] for n in rc.objectives] for r in rc.front["designs"]], np.float64)
        front_fig = fig(plots.pareto_front(values, rc.objectives, senses=rc.senses, background=rc.background,
                                           title=f"Pareto front, {quantities.count(len(values), 'design')}"), "pareto",
                        "Exact Pareto front of the feasible stored designs (grey: the feasible stored designs).")
        parts.append(_front_html(rc, front_fig))
        if rc.binding is not None:
            bfig = fig(plots.binding_counts(rc.binding), "binding",
                       "Binding condition of the feasible stored designs, per drive.") if rc.binding["per_drive"] \
                else None
            parts.append(_binding_html(rc, bfig))
    else:
        parts.append(_closest_html(rc))
    if rc.curves is not None:
        r = rc.recommended
        who = "the lowest-energy design" + (" for the day" if rc.many else "") if rc.recommended_as == "lowest energy" \
            else "the least overloaded design (not feasible)"
        cfig = fig(plots.stride_curves(rc.curves, title=_design(r)), "curves",
                   f"Stride curves of {who}, {_design(r)}, in float64: torque on the foot with the parallel spring's "
                   "share, motor current and voltage against their limits, electrical power"
                   + ("; one line per condition." if rc.many else "."))
        parts.append(f"<h2>Figures of {html.escape(who)}</h2>{_figures_html([cfig])}"
                     f"<p>Peaks over the stride{' in each condition' if rc.many else ''}:</p>{_peaks_html(rc.curves)}")
    return saved.page(f"ankle-jax drive report: {Path(path).name}", "\n".join(parts))

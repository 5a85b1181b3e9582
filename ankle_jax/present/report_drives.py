"""A drive file's report (``ankle-jax drives SPEC -o FILE.h5``, over one gait or a gait set): one
self-contained HTML page in the reports' scaffolding (``report_html``) and its figures (PNG + PDF).

Its sections follow what the file holds: what was swept (catalog rows, stage-ratio and spring
axes, model options, body mass, units; over a set the conditions with their weights and stride
times), the answers of ``best`` (``workflows.drive_best``), the front of ``pareto``
(``workflows.drive_pareto``) as a figure and a table, over a set the binding map (which
condition binds, counted over the feasible stored cells, in all and per drive), and the float64
stride curves of the recommended design. Where nothing is feasible it says so and lists the
least overloaded designs. What it shows is gathered by ``workflows.drive_report_contents``.
"""

from __future__ import annotations

import html
import math
from pathlib import Path

import numpy as np

from ankle_jax import quantities, workflows
from ankle_jax.physics import gaitset as gaitset_mod
from ankle_jax.present import plots, plots_gaitset
from ankle_jax.present.report_html import (ReportFiles, _fmt, _figures_html, _generated, _table_html, _write_page,
                                           check_outdir)

_DESIGN = ["drive", "stage_ratio", "n", "k_s", "k_p", "theta_eq_deg"]
#: headers of the columns the registry does not name
_LABELS = {"drive": "drive (motor + gearbox)", "answer": "answer", "#": "#", "feasible": "feasible (float64)",
           "E_day_Wh": "electrical energy per day [Wh]", "binding": "binding condition (limit)",
           "worst_ratio": "largest limit ratio", "binding_constraint": "binding limit",
           "binding_condition": "binding condition", "condition": "condition", "total": "all conditions"}
_ANSWERS = {"lowest_energy": "lowest energy", "lightest": "lightest feasible", "lightest_under": "lightest under the cap",
            "least_system_mass": "least system mass (actuator + the day's battery)"}


def _count(k: int, noun: str) -> str:
    return f"{k} {noun}{'' if k == 1 else 's'}"


def _head(name: str) -> str:
    """A column's header: the registry's 'label symbol [unit]' (units on their own line)."""
    text = _LABELS.get(name) or quantities.axis_label(name)
    return html.escape(text).replace(" [", "<br>[")


def _design(r: dict) -> str:
    ks = "rigid" if math.isinf(r["k_s"]) else f"{r['k_s']:.4g} N·m/rad"
    return (f"{r['drive']} at stage ratio {r['stage_ratio']:.4g} (n = {r['n']:.4g}), k_s = {ks}, "
            f"k_p = {r['k_p']:.4g} N·m/rad, θ_eq = {r['theta_eq_deg']:+.3g}°")


def _metrics(r: dict, many: bool) -> str:
    if many:
        return (f"{r['E_elec_weighted_J']:.5g} J per day ({r['E_elec_weighted_J'] / gaitset_mod.J_PER_WH:.4g} Wh), "
                f"actuator {r['actuator_mass_kg']:.4g} kg, system {r['system_mass_kg']:.4g} kg, binding "
                f"{r['binding_condition']} ({r['binding_constraint']})")
    return f"{r['E_elec_J']:.5g} J per stride, actuator {r['actuator_mass_kg']:.4g} kg"


def _row(r: dict, many: bool, **extra) -> dict:
    """A drive_best row for a table: over a set the day's actuator mass and energy in Wh beside it."""
    out = {**r, **extra, "feasible": bool(r["feasible"])}
    if many:
        out |= {"actuator_mass_day_kg": r["actuator_mass_kg"], "E_day_Wh": r["E_elec_weighted_J"] / gaitset_mod.J_PER_WH,
                "binding": f"{r['binding_condition']} ({r['binding_constraint']})"}
    return out


def _metric_cols(many: bool) -> list[str]:
    if many:
        return ["E_elec_weighted_J", "E_day_Wh", "actuator_mass_day_kg", "system_mass_kg", "winding_temperature_C",
                "binding", "feasible"]
    return ["E_elec_J", "actuator_mass_kg", "P_elec_peak_W", "winding_temperature_C", "feasible"]


def _table(rows, cols, cls="") -> str:
    return _table_html(rows, cols, cls, header=_head)


def _axis(v: np.ndarray) -> str:
    v = np.asarray(v, np.float64)
    shown = ", ".join(_fmt(x) for x in v) if len(v) <= 8 else f"{_fmt(v[0])} … {_fmt(v[-1])}"
    return f"{len(v)} value{'s' if len(v) != 1 else ''}: {shown}"


def _swept_html(rc) -> str:
    s = rc.swept
    o = s["options"]
    cap = "none" if math.isinf(s["max_energy_J"]) else f"{s['max_energy_J']:g} {s['energy_unit']}"
    kept = (f"each (drive, stage ratio)'s exact (energy, actuator mass) front, up to {s['front_size']} points"
            if s["keep"] == "front" else "each (drive, stage ratio)'s optimum by the pass's objective")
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
        ("gait", f"gait set {s['gait_set']} ({len(rc.conditions)} conditions, below)" if rc.many else s["gait"]),
        ("body mass", f"{mass} kg"),
        ("units", f"energy in {s['energy_unit']}{' (and Wh per day)' if rc.many else ''}, masses in kg, "
                  "stiffness in N·m/rad, angles in degrees, torque in N·m; every value re-evaluated in float64"),
    ]
    out = "<h2>What was swept</h2><table class=\"facts\"><tbody>" + "".join(
        f"<tr><th>{html.escape(k)}</th><td>{html.escape(str(v))}</td></tr>" for k, v in facts) + "</tbody></table>"
    if rc.many:
        rows = [{"condition": c["name"], "weight": c["weight"], "stride_time": c["stride_time"], "source": c["source"],
                 "mass": c["mass"]} for c in rc.conditions]
        head = {"condition": "condition", "weight": "weight<br>[strides/day]", "stride_time": "stride time<br>[s]",
                "source": "gait", "mass": "body mass<br>[kg]"}
        out += ("<h3>Conditions of the day</h3>"
                + _table_html(rows, list(head), "facts", header=lambda c: head[c]))
    return out


def _answers_html(rc) -> str:
    b = rc.best
    rows = [_row(r, rc.many, answer=_ANSWERS.get(k, k)) for k, r in b.answers.items() if r is not None]
    cols = ["answer", *_DESIGN, *_metric_cols(rc.many)]
    per = "all day (feasible in every condition)" if rc.many else "feasible"
    out = (f"<h2>Answers (best)</h2><p>{b.feasible_cells} feasible stored cells of {b.drives} drives × "
           f"{b.stage_ratios} stage ratios; each answer is the stored design that is best {per}, re-evaluated in "
           f"float64 (as <code>ankle-jax best</code>).</p>" + _table(rows, cols, "answers"))
    ranked = [_row(r, rc.many, **{"#": i}) for i, r in enumerate(b.rows, 1)]
    by = quantities.get("E_elec_weighted_J" if rc.many else "E_elec_J").label if b.by == "E_elec_J" else \
        quantities.axis_label(b.by)  # drive_best's energy is the day's over a set
    out += (f"<h3>The best {_count(len(ranked), 'drive')} by {html.escape(by)}</h3>"
            "<p>Each drive's best stored design.</p>" + _table(ranked, ["#", *_DESIGN, *_metric_cols(rc.many)]))
    return out


def _front_html(rc, figure: tuple | None) -> str:
    f = rc.front
    names = list(rc.objectives)
    what = ", ".join(f"{s} {quantities.axis_label(o)}" for o, s in zip(names, rc.senses))
    cols = [*_DESIGN, *[n for n in names if n not in _DESIGN]]
    count = len(f["designs"])
    return (f"<h2>Pareto front ({_count(count, 'design')}; {html.escape(what)})</h2>"
            f"<p>The exact front of the {f['feasible_cells']} feasible stored cells"
            + (" (every point of each (drive, stage ratio)'s energy–mass front: on those two objectives the exact "
               "front of every spring design)" if f["kept"] == "front" else
               " (each (drive, stage ratio)'s optimum of the pass, not every spring design)")
            + f", as <code>ankle-jax pareto</code>.</p>{_figures_html([figure]) if figure else ''}"
            f"<details{' open' if count <= 50 else ''}><summary>{_count(count, 'row')}, sorted by "
            f"{html.escape(quantities.axis_label(names[0]))}</summary>{_table(f['designs'], cols, 'front')}</details>")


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
    return (f"<h2>Nothing is feasible</h2><p class=\"notice\">No stored design is feasible ({where}): a drive file "
            "keeps only feasible optima, so there are no answers and no Pareto front. The least overloaded designs "
            f"(the smallest largest limit ratio; 1 is at the limit), of {html.escape(rc.closest_note)}, re-evaluated "
            "in float64:</p>" + (_table(rows, cols, "closest") if rows else "<p>None of them has a finite ratio.</p>"))


def _peaks_html(c) -> str:
    rows = [{"condition": name, "I": c["peak_I"][i], "I_max": c["I_max"], "U": c["peak_U"][i], "U_max": c["U_max"],
             "P": c["peak_P"][i]} for i, name in enumerate(c["conditions"])]
    head = {"condition": "condition", "I": "peak |current|<br>[A]", "I_max": "current limit<br>[A]",
            "U": "peak |voltage|<br>[V]", "U_max": "supply voltage<br>[V]", "P": "peak |power|<br>[W]"}
    return _table_html(rows, list(head), "peaks", header=lambda k: head[k])


def report_drives(path: str | Path, outdir: str | Path, *, objectives: str | None = None, top: int = 5) -> ReportFiles:
    """Write a drive file's figures (PNG + PDF) and ``index.html`` into ``outdir`` (``check_outdir``).

    ``objectives``: the front's (default ``workflows.default_objectives``: energy against actuator
    mass, the day's over a set); ``top``: the drives listed by energy."""
    out = check_outdir(outdir)
    rc = workflows.drive_report_contents(path, objectives=objectives, top=top)
    out.mkdir(exist_ok=True)  # after the checks: a refused report creates nothing
    files: list[Path] = []

    def fig(f, stem, caption):
        paths = plots.save(f, out / stem)
        files.extend(paths)
        png = paths[0].read_bytes()[16:20]  # the IHDR width: shown at 100 dpi, the figure's own size
        return caption, paths[0].name, paths[1].name, int.from_bytes(png, "big") * 100 / plots.STYLE["savefig.dpi"]

    name = html.escape(Path(path).name)
    over = f"over the gait set {rc.swept['gait_set']} ({len(rc.conditions)} conditions)" if rc.many else \
        f"over one gait ({rc.swept['gait']})"
    parts = ["<h1>ankle-jax drive report</h1>"]
    if rc.best is not None:
        a = rc.best.answers
        text = f"Lowest energy{' for the day' if rc.many else ''}: {_design(a['lowest_energy'])}: " \
               f"{_metrics(a['lowest_energy'], rc.many)}."
        if a.get("lightest") is not None:
            text += f" Lightest feasible{' all day' if rc.many else ''}: {_design(a['lightest'])}: " \
                    f"{_metrics(a['lightest'], rc.many)}."
        parts.append(f'<p class="recommendation"><strong>Recommendation:</strong> {html.escape(text)}</p>')
    else:
        parts.append('<p class="recommendation"><strong>Recommendation:</strong> none: no design is feasible'
                     f'{" in every condition" if rc.many else ""}; the least overloaded designs are listed below.</p>')
    parts.append(f"<p>Drive file <code>{name}</code> {html.escape(over)}. Generated {_generated()}.</p>")
    parts.append(_swept_html(rc))
    if rc.best is not None:
        parts.append(_answers_html(rc))
        values = np.asarray([[r[n] for n in rc.objectives] for r in rc.front["designs"]], np.float64)
        front_fig = fig(plots.pareto_front(values, rc.objectives, senses=rc.senses, background=rc.background,
                                           title=f"Pareto front, {_count(len(values), 'design')}"), "pareto",
                        "Exact Pareto front of the feasible stored designs (grey: the feasible stored designs).")
        parts.append(_front_html(rc, front_fig))
        if rc.binding is not None:
            bfig = fig(plots_gaitset.binding_counts(rc.binding), "binding",
                       "Binding condition of the feasible stored designs, per drive.") if rc.binding["per_drive"] \
                else None
            parts.append(_binding_html(rc, bfig))
    else:
        parts.append(_closest_html(rc))
    if rc.curves is not None:
        r = rc.recommended
        who = "the lowest-energy design" + (" for the day" if rc.many else "") if rc.recommended_as == "lowest energy" \
            else "the least overloaded design (not feasible)"
        cfig = fig(plots_gaitset.stride_curves(rc.curves, title=_design(r)), "curves",
                   f"Stride curves of {who}, {_design(r)}, in float64: torque on the foot with the parallel spring's "
                   "share, motor current and voltage against their limits, electrical power"
                   + ("; one line per condition." if rc.many else "."))
        parts.append(f"<h2>Figures of {html.escape(who)}</h2>{_figures_html([cfig])}"
                     f"<p>Peaks over the stride{' in each condition' if rc.many else ''}:</p>{_peaks_html(rc.curves)}")
    page_path = _write_page(out, f"ankle-jax drive report: {Path(path).name}", "\n".join(parts))
    files.append(page_path)
    return ReportFiles(page_path, files)

"""Figures for papers and design reviews (matplotlib figures; PNG and PDF files).

Every function returns a ``matplotlib.figure.Figure`` made without pyplot, so importing this
module never touches the backend (Jupyter keeps its inline figures); ``save`` writes files.

Design figures, from ``model.simulate`` through ``model.timeseries``:
  ``power_flows``   the paper's Fig. 2: required output power T·θ̇, mechanical power at the
                    gearbox, electrical power U·I and inertial power (J_m+J_tr)·θ̈_m·θ̇_m;
  ``efficiency_map`` the paper's Fig. 3: four-quadrant DC-motor efficiency over (speed, torque)
                    with the operating points without (T_m, eq. 4) and with drivetrain inertia
                    (T_m + J·θ̈_m), the speed and continuous-torque limits, and the mean motor
                    efficiencies (``motor_efficiencies``) against the catalog η_m;
  ``torque_angle``  the paper's Fig. 4: ankle moment against angle with the parallel (eq. 2) or
                    series spring characteristic overlaid.
Array/cube figures: ``pareto_front`` (2-D, or pairwise projections coloured by the remaining
objective) and ``feasibility`` (a ``feasibility_slice`` of a cube: other axes fixed or
minimized over; infeasible cells shaded by the binding constraint, i.e. the largest ratio).
Figures of a gait set (one colour per condition):
  ``condition_overlay`` one design in every condition: electrical power U·I over the stride
                    (eq. 13's integrand) and ankle moment against angle with the parallel
                    spring's characteristic (eq. 2/3);
  ``stride_curves`` one design's float64 stride curves (``workflows.stride_curves``): joint
                    torque with the parallel spring's share, motor current and voltage against
                    their limits, electrical power;
  ``binding_counts`` how often each condition binds among a drive file's feasible designs, per
                    drive (``workflows.drive_report_contents``'s ``binding``);
  ``binding_map``   a 2-D slice of a set sweep (``workflows.sweep_set``): cells shaded by the
                    binding condition (the largest constraint ratio's), the designs feasible in
                    every condition outlined, the day's best marked.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, TypeVar

import matplotlib
import numpy as np
from matplotlib.colors import ListedColormap
from matplotlib.figure import Figure
from matplotlib.patches import Patch
from matplotlib.ticker import FuncFormatter, MaxNLocator
from numpy.typing import ArrayLike

from ankle_jax.physics import model, springs
from ankle_jax import quantities, workflows
from ankle_jax._precision import float64, in_float64
from ankle_jax.errors import InputError, quote
from ankle_jax.physics.gaitset import GaitSet
from ankle_jax.physics.gait import Gait
from ankle_jax.physics.motor import Motor
from ankle_jax.store.cube import axis_of, dim

F = TypeVar("F", bound=Callable[..., Any])

RPM = quantities.RAD_S_TO_RPM
STYLE = {"font.size": 9, "axes.titlesize": 9, "axes.labelsize": 9, "legend.fontsize": 8,
         "xtick.labelsize": 8, "ytick.labelsize": 8, "figure.dpi": 100, "savefig.dpi": 200,
         "axes.grid": True, "grid.alpha": 0.3}
#: binding-constraint shades (light, so the objective's colormap stands out)
CONSTRAINT_COLORS = {"speed_ratio": "#f4c7c3", "rms_torque_ratio": "#c9daf8", "peak_current_ratio": "#fce8b2",
                     "voltage_ratio": "#d9d2e9"}
CONSTRAINT_LABELS = {c: quantities.get(c).limit for c in quantities.CONSTRAINTS}
AXIS_LABELS = {"motor": "motor", **{q.name: q.axis_label for q in quantities.AXES}}


def save(fig: Figure, stem: str | Path) -> list[Path]:
    """Write ``stem``.png and ``stem``.pdf; returns both paths."""
    stem = Path(stem)
    stem.parent.mkdir(parents=True, exist_ok=True)
    paths = [stem.with_suffix(".png"), stem.with_suffix(".pdf")]
    for p in paths:  # at the house resolution (savefig runs outside the figure functions' style context)
        fig.savefig(p, bbox_inches="tight", dpi=STYLE["savefig.dpi"])
    return paths


def _figure(w: float = 7.0, h: float = 4.0, **kw):
    fig = Figure(figsize=(w, h))
    return fig, fig.subplots(**kw)


def styled(f: F) -> F:
    """Run a figure function under the house style (paper-size fonts), leaving global rcParams alone,
    with the model in float64 (as ``evaluate``)."""

    @functools.wraps(f)
    def wrapper(*args, **kwargs):
        with matplotlib.rc_context(STYLE), float64():
            return f(*args, **kwargs)
    return wrapper


def axis_text(name: str, value=None) -> str:
    """A design axis in words for a title, by its symbol and unit from the quantity registry:
    ``n``, ``θ_eq``; with a value ``n = 246``, ``k_s = rigid``, ``k_p = 590 N·m/rad``,
    ``θ_eq = -1°``, ``motor RE40`` (a value that is no number is shown as given)."""
    if name == "motor":
        return "motor" if value is None else f"motor {value}"
    q = quantities.get(name)
    sym = q.symbol or name
    if value is None:
        return sym
    try:
        v = float(value)
    except (TypeError, ValueError):
        return f"{sym} = {value}"
    if name == "k_s" and math.isinf(v):
        return f"{sym} = rigid"
    if q.unit == "°":
        return f"{sym} = {v:+.3g}°"
    return f"{sym} = {v:.4g}" + (f" {q.unit}" if q.unit else "")


def design_title(topology: str, motor_name: str, design_params: dict) -> str:
    p = design_params
    parts = [f"{topology.upper().replace('_', '+')}, {motor_name}, {axis_text('n', p['n'])}"]
    if "compliance" in model.FREE[topology]:
        parts.append(axis_text("k_s", p.get("k_s", math.inf)))
    if "k_p" in model.FREE[topology]:
        parts.append(f"{axis_text('k_p', p.get('k_p', 0.0))}, {axis_text('theta_eq_deg', p.get('theta_eq_deg', 0.0))}")
    return ", ".join(parts)


def _table(design, motor, gait, options):
    return {k: np.asarray(v, dtype=np.float64) for k, v in model.timeseries(design, motor, gait, options).items()}


def _parallel_spring(angle_deg, k_p: float, theta_eq_deg: float, options) -> np.ndarray:
    """The parallel spring's moment (N·m, eq. 2/3) at the ankle angles ``angle_deg`` (degrees)."""
    theta = np.deg2rad(np.asarray(angle_deg, np.float64))
    return np.asarray(springs.parallel_torque(np.stack([theta] + [np.zeros_like(theta)] * 3), k_p,
                                              np.deg2rad(theta_eq_deg), kind=options.parallel,
                                              smoothing=options.smoothing)[0])


def _edge(color):
    """An outline so a line stays visible on any background."""
    from matplotlib import patheffects

    return [patheffects.withStroke(linewidth=3.2, foreground=color)]


# ---------------------------------------------------------------------------------------------
# Fig. 2: power flows

@styled
def power_flows(design: model.Design, motor: Motor, gait: Gait, options: model.ModelOptions = model.ModelOptions(), *,
                title: str = "", ax=None) -> Figure:
    """The paper's Fig. 2 for one design: power flows over the gait cycle, W."""
    t = _table(design, motor, gait, options)
    fig, ax = _figure(7.0, 3.6) if ax is None else (ax.figure, ax)
    x = t["percent_gait"]
    ax.plot(x, t["output_power_W"], color="tab:blue", lw=1.6, label="required output power T·θ̇")
    ax.plot(x, t["gearbox_power_W"], color="tab:green", lw=1.2, label="mechanical power at the gearbox T_l·θ̇_g")
    ax.plot(x, t["electrical_power_W"], color="tab:red", lw=1.2, label="electrical power U·I")
    ax.plot(x, t["inertial_power_W"], color="tab:purple", lw=1.0, ls="--",
            label="inertial power (J_m+J_tr)·θ̈_m·θ̇_m")
    ax.axhline(0.0, color="k", lw=0.6)
    ax.set_xlim(0, 100)
    ax.set_xlabel("gait cycle [%]")
    ax.set_ylabel("power [W]")
    ax.set_title(title or "power flows")
    ax.legend(loc="lower center", bbox_to_anchor=(0.5, 1.08), ncol=2, frameon=False)
    return fig


# ---------------------------------------------------------------------------------------------
# Fig. 3: motor efficiency map

def motor_powers(speed: ArrayLike, torque: ArrayLike, motor: Motor) -> tuple[np.ndarray, np.ndarray]:
    """Steady-state DC motor at speed ω (rad/s) delivering torque T (N·m): (P_mech, P_elec) in W.

    I = (T + ν·ω)/k_t and U = R·I + k_t·ω (eq. 7 without L·İ), P_mech = T·ω, P_elec = U·I.
    """
    k_t, nu, r = (float(getattr(motor, a)) for a in ("k_t", "nu", "R"))
    current = (torque + nu * speed) / k_t
    return torque * speed, (r * current + k_t * speed) * current


def efficiency(speed: ArrayLike, torque: ArrayLike, motor: Motor) -> np.ndarray:
    """Four-quadrant motor efficiency: P_mech/P_elec motoring, P_elec/P_mech generating, 0 otherwise."""
    p_mech, p_elec = motor_powers(np.asarray(speed, dtype=np.float64), np.asarray(torque, dtype=np.float64), motor)
    with np.errstate(divide="ignore", invalid="ignore"):
        eta = np.where((p_mech > 0) & (p_elec > 0), p_mech / p_elec,
                       np.where((p_mech < 0) & (p_elec < 0), p_elec / p_mech, 0.0))
    return np.nan_to_num(eta)


@in_float64
def motor_efficiencies(design: model.Design, motor: Motor, gait: Gait,
                       options: model.ModelOptions = model.ModelOptions()) -> dict[str, float]:
    """Mean motor efficiency over a stride by four definitions (operating points with inertia).

    net:      model.Metrics.mean_motor_efficiency, net rotor work / net electrical energy per
              stride (the paper's §III-C "actual efficiency": 71 % PEA, 64 % SEA);
    gross:    energy out / energy in counting both quadrants (rotor work out + regenerated
              energy) / (electrical energy in + rotor work absorbed);
    motoring: rotor work / electrical energy over the motoring samples only (P_elec, P_mech > 0);
    time:     time-average of the map efficiency (``efficiency``) over the samples where
              |P_elec| exceeds 2 % of its peak.
    """
    t = _table(design, motor, gait, options)
    speed = t["motor_speed_rad_s"]
    torque = t["shaft_torque_Nm"] + float(motor.inertia) * t["motor_accel_rad_s2"]
    p_mech, p_elec = motor_powers(speed, torque, motor)
    mot = (p_mech > 0) & (p_elec > 0)
    eta = efficiency(speed, torque, motor)
    active = np.abs(p_elec) > 0.02 * np.max(np.abs(p_elec))
    e_in = np.sum(np.maximum(p_elec, 0.0) + np.maximum(-p_mech, 0.0))
    e_out = np.sum(np.maximum(p_mech, 0.0) + np.maximum(-p_elec, 0.0))
    m = model.evaluate(design, motor, gait, options)
    return {"net": float(m.mean_motor_efficiency),
            "gross": float(e_out / e_in),
            "motoring": float(np.sum(p_mech[mot]) / np.sum(p_elec[mot])) if mot.any() else math.nan,
            "time": float(np.mean(eta[active])) if active.any() else math.nan,
            "catalog": float(motor.eta_m)}


@styled
def efficiency_map(design: model.Design, motor: Motor, gait: Gait, options: model.ModelOptions = model.ModelOptions(),
                   *, title: str = "", ax=None) -> Figure:
    """The paper's Fig. 3 for one design: efficiency over (speed, torque) with the stride's operating points."""
    t = _table(design, motor, gait, options)
    speed = t["motor_speed_rad_s"]
    shaft = t["shaft_torque_Nm"]
    with_inertia = shaft + float(motor.inertia) * t["motor_accel_rad_s2"]
    w_max, tc = float(motor.speed_max), float(motor.torque_cont)
    w_lim = 1.15 * max(w_max, np.max(np.abs(speed)))
    t_lim = 1.15 * max(tc, np.max(np.abs(with_inertia)), np.max(np.abs(shaft)))
    ws, ts = np.linspace(-w_lim, w_lim, 301), np.linspace(-t_lim, t_lim, 301)
    W, T = np.meshgrid(ws, ts)
    eta = efficiency(W, T, motor)
    fig, ax = _figure(5.2, 4.2) if ax is None else (ax.figure, ax)
    levels = [0, 20, 40, 60, 70, 80, 85, 90, 95, 100]
    mesh = ax.contourf(W * RPM, T, 100 * eta, levels=levels, cmap="viridis")
    cb = fig.colorbar(mesh, ax=ax, pad=0.02)
    cb.set_label("motor efficiency [%]")
    edge = _edge("k")
    ax.plot(speed * RPM, with_inertia, color="#3fa9ff", lw=1.4, path_effects=edge, label="with inertia: T_m + J·θ̈_m")
    ax.plot(speed * RPM, shaft, color="#66ff33", lw=1.4, path_effects=edge, label="without inertia: T_m (shaft)")
    for s in (-1, 1):
        ax.axvline(s * w_max * RPM, color="w", lw=1.4)
        ax.axhline(s * tc, color="w", lw=1.4)
    ax.text(w_max * RPM, t_lim * 0.97, " max speed", color="w", ha="right", va="top", fontsize=7, rotation=90)
    ax.text(-w_lim * RPM * 0.98, tc, "max continuous torque", color="w", ha="left", va="bottom", fontsize=7)
    ax.set_xlim(-w_lim * RPM, w_lim * RPM)
    ax.set_ylim(-t_lim, t_lim)
    ax.set_xlabel("motor speed [rpm]")
    ax.set_ylabel("motor torque [N·m]")
    ax.grid(False)
    e = motor_efficiencies(design, motor, gait, options)
    ax.set_title((title + "\n" if title else "") +
                 f"actual mean motor efficiency {100 * e['net']:.0f} % vs catalog η_m {100 * e['catalog']:.0f} %")
    ax.legend(loc="lower left", frameon=True, framealpha=0.85)
    return fig


# ---------------------------------------------------------------------------------------------
# Fig. 4: torque-angle

@styled
def torque_angle(design: model.Design, motor: Motor, gait: Gait, options: model.ModelOptions = model.ModelOptions(),
                 *, topology: str = "pea", title: str = "", ax=None) -> Figure:
    """The paper's Fig. 4: ankle moment (plantarflexion +) against angle (dorsiflexion +) over the stride,
    with the parallel spring's characteristic (eq. 2/3) or the series spring's (slope k_s, through the
    stance point where the motor moves slowest; its intercept moves with the motor)."""
    t = _table(design, motor, gait, options)
    ang = np.rad2deg(t["angle_rad"])
    moment = -t["torque_Nm"]
    fig, ax = _figure(5.2, 4.0) if ax is None else (ax.figure, ax)
    sc = ax.scatter(ang, moment, c=t["percent_gait"], cmap="twilight", s=4, zorder=3)
    ax.plot(np.append(ang, ang[0]), np.append(moment, moment[0]), color="0.4", lw=0.6, zorder=2)
    cb = fig.colorbar(sc, ax=ax, pad=0.02)
    cb.set_label("gait cycle [%]")
    grid = np.linspace(ang.min() - 2, ang.max() + 2, 200)
    k_p, th_eq = float(design.k_p), float(np.rad2deg(design.theta_eq))
    drawn = False
    if "k_p" in model.FREE[topology] and k_p > 0:
        ax.plot(grid, _parallel_spring(grid, k_p, th_eq, options), color="tab:red", lw=1.8, zorder=5, path_effects=_edge("w"),
                label=f"parallel spring k_p = {k_p:.0f} N·m/rad, θ_eq = {th_eq:+.1f}°")
        drawn = True
    comp = float(design.compliance)
    if "compliance" in model.FREE[topology] and comp > 0:
        # the series spring carries the gearbox load T_l = T + T_s (eq. 1): −T_l = k_s·(θ − θ_g)
        load = -t["load_torque_Nm"]
        if drawn:
            ax.plot(ang, load, color="0.25", lw=1.0, ls=":", zorder=4, label="through the series spring −T_l = −(T + T_s)")
        k_s = 1.0 / comp
        pct = t["percent_gait"]
        stance = (pct > 40) & (pct < 62)
        i = np.flatnonzero(stance)[np.argmin(np.abs(t["motor_speed_rad_s"][stance]))]
        slope = k_s * math.pi / 180.0  # N·m per degree
        span = min(10.0, 70.0 / slope)  # at most ±70 N·m of spring line around the point
        lo, hi = max(ang[i] - span, ang.min()), min(ang[i] + 0.4 * span, ang.max() + 2)
        ax.plot([lo, hi], [load[i] + slope * (lo - ang[i]), load[i] + slope * (hi - ang[i])], color="tab:red",
                lw=1.8, ls="-" if not drawn else "--", zorder=5, path_effects=_edge("w"),
                label=f"series spring k_s = {k_s:.0f} N·m/rad (at {pct[i]:.0f} % GC, slowest motor)")
        ax.plot(ang[i], load[i], "o", color="tab:red", ms=4, zorder=6)
        drawn = True
    ax.axhline(0.0, color="k", lw=0.6)
    ax.set_ylim(min(moment.min(), float(np.min(-t["load_torque_Nm"])) if drawn else 0.0, 0.0) - 10, moment.max() * 1.15)
    ax.set_xlabel("ankle angle θ [°] (dorsiflexion +)")
    ax.set_ylabel("ankle moment −T [N·m] (plantarflexion +)")
    ax.set_title(title or "torque-angle characteristic")
    if drawn:
        ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.14), frameon=False)
    return fig


# ---------------------------------------------------------------------------------------------
# Pareto fronts

@styled
def pareto_front(values: ArrayLike, objectives: Sequence[str], *, senses: Sequence[str] | None = None,
                 background: np.ndarray | None = None, title: str = "") -> Figure:
    """2-D front (staircase), or for 3–4 objectives every 2-D projection coloured by a remaining objective.

    ``values`` (m, k) on the front; ``background`` optional (b, k) feasible points drawn in grey.
    """
    values = np.asarray(values, dtype=np.float64)
    k = len(objectives)
    if values.ndim != 2 or values.shape[1] != k or not 2 <= k <= 4:
        raise InputError("pareto plot", f"need an (m, k) front with 2 to 4 objectives, got {values.shape}")
    if len(values) == 0:
        raise InputError("pareto plot", "the front is empty")
    shown = [quantities.figure_axis(o) for o in objectives]  # the day's energies drawn in Wh/day
    scale = np.asarray([f for _, f in shown])
    values = values * scale
    if background is not None:
        background = np.asarray(background, np.float64) * scale
    pairs = [(i, j) for i in range(k) for j in range(i + 1, k)]
    cols = min(3, len(pairs))
    rows = math.ceil(len(pairs) / cols)
    fig, axes = _figure(3.6 * cols if k > 2 else 5.2, 3.2 * rows if k > 2 else 4.0, nrows=rows, ncols=cols,
                        squeeze=False)
    for a in axes.ravel()[len(pairs):]:
        a.set_visible(False)
    for ax, (i, j) in zip(axes.ravel(), pairs):
        if background is not None and len(background):
            ax.scatter(background[:, i], background[:, j], s=2, color="0.8", label="feasible designs",
                       rasterized=True)
        if k == 2:
            order = np.argsort(values[:, i], kind="stable")
            both_min = senses is None or tuple(senses) == ("min", "min")
            if both_min:  # the boundary of the dominated region
                ax.plot(values[order, i], values[order, j], drawstyle="steps-post", color="tab:red", lw=0.8)
            ax.plot(values[order, i], values[order, j], "o", color="tab:red", ms=3.5, label="Pareto front")
            ax.legend(loc="upper right", frameon=True, framealpha=0.9, markerscale=2)
        else:
            c = [m for m in range(k) if m not in (i, j)][0]
            sc = ax.scatter(values[:, i], values[:, j], c=values[:, c], s=8, cmap="viridis")
            cb = fig.colorbar(sc, ax=ax, pad=0.02)
            cb.set_label(shown[c][0])
        ax.set_xlabel(shown[i][0])
        ax.set_ylabel(shown[j][0])
    sense_txt = ""
    if senses is not None:
        sense_txt = " (" + ", ".join(f"{s} {quantities.get(o).label if o in quantities.REGISTRY else quantities.axis_label(o)}"
                                     for o, s in zip(objectives, senses)) + ")"
    fig.suptitle((title or f"Pareto front, {len(values)} designs") + sense_txt, fontsize=9)
    fig.tight_layout()
    return fig


# ---------------------------------------------------------------------------------------------
# Feasibility regions of a cube

def _tick_formatter(values):
    def fmt(pos, _):
        i = int(round(pos))
        if not 0 <= i < len(values):
            return ""
        v = values[i]
        if isinstance(v, str) or np.asarray(v).dtype.kind in "US":
            return str(v)
        return "rigid" if np.isinf(v) else f"{float(v):.4g}"
    return FuncFormatter(fmt)


@styled
def _optimum_text(name: str, value: float) -> str:
    """'optimum: electrical energy per stride 33.13 J' (the registry's words and unit)."""
    q = quantities.REGISTRY.get(name)
    return f"optimum: {q.label} {value:.4g}{' ' + q.unit if q.unit else ''}" if q else f"optimum: {name} {value:.4g}"


def feasibility(sl: dict, *, title: str = "") -> Figure:
    """Plot a ``feasibility_slice``: objective colours where feasible, binding-constraint shades elsewhere."""
    best, binding = sl["best"], sl["binding"]
    nx, ny = best.shape
    fig, ax = _figure(6.4, 4.4)
    cons = sl["constraints"]
    shade = np.where(np.isfinite(best), np.nan, binding.astype(np.float64))
    shade = np.where(shade < 0, np.nan, shade)
    cmap_c = ListedColormap([CONSTRAINT_COLORS[c] for c in cons])
    ext = (-0.5, nx - 0.5, -0.5, ny - 0.5)
    ax.imshow(shade.T, origin="lower", cmap=cmap_c, vmin=-0.5, vmax=len(cons) - 0.5, aspect="auto", extent=ext,
              interpolation="nearest")
    feas = np.where(np.isfinite(best), best, np.nan)
    any_feasible = bool(np.isfinite(feas).any())
    if any_feasible:  # nothing feasible: the binding constraints alone, no colour scale or optimum
        im = ax.imshow(feas.T, origin="lower", cmap="viridis", aspect="auto", extent=ext, interpolation="nearest")
        cb = fig.colorbar(im, ax=ax, pad=0.02)
        cb.set_label(quantities.axis_label(sl["objective"]) + " (feasible)")
        i, j = np.unravel_index(np.nanargmin(feas), feas.shape)
        ax.plot(i, j, marker="*", ms=14, color="tab:red", mec="w", mew=1.0, ls="none",
                label=_optimum_text(sl["objective"], best[i, j]))
    present = sorted(set(int(b) for b in np.unique(shade[np.isfinite(shade)])))
    handles = [Patch(color=CONSTRAINT_COLORS[cons[b]], label=f"infeasible: {CONSTRAINT_LABELS[cons[b]]}")
               for b in present]
    handles += ax.get_legend_handles_labels()[0]
    ax.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, -0.14), ncol=2, frameon=False)
    for axis, vals in ((ax.xaxis, sl["x_values"]), (ax.yaxis, sl["y_values"])):
        axis.set_major_locator(MaxNLocator(nbins=min(8, len(vals)), integer=True))
        axis.set_major_formatter(_tick_formatter(vals))
    ax.set_xlabel(AXIS_LABELS[sl["x"]] + (" (log grid)" if sl["x"] in ("n", "k_s") else ""))
    ax.set_ylabel(AXIS_LABELS[sl["y"]] + (" (log grid)" if sl["y"] in ("n", "k_s") else ""))
    ax.grid(False)
    sub = []
    if sl["fix"]:
        sub.append("fixed " + ", ".join(axis_text(k, v) for k, v in sl["fix"].items()))
    if sl["minimized_over"]:
        sub.append("minimized over " + ", ".join(map(axis_text, sl["minimized_over"])))
    ax.set_title((title or "feasible region") + (" — " + "; ".join(sub) if sub else "")
                 + ("" if any_feasible else "\nnothing feasible: the binding limit of each cell's least overloaded design"))
    return fig


# ---------------------------------------------------------------------------------------------
# Gait sets: one colour per condition

_COLORS = ("#1b9e77", "#d95f02", "#7570b3", "#e7298a", "#66a61e", "#e6ab02", "#a6761d", "#666666", "#1f78b4",
           "#b2df8a")


def _color(i: int) -> str:
    return _COLORS[i % len(_COLORS)]


@styled
def condition_overlay(design: model.Design, motor: Motor, gait_set: GaitSet,
                      options: model.ModelOptions = model.ModelOptions(), *, title: str = "") -> Figure:
    """Electrical power over the stride and the torque-angle loop of one design in every condition."""
    fig, (ax_p, ax_t) = _figure(10.0, 4.0, ncols=2)
    lo, hi, t_lo, t_hi = np.inf, -np.inf, np.inf, -np.inf
    for i, c in enumerate(gait_set.conditions):
        t = _table(design, motor, c.gait, options)
        ax_p.plot(t["percent_gait"], t["electrical_power_W"], color=_color(i), lw=1.1, label=c.name)
        ang = np.rad2deg(t["angle_rad"])
        ax_t.plot(ang, -t["torque_Nm"], color=_color(i), lw=1.1, label=c.name)
        lo, hi = min(lo, ang.min()), max(hi, ang.max())
        t_lo, t_hi = min(t_lo, float(np.min(-t["torque_Nm"]))), max(t_hi, float(np.max(-t["torque_Nm"])))
    k_p, th_eq = float(design.k_p), float(np.rad2deg(design.theta_eq))
    if k_p > 0:
        grid = np.linspace(lo - 2, hi + 2, 200)
        ax_t.plot(grid, _parallel_spring(grid, k_p, th_eq, options), color="k", lw=1.6, ls="--",
                  label=f"parallel spring {k_p:.0f} N·m/rad, θ_eq {th_eq:+.1f}°")
        pad = 0.1 * (t_hi - t_lo)
        ax_t.set_ylim(t_lo - pad, t_hi + 3 * pad)  # the loops, not the spring line's far end, set the scale
    ax_p.axhline(0.0, color="k", lw=0.6)
    ax_p.set_xlabel("gait cycle [%]")
    ax_p.set_ylabel("electrical power U·I [W]")
    ax_p.set_title("electrical power, every condition")
    ax_t.axhline(0.0, color="k", lw=0.6)
    ax_t.set_xlabel("ankle angle θ [°] (dorsiflexion +)")
    ax_t.set_ylabel("ankle moment −T [N·m] (plantarflexion +)")
    ax_t.set_title("torque-angle, every condition")
    ax_t.legend(loc="upper left", frameon=False, fontsize=7)
    if title:
        fig.suptitle(title)
    return fig


@styled
def stride_curves(curves: dict, *, title: str = "") -> Figure:
    """A design's stride curves, one colour per condition: the torque the actuator supplies on the
    foot T with the parallel spring's share T_s (eqs. 1–3), the motor current and voltage with
    their limits (the smaller of the motor's and the driver's maximum current; the supply voltage,
    eqs. 10–11) and the electrical power U·I (eq. 13's integrand).

    ``curves``: the explorer's curve dict (``conditions``, ``percent``, ``T``, ``T_s``, ``I``,
    ``U``, ``P`` per condition; ``I_max`` A, ``U_max`` V)."""
    fig, axes = _figure(10.0, 6.0, nrows=2, ncols=2, sharex=True)
    (ax_t, ax_i), (ax_u, ax_p) = axes
    many = len(curves["conditions"]) > 1
    for i, name in enumerate(curves["conditions"]):
        x, col = curves["percent"][i], _color(i)
        ax_t.plot(x, curves["T"][i], color=col, lw=1.2, label=name if many else "joint torque T")
        if np.any(np.asarray(curves["T_s"][i]) != 0):
            ax_t.plot(x, curves["T_s"][i], color=col, lw=1.0, ls="--", label=None if many else
                      "parallel spring's share T_s")
        ax_i.plot(x, curves["I"][i], color=col, lw=1.2, label=None if many else "current")
        ax_u.plot(x, curves["U"][i], color=col, lw=1.2, label=None if many else "voltage")
        ax_p.plot(x, curves["P"][i], color=col, lw=1.2, label=None if many else "U·I")
    for ax, key, what in ((ax_i, "I_max", "current limit {:.4g} A"), (ax_u, "U_max", "supply voltage {:.4g} V")):
        lim = curves[key]
        for sign in (1, -1):
            ax.axhline(sign * lim, color="#d62728", lw=1.0, ls=":", label="± " + what.format(lim) if sign > 0 else None)
    for ax, ylabel, t in ((ax_t, "torque [N·m]", "torque on the foot (solid) and the spring's share (dashed)"),
                          (ax_i, "motor current I [A]", "motor current against its limit"),
                          (ax_u, "motor voltage U [V]", "motor voltage against the supply"),
                          (ax_p, "electrical power U·I [W]", "electrical power")):
        ax.axhline(0.0, color="k", lw=0.5)
        ax.set_ylabel(ylabel)
        ax.set_title(t)
        if ax is not ax_t or not many:  # over a set the conditions' colours get one legend below
            if ax.get_legend_handles_labels()[0]:
                ax.legend(loc="best", frameon=True, framealpha=0.85, fontsize=7)
    for ax in (ax_u, ax_p):
        ax.set_xlabel("gait cycle [%]")
    if title:
        fig.suptitle(title)
    if many:
        k = len(curves["conditions"])
        fig.tight_layout(rect=(0, 0.045 * math.ceil(k / 7), 1, 1))
        fig.legend(*ax_t.get_legend_handles_labels(), loc="lower center", ncol=min(k, 7), frameon=False, fontsize=8)
    else:
        fig.tight_layout()
    return fig


@styled
def binding_counts(binding: dict, *, title: str = "") -> Figure:
    """Horizontal stacked bars: per drive, the feasible designs whose binding condition (largest
    constraint ratio) is each condition."""
    conds, per = binding["conditions"], binding["per_drive"]
    fig, ax = _figure(7.0, 1.2 + 0.28 * len(per))
    y = np.arange(len(per))[::-1]
    left = np.zeros(len(per))
    for i, c in enumerate(conds):
        v = np.asarray([counts[i] for _, counts in per], np.float64)
        ax.barh(y, v, left=left, color=_color(i), label=c, height=0.7)
        left += v
    ax.set_yticks(y)
    ax.set_yticklabels([d for d, _ in per], fontsize=7)
    ax.set_xlabel("feasible stored designs [count]")
    ax.set_ylabel("drive (motor + gearbox)")
    ax.set_title(title or "binding condition of the feasible designs, per drive")
    ax.legend(loc="lower right", frameon=True, framealpha=0.85, fontsize=7)
    fig.tight_layout()
    return fig


@styled
def binding_map(ds, x: str = "n", y: str | None = None, *, fix: dict | None = None, title: str = "") -> Figure:
    """A (x, y) slice of a ``sweep_set`` dataset shaded by the binding condition.

    The other stored dimensions (motor included) are fixed by ``fix`` (name -> value, nearest) or,
    by default, at the day's best design (least weighted energy among designs feasible in every
    condition; where none is, the least overloaded). Cells feasible in every condition are outlined
    and show the day's energy as a contour; the best is marked.
    """
    dims = list(ds["E_elec_weighted_J"].dims)  # the one layout's: drive, ratio, the springs
    x = dim(x)  # the axes and ``fix`` by their design names (motor, n) or dims (drive, ratio)
    y = dim(y) if y else next((d for d in dims if d not in ("drive", x)), None)
    for name, d in (("x", x), ("y", y)):
        if d not in dims or d == "drive":
            raise InputError(name, f"{quote(axis_of(d or ''))} is not a stored design axis of this set sweep "
                                   f"({', '.join(axis_of(a) for a in dims[1:])})")
    if x == y:
        raise InputError("y", f"the two axes must differ (both {x})")
    feas = ds["feasible_all"].values
    e = ds["E_elec_weighted_J"].values
    worst = workflows.stored_worst(ds)
    score = np.where(feas, e, np.inf) if feas.any() else np.nan_to_num(worst, nan=np.inf)
    best = np.unravel_index(int(np.argmin(score)), score.shape)
    sel = {d: int(i) for d, i in zip(dims, best)}
    for a, v in (fix or {}).items():
        d = dim(a)
        if d not in dims:
            raise InputError("fix", f"{quote(a)} is not a stored dimension ({', '.join(map(axis_of, dims))})")
        if d in (x, y):
            raise InputError("fix", f"{a} is a plotted axis")
        sel[d] = workflows.axis_index(axis_of(d), ds[d].values, v)
    index = tuple(slice(None) if d in (x, y) else sel[d] for d in dims)
    order = [d for d in dims if d in (x, y)]
    bind = ds["binding_condition"].values[index]
    f = feas[index]
    ee = e[index]
    if order != [x, y]:
        bind, f, ee = bind.T, f.T, ee.T
    names = [str(c) for c in ds["condition"].values]
    fig, ax = _figure(6.4, 4.6)
    cmap = ListedColormap([_color(i) for i in range(len(names))])
    xs, ys = ds[x].values, ds[y].values
    ax.pcolormesh(np.arange(len(xs) + 1) - 0.5, np.arange(len(ys) + 1) - 0.5, bind.T, cmap=cmap, vmin=-0.5,
                  vmax=len(names) - 0.5, alpha=0.55, shading="flat")
    if f.any():
        ax.contour(np.arange(len(xs)), np.arange(len(ys)), f.T.astype(float), levels=[0.5], colors="k", linewidths=1.4)
        ax.contour(np.arange(len(xs)), np.arange(len(ys)), np.where(f, ee, np.nan).T / 3600.0, colors="0.2",
                   linewidths=0.6)
    bx, by = sel[x], sel[y]
    ax.plot(bx, by, marker="*", ms=12, color="k", mec="w")
    for ax_set, vals, lab in ((ax.set_xticks, xs, x), (ax.set_yticks, ys, y)):
        idx = np.unique(np.linspace(0, len(vals) - 1, min(len(vals), 6)).round().astype(int))
        ax_set(idx, [f"{vals[i]:.3g}" for i in idx])
    ax.set_xlabel(AXIS_LABELS.get(axis_of(x), x))
    ax.set_ylabel(AXIS_LABELS.get(axis_of(y), y))
    fixed = ", ".join(axis_text(axis_of(d), ds[d].values[i]) for d, i in sel.items() if d not in (x, y))
    star = "the day's best" if feas.any() else "least overloaded (none feasible all day)"
    ax.set_title(title or f"binding condition ({fixed}); outlined: feasible all day; ★ {star}")
    ax.legend(handles=[Patch(color=_color(i), alpha=0.55, label=n) for i, n in enumerate(names)],
              loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)
    return fig

"""Reproduction of the paper's Table II (§II-C optimizations) by zooming grid searches.

MEC: minimize E_mech,abs (eq. 12) over the springs, no motor constraints; the gear ratio is
then the one that minimizes E_elec for those springs, also unconstrained (the paper's n in
brackets is "only indicative"). EEC: minimize E_elec (eq. 13) over n and the springs
subject to constraints (8)–(11), with the smallest catalog motor that has a feasible design.
Rigid: n minimizing E_elec, unconstrained.

Each search is a Cartesian grid over the free parameters (log n, log k_s, linear k_p and
θ_eq) refined around the best cell a few times, all in float64.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence

import numpy as np

from ankle_jax import quantities
from ankle_jax.physics import model
from ankle_jax._precision import in_float64
from ankle_jax.physics.catalog import Catalog
from ankle_jax.physics.gait import Gait

#: Search ranges (the paper gives only "a reasonable range"; k_s ≤ 2000 N·m/rad, docs: the model).
RANGES = {
    "n": (50.0, 800.0),
    "k_s": (100.0, 2000.0),
    "k_p": (0.0, 1500.0),
    "theta_eq_deg": (-10.0, 10.0),
}
LOG_AXES = ("n", "k_s")

#: Table II as printed: (topology, criterion) -> {quantity: (value, feasible in the paper)}.
PAPER = {
    ("sea", "rigid"): dict(motor="RE50", n=150, P_mech_peak_W=252, P_elec_peak_W=615, E_mech_abs_J=35.4, E_elec_J=47.3),
    ("sea", "mec"): dict(motor="RE50", k_s=382, n=250, P_mech_peak_W=112, P_elec_peak_W=298, E_mech_abs_J=19.6, E_elec_J=40.7),
    ("sea", "eec"): dict(motor="RE50", k_s=330, n=248, P_mech_peak_W=130, P_elec_peak_W=281, E_mech_abs_J=21.6, E_elec_J=40.7),
    ("pea", "rigid"): dict(motor="RE40", n=375, P_mech_peak_W=252, P_elec_peak_W=615, E_mech_abs_J=35.4, E_elec_J=64.3),
    ("pea", "mec"): dict(motor="RE40", k_p=632, theta_eq_deg=-1, n=257, P_mech_peak_W=213, P_elec_peak_W=470.2, E_mech_abs_J=20.0, E_elec_J=36.2),
    ("pea", "eec"): dict(motor="RE40", k_p=564, theta_eq_deg=-1, n=251, P_mech_peak_W=206, P_elec_peak_W=450, E_mech_abs_J=20.1, E_elec_J=36.0),
    ("sea_ups", "rigid"): dict(motor="RE40", n=375, P_mech_peak_W=252, P_elec_peak_W=615, E_mech_abs_J=35.4, E_elec_J=64.3),
    ("sea_ups", "mec"): dict(motor="RE40", k_s=380, k_p=0, n=467, P_mech_peak_W=113, P_elec_peak_W=312, E_mech_abs_J=19.6, E_elec_J=45.8),
    ("sea_ups", "eec"): dict(motor="RE40", k_s=2000, k_p=590, theta_eq_deg=-1, n=246, P_mech_peak_W=220, P_elec_peak_W=463, E_mech_abs_J=20.3, E_elec_J=35.5),
}
QUANTITIES = ("n", "k_s", "k_p", "theta_eq_deg", "P_mech_peak_W", "P_elec_peak_W", "E_mech_abs_J", "E_elec_J")


@dataclasses.dataclass(frozen=True)
class Optimum:
    topology: str
    criterion: str
    motor: str
    params: dict  # in catalog units: n, k_s (inf = rigid), k_p, theta_eq_deg
    metrics: dict


def _design(params: dict) -> model.Design:
    return model.Design.from_axes({"n": 1.0, **params})


def _axis(name, lo, hi, points):
    if name in LOG_AXES:
        return np.geomspace(lo, hi, points)
    return np.linspace(lo, hi, points)


def zoom_search(objective: Callable[[dict], tuple], axes: dict[str, tuple[float, float]], fixed: dict, *,
                points: Sequence[int] = (16, 9, 9, 9)) -> dict[str, float]:
    """Minimize ``objective(params) -> (value, ok)`` over a grid of ``axes`` refined around the best.

    ``axes`` maps a parameter to its (lo, hi) range; each round spans ±2 cells of the last
    grid around the best cell, clipped to the range. Returns the best parameters, or ``{}``
    when no cell is ok.
    """
    names = list(axes)
    box = {k: axes[k] for k in names}
    best = {}
    for g in points:
        grids = [_axis(k, *box[k], g) for k in names]
        mesh = [m.ravel() for m in np.meshgrid(*grids, indexing="ij")]
        params = {**fixed, **dict(zip(names, mesh))}
        value, ok = objective(params)
        value = np.where(ok, value, np.inf)
        i = int(np.argmin(value))
        if not np.isfinite(value[i]):
            return best
        best = {k: float(v[i]) if np.ndim(v) else float(v) for k, v in params.items()}
        new = {}
        for k, grid in zip(names, grids):
            j = int(np.argmin(np.abs(grid - best[k])))
            lo, hi = grid[max(j - 2, 0)], grid[min(j + 2, g - 1)]
            new[k] = (max(lo, axes[k][0]), min(hi, axes[k][1]))
        box = new
    return best


@in_float64
def optimize(topology: str, criterion: str, motor_name: str, catalog: Catalog, gait: Gait,
             options: model.ModelOptions = model.ModelOptions(), *, regen: bool = True) -> Optimum | None:
    """One cell column of Table II. Returns None when EEC finds no feasible design for this motor."""
    motor = catalog[motor_name]
    energy = quantities.energy(regen)

    def metrics(params):
        return model.evaluate_many(_design(params), motor, gait, options)

    def eec(params):  # E_elec subject to constraints (8)–(11)
        m = metrics(params)
        return getattr(m, energy), m.feasible

    free = list(model.free_axes(topology))
    if criterion == "eec":
        params = zoom_search(eec, {k: RANGES[k] for k in free}, {})
        if not params:
            return None
    else:
        params = {}
        springs = [k for k in free if k != "n"]
        if springs:  # MEC: springs first (E_mech,abs depends on neither n nor the motor)
            params = zoom_search(lambda p: (metrics(p).E_mech_abs_J, True),
                                 {k: RANGES[k] for k in springs}, {"n": 1.0})
            params.pop("n")
        # then the n minimizing E_elec for those springs, unconstrained (the paper's bracketed n)
        params = {**params, **zoom_search(lambda p: (getattr(metrics(p), energy), True), {"n": RANGES["n"]}, params)}
    m = model.evaluate(_design(params), motor, gait, options)
    return Optimum(topology, criterion, motor_name, params, {k: float(v) for k, v in m._asdict().items()})


@in_float64
def reproduce(catalog: Catalog, gait: Gait, options: model.ModelOptions = model.ModelOptions(), *,
              regen: bool = True) -> tuple[dict[tuple[str, str], Optimum | None], list[dict]]:
    """All of Table II. Returns (optima keyed like PAPER, rows for the JSON)."""
    optima = {}
    for topology in ("sea", "pea", "sea_ups"):
        eec = None
        for name in catalog.names:  # smallest motor with a feasible design
            eec = optimize(topology, "eec", name, catalog, gait, options, regen=regen)
            if eec is not None:
                break
        motor = eec.motor if eec is not None else catalog.names[-1]
        optima[(topology, "rigid")] = optimize("rigid", "rigid", motor, catalog, gait, options, regen=regen)
        optima[(topology, "mec")] = optimize(topology, "mec", motor, catalog, gait, options, regen=regen)
        optima[(topology, "eec")] = eec
    return optima, table_rows(optima)


def value_of(opt: Optimum, quantity: str) -> float:
    if quantity in opt.metrics:
        return opt.metrics[quantity]
    if quantity == "theta_eq_deg" and opt.params.get("k_p", 0.0) == 0.0:
        return math.nan  # N/A without a parallel spring
    return opt.params.get(quantity, model.ABSENT.get(quantity, math.nan))


def table_rows(optima: dict) -> list[dict]:
    rows = []
    for (topology, criterion), paper in PAPER.items():
        opt = optima.get((topology, criterion))
        for q in QUANTITIES:
            if q not in paper:
                continue
            v = value_of(opt, q) if opt is not None else math.nan
            rows.append(dict(topology=topology, criterion=criterion, quantity=q, paper=float(paper[q]),
                             value=v, motor=opt.motor if opt else None,
                             feasible=bool(opt.metrics["feasible"]) if opt else False))
    for q in ("P_mech_peak_W", "E_mech_abs_J"):  # motor-independent rigid values
        src = optima[("sea", "rigid")]
        rows.append(dict(topology="rigid", criterion="rigid", quantity=q, paper=float(PAPER[("sea", "rigid")][q]),
                         value=value_of(src, q), motor=None, feasible=None))
    return rows

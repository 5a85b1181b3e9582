"""The float64 oracle of sweeps over catalog drives: every spring configuration of every (drive,
stage ratio) by ``model.evaluate_drive`` in every condition of a set; and every cell of a plain
cube as a drive (its motor with an ideal gearbox)."""

import jax
import numpy as np

import ankle_jax as aj
from ankle_jax.physics import model

_batch = jax.jit(jax.vmap(model.evaluate_drive, in_axes=(0, None, None, None, None)), static_argnums=4)


def day(cat, pairs, stage, configs, gait_set, opts, stage_efficiency=1.0):
    """Per (drive, stage): (d, s, feasible in every condition, Σ w·E, the day's actuator mass) of every
    configuration, by evaluate_drive in float64."""
    with aj.float64():
        for d, (mk, gk) in enumerate(pairs):
            m, g = cat.drive(mk, gk, stage_efficiency=stage_efficiency)
            for s, st in enumerate(stage):
                des = model.Design.make(np.full(len(configs["k_s"]), float(g.gearbox_ratio) * st), **configs)
                runs = [_batch(des, m, g, c.gait, opts) for c in gait_set.conditions]
                ok = np.all([np.asarray(met.feasible) for met, _ in runs], axis=0)
                e = sum(c.weight * np.asarray(met.E_elec_J) for c, (met, _) in zip(gait_set.conditions, runs))
                yield d, s, ok, e, np.max([np.asarray(ex.actuator_mass_kg) for _, ex in runs], axis=0)



def front(ok, e, ms) -> set[int]:
    """Indices of the feasible points on the (e, ms) front (the first of exact duplicates)."""
    on = set()
    for i in np.flatnonzero(ok):
        dom = ok & (e <= e[i]) & (ms <= ms[i]) & ((e < e[i]) | (ms < ms[i]))
        if not dom.any() and not np.any(ok[:i] & (e[:i] == e[i]) & (ms[:i] == ms[i])):
            on.add(int(i))
    return on


def plain_cells(path) -> dict:
    """Every stored cell of a plain cube by ``model.evaluate_drive`` in float64, each motor a drive with an
    ideal gearbox: {motor: [(flat index, actuator kg, spring kg, E_elec_J, feasible, (n, k_p, theta_eq_deg))]}."""
    with aj.open_cube(path) as c:
        flat = np.arange(int(np.prod(c.shape)))
        d, cat, gait, opts = c.designs(flat), c.catalog(), c.gait(), c.options()
    out = {}
    with aj.float64():
        for m in np.unique(d["motor"]):
            sel = np.flatnonzero(d["motor"] == m)
            motor, gearing = cat.drive(str(m))
            design = model.Design.make(d["n"][sel], k_s=d["k_s"][sel], k_p=d["k_p"][sel],
                                       theta_eq_deg=d["theta_eq_deg"][sel])
            met, dm = _batch(design, motor, gearing, gait, opts)
            out[str(m)] = [(int(i), float(dm.actuator_mass_kg[j]), float(dm.spring_mass_kg[j]), float(met.E_elec_J[j]),
                            bool(met.feasible[j]), (float(d["n"][i]), float(d["k_p"][i]), float(d["theta_eq_deg"][i])))
                           for j, i in enumerate(sel)]
    return out


def check_kg_prices(points: list[dict], energy: str, mass: str) -> int:
    """Each point of an (energy, mass) front priced against the next lighter one (``kg_more``, the mass it
    adds, and ``energy_saved_per_kg``), the lightest unpriced (NaN, or None in JSON); the priced count."""
    by_mass = sorted(points, key=lambda x: (x[mass], x[energy]))
    none = lambda v: v is None or v != v  # noqa: E731  (NaN, or JSON's null)
    assert none(by_mass[0]["energy_saved_per_kg"]) and none(by_mass[0]["kg_more"])
    for lighter, x in zip(by_mass, by_mass[1:]):
        kg, saved = x[mass] - lighter[mass], lighter[energy] - x[energy]
        assert kg > 0 and saved > 0 and abs(x["kg_more"] - kg) <= 1e-12 * kg
        assert abs(x["energy_saved_per_kg"] - saved / kg) <= 1e-12 * saved / kg
    return len(by_mass) - 1

"""The float64 oracle of sweeps over catalog drives: every spring configuration of every (drive,
stage ratio) by ``model.evaluate_drive`` in every condition of a set."""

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

"""Gradient refinement: smoothed problem, gradients, exact feasibility of what is reported."""

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from ankle_jax.physics import model
from ankle_jax.engine import refinement as rf
from ankle_jax.errors import InputError

pytestmark = pytest.mark.usefixtures("x64")  # float64 array math of the tests themselves

FAST = rf.RefineOptions(rounds=8, steps=40)
PAPER_BOUNDS = rf.Bounds(k_s=(100.0, 2000.0))


def unit_problem(design, mask, bounds=rf.Bounds()):
    lo, hi = (jnp.asarray(a) for a in bounds.box())
    z0 = rf.natural(design)
    return rf.to_unit(z0, lo, hi), z0, jnp.asarray(mask), lo, hi


# ----------------------------------------------------------------- smooth primitives


def test_smooth_primitives_bounded():
    rng = np.random.default_rng(0)
    for tau in (0.1, 1e-2, 1e-4):
        x = jnp.asarray(rng.normal(size=257) * rng.uniform(0.1, 10))
        m = float(jnp.max(jnp.abs(x)))
        s = float(rf.smooth_max_abs(x, tau))
        assert m <= s <= m + tau * math.log(2 * x.size) + 1e-12
        eps = tau
        assert np.all(np.asarray(rf.smooth_abs(x, eps)) - np.abs(np.asarray(x)) <= eps + 1e-15)
        r = np.asarray(rf.smooth_relu(x, eps)) - np.maximum(np.asarray(x), 0.0)
        assert np.all((r >= 0) & (r <= eps / 2 + 1e-15))


def test_unit_roundtrip_and_fixed_parameters_exact():
    d = model.Design.make(np.array([120.0, 400.0]), k_s=np.array([math.inf, 700.0]), k_p=np.array([0.0, 300.0]),
                          theta_eq_deg=np.array([2.0, -3.0]))
    mask = np.array([[True, False, False, True], [True, True, True, True]])
    u, z0, m, lo, hi = unit_problem(d, mask)
    back = rf.from_unit(u, z0, m, lo, hi)
    assert float(back.compliance[0]) == 0.0 and float(back.k_p[0]) == 0.0  # fixed: bit-exact
    for a, b in zip(jax.tree_util.tree_leaves(back), jax.tree_util.tree_leaves(d)):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-12, atol=1e-15)


# ----------------------------------------------------------------- gradients


def special_designs(g):
    """Random designs plus the kinks of the physics: k_p = 0, 1/k_s = 0, θ = θ_eq at a sample."""
    rng = np.random.default_rng(3)
    th_hit = float(np.rad2deg(g.angle[0][37]))  # θ(t_37) = θ_eq exactly
    n = np.concatenate([rng.uniform(150, 400, 3), [250.0, 250.0, 250.0]])
    k_s = np.concatenate([rng.uniform(200, 2000, 3), [math.inf, 600.0, math.inf]])
    k_p = np.concatenate([rng.uniform(100, 1000, 3), [0.0, 500.0, 0.0]])
    th = np.concatenate([rng.uniform(-8, 8, 3), [0.0, th_hit, th_hit]])
    return model.Design.make(n, k_s=k_s, k_p=k_p, theta_eq_deg=th)


OBJECTIVES = ["E_elec_J", "E_elec_noregen_J=1,P_elec_peak_W=0.02,E_mech_abs_J=0.5", "mean_motor_efficiency",
              "P_mech_peak_W"]


def test_gradients_match_finite_differences(g400, catalog):
    """∂f/∂u (several objectives) and ∂g/∂u of the smoothed problem against central differences,
    with finite values at the kinks."""
    objs = [rf.Objective.of(o) for o in OBJECTIVES]
    motor = catalog["RE40"]
    options = model.ModelOptions(switch_width=0.5)
    designs = special_designs(g400)
    tau = 1e-2
    scales = rf.Scales(jnp.asarray(200.0), jnp.asarray(500.0))
    mask = np.ones(4, bool)
    lo, hi = (jnp.asarray(a) for a in rf.Bounds().box())

    @jax.jit
    def fg(u, z0):
        parts = [rf.smoothed_problem(u, z0, jnp.asarray(mask), lo, hi, motor, g400, options, o, tau, scales)
                 for o in objs]  # one trace: XLA shares the simulation between them
        return jnp.concatenate([jnp.stack([p[0] for p in parts]), parts[0][1]])

    jac_rev = jax.jit(jax.jacrev(fg))
    h = 1e-6
    for i in range(designs.n.shape[0]):
        z0 = rf.natural(jax.tree_util.tree_map(lambda x: x[i], designs))
        u = rf.to_unit(z0, lo, hi)
        if i < 3:  # random: interior, a centred difference needs both sides
            u = jnp.clip(u, 0.05, 0.95)
        # the special points keep the kinks exactly (compliance 0 is the box's lower end)
        jac = np.asarray(jac_rev(u, z0))
        assert np.all(np.isfinite(jac)), (i, jac)
        for k in range(4):
            e = jnp.zeros(4).at[k].set(h)
            fd = (np.asarray(fg(u + e, z0)) - np.asarray(fg(u - e, z0))) / (2 * h)
            scale = np.maximum(np.abs(jac[:, k]), 1e-3 * np.abs(np.asarray(fg(u, z0))))
            assert np.all(np.abs(fd - jac[:, k]) <= 2e-4 * scale + 1e-7), (i, k, fd, jac[:, k])


# ----------------------------------------------------------------- smoothed -> exact


def test_smoothed_metrics_converge_to_exact(g400, catalog):
    """Each smoothed metric and constraint tends to model.evaluate's as τ and the switch width → 0,
    and at equal switch width the maxima stay within the stated bound τ·log(2N)."""
    motor = catalog["RE50"]
    designs = special_designs(g400)
    exact = model.evaluate_batch(designs, motor, g400, model.ModelOptions())
    n = g400.samples
    errors = []
    for tau, width in ((1e-2, 5.0), (1e-3, 0.5), (1e-4, 0.05), (1e-6, 1e-4)):
        opts = model.ModelOptions(switch_width=width)
        same_switch = model.evaluate_batch(designs, motor, g400, opts)

        def smooth(d):
            tr = model.simulate(d, motor, g400, opts)
            scales = rf.Scales(jnp.asarray(200.0), jnp.asarray(500.0))
            return rf.smooth_metrics(tr, d, motor, g400, opts, tau, scales)

        sm = jax.vmap(smooth)(designs)
        for c in model.CONSTRAINTS:  # the upper bound with the error bound, on the same signals
            s, e = np.asarray(sm[c]), np.asarray(getattr(same_switch, c))
            assert np.all(s >= e - 1e-12) and np.all(s <= e + tau * math.log(2 * n) + 1e-12), c
        for name, scale in (("P_mech_peak_W", 200.0), ("P_elec_peak_W", 500.0)):
            s, e = np.asarray(sm[name]), np.asarray(getattr(same_switch, name))
            assert np.all(s >= e - 1e-9) and np.all(s <= e + scale * tau * math.log(2 * n) + 1e-9), name
        errors.append(max(float(np.max(np.abs(np.asarray(sm[k]) - np.asarray(getattr(exact, k)))
                                       / np.maximum(np.abs(np.asarray(getattr(exact, k))), 1e-9)))
                          for k in rf.OBJECTIVE_METRICS))
    assert all(b < a for a, b in zip(errors, errors[1:])), errors
    assert errors[-1] < 1e-4, errors


# ----------------------------------------------------------------- the optimizer


def coarse_grid_starts(topology, motor, g, k=6, points=6):
    """The k best cells (feasible first, then by the largest constraint ratio) of a coarse grid."""
    axes = dict(n=np.geomspace(50, 800, points), k_s=np.geomspace(100, 2000, points) if topology in ("sea", "sea_ups")
                else np.array([math.inf]),
                k_p=np.linspace(0, 1500, points) if topology in ("pea", "sea_ups") else np.array([0.0]),
                th=np.linspace(-10, 10, points) if topology in ("pea", "sea_ups") else np.array([0.0]))
    mesh = [m.ravel() for m in np.meshgrid(*axes.values(), indexing="ij")]
    d = model.Design.make(mesh[0], k_s=mesh[1], k_p=mesh[2], theta_eq_deg=mesh[3])
    met = model.evaluate_many(d, motor, g)
    worst = np.max(np.stack([getattr(met, c) for c in model.CONSTRAINTS]), axis=0)
    key = np.where(met.feasible, met.E_elec_J, 1e6 + worst)
    rows = np.argsort(key)[:k]
    return jax.tree_util.tree_map(lambda x: x[rows], d), met.E_elec_J[rows], met.feasible[rows]


def assert_reported_exactly_feasible(res: rf.RefineResult, motors, g, options=model.ModelOptions()):
    """Independent check, one design at a time with model.evaluate."""
    for i in np.flatnonzero(res.feasible):
        mot = motors[i] if isinstance(motors, list) else motors
        d = model.Design.make(res.design["n"][i], k_s=res.design["k_s"][i], k_p=res.design["k_p"][i],
                              theta_eq_deg=res.design["theta_eq_deg"][i])
        m = model.evaluate(d, mot, g, options)
        assert bool(m.feasible), (i, m)
        np.testing.assert_allclose(float(m.E_elec_J), res.metrics["E_elec_J"][i], rtol=1e-9)


def test_refine_pea_beats_the_grid(g400, catalog):
    """PEA with RE40 from a 6×6×6 grid: better than every grid cell, feasible, fixed k_s stays rigid."""
    motor = catalog["RE40"]
    starts, e_start, feas = coarse_grid_starts("pea", motor, g400)
    assert feas.any()
    res = rf.refine(starts, motor, g400, FAST, free="pea", bounds=PAPER_BOUNDS)
    assert_reported_exactly_feasible(res, motor, g400)
    assert res.feasible[feas].all()
    assert np.all(res.improvement[feas] >= 0) and np.all(res.objective[feas] <= e_start[feas] + 1e-12)
    best = np.nanmin(res.objective)
    assert best < 0.99 * e_start[feas].min()  # the coarse grid is > 1 % off
    assert np.all(np.isinf(res.design["k_s"]))  # the PEA has no series spring: compliance stays exactly 0
    assert res.objective_history.shape == (len(e_start), FAST.iterations)
    assert np.all(np.isfinite(res.objective_history)) and np.all(np.isfinite(res.max_violation_history))
    # the run ends on (or inside) the constraint set
    assert np.all(res.max_violation_history[feas, -1] < 1e-3)
    bound = FAST.taus()[-1] * math.log(2 * g400.samples)
    assert np.all((res.smooth_gap > -1e-12) & (res.smooth_gap <= bound + 1e-12))  # the smooth max's bound
    # a brute-force local grid around the optimum finds nothing feasible better by > 0.2 %
    i = int(np.nanargmin(res.objective))
    c = {k: float(v[i]) for k, v in res.design.items()}
    axes = np.meshgrid(c["n"] * np.geomspace(0.98, 1.02, 7), np.clip(c["k_p"] + np.linspace(-20, 20, 7), 0, 1500),
                       np.clip(c["theta_eq_deg"] + np.linspace(-0.4, 0.4, 7), -10, 10), indexing="ij")
    local = model.evaluate_many(model.Design.make(axes[0].ravel(), k_p=axes[1].ravel(), theta_eq_deg=axes[2].ravel()),
                                motor, g400)
    assert local.feasible.any()
    assert np.min(local.E_elec_J[local.feasible]) >= best * (1 - 0.002)


def test_never_reports_an_infeasible_design(g400, catalog):
    """A deliberately wrong target (ratios up to 1.03) drives the iterates out of the feasible set;
    what comes back feasible must be feasible under the exact model, the rest is flagged."""
    motors = [catalog["RE40"], catalog["RE50"]]
    sea, _, _ = coarse_grid_starts("sea", motors[1], g400, k=4)
    ups, _, _ = coarse_grid_starts("sea_ups", motors[0], g400, k=4)
    starts = jax.tree_util.tree_map(lambda a, b: jnp.concatenate([a, b]), sea, ups)
    stacked = jax.tree_util.tree_map(lambda a, b: jnp.stack([a] * 4 + [b] * 4), motors[1], motors[0])
    per_row = [motors[1]] * 4 + [motors[0]] * 4
    wrong = dataclasses.replace(FAST, margin=-0.03)
    res = rf.refine(starts, stacked, g400, wrong, free=("sea",) * 4 + ("sea_ups",) * 4, bounds=PAPER_BOUNDS)
    assert_reported_exactly_feasible(res, per_row, g400)
    assert np.any(res.max_violation_history[:, -1] > 0.01)  # the iterates did leave the feasible set
    assert np.any(res.feasible & (res.source != "end"))  # and were brought back
    assert np.all(res.feasible[res.start_feasible])  # a feasible start always leaves a feasible design
    assert np.all(res.design["k_p"][:4] == 0.0)  # SEA rows keep k_p = 0 exactly
    assert np.all(np.isnan(res.objective[~res.feasible]))


def test_integer_and_listed_gear_ratios(g400, catalog):
    motor = catalog["RE40"]
    starts, _, feas = coarse_grid_starts("pea", motor, g400, k=3)
    res = rf.refine(starts, motor, g400, FAST, free="pea", bounds=PAPER_BOUNDS, integer_n=True)
    assert_reported_exactly_feasible(res, motor, g400)
    assert res.feasible.any()
    n = res.design["n"][res.feasible]
    assert np.all(n == np.round(n))
    ratios = [100, 150, 200, 230, 260, 300, 400]
    res = rf.refine(starts, motor, g400, FAST, free="pea", bounds=PAPER_BOUNDS, gear_ratios=ratios)
    assert_reported_exactly_feasible(res, motor, g400)
    assert res.feasible.any() and set(res.design["n"][res.feasible]) <= set(map(float, ratios))
    assert res.objective_history.shape[1] == 2 * FAST.iterations  # continuous, then n fixed


# ----------------------------------------------------------------- objectives and bounds


def test_objective_parsing():
    assert rf.Objective.of(None).terms == (("E_elec_J", 1.0),)
    assert rf.Objective.of("mean_motor_efficiency").terms == (("mean_motor_efficiency", -1.0),)
    o = rf.Objective.of("E_elec_J=1, P_elec_peak_W=0.01")
    assert o.terms == (("E_elec_J", 1.0), ("P_elec_peak_W", 0.01))
    assert o.value({"E_elec_J": 2.0, "P_elec_peak_W": 100.0}) == 3.0
    for bad, word in (("E_elec", "unknown metric"), ("E_elec_J=x", "needs a number"), ("feasible", "unknown"),
                      ("E_elec_J=1,E_elec_J=2", "twice"), ("E_elec_J=0", "all weights are zero"),
                      ("E_elec_J=inf", "finite")):
        with pytest.raises(InputError, match=word):
            rf.Objective.of(bad)


def test_bounds_parsing():
    b = rf.Bounds.parse("n=60:500, k_s=100:2000")
    assert b.n == (60.0, 500.0) and b.k_s == (100.0, 2000.0) and b.k_p == (0.0, 1500.0)
    lo, hi = b.box()
    assert lo[1] == 1 / 2000 and hi[1] == 1 / 100
    assert rf.Bounds().box()[0][1] == 0.0  # k_s up to inf: rigid reachable
    for bad in ("n=0:100", "k_p=5:1", "x=1:2", "n=1", "n=a:b", "theta_eq_deg=-1:inf"):
        with pytest.raises(InputError, match="bounds"):
            rf.Bounds.parse(bad)


def test_float32_fast_path_matches_float64(g400, catalog):
    """The optimizer's float32 arithmetic against float64 on random designs: values and directional
    derivatives of the smoothed objective and constraints."""
    motor = catalog["RE50"]
    obj = rf.Objective.of("E_elec_J=1,P_elec_peak_W=0.01")
    options = model.ModelOptions(switch_width=0.5)
    lo, hi = (jnp.asarray(a) for a in rf.Bounds().box())
    designs = special_designs(g400)
    mask = jnp.ones(4, bool)

    def problem(dtype):
        c = lambda t: jax.tree_util.tree_map(lambda x: jnp.asarray(x, dtype), t)  # noqa: E731
        args = c((lo, hi, motor, g400, rf.Scales(jnp.asarray(200.0), jnp.asarray(500.0))))

        def fg(u, z0):
            f, gg, _ = rf.smoothed_problem(u, z0, mask, args[0], args[1], args[2], args[3], options, obj,
                                           jnp.asarray(1e-3, dtype), args[4])
            return jnp.concatenate([f[None], gg])

        direction = jnp.asarray([0.3, -0.5, 0.7, 0.4], dtype)  # a directional derivative: one cheap jvp
        return jax.jit(jax.vmap(lambda u, z: jax.jvp(lambda v: fg(v, z), (u,), (direction,)))), c

    z0 = rf.natural(designs)
    u = jnp.clip(rf.to_unit(z0, lo, hi), 0.0, 1.0)
    f64, _ = problem(jnp.float64)
    f32, c32 = problem(jnp.float32)
    (v64, j64), (v32, j32) = f64(u, z0), f32(c32(u), c32(z0))
    assert v32.dtype == jnp.float32 and j32.dtype == jnp.float32
    np.testing.assert_allclose(np.asarray(v32, np.float64), np.asarray(v64), rtol=2e-5, atol=1e-6)
    scale = np.max(np.abs(np.asarray(j64)), axis=-1, keepdims=True)
    assert np.all(np.abs(np.asarray(j32, np.float64) - np.asarray(j64)) <= 1e-3 * scale + 1e-6)
    assert np.all(np.abs(np.asarray(j64)) > 0)  # non-trivial derivatives


# ----------------------------------------------------------------- over a gait set, catalog drives


def test_smoothed_problem_of_a_drive_over_a_set_bounds_every_conditions_limits(tmp_path):
    """Over a set with a catalog drive: f = Σ w_c·f_c, 6 constraints per condition whose true values
    are ``evaluate_drive``'s ratios (with thermal_limit the winding temperature's in place of the RMS
    current) and whose smoothed values bound them from above, with finite gradients."""
    thermal = True
    from ankle_jax.physics import gait as gait_mod, gaitset, mgdb
    from catalogs import COMPAT3, GEARS3, MOTORS3, folder

    cat = mgdb.load(folder(tmp_path, MOTORS3, GEARS3, COMPAT3))
    m, g = cat.drive("CU_C", "CU_G10")
    light, heavy = (gait_mod.load("winter1991", samples=100, mass=kg) for kg in (80.0, 100.0))
    gs = gaitset.GaitSet((gaitset.Condition(light, "light", 1000.0), gaitset.Condition(heavy, "heavy", 50.0)))
    options = model.ModelOptions(u_max=60.0, driver_current=40.0, thermal_limit=thermal, switch_width=0.5)
    design = model.Design.make(10.0 * 6.0, k_s=600.0, k_p=150.0, theta_eq_deg=-2.0)
    u, z0, mask, lo, hi = unit_problem(design, np.ones(4, bool))
    scales = rf.Scales(jnp.asarray(100.0), jnp.asarray(300.0))
    obj = rf.Objective.of("E_elec_J")
    tau = 1e-3
    problem = jax.jit(lambda u_: rf.smoothed_problem(u_, z0, mask, lo, hi, m, gs.stacked(), options, obj, tau, scales,
                                                     weights=jnp.asarray(gs.weights), gearing=g))
    f, gg, true = problem(u)
    assert gg.shape == true.shape == (12,)
    assert np.all(np.asarray(gg) >= np.asarray(true) - 1e-12)
    assert np.all(np.asarray(gg) - np.asarray(true) <= tau * math.log(200) + 1e-9)
    day = 0.0
    for k, c in enumerate(gs.conditions):
        met, dm = model.evaluate_drive(design, m, g, c.gait, options)
        cont = float(dm.winding_temperature_ratio) if thermal else float(met.rms_torque_ratio)
        want = [met.speed_ratio, cont, met.peak_current_ratio, met.voltage_ratio, dm.gearbox_torque_ratio,
                dm.gearbox_peak_torque_ratio]
        np.testing.assert_allclose(np.asarray(true)[6 * k:6 * k + 6], np.asarray(want, float) - 1.0, rtol=1e-9)
        day += c.weight * float(met.E_elec_J)
    assert float(f) == pytest.approx(day, rel=1e-9)  # E_elec is smooth as it stands: the day's energy itself
    grad = jax.jit(jax.grad(lambda u_: problem(u_)[1].sum()))(u)
    assert np.all(np.isfinite(np.asarray(grad)))


def test_a_drives_mass_is_an_objective_of_the_drive_alone(tmp_path, g400, catalog):
    """A catalog drive's actuator and spring mass as objectives: the optimizer's value is evaluate_drive's
    (the springs' peak energy is exact, not smoothed); without a drive's gearing, or over a set (the day's
    mass is the largest over conditions, not a weighted sum), one line naming the objective."""
    from ankle_jax.physics import gait as gait_mod, gaitset, mgdb
    from catalogs import COMPAT3, GEARS3, MOTORS3, folder

    cat = mgdb.load(folder(tmp_path, MOTORS3, GEARS3, COMPAT3))
    m, g = cat.drive("CU_C", "CU_G10")
    gait = gait_mod.load("winter1991", samples=100)
    options = model.ModelOptions(u_max=60.0, driver_current=40.0, switch_width=0.5)
    design = model.Design.make(10.0 * 6.0, k_s=600.0, k_p=150.0, theta_eq_deg=-2.0)
    u, z0, mask, lo, hi = unit_problem(design, np.ones(4, bool))
    scales = rf.Scales(jnp.asarray(100.0), jnp.asarray(300.0))
    _, dm = model.evaluate_drive(design, m, g, gait, options)
    for name in ("actuator_mass_kg", "spring_mass_kg"):
        f, _, _ = rf.smoothed_problem(u, z0, mask, lo, hi, m, gait, options, rf.Objective.of(name), 1e-3, scales,
                                      gearing=g)
        assert float(f) == pytest.approx(float(getattr(dm, name)), rel=1e-9)
    paper = catalog["RE40"]
    with pytest.raises(InputError, match="objective: actuator_mass_kg: a mass is an objective of a catalog drive"):
        rf.refine(model.Design.make(100.0, k_s=600.0), paper, g400, FAST, objective="actuator_mass_kg")
    gs = gaitset.GaitSet((gaitset.Condition(gait, "a", 1.0), gaitset.Condition(gait, "b", 2.0)))
    with pytest.raises(InputError, match="the actuator's mass for the day is the largest over the conditions"):
        rf.refine(design, m, gs, FAST, objective="actuator_mass_kg", gearing=g)


def test_an_energy_cap_is_one_more_constraint_and_part_of_every_exact_check(g400, catalog):
    """``energy_cap``: the smoothed problem gains E/cap − 1 (exact: eq. 13 is smooth), and a start over the
    cap is infeasible to the exact judge; a cap ≤ 0 is one line."""
    motor = catalog["RE50"]
    design = model.Design.make(150.0, k_p=500.0, theta_eq_deg=0.0)
    u, z0, mask, lo, hi = unit_problem(design, np.array([True, False, True, True]))
    scales = rf.Scales(jnp.asarray(100.0), jnp.asarray(300.0))
    obj = rf.Objective.of("P_elec_peak_W")
    options = model.ModelOptions()
    _, g, true = rf.smoothed_problem(u, z0, mask, lo, hi, motor, g400, options, obj, 1e-3, scales)
    e = float(model.evaluate(design, motor, g400, options).E_elec_J)
    _, gc, truec = rf.smoothed_problem(u, z0, mask, lo, hi, motor, g400, options, obj, 1e-3, scales,
                                       cap=jnp.asarray(0.5 * e))
    assert gc.shape == (len(g) + 1,) and np.allclose(gc[:-1], g) and float(gc[-1]) == pytest.approx(1.0, rel=1e-9)
    assert float(truec[-1]) == float(gc[-1])
    res = rf.refine(design, motor, g400, FAST, free="pea", objective="P_elec_peak_W", energy_cap=0.5 * e)
    assert not bool(res.start_feasible[0])  # over the cap: infeasible, whatever its limits
    assert not bool(res.feasible[0]) or float(res.metrics["E_elec_J"][0]) <= 0.5 * e
    with pytest.raises(InputError, match="energy_cap"):
        rf.refine(design, motor, g400, FAST, free="pea", energy_cap=0.0)


def test_the_source_says_where_the_pattern_search_improved_the_optimizers_pick(catalog):
    """``search``: a row the search made better is its pick's name and "+search", in full whatever the
    name's length (a NumPy string array once cut "best-iterate+search" to "best-iterate"); a row it
    left alone keeps its pick's name and value."""
    from ankle_jax.physics import gait as gait_mod

    g = gait_mod.load("winter1991")
    rng = np.random.default_rng(0)
    B = 12
    starts = model.Design.make(rng.uniform(150, 350, B), k_s=np.full(B, np.inf), k_p=rng.uniform(200, 800, B),
                               theta_eq_deg=rng.uniform(-5, 3, B))
    opts = rf.RefineOptions(rounds=2, steps=10)
    alone = rf.refine(starts, catalog["RE40"], g, opts, free="pea")
    searched = rf.refine(starts, catalog["RE40"], g, opts, free="pea", search=20)
    improved = searched.feasible & (searched.objective < alone.objective)
    assert improved.any() and (alone.source[improved] != "end").any()  # a longer name than "end" was improved
    for a, s, better in zip(alone.source, searched.source, improved):
        assert str(s) == (f"{a}+search" if better else str(a))

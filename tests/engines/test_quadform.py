"""The plain grid's reduced argmin on the drive engine's quadratic forms against the grid engine's."""

import copy

import jax.numpy as jnp
import numpy as np
import pytest

from ankle_jax import space
from ankle_jax.engine import grid
from ankle_jax.engine.drive_sweep import DriveArrays
from ankle_jax.engine.grid import _quadform
from ankle_jax.physics import model

GRID = {"topology": "sea_ups", "reduce": ["k_p", "theta_eq_deg"], "gait": {"samples": 400},
        "axes": {"n": {"logspace": [50, 800, 7]}, "k_s": [300.0, "inf"],
                 "k_p": {"linspace": [0, 1500, 16]}, "theta_eq_deg": {"linspace": [-10, 10, 7]}}}

CASES = {
    # many designs past the voltage limit, groups with nothing feasible (the least E_elec kept)
    "low_u_max": {"model": {"u_max": 30.0}},
    # θ_eq past the gait's range (the parallel spring never engages, every k_p ties in E_elec), the
    # driver's current limit below the motors' and the constant-efficiency gearbox
    "ties_driver": {"axes": {**GRID["axes"], "theta_eq_deg": [-4.0, 0.0, 40.0, 60.0]},
                    "model": {"driver_current": 20.0, "gearbox_efficiency": "constant"}},
    "pea": {"topology": "pea", "axes": {"n": {"logspace": [40, 900, 7]}, "k_p": {"linspace": [0, 1600, 16]},
                                        "theta_eq_deg": {"linspace": [-12, 12, 7]}},
            "model": {"u_max": 36.0, "smoothing": 0.02, "parallel": "bidirectional"}},
}


def _grid_argmin(spec, gait, catalog):
    plan = grid.make_plan(spec, gait, catalog)
    out = [grid.compute_chunk(plan, c) for c in range(plan.n_chunks)]
    keys = ("argmin_k_p", "argmin_theta_eq_deg", "feasible")
    if "k_s" not in spec.axes:  # the cube drops the absent axis; the quadratic forms keep it (rigid)
        return {k: np.concatenate([o[k] for o in out], axis=-1)[..., None] for k in keys}
    return {k: np.concatenate([o[k] for o in out], axis=-1) for k in keys}


def _float64_tie(spec, catalog, gait, m, g, s, picks):
    """Whether two designs of one group are within float32 rounding of each other in E_elec (same
    feasibility), or one of them within rounding of a limit: what the two formulations may decide
    differently. ``picks``: two (k_p index, θ_eq index)."""
    ax = grid.internal_axes(spec)
    mot = catalog[spec.motors[m]]
    ks = ax["k_s"][s]
    rows = []
    for ip, iq in picks:
        d = model.Design(jnp.float64(ax["n"][g]), jnp.float64(0.0 if np.isinf(ks) else 1.0 / ks),
                         jnp.float64(ax["k_p"][ip]), jnp.float64(np.deg2rad(ax["theta_eq_deg"][iq])))
        rows.append(model.evaluate(d, mot, gait, spec.options))
    (a, b) = rows
    near_limit = any(abs(float(getattr(r, k)) - 1.0) < 1e-5 for r in rows
                     for k in ("speed_ratio", "rms_torque_ratio", "peak_current_ratio", "voltage_ratio"))
    tie = bool(a.feasible) == bool(b.feasible) and abs(float(a.E_elec_J) - float(b.E_elec_J)) <= 1e-6 * abs(float(a.E_elec_J))
    return near_limit or tie


@pytest.mark.parametrize("case", sorted(CASES))
def test_quadform_argmin_equals_grid_reduced_argmin(g400, catalog, x64, case):
    """Per (motor, n, k_s) the same argmin over (k_p, θ_eq) and feasibility as the grid engine's
    reduced sweep; a group where they differ must be a float32 tie (checked in float64)."""
    doc = copy.deepcopy(GRID) | copy.deepcopy(CASES[case])
    spec = space.GridSpec.from_dict(doc)
    assert _quadform.supports(spec)
    want = _grid_argmin(spec, g400, catalog)
    got = _quadform.reduced_argmin(spec, g400, catalog)
    assert got["feasible"].shape == want["feasible"].shape
    differ = np.argwhere((got["argmin_k_p"] != want["argmin_k_p"])
                         | (got["argmin_theta_eq_deg"] != want["argmin_theta_eq_deg"])
                         | (got["feasible"] != want["feasible"].astype(bool)))
    for m, g, s in differ:
        picks = [(int(r["argmin_k_p"][m, g, s]), int(r["argmin_theta_eq_deg"][m, g, s])) for r in (got, want)]
        assert _float64_tie(spec, catalog, g400, m, g, s, picks), (case, (m, g, s), picks)
    assert len(differ) <= max(1, want["feasible"].size // 100), (case, len(differ))
    n_feasible = int(np.sum(want["feasible"]))
    assert 0 < n_feasible < want["feasible"].size or case != "low_u_max"  # both kinds of group present
    assert n_feasible > 0


def test_deeper_checks_find_the_same_argmin(monkeypatch, g400, catalog, x64):
    """Without the peaks' lower bounds and with one candidate per group in the first pass, many
    groups go to the deeper check of every candidate in order: the same argmins as the default."""
    spec = space.GridSpec.from_dict(copy.deepcopy(GRID) | CASES["low_u_max"])
    base = _quadform.reduced_argmin(spec, g400, catalog)
    monkeypatch.setattr(_quadform, "K", 1)
    monkeypatch.setattr(_quadform, "_bounds_ok", lambda c, n, d, reps, options: jnp.ones(c.shape[:2] + reps.shape[:1], bool))
    _quadform._main_fn.cache_clear()
    stats = {}
    deep = _quadform.reduced_argmin(spec, g400, catalog, stats=stats)
    _quadform._main_fn.cache_clear()
    assert stats["deeper_groups"] > 0
    for k in base:
        assert np.array_equal(base[k], deep[k]), k


def test_ideal_drives_are_the_paper_motors(catalog):
    motors = catalog.subset(["RE40", "RE50"]).motors
    d = DriveArrays.ideal(motors, driver_current=10.0)
    assert np.array_equal(d.r_g, [1.0, 1.0]) and np.array_equal(d.eta_s, [1.0, 1.0])
    assert np.all(np.isinf(d.gb_cont)) and np.all(np.isinf(d.gb_int)) and np.all(np.isnan(d.rth))
    np.testing.assert_array_equal(d.J, np.asarray(motors.J_m) + np.asarray(motors.J_tr))
    np.testing.assert_array_equal(d.i_max, np.minimum(np.asarray(motors.current_max), 10.0))
    np.testing.assert_array_equal(d.i_cont, np.asarray(motors.torque_cont) / np.asarray(motors.k_t))


def test_supports_only_the_argmin_over_k_p_and_theta(g400, catalog):
    assert not _quadform.supports(space.GridSpec.from_dict({**GRID, "model": {"switch_width": 2.0}}))
    assert not _quadform.supports(space.GridSpec.from_dict({**GRID, "reduce": ["k_p"]}))


def test_float32_reorders_a_feasible_group_float64_does_not(g400, catalog, x64):
    """A group of the 2e8-design benchmark grid (RE50, n = 50·16^(26/99), k_s = 100·20^(86/98), every
    k_p and θ_eq of it): in float64 the quadratic forms keep the grid engine's design (k_p index 39);
    in float32 they kept index 38 on the benchmark machine, 3.3e-5 above it in E_elec (cᵀGc's float32
    rounding, not the formulation): whatever float32 keeps is feasible and within 1e-4 of it."""
    n, ks = 50.0 * 16.0 ** (26 / 99), 100.0 * 20.0 ** (86 / 98)
    doc = {"topology": "sea_ups", "reduce": ["k_p", "theta_eq_deg"], "gait": {"samples": 400},
           "axes": {"n": [n], "k_s": [ks], "k_p": {"linspace": [0, 1500, 100]},
                    "theta_eq_deg": {"linspace": [-10, 10, 100]}}}
    spec = space.GridSpec.from_dict(doc)
    assert spec.motors[1] == "RE50"
    plan = grid.make_plan(spec, g400, catalog, dtype=jnp.float64)
    want = grid.compute_chunk(plan, 0)
    assert (int(want["argmin_k_p"][1, 0, 0]), int(want["argmin_theta_eq_deg"][1, 0, 0])) == (39, 45)
    got = _quadform.reduced_argmin(spec, g400, catalog, dtype=jnp.float64)
    assert (int(got["argmin_k_p"][1, 0, 0]), int(got["argmin_theta_eq_deg"][1, 0, 0])) == (39, 45)
    got = _quadform.reduced_argmin(spec, g400, catalog, dtype=jnp.float32)
    ax = grid.internal_axes(spec)

    def energy(ip, iq):
        m = model.evaluate(model.Design(jnp.float64(n), jnp.float64(1.0 / ks), jnp.float64(ax["k_p"][ip]),
                                        jnp.float64(np.deg2rad(ax["theta_eq_deg"][iq]))), catalog["RE50"], g400)
        assert bool(m.feasible)
        return float(m.E_elec_J)

    e32 = energy(int(got["argmin_k_p"][1, 0, 0]), int(got["argmin_theta_eq_deg"][1, 0, 0]))
    assert energy(39, 45) <= e32 <= energy(39, 45) * (1 + 1e-4)

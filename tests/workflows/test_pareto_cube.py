"""Pareto fronts of cubes (``pareto_front``): exact against brute force, stored, block-size free."""

import numpy as np
import pytest

import ankle_jax as aj
from ankle_jax import workflows
from ankle_jax.store import cube as cube_mod
import drives_oracle
from oracle import brute_force, first_per_vector


def test_front_is_exact_and_stored(pea_cube, copy_cube):
    path = copy_cube(pea_cube)
    f = aj.pareto(path, "E_elec_J,P_elec_peak_W,k_p:max")
    assert f.senses == ("min", "min", "max") and f.complete and len(f) == len(f.table["flat_index"])
    with cube_mod.open(path) as c:
        vals = {k: np.asarray(c[k][...]).reshape(-1) for k in ("E_elec_J", "P_elec_peak_W", "feasible")}
        kp = c.designs(np.arange(int(np.prod(c.shape))))["k_p"]
    feas = np.flatnonzero(vals["feasible"].astype(bool))
    F = np.stack([vals["E_elec_J"], vals["P_elec_peak_W"], kp], axis=1)[feas].astype(np.float64)
    ref = first_per_vector(F, brute_force(F, ("min", "min", "max")))
    assert sorted(f.table["flat_index"].tolist()) == sorted(feas[ref].tolist())
    arrays, attrs = cube_mod.read_group(path, "pareto")
    assert list(attrs["objectives"]) == ["E_elec_J", "P_elec_peak_W", "k_p"] and list(attrs["senses"])[2] == "max"
    assert sorted(arrays["flat_index"].tolist()) == sorted(f.table["flat_index"].tolist())
    for k in ("motor", "n", "k_s", "k_p", "theta_eq_deg", "E_elec_J", "P_elec_peak_W"):
        assert k in arrays
    derived = aj.pareto(path, ("E_elec_J", "motor_speed_peak_rpm"), store=False)  # a derived objective
    assert np.all(derived.table["motor_speed_peak_rpm"] > 0)


def test_front_independent_of_block_size(pea_cube):
    """Many small blocks (per-block fronts merged) give the same front as one block."""
    names = ("E_elec_J", "P_elec_peak_W", "reflected_inertia_kgm2")
    one = workflows.pareto_front(pea_cube, names, store=False, block_cells=1 << 24)
    many = workflows.pareto_front(pea_cube, names, store=False, block_cells=300)
    for k in one.table:
        assert np.array_equal(one.table[k], many.table[k]), k


@pytest.mark.parametrize("objectives, field, words", [
    ("E_elec_J,bogus", "objectives[1]", "unknown objective 'bogus'"),
    ("E_elec_J", "objectives", "2 to 4"),
    ("E_elec_J,n:sideways", "objectives[1]", "sense"),
    ("E_elec_J,k_s", "objectives[1]", "axis 'k_s' is not in the cube"),
])
def test_bad_objectives_name_the_item(pea_cube, objectives, field, words):
    with pytest.raises(aj.InputError) as e:
        aj.pareto(pea_cube, objectives, store=False)
    assert e.value.field == field and words in str(e.value)


def test_no_feasible_design_writes_nothing(infeasible_cube, tmp_path):
    with pytest.raises(aj.InputError, match="no feasible design"):
        aj.pareto(infeasible_cube)
    assert cube_mod.read_group(infeasible_cube, "pareto") is None
    with pytest.raises(aj.InputError, match="no such file"):
        aj.pareto(tmp_path / "missing.h5")


def test_the_default_front_counts_the_energy_the_cube_counts(tmp_path, run_cli):
    """A cube swept without regeneration (plain, or over a set) fronts the energy without it by
    default, as its best and ranking count it; a cube with regeneration the energy with it."""
    grid = ('topology = "pea"\nmotors = ["RE40", "RE50"]\n{regen}[axes]\n'
            'n = {{logspace = [60, 600, 6]}}\nk_p = [0, 300, 600]\ntheta_eq_deg = [-4, 0]\n')
    for regen in (True, False):
        spec = tmp_path / f"g{regen}.toml"
        spec.write_text(grid.format(regen="" if regen else "regen = false\n"))
        plain, day = tmp_path / f"p{regen}.h5", tmp_path / f"s{regen}.h5"
        assert run_cli("sweep", spec, "-o", plain, "--quiet").exit_code == 0
        assert run_cli("sweep", spec, "--gait-set", "day", "-o", day, "--quiet", "--mass", "60").exit_code == 0
        e = "E_elec_J" if regen else "E_elec_noregen_J"
        assert workflows.default_objectives(plain) == f"{e},P_elec_peak_W"
        assert aj.pareto(plain, store=False).objectives == (e, "P_elec_peak_W")
        assert workflows.front_values(plain)[0] == (e, "P_elec_peak_W")
        e_day = "E_elec_weighted_J" if regen else "E_elec_noregen_weighted_J"
        assert workflows.default_objectives(day) == f"{e_day},P_elec_peak_W_worst"
        if aj.open_dataset(day)["feasible_all"].values.any():
            assert aj.pareto(day, store=False).objectives == (e_day, "P_elec_peak_W_worst")


@pytest.mark.parametrize("reduce", [[], ["k_p"]])
def test_a_front_on_the_actuator_mass_of_a_plain_cube_is_exact(make_cube, reduce):
    """A plain cube stores no mass: its front on (E_elec_J, actuator_mass_kg) forms each cell's mass when
    read (its motor's and its springs', a reduced k_p's at its argmin) and is the brute force's over
    every feasible cell with the float64 mass of ``model.evaluate_drive``; spring_mass_kg likewise."""
    path = make_cube("pea", reduce=reduce) if reduce else make_cube()
    cells = sorted((c for rows in drives_oracle.plain_cells(path).values() for c in rows), key=lambda c: c[0])
    with cube_mod.open(path) as c:
        e = np.asarray(c["E_elec_J"][...], np.float64).reshape(-1)
    for name, col in (("actuator_mass_kg", 1), ("spring_mass_kg", 2)):
        f = aj.pareto(path, f"E_elec_J,{name}", store=False)
        feas = np.asarray([c[0] for c in cells if c[4]])
        F = np.stack([e[feas], np.asarray([c[col] for c in cells if c[4]])], axis=1)
        ref = first_per_vector(F, brute_force(F, ("min", "min")))
        assert sorted(f.table["flat_index"].tolist()) == sorted(feas[ref].tolist()), name
        got = dict(zip(f.table["flat_index"].tolist(), f.table[name].tolist()))
        for i, c in zip(feas[ref], np.asarray([c[col] for c in cells if c[4]])[ref]):
            assert got[int(i)] == pytest.approx(float(c), rel=1e-12), name
        assert len(f) >= 2, name  # a trade-off, not one point
    points = [{k: f.table[k][i] for k in f.table} for i in range(len(f))]  # spring_mass_kg's front
    assert drives_oracle.check_kg_prices(points, "E_elec_J", "spring_mass_kg") == len(f) - 1  # what each kg buys

"""Table II reproduced within the acceptance tolerances of the validation page (docs/validation.md)."""

import pytest

import ankle_jax as aj


@pytest.fixture(scope="module")
def rows(gait, catalog):
    _, table = aj.reproduce_table2(catalog, gait)
    return {(x["topology"], x["criterion"], x["quantity"]): x for x in table}


def rel(x):
    return abs(x["value"] - x["paper"]) / abs(x["paper"])


def test_rigid(rows):
    assert rel(rows[("rigid", "rigid", "P_mech_peak_W")]) < 0.03
    assert rel(rows[("rigid", "rigid", "E_mech_abs_J")]) < 0.02


@pytest.mark.parametrize("topology", ["sea", "pea", "sea_ups"])
@pytest.mark.parametrize("criterion", ["mec", "eec"])
def test_optima_within_tolerance(rows, topology, criterion):
    get = lambda q: rows.get((topology, criterion, q))  # noqa: E731
    for q in ("E_mech_abs_J", "E_elec_J"):
        assert rel(get(q)) < 0.05, (q, get(q))
    assert rel(get("n")) < 0.05, get("n")
    for q in ("k_s", "k_p"):
        x = get(q)
        if x is None:
            continue
        if x["paper"] == 0:
            assert x["value"] < 0.05 * 600, x  # "about 0" next to typical k_p of 600 N·m/rad
        else:
            assert rel(x) < 0.15, x
    th = get("theta_eq_deg")
    if th is not None:
        assert abs(th["value"] - th["paper"]) <= 1.5, th
    for q in ("P_mech_peak_W", "P_elec_peak_W"):
        assert rel(get(q)) < 0.20, (q, get(q))
    if criterion == "eec":
        assert get("E_elec_J")["feasible"] is True
        assert get("n")["motor"] == ("RE50" if topology == "sea" else "RE40")  # smallest feasible motor


def test_sea_ups_qualitative(rows):
    assert rows[("sea_ups", "mec", "k_p")]["value"] < 30.0
    assert rows[("sea_ups", "eec", "k_s")]["value"] >= 0.98 * 2000.0

"""Table II reproduced within the acceptance tolerances of the validation page (docs/validation.md),
and `ankle-jax reproduce --markdown` printing exactly that page's table (one computation for both)."""

import json
from pathlib import Path

import pytest
from click.testing import CliRunner

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def cli_run(tmp_path_factory):
    """`ankle-jax reproduce --markdown --json` once: (its output, its JSON rows)."""
    from ankle_jax.cli import main

    out = tmp_path_factory.mktemp("reproduce") / "t.json"
    r = CliRunner().invoke(main, ["reproduce", "--markdown", "--json", str(out)])
    assert r.exit_code == 0, r.output
    return r.output, json.loads(out.read_text())["rows"]


@pytest.fixture(scope="module")
def rows(cli_run):
    inf = lambda v: float("inf") if v is None else v  # noqa: E731  (the JSON's rigid k_s)
    return {(x["topology"], x["criterion"], x["quantity"]): {**x, "value": inf(x["value"]), "paper": inf(x["paper"])}
            for x in cli_run[1]}


def test_markdown_is_the_validation_page(cli_run):
    """`ankle-jax reproduce --markdown` prints exactly the table of docs/validation.md."""
    output, json_rows = cli_run
    lines = [ln for ln in output.splitlines() if ln.strip()]
    assert any(ln.startswith("reproduce: Table II") and "done in" in ln for ln in lines), output
    table = [ln for ln in output.splitlines() if ln.startswith("|")]
    page = (ROOT / "docs" / "validation.md").read_text().splitlines()
    start = page.index(table[0])
    assert page[start:start + len(table)] == table
    assert len(json_rows) == len(table) - 2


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

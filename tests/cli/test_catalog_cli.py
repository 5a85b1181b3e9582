"""``ankle-jax evaluate --catalog`` (catalog drives) and ``ankle-jax catalog list``."""

import json

import pytest

from catalogs import COMPAT3, GEARS3, GOOD_G, GOOD_M, MOTORS3, folder

DRIVE = ("evaluate", "--catalog", "mgdb", "--motor", "MM_148867", "--gearbox", "MM_223097", "--stage-ratio", "1.667",
         "--driver-current", "23.4", "--u-max", "48")


def test_evaluate_a_catalog_drive(run_cli, tmp_path):
    out = tmp_path / "out.json"
    r = run_cli(*DRIVE, "--json", out)
    assert r.exit_code == 0, r.output
    doc = json.loads(out.read_text())
    for key in ("E_elec_J", "feasible", "rms_torque_ratio", "actuator_mass_kg", "gearbox_torque_ratio",
                "gearbox_peak_torque_ratio", "winding_temperature_C", "n"):
        assert key in doc
    assert doc["n"] == pytest.approx(150 * 1.667) and doc["actuator_mass_kg"] == pytest.approx(0.48 + 0.92)
    assert doc["drive"]["gearbox_row"]["ratio"] == 150.0 and doc["drive"]["efficiency"] == pytest.approx(0.68)
    name = "Maxon 148867 (RE 40 Ø40 mm) + Maxon 223097 (Planetary Gearhead GP 52 C Ø52 mm) 150:1"
    assert doc["drive"]["name"] == name and f"  drive: {name}" in r.output



def test_evaluate_a_catalog_drive_over_a_gait_set(run_cli, tmp_path):
    """--gait-set with a catalog drive: every condition carries the drive's keys, and the day's
    feasibility and binding condition count the gearbox limits."""
    out = tmp_path / "day.json"
    r = run_cli(*DRIVE, "--topology", "pea", "--kp", "528", "--theta-eq", "-2", "--gait-set", "day", "--json", out)
    assert r.exit_code == 0, r.output
    doc = json.loads(out.read_text())
    assert doc["gearbox"] == "MM_223097" and doc["n"] == pytest.approx(150 * 1.667)
    conds = doc["conditions"]
    assert all("gearbox_peak_torque_ratio" in c and "actuator_mass_kg" in c for c in conds.values())
    assert doc["feasible"] == all(c["feasible"] for c in conds.values()) and "gb_Tpk" in r.output
    ratios = ("speed_ratio", "rms_torque_ratio", "peak_current_ratio", "voltage_ratio", "gearbox_torque_ratio",
              "gearbox_peak_torque_ratio")
    assert doc["binding_condition"] == max(conds, key=lambda n: max(conds[n][k] for k in ratios))

def test_toml_evaluate_keeps_its_keys(run_cli, tmp_path):
    out = tmp_path / "t.json"
    assert run_cli("evaluate", "--n", "200", "--json", out).exit_code == 0
    assert "actuator_mass_kg" not in json.loads(out.read_text())


@pytest.mark.parametrize("args, words", [
    (("--motor", "MM_NOPE"), ["--motor", "MM_NOPE"]),
    (("--gearbox", "FH_42GPT_R3.6:1"), ["--gearbox", "does not fit"]),
    (("--stage-ratio", "0"), ["--stage-ratio"]),
    (("--n", "100"), ["--n", "leave --n out"]),
    (("--driver-current", "-1"), ["--driver-current"]),
])
def test_evaluate_bad_drive_is_one_line(run_cli, tmp_path, args, words):
    out = tmp_path / "x.json"
    r = run_cli(*DRIVE, *args, "--json", out)
    assert r.one_line_error(*words), r.output
    assert not out.exists()


def test_evaluate_bad_user_row_is_one_line(run_cli, tmp_path):
    bad = folder(tmp_path, GOOD_M.replace(",0.2,1e-4", ",-0.2,1e-4"), GOOD_G, "CU_M1,CU_G1\n")
    out = tmp_path / "x.json"
    r = run_cli("evaluate", "--catalog", bad, "--motor", "CU_M1", "--gearbox", "CU_G1", "--json", out)
    assert r.one_line_error("--catalog", "my_motors.csv:2", "'R'"), r.output
    assert not out.exists()


def test_catalog_list_filter_and_json(run_cli, tmp_path):
    out = tmp_path / "l.json"
    r = run_cli("catalog", "list", "--filter", 'type == "BLDC" and mass_kg <= 0.6', "--json", out, "--limit", "2")
    assert r.exit_code == 0, r.output
    doc = json.loads(out.read_text())
    assert doc["count"] == len(doc["rows"]) > 2 and all(x["mass_kg"] <= 0.6 for x in doc["rows"])
    assert "skipped 42 rows" in r.output


@pytest.mark.parametrize("expr, words", [("mass_kg < 0", ["--filter", "matches none"]),
                                         ("__import__('os')", ["--filter", "not allowed"]),
                                         ("weight < 1", ["--filter", "unknown field 'weight'"])])
def test_catalog_list_bad_filter_is_one_line(run_cli, tmp_path, expr, words):
    out = tmp_path / "l.json"
    r = run_cli("catalog", "list", "--filter", expr, "--json", out)
    assert r.one_line_error(*words), r.output
    assert not out.exists()


@pytest.mark.parametrize("expr, words", [(" and ".join(["mass_kg > 0"] * 53_000), ["--filter", "at most 4000"]),
                                         ("not " * 990 + "mass_kg > 0", ["--filter", "nested more than 32"]),
                                         ("   ", ["--filter", "empty filter expression"])],
                         ids=["850KB", "not-x990", "blank"])
def test_catalog_list_unbounded_filter_is_one_line(run_cli, tmp_path, expr, words):
    r = run_cli("catalog", "list", "--filter", expr)
    assert r.one_line_error(*words), r.output[:500]
    assert len(r.output) < 500


def test_catalog_list_warns_of_user_values_in_other_units(run_cli, tmp_path):
    cat = folder(tmp_path, GOOD_M.replace(",0.05,0.2,", ",60.3,0.2,"), GOOD_G, "CU_M1,CU_G1\n")
    r = run_cli("catalog", "list", "--catalog", cat)
    assert r.exit_code == 0, r.output
    assert "warning: " in r.output and "motor CU_M1: k_t = 60.3 (plausible 0.001-1); check its units" in r.output


def _drive_spec(tmp_path, cat_dir, extra=""):
    spec = tmp_path / "drives.toml"
    spec.write_text(f'catalog = "{cat_dir}"\nmotor_filter = "mass_kg <= 1"\nobjective = "actuator_mass_kg"\n{extra}'
                    '[axes]\nstage_ratio = [1.0, 2.5, 6.0]\nk_s = [400.0, "inf"]\nk_p = [0.0, 300.0]\n'
                    'theta_eq_deg = [0.0]\n[gait]\nsamples = 100\n[model]\ndriver_current = 40.0\nu_max = 60.0\n')
    return spec


def test_drives_command_lists_the_best_drives(run_cli, tmp_path):
    (tmp_path / "cat").mkdir()
    cat_dir = folder(tmp_path / "cat", MOTORS3, GEARS3, COMPAT3)
    out = tmp_path / "best.json"
    r = run_cli("drives", _drive_spec(tmp_path, cat_dir), "--top", "2", "--json", out, "--quiet")
    assert r.exit_code == 0, r.output
    doc = json.loads(out.read_text())
    assert len(doc["best"]) == 2 and doc["best"][0]["actuator_mass_kg"] <= doc["best"][1]["actuator_mass_kg"]
    assert doc["best"][0]["motor"] in doc["catalog_rows"]["motors"] and doc["objective"] == "actuator_mass_kg"
    r = run_cli("drives", _drive_spec(tmp_path, cat_dir, 'colour = "red"\n'), "--quiet")
    assert r.one_line_error("colour"), r.output


def test_a_winding_over_its_limit_is_flagged_even_where_it_is_not_a_constraint():
    """best/drives lines: a winding temperature above max_winding_C is said, with thermal_limit off too."""
    from ankle_jax.cli._options import drive_metrics_text as metrics_text

    row = {"E_elec_J": 20.0, "actuator_mass_kg": 0.5, "winding_temperature_C": 160.0,
           "winding_temperature_ratio": 1.3, "feasible": 1.0}
    assert "WINDING OVER ITS LIMIT (thermal_limit off: not a constraint)" in metrics_text(row)
    assert "WINDING" not in metrics_text({**row, "winding_temperature_ratio": 0.9})
    assert "WINDING" not in metrics_text({**row, "winding_temperature_ratio": float("nan")})  # no thermal data
    day = {**row, "conditions": {}, "E_elec_weighted_J": 7.2e4, "system_mass_kg": 0.9, "binding_condition": "fast",
           "binding_constraint": "U"}
    assert "WINDING OVER ITS LIMIT" in metrics_text(day)

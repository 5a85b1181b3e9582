"""The command line: evaluate's JSON, and one-line errors with non-zero exit for bad input."""

import json
import math
import subprocess
import sys

import numpy as np
import pytest
from click.testing import CliRunner

from ankle_jax.cli import main

KEYS = ["P_mech_peak_W", "E_mech_abs_J", "P_elec_peak_W", "E_elec_J", "E_elec_noregen_J", "speed_ratio",
        "rms_torque_ratio", "peak_current_ratio", "voltage_ratio", "feasible", "reflected_inertia_kgm2",
        "mean_motor_efficiency"]


def run(*args):
    return CliRunner().invoke(main, list(args), catch_exceptions=False)


def test_evaluate_json_and_timeseries(tmp_path, gait, catalog):
    from ankle_jax import model

    out, ts = tmp_path / "m.json", tmp_path / "ts.csv"
    r = run("evaluate", "--topology", "pea", "--n", "251", "--kp", "564", "--theta-eq", "-1", "--motor", "RE40",
            "--json", str(out), "--timeseries", str(ts))
    assert r.exit_code == 0, r.output
    data = json.loads(out.read_text())
    for k in KEYS:
        assert k in data
    ref = model.evaluate(model.Design.make(251.0, k_p=564.0, theta_eq_deg=-1.0), catalog["RE40"], gait)
    assert data["E_elec_J"] == pytest.approx(float(ref.E_elec_J), rel=1e-12)
    assert data["feasible"] is True
    table = np.genfromtxt(ts, delimiter=",", names=True)
    assert table.shape == (gait.samples,) and "current_A" in table.dtype.names


def test_rigid_infinite_ks_and_no_regen(tmp_path):
    out = tmp_path / "m.json"
    r = run("evaluate", "--topology", "rigid", "--n", "375", "--ks", "inf", "--no-regen", "--json", str(out))
    assert r.exit_code == 0, r.output
    data = json.loads(out.read_text())
    assert data["design"]["k_s"] is None and data["regeneration"] is False
    assert data["E_elec_noregen_J"] > data["E_elec_J"]


def _bad_csv(tmp_path, kind):
    p = tmp_path / f"{kind}.csv"
    rows = [(t, 10 * math.sin(2 * math.pi * t), math.cos(2 * math.pi * t)) for t in np.arange(31) / 30]
    if kind == "missing":
        text = "time_s,ankle_angle_deg\n" + "\n".join(f"{t},{a}" for t, a, _ in rows)
    elif kind == "nan":
        rows[4] = (rows[4][0], float("nan"), 0.0)
    elif kind == "order":
        rows[4] = (0.0, 1.0, 0.0)
    elif kind == "short":
        rows = rows[:10]
    if kind != "missing":
        text = "time_s,ankle_angle_deg,ankle_moment_Nm_per_kg\n" + "\n".join(f"{t},{a},{m}" for t, a, m in rows)
    p.write_text(text)
    return str(p)


@pytest.mark.parametrize("case", ["missing", "nan", "order", "short", "n0", "nneg", "ksneg", "kpneg", "motor",
                                  "unreadable", "dir", "topology_mismatch", "badfloat", "motorsfile"])
def test_bad_input_one_line_nonzero(tmp_path, case):
    base = ["evaluate", "--topology", "sea_ups", "--n", "250"]
    args = {
        "n0": ["evaluate", "--n", "0"],
        "nneg": ["evaluate", "--n", "-3"],
        "ksneg": base + ["--ks", "-10"],
        "kpneg": base + ["--kp", "-1"],
        "motor": base + ["--motor", "RE99"],
        "unreadable": base + ["--gait", str(tmp_path / "none.csv")],
        "dir": base + ["--gait", str(tmp_path)],
        "topology_mismatch": ["evaluate", "--topology", "pea", "--n", "250", "--ks", "300"],
        "badfloat": ["evaluate", "--n", "abc"],
        "motorsfile": base + ["--motors-file", str(tmp_path / "none.toml")],
    }.get(case) or base + ["--gait", _bad_csv(tmp_path, case)]
    r = CliRunner().invoke(main, args)
    assert r.exit_code == 2, r.output
    assert r.exception is None or isinstance(r.exception, SystemExit)
    lines = [ln for ln in r.output.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: "), r.output
    assert "Traceback" not in r.output and "nan" not in lines[0].split("error:")[0]


def test_subprocess_error_is_one_line(tmp_path):
    """The installed console script: one line on stderr, nothing on stdout, exit 2."""
    p = subprocess.run([sys.executable, "-m", "ankle_jax", "evaluate", "--n", "-1"], capture_output=True, text=True)
    assert p.returncode == 2
    assert p.stdout == "" and len(p.stderr.strip().splitlines()) == 1 and "--n" in p.stderr

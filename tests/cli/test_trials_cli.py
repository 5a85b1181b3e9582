"""``ankle-jax gait import`` and ``evaluate --strides``: one command per trial, one-line errors, nothing written."""

from __future__ import annotations

import json

import numpy as np
import pytest

import ankle_jax as aj
from ankle_jax._data import data_path
from ankle_jax.physics import gaitset

import trials_synth as synth

REAL = data_path("opensim_subject01_walk")
REAL_ARGS = ("--ik", REAL / "subject01_walk_IK.mot", "--id", REAL / "subject01_walk_ID.sto",
             "--grf", REAL / "subject01_walk_grf.mot", "--loads", REAL / "subject01_walk_grf.xml")
PEA = ("--topology", "pea", "--n", "248", "--kp", "528", "--theta-eq", "-2")


def _synth_args(trial):
    return ("--ik", trial.ik, "--id", trial.id, "--grf", trial.grf, "--loads", trial.loads)


def test_real_trial_imports_with_one_command(run_cli, tmp_path):
    out = tmp_path / "s01.csv"
    r = run_cli("gait", "import", *REAL_ARGS, "--side", "both", "--mass", "72.6", "-o", out, "--json",
                tmp_path / "s01.json")
    assert r.exit_code == 0, r.output
    assert "2 right and left stride(s)" in r.output and "heel strikes at 0.6182, 1.8522 s" in r.output
    g = aj.load_gait(out, mass=72.6)
    assert abs(g.stride_time - 1.2238) < 1e-3
    doc = json.loads((tmp_path / "s01.json").read_text())
    assert doc["strides"] == 2 and [s["trial"] for s in doc["accepted"]] == ["subject01_walk:right",
                                                                             "subject01_walk:left"]
    r = run_cli("evaluate", *PEA, "--strides", tmp_path / "s01_strides.csv", "--feasible-at", "p95",
                "--json", tmp_path / "e.json")
    assert r.exit_code == 0, r.output
    assert "mean" in r.output and "worst" in r.output and "(at p95;" in r.output
    e = json.loads((tmp_path / "e.json").read_text())
    assert e["strides_file"]["strides"] == 2 and e["feasible_at"] == "p95"
    per = np.array(e["per_stride"]["E_elec_J"])
    assert e["summary"]["E_elec_J"]["worst"] == per.max() and abs(e["summary"]["E_elec_J"]["mean"] - per.mean()) < 1e-9
    # a catalog drive over the strides: evaluate_drive in each, its limits and metrics; the same numbers as the
    # strides file taken as a set (--gait-set), stride by stride
    from catalogs import COMPAT3, GEARS3, MOTORS3, folder

    (tmp_path / "cat").mkdir()
    cat = folder(tmp_path / "cat", MOTORS3, GEARS3, COMPAT3)
    drive = ("--topology", "pea", "--kp", "300", "--theta-eq", "0", "--catalog", cat, "--motor", "CU_A",
             "--gearbox", "CU_G35", "--stage-ratio", "4", "--stage-efficiency", "0.9")
    r = run_cli("evaluate", *drive, "--strides", tmp_path / "s01_strides.csv", "--json", tmp_path / "d.json")
    assert r.exit_code == 0, r.output
    assert "gearbox=CU_G35" in r.output and "actuator_mass_kg" in r.output and "gearbox_peak_torque_ratio" in r.output
    d = json.loads((tmp_path / "d.json").read_text())
    r = run_cli("evaluate", *drive, "--gait-set", tmp_path / "s01_strides.csv", "--json", tmp_path / "ds.json")
    assert r.exit_code == 0, r.output
    day = json.loads((tmp_path / "ds.json").read_text())["conditions"]
    for k in ("E_elec_J", "gearbox_torque_ratio", "winding_temperature_C", "actuator_mass_kg"):
        assert d["per_stride"][k] == pytest.approx([day[c][k] for c in ("stride_1", "stride_2")], rel=1e-12), k
    assert d["feasible"] == all(day[c]["feasible"] for c in ("stride_1", "stride_2")) and d["gearbox"] == "CU_G35"


def test_as_set_writes_a_gait_set_that_loads_back(run_cli, tmp_path):
    t1, _ = synth.write_trial(tmp_path, name="p_slow_1")
    t2, _ = synth.write_trial(tmp_path, name="p_fast_1", durations=[1.0, 1.02, 0.98, 1.0], seed=1)
    args = ("gait", "import", *_synth_args(t1), *_synth_args(t2), "--side", "right", "--mass", "75",
            "--as-set", "--group", "slow=*slow*", "--group", "fast=*fast*", "-o", tmp_path / "day.toml")
    r = run_cli(*args)
    assert r.exit_code == 0, r.output
    s = gaitset.load(tmp_path / "day.toml")
    assert s.names == ("slow", "fast") and list(s.weights) == [6.0, 4.0]  # stride counts
    assert (tmp_path / "day_fast_strides.csv").exists()
    r = run_cli(*args, "--weight", "slow=1000", "--weight", "fast=200")
    assert r.exit_code == 0, r.output
    assert list(gaitset.load(tmp_path / "day.toml").weights) == [1000.0, 200.0]
    r = run_cli("evaluate", *PEA, "--gait-set", tmp_path / "day.toml")
    assert r.exit_code == 0, r.output


def _cut_rows(path, t_end):
    """Keep the rows of an OpenSim file up to t_end (nRows kept consistent)."""
    lines = path.read_text().splitlines()
    end = next(i for i, ln in enumerate(lines) if ln.strip() == "endheader")
    body = [ln for ln in lines[end + 2:] if ln.strip() and float(ln.split()[0]) <= t_end]
    head = [f"nRows={len(body)}" if ln.startswith("nRows=") else ln for ln in lines[:end + 2]]
    path.write_text("\n".join(head + body) + "\n")


def _copy_real(tmp_path):
    for f in REAL.iterdir():
        (tmp_path / f.name).write_bytes(f.read_bytes())
    return ("--ik", tmp_path / "subject01_walk_IK.mot", "--id", tmp_path / "subject01_walk_ID.sto",
            "--grf", tmp_path / "subject01_walk_grf.mot", "--loads", tmp_path / "subject01_walk_grf.xml")


def _bad_no_full_stride(tmp_path):
    args = _copy_real(tmp_path)
    _cut_rows(tmp_path / "subject01_walk_IK.mot", 1.5)
    _cut_rows(tmp_path / "subject01_walk_ID.sto", 1.5)
    return args + ("--side", "right"), ("--ik", "subject01_walk_IK.mot", "no full right stride", "1.852")


def _bad_missing_column(tmp_path):
    t, _ = synth.write_trial(tmp_path)
    return _synth_args(t) + ("--side", "left"), ("--ik", "synth_ik.mot", "no column 'ankle_angle_l'",
                                                  "columns: time, pelvis_tilt, ankle_angle_r")


def _bad_radians(tmp_path):
    t, _ = synth.write_trial(tmp_path, radians=True)
    return _synth_args(t) + ("--side", "right"), ("--ik", "synth_ik.mot", "inDegrees=yes", "radians?")


def _bad_degrees(tmp_path):
    t, _ = synth.write_trial(tmp_path, in_degrees="no")
    return _synth_args(t) + ("--side", "right"), ("--ik", "synth_ik.mot", "inDegrees=no", "degrees?")


def _bad_no_heel_strike(tmp_path):
    t, _ = synth.write_trial(tmp_path)
    return _synth_args(t) + ("--side", "right", "--threshold", "5000"), (
        "--grf", "synth_grf.mot", "no right heel strike found")


def _bad_one_heel_strike(tmp_path):
    args = _copy_real(tmp_path)
    return args[:4] + ("--side", "left"), ("--ik", "subject01_walk_IK.mot", "shorter than one stride")


def _bad_short_span(tmp_path):
    t, _ = synth.write_trial(tmp_path)
    _cut_rows(t.ik, 0.2)
    _cut_rows(t.id, 0.2)
    return _synth_args(t) + ("--side", "right"), ("--ik", "synth_ik.mot", "shorter than one stride")


def _bad_rates(tmp_path):
    t, _ = synth.write_trial(tmp_path, id_rate=50.0)
    return _synth_args(t) + ("--side", "right"), ("--id", "synth_id.sto", "50 Hz", "100 Hz", "cannot be aligned")


def _bad_offset(tmp_path):
    t, _ = synth.write_trial(tmp_path, id_shift=0.005)
    return _synth_args(t) + ("--side", "right"), ("--id", "synth_id.sto", "cannot be aligned")


def _bad_truncated(tmp_path):
    t, _ = synth.write_trial(tmp_path)
    t.id.write_text("\n".join(t.id.read_text().splitlines()[:-5]) + "\n")
    return _synth_args(t) + ("--side", "right"), ("--id", "synth_id.sto", "nRows=", "truncated")


def _bad_not_opensim(tmp_path):
    t, _ = synth.write_trial(tmp_path)
    t.ik.write_text("time,ankle_angle_r\n0,1\n")
    return _synth_args(t) + ("--side", "right"), ("--ik", "synth_ik.mot", "endheader")


def _bad_no_mapping(tmp_path):
    t, _ = synth.write_trial(tmp_path)
    return ("--ik", t.ik, "--id", t.id, "--grf", t.grf, "--side", "right"), ("--loads", "--vertical-force")


def _bad_c3d_no_vertical_channel(tmp_path):
    path, _ = synth.write_c3d(tmp_path, plates=True, fz_channel=0)
    return ("--c3d", path, "--side", "right"), ("--c3d", "synth_c3d.c3d", "force plate 1", "no vertical force channel")


def _bad_c3d_plate_side_unknown(tmp_path):
    path, _ = synth.write_c3d(tmp_path, plates=True, heels=None)
    return ("--c3d", path, "--side", "right"), ("--c3d-plate-side", "synth_c3d.c3d", "force plate 1", "RHEE")


def _bad_c3d_plate_side_ambiguous(tmp_path):
    path, _ = synth.write_c3d(tmp_path, plates=True, heels=(-150.0, -100.0))
    return ("--c3d", path, "--side", "right"), ("--c3d-plate-side", "synth_c3d.c3d", "both heel markers")


def _bad_c3d_analog_rate(tmp_path):
    path, _ = synth.write_c3d(tmp_path, plates=True, analog_rate=1050.0)
    return ("--c3d", path, "--side", "right"), ("--c3d", "synth_c3d.c3d", "1050 Hz", "not a whole multiple", "100 Hz")


def _bad_c3d_negative_offset(tmp_path):
    path, _ = synth.write_c3d(tmp_path, plates=True, offsets=-synth.ANALOG_OFFSET)
    return ("--c3d", path, "--side", "right"), ("--c3d", "synth_c3d.c3d", "negative ANALOG:OFFSET")


def _bad_c3d_no_plate_heel_strike(tmp_path):
    path, _ = synth.write_c3d(tmp_path, plates=True, events=False)
    return ("--c3d", path, "--side", "right", "--threshold", "5000"), (
        "--c3d", "synth_c3d.c3d", "no right heel strike found", "force plates", "5000 N", "Foot Strike events")


BAD = [_bad_no_full_stride, _bad_missing_column, _bad_radians, _bad_degrees, _bad_no_heel_strike,
       _bad_one_heel_strike, _bad_short_span, _bad_rates, _bad_offset, _bad_truncated, _bad_not_opensim,
       _bad_no_mapping, _bad_c3d_no_vertical_channel, _bad_c3d_plate_side_unknown, _bad_c3d_plate_side_ambiguous,
       _bad_c3d_analog_rate, _bad_c3d_negative_offset, _bad_c3d_no_plate_heel_strike]


@pytest.mark.parametrize("case", BAD, ids=[f.__name__.removeprefix("_bad_") for f in BAD])
def test_bad_input_is_one_line_and_writes_nothing(run_cli, tmp_path, case):
    args, words = case(tmp_path)
    out = tmp_path / "out"
    out.mkdir()
    r = run_cli("gait", "import", *args, "--mass", "75", "-o", out / "s.csv", "--json", out / "s.json")
    assert r.one_line_error(*words), r.output
    assert list(out.iterdir()) == []


def test_flags_that_do_not_apply_are_refused(run_cli, tmp_path):
    t, _ = synth.write_trial(tmp_path)
    base = ("gait", "import", *_synth_args(t), "--side", "right", "--mass", "75")
    assert run_cli(*base, "-o", tmp_path / "s.csv", "--group", "a=*").one_line_error("--group", "--as-set")
    assert run_cli(*base, "-o", tmp_path / "s.csv", "--as-set").one_line_error("-o", ".toml")
    assert run_cli(*base, "-o", tmp_path / "d.toml", "--as-set", "--group", "a=*", "--weight", "b=3"
                   ).one_line_error("--weight", "no group 'b'")
    assert run_cli("gait", "import", "--ik", t.ik, "--side", "right", "--mass", "75", "-o", tmp_path / "s.csv"
                   ).one_line_error("--id", "one ID file per trial")
    assert not (tmp_path / "s.csv").exists() and not (tmp_path / "d.toml").exists()
    assert run_cli(*base, "-o", tmp_path / "s.csv").exit_code == 0
    strides = tmp_path / "s_strides.csv"
    assert run_cli("evaluate", *PEA, "--feasible-at", "p95").one_line_error("--feasible-at", "only with --strides")
    assert run_cli("evaluate", *PEA, "--strides", strides, "--mass", "70").one_line_error("--mass", "--strides")
    assert run_cli("evaluate", *PEA, "--strides", strides, "--feasible-at", "q9").one_line_error("--feasible-at", "p95")
    assert run_cli("evaluate", *PEA, "--strides", tmp_path / "s.csv").one_line_error("--strides", "not a strides file")


def test_trials_file_lists_trials_groups_and_weights(run_cli, tmp_path):
    synth.write_trial(tmp_path, name="q_slow_1")
    synth.write_trial(tmp_path, name="q_fast_1", durations=[1.0, 1.02, 0.98, 1.0], seed=1)
    body = 'loads = "q_slow_1_grf.xml"\n' + "".join(
        f'[[trial]]\nik = "{n}_ik.mot"\nid = "{n}_id.sto"\ngrf = "{n}_grf.mot"\ngroup = "{g}"\n'
        for n, g in (("q_slow_1", "slow"), ("q_fast_1", "fast")))
    (tmp_path / "trials.toml").write_text(body + "[weight]\nslow = 1500\nfast = 300\n")
    base = ("gait", "import", "--trials", tmp_path / "trials.toml", "--side", "right", "--mass", "75")
    r = run_cli(*base, "--as-set", "-o", tmp_path / "day.toml")
    assert r.exit_code == 0, r.output
    s = gaitset.load(tmp_path / "day.toml")
    assert s.names == ("slow", "fast") and list(s.weights) == [1500.0, 300.0]
    r = run_cli(*base, "-o", tmp_path / "all.csv")  # without --as-set the groups' strides are pooled
    assert r.exit_code == 0 and "10 right stride(s)" in r.output, r.output
    assert run_cli(*base, "--ik", "x.mot", "-o", tmp_path / "x.csv").one_line_error("--ik", "not with --trials")
    (tmp_path / "bad.toml").write_text(body.replace('group = "fast"\n', "") + "[weight]\nslow = 1\n")
    assert run_cli("gait", "import", "--trials", tmp_path / "bad.toml", "--side", "right", "--mass", "75",
                   "-o", tmp_path / "x.csv").one_line_error("--trials", "bad.toml", "trial[1].group", "required")


def test_c3d_import_and_errors(run_cli, tmp_path):
    path, _ = synth.write_c3d(tmp_path)
    r = run_cli("gait", "import", "--c3d", path, "--side", "right", "--mass", "75", "-o", tmp_path / "c.csv")
    assert r.exit_code == 0 and "6 right stride(s)" in r.output, r.output
    assert abs(aj.load_gait(tmp_path / "c.csv", mass=75).stride_time - 1.1396) < 1e-3
    out = tmp_path / "out"
    out.mkdir()
    r = run_cli("gait", "import", "--c3d", path, "--side", "right", "--mass", "75", "--c3d-moment-positive",
                "dorsiflexor", "-o", out / "c.csv")
    assert r.one_line_error("--c3d-moment-positive", "synth_c3d.c3d", "plantarflexor positive?"), r.output
    r = run_cli("gait", "import", "--c3d", tmp_path / "none.c3d", "--side", "right", "--mass", "75", "-o", out / "c.csv")
    assert r.one_line_error("--c3d", "none.c3d"), r.output
    r = run_cli("gait", "import", *_synth_args(synth.write_trial(tmp_path)[0]), "--side", "right", "--mass", "75",
                "--c3d-moment-units", "Nm", "-o", out / "c.csv")
    assert r.one_line_error("--c3d-moment-units", "only with --c3d"), r.output
    assert list(out.iterdir()) == []


def test_grf_alone_finds_the_external_loads_that_name_it(run_cli, tmp_path):
    """The issue's form, --grf without --loads: the ExternalLoads .xml beside it whose datafile is it."""
    r = run_cli("gait", "import", "--ik", REAL / "subject01_walk_IK.mot", "--id", REAL / "subject01_walk_ID.sto",
                "--grf", REAL / "subject01_walk_grf.mot", "--side", "left", "--mass", "72.6", "-o", tmp_path / "l.csv")
    assert r.exit_code == 0 and "heel strikes at 1.2452, 2.4588 s" in r.output, r.output
    assert "subject01_walk_grf.xml" in (tmp_path / "l.csv").read_text().splitlines()[0]


def test_c3d_heel_strikes_from_plates_events_or_kinematics_reported(run_cli, tmp_path):
    """Plates and events: the plates, said on stderr and per trial in --json; events only and
    kinematics only still import; --c3d-plate-side gives the plates' feet (flag and trials file)."""
    both, hs = synth.write_c3d(tmp_path, name="both", plates=True)
    r = run_cli("gait", "import", "--c3d", both, "--side", "right", "--mass", "75", "-o", tmp_path / "b.csv",
                "--json", tmp_path / "b.json")
    assert r.exit_code == 0 and "(from the force plates)" in r.output, r.output
    doc = json.loads((tmp_path / "b.json").read_text())
    assert doc["heel_strike_source"]["both"]["source"] == "force_plates"
    assert "force plate 1" in doc["heel_strike_source"]["both"]["method"]
    assert np.all(np.abs(np.array(doc["heel_strikes_s"]["both"]) - hs) <= 1 / 100)
    for name, kw, source in (("ev", {}, "events"), ("kin", {"events": False, "kinematics": True}, "kinematic")):
        path, _ = synth.write_c3d(tmp_path, name=name, **kw)
        r = run_cli("gait", "import", "--c3d", path, "--side", "right", "--mass", "75", "-o", tmp_path / f"{name}.csv",
                    "--json", tmp_path / f"{name}.json")
        assert r.exit_code == 0 and "6 right stride(s)" in r.output, r.output
        assert json.loads((tmp_path / f"{name}.json").read_text())["heel_strike_source"][name]["source"] == source
    bare, _ = synth.write_c3d(tmp_path, name="bare", plates=True, heels=None, events=False)
    r = run_cli("gait", "import", "--c3d", bare, "--c3d-plate-side", "1=right,2=left", "--side", "right",
                "--mass", "75", "-o", tmp_path / "bare.csv")
    assert r.exit_code == 0 and "(from the force plates)" in r.output, r.output
    (tmp_path / "t.toml").write_text('[[trial]]\nc3d = "bare.c3d"\nplate_side = "1=right,2=left"\n')
    r = run_cli("gait", "import", "--trials", tmp_path / "t.toml", "--side", "right", "--mass", "75",
                "-o", tmp_path / "t.csv")
    assert r.exit_code == 0 and "6 right stride(s)" in r.output, r.output
    out = tmp_path / "out"
    out.mkdir()
    r = run_cli("gait", "import", "--c3d", bare, "--c3d-plate-side", "1=right,2=feet", "--side", "right",
                "--mass", "75", "-o", out / "x.csv")
    assert r.one_line_error("--c3d-plate-side", "plate 2", "right, left, none"), r.output
    r = run_cli("gait", "import", *_synth_args(synth.write_trial(tmp_path)[0]), "--c3d-plate-side", "1=right",
                "--side", "right", "--mass", "75", "-o", out / "x.csv")
    assert r.one_line_error("--c3d-plate-side", "only with --c3d"), r.output
    assert list(out.iterdir()) == []

"""One description of a design space: every spelling of a sweep parses into one SweepSpec.

Today's grid specs and drive specs give exactly the GridSpec / DriveSpec they gave before (so
no number moves); the unified tables give the same; contradictions and axes that do not apply
are one line naming the field.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from ankle_jax import space
from ankle_jax.errors import InputError, read_toml
from ankle_jax._data import data_path

GRID = {"topology": "sea_ups", "motors": ["RE40"], "regen": False, "reduce": ["k_p"],
        "gait": {"mass": 80, "samples": 120},
        "axes": {"n": {"logspace": [50, 800, 5]}, "k_s": [300, "inf"], "k_p": [0, 100], "theta_eq_deg": [0]}}
UNIFIED = {"topology": "sea_ups", "drives": {"motors": ["RE40"]}, "conditions": {"mass": 80, "samples": 120},
           "objective": {"metric": "E_elec_noregen_J"}, "reduce": {"axes": ["k_p"], "keep": "argmin"},
           "axes": GRID["axes"]}
DRIVES = read_toml(data_path("drives.toml"), "spec")


def _same_grid(a: space.GridSpec, b: space.GridSpec) -> None:
    fa, fb = dataclasses.asdict(a), dataclasses.asdict(b)
    fa.pop("source"), fb.pop("source")
    assert fa.keys() == fb.keys()
    for k in fa:
        if k == "axes":
            assert fa[k].keys() == fb[k].keys()
            for ax in fa[k]:
                np.testing.assert_array_equal(fa[k][ax], fb[k][ax])
        else:
            assert fa[k] == fb[k], k


def test_a_grid_spec_is_a_plain_sweep_with_the_grid_spec_it_always_gave():
    s = space.SweepSpec.from_dict(GRID)
    assert s.kind == "plain" and s.drives == "paper"
    _same_grid(s.grid, space.GridSpec.from_dict(GRID))
    assert s.grid.source == GRID  # the resume identity of existing cubes hashes this


def test_the_unified_tables_give_the_same_grid():
    _same_grid(space.SweepSpec.from_dict(UNIFIED).grid, space.GridSpec.from_dict(GRID))


def test_a_drive_spec_is_a_drive_sweep_with_the_drive_spec_it_always_gave():
    s = space.SweepSpec.from_dict(DRIVES)
    old = space.DriveSpec.from_dict(DRIVES)
    assert s.kind == "drives"
    for f in dataclasses.fields(old):
        a, b = getattr(s.drive, f.name), getattr(old, f.name)
        if isinstance(a, dict):
            assert a.keys() == b.keys() and all(np.array_equal(a[k], b[k]) for k in a if isinstance(a[k], np.ndarray))
        elif isinstance(a, np.ndarray):
            np.testing.assert_array_equal(a, b)
        else:
            assert a == b, f.name
    unified = {"drives": {k: DRIVES[k] for k in ("catalog", "motor_filter", "stage_efficiency")},
               "objective": {"metric": DRIVES["objective"]}, "axes": DRIVES["axes"], "model": DRIVES["model"]}
    np.testing.assert_array_equal(space.SweepSpec.from_dict(unified).drive.stage_ratio, old.stage_ratio)


def test_kinds_follow_drives_and_conditions():
    assert space.SweepSpec.from_dict(GRID, gait_set="natural").kind == "set"
    assert space.SweepSpec.from_dict({**UNIFIED, "conditions": {"gait_set": "day"}}).kind == "set"
    assert space.SweepSpec.from_dict(DRIVES, gait_set="day").kind == "drives_set"


def test_the_subjects_mass_reaches_every_condition_of_a_set():
    s = space.SweepSpec.from_dict({**UNIFIED, "conditions": {"gait_set": "natural", "mass": 80}})
    gs = s.conditions.load_set()
    assert {c.gait.mass for c in gs.conditions} == {80.0}
    s = space.SweepSpec.from_dict({**UNIFIED, "conditions": {"gait_set": "natural"}}, mass=62.5)
    assert {c.gait.mass for c in s.conditions.load_set().conditions} == {62.5}
    # nobody gives it: the default subject, as before
    assert {c.gait.mass for c in space.SweepSpec.from_dict(GRID | {"gait": {}}, gait_set="natural")
            .conditions.load_set().conditions} == {75.0}


def test_the_smooth_efficiency_switch_reaches_every_kind():
    """``model.switch_width`` is honoured by every engine: catalog drives and a kept front take it."""
    width = {"model": {"switch_width": 0.5}}
    drives = space.SweepSpec.from_dict({**DRIVES, **width})
    grid = {k: v for k, v in GRID.items() if k != "regen"}
    front = space.SweepSpec.from_dict({**grid, **width, "reduce": {"keep": ["front", "E_elec_J", "actuator_mass_kg"]}})
    assert drives.drive.options.switch_width == 0.5 and front.grid.options.switch_width == 0.5


def test_a_set_file_that_gives_another_mass_is_refused(tmp_path):
    (tmp_path / "s.toml").write_text('mass = 70\n[[condition]]\nname = "a"\ngait = "winter1991"\nweight = 1\n')
    s = space.SweepSpec.from_dict(GRID, gait_set=str(tmp_path / "s.toml"))
    with pytest.raises(InputError, match="given twice") as e:
        s.conditions.load_set()
    assert e.value.field == "mass"


@pytest.mark.parametrize("doc, kw, field", [
    (GRID, {"mass": 75}, "--mass"),  # [gait] mass 80 and --mass 75
    ({**UNIFIED, "gait": {"mass": 75}}, {}, "conditions.mass"),
    ({**GRID, "conditions": {"gait_set": "day"}}, {"gait_set": "natural"}, "--gait-set"),
    ({**GRID, "gait": {"source": "winter1991"}}, {"gait_set": "day"}, "gait.source"),
    ({**GRID, "objective": {"metric": "E_elec_J"}}, {}, "regen"),  # regen = false says otherwise
    ({**GRID, "axes": {**GRID["axes"], "stage_ratio": [1, 2]}}, {}, "axes.stage_ratio"),
    ({**DRIVES, "axes": {**DRIVES["axes"], "n": [50, 100]}}, {}, "axes.n"),
    ({**DRIVES, "motors": ["RE40"]}, {}, "motors"),
    ({**DRIVES, "reduce": ["n"]}, {}, "reduce"),
    ({**DRIVES, "reduce": ["k_p", "stage_ratio"]}, {}, "reduce"),  # only spring axes are reduced over
    ({**DRIVES, "reduce": {"axes": ["k_p", "k_p"]}}, {}, "reduce.axes"),
    ({**DRIVES, "reduce": {"axes": [], "keep": ["front", "E_elec_J", "actuator_mass_kg"]}}, {}, "reduce.keep"),
    ({**DRIVES, "max_energy_J": 30, "reduce": {"axes": []}}, {}, "max_energy_J"),  # no optimum to cap
    ({**GRID, "regen": None, "reduce": {"axes": [], "keep": ["front", "E_elec_J", "actuator_mass_kg"]}}, {},
     "reduce.axes"),
    ({**DRIVES, "max_energy_J": 30}, {"gait_set": "day"}, "max_energy_J"),
    ({**DRIVES, "motor_filter": "  "}, {}, "motor_filter"),
    ({**DRIVES, "motor_filter": None, "pairs": [["A", "B"]], "gearbox_filter": "ratio > 3"}, {}, "pairs"),
    ({**GRID, "objective": {"metric": "actuator_mass_kg"}, "regen": None}, {}, "objective.metric"),
    ({**GRID, "reduce": {"axes": ["k_p"], "keep": "front"}}, {}, "reduce.keep"),
    # a front over paper drives: of the energy with regeneration, over every spring axis, no [run] chunks
    ({**GRID, "reduce": {"keep": ["front", "E_elec_J", "actuator_mass_kg"]}}, {}, "regen"),
    ({**GRID, "regen": None, "reduce": {"axes": ["k_p"], "keep": ["front", "E_elec_J", "actuator_mass_kg"]}}, {},
     "reduce.axes"),
    ({**GRID, "regen": None, "reduce": {"axes": ["n", "k_s", "k_p", "theta_eq_deg"],
                                        "keep": ["front", "E_elec_J", "actuator_mass_kg"]}}, {}, "reduce.axes"),
    ({**GRID, "regen": None, "run": {"chunk_cells": 100}, "reduce": {"keep": ["front", "E_elec_J",
                                                                               "actuator_mass_kg"]}}, {}, "run"),
    ({**GRID, "regen": None, "reduce": {"keep": ["front", "E_elec_J", "P_elec_peak_W"]}}, {}, "reduce.keep"),
    ({**DRIVES, "reduce": {"keep": ["front", "E_elec_J", "P_elec_peak_W"]}}, {}, "reduce.keep"),
    ({**DRIVES, "objective": {"max_energy_Wh_per_day": 30}}, {}, "objective.max_energy_Wh_per_day"),
    ({**DRIVES, "reduce": {"front_size": 8}}, {}, "reduce.front_size"),
    ({**DRIVES, "reduce": {"keep": ["front", "E_elec_J", "actuator_mass_kg"], "front_size": 0}}, {}, "reduce.front_size"),
    ({**DRIVES, "objective": {"max_energy_Wh_per_day": -1}}, {"gait_set": "day"}, "objective.max_energy_Wh_per_day"),
    ({**GRID, "drives": {"nope": 1}}, {}, "drives.nope"),
    ({**GRID, "conditions": {"gait_set": ""}}, {}, "conditions.gait_set"),
    # the least peak power: over one gait or a set (its worst condition's or one's), argmin only
    ({**GRID, "regen": None, "objective": {"metric": "P_elec_peak_W", "over": "weighted"}}, {"gait_set": "day"},
     "objective.over"),
    # over catalog drives: the worst or one condition's energy is an optimum's objective, over a set
    ({**DRIVES, "objective": {"over": "worst"}}, {}, "objective.over"),
    ({**DRIVES, "objective": {"over": "worst"}, "reduce": {"axes": []}}, {"gait_set": "day"}, "objective.over"),
    ({**DRIVES, "objective": {"over": "worst"}, "reduce": {"keep": ["front", "E_elec_J", "actuator_mass_kg"]}},
     {"gait_set": "day"}, "objective.over"),
    ({**DRIVES, "objective": {"metric": "actuator_mass_kg", "over": "worst"}}, {"gait_set": "day"}, "objective.over"),
    # a cap over paper drives: a reduced argmin's, per stride over one gait and per day over a set
    ({**GRID, "reduce": [], "max_energy_J": 30}, {}, "max_energy_J"),
    ({**GRID, "max_energy_J": 30}, {"gait_set": "day"}, "max_energy_J"),
    ({**GRID, "regen": None, "objective": {"max_energy_Wh_per_day": 30},
      "reduce": {"keep": ["front", "E_elec_J", "actuator_mass_kg"]}}, {"gait_set": "day"},
     "objective.max_energy_Wh_per_day"),
    ({**GRID, "max_energy_J": float("inf")}, {}, "max_energy_J"),
    ({**GRID, "objective": {"metric": "P_elec_peak_W"}}, {}, "regen"),
    ({**GRID, "regen": None, "objective": {"metric": "P_elec_peak_W"},
      "reduce": {"keep": ["front", "E_elec_J", "actuator_mass_kg"]}}, {}, "objective.metric"),
    ({**DRIVES, "objective": {"metric": "P_elec_peak_W"}}, {}, "objective.metric"),
])
def test_contradictions_and_axes_that_do_not_apply_are_one_line(doc, kw, field):
    doc = {k: v for k, v in doc.items() if v is not None}
    with pytest.raises(InputError) as e:
        space.SweepSpec.from_dict(doc, **kw)
    assert e.value.field == field, e.value
    assert "\n" not in str(e.value)


def test_the_least_peak_power_is_a_grids_objective_in_every_spelling():
    doc = {k: v for k, v in GRID.items() if k != "regen"}
    for spelling in ({"objective": {"metric": "P_elec_peak_W"}}, {"objective": "P_elec_peak_W"}):
        s = space.SweepSpec.from_dict({**doc, **spelling})
        assert s.kind == "plain" and s.grid.objective == "P_elec_peak_W" and s.grid.regen
    assert space.SweepSpec.from_dict(doc).grid.metric is None


@pytest.mark.parametrize("reduce", [[], {"axes": []}])
def test_catalog_drives_reduced_over_no_axis_keep_every_design(reduce):
    """``[reduce] axes = []`` (or the top-level ``reduce = []``): every design stored along the spring axes given."""
    s = space.SweepSpec.from_dict({**DRIVES, "reduce": reduce})
    assert s.keep == "all" and list(s.drive.spring_axes) == ["k_s", "k_p", "theta_eq_deg"]
    np.testing.assert_array_equal(space.spring_configs(*s.drive.spring_axes.values())["k_p"], s.drive.configs["k_p"])
    assert space.SweepSpec.from_dict(DRIVES).keep == "argmin" and space.SweepSpec.from_dict(DRIVES).drive.kept == ()
    some = space.SweepSpec.from_dict({**DRIVES, "reduce": {"axes": ["theta_eq_deg", "k_p"]}})
    assert some.keep == "argmin" and some.drive.kept == ("k_s",)  # one optimum per drive, stage ratio and k_s
    rigid = {**DRIVES, "axes": {"stage_ratio": DRIVES["axes"]["stage_ratio"]}, "reduce": reduce}
    assert space.SweepSpec.from_dict(rigid).keep == "argmin"  # no spring axis: [] reduces what there is, nothing


def _catalog():
    from ankle_jax.physics import mgdb

    return mgdb.load("mgdb")


def test_explicit_pairs_are_checked_against_the_catalog():
    cat = _catalog()
    m, g = cat.pairs[0]
    base = {k: v for k, v in DRIVES.items() if k != "motor_filter"}
    assert space.SweepSpec.from_dict({**base, "pairs": [[m, g]]}).drive.select(cat) == [(m, g)]
    for pair, what in (([m, "NOPE"], "unknown gearbox"), (["NOPE", g], "unknown motor")):
        with pytest.raises(InputError, match=what) as e:
            space.SweepSpec.from_dict({**base, "pairs": [[m, g], pair]}).drive.select(cat)
        assert e.value.field == "drives.pairs[1]"
    other = next(gb for gb in (r["key"] for r in cat.rows("gearboxes")) if (m, gb) not in set(cat.pairs))
    with pytest.raises(InputError, match="not a compatible pair"):
        space.SweepSpec.from_dict({**base, "pairs": [[m, other]]}).drive.select(cat)


def test_a_filter_that_keeps_nothing_names_the_filter():
    with pytest.raises(InputError) as e:
        space.SweepSpec.from_dict({**DRIVES, "motor_filter": "mass_kg > 500"}).drive.select(_catalog())
    assert e.value.field == "drives.motor_filter"


def test_the_energy_cap_stays_per_stride():
    assert space.SweepSpec.from_dict({**DRIVES, "max_energy_J": 30}).drive.max_energy_J == 30.0
    assert math.isinf(space.SweepSpec.from_dict(DRIVES).drive.max_energy_J)


def test_catalog_drives_over_a_day_keep_their_front_under_a_cap_per_day():
    doc = {k: v for k, v in DRIVES.items() if k != "objective"}
    s = space.SweepSpec.from_dict({**doc, "conditions": {"gait_set": "day", "mass": 80},
                                   "objective": {"metric": "E_elec_J", "max_energy_Wh_per_day": 30},
                                   "reduce": {"keep": ["front", "actuator_mass_kg", "E_elec_J"]}})
    assert s.kind == "drives_set" and s.keep == "front" and s.front_size == 32
    assert s.drive.max_energy_J == 30 * 3600.0  # J per day, the engine's objective over a set
    worst = space.SweepSpec.from_dict({**DRIVES, "conditions": {"gait_set": "day"}, "objective": {"over": "worst"}})
    assert worst.drive.objective == "E_elec_J_worst" and worst.kind == "drives_set"
    one = space.SweepSpec.from_dict({**DRIVES, "conditions": {"gait_set": "day"}, "objective": {"over": "stairs_up"}})
    assert one.drive.objective == "E_elec_J@stairs_up"  # the name is checked against the set before the sweep
    assert {c.gait.mass for c in s.conditions.load_set().conditions} == {80.0}


@pytest.mark.parametrize("reduce", [["theta_eq_deg", "k_s", "k_p"], {"axes": ["k_s", "k_p", "theta_eq_deg"]}])
def test_a_drive_spec_may_name_the_spring_axes_it_reduces_over(reduce):
    """What a sweep over catalog drives reduces over, spelled out, is the same spec as left out."""
    a, b = space.SweepSpec.from_dict({**DRIVES, "reduce": reduce}), space.SweepSpec.from_dict(DRIVES)
    assert (a.kind, a.keep, a.drive.objective, a.drive.options) == (b.kind, b.keep, b.drive.objective, b.drive.options)
    np.testing.assert_array_equal(a.drive.stage_ratio, b.drive.stage_ratio)
    assert a.drive.configs.keys() == b.drive.configs.keys()
    for k in b.drive.configs:
        np.testing.assert_array_equal(a.drive.configs[k], b.drive.configs[k])


@pytest.mark.parametrize("axes", [None, ["theta_eq_deg", "k_s", "k_p"]])
def test_paper_drives_keep_their_front_over_every_spring_axis(axes):
    """A plain or set spec keeping the (energy, mass) front per motor and n: the grid reduces nothing
    itself (the drive engine reduces over every spring configuration)."""
    red = {"keep": ["front", "actuator_mass_kg", "E_elec_J"], "front_size": 8} | ({"axes": axes} if axes else {})
    doc = {**{k: v for k, v in GRID.items() if k != "regen"}, "reduce": red}
    s = space.SweepSpec.from_dict(doc)
    assert s.kind == "plain" and s.keep == "front" and s.front_size == 8 and s.grid.reduce == ()
    s = space.SweepSpec.from_dict({**doc, "gait": {"samples": 120}}, gait_set="day")
    assert s.kind == "set" and s.keep == "front"

"""Gait-set figures: per-condition overlays and the binding-condition map."""

from __future__ import annotations

import numpy as np
import pytest
import xarray as xr

import ankle_jax as aj
from ankle_jax.physics import gaitset as gs_mod
from ankle_jax.present import plots
from ankle_jax.errors import InputError
from gaitsets import set_toml

SET = set_toml(("nat", "bovi2011/level_natural", 10), ("down", "bovi2011/step_descent", 1),
               samples=100)


def test_condition_overlay_draws_every_condition(tmp_path):
    s = gs_mod.from_toml(SET, name="t")
    fig = plots.condition_overlay(aj.Design.make(248, k_p=528, theta_eq_deg=-2), aj.load_catalog()["RE40"], s)
    power, ta = fig.axes[:2]
    assert len(power.get_lines()) == 2 + 1  # two conditions and the zero line
    assert any("parallel spring" in t.get_text() for t in ta.get_legend().get_texts())
    assert all(p.stat().st_size > 0 for p in plots.save(fig, tmp_path / "o"))


def _fake_set_dataset():
    n, kp = np.linspace(100, 300, 4), np.linspace(0, 600, 3)
    shape = (2, 1, 4, 3)
    rng = np.random.default_rng(0)
    ratios = {k: rng.uniform(0.2, 1.4, shape).astype(np.float32) for k in aj.quantities.CONSTRAINTS}
    feas = np.all(np.stack(list(ratios.values())) <= 1, axis=0)
    worst = np.max(np.stack(list(ratios.values())), axis=0)
    dims = ["condition", "drive", "ratio", "k_p"]  # the one layout: a paper motor is a drive, n its ratio
    return xr.Dataset({**{k: (dims, v) for k, v in ratios.items()},
                       "feasible": (dims, feas),
                       "E_elec_weighted_J": (dims[1:], rng.uniform(1e5, 2e5, shape[1:])),
                       "feasible_all": (dims[1:], feas.all(axis=0)),
                       "binding_condition": (dims[1:], np.argmax(worst, axis=0).astype(np.int32))},
                      coords={"condition": ["nat", "down"], "drive": ["RE40"], "motor": ("drive", ["RE40"]),
                              "ratio": n, "k_p": kp})


def test_binding_map_shades_by_condition():
    fig = plots.binding_map(_fake_set_dataset(), "n", "k_p")
    ax = fig.axes[0]
    assert [t.get_text() for t in ax.get_legend().get_texts()] == ["nat", "down"]
    assert ax.get_title().startswith("binding condition (motor RE40);")  # the registry's words, no dim names
    assert ax.get_xlabel() == "gear ratio n" and ax.get_ylabel() == "parallel stiffness k_p [N·m/rad]"
    with pytest.raises(InputError, match="x"):
        plots.binding_map(_fake_set_dataset(), "k_s", "k_p")


@pytest.mark.parametrize("x, y, fix, field, words", [
    ("n", "n", None, "y", "must differ"),
    ("n", "k_p", {"motor": "NOPE"}, "fix", "motor 'NOPE' is not in the cube (motors: RE40)"),
    ("n", "k_p", {"k_p": 100}, "fix", "k_p is a plotted axis"),
    ("n", "k_p", {"motor": "RE40", "k_s": 1}, "fix", "'k_s' is not a stored dimension"),
])
def test_binding_map_bad_axes_and_fixes_are_one_line(x, y, fix, field, words):
    with pytest.raises(InputError) as e:
        plots.binding_map(_fake_set_dataset(), x, y, fix=fix)
    assert e.value.field == field and words in e.value.message and "\n" not in str(e.value)


def _curves(conditions, spring=True):
    x = np.linspace(0, 99, 50)
    one = lambda a: [a * np.sin(x / 16 + i) for i in range(len(conditions))]  # noqa: E731
    return {"conditions": list(conditions), "percent": [x] * len(conditions), "T": one(100.0),
            "T_s": one(30.0 if spring else 0.0), "I": one(10.0), "U": one(40.0), "P": one(300.0), "I_max": 25.0,
            "U_max": 48.0}


@pytest.mark.parametrize("conditions", [["stride"], ["nat", "fast", "slow"]])
def test_stride_curves_one_line_per_condition_with_the_limits(conditions, tmp_path):
    fig = plots.stride_curves(_curves(conditions), title="a design")
    torque, current, voltage, power = fig.axes
    k = len(conditions)
    assert len(torque.get_lines()) == 2 * k + 1  # T and T_s per condition, the zero line
    assert len(current.get_lines()) == k + 3 and len(voltage.get_lines()) == k + 3  # ± the limit, zero
    assert [ln.get_ydata()[0] for ln in current.get_lines()[k:k + 2]] == [25.0, -25.0]
    texts = [t.get_text() for ax in (current, voltage) for t in ax.get_legend().get_texts()]
    assert "± current limit 25 A" in texts and "± supply voltage 48 V" in texts
    if k > 1:  # the conditions' colours in one figure legend
        assert [t.get_text() for t in fig.legends[0].get_texts()] == conditions
    for ax in fig.axes:
        assert ax.get_ylabel()
    assert all(p.stat().st_size > 0 for p in plots.save(fig, tmp_path / "c"))
    rigid = plots.stride_curves(_curves(conditions, spring=False))
    assert len(rigid.axes[0].get_lines()) == k + 1  # no parallel spring: no share drawn


def test_binding_counts_stack_each_drives_conditions():
    b = {"conditions": ["nat", "fast"], "per_drive": [("A+G", [3, 1]), ("B+G", [0, 2])]}
    fig = plots.binding_counts(b)
    ax = fig.axes[0]
    widths = [p.get_width() for p in ax.patches]
    assert widths == [3, 0, 1, 2]  # nat's bars, then fast's stacked on them
    assert [t.get_text() for t in ax.get_yticklabels()] == ["A+G", "B+G"]
    assert ax.get_xlabel() and ax.get_ylabel()

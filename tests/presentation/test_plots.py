"""Every figure renders without a GUI backend, is not blank, has labelled axes, and writes PNG + PDF."""

import matplotlib.image as mpimg
import numpy as np
import pytest

import ankle_jax as aj
from ankle_jax.store import cube as cube_mod
from ankle_jax.physics import model
from ankle_jax.present import plots


def check_png(path):
    img = mpimg.imread(path)[..., :3]
    assert img.shape[0] > 300 and img.shape[1] > 300
    nonwhite = np.mean(np.any(img < 0.95, axis=-1))
    assert nonwhite > 0.05, f"{path} looks blank ({nonwhite:.3f} non-white)"
    assert np.std(img) > 0.05


def check_axes(fig):
    axes = [a for a in fig.axes if a.get_visible() and a.get_label() != "<colorbar>"]
    assert axes
    for a in axes:
        assert a.get_xlabel() and a.get_ylabel(), "unlabelled axis"
        assert a.has_data() or a.images or a.collections


def check(fig, tmp_path, name):
    check_axes(fig)
    png, pdf = plots.save(fig, tmp_path / name)
    check_png(png)
    assert pdf.read_bytes()[:4] == b"%PDF"


DESIGNS = {
    "pea": ("RE40", dict(n=251.0, k_p=564.0, theta_eq_deg=-1.0)),
    "sea": ("RE50", dict(n=248.0, k_s=330.0)),
    "sea_ups": ("RE40", dict(n=246.0, k_s=2000.0, k_p=590.0, theta_eq_deg=-1.0)),
}


@pytest.mark.parametrize("topology", list(DESIGNS))
def test_design_figures(topology, gait, catalog, tmp_path):
    motor_name, p = DESIGNS[topology]
    d = aj.Design.from_axes(p)
    mot = catalog[motor_name]
    title = plots.design_title(topology, motor_name, p)
    check(plots.power_flows(d, mot, gait, title=title), tmp_path, "power")
    fig = plots.efficiency_map(d, mot, gait, title=title)
    assert "catalog" in fig.axes[0].get_title()
    check(fig, tmp_path, "eff")
    fig = plots.torque_angle(d, mot, gait, topology=topology, title=title)
    assert fig.axes[0].get_legend() is not None  # the spring characteristic is drawn and labelled
    check(fig, tmp_path, "ta")


def test_efficiency_map_is_physical(catalog):
    """Map efficiency: in (0, 1) motoring and generating, 0 when plugging (both powers flow in)."""
    mot = catalog["RE40"]
    k_t, nu, r = (float(getattr(mot, a)) for a in ("k_t", "nu", "R"))
    w, t = np.array([300.0, -300.0, -10.0]), np.array([0.1, 0.1, 1.0])
    eta = plots.efficiency(w, t, mot)
    pm, pe = plots.motor_powers(w, t, mot)
    i = (t + nu * w) / k_t
    np.testing.assert_allclose(pe, (r * i + k_t * w) * i)
    assert pm[0] > 0 and pe[0] > pm[0] and np.isclose(eta[0], pm[0] / pe[0]) and eta[0] < 1  # motoring
    assert pm[1] < 0 and pe[1] < 0 and np.isclose(eta[1], pe[1] / pm[1]) and 0 < eta[1] < 1  # generating
    assert pm[2] < 0 and pe[2] > 0 and eta[2] == 0.0  # plugging


def test_pareto_figures(tmp_path):
    rng = np.random.default_rng(0)
    for k in (2, 3, 4):
        v = rng.random((30, k))
        check(plots.pareto_front(v, ["E_elec_J", "P_elec_peak_W", "n", "k_s"][:k], background=rng.random((200, k))),
              tmp_path, f"p{k}")


def test_a_days_energy_is_drawn_in_wh_per_day(tmp_path):
    """A front on the day's energy (stored J/day): the axis and the points in Wh/day, the mass as stored."""
    v = np.array([[72000.0, 0.9], [90000.0, 0.6], [108000.0, 0.5]])
    fig = plots.pareto_front(v, ["E_elec_weighted_J", "actuator_mass_day_kg"], senses=["min", "min"],
                             background=np.array([[100800.0, 0.95]]))
    ax = fig.axes[0]
    assert ax.get_xlabel() == "electrical energy per day [Wh/day]" and ax.get_ylabel() == "actuator mass for the day [kg]"
    drawn = np.concatenate([line.get_xdata() for line in ax.get_lines()])
    assert set(np.round(drawn, 9)) == {20.0, 25.0, 30.0}
    assert np.allclose(ax.collections[0].get_offsets(), [[28.0, 0.95]])  # the background too
    check(fig, tmp_path, "day")


def test_feasibility_slice_and_figure(pea_cube, tmp_path):
    with cube_mod.open(pea_cube) as c:
        sl = aj.feasibility_slice(c, "n", "k_p", "E_elec_J", {"motor": "RE40"})
        # reference: brute force over the stored arrays
        e = np.asarray(c["E_elec_J"][...], dtype=np.float64)[0]
        f = np.asarray(c["feasible"][...]).astype(bool)[0]
        ratios = np.stack([np.asarray(c[k][...], dtype=np.float64)[0] for k in model.CONSTRAINTS], axis=-1)
    want = np.min(np.where(f, e, np.inf), axis=2)  # over theta_eq
    np.testing.assert_array_equal(sl["best"], want)
    worst = np.max(ratios, axis=-1)
    j = np.argmin(worst, axis=2)
    bind = np.argmax(np.take_along_axis(ratios, j[..., None, None], axis=2)[:, :, 0], axis=-1)
    infeasible = ~np.isfinite(want)
    assert infeasible.any() and (~infeasible).any()
    np.testing.assert_array_equal(sl["binding"][infeasible], bind[infeasible])
    fig = plots.feasibility(sl, title="PEA")
    assert fig.axes[0].get_title() == "PEA — fixed motor RE40; minimized over θ_eq"  # symbols, not raw names
    assert [t.get_text() for t in fig.axes[0].get_legend().get_texts() if t.get_text().startswith("optimum")] == [
        f"optimum: electrical energy per stride {np.nanmin(np.where(np.isfinite(want), want, np.nan)):.4g} J"]
    check(fig, tmp_path, "feas")
    with cube_mod.open(pea_cube) as c:  # the file's dims name the same axes (drive: the motor, ratio: n)
        by_dim = aj.feasibility_slice(c, "ratio", "k_p", "E_elec_J", {"drive": "RE40"})
    assert by_dim["x"] == "n" and by_dim["fix"] == {"motor": "RE40"}
    np.testing.assert_array_equal(by_dim["best"], sl["best"])


def test_feasibility_with_nothing_feasible_shows_every_cells_binding_limit(infeasible_cube, tmp_path, run_cli):
    """Nothing feasible: the slice and figure still show which limit binds where (what a designer needs then),
    each cell's the brute force's least overloaded design's; the report draws it too."""
    with cube_mod.open(infeasible_cube) as c:
        sl = aj.feasibility_slice(c, "n", "k_p")
        ratios = np.stack([np.asarray(c[k][...], dtype=np.float64)[0] for k in model.CONSTRAINTS], axis=-1)
    assert not np.isfinite(sl["best"]).any()
    cells = np.where(np.isnan(ratios), np.inf, ratios)  # (n, k_p, θ_eq, constraint): θ_eq minimized over
    j = np.argmin(np.max(cells, axis=-1), axis=2)
    bind = np.argmax(np.take_along_axis(cells, j[..., None, None], axis=2)[:, :, 0], axis=-1)
    np.testing.assert_array_equal(sl["binding"], bind)
    assert (sl["binding"] >= 0).all()
    check(plots.feasibility(sl, title="PEA"), tmp_path, "none")
    r = run_cli("plot", "feasibility", infeasible_cube, "-o", tmp_path / "cli.png")
    assert r.exit_code == 0, r.output
    check_png(tmp_path / "cli.png")
    page = aj.report(infeasible_cube, tmp_path / "rep").html.read_text()
    assert "feasibility.png" in page and "nothing is feasible" in page


def test_plot_cli(pea_cube, tmp_path, run_cli):
    cases = [
        ("feasibility", pea_cube, "--x", "n", "--y", "k_p", "--fix", "motor=RE50"),
        ("feasibility", pea_cube, "--x", "theta_eq_deg", "--y", "motor"),
        ("pareto", pea_cube, "--objectives", "E_elec_J,P_elec_peak_W,reflected_inertia_kgm2"),
        ("power", "--topology", "pea", "--n", "251", "--kp", "564", "--theta-eq", "-1", "--samples", "300"),
        ("efficiency", "--topology", "sea", "--n", "248", "--ks", "330", "--motor", "RE50", "--samples", "300"),
        ("torque-angle", "--topology", "sea", "--n", "248", "--ks", "330", "--motor", "RE50", "--samples", "300"),
    ]
    for i, args in enumerate(cases):
        r = run_cli("plot", *args, "-o", tmp_path / f"fig{i}.png")
        assert r.exit_code == 0, (args, r.output)
        check_png(tmp_path / f"fig{i}.png")
        assert (tmp_path / f"fig{i}.pdf").exists()


@pytest.mark.parametrize("args, words", [
    (("--fix", "motor=NOPE"), ["--fix", "motor 'NOPE' is not in the cube (motors: RE40, RE50)"]),
    (("--x", "n", "--y", "n"), ["--x/--y", "two different axes"]),
    (("--fix", "k_p"), ["--fix", "expected AXIS=VALUE, got 'k_p'"]),
])
def test_plot_feasibility_bad_axes_and_fixes_are_one_line(pea_cube, tmp_path, run_cli, args, words):
    r = run_cli("plot", "feasibility", pea_cube, *args, "-o", tmp_path / "bad")
    assert r.one_line_error(*words), r.output
    assert not (tmp_path / "bad.png").exists()


def test_figures_leave_the_backend_and_pyplot_alone(gait, catalog):
    """Importing and drawing never selects a backend or registers pyplot figures (Jupyter keeps inline)."""
    import subprocess
    import sys

    code = ("import matplotlib, sys; before = matplotlib.get_backend() if 'matplotlib.pyplot' in sys.modules else None\n"
            "import ankle_jax as aj\nfrom ankle_jax.present import plots\n"
            "g = aj.load_gait(samples=200); m = aj.load_catalog()['RE40']\n"
            "fig = plots.power_flows(aj.Design.make(250.0), m, g)\n"
            "assert 'matplotlib.pyplot' not in sys.modules, 'pyplot imported'\n"
            "assert matplotlib.rcParams._get_backend_or_none() is None, 'backend chosen'\n"
            "print(type(fig).__module__)")
    env = {k: v for k, v in __import__("os").environ.items() if k != "MPLBACKEND"}
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "matplotlib.figure"

"""Sweep kernels and grid specs: the fast path against the reference kernel and the oracle, bad specs."""

import copy
import json
import dataclasses
import math

import jax.numpy as jnp
import numpy as np
import pytest

from ankle_jax import space
from ankle_jax.engine import grid
from ankle_jax.physics import model
from ankle_jax import quantities
from ankle_jax.errors import InputError
from grids import SEA_TOML
from oracle import oracle

METRICS = quantities.METRIC_NAMES


def random_spec(rng, topology, options):
    def axis(lo, hi, count, log=False):
        v = np.sort(rng.uniform(lo, hi, count)) if not log else np.sort(np.exp(rng.uniform(np.log(lo), np.log(hi), count)))
        return [float(x) for x in np.unique(v)]

    axes = {"n": axis(40, 900, 5, log=True)}
    if "compliance" in model.FREE[topology]:
        axes["k_s"] = axis(80, 3000, 3, log=True) + ["inf"]
    if "k_p" in model.FREE[topology]:
        axes["k_p"] = [0.0] + axis(1, 1600, 3)
        axes["theta_eq_deg"] = axis(-12, 12, 3)
    return space.GridSpec.from_dict({"topology": topology, "axes": axes, "gait": {"samples": 400},
                                 "model": dataclasses.asdict(options), "run": {"chunk_cells": 48}})


OTHER = model.ModelOptions(u_max=36.0, smoothing=0.02, parallel="bidirectional", switch_width=2.0)


@pytest.mark.parametrize("topology,options,seed", [
    ("sea_ups", model.ModelOptions(), 7), ("sea_ups", OTHER, 8), ("sea", model.ModelOptions(), 9), ("pea", OTHER, 10),
    ("rigid", OTHER, 11),
    # the driver current limit and the constant-efficiency gearbox reach the fast path as the model
    ("sea_ups", model.ModelOptions(driver_current=12.0, gearbox_efficiency="constant"), 31),
    ("pea", model.ModelOptions(driver_current=8.0), 32),
])
def test_fast_path_equals_reference_float64(g400, catalog, topology, options, seed):
    """Every metric of the fast path agrees with vmap(model.evaluate) to 1e-6 relative, on random grids."""
    rng = np.random.default_rng(seed)
    spec = random_spec(rng, topology, options)
    fast = grid.make_plan(spec, g400, catalog, kernel="fast", dtype=jnp.float64)
    ref = grid.make_plan(spec, g400, catalog, kernel="reference", dtype=jnp.float64)
    for cid in range(fast.n_chunks):
        a, b = grid.compute_chunk(fast, cid), grid.compute_chunk(ref, cid)
        for k in METRICS:
            if k == "feasible":
                near = np.zeros(a[k].shape, bool)
                for r in model.CONSTRAINTS:
                    near |= np.abs(b[r] - 1.0) < 1e-6
                assert np.array_equal(a[k][~near], b[k][~near]), (topology, k)
            else:
                np.testing.assert_allclose(a[k], b[k], rtol=1e-6, atol=1e-12, err_msg=f"{topology} {k}")


@pytest.mark.parametrize("reduce", [[], ["theta_eq_deg"]])
def test_fast_path_config_blocks(monkeypatch, g400, catalog, reduce):
    """The fast path's configurations taken in blocks (``_kernels.CONFIG_BLOCK``; here 7, so the
    last block is padded) give every metric of one block, in float64 to the rounding of the sums
    (XLA may order a stride integral's terms otherwise), the flags and argmins exactly: all
    metrics, and a reduced sweep that keeps each cell's rows for its argmin."""
    from ankle_jax.engine.grid import _kernels

    spec = random_spec(np.random.default_rng(5), "sea_ups", model.ModelOptions())
    spec = space.GridSpec.from_dict({**spec.source, "reduce": reduce, "run": {"chunk_cells": 2000}})

    def chunks(block):
        monkeypatch.setattr(_kernels, "CONFIG_BLOCK", block)
        plan = grid.make_plan(spec, g400, catalog, dtype=jnp.float64)
        assert int(np.prod(plan.tile)) > 7  # several blocks of 7, one of 10,000
        return [grid.compute_chunk(plan, cid) for cid in range(plan.n_chunks)]

    for a, b in zip(chunks(7), chunks(10_000)):
        assert a.keys() == b.keys()
        for k in a:
            if k.startswith("argmin_") or k == "feasible":
                np.testing.assert_array_equal(a[k], b[k], err_msg=k)
            else:
                np.testing.assert_allclose(a[k], b[k], rtol=1e-13, atol=0, err_msg=k)


def _every_cells_peaks(monkeypatch):
    """Reduced E_elec sweeps without ``grid._argmin``'s bounds and candidate levels: every cell's
    exact peaks and the plain argmin (the full computation)."""
    from ankle_jax.engine.grid import _argmin

    monkeypatch.setattr(_argmin, "PRUNE", False)


REDUCE = {"rigid": ["n"], "sea": ["k_s"], "pea": ["k_p", "theta_eq_deg"], "sea_ups": ["k_p", "theta_eq_deg"]}


@pytest.mark.parametrize("topology,options,seed", [  # the other options where a parallel spring can be bidirectional
    ("sea_ups", model.ModelOptions(), 17), ("sea", OTHER, 19), ("pea", OTHER, 20), ("rigid", model.ModelOptions(), 21),
])
def test_reduced_sweep_with_envelope_equals_reference(monkeypatch, g400, catalog, topology, options, seed):
    """Reduced sweeps: the cube equals the reference kernel's in float64 (1e-6); and with every
    cell's constraint peaks taken from the envelope (forced here at any size, and the bounds of
    ``grid._argmin`` switched off so the full computation runs) it equals the scan's, bit for
    bit, in float32."""
    from ankle_jax.engine.grid import _kernels, _plan

    rng = np.random.default_rng(seed)
    spec = random_spec(rng, topology, options)
    spec = space.GridSpec.from_dict({**spec.source, "reduce": REDUCE[topology]})

    def chunks(kernel, dtype, envelope, every_cell=False):
        monkeypatch.setattr(_kernels, "_use_envelope", lambda G, N: envelope)
        monkeypatch.setattr(_plan, "PRUNE_MIN_CELLS", 1)  # the bounds' path even for these small groups
        if every_cell:
            _every_cells_peaks(monkeypatch)
        plan = grid.make_plan(spec, g400, catalog, kernel=kernel, dtype=dtype)
        return [grid.compute_chunk(plan, cid) for cid in range(plan.n_chunks)]

    fast, ref = chunks("fast", jnp.float64, True), chunks("reference", jnp.float64, False)
    for a, b in zip(fast, ref):
        assert a.keys() == b.keys()
        for k in a:
            if k.startswith("argmin_") or k == "feasible":
                assert np.array_equal(a[k], b[k]), (topology, k)
            else:
                np.testing.assert_allclose(a[k], b[k], rtol=1e-6, atol=1e-12, err_msg=f"{topology} {k}")
    env32, scan32 = chunks("fast", jnp.float32, True, True), chunks("fast", jnp.float32, False, True)
    for a, b in zip(env32, scan32):
        for k in a:
            np.testing.assert_array_equal(a[k], b[k], err_msg=f"{topology} {k}")


def test_fast_path_matches_oracle_on_random_cells(g400, catalog, x64):
    spec = random_spec(np.random.default_rng(3), "sea_ups", model.ModelOptions())
    plan = grid.make_plan(spec, g400, catalog, kernel="fast", dtype=jnp.float64)
    angle, torque = np.asarray(g400.angle), np.asarray(g400.torque)
    rng = np.random.default_rng(4)
    for cid in rng.choice(plan.n_chunks, 3, replace=False):
        out = grid.compute_chunk(plan, int(cid))
        sl = grid.tile_slices(int(cid), [len(v) for v in plan.grid.values()], plan.cube_tile)
        m, i, s, p, q = (int(rng.integers(x.stop - x.start)) for x in sl)
        name = spec.motors[m]
        mot = catalog[name]
        ks = plan.grid["k_s"][sl[2].start + s]
        design = dict(n=plan.grid["n"][i], compliance=0.0 if math.isinf(ks) else 1.0 / ks,
                      k_p=plan.grid["k_p"][sl[3].start + p], theta_eq=math.radians(plan.grid["theta_eq_deg"][sl[4].start + q]))
        want = oracle(design, {f.name: float(getattr(mot, f.name)) for f in dataclasses.fields(mot)}, angle, torque,
                      float(g400.dt))
        for k in METRICS:
            got = out[k][m, i, s, p, q]
            if k == "feasible":
                assert bool(got) == want[k]
            else:
                np.testing.assert_allclose(got, want[k], rtol=1e-9, err_msg=k)


BASE = SEA_TOML


@pytest.mark.parametrize("case,expect", [
    ("empty", "axes.n: empty axis"),
    ("nan", "axes.n.linspace: bounds must be finite"),
    ("reversed", "axes.n.linspace: bounds reversed"),
    ("n0", "axes.n: gear ratios must be finite and > 0"),
    ("count0", "count must be an integer >= 1"),
    ("motor", "motors: unknown motor 'RE99'"),
    ("topology", "topology: unknown topology 'spring'"),
    ("notfree", "axes.k_p: not a free parameter of topology sea"),
    ("missing", "axes.k_s: required for topology sea"),
    ("ksneg", "axes.k_s: series stiffness must be > 0"),
    ("unknown", "sweep config: unknown key 'axis'"),
    ("toml", "is not valid TOML"),
    ("reduce", "reduce: 'k_p' is not an axis"),
])
def test_bad_spec_names_the_field(tmp_path, case, expect):
    text = {
        "empty": BASE.replace("{logspace = [50, 800, 4]}", "[]"),
        "nan": BASE.replace("{logspace = [50, 800, 4]}", "{linspace = [nan, 800, 4]}"),
        "reversed": BASE.replace("{logspace = [50, 800, 4]}", "{linspace = [800, 50, 4]}"),
        "n0": BASE.replace("{logspace = [50, 800, 4]}", "[0, 100]"),
        "count0": BASE.replace("[50, 800, 4]", "[50, 800, 0]"),
        "motor": 'motors = ["RE99"]\n' + BASE,
        "topology": BASE.replace('"sea"', '"spring"'),
        "notfree": BASE + "k_p = [0, 100]\n",
        "missing": BASE.replace('k_s = [300, "inf"]', ""),
        "ksneg": BASE.replace('[300, "inf"]', "[-5, 300]"),
        "unknown": "axis = 3\n" + BASE,
        "toml": BASE + "n = [\n",
        "reduce": 'reduce = ["k_p"]\n' + BASE,
    }[case]
    cfg = tmp_path / "bad.toml"
    cfg.write_text(text)
    with pytest.raises(InputError) as e:
        space.GridSpec.load(cfg)
    assert expect in str(e.value) and "\n" not in str(e.value)




@pytest.mark.parametrize("model_doc,field", [({"u_max": -1.0}, "model.u_max"), ({"smoothing": 0.0}, "model.smoothing"),
                                             ({"switch_width": -1.0}, "model.switch_width"),
                                             ({"parallel": "both"}, "model.parallel")])
def test_bad_model_options_name_the_toml_field(model_doc, field):
    doc = {"topology": "sea", "axes": {"n": [100, 200], "k_s": [300]}, "model": model_doc}
    with pytest.raises(InputError, match=field.replace(".", r"\.")):
        space.GridSpec.from_dict(doc)


def test_default_grids_are_large_and_valid():
    for topology in space.DEFAULT_GRIDS:
        spec = space.GridSpec.default(topology)
        assert spec.cells >= 10_000_000 and spec.motors == ("RE40", "RE50")
    with pytest.raises(InputError, match="topology"):
        space.GridSpec.default("rigid")


def _reduced_chunks(monkeypatch, spec, g400, catalog, dtype, *, probes=None, levels=None, full=False, blocks=None):
    from ankle_jax.engine.grid import _argmin, _kernels, _plan

    monkeypatch.setattr(_plan, "PRUNE_MIN_CELLS", 1)  # the bounds' path whatever the group size
    if blocks is not None:  # (configurations, active rows) per block: padded last blocks, partial row loops
        monkeypatch.setattr(_kernels, "CONFIG_BLOCK", blocks[0])
        monkeypatch.setattr(_argmin, "ROW_BLOCK", blocks[1])
    if probes is not None:
        monkeypatch.setattr(_argmin, "PROBES", probes)
    if levels is not None:
        monkeypatch.setattr(_argmin, "LEVELS", levels)
    if full:
        _every_cells_peaks(monkeypatch)
    plan = grid.make_plan(spec, g400, catalog, dtype=dtype)
    out = [grid.compute_chunk(plan, cid) for cid in range(plan.n_chunks)]
    monkeypatch.undo()
    return out


PRUNED_GRID = {"topology": "sea_ups", "reduce": ["k_p", "theta_eq_deg"], "gait": {"samples": 400},
               "axes": {"n": {"logspace": [50, 800, 9]}, "k_s": {"logspace": [150, 2000, 3], "rigid": True},
                        "k_p": {"linspace": [0, 1500, 30]}, "theta_eq_deg": {"linspace": [-10, 10, 9]}}}


_EVERY_CELL: dict[str, list] = {}  # the full computation of a grid, once per grid


@pytest.mark.parametrize("case", ["default", "levels_1_2", "ties", "reduce_n_ks", "random", "small_blocks"])
def test_reduced_pruning_equals_every_cells_peaks(monkeypatch, g400, catalog, case):
    """The reduced E_elec sweep's argmin from peak bounds and candidate checks (``grid._argmin``)
    equals the plain argmin over every cell's exact peaks, whatever the bounds settle: same
    argmins and feasibility, float32 values to 1e-6 (the kept designs are evaluated by one code)."""
    doc = copy.deepcopy(PRUNED_GRID)
    kw = {}
    if case == "levels_1_2":  # deeper levels and the full fallback with partial checks behind it
        kw = {"levels": (1, 2)}
    elif case == "ties":  # θ_eq past the gait's range: the parallel spring never engages, every k_p ties
        doc["axes"]["theta_eq_deg"] = [-4.0, 0.0, 40.0, 60.0]
        kw = {"levels": (2, 8), "probes": 2}
    elif case == "reduce_n_ks":  # groups across gear ratios and series springs
        doc["reduce"] = ["n", "k_s"]
        doc["model"] = {"u_max": 30.0}
    elif case == "random":
        doc = random_spec(np.random.default_rng(41), "pea", OTHER).source | {"reduce": ["k_p", "theta_eq_deg"]}
    elif case == "small_blocks":  # 1,080 configurations in blocks of 7, active rows in blocks of 5
        kw = {"blocks": (7, 5)}
    spec = space.GridSpec.from_dict(doc)
    pruned = _reduced_chunks(monkeypatch, spec, g400, catalog, jnp.float32, **kw)
    key = json.dumps(doc, sort_keys=True)  # the cases that only change the bounds' settings share one reference
    if key not in _EVERY_CELL:
        _EVERY_CELL[key] = _reduced_chunks(monkeypatch, spec, g400, catalog, jnp.float32, full=True)
    full = _EVERY_CELL[key]
    feasible = 0
    for a, b in zip(pruned, full):
        assert a.keys() == b.keys()
        for k in a:
            if k.startswith("argmin_") or k == "feasible":
                assert np.array_equal(a[k], b[k]), (case, k)
            else:
                np.testing.assert_allclose(a[k], b[k], rtol=1e-6, atol=0, err_msg=f"{case} {k}")
        feasible += int(np.sum(a["feasible"]))
    assert feasible > 0 or case == "random"

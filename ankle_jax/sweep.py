"""Grid sweeps over (motor, n, k_s, k_p, θ_eq) for one topology, written as HDF5 cubes.

Three phases, each one entry point:
  ``load_spec`` / ``spec_from_dict``  the grid specification (TOML), validated at the boundary;
  ``make_plan`` + ``compute_chunk``   the pure per-chunk computation (chunk id -> NumPy arrays);
  ``run``                             the single writer: resume, progress, Ctrl-C, cube metadata.

Kernel. The product of the axes is never materialized: a chunk is a fixed-shape tile of spring
configurations (k_s, k_p, θ_eq) times all motors and gear ratios, decoded from the tile origin
inside jit, so each topology compiles once. The fast path (``fast_tile``) uses the model's
structure: for one spring configuration the load trajectory T_l, the gearbox kinematics
θ̇_g, θ̈_g, θ⃛_g (eq. 6/14), P_mech = T_l·θ̇_g and the efficiency switch C (eq. 5) do not depend
on n or the motor, and eq. (7) becomes I = n·a + b/n, U = n·p + q/n with
a = (J θ̈_g + ν θ̇_g)/k_t, b = C T_l/k_t, p = R a + L ȧ + k_t θ̇_g, q = R b + L ḃ. Hence
E_elec = n²A + B + D/n², the RMS torque, the rotor work (mean efficiency), the speed, E_mech,abs
and P_mech are closed forms from a few stride integrals per configuration; only the peaks of
|I|, |U|, |U·I| and the positive part of U·I need the samples, and those are evaluated from the
per-configuration a, b, p, q with two fused multiply-adds per sample and gear ratio.
``reference_tile`` is the straightforward kernel (vmap of model.evaluate over decoded cells),
kept as the reference the fast path is tested against.
"""

from __future__ import annotations

import dataclasses
import datetime as _dt
import hashlib
import math
import os
import signal
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from ankle_jax import __version__, cube, model, springs
from ankle_jax import gait as gait_mod
from ankle_jax import motor as motor_mod
from ankle_jax.errors import InputError, read_toml
from ankle_jax.motor import efficiency_factor

SPRING_AXES = ("k_s", "k_p", "theta_eq_deg")
#: model.FREE parameter -> grid axis
_AXIS_OF = {"n": "n", "compliance": "k_s", "k_p": "k_p", "theta_eq": "theta_eq_deg"}
#: Sweep default: fewer samples than evaluate's 1000 (Table II moves < 0.2 % in E_elec at 400).
DEFAULT_SAMPLES = 400
DEFAULT_CHUNK_CELLS = 1 << 18
#: Largest work chunk (a chunk holds every motor and n, and the whole of each reduced axis):
#: keeps the peak memory of a sweep bounded (~1 GB at this size) whatever the grid size.
MAX_CHUNK_CELLS = 1 << 21


# ---------------------------------------------------------------------------------------------
# specification

@dataclasses.dataclass(frozen=True)
class Spec:
    """A validated sweep: topology, axes (catalog units; k_s inf = rigid), gait, motors, model."""

    topology: str
    axes: dict  # present grid axes (storage order, no motor) -> float64 array
    motors: tuple[str, ...]
    motors_files: tuple[str, ...] = ()
    gait: dict = dataclasses.field(default_factory=dict)  # source, mass, stride_time, harmonics, samples
    options: model.ModelOptions = model.ModelOptions()
    regen: bool = True
    reduce: tuple[str, ...] = ()
    chunk_cells: int = DEFAULT_CHUNK_CELLS
    compression: str = "lzf"
    source: dict = dataclasses.field(default_factory=dict)  # the TOML document as given

    @property
    def objective(self) -> str:
        return "E_elec_J" if self.regen else "E_elec_noregen_J"

    @property
    def cells(self) -> int:
        return len(self.motors) * int(np.prod([len(v) for v in self.axes.values()]))


def _number(field, v):
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise InputError(f"{field}: must be a number, got {v!r}")
    return float(v)


def parse_axis(name: str, value) -> np.ndarray:
    """A list, or {linspace|logspace = [lo, hi, count]} (logspace: geometric between lo and hi).

    k_s may hold "inf"/"rigid" in a list, or ``rigid = true`` beside a range.
    """
    field = f"axes.{name}"
    rigid = False
    if isinstance(value, dict):
        value = dict(value)
        if name == "k_s" and "rigid" in value:
            rigid = value.pop("rigid")
            if not isinstance(rigid, bool):
                raise InputError(f"{field}.rigid: must be true or false")
        kinds = [k for k in value if k in ("linspace", "logspace")]
        extra = [k for k in value if k not in ("linspace", "logspace")]
        if extra or len(kinds) != 1:
            raise InputError(f"{field}: give a list or exactly one of linspace/logspace = [lo, hi, count]"
                             + (f" (unknown key {extra[0]!r})" if extra else ""))
        kind = kinds[0]
        r = value[kind]
        if not isinstance(r, list) or len(r) != 3:
            raise InputError(f"{field}.{kind}: must be [lo, hi, count]")
        lo, hi = _number(f"{field}.{kind} lo", r[0]), _number(f"{field}.{kind} hi", r[1])
        count = r[2]
        if isinstance(count, bool) or not isinstance(count, int) or count < 1:
            raise InputError(f"{field}.{kind}: count must be an integer >= 1, got {count!r}")
        if not (math.isfinite(lo) and math.isfinite(hi)):
            raise InputError(f"{field}.{kind}: bounds must be finite numbers, got [{lo}, {hi}]")
        if hi < lo or (hi == lo and count > 1):
            raise InputError(f"{field}.{kind}: bounds reversed or equal: lo={lo} must be < hi={hi}")
        if kind == "logspace" and lo <= 0:
            raise InputError(f"{field}.logspace: bounds must be > 0, got lo={lo}")
        vals = (np.geomspace if kind == "logspace" else np.linspace)(lo, hi, count)
        vals = np.asarray(vals, dtype=np.float64)
        if count > 1:
            vals[0], vals[-1] = lo, hi  # exact end points (geomspace rounds them)
    elif isinstance(value, list):
        if not value:
            raise InputError(f"{field}: empty axis")
        out = []
        for v in value:
            if name == "k_s" and isinstance(v, str) and v.lower() in ("inf", "rigid"):
                out.append(math.inf)
            else:
                out.append(_number(field, v))
        vals = np.asarray(out, dtype=np.float64)
    else:
        raise InputError(f"{field}: must be a list or a {{linspace|logspace = [lo, hi, count]}} table")
    if rigid:
        vals = np.concatenate([vals, [math.inf]])
    if np.any(np.isnan(vals)):
        raise InputError(f"{field}: NaN value")
    checks = {
        "n": (lambda v: np.isfinite(v) & (v > 0), "gear ratios must be finite and > 0"),
        "k_s": (lambda v: v > 0, "series stiffness must be > 0 (inf or 'rigid' for no spring)"),
        "k_p": (lambda v: np.isfinite(v) & (v >= 0), "parallel stiffness must be finite and >= 0"),
        "theta_eq_deg": (lambda v: np.isfinite(v), "angles must be finite (degrees)"),
    }
    ok, what = checks[name]
    bad = ~ok(vals)
    if bad.any():
        raise InputError(f"{field}: {what}, got {vals[bad][0]:g}")
    if len(np.unique(vals)) != len(vals):
        raise InputError(f"{field}: repeated value")
    return vals


_TOP_KEYS = {"topology", "motors", "motors_files", "regen", "reduce", "gait", "model", "axes", "run"}
_GAIT_KEYS = {"source", "mass", "stride_time", "harmonics", "samples"}
_MODEL_KEYS = {"u_max", "smoothing", "parallel", "switch_width"}
_RUN_KEYS = {"chunk_cells", "compression"}


def _check_keys(where, d, allowed):
    if not isinstance(d, dict):
        raise InputError(f"{where}: must be a table")
    for k in d:
        if k not in allowed:
            raise InputError(f"{where}: unknown key {k!r} (known: {', '.join(sorted(allowed))})")


def spec_from_dict(doc: dict, *, base_dir: Path | None = None) -> Spec:
    """Validate a parsed TOML document into a Spec; InputError (one line, names the field)."""
    _check_keys("sweep config", doc, _TOP_KEYS)
    topology = doc.get("topology", "sea")
    if topology not in model.TOPOLOGIES:
        raise InputError(f"topology: unknown topology {topology!r} (one of {', '.join(model.TOPOLOGIES)})")
    free = [_AXIS_OF[f] for f in model.FREE[topology]]
    axes_doc = doc.get("axes", {})
    _check_keys("axes", axes_doc, set(_AXIS_OF.values()))
    for a in axes_doc:
        if a not in free:
            raise InputError(f"axes.{a}: not a free parameter of topology {topology} (free: {', '.join(free)})")
    axes = {}
    for a in free:
        if a not in axes_doc:
            raise InputError(f"axes.{a}: required for topology {topology}")
        axes[a] = parse_axis(a, axes_doc[a])
    motors_files = doc.get("motors_files", [])
    if not isinstance(motors_files, list) or not all(isinstance(x, str) for x in motors_files):
        raise InputError("motors_files: must be a list of paths")
    if base_dir is not None:
        motors_files = [str(Path(base_dir, p).resolve()) for p in motors_files]  # relative to the config file
    catalog = motor_mod.load_catalog(*motors_files)
    motors = doc.get("motors", list(catalog.names))
    if not isinstance(motors, list) or not motors or not all(isinstance(m, str) for m in motors):
        raise InputError("motors: must be a non-empty list of catalog names")
    if len(set(motors)) != len(motors):
        raise InputError("motors: repeated motor")
    for m in motors:
        if m not in catalog.names:
            raise InputError(f"motors: unknown motor {m!r} (catalog has {', '.join(catalog.names)})")
    motors = [m for m in catalog.names if m in motors]  # catalog order: smallest first
    g = doc.get("gait", {})
    _check_keys("gait", g, _GAIT_KEYS)
    src = g.get("source", gait_mod.DEFAULT_GAIT)
    if not isinstance(src, str):
        raise InputError("gait.source: must be a built-in name or a CSV path")
    if base_dir is not None and src not in gait_mod.BUILTIN and not Path(src).is_absolute():
        src = str(Path(base_dir, src).resolve())
    gait = dict(source=src, mass=_number("gait.mass", g.get("mass", gait_mod.DEFAULT_MASS)),
                stride_time=None if g.get("stride_time") is None else _number("gait.stride_time", g["stride_time"]),
                harmonics=g.get("harmonics", gait_mod.DEFAULT_HARMONICS), samples=g.get("samples", DEFAULT_SAMPLES))
    for k in ("harmonics", "samples"):
        if isinstance(gait[k], bool) or not isinstance(gait[k], int):
            raise InputError(f"gait.{k}: must be an integer")
    m = doc.get("model", {})
    _check_keys("model", m, _MODEL_KEYS)
    from ankle_jax.cli.common import make_options

    options = make_options(_number("model.u_max", m.get("u_max", 48.0)),
                           _number("model.smoothing", m.get("smoothing", springs.DEFAULT_SMOOTHING)),
                           m.get("parallel", springs.UNIDIRECTIONAL),
                           _number("model.switch_width", m.get("switch_width", 0.0)))
    if options.parallel not in springs.PARALLEL_KINDS:
        raise InputError(f"model.parallel: one of {', '.join(springs.PARALLEL_KINDS)}, got {options.parallel!r}")
    regen = doc.get("regen", True)
    if not isinstance(regen, bool):
        raise InputError("regen: must be true or false")
    reduce = doc.get("reduce", [])
    if not isinstance(reduce, list) or not all(isinstance(x, str) for x in reduce):
        raise InputError("reduce: must be a list of axis names")
    for a in reduce:
        if a not in axes:
            raise InputError(f"reduce: {a!r} is not an axis of this sweep (axes: {', '.join(axes)})")
    if len(set(reduce)) != len(reduce):
        raise InputError("reduce: repeated axis")
    run_doc = doc.get("run", {})
    _check_keys("run", run_doc, _RUN_KEYS)
    chunk_cells = run_doc.get("chunk_cells", DEFAULT_CHUNK_CELLS)
    if isinstance(chunk_cells, bool) or not isinstance(chunk_cells, int) or not 1 <= chunk_cells <= MAX_CHUNK_CELLS:
        raise InputError(f"run.chunk_cells: must be an integer in [1, {MAX_CHUNK_CELLS}], got {chunk_cells!r}")
    compression = run_doc.get("compression", "lzf")
    if compression not in ("lzf", "gzip", "none"):
        raise InputError(f"run.compression: one of lzf, gzip, none, got {compression!r}")
    per_chunk = len(motors) * len(axes["n"]) * int(np.prod([len(axes[a]) for a in reduce]))
    if per_chunk > MAX_CHUNK_CELLS:
        what = f"motors x n x {' x '.join(reduce)}" if reduce else "motors x n"
        raise InputError(f"{'reduce' if reduce else 'axes.n'}: one work chunk ({what}) would hold {per_chunk} cells, "
                         f"more than {MAX_CHUNK_CELLS} (bounded memory); use fewer values or reduce over fewer axes")
    return Spec(topology=topology, axes=axes, motors=tuple(motors), motors_files=tuple(motors_files), gait=gait,
                options=options, regen=regen, reduce=tuple(a for a in axes if a in reduce),
                chunk_cells=chunk_cells, compression=compression, source=doc)


def load_spec(path) -> Spec:
    """Read and validate a sweep TOML file."""
    return spec_from_dict(read_toml(path, "config"), base_dir=Path(path).parent)


#: The built-in default grids (the paper's ranges, >= 1e7 cells per topology with both motors).
DEFAULT_GRIDS = {
    "sea": {"n": {"logspace": [50, 800, 2000]}, "k_s": {"logspace": [100, 2000, 2500], "rigid": True}},
    "pea": {"n": {"logspace": [50, 800, 250]}, "k_p": {"linspace": [0, 1500, 1001]},
            "theta_eq_deg": {"linspace": [-10, 10, 21]}},
    "sea_ups": {"n": {"logspace": [50, 800, 100]}, "k_s": {"logspace": [100, 2000, 24], "rigid": True},
                "k_p": {"linspace": [0, 1500, 101]}, "theta_eq_deg": {"linspace": [-10, 10, 21]}},
}


def default_spec(topology: str) -> Spec:
    return spec_from_dict({"topology": topology, "axes": DEFAULT_GRIDS[topology]})


# ---------------------------------------------------------------------------------------------
# kernels

class _Arrays:
    """Device inputs of a plan (one dtype): gait, stacked motors, internal axes (5 of them)."""

    def __init__(self, spec: Spec, gait, catalog, dtype):
        c = lambda x: jnp.asarray(x, dtype)  # noqa: E731
        self.angle, self.torque, self.dt = c(gait.angle), c(gait.torque), c(gait.dt)
        self.motor = catalog.subset(list(spec.motors)).motors.astype(dtype)
        internal = internal_axes(spec)
        self.n = c(internal["n"])
        ks = internal["k_s"]
        self.compliance = c(np.where(np.isinf(ks), 0.0, 1.0 / ks))
        self.k_p = c(internal["k_p"])
        self.theta = c(np.deg2rad(internal["theta_eq_deg"]))


def internal_axes(spec: Spec) -> dict:
    """All four design axes, absent ones at their rigid value (k_s inf, k_p 0, θ_eq 0)."""
    d = {"n": np.array([1.0]), "k_s": np.array([np.inf]), "k_p": np.array([0.0]), "theta_eq_deg": np.array([0.0])}
    d.update(spec.axes)
    return d


def _decode(origin, tile, arr: _Arrays):
    """Spring parameters of a tile's configurations, (C,) each, C = prod(tile); clipped at the edges."""
    ts, tp, tq = tile
    i = jnp.minimum(origin[0] + jnp.arange(ts, dtype=origin.dtype), arr.compliance.shape[0] - 1)
    j = jnp.minimum(origin[1] + jnp.arange(tp, dtype=origin.dtype), arr.k_p.shape[0] - 1)
    k = jnp.minimum(origin[2] + jnp.arange(tq, dtype=origin.dtype), arr.theta.shape[0] - 1)
    ii, jj, kk = (x.reshape(-1) for x in jnp.meshgrid(i, j, k, indexing="ij"))
    return arr.compliance[ii], arr.k_p[jj], arr.theta[kk]


def _spring_signals(compliance, k_p, theta, arr: _Arrays, options):
    """Per configuration: load torque (4, N) and gearbox kinematics (3, N) (eqs. 1-3, 6, 14)."""
    load = springs.load_torque(arr.torque, arr.angle, k_p, theta, kind=options.parallel, smoothing=options.smoothing)
    return load, springs.gearbox_kinematics(load, arr.angle, compliance)


def _motor_signals(load, kin, motor, dt, options):
    """Per configuration and motor: a, b, p, q (N,) and the stride integrals of the closed forms."""
    w1, w2, w3 = kin[0], kin[1], kin[2]
    p_mech = load[0] * w1  # gearbox power, independent of n (eq. 5)
    c = efficiency_factor(p_mech, motor.eta_tr, options.switch_width)
    kt, J, R, L, nu = motor.k_t, motor.inertia, motor.R, motor.L, motor.nu
    a = (J * w2 + nu * w1) / kt
    b = c * load[0] / kt
    p = R * a + L * (J * w3 + nu * w2) / kt + kt * w1
    q = R * b + L * (c * load[1] / kt)
    sums = dict(
        A=jnp.sum(R * a * a + kt * w1 * a) * dt,  # E_elec = n²A + B + D/n² (metrics_of's ∑(R I + k_t θ̇_m) I dt)
        B=jnp.sum(2.0 * R * a * b + kt * w1 * b) * dt,
        D=jnp.sum(R * b * b) * dt,
        Saa=jnp.mean(a * a), Sab=jnp.mean(a * b), Sbb=jnp.mean(b * b),  # mean I² = n²Saa + 2Sab + Sbb/n²
        rot2=jnp.sum((kt * a - nu * w1) * w1) * dt,  # rotor work = n² rot2 + rot0
        rot0=jnp.sum(kt * b * w1) * dt,
        wmax=jnp.max(jnp.abs(w1)),
        pm_peak=jnp.max(jnp.abs(p_mech)),
        em_abs=jnp.sum(jnp.abs(p_mech)) * dt,
    )
    return (a, b, p, q), sums


def _peaks(a, b, p, q, n, dt, full=True):
    """max|I|, max|U|, max|U I| and ∑ max(U I, 0) dt for I = n a + b/n, U = n p + q/n; (B, N) -> (B, G).

    Works with x = n²: n I = x a + b and n U = x p + q are one multiply-add per sample, and
    n² U I their product; the 1/n, 1/n² factors are applied once after the reductions. A scan
    over the samples with (B, G) carries keeps the reductions on the major axis, which XLA
    vectorizes (about 9x faster than reducing the minor axis of a (B, G, N) array).
    """
    x = (n * n)[None, :]

    def step(carry, s):
        at, bt, pt, qt = s
        cur = at[:, None] * x + bt[:, None]  # n I
        volt = pt[:, None] * x + qt[:, None]  # n U
        if not full:  # the constraints only (reduced sweeps pick the argmin first)
            return (jnp.maximum(carry[0], jnp.abs(cur)), jnp.maximum(carry[1], jnp.abs(volt))), None
        pel = cur * volt  # n² U I
        ci, cu, cp, ce = carry
        return (jnp.maximum(ci, jnp.abs(cur)), jnp.maximum(cu, jnp.abs(volt)), jnp.maximum(cp, jnp.abs(pel)),
                ce + jnp.maximum(pel, 0.0)), None

    zero = jnp.zeros((a.shape[0], n.shape[0]), a.dtype)
    carry, _ = jax.lax.scan(step, (zero,) * (4 if full else 2), (a.T, b.T, p.T, q.T), unroll=8)
    ninv = (1.0 / n)[None, :]
    xinv = ninv * ninv
    if not full:
        return carry[0] * ninv, carry[1] * ninv, None, None
    i_pk, u_pk, p_pk, e_pos = carry
    return i_pk * ninv, u_pk * ninv, p_pk * xinv, e_pos * xinv * dt


def electrical_peaks(a, b, p, q, n, dt):
    """max|U I| and ∑ max(U I, 0) dt of single cells: rows (K, N) with their gear ratio n (K,)."""
    x = (n * n)[:, None]
    pel = (a * x + b) * (p * x + q)  # n² U I
    xinv = 1.0 / (n * n)
    return jnp.max(jnp.abs(pel), axis=1) * xinv, jnp.sum(jnp.maximum(pel, 0.0), axis=1) * xinv * dt


PEAK_ROWS = 512  # rows per scan block: keeps the (rows, G) carries in cache for big chunks


def _peaks_blocked(rows, n, dt, full=True):
    """``_peaks`` over blocks of PEAK_ROWS rows (lax.map), padding the last block."""
    B = rows[0].shape[0]
    if B <= PEAK_ROWS:
        return _peaks(*rows, n, dt, full)
    nb = -(-B // PEAK_ROWS)
    pad = nb * PEAK_ROWS - B
    blocks = [jnp.pad(r, ((0, pad), (0, 0))).reshape(nb, PEAK_ROWS, -1) for r in rows]
    out = jax.lax.map(lambda blk: tuple(o for o in _peaks(*blk, n, dt, full) if o is not None), blocks)
    out = tuple(o.reshape(nb * PEAK_ROWS, -1)[:B] for o in out)
    return out if full else (*out, None, None)


def fast_tile(origin, tile, arr: _Arrays, options) -> model.Metrics:
    """Fast path: metrics of a tile, each (M, G, C)."""
    return _fast_parts(origin, tile, arr, options, True)[0]


def _fast_parts(origin, tile, arr: _Arrays, options, full: bool):
    """Fast path metrics (M, G, C) and the rows a, b, p, q (M*C, N) they came from.

    ``full=False`` leaves P_elec_peak_W and E_elec_noregen_J as NaN (not needed to choose
    the argmin of E_elec among feasible designs; computed afterwards for the argmin only).
    """
    compliance, k_p, theta = _decode(origin, tile, arr)
    load, kin = jax.vmap(_spring_signals, in_axes=(0, 0, 0, None, None))(compliance, k_p, theta, arr, options)
    per_config = jax.vmap(_motor_signals, in_axes=(0, 0, None, None, None))
    sig, s = jax.vmap(per_config, in_axes=(None, None, 0, None, None))(load, kin, arr.motor, arr.dt, options)
    M, C = s["A"].shape
    G = arr.n.shape[0]
    flat = [x.reshape(M * C, -1) for x in sig]
    i_pk, u_pk, p_pk, e_pos = (None if x is None else x.reshape(M, C, G)
                               for x in _peaks_blocked(flat, arr.n, arr.dt, full))
    if not full:
        p_pk = e_pos = jnp.full((M, C, G), jnp.nan, i_pk.dtype)
    mot = jax.tree_util.tree_map(lambda x: x[:, None, None], arr.motor)  # (M, 1, 1)
    s = {k: v[:, :, None] for k, v in s.items()}  # (M, C, 1)
    n = arr.n[None, None, :]
    n2 = n * n
    e_elec = n2 * s["A"] + s["B"] + s["D"] / n2
    rms = mot.k_t * jnp.sqrt(jnp.maximum(n2 * s["Saa"] + 2.0 * s["Sab"] + s["Sbb"] / n2, 0.0))
    ratios = (n * s["wmax"] / mot.speed_max, rms / mot.torque_cont, i_pk / mot.current_max, u_pk / options.u_max)
    shape = (M, C, G)
    design = model.Design(*(jnp.broadcast_to(x, shape) for x in
                            (n, compliance[None, :, None], k_p[None, :, None], theta[None, :, None])))
    valid = model.is_valid(design)
    feasible = valid & (ratios[0] <= 1.0) & (ratios[1] <= 1.0) & (ratios[2] <= 1.0) & (ratios[3] <= 1.0)
    full = lambda x: jnp.broadcast_to(x, shape)  # noqa: E731
    m = model.Metrics(
        P_mech_peak_W=full(s["pm_peak"]),
        E_mech_abs_J=full(s["em_abs"]),
        P_elec_peak_W=p_pk,
        E_elec_J=e_elec,
        E_elec_noregen_J=e_pos,
        speed_ratio=ratios[0],
        rms_torque_ratio=ratios[1],
        peak_current_ratio=ratios[2],
        voltage_ratio=ratios[3],
        feasible=feasible,
        reflected_inertia_kgm2=full(mot.inertia * n2),
        mean_motor_efficiency=(n2 * s["rot2"] + s["rot0"]) / e_elec,
        valid=valid,
    )
    return jax.tree_util.tree_map(lambda x: jnp.swapaxes(x, 1, 2), m), flat


def reference_tile(origin, tile, arr: _Arrays, options) -> model.Metrics:
    """Straightforward kernel: model.evaluate per decoded cell, each (M, G, C)."""
    compliance, k_p, theta = _decode(origin, tile, arr)

    def cell(n, c, kp, th, motor):
        return model.evaluate(model.Design(n, c, kp, th), motor,
                              gait_mod.Gait(arr.angle, arr.torque, arr.dt), options)

    over_c = jax.vmap(cell, in_axes=(None, 0, 0, 0, None))
    over_n = jax.vmap(over_c, in_axes=(0, None, None, None, None))
    over_m = jax.vmap(over_n, in_axes=(None, None, None, None, 0))
    return over_m(arr.n, compliance, k_p, theta, arr.motor)


KERNELS = {"fast": fast_tile, "reference": reference_tile}


# ---------------------------------------------------------------------------------------------
# plan: the pure per-chunk function

def choose_tile(spec: Spec) -> tuple[int, int, int]:
    """Tile over the internal spring axes (k_s, k_p, θ_eq): ~chunk_cells cells, reduced axes whole."""
    internal = internal_axes(spec)
    sizes = [len(internal[a]) for a in SPRING_AXES]
    per_config = len(spec.motors) * len(internal["n"])
    budget = max(1, spec.chunk_cells // per_config)
    tile = [1, 1, 1]
    for i, a in enumerate(SPRING_AXES):
        if a in spec.reduce:
            tile[i] = sizes[i]
    budget = max(1, budget // int(np.prod(tile)))
    for i in reversed(range(3)):
        if SPRING_AXES[i] in spec.reduce:
            continue
        tile[i] = max(1, min(sizes[i], budget))
        budget = max(1, budget // tile[i])
    return tuple(tile)


@dataclasses.dataclass
class Plan:
    """Everything a chunk needs; ``compute_chunk(plan, cid)`` is pure (no file access)."""

    spec: Spec
    grid: dict  # cube grid axes (storage order, motor first) -> values
    tile: tuple  # internal spring tile (ts, tp, tq)
    cube_tile: tuple  # tile over the cube's grid axes
    n_chunks: int
    fn: object  # jitted origin -> dict of arrays
    kernel: str
    gait: object = None  # what the plan was built from, so a remote worker can rebuild it
    catalog: object = None
    shard_dir: str | None = None  # absolute; set by run for sharded cubes (chunk writers write there)


def _reduce(metrics: dict, reduce_dims: tuple[int, ...], objective: str):
    """Min of the objective among feasible designs over ``reduce_dims`` of (M, G, ts, tp, tq) arrays.

    Where no design is feasible, the min over all designs (feasible stays False). Returns the
    metrics at the argmin and the argmin's index along each reduced dim.
    """
    keep = [d for d in range(5) if d not in reduce_dims]
    perm = keep + list(reduce_dims)

    def flat(x):
        x = jnp.transpose(x, perm)
        return x.reshape(x.shape[: len(keep)] + (-1,))

    obj = flat(metrics[objective])
    feas = flat(metrics["feasible"])
    any_feas = jnp.any(feas, axis=-1, keepdims=True)
    score = jnp.where(feas | ~any_feas, obj, jnp.inf)
    score = jnp.where(jnp.isnan(score), jnp.inf, score)
    best = jnp.argmin(score, axis=-1)
    out = {k: jnp.take_along_axis(flat(v), best[..., None], axis=-1)[..., 0] for k, v in metrics.items()}
    sizes = [metrics[objective].shape[d] for d in reduce_dims]
    idx = jnp.unravel_index(best, sizes)
    return out, dict(zip(reduce_dims, idx))


def make_plan(spec: Spec, gait, catalog, *, kernel: str = "fast", dtype=jnp.float32) -> Plan:
    arr = _Arrays(spec, gait, catalog, dtype)
    tile = choose_tile(spec)
    internal = internal_axes(spec)
    grid = {"motor": np.asarray(spec.motors, dtype=np.str_), **spec.axes}
    itile = {"motor": len(spec.motors), "n": len(internal["n"]), **dict(zip(SPRING_AXES, tile))}
    cube_tile = tuple(itile[a] for a in grid)
    n_chunks = int(np.prod(cube.tile_grid([len(v) for v in grid.values()], cube_tile)))
    options, tile_fn = spec.options, KERNELS[kernel]
    dim_of = {"n": 1, "k_s": 2, "k_p": 3, "theta_eq_deg": 4}
    reduce_dims = tuple(dim_of[a] for a in spec.reduce)
    objective = spec.objective

    # Reduced E_elec sweeps need only the constraint peaks to pick the argmin; the electrical
    # peak and positive part are then computed for the kept designs only (~1.8x less work).
    lazy = kernel == "fast" and bool(reduce_dims) and objective == "E_elec_J"
    configs = int(np.prod(tile))

    @jax.jit
    def fn(origin):
        if lazy:
            met, rows = _fast_parts(origin, tile, arr, options, False)
            m = met._asdict()
        else:
            m = tile_fn(origin, tile, arr, options)._asdict()
        m.pop("valid")
        m = {k: v.reshape(v.shape[:2] + tile) for k, v in m.items()}  # (M, G, ts, tp, tq)
        if reduce_dims:
            if lazy:  # carry each cell's indices through the argmin
                shape = m[objective].shape
                m.update({f"_i{d}": jax.lax.broadcasted_iota(jnp.int32, shape, d) for d in range(5)})
            m, idx = _reduce(m, reduce_dims, objective)
            if lazy:
                im, ig, i_s, ip, iq = (m.pop(f"_i{d}") for d in range(5))
                row = (im * configs + (i_s * tile[1] + ip) * tile[2] + iq).reshape(-1)
                pk, ep = electrical_peaks(*(r[row] for r in rows), arr.n[ig.reshape(-1)], arr.dt)
                m["P_elec_peak_W"], m["E_elec_noregen_J"] = pk.reshape(im.shape), ep.reshape(im.shape)
            m.update({f"argmin_{a}": idx[d].astype(jnp.int32) for a, d in zip(spec.reduce, reduce_dims)})
        return m

    return Plan(spec, grid, tile, cube_tile, n_chunks, fn, kernel, gait, catalog)


def chunk_origin(plan: Plan, cid: int) -> np.ndarray:
    internal = internal_axes(plan.spec)
    counts = cube.tile_grid([len(internal[a]) for a in SPRING_AXES], plan.tile)
    pos = np.unravel_index(int(cid), counts)
    return np.asarray([p * t for p, t in zip(pos, plan.tile)], dtype=np.int32)


def _finish(plan: Plan, cid: int, raw: dict) -> dict:
    """Trim a tile's arrays to the grid, drop absent axes: the chunk's storage slab."""
    internal = internal_axes(plan.spec)
    origin = chunk_origin(plan, cid)
    ext = [min(t, len(internal[a]) - o) for a, t, o in zip(SPRING_AXES, plan.tile, origin)]
    present = [a for a in ("n", *SPRING_AXES) if a in plan.spec.axes and a not in plan.spec.reduce]
    out = {}
    for k, v in raw.items():
        v = np.asarray(v)
        full = v.ndim == 5
        dims = ["motor", "n", *SPRING_AXES] if full else ["motor"] + [a for a in ("n", *SPRING_AXES)
                                                                     if a not in plan.spec.reduce]
        sl = tuple(slice(0, ext[SPRING_AXES.index(a)]) if a in SPRING_AXES else slice(None) for a in dims)
        v = v[sl]
        keep = [i for i, a in enumerate(dims) if a == "motor" or a in present]
        v = v.reshape([v.shape[i] for i in keep])
        out[k] = v.astype(np.uint8) if k == "feasible" else v
    return out


def compute_chunk(plan: Plan, cid: int) -> dict:
    """The pure per-chunk function: chunk id -> {dataset name: NumPy slab} (storage order)."""
    return _finish(plan, cid, jax.device_get(plan.fn(chunk_origin(plan, cid))))


# ---------------------------------------------------------------------------------------------
# the writer: metadata, resume, progress, interruption

def identity(spec: Spec, gait, catalog, plan: Plan) -> dict:
    """What must match for a cube to be resumed (each part hashed separately, named on mismatch)."""
    sub = catalog.subset(list(spec.motors))
    parts = {
        "topology": spec.topology,
        "grid": {a: v for a, v in spec.axes.items()},
        "gait": dict(source=gait.source, sha256=gait.sha256, mass=gait.mass, harmonics=gait.harmonics,
                     samples=gait.samples, stride_time=gait.stride_time),
        "model": dataclasses.asdict(spec.options) | {"regen": spec.regen},
        "motors": {"names": list(sub.names), "entries": list(sub.entries)},
        "reduction": list(spec.reduce),
        "chunking": list(plan.tile),
        "layout": "shards" if plan.shard_dir else "contiguous",
    }
    return {k: hashlib.sha256(cube.dumps(v).encode()).hexdigest()[:16] for k, v in parts.items()}


def metadata(spec: Spec, gait, catalog, plan: Plan) -> dict:
    sub = catalog.subset(list(spec.motors))
    return {
        "gait": dict(source=gait.source, sha256=gait.sha256, mass=gait.mass, harmonics=gait.harmonics,
                     samples=gait.samples, stride_time=gait.stride_time, stride_time_arg=spec.gait["stride_time"],
                     smoothing=f"Fourier series, {gait.harmonics} harmonics"),
        "options": dataclasses.asdict(spec.options),
        "motors": {"names": list(sub.names), "entries": list(sub.entries)},
        "regen": spec.regen,
        "objective": spec.objective,
        "reduce": list(spec.reduce),
        "grid_spec": spec.source,
        "grid": {a: v for a, v in spec.axes.items()},
        "kernel": plan.kernel,
        "dtype": "float32",
        "version": __version__,
        "created": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        "identity": identity(spec, gait, catalog, plan),
    }


def _fingerprint(ident: dict) -> str:
    return hashlib.sha256(cube.dumps(ident).encode()).hexdigest()


def _check_output(path: Path):
    parent = path.parent if str(path.parent) else Path(".")
    if path.is_dir():
        raise InputError(f"output: {path} is a directory")
    if not parent.is_dir():
        raise InputError(f"output: directory {parent} does not exist")
    if not os.access(parent, os.W_OK) or (path.exists() and not os.access(path, os.W_OK)):
        raise InputError(f"output: cannot write {path}: permission denied")


class Interrupted(Exception):
    pass


def _shard_dir(shards, path: Path) -> str:
    d = Path(shards)
    try:
        d.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise InputError(f"--shards: cannot create directory {d}: {e.strerror}") from None
    if not os.access(d, os.W_OK):
        raise InputError(f"--shards: cannot write to {d}")
    return str(d.resolve())


def in_process(plan: Plan, todo: list[int]):
    """The default chunk source: computes here, dispatching the next chunk before storing the last."""
    pending = None
    for cid in todo + [None]:
        nxt = (cid, plan.fn(chunk_origin(plan, cid))) if cid is not None else None  # async dispatch
        if pending is not None:
            pcid, raw = pending
            yield pcid, _finish(plan, pcid, jax.device_get(raw))
        pending = nxt


def plan_key(plan: Plan) -> str:
    """The sweep's fingerprint (what a cube must match to be resumed), e.g. to key remote caches."""
    return _fingerprint(identity(plan.spec, plan.gait, plan.catalog, plan))


def run(spec: Spec, path, *, overwrite: bool = False, progress=None, kernel: str = "fast",
        max_chunks: int | None = None, source=None, shards=None) -> dict:
    """Sweep ``spec`` into the cube at ``path``, resuming a matching cube; returns a summary.

    ``progress(done_cells, total_cells)`` is called after each chunk. SIGINT (Ctrl-C) or SIGTERM
    stops between chunks, closes the cube cleanly with every finished chunk and raises
    ``Interrupted``; rerunning resumes. ``source(plan, todo)`` yields ``(chunk id, arrays)`` in
    any order (default ``in_process``; ``dask_sweep.chunk_source`` farms them to a cluster):
    whoever computes, this process is the only writer of the cube. With ``shards`` (a
    directory) each chunk goes to its own shard file there (written by whoever computed it; a
    source yields None for a chunk whose shard it wrote) and the cube's metrics are HDF5
    virtual datasets over the shards, so the cube writer moves no bulk data.
    """
    path = Path(path)
    _check_output(path)
    catalog = motor_mod.load_catalog(*spec.motors_files)
    gait = gait_mod.load(spec.gait["source"], mass=spec.gait["mass"], stride_time=spec.gait["stride_time"],
                         harmonics=spec.gait["harmonics"], samples=spec.gait["samples"])
    plan = make_plan(spec, gait, catalog, kernel=kernel)
    if shards is not None:
        plan.shard_dir = _shard_dir(shards, path)
    meta = metadata(spec, gait, catalog, plan)
    fp = _fingerprint(meta["identity"])
    with cube.writer_lock(path):
        writer = None
        if path.exists() and not overwrite:
            try:
                with cube.open(path) as old:
                    if old.fingerprint != fp:
                        theirs = old.meta.get("identity", {})
                        diff = [k for k, v in meta["identity"].items() if theirs.get(k) != v] or ["format"]
                        raise InputError(f"output: {path} holds a different sweep ({diff[0]} differs); "
                                         f"use --overwrite to replace it or choose another -o")
            except InputError as e:
                if "holds a different sweep" in str(e):
                    raise
                raise InputError(f"output: {path} exists and is not a resumable cube ({e}); "
                                 f"use --overwrite to replace it") from None
            writer = cube.CubeWriter.resume(path)
        if writer is None:
            tmp = path.with_name(f".{path.name}.new")
            writer = cube.CubeWriter.create(tmp, topology=spec.topology, grid=plan.grid, tile=plan.cube_tile,
                                            reduced_over=spec.reduce, meta=meta, fingerprint=fp,
                                            compression=spec.compression,
                                            shards=os.path.relpath(plan.shard_dir, path.resolve().parent)
                                            if plan.shard_dir else None)
            os.replace(tmp, path)  # the old file is replaced only by a valid new cube
        todo = [int(c) for c in np.flatnonzero(~writer.done)]
        if max_chunks is not None:
            todo = todo[:max_chunks]
        grid_shape = [len(v) for v in plan.grid.values()]

        def cells_of(cid):
            return int(np.prod([s.stop - s.start for s in cube.tile_slices(cid, grid_shape, plan.cube_tile)]))

        done_cells = sum(cells_of(c) for c in np.flatnonzero(writer.done))
        done_before = done_cells
        stop = []  # set by SIGINT/SIGTERM; checked between chunks so a signal never lands mid-write

        def on_signal(signum, frame):
            stop.append(signum)

        handlers = {}
        if threading_main():
            for sig in (signal.SIGINT, signal.SIGTERM):
                handlers[sig] = signal.signal(sig, on_signal)
        t0 = time.perf_counter()
        chunks = (source or in_process)(plan, todo)
        try:
            for cid, arrays in chunks if todo and not stop else ():
                if plan.shard_dir and arrays is not None:
                    cube.write_shard(Path(plan.shard_dir) / cube.shard_name(cid), arrays, spec.compression)
                    arrays = None
                writer.write_chunk(cid, arrays)
                done_cells += cells_of(cid)
                if progress is not None:
                    progress(done_cells, spec.cells)
                if stop:
                    break
        except BaseException:
            writer.close()  # everything flushed so far stays valid
            raise
        finally:
            chunks.close()  # drop work in flight
            for sig, h in handlers.items():
                signal.signal(sig, h)
        if stop:
            writer.close()
            raise Interrupted(f"interrupted: {int(writer.done.sum())} of {plan.n_chunks} chunks are in {path}; "
                              f"rerun the same command to resume")
        elapsed = time.perf_counter() - t0
        complete = bool(writer.done.all())
        writer.close()
    computed = done_cells - done_before
    return dict(path=str(path), topology=spec.topology, cells=spec.cells, chunks=plan.n_chunks,
                computed_cells=computed, seconds=elapsed, complete=complete,
                rate=computed / elapsed if elapsed > 0 else float("nan"))


def threading_main() -> bool:
    import threading

    return threading.current_thread() is threading.main_thread()

"""Sweep throughput and peak memory: (a) plain NumPy broadcasting, (b) vmap(model.evaluate), (c) the fast path.

Methods ``reduced`` and ``reduced_every`` time the fast path on the same grid reduced over k_p and
θ_eq (cells counted before the reduction): with the bounds and candidate checks (the default) and
with every cell's constraint peaks (``grid._argmin.PRUNE`` off).

Each method runs in its own subprocess (so its peak RSS is its own) on the same grid, after
one warm-up chunk (compilation excluded for the JAX kernels). Optionally also times the
end-to-end CLI sweeps of the acceptance list (1e8 cells, all metrics; 1e9 cells reduced over
k_p and θ_eq). Results go to benchmarks/results/<name>.json.

    PYTHONPATH=$PWD python3 benchmarks/sweep_bench.py                    # (a), (b), (c) only, ~1 min
    PYTHONPATH=$PWD python3 benchmarks/sweep_bench.py --e2e 1e8 --e2e 1e9r  # + the end-to-end runs
    PYTHONPATH=$PWD python3 benchmarks/sweep_bench.py --methods fast --min-seconds 0.5 --results-dir /tmp  # a check
    PYTHONPATH=$PWD python3 benchmarks/sweep_bench.py --scaling --name scaling    # cells/s vs G, N, motors (+ PNG)
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import platform
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent

#: The comparison grid (sea_ups, both motors): 2 x 100 x 10 x 20 x 13 = 520,000 cells.
GRID = {"topology": "sea_ups", "gait": {"samples": 400},
        "axes": {"n": {"logspace": [50, 800, 100]}, "k_s": {"logspace": [100, 2000, 9], "rigid": True},
                 "k_p": {"linspace": [0, 1500, 20]}, "theta_eq_deg": {"linspace": [-10, 10, 13]}}}

#: End-to-end CLI sweeps (TOML text): the acceptance list's 1e8 full and 1e9 reduced grids, and 2e8 reduced.
E2E = {
    "1e8": """topology = "sea_ups"
[gait]
samples = 400
[axes]
n = {logspace = [50, 800, 100]}
k_s = {logspace = [100, 2000, 24], rigid = true}
k_p = {linspace = [0, 1500, 100]}
theta_eq_deg = {linspace = [-10, 10, 200]}
""",  # 2 x 100 x 25 x 100 x 200 = 1.0e8 cells, all metrics stored
    "1e9r": """topology = "sea_ups"
reduce = ["k_p", "theta_eq_deg"]
[gait]
samples = 400
[axes]
n = {logspace = [50, 800, 100]}
k_s = {logspace = [100, 2000, 499], rigid = true}
k_p = {linspace = [0, 1500, 100]}
theta_eq_deg = {linspace = [-10, 10, 100]}
[run]
chunk_cells = 2000000
""",  # 2 x 100 x 500 x 100 x 100 = 1.0e9 cells, min over k_p and θ_eq kept (1e5-cell cube)
    "2e8r": """topology = "sea_ups"
reduce = ["k_p", "theta_eq_deg"]
[gait]
samples = 400
[axes]
n = {logspace = [50, 800, 100]}
k_s = {logspace = [100, 2000, 99], rigid = true}
k_p = {linspace = [0, 1500, 100]}
theta_eq_deg = {linspace = [-10, 10, 100]}
[run]
chunk_cells = 2000000
""",  # 2 x 100 x 100 x 100 x 100 = 2.0e8 cells reduced over k_p and θ_eq, the one-design-space target's grid
}


# ---------------------------------------------------------------------------------------------
# (a) the model as a plain NumPy broadcasting program, float64, as peers write it

def numpy_metrics(n, compliance, k_p, theta, mot: dict, angle, torque, dt, u_max=48.0, s=0.01):
    """All metrics for cells (1-D arrays), broadcasting (cells, samples) arrays; eqs. 1-13."""
    n, c, kp, th = (np.asarray(v, dtype=np.float64)[:, None] for v in (n, compliance, k_p, theta))
    x = angle[0][None, :] - th
    r = np.sqrt(x * x + s * s)
    f0, f1 = 0.5 * kp * (x + r), 0.5 * kp * (1.0 + x / r)
    f2 = 0.5 * kp * s * s / r**3
    f3 = -3.0 * f2 * x / (r * r)
    t1, t2, t3 = angle[1][None, :], angle[2][None, :], angle[3][None, :]
    tl0 = torque[0] + f0
    tl1 = torque[1] + f1 * t1
    tl2 = torque[2] + f2 * t1 * t1 + f1 * t2
    tl3 = torque[3] + f3 * t1**3 + 3.0 * f2 * t1 * t2 + f1 * t3
    w, acc, jerk = n * (t1 + c * tl1), n * (t2 + c * tl2), n * (t3 + c * tl3)
    p_mech = tl0 * w / n
    C = np.where(p_mech > 0, 1.0 / mot["eta_tr"], mot["eta_tr"])
    J = mot["J_m"] + mot["J_tr"]
    cur = (J * acc + C * tl0 / n + mot["nu"] * w) / mot["k_t"]
    rate = (J * jerk + C * tl1 / n + mot["nu"] * acc) / mot["k_t"]
    volt = mot["L"] * rate + mot["R"] * cur + mot["k_t"] * w
    p_el = volt * cur
    e_el = np.sum((mot["R"] * cur + mot["k_t"] * w) * cur, axis=1) * dt
    ratios = [np.max(np.abs(w), axis=1) / mot["speed_max"],
              np.sqrt(np.mean((mot["k_t"] * cur) ** 2, axis=1)) / mot["torque_cont"],
              np.max(np.abs(cur), axis=1) / mot["current_max"], np.max(np.abs(volt), axis=1) / u_max]
    return dict(
        P_mech_peak_W=np.max(np.abs(p_mech), axis=1), E_mech_abs_J=np.sum(np.abs(p_mech), axis=1) * dt,
        P_elec_peak_W=np.max(np.abs(p_el), axis=1), E_elec_J=e_el,
        E_elec_noregen_J=np.sum(np.maximum(p_el, 0.0), axis=1) * dt,
        speed_ratio=ratios[0], rms_torque_ratio=ratios[1], peak_current_ratio=ratios[2], voltage_ratio=ratios[3],
        feasible=np.all(np.stack(ratios) <= 1.0, axis=0), reflected_inertia_kgm2=J * n[:, 0] ** 2,
        mean_motor_efficiency=np.sum((mot["k_t"] * cur - mot["nu"] * w) * w, axis=1) * dt / e_el,
    )


def run_numpy(spec, gait, catalog, batch=2048):
    import itertools

    from ankle_jax.engine import grid

    ax = grid.internal_axes(spec)
    angle, torque, dt = np.asarray(gait.angle), np.asarray(gait.torque), float(gait.dt)
    motors = {m: {k: float(v) for k, v in vars(catalog[m]).items()} for m in spec.motors}
    ks = ax["k_s"]
    comp = np.where(np.isinf(ks), 0.0, 1.0 / ks)
    cells = [(m, n, c, kp, np.deg2rad(th)) for m, n, c, kp, th in
             itertools.product(spec.motors, ax["n"], comp, ax["k_p"], ax["theta_eq_deg"])]  # as peers do
    out = {}
    t0 = time.perf_counter()
    for start in range(0, len(cells), batch):
        part = cells[start:start + batch]
        for m in spec.motors:
            sel = [x for x in part if x[0] == m]
            if not sel:
                continue
            cols = np.asarray([x[1:] for x in sel], dtype=np.float64).T
            res = numpy_metrics(*cols, motors[m], angle, torque, dt, u_max=spec.options.u_max,
                                s=spec.options.smoothing)
            for k, v in res.items():
                out.setdefault(k, []).append(v)
    return time.perf_counter() - t0, len(cells), {k: np.concatenate(v) for k, v in out.items()}


def run_jax(spec, gait, catalog, kernel, min_seconds=2.0):
    from ankle_jax.engine import grid

    plan = grid.make_plan(spec, gait, catalog, kernel=kernel)
    # Compile through the timed call itself: compute_chunk runs in its own float64 context, and
    # calling plan.fn outside it would compile a second variant, inside the timed loop.
    grid.compute_chunk(plan, 0)
    t0, reps = time.perf_counter(), 0
    while reps == 0 or time.perf_counter() - t0 < min_seconds:  # whole grids, for at least min_seconds
        outs = [grid.compute_chunk(plan, c) for c in range(plan.n_chunks)]
        reps += 1
    return (time.perf_counter() - t0) / reps, spec.cells, outs


def child(method: str, out_path: str, min_seconds: float):
    import ankle_jax as aj

    from ankle_jax.engine.grid import _argmin

    spec = aj.GridSpec.from_dict(GRID)
    if method.startswith("reduced"):  # the same grid reduced over k_p and θ_eq (cells counted before the reduction)
        spec = aj.GridSpec.from_dict({**GRID, "reduce": ["k_p", "theta_eq_deg"]})
        _argmin.PRUNE = method == "reduced"  # "reduced_every": every cell's constraint peaks, as before the bounds
    gait = aj.load_gait(samples=spec.gait["samples"])
    catalog = aj.load_catalog()
    if method == "numpy":
        secs, cells, res = run_numpy(spec, gait, catalog)
        sample = {k: float(v[0]) for k, v in res.items() if k != "feasible"}
    else:
        secs, cells, res = run_jax(spec, gait, catalog, "fast" if method.startswith("reduced") else method, min_seconds)
        sample = {k: float(np.asarray(v).reshape(-1)[0]) for k, v in res[0].items() if k != "feasible"}
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    Path(out_path).write_text(json.dumps(dict(method=method, seconds=secs, cells=cells, rate=cells / secs,
                                              peak_rss_MB=rss, first_cell=sample)))


# ---------------------------------------------------------------------------------------------
# scaling: cells/s against the number of gear ratios, samples and motors

#: (gear ratios, samples, motors): the base point (100, 400, 2) and one axis varied at a time.
SCALING = [(25, 400, 2), (100, 400, 2), (400, 400, 2), (1000, 400, 2), (100, 200, 2), (100, 1600, 2), (100, 400, 1)]


def scaling_grid(G, N, M, reduce=False):
    doc = {"topology": "sea_ups", "motors": ["RE40", "RE50"][:M], "gait": {"samples": N},
           "axes": {"n": {"logspace": [50, 800, G]}, "k_s": {"logspace": [100, 2000, 4], "rigid": True},
                    "k_p": {"linspace": [0, 1500, 4]}, "theta_eq_deg": {"linspace": [-10, 10, 3]}}}
    if reduce:  # 260 designs per reduced group, as the comparison grid (the 4 x 3 above is too few to prune)
        doc["reduce"] = ["k_p", "theta_eq_deg"]
        doc["axes"].update(k_p={"linspace": [0, 1500, 20]}, theta_eq_deg={"linspace": [-10, 10, 13]})
    return doc


def scaling_child(out_path: str, min_seconds: float):
    """One process: for each point, NumPy (all metrics, float64, batched) and the fast path, full and
    reduced (constraint peaks only; by the scan and by the envelope), in the same run."""
    import ankle_jax as aj
    from ankle_jax.engine.grid import _argmin, _kernels

    catalog = aj.load_catalog()
    rows = []
    for G, N, M in SCALING:
        gait = aj.load_gait(samples=N)
        full = aj.GridSpec.from_dict(scaling_grid(G, N, M))
        red = aj.GridSpec.from_dict(scaling_grid(G, N, M, reduce=True))
        secs, cells, _ = run_numpy(full, gait, catalog)
        row = dict(G=G, N=N, motors=M, cells=cells, numpy=cells / secs, load_avg=os.getloadavg()[0])
        row["full"] = cells / run_jax(full, gait, catalog, "fast", min_seconds)[0]
        orig = _kernels._use_envelope
        _argmin.PRUNE = False  # every cell's constraint peaks, by the scan and by the envelope
        for name, use in (("reduced_scan", lambda g, n: False), ("reduced_envelope", lambda g, n: True)):
            _kernels._use_envelope = use
            try:
                row[name] = red.cells / run_jax(red, gait, catalog, "fast", min_seconds)[0]
            finally:
                _kernels._use_envelope = orig
        _argmin.PRUNE = True
        row["reduced_bounds"] = red.cells / run_jax(red, gait, catalog, "fast", min_seconds)[0]
        row["reduced_default_uses_envelope"] = bool(orig(G, N))
        rows.append(row)
        print(json.dumps(row), flush=True)
    Path(out_path).write_text(json.dumps(rows))


def scaling_table(rows) -> str:
    head = ("| G (n) | N (samples) | motors | cells | numpy cells/s | full: cells/s (× numpy) | "
            "reduced, every cell by the scan (×) | by the envelope (×) | (which of the two) | "
            "reduced, bounds + candidates (×) | load |\n|---|---|---|---|---|---|---|---|---|---|---|\n")
    out = []
    for r in rows:
        x = lambda k: f"{r[k]:.3g} ({r[k] / r['numpy']:.0f}×)"  # noqa: E731
        out.append(f"| {r['G']} | {r['N']} | {r['motors']} | {r['cells']} | {r['numpy']:.3g} | {x('full')} | "
                   f"{x('reduced_scan')} | {x('reduced_envelope')} | "
                   f"{'envelope' if r['reduced_default_uses_envelope'] else 'scan'} | "
                   f"{x('reduced_bounds') if 'reduced_bounds' in r else '–'} | {r['load_avg']:.1f} |")
    return head + "\n".join(out) + "\n"


def scaling_plot(rows, path: Path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(13, 4), sharey=True)
    base = dict(G=100, N=400, motors=2)
    for ax, key, label in zip(axes, ("G", "N", "motors"), ("gear ratios G", "samples per stride N", "motors")):
        pts = sorted((r for r in rows if all(r[k] == v for k, v in base.items() if k != key)), key=lambda r: r[key])
        xs = [r[key] for r in pts]
        for name, style in (("numpy", "k--"), ("full", "o-"), ("reduced_scan", "s-"), ("reduced_envelope", "^-"),
                            ("reduced_bounds", "D-")):
            if all(name in r for r in pts):
                ax.plot(xs, [r[name] for r in pts], style, label=name.replace("_", ", "))
        ax.set_xscale("log" if key != "motors" else "linear")
        ax.set_yscale("log")
        ax.set_xticks(xs, [str(x) for x in xs], minor=False)
        ax.set_xticks([], minor=True)
        ax.set_xlabel(label)
        ax.grid(True, which="both", alpha=0.3)
    axes[0].set_ylabel("cells / s")
    axes[0].legend(fontsize=8)
    loads = [r["load_avg"] for r in rows]
    fig.suptitle(f"sweep throughput, sea_ups; 2 shared cores, load average {min(loads):.1f}-{max(loads):.1f}")
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def e2e(name: str, workdir: Path) -> dict:
    cfg = workdir / f"{name}.toml"
    cfg.write_text(E2E[name])
    out = workdir / f"{name}.h5"
    cmd = [sys.executable, "-m", "ankle_jax", "sweep", str(cfg), "-o", str(out), "--overwrite", "--quiet"]
    t0 = time.perf_counter()
    r = subprocess.run(["/usr/bin/time", "-v", *cmd], capture_output=True, text=True, env=_env())
    wall = time.perf_counter() - t0
    rss = next((float(line.split()[-1]) / 1024.0 for line in r.stderr.splitlines() if "Maximum resident" in line), None)
    size = out.stat().st_size / 1e6 if out.exists() else None
    if out.exists():
        out.unlink()
    return dict(name=name, returncode=r.returncode, wall_s=wall, peak_rss_MB=rss, file_MB=size,
                stdout=r.stdout.strip()[-400:], stderr=r.stderr.strip().splitlines()[:2])


def _env():
    return {**os.environ, "PYTHONPATH": str(ROOT)}


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--child", help=argparse.SUPPRESS)
    ap.add_argument("--plot-only", help=argparse.SUPPRESS)  # redraw a scaling JSON's PNG
    ap.add_argument("--scaling", action="store_true",
                    help="Only the scaling table (cells/s vs G, N, motors; NumPy in the same run): JSON, .md and .png.")
    ap.add_argument("--out", help=argparse.SUPPRESS)
    ap.add_argument("--methods", default="numpy,reference,fast,reduced,reduced_every")
    ap.add_argument("--e2e", action="append", default=[], choices=sorted(E2E))
    ap.add_argument("--workdir", default=None, help="Where the end-to-end cubes go (deleted after).")
    ap.add_argument("--name", default=None, help="Results file name (default: timestamp).")
    ap.add_argument("--results-dir", default=str(HERE / "results"), help="Where the results file goes.")
    ap.add_argument("--min-seconds", type=float, default=2.0,
                    help="Repeat the JAX kernels' whole grid for at least this long.")
    args = ap.parse_args()
    if args.child == "scaling":
        return scaling_child(args.out, args.min_seconds)
    if args.child:
        return child(args.child, args.out, args.min_seconds)
    if args.plot_only:
        return scaling_plot(json.loads(Path(args.plot_only).read_text())["rows"], Path(args.plot_only).with_suffix(".png"))
    if args.scaling:
        return scaling_main(args)
    results = {}
    with tempfile.TemporaryDirectory() as tmp:
        for m in args.methods.split(","):
            out = Path(tmp) / f"{m}.json"
            r = subprocess.run([sys.executable, __file__, "--child", m, "--out", str(out),
                                "--min-seconds", str(args.min_seconds)], env=_env())
            if r.returncode == 0:
                results[m] = json.loads(out.read_text())
                print(f"{m:10s} {results[m]['rate']:12.4g} cells/s  peak RSS {results[m]['peak_rss_MB']:.0f} MB",
                      flush=True)
        work = Path(args.workdir or tmp)
        work.mkdir(parents=True, exist_ok=True)
        ends = []
        for name in args.e2e:
            ends.append(e2e(name, work))
            print(json.dumps(ends[-1]), flush=True)
    ratios = {}
    for fast in ("fast", "reduced", "reduced_every"):
        for m in ("numpy", "reference"):
            if fast in results and m in results:
                ratios[f"{fast}_over_{m}"] = results[fast]["rate"] / results[m]["rate"]
    doc = dict(
        created=datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        machine=dict(platform=platform.platform(), cpus=os.cpu_count(), load_avg=os.getloadavg(),
                     note="2-core CPU shared with other jobs unless stated"),
        grid=GRID, methods=results, ratios=ratios, end_to_end=ends,
    )
    results_dir = Path(args.results_dir)
    results_dir.mkdir(parents=True, exist_ok=True)
    name = args.name or datetime.datetime.now().strftime("%Y%m%dT%H%M%S")
    path = results_dir / f"{name}.json"
    path.write_text(json.dumps(doc, indent=2) + "\n")
    print("ratios", json.dumps(ratios), "->", path)


def scaling_main(args):
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "scaling.json"
        subprocess.run([sys.executable, __file__, "--child", "scaling", "--out", str(out),
                        "--min-seconds", str(args.min_seconds)], env=_env(), check=True)
        rows = json.loads(out.read_text())
    results_dir = Path(args.results_dir)
    results_dir.mkdir(parents=True, exist_ok=True)
    name = args.name or "scaling_" + datetime.datetime.now().strftime("%Y%m%dT%H%M%S")
    doc = dict(created=datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
               machine=dict(platform=platform.platform(), cpus=os.cpu_count(), load_avg=os.getloadavg(),
                            note="2-core CPU shared with other jobs unless stated"),
               numpy="all metrics, float64, batches of 2048 cells (the same baseline for every column)",
               full="fast path, all metrics, float32", reduced="fast path reduced over k_p and theta_eq, float32; cells = grid cells: "
               "reduced_scan/_envelope: constraint peaks for every cell (grid._argmin.PRUNE off); "
               "reduced_bounds: the default (bounds, candidates checked exactly); electrical peak for the kept ones",
               rows=rows)
    (results_dir / f"{name}.json").write_text(json.dumps(doc, indent=2) + "\n")
    (results_dir / f"{name}.md").write_text(scaling_table(rows))
    scaling_plot(rows, results_dir / f"{name}.png")
    print(scaling_table(rows))
    print("->", results_dir / f"{name}.json", results_dir / f"{name}.png")


if __name__ == "__main__":
    main()

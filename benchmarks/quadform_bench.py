"""The plain grid's sweep reduced over k_p and θ_eq: the grid engine against the quadratic forms.

Same grid, same process layout: each method in its own subprocess (its peak RSS its own), after a
warm-up (compilation excluded), and the NumPy baseline of ``sweep_bench.py`` (its comparison
grid, float64) in the same run. ``grid``: ``engine.grid`` plans (closed forms in n, peak bounds
and candidates, the default of a reduced sweep); ``quadform``: ``_quadform_prototype`` (beside this script) (one
series spring at a time, the drive engine's quadratic forms). The argmins of the two are compared
group by group. Results go to benchmarks/results/<name>.json.

    PYTHONPATH=$PWD python3 benchmarks/quadform_bench.py --k-s 10 --name quadform_2e7_shared    # 2e7 designs
    PYTHONPATH=$PWD python3 benchmarks/quadform_bench.py --k-s 100 --name quadform_2e8_shared   # 2e8 designs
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


def grid_doc(n_ks: int) -> dict:
    """2 motors × 100 n × n_ks k_s (n_ks − 1 springs and rigid) × 100 k_p × 100 θ_eq, reduced over k_p, θ_eq."""
    return {"topology": "sea_ups", "reduce": ["k_p", "theta_eq_deg"], "gait": {"samples": 400},
            "axes": {"n": {"logspace": [50, 800, 100]}, "k_s": {"logspace": [100, 2000, n_ks - 1], "rigid": True},
                     "k_p": {"linspace": [0, 1500, 100]}, "theta_eq_deg": {"linspace": [-10, 10, 100]}},
            "run": {"chunk_cells": 2000000}}


def child(method: str, n_ks: int, out: Path, dtype: str = "float32"):
    import ankle_jax as aj
    from ankle_jax import space
    from ankle_jax.engine import grid
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    import _quadform_prototype as _quadform

    spec = space.GridSpec.from_dict(grid_doc(n_ks))
    gait, catalog = aj.load_gait(samples=400), aj.load_catalog()
    keys = ("argmin_k_p", "argmin_theta_eq_deg", "feasible")
    stats: dict = {}
    if method == "grid":
        plan = grid.make_plan(spec, gait, catalog)
        grid.compute_chunk(plan, 0)  # compiles
        t0 = time.perf_counter()
        outs = [grid.compute_chunk(plan, c) for c in range(plan.n_chunks)]
        secs = time.perf_counter() - t0
        res = {k: np.concatenate([o[k] for o in outs], axis=-1) for k in keys}
    else:
        warm = space.GridSpec.from_dict({**grid_doc(2), "axes": {**grid_doc(2)["axes"], "k_s": [300.0]}})
        import jax.numpy as jnp

        dt = getattr(jnp, dtype)
        _quadform.reduced_argmin(warm, gait, catalog, dtype=dt)  # compiles (the deeper check too, where one is needed)
        t0 = time.perf_counter()
        res = _quadform.reduced_argmin(spec, gait, catalog, stats=stats, dtype=dt)
        secs = time.perf_counter() - t0
    np.savez(out.with_suffix(".npz"), **{k: np.asarray(v) for k, v in res.items()})
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    out.write_text(json.dumps(dict(method=method, seconds=secs, cells=spec.cells, rate=spec.cells / secs,
                                   peak_rss_MB=rss, feasible_groups=int(np.sum(res["feasible"])), **stats,
                                   load_avg_after=os.getloadavg())))


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--child", help=argparse.SUPPRESS)
    ap.add_argument("--out", help=argparse.SUPPRESS)
    ap.add_argument("--k-s", type=int, default=10, help="k_s values (the last rigid): 10 -> 2e7 designs, 100 -> 2e8.")
    ap.add_argument("--methods", default="numpy,grid,quadform")
    ap.add_argument("--quadform-dtype", default="float32", choices=("float32", "float64"))
    ap.add_argument("--name", default=None)
    ap.add_argument("--results-dir", default=str(HERE / "results"))
    args = ap.parse_args()
    if args.child:
        return child(args.child, args.k_s, Path(args.out), args.quadform_dtype)
    env = {**os.environ, "PYTHONPATH": str(HERE.parent)}
    results, uptime = {}, {}
    with tempfile.TemporaryDirectory() as tmp:
        for m in args.methods.split(","):
            out = Path(tmp) / f"{m}.json"
            uptime[m] = subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip()
            if m == "numpy":  # sweep_bench's own baseline (its 520,000-cell grid, float64)
                cmd = [sys.executable, str(HERE / "sweep_bench.py"), "--child", "numpy", "--out", str(out)]
            else:
                cmd = [sys.executable, __file__, "--child", m, "--k-s", str(args.k_s), "--out", str(out),
                       "--quadform-dtype", args.quadform_dtype]
            if subprocess.run(cmd, env=env).returncode == 0:
                results[m] = json.loads(out.read_text())
                print(f"{m:9s} {results[m]['rate']:11.4g} designs/s  {results[m]['seconds']:8.1f} s  "
                      f"peak RSS {results[m]['peak_rss_MB']:.0f} MB  ({uptime[m]})", flush=True)
        agree = None
        if "grid" in results and "quadform" in results:
            a, b = np.load(Path(tmp) / "grid.npz"), np.load(Path(tmp) / "quadform.npz")
            agree = {k: int(np.sum(a[k].astype(np.int64) != b[k].astype(np.int64))) for k in a.files}
            agree["groups"] = int(a["feasible"].size)
            at = np.argwhere((a["argmin_k_p"] != b["argmin_k_p"]) | (a["argmin_theta_eq_deg"] != b["argmin_theta_eq_deg"])
                             | (a["feasible"].astype(bool) != b["feasible"].astype(bool)))
            agree["cells"] = [dict(motor=int(m), n=int(g), k_s=int(k), feasible=bool(a["feasible"][m, g, k]),
                                   grid=[int(a["argmin_k_p"][m, g, k]), int(a["argmin_theta_eq_deg"][m, g, k])],
                                   quadform=[int(b["argmin_k_p"][m, g, k]), int(b["argmin_theta_eq_deg"][m, g, k])])
                              for m, g, k in at]  # (motor, n, k_s) indices and the two (k_p, θ_eq) picks
            print("groups that differ:", agree, flush=True)
    ratios = {f"{m}_over_numpy": results[m]["rate"] / results["numpy"]["rate"]
              for m in ("grid", "quadform") if m in results and "numpy" in results}
    if "grid" in results and "quadform" in results:
        ratios["quadform_over_grid"] = results["quadform"]["rate"] / results["grid"]["rate"]
    doc = dict(created=datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
               machine=dict(platform=platform.platform(), cpus=os.cpu_count(), uptime_before=uptime,
                            note="2-core CPU shared with other jobs"),
               grid=grid_doc(args.k_s), quadform_dtype=args.quadform_dtype, methods=results, ratios=ratios, differ=agree)
    path = Path(args.results_dir) / f"{args.name or datetime.datetime.now().strftime('%Y%m%dT%H%M%S')}.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(doc, indent=2) + "\n")
    print("ratios", json.dumps(ratios), "->", path)


if __name__ == "__main__":
    main()

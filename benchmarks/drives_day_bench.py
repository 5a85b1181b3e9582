"""The catalog × day question end to end: ``data/drives_day.toml`` (every MGDB pair with a motor
≤ 1 kg × 8 stage ratios × 441 spring configurations × the default day's 7 conditions, reduced over
the springs to each drive and stage ratio's (Wh/day, actuator mass) front) into a drive file, then
``best`` and ``pareto`` on it, and the best drive for natural walking alone compared on the day.

Each step runs as the CLI in a child process (``python3 -m ankle_jax``), timed; the peak memory
is the largest resident set of the children. The NumPy baseline (``sweep_bench.numpy_metrics``,
all metrics of one design in one condition, float64, batches of 2048) runs in the same process
first, for the same-run ratio of design-conditions per second.

    cd <repo> && PYTHONPATH=$PWD python3 benchmarks/drives_day_bench.py --name quiet_2core
    (--stride K: every K-th pair, for a quick check)
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(HERE))


def numpy_rate(samples: int = 400, cells: int = 8192) -> float:
    """Design-conditions per second of the NumPy baseline (one gait of ``samples``, RE40)."""
    import ankle_jax as aj
    from sweep_bench import numpy_metrics

    gait, mot = aj.load_gait("bovi2011/level_natural", samples=samples), aj.load_catalog()["RE40"]
    m = {k: float(v) for k, v in vars(mot).items()}
    rng = np.random.default_rng(0)
    n, comp = rng.uniform(50, 800, cells), 1.0 / rng.uniform(150, 3000, cells)
    kp, th = rng.uniform(0, 900, cells), np.deg2rad(rng.uniform(-8, 7, cells))
    angle, torque, dt = np.asarray(gait.angle), np.asarray(gait.torque), float(gait.dt)
    t0 = time.perf_counter()
    for s in range(0, cells, 2048):
        numpy_metrics(n[s:s + 2048], comp[s:s + 2048], kp[s:s + 2048], th[s:s + 2048], m, angle, torque, dt)
    return cells / (time.perf_counter() - t0)


def run(args, env) -> float:
    t0 = time.perf_counter()
    r = subprocess.run([sys.executable, "-m", "ankle_jax", *map(str, args)], env=env, capture_output=True, text=True)
    dt = time.perf_counter() - t0
    if r.returncode:
        sys.exit(f"{' '.join(map(str, args))} failed ({r.returncode}):\n{r.stdout}\n{r.stderr}")
    print(f"  {' '.join(map(str, args[:2]))}: {dt:.1f} s", flush=True)
    return dt


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--name", default="drives_day")
    ap.add_argument("--stride", type=int, default=1, help="every k-th pair (quick checks)")
    ap.add_argument("--keep", type=Path, help="move the day's drive file here afterwards")
    ap.add_argument("--budget-wh", type=float, default=30.0, help="the day's energy budget for 'lightest under'")
    a = ap.parse_args()
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    work = Path(tempfile.mkdtemp(prefix="drives_day_"))
    spec = (ROOT / "data" / "drives_day.toml").read_text()
    if a.stride > 1:  # a subset of the pairs: every k-th that the filter keeps
        import ankle_jax as aj
        from ankle_jax import space

        full = space.SweepSpec.from_dict({**__import__("tomllib").loads(spec)})
        pairs = full.drive.select(aj.load_mgdb("mgdb"))[:: a.stride]
        spec = spec.replace('motor_filter = "mass_kg <= 1"\n', "pairs = " + json.dumps([list(p) for p in pairs]) + "\n")
    (work / "day.toml").write_text(spec)
    (work / "natural.toml").write_text(spec.replace('gait_set = "day"', 'gait_set = "natural"'))
    print("NumPy baseline ...", flush=True)
    base = numpy_rate()
    print(f"  {base:.3g} design-conditions/s", flush=True)
    day, nat = work / "day.h5", work / "natural.h5"
    steps = {"sweep (day)": run(["drives", work / "day.toml", "-o", day, "--quiet", "--json", work / "d.json"], env),
             "best (day)": run(["best", day, "--max-energy", a.budget_wh * 3600, "--json", work / "b.json"], env),
             "pareto (day)": run(["pareto", day, "--json", work / "p.json"], env),
             "sweep (natural only)": run(["drives", work / "natural.toml", "-o", nat, "--quiet"], env),
             "best (natural only)": run(["best", nat, "--json", work / "bn.json"], env)}
    peak_gb = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 2**20
    import xarray as xr

    with xr.open_dataset(day, engine="h5netcdf") as ds:
        D, S, C = ds.sizes["drive"], ds.sizes["ratio"], ds.sizes["config"]
        K = ds.sizes["condition"]
        points = int((ds["front_config"].values >= 0).sum())
    answers = json.loads((work / "b.json").read_text())["drive_files"][0]["answers"]
    front = json.loads((work / "p.json").read_text())["designs"]
    nat_best = json.loads((work / "bn.json").read_text())["drive_files"][0]["answers"]["lowest_energy"]
    # the best drive for natural walking alone, over the day (float64, every condition)
    import ankle_jax as aj
    from ankle_jax.engine import drive_sweep
    from ankle_jax.store import dataset as store

    day_set = store.gait_set(day)
    on_day = drive_sweep.evaluate_row(aj.load_mgdb("mgdb"), nat_best["motor"], nat_best["gearbox"],
                                      nat_best["stage_ratio"], nat_best, day_set, store.options(store.meta(day)),
                                      stage_efficiency=0.95)
    designs = D * S * C
    sweep_s = steps["sweep (day)"]
    total = sum(v for k, v in steps.items() if "natural" not in k)

    def brief(r):
        return None if r is None else {k: r[k] for k in ("motor", "gearbox", "stage_ratio", "n", "k_s", "k_p",
                                                          "theta_eq_deg", "E_elec_weighted_J", "actuator_mass_kg",
                                                          "system_mass_kg", "feasible", "binding_condition")
                                       if k in r}

    result = {
        "machine": f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores",
        "load_average_before": os.getloadavg(),
        "drives": D, "stage_ratios": S, "spring_configurations": C, "conditions": K, "designs": designs,
        "front_points_stored": points, "file_MB": {"day": day.stat().st_size / 1e6,
                                                   "natural only": nat.stat().st_size / 1e6},
        "steps_s": steps, "end_to_end_s": total, "peak_rss_GB": peak_gb,
        "design_conditions_per_s": designs * K / sweep_s, "numpy_design_conditions_per_s": base,
        "ratio_to_numpy": designs * K / sweep_s / base,
        "answers": {k: brief(v) for k, v in answers.items()},
        "day_front_points": len(front),
        "best_for_natural_alone": brief(nat_best),
        "best_for_natural_alone_over_the_day": brief(on_day),
    }
    out = HERE / "results" / f"{a.name}.json"
    out.write_text(json.dumps(result, indent=2, default=float) + "\n")
    print(json.dumps({k: result[k] for k in ("designs", "end_to_end_s", "peak_rss_GB", "design_conditions_per_s",
                                             "ratio_to_numpy", "front_points_stored", "day_front_points", "file_MB")},
                     indent=1, default=float))
    print(f"-> {out}")
    if a.keep:
        shutil.move(day, a.keep)


if __name__ == "__main__":
    main()

"""Start-up of a rerun: what ``ankle-jax sweep``/``best``/``evaluate`` spend before their real work.

For each command (a 600-cell sweep, ``best`` of that cube, one ``evaluate``), run after a first,
untimed run (so JAX's compilation cache is warm, as on any rerun): the wall time of importing the
CLI alone (``python -c "import ankle_jax.cli"``), of the whole command, and for the sweep the
moment its estimate line appears (inputs checked, gait fitted, catalog read, plan built, cube
open: what comes before the first chunk). Runs alternate between the trees given (e.g. the main
checkout and this one, A/B in the same run), ``--reps`` times each; medians and the load average
are reported. ``--importtime`` also prints the largest imports (``python -X importtime``).

``--default-job`` times the README's main job instead, as a rerun: ``ankle-jax sweep`` (the three
default grids into a fresh ``out/``, the compilation cache warm from an untimed first round) then
``ankle-jax best out/sweep_sea.h5 out/sweep_pea.h5 out/sweep_sea_ups.h5``, each under
``/usr/bin/time``, trees alternating; records the three "computed ... in" lines, the commands'
wall and CPU seconds, the cubes' size, the load average, and whether ``best`` printed the same
bytes (stdout and --json) in every tree.

    PYTHONPATH=$PWD python3 benchmarks/startup_bench.py --tree . --reps 5
    python3 benchmarks/startup_bench.py --tree /path/to/other/checkout --tree . --reps 5 --name startup_ab
    python3 benchmarks/startup_bench.py --tree /path/to/other/checkout --tree . --reps 3 --default-job \
        --workdir /tmp/job --name default_job_ab
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import platform
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent

GRID = """topology = "pea"
[axes]
n = {logspace = [50, 800, 10]}
k_p = {linspace = [0, 1500, 10]}
theta_eq_deg = [-5, 0, 5]
"""


def _timed(cmd: list[str], env: dict, marker: str | None = None) -> tuple[float, float | None]:
    """(wall seconds, seconds until a stderr line containing ``marker`` appeared)."""
    t0 = time.perf_counter()
    p = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    seen = None
    for line in p.stderr:
        if marker and seen is None and marker in line:
            seen = time.perf_counter() - t0
    if p.wait() != 0:
        raise SystemExit(f"{' '.join(cmd)} failed")
    return time.perf_counter() - t0, seen


def importtime(tree: Path, env: dict, top: int = 15) -> list[tuple[str, float]]:
    r = subprocess.run([sys.executable, "-X", "importtime", "-c", "import ankle_jax.cli"], env=env,
                       capture_output=True, text=True)
    rows = []
    for line in r.stderr.splitlines():
        if line.startswith("import time:") and "|" in line and "cumulative" not in line:
            _, cum, name = line[len("import time:"):].split("|")
            rows.append((name.rstrip(), int(cum) / 1e6))
    return sorted(rows, key=lambda r: -r[1])[:top]


def phases(trees: list[Path], reps: int) -> dict:
    """Median seconds since start at which each step of a sweep rerun ended, per tree."""
    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        cfg = Path(tmp) / "grid.toml"
        cfg.write_text(GRID)
        for t in trees:
            env = {**os.environ, "PYTHONPATH": str(t), "ANKLE_JAX_CACHE_DIR": str(Path(tmp) / f"cache-{trees.index(t)}")}
            env.pop("ANKLE_JAX_NO_CACHE", None)
            runs = []
            for i in range(reps + 1):
                r = subprocess.run([sys.executable, str(HERE / "_startup_phases.py"), "sweep", str(cfg), "-o",
                                    str(Path(tmp) / "c.h5"), "--overwrite", "--quiet"], env=env,
                                   capture_output=True, text=True)
                if i:
                    runs.append(json.loads(r.stderr.strip().splitlines()[-1]))
            out[str(t)] = {k: statistics.median(r[k] for r in runs) for k in runs[0]}
            print(t, "sweep phases (median s since start):", json.dumps(out[str(t)]))
    return out


def _gnu_time(cmd: list[str], env: dict, cwd: Path) -> tuple[dict, str, str]:
    """Run ``cmd`` under /usr/bin/time: (wall, user, sys seconds), its stdout and stderr."""
    r = subprocess.run(["/usr/bin/time", "-f", "TIME %e %U %S", *cmd], env=env, cwd=cwd, capture_output=True,
                       text=True)
    if r.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} failed:\n{r.stderr[-2000:]}")
    wall, user, sys_ = map(float, r.stderr.strip().splitlines()[-1].split()[1:])
    return dict(wall_s=wall, user_s=user, sys_s=sys_), r.stdout, r.stderr


def default_job(trees: list[Path], reps: int, workdir: str | None) -> dict:
    """The README's main job, rerun (warm compilation cache, fresh out/), trees alternating."""
    cubes = ["out/sweep_sea.h5", "out/sweep_pea.h5", "out/sweep_sea_ups.h5"]
    runs: list[dict] = []
    outputs: dict[str, set] = {}
    with tempfile.TemporaryDirectory(dir=workdir) as tmp:
        tmp = Path(tmp)
        for i in range(reps + 1):  # round 0 fills each tree's compilation cache, untimed
            for t in (trees if i % 2 == 0 else trees[::-1]):
                k = trees.index(t)
                env = {**os.environ, "PYTHONPATH": str(t), "ANKLE_JAX_CACHE_DIR": str(tmp / f"cache-{k}")}
                env.pop("ANKLE_JAX_NO_CACHE", None)
                job = tmp / f"job-{k}"
                shutil.rmtree(job, ignore_errors=True)
                job.mkdir()
                load0 = os.getloadavg()[0]
                cli = [sys.executable, "-m", "ankle_jax"]
                sweep, said, _ = _gnu_time([*cli, "sweep", "--quiet"], env, job)
                best, out, _ = _gnu_time([*cli, "best", *cubes, "--json", "best.json"], env, job)
                computed = [float(x) for x in re.findall(r"computed \d+ cells in ([0-9.]+) s", said)]
                size = sum((job / c).stat().st_size for c in cubes)
                outputs.setdefault("stdout", set()).add(out)
                outputs.setdefault("json", set()).add((job / "best.json").read_text())
                if i == 0:
                    continue
                row = dict(tree=str(t), sweep=sweep, best=best, computed_s=computed, total_wall_s=sweep["wall_s"] +
                           best["wall_s"], cubes_MB=size / 1e6, load_avg_before=load0, load_avg_after=os.getloadavg()[0])
                runs.append(row)
                print(json.dumps(row), flush=True)
    med = {str(t): {k: statistics.median(f(r) for r in runs if r["tree"] == str(t))
                    for k, f in (("sweep_wall_s", lambda r: r["sweep"]["wall_s"]),
                                 ("sweep_cpu_s", lambda r: r["sweep"]["user_s"] + r["sweep"]["sys_s"]),
                                 ("computed_s", lambda r: sum(r["computed_s"])),
                                 ("best_wall_s", lambda r: r["best"]["wall_s"]),
                                 ("total_wall_s", lambda r: r["total_wall_s"]),
                                 ("cubes_MB", lambda r: r["cubes_MB"]),
                                 ("load_avg", lambda r: r["load_avg_after"]))} for t in trees}
    for t, m in med.items():
        print(t, " ".join(f"{k} {v:.2f}" for k, v in m.items()))
    same = {k: len(v) == 1 for k, v in outputs.items()}
    print("best printed the same bytes in every tree and run:", same)
    return dict(runs=runs, median=med, best_output_identical=same)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--tree", action="append", default=[], help="A checkout to run (repeatable; default: this one).")
    ap.add_argument("--reps", type=int, default=5)
    ap.add_argument("--importtime", action="store_true")
    ap.add_argument("--phases", action="store_true",
                    help="Also time the steps of the sweep inside its process (benchmarks/_startup_phases.py).")
    ap.add_argument("--default-job", action="store_true",
                    help="Time the README's main job (sweep + best of the default grids) instead.")
    ap.add_argument("--workdir", default=None, help="--default-job: where the cubes go (default: a temporary dir).")
    ap.add_argument("--name", default=None, help="Results file name (default: no file).")
    ap.add_argument("--results-dir", default=str(HERE / "results"))
    args = ap.parse_args()
    trees = [Path(t).resolve() for t in (args.tree or [str(HERE.parent)])]
    if args.default_job:
        doc = dict(created=datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
                   machine=dict(platform=platform.platform(), cpus=os.cpu_count(), load_avg=os.getloadavg(),
                                note="2-core CPU shared with other jobs unless stated"),
                   reps=args.reps, trees=[str(t) for t in trees], **default_job(trees, args.reps, args.workdir))
        if args.name:
            path = Path(args.results_dir) / f"{args.name}.json"
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(json.dumps(doc, indent=2) + "\n")
            print("->", path)
        return
    rows = {str(t): {} for t in trees}
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        cfg = tmp / "grid.toml"
        cfg.write_text(GRID)
        base = {k: v for k, v in os.environ.items() if k != "ANKLE_JAX_NO_CACHE"}
        for i in range(args.reps + 1):  # the first round warms the compilation caches, untimed
            for t in trees:
                env = {**base, "PYTHONPATH": str(t), "ANKLE_JAX_CACHE_DIR": str(tmp / f"cache-{trees.index(t)}")}
                cube = tmp / f"c{trees.index(t)}.h5"
                cli = [sys.executable, "-m", "ankle_jax"]
                runs = {
                    "import ankle_jax.cli": _timed([sys.executable, "-c", "import ankle_jax.cli"], env),
                    "sweep": _timed([*cli, "sweep", str(cfg), "-o", str(cube), "--overwrite", "--quiet"], env,
                                    marker=": estimate "),
                    "best": _timed([*cli, "best", str(cube)], env),
                    "evaluate": _timed([*cli, "evaluate", "--n", "150", "--ks", "500"], env),
                }
                if i == 0:
                    continue
                for k, (wall, seen) in runs.items():
                    rows[str(t)].setdefault(k, []).append(wall)
                    if seen is not None:
                        rows[str(t)].setdefault("sweep: estimate line (before the first chunk)", []).append(seen)
                rows[str(t)].setdefault("load average", []).append(os.getloadavg()[0])
    med = {t: {k: statistics.median(v) for k, v in r.items()} for t, r in rows.items()}
    for t, m in med.items():
        print(t)
        for k, v in m.items():
            print(f"  {k:48s} {v:6.2f}{'' if k == 'load average' else ' s'}")
    doc = dict(created=datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
               machine=dict(platform=platform.platform(), cpus=os.cpu_count(), load_avg=os.getloadavg()),
               reps=args.reps, runs=rows, median=med)
    if args.importtime:
        for t in trees:
            doc.setdefault("importtime", {})[str(t)] = top = importtime(t, {**os.environ, "PYTHONPATH": str(t)})
            print(t, "largest imports (cumulative s):", ", ".join(f"{n.strip()} {s:.2f}" for n, s in top[:10]))
    if args.phases:
        doc["phases"] = phases(trees, args.reps)
    if args.name:
        path = Path(args.results_dir) / f"{args.name}.json"
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(doc, indent=2) + "\n")
        print("->", path)


if __name__ == "__main__":
    main()

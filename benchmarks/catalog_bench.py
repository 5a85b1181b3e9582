"""The MGDB catalog's load and filter times (what `drives`, `catalog` and every drive sweep pay first).

In one process: the shipped catalog loaded ``--reps`` times (``mgdb.load``, its CSV files parsed and
checked; the first load is reported apart), then one filter over a motor row per compatible pair
(84,392 rows) evaluated two ways on the same rows: the compiled column-wise mask (``Filter.mask``,
what ``motor_filter`` uses) and the row-by-row baseline (the same compiled filter called on each
row dict, as a plain-Python interpreter of the expression would). Both must keep the same rows.
Prints rows/s of each, their ratio, the load seconds and the peak RSS; writes
``benchmarks/results/<name>.json`` with the machine and its load average.

    PYTHONPATH=$PWD python3 benchmarks/catalog_bench.py --name catalog_shared
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import platform
import resource
import statistics
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
FILTER = 'type == "BLDC" and mass_kg <= 0.6 and 0.01 < k_t_Nm_per_A <= 0.5 or not (voltage_V > 48)'


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reps", type=int, default=5)
    ap.add_argument("--name", default=None, help="results file name (default: print only)")
    ap.add_argument("--results-dir", default=str(HERE / "results"))
    args = ap.parse_args()

    from ankle_jax.physics import mgdb

    load_avg = os.getloadavg()
    t0 = time.perf_counter()
    cat = mgdb.load()
    first = time.perf_counter() - t0
    loads = []
    for _ in range(args.reps):
        t0 = time.perf_counter()
        mgdb.load()
        loads.append(time.perf_counter() - t0)
    rows = {r["key"]: r for r in cat.rows("motors")}
    big = [rows[m] for m, _ in cat.pairs]
    pred = mgdb.compile_filter(FILTER, tuple(mgdb.MOTOR_FIELDS))
    masks, loops = [], []
    for _ in range(args.reps):
        t0 = time.perf_counter()
        keep = pred.mask({f: [r[f] for r in big] for f in pred.fields}, len(big))
        masks.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        each = [pred(r) for r in big]
        loops.append(time.perf_counter() - t0)
    if list(map(bool, keep)) != each:
        raise SystemExit("the column-wise mask and the row-by-row filter keep different rows")
    mask_s, loop_s = statistics.median(masks), statistics.median(loops)
    out = {
        "created": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        "machine": {"platform": platform.platform(), "cpus": os.cpu_count(), "load_average_before": load_avg},
        "catalog": {"motors": len(rows), "pairs": len(cat.pairs), "first_load_s": first,
                    "load_s_median": statistics.median(loads), "load_s_max": max(loads)},
        "filter": {"expression": FILTER, "rows": len(big), "kept": int(sum(each)),
                   "mask_s_median": mask_s, "row_by_row_s_median": loop_s,
                   "mask_rows_per_s": len(big) / mask_s, "row_by_row_rows_per_s": len(big) / loop_s,
                   "mask_over_row_by_row": loop_s / mask_s},
        "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
    }
    print(f"catalog: {len(rows)} motors, {len(cat.pairs)} pairs; first load {first:.2f} s, "
          f"then median {out['catalog']['load_s_median']:.2f} s (max {max(loads):.2f} s)")
    print(f"filter over {len(big)} rows: column-wise {len(big) / mask_s:.3g} rows/s ({mask_s * 1e3:.1f} ms), "
          f"row by row {len(big) / loop_s:.3g} rows/s ({loop_s * 1e3:.1f} ms): {loop_s / mask_s:.1f}x; "
          f"peak RSS {out['peak_rss_mb']:.0f} MB; load average {load_avg[0]:.2f}")
    if args.name:
        path = Path(args.results_dir) / f"{args.name}.json"
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(out, indent=2) + "\n")
        print(f"wrote {path}")


if __name__ == "__main__":
    main()

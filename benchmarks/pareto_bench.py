"""Benchmark: exact Pareto front of a 1e8-cell cube, streamed in blocks (goal: < 60 s on 2 cores).

The cells are synthetic but cube-like: a smooth, correlated function of four grid axes
(n, k_s, k_p, θ_eq), as a sweep stores them, with ~30 % infeasible cells and quantized values
(so ties and duplicates occur). Blocks are generated on the fly, so memory stays bounded; the
time of generating them is reported separately from the front's time.

    PYTHONPATH=. python3 benchmarks/pareto_bench.py [--cells 1e8] [--objectives 2] [--block 2097152]

With ``--cube PATH`` it instead times ``workflows.pareto_front`` (``aj.pareto``'s plain-cube path) on a real cube file (the cube read in
blocks, the front and its designs' table; not stored in the cube).
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

from ankle_jax import workflows
from ankle_jax.engine import pareto


def synthetic_blocks(cells: int, k: int, block: int, seed: int = 0):
    """(flat_index, values, feasible) of a synthetic 4-axis cube, one block at a time."""
    side = int(round(cells ** 0.25))
    shape = (side, side, side, max(1, cells // side ** 3))
    total = int(np.prod(shape))
    rng = np.random.default_rng(seed)
    w = rng.uniform(0.5, 2.0, (k, 4))
    for s in range(0, total, block):
        idx = np.arange(s, min(s + block, total), dtype=np.int64)
        u = np.stack(np.unravel_index(idx, shape), axis=1) / np.asarray(shape, dtype=np.float64)
        # objectives trade off along the axes: each likes a different corner
        centers = np.linspace(0.2, 0.8, k)
        vals = np.stack([np.round(np.sum(w[j] * (u - centers[j]) ** 2, axis=1), 5) for j in range(k)], axis=1)
        feasible = np.sin(7.0 * u[:, 0] + 3.0 * u[:, 1]) + 0.6 > 0.0
        yield idx[feasible], vals[feasible]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--cells", type=float, default=1e8)
    ap.add_argument("--objectives", type=int, default=2)
    ap.add_argument("--block", type=int, default=1 << 21)
    ap.add_argument("--cube", default=None)
    a = ap.parse_args()
    print(f"cpus visible: {os.cpu_count()} (shared with other jobs; times are noisy)")
    if a.cube:
        names = ("E_elec_J", "P_elec_peak_W", "reflected_inertia_kgm2", "rms_torque_ratio")[:a.objectives]
        t0 = time.perf_counter()
        f = workflows.pareto_front(a.cube, [f"{n}:min" for n in names], store=False, block_cells=a.block)
        print(f"cube {a.cube}: {f.cells:.3g} cells, {len(f)} front points, {time.perf_counter() - t0:.1f} s")
        return
    cells, k = int(a.cells), a.objectives
    t_gen = t_front = 0.0
    stream = synthetic_blocks(cells, k, a.block)
    t_all = time.perf_counter()

    def timed():
        nonlocal t_gen
        while True:
            t0 = time.perf_counter()
            try:
                b = next(stream)
            except StopIteration:
                return
            t_gen += time.perf_counter() - t0
            yield b

    t0 = time.perf_counter()
    f = pareto.front_of_blocks(timed(), ("min",) * k)
    t_front = time.perf_counter() - t0 - t_gen
    print(f"{cells:.3g} cells, {k} objectives, block {a.block}: front {len(f.index)} points; "
          f"front {t_front:.1f} s + generating cells {t_gen:.1f} s = {time.perf_counter() - t_all:.1f} s")


if __name__ == "__main__":
    main()

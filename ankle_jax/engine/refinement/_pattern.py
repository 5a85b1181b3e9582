"""Exact compass (pattern) search: the derivative-free polish of designs whose feasibility must hold exactly.

Where the objective is checked with the exact model (the sweep's own efficiency switch, every condition of a
gait set, a catalog drive's limits), a gradient of a smoothed problem is not needed: each step
evaluates the 2·d neighbours x ± step·scale along the free coordinates (clipped to the box) in
one batch, moves to the best one if it improves, else halves the step. Infeasible points score
inf, so every accepted point is exactly feasible and the result is never worse than the start.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import NamedTuple

import numpy as np


class PatternResult(NamedTuple):
    x: np.ndarray  # the best point found
    value: float  # its score (inf: the start was infeasible and nothing better was found)
    evaluations: int


def pattern_search(score: Callable[[np.ndarray], np.ndarray], x0: np.ndarray, free: Sequence[int], *,
                   scale: np.ndarray | float = 1.0, lo: np.ndarray | float = -np.inf, hi: np.ndarray | float = np.inf,
                   step: float = 1.0, min_step: float = 1e-3, iterations: int = 60) -> PatternResult:
    """Minimize ``score`` (rows of a (k, d) array -> (k,) values, inf = infeasible) from ``x0``.

    Moves along the ``free`` coordinates by ``step·scale`` (per coordinate), halving ``step``
    when no neighbour improves, until ``step < min_step`` or ``iterations`` steps.
    """
    x = np.asarray(x0, np.float64).copy()
    scale = np.broadcast_to(np.asarray(scale, np.float64), x.shape)
    fx, evals = float(np.asarray(score(x[None, :]))[0]), 1
    free = list(free)
    for _ in range(iterations):
        if step < min_step or not math.isfinite(fx) or not free:
            break
        trial = np.repeat(x[None, :], 2 * len(free), axis=0)
        for k, i in enumerate(free):
            trial[2 * k, i] += step * scale[i]
            trial[2 * k + 1, i] -= step * scale[i]
        trial = np.clip(trial, lo, hi)
        fs = np.asarray(score(trial), np.float64)
        evals += len(trial)
        k = int(np.argmin(fs))
        if fs[k] < fx:
            x, fx = trial[k], float(fs[k])
        else:
            step *= 0.5
    return PatternResult(x, fx, evals)

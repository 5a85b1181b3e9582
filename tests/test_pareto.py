"""Pareto core against an O(N²) brute force: 2–4 objectives, min/max senses, ties and duplicates."""

import numpy as np
import pytest

from ankle_jax import pareto
from ankle_jax.errors import InputError


def brute_force(values, senses):
    """Plain definition: i is on the front iff no j is ≤ in every objective and < in one."""
    g = np.array(values, dtype=np.float64)
    for j, s in enumerate(senses):
        if s == "max":
            g[:, j] = -g[:, j]
    keep = np.zeros(len(g), dtype=bool)
    for i in range(len(g)):
        if np.isnan(g[i]).any():
            continue
        others = g[~np.isnan(g).any(axis=1)]
        keep[i] = not np.any(np.all(others <= g[i], axis=1) & np.any(others < g[i], axis=1))
    return keep


def first_per_vector(values, mask):
    """Of each group of identical front rows keep the lowest index."""
    seen, out = set(), np.zeros_like(mask)
    for i in np.flatnonzero(mask):
        key = tuple(values[i])
        if key not in seen:
            seen.add(key)
            out[i] = True
    return out


def dataset(rng, n, k, kind):
    if kind == "ties":  # few distinct levels: many ties and exact duplicates
        return rng.integers(0, 5, (n, k)).astype(np.float64)
    if kind == "tradeoff":  # a large front: points near a simplex, with duplicated rows
        x = rng.dirichlet(np.ones(k), n) + 0.05 * rng.random((n, k))
        x[rng.integers(0, n, n // 10)] = x[rng.integers(0, n, n // 10)]
        return np.round(x, 2)
    x = rng.random((n, k))
    x[rng.random((n, k)) < 0.02] = np.inf  # infinities compare as usual
    x[rng.integers(0, n, 5), rng.integers(0, k, 5)] = np.nan  # NaN rows are never on the front
    return x


@pytest.mark.parametrize("k", [2, 3, 4])
@pytest.mark.parametrize("kind", ["ties", "tradeoff", "random"])
def test_front_equals_brute_force(k, kind):
    rng = np.random.default_rng(100 * k + len(kind))
    n = 700
    values = dataset(rng, n, k, kind)
    senses = tuple(rng.choice(["min", "max"], k))
    ref = brute_force(values, senses)
    assert 0 < ref.sum() < n
    assert np.array_equal(pareto.nondominated(values, senses, duplicates="all"), ref)
    assert np.array_equal(pareto.nondominated(values, senses), first_per_vector(values, ref))
    # streamed in uneven blocks, merged: the same set, values in user units
    for dup, want in (("all", ref), ("first", first_per_vector(values, ref))):
        f = pareto.front(values, senses, duplicates=dup, block=97)
        assert np.array_equal(f.index, np.flatnonzero(want))
        assert np.array_equal(f.values, values[f.index])


def test_grid_prefilter_path_is_exact():
    """Blocks above the prefilter's threshold take the grid path; still exact."""
    rng = np.random.default_rng(7)
    for k in (2, 3, 4):
        values = np.round(rng.random((20000, k)) ** 0.5, 3)
        got = pareto.front(values, duplicates="all", block=9000)
        idx = np.flatnonzero(pareto.nondominated(values[:20000], duplicates="all"))
        assert np.array_equal(got.index, idx)
        # brute force on the (small) candidate set: nothing outside the front dominates a front point
        sub = values[idx]
        assert not pareto.dominated_by(sub, values).any()
        rest = np.setdiff1d(np.arange(len(values)), idx)
        assert pareto.dominated_by(values[rest], sub).all()


def test_duplicates_rule_and_index_tiebreak():
    values = np.array([[1.0, 2.0], [1.0, 2.0], [2.0, 1.0], [2.0, 2.0], [1.0, 2.0]])
    assert pareto.nondominated(values, duplicates="all").tolist() == [True, True, True, False, True]
    assert pareto.nondominated(values).tolist() == [True, False, True, False, False]
    # 'first' = lowest flat index, also across blocks
    f = pareto.front(values, index=np.array([40, 30, 20, 10, 5]), block=2)
    assert f.index.tolist() == [5, 20]


def test_dominated_kernel_matches_numpy():
    rng = np.random.default_rng(3)
    a, b = rng.integers(0, 4, (1500, 3)).astype(float), rng.integers(0, 4, (300, 3)).astype(float)
    ref = np.array([np.any(np.all(b <= x, axis=1) & np.any(b < x, axis=1)) for x in a])
    assert np.array_equal(pareto.dominated_by(a, b), ref)


def test_parse_objectives():
    assert pareto.parse_objectives("E_elec_J,k_s:max") == (("E_elec_J", "k_s"), ("min", "max"))
    assert pareto.parse_objectives("mean_motor_efficiency,n")[1] == ("max", "min")
    for bad, word in (("E_elec_J,bogus", "unknown objective 'bogus'"), ("E_elec_J", "2 to 4"),
                      ("E_elec_J,n:up", "sense"), ("n,n", "twice")):
        with pytest.raises(InputError, match=word):
            pareto.parse_objectives(bad)

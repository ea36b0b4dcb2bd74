"""Dead ends: future cost against brute-force value iteration; SCC restriction; bridging."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import sparse
from scipy.sparse.csgraph import connected_components

import assetjump as aj
from assetjump.analysis import deadends
from assetjump.analysis.deadends import DeadEndOptions
from assetjump.testing import multi_clip, non_cyclic


def _value_iteration(c, p, alpha, iters=20000):
    """Simultaneous (Jacobi) updates from zero: slow, simple, obviously right."""
    cp = np.power(c, p)
    m = np.zeros(c.shape[0])
    for _ in range(iters):
        new = np.min(cp + alpha * m[None, :], axis=1)
        if np.allclose(new, m, rtol=0, atol=1e-13):
            break
        m = new
    return m


@settings(max_examples=40, deadline=None)
@given(st.integers(2, 9), st.integers(0, 10**6), st.sampled_from([0.5, 1.0, 2.0]),
       st.sampled_from([0.0, 0.5, 0.9, 0.99]))
def test_future_cost_matches_value_iteration(n, seed, p, alpha):
    rng = np.random.default_rng(seed)
    c = rng.exponential(2.0, (n, n))
    c[rng.random((n, n)) < 0.4] = np.inf
    c[np.arange(n), (np.arange(n) + 1) % n] = rng.exponential(0.1, n)  # every row has one
    np.fill_diagonal(c, np.inf)
    m, sweeps, ok = deadends.future_cost(c, p, alpha, tol=1e-13)
    assert ok and sweeps >= 1
    np.testing.assert_allclose(m, _value_iteration(c, p, alpha), rtol=1e-7, atol=1e-9)
    # fixed point: m = min_k (C^p + alpha m)
    np.testing.assert_allclose(m, np.min(np.power(c, p) + alpha * m[None], axis=1), rtol=1e-9)


def test_future_cost_converges_fast_on_a_short_end_cycle():
    # a chain whose end ping-pongs: Jacobi needs ~alpha^-k iterations, the sweeps few
    n = 200
    c = np.full((n, n), np.inf)
    c[np.arange(n - 1), np.arange(1, n)] = 0.0
    c[n - 1, n - 2] = 1.0
    c[np.arange(n - 1), 0] = 50.0
    m, sweeps, ok = deadends.future_cost(c, 1.0, 0.999)
    assert ok and sweeps < 100
    # independent reference: the fixed point is the largest m with m_i <= C_ik + alpha m_k
    from scipy.optimize import linprog

    rows, cols = np.nonzero(np.isfinite(c))
    a = np.zeros((rows.size, n))
    a[np.arange(rows.size), rows] += 1.0
    a[np.arange(rows.size), cols] -= 0.999
    lp = linprog(-np.ones(n), A_ub=a, b_ub=c[rows, cols], bounds=(0, None), method="highs")
    assert lp.success
    np.testing.assert_allclose(m, lp.x, rtol=1e-7)
    # the ping-pong at the end (1 per two frames, 1/(1-alpha^2) ~ 500) loses to the long
    # loop through frame 0
    assert m[n - 1] < 1.0 / (1 - 0.999**2)


def test_scores_reduce_to_paper_with_alpha_zero():
    rng = np.random.default_rng(0)
    c = rng.exponential(1.0, (6, 6))
    np.fill_diagonal(c, np.inf)
    p_hat = np.where(np.isfinite(c), np.exp(-c), 0.0)
    s, _ = deadends.anticipate(p_hat, c, DeadEndOptions(alpha=0.0))
    np.testing.assert_allclose(s, p_hat)
    s2, _ = deadends.anticipate(p_hat, c, DeadEndOptions(alpha=0.9, p=2.0))
    m, _, _ = deadends.future_cost(c, 2.0, 0.9)
    ref = np.where(np.isfinite(c), np.exp(-(np.where(np.isfinite(c), c, 0) ** 2) - 0.9 * m), 0)
    # Schödl's exp(-F) up to a per-row factor
    ratio = s2 / np.where(ref > 0, ref, 1)
    for i in range(6):
        r = ratio[i][ref[i] > 0]
        np.testing.assert_allclose(r, r[0], rtol=1e-9)


def _graph(edges, n):
    r, c = zip(*edges)
    return sparse.csr_matrix((np.ones(len(r)), (r, c)), shape=(n, n))


def test_restrict_drops_and_redirects():
    # 0 -> 1 -> 2 -> 0 is the big component; 3 -> 4 -> 3 a separate sink; 5 -> 0 drains
    g = _graph([(0, 1), (1, 2), (2, 0), (2, 3), (3, 4), (4, 3), (5, 0)], 6)
    g = sparse.diags(1 / np.asarray(g.sum(1)).ravel()) @ g
    costs = np.ones((6, 6))
    np.fill_diagonal(costs, np.inf)
    costs[3, 1] = 0.5
    costs[4, 2] = 0.25
    out, info = deadends.restrict(g.tocsr(), np.ones((6, 6)), costs,
                                  DeadEndOptions(dead_ends="scc"))
    d = out.toarray()
    np.testing.assert_allclose(d.sum(1), 1.0)
    assert info["dropped_frames"] == [3, 4, 5]
    assert info["removed_transitions"] == 1  # 2 -> 3
    assert info["redirected_frames"] == [3, 4]
    assert d[3, 1] == 1.0 and d[4, 2] == 1.0 and d[5, 0] == 1.0
    assert d[2, 3] == 0


def test_bridge_connects_everything_cheaply():
    g = _graph([(0, 1), (1, 0), (2, 3), (3, 2)], 4)
    costs = np.full((4, 4), 9.0)
    np.fill_diagonal(costs, np.inf)
    costs[1, 2] = 1.0
    costs[3, 0] = 2.0
    out, bridges = deadends.bridge(g, np.ones((4, 4)), costs)
    n, _ = connected_components(out, directed=True, connection="strong")
    assert n == 1
    assert sorted(map(tuple, (b[:2] for b in bridges))) == [(1, 2), (3, 0)]
    np.testing.assert_allclose(out.toarray().sum(1), 1.0)


def test_modes_on_real_analyses():
    anim = multi_clip(200, frames=(30, 25, 20))
    fc = aj.analyze(anim)
    assert fc.diagnostics["dead_ends"]["method"] == "future-cost"
    assert fc.diagnostics["dead_ends"]["future_cost"]["converged"]
    assert fc.diagnostics["dead_ends"]["dropped_frames"] == []
    none = aj.analyze(non_cyclic(), dead_ends="none")
    assert none.diagnostics["dead_ends"]["n_components"] >= 1
    with pytest.raises(aj.AnalysisError, match="dead_ends"):
        aj.analyze(anim, dead_ends="magic")
    with pytest.raises(aj.AnalysisError, match="alpha"):
        aj.analyze(anim, alpha=1.0)

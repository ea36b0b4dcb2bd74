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


def test_bridge_prefers_sources_the_walk_stands_on():
    g = _graph([(0, 1), (1, 0), (2, 3), (3, 2)], 4)
    costs = np.full((4, 4), 9.0)
    np.fill_diagonal(costs, np.inf)
    costs[0, 2] = 1.0  # cheapest, but frame 0 is not a source
    costs[1, 2] = 2.0
    costs[3, 0] = 2.0
    _, bridges = deadends.bridge(g, np.ones((4, 4)), costs)
    assert (0, 2) in {tuple(b[:2]) for b in bridges}
    ok = np.array([False, True, True, True])
    _, bridges = deadends.bridge(g, np.ones((4, 4)), costs, ok)
    assert {tuple(b[:2]) for b in bridges} == {(1, 2), (3, 0)}


@settings(max_examples=60, deadline=None)
@given(st.integers(2, 12), st.integers(0, 10**6), st.floats(0.0, 3.0))
def test_natural_floor_keeps_rows_stochastic_and_jump_ratios(n, seed, seconds):
    rng = np.random.default_rng(seed)
    dense = rng.random((n, n)) * (rng.random((n, n)) < 0.6)
    np.fill_diagonal(dense, 0)
    succ = np.arange(1, n + 1)
    succ[-1] = -1
    succ[rng.random(n) < 0.2] = -1
    for i in range(n):
        if succ[i] >= 0 and rng.random() < 0.8:
            dense[i, succ[i]] = rng.random() + 1e-3
        if not dense[i].any():
            dense[i, (i + 1) % n] = 1.0
    dense /= dense.sum(1, keepdims=True)
    jm = sparse.csr_matrix(dense)
    out = deadends.natural_floor(jm, succ, DeadEndOptions(min_run_seconds=seconds), 10.0)
    o = out.toarray()
    np.testing.assert_allclose(o.sum(1), 1.0, rtol=0, atol=1e-12)
    assert ((o > 0) == (dense > 0)).all()  # same sparsity
    r = seconds * 10.0
    floor = r / (r + 1) if r > 0 else 0.0
    for i in range(n):
        has = succ[i] >= 0 and dense[i, succ[i]] > 0
        if not has:
            np.testing.assert_array_equal(o[i], dense[i])
            continue
        assert o[i, succ[i]] >= min(floor, 1.0) - 1e-12
        assert o[i, succ[i]] >= dense[i, succ[i]] - 1e-12
        others = [j for j in range(n) if j != succ[i] and dense[i, j] > 0]
        if len(others) > 1:  # jumps keep their ratios to each other
            np.testing.assert_allclose(o[i, others] / o[i, others].sum(),
                                       dense[i, others] / dense[i, others].sum(), rtol=1e-9)


def test_still_cycles_are_removed_moving_ones_kept():
    # one 40-frame clip: moves over frames 0-10 and 30-39, holds still over 10-30
    t = np.concatenate([np.linspace(0, 1, 11), np.ones(19), np.linspace(1, 2, 10)])
    w = np.stack([t, 0 * t], axis=1)
    from assetjump.analysis._segments import Segments

    seg = Segments.from_clips(40, ())
    arc = deadends.motion_arc(w, seg)
    np.testing.assert_allclose(arc[[0, 10, 29, 39]], [0, 1, 1, 2])
    opts = DeadEndOptions(min_jump_gap=0, min_cycle_seconds=0.25)  # 10 frames at 40 fps
    i = np.array([28, 28, 29, 38])
    j = np.array([12, 2, 15, 5])
    near = deadends.near_transitions(i, j, seg, opts, 40.0, arc)
    # still cycle 12..28 replays nothing; 2..28 replays 0.8 of 2.0 / 39 * 10 * 0.5 = 0.26
    assert near.tolist() == [True, False, True, False]
    assert not deadends.near_transitions(i, j, seg, opts, 40.0).any()  # frames alone: fine
    off = DeadEndOptions(min_jump_gap=0, min_cycle_seconds=0.25, min_cycle_motion=0.0)
    assert not deadends.near_transitions(i, j, seg, off, 40.0, arc).any()

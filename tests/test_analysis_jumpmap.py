"""Jump map: distances, probabilities (eq. 2-8), pruning, multi-clip boundaries."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.sparse.csgraph import connected_components

import assetjump as aj
from assetjump.analysis import jumpmap
from assetjump.analysis._segments import Segments
from assetjump.analysis.jumpmap import JumpMapOptions
from assetjump.animation import Animation, Clip
from assetjump.testing import multi_clip, non_cyclic, wave


def _naive_l1(w):
    n = len(w)
    return np.array([[np.abs(w[i] - w[j]).sum() for j in range(n)] for i in range(n)])


def test_distances_l1_l2():
    w = np.random.default_rng(0).standard_normal((7, 3))
    np.testing.assert_allclose(jumpmap.distances(w, "l1"), _naive_l1(w))
    ref = np.array([[np.linalg.norm(a - b) for b in w] for a in w])
    np.testing.assert_allclose(jumpmap.distances(w, "l2"), ref, atol=1e-12)


def test_probabilities_follow_eq_3_with_successor_and_clip_end_rows():
    rng = np.random.default_rng(1)
    w = rng.standard_normal((8, 3))
    wv = rng.standard_normal((8, 2))
    seg = Segments.from_clips(8, (Clip("a", 0, 5), Clip("b", 5, 8)))
    opts = JumpMapOptions(sigma=0.7, sigma_mode="absolute", sigma_star=1.3,
                          sigma_star_mode="absolute")
    dj = jumpmap.dense(w, wv, seg, opts)
    d, dv = _naive_l1(w), _naive_l1(wv)
    for i in range(8):
        last = i in (4, 7)
        p = np.zeros(8)
        ps = np.zeros(8)
        for j in range(8):
            if j == i:
                continue
            if not last:
                p[j], ps[j] = np.exp(-d[i + 1, j] / 0.7), np.exp(-dv[i + 1, j] / 1.3)
            else:  # the fallback compares with j's predecessor (j itself at a clip start)
                jj = j if j in (0, 5) else j - 1
                p[j], ps[j] = np.exp(-d[i, jj] / 0.7), np.exp(-dv[i, jj] / 1.3)
        p /= p.sum()
        ps /= ps.sum()
        np.testing.assert_allclose(dj.P[i], p, atol=1e-12)
        np.testing.assert_allclose(dj.P_star[i], ps, atol=1e-12)
        np.testing.assert_allclose(dj.P_hat[i], p * ps, atol=1e-12)
        if not last:
            np.testing.assert_allclose(
                dj.cost[i][p > 0], (d[i + 1] / 0.7 + dv[i + 1] / 1.3)[p > 0], atol=1e-12)
            assert dj.cost[i, i + 1] == 0.0
        assert np.isinf(dj.cost[i, i])


def test_q_semantics_follow_the_equation():
    rng = np.random.default_rng(2)
    w, wv = rng.standard_normal((6, 2)), rng.standard_normal((6, 2))
    seg = Segments.from_clips(6, ())
    both = jumpmap.dense(w, wv, seg, JumpMapOptions())
    # q = 1 drops the position term: P^ = q* + (1 - q*) P*
    vel_only = jumpmap.dense(w, wv, seg, JumpMapOptions(q=1.0))
    mask = np.isfinite(both.cost)
    np.testing.assert_allclose(vel_only.P_hat[mask], both.P_star[mask])
    pos_only = jumpmap.dense(w, wv, seg, JumpMapOptions(q_star=1.0))
    np.testing.assert_allclose(pos_only.P_hat[mask], both.P[mask])
    mixed = jumpmap.dense(w, wv, seg, JumpMapOptions(q=0.3, q_star=0.6))
    ref = (0.3 + 0.7 * both.P) * (0.6 + 0.4 * both.P_star)
    np.testing.assert_allclose(mixed.P_hat[mask], ref[mask])
    assert np.all(mixed.P_hat[mask] >= 0.18 - 1e-12)  # the floor q q*
    # its cost is -log of eq. 8 before the row normalisation
    d, dv = _naive_l1(w), _naive_l1(wv)
    for i in range(5):
        for j in range(6):
            if j == i:
                continue
            ref_c = -np.log((0.3 + 0.7 * np.exp(-d[i + 1, j] / both.sigma))
                            * (0.6 + 0.4 * np.exp(-dv[i + 1, j] / both.sigma_star)))
            assert mixed.cost[i, j] == pytest.approx(ref_c, rel=1e-12, abs=1e-14)


def test_relative_sigma_uses_mean_nonzero_distance():
    w = np.random.default_rng(3).standard_normal((9, 2))
    dj = jumpmap.dense(w, np.zeros((9, 0)), Segments.from_clips(9, ()), JumpMapOptions(sigma=0.2))
    d = _naive_l1(w)
    assert dj.sigma == pytest.approx(0.2 * d[d > 0].mean())


def test_binomial_filter_matches_naive_sum():
    rng = np.random.default_rng(4)
    d = rng.random((10, 10))
    seg = Segments.from_clips(10, (Clip("a", 0, 6), Clip("b", 6, 10)))
    out = jumpmap.binomial_filter(d, seg, 2)
    b = np.array([1, 3, 3, 1]) / 8.0
    lab = seg.label
    for i in range(10):
        for j in range(10):
            num = den = 0.0
            for k, wk in zip(range(-2, 2), b):
                ii, jj = i + k, j + k
                if 0 <= ii < 10 and 0 <= jj < 10 and lab[ii] == lab[i] and lab[jj] == lab[j]:
                    num += wk * d[ii, jj]
                    den += wk
            assert out[i, j] == pytest.approx(num / den)


def test_prune_keeps_local_maxima_threshold_topk_and_successor():
    scores = np.array([
        [0.0, 1.0, 0.2, 0.5, 0.1, 0.6],
        [0.3, 0.0, 1.0, 0.1, 0.4, 0.05],
        [0.2, 0.9, 0.0, 1.0, 0.1, 0.8],
        [0.5, 0.4, 0.3, 0.0, 1.0, 0.2],
        [0.1, 0.6, 0.2, 0.3, 0.0, 1.0],
        [0.7, 0.1, 0.5, 0.2, 0.3, 0.0],
    ])
    seg = Segments.from_clips(6, ())
    m = jumpmap.prune(scores, seg, JumpMapOptions(threshold=0.25, top_k=1)).toarray()
    kept = m > 0
    # row 0: successor 1; local maxima among the rest: 3 (0.5), 5 (0.6, edge) -> top-1: 5
    assert set(np.nonzero(kept[0])[0]) == {1, 5}
    # row 2: 1 (0.9) is a local max across the excluded self loop? its right neighbour is
    # the self loop, compared with 3 (1.0) instead, so it is not; 5 (0.8) is
    assert set(np.nonzero(kept[2])[0]) == {3, 5}
    # row 5 has no successor: best entry 0 plus ...; threshold 0.25*0.7 drops 1
    assert 0 in np.nonzero(kept[5])[0] and not kept[5, 1]
    np.testing.assert_allclose(m.sum(1), 1.0)
    assert np.all(np.diag(m) == 0)


@st.composite
def _animations(draw):
    n_frames = draw(st.integers(3, 24))
    n_points = draw(st.integers(1, 6))
    seed = draw(st.integers(0, 2**31 - 1))
    rng = np.random.default_rng(seed)
    kind = draw(st.sampled_from(["random", "cyclic", "walk"]))
    t = np.arange(n_frames)[:, None, None]
    if kind == "random":
        pts = rng.standard_normal((n_frames, n_points, 3))
    elif kind == "cyclic":
        pts = np.sin(t * rng.uniform(0.2, 1.5) + rng.uniform(0, 6, (1, n_points, 3)))
    else:
        pts = np.cumsum(rng.standard_normal((n_frames, n_points, 3)), axis=0)
    n_clips = draw(st.integers(0, 3))
    cuts = sorted(set(draw(st.lists(st.integers(1, n_frames - 1), max_size=n_clips))))
    bounds = [0, *cuts, n_frames]
    clips = tuple(Clip(f"c{k}", a, b) for k, (a, b) in enumerate(itertools.pairwise(bounds)))
    return Animation(pts.astype(np.float32), np.zeros(0, np.int32), np.zeros(0, np.int32),
                     clips=clips if n_clips else ())


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(_animations(), st.sampled_from(["future-cost", "scc", "none"]))
def test_jump_map_properties(anim, dead_ends):
    try:
        an = aj.analyze(anim, n_components=3, n_velocity_components=2, dead_ends=dead_ends)
    except aj.AnalysisError as exc:
        assert "identical" in str(exc)
        return
    jm = an.jump_map
    assert jm.format == "csr" and jm.dtype == np.float64
    dense = jm.toarray()
    assert np.all(dense >= 0)
    np.testing.assert_allclose(dense.sum(1), 1.0, atol=1e-12)
    assert np.all(np.diag(dense) == 0)
    assert np.all((dense > 0).sum(1) >= 1)  # no dead ends in any mode
    seg = Segments.from_clips(an.n_frames, an.clips)
    ends = np.nonzero(seg.successor < 0)[0]
    for i in ends:  # a clip's last frame never "plays on" into the next clip
        if i + 1 < an.n_frames:
            c = jumpmap.transition_costs(an)
            if dense[i, i + 1] > 0:
                assert c[i, i + 1] > 0 or np.allclose(an.weights[i], an.weights[i + 1])
    if dead_ends == "future-cost":
        n, _ = connected_components(jm, directed=True, connection="strong")
        assert n == 1
        succ = seg.successor
        has = succ >= 0
        assert np.all(dense[np.nonzero(has)[0], succ[has]] > 0)
    elif dead_ends == "scc":
        n, labels = connected_components(jm, directed=True, connection="strong")
        dropped = set(an.diagnostics["dead_ends"]["dropped_frames"])
        kept = [i for i in range(an.n_frames) if i not in dropped]
        assert len({labels[i] for i in kept}) == 1
        # no transition leaves the kept component
        assert not np.any(dense[np.ix_(kept, sorted(dropped))] > 0)


def test_transition_costs_share_sparsity_and_successor_is_free():
    an = aj.analyze(wave(50, 200))
    c = jumpmap.transition_costs(an)
    jm = an.jump_map
    np.testing.assert_array_equal(c.indptr, jm.indptr)
    np.testing.assert_array_equal(c.indices, jm.indices)
    assert np.all(c.data >= 0)
    for i in range(an.n_frames - 1):
        assert c[i, i + 1] == pytest.approx(0.0, abs=1e-12)
    # stored on the analysis by analyze; recomputed from the stored weights and options
    # (as for a file without them) it gives the same numbers
    import dataclasses

    fresh = dataclasses.replace(an, transition_costs=None)
    assert fresh.transition_costs is not an.transition_costs
    np.testing.assert_allclose(jumpmap.transition_costs(fresh).data, c.data)
    np.testing.assert_allclose(jumpmap.recompute_costs(an).data, c.data)
    assert not hasattr(jumpmap, "_COSTS")  # no module-level cache keyed on analyses
    m = jumpmap.matrices(an)
    for k in ("D", "D_star", "P", "P_star", "P_hat"):
        assert m[k].shape == (50, 50) and m[k].dtype == np.float64
    np.testing.assert_allclose(m["D"], _naive_l1(an.weights.astype(np.float64)), atol=1e-9)
    np.testing.assert_allclose(c.data, m["C"][np.repeat(np.arange(50), np.diff(jm.indptr)),
                                              jm.indices])


def test_multi_clip_boundaries_and_reachability():
    anim = multi_clip(300, frames=(40, 30, 25))
    an = aj.analyze(anim)
    jm = an.jump_map.toarray()
    c = jumpmap.transition_costs(an).toarray()
    for stop in (40, 70):
        # the last frame of a clip is costed as a jump, never as a free successor
        assert jm[stop - 1, stop] == 0 or c[stop - 1, stop] > 0
    reach = an.diagnostics["clip_reachability"]
    assert reach["clips"] == ["walk", "run", "idle"]
    assert all(all(r) for r in reach["reach"])
    assert reach["strongly_connected"]
    scc = aj.analyze(anim, dead_ends="scc")
    assert len(scc.diagnostics["dead_ends"]["dropped_frames"]) > 0 or \
        scc.diagnostics["clip_reachability"]["strongly_connected"]


def test_history_and_sigma_recorded():
    an = aj.analyze(non_cyclic(), history=4, sigma=0.2)
    assert an.options["history"] == 4
    assert an.options["sigma"] == pytest.approx(an.options["jump_map"]["sigma_value"])
    assert an.options["jump_map"]["sigma"] == 0.2
    import json

    json.dumps(an.options, allow_nan=False)
    json.dumps(an.diagnostics, allow_nan=False)


@pytest.mark.parametrize("q", [0.0, 0.4])
def test_analyze_jump_map_equals_the_dense_pipeline(q):
    from assetjump.analysis import deadends

    anim = multi_clip(150, frames=(30, 25, 20))
    an = aj.analyze(anim, q=q)
    seg = Segments.from_clips(an.n_frames, an.clips)
    opts = JumpMapOptions(q=q)
    dj = jumpmap.dense(an.weights, an.velocity_weights, seg, opts)
    # skips and short in-clip cycles: out of the future cost, neighbours in pruning
    de = deadends.DeadEndOptions()
    near = deadends.near_matrix(dj.P_hat > 0, seg, de, an.frame_rate,
                                deadends.motion_arc(an.weights, seg))
    cost = np.where(near, np.inf, dj.cost)
    scores, _ = deadends.anticipate(dj.P_hat, cost)
    pruned = jumpmap.prune(scores, seg, opts)
    scores[near] = 0.0
    pruned = deadends.drop_transitions(pruned, near, scores)
    ref, _ = deadends.restrict(pruned, scores, cost, de, seg)
    ref = deadends.natural_floor(ref, seg.successor, de, an.frame_rate)
    np.testing.assert_array_equal(ref.indptr, an.jump_map.indptr)
    np.testing.assert_array_equal(ref.indices, an.jump_map.indices)
    np.testing.assert_allclose(ref.data, an.jump_map.data, rtol=1e-9)


def test_transition_costs_are_checked_against_the_jump_map():
    import dataclasses

    from scipy import sparse

    an = aj.analyze(wave(40, 100))
    c = an.transition_costs
    bad = c.copy()
    bad.data[3] = np.nan
    with pytest.raises(aj.AnalysisError, match="transition_costs: expected finite"):
        dataclasses.replace(an, transition_costs=bad)
    neg = c.copy()
    neg.data[0] = -1.0
    with pytest.raises(aj.AnalysisError, match="transition_costs"):
        dataclasses.replace(an, transition_costs=neg)
    other = sparse.csr_matrix(np.ones(an.jump_map.shape))
    with pytest.raises(aj.AnalysisError, match="sparsity differs"):
        dataclasses.replace(an, transition_costs=other)
    with pytest.raises(aj.AnalysisError, match="expected a sparse matrix"):
        dataclasses.replace(an, transition_costs=c.toarray())

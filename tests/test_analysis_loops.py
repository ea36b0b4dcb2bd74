"""Loop table: brute force over all compound loops; every loop plays, closes, costs right."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import assetjump as aj
from assetjump.analysis import jumpmap, loops
from assetjump.analysis.result import cycle_frames
from assetjump.testing import multi_clip, wave


def _connected(ranges):
    ranges = sorted(ranges)
    right = ranges[0][1]
    for d, s in ranges[1:]:
        if d > right:
            return False
        right = max(right, s)
    return True


def _brute_force(cands, lmax):
    """Cheapest connected multiset of primitive loops per exact length (enumeration)."""
    best = {}
    k = len(cands)
    lengths = [int(s - d + 1) for s, d, _ in cands]

    def rec(i, total, cost, used):
        if i == k:
            if used and _connected([(int(cands[j][1]), int(cands[j][0])) for j in set(used)]):
                if total >= 2 and cost < best.get(total, np.inf):
                    best[total] = cost
            return
        n = 0
        while total + n * lengths[i] <= lmax:
            rec(i + 1, total + n * lengths[i], cost + n * cands[i][2], used + [i] * n)
            n += 1

    rec(0, 0, 0.0, [])
    return best


def _check_plays(jumps, length):
    frames = cycle_frames(np.asarray(jumps))
    assert frames.size == length
    js = {tuple(j) for j in np.asarray(jumps).tolist()}
    nxt = np.roll(frames, -1)
    for a, b in zip(frames.tolist(), nxt.tolist()):
        assert b == a + 1 or (a, b) in js


@settings(max_examples=60, deadline=None)
@given(st.integers(1, 6), st.integers(0, 10**6), st.integers(4, 18))
def test_dp_matches_brute_force(k, seed, lmax):
    rng = np.random.default_rng(seed)
    d = rng.integers(0, 12, k)
    s = d + rng.integers(1, 7, k)
    cost = np.round(rng.exponential(1.0, k), 3)
    cands = np.stack([s, d, cost], axis=1).astype(np.float64)
    got = loops.solve(cands, lmax)
    ref = _brute_force(cands, lmax)
    assert sorted(got) == sorted(ref)
    for length, (c, idx) in got.items():
        assert c == pytest.approx(ref[length], abs=1e-9)
        assert c == pytest.approx(cands[idx, 2].sum(), abs=1e-12)
        jumps = loops.schedule(cands[idx, :2].astype(np.int64))
        _check_plays(jumps, length)


def test_schedule_rejects_disconnected_and_orders_overlapping():
    with pytest.raises(aj.AnalysisError):
        loops.schedule(np.array([[5, 3], [10, 8]]))
    jumps = loops.schedule(np.array([[10, 2], [6, 4], [6, 4], [12, 9]]))
    _check_plays(jumps, 9 + 3 + 3 + 4)


def _check_table(an):
    costs = jumpmap.transition_costs(an)
    jm = an.jump_map
    assert an.loop_table.max_length >= 2
    for loop in an.loop_table:
        _check_plays(loop.jumps, loop.length)
        frames = loop.frames()
        nxt = np.roll(frames, -1)
        assert np.all(np.asarray(jm[frames, nxt]).ravel() > 0)  # playable in the jump map
        assert loop.cost == pytest.approx(sum(costs[s, d] for s, d in loop.jumps), rel=1e-9)
        assert all(d < s for s, d in loop.jumps)
    missing = set(an.loop_table.missing_lengths().tolist())
    assert missing.isdisjoint(an.loop_table.lengths.tolist())
    assert len(missing) + len(an.loop_table) == an.loop_table.max_length - 1


def test_loop_tables_of_real_analyses():
    an = aj.analyze(wave(90, 300, cycles=4.5))
    assert len(an.loop_table) > 0
    _check_table(an)
    mc = aj.analyze(multi_clip(200, frames=(40, 30, 25)), max_loop_length=120,
                    loop_candidates=25)
    _check_table(mc)
    assert mc.loop_table.max_length == 120
    for loop in mc.loop_table:  # never plays across a clip boundary
        frames = loop.frames()
        lab = np.searchsorted([40, 70, 95], frames, side="right")
        for s, d in loop.jumps:
            assert lab[frames == s][0] == lab[frames == d][0]


def test_loop_table_is_cheapest_among_its_candidates_on_a_small_analysis():
    an = aj.analyze(wave(40, 120, cycles=4.0), loop_candidates=6, max_loop_length=24)
    from assetjump.analysis._segments import Segments

    cands = loops.candidates(an.jump_map, jumpmap.transition_costs(an),
                             Segments.from_clips(an.n_frames, an.clips), 6)
    ref = _brute_force(cands, 24)
    assert sorted(ref) == an.loop_table.lengths.tolist()
    for loop in an.loop_table:
        assert loop.cost == pytest.approx(ref[loop.length], rel=1e-9, abs=1e-12)

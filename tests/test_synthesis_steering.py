"""Steering: schedules reach every target in its window and stay in the kept component."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from scipy import sparse
from scipy.sparse import csgraph

import assetjump as aj
from assetjump.animation import Clip
from assetjump.errors import SynthesisError
from assetjump.synthesis import generate, generate_endless, parse_schedule
from assetjump.synthesis.steering import STEP, cost_to_go
from assetjump.synthesis.walk import base_for, transition_cost_matrix
from assetjump.testing import multi_clip


@pytest.fixture(scope="module")
def an():
    return aj.analyze(multi_clip(n_points=300))


def _kept(an):
    jm = sparse.csr_matrix(an.jump_map)
    _, lab = csgraph.connected_components(jm, directed=True, connection="strong")
    big = np.bincount(lab).argmax()
    return lab == big


@pytest.mark.parametrize("mode", ["crossfade", "freeze"])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_schedule_reaches_each_clip_in_window(an, mode, seed):
    sched = [("walk", 200), ("run", 150), ("idle", 150), ("walk", 120), ("idle", 150)]
    seq = generate(an, schedule=sched, seed=seed, blend_mode=mode)
    assert seq.n_frames == sum(n for _, n in sched)
    kept = _kept(an)
    src = seq.source_frames
    assert kept[src[src >= 0]].all()
    clips = {c.name: c for c in an.clips}
    at = 0
    for name, n in sched:
        win = src[at:at + n]
        c = clips[name]
        inside = (win >= c.start) & (win < c.stop)
        assert inside.any(), name
        first = int(np.argmax(inside))
        # once there, the walk stays: the target's frames dominate the rest of the window
        rest = win[first:]
        shown = rest[rest >= 0]
        assert ((shown >= c.start) & (shown < c.stop)).mean() > 0.95, name
        at += n
    rep = seq.options["schedule_reached"]
    assert [r["target"] for r in rep] == [s for s, _ in sched]
    assert all(r["reached_at"] is not None for r in rep)


def test_steering_follows_lowest_cost_path(an):
    # from the first walk frame to "idle": the path until arrival is the cost-to-go descent
    seq = generate(an, schedule=[("idle", 300)], start=0, seed=0, blend=0, history=0)
    base = base_for(an)
    goal = np.arange(140, 190)
    togo = cost_to_go(base, goal)
    src = seq.source_frames
    arrive = int(np.argmax((src >= 140) & (src < 190)))
    assert arrive > 0
    costs = transition_cost_matrix(an).tocsr()
    total = 0.0
    for a, b in itertools.pairwise(src[:arrive + 1].tolist()):
        hit = np.flatnonzero(costs.indices[costs.indptr[a]:costs.indptr[a + 1]] == b)
        assert hit.size  # only jump-map entries
        total += max(0.0, float(costs.data[costs.indptr[a] + hit[0]])) + STEP
    assert total == pytest.approx(togo[0], rel=1e-9, abs=1e-9)


def test_parse_schedule_forms(an):
    a = parse_schedule(an, "walk:200, run:100,idle")
    assert [(s.name, s.frames) for s in a] == [("walk", 200), ("run", 100), ("idle", None)]
    b = parse_schedule(an, [((10, 50), 30), ("idle", 5)])
    assert b[0].name == "10-50" and b[0].target == tuple(range(10, 50))
    assert parse_schedule(an, "10-50:7")[0].frames == 7
    for bad, msg in [("jog:10", "jog"), ("walk:x", "frame count"), ("walk:0", ">= 1"),
                     ("walk,run:5", "needs a frame count"), ("", "empty"),
                     ([(5, 10, 3)], "pairs"), ([(5, 10)], "clip name or a"),
                     ("180-200:5", "outside")]:
        with pytest.raises(SynthesisError, match=msg):
            parse_schedule(an, bad)
    seq = generate(an, schedule="walk:50,idle", n_frames=120, seed=0)
    assert seq.n_frames == 120
    with pytest.raises(SynthesisError, match="no frame count"):
        generate(an, schedule="walk:50,idle")


def test_unreachable_target_is_an_error_naming_it():
    from test_synthesis_walk import cycle_with_tail, hand_analysis

    an = hand_analysis(cycle_with_tail(), clips=(Clip("loop", 0, 6), Clip("tail", 6, 8)))
    with pytest.raises(SynthesisError, match="'tail' cannot be reached"):
        generate(an, schedule="loop:10,tail:10")


def test_endless_schedule_matches_generate(an):
    seq = generate(an, schedule="run:100,idle:100", seed=5)
    it = generate_endless(an, schedule="run:100,idle:100", seed=5, block=64)
    got = [next(it).source_frame for _ in range(260)]
    assert got[:200] == seq.source_frames.tolist()
    tail = np.array(got[200:])
    assert ((tail[tail >= 0] >= 140) & (tail[tail >= 0] < 190)).mean() > 0.9  # stays idle

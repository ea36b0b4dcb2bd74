"""Synthesis on a real asset (the Fox: Survey, Walk, Run clips), skipped without ../shared."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import data_file

import assetjump as aj


@pytest.fixture(scope="module")
def fox():
    return aj.analyze(aj.read(data_file("gltf", "Fox", "Fox.glb")))


def test_fox_schedule_reaches_every_clip(fox):
    sched = [("Survey", 100), ("Walk", 100), ("Run", 100), ("Survey", 100), ("Run", 100)]
    clips = {c.name: c for c in fox.clips}
    for seed in range(4):
        seq = aj.generate(fox, schedule=sched, seed=seed)
        at = 0
        for name, n in sched:
            win = seq.source_frames[at:at + n]
            c = clips[name]
            hit = np.flatnonzero((win >= c.start) & (win < c.stop))
            assert hit.size and hit[0] < n // 2, (seed, name)  # well inside the window
            at += n


def test_fox_random_play_loops_and_geometry(fox):
    seq = aj.generate(fox, n_frames=5000, seed=1, blend="auto")
    used = np.unique(seq.source_frames[seq.source_frames >= 0])
    assert used.size > fox.n_frames // 2  # the walk explores, it does not stick in a loop
    out = aj.reconstruct(fox, seq, normals=True)
    assert out.points.shape == (5000, fox.n_points, 3) and np.isfinite(out.points).all()
    length = int(fox.loop_table.lengths[len(fox.loop_table) // 2])
    loop = aj.generate(fox, loop_length=length)
    assert loop.n_frames == length and loop.is_loop
    w = loop.weights.astype(np.float64)
    wrap = np.linalg.norm(w[0] - w[-1])
    # closing the loop pops no more than the quality target allows (issue 19: 1.25 x the
    # input's largest natural step); since short in-clip cycles are no transitions, this
    # length is one 92-frame cycle through Survey whose wrap (43.7) exceeds the loop's own
    # largest step (34.2), but not the clips' (214)
    fw = fox.weights.astype(np.float64)
    top = max(np.linalg.norm(np.diff(fw[c.start:c.stop], axis=0), axis=1).max()
              for c in fox.clips)
    assert wrap <= 1.25 * top

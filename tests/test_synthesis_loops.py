"""Fixed-length loops: every offered length closes and has exactly that length."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import sparse

import assetjump as aj
from assetjump.errors import SynthesisError
from assetjump.synthesis import achievable_lengths, generate
from assetjump.testing import multi_clip, wave


@pytest.fixture(scope="module", params=["wave", "multi"])
def an(request):
    if request.param == "wave":
        return aj.analyze(wave(n_frames=100, n_points=400))
    return aj.analyze(multi_clip(n_points=300))


def _play(seq, an):
    """Check a loop by playing it: every step is natural or one of its recorded jumps."""
    n = seq.n_frames
    starts = {int(t["start"]): t for t in seq.transitions}
    jm = sparse.csr_matrix(an.jump_map)
    clip_of = np.full(an.n_frames, -1)
    for ci, c in enumerate(an.clip_ranges()):
        clip_of[c.start:c.stop] = ci
    # the path of the new stream: blend frames of a crossfade show j, j+1, ...
    path = seq.source_frames.astype(np.int64).copy()
    for p, t in starts.items():
        b = int(t["blend"])
        path[p:p + b] = np.arange(int(t["to"]), int(t["to"]) + b)
    assert (path >= 0).all()
    for o in range(n):
        nxt = (o + 1) % n
        if nxt in starts:
            t = starts[nxt]
            assert path[o] == t["from"] and path[nxt] == t["to"]
            assert jm[int(t["from"]), int(t["to"])] > 0
        else:
            assert path[nxt] == path[o] + 1 and clip_of[path[o]] == clip_of[path[nxt]]
    return path


def test_every_offered_length_closes_crossfade(an):
    table = an.loop_table
    assert len(table) > 0
    w = an.weights.astype(np.float64)
    for length in table.lengths.tolist():
        seq = generate(an, loop_length=length)
        assert seq.n_frames == length and seq.is_loop
        path = _play(seq, an)
        loop = table.get(length)
        assert sorted(path.tolist()) == sorted(loop.frames().tolist())
        # the closing transition (last -> first) is one of the loop's jumps, blended
        closing = seq.transitions[0]
        assert closing["start"] == 0
        assert (int(closing["from"]), int(closing["to"])) in loop.jumps
        # the wrap-around step is as smooth as the steps inside the loop
        step = np.linalg.norm(np.diff(np.vstack([seq.weights, seq.weights[:1]]).astype(
            np.float64), axis=0), axis=1)
        assert step[-1] <= step.max() + 1e-9
        nat = np.linalg.norm(np.diff(w, axis=0), axis=1).max()
        assert step.max() <= 2.0 * nat


def test_freeze_loops_have_exact_lengths(an):
    offered = achievable_lengths(an, blend=2, blend_mode="freeze")
    assert offered
    for length in sorted(offered)[:6]:
        seq = generate(an, loop_length=length, blend=2, blend_mode="freeze")
        assert seq.n_frames == length
        assert (seq.source_frames == -1).sum() == seq.transitions["blend"].sum()
        assert seq.source_frames[-1] == seq.transitions[0]["from"]


def test_missing_length_names_nearest(an):
    table = an.loop_table
    missing = table.missing_lengths()
    assert missing.size
    bad = int(missing[0])
    with pytest.raises(SynthesisError, match=f"nearest achievable length is {table.nearest(bad)}"):
        generate(an, loop_length=bad)
    with pytest.raises(SynthesisError, match="cannot be combined"):
        generate(an, loop_length=int(table.lengths[0]), schedule="0-5:10")


def test_rotation_to_start(an):
    length = int(an.loop_table.lengths[-1])
    base = generate(an, loop_length=length)
    frame = int(base.source_frames[base.source_frames >= 0][5])
    rot = generate(an, loop_length=length, start=frame)
    assert rot.source_frames[0] == frame and rot.n_frames == length
    shift = int(np.flatnonzero(base.source_frames == frame)[0])
    assert np.array_equal(np.roll(base.source_frames, -shift), rot.source_frames)
    assert sorted(rot.transitions["start"].tolist()) == rot.transitions["start"].tolist()
    with pytest.raises(SynthesisError, match="does not show"):
        generate(an, loop_length=length, start=an.n_frames + 5)

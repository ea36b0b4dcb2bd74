"""Fixed-length loops from the analysis' loop table (the paper's "Generate Loops").

A compound loop is a set of backward jumps ``(s_i, d_i)`` played as one cycle
(:func:`assetjump.analysis.result.cycle_frames`): start at ``d_(k-1)``, play to ``s_0``,
jump to ``d_0``, play to ``s_1``, ..., and the last jump ``s_(k-1) -> d_(k-1)`` closes the
cycle. The output begins with the closing jump's landing (its blend, when blended), so
playing the sequence cyclically makes the last-to-first transition exactly one of the
loop's jumps, blended like every other.

Lengths: in crossfade mode blends insert nothing, so a loop of the table's length ``N``
gives exactly ``N`` frames (each blend is capped to leave the segment it lands in one pure
frame before the next jump). In freeze mode every jump inserts ``b`` frames, so the
achievable lengths are ``length + sum(b)``; the cheapest loop with exactly the requested
total is used. The old stream of a crossfade plays on after the jump source inside its
clip (holding its last frame at the clip's end).
"""

from __future__ import annotations

import numpy as np

from ..analysis.result import Analysis
from ..errors import SynthesisError
from . import blending
from .sequence import TRANSITION_DTYPE, Sequence
from .walk import DEFAULT_BLEND, DEFAULT_BLEND_MODE, DEFAULT_MAX_BLEND

__all__ = ["achievable_lengths", "loop_sequence"]


def _clip_avail(analysis: Analysis) -> np.ndarray:
    """Frames that follow each frame inside its clip, int64 shape (l,)."""
    out = np.zeros(analysis.n_frames, np.int64)
    for clip in analysis.clip_ranges():
        f = np.arange(clip.start, clip.stop)
        out[f] = clip.stop - 1 - f
    return out


def _blends(analysis: Analysis, jumps: np.ndarray, blend: int | str, mode: str,
            max_blend: int) -> np.ndarray:
    """Blend length of each jump of one loop (crossfade: capped by the landing segment)."""
    from .walk import base_for

    base = base_for(analysis)
    avail = _clip_avail(analysis)
    s, d = jumps[:, 0].astype(np.int64), jumps[:, 1].astype(np.int64)
    # far jumps blend as long as their distance needs (crossfade keeps the loop's length)
    b = blending.blend_lengths(base.w64, avail, base.step, s, d, blend, mode, max_blend,
                               top=base.top, far_cap=base.far_cap, natural=avail > 0)
    if mode == "crossfade":
        # jump i lands in the segment d_i .. s_(i+1)
        seg_len = np.roll(s, -1) - d + 1
        b = np.minimum(b, seg_len - 1)
    return np.maximum(b, 0)


def achievable_lengths(analysis: Analysis, blend: int | str = DEFAULT_BLEND,
                       blend_mode: str = DEFAULT_BLEND_MODE,
                       max_blend: int = DEFAULT_MAX_BLEND) -> dict[int, tuple[float, int]]:
    """Output length -> (cost, loop index) of the cheapest loop giving that length."""
    table = analysis.loop_table
    best: dict[int, tuple[float, int]] = {}
    for i in range(len(table)):
        length = int(table.lengths[i])
        if blend_mode == "freeze":
            a, b = int(table.jump_offsets[i]), int(table.jump_offsets[i + 1])
            length += int(_blends(analysis, table.jumps[a:b], blend, blend_mode,
                                  max_blend).sum())
        cost = float(table.costs[i])
        if length not in best or cost < best[length][0]:
            best[length] = (cost, i)
    return best


def _cost_lookup(analysis: Analysis, jumps: np.ndarray) -> list[float]:
    from .walk import transition_cost_matrix

    c = transition_cost_matrix(analysis).tocsr()
    out = []
    for s, d in jumps.tolist():
        row = slice(int(c.indptr[s]), int(c.indptr[s + 1]))
        hit = np.flatnonzero(c.indices[row] == d)
        out.append(float(c.data[row][hit[0]]) if hit.size else float("nan"))
    return out


def loop_sequence(analysis: Analysis, loop_length: int, *, blend: int | str = DEFAULT_BLEND,
                  blend_mode: str = DEFAULT_BLEND_MODE, start: int | str | None = None,
                  max_blend: int = DEFAULT_MAX_BLEND, seed: int | None = None) -> Sequence:
    """A sequence of exactly ``loop_length`` frames that closes on itself.

    Parameters
    ----------
    analysis : Analysis
    loop_length : int
        Output frames (blend frames included).
    blend, blend_mode, max_blend
        As in :func:`assetjump.synthesis.generate`.
    start : int or str, optional
        Rotate the cycle so it begins at this frame (or the first frame of this clip).

    Returns
    -------
    Sequence
        ``is_loop=True``; ``transitions`` holds every jump of the loop including the
        closing one (whose blend starts at output 0).

    Raises
    ------
    SynthesisError
        No loop gives that length (the message names the nearest achievable length).
    """
    if blend_mode not in blending.BLEND_MODES:
        raise SynthesisError(f"blend_mode: expected one of {blending.BLEND_MODES}, "
                             f"got {blend_mode!r}")
    blend_v = blending._check_blend(blend)
    if isinstance(loop_length, bool) or not isinstance(loop_length, (int, np.integer)):
        raise SynthesisError(f"loop_length: expected an int, got {loop_length!r}")
    n = int(loop_length)
    table = analysis.loop_table
    if len(table) == 0:
        raise SynthesisError(f"loop_length={n}: the analysis {analysis.name!r} has no loops")
    if blend_mode == "crossfade":
        i = int(np.searchsorted(table.lengths, n))
        if i >= len(table) or int(table.lengths[i]) != n:
            near = table.nearest(n)
            raise SynthesisError(f"loop_length={n}: no loop of that length; nearest "
                                 f"achievable length is {near}")
    else:
        options = achievable_lengths(analysis, blend_v, blend_mode, max_blend)
        if n not in options:
            lens = np.array(sorted(options))
            near = int(lens[int(np.argmin(np.abs(lens - n)))])
            raise SynthesisError(f"loop_length={n}: no loop of that length with freeze "
                                 f"blends; nearest achievable length is {near}")
        i = options[n][1]
    a, b = int(table.jump_offsets[i]), int(table.jump_offsets[i + 1])
    jumps = np.asarray(table.jumps[a:b], np.int64).reshape(-1, 2)
    frames = analysis.loop_table._loop(i).frames().astype(np.int64)  # validates the cycle
    bl = _blends(analysis, jumps, blend_v, blend_mode, max_blend)
    costs = _cost_lookup(analysis, jumps)
    k = jumps.shape[0]
    s, d = jumps[:, 0], jumps[:, 1]
    seg_len = s - np.roll(d, 1) + 1  # segment i: d_(i-1) .. s_i
    freeze = blend_mode == "freeze"
    recs = []
    pos = 0
    for seg in range(k):
        jj = (seg - 1) % k  # the jump landing in this segment
        recs.append((pos, int(s[jj]), int(d[jj]), int(bl[jj]), costs[jj]))
        pos += int(seg_len[seg]) + (int(bl[jj]) if freeze else 0)
    total = pos
    if total != n or (not freeze and frames.shape[0] != n):
        raise SynthesisError(f"loop_length={n}: loop table entry {i} has {total} frames")
    avail = _clip_avail(analysis)
    # crossfade: an old stream past its clip's end goes on with the new one's motion
    new, old, alp, anc = blending.assemble(0, total, int(d[-1]), np.array(recs, np.float64),
                                           freeze, avail, None if freeze else avail > 0)
    from .walk import base_for

    w64 = base_for(analysis).w64
    weights = blending.blend_weights(w64, new, old, alp, anc)
    source = np.where(old >= 0, -1, new).astype(np.int32)
    trans = np.zeros(k, dtype=TRANSITION_DTYPE)
    for t, (p, fs, fd, fb, fc) in enumerate(recs):
        trans[t] = (fs, fd, p, fb, fc)
    if start is not None:
        shift = _rotation(analysis, new, old, start)
        source = np.roll(source, -shift)
        weights = np.roll(weights, -shift, axis=0)
        trans["start"] = (trans["start"] - shift) % total
        trans = trans[np.argsort(trans["start"], kind="stable")]
    opts = {"mode": "loop", "loop_length": n, "loop_index": i, "blend": blend_v,
            "blend_mode": blend_mode, "max_blend": int(max_blend),
            "loop_cost": float(table.costs[i])}
    return Sequence(source, weights, trans, analysis, seed=seed, is_loop=True,
                    frame_rate=float(analysis.frame_rate), options=opts)


def _rotation(analysis: Analysis, new: np.ndarray, old: np.ndarray, start: int | str) -> int:
    pure = old < 0
    if isinstance(start, str):
        for clip in analysis.clip_ranges():
            if clip.name == start:
                hit = np.flatnonzero(pure & (new >= clip.start) & (new < clip.stop))
                break
        else:
            raise SynthesisError(f"start: no clip named {start!r}")
    else:
        hit = np.flatnonzero(pure & (new == int(start)))
    if hit.size == 0:
        raise SynthesisError(f"start: the loop does not show {start!r}")
    return int(hit[0])

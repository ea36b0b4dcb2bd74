"""Motion quality: what a viewer of random play and steering sees, measured in weight space.

A seeded random-play probe of ``probe`` times the input length (default 10x) and, with two
or more clips, one steering probe per ordered pair of clips are generated with the default
options of :func:`assetjump.synthesis.generate` and judged by:

*pops*
    the largest output frame-to-frame step divided by the largest natural step of the
    input within a clip (both RMS over vertices);
*stutter*
    the longest output window, in seconds, whose path frames hold at most 3 distinct input
    frames (a ping-pong at a dead end; natural play shows a new frame every output frame);
    each frame of a held blend (freeze, holds) between poses further apart than the largest
    natural step counts as a pose of its own: it shows a new in-between pose, while its
    path frame is the held target (a hold between near poses is a pause: its frames count
    as the target);
*trap*
    the longest output stretch, in seconds, covered by 4 s windows (``TRAP_WINDOW_S``) that
    each jump more often than every ``TRAP_GAP_S`` = 0.25 s on average (or every shortest
    clip, for clips shorter than that) *and* show at most a quarter as many distinct input
    frames as output frames (and fewer than half the kept frames): the walk churns among
    a few similar frames, one blend after another, and the performance does not move on
    (whole Matt before issue 19's ``min_cycle_motion`` / ``min_run_seconds``: 18 s inside
    the held pose of "Duck", a jump every 1-12 frames, 18 distinct frames per 4 s). Stutter
    cannot see it (many frames, each shown for a few output frames); a loop plays its
    frames in order with one jump per cycle, and healthy random play shows many distinct
    frames between its jumps (Matt after the fix: 95 per 4 s);
*coverage*
    the fraction of the kept frames (the walk's strongly connected component) shown at
    least once;
*ghosting*
    the fraction of output frames that blend two *moving* streams further apart than the
    largest natural step. A crossfade between unlike moving poses superimposes two
    motions (each vertex follows a mixture of two trajectories): the mesh analogue of a
    video crossfade's double image. A held blend (freeze mode, or a far jump's hold in
    :mod:`.blending`) eases one still pose into another: a single mesh in motion, bounded
    by *pops*; its frames are reported as ``held_blend_frames`` (``held_far_frames`` of them
    further apart than the largest natural step), not as ghosting;
*steering*
    for every ordered pair of clips ``(A, B)``: play ``A`` for half its length, then
    schedule ``B`` for 10 s; the output frames until ``B`` first shows, beside the shortest
    path in the jump graph (breadth first, one output frame per edge) from the frame where
    the schedule switched.

Distances never build an output-frames x points array: the RMS over ``N`` vertices of the
difference of two weight vectors ``d`` (shape (c,)) is ``sqrt(d G d^T / N)`` with ``G`` the
eigenframes' Gram matrix (c, c), which is the exact geometric distance of the reconstructed
frames (``G`` is the identity up to rounding for orthonormal eigenframes).

Targets (:data:`TARGETS`): pops <= 1.25, stutter <= 0.5 s (or the input's own longest
still stretch when longer; not judged on inputs of at most 3 frames, whose every window
shows at most 3 distinct frames), trap <= 1 s, ghosting <= 0.5 %, coverage >= 95 % (judged
for one-clip inputs; reported for all), every pair reached with the 90th percentile of
``frames - shortest`` within the blend plus 1 s. Every target not met is named in
``failures`` with the measured value.
"""

from __future__ import annotations

from collections import Counter
from typing import Any

import numpy as np

from ..analysis.result import Analysis
from ..errors import SynthesisError

__all__ = ["TARGETS", "quality_report", "quality_text"]

TARGETS: dict[str, float] = {
    "pops": 1.25,          # max output step / max natural step
    "stutter_s": 0.5,      # seconds
    "trap_s": 1.0,         # seconds of jumping at least every TRAP_GAP_S on average
    "ghosting": 0.005,     # fraction of output frames
    "coverage": 0.95,      # fraction of kept frames (one-clip inputs)
    "steer_excess_s": 1.0,  # p90 of (frames - shortest - blend) in seconds
}

#: trap windows: this long, jumping more often than every TRAP_GAP_S on average
TRAP_WINDOW_S = 4.0
TRAP_GAP_S = 0.25

#: a frame "holds still" when its natural step is below this fraction of the largest one
STILL = 0.05


def _gram(analysis: Analysis) -> np.ndarray:
    e = np.asarray(analysis.eigenframes, np.float64).reshape(analysis.n_components, -1)
    return e @ e.T


def _rms(g: np.ndarray, n_points: int, d: np.ndarray) -> np.ndarray:
    """RMS over vertices of weight differences ``d`` (n, c) -> (n,) float64."""
    sq = np.einsum("nc,cd,nd->n", d, g, d, optimize=True)
    return np.sqrt(np.maximum(sq, 0.0) / max(n_points, 1))


def _natural_steps(analysis: Analysis) -> tuple[np.ndarray, np.ndarray]:
    """Source frames ``f`` with ``f + 1`` in the same clip, and their step RMS."""
    l = analysis.n_frames
    clip_of = np.full(l, -1, np.int64)
    for ci, clip in enumerate(analysis.clip_ranges()):
        clip_of[clip.start:clip.stop] = ci
    f = np.flatnonzero((clip_of[:-1] >= 0) & (clip_of[:-1] == clip_of[1:]))
    w = np.asarray(analysis.weights, np.float64)
    return f, _rms(_gram(analysis), analysis.n_points, w[f + 1] - w[f])


def _still_seconds(analysis: Analysis, f: np.ndarray, steps: np.ndarray, top: float) -> float:
    """Longest run of consecutive natural steps below ``STILL * top``, in seconds."""
    still = np.zeros(analysis.n_frames, bool)
    still[f[steps <= STILL * top]] = True
    best = run = 0
    for s in still.tolist():
        run = run + 1 if s else 0
        best = max(best, run)
    return best / float(analysis.frame_rate)


def _longest_few(path: np.ndarray, few: int = 3) -> tuple[int, int]:
    """Longest window of ``path`` with at most ``few`` distinct values: (length, start).

    Only stretches free of ``few + 1`` consecutive all-distinct values can hold such a
    window longer than ``few``, so the exact two-pointer scan runs on those alone.
    """
    n = int(path.shape[0])
    if n <= few:
        return n, 0
    k = few + 1
    win = np.lib.stride_tricks.sliding_window_view(path, k)
    srt = np.sort(win, axis=1)
    distinct = (np.diff(srt, axis=1) != 0).all(axis=1)  # window of k all-distinct values
    best, at = few, 0
    # candidate stretches: maximal runs of windows that are not all-distinct
    bad = np.flatnonzero(~distinct)
    if bad.size == 0:
        return best, at
    breaks = np.flatnonzero(np.diff(bad) != 1)
    starts = np.concatenate([[bad[0]], bad[breaks + 1]])
    stops = np.concatenate([bad[breaks], [bad[-1]]]) + k  # exclusive output index
    for s, e in zip(starts.tolist(), stops.tolist()):
        if e - s <= best:
            continue
        seg = path[s:e].tolist()
        cnt: Counter[int] = Counter()
        lo = 0
        for hi, v in enumerate(seg):
            cnt[v] += 1
            while len(cnt) > few:
                u = seg[lo]
                cnt[u] -= 1
                if not cnt[u]:
                    del cnt[u]
                lo += 1
            if hi - lo + 1 > best:
                best, at = hi - lo + 1, s + lo
    return best, at


def _probe(analysis: Analysis, n: int, seed: int, schedule: Any = None,
           start: Any = None, **options: Any) -> tuple[np.ndarray, ...]:
    """``n`` output frames of the walk of :func:`~.walk.generate` (same plan, same loop):
    path frames, old-stream frames, alphas, anchors, the output index of every jump and
    which output frames are held blends (freeze, holds: both poses still)."""
    from ._rng import make_stream
    from .walk import DEFAULT_RNG, _plan, _run, base_for

    plan = _plan(analysis, start=start, schedule=schedule,
                 **{k: v for k, v in options.items() if k != "rng"})
    stream, _ = make_stream(options.get("rng", DEFAULT_RNG), seed)
    # short probes need few uniforms (values do not depend on the block size)
    stream.block_size = min(stream.block_size, max(1024, n))
    parts: list[tuple[np.ndarray, ...]] = []
    rows: list[np.ndarray] = [np.zeros((0, 6))]
    for blk, desc in _run(base_for(analysis), plan, stream, n):
        parts.append(desc)
        rows.append(blk.jumps)
    jr = np.concatenate(rows)
    at = jr[:, 0].astype(np.int64)
    held = np.zeros(n + 1, np.int64)
    still = (jr[:, 5] > 0) | plan.freeze
    b = jr[still, 3].astype(np.int64)
    np.add.at(held, np.minimum(at[still], n), 1)
    np.add.at(held, np.minimum(at[still] + b, n), -1)
    return (*(np.concatenate(a) for a in zip(*parts)), at[at < n],
            np.cumsum(held[:n]) > 0)


def _trap(path: np.ndarray, jump_at: np.ndarray, window: int, gap: float,
          kept: int) -> tuple[int, int]:
    """Longest output stretch covered by trapped windows (see the module docstring).

    A window of ``window`` output frames is trapped when it holds more than
    ``window / gap`` jumps and at most ``window / 4`` distinct path frames, fewer than
    half of ``kept``. Consecutive trapped windows starting at ``s .. s'`` make the stretch
    ``[s, s' + window)``.

    Returns
    -------
    (frames, start) : tuple of int
        0, 0 when no window is trapped.
    """
    n = int(path.shape[0])
    if n < window or window < 2:
        return 0, 0
    srt = np.sort(np.lib.stride_tricks.sliding_window_view(path, window), axis=1)
    distinct = 1 + (np.diff(srt, axis=1) != 0).sum(axis=1)
    marks = np.zeros(n + 1, np.int64)
    np.add.at(marks, np.minimum(jump_at, n), 1)
    cum = np.concatenate([[0], np.cumsum(marks[:n])])
    jumps = cum[window:] - cum[:-window]
    bad = (jumps > window / gap) & (distinct <= window / 4) & (2 * distinct < kept)
    if not bad.any():
        return 0, 0
    idx = np.flatnonzero(bad)
    breaks = np.flatnonzero(np.diff(idx) != 1)
    starts = np.concatenate([[idx[0]], idx[breaks + 1]])
    stops = np.concatenate([idx[breaks], [idx[-1]]]) + window
    k = int(np.argmax(stops - starts))
    return int(stops[k] - starts[k]), int(starts[k])


def _random_play(analysis: Analysis, n: int, seed: int, g: np.ndarray, top: float,
                 options: dict[str, Any]) -> dict[str, Any]:
    from . import blending
    from .walk import base_for

    base = base_for(analysis)
    new, old, alp, anc, jump_at, held = _probe(analysis, n, seed, **options)
    w = blending.blend_weights(base.w64, new, old, alp, anc).astype(np.float64)
    npts = analysis.n_points
    steps = _rms(g, npts, np.diff(w, axis=0)) if n > 1 else np.zeros(0)
    at = int(np.argmax(steps)) if steps.size else 0
    biggest = float(steps[at]) if steps.size else 0.0
    fps = float(analysis.frame_rate)
    inside = np.flatnonzero(old >= 0)
    far = np.zeros(n, bool)
    if inside.size:
        ow = blending.old_weights(base.w64, new[inside], old[inside], anc[inside])
        far[inside] = _rms(g, npts, base.w64[new[inside]] - ow) > top * (1 + 1e-9)
    # a hold travelling further than a natural step shows a new in-between pose every frame
    # (its path frame is the held target): distinct labels, so such a hold is no stutter
    shown_pose = np.where(held & far, -1 - np.arange(n), new)
    length, s_at = _longest_few(shown_pose)
    clip_len = min((c.stop - c.start for c in analysis.clip_ranges()), default=analysis.n_frames)
    trap_gap = min(TRAP_GAP_S * fps, float(clip_len))
    kept = base.kept_frames()
    trap, trap_at = _trap(new, jump_at, min(n, round(TRAP_WINDOW_S * fps)), trap_gap,
                          kept.size)
    shown = np.zeros(analysis.n_frames, bool)
    shown[new[new >= 0]] = True
    ghosts = int((far & ~held).sum())
    held_far = int((far & held).sum())
    unshown = kept[~shown[kept]]
    return {
        "frames": int(n),
        "seed": int(seed),
        # a still input (top 0) that moves on output is the worst pop there is: None
        "pops": biggest / top if top > 0 else (0.0 if biggest == 0 else None),
        "largest_step": biggest,
        "largest_step_at": at + 1,
        "stutter_s": length / fps,
        "stutter_frames": int(length),
        "stutter_at": int(s_at),
        "trap_s": trap / fps,
        "trap_at": trap_at,
        "trap_gap_frames": trap_gap,
        "jumps": int(jump_at.size),
        "coverage": float(shown[kept].mean()) if kept.size else 0.0,
        "kept_frames": int(kept.size),
        "unshown_frames": unshown.tolist()[:50],
        "n_unshown": int(unshown.size),
        "ghosting": ghosts / n,
        "ghost_frames": ghosts,
        "held_blend_frames": int(held.sum()),
        "held_far_frames": held_far,
        "blend_frames": int(inside.size),
    }


def _hops_to(base: Any, goal: np.ndarray) -> np.ndarray:
    """Fewest output frames from every frame until a frame of ``goal`` shows (inf: never)."""
    from scipy import sparse
    from scipy.sparse import csgraph

    l = base.l
    g = sparse.csr_matrix((np.ones(base.indices.shape[0]), base.indices, base.indptr),
                          shape=(l, l))
    d = csgraph.dijkstra(g.T.tocsr(), directed=True, indices=goal, unweighted=True,
                         min_only=True)
    return np.asarray(d, np.float64)


def _steering(analysis: Analysis, seed: int, seconds: float,
              options: dict[str, Any]) -> dict[str, Any]:
    from .walk import DEFAULT_BLEND, DEFAULT_MAX_BLEND, base_for

    base = base_for(analysis)
    fps = float(analysis.frame_rate)
    clips = analysis.clip_ranges()
    window = max(1, round(seconds * fps))
    blend = options.get("blend", DEFAULT_BLEND)
    blend_frames = (int(options.get("max_blend", DEFAULT_MAX_BLEND)) if blend == "auto"
                    else int(blend))
    kept_of = [np.flatnonzero(base.keep[c.start:c.stop]) + c.start for c in clips]
    hops = [(_hops_to(base, k) if k.size else None) for k in kept_of]
    pairs: list[dict[str, Any]] = []
    missed: list[dict[str, Any]] = []
    for a, ca in enumerate(clips):
        for b, cb in enumerate(clips):
            if a == b:
                continue
            rec: dict[str, Any] = {"from": ca.name, "to": cb.name, "frames": None,
                                   "shortest": None}
            pairs.append(rec)
            if not kept_of[a].size or not kept_of[b].size:
                which = ca.name if not kept_of[a].size else cb.name
                rec["reason"] = f"clip {which!r} has no frame in the kept component"
                missed.append(rec)
                continue
            lead = max(1, int(kept_of[a].size) // 2)
            try:
                new = _probe(analysis, lead + window, seed + a * len(clips) + b,
                                   schedule=[(ca.name, lead), (cb.name, window)],
                                   start=ca.name, **options)[0]
            except SynthesisError as exc:
                rec["reason"] = str(exc)
                missed.append(rec)
                continue
            h = hops[b]
            assert h is not None
            short = h[int(new[lead - 1])]
            rec["shortest"] = int(short) if np.isfinite(short) else None
            tail = new[lead:]
            hit = np.flatnonzero((tail >= cb.start) & (tail < cb.stop))
            if hit.size:
                rec["frames"] = int(hit[0]) + 1
            else:
                rec["reason"] = (f"not reached within {seconds:g} s (shortest path "
                                 f"{rec['shortest']} frames)")
                missed.append(rec)
    done = [r for r in pairs if r["frames"] is not None and r["shortest"] is not None]
    excess = np.array([r["frames"] - r["shortest"] - blend_frames for r in done], np.float64)
    frames = np.array([r["frames"] for r in done], np.float64)
    return {
        "pairs": len(pairs),
        "reached": len(pairs) - len(missed),
        "window_s": float(seconds),
        "blend_frames": blend_frames,
        "p90_s": float(np.percentile(frames, 90)) / fps if frames.size else None,
        "max_s": float(frames.max()) / fps if frames.size else None,
        "p90_excess_s": float(np.percentile(excess, 90)) / fps if excess.size else None,
        "missed": missed,
        "detail": pairs,
    }


def quality_report(analysis: Analysis, *, seed: int = 0, probe: float = 10.0,
                   steering: bool = True, steer_seconds: float = 10.0,
                   **options: Any) -> dict[str, Any]:
    """The motion-quality report of an analysis under the default (or given) walk options.

    Parameters
    ----------
    analysis : Analysis
    seed : int
        Seed of the random-play probe (steering pair ``(a, b)`` uses
        ``seed + a * n_clips + b``).
    probe : float
        Random-play length as a multiple of the input length (at least 2 frames).
    steering : bool
        Run the steering probe (only with two or more clips).
    steer_seconds : float
        Window in which a scheduled target must be reached.
    **options
        ``blend``, ``blend_mode``, ``history``, ``max_blend``, ``rng`` as for
        :func:`assetjump.synthesis.generate` (defaults: its defaults).

    Returns
    -------
    dict
        JSON-able: ``natural_step`` (largest natural step, RMS over vertices),
        ``input_still_s``, ``random`` (pops, stutter_s, trap_s, coverage, ghosting and
        their details, e.g. ``held_blend_frames``), ``steering`` (None with fewer than 2
        clips), ``targets`` ``{name: {"value", "limit", "ok"}}`` and ``failures`` (one line
        per target not met).

    Raises
    ------
    SynthesisError
        The analysis cannot be played at all (no cycle in its jump map).
    """
    g = _gram(analysis)
    f, steps = _natural_steps(analysis)
    top = float(steps.max()) if steps.size else 0.0
    still = _still_seconds(analysis, f, steps, top)
    n = max(2, round(float(probe) * analysis.n_frames))
    rnd = _random_play(analysis, n, int(seed), g, top, options)
    clips = analysis.clip_ranges()
    steer = (_steering(analysis, int(seed), float(steer_seconds), options)
             if steering and len(clips) > 1 else None)
    stutter_limit = max(TARGETS["stutter_s"], still)
    if analysis.n_frames <= 3:
        # every window of a 3-frame input shows at most 3 distinct frames: the measure
        # cannot tell stutter from play, so the whole output is allowed
        stutter_limit = max(stutter_limit, n / float(analysis.frame_rate))
    targets: dict[str, dict[str, Any]] = {
        "pops": {"value": rnd["pops"], "limit": TARGETS["pops"],
                 "ok": rnd["pops"] is not None and rnd["pops"] <= TARGETS["pops"]},
        "stutter_s": {"value": rnd["stutter_s"], "limit": stutter_limit,
                      "ok": rnd["stutter_s"] <= stutter_limit + 1e-9},
        "trap_s": {"value": rnd["trap_s"], "limit": TARGETS["trap_s"],
                   "ok": rnd["trap_s"] <= TARGETS["trap_s"] + 1e-9},
        "ghosting": {"value": rnd["ghosting"], "limit": TARGETS["ghosting"],
                     "ok": rnd["ghosting"] <= TARGETS["ghosting"]},
    }
    if len(clips) == 1:
        targets["coverage"] = {"value": rnd["coverage"], "limit": TARGETS["coverage"],
                               "ok": rnd["coverage"] >= TARGETS["coverage"]}
    if steer is not None:
        ex = steer["p90_excess_s"]
        targets["steering_reached"] = {"value": steer["reached"], "limit": steer["pairs"],
                                       "ok": steer["reached"] == steer["pairs"]}
        targets["steer_excess_s"] = {"value": ex, "limit": TARGETS["steer_excess_s"],
                                     "ok": ex is not None and ex <= TARGETS["steer_excess_s"]}
    failures = [f"{k} = {_fmt(v['value'])} (limit {_fmt(v['limit'])})"
                for k, v in targets.items() if not v["ok"]]
    if steer is not None:
        failures.extend(f"steering {r['from']} -> {r['to']}: {r['reason']}"
                        for r in steer["missed"])
    return {
        "natural_step": top,
        "input_still_s": still,
        "frame_rate": float(analysis.frame_rate),
        "options": {k: options[k] for k in sorted(options)},
        "random": rnd,
        "steering": steer,
        "targets": targets,
        "ok": not failures,
        "failures": failures,
    }


def _fmt(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)


def quality_text(report: dict[str, Any], indent: str = "  ") -> str:
    """Short human-readable lines of a :func:`quality_report` result."""
    r = report["random"]
    t = report["targets"]

    def mark(key: str) -> str:
        return "" if key not in t else (" ok" if t[key]["ok"] else " FAIL")

    lines = [
        f"{indent}quality     random play {r['frames']} frames (seed {r['seed']}): "
        f"pops {_fmt(r['pops'])}{mark('pops')}, stutter {r['stutter_s']:.3g} s"
        f"{mark('stutter_s')}, trap {r['trap_s']:.3g} s{mark('trap_s')}, "
        f"coverage {r['coverage'] * 100:.1f}%{mark('coverage')}, "
        f"ghosting {r['ghosting'] * 100:.2f}%{mark('ghosting')}",
    ]
    s = report.get("steering")
    if s:
        p90 = "-" if s["p90_s"] is None else f"{s['p90_s']:.2f} s"
        ex = "-" if s["p90_excess_s"] is None else f"{s['p90_excess_s']:.2f} s"
        lines.append(f"{indent}steering    {s['reached']}/{s['pairs']} clip pairs reached "
                     f"within {s['window_s']:g} s{mark('steering_reached')}; p90 {p90}, "
                     f"p90 over shortest+blend {ex}{mark('steer_excess_s')}")
    for line in report["failures"][:8]:
        lines.append(f"{indent}  not met: {line}")
    if len(report["failures"]) > 8:
        lines.append(f"{indent}  ... {len(report['failures']) - 8} more")
    return "\n".join(lines)

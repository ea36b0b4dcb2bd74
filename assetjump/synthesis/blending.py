"""Blending at jumps, in weight space (the paper's 2.3 and 2.3.1).

A jump ``e -> j`` (frame ``e`` is shown, then the motion continues at ``j`` instead of
``e + 1``) is softened over ``b`` output frames, with ``alpha_t = t / (b + 1)`` for
``t = 1 .. b``:

``freeze`` (the paper, eq. 9-10)
    ``b`` frames are *inserted* between ``e`` and ``j`` with weights
    ``(1 - alpha_t) w_e + alpha_t w_j``; the motion stops while it blends.
``crossfade`` (default)
    No frames are inserted: the new stream plays ``j, j+1, ..., j+b-1`` while the old one
    would have played ``e+1, ..., e+b``, and the output is
    ``(1 - alpha_t) w_old(t) + alpha_t w_(j+t-1)`` with
    ``old(t) = e + min(t, navail(e))`` (the old stream holds its last frame when it runs out
    of natural successors). The first pure frame after the blend is ``j + b``.

Blend lengths are fixed per jump before playing: a constant ``b`` or, with ``"auto"``
(2.3.1), ``b = clamp(ceil(d / s), 1, max_blend)`` where ``s`` is the mean distance between
naturally consecutive frames and ``d`` the distance the blend has to cover:
``||w_e - w_j||`` for freeze (as in the paper) and ``||w_x - w_j||`` with
``x = e + min(1, navail(e))`` for crossfade (the frame the old stream would show next, so
the actual discontinuity); if ``s == 0`` (no natural motion at all) ``b = max_blend`` when
``d > 0`` else 1. In crossfade mode ``b`` is further capped by ``navail(j)`` so
the new stream can play the blend without jumping. Distances are computed in float64 as
``sqrt(sum_k (w[x, k] - w[j, k])**2)`` with the sum taken in component order, and ``s`` as
the sequential float64 sum of the natural-step distances in frame order divided by their
count, so other implementations get identical integers.

Additions to the paper's skeleton (issue 19, measured by :mod:`assetjump.synthesis.quality`)
---------------------------------------------------------------------------------------------
*Old stream past its end* (crossfade): where the old stream has no natural successor left
(``t > n = navail(e)``) it no longer holds its last frame; it goes on with the new stream's
motion, offset: ``old(t) = w_(e+n) + w_(j+t-1) - w_a`` with the *anchor*
``a = j + n - 1`` (``n >= 1``), else ``a = j - 1`` when ``j - 1 -> j`` is a natural step,
else ``a = j``. Holding made every jump out of a clip's last frame (a looping clip's
wrap-around included) blend a still pose with a moving one: 4-9 % of the output of the
shared Punk/Matt clips ghosted (two poses further apart than the largest natural step).
Weights are ``(1 - alpha) ((w_old + w_new) - w_a) + alpha w_new`` in float64 in that order.

*Far jumps hold and ease* (crossfade, constant ``blend > 0``): with ``top`` the largest
natural-step distance and the jump's discontinuity ``d`` (:func:`jump_distances`:
``||w_(e+1) - w_j||`` when ``n = navail(e) >= 1``, else ``||w_e - w_a||`` with the landing
anchor ``a`` below), a jump with ``d > top``, or whose crossfade would blend streams
drifting further apart (:func:`holds`), is a *hold*: like freeze, ``b`` frames are
inserted between ``e`` and ``j``, both poses held, with the eased fraction
``alpha_t = x^2 (3 - 2 x)``, ``x = t / (b + 1)`` (computed ``x * x * (3 - 2 * x)``), over
``b = min(max(blend, ceil(HOLD_SPREAD * D / top) - 1), max(2 far_cap, max_blend, blend))``
frames with ``D = ||w_e - w_j||`` and ``far_cap`` the frame rate rounded half up (at most
``HOLD_SECONDS`` = 2 s: a one-second cap left the return of clips that travel, RiggedFigure's
walk across the scene and InterpolationTest's rotation, at 1.39-1.76x); the walk goes on
at ``j``. The eased fraction's steepest step is at most 1.5 times
the linear one, so ``HOLD_SPREAD = 1.2`` keeps every step within ``1.25 top``; it starts
and ends at rest. A crossfade cannot leave the end of a one-shot clip (a collapse, a
jump) for its start without either a cut (a pop) or a long blend of two moving streams:
Punk "Death" 55 %, Matt "Jump" 83 % of the output ghosted with the long crossfade blends of
the previous rule (``ceil(4 d / top) - 1`` frames of two moving streams), 1.5-2x pops
without them (Punk "Run" 1.54, RiggedSimple.usdz 1.97). A hold shows one pose easing into
another, a single mesh in motion; :mod:`.quality` counts ghosting only where two *moving*
streams blend (the mesh analogue of a video crossfade's double image).
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "BLEND_MODES", "HOLD_SECONDS", "HOLD_SPREAD", "alpha", "assemble", "blend_lengths",
    "blend_weights", "distances", "ease", "holds", "jump_distances", "landing_anchor",
    "natural_steps", "old_weights",
]

BLEND_MODES = ("crossfade", "freeze")
#: frames per unit of pose distance (in ``top``) of a hold (see the module docstring)
HOLD_SPREAD = 1.2
#: longest hold, in seconds (times ``far_cap``, the frame rate rounded half up)
HOLD_SECONDS = 2


def distances(w64: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Euclidean distances ``||w[a] - w[b]||`` summed in component order.

    Parameters
    ----------
    w64 : ndarray of float64, shape (l, c)
    a, b : ndarray of int, shape (n,)

    Returns
    -------
    ndarray of float64, shape (n,)
    """
    acc = np.zeros(np.asarray(a).shape[0], np.float64)
    for k in range(w64.shape[1]):  # fixed summation order, reproducible elsewhere
        d = w64[a, k] - w64[b, k]
        acc += d * d
    return np.sqrt(acc)


def natural_steps(w64: np.ndarray, natural: np.ndarray) -> tuple[float, float]:
    """Mean distance ``s`` and largest distance of natural steps ``f -> f+1``
    (``natural[f]`` True); (0.0, 0.0) when there are none."""
    src = np.flatnonzero(natural)
    if src.size == 0:
        return 0.0, 0.0
    d = distances(w64, src + 1, src)
    return float(np.cumsum(d)[-1] / src.size), float(d.max())


def landing_anchor(dst: np.ndarray, natural: np.ndarray) -> np.ndarray:
    """``j - 1`` where ``j - 1 -> j`` is a natural step, else ``j`` (int64, shape of dst)."""
    dst = np.asarray(dst, np.int64)
    prev = np.maximum(dst - 1, 0)
    return np.where((dst >= 1) & natural[prev], prev, dst)


def jump_distances(w64: np.ndarray, navail: np.ndarray, natural: np.ndarray, src: np.ndarray,
                   dst: np.ndarray) -> np.ndarray:
    """Discontinuity of each jump ``src[i] -> dst[i]``, float64 shape (n,).

    ``||w_(e+1) - w_j||`` where ``navail(e) >= 1``, else ``||w_e - w_a||`` with ``a`` the
    :func:`landing_anchor` of ``j`` (what the viewer sees change at the jump).
    """
    src = np.asarray(src, np.int64)
    dst = np.asarray(dst, np.int64)
    n = navail[src]
    return distances(w64, np.where(n >= 1, src + 1, src),
                     np.where(n >= 1, dst, landing_anchor(dst, natural)))


def holds(w64: np.ndarray, navail: np.ndarray, src: np.ndarray, dst: np.ndarray,
          blend: int | str, mode: str, *, top: float = 0.0,
          natural: np.ndarray | None = None) -> np.ndarray:
    """Which jumps ``src[i] -> dst[i]`` hold and ease (module docstring), bool shape (n,).

    Only crossfade with a constant ``blend > 0``, ``top > 0`` and ``natural`` given
    (random play and steering; loops never hold). A jump holds when its discontinuity
    (:func:`jump_distances`) exceeds ``top``, or when its crossfade of
    ``b = min(blend, navail(j))`` frames would blend two streams further apart than
    ``top * (b + 1) / 4`` at some ``t = 1 .. b``: the gap ``||w_(j+t-1) - w_(e+t)||`` while
    the old stream has frames (``t <= n = navail(e)``), then ``||w_a - w_(e+n)||`` (the
    anchor ``a``, see "old stream past its end"). A crossfade's step is at most the natural
    one plus ``1 / (b + 1)`` of the gap, so crossfades that pass keep pops <= 1.25 and show
    no two moving poses further apart than ``top``; streams that drift apart during the
    blend (ending_in_pose: 1.42x) hold instead.
    """
    src = np.asarray(src, np.int64)
    dst = np.asarray(dst, np.int64)
    if mode != "crossfade" or blend == "auto" or int(blend) <= 0 or top <= 0 \
            or natural is None or src.size == 0:
        return np.zeros(src.shape, bool)
    far = jump_distances(w64, navail, natural, src, dst) > top
    b = np.minimum(int(blend), navail[dst])
    ne = navail[src]
    # the anchor matters where t > ne, so only within the blend (clipped elsewhere)
    anchor = np.where(ne >= 1, np.minimum(dst + ne - 1, w64.shape[0] - 1),
                      landing_anchor(dst, natural))
    past = distances(w64, anchor, src + ne)
    for t in range(1, int(blend) + 1):
        live = t <= b
        if not live.any():
            break
        inside = t <= ne
        g = np.where(inside, distances(w64, np.where(live, dst + t - 1, dst),
                                       np.where(inside, src + t, src)), past)
        far |= live & (g * 4.0 > top * (b + 1))
    return far


def ease(x: np.ndarray) -> np.ndarray:
    """The hold's eased fraction ``x * x * (3 - 2 x)`` in float64."""
    x = np.asarray(x, np.float64)
    return x * x * (3.0 - 2.0 * x)


def blend_lengths(w64: np.ndarray, navail: np.ndarray, step: float, src: np.ndarray,
                  dst: np.ndarray, blend: int | str, mode: str, max_blend: int, *,
                  top: float = 0.0, far_cap: int = 0,
                  natural: np.ndarray | None = None,
                  hold: np.ndarray | None = None) -> np.ndarray:
    """Blend length of each jump ``src[i] -> dst[i]``, int64 shape (n,).

    See the module docstring for the rule; ``blend`` is an int >= 0 or ``"auto"``. With
    ``top > 0`` and ``natural`` (bool, shape (l,)) far crossfade jumps are holds
    (:func:`holds`) with their own length (random play; loops keep the constant).
    ``hold`` (bool, shape (n,)): the caller's :func:`holds` of the same jumps, when it
    needs them too (they are computed here otherwise).
    """
    src = np.asarray(src, np.int64)
    dst = np.asarray(dst, np.int64)
    if blend == "auto":
        x = src if mode == "freeze" else src + np.minimum(1, navail[src])
        d = distances(w64, x, dst)
        if step > 0:
            b = np.ceil(d / step)
        else:
            b = np.where(d > 0, max_blend, 1).astype(np.float64)
        b = np.clip(b, 1, max_blend).astype(np.int64)
    else:
        b = np.full(src.shape, int(blend), np.int64)
    if hold is None:
        hold = holds(w64, navail, src, dst, blend, mode, top=top, natural=natural)
    if mode == "crossfade":
        b = np.minimum(b, navail[dst])
    if hold.any():
        pose = distances(w64, src[hold], dst[hold])
        need = np.ceil(HOLD_SPREAD * pose / top) - 1
        cap = max(HOLD_SECONDS * int(far_cap), int(max_blend), int(blend))
        b[hold] = np.minimum(np.maximum(need, int(blend)), cap).astype(np.int64)
    return b


def alpha(t: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Blend fractions ``t / (b + 1)`` in float64."""
    return np.asarray(t, np.float64) / (np.asarray(b, np.float64) + 1.0)


def assemble(o_first: int, o_end: int, anchor_frame: int,
             jumps: np.ndarray, freeze: bool, navail: np.ndarray,
             natural: np.ndarray | None = None
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Per-output-frame blend description of a stretch of generated output.

    Parameters
    ----------
    o_first, o_end : int
        Output index range ``[o_first, o_end)``; output ``o_first`` shows ``anchor_frame``
        and everything up to the first jump follows it naturally.
    jumps : ndarray of float64, shape (n_jumps, >= 4)
        Rows ``(start, e, j, b, cost, hold)`` in output order (``cost``, ``hold`` optional);
        ``start`` is the output index of the jump's first blend frame; ``hold`` 1 for a
        hold (inserted frames, both poses held, eased fraction) in crossfade mode.
    freeze : bool
        Freeze mode (blend frames inserted) instead of crossfade.
    navail : ndarray of int64, shape (l,)
        Natural successors available from each frame (for the crossfade's old stream).
    natural : ndarray of bool, shape (l,), optional
        Crossfade only: continue an old stream past its end (module docstring); without
        it the old stream holds its last frame (loops).

    Returns
    -------
    new : ndarray of int64, shape (n,)
        The frame of the new stream (the path frame; in freeze blends the target ``j``).
    old : ndarray of int64, shape (n,)
        The old stream's frame inside a blend, else -1.
    alpha : ndarray of float64, shape (n,)
        Weight of ``new`` inside a blend (``(1 - alpha) w_old + alpha w_new``), else 1.
    anchor : ndarray of int64, shape (n,)
        Where the old stream ran out: the anchor ``a`` of its offset continuation, else -1.
    """
    n = o_end - o_first
    arr = np.asarray(jumps, np.float64).reshape(-1, np.asarray(jumps).shape[-1] or 5)
    p, e, j, b = (arr[:, i].astype(np.int64) for i in range(4))
    still = np.ones(p.shape, bool) if freeze else (
        arr[:, 5] > 0 if arr.shape[1] > 5 else np.zeros(p.shape, bool))
    seg_out = np.concatenate([[o_first], np.where(still, p + b, p)])
    seg_frame = np.concatenate([[anchor_frame], j])
    lens = np.diff(np.concatenate([seg_out, [o_end]]))
    lens = np.maximum(lens, 0)
    pos = np.arange(o_first, o_first + int(lens.sum()), dtype=np.int64)
    new = np.repeat(seg_frame - seg_out, lens) + pos
    new = new[:n] if new.shape[0] >= n else np.concatenate([new, np.full(n - new.shape[0], -1)])
    old = np.full(n, -1, np.int64)
    anc = np.full(n, -1, np.int64)
    alp = np.ones(n, np.float64)
    if b.size and int(b.sum()):
        t = np.arange(int(b.sum()), dtype=np.int64) - np.repeat(np.cumsum(b) - b, b) + 1
        bp = np.repeat(p, b) + t - 1 - o_first
        bb = np.repeat(b, b)
        be = np.repeat(e, b)
        bj = np.repeat(j, b)
        bs = np.repeat(still, b)
        keep = (bp >= 0) & (bp < n)
        bp, t, bb, be, bj, bs = bp[keep], t[keep], bb[keep], be[keep], bj[keep], bs[keep]
        a_lin = alpha(t, bb)
        alp[bp] = a_lin if freeze else np.where(bs, ease(a_lin), a_lin)
        # held blends (freeze, holds): both poses still; crossfade: both streams move
        ne = navail[be]
        old[bp] = np.where(bs, be, be + np.minimum(t, ne))
        new[bp] = np.where(bs, bj, new[bp])
        if natural is not None and not freeze:
            a = np.where(ne >= 1, bj + ne - 1, landing_anchor(bj, natural))
            anc[bp] = np.where((t > ne) & ~bs, a, -1)
    return new, old, alp, anc


def old_weights(w64: np.ndarray, new: np.ndarray, old: np.ndarray,
                anchor: np.ndarray | None) -> np.ndarray:
    """The old stream's weights of blend frames, float64 shape (n, c).

    ``(w_old + w_new) - w_anchor`` where ``anchor >= 0`` (an old stream past its end),
    else ``w_old``; ``new``, ``old``, ``anchor`` int shape (n,) with ``old >= 0``.
    """
    out = np.take(w64, old, axis=0)
    if anchor is not None:
        past = np.flatnonzero(anchor >= 0)
        if past.size:
            out[past] += np.take(w64, new[past], axis=0)
            out[past] -= np.take(w64, anchor[past], axis=0)
    return out


def blend_weights(w64: np.ndarray, new: np.ndarray, old: np.ndarray,
                  alp: np.ndarray, anchor: np.ndarray | None = None) -> np.ndarray:
    """Output weights from :func:`assemble`'s description, float32 shape (n, c).

    Blended rows are computed in float64 and rounded once to float32.
    """
    w32 = w64.astype(np.float32)  # exact: w64 holds float32 values
    out = np.take(w32, np.maximum(new, 0), axis=0)
    inside = np.flatnonzero(old >= 0)
    if inside.size:
        a = alp[inside, None]
        mix = (1.0 - a) * old_weights(w64, new[inside], old[inside],
                                      None if anchor is None else anchor[inside])
        mix += a * np.take(w64, new[inside], axis=0)
        out[inside] = mix
    return out


def _check_blend(blend: object) -> int | str:
    from ..errors import SynthesisError

    if blend == "auto":
        return "auto"
    if isinstance(blend, bool) or not isinstance(blend, (int, np.integer)) or int(blend) < 0:
        raise SynthesisError(f"blend: expected an int >= 0 or 'auto', got {blend!r}")
    return int(blend)

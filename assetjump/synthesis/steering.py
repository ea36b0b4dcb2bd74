"""Steering: a schedule of target clips or frame ranges over time (the paper's "control").

A schedule is a list of segments ``(target, frames)``: "walk for 200 frames, then run for
100, then idle". During a segment whose target frame set is ``G``:

* a frame inside ``G`` plays randomly *within* ``G``: its row keeps only the entries whose
  target lies in ``G`` (the walk's rules then apply unchanged; ratios need no
  renormalisation);
* any other frame (outside ``G``, or inside with no entry staying in ``G``) takes the next
  hop of a lowest-cost path to ``G``: the entry ``j`` minimising
  ``(max(cost(f, j), 0) + STEP) + togo(j)`` (first in index order on ties), where ``togo``
  is the cost-to-go to ``G`` from Dijkstra over the kept component with edge weights
  ``max(cost, 0) + STEP``. Its row has that single entry. ``STEP = 0.5`` (in cost units)
  charges every move for the time it takes: without it, zero-cost natural play makes the
  "cheapest" path wander through whole clips to a slightly cheaper jump (measured on the
  Fox asset: up to 95 frames to reach "Walk" with ``STEP = 0``, at most 30 with 0.25). 0.25
  left the 90th percentile of time-to-target on the 24-clip Punk 1.16 s above the shortest
  path plus the blend (0.43 s with 0.5; issue 19 asks for at most 1 s).

  Addition (issue 19): the graph follows the walk, not the jump map. A crossfade jump
  ``f -> j`` with blend ``b`` emits ``j .. j + b`` and continues at ``j + b``, so its edge
  lands at ``L = j + b`` (freeze and holds: ``L = j``), or at the first goal frame
  ``max(j, lo)`` when the blend already shows the target ``[lo, hi)``, and costs
  ``max(cost, 0) + STEP * (L - j + 1)`` (one STEP per emitted frame; a natural step is the
  jump-free case ``L = j = f + 1``).
  A hop is the entry minimising ``(max(cost, 0) + STEP * (L - j + 1)) + togo(L)``. Planning
  to ``j`` while the walk went on from ``j + b`` made hops chase each other in cycles: 78 of
  the 380 clip pairs of the shared Matt character (and 22 of Punk's 552) never reached their
  target in 10 s although the shortest path was under a second. Where a frame reaches ``G``
  only through a jump's own target (the blend skips the frame the route needs), the jump
  also counts as stopping at ``j`` with ``DETOUR`` added, so a reachable target stays
  reachable: the score of an entry is ``min(weight + togo(L), (max(cost, 0) + STEP + DETOUR)
  + togo(j))`` (the second term only where ``L != j``), over a graph holding both edges.

Costs are :func:`assetjump.synthesis.walk.transition_cost_matrix`. Paths stay inside the
kept component, so the walk never meets a dead end; a target with no frame in the kept
component is an error naming it. Segment switches happen at the walk's free positions
(blends always finish), so a target is reached within its window when the window is
longer than the path to it (``Sequence.options["schedule_reached"]`` records where).
"""

from __future__ import annotations

import logging
import re
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..analysis.result import Analysis
from ..errors import SynthesisError

log = logging.getLogger("assetjump.synthesis")

__all__ = ["DETOUR", "STEP", "Segment", "cost_to_go", "landings", "parse_schedule", "reached",
           "schedule_tables"]

STEP = 0.5
#: extra cost of planning a jump as if the walk stopped at its target (see the docstring)
DETOUR = 1.0e6

_RANGE = re.compile(r"^\s*(\d+)\s*-\s*(\d+)\s*$")


@dataclass(frozen=True)
class Segment:
    """One scheduled segment: ``frames`` output frames (None: the rest) aiming at
    the input frames ``[start, stop)`` of ``name``'s range(s)."""

    name: str
    frames: int | None
    target: tuple[int, ...]


def _target(analysis: Analysis, spec: Any) -> tuple[str, tuple[int, ...]]:
    l = analysis.n_frames
    if isinstance(spec, str):
        for clip in analysis.clip_ranges():
            if clip.name == spec:
                return spec, tuple(range(clip.start, clip.stop))
        mt = _RANGE.match(spec)
        if mt:
            spec = (int(mt.group(1)), int(mt.group(2)))
        else:
            names = [c.name for c in analysis.clip_ranges()]
            raise SynthesisError(f"schedule: no clip named {spec!r} (clips: {names}; or give "
                                 f"a frame range 'start-stop')")
    if isinstance(spec, (tuple, list)) and len(spec) == 2:
        try:
            a, b = int(spec[0]), int(spec[1])
        except (TypeError, ValueError):
            raise SynthesisError(f"schedule: bad frame range {spec!r}") from None
        if not 0 <= a < b <= l:
            raise SynthesisError(f"schedule: frame range {a}-{b} outside [0, {l}]")
        return f"{a}-{b}", tuple(range(a, b))
    raise SynthesisError(f"schedule: expected a clip name or a (start, stop) range, got {spec!r}")


def parse_schedule(analysis: Analysis, schedule: Any) -> list[Segment]:
    """Segments from ``"walk:200,run:100,idle"`` or ``[("walk", 200), ((10, 50), 100)]``.

    Every segment needs a frame count except the last, which then lasts to the end.
    """
    items: list[tuple[Any, Any]] = []
    if isinstance(schedule, str):
        for part in schedule.split(","):
            part = part.strip()
            if not part:
                continue
            name, sep, count = part.rpartition(":")
            items.append((name, count) if sep else (count, None))
    else:
        try:
            for entry in schedule:
                if isinstance(entry, str):
                    items.append((entry, None))
                else:
                    tgt, cnt = entry
                    items.append((tgt, cnt))
        except (TypeError, ValueError):
            raise SynthesisError(f"schedule: expected (target, frames) pairs, got "
                                 f"{schedule!r}") from None
    if not items:
        raise SynthesisError("schedule: empty")
    segs = []
    seen: dict[Any, tuple[str, tuple[int, ...]]] = {}
    for i, (tgt, cnt) in enumerate(items):
        key = tuple(tgt) if isinstance(tgt, list) else tgt
        try:
            name, frames = seen[key]
        except (KeyError, TypeError):
            name, frames = _target(analysis, tgt)
            try:
                seen[key] = (name, frames)
            except TypeError:  # an unhashable spec: resolved every time
                pass
        if cnt is None or cnt == "":
            if i != len(items) - 1:
                raise SynthesisError(f"schedule: segment {name!r} needs a frame count")
            n = None
        else:
            try:
                n = int(cnt)
            except (TypeError, ValueError):
                raise SynthesisError(f"schedule: bad frame count {cnt!r} for {name!r}") from None
            if n < 1:
                raise SynthesisError(f"schedule: frame count of {name!r} must be >= 1")
        segs.append(Segment(name, n, frames))
    return segs


def landings(base: Any, goal_range: tuple[int, int], blend: Any, mode: str,
             max_blend: int) -> tuple[np.ndarray, np.ndarray]:
    """Where each kept entry of the jump map leaves the walk, and its edge weight.

    Returns
    -------
    landing : ndarray of int64, shape (nnz,)
        ``L`` of every entry of ``base`` (CSR order), see the module docstring.
    weight : ndarray of float64, shape (nnz,)
        ``max(cost, 0) + STEP * (L - j + 1)``.
    """
    from . import blending

    rows = base.entry_rows
    j = base.indices
    nat = (j == rows + 1) & base.natural[rows]
    b = np.zeros(j.shape[0], np.int64)
    jump = np.flatnonzero(~nat)
    if mode != "freeze":
        hold = blending.holds(base.w64, base.navail, rows[jump], j[jump], blend, mode,
                              top=base.top, natural=base.natural)
        b[jump] = blending.blend_lengths(base.w64, base.navail, base.step, rows[jump], j[jump],
                                         blend, mode, max_blend, top=base.top,
                                         far_cap=base.far_cap, natural=base.natural,
                                         hold=hold)
        b[jump[hold]] = 0  # a hold goes on at its target, as freeze does
    lo, hi = goal_range
    first = np.maximum(j, lo)
    land = np.where((first <= j + b) & (first < hi), first, j + b)
    weight = np.maximum(base.costs, 0.0) + STEP * (land - j + 1)
    return land, weight


def _detour(base: Any, landing: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Entries whose landing is not their target, and their stop-at-target weight."""
    ex = np.flatnonzero(landing != base.indices)
    return ex, (np.maximum(base.costs[ex], 0.0) + STEP) + DETOUR


def cost_to_go(base: Any, goal: np.ndarray, landing: np.ndarray | None = None,
               weight: np.ndarray | None = None) -> np.ndarray:
    """Lowest path cost from every frame to the set ``goal`` (inf when unreachable).

    ``landing``/``weight`` (from :func:`landings`) give each entry's edge, plus the detour
    edges of the module docstring; default: the jump map's own edges with
    ``max(cost, 0) + STEP``.

    Returns
    -------
    ndarray of float64, shape (l,)
    """
    from scipy import sparse
    from scipy.sparse import csgraph

    l = base.l
    if landing is None or weight is None:
        w = np.maximum(base.costs, 0.0) + STEP
        g = sparse.csr_matrix((w, base.indices, base.indptr), shape=(l, l))
    else:
        rows = base.entry_rows
        ex, plain = _detour(base, landing)
        r = np.concatenate([rows, rows[ex]])
        c = np.concatenate([landing, base.indices[ex]])
        w = np.concatenate([weight, plain])
        # parallel edges keep their lightest weight (a CSR built from pairs would sum them)
        order = np.lexsort((w, c, r))
        r, c, w = r[order], c[order], w[order]
        first = np.ones(r.shape[0], bool)
        first[1:] = (r[1:] != r[:-1]) | (c[1:] != c[:-1])
        g = sparse.csr_matrix((w[first], (r[first], c[first])), shape=(l, l))
    d = csgraph.dijkstra(g.T.tocsr(), directed=True, indices=np.asarray(goal, np.int64),
                         min_only=True)
    return np.asarray(d, np.float64)


def target_table(base: Any, name: str, target: tuple[int, ...], blend: Any, mode: str,
                 max_blend: int) -> Any:
    """The walk :class:`~assetjump.synthesis.walk.Table` steering into ``target`` (cached)."""
    from .walk import build_table

    key = ("target", target, blend, mode, max_blend)
    got = base.tables.get(key)
    if got is not None:
        return got
    l = base.l
    in_g = np.zeros(l, bool)
    in_g[list(target)] = True
    goal = np.flatnonzero(in_g & base.keep)
    if goal.size == 0:
        raise SynthesisError(f"schedule: target {name!r} cannot be reached (none of its frames "
                             f"is in the kept component of the jump map)")
    land, weight = landings(base, (min(target), max(target) + 1), blend, mode, max_blend)
    togo = cost_to_go(base, goal, land, weight)
    ex, plain = _detour(base, land)
    entry_score = weight + togo[land]
    entry_score[ex] = np.minimum(entry_score[ex], plain + togo[base.indices[ex]])
    tg_rows: list[Any] = [None] * l
    pr_rows: list[Any] = [None] * l
    rows = base.entry_rows
    # per row the lowest score, first in index order on ties (one sort for all rows)
    order = np.lexsort((np.arange(rows.shape[0]), entry_score, rows))
    stays = in_g[rows] & in_g[base.indices]
    n_stay = np.bincount(rows[stays], minlength=l)
    for f in base.kept_frames().tolist():
        a, b = int(base.indptr[f]), int(base.indptr[f + 1])
        if in_g[f] and n_stay[f]:
            st = stays[a:b]
            tg_rows[f], pr_rows[f] = base.indices[a:b][st], base.probs[a:b][st]
            continue
        h = int(order[a]) if b > a else -1
        if h < 0 or not np.isfinite(entry_score[h]):
            raise SynthesisError(f"schedule: target {name!r} cannot be reached from frame {f}")
        tg_rows[f], pr_rows[f] = base.indices[h:h + 1], np.ones(1)
    got = build_table(base, tg_rows, pr_rows, blend, mode, max_blend)
    base.tables[key] = got
    return got


def schedule_tables(base: Any, segs: list[Segment], blend: Any, mode: str,
                    max_blend: int) -> tuple[list[Any], list[float], np.ndarray]:
    """Per-segment tables, segment end bounds (output indices; last inf), first target."""
    tables, bounds = [], []
    by_name: dict[str, Any] = {}
    at = 0
    for i, seg in enumerate(segs):
        if seg.name not in by_name:
            by_name[seg.name] = target_table(base, seg.name, seg.target, blend, mode,
                                             max_blend)
        tables.append(by_name[seg.name])
        if seg.frames is None or i == len(segs) - 1:
            bounds.append(float("inf"))
        else:
            at += seg.frames
            bounds.append(float(at))
    first = np.array([f for f in segs[0].target if base.keep[f]], np.int64)
    return tables, bounds, first


def reached(analysis: Analysis, schedule: list[list[Any]], path: np.ndarray) -> list[Any]:
    """Where each scheduled segment's target is first shown inside its window.

    Returns a JSON-able list ``[{"target", "start", "stop", "reached_at"}]`` (None when it
    was not reached); logs a warning for a window the output covers that misses its target.
    """
    n = int(path.shape[0])
    ranges: dict[str, tuple[int, int]] = {}
    names, starts, stops, los, his = [], [], [], [], []
    at = 0
    for name, frames in schedule:
        if at >= n:
            break
        stop = n if frames is None else min(n, at + int(frames))
        if name not in ranges:  # targets are contiguous: clips or start-stop ranges
            _, tgt = _target(analysis, name)
            ranges[name] = (tgt[0], tgt[-1] + 1)
        lo, hi = ranges[name]
        names.append(name)
        starts.append(at)
        stops.append(stop)
        los.append(lo)
        his.append(hi)
        at = stop
    out: list[Any] = []
    if not names:
        return out
    st = np.array(starts, np.int64)
    lens = np.array(stops, np.int64) - st
    seg = np.repeat(np.arange(st.size), lens)
    window = path[:int(lens.sum())]
    inside = (window >= np.array(los)[seg]) & (window < np.array(his)[seg])
    pos = np.where(inside, np.arange(window.size), n)
    first = np.minimum.reduceat(pos, st)
    for i, name in enumerate(names):
        hit = int(first[i]) if first[i] < stops[i] else None
        if hit is None:
            log.warning("schedule: target %r not reached in output frames [%d, %d)", name,
                        starts[i], stops[i])
        out.append({"target": name, "start": starts[i], "stop": stops[i], "reached_at": hit})
    return out

"""Random play over the jump map: the walk, its tables and its exact, portable definition.

This docstring is the specification other implementations (the web player) follow to
reproduce a path bit for bit from the same analysis, seed and options.

Preparation (once per analysis and options)
-------------------------------------------
1. *Kept component* ``K``: the largest strongly connected component of the jump map's
   graph (ties: the one holding the lowest frame). Entries leading out of ``K`` are dropped;
   the walk never leaves ``K`` and never meets a dead end.
2. Each row ``f`` of ``K`` lists its entries ``(j, P[f, j])`` in increasing ``j`` (CSR
   order). The entry ``j = f + 1`` is the *natural successor* when ``f + 1`` lies in the same
   clip as ``f``; its probability is ``a_f`` (0 when absent). The other entries are the
   *jumps* ``J_f`` with probabilities ``q``; ``C_f`` is their float64 cumulative sum taken
   sequentially in index order and ``T_f`` its last value (0 when there are none).
3. ``p_f = a_f / (a_f + T_f)`` if ``a_f > 0`` else 0 (so ``p_f == 1.0`` exactly when a row
   has no jumps).
4. Survival table, window ``W = 64``: ``S_f(0) = 1``, ``S_f(k) = S_f(k-1) * p_(f+k-1)`` in
   float64 for ``k = 1 .. W`` (``p`` is 0 for frames without a natural successor).
5. ``navail(f)``: number of natural steps available from ``f`` (0 without a natural
   successor, else ``1 + navail(f + 1)``). Blend lengths and holds per jump entry: see
   :mod:`assetjump.synthesis.blending` (:func:`~assetjump.synthesis.blending.blend_lengths`,
   :func:`~assetjump.synthesis.blending.holds`). Costs per entry: :func:`transition_cost_matrix`.

The walk (``m`` = history length, uniforms ``u`` drawn one at a time from the stream of
:mod:`assetjump.synthesis._rng`)
-------------------------------------------------------------------------------------
Output frame 0 shows the start frame. Then, at a *free position* at frame ``f``:

a. Draw ``v``. ``k = #{i in 1..W : S_f(i) > v}`` natural steps are taken: frames
   ``f+1 .. f+k`` are emitted. If ``k == W`` this is a new free position at ``f + W``.
   (Steps are Bernoulli(p) each; drawing the run length at once is what makes the walk
   fast, see below.) With ``o`` frames emitted so far and the current schedule segment
   ending at output ``B``: if ``k >= B - o`` only ``B - o`` frames are emitted and a free
   position follows at the last of them, under the next segment's tables; the rest of that
   draw (including a jump it would have ended with) is discarded.
b. Otherwise frame ``e = f + k`` jumps. Its history ``H`` is the last ``m`` emitted path
   frames up to and including ``e`` (blend frames inserted by freeze mode are not path
   frames). The allowed jumps are ``J_e`` minus ``H`` (history restricts jumps only; the
   natural successor is never a jump target).
   - all of ``J_e`` allowed: draw ``u``; the target is the first entry ``i`` with
     ``C_e[i] > u * T_e``;
   - some allowed: the same with ``C'``/``T'``, the sequential float64 cumulative sum of the
     allowed entries' ``q`` in index order;
   - none allowed: the natural successor if ``a_e > 0`` (a natural step, no draw, then a
     free position at ``e + 1``), else the jump with the largest ``q`` (first in index
     order), no draw.
c. A jump ``e -> j`` with blend ``b`` is recorded at output index ``o`` (the number of frames
   emitted so far). Crossfade: frames ``j .. j+b`` are emitted (the first ``b`` blended) and
   the next free position is at ``j + b``. Freeze, and a *hold* in crossfade mode (a far
   jump, :func:`assetjump.synthesis.blending.holds`): ``b`` inserted blend frames and ``j``
   are emitted; the next free position is at ``j``.

Schedules (:mod:`assetjump.synthesis.steering`) swap the per-row tables per segment; the
procedure is the same. Segment switches happen only at free positions.

Additions to the paper's skeleton (issue 19; each documented where it lives, with the
failure it prevents, and measured by :mod:`assetjump.synthesis.quality`): the jump map has
no in-clip skips of 1-3 frames and no in-clip cycles shorter than 0.5 s
(:mod:`assetjump.analysis.deadends`, ``min_jump_gap`` / ``min_cycle_seconds``); far
jumps hold both poses and ease from one to the other over as many frames as their distance
needs, and an old stream past its clip's end goes on with the new stream's motion
(:mod:`assetjump.synthesis.blending`); steering plans
where the walk lands after a blend (:mod:`assetjump.synthesis.steering`).

Why it is fast
--------------
A per-frame Python loop cannot make a million frames in a second. Here Python work happens
once per *jump* (plus once per ``W`` frames of unbroken natural play): the length of a run
of natural successors is drawn with one uniform and one ``bisect`` into the precomputed
survival table (equal in distribution to per-step Bernoulli draws), the jump target with
one uniform and one ``bisect`` into the row's cumulative table, the history test with one
``bisect`` on the row's sorted targets, and blends consume no draws (their frames are
forced). Uniforms come from the vectorised PCG32 in blocks of 65,536. The loop only
records ``(start, e, j, b, cost)`` per jump; paths, blend weights and transitions are then
built with a few vectorised numpy operations per block of 65,536 output frames
(:func:`assetjump.synthesis.blending.assemble`). Measured: a 1,000,000-frame path with
history 3 and blends takes about 0.4 s (``benchmarks/synthesis.py``).
"""

from __future__ import annotations

import logging
import weakref
from bisect import bisect_left, bisect_right
from collections.abc import Iterator
from dataclasses import dataclass, field
from functools import cached_property
from itertools import accumulate, chain
from typing import Any, NamedTuple

import numpy as np

from ..analysis.result import Analysis
from ..errors import SynthesisError
from . import blending
from ._rng import UniformStream, make_stream
from .sequence import TRANSITION_DTYPE, Sequence

log = logging.getLogger("assetjump.synthesis")

__all__ = ["WINDOW", "Frame", "WalkBase", "base_for", "transition_cost_matrix"]

WINDOW = 64

# the defaults of every walk entry point (generate, generate_endless, the quality probe)
DEFAULT_BLEND: int | str = 3
DEFAULT_BLEND_MODE = "crossfade"
DEFAULT_MAX_BLEND = 10
DEFAULT_RNG = "portable"

def transition_cost_matrix(analysis: Analysis) -> Any:
    """Cost of every jump-map entry, CSR float64 with the jump map's sparsity: the
    analysis' stored :attr:`~assetjump.Analysis.transition_costs`."""
    return analysis.transition_costs


@dataclass(eq=False)
class WalkBase:
    """Per-analysis preparation shared by every walk (see the module docstring).

    Attributes
    ----------
    l : int
    keep : ndarray of bool, shape (l,)
        The kept component ``K``.
    indptr, indices : ndarray of int64
        CSR structure of the jump map restricted to ``K`` (sorted indices).
    probs, costs : ndarray of float64
        Probabilities and costs of those entries.
    natural : ndarray of bool, shape (l,)
        ``f -> f+1`` is a natural step inside ``K``.
    navail : ndarray of int64, shape (l,)
    w64 : ndarray of float64, shape (l, c)
    step : float
        Mean natural-step distance ``s``.
    top : float
        Largest natural-step distance (far jumps' blends, :mod:`.blending`).
    far_cap : int
        Longest blend of a far jump: the frame rate rounded half up.
    """

    l: int
    keep: np.ndarray
    indptr: np.ndarray
    indices: np.ndarray
    probs: np.ndarray
    costs: np.ndarray
    natural: np.ndarray
    navail: np.ndarray
    w64: np.ndarray
    step: float
    clip_of: np.ndarray
    top: float = 0.0
    far_cap: int = 0
    tables: dict[Any, Any] = field(default_factory=dict)

    @cached_property
    def entry_rows(self) -> np.ndarray:
        """Source frame (row) of every CSR entry, int64 (nnz,); read only."""
        rows = np.repeat(np.arange(self.l, dtype=np.int64), np.diff(self.indptr))
        rows.setflags(write=False)
        return rows

    def row(self, f: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Targets, probabilities and costs of row ``f``."""
        a, b = int(self.indptr[f]), int(self.indptr[f + 1])
        return self.indices[a:b], self.probs[a:b], self.costs[a:b]

    def kept_frames(self) -> np.ndarray:
        return np.flatnonzero(self.keep)


# a WalkBase must not refer back to its analysis: a value holding its weak key keeps the
# entry (and every table cached on it) alive for the life of the process
_bases: weakref.WeakKeyDictionary[Analysis, WalkBase] = weakref.WeakKeyDictionary()


def _aligned_costs(jm: Any, costs: Any) -> np.ndarray:
    """Cost values aligned with ``jm``'s entries (same sparsity, maybe another order)."""
    c = costs.tocsr(copy=True)
    c.sort_indices()
    if c.shape == jm.shape and np.array_equal(c.indptr, jm.indptr) and np.array_equal(
            c.indices, jm.indices):
        return np.asarray(c.data, np.float64)
    lookup = c.todok()
    rows = np.repeat(np.arange(jm.shape[0]), np.diff(jm.indptr))
    return np.array([float(lookup.get((int(r), int(j)), 0.0))
                     for r, j in zip(rows, jm.indices)], np.float64)


def base_for(analysis: Analysis) -> WalkBase:
    """The (cached) :class:`WalkBase` of an analysis."""
    got = _bases.get(analysis)
    if got is None:
        got = _build_base(analysis)
        _bases[analysis] = got
    return got


def _build_base(analysis: Analysis) -> WalkBase:
    from scipy import sparse
    from scipy.sparse import csgraph

    l = analysis.n_frames
    jm = sparse.csr_matrix(analysis.jump_map, dtype=np.float64, copy=True)
    jm.sum_duplicates()
    jm.sort_indices()
    jm.data[~np.isfinite(jm.data)] = 0.0
    jm.eliminate_zeros()
    cost_all = _aligned_costs(jm, transition_cost_matrix(analysis))
    if jm.nnz == 0:
        raise SynthesisError(f"jump_map of {analysis.name!r} has no transitions")
    n_comp, labels = csgraph.connected_components(jm, directed=True, connection="strong")
    sizes = np.bincount(labels, minlength=n_comp)
    # a single frame is only a component worth keeping if it has a self loop (never)
    if sizes.max() < 2:
        raise SynthesisError(f"jump_map of {analysis.name!r} has no cycle to play")
    # the largest component; among equally large ones, the one holding the lowest frame
    best = int(labels[int(np.flatnonzero(sizes[labels] == sizes.max())[0])])
    keep = labels == best
    rows = np.repeat(np.arange(l), np.diff(jm.indptr))
    ok = keep[rows] & keep[jm.indices]
    dropped = int((keep[rows] & ~keep[jm.indices]).sum())
    if dropped:
        log.debug("%s: %d transitions leave the kept component; not used", analysis.name,
                  dropped)
    rows_k = rows[ok]
    indices = jm.indices[ok].astype(np.int64)
    probs = jm.data[ok].astype(np.float64)
    costs = cost_all[ok]
    indptr = np.concatenate([[0], np.cumsum(np.bincount(rows_k, minlength=l))]).astype(np.int64)

    clip_of = np.full(l, -1, np.int64)
    for ci, clip in enumerate(analysis.clip_ranges()):
        clip_of[clip.start:clip.stop] = ci
    natural = np.zeros(l, bool)
    nat_entry = (indices == rows_k + 1) & (clip_of[rows_k] == clip_of[np.minimum(rows_k + 1,
                                                                                 l - 1)])
    nat_entry &= clip_of[rows_k] >= 0
    natural[rows_k[nat_entry]] = True
    navail = np.zeros(l, np.int64)
    for f in range(l - 2, -1, -1):
        if natural[f]:
            navail[f] = navail[f + 1] + 1
    w64 = analysis.weights.astype(np.float64)
    step, top = blending.natural_steps(w64, natural)
    far_cap = int(np.floor(float(analysis.frame_rate) + 0.5))
    return WalkBase(l, keep, indptr, indices, probs, costs, natural, navail, w64,
                    step, clip_of, top, far_cap)


# -- per-row tables -----------------------------------------------------------------------

@dataclass(eq=False)
class Table:
    """Per-row Python lists the walk indexes (one set per schedule segment)."""

    neg_s: list[Any]      # -S_f(1..W), ascending, or None for frames outside K
    targets: list[Any]    # jump targets J_f (sorted)
    cum: list[Any]        # C_f
    total: list[float]    # T_f
    q: list[Any]          # jump probabilities
    blend: list[Any]      # blend length per jump entry
    cost: list[Any]       # cost per jump entry
    hold: list[Any]       # 1 where the jump holds and eases (blending: far jumps)
    has_nat: list[bool]   # a_f > 0
    target_sets: list[Any]


def build_table(base: WalkBase, row_targets: list[np.ndarray | None],
                row_probs: list[np.ndarray | None], blend: int | str, mode: str,
                max_blend: int) -> Table:
    """Tables from explicit rows (``None`` for frames the walk never visits)."""
    l = base.l
    p = np.zeros(l + WINDOW, np.float64)
    neg_s: list[Any] = [None] * l
    targets: list[Any] = [None] * l
    cum: list[Any] = [None] * l
    total = [0.0] * l
    q: list[Any] = [None] * l
    has_nat = [False] * l
    sets: list[Any] = [None] * l
    # every row at once: numpy per table, Python only for the per-row lists
    rows_f = [f for f in range(l) if row_targets[f] is not None and row_probs[f] is not None]
    tg_all = np.concatenate([np.asarray(row_targets[f], np.int64) for f in rows_f]
                            or [np.zeros(0, np.int64)])
    pr_all = np.concatenate([np.asarray(row_probs[f], np.float64) for f in rows_f]
                            or [np.zeros(0)])
    r_all = np.repeat(np.asarray(rows_f, np.int64),
                      [len(row_targets[f]) for f in rows_f])  # type: ignore[arg-type]
    nat = (tg_all == r_all + 1) & base.natural[r_all]
    a_row = np.zeros(l, np.float64)
    np.add.at(a_row, r_all[nat], pr_all[nat])
    src, dst = r_all[~nat], tg_all[~nat]
    jt_list, jq_list = dst.tolist(), pr_all[~nat].tolist()
    ends = np.cumsum(np.bincount(src, minlength=l)).tolist()
    a_list = a_row.tolist()
    for f in rows_f:
        lo, hi = (ends[f - 1] if f else 0), ends[f]
        jq = jq_list[lo:hi]
        c = list(accumulate(jq))
        t = c[-1] if c else 0.0
        a = a_list[f]
        targets[f] = jt_list[lo:hi]
        sets[f] = frozenset(targets[f])
        cum[f] = c
        total[f] = t
        q[f] = jq
        has_nat[f] = a > 0
        p[f] = a / (a + t) if a > 0 else 0.0
    s = np.ones(l, np.float64)
    cols = np.empty((l, WINDOW), np.float64)
    for k in range(WINDOW):
        s = s * p[k:k + l]
        cols[:, k] = s
    neg = (-cols).tolist()
    hd = blending.holds(base.w64, base.navail, src, dst, blend, mode, top=base.top,
                        natural=base.natural)
    bl = blending.blend_lengths(base.w64, base.navail, base.step, src, dst, blend, mode,
                                max_blend, top=base.top, far_cap=base.far_cap,
                                natural=base.natural, hold=hd)
    co = _entry_costs(base, src, dst)
    blend_rows: list[Any] = [None] * l
    cost_rows: list[Any] = [None] * l
    hold_rows: list[Any] = [None] * l
    at = 0
    for f in range(l):
        if targets[f] is None:
            continue
        neg_s[f] = neg[f]
        n = len(targets[f])
        blend_rows[f] = bl[at:at + n].tolist()
        cost_rows[f] = co[at:at + n].tolist()
        hold_rows[f] = hd[at:at + n].astype(int).tolist()
        at += n
    return Table(neg_s, targets, cum, total, q, blend_rows, cost_rows, hold_rows, has_nat,
                 sets)


def _entry_costs(base: WalkBase, src: np.ndarray, dst: np.ndarray) -> np.ndarray:
    """Base costs of arbitrary kept edges ``src -> dst`` (inf when not an entry)."""
    rows = base.entry_rows
    keys = rows * base.l + base.indices  # sorted: CSR rows in order, sorted indices
    want = np.asarray(src, np.int64) * base.l + np.asarray(dst, np.int64)
    at = np.minimum(np.searchsorted(keys, want), max(keys.shape[0] - 1, 0))
    out = np.full(want.shape[0], np.inf)
    if keys.size:
        hit = keys[at] == want
        out[hit] = base.costs[at[hit]]
    return out


def free_table(base: WalkBase, blend: int | str, mode: str, max_blend: int) -> Table:
    """The table of unrestricted random play (cached)."""
    key = ("free", blend, mode, max_blend)
    got = base.tables.get(key)
    if got is None:
        tg: list[np.ndarray | None] = [None] * base.l
        pr: list[np.ndarray | None] = [None] * base.l
        smooth = smooth_entries(base)
        for f in base.kept_frames().tolist():
            a, b = int(base.indptr[f]), int(base.indptr[f + 1])
            ok = smooth[a:b]
            tg[f], pr[f] = base.indices[a:b][ok], base.probs[a:b][ok]
        got = build_table(base, tg, pr, blend, mode, max_blend)
        base.tables[key] = got
    return got


def smooth_entries(base: WalkBase) -> np.ndarray:
    """Entries random play may take, bool shape (nnz,) in CSR order.

    A jump whose discontinuity ``d`` (:mod:`.blending`: ``||w_(f+1) - w_j||``, or
    ``||w_f - w_a||`` at a clip's end) exceeds the largest natural step ``top`` is taken only
    when its row has nothing else (no natural successor, no jump with ``d <= top``).
    Addition (issue 19): such jumps show two unlike poses at once for their whole blend
    (ghosting) and were taken by choice, not by need.
    """
    rows = base.entry_rows
    j = base.indices
    d = blending.jump_distances(base.w64, base.navail, base.natural, rows, j)
    near = d <= base.top
    near |= (j == rows + 1) & base.natural[rows]
    has = np.bincount(rows[near], minlength=base.l) > 0
    return near | ~has[rows]


# -- the engine ---------------------------------------------------------------------------

class Block(NamedTuple):
    """A stretch of walk output: outputs ``[o_first, o_end)``; ``o_first`` shows ``anchor``."""

    o_first: int
    o_end: int
    anchor: int
    include_anchor: bool
    jumps: np.ndarray  # float64 (n_jumps, 6): start, e, j, b, cost, hold


def walk_blocks(tables: list[Table], bounds: list[float], start: int, m: int, freeze: bool,
                stream: UniformStream, block: int = 65536) -> Iterator[Block]:
    """Run the walk forever, yielding :class:`Block` s of at least ``block`` outputs.

    ``tables[s]`` governs outputs before ``bounds[s]`` (the last bound is ``inf``).
    """
    w = WINDOW
    seg = 0
    bound = bounds[0]
    tab = tables[0]
    neg_s, targets, cum, total = tab.neg_s, tab.targets, tab.cum, tab.total
    qs, blends, costs, has_nat, sets = tab.q, tab.blend, tab.cost, tab.has_nat, tab.target_sets
    holds = tab.hold
    # one C-level iterator over the endless sequence of uniform blocks
    draw = chain.from_iterable(iter(stream.next_block, None)).__next__
    f = start
    out = 1
    rs = start                 # first frame of the current contiguous run
    prev: tuple[Any, ...] = ((), start, start - 1)  # history before the run: tail, lo, hi
    jumps: list[float] = []  # flat (start, e, j, b, cost, hold) records; extend is fastest
    jext = jumps.extend
    o_first, anchor, include = 0, start, True
    block_end = block
    nxt = min(block_end, bound)  # the next output count at which something must happen
    while True:
        if out >= nxt:
            if out >= block_end:
                yield Block(o_first, out, anchor, include,
                            np.array(jumps, np.float64).reshape(-1, 6))
                jumps = []
                jext = jumps.extend
                o_first, anchor, include = out - 1, f, False
                block_end = out + block
            if out >= bound:
                while out >= bound:
                    seg += 1
                    bound = bounds[seg]
                tab = tables[seg]
                neg_s, targets, cum, total = tab.neg_s, tab.targets, tab.cum, tab.total
                qs, blends, costs, has_nat = tab.q, tab.blend, tab.cost, tab.has_nat
                sets, holds = tab.target_sets, tab.hold
            nxt = min(block_end, bound)
        v = draw()
        k = bisect_left(neg_s[f], -v)
        if k:
            room = bound - out
            if k >= room:
                f += int(room)
                out += int(room)
                continue
            f += k
            out += k
            if k == w:
                continue
        # frame f jumps
        tg = targets[f]
        idx = -1
        if m:
            n_run = f - rs + 1
            if n_run >= m:
                lo = f - m + 1
                tail: tuple[int, ...] = ()
            else:
                lo = rs
                ptail, plo, phi = prev
                full = (*ptail, *range(plo, phi + 1))
                tail = full[max(0, len(full) - (m - n_run)):]
            i0 = bisect_left(tg, lo)
            conflict = i0 < len(tg) and tg[i0] <= f
            if not conflict and tail:
                st = sets[f]
                conflict = any(h in st for h in tail)
            if conflict:
                hist = set(tail)
                hist.update(range(lo, f + 1))
                allowed = [i for i, t in enumerate(tg) if t not in hist]
                if not allowed:
                    if has_nat[f]:
                        f += 1
                        out += 1
                        continue
                    qf = qs[f]
                    idx = qf.index(max(qf))
                else:
                    qf = qs[f]
                    c2 = list(accumulate(qf[i] for i in allowed))
                    u = draw()
                    kk = bisect_right(c2, u * c2[-1])
                    idx = allowed[min(kk, len(allowed) - 1)]
            prev = (tail, lo, f)
        if idx < 0:
            u = draw()
            cf = cum[f]
            idx = bisect_right(cf, u * total[f])
            if idx >= len(cf):
                idx = len(cf) - 1
        j = tg[idx]
        b = blends[f][idx]
        h = holds[f][idx]
        jext((out, f, j, b, costs[f][idx], h))
        out += b + 1
        rs = j
        f = j if freeze or h else j + b


# -- public entry points ------------------------------------------------------------------

class Frame(NamedTuple):
    """One output frame of :func:`generate_endless`."""

    position: int       # output frame index
    source_frame: int   # -1 inside a blend
    weights: np.ndarray  # float32 (c,)


@dataclass
class _Plan:
    tables: list[Table]
    bounds: list[float]
    start: int
    history: int
    freeze: bool
    blend: int | str
    mode: str
    max_blend: int
    options: dict[str, Any]


def _resolve_start(analysis: Analysis, base: WalkBase, start: Any,
                   first_target: np.ndarray | None) -> int:
    if start is None:
        pool = base.kept_frames() if first_target is None else first_target
        return int(pool[0])
    if isinstance(start, str):
        for clip in analysis.clip_ranges():
            if clip.name == start:
                kept = np.flatnonzero(base.keep[clip.start:clip.stop])
                if kept.size == 0:
                    raise SynthesisError(f"start: clip {start!r} has no frame in the kept "
                                         f"component of the jump map")
                return int(clip.start + kept[0])
        names = [c.name for c in analysis.clip_ranges()]
        raise SynthesisError(f"start: no clip named {start!r} (clips: {names})")
    if isinstance(start, bool) or not isinstance(start, (int, np.integer)):
        raise SynthesisError(f"start: expected a frame index or clip name, got {start!r}")
    s = int(start)
    if not 0 <= s < base.l:
        raise SynthesisError(f"start: frame {s} outside [0, {base.l})")
    if not base.keep[s]:
        raise SynthesisError(f"start: frame {s} is not in the kept component of the jump map "
                             f"(a dead end or dropped frame)")
    return s


def _plan(analysis: Analysis, *, start: Any = None, schedule: Any = None,
          blend: Any = DEFAULT_BLEND, blend_mode: str = DEFAULT_BLEND_MODE,
          history: Any = None, max_blend: int = DEFAULT_MAX_BLEND) -> _Plan:
    from . import steering

    if blend_mode not in blending.BLEND_MODES:
        raise SynthesisError(f"blend_mode: expected one of {blending.BLEND_MODES}, "
                             f"got {blend_mode!r}")
    blend_v = blending._check_blend(blend)
    if isinstance(max_blend, bool) or not isinstance(max_blend, (int, np.integer)) \
            or max_blend < 1:
        raise SynthesisError(f"max_blend: expected an int >= 1, got {max_blend!r}")
    if history is None:
        history = int(dict(analysis.options).get("history", 3))
    if isinstance(history, bool) or not isinstance(history, (int, np.integer)) or history < 0:
        raise SynthesisError(f"history: expected an int >= 0, got {history!r}")
    m = int(history)
    base = base_for(analysis)
    options: dict[str, Any] = {"blend": blend_v, "blend_mode": blend_mode, "history": m,
                               "max_blend": int(max_blend)}
    if schedule is None:
        tables = [free_table(base, blend_v, blend_mode, int(max_blend))]
        bounds: list[float] = [float("inf")]
        first = None
    else:
        segs = steering.parse_schedule(analysis, schedule)
        tables, bounds, first = steering.schedule_tables(base, segs, blend_v, blend_mode,
                                                         int(max_blend))
        options["schedule"] = [[s.name, s.frames] for s in segs]
    s0 = _resolve_start(analysis, base, start, first)
    options["start"] = s0
    return _Plan(tables, bounds, s0, m, blend_mode == "freeze", blend_v, blend_mode,
                 int(max_blend), options)


def _transitions(jumps: np.ndarray) -> np.ndarray:
    """TRANSITION_DTYPE records from (n, 5) float64 jump rows (start, e, j, b, cost)."""
    out = np.zeros(jumps.shape[0], TRANSITION_DTYPE)
    out["start"] = jumps[:, 0]
    out["from"] = jumps[:, 1]
    out["to"] = jumps[:, 2]
    out["blend"] = jumps[:, 3]
    out["cost"] = jumps[:, 4]
    return out


def _describe(base: WalkBase, blk: Block, freeze: bool) -> tuple[np.ndarray, ...]:
    """(new, old, alpha, anchor) of a block's outputs (:func:`.blending.assemble`)."""
    desc = blending.assemble(blk.o_first, blk.o_end, blk.anchor, blk.jumps, freeze,
                             base.navail, None if freeze else base.natural)
    if not blk.include_anchor:
        return tuple(a[1:] for a in desc)
    return desc


def _run(base: WalkBase, plan: _Plan, stream: UniformStream,
         n: int) -> Iterator[tuple[Block, tuple[np.ndarray, ...]]]:
    """The first ``n`` outputs of a plan's walk, per block: the block and its
    ``(new, old, alpha, anchor)`` (:func:`_describe`) cut to what is left of ``n``."""
    got = 0
    for blk in walk_blocks(plan.tables, plan.bounds, plan.start, plan.history, plan.freeze,
                           stream, block=min(65536, n)):
        desc = _describe(base, blk, plan.freeze)
        take = min(desc[0].shape[0], n - got)
        yield blk, tuple(a[:take] for a in desc)
        got += take
        if got >= n:
            return


def _n_frames(analysis: Analysis, n_frames: Any, seconds: Any) -> int | None:
    if n_frames is not None and seconds is not None:
        raise SynthesisError("give n_frames or seconds, not both")
    if seconds is not None:
        try:
            sec = float(seconds)
        except (TypeError, ValueError):
            raise SynthesisError(f"seconds: expected a number, got {seconds!r}") from None
        if not np.isfinite(sec) or sec <= 0:
            raise SynthesisError(f"seconds: must be > 0, got {seconds!r}")
        return max(1, round(sec * float(analysis.frame_rate)))
    if n_frames is None:
        return None
    if isinstance(n_frames, bool) or not isinstance(n_frames, (int, np.integer)) or n_frames < 1:
        raise SynthesisError(f"n_frames: expected an int >= 1, got {n_frames!r}")
    return int(n_frames)


def generate(analysis: Analysis, *, n_frames: int | None = None, seconds: float | None = None,
             loop_length: int | None = None, seed: int | None = 0, start: int | str | None = None,
             schedule: Any = None, blend: int | str = DEFAULT_BLEND,
             blend_mode: str = DEFAULT_BLEND_MODE, history: int | None = None,
             rng: Any = DEFAULT_RNG, max_blend: int = DEFAULT_MAX_BLEND) -> Sequence:
    """Generate a new frame sequence from an analysis.

    Random play (``n_frames`` or ``seconds``), a fixed-length loop (``loop_length``) or a
    steered schedule (``schedule``; its total length unless ``n_frames``/``seconds`` say
    otherwise). The walk is specified exactly in :mod:`assetjump.synthesis.walk`.

    Parameters
    ----------
    analysis : Analysis
    n_frames : int, optional
        Output frames.
    seconds : float, optional
        Output duration; ``round(seconds * analysis.frame_rate)`` frames.
    loop_length : int, optional
        Exact length of a loop from the loop table (see
        :func:`assetjump.synthesis.loops.loop_sequence`); the error names the nearest
        achievable length when there is none.
    seed : int
        Seeds the random stream (PCG32 ``initstate``; ``numpy.random.default_rng(seed)``
        with ``rng="numpy"``).
    start : int or str, optional
        First frame, or a clip name (its first kept frame). Default: the first kept frame
        of the first scheduled target, else the first kept frame.
    schedule : str or list of (target, frames), optional
        Steering, e.g. ``[("walk", 200), ("run", 100)]`` or ``"walk:200,run:100"``; a target
        is a clip name or a frame range ``(start, stop)`` / ``"start-stop"`` (stop exclusive).
    blend : int or "auto"
        Blend length at every jump (0: cut) or the paper's variable length (2.3.1).
    blend_mode : {"crossfade", "freeze"}
    history : int, optional
        Frames of history that are not jump targets (default
        ``analysis.options["history"]`` or 3).
    rng : "portable", "numpy" or numpy.random.Generator
        "portable" (default) is PCG32, reproducible in any language.
    max_blend : int
        Upper clamp of ``"auto"`` blend lengths.

    Returns
    -------
    Sequence
        ``source_frames`` int32 (n,), -1 inside blends; ``weights`` float32 (n, c);
        ``transitions`` of every jump with its blend and cost.

    Raises
    ------
    SynthesisError
        Bad options, an unknown or unreachable schedule target, no loop of that length.
    """
    n = _n_frames(analysis, n_frames, seconds)
    if loop_length is not None:
        if schedule is not None:
            raise SynthesisError("loop_length and schedule cannot be combined")
        from .loops import loop_sequence

        seq = loop_sequence(analysis, loop_length, blend=blend, blend_mode=blend_mode,
                            start=start, max_blend=max_blend, seed=seed)
        if n is not None and n != seq.n_frames:
            raise SynthesisError(f"n_frames/seconds ({n}) contradict loop_length "
                                 f"({loop_length})")
        return seq
    plan = _plan(analysis, start=start, schedule=schedule, blend=blend, blend_mode=blend_mode,
                 history=history, max_blend=max_blend)
    if n is None:
        if schedule is None:
            raise SynthesisError("give n_frames, seconds, loop_length or a schedule")
        counts = [c for _, c in plan.options["schedule"]]
        if any(c is None for c in counts):
            raise SynthesisError("schedule: the last segment has no frame count; give "
                                 "n_frames or seconds")
        n = int(sum(counts))
    stream, rng_name = make_stream(rng, seed)
    base = base_for(analysis)
    # weights and source frames are built per block (cache-sized temporaries), then joined
    wparts, sparts, pparts, jumps = [], [], [], [np.zeros((0, 6))]
    keep_path = bool(plan.options.get("schedule"))
    for blk, (new, old, alp, anc) in _run(base, plan, stream, n):
        wparts.append(blending.blend_weights(base.w64, new, old, alp, anc))
        sparts.append(np.where(old >= 0, -1, new).astype(np.int32))
        if keep_path:
            pparts.append(new.astype(np.int32))
        jumps.append(blk.jumps)
    weights = np.concatenate(wparts)
    source = np.concatenate(sparts)
    jall = np.concatenate(jumps)
    trans = _transitions(jall[jall[:, 0] < n])
    opts = dict(plan.options, mode="schedule" if schedule is not None else "random",
                rng=rng_name, n_frames=n)
    if plan.options.get("schedule"):
        from .steering import reached

        opts["schedule_reached"] = reached(analysis, plan.options["schedule"],
                                           np.concatenate(pparts))
    return Sequence(source, weights, trans, analysis,
                    seed=None if isinstance(rng, np.random.Generator) else seed,
                    is_loop=False, frame_rate=float(analysis.frame_rate), options=opts)


def generate_endless(analysis: Analysis, *, seed: int | None = 0,
                     start: int | str | None = None, schedule: Any = None,
                     blend: int | str = DEFAULT_BLEND, blend_mode: str = DEFAULT_BLEND_MODE,
                     history: int | None = None, rng: Any = DEFAULT_RNG,
                     max_blend: int = DEFAULT_MAX_BLEND, block: int = 4096) -> Iterator[Frame]:
    """Random play forever, one :class:`Frame` at a time, in constant memory.

    Same walk as :func:`generate` (the first ``n`` frames equal ``generate(n_frames=n)``
    with the same arguments); after a schedule's last segment its target is kept.

    Yields
    ------
    Frame
        ``(position, source_frame, weights)``; ``weights`` float32 shape (c,).
    """
    plan = _plan(analysis, start=start, schedule=schedule, blend=blend, blend_mode=blend_mode,
                 history=history, max_blend=max_blend)
    stream, _ = make_stream(rng, seed)
    base = base_for(analysis)
    return _endless(base, plan, stream, max(1, int(block)))


def _endless(base: WalkBase, plan: _Plan, stream: UniformStream, block: int) -> Iterator[Frame]:
    index = 0
    for blk in walk_blocks(plan.tables, plan.bounds, plan.start, plan.history, plan.freeze,
                           stream, block=block):
        new, old, alp, anc = _describe(base, blk, plan.freeze)
        weights = blending.blend_weights(base.w64, new, old, alp, anc)
        source = np.where(old >= 0, -1, new).tolist()
        for i in range(len(source)):
            yield Frame(index, int(source[i]), weights[i])
            index += 1

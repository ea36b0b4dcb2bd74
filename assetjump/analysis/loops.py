"""The loop table: the cheapest compound loop of every exact length (Schödl et al. 2000).

A primitive loop is one backward transition ``s -> d`` (``d < s``, same segment, every
natural successor ``d -> d+1 ... s-1 -> s`` present in the jump map): it plays ``d..s``
and has length ``s - d + 1``. A compound loop is a multiset of primitive loops whose frame
ranges ``[d, s]`` form one connected interval (ranges overlap or share a frame); exactly
those can be ordered into one playable cycle (an Euler circuit of the forward-play and
jump edges), whose length is the sum of the primitive lengths and whose cost is the sum of
the jumps' transition costs.

The candidates are the ``K`` cheapest backward transitions. The table is a dynamic
programme over (length, candidate): sorted by destination, candidates are added one after
another (any number of copies); ``f[L, r]`` is the cheapest connected compound loop of
total length ``L`` whose rightmost frame is candidate ``r``'s source. This is exact over
all compound loops of the candidates, ``O(K^2 L_max)``. Every reconstructed loop is
scheduled and verified by playing it before it enters the table.
"""

from __future__ import annotations

import itertools
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from ..errors import AnalysisError
from ._segments import Segments
from .result import LoopTable, cycle_frames

__all__ = ["LoopOptions", "candidates", "loop_table", "schedule", "solve"]


@dataclass(frozen=True)
class LoopOptions:
    """Options of the loop-table stage.

    Attributes
    ----------
    loop_candidates : int
        ``K``: how many of the cheapest backward transitions to combine (default 40).
    max_loop_length : int or None
        ``L_max``; default the number of frames, capped at ``max_loop_length_cap``.
    max_loop_length_cap : int
    """

    loop_candidates: int = 40
    max_loop_length: int | None = None
    max_loop_length_cap: int = 1000

    def __post_init__(self) -> None:
        if self.loop_candidates < 0:
            raise AnalysisError(f"loop_candidates: expected >= 0, got {self.loop_candidates}")
        if self.max_loop_length is not None and self.max_loop_length < 0:
            raise AnalysisError(f"max_loop_length: expected >= 0, got {self.max_loop_length}")

    def to_json(self) -> dict[str, Any]:
        return asdict(self)

    def resolved_max_length(self, n_frames: int) -> int:
        if self.max_loop_length is not None:
            return int(self.max_loop_length)
        return int(min(n_frames, self.max_loop_length_cap))


def candidates(jump_map: Any, costs: Any, segments: Segments, k: int) -> np.ndarray:
    """The ``k`` cheapest primitive loops of a jump map.

    Parameters
    ----------
    jump_map, costs : scipy.sparse.csr_matrix, shape (l, l)
        Same sparsity; ``costs`` holds the transition costs.
    segments : Segments
    k : int

    Returns
    -------
    ndarray, shape (n, 3) of float64
        ``(source, destination, cost)`` rows, cheapest first (ties: by source, destination).
    """
    jm = jump_map.tocsr()
    cs = costs.tocsr()
    l = jm.shape[0]
    rows = np.repeat(np.arange(l), np.diff(jm.indptr))
    cols = jm.indices
    cost = np.asarray(cs[rows, cols]).ravel()
    # a natural step i -> i+1 must exist for forward play through i
    step = np.zeros(l, bool)
    is_step = (cols == rows + 1) & (segments.successor[rows] == cols)
    step[rows[is_step]] = True
    broken = np.concatenate([[0], np.cumsum(~step)])
    lab = segments.label
    ok = (cols < rows) & (lab[rows] == lab[cols])
    ok &= (broken[rows] - broken[cols]) == 0
    s, d, c = rows[ok], cols[ok], cost[ok]
    order = np.lexsort((d, s, c))[:k]
    return np.stack([s[order], d[order], c[order]], axis=1).astype(np.float64)


def schedule(jumps: np.ndarray) -> np.ndarray:
    """Order a compound loop's jumps into a playable cycle (Euler circuit).

    Parameters
    ----------
    jumps : ndarray of int, shape (k, 2)
        ``(source, destination)`` backward jumps (repetitions allowed) whose ranges form one
        connected interval.

    Returns
    -------
    ndarray of int64, shape (k, 2)
        The jumps in an order :func:`~assetjump.analysis.result.cycle_frames` plays.

    Raises
    ------
    AnalysisError
        If the ranges are not connected (no cycle exists).
    """
    j_all = np.asarray(jumps, dtype=np.int64).reshape(-1, 2)
    if j_all.shape[0] == 0:
        raise AnalysisError("loop has no jumps")
    # copies of a jump can follow each other (after s -> d, play d..s and take it again),
    # so only the distinct jumps need a circuit; the copies are inserted after it
    counts: dict[tuple[int, int], int] = {}
    for s, d in j_all.tolist():
        counts[(s, d)] = counts.get((s, d), 0) + 1
    ordered = _circuit(sorted(counts))
    out = [jp for jp in ordered for _ in range(counts[jp])]
    return np.asarray(out, dtype=np.int64).reshape(-1, 2)


def _circuit(jumps: list[tuple[int, int]]) -> list[tuple[int, int]]:
    """Euler-circuit order of distinct backward jumps (see :func:`schedule`)."""
    k = len(jumps)
    if k == 1:
        return list(jumps)
    events = sorted({f for jp in jumps for f in jp})
    pos = {f: a for a, f in enumerate(events)}
    n = len(events)
    # forward edges between consecutive event frames, one per jump covering the gap
    cover = [0] * (n + 1)
    for s, d in jumps:
        cover[pos[d]] += 1
        cover[pos[s]] -= 1
    fwd = list(itertools.accumulate(cover))[: n - 1]  # jumps covering gap a -> a+1
    out_jumps: list[list[int]] = [[] for _ in range(n)]
    for idx in range(k - 1, -1, -1):
        out_jumps[pos[jumps[idx][0]]].append(idx)
    # Hierholzer from the top event (always a source); edge labels: jump index or -1
    stack: list[tuple[int, int]] = [(n - 1, -2)]
    circuit: list[int] = []
    while stack:
        v = stack[-1][0]
        if out_jumps[v]:
            e = out_jumps[v].pop()
            stack.append((pos[jumps[e][1]], e))
        elif v < n - 1 and fwd[v] > 0:
            fwd[v] -= 1
            stack.append((v + 1, -1))
        else:
            circuit.append(stack.pop()[1])
    used = [e for e in reversed(circuit) if e >= 0]
    if len(used) != k or any(x > 0 for x in fwd):
        raise AnalysisError(f"loop jumps {[list(jp) for jp in jumps]} do not form one "
                            "connected cycle")
    return [jumps[e] for e in used]


def solve(cands: np.ndarray, max_length: int) -> dict[int, tuple[float, list[int]]]:
    """Cheapest connected compound loop of every exact length (the DP table).

    Parameters
    ----------
    cands : ndarray, shape (K, 3)
        ``(source, destination, cost)`` primitive loops.
    max_length : int
        ``L_max``.

    Returns
    -------
    dict of int to (float, list of int)
        Length -> (cost, candidate indices with repetitions) for lengths that have a loop.
    """
    kk = cands.shape[0]
    lmax = int(max_length)
    if kk == 0 or lmax < 2:
        return {}
    order = np.lexsort((cands[:, 0], cands[:, 1]))  # by destination, then source
    s = cands[order, 0].astype(np.int64)
    d = cands[order, 1].astype(np.int64)
    cost = cands[order, 2].astype(np.float64)
    length = s - d + 1
    inf = np.inf
    f = np.full((lmax + 1, kk), inf)
    snaps = []
    cols = np.arange(kk)
    for t in range(kk):
        lt, ct = int(length[t]), float(cost[t])
        snaps.append(f.copy())
        if lt > lmax:
            continue
        base = np.full((lmax + 1, kk), inf)
        base[lt, t] = ct
        conn = (s >= d[t]) & (cols < t)
        stay = conn & (s >= s[t])
        move = conn & (s < s[t])
        if stay.any():
            base[lt:, stay] = f[: lmax + 1 - lt, stay] + ct
        if move.any():
            best = f[: lmax + 1 - lt, move].min(axis=1) + ct
            base[lt:, t] = np.minimum(base[lt:, t], best)
        # any number of further copies: min-plus doubling of the shift by lt
        ext = base
        step, sc = lt, ct
        while step <= lmax:
            ext[step:] = np.minimum(ext[step:], ext[: lmax + 1 - step] + sc)
            step *= 2
            sc *= 2
        np.minimum(f, ext, out=f)
    snaps.append(f)

    out: dict[int, tuple[float, list[int]]] = {}
    for big_l in range(2, lmax + 1):
        r = int(np.argmin(f[big_l]))
        val = float(f[big_l, r])
        if not np.isfinite(val):
            continue
        picked = _backtrack(snaps, s, d, length, cost, big_l, r)
        out[big_l] = (float(cost[picked].sum()), [int(order[x]) for x in picked])
    return out


def _backtrack(snaps: list[np.ndarray], s: np.ndarray, d: np.ndarray, length: np.ndarray,
               cost: np.ndarray, big_l: int, r: int) -> list[int]:
    """Candidates (with repetitions) of the table entry ``(big_l, r)``, from the snapshots."""
    picked: list[int] = []
    idx = np.arange(s.size)
    t = len(snaps) - 2
    cur_l, cur_r = big_l, r
    while cur_l > 0:
        if t < 0:
            raise AnalysisError("loop table: backtracking failed")
        v = snaps[t + 1][cur_l, cur_r]
        if snaps[t][cur_l, cur_r] == v:
            t -= 1  # the entry did not change when candidate t was added: t is not in it
            continue
        lt, ct = int(length[t]), float(cost[t])
        prev = snaps[t]
        ns = np.arange(1, cur_l // lt + 1)
        l0s = cur_l - ns * lt
        tol = 1e-9 * max(1.0, abs(float(v)))
        found = False
        if cur_r == t and l0s[-1] == 0 and abs(ns[-1] * ct - v) <= tol:
            picked += [t] * int(ns[-1])
            cur_l, found = 0, True
        else:
            # predecessors r0 whose right end maps to cur_r once t is added
            maps = ((s >= s[t]) & (idx == cur_r)) | ((s < s[t]) & (cur_r == t))
            ok = (s >= d[t]) & (idx < t) & maps
            cols = np.nonzero(ok)[0]
            pos = l0s > 0
            if cols.size and pos.any():
                sub = prev[np.ix_(l0s[pos], cols)] + (ns[pos] * ct)[:, None]
                hit = np.argwhere(np.abs(sub - v) <= tol)
                if hit.size:
                    a, b = hit[0]
                    n = int(ns[pos][a])
                    picked += [t] * n
                    cur_l, cur_r, found = int(l0s[pos][a]), int(cols[b]), True
        if not found:
            raise AnalysisError("loop table: backtracking failed")
        t -= 1
    return picked


def loop_table(
    jump_map: Any, costs: Any, segments: Segments, options: LoopOptions | None = None
) -> tuple[LoopTable, dict[str, Any]]:
    """Build and verify the loop table of a jump map.

    Parameters
    ----------
    jump_map, costs : scipy.sparse.csr_matrix of float64, shape (l, l)
        The final jump map and its transition costs (same sparsity).
    segments : Segments
    options : LoopOptions, optional

    Returns
    -------
    LoopTable
        Every loop's jumps are ordered so that ``cycle_frames(jumps)`` plays it, with
        exactly the stated length; its cost is the sum of its jumps' costs.
    info : dict
        JSON-able: candidates used, lengths found and missing.
    """
    opts = options or LoopOptions()
    l = jump_map.shape[0]
    lmax = opts.resolved_max_length(l)
    cands = candidates(jump_map, costs, segments, opts.loop_candidates)
    table = solve(cands, lmax)
    jm = jump_map.tocsr()
    lengths, costs_out, offsets, jumps = [], [], [0], []
    for big_l in sorted(table):
        cost, idx = table[big_l]
        raw = cands[idx, :2].astype(np.int64)
        ordered = schedule(raw)
        frames = cycle_frames(ordered)
        if frames.size != big_l:
            raise AnalysisError(f"loop table: loop of length {big_l} plays {frames.size} frames")
        nxt = np.roll(frames, -1)
        if not np.all(np.asarray(jm[frames, nxt]).ravel() > 0):
            raise AnalysisError(f"loop table: loop of length {big_l} uses a missing transition")
        lengths.append(big_l)
        costs_out.append(cost)
        jumps.append(ordered)
        offsets.append(offsets[-1] + ordered.shape[0])
    lt = LoopTable(
        np.asarray(lengths, np.int32),
        np.asarray(costs_out, np.float64),
        np.asarray(offsets, np.int32),
        (np.concatenate(jumps) if jumps else np.zeros((0, 2))).astype(np.int32).reshape(-1, 2),
        lmax,
    )
    info = {
        "candidates": int(cands.shape[0]),
        "max_length": lmax,
        "n_lengths": len(lengths),
        "n_missing": int(max(lmax - 1, 0) - len(lengths)),
    }
    return lt, info

"""Dead-end removal: anticipated future cost (Schödl et al. 2000) and strong connectivity.

``dead_ends="future-cost"`` (default) runs Schödl's min-form recursion on the transition
costs ``C`` (never on ``D``, whose zero diagonal makes every minimum zero)::

    F_ij = C_ij^p + alpha * m_j,     m_j = min_k F_jk

by reverse Gauss-Seidel sweeps (rows from last to first, each using the values already
updated in the sweep) until ``max |m_new - m_old| <= tol * max(1, max m)``. As costs are
>= 0 and ``alpha < 1`` the recursion is a contraction with a unique fixed point; backward
sweeps follow the natural successor chains, so a handful of sweeps suffice. The
transition scores become ``P^_ij * exp(C_ij - F_ij)``: for ``q = q* = 0`` that is
``exp(-F_ij)`` up to a per-row factor, Schödl's rule; ``alpha = 0, p = 1`` gives the paper.

After pruning, ``"future-cost"`` first bridges the strongly connected components with
their cheapest transitions (``connect=True``, default). Then ``"future-cost"`` and
``"scc"`` restrict the map to its largest strongly
connected component (Kovar et al. 2002): transitions from kept frames to other frames are
removed, and every frame outside the component that cannot reach it any more gets its row
replaced by its cheapest transition into the component. Result: every frame has an outgoing
transition, every kept frame reaches every other kept frame, and every frame reaches the
component. ``"none"`` (the paper) skips both steps.
"""

from __future__ import annotations

import logging
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from ..errors import AnalysisError

__all__ = [
    "DeadEndOptions",
    "anticipate",
    "clip_reachability",
    "drop_transitions",
    "future_cost",
    "motion_arc",
    "natural_floor",
    "near_matrix",
    "near_transitions",
    "restrict",
]

log = logging.getLogger("assetjump.analysis.deadends")

METHODS = ("future-cost", "scc", "none")


@dataclass(frozen=True)
class DeadEndOptions:
    """Options of the dead-end stage.

    Attributes
    ----------
    dead_ends : {"future-cost", "scc", "none"}
    p : float
        Exponent of the transition cost in the recursion (> 0); larger values prefer many
        small jumps over a few big ones.
    alpha : float
        Discount of the anticipated future cost, in [0, 1).
    tol : float
        Relative convergence tolerance of the sweeps.
    max_sweeps : int
    min_jump_gap : int
        Addition to the paper (issue 19, *skips*): a transition ``i -> j`` inside ``i``'s clip
        that lands less than this many frames after the natural successor
        (``i + 1 < j < i + 1 + min_jump_gap``) is removed; it shows as a skip of one to three
        frames, not as a jump. 0 or 1 keeps them.
    min_cycle_seconds : float
        Addition to the paper (issue 19, *traps*): a backward transition ``i -> j`` inside
        ``i``'s clip must close a cycle ``j .. i`` of at least this long (capped at half the
        clip, and at least ``min_jump_gap`` frames). Without it the last frame of a
        non-looping clip that ends in a held pose jumps one frame back and random play
        ping-pongs there for seconds (Punk "Death": 267 s of a 268 s probe; MorphStressTest
        "Pulse" 2.0 s). 0 keeps them.
    min_cycle_motion : float
        Addition to the paper (issue 19, *still traps*): a backward transition ``i -> j``
        inside ``i``'s clip must also replay motion: the natural steps of ``j .. i`` (RMS of
        the weight differences, summed) must reach this fraction of what an average
        stretch of the clip as long as the minimum cycle holds. A cycle that is long in
        frames but replays a held pose shows nothing but its blends; where a clip holds
        still for longer than the minimum cycle, such cycles fill its still stretch and
        random play stays there (whole Matt, clip "Duck" holding still 0.67 s: 18 s of a
        20 s play over 31 frames, jumping every 1-12 frames). 0 keeps them.
    min_run_seconds : float
        Addition to the paper (issue 19, *churn*): the natural successor of a row keeps at
        least the probability ``R / (R + 1)`` with ``R = min_run_seconds * frame_rate``
        (its jumps are scaled down to share the rest), so random play shows on average at
        least ``R`` natural steps between free jumps. Eq. 3 gives every target as close to
        ``i + 1`` as the successor nearly the successor's probability; where a performance
        holds a near-neutral pose over many clips (Matt's Idle, No, Yes, Wave) dozens of
        targets qualify and the walk jumped every 1-4 frames among them, never playing the
        performance. Rows without a natural successor are unchanged. 0 keeps eq. 3-8.
    bridge_lead : int
        Addition (issue 19): bridges leave from frames at least this many frames into their
        clip when such a bridge exists. Random play enters a clip by a crossfade whose first
        frames (3 with the default blend) are blend frames, so it never stands on them; a
        component reached only by a bridge from them was reachable for steering only
        through a detour the walk cannot take (whole Matt: "Duck" bridged from "Idle"'s
        second frame, 190 of 380 clip pairs missed). 0: the cheapest bridge from anywhere.
    connect : bool
        With ``"future-cost"``: before restricting, bridge the pruned map's strongly
        connected components with their cheapest transitions (the component that is not
        reachable gets the cheapest jump into it, the one that cannot leave gets the
        cheapest jump out), so clips that share no good transition stay reachable;
        nothing is then dropped. The bridges are listed in the diagnostics.
    """

    dead_ends: str = "future-cost"
    p: float = 1.0
    alpha: float = 0.99
    tol: float = 1e-10
    max_sweeps: int = 10000
    connect: bool = True
    min_jump_gap: int = 4
    min_cycle_seconds: float = 0.5
    min_cycle_motion: float = 0.5
    min_run_seconds: float = 0.5
    bridge_lead: int = 3

    def __post_init__(self) -> None:
        if self.dead_ends not in METHODS:
            raise AnalysisError(
                f"dead_ends: expected one of {', '.join(METHODS)}, got {self.dead_ends!r}"
            )
        if not (isinstance(self.p, (int, float)) and self.p > 0):
            raise AnalysisError(f"p: expected a number > 0, got {self.p!r}")
        if not (isinstance(self.alpha, (int, float)) and 0 <= self.alpha < 1):
            raise AnalysisError(f"alpha: expected a number in [0, 1), got {self.alpha!r}")
        if isinstance(self.min_jump_gap, bool) or not isinstance(self.min_jump_gap, int) \
                or self.min_jump_gap < 0:
            raise AnalysisError(f"min_jump_gap: expected an int >= 0, got {self.min_jump_gap!r}")
        if not (isinstance(self.min_cycle_seconds, (int, float)) and self.min_cycle_seconds >= 0):
            raise AnalysisError(f"min_cycle_seconds: expected a number >= 0, got "
                                f"{self.min_cycle_seconds!r}")
        if not (isinstance(self.min_cycle_motion, (int, float))
                and 0 <= self.min_cycle_motion < float("inf")):
            raise AnalysisError(f"min_cycle_motion: expected a number >= 0, got "
                                f"{self.min_cycle_motion!r}")
        if not (isinstance(self.min_run_seconds, (int, float))
                and 0 <= self.min_run_seconds < float("inf")):
            raise AnalysisError(f"min_run_seconds: expected a number >= 0, got "
                                f"{self.min_run_seconds!r}")
        if isinstance(self.bridge_lead, bool) or not isinstance(self.bridge_lead, int) \
                or self.bridge_lead < 0:
            raise AnalysisError(f"bridge_lead: expected an int >= 0, got {self.bridge_lead!r}")
        if not self.tol > 0 or self.max_sweeps < 1:
            raise AnalysisError("tol must be > 0 and max_sweeps >= 1")

    def to_json(self) -> dict[str, Any]:
        return asdict(self)


def motion_arc(weights: np.ndarray, segments: Any) -> np.ndarray:
    """Motion played from each segment's first frame up to every frame.

    Parameters
    ----------
    weights : ndarray of float, shape (l, c)
        Eigenframe weights (orthonormal eigenframes: their L2 distance over ``sqrt(N)`` is
        the RMS over vertices; the scale cancels in :func:`near_transitions`).
    segments : Segments

    Returns
    -------
    ndarray of float64, shape (l,)
        ``arc[f]`` = sum of ``|w[k+1] - w[k]|`` for ``k`` from the segment's start to
        ``f - 1`` (0 at every segment's first frame).
    """
    w = np.asarray(weights, np.float64)
    step = np.zeros(w.shape[0], np.float64)
    has = np.flatnonzero(segments.successor >= 0)
    step[has + 1] = np.sqrt(((w[has + 1] - w[has]) ** 2).sum(axis=1))
    arc = np.cumsum(step)
    starts = segments.bounds[:, 0]
    return arc - np.repeat(arc[starts], np.diff(segments.bounds, axis=1)[:, 0])


def near_transitions(i: np.ndarray, j: np.ndarray, segments: Any, options: DeadEndOptions,
                     frame_rate: float, arc: np.ndarray | None = None) -> np.ndarray:
    """Which transitions ``i -> j`` are skips, short cycles or still cycles.

    Parameters
    ----------
    i, j : ndarray of int, same shape
        Source and target frames (broadcast, e.g. ``(l, 1)`` and ``(1, l)`` for a matrix).
    segments : Segments
    options : DeadEndOptions
    frame_rate : float
    arc : ndarray of float64, shape (l,), optional
        :func:`motion_arc` of the weights; without it ``min_cycle_motion`` is not applied.

    Returns
    -------
    ndarray of bool, the broadcast shape
        True for a transition to remove: same segment, not the natural successor, and
        ``i + 1 < j < i + 1 + gap`` or ``i - cycle + 1 < j <= i`` with ``cycle`` the
        segment's minimum cycle length in frames, or ``j <= i`` with
        ``arc[i] - arc[j] < min_cycle_motion * cycle * mean_step`` (the segment's mean
        natural step).
    """
    gap = int(options.min_jump_gap)
    label = segments.label
    seg_len = np.diff(segments.bounds, axis=1)[:, 0]
    cyc = np.minimum(round(float(options.min_cycle_seconds) * float(frame_rate)),
                     np.maximum(gap, seg_len // 2))
    li = label[i]
    delta = np.asarray(j) - np.asarray(i) - 1
    near = (delta > 0) & (delta < gap)
    near |= (delta < 0) & (-delta < cyc[li])
    if arc is not None and options.min_cycle_motion > 0:
        last = segments.bounds[:, 1] - 1
        mean_step = arc[last] / np.maximum(seg_len - 1, 1)
        need = float(options.min_cycle_motion) * np.maximum(cyc, 1) * mean_step
        near |= (delta < 0) & (arc[i] - arc[j] < need[li])
    return near & (li == label[j])


def near_matrix(valid: np.ndarray, segments: Any, options: DeadEndOptions,
                frame_rate: float, arc: np.ndarray | None = None) -> np.ndarray:
    """Dense form of :func:`near_transitions` for an ``(l, l)`` map, bool ``(l, l)``.

    A row keeps its entries when removing them would leave none of ``valid`` (bool
    ``(l, l)``, where transitions exist).
    """
    ii = np.arange(valid.shape[0])
    near = near_transitions(ii[:, None], ii[None, :], segments, options, frame_rate, arc)
    near &= (valid & ~near).any(axis=1)[:, None]
    return near


def natural_floor(jump_map: Any, successor: np.ndarray, options: DeadEndOptions,
                  frame_rate: float) -> Any:
    """``jump_map`` with every natural successor at least ``R / (R + 1)`` likely.

    Parameters
    ----------
    jump_map : scipy.sparse.csr_matrix of float64, shape (l, l)
        Row-stochastic.
    successor : ndarray of int64, shape (l,)
        Natural successor per frame (-1: none), :attr:`Segments.successor`.
    options : DeadEndOptions
        ``min_run_seconds`` gives ``R = min_run_seconds * frame_rate``.
    frame_rate : float

    Returns
    -------
    scipy.sparse.csr_matrix of float64, shape (l, l)
        Same sparsity; in a row whose successor entry ``a < R / (R + 1)`` the successor
        gets ``R / (R + 1)`` and the row's other entries are scaled by
        ``(1 - R / (R + 1)) / (1 - a)``. Rows still sum to 1.
    """
    run = float(options.min_run_seconds) * float(frame_rate)
    jm = jump_map.tocsr(copy=True)
    if run <= 0 or jm.nnz == 0:
        return jm
    floor = run / (run + 1.0)
    rows = np.repeat(np.arange(jm.shape[0]), np.diff(jm.indptr))
    nat = (jm.indices == successor[rows]) & (successor[rows] >= 0)
    a = np.zeros(jm.shape[0], np.float64)
    a[rows[nat]] = jm.data[nat]
    low = (a > 0) & (a < floor)
    # rows whose successor is their only entry have a == 1 and stay as they are
    scale = np.ones(jm.shape[0], np.float64)
    scale[low] = (1.0 - floor) / (1.0 - a[low])
    data = jm.data * scale[rows]
    data[nat & low[rows]] = floor
    jm.data = data
    return jm


def stochastic_csr(r: np.ndarray, c: np.ndarray, v: np.ndarray, l: int) -> Any:
    """Entries ``(r, c, v)`` divided by their row sums: a sorted ``l x l`` CSR jump map.

    Every row named in ``r`` must have a positive sum (callers add a fallback entry to a
    row they emptied first).
    """
    from scipy import sparse

    v = np.asarray(v, np.float64)
    sums = np.bincount(r, weights=v, minlength=l)
    out = sparse.csr_matrix((v / sums[r], (r, c)), shape=(l, l))
    out.sort_indices()
    return out


def drop_transitions(jump_map: Any, drop: np.ndarray, scores: np.ndarray) -> Any:
    """``jump_map`` without the entries where ``drop`` is True, rows renormalised.

    Parameters
    ----------
    jump_map : scipy.sparse.csr_matrix of float64, shape (l, l)
    drop : ndarray of bool, shape (l, l)
    scores : ndarray of float64, shape (l, l)
        A row left empty gets its best-scored entry (give ``drop`` entries score 0).

    Returns
    -------
    scipy.sparse.csr_matrix of float64, shape (l, l)
        Rows sum to 1.
    """

    m = jump_map.tocoo()
    keep = ~drop[m.row, m.col]
    r, c, v = m.row[keep], m.col[keep], m.data[keep]
    l = jump_map.shape[0]
    empty = np.flatnonzero(np.bincount(r, minlength=l) == 0)
    if empty.size:
        best = np.argmax(scores[empty], axis=1)
        r = np.concatenate([r, empty])
        c = np.concatenate([c, best])
        v = np.concatenate([v, np.ones(empty.size)])
    return stochastic_csr(r, c, v, l)


def _policy_value(cp: np.ndarray, policy: np.ndarray, alpha: float) -> np.ndarray:
    """Exact ``m`` of a fixed policy: ``m_i = cp[i, policy_i] + alpha m_{policy_i}``."""
    from scipy import sparse
    from scipy.sparse.linalg import spsolve

    l = cp.shape[0]
    c = cp[np.arange(l), policy]
    fin = np.isfinite(c)
    if not fin.all():
        return np.full(l, np.nan)
    a = sparse.identity(l, format="csc") - alpha * sparse.csc_matrix(
        (np.ones(l), (np.arange(l), policy)), shape=(l, l))
    return np.asarray(spsolve(a, c), dtype=np.float64)


def _policy_iteration(cp: np.ndarray, m: np.ndarray, alpha: float, tol: float) -> np.ndarray:
    """Howard's policy iteration from the greedy policy of ``m`` (exact when it settles)."""
    policy = np.argmin(cp + alpha * m[None, :], axis=1)
    best = m
    for _ in range(100):
        v = _policy_value(cp, policy, alpha)
        if not np.all(np.isfinite(v)):
            return best
        best = v
        new = np.argmin(cp + alpha * v[None, :], axis=1)
        # keep the current choice on ties so the iteration cannot cycle
        same = (cp[np.arange(cp.shape[0]), new] + alpha * v[new]
                >= cp[np.arange(cp.shape[0]), policy] + alpha * v[policy]
                - tol * max(1.0, float(np.abs(v).max())))
        new[same] = policy[same]
        if np.array_equal(new, policy):
            break
        policy = new
    return best


def future_cost(
    costs: np.ndarray, p: float = 1.0, alpha: float = 0.99, tol: float = 1e-10,
    max_sweeps: int = 10000,
) -> tuple[np.ndarray, int, bool]:
    """Anticipated future cost per frame by reverse Gauss-Seidel sweeps.

    Sweeps go from the last row to the first, each row using the values already updated
    in the sweep. A short cycle (a clip's last frames jumping a frame back) contracts only
    by ``alpha^length`` per sweep, so every 8 sweeps without convergence the greedy policy
    of the current values is evaluated exactly (one sparse solve) and its values are taken
    when they shrink the Bellman residual; the sweeps then finish the job, so the result
    is a Gauss-Seidel fixed point either way.

    Parameters
    ----------
    costs : ndarray of float64, shape (l, l)
        ``C_ij >= 0``; ``inf`` where there is no transition.
    p, alpha, tol, max_sweeps : see :class:`DeadEndOptions`.

    Returns
    -------
    m : ndarray of float64, shape (l,)
        ``m_j = min_k (C_jk^p + alpha m_k)`` (``inf`` for a frame without transitions).
    sweeps : int
    converged : bool
    """
    c = np.asarray(costs, dtype=np.float64)
    l = c.shape[0]
    cp = c if p == 1 else np.power(c, p)
    m = np.zeros(l)
    buf = np.empty(l)
    am = np.empty(l)
    converged = False
    sweeps = 0

    for sweeps in range(1, max_sweeps + 1):
        old = m.copy()
        np.multiply(m, alpha, out=am)
        for i in range(l - 1, -1, -1):
            np.add(cp[i], am, out=buf)
            v = buf.min()
            m[i] = v
            am[i] = alpha * v
        fin = np.isfinite(m)
        delta = np.abs(m[fin] - old[fin]).max(initial=0.0)
        scale = max(1.0, float(np.abs(m[fin]).max(initial=0.0)))
        if delta <= tol * scale:
            converged = True
            break
        if sweeps % 8 == 0 and fin.all():
            m = _policy_iteration(cp, m, alpha, tol)
    return m, sweeps, converged


def anticipate(
    p_hat: np.ndarray, costs: np.ndarray, options: DeadEndOptions | None = None
) -> tuple[np.ndarray, dict[str, Any]]:
    """Transition scores before pruning.

    Parameters
    ----------
    p_hat : ndarray of float64, shape (l, l)
        Eq. 8, 0 where there is no transition.
    costs : ndarray of float64, shape (l, l)
        Transition costs, ``inf`` where there is no transition.
    options : DeadEndOptions, optional

    Returns
    -------
    scores : ndarray of float64, shape (l, l)
        ``p_hat`` itself (``"scc"``, ``"none"``) or ``p_hat * exp(C - F)``.
    info : dict
        JSON-able: sweeps, convergence, the range of ``m``.
    """
    opts = options or DeadEndOptions()
    if opts.dead_ends != "future-cost":
        return p_hat, {}
    m, sweeps, ok = future_cost(costs, opts.p, opts.alpha, opts.tol, opts.max_sweeps)
    if not ok:
        log.warning("future cost did not converge in %d sweeps", sweeps)
    mfin = np.isfinite(m)
    with np.errstate(under="ignore", over="ignore", invalid="ignore"):
        col = np.where(mfin, np.exp(-opts.alpha * np.where(mfin, m, 0.0)), 0.0)
        if opts.p == 1:
            # C - F = -alpha m_j depends on the column only: one product
            scores = p_hat * col[None, :]
        else:
            valid = np.isfinite(costs)
            cv = np.where(valid, costs, 0.0)
            scores = np.where(valid, p_hat * np.exp(cv - np.power(cv, opts.p)), 0.0)
            scores *= col[None, :]
    # a row whose every score underflowed keeps eq. 8 so pruning still finds its best
    dead = ~(scores > 0).any(axis=1)
    scores[dead] = p_hat[dead]
    fin = m[np.isfinite(m)]
    info = {"sweeps": int(sweeps), "converged": bool(ok),
            "m_min": float(fin.min(initial=0.0)), "m_max": float(fin.max(initial=0.0))}
    return scores, info


def _reaches(graph: Any, targets: np.ndarray) -> np.ndarray:
    """Boolean mask of frames with a path into ``targets`` (targets included)."""
    from scipy import sparse
    from scipy.sparse.csgraph import breadth_first_order

    l = graph.shape[0]
    # reverse edges plus a super node pointing at every target: one BFS from it
    rev = graph.T.tocsr()
    tgt = np.nonzero(targets)[0]
    extra = sparse.csr_matrix((np.ones(tgt.size), (np.full(tgt.size, l), tgt)),
                              shape=(l + 1, l + 1))
    big = sparse.bmat([[rev, None], [None, sparse.csr_matrix((1, 1))]]).tocsr() + extra
    order = breadth_first_order(big, l, directed=True, return_predecessors=False)
    out = np.zeros(l, bool)
    out[order[order < l]] = True
    return out


def _largest(labels: np.ndarray, n: int) -> int:
    l = labels.size
    sizes = np.bincount(labels, minlength=n)
    first = np.full(n, l)
    np.minimum.at(first, labels, np.arange(l))
    # the largest component; among equals the one holding the earliest frame
    return int(np.lexsort((first, -sizes))[0])


def bridge_sources(segments: Any, lead: int) -> np.ndarray | None:
    """Frames at least ``lead`` frames into their clip, bool (l,): where bridges leave
    (a walk blending into a clip never stands on its first frames); None for no rule."""
    if segments is None or lead <= 0:
        return None
    return np.arange(segments.n_frames) - segments.bounds[segments.label, 0] >= lead


def bridge(jump_map: Any, scores: np.ndarray, costs: np.ndarray,
           sources: np.ndarray | None = None) -> tuple[Any, list[list[Any]]]:
    """Add the cheapest transitions that make a jump map strongly connected.

    Repeatedly, with ``K`` the largest strongly connected component: a source component of
    the frames ``K`` cannot reach gets the cheapest transition from ``K`` into it, then a
    sink component of the frames that cannot reach ``K`` gets the cheapest transition from
    it into ``K``; until one component remains.

    Parameters
    ----------
    jump_map : scipy.sparse.csr_matrix, shape (l, l)
    scores : ndarray of float64, shape (l, l)
        Weights of the new entries (floored to a tiny positive value).
    costs : ndarray of float64, shape (l, l)
        Transition costs (``inf``: none).
    sources : ndarray of bool, shape (l,), optional
        Frames a bridge should leave from (others only when no such bridge exists).
        :func:`restrict` passes the frames at least ``bridge_lead`` frames into their
        segment (:class:`DeadEndOptions`).

    Returns
    -------
    jump_map : scipy.sparse.csr_matrix of float64
        Rows renormalised.
    bridges : list of [int, int, float]
        ``[from, to, cost]`` of every transition added.
    """
    from scipy import sparse
    from scipy.sparse.csgraph import connected_components

    jm = jump_map.tocsr()
    l = jm.shape[0]
    coo = jm.tocoo()
    rows, cols, vals = list(coo.row), list(coo.col), list(coo.data)
    bridges: list[list[Any]] = []
    g = jm
    for _ in range(l):
        n, labels = connected_components(g, directed=True, connection="strong")
        if n == 1:
            break
        k = _largest(labels, n)
        kmask = labels == k
        gb = (g > 0).astype(np.float64)
        from_k = _reaches(gb.T.tocsr(), kmask)  # reachable from K
        to_k = _reaches(gb, kmask)  # can reach K
        cond = sparse.csr_matrix(
            (np.ones(gb.nnz), (labels[gb.tocoo().row], labels[gb.tocoo().col])), shape=(n, n))
        cond.setdiag(0)
        cond.eliminate_zeros()
        indeg = np.asarray((cond > 0).sum(axis=0)).ravel()
        outdeg = np.asarray((cond > 0).sum(axis=1)).ravel()
        comp_of = np.arange(n)
        unreached = np.unique(labels[~from_k])
        stuck = np.unique(labels[~to_k])
        if unreached.size:
            # a source among the unreached components (nothing else leads into it)
            src = [x for x in comp_of[unreached] if indeg[x] == 0] or list(unreached)
            x = int(src[0])
            sub = np.where(kmask[:, None] & (labels == x)[None, :], costs, np.inf)
        else:
            snk = [x for x in comp_of[stuck] if outdeg[x] == 0] or list(stuck)
            x = int(snk[0])
            sub = np.where((labels == x)[:, None] & kmask[None, :], costs, np.inf)
        if sources is not None:
            pref = np.where(sources[:, None], sub, np.inf)
            if np.isfinite(pref).any():
                sub = pref
        flat = int(np.argmin(sub))
        u, v = divmod(flat, l)
        if not np.isfinite(sub[u, v]):
            raise AnalysisError("jump map: components cannot be bridged by any transition")
        # the row holds probabilities scores[u, k] / sum_k scores[u, k]: put the new entry
        # on the same scale (so a factor common to the row changes nothing)
        row = g.getrow(u)
        ref = float(scores[u, row.indices].sum())
        w = float(scores[u, v]) / ref if ref > 0 else 0.0
        row_max = float(row.data.max()) if row.nnz else 1.0
        rows.append(u)
        cols.append(v)
        vals.append(max(w, 1e-12 * row_max))
        bridges.append([int(u), int(v), float(costs[u, v])])
        g = sparse.csr_matrix((np.asarray(vals), (np.asarray(rows), np.asarray(cols))),
                              shape=(l, l))
    return stochastic_csr(np.asarray(rows), np.asarray(cols), np.asarray(vals), l), bridges


def restrict(
    jump_map: Any, scores: np.ndarray, costs: np.ndarray, options: DeadEndOptions | None = None,
    segments: Any = None,
) -> tuple[Any, dict[str, Any]]:
    """Restrict a pruned jump map to its largest strongly connected component.

    Parameters
    ----------
    jump_map : scipy.sparse.csr_matrix, shape (l, l)
        Pruned, row-stochastic.
    scores : ndarray of float64, shape (l, l)
        The scores it was pruned from (weights of bridging transitions).
    costs : ndarray of float64, shape (l, l)
        Transition costs (``inf``: none); choose the redirect targets.
    options : DeadEndOptions, optional
    segments : Segments, optional
        Where clips start (bridges prefer sources ``bridge_lead`` frames in); without it
        bridges leave from anywhere.

    Returns
    -------
    jump_map : scipy.sparse.csr_matrix of float64, shape (l, l)
        Rows sum to 1 (unchanged for ``"none"``).
    info : dict
        JSON-able: ``kept_frames``, ``dropped_frames`` (outside the component),
        ``redirected_frames``, ``removed_transitions``, ``n_components``.
    """
    from scipy import sparse
    from scipy.sparse.csgraph import connected_components

    opts = options or DeadEndOptions()
    jm = jump_map.tocsr()
    l = jm.shape[0]
    if opts.dead_ends == "none":
        n, labels = connected_components(jm, directed=True, connection="strong")
        sizes = np.bincount(labels)
        return jm, {"n_components": int(n), "largest_component": int(sizes.max()),
                    "dropped_frames": [], "redirected_frames": [], "removed_transitions": 0}
    bridges: list[list[Any]] = []
    if opts.dead_ends == "future-cost" and opts.connect:
        jm, bridges = bridge(jm, scores, costs, bridge_sources(segments, opts.bridge_lead))
    n, labels = connected_components(jm, directed=True, connection="strong")
    sizes = np.bincount(labels, minlength=n)
    best = _largest(labels, n)
    kept = labels == best
    if sizes[best] < 2:
        raise AnalysisError("jump map: no cycle of transitions exists")
    coo = jm.tocoo()
    bad = kept[coo.row] & ~kept[coo.col]
    removed = int(bad.sum())
    r, c, data = coo.row[~bad], coo.col[~bad], coo.data[~bad]
    g = sparse.csr_matrix((np.ones(r.size), (r, c)), shape=(l, l))
    drains = _reaches(g, kept)
    redirected = np.nonzero(~drains)[0]
    keep_rows = np.isin(r, redirected, invert=True)
    r, c, data = r[keep_rows], c[keep_rows], data[keep_rows]
    if redirected.size:
        sub = np.where(kept[None, :], costs[redirected], np.inf)
        tgt = np.argmin(sub, axis=1)
        if not np.all(np.isfinite(sub[np.arange(redirected.size), tgt])):
            raise AnalysisError("jump map: a frame has no transition into the kept component")
        r = np.concatenate([r, redirected])
        c = np.concatenate([c, tgt])
        # a redirected row has this single entry: probability 1
        data = np.concatenate([data, np.ones(redirected.size)])
    out = stochastic_csr(r, c, data, l)
    info = {
        "bridges": bridges,
        "n_components": int(n),
        "kept_frames": int(kept.sum()),
        "dropped_frames": np.nonzero(~kept)[0].tolist(),
        "redirected_frames": redirected.tolist(),
        "removed_transitions": removed,
    }
    return out, info


def clip_reachability(jump_map: Any, clips: Any) -> dict[str, Any]:
    """Which clips can reach which through the jump map.

    Parameters
    ----------
    jump_map : scipy.sparse matrix, shape (l, l)
    clips : sequence of Clip

    Returns
    -------
    dict
        ``{"clips": [names], "reach": [[bool]]}``: ``reach[a][b]`` is True when some frame
        of clip ``a`` has a path to some frame of clip ``b``; plus ``"strongly_connected"``
        (every frame reaches every frame).
    """
    from scipy.sparse.csgraph import connected_components

    jm = jump_map.tocsr()
    l = jm.shape[0]
    names = [c.name for c in clips]
    reach = []
    for a in clips:
        # frames reachable from clip a = frames that reach a in the reversed graph
        mask = np.zeros(l, bool)
        mask[a.start : a.stop] = True
        fwd = _reaches(jm.T.tocsr(), mask)
        reach.append([bool(fwd[b.start : b.stop].any()) for b in clips])
    n, _ = connected_components(jm, directed=True, connection="strong")
    return {"clips": names, "reach": reach, "strongly_connected": bool(n == 1)}

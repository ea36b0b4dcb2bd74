"""Sparse candidate jump map for very long inputs (tens of thousands of frames).

The dense path keeps several ``l x l`` float64 matrices (distances, probabilities, eq. 8,
costs, scores): 3.2 GB each at 20,000 frames. Above ``sparse_threshold`` frames (or with
``jump_map_mode="sparse"``) :func:`jump_map` instead evaluates only a candidate set of
transitions and never stores anything dense beyond ``O(l * sparse_neighbors)``:

1. Candidates: every frame ``i`` gets its ``sparse_neighbors`` nearest frames ``j`` in the
   scaled weight space ``z = [w / sigma, w* / sigma*]`` (a ``scipy.spatial.cKDTree``),
   queried at ``z[i + 1]`` (the argument of eq. 3/6 is ``D_{i+1,j}``) or, for a segment's
   last frame, at ``z[i]`` against the predecessors of ``j`` (the dense path's fallback
   ``D_{i,j-1}``), plus the natural successor. With the default L1 metric, no filter and
   ``q = q* = 0`` the transition cost is exactly the L1 distance in ``z``, so the
   candidates are exactly each row's cheapest transitions; otherwise (L2, ``q > 0``, the
   diagonal filter) the tree ranks by the same scaled space and the candidates' costs are
   then computed exactly.
2. Sigma (relative mode): the mean non-zero distance over all pairs, computed exactly
   without pairs for L1 (per dimension from the sorted values) and from a fixed sample of
   200,000 pairs for L2 or a filtered ``D``.
3. Probabilities and eq. 8 on the candidates; a row's normaliser of eq. 3/6 is the sum over
   its candidates. With ``q = q* = 0`` the normaliser cancels in pruning and the final row
   normalisation, so only ``q > 0`` is affected (slightly larger ``P``).
4. Future cost (Schödl's min-form recursion) restricted to the candidate graph, solved
   exactly by policy iteration (each evaluation one sparse solve).
5. Pruning with the same rules as the dense path (local maxima along the row, whose
   neighbours ``j +- 1`` are evaluated exactly even when they are not candidates,
   threshold, top-k, natural successor kept, rows renormalised).
6. Dead ends: bridging of strongly connected components and restriction to the largest
   one, as in :mod:`.deadends`, searching bridges and redirects first among the
   candidates and otherwise with a tree query between the two frame sets.

The loop table (:mod:`.loops`) already works on the sparse map and its sparse costs.
"""

from __future__ import annotations

import logging
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from ..errors import AnalysisError
from ._segments import Segments
from .deadends import DeadEndOptions
from .jumpmap import JumpMapOptions

__all__ = ["SparseOptions", "jump_map", "use_sparse"]

log = logging.getLogger("assetjump.analysis.sparse")

MODES = ("auto", "dense", "sparse")


@dataclass(frozen=True)
class SparseOptions:
    """Choice between the dense and the sparse candidate jump map.

    Attributes
    ----------
    jump_map_mode : {"auto", "dense", "sparse"}
        ``"auto"`` (default): sparse when the animation has more than ``sparse_threshold``
        frames.
    sparse_threshold : int
        Frame count above which ``"auto"`` takes the sparse path (default 4096: the dense
        path then holds about six ``l x l`` float64 matrices, 800 MB).
    sparse_neighbors : int
        Candidate transitions per frame besides its natural successor (>= 1).
    """

    jump_map_mode: str = "auto"
    sparse_threshold: int = 4096
    sparse_neighbors: int = 32

    def __post_init__(self) -> None:
        if self.jump_map_mode not in MODES:
            raise AnalysisError(
                f"jump_map_mode: expected auto, dense or sparse, got {self.jump_map_mode!r}")
        for name, low in (("sparse_threshold", 0), ("sparse_neighbors", 1)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < low:
                raise AnalysisError(f"{name}: expected an integer >= {low}, got {v!r}")

    def to_json(self) -> dict[str, Any]:
        return {k: (int(v) if isinstance(v, np.integer) else v) for k, v in asdict(self).items()}


def use_sparse(n_frames: int, options: SparseOptions) -> bool:
    """Whether :func:`jump_map` (not the dense stages) handles ``n_frames`` frames."""
    if options.jump_map_mode == "auto":
        return n_frames > options.sparse_threshold
    return options.jump_map_mode == "sparse"


# -- distances of arbitrary frame pairs --------------------------------------------------

class _Pairs:
    """Exact ``D``/``D*`` (optionally filtered), arguments and scores of frame pairs."""

    def __init__(self, w: np.ndarray, ws: np.ndarray, segments: Segments,
                 opts: JumpMapOptions) -> None:
        self.w, self.ws, self.seg, self.opts = w, ws, segments, opts
        self.taps = int(opts.filter_taps)
        self.sigma = 1.0
        self.sigma_s = 1.0

    def _raw(self, m: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        if m.shape[1] == 0:
            return np.zeros(a.size)
        diff = m[a] - m[b]
        if self.opts.metric == "l1":
            return np.abs(diff).sum(axis=1)
        return np.sqrt(np.einsum("ij,ij->i", diff, diff))

    def distance(self, m: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """``D_ab`` for index arrays ``a``, ``b`` (the binomial filter when enabled)."""
        if self.taps <= 0:
            return self._raw(m, a, b)
        from math import comb

        l = m.shape[0]
        lab = self.seg.label
        acc = np.zeros(a.size)
        wsum = np.zeros(a.size)
        for k in range(-self.taps, self.taps):
            coef = comb(2 * self.taps - 1, k + self.taps) / 2.0 ** (2 * self.taps - 1)
            sa, sb = a + k, b + k
            ok = (sa >= 0) & (sa < l) & (sb >= 0) & (sb < l)
            ok[ok] &= (lab[sa[ok]] == lab[a[ok]]) & (lab[sb[ok]] == lab[b[ok]])
            if ok.any():
                acc[ok] += coef * self._raw(m, sa[ok], sb[ok])
                wsum[ok] += coef
        return acc / wsum

    def argument_frames(self, i: np.ndarray, j: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Frame pair whose distance is transition ``i -> j``'s argument (``D_{i+1,j}``)."""
        succ, pred = self.seg.successor, self.seg.predecessor
        has = succ[i] >= 0
        a = np.where(has, succ[i], i)
        b = np.where(has | (pred[j] < 0), j, pred[j])
        return a, b

    def arguments(self, i: np.ndarray, j: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``x = D_{i+1,j} / sigma`` and ``x* = D*_{i+1,j} / sigma*``."""
        a, b = self.argument_frames(i, j)
        return (self.distance(self.w, a, b) / self.sigma,
                self.distance(self.ws, a, b) / self.sigma_s)

    def cost(self, x: np.ndarray, xs: np.ndarray) -> np.ndarray:
        from .jumpmap import _log_mix

        q, qs = self.opts.q, self.opts.q_star
        if q == 0 and qs == 0:
            return x + xs
        return np.maximum(-(_log_mix(q, x) + _log_mix(qs, xs)), 0.0)


def _mean_nonzero(pairs: _Pairs, m: np.ndarray) -> float:
    """Mean of the non-zero off-diagonal entries of the (filtered) distance matrix."""
    l, c = m.shape
    if c == 0:
        return 1.0
    if pairs.opts.metric == "l1" and pairs.taps <= 0:
        srt = np.sort(m, axis=0)
        coef = 2.0 * np.arange(l) - (l - 1)
        total = 2.0 * float((coef @ srt).sum())  # ordered pairs i != j
        _, counts = np.unique(m, axis=0, return_counts=True)
        n_zero = float((counts.astype(np.float64) * (counts - 1)).sum())
        n = l * (l - 1) - n_zero
        return total / n if n > 0 and total > 0 else 1.0
    rng = np.random.default_rng(0)
    n = min(200_000, l * (l - 1))
    a = rng.integers(0, l, n)
    b = (a + rng.integers(1, l, n)) % l
    d = pairs.distance(m, a, b)
    d = d[d > 0]
    return float(d.mean()) if d.size else 1.0


# -- candidate search ------------------------------------------------------------------

def _query(z: np.ndarray, segments: Segments, src: np.ndarray, tgt_mask: np.ndarray,
           k: int, p: float) -> tuple[np.ndarray, np.ndarray]:
    """Candidate pairs ``(i, j)``, ``i`` in ``src``, ``j`` in the target mask, near in z."""
    from scipy.spatial import cKDTree

    succ, pred = segments.successor, segments.predecessor
    rows: list[np.ndarray] = []
    cols: list[np.ndarray] = []
    has = succ[src] >= 0
    tgt = np.nonzero(tgt_mask)[0]
    # rows with a successor: nearest targets j to z[i + 1]
    if has.any() and tgt.size:
        kk = min(k + 1, tgt.size)
        _, nn = cKDTree(z[tgt]).query(z[succ[src[has]]], k=kk, p=p)
        nn = tgt[np.asarray(nn).reshape(-1, kk)]
        rows.append(np.repeat(src[has], kk))
        cols.append(nn.ravel())
    # segment ends: nearest m to z[i]; candidates succ(m) (compared through its
    # predecessor m) and m itself when it starts a segment
    ends = src[~has]
    if ends.size:
        sm = succ >= 0
        via_succ = np.nonzero(sm)[0]
        via_succ = via_succ[tgt_mask[succ[via_succ]]]
        starts = np.nonzero((pred < 0) & tgt_mask)[0]
        for pool, to_j in ((via_succ, succ), (starts, None)):
            if pool.size == 0:
                continue
            kk = min(k + 1, pool.size)
            _, nn = cKDTree(z[pool]).query(z[ends], k=kk, p=p)
            nn = pool[np.asarray(nn).reshape(-1, kk)].ravel()
            rows.append(np.repeat(ends, kk))
            cols.append(to_j[nn] if to_j is not None else nn)
    if not rows:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    r = np.concatenate(rows).astype(np.int64)
    c = np.concatenate(cols).astype(np.int64)
    keep = r != c
    return r[keep], c[keep]


def _unique_pairs(r: np.ndarray, c: np.ndarray, l: int) -> tuple[np.ndarray, np.ndarray]:
    key = np.unique(r * l + c)
    return key // l, key % l


def _row_argmin(vals: np.ndarray, indptr: np.ndarray) -> np.ndarray:
    """Position (into ``vals``) of each CSR row's first minimum; rows are non-empty."""
    starts = indptr[:-1]
    rmin = np.minimum.reduceat(vals, starts)
    rows = np.repeat(np.arange(starts.size), np.diff(indptr))
    hit = np.nonzero(vals <= rmin[rows])[0]
    _, first = np.unique(rows[hit], return_index=True)
    return hit[first]


def _future_cost(cp: Any, alpha: float, tol: float, max_iter: int = 200
                 ) -> tuple[np.ndarray, int, bool]:
    """``m_i = min_j (cp_ij + alpha m_j)`` over a CSR matrix's entries, by policy iteration."""
    from scipy import sparse
    from scipy.sparse.linalg import spsolve

    l = cp.shape[0]
    data, cols, indptr = cp.data, cp.indices, cp.indptr
    m = np.zeros(l)
    pos = _row_argmin(data + alpha * m[cols], indptr)
    eye = sparse.identity(l, format="csc")
    for it in range(1, max_iter + 1):
        a = eye - alpha * sparse.csc_matrix((np.ones(l), (np.arange(l), cols[pos])),
                                            shape=(l, l))
        m = np.asarray(spsolve(a, data[pos]), dtype=np.float64)
        vals = data + alpha * m[cols]
        new = _row_argmin(vals, indptr)
        # switch only where strictly better, so ties cannot make the policy cycle
        better = vals[new] < vals[pos] - tol * max(1.0, float(np.abs(m).max()))
        if not better.any():
            return m, it, True
        pos = np.where(better, new, pos)
    return m, max_iter, False


def _csr(r: np.ndarray, c: np.ndarray, v: np.ndarray, l: int) -> Any:
    from scipy import sparse

    m = sparse.csr_matrix((v, (r, c)), shape=(l, l))
    m.sort_indices()
    return m


def jump_map(
    weights: np.ndarray,
    velocity_weights: np.ndarray,
    segments: Segments,
    jm_options: JumpMapOptions,
    de_options: DeadEndOptions,
    options: SparseOptions,
    frame_rate: float = 30.0,
) -> tuple[Any, Any, float, float, dict[str, Any], dict[str, Any], dict[str, Any]]:
    """The pruned, dead-end-free jump map of a long animation from sparse candidates.

    Parameters
    ----------
    weights : ndarray of float, shape (l, c)
    velocity_weights : ndarray of float, shape (l, c*)
    segments : Segments
    jm_options, de_options : JumpMapOptions, DeadEndOptions
        The same options as the dense stages (see the module docstring for where the
        sparse path approximates).
    options : SparseOptions
    frame_rate : float
        For the dead-end options' minimum cycle length in seconds.

    Returns
    -------
    jump_map : scipy.sparse.csr_matrix of float64, shape (l, l)
        Rows sum to 1, no self loops.
    costs : scipy.sparse.csr_matrix of float64, shape (l, l)
        Transition costs with the jump map's sparsity.
    sigma, sigma_star : float
        Resolved values.
    future_cost_info, dead_end_info, sparse_info : dict
        JSON-able diagnostics.
    """
    from scipy.sparse.csgraph import connected_components

    from .deadends import (
        _largest,
        _reaches,
        bridge_sources,
        motion_arc,
        near_transitions,
        stochastic_csr,
    )

    l = weights.shape[0]
    w = np.ascontiguousarray(weights, dtype=np.float64)
    ws = np.ascontiguousarray(velocity_weights, dtype=np.float64)
    pairs = _Pairs(w, ws, segments, jm_options)
    opts = jm_options
    sig = (float(opts.sigma) if opts.sigma_mode == "absolute"
           else float(opts.sigma) * _mean_nonzero(pairs, w))
    sig_s = (float(opts.sigma_star) if opts.sigma_star_mode == "absolute"
             else float(opts.sigma_star) * _mean_nonzero(pairs, ws))
    pairs.sigma, pairs.sigma_s = sig, sig_s
    # one scaled space whose L1 distance is the default transition cost
    z = np.hstack([w / sig, ws / sig_s])
    if z.shape[1] == 0:
        z = np.zeros((l, 1))
    p_norm = 1.0 if opts.metric == "l1" else 2.0
    everyone = np.ones(l, bool)
    frames = np.arange(l)
    r, c = _query(z, segments, frames, everyone, int(options.sparse_neighbors), p_norm)
    succ = segments.successor
    has = succ >= 0
    r = np.concatenate([r, frames[has]])
    c = np.concatenate([c, succ[has]])
    r, c = _unique_pairs(r, c, l)
    x, xs = pairs.arguments(r, c)
    cost = pairs.cost(x, xs)

    # eq. 3, 6, 8 on the candidates: per row the smallest argument (for exp's range) and
    # the normaliser over the candidates
    def normalisers(i: np.ndarray, xx: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        lo = np.full(l, np.inf)
        np.minimum.at(lo, i, xx)
        lo[~np.isfinite(lo)] = 0.0
        z_row = np.bincount(i, weights=np.exp(-(xx - lo[i])), minlength=l)
        z_row[z_row <= 0] = 1.0
        return lo, z_row

    norm_p = normalisers(r, x)
    norm_ps = normalisers(r, xs)
    # skips and short in-clip cycles (deadends.near_transitions), as in the dense path: out
    # of the future cost, scored for pruning (row maxima, neighbours), dropped after it
    far = ~near_transitions(r, c, segments, de_options, frame_rate, motion_arc(w, segments))
    far |= ~(np.bincount(r, weights=far, minlength=l) > 0)[r]  # a row keeps some transition

    def p_hat_of(pp: np.ndarray, pps: np.ndarray) -> np.ndarray:
        return (opts.q + (1 - opts.q) * pp) * (opts.q_star + (1 - opts.q_star) * pps)

    order_ptr = np.concatenate([[0], np.cumsum(np.bincount(r, minlength=l))])
    fc_info: dict[str, Any] = {}
    m_col = np.ones(l)
    if de_options.dead_ends == "future-cost":
        cp = _csr(r[far], c[far], (cost if de_options.p == 1
                                   else np.power(cost, de_options.p))[far], l)
        # _csr sorts by (row, col) like r, c (np.unique order): data aligned with r, c
        m, it, ok = _future_cost(cp, float(de_options.alpha), float(de_options.tol))
        if not ok:
            log.warning("sparse future cost: policy iteration did not settle")
        with np.errstate(under="ignore"):
            m_col = np.exp(-de_options.alpha * m)
        fc_info = {"method": "policy iteration on the candidates", "iterations": int(it),
                   "converged": bool(ok), "m_min": float(m.min()), "m_max": float(m.max())}

    def scores_of(i: np.ndarray, j: np.ndarray, xx: np.ndarray, xxs: np.ndarray,
                  cc: np.ndarray) -> np.ndarray:
        pp = np.exp(-(xx - norm_p[0][i])) / norm_p[1][i]
        pps = np.exp(-(xxs - norm_ps[0][i])) / norm_ps[1][i]
        ph = p_hat_of(pp, pps)
        sc = ph * m_col[j]
        if de_options.dead_ends == "future-cost" and de_options.p != 1:
            sc *= np.exp(cc - np.power(cc, de_options.p))
        # a row whose every score underflowed keeps eq. 8 so pruning still finds its best
        return np.where(dead_row[i], ph, sc)

    dead_row = np.zeros(l, bool)
    with np.errstate(under="ignore", over="ignore"):
        s = scores_of(r, c, x, xs, cost)
        dead_row = ~(np.bincount(r, weights=(s > 0).astype(np.float64), minlength=l) > 0)
        if dead_row.any():
            s = scores_of(r, c, x, xs, cost)

    # pruning (same rules as jumpmap.prune)
    keep = s > 0
    rowmax = np.zeros(l)
    np.maximum.at(rowmax, r, s)
    if opts.threshold > 0:
        keep &= s >= opts.threshold * rowmax[r]
    if opts.local_maxima:
        pred = segments.predecessor
        for side in (-1, 1):
            nb = c + side
            valid = (pred[c] >= 0) if side < 0 else (succ[c] >= 0)
            at_self = valid & (nb == r)
            # the excluded self loop is no neighbour: compare across it
            nb = np.where(at_self, r + side, nb)
            valid &= ~at_self | ((pred[r] >= 0) if side < 0 else (succ[r] >= 0))
            idx = np.nonzero(valid & keep)[0]
            if idx.size:
                xn, xsn = pairs.arguments(r[idx], nb[idx])
                with np.errstate(under="ignore", over="ignore"):
                    sn = scores_of(r[idx], nb[idx], xn, xsn, pairs.cost(xn, xsn))
                keep[idx] &= s[idx] >= sn
    is_succ = has[r] & (c == succ[r])
    if 0 < opts.top_k < l:
        masked = np.where(keep & ~is_succ, s, 0.0)
        # rank within rows: descending score
        order = np.lexsort((-masked, r))  # by row, descending score within a row
        kth_pos = order[np.minimum(order_ptr[:-1] + opts.top_k - 1, order_ptr[1:] - 1)]
        kth = np.where(np.diff(order_ptr) >= opts.top_k, masked[kth_pos], 0.0)
        keep &= masked >= kth[r]
    keep |= is_succ
    empty = np.bincount(r, weights=keep.astype(np.float64), minlength=l) == 0
    if empty.any():
        best = _row_argmin(-s, order_ptr)
        keep[best[empty]] = True
    keep &= s > 0
    keep &= far
    lost = np.bincount(r, weights=keep.astype(np.float64), minlength=l) == 0
    if lost.any():
        best = _row_argmin(np.where(far & (s > 0), -s, np.inf), order_ptr)
        keep[best[lost]] = True
    kr, kc, kd, kcost = r[keep], c[keep], s[keep], cost[keep]
    sums = np.bincount(kr, weights=kd, minlength=l)
    if np.any(sums <= 0):
        bad = int(np.nonzero(sums <= 0)[0][0])
        raise AnalysisError(f"jump map: frame {bad} has no transition with a positive score")

    # dead ends: bridge components, restrict to the largest one
    cand_cost = _csr(r, c, cost + 0.0, l)  # every candidate, for bridges and redirects

    def cheapest(src_mask: np.ndarray, tgt_mask: np.ndarray, per_row: bool
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        sub = cand_cost[np.nonzero(src_mask)[0]]
        rr = np.nonzero(src_mask)[0][np.repeat(np.arange(sub.shape[0]), np.diff(sub.indptr))]
        ok = tgt_mask[sub.indices]
        rr, cc, vv = rr[ok], sub.indices[ok].astype(np.int64), sub.data[ok]
        need = src_mask.copy()
        if per_row:
            need[rr] = False
        elif rr.size:
            need[:] = False
        miss = np.nonzero(need)[0]
        if miss.size:
            qr, qc = _query(z, segments, miss, tgt_mask, 4, p_norm)
            qx, qxs = pairs.arguments(qr, qc)
            rr = np.concatenate([rr, qr])
            cc = np.concatenate([cc, qc])
            vv = np.concatenate([vv, pairs.cost(qx, qxs)])
        return rr, cc, vv

    bridges: list[list[Any]] = []
    de_info: dict[str, Any]
    jm = _csr(kr, kc, kd / sums[kr], l)
    if de_options.dead_ends == "none":
        n, labels = connected_components(jm, directed=True, connection="strong")
        de_info = {"n_components": int(n), "largest_component": int(np.bincount(labels).max()),
                   "dropped_frames": [], "redirected_frames": [], "removed_transitions": 0}
    else:
        # arrays, grown only by the few bridges (no per-transition Python objects)
        ar, ac = kr.astype(np.int64), kc.astype(np.int64)
        av, acost = kd / sums[kr], kcost.astype(np.float64)
        if de_options.dead_ends == "future-cost" and de_options.connect:
            lead = bridge_sources(segments, de_options.bridge_lead)
            g = jm
            for _ in range(l):
                n, labels = connected_components(g, directed=True, connection="strong")
                if n == 1:
                    break
                kmask = labels == _largest(labels, n)
                gb = (g > 0).astype(np.float64)
                from_k = _reaches(gb.T.tocsr(), kmask)
                to_k = _reaches(gb, kmask)
                gc = gb.tocoo()
                cond = _csr(labels[gc.row], labels[gc.col], np.ones(gc.nnz), n)
                cond.setdiag(0)
                cond.eliminate_zeros()
                indeg = np.asarray((cond > 0).sum(axis=0)).ravel()
                outdeg = np.asarray((cond > 0).sum(axis=1)).ravel()
                unreached = np.unique(labels[~from_k])
                if unreached.size:
                    # a source among the unreached components (nothing else leads into it)
                    x_lab = int(([x for x in unreached if indeg[x] == 0] or list(unreached))[0])
                    src_m, tgt_m = kmask, labels == x_lab
                else:
                    stuck = np.unique(labels[~to_k])
                    x_lab = int(([x for x in stuck if outdeg[x] == 0] or list(stuck))[0])
                    src_m, tgt_m = labels == x_lab, kmask
                br, bc, bv = cheapest(src_m, tgt_m, per_row=False)
                if lead is not None and lead[br].any():  # as deadends.bridge's sources
                    br, bc, bv = br[lead[br]], bc[lead[br]], bv[lead[br]]
                if br.size == 0:
                    raise AnalysisError("jump map: components cannot be bridged by any transition")
                b = int(np.lexsort((bc, br, bv))[0])
                u, v = int(br[b]), int(bc[b])
                # on the row's scale, like deadends.bridge: score / sum of the row's scores
                row = g.getrow(u)
                ri = np.full(row.nnz + 1, u)
                rj = np.concatenate([row.indices, [v]]).astype(np.int64)
                rx, rxs = pairs.arguments(ri, rj)
                with np.errstate(under="ignore", over="ignore"):
                    rs = scores_of(ri, rj, rx, rxs, pairs.cost(rx, rxs))
                ref = float(rs[:-1].sum())
                wgt = float(rs[-1]) / ref if ref > 0 else 0.0
                row_max = float(row.data.max()) if row.nnz else 1.0
                ar, ac = np.append(ar, u), np.append(ac, v)
                av = np.append(av, max(wgt, 1e-12 * row_max))
                acost = np.append(acost, float(bv[b]))
                bridges.append([u, v, float(bv[b])])
                g = _csr(ar, ac, av, l)
            jm = g
        n, labels = connected_components(jm, directed=True, connection="strong")
        best_c = _largest(labels, n)
        kept = labels == best_c
        if kept.sum() < 2:
            raise AnalysisError("jump map: no cycle of transitions exists")
        bad = kept[ar] & ~kept[ac]
        removed = int(bad.sum())
        ar, ac, av, acost = ar[~bad], ac[~bad], av[~bad], acost[~bad]
        gg = _csr(ar, ac, np.ones(ar.size), l)
        drains = _reaches(gg, kept)
        redirected = np.nonzero(~drains)[0]
        if redirected.size:
            stay = ~np.isin(ar, redirected)
            ar, ac, av, acost = ar[stay], ac[stay], av[stay], acost[stay]
            red_mask = np.zeros(l, bool)
            red_mask[redirected] = True
            rr, cc, vv = cheapest(red_mask, kept, per_row=True)
            o = np.lexsort((cc, vv, rr))
            rr, cc, vv = rr[o], cc[o], vv[o]
            first = np.unique(rr, return_index=True)[1]
            if first.size != redirected.size:
                raise AnalysisError("jump map: a frame has no transition into the kept component")
            ar = np.concatenate([ar, rr[first]])
            ac = np.concatenate([ac, cc[first]])
            av = np.concatenate([av, np.ones(first.size)])
            acost = np.concatenate([acost, vv[first]])
        jm = stochastic_csr(ar, ac, av, l)
        kr, kc, kcost = ar, ac, acost
        de_info = {"bridges": bridges, "n_components": int(n), "kept_frames": int(kept.sum()),
                   "dropped_frames": np.nonzero(~kept)[0].tolist(),
                   "redirected_frames": redirected.tolist(), "removed_transitions": removed}
    costs = _csr(kr, kc, kcost, l)
    if costs.nnz != jm.nnz or not np.array_equal(costs.indices, jm.indices):
        raise AnalysisError("jump map: internal error, costs and transitions differ")
    info = {"candidates": int(r.size), "neighbors": int(options.sparse_neighbors),
            "exact_candidates": bool(opts.metric == "l1" and opts.filter_taps == 0
                                     and opts.q == 0 and opts.q_star == 0)}
    return jm, costs, sig, sig_s, fc_info, de_info, info


def stored_costs(analysis: Any) -> Any:
    """Transition costs of a long analysis at its jump map's entries, or None.

    For an analysis the sparse path would produce (by its frame count and stored
    ``sparse`` options) the costs are evaluated pair by pair from the stored weights and
    the recorded sigma values, never through a dense ``l x l`` cost matrix.

    Parameters
    ----------
    analysis : Analysis

    Returns
    -------
    scipy.sparse.csr_matrix of float64, shape (l, l), or None
        Same ``indptr``/``indices`` as ``analysis.jump_map``; None when the dense
        recomputation applies (short input, or sigma values not recorded).
    """
    opts = analysis.options
    raw = dict(opts.get("sparse", {}))
    names = set(SparseOptions.__dataclass_fields__)
    sp = SparseOptions(**{k: v for k, v in raw.items() if k in names})
    jm_raw = dict(opts.get("jump_map", {}))
    if (not use_sparse(analysis.n_frames, sp) or "sigma_value" not in jm_raw
            or "sigma_star_value" not in jm_raw):
        return None
    from .jumpmap import _options_of, _segments_of

    jm_opts = _options_of(analysis)
    segments = _segments_of(analysis)
    pairs = _Pairs(np.asarray(analysis.weights, np.float64),
                   np.asarray(analysis.velocity_weights, np.float64), segments, jm_opts)
    pairs.sigma = float(jm_raw["sigma_value"])
    pairs.sigma_s = float(jm_raw["sigma_star_value"])
    jm = analysis.jump_map.tocsr()
    rows = np.repeat(np.arange(jm.shape[0]), np.diff(jm.indptr))
    x, xs = pairs.arguments(rows, jm.indices.astype(np.int64))
    from scipy import sparse

    return sparse.csr_matrix((pairs.cost(x, xs), jm.indices.copy(), jm.indptr.copy()),
                             shape=jm.shape)

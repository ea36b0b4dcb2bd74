"""Frame distances, transition probabilities, the jump map and its pruning (eq. 2-3, 5-8).

Definitions (``w`` position weights, ``w*`` velocity weights, frames ``0..l-1``)::

    D_ij  = sum_k |w_ik - w_jk|          (eq. 2; L2 with metric="l2")
    D*_ij = sum_k |w*_ik - w*_jk|        (eq. 5)
    P_ij  ~ exp(-D_{i+1,j} / sigma)      (eq. 3, normalised per row)
    P*_ij ~ exp(-D*_{i+1,j} / sigma*)    (eq. 6, normalised per row)
    P^_ij = [q + (1 - q) P_ij] [q* + (1 - q*) P*_ij]      (eq. 8; eq. 7 is q = q* = 0)

Jumping ``i -> j`` costs the distance between ``i``'s successor and ``j``: after the jump we
see ``j`` where we expected ``i + 1``. Following the equation (not the paper's prose in 3.3),
``q = 1`` drops the position term and ``q* = 1`` the velocity term. ``i + 1`` is the natural
successor inside ``i``'s segment (clip); a segment's last frame has none, and its row uses
``D_{i, j-1}`` instead: jump to a frame whose predecessor looks like ``i`` (``D_ij`` for a
``j`` that starts a segment and so has no predecessor). Self loops ``i -> i`` are
never transitions.

Transition cost (what synthesis records and steers by, what the future cost and the loop
table sum)::

    C_ij = -log([q + (1 - q) exp(-D_{i+1,j}/sigma)] [q* + (1 - q*) exp(-D*_{i+1,j}/sigma*)])

i.e. minus the log of eq. 8 before the per-row normalisation; with ``q = q* = 0`` it is
``D_{i+1,j}/sigma + D*_{i+1,j}/sigma*``. The natural successor costs exactly 0.

Sigma: ``sigma_mode="relative"`` (default) multiplies ``sigma`` by the mean non-zero entry of
``D`` (``D*`` for ``sigma*``); ``"absolute"`` uses it as is. The resolved values are recorded.

Optional dynamics-preserving filter (Schödl et al. 2000): ``filter_taps = m > 0`` replaces
``D_ij`` by ``sum_{k=-m}^{m-1} b_k D_{i+k, j+k}`` with binomial weights ``b``, over the
offsets that stay inside both frames' segments (weights renormalised).

Pruning (:func:`prune`): keep entries that are local maxima along their row (neighbours in
the same segment), at least ``threshold`` times the row's maximum, and among the ``top_k``
largest (ties kept); the natural successor is always kept; rows are renormalised to sum 1.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from ..errors import AnalysisError
from ._segments import Segments

if TYPE_CHECKING:
    from .result import Analysis

__all__ = [
    "DenseJumpMap",
    "JumpMapOptions",
    "binomial_filter",
    "check_costs",
    "dense",
    "distances",
    "matrices",
    "prune",
    "recompute_costs",
    "transition_costs",
]


@dataclass(frozen=True)
class JumpMapOptions:
    """Options of the jump-map stage (see the module docstring for the formulas).

    Attributes
    ----------
    metric : {"l1", "l2"}
        Distance of weight vectors: the paper's L1 (default) or Euclidean.
    sigma, sigma_star : float
        Mapping parameters of eq. 3 and 6 (> 0).
    sigma_mode, sigma_star_mode : {"relative", "absolute"}
        ``"relative"``: multiples of the mean non-zero distance (default).
    q, q_star : float
        Emphasis of eq. 8 in [0, 1]; ``q = 1`` ignores positions, ``q* = 1`` velocities.
    filter_taps : int
        Half width ``m`` of the diagonal binomial filter; 0 (default) is off.
    local_maxima : bool
        Keep only local maxima along each row.
    threshold : float
        Keep entries >= ``threshold`` * row maximum (0 disables).
    top_k : int
        Keep at most the ``top_k`` best entries per row besides the natural successor
        (0 disables).
    history : int
        ``m`` of section 2.1: synthesis avoids revisiting the last ``m`` frames (recorded,
        used by synthesis).
    """

    metric: str = "l1"
    sigma: float = 0.1
    sigma_mode: str = "relative"
    sigma_star: float = 0.1
    sigma_star_mode: str = "relative"
    q: float = 0.0
    q_star: float = 0.0
    filter_taps: int = 0
    local_maxima: bool = True
    threshold: float = 0.01
    top_k: int = 8
    history: int = 3

    def __post_init__(self) -> None:
        if self.metric not in ("l1", "l2"):
            raise AnalysisError(f"metric: expected 'l1' or 'l2', got {self.metric!r}")
        for name in ("sigma", "sigma_star"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and np.isfinite(v) and v > 0):
                raise AnalysisError(f"{name}: expected a finite number > 0, got {v!r}")
            mode = getattr(self, f"{name}_mode")
            if mode not in ("relative", "absolute"):
                raise AnalysisError(
                    f"{name}_mode: expected 'relative' or 'absolute', got {mode!r}"
                )
        for name in ("q", "q_star"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and 0 <= v <= 1):
                raise AnalysisError(f"{name}: expected a number in [0, 1], got {v!r}")
        for name in ("filter_taps", "top_k", "history"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 0:
                raise AnalysisError(f"{name}: expected an integer >= 0, got {v!r}")
        if not (isinstance(self.threshold, (int, float)) and 0 <= self.threshold <= 1):
            raise AnalysisError(f"threshold: expected a number in [0, 1], got {self.threshold!r}")

    def to_json(self) -> dict[str, Any]:
        return {k: (int(v) if isinstance(v, np.integer) else v) for k, v in asdict(self).items()}


@dataclass(frozen=True, eq=False)
class DenseJumpMap:
    """The dense matrices of the jump-map stage, float64 shape (l, l) each.

    Attributes
    ----------
    D, D_star : distances used (after the optional filter).
    P, P_star : eq. 3 and 6, rows normalised; 0 where no transition exists.
    P_hat : eq. 8, unpruned (not row-stochastic).
    cost : transition costs ``C_ij``; ``inf`` where no transition exists.
    sigma, sigma_star : float
        Resolved absolute values.
    """

    D: np.ndarray
    D_star: np.ndarray
    P: np.ndarray
    P_star: np.ndarray
    P_hat: np.ndarray
    cost: np.ndarray
    sigma: float
    sigma_star: float


def distances(weights: np.ndarray, metric: str = "l1") -> np.ndarray:
    """Pairwise distances of weight vectors (eq. 2 / 5).

    Parameters
    ----------
    weights : ndarray of float, shape (l, c)
    metric : {"l1", "l2"}

    Returns
    -------
    ndarray of float64, shape (l, l)
        Symmetric, zero diagonal; all zeros when ``c == 0``.
    """
    from scipy.spatial.distance import cdist

    w = np.ascontiguousarray(weights, dtype=np.float64)
    if w.shape[1] == 0:
        return np.zeros((w.shape[0], w.shape[0]))
    return cdist(w, w, metric="cityblock" if metric == "l1" else "euclidean")


def binomial_filter(d: np.ndarray, segments: Segments, taps: int) -> np.ndarray:
    """Schödl's dynamics-preserving diagonal filter of a distance matrix.

    Parameters
    ----------
    d : ndarray of float64, shape (l, l)
    segments : Segments
        Offsets never leave a frame's segment.
    taps : int
        Half width ``m``; weights ``binom(2m-1, k+m) / 2^(2m-1)`` for ``k = -m..m-1``.

    Returns
    -------
    ndarray of float64, shape (l, l)
    """
    if taps <= 0:
        return d
    from math import comb

    l = d.shape[0]
    idx = np.arange(l)
    lab = segments.label
    acc = np.zeros_like(d)
    wsum = np.zeros_like(d)
    for k in range(-taps, taps):
        b = comb(2 * taps - 1, k + taps) / 2.0 ** (2 * taps - 1)
        src = idx + k
        ok = (src >= 0) & (src < l)
        ok[ok] &= lab[src[ok]] == lab[idx[ok]]
        s = np.where(ok, src, 0)
        valid = ok[:, None] & ok[None, :]
        acc += np.where(valid, b * d[np.ix_(s, s)], 0.0)
        wsum += np.where(valid, b, 0.0)
    return acc / wsum


def _resolve_sigma(value: float, mode: str, d: np.ndarray) -> float:
    if mode == "absolute":
        return float(value)
    nz = d[d > 0]
    return float(value) * (float(nz.mean()) if nz.size else 1.0)


def _arguments(d: np.ndarray, segments: Segments) -> np.ndarray:
    """``A_ij = D_{i+1,j}`` (or the segment-end fallback); ``inf`` where no transition."""
    l = d.shape[0]
    succ = segments.successor
    pred = segments.predecessor
    has = succ >= 0
    a = d[np.where(has, succ, np.arange(l))]
    ends = np.nonzero(~has)[0]
    if ends.size:
        # D_{i, j-1}; a segment's first frame has no predecessor and is compared itself
        a[ends] = d[np.ix_(ends, np.where(pred >= 0, pred, np.arange(l)))]
    a[np.arange(l), np.arange(l)] = np.inf
    return a


def _row_softmax_inplace(x: np.ndarray) -> np.ndarray:
    """``exp(-x)`` normalised per row, in place (``inf`` entries become 0)."""
    lo = x.min(axis=1, keepdims=True)
    lo[~np.isfinite(lo)] = 0.0
    x -= lo
    np.negative(x, out=x)
    np.exp(x, out=x)
    s = x.sum(axis=1, keepdims=True)
    s[s <= 0] = 1.0
    x /= s
    return x


def _log_mix(q: float, x: np.ndarray) -> np.ndarray:
    """``log(q + (1 - q) exp(-x))`` without overflow or log(0)."""
    if q == 0:
        return -x
    if q == 1:
        return np.zeros_like(x)
    return np.logaddexp(np.log(q), np.log1p(-q) - x)


def dense(
    weights: np.ndarray,
    velocity_weights: np.ndarray,
    segments: Segments,
    options: JumpMapOptions | None = None,
) -> DenseJumpMap:
    """Distances, probabilities, unpruned jump map and transition costs.

    Parameters
    ----------
    weights : ndarray of float, shape (l, c)
        Position weights (pass the stored float32 weights so results can be recomputed).
    velocity_weights : ndarray of float, shape (l, c*)
    segments : Segments
    options : JumpMapOptions, optional

    Returns
    -------
    DenseJumpMap
    """
    opts = options or JumpMapOptions()
    d, x, sigma = _scaled_arguments(weights, segments, opts, star=False)
    ds, xs, sigma_s = _scaled_arguments(velocity_weights, segments, opts, star=True)
    valid = np.isfinite(x)
    if opts.q == 0 and opts.q_star == 0:
        cost = x + xs
    else:
        with np.errstate(invalid="ignore"):
            cost = -(_log_mix(opts.q, np.where(valid, x, 0.0))
                     + _log_mix(opts.q_star, np.where(valid, xs, 0.0)))
        np.maximum(cost, 0.0, out=cost)
        cost[~valid] = np.inf
    p = _row_softmax_inplace(x)
    p_s = _row_softmax_inplace(xs)
    if opts.q == 0 and opts.q_star == 0:
        p_hat = p * p_s
    else:
        p_hat = (opts.q + (1 - opts.q) * p) * (opts.q_star + (1 - opts.q_star) * p_s)
        p_hat[~valid] = 0.0
    return DenseJumpMap(d, ds, p, p_s, p_hat, cost, sigma, sigma_s)


def _scaled_arguments(weights: np.ndarray, segments: Segments, opts: JumpMapOptions,
                      star: bool) -> tuple[np.ndarray, np.ndarray, float]:
    """``(D, D_{i+1,j} / sigma, sigma)`` of eq. 2-3 (``star``: eq. 5-6 for velocities)."""
    d = binomial_filter(distances(weights, opts.metric), segments, opts.filter_taps)
    sigma = (_resolve_sigma(opts.sigma_star, opts.sigma_star_mode, d) if star
             else _resolve_sigma(opts.sigma, opts.sigma_mode, d))
    x = _arguments(d, segments)
    x /= sigma
    return d, x, sigma


def scores_and_costs(
    weights: np.ndarray,
    velocity_weights: np.ndarray,
    segments: Segments,
    options: JumpMapOptions | None = None,
) -> tuple[np.ndarray, np.ndarray, float, float]:
    """Transition scores (eq. 8 up to a factor per row) and costs, for pruning.

    Pruning and the final row normalisation do not see a factor common to a row, so with
    ``q = q* = 0`` eq. 8 is ``exp(-(C_ij - min_j C_ij))`` up to such a factor: one
    exponential instead of two normalised ones. Otherwise this is :func:`dense`'s
    ``P_hat``.

    Returns
    -------
    scores : ndarray of float64, shape (l, l)
        0 where there is no transition.
    cost : ndarray of float64, shape (l, l)
        ``C_ij``, ``inf`` where there is no transition.
    sigma, sigma_star : float
        Resolved absolute values.
    """
    opts = options or JumpMapOptions()
    if opts.q != 0 or opts.q_star != 0:
        dj = dense(weights, velocity_weights, segments, opts)
        return dj.P_hat, dj.cost, dj.sigma, dj.sigma_star
    # one l x l distance matrix at a time: each is dropped once its argument exists
    _, cost, sigma = _scaled_arguments(weights, segments, opts, star=False)
    _, xs, sigma_s = _scaled_arguments(velocity_weights, segments, opts, star=True)
    cost += xs
    np.subtract(cost, cost.min(axis=1, keepdims=True), out=xs)
    np.negative(xs, out=xs)
    np.exp(xs, out=xs)  # inf costs give exactly 0
    return xs, cost, sigma, sigma_s


def prune(scores: np.ndarray, segments: Segments, options: JumpMapOptions | None = None):
    """Sparse, row-stochastic jump map from dense transition scores.

    Parameters
    ----------
    scores : ndarray of float64, shape (l, l)
        Non-negative; 0 where no transition exists (self loops must be 0).
    segments : Segments
    options : JumpMapOptions, optional

    Returns
    -------
    scipy.sparse.csr_matrix of float64, shape (l, l)
        Rows sum to 1; every row keeps its natural successor (when it has one) and at
        least its best entry.
    """
    from scipy import sparse

    opts = options or JumpMapOptions()
    s = np.asarray(scores, dtype=np.float64)
    l = s.shape[0]
    keep = s > 0
    rowmax = s.max(axis=1)
    if opts.threshold > 0:
        keep &= s >= opts.threshold * rowmax[:, None]
    if opts.local_maxima:
        pred, succ = segments.predecessor, segments.successor
        # the excluded self loop is no neighbour: i-1 and i+1 compare across it
        ii = np.arange(l)
        left = np.empty_like(s)
        left[:, 1:] = s[:, :-1]
        left[:, pred < 0] = -np.inf
        a = ii[(ii + 1 < l)]
        a = a[pred[np.minimum(a + 1, l - 1)] >= 0]
        left[a, a + 1] = np.where(pred[a] >= 0, s[a, np.maximum(a - 1, 0)], -np.inf)
        keep &= s >= left
        del left
        right = np.empty_like(s)
        right[:, :-1] = s[:, 1:]
        right[:, succ < 0] = -np.inf
        b = ii[ii >= 1]
        b = b[succ[b - 1] >= 0]
        right[b, b - 1] = np.where(succ[b] >= 0, s[b, np.minimum(b + 1, l - 1)], -np.inf)
        keep &= s >= right
        del right
    rows = np.arange(l)
    has = segments.successor >= 0
    if 0 < opts.top_k < l:
        masked = np.where(keep, s, 0.0)
        masked[rows[has], segments.successor[has]] = 0.0  # ranked besides the successor
        kth = np.partition(masked, l - opts.top_k, axis=1)[:, l - opts.top_k]
        keep &= masked >= kth[:, None]
        keep[rows[has], segments.successor[has]] = True
        del masked
    keep[rows[has], segments.successor[has]] = True
    empty = ~keep.any(axis=1)
    if empty.any():
        keep[rows[empty], np.argmax(s[empty], axis=1)] = True
    keep &= s > 0
    r, c = np.nonzero(keep)
    data = s[r, c]
    sums = np.bincount(r, weights=data, minlength=l)
    if np.any(sums <= 0):
        bad = int(np.nonzero(sums <= 0)[0][0])
        raise AnalysisError(f"jump map: frame {bad} has no transition with a positive score")
    m = sparse.csr_matrix((data / sums[r], (r, c)), shape=(l, l))
    m.sort_indices()
    return m


def _segments_of(analysis: Analysis) -> Segments:
    return Segments.from_clips(analysis.n_frames, analysis.clips)


def _options_of(analysis: Analysis) -> JumpMapOptions:
    raw = dict(analysis.options.get("jump_map", {}))
    fields = set(JumpMapOptions.__dataclass_fields__)
    return JumpMapOptions(**{k: v for k, v in raw.items() if k in fields})


def matrices(analysis: Analysis) -> dict[str, np.ndarray]:
    """The dense matrices of Figure 2, recomputed from the stored weights and options.

    Parameters
    ----------
    analysis : Analysis

    Returns
    -------
    dict of str to ndarray of float64, shape (l, l)
        ``"D"``, ``"D_star"`` (eq. 2, 5; filtered when ``filter_taps > 0``), ``"P"``,
        ``"P_star"`` (eq. 3, 6), ``"P_hat"`` (eq. 8, unpruned) and ``"C"`` (transition
        costs, ``inf`` where there is no transition).
    """
    dj = dense(analysis.weights, analysis.velocity_weights, _segments_of(analysis),
               _options_of(analysis))
    return {"D": dj.D, "D_star": dj.D_star, "P": dj.P, "P_star": dj.P_star,
            "P_hat": dj.P_hat, "C": dj.cost}


def sparse_costs(jump_map: Any, cost: np.ndarray):
    """Costs of the kept transitions: ``cost`` sampled at ``jump_map``'s sparsity (CSR)."""
    from scipy import sparse

    jm = jump_map.tocsr()
    rows = np.repeat(np.arange(jm.shape[0]), np.diff(jm.indptr))
    data = cost[rows, jm.indices].astype(np.float64)
    return sparse.csr_matrix((data, jm.indices.copy(), jm.indptr.copy()), shape=jm.shape)


def check_costs(jump_map: Any, costs: Any):
    """``costs`` as CSR float64 with exactly ``jump_map``'s sparsity, or AnalysisError.

    Parameters
    ----------
    jump_map : scipy.sparse matrix, shape (l, l)
    costs : scipy.sparse matrix, shape (l, l)
        Finite, non-negative, one value per ``jump_map`` entry.

    Returns
    -------
    scipy.sparse.csr_matrix of float64, shape (l, l)
    """
    from scipy import sparse

    if not sparse.issparse(costs):
        raise AnalysisError(f"transition_costs: expected a sparse matrix, got "
                            f"{type(costs).__name__}")
    c = costs.tocsr()
    jm = jump_map.tocsr()
    if (c.shape != jm.shape or c.nnz != jm.nnz or not np.array_equal(c.indptr, jm.indptr)
            or not np.array_equal(c.indices, jm.indices)):
        raise AnalysisError("transition_costs: sparsity differs from the jump map's "
                            f"({c.nnz} entries for {jm.nnz} transitions)")
    if c.dtype != np.float64:
        c = c.astype(np.float64)
    if c.nnz and not (np.all(np.isfinite(c.data)) and float(c.data.min()) >= 0):
        raise AnalysisError("transition_costs: expected finite values >= 0")
    return c


def recompute_costs(analysis: Analysis):
    """Transition costs recomputed from the stored weights and options.

    For analyses that do not carry :attr:`~.result.Analysis.transition_costs` (hand-made
    ones, files of an older format version): the sparse path's pair-by-pair evaluation for
    a long analysis, else the dense cost matrix sampled at the jump map's entries.

    Parameters
    ----------
    analysis : Analysis

    Returns
    -------
    scipy.sparse.csr_matrix of float64, shape (l, l)
        Same ``indptr``/``indices`` as ``analysis.jump_map``.
    """
    from . import _sparse

    # a long (sparse-path) analysis: pair by pair, never an l x l matrix
    out = _sparse.stored_costs(analysis)
    if out is None:
        dj = dense(analysis.weights, analysis.velocity_weights, _segments_of(analysis),
                   _options_of(analysis))
        out = sparse_costs(analysis.jump_map, dj.cost)
    return out


def transition_costs(analysis: Analysis):
    """Cost of every kept transition, with exactly the jump map's sparsity.

    The cost is ``C_ij`` of the module docstring (``D_{i+1,j}/sigma + D*_{i+1,j}/sigma*``
    with the default ``q = q* = 0``), dimensionless and >= 0; the natural successor
    ``i -> i+1`` costs 0. A copy of :attr:`~.result.Analysis.transition_costs`.

    Parameters
    ----------
    analysis : Analysis

    Returns
    -------
    scipy.sparse.csr_matrix of float64, shape (l, l)
        Same ``indptr``/``indices`` as ``analysis.jump_map``.
    """
    return analysis.transition_costs.copy()

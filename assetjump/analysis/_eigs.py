"""Top eigenpairs of the eigenframe stage's Gram matrices, at a cost that grows with ``c``.

The Gram matrices are symmetric positive semi-definite and only their few largest
eigenpairs are wanted (``c <= max_components``), while a dense decomposition costs
``O(l^3)`` (26 s per decomposition at 12,000 frames) and the covariance route
``O(l (3N)^2)``. :func:`top_eigh` runs a block Krylov method with full
reorthogonalisation and Rayleigh-Ritz extraction (block Lanczos without the recurrence's
loss of orthogonality) on anything that multiplies blocks of vectors: a dense Gram matrix,
or a :class:`~._chunked.Factored` one that never exists as an ``l x l`` array. A product
with a block of ``b`` vectors streams the operator once whatever ``b`` is (a BLAS-3
product), so blocks are cheap; the Krylov space grows by one block per product until every
wanted Ritz pair has a residual below ``tol`` times the largest eigenvalue.

Deterministic: a fixed seed for the start block and the signs of :func:`sign_convention`.
"""

from __future__ import annotations

import logging
from typing import Any

import numpy as np

__all__ = ["sign_convention", "top_eigh"]

log = logging.getLogger("assetjump.analysis.eigenframes")

#: Products with the operator after which the best Ritz pairs are taken as they are (a
#: residual floor above ``tol`` from rounding in the operator must not loop forever).
MAX_PRODUCTS = 300

#: Residual bound of a converged Ritz pair, relative to the largest eigenvalue. An
#: eigenvector's error is the residual over the gap to the next eigenvalue: at 1e-11 the
#: weights agree with a dense decomposition to float32 precision unless two eigenvalues
#: lie within 1e-4 of the largest one of each other (their vectors are then ill-defined
#: for any method).
TOL = 1e-11

#: Below this size (or when most eigenpairs are wanted) a dense decomposition is cheaper.
DENSE_MAX = 1200


def sign_convention(vecs: np.ndarray) -> np.ndarray:
    """Flip columns so that each one's entry of largest magnitude is positive.

    Parameters
    ----------
    vecs : ndarray of float64, shape (n, k)

    Returns
    -------
    ndarray of float64, shape (n, k)
    """
    if vecs.shape[1] == 0:
        return vecs
    pick = np.argmax(np.abs(vecs), axis=0)
    signs = np.sign(vecs[pick, np.arange(vecs.shape[1])])
    signs[signs == 0] = 1.0
    return vecs * signs


def top_eigh(op: Any, k: int, *, tol: float = TOL, block: int | None = None,
             seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """The ``k`` largest eigenpairs of a symmetric positive semi-definite operator.

    Parameters
    ----------
    op : ndarray of float64, shape (n, n), or an operator
        An operator has ``shape == (n, n)`` and ``op @ x`` for float64 ``x`` of shape
        ``(n, b)``.
    k : int
        Eigenpairs wanted (clipped to ``n``).
    tol : float
        Convergence: every wanted Ritz pair has ``|op u - theta u| <= tol * theta_1``.
    block : int, optional
        Vectors per product; default ``k + max(4, k // 2)``, at most ``n``.
    seed : int
        Seed of the start block.

    Returns
    -------
    vals : ndarray of float64, shape (k,)
        Descending eigenvalues.
    vecs : ndarray of float64, shape (n, k)
        Orthonormal eigenvectors, signs by :func:`sign_convention`.
    """
    n = int(op.shape[0])
    k = min(int(k), n)
    if k <= 0:
        return np.zeros(0), np.zeros((n, 0))
    if isinstance(op, np.ndarray) and (n <= DENSE_MAX or 4 * k >= n):
        import scipy.linalg

        vals, vecs = scipy.linalg.eigh(op, subset_by_index=[n - k, n - 1])
    else:
        vals, vecs = _block_krylov(op, n, k, tol, block, np.random.default_rng(seed))
    order = np.argsort(vals)[::-1]
    return vals[order], sign_convention(vecs[:, order])


def _orthonormal_block(q: np.ndarray, x: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """``x`` orthogonalised against the orthonormal columns ``q`` and among itself.

    Columns that vanish (the Krylov space became invariant, or ``x`` was rank deficient)
    are replaced by random directions, so the space keeps growing.
    """
    n = x.shape[0]
    x = np.array(x, dtype=np.float64)
    ref = np.linalg.norm(x, axis=0)
    ref = np.where(ref > 0, ref, 1.0)
    for attempt in range(3):
        for _ in range(2):  # classical Gram-Schmidt twice is orthogonal to working precision
            if q.shape[1]:
                x -= q @ (q.T @ x)
        qx, r = np.linalg.qr(x)
        weak = np.abs(np.diagonal(r)) <= 1e-10 * ref
        if not weak.any():
            return qx
        if attempt == 2 or q.shape[1] + x.shape[1] > n:
            return qx[:, ~weak]
        x = np.where(weak, rng.standard_normal((n, x.shape[1])), qx)
        ref = np.linalg.norm(x, axis=0)
    return qx  # pragma: no cover - the loop returns


def _block_krylov(op: Any, n: int, k: int, tol: float, block: int | None,
                  rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    b = min(n, int(block) if block is not None else k + max(4, k // 2))
    cap = min(n, max(6 * b, 160))
    q = np.empty((n, cap))
    w = np.empty((n, cap))
    t = np.zeros((cap, cap))
    d = 0
    products = 0
    worst = np.inf
    nxt = rng.standard_normal((n, b))
    while True:
        # the next block, orthogonal to the whole current basis (before any restart: the
        # part of G q_last outside the old space is the Krylov continuation; recomputing
        # it from restarted Ritz vectors would cancel most digits)
        qb = _orthonormal_block(q[:, :d], nxt[:, : min(b, n - d)], rng)
        m = qb.shape[1]
        if m == 0:
            break
        if d + m > cap:
            # thick restart: keep the best Ritz vectors with their images and values
            keep = min(d, k + b, cap - m)
            theta, s = np.linalg.eigh(t[:d, :d])
            s = s[:, ::-1][:, :keep]
            q[:, :keep] = q[:, :d] @ s
            w[:, :keep] = w[:, :d] @ s
            t[:] = 0.0
            t[np.arange(keep), np.arange(keep)] = theta[::-1][:keep]
            d = keep
        q[:, d : d + m] = qb
        w[:, d : d + m] = op @ qb
        products += 1
        t[: d + m, d : d + m] = q[:, : d + m].T @ w[:, d : d + m]
        t[d : d + m, :d] = t[:d, d : d + m].T
        d += m
        theta, s = np.linalg.eigh((t[:d, :d] + t[:d, :d].T) / 2)
        theta, s = theta[::-1], s[:, ::-1]
        if d >= n:
            break
        if d >= k:
            sk = s[:, :k]
            res = w[:, :d] @ sk - (q[:, :d] @ sk) * theta[:k]
            scale = max(float(theta[0]), np.finfo(np.float64).tiny)
            worst = float(np.linalg.norm(res, axis=0).max()) / scale
            if worst <= tol:
                break
        if products >= MAX_PRODUCTS:
            log.info("eigenpairs: stopped after %d products at relative residual %.1e "
                     "(tolerance %.1e)", products, worst, tol)
            break
        nxt = w[:, d - m : d]
    log.debug("eigenpairs: k=%d, block %d, %d products, basis %d, relative residual %.1e",
              k, b, products, d, worst)
    theta, s = np.linalg.eigh((t[:d, :d] + t[:d, :d].T) / 2)
    theta, s = theta[::-1][:k], s[:, ::-1][:, :k]
    vecs = q[:, :d] @ s
    # re-orthonormalise the Ritz vectors (to working precision already; this removes the
    # last rounding so downstream identities like U^T U = I hold tightly)
    vecs, r = np.linalg.qr(vecs)
    vecs *= np.sign(np.diagonal(r))
    return np.maximum(theta, 0.0), vecs

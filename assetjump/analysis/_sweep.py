"""The eigenframe stage's second pass over the vertices, chunk by chunk on every core.

Once the eigenvectors of the Gram matrices are known, everything else the PCA reports is
one product or one sum over the vertices: the eigenframes and velocity eigenframes (rows of
frame coefficients times the frames), the mean, the normal offsets, and the per-vertex sums
of eq. 13. :class:`Sweep` computes all of them in a single pass over column chunks, with
the chunks spread over a thread pool: numpy's elementwise loops release the GIL, and BLAS
is held to one thread meanwhile (its own threads slow these skinny products down). Every
chunk's partial sums are kept and added in chunk order, so the result does not depend on
the number of threads.

Everything runs in float64. Eq. 13 needs it: its weights ``1 / |v_in|^2`` reach 1e15 on
nearly still vertices, and the expansion below cancels terms of that size (in float32 the
AnimatedMorphSphere's E* came out 870,000 instead of 56). Every step writes into a reused
buffer, and none is spent on what a rescaling saves (the velocities stay doubled): the
sweep is a chain of elementwise passes, each costing what its memory traffic costs.
"""

from __future__ import annotations

import threading
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import numpy as np

from .._blas import blas_threads, single_threaded
from ._segments import Segments

__all__ = ["Sweep", "chunk_columns", "diff_rows"]

#: Fewest columns of a chunk (16 vertices): with fewer, the computed normals of a chunk
#: read a neighbourhood several times the chunk itself and per-chunk overheads dominate;
#: 30,000 frames gave 6-column chunks and a sweep 6x the 12,000-frame one for 2.5x frames
MIN_CHUNK = 48


def chunk_columns(n_frames: int) -> int:
    """Columns of a sweep chunk: near 2 MB per float64 buffer however many frames there are
    (smaller ones suit one thread, but two threads then contend for the GIL) and at least
    ``MIN_CHUNK``; a multiple of 3."""
    return max(MIN_CHUNK, (2**21 // (8 * max(n_frames, 1))) // 3 * 3)


def diff_rows(m: np.ndarray, segments: Segments, ends: str,
              out: np.ndarray | None = None) -> np.ndarray:
    """``D @ m`` for the velocity operator of :meth:`Segments.difference_operator`.

    Into ``out`` when given, else a new array of the dtype of ``m`` (float64 for integers).
    """
    if out is None:
        out = np.empty(m.shape, m.dtype if m.dtype.kind == "f" else np.float64)
    for a, b in segments.bounds.tolist():
        if b - a < 2:
            out[a:b] = 0.0
            continue
        np.subtract(m[a + 2 : b], m[a : b - 2], out=out[a + 1 : b - 1])
        out[a + 1 : b - 1] *= 0.5
        if ends == "one-sided":
            np.subtract(m[a + 1], m[a], out=out[a])
            np.subtract(m[b - 1], m[b - 2], out=out[b - 1])
        else:
            out[a] = 0.0
            out[b - 1] = 0.0
    return out


class Sweep:
    """Projections and per-vertex sums of one pass over the frames.

    Parameters
    ----------
    x : ndarray of float32, shape (l, 3N)
        The frames (may be a read-only memmap).
    normals : ndarray of float32 (l, 3N), ComputedNormals or None
        What the normal offsets are fitted to.
    rows : ndarray of float64, shape (c + c* + 2, l)
        Frame coefficients of the eigenframes, the velocity eigenframes, the velocity
        mean and the mean (``1 / l``), in that order; all but the last sum to zero.
    u : ndarray of float64, shape (l, c)
        Position eigenvectors (orthonormal, orthogonal to the ones vector).
    n_pos, n_vel : int
        ``c`` and ``c*``.
    segments, ends
        The velocity operator (see :func:`diff_rows`).

    After :meth:`run`: ``proj`` (c + c* + 2, 3N) float64, the rows times the frames
    relative to the first frame; ``t1`` (l,), ``t2`` (l, c*), ``t3`` (l, c*(c*+1)/2) and
    ``zero`` (l,) int64 for eq. 13 (see ``eigenframes``); with normals, ``offs`` (c, 3N)
    ``u^T N``, ``nmean`` (3N,), and per frame ``nsq`` ``|n_i|^2``, ``ncsq``
    ``|n_i - mean|^2``, ``q`` (l, c) ``Nc P^T``, ``pp`` (c, c) ``P P^T``, ``ncent`` (l, 3)
    coordinate sums.
    """

    def __init__(self, x: np.ndarray, normals: Any, rows: np.ndarray, u: np.ndarray,
                 n_pos: int, n_vel: int, segments: Segments, ends: str,
                 still_sq: float = 0.0) -> None:
        self.x, self.normals, self.rows = x, normals, rows
        # velocities are doubled here, so their squares are 4x
        self.still = max(4.0 * still_sq, float(np.finfo(np.float64).tiny))
        self.c, self.cv = n_pos, n_vel
        self.segments, self.ends = segments, ends
        self._local = threading.local()
        l, n3 = x.shape
        self.proj = np.empty((rows.shape[0], n3))
        self.iu = np.triu_indices(n_vel)
        self.t1 = np.zeros(l)
        self.t2 = np.zeros((l, n_vel))
        self.t3 = np.zeros((l, self.iu[0].size))
        self.zero = np.zeros(l, np.int64)
        if normals is not None:
            self.nrows = np.vstack([u.T, np.full((1, l), 1.0 / l)])
            self.offs = np.empty((n_pos, n3))
            self.nmean = np.empty(n3)
            self.nsq = np.zeros(l)
            self.ncsq = np.zeros(l)
            self.q = np.zeros((l, n_pos))
            self.pp = np.zeros((n_pos, n_pos))
            self.ncent = np.zeros((l, 3))

    def run(self, chunk: int, threads: int | None = None) -> Sweep:
        """Sweep column chunks of ``chunk`` columns (a multiple of 3) on ``threads``."""
        n3 = self.x.shape[1]
        starts = range(0, n3, chunk)
        t = blas_threads() if threads is None else max(1, int(threads))
        t = min(t, len(starts))
        with single_threaded():
            if t == 1:
                for a in starts:
                    self._add(self._chunk(a, chunk))
            else:
                with ThreadPoolExecutor(t, thread_name_prefix="assetjump-sweep") as pool:
                    # map yields in chunk order: the sums do not depend on the thread count
                    for p in pool.map(lambda a: self._chunk(a, chunk), starts):
                        self._add(p)
        return self

    def _add(self, p: tuple[Any, ...]) -> None:
        self.zero += p[0]
        self.t1 += p[1]
        self.t2 += p[2]
        self.t3 += p[3]
        if self.normals is not None:
            self.nsq += p[4]
            self.ncsq += p[5]
            self.q += p[6]
            self.pp += p[7]
            self.ncent += p[8]

    def _scratch(self, chunk: int) -> dict[str, np.ndarray]:
        # per-thread buffers, reused by every chunk: fresh temporaries of this size come
        # from mmap and cost a page fault per 4 kB, more than the arithmetic on them
        s: dict[str, np.ndarray] | None = getattr(self._local, "s", None)
        if s is None:
            l = self.x.shape[0]
            s = {"y": np.empty(l * chunk), "v": np.empty(l * chunk),
                 "sq": np.empty(l * chunk), "vn": np.empty(l * chunk // 3),
                 "om": np.empty(l * chunk // 3), "ok": np.empty(l * chunk // 3, bool)}
            if self.normals is not None:
                s["ny"] = np.empty(l * chunk)
                cols = np.zeros((chunk, 4 + self.c))
                for d in range(3):
                    cols[d::3, 1 + self.c + d] = 1.0
                s["cols"] = cols
            self._local.s = s
        return s

    def _velocities(self, y: np.ndarray, out: np.ndarray) -> np.ndarray:
        """Twice the velocities: ``2 D y`` (halving would be one more pass; eq. 13 is
        invariant under a common scale of ``v`` and ``v~``)."""
        for a, b in self.segments.bounds.tolist():
            if b - a < 2:
                out[a:b] = 0.0
                continue
            np.subtract(y[a + 2 : b], y[a : b - 2], out=out[a + 1 : b - 1])
            if self.ends == "one-sided":
                for i, j, k in ((a, a + 1, a), (b - 1, b - 1, b - 2)):
                    np.subtract(y[j], y[k], out=out[i])
                    out[i] *= 2.0
            else:
                out[a] = 0.0
                out[b - 1] = 0.0
        return out

    def _chunk(self, a: int, chunk: int) -> tuple[Any, ...]:
        xs = self.x[:, a : a + chunk]
        l, w = xs.shape
        nv = w // 3
        c, cv = self.c, self.cv
        s = self._scratch(chunk)
        # float64 frames relative to the first one (exact): the rows (but the mean's) sum
        # to zero, yet a far origin cancelling inside the products cost 7% of a small
        # eigenframe's norm on a mesh 3000 units out
        y = s["y"][: l * w].reshape(l, w)
        np.copyto(y, xs)
        y -= y[0].copy()
        pr = self.rows @ y
        self.proj[:, a : a + w] = pr

        # eq. 13, per vertex: with r = v - m (m the velocity mean), F the velocity
        # eigenframes and omega_in = 1 / |v_in|^2,
        #   sum_n omega_in |r_in - sum_k w_ik F_kn|^2
        #     = t1_i - 2 sum_k w_ik t2_ik + sum_kk' w_ik w_ik' t3_ikk'
        # t1 = sum omega |r|^2 = #moving - 2 (omega v).m + omega |m|^2,
        # t2 = (omega v).F - omega (m.F), t3 = omega (F_k.F_k') per vertex: a few products
        # per chunk serve every c* = 0..cv at once. v, m and F are all doubled here.
        v = self._velocities(y, s["v"][: l * w].reshape(l, w))
        sq = np.multiply(v, v, out=s["sq"][: l * w].reshape(l, w))
        # coordinate sums by strided adds (a product with ones(3) is slower)
        vn = np.add(sq[:, 0::3], sq[:, 1::3], out=s["vn"][: l * nv].reshape(l, nv))
        vn += sq[:, 2::3]
        # a vertex at or below the rounding floor (never below tiny, where 1/|v|^2
        # overflows) counts as still (omega 0)
        ok = np.greater(vn, self.still, out=s["ok"][: l * nv].reshape(l, nv))
        omega = np.maximum(vn, self.still, out=s["om"][: l * nv].reshape(l, nv))
        np.divide(1.0, omega, out=omega)
        np.copyto(omega, 0.0, where=~ok)
        # omega_in |v_in|^2 is 1 for a moving vertex, 0 for a still one: the count of moving
        # vertices, consistent with the omega used in t2 and t3
        moving = np.einsum("ij,ij->i", omega, vn)
        zero = nv - np.rint(moving).astype(np.int64)
        for d in range(3):  # v *= omega per vertex, no vertex-repeated copy of omega
            np.multiply(v[:, d::3], omega, out=v[:, d::3])
        basis = np.vstack([pr[c + cv : c + cv + 1], pr[c : c + cv]])
        basis *= 2.0
        uf = v @ basis.T
        ones3 = np.ones(3)
        # per vertex m.m, m.F_k and F_k.F_k' (k <= k'), then one product with omega
        pairs = np.vstack([basis[:1] * basis,
                           basis[1:][self.iu[0]] * basis[1:][self.iu[1]]])
        om = omega @ (pairs.reshape(-1, 3) @ ones3).reshape(-1, nv).T
        t1 = moving - 2 * uf[:, 0] + om[:, 0]
        t2 = uf[:, 1:] - om[:, 1 : cv + 1]
        t3 = om[:, cv + 1 :]
        if self.normals is None:
            return zero, t1, t2, t3

        # normals are bounded (unit length), so no shift is needed for float64 sums
        ny = s["ny"][: l * w].reshape(l, w)
        np.copyto(ny, self.normals[:, a : a + w])
        pn = self.nrows @ ny
        p, nmean = pn[:c], pn[c]
        self.offs[:, a : a + w] = p
        self.nmean[a : a + w] = nmean
        # one product gives n_i . mean, n_i . P_k and the coordinate sums
        cols = s["cols"][:w]
        cols[:, 0] = nmean
        cols[:, 1 : 1 + c] = p.T
        aux = ny @ cols
        nsq = np.einsum("ij,ij->i", ny, ny)
        ncsq = nsq - 2 * aux[:, 0] + nmean @ nmean
        q = aux[:, 1 : 1 + c] - p @ nmean
        return zero, t1, t2, t3, nsq, ncsq, q, p @ p.T, aux[:, 1 + c :]

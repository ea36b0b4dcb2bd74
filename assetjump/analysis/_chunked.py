"""Out-of-core helpers: vertex normals of a column chunk, animations spilled to disk.

The eigenframe stage streams the frames through float64 column chunks (whole vertices
each), so its memory is ``O(l^2 + l * chunk)`` whatever the vertex count. What used to
break that bound were the computed normals, which were materialised for every frame and
vertex at once (as large as the points themselves). :class:`ComputedNormals` computes the
area-weighted normals of one chunk of vertices on demand, from only the triangles that
touch the chunk, with the same float32 arithmetic (and summation order) as
:func:`assetjump.animation.vertex_normals`, so the chunked normals equal the whole-mesh
ones.

:func:`write_npy` writes frames from any iterable into a ``.npy`` file chunk by chunk and
returns it memory-mapped read-only: an :class:`~assetjump.animation.Animation` accepts
such a memmap without copying (``np.load(path, mmap_mode="r")`` does the same), so an
animation larger than memory can be analysed with ``aj.analyze(anim, chunk_size=...)``.
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np

from ..animation import Topology

__all__ = ["TALL_FRAMES", "ComputedNormals", "Factored", "dask_gram", "is_tall", "write_npy"]

#: Above this many frames, and with more frames than coordinates, the PCA factors the
#: l x l Gram matrix through its 3N-wide factor instead of storing it (see Factored).
TALL_FRAMES = 2048


class ComputedNormals:
    """Area-weighted vertex normals of an animation, computed per column chunk.

    Parameters
    ----------
    points : ndarray of float32, shape (l, N, 3)
        May be a read-only memmap; only the corners of the triangles touching a chunk are
        read for it.
    topology : Topology
        At least one face.

    Indexing ``normals[:, a:b]`` with ``a``, ``b`` multiples of 3 (a column range of the
    ``(l, 3N)`` view) returns float32 ``(l, b - a)``; nothing else is supported.
    """

    def __init__(self, points: np.ndarray, topology: Topology) -> None:
        from scipy import sparse

        self.points = points
        self.shape = (int(points.shape[0]), 3 * int(points.shape[1]))
        n_points = int(points.shape[1])
        tris = topology.triangles()
        n_tris = tris.shape[0]
        rows = tris.reshape(-1)
        cols = np.repeat(np.arange(n_tris), 3)
        # the same scatter matrix as vertex_normals: its row sums run in the same order
        self._scatter = sparse.csr_matrix(
            (np.ones(rows.size, np.float32), (rows, cols)), shape=(n_points, n_tris)
        )
        self._tris = tris

    def __getitem__(self, key: Any) -> np.ndarray:
        rows, cols = key
        if rows != slice(None) or not isinstance(cols, slice) or cols.step not in (None, 1):
            raise IndexError("ComputedNormals supports [:, a:b] only")
        a, b, _ = cols.indices(self.shape[1])
        if a % 3 or (b % 3 and b != self.shape[1]):
            raise IndexError("ComputedNormals: column chunks must hold whole vertices")
        return self.vertices(a // 3, -(-b // 3)).reshape(self.shape[0], -1)

    def vertices(self, p0: int, p1: int) -> np.ndarray:
        """Normals of vertices ``p0..p1-1`` in every frame, float32 (l, p1 - p0, 3)."""
        l = self.shape[0]
        sub = self._scatter[p0:p1]
        touching = np.unique(sub.indices)
        out = np.zeros((l, p1 - p0, 3), np.float32)
        if touching.size == 0:
            out[..., 2] = 1.0
            return out
        sub = sub[:, touching]
        tri = self._tris[touching]
        corners, inverse = np.unique(tri, return_inverse=True)
        local = inverse.reshape(tri.shape)
        nt = touching.size
        # frame blocks keep each (xyz, triangle, frame) temporary near 4 MB
        step = max(1, (1 << 20) // (3 * nt))
        for f0 in range(0, l, step):
            out[f0 : f0 + step] = self._block(f0, min(f0 + step, l), corners, local, sub)
        return out


    def _block(self, f0: int, f1: int, corners: np.ndarray, local: np.ndarray,
               sub: Any) -> np.ndarray:
        nf, nt, nv = f1 - f0, local.shape[0], sub.shape[0]
        # one fancy read of the corner columns (a memmap reads just those pages), then
        # planar (xyz, corner, frame) layout: contiguous gathers and component arithmetic
        # (np.cross on a trailing axis of 3 is several times slower); the float32 operations
        # and their order are np.cross's and vertex_normals', so the values are identical
        pts = np.ascontiguousarray(
            np.asarray(self.points[f0:f1][:, corners], dtype=np.float32).transpose(2, 1, 0))
        c0 = pts[:, local[:, 0]]
        e1 = pts[:, local[:, 1]] - c0
        e2 = pts[:, local[:, 2]] - c0
        del pts, c0
        cross = np.empty((nt, 3, nf), np.float32)
        for k, (i, j) in enumerate(((1, 2), (2, 0), (0, 1))):
            np.multiply(e1[i], e2[j], out=cross[:, k])
            cross[:, k] -= e1[j] * e2[i]
        del e1, e2
        acc = np.asarray(sub @ cross.reshape(nt, 3 * nf)).reshape(nv, 3, nf)
        del cross
        length = np.sqrt(acc[:, 0] * acc[:, 0] + acc[:, 1] * acc[:, 1] + acc[:, 2] * acc[:, 2])
        ok = length > 0
        res = np.where(ok[:, None], acc / np.where(ok, length, 1)[:, None], np.float32(0))
        res[:, 2] = np.where(ok, res[:, 2], 1.0)
        return res.transpose(2, 0, 1)


def is_tall(n_frames: int, n_coords: int) -> bool:
    """Whether the PCA should keep the Gram matrix factored (long input, few vertices)."""
    return n_frames > TALL_FRAMES and n_coords < n_frames


class Factored:
    """A Gram matrix ``G = H L f f^T L^T H`` kept as its factor ``f`` (l x 3N, float64).

    For tens of thousands of frames of a small mesh the snapshot method's ``l x l`` Gram
    matrix (7.2 GB at 30,000 frames) is far larger than the frames themselves; products
    with it stream the factor twice instead (``G V = f (f^T V)`` for a block ``V``), which is
    all :func:`._eigs.top_eigh` needs. ``L`` is an optional sparse ``l x l`` operator on the
    frame axis (the velocity operator ``D``: the velocity Gram matrix shares the positions'
    factor, no second ``l x 3N`` array) and ``H`` the centring matrix when ``center``.
    Implements the few operations the eigenframe stage applies to its Gram matrices.

    Parameters
    ----------
    f : ndarray of float64, shape (l, 3N)
        Not copied (the caller owns it and must not change it meanwhile).
    left : scipy.sparse matrix of float64, shape (l, l), optional
    center : bool
    rows : int, optional
        Rows per block when a pass needs ``L f`` itself (its diagonal); default near
        2 MB of float64 per block.
    """

    def __init__(self, f: np.ndarray, left: Any = None, center: bool = False,
                 rows: int | None = None) -> None:
        self.f = f
        self.left = left
        self.center = center
        self.rows = (max(1, int(rows)) if rows is not None
                     else max(1, 2**21 // (8 * max(1, f.shape[1]))))
        self.shape = (f.shape[0], f.shape[0])
        self._diag: np.ndarray | None = None

    def _h(self, v: np.ndarray) -> np.ndarray:
        return v - v.mean(axis=0) if self.center else v

    def diagonal(self) -> np.ndarray:
        """``diag(G)``, float64 (l,): squared row norms of ``H L f``, row block by row block
        (each block of ``L f`` formed and centred exactly, then dropped)."""
        if self._diag is None:
            f = self.f
            l = f.shape[0]
            if self.left is None and not self.center:
                self._diag = np.einsum("ij,ij->i", f, f)
                return self._diag
            left = None if self.left is None else self.left.tocsr()
            mean = None
            if self.center:
                w = np.full(l, 1.0 / l)
                mean = (w if left is None else np.asarray(left.T @ w)) @ f
            acc = np.empty(l)
            for r in range(0, l, self.rows):
                blk = f[r : r + self.rows] if left is None else np.asarray(
                    left[r : r + self.rows] @ f)
                if mean is not None:
                    blk = blk - mean
                acc[r : r + blk.shape[0]] = np.einsum("ij,ij->i", blk, blk)
            self._diag = acc
        return self._diag

    def trace(self) -> float:
        return float(self.diagonal().sum())

    def __matmul__(self, v: np.ndarray) -> np.ndarray:
        x = self._h(np.asarray(v, dtype=np.float64))
        if self.left is not None:
            x = np.asarray(self.left.T @ x)
        y = self.f @ (self.f.T @ x)
        if self.left is not None:
            y = np.asarray(self.left @ y)
        return self._h(y)

    def centered(self) -> Factored:
        """``H G H`` (``H`` the centring matrix), sharing the factor."""
        return Factored(self.f, self.left, True, self.rows)

    def with_left(self, left: Any) -> Factored:
        """``L G L^T`` for ``G`` of an uncentred, plain factor (no copy)."""
        if self.left is not None or self.center:
            raise ValueError("with_left: needs a plain factor")
        return Factored(self.f, left, False, self.rows)


def write_npy(
    frames: Iterable[np.ndarray], path: str | Path, n_frames: int, n_points: int
) -> np.ndarray:
    """Write frames to a ``.npy`` file one block at a time; return it memory-mapped.

    Parameters
    ----------
    frames : iterable of ndarray of float, shape (k, N, 3) or (N, 3)
        Blocks of consecutive frames (or single frames), ``n_frames`` in total, for
        example decoded lazily from a USD stage or a glTF accessor.
    path : str or Path
        Destination ``.npy`` (overwritten).
    n_frames, n_points : int

    Returns
    -------
    numpy.memmap of float32, shape (n_frames, n_points, 3)
        Read-only; pass it as ``Animation(points=...)`` (not copied).
    """
    from ..errors import AnalysisError

    mm = np.lib.format.open_memmap(Path(path), mode="w+", dtype=np.float32,
                                   shape=(n_frames, n_points, 3))
    at = 0
    for block in frames:
        blk = np.asarray(block, dtype=np.float32)
        if blk.ndim == 2:
            blk = blk[None]
        if blk.shape[1:] != (n_points, 3) or at + blk.shape[0] > n_frames:
            raise AnalysisError(f"{path}: frame block of shape {blk.shape} does not fit "
                                f"({n_frames}, {n_points}, 3) at frame {at}")
        mm[at : at + blk.shape[0]] = blk
        at += blk.shape[0]
    if at != n_frames:
        raise AnalysisError(f"{path}: got {at} frames, expected {n_frames}")
    mm.flush()
    del mm
    return np.load(Path(path), mmap_mode="r")


def _block_gram(block: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    x = np.asarray(block, dtype=np.float64)
    mu = x.mean(axis=0)
    sq = np.einsum("ij,ij->i", x, x)
    x -= mu
    return x @ x.T, mu, sq


def _sum_pair(a: tuple[np.ndarray, np.ndarray, np.ndarray],
              b: tuple[np.ndarray, np.ndarray, np.ndarray]
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    return a[0] + b[0], np.concatenate([a[1], b[1]]), a[2] + b[2]


def dask_gram(points: Any, chunk_size: int = 20_000) -> tuple[np.ndarray, np.ndarray,
                                                               np.ndarray]:
    """The centred Gram matrix of a (possibly distributed) Dask array, chunk by chunk.

    Each task reduces one block of ``chunk_size`` vertices (all frames) to its ``l x l``
    centred Gram contribution; the contributions are summed pairwise in a tree, so no
    worker holds more than two ``l x l`` matrices and one block. With a
    ``dask.distributed`` client active the blocks run on the cluster.

    Parameters
    ----------
    points : dask.array.Array of float, shape (l, N, 3)
    chunk_size : int
        Vertices per task.

    Returns
    -------
    gram : ndarray of float64, shape (l, l)
        ``Xc Xc^T`` with ``Xc`` the frames (as 3N vectors) minus their mean frame.
    mean : ndarray of float64, shape (N, 3)
    frame_sq : ndarray of float64, shape (l,)
        Squared norm of every (uncentred) frame.
    """
    import dask
    import dask.array as da

    arr = da.asarray(points)
    l, n_points = int(arr.shape[0]), int(arr.shape[1])
    flat = arr.reshape(l, 3 * n_points).rechunk((l, 3 * max(1, int(chunk_size))))
    parts = [dask.delayed(_block_gram)(b) for b in flat.to_delayed().ravel()]
    while len(parts) > 1:
        parts = [dask.delayed(_sum_pair)(parts[i], parts[i + 1]) if i + 1 < len(parts)
                 else parts[i] for i in range(0, len(parts), 2)]
    gram, mean, sq = dask.compute(parts[0])[0]
    return gram, mean.reshape(n_points, 3), sq

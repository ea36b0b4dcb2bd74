"""Geometry from a generated sequence: points, normals and velocities from its weights.

Points are one batched float32 product ``[w, 1] @ [F_1..F_c; F_0]`` (the mean folded into
the basis, so the output is written in a single pass; with a small basis that stays in
cache this runs at memory-write speed). Normals are ``normal_mean + w @ normal_offsets``
renormalised per vertex; velocities (units per second, for USD ``velocities`` and motion
blur) are ``(dw/dt) @ F`` with ``dw/dt`` the central difference of the output weights
(one-sided at the ends, cyclic for loops), so they include the blends.
:func:`reconstruct_chunks` does the same a chunk of frames at a time, so a million-frame
sequence never needs all its frames in memory.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any, NamedTuple

import numpy as np

from .._blas import single_threaded
from ..analysis.result import Analysis
from ..animation import Animation
from ..errors import SynthesisError
from .sequence import Sequence

__all__ = ["Chunk", "decode_source_frames", "encode_source_frames", "points_into",
           "reconstruct", "reconstruct_chunks"]


class Chunk(NamedTuple):
    """Output frames ``[start, start + len(points))`` of :func:`reconstruct_chunks`."""

    start: int
    points: np.ndarray             # float32 (k, N, 3)
    normals: np.ndarray | None     # float32 (k, N, 3)
    velocities: np.ndarray | None  # float32 (k, N, 3), units per second


def _weights_of(analysis: Analysis, sequence: Any) -> tuple[np.ndarray, float, bool]:
    if isinstance(sequence, Sequence):
        if sequence.analysis is not analysis and (
                sequence.analysis.n_components != analysis.n_components
                or sequence.analysis.n_points != analysis.n_points):
            raise SynthesisError("reconstruct: the sequence belongs to a different analysis")
        return sequence.weights, float(sequence.frame_rate), bool(sequence.is_loop)
    w = np.asarray(sequence, dtype=np.float32)
    if w.ndim != 2 or w.shape[1] != analysis.n_components:
        raise SynthesisError(f"reconstruct: weights must have shape (n, "
                             f"{analysis.n_components}), got {w.shape}")
    return w, float(analysis.frame_rate), False


def _basis(frames: np.ndarray, mean: np.ndarray | None) -> np.ndarray:
    """``[F_1..F_c; F_0]`` as float32 (c + 1, 3N) (zero mean row when ``mean`` is None)."""
    c = frames.shape[0]
    n3 = frames.shape[1] * 3
    out = np.empty((c + 1, n3), np.float32)
    out[:c] = frames.reshape(c, n3)
    out[c] = 0.0 if mean is None else mean.reshape(n3)
    return out


def _augment(w: np.ndarray) -> np.ndarray:
    out = np.empty((w.shape[0], w.shape[1] + 1), np.float32)
    out[:, :-1] = w
    out[:, -1] = 1.0
    return out


_PRODUCT_ROWS = 1024  # frames per product of points_into


def points_into(analysis: Analysis, weights: np.ndarray, out: np.ndarray) -> np.ndarray:
    """The batched product ``[w, 1] @ [F; F_0]`` written into ``out``.

    Parameters
    ----------
    analysis : Analysis
    weights : ndarray of float32, shape (n, c)
    out : ndarray of float32, shape (n, N, 3), C-contiguous

    Returns
    -------
    ndarray
        ``out``.
    """
    n = weights.shape[0]
    flat = out.reshape(n, analysis.n_points * 3)
    aug, basis = _augment(weights), _basis(analysis.eigenframes, analysis.mean)
    # the inner dimension is c + 1: the product only streams its output, and BLAS threads
    # lose more to hand-offs than they gain (measured on the shared 2-core machine: one
    # call 0.27-0.34 of a copy of the output, one thread 0.4-0.5, one thread in blocks of
    # 1024 frames 0.6-0.8, benchmarks/synthesis.py)
    with single_threaded():
        for lo in range(0, n, _PRODUCT_ROWS):
            np.matmul(aug[lo:lo + _PRODUCT_ROWS], basis, out=flat[lo:lo + _PRODUCT_ROWS])
    return out


def _velocity_weights(w: np.ndarray, lo: int, hi: int, rate: float, cyclic: bool) -> np.ndarray:
    """``dw/dt`` for output frames ``[lo, hi)``, float32 (hi - lo, c)."""
    n = w.shape[0]
    if n == 1:
        return np.zeros((hi - lo, w.shape[1]), np.float32)
    idx = np.arange(lo, hi)
    if cyclic:
        nxt, prv = (idx + 1) % n, (idx - 1) % n
        span = np.full(idx.shape, 2.0)
    else:
        nxt, prv = np.minimum(idx + 1, n - 1), np.maximum(idx - 1, 0)
        span = (nxt - prv).astype(np.float64)
    dw = (w[nxt].astype(np.float64) - w[prv].astype(np.float64)) / span[:, None] * rate
    return dw.astype(np.float32)


_ONES3 = np.ones(3, np.float32)


def _normalise(nrm: np.ndarray, scratch: np.ndarray | None = None) -> None:
    """Unit vectors in place (zero vectors become +z), float32 (..., 3), C-contiguous.

    ``scratch``: a float32 buffer of at least ``nrm.size`` elements to work in.
    """
    flat = nrm.reshape(-1, 3)
    sq = (np.empty_like(flat) if scratch is None
          else scratch.reshape(-1)[: flat.size].reshape(-1, 3))
    np.square(flat, out=sq)
    # |n|^2 as a product with ones and the division as a product with the vertex-repeated
    # reciprocal: reductions and broadcasts over a trailing axis of 3 are several times
    # slower
    length = sq @ _ONES3
    np.sqrt(length, out=length)
    zero = length == 0
    length[zero] = 1.0
    np.divide(1.0, length, out=length)
    for d in range(3):
        sq[:, d] = length
    flat *= sq
    if zero.any():
        flat[zero] = (0.0, 0.0, 1.0)


def _normal_step(n_points: int) -> int:
    """Frames renormalised at a time: about 512 kB, so the several passes stay in cache
    (on 64 MB at once they cost 3x more)."""
    return max(1, (1 << 19) // (12 * max(n_points, 1)))


def _normals_into(analysis: Analysis, w: np.ndarray, out: np.ndarray,
                  nbasis: np.ndarray | None = None,
                  scratch: np.ndarray | None = None) -> np.ndarray:
    """Renormalised ``normal_mean + w @ normal_offsets`` into ``out`` (n, N, 3) float32.

    ``scratch``: float32, at least ``_normal_step(N) * 3N`` elements.
    """
    assert analysis.normal_offsets is not None and analysis.normal_mean is not None
    if nbasis is None:
        nbasis = _basis(analysis.normal_offsets, analysis.normal_mean)
    # one product (many small BLAS calls are much slower), then normalise in small steps
    np.matmul(_augment(w), nbasis, out=out.reshape(out.shape[0], -1))
    step = _normal_step(out.shape[1])
    if scratch is None:
        scratch = np.empty(step * out[0].size, np.float32)
    for lo in range(0, w.shape[0], step):
        _normalise(out[lo:lo + step], scratch)
    return out


def reconstruct_chunks(analysis: Analysis, sequence: Any, chunk: int = 1024, *,
                       normals: bool = True, velocities: bool = False,
                       reuse: bool = False) -> Iterator[Chunk]:
    """Reconstruct a sequence ``chunk`` frames at a time.

    Parameters
    ----------
    analysis : Analysis
    sequence : Sequence or ndarray of float, shape (n, c)
        The sequence, or its weights.
    chunk : int
        Frames per chunk (the last may be shorter).
    normals : bool
        Include normals (when the analysis has normal offsets).
    velocities : bool
        Include velocities.
    reuse : bool
        Yield views of buffers that the next chunk overwrites (copy what you keep). For
        consumers that copy each chunk anyway (file writers): fresh memory every chunk costs
        more in page faults than the products themselves.

    Yields
    ------
    Chunk
        ``start`` and float32 arrays of shape (k, N, 3).
    """
    w, rate, cyclic = _weights_of(analysis, sequence)
    chunk = max(1, int(chunk))
    n_pts = analysis.n_points
    n3 = n_pts * 3
    pbasis = _basis(analysis.eigenframes, analysis.mean)
    with_normals = bool(normals and analysis.normal_offsets is not None
                        and analysis.normal_mean is not None)
    nbasis = (_basis(analysis.normal_offsets, analysis.normal_mean)  # type: ignore[arg-type]
              if with_normals else None)
    vbasis = analysis.eigenframes.reshape(analysis.n_components, n3) if velocities \
        else None
    size = min(chunk, w.shape[0])

    def buffer(wanted: bool) -> np.ndarray | None:
        return np.empty((size, n_pts, 3), np.float32) if reuse and wanted else None

    pbuf, nbuf, vbuf = buffer(True), buffer(with_normals), buffer(vbasis is not None)
    scratch = np.empty(_normal_step(n_pts) * n3, np.float32) if with_normals else None
    for lo in range(0, w.shape[0], chunk):
        hi = min(w.shape[0], lo + chunk)
        k = hi - lo

        def out(buf: np.ndarray | None, k: int = k) -> np.ndarray:
            return np.empty((k, n_pts, 3), np.float32) if buf is None else buf[:k]

        pts = out(pbuf)
        nrm = vel = None
        # small skinny products in a loop: one BLAS thread (measured 40x faster than
        # OpenBLAS's threads on the loaded 2-core machine); not held across the yield
        with single_threaded():
            np.matmul(_augment(w[lo:hi]), pbasis, out=pts.reshape(k, n3))
            if nbasis is not None:
                nrm = _normals_into(analysis, w[lo:hi], out(nbuf), nbasis=nbasis,
                                    scratch=scratch)
            if vbasis is not None:
                vel = out(vbuf)
                np.matmul(_velocity_weights(w, lo, hi, rate, cyclic), vbasis,
                          out=vel.reshape(k, n3))
        yield Chunk(lo, pts, nrm, vel)


def encode_source_frames(source: np.ndarray) -> list[list[int]]:
    """Run-length form ``[[first, count], ...]`` of source frames (runs of +1 steps; -1 runs).

    JSON-able and small (one pair per jump or blend), for metadata.
    """
    s = np.asarray(source, np.int64)
    if s.size == 0:
        return []
    d = np.diff(s)
    brk = np.flatnonzero(~(((d == 1) & (s[:-1] >= 0)) | ((s[1:] < 0) & (s[:-1] < 0)))) + 1
    starts = np.concatenate([[0], brk])
    counts = np.diff(np.concatenate([starts, [s.size]]))
    return [[int(s[a]), int(c)] for a, c in zip(starts, counts)]


def decode_source_frames(runs: list[list[int]]) -> np.ndarray:
    """Inverse of :func:`encode_source_frames`, int32 shape (n,)."""
    parts = [np.full(c, -1, np.int64) if f < 0 else np.arange(f, f + c) for f, c in runs]
    return (np.concatenate(parts) if parts else np.zeros(0, np.int64)).astype(np.int32)


def reconstruct(analysis: Analysis, sequence: Any, *, normals: bool = True,
                velocities: bool = False) -> Animation:
    """Points (and normals, velocities) of every output frame of a sequence.

    Parameters
    ----------
    analysis : Analysis
    sequence : Sequence or ndarray of float, shape (n, c)
    normals : bool
        ``normal_mean + w @ normal_offsets`` renormalised (None when the analysis has no
        normal offsets).
    velocities : bool
        Also compute velocities, float32 (n, N, 3) in units per second
        (``Animation.velocities``).

    Returns
    -------
    Animation
        ``points`` float32 (n, N, 3); ``metadata`` records the generator, seed, loop flag,
        frame rate and the source frames in run-length form (``"source_frames_rle"``,
        see :func:`decode_source_frames`).
    """
    w, rate, _ = _weights_of(analysis, sequence)
    n, n_pts = w.shape[0], analysis.n_points
    if n == 0:
        raise SynthesisError("reconstruct: the sequence has no frames")
    points = points_into(analysis, w, np.empty((n, n_pts, 3), np.float32))
    nrm = None
    if normals and analysis.normal_offsets is not None and analysis.normal_mean is not None:
        nrm = _normals_into(analysis, w, np.empty((n, n_pts, 3), np.float32))
    vel = None
    if velocities:
        cyclic = isinstance(sequence, Sequence) and sequence.is_loop
        dw = _velocity_weights(w, 0, n, rate, cyclic)
        vel = np.matmul(dw, analysis.eigenframes.reshape(analysis.n_components, n_pts * 3))
        vel = vel.reshape(n, n_pts, 3)
    meta: dict[str, Any] = {"generator": "assetjump.synthesis.reconstruct",
                            "analysis": analysis.name, "frame_rate": rate}
    if isinstance(sequence, Sequence):
        meta.update(seed=sequence.seed, is_loop=bool(sequence.is_loop),
                    source_frames_rle=encode_source_frames(sequence.source_frames),
                    sequence_options=dict(sequence.options))
    for key in ("up_axis", "meters_per_unit"):
        if key in analysis.metadata:
            meta[key] = analysis.metadata[key]
    points.setflags(write=False)  # Animation keeps read-only arrays without copying
    if nrm is not None:
        nrm.setflags(write=False)
    if vel is not None:
        vel = np.ascontiguousarray(vel, dtype=np.float32)
        vel.setflags(write=False)
    return Animation(points, analysis.topology.face_vertex_counts,
                     analysis.topology.face_vertex_indices, frame_rate=rate, normals=nrm,
                     name=f"{analysis.name}.generated", metadata=meta, velocities=vel)

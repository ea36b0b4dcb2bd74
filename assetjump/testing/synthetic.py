"""Seeded synthetic mesh animations: a deforming sheet whose motion is a cycle with variation.

Everything here is a pure function of its arguments (numpy ``default_rng(seed)``), so tests
and benchmarks see identical data on every machine.
"""

from __future__ import annotations

import numpy as np

from ..animation import Animation, Clip, vertex_normals

__all__ = ["grid_topology", "multi_clip", "non_cyclic", "paper_avatar", "paper_skeleton", "wave"]


def grid_topology(n_points: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A near-square grid of ``n_points`` vertices in the unit square, as quads.

    Returns
    -------
    rest : ndarray of float32, shape (n_points, 3)
        Rest positions (z = 0); rows are filled left to right, the last row may be partial.
    face_vertex_counts : ndarray of int32, shape (n_faces,)
    face_vertex_indices : ndarray of int32, shape (4 * n_faces,)
        Quads whose four corners all exist.
    """
    if n_points < 4:
        raise ValueError("grid_topology needs at least 4 points")
    cols = int(np.ceil(np.sqrt(n_points)))
    rows = int(np.ceil(n_points / cols))
    k = np.arange(n_points)
    r, c = k // cols, k % cols
    rest = np.stack([c / max(cols - 1, 1), r / max(rows - 1, 1), np.zeros(n_points)], axis=1)
    rr, cc = np.meshgrid(np.arange(rows - 1), np.arange(cols - 1), indexing="ij")
    a = (rr * cols + cc).ravel()
    quads = np.stack([a, a + 1, a + cols + 1, a + cols], axis=1)
    quads = quads[(quads < n_points).all(axis=1)]
    return (rest.astype(np.float32), np.full(len(quads), 4, np.int32),
            quads.astype(np.int32).ravel())


def _smooth_noise(rng: np.random.Generator, t: np.ndarray, terms: int = 3) -> np.ndarray:
    """Sum of a few slow random sinusoids, shape like ``t``: variation between cycles."""
    freq = rng.uniform(0.05, 0.4, terms)
    phase = rng.uniform(0, 2 * np.pi, terms)
    amp = rng.uniform(0.3, 1.0, terms) / terms
    return (amp[:, None] * np.sin(freq[:, None] * t[None] + phase[:, None])).sum(0)


def _sheet(n_frames: int, n_points: int, phase: np.ndarray, amp: np.ndarray, drift: np.ndarray,
           freq: float, rest: np.ndarray) -> np.ndarray:
    x, y = rest[:, 0].astype(np.float64), rest[:, 1].astype(np.float64)
    pts = np.empty((n_frames, n_points, 3), np.float64)
    s1 = np.sin(2 * np.pi * freq * x[None] - phase[:, None])
    s2 = np.sin(2 * np.pi * 0.7 * y[None] - 2 * phase[:, None] + 0.5)
    pts[..., 0] = x[None] + 0.05 * np.sin(phase)[:, None] * y[None]
    pts[..., 1] = y[None] + drift[:, None] * x[None]
    pts[..., 2] = amp[:, None] * (0.15 * s1 + 0.05 * s2)
    return pts.astype(np.float32)


def wave(n_frames: int = 100, n_points: int = 2000, cycles: float = 3.3, seed: int = 0,
         frame_rate: float = 30.0, normals: bool = True, variation: float = 0.25,
         name: str = "wave") -> Animation:
    """A waving sheet: ``cycles`` periods over ``n_frames`` with seeded variation.

    Parameters
    ----------
    n_frames, n_points : int
    cycles : float
        Periods of the main wave in the clip; non-integral so the cycle is not exact.
    seed : int
        Seeds the amplitude / phase variation.
    normals : bool
        Include area-weighted normals (as a reader of a real asset would).
    variation : float
        Relative size of the cycle-to-cycle amplitude variation.

    Returns
    -------
    Animation
        ``points`` float32 (n_frames, n_points, 3).
    """
    rng = np.random.default_rng(seed)
    rest, counts, indices = grid_topology(n_points)
    t = np.arange(n_frames, dtype=np.float64)
    phase = 2 * np.pi * cycles * t / n_frames + variation * 0.5 * _smooth_noise(rng, t)
    amp = 1.0 + variation * _smooth_noise(rng, t)
    drift = 0.02 * _smooth_noise(rng, t)
    pts = _sheet(n_frames, n_points, phase, amp, drift, 1.5, rest)
    from ..animation import Topology

    nrm = vertex_normals(pts, Topology(counts, indices)) if normals else None
    return Animation(pts, counts, indices, frame_rate=frame_rate, normals=nrm, name=name,
                     metadata={"generator": "assetjump.testing.wave", "seed": seed})


def paper_avatar(seed: int = 0, normals: bool = True) -> Animation:
    """The paper's AVATAR size: 115 frames x 20,948 vertices (synthetic motion)."""
    return wave(115, 20948, cycles=2.6, seed=seed, normals=normals, name="avatar")


def paper_skeleton(seed: int = 1, normals: bool = True) -> Animation:
    """The paper's SKELETON size: 190 frames x 12,427 vertices (synthetic motion)."""
    return wave(190, 12427, cycles=4.3, seed=seed, normals=normals, name="skeleton")


def multi_clip(n_points: int = 1500, frames: tuple[int, int, int] = (80, 60, 50), seed: int = 0,
               frame_rate: float = 30.0, normals: bool = True) -> Animation:
    """Three clips ("walk", "run", "idle") of one sheet: different speeds and amplitudes.

    The clips share poses (same wave family), so transitions across clips exist.
    """
    rng = np.random.default_rng(seed)
    rest, counts, indices = grid_topology(n_points)
    parts = []
    for n, cyc, a in zip(frames, (2.4, 3.6, 1.2), (1.0, 1.3, 0.5)):
        t = np.arange(n, dtype=np.float64)
        phase = 2 * np.pi * cyc * t / n + 0.1 * _smooth_noise(rng, t)
        amp = a * (1.0 + 0.15 * _smooth_noise(rng, t))
        parts.append(_sheet(n, n_points, phase, amp, 0.01 * _smooth_noise(rng, t), 1.5, rest))
    pts = np.concatenate(parts)
    bounds = np.concatenate([[0], np.cumsum(frames)])
    clips = tuple(Clip(nm, int(bounds[i]), int(bounds[i + 1]))
                  for i, nm in enumerate(("walk", "run", "idle")))
    from ..animation import Topology

    nrm = vertex_normals(pts, Topology(counts, indices)) if normals else None
    return Animation(pts, counts, indices, frame_rate=frame_rate, normals=nrm, clips=clips,
                     name="multi", metadata={"generator": "assetjump.testing.multi_clip"})


def non_cyclic(n_frames: int = 60, n_points: int = 800, seed: int = 0) -> Animation:
    """A sheet that only ever bends further: no frame resembles an earlier one."""
    rest, counts, indices = grid_topology(n_points)
    t = np.linspace(0.0, 1.0, n_frames)
    x = rest[:, 0].astype(np.float64)
    pts = np.repeat(rest[None].astype(np.float64), n_frames, axis=0)
    pts[..., 2] = (t[:, None] ** 1.5) * np.sin(np.pi * x)[None] * (1 + 0.1 * seed)
    return Animation(pts.astype(np.float32), counts, indices, name="non_cyclic",
                     metadata={"generator": "assetjump.testing.non_cyclic"})

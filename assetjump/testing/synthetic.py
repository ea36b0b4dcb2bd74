"""Seeded synthetic mesh animations: a deforming sheet whose motion is a cycle with variation.

Everything here is a pure function of its arguments (numpy ``default_rng(seed)``), so tests
and benchmarks see identical data on every machine.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..animation import Animation, Clip, vertex_normals

__all__ = [
    "ending_in_pose", "grid_topology", "long_performance", "multi_clip", "non_cyclic", "one_shot",
    "paper_avatar", "paper_skeleton", "quality_cases", "wave", "weak_clips",
]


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


# -- the motion-quality failure cases (issue 19; benchmarks/quality.py, tests) -------------

def _ease(t: np.ndarray) -> np.ndarray:
    """Smoothstep 0 -> 1 on [0, 1]: a motion that decelerates into a held pose."""
    t = np.clip(t, 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)


def _from_phase(phases: list[np.ndarray], amps: list[np.ndarray], bends: list[np.ndarray],
                names: tuple[str, ...], n_points: int, frame_rate: float, name: str,
                freq: float = 1.5) -> Animation:
    """Clips of the sheet from per-frame phase / amplitude / extra bend, one per name."""
    rest, counts, indices = grid_topology(n_points)
    x = rest[:, 0].astype(np.float64)
    parts = []
    for ph, am, be in zip(phases, amps, bends):
        pts = _sheet(ph.shape[0], n_points, ph, am, np.zeros_like(ph), freq, rest)
        pts[..., 2] += (be[:, None] * np.sin(np.pi * x)[None]).astype(np.float32)
        parts.append(pts)
    bounds = np.concatenate([[0], np.cumsum([p.shape[0] for p in parts])])
    clips = tuple(Clip(nm, int(bounds[i]), int(bounds[i + 1])) for i, nm in enumerate(names))
    return Animation(np.concatenate(parts), counts, indices, frame_rate=frame_rate,
                     clips=clips if len(clips) > 1 else (), name=name,
                     metadata={"generator": f"assetjump.testing.{name}"})


def ending_in_pose(n_frames: int = 120, n_points: int = 600, frame_rate: float = 30.0) -> Animation:
    """One non-looping clip that waves, then decelerates into a pose it never had before.

    Its tail (the last third) resembles nothing earlier, and its last frames barely move:
    the frame before the end is the nearest pose to the end, so the paper's jump map gives
    the last frame a jump one frame back (the trap: a two-frame ping-pong).
    """
    t = np.arange(n_frames, dtype=np.float64)
    cut = int(n_frames * 2 // 3)
    ph = 2 * np.pi * 2.0 * np.minimum(t, cut) / cut
    s = _ease((t - cut) / max(n_frames - cut - 8, 1))
    ph = ph + 0.6 * np.pi * s
    bend = 0.25 * s
    return _from_phase([ph], [np.ones_like(t)], [bend], ("pose",), n_points, frame_rate,
                       "ending_in_pose")


def weak_clips(n_clips: int = 14, n_frames: int = 600, n_points: int = 300,
               frame_rate: float = 30.0) -> Animation:
    """``n_clips`` clips of distinct motions that share poses only at a few phases.

    Clip ``i`` waves with its own amplitude and bend; clip ``i`` and ``i + 1`` meet only near
    one phase, so the jump map is strongly connected through a ring of weak links (a
    character's many clips: schedules must find multi-hop paths).
    """
    lens = np.diff(np.linspace(0, n_frames, n_clips + 1).round().astype(int))
    phases, amps, bends, names = [], [], [], []
    for i, n in enumerate(lens.tolist()):
        t = np.arange(n, dtype=np.float64)
        ph = 2 * np.pi * (1.0 + 0.15 * (i % 4)) * t / n
        # poses of neighbouring clips coincide where sin(ph) ~ 0 (amplitude irrelevant)
        amps.append(np.full(n, 0.6 + 0.8 * i / max(n_clips - 1, 1)))
        bends.append(0.04 * i * (1 - np.cos(ph)) / 2)
        phases.append(ph)
        names.append(f"clip{i:02d}")
    return _from_phase(phases, amps, bends, tuple(names), n_points, frame_rate, "weak_clips")


def one_shot(n_idle: int = 60, n_shot: int = 45, n_points: int = 600,
             frame_rate: float = 30.0) -> Animation:
    """A cyclic "idle" clip and a one-shot "collapse" that bends away from it for good.

    The collapse starts at an idle pose and ends far from every other pose: leaving its
    end is a forced jump across a large distance (a pop under a 3-frame blend).
    """
    t = np.arange(n_idle, dtype=np.float64)
    ph_idle = 2 * np.pi * 2.0 * t / n_idle
    u = np.arange(n_shot, dtype=np.float64) / (n_shot - 1)
    ph_shot = 2 * np.pi * 0.5 * u
    bend = 0.6 * u ** 1.5
    return _from_phase([ph_idle, ph_shot], [np.ones(n_idle), 1.0 - 0.5 * u],
                       [np.zeros(n_idle), bend], ("idle", "collapse"), n_points, frame_rate,
                       "one_shot")


def long_performance(n_frames: int = 1500, n_points: int = 300,
                     frame_rate: float = 30.0, seed: int = 3) -> Animation:
    """One long non-repeating performance: a wave whose amplitude, speed and bend drift.

    Random play must show (nearly) all of it, not circle in its best-connected part.
    """
    rng = np.random.default_rng(seed)
    t = np.arange(n_frames, dtype=np.float64)
    speed = 1.0 + 0.4 * _smooth_noise(rng, t / 20.0)
    ph = 2 * np.pi * np.cumsum(speed) / 45.0
    amp = 1.0 + 0.5 * _smooth_noise(rng, t / 15.0)
    bend = 0.1 * _smooth_noise(rng, t / 25.0)
    return _from_phase([ph], [amp], [bend], ("performance",), n_points, frame_rate,
                       "long_performance")


def quality_cases() -> dict[str, Any]:
    """The synthetic motion-quality failure cases, name -> zero-argument generator."""
    return {"ending_in_pose": ending_in_pose, "weak_clips": weak_clips, "one_shot": one_shot,
            "non_cyclic": non_cyclic, "long_performance": long_performance}

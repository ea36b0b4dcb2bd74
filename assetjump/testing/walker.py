"""The bundled sample: a procedurally rigged figure walking in place, with variation.

A torso, head, two arms and two legs made of tubes that bend smoothly at elbows and knees.
The walk cycle is about 32 frames; stride, arm swing and bounce vary from cycle to cycle
(seeded), so the jump map has good but imperfect transitions, the case the method is for.
Everything is a pure function of the arguments.
"""

from __future__ import annotations

import numpy as np

from ..animation import Animation, Topology, vertex_normals

__all__ = ["walker"]

_RINGS = 20  # rings along a limb
_SIDES = 20  # vertices around a ring


def _tube_faces(n_rings: int, n_sides: int, offset: int) -> tuple[np.ndarray, list[np.ndarray]]:
    r, s = np.meshgrid(np.arange(n_rings - 1), np.arange(n_sides), indexing="ij")
    a = offset + r * n_sides + s
    b = offset + r * n_sides + (s + 1) % n_sides
    quads = np.stack([a, b, b + n_sides, a + n_sides], axis=-1).reshape(-1, 4)
    # fans of quads would need a centre vertex; close each end with one polygon instead
    caps = []
    caps.append(offset + np.arange(n_sides)[::-1])
    caps.append(offset + (n_rings - 1) * n_sides + np.arange(n_sides))
    return quads, caps


def _limb(root: np.ndarray, length: float, radius: float, a1: np.ndarray, a2: np.ndarray,
          axis: int = 0) -> np.ndarray:
    """Ring vertices of a two-segment limb hanging down from ``root``.

    ``a1`` (upper joint) and ``a2`` (lower joint) are angles per frame in radians about the
    x axis (swing forward/back); the bend is spread smoothly over the middle of the limb.

    Returns float64 (n_frames, _RINGS * _SIDES, 3).
    """
    n_frames = a1.shape[0]
    s = np.linspace(0.0, 1.0, _RINGS)
    blend = 1.0 / (1.0 + np.exp(-(s - 0.5) * 18.0))  # smooth knee/elbow
    ang = a1[:, None] + a2[:, None] * blend[None]  # (F, R) direction angle along the limb
    ds = length / (_RINGS - 1)
    # integrate the centre line: direction (0, -cos, sin) rotated about x by ang
    dirs = np.stack([np.zeros_like(ang), -np.cos(ang), np.sin(ang)], axis=-1)
    centre = root[None, None] + np.concatenate(
        [np.zeros((n_frames, 1, 3)), np.cumsum(dirs[:, :-1] * ds, axis=1)], axis=1)
    theta = np.linspace(0, 2 * np.pi, _SIDES, endpoint=False)
    # ring in the plane orthogonal to the direction: spanned by x and (0, sin, cos)
    ex = np.array([1.0, 0.0, 0.0])
    ey = np.stack([np.zeros_like(ang), np.sin(ang), np.cos(ang)], axis=-1)
    taper = radius * (1.0 - 0.25 * s)
    ring = (np.cos(theta)[None, None, :, None] * ex[None, None, None]
            + np.sin(theta)[None, None, :, None] * ey[:, :, None]) * taper[None, :, None, None]
    pts = centre[:, :, None] + ring
    return pts.reshape(n_frames, _RINGS * _SIDES, 3)


def walker(n_frames: int = 96, seed: int = 0, frame_rate: float = 24.0,
           period: float = 30.0, normals: bool = True) -> Animation:
    """A figure walking in place: about 2,000 vertices, a ~30-frame cycle with variation.

    Parameters
    ----------
    n_frames : int
    seed : int
        Seeds the cycle-to-cycle variation of stride, arm swing and bounce.
    frame_rate : float
    period : float
        Frames per walk cycle.
    normals : bool
        Include area-weighted vertex normals.

    Returns
    -------
    Animation
        Y-up, metres; ``metadata["up_axis"] == "Y"``.
    """
    rng = np.random.default_rng(seed)
    t = np.arange(n_frames, dtype=np.float64)
    # slow random modulation so no two cycles are the same
    k = rng.uniform(0.02, 0.08, 3)
    ph = rng.uniform(0, 2 * np.pi, 3)
    stride = 0.55 + 0.12 * np.sin(k[0] * t + ph[0])
    swing = 0.45 + 0.15 * np.sin(k[1] * t + ph[1])
    bounce = 0.03 + 0.01 * np.sin(k[2] * t + ph[2])
    phase = 2 * np.pi * t / period + 0.15 * np.sin(0.05 * t + ph[0])

    hip_l = stride * np.sin(phase)
    hip_r = stride * np.sin(phase + np.pi)
    knee_l = -0.9 * np.clip(np.sin(phase - 0.6), 0, None) * (stride / 0.55)
    knee_r = -0.9 * np.clip(np.sin(phase + np.pi - 0.6), 0, None) * (stride / 0.55)
    sh_l, sh_r = swing * np.sin(phase + np.pi), swing * np.sin(phase)
    el_l = 0.35 + 0.25 * np.clip(np.sin(phase + np.pi), 0, None)
    el_r = 0.35 + 0.25 * np.clip(np.sin(phase), 0, None)
    lift = bounce * np.cos(2 * phase)

    parts = []
    pelvis_y = 0.95
    limbs = [
        (np.array([-0.12, pelvis_y, 0.0]), 0.9, 0.07, hip_l, knee_l),
        (np.array([0.12, pelvis_y, 0.0]), 0.9, 0.07, hip_r, knee_r),
        (np.array([-0.27, 1.45, 0.0]), 0.62, 0.045, sh_l, el_l),
        (np.array([0.27, 1.45, 0.0]), 0.62, 0.045, sh_r, el_r),
    ]
    for root, length, radius, a1, a2 in limbs:
        parts.append(_limb(root, length, radius, a1, a2))
    # torso and neck+head: upright tubes (limbs with a straight angle of pi = pointing up)
    upright = np.full(n_frames, np.pi)
    twist = 0.06 * np.sin(phase)
    parts.append(_limb(np.array([0.0, pelvis_y - 0.05, 0.0]), 0.6, 0.2, upright + twist,
                       np.zeros(n_frames)))
    parts.append(_limb(np.array([0.0, 1.52, 0.0]), 0.32, 0.11, upright - 0.5 * twist,
                       np.zeros(n_frames)))
    pts = np.concatenate(parts, axis=1)
    pts[..., 1] += lift[:, None]

    faces, counts = [], []
    per = _RINGS * _SIDES
    for i in range(len(parts)):
        quads, caps = _tube_faces(_RINGS, _SIDES, i * per)
        faces.append(quads.ravel())
        counts.append(np.full(len(quads), 4))
        for cap in caps:
            faces.append(cap)
            counts.append(np.array([len(cap)]))
    idx = np.concatenate(faces).astype(np.int32)
    cnt = np.concatenate(counts).astype(np.int32)
    pts32 = pts.astype(np.float32)
    nrm = vertex_normals(pts32, Topology(cnt, idx)) if normals else None
    return Animation(pts32, cnt, idx, frame_rate=frame_rate, normals=nrm, name="walker",
                     metadata={"generator": "assetjump.testing.walker", "seed": seed,
                               "up_axis": "Y", "meters_per_unit": 1.0})

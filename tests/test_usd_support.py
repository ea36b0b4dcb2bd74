"""Shared helpers of the USD tests: data paths, a hand-built Analysis and Sequence.

The Analysis here is built with a plain numpy SVD (not assetjump.analysis), so the format
tests do not depend on the analysis engine and compare against an independent PCA.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from assetjump.analysis.result import Analysis, LoopTable, cycle_frames
from assetjump.animation import Animation, Clip
from assetjump.synthesis.sequence import TRANSITION_DTYPE, Sequence

DATA = Path(__file__).parents[1] / ".." / "shared" / "data"
RIGGED_USDZ = DATA / "usd" / "RiggedSimple.usdz"
RIGGED_GLB = DATA / "gltf" / "RiggedSimple" / "RiggedSimple.glb"


def need(path: Path) -> Path:
    if not path.exists():
        pytest.skip(f"test asset {path} not available (../shared/data is absent)")
    return path


def svd_analysis(anim: Animation, c: int = 4, cv: int = 2, seed: int = 0) -> Analysis:
    """An Analysis of ``anim`` by SVD with a random row-stochastic jump map and one loop."""
    l, n = anim.n_frames, anim.n_points
    x = anim.points.reshape(l, n * 3).astype(np.float64)
    mean = x.mean(axis=0)
    _, s, vt = np.linalg.svd(x - mean, full_matrices=False)
    basis = vt[:c]
    weights = (x - mean) @ basis.T
    v = np.gradient(x, axis=0)
    vmean = v.mean(axis=0)
    _, _, vvt = np.linalg.svd(v - vmean, full_matrices=False)
    vbasis = vvt[:cv]
    normal_mean = normal_offsets = None
    if anim.normals is not None:
        nx = anim.normals.reshape(l, n * 3).astype(np.float64)
        normal_mean = nx.mean(axis=0)
        coef, *_ = np.linalg.lstsq(weights, nx - normal_mean, rcond=None)
        normal_offsets = coef.reshape(c, n, 3).astype(np.float32)
        normal_mean = normal_mean.reshape(n, 3).astype(np.float32)
    rng = np.random.default_rng(seed)
    from scipy import sparse

    rows, cols, vals = [], [], []
    for i in range(l):
        js = np.setdiff1d(rng.choice(l, size=min(4, l - 1), replace=False), [i])
        if js.size == 0:
            js = np.array([(i + 1) % l])
        p = rng.random(js.size) + 0.1
        rows += [i] * js.size
        cols += list(js)
        vals += list(p / p.sum())
    jm = sparse.csr_matrix((vals, (rows, cols)), shape=(l, l))
    jumps = np.array([[l - 2, 3], [l - 6, 1]], np.int32)
    lengths = [len(cycle_frames(jumps[:1])), len(cycle_frames(jumps))]
    order = np.argsort(lengths)
    loop_jumps = [jumps[:1], jumps][order[0]], [jumps[:1], jumps][order[1]]
    lt = LoopTable(np.array(sorted(lengths), np.int32), np.array([0.5, 1.25]),
                   np.array([0, len(loop_jumps[0]), len(loop_jumps[0]) + len(loop_jumps[1])],
                            np.int32),
                   np.concatenate(loop_jumps).astype(np.int32), max(lengths) + 3)
    eigv = s[:c] ** 2 / max(l - 1, 1)
    return Analysis(
        mean=mean.reshape(n, 3).astype(np.float32),
        eigenframes=basis.reshape(c, n, 3).astype(np.float32),
        weights=weights.astype(np.float32),
        eigenvalues=eigv,
        explained_variance=eigv / (s**2 / max(l - 1, 1)).sum(),
        velocity_mean=vmean.reshape(n, 3).astype(np.float32),
        velocity_eigenframes=vbasis.reshape(cv, n, 3).astype(np.float32),
        velocity_weights=((v - vmean) @ vbasis.T).astype(np.float32),
        normal_mean=normal_mean,
        normal_offsets=normal_offsets,
        jump_map=jm,
        loop_table=lt,
        errors={"E": 1.5, "formula": "sum over frames", "per_frame": [0.1, 0.2]},
        compression_ratio=7.25,
        clips=anim.clips or (Clip("all", 0, l),),
        topology=anim.topology,
        times=anim.times,
        frame_rate=anim.frame_rate,
        options={"n_components": c, "sigma": {"relative": 0.1}, "q": 0.5},
        diagnostics={"dead_ends": [l - 1]},
        metadata={**anim.metadata, "up_axis": "Y", "meters_per_unit": 0.01},
        name=anim.name,
    )


def random_sequence(an: Analysis, n_frames: int = 40, seed: int = 3,
                    is_loop: bool = False) -> Sequence:
    """A Sequence of random cuts between analysed frames (weights taken from the frames)."""
    rng = np.random.default_rng(seed)
    src = []
    trans = []
    f = 0
    while len(src) < n_frames:
        run = int(rng.integers(3, 9))
        src += list(range(f, min(f + run, an.n_frames)))
        nxt = int(rng.integers(0, an.n_frames))
        trans.append((src[-1], nxt, len(src), 0, 0.25))
        f = nxt
    src_a = np.array(src[:n_frames], np.int32)
    tr = np.array([t for t in trans if t[2] < n_frames], dtype=TRANSITION_DTYPE)
    return Sequence(src_a, an.weights[src_a].copy(), tr, an, seed=seed, is_loop=is_loop,
                    frame_rate=an.frame_rate, options={"n_frames": n_frames, "mode": "test"})

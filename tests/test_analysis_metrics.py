"""Metrics: a 3-frame example by hand, explicit reconstructions, Table 1 shape, npz."""

from __future__ import annotations

import itertools
import json
from pathlib import Path

import numpy as np
import pytest

import assetjump as aj
from assetjump.analysis import metrics
from assetjump.animation import Animation
from assetjump.testing import multi_clip, paper_skeleton, wave


def _three_frames():
    # point 0 moves: centred positions (-2, .5, 0), (0, -1, 0), (2, .5, 0) around (0, 0, 5);
    # the covariance is diagonal with 8 along x and 1.5 along y, so c = 1 keeps x only.
    # point 1 stays at (0, 0, -5).
    p0 = np.array([[-2, 0.5, 5], [0, -1, 5], [2, 0.5, 5]], np.float32)
    p1 = np.tile(np.array([[0, 0, -5]], np.float32), (3, 1))
    pts = np.stack([p0, p1], axis=1)
    return Animation(pts, np.zeros(0, np.int32), np.zeros(0, np.int32))


def test_hand_computed_three_frame_example():
    an = aj.analyze(_three_frames(), n_components=1, n_velocity_components=1)
    e = an.errors
    # E(1): frame 1 only (frames 1..l-2); residual (0, -1, 0), |A_1|^2 = 1 + 25 + 25
    assert e["E"] == pytest.approx(1 / 51, rel=1e-9)
    assert e["E_mean"] == pytest.approx(1 / 51, rel=1e-9)
    assert e["E_terms"] == 1
    # KG: residuals .25 + 1 + .25; |A - E(A)|^2 = sum |p0 - p1|^2 / 2 = 309.5 / 2
    assert e["KG"] == pytest.approx(100 * np.sqrt(1.5 / 154.75), rel=1e-9)
    assert e["explained_variance_total"] == pytest.approx(8 / 9.5, rel=1e-9)
    np.testing.assert_allclose(np.abs(an.eigenframes[0, 0]), [1, 0, 0], atol=1e-7)
    # velocities (one-sided ends): (2, -1.5, 0), (2, 0, 0), (2, 1.5, 0): rank 1, exact
    assert e["E_star"] == pytest.approx(0.0, abs=1e-12)
    np.testing.assert_allclose(an.velocity_mean[0], [2, 0, 0], atol=1e-6)
    assert e["curve"] == {"c": [1], "E": [pytest.approx(1 / 51)], "E_mean": [pytest.approx(1 / 51)],
                          "c_star": [1], "E_star": [pytest.approx(0.0, abs=1e-12)],
                          "E_star_mean": [pytest.approx(0.0, abs=1e-12)],
                          "E_star_ratio": [pytest.approx(0.0, abs=1e-12)]}
    # compression: raw 4*3*6 bytes; stored positions 4*((1+1)*6 + 3*1)
    assert e["compression"]["positions"] == pytest.approx(72 / 60)
    assert "raw/stored" in e["compression_formula"]
    assert an.compression_ratio == pytest.approx(e["compression"]["total"])


def _explicit_errors(anim, an, c, cv):
    """E and E* from reconstructed vertices and explicit velocities."""
    pts = anim.points.astype(np.float64)
    rec = an.reconstruct_points(an.weights[:, :c].astype(np.float64) @ np.eye(c, an.n_components)
                                ).astype(np.float64)
    l = anim.n_frames
    e = sum(((pts[i] - rec[i]) ** 2).sum() / (pts[i] ** 2).sum() for i in range(1, l - 1))
    v = np.zeros_like(pts)
    v[1:-1] = (pts[2:] - pts[:-2]) / 2
    v[0], v[-1] = pts[1] - pts[0], pts[-1] - pts[-2]
    vf = an.velocity_eigenframes[:cv].reshape(cv, -1).astype(np.float64)
    vm = an.velocity_mean.reshape(-1).astype(np.float64)
    vw = (v.reshape(l, -1) - vm) @ vf.T
    vrec = (vm + vw @ vf).reshape(l, -1, 3)
    es = 0.0
    n = anim.n_points
    # still: at most 16 float32 rounding steps of the extent (RMS radius, farthest frame)
    floor = (16 * np.finfo(np.float32).eps) ** 2 * (pts**2).sum(axis=(1, 2)).max() / n
    for i in range(1, l - 1):  # eq. 13: mean over vertices of per-vertex relative errors
        for k in range(n):
            den = (v[i, k] ** 2).sum()
            if den > floor:
                es += ((v[i, k] - vrec[i, k]) ** 2).sum() / den / n
    return e, es


def test_errors_match_explicit_reconstruction():
    anim = wave(30, 150, seed=5)
    an = aj.analyze(anim, n_components=4, n_velocity_components=3)
    e, es = _explicit_errors(anim, an, 4, 3)
    assert an.errors["E"] == pytest.approx(e, rel=1e-4)
    assert an.errors["E_star"] == pytest.approx(es, rel=1e-4)
    e2, es2 = _explicit_errors(anim, an, 2, 1)
    assert an.errors["curve"]["E"][1] == pytest.approx(e2, rel=1e-4)
    assert an.errors["curve"]["E_star"][0] == pytest.approx(es2, rel=1e-4)
    assert np.all(np.diff(an.errors["curve"]["E"]) <= 1e-12)
    for key in ("E", "E_star", "E_mean", "E_star_mean", "KG", "normal_fit_error",
                "compression_formula", "explained_variance_total", "curve"):
        assert key in an.errors
    json.dumps(an.errors, allow_nan=False)
    assert len(an.errors["per_frame"]["E"]) == 30
    assert an.errors["E_star_zero_velocity_vertices"] == 0


def test_a_part_held_still_within_rounding_is_still_for_eq_13():
    # a prop held still whose evaluated points jitter by an ulp per frame (world-space
    # evaluation does that): eq. 13 taken at exact zero divided by ulp-sized speeds
    anim = wave(30, 150, seed=5)
    rng = np.random.default_rng(1)
    prop = np.tile(rng.uniform(-1, 1, (1, 40, 3)).astype(np.float32), (30, 1, 1))
    jitter = rng.integers(-1, 2, prop.shape)
    prop = np.nextafter(prop, np.where(jitter > 0, np.inf, -np.inf).astype(np.float32),
                        where=jitter != 0, out=prop.copy())
    both = Animation(np.concatenate([anim.points, prop], axis=1), anim.face_vertex_counts,
                     anim.face_vertex_indices)
    base = aj.analyze(anim, n_components=4, n_velocity_components=3).errors
    e = aj.analyze(both, n_components=4, n_velocity_components=3).errors
    # the prop's vertices are left out of every summed frame's terms ...
    assert e["E_star_zero_velocity_vertices"] >= 40 * 28
    # ... and eq. 13 is the wave's, diluted by the larger N (it was ~1e9 at exact zero)
    assert e["E_star"] == pytest.approx(base["E_star"] * 150 / 190, rel=0.05)
    _, es = _explicit_errors(both, aj.analyze(both, n_components=4, n_velocity_components=3),
                             4, 3)
    assert e["E_star"] == pytest.approx(es, rel=1e-4)


def test_error_table_has_the_shape_of_table_1():
    rows = metrics.error_table(paper_skeleton(normals=False), components=(1, 2, 4, 6))
    assert [r["c"] for r in rows] == [1, 2, 4, 6]
    es = [r["E"] for r in rows]
    assert all(a >= b for a, b in itertools.pairwise(es))
    assert all(r["E_star"] is not None for r in rows)
    # E is a sum over frames: 188 frames of per-frame errors
    assert rows[0]["E"] == pytest.approx(rows[0]["E_mean"] * 188, rel=1e-9)


def test_npz_round_trip(tmp_path: Path):
    an = aj.analyze(multi_clip(150, frames=(30, 25, 20)))
    path = tmp_path / "a.npz"
    aj.write(an, path)
    back = aj.read_analysis(path)
    for name in ("mean", "eigenframes", "weights", "eigenvalues", "explained_variance",
                 "velocity_mean", "velocity_eigenframes", "velocity_weights", "normal_mean",
                 "normal_offsets", "times"):
        np.testing.assert_array_equal(getattr(back, name), getattr(an, name), err_msg=name)
    assert (back.jump_map != an.jump_map).nnz == 0
    np.testing.assert_array_equal(back.loop_table.jumps, an.loop_table.jumps)
    np.testing.assert_array_equal(back.loop_table.costs, an.loop_table.costs)
    assert back.loop_table.max_length == an.loop_table.max_length
    assert back.errors == json.loads(json.dumps(an.errors))
    assert back.options == json.loads(json.dumps(an.options))
    assert back.clips == an.clips
    from assetjump.analysis import jumpmap

    np.testing.assert_allclose(jumpmap.transition_costs(back).data,
                               jumpmap.transition_costs(an).data)
    an.save(tmp_path / "c.npz")
    again = aj.Analysis.load(tmp_path / "c.npz")
    np.testing.assert_array_equal(again.weights, an.weights)
    assert (tmp_path / "c.npz").read_bytes() == path.read_bytes()
    # deterministic bytes
    path2 = tmp_path / "b.npz"
    aj.write(aj.analyze(multi_clip(150, frames=(30, 25, 20))), path2)
    assert path.read_bytes() == path2.read_bytes()

"""Animation / Clip / Topology validation and helpers."""

from __future__ import annotations

import numpy as np
import pytest

import assetjump as aj
from assetjump.animation import Topology, vertex_normals
from assetjump.errors import AnimationError
from assetjump.testing import grid_topology, multi_clip, non_cyclic, wave

QUAD = (np.array([4], np.int32), np.array([0, 1, 2, 3], np.int32))


def square(n_frames: int = 3) -> np.ndarray:
    base = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], np.float32)
    return np.stack([base + [0, 0, 0.1 * i] for i in range(n_frames)])


def make(**kw):
    args = {"points": square(), "face_vertex_counts": QUAD[0], "face_vertex_indices": QUAD[1]}
    args.update(kw)
    return aj.Animation(**args)


def test_basic_fields_and_readonly():
    a = make(frame_rate=24)
    assert (a.n_frames, a.n_points, a.n_faces) == (3, 4, 1)
    assert a.points.dtype == np.float32 and a.times.dtype == np.float64
    np.testing.assert_allclose(a.times, [0, 1 / 24, 2 / 24])
    for arr in (a.points, a.times, a.face_vertex_counts, a.face_vertex_indices):
        assert not arr.flags.writeable
    with pytest.raises(ValueError):
        a.points[0, 0, 0] = 5


def test_input_array_is_not_aliased():
    pts = square()
    a = make(points=pts)
    pts[0, 0, 0] = 99.0
    assert a.points[0, 0, 0] == 0.0


@pytest.mark.parametrize(
    ("kw", "field"),
    [
        ({"points": np.zeros((3, 4))}, "points"),
        ({"points": np.full((3, 4, 3), np.nan)}, "points"),
        ({"times": [0.0, 0.1, 0.1]}, "times"),
        ({"times": [0.0, 0.1]}, "times"),
        ({"times": [0.0, np.inf, 1.0]}, "times"),
        ({"frame_rate": 0}, "frame_rate"),
        ({"frame_rate": float("nan")}, "frame_rate"),
        ({"face_vertex_indices": np.array([0, 1, 2, 4])}, "face_vertex_indices"),
        ({"face_vertex_indices": np.array([0, 1, 2])}, "face_vertex_indices"),
        ({"face_vertex_counts": np.array([2, 2])}, "face_vertex_counts"),
        ({"face_vertex_indices": np.array([0, 1, 2, 3.5])}, "face_vertex_indices"),
        ({"normals": np.zeros((2, 4, 3))}, "normals"),
        ({"clips": (aj.Clip("a", 0, 4),)}, "clips"),
        ({"clips": (aj.Clip("a", 0, 2), aj.Clip("b", 1, 3))}, "clips"),
        ({"clips": (aj.Clip("a", 0, 1), aj.Clip("a", 1, 3))}, "clips"),
    ],
)
def test_validation_names_the_field(kw, field):
    with pytest.raises(AnimationError, match=field):
        make(**kw)


def test_subset_and_clips():
    a = multi_clip(n_points=100, frames=(10, 8, 6), normals=False)
    s = a.subset(np.arange(5, 20))
    assert s.n_frames == 15
    assert [(c.name, c.start, c.stop) for c in s.clips] == [("walk", 0, 5), ("run", 5, 13),
                                                          ("idle", 13, 15)]
    np.testing.assert_array_equal(s.points, a.points[5:20])
    np.testing.assert_array_equal(s.times, a.times[5:20])
    assert a.subset(slice(0, 3)).n_frames == 3
    with pytest.raises(AnimationError):
        a.subset([3, 2])


def test_with_points_changes_frame_count():
    a = make()
    b = a.with_points(square(5))
    assert b.n_frames == 5 and b.clips == () and b.face_vertex_counts is a.face_vertex_counts


def test_triangulation_of_mixed_polygons():
    topo = Topology(np.array([3, 4, 5], np.int32), np.arange(12, dtype=np.int32))
    tris = topo.triangles()
    assert tris.tolist() == [[0, 1, 2], [3, 4, 5], [3, 5, 6], [7, 8, 9], [7, 9, 10], [7, 10, 11]]


def test_vertex_normals_of_flat_and_tilted_square():
    a = make()
    n = a.vertex_normals()
    np.testing.assert_allclose(n, np.broadcast_to([0, 0, 1], n.shape), atol=1e-6)
    # a 45 degree tilt about x must tilt every normal the same way
    rot = np.array([[1, 0, 0], [0, np.cos(0.7), -np.sin(0.7)], [0, np.sin(0.7), np.cos(0.7)]])
    nt = vertex_normals(square(1)[0] @ rot.T, a.topology)
    np.testing.assert_allclose(nt, np.broadcast_to(rot @ [0, 0, 1], nt.shape), atol=1e-6)


def test_area_weighting():
    # two triangles sharing vertex 0, one 4x larger: the normal leans to the big one
    pts = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 2], [0, 2, 0]], np.float32)
    topo = Topology(np.array([3, 3], np.int32), np.array([0, 1, 2, 0, 3, 4], np.int32))
    n0 = vertex_normals(pts, topo)[0]
    small = np.array([0, 0, 1.0]) * 0.5
    big = np.cross(pts[3], pts[4]) * 0.5
    expect = (small + big) / np.linalg.norm(small + big)
    np.testing.assert_allclose(n0, expect, atol=1e-6)


def test_synthetic_is_deterministic_and_valid():
    a, b = wave(20, 300, seed=3), wave(20, 300, seed=3)
    np.testing.assert_array_equal(a.points, b.points)
    assert not np.array_equal(a.points, wave(20, 300, seed=4).points)
    assert a.normals is not None
    rest, counts, idx = grid_topology(10)
    assert rest.shape == (10, 3) and idx.max() < 10 and (counts == 4).all()
    nc = non_cyclic(10, 50)
    d = np.linalg.norm(nc.points - nc.points[0], axis=(1, 2))
    assert (np.diff(d) > 0).all()

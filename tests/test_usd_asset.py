"""Whole USD assets: every animated Mesh read jointly (issue 17), checked against UsdSkel's
own bake in a session layer, OpenUSD's baked baselines and UsdGeom world transforms."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

pxr = pytest.importorskip("pxr")

from test_usd_support import DATA, need  # noqa: E402

import assetjump as aj  # noqa: E402
import assetjump.formats.usd  # noqa: E402  (registers AssetJumpAPI before any stage)
from assetjump.errors import ReadError  # noqa: E402

USD = DATA / "usd"
LBS = USD / "openusd" / "lbs.usda"
LBS_BAKED = USD / "openusd" / "baseline" / "lbs.baked.usda"
SHAPES = USD / "openusd" / "blendshapes.usda"
SHAPES_N = USD / "openusd" / "blendshapesWithNormals.usda"
SHAPES_N_BAKED = USD / "openusd" / "baseline" / "blendshapesWithNormals.baked.usda"
INTERP = USD / "InterpolationTest.usdz"
FIGURE = USD / "RiggedFigure.usdz"


def _baked_points(path: Path, prim: str, tc: np.ndarray, world: bool = False) -> np.ndarray:
    """UsdSkel.BakeSkinning of the whole stage into its session layer, then points."""
    from pxr import Gf, Usd, UsdGeom, UsdSkel

    stage = Usd.Stage.Open(str(path))
    session = stage.GetSessionLayer()
    session.timeCodesPerSecond = stage.GetTimeCodesPerSecond()
    stage.SetEditTarget(session)
    for root in [p for p in stage.Traverse() if p.IsA(UsdSkel.Root)]:
        assert UsdSkel.BakeSkinning(UsdSkel.Root(root), Gf.Interval(tc[0], tc[-1]))
    p = stage.GetPrimAtPath(prim)
    attr = UsdGeom.Mesh(p).GetPointsAttr()
    out = np.array([np.asarray(attr.Get(float(t))) for t in tc], np.float64)
    if world:
        out = _apply(p, tc, out)
    return out


def _apply(prim: object, tc: np.ndarray, pts: np.ndarray) -> np.ndarray:
    from pxr import UsdGeom

    x = UsdGeom.Xformable(prim)
    res = np.empty_like(pts, dtype=np.float64)
    for i, t in enumerate(tc):
        m = np.array(x.ComputeLocalToWorldTransform(float(t)), np.float64)
        res[i] = pts[i] @ m[:3, :3] + m[3, :3]
    return res


def _part(anim: aj.Animation, prim: str) -> np.ndarray:
    part = next(p for p in anim.parts if p.source["prim"] == prim)
    return anim.points[:, part.point_start:part.point_stop]


def _time_codes(anim: aj.Animation) -> np.ndarray:
    a, b = anim.metadata["time_codes"]
    return np.arange(a, b + 1)


def _mesh_facts(path: Path, prims: list[str]) -> tuple[int, int]:
    from pxr import Usd, UsdGeom

    stage = Usd.Stage.Open(str(path))
    meshes = [UsdGeom.Mesh(stage.GetPrimAtPath(p)) for p in prims]
    return (sum(len(m.GetPointsAttr().Get()) for m in meshes),
            sum(len(m.GetFaceVertexCountsAttr().Get()) for m in meshes))


# -- lbs.usda: three skinned meshes -----------------------------------------------------

@pytest.fixture(scope="module")
def lbs() -> aj.Animation:
    return aj.read(need(LBS))


def test_lbs_reads_the_three_skinned_meshes_jointly(lbs: aj.Animation) -> None:
    prims = ["/Root/Mesh", "/Root/MeshWithFaceVaryingNormals", "/Root/MeshWithNormals"]
    assert [p.source["prim"] for p in lbs.parts] == prims
    n, f = _mesh_facts(LBS, prims)
    assert lbs.n_points == n and lbs.n_faces == f
    # stage range 1..30 at 24 codes per second: 30 frames
    assert lbs.n_frames == 30 and lbs.frame_rate == 24.0
    assert lbs.metadata["skinned"] is True
    starts = [p.point_start for p in lbs.parts]
    assert starts == sorted(starts) and lbs.parts[-1].point_stop == lbs.n_points
    # faces of each part index that part's points only
    for p in lbs.parts:
        counts = lbs.face_vertex_counts
        c0 = int(counts[:p.face_start].sum())
        c1 = int(counts[:p.face_stop].sum())
        idx = lbs.face_vertex_indices[c0:c1]
        assert idx.min() >= p.point_start and idx.max() < p.point_stop


def test_lbs_equals_the_openusd_baseline_and_an_independent_bake(lbs: aj.Animation) -> None:
    from pxr import Usd, UsdGeom

    tc = _time_codes(lbs)
    baseline = Usd.Stage.Open(str(need(LBS_BAKED)))
    for part in lbs.parts:
        ours = _part(lbs, part.source["prim"])
        attr = UsdGeom.Mesh(baseline.GetPrimAtPath(part.source["prim"])).GetPointsAttr()
        ref = np.array([np.asarray(attr.Get(float(t))) for t in tc])
        np.testing.assert_allclose(ours, ref, atol=1e-4, err_msg=part.name)
        np.testing.assert_allclose(ours, _baked_points(LBS, part.source["prim"], tc),
                                   atol=1e-5, err_msg=part.name)
    assert float(np.abs(np.diff(lbs.points, axis=0)).max()) > 0.1  # it does move


def test_mesh_still_selects_one_part(lbs: aj.Animation) -> None:
    one = aj.read(LBS, mesh="/Root/MeshWithNormals")
    assert len(one.parts) == 1 and one.parts[0].point_start == 0
    np.testing.assert_array_equal(one.points, _part(lbs, "/Root/MeshWithNormals"))
    assert one.metadata["prim_path"] == "/Root/MeshWithNormals"


# -- blend shapes ------------------------------------------------------------------------

def test_blendshapes_with_normals_equal_the_baseline() -> None:
    from pxr import Usd, UsdGeom

    a = aj.read(need(SHAPES_N))
    tc = _time_codes(a)
    assert a.n_frames == 17 and len(a.parts) == 1
    baked = Usd.Stage.Open(str(need(SHAPES_N_BAKED)))  # kept: a dead stage kills its prims
    base = UsdGeom.Mesh(baked.GetPrimAtPath("/TestPlane/Mesh"))
    ref = np.array([np.asarray(base.GetPointsAttr().Get(float(t))) for t in tc])
    np.testing.assert_allclose(a.points, ref, atol=1e-5)
    # normal offsets of the shapes: the baked normals, unit length
    nattr = base.GetNormalsAttr()
    nref = np.array([np.asarray(nattr.Get(float(t))) for t in tc], np.float64)
    nref /= np.linalg.norm(nref, axis=2, keepdims=True)
    assert a.normals is not None
    np.testing.assert_allclose(a.normals, nref, atol=1e-4)


def test_blendshapes_in_betweens_match_the_ground_truth_mesh() -> None:
    whole = aj.read(need(SHAPES))
    # no default prim: the whole stage; the two meshes sit under different transforms,
    # so both are read in world space, where the ground truth is 12 units along +x
    assert [p.source["prim"] for p in whole.parts] == ["/GroundTruth/Mesh", "/TestPlane/Mesh"]
    assert whole.metadata["world_space"] is True and whole.n_frames == 3
    truth = _part(whole, "/GroundTruth/Mesh").astype(np.float64)
    plane = _part(whole, "/TestPlane/Mesh").astype(np.float64)
    np.testing.assert_allclose(truth - [12.0, 0.0, 0.0], plane, atol=1e-4)
    assert whole.parts[1].material == "/Materials/lambert1"
    only = aj.read(SHAPES, root="/TestPlane")
    assert len(only.parts) == 1 and only.metadata["world_space"] is False
    np.testing.assert_allclose(only.points, _baked_points(SHAPES, "/TestPlane/Mesh",
                                                          _time_codes(only)), atol=1e-5)


# -- xform-animated meshes ---------------------------------------------------------------

def test_interpolation_test_reads_every_xform_animated_mesh_in_world_space() -> None:
    from pxr import Usd, UsdGeom

    a = aj.read(need(INTERP))
    stage = Usd.Stage.Open(str(INTERP))
    moving = [str(p.GetPath()) for p in stage.Traverse() if p.IsA(UsdGeom.Mesh)
              and UsdGeom.Xformable(p).TransformMightBeTimeVarying()]
    assert len(moving) == 9
    assert [p.source["prim"] for p in a.parts] == moving  # the static Plane is not read
    n, f = _mesh_facts(INTERP, moving)
    assert a.n_points == n and a.n_faces == f
    assert a.n_frames == 42 and a.metadata["world_space"] is True
    tc = _time_codes(a)
    for part in a.parts:
        prim = stage.GetPrimAtPath(part.source["prim"])
        rest = np.asarray(UsdGeom.Mesh(prim).GetPointsAttr().Get(), np.float64)
        ref = _apply(prim, tc, np.broadcast_to(rest, (tc.size, *rest.shape)).copy())
        np.testing.assert_allclose(_part(a, part.source["prim"]), ref, atol=1e-5,
                                   err_msg=part.name)
        assert part.material is not None and part.material.startswith(
            "/InterpolationTest/Materials/")
    with pytest.raises(ReadError, match=r"/InterpolationTest/Geom/Plane is not animated"):
        aj.read(INTERP, mesh="/InterpolationTest/Geom/Plane")


# -- sparse keys ---------------------------------------------------------------------------

def test_rigged_figure_plays_every_time_code_between_its_two_keys() -> None:
    a = aj.read(need(FIGURE))
    assert a.n_frames == 31 and len(a.parts) == 1
    tc = _time_codes(a)
    np.testing.assert_array_equal(tc, np.arange(31.0))
    ref = _baked_points(FIGURE, a.parts[0].source["prim"], tc)
    np.testing.assert_allclose(a.points, ref, atol=1e-5)
    # the middle frame is a real in-between, not a held key
    assert not np.allclose(a.points[15], a.points[0], atol=1e-3)
    assert not np.allclose(a.points[15], a.points[30], atol=1e-3)


def test_root_must_exist(tmp_path: Path) -> None:
    with pytest.raises(ReadError, match=r"no prim /Nope \(root prims: /Root"):
        aj.read(need(LBS), root="/Nope")
    with pytest.raises(ReadError, match=r"no Mesh prim under /Root/Sphere"):
        aj.read(LBS, root="/Root/Sphere")

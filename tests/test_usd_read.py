"""USD import: time-sampled meshes, UsdSkel baking, world space, clear errors."""

from __future__ import annotations

import hashlib
import logging
from pathlib import Path

import numpy as np
import pytest
from test_usd_support import RIGGED_GLB, RIGGED_USDZ, need

import assetjump as aj
import assetjump.formats.usd
from assetjump.errors import ReadError


def _md5(p: Path) -> str:
    return hashlib.md5(p.read_bytes()).hexdigest()


@pytest.fixture(scope="module")
def rigged() -> aj.Animation:
    return aj.read(need(RIGGED_USDZ))


def _author(path: Path, frames: np.ndarray, *, tcps: float = 30.0, start: float = 10.0,
            step: float = 1.0, normals: np.ndarray | None = None, fv_normals: bool = False,
            topology: tuple[np.ndarray, np.ndarray] | None = None, up: str = "Z",
            mpu: float = 0.01, extra: dict[float, np.ndarray] | None = None,
            prim: str = "/World/Sheet", time_codes: np.ndarray | None = None) -> Path:
    """A time-sampled mesh written with pxr directly (independent of assetjump's writer)."""
    from pxr import Sdf, Usd, UsdGeom, Vt

    from assetjump.testing.synthetic import grid_topology

    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageUpAxis(stage, up)
    UsdGeom.SetStageMetersPerUnit(stage, mpu)
    stage.SetTimeCodesPerSecond(tcps)
    tcs = time_codes if time_codes is not None else start + step * np.arange(len(frames))
    stage.SetStartTimeCode(float(tcs[0]))
    stage.SetEndTimeCode(float(tcs[-1]))
    UsdGeom.Xform.Define(stage, Sdf.Path(prim).GetParentPath())
    mesh = UsdGeom.Mesh.Define(stage, prim)
    if topology is None:
        _, counts, idx = grid_topology(frames.shape[1])
    else:
        counts, idx = topology
    mesh.CreateFaceVertexCountsAttr(Vt.IntArray.FromNumpy(counts))
    mesh.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(idx))
    pv = None
    if normals is not None:
        pv = UsdGeom.PrimvarsAPI(mesh).CreatePrimvar(
            "normals", Sdf.ValueTypeNames.Normal3fArray,
            UsdGeom.Tokens.faceVarying if fv_normals else UsdGeom.Tokens.vertex)
    for i, t in enumerate(tcs):
        mesh.GetPointsAttr().Set(Vt.Vec3fArray.FromNumpy(frames[i]), float(t))
        if pv is not None and normals is not None:
            n = normals[i][idx] if fv_normals else normals[i]
            pv.Set(Vt.Vec3fArray.FromNumpy(np.ascontiguousarray(n)), float(t))
    for t, pts in (extra or {}).items():
        mesh.GetPointsAttr().Set(Vt.Vec3fArray.FromNumpy(pts), float(t))
    stage.GetRootLayer().Save()
    return path


def _wave(n_frames: int = 12, n_points: int = 36) -> aj.Animation:
    from assetjump.testing.synthetic import wave

    return wave(n_frames, n_points, seed=1)


# -- skinned ----------------------------------------------------------------------------

def test_rigged_simple_is_baked_by_usdskel(rigged: aj.Animation) -> None:
    assert rigged.n_frames == 50 and rigged.n_points == 160 and rigged.n_faces == 188
    assert rigged.frame_rate == 24.0
    np.testing.assert_allclose(rigged.times, np.arange(50) / 24.0)
    md = rigged.metadata
    assert md["skinned"] is True and md["up_axis"] == "Y" and md["meters_per_unit"] == 1.0
    assert md["prim_path"] == "/RiggedSimple/Geom/Z_UP/Armature/Bone_3/Cylinder_2"
    assert md["time_codes"] == [1.0, 50.0] and md["start_time_code"] == 1.0
    # the cylinder bends: the tip moves by more than one radius, the base stays put
    move = np.linalg.norm(rigged.points - rigged.points[0], axis=2).max(axis=0)
    assert move.max() > 1.0 and move.min() < 1e-4
    # symmetric clip: first and last samples are the same pose
    np.testing.assert_allclose(rigged.points[0], rigged.points[-1], atol=1e-5)


def test_rigged_simple_normals_are_skinned_too(rigged: aj.Animation) -> None:
    """primvars:normals are skinned by UsdSkel (not left static): they follow the bend."""
    from assetjump.animation import vertex_normals

    assert rigged.normals is not None and rigged.metadata["normals"] == "vertex"
    np.testing.assert_allclose(np.linalg.norm(rigged.normals, axis=2), 1.0, atol=1e-5)
    geometric = vertex_normals(rigged.points, rigged.topology)
    cos = (geometric * rigged.normals).sum(axis=2)
    assert cos.mean() > 0.99 and cos.min() > 0.95
    # frame 24 is bent: its normals differ from the rest pose's where the mesh moved
    moved = np.linalg.norm(rigged.points[24] - rigged.points[0], axis=1) > 0.5
    turn = (rigged.normals[24][moved] * rigged.normals[0][moved]).sum(axis=1)
    assert turn.min() < 0.95


def test_time_sampled_file_baked_from_rigged_simple(tmp_path: Path,
                                                    rigged: aj.Animation) -> None:
    """UsdSkel bakes RiggedSimple, the stage is flattened: a plain time-sampled usdc."""
    from pxr import Gf, Usd, UsdSkel

    stage = Usd.Stage.Open(str(RIGGED_USDZ))
    stage.SetEditTarget(stage.GetSessionLayer())
    root = UsdSkel.Root(stage.GetPrimAtPath("/RiggedSimple/Geom/Z_UP/Armature/Bone_3"))
    assert UsdSkel.BakeSkinning(root, Gf.Interval(1, 50))
    flat = tmp_path / "rigged_baked.usdc"
    assert stage.Export(str(flat))
    baked = aj.read(flat)
    assert baked.metadata["skinned"] is False and baked.n_frames == 50
    np.testing.assert_array_equal(baked.points, rigged.points)
    np.testing.assert_array_equal(baked.face_vertex_indices, rigged.face_vertex_indices)
    np.testing.assert_allclose(baked.times, rigged.times)
    # the flattened file keeps only static primvars:normals: they are not used for moving points
    assert baked.normals is None and baked.metadata["normals"] == "static (ignored)"


def test_source_is_never_modified(tmp_path: Path) -> None:
    src = need(RIGGED_USDZ)
    before = _md5(src)
    aj.read(src)
    aj.read(src, space="world")
    assert _md5(src) == before


def test_skinning_matches_independent_lbs(rigged: aj.Animation) -> None:
    """Linear blend skinning recomputed in numpy from the authored joint data."""
    from pxr import Usd, UsdGeom, UsdSkel

    stage = Usd.Stage.Open(str(RIGGED_USDZ))
    skel = UsdSkel.Skeleton(stage.GetPrimAtPath("/RiggedSimple/Geom/Z_UP/Armature/Bone_3/"
                                                "Skeleton"))
    anim = UsdSkel.Animation(stage.GetPrimAtPath("/RiggedSimple/Animations/skelAnim_0"))
    mesh = stage.GetPrimAtPath("/RiggedSimple/Geom/Z_UP/Armature/Bone_3/Cylinder_2")
    rest = np.asarray(UsdGeom.Mesh(mesh).GetPointsAttr().Get(), np.float64)
    bind = np.array(skel.GetBindTransformsAttr().Get(), np.float64)  # (J, 4, 4) row-vector
    topo = [str(j) for j in skel.GetJointsAttr().Get()]
    parent = [topo.index(j.rsplit("/", 1)[0]) if "/" in j else -1 for j in topo]
    idx = np.asarray(mesh.GetAttribute("primvars:skel:jointIndices").Get()).reshape(-1, 4)
    wts = np.asarray(mesh.GetAttribute("primvars:skel:jointWeights").Get()).reshape(-1, 4)

    def local(t: float) -> np.ndarray:
        tr = np.asarray(anim.GetTranslationsAttr().Get(t), np.float64)
        q = np.asarray([[r.GetReal(), *r.GetImaginary()] for r in anim.GetRotationsAttr().Get(t)])
        sc = np.asarray(anim.GetScalesAttr().Get(t), np.float64)
        out = np.zeros((len(topo), 4, 4))
        for j, (w, x, y, z) in enumerate(q / np.linalg.norm(q, axis=1, keepdims=True)):
            rot = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
            # row-vector convention: M = S * R^T, translation in the last row
            out[j, :3, :3] = np.diag(sc[j]) @ rot.T
            out[j, 3, :3] = tr[j]
            out[j, 3, 3] = 1
        return out

    for f, t in ((0, 1.0), (12, 13.0), (24, 25.0)):
        loc = local(t)
        world = np.zeros_like(loc)
        for j in range(len(topo)):
            world[j] = loc[j] if parent[j] < 0 else loc[j] @ world[parent[j]]
        skin = np.stack([np.linalg.inv(bind[j]) @ world[j] for j in range(len(topo))])
        hom = np.c_[rest, np.ones(len(rest))]
        moved = np.zeros((len(rest), 3))
        for k in range(4):
            moved += wts[:, k:k + 1] * np.einsum("pi,pij->pj", hom, skin[idx[:, k]])[:, :3]
        np.testing.assert_allclose(rigged.points[f], moved, atol=2e-5)


def test_world_space_applies_the_authored_transforms(rigged: aj.Animation) -> None:
    from pxr import Usd

    world = aj.read(RIGGED_USDZ, space="world")
    stage = Usd.Stage.Open(str(RIGGED_USDZ))
    m = np.eye(4)
    for p in ("/RiggedSimple/Geom/Z_UP/Armature", "/RiggedSimple/Geom/Z_UP"):
        m = m @ np.array(stage.GetPrimAtPath(p).GetAttribute("xformOp:transform").Get())
    expect = rigged.points.astype(np.float64) @ m[:3, :3] + m[3, :3]
    np.testing.assert_allclose(world.points, expect, atol=1e-5)
    assert world.metadata["space"] == "world"
    # the Z_UP group makes the cylinder stand on +Y in the Y-up stage
    lo, hi = world.bounds()
    assert hi[1] - lo[1] > 8.0 and hi[2] - lo[2] < 2.1


def test_rigged_simple_usd_and_gltf_agree_up_to_units_and_axes(rigged: aj.Animation) -> None:
    """The usd-wg and Cesium RiggedSimple: the same skinned cylinder, Y up, meters.

    Measured: the two public files are not the same mesh or animation (160 points / 2
    joints / 50 frames versus 448 unique positions / 4 joints / 161 frames), so this checks
    what they do share: the axis mapping is the identity, both are unit-radius cylinders
    standing on +Y with nearly equal heights, and both bend away from their rest pose.
    """
    try:
        from assetjump.formats import gltf  # noqa: F401
    except ImportError as exc:  # pragma: no cover - depends on the parallel glTF work
        pytest.skip(f"glTF reader not importable yet: {exc}")
    from scipy.spatial import cKDTree

    g = aj.read(need(RIGGED_GLB))
    u = aj.read(RIGGED_USDZ, space="world")
    scale = u.metadata["meters_per_unit"] / g.metadata.get("meters_per_unit", 1.0)
    assert g.metadata.get("up_axis", "Y") == u.metadata["up_axis"] == "Y"
    a, b = u.points[0] * scale, g.points[0]
    import itertools

    scores = []
    for perm in itertools.permutations(range(3)):
        for signs in itertools.product((1, -1), repeat=3):
            m = np.zeros((3, 3))
            m[range(3), perm] = signs
            scores.append((float(cKDTree(b).query(a @ m.T)[0].mean()), perm, signs))
    scores.sort()
    # a cylinder is symmetric about its axis, so x/z mappings tie; the up axis must not move
    tied = [s for s in scores if s[0] < scores[0][0] + 1e-6]
    assert all(perm[1] == 1 and signs[1] == 1 for _, perm, signs in tied)
    for pts in (a, b):
        radial = np.linalg.norm(pts[:, [0, 2]], axis=1)
        assert abs(radial.max() - 1.0) < 1e-3
    hu = np.ptp(a[:, 1])
    hg = np.ptp(b[:, 1])
    assert abs(hu - hg) / hg < 0.05
    for anim in (u, g):
        assert np.linalg.norm(anim.points - anim.points[0], axis=2).max() > 1.0


# -- time-sampled -----------------------------------------------------------------------

def test_time_sampled_points_and_vertex_normals(tmp_path: Path) -> None:
    w = _wave()
    f = _author(tmp_path / "sheet.usdc", w.points, normals=w.normals, tcps=30, start=10)
    a = aj.read(f)
    np.testing.assert_array_equal(a.points, w.points)
    assert a.normals is not None
    np.testing.assert_allclose(a.normals, w.normals, atol=1e-6)
    np.testing.assert_allclose(a.times, np.arange(12) / 30.0)
    assert a.frame_rate == 30.0
    np.testing.assert_array_equal(a.face_vertex_indices, w.face_vertex_indices)
    assert a.metadata["up_axis"] == "Z" and a.metadata["meters_per_unit"] == 0.01
    assert a.metadata["time_codes"] == [10.0, 21.0] and a.metadata["normals"] == "vertex"
    assert a.metadata["skinned"] is False and a.metadata["prim_path"] == "/World/Sheet"


def test_mesh_inside_an_instance_is_found(tmp_path: Path) -> None:
    from pxr import Sdf, Usd

    w = _wave()
    proto = _author(tmp_path / "proto.usdc", w.points, prim="/Proto/Sheet", start=0)
    f = tmp_path / "instanced.usda"
    stage = Usd.Stage.CreateNew(str(f))
    stage.SetTimeCodesPerSecond(30)
    inst = stage.DefinePrim("/Inst")
    inst.GetReferences().AddReference(str(proto), Sdf.Path("/Proto"))
    inst.SetInstanceable(True)
    stage.GetRootLayer().Save()
    a = aj.read(f)
    assert a.metadata["prim_path"] == "/Inst/Sheet"
    np.testing.assert_array_equal(a.points, w.points)


def test_every_time_code_of_the_range_is_a_frame_as_usdview_plays_it(tmp_path: Path) -> None:
    # samples on every other code: usdview plays every code and USD interpolates between
    w = _wave()
    a = aj.read(_author(tmp_path / "s.usda", w.points, tcps=24, start=0, step=2))
    assert a.frame_rate == 24.0 and a.n_frames == 23
    np.testing.assert_allclose(a.times, np.arange(23) / 24.0)
    np.testing.assert_array_equal(a.points[::2], w.points)
    np.testing.assert_allclose(a.points[1::2], 0.5 * (w.points[:-1] + w.points[1:]), atol=1e-6)


def test_face_varying_normals_are_averaged_per_point(tmp_path: Path) -> None:
    w = _wave()
    a = aj.read(_author(tmp_path / "fv.usdc", w.points, normals=w.normals, fv_normals=True))
    assert a.normals is not None and a.metadata["normals"] == "faceVarying"
    # every corner of a point carries the point's normal, so the average is that normal
    used = np.unique(w.face_vertex_indices)
    np.testing.assert_allclose(a.normals[:, used], w.normals[:, used], atol=1e-6)


def test_mesh_selection_and_ambiguity(tmp_path: Path) -> None:
    from pxr import Usd, UsdGeom, Vt

    w = _wave()
    f = _author(tmp_path / "two.usdc", w.points)
    stage = Usd.Stage.Open(str(f))
    other = UsdGeom.Mesh.Define(stage, "/World/Other")
    other.CreateFaceVertexCountsAttr(Vt.IntArray.FromNumpy(w.face_vertex_counts))
    other.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(w.face_vertex_indices))
    for i in range(5):
        other.GetPointsAttr().Set(Vt.Vec3fArray.FromNumpy(w.points[i] * 2), float(10 + i))
    static = UsdGeom.Mesh.Define(stage, "/World/Static")
    static.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(w.points[0]))
    stage.GetRootLayer().Save()
    # both animated meshes are parts of one animation over the stage's range; the static
    # one is not read
    both = aj.read(f)
    assert [p.source["prim"] for p in both.parts] == ["/World/Sheet", "/World/Other"]
    assert both.n_frames == 12 and both.n_points == 2 * w.n_points
    np.testing.assert_array_equal(both.points[:, :w.n_points], w.points)
    np.testing.assert_array_equal(both.points[:5, w.n_points:], w.points[:5] * 2)
    # after its last sample at code 14 the mesh holds its value (USD's rule)
    np.testing.assert_array_equal(both.points[11, w.n_points:], w.points[4] * 2)
    np.testing.assert_array_equal(both.face_vertex_indices[w.face_vertex_indices.size:],
                                  w.face_vertex_indices + w.n_points)
    a = aj.read(f, mesh="/World/Other")
    assert a.n_frames == 12 and a.metadata["prim_path"] == "/World/Other"
    assert len(a.parts) == 1 and a.parts[0].source == {"prim": "/World/Other"}
    with pytest.raises(ReadError, match=r"no prim /World/Nope.*/World/Sheet"):
        aj.read(f, mesh="/World/Nope")
    with pytest.raises(ReadError, match=r"/World/Static is not animated"):
        aj.read(f, mesh="/World/Static")
    with pytest.raises(ReadError, match="not a Mesh"):
        aj.read(f, mesh="/World")


def test_changing_topology_is_an_error(tmp_path: Path) -> None:
    w = _wave()
    f = _author(tmp_path / "topo.usdc", w.points, extra={100.0: w.points[0][:-3]},
                time_codes=10 + np.arange(12.0))
    # the extra sample sits outside the authored range, so it is ignored...
    assert aj.read(f).n_frames == 12
    g = _author(tmp_path / "topo2.usdc", np.concatenate([w.points, w.points[:1]]),
                time_codes=np.arange(13.0))
    from pxr import Usd, Vt

    stage = Usd.Stage.Open(str(g))
    stage.GetPrimAtPath("/World/Sheet").GetAttribute("points").Set(
        Vt.Vec3fArray.FromNumpy(w.points[0][:-3]), 5.0)
    stage.GetRootLayer().Save()
    with pytest.raises(ReadError, match=r"points has 33 points at time code 5.*topology"):
        aj.read(g)


def test_changing_face_counts_is_an_error(tmp_path: Path) -> None:
    from pxr import Usd, Vt

    w = _wave()
    f = _author(tmp_path / "faces.usdc", w.points)
    stage = Usd.Stage.Open(str(f))
    attr = stage.GetPrimAtPath("/World/Sheet").GetAttribute("faceVertexIndices")
    idx = w.face_vertex_indices.copy()
    attr.Set(Vt.IntArray.FromNumpy(idx), 10.0)
    attr.Set(Vt.IntArray.FromNumpy(idx[::-1].copy()), 15.0)
    stage.GetRootLayer().Save()
    with pytest.raises(ReadError, match=r"topology of /World/Sheet changes over time"):
        aj.read(f)


def test_missing_samples_are_interpolated_like_usdview(tmp_path: Path) -> None:
    w = _wave()
    tcs = np.r_[np.arange(6.0), np.arange(9.0, 15.0)]
    f = _author(tmp_path / "gap.usdc", w.points, time_codes=tcs)
    a = aj.read(f)
    assert a.n_frames == 15
    np.testing.assert_array_equal(a.points[tcs.astype(int)], w.points)
    # code 7 is halfway between the samples at 5 and 9 (frames 5 and 6 of the wave)
    np.testing.assert_allclose(a.points[7], w.points[5] + 0.5 * (w.points[6] - w.points[5]),
                               atol=1e-6)


def test_nan_points_are_an_error(tmp_path: Path) -> None:
    w = _wave()
    pts = w.points.copy()
    pts[4, 7, 1] = np.nan
    f = _author(tmp_path / "nan.usdc", pts, start=0)
    with pytest.raises(ReadError, match=r"NaN or Inf values at time code 4"):
        aj.read(f)


@pytest.mark.parametrize("n", [1, 2])
def test_too_few_frames_is_an_error(tmp_path: Path, n: int) -> None:
    w = _wave()
    f = _author(tmp_path / "short.usdc", w.points[:n])
    with pytest.raises(ReadError, match=r"at least 3 frames"):
        aj.read(f)


def test_unreadable_and_unknown_options(tmp_path: Path) -> None:
    bad = tmp_path / "bad.usda"
    bad.write_text('#usda 1.0\ndef Mesh "m" {\n  point3f[] points = [(0,0,0)\n}\n')
    with pytest.raises(ReadError, match="USD cannot open the file"):
        aj.read(bad)
    w = _wave()
    f = _author(tmp_path / "ok.usdc", w.points)
    with pytest.raises(ReadError, match="colour"):
        aj.read(f, colour="red")


def test_usd_warnings_go_to_logging(capfd: pytest.CaptureFixture[str]) -> None:
    from pxr import Sdf

    from assetjump.formats.usd.common import diagnostics

    records: list[logging.LogRecord] = []

    class Keep(logging.Handler):
        def emit(self, record: logging.LogRecord) -> None:
            records.append(record)

    logger = logging.getLogger("assetjump.formats.usd")
    handler, old_level = Keep(), logger.level
    logger.addHandler(handler)
    logger.setLevel(logging.WARNING)
    try:
        capfd.readouterr()
        with diagnostics("here"):
            Sdf.Path("not a valid path !!")
        # USD itself printed nothing: the warning arrives only through logging
        err = capfd.readouterr().err
    finally:
        logger.removeHandler(handler)
        logger.setLevel(old_level)
    assert any("Ill-formed SdfPath" in r.getMessage() and r.levelno == logging.WARNING
               for r in records)
    assert "Warning: in SdfPath" not in err  # USD's own stderr format

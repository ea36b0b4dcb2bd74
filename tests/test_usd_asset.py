"""Whole USD assets: every animated Mesh read jointly (issue 17), checked against UsdSkel's
own bake in a session layer, OpenUSD's baked baselines and UsdGeom world transforms."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from test_usd_support import DATA, need

import assetjump as aj
import assetjump.formats.usd
from assetjump.errors import ReadError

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
    assert whole.metadata["space"] == "world" and whole.n_frames == 3
    truth = _part(whole, "/GroundTruth/Mesh").astype(np.float64)
    plane = _part(whole, "/TestPlane/Mesh").astype(np.float64)
    np.testing.assert_allclose(truth - [12.0, 0.0, 0.0], plane, atol=1e-4)
    assert whole.parts[1].material == "/Materials/lambert1"
    only = aj.read(SHAPES, root="/TestPlane")
    assert len(only.parts) == 1 and only.metadata["space"] == "local"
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
    assert a.n_frames == 42 and a.metadata["space"] == "world"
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


# -- writing over the source -------------------------------------------------------------

_ANALYSES: dict[Path, tuple[aj.Animation, object]] = {}


def _analysis(path: Path) -> tuple[aj.Animation, object]:
    if path not in _ANALYSES:
        anim = aj.read(need(path))
        _ANALYSES[path] = (anim, aj.analyze(anim, n_components=6, n_velocity_components=3))
    return _ANALYSES[path]


def _played(out: Path, parts: tuple[aj.Part, ...], n: int) -> np.ndarray:
    """World-space points of the parts as USD plays ``out``: UsdSkel's bake into a session
    layer, then every mesh's UsdGeom world transform."""
    from pxr import Gf, Usd, UsdGeom, UsdSkel

    stage = Usd.Stage.Open(str(out))
    session = stage.GetSessionLayer()
    session.timeCodesPerSecond = stage.GetTimeCodesPerSecond()
    stage.SetEditTarget(session)
    roots = sorted((p.GetPath() for p in stage.Traverse() if p.IsA(UsdSkel.Root)),
                   key=lambda r: r.pathElementCount)
    for r in roots:
        prim = stage.GetPrimAtPath(r)
        if prim.IsA(UsdSkel.Root):  # an outer bake consumes the inner roots
            assert UsdSkel.BakeSkinning(UsdSkel.Root(prim), Gf.Interval(0, n - 1))
    out_parts = []
    for part in parts:
        prim = stage.GetPrimAtPath(part.source["prim"])
        attr = UsdGeom.Mesh(prim).GetPointsAttr()
        pts = np.array([np.asarray(attr.Get(float(t))) for t in range(n)], np.float64)
        out_parts.append(_apply(prim, np.arange(float(n)), pts))
    return np.concatenate(out_parts, axis=1)


def _placed(an: object, pts: np.ndarray) -> np.ndarray:
    m = np.asarray(an.metadata.get("local_to_world", np.eye(4).ravel()), np.float64)  # type: ignore[attr-defined]
    m = m.reshape(4, 4)
    return pts.astype(np.float64) @ m[:3, :3] + m[3, :3]


def _errors(path: Path) -> set[str]:
    return {f["code"] + " " + f["message"] for f in assetjump.formats.usd.validate(path)
            if f["severity"] == "error"}


@pytest.mark.parametrize("asset", [LBS, INTERP, FIGURE], ids=["lbs", "interpolation", "figure"])
@pytest.mark.parametrize("suffix,opts", [(".usda", {}), (".usdc", {"flatten": True}),
                                         (".usdz", {})], ids=["layer", "flat", "usdz"])
def test_analysis_over_the_source_plays_the_reconstruction(tmp_path: Path, asset: Path,
                                                           suffix: str, opts: dict) -> None:
    anim, an = _analysis(asset)
    out = tmp_path / f"an{suffix}"
    aj.write(an, out, **opts)
    back = aj.read_analysis(out)
    assert back.parts == an.parts  # type: ignore[attr-defined]
    np.testing.assert_array_equal(back.eigenframes, an.eigenframes)  # type: ignore[attr-defined]
    np.testing.assert_array_equal(back.topology.face_vertex_indices,
                                  an.topology.face_vertex_indices)  # type: ignore[attr-defined]
    rec = aj.reconstruct(an, an.weights).points  # type: ignore[attr-defined]
    played = _played(out, an.parts, an.n_frames)  # type: ignore[attr-defined]
    np.testing.assert_allclose(played, _placed(an, rec), atol=1e-5)
    # ...which is the source up to the PCA error: nothing moves twice
    np.testing.assert_allclose(played, _placed(an, anim.points), atol=0.5)
    # UsdValidation: nothing the source did not have already (stage metadata is fixed)
    # (InterpolationTest's own token-typed shader input included: see
    # test_a_mistyped_shader_input_is_replaced_in_the_layer)
    assert _errors(out) == set()


@pytest.mark.parametrize("flatten", [False, True], ids=["layer", "flat"])
def test_a_mistyped_shader_input_is_replaced_in_the_layer(tmp_path: Path,
                                                          flatten: bool) -> None:
    import hashlib

    from pxr import Sdf, Usd, UsdShade

    mat = "/InterpolationTest/Materials/Material_009"
    _, an = _analysis(INTERP)
    before = hashlib.md5(INTERP.read_bytes()).hexdigest()
    finding = ("usdShadeValidators:ShaderSdrCompliance.MismatchedPropertyType Incorrect type "
               f"for {mat}/uvReader_st.inputs:varname. Expected 'string'; got 'token'.")
    assert finding in _errors(INTERP)  # the source's own error...
    out = tmp_path / ("an.usdc" if flatten else "an.usda")
    aj.write(an, out, flatten=flatten)
    assert _errors(out) == set()  # ...is not the output's
    assert hashlib.md5(INTERP.read_bytes()).hexdigest() == before
    src = Usd.Stage.Open(str(INTERP))
    assert src.GetAttributeAtPath(f"{mat}/uvReader_st.inputs:varname").GetTypeName() == (
        Sdf.ValueTypeNames.Token)
    dst = Usd.Stage.Open(str(out))
    # the texture still reads its UVs from primvar "st" through a PrimvarReader_float2
    texture = UsdShade.Shader(dst.GetPrimAtPath(f"{mat}/diffuseColor_texture"))
    (conn,) = texture.GetInput("st").GetConnectedSources()[0]
    reader = UsdShade.Shader(conn.source.GetPrim())
    assert reader.GetIdAttr().Get() == "UsdPrimvarReader_float2"
    varname = reader.GetInput("varname")
    assert varname.GetTypeName() == Sdf.ValueTypeNames.String and varname.Get() == "st"
    assert conn.sourceName == "result"
    if flatten:  # one layer: the input is re-declared in place
        assert reader.GetPath() == f"{mat}/uvReader_st"
        assert not dst.GetPrimAtPath(f"{mat}/assetjump_uvReader_st")
    else:  # over the source: a copy, the source's shader inactive in the layer only
        assert reader.GetPath() == f"{mat}/assetjump_uvReader_st"
        assert not dst.GetPrimAtPath(f"{mat}/uvReader_st").IsActive()
        assert Sdf.Layer.FindOrOpen(str(out)).GetPrimAtPath(
            f"{mat}/uvReader_st").active is False
    # the surface still samples that texture for its colour
    surface = UsdShade.Material(dst.GetPrimAtPath(mat)).ComputeSurfaceSource()[0]
    (diffuse,) = surface.GetInput("diffuseColor").GetConnectedSources()[0]
    assert diffuse.source.GetPath() == texture.GetPath()


def _mistyped_source(path: Path, taken: bool) -> Path:
    """An animated mesh bound to a material whose PrimvarReader_float2 declares
    ``token inputs:varname`` (``taken``: a prim already holds the copy's name)."""
    from pxr import Sdf, Usd, UsdGeom, UsdShade, Vt

    from assetjump.testing.synthetic import grid_topology

    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageUpAxis(stage, "Y")
    UsdGeom.SetStageMetersPerUnit(stage, 1.0)
    stage.SetStartTimeCode(0)
    stage.SetEndTimeCode(9)
    stage.SetDefaultPrim(UsdGeom.Xform.Define(stage, "/Asset").GetPrim())
    rest, counts, idx = grid_topology(25)
    mesh = UsdGeom.Mesh.Define(stage, "/Asset/Sheet")
    mesh.CreateFaceVertexCountsAttr(Vt.IntArray.FromNumpy(counts))
    mesh.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(idx))
    for t in range(10):
        p = rest.astype(np.float32).copy()
        p[:, 2] = np.sin(2.0 * p[:, 0] + 0.5 * t) * np.cos(1.3 * p[:, 1] - 0.3 * t)
        mesh.GetPointsAttr().Set(Vt.Vec3fArray.FromNumpy(p), float(t))
    mat = UsdShade.Material.Define(stage, "/Asset/Mat")
    surface = UsdShade.Shader.Define(stage, "/Asset/Mat/Surface")
    surface.SetShaderId("UsdPreviewSurface")
    reader = UsdShade.Shader.Define(stage, "/Asset/Mat/reader")
    reader.SetShaderId("UsdPrimvarReader_float2")
    reader.CreateInput("varname", Sdf.ValueTypeNames.Token).Set("st")
    out = reader.CreateOutput("result", Sdf.ValueTypeNames.Float2)
    surface.CreateInput("roughness", Sdf.ValueTypeNames.Float).Set(0.5)
    surface.CreateInput("metallic", Sdf.ValueTypeNames.Float).Set(0.0)
    # a float2 feeding nothing visible is enough for the network to be connected
    uv = UsdShade.Shader.Define(stage, "/Asset/Mat/Transform")
    uv.SetShaderId("UsdTransform2d")
    uv.CreateInput("in", Sdf.ValueTypeNames.Float2).ConnectToSource(out)
    uv.CreateOutput("result", Sdf.ValueTypeNames.Float2)
    mat.CreateSurfaceOutput().ConnectToSource(surface.ConnectableAPI(), "surface")
    UsdShade.MaterialBindingAPI.Apply(mesh.GetPrim()).Bind(mat)
    if taken:
        UsdGeom.Scope.Define(stage, "/Asset/Mat/assetjump_reader")
    stage.GetRootLayer().Save()
    return path


@pytest.mark.parametrize("taken", [False, True], ids=["copied", "name-taken"])
def test_a_mistyped_shader_of_any_source_is_replaced_unless_its_name_is_taken(
        tmp_path: Path, taken: bool) -> None:
    import logging

    from pxr import Usd

    src = _mistyped_source(tmp_path / "src.usda", taken)
    an = aj.analyze(aj.read(src), n_components=3, n_velocity_components=2)
    out = tmp_path / "an.usda"
    records: list[str] = []

    class Keep(logging.Handler):
        def emit(self, record: logging.LogRecord) -> None:
            records.append(record.getMessage())

    # a handler of its own: the CLI tests leave this logger unpropagated
    logger = logging.getLogger("assetjump.formats.usd")
    handler, old_level = Keep(), logger.level
    logger.addHandler(handler)
    logger.setLevel(logging.INFO)
    try:
        aj.write(an, out)
    finally:
        logger.removeHandler(handler)
        logger.setLevel(old_level)
    text = "\n".join(records)
    # the relative sublayer path is set after the stage is gone: no recomposition that
    # resolves it against the working directory
    assert "Could not load sublayer" not in text
    mismatch = [e for e in _errors(out) if "MismatchedPropertyType" in e]
    dst = Usd.Stage.Open(str(out))
    conn = dst.GetAttributeAtPath("/Asset/Mat/Transform.inputs:in").GetConnections()
    if taken:  # kept as the source has it, and said so
        assert len(mismatch) == 1 and "reader.inputs:varname" in mismatch[0]
        assert [str(c) for c in conn] == ["/Asset/Mat/reader.outputs:result"]
        assert "mistyped inputs inputs:varname kept" in text
    else:
        assert _errors(out) == set()
        assert [str(c) for c in conn] == ["/Asset/Mat/assetjump_reader.outputs:result"]
        assert not dst.GetPrimAtPath("/Asset/Mat/reader").IsActive()
    # a source of time-sampled points (no default) is written over too, not standalone,
    # and the layer's mean and blend shapes hide the source's samples
    from pxr import Sdf

    assert Sdf.Layer.FindOrOpen(str(out)).subLayerPaths == ["src.usda"]
    rec = aj.reconstruct(an, an.weights).points  # type: ignore[attr-defined]
    np.testing.assert_allclose(_played(out, an.parts, an.n_frames),  # type: ignore[attr-defined]
                               _placed(an, rec), atol=1e-5)
    assert Usd.Stage.Open(str(src)).GetAttributeAtPath(
        "/Asset/Mat/reader.inputs:varname").GetTypeName() == "token"


def test_the_layer_keeps_the_source_and_names_it_relatively(tmp_path: Path) -> None:
    import hashlib

    from pxr import Sdf, Usd, UsdGeom, UsdShade

    _, an = _analysis(INTERP)
    before = hashlib.md5(INTERP.read_bytes()).hexdigest()
    out = tmp_path / "deep" / "an.usda"
    out.parent.mkdir()
    aj.write(an, out)
    assert hashlib.md5(INTERP.read_bytes()).hexdigest() == before
    layer = Sdf.Layer.FindOrOpen(str(out))
    (sub,) = layer.subLayerPaths
    assert not Path(sub).is_absolute() and (out.parent / sub).resolve() == INTERP.resolve()
    src, dst = Usd.Stage.Open(str(INTERP)), Usd.Stage.Open(str(out))
    assert dst.GetDefaultPrim().GetPath() == src.GetDefaultPrim().GetPath()
    assert UsdGeom.GetStageUpAxis(dst) == UsdGeom.GetStageUpAxis(src)
    mats = [p for p in src.Traverse() if p.IsA(UsdShade.Material)]
    assert len(mats) == 10 and all(dst.GetPrimAtPath(p.GetPath()).IsA(UsdShade.Material)
                                   for p in mats)
    for part in an.parts:  # type: ignore[attr-defined]
        prim = dst.GetPrimAtPath(part.source["prim"])
        bound, _ = UsdShade.MaterialBindingAPI(prim).ComputeBoundMaterial()
        assert str(bound.GetPath()) == part.material
        for pv in UsdGeom.PrimvarsAPI(src.GetPrimAtPath(part.source["prim"])).GetPrimvars():
            if pv.GetPrimvarName() != "normals":
                got = UsdGeom.PrimvarsAPI(prim).GetPrimvar(pv.GetPrimvarName())
                assert np.array_equal(np.asarray(got.Get()), np.asarray(pv.Get()))
    # the static plane is not a part and is exactly the source's
    plane = "/InterpolationTest/Geom/Plane"
    assert np.array_equal(np.asarray(UsdGeom.Mesh(dst.GetPrimAtPath(plane)).GetPointsAttr()
                                     .Get()), np.asarray(UsdGeom.Mesh(src.GetPrimAtPath(plane))
                                                         .GetPointsAttr().Get()))
    # only overrides in our layer: no prim of the source is redefined
    assert layer.GetPrimAtPath(plane) is None


def test_usdz_is_self_contained_and_deterministic(tmp_path: Path) -> None:
    import shutil

    from pxr import Usd, UsdShade

    _, an = _analysis(INTERP)
    a, b = tmp_path / "1" / "a.usdz", tmp_path / "2" / "a.usdz"
    a.parent.mkdir()
    b.parent.mkdir()
    aj.write(an, a)
    aj.write(an, b)
    assert a.read_bytes() == b.read_bytes()
    moved = tmp_path / "elsewhere" / "x.usdz"
    moved.parent.mkdir()
    shutil.copy(a, moved)
    stage = Usd.Stage.Open(str(moved))
    assert not stage.GetRootLayer().subLayerPaths
    tex = UsdShade.Shader(stage.GetPrimAtPath(
        "/InterpolationTest/Materials/Material_009/diffuseColor_texture"))
    value = tex.GetInput("file").Get()
    assert value.resolvedPath.startswith(str(moved)) and value.resolvedPath.endswith(".jpg]")


@pytest.mark.parametrize("asset", [LBS, INTERP, FIGURE], ids=["lbs", "interpolation", "figure"])
@pytest.mark.parametrize("bake", ["weights", "points"])
def test_sequences_over_the_source_play_the_generated_frames(tmp_path: Path, asset: Path,
                                                             bake: str) -> None:
    _, an = _analysis(asset)
    seq = aj.generate(an, n_frames=40, seed=3)
    out = tmp_path / f"seq.{bake}.usda"
    aj.write(seq, out, bake=bake)
    played = _played(out, an.parts, seq.n_frames)  # type: ignore[attr-defined]
    rec = aj.reconstruct(an, seq).points
    np.testing.assert_allclose(played, _placed(an, rec), atol=1e-5)
    assert _errors(out) <= {e.replace(str(asset), str(out)) for e in _errors(asset)}


def test_an_unresolvable_texture_is_one_error_and_nothing_is_written(tmp_path: Path) -> None:
    text = need(LBS).read_text()
    src = tmp_path / "lbs_tex.usda"
    src.write_text(text.replace('def SkelRoot "Root"', '''def Material "Mat"
{
    def Shader "Tex"
    {
        uniform token info:id = "UsdUVTexture"
        asset inputs:file = @textures/missing.png@
    }
}

def SkelRoot "Root"''', 1))
    anim = aj.read(src)
    an = aj.analyze(anim, n_components=3, n_velocity_components=2)
    out = tmp_path / "out" / "an.usdz"
    out.parent.mkdir()
    with pytest.raises(aj.WriteError,
                       match=r"/Mat/Tex\.inputs:file: asset @textures/missing\.png@ .* cannot "
                             r"be resolved"):
        aj.write(an, out)
    assert list(out.parent.iterdir()) == []


def test_a_part_whose_topology_changes_is_named(tmp_path: Path) -> None:
    from pxr import Usd, UsdGeom, Vt

    from assetjump.testing.synthetic import grid_topology, wave

    w = wave(8, 36, seed=2)
    f = tmp_path / "two.usda"
    stage = Usd.Stage.CreateNew(str(f))
    stage.SetStartTimeCode(0)
    stage.SetEndTimeCode(7)
    UsdGeom.Xform.Define(stage, "/W")
    stage.SetDefaultPrim(stage.GetPrimAtPath("/W"))
    _, counts, idx = grid_topology(36)
    for name in ("A", "B"):
        m = UsdGeom.Mesh.Define(stage, f"/W/{name}")
        m.CreateFaceVertexCountsAttr(Vt.IntArray.FromNumpy(counts))
        m.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(idx))
        for i in range(8):
            pts = w.points[i] if (name == "A" or i != 5) else w.points[i][:30]
            m.GetPointsAttr().Set(Vt.Vec3fArray.FromNumpy(np.ascontiguousarray(pts)), float(i))
    stage.GetRootLayer().Save()
    with pytest.raises(ReadError, match=r"two\.usda: /W/B\.points has 30 points at time code "
                                        r"5 .*topology changes"):
        aj.read(f)


def test_a_sequence_from_a_read_back_analysis_layers_over_the_analysis(tmp_path: Path) -> None:
    # the build step: analyse once, later read the analysis asset and generate from it
    _, an = _analysis(LBS)
    first = tmp_path / "lbs.jump.usda"
    aj.write(an, first)
    back = aj.read_analysis(first)
    assert back.metadata["source"] == str(first)
    seq = aj.generate(back, n_frames=30, seed=5)
    out = tmp_path / "lbs.walk.usda"
    aj.write(seq, out)
    from pxr import Sdf

    assert list(Sdf.Layer.FindOrOpen(str(out)).subLayerPaths) == ["lbs.jump.usda"]
    played = _played(out, back.parts, seq.n_frames)
    np.testing.assert_allclose(played, _placed(back, aj.reconstruct(back, seq).points),
                               atol=1e-5)
    assert _errors(out) == set()


@pytest.mark.parametrize("suffix", [".usda", ".usdc"])
def test_analysis_of_parts_with_time_sampled_topology_reads_back(tmp_path: Path,
                                                                 suffix: str) -> None:
    # blendshapes.usda's ground-truth mesh authors faceVertexCounts/-Indices as one time
    # sample (no default): read_analysis takes them as the reader does (it failed with
    # "corrupt analysis asset (TypeError ...)")
    need(SHAPES)
    anim = aj.read(SHAPES)
    an = aj.analyze(anim, n_components=1, n_velocity_components=1)
    out = tmp_path / f"an{suffix}"
    aj.write(an, out)
    back = aj.read_analysis(out)
    assert back.parts == an.parts
    np.testing.assert_array_equal(back.topology.face_vertex_counts,
                                  an.topology.face_vertex_counts)
    np.testing.assert_array_equal(back.topology.face_vertex_indices,
                                  an.topology.face_vertex_indices)
    np.testing.assert_array_equal(back.eigenframes, an.eigenframes)

"""USD export: analysis assets, sequences (weights / points bakes), animations, usdz."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from test_usd_support import RIGGED_USDZ, need, random_sequence, svd_analysis

import assetjump as aj
import assetjump.formats.usd
from assetjump.analysis import schema
from assetjump.animation import vertex_normals
from assetjump.errors import ReadError, WriteError
from assetjump.formats.usd import schema as _usd_schema

SUFFIXES = ("usda", "usdc", "usdz")


@pytest.fixture(scope="module")
def rigged() -> aj.Animation:
    a = aj.read(need(RIGGED_USDZ))
    return dataclasses.replace(a, normals=vertex_normals(a.points, a.topology))


@pytest.fixture(scope="module")
def analysis(rigged: aj.Animation) -> aj.Analysis:
    return svd_analysis(rigged, c=4, cv=2)


@pytest.fixture(scope="module")
def wave_analysis() -> aj.Analysis:
    from assetjump.testing.synthetic import multi_clip

    return svd_analysis(multi_clip(n_points=300, frames=(30, 20, 16)), c=6, cv=3)


def _reference(an: aj.Analysis, weights: np.ndarray) -> np.ndarray:
    """Independent reconstruction F0 + W F in float64."""
    c, n = an.n_components, an.n_points
    flat = np.asarray(weights, np.float64) @ an.eigenframes.reshape(c, n * 3).astype(np.float64)
    return (flat + an.mean.reshape(1, -1)).reshape(-1, n, 3)


def _relative(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Per-frame max error relative to the frame's largest coordinate."""
    num = np.abs(a.astype(np.float64) - b).max(axis=(1, 2))
    return num / np.abs(b).max(axis=(1, 2))


# -- analysis assets -----------------------------------------------------------------

@pytest.mark.parametrize("suffix", SUFFIXES)
def test_analysis_round_trip_is_exact(tmp_path: Path, analysis: aj.Analysis,
                                      suffix: str) -> None:
    f = aj.write(analysis, tmp_path / f"rig.jump.{suffix}")
    back = aj.read_analysis(f)
    for name in ("mean", "eigenframes", "weights", "eigenvalues", "explained_variance",
                 "velocity_mean", "velocity_eigenframes", "velocity_weights", "normal_mean",
                 "normal_offsets", "times"):
        np.testing.assert_array_equal(getattr(back, name), getattr(analysis, name), name)
        assert getattr(back, name).dtype == getattr(analysis, name).dtype, name
    assert (back.jump_map != analysis.jump_map).nnz == 0
    np.testing.assert_array_equal(back.jump_map.toarray(), analysis.jump_map.toarray())
    lt, lt2 = analysis.loop_table, back.loop_table
    for name in ("lengths", "costs", "jump_offsets", "jumps"):
        np.testing.assert_array_equal(getattr(lt2, name), getattr(lt, name))
    assert lt2.max_length == lt.max_length
    assert [lp.frames().tolist() for lp in lt2] == [lp.frames().tolist() for lp in lt]
    assert back.clips == analysis.clips and back.options == analysis.options
    assert back.errors == analysis.errors and back.diagnostics == analysis.diagnostics
    assert back.compression_ratio == analysis.compression_ratio
    assert back.frame_rate == analysis.frame_rate and back.name == analysis.name
    np.testing.assert_array_equal(back.topology.face_vertex_indices,
                                  analysis.topology.face_vertex_indices)
    assert back.metadata["up_axis"] == "Y" and back.metadata["source"] == str(f)


def test_analysis_asset_structure(tmp_path: Path, analysis: aj.Analysis) -> None:
    from pxr import Usd, UsdGeom, UsdSkel

    f = aj.write(analysis, tmp_path / "rig.jump.usda")
    stage = Usd.Stage.Open(str(f))
    root = stage.GetDefaultPrim()
    assert root.IsA(UsdSkel.Root) and root.HasAPI("AssetJumpAPI")
    layer = stage.GetRootLayer()
    assert layer.HasTimeCodesPerSecond() and stage.GetTimeCodesPerSecond() == 24
    assert (stage.GetStartTimeCode(), stage.GetEndTimeCode()) == (0, 49)
    assert UsdGeom.GetStageUpAxis(stage) == "Y" and UsdGeom.GetStageMetersPerUnit(stage) == 0.01
    assert layer.pseudoRoot.GetInfo("upAxis") == "Y"
    skel = UsdSkel.Skeleton(root.GetChild("Skeleton"))
    assert list(skel.GetJointsAttr().Get()) == ["root"]
    assert np.allclose(np.array(skel.GetBindTransformsAttr().Get()[0]), np.eye(4))
    mesh = root.GetChild("Mesh")
    binding = UsdSkel.BindingAPI(mesh)
    assert len(binding.GetBlendShapesAttr().Get()) == analysis.n_components
    anim = UsdSkel.Animation(root.GetChild("Animation"))
    attr = anim.GetBlendShapeWeightsAttr()
    assert attr.GetNumTimeSamples() == analysis.n_frames
    w = np.array([np.asarray(attr.Get(t)) for t in attr.GetTimeSamples()])
    assert w.min() >= 0.0 and w.max() <= 1.0 and w.max() > 0.49
    data = layer.customLayerData["assetjump"]
    assert data["kind"] == "analysis" and data["version"] == aj.__version__
    assert json.loads(data["options"]) == analysis.options
    # every assetjump attribute has the schema's type, and only schema attributes exist
    names = [a.GetName() for a in root.GetAttributes() if a.GetName().startswith("assetjump:")]
    for name in names:
        assert str(root.GetAttribute(name).GetTypeName()) == _usd_schema.TYPES[name], name
    assert set(names) <= set(_usd_schema.TYPES)


def test_usdskel_evaluation_reproduces_the_reconstruction(tmp_path: Path,
                                                           analysis: aj.Analysis) -> None:
    """UsdSkel BakeSkinning (inside aj.read) of the asset vs numpy F0 + W F, every frame."""
    f = aj.write(analysis, tmp_path / "rig.jump.usdc")
    played = aj.read(f)
    assert played.metadata["skinned"] is True and played.n_frames == analysis.n_frames
    assert _relative(played.points, _reference(analysis, analysis.weights)).max() < 1e-5
    if hasattr(aj, "reconstruct"):
        try:
            from assetjump.synthesis import reconstruct  # noqa: F401
        except ImportError:
            return


def test_blend_shape_query_agrees(tmp_path: Path, wave_analysis: aj.Analysis) -> None:
    """UsdSkel.BlendShapeQuery's subshape weights applied to offsets, per frame."""
    from pxr import Usd, UsdSkel

    an = wave_analysis
    f = aj.write(an, tmp_path / "wave.jump.usdc")
    stage = Usd.Stage.Open(str(f))
    root = stage.GetDefaultPrim()
    mesh = root.GetChild("Mesh")
    query = UsdSkel.BlendShapeQuery(UsdSkel.BindingAPI(mesh))
    offsets = np.stack([np.asarray(UsdSkel.BlendShape(query.GetBlendShape(k))
                                   .GetOffsetsAttr().Get()) for k in
                        range(query.GetNumBlendShapes())])
    rest = np.asarray(mesh.GetAttribute("points").Get(), np.float64)
    anim = UsdSkel.Animation(root.GetChild("Animation"))
    times = anim.GetBlendShapeWeightsAttr().GetTimeSamples()
    ref = _reference(an, an.weights)
    for i, t in enumerate(times):
        sub, _, _ = query.ComputeSubShapeWeights(anim.GetBlendShapeWeightsAttr().Get(t))
        pts = rest + np.tensordot(np.asarray(sub, np.float64), offsets, axes=1)
        assert _relative(pts[None], ref[i:i + 1])[0] < 1e-5


def test_files_are_deterministic(tmp_path: Path, analysis: aj.Analysis) -> None:
    seq = random_sequence(analysis)
    for suffix in SUFFIXES:
        digests = set()
        for _ in range(2):
            f = aj.write(analysis, tmp_path / f"a.{suffix}")
            g = aj.write(seq, tmp_path / f"s.{suffix}", bake="points")
            digests.add(hashlib.sha256(f.read_bytes() + g.read_bytes()).hexdigest())
        assert len(digests) == 1, suffix


def test_usdz_is_one_self_contained_package(tmp_path: Path, analysis: aj.Analysis) -> None:
    f = aj.write(analysis, tmp_path / "walk.jump.usdz")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["walk.jump.usdz"]
    with zipfile.ZipFile(f) as z:
        names = z.namelist()
        # no clock in the package: the entry date is pinned (runs seconds apart match)
        assert [i.date_time for i in z.infolist()] == [(1980, 1, 1, 12, 0, 0)]
    assert names == ["walk_jump.usdc"]
    assert aj.read_analysis(f).n_components == analysis.n_components


def test_usdz_bytes_do_not_depend_on_the_time_zone(tmp_path: Path) -> None:
    # the zip date is local time: west of UTC a fixed epoch second wrapped to 2107
    code = ("import sys, assetjump as aj\n"
            "from assetjump.testing import wave\n"
            "aj.write(wave(5, 20), sys.argv[1])\n")
    digests = set()
    for tz in ("UTC", "America/New_York", "Asia/Tokyo"):
        folder = tmp_path / tz.replace("/", "_")  # the same name: it is in the package
        folder.mkdir()
        out = folder / "seq.usdz"
        env = {**os.environ, "TZ": tz}
        subprocess.run([sys.executable, "-c", code, str(out)], check=True, timeout=120,
                       env=env)
        with zipfile.ZipFile(out) as z:
            assert [i.date_time for i in z.infolist()] == [(1980, 1, 1, 12, 0, 0)], tz
        digests.add(hashlib.sha256(out.read_bytes()).hexdigest())
    assert len(digests) == 1


def test_readable_without_the_plugin(tmp_path: Path, analysis: aj.Analysis) -> None:
    """A fresh interpreter that never registers AssetJumpAPI reads everything, silently."""
    f = aj.write(analysis, tmp_path / "rig.jump.usdc")
    code = (
        "import sys\n"
        "from pxr import Usd, UsdSkel\n"
        "s = Usd.Stage.Open(sys.argv[1])\n"
        "r = s.GetDefaultPrim()\n"
        "assert not r.HasAPI('AssetJumpAPI')\n"
        "assert 'AssetJumpAPI' in r.GetPrimTypeInfo().GetAppliedAPISchemas()\n"
        "print(len(r.GetAttribute('assetjump:weights').Get()),"
        " len(r.GetAttribute('assetjump:jumpMap:probabilities').Get()),"
        " UsdSkel.Root(r).GetPrim().GetTypeName())\n"
    )
    out = subprocess.run([sys.executable, "-c", code, str(f)], capture_output=True, text=True,
                         check=True, timeout=60)
    assert out.stdout.split() == [str(analysis.weights.size), str(analysis.jump_map.nnz),
                                  "SkelRoot"]
    assert out.stderr == ""


def test_schema_is_registered_in_process(tmp_path: Path, analysis: aj.Analysis) -> None:
    from pxr import Usd

    assert _usd_schema.register()
    definition = Usd.SchemaRegistry().FindAppliedAPIPrimDefinition("AssetJumpAPI")
    assert set(definition.GetPropertyNames()) == set(_usd_schema.TYPES)
    for name, type_name in _usd_schema.TYPES.items():
        assert str(definition.GetSchemaAttributeSpec(name).typeName) == type_name


def test_shipped_schema_files_are_current() -> None:
    src = (_usd_schema.SCHEMA_DIR / "schema.usda").read_text(encoding="utf-8")
    assert src == _usd_schema.render_source()
    gen = (_usd_schema.SCHEMA_DIR / "generatedSchema.usda").read_text(encoding="utf-8")
    assert gen == _usd_schema.generate()
    info = (_usd_schema.SCHEMA_DIR / "plugInfo.json").read_text(encoding="utf-8")
    body = json.loads("\n".join(ln for ln in info.splitlines() if not ln.startswith("#")))
    types = body["Plugins"][0]["Info"]["Types"]
    assert [t["alias"]["UsdSchemaBase"] for t in types.values()] == ["AssetJumpAPI"]
    assert (Path(__file__).parents[1] / "schemas" / "usd" / "plugInfo.json").exists()


def test_refuses_unknown_objects_and_options(tmp_path: Path, analysis: aj.Analysis) -> None:
    from assetjump.formats import usd

    with pytest.raises(WriteError, match="cannot store"):
        usd.write(object(), tmp_path / "x.usda")
    with pytest.raises(WriteError, match="bake= applies to sequences"):
        usd.write(analysis, tmp_path / "x.usda", bake="points")
    # every option is a keyword of the signature (the facade refuses others by name)
    with pytest.raises(TypeError, match="compress"):
        usd.write(analysis, tmp_path / "x.usda", compress=True)  # type: ignore[call-arg]
    with pytest.raises(ReadError, match="no assetjump analysis"):
        aj.read_analysis(need(RIGGED_USDZ))


# -- weight remapping ----------------------------------------------------------------

@settings(max_examples=60, deadline=None)
@given(arrays(np.float32, st.tuples(st.integers(1, 30), st.integers(1, 5)),
              elements=st.floats(-1e4, 1e4, width=32)))
def test_remap_to_unit_range(w: np.ndarray) -> None:
    lo, scale = schema.power_of_two_scales(w)
    u = schema.unit_weights(w, lo, scale)
    assert u.min() >= 0.0 and u.max() <= 1.0
    mant, _ = np.frexp(scale)
    assert np.all(mant == 0.5)  # powers of two: eigenframe * scale is exact
    assert np.all(scale >= w.max(axis=0).astype(np.float64) - lo)
    back = lo.astype(np.float64) + u.astype(np.float64) * scale
    span = np.maximum(np.abs(w).max(axis=0), 1e-30)
    assert np.all(np.abs(back - w).max(axis=0) <= 4e-7 * span + 1e-37)


# -- sequences ------------------------------------------------------------------------

def _generate(an: aj.Analysis, n: int) -> aj.Sequence:
    """The synthesis engine's random play when it exists, else a hand-made sequence."""
    try:
        from assetjump.synthesis import generate

        return generate(an, n_frames=n, seed=5)
    except (ImportError, AttributeError, NotImplementedError):
        return random_sequence(an, n_frames=n, seed=5)


@pytest.mark.parametrize("suffix", SUFFIXES)
def test_sequence_weights_bake_plays_the_sequence(tmp_path: Path, wave_analysis: aj.Analysis,
                                                  suffix: str) -> None:
    from pxr import Usd

    seq = _generate(wave_analysis, 90)
    f = aj.write(seq, tmp_path / f"long.{suffix}", bake="weights")
    played = aj.read(f)
    assert played.n_frames == seq.n_frames
    assert _relative(played.points, _reference(wave_analysis, seq.weights)).max() < 1e-5
    stage = Usd.Stage.Open(str(f))
    data = stage.GetRootLayer().customLayerData["assetjump"]
    assert data["kind"] == "sequence" and data["bake"] == "weights"
    assert data["seed"] == seq.seed and json.loads(data["options"]) == json.loads(
        json.dumps(dict(seq.options), default=str))
    root = stage.GetDefaultPrim()
    np.testing.assert_array_equal(root.GetAttribute("assetjump:sequence:sourceFrames").Get(),
                                  seq.source_frames)
    assert stage.GetEndTimeCode() - stage.GetStartTimeCode() == seq.n_frames - 1


def test_sequence_points_bake(tmp_path: Path, wave_analysis: aj.Analysis) -> None:
    from pxr import Usd, UsdGeom

    seq = random_sequence(wave_analysis, n_frames=50, is_loop=True)
    f = aj.write(seq, tmp_path / "long.usdc", bake="points")
    stage = Usd.Stage.Open(str(f))
    mesh = UsdGeom.Mesh(stage.GetDefaultPrim().GetChild("Mesh"))
    assert not stage.GetDefaultPrim().GetChild("Skeleton")
    pts = np.array([np.asarray(mesh.GetPointsAttr().Get(t)) for t in range(50)])
    ref = _reference(wave_analysis, seq.weights)
    assert _relative(pts, ref).max() < 1e-5
    vel = np.array([np.asarray(mesh.GetVelocitiesAttr().Get(t)) for t in range(50)])
    # velocities in units per second: central differences of the positions (cyclic: a loop)
    fd = (np.roll(ref, -1, axis=0) - np.roll(ref, 1, axis=0)) / 2 * seq.frame_rate
    np.testing.assert_allclose(vel, fd, atol=1e-3 * np.abs(fd).max())
    nrm = np.array([np.asarray(mesh.GetNormalsAttr().Get(t)) for t in range(50)])
    np.testing.assert_allclose(np.linalg.norm(nrm, axis=2), 1.0, atol=1e-5)
    ext = np.asarray(mesh.GetExtentAttr().Get(7))
    np.testing.assert_allclose(ext, [ref[7].min(axis=0), ref[7].max(axis=0)], atol=1e-5)
    assert mesh.GetPrim().GetAttribute("subdivisionScheme").Get() == "none"
    back = aj.read(f)
    assert back.normals is not None and back.n_frames == 50
    data = stage.GetRootLayer().customLayerData["assetjump"]
    assert data["bake"] == "points" and data["seed"] == seq.seed


def test_bad_bake_mode(tmp_path: Path, wave_analysis: aj.Analysis) -> None:
    with pytest.raises(WriteError, match="bake must be"):
        aj.write(random_sequence(wave_analysis), tmp_path / "x.usdc", bake="mesh")


# -- plain animations -------------------------------------------------------------------

@pytest.mark.parametrize("suffix", SUFFIXES)
def test_animation_round_trip(tmp_path: Path, suffix: str) -> None:
    from assetjump.testing.synthetic import multi_clip

    anim = multi_clip(n_points=200, frames=(12, 10, 8))
    f = aj.write(anim, tmp_path / f"anim.{suffix}")
    back = aj.read(f)
    np.testing.assert_array_equal(back.points, anim.points)
    assert back.normals is not None and anim.normals is not None
    np.testing.assert_array_equal(back.normals, anim.normals)
    np.testing.assert_allclose(back.times, anim.times, atol=1e-12)
    assert back.clips == anim.clips and back.frame_rate == anim.frame_rate
    assert back.name == anim.name
    run = aj.read(f, clip="run")
    np.testing.assert_array_equal(run.points, anim.points[12:22])
    with pytest.raises(ReadError, match=r"no clip 'jog' \(clips: walk, run, idle\)"):
        aj.read(f, clip="jog")


# -- with the real engines -------------------------------------------------------------

def test_engines_end_to_end_match_reconstruct(tmp_path: Path) -> None:
    """aj.analyze -> write -> UsdSkel plays it == aj.reconstruct, for every frame."""
    try:
        from assetjump.analysis import analyze  # noqa: F401
        from assetjump.synthesis import generate, reconstruct  # noqa: F401
    except ImportError as exc:  # pragma: no cover - engines are written in parallel
        pytest.skip(f"analysis/synthesis engines not importable yet: {exc}")
    from assetjump.testing.synthetic import wave

    an = aj.analyze(wave(60, 400, seed=2), n_components=6, n_velocity_components=3)
    f = aj.write(an, tmp_path / "w.jump.usdz")
    back = aj.read_analysis(f)
    for name in ("mean", "eigenframes", "weights", "velocity_eigenframes", "velocity_weights"):
        np.testing.assert_array_equal(getattr(back, name), getattr(an, name), name)
    np.testing.assert_array_equal(back.jump_map.toarray(), an.jump_map.toarray())
    np.testing.assert_array_equal(back.loop_table.jumps, an.loop_table.jumps)
    ref = aj.reconstruct(an, an.weights)
    assert _relative(aj.read(f).points, ref.points).max() < 1e-5
    seq = aj.generate(back, n_frames=120, seed=7)
    for bake in ("weights", "points"):
        g = aj.write(seq, tmp_path / f"long.{bake}.usdc", bake=bake)
        played = aj.read(g)
        expect = aj.reconstruct(an, seq)
        assert _relative(played.points, expect.points).max() < 1e-5, bake
        if expect.normals is not None:  # UsdSkel applies the normalOffsets, too
            assert played.normals is not None
            np.testing.assert_allclose(played.normals, expect.normals, atol=1e-5)


def test_output_does_not_depend_on_the_plugin(tmp_path: Path) -> None:
    """A process that opened a stage before assetjump writes the very same bytes."""
    from assetjump.testing.synthetic import wave

    an = svd_analysis(wave(20, 64, seed=3), c=3, cv=2)
    here = aj.write(an, tmp_path / "here.usda")
    code = (
        "import sys\n"
        "from pxr import Usd, Plug\n"
        "Usd.Stage.CreateInMemory()\n"
        "import assetjump as aj\n"
        "from assetjump.testing.synthetic import wave\n"
        "from test_usd_support import svd_analysis\n"
        "aj.write(svd_analysis(wave(20, 64, seed=3), c=3, cv=2), sys.argv[1])\n"
    )
    there = tmp_path / "there.usda"
    env = {**__import__("os").environ, "PYTHONPATH": str(Path(__file__).parent)}
    subprocess.run([sys.executable, "-c", code, str(there)], check=True, timeout=120, env=env,
                   capture_output=True)
    text = there.read_text().replace(str(there), "X")
    assert '"AssetJumpAPI"' in text
    assert text == here.read_text().replace(str(here), "X")


@settings(max_examples=15, deadline=None)
@given(st.integers(3, 6), st.integers(2, 4), st.sampled_from([12.0, 24.0, 29.97, 60.0]),
       st.sampled_from(SUFFIXES), st.data())
def test_animation_storage_is_lossless(tmp_path_factory: pytest.TempPathFactory, n_frames: int,
                                       side: int, fps: float, suffix: str,
                                       data: st.DataObject) -> None:
    from assetjump.testing.synthetic import grid_topology

    _, counts, idx = grid_topology(side * side)
    pts = data.draw(arrays(np.float32, (n_frames, side * side, 3),
                           elements=st.floats(-1e6, 1e6, width=32)))
    anim = aj.Animation(pts, counts, idx, frame_rate=fps, name="prop")
    f = aj.write(anim, tmp_path_factory.mktemp("prop") / f"a.{suffix}")
    back = aj.read(f)
    np.testing.assert_array_equal(back.points, anim.points)
    assert back.frame_rate == pytest.approx(fps, rel=1e-12)
    np.testing.assert_allclose(back.times, anim.times, rtol=0, atol=1e-9)


def test_pxr_pluginpath_loads_the_schema_without_assetjump(tmp_path: Path,
                                                           analysis: aj.Analysis) -> None:
    """What the README tells usdview users: PXR_PLUGINPATH_NAME=<package>/schemas/usd."""
    import os

    f = aj.write(analysis, tmp_path / "rig.jump.usda")
    code = (
        "import sys\n"
        "from pxr import Usd\n"
        "s = Usd.Stage.Open(sys.argv[1])\n"
        "r = s.GetDefaultPrim()\n"
        "d = Usd.SchemaRegistry().FindAppliedAPIPrimDefinition('AssetJumpAPI')\n"
        "print(r.HasAPI('AssetJumpAPI'), len(d.GetPropertyNames()))\n"
    )
    env = {**os.environ, "PXR_PLUGINPATH_NAME": str(_usd_schema.SCHEMA_DIR)}
    out = subprocess.run([sys.executable, "-c", code, str(f)], capture_output=True, text=True,
                         timeout=60, env=env)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["True", str(len(_usd_schema.TYPES))]
    assert out.stderr == ""


def test_local_space_assets_keep_their_placement(tmp_path: Path, analysis: aj.Analysis) -> None:
    """RiggedSimple's Z_UP group: a written asset is placed like its source mesh."""
    src = aj.read(need(RIGGED_USDZ))
    m = src.metadata["local_to_world"]
    assert len(m) == 16 and "local_to_world_varies" not in src.metadata
    for obj, name in ((src, "anim.usdc"), (analysis, "rig.jump.usdc")):
        f = aj.write(obj, tmp_path / name)
        np.testing.assert_allclose(aj.read(f).metadata["local_to_world"], m, atol=1e-15)
    world_src = aj.read(RIGGED_USDZ, space="world")
    world_back = aj.read(tmp_path / "anim.usdc", space="world")
    np.testing.assert_allclose(world_back.points, world_src.points, atol=1e-6)
    assert "local_to_world" not in world_back.metadata

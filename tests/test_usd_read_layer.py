"""USD import straight from the layer (``reading.layer_samples``) versus USD's ``Get``.

Where USD's value resolution is provably trivial, the reader takes the authored time
samples from the one layer holding them; everywhere else it lets USD resolve. These
tests check both sides of that rule: the shortcut is taken where it should be and then
reads the same bits as ``Get`` (the reader's former path), and it is refused where
composition matters (a layer offset, value clips, a stronger opinion, interpolated time
codes, a blocked sample).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
from conftest import data_file
from test_usd_read_composed import _check, _grid, _mesh, _new

import assetjump as aj
import assetjump.formats.usd
from assetjump.errors import ReadError
from assetjump.formats.usd import reading

Taken = Callable[[], dict[str, bool]]


@pytest.fixture
def taken(monkeypatch: pytest.MonkeyPatch) -> Taken:
    """After a read: prim path -> True when that part's points came from the layer."""
    seen: list[tuple[list[Any], list[str]]] = []
    orig = reading._fetchers

    def spy(parts, tc, sizes):  # type: ignore[no-untyped-def]
        out = orig(parts, tc, sizes)
        seen.append((out, [p for _, p in parts]))
        return out

    monkeypatch.setattr(reading, "_fetchers", spy)

    def result() -> dict[str, bool]:
        # read when asked: a part that meets a sample of another type is switched over
        out, names = seen[-1]
        return {n: direct for n, (_, direct) in zip(names, out)}

    return result


def _via_usd(monkeypatch: pytest.MonkeyPatch, path: Path, **kw: Any) -> aj.Animation:
    """The read with USD resolving every value (the path before the shortcut)."""
    with monkeypatch.context() as m:
        m.setattr(reading, "layer_samples", lambda *a, **k: None)
        return aj.read(path, **kw)


def _same(a: aj.Animation, b: aj.Animation) -> None:
    assert a.points.tobytes() == b.points.tobytes()
    assert (a.normals is None) == (b.normals is None)
    if a.normals is not None:
        assert a.normals.tobytes() == b.normals.tobytes()  # type: ignore[union-attr]
    assert a.metadata == b.metadata and a.parts == b.parts


@pytest.mark.parametrize("name, direct", [
    ("openusd/baseline/lbs.baked.usda", [True, True, True]),
    ("openusd/baseline/blendshapesWithNormals.baked.usda", [True]),
    # the ground truth is time-sampled; the skinned mesh is baked into the session
    # layer, a stronger opinion over its rest points: USD resolves it
    ("openusd/blendshapes.usda", [True, False]),
    ("openusd/lbs.usda", [False, False, False]),
    ("RiggedFigure.usdz", [False]),
    ("InterpolationTest.usdz", [False] * 9),  # points are defaults, xforms move
])
def test_real_assets_read_the_same_bits_either_way(name: str, direct: list[bool],
                                                   taken: Taken,
                                                   monkeypatch: pytest.MonkeyPatch) -> None:
    path = data_file("usd", *name.split("/"))
    anim = aj.read(path)
    assert list(taken().values()) == direct
    _same(anim, _via_usd(monkeypatch, path))


def _parts(path: Path, n_parts: int, n_points: int, n_frames: int) -> None:
    """The benchmark's whole-asset fixture, small: time-sampled parts under one Xform."""
    stage = _new(path, 0, n_frames - 1)
    for k in range(n_parts):
        _mesh(stage, f"/Asset/Part{k:02d}", n_points // n_parts, range(n_frames), k)
    stage.GetRootLayer().Save()


@pytest.mark.parametrize("suffix", [".usdc", ".usda"])
@pytest.mark.parametrize("map_bytes", [0, 12 * 40 * 30, 256 << 20])
def test_benchmark_assets_read_the_same_bits_either_way(
        tmp_path: Path, suffix: str, map_bytes: int, taken: Taken,
        monkeypatch: pytest.MonkeyPatch) -> None:
    # map_bytes: no whole map (a query per sample), maps for the first parts only, all
    monkeypatch.setattr(reading, "_MAP_BYTES", map_bytes)
    for n_parts in (1, 10):
        path = tmp_path / f"parts{n_parts}{suffix}"
        _parts(path, n_parts, 400, 30)
        anim = _check(path, n_parts, 30)  # against Get on a fresh stage
        assert all(taken().values()) and len(taken()) == n_parts
        _same(anim, _via_usd(monkeypatch, path))


def test_layer_offset_and_scale_take_usd(tmp_path: Path, taken: Taken) -> None:
    from pxr import Sdf

    inner = _new(tmp_path / "inner.usdc", 0, 9)
    _mesh(inner, "/Asset/A", 40, range(10))
    inner.GetRootLayer().Save()
    for i, offset in enumerate([Sdf.LayerOffset(0.0, 1.0), Sdf.LayerOffset(2.0, 1.0),
                                Sdf.LayerOffset(0.0, 0.5)]):
        outer = _new(tmp_path / f"outer{i}.usda", 0, 9)
        outer.GetRootLayer().subLayerPaths.append("inner.usdc")
        outer.GetRootLayer().subLayerOffsets[0] = offset
        outer.GetRootLayer().Save()
        _check(tmp_path / f"outer{i}.usda", 1, 10)
        # a sublayer without offset holds the only opinion: the layer is read directly
        assert taken() == {"/Asset/A": offset.IsIdentity()}


def test_sublayer_of_another_frame_rate_takes_usd(tmp_path: Path, taken: Taken) -> None:
    inner = _new(tmp_path / "inner.usdc", 0, 9)
    _mesh(inner, "/Asset/A", 40, range(10))
    inner.SetTimeCodesPerSecond(12)  # against 24 in the outer layer: codes scale by 2
    inner.GetRootLayer().Save()
    outer = _new(tmp_path / "outer.usda", 0, 18)
    outer.GetRootLayer().subLayerPaths.append("inner.usdc")
    outer.GetRootLayer().Save()
    _check(tmp_path / "outer.usda", 1, 19)
    assert taken() == {"/Asset/A": False}


def test_value_clips_take_usd(tmp_path: Path, taken: Taken) -> None:
    from pxr import Sdf, Usd

    clip = _new(tmp_path / "clip.usdc", 0, 4)
    _mesh(clip, "/Clip", 30, range(5))
    clip.GetRootLayer().Save()
    stage = _new(tmp_path / "clips.usda", 0, 4)
    # the prim also holds its own samples at every code: the clip is weaker here, but
    # any clip on the prim (or an ancestor) keeps the reader off the shortcut
    mesh = _mesh(stage, "/Asset/A", 30, range(5), 3.0)
    clips = Usd.ClipsAPI(mesh.GetPrim())
    clips.SetClipAssetPaths([Sdf.AssetPath("clip.usdc")])
    clips.SetClipPrimPath("/Clip")
    clips.SetClipActive([(0.0, 0)])
    clips.SetClipTimes([(0.0, 0.0), (4.0, 4.0)])
    clips.GenerateClipManifest()
    stage.GetRootLayer().Save()
    _check(tmp_path / "clips.usda", 1, 5)
    assert taken() == {"/Asset/A": False}


def test_clips_on_an_ancestor_count(tmp_path: Path) -> None:
    from pxr import Sdf, Usd

    stage = _new(tmp_path / "a.usda", 0, 4)
    mesh = _mesh(stage, "/Asset/Group/A", 30, range(5))
    attr = mesh.GetPointsAttr()
    codes = set(float(t) for t in range(5))
    assert reading.layer_samples(attr, codes) is not None
    Usd.ClipsAPI(stage.GetPrimAtPath("/Asset")).SetClipAssetPaths([Sdf.AssetPath("x.usdc")])
    assert reading.layer_samples(attr, codes) is None


def test_stronger_opinion_in_the_session_layer_takes_usd(tmp_path: Path) -> None:
    from pxr import Sdf, Usd, Vt

    stage = _new(tmp_path / "a.usdc", 0, 4)
    _mesh(stage, "/Asset/A", 30, range(5))
    stage.GetRootLayer().Save()
    stage = Usd.Stage.Open(str(tmp_path / "a.usdc"))
    attr = stage.GetPrimAtPath("/Asset/A").GetAttribute("points")
    codes = set(float(t) for t in range(5))
    assert reading.layer_samples(attr, codes) is not None
    stage.SetEditTarget(stage.GetSessionLayer())
    # an opinion without a value in a stronger layer: still two specs, USD decides
    stage.OverridePrim("/Asset/A").CreateAttribute("points", Sdf.ValueTypeNames.Point3fArray)
    assert reading.layer_samples(attr, codes) is None
    attr.Set(Vt.Vec3fArray.FromNumpy(_grid(30)[0]), 2.0)  # a stronger sample
    assert reading.layer_samples(attr, codes) is None


def test_codes_between_samples_take_usd(tmp_path: Path, taken: Taken) -> None:
    stage = _new(tmp_path / "a.usdc", 0, 8)
    _mesh(stage, "/Asset/A", 30, range(9))
    _mesh(stage, "/Asset/B", 30, (0, 1, 2, 3, 5, 6, 7, 8))  # 4 is interpolated
    _mesh(stage, "/Asset/C", 30, [0.5 * t for t in range(17)])  # more samples than codes
    stage.GetRootLayer().Save()
    _check(tmp_path / "a.usdc", 3, 9)
    assert taken() == {"/Asset/A": True, "/Asset/B": False, "/Asset/C": True}


@pytest.mark.parametrize("block_bytes", [64 << 20, 1])
def test_as_many_samples_as_codes_but_one_code_between_takes_usd(
        tmp_path: Path, taken: Taken, block_bytes: int,
        monkeypatch: pytest.MonkeyPatch) -> None:
    # enough samples to pass the count check, but code 7 lies between two of them: the
    # map lookup misses there and the part is handed to USD, which interpolates. With
    # one-frame blocks the miss comes after frames already read from the layer.
    monkeypatch.setattr(reading, "_BLOCK_BYTES", block_bytes)
    stage = _new(tmp_path / "a.usdc", 0, 8)
    _mesh(stage, "/Asset/A", 30, range(9))
    _mesh(stage, "/Asset/B", 30, (0, 1, 2, 3, 4, 5, 6, 7.5, 8))
    stage.GetRootLayer().Save()
    anim = _check(tmp_path / "a.usdc", 2, 9)
    assert taken() == {"/Asset/A": True, "/Asset/B": False}
    _same(anim, _via_usd(monkeypatch, tmp_path / "a.usdc"))


def test_a_blocked_sample_is_reported_as_before(tmp_path: Path, taken: Taken,
                                                monkeypatch: pytest.MonkeyPatch) -> None:
    from pxr import Sdf

    stage = _new(tmp_path / "a.usdc", 0, 5)
    _mesh(stage, "/Asset/A", 20, range(6))
    _mesh(stage, "/Asset/B", 30, range(6)).GetPointsAttr().Set(Sdf.ValueBlock(), 3.0)
    stage.GetRootLayer().Save()
    message = r"/Asset/B.points has no value at time code 3 but 30 at 0"
    with pytest.raises(ReadError, match=message):
        aj.read(tmp_path / "a.usdc")
    # B met a value USD would not return as it is, and was handed back to USD
    assert taken() == {"/Asset/A": True, "/Asset/B": False}
    with pytest.raises(ReadError, match=message):
        _via_usd(monkeypatch, tmp_path / "a.usdc")

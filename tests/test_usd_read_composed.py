"""USD import of composed stages: points equal USD's own ``Get`` at every time code.

The reader samples all parts jointly, frame by frame, in blocks of frames; these stages
put composition between the file and the values (layer offsets, stronger opinions, value
clips, sparse keys, parts of several sizes), so a shortcut around USD's value resolution
or a misplaced block would read different points than USD.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import assetjump as aj
import assetjump.formats.usd
from assetjump.formats.usd import reading


def _grid(n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    from assetjump.testing.synthetic import grid_topology

    rest, counts, idx = grid_topology(n)
    return rest.astype(np.float32), counts, idx


def _mesh(stage, prim: str, n: int, times, phase: float = 0.0):  # type: ignore[no-untyped-def]
    """A time-sampled mesh at ``prim`` with ``n`` points, one distinct frame per time."""
    from pxr import UsdGeom, Vt

    rest, counts, idx = _grid(n)
    mesh = UsdGeom.Mesh.Define(stage, prim)
    mesh.CreateFaceVertexCountsAttr(Vt.IntArray.FromNumpy(counts))
    mesh.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(idx))
    attr = mesh.CreatePointsAttr()
    for t in times:
        p = rest.copy()
        p[:, 2] = np.sin(3.0 * rest[:, 0] + 0.37 * float(t) + phase)
        attr.Set(Vt.Vec3fArray.FromNumpy(p), float(t))
    return mesh


def _new(path: Path, start: float, end: float):  # type: ignore[no-untyped-def]
    from pxr import Usd, UsdGeom

    stage = Usd.Stage.CreateNew(str(path))
    stage.SetStartTimeCode(start)
    stage.SetEndTimeCode(end)
    stage.SetTimeCodesPerSecond(24)
    UsdGeom.SetStageUpAxis(stage, "Y")
    stage.SetDefaultPrim(UsdGeom.Xform.Define(stage, "/Asset").GetPrim())
    return stage


def _usd_points(path: Path, anim: aj.Animation) -> np.ndarray:
    """Every part's points by ``Get`` at every time code of the read, on a fresh stage."""
    from pxr import Usd, UsdGeom

    stage = Usd.Stage.Open(str(path))
    codes = anim.metadata["start_time_code"] + np.arange(anim.n_frames)
    cols = []
    for part in anim.parts:
        attr = UsdGeom.Mesh(stage.GetPrimAtPath(part.source["prim"])).GetPointsAttr()
        cols.append(np.stack([np.asarray(attr.Get(float(t)), np.float32) for t in codes]))
    return np.concatenate(cols, axis=1)


def _check(path: Path, n_parts: int, n_frames: int) -> aj.Animation:
    anim = aj.read(path)
    assert len(anim.parts) == n_parts and anim.n_frames == n_frames
    np.testing.assert_array_equal(anim.points, _usd_points(path, anim))
    return anim


def test_sublayer_with_offset_and_scale(tmp_path: Path) -> None:
    from pxr import Sdf

    inner = _new(tmp_path / "inner.usdc", 0, 9)
    _mesh(inner, "/Asset/A", 40, range(10))
    _mesh(inner, "/Asset/B", 60, range(10), 1.0)
    inner.GetRootLayer().Save()
    outer = _new(tmp_path / "outer.usda", 4, 22)
    # layer time = (stage time - 4) / 2: odd stage codes fall between the authored samples
    outer.GetRootLayer().subLayerPaths.append("inner.usdc")
    outer.GetRootLayer().subLayerOffsets[0] = Sdf.LayerOffset(4.0, 2.0)
    outer.GetRootLayer().Save()
    anim = _check(tmp_path / "outer.usda", 2, 19)
    # sample 3 of the inner layer is stage code 10
    np.testing.assert_array_equal(anim.points[6, :40], np.asarray(
        inner.GetPrimAtPath("/Asset/A").GetAttribute("points").Get(3.0)))


def test_reference_with_offset(tmp_path: Path) -> None:
    from pxr import Sdf

    src = _new(tmp_path / "src.usda", 0, 5)
    _mesh(src, "/Asset/A", 30, range(6))
    src.GetRootLayer().Save()
    top = _new(tmp_path / "top.usda", 10, 15)
    top.GetDefaultPrim().GetReferences().AddReference("src.usda", "/Asset",
                                                      Sdf.LayerOffset(10.0))
    top.GetRootLayer().Save()
    _check(tmp_path / "top.usda", 1, 6)


def test_stronger_sparse_samples_win_over_dense_weaker_ones(tmp_path: Path) -> None:
    base = _new(tmp_path / "base.usdc", 0, 8)
    _mesh(base, "/Asset/A", 30, range(9))
    _mesh(base, "/Asset/B", 30, range(9), 2.0)
    base.GetRootLayer().Save()
    top = _new(tmp_path / "top.usda", 0, 8)
    top.GetRootLayer().subLayerPaths.append("base.usdc")
    # the stronger layer keys A at 0, 4, 8 only: USD interpolates those, the weaker
    # layer's samples at 1..7 must not be read
    _mesh(top, "/Asset/A", 30, (0, 4, 8), 5.0)
    top.GetRootLayer().Save()
    anim = _check(tmp_path / "top.usda", 2, 9)
    a = anim.points[:, :30]
    np.testing.assert_allclose(a[2], 0.5 * (a[0] + a[4]), atol=1e-6)


def test_stronger_default_hides_weaker_samples(tmp_path: Path) -> None:
    from pxr import Gf, Sdf, UsdGeom, Vt

    base = _new(tmp_path / "base.usdc", 0, 5)
    _mesh(base, "/Asset/A", 30, range(6))
    op = UsdGeom.Xform.Define(base, "/Asset/Holder").AddTranslateOp()
    for t in range(6):
        op.Set(Gf.Vec3d(float(t), 0, 0), float(t))
    _mesh(base, "/Asset/Holder/B", 30, range(6), 1.0)
    base.GetRootLayer().Save()
    top = _new(tmp_path / "top.usda", 0, 5)
    top.GetRootLayer().subLayerPaths.append("base.usdc")
    rest = _grid(30)[0]
    top.OverridePrim("/Asset/Holder/B").CreateAttribute(
        "points", Sdf.ValueTypeNames.Point3fArray).Set(Vt.Vec3fArray.FromNumpy(rest))
    top.GetRootLayer().Save()
    # B is still a part (its parent moves) but its points are the stronger default
    anim = aj.read(tmp_path / "top.usda")
    assert [p.source["prim"] for p in anim.parts] == ["/Asset/A", "/Asset/Holder/B"]
    assert anim.metadata["space"] == "world"
    np.testing.assert_array_equal(anim.points[:, :30], _usd_points(tmp_path / "top.usda",
                                                                   anim)[:, :30])
    shift = np.zeros((6, 1, 3), np.float32)
    shift[:, 0, 0] = np.arange(6)
    np.testing.assert_allclose(anim.points[:, 30:], rest[None] + shift, rtol=0, atol=1e-6)


def test_value_clips(tmp_path: Path) -> None:
    from pxr import Sdf, Usd, UsdGeom, Vt

    rest, counts, idx = _grid(30)
    for k in range(2):
        clip = Usd.Stage.CreateNew(str(tmp_path / f"clip{k}.usdc"))
        attr = UsdGeom.Mesh.Define(clip, "/Clip").CreatePointsAttr()
        for t in range(5):
            p = rest.copy()
            p[:, 1] = 0.1 * (t + 10 * k)
            attr.Set(Vt.Vec3fArray.FromNumpy(p), float(t))
        clip.GetRootLayer().Save()
    stage = _new(tmp_path / "clips.usda", 0, 9)
    mesh = UsdGeom.Mesh.Define(stage, "/Asset/A")
    mesh.CreateFaceVertexCountsAttr(Vt.IntArray.FromNumpy(counts))
    mesh.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(idx))
    mesh.CreatePointsAttr()
    clips = Usd.ClipsAPI(mesh.GetPrim())
    clips.SetClipAssetPaths([Sdf.AssetPath("clip0.usdc"), Sdf.AssetPath("clip1.usdc")])
    clips.SetClipPrimPath("/Clip")
    clips.SetClipActive([(0.0, 0), (5.0, 1)])
    clips.SetClipTimes([(0.0, 0.0), (4.0, 4.0), (5.0, 0.0), (9.0, 4.0)])
    clips.GenerateClipManifest()
    stage.GetRootLayer().Save()
    anim = _check(tmp_path / "clips.usda", 1, 10)
    np.testing.assert_allclose(anim.points[7, :, 1], 1.2, rtol=0, atol=1e-6)


@pytest.mark.parametrize("block", [1, 12 * 110 * 5, 64 << 20])
def test_parts_of_different_sizes_mixed_sources_and_blocks(tmp_path: Path, block: int,
                                                           monkeypatch: pytest.MonkeyPatch
                                                           ) -> None:
    # dense samples (the one-call path), sparse keys (Get interpolates) and several
    # blocks of frames (one point of 110 per frame down to all frames in one copy)
    monkeypatch.setattr(reading, "_BLOCK_BYTES", block)
    stage = _new(tmp_path / "mixed.usdc", 0, 11)
    _mesh(stage, "/Asset/A", 20, range(12))
    _mesh(stage, "/Asset/B", 50, (0, 5, 11), 1.0)
    _mesh(stage, "/Asset/C", 40, range(12), 2.0)
    stage.GetRootLayer().Save()
    anim = _check(tmp_path / "mixed.usdc", 3, 12)
    assert [p.point_stop - p.point_start for p in anim.parts] == [20, 50, 40]


def test_a_wrong_point_count_names_the_part_and_time_code(tmp_path: Path) -> None:
    from pxr import Vt

    stage = _new(tmp_path / "bad.usdc", 0, 5)
    _mesh(stage, "/Asset/A", 20, range(6))
    b = _mesh(stage, "/Asset/B", 30, range(6))
    # 29 and 31 points cancel in the total: only a per-part check catches them
    b.GetPointsAttr().Set(Vt.Vec3fArray.FromNumpy(_grid(30)[0][:29]), 3.0)
    stage.GetPrimAtPath("/Asset/A").GetAttribute("points").Set(
        Vt.Vec3fArray.FromNumpy(np.zeros((21, 3), np.float32)), 3.0)
    stage.GetRootLayer().Save()
    with pytest.raises(aj.errors.ReadError, match=r"/Asset/A.points has 21 points at time "
                                                   r"code 3 but 20 at 0"):
        aj.read(tmp_path / "bad.usdc")

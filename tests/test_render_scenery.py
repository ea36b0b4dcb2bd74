"""Contact sheets show the whole asset: still meshes, every blended layer, single sides.

- The still meshes (``Animation.scenery``): the CesiumMilkTruck's body beside its rotating
  wheels, read by the glTF reader, kept by the analysis and sequence GLBs we write and read
  back from them; InterpolationTest.usdz's label plane; a USD ground under a transformed
  scope, in world and in the parts' local space. (The three.js comparison of the truck's
  frame-0 cell, body included, is ``test_render_look.test_cell_matches_three_js``.)
- Alpha BLEND: every layer in front of the opaque surface is composited back to front.
- ``double_sided``: single-sided looks cull back faces, double-sided ones do not; a USD
  gprim's ``doubleSided`` survives a material that fails to read.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from conftest import data_file
from hypothesis import given, settings
from hypothesis import strategies as st

import assetjump as aj
from assetjump.animation import Part
from assetjump.look import PartLook, Scenery, StaticMeshes
from assetjump.render.camera import Camera
from assetjump.render.raster import srgb_to_linear
from assetjump.render.sheet import render_cells

FLAT = {"shading": "lambert", "ambient": 1.0, "specular": 0.0, "supersample": 1,
        "backfaces": "two-sided", "background": (0.0, 0.0, 0.0)}


def truck() -> Path:
    return data_file("gltf", "CesiumMilkTruck", "CesiumMilkTruck.glb")


# -- still meshes from the readers ---------------------------------------------------------

def test_truck_body_is_scenery():
    anim = aj.read(truck())
    assert [p.name for p in anim.parts] == ["Wheels", "Wheels.001"]
    still = anim.scenery.meshes()
    # the body node's mesh: 3 primitives (truck, glass, window trim), each with its look
    assert [p.name for p in still.parts] == ["Cesium_Milk_Truck/0", "Cesium_Milk_Truck/1",
                                             "Cesium_Milk_Truck/2"]
    assert [p.source["node"] for p in still.parts] == [4, 4, 4]
    assert len(still.looks) == 3 and still.looks[0].texture is not None
    assert still.normals is not None and still.normals.shape == still.points.shape
    # world space, as the wheels: the wheels sit at the body's lower corners
    lo, hi = still.points.min(axis=0), still.points.max(axis=0)
    wlo, whi = anim.points.min(axis=(0, 1)), anim.points.max(axis=(0, 1))
    assert (wlo >= lo - 0.5).all() and (whi <= hi + 0.5).all()
    assert whi[1] < lo[1] + 0.5 * (hi[1] - lo[1])  # the wheels are in the lower half


def test_scenery_is_read_on_first_use_only(monkeypatch):
    from assetjump.formats.gltf import reading

    calls = []
    real = reading._evaluate_all
    monkeypatch.setattr(reading, "_evaluate_all", lambda *a, **k: calls.append(1) or real(*a, **k))
    anim = aj.read(truck())
    n = len(calls)
    first = anim.scenery.meshes()
    assert len(calls) == n + 1
    assert anim.scenery.meshes() is first and len(calls) == n + 1


def test_mesh_selection_leaves_out_meshes_the_clips_move():
    anim = aj.read(truck(), mesh="Wheels")
    assert [p.name for p in anim.parts] == ["Wheels"]
    # the body stands still and is drawn; the other wheel turns in these frames but was
    # not read, so it is left out rather than drawn at rest
    assert {p.source["node"] for p in anim.scenery.meshes().parts} == {4}


def test_local_space_reads_no_world_scenery():
    assert aj.read(truck(), space="local").scenery is None


def test_analysis_and_sequence_assets_keep_the_body(tmp_path):
    anim = aj.read(truck())
    still = anim.scenery.meshes()
    an = aj.analyze(anim)
    assert an.scenery is anim.scenery
    aj.write(an, tmp_path / "truck.analysis.glb")
    back = aj.read_analysis(tmp_path / "truck.analysis.glb").scenery.meshes()
    assert [p.name for p in back.parts] == [p.name for p in still.parts]
    np.testing.assert_allclose(back.points, still.points, atol=1e-5)
    seq = aj.generate(an, n_frames=40, seed=3)
    assert seq.scenery is anim.scenery
    aj.write(seq, tmp_path / "truck.seq.glb")
    again = aj.read(tmp_path / "truck.seq.glb").scenery.meshes()
    np.testing.assert_allclose(again.points, still.points, atol=1e-5)
    assert len(again.looks) == 3 and again.looks[0].texture is not None


def test_sheet_of_a_sequence_draws_the_body(tmp_path):
    anim = aj.read(truck())
    seq = aj.generate(aj.analyze(anim), n_frames=20, seed=1)
    with_body, cam = render_cells(seq, frames=[0], size=96, **FLAT)
    bare, _ = render_cells(seq, frames=[0], size=96, camera=cam, scenery=False, **FLAT)
    covered = (with_body[0].max(axis=2) > 0.02).sum()
    assert covered > 2 * (bare[0].max(axis=2) > 0.02).sum()


def test_usdz_label_plane_is_scenery():
    anim = aj.read(data_file("usd", "InterpolationTest.usdz"))
    still = anim.scenery.meshes()
    assert [p.name for p in still.parts] == ["Plane"]
    assert still.looks and still.looks[0].texture is not None
    # the same plane the glTF version reads, in the same world space
    gltf = aj.read(data_file("gltf", "InterpolationTest", "InterpolationTest.glb"))
    g = gltf.scenery.meshes()
    np.testing.assert_allclose(np.sort(still.points, axis=0), np.sort(g.points, axis=0),
                               atol=1e-4)


GROUND_STAGE = """#usda 1.0
(
    defaultPrim = "World"
    startTimeCode = 0
    endTimeCode = 4
    upAxis = "Y"
)
def Xform "World"
{
    double3 xformOp:translate = (10, 0, 0)
    uniform token[] xformOpOrder = ["xformOp:translate"]
    def Mesh "Box"
    {
        int[] faceVertexCounts = [4]
        int[] faceVertexIndices = [0, 1, 2, 3]
        point3f[] points.timeSamples = {
            0: [(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0)],
            4: [(0, 0, 0), (1, 0, 0), (1, 2, 0), (0, 2, 0)],
        }
    }
    def Xform "Stage"
    {
        double3 xformOp:translate = (0, -1, 0)
        uniform token[] xformOpOrder = ["xformOp:translate"]
        def Mesh "Ground"
        {
            int[] faceVertexCounts = [4]
            int[] faceVertexIndices = [0, 1, 2, 3]
            point3f[] points = [(-5, 0, -5), (-5, 0, 5), (5, 0, 5), (5, 0, -5)]
            color3f[] primvars:displayColor = [(0.2, 0.6, 0.1)]
            uniform bool doubleSided = 1
        }
        def Mesh "Hidden" { token visibility = "invisible"
            int[] faceVertexCounts = [3]
            int[] faceVertexIndices = [0, 1, 2]
            point3f[] points = [(0, 0, 0), (1, 0, 0), (0, 1, 0)]
        }
        def Mesh "Guide" { uniform token purpose = "guide"
            int[] faceVertexCounts = [3]
            int[] faceVertexIndices = [0, 1, 2]
            point3f[] points = [(0, 0, 0), (1, 0, 0), (0, 1, 0)]
        }
    }
}
"""


def test_usd_static_ground(tmp_path):
    pytest.importorskip("pxr")
    path = tmp_path / "ground.usda"
    path.write_text(GROUND_STAGE)
    for world in (True, False):
        anim = aj.read(path, space="world" if world else "local")
        still = anim.scenery.meshes()
        assert [p.name for p in still.parts] == ["Ground"]
        look = still.looks[0]
        assert look.double_sided
        np.testing.assert_allclose(look.base_color[:3], (0.2, 0.6, 0.1), atol=1e-6)
        # in the animation's space: world adds both translations, local only the Stage's
        shift = (10, -1, 0) if world else (0, -1, 0)
        assert anim.metadata["space"] == ("world" if world else "local")
        np.testing.assert_allclose(still.points[0], np.add((-5, 0, -5), shift), atol=1e-5)


# -- the sheet draws the scenery -----------------------------------------------------------

def square(z: float, size: float = 1.0) -> np.ndarray:
    s = size
    return np.array([[-s, -s, z], [s, -s, z], [s, s, z], [-s, s, z]], np.float32)


def quads(zs, looks, flip: tuple[bool, ...] = ()) -> aj.Animation:
    """Camera-facing quads (counter-clockwise seen from +z) at depths ``zs``, one part each
    (``flip[i]``: wound clockwise, i.e. its back faces the camera)."""
    pts = np.concatenate([square(z, 1.0 - 0.1 * i) for i, z in enumerate(zs)])
    idx = []
    for i in range(len(zs)):
        q = [4 * i, 4 * i + 1, 4 * i + 2, 4 * i + 3]
        idx += q[::-1] if i < len(flip) and flip[i] else q
    parts = tuple(Part(f"q{i}", {}, 4 * i, 4 * i + 4, i, i + 1) for i in range(len(zs)))
    return aj.Animation(np.stack([pts, pts]), np.full(len(zs), 4, np.int32),
                        np.array(idx, np.int32), parts=parts,
                        looks=tuple(lk(f"q{i}") for i, lk in enumerate(looks)))


CAM = Camera(np.array([0.0, 0.0, 5.0]), np.zeros(3), np.array([0.0, 1.0, 0.0]), 40.0, 0.1)


def centre(anim: aj.Animation, **opts) -> np.ndarray:
    cells, _ = render_cells(anim, frames=[0], size=32, camera=CAM, **{**FLAT, **opts})
    return srgb_to_linear(cells[0][16, 16].astype(np.float32))


def look(rgba, mode="OPAQUE", double=False):
    return lambda name: PartLook(name, np.array(rgba, np.float32), alpha_mode=mode,
                                 double_sided=double)


def test_sheet_draws_scenery_with_its_look_and_framing():
    anim = quads([0.0], [look((1, 0, 0, 1))])
    ground = StaticMeshes(square(-1.0, 3.0), np.array([4], np.int32),
                          np.arange(4, dtype=np.int32), None,
                          (Part("ground", {}, 0, 4, 0, 1),),
                          (PartLook("ground", np.array([0, 0, 1, 1], np.float32)),))
    with_ground = aj.Animation(anim.points, anim.face_vertex_counts, anim.face_vertex_indices,
                               parts=anim.parts, looks=anim.looks,
                               scenery=Scenery("test", lambda: ground))
    cells, cam = render_cells(with_ground, frames=[0], size=32, **FLAT)
    _, bare_cam = render_cells(anim, frames=[0], size=32, **FLAT)
    # the framing includes the (larger) ground: the camera stands farther back
    assert np.linalg.norm(cam.eye - cam.target) > 1.5 * np.linalg.norm(
        bare_cam.eye - bare_cam.target)
    img = srgb_to_linear(cells[0].astype(np.float32))
    blue = (img[..., 2] > 0.5) & (img[..., 0] < 0.1)
    red = (img[..., 0] > 0.5) & (img[..., 2] < 0.1)
    assert blue.sum() > 20 and red.sum() > 4
    # looks=(): everything plain, scenery=False: the ground is gone
    plain, _ = render_cells(with_ground, frames=[0], size=32, camera=cam, looks=(), **FLAT)
    assert np.ptp(plain[0][plain[0].max(axis=2) > 0.05], axis=1).max() < 0.1
    none, _ = render_cells(with_ground, frames=[0], size=32, camera=cam, scenery=False, **FLAT)
    assert (srgb_to_linear(none[0].astype(np.float32))[..., 2] > 0.5).sum() == 0


def test_scenery_error_names_the_file():
    def broken():
        raise aj.ReadError("images[0]: cannot decode", Path("x.glb"))

    anim = quads([0.0], [look((1, 0, 0, 1))])
    bad = aj.Animation(anim.points, anim.face_vertex_counts, anim.face_vertex_indices,
                       scenery=Scenery("x.glb", broken))
    with pytest.raises(aj.RenderError, match=r"scenery of x\.glb"):
        render_cells(bad, frames=[0], size=16)


# -- double_sided ----------------------------------------------------------------------------

def test_single_sided_back_faces_are_culled():
    # a red quad facing away from the camera in front of a green one facing it
    single = quads([1.0, 0.0], [look((1, 0, 0, 1)), look((0, 1, 0, 1))], flip=(True,))
    np.testing.assert_allclose(centre(single), (0, 1, 0), atol=0.02)
    double = quads([1.0, 0.0], [look((1, 0, 0, 1), double=True), look((0, 1, 0, 1))],
                   flip=(True,))
    np.testing.assert_allclose(centre(double), (1, 0, 0), atol=0.02)
    # facing the camera, a single-sided quad is drawn
    front = quads([1.0, 0.0], [look((1, 0, 0, 1)), look((0, 1, 0, 1))])
    np.testing.assert_allclose(centre(front), (1, 0, 0), atol=0.02)


def test_double_sided_back_is_lit_from_its_side():
    lit = {"shading": "lambert", "ambient": 0.3, "specular": 0.0}
    a = centre(quads([0.0], [look((1, 1, 1, 1), double=True)]), **lit)
    b = centre(quads([0.0], [look((1, 1, 1, 1), double=True)], flip=(True,)), **lit)
    # the back face seen head-on is shaded with the flipped normal: as bright as the front
    np.testing.assert_allclose(a, b, atol=0.02)
    assert a.max() > 0.35  # lit, not left at the ambient term


# -- alpha BLEND -----------------------------------------------------------------------------

@settings(max_examples=12, deadline=None)
@given(st.lists(st.floats(0.05, 0.95), min_size=1, max_size=3), st.randoms(use_true_random=False))
def test_blend_layers_composite_back_to_front(alphas, rnd):
    colours = [(1, 0, 0), (0, 1, 0), (0, 0, 1)]
    zs = [1.0 + i for i in range(len(alphas))]  # layer 0 farthest, the last nearest
    layers = [look((*colours[i], a), "BLEND", double=True) for i, a in enumerate(alphas)]
    # an opaque white quad behind them all; the parts listed in a random order
    order = list(range(len(alphas)))
    rnd.shuffle(order)
    anim = quads([0.0] + [zs[i] for i in order],
                 [look((1, 1, 1, 1))] + [layers[i] for i in order])
    want = np.ones(3)
    for i, a in enumerate(alphas):  # over, farthest first
        want = np.array(colours[i]) * a + want * (1 - a)
    np.testing.assert_allclose(centre(anim), want, atol=0.02)


def test_blend_over_blend_shows_both():
    anim = quads([0.0, 1.0, 2.0], [look((0, 0, 0, 1)), look((1, 0, 0, 0.5), "BLEND"),
                                   look((0, 1, 0, 0.5), "BLEND")])
    got = centre(anim)
    assert got[0] > 0.2 and got[1] > 0.4  # the far red layer shows through the green


@pytest.mark.parametrize("suffix", ["usda", "usdz"])
def test_usd_analysis_and_sequence_assets_keep_the_ground(tmp_path, suffix):
    pytest.importorskip("pxr")
    path = tmp_path / "ground.usda"
    path.write_text(GROUND_STAGE)
    an = aj.analyze(aj.read(path))
    aj.write(an, tmp_path / f"an.{suffix}")
    aj.write(aj.generate(an, n_frames=10, seed=1), tmp_path / f"seq.{suffix}")
    for back in (aj.read_analysis(tmp_path / f"an.{suffix}"),
                 aj.read(tmp_path / f"seq.{suffix}")):
        still = back.scenery.meshes()
        assert [p.name for p in still.parts] == ["Ground"]
        # the parts' local space (under World's translation), as the parts' points
        np.testing.assert_allclose(still.points[0], (-5, -1, -5), atol=1e-5)


BROKEN_MATERIAL_STAGE = """#usda 1.0
(
    defaultPrim = "World"
    startTimeCode = 0
    endTimeCode = 2
    upAxis = "Y"
)
def Xform "World"
{
    def Mesh "Good"
    {
        int[] faceVertexCounts = [4]
        int[] faceVertexIndices = [0, 1, 2, 3]
        point3f[] points.timeSamples = {
            0: [(10, 0, 0), (11, 0, 0), (11, 1, 0), (10, 1, 0)],
            2: [(10, 0, 0), (11, 0, 0), (11, 2, 0), (10, 2, 0)],
        }
        color3f[] primvars:displayColor = [(0.2, 0.6, 0.1)]
    }
    def Mesh "Back" (prepend apiSchemas = ["MaterialBindingAPI"])
    {
        int[] faceVertexCounts = [4]
        int[] faceVertexIndices = [0, 3, 2, 1]
        point3f[] points.timeSamples = {
            0: [(-1, -1, 0), (1, -1, 0), (1, 1, 0), (-1, 1, 0)],
            2: [(-1, -1, 0), (1, -1, 0), (1, 1, 0), (-1, 1, 0)],
        }
        texCoord2f[] primvars:st = [(0, 0), (1, 0)] (interpolation = "vertex")
        uniform bool doubleSided = 1
        rel material:binding = </World/Mat>
    }
    def Material "Mat"
    {
        token outputs:surface.connect = </World/Mat/Surface.outputs:surface>
        def Shader "Surface"
        {
            uniform token info:id = "UsdPreviewSurface"
            color3f inputs:diffuseColor.connect = </World/Mat/Tex.outputs:rgb>
            token outputs:surface
        }
        def Shader "Tex"
        {
            uniform token info:id = "UsdUVTexture"
            asset inputs:file = @missing.png@
            float3 outputs:rgb
        }
    }
}
"""


def test_usd_double_sided_survives_a_broken_material(tmp_path, monkeypatch):
    # the Back quad's UV primvar fits neither its points, faces nor corners: its material
    # is dropped (a warning), its doubleSided = 1 is not
    pytest.importorskip("pxr")
    from assetjump.formats.usd import look as usd_look

    warnings: list[str] = []
    # the CLI tests reconfigure the assetjump loggers: record the warning at its source
    monkeypatch.setattr(usd_look.log, "warning", lambda msg, *a: warnings.append(msg % a))
    path = tmp_path / "broken.usda"
    path.write_text(BROKEN_MATERIAL_STAGE)
    anim = aj.read(path)
    assert [p.name for p in anim.parts] == ["Good", "Back"]
    assert any("/World/Back" in w and "drawn without its material" in w for w in warnings)
    back = anim.looks[1]
    assert back.texture is None and back.double_sided
    assert not anim.looks[0].double_sided  # USD's default: single-sided
    # its front faces -z: the camera on +z sees its back, drawn in the default white
    assert centre(anim).min() > 0.5


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(st.integers(0, 5), st.floats(0.0, 1.0), st.floats(0.0, 1.0)),
                max_size=40))
def test_over_back_to_front_matches_a_per_pixel_loop(frags):
    # fragments (pixel, grey, alpha) of up to 6 pixels, any number per pixel, listed nearest
    # first per pixel as the compositor sorts them
    from assetjump.render.raster import _over_back_to_front

    frags = sorted(enumerate(frags), key=lambda f: (f[1][0], f[0]))
    pix = np.array([f[1][0] for f in frags], np.int64)
    shade = np.repeat(np.array([[f[1][1]] for f in frags], np.float32).reshape(-1, 1), 3, 1)
    alpha = np.array([f[1][2] for f in frags], np.float32)
    rng = np.random.default_rng(len(frags))
    linear0 = rng.random((6, 3)).astype(np.float32)
    cover0 = rng.random(6).astype(np.float32)
    linear, cover = linear0.copy(), cover0.copy()
    _over_back_to_front(pix, shade, alpha, linear, cover)
    want_l, want_c = linear0.astype(np.float64), cover0.astype(np.float64)
    for i in reversed(range(pix.size)):  # farthest first per pixel
        p, a = pix[i], float(alpha[i])
        want_l[p] = shade[i] * a + want_l[p] * (1 - a)
        want_c[p] = 1 - (1 - want_c[p]) * (1 - a)
    np.testing.assert_allclose(linear, want_l, atol=1e-5)
    np.testing.assert_allclose(cover, want_c, atol=1e-5)


def test_once_keeps_none_and_retries_a_failure():
    from assetjump.look import Once

    calls = []

    def load():
        calls.append(1)
        if len(calls) == 1:
            raise aj.ReadError("first read fails", Path("x.glb"))
        return None

    once = Once(load)
    with pytest.raises(aj.ReadError):
        once()
    assert once() is None and once() is None  # None is a result: loaded once more only
    assert len(calls) == 2


def test_usd_still_meshes_sharing_a_name_are_named_by_path(tmp_path):
    # as the reader names parts: a name two still meshes share becomes their prim paths
    pytest.importorskip("pxr")
    rock = """def Mesh "Rock"
        {
            int[] faceVertexCounts = [3]
            int[] faceVertexIndices = [0, 1, 2]
            point3f[] points = [(0, 0, 0), (1, 0, 0), (0, 1, 0)]
        }"""
    text = GROUND_STAGE.replace('def Mesh "Hidden"', f'def Xform "A"\n{{\n{rock}\n}}\n'
                                f'def Xform "B"\n{{\n{rock}\n}}\ndef Mesh "Hidden"')
    path = tmp_path / "rocks.usda"
    path.write_text(text)
    still = aj.read(path).scenery.meshes()
    assert [p.name for p in still.parts] == ["Ground", "/World/Stage/A/Rock",
                                             "/World/Stage/B/Rock"]
    assert [p.source["prim"] for p in still.parts][1:] == [p.name for p in still.parts][1:]

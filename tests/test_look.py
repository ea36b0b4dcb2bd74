"""Part looks: the glTF and USD readers' material records and how the rasterizer shades them.

Small hand-made assets with known answers: a quad whose texture is red on top and blue
below (orientation of glTF uv and USD st), a tilted plane whose texture encodes u
(perspective-correct interpolation, against a ray-plane intersection), alpha masks and
blends, wrap modes, texture transforms, unsafe and unreadable images.
"""

from __future__ import annotations

import base64
import dataclasses
import json
import struct
from pathlib import Path

import numpy as np
import OpenImageIO as oiio
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import assetjump as aj
from assetjump.animation import Animation, Part
from assetjump.errors import AnimationError, ReadError, RenderError
from assetjump.look import PartLook, Texture
from assetjump.render.camera import Camera
from assetjump.render.raster import Style, render, srgb_to_linear
from assetjump.render.surface import build_surface, sample_texture

UNLIT = Style(shading="lambert", ambient=1.0, specular=0.0, supersample=1,
              backfaces="two-sided", background=(0.0, 0.0, 0.0))


def red_over_blue(h: int = 8, w: int = 8) -> np.ndarray:
    px = np.zeros((h, w, 4), np.float32)
    px[: h // 2, :, 0] = 1.0  # top rows red
    px[h // 2:, :, 2] = 1.0  # bottom rows blue
    px[..., 3] = 1.0
    return px


def png_bytes(px: np.ndarray, tmp_path: Path, name: str = "t.png") -> bytes:
    path = tmp_path / name
    buf = oiio.ImageBuf(oiio.ImageSpec(px.shape[1], px.shape[0], px.shape[2], oiio.UINT8))
    buf.set_pixels(oiio.ROI(), np.ascontiguousarray(px, np.float32))
    assert buf.write(str(path))
    return path.read_bytes()


# -- a quad facing +z, top edge at y = 1 ---------------------------------------------------
QUAD = np.array([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]], np.float32)
QUAD_CAM = Camera(np.array([0.0, 0.0, 4.0]), np.zeros(3), np.array([0.0, 1.0, 0.0]), 40.0, 0.1)


def quad_animation(looks=()) -> Animation:
    return Animation(np.stack([QUAD, QUAD]), [4], [0, 1, 2, 3],
                     parts=(Part("quad", {}, 0, 4, 0, 1),), looks=looks)


def top_bottom(img: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    h, w = img.shape[:2]
    return img[h // 2 - 6, w // 2], img[h // 2 + 6, w // 2]


def shade(anim: Animation, camera: Camera = QUAD_CAM, size: int = 64) -> np.ndarray:
    tris = anim.topology.triangles()
    surface = build_surface(anim.topology, anim.part_ranges(), anim.looks)
    rgb, _ = render(anim.points[0], tris, camera, size, size, None, UNLIT, surface=surface)
    return rgb


def test_gltf_uv_origin_is_the_top_left(tmp_path):
    # glTF uv (0, 0) is the image's first (top) row: v = 0 at the quad's top edge
    uv = np.array([[0, 1], [1, 1], [1, 0], [0, 0]], np.float32)
    look = PartLook("quad", uv=uv, texture=Texture("t", red_over_blue))
    top, bottom = top_bottom(shade(quad_animation((look,))))
    assert top[0] > 0.9 and top[2] < 0.1, top
    assert bottom[2] > 0.9 and bottom[0] < 0.1, bottom


def test_factor_and_vertex_colours_multiply():
    colors = np.array([[1, 0, 0, 1]] * 4, np.float32)
    look = PartLook("quad", np.array([0.5, 1, 1, 1]), colors=colors)
    rgb = shade(quad_animation((look,)))
    centre = rgb[32, 32]
    assert np.allclose(srgb_to_linear(centre), [0.5, 0, 0], atol=0.01)


@settings(max_examples=15, deadline=None)
@given(tilt=st.floats(50.0, 75.0), turn=st.floats(-30.0, 30.0))
def test_uvs_are_perspective_correct(tilt, turn):
    # a plane receding from the camera; its texture stores u itself, so each pixel's
    # colour must equal u at the point its ray hits (affine interpolation errs by ~10%)
    a, b = np.radians(tilt), np.radians(turn)
    u_dir = np.array([np.cos(b), 0.0, np.sin(b)])
    v_dir = np.array([0.0, np.cos(a), -np.sin(a)])
    corners = np.array([-u_dir - v_dir, u_dir - v_dir, u_dir + v_dir, -u_dir + v_dir]) * 2
    uv = np.array([[0, 1], [1, 1], [1, 0], [0, 0]], np.float32)
    w = 256
    ramp = np.ones((1, w, 4), np.float32)
    ramp[0, :, 0] = (np.arange(w) + 0.5) / w
    look = PartLook("quad", uv=uv, texture=Texture("ramp", lambda: ramp, "clamp", "clamp",
                                                   srgb=False))
    anim = Animation(np.stack([corners, corners]).astype(np.float32), [4], [0, 1, 2, 3],
                     parts=(Part("quad", {}, 0, 4, 0, 1),), looks=(look,))
    cam = Camera(np.array([0.0, 0.0, 3.0]), np.zeros(3), np.array([0.0, 1.0, 0.0]), 60.0, 0.01)
    size = 96
    got = srgb_to_linear(shade(anim, cam, size)[..., 0])
    # the reference: intersect each pixel's ray with the plane, project onto u_dir
    rot = cam.rotation()
    f = cam.focal()
    ys, xs = np.mgrid[0:size, 0:size] + 0.5
    ray_v = np.stack([(xs / size * 2 - 1) / f, (1 - ys / size * 2) / f, -np.ones_like(xs)], -1)
    ray = ray_v @ rot  # view -> world
    normal = np.cross(u_dir, v_dir)
    t = -(cam.eye @ normal) / (ray @ normal)
    hit = cam.eye + ray * t[..., None]
    # plane coordinates of the hit: hit = 2 (s u_dir + r v_dir), the axes need not be
    # orthogonal
    coords = hit.reshape(-1, 3) @ np.linalg.pinv(np.stack([u_dir, v_dir]) * 2)
    u = ((coords[:, 0] + 1) / 2).reshape(size, size)
    vv = ((coords[:, 1] + 1) / 2).reshape(size, size)
    inside = (u > 0.08) & (u < 0.92) & (vv > 0.08) & (vv < 0.92) & (t > 0)
    assert inside.sum() > 200
    err = np.abs(got[inside] - u[inside])
    assert err.max() < 0.02, err.max()


def test_alpha_mask_drops_fragments():
    # a masked quad (left half alpha 0) in front of a green quad: green shows on the left
    alpha = np.ones((4, 4, 4), np.float32)
    alpha[..., :3] = [1, 0, 0]
    alpha[:, :2, 3] = 0.0
    uv = np.array([[0, 1], [1, 1], [1, 0], [0, 0]], np.float32)
    back = QUAD * [1.5, 1.5, 1] - [0, 0, 0.5]
    pts = np.concatenate([QUAD, back]).astype(np.float32)
    parts = (Part("front", {}, 0, 4, 0, 1), Part("back", {}, 4, 8, 1, 2))
    for mode, left in (("MASK", [0, 1, 0]), ("OPAQUE", [1, 0, 0])):
        front = PartLook("front", uv=uv, texture=Texture("a", lambda: alpha, "clamp",
                                                         "clamp"), alpha_mode=mode)
        green = PartLook("back", np.array([0, 1, 0, 1]))
        anim = Animation(np.stack([pts, pts]), [4, 4], [0, 1, 2, 3, 4, 5, 6, 7],
                         parts=parts, looks=(front, green))
        img = shade(anim)
        assert np.allclose(img[32, 20], left, atol=0.05), (mode, img[32, 20])
        assert np.allclose(img[32, 44], [1, 0, 0], atol=0.05), (mode, img[32, 44])


def test_blend_composites_over_what_is_behind():
    back = QUAD * [1.5, 1.5, 1] - [0, 0, 0.5]
    pts = np.concatenate([QUAD, back]).astype(np.float32)
    parts = (Part("front", {}, 0, 4, 0, 1), Part("back", {}, 4, 8, 1, 2))
    glass = PartLook("front", np.array([1, 0, 0, 0.25]), alpha_mode="BLEND")
    green = PartLook("back", np.array([0, 1, 0, 1]))
    anim = Animation(np.stack([pts, pts]), [4, 4], [0, 1, 2, 3, 4, 5, 6, 7], parts=parts,
                     looks=(glass, green))
    lin = srgb_to_linear(shade(anim)[32, 32])
    assert np.allclose(lin, [0.25, 0.75, 0], atol=0.01), lin
    # the blended layer over the background where nothing is behind it (the green quad
    # moved out of view to the side)
    aside = np.concatenate([QUAD, back + [10, 0, 0]]).astype(np.float32)
    img = shade(dataclasses.replace(anim, points=np.stack([aside, aside])))
    bg = srgb_to_linear(img[0, 0])
    assert not np.allclose(bg, [0, 0.75, 0], atol=0.05)
    assert np.allclose(srgb_to_linear(img[32, 32]), 0.25 * np.array([1, 0, 0]) + 0.75 * bg,
                       atol=0.01)


@pytest.mark.parametrize("wrap,expected", [("repeat", 1), ("mirror", 2), ("clamp", 3)])
def test_wrap_modes(wrap, expected):
    tex = np.arange(4, dtype=np.float32).reshape(1, 4, 1)  # texel centres at u = 1/8, 3/8...
    got = sample_texture(tex, np.array([[1.375, 0.5]], np.float32), (wrap, "clamp"))
    assert got[0, 0] == pytest.approx(expected), got


def test_texture_transform_is_applied():
    tex = np.arange(4, dtype=np.float32).reshape(1, 4, 1)
    m = np.array([[1, 0, 0.5], [0, 1, 0], [0, 0, 1]], np.float32)  # offset u by one half
    got = sample_texture(tex, np.array([[0.125, 0.5]], np.float32), ("repeat", "repeat"), m)
    assert got[0, 0] == pytest.approx(2.0)


def test_look_sizes_are_checked():
    with pytest.raises(AnimationError, match="uv has 3 rows for 4 points"):
        quad_animation((PartLook("quad", uv=np.zeros((3, 2))),))
    with pytest.raises(AnimationError, match="2 looks for 1 parts"):
        quad_animation((PartLook("a"), PartLook("b")))
    with pytest.raises(AnimationError, match="alpha_mode"):
        PartLook("a", alpha_mode="CUTOUT")


# -- glTF files -----------------------------------------------------------------------------
def gltf_quad(tmp_path: Path, image: dict, *, sampler: dict | None = None,
              tex_info: dict | None = None, attrs_extra: bool = False,
              name: str = "quad.gltf") -> Path:
    """A one-quad glTF (positions, two UV sets, indices) with a textured material."""
    pos = QUAD.astype(np.float32)
    uv0 = np.array([[0, 1], [1, 1], [1, 0], [0, 0]], np.float32)
    uv1 = np.array([[0, 0], [0, 1], [1, 1], [1, 0]], np.float32)  # another set: (1 - v, u)
    idx = np.array([0, 1, 2, 0, 2, 3], np.uint16)
    blob = pos.tobytes() + uv0.tobytes() + uv1.tobytes() + idx.tobytes()
    views = [{"buffer": 0, "byteOffset": 0, "byteLength": 48},
             {"buffer": 0, "byteOffset": 48, "byteLength": 32},
             {"buffer": 0, "byteOffset": 80, "byteLength": 32},
             {"buffer": 0, "byteOffset": 112, "byteLength": 12}]
    accessors = [
        {"bufferView": 0, "componentType": 5126, "count": 4, "type": "VEC3",
         "min": [-1, -1, 0], "max": [1, 1, 0]},
        {"bufferView": 1, "componentType": 5126, "count": 4, "type": "VEC2"},
        {"bufferView": 2, "componentType": 5126, "count": 4, "type": "VEC2"},
        {"bufferView": 3, "componentType": 5123, "count": 6, "type": "SCALAR"}]
    attrs = {"POSITION": 0, "TEXCOORD_0": 1, "TEXCOORD_1": 2}
    texture = {"source": 0}
    if sampler is not None:
        texture["sampler"] = 0
    doc = {
        "asset": {"version": "2.0"},
        "buffers": [{"byteLength": len(blob),
                     "uri": "data:application/octet-stream;base64,"
                            + base64.b64encode(blob).decode()}],
        "bufferViews": views, "accessors": accessors,
        "meshes": [{"primitives": [{"attributes": attrs, "indices": 3, "material": 0}]}],
        "materials": [{"pbrMetallicRoughness": {
            "baseColorFactor": [1, 1, 1, 1],
            "baseColorTexture": {"index": 0, **(tex_info or {})}}}],
        "textures": [texture], "images": [image],
        "nodes": [{"mesh": 0}], "scenes": [{"nodes": [0]}], "scene": 0,
    }
    if sampler is not None:
        doc["samplers"] = [sampler]
    path = tmp_path / name
    path.write_text(json.dumps(doc))
    return path


def data_uri(tmp_path: Path, px: np.ndarray) -> dict:
    return {"uri": "data:image/png;base64," + base64.b64encode(png_bytes(px, tmp_path)).decode()}


def test_gltf_data_uri_texture_and_orientation(tmp_path):
    anim = aj.read(gltf_quad(tmp_path, data_uri(tmp_path, red_over_blue())))
    (look,) = anim.looks
    assert look.texture is not None and look.uv is not None
    assert look.texture.pixels().shape == (8, 8, 4)
    top, bottom = top_bottom(shade(anim))
    assert top[0] > 0.9 and bottom[2] > 0.9


def test_gltf_texcoord_set_sampler_and_transform(tmp_path):
    img = data_uri(tmp_path, red_over_blue())
    anim = aj.read(gltf_quad(tmp_path, img, sampler={"wrapS": 33648, "wrapT": 33071},
                             tex_info={"texCoord": 1}))
    (look,) = anim.looks
    tex = look.texture
    assert tex is not None and (tex.wrap_s, tex.wrap_t) == ("mirror", "clamp")
    assert np.allclose(look.uv[:, 0], [0, 0, 1, 1])  # TEXCOORD_1
    ext = {"extensions": {"KHR_texture_transform": {"offset": [0.5, 0.25], "scale": [2, 3],
                                                    "rotation": 0.0, "texCoord": 0}}}
    anim = aj.read(gltf_quad(tmp_path, img, tex_info={"texCoord": 1, **ext}, name="t.gltf"))
    (look,) = anim.looks
    assert np.allclose(look.uv[:, 1], [1, 1, 0, 0])  # the extension's texCoord wins
    m = look.texture.transform
    assert np.allclose(m @ [1, 1, 1], [2.5, 3.25, 1])


def test_gltf_embedded_glb_image(tmp_path):
    # the same quad as a GLB whose image lives in a bufferView of the binary chunk
    path = gltf_quad(tmp_path, {"uri": "x.png"})
    doc = json.loads(path.read_text())
    blob = base64.b64decode(doc["buffers"][0]["uri"].split(",", 1)[1])
    png = png_bytes(red_over_blue(), tmp_path)
    offset = len(blob) + (-len(blob)) % 4
    blob = blob + b"\0" * (offset - len(blob)) + png
    blob += b"\0" * ((-len(blob)) % 4)
    doc["buffers"] = [{"byteLength": len(blob)}]
    doc["bufferViews"].append({"buffer": 0, "byteOffset": offset, "byteLength": len(png)})
    doc["images"] = [{"bufferView": 4, "mimeType": "image/png"}]
    text = json.dumps(doc).encode()
    text += b" " * ((-len(text)) % 4)
    glb = (struct.pack("<III", 0x46546C67, 2, 12 + 8 + len(text) + 8 + len(blob))
           + struct.pack("<II", len(text), 0x4E4F534A) + text
           + struct.pack("<II", len(blob), 0x004E4942) + blob)
    out = tmp_path / "quad.glb"
    out.write_bytes(glb)
    anim = aj.read(out)
    top, bottom = top_bottom(shade(anim))
    assert top[0] > 0.9 and bottom[2] > 0.9


def test_gltf_relative_image_and_its_failures(tmp_path):
    (tmp_path / "tex.png").write_bytes(png_bytes(red_over_blue(), tmp_path, "src.png"))
    anim = aj.read(gltf_quad(tmp_path, {"uri": "tex.png"}))
    assert anim.looks[0].texture.pixels().shape == (8, 8, 4)
    # outside the folder: refused when the file is read, never opened
    with pytest.raises(ReadError, match="leaves the asset folder"):
        aj.read(gltf_quad(tmp_path, {"uri": "../tex.png"}, name="out.gltf"))
    # missing and undecodable images: the sheet fails naming the part and the image
    for uri, name in (("gone.png", "gone.gltf"), ("bad.png", "bad.gltf")):
        (tmp_path / "bad.png").write_bytes(b"not an image at all")
        anim = aj.read(gltf_quad(tmp_path, {"uri": uri}, name=name))
        with pytest.raises(RenderError, match=r"part 'node_0'.*images\[0\]"):
            aj.contact_sheet(anim, tmp_path / f"{name}.png", count=1, size=32)
        assert not (tmp_path / f"{name}.png").exists()


# -- USD ------------------------------------------------------------------------------------
def usd_quad(tmp_path: Path, texture: str, extra: str = "", name: str = "quad.usda") -> Path:
    path = tmp_path / name
    path.write_text(f"""#usda 1.0
(
    defaultPrim = "Root"
    startTimeCode = 0
    endTimeCode = 2
    upAxis = "Y"
)
def Xform "Root"
{{
    def Mesh "Quad" (prepend apiSchemas = ["MaterialBindingAPI"])
    {{
        int[] faceVertexCounts = [4]
        int[] faceVertexIndices = [0, 1, 2, 3]
        point3f[] points.timeSamples = {{
            0: [(-1, -1, 0), (1, -1, 0), (1, 1, 0), (-1, 1, 0)],
            2: [(-1, -1, 0.1), (1, -1, 0.1), (1, 1, 0.1), (-1, 1, 0.1)],
        }}
        texCoord2f[] primvars:st = [(0, 0), (1, 0), (1, 1), (0, 1)] (
            interpolation = "faceVarying"
        )
        rel material:binding = </Root/Mat>
        {extra}
    }}
    def Material "Mat"
    {{
        token outputs:surface.connect = </Root/Mat/Surface.outputs:surface>
        def Shader "Surface"
        {{
            uniform token info:id = "UsdPreviewSurface"
            color3f inputs:diffuseColor.connect = </Root/Mat/Tex.outputs:rgb>
            token outputs:surface
        }}
        def Shader "Reader"
        {{
            uniform token info:id = "UsdPrimvarReader_float2"
            string inputs:varname = "st"
            float2 outputs:result
        }}
        def Shader "Tex"
        {{
            uniform token info:id = "UsdUVTexture"
            asset inputs:file = @{texture}@
            float2 inputs:st.connect = </Root/Mat/Reader.outputs:result>
            token inputs:wrapS = "mirror"
            float3 outputs:rgb
        }}
    }}
}}
""")
    return path


def test_usd_st_is_flipped_to_the_image_rows(tmp_path):
    (tmp_path / "tex.png").write_bytes(png_bytes(red_over_blue(), tmp_path, "src.png"))
    anim = aj.read(usd_quad(tmp_path, "./tex.png"))
    (look,) = anim.looks
    assert look.uv_per == "corner" and look.texture is not None
    assert look.texture.wrap_s == "mirror"
    # USD st (0, 0) is the image's bottom-left: the quad's top edge (t = 1) shows the top rows
    top, bottom = top_bottom(shade(anim))
    assert top[0] > 0.9 and top[2] < 0.1, top
    assert bottom[2] > 0.9, bottom


def test_usd_texture_outside_the_folder_is_never_opened(tmp_path):
    inner = tmp_path / "asset"
    inner.mkdir()
    (tmp_path / "tex.png").write_bytes(png_bytes(red_over_blue(), tmp_path, "src.png"))
    anim = aj.read(usd_quad(inner, "../tex.png"))
    with pytest.raises(RenderError, match="leaves the asset folder"):
        aj.contact_sheet(anim, tmp_path / "s.png", count=1, size=32)
    assert not (tmp_path / "s.png").exists()


def test_usd_display_color_per_face(tmp_path):
    path = tmp_path / "colours.usda"
    path.write_text("""#usda 1.0
(
    defaultPrim = "Root"
    startTimeCode = 0
    endTimeCode = 2
)
def Xform "Root"
{
    def Mesh "Two"
    {
        int[] faceVertexCounts = [4, 4]
        int[] faceVertexIndices = [0, 1, 2, 3, 1, 4, 5, 2]
        point3f[] points.timeSamples = {
            0: [(-1, -1, 0), (0, -1, 0), (0, 1, 0), (-1, 1, 0), (1, -1, 0), (1, 1, 0)],
            2: [(-1, -1, 1), (0, -1, 1), (0, 1, 1), (-1, 1, 1), (1, -1, 1), (1, 1, 1)],
        }
        color3f[] primvars:displayColor = [(1, 0, 0), (0, 0, 1)] (interpolation = "uniform")
    }
}
""")
    anim = aj.read(path)
    (look,) = anim.looks
    assert look.colors_per == "corner" and look.colors.shape == (8, 4)
    img = shade(anim.subset([0]) if anim.n_frames > 1 else anim)
    assert img[32, 16][0] > 0.9 and img[32, 48][2] > 0.9


def _look_fields(look: PartLook) -> tuple:
    arrays = tuple(None if a is None else a.tobytes() for a in (look.base_color, look.uv,
                                                                 look.colors))
    texture = None if look.texture is None else (look.texture.name, look.texture.wrap_s,
                                                 look.texture.wrap_t)
    return (look.part, arrays, look.uv_per, look.colors_per, texture, look.alpha_mode,
            look.alpha_cutoff, look.double_sided)


def _mixed_parts(tmp_path: Path) -> Path:
    """Three animated parts: textured (bound), displayColor (unbound), plain (unbound)."""
    (tmp_path / "tex.png").write_bytes(png_bytes(red_over_blue(), tmp_path, "src.png"))
    quad = usd_quad(tmp_path, "./tex.png").read_text()
    plain = """
    def Mesh "{name}" {{
        int[] faceVertexCounts = [4]
        int[] faceVertexIndices = [0, 1, 2, 3]
        point3f[] points.timeSamples = {{
            0: [(2, -1, 0), (4, -1, 0), (4, 1, 0), (2, 1, 0)],
            2: [(2, -1, 1), (4, -1, 1), (4, 1, 1), (2, 1, 1)],
        }}
        {extra}
    }}
"""
    extra = (plain.format(name="Coloured", extra='color3f[] primvars:displayColor = '
                          '[(0, 1, 0)] (interpolation = "constant")\n        uniform bool '
                          'doubleSided = 1')
             + plain.format(name="Plain", extra="uniform bool doubleSided = 1"))
    path = tmp_path / "mixed.usda"
    path.write_text(quad.replace('    def Material "Mat"', extra + '    def Material "Mat"'))
    return path


def test_usd_looks_of_bound_and_unbound_parts(tmp_path):
    from assetjump.formats.usd import look as usd_look
    from assetjump.formats.usd.common import open_stage

    path = _mixed_parts(tmp_path)
    anim = aj.read(path)
    assert [p.name for p in anim.parts] == ["Quad", "Coloured", "Plain"]
    assert [p.material for p in anim.parts] == ["/Root/Mat", None, None]
    textured, coloured, plain = anim.looks
    assert textured.texture is not None and textured.uv_per == "corner"
    np.testing.assert_array_equal(coloured.base_color, [0, 1, 0, 1])
    assert coloured.double_sided and coloured.texture is None
    # the default look, built only because the other parts have one; its sides kept
    assert plain.double_sided and plain.texture is None and plain.colors is None
    np.testing.assert_array_equal(plain.base_color, [1, 1, 1, 1])
    # the reader's one binding query for all parts answers what a query per part would
    stage = open_stage(path)
    counts = anim.topology.face_vertex_counts
    per_part = usd_look.part_looks(path, stage, anim.parts, counts)
    assert [_look_fields(k) for k in per_part] == [_look_fields(k) for k in anim.looks]
    # a part the reader found unbound is not looked up again, one it found bound is used
    unbound = tuple(dataclasses.replace(p, material=None) for p in anim.parts)
    looks = usd_look.part_looks(path, stage, unbound, counts, materials_resolved=True)
    assert looks[0].texture is None
    np.testing.assert_array_equal(looks[1].base_color, [0, 1, 0, 1])  # its displayColor
    assert usd_look.part_looks(path, stage, unbound, counts)[0].texture is not None


def test_usd_parts_without_any_look_have_no_looks(tmp_path):
    from assetjump.formats.usd import look as usd_look
    from assetjump.formats.usd.common import open_stage

    path = _mixed_parts(tmp_path)
    anim = aj.read(path, mesh="/Root/Plain")
    assert anim.looks == ()
    stage = open_stage(path)
    assert usd_look.part_looks(path, stage, anim.parts, anim.topology.face_vertex_counts,
                               materials_resolved=True) == ()


@pytest.mark.parametrize("name", ["RiggedFigure.usdz", "InterpolationTest.usdz",
                                  "openusd/lbs.usda", "openusd/blendshapesWithNormals.usda"])
def test_usd_reader_bindings_give_the_looks_of_per_part_queries(name):
    from conftest import data_file

    from assetjump.formats.usd import look as usd_look
    from assetjump.formats.usd.common import open_stage

    path = data_file("usd", *name.split("/"))
    anim = aj.read(path)
    # every part's binding looked up again, prim by prim (Part.material cleared)
    unbound = tuple(dataclasses.replace(p, material=None) for p in anim.parts)
    per_part = usd_look.part_looks(path, open_stage(path), unbound,
                                   anim.topology.face_vertex_counts)
    assert [_look_fields(k) for k in per_part] == [_look_fields(k) for k in anim.looks]
    if name.endswith(".usdz"):  # bound materials: the comparison is not of empty looks
        assert anim.looks and all(p.material for p in anim.parts)


def test_gltf_broken_material_costs_the_look_not_the_read(tmp_path):
    import logging

    path = gltf_quad(tmp_path, {"uri": "x.png"})
    doc = json.loads(path.read_text())
    doc["meshes"][0]["primitives"][0]["material"] = 7
    path.write_text(json.dumps(doc))
    records: list[logging.LogRecord] = []
    handler = logging.Handler()
    handler.emit = records.append  # type: ignore[method-assign]
    # the CLI's setup (run by other tests) stops "assetjump" propagating: listen directly
    logger = logging.getLogger("assetjump.formats.gltf")
    level = logger.level
    logger.addHandler(handler)
    logger.setLevel(logging.WARNING)
    try:
        anim = aj.read(path)
    finally:
        logger.removeHandler(handler)
        logger.setLevel(level)
    assert anim.n_points == 4 and anim.looks == ()
    text = " ".join(r.getMessage() for r in records)
    assert "materials[7] does not exist" in text and "node_0" in text


def test_minified_textures_are_filtered():
    # a one-texel checkerboard far away: the mip level of the footprint shows its average
    # (mid grey) evenly, where full-resolution sampling would alias into noise
    n = 512
    checks = np.zeros((n, n, 4), np.float32)
    checks[..., 3] = 1.0
    checks[(np.add.outer(np.arange(n), np.arange(n)) % 2) == 0, :3] = 1.0
    uv = np.array([[0, 1], [1, 1], [1, 0], [0, 0]], np.float32)
    look = PartLook("quad", uv=uv, texture=Texture("checks", lambda: checks, srgb=False))
    lin = srgb_to_linear(shade(quad_animation((look,)), size=48))
    inner = lin[20:28, 20:28, 0]
    assert np.abs(inner - 0.5).max() < 0.02, inner


def test_mip_levels_halve_down_to_one_texel():
    from assetjump.render.surface import mip_levels

    tex = np.arange(5 * 3 * 4, dtype=np.float32).reshape(5, 3, 4)
    levels = mip_levels(tex)
    assert [lv.shape[:2] for lv in levels] == [(5, 3), (3, 2), (2, 1), (1, 1)]
    assert np.allclose(levels[1][0, 0], tex[:2, :2].mean(axis=(0, 1)))


def test_sheet_looks_option_is_checked(tmp_path):
    anim = quad_animation()
    with pytest.raises(RenderError, match="uv has 2 rows for 4 points"):
        aj.contact_sheet(anim, tmp_path / "s.png", count=1, size=32,
                         looks=(PartLook("quad", uv=np.zeros((2, 2))),))
    with pytest.raises(RenderError, match="expected PartLook"):
        aj.contact_sheet(anim, tmp_path / "s.png", count=1, size=32, looks=("red",))
    assert not (tmp_path / "s.png").exists()

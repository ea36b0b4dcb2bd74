"""KTX2 / Basis Universal textures (glTF ``KHR_texture_basisu``) are decoded and drawn.

The images are tests/data/quad_*.ktx2 (four flat quadrants, made with the Basis Universal
encoder, see tests/data/README.md), decoded through ``opengl_basisu``.
"""

from __future__ import annotations

import base64
import json
import shutil
import sys
from pathlib import Path

import numpy as np
import pytest

import assetjump as aj
from assetjump.errors import MissingDependencyError
from assetjump.formats.images import decode_image
from assetjump.render.camera import Camera
from assetjump.render.sheet import render_cells

pytest.importorskip("opengl_basisu")

DATA = Path(__file__).resolve().parent / "data"
QUADRANTS = {(4, 8): (230, 40, 40), (4, 24): (40, 200, 60), (12, 8): (40, 70, 220),
             (12, 24): (240, 220, 50)}


@pytest.mark.parametrize("name,tol", [("quad_uastc.ktx2", 3), ("quad_etc1s.ktx2", 8)])
def test_decode_ktx2(name, tol):
    raw = (DATA / name).read_bytes()
    for px in (decode_image(Path("a.glb"), "images[0]", data=raw),
               decode_image(Path("a.glb"), "images[0]", file=DATA / name)):
        assert px.shape == (16, 32, 4) and px.dtype == np.uint8
        for (y, x), rgb in QUADRANTS.items():
            assert np.abs(px[y, x, :3].astype(int) - rgb).max() <= tol, (y, x, px[y, x])
        assert (px[..., 3] == 255).all()


def test_ktx2_file_is_sniffed_only_without_a_known_suffix(tmp_path, monkeypatch):
    import builtins

    from assetjump.formats import images

    odd = tmp_path / "quad.bin"  # an unknown suffix: the file's magic decides
    shutil.copy(DATA / "quad_uastc.ktx2", odd)
    assert images._is_basis(None, odd, "")
    png = tmp_path / "t.PNG"
    png.write_bytes(b"\x89PNG\r\n\x1a\n")
    opened = []
    real_open = builtins.open
    monkeypatch.setattr(builtins, "open", lambda f, *a, **k: opened.append(f) or real_open(
        f, *a, **k))
    assert not images._is_basis(None, png, "")  # trusted by its suffix, not opened
    assert images._is_basis(None, tmp_path / "x.ktx2", "")
    assert opened == []
    # bytes: the magic wins over the hint, the hint decides unknown bytes
    assert images._is_basis(b"\x89PNG\r\n\x1a\n", None, ".ktx2") is False
    assert images._is_basis(b"\x00" * 12, None, ".basis")
    assert images._is_basis((DATA / "quad_uastc.ktx2").read_bytes(), None, ".png")


def test_broken_ktx2_is_one_read_error():
    raw = (DATA / "quad_uastc.ktx2").read_bytes()
    with pytest.raises(aj.ReadError, match=r"images\[3\]: cannot decode the KTX2") as info:
        decode_image(Path("a.glb"), "images[3]", data=raw[:40])
    assert "a.glb" in str(info.value)


def test_missing_decoder_says_what_to_install(monkeypatch):
    monkeypatch.setitem(sys.modules, "opengl_basisu", None)
    with pytest.raises(MissingDependencyError, match="pip install opengl_basisu"):
        decode_image(Path("a.glb"), "images[0]", data=(DATA / "quad_uastc.ktx2").read_bytes())


def basisu_gltf(folder: Path, image: str = "quad_uastc.ktx2") -> Path:
    """A textured quad (UVs spanning the image) whose node moves: one part, its material's
    base colour texture only in KHR_texture_basisu (no PNG fallback)."""
    shutil.copy(DATA / "quad_uastc.ktx2", folder / image)
    pos = np.array([[0, 0, 0], [2, 0, 0], [2, 1, 0], [0, 1, 0]], np.float32)
    uv = np.array([[0, 1], [1, 1], [1, 0], [0, 0]], np.float32)  # glTF: v grows downwards
    idx = np.array([0, 1, 2, 0, 2, 3], np.uint16)
    times = np.array([0, 1], np.float32)
    moves = np.array([[0, 0, 0], [0, 0.1, 0]], np.float32)
    blobs = [pos.tobytes(), uv.tobytes(), idx.tobytes() + b"\0\0", times.tobytes(),
             moves.tobytes()]
    offsets = np.cumsum([0] + [len(b) for b in blobs])
    buf = b"".join(blobs)
    views = [{"buffer": 0, "byteOffset": int(o), "byteLength": len(b)}
             for o, b in zip(offsets, blobs)]
    views[2]["byteLength"] = idx.nbytes
    doc = {
        "asset": {"version": "2.0"},
        "extensionsUsed": ["KHR_texture_basisu"],
        "extensionsRequired": ["KHR_texture_basisu"],
        "buffers": [{"byteLength": len(buf),
                     "uri": "data:application/octet-stream;base64,"
                            + base64.b64encode(buf).decode()}],
        "bufferViews": views,
        "accessors": [
            {"bufferView": 0, "componentType": 5126, "count": 4, "type": "VEC3",
             "min": [0, 0, 0], "max": [2, 1, 0]},
            {"bufferView": 1, "componentType": 5126, "count": 4, "type": "VEC2"},
            {"bufferView": 2, "componentType": 5123, "count": 6, "type": "SCALAR"},
            {"bufferView": 3, "componentType": 5126, "count": 2, "type": "SCALAR",
             "min": [0], "max": [1]},
            {"bufferView": 4, "componentType": 5126, "count": 2, "type": "VEC3"}],
        "images": [{"uri": image, "mimeType": "image/ktx2"}],
        "textures": [{"extensions": {"KHR_texture_basisu": {"source": 0}}}],
        "materials": [{"pbrMetallicRoughness": {"baseColorTexture": {"index": 0}},
                       "doubleSided": True}],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0, "TEXCOORD_0": 1},
                                    "indices": 2, "material": 0}]}],
        "nodes": [{"mesh": 0, "name": "quad"}],
        "scenes": [{"nodes": [0]}],
        "scene": 0,
        "animations": [{"channels": [{"sampler": 0, "target": {"node": 0,
                                                               "path": "translation"}}],
                        "samplers": [{"input": 3, "output": 4}]}],
    }
    path = folder / "quad.gltf"
    path.write_text(json.dumps(doc))
    return path


def test_basisu_texture_is_drawn(tmp_path):
    anim = aj.read(basisu_gltf(tmp_path))
    tex = anim.looks[0].texture
    assert tex is not None
    px = tex.pixels()
    assert px.shape == (16, 32, 4)
    cam = Camera(np.array([1.0, 0.55, 4.0]), np.array([1.0, 0.55, 0.0]),
                 np.array([0.0, 1.0, 0.0]), 35.0, 0.1)
    cells, _ = render_cells(anim, frames=[0], size=64, camera=cam, shading="lambert",
                            ambient=1.0, specular=0.0, supersample=1)
    img = np.round(cells[0] * 255)
    # every quadrant's colour is on screen, where the UVs put it: red top left, yellow
    # bottom right
    for rgb in QUADRANTS.values():
        assert (np.abs(img - rgb).max(axis=2) <= 12).sum() > 20, rgb
    red = np.argwhere(np.abs(img - QUADRANTS[(4, 8)]).max(axis=2) <= 12).mean(axis=0)
    yellow = np.argwhere(np.abs(img - QUADRANTS[(12, 24)]).max(axis=2) <= 12).mean(axis=0)
    assert red[0] < yellow[0] and red[1] < yellow[1]


def test_broken_basisu_texture_fails_the_sheet_naming_it(tmp_path):
    path = basisu_gltf(tmp_path)
    (tmp_path / "quad_uastc.ktx2").write_bytes(b"\xabKTX 20\xbb\r\n\x1a\n" + b"\0" * 30)
    anim = aj.read(path)  # images are decoded when drawn
    with pytest.raises(aj.RenderError, match=r"quad.*images\[0\]: cannot decode the KTX2"):
        render_cells(anim, frames=[0], size=32)

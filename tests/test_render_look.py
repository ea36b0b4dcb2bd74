"""Contact sheets show the asset's look: materials, textures, UVs and vertex colours.

Real assets from ../shared/data (Fox, Matt, CesiumMilkTruck, MorphStressTest, a textured
USD layer over InterpolationTest.usdz, untextured Punk and lbs.usda). The frame-0 cell of
``render_cells`` is compared with a headless-Chromium three.js render of the same asset
from the same camera, both unlit (base colour x texture x vertex colour), so the mean
colour inside the silhouette says whether the texture is placed as a viewer places it.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np
import pytest
from conftest import data_file
from test_gltf_asset import JS, pixels, render, serve, silhouette

import assetjump as aj
from assetjump.render.camera import Camera
from assetjump.render.sheet import render_cells

THREE = (JS / "node_modules" / "three").is_dir() and (
    JS / "node_modules" / "playwright-core").is_dir()

GLTF = {
    "fox": ("gltf", "Fox", "Fox.glb"),
    "matt": ("gltf", "Matt", "Characters_Matt_SingleWeapon.glb"),
    "truck": ("gltf", "CesiumMilkTruck", "CesiumMilkTruck.glb"),
    "morphstress": ("gltf", "MorphStressTest", "MorphStressTest.gltf"),
}

#: cells rendered unlit (ambient 1, no highlight), one sample a pixel like three.js here
UNLIT = {"shading": "lambert", "ambient": 1.0, "specular": 0.0, "supersample": 1,
         "backfaces": "two-sided", "background": (1.0, 0.0, 1.0)}

SIZE = 240


def textured_usd(tmp_path: Path) -> Path:
    """InterpolationTest.usdz's one texture (a label JPEG inside the package) bound to an
    animated cube by a layer over the package: no public animated USD here is textured."""
    src = data_file("usd", "InterpolationTest.usdz")
    layer = tmp_path / "textured.usda"
    layer.write_text(f"""#usda 1.0
(
    subLayers = [@{src}@]
)
over "InterpolationTest"
{{
    over "Geom"
    {{
        over "Cube" (prepend apiSchemas = ["MaterialBindingAPI"])
        {{
            rel material:binding = </InterpolationTest/Materials/Material_009>
        }}
    }}
}}
""")
    return layer


def view_of(anim: aj.Animation) -> tuple[np.ndarray, np.ndarray, float]:
    """A camera framing frame 0 and the still meshes (the sheet draws both)."""
    pts = anim.points[0].astype(np.float64)
    still = anim.scenery.meshes() if anim.scenery is not None else None
    if still is not None:
        pts = np.concatenate([pts, still.points])
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    center, size = (lo + hi) / 2, float(np.linalg.norm(hi - lo))
    eye = center + np.array([0.55, 0.35, 0.75]) * 1.35 * size
    return eye, center, size


def cell(anim: aj.Animation, camera: Camera, **opts) -> np.ndarray:
    cells, _ = render_cells(anim, frames=[0], size=SIZE, camera=camera, **{**UNLIT, **opts})
    return np.round(np.clip(cells[0], 0, 1) * 255.0)


def chroma(img: np.ndarray, mask: np.ndarray) -> float:
    """Mean per-pixel saturation (max - min channel) inside ``mask``, in [0, 255]."""
    px = img[mask]
    return float((px.max(axis=1) - px.min(axis=1)).mean())


@pytest.mark.parametrize("key", sorted(GLTF))
def test_gltf_sheets_are_not_grey(key):
    anim = aj.read(data_file(*GLTF[key]))
    assert len(anim.looks) == len(anim.parts)
    assert any(lk.texture is not None and lk.uv is not None for lk in anim.looks)
    eye, at, size = view_of(anim)
    cam = Camera(eye, at, np.array([0.0, 1.0, 0.0]), 35.0, size / 50)
    textured = cell(anim, cam)
    grey = cell(anim, cam, looks=())
    mask = silhouette(textured)
    assert mask.sum() > 300
    # today's grey sheet is (0.78, 0.80, 0.84) everywhere: the textured one differs
    assert chroma(grey, mask) < 16
    assert np.abs(textured[mask].mean(axis=0) - grey[mask].mean(axis=0)).max() > 20


@pytest.mark.skipif(not THREE, reason="needs node, chromium and tests/js/node_modules")
@pytest.mark.parametrize("key", sorted(GLTF))
def test_cell_matches_three_js(key, tmp_path):
    path = data_file(*GLTF[key])
    anim = aj.read(path)
    eye, at, size = view_of(anim)
    cam = Camera(eye, at, np.array([0.0, 1.0, 0.0]), 35.0, size / 50)
    ours = cell(anim, cam)
    ct = anim.metadata["clip_times"][0]
    query = (f"eye={','.join(map(str, eye))}&at={','.join(map(str, at))}"
             f"&near={size / 50}&far={size * 20}&size={SIZE}&unlit=1&sided=1")
    with serve({"/three/": JS / "node_modules" / "three", "/src/": path.parent}) as base:
        shot = tmp_path / f"{key}.three.png"
        result = render(f"{base}/render_page.html?file=/src/{path.name}"
                        f"&anim={ct['animation']}&time={ct['start']}&{query}", shot)
    theirs = pixels(shot)
    assert theirs.shape == ours.shape
    assert result["textured"] >= 1
    ma, mb = silhouette(theirs), silhouette(ours)
    assert ma.sum() > 300, "the three.js render is empty"
    # three.js draws the whole scene, as the sheet does (the truck's body stands still
    # and is no part: it comes from the scenery), culling single-sided back faces
    both = ma & mb
    assert both.sum() > 0.9 * (ma | mb).sum(), (both.sum(), (ma | mb).sum())
    if anim.scenery is not None and anim.scenery.meshes() is not None:
        # the parts alone (the sheet before it drew the still meshes) do not match
        bare = silhouette(cell(anim, cam, scenery=False))
        assert (ma & bare).sum() < 0.5 * (ma | bare).sum()
    mean_a, mean_b = theirs[both].mean(axis=0), ours[both].mean(axis=0)
    # measured within 0.3 / 255 on every channel (mip-mapped sampling, as WebGL)
    assert np.abs(mean_a - mean_b).max() < 0.02 * 255, (mean_a, mean_b)


def test_usd_texture_from_usdz(tmp_path):
    anim = aj.read(textured_usd(tmp_path))
    looks = dict(zip([p.name for p in anim.parts], anim.looks))
    cube = looks["Cube"]
    assert cube.texture is not None and cube.uv is not None
    px = cube.texture.pixels()
    assert px.ndim == 3 and px.shape[2] == 4 and px.shape[0] > 8
    # the other cubes: UsdPreviewSurface diffuseColor constants, no texture
    assert all(lk.texture is None for name, lk in looks.items() if name != "Cube")
    assert np.allclose(looks["Cube_001"].base_color[:3], 0.8)
    part = next(p for p in anim.parts if p.name == "Cube")
    pts = anim.points[0, part.point_start:part.point_stop].astype(np.float64)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    center, size = (lo + hi) / 2, float(np.linalg.norm(hi - lo))
    cam = Camera(center + np.array([0.4, 0.3, 1.0]) * 1.2 * size, center,
                 np.array([0.0, 1.0, 0.0]), 35.0, size / 50)
    textured = cell(anim, cam)
    plain = cell(anim, cam, looks=())
    mask = silhouette(textured)
    assert mask.sum() > 1000
    # the label texture is mostly white with dark text: the cube shows both
    lum = textured[mask].mean(axis=1)
    assert (lum < 100).mean() > 0.02 and (lum > 200).mean() > 0.3
    assert np.abs(textured[mask] - plain[mask]).max() > 100


def test_usd_constant_colours():
    anim = aj.read(data_file("usd", "RiggedSimple.usdz"))
    (look,) = anim.looks
    assert look.texture is None
    assert np.allclose(look.base_color[:3], [0.2796, 0.64, 0.2109], atol=1e-3)
    cells, _ = render_cells(anim, frames=[0], size=96, **UNLIT)
    img = cells[0]
    mask = np.abs(img - np.array([1.0, 0.0, 1.0])).max(axis=-1) > 0.1
    # unlit: the sRGB encoding of the linear diffuseColor
    from assetjump.render.raster import linear_to_srgb

    want = linear_to_srgb(look.base_color[:3])
    assert np.abs(np.median(img[mask], axis=0) - want).max() < 0.02


def test_untextured_assets_keep_their_factor_colours():
    anim = aj.read(data_file("gltf", "Punk", "Punk.glb"))
    assert len(anim.looks) == len(anim.parts) == 13
    assert all(lk.texture is None for lk in anim.looks)
    colours = {tuple(np.round(lk.base_color, 3)) for lk in anim.looks}
    assert len(colours) >= 5  # skin, hair, jacket, trousers, shoes...
    # an asset without materials or display colours has no looks: the style colour
    lbs = aj.read(data_file("usd", "openusd", "lbs.usda"))
    assert lbs.looks == ()


@pytest.mark.parametrize("key", ["matt", "fox"])
def test_analysis_and_sequence_assets_look_like_the_source(key, tmp_path):
    anim = aj.read(data_file(*GLTF[key]))
    an = aj.analyze(anim.subset(slice(0, min(anim.n_frames, 120))), n_components=16,
                    n_velocity_components=4)
    jump = aj.write(an, tmp_path / f"{key}.jump.glb")
    seq = aj.generate(an, n_frames=40, seed=3)
    seq_path = aj.write(seq, tmp_path / f"{key}.seq.glb")
    eye, at, size = view_of(anim)
    cam = Camera(eye, at, np.array([0.0, 1.0, 0.0]), 35.0, size / 50)
    source = cell(anim, cam)
    mask = silhouette(source)
    for other in (aj.read(jump), aj.read_analysis(jump), an):
        assert len(other.looks) == len(anim.looks)
        img = cell(other, cam)
        both = mask & silhouette(img)
        assert both.sum() > 0.9 * mask.sum()
        assert np.abs(img[both].mean(axis=0) - source[both].mean(axis=0)).max() < 0.03 * 255
    back = aj.read(seq_path)
    assert len(back.looks) == len(anim.looks)
    assert [lk.texture is not None for lk in back.looks] == [
        lk.texture is not None for lk in anim.looks]
    sheet = cell(back, cam)
    grey = cell(back, cam, looks=())
    m = silhouette(sheet)
    assert np.abs(sheet[m].mean(axis=0) - grey[m].mean(axis=0)).max() > 20


def test_sheets_are_deterministic(tmp_path):
    anim = aj.read(data_file(*GLTF["fox"]))
    digests = []
    for name in ("a.png", "b.png"):
        out = aj.contact_sheet(anim, tmp_path / name, count=4, size=96)
        digests.append(hashlib.sha256(out.read_bytes()).hexdigest())
    assert digests[0] == digests[1]
    prov = aj.render.read_provenance(tmp_path / "a.png")
    assert prov["looks"] == {"parts": 1, "textured": 1, "vertex_colors": 0}


@pytest.mark.parametrize("suffix", ["usda", "usdz"])
def test_usd_analysis_assets_keep_the_texture(suffix, tmp_path):
    anim = aj.read(textured_usd(tmp_path))
    an = aj.analyze(anim, n_components=8, n_velocity_components=3)
    (tmp_path / "out").mkdir()
    out = aj.write(an, tmp_path / "out" / f"textured.jump.{suffix}")
    eye, at, size = view_of(anim)
    cam = Camera(eye, at, np.array([0.0, 1.0, 0.0]), 35.0, size / 50)
    source = cell(anim, cam)
    mask = silhouette(source)
    for other in (aj.read(out), aj.read_analysis(out)):
        textured = [p.name for p, lk in zip(other.part_ranges(), other.looks)
                    if lk.texture is not None]
        assert textured == ["Cube"]
        img = cell(other, cam)
        both = mask & silhouette(img)
        assert both.sum() > 0.9 * mask.sum()
        assert np.abs(img[both].mean(axis=0) - source[both].mean(axis=0)).max() < 0.03 * 255

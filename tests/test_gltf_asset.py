"""Whole-asset glTF outputs keep the source's look: the analysis and sequence assets are the
source document changed only where the animation lives.

Real assets from ../shared/data: Fox (skinned, textured), MorphStressTest (.gltf with
three PNGs beside it, two primitives, two UV sets), CesiumMilkTruck (two rigid wheel nodes
sharing one mesh, JPEG in the GLB), Matt (skinned body plus two props on a joint).
Also Punk (.gltf with data URIs; four skinned meshes, 13 primitives, 9 materials) and
InterpolationTest (nine rigid node-TRS parts, a texture). Checks: material, texture, image,
sampler and UV-set counts equal the source's; the Khronos validator reports no errors and no
warnings beyond the source image's own; ``read_analysis`` reads the asset back; and a headless
Chromium three.js render of the analysis at frame 0 matches the source at frame 0
(silhouette and mean colour), so the texture really is applied.
"""

from __future__ import annotations

import functools
import http.server
import json
import struct
import subprocess
import threading
import urllib.parse
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pytest
from conftest import data_file

import assetjump as aj
from assetjump.animation import Animation
from assetjump.errors import WriteError
from assetjump.formats import gltf

JS = Path(__file__).parent / "js"

#: validator messages a source image brings along (the writer carries images unchanged)
IMAGE_CODES = {"IMAGE_FEATURES_UNSUPPORTED"}


def gltf_json(path: Path) -> dict:
    raw = path.read_bytes()
    if raw[:4] == b"glTF":
        n = struct.unpack_from("<I", raw, 12)[0]
        return json.loads(raw[20:20 + n])
    return json.loads(raw)


def primitive_sets(doc: dict, prefix: str) -> list[int]:
    """Number of ``prefix``_n attributes of every drawn primitive (node instances count)."""
    out = []
    for nd in doc.get("nodes", []):
        if "mesh" in nd:
            for prim in doc["meshes"][nd["mesh"]]["primitives"]:
                out.append(sum(1 for k in prim["attributes"] if k.startswith(prefix)))
    return sorted(out)


ASSETS = {
    "fox": ("gltf", "Fox", "Fox.glb"),
    "morphstress": ("gltf", "MorphStressTest", "MorphStressTest.gltf"),
    "truck": ("gltf", "CesiumMilkTruck", "CesiumMilkTruck.glb"),
    "matt": ("gltf", "Matt", "Characters_Matt_SingleWeapon.glb"),
    "punk": ("gltf", "Punk", "Punk.gltf"),
    "interpolation": ("gltf", "InterpolationTest", "InterpolationTest.glb"),
}


def a_loop(an: aj.Analysis) -> aj.Sequence:
    """A seamless loop of the analysis (the length its loop table has nearest 30)."""
    lengths = np.asarray(an.loop_table.lengths)
    if lengths.size == 0:
        return aj.generate(an, n_frames=30, seed=0)
    return aj.generate(an, loop_length=int(lengths[np.argmin(np.abs(lengths - 30))]))


@functools.cache
def analysed(key: str) -> tuple[Path, Animation, aj.Analysis]:
    src = data_file(*ASSETS[key])
    anim = aj.read(src)
    # enough components that frame 0 reconstructs to within a pixel for the render check
    return src, anim, aj.analyze(anim, n_components=24, n_velocity_components=2)


@pytest.mark.parametrize("key", sorted(ASSETS))
@pytest.mark.parametrize("suffix", [".glb", ".gltf"])
def test_outputs_keep_the_source_asset(key, suffix, tmp_path):
    src, _, an = analysed(key)
    out = aj.write(an, tmp_path / f"{key}.jump{suffix}")
    seq = aj.write(a_loop(an), tmp_path / f"{key}.seq{suffix}")
    s = gltf_json(src)
    for path in (out, seq):
        d = gltf_json(path)
        for k in ("materials", "textures", "images", "samplers", "cameras"):
            assert len(d.get(k, [])) == len(s.get(k, [])), (path.name, k)
        assert primitive_sets(d, "TEXCOORD_") == primitive_sets(s, "TEXCOORD_")
        assert primitive_sets(d, "COLOR_") == primitive_sets(s, "COLOR_")
        assert d["asset"].get("copyright") == s["asset"].get("copyright")
        assert d["asset"]["generator"].endswith(gltf.GENERATOR)
        blocks = [nd for nd in d["nodes"] if "assetjump" in nd.get("extras", {})]
        assert len(blocks) == 1
        assert "skins" not in d  # every skin of these assets was baked into the parts
        # images: in the GLB's buffer, or beside the .gltf under relative URIs
        for img in d.get("images", []):
            if suffix == ".glb":
                assert "bufferView" in img and "uri" not in img
            elif "uri" in img:
                assert (path.parent / img["uri"]).is_file()
    back = aj.read_analysis(out)
    assert back.n_points == an.n_points
    np.testing.assert_allclose(back.mean, an.mean, atol=1e-4 * np.abs(an.mean).max())
    np.testing.assert_allclose(back.weights, an.weights, rtol=0, atol=1e-6)
    # nothing moves twice: no channel left on a node whose transform was baked
    d = gltf_json(out)
    names = {nd.get("name") for nd in d["nodes"] if "mesh" in nd}
    for a in d.get("animations", []):
        for ch in a["channels"]:
            tgt = d["nodes"][ch["target"]["node"]]
            if ch["target"]["path"] != "weights":
                assert "mesh" not in tgt and tgt.get("name") not in names


def test_outputs_validate_clean(tmp_path):
    paths, sources = [], []
    for key in sorted(ASSETS):
        src, _, an = analysed(key)
        for suffix in (".glb", ".gltf"):
            paths.append(aj.write(an, tmp_path / f"{key}.jump{suffix}"))
            sources.append(src)
        paths.append(aj.write(aj.generate(an, n_frames=60, seed=1), tmp_path / f"{key}.s.glb"))
        sources.append(src)
    reports = gltf.khronos_validate_many(paths)
    if reports is None:
        pytest.skip("Khronos validator not available (node and tests/js/node_modules)")
    src_reports = dict(zip(map(str, sources), gltf.khronos_validate_many(sources)))
    for path, src, msgs in zip(paths, sources, reports):
        allowed = {m["code"] for m in src_reports[str(src)] if m["code"] in IMAGE_CODES}
        bad = [m for m in msgs if m["severity"] == "error" or m["code"] not in allowed]
        assert bad == [], (path.name, bad)
        # assetjump's own rules for the extras block, besides the validator's messages
        assert [m for m in gltf.validate(path) if m["code"] not in allowed] == [], path.name


def test_part_meshes_share_one_weights_sampler(tmp_path):
    _, anim, an = analysed("matt")
    d = gltf_json(aj.write(an, tmp_path / "m.glb"))
    block = next(nd["extras"]["assetjump"] for nd in d["nodes"]
                 if "assetjump" in nd.get("extras", {}))
    hosts = sorted({p["node"] for p in block["partMeshes"]})
    assert len(block["partMeshes"]) == len(anim.parts) == 3
    assert len(d["animations"]) == len(an.clips)
    for a in d["animations"]:
        weights = [ch for ch in a["channels"] if ch["target"]["path"] == "weights"]
        assert sorted(ch["target"]["node"] for ch in weights) == hosts
        assert len({ch["sampler"] for ch in weights}) == 1
    for h in hosts:
        mesh = d["meshes"][d["nodes"][h]["mesh"]]
        assert mesh["extras"]["targetNames"] == [f"eigenframe_{k + 1}" for k in range(24)]
        for prim in mesh["primitives"]:
            assert all("min" in d["accessors"][t["POSITION"]] for t in prim["targets"])
            assert "JOINTS_0" not in prim["attributes"]


def test_same_output_twice(tmp_path):
    _, _, an = analysed("morphstress")
    a = aj.write(an, tmp_path / "a.gltf").read_bytes()
    b = aj.write(an, tmp_path / "b.gltf").read_bytes()
    assert a == b


def _unsafe_source(tmp_path: Path, uri: str) -> Path:
    src_dir = data_file("gltf", "MorphStressTest")
    folder = tmp_path / "src"
    folder.mkdir()
    doc = json.loads((src_dir / "MorphStressTest.gltf").read_text())
    for name in ("MorphStressTest.bin", "Base_AO.png", "TinyGrid.png", "ColorSwatches.png"):
        (folder / name).write_bytes((src_dir / name).read_bytes())
    path = folder / "MorphStressTest.gltf"
    path.write_text(json.dumps(doc))
    an = aj.analyze(aj.read(path), n_components=4)
    doc["images"][1]["uri"] = uri
    path.write_text(json.dumps(doc))  # the source turns hostile after it was analysed
    return an


@pytest.mark.parametrize("uri", ["../secret.png", "/etc/passwd", "file:///etc/passwd",
                                 "http://example.com/a.png", "sub/../../x.png"])
def test_unsafe_image_uri_is_never_followed(tmp_path, uri):
    an = _unsafe_source(tmp_path, uri)
    (tmp_path / "secret.png").write_bytes(b"\x89PNG\r\n\x1a\nsecret")
    out = tmp_path / "out"
    out.mkdir()
    for suffix in (".glb", ".gltf"):
        with pytest.raises(WriteError) as err:
            aj.write(an, out / f"a{suffix}")
        msg = str(err.value)
        assert "\n" not in msg and "MorphStressTest.gltf" in msg and uri in msg, msg
    assert list(out.iterdir()) == []  # nothing written, no image copied


def test_source_gone_gives_a_standalone_document(tmp_path):
    _, _, an = analysed("fox")
    import dataclasses

    moved = dataclasses.replace(an, metadata={**an.metadata, "source": str(tmp_path / "no.glb")})
    d = gltf_json(aj.write(moved, tmp_path / "a.glb"))
    assert len(d["nodes"]) == 1 and "materials" not in d


# -- rendering ----------------------------------------------------------------------------
class _Handler(http.server.SimpleHTTPRequestHandler):
    def __init__(self, *args, roots: dict[str, Path], **kwargs):
        self.roots = roots
        super().__init__(*args, directory=str(JS), **kwargs)

    def translate_path(self, path: str) -> str:
        path = urllib.parse.unquote(path.split("?", 1)[0])
        for prefix, root in self.roots.items():
            if path.startswith(prefix):
                return str(root / path[len(prefix):])
        return str(JS / Path(path).name)

    def guess_type(self, path):
        if str(path).endswith((".js", ".mjs")):
            return "text/javascript"
        return super().guess_type(path)

    def log_message(self, *args):
        pass


@contextmanager
def serve(roots: dict[str, Path]) -> Iterator[str]:
    handler = functools.partial(_Handler, roots=roots)
    httpd = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
    thread = threading.Thread(target=httpd.serve_forever, daemon=True)
    thread.start()
    try:
        yield f"http://127.0.0.1:{httpd.server_address[1]}"
    finally:
        httpd.shutdown()
        httpd.server_close()


def render(url: str, shot: Path) -> dict:
    import shutil

    node = shutil.which("node")
    for _ in range(2):  # one retry: a browser start can time out on a loaded machine
        proc = subprocess.run([node, str(JS / "three_check.mjs"), url, str(shot)],
                              capture_output=True, text=True, timeout=180, check=False)
        if proc.returncode == 0:
            break
    assert proc.returncode == 0, proc.stderr[-2000:]
    result = json.loads(proc.stdout)
    assert result["ok"], result
    return result


def pixels(path: Path) -> np.ndarray:
    import OpenImageIO as oiio

    return np.asarray(oiio.ImageBuf(str(path)).get_pixels(oiio.UINT8))[..., :3].astype(float)


def render_pair(key: str, out_dir: Path) -> tuple[np.ndarray, np.ndarray, dict, dict]:
    """Renders of the source and of its analysis GLB at frame 0, from one camera."""
    src, anim, an = analysed(key)
    asset = aj.write(an, out_dir / f"{key}.jump.glb")
    pts = anim.points[0].astype(np.float64)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    center, size = (lo + hi) / 2, float(np.linalg.norm(hi - lo))
    eye = center + np.array([0.55, 0.35, 0.75]) * 1.35 * size
    ct = anim.metadata["clip_times"][0]
    cam = (f"eye={','.join(map(str, eye))}&at={','.join(map(str, center))}"
           f"&near={size / 50}&far={size * 20}")
    with serve({"/three/": JS / "node_modules" / "three", "/src/": src.parent,
                "/asset/": out_dir}) as base:
        shots = out_dir / f"{key}.source.png", out_dir / f"{key}.analysis.png"
        r_src = render(f"{base}/render_page.html?file=/src/{src.name}&anim={ct['animation']}"
                       f"&time={ct['start']}&{cam}", shots[0])
        r_out = render(f"{base}/render_page.html?file=/asset/{asset.name}&anim=0&time=0&{cam}",
                       shots[1])
    return pixels(shots[0]), pixels(shots[1]), r_src, r_out


def silhouette(img: np.ndarray) -> np.ndarray:
    return np.abs(img - np.array([255.0, 0.0, 255.0])).max(axis=-1) > 24


@pytest.mark.skipif(not ((JS / "node_modules" / "three").is_dir()
                         and (JS / "node_modules" / "playwright-core").is_dir()),
                    reason="needs node, chromium and tests/js/node_modules")
@pytest.mark.parametrize("key", sorted(ASSETS))
def test_render_matches_the_source(key, tmp_path):
    a, b, r_src, r_out = render_pair(key, tmp_path)
    assert r_out["textured"] == r_src["textured"] and r_out["meshes"] >= 1
    ma, mb = silhouette(a), silhouette(b)
    assert ma.sum() > 500, "the source render is empty"
    iou = (ma & mb).sum() / (ma | mb).sum()
    assert iou > 0.95, iou
    both = ma & mb
    mean_a, mean_b = a[both].mean(axis=0), b[both].mean(axis=0)
    assert np.abs(mean_a - mean_b).max() < 0.04 * 255, (mean_a, mean_b)


def test_what_was_not_baked_stays(tmp_path):
    # MorphStressTest plus a camera on an animated node and vertex colours on one primitive
    # (an extra data-URI buffer): the camera's channel joins the clip it came from, the
    # colours are carried with the UV sets, and the camera itself is kept
    import base64

    src_dir = data_file("gltf", "MorphStressTest")
    for name in ("MorphStressTest.bin", "Base_AO.png", "TinyGrid.png", "ColorSwatches.png"):
        (tmp_path / name).write_bytes((src_dir / name).read_bytes())
    doc = json.loads((src_dir / "MorphStressTest.gltf").read_text())
    n0 = doc["accessors"][doc["meshes"][0]["primitives"][0]["attributes"]["POSITION"]]["count"]
    colours = np.linspace(0, 1, n0 * 4, dtype=np.float32).reshape(n0, 4)
    keys = np.array([0.0, 1.0], np.float32)
    moves = np.array([[0, 1, 5], [1, 1, 5]], np.float32)
    blob = colours.tobytes() + keys.tobytes() + moves.tobytes()
    doc["buffers"].append({"byteLength": len(blob), "uri": "data:application/octet-stream;"
                           "base64," + base64.b64encode(blob).decode()})
    b = len(doc["buffers"]) - 1
    for off, length in ((0, colours.nbytes), (colours.nbytes, 8), (colours.nbytes + 8, 24)):
        doc["bufferViews"].append({"buffer": b, "byteOffset": off, "byteLength": length})
    v = len(doc["bufferViews"]) - 3
    doc["accessors"] += [
        {"bufferView": v, "componentType": 5126, "count": n0, "type": "VEC4"},
        {"bufferView": v + 1, "componentType": 5126, "count": 2, "type": "SCALAR",
         "min": [0.0], "max": [1.0]},
        {"bufferView": v + 2, "componentType": 5126, "count": 2, "type": "VEC3"}]
    a = len(doc["accessors"]) - 3
    doc["meshes"][0]["primitives"][0]["attributes"]["COLOR_0"] = a
    doc["cameras"] = [{"type": "perspective", "perspective": {"yfov": 0.7, "znear": 0.1}}]
    doc["nodes"].append({"name": "Cam", "camera": 0, "translation": [0, 1, 5]})
    doc["scenes"][0]["nodes"].append(len(doc["nodes"]) - 1)
    wave = next(x for x in doc["animations"] if x["name"] == "TheWave")
    wave["samplers"].append({"input": a + 1, "output": a + 2})
    wave["channels"].append({"sampler": len(wave["samplers"]) - 1,
                             "target": {"node": len(doc["nodes"]) - 1, "path": "translation"}})
    src = tmp_path / "MorphStressTest.gltf"
    src.write_text(json.dumps(doc))

    an = aj.analyze(aj.read(src), n_components=6)
    out_dir = tmp_path / "out"
    out_dir.mkdir()
    path = aj.write(an, out_dir / "a.glb")
    d = gltf_json(path)
    assert d["cameras"] == doc["cameras"]
    cam = next(i for i, nd in enumerate(d["nodes"]) if nd.get("name") == "Cam")
    wave = next(x for x in d["animations"] if x["name"] == "TheWave")
    paths = sorted((ch["target"]["node"], ch["target"]["path"]) for ch in wave["channels"])
    assert (cam, "translation") in paths and any(p == "weights" for _, p in paths)
    for other in d["animations"]:
        if other is not wave:
            assert all(ch["target"]["path"] == "weights" for ch in other["channels"])
    prim = d["meshes"][0]["primitives"][0]
    from assetjump.formats.gltf.accessors import load_document

    out_doc = load_document(path)
    np.testing.assert_array_equal(out_doc.accessor(prim["attributes"]["COLOR_0"]), colours)
    src_doc = load_document(src)
    uv = doc["meshes"][0]["primitives"][1]["attributes"]["TEXCOORD_1"]
    np.testing.assert_array_equal(
        out_doc.accessor(d["meshes"][0]["primitives"][1]["attributes"]["TEXCOORD_1"]),
        src_doc.accessor(uv))
    reports = gltf.khronos_validate_many([path])
    if reports is not None:
        assert [m for m in reports[0] if m["severity"] == "error"] == [], reports[0]


def test_points_bake_and_animation_stay_valid(tmp_path):
    _, anim, an = analysed("fox")
    seq = a_loop(an)
    baked = aj.write(seq, tmp_path / "p.glb", bake="points")
    d = gltf_json(baked)
    assert len(d["materials"]) == 1 and len(d["images"]) == 1  # the source asset
    assert len(d["meshes"][0]["primitives"][0]["targets"]) == seq.n_frames - 1
    plain = gltf_json(aj.write(anim, tmp_path / "anim.glb"))
    assert "materials" not in plain  # an Animation is baked data, written standalone
    reports = gltf.khronos_validate_many([baked])
    if reports is not None:
        assert reports[0] == [], reports[0]


@pytest.mark.parametrize("key", ["truck", "morphstress"])
def test_an_analysis_read_back_writes_the_asset_again(key, tmp_path):
    # read_analysis names the analysis asset as the source: a sequence written from it
    # starts from that asset, its parts where partMeshes says
    src, _, an = analysed(key)
    first = aj.write(an, tmp_path / "a.glb")
    back = aj.read_analysis(first)
    seq = aj.write(aj.generate(back, n_frames=40, seed=3), tmp_path / "s.gltf")
    d, s = gltf_json(seq), gltf_json(src)
    assert len(d["materials"]) == len(s["materials"])
    assert primitive_sets(d, "TEXCOORD_") == primitive_sets(s, "TEXCOORD_")
    blocks = [nd["extras"]["assetjump"] for nd in d["nodes"]
              if "assetjump" in nd.get("extras", {})]
    assert len(blocks) == 1 and blocks[0]["kind"] == "sequence"
    assert len(blocks[0]["partMeshes"]) == len(gltf_json(first)["nodes"][
        next(i for i, nd in enumerate(gltf_json(first)["nodes"])
             if "assetjump" in nd.get("extras", {}))]["extras"]["assetjump"]["partMeshes"])

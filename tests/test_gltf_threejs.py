"""An exported sequence plays in three.js (GLTFLoader + AnimationMixer) in headless Chromium.

The page is served from 127.0.0.1 by a stdlib HTTP server in a thread; three.js comes from
tests/js/node_modules (``npm ci --prefix tests/js``), Chromium from Debian.
"""

from __future__ import annotations

import functools
import http.server
import itertools
import json
import shutil
import subprocess
import threading
from pathlib import Path
from typing import ClassVar

import numpy as np
import pytest

import assetjump as aj
from assetjump.testing import synthetic

JS = Path(__file__).parent / "js"
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
NODE = shutil.which("node")
pytestmark = pytest.mark.skipif(
    not (NODE and CHROMIUM and (JS / "node_modules" / "three").is_dir()
         and (JS / "node_modules" / "playwright-core").is_dir()),
    reason="needs node, chromium and tests/js/node_modules (npm ci --prefix tests/js)")


class _Handler(http.server.SimpleHTTPRequestHandler):
    extensions_map: ClassVar[dict[str, str]] = {
        **http.server.SimpleHTTPRequestHandler.extensions_map,
        ".js": "text/javascript", ".mjs": "text/javascript", ".glb": "model/gltf-binary"}

    def __init__(self, *args, asset_dir: Path, **kwargs):
        self.asset_dir = asset_dir
        super().__init__(*args, directory=str(JS), **kwargs)

    def translate_path(self, path: str) -> str:
        path = path.split("?", 1)[0]
        if path.startswith("/three/"):
            return str(JS / "node_modules" / "three" / path[len("/three/"):])
        if path.startswith("/asset/"):
            return str(self.asset_dir / Path(path).name)
        return str(JS / Path(path).name)

    def log_message(self, *args):  # keep pytest output clean
        pass


@pytest.fixture
def server(tmp_path):
    handler = functools.partial(_Handler, asset_dir=tmp_path)
    httpd = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
    thread = threading.Thread(target=httpd.serve_forever, daemon=True)
    thread.start()
    try:
        yield f"http://127.0.0.1:{httpd.server_address[1]}"
    finally:
        httpd.shutdown()
        httpd.server_close()


def _real_or_handmade(anim):
    try:
        from assetjump.analysis import analyze
        from assetjump.synthesis import generate
    except ImportError:  # engines not there: the format is still tested
        import test_gltf_write as tw

        return tw.make_sequence(tw.make_analysis(anim), n=30, loop=True)
    an = analyze(anim, n_components=4, n_velocity_components=2)
    return generate(an, loop_length=30)


def test_threejs_plays_exported_sequence(tmp_path, server):
    anim = synthetic.wave(n_frames=48, n_points=400, seed=2)
    seq = _real_or_handmade(anim)
    path = aj.write(seq, tmp_path / "seq.glb")
    block = json.loads(_json_chunk(path))["nodes"][0]["extras"]["assetjump"]
    offset = np.array(block["weightRemap"]["offset"])
    scale = np.array(block["weightRemap"]["scale"])
    u = (seq.weights.astype(np.float64) - offset) / scale
    if seq.is_loop:
        u = np.concatenate([u, u[:1]])
    key_t = np.arange(u.shape[0]) / seq.frame_rate
    times = [0.37 / seq.frame_rate, 7.5 / seq.frame_rate, (seq.n_frames - 0.25) / seq.frame_rate]
    expected = np.stack([[np.interp(t, key_t, u[:, k]) for k in range(u.shape[1])]
                         for t in times])
    shot = tmp_path / "shot.png"
    url = f"{server}/three_page.html?file=/asset/seq.glb&times={','.join(map(str, times))}"
    proc = subprocess.run([NODE, str(JS / "three_check.mjs"), url, str(shot)],
                          capture_output=True, text=True, timeout=180, check=False)
    assert proc.returncode == 0, proc.stderr[-2000:]
    result = json.loads(proc.stdout)
    assert result["ok"], result
    assert "jumpMap" not in result["userData"] and "sourceFrames" in result["userData"]
    got = np.array(result["influences"])
    np.testing.assert_allclose(got, expected, atol=1e-4)
    assert result["targetNames"][0] == "eigenframe_1"
    pixels = _png_pixels(shot)
    assert pixels.shape[0] == 240 and pixels.std() > 5, "screenshot is blank"


def _json_chunk(path: Path) -> bytes:
    raw = path.read_bytes()
    n = int.from_bytes(raw[12:16], "little")
    return raw[20:20 + n]


def _png_pixels(path: Path) -> np.ndarray:
    import OpenImageIO as oiio

    buf = oiio.ImageBuf(str(path))
    return np.asarray(buf.get_pixels(oiio.UINT8))


def test_userdata_carries_enough_for_a_hand_written_walk(tmp_path, server):
    # an engine without player.js: a plain random walk over userData.assetjump.jumpMap
    anim = synthetic.multi_clip(n_points=200, frames=(30, 24, 20), seed=4)
    an = aj.analyze(anim, n_components=5, n_velocity_components=2)
    aj.write(an, tmp_path / "walk.jump.glb")
    url = f"{server}/userdata_walk.html?file=/asset/walk.jump.glb"
    proc = subprocess.run([NODE, str(JS / "three_check.mjs"), url, str(tmp_path / "w.png")],
                          capture_output=True, text=True, timeout=180, check=False)
    assert proc.returncode == 0, proc.stderr[-2000:]
    result = json.loads(proc.stdout)
    assert result["ok"], result
    # three.js puts node extras into the mesh's userData
    assert {"jumpMap", "loopTable", "weightRemap", "accessors", "frameRate", "clips",
            "player"} <= set(result["userData"])
    path = [0, *result["path"]]
    assert len(path) > 100  # 240 display frames at 60 Hz, 30 source frames per second
    jm = an.jump_map.tocsr()
    for a, b in itertools.pairwise(path):
        assert jm[a, b] > 0, (a, b)
    offset, scale = gltf_remap(an)
    np.testing.assert_allclose(result["influences"],
                               (an.weights[result["last"]] - offset) / scale, atol=1e-6)


def gltf_remap(an):
    from assetjump.formats.gltf import extras

    offset, scale = extras._remap(an.weights)
    return offset, scale

"""``assetjump view``: the local server, the three.js lookup, and the viewer page playing the
Fox analysis in headless Chromium against the Python reference."""

from __future__ import annotations

import base64
import json
import shutil
import subprocess
import threading
import urllib.error
import urllib.request
from pathlib import Path

import numpy as np
import pytest

import assetjump as aj
from assetjump.cli import view
from assetjump.cli._main import main
from assetjump.errors import MissingDependencyError, ReadError
from assetjump.testing import synthetic

ROOT = Path(__file__).parents[1]
JS = Path(__file__).parent / "js"
THREE = JS / "node_modules" / "three"
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
NODE = shutil.which("node")
HAVE_THREE = (THREE / "build" / "three.module.js").is_file()
needs_three = pytest.mark.skipif(not HAVE_THREE,
                                 reason="needs tests/js/node_modules (npm ci --prefix tests/js)")
needs_browser = pytest.mark.skipif(
    not (HAVE_THREE and NODE and CHROMIUM
         and (JS / "node_modules" / "playwright-core").is_dir()),
    reason="needs node, chromium and tests/js/node_modules (npm ci --prefix tests/js)")


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    an = aj.analyze(synthetic.multi_clip(n_points=200, frames=(40, 30, 30), seed=1),
                    n_components=4, n_velocity_components=2)
    d = tmp_path_factory.mktemp("small")
    return an, aj.write(an, d / "small.jump.glb")




class Served:
    def __init__(self, path: Path, **kw):
        self.httpd, self.url, self.summary = view.make_server(path, 0, **kw)
        self.thread = threading.Thread(target=self.httpd.serve_forever, daemon=True)

    def __enter__(self):
        self.thread.start()
        return self

    def __exit__(self, *exc):
        self.httpd.shutdown()
        self.httpd.server_close()

    def get(self, route: str) -> tuple[int, bytes, str]:
        try:
            with urllib.request.urlopen(self.url.rstrip("/") + route, timeout=10) as r:
                return r.status, r.read(), r.headers.get("Content-Type", "")
        except urllib.error.HTTPError as e:
            return e.code, b"", ""


# -- three.js lookup --------------------------------------------------------------------

@needs_three
def test_find_three_in_the_checkout_and_explicit_dirs(monkeypatch, tmp_path):
    monkeypatch.delenv("ASSETJUMP_THREE_DIR", raising=False)
    assert view.find_three() == THREE.resolve()
    assert view.find_three(JS / "node_modules") == THREE.resolve()
    assert view.find_three(THREE) == THREE.resolve()
    monkeypatch.setenv("ASSETJUMP_THREE_DIR", str(JS))  # a prefix holding node_modules
    assert view.find_three() == THREE.resolve()
    monkeypatch.setenv("HOME", str(JS))
    assert view.find_three("~/node_modules") == THREE.resolve()


def test_find_three_missing_says_how_to_install(monkeypatch, tmp_path):
    with pytest.raises(MissingDependencyError, match=r"npm install --prefix .* three"):
        view.find_three(tmp_path)
    monkeypatch.setenv("ASSETJUMP_THREE_DIR", str(tmp_path / "nope"))
    with pytest.raises(MissingDependencyError, match="ASSETJUMP_THREE_DIR"):
        view.find_three()
    monkeypatch.delenv("ASSETJUMP_THREE_DIR")
    monkeypatch.setattr(view, "_three_in", lambda d: None)
    with pytest.raises(MissingDependencyError, match=r"three\.js not found.*npm install"):
        view.find_three()


# -- assets -----------------------------------------------------------------------------

def test_only_analysis_assets_are_viewed(small, tmp_path):
    an, path = small
    s = view.analysis_summary(path)
    assert s["clips"] == ["walk", "run", "idle"] and s["frames"] == an.n_frames
    seq = aj.write(aj.generate(an, n_frames=20), tmp_path / "seq.glb")
    with pytest.raises(ReadError, match="analysis"):
        view.analysis_summary(seq)
    (tmp_path / "x.glb").write_bytes(b"glTF\x02\x00\x00\x00junk")
    with pytest.raises(ReadError):
        view.analysis_summary(tmp_path / "x.glb")
    with pytest.raises(ReadError, match="no such file"):
        view.analysis_summary(tmp_path / "missing.glb")
    with pytest.raises(ReadError, match=r"\.glb"):
        view.analysis_summary(aj.write(an, tmp_path / "a.npz"))


# -- the server -------------------------------------------------------------------------

@needs_three
def test_server_routes_and_confinement(small, tmp_path):
    _, path = small
    (path.parent / "beside.bin").write_bytes(b"\x01\x02")
    with Served(path) as srv:
        assert srv.url.startswith("http://127.0.0.1:")
        assert srv.httpd.server_address[0] == "127.0.0.1"
        code, body, ctype = srv.get("/")
        assert code == 200 and b'"three": "/three/build/three.module.js"' in body
        assert ctype.startswith("text/html")
        for name in ("viewer.js", "player.js"):
            code, body, ctype = srv.get("/" + name)
            assert code == 200 and ctype.startswith("text/javascript")
            assert b"export " in body or b"import " in body
        cfg = json.loads(srv.get("/config.json")[1])
        assert cfg["file"] == "/asset/small.jump.glb"
        code, body, ctype = srv.get(cfg["file"])
        assert code == 200 and body == path.read_bytes() and ctype == "model/gltf-binary"
        assert srv.get("/asset/beside.bin")[0] == 404  # not referenced by the asset
        code, body, _ = srv.get("/three/build/three.module.js")
        assert code == 200 and body == (THREE / "build" / "three.module.js").read_bytes()
        assert srv.get("/three/examples/jsm/loaders/GLTFLoader.js")[0] == 200
        for bad in ("/three/../package.json", "/three/%2e%2e/%2e%2e/package.json",
                    "/asset/../../etc/passwd", "/asset/%2e%2e/x", "/etc/passwd",
                    "/web/player.js", "/three/", "/asset/"):
            assert srv.get(bad)[0] == 404, bad


@needs_three
def test_server_serves_the_buffers_a_gltf_names_and_checks_host(small, tmp_path):
    an, _ = small
    path = aj.write(an, tmp_path / "ext.gltf")
    doc = json.loads(path.read_text())
    uri = doc["buffers"][0]["uri"]
    assert uri.startswith("data:")
    (tmp_path / "ext data.bin").write_bytes(base64.b64decode(uri.split(",", 1)[1]))
    doc["buffers"][0]["uri"] = "ext%20data.bin"
    path.write_text(json.dumps(doc))
    (tmp_path / "other.bin").write_bytes(b"secret")
    with Served(path) as srv:
        assert srv.summary["files"] == ["ext data.bin"]
        assert srv.get("/asset/ext.gltf")[0] == 200
        code, body, _ = srv.get("/asset/ext%20data.bin")
        assert code == 200 and body == (tmp_path / "ext data.bin").read_bytes()
        assert srv.get("/asset/other.bin")[0] == 404
        port = srv.httpd.server_address[1]
        for host, code in ((f"localhost:{port}", 200), ("evil.example", 403),
                           (f"evil.example:{port}", 403)):
            req = urllib.request.Request(f"{srv.url}config.json", headers={"Host": host})
            try:
                with urllib.request.urlopen(req, timeout=10) as r:
                    got = r.status
            except urllib.error.HTTPError as e:
                got = e.code
            assert got == code, host


@needs_three
def test_cli_view_serves_until_interrupted(small, monkeypatch, capsys):
    _, path = small

    def interrupt(self, *a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(view.http.server.ThreadingHTTPServer, "serve_forever", interrupt)
    assert main(["view", str(path), "--port", "0", "--no-browser", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["url"].startswith("http://127.0.0.1:") and report["clips"] == [
        "walk", "run", "idle"]


def test_cli_view_errors(small, tmp_path, capsys):
    an, path = small
    seq = aj.write(aj.generate(an, n_frames=20), tmp_path / "seq.glb")
    assert main(["view", str(seq), "--no-browser"]) == 1
    assert "analysis" in capsys.readouterr().err
    assert main(["view", str(path), "--no-browser", "--three-dir", str(tmp_path)]) == 1
    assert "npm install" in capsys.readouterr().err


# -- the page in headless Chromium ------------------------------------------------------

TIMES = (0.5, 2.25, 4.1, 7.77, 9.9)


def reference_influences(an, block, times, **kw):
    """Python reference: aj.generate weights, linear between output frames, glTF remap."""
    fps = float(an.frame_rate)
    seq = aj.generate(an, n_frames=int(max(times) * fps) + 3, **kw)
    w = seq.weights.astype(np.float64)
    offset = np.asarray(block["weightRemap"]["offset"], np.float64)
    scale = np.asarray(block["weightRemap"]["scale"], np.float64)
    out = []
    for t in times:
        pos = t * fps
        i = int(np.floor(pos))
        f = pos - i
        out.append(((1 - f) * w[i] + f * w[i + 1] - offset) / scale)
    return np.array(out), seq


def block_of(path: Path) -> dict:
    raw = path.read_bytes()
    n = int.from_bytes(raw[12:16], "little")
    return next(nd["extras"]["assetjump"] for nd in json.loads(raw[20:20 + n])["nodes"]
            if "assetjump" in nd.get("extras", {}))


def run_page(url: str, shot: Path) -> dict:
    proc = subprocess.run([NODE, str(JS / "three_check.mjs"), url, str(shot)],
                          capture_output=True, text=True, timeout=240, check=False)
    assert proc.returncode == 0, proc.stderr[-3000:]
    result = json.loads(proc.stdout)
    assert result["ok"], result
    return result


def png_pixels(path: Path) -> np.ndarray:
    import OpenImageIO as oiio

    return np.asarray(oiio.ImageBuf(str(path)).get_pixels(oiio.UINT8))


@needs_browser
@pytest.mark.parametrize("query,kw", [
    ("seed=3&tick=60", {"seed": 3}),
    # few renders keep the second run short
    ("seed=11&tick=10&schedule=Survey:60,Run:90,Walk&blend=auto&mode=freeze",
     {"seed": 11, "schedule": "Survey:60,Run:90,Walk", "blend": "auto",
      "blend_mode": "freeze"}),
], ids=["free", "schedule-freeze-auto"])
def test_viewer_plays_fox_like_python(fox, tmp_path, query, kw):
    an, path = fox
    expected, seq = reference_influences(an, block_of(path), TIMES, **kw)
    shot = tmp_path / "shot.png"
    with Served(path) as srv:
        url = (f"{srv.url}?clock=fixed&duration=10&size=320x240&panel=0&{query}"
               f"&samples={','.join(map(str, TIMES))}")
        result = run_page(url, shot)
    got = result["samples"]
    assert [s["t"] for s in got] == list(TIMES)
    np.testing.assert_allclose(np.array([s["influences"] for s in got]), expected, atol=1e-5,
                               rtol=0)
    fps = an.frame_rate
    for s, t in zip(got, TIMES):
        i = int(np.floor(t * fps))
        assert s["frame"] == i and s["sourceFrame"] == int(seq.source_frames[i])
    tick = int(query.split("tick=")[1].split("&")[0])
    on_grid = {k / tick for k in range(10 * tick + 1)}  # the page's ticks, same division
    assert result["steps"] == 10 * tick + 1 + sum(1 for t in TIMES if t not in on_grid)
    assert result["jumps"] > 5 and "fps" in result["stats"]
    px = png_pixels(shot)[..., :3].astype(np.float64)
    assert px.shape[:2] == (240, 320)
    background = np.array([0x1D, 0x1F, 0x22], np.float64)
    lit = np.abs(px - background).sum(-1) > 40
    assert px.std() > 5 and lit.mean() > 0.02, "screenshot is blank"


@needs_browser
def test_viewer_controls_drive_the_player(fox):
    an, path = fox
    n_loop = int(an.loop_table.lengths[len(an.loop_table) // 2])
    with Served(path) as srv:
        proc = subprocess.run([NODE, str(JS / "viewer_ui.mjs"), srv.url, str(n_loop)],
                              capture_output=True, text=True, timeout=240, check=False)
    assert proc.returncode == 0, proc.stderr[-3000:]
    r = json.loads(proc.stdout)
    assert r["ok"], r
    assert r["logs"] == []
    assert r["clips"] == ["", "Survey", "Walk", "Run"]
    assert r["steered"]["clip"] == "Run" and r["steered"]["options"]["steering"] == "Run"
    assert r["blend"]["options"]["blend"] == "auto"
    assert r["blend"]["options"]["blendMode"] == "freeze"
    assert r["reseeded"]["options"]["seed"] == 12345 and r["reseeded"]["frame"] < 30
    assert "nosuchclip" in r["error"]
    # the bad schedule was refused before touching play: still steering, same seed
    assert r["afterError"]["options"]["steering"] == "Run"
    assert r["afterError"]["options"]["schedule"] is None
    assert r["afterError"]["time"] > r["reseeded"]["time"]
    assert r["stats"].startswith("fps") and "output frame" in r["stats"]
    assert r["loop"] == n_loop and f"loop         {n_loop} frames" in r["loopStats"]
    assert r["endless"] == 0


def test_busy_port_is_a_clear_error(small):
    import socket

    from assetjump.errors import AssetJumpError

    _, path = small
    if not HAVE_THREE:
        pytest.skip("needs tests/js/node_modules (npm ci --prefix tests/js)")
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        with pytest.raises(AssetJumpError, match=rf"127\.0\.0\.1:{port}.*--port"):
            view.make_server(path, port)


def _between(text: str, start: str, end: str) -> str:
    a = text.index(start) + len(start)
    return text[a : text.index(end, a)].strip("\n")


def test_snippet_page_holds_the_readme_snippet_verbatim():
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    block = next(b for b in readme.split("```js\n")[1:] if "createPlayer" in b)
    page = (JS / "snippet_page.html").read_text(encoding="utf-8")
    assert _between(page, "// --- README snippet ---", "// --- end of snippet ---") == \
        block.split("```", 1)[0].strip("\n")


@needs_browser
def test_readme_snippet_plays(fox, tmp_path):
    import functools
    import http.server

    _, path = fox
    routes = {"/snippet_page.html": JS / "snippet_page.html",
              "/player.js": ROOT / "assetjump" / "web" / "player.js",
              "/walk.jump.glb": path}

    class Handler(http.server.SimpleHTTPRequestHandler):
        extensions_map = {**http.server.SimpleHTTPRequestHandler.extensions_map,  # noqa: RUF012
                          ".js": "text/javascript", ".glb": "model/gltf-binary"}

        def translate_path(self, p: str) -> str:
            p = p.split("?", 1)[0]
            if p.startswith("/three/"):
                return str(THREE / p[len("/three/"):])
            return str(routes.get(p, tmp_path / "missing"))

        def log_message(self, *args):
            pass

    httpd = http.server.ThreadingHTTPServer(("127.0.0.1", 0),
                                            functools.partial(Handler, directory=str(tmp_path)))
    thread = threading.Thread(target=httpd.serve_forever, daemon=True)
    thread.start()
    try:
        url = f"http://127.0.0.1:{httpd.server_address[1]}/snippet_page.html"
        result = run_page(url, tmp_path / "snippet.png")
    finally:
        httpd.shutdown()
        httpd.server_close()
    st = result["state"]
    assert st["frame"] > 20 and st["jumps"] > 0, st
    assert st["clip"] == "Run", st  # steered within two seconds
    assert result["now"] != result["first"]
    assert all(0 <= v <= 1 for v in result["now"])


@needs_browser
@pytest.mark.parametrize("key,suffix,n_meshes", [("truck", ".glb", 2),
                                                 ("morphstress", ".gltf", 2)])
def test_viewer_plays_every_part_with_its_texture(key, suffix, n_meshes, tmp_path):
    # a whole asset: every part mesh (two wheel nodes; two primitives of one mesh) gets the
    # same influences, in the asset's textured materials (PNGs served from beside a .gltf)
    from conftest import data_file
    from test_gltf_asset import ASSETS

    anim = aj.read(data_file(*ASSETS[key]))
    an = aj.analyze(anim, n_components=6, n_velocity_components=2)
    path = aj.write(an, tmp_path / f"{key}.jump{suffix}")
    times = (0.25, 0.6, 1.1)
    expected, _ = reference_influences(an, block_of_any(path), times, seed=2)
    with Served(path) as srv:
        assert srv.summary["parts"] == n_meshes
        url = (f"{srv.url}?clock=fixed&duration=1.2&tick=10&size=320x240&panel=0&seed=2"
               f"&samples={','.join(map(str, times))}")
        result = run_page(url, tmp_path / "shot.png")
    assert result["meshes"] == n_meshes and result["textured"] == n_meshes
    for s, want in zip(result["samples"], expected):
        assert len(s["parts"]) == n_meshes
        for got in s["parts"]:
            np.testing.assert_allclose(got, want, atol=1e-5, rtol=0)


def block_of_any(path: Path) -> dict:
    from assetjump.formats.gltf import analysis_node
    from assetjump.formats.gltf.accessors import load_document

    found = analysis_node(load_document(path))
    assert found is not None
    return found[2]

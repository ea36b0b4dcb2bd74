"""``assetjump view FILE.glb``: play an analysis asset endlessly in the local browser.

Every part mesh of the asset plays with the same weights, in the asset's own materials and
textures (images of a ``.gltf`` are served from beside it).

Serves, on 127.0.0.1 only, the viewer page (``assetjump/web``), the asset and three.js from
an installed npm package (never a CDN: it works offline). three.js is looked up in
``--three-dir``, ``$ASSETJUMP_THREE_DIR``, ``tests/js/node_modules`` of a source checkout,
and ``node_modules`` next to the package or in the current folder.
"""

from __future__ import annotations

import argparse
import functools
import http.server
import json
import logging
import os
import threading
import urllib.parse
from pathlib import Path
from typing import Any

from ..errors import AssetJumpError, MissingDependencyError, ReadError

HELP = "play an analysis glTF/GLB endlessly in the browser (local server, three.js from npm)"

log = logging.getLogger("assetjump.cli.view")

WEB_DIR = Path(__file__).resolve().parents[1] / "web"
WEB_FILES = ("index.html", "viewer.js", "player.js")
_TYPES = {".html": "text/html; charset=utf-8", ".js": "text/javascript; charset=utf-8",
          ".mjs": "text/javascript; charset=utf-8", ".json": "application/json",
          ".glb": "model/gltf-binary", ".gltf": "model/gltf+json",
          ".bin": "application/octet-stream", ".png": "image/png", ".jpg": "image/jpeg",
          ".jpeg": "image/jpeg", ".ktx2": "image/ktx2", ".webp": "image/webp",
          ".wasm": "application/wasm"}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("file", help="analysis asset written by `assetjump analyze` (.glb/.gltf)")
    parser.add_argument("--port", type=int, default=8765,
                        help="port on 127.0.0.1 (0: any free port)")
    parser.add_argument("--no-browser", action="store_true",
                        help="only serve; do not open a browser")
    parser.add_argument("--three-dir", metavar="DIR",
                        help="folder holding the npm package three (a node_modules folder or "
                             "the package itself); default: $ASSETJUMP_THREE_DIR, then the "
                             "usual node_modules folders")
    parser.add_argument("--seed", type=int, default=0, help="initial seed of the page")


def _is_three(d: Path) -> bool:
    return (d / "build" / "three.module.js").is_file() and (
        d / "examples" / "jsm" / "loaders" / "GLTFLoader.js").is_file()


def _three_in(d: Path) -> Path | None:
    for cand in (d, d / "three", d / "node_modules" / "three"):
        if _is_three(cand):
            return cand.resolve()
    return None


def find_three(three_dir: str | os.PathLike[str] | None = None) -> Path:
    """The folder of the npm package ``three`` (with ``build/three.module.js``).

    Parameters
    ----------
    three_dir : path, optional
        A folder to use instead of the search (a ``node_modules`` folder or the package).

    Raises
    ------
    MissingDependencyError
        three.js is not installed where looked; the message gives the npm command.
    """
    explicit = [("--three-dir", three_dir), ("ASSETJUMP_THREE_DIR",
                                             os.environ.get("ASSETJUMP_THREE_DIR"))]
    for what, value in explicit:
        if value:
            got = _three_in(Path(value).expanduser())
            if got is None:
                raise MissingDependencyError(
                    f"{what}={value}: no three.js package there (need build/three.module.js); "
                    f"install it with: npm install --prefix {value} three")
            return got
    pkg = Path(__file__).resolve().parents[1]
    looked = [pkg.parent / "tests" / "js" / "node_modules", pkg.parent / "node_modules",
              pkg / "node_modules", Path.cwd() / "node_modules"]
    for d in looked:
        got = _three_in(d)
        if got is not None:
            return got
    raise MissingDependencyError(
        "three.js not found (looked in " + ", ".join(str(d) for d in looked) + "); install it "
        "with: npm install --prefix ~/.assetjump three, then pass --three-dir "
        "~/.assetjump/node_modules or set ASSETJUMP_THREE_DIR")


def analysis_summary(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Name, frames, clips and components of the analysis block in a glTF/GLB.

    Raises
    ------
    ReadError
        Missing file, not glTF, or no ``node.extras.assetjump`` analysis block (for example
        a generated sequence, which plays in any glTF viewer instead).
    """
    p = Path(path)
    if not p.is_file():
        raise ReadError("no such file", p)
    if p.suffix.lower() not in (".glb", ".gltf"):
        raise ReadError("the viewer plays glTF analysis assets (.glb/.gltf); write one with "
                        "`assetjump analyze IN -o OUT.glb`", p)
    from ..formats.gltf import analysis_node
    from ..formats.gltf.accessors import load_document

    doc = load_document(p)  # the reader's container parser: bounds, version, chunks
    found = analysis_node(doc)
    if found is not None:
        block = found[2]
        return {"name": block.get("name", p.stem), "frames": block.get("nFrames"),
                "frameRate": block.get("frameRate"), "components": block.get("nComponents"),
                "clips": [c.get("name") for c in block.get("clips") or []],
                # part meshes of a whole asset, all played by the same weights
                "parts": len(block.get("partMeshes") or []) or 1,
                "files": _referenced_files(doc.json)}
    raise ReadError("no node with an assetjump analysis in extras.assetjump (the viewer needs "
                    "an analysis asset from `assetjump analyze ... -o OUT.glb`)", p)


def _referenced_files(doc: dict[str, Any]) -> list[str]:
    """Relative file URIs of a glTF's buffers and images (what a loader fetches beside it)."""
    out = []
    for key in ("buffers", "images"):
        for item in doc.get(key) or []:
            uri = item.get("uri") if isinstance(item, dict) else None
            if isinstance(uri, str) and uri and not uri.startswith("data:") and ":" not in uri:
                out.append(urllib.parse.unquote(uri))
    return out


class _Handler(http.server.BaseHTTPRequestHandler):
    """GET-only, allow-listed routes: the page, three.js, the asset and the files it names.

    Requests must name this server in ``Host`` (127.0.0.1 or localhost with our port), so a
    web page that rebinds its DNS name to 127.0.0.1 cannot read through the server.
    """

    server_version = "assetjump-view"

    def __init__(self, *args: Any, asset: Path, three: Path, config: dict[str, Any],
                 allowed: frozenset[Path], **kwargs: Any) -> None:
        self.asset = asset
        self.allowed = allowed
        self.three = three
        self.config = config
        super().__init__(*args, **kwargs)

    def log_message(self, format: str, *args: Any) -> None:
        log.debug("%s %s", self.address_string(), format % args)

    def _send(self, code: int, body: bytes, ctype: str) -> None:
        self.send_response(code)
        self.send_header("Content-Type", ctype)
        self.send_header("Content-Length", str(len(body)))
        self.send_header("Cache-Control", "no-store")
        self.send_header("X-Content-Type-Options", "nosniff")
        self.end_headers()
        if self.command != "HEAD":
            self.wfile.write(body)

    def _file(self, path: Path) -> None:
        try:
            body = path.read_bytes()
        except OSError:
            self._send(404, b"not found\n", "text/plain")
            return
        self._send(200, body, _TYPES.get(path.suffix.lower(), "application/octet-stream"))

    @staticmethod
    def _inside(root: Path, rel: str) -> Path | None:
        target = (root / rel).resolve()
        try:
            target.relative_to(root)
        except ValueError:
            return None
        return target if target.is_file() else None

    def do_HEAD(self) -> None:
        self.do_GET()

    def do_GET(self) -> None:
        route = urllib.parse.unquote(urllib.parse.urlsplit(self.path).path)
        port = self.server.server_address[1]  # type: ignore[index]
        if self.headers.get("Host", "") not in (f"127.0.0.1:{port}", f"localhost:{port}"):
            self._send(403, b"forbidden host\n", "text/plain")
        elif route in ("/", "/index.html"):
            self._file(WEB_DIR / "index.html")
        elif route.lstrip("/") in WEB_FILES:
            self._file(WEB_DIR / route.lstrip("/"))
        elif route == "/favicon.ico":
            self._send(204, b"", "image/x-icon")
        elif route == "/config.json":
            self._send(200, json.dumps(self.config).encode(), "application/json")
        elif route.startswith("/asset/"):
            # the asset and the files it references (external buffers/images of a .gltf)
            hit = self._inside(self.asset.parent, route[len("/asset/"):])
            if hit is not None and hit in self.allowed:
                self._file(hit)
            else:
                self._send(404, b"not found\n", "text/plain")
        elif route.startswith("/three/"):
            hit = self._inside(self.three, route[len("/three/"):])
            self._file(hit) if hit else self._send(404, b"not found\n", "text/plain")
        else:
            self._send(404, b"not found\n", "text/plain")


def make_server(path: str | os.PathLike[str], port: int = 0,
                three_dir: str | os.PathLike[str] | None = None, seed: int = 0
                ) -> tuple[http.server.ThreadingHTTPServer, str, dict[str, Any]]:
    """A viewer server for ``path`` bound to 127.0.0.1 (not yet serving).

    Returns
    -------
    server, url, summary
        Call ``server.serve_forever()`` (``server.shutdown()`` from another thread stops
        it); ``url`` is the page; ``summary`` describes the asset and the three.js used.
    """
    asset = Path(path).resolve()
    summary = analysis_summary(asset)
    three = find_three(three_dir)
    config = {"file": "/asset/" + urllib.parse.quote(asset.name), "name": summary["name"],
              "seed": int(seed)}
    allowed = frozenset([asset, *((asset.parent / f).resolve() for f in summary["files"])])
    handler = functools.partial(_Handler, asset=asset, three=three, config=config,
                                allowed=allowed)
    try:
        httpd = http.server.ThreadingHTTPServer(("127.0.0.1", int(port)), handler)
    except OSError as exc:
        raise AssetJumpError(f"cannot serve on 127.0.0.1:{port} ({exc.strerror or exc}); "
                             f"pick another with --port N (0: any free port)") from None
    httpd.daemon_threads = True
    url = f"http://127.0.0.1:{httpd.server_address[1]}/"
    return httpd, url, {**summary, "file": str(asset), "three": str(three), "url": url}


def run(args: argparse.Namespace) -> int:
    from ._main import emit

    httpd, url, summary = make_server(args.file, args.port, args.three_dir, args.seed)
    clips = ", ".join(summary["clips"]) or "-"
    emit(args, summary, f"{summary['name']}: {summary['frames']} frames, "
                        f"{summary['parts']} part(s), clips {clips}\n"
                        f"viewer: {url}   (Ctrl-C stops)")
    if not args.no_browser:
        import webbrowser

        threading.Timer(0.3, webbrowser.open, args=(url,)).start()
    try:
        httpd.serve_forever()
    except KeyboardInterrupt:
        pass
    finally:
        httpd.server_close()
    return 0

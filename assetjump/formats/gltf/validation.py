"""Validation: the Khronos glTF validator (Node) and assetjump's own rules for the extras block."""

from __future__ import annotations

import json
import logging
import os
import shutil
import subprocess
from collections.abc import Sequence as SequenceABC
from pathlib import Path
from typing import Any

from ...errors import AssetJumpError, ReadError
from .accessors import Document, load_document
from .extras import SCHEMA_NAME
from .reading import _extras_block

log = logging.getLogger("assetjump.formats.gltf")


def schema_path() -> Path:
    """The JSON Schema of the ``node.extras.assetjump`` block."""
    return Path(__file__).resolve().parents[2] / "schemas" / "gltf" / SCHEMA_NAME


def _tools_dir() -> Path | None:
    env = os.environ.get("ASSETJUMP_GLTF_TOOLS")
    cands = [Path(env)] if env else []
    cands.append(Path(__file__).resolve().parents[3] / "tests" / "js")
    for c in cands:
        if (c / "validate.mjs").is_file() and (c / "node_modules" / "gltf-validator").is_dir():
            return c
    return None


def khronos_validate(path: Path) -> list[dict[str, Any]] | None:
    """Messages of the Khronos validator (errors and warnings), or None when unavailable.

    Runs ``validate.mjs`` with node from ``$ASSETJUMP_GLTF_TOOLS`` or the source tree's
    ``tests/js`` (with ``npm ci`` done there).
    """
    out = khronos_validate_many([path])
    return None if out is None else out[0]


def khronos_validate_many(paths: SequenceABC[Path]) -> list[list[dict[str, Any]]] | None:
    """:func:`khronos_validate` for several files with one node process."""
    node = shutil.which("node")
    tools = _tools_dir()
    if node is None or tools is None:
        return None
    try:
        proc = subprocess.run([node, str(tools / "validate.mjs"), *map(str, paths)],
                              capture_output=True, text=True, timeout=300, check=False)
    except (OSError, subprocess.TimeoutExpired) as exc:
        return [[{"severity": "error", "code": "VALIDATOR_FAILED",
                  "message": f"could not run the Khronos validator: {exc}"}] for _ in paths]
    try:
        reports = json.loads(proc.stdout)
        if not isinstance(reports, list) or len(reports) != len(paths):
            raise ValueError("one report per file expected")
    except ValueError:
        return [[{"severity": "error", "code": "VALIDATOR_FAILED",
                  "message": f"Khronos validator failed: {proc.stderr.strip()[:500]}"}]
                for _ in paths]
    result = []
    for report in reports:
        out = []
        issues = report.get("issues", {}) if isinstance(report, dict) else {}
        for m in issues.get("messages", []):
            sev = {0: "error", 1: "warning"}.get(m.get("severity"))
            if sev is not None:
                where = f" at {m['pointer']}" if m.get("pointer") else ""
                out.append({"severity": sev, "code": str(m.get("code")),
                            "message": f"{m.get('message')}{where}"})
        result.append(out)
    return result


def extras_messages(path: Path) -> list[dict[str, Any]]:
    """Check every ``node.extras.assetjump`` block against the schema and the mesh."""
    out: list[dict[str, Any]] = []

    def err(code: str, msg: str) -> None:
        out.append({"severity": "error", "code": code, "message": msg})

    try:
        doc = load_document(path)
    except ReadError as exc:
        return [{"severity": "error", "code": "ASSETJUMP_UNREADABLE", "message": exc.message}]
    try:
        import jsonschema
    except ImportError:  # jsonschema is a test extra; the consistency checks still run
        jsonschema = None
        out.append({"severity": "warning", "code": "ASSETJUMP_SCHEMA_SKIPPED",
                    "message": "jsonschema is not installed; extras not checked against the "
                               "schema"})
    schema = json.loads(schema_path().read_text(encoding="utf-8"))
    for i, node in enumerate(doc.array("nodes")):
        block = _extras_block(doc, node) if isinstance(node, dict) else None
        if block is None:
            continue
        where = f"/nodes/{i}/extras/assetjump"
        if jsonschema is not None:
            validator = jsonschema.Draft202012Validator(schema)
            for e in sorted(validator.iter_errors(block), key=lambda e: list(e.path)):
                loc = "/".join(str(x) for x in e.path)
                err("ASSETJUMP_SCHEMA", f"{where}/{loc}: {e.message}")
        try:
            _consistency(doc, node, block, where, err)
        except (ReadError, KeyError, TypeError, ValueError) as exc:
            err("ASSETJUMP_INCONSISTENT", f"{where}: {exc}")
    return out


def _consistency(doc: Document, node: dict[str, Any], b: dict[str, Any], where: str,
                 err: Any) -> None:
    if "mesh" not in node:
        err("ASSETJUMP_NO_MESH", f"{where}: the node has no mesh")
        return
    mesh = doc.item("meshes", node["mesh"])
    prims = mesh.get("primitives", [])
    n_targets = len(prims[0].get("targets", [])) if prims else 0
    kind = b.get("kind")
    if kind == "analysis":
        l, c = int(b["nFrames"]), int(b["nComponents"])
        if n_targets < c:
            err("ASSETJUMP_TARGETS", f"{where}: {c} components but {n_targets} morph targets")
        if int(b.get("formatVersion", 0)) >= 3:
            _binary_counts(doc, b, where, err)
        else:
            if len(b["weights"]) != l or any(len(r) != c for r in b["weights"]):
                err("ASSETJUMP_WEIGHTS", f"{where}/weights: expected {l} rows of {c}")
            jm = b["jumpMap"]
            if jm["shape"] != [l, l] or len(jm["indptr"]) != l + 1 or \
                    len(jm["indices"]) != len(jm["data"]) or \
                    jm["indptr"][-1] != len(jm["data"]):
                err("ASSETJUMP_JUMPMAP", f"{where}/jumpMap: not a {l}x{l} CSR matrix")
            elif jm["indices"] and (min(jm["indices"]) < 0 or max(jm["indices"]) >= l):
                err("ASSETJUMP_JUMPMAP", f"{where}/jumpMap: column index out of range")
            lt = b["loopTable"]
            if len(lt["jumpOffsets"]) != len(lt["lengths"]) + 1 or \
                    lt["jumpOffsets"][-1] != len(lt["jumps"]):
                err("ASSETJUMP_LOOPS", f"{where}/loopTable: offsets do not match jumps")
            if len(b["times"]) != l:
                err("ASSETJUMP_TIMES", f"{where}/times: expected {l} values")
        for clip in b["clips"]:
            if not 0 <= clip["start"] < clip["stop"] <= l:
                err("ASSETJUMP_CLIPS", f"{where}/clips: {clip['name']!r} outside [0, {l})")
        from .. import read_analysis as facade_read_analysis  # with the row-sum check

        try:  # what synthesis needs (rows sum to 1, finite values, playable loops)
            facade_read_analysis(doc.path)
        except AssetJumpError as exc:
            err("ASSETJUMP_ANALYSIS", f"{where}: {exc.message}")
    if "weightRemap" in b:
        c = int(b.get("nComponents", 0))
        if len(b["weightRemap"]["offset"]) != c or len(b["weightRemap"]["scale"]) != c:
            err("ASSETJUMP_REMAP", f"{where}/weightRemap: expected {c} offsets and scales")
        elif any(s == 0 for s in b["weightRemap"]["scale"]):
            err("ASSETJUMP_REMAP", f"{where}/weightRemap: zero scale")
    for key, idx in (b.get("accessors") or {}).items():
        if idx is None:  # an empty array (format version 3)
            continue
        try:
            doc.accessor_info(idx)
        except ReadError as exc:
            err("ASSETJUMP_ACCESSOR", f"{where}/accessors/{key}: {exc.message}")


def _binary_counts(doc: Document, b: dict[str, Any], where: str, err: Any) -> None:
    """Element counts of a version-3 block's accessors against its sizes."""
    from .extras import data_accessors, stored_accessor

    l, c = int(b["nFrames"]), int(b["nComponents"])
    nnz, loops = int(b["jumpMap"]["nnz"]), int(b["loopTable"]["count"])
    want = {"weights": l * c, "times": l, "jumpMap.indptr": l + 1, "jumpMap.indices": nnz,
            "jumpMap.data": nnz, "jumpMap.costs": nnz, "loopTable.lengths": loops,
            "loopTable.costs": loops, "loopTable.jumpOffsets": loops + 1}
    code = {"weights": "ASSETJUMP_WEIGHTS", "times": "ASSETJUMP_TIMES",
            "jumpMap": "ASSETJUMP_JUMPMAP", "loopTable": "ASSETJUMP_LOOPS"}
    if "timesStart" in b:  # regular times: no accessor
        del want["times"]
    named = data_accessors(doc)
    for key, n in want.items():
        index = stored_accessor(b, key, named)
        count = 0 if index is None else int(doc.accessor_info(index)[1])  # VEC2 for float64
        if count != n:
            err(code[key.split(".")[0]], f"{where}/accessors/{key}: {count} values, expected {n}")


def validate(path: str | os.PathLike[str], **options: Any) -> list[dict[str, Any]]:
    """Validate a glTF file: Khronos validator (when available) plus the extras checks.

    Returns
    -------
    list of dict
        ``{"severity": "error" | "warning", "code", "message"}``. When node or the
        validator package is missing, one warning ``KHRONOS_VALIDATOR_UNAVAILABLE`` says so.
    """
    p = Path(path)
    out = khronos_validate(p)
    if out is None:
        out = [{"severity": "warning", "code": "KHRONOS_VALIDATOR_UNAVAILABLE",
                "message": "node or the npm package gltf-validator is not available "
                           "(run 'npm ci --prefix tests/js' or set ASSETJUMP_GLTF_TOOLS)"}]
    return out + extras_messages(p)

"""Build the hostile-input corpus: broken and malicious files made from valid ones.

Every case starts from a valid file -- a tiny glTF built here byte by byte, an asset that
assetjump itself writes from a synthetic animation or a hand-built analysis, or one of the
real assets in ``../shared/data`` -- and breaks exactly one thing. Each case names the
error it must produce: the exception class (an :class:`assetjump.AssetJumpError`
subclass) and a substring of its message, so a test can tell "refused for the right
reason" from "crashed somewhere else".

Usage::

    python tests/corpus/make_corpus.py OUT_DIR        # write the files + manifest.json
    python tests/corpus/make_corpus.py --manifest     # rewrite tests/corpus/manifest.json

The tests build the corpus into their tmp dir (the repository holds only this script and
the manifest, which the tests compare against the script's case list).
"""

from __future__ import annotations

import base64
import copy
import json
import re
import shutil
import struct
import sys
import zipfile
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

HERE = Path(__file__).resolve().parent
MANIFEST = HERE / "manifest.json"
DATA = HERE.parents[1] / ".." / "shared" / "data"

Json = dict[str, Any]


@dataclass(frozen=True)
class Case:
    """One corpus entry.

    Attributes
    ----------
    name : str
        Unique id (also the file stem).
    file : str
        Path of the file to read, relative to the corpus folder.
    api : {"read", "read_analysis"}
        Which facade function must refuse it.
    error : str
        Name of the exception class in :mod:`assetjump.errors`.
    match : str
        Case-insensitive substring of the error message.
    tags : tuple of str
        ``"huge"``: the file claims far more data than it holds (memory is checked);
        ``"data"``: made from a real asset in ../shared/data (absent -> not built);
        ``"wrong_kind"``: a valid animation handed to ``read_analysis`` (validate passes it).
    """

    name: str
    file: str
    api: str
    error: str
    match: str
    tags: tuple[str, ...] = field(default=())


# ======================================================================================
# a tiny glTF builder (independent of assetjump's writer)
# ======================================================================================
class Gltf:
    """A glTF document and its one binary buffer, built from numpy arrays."""

    def __init__(self) -> None:
        self.doc: Json = {"asset": {"version": "2.0", "generator": "assetjump corpus"},
                          "scene": 0, "scenes": [{"nodes": []}], "nodes": [], "meshes": [],
                          "accessors": [], "bufferViews": [], "buffers": [{"byteLength": 0}]}
        self.bin = bytearray()

    def view(self, data: bytes) -> int:
        self.bin += b"\0" * (-len(self.bin) % 4)
        self.doc["bufferViews"].append({"buffer": 0, "byteOffset": len(self.bin),
                                        "byteLength": len(data)})
        self.bin += data
        self.doc["buffers"][0]["byteLength"] = len(self.bin)
        return len(self.doc["bufferViews"]) - 1

    def accessor(self, a: Any, ctype: int, atype: str, bounds: bool = False) -> int:
        arr = np.asarray(a)
        dt = {5121: "<u1", 5123: "<u2", 5125: "<u4", 5126: "<f4"}[ctype]
        arr = arr.astype(dt)
        count = arr.shape[0]
        acc: Json = {"bufferView": self.view(arr.tobytes()), "componentType": ctype,
                     "count": count, "type": atype}
        if bounds:
            flat = arr.reshape(count, -1).astype(np.float64)
            acc["min"] = flat.min(axis=0).tolist()
            acc["max"] = flat.max(axis=0).tolist()
        self.doc["accessors"].append(acc)
        return len(self.doc["accessors"]) - 1


QUAD = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], np.float32)
QUAD_TRIS = np.array([0, 1, 2, 0, 2, 3])
KEYS = np.arange(5) / 30.0


def morph_base(two_primitives: bool = False) -> tuple[Json, bytes]:
    """A quad with two morph targets (the second sparse) and a weights animation."""
    g = Gltf()
    pos = g.accessor(QUAD, 5126, "VEC3", bounds=True)
    nrm = g.accessor(np.tile([0.0, 0.0, 1.0], (4, 1)), 5126, "VEC3")
    idx = g.accessor(QUAD_TRIS, 5123, "SCALAR")
    t0 = g.accessor(np.tile([0.0, 0.0, 0.5], (4, 1)), 5126, "VEC3", bounds=True)
    sp_idx = g.view(np.array([1, 3], np.uint8).tobytes())
    sp_val = g.view(np.array([[0, 0.25, 0], [0, 0.25, 0]], np.float32).tobytes())
    g.doc["accessors"].append({
        "componentType": 5126, "count": 4, "type": "VEC3",
        "min": [0.0, 0.0, 0.0], "max": [0.0, 0.25, 0.0],
        "sparse": {"count": 2, "indices": {"bufferView": sp_idx, "componentType": 5121},
                   "values": {"bufferView": sp_val}}})
    t1 = len(g.doc["accessors"]) - 1
    times = g.accessor(KEYS, 5126, "SCALAR", bounds=True)
    w = np.stack([np.linspace(0, 1, 5), np.linspace(1, 0, 5)], axis=1)
    out = g.accessor(w.reshape(-1), 5126, "SCALAR")
    prim = {"attributes": {"POSITION": pos, "NORMAL": nrm}, "indices": idx, "mode": 4,
            "targets": [{"POSITION": t0}, {"POSITION": t1}]}
    prims = [prim, copy.deepcopy(prim)] if two_primitives else [prim]
    g.doc["meshes"].append({"name": "quad", "primitives": prims, "weights": [0.0, 0.0]})
    g.doc["nodes"].append({"name": "quad", "mesh": 0})
    g.doc["scenes"][0]["nodes"] = [0]
    g.doc["animations"] = [{"name": "morph", "samplers": [
        {"input": times, "output": out, "interpolation": "LINEAR"}],
        "channels": [{"sampler": 0, "target": {"node": 0, "path": "weights"}}]}]
    return g.doc, bytes(g.bin)


def _mat4_cols(m: np.ndarray) -> np.ndarray:
    return np.asarray(m, np.float32).T.reshape(-1)  # glTF stores column-major


def skin_base() -> tuple[Json, bytes]:
    """A quad skinned to two joints; the child joint rotates over five keys."""
    g = Gltf()
    pos = g.accessor(QUAD, 5126, "VEC3", bounds=True)
    joints = g.accessor(np.tile([0, 1, 0, 0], (4, 1)), 5121, "VEC4")
    weights = g.accessor([[1, 0, 0, 0], [1, 0, 0, 0], [0, 1, 0, 0], [0, 1, 0, 0]], 5126, "VEC4")
    idx = g.accessor(QUAD_TRIS, 5123, "SCALAR")
    child = np.eye(4)
    child[1, 3] = -0.5  # inverse of the child joint's bind translation (0, 0.5, 0)
    ibm = g.accessor(np.stack([_mat4_cols(np.eye(4)), _mat4_cols(child)]), 5126, "MAT4")
    times = g.accessor(KEYS, 5126, "SCALAR", bounds=True)
    ang = np.linspace(0, 0.6, 5)
    quats = np.stack([np.sin(ang / 2), 0 * ang, 0 * ang, np.cos(ang / 2)], axis=1)
    rot = g.accessor(quats, 5126, "VEC4")
    g.doc["meshes"].append({"name": "bend", "primitives": [{
        "attributes": {"POSITION": pos, "JOINTS_0": joints, "WEIGHTS_0": weights},
        "indices": idx, "mode": 4}]})
    g.doc["nodes"] = [{"name": "bend", "mesh": 0, "skin": 0},
                      {"name": "root", "children": [2]},
                      {"name": "tip", "translation": [0.0, 0.5, 0.0]}]
    g.doc["skins"] = [{"joints": [1, 2], "inverseBindMatrices": ibm, "skeleton": 1}]
    g.doc["scenes"][0]["nodes"] = [0, 1]
    g.doc["animations"] = [{"name": "bend", "samplers": [
        {"input": times, "output": rot, "interpolation": "LINEAR"}],
        "channels": [{"sampler": 0, "target": {"node": 2, "path": "rotation"}}]}]
    return g.doc, bytes(g.bin)


def glb_bytes(doc: Json, binary: bytes | None) -> bytes:
    """A GLB container: 12-byte header, JSON chunk, optional BIN chunk (4-byte padded)."""
    text = json.dumps(doc, separators=(",", ":")).encode()
    text += b" " * (-len(text) % 4)
    chunks = struct.pack("<II", len(text), 0x4E4F534A) + text
    if binary is not None:
        b = binary + b"\0" * (-len(binary) % 4)
        chunks += struct.pack("<II", len(b), 0x004E4942) + b
    return struct.pack("<III", 0x46546C67, 2, 12 + len(chunks)) + chunks


def data_uri(binary: bytes) -> str:
    return "data:application/octet-stream;base64," + base64.b64encode(binary).decode()


def gltf_text(doc: Json, binary: bytes) -> bytes:
    """A .gltf with its buffer embedded as a data URI."""
    d = copy.deepcopy(doc)
    d["buffers"][0]["uri"] = data_uri(binary)
    return json.dumps(d).encode()


# ======================================================================================
# glTF cases: (name, base, mutate(doc, bin) -> (doc, bin) | bytes, match[, tags])
# ======================================================================================
Mut = Callable[[Json, bytearray], Any]


def _acc(doc: Json, i: int) -> Json:
    return doc["accessors"][i]


def _set(path: str, value: Any) -> Mut:
    """Mutation setting ``doc[path]`` (dotted, integers index lists)."""
    def mut(doc: Json, _b: bytearray) -> None:
        keys = [int(k) if k.lstrip("-").isdigit() else k for k in path.split(".")]
        target: Any = doc
        for k in keys[:-1]:
            target = target[k]
        target[keys[-1]] = value
    return mut


def _del(path: str) -> Mut:
    def mut(doc: Json, _b: bytearray) -> None:
        keys = [int(k) if k.isdigit() else k for k in path.split(".")]
        target: Any = doc
        for k in keys[:-1]:
            target = target[k]
        del target[keys[-1]]
    return mut


def _write_floats(acc_index: int, values: Any) -> Mut:
    """Overwrite the stored floats of a (dense) accessor in the binary buffer."""
    def mut(doc: Json, b: bytearray) -> None:
        acc = doc["accessors"][acc_index]
        bv = doc["bufferViews"][acc["bufferView"]]
        start = bv.get("byteOffset", 0) + acc.get("byteOffset", 0)
        data = np.asarray(values, "<f4").tobytes()
        b[start:start + len(data)] = data
    return mut


def _raw(fn: Callable[[bytes], bytes]) -> Mut:
    """Mutation of the final GLB bytes."""
    def mut(doc: Json, b: bytearray) -> bytes:
        return fn(glb_bytes(doc, bytes(b)))
    return mut


def _patch_u32(offset: int, value: int) -> Callable[[bytes], bytes]:
    def fn(raw: bytes) -> bytes:
        out = bytearray(raw)
        struct.pack_into("<I", out, offset, value)
        return bytes(out)
    return fn


def _json_chunk_len(raw: bytes) -> int:
    return int(struct.unpack_from("<I", raw, 12)[0])


def _cut_json(raw: bytes) -> bytes:
    """Cut inside the JSON chunk and fix the header length (chunk then claims too much)."""
    cut = 20 + _json_chunk_len(raw) // 2
    return _patch_u32(8, cut)(raw[:cut])


def _cut_bin(raw: bytes) -> bytes:
    cut = 20 + _json_chunk_len(raw) + 8 + 16
    return _patch_u32(8, cut)(raw[:cut])


def _swap_chunk_types(raw: bytes) -> bytes:
    return _patch_u32(16, 0x004E4942)(raw)


def _bad_utf8_json(raw: bytes) -> bytes:
    out = bytearray(raw)
    out[20:24] = b"\xff\xfe\xfd\xfc"
    return bytes(out)


def _multi(*muts: Mut) -> Mut:
    def mut(doc: Json, b: bytearray) -> Any:
        out = None
        for m in muts:
            out = m(doc, b)
        return out
    return mut


def _cycle(doc: Json, _b: bytearray) -> None:
    doc["nodes"][1]["children"] = [2]
    doc["nodes"][2]["children"] = [1]


def _sparse_indices(values: list[int]) -> Mut:
    def mut(doc: Json, b: bytearray) -> None:
        sp = doc["accessors"][4]["sparse"]
        bv = doc["bufferViews"][sp["indices"]["bufferView"]]
        b[bv["byteOffset"]:bv["byteOffset"] + len(values)] = bytes(values)
    return mut


def _tiny_times_long_span(doc: Json, b: bytearray) -> None:
    _write_floats(5, [0, 1 / 30, 2 / 30, 3 / 30, 1e6])(doc, b)
    doc["accessors"][5]["max"] = [1e6]


def _deep_nesting(doc: Json, b: bytearray) -> bytes:
    return b'{"asset": {"version": "2.0"}, "extras": ' + b"[" * 200_000 + b"]" * 200_000 + b"}"


def _bad_ibm(matrix: np.ndarray) -> Mut:
    def mut(doc: Json, b: bytearray) -> None:
        i = doc["skins"][0]["inverseBindMatrices"]
        _write_floats(i, np.stack([_mat4_cols(np.eye(4)), _mat4_cols(matrix)]))(doc, b)
    return mut


def _index_past_vertices(doc: Json, b: bytearray) -> None:
    """First u16 triangle index -> 60000 (the quad has 4 vertices)."""
    start = doc["bufferViews"][doc["accessors"][2]["bufferView"]]["byteOffset"]
    b[start:start + 2] = struct.pack("<H", 60000)


GLTF_CASES: list[tuple[str, str, Mut, str, tuple[str, ...]]] = [
    # -- GLB container ----------------------------------------------------------------
    ("glb_empty", "morph", _raw(lambda r: b""), "not gltf json", ()),
    ("glb_header_only", "morph", _raw(lambda r: r[:12]), "truncated glb header", ()),
    ("glb_truncated_header", "morph", _raw(lambda r: r[:7]), "truncated glb header", ()),
    ("glb_bad_magic", "morph", _raw(lambda r: b"glTX" + r[4:]), "not glTF JSON", ()),
    ("glb_version_1", "morph", _raw(_patch_u32(4, 1)), "container version 1", ()),
    ("glb_version_3", "morph", _raw(_patch_u32(4, 3)), "container version 3", ()),
    ("glb_length_past_end", "morph", _raw(_patch_u32(8, 1 << 31)), "glb header claims", ()),
    ("glb_length_too_small", "morph", _raw(_patch_u32(8, 4)), "glb header claims", ()),
    ("glb_file_truncated", "morph", _raw(lambda r: r[: len(r) // 2]), "glb header claims", ()),
    ("glb_json_chunk_cut", "morph", _raw(_cut_json), "past the end", ()),
    ("glb_bin_chunk_cut", "morph", _raw(_cut_bin), "past the end", ()),
    ("glb_json_chunk_huge", "morph", _raw(_patch_u32(12, 0xFFFFFFF0)), "past the end",
     ("huge",)),
    ("glb_first_chunk_bin", "morph", _raw(_swap_chunk_types), "first chunk is not json", ()),
    ("glb_json_not_utf8", "morph", _raw(_bad_utf8_json), "not glTF JSON", ()),
    ("glb_no_bin_chunk", "morph", lambda d, b: glb_bytes(d, None), "no glb binary chunk", ()),
    ("glb_bin_shorter_than_buffer", "morph", _set("buffers.0.byteLength", 1 << 20),
     "only", ()),
    # -- JSON -------------------------------------------------------------------------
    ("json_syntax_error", "morph", lambda d, b: gltf_text(d, b)[:-1] + b",}",
     "not glTF JSON", ()),
    ("json_truncated", "morph", lambda d, b: gltf_text(d, b)[:200], "not glTF JSON", ()),
    ("json_top_level_array", "morph", lambda d, b: b"[1, 2, 3]", "top level is not an object",
     ()),
    ("json_deep_nesting", "morph", _deep_nesting, "not glTF JSON", ()),
    ("json_no_asset", "morph", _del("asset"), "unsupported gltf version", ()),
    ("json_version_1", "morph", _set("asset.version", "1.0"), "unsupported gltf version", ()),
    ("json_version_number", "morph", _set("asset.version", 2.0), "unsupported gltf version",
     ()),
    ("json_accessors_not_array", "morph", _set("accessors", {"0": 1}), "expected a json array",
     ()),
    ("json_accessor_not_object", "morph", _set("accessors.0", 7), "expected a json object", ()),
    ("json_utf16", "morph", lambda d, b: gltf_text(d, b).decode().encode("utf-16"),
     "not glTF JSON", ()),
    # -- accessors and buffer views ---------------------------------------------------
    ("accessor_past_buffer_end", "morph", _set("accessors.0.count", 400), "elements need", ()),
    ("accessor_offset_past_view", "morph", _set("accessors.0.byteOffset", 64), "elements need",
     ()),
    ("accessor_offset_misaligned", "morph", _set("accessors.0.byteOffset", 2),
     "not a multiple of the component size", ()),
    ("accessor_count_negative", "morph", _set("accessors.0.count", -4), "count", ()),
    ("accessor_count_zero", "morph", _set("accessors.0.count", 0), "count", ()),
    ("accessor_count_float", "morph", _set("accessors.0.count", 4.5), "count", ()),
    ("accessor_count_huge", "morph", _set("accessors.0.count", 1 << 40), "limit", ("huge",)),
    ("accessor_count_large_no_data", "morph", _set("accessors.0.count", 1 << 22),
     "elements need", ("huge",)),
    ("accessor_bad_component_type", "morph", _set("accessors.0.componentType", 5130),
     "componenttype", ()),
    ("accessor_bad_type", "morph", _set("accessors.0.type", "VEC5"), "type 'VEC5'", ()),
    ("accessor_index_out_of_range", "morph",
     _set("meshes.0.primitives.0.attributes.POSITION", 99), "accessors[99] does not exist",
     ()),
    ("accessor_index_negative", "morph", _set("meshes.0.primitives.0.attributes.POSITION", -1),
     "accessors index", ()),
    ("buffer_view_out_of_range", "morph", _set("accessors.0.bufferView", 1000),
     "bufferviews[1000] does not exist", ()),
    ("buffer_view_past_buffer", "morph", _set("bufferViews.0.byteLength", 1 << 24),
     "exceed buffer", ()),
    ("buffer_view_zero_length", "morph", _set("bufferViews.0.byteLength", 0), "bytelength", ()),
    ("buffer_index_out_of_range", "morph", _set("bufferViews.0.buffer", 3),
     "buffers[3] does not exist", ()),
    ("byte_stride_smaller_than_element", "morph", _set("bufferViews.0.byteStride", 4),
     "smaller than", ()),
    ("byte_stride_not_multiple_of_4", "morph", _set("bufferViews.0.byteStride", 14),
     "multiple of 4", ()),
    ("byte_stride_too_large", "morph", _set("bufferViews.0.byteStride", 256), "bytestride",
     ()),
    ("indices_out_of_range", "morph", _index_past_vertices, "out of range", ()),
    # -- sparse accessors ---------------------------------------------------------------
    ("sparse_index_out_of_range", "morph", _sparse_indices([1, 9]), ">= count", ()),
    ("sparse_indices_not_increasing", "morph", _sparse_indices([3, 1]), "increasing", ()),
    ("sparse_indices_repeated", "morph", _sparse_indices([2, 2]), "increasing", ()),
    ("sparse_count_above_count", "morph", _set("accessors.4.sparse.count", 5),
     "exceeds the accessor count", ()),
    ("sparse_count_huge", "morph", _set("accessors.4.sparse.count", 1 << 34),
     "exceeds the accessor count", ("huge",)),
    ("sparse_indices_float_type", "morph",
     _set("accessors.4.sparse.indices.componentType", 5126), "unsigned integer", ()),
    ("sparse_values_missing_view", "morph", _del("accessors.4.sparse.values.bufferView"),
     "bufferview", ()),
    # -- morph targets and animation samplers -------------------------------------------
    ("morph_target_counts_differ", "morph2",
     lambda d, b: d["meshes"][0]["primitives"][1]["targets"].pop(), "morph targets", ()),
    ("morph_target_wrong_vertex_count", "morph", _set("accessors.3.count", 3),
     "vec3 values", ()),
    ("mesh_weights_wrong_length", "morph", _set("meshes.0.weights", [0.0]), "weights", ()),
    ("weights_output_count_mismatch", "morph", _set("accessors.6.count", 7), "output", ()),
    ("sampler_input_output_mismatch", "morph", _set("accessors.5.count", 3), "output", ()),
    ("cubicspline_output_not_3x", "morph",
     _set("animations.0.samplers.0.interpolation", "CUBICSPLINE"), "output", ()),
    ("sampler_interpolation_unknown", "morph",
     _set("animations.0.samplers.0.interpolation", "BEZIER"), "interpolation", ()),
    ("channel_sampler_out_of_range", "morph", _set("animations.0.channels.0.sampler", 5),
     "sampler", ()),
    ("channel_node_out_of_range", "morph", _set("animations.0.channels.0.target.node", 40),
     "nodes[40]", ()),
    ("times_nan", "morph", _write_floats(5, [0, np.nan, 2 / 30, 3 / 30, 4 / 30]), "finite",
     ()),
    ("times_inf", "morph", _write_floats(5, [0, 1 / 30, 2 / 30, 3 / 30, np.inf]), "finite",
     ()),
    ("times_not_increasing", "morph", _write_floats(5, [0, 2 / 30, 1 / 30, 3 / 30, 4 / 30]),
     "increasing", ()),
    ("times_repeated", "morph", _write_floats(5, [0, 1 / 30, 1 / 30, 3 / 30, 4 / 30]),
     "increasing", ()),
    ("times_span_huge", "morph", _tiny_times_long_span, "limit", ("huge",)),
    ("positions_nan", "morph", _write_floats(0, [[np.nan, 0, 0]]), "non-finite", ()),
    ("positions_inf", "morph", _write_floats(0, [[0, np.inf, 0]]), "non-finite", ()),
    ("positions_inf_both_signs", "morph", _write_floats(0, [[np.inf, -np.inf, 0]]),
     "non-finite", ()),
    ("target_positions_nan", "morph", _write_floats(3, [[0, 0, np.nan]]), "finite", ()),
    ("weights_output_nan", "morph", _write_floats(6, [np.nan, 0.5]), "finite", ()),
    ("no_mesh_node", "morph", _set("nodes", [{"name": "empty"}]), "no node with a mesh", ()),
    ("mesh_no_primitives", "morph", _set("meshes.0.primitives", []), "no primitives", ()),
    ("draco_not_a_stream", "morph", _set("meshes.0.primitives.0.extensions", {
        "KHR_draco_mesh_compression": {"bufferView": 0, "attributes": {"POSITION": 0}}}),
     "no draco header", ()),
    # -- skins ----------------------------------------------------------------------------
    ("skin_no_joints", "skin", _set("skins.0.joints", []), "has no joints", ()),
    ("skin_joint_missing_node", "skin", _set("skins.0.joints", [1, 77]), "77", ()),
    ("skin_joints_index_past_joints", "skin", _set("skins.0.joints", [1]), "joints", ()),
    ("skin_ibm_count_mismatch", "skin", _set("skins.0.joints", [1, 2, 2]), "inversebind", ()),
    ("skin_ibm_singular", "skin", _bad_ibm(np.zeros((4, 4))), "singular", ()),
    ("skin_ibm_nan", "skin", _bad_ibm(np.full((4, 4), np.nan)), "not finite", ()),
    ("node_hierarchy_cycle", "skin", _cycle, "cycle", ()),
    ("node_two_parents", "skin", _set("nodes.0.children", [2]), "more than one parent", ()),
    ("node_translation_nan", "skin", _set("nodes.2.translation", [0, "NaN", 0]),
     "finite numbers", ()),
]


def _uri_cases(out: Path) -> list[Case]:
    """External-buffer cases: each in its own folder, a real secret file beside it."""
    cases = []
    doc, binary = morph_base()
    (out / "secret.bin").write_bytes(binary)  # a valid buffer, outside every case folder
    uris = {
        "uri_dotdot": ("../secret.bin", "leaves the asset folder"),
        "uri_dotdot_nested": ("sub/../../secret.bin", "leaves the asset folder"),
        "uri_dotdot_percent": ("%2e%2e/secret.bin", "leaves the asset folder"),
        "uri_absolute": (str((out / "secret.bin").resolve()), "not a relative path"),
        "uri_file_scheme": ((out / "secret.bin").resolve().as_uri(), "not a relative path"),
        "uri_http": ("http://example.com/secret.bin", "not a relative path"),
        "uri_https": ("https://example.com/a.bin", "not a relative path"),
        "uri_windows_drive": ("C:\\secret.bin", "not a relative path"),
        "uri_backslash": ("..\\secret.bin", "not a relative path"),
        "uri_nul_byte": ("a%00.bin", "not a relative path"),
        "uri_missing_file": ("missing.bin", "not found"),
        "uri_folder": (".", "not found"),
        "uri_not_string": (42, "expected a string"),
        "data_uri_bad_base64": ("data:application/octet-stream;base64,@@@@", "base64"),
        "data_uri_no_comma": ("data:application/octet-stream;base64", "malformed data uri"),
        "data_uri_gigabytes_claimed": (data_uri(binary), "above the limit"),
        "data_uri_short_payload": (data_uri(binary[:40]), "only"),
        "image_uri_dotdot": (None, "leaves the asset folder"),
    }
    for name, (uri, match) in uris.items():
        folder = out / name
        folder.mkdir()
        d = copy.deepcopy(doc)
        tags: tuple[str, ...] = ()
        if name == "image_uri_dotdot":
            (folder / "quad.bin").write_bytes(binary)
            d["buffers"][0]["uri"] = "quad.bin"
            d["images"] = [{"uri": "../../etc/passwd"}]
        else:
            d["buffers"][0]["uri"] = uri
        if name == "data_uri_gigabytes_claimed":
            d["buffers"][0]["byteLength"] = 5 << 30
            tags = ("huge",)
        (folder / f"{name}.gltf").write_text(json.dumps(d))
        cases.append(Case(name, f"{name}/{name}.gltf", "read", "ReadError", match, tags))
    link_dir = out / "uri_symlink_escape"
    link_dir.mkdir()
    (link_dir / "quad.bin").symlink_to(out / "secret.bin")
    d = copy.deepcopy(doc)
    d["buffers"][0]["uri"] = "quad.bin"
    (link_dir / "uri_symlink_escape.gltf").write_text(json.dumps(d))
    cases.append(Case("uri_symlink_escape", "uri_symlink_escape/uri_symlink_escape.gltf",
                      "read", "ReadError", "leaves the asset folder"))
    return cases


def _gltf_cases(out: Path) -> list[Case]:
    bases = {"morph": morph_base(), "morph2": morph_base(two_primitives=True),
             "skin": skin_base()}
    cases = []
    for name, base, mut, match, tags in GLTF_CASES:
        doc, binary = copy.deepcopy(bases[base][0]), bytearray(bases[base][1])
        raw = mut(doc, binary)
        if not isinstance(raw, bytes):
            raw = glb_bytes(doc, bytes(binary))
        file = f"{name}.glb"
        (out / file).write_bytes(raw)
        cases.append(Case(name, file, "read", "ReadError", match, tags))
    return cases


def valid_bases(out: Path) -> list[Path]:
    """The valid files the glTF cases are made from (the tests check they read)."""
    paths = []
    for name, (doc, binary) in (("valid_morph", morph_base()),
                                ("valid_morph2", morph_base(True)),
                                ("valid_skin", skin_base())):
        p = out / f"{name}.glb"
        p.write_bytes(glb_bytes(doc, binary))
        q = out / f"{name}.gltf"
        q.write_bytes(gltf_text(doc, binary))
        paths += [p, q]
    return paths


# ======================================================================================
# USD cases (hand-written layers; the mesh layout assetjump's reader expects)
# ======================================================================================
def usda_mesh(samples: dict[int, np.ndarray] | None, counts: Any = (4,),
              indices: Any = (0, 1, 2, 3), extra: str = "", head: str = "",
              prim: str = "Mesh", points_line: str | None = None) -> str:
    """A layer with one Mesh whose points are time-sampled."""
    def arr(a: np.ndarray) -> str:
        return "[" + ", ".join(f"({x:g}, {y:g}, {z:g})" for x, y, z in a) + "]"
    if points_line is None:
        if samples is None:
            points_line = f"point3f[] points = {arr(QUAD)}"
        else:
            body = ",\n".join(f"            {t}: {arr(p)}" for t, p in samples.items())
            points_line = "point3f[] points.timeSamples = {\n" + body + "\n        }"
    return (f'#usda 1.0\n(\n    defaultPrim = "Root"\n    startTimeCode = 0\n'
            f'    endTimeCode = 4\n    timeCodesPerSecond = 30\n    metersPerUnit = 1\n'
            f'    upAxis = "Y"\n{head})\n\n'
            f'def Xform "Root"\n{{\n    def {prim} "Quad"\n    {{\n'
            f"        int[] faceVertexCounts = {list(counts)}\n"
            f"        int[] faceVertexIndices = {list(indices)}\n"
            f"        {points_line}\n{extra}    }}\n}}\n")


def _frames(n: int = 5, n_points: int = 4) -> dict[int, np.ndarray]:
    base = np.concatenate([QUAD, QUAD[: max(0, n_points - 4)] + 2])[:n_points]
    return {t: base + np.array([0, 0, 0.1 * t], np.float32) for t in range(n)}


def _usd_cases(out: Path) -> list[Case]:
    cases: list[Case] = []

    def add(name: str, text: str | bytes, match: str, suffix: str = ".usda",
            api: str = "read", tags: tuple[str, ...] = ()) -> None:
        file = f"{name}{suffix}"
        data = text.encode() if isinstance(text, str) else text
        (out / file).write_bytes(data)
        cases.append(Case(name, file, api, "ReadError", match, tags))

    valid = usda_mesh(_frames())
    (out / "valid_usd.usda").write_text(valid)
    changing = _frames()
    changing[3] = np.concatenate([changing[3], QUAD[:1]])
    add("usd_topology_changes", usda_mesh(changing), "topology changes")
    fvc = valid.replace("int[] faceVertexCounts = [4]",
                        "int[] faceVertexCounts.timeSamples = {0: [4], 2: [3, 1]}")
    add("usd_face_counts_time_sampled", fvc, "changes over time")
    add("usd_static_mesh", usda_mesh(None), "no animated mesh")
    add("usd_no_mesh", usda_mesh(_frames(), prim="Xform"), "no mesh prim")
    add("usd_empty_time_samples", usda_mesh(None, points_line="point3f[] points.timeSamples"
                                            " = {\n        }"), "no animated mesh")
    add("usd_single_frame", usda_mesh(_frames(1)), "frame")
    gap = _frames(4)
    gap[10**9] = gap.pop(3)
    add("usd_time_code_gap", usda_mesh(gap).replace("endTimeCode = 4", "endTimeCode = 1e9"),
        "missing samples", tags=("huge",))
    nan = _frames()
    nan[2] = nan[2].copy()
    nan[2][1, 1] = np.nan
    add("usd_points_nan", usda_mesh(nan).replace("nan", "nan"), "nan or inf")
    inf = _frames()
    inf[4] = inf[4].copy()
    inf[4][0, 0] = np.inf
    add("usd_points_inf", usda_mesh(inf), "nan or inf")
    inf[1] = inf[1].copy()
    inf[1][2] = [-np.inf, np.inf, 0]
    add("usd_points_inf_both_signs", usda_mesh(inf), "nan or inf")
    add("usd_indices_out_of_range", usda_mesh(_frames(), indices=(0, 1, 2, 9)),
        "face_vertex_indices")
    add("usd_counts_indices_disagree", usda_mesh(_frames(), counts=(4, 4)),
        "face_vertex_counts")
    add("usd_unresolvable_reference",
        usda_mesh(_frames()).replace('def Xform "Root"\n',
                                     'def Xform "Root" (\n    references = @./missing.usda@'
                                     '</Root>\n)\n'), "missing.usda")
    add("usd_unresolvable_sublayer",
        valid.replace("(\n", "(\n    subLayers = [@./no_such_layer.usda@]\n", 1),
        "no_such_layer.usda")
    add("usd_self_reference",
        usda_mesh(_frames()).replace('def Xform "Root"\n',
                                     'def Xform "Root" (\n    references = '
                                     '@./usd_self_reference.usda@</Root>\n)\n'), "cycle")
    add("usd_syntax_error", valid.replace("def Mesh", "def Mesh {{ oops"), "cannot open")
    add("usd_truncated_text", valid[: len(valid) // 2], "cannot open")
    add("usd_not_usd_text", "hello, this is not a USD layer\n", "cannot open")
    add("usd_gltf_json_as_usda", gltf_text(*morph_base()), "cannot open")
    add("usd_empty_file", b"", "cannot open", suffix=".usdc")
    add("usd_garbage_usdc", bytes(range(256)) * 8, "cannot open", suffix=".usdc")
    add("usd_empty_usda", b"", "cannot open", suffix=".usda")
    return cases


def _usd_written_cases(out: Path) -> list[Case]:
    """Cases made from crate and package files that assetjump writes (needs usd-core)."""
    import assetjump as aj
    from assetjump.testing import synthetic

    anim = synthetic.wave(n_frames=6, n_points=16, seed=1)
    cases: list[Case] = []
    usdc = out / "written.usdc"
    aj.write(anim, usdc)
    raw = usdc.read_bytes()

    def add(name: str, data: bytes, match: str, suffix: str) -> None:
        (out / f"{name}{suffix}").write_bytes(data)
        cases.append(Case(name, f"{name}{suffix}", "read", "ReadError", match))

    add("usdc_truncated_half", raw[: len(raw) // 2], "cannot open", ".usdc")
    add("usdc_bad_magic", b"PXR-USDX" + raw[8:], "cannot open", ".usdc")
    bad_toc = bytearray(raw)
    struct.pack_into("<Q", bad_toc, 16, 1 << 60)  # table-of-contents offset far past the end
    add("usdc_toc_past_end", bytes(bad_toc), "cannot open", ".usdc")
    usdz = out / "written.usdz"
    aj.write(anim, usdz)
    zraw = usdz.read_bytes()
    add("usdz_truncated", zraw[: len(zraw) // 2], "cannot open", ".usdz")
    add("usdz_not_zip", b"PK\x03\x04" + bytes(200), "cannot open", ".usdz")
    add("usdz_corrupt_member", zraw.replace(b"PXR-USDC", b"XXXXXXXX", 1), "cannot open",
        ".usdz")
    return cases


# ======================================================================================
# analysis assets
# ======================================================================================
def tiny_analysis(seed: int = 0, n_points: int = 16, small: float = 1.0,
                  name: str = "tiny") -> Any:
    """An Analysis of a small synthetic wave by plain SVD (independent of the engine);
    its third component's weights are scaled by ``small`` (a target far below the others)."""
    from scipy import sparse

    from assetjump.analysis.result import Analysis, LoopTable
    from assetjump.testing import synthetic

    anim = synthetic.wave(n_frames=12, n_points=n_points, seed=seed)
    l, n, c, cv = anim.n_frames, anim.n_points, 3, 2
    x = anim.points.reshape(l, n * 3).astype(np.float64)
    mean = x.mean(axis=0)
    _, s, vt = np.linalg.svd(x - mean, full_matrices=False)
    basis = vt[:c]
    weights = (x - mean) @ basis.T
    weights[:, 2] *= small
    v = np.gradient(x, axis=0)
    vmean = v.mean(axis=0)
    _, _, vvt = np.linalg.svd(v - vmean, full_matrices=False)
    rows = np.repeat(np.arange(l), 2)
    cols = np.stack([(np.arange(l) + 1) % l, (np.arange(l) + 3) % l], axis=1).ravel()
    jm = sparse.csr_matrix((np.tile([0.75, 0.25], l), (rows, cols)), shape=(l, l))
    loops = LoopTable(np.array([l - 3], np.int32), np.array([0.5]), np.array([0, 1], np.int32),
                      np.array([[l - 2, 2]], np.int32), l)
    ev = s[:c] ** 2 / (l - 1)
    return Analysis(
        mean=mean.reshape(n, 3).astype(np.float32),
        eigenframes=basis.reshape(c, n, 3).astype(np.float32),
        weights=weights.astype(np.float32), eigenvalues=ev,
        explained_variance=ev / (s**2 / (l - 1)).sum(),
        velocity_mean=vmean.reshape(n, 3).astype(np.float32),
        velocity_eigenframes=vvt[:cv].reshape(cv, n, 3).astype(np.float32),
        velocity_weights=((v - vmean) @ vvt[:cv].T).astype(np.float32),
        normal_mean=None, normal_offsets=None, jump_map=jm, loop_table=loops,
        errors={"E": 1.0}, compression_ratio=2.0, clips=(), topology=anim.topology,
        times=anim.times, frame_rate=anim.frame_rate, name=name)


def _split_glb(raw: bytes) -> tuple[Json, bytes]:
    n = _json_chunk_len(raw)
    doc = json.loads(raw[20:20 + n])
    return doc, raw[20 + n + 8:]


def _analysis_cases(out: Path) -> list[Case]:
    import assetjump as aj

    an = tiny_analysis()
    cases: list[Case] = []

    def add(name: str, data: bytes, match: str, suffix: str, tags: tuple[str, ...] = ()) -> None:
        (out / f"{name}{suffix}").write_bytes(data)
        cases.append(Case(name, f"{name}{suffix}", "read_analysis", "ReadError", match, tags))

    # -- glTF: edit node.extras.assetjump ------------------------------------------------
    aj.write(an, out / "valid_analysis.glb")
    doc0, bin0 = _split_glb((out / "valid_analysis.glb").read_bytes())
    node = next(i for i, nd in enumerate(doc0["nodes"]) if "assetjump" in nd.get("extras", {}))

    def glb(name: str, edit: Callable[[Json], Any], match: str) -> None:
        d = copy.deepcopy(doc0)
        edit(d["nodes"][node]["extras"]["assetjump"])
        add(name, glb_bytes(d, bin0), match, ".glb")

    def stored(name: str, key: str, edit: Callable[[np.ndarray], Any], match: str,
               count: int = 0) -> None:
        """Edit the analysis array ``key`` (format 3: the accessor assetjump.<key>) in
        place; ``count``: change its element count by that much instead."""
        d = copy.deepcopy(doc0)
        blob = bytearray(bin0)
        acc = next(a for a in d["accessors"] if a.get("name") == f"assetjump.{key}")
        if count:
            acc["count"] += count
        else:
            dtype = {5123: np.dtype("<u2"), 5125: np.dtype("<u4"),
                     5126: np.dtype("<f4")}[acc["componentType"]]
            n = acc["count"] * {"SCALAR": 1, "VEC2": 2}[acc["type"]]
            start = d["bufferViews"][acc["bufferView"]].get("byteOffset", 0) + \
                acc.get("byteOffset", 0)
            values = np.frombuffer(bytes(blob[start:start + n * dtype.itemsize]), dtype).copy()
            if key in ("jumpMap.data", "jumpMap.costs", "loopTable.costs", "times"):
                values = values.view("<f8")  # float64: pairs of uint32 words
            edit(values)
            raw = values.tobytes()
            blob[start:start + len(raw)] = raw
        add(name, glb_bytes(d, bytes(blob)), match, ".glb")

    def scale_rows(v: np.ndarray) -> None:
        v *= 2

    stored("gltf_analysis_rows_not_stochastic", "jumpMap.data", scale_rows, "sum to 1")
    stored("gltf_analysis_jump_negative", "jumpMap.data", lambda v: v.__setitem__(0, -0.5),
           "jump_map.data")
    stored("gltf_analysis_jump_nan", "jumpMap.data",
           lambda v: v.__setitem__(0, float("nan")), "jump_map.data")
    stored("gltf_analysis_jump_wrong_size", "jumpMap.indptr", lambda v: None,
           "jump_map.indptr", count=-1)
    stored("gltf_analysis_jump_column_out_of_range", "jumpMap.indices",
           lambda v: v.__setitem__(0, 500), "jump_map.indices")
    stored("gltf_analysis_jump_indptr_decreasing", "jumpMap.indptr",
           lambda v: v.__setitem__(3, 0), "jump_map.indptr")
    glb("gltf_analysis_future_version", lambda b: b.__setitem__("formatVersion", 99),
        "formatversion 99")
    glb("gltf_analysis_version_string", lambda b: b.__setitem__("formatVersion", "two"),
        "malformed")
    d = copy.deepcopy(doc0)  # the weights accessor neither named nor listed
    next(a for a in d["accessors"] if a.get("name") == "assetjump.weights")["name"] = "x"
    del d["nodes"][node]["extras"]["assetjump"]["accessors"]["weights"]
    add("gltf_analysis_no_weights", glb_bytes(d, bin0), "weights", ".glb")
    glb("gltf_analysis_frames_huge", lambda b: b.__setitem__("nFrames", 1 << 40),
        "weights: expected")
    stored("gltf_analysis_loop_past_end", "loopTable.jumps", lambda v: v.__setitem__(0, 400),
           "loop")
    glb("gltf_analysis_zero_scale",
        lambda b: b["weightRemap"].__setitem__("scale", [0.0, 1.0, 1.0]), "scales")
    d = copy.deepcopy(doc0)
    for prim in d["meshes"][d["nodes"][node]["mesh"]]["primitives"]:
        prim["targets"] = prim["targets"][:1]
    add("gltf_analysis_missing_eigenframes", glb_bytes(d, bin0), "morph targets", ".glb")
    add("gltf_analysis_plain_animation", (out / "valid_morph.glb").read_bytes()
        if (out / "valid_morph.glb").exists() else glb_bytes(*morph_base()),
        "no node with an assetjump analysis", ".glb", ("wrong_kind",))

    # -- USD: edit the assetjump: attributes in the text layer --------------------------
    aj.write(an, out / "valid_analysis.usda")
    text0 = (out / "valid_analysis.usda").read_text()

    def usd(name: str, attr: str, value: str | None, match: str) -> None:
        pat = re.compile(rf"^(\s*uniform [\w\[\]]+ assetjump:{re.escape(attr)}) = .*$",
                         re.MULTILINE)
        assert pat.search(text0), attr
        text = pat.sub("" if value is None else rf"\1 = {value}", text0)
        add(name, text.encode(), match, ".usda")

    l = an.n_frames
    usd("usd_analysis_rows_not_stochastic", "jumpMap:probabilities",
        "[" + ", ".join(["0.6"] * (2 * l)) + "]", "sum to 1")
    usd("usd_analysis_jump_wrong_size", "jumpMap:rowPointers",
        str(list(range(0, 2 * l, 2))), "rowpointers")
    usd("usd_analysis_jump_column_out_of_range", "jumpMap:columnIndices",
        str([99] * (2 * l)), "jump_map.indices")
    usd("usd_analysis_future_version", "formatVersion", "99", "version")
    usd("usd_analysis_missing_mean", "mean", None, "mean")
    usd("usd_analysis_weights_short", "weights", "[0.5, 0.25]", "weights")
    usd("usd_analysis_loop_past_end", "loops:jumps", "[(400, 2)]", "loop")
    text = re.sub(r"^\s*def BlendShape \"eigenframe_1\"", 'def Scope "eigenframe_1"', text0,
                  count=1, flags=re.MULTILINE)
    if text == text0:
        text = text0.replace("BlendShape", "Scope", 1)
    add("usd_analysis_missing_eigenframes", text.encode(), "blendshape", ".usda")
    add("usd_analysis_plain_animation", usda_mesh(_frames()).encode(), "no assetjump analysis",
        ".usda", ("wrong_kind",))

    # -- npz -------------------------------------------------------------------------------
    aj.write(an, out / "valid_analysis.npz")
    npz0 = out / "valid_analysis.npz"

    def npz(name: str, edit: Callable[[dict[str, np.ndarray], Json], None], match: str,
            tags: tuple[str, ...] = ()) -> None:
        with np.load(npz0, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
        meta = json.loads(bytes(arrays.pop("meta")).decode())
        edit(arrays, meta)
        arrays["meta"] = np.frombuffer(json.dumps(meta).encode(), np.uint8)
        path = out / f"{name}.npz"
        with zipfile.ZipFile(path, "w") as zf:
            for k, v in sorted(arrays.items()):
                with zf.open(f"{k}.npy", "w") as fh:
                    np.lib.format.write_array(fh, np.asanyarray(v), allow_pickle=False)
        cases.append(Case(name, path.name, "read_analysis", "ReadError", match, tags))

    npz("npz_analysis_rows_not_stochastic",
        lambda a, m: a.__setitem__("jump_data", a["jump_data"] * 3), "sum to 1")
    npz("npz_analysis_jump_wrong_size",
        lambda a, m: a.__setitem__("jump_indptr", a["jump_indptr"][:-2]), "jump_map.indptr")
    npz("npz_analysis_missing_eigenframes", lambda a, m: a.pop("eigenframes"), "eigenframes")
    npz("npz_analysis_future_version", lambda a, m: m.__setitem__("version", 99), "version")
    npz("npz_analysis_eigenframes_nan",
        lambda a, m: a.__setitem__("eigenframes", a["eigenframes"] * np.nan), "finite")
    npz("npz_analysis_loop_past_end",
        lambda a, m: a.__setitem__("loop_jumps", a["loop_jumps"] + 1000), "loop")
    npz("npz_analysis_meta_empty", lambda a, m: m.clear(), "not an analysis")
    npz("npz_analysis_is_animation", lambda a, m: m.__setitem__("kind", "animation"),
        "not an analysis")

    raw = (out / "valid_analysis.npz").read_bytes()
    add("npz_truncated", raw[: len(raw) // 2], "not a readable", ".npz")
    add("npz_not_zip", b"this is not a zip archive" * 4, "not a readable", ".npz")
    add("npz_huge_array_header", _huge_npy_zip(), "claims", ".npz", ("huge",))
    add("npz_pickled_object_array", _pickled_npz(), "pickles", ".npz")
    unknown = bytearray(raw)
    for sig, at in ((b"PK\x03\x04", 8), (b"PK\x01\x02", 10)):  # local + central headers
        pos = unknown.find(sig)
        struct.pack_into("<H", unknown, pos + at, 99)  # compression method 99: AES / unknown
    add("npz_unknown_compression", bytes(unknown), "not a readable", ".npz")
    add("npz_deflate_corrupt", _corrupt_deflated(npz0), "not a readable", ".npz")
    add("npz_zip_bomb", _zip_bomb(), "zip bomb", ".npz", ("huge",))
    return cases


def _huge_npy_zip() -> bytes:
    """A zip whose 'mean.npy' header claims 2**40 float32 values over a few bytes."""
    import io

    header = {"descr": "<f4", "fortran_order": False, "shape": (1 << 38, 4)}
    buf = io.BytesIO()
    np.lib.format.write_array_header_1_0(buf, header)
    body = buf.getvalue() + b"\0" * 64
    out = io.BytesIO()
    with zipfile.ZipFile(out, "w") as zf:
        zf.writestr("mean.npy", body)
        meta = json.dumps({"version": 1, "kind": "analysis"}).encode()
        mbuf = io.BytesIO()
        np.lib.format.write_array(mbuf, np.frombuffer(meta, np.uint8))
        zf.writestr("meta.npy", mbuf.getvalue())
    return out.getvalue()


def _zip_bomb() -> bytes:
    """An archive whose 'mean.npy' is 64 MiB of zeros deflated to ~64 KiB."""
    import io

    n = 16 << 20
    arr = io.BytesIO()
    np.lib.format.write_array_header_1_0(
        arr, {"descr": "<f4", "fortran_order": False, "shape": (n // 3, 3)})
    out = io.BytesIO()
    with zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as zf:
        with zf.open("mean.npy", "w", force_zip64=True) as fh:
            fh.write(arr.getvalue())
            zeros = bytes(1 << 20)
            for _ in range(4 * (n // 3 * 3) // len(zeros)):
                fh.write(zeros)
            fh.write(bytes(4 * (n // 3 * 3) % len(zeros)))
        meta = io.BytesIO()
        np.lib.format.write_array(meta, np.frombuffer(b'{"version": 1, "kind": "analysis"}',
                                                      np.uint8))
        zf.writestr("meta.npy", meta.getvalue())
    return out.getvalue()


def _corrupt_deflated(path: Path) -> bytes:
    """The archive re-packed with deflate, then bytes inside the compressed data zeroed."""
    import io

    out = io.BytesIO()
    with zipfile.ZipFile(path) as src, zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as dst:
        for info in src.infolist():
            dst.writestr(info.filename, src.read(info))
    raw = bytearray(out.getvalue())
    start = raw.find(b"PK\x03\x04") + 30 + len(b"eigenframes.npy") + 40
    raw[start:start + 32] = b"\xff" * 32
    return bytes(raw)


def _pickled_npz() -> bytes:
    import io

    out = io.BytesIO()
    np.savez(out, meta=np.frombuffer(b'{"version": 1, "kind": "analysis"}', np.uint8),
             mean=np.array([{"x": 1}], dtype=object))
    return out.getvalue()


def _npz_animation_cases(out: Path) -> list[Case]:
    import assetjump as aj
    from assetjump.testing import synthetic

    anim = synthetic.wave(n_frames=6, n_points=16, seed=2)
    p = out / "valid_animation.npz"
    aj.write(anim, p)
    cases = []
    with np.load(p, allow_pickle=False) as z:
        arrays0 = {k: z[k] for k in z.files}

    def npz(name: str, key: str, value: np.ndarray, match: str) -> None:
        arrays = dict(arrays0)
        arrays[key] = value
        path = out / f"{name}.npz"
        with zipfile.ZipFile(path, "w") as zf:
            for k, v in sorted(arrays.items()):
                with zf.open(f"{k}.npy", "w") as fh:
                    np.lib.format.write_array(fh, np.asanyarray(v), allow_pickle=False)
        cases.append(Case(name, path.name, "read", "ReadError", match))

    pts = arrays0["points"].copy()
    pts[1, 2, 0] = np.nan
    npz("npz_animation_points_nan", "points", pts, "points")
    npz("npz_animation_times_decreasing", "times", arrays0["times"][::-1].copy(), "times")
    npz("npz_animation_indices_out_of_range", "face_vertex_indices",
        arrays0["face_vertex_indices"] + 1000, "face_vertex_indices")
    npz("npz_animation_points_wrong_shape", "points", arrays0["points"][:, :, :2].copy(),
        "points")
    return cases


# ======================================================================================
# cases from the real assets (only when ../shared/data is present)
# ======================================================================================
def _real_cases(out: Path, data: Path) -> list[Case]:
    cases: list[Case] = []
    tag = ("data",)
    cube = data / "gltf" / "AnimatedMorphCube"
    if cube.is_dir():
        doc = json.loads((cube / "AnimatedMorphCube.gltf").read_text())
        binary = (cube / "AnimatedMorphCube.bin").read_bytes()

        def cube_case(name: str, edit: Callable[[Json], Any], bin_bytes: bytes, match: str
                      ) -> None:
            folder = out / name
            folder.mkdir()
            d = copy.deepcopy(doc)
            edit(d)
            (folder / "AnimatedMorphCube.gltf").write_text(json.dumps(d))
            (folder / "AnimatedMorphCube.bin").write_bytes(bin_bytes)
            cases.append(Case(name, f"{name}/AnimatedMorphCube.gltf", "read", "ReadError",
                              match, tag))

        cube_case("real_cube_bin_truncated", lambda d: None, binary[:1000], "only")
        cube_case("real_cube_accessor_count", lambda d: d["accessors"][0].__setitem__(
            "count", 100_000), binary, "elements need")
        cube_case("real_cube_uri_escape", lambda d: d["buffers"][0].__setitem__(
            "uri", "../../etc/passwd"), binary, "leaves the asset folder")
        cube_case("real_cube_samplers_swapped", lambda d: d["animations"][0]["samplers"][0]
                  .__setitem__("input", d["animations"][0]["samplers"][0]["output"]),
                  binary, "strictly increasing")
    fox = data / "gltf" / "Fox" / "Fox.glb"
    if fox.is_file():
        raw = fox.read_bytes()
        (out / "real_fox_truncated.glb").write_bytes(raw[: len(raw) * 2 // 3])
        cases.append(Case("real_fox_truncated", "real_fox_truncated.glb", "read", "ReadError",
                          "glb header claims", tag))
        fdoc, fbin = _split_glb(raw)
        fdoc["skins"][0]["joints"] = []
        (out / "real_fox_no_joints.glb").write_bytes(glb_bytes(fdoc, fbin))
        cases.append(Case("real_fox_no_joints", "real_fox_no_joints.glb", "read", "ReadError",
                          "has no joints", tag))
    rig = data / "gltf" / "RiggedSimple" / "RiggedSimple.glb"
    if rig.is_file():
        rdoc, rbin = _split_glb(rig.read_bytes())
        ibm = rdoc["accessors"][rdoc["skins"][0]["inverseBindMatrices"]]
        bv = rdoc["bufferViews"][ibm["bufferView"]]
        start = bv.get("byteOffset", 0) + ibm.get("byteOffset", 0)
        b = bytearray(rbin)
        b[start:start + 64 * ibm["count"]] = bytes(64 * ibm["count"])
        (out / "real_rigged_ibm_zero.glb").write_bytes(glb_bytes(rdoc, bytes(b)))
        cases.append(Case("real_rigged_ibm_zero", "real_rigged_ibm_zero.glb", "read",
                          "ReadError", "singular", tag))
    usdz = data / "usd" / "RiggedSimple.usdz"
    if usdz.is_file():
        raw = usdz.read_bytes()
        (out / "real_rigged_usdz_truncated.usdz").write_bytes(raw[: len(raw) // 3])
        cases.append(Case("real_rigged_usdz_truncated", "real_rigged_usdz_truncated.usdz",
                          "read", "ReadError", "cannot open", tag))
    return cases


def _compressed_cases(out: Path, data: Path) -> list[Case]:
    """Broken Draco, meshopt and quantized files, made from the shared compressed Matt."""
    cases: list[Case] = []
    folder = data / "gltf" / "compressed"
    stem = "Characters_Matt_SingleWeapon"
    if not (folder / f"{stem}_draco.glb").is_file():
        return cases

    def add(name: str, kind: str, edit: Callable[[Json, bytearray], Any], match: str) -> None:
        doc0, binary = _split_glb((folder / f"{stem}_{kind}.glb").read_bytes())
        b = bytearray(binary)
        # every mesh gets the same damage: whichever the reader picks must refuse it
        for mi in range(len(doc0["meshes"])):
            doc0["meshes"][0], doc0["meshes"][mi] = doc0["meshes"][mi], doc0["meshes"][0]
            edit(doc0, b)
            doc0["meshes"][0], doc0["meshes"][mi] = doc0["meshes"][mi], doc0["meshes"][0]
        doc = doc0
        (out / f"{name}.glb").write_bytes(glb_bytes(doc, bytes(b)))
        cases.append(Case(name, f"{name}.glb", "read", "ReadError", match, ("data",)))

    def draco(doc: Json) -> tuple[Json, Json]:
        prim = doc["meshes"][0]["primitives"][0]
        bv = doc["bufferViews"][prim["extensions"]["KHR_draco_mesh_compression"]["bufferView"]]
        return prim, bv

    def cut(doc: Json, b: bytearray) -> None:
        draco(doc)[1]["byteLength"] = 40

    def garbage(doc: Json, b: bytearray) -> None:
        bv = draco(doc)[1]
        start = bv.get("byteOffset", 0) + 16
        rng = np.random.default_rng(7)
        b[start:start + bv["byteLength"] - 16] = rng.integers(0, 256, bv["byteLength"] - 16,
                                                              np.uint8).tobytes()

    def no_header(doc: Json, b: bytearray) -> None:
        start = draco(doc)[1].get("byteOffset", 0)
        b[start:start + 5] = b"XXXXX"

    def more_vertices(doc: Json, b: bytearray) -> None:
        for i in draco(doc)[0]["attributes"].values():
            doc["accessors"][i]["count"] = 10 ** 6 + 7

    def fewer_indices(doc: Json, b: bytearray) -> None:
        doc["accessors"][draco(doc)[0]["indices"]]["count"] = 3

    def missing_attribute(doc: Json, b: bytearray) -> None:
        draco(doc)[0]["extensions"]["KHR_draco_mesh_compression"]["attributes"]["NORMAL"] = 99

    add("draco_stream_cut", "draco", cut, "draco stream does not decode")
    add("draco_garbage", "draco", garbage, "khr_draco_mesh_compression")
    add("draco_no_header", "draco", no_header, "no draco header")
    add("draco_vertex_count_wrong", "draco", more_vertices, "vertices")
    add("draco_index_count_wrong", "draco", fewer_indices, "indices")
    add("draco_attribute_id_missing", "draco", missing_attribute, "no attribute with id 99")

    def meshopt(doc: Json, mode: str = "ATTRIBUTES") -> Json:
        prim = doc["meshes"][0]["primitives"][0]
        acc = doc["accessors"][prim["attributes"]["POSITION"] if mode == "ATTRIBUTES"
                               else prim["indices"]]
        return doc["bufferViews"][acc["bufferView"]]["extensions"]["EXT_meshopt_compression"]

    def bad_header(doc: Json, b: bytearray) -> None:
        b[meshopt(doc).get("byteOffset", 0)] = 0x00

    def stream_cut(doc: Json, b: bytearray) -> None:
        meshopt(doc)["byteLength"] = 24

    def past_buffer(doc: Json, b: bytearray) -> None:
        meshopt(doc)["byteOffset"] = len(b) - 8

    def tri_count(doc: Json, b: bytearray) -> None:
        meshopt(doc, "TRIANGLES")["count"] = 3001

    add("meshopt_bad_header", "meshopt", bad_header, "header byte")
    add("meshopt_bad_stride", "meshopt", lambda d, b: meshopt(d).__setitem__("byteStride", 6),
        "multiple of 4")
    add("meshopt_count_past_view", "meshopt",
        lambda d, b: meshopt(d).__setitem__("count", 10 ** 6), "bytelength")
    add("meshopt_stream_past_buffer", "meshopt", past_buffer, "exceed buffer")
    add("meshopt_unknown_filter", "meshopt",
        lambda d, b: meshopt(d).__setitem__("filter", "WAVELET"), "filter 'wavelet'")
    add("meshopt_unknown_mode", "meshopt",
        lambda d, b: meshopt(d).__setitem__("mode", "STRIPS"), "mode 'strips'")
    add("meshopt_stream_cut", "meshopt", stream_cut, "does not decode")
    add("meshopt_triangles_count", "meshopt", tri_count, "multiple of 3")
    add("meshopt_filter_on_indices", "meshopt",
        lambda d, b: meshopt(d, "TRIANGLES").__setitem__("filter", "OCTAHEDRAL"),
        "needs mode attributes")

    def qtype(attr: str, ctype: int, normalized: bool) -> Callable[[Json, bytearray], None]:
        def edit(doc: Json, b: bytearray) -> None:
            attrs = doc["meshes"][0]["primitives"][0]["attributes"]
            if attr not in attrs:
                return
            acc = doc["accessors"][attrs[attr]]
            acc["componentType"] = ctype
            acc["normalized"] = normalized
        return edit

    add("quantized_normal_unsigned", "quantized", qtype("NORMAL", 5121, True), "not allowed")
    add("quantized_position_uint32", "quantized", qtype("POSITION", 5125, False),
        "not allowed")
    add("quantized_joints_float", "quantized",
        qtype("JOINTS_0", 5126, False), "not allowed")
    return cases


# ======================================================================================
def build(out: str | Path, data: str | Path | None = DATA) -> list[Case]:
    """Write every case into ``out`` (an empty folder) and return the case list.

    Cases made from real assets are included only when ``data`` exists.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    valid_bases(out)
    cases = _gltf_cases(out) + _uri_cases(out) + _usd_cases(out) + _usd_written_cases(out)
    cases += _analysis_cases(out) + _npz_animation_cases(out)
    if data is not None and Path(data).is_dir():
        cases += _real_cases(out, Path(data)) + _compressed_cases(out, Path(data))
    names = [c.name for c in cases]
    dupes = {n for n in names if names.count(n) > 1}
    if dupes:
        raise RuntimeError(f"duplicate corpus case names: {sorted(dupes)}")
    return cases


def manifest(cases: list[Case]) -> list[Json]:
    return [{**asdict(c), "tags": list(c.tags)} for c in cases]


def main(argv: list[str]) -> int:
    if argv[:1] == ["--manifest"]:
        import tempfile

        with tempfile.TemporaryDirectory() as tmp:
            cases = build(tmp)
        MANIFEST.write_text(json.dumps(manifest(cases), indent=1) + "\n")
        print(f"{MANIFEST}: {len(cases)} cases")
        return 0
    if len(argv) != 1:
        print(__doc__)
        return 2
    out = Path(argv[0])
    if out.exists() and any(out.iterdir()):
        shutil.rmtree(out)
    cases = build(out)
    (out / "manifest.json").write_text(json.dumps(manifest(cases), indent=1) + "\n")
    print(f"{out}: {len(cases)} cases")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))

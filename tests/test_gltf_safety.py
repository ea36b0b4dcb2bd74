"""Hostile or broken glTF input: refused with a ReadError naming the problem, never a crash."""

from __future__ import annotations

import base64
import json
import struct
from pathlib import Path

import numpy as np
import pytest
from conftest import traced_peak

import assetjump as aj
from assetjump.errors import ReadError

BASE = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], "<f4")


def _doc(uri: str | None = None, count: int = 3, length: int = 36, **acc_extra):
    acc = {"bufferView": 0, "componentType": 5126, "count": count, "type": "VEC3"}
    acc.update(acc_extra)
    buf = {"byteLength": length}
    if uri is not None:
        buf["uri"] = uri
    return {"asset": {"version": "2.0"}, "scene": 0, "scenes": [{"nodes": [0]}],
            "nodes": [{"mesh": 0}], "meshes": [{"primitives": [{"attributes": {"POSITION": 0}}]}],
            "accessors": [acc], "bufferViews": [{"buffer": 0, "byteLength": length}],
            "buffers": [buf]}


def _write(tmp_path: Path, doc: dict, name: str = "a.gltf") -> Path:
    folder = tmp_path / "asset"
    folder.mkdir(exist_ok=True)
    p = folder / name
    p.write_text(json.dumps(doc))
    return p


@pytest.mark.parametrize("uri", [
    "../secret.bin", "sub/../../secret.bin", "/etc/passwd", "file:///etc/passwd",
    "http://127.0.0.1/x.bin", "https://example.invalid/x.bin", "C:/x.bin", "..%2Fsecret.bin",
    "sub\\..\\..\\secret.bin",
])
def test_uri_outside_folder_refused(tmp_path, uri):
    (tmp_path / "secret.bin").write_bytes(BASE.tobytes())
    with pytest.raises(ReadError, match="buffers\\[0\\]"):
        aj.read(_write(tmp_path, _doc(uri)))


def test_symlink_escape_refused(tmp_path):
    (tmp_path / "secret.bin").write_bytes(BASE.tobytes())
    p = _write(tmp_path, _doc("link.bin"))
    (p.parent / "link.bin").symlink_to(tmp_path / "secret.bin")
    with pytest.raises(ReadError, match="leaves the asset folder"):
        aj.read(p)


def test_image_uri_outside_folder_refused(tmp_path):
    doc = _doc("g.bin")
    doc["images"] = [{"uri": "../../tex.png"}]
    p = _write(tmp_path, doc)
    (p.parent / "g.bin").write_bytes(BASE.tobytes())
    with pytest.raises(ReadError, match="images\\[0\\]"):
        aj.read(p)


def test_accessor_past_buffer_end(tmp_path):
    p = _write(tmp_path, _doc("g.bin", count=4))
    (p.parent / "g.bin").write_bytes(BASE.tobytes())
    with pytest.raises(ReadError, match=r"accessors\[0\].*need 48 bytes"):
        aj.read(p)


def test_buffer_shorter_than_declared(tmp_path):
    p = _write(tmp_path, _doc("g.bin", length=360))
    (p.parent / "g.bin").write_bytes(BASE.tobytes())
    with pytest.raises(ReadError, match="byteLength 360 but only 36"):
        aj.read(p)


def test_huge_sparse_count_refused_before_allocation(tmp_path):
    doc = _doc("g.bin")
    doc["accessors"] = [{"componentType": 5126, "count": 2**40, "type": "VEC3",
                         "sparse": {"count": 1, "indices": {"bufferView": 0,
                                                            "componentType": 5125},
                                    "values": {"bufferView": 0}}}]
    p = _write(tmp_path, doc)
    (p.parent / "g.bin").write_bytes(BASE.tobytes())
    with traced_peak() as traced, pytest.raises(ReadError, match="more than the limit"):
        aj.read(p)
    assert traced.peak < 50e6


def test_huge_animation_span_refused(tmp_path):
    times = np.array([0, 0.5, 1e9], "<f4")  # irregular: sampled at 30 fps
    w = np.array([0, 1, 0], "<f4")
    blob = BASE.tobytes() + BASE.tobytes() + times.tobytes() + w.tobytes()
    doc = _doc("g.bin", length=len(blob))
    doc["accessors"] += [
        {"bufferView": 0, "byteOffset": 36, "componentType": 5126, "count": 3, "type": "VEC3"},
        {"bufferView": 0, "byteOffset": 72, "componentType": 5126, "count": 3, "type": "SCALAR"},
        {"bufferView": 0, "byteOffset": 84, "componentType": 5126, "count": 3, "type": "SCALAR"}]
    doc["meshes"][0]["primitives"][0]["targets"] = [{"POSITION": 1}]
    doc["animations"] = [{"samplers": [{"input": 2, "output": 3}],
                          "channels": [{"sampler": 0, "target": {"node": 0, "path": "weights"}}]}]
    p = _write(tmp_path, doc)
    (p.parent / "g.bin").write_bytes(blob)
    with pytest.raises(ReadError, match="sampled frames"):
        aj.read(p)


def test_draco_not_a_stream_names_the_primitive(tmp_path):
    doc = _doc("g.bin")
    doc["extensionsUsed"] = doc["extensionsRequired"] = ["KHR_draco_mesh_compression"]
    doc["meshes"][0]["primitives"][0]["extensions"] = {
        "KHR_draco_mesh_compression": {"bufferView": 0, "attributes": {"POSITION": 0}}}
    p = _write(tmp_path, doc)
    (p.parent / "g.bin").write_bytes(BASE.tobytes())
    with pytest.raises(ReadError, match=r"meshes\[0\]\.primitives\[0\].*no DRACO header"):
        aj.read(p)


def test_meshopt_gives_fix(tmp_path):
    doc = _doc("g.bin")
    doc["bufferViews"][0]["extensions"] = {"EXT_meshopt_compression": {}}
    p = _write(tmp_path, doc)
    (p.parent / "g.bin").write_bytes(BASE.tobytes())
    with pytest.raises(ReadError, match="EXT_meshopt_compression"):
        aj.read(p)


@pytest.mark.parametrize("payload", [
    b"not json", b"[1, 2]", b'{"asset": {"version": "1.0"}}',
    b"glTF\x02\x00\x00\x00\xff\xff\xff\x00",
    struct.pack("<III", 0x46546C67, 2, 28) + struct.pack("<II", 999, 0x4E4F534A) + b"{}  ",
    b'{"asset": {"version": "2.0"}}',
    b'{"asset": {"version": "2.0"}, "nodes": [{"mesh": 5}]}',
    b'{"asset": {"version": "2.0"}, "nodes": [{"children": [0]}]}',
    b'{"asset": {"version": "2.0"}, "nodes": [{"children": [1]}, {"children": [0]}]}',
])
def test_malformed_documents(tmp_path, payload):
    p = tmp_path / ("x.glb" if payload.startswith(b"glTF") else "x.gltf")
    p.write_bytes(payload)
    with pytest.raises(ReadError):
        aj.read(p)


def test_index_out_of_range(tmp_path):
    idx = np.array([0, 1, 7], "<u2")
    blob = BASE.tobytes() + idx.tobytes() + b"\0\0"
    doc = _doc("g.bin", length=len(blob))
    doc["bufferViews"].append({"buffer": 0, "byteOffset": 36, "byteLength": 6})
    doc["accessors"].append({"bufferView": 1, "componentType": 5123, "count": 3,
                             "type": "SCALAR"})
    doc["meshes"][0]["primitives"][0]["indices"] = 1
    p = _write(tmp_path, doc)
    (p.parent / "g.bin").write_bytes(blob)
    with pytest.raises(ReadError, match=r"index 7 out of range"):
        aj.read(p)


def _targets_doc(tmp_path, offsets, view_length):
    """A 3-vertex mesh with morph targets whose accessors sit at ``offsets`` in one
    bufferView of ``view_length`` bytes (the base in a view of its own)."""
    rng = np.random.default_rng(3)
    blob = BASE.tobytes() + rng.standard_normal(view_length // 4).astype("<f4").tobytes()
    accessors = [{"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3",
                  "min": [0, 0, 0], "max": [1, 1, 0]}]
    accessors += [{"bufferView": 1, "byteOffset": o, "componentType": 5126, "count": 3,
                   "type": "VEC3"} for o in offsets]
    doc = {"asset": {"version": "2.0"}, "scene": 0, "scenes": [{"nodes": [0]}],
           "nodes": [{"mesh": 0}],
           "meshes": [{"primitives": [{"attributes": {"POSITION": 0}, "targets": [
               {"POSITION": i + 1} for i in range(len(offsets))]}]}],
           "accessors": accessors,
           "bufferViews": [{"buffer": 0, "byteLength": 36},
                           {"buffer": 0, "byteOffset": 36, "byteLength": view_length}],
           "buffers": [{"byteLength": len(blob), "uri": "data:application/octet-stream;base64,"
                        + base64.b64encode(blob).decode()}]}
    return _write(tmp_path, doc), blob


@pytest.mark.parametrize("offsets", [[0, 36, 72, 108], [0, 48, 96], [0, 72, 36], [0, 36, 80]])
def test_morph_targets_read_alike_in_one_run_or_one_by_one(tmp_path, offsets):
    """Targets back to back (or at any one step) are read as one view of their
    bufferView, others one by one: the values are the same bytes either way."""
    from assetjump.formats.gltf.accessors import load_document
    from assetjump.formats.gltf.reading import _geometry

    path, blob = _targets_doc(tmp_path, offsets, 160)
    geo = _geometry(load_document(path), 0)
    for k, o in enumerate(offsets):
        want = np.frombuffer(blob, "<f4", 9, 36 + o).reshape(3, 3)
        np.testing.assert_array_equal(geo.target_positions[k], want)


@pytest.mark.parametrize("middle, match", [
    ({"byteOffset": 18}, r"byteOffset 18 not a multiple"),  # a step of half floats
    ({"count": 3.0}, r"accessors\[2\]\.count"),
    ({"componentType": 5126.0}, r"accessors\[2\]\.componentType"),
    ({"bufferView": True}, r"bufferViews index: expected an integer"),
])
def test_a_middle_target_of_a_run_is_checked_as_one_read_alone(tmp_path, middle, match):
    """Only the first and last targets of a run are decoded singly: a middle one whose
    fields only look equal to theirs (5126.0 == 5126, True == 1) or whose offset is
    misaligned is not a run, and is refused as a target read alone is."""
    offsets = [0, 36, 72] if "byteOffset" not in middle else [0, 18, 36]
    path, _ = _targets_doc(tmp_path, offsets, 160)
    doc = json.loads(path.read_text())
    doc["accessors"][2].update(middle)
    path.write_text(json.dumps(doc))
    with pytest.raises(ReadError, match=match):
        aj.read(path)


def test_morph_target_run_past_its_buffer_view_is_refused(tmp_path):
    """The last target of a run reaching past its bufferView is refused naming its
    accessor, as each target read alone is."""
    path, _ = _targets_doc(tmp_path, [0, 36, 72, 108], 140)  # the last needs 144 bytes
    with pytest.raises(ReadError, match=r"accessors\[4\]"):
        aj.read(path)

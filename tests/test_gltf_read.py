"""glTF import against an independent evaluation computed here from the raw accessors.

The reference path uses pygltflib only to parse the JSON, ``np.frombuffer`` for the
accessors, scipy's Rotation for quaternions, and evaluates at key times (no interpolation),
so it shares no code with assetjump's decoder, sampler or skinning.
"""

from __future__ import annotations

import base64
import json
import struct
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import assetjump as aj
from assetjump.errors import ReadError

DATA = Path(__file__).parents[1] / ".." / "shared" / "data" / "gltf"
needs_data = pytest.mark.skipif(not DATA.is_dir(), reason="../shared/data/gltf not present")

_DT = {5126: np.float32, 5123: np.uint16, 5121: np.uint8, 5125: np.uint32}
_N = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT4": 16}


class Raw:
    """Minimal independent glTF reader: pygltflib for JSON, np.frombuffer for data."""

    def __init__(self, path: Path) -> None:
        import pygltflib

        self.g = pygltflib.GLTF2().load(str(path))
        self.path = path
        self.blobs = []
        for buf in self.g.buffers:
            if buf.uri is None:
                self.blobs.append(self.g.binary_blob())
            else:
                self.blobs.append((path.parent / buf.uri).read_bytes())

    def acc(self, i: int) -> np.ndarray:
        a = self.g.accessors[i]
        bv = self.g.bufferViews[a.bufferView]
        dt = np.dtype(_DT[a.componentType])
        n = _N[a.type]
        stride = bv.byteStride or dt.itemsize * n
        start = (bv.byteOffset or 0) + (a.byteOffset or 0)
        rows = [np.frombuffer(self.blobs[bv.buffer], dt, n, start + k * stride)
                for k in range(a.count)]
        out = np.array(rows, dtype=np.float64)
        if a.normalized:
            out /= np.iinfo(dt).max
        return out


def _trs(node) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    m = np.eye(4)
    if node.matrix:
        return np.asarray(node.matrix, float).reshape(4, 4).T
    s = np.asarray(node.scale or [1, 1, 1], float)
    r = Rotation.from_quat(node.rotation or [0, 0, 0, 1]).as_matrix()
    m[:3, :3] = r * s
    m[:3, 3] = node.translation or [0, 0, 0]
    return m


def _morph_reference(path: Path, anim_index: int, key: int) -> np.ndarray:
    raw = Raw(path)
    g = raw.g
    node_i = next(i for i, n in enumerate(g.nodes) if n.mesh is not None)
    mesh = g.meshes[g.nodes[node_i].mesh]
    anim = g.animations[anim_index]
    ch = next(c for c in anim.channels if c.target.path == "weights")
    out = raw.acc(anim.samplers[ch.sampler].output).ravel()
    n_t = len(mesh.primitives[0].targets)
    w = out.reshape(-1, n_t)[key]
    key_time = float(raw.acc(anim.samplers[ch.sampler].input).ravel()[key])
    parts = []
    for prim in mesh.primitives:
        base = raw.acc(prim.attributes.POSITION)
        for k, tgt in enumerate(prim.targets):
            base = base + w[k] * raw.acc(tgt["POSITION"])  # targets load as dicts
        parts.append(base)
    pts = np.concatenate(parts)
    world = _trs(g.nodes[node_i])
    return pts @ world[:3, :3].T + world[:3, 3], key_time


@needs_data
@pytest.mark.parametrize(
    ("rel", "n_frames", "n_points", "clips"),
    [
        ("AnimatedMorphCube/AnimatedMorphCube.gltf", 127, 24, ["Square"]),
        ("AnimatedMorphSphere/AnimatedMorphSphere.gltf", 217, 1876, ["Globe"]),
        # 5 keys 1 s apart: interpolated at 30 fps as a player shows it, not 5 frames at 1 fps
        ("SimpleMorph/SimpleMorph.gltf", 121, 3, ["animation_0"]),
        ("MorphStressTest/MorphStressTest.gltf", 281 + 59 + 191, 1528,
         ["Individuals", "TheWave", "Pulse"]),
        ("Fox/Fox.glb", None, 1728, ["Survey", "Walk", "Run"]),
        ("RiggedSimple/RiggedSimple.glb", 161, 960, ["Anim_0_Armature"]),
    ],
)
def test_every_sample_file_reads(rel, n_frames, n_points, clips):
    anim = aj.read(DATA / rel)
    assert anim.n_points == n_points
    assert [c.name for c in anim.clips] == clips
    if n_frames is not None:
        assert anim.n_frames == n_frames
    assert anim.metadata["up_axis"] == "Y" and anim.metadata["meters_per_unit"] == 1.0
    assert anim.clips[-1].stop == anim.n_frames
    assert np.isfinite(anim.points).all()
    if anim.normals is not None:
        np.testing.assert_allclose(np.linalg.norm(anim.normals, axis=-1), 1, atol=1e-5)


@needs_data
@pytest.mark.parametrize(
    ("rel", "anim_index", "keys"),
    [
        ("AnimatedMorphCube/AnimatedMorphCube.gltf", 0, [0, 30, 77, 126]),
        ("AnimatedMorphSphere/AnimatedMorphSphere.gltf", 0, [0, 100, 216]),
        ("SimpleMorph/SimpleMorph.gltf", 0, [0, 1, 2, 3, 4]),
        ("MorphStressTest/MorphStressTest.gltf", 0, [0, 140, 280]),
        ("MorphStressTest/MorphStressTest.gltf", 1, [0, 20, 58]),
        ("MorphStressTest/MorphStressTest.gltf", 2, [0, 95, 190]),
    ],
)
def test_morph_frames_match_raw_evaluation(rel, anim_index, keys):
    anim = aj.read(DATA / rel)
    clip = anim.clip_ranges()[anim_index]
    t0 = anim.metadata["clip_times"][anim_index]["start"]
    for k in keys:  # the frame on key k's time (the keys lie on the frame grid)
        ref, key_time = _morph_reference(DATA / rel, anim_index, k)
        frame = clip.start + round((key_time - t0) * anim.frame_rate)
        np.testing.assert_allclose(anim.points[frame], ref, atol=2e-5)


def _skin_reference(path: Path, anim_index: int, key: int) -> np.ndarray:
    raw = Raw(path)
    g = raw.g
    parents = {c: i for i, n in enumerate(g.nodes) for c in (n.children or [])}
    anim = g.animations[anim_index]
    local = {i: _trs(n) for i, n in enumerate(g.nodes)}
    from scipy.spatial.transform import Rotation

    trs = {i: [np.asarray(n.translation or [0, 0, 0], float),
               np.asarray(n.rotation or [0, 0, 0, 1], float),
               np.asarray(n.scale or [1, 1, 1], float)] for i, n in enumerate(g.nodes)}
    for ch in anim.channels:
        smp = anim.samplers[ch.sampler]
        times = raw.acc(smp.input).ravel()
        vals = raw.acc(smp.output)
        idx = min(key, times.size - 1)  # 2-key STEP/LINEAR channels are constant here
        slot = {"translation": 0, "rotation": 1, "scale": 2}[ch.target.path]
        trs[ch.target.node][slot] = vals[idx]
    for i, (t, r, s) in trs.items():
        m = np.eye(4)
        m[:3, :3] = Rotation.from_quat(r).as_matrix() * s
        m[:3, 3] = t
        local[i] = m

    def world(i: int) -> np.ndarray:
        return local[i] if i not in parents else world(parents[i]) @ local[i]

    node = next(n for n in g.nodes if n.skin is not None)
    skin = g.skins[node.skin]
    ibm = raw.acc(skin.inverseBindMatrices).reshape(-1, 4, 4).transpose(0, 2, 1)
    mats = np.stack([world(j) @ ibm[k] for k, j in enumerate(skin.joints)])
    prim = g.meshes[node.mesh].primitives[0]
    pos = raw.acc(prim.attributes.POSITION)
    joints = raw.acc(prim.attributes.JOINTS_0).astype(int)
    weights = raw.acc(prim.attributes.WEIGHTS_0)
    out = np.zeros_like(pos)
    for c in range(4):
        m = mats[joints[:, c]]
        p = np.einsum("vij,vj->vi", m[:, :3, :3], pos) + m[:, :3, 3]
        out += weights[:, c:c + 1] * p
    return out


@needs_data
def test_rigged_simple_matches_reference_skinning():
    path = DATA / "RiggedSimple" / "RiggedSimple.glb"
    anim = aj.read(path)
    assert anim.frame_rate == 24.0 and anim.metadata["skinned"]
    for k in (0, 40, 111, 160):
        np.testing.assert_allclose(anim.points[k], _skin_reference(path, 0, k), atol=1e-4)


@needs_data
def test_fox_three_clips_match_reference_skinning():
    path = DATA / "Fox" / "Fox.glb"
    anim = aj.read(path)
    # Run's keys are not uniform, so the whole file is sampled at 30 fps: frame 5j is key 4j
    assert anim.frame_rate == 30.0
    survey = anim.clips[0]
    scale = np.abs(anim.points).max()
    for key in (0, 4, 40, 80):
        frame = survey.start + key * 30 // 24
        np.testing.assert_allclose(anim.points[frame], _skin_reference(path, 0, key),
                                   atol=1e-5 * scale)
    walk = anim.clips[1]
    np.testing.assert_allclose(anim.points[walk.start + 5], _skin_reference(path, 1, 4),
                               atol=1e-5 * scale)
    run = anim.clips[2]
    np.testing.assert_allclose(anim.points[run.start], _skin_reference(path, 2, 0),
                               atol=1e-5 * scale)


@needs_data
def test_fox_at_keyframe_rate_and_clip_selection():
    anim = aj.read(DATA / "Fox" / "Fox.glb", clip=["Survey", "Walk"])
    assert anim.frame_rate == 24.0  # both clips sit on the 24 fps key grid
    assert [len(c) for c in anim.clips] == [83, 18]
    one = aj.read(DATA / "Fox" / "Fox.glb", clip="Walk", fps=24)
    np.testing.assert_allclose(one.points, anim.points[83:], atol=1e-4)
    with pytest.raises(ReadError, match="available: Survey, Walk, Run"):
        aj.read(DATA / "Fox" / "Fox.glb", clip="Gallop")
    with pytest.raises(ReadError, match="candidates: node 1 'fox'"):
        aj.read(DATA / "Fox" / "Fox.glb", mesh="nope")


@needs_data
def test_fox_animation_bakes_match_sampled_times():
    # sampling at fps=48 puts every second frame on a key: those frames equal the keys
    anim = aj.read(DATA / "Fox" / "Fox.glb", clip="Survey", fps=48)
    ref = aj.read(DATA / "Fox" / "Fox.glb", clip="Survey", fps=24)
    np.testing.assert_allclose(anim.points[::2], ref.points, atol=1e-3)


@needs_data
def test_local_space_skips_node_transform():
    path = DATA / "AnimatedMorphCube" / "AnimatedMorphCube.gltf"
    world = aj.read(path)
    local = aj.read(path, space="local")
    assert np.abs(local.points).max() < 0.05 < np.abs(world.points).max()


# -- synthetic files: every accessor feature, built here byte by byte ------------------

def _gltf(tmp_path: Path, doc: dict, blob: bytes, name: str = "t.gltf", *,
          embed: bool = True) -> Path:
    if embed:
        doc["buffers"] = [{"byteLength": len(blob), "uri": "data:application/octet-stream;"
                           "base64," + base64.b64encode(blob).decode()}]
    path = tmp_path / name
    path.write_text(json.dumps(doc))
    return path


def _tri_doc(accessors, views, attrs, extra=None):
    doc = {"asset": {"version": "2.0"}, "scene": 0, "scenes": [{"nodes": [0]}],
           "nodes": [{"mesh": 0}], "meshes": [{"primitives": [{"attributes": attrs}]}],
           "accessors": accessors, "bufferViews": views}
    doc.update(extra or {})
    return doc


def test_normalized_strided_quantized_positions(tmp_path):
    # int16 normalized positions interleaved with padding (byteStride 8): KHR_mesh_quantization
    q = np.array([[32767, 0, -32767, 0], [0, 16384, 0, 0], [-32768, 0, 0, 0]], "<i2")
    doc = _tri_doc(
        [{"bufferView": 0, "componentType": 5122, "normalized": True, "count": 3,
          "type": "VEC3"}],
        [{"buffer": 0, "byteLength": q.nbytes, "byteStride": 8}],
        {"POSITION": 0}, {"extensionsUsed": ["KHR_mesh_quantization"],
                          "extensionsRequired": ["KHR_mesh_quantization"]})
    anim = aj.read(_gltf(tmp_path, doc, q.tobytes()))
    expect = np.maximum(q[:, :3] / 32767.0, -1.0)
    np.testing.assert_allclose(anim.points[0], expect, atol=1e-7)
    assert anim.n_frames == 1 and anim.clips == ()


def test_sparse_accessor_without_buffer_view(tmp_path):
    base = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], "<f4")
    idx = np.array([2], "<u1")
    val = np.array([[0, 0, 5]], "<f4")
    blob = base.tobytes() + val.tobytes() + idx.tobytes() + b"\0\0\0"
    doc = _tri_doc(
        [{"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3"},
         {"componentType": 5126, "count": 3, "type": "VEC3",
          "sparse": {"count": 1, "indices": {"bufferView": 2, "componentType": 5121},
                     "values": {"bufferView": 1}}},
         {"bufferView": 3, "componentType": 5126, "count": 2, "type": "SCALAR"},
         {"bufferView": 4, "componentType": 5126, "count": 2, "type": "SCALAR"}],
        [{"buffer": 0, "byteLength": 36}, {"buffer": 0, "byteOffset": 36, "byteLength": 12},
         {"buffer": 0, "byteOffset": 48, "byteLength": 1},
         {"buffer": 0, "byteOffset": 52, "byteLength": 8},
         {"buffer": 0, "byteOffset": 60, "byteLength": 8}],
        {"POSITION": 0})
    doc["meshes"][0]["primitives"][0]["targets"] = [{"POSITION": 1}]
    times = np.array([0, 1], "<f4")
    weights = np.array([0, 0.5], "<f4")
    doc["animations"] = [{"samplers": [{"input": 2, "output": 3, "interpolation": "STEP"}],
                          "channels": [{"sampler": 0, "target": {"node": 0,
                                                                 "path": "weights"}}]}]
    anim = aj.read(_gltf(tmp_path, doc, blob + times.tobytes() + weights.tobytes()), fps=1)
    assert anim.n_frames == 2
    np.testing.assert_allclose(anim.points[1, 2], [0, 1, 2.5])
    np.testing.assert_allclose(anim.points[0], base)


def test_cubic_spline_weights_and_triangle_strip(tmp_path):
    base = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]], "<f4")
    tgt = np.tile(np.array([[0, 0, 1]], "<f4"), (4, 1))
    times = np.array([0, 1], "<f4")
    # (in-tangent, value, out-tangent) per key: value 0 -> 1, slopes 0: smoothstep
    out = np.array([0, 0, 0, 0, 1, 0], "<f4")
    blob = base.tobytes() + tgt.tobytes() + times.tobytes() + out.tobytes()
    doc = _tri_doc(
        [{"bufferView": 0, "componentType": 5126, "count": 4, "type": "VEC3"},
         {"bufferView": 1, "componentType": 5126, "count": 4, "type": "VEC3"},
         {"bufferView": 2, "componentType": 5126, "count": 2, "type": "SCALAR"},
         {"bufferView": 3, "componentType": 5126, "count": 6, "type": "SCALAR"}],
        [{"buffer": 0, "byteLength": 48}, {"buffer": 0, "byteOffset": 48, "byteLength": 48},
         {"buffer": 0, "byteOffset": 96, "byteLength": 8},
         {"buffer": 0, "byteOffset": 104, "byteLength": 24}],
        {"POSITION": 0})
    prim = doc["meshes"][0]["primitives"][0]
    prim["targets"] = [{"POSITION": 1}]
    prim["mode"] = 5
    doc["animations"] = [{"name": "c", "samplers": [
        {"input": 2, "output": 3, "interpolation": "CUBICSPLINE"}],
        "channels": [{"sampler": 0, "target": {"node": 0, "path": "weights"}}]}]
    anim = aj.read(_gltf(tmp_path, doc, blob), fps=4)
    u = np.arange(5) / 4
    np.testing.assert_allclose(anim.points[:, 0, 2], 3 * u**2 - 2 * u**3, atol=1e-6)
    # spec: strip triangle i is (v_i, v_{i+1+i%2}, v_{i+2-i%2})
    assert anim.face_vertex_indices.tolist() == [0, 1, 2, 1, 3, 2]


def _rot_doc(tmp_path, interp, quats, times):
    base = np.array([[1, 0, 0], [0, 1, 0], [0, 0, 1]], "<f4")
    q = np.asarray(quats, "<f4")
    t = np.asarray(times, "<f4")
    blob = base.tobytes() + t.tobytes() + q.tobytes()
    doc = _tri_doc(
        [{"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3"},
         {"bufferView": 1, "componentType": 5126, "count": t.size, "type": "SCALAR"},
         {"bufferView": 2, "componentType": 5126, "count": q.shape[0], "type": "VEC4"}],
        [{"buffer": 0, "byteLength": 36},
         {"buffer": 0, "byteOffset": 36, "byteLength": t.nbytes},
         {"buffer": 0, "byteOffset": 36 + t.nbytes, "byteLength": q.nbytes}],
        {"POSITION": 0})
    doc["nodes"] = [{"children": [1]}, {"mesh": 0}]
    doc["animations"] = [{"samplers": [{"input": 1, "output": 2, "interpolation": interp}],
                          "channels": [{"sampler": 0, "target": {"node": 0,
                                                                 "path": "rotation"}}]}]
    return _gltf(tmp_path, doc, blob)


def test_rotation_slerp_of_parent_node():
    import tempfile

    with tempfile.TemporaryDirectory() as d:
        s = np.sqrt(0.5)
        # 0 -> 90 degrees about z (as -q: slerp must take the short way)
        path = _rot_doc(Path(d), "LINEAR", [[0, 0, 0, 1], [0, 0, -s, -s]], [0, 1])
        anim = aj.read(path, fps=2)
    half = np.deg2rad(45)
    np.testing.assert_allclose(anim.points[1, 0], [np.cos(half), np.sin(half), 0], atol=1e-6)
    np.testing.assert_allclose(anim.points[2, 0], [0, 1, 0], atol=1e-6)


def test_step_rotation(tmp_path):
    s = np.sqrt(0.5)
    anim = aj.read(_rot_doc(tmp_path, "STEP", [[0, 0, 0, 1], [0, 0, s, s]], [0, 1]), fps=2)
    np.testing.assert_allclose(anim.points[1, 0], [1, 0, 0], atol=1e-6)
    np.testing.assert_allclose(anim.points[2, 0], [0, 1, 0], atol=1e-6)


def test_glb_container_and_two_materials_share_vertices(tmp_path):
    base = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]], "<f4")
    i1 = np.array([0, 1, 2], "<u2")
    i2 = np.array([2, 1, 3], "<u2")
    blob = base.tobytes() + i1.tobytes() + i2.tobytes()
    doc = _tri_doc(
        [{"bufferView": 0, "componentType": 5126, "count": 4, "type": "VEC3"},
         {"bufferView": 1, "componentType": 5123, "count": 3, "type": "SCALAR"},
         {"bufferView": 1, "byteOffset": 6, "componentType": 5123, "count": 3,
          "type": "SCALAR"}],
        [{"buffer": 0, "byteLength": 48}, {"buffer": 0, "byteOffset": 48, "byteLength": 12}],
        {"POSITION": 0})
    doc["meshes"][0]["primitives"] = [
        {"attributes": {"POSITION": 0}, "indices": 1, "material": 0},
        {"attributes": {"POSITION": 0}, "indices": 2, "material": 1}]
    doc["buffers"] = [{"byteLength": len(blob)}]
    js = json.dumps(doc).encode()
    js += b" " * (-len(js) % 4)
    blob += b"\0" * (-len(blob) % 4)
    glb = (struct.pack("<III", 0x46546C67, 2, 28 + len(js) + len(blob))
           + struct.pack("<II", len(js), 0x4E4F534A) + js
           + struct.pack("<II", len(blob), 0x004E4942) + blob)
    path = tmp_path / "two.glb"
    path.write_bytes(glb)
    anim = aj.read(path)
    assert anim.n_points == 4
    assert anim.face_vertex_indices.tolist() == [0, 1, 2, 2, 1, 3]


def test_external_buffer_inside_folder(tmp_path):
    base = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], "<f4")
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / "g e o.bin").write_bytes(base.tobytes())
    doc = _tri_doc([{"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3"}],
                   [{"buffer": 0, "byteLength": 36}], {"POSITION": 0})
    doc["buffers"] = [{"byteLength": 36, "uri": "sub/g%20e%20o.bin"}]
    anim = aj.read(_gltf(tmp_path, doc, b"", embed=False))
    np.testing.assert_allclose(anim.points[0], base)


_CT = {5120: "<i1", 5121: "<u1", 5122: "<i2", 5123: "<u2", 5125: "<u4", 5126: "<f4"}


@settings(max_examples=60, deadline=None)
@given(ctype=st.sampled_from(sorted(_CT)), ncomp=st.sampled_from([1, 2, 3, 4]),
       count=st.integers(1, 9), pad=st.integers(0, 3), normalized=st.booleans(),
       sparse_n=st.integers(0, 3), seed=st.integers(0, 2**16))
def test_accessor_decoding_matches_spec(ctype, ncomp, count, pad, normalized, sparse_n, seed):
    from assetjump.formats.gltf.accessors import Document

    dt = np.dtype(_CT[ctype])
    rng = np.random.default_rng(seed)
    if dt.kind == "f":
        normalized = False
        vals = rng.standard_normal((count, ncomp)).astype(dt)
    else:
        info = np.iinfo(dt)
        vals = rng.integers(info.min, int(info.max) + 1, (count, ncomp)).astype(dt)
    elem = dt.itemsize * ncomp
    stride = -(-elem // 4) * 4 + 4 * pad  # multiple of 4, >= element size
    buf = bytearray(stride * count + 16)
    for i in range(count):
        buf[8 + i * stride: 8 + i * stride + elem] = vals[i].tobytes()
    acc = {"bufferView": 0, "byteOffset": 8, "componentType": ctype, "count": count,
           "type": ["SCALAR", "VEC2", "VEC3", "VEC4"][ncomp - 1], "normalized": normalized}
    views = [{"buffer": 0, "byteLength": len(buf), "byteStride": stride}]
    expect = vals.astype(np.float64)
    sparse_n = min(sparse_n, count)
    if sparse_n:
        idx = np.sort(rng.choice(count, sparse_n, replace=False)).astype("<u2")
        sub = vals[::-1][:sparse_n].copy()
        off = len(buf)
        buf += idx.tobytes() + b"\0" * (-idx.nbytes % 4)
        voff = len(buf)
        buf += sub.tobytes()
        views += [{"buffer": 0, "byteOffset": off, "byteLength": idx.nbytes},
                  {"buffer": 0, "byteOffset": voff, "byteLength": sub.nbytes}]
        acc["sparse"] = {"count": sparse_n,
                         "indices": {"bufferView": 1, "componentType": 5123},
                         "values": {"bufferView": 2}}
        expect[idx.astype(int)] = sub.astype(np.float64)
    if normalized:  # glTF 2.0 spec: signed max(c / (2^(b-1) - 1), -1), unsigned c / (2^b - 1)
        expect = np.maximum(expect / np.iinfo(dt).max, -1.0)
    doc = Document(Path("mem.gltf"), {"asset": {"version": "2.0"}, "accessors": [acc],
                                      "bufferViews": views,
                                      "buffers": [{"byteLength": len(buf)}]},
                   glb_bin=bytes(buf))
    got = doc.accessor(0)
    assert got.dtype == np.float32 and got.shape == (count, ncomp)
    np.testing.assert_allclose(got, expect.astype(np.float32), rtol=1e-6)
    raw = doc.accessor(0, as_float=False)
    assert raw.dtype == dt


def _skin_morph_doc(tmp_path, interp):
    """One joint rotating 0 -> 90 degrees about z, one morph target pushing +x, weights 0 -> 1."""
    s = np.sqrt(0.5)
    base = np.array([[1, 0, 0], [0, 1, 0], [0, 0, 1]], "<f4")
    tgt = np.array([[1, 0, 0], [1, 0, 0], [1, 0, 0]], "<f4")
    joints = np.zeros((3, 4), "<u1")
    wts = np.tile(np.array([[1, 0, 0, 0]], "<f4"), (3, 1))
    t = np.array([0, 1], "<f4")
    q = [[0, 0, 0, 1], [0, 0, s, s]]
    if interp == "CUBICSPLINE":  # zero tangents around each value
        q = [[0, 0, 0, 0], q[0], [0, 0, 0, 0], [0, 0, 0, 0], q[1], [0, 0, 0, 0]]
    rot = np.asarray(q, "<f4")
    w = np.array([0, 1], "<f4")
    parts = [base, tgt, joints, wts, t, rot, w]
    views, blob = [], b""
    for a in parts:
        views.append({"buffer": 0, "byteOffset": len(blob), "byteLength": a.nbytes})
        blob += a.tobytes() + b"\0" * (-a.nbytes % 4)
    acc = [
        {"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3"},
        {"bufferView": 1, "componentType": 5126, "count": 3, "type": "VEC3"},
        {"bufferView": 2, "componentType": 5121, "count": 3, "type": "VEC4"},
        {"bufferView": 3, "componentType": 5126, "count": 3, "type": "VEC4"},
        {"bufferView": 4, "componentType": 5126, "count": 2, "type": "SCALAR"},
        {"bufferView": 5, "componentType": 5126, "count": rot.shape[0], "type": "VEC4"},
        {"bufferView": 6, "componentType": 5126, "count": 2, "type": "SCALAR"}]
    doc = _tri_doc(acc, views, {"POSITION": 0, "JOINTS_0": 2, "WEIGHTS_0": 3})
    doc["meshes"][0]["primitives"][0]["targets"] = [{"POSITION": 1}]
    # the mesh node's own transform must be ignored for a skinned mesh
    doc["nodes"] = [{"mesh": 0, "skin": 0, "translation": [50, 0, 0]}, {"name": "joint"}]
    doc["scenes"] = [{"nodes": [0, 1]}]
    doc["skins"] = [{"joints": [1]}]
    doc["animations"] = [{"name": "bend", "samplers": [
        {"input": 4, "output": 5, "interpolation": interp},
        {"input": 4, "output": 6, "interpolation": "LINEAR"}],
        "channels": [{"sampler": 0, "target": {"node": 1, "path": "rotation"}},
                     {"sampler": 1, "target": {"node": 0, "path": "weights"}}]}]
    return _gltf(tmp_path, doc, blob)


@pytest.mark.parametrize("interp", ["LINEAR", "CUBICSPLINE"])
def test_morph_and_skin_together(tmp_path, interp):
    anim = aj.read(_skin_morph_doc(tmp_path, interp), fps=2)
    assert anim.metadata["skinned"] and anim.n_frames == 3
    # t = 1: vertex 0 is (1,0,0) + (1,0,0) = (2,0,0), rotated 90 degrees: (0,2,0)
    np.testing.assert_allclose(anim.points[2, 0], [0, 2, 0], atol=1e-6)
    np.testing.assert_allclose(anim.points[2, 2], [0, 1, 1], atol=1e-6)
    # t = 0.5: weight 0.5 and 45 degrees (slerp; cubic with zero tangents is symmetric too)
    c = np.cos(np.pi / 4)
    np.testing.assert_allclose(anim.points[1, 0], [1.5 * c, 1.5 * c, 0], atol=1e-6)


def test_matrix_accessors_with_column_padding():
    from assetjump.formats.gltf.accessors import Document

    # MAT2 of normalized uint8: each 2-byte column padded to 4 bytes (glTF 2.0 3.6.2.4)
    m2 = bytes([255, 0, 0, 0, 51, 102, 0, 0])  # columns (1, 0) and (0.2, 0.4)
    # MAT3 of int16: each 6-byte column padded to 8 bytes
    cols = np.array([[1, 2, 3], [4, 5, 6], [7, 8, 9]], "<i2")
    m3 = b"".join(c.tobytes() + b"\0\0" for c in cols)
    blob = m2 + m3
    doc = Document(Path("mem.gltf"), {
        "asset": {"version": "2.0"},
        "accessors": [
            {"bufferView": 0, "componentType": 5121, "normalized": True, "count": 1,
             "type": "MAT2"},
            {"bufferView": 0, "byteOffset": 8, "componentType": 5122, "count": 1,
             "type": "MAT3"}],
        "bufferViews": [{"buffer": 0, "byteLength": len(blob)}],
        "buffers": [{"byteLength": len(blob)}]}, glb_bin=blob)
    np.testing.assert_allclose(doc.accessor(0)[0], [[1, 0.2], [0, 0.4]], atol=1e-7)
    np.testing.assert_array_equal(doc.accessor(1)[0], cols.T)  # row-major from column-major


@settings(max_examples=40, deadline=None)
@given(c=st.integers(1, 24), n=st.integers(1, 300), seed=st.integers(0, 2**32 - 1),
       per_vertex=st.booleans())
def test_eigenframes_from_targets_one_at_a_time_are_the_stacked_floats(c, n, seed, per_vertex):
    """``read_analysis`` undoes the weight remap one eigenframe at a time: the floats are
    those of the stacked float64 formulation it replaced (division, then the offsets'
    sum in k order as ``np.einsum`` takes it)."""
    from assetjump.formats.gltf.extras import _unremapped

    rng = np.random.default_rng(seed)
    targets = (rng.standard_normal((c, n, 3)) * 10.0 ** rng.uniform(-3, 3, (c, 1, 1))
               ).astype(np.float32)
    offset, scale = rng.standard_normal(c), rng.uniform(0.01, 10, c) * rng.choice([-1, 1], c)
    inv = rng.uniform(0.2, 5, n) if per_vertex else None
    stacked = targets.astype(np.float64) / scale[:, None, None]
    if inv is not None:
        stacked = stacked / inv[None, :, None]
    eig, shift = _unremapped(targets, offset, scale, inv)
    np.testing.assert_array_equal(eig, stacked.astype(np.float32))
    np.testing.assert_array_equal(shift, np.einsum("k,kvi->vi", offset, stacked))

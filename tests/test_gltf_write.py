"""glTF export: analyses, sequences and animations, read back and checked independently.

Analyses are built here with a plain SVD (not the analysis engine) so the format is tested
on its own; the last tests repeat the round trip with the real engines when they exist.
"""

from __future__ import annotations

import base64
import json
import shutil
import struct
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import assetjump as aj
from assetjump.analysis.result import Analysis, LoopTable
from assetjump.animation import Clip
from assetjump.errors import ReadError
from assetjump.formats import gltf
from assetjump.formats.gltf import extras, validation
from assetjump.synthesis.sequence import TRANSITION_DTYPE, Sequence
from assetjump.testing import synthetic

SCHEMA = Path(__file__).parents[1] / "schemas" / "gltf" / "assetjump-extras.schema.json"


def make_analysis(anim: aj.Animation, c: int = 4, cv: int = 2) -> Analysis:
    """A small but complete Analysis by SVD, with a toy jump map and loop table."""
    from scipy import sparse

    l, n = anim.n_frames, anim.n_points
    x = anim.points.reshape(l, -1).astype(np.float64)
    mean = x.mean(0)
    _, s, vt = np.linalg.svd(x - mean, full_matrices=False)
    eig = vt[:c]
    w = (x - mean) @ eig.T
    v = np.gradient(x, axis=0)
    vmean = v.mean(0)
    _, _, vvt = np.linalg.svd(v - vmean, full_matrices=False)
    veig = vvt[:cv]
    vw = (v - vmean) @ veig.T
    nrm = anim.normals_or_computed().reshape(l, -1).astype(np.float64)
    nmean = nrm.mean(0)
    noff = np.linalg.lstsq(w, nrm - nmean, rcond=None)[0]
    # jump map: the three closest successors-of-i, no self loops, rows sum to 1
    d = np.linalg.norm(w[:, None] - w[None], axis=-1)
    rows, cols, vals = [], [], []
    for i in range(l):
        succ = d[min(i + 1, l - 1)].copy()
        succ[i] = np.inf
        top = np.argsort(succ, kind="stable")[:3]
        p = np.exp(-succ[top] / (d.mean() + 1e-9))
        rows += [i] * 3
        cols += top.tolist()
        vals += (p / p.sum()).tolist()
    jm = sparse.csr_matrix((vals, (rows, cols)), shape=(l, l))
    loops = [(5, 0.5, [(4, 0)]), (9, 0.25, [(8, 0)]), (12, 1.5, [(9, 2), (6, 1)])]
    lt = LoopTable(np.array([x[0] for x in loops], np.int32),
                   np.array([x[1] for x in loops]),
                   np.array([0, 1, 2, 4], np.int32),
                   np.array([j for x in loops for j in x[2]], np.int32).reshape(-1, 2), 16)
    return Analysis(
        mean=mean.reshape(n, 3).astype(np.float32),
        eigenframes=eig.reshape(c, n, 3).astype(np.float32), weights=w.astype(np.float32),
        eigenvalues=(s[:c] ** 2 / l), explained_variance=s[:c] ** 2 / (s**2).sum(),
        velocity_mean=vmean.reshape(n, 3).astype(np.float32),
        velocity_eigenframes=veig.reshape(cv, n, 3).astype(np.float32),
        velocity_weights=vw.astype(np.float32),
        normal_mean=nmean.reshape(n, 3).astype(np.float32),
        normal_offsets=noff.reshape(c, n, 3).astype(np.float32), jump_map=jm, loop_table=lt,
        errors={"E": 1.5, "per_frame": {"E": 0.1}}, compression_ratio=3.25,
        clips=anim.clips, topology=anim.topology, times=anim.times,
        frame_rate=anim.frame_rate, options={"n_components": c, "sigma": {"relative": 0.1}},
        diagnostics={"dead_ends": []}, metadata={"source": "synthetic"}, name=anim.name)


def make_sequence(an: Analysis, n: int = 40, loop: bool = False) -> Sequence:
    frames = np.concatenate([np.arange(10, 10 + n // 2), np.arange(3, 3 + n - n // 2)])
    frames = np.clip(frames, 0, an.n_frames - 1).astype(np.int32)
    w = an.weights[frames].copy()
    frames[n // 2] = -1  # one blended frame
    w[n // 2] = 0.5 * (w[n // 2 - 1] + w[n // 2 + 1])
    tr = np.zeros(1, TRANSITION_DTYPE)
    tr[0] = (10 + n // 2 - 1, 3, n // 2, 1, 0.75)
    return Sequence(frames, w.astype(np.float32), tr, an, seed=7, is_loop=loop,
                    frame_rate=an.frame_rate, options={"blend": 1})


@pytest.fixture(scope="module")
def anim() -> aj.Animation:
    return synthetic.multi_clip(n_points=150, frames=(24, 18, 14), seed=3)


@pytest.fixture(scope="module")
def analysis(anim) -> Analysis:
    return make_analysis(anim)


def _doc(path: Path) -> tuple[dict, bytes]:
    raw = path.read_bytes()
    if raw[:4] == b"glTF":
        n = struct.unpack_from("<I", raw, 12)[0]
        doc = json.loads(raw[20:20 + n])
        return doc, raw[20 + n + 8:]
    doc = json.loads(raw)
    uri = doc["buffers"][0]["uri"]
    return doc, base64.b64decode(uri.split(",", 1)[1])


def _acc(doc: dict, blob: bytes, i: int) -> np.ndarray:
    """Independent dense decode of a float accessor (with the sparse case)."""
    a = doc["accessors"][i]
    n = {"SCALAR": 1, "VEC3": 3, "VEC4": 4}[a["type"]]
    if "bufferView" in a:
        bv = doc["bufferViews"][a["bufferView"]]
        off = bv.get("byteOffset", 0) + a.get("byteOffset", 0)
        out = np.frombuffer(blob, "<f4", a["count"] * n, off).reshape(-1, n).copy()
    else:
        out = np.zeros((a["count"], n), np.float32)
    if "sparse" in a:
        sp = a["sparse"]
        ib = doc["bufferViews"][sp["indices"]["bufferView"]]
        vb = doc["bufferViews"][sp["values"]["bufferView"]]
        idx = np.frombuffer(blob, "<u4", sp["count"], ib["byteOffset"])
        out[idx] = np.frombuffer(blob, "<f4", sp["count"] * n, vb["byteOffset"]).reshape(-1, n)
    return out


@pytest.mark.parametrize("suffix", [".glb", ".gltf"])
def test_analysis_round_trip(tmp_path, analysis, suffix):
    path = aj.write(analysis, tmp_path / f"a.jump{suffix}")
    assert sorted(p.name for p in tmp_path.iterdir()) == [f"a.jump{suffix}"]  # self-contained
    back = aj.read_analysis(path)
    np.testing.assert_allclose(back.eigenframes, analysis.eigenframes, atol=2e-6)
    np.testing.assert_allclose(back.mean, analysis.mean, atol=1e-5)
    np.testing.assert_array_equal(back.weights, analysis.weights)
    np.testing.assert_array_equal(back.velocity_weights, analysis.velocity_weights)
    np.testing.assert_array_equal(back.velocity_eigenframes, analysis.velocity_eigenframes)
    np.testing.assert_array_equal(back.normal_mean, analysis.normal_mean)
    np.testing.assert_allclose(back.normal_offsets, analysis.normal_offsets, atol=1e-5)
    assert (back.jump_map != analysis.jump_map).nnz == 0
    for a, b in zip(back.loop_table, analysis.loop_table):
        assert a == b
    assert back.loop_table.max_length == 16
    assert back.clips == analysis.clips
    np.testing.assert_array_equal(back.topology.face_vertex_counts,
                                  analysis.topology.face_vertex_counts)
    np.testing.assert_array_equal(back.topology.face_vertex_indices,
                                  analysis.topology.face_vertex_indices)
    np.testing.assert_array_equal(back.times, analysis.times)
    assert back.options == analysis.options and back.errors == analysis.errors
    assert back.compression_ratio == analysis.compression_ratio


def test_analysis_file_layout(tmp_path, analysis):
    path = aj.write(analysis, tmp_path / "a.glb")
    doc, blob = _doc(path)
    assert doc["asset"]["generator"].startswith("assetjump ")
    mesh = doc["meshes"][0]
    prim = mesh["primitives"][0]
    c = analysis.n_components
    assert len(prim["targets"]) == c and len(mesh["weights"]) == c
    assert mesh["extras"]["targetNames"] == [f"eigenframe_{k + 1}" for k in range(c)]
    for t in prim["targets"]:
        pos = _acc(doc, blob, t["POSITION"])
        a = doc["accessors"][t["POSITION"]]
        # shortest decimal forms: exact once read back as float32
        np.testing.assert_array_equal(np.float32(a["min"]), pos.min(0))
        np.testing.assert_array_equal(np.float32(a["max"]), pos.max(0))
    # weights animations: one per clip, every influence in [0, 1], reproducing the frames
    assert [an["name"] for an in doc["animations"]] == [c_.name for c_ in analysis.clips]
    block = doc["nodes"][0]["extras"]["assetjump"]
    base = _acc(doc, blob, prim["attributes"]["POSITION"]).astype(np.float64)
    tgt = np.stack([_acc(doc, blob, t["POSITION"]) for t in prim["targets"]]).astype(float)
    for anim_json, clip in zip(doc["animations"], analysis.clips):
        smp = anim_json["samplers"][0]
        u = _acc(doc, blob, smp["output"]).reshape(-1, c)
        assert u.shape[0] == len(clip)
        assert u.min() >= 0 and u.max() <= 1
        pts = base + np.einsum("fk,kvi->fvi", u, tgt)
        ref = analysis.reconstruct_points(analysis.weights[clip.start:clip.stop])
        np.testing.assert_allclose(pts, ref, atol=1e-5)
    offset = np.array(block["weightRemap"]["offset"])
    scale = np.array(block["weightRemap"]["scale"])
    np.testing.assert_allclose(offset, analysis.weights.min(0), rtol=1e-6)
    # the formats' one exact remap: the smallest power of two covering the range
    rng = analysis.weights.max(0).astype(np.float64) - offset
    assert np.all(np.log2(scale) == np.round(np.log2(scale)))
    assert np.all(scale >= rng) and np.all(scale < 2 * rng)


def test_extras_match_schema(tmp_path, analysis):
    jsonschema = pytest.importorskip("jsonschema")
    schema = json.loads(SCHEMA.read_text())
    jsonschema.Draft202012Validator.check_schema(schema)
    seq = make_sequence(analysis, loop=True)
    for obj, name in ((analysis, "a.glb"), (seq, "s.glb"), (analysis.clips and seq, "p.gltf")):
        opts = {"bake": "points"} if name == "p.gltf" else {}
        path = aj.write(obj, tmp_path / name, **opts)
        block = _doc(path)[0]["nodes"][0]["extras"]["assetjump"]
        jsonschema.validate(block, schema)
        assert [m for m in gltf.extras_messages(path) if m["severity"] == "error"] == []
    bad = json.loads(json.dumps(block))
    bad["formatVersion"] = 99
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate(bad, schema)


def test_extras_checks_catch_inconsistency(tmp_path, analysis):
    path = aj.write(analysis, tmp_path / "a.gltf")
    doc = json.loads(path.read_text())
    block = doc["nodes"][0]["extras"]["assetjump"]
    doc["accessors"][block["accessors"]["jumpMap.indptr"]]["count"] -= 1
    block["weightRemap"]["scale"][0] = 0
    path.write_text(json.dumps(doc))
    codes = {m["code"] for m in gltf.extras_messages(path)}
    assert {"ASSETJUMP_JUMPMAP", "ASSETJUMP_REMAP"} <= codes


def test_analysis_file_reads_as_the_reconstruction(tmp_path, analysis):
    path = aj.write(analysis, tmp_path / "a.glb")
    anim = aj.read(path)
    assert anim.n_frames == analysis.n_frames and anim.frame_rate == analysis.frame_rate
    assert anim.clips == analysis.clips
    np.testing.assert_allclose(anim.points, analysis.reconstruct_points(analysis.weights),
                               atol=1e-5)
    assert anim.face_vertex_counts.tolist() == analysis.topology.face_vertex_counts.tolist()


@pytest.mark.parametrize("loop", [False, True])
def test_sequence_weights(tmp_path, analysis, loop):
    seq = make_sequence(analysis, loop=loop)
    path = aj.write(seq, tmp_path / "s.glb")
    doc, blob = _doc(path)
    (anim_json,) = doc["animations"]
    c = analysis.n_components
    u = _acc(doc, blob, anim_json["samplers"][0]["output"]).reshape(-1, c)
    t = _acc(doc, blob, anim_json["samplers"][0]["input"]).ravel()
    assert u.shape[0] == seq.n_frames + loop
    if loop:
        np.testing.assert_array_equal(u[-1], u[0])
        assert t[-1] == np.float32(seq.n_frames / seq.frame_rate)
    block = doc["nodes"][0]["extras"]["assetjump"]
    assert block["kind"] == "sequence" and block["isLoop"] is loop
    assert block["sourceFrames"] == seq.source_frames.tolist()
    assert block["transitions"]["to"] == [3]
    back = aj.read(path)
    assert back.n_frames == seq.n_frames  # the closing key is dropped again
    np.testing.assert_allclose(back.points, analysis.reconstruct_points(seq.weights), atol=1e-5)


def test_sequence_weights_outside_analysis_range_widen_remap(tmp_path, analysis):
    seq = make_sequence(analysis)
    w = seq.weights.copy()
    w[5] *= 3  # beyond every analysis frame
    seq2 = Sequence(seq.source_frames.copy(), w, seq.transitions.copy(), analysis,
                    frame_rate=seq.frame_rate)
    back = aj.read(aj.write(seq2, tmp_path / "s.glb"))
    np.testing.assert_allclose(back.points, analysis.reconstruct_points(w), atol=2e-5)


@pytest.mark.parametrize("loop", [False, True])
def test_sequence_points_bake(tmp_path, analysis, loop):
    seq = make_sequence(analysis, n=20, loop=loop)
    path = aj.write(seq, tmp_path / "p.glb", bake="points")
    doc, _ = _doc(path)
    assert len(doc["meshes"][0]["primitives"][0]["targets"]) == seq.n_frames - 1
    assert "sparse" in doc["accessors"][doc["animations"][0]["samplers"][0]["output"]]
    back = aj.read(path)
    assert back.n_frames == seq.n_frames
    np.testing.assert_allclose(back.points, analysis.reconstruct_points(seq.weights), atol=1e-5)


def test_animation_points_round_trip(tmp_path, anim):
    path = aj.write(anim, tmp_path / "anim.glb")
    back = aj.read(path)
    np.testing.assert_allclose(back.points, anim.points, atol=1e-6)
    assert back.clips == anim.clips
    np.testing.assert_allclose(back.times, anim.times, atol=1e-6)
    assert back.face_vertex_counts.tolist() == anim.face_vertex_counts.tolist()
    assert back.face_vertex_indices.tolist() == anim.face_vertex_indices.tolist()
    np.testing.assert_allclose(back.normals, anim.normals, atol=1e-5)
    with pytest.raises(aj.WriteError, match="bake='points'"):
        aj.write(anim, tmp_path / "x.glb", bake="weights")


def test_deterministic_bytes(tmp_path, analysis):
    seq = make_sequence(analysis, loop=True)
    for obj in (analysis, seq):
        a = aj.write(obj, tmp_path / "one.glb").read_bytes()
        b = aj.write(obj, tmp_path / "two.glb").read_bytes()
        assert a == b
    assert len(list(tmp_path.iterdir())) == 2


def test_constant_component_and_single_frame_clip(tmp_path):
    base = synthetic.wave(n_frames=12, n_points=40, seed=1)
    anim = aj.Animation(base.points, base.face_vertex_counts, base.face_vertex_indices,
                        clips=(Clip("a", 0, 11), Clip("b", 11, 12)))
    an = make_analysis(anim, c=3, cv=1)
    w = an.weights.copy()
    w[:, 2] = 0.25  # a constant component must not divide by a zero range
    an = Analysis(**{**an.__dict__, "weights": w})
    back = aj.read_analysis(aj.write(an, tmp_path / "c.glb"))
    np.testing.assert_array_equal(back.weights, w)
    np.testing.assert_allclose(back.eigenframes, an.eigenframes, atol=2e-6)


@settings(max_examples=40, deadline=None)
@given(st.lists(st.lists(st.floats(-1e3, 1e3, width=32), min_size=3, max_size=3),
                min_size=1, max_size=12))
def test_remap_maps_into_unit_interval_and_preserves_geometry(rows):
    w = np.asarray(rows, np.float32)
    offset, scale = extras._remap(w)
    u = extras._influences(w, offset, scale)
    assert u.min() >= 0 and u.max() <= 1
    # w = offset + scale * u, to float32 precision of the range
    np.testing.assert_allclose(offset + scale * u, w, atol=1e-6 * (np.abs(w).max() + 1) * 8)



@settings(max_examples=40, deadline=None)
@given(st.lists(st.floats(width=32, allow_nan=False), min_size=64, max_size=160),
       st.integers(-40, 38))
def test_f32_json_is_the_nine_digit_decimal_of_each_value(values, exponent):
    """The vectorised rounding of accessor bounds equals formatting each value with .9g
    (what the JSON has always held), for any float32, ties and extremes included."""
    from assetjump.formats.gltf.build import f32_json

    v = np.asarray(values, np.float32)
    with np.errstate(over="ignore"):  # infinities are values too
        v[::3] = (v[::3].astype(np.float64) * 10.0 ** exponent).astype(np.float32)
    expected = [float(f"{x:.9g}") for x in v.astype(np.float64).tolist()]
    got = f32_json(v)
    assert json.dumps(got) == json.dumps(expected)
    assert [np.signbit(x) for x in got] == [np.signbit(x) for x in expected]
    np.testing.assert_array_equal(np.float32(got), v)  # round trip to the same float32


@settings(max_examples=40, deadline=None)
@given(st.lists(st.tuples(st.integers(0, 30), st.integers(1, 12)), min_size=1, max_size=8),
       st.integers(0, 3))
def test_range_bounds_equal_each_ranges_own_min_max(spans, n_targets):
    """The batched part bounds are each range's own min/max, whether ranges tile the
    points, overlap, repeat or leave gaps (also after the last range)."""
    from assetjump.animation import Topology
    from assetjump.formats.gltf import writing
    from assetjump.formats.gltf.build import f32_json

    rng = np.random.default_rng(len(spans) * 7 + n_targets)
    n = 45
    morph = writing._Morph("m", rng.standard_normal((n, 3)).astype(np.float32), None,
                           rng.standard_normal((n_targets, n, 3)).astype(np.float32), None,
                           Topology(np.zeros(0, np.int32), np.zeros(0, np.int32)), [],
                           np.zeros(n_targets, np.float32))
    ranges = [(a, min(a + k, n)) for a, k in spans]
    got = writing._range_bounds(morph, ranges)
    assert set(got) == set(ranges)
    for p0, p1 in ranges:
        a = np.concatenate([morph.base[None], morph.tpos])[:, p0:p1]
        assert got[(p0, p1)] == [(f32_json(lo), f32_json(hi))
                                 for lo, hi in zip(a.min(axis=1), a.max(axis=1))]


def test_builder_writes_every_chunk_when_writev_writes_less(tmp_path, monkeypatch):
    """The GLB buffer is written chunk list by chunk list; a short ``writev`` (allowed by
    POSIX) resumes where it stopped, so the file is the joined chunks."""
    import os

    from assetjump.formats.gltf import build

    if not hasattr(os, "writev"):
        pytest.skip("no os.writev on this platform (chunks are written one by one)")
    real = os.writev
    calls = []

    def short(fd, buffers):
        calls.append(len(buffers))
        return real(fd, [bytes(b"".join(bytes(x) for x in buffers)[:1000])])

    rng = np.random.default_rng(3)
    b = build.Builder({"asset": {"version": "2.0"}})
    for k in range(5):
        b.accessor(rng.standard_normal((100 + k, 3)).astype(np.float32))
    monkeypatch.setattr(build, "_IOV_MAX", 2)
    monkeypatch.setattr(os, "writev", short)
    b.write(tmp_path / "a.glb", binary=True)
    raw = (tmp_path / "a.glb").read_bytes()
    n = struct.unpack_from("<I", raw, 12)[0]
    assert raw[20 + n + 8:] == b.blob() and len(calls) > 5
    assert struct.unpack_from("<I", raw, 8)[0] == len(raw)

VALIDATOR = validation._tools_dir() is not None and shutil.which("node") is not None


@pytest.mark.skipif(not VALIDATOR, reason="node or tests/js/node_modules/gltf-validator missing "
                    "(npm ci --prefix tests/js)")
def test_khronos_validator_clean_on_everything_we_write(tmp_path, analysis, anim):
    seq = make_sequence(analysis, loop=True)
    files = [aj.write(analysis, tmp_path / "a.glb"), aj.write(analysis, tmp_path / "a.gltf"),
             aj.write(seq, tmp_path / "s.glb"), aj.write(seq, tmp_path / "p.glb", bake="points"),
             aj.write(make_sequence(analysis), tmp_path / "s2.gltf"),
             aj.write(anim, tmp_path / "anim.glb")]
    reports = gltf.khronos_validate_many(files)  # one node process for all
    for f, msgs in zip(files, reports):
        assert msgs == [], (f.name, msgs)
        assert gltf.extras_messages(f) == [], f.name
    assert gltf.validate(files[0]) == []  # the public entry point, once


def test_read_analysis_survives_pruned_or_renumbered_side_accessors(tmp_path, analysis):
    path = aj.write(analysis, tmp_path / "a.gltf")
    doc = json.loads(path.read_text())
    block = doc["nodes"][0]["extras"]["assetjump"]
    # a tool that drops accessors referenced only from extras (gltf-transform prune)
    for key in ("velocityMean", "velocityEigenframes", "velocityWeights"):
        doc["accessors"][block["accessors"][key]] = {
            "componentType": 5126, "count": 1, "type": "SCALAR", "name": "pruned"}
    path.write_text(json.dumps(doc))
    back = aj.read_analysis(path)
    assert back.n_velocity_components == 0
    np.testing.assert_array_equal(back.normal_mean, analysis.normal_mean)
    np.testing.assert_array_equal(back.weights, analysis.weights)


def test_read_analysis_of_a_file_from_before_the_accessor_names(tmp_path, analysis):
    # earlier writers left the side accessors unnamed: their stored indices still hold
    path = aj.write(analysis, tmp_path / "a.gltf")
    doc = json.loads(path.read_text())
    for a in doc["accessors"]:
        if str(a.get("name", "")).startswith("assetjump."):
            del a["name"]
    path.write_text(json.dumps(doc))
    back = aj.read_analysis(path)
    assert back.n_velocity_components == analysis.n_velocity_components > 0
    np.testing.assert_array_equal(back.velocity_weights, analysis.velocity_weights)
    np.testing.assert_array_equal(back.velocity_eigenframes, analysis.velocity_eigenframes)
    np.testing.assert_array_equal(back.normal_mean, analysis.normal_mean)


def _set_stored(path: Path, key: str, values: np.ndarray | None = None,
                count: int | None = None) -> None:
    """Overwrite the stored accessor ``assetjump.<key>`` of a .gltf: its first values, or
    its element count."""
    doc = json.loads(path.read_text())
    acc = next(a for a in doc["accessors"] if a.get("name") == f"assetjump.{key}")
    if count is not None:
        acc["count"] = count
    if values is not None:
        uri = doc["buffers"][0]["uri"]
        head, data = uri.split(",", 1)
        blob = bytearray(base64.b64decode(data))
        start = doc["bufferViews"][acc["bufferView"]]["byteOffset"] + acc.get("byteOffset", 0)
        raw = values.tobytes()
        blob[start:start + len(raw)] = raw
        doc["buffers"][0]["uri"] = head + "," + base64.b64encode(bytes(blob)).decode()
    path.write_text(json.dumps(doc))


@pytest.mark.parametrize(("key", "values", "count", "message"), [
    ("loopTable.jumps", np.uint16([60000]), None, "loopTable: the loop table's"),
    ("loopTable.jumps", None, -1, "loopTable: the loop table's"),
    ("jumpMap.indices", np.uint16([60000]), None, r"jump_map.indices: index outside"),
    ("jumpMap.data", np.float64([np.nan]).view(np.uint32), None, "jump_map.data: non-finite"),
])
def test_read_analysis_refuses_a_bad_loop_table(tmp_path, analysis, key, values, count,
                                                 message):
    path = aj.write(analysis, tmp_path / "a.gltf")
    if count is not None:
        doc = json.loads(path.read_text())
        count += next(a for a in doc["accessors"] if a.get("name") == f"assetjump.{key}"
                      )["count"]
    _set_stored(path, key, values, count)
    with pytest.raises(ReadError, match=message):
        aj.read_analysis(path)

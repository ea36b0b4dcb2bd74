"""glTF skinning: the matrix-product path against the float64 reference, and bad skins.

Bad input never crashes and never gives NaN points: weights are normalised like three.js
(``normalizeSkinWeights``) or refused naming the accessor, as are joints beyond the skin and
malformed or singular inverse bind matrices.
"""

from __future__ import annotations

import base64
import json
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy import sparse

import assetjump as aj
from assetjump.errors import ReadError
from assetjump.formats.gltf import skin as sk

# -- the product path equals the reference -------------------------------------------


def _random_mats(rng: np.random.Generator, f: int, j: int) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    m = np.zeros((f, j, 4, 4))
    m[..., :3, :3] = Rotation.random(f * j, random_state=rng.integers(1 << 31)).as_matrix(
    ).reshape(f, j, 3, 3) * rng.uniform(0.5, 2.0, (f, j, 1, 3))
    m[..., :3, 3] = rng.normal(0, 1, (f, j, 3))
    m[..., 3, 3] = 1
    return m


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(n_verts=st.integers(1, 60), n_joints=st.integers(1, 20), n_frames=st.integers(1, 9),
       k=st.integers(1, 4), morphed=st.booleans(), block=st.sampled_from([1 << 6, 1 << 20]),
       seed=st.integers(0, 2**31 - 1))
def test_linear_blend_equals_the_float64_reference(n_verts, n_joints, n_frames, k, morphed,
                                                   block, seed):
    # dense (<= DENSE_JOINTS) and sparse products, static and morphed vertices, blocks of
    # one frame and of all frames: always the per-vertex float64 result
    rng = np.random.default_rng(seed)
    joints = rng.integers(0, n_joints, (n_verts, k))
    weights = rng.uniform(0, 1, (n_verts, k)).astype(np.float32)
    weights /= weights.sum(axis=1, keepdims=True)
    w = sk.weight_matrix(joints, weights, n_joints)
    rest = rng.normal(0, 1, (n_verts, 3)).astype(np.float32)
    nrm = rng.normal(0, 1, (n_verts, 3)).astype(np.float32)
    nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
    mats = _random_mats(rng, n_frames, n_joints)
    pts_in = (rest + rng.normal(0, 0.1, (n_frames, n_verts, 3))).astype(np.float32) \
        if morphed else None
    nrm_in = np.broadcast_to(nrm, (n_frames, n_verts, 3)) if morphed else None
    # outputs are float32 arrays: the float64 path is exact to their rounding (a few ulps;
    # a rigid part's weights, 1 up to float32 rounding, are taken as exactly 1)
    for dtype, tol in ((np.float32, 2e-5), (np.float64, 3e-7)):
        blend = sk.LinearBlend(w, rest, nrm, dtype=dtype, block_elements=block)
        out_p = np.empty((n_frames, n_verts, 3), np.float32)
        out_n = np.empty_like(out_p)
        lo, hi = blend.apply(mats, out_p, out_n, points=pts_in, normals=nrm_in)
        ref_p, ref_n = sk.blend_reference(rest[None] if pts_in is None else pts_in, nrm[None],
                                          w.toarray(), mats)
        scale = 1 + np.abs(ref_p).max()
        np.testing.assert_allclose(out_p, ref_p, rtol=0, atol=tol * scale)
        np.testing.assert_allclose(out_n, ref_n, rtol=0, atol=max(tol, 1e-6) * 10)
        np.testing.assert_allclose(lo, ref_p.reshape(-1, 3).min(axis=0), atol=tol * scale)
        np.testing.assert_allclose(hi, ref_p.reshape(-1, 3).max(axis=0), atol=tol * scale)


def test_rigid_normals_use_the_inverse_transpose():
    # a non-uniform scale: normals of a rigid part follow M^-T, not M
    w = sparse.csr_matrix(np.ones((1, 1)))
    blend = sk.LinearBlend(w, np.zeros((1, 3)), np.array([[1.0, 1.0, 0.0]]) / np.sqrt(2))
    m = np.diag([2.0, 1.0, 1.0, 1.0])[None, None]
    out_p, out_n = np.empty((1, 1, 3), np.float32), np.empty((1, 1, 3), np.float32)
    blend.apply(m, out_p, out_n)
    expect = np.array([0.5, 1.0, 0.0]) / np.linalg.norm([0.5, 1.0, 0.0])
    np.testing.assert_allclose(out_n[0, 0], expect, atol=1e-6)


# -- bad skins ------------------------------------------------------------------------

_S = np.sqrt(0.5)


def _skin_doc(tmp_path: Path, *, joints=None, weights=None, ibm="identity",
              ibm_type="MAT4", name="skin.gltf") -> Path:
    """4 vertices on 2 joints (nodes 1, 2; 2 rotates 90 degrees about z over 1 s)."""
    pos = np.array([[1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 0]], "<f4")
    jnt = np.array(joints if joints is not None else [[0, 1, 0, 0]] * 4, "<u1")
    wts = np.array(weights if weights is not None else [[0.5, 0.5, 0, 0]] * 4, "<f4")
    t = np.array([0, 1], "<f4")
    rot = np.array([[0, 0, 0, 1], [0, 0, _S, _S]], "<f4")
    arrays = [pos, np.array([0, 1, 2, 0, 2, 3], "<u2"), jnt, wts, t, rot]
    if isinstance(ibm, str) and ibm == "identity":
        ibm = np.tile(np.eye(4, dtype="<f4"), (2, 1, 1))
    if ibm is not None:
        arrays.append(np.asarray(ibm, "<f4"))
    views, blob = [], b""
    for a in arrays:
        views.append({"buffer": 0, "byteOffset": len(blob), "byteLength": a.nbytes})
        blob += a.tobytes() + b"\0" * (-a.nbytes % 4)
    acc = [{"bufferView": 0, "componentType": 5126, "count": 4, "type": "VEC3"},
           {"bufferView": 1, "componentType": 5123, "count": 6, "type": "SCALAR"},
           {"bufferView": 2, "componentType": 5121, "count": 4, "type": "VEC4"},
           {"bufferView": 3, "componentType": 5126, "count": 4, "type": "VEC4"},
           {"bufferView": 4, "componentType": 5126, "count": 2, "type": "SCALAR"},
           {"bufferView": 5, "componentType": 5126, "count": 2, "type": "VEC4"}]
    skin: dict = {"joints": [1, 2]}
    if ibm is not None:
        n = arrays[-1].size // (16 if ibm_type == "MAT4" else 4)
        acc.append({"bufferView": 6, "componentType": 5126, "count": n, "type": ibm_type})
        skin["inverseBindMatrices"] = 6
    doc = {"asset": {"version": "2.0"}, "scene": 0, "scenes": [{"nodes": [0, 1]}],
           "nodes": [{"name": "body", "mesh": 0, "skin": 0}, {"children": [2]}, {}],
           "meshes": [{"primitives": [{"attributes": {"POSITION": 0, "JOINTS_0": 2,
                                                      "WEIGHTS_0": 3}, "indices": 1}]}],
           "skins": [skin], "accessors": acc, "bufferViews": views,
           "buffers": [{"byteLength": len(blob), "uri": "data:application/octet-stream;base64,"
                        + base64.b64encode(blob).decode()}],
           "animations": [{"samplers": [{"input": 4, "output": 5}],
                           "channels": [{"sampler": 0,
                                         "target": {"node": 2, "path": "rotation"}}]}]}
    path = tmp_path / name
    path.write_text(json.dumps(doc))
    return path


def test_weights_are_normalised_like_threejs(tmp_path):
    good = aj.read(_skin_doc(tmp_path), fps=4)
    # 2x too heavy and uneven sums: divided by their sum, as normalizeSkinWeights does
    heavy = aj.read(_skin_doc(tmp_path, weights=[[1, 1, 0, 0], [0.25, 0.25, 0, 0],
                                                 [3, 3, 0, 0], [0.5, 0.5, 0, 0]],
                              name="heavy.gltf"), fps=4)
    np.testing.assert_allclose(heavy.points, good.points, atol=1e-6)
    # all-zero weights: the vertex follows its first joint slot (three.js: weight 1 on x)
    zero = aj.read(_skin_doc(tmp_path, joints=[[1, 0, 0, 0]] * 4, weights=[[0, 0, 0, 0]] * 4,
                             name="zero.gltf"), fps=4)
    only = aj.read(_skin_doc(tmp_path, joints=[[1, 0, 0, 0]] * 4, weights=[[1, 0, 0, 0]] * 4,
                             name="one.gltf"), fps=4)
    np.testing.assert_allclose(zero.points, only.points, atol=1e-6)
    assert np.isfinite(zero.points).all()
    # halfway through the 90 degree turn, joint 2 has turned 45 degrees: the 50/50 blend
    c = np.cos(np.pi / 4)
    np.testing.assert_allclose(good.points[2, 0], 0.5 * np.array([1, 0, 0])
                               + 0.5 * np.array([c, c, 0]), atol=1e-6)


def test_missing_inverse_bind_matrices_are_identities(tmp_path):
    explicit = aj.read(_skin_doc(tmp_path), fps=4)
    absent = aj.read(_skin_doc(tmp_path, ibm=None, name="noibm.gltf"), fps=4)
    np.testing.assert_array_equal(absent.points, explicit.points)


@pytest.mark.parametrize(("kw", "message"), [
    ({"weights": [[0.5, 0.5, 0, 0], [1.5, -0.5, 0, 0], [1, 0, 0, 0], [1, 0, 0, 0]]},
     r"meshes\[0\]\.primitives\[0\]\.attributes\.WEIGHTS_0 \(accessor 3\): weight -0\.5 "
     r"at vertex 1"),
    ({"weights": [[np.nan, 1, 0, 0]] + [[1, 0, 0, 0]] * 3},
     r"WEIGHTS_0 \(accessor 3\): weight nan at vertex 0"),
    ({"joints": [[0, 7, 0, 0]] * 4},
     r"JOINTS_0 \(accessor 2\): joint 7 at vertex 0 is beyond the skin's 2 joints"),
    ({"ibm": np.zeros((2, 4, 4))},
     r"skins\[0\]\.inverseBindMatrices \(accessor 6\): matrix 0 is singular"),
    ({"ibm": np.stack([np.eye(4), np.full((4, 4), np.nan)])},
     r"inverseBindMatrices \(accessor 6\): matrix 1 is singular or not finite"),
    ({"ibm": np.eye(4)[None]}, r"inverseBindMatrices \(accessor 6\): 1 matrices for 2 joints"),
    ({"ibm": np.eye(4)[:2], "ibm_type": "VEC4"},
     r"inverseBindMatrices \(accessor 6\): expected float MAT4, got 'VEC4'"),
])
def test_bad_skins_are_refused_naming_file_part_and_accessor(tmp_path, kw, message):
    path = _skin_doc(tmp_path, **kw)
    with pytest.raises(ReadError, match=r"skin\.gltf: part 'body' \(node 0\): .*" + message
                       ) as err:
        aj.read(path)
    assert "\n" not in str(err.value)


def test_weightless_joints_beyond_the_skin_are_ignored(tmp_path):
    # exporters pad unused slots with any index; only weighted slots must be in the skin
    padded = aj.read(_skin_doc(tmp_path, joints=[[0, 1, 9, 200]] * 4), fps=4)
    good = aj.read(_skin_doc(tmp_path, name="good.gltf"), fps=4)
    np.testing.assert_array_equal(padded.points, good.points)


@settings(max_examples=30, deadline=None, suppress_health_check=[
    HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(w=st.lists(st.lists(st.one_of(st.floats(-2, 4, width=32), st.just(float("nan")),
                                     st.just(0.0)), min_size=4, max_size=4),
                  min_size=4, max_size=4),
       j=st.lists(st.lists(st.integers(0, 255), min_size=4, max_size=4), min_size=4,
                  max_size=4))
def test_any_weights_and_joints_read_finite_or_refuse(tmp_path, w, j):
    try:
        anim = aj.read(_skin_doc(tmp_path, joints=j, weights=w), fps=4)
    except ReadError as exc:
        assert "\n" not in str(exc) and "accessor" in str(exc)
        return
    assert np.isfinite(anim.points).all()


def test_animation_changing_a_parts_visibility_is_refused(tmp_path):
    path = _skin_doc(tmp_path)
    doc = json.loads(path.read_text())
    doc["extensionsUsed"] = ["KHR_animation_pointer", "KHR_node_visibility"]
    doc["animations"][0]["samplers"].append({"input": 4, "output": 4, "interpolation": "STEP"})
    doc["animations"][0]["channels"].append({"sampler": 1, "target": {
        "path": "pointer", "extensions": {"KHR_animation_pointer": {
            "pointer": "/nodes/0/extensions/KHR_node_visibility/visible"}}}})
    path.write_text(json.dumps(doc))
    with pytest.raises(ReadError, match=r"part 'body' \(node 0\): animations\[0\] animates "
                                        r"/nodes/0/extensions/KHR_node_visibility/visible"):
        aj.read(path)


def test_nan_animation_output_is_refused_naming_the_accessor(tmp_path):
    path = _skin_doc(tmp_path)
    doc = json.loads(path.read_text())
    blob = bytearray(base64.b64decode(doc["buffers"][0]["uri"].split(",", 1)[1]))
    off = doc["bufferViews"][5]["byteOffset"]
    blob[off:off + 4] = np.array([np.nan], "<f4").tobytes()
    doc["buffers"][0]["uri"] = "data:application/octet-stream;base64," + base64.b64encode(
        bytes(blob)).decode()
    path.write_text(json.dumps(doc))
    with pytest.raises(ReadError, match=r"animations\[0\]\.samplers\[0\]\.output \(accessor 5\)"
                                        r": non-finite"):
        aj.read(path)


def test_memory_is_bounded_by_the_block_size(monkeypatch):
    # smaller blocks: same frames, and the temporaries beyond the output shrink with them
    from conftest import data_file, traced_peak

    from assetjump.formats.gltf import reading

    path = data_file("gltf", "Punk", "Punk.glb")
    with traced_peak() as big:
        full = aj.read(path, clip=["Idle", "Walk"])
    out = full.points.nbytes + full.normals.nbytes
    monkeypatch.setattr(reading, "BLOCK_ELEMENTS", 1 << 16)
    with traced_peak() as small:
        blocked = aj.read(path, clip=["Idle", "Walk"])
    lo, hi = full.bounds()
    np.testing.assert_allclose(blocked.points, full.points, rtol=0,
                               atol=1e-6 * float(np.linalg.norm(hi - lo)))
    np.testing.assert_allclose(blocked.normals, full.normals, rtol=0, atol=1e-5)
    assert small.peak - out < big.peak - out
    assert small.peak - out < 24e6, (small.peak, out)

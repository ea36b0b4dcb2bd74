"""Reconstruction: identity sequence = PCA reconstruction, chunks = whole, normals, velocities."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

import assetjump as aj
from assetjump.errors import SynthesisError
from assetjump.synthesis import (
    TRANSITION_DTYPE,
    Sequence,
    decode_source_frames,
    encode_source_frames,
    generate,
    reconstruct,
    reconstruct_chunks,
)
from assetjump.testing import wave


@pytest.fixture(scope="module")
def an():
    return aj.analyze(wave(n_frames=60, n_points=500))


def identity(an):
    l = an.n_frames
    return Sequence(np.arange(l, dtype=np.int32), an.weights.copy(),
                    np.zeros(0, TRANSITION_DTYPE), an, seed=None,
                    frame_rate=float(an.frame_rate))


def test_identity_equals_pca_reconstruction(an):
    out = reconstruct(an, identity(an))
    # independent reference: float64 PCA reconstruction from the stored basis
    c, n = an.n_components, an.n_points
    ref = (an.weights.astype(np.float64) @ an.eigenframes.reshape(c, -1).astype(np.float64)
           + an.mean.reshape(1, -1)).reshape(-1, n, 3)
    assert out.points.dtype == np.float32 and out.points.shape == (an.n_frames, n, 3)
    scale = float(np.abs(ref).max())
    np.testing.assert_allclose(out.points, ref, rtol=0, atol=1e-5 * scale)
    np.testing.assert_allclose(out.points, an.reconstruct_points(an.weights), rtol=0,
                               atol=1e-5 * scale)
    assert out.frame_rate == an.frame_rate and out.n_faces == an.topology.n_faces


def test_normals_are_unit_and_follow_offsets(an):
    assert an.normal_offsets is not None
    out = reconstruct(an, identity(an))
    assert out.normals is not None
    np.testing.assert_allclose(np.linalg.norm(out.normals, axis=-1), 1.0, atol=1e-5)
    raw = an.normal_mean[None] + np.einsum("fc,cnk->fnk", an.weights.astype(np.float64),
                                           an.normal_offsets.astype(np.float64))
    raw /= np.linalg.norm(raw, axis=-1, keepdims=True)
    np.testing.assert_allclose(out.normals, raw, atol=1e-4)
    assert reconstruct(an, identity(an), normals=False).normals is None


def test_velocities_are_central_differences(an):
    seq = generate(an, n_frames=80, seed=1)
    out = reconstruct(an, seq, velocities=True)
    v = out.velocities
    pts = out.points.astype(np.float64)
    fd = (pts[2:] - pts[:-2]) / 2 * seq.frame_rate
    scale = float(np.abs(fd).max())
    np.testing.assert_allclose(v[1:-1], fd, atol=1e-3 * scale)
    np.testing.assert_allclose(v[0], (pts[1] - pts[0]) * seq.frame_rate, atol=1e-3 * scale)


def test_chunks_equal_whole(an):
    seq = generate(an, n_frames=257, seed=3, blend="auto")
    whole = reconstruct(an, seq, velocities=True)
    got_p, got_n, got_v, starts = [], [], [], []
    for ch in reconstruct_chunks(an, seq, chunk=50, velocities=True):
        starts.append(ch.start)
        got_p.append(ch.points)
        got_n.append(ch.normals)
        got_v.append(ch.velocities)
    assert starts == list(range(0, 257, 50))
    np.testing.assert_allclose(np.concatenate(got_p), whole.points, atol=1e-6)
    np.testing.assert_allclose(np.concatenate(got_n), whole.normals, atol=1e-6)
    np.testing.assert_allclose(np.concatenate(got_v), whole.velocities, atol=1e-4)


def test_metadata_records_sequence(an):
    seq = generate(an, n_frames=300, seed=11)
    out = reconstruct(an, seq)
    assert out.metadata["seed"] == 11 and out.metadata["is_loop"] is False
    assert np.array_equal(decode_source_frames(out.metadata["source_frames_rle"]),
                          seq.source_frames)
    import json

    json.dumps(dict(out.metadata))  # JSON-able for every writer


def test_loop_velocities_are_cyclic(an):
    length = int(an.loop_table.lengths[0])
    seq = generate(an, loop_length=length)
    out = reconstruct(an, seq, velocities=True)
    pts = out.points.astype(np.float64)
    expect = (pts[1] - pts[-1]) / 2 * seq.frame_rate
    np.testing.assert_allclose(out.velocities[0], expect,
                               atol=1e-3 * float(np.abs(expect).max()))


def test_bad_inputs(an):
    with pytest.raises(SynthesisError, match="weights must have shape"):
        reconstruct(an, np.zeros((3, an.n_components + 1)))
    with pytest.raises(SynthesisError, match="no frames"):
        reconstruct(an, np.zeros((0, an.n_components)))
    w = reconstruct(an, an.weights[:4])
    assert w.n_frames == 4


@settings(max_examples=60, deadline=None)
@example([-1, 0, 1, -1, -1, 5])
@given(st.lists(st.integers(min_value=-1, max_value=30), min_size=0, max_size=60))
def test_source_frame_rle_roundtrip(frames):
    arr = np.array(frames, np.int32)
    runs = encode_source_frames(arr)
    assert np.array_equal(decode_source_frames(runs), arr)
    assert sum(c for _, c in runs) == arr.size

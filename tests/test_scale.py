"""Out-of-core analysis (chunked, memory-mapped input) and the sparse long-input jump map."""

from __future__ import annotations

import dataclasses
import tracemalloc

import numpy as np
import pytest
from conftest import traced_peak
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.sparse.csgraph import connected_components

import assetjump as aj
from assetjump.analysis import _chunked, jumpmap
from assetjump.analysis._chunked import ComputedNormals, write_npy
from assetjump.analysis._segments import Segments
from assetjump.analysis.result import cycle_frames
from assetjump.animation import Topology, vertex_normals
from assetjump.errors import AnalysisError
from assetjump.testing import multi_clip, wave

ERROR_KEYS = ("E", "E_star", "E_star_ratio", "KG", "KG_velocity", "normal_fit_error",
              "E_normals", "explained_variance_total")


def _on_disk(anim: aj.Animation, path) -> aj.Animation:
    """The same animation with its points (and normals) memory-mapped from .npy files."""
    pts = write_npy((anim.points[i : i + 7] for i in range(0, anim.n_frames, 7)),
                    path / "points.npy", anim.n_frames, anim.n_points)
    nrm = None
    if anim.normals is not None:
        np.save(path / "normals.npy", anim.normals)
        nrm = np.load(path / "normals.npy", mmap_mode="r")
    return aj.Animation(pts, anim.face_vertex_counts, anim.face_vertex_indices,
                        times=anim.times, frame_rate=anim.frame_rate, normals=nrm,
                        clips=anim.clips, name=anim.name)


def _mixed_mesh(rng: np.random.Generator, n_frames: int) -> tuple[np.ndarray, Topology]:
    """Triangles, quads and a pentagon over shuffled vertex ids, plus unused vertices."""
    n = 40
    order = rng.permutation(n)
    counts, idx = [], []
    for a in range(0, 30, 3):
        counts.append(3)
        idx += order[[a, a + 1, a + 2]].tolist()
    for a in range(0, 28, 4):
        counts.append(4)
        idx += order[[a, a + 1, a + 2, a + 3]].tolist()
    counts.append(5)
    idx += order[[1, 5, 9, 13, 17]].tolist()
    pts = rng.standard_normal((n_frames, n, 3)).astype(np.float32)
    return pts, Topology(np.asarray(counts, np.int32), np.asarray(idx, np.int32))


def test_memmap_points_are_not_copied(tmp_path):
    anim = wave(12, 50, seed=1)
    disk = _on_disk(anim, tmp_path)
    mm = np.load(tmp_path / "points.npy", mmap_mode="r")
    assert not disk.points.flags.writeable
    np.testing.assert_array_equal(np.asarray(mm), anim.points)
    # Animation kept the mapped buffer itself: its base chain ends in the mmap
    base = disk.points
    while getattr(base, "base", None) is not None and not isinstance(base, np.memmap):
        base = base.base
    assert isinstance(base, np.memmap) or type(base).__name__ == "mmap"


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 10_000), chunk=st.integers(1, 45))
def test_chunked_normals_equal_whole_mesh_normals(seed, chunk):
    rng = np.random.default_rng(seed)
    pts, topo = _mixed_mesh(rng, 5)
    ref = vertex_normals(pts, topo)
    cn = ComputedNormals(pts, topo)
    got = np.concatenate([cn[:, a : a + 3 * chunk] for a in range(0, 3 * pts.shape[1], 3 * chunk)],
                         axis=1).reshape(ref.shape)
    np.testing.assert_array_equal(got, ref)
    # unused vertices get the documented (0, 0, 1)
    used = np.unique(topo.face_vertex_indices)
    unused = np.setdiff1d(np.arange(pts.shape[1]), used)
    np.testing.assert_array_equal(got[:, unused], np.broadcast_to([0, 0, 1], (5, unused.size, 3)))


def _assert_same_analysis(a: aj.Analysis, b: aj.Analysis, rtol: float = 1e-5) -> None:
    def close(x, y, what):
        scale = max(float(np.abs(x).max()), 1e-30)
        assert float(np.abs(np.asarray(x, np.float64) - y).max()) <= rtol * scale, what

    assert a.n_components == b.n_components
    assert a.n_velocity_components == b.n_velocity_components
    # signs are fixed by convention, so the bases agree without any sign matching
    for f in ("mean", "eigenframes", "weights", "velocity_mean", "velocity_eigenframes",
              "velocity_weights", "normal_mean", "normal_offsets"):
        x, y = getattr(a, f), getattr(b, f)
        assert (x is None) == (y is None), f
        if x is not None:
            close(x, y, f)
    for k in ERROR_KEYS:
        x, y = a.errors[k], b.errors[k]
        assert (x is None) == (y is None), k
        if x is not None:
            assert y == pytest.approx(x, rel=1e-4, abs=1e-6), k  # residuals at rounding level
    ja, jb = a.jump_map, b.jump_map
    np.testing.assert_array_equal(ja.indptr, jb.indptr)
    np.testing.assert_array_equal(ja.indices, jb.indices)
    np.testing.assert_allclose(ja.data, jb.data, rtol=1e-4, atol=1e-9)
    assert len(a.loop_table) == len(b.loop_table)


@pytest.mark.parametrize("make", [
    lambda: wave(70, 650, seed=3, normals=False),  # normals computed chunk by chunk
    lambda: multi_clip(400, frames=(30, 25, 20), seed=2),  # input normals, three clips
])
def test_chunked_analysis_matches_in_memory(tmp_path, make):
    anim = make()
    ref = aj.analyze(anim)  # one chunk holds the whole small mesh
    chunked = aj.analyze(_on_disk(anim, tmp_path), chunk_size=37)
    _assert_same_analysis(ref, chunked)

    # independent reference: SVD of the centred frames, and a least-squares normal fit
    x = anim.points.reshape(anim.n_frames, -1).astype(np.float64)
    xc = x - x.mean(axis=0)
    _, sv, vt = np.linalg.svd(xc, full_matrices=False)
    c = chunked.n_components
    ef = chunked.eigenframes.reshape(c, -1).astype(np.float64)
    np.testing.assert_allclose(np.abs(np.sum(ef * vt[:c], axis=1)), 1.0, atol=1e-4)
    np.testing.assert_allclose(np.linalg.norm(chunked.weights, axis=0), sv[:c], rtol=1e-4)
    nrm = anim.normals if anim.normals is not None else vertex_normals(anim.points, anim.topology)
    n = nrm.reshape(anim.n_frames, -1).astype(np.float64)
    w = chunked.weights.astype(np.float64)
    coef, *_ = np.linalg.lstsq(np.hstack([np.ones((w.shape[0], 1)), w]), n, rcond=None)
    np.testing.assert_allclose(chunked.normal_offsets.reshape(c, -1), coef[1:], atol=2e-3)


def test_factored_gram_for_long_input_matches_gram(monkeypatch):
    anim = multi_clip(40, frames=(120, 90, 70), seed=4)
    ref = aj.analyze(anim)
    assert "gram" not in ref.diagnostics["pca"]
    monkeypatch.setattr(_chunked, "TALL_FRAMES", 50)
    tall = aj.analyze(anim)
    assert tall.diagnostics["pca"]["gram"].startswith("factored")
    _assert_same_analysis(ref, tall)


def test_chunked_analysis_memory_stays_bounded(tmp_path):
    l, n, chunk = 200, 12_000, 100
    anim = wave(l, n, seed=5, normals=False)
    disk = _on_disk(anim, tmp_path)
    raw = anim.points.nbytes  # 28.8 MB
    del anim
    opts = {"n_components": 4, "n_velocity_components": 2}
    threads = 2  # every sweep thread holds its own chunk temporaries
    aj.analyze(wave(20, 40, normals=False), chunk_size=7, **opts)  # imports are not data
    tracemalloc.start()
    try:
        an = aj.analyze(disk, chunk_size=chunk, threads=threads, **opts)
        chunked_peak = tracemalloc.get_traced_memory()[1]
        tracemalloc.reset_peak()
        # the in-memory route: the frames themselves are resident before any analysis
        resident = aj.Animation(np.array(disk.points), disk.face_vertex_counts,
                                disk.face_vertex_indices)
        an2 = aj.analyze(resident, **opts)
        memory_peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    n3 = 3 * n
    c, cv = an.n_components, an.n_velocity_components
    # O(l^2 + threads x chunk): six l x l float64 matrices, ten float64 chunk equivalents
    # per thread (the computed normals' temporaries included) and the outputs, float64 plus
    # float32 copies (mean, bases, projections, normal offsets: 2c + cv + 3 rows of 3N),
    # 4 MB slack
    bound = (8 * (6 * l * l + 10 * threads * l * 3 * chunk + 2 * (2 * c + cv + 3) * n3)
             + (4 << 20))
    assert bound < raw  # meaningful only if the frames themselves would not fit
    assert chunked_peak < bound, (chunked_peak, bound)
    assert memory_peak > bound, (memory_peak, bound)
    _assert_same_analysis(an2, an)


@pytest.mark.parametrize("kw", [{}, {"q": 0.3, "q_star": 0.1}, {"dead_ends": "scc"},
                                {"dead_ends": "future-cost", "p": 2.0}])
@pytest.mark.parametrize("make", [lambda: wave(260, 40, seed=6),
                                  lambda: multi_clip(60, frames=(70, 60, 50), seed=7)])
def test_sparse_with_every_candidate_equals_dense(make, kw):
    anim = make()
    dense = aj.analyze(anim, jump_map_mode="dense", **kw)
    sparse = aj.analyze(anim, jump_map_mode="sparse", sparse_neighbors=anim.n_frames, **kw)
    assert dense.diagnostics["jump_map"]["mode"] == "dense"
    assert sparse.diagnostics["jump_map"]["mode"] == "sparse"
    assert sparse.options["sigma"] == pytest.approx(dense.options["sigma"], rel=1e-12)
    a, b = dense.jump_map, sparse.jump_map
    np.testing.assert_array_equal(a.indptr, b.indptr)
    np.testing.assert_array_equal(a.indices, b.indices)
    np.testing.assert_allclose(a.data, b.data, rtol=1e-9, atol=1e-12)
    ca, cb = jumpmap.transition_costs(dense), jumpmap.transition_costs(sparse)
    np.testing.assert_allclose(ca.data, cb.data, rtol=1e-9, atol=1e-12)
    np.testing.assert_array_equal(dense.loop_table.lengths, sparse.loop_table.lengths)
    np.testing.assert_allclose(dense.loop_table.costs, sparse.loop_table.costs, rtol=1e-9)


def test_sparse_candidates_are_each_rows_cheapest():
    anim = multi_clip(50, frames=(90, 70, 60), seed=8)
    k = 6
    an = aj.analyze(anim, jump_map_mode="sparse", sparse_neighbors=k, local_maxima=False,
                    threshold=0.0, top_k=0, dead_ends="none")
    seg = Segments.from_clips(anim.n_frames, anim.clips)
    _, cost, _, _ = jumpmap.scores_and_costs(an.weights, an.velocity_weights, seg,
                                             jumpmap.JumpMapOptions())
    jm = an.jump_map
    from assetjump.analysis import deadends

    # the k cheapest, less the skips and short in-clip cycles (deadends.near_transitions)
    near = deadends.near_matrix(np.isfinite(cost), seg, deadends.DeadEndOptions(),
                                anim.frame_rate)
    for i in range(anim.n_frames):
        row = jm.indices[jm.indptr[i] : jm.indptr[i + 1]]
        assert i not in row
        fin = np.flatnonzero(np.isfinite(cost[i]))
        cheapest = fin[np.argsort(cost[i, fin], kind="stable")[:k]]
        brute = np.sort(cost[i, cheapest[~near[i, cheapest]]])
        got = np.sort(cost[i, row])[:brute.size]
        np.testing.assert_allclose(got, brute, rtol=1e-9, atol=1e-12)


def test_sparse_long_input_is_row_stochastic_without_dead_ends():
    anim = wave(20_000, 30, seed=9, cycles=150, normals=False)
    with traced_peak() as traced:
        an = aj.analyze(anim, n_components=6, n_velocity_components=3)
    peak = traced.peak
    l = anim.n_frames
    assert an.diagnostics["jump_map"]["mode"] == "sparse"  # chosen automatically
    assert an.diagnostics["pca"]["gram"].startswith("factored")
    assert peak < 8 * l * l / 4  # a quarter of ONE dense l x l float64 matrix
    jm = an.jump_map
    np.testing.assert_allclose(np.asarray(jm.sum(axis=1)).ravel(), 1.0, atol=1e-12)
    assert (jm.data > 0).all() and jm.diagonal().max() == 0
    assert (np.diff(jm.indptr) >= 1).all()
    n, _ = connected_components(jm, directed=True, connection="strong")
    assert n == 1  # every frame reaches every frame: no dead end
    succ = np.arange(1, l)
    assert (np.asarray(jm[np.arange(l - 1), succ]).ravel() > 0).all()  # natural play kept
    assert len(an.loop_table) > 0
    for loop in an.loop_table:
        frames = cycle_frames(loop.jumps)
        assert frames.size == loop.length
        assert (np.asarray(jm[frames, np.roll(frames, -1)]).ravel() > 0).all()
    seq = aj.generate(an, n_frames=500, seed=1)
    assert seq.source_frames.size == 500
    # without stored costs (a file of an older version) they are recomputed pair by pair
    cached = jumpmap.transition_costs(an)
    fresh = dataclasses.replace(an, transition_costs=None)
    assert fresh is not an
    again = jumpmap.transition_costs(fresh)
    np.testing.assert_array_equal(again.indices, cached.indices)
    np.testing.assert_allclose(again.data, cached.data, rtol=1e-9, atol=1e-12)
    assert again[np.arange(l - 1), succ].max() == 0.0  # natural successors cost 0


def test_option_validation():
    anim = wave(10, 30)
    with pytest.raises(AnalysisError, match="jump_map_mode"):
        aj.analyze(anim, jump_map_mode="huge")
    with pytest.raises(AnalysisError, match="chunk_size"):
        aj.analyze(anim, chunk_size=0)
    with pytest.raises(AnalysisError, match="sparse_neighbors"):
        aj.analyze(anim, sparse_neighbors=0)


def test_dask_gram_matches_numpy():
    import dask.array as da

    from assetjump.analysis._chunked import dask_gram

    anim = wave(30, 500, seed=11)
    darr = da.from_array(np.asarray(anim.points), chunks=(30, 64, 3))
    gram, mean, sq = dask_gram(darr, chunk_size=77)
    x = anim.points.reshape(30, -1).astype(np.float64)
    xc = x - x.mean(axis=0)
    np.testing.assert_allclose(gram, xc @ xc.T, rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(mean.ravel(), x.mean(axis=0), rtol=1e-12)
    np.testing.assert_allclose(sq, (x * x).sum(axis=1), rtol=1e-12)
    # the eigen-decomposition the analysis makes of it gives the same weights
    an = aj.analyze(anim)
    vals = np.linalg.eigvalsh(gram)[::-1][: an.n_components]
    np.testing.assert_allclose(vals, (an.weights.astype(np.float64) ** 2).sum(axis=0),
                               rtol=1e-4)

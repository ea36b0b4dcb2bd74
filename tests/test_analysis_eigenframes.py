"""Eigenframe stage: compared with numpy's SVD and explicit velocities, not with itself."""

from __future__ import annotations

import numpy as np
import pytest

import assetjump as aj
from assetjump.analysis._segments import Segments
from assetjump.analysis.eigenframes import PCAOptions, eigenframes
from assetjump.animation import Animation, Clip
from assetjump.testing import multi_clip, wave


def _random_anim(n_frames=12, n_points=40, seed=0, clips=()):
    rng = np.random.default_rng(seed)
    pts = rng.standard_normal((n_frames, n_points, 3)).astype(np.float32) + 5.0
    return Animation(pts, np.zeros(0, np.int32), np.zeros(0, np.int32), clips=clips)


def _explicit_velocities(pts, bounds, ends="one-sided"):
    p = pts.astype(np.float64)
    v = np.zeros_like(p)
    for a, b in bounds:
        for i in range(a, b):
            if b - a < 2:
                continue
            if a < i < b - 1:
                v[i] = (p[i + 1] - p[i - 1]) / 2
            elif ends == "one-sided":
                v[i] = p[a + 1] - p[a] if i == a else p[b - 1] - p[b - 2]
    return v


def _subspace_close(a, b, tol):
    # principal angles: singular values of Qa^T Qb are all ~1
    qa, _ = np.linalg.qr(a.T)
    qb, _ = np.linalg.qr(b.T)
    s = np.linalg.svd(qa.T @ qb, compute_uv=False)
    assert np.all(s > 1 - tol), s


def test_subspace_matches_numpy_svd():
    anim = _random_anim()
    r = eigenframes(anim.points, Segments.from_clips(12, ()),
                    options=PCAOptions(n_components=4, normals="none"))
    x = anim.points.reshape(12, -1).astype(np.float64)
    xc = x - x.mean(0)
    _, s, vt = np.linalg.svd(xc, full_matrices=False)
    _subspace_close(r.eigenframes.reshape(4, -1), vt[:4], 1e-9)
    np.testing.assert_allclose(r.gram_eigenvalues, s[:4] ** 2, rtol=1e-9)
    np.testing.assert_allclose(r.mean.ravel(), x.mean(0), rtol=1e-12)
    # orthonormal eigenframes, weights are the projections
    f = r.eigenframes.reshape(4, -1)
    np.testing.assert_allclose(f @ f.T, np.eye(4), atol=1e-10)
    np.testing.assert_allclose(r.weights, xc @ f.T, atol=1e-9)


def test_far_from_origin_matches_svd_on_small_components():
    # a mesh thousands of units out whose motion has components 1e-3 of the largest: the
    # origin must not cancel inside the products (it cost 7% of a small eigenframe once)
    rng = np.random.default_rng(5)
    l, n = 24, 200
    basis = np.linalg.qr(rng.standard_normal((3 * n, 3)))[0].T
    coef = rng.standard_normal((l, 3)) * np.array([1.0, 1e-2, 1e-3])
    pts = (coef @ basis).reshape(l, n, 3) + np.array([3000.0, -2000.0, 1500.0])
    pts = pts.astype(np.float32)
    r = eigenframes(pts, Segments.from_clips(l, ()),
                    options=PCAOptions(n_components=3, normals="none"))
    x = pts.reshape(l, -1).astype(np.float64)
    xc = x - x.mean(0)
    _, _, vt = np.linalg.svd(xc, full_matrices=False)
    f = r.eigenframes.reshape(3, -1)
    signs = np.sign(np.sum(f * vt[:3], axis=1))
    np.testing.assert_allclose(f * signs[:, None], vt[:3], atol=1e-6)
    np.testing.assert_allclose(r.mean.ravel(), x.mean(0), rtol=1e-12)


def test_full_rank_reconstruction_is_exact():
    anim = _random_anim(n_frames=9, n_points=30, seed=3)
    an = aj.analyze(anim, n_components=8, n_velocity_components=8)
    assert an.n_components == 8
    rec = an.reconstruct_points(an.weights)
    np.testing.assert_allclose(rec, anim.points, atol=2e-5)
    assert an.errors["E"] < 1e-9
    assert an.errors["KG"] < 1e-3


def test_deterministic_signs_and_chunking():
    anim = wave(40, 300, seed=2)
    seg = Segments.from_clips(40, ())
    a = eigenframes(anim.points, seg, options=PCAOptions(n_components=4, normals="none"))
    b = eigenframes(anim.points, seg, options=PCAOptions(n_components=4, normals="none",
                                                         chunk_size=7))
    np.testing.assert_allclose(a.eigenframes, b.eigenframes, atol=1e-9)
    np.testing.assert_allclose(a.weights, b.weights, atol=1e-9)
    # the largest-magnitude entry of each eigenvector (weights column) is positive
    u = a.weights / np.sqrt(a.gram_eigenvalues)
    assert np.all(u[np.argmax(np.abs(u), axis=0), np.arange(u.shape[1])] > 0)


@pytest.mark.parametrize("ends", ["one-sided", "zero"])
def test_velocity_pca_matches_explicit_velocities(ends):
    clips = (Clip("a", 0, 7), Clip("b", 7, 10), Clip("c", 12, 15))
    anim = _random_anim(n_frames=15, n_points=25, seed=4, clips=clips)
    seg = Segments.from_clips(15, clips)
    r = eigenframes(anim.points, seg, options=PCAOptions(
        n_components=3, n_velocity_components=4, velocity_ends=ends, normals="none"))
    v = _explicit_velocities(anim.points, seg.bounds.tolist(), ends).reshape(15, -1)
    vm = v.mean(0)
    vc = v - vm
    _, s, vt = np.linalg.svd(vc, full_matrices=False)
    np.testing.assert_allclose(r.velocity_mean.ravel(), vm, atol=1e-9)
    _subspace_close(r.velocity_eigenframes.reshape(4, -1), vt[:4], 1e-8)
    np.testing.assert_allclose(r.velocity_gram_eigenvalues, s[:4] ** 2, rtol=1e-8)
    np.testing.assert_allclose(r.velocity_weights, vc @ r.velocity_eigenframes.reshape(4, -1).T,
                               atol=1e-8)
    np.testing.assert_allclose(r.velocity_sq, (v**2).sum(1), rtol=1e-9, atol=1e-9)
    # the gap frames 10, 11 form their own segment: velocity never crosses clip bounds
    assert list(seg.bounds.tolist()) == [[0, 7], [7, 10], [10, 12], [12, 15]]


def test_normal_offsets_are_least_squares_fit():
    anim = wave(30, 200, seed=1)
    seg = Segments.from_clips(30, ())
    r = eigenframes(anim.points, seg, normals=anim.normals, topology=anim.topology,
                    options=PCAOptions(n_components=4))
    assert r.normal_source == "input"
    n = anim.normals.reshape(30, -1).astype(np.float64)
    design = np.hstack([np.ones((30, 1)), r.weights])
    coef, *_ = np.linalg.lstsq(design, n, rcond=None)
    np.testing.assert_allclose(r.normal_mean.ravel(), coef[0], atol=1e-9)
    np.testing.assert_allclose(r.normal_offsets.reshape(4, -1), coef[1:], atol=1e-8)
    resid = ((n - design @ coef) ** 2).sum(1)
    np.testing.assert_allclose(r.normal_residual_sq, resid, atol=1e-9)


def test_normals_computed_when_absent():
    anim = wave(20, 150, normals=False)
    an = aj.analyze(anim, n_components=3)
    assert an.normal_offsets is not None
    assert an.diagnostics["pca"]["normal_source"] == "computed"
    ref = aj.analyze(wave(20, 150, normals=True), n_components=3)
    np.testing.assert_allclose(an.normal_offsets, ref.normal_offsets, atol=1e-5)
    none = aj.analyze(anim, n_components=3, normals="none")
    assert none.normal_offsets is None and none.errors["normal_fit_error"] is None


def test_auto_components_and_rank_reduction():
    anim = wave(60, 300)
    an = aj.analyze(anim, n_components="auto", explained_variance=0.9)
    ev = np.cumsum(an.explained_variance)
    assert ev[-1] >= 0.9 and (an.n_components == 1 or ev[-2] < 0.9)
    an2 = aj.analyze(anim, n_components="auto", max_error=1e-4)
    assert an2.errors["E_mean"] <= 1e-4
    # the synthetic sheet has rank 6: asking for 10 keeps 6 and says so
    an3 = aj.analyze(anim, n_components=10)
    assert an3.n_components == np.linalg.matrix_rank(
        anim.points.reshape(60, -1) - anim.points.reshape(60, -1).mean(0), tol=1e-3)
    assert "position_reduced" in an3.diagnostics["pca"]


def test_errors_for_bad_input():
    anim = _random_anim(n_frames=2)
    with pytest.raises(aj.AnalysisError, match="3 frames"):
        aj.analyze(anim)
    still = Animation(np.ones((4, 5, 3), np.float32), np.zeros(0, np.int32),
                      np.zeros(0, np.int32))
    with pytest.raises(aj.AnalysisError, match="identical"):
        aj.analyze(still)
    with pytest.raises(aj.AnalysisError, match="n_components"):
        aj.analyze(_random_anim(), n_components="many")
    with pytest.raises(aj.AnalysisError, match="unknown analysis option"):
        aj.analyze(_random_anim(), bogus=1)


def test_input_is_not_modified_and_outputs_are_float32():
    anim = multi_clip(200, frames=(20, 15, 12))
    before = anim.points.copy()
    an = aj.analyze(anim)
    np.testing.assert_array_equal(anim.points, before)
    for name in ("mean", "eigenframes", "weights", "velocity_mean", "velocity_eigenframes",
                 "velocity_weights", "normal_mean", "normal_offsets"):
        assert getattr(an, name).dtype == np.float32, name


def test_result_does_not_depend_on_thread_count():
    # chunk_size=50 gives the sweep many chunks, so two threads really interleave them
    anim = wave(40, 600, seed=2)
    one = aj.analyze(anim, threads=1, chunk_size=50)
    two = aj.analyze(anim, threads=2, chunk_size=50)
    for name in ("mean", "eigenframes", "weights", "velocity_eigenframes", "normal_offsets",
                 "normal_mean"):
        assert np.array_equal(getattr(one, name), getattr(two, name)), name
    assert one.errors == two.errors


@pytest.mark.parametrize("bad", [0, -1, 1.5, True, "2"])
def test_threads_option_is_checked(bad):
    with pytest.raises(aj.AnalysisError, match="threads"):
        PCAOptions(threads=bad)


# -- the top-c eigensolver (block Krylov) against numpy's dense decompositions -----------

def _factor(l, m, spectrum, seed):
    rng = np.random.default_rng(seed)
    u, _ = np.linalg.qr(rng.standard_normal((l, spectrum.size)))
    v, _ = np.linalg.qr(rng.standard_normal((m, spectrum.size)))
    f = (u * np.sqrt(spectrum)) @ v.T
    return f - f.mean(axis=0)


@pytest.mark.parametrize("spectrum", [
    0.7 ** np.arange(60),                    # fast decay (a smooth deformation)
    1.0 / (1.0 + np.arange(150)),            # slow decay: needs many Krylov blocks
    np.r_[np.linspace(1, 0.5, 8), np.full(100, 1e-3)],  # a few strong modes over noise
    np.r_[1.0, 1.0, 0.5, np.zeros(5)],       # rank 3 with a double eigenvalue
])
@pytest.mark.parametrize("k", [1, 5, 10])
def test_top_eigh_of_factored_gram_matches_numpy_svd(spectrum, k):
    from assetjump.analysis._chunked import Factored
    from assetjump.analysis._eigs import sign_convention, top_eigh

    f = _factor(900, 300, spectrum, seed=k)
    vals, vecs = top_eigh(Factored(f), k)
    u, s, _ = np.linalg.svd(f, full_matrices=False)
    ref = s[:k] ** 2
    np.testing.assert_allclose(vals, ref, atol=1e-12 * ref[0])
    np.testing.assert_allclose(vecs.T @ vecs, np.eye(k), atol=1e-12)
    # weights agree where the eigenvalue is simple (a double one has no unique basis)
    simple = np.ones(k, bool)
    gaps = np.abs(np.subtract.outer(s[:k + 1] ** 2, s[:k + 1] ** 2)) + np.eye(k + 1)
    simple &= gaps[:k].min(axis=1) > 1e-6 * ref[0]
    w = vecs * np.sqrt(vals)
    w_ref = sign_convention(u[:, :k]) * s[:k]
    big = ref > 1e-12 * ref[0]
    cols = simple & big
    np.testing.assert_allclose(w[:, cols], w_ref[:, cols], atol=1e-8 * s[0])
    # a rank-deficient tail: zero eigenvalues, not noise
    assert np.all(vals[~big] < 1e-10 * ref[0])


def test_top_eigh_is_deterministic_and_matches_dense_gram(monkeypatch):
    from assetjump.analysis import _eigs

    f = _factor(600, 200, 1.0 / (1.0 + np.arange(200)) ** 1.5, seed=3)
    g = f @ f.T
    ref_vals, ref_vecs = _eigs.top_eigh(g, 6)  # dense eigh below DENSE_MAX
    monkeypatch.setattr(_eigs, "DENSE_MAX", 10)
    vals, vecs = _eigs.top_eigh(g, 6)  # now the block Krylov path
    again = _eigs.top_eigh(g, 6)
    np.testing.assert_array_equal(vecs, again[1])
    np.testing.assert_allclose(vals, ref_vals, rtol=1e-12)
    np.testing.assert_allclose(vecs, ref_vecs, atol=1e-9)


def test_velocity_gram_shares_the_position_factor():
    # H D f f^T D^T H applied and diagonalised without a second factor equals the explicit
    # velocity Gram matrix
    from assetjump.analysis._chunked import Factored
    from assetjump.analysis._eigs import top_eigh

    f = _factor(500, 120, 0.8 ** np.arange(40), seed=1)
    seg = Segments.from_clips(500, (Clip("a", 0, 200), Clip("b", 200, 500)))
    dop = seg.difference_operator("one-sided")
    op = Factored(f).with_left(dop).centered()
    v = dop @ f
    v -= v.mean(axis=0)
    dense = v @ v.T
    np.testing.assert_allclose(op.diagonal(), np.diagonal(dense), rtol=1e-12)
    x = np.random.default_rng(0).standard_normal((500, 3))
    np.testing.assert_allclose(op @ x, dense @ x, atol=1e-10 * np.abs(dense).max())
    vals, vecs = top_eigh(op, 4)
    ref, ref_vecs = np.linalg.eigh(dense)
    np.testing.assert_allclose(vals, ref[::-1][:4], rtol=1e-10)
    np.testing.assert_allclose(np.abs(vecs.T @ ref_vecs[:, ::-1][:, :4]), np.eye(4), atol=1e-8)

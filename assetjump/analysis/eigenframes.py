"""Position and velocity PCA by the snapshot (Gram) method, plus fitted normal offsets.

Eq. 1 of the paper: every frame ``A_i`` (a 3N vector) is approximated by the mean ``F0``
plus ``c`` eigenframes ``F_k`` weighted by ``w_ik = <A_i - F0, F_k>``. With 3N much larger
than the frame count ``l`` we never form the 3N x 3N covariance nor run a full SVD: the
``l x l`` Gram matrix of the frames relative to the first one is accumulated in float64
over column chunks (so no float64 copy of the animation exists) and centred afterwards,
``G = Xc Xc^T``; its top eigenpairs ``G u_k = lam_k u_k`` give ``w_ik = sqrt(lam_k) u_ik``
and ``F_k = Xc^T u_k / sqrt(lam_k)``. With more frames than coordinates the Gram matrix
is kept factored instead (its factor, a float64 copy, is then the smaller array). Only
the top ``c`` eigenpairs are computed, by a block Krylov method (:mod:`._eigs`) whose
cost grows with ``c`` (a few products of the Gram matrix, or of its factor, with blocks of
``c + 5`` vectors), not with ``l^3``.

Velocities (eq. 4) are a linear map of the frames, ``V = D A`` with the difference operator
``D`` (central differences, one-sided or zero at a segment's ends). Because every row of
``D`` sums to zero, ``V`` is also ``D Xc`` and the centred velocity Gram matrix is
``H D G D^T H`` (``H`` the centring matrix): the velocity PCA (eq. 5) costs no second pass
over the vertices except the one projection that maps the eigenvectors back to
eigenframes (a factored ``G`` stays factored: the velocity Gram matrix is the operator
``H D f f^T D^T H`` on the positions' own factor, no second ``l x 3N`` array).

Normals get no PCA of their own: each eigenframe receives normal offsets fitted by least
squares to the position weights, ``n_i ~ n_mean + sum_k w_ik O_k``; as the weights are
centred and mutually orthogonal this is ``O_k = u_k^T N / sqrt(lam_k)``.

So the vertices are read twice: the Gram pass here, then one sweep (:mod:`._sweep`) for
the eigenframes, velocity eigenframes, mean, normal offsets and the per-vertex sums of the
metrics.
"""

from __future__ import annotations

import logging
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from ..animation import Topology
from ..errors import AnalysisError
from . import _Clock
from ._chunked import ComputedNormals, Factored, is_tall
from ._eigs import top_eigh
from ._segments import Segments
from ._sweep import Sweep, chunk_columns, diff_rows

__all__ = ["STILL_ULPS", "PCAOptions", "PCAResult", "eigenframes"]

log = logging.getLogger("assetjump.analysis.eigenframes")

#: A vertex whose speed is at most this many float32 rounding steps of the asset's extent
#: does not move (eq. 13 leaves it out). Real motion on the shared assets is 1e3-1e5 times
#: larger; world-space evaluation of held parts jitters by 1-4 steps.
STILL_ULPS = 16


@dataclass(frozen=True)
class PCAOptions:
    """Options of the eigenframe stage.

    Attributes
    ----------
    n_components : int or "auto"
        Position components ``c``. ``"auto"``: the smallest ``c`` whose explained variance
        reaches ``explained_variance`` (or, when ``max_error`` is set, whose per-frame mean
        ``E(c)`` is at most ``max_error``), at most ``max_components``.
    n_velocity_components : int or "auto"
        Velocity components ``c*``; ``"auto"`` as above with ``E*``.
    explained_variance : float
        Target fraction of the variance for ``"auto"`` (default 0.99).
    max_error : float or None
        Alternative ``"auto"`` target: per-frame mean of eq. 12 (for velocities in the
        same ratio-of-sums form, ``E_star_ratio_mean``).
    max_components : int
        Upper bound for ``"auto"``.
    velocity_ends : {"one-sided", "zero"}
        Velocity of a segment's first/last frame: one-sided difference (default) or the
        paper's zero, which makes end frames look "still".
    normals : {"auto", "input", "computed", "none"}
        Which normals the offsets are fitted to: the input's when it has them, else
        area-weighted normals from the topology (``"auto"``); ``"none"`` skips them.
    rank_tolerance : float
        Components whose eigenvalue is below ``rank_tolerance * lam_1`` are dropped (the
        data has lower rank than asked for).
    chunk_bytes : int
        Size of the float64 column chunks of the Gram pass; a chunk has at least 682
        vertices whatever this says (the syrk needs a long inner dimension). The sweep's
        chunks stay near 2 MB per buffer.
    chunk_size : int or None
        Vertices per chunk instead (overrides ``chunk_bytes``). Every pass over the
        vertices (Gram matrix, eigenframes, velocity errors, computed normals, normal
        offsets) works on one chunk of vertices for all frames, so peak memory is about
        ``8 l^2 + 8 * 3 * l * chunk_size`` bytes (times a small constant) whatever the
        vertex count (the chunk term once per thread, see ``threads``): with ``points`` a
        read-only ``np.memmap`` the animation is analysed out of core.
    threads : int or None
        Threads for the second pass over the vertices (eigenframes, normal offsets,
        velocity errors); ``None``: as many as BLAS may use (``OPENBLAS_NUM_THREADS``, the
        batch runner's share). The result does not depend on it.
    """

    n_components: int | str = 10
    n_velocity_components: int | str = 5
    explained_variance: float = 0.99
    max_error: float | None = None
    max_components: int = 64
    velocity_ends: str = "one-sided"
    normals: str = "auto"
    rank_tolerance: float = 1e-10
    chunk_bytes: int = 512 * 2**10
    chunk_size: int | None = None
    threads: int | None = None

    def __post_init__(self) -> None:
        for name in ("n_components", "n_velocity_components"):
            v = getattr(self, name)
            if isinstance(v, str):
                if v != "auto":
                    raise AnalysisError(f"{name}: expected an integer or 'auto', got {v!r}")
            elif isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 0:
                raise AnalysisError(f"{name}: expected an integer >= 0 or 'auto', got {v!r}")
        if self.n_components == 0:
            raise AnalysisError("n_components: need at least one position component")
        if not 0 < self.explained_variance <= 1:
            raise AnalysisError(
                f"explained_variance: expected a fraction in (0, 1], got {self.explained_variance}"
            )
        if self.max_error is not None and not self.max_error >= 0:
            raise AnalysisError(f"max_error: expected >= 0, got {self.max_error}")
        if self.max_components < 1:
            raise AnalysisError(f"max_components: expected >= 1, got {self.max_components}")
        if self.velocity_ends not in ("one-sided", "zero"):
            raise AnalysisError(
                f"velocity_ends: expected 'one-sided' or 'zero', got {self.velocity_ends!r}"
            )
        cs = self.chunk_size
        if cs is not None and (isinstance(cs, bool) or not isinstance(cs, (int, np.integer))
                               or cs < 1):
            raise AnalysisError(f"chunk_size: expected an integer >= 1, got {self.chunk_size!r}")
        th = self.threads
        if th is not None and (isinstance(th, bool) or not isinstance(th, (int, np.integer))
                               or th < 1):
            raise AnalysisError(f"threads: expected an integer >= 1, got {self.threads!r}")
        if self.normals not in ("auto", "input", "computed", "none"):
            raise AnalysisError(
                f"normals: expected auto, input, computed or none, got {self.normals!r}"
            )

    def to_json(self) -> dict[str, Any]:
        d = asdict(self)
        for k in ("n_components", "n_velocity_components"):
            d[k] = d[k] if isinstance(d[k], str) else int(d[k])
        return d


@dataclass(frozen=True, eq=False)
class PCAResult:
    """Everything the eigenframe stage computes (float64 unless noted).

    Shapes: ``l`` frames, ``N`` points, ``c``/``c*`` kept position/velocity components.

    Attributes
    ----------
    mean : (N, 3)
    eigenframes : (c, N, 3)
        Orthonormal as 3N vectors.
    weights : (l, c)
    gram_eigenvalues : (c,)
        ``lam_k``, eigenvalues of the centred Gram matrix (= sum of squared weights).
    total_variance : float
        ``trace(G)``, the sum of squared centred frame norms.
    velocity_mean, velocity_eigenframes, velocity_weights, velocity_gram_eigenvalues,
    velocity_total_variance
        The same for the velocities ``V = D A``.
    normal_mean : (N, 3) or None
    normal_offsets : (c, N, 3) or None
    normal_source : "input", "computed" or None
    frame_sq, frame_centered_sq, frame_centroid_sq : (l,)
        Per frame ``||A_i||^2``, ``||A_i - F0||^2`` and ``N |centroid(A_i)|^2``.
    velocity_sq, velocity_centered_sq, velocity_centroid_sq : (l,)
        The same for the velocities.
    normal_sq, normal_residual_sq, normal_centroid_sq : (l,) or None
        ``||n_i||^2``, ``||n_i - n~_i||^2`` of the fit, ``N |centroid(n_i)|^2``.
    velocity_vertex_error : (l, c* + 1)
        ``sum_n |v_in - v~_in|^2 / |v_in|^2`` per frame with ``0..c*`` velocity components
        (still vertices, ``|v_in|^2 <= velocity_still_sq``, contribute nothing), for eq. 13.
    velocity_zero_vertices : (l,) int64
        Still vertices per frame (left out of eq. 13).
    velocity_still_sq : float
        Squared speed at or below which a vertex counts as still: :data:`STILL_ULPS`
        float32 rounding steps of the asset's extent, squared (see ``metrics``).
    info : dict
        JSON-able: requested and kept component counts, why they differ.
    """

    mean: np.ndarray
    eigenframes: np.ndarray
    weights: np.ndarray
    gram_eigenvalues: np.ndarray
    total_variance: float
    velocity_mean: np.ndarray
    velocity_eigenframes: np.ndarray
    velocity_weights: np.ndarray
    velocity_gram_eigenvalues: np.ndarray
    velocity_total_variance: float
    normal_mean: np.ndarray | None
    normal_offsets: np.ndarray | None
    normal_source: str | None
    frame_sq: np.ndarray
    frame_centered_sq: np.ndarray
    frame_centroid_sq: np.ndarray
    velocity_sq: np.ndarray
    velocity_centered_sq: np.ndarray
    velocity_centroid_sq: np.ndarray
    normal_sq: np.ndarray | None
    normal_residual_sq: np.ndarray | None
    normal_centroid_sq: np.ndarray | None
    velocity_vertex_error: np.ndarray
    velocity_zero_vertices: np.ndarray
    velocity_still_sq: float
    info: dict[str, Any] = field(default_factory=dict)

    @property
    def n_frames(self) -> int:
        return int(self.weights.shape[0])

    def explained_variance(self) -> np.ndarray:
        """Fraction of the position variance per component, shape (c,)."""
        tv = self.total_variance
        return self.gram_eigenvalues / tv if tv > 0 else np.zeros_like(self.gram_eigenvalues)

    def velocity_explained_variance(self) -> np.ndarray:
        tv = self.velocity_total_variance
        lv = self.velocity_gram_eigenvalues
        return lv / tv if tv > 0 else np.zeros_like(lv)


def _chunk_cols(n_rows: int, n_cols: int, chunk_bytes: int) -> int:
    # a multiple of 3 so every chunk holds whole points (for the per-frame centroids); at
    # least 2046 columns: the Gram product's inner dimension stays large enough for BLAS
    # and the number of BLAS calls (each a thread hand-off) small
    b = max(2046, (chunk_bytes // (8 * max(n_rows, 1))) // 3 * 3)
    return min(b, n_cols)


def _mirror_upper(g: np.ndarray, block: int = 256) -> None:
    """Copy the upper triangle onto the lower one in place (blockwise, no l x l temporary)."""
    n = g.shape[0]
    for a in range(0, n, block):
        b = min(a + block, n)
        tile = g[a:b, a:b]
        g[a:b, a:b] = np.triu(tile) + np.triu(tile, 1).T
        if b < n:
            g[b:, a:b] = g[a:b, b:].T


def _center_gram(k: Any) -> Any:
    """``H K H`` for the centring matrix ``H = I - 11^T / l``, in place."""
    if isinstance(k, Factored):
        return k.centered()
    r = k.mean(axis=1, keepdims=True)
    c = k.mean(axis=0, keepdims=True)
    g = float(r.mean())
    k -= r
    k -= c
    k += g
    return k


def _choose(
    requested: int | str,
    vals: np.ndarray,
    total: float,
    residual_curve: Any,
    options: PCAOptions,
    what: str,
    info: dict[str, Any],
) -> int:
    """Number of components to keep from the descending eigenvalues ``vals``."""
    tol = options.rank_tolerance * (vals[0] if vals.size and vals[0] > 0 else 0.0)
    rank = int(np.count_nonzero(vals > max(tol, np.finfo(np.float64).tiny)))
    if requested == "auto":
        if options.max_error is not None:
            curve = residual_curve(rank)
            ok = np.nonzero(curve <= options.max_error)[0]
            c = int(ok[0]) + 1 if ok.size else rank
            info[f"{what}_auto_target"] = {"max_error": options.max_error}
        else:
            ev = np.cumsum(vals[:rank]) / total if total > 0 else np.ones(rank)
            ok = np.nonzero(ev >= options.explained_variance - 1e-12)[0]
            c = int(ok[0]) + 1 if ok.size else rank
            info[f"{what}_auto_target"] = {"explained_variance": options.explained_variance}
    else:
        c = min(int(requested), rank)
        if c < int(requested):
            info[f"{what}_reduced"] = (
                f"{what} components reduced from {int(requested)} to {c}: the data has rank {rank}"
            )
            log.info(info[f"{what}_reduced"])
    info[f"{what}_rank"] = rank
    return c


def _normals_for(
    points: np.ndarray, normals: np.ndarray | None, topology: Topology, mode: str
) -> tuple[np.ndarray | ComputedNormals | None, str | None]:
    if mode == "none":
        return None, None
    if mode == "input" and normals is None:
        raise AnalysisError("normals='input' but the animation has no normals")
    if normals is not None and mode in ("auto", "input"):
        return normals, "input"
    if topology.n_faces == 0:
        if mode == "computed":
            raise AnalysisError("normals='computed' but the mesh has no faces")
        return None, None
    # computed per chunk of vertices when the offsets are fitted: never all frames' normals
    # at once (they would be as large as the points, the O(l N) term out-of-core avoids)
    return ComputedNormals(points, topology), "computed"


def eigenframes(
    points: np.ndarray,
    segments: Segments,
    *,
    normals: np.ndarray | None = None,
    topology: Topology | None = None,
    options: PCAOptions | None = None,
) -> PCAResult:
    """Position PCA, velocity PCA and normal offsets of an animation.

    Parameters
    ----------
    points : ndarray of float32, shape (l, N, 3)
        Vertex positions, ``l >= 3``.
    segments : Segments
        Runs of naturally successive frames (clips); velocities never cross a boundary.
    normals : ndarray of float32, shape (l, N, 3), optional
        Input normals (see ``PCAOptions.normals``).
    topology : Topology, optional
        Needed to compute normals when the input has none.
    options : PCAOptions, optional

    Returns
    -------
    PCAResult
        Float64 bases, weights and the per-frame norms the metrics need.

    Raises
    ------
    AnalysisError
        Fewer than 3 frames, or all frames identical.
    """
    opts = options or PCAOptions()
    pts = np.asarray(points)
    if pts.ndim != 3 or pts.shape[2] != 3:
        raise AnalysisError(f"points: expected shape (l, N, 3), got {pts.shape}")
    l, n_points, _ = pts.shape
    if l < 3:
        raise AnalysisError(f"points: need at least 3 frames to analyse, got {l}")
    n3 = 3 * n_points
    x = pts.reshape(l, n3)
    b = (min(3 * int(opts.chunk_size), n3) if opts.chunk_size is not None
         else _chunk_cols(l, n3, opts.chunk_bytes))
    # the sweep holds about five float64 chunk buffers per thread and needs no long BLAS
    # inner dimension
    b_sweep = b if opts.chunk_size is not None else min(b, chunk_columns(l))
    info: dict[str, Any] = {}

    clock = _Clock(log)
    # pass 1: the Gram matrix of the frames relative to the first one, y_i = A_i - A_0,
    # float64 chunk by chunk. The shift keeps the products small (no cancellation for a
    # mesh far from the origin) without a reduction pass: centring G afterwards gives the
    # same H G H as centring every column, and the mean falls out of the projection pass.
    # Four rows ride along in the product: A_0 and the x, y, z indicators, so the same
    # syrk yields y_i . A_0 and the per-frame coordinate sums (|A_i|^2 and the centroids).
    from scipy.linalg.blas import dsyrk

    # long input, few vertices: keep the Gram matrix factored (its factor is smaller)
    tall = is_tall(l, n3)
    la = l + 4
    gram: Any = None
    aug: Any = None if tall else np.zeros((la, la), order="F")
    factor = np.empty((l, n3)) if tall else None
    ind = np.zeros((3, 0 if tall else b))
    for d in range(3):
        ind[d, d::3] = 1.0
    buf = np.empty((la, 0 if tall else b))  # the factored path needs no chunk buffer
    for a in range(0, n3, b):
        xs = x[:, a : a + b]
        w = xs.shape[1]
        if factor is not None:
            factor[:, a : a + w] = xs
            factor[:, a : a + w] -= factor[0, a : a + w].copy()
            continue
        blk = buf if w == b else np.empty((la, w))
        # cast by assignment, then subtract in float64 (exact); a casting np.subtract is
        # twice as slow
        blk[:l] = xs
        blk[:l] -= blk[0].copy()
        blk[l] = xs[0]
        blk[l + 1 :] = ind[:, :w]
        # BLAS syrk accumulates into one triangle in place: half the flops of a product
        # and no temporary per chunk
        aug = dsyrk(1.0, blk.T, beta=1.0, c=aug, trans=1, overwrite_c=1)
    if factor is not None:
        x0 = np.asarray(x[0], np.float64)
        shifted_sq = np.einsum("ij,ij->i", factor, factor)
        y_dot_x0 = factor @ x0
        x0_sq = float(x0 @ x0)
        centroid = (factor.reshape(l, n_points, 3).sum(axis=1)
                    + x0.reshape(n_points, 3).sum(axis=0)) / n_points
        factor -= factor.mean(axis=0)
        gram = Factored(factor)
        info["gram"] = "factored (more frames than coordinates)"
    else:
        _mirror_upper(aug)
        y_dot_x0 = aug[:l, l].copy()
        x0_sq = float(aug[l, l])
        centroid = (aug[:l, l + 1 :] + aug[l, l + 1 :]) / n_points
        shifted_sq = np.array(aug.diagonal()[:l])
        # compact the Gram block in place at the front of aug's buffer (columns move left
        # one at a time, never onto data not yet moved): no second l x l copy
        flat = aug.reshape(-1, order="F")
        for j in range(l):
            flat[j * l : (j + 1) * l] = aug[:l, j]
        gram = flat[: l * l].reshape((l, l), order="F")
        # the velocity Gram below needs no centred G (every row of D sums to zero), but
        # centring first keeps both in one l x l buffer
        gram = _center_gram(gram)
    del buf
    frame_sq = shifted_sq + 2 * y_dot_x0 + x0_sq
    clock.lap("gram pass")
    frame_centroid_sq = n_points * np.einsum("ij,ij->i", centroid, centroid)
    frame_centered_sq = np.array(gram.diagonal())
    total = float(gram.trace())
    if not total > 0:
        raise AnalysisError("points: all frames are identical, there is no motion to analyse")

    from . import metrics

    frames = metrics.summed_frames(l)

    def wanted(requested: int | str) -> int:
        # eigenpairs to compute: the request, or the most "auto" may pick
        k = opts.max_components if requested == "auto" else int(requested)
        return max(min(l - 1, k), 1)

    def mean_curve(vecs: np.ndarray, vals: np.ndarray, centered_sq: np.ndarray,
                   sq: np.ndarray) -> Any:
        # per-frame mean of eq. 12 for 1..c_max components, for "auto" with max_error
        return lambda c_max: metrics.relative_curve(metrics.residual_curve(
            centered_sq, vecs[:, :c_max] * np.sqrt(vals[:c_max])), sq, frames)[1]

    vals, vecs = top_eigh(gram, wanted(opts.n_components))
    c = _choose(opts.n_components, vals, total,
                mean_curve(vecs, vals, frame_centered_sq, frame_sq), opts, "position", info)
    clock.lap("position eigenpairs")
    lam, u = vals[:c], vecs[:, :c]
    weights = u * np.sqrt(lam)

    # velocities: V = D Xc, so their Gram matrix follows from G without touching vertices
    dop = segments.difference_operator(opts.velocity_ends)
    # D G D^T by differences of rows, then of the transpose's rows (G symmetric: its
    # transpose is a C-ordered view of the same numbers)
    ends = opts.velocity_ends
    kd = (gram.with_left(dop) if tall
          else diff_rows(diff_rows(gram.T, segments, ends).T, segments, ends).T)
    ones = np.ones(l)
    k1 = kd @ ones
    vgram = _center_gram(kd)  # in place for a matrix (a factor shares its array)
    vmean_sq = float(ones @ k1) / l**2
    vc_dot_vmean = (k1 - k1.mean()) / l  # (H D G D^T 1) / l
    velocity_centered_sq = np.array(vgram.diagonal())
    velocity_sq = np.maximum(velocity_centered_sq + 2 * vc_dot_vmean + vmean_sq, 0.0)
    vel_centroid = dop @ centroid
    velocity_centroid_sq = n_points * np.einsum("ij,ij->i", vel_centroid, vel_centroid)
    vtotal = float(vgram.trace())
    clock.lap("velocity gram")
    if opts.n_velocity_components == 0 or not vtotal > 0:
        cv = 0
        vvals, vvecs = np.zeros(0), np.zeros((l, 0))
        if not vtotal > 0:
            info["velocity_reduced"] = "all frame velocities are equal: no velocity components"
    else:
        vvals, vvecs = top_eigh(vgram, wanted(opts.n_velocity_components))
        cv = _choose(opts.n_velocity_components, vvals, vtotal,
                     mean_curve(vvecs, vvals, velocity_centered_sq, velocity_sq), opts,
                     "velocity", info)
    lv, uv = vvals[:cv], vvecs[:, :cv]
    velocity_weights = uv * np.sqrt(lv)
    clock.lap("velocity eigenpairs")

    # pass 2: one sweep over the vertices, chunk by chunk on every core, maps the
    # eigenvectors back to eigenframes, velocity eigenframes and normal offsets, and
    # gathers the per-vertex sums of eq. 13 and of the normal fit
    rows = np.vstack([
        (u / np.sqrt(lam)).T,
        (dop.T @ (uv / np.sqrt(lv) if cv else uv)).T,
        (dop.T @ ones)[None] / l,
        ones[None] / l,
    ])
    topo = topology if topology is not None else Topology(np.zeros(0, np.int32),
                                                          np.zeros(0, np.int32))
    nrm, source = _normals_for(pts, normals, topo, opts.normals)
    nf = (None if nrm is None else nrm if isinstance(nrm, ComputedNormals)
          else np.asarray(nrm).reshape(l, n3))
    # a vertex that moves by float32 rounding only is still: world-space evaluation of a
    # held prop jitters by an ulp per frame, and eq. 13 divided by that gave Matt
    # E* = 2.8e19. The extent is the RMS distance from the origin of the farthest frame.
    still_sq = (STILL_ULPS * float(np.finfo(np.float32).eps)) ** 2 * float(
        frame_sq.max()) / n_points
    sweep = Sweep(x, nf, rows, u, c, cv, segments, opts.velocity_ends,
                  still_sq).run(b_sweep, opts.threads)
    proj = sweep.proj
    clock.lap("sweep")
    mean = x[0].astype(np.float64) + proj[-1]
    efr = proj[:c].reshape(c, n_points, 3)
    vefr = proj[c : c + cv].reshape(cv, n_points, 3)
    vmean = proj[c + cv].reshape(n_points, 3)
    t1, t2, t3 = sweep.t1, sweep.t2, sweep.t3
    zero_vertices = sweep.zero
    vertex_err = np.empty((l, cv + 1))
    vertex_err[:, 0] = t1
    vw = velocity_weights
    t3m = np.zeros((l, cv, cv))
    iu = np.triu_indices(cv)
    t3m[:, iu[0], iu[1]] = t3
    t3m[:, iu[1], iu[0]] = t3
    for k in range(1, cv + 1):
        w = vw[:, :k]
        vertex_err[:, k] = (t1 - 2 * np.einsum("ik,ik->i", w, t2[:, :k])
                            + np.einsum("ik,ikm,im->i", w, t3m[:, :k, :k], w))
    np.maximum(vertex_err, 0.0, out=vertex_err)

    # normals: least-squares offsets per eigenframe, and the fit's per-frame residuals
    normal_mean = normal_offsets = normal_sq = normal_res = normal_centroid_sq = None
    if nf is not None:
        # the fit is U P with P = U^T Nc; per frame |Nc_i - u_i^T P|^2 expands into
        # |Nc_i|^2 - 2 u_i^T (P Nc_i^T) + u_i^T (P P^T) u_i
        fit_sq = np.einsum("ik,kj,ij->i", u, sweep.pp, u)
        normal_res = np.maximum(sweep.ncsq - 2 * np.einsum("ik,ik->i", u, sweep.q) + fit_sq,
                                0.0)
        normal_offsets = (sweep.offs / np.sqrt(lam)[:, None]).reshape(c, n_points, 3)
        normal_mean = sweep.nmean.reshape(n_points, 3)
        normal_sq = sweep.nsq
        ncent = sweep.ncent / n_points
        normal_centroid_sq = n_points * np.einsum("ij,ij->i", ncent, ncent)

    clock.lap("sweep sums")
    info.update(
        n_components_requested=opts.n_components if isinstance(opts.n_components, str)
        else int(opts.n_components),
        n_velocity_components_requested=opts.n_velocity_components
        if isinstance(opts.n_velocity_components, str) else int(opts.n_velocity_components),
        n_components=c,
        n_velocity_components=cv,
        normal_source=source,
    )
    return PCAResult(
        mean=mean.reshape(n_points, 3), eigenframes=efr, weights=weights,
        gram_eigenvalues=lam, total_variance=total,
        velocity_mean=vmean, velocity_eigenframes=vefr, velocity_weights=velocity_weights,
        velocity_gram_eigenvalues=lv, velocity_total_variance=vtotal,
        normal_mean=normal_mean, normal_offsets=normal_offsets, normal_source=source,
        frame_sq=frame_sq, frame_centered_sq=frame_centered_sq,
        frame_centroid_sq=frame_centroid_sq, velocity_sq=velocity_sq,
        velocity_centered_sq=velocity_centered_sq, velocity_centroid_sq=velocity_centroid_sq,
        normal_sq=normal_sq, normal_residual_sq=normal_res,
        normal_centroid_sq=normal_centroid_sq, velocity_vertex_error=vertex_err,
        velocity_zero_vertices=zero_vertices, velocity_still_sq=still_sq, info=info,
    )

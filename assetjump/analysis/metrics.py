"""Reconstruction errors (eq. 12-13), the KG error and compression ratios.

Definitions (``l`` frames numbered ``0..l-1``, ``N`` points, ``~`` the PCA reconstruction
with ``c`` components; the paper numbers its frames ``0..l`` and sums ``i = 1..l-1``)::

    E(c)   = sum_{i=1}^{l-2} sum_n |p_in - p~_in|^2 / sum_n |p_in|^2              (eq. 12)
    E*(c*) = sum_{i=1}^{l-2} (1/N) sum_n |v_in - v~_in|^2 / |v_in|^2              (eq. 13)

i.e. sums over frames (not means), leaving out the first and the last frame like the paper
(its end velocities are zero by definition). E is each frame's relative squared error of
the geometry; E* is, as the paper says, "a relative velocity error per vertex": the mean
over the vertices of each vertex's relative squared error, which is why it exceeds 100 in
Table 1. Terms whose denominator is zero are skipped (a frame at the origin for E; a
vertex that does not move in that frame for E*, counted in
``E_star_zero_velocity_vertices``). "Does not move" is judged at the input's precision:
a speed of at most ``eigenframes.STILL_ULPS`` float32 rounding steps of the asset's extent
(``PCAResult.velocity_still_sq``) is no motion. Taken at exact zero, a prop held still in
world space, whose evaluated points jitter by an ulp per frame, made a single frame's term
1e19 (the whole Matt character). The ratio form skips frames whose whole velocity is at
that floor for the same reason. ``E_mean``/``E_star_mean`` divide by the number of
frames summed. ``E_star_ratio`` is the velocity error in eq. 12's ratio-of-sums form:
eq. 13 taken literally is dominated by vertices that barely move (a rounding-level velocity
with an ordinary reconstruction error gives a huge ratio), so compare assets by
``E_star_ratio`` when a mesh has nearly static parts.

KG error (Karni and Gotsman): ``100 * ||A - A~|| / ||A - E(A)||`` over all frames, with
``E(A)`` every vertex replaced by its frame's centroid (Frobenius norms).

The squared residuals come from norms, never from reconstructed vertices: with orthonormal
eigenframes ``|A_i - A~_i|^2 = |A_i - F0|^2 - sum_k w_ik^2``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from ..errors import AnalysisError

if TYPE_CHECKING:
    from ..animation import Animation
    from .eigenframes import PCAResult

__all__ = [
    "FRAME_RANGE",
    "MetricsOptions",
    "compression",
    "error_table",
    "errors",
    "relative_curve",
    "residual_curve",
    "summed_frames",
]

FRAME_RANGE = (
    "frames 1..l-2 of 0..l-1 (the paper's i = 1..l-1 over its frames 0..l: first and last "
    "frame left out); zero-denominator terms skipped"
)


@dataclass(frozen=True)
class MetricsOptions:
    """Options of the metrics stage.

    Attributes
    ----------
    per_frame : bool
        Include per-frame relative errors (lists of length ``l``) in the report.
    """

    per_frame: bool = True

    def to_json(self) -> dict[str, Any]:
        return {"per_frame": self.per_frame}


def summed_frames(n_frames: int) -> np.ndarray:
    """Frame indices eq. 12-13 sum over: ``1..l-2``, int64."""
    return np.arange(1, n_frames - 1, dtype=np.int64)


def residual_curve(centered_sq: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """Squared PCA residual per frame for 1..k components.

    Parameters
    ----------
    centered_sq : ndarray of float64, shape (l,)
        ``|A_i - F0|^2`` (the Gram diagonal).
    weights : ndarray of float64, shape (l, k)
        Weights of orthonormal components (columns in the order they are kept).

    Returns
    -------
    ndarray of float64, shape (l, k)
        Column ``j``: ``|A_i - F0|^2 - sum_{m<=j} w_im^2``, clipped at 0 (rounding).
    """
    return np.maximum(centered_sq[:, None] - np.cumsum(weights**2, axis=1), 0.0)


def relative_curve(
    residual_sq: np.ndarray, norm_sq: np.ndarray, frames: np.ndarray, floor: float = 0.0
) -> tuple[np.ndarray, np.ndarray, int]:
    """Sum and mean over ``frames`` of ``residual_sq / norm_sq``.

    Parameters
    ----------
    residual_sq : ndarray of float64, shape (l, n_c)
        Squared residual per frame, one column per component count.
    norm_sq : ndarray of float64, shape (l,)
        Squared norm per frame (the denominator).
    frames : ndarray of int, shape (n,)
    floor : float
        Denominators at or below it are skipped (0: only zero ones).

    Returns
    -------
    sums : ndarray of float64, shape (n_c,)
    means : ndarray of float64, shape (n_c,)
    n_terms : int
        Terms with a denominator above ``floor``.
    """
    res = np.asarray(residual_sq, dtype=np.float64)
    if res.ndim == 1:
        res = res[:, None]
    den = np.asarray(norm_sq, dtype=np.float64)[frames]
    ok = den > floor
    terms = res[frames][ok] / den[ok][:, None]
    sums = terms.sum(axis=0)
    n = int(ok.sum())
    return sums, sums / max(n, 1), n


def _per_frame(res: np.ndarray, den: np.ndarray) -> list[float | None]:
    out: list[float | None] = []
    for r, d in zip(res.tolist(), den.tolist()):
        out.append(r / d if d > 0 else None)
    return out


def _kg(res: np.ndarray, sq: np.ndarray, centroid_sq: np.ndarray) -> float | None:
    den = float(np.sum(np.maximum(sq - centroid_sq, 0.0)))
    return 100.0 * float(np.sqrt(np.sum(res) / den)) if den > 0 else None


def compression(
    n_frames: int, n_points: int, c: int, c_star: int, has_normals: bool,
    extra_bytes: int = 0,
) -> dict[str, Any]:
    """Raw float32 bytes versus stored float32 bytes, per stream and in total.

    Parameters
    ----------
    n_frames, n_points : int
        ``l`` and ``N``.
    c, c_star : int
        Position and velocity components.
    has_normals : bool
        Whether the stored analysis carries normal offsets (and the raw animation normals).
    extra_bytes : int
        Bytes of the jump map and loop table, counted in the total.

    Returns
    -------
    dict
        ``{"positions", "normals", "velocities", "total"}`` ratios (raw / stored, None for
        an absent stream), byte counts, and ``"formula"`` (the total's formula).
    """
    l, n3 = n_frames, 3 * n_points
    raw_stream = 4 * l * n3
    pos = 4 * ((c + 1) * n3 + l * c)
    nrm = 4 * (c + 1) * n3 if has_normals else 0
    vel = 4 * ((c_star + 1) * n3 + l * c_star)
    raw = raw_stream * (2 if has_normals else 1)
    stored = pos + nrm + vel + int(extra_bytes)
    formula = (
        "raw/stored = 4*l*3N*(1+normals) / (4*((c+1)*3N + l*c) + normals*4*(c+1)*3N + "
        "4*((c*+1)*3N + l*c*) + jump map and loop table bytes)"
        f" = {raw} / {stored} with l={l}, N={n_points}, c={c}, c*={c_star}, "
        f"normals={int(has_normals)}"
    )
    return {
        "positions": raw_stream / pos,
        "normals": raw_stream / nrm if nrm else None,
        "velocities": raw_stream / vel,
        "total": raw / stored,
        "raw_bytes": raw,
        "stored_bytes": stored,
        "formula": formula,
    }


def errors(pca: PCAResult, options: MetricsOptions | None = None,
           extra_bytes: int = 0) -> dict[str, Any]:
    """The JSON-able error report of an eigenframe result.

    Parameters
    ----------
    pca : PCAResult
    options : MetricsOptions, optional
    extra_bytes : int
        Jump map and loop table bytes, for the total compression ratio.

    Returns
    -------
    dict
        ``E``, ``E_star`` (eq. 12-13 sums over :data:`FRAME_RANGE`), ``E_mean``,
        ``E_star_mean``, ``E_star_ratio`` (velocities in eq. 12's form), ``KG``,
        ``KG_velocity``, ``normal_fit_error`` (relative RMS
        ``sqrt(sum |n - n~|^2 / sum |n|^2)`` over all frames, None without normals),
        ``E_normals``/``E_normals_mean`` (eq. 12 applied to normals), the explained
        variances, ``compression_ratio``/``compression_formula``/``compression`` (see
        :func:`compression`), ``curve`` (``c``, ``E``, ``E_mean``, ``c_star``, ``E_star``,
        ``E_star_mean``, ``E_star_ratio`` for every component count up to the kept one),
        ``streams`` and optionally ``per_frame``.
    """
    opts = options or MetricsOptions()
    l = pca.n_frames
    frames = summed_frames(l)
    c = pca.weights.shape[1]
    cv = pca.velocity_weights.shape[1]

    res_curve = residual_curve(pca.frame_centered_sq, pca.weights)
    e_sum, e_mean, n_e = relative_curve(res_curve, pca.frame_sq, frames)
    res = res_curve[:, -1]

    if cv:
        vres_curve = residual_curve(pca.velocity_centered_sq, pca.velocity_weights)
    else:
        vres_curve = pca.velocity_centered_sq[:, None].copy()
    # ratio-of-sums form (like eq. 12) for velocities, kept as E_star_ratio
    n_pts = pca.mean.shape[0]
    esr_sum, esr_mean, _ = relative_curve(vres_curve, pca.velocity_sq, frames,
                                          n_pts * pca.velocity_still_sq)
    vres = vres_curve[:, -1]
    # eq. 13: (1/N) sum_n |v_in - v~_in|^2 / |v_in|^2 per frame, summed over the frames
    per_vertex = pca.velocity_vertex_error / n_pts  # (l, cv + 1), column k: k components
    es_all = per_vertex[frames].sum(axis=0)
    n_es = int(frames.size)
    zero_terms = int(pca.velocity_zero_vertices[frames].sum())
    es_sum = es_all[1:] if cv else es_all[:1]
    es_mean = es_sum / max(n_es, 1)

    comp = compression(l, pca.mean.shape[0], c, cv, pca.normal_offsets is not None,
                       extra_bytes)
    out: dict[str, Any] = {
        "frame_range": FRAME_RANGE,
        "E": float(e_sum[-1]),
        "E_star": float(es_sum[-1]),
        "E_mean": float(e_mean[-1]),
        "E_star_mean": float(es_mean[-1]),
        "E_terms": n_e,
        "E_star_terms": n_es,
        "E_star_zero_velocity_vertices": zero_terms,
        "E_star_ratio": float(esr_sum[-1]),
        "E_star_ratio_mean": float(esr_mean[-1]),
        "KG": _kg(res, pca.frame_sq, pca.frame_centroid_sq),
        "KG_velocity": _kg(vres, pca.velocity_sq, pca.velocity_centroid_sq),
        "explained_variance_total": float(pca.explained_variance().sum()),
        "explained_variance_velocity_total": float(pca.velocity_explained_variance().sum()),
        "compression_ratio": comp["total"],
        "compression_formula": comp["formula"],
        "compression": comp,
        "curve": {
            "c": list(range(1, c + 1)),
            "E": e_sum.tolist(),
            "E_mean": e_mean.tolist(),
            "c_star": list(range(1, cv + 1)),
            "E_star": es_sum.tolist() if cv else [],
            "E_star_mean": es_mean.tolist() if cv else [],
            "E_star_ratio": esr_sum.tolist() if cv else [],
        },
    }
    streams: dict[str, Any] = {
        "positions": {"E": out["E"], "E_mean": out["E_mean"], "KG": out["KG"],
                      "components": c, "compression": comp["positions"]},
        "velocities": {"E_star": out["E_star"], "E_star_mean": out["E_star_mean"],
                       "KG": out["KG_velocity"], "components": cv,
                       "compression": comp["velocities"]},
    }
    if pca.normal_residual_sq is not None and pca.normal_sq is not None:
        nres, nsq = pca.normal_residual_sq, pca.normal_sq
        en_sum, en_mean, _ = relative_curve(nres, nsq, frames)
        tot = float(nsq.sum())
        fit = float(np.sqrt(nres.sum() / tot)) if tot > 0 else None
        out.update(normal_fit_error=fit, E_normals=float(en_sum[0]),
                   E_normals_mean=float(en_mean[0]))
        streams["normals"] = {
            "E": out["E_normals"], "E_mean": out["E_normals_mean"], "fit_error": fit,
            "KG": _kg(nres, nsq, pca.normal_centroid_sq)
            if pca.normal_centroid_sq is not None else None,
            "source": pca.normal_source, "compression": comp["normals"],
        }
    else:
        out.update(normal_fit_error=None, E_normals=None, E_normals_mean=None)
        streams["normals"] = None
    out["streams"] = streams
    if opts.per_frame:
        out["per_frame"] = {
            "E": _per_frame(res, pca.frame_sq),
            "E_star": [float(x) for x in per_vertex[:, -1].tolist()],
        }
    return out


def error_table(
    animation: Animation,
    components: Sequence[int] = (1, 2, 5, 10),
    velocity_components: Sequence[int] | None = None,
    **pca_options: Any,
) -> list[dict[str, Any]]:
    """The shape of the paper's Table 1: E and E* for several component counts.

    Parameters
    ----------
    animation : Animation
    components : sequence of int
        Position component counts ``c`` (one row each).
    velocity_components : sequence of int, optional
        Velocity component counts ``c*`` paired with ``components`` (default the same).
    **pca_options
        Further :class:`~assetjump.analysis.eigenframes.PCAOptions` fields
        (``velocity_ends``, ...).

    Returns
    -------
    list of dict
        One row per ``c``: ``{"c", "E", "E_mean", "c_star", "E_star", "E_star_mean"}``;
        counts above the data's rank are clamped to it (the row says the count used).
    """
    from ._segments import Segments
    from .eigenframes import PCAOptions, eigenframes

    cs = [int(x) for x in components]
    cvs = cs if velocity_components is None else [int(x) for x in velocity_components]
    if len(cvs) != len(cs) or not cs or min(cs) < 1 or min(cvs) < 0:
        raise AnalysisError("error_table: need matching, positive component counts")
    opts = PCAOptions(n_components=max(cs), n_velocity_components=max(cvs), normals="none",
                      **pca_options)
    pca = eigenframes(animation.points, Segments.from_clips(animation.n_frames, animation.clips),
                      options=opts)
    rep = errors(pca, MetricsOptions(per_frame=False))
    curve = rep["curve"]
    rows = []
    for c, cv in zip(cs, cvs):
        ci = min(c, len(curve["c"]))
        row: dict[str, Any] = {"c": ci, "E": curve["E"][ci - 1], "E_mean": curve["E_mean"][ci - 1]}
        cvi = min(cv, len(curve["c_star"]))
        if cvi:
            row.update(c_star=cvi, E_star=curve["E_star"][cvi - 1],
                       E_star_mean=curve["E_star_mean"][cvi - 1])
        else:
            row.update(c_star=0, E_star=rep["E_star"] if cv == 0 else None,
                       E_star_mean=rep["E_star_mean"] if cv == 0 else None)
        rows.append(row)
    return rows

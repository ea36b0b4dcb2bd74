"""Analysis engine: pure numpy/scipy, no file formats.

:func:`analyze` runs the stages of the paper's section 2 in order, each one module with an
options dataclass and one documented function:

1. :mod:`.eigenframes` - position PCA (eq. 1), velocity PCA (eq. 4-5), normal offsets;
2. :mod:`.jumpmap` - distances, probabilities and the unpruned jump map (eq. 2-3, 5-8);
3. :mod:`.deadends` - anticipated future cost (before pruning);
4. :mod:`.jumpmap` - pruning into a sparse row-stochastic map;
5. :mod:`.deadends` - restriction to the largest strongly connected component;
6. :mod:`.loops` - the loop table;
7. :mod:`.metrics` - E, E*, KG, compression (eq. 12-13).
"""

from __future__ import annotations

import dataclasses
import logging
from typing import TYPE_CHECKING, Any

import numpy as np

from ..errors import AnalysisError

if TYPE_CHECKING:
    from ..animation import Animation
    from .result import Analysis

__all__ = ["STAGE_OPTIONS", "analyze"]

log = logging.getLogger("assetjump.analysis")

#: Stage name -> (module, options class name); every field is also a keyword of analyze().
STAGE_OPTIONS = {
    "pca": ("eigenframes", "PCAOptions"),
    "jump_map": ("jumpmap", "JumpMapOptions"),
    "dead_ends": ("deadends", "DeadEndOptions"),
    "loops": ("loops", "LoopOptions"),
    "metrics": ("metrics", "MetricsOptions"),
    "sparse": ("_sparse", "SparseOptions"),
}


def _stage_options(kwargs: dict[str, Any]) -> dict[str, Any]:
    import importlib

    out: dict[str, Any] = {}
    left = dict(kwargs)
    for stage, (mod, cls_name) in STAGE_OPTIONS.items():
        cls = getattr(importlib.import_module(f"{__name__}.{mod}"), cls_name)
        names = {f.name for f in dataclasses.fields(cls)}
        mine = {k: left.pop(k) for k in list(left) if k in names}
        try:
            out[stage] = cls(**mine)
        except TypeError as exc:
            raise AnalysisError(f"{stage} options: {exc}") from None
    if left:
        raise AnalysisError(f"unknown analysis option(s): {', '.join(sorted(left))}")
    return out


class _Clock:
    """Stage durations for debug logs (never stored: results must stay byte-identical)."""

    def __init__(self, logger: logging.Logger | None = None) -> None:
        import time

        self._log = logger or log
        self._now = time.perf_counter
        self._t = self._now()

    def lap(self, what: str) -> None:
        t = self._now()
        self._log.debug("%s: %.3f s", what, t - self._t)
        self._t = t


def _readonly(a: np.ndarray | None) -> Any:
    if a is not None:
        a.setflags(write=False)
    return a


def analyze(
    animation: Animation,
    *,
    n_components: int | str = 10,
    n_velocity_components: int | str = 5,
    **options: Any,
) -> Analysis:
    """Analyse an animation: eigenframes, velocity PCA, jump map, dead ends, loops, errors.

    Parameters
    ----------
    animation : Animation
        At least 3 frames. Its clips are segments: transitions exist within and across
        clips, but a clip's last frame is not followed naturally by the next clip's first.
    n_components : int or "auto"
        Position components ``c`` (reduced to the data's rank when larger).
    n_velocity_components : int or "auto"
        Velocity components ``c*``.
    **options
        Any field of :class:`~.eigenframes.PCAOptions`, :class:`~.jumpmap.JumpMapOptions`,
        :class:`~.deadends.DeadEndOptions`, :class:`~.loops.LoopOptions`,
        :class:`~.metrics.MetricsOptions` (for example ``sigma=0.05, sigma_mode="absolute",
        q=0.5, dead_ends="scc", loop_candidates=40, max_loop_length=200, history=3``).

    Returns
    -------
    Analysis
        ``mean``/``eigenframes``/``weights`` float32; ``jump_map`` scipy CSR float64 whose
        rows sum to 1 without self loops; ``loop_table``; JSON-able ``errors``
        (:func:`.metrics.errors`), ``options`` (every stage's options plus ``history``,
        ``sigma``, ``sigma_star`` resolved) and ``diagnostics``.

    Raises
    ------
    AnalysisError
        Fewer than 3 frames, no motion, an unknown or invalid option.
    """
    from ..animation import Animation
    from . import _sparse, deadends, eigenframes, jumpmap, loops, metrics
    from ._segments import Segments
    from .result import Analysis

    if not isinstance(animation, Animation):
        raise AnalysisError(f"analyze: expected an Animation, got {type(animation).__name__}")
    if animation.n_frames < 3:
        raise AnalysisError(
            f"{animation.name}: need at least 3 frames to analyse, got {animation.n_frames}"
        )
    stage = _stage_options(
        {"n_components": n_components, "n_velocity_components": n_velocity_components, **options}
    )
    l = animation.n_frames
    segments = Segments.from_clips(l, animation.clips)

    clock = _Clock()
    pca = eigenframes.eigenframes(
        animation.points, segments, normals=animation.normals, topology=animation.topology,
        options=stage["pca"],
    )
    clock.lap("eigenframes")
    weights = pca.weights.astype(np.float32)
    vweights = pca.velocity_weights.astype(np.float32)

    jm_opts = stage["jump_map"]
    sparse_info: dict[str, Any] | None = None
    if _sparse.use_sparse(l, stage["sparse"]):
        # long inputs: candidate transitions only, nothing l x l is ever stored
        jm, costs, sigma, sigma_star, fc_info, de_info, sparse_info = _sparse.jump_map(
            weights, vweights, segments, jm_opts, stage["dead_ends"], stage["sparse"],
            frame_rate=float(animation.frame_rate))
        clock.lap("jump map (sparse candidates)")
    else:
        p_hat, cost, sigma, sigma_star = jumpmap.scores_and_costs(weights, vweights, segments,
                                                                  jm_opts)
        near = deadends.near_matrix(p_hat > 0, segments, stage["dead_ends"],
                                    float(animation.frame_rate),
                                    deadends.motion_arc(weights, segments))
        # the future cost runs without skips and short cycles (so it sees dead ends) ...
        cost[near] = np.inf
        clock.lap("jump map (dense)")
        scores, fc_info = deadends.anticipate(p_hat, cost, stage["dead_ends"])
        del p_hat
        clock.lap("future cost")
        # ... but pruning compares them as neighbours (else the first frame past a removed
        # skip would become a row's local maximum), and drops them afterwards
        pruned = jumpmap.prune(scores, segments, jm_opts)
        scores[near] = 0.0
        pruned = deadends.drop_transitions(pruned, near, scores)
        del near
        clock.lap("prune")
        jm, de_info = deadends.restrict(pruned, scores, cost, stage["dead_ends"],
                                       segments)
        clock.lap("dead ends")
        costs = jumpmap.sparse_costs(jm, cost)
        del cost
        del scores

    jm = deadends.natural_floor(jm, segments.successor, stage["dead_ends"],
                                float(animation.frame_rate))
    table, loop_info = loops.loop_table(jm, costs, segments, stage["loops"])
    clock.lap("loop table")
    extra = (jm.data.nbytes + jm.indices.nbytes + jm.indptr.nbytes + table.lengths.nbytes
             + table.costs.nbytes + table.jump_offsets.nbytes + table.jumps.nbytes)
    errs = metrics.errors(pca, stage["metrics"], extra_bytes=extra)
    clock.lap("metrics")

    succ = segments.successor
    opts_json: dict[str, Any] = {name: o.to_json() for name, o in stage.items()}
    opts_json["jump_map"].update(sigma_value=sigma, sigma_star_value=sigma_star)
    opts_json.update(
        n_components=pca.info["n_components_requested"],
        n_velocity_components=pca.info["n_velocity_components_requested"],
        history=int(jm_opts.history),
        sigma=sigma,
        sigma_star=sigma_star,
        q=float(jm_opts.q),
        q_star=float(jm_opts.q_star),
        dead_ends=stage["dead_ends"].dead_ends,
        max_loop_length=loop_info["max_length"],
        cost="-log([q+(1-q)exp(-D_{i+1,j}/sigma)][q*+(1-q*)exp(-D*_{i+1,j}/sigma*)])",
    )
    from scipy import sparse

    has_succ = np.nonzero(succ >= 0)[0]
    steps = sparse.csr_matrix((np.ones(has_succ.size), (has_succ, succ[has_succ])),
                              shape=(l, l))
    kept_succ = int((jm.multiply(steps) > 0).nnz)
    diagnostics: dict[str, Any] = {
        "pca": pca.info,
        "dead_ends": {"method": stage["dead_ends"].dead_ends, **de_info,
                      **({"future_cost": fc_info} if fc_info else {}),
                      "frames_without_successor": np.nonzero(succ < 0)[0].tolist()},
        "jump_map": {
            "nnz": int(jm.nnz),
            "mean_out_degree": float(jm.nnz / l),
            "natural_successors_kept": kept_succ,
            "segments": [{"name": n, "start": int(a), "stop": int(b)}
                         for n, (a, b) in zip(segments.names, segments.bounds.tolist())],
            "mode": "sparse" if sparse_info is not None else "dense",
            **({"sparse": sparse_info} if sparse_info is not None else {}),
        },
        "clip_reachability": deadends.clip_reachability(jm, animation.clip_ranges()),
        "loop_table": {**loop_info, "missing_lengths": table.missing_lengths().tolist()},
    }
    n_pts = animation.n_points
    an = Analysis(
        mean=_readonly(pca.mean.astype(np.float32)),
        eigenframes=_readonly(pca.eigenframes.astype(np.float32)),
        weights=_readonly(weights),
        eigenvalues=_readonly(pca.gram_eigenvalues / (l - 1)),
        explained_variance=_readonly(pca.explained_variance()),
        velocity_mean=_readonly(pca.velocity_mean.astype(np.float32)),
        velocity_eigenframes=_readonly(pca.velocity_eigenframes.astype(np.float32)),
        velocity_weights=_readonly(vweights),
        normal_mean=_readonly(None if pca.normal_mean is None
                              else pca.normal_mean.astype(np.float32)),
        normal_offsets=_readonly(None if pca.normal_offsets is None
                                 else pca.normal_offsets.astype(np.float32)),
        jump_map=jm,
        loop_table=table,
        errors=errs,
        compression_ratio=float(errs["compression_ratio"]),
        clips=animation.clips,
        topology=animation.topology,
        times=animation.times,
        frame_rate=animation.frame_rate,
        options=opts_json,
        diagnostics=diagnostics,
        metadata=dict(animation.metadata),
        name=animation.name,
        parts=animation.parts,
        transition_costs=costs,
        looks=animation.looks,
        scenery=animation.scenery,
    )
    clock.lap("diagnostics")
    log.info("analysed %s: %d frames x %d points, c=%d, c*=%d, %d transitions, %d loops",
             animation.name, l, n_pts, an.n_components, an.n_velocity_components, jm.nnz,
             len(table))
    return an

"""Result types of the analysis: :class:`Analysis` and its :class:`LoopTable`.

These are the contract between the analysis engine, synthesis, the format writers and the
renderers; formats store and restore exactly these fields.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..animation import Clip, Part, Topology, check_looks, check_parts, whole_part
from ..errors import AnalysisError, AnimationError
from ..look import PartLook, Scenery

__all__ = ["Analysis", "Loop", "LoopTable", "cycle_frames"]


def cycle_frames(jumps: np.ndarray) -> np.ndarray:
    """Frames of the playable cycle made by backward jumps taken in order.

    Parameters
    ----------
    jumps : ndarray of int, shape (k, 2)
        Ordered jumps ``(source, destination)``, ``k >= 1``. Playing starts at the
        destination of the last jump, plays forward to the first source, jumps to its
        destination, plays forward to the next source, ...; the last jump closes the cycle.

    Returns
    -------
    ndarray of int32, shape (length,)
        The frames of one period; ``length = sum(s[i+1] - d[i] + 1)`` (indices mod k).

    Raises
    ------
    AnalysisError
        If some destination lies after the next source (the cycle cannot be played).
    """
    j = np.asarray(jumps, dtype=np.int64).reshape(-1, 2)
    if j.shape[0] == 0:
        raise AnalysisError("loop has no jumps")
    dests = np.roll(j[:, 1], 1)  # segment i starts at the previous jump's destination
    sources = j[:, 0]
    if np.any(dests > sources):
        raise AnalysisError(f"loop jumps {j.tolist()} cannot be scheduled into a cycle")
    return np.concatenate([np.arange(d, s + 1) for d, s in zip(dests, sources)]).astype(np.int32)


@dataclass(frozen=True)
class Loop:
    """One fixed-length compound loop.

    Attributes
    ----------
    length : int
        Frames in one period.
    cost : float
        Sum of the transition costs of its jumps.
    jumps : tuple of (int, int)
        Ordered backward jumps ``(source, destination)``; see :func:`cycle_frames`.
    """

    length: int
    cost: float
    jumps: tuple[tuple[int, int], ...]

    def frames(self) -> np.ndarray:
        """The frames of one period, int32 shape (length,)."""
        return cycle_frames(np.asarray(self.jumps))


@dataclass(frozen=True, eq=False)
class LoopTable:
    """Cheapest compound loop of every exact length, stored compactly (CSR-like).

    Attributes
    ----------
    lengths : ndarray of int32, shape (n_loops,)
        Increasing loop lengths that have a loop.
    costs : ndarray of float64, shape (n_loops,)
    jump_offsets : ndarray of int32, shape (n_loops + 1,)
        Loop ``i``'s jumps are ``jumps[jump_offsets[i]:jump_offsets[i + 1]]``.
    jumps : ndarray of int32, shape (n_jumps, 2)
        Ordered ``(source, destination)`` pairs of all loops, one loop after another.
    max_length : int
        Largest length that was searched (lengths up to it without a loop have none).
    """

    lengths: np.ndarray
    costs: np.ndarray
    jump_offsets: np.ndarray
    jumps: np.ndarray
    max_length: int

    @classmethod
    def empty(cls, max_length: int = 0) -> LoopTable:
        return cls(
            np.zeros(0, np.int32),
            np.zeros(0, np.float64),
            np.zeros(1, np.int32),
            np.zeros((0, 2), np.int32),
            int(max_length),
        )

    def __len__(self) -> int:
        return int(self.lengths.shape[0])

    def __iter__(self) -> Iterator[Loop]:
        for i in range(len(self)):
            yield self._loop(i)

    def _loop(self, i: int) -> Loop:
        a, b = int(self.jump_offsets[i]), int(self.jump_offsets[i + 1])
        jumps = tuple((int(s), int(d)) for s, d in self.jumps[a:b])
        return Loop(int(self.lengths[i]), float(self.costs[i]), jumps)

    def get(self, length: int) -> Loop | None:
        """The cheapest loop of exactly ``length`` frames, or None."""
        i = int(np.searchsorted(self.lengths, length))
        if i < len(self) and int(self.lengths[i]) == length:
            return self._loop(i)
        return None

    def nearest(self, length: int) -> int | None:
        """The available loop length closest to ``length`` (ties: the shorter)."""
        if len(self) == 0:
            return None
        d = np.abs(self.lengths.astype(np.int64) - int(length))
        return int(self.lengths[int(np.argmin(d))])

    def missing_lengths(self) -> np.ndarray:
        """Lengths 2..max_length for which no loop exists, int32."""
        all_ = np.arange(2, self.max_length + 1, dtype=np.int32)
        return np.setdiff1d(all_, self.lengths).astype(np.int32)


def _facade() -> Any:
    """The ``assetjump`` package, which owns the file formats (this module knows none)."""
    import importlib

    return importlib.import_module(__name__.split(".")[0])


@dataclass(frozen=True, eq=False)
class Analysis:
    """Everything the paper's analysis produces, plus the options used.

    Shapes: ``l`` frames, ``N`` points, ``c`` position components, ``c*`` velocity
    components.

    Attributes
    ----------
    mean : ndarray of float32, shape (N, 3)
        ``F0``, the mean frame.
    eigenframes : ndarray of float32, shape (c, N, 3)
        Orthonormal position eigenframes ``F1..Fc`` (as 3N vectors), deterministic signs.
    weights : ndarray of float32, shape (l, c)
        ``w_ik = <A_i - F0, F_k>``.
    eigenvalues : ndarray of float64, shape (c,)
        Variances of the components (descending).
    explained_variance : ndarray of float64, shape (c,)
        Fraction of the total position variance each component explains.
    velocity_mean : ndarray of float32, shape (N, 3)
    velocity_eigenframes : ndarray of float32, shape (c*, N, 3)
    velocity_weights : ndarray of float32, shape (l, c*)
    normal_mean : ndarray of float32, shape (N, 3) or None
    normal_offsets : ndarray of float32, shape (c, N, 3) or None
        Least-squares fit ``normals_i ~ normal_mean + sum_k w_ik normal_offsets_k``.
    jump_map : scipy.sparse.csr_matrix of float64, shape (l, l)
        Pruned transition probabilities; rows sum to 1, no self loops.
    loop_table : LoopTable
    errors : dict
        JSON-able metrics (E, E*, their per-frame means, KG, per stream); see
        :mod:`assetjump.analysis.metrics`.
    compression_ratio : float
        Raw float32 animation bytes / stored analysis bytes (formula in ``errors``).
    clips : tuple of Clip
    topology : Topology
    times : ndarray of float64, shape (l,)
    frame_rate : float
    options : dict
        JSON-able options every stage used (so an asset records how it was made).
    diagnostics : dict
        JSON-able report: dead ends removed, dropped frames, clip reachability, ...
    metadata : dict
        From the source animation (source path, up axis, meters per unit, ...).
    parts : tuple of Part
        The source animation's part table (:attr:`assetjump.Animation.parts`): which
        points and faces of ``mean`` / ``eigenframes`` belong to which source mesh.
    transition_costs : scipy.sparse.csr_matrix of float64, shape (l, l)
        Cost ``C_ij >= 0`` of every kept transition (:mod:`assetjump.analysis.jumpmap`),
        with exactly ``jump_map``'s ``indptr``/``indices``; what synthesis walks by, computed
        by :func:`~assetjump.analysis.analyze` and stored by every format. When omitted
        (a hand-made analysis, a file of an older format version) it is recomputed once at
        construction from the stored weights and options.
    looks : tuple of PartLook
        The source animation's :attr:`assetjump.Animation.looks` (one per part, or
        empty), for contact sheets; not stored (written assets keep the source's
        materials, and reading them back fills the looks again).
    scenery : Scenery, optional
        The source's meshes that are not parts (:attr:`assetjump.Animation.scenery`),
        for contact sheets; not stored (written assets keep those meshes, and reading
        them back fills it again).
    """

    mean: np.ndarray
    eigenframes: np.ndarray
    weights: np.ndarray
    eigenvalues: np.ndarray
    explained_variance: np.ndarray
    velocity_mean: np.ndarray
    velocity_eigenframes: np.ndarray
    velocity_weights: np.ndarray
    normal_mean: np.ndarray | None
    normal_offsets: np.ndarray | None
    jump_map: Any  # scipy.sparse.csr_matrix; scipy stays a lazy import
    loop_table: LoopTable
    errors: Mapping[str, Any]
    compression_ratio: float
    clips: tuple[Clip, ...]
    topology: Topology
    times: np.ndarray
    frame_rate: float
    options: Mapping[str, Any] = field(default_factory=dict)
    diagnostics: Mapping[str, Any] = field(default_factory=dict)
    metadata: Mapping[str, Any] = field(default_factory=dict)
    name: str = "analysis"
    parts: tuple[Part, ...] = ()
    transition_costs: Any = None  # scipy.sparse.csr_matrix, like jump_map
    looks: tuple[PartLook, ...] = ()
    scenery: Scenery | None = None

    def __post_init__(self) -> None:
        from . import jumpmap
        from .schema import check_analysis

        try:
            object.__setattr__(self, "parts", check_parts(self.parts, self.mean.shape[0],
                                                          self.topology.n_faces))
            object.__setattr__(self, "looks", check_looks(
                self.looks, self.part_ranges(), self.topology.face_vertex_counts))
        except AnimationError as exc:
            raise AnalysisError(str(exc)) from None
        # every stored field against the others, before anything (the cost recomputation
        # below, synthesis) indexes with them
        check_analysis(self)
        costs = (jumpmap.recompute_costs(self) if self.transition_costs is None
                 else self.transition_costs)
        object.__setattr__(self, "transition_costs", jumpmap.check_costs(self.jump_map, costs))

    @property
    def n_frames(self) -> int:
        return int(self.weights.shape[0])

    @property
    def n_components(self) -> int:
        return int(self.weights.shape[1])

    @property
    def n_velocity_components(self) -> int:
        return int(self.velocity_weights.shape[1])

    @property
    def n_points(self) -> int:
        return int(self.mean.shape[0])

    def clip_ranges(self) -> tuple[Clip, ...]:
        """The clips, or one clip spanning every frame when there are none."""
        return self.clips or (Clip(self.name, 0, self.n_frames),)

    def part_ranges(self) -> tuple[Part, ...]:
        """The parts, or one part spanning every point and face when there are none."""
        return self.parts or whole_part(self.name, self.n_points, self.topology.n_faces)

    def save(self, path: Any) -> None:
        """Write the lossless native form (an ``.npz`` archive, deterministic bytes): the
        facade's ``aj.write(analysis, path, format="npz")`` (analysis knows no files)."""
        _facade().write(self, path, format="npz")

    @classmethod
    def load(cls, path: Any) -> Analysis:
        """Read an analysis written by :meth:`save`: the facade's ``aj.read_analysis(path,
        format="npz")`` (validated like every analysis read)."""
        return _facade().read_analysis(path, format="npz")

    def quality_report(self, **options: Any) -> dict[str, Any]:
        """The motion-quality report of random play and steering on this analysis.

        Same as :func:`assetjump.synthesis.quality.quality_report` (``seed``, ``probe``,
        walk options); JSON-able: pops, stutter, coverage, ghosting, steering per clip pair,
        each target with its limit, and ``failures`` naming every target not met.
        """
        from ..synthesis.quality import quality_report

        return quality_report(self, **options)

    def reconstruct_points(self, weights: np.ndarray) -> np.ndarray:
        """Positions from position weights.

        Parameters
        ----------
        weights : ndarray of float, shape (n, c)

        Returns
        -------
        ndarray of float32, shape (n, N, 3)
            ``F0 + sum_k w_k F_k``.
        """
        w = np.asarray(weights, dtype=np.float32)
        c, n = self.n_components, self.n_points
        flat = w @ self.eigenframes.reshape(c, n * 3)
        flat += self.mean.reshape(1, n * 3)
        return flat.reshape(w.shape[0], n, 3)

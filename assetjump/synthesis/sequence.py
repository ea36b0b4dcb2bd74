"""The result of synthesis: which input frame each output frame shows, and its weights."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..analysis.result import Analysis
from ..animation import Part
from ..errors import SynthesisError

__all__ = ["TRANSITION_DTYPE", "Sequence"]

#: One row per jump taken: the jump ``from -> to``, the output index ``start`` where its
#: blend begins, the blend length in frames (0 for a cut) and the jump's cost.
TRANSITION_DTYPE = np.dtype(
    [("from", np.int32), ("to", np.int32), ("start", np.int64), ("blend", np.int32),
     ("cost", np.float64)]
)


@dataclass(frozen=True, eq=False)
class Sequence:
    """A generated frame sequence over an analysis.

    Attributes
    ----------
    source_frames : ndarray of int32, shape (n_out,)
        Input frame each output frame shows; -1 inside a blend.
    weights : ndarray of float32, shape (n_out, c)
        Position weights after blending; ``analysis.reconstruct_points(weights)`` gives
        the geometry.
    transitions : ndarray of TRANSITION_DTYPE, shape (n_jumps,)
        Every jump taken, in output order.
    analysis : Analysis
        The analysis the sequence was generated from.
    seed : int or None
    is_loop : bool
        True when the last frame transitions smoothly to the first (play it cyclically).
    frame_rate : float
    options : dict
        JSON-able options the generator used.
    """

    source_frames: np.ndarray
    weights: np.ndarray
    transitions: np.ndarray
    analysis: Analysis
    seed: int | None = None
    is_loop: bool = False
    frame_rate: float = 30.0
    options: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        n = self.source_frames.shape[0]
        if self.weights.shape != (n, self.analysis.n_components):
            raise SynthesisError(
                f"weights: expected shape {(n, self.analysis.n_components)}, "
                f"got {self.weights.shape}"
            )
        if self.transitions.dtype != TRANSITION_DTYPE:
            raise SynthesisError("transitions: expected TRANSITION_DTYPE records")
        for a in (self.source_frames, self.weights, self.transitions):
            a.setflags(write=False)

    @property
    def n_frames(self) -> int:
        return int(self.source_frames.shape[0])

    @property
    def times(self) -> np.ndarray:
        """Output sample times in seconds, float64 shape (n_out,)."""
        return np.arange(self.n_frames, dtype=np.float64) / self.frame_rate

    @property
    def parts(self) -> tuple[Part, ...]:
        """The analysis's part table (which points belong to which source mesh)."""
        return self.analysis.parts

    @property
    def looks(self) -> tuple[Any, ...]:
        """The analysis's part looks (:attr:`assetjump.Animation.looks`)."""
        return self.analysis.looks

    @property
    def scenery(self) -> Any:
        """The analysis's still meshes (:attr:`assetjump.Animation.scenery`)."""
        return self.analysis.scenery

    def __len__(self) -> int:
        return self.n_frames

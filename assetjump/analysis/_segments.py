"""Frame segments: the runs of frames that play naturally one after another.

Clips are segments; frames outside every clip form segments of their own (one per gap);
with no clips the whole animation is one segment. A segment's last frame has no natural
successor: the last frame of clip A is not followed by the first frame of clip B.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..animation import Clip


@dataclass(frozen=True, eq=False)
class Segments:
    """Partition of ``range(n_frames)`` into consecutive runs.

    Attributes
    ----------
    bounds : ndarray of int64, shape (n_segments, 2)
        ``(start, stop)`` per segment, sorted, covering every frame exactly once.
    names : tuple of str
        Clip name, or ``""`` for a gap between clips.
    label : ndarray of int64, shape (n_frames,)
        Segment index of every frame.
    successor : ndarray of int64, shape (n_frames,)
        ``i + 1`` inside a segment, ``-1`` for a segment's last frame.
    predecessor : ndarray of int64, shape (n_frames,)
        ``i - 1`` inside a segment, ``-1`` for a segment's first frame.
    """

    bounds: np.ndarray
    names: tuple[str, ...]
    label: np.ndarray
    successor: np.ndarray
    predecessor: np.ndarray

    @property
    def n_frames(self) -> int:
        return int(self.label.shape[0])

    @classmethod
    def from_clips(cls, n_frames: int, clips: Sequence[Clip]) -> Segments:
        runs: list[tuple[int, int, str]] = []
        pos = 0
        for clip in sorted(clips, key=lambda c: c.start):
            if clip.start > pos:
                runs.append((pos, clip.start, ""))
            runs.append((clip.start, clip.stop, clip.name))
            pos = clip.stop
        if pos < n_frames:
            runs.append((pos, n_frames, ""))
        bounds = np.array([(a, b) for a, b, _ in runs], dtype=np.int64).reshape(-1, 2)
        label = np.repeat(np.arange(len(runs), dtype=np.int64), bounds[:, 1] - bounds[:, 0])
        idx = np.arange(n_frames, dtype=np.int64)
        succ = idx + 1
        succ[bounds[:, 1] - 1] = -1
        pred = idx - 1
        pred[bounds[:, 0]] = -1
        return cls(bounds, tuple(n for _, _, n in runs), label, succ, pred)

    def difference_operator(self, ends: str = "one-sided"):  # -> scipy.sparse.csr_matrix
        """The velocity operator ``V = D @ A`` of eq. 4, per segment.

        Interior frames use central differences ``(A[i+1] - A[i-1]) / 2``; a segment's first
        and last frame use one-sided differences (``ends="one-sided"``) or zero
        (``ends="zero"``, the paper's ``v_0 = v_l = 0``). A one-frame segment has zero
        velocity. Every row sums to zero, so ``D @ 1 = 0``.

        Returns
        -------
        scipy.sparse.csr_matrix of float64, shape (n_frames, n_frames)
        """
        from scipy import sparse

        rows: list[np.ndarray] = []
        cols: list[np.ndarray] = []
        vals: list[np.ndarray] = []
        for a, b in self.bounds.tolist():
            n = b - a
            if n < 2:
                continue
            inner = np.arange(a + 1, b - 1)
            rows += [inner, inner]
            cols += [inner + 1, inner - 1]
            vals += [np.full(inner.size, 0.5), np.full(inner.size, -0.5)]
            if ends == "one-sided":
                rows += [np.array([a, a, b - 1, b - 1])]
                cols += [np.array([a + 1, a, b - 1, b - 2])]
                vals += [np.array([1.0, -1.0, 1.0, -1.0])]
        n_frames = self.n_frames
        if not rows:
            return sparse.csr_matrix((n_frames, n_frames))
        d = sparse.csr_matrix(
            (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
            shape=(n_frames, n_frames),
        )
        d.sum_duplicates()
        return d

"""The one in-memory animation type every format reads into and every engine works on.

Format quirks (time codes, up axes, units, weight ranges) stay inside the format modules;
everything else sees only :class:`Animation`.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .errors import AnimationError
from .look import PartLook, Scenery

__all__ = ["Animation", "Clip", "Part", "Topology", "vertex_normals"]


@dataclass(frozen=True)
class Clip:
    """A named range of frames of an :class:`Animation`.

    Parameters
    ----------
    name : str
        Clip name (a glTF animation name, a USD clip label, "walk").
    start, stop : int
        Frame range; ``stop`` is exclusive, like a Python slice.
    """

    name: str
    start: int
    stop: int

    def __len__(self) -> int:
        return self.stop - self.start

    def to_json(self) -> dict[str, Any]:
        """Plain-JSON form ``{"name", "start", "stop"}``."""
        return {"name": self.name, "start": int(self.start), "stop": int(self.stop)}

    @classmethod
    def from_json(cls, data: Mapping[str, Any]) -> Clip:
        """Inverse of :meth:`to_json`."""
        return cls(str(data["name"]), int(data["start"]), int(data["stop"]))


@dataclass(frozen=True)
class Part:
    """One source mesh (a glTF primitive, a USD ``Mesh`` prim) inside an :class:`Animation`.

    A character is read as one point set; its parts say which points and faces came from
    where, so writers can put the analysis back into the asset's own meshes.

    Parameters
    ----------
    name : str
        The source's name (glTF node or mesh name, USD prim name).
    source : dict
        Plain-JSON address of the source: glTF ``{"node": i, "mesh": m, "primitive": p}``
        (indices into the source document), USD ``{"prim": "/Root/Body"}``.
    point_start, point_stop : int
        Point range ``[point_start, point_stop)`` of the part in ``Animation.points``
        (axis 1). Primitives that share their vertex accessors share one range.
    face_start, face_stop : int
        Face range of the part in ``face_vertex_counts``.
    material : int, str or None
        Material reference: a glTF material index, a USD material prim path, or None.
    """

    name: str
    source: Mapping[str, Any]
    point_start: int
    point_stop: int
    face_start: int
    face_stop: int
    material: int | str | None = None

    @property
    def n_points(self) -> int:
        return self.point_stop - self.point_start

    @property
    def n_faces(self) -> int:
        return self.face_stop - self.face_start

    def to_json(self) -> dict[str, Any]:
        """Plain-JSON form (``name, source, points: [start, stop], faces: [start, stop],
        material``)."""
        return {"name": self.name, "source": dict(self.source),
                "points": [int(self.point_start), int(self.point_stop)],
                "faces": [int(self.face_start), int(self.face_stop)],
                "material": self.material}

    @classmethod
    def from_json(cls, data: Mapping[str, Any]) -> Part:
        """Inverse of :meth:`to_json`; raises :class:`AnimationError` on malformed data."""
        try:
            (p0, p1), (f0, f1) = data["points"], data["faces"]
            source = data.get("source") or {}
            material = data.get("material")
            if not isinstance(source, Mapping) or not (
                    material is None or isinstance(material, (int, str))) or isinstance(
                    material, bool):
                raise TypeError("source must be an object, material an index, path or null")
            ints = [int(v) for v in (p0, p1, f0, f1)
                    if not isinstance(v, bool) and float(v) == int(v)]
            if len(ints) != 4:
                raise TypeError("ranges must be integers")
            return cls(str(data["name"]), dict(source), ints[0], ints[1], ints[2], ints[3],
                       material)
        except (KeyError, TypeError, ValueError, OverflowError) as exc:
            raise AnimationError(f"parts: malformed part record {data!r:.200} ({exc})") from None


def whole_part(name: str, n_points: int, n_faces: int) -> tuple[Part, ...]:
    """One :class:`Part` covering everything (for animations without a part table)."""
    return (Part(name, {}, 0, n_points, 0, n_faces),)


def check_parts(parts: Sequence[Part], n_points: int, n_faces: int) -> tuple[Part, ...]:
    """Validate part records against the point and face counts they index.

    Returns the parts as a tuple; raises :class:`AnimationError` naming the part whose
    ranges leave ``[0, n_points)`` / ``[0, n_faces)`` or run backwards, or a duplicate name.
    """
    out = tuple(parts)
    names: set[str] = set()
    for part in out:
        if not isinstance(part, Part):
            raise AnimationError(f"parts: expected Part, got {type(part).__name__}")
        if not (0 <= part.point_start <= part.point_stop <= n_points):
            raise AnimationError(
                f"parts: {part.name!r} point range [{part.point_start}, {part.point_stop}) "
                f"outside [0, {n_points}]")
        if not (0 <= part.face_start <= part.face_stop <= n_faces):
            raise AnimationError(
                f"parts: {part.name!r} face range [{part.face_start}, {part.face_stop}) "
                f"outside [0, {n_faces}]")
        if part.name in names:
            raise AnimationError(f"parts: duplicate part name {part.name!r}")
        names.add(part.name)
    return out


def check_faces(counts: np.ndarray, indices: np.ndarray, n_points: int, what: str = ""
                ) -> None:
    """Validate faces in USD's face-vertex form against the points they index.

    ``counts`` (n_faces,) and ``indices`` (sum(counts),) are integer arrays; raises
    :class:`AnimationError` (its message prefixed with ``what``) unless both are 1-D, every
    face has >= 3 corners, the lengths agree and every index lies in ``[0, n_points)``.
    """
    if counts.ndim != 1 or indices.ndim != 1:
        raise AnimationError(f"{what}face_vertex_counts/face_vertex_indices: expected 1-D "
                             "arrays")
    if counts.size and counts.min() < 3:
        raise AnimationError(f"{what}face_vertex_counts: every face needs >= 3 corners, "
                             f"found {int(counts.min())}")
    total = int(counts.sum(dtype=np.int64))
    if total != indices.size:
        raise AnimationError(f"{what}face_vertex_indices: length {indices.size} != "
                             f"sum(face_vertex_counts) {total}")
    if indices.size and (indices.min() < 0 or indices.max() >= n_points):
        raise AnimationError(f"{what}face_vertex_indices: values must lie in [0, {n_points}), "
                             f"found [{int(indices.min())}, {int(indices.max())}]")


def check_looks(looks: Sequence[PartLook], parts: Sequence[Part],
                face_vertex_counts: np.ndarray) -> tuple[PartLook, ...]:
    """Validate :class:`~assetjump.look.PartLook` records against the parts they colour.

    ``looks`` is empty or holds one look per part, in order, each sized for its part's
    points and corners; raises :class:`AnimationError` otherwise.
    """
    out = tuple(looks)
    if not out:
        return out
    if len(out) != len(parts):
        raise AnimationError(f"looks: {len(out)} looks for {len(parts)} parts")
    corner_end = np.concatenate([[0], np.cumsum(face_vertex_counts, dtype=np.int64)])
    for look, part in zip(out, parts):
        if not isinstance(look, PartLook):
            raise AnimationError(f"looks: expected PartLook, got {type(look).__name__}")
        look.check(part.n_points, int(corner_end[part.face_stop] - corner_end[part.face_start]))
    return out


@dataclass(frozen=True, eq=False)
class Topology:
    """Polygon connectivity shared by all frames (USD's face-vertex form).

    Parameters
    ----------
    face_vertex_counts : ndarray of int32, shape (n_faces,)
        Number of corners of each face (>= 3).
    face_vertex_indices : ndarray of int32, shape (sum(face_vertex_counts),)
        Point index of each corner, faces one after another.
    """

    face_vertex_counts: np.ndarray
    face_vertex_indices: np.ndarray

    @property
    def n_faces(self) -> int:
        return int(self.face_vertex_counts.shape[0])

    def triangles(self) -> np.ndarray:
        """Fan-triangulate the faces.

        Returns
        -------
        ndarray of int32, shape (n_triangles, 3)
            Point indices; face ``f`` with corners ``c0..ck`` gives ``(c0, ci, ci+1)``.
        """
        corners = self.triangle_corners()
        if corners.size == 0:
            return np.zeros((0, 3), np.int32)
        return self.face_vertex_indices[corners].astype(np.int32, copy=False)

    def triangle_corners(self) -> np.ndarray:
        """Face-vertex positions of the fan triangles' corners.

        Returns
        -------
        ndarray of int64, shape (n_triangles, 3)
            Indices into ``face_vertex_indices`` (so into face-varying data such as UVs
            per corner), in :meth:`triangles` order.
        """
        counts = self.face_vertex_counts.astype(np.int64)
        if counts.size == 0:
            return np.zeros((0, 3), np.int64)
        starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
        ntri = counts - 2
        face_of_tri = np.repeat(np.arange(counts.size), ntri)
        # position of a triangle inside its face's fan: 0..ntri-1
        local = np.arange(face_of_tri.size) - np.repeat(np.cumsum(ntri) - ntri, ntri)
        base = starts[face_of_tri]
        return np.stack([base, base + local + 1, base + local + 2], axis=1)


def _readonly(a: np.ndarray) -> np.ndarray:
    a.setflags(write=False)
    return a


def _as_array(value: Any, dtype: Any, name: str) -> np.ndarray:
    """Own a read-only C-contiguous array of ``dtype``; copies unless already so."""
    try:
        arr = np.asarray(value)
    except (TypeError, ValueError) as exc:
        raise AnimationError(f"{name}: cannot convert to an array ({exc})") from None
    if arr.dtype.kind not in "fiub":
        raise AnimationError(f"{name}: expected numbers, got dtype {arr.dtype}")
    if arr.dtype.kind == "f" and np.dtype(dtype).kind in "iu":
        if arr.size and (not np.all(np.isfinite(arr)) or np.any(arr != np.round(arr))):
            raise AnimationError(f"{name}: expected integers, got non-integral values")
    if arr.dtype == dtype and arr.flags.c_contiguous and not arr.flags.writeable:
        return arr
    return _readonly(np.ascontiguousarray(arr, dtype=dtype).copy())


def vertex_normals(points: np.ndarray, topology: Topology) -> np.ndarray:
    """Area-weighted vertex normals of one or many frames.

    Parameters
    ----------
    points : ndarray of float, shape (n_frames, n_points, 3) or (n_points, 3)
    topology : Topology

    Returns
    -------
    ndarray of float32, same shape as ``points``
        Unit normals; the sum of the (area-weighted) cross products of the triangles around
        each vertex, normalised. Vertices touched by no face get (0, 0, 1).
    """
    pts = np.asarray(points, dtype=np.float32)
    single = pts.ndim == 2
    if single:
        pts = pts[None]
    n_frames, n_points, _ = pts.shape
    tris = topology.triangles()
    if tris.shape[0] == 0:
        out = np.zeros_like(pts)
        out[..., 2] = 1.0
        return out[0] if single else out
    a = pts[:, tris[:, 0]]
    e1 = pts[:, tris[:, 1]] - a
    e2 = pts[:, tris[:, 2]] - a
    # |cross| is twice the triangle area, so summing raw cross products is area weighting
    cross = np.cross(e1, e2)  # (n_frames, n_tris, 3)
    from scipy import sparse

    n_tris = tris.shape[0]
    rows = tris.reshape(-1)
    cols = np.repeat(np.arange(n_tris), 3)
    scatter = sparse.csr_matrix(
        (np.ones(rows.size, np.float32), (rows, cols)), shape=(n_points, n_tris)
    )
    flat = np.ascontiguousarray(cross.transpose(1, 0, 2)).reshape(n_tris, n_frames * 3)
    acc = np.asarray(scatter @ flat).reshape(n_points, n_frames, 3).transpose(1, 0, 2)
    length = np.linalg.norm(acc, axis=-1, keepdims=True)
    out = np.where(length > 0, acc / np.where(length > 0, length, 1), np.float32(0))
    out[..., 2] = np.where(length[..., 0] > 0, out[..., 2], 1.0)
    out = np.ascontiguousarray(out, dtype=np.float32)
    return out[0] if single else out


@dataclass(frozen=True, eq=False)
class Animation:
    """A mesh animation with constant topology: the type every format reads into.

    Parameters
    ----------
    points : ndarray of float32, shape (n_frames, n_points, 3)
        Vertex positions per frame.
    face_vertex_counts : ndarray of int32, shape (n_faces,)
    face_vertex_indices : ndarray of int32, shape (sum(face_vertex_counts),)
        Polygon connectivity (USD face-vertex form), shared by all frames.
    times : ndarray of float64, shape (n_frames,), optional
        Strictly increasing sample times in seconds; default ``arange(n_frames) / frame_rate``.
    frame_rate : float
        Frames per second (> 0), used when writing and for ``seconds=`` in synthesis.
    normals : ndarray of float32, shape (n_frames, n_points, 3), optional
        Per-vertex normals; ``None`` when the source has none (see :meth:`vertex_normals`).
    clips : tuple of Clip
        Named, sorted, non-overlapping frame ranges (glTF animations, USD clip labels).
    name : str
    metadata : dict
        Source path, prim path or mesh index, up axis, meters per unit, ...
    velocities : ndarray of float32, shape (n_frames, n_points, 3), optional
        Per-vertex velocities in units per second (USD ``velocities``, motion blur).
    parts : tuple of Part
        Which points and faces came from which source mesh; empty when the animation was
        not read from a file (:meth:`part_ranges` then gives one part spanning everything).
    looks : tuple of PartLook
        How each part is coloured (:class:`~assetjump.look.PartLook`: base colour,
        UVs, vertex colours, texture), one per entry of :meth:`part_ranges` in the same
        order; empty when unknown (renderers then draw a neutral grey). Filled by the
        readers from the asset's materials; not stored by writers (the written assets keep
        the source's own materials).
    scenery : Scenery, optional
        The asset's meshes that are not parts (:class:`~assetjump.look.Scenery`: a
        truck's body under its animated wheels, a static ground), read on first use, in
        the same space as ``points``; contact sheets draw them in every frame. Filled by
        the readers; None when unknown. Not stored by writers (the written assets keep
        the source's other meshes).

    All arrays are stored read-only. Construction validates shapes, dtypes, finite values,
    strictly increasing times and topology index ranges, raising :class:`AnimationError`
    naming the field.
    """

    points: np.ndarray
    face_vertex_counts: np.ndarray
    face_vertex_indices: np.ndarray
    # None means "derive from frame_rate"; after __post_init__ it is always an array
    times: np.ndarray = None  # type: ignore[assignment]
    frame_rate: float = 30.0
    normals: np.ndarray | None = None
    clips: tuple[Clip, ...] = ()
    name: str = "animation"
    metadata: Mapping[str, Any] = field(default_factory=dict)
    velocities: np.ndarray | None = None
    parts: tuple[Part, ...] = ()
    looks: tuple[PartLook, ...] = ()
    scenery: Scenery | None = None

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        pts = _as_array(self.points, np.float32, "points")
        if pts.ndim != 3 or pts.shape[2] != 3:
            raise AnimationError(f"points: expected shape (n_frames, n_points, 3), got {pts.shape}")
        if pts.shape[0] < 1 or pts.shape[1] < 1:
            raise AnimationError(f"points: need at least one frame and one point, got {pts.shape}")
        # any NaN/Inf makes a column's float32 sum over the frames non-finite; only then (or
        # on an overflowing sum) pay for the exact elementwise test, which allocates a mask
        # as large as the points. The sums are one BLAS vector-matrix product: memory-bound,
        # 3x faster than ndarray.sum's pairwise reduction on a 300 x 20,000 import, and
        # measured a little faster than the per-frame sums (flat @ ones)
        flat = pts.reshape(pts.shape[0], -1)
        with np.errstate(invalid="ignore", over="ignore"):  # inf - inf: no RuntimeWarning
            total = np.ones(flat.shape[0], np.float32) @ flat
        if not np.isfinite(total).all() and not np.isfinite(pts).all():
            bad = int(np.argwhere(~np.isfinite(pts))[0][0])
            raise AnimationError(f"points: non-finite value (NaN or Inf) in frame {bad}")
        set_(self, "points", pts)
        n_frames, n_points = pts.shape[:2]

        try:
            rate = float(self.frame_rate)
        except (TypeError, ValueError):
            raise AnimationError(
                f"frame_rate: expected a number, got {self.frame_rate!r}") from None
        if not np.isfinite(rate) or rate <= 0:
            raise AnimationError(f"frame_rate: must be finite and > 0, got {rate}")
        set_(self, "frame_rate", rate)

        if self.times is None:
            times = _readonly(np.arange(n_frames, dtype=np.float64) / rate)
        else:
            times = _as_array(self.times, np.float64, "times")
            if times.shape != (n_frames,):
                raise AnimationError(f"times: expected shape ({n_frames},), got {times.shape}")
            if not np.isfinite(times).all():
                raise AnimationError("times: non-finite value (NaN or Inf)")
            if n_frames > 1 and not (np.diff(times) > 0).all():
                bad = int(np.argmax(np.diff(times) <= 0))
                raise AnimationError(
                    f"times: must be strictly increasing (frame {bad + 1}: "
                    f"{times[bad + 1]!r} after {times[bad]!r})"
                )
        set_(self, "times", times)

        counts = _as_array(self.face_vertex_counts, np.int32, "face_vertex_counts")
        indices = _as_array(self.face_vertex_indices, np.int32, "face_vertex_indices")
        check_faces(counts, indices, n_points)
        set_(self, "face_vertex_counts", counts)
        set_(self, "face_vertex_indices", indices)

        for name in ("normals", "velocities"):
            value = getattr(self, name)
            if value is None:
                continue
            arr = _as_array(value, np.float32, name)
            if arr.shape != pts.shape:
                raise AnimationError(f"{name}: expected shape {pts.shape}, got {arr.shape}")
            if not np.isfinite(arr).all():
                raise AnimationError(f"{name}: non-finite value (NaN or Inf)")
            set_(self, name, arr)

        clips = tuple(self.clips)
        names: set[str] = set()
        prev_stop = 0
        for clip in clips:
            if not isinstance(clip, Clip):
                raise AnimationError(f"clips: expected Clip, got {type(clip).__name__}")
            if not (0 <= clip.start < clip.stop <= n_frames):
                raise AnimationError(
                    f"clips: {clip.name!r} range [{clip.start}, {clip.stop}) outside "
                    f"[0, {n_frames})"
                )
            if clip.start < prev_stop:
                raise AnimationError(f"clips: {clip.name!r} overlaps or is out of order")
            if clip.name in names:
                raise AnimationError(f"clips: duplicate clip name {clip.name!r}")
            names.add(clip.name)
            prev_stop = clip.stop
        set_(self, "clips", clips)
        set_(self, "parts", check_parts(self.parts, n_points, counts.shape[0]))
        set_(self, "looks", check_looks(self.looks, self.part_ranges(), counts))
        if self.scenery is not None and not isinstance(self.scenery, Scenery):
            raise AnimationError(f"scenery: expected Scenery, got {type(self.scenery).__name__}")
        set_(self, "name", str(self.name))
        set_(self, "metadata", dict(self.metadata))

    # -- sizes -------------------------------------------------------------------------
    @property
    def n_frames(self) -> int:
        """Number of frames ``l``."""
        return int(self.points.shape[0])

    @property
    def n_points(self) -> int:
        """Number of vertices ``N``."""
        return int(self.points.shape[1])

    @property
    def n_faces(self) -> int:
        return int(self.face_vertex_counts.shape[0])

    @property
    def topology(self) -> Topology:
        """The connectivity as a :class:`Topology`."""
        return Topology(self.face_vertex_counts, self.face_vertex_indices)

    @property
    def duration(self) -> float:
        """Seconds from the first to one frame past the last sample."""
        return float(self.times[-1] - self.times[0]) + 1.0 / self.frame_rate

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Axis-aligned bounds over all frames: ``(min, max)``, each float32 shape (3,)."""
        return self.points.min(axis=(0, 1)), self.points.max(axis=(0, 1))

    def clip_ranges(self) -> tuple[Clip, ...]:
        """The clips, or one clip spanning every frame when there are none."""
        return self.clips or (Clip(self.name, 0, self.n_frames),)

    def part_ranges(self) -> tuple[Part, ...]:
        """The parts, or one part spanning every point and face when there are none."""
        return self.parts or whole_part(self.name, self.n_points, self.n_faces)

    # -- derived animations ------------------------------------------------------------
    def subset(self, frames: Sequence[int] | np.ndarray | slice) -> Animation:
        """A new animation of the selected frames.

        Parameters
        ----------
        frames : slice or sequence of int
            Strictly increasing frame indices (a slice or array).

        Clips keep the selected frames that fall inside them; empty clips are dropped.
        """
        idx = np.arange(self.n_frames)[frames] if isinstance(frames, slice) else np.asarray(frames)
        if idx.ndim != 1 or idx.size == 0 or idx.dtype.kind not in "iu":
            raise AnimationError("subset: frames must be a non-empty 1-D sequence of integers")
        if idx.min() < 0 or idx.max() >= self.n_frames:
            raise AnimationError(f"subset: frame indices must lie in [0, {self.n_frames})")
        if idx.size > 1 and not (np.diff(idx) > 0).all():
            raise AnimationError("subset: frame indices must be strictly increasing")
        clips = []
        for clip in self.clips:
            start, stop = np.searchsorted(idx, [clip.start, clip.stop])
            if stop > start:
                clips.append(Clip(clip.name, int(start), int(stop)))
        return dataclasses.replace(
            self,
            points=self.points[idx],
            times=self.times[idx],
            normals=None if self.normals is None else self.normals[idx],
            velocities=None if self.velocities is None else self.velocities[idx],
            clips=tuple(clips),
        )

    def with_points(self, points: np.ndarray, normals: np.ndarray | None = None) -> Animation:
        """Same topology, clips and metadata with new positions (and normals).

        Parameters
        ----------
        points : ndarray of float32, shape (n_frames', n_points, 3)
            New positions. When the frame count changes, times are re-derived from the
            frame rate and clips are dropped.
        normals : ndarray of float32, same shape as ``points``, optional
        """
        pts = np.asarray(points)
        same_len = pts.ndim == 3 and pts.shape[0] == self.n_frames
        return dataclasses.replace(
            self,
            points=pts,
            normals=normals,
            velocities=None,
            times=self.times if same_len else None,  # type: ignore[arg-type]
            clips=self.clips if same_len else (),
        )

    def vertex_normals(self) -> np.ndarray:
        """Area-weighted normals from the topology, shape (n_frames, n_points, 3) float32."""
        return vertex_normals(self.points, self.topology)

    def normals_or_computed(self) -> np.ndarray:
        """The stored normals, or area-weighted ones computed from the topology."""
        return self.normals if self.normals is not None else self.vertex_normals()

    def __repr__(self) -> str:
        return (
            f"Animation(name={self.name!r}, frames={self.n_frames}, points={self.n_points}, "
            f"faces={self.n_faces}, fps={self.frame_rate:g}, clips={[c.name for c in self.clips]})"
        )

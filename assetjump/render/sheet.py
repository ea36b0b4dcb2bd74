"""Contact sheets: chosen or evenly spaced frames of an animation in a labelled grid."""

from __future__ import annotations

import dataclasses
import logging
import math
import os
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .._version import __version__
from ..animation import Animation, Clip, Topology, check_looks, vertex_normals
from ..errors import AnimationError, AssetJumpError, RenderError
from ._image import write_image
from ._text import Label, draw_labels, text_width
from .camera import Camera, fit_camera
from .raster import Style, fan_edge_mask, render_frames, winding_flipped
from .surface import build_surface

log = logging.getLogger("assetjump.render")

__all__ = ["contact_sheet", "pick_frames", "render_cells"]

_VIEW_OPTIONS = ("azimuth", "elevation", "fov", "up_axis")
_SHEET_OPTIONS = ("labels", "title", "threads", "camera", "source_frames", "looks", "scenery")


def pick_frames(n_frames: int, count: int = 16, frames: Iterable[int] | None = None) -> np.ndarray:
    """The frames a sheet shows.

    Parameters
    ----------
    n_frames : int
        Frames available.
    count : int
        How many evenly spaced frames (first and last included) when ``frames`` is None;
        all frames when ``count >= n_frames``.
    frames : iterable of int, optional
        Explicit frame indices in [0, n_frames), shown in the given order.

    Returns
    -------
    ndarray of int64, shape (k,)
    """
    if frames is not None:
        try:
            idx = np.asarray(list(frames))
        except TypeError:
            raise RenderError("frames: expected a sequence of integers") from None
        if idx.ndim != 1 or idx.size == 0 or idx.dtype.kind not in "iu":
            raise RenderError("frames: expected a non-empty sequence of integers")
        if idx.min() < 0 or idx.max() >= n_frames:
            raise RenderError(f"frames: indices must lie in [0, {n_frames}), got "
                              f"[{int(idx.min())}, {int(idx.max())}]")
        return idx.astype(np.int64)
    if isinstance(count, bool) or not isinstance(count, (int, np.integer)) or count < 1:
        raise RenderError(f"count: expected a positive integer, got {count!r}")
    if count >= n_frames:
        return np.arange(n_frames, dtype=np.int64)
    return np.round(np.linspace(0, n_frames - 1, int(count))).astype(np.int64)


@dataclass
class _Source:
    """What a sheet needs from an Animation, a Sequence or an Analysis."""

    kind: str
    name: str
    n_frames: int
    topology: Topology
    lo: np.ndarray
    hi: np.ndarray
    metadata: dict[str, Any]
    geometry: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray | None]]
    labels: Callable[[int], tuple[str, str]]
    provenance: dict[str, Any]
    source_frames: np.ndarray | None = None
    parts: tuple[Any, ...] = ()
    looks: tuple[Any, ...] = ()
    scenery: Any = None
    n_points: int = 0
    statics: dict[str, int] | None = None

    def short_label(self, i: int) -> str:
        """Frame number, and ``>source`` (``>b`` in a blend) for sequences."""
        if self.source_frames is None:
            return str(i)
        s = int(self.source_frames[i])
        return f"{i}>{s}" if s >= 0 else f"{i}>b"


def _clip_names(clips: tuple[Clip, ...], n_frames: int) -> list[str]:
    names = [""] * n_frames
    if len(clips) > 1:
        for clip in clips:
            names[clip.start:clip.stop] = [clip.name] * (clip.stop - clip.start)
    return names


def _normals(points: np.ndarray, topology: Topology, lo: np.ndarray,
             hi: np.ndarray) -> np.ndarray:
    """Vertex normals computed on unit-scaled points (normals do not depend on scale, and
    float32 cross products of very large or small coordinates would overflow)."""
    centre = (lo.astype(np.float64) + hi) / 2
    scale = float(np.max(hi.astype(np.float64) - lo)) or 1.0
    unit = ((np.asarray(points, np.float64) - centre) / scale).astype(np.float32)
    return vertex_normals(unit, topology)


def _animation_source(anim: Animation) -> _Source:
    lo, hi = _axis_bounds(anim.points, np.min), _axis_bounds(anim.points, np.max)
    clip_of = _clip_names(anim.clips, anim.n_frames)

    def geometry(idx: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
        pts = anim.points[idx]
        nrm = anim.normals[idx] if anim.normals is not None else _normals(pts, anim.topology,
                                                                          lo, hi)
        return pts, nrm

    def labels(i: int) -> tuple[str, str]:
        clip = f"{clip_of[i]} · " if clip_of[i] else ""
        return f"frame {i}", f"{clip}{anim.times[i]:.3f} s"

    return _Source("animation", anim.name, anim.n_frames, anim.topology, lo, hi,
                   dict(anim.metadata), geometry, labels, {}, None, anim.part_ranges(),
                   anim.looks, anim.scenery, anim.n_points)


def _axis_bounds(points: np.ndarray, reduce: Any) -> np.ndarray:
    """Per-coordinate min or max of (..., 3) points; strided per-axis reductions are ~4x
    faster than one reduction over all but the last axis."""
    return np.array([reduce(points[..., k]) for k in range(3)], np.float32)


def _reconstructed_source(analysis: Any, weights: np.ndarray, kind: str,
                          labels: Callable[[int], tuple[str, str]]) -> _Source:
    """Geometry of ``weights`` through :func:`assetjump.synthesis.reconstruct`.

    The bounds are taken over every frame in memory-bounded chunks; only the frames a
    sheet shows are reconstructed with normals.
    """
    from ..synthesis import reconstruct, reconstruct_chunks

    w = np.asarray(weights, np.float32)
    lo = np.full(3, np.inf, np.float32)
    hi = np.full(3, -np.inf, np.float32)
    for chunk in reconstruct_chunks(analysis, w, 256, normals=False):
        lo = np.minimum(lo, _axis_bounds(chunk.points, np.min))
        hi = np.maximum(hi, _axis_bounds(chunk.points, np.max))
    topo = analysis.topology

    def geometry(idx: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
        anim = reconstruct(analysis, w[idx])
        nrm = anim.normals if anim.normals is not None else _normals(anim.points, topo, lo, hi)
        return anim.points, nrm

    return _Source(kind, analysis.name, int(w.shape[0]), topo, lo, hi, dict(analysis.metadata),
                   geometry, labels, {}, None, analysis.part_ranges(), analysis.looks,
                   analysis.scenery, int(analysis.mean.shape[0]))


def _source(obj: Any, source_frames: Any = None) -> _Source:
    from ..analysis.result import Analysis
    from ..synthesis.sequence import Sequence

    if isinstance(obj, Animation):
        src = _animation_source(obj)
        src.provenance = {"source": obj.metadata.get("source", obj.name),
                          "seed": obj.metadata.get("seed")}
        if source_frames is not None:
            recorded = np.asarray(source_frames).reshape(-1)
            if recorded.shape != (obj.n_frames,) or recorded.dtype.kind not in "iu":
                raise RenderError(f"source_frames: expected {obj.n_frames} integers, got "
                                  f"shape {recorded.shape}")

            def baked_labels(i: int) -> tuple[str, str]:
                s = int(recorded[i])
                return f"out {i}", (f"src {s}" if s >= 0 else "blend")

            src.labels = baked_labels
            src.source_frames = recorded
            src.kind = "sequence"
            src.provenance["source_frames_recorded"] = True
        return src
    if isinstance(obj, Analysis):
        times = np.asarray(obj.times)
        clip_of = _clip_names(obj.clips, obj.n_frames)

        def frame_labels(i: int) -> tuple[str, str]:
            clip = f"{clip_of[i]} · " if clip_of[i] else ""
            return f"frame {i}", f"{clip}{times[i]:.3f} s"

        src = _reconstructed_source(obj, obj.weights, "analysis", frame_labels)
        src.provenance = {"source": obj.metadata.get("source", obj.name),
                          "reconstruction": "analysis weights",
                          "components": obj.n_components}
        return src
    if isinstance(obj, Sequence):
        source_frames = np.asarray(obj.source_frames)

        def seq_labels(i: int) -> tuple[str, str]:
            s = int(source_frames[i])
            return f"out {i}", (f"src {s}" if s >= 0 else "blend")

        an = obj.analysis
        src = _reconstructed_source(an, obj.weights, "sequence", seq_labels)
        src.source_frames = source_frames
        src.name = f"{an.name} sequence"
        src.provenance = {"source": an.metadata.get("source", an.name), "seed": obj.seed,
                          "is_loop": bool(obj.is_loop), "sequence_frames": obj.n_frames}
        return src
    raise RenderError(f"contact_sheet: expected an Animation, Sequence or Analysis, got "
                      f"{type(obj).__name__}")


def _up_axis(metadata: dict[str, Any]) -> str:
    for key in ("up_axis", "upAxis", "up"):
        value = metadata.get(key)
        if isinstance(value, str) and value.strip().upper() in ("X", "Y", "Z"):
            return value.strip().upper()
    return "Y"


def _split_options(opts: dict[str, Any]) -> tuple[Style, dict[str, Any], dict[str, Any]]:
    view = {k: opts.pop(k) for k in _VIEW_OPTIONS if k in opts}
    sheet = {k: opts.pop(k) for k in _SHEET_OPTIONS if k in opts}
    try:
        style = Style.from_options(opts)
    except RenderError as exc:
        known = sorted(set(_VIEW_OPTIONS) | set(_SHEET_OPTIONS))
        raise RenderError(f"{exc}; or one of {known}") from None
    return style, view, sheet


def render_cells(obj: Any, frames: np.ndarray | None = None, size: int = 256,
                 **opts: Any) -> tuple[list[np.ndarray], Camera]:
    """Render frames of an Animation, Sequence or Analysis as square cells (no labels).

    Parameters
    ----------
    obj : Animation, Sequence or Analysis
    frames : ndarray of int, shape (k,), optional
        Frame indices; default all.
    size : int
        Cell size in pixels.
    **opts
        :class:`~assetjump.render.raster.Style` fields, and ``azimuth``, ``elevation``,
        ``fov``, ``up_axis``, ``camera`` (a :class:`Camera`), ``threads``, ``looks``,
        ``scenery`` (see :func:`contact_sheet`).

    Returns
    -------
    cells : list of ndarray of float32, shape (size, size, 3)
        Display (sRGB) pixels per frame.
    camera : Camera
        The camera used (fitted once to the bounds of all frames unless given).
    """
    style, view, sheet = _split_options(dict(opts))
    src, sheet = _with_scenery(_source(obj, sheet.get("source_frames")), sheet)
    idx = np.arange(src.n_frames) if frames is None else pick_frames(src.n_frames, 1, frames)
    cells, cam = _render(src, idx, int(size), style, view, sheet)
    return cells, cam


#: frames reconstructed and rasterized together (bounds memory for very long sheets)
_BATCH = 32

#: largest sheet in pixels (about 8000 x 8000)
MAX_SHEET_PIXELS = 64_000_000


def _camera(src: _Source, view: dict[str, Any], sheet: dict[str, Any]) -> Camera:
    cam = sheet.get("camera")
    if cam is None:
        view.setdefault("up_axis", _up_axis(src.metadata))
        try:
            return fit_camera(src.lo, src.hi, **view)
        except TypeError as exc:
            raise RenderError(f"camera options: {exc}") from None
    if not isinstance(cam, Camera):
        raise RenderError(f"camera: expected a Camera, got {type(cam).__name__}")
    return cam


def _render_batches(src: _Source, idx: np.ndarray, size: int, style: Style, cam: Camera,
                    sheet: dict[str, Any]) -> Iterator[tuple[int, np.ndarray]]:
    """``(position in idx, rgb)`` of every frame, a batch of frames at a time."""
    tris = src.topology.triangles()
    mask = fan_edge_mask(src.topology) if style.wireframe else None
    surface = build_surface(src.topology, src.parts, _looks(src, sheet))
    flipped = None  # the winding is decided once, on the first frame, for every batch
    for start in range(0, idx.size, _BATCH):
        batch = idx[start:start + _BATCH]
        pts, nrm = src.geometry(batch)
        if flipped is None and nrm is not None and batch.size:
            flipped = winding_flipped(pts[0], tris, nrm[0])
        rendered = render_frames(pts, tris, cam, size, nrm, style, mask,
                                 threads=sheet.get("threads"), flipped=flipped,
                                 surface=surface)
        for k, (rgb, _) in enumerate(rendered):
            yield start + k, rgb


def _looks(src: _Source, sheet: dict[str, Any]) -> tuple[Any, ...]:
    """The looks to draw: the ``looks=`` option (checked against the parts) or the
    object's own."""
    if "looks" not in sheet:
        return tuple(src.looks)
    try:
        return check_looks(tuple(sheet["looks"] or ()), src.parts,
                           src.topology.face_vertex_counts)
    except (AnimationError, TypeError) as exc:
        raise RenderError(f"looks: {exc}") from None


def _with_scenery(src: _Source, sheet: dict[str, Any]) -> tuple[_Source, dict[str, Any]]:
    """``src`` with the asset's still meshes (:attr:`Animation.scenery`) appended to every
    frame: their points after the animated ones, their faces, parts and looks after the
    parts', their bounds in the framing. The sheet options come back with ``looks``
    resolved (the merged looks are the source's from then on).

    ``scenery=False`` leaves them out; ``looks=()`` draws them plain like the parts.
    """
    if not sheet.get("scenery", True) or src.scenery is None:
        return src, sheet
    try:
        st = src.scenery.meshes()
    except AssetJumpError as exc:
        raise RenderError(f"scenery of {src.scenery.name}: {exc.message}",
                          getattr(exc, "path", None)) from None
    if st is None:
        return src, sheet
    looks = _looks(src, sheet)
    plain = "looks" in sheet and not looks  # looks=(): everything in the style's colour
    sheet = {k: v for k, v in sheet.items() if k != "looks"}
    n0 = int(src.n_points)
    f0 = src.topology.n_faces
    topo = Topology(np.concatenate([src.topology.face_vertex_counts, st.face_vertex_counts]),
                    np.concatenate([src.topology.face_vertex_indices,
                                    st.face_vertex_indices + np.int32(n0)]))
    parts = tuple(src.parts) + tuple(
        dataclasses.replace(p, point_start=p.point_start + n0, point_stop=p.point_stop + n0,
                            face_start=p.face_start + f0, face_stop=p.face_stop + f0)
        for p in st.parts)
    if not plain and (looks or st.looks):
        merged: tuple[Any, ...] = (tuple(looks) or (None,) * len(src.parts)) + (
            tuple(st.looks) or (None,) * len(st.parts))
    else:
        merged = ()
    lo = np.minimum(src.lo, _axis_bounds(st.points, np.min))
    hi = np.maximum(src.hi, _axis_bounds(st.points, np.max))
    still_n = st.normals if st.normals is not None else _normals(st.points, st.topology, lo, hi)
    still_p = st.points
    animated = src.geometry

    def geometry(idx: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
        pts, nrm = animated(idx)
        k = pts.shape[0]
        pts = np.concatenate([pts, np.broadcast_to(still_p, (k, *still_p.shape))], axis=1)
        if nrm is not None:
            nrm = np.concatenate([nrm, np.broadcast_to(still_n, (k, *still_n.shape))], axis=1)
        return pts, nrm

    out = dataclasses.replace(src, topology=topo, lo=lo, hi=hi, geometry=geometry,
                              parts=parts, looks=merged, scenery=None,
                              n_points=n0 + st.n_points,
                              statics={"meshes": len(st.parts), "points": st.n_points})
    return out, sheet


def _look_summary(looks: tuple[Any, ...]) -> dict[str, int]:
    """How many parts the sheet drew with a look, a texture, vertex colours."""
    looks = tuple(lk for lk in looks if lk is not None)
    return {"parts": len(looks),
            "textured": sum(1 for lk in looks if lk.texture is not None and lk.uv is not None),
            "vertex_colors": sum(1 for lk in looks if lk.colors is not None)}


def _render(src: _Source, idx: np.ndarray, size: int, style: Style, view: dict[str, Any],
            sheet: dict[str, Any]) -> tuple[list[np.ndarray], Camera]:
    cam = _camera(src, view, sheet)
    return [rgb for _, rgb in _render_batches(src, idx, size, style, cam, sheet)], cam


def contact_sheet(obj: Any, path: str | os.PathLike[str], count: int = 16, size: int = 256,
                  frames: Iterable[int] | None = None, columns: int | None = None,
                  **opts: Any) -> Path:
    """Render frames of an animation into one labelled grid image.

    Parameters
    ----------
    obj : Animation, Sequence or Analysis
        An animation; a generated :class:`~assetjump.Sequence` (reconstructed with
        :func:`assetjump.synthesis.reconstruct`, each cell labelled with its output frame
        and the source frame it shows, "blend" inside blends); or an
        :class:`~assetjump.Analysis` (its reconstruction of the original weights).
    path : str or PathLike
        Output image; ``.png``, ``.jpg``, ``.exr`` or ``.tif`` by suffix. Written
        atomically, with the provenance (source, frames, seed, camera, style) as a JSON
        string attribute ``assetjump:provenance`` (and ``ImageDescription``).
    count : int
        Evenly spaced frames to show (first and last included) when ``frames`` is None.
    size : int
        Cell width and height in pixels.
    frames : iterable of int, optional
        Explicit frames (output frames for a sequence), in display order.
    columns : int, optional
        Grid columns; default ``ceil(sqrt(k))`` for ``k`` frames.
    **opts
        Drawing options: ``wireframe``, ``shading`` ("phong" | "lambert"), ``backfaces``
        ("tint" | "two-sided" | "cull"), ``supersample``, ``color``, ``background``, ...
        (see :class:`~assetjump.render.raster.Style`); view options ``azimuth``,
        ``elevation``, ``fov``, ``up_axis``, ``camera``; ``labels`` and ``title``
        (default True); ``threads``; ``source_frames`` (int array, one per frame) to
        label an Animation baked from a generated sequence like a Sequence; ``looks``
        (a tuple of :class:`~assetjump.look.PartLook`, one per part) to override the
        object's own ``looks``, ``()`` for the plain grey style colour (still meshes
        included); ``scenery`` (default True; False draws the parts alone).

    Returns
    -------
    Path
        ``path``.

    Raises
    ------
    RenderError
        Unknown option, bad frames/size/columns, unsupported suffix, write failure.

    Notes
    -----
    The camera is fitted once to the bounds of all frames, so the framing is the same in
    every cell. The same input and options give the same pixels (and file bytes).

    Parts are drawn with their look (``obj.looks``, filled by the readers from the
    asset's materials: base colour factor, vertex colours, base-colour texture at
    perspective-correct UVs, alpha mask and blend) times the style's lighting; parts
    without a look, and animations without looks, use ``color``. Alpha-blended layers
    are all composited, sorted by depth per pixel, back to front; single-sided materials
    cull back faces as engines do (double-sided ones show them, lit from their side).

    The asset's other meshes (``obj.scenery``: a truck's body under its rotating wheels,
    a static ground; for an analysis or sequence asset, the source meshes it kept) are
    drawn with their own looks in every cell, still, and the camera framing includes
    them. The provenance records their count and points (``scenery``).
    """
    if isinstance(size, bool) or not isinstance(size, (int, np.integer)) or not 16 <= size <= 4096:
        raise RenderError(f"size: expected an integer 16..4096, got {size!r}")
    style, view, sheet = _split_options(dict(opts))
    show_labels = bool(sheet.get("labels", True))
    show_title = bool(sheet.get("title", True))
    src = _source(obj, sheet.get("source_frames"))
    n_pts = int(src.n_points)  # the title counts the animated points, not the scenery's
    src, sheet = _with_scenery(src, sheet)
    idx = pick_frames(src.n_frames, count, frames)
    k = idx.size
    if columns is None:
        cols = math.ceil(math.sqrt(k))
    elif isinstance(columns, bool) or not isinstance(columns, (int, np.integer)) or columns < 1:
        raise RenderError(f"columns: expected a positive integer, got {columns!r}")
    else:
        cols = int(min(columns, k))
    rows = math.ceil(k / cols)
    gap = max(2, size // 64)
    font = max(9, round(size / 16))
    header = round(font * 2.2) if show_title else 0
    width = cols * size + (cols + 1) * gap
    height = header + rows * size + (rows + 1) * gap
    if width * height > MAX_SHEET_PIXELS:
        raise RenderError(f"sheet of {k} cells at {size} px would be {width}x{height} pixels "
                          f"(limit {MAX_SHEET_PIXELS}); use fewer frames or a smaller size")
    cam = _camera(src, view, sheet)
    sheet_bg = np.array(style.background, np.float32) * 0.6
    img = np.empty((height, width, 3), np.float32)
    img[:] = sheet_bg
    labels: list[Label] = []
    origins = []
    for n, cell in _render_batches(src, idx, int(size), style, cam, sheet):
        r, c = divmod(n, cols)
        x0 = gap + c * (size + gap)
        y0 = header + gap + r * (size + gap)
        img[y0:y0 + size, x0:x0 + size] = cell
        origins.append((x0, y0))
        if show_labels:
            top, bottom = src.labels(int(idx[n]))
            pad = max(3, font // 3)
            if size < 64:  # too narrow for words: only the numbers, on one line
                top, bottom = src.short_label(int(idx[n])), ""
            labels.append(Label(x0 + pad, y0 + pad, top, font, (0.96, 0.96, 0.92),
                                aligny="top", bold=True))
            labels.append(Label(x0 + pad, y0 + size - pad, bottom, max(8, font * 4 // 5),
                                (0.85, 0.88, 0.95), aligny="bottom"))
    if show_title:
        title = f"{src.name}  ({src.kind}, {src.n_frames} frames, {k} shown"
        title += f", {n_pts} points)" if n_pts else ")"
        if text_width(title, font) > width - 2 * gap:
            title = src.name
        labels.append(Label(gap + 2, header // 2 + gap // 2, title, font, (0.92, 0.92, 0.92),
                            aligny="center"))

    provenance = {
        "tool": "assetjump", "version": __version__, "kind": src.kind, "name": src.name,
        **src.provenance,
        "frames": [int(i) for i in idx],
        "count": int(count), "size": int(size), "columns": cols,
        "camera": cam.to_json(), "style": style.to_json(),
        "looks": _look_summary(_looks(src, sheet)),
    }
    if src.statics:
        provenance["scenery"] = src.statics
    recorded = sheet.get("source_frames")
    if recorded is None and src.kind == "sequence":
        recorded = obj.source_frames
    if recorded is not None:
        provenance["source_frames"] = [int(np.asarray(recorded).reshape(-1)[i]) for i in idx]

    def text(buf: Any) -> None:
        draw_labels(buf, labels)

    out = write_image(img, path, provenance, text=text)
    log.info("contact sheet %s: %d frames of %s", out, k, src.name)
    return out

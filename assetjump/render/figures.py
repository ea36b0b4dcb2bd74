"""The paper's figures for one's own data, drawn with numpy and OpenImageIO only.

- :func:`jump_map_figure` is Figure 2: the difference matrix ``D``, the velocity term
  ``P*`` and the final (pruned, row-normalised) jump map side by side, colour-mapped with
  titles and colour bars, plus the reconstruction error curves ``E(c)`` and ``E*(c)``.
- :func:`used_frames_figure` is Figure 3: the source ("used") frame over output time of a
  generated sequence, with its jumps and blends marked.
"""

from __future__ import annotations

import logging
import math
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from .._version import __version__
from ..errors import RenderError
from . import colormap
from ._canvas import INK, Axes, Canvas, fmt, nice_ticks
from ._image import write_image
from ._text import draw_labels

log = logging.getLogger("assetjump.render")

__all__ = ["jump_map_figure", "matrix_panel", "plot_used_frames", "used_frames_figure"]

E_COLOR = (0.10, 0.38, 0.72)
ESTAR_COLOR = (0.86, 0.36, 0.08)
JUMP_COLOR = (0.84, 0.12, 0.15)
BLEND_COLOR = (0.98, 0.85, 0.80)
PLAY_COLOR = (0.10, 0.38, 0.72)

#: largest matrix side drawn one cell per pixel; larger matrices are reduced by blocks
MAX_CELLS = 400


def matrix_panel(matrix: np.ndarray, reduce: str = "max", target: int = 320,
                 ) -> tuple[np.ndarray, int, int]:
    """Resample a square matrix to a panel image of whole pixels per cell.

    Parameters
    ----------
    matrix : ndarray of float, shape (l, l), or a scipy.sparse matrix
        A sparse matrix larger than the panel is reduced without densifying it.
    reduce : {"max", "mean"}
        How blocks are combined when ``l > MAX_CELLS`` (max keeps isolated
        probabilities visible; mean suits distances).
    target : int
        Smallest panel side for small matrices: each cell is drawn as
        ``ceil(target / l)`` pixels.

    Returns
    -------
    values : ndarray of float64, shape (side, side)
        Panel pixel values.
    scale : int
        Pixels per cell (1 when reduced).
    factor : int
        Cells per pixel along each axis (1 when not reduced).
    """
    n = int(matrix.shape[0])
    if n > MAX_CELLS and hasattr(matrix, "tocoo"):
        factor = math.ceil(n / MAX_CELLS)
        side = math.ceil(n / factor)
        coo = matrix.tocoo()
        cells = (coo.row // factor, coo.col // factor)
        values = np.zeros((side, side), np.float64)
        if reduce == "max":
            np.maximum.at(values, cells, np.maximum(coo.data, 0.0))
        else:
            np.add.at(values, cells, coo.data)
            values /= factor * factor
        return values, 1, factor
    m = matrix.toarray() if hasattr(matrix, "toarray") else matrix
    m = np.asarray(m, np.float64)
    if n <= MAX_CELLS:
        scale = max(1, math.ceil(target / n))
        return np.repeat(np.repeat(m, scale, axis=0), scale, axis=1), scale, 1
    factor = math.ceil(n / MAX_CELLS)
    side = math.ceil(n / factor)
    pad = side * factor - n
    padded = np.pad(m, ((0, pad), (0, pad)), mode="edge")
    blocks = padded.reshape(side, factor, side, factor)
    values = blocks.max(axis=(1, 3)) if reduce == "max" else blocks.mean(axis=(1, 3))
    return values, 1, factor


def _dense(matrix: Any, n: int, name: str) -> np.ndarray:
    m = matrix.toarray() if hasattr(matrix, "toarray") else np.asarray(matrix)
    m = np.asarray(m, np.float64)
    if m.shape != (n, n):
        raise RenderError(f"{name}: expected shape {(n, n)}, got {m.shape}")
    return np.nan_to_num(m, nan=0.0, posinf=0.0, neginf=0.0)


def _provenance(kind: str, name: str, source: Any, **extra: Any) -> dict[str, Any]:
    return {"tool": "assetjump", "version": __version__, "kind": kind, "name": name,
            "source": source, **extra}


def _colorbar(canvas: Canvas, x: int, y: int, height: int, vmax: float, width: int = 14) -> None:
    t = np.linspace(1.0, 0.0, height)
    bar = colormap.apply(np.repeat(t[:, None], width, axis=1))
    canvas.image(x, y, bar)
    canvas.frame(x - 1, y - 1, x + width + 1, y + height + 1, INK)
    for tick in nice_ticks(0.0, vmax, 4):
        v = y + (1.0 - tick / vmax) * (height - 1) if vmax > 0 else y + height - 1
        canvas.rect(x + width, v, x + width + 4, v + 1, INK)
        canvas.text(x + width + 6, v, fmt(float(tick)), 11, INK, "left", "center")


def jump_map_figure(analysis: Any, path: str | os.PathLike[str], *,
                    matrices: Mapping[str, np.ndarray] | None = None,
                    panel: int = 320) -> Path:
    """Draw the paper's Figure 2 for an analysis, plus its error curves.

    Parameters
    ----------
    analysis : Analysis
    path : str or PathLike
        Output image (``.png``, ``.jpg``, ``.exr``, ``.tif``), written atomically with a
        JSON provenance attribute that records each panel's pixel box, value range and
        cell scale (so the pixels can be mapped back to values, see
        :func:`assetjump.render.colormap.invert`).
    matrices : mapping, optional
        Dense float64 (l, l) ``"D"`` and ``"P_star"``; default
        :func:`assetjump.analysis.jumpmap.matrices` of ``analysis``.
    panel : int
        Smallest matrix panel side in pixels.

    Returns
    -------
    Path

    Notes
    -----
    Rows are the frame jumped from (top to bottom), columns the frame jumped to (left to
    right). Each panel has its own linear colour scale from 0 to its maximum. The error
    panel plots ``analysis.errors["curve"]`` (``E`` over ``c`` and ``E_star`` over
    ``c_star``) on two y axes, with the chosen component counts dashed; it is left out
    when the analysis has no curve.
    """
    n = int(analysis.n_frames)
    if matrices is None:
        from ..analysis import jumpmap

        matrices = jumpmap.matrices(analysis)
    try:
        d = _dense(matrices["D"], n, "D")
        p_star = _dense(matrices["P_star"], n, "P_star")
    except KeyError as exc:
        raise RenderError(f"jump_map_figure: matrices lack {exc}") from None
    jump = analysis.jump_map
    if tuple(jump.shape) != (n, n):
        raise RenderError(f"jump_map: expected shape {(n, n)}, got {tuple(jump.shape)}")
    if not hasattr(jump, "tocoo") or n <= MAX_CELLS:
        jump = _dense(jump, n, "jump_map")
    specs = [("D", "D: frame distances", d, "mean"),
             ("P_star", "P*: velocity probabilities", p_star, "max"),
             ("jump_map", "Jump map (pruned, rows sum to 1)", jump, "max")]
    images = [matrix_panel(m, reduce, panel) for _, _, m, reduce in specs]
    side = images[0][0].shape[0]

    margin, left, bar_gap, bar_w, bar_lab = 24, 44, 10, 14, 52
    block = left + side + bar_gap + bar_w + bar_lab
    title_h, ptitle_h, xlab_h = 44, 26, 40
    curve = dict(analysis.errors.get("curve") or {}) if hasattr(analysis, "errors") else {}
    has_curve = bool(curve.get("c")) and bool(curve.get("E"))
    curve_h = 300 if has_curve else 0
    width = 2 * margin + 3 * block
    height = title_h + ptitle_h + side + xlab_h + curve_h + margin
    canvas = Canvas(width, height)
    canvas.text(margin, 28, f"{analysis.name}: difference matrix and jump maps ({n} frames)",
                17, INK, bold=True)

    panels = []
    top = title_h + ptitle_h
    ticks = nice_ticks(0, n - 1, 4)
    for k, ((key, title, matrix, reduce), (values, scale, factor)) in enumerate(
            zip(specs, images)):
        x = margin + k * block + left
        peak = float(matrix.max()) if matrix.shape[0] else 0.0
        vmax = peak if np.isfinite(peak) and peak > 0 else 1.0
        canvas.image(x, top, colormap.apply(values, 0.0, vmax))
        canvas.frame(x - 1, top - 1, x + side + 1, top + side + 1, INK)
        canvas.text(x + side / 2, top - 8, title, 13, INK, "center", "bottom", bold=True)
        cell = scale / factor
        for t in ticks:
            c = (t + 0.5) * cell
            canvas.rect(x + c, top + side, x + c + 1, top + side + 4, INK)
            canvas.text(x + c, top + side + 6, fmt(float(t)), 11, INK, "center", "top")
            canvas.rect(x - 4, top + c, x, top + c + 1, INK)
            canvas.text(x - 6, top + c, fmt(float(t)), 11, INK, "right", "center")
        canvas.text(x + side / 2, top + side + 24, "to frame j", 11, INK, "center", "top")
        canvas.vtext(x - 34, top + side / 2, "from frame i", 11, INK)
        _colorbar(canvas, x + side + bar_gap, top, side, vmax, bar_w)
        panels.append({"key": key, "title": title, "box": [x, top, x + side, top + side],
                       "vmin": 0.0, "vmax": vmax, "scale": scale, "factor": factor,
                       "reduce": reduce if factor > 1 else "none"})

    curve_info: dict[str, Any] | None = None
    if has_curve:
        curve_info = _error_curves(canvas, analysis, curve,
                                   (margin + 70, top + side + xlab_h + 40,
                                    width - margin - 70, height - margin - 40))
    else:
        log.info("jump_map_figure: analysis.errors has no 'curve'; error panel left out")

    source = analysis.metadata.get("source", analysis.name)
    prov = _provenance("jump_map_figure", analysis.name, source, frames=n, panels=panels,
                       colormap="assetjump-oklab", curve=curve_info)
    return write_image(canvas.pixels, path, prov, text=lambda buf: draw_labels(buf,
                                                                               canvas.labels))


def _error_curves(canvas: Canvas, analysis: Any, curve: Mapping[str, Any],
                  box: tuple[float, float, float, float]) -> dict[str, Any]:
    c = np.asarray(curve.get("c", []), np.float64)
    e = np.asarray(curve.get("E", []), np.float64)
    cs = np.asarray(curve.get("c_star", []), np.float64)
    # the pooled E* (sum of squared errors / sum of squares) when the analysis has it: eq.
    # 13's per-vertex ratio is dominated by nearly still vertices and can even grow with c*
    pooled = "E_star_ratio" in curve
    es = np.asarray(curve.get("E_star_ratio" if pooled else "E_star", []), np.float64)
    if c.shape != e.shape:
        raise RenderError("errors['curve']: 'c' and 'E' differ in length")
    if cs.shape != es.shape:
        raise RenderError("errors['curve']: 'c_star' and 'E_star' differ in length")
    xs = np.concatenate([c, cs]) if cs.size else c
    xlim = (float(xs.min()), float(xs.max()) if xs.max() > xs.min() else float(xs.min()) + 1)
    elim = (0.0, float(e.max()) * 1.05 if e.size and e.max() > 0 else 1.0)
    eslim = (0.0, float(es.max()) * 1.05 if es.size and es.max() > 0 else 1.0)
    ax = Axes(canvas, box, xlim, elim)
    ax2 = Axes(canvas, box, xlim, eslim)
    x0, y0, x1, y1 = box
    xt = nice_ticks(*xlim, 8)
    xt = xt[np.isclose(xt, np.round(xt))]  # component counts are whole numbers
    ax.grid_and_ticks(xt, nice_ticks(*elim, 5), ycolor=E_COLOR)
    if cs.size:
        ax2.grid_and_ticks(None, nice_ticks(*eslim, 5), right=True, ycolor=ESTAR_COLOR,
                           grid=False)
    ax.outline()
    for count, col in ((analysis.n_components, E_COLOR),
                       (analysis.n_velocity_components, ESTAR_COLOR)):
        if xlim[0] <= count <= xlim[1]:
            u = ax.px(count, 0)[0, 0]
            canvas.segments(np.array([[u, y0]]), np.array([[u, y1]]), col, 1.2, dash=5)
    canvas.polyline(ax.px(c, e), E_COLOR, 2.0)
    canvas.markers(ax.px(c, e), E_COLOR, 3.0)
    if cs.size:
        canvas.polyline(ax2.px(cs, es), ESTAR_COLOR, 2.0)
        canvas.markers(ax2.px(cs, es), ESTAR_COLOR, 3.0)
    canvas.text((x0 + x1) / 2, y0 - 12, "Reconstruction error over the number of components",
                13, INK, "center", "bottom", bold=True)
    canvas.text((x0 + x1) / 2, y1 + 24, "components c", 11, INK, "center", "top")
    canvas.vtext(x0 - 52, (y0 + y1) / 2, "E(c)  positions", 11, E_COLOR)
    if cs.size:
        canvas.vtext(x1 + 58, (y0 + y1) / 2,
                     "E*(c)  velocities" + (" (pooled)" if pooled else ""), 11, ESTAR_COLOR)
    # legend
    lx, ly = x1 - 190, y0 + 14
    canvas.rect(lx - 8, ly - 10, x1 - 6, ly + 38, (1.0, 1.0, 1.0), 0.9)
    canvas.segments(np.array([[lx, ly]]), np.array([[lx + 22, ly]]), E_COLOR, 2.0)
    canvas.text(lx + 28, ly, f"E(c), chosen c = {analysis.n_components}", 11, INK,
                aligny="center")
    if cs.size:
        canvas.segments(np.array([[lx, ly + 20]]), np.array([[lx + 22, ly + 20]]),
                        ESTAR_COLOR, 2.0)
        canvas.text(lx + 28, ly + 20, f"E*(c), chosen c* = {analysis.n_velocity_components}",
                    11, INK, aligny="center")
    return {"box": [float(v) for v in box], "xlim": list(xlim), "E_lim": list(elim),
            "E_star_lim": list(eslim)}


def _occupancy(canvas: Canvas, ax: Axes, out_frames: np.ndarray, src: np.ndarray) -> None:
    """Shade the pixels whose (output bin, source bin) holds at least one shown frame."""
    x0, y0, x1, y1 = (round(v) for v in ax.box)
    w, h = x1 - x0, y1 - y0
    if out_frames.size == 0 or w <= 0 or h <= 0:
        return
    p = ax.px(out_frames, src)
    cols = np.clip(np.floor(p[:, 0]).astype(np.int64) - x0, 0, w - 1)
    yl, yh = ax.ylim
    n_src = round(float(yh) - float(yl)) + 1
    if n_src <= h:
        # fewer source frames than pixel rows: each frame fills its whole band of rows
        per_frame = np.zeros((n_src, w), np.float32)
        np.add.at(per_frame, (np.clip(src - round(float(yl)), 0, n_src - 1), cols), 1.0)
        value = yh - (np.arange(h) + 0.5) / h * (yh - yl)
        band = np.clip(np.rint(value - yl).astype(np.int64), 0, n_src - 1)
        counts = per_frame[band]
    else:
        rows = np.clip(np.floor(p[:, 1]).astype(np.int64) - y0, 0, h - 1)
        counts = np.zeros((h, w), np.float32)
        np.add.at(counts, (rows, cols), 1.0)
    # one frame in a pixel is drawn half strength, two or more fully
    alpha = np.clip(counts / 2.0, 0.0, 1.0)[..., None]
    region = canvas.pixels[y0:y1, x0:x1]
    region[:] = region * (1 - alpha) + np.asarray(PLAY_COLOR, np.float32) * alpha


def used_frames_figure(sequence: Any, path: str | os.PathLike[str], *, width: int = 960,
                       height: int = 440) -> Path:
    """Draw the paper's Figure 3: the source frame shown at each output frame.

    Parameters
    ----------
    sequence : Sequence
    path : str or PathLike
        Output image, written atomically with a JSON provenance attribute (plot box and
        axis ranges included).
    width, height : int
        Image size in pixels.

    Returns
    -------
    Path

    Notes
    -----
    Forward play is drawn as connected lines; each jump ``from -> to`` is a red vertical
    segment at the output frame where it starts, blends (source frame -1) are shaded,
    and the analysis clips are alternating horizontal bands.
    """
    an = sequence.analysis
    return plot_used_frames(sequence.source_frames, sequence.transitions, path,
                            n_source=an.n_frames, clips=an.clip_ranges(), name=an.name,
                            seed=sequence.seed, is_loop=bool(sequence.is_loop),
                            source=an.metadata.get("source", an.name), width=width,
                            height=height)


def plot_used_frames(source_frames: np.ndarray, transitions: np.ndarray,
                     path: str | os.PathLike[str], *, n_source: int,
                     clips: Any = (), name: str = "sequence", seed: int | None = None,
                     is_loop: bool = False, source: Any = None, width: int = 960,
                     height: int = 440) -> Path:
    """:func:`used_frames_figure` from plain arrays (e.g. read back from a sequence asset).

    Parameters
    ----------
    source_frames : ndarray of int, shape (n_out,)
        Source frame per output frame, -1 inside blends.
    transitions : ndarray with fields "from", "to", "start" (TRANSITION_DTYPE), shape (k,)
    n_source : int
        Frames of the analysed animation (the y range).
    clips : sequence of Clip
        Shown as bands when there are several.
    """
    if width < 200 or height < 160:
        raise RenderError(f"used_frames_figure: size {width}x{height} too small (>= 200x160)")
    src = np.asarray(source_frames, np.int64).reshape(-1)
    n_out, l = int(src.size), int(n_source)
    if n_out < 1 or l < 1:
        raise RenderError("used_frames_figure: the sequence has no frames")
    trans = np.asarray(transitions)
    canvas = Canvas(int(width), int(height))
    box = (70.0, 56.0, width - 110.0, height - 56.0)
    x0, y0, x1, y1 = box
    ax = Axes(canvas, box, (0.0, max(1.0, n_out - 1.0)), (0.0, max(1.0, l - 1.0)))
    # clips as bands behind everything
    clips = tuple(clips)
    for k, clip in enumerate(clips):
        if len(clips) > 1:
            top = ax.px(0, clip.stop - 0.5)[0, 1]
            bottom = ax.px(0, clip.start - 0.5)[0, 1]
            if k % 2 == 0:
                canvas.rect(x0, max(y0, top), x1, min(y1, bottom), (0.95, 0.96, 0.98))
            canvas.text(x1 + 8, (max(y0, top) + min(y1, bottom)) / 2, clip.name, 11,
                        (0.35, 0.37, 0.42), "left", "center")
    # more than two output frames per pixel column: lines and markers would be a smear,
    # so draw which source frames each column uses instead
    dense = n_out > 2 * (x1 - x0)
    if not dense:
        blend = src < 0
        if blend.any():
            edges = np.flatnonzero(np.diff(np.concatenate([[0], blend.astype(np.int8), [0]])))
            for a, b in zip(edges[::2], edges[1::2]):
                ua = ax.px(a - 0.5, 0)[0, 0]
                ub = ax.px(b - 0.5, 0)[0, 0]
                canvas.rect(max(x0, ua), y0, min(x1, ub), y1, BLEND_COLOR)
    ax.grid_and_ticks(nice_ticks(0, n_out - 1, 8), nice_ticks(0, l - 1, 6))
    ok = src >= 0
    if dense:
        _occupancy(canvas, ax, np.flatnonzero(ok), src[ok])
    else:
        # forward play: connect consecutive outputs that advance by one source frame
        xs = np.arange(n_out)
        link = ok[:-1] & ok[1:] & (np.diff(src) == 1)
        breaks = np.flatnonzero(~link) + 1
        starts = np.concatenate([[0], breaks])
        stops = np.concatenate([breaks, [n_out]])
        for a, b in zip(starts, stops):
            if not ok[a]:
                continue
            if b - a == 1:
                canvas.markers(ax.px(xs[a], src[a]), PLAY_COLOR, 1.5)
            else:
                canvas.polyline(ax.px(xs[a:b], src[a:b]), PLAY_COLOR, 1.6)
        if trans.size:
            ends = []
            for row in trans:
                st, fr, to = float(row["start"]), float(row["from"]), float(row["to"])
                p = ax.px([st, st], [fr, to])
                canvas.segments(p[:1], p[1:], JUMP_COLOR, 1.6)
                ends.append(p)
            if len(ends) <= 400:
                canvas.markers(np.concatenate(ends), JUMP_COLOR, 2.2)
    ax.outline()
    loop = ", loop" if is_loop else ""
    seed_txt = "" if seed is None else f", seed {seed}"
    canvas.text(x0, 34, f"{name}: used frames of a generated sequence "
                f"({n_out} frames, {len(trans)} jumps{seed_txt}{loop})", 15, INK, bold=True)
    canvas.text((x0 + x1) / 2, y1 + 26, "output frame", 11, INK, "center", "top")
    canvas.vtext(x0 - 50, (y0 + y1) / 2, "used frame", 11, INK)
    # legend
    lx = x0 + 10
    ly = y1 + 40
    if dense:
        canvas.rect(lx, ly - 6, lx + 18, ly + 6, PLAY_COLOR)
        canvas.text(lx + 24, ly, f"source frames shown in each pixel column "
                    f"(~{n_out / (x1 - x0):.0f} output frames); jumps and blends not drawn",
                    11, INK, aligny="center")
    else:
        canvas.segments(np.array([[lx, ly]]), np.array([[lx + 20, ly]]), PLAY_COLOR, 1.6)
        canvas.text(lx + 26, ly, "forward play", 11, INK, aligny="center")
        canvas.segments(np.array([[lx + 130, ly - 6]]), np.array([[lx + 130, ly + 6]]),
                        JUMP_COLOR, 1.2)
        canvas.text(lx + 140, ly, "jump (from -> to)", 11, INK, aligny="center")
        canvas.rect(lx + 270, ly - 6, lx + 288, ly + 6, BLEND_COLOR)
        canvas.text(lx + 294, ly, "blend", 11, INK, aligny="center")

    prov = _provenance("used_frames_figure", name, source, frames=n_out,
                       source_frames=l, jumps=len(trans), seed=seed,
                       is_loop=bool(is_loop), box=list(box),
                       xlim=list(ax.xlim), ylim=list(ax.ylim), dense=bool(dense))
    return write_image(canvas.pixels, path, prov, text=lambda buf: draw_labels(buf,
                                                                               canvas.labels))

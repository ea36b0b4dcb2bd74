"""A small 2-D drawing surface in numpy for figures: rectangles, anti-aliased lines,
markers, images, plot axes with nice ticks; text is queued for OpenImageIO.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ._image import oiio
from ._text import Label, font_path

__all__ = ["Axes", "Canvas", "nice_ticks"]

Color = tuple[float, float, float]

INK: Color = (0.13, 0.14, 0.16)
GRID: Color = (0.88, 0.89, 0.91)
PAPER: Color = (1.0, 1.0, 1.0)


def nice_ticks(lo: float, hi: float, target: int = 5) -> np.ndarray:
    """Round tick values (1, 2, 2.5, 5 x 10^k steps) covering ``[lo, hi]``.

    Returns
    -------
    ndarray of float64, shape (k,)
        Ticks inside ``[lo, hi]`` (inclusive, with a tiny tolerance).
    """
    lo, hi = float(lo), float(hi)
    if not (math.isfinite(lo) and math.isfinite(hi)) or hi <= lo:
        return np.array([lo])
    raw = (hi - lo) / max(1, target)
    mag = 10.0 ** math.floor(math.log10(raw))
    step = next(m * mag for m in (1, 2, 2.5, 5, 10) if m * mag >= raw)
    first = math.ceil(lo / step - 1e-9) * step
    ticks = np.arange(first, hi + step * 1e-9, step)
    return np.round(ticks, 12)


def fmt(value: float) -> str:
    """A short label for a tick value."""
    if value == 0:
        return "0"
    a = abs(value)
    if a >= 1e5 or a < 1e-3:
        return f"{value:.1e}"
    if float(value).is_integer():
        return str(int(value))
    return f"{value:.3g}"


@dataclass
class Canvas:
    """An RGB image being drawn, with its queued labels.

    Parameters
    ----------
    width, height : int
    background : tuple of 3 floats
        Display (sRGB) colour.
    """

    width: int
    height: int
    background: Color = PAPER
    pixels: np.ndarray = field(init=False)
    labels: list[Label] = field(default_factory=list)

    def __post_init__(self) -> None:
        self.pixels = np.empty((self.height, self.width, 3), np.float32)
        self.pixels[:] = self.background

    # -- shapes --------------------------------------------------------------------------
    def rect(self, x0: float, y0: float, x1: float, y1: float, color: Color,
             alpha: float = 1.0) -> None:
        """Fill the pixel box ``[x0, x1) x [y0, y1)`` (rounded to whole pixels)."""
        a, b = max(0, round(x0)), min(self.width, round(x1))
        c, d = max(0, round(y0)), min(self.height, round(y1))
        if a < b and c < d:
            region = self.pixels[c:d, a:b]
            region[:] = region * (1 - alpha) + np.asarray(color, np.float32) * alpha

    def frame(self, x0: float, y0: float, x1: float, y1: float, color: Color = INK,
              width: int = 1) -> None:
        """Outline of a box, ``width`` pixels inside it."""
        self.rect(x0, y0, x1, y0 + width, color)
        self.rect(x0, y1 - width, x1, y1, color)
        self.rect(x0, y0, x0 + width, y1, color)
        self.rect(x1 - width, y0, x1, y1, color)

    def image(self, x: int, y: int, rgb: np.ndarray) -> None:
        """Paste an RGB array with its top-left corner at ``(x, y)``."""
        h, w = rgb.shape[:2]
        self.pixels[y:y + h, x:x + w] = rgb

    def _splat(self, x0: int, y0: int, cover: np.ndarray, color: Color) -> None:
        h, w = cover.shape
        xa, ya = max(0, x0), max(0, y0)
        xb, yb = min(self.width, x0 + w), min(self.height, y0 + h)
        if xa >= xb or ya >= yb:
            return
        cov = cover[ya - y0:yb - y0, xa - x0:xb - x0, None]
        region = self.pixels[ya:yb, xa:xb]
        region[:] = region * (1 - cov) + np.asarray(color, np.float32) * cov

    def segments(self, p0: np.ndarray, p1: np.ndarray, color: Color, width: float = 1.5,
                 dash: float = 0.0) -> None:
        """Anti-aliased line segments from ``p0[i]`` to ``p1[i]`` (pixel coordinates).

        Parameters
        ----------
        p0, p1 : ndarray of float, shape (n, 2)
        width : float
            Line width in pixels.
        dash : float
            Dash (and gap) length in pixels; 0 draws solid lines.
        """
        p0 = np.asarray(p0, np.float64).reshape(-1, 2)
        p1 = np.asarray(p1, np.float64).reshape(-1, 2)
        half = width / 2.0
        for a, b in zip(p0, p1):
            lo = np.floor(np.minimum(a, b) - half - 1).astype(int)
            hi = np.ceil(np.maximum(a, b) + half + 1).astype(int)
            if hi[0] < 0 or hi[1] < 0 or lo[0] >= self.width or lo[1] >= self.height:
                continue
            lo = np.maximum(lo, -1)
            hi = np.minimum(hi, [self.width + 1, self.height + 1])
            xs = np.arange(lo[0], hi[0]) + 0.5
            ys = np.arange(lo[1], hi[1]) + 0.5
            gx, gy = np.meshgrid(xs, ys)
            d = b - a
            length2 = float(d @ d)
            t = np.zeros_like(gx) if length2 == 0 else np.clip(
                ((gx - a[0]) * d[0] + (gy - a[1]) * d[1]) / length2, 0.0, 1.0)
            dist = np.hypot(gx - (a[0] + t * d[0]), gy - (a[1] + t * d[1]))
            cover = np.clip(half + 0.5 - dist, 0.0, 1.0)
            if dash > 0 and length2 > 0:
                along = t * math.sqrt(length2)
                cover *= (np.floor(along / dash) % 2) == 0
            self._splat(int(lo[0]), int(lo[1]), cover, color)

    def polyline(self, xy: np.ndarray, color: Color, width: float = 1.5,
                 dash: float = 0.0) -> None:
        """Connected segments through the points ``xy`` (shape (n, 2)), collinear runs merged."""
        xy = np.asarray(xy, np.float64).reshape(-1, 2)
        if xy.shape[0] < 2:
            return
        keep = np.ones(xy.shape[0], bool)
        if xy.shape[0] > 2:
            d1 = xy[1:-1] - xy[:-2]
            d2 = xy[2:] - xy[1:-1]
            cross = d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0]
            straight = (np.abs(cross) < 1e-6 * (1 + np.abs(d1).sum(1) * np.abs(d2).sum(1))) & (
                (d1 * d2).sum(1) > 0)
            keep[1:-1] = ~straight
        pts = xy[keep]
        self.segments(pts[:-1], pts[1:], color, width, dash)

    def markers(self, xy: np.ndarray, color: Color, radius: float = 3.0) -> None:
        """Filled anti-aliased discs at the points ``xy`` (shape (n, 2))."""
        r = math.ceil(radius + 1)
        offs = np.arange(-r, r + 1)
        for x, y in np.asarray(xy, np.float64).reshape(-1, 2):
            cx, cy = math.floor(x), math.floor(y)
            gx, gy = np.meshgrid(cx + offs + 0.5 - x, cy + offs + 0.5 - y)
            cover = np.clip(radius + 0.5 - np.hypot(gx, gy), 0.0, 1.0)
            self._splat(cx - r, cy - r, cover, color)

    # -- text ------------------------------------------------------------------------------
    def text(self, x: float, y: float, text: str, size: int = 13, color: Color = INK,
             alignx: str = "left", aligny: str = "baseline", bold: bool = False) -> None:
        """Queue a label (drawn by OpenImageIO when the image is written)."""
        self.labels.append(Label(round(x), round(y), text, size, color, alignx, aligny, bold))

    def vtext(self, x: float, y: float, text: str, size: int = 13, color: Color = INK) -> None:
        """Text reading bottom to top, centred on ``(x, y)``; drawn now (rotated buffer)."""
        io = oiio()
        roi = io.ImageBufAlgo.text_size(text, size, font_path())
        if not roi.defined:
            return
        w = roi.xend - roi.xbegin + 4
        h = int(size * 1.5)
        buf = io.ImageBuf(io.ImageSpec(w, h, 1, io.FLOAT))
        io.ImageBufAlgo.render_text(buf, 2, int(size * 1.1), text, size, font_path(), (1.0,))
        rot = io.ImageBufAlgo.rotate270(buf)
        cover = np.asarray(rot.get_pixels(io.FLOAT))[..., 0]
        hh, ww = cover.shape
        self._splat(round(x - ww / 2), round(y - hh / 2), np.clip(cover, 0, 1), color)


@dataclass
class Axes:
    """A plot area mapping data coordinates to canvas pixels.

    Parameters
    ----------
    canvas : Canvas
    box : (x0, y0, x1, y1)
        Pixel rectangle of the plot area.
    xlim, ylim : (lo, hi)
        Data ranges; y grows upwards.
    """

    canvas: Canvas
    box: tuple[float, float, float, float]
    xlim: tuple[float, float]
    ylim: tuple[float, float]

    def px(self, x: Any, y: Any) -> np.ndarray:
        """Data to pixel coordinates, shape (n, 2)."""
        x0, y0, x1, y1 = self.box
        xl, xh = self.xlim
        yl, yh = self.ylim
        xs = np.asarray(x, np.float64)
        ys = np.asarray(y, np.float64)
        u = x0 + (xs - xl) / ((xh - xl) or 1.0) * (x1 - x0)
        v = y1 - (ys - yl) / ((yh - yl) or 1.0) * (y1 - y0)
        return np.stack(np.broadcast_arrays(u, v), axis=-1).reshape(-1, 2)

    def grid_and_ticks(self, xticks: Sequence[float] | np.ndarray | None = None,
                       yticks: Sequence[float] | np.ndarray | None = None, *,
                       right: bool = False, ycolor: Color = INK, grid: bool = True,
                       size: int = 12, xlabels: bool = True) -> None:
        """Grid lines, tick marks and tick labels (y on the left, or right with ``right``)."""
        c = self.canvas
        x0, y0, x1, y1 = self.box
        if xticks is not None:
            for t in xticks:
                u = float(self.px(t, self.ylim[0])[0, 0])
                if grid:
                    c.rect(u, y0, u + 1, y1, GRID)
                c.rect(u, y1, u + 1, y1 + 4, INK)
                if xlabels:
                    c.text(u, y1 + 6, fmt(float(t)), size, INK, "center", "top")
        if yticks is not None:
            for t in yticks:
                v = float(self.px(self.xlim[0], t)[0, 1])
                if grid:
                    c.rect(x0, v, x1, v + 1, GRID)
                if right:
                    c.rect(x1, v, x1 + 4, v + 1, ycolor)
                    c.text(x1 + 7, v, fmt(float(t)), size, ycolor, "left", "center")
                else:
                    c.rect(x0 - 4, v, x0, v + 1, ycolor)
                    c.text(x0 - 7, v, fmt(float(t)), size, ycolor, "right", "center")

    def outline(self) -> None:
        x0, y0, x1, y1 = self.box
        self.canvas.frame(x0, y0, x1 + 1, y1 + 1, INK)

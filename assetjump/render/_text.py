"""Text labels drawn with OpenImageIO's ``render_text`` in the font its wheel ships.

The font is resolved to a file inside the OpenImageIO package first, so labels look the
same on every machine whatever fonts the system has.
"""

from __future__ import annotations

import functools
import logging
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ._image import oiio

log = logging.getLogger("assetjump.render")

__all__ = ["Label", "draw_labels", "font_path", "text_width"]


@functools.lru_cache(maxsize=4)
def font_path(name: str = "DroidSans") -> str:
    """Absolute path of the named font shipped with OpenImageIO, or ``name`` itself."""
    io = oiio()
    root = Path(os.path.dirname(io.__file__))
    for candidate in (root / "share" / "fonts" / "OpenImageIO" / f"{name}.ttf",
                      root / "fonts" / f"{name}.ttf"):
        if candidate.is_file():
            return str(candidate)
    found = sorted(root.rglob(f"{name}.ttf"))
    return str(found[0]) if found else name


@dataclass(frozen=True)
class Label:
    """One line of text to draw.

    Parameters
    ----------
    x, y : int
        Anchor in pixels (``y`` is the baseline unless ``aligny`` says otherwise).
    text : str
    size : int
        Font size in pixels.
    color : tuple of 3 floats
        Display (sRGB) colour.
    alignx : {"left", "center", "right"}
    aligny : {"baseline", "top", "center", "bottom"}
    bold : bool
    """

    x: int
    y: int
    text: str
    size: int = 14
    color: tuple[float, float, float] = (1.0, 1.0, 1.0)
    alignx: str = "left"
    aligny: str = "baseline"
    bold: bool = False


def text_width(text: str, size: int, bold: bool = False) -> int:
    """Advance width in pixels of ``text`` at ``size`` (0 when no font is available)."""
    io = oiio()
    roi = io.ImageBufAlgo.text_size(text, int(size), font_path("DroidSans-Bold" if bold
                                                               else "DroidSans"))
    return int(roi.xend - roi.xbegin) if roi.defined else 0


def draw_labels(buf: Any, labels: list[Label]) -> None:
    """Draw ``labels`` onto an OpenImageIO ImageBuf (alpha-blended, anti-aliased).

    A missing font is logged once and the labels are skipped: a picture without labels is
    still useful, a failed render is not.
    """
    io = oiio()
    nchannels = buf.spec().nchannels
    for lab in labels:
        if not lab.text:
            continue
        color = tuple(lab.color) + ((1.0,) if nchannels == 4 else ())
        ok = io.ImageBufAlgo.render_text(
            buf, int(lab.x), int(lab.y), lab.text, int(lab.size),
            font_path("DroidSans-Bold" if lab.bold else "DroidSans"), color,
            alignx=lab.alignx, aligny=lab.aligny)
        if not ok:
            log.warning("labels skipped: OpenImageIO could not render text (%s)",
                        buf.geterror() or io.geterror())
            return

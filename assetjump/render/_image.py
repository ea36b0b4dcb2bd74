"""Writing images with OpenImageIO: format by suffix, provenance attribute, atomic, deterministic.

Pixels arrive display-referred (sRGB-encoded floats in [0, 1]). PNG, JPEG and TIFF store
them as they are (8, 8 and 16 bits); EXR stores linear half floats, as EXR readers expect.
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path
from typing import Any

import numpy as np

from .._fileio import atomic_path
from ..errors import MissingDependencyError, RenderError

__all__ = ["PROVENANCE_ATTRIBUTE", "SUFFIXES", "read_provenance", "write_image"]

#: name of the string attribute holding the JSON provenance
PROVENANCE_ATTRIBUTE = "assetjump:provenance"

#: suffix -> (OpenImageIO pixel type name, linear?)
SUFFIXES = {
    ".png": ("uint8", False),
    ".jpg": ("uint8", False),
    ".jpeg": ("uint8", False),
    ".tif": ("uint16", False),
    ".tiff": ("uint16", False),
    ".exr": ("half", True),
}


def oiio() -> Any:
    """The OpenImageIO module (imported lazily; a clear error when it is missing)."""
    try:
        import OpenImageIO
    except ImportError as exc:  # pragma: no cover - it is a hard dependency
        raise MissingDependencyError(f"OpenImageIO is needed to write images ({exc})") from None
    return OpenImageIO


def _datetime() -> str:
    # OpenEXR and TIFF writers stamp the current time unless told; a fixed stamp keeps the
    # bytes reproducible (SOURCE_DATE_EPOCH is the reproducible-builds convention)
    epoch = os.environ.get("SOURCE_DATE_EPOCH", "0")
    try:
        seconds = int(epoch)
    except ValueError:
        seconds = 0
    return time.strftime("%Y:%m:%d %H:%M:%S", time.gmtime(seconds))


def write_image(pixels: np.ndarray, path: str | os.PathLike[str],
                provenance: dict[str, Any] | None = None, *,
                description: str | None = None, text: Any = None) -> Path:
    """Write display-referred RGB(A) pixels atomically; the format follows the suffix.

    Parameters
    ----------
    pixels : ndarray of float32, shape (height, width, 3 or 4)
        sRGB-encoded values in [0, 1].
    path : str or PathLike
        ``.png``, ``.jpg``/``.jpeg``, ``.tif``/``.tiff`` or ``.exr``.
    provenance : dict, optional
        JSON-able; stored as the string attribute ``assetjump:provenance`` (PNG, EXR) and
        also as ``ImageDescription`` (the one text field every format keeps).
    description : str, optional
        ``ImageDescription`` when no provenance is given.
    text : callable, optional
        ``text(imagebuf)`` draws labels with OpenImageIO before writing.

    Returns
    -------
    Path
        The written file.
    """
    target = Path(path)
    suffix = target.suffix.lower()
    if suffix not in SUFFIXES:
        raise RenderError(f"unsupported image suffix {suffix!r}; use one of "
                          f"{sorted(SUFFIXES)}", target)
    io = oiio()
    px = np.ascontiguousarray(np.clip(pixels, 0.0, 1.0), dtype=np.float32)
    if px.ndim != 3 or px.shape[2] not in (3, 4):
        raise RenderError(f"pixels: expected shape (h, w, 3|4), got {px.shape}", target)
    buf = io.ImageBuf(io.ImageSpec(px.shape[1], px.shape[0], px.shape[2], io.FLOAT))
    buf.set_pixels(io.ROI(), px)
    if text is not None:
        text(buf)
    px = buf.get_pixels(io.FLOAT)
    type_name, linear = SUFFIXES[suffix]
    if linear:
        from .raster import srgb_to_linear

        px = np.concatenate([srgb_to_linear(px[..., :3]), px[..., 3:]], axis=2)
    spec = io.ImageSpec(px.shape[1], px.shape[0], px.shape[2], io.TypeDesc(type_name))
    spec.attribute("oiio:ColorSpace", "lin_rec709" if linear else "srgb_rec709_scene")
    spec.attribute("Software", "assetjump")
    spec.attribute("DateTime", _datetime())
    if provenance is not None:
        doc = json.dumps(provenance, sort_keys=True, separators=(",", ":"), default=str)
        spec.attribute(PROVENANCE_ATTRIBUTE, doc)
        spec.attribute("ImageDescription", doc)
    elif description:
        spec.attribute("ImageDescription", description)
    if suffix in (".jpg", ".jpeg"):
        spec.attribute("Compression", "jpeg:95")
    if suffix == ".exr":
        spec.attribute("compression", "zip")
    with atomic_path(target) as tmp:
        out = io.ImageOutput.create(str(tmp))
        if out is None:
            raise RenderError(f"OpenImageIO cannot write {suffix} ({io.geterror()})", target)
        try:
            if not out.open(str(tmp), spec):
                raise RenderError(f"cannot open for writing ({out.geterror()})", target)
            if not out.write_image(px):
                raise RenderError(f"cannot write pixels ({out.geterror()})", target)
        finally:
            out.close()
    return target


def read_provenance(path: str | os.PathLike[str]) -> dict[str, Any]:
    """The provenance dict stored by :func:`write_image` (from either attribute).

    Raises
    ------
    RenderError
        When the file cannot be read or holds no assetjump provenance.
    """
    io = oiio()
    inp = io.ImageInput.open(os.fspath(path))
    if inp is None:
        raise RenderError(f"cannot read image ({io.geterror()})", path)
    try:
        spec = inp.spec()
        for name in (PROVENANCE_ATTRIBUTE, "ImageDescription"):
            value = spec.getattribute(name)
            if isinstance(value, str) and value.startswith("{"):
                try:
                    doc = json.loads(value)
                except json.JSONDecodeError:
                    continue
                if isinstance(doc, dict):
                    return doc
    finally:
        inp.close()
    raise RenderError("no assetjump provenance in image", path)

"""Decoding texture images (PNG, JPEG, ... anything OpenImageIO reads, and KTX2 / Basis
Universal through ``opengl_basisu``) for part looks.

Readers hand the bytes (a GLB bufferView, a data URI, a usdz member) or a checked file path
to :func:`decode_image`; the renderer gets float pixels and never sees a file.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import numpy as np

from ..errors import MissingDependencyError, ReadError
from ..look import Once

__all__ = ["MAX_IMAGE_PIXELS", "LazyImage", "decode_image"]

#: largest texture decoded (width x height); bigger images are refused, not allocated
MAX_IMAGE_PIXELS = 1 << 26

#: KTX 2.0 file identifier (glTF KHR_texture_basisu images)
KTX2_MAGIC = b"\xabKTX 20\xbb\r\n\x1a\n"

_MAGIC = ((KTX2_MAGIC[:8], ".ktx2"), (b"\x89PNG", ".png"), (b"\xff\xd8", ".jpg"),
          (b"RIFF", ".webp"), (b"GIF8", ".gif"), (b"BM", ".bmp"), (b"II*\x00", ".tif"),
          (b"MM\x00*", ".tif"),
          (b"\x76\x2f\x31\x01", ".exr"))
#: suffixes trusted without sniffing the file
_KNOWN = frozenset({s for _, s in _MAGIC} | {".jpeg", ".tiff"})
_BASIS = (".ktx2", ".basis")


class LazyImage:
    """Pixels decoded once, on the first call (a sheet may never draw a texture), and
    shared by every caller and render thread after that. Subclasses define ``_decode``."""

    def __init__(self) -> None:
        self._pixels = Once(self._decode)

    def __call__(self) -> np.ndarray:
        return self._pixels()

    def _decode(self) -> np.ndarray:
        raise NotImplementedError


def _suffix(data: bytes, hint: str) -> str:
    for magic, suffix in _MAGIC:
        if data.startswith(magic):
            return suffix
    return hint or ".png"


def decode_image(source: Path, what: str, *, data: bytes | memoryview | None = None,
                 file: Path | None = None, hint: str = "") -> np.ndarray:
    """Decode an image to RGBA floats.

    Parameters
    ----------
    source : Path
        The asset the image belongs to (named in errors).
    what : str
        Which image ("images[0]", "texture tex.png"), named in errors.
    data : bytes, optional
        Encoded image bytes (embedded images).
    file : Path, optional
        An image file already checked to lie inside the asset's folder.
    hint : str
        Suffix to try when the bytes' signature is not recognised (".png").

    Returns
    -------
    ndarray of uint8 or float32, shape (height, width, 4)
        Values as stored (sRGB-encoded colour): uint8 for 8-bit images, else float32 in
        [0, 1]; grey expanded to RGB, alpha opaque when the image has none.

    Raises
    ------
    ReadError
        The image cannot be decoded or is larger than :data:`MAX_IMAGE_PIXELS`.
    MissingDependencyError
        A KTX2 / ``.basis`` image and ``opengl_basisu`` is not installed.

    KTX2 and ``.basis`` images (recognised by their signature, or by ``hint`` / the file
    suffix) are transcoded from their Basis Universal payload (ETC1S or UASTC, the codecs
    ``KHR_texture_basisu`` allows) to RGBA8, level 0.
    """
    try:
        import OpenImageIO as oiio
    except ImportError as exc:  # pragma: no cover - a hard dependency
        raise MissingDependencyError(f"OpenImageIO is needed to read textures ({exc})") from None
    if data is None and file is None:
        raise ReadError(f"{what}: no image data", source)
    if _is_basis(data, file, hint):
        return _decode_basis(source, what, data, file)
    with tempfile.TemporaryDirectory(prefix="assetjump-image-") as tmp:
        if file is None:
            assert data is not None
            raw = bytes(data)
            if not raw:
                raise ReadError(f"{what}: the image is empty", source)
            path = Path(tmp) / f"image{_suffix(raw[:8], hint)}"
            path.write_bytes(raw)
        else:
            path = file
        inp = oiio.ImageInput.open(os.fspath(path))
        if inp is None:
            lines = oiio.geterror().strip().splitlines()
            reason = lines[0] if lines else "unknown format"
            raise ReadError(f"{what}: cannot decode the image ({reason})", source)
        try:
            spec = inp.spec()
            w, h, nch = int(spec.width), int(spec.height), int(spec.nchannels)
            if w < 1 or h < 1 or nch < 1 or w * h > MAX_IMAGE_PIXELS:
                raise ReadError(f"{what}: image of {w}x{h} pixels refused (limit "
                                f"{MAX_IMAGE_PIXELS} pixels)", source)
            # 8-bit images (PNG, JPEG: nearly every texture) stay 8-bit: a quarter of the
            # memory, and the renderer linearises them through a 256-entry table
            eight = spec.format == oiio.UINT8
            px = inp.read_image(0, 0, 0, nch, oiio.UINT8 if eight else oiio.FLOAT)
            if px is None:
                raise ReadError(f"{what}: cannot decode the image ({inp.geterror()})", source)
        finally:
            inp.close()
    px = np.asarray(px, np.uint8 if eight else np.float32).reshape(h, w, nch)
    out = np.full((h, w, 4), 255 if eight else 1.0, px.dtype)
    if nch <= 2:
        out[..., :3] = px[..., :1]
        if nch == 2:
            out[..., 3] = px[..., 1]
    else:
        out[..., :3] = px[..., :3]
        if nch >= 4:
            out[..., 3] = px[..., 3]
    if not eight:
        np.clip(out, 0.0, 1.0, out=out)
    return out


def _is_basis(data: bytes | memoryview | None, file: Path | None, hint: str) -> bool:
    if data is not None:
        return _suffix(bytes(data[:12]), hint) in _BASIS
    assert file is not None
    suffix = file.suffix.lower()
    if suffix in _BASIS or suffix in _KNOWN:
        return suffix in _BASIS
    try:  # an unknown suffix: sniff (a PNG or JPEG is not opened twice)
        with open(file, "rb") as fh:
            return _suffix(fh.read(12), suffix) in _BASIS
    except OSError:
        return False  # OpenImageIO then reports the file


def _decode_basis(source: Path, what: str, data: bytes | memoryview | None,
                  file: Path | None) -> np.ndarray:
    """A KTX2 / .basis image transcoded to RGBA8, (height, width, 4) uint8."""
    try:
        import opengl_basisu as basisu
    except ImportError:
        raise MissingDependencyError(
            f"{source}: {what} is a KTX2 / Basis Universal texture; decoding it needs the "
            "opengl_basisu package (pip install opengl_basisu)") from None
    try:
        if data is not None:
            raw = bytes(data)
        else:
            assert file is not None
            raw = file.read_bytes()
    except OSError as exc:
        raise ReadError(f"{what}: cannot read the image ({exc.strerror or exc})", source) from None
    try:
        tex = basisu.open(raw)
        w, h = int(tex.width), int(tex.height)
        if w < 1 or h < 1 or w * h > MAX_IMAGE_PIXELS:
            raise ReadError(f"{what}: image of {w}x{h} pixels refused (limit "
                            f"{MAX_IMAGE_PIXELS} pixels)", source)
        img = tex.transcode(basisu.Target.RGBA8)
        px = np.asarray(img.data, np.uint8).reshape(int(img.height), int(img.width), 4)
    except (basisu.BasisuError, basisu.UnsupportedError, ValueError) as exc:
        reason = " ".join(str(exc).split())[:160]
        raise ReadError(f"{what}: cannot decode the KTX2 / Basis image ({reason})",
                        source) from None
    if getattr(tex, "y_flipped", False):  # a .basis flag: rows stored bottom-up
        px = px[::-1]
    return np.ascontiguousarray(px)

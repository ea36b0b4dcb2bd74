"""A perceptual colour map defined in OKLab, and its inverse.

The map runs from dark blue-violet through teal and green to light yellow (the familiar
look of scientific colour maps), with lightness rising linearly in OKLab, so equal steps
in value look like equal steps in colour and every colour maps back to one value. It is
computed here from its definition rather than copied from a table.
"""

from __future__ import annotations

import functools

import numpy as np

__all__ = ["LUT_SIZE", "apply", "invert", "lut"]

#: entries in the lookup table
LUT_SIZE = 256

# OKLab -> linear sRGB (Ottosson 2020)
_LMS_FROM_LAB = np.array([[1.0, 0.3963377774, 0.2158037573],
                          [1.0, -0.1055613458, -0.0638541728],
                          [1.0, -0.0894841775, -1.2914855480]])
_RGB_FROM_LMS = np.array([[4.0767416621, -3.3077115913, 0.2309699292],
                          [-1.2684380046, 2.6097574011, -0.3413193965],
                          [-0.0041960863, -0.7034186147, 1.7076147010]])


def _oklab_to_srgb(lab: np.ndarray) -> np.ndarray:
    lms = (lab @ _LMS_FROM_LAB.T) ** 3
    rgb = np.clip(lms @ _RGB_FROM_LMS.T, 0.0, 1.0)
    return np.where(rgb <= 0.0031308, 12.92 * rgb, 1.055 * rgb ** (1 / 2.4) - 0.055)


@functools.lru_cache(maxsize=1)
def lut() -> np.ndarray:
    """The colour map as a table.

    Returns
    -------
    ndarray of float32, shape (LUT_SIZE, 3)
        Display (sRGB) colours for values ``i / (LUT_SIZE - 1)``, read-only.
    """
    t = np.linspace(0.0, 1.0, LUT_SIZE)
    lightness = 0.26 + 0.69 * t
    hue = np.radians(300.0 - 195.0 * t)  # violet -> blue -> teal -> green -> yellow
    chroma = 0.115 + 0.06 * t ** 3 - 0.03 * np.sin(np.pi * t)
    lab = np.stack([lightness, chroma * np.cos(hue), chroma * np.sin(hue)], axis=1)
    table = _oklab_to_srgb(lab).astype(np.float32)
    table.setflags(write=False)
    return table


def apply(values: np.ndarray, vmin: float = 0.0, vmax: float = 1.0) -> np.ndarray:
    """Colours of ``values`` scaled linearly from ``[vmin, vmax]`` to the map.

    Parameters
    ----------
    values : ndarray of float, any shape
        NaN maps to the lowest colour. Values outside the range are clipped.
    vmin, vmax : float

    Returns
    -------
    ndarray of float32, shape ``values.shape + (3,)``
        Display (sRGB) colours; entry ``round(t * 255)`` of :func:`lut` for
        ``t = (v - vmin) / (vmax - vmin)``.
    """
    v = np.asarray(values, dtype=np.float64)
    span = float(vmax) - float(vmin)
    t = (v - float(vmin)) / span if span > 0 else np.zeros_like(v)
    t = np.nan_to_num(np.clip(t, 0.0, 1.0), nan=0.0)
    return lut()[np.rint(t * (LUT_SIZE - 1)).astype(np.int64)]


def invert(colors: np.ndarray, vmin: float = 0.0, vmax: float = 1.0) -> np.ndarray:
    """Values whose colours are nearest to ``colors`` (the inverse of :func:`apply`).

    Parameters
    ----------
    colors : ndarray of float, shape (..., 3)
        Display (sRGB) colours in [0, 1].
    vmin, vmax : float

    Returns
    -------
    ndarray of float64, shape ``colors.shape[:-1]``
    """
    c = np.asarray(colors, dtype=np.float64)
    table = lut().astype(np.float64)
    d = ((c[..., None, :] - table) ** 2).sum(axis=-1)
    t = np.argmin(d, axis=-1) / (LUT_SIZE - 1)
    return float(vmin) + t * (float(vmax) - float(vmin))

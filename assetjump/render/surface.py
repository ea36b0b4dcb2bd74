"""Part looks (:mod:`assetjump.look`) as per-triangle data the rasterizer shades with.

:func:`build_surface` runs once per sheet: it expands every part's UVs and vertex colours
to the three corners of each of its triangles (the fan triangulation of
:meth:`Topology.triangles <assetjump.animation.Topology.triangles>`), and decodes and
linearises each texture once. :func:`albedo` then gives the base colour at shaded pixels
from perspective-correct barycentrics.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from ..animation import Part, Topology
from ..errors import AssetJumpError, RenderError
from ..look import PartLook

__all__ = ["Material", "Surface", "albedo", "build_surface", "linear_texture", "mip_levels",
           "sample_texture"]


@dataclass(frozen=True, eq=False)
class Material:
    """One part's colouring, ready to shade.

    Attributes
    ----------
    factor : ndarray of float32, shape (4,)
        Linear RGBA base colour factor.
    levels : tuple of ndarray of float32
        The texture's mip pyramid: the texture, shape (h, w, 4), linear RGB (sRGB
        decoded) and alpha, then 2x2 box-filtered halvings down to one texel (empty
        without a texture).
    wrap : tuple of str
        (wrap_s, wrap_t), see :data:`assetjump.look.WRAPS`.
    transform : ndarray of float32, shape (3, 3)
        UV transform applied before sampling.
    alpha_mode : str
    alpha_cutoff : float
    double_sided : bool
        Back faces are drawn (else culled).
    """

    factor: np.ndarray
    wrap: tuple[str, str]
    transform: np.ndarray
    alpha_mode: str
    alpha_cutoff: float
    levels: tuple[np.ndarray, ...]
    double_sided: bool

    @property
    def texture(self) -> np.ndarray | None:
        """The full-resolution texture ``levels[0]`` (None without a texture)."""
        return self.levels[0] if self.levels else None


@dataclass(frozen=True, eq=False)
class Surface:
    """Per-triangle material data for :func:`assetjump.render.raster.render`.

    Attributes
    ----------
    material : ndarray of int32, shape (n_triangles,)
        Index into ``materials``; -1 draws the style's colour (no look).
    uv : ndarray of float32, shape (n_triangles, 3, 2) or None
        Texture coordinates at each triangle corner (zeros where a part has none).
    color : ndarray of float32, shape (n_triangles, 3, 4) or None
        Linear RGBA vertex colours at each corner (ones where a part has none).
    materials : tuple of Material
    """

    material: np.ndarray
    uv: np.ndarray | None
    color: np.ndarray | None
    materials: tuple[Material, ...]

    def _mask(self, pred: Callable[[Material], bool]) -> np.ndarray:
        """Triangles whose material satisfies ``pred``, bool (n_triangles,)."""
        ids = [i for i, m in enumerate(self.materials) if pred(m)]
        if not ids:
            return np.zeros(self.material.shape, bool)
        return np.isin(self.material, ids)

    # one surface serves every frame of a sheet: per-triangle facts are computed once
    @cached_property
    def masked(self) -> np.ndarray:
        """Triangles of an alpha-``MASK`` material, bool (n_triangles,)."""
        return self._mask(lambda m: m.alpha_mode == "MASK")

    @cached_property
    def blended(self) -> np.ndarray:
        """Triangles of an alpha-``BLEND`` material, bool (n_triangles,)."""
        return self._mask(lambda m: m.alpha_mode == "BLEND")

    @cached_property
    def single_sided(self) -> np.ndarray:
        """Triangles whose material culls back faces, bool (n_triangles,) (triangles
        without a material follow the style's ``backfaces``)."""
        return self._mask(lambda m: not m.double_sided)

    @cached_property
    def cutoffs(self) -> np.ndarray:
        """Alpha cutoff of each material, float32 (n_materials,)."""
        return np.array([m.alpha_cutoff for m in self.materials], np.float32)


def _srgb_to_linear(c: np.ndarray) -> np.ndarray:
    from .raster import srgb_to_linear

    return srgb_to_linear(c)


def linear_texture(px: np.ndarray, srgb: bool) -> np.ndarray:
    """Decoded texture pixels as linear float32 RGBA, shape (h, w, 4).

    ``px`` is uint8 (0..255) or float32 in [0, 1]; ``srgb`` decodes the colour channels
    (a 256-entry table for uint8 images instead of the curve per pixel).
    """
    if px.dtype == np.uint8:
        ramp = np.arange(256, dtype=np.float32) / np.float32(255)
        table = np.stack([_srgb_to_linear(ramp) if srgb else ramp] * 3 + [ramp], axis=1)
        out = np.empty(px.shape, np.float32)
        for c in range(4):
            out[..., c] = np.take(table[:, c], px[..., c])
        return out
    out = np.array(px, np.float32)
    if srgb:
        out[..., :3] = _srgb_to_linear(out[..., :3])
    return out


def mip_levels(tex: np.ndarray) -> tuple[np.ndarray, ...]:
    """A mip pyramid: ``tex`` (h, w, c), then 2x2 box averages down to 1 x 1.

    An odd side repeats its last row or column before halving, so every level covers the
    same [0, 1] square of texture space.
    """
    levels = [tex]
    while levels[-1].shape[0] > 1 or levels[-1].shape[1] > 1:
        t = levels[-1]
        if t.shape[0] > 1 and t.shape[0] % 2:
            t = np.concatenate([t, t[-1:]], axis=0)
        if t.shape[1] > 1 and t.shape[1] % 2:
            t = np.concatenate([t, t[:, -1:]], axis=1)
        if t.shape[0] > 1:
            t = (t[0::2] + t[1::2]) * np.float32(0.5)
        if t.shape[1] > 1:
            t = (t[:, 0::2] + t[:, 1::2]) * np.float32(0.5)
        levels.append(np.ascontiguousarray(t, np.float32))
    return tuple(levels)


def build_surface(topology: Topology, parts: Sequence[Part],
                  looks: Sequence[PartLook | None]) -> Surface | None:
    """Per-triangle colouring of a mesh from its parts' looks.

    Parameters
    ----------
    topology : Topology
    parts : sequence of Part
        The part table (``part_ranges()``); faces outside every part keep the style colour.
    looks : sequence of PartLook or None
        One per part, in order (None: that part has no look), or empty.

    Returns
    -------
    Surface or None
        None when there are no looks (the style's colour everywhere).

    Raises
    ------
    RenderError
        A texture that cannot be decoded (the message names it and the part).
    """
    if not looks or all(lk is None for lk in looks):
        return None
    if len(looks) != len(parts):
        raise RenderError(f"looks: {len(looks)} looks for {len(parts)} parts")
    counts = topology.face_vertex_counts.astype(np.int64)
    fvi = topology.face_vertex_indices.astype(np.int64)
    n_corners = fvi.size
    corner_of = topology.triangle_corners()
    tri_start = np.concatenate([[0], np.cumsum(counts - 2)])
    corner_start = np.concatenate([[0], np.cumsum(counts)])
    material = np.full(corner_of.shape[0], -1, np.int32)
    any_uv = any(lk is not None and lk.uv is not None and lk.texture is not None
                 for lk in looks)
    any_color = any(lk is not None and lk.colors is not None for lk in looks)
    uv_c = np.zeros((n_corners, 2), np.float32) if any_uv else None
    col_c = np.ones((n_corners, 4), np.float32) if any_color else None
    decoded: dict[tuple[int, bool], tuple[np.ndarray, ...]] = {}
    materials: list[Material] = []
    for part, look in zip(parts, looks):
        if look is None:  # no look (a part beside still meshes that have one)
            continue
        c0, c1 = int(corner_start[part.face_start]), int(corner_start[part.face_stop])
        t0, t1 = int(tri_start[part.face_start]), int(tri_start[part.face_stop])
        levels: tuple[np.ndarray, ...] = ()
        if look.texture is not None and look.uv is not None:
            try:
                px = look.texture.pixels()
            except AssetJumpError as exc:
                raise RenderError(f"part {part.name!r}: {exc.message}",
                                  getattr(exc, "path", None)) from None
            # textures sharing one image (two samplers of the truck's JPEG) linearise once
            key = (id(px), look.texture.srgb)
            if key not in decoded:
                decoded[key] = mip_levels(linear_texture(px, look.texture.srgb))
            levels = decoded[key]
            assert uv_c is not None
            uv_c[c0:c1] = _per_corner(look.uv, look.uv_per, fvi[c0:c1] - part.point_start)
        if look.colors is not None:
            assert col_c is not None
            col_c[c0:c1] = _per_corner(look.colors, look.colors_per,
                                       fvi[c0:c1] - part.point_start)
        material[t0:t1] = len(materials)
        texture = look.texture
        materials.append(Material(
            look.base_color,
            (texture.wrap_s, texture.wrap_t) if texture is not None else ("repeat", "repeat"),
            texture.transform if texture is not None else np.eye(3, dtype=np.float32),
            look.alpha_mode, look.alpha_cutoff, levels, look.double_sided))
    uv = np.take(uv_c, corner_of, axis=0) if uv_c is not None else None
    color = np.take(col_c, corner_of, axis=0) if col_c is not None else None
    return Surface(material, uv, color, tuple(materials))


def _per_corner(values: np.ndarray, per: str, local_points: np.ndarray) -> np.ndarray:
    if per == "corner":
        return values
    return np.take(values, local_points, axis=0)


def _wrap(i: np.ndarray, n: int, mode: str) -> np.ndarray:
    if mode == "clamp":
        return np.clip(i, 0, n - 1)
    if mode == "mirror":
        m = np.mod(i, 2 * n)
        return np.where(m < n, m, 2 * n - 1 - m)
    return np.mod(i, n)


def sample_texture(tex: np.ndarray, uv: np.ndarray, wrap: tuple[str, str] = ("repeat", "repeat"),
                   transform: np.ndarray | None = None) -> np.ndarray:
    """Bilinear texture lookup.

    Parameters
    ----------
    tex : ndarray of float32, shape (h, w, c)
    uv : ndarray of float32, shape (k, 2)
        glTF orientation: (0, 0) is the top-left corner of the image.
    wrap : (wrap_s, wrap_t)
    transform : ndarray, shape (3, 3), optional
        Applied to ``(u, v, 1)`` first.

    Returns
    -------
    ndarray of float32, shape (k, c)
    """
    h, w = tex.shape[:2]
    uv = np.asarray(uv, np.float32)
    if transform is not None and not np.array_equal(transform, np.eye(3, dtype=np.float32)):
        m = np.asarray(transform, np.float32)
        uv = uv @ m[:2, :2].T + m[:2, 2]
    x = uv[:, 0] * np.float32(w) - np.float32(0.5)
    y = uv[:, 1] * np.float32(h) - np.float32(0.5)
    fx, fy = np.floor(x), np.floor(y)
    ax, ay = (x - fx)[:, None], (y - fy)[:, None]
    x0, y0 = fx.astype(np.int64), fy.astype(np.int64)
    xa, xb = _wrap(x0, w, wrap[0]), _wrap(x0 + 1, w, wrap[0])
    ya, yb = _wrap(y0, h, wrap[1]), _wrap(y0 + 1, h, wrap[1])
    flat = tex.reshape(h * w, -1)

    def at(yy: np.ndarray, xx: np.ndarray) -> np.ndarray:
        return np.take(flat, yy * w + xx, axis=0)

    top = at(ya, xa) * (1 - ax) + at(ya, xb) * ax
    bottom = at(yb, xa) * (1 - ax) + at(yb, xb) * ax
    return (top * (1 - ay) + bottom * ay).astype(np.float32)


def _mix(weights: np.ndarray, corners: np.ndarray) -> np.ndarray:
    """Per-fragment weighted sum of corner values: (s, 3) x (s, 3, c) -> (s, c) float32
    (three multiply-adds, in this order: the sheets' pixels depend on the rounding)."""
    w = weights.astype(np.float32, copy=False)
    return (w[:, 0:1] * corners[:, 0] + w[:, 1:2] * corners[:, 1]
            + w[:, 2:3] * corners[:, 2]).astype(np.float32, copy=False)


def _sample_mip(m: Material, uv: np.ndarray, dx: np.ndarray, dy: np.ndarray) -> np.ndarray:
    """Bilinear samples from the mip level nearest each fragment's footprint (texels per
    sample, after the UV transform)."""
    lin = m.transform[:2, :2].astype(np.float32)
    h, w = m.texture.shape[:2] if m.texture is not None else (1, 1)
    size = np.array([w, h], np.float32)
    fx = (dx.astype(np.float32) @ lin.T) * size
    fy = (dy.astype(np.float32) @ lin.T) * size
    rho = np.sqrt(np.maximum(fx[:, 0] * fx[:, 0] + fx[:, 1] * fx[:, 1],
                             fy[:, 0] * fy[:, 0] + fy[:, 1] * fy[:, 1]))
    with np.errstate(divide="ignore"):
        lod = np.log2(np.maximum(rho, np.float32(1e-30)))
    level = np.clip(np.rint(lod), 0, len(m.levels) - 1).astype(np.int64)
    out = np.empty((uv.shape[0], m.levels[0].shape[2]), np.float32)
    for li in np.unique(level):
        sel = np.flatnonzero(level == li)
        out[sel] = sample_texture(m.levels[int(li)], np.take(uv, sel, axis=0), m.wrap,
                                  m.transform)
    return out


def albedo(surface: Surface, tri: np.ndarray, bary: np.ndarray,
           dbary: tuple[np.ndarray, np.ndarray] | None = None
           ) -> tuple[np.ndarray, np.ndarray]:
    """Linear base colour and alpha at fragments.

    Parameters
    ----------
    surface : Surface
    tri : ndarray of int, shape (k,)
        Triangle index (into the full triangle list) of each fragment.
    bary : ndarray of float32, shape (k, 3)
        Perspective-correct barycentric weights of the triangle's corners.
    dbary : (ndarray, ndarray) of float, shape (k, 3) each, optional
        Their derivatives along screen x and y (per sample): textures are then sampled
        from the mip level matching each fragment's footprint, as GPUs do; from the full
        resolution image when None.

    Returns
    -------
    rgb : ndarray of float32, shape (k, 3)
        Linear colour; NaN where the triangle has no material (the caller's colour).
    alpha : ndarray of float32, shape (k,)
    """
    k = tri.shape[0]
    out = np.full((k, 4), np.nan, np.float32)
    mat = np.take(surface.material, tri)
    for m_index, m in enumerate(surface.materials):
        sel = np.flatnonzero(mat == m_index)
        if sel.size == 0:
            continue
        t = np.take(tri, sel)
        b = np.take(bary, sel, axis=0)
        c = np.broadcast_to(m.factor, (sel.size, 4)).copy()
        if surface.color is not None:
            c *= _mix(b, np.take(surface.color, t, axis=0))
        if m.texture is not None and surface.uv is not None:
            corners_uv = np.take(surface.uv, t, axis=0)  # (s, 3, 2)
            uv = _mix(b, corners_uv)
            if dbary is None or len(m.levels) < 2:
                c *= sample_texture(m.texture, uv, m.wrap, m.transform)
            else:
                dx = _mix(np.take(dbary[0], sel, axis=0), corners_uv)
                dy = _mix(np.take(dbary[1], sel, axis=0), corners_uv)
                c *= _sample_mip(m, uv, dx, dy)
        out[sel] = c
    return out[:, :3], out[:, 3]

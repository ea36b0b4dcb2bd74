"""A software triangle rasterizer in numpy: z-buffer, Phong or Lambert shading, wireframe.

The renderer is deferred: a visibility pass finds, for every pixel, the nearest triangle
(perspective-correct inverse-depth z-buffer over all fragments of all triangles at once,
in bounded chunks), then one shading pass interpolates the vertex normals of the visible
triangle at each covered pixel. Supersampling renders at ``supersample`` times the
resolution and box-filters down in linear light.

Edge functions are evaluated from coefficients computed once per *undirected* edge with
its vertices in index order, so two triangles sharing an edge get bit-identical values of
opposite sign: pixel centres on a shared edge are never lost (no cracks).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from ..animation import Topology
from ..errors import RenderError
from .camera import Camera

if TYPE_CHECKING:
    from .surface import Surface

__all__ = ["Style", "fan_edge_mask", "linear_to_srgb", "render", "srgb_to_linear"]

#: view-space directions towards the key and fill lights (camera looks down -z)
KEY_LIGHT = np.array([-0.45, 0.65, 0.62]) / np.linalg.norm([-0.45, 0.65, 0.62])
FILL_LIGHT = np.array([0.70, -0.25, 0.45]) / np.linalg.norm([0.70, -0.25, 0.45])

#: largest number of candidate fragments evaluated at once (bounds temporary memory)
_CHUNK = 1 << 18

#: most samples (pixels x supersample^2) of one frame; larger frames supersample less
_MAX_SAMPLES = 1 << 24

_BACKFACES = ("tint", "two-sided", "cull")
_SHADING = ("phong", "lambert")


@dataclass(frozen=True)
class Style:
    """How a mesh is drawn. Colours are display (sRGB) values in [0, 1].

    Parameters
    ----------
    shading : {"phong", "lambert"}
        Blinn-Phong (diffuse + specular highlight) or diffuse only, from interpolated
        vertex normals.
    backfaces : {"tint", "two-sided", "cull"}
        Back faces are lit with the flipped normal; "tint" also draws them in
        ``back_color`` so open meshes show their inside, "cull" does not draw them.
    color, back_color, background : tuple of 3 floats
        ``color`` is the surface where no part look applies (:attr:`Animation.looks
        <assetjump.Animation.looks>`); parts with a look use their base colour on both
        sides.
    wireframe : bool
        Overlay the polygon edges (the fan-triangulation diagonals are not drawn) of the
        visible surface.
    wire_color : tuple of 3 floats
    wire_width : float
        Line width in output pixels.
    supersample : int
        Samples per pixel along each axis (1 = aliased, 3 = 9 samples).
    ambient, specular, shininess : float
        Lighting terms (ambient fraction, highlight strength, Blinn exponent).
    """

    shading: str = "phong"
    backfaces: str = "tint"
    color: tuple[float, float, float] = (0.78, 0.80, 0.84)
    back_color: tuple[float, float, float] = (0.85, 0.55, 0.45)
    background: tuple[float, float, float] = (0.16, 0.17, 0.19)
    wireframe: bool = False
    wire_color: tuple[float, float, float] = (0.10, 0.11, 0.13)
    wire_width: float = 1.0
    supersample: int = 2
    ambient: float = 0.12
    specular: float = 0.25
    shininess: float = 40.0

    def __post_init__(self) -> None:
        if self.shading not in _SHADING:
            raise RenderError(f"shading: expected one of {_SHADING}, got {self.shading!r}")
        if self.backfaces not in _BACKFACES:
            raise RenderError(f"backfaces: expected one of {_BACKFACES}, got {self.backfaces!r}")
        ss = int(self.supersample)
        if ss != self.supersample or not 1 <= ss <= 8:
            raise RenderError(f"supersample: expected an integer 1..8, got {self.supersample!r}")
        for name in ("color", "back_color", "background", "wire_color"):
            value = getattr(self, name)
            try:
                rgb = tuple(float(v) for v in value)
            except (TypeError, ValueError):
                raise RenderError(f"{name}: expected 3 numbers, got {value!r}") from None
            if len(rgb) != 3 or not all(np.isfinite(rgb)):
                raise RenderError(f"{name}: expected 3 finite numbers, got {value!r}")
            object.__setattr__(self, name, rgb)
        if not (self.wire_width > 0):
            raise RenderError(f"wire_width: must be > 0, got {self.wire_width!r}")

    @classmethod
    def from_options(cls, options: dict[str, Any]) -> Style:
        """A style from keyword options; unknown names raise :class:`RenderError`."""
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(options) - names)
        if unknown:
            raise RenderError(f"unknown render option(s) {unknown}; known: {sorted(names)}")
        return cls(**options)

    def to_json(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


def srgb_to_linear(c: np.ndarray) -> np.ndarray:
    """The sRGB decoding curve (IEC 61966-2-1), elementwise on values in [0, 1]."""
    c = np.asarray(c, dtype=np.float32)
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4).astype(np.float32)


def linear_to_srgb(c: np.ndarray) -> np.ndarray:
    """The sRGB encoding curve, elementwise; input clipped to [0, 1]."""
    c = np.clip(np.asarray(c, dtype=np.float32), 0.0, 1.0)
    return np.where(c <= 0.0031308, c * 12.92, 1.055 * c ** (1 / 2.4) - 0.055).astype(np.float32)


def _normalize(v: np.ndarray) -> np.ndarray:
    """Rows scaled to unit length (zero rows stay zero); einsum is ~5x faster than norm."""
    length = np.sqrt(np.einsum("ij,ij->i", v, v))
    return v / np.maximum(length, 1e-20)[:, None]


def _downsample(img: np.ndarray, ss: int) -> np.ndarray:
    """Box filter ``ss x ss`` blocks (strided sums beat a reshape-mean by ~4x)."""
    acc = np.zeros((img.shape[0] // ss, img.shape[1] // ss, *img.shape[2:]), np.float32)
    for dy in range(ss):
        for dx in range(ss):
            acc += img[dy::ss, dx::ss]
    acc *= np.float32(1.0 / (ss * ss))
    return acc


def fan_edge_mask(topology: Topology) -> np.ndarray:
    """Which edges of :meth:`Topology.triangles` are polygon edges (not fan diagonals).

    Returns
    -------
    ndarray of bool, shape (n_triangles, 3)
        Column ``k`` is the edge opposite corner ``k``: (b, c), (c, a), (a, b).
    """
    counts = topology.face_vertex_counts.astype(np.int64)
    if counts.size == 0:
        return np.zeros((0, 3), bool)
    ntri = counts - 2
    local = np.arange(int(ntri.sum())) - np.repeat(np.cumsum(ntri) - ntri, ntri)
    last = np.repeat(ntri - 1, ntri)
    # triangle j of a fan is (c0, c[j+1], c[j+2]): (b, c) is always a polygon edge,
    # (c, a) only for the last triangle and (a, b) only for the first
    return np.stack([np.ones_like(local, bool), local == last, local == 0], axis=1)


def _tri_setup(screen: np.ndarray, tris: np.ndarray, width: int, height: int,
               cull: bool | np.ndarray, flip: bool) -> dict[str, np.ndarray]:
    """Per-triangle edge coefficients, inverse depths and pixel bounding boxes.

    ``cull``: drop back faces of every triangle, or of those where the bool array
    (one per row of ``tris``) is set."""
    x, y, depth = screen[:, 0], screen[:, 1], screen[:, 2]
    a, b, c = tris[:, 0], tris[:, 1], tris[:, 2]
    xa, xb, xc = np.take(x, a), np.take(x, b), np.take(x, c)
    ya, yb, yc = np.take(y, a), np.take(y, b), np.take(y, c)
    area2 = (xb - xa) * (yc - ya) - (yb - ya) * (xc - xa)
    # screen y points down, so counter-clockwise (front, right-handed) triangles have area < 0
    front = (area2 > 0) if flip else (area2 < 0)
    keep = np.abs(area2) > 1e-12
    if isinstance(cull, np.ndarray):
        keep &= front | ~cull
    elif cull:
        keep &= front
    # elementwise min/max: reductions over a length-3 axis are several times slower
    x0 = np.maximum(np.ceil(np.minimum(np.minimum(xa, xb), xc) - 0.5), 0)
    x1 = np.minimum(np.floor(np.maximum(np.maximum(xa, xb), xc) - 0.5), width - 1)
    y0 = np.maximum(np.ceil(np.minimum(np.minimum(ya, yb), yc) - 0.5), 0)
    y1 = np.minimum(np.floor(np.maximum(np.maximum(ya, yb), yc) - 0.5), height - 1)
    keep &= (x1 >= x0) & (y1 >= y0)
    idx = np.flatnonzero(keep)
    a, b, c = np.take(a, idx), np.take(b, idx), np.take(c, idx)
    area2 = np.take(area2, idx)
    sign = np.where(area2 > 0, 1.0, -1.0)
    coef = np.empty((idx.size, 12), np.float64)
    for k, (j, m) in enumerate(((b, c), (c, a), (a, b))):  # edge opposite corner k
        lo, hi = np.minimum(j, m), np.maximum(j, m)
        xl, yl = np.take(x, lo), np.take(y, lo)
        dx, dy = np.take(x, hi) - xl, np.take(y, hi) - yl
        s = np.where(j == lo, sign, -sign)
        coef[:, 3 * k] = -dy * s
        coef[:, 3 * k + 1] = dx * s
        coef[:, 3 * k + 2] = (dy * xl - dx * yl) * s
    area = np.abs(area2)
    coef[:, 9] = 1.0 / (np.take(depth, a) * area)
    coef[:, 10] = 1.0 / (np.take(depth, b) * area)
    coef[:, 11] = 1.0 / (np.take(depth, c) * area)
    x0, y0 = np.take(x0, idx), np.take(y0, idx)
    return {
        "idx": idx, "coef": coef, "front": np.take(front, idx),
        "x0": x0.astype(np.int64), "y0": y0.astype(np.int64),
        "w": (np.take(x1, idx) - x0 + 1).astype(np.int64),
        "h": (np.take(y1, idx) - y0 + 1).astype(np.int64),
    }


def _take(a: np.ndarray, i: np.ndarray) -> np.ndarray:
    """Row gather; ``np.take`` releases the GIL where fancy indexing does not (threads)."""
    return np.take(a, i, axis=0)


def _size_class(n: np.ndarray) -> np.ndarray:
    """Bounding-box side classes: exact up to 4 pixels, then the next power of two."""
    pow2 = np.left_shift(1, np.ceil(np.log2(np.maximum(n, 1))).astype(np.int64))
    return np.where(n <= 4, n, pow2)


AlphaTest = Callable[[np.ndarray, np.ndarray], np.ndarray]


def _visibility(setup: dict[str, np.ndarray], width: int, height: int,
                alpha_test: AlphaTest | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Index (into the setup arrays) of the nearest triangle per pixel, -1 where empty,
    and the inverse depth there (float32, 0 where empty).

    ``alpha_test(setup_index, bary)`` (alpha-masked materials) returns which fragments of
    the triangles flagged ``setup["masked"]`` survive, from their perspective-correct
    barycentrics (k, 3).
    """
    n_pix = width * height
    zbuf = np.zeros(n_pix, np.float32)  # inverse depth; 0 = infinitely far
    ids = np.full(n_pix, -1, np.int64)
    for pix, iz, tri in _fragments(setup, width, alpha_test):
        np.maximum.at(zbuf, pix, iz)
        win = np.flatnonzero(iz >= _take(zbuf, pix))
        np.put(ids, _take(pix, win), _take(tri, win))
    return ids, zbuf


def _fragments(setup: dict[str, np.ndarray], width: int,
               alpha_test: AlphaTest | None = None
               ) -> Iterator[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Every covered pixel sample of every setup triangle, a chunk at a time:
    ``(pixel index int64 (k,), inverse depth float32 (k,), setup index int64 (k,))``.

    Triangles are grouped by the size class of their pixel bounding box, so each group is
    one dense (triangles x candidate pixels) block evaluated by broadcasting, without
    per-fragment gathers. Fragments of ``setup["masked"]`` triangles that fail
    ``alpha_test`` are dropped.
    """
    n_tri = setup["w"].size
    if n_tri == 0:
        return
    masked = setup.get("masked") if alpha_test is not None else None
    cw, ch = _size_class(setup["w"]), _size_class(setup["h"])
    key = cw * 65536 + ch
    order = np.argsort(key, kind="stable")
    skey = key[order]
    bounds = np.flatnonzero(np.diff(skey)) + 1
    group_starts = np.concatenate([[0], bounds])
    group_stops = np.concatenate([bounds, [n_tri]])
    # float32 halves the memory traffic; every triangle sharing an edge still evaluates it
    # with the same float32 operations, so shared edges stay watertight
    coef = _take(setup["coef"], order).astype(np.float32)
    x0 = _take(setup["x0"], order)
    y0 = _take(setup["y0"], order)
    w = _take(setup["w"], order)
    h = _take(setup["h"], order)
    for g0, g1 in zip(group_starts, group_stops):
        big_w, big_h = int(skey[g0] // 65536), int(skey[g0] % 65536)
        k = big_w * big_h
        dx = np.tile(np.arange(big_w), big_h)
        dy = np.repeat(np.arange(big_h), big_w)
        exact = big_w <= 4 and big_h <= 4
        step = max(1, _CHUNK // k)
        for a in range(int(g0), int(g1), step):
            b = min(int(g1), a + step)
            px = x0[a:b, None] + dx[None]
            py = y0[a:b, None] + dy[None]
            cx = (px + 0.5).astype(np.float32)
            cy = (py + 0.5).astype(np.float32)
            r = coef[a:b]
            e0 = r[:, 0:1] * cx + r[:, 1:2] * cy + r[:, 2:3]
            e1 = r[:, 3:4] * cx + r[:, 4:5] * cy + r[:, 5:6]
            e2 = r[:, 6:7] * cx + r[:, 7:8] * cy + r[:, 8:9]
            inside = (e0 >= 0) & (e1 >= 0) & (e2 >= 0)
            if not exact:  # padded candidates outside the true box (and the screen)
                inside &= (dx[None] < w[a:b, None]) & (dy[None] < h[a:b, None])
            sel = np.flatnonzero(inside)
            if sel.size == 0:
                continue
            tri = sel // k
            rs = _take(r[:, 9:12], tri)
            iz = (np.take(e0, sel) * rs[:, 0] + np.take(e1, sel) * rs[:, 1]
                  + np.take(e2, sel) * rs[:, 2])
            if masked is not None and alpha_test is not None:
                setup_idx = _take(order[a:b], tri)
                test = np.flatnonzero(np.take(masked, setup_idx))
                if test.size:
                    ts = _take(sel, test)
                    bary = np.stack([np.take(e0, ts), np.take(e1, ts), np.take(e2, ts)],
                                    axis=1) * _take(rs, test)
                    bary /= np.maximum(_take(iz, test), np.float32(1e-30))[:, None]
                    drop = _take(test, np.flatnonzero(
                        ~alpha_test(_take(setup_idx, test), bary)))
                    if drop.size:
                        keep = np.ones(sel.size, bool)
                        keep[drop] = False
                        sel, tri, iz = sel[keep], tri[keep], iz[keep]
                        if sel.size == 0:
                            continue
            pix = np.take(py, sel) * width + np.take(px, sel)
            yield pix, iz, _take(order[a:b], tri)


def _composite_blended(frame: _Frame, setup: dict[str, np.ndarray], zbuf: np.ndarray,
                       linear: np.ndarray, cover: np.ndarray) -> None:
    """Composite every blended fragment in front of the opaque image, back to front.

    All fragments of the blended triangles nearer than the opaque surface are sorted per
    pixel by depth (ties by triangle, so the order is deterministic) and blended with the
    "over" operator from the farthest to the nearest: each layer's colour times its alpha
    over what lies behind it, as a depth-sorted engine does, but sorted per pixel
    rather than per object, so intersecting or interleaved layers come out right too.
    ``linear`` (n_pix, 3) and ``cover`` (n_pix,) are updated in place.
    """
    chunks = [(p[m], z[m], t[m]) for p, z, t in _fragments(setup, frame.big_w)
              for m in [z > _take(zbuf, p)] if m.any()]
    if not chunks:
        return
    pix = np.concatenate([c[0] for c in chunks])
    iz = np.concatenate([c[1] for c in chunks])
    tri = np.concatenate([c[2] for c in chunks])
    order = np.lexsort((tri, -iz, pix))  # per pixel, nearest first
    pix, tri = pix[order], tri[order]
    shade, a = frame.shade(setup, pix, tri)
    _over_back_to_front(pix, shade, np.clip(a, 0.0, 1.0), linear, cover)


def _over_back_to_front(pix: np.ndarray, shade: np.ndarray, alpha: np.ndarray,
                        linear: np.ndarray, cover: np.ndarray) -> None:
    """Blend fragments over ``linear`` / ``cover`` with "over", farthest first per pixel.

    ``pix`` (n,) int64 is sorted, each pixel's fragments nearest first; ``shade`` (n, 3)
    float32 and ``alpha`` (n,) float32 in [0, 1] are their colours and opacities.
    ``linear`` (n_pix, 3) and ``cover`` (n_pix,) are updated in place.
    """
    if pix.size == 0:
        return
    first = np.concatenate([[True], pix[1:] != pix[:-1]])
    starts = np.flatnonzero(first)
    rank = np.arange(pix.size) - np.repeat(starts, np.diff(np.append(starts, pix.size)))
    # fragments grouped by rank once (stable: each group in pixel order), then sliced;
    # 16-bit keys take numpy's radix sort (a pixel rarely holds 65,536 layers)
    key = rank.astype(np.uint16) if int(rank.max()) < 65536 else rank
    by_rank = np.argsort(key, kind="stable")
    bounds = np.concatenate([[0], np.cumsum(np.bincount(rank))])
    for r in range(bounds.size - 2, -1, -1):  # each rank holds a pixel at most once
        sel = by_rank[bounds[r]:bounds[r + 1]]
        p, ar = _take(pix, sel), _take(alpha, sel)[:, None]
        linear[p] = _take(shade, sel) * ar + _take(linear, p) * (1 - ar)
        cover[p] = 1 - (1 - _take(cover, p)) * (1 - ar[:, 0])


def winding_flipped(points: np.ndarray, triangles: np.ndarray, normals: np.ndarray) -> bool:
    """True when the vertex normals point against the triangles' right-handed winding.

    Left-handed assets (USD ``orientation = "leftHanded"``) wind clockwise; the renderer
    trusts the normals over the winding when they disagree on the whole.
    """
    tris = np.asarray(triangles, np.int64)
    if tris.shape[0] == 0:
        return False
    pts = np.asarray(points, np.float64)
    nrm = np.asarray(normals, np.float64)
    a, b, c = (np.take(pts, tris[:, k], axis=0) for k in range(3))
    geo = np.cross(b - a, c - a)
    summed = sum(np.take(nrm, tris[:, k], axis=0) for k in range(3))
    return bool(np.einsum("ij,ij->i", geo, summed).sum() < 0)


def render(points: np.ndarray, triangles: np.ndarray, camera: Camera, width: int, height: int,
           normals: np.ndarray | None = None, style: Style | None = None,
           edge_mask: np.ndarray | None = None,
           flipped: bool | None = None,
           surface: Surface | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Render one frame of a triangle mesh.

    Parameters
    ----------
    points : ndarray of float, shape (n_points, 3)
        World positions.
    triangles : ndarray of int, shape (n_triangles, 3)
        Counter-clockwise (right-handed) vertex indices.
    camera : Camera
    width, height : int
        Output size in pixels.
    normals : ndarray of float, shape (n_points, 3), optional
        Vertex normals; flat shading from the geometry is used when None.
    style : Style, optional
    edge_mask : ndarray of bool, shape (n_triangles, 3), optional
        Which triangle edges the wireframe draws (see :func:`fan_edge_mask`); all when None.
    flipped : bool, optional
        Whether the normals point against the winding (see :func:`winding_flipped`);
        detected from this frame when None.
    surface : Surface, optional
        Per-triangle materials (:func:`assetjump.render.surface.build_surface`): the
        base colour (factor x vertex colour x texture at perspective-correct UVs, from the
        mip level of each sample's footprint) replaces
        ``style.color`` on triangles with a material; alpha-masked materials drop
        fragments below their cutoff, blended ones are composited over the opaque image
        (every layer, sorted by depth per pixel, back to front); single-sided materials
        cull back faces, double-sided ones show them lit from the other side.

    Returns
    -------
    rgb : ndarray of float32, shape (height, width, 3)
        Display (sRGB-encoded) colours in [0, 1], composited over the background.
    alpha : ndarray of float32, shape (height, width)
        Coverage of the mesh in [0, 1].
    """
    style = style or Style()
    pts = np.asarray(points, np.float64)
    tris = np.asarray(triangles, np.int64)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise RenderError(f"points: expected shape (n_points, 3), got {pts.shape}")
    if tris.ndim != 2 or tris.shape[1] != 3:
        raise RenderError(f"triangles: expected shape (n_triangles, 3), got {tris.shape}")
    if tris.size and (tris.min() < 0 or tris.max() >= pts.shape[0]):
        raise RenderError("triangles: vertex index out of range")
    if width < 1 or height < 1:
        raise RenderError(f"image size must be positive, got {width}x{height}")
    ss = int(style.supersample)
    # bound the supersampled buffers (float64 z-buffer + ids: 16 bytes a sample)
    while ss > 1 and width * height * ss * ss > _MAX_SAMPLES:
        ss -= 1
    big_w, big_h = width * ss, height * ss
    screen = camera.project(pts, big_w, big_h)
    rot = camera.rotation()
    # triangles touching the near plane are dropped; fitted cameras keep them all in front
    in_front = screen[:, 2] > camera.near
    if in_front.all():
        tri_sel = np.arange(tris.shape[0])
        tris_v = tris
    else:
        tri_ok = (np.take(in_front, tris[:, 0]) & np.take(in_front, tris[:, 1])
                  & np.take(in_front, tris[:, 2]))
        tri_sel = np.flatnonzero(tri_ok)
        tris_v = np.take(tris, tri_sel, axis=0)

    nrm_view: np.ndarray | None = None
    flip = False
    if normals is not None:
        nrm = np.asarray(normals, np.float64)
        if nrm.shape != pts.shape:
            raise RenderError(f"normals: expected shape {pts.shape}, got {nrm.shape}")
        nrm_view = (nrm @ rot.T).astype(np.float32)
        flip = winding_flipped(pts, tris_v, nrm) if flipped is None else bool(flipped)

    if surface is not None and surface.material.shape != (tris.shape[0],):
        raise RenderError(f"surface: expected {tris.shape[0]} triangle materials, got "
                          f"{surface.material.shape}")
    cull: bool | np.ndarray = style.backfaces == "cull"
    if not cull and surface is not None:
        # single-sided materials cull their back faces, as engines do (glTF doubleSided)
        single = _take(surface.single_sided, tri_sel)
        cull = single if single.any() else False
    setup = _tri_setup(screen, tris_v, big_w, big_h, cull, flip)
    # index of each setup triangle in the caller's triangle list
    glob = _take(tri_sel, setup["idx"])
    alpha_test = None
    blend_setup = None
    if surface is not None:
        masked = _take(surface.masked, glob)
        if masked.any():
            setup["masked"] = masked
            cutoff = surface.cutoffs

            def alpha_test(idx: np.ndarray, bary: np.ndarray) -> np.ndarray:
                t = _take(glob, idx)
                _, a = _surface_albedo(surface, t, bary)
                return a >= np.take(cutoff, np.take(surface.material, t))

        blend = _take(surface.blended, glob)
        if blend.any():
            # blended layers are composited over the opaque image afterwards
            blend_setup = _setup_subset(setup, blend)
            setup = _setup_subset(setup, ~blend)
    ids, zbuf = _visibility(setup, big_w, big_h, alpha_test)
    linear = np.empty((big_h * big_w, 3), np.float32)
    linear[:] = srgb_to_linear(np.array(style.background, np.float32))
    cover = np.zeros(big_h * big_w, np.float32)
    frame = _Frame(pts, tris, tris_v, tri_sel, nrm_view, rot, camera, big_w, big_h, ss,
                   style, edge_mask, surface)
    q = np.flatnonzero(ids >= 0)
    if q.size:
        shade, _ = frame.shade(setup, q, _take(ids, q))
        linear[q] = shade
        np.put(cover, q, 1.0)
    if blend_setup is not None:
        _composite_blended(frame, blend_setup, zbuf, linear, cover)
    img = linear.reshape(big_h, big_w, 3)
    alpha = cover.reshape(big_h, big_w)
    if ss > 1:
        img = _downsample(img, ss)
        alpha = _downsample(alpha, ss)
    return linear_to_srgb(img), alpha.astype(np.float32)


def _surface_albedo(surface: Surface, tri: np.ndarray, bary: np.ndarray,
                    dbary: tuple[np.ndarray, np.ndarray] | None = None
                    ) -> tuple[np.ndarray, np.ndarray]:
    from .surface import albedo

    return albedo(surface, tri, bary, dbary)


def _setup_subset(setup: dict[str, np.ndarray], keep: np.ndarray) -> dict[str, np.ndarray]:
    """The setup arrays of the triangles where ``keep`` (bool, per setup triangle)."""
    sel = np.flatnonzero(keep)
    return {k: _take(v, sel) for k, v in setup.items()}


@dataclass
class _Frame:
    """What shading the visible pixels of one frame needs."""

    pts: np.ndarray
    tris: np.ndarray
    tris_v: np.ndarray
    tri_sel: np.ndarray
    nrm_view: np.ndarray | None
    rot: np.ndarray
    camera: Camera
    big_w: int
    big_h: int
    ss: int
    style: Style
    edge_mask: np.ndarray | None
    surface: Surface | None

    def shade(self, setup: dict[str, np.ndarray], q: np.ndarray, t: np.ndarray
              ) -> tuple[np.ndarray, np.ndarray]:
        """Linear colour (k, 3) float32 and alpha (k,) of pixels ``q`` showing setup
        triangles ``t``."""
        style, big_w, big_h = self.style, self.big_w, self.big_h
        r = _take(setup["coef"], t)
        cx = (q % big_w) + 0.5
        cy = (q // big_w) + 0.5
        e = np.stack([r[:, 0] * cx + r[:, 1] * cy + r[:, 2],
                      r[:, 3] * cx + r[:, 4] * cy + r[:, 5],
                      r[:, 6] * cx + r[:, 7] * cy + r[:, 8]], axis=1)
        np.maximum(e, 0.0, out=e)
        persp = (e * r[:, 9:12]).astype(np.float32)
        persp /= persp[:, 0:1] + persp[:, 1:2] + persp[:, 2:3]
        setup_idx = _take(setup["idx"], t)
        corner = _take(self.tris_v, setup_idx)  # (q, 3) vertex indices
        front = _take(setup["front"], t)
        nrm_view = self.nrm_view
        if nrm_view is not None:
            n = (persp[:, 0:1] * _take(nrm_view, corner[:, 0])
                 + persp[:, 1:2] * _take(nrm_view, corner[:, 1])
                 + persp[:, 2:3] * _take(nrm_view, corner[:, 2]))
            # the surface seen from behind is lit from its other side
            n *= np.where(front, np.float32(1), np.float32(-1))[:, None]
        else:
            pv = self.pts @ self.rot.T
            a, b, c = (_take(pv, corner[:, k]) for k in range(3))
            n = np.cross(b - a, c - a)
        n = _normalize(n)
        # view ray per pixel (view space, camera at the origin looking down -z)
        f = self.camera.focal()
        aspect = big_w / big_h
        ray = np.stack([(cx / big_w * 2.0 - 1.0) * aspect / f, (1.0 - cy / big_h * 2.0) / f,
                        -np.ones_like(cx)], axis=1).astype(np.float32)
        view = -_normalize(ray)
        if nrm_view is None:  # flat shading: the face turned towards the viewer
            n *= np.where(np.einsum("ij,ij->i", n, view) < 0, -1.0, 1.0)[:, None]
        key, fill = KEY_LIGHT.astype(np.float32), FILL_LIGHT.astype(np.float32)
        diffuse = 0.78 * np.maximum(n @ key, 0.0) + 0.22 * np.maximum(n @ fill, 0.0)
        base = srgb_to_linear(np.array(style.color, np.float32))
        if style.backfaces == "tint":
            back = srgb_to_linear(np.array(style.back_color, np.float32))
            albedo = np.where(front[:, None], base[None], back[None])
        else:
            albedo = np.broadcast_to(base, (q.size, 3))
        alpha = np.ones(q.size, np.float32)
        if self.surface is not None:
            dbary = None
            if any(len(m.levels) > 1 for m in self.surface.materials):
                # screen derivatives of the perspective-correct barycentrics b_k = w_k / S,
                # w_k = e_k r_k: db_k = (dw_k - b_k dS) / S, for choosing texture mip
                # levels (only mipmapped textures use them)
                rz = r[:, 9:12]
                total = (e[:, 0] * rz[:, 0] + e[:, 1] * rz[:, 1] + e[:, 2] * rz[:, 2])[:, None]
                inv = (1.0 / np.maximum(total, 1e-300)).astype(np.float32)
                dwx = (r[:, 0:9:3] * rz).astype(np.float32)
                dwy = (r[:, 1:9:3] * rz).astype(np.float32)
                dbary = ((dwx - persp * dwx.sum(axis=1, keepdims=True)) * inv,
                         (dwy - persp * dwy.sum(axis=1, keepdims=True)) * inv)
            # a double-sided look shows on both sides (single-sided back faces are culled)
            rgb, alpha = _surface_albedo(self.surface, _take(self.tri_sel, setup_idx), persp,
                                         dbary)
            alpha = np.where(np.isnan(alpha), np.float32(1), alpha)
            albedo = np.where(np.isnan(rgb), albedo, rgb)
        shade = albedo * (np.float32(style.ambient)
                          + np.float32(1.0 - style.ambient) * diffuse)[:, None]
        if style.shading == "phong" and style.specular > 0:
            half = _normalize(view + key[None])
            spec = np.maximum(np.einsum("ij,ij->i", n, half), 0) ** np.float32(style.shininess)
            spec *= (n @ key) > 0
            shade = shade + (np.float32(style.specular) * spec)[:, None]
        if style.wireframe:
            tris = self.tris
            mask = np.ones((tris.shape[0], 3), bool) if self.edge_mask is None else np.asarray(
                self.edge_mask, bool)
            if mask.shape != (tris.shape[0], 3):
                raise RenderError(f"edge_mask: expected shape {(tris.shape[0], 3)}, got "
                                  f"{mask.shape}")
            mask = _take(_take(mask, self.tri_sel), setup_idx)
            # distance in pixels to edge k: edge function / edge length
            length = np.stack([np.hypot(r[:, 3 * k], r[:, 3 * k + 1]) for k in range(3)], axis=1)
            dist = np.where(mask, e / np.maximum(length, 1e-20), np.inf).min(axis=1)
            half_w = 0.5 * style.wire_width * self.ss
            line = np.clip(half_w + 0.5 - dist, 0.0, 1.0)[:, None]
            wire = srgb_to_linear(np.array(style.wire_color, np.float32))
            shade = shade * (1.0 - line) + wire[None] * line
        return shade.astype(np.float32), alpha.astype(np.float32)


def _idle_cpus() -> int:
    """CPUs not busy with other work. Threads only pay off on idle cores: measured on
    2 cores, 2 threads were 1.4x faster when idle and 0.7x as fast (GIL hand-offs) when
    another process kept one core busy."""
    import os

    cpus = os.cpu_count() or 1
    try:
        load = os.getloadavg()[0]
    except (AttributeError, OSError):  # not on every platform
        return cpus
    return max(1, cpus - int(load + 0.5))


def render_frames(points: np.ndarray, triangles: np.ndarray, camera: Camera, size: int,
                  normals: np.ndarray | None = None, style: Style | None = None,
                  edge_mask: np.ndarray | None = None, threads: int | None = None,
                  flipped: bool | None = None, surface: Surface | None = None
                  ) -> list[tuple[np.ndarray, np.ndarray]]:
    """Render several frames (same camera and style), in parallel threads.

    Parameters
    ----------
    points : ndarray of float, shape (n_frames, n_points, 3)
    normals : ndarray of float, shape (n_frames, n_points, 3), optional
    size : int
        Square output size in pixels.
    threads : int, optional
        Worker threads (numpy releases the GIL in its inner loops); default the CPUs not
        busy with other work (CPU count minus the 1-minute load average, at least 1).
    flipped : bool, optional
        Whether the triangles wind against the normals (:func:`winding_flipped`); default
        decided on the first frame. Callers rendering one sequence in batches decide it
        once, so every batch shades alike.
    surface : Surface, optional
        Materials, as for :func:`render`.

    Returns
    -------
    list of (rgb, alpha)
        As :func:`render`, one per frame, in order. Output does not depend on ``threads``.
    """
    from concurrent.futures import ThreadPoolExecutor

    n = int(np.asarray(points).shape[0])
    workers = max(1, min(n, threads or _idle_cpus()))

    if flipped is None and normals is not None and n:
        flipped = winding_flipped(points[0], triangles, normals[0])

    def one(i: int) -> tuple[np.ndarray, np.ndarray]:
        return render(points[i], triangles, camera, size, size,
                      None if normals is None else normals[i], style, edge_mask, flipped,
                      surface)

    if workers == 1:
        return [one(i) for i in range(n)]
    with ThreadPoolExecutor(max_workers=workers) as pool:
        return list(pool.map(one, range(n)))

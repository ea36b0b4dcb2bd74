"""What an asset's parts look like: the small record readers hand to the renderer.

Readers (``formats/gltf/look.py``, ``formats/usd/look.py``) fill one :class:`PartLook` per
:class:`~assetjump.animation.Part`; the renderer (``render/surface.py``) turns them into
per-triangle colours. Neither side knows the other's files or pixels: this module holds
only numbers and a lazily decoded image handle, so ``analysis/`` may carry it too.

Conventions
-----------
- Colours are linear (not sRGB-encoded) RGBA in [0, 1], as glTF's ``baseColorFactor``,
  ``COLOR_0`` and USD's ``diffuseColor`` / ``displayColor`` are.
- Texture coordinates follow glTF: ``(0, 0)`` is the top-left corner of the image, ``v``
  grows downwards (USD's ``st`` is converted by its reader: ``v = 1 - t``).
- Texture pixels are decoded to RGBA as stored (sRGB-encoded for a colour texture;
  :attr:`Texture.srgb` says so): uint8 (0..255) for 8-bit images, else float32 in [0, 1].

The asset's meshes that are not parts (a truck's body under its animated wheels, a static
ground) travel beside the parts as :class:`Scenery`: a handle whose :meth:`Scenery.meshes`
reads them (world positions, faces, normals, part table and looks) on first use, so an
animation that is never drawn pays nothing for them.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Generic, TypeVar, cast

import numpy as np

from .errors import AnimationError

if TYPE_CHECKING:
    from .animation import Part, Topology

__all__ = ["WRAPS", "PartLook", "Scenery", "StaticMeshes", "Texture"]

#: texture wrap modes (glTF sampler wrapS / wrapT, USD UsdUVTexture wrapS / wrapT)
WRAPS = ("repeat", "mirror", "clamp")

_ALPHA_MODES = ("OPAQUE", "MASK", "BLEND")
_PER = ("point", "corner")

T = TypeVar("T")


class Once(Generic[T]):
    """``load()`` called on the first call only, under a lock (sheets render frames in
    threads), its result (None included) returned to every caller after that; a load that
    raises is tried again on the next call."""

    def __init__(self, load: Callable[[], T]) -> None:
        self._load = load
        self._lock = threading.Lock()
        self._done = False
        self._value: T | None = None

    def __call__(self) -> T:
        with self._lock:
            if not self._done:
                self._value = self._load()
                self._done = True
            return cast(T, self._value)  # set once _done


@dataclass(frozen=True, eq=False)
class Texture:
    """A base-colour image, decoded on first use and then kept.

    Parameters
    ----------
    name : str
        Where the image comes from, for messages ("images[0] of Fox.glb").
    load : callable
        ``load()`` returns the pixels: ndarray of uint8 (0..255) or float32 (in [0, 1]),
        shape (height, width, 4) (grey and RGB images expanded, opaque alpha when absent).
        It raises an
        :class:`~assetjump.errors.AssetJumpError` naming the file when the image cannot be
        read.
    wrap_s, wrap_t : {"repeat", "mirror", "clamp"}
        Behaviour outside [0, 1] along u and v.
    transform : ndarray of float32, shape (3, 3), optional
        Affine map applied to ``(u, v, 1)`` before sampling (``KHR_texture_transform``);
        identity by default.
    srgb : bool
        The stored values are sRGB-encoded (colour textures are).
    """

    name: str
    load: Callable[[], np.ndarray]
    wrap_s: str = "repeat"
    wrap_t: str = "repeat"
    transform: np.ndarray = field(default_factory=lambda: np.eye(3, dtype=np.float32))
    srgb: bool = True
    _pixels: Once[np.ndarray] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        for name in ("wrap_s", "wrap_t"):
            if getattr(self, name) not in WRAPS:
                raise AnimationError(f"texture {self.name}: {name} must be one of {WRAPS}, "
                                     f"got {getattr(self, name)!r}")
        m = np.asarray(self.transform, np.float32)
        if m.shape != (3, 3) or not np.isfinite(m).all():
            raise AnimationError(f"texture {self.name}: transform must be a finite 3x3 "
                                 f"matrix, got shape {m.shape}")
        object.__setattr__(self, "transform", m)
        object.__setattr__(self, "_pixels", Once(self._decode))

    def pixels(self) -> np.ndarray:
        """The decoded image, ndarray of uint8 or float32, shape (height, width, 4),
        read-only (decoded once)."""
        return self._pixels()

    def _decode(self) -> np.ndarray:
        px = np.asarray(self.load())
        px = np.ascontiguousarray(px, np.uint8 if px.dtype == np.uint8 else np.float32)
        if px.ndim != 3 or px.shape[2] != 4 or px.shape[0] < 1 or px.shape[1] < 1:
            raise AnimationError(f"texture {self.name}: decoded to shape {px.shape}, "
                                 "expected (height, width, 4)")
        px.setflags(write=False)
        return px


def _per_array(value: Any, n_cols: int, name: str, part: str) -> np.ndarray | None:
    if value is None:
        return None
    arr = np.ascontiguousarray(value, dtype=np.float32)
    if arr.ndim != 2 or arr.shape[1] != n_cols:
        raise AnimationError(f"look of {part!r}: {name} must have shape (n, {n_cols}), got "
                             f"{arr.shape}")
    if not np.isfinite(arr).all():
        raise AnimationError(f"look of {part!r}: {name} holds NaN or Inf")
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, eq=False)
class PartLook:
    """How one part is coloured (glTF material + attributes, USD bound material + primvars).

    Parameters
    ----------
    part : str
        The :attr:`Part.name <assetjump.animation.Part.name>` this look belongs to.
    base_color : ndarray of float32, shape (4,)
        Linear RGBA factor (glTF ``baseColorFactor``; USD ``diffuseColor`` and
        ``opacity``); multiplies the texture and the vertex colours.
    uv : ndarray of float32, shape (n, 2), optional
        Texture coordinates, glTF orientation (see the module notes). ``n`` is the part's
        point count (``uv_per="point"``) or its corner count, one per entry of
        ``face_vertex_indices`` in the part's face range (``uv_per="corner"``, USD
        faceVarying primvars).
    uv_per : {"point", "corner"}
    colors : ndarray of float32, shape (n, 4), optional
        Linear RGBA vertex colours (glTF ``COLOR_0``, USD ``displayColor`` with
        ``displayOpacity``), per point or per corner as ``colors_per`` says.
    colors_per : {"point", "corner"}
    texture : Texture, optional
        The base-colour texture sampled at ``uv`` (ignored when ``uv`` is None).
    alpha_mode : {"OPAQUE", "MASK", "BLEND"}
        glTF alpha mode: alpha ignored, alpha tested against ``alpha_cutoff``, or blended.
    alpha_cutoff : float
    double_sided : bool
    """

    part: str
    base_color: np.ndarray = field(default_factory=lambda: np.ones(4, np.float32))
    uv: np.ndarray | None = None
    uv_per: str = "point"
    colors: np.ndarray | None = None
    colors_per: str = "point"
    texture: Texture | None = None
    alpha_mode: str = "OPAQUE"
    alpha_cutoff: float = 0.5
    double_sided: bool = False

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        base = np.asarray(self.base_color, np.float32).reshape(-1)
        if base.shape == (3,):
            base = np.append(base, np.float32(1.0))
        if base.shape != (4,) or not np.isfinite(base).all():
            raise AnimationError(f"look of {self.part!r}: base_color must be 4 finite numbers")
        base = np.clip(base, 0.0, 1.0)
        base.setflags(write=False)
        set_(self, "base_color", base)
        set_(self, "uv", _per_array(self.uv, 2, "uv", self.part))
        set_(self, "colors", _per_array(self.colors, 4, "colors", self.part))
        for name in ("uv_per", "colors_per"):
            if getattr(self, name) not in _PER:
                raise AnimationError(f"look of {self.part!r}: {name} must be one of {_PER}")
        if self.alpha_mode not in _ALPHA_MODES:
            raise AnimationError(f"look of {self.part!r}: alpha_mode must be one of "
                                 f"{_ALPHA_MODES}, got {self.alpha_mode!r}")
        if self.texture is not None and not isinstance(self.texture, Texture):
            raise AnimationError(f"look of {self.part!r}: texture must be a Texture")
        set_(self, "alpha_cutoff", float(self.alpha_cutoff))
        set_(self, "double_sided", bool(self.double_sided))

    def check(self, n_points: int, n_corners: int) -> None:
        """Raise :class:`AnimationError` unless the arrays fit a part of ``n_points`` points
        and ``n_corners`` face corners."""
        for name, per in (("uv", self.uv_per), ("colors", self.colors_per)):
            arr = getattr(self, name)
            want = n_points if per == "point" else n_corners
            if arr is not None and arr.shape[0] != want:
                raise AnimationError(f"look of {self.part!r}: {name} has {arr.shape[0]} rows "
                                     f"for {want} {per}s")


@dataclass(frozen=True, eq=False)
class StaticMeshes:
    """The meshes of an asset that are not parts, in one still point set.

    Parameters
    ----------
    points : ndarray of float32, shape (n_points, 3)
        Positions in the space of the animation they accompany (world space, or the
        parts' shared local space when the animation is in local space).
    face_vertex_counts : ndarray of int32, shape (n_faces,)
    face_vertex_indices : ndarray of int32, shape (sum(face_vertex_counts),)
        Faces indexing ``points``.
    normals : ndarray of float32, shape (n_points, 3), optional
        Authored vertex normals; None to let the renderer compute them.
    parts : tuple of Part
        One record per source mesh (glTF node/primitive, USD prim), point and face ranges
        into the arrays above.
    looks : tuple of PartLook
        One per part, or empty (the renderer's neutral colour).
    """

    points: np.ndarray
    face_vertex_counts: np.ndarray
    face_vertex_indices: np.ndarray
    normals: np.ndarray | None
    parts: tuple[Part, ...]
    looks: tuple[PartLook, ...] = ()
    #: the faces above as a Topology, made once here (the renderer triangulates it)
    topology: Topology = field(init=False, repr=False)

    def __post_init__(self) -> None:
        from .animation import Topology, check_faces, check_looks, check_parts

        set_ = object.__setattr__
        pts = np.ascontiguousarray(self.points, np.float32)
        if pts.ndim != 2 or pts.shape[1] != 3:
            raise AnimationError(f"static meshes: points must have shape (n, 3), got "
                                 f"{pts.shape}")
        # the one finiteness check of still meshes (the readers leave it to this)
        if not np.isfinite(pts).all():
            raise AnimationError("static meshes: non-finite positions (NaN or Inf) at rest")
        counts = np.ascontiguousarray(self.face_vertex_counts, np.int32).reshape(-1)
        fvi = np.ascontiguousarray(self.face_vertex_indices, np.int32).reshape(-1)
        check_faces(counts, fvi, pts.shape[0], "static meshes: ")
        set_(self, "points", pts)
        set_(self, "face_vertex_counts", counts)
        set_(self, "face_vertex_indices", fvi)
        if self.normals is not None:
            nrm = np.ascontiguousarray(self.normals, np.float32)
            if nrm.shape != pts.shape or not np.isfinite(nrm).all():
                raise AnimationError(f"static meshes: normals must be finite {pts.shape}")
            set_(self, "normals", nrm)
        set_(self, "parts", check_parts(self.parts, pts.shape[0], counts.size))
        set_(self, "looks", check_looks(self.looks, self.parts, counts))
        set_(self, "topology", Topology(counts, fvi))

    @property
    def n_points(self) -> int:
        return int(self.points.shape[0])


class Scenery:
    """The asset's still meshes, read when first asked (:class:`StaticMeshes`).

    Parameters
    ----------
    name : str
        Where they come from, for messages ("CesiumMilkTruck.glb").
    load : callable
        ``load()`` returns a :class:`StaticMeshes`, or None when the asset has no mesh
        besides its parts; raises an :class:`~assetjump.errors.AssetJumpError` naming the
        file when they cannot be read.
    """

    def __init__(self, name: str, load: Callable[[], StaticMeshes | None]) -> None:
        self.name = str(name)
        self._load = load
        self._meshes = Once(self._checked)

    def meshes(self) -> StaticMeshes | None:
        """The static meshes (read once, then kept), or None when there are none."""
        return self._meshes()

    def _checked(self) -> StaticMeshes | None:
        value = self._load()
        if value is not None and not isinstance(value, StaticMeshes):
            raise AnimationError(f"scenery of {self.name}: the loader returned "
                                 f"{type(value).__name__}, not StaticMeshes")
        return value if value is not None and value.n_points else None

    def __repr__(self) -> str:
        return f"Scenery({self.name!r})"

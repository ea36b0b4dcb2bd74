"""Part looks from USD: the bound UsdPreviewSurface, its UsdUVTexture, displayColor.

One :class:`~assetjump.look.PartLook` per part (``Part.source["prim"]``), from the material
``UsdShade.MaterialBindingAPI.ComputeBoundMaterial`` binds: ``diffuseColor`` as a constant,
as a ``UsdUVTexture`` (its ``st`` read through a ``UsdPrimvarReader_float2``, its
``wrapS``/``wrapT`` and ``scale``) or as a ``UsdPrimvarReader_float3`` of a colour primvar;
``opacity`` / ``opacityThreshold`` as the alpha mode. Without a UsdPreviewSurface the
``displayColor`` / ``displayOpacity`` primvars colour the part, as Hydra's fallback does.
Texture files are decoded on first use, from a ``.usdz`` member or from a file inside the
folder of the layer that names it (nothing outside is ever opened).
"""

from __future__ import annotations

import logging
import zipfile
from collections.abc import Collection, Sequence
from pathlib import Path
from typing import Any

import numpy as np

# pxr at module level: this module is imported only for USD reads (which need it anyway),
# and ``from pxr import X`` inside a function costs 4.4 us a call (measured, usd-core
# 26.11), paid ~5 times by every part of a many-part asset
from pxr import Tf, Usd, UsdGeom, UsdShade

from ...animation import Part
from ...errors import ReadError
from ...look import PartLook, Scenery, StaticMeshes, Texture
from ..images import LazyImage, decode_image

__all__ = ["part_looks", "scenery"]

log = logging.getLogger("assetjump.formats.usd")

_WRAP = {"repeat": "repeat", "mirror": "mirror", "clamp": "clamp", "black": "clamp",
         "useMetadata": "repeat"}


def _earliest(attr: Any) -> Any:
    return attr.Get(Usd.TimeCode.EarliestTime()) if attr and attr.HasValue() else None


class _TextureFile(LazyImage):
    """Decodes one texture asset path once: a usdz member or a file beside its layer."""

    def __init__(self, source: Path, resolved: str, authored: str, folder: Path | None) -> None:
        super().__init__()
        self.source, self.resolved, self.authored, self.folder = source, resolved, authored, folder

    def _decode(self) -> np.ndarray:
        what = f"texture {self.authored!r}"
        resolved = self.resolved
        if not resolved:
            raise ReadError(f"{what} does not resolve to a file", self.source)
        if resolved.endswith("]") and "[" in resolved:
            package, _, member = resolved[:-1].partition("[")
            if "[" in member:  # a package inside a package: read the outer member first
                raise ReadError(f"{what}: nested packages are not read", self.source)
            self._inside(Path(package), what)
            try:
                with zipfile.ZipFile(package) as zf:
                    data = zf.read(member)
            except (OSError, KeyError, zipfile.BadZipFile) as exc:
                raise ReadError(f"{what}: cannot read {member!r} from {package} ({exc})",
                                self.source) from None
            return decode_image(self.source, what, data=data, hint=Path(member).suffix)
        file = Path(resolved)
        self._inside(file, what)
        if not file.is_file():
            raise ReadError(f"{what}: file {resolved} not found", self.source)
        return decode_image(self.source, what, file=file)

    def _inside(self, file: Path, what: str) -> None:
        # the same rule as glTF image URIs: nothing outside the folder of the layer naming it
        if self.folder is None or not file.resolve().is_relative_to(self.folder):
            raise ReadError(f"{what} leaves the asset folder ({file})", self.source)


def _layer_folder(attr: Any) -> Path | None:
    """Folder of the strongest layer authoring ``attr`` (textures must lie inside it)."""
    for spec in attr.GetPropertyStack():
        real = spec.layer.realPath
        if real:
            # a layer inside a package: the package's folder
            return Path(real.split("[", 1)[0]).resolve().parent
    return None


def _primvar(prim: Any, name: str) -> tuple[np.ndarray, str] | None:
    """A primvar's flattened values (float64, (n, k)) and interpolation, or None."""
    pv = UsdGeom.PrimvarsAPI(prim).GetPrimvar(name)
    if not pv or not pv.HasValue():
        return None
    values = pv.ComputeFlattened(Usd.TimeCode.EarliestTime())
    if values is None:
        return None
    arr = np.asarray(values, np.float64)
    if arr.ndim == 1:
        arr = arr[:, None]
    return arr, str(pv.GetInterpolation())


def _spread(values: np.ndarray, interp: str, counts: np.ndarray, n_points: int,
            where: str, path: Path) -> tuple[np.ndarray, str] | None:
    """Primvar values per point or per corner (constant values return None: a factor)."""
    n_corners = int(counts.sum())
    if interp == "constant":
        return None
    if interp == "uniform" and values.shape[0] == counts.size:
        return np.repeat(values, counts, axis=0), "corner"
    if interp in ("vertex", "varying") and values.shape[0] == n_points:
        return values, "point"
    if interp == "faceVarying" and values.shape[0] == n_corners:
        return values, "corner"
    raise ReadError(f"{where}: {values.shape[0]} {interp} values for {n_points} points, "
                    f"{counts.size} faces, {n_corners} corners", path)


def _connected(inp: Any) -> tuple[Any, str] | None:
    """(source shader, output name) an input is connected to, following node graphs."""
    if not inp:
        return None
    found = inp.GetConnectedSources()[0] if hasattr(inp, "GetConnectedSources") else []
    for info in found:
        prim = info.source.GetPrim()
        if prim.IsA(UsdShade.Shader):
            return UsdShade.Shader(prim), str(info.sourceName)
        if prim.IsA(UsdShade.NodeGraph):  # an output of a node graph: follow it inward
            out = UsdShade.NodeGraph(prim).GetOutput(info.sourceName)
            inner = _connected(out)
            if inner is not None:
                return inner
    return None


def _shader_id(shader: Any) -> str:
    value = shader.GetIdAttr().Get() if shader.GetIdAttr() else None
    return str(value) if value else ""


def _surface(prim: Any, bound: str | None, resolved: bool = False) -> Any | None:
    """The UsdPreviewSurface of ``prim``'s bound material; ``bound`` is the material path
    the reader already resolved for a part (``Part.material``), computed here otherwise
    (``resolved``: the reader resolved every part on this stage, so None means unbound)."""
    material = UsdShade.Material(prim.GetStage().GetPrimAtPath(bound)) if bound else None
    if not material and (bound or not resolved):
        # ~30 us a prim: what a many-part read's batch query already answered
        material, _ = UsdShade.MaterialBindingAPI(prim).ComputeBoundMaterial()
    if not material:
        return None
    shader = material.ComputeSurfaceSource()[0]
    if shader and _shader_id(shader) == "UsdPreviewSurface":
        return shader
    return None


def part_looks(path: Path, stage: Any, parts: Sequence[Part],
               face_vertex_counts: np.ndarray, *,
               materials_resolved: bool = False) -> tuple[PartLook, ...]:
    """The look of every part of a USD read.

    Parameters
    ----------
    path : Path
        The file read (named in errors).
    stage : Usd.Stage
        The open stage the parts' prims live on.
    parts : sequence of Part
        ``source["prim"]`` prim paths, point and face ranges of the read animation.
    face_vertex_counts : ndarray of int32, shape (n_faces,)
        The read animation's faces (the parts index into them).
    materials_resolved : bool, optional
        True when every part's ``material`` is the binding computed on ``stage`` for all
        purposes (None: unbound), as :func:`.reading.read` resolves it for all parts in
        one query; False (default) computes the binding of parts without one again.

    Returns
    -------
    tuple of PartLook
        One per part, or empty when no part has a material or display colour.

    A UV or colour primvar whose size fits neither points, faces nor corners, or a USD
    error while reading the material, is logged as a warning naming the prim, which then
    gets the default look. Textures are decoded when first drawn (an unreadable one then
    raises :class:`ReadError`).
    """
    files: dict[str, _TextureFile] = {}
    # None for a part with the default look: built only when another part has a look
    # (a PartLook costs 12 us, and without any look none is kept)
    looks: list[PartLook | None] = []
    sides: list[bool] = []
    for part in parts:
        prim = stage.GetPrimAtPath(str(part.source.get("prim", "")))
        if not prim:
            looks.append(None)
            sides.append(False)
            continue
        # read before the material: a part that loses its material keeps its sides
        sided = _double_sided(prim)
        sides.append(sided)
        try:
            look = _part_look(path, prim, part, face_vertex_counts, files, sided,
                              materials_resolved)
        except (Tf.ErrorException, ReadError) as exc:
            # the geometry is sound: a broken material costs the part its look, not the read
            reason = exc.message if isinstance(exc, ReadError) else " ".join(str(exc).split())
            log.warning("%s: %s: %s; drawn without its material", path, prim.GetPath(),
                        reason[:200])
            look = None
        looks.append(look)
    if not any(look is not None for look in looks):
        return ()
    return tuple(look if look is not None else PartLook(part.name, double_sided=sided)
                 for look, part, sided in zip(looks, parts, sides))


def _double_sided(prim: Any) -> bool:
    """The gprim's ``doubleSided`` (USD's default: single-sided, back faces culled)."""
    gprim = UsdGeom.Gprim(prim)
    try:
        return bool(gprim.GetDoubleSidedAttr().Get()) if gprim else False
    except Tf.ErrorException:
        return False


def _colour_primvar(found: Any, counts: np.ndarray, part: Part, what: str, path: Path
                    ) -> tuple[np.ndarray | None, np.ndarray | None, str]:
    """A flattened colour primvar as (constant rgb (3,) or None, rgba per point or corner
    (n, 4) or None, "point" or "corner")."""
    spread = _spread(found[0], found[1], counts, part.n_points, what, path)
    if spread is None:
        return found[0][0], None, "point"
    return None, np.concatenate([spread[0], np.ones((spread[0].shape[0], 1))], 1), spread[1]


def _display_color(path: Path, prim: Any, part: Part, counts: np.ndarray, found: Any
                   ) -> tuple[np.ndarray, np.ndarray | None, str]:
    """(constant factor (4,), per-point/corner colours (n, 4) or None, per) from the
    flattened ``displayColor`` ``found`` and the prim's ``displayOpacity``."""
    where = str(prim.GetPath())
    factor = np.ones(4, np.float32)
    colors: np.ndarray | None = None
    per = "point"
    opacity = _primvar(prim, "displayOpacity")
    if found is not None and found[0].shape[1] == 3 and found[0].shape[0]:
        rgb, colors, per = _colour_primvar(found, counts, part, where + ".displayColor", path)
        if rgb is not None:
            factor[:3] = rgb
    if opacity is not None and opacity[0].shape[1] == 1 and opacity[0].shape[0]:
        spread = _spread(opacity[0], opacity[1], counts, part.n_points,
                         where + ".displayOpacity", path)
        if spread is None:
            factor[3] = opacity[0][0, 0]
        elif colors is not None and spread[1] == per:
            colors[:, 3] = spread[0][:, 0]
    return factor, None if colors is None else colors.astype(np.float32), per


def _part_look(path: Path, prim: Any, part: Part, face_vertex_counts: np.ndarray,
               files: dict[str, _TextureFile], double_sided: bool,
               resolved: bool = False) -> PartLook | None:
    """The look of one part, or None when it has neither a UsdPreviewSurface nor a
    ``displayColor`` (the default look)."""
    where = str(prim.GetPath())
    shader = _surface(prim, part.material if isinstance(part.material, str) else None,
                      resolved)
    found = _primvar(prim, "displayColor") if shader is None else None
    if shader is None and found is None:
        return None
    counts = np.asarray(face_vertex_counts[part.face_start:part.face_stop], np.int64)
    if shader is None:
        factor, colors, per = _display_color(path, prim, part, counts, found)
        return PartLook(part.name, factor, colors=colors, colors_per=per,
                        double_sided=double_sided)
    factor = np.ones(4, np.float32)
    factor[:3] = 0.18  # UsdPreviewSurface's diffuseColor fallback
    texture = uv = colors = None
    uv_per = colors_per = "point"
    diffuse = shader.GetInput("diffuseColor")
    source = _connected(diffuse)
    if source is None:
        value = _earliest(diffuse.GetAttr()) if diffuse else None
        if value is not None:
            factor[:3] = np.asarray(value, np.float32)
    else:
        node, _ = source
        kind = _shader_id(node)
        if kind == "UsdUVTexture":
            texture, uv, uv_per, scale = _uv_texture(path, prim, part, counts, node, files)
            factor[:3] = scale[:3]
        elif kind.startswith("UsdPrimvarReader_float"):
            name = node.GetInput("varname")
            varname = str(_earliest(name.GetAttr())) if name else ""
            found = _primvar(prim, varname) if varname else None
            if found is not None and found[0].shape[1] == 3:
                rgb, colors, colors_per = _colour_primvar(found, counts, part,
                                                          f"{where}.{varname}", path)
                if rgb is not None:
                    factor[:3] = rgb
    mode, cutoff = "OPAQUE", 0.5
    opacity = shader.GetInput("opacity")
    opacity_src = _connected(opacity) if opacity else None
    value = _earliest(opacity.GetAttr()) if opacity and opacity_src is None else None
    if value is not None:
        factor[3] = float(value)
    threshold = shader.GetInput("opacityThreshold")
    t_value = _earliest(threshold.GetAttr()) if threshold else None
    if t_value is not None and float(t_value) > 0:
        mode, cutoff = "MASK", float(t_value)
    elif factor[3] < 1 or opacity_src is not None:
        mode = "BLEND"
    return PartLook(part.name, factor, uv, uv_per, colors, colors_per, texture, mode,
                    cutoff, double_sided)


def _uv_texture(path: Path, prim: Any, part: Part, counts: np.ndarray, node: Any,
                files: dict[str, _TextureFile]
                ) -> tuple[Texture | None, np.ndarray | None, str, np.ndarray]:
    """A UsdUVTexture's image, UVs (glTF orientation), their layout and its rgb scale."""
    where = str(prim.GetPath())
    scale = np.ones(4, np.float32)
    s_in = node.GetInput("scale")
    s_val = _earliest(s_in.GetAttr()) if s_in else None
    if s_val is not None:
        scale = np.asarray(s_val, np.float32).reshape(4)
    file_in = node.GetInput("file")
    asset = _earliest(file_in.GetAttr()) if file_in else None
    if asset is None or not asset.path:
        return None, None, "point", scale
    reader = _connected(node.GetInput("st"))
    varname = "st"
    if reader is not None and _shader_id(reader[0]).startswith("UsdPrimvarReader"):
        name = reader[0].GetInput("varname")
        value = _earliest(name.GetAttr()) if name else None
        varname = str(value) if value else varname
    found = _primvar(prim, varname)
    if found is None or found[0].shape[1] != 2:
        return None, None, "point", np.ones(4, np.float32)  # unplaceable: drawn untextured
    spread = _spread(found[0], found[1], counts, part.n_points, f"{where}.{varname}", path)
    if spread is None:
        return None, None, "point", np.ones(4, np.float32)
    st, per = spread
    uv = np.stack([st[:, 0], 1.0 - st[:, 1]], axis=1).astype(np.float32)  # USD v is up
    key = asset.resolvedPath or asset.path
    if key not in files:
        files[key] = _TextureFile(path, asset.resolvedPath, asset.path,
                                  _layer_folder(file_in.GetAttr()))
    wraps = []
    for name in ("wrapS", "wrapT"):
        w_in = node.GetInput(name)
        w_val = _earliest(w_in.GetAttr()) if w_in else None
        wraps.append(_WRAP.get(str(w_val), "repeat") if w_val is not None else "repeat")
    texture = Texture(f"{asset.path} of {path.name}", files[key], wraps[0], wraps[1])
    return texture, uv, per, scale


def scenery(path: Path, scope: str | None, skip: Collection[str], time_code: float,
            local_to_world: np.ndarray | None = None) -> Scenery:
    """The ``Mesh`` prims under ``scope`` that are not parts and never move, lazily.

    Parameters
    ----------
    path : Path
        The file read; it is opened again when the meshes are first asked for (no stage
        is kept alive with the animation).
    scope : str or None
        Prim path whose subtree was read (``root=``); None for the default prim.
    skip : collection of str
        Prim paths left out: the parts read (and, for an analysis, its own meshes).
    time_code : float
        The first frame's time code: points and transforms are taken there.
    local_to_world : ndarray of float64, shape (4, 4), optional
        The parts' shared local-to-world matrix (Gf row-vector convention) when the
        animation is in local space; the meshes are brought into that space. None when
        the animation is in world space.

    Returns
    -------
    Scenery
        Every visible, non-guide ``Mesh`` prim (instance proxies included) whose points,
        transform and skinning do not vary, in world space (or the parts' local space),
        with its look (:func:`part_looks`) and no normals (the renderer computes them from
        the faces). Meshes that move but were not read (``mesh=`` chose another) are left
        out, not drawn at a pose they do not have. Gprims other than ``Mesh`` (Cube,
        Sphere, curves) are not drawn.
    """
    skip = frozenset(skip)

    def load() -> StaticMeshes | None:
        from .common import open_stage
        from .reading import _candidates, _part_names, _scope, _topology

        stage = open_stage(path)
        try:
            prim_scope = _scope(path, stage, scope)
            _, _, still = _candidates(stage, prim_scope)
            cache = UsdGeom.XformCache(float(time_code))
            to_local = None if local_to_world is None else np.linalg.inv(local_to_world)
            chunks, prims, ranges = [], [], []
            n = f = 0
            for prim_path in still:
                if prim_path in skip:
                    continue
                prim = stage.GetPrimAtPath(prim_path)
                img = UsdGeom.Imageable(prim)
                if img.ComputeVisibility(Usd.TimeCode(time_code)) == UsdGeom.Tokens.invisible \
                        or img.ComputePurpose() in (UsdGeom.Tokens.guide, UsdGeom.Tokens.proxy):
                    continue
                mesh = UsdGeom.Mesh(prim)
                pts = mesh.GetPointsAttr().Get(Usd.TimeCode(time_code))
                if pts is None or len(pts) == 0:
                    continue
                pts = np.asarray(pts, np.float64).reshape(-1, 3)
                counts, indices = _topology(path, mesh)
                if indices.size and (indices.min() < 0 or int(indices.max()) >= pts.shape[0]):
                    raise ReadError(f"{prim_path}: faceVertexIndices outside its "
                                    f"{pts.shape[0]} points", path)
                m = np.array(cache.GetLocalToWorldTransform(prim), np.float64)
                if to_local is not None:
                    m = m @ to_local
                world = pts @ m[:3, :3] + m[3, :3]
                prims.append(prim)
                ranges.append((n, n + pts.shape[0], f, f + counts.size))
                chunks.append((world.astype(np.float32), counts, indices + np.int32(n)))
                n += pts.shape[0]
                f += counts.size
            if not chunks:
                return None
            # named as the reader names parts: prim paths where two share a name
            static_parts = tuple(Part(name, {"prim": str(prim.GetPath())}, *r, None)
                                 for name, prim, r in zip(_part_names(prims), prims, ranges))
            counts_all = np.concatenate([c[1] for c in chunks])
            return StaticMeshes(np.concatenate([c[0] for c in chunks]), counts_all,
                                np.concatenate([c[2] for c in chunks]), None, static_parts,
                                part_looks(path, stage, static_parts, counts_all))
        except Tf.ErrorException as exc:
            from .common import tf_message

            raise ReadError(f"USD error while reading the still meshes: {tf_message(exc)}",
                            path) from None

    return Scenery(path.name, load)

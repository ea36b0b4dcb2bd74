"""Part looks from glTF materials: base colour factor and texture, UV sets, COLOR_0.

One :class:`~assetjump.look.PartLook` per part read by :func:`.reading.read`, from the
part's primitive (``Part.source`` = node, mesh, primitive of the document read): its
material's ``pbrMetallicRoughness.baseColorFactor`` and ``baseColorTexture`` (through its
``texCoord`` set, the texture's sampler wrap modes and ``KHR_texture_transform``), its
``COLOR_0`` and the material's alpha mode. Images are decoded on first use (embedded
bufferViews, data URIs, or relative URIs inside the asset folder, checked by
:func:`.accessors.resolve_uri`).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from ...animation import Part
from ...errors import ReadError
from ...look import PartLook, Scenery, StaticMeshes, Texture
from ..images import LazyImage, decode_image
from .accessors import Document, resolve_uri

__all__ = ["part_looks", "scenery"]

log = logging.getLogger("assetjump.formats.gltf")

#: glTF sampler wrap codes -> assetjump.look.WRAPS
_WRAP = {10497: "repeat", 33648: "mirror", 33071: "clamp"}
_MIME_SUFFIX = {"image/png": ".png", "image/jpeg": ".jpg", "image/webp": ".webp",
                "image/ktx2": ".ktx2"}


def _numbers(value: Any, n: int, default: Sequence[float], what: str, doc: Document
             ) -> np.ndarray:
    if value is None:
        return np.asarray(default, np.float32)
    try:
        arr = np.asarray(value, np.float64).reshape(-1)
    except (TypeError, ValueError):
        arr = np.zeros(0)
    if arr.shape != (n,) or not np.isfinite(arr).all():
        raise ReadError(f"{what}: expected {n} numbers, got {value!r:.80}", doc.path)
    return arr.astype(np.float32)


def _texture_transform(info: dict[str, Any], where: str, doc: Document
                       ) -> tuple[np.ndarray, int | None]:
    """KHR_texture_transform as a (3, 3) matrix, and its texCoord override."""
    ext = info.get("extensions")
    tt = ext.get("KHR_texture_transform") if isinstance(ext, dict) else None
    if not isinstance(tt, dict):
        return np.eye(3, dtype=np.float32), None
    what = f"{where}.extensions.KHR_texture_transform"
    offset = _numbers(tt.get("offset"), 2, (0.0, 0.0), f"{what}.offset", doc)
    scale = _numbers(tt.get("scale"), 2, (1.0, 1.0), f"{what}.scale", doc)
    rotation = float(_numbers(tt.get("rotation"), 1, (0.0,), f"{what}.rotation", doc)[0])
    c, s = math.cos(rotation), math.sin(rotation)
    # the extension's matrix: translation * rotation * scale
    t = np.array([[1, 0, offset[0]], [0, 1, offset[1]], [0, 0, 1]], np.float64)
    r = np.array([[c, s, 0], [-s, c, 0], [0, 0, 1]], np.float64)
    sc = np.diag([float(scale[0]), float(scale[1]), 1.0])
    tex_coord = tt.get("texCoord")
    if tex_coord is not None and (isinstance(tex_coord, bool) or not isinstance(tex_coord, int)
                                  or tex_coord < 0):
        raise ReadError(f"{what}.texCoord: expected an index, got {tex_coord!r}", doc.path)
    return (t @ r @ sc).astype(np.float32), tex_coord


class _ImageLoader(LazyImage):
    """Decodes ``images[i]`` of a document once, when first asked."""

    def __init__(self, doc: Document, index: int) -> None:
        super().__init__()
        self.doc, self.index = doc, index

    def _decode(self) -> np.ndarray:
        doc, i = self.doc, self.index
        what = f"images[{i}]"
        img = doc.item("images", i)
        hint = _MIME_SUFFIX.get(str(img.get("mimeType")), "")
        if "bufferView" in img:
            data, off, length, _ = doc._view(img["bufferView"], f"{what}.bufferView")
            return decode_image(doc.path, what, data=memoryview(data)[off:off + length],
                                hint=hint)
        uri = img.get("uri")
        if not isinstance(uri, str):
            raise ReadError(f"{what}: neither a bufferView nor a uri", doc.path)
        if uri.startswith("data:"):
            head = uri.partition(",")[0]
            hint = _MIME_SUFFIX.get(head[5:].split(";")[0], hint)
            return decode_image(doc.path, what, data=doc._load_uri(uri, what, doc.max_bytes),
                                hint=hint)
        return decode_image(doc.path, what, file=resolve_uri(doc.path, uri, what))


def _texture(doc: Document, info: Any, where: str, loaders: dict[int, _ImageLoader]
             ) -> tuple[Texture, int] | None:
    """The base-colour texture and its TEXCOORD set, or None when it has no image."""
    if not isinstance(info, dict):
        raise ReadError(f"{where}: expected a textureInfo object", doc.path)
    tex_index = info.get("index")
    tex = doc.item("textures", tex_index)
    source = tex.get("source")
    ext = tex.get("extensions")
    if source is None and isinstance(ext, dict):  # EXT_texture_webp, KHR_texture_basisu
        for value in ext.values():
            if isinstance(value, dict) and "source" in value:
                source = value["source"]
                break
    if source is None:
        return None
    img_index = int(source) if isinstance(source, int) and not isinstance(source, bool) else -1
    doc.item("images", img_index)  # range-checked now, decoded later
    wrap_s = wrap_t = "repeat"
    if "sampler" in tex:
        sampler = doc.item("samplers", tex["sampler"])
        wrap_s = _WRAP.get(sampler.get("wrapS", 10497), "repeat")
        wrap_t = _WRAP.get(sampler.get("wrapT", 10497), "repeat")
    transform, tex_coord = _texture_transform(info, where, doc)
    if tex_coord is None:
        tex_coord = info.get("texCoord", 0)
    if isinstance(tex_coord, bool) or not isinstance(tex_coord, int) or tex_coord < 0:
        raise ReadError(f"{where}.texCoord: expected an index, got {tex_coord!r}", doc.path)
    loader = loaders.setdefault(img_index, _ImageLoader(doc, img_index))
    name = f"images[{img_index}] of {doc.path.name}"
    load: Callable[[], np.ndarray] = loader
    return Texture(name, load, wrap_s, wrap_t, transform), tex_coord


def _attribute(doc: Document, attrs: dict[str, Any], key: str, n: int, where: str
               ) -> np.ndarray:
    values = doc.accessor(attrs[key])
    if values.shape[0] != n or values.shape[1] not in ((2,) if key.startswith("TEX") else (3, 4)):
        raise ReadError(f"{where}.{key}: expected {n} rows, got shape {values.shape}", doc.path)
    if not np.isfinite(values).all():
        raise ReadError(f"{where}.{key}: holds NaN or Inf", doc.path)
    return values.astype(np.float32)


def part_looks(doc: Document, parts: Sequence[Part]) -> tuple[PartLook, ...]:
    """The look of every part, from its primitive's material and attributes.

    Parameters
    ----------
    doc : Document
        The document the parts were read from.
    parts : sequence of Part
        With ``source`` ``{"node", "mesh", "primitive"}`` addressing that document.

    Returns
    -------
    tuple of PartLook
        One per part, in order; empty when no part has a material or vertex colours
        (renderers then use their neutral colour). A primitive without a material gets
        glTF's default material (white, opaque, single-sided).

    A malformed material, texture or sampler reference, or a UV / colour accessor of the
    wrong size, is logged as a warning naming the part, which then gets the default look
    (the geometry is still read). Images are only decoded when the look is drawn
    (:meth:`Texture.pixels`), where an unreadable one raises :class:`ReadError`.
    """
    loaders: dict[int, _ImageLoader] = {}
    looks = []
    meaningful = False
    for part in parts:
        try:
            look, has_any = _part_look(doc, part, loaders)
        except ReadError as exc:
            # the geometry is sound: a broken material costs the part its look, not the read
            log.warning("%s: part %r: %s; drawn without its material", doc.path, part.name,
                        exc.message)
            look, has_any = PartLook(part.name), False
        looks.append(look)
        meaningful |= has_any
    return tuple(looks) if meaningful else ()


def _part_look(doc: Document, part: Part, loaders: dict[int, _ImageLoader]
               ) -> tuple[PartLook, bool]:
    src = part.source
    mesh_i, prim_i = src.get("mesh"), src.get("primitive")
    if mesh_i is None or prim_i is None:
        return PartLook(part.name), False
    prims = doc.item("meshes", mesh_i).get("primitives")
    if not isinstance(prims, list) or not isinstance(prim_i, int) or not 0 <= prim_i < len(prims):
        raise ReadError(f"meshes[{mesh_i}] has no primitive {prim_i!r}", doc.path)
    prim = prims[prim_i]
    where = f"meshes[{mesh_i}].primitives[{prim_i}]"
    attrs = prim.get("attributes") if isinstance(prim, dict) else None
    if not isinstance(attrs, dict):
        raise ReadError(f"{where}: malformed primitive", doc.path)
    n = part.n_points
    colors = None
    if "COLOR_0" in attrs:
        c = _attribute(doc, attrs, "COLOR_0", n, where)
        colors = c if c.shape[1] == 4 else np.concatenate([c, np.ones((n, 1), np.float32)], 1)
    material = prim.get("material")
    if material is None:
        return PartLook(part.name, colors=colors), colors is not None
    mat = doc.item("materials", material)
    mwhere = f"materials[{material}]"
    pbr = mat.get("pbrMetallicRoughness") or {}
    if not isinstance(pbr, dict):
        raise ReadError(f"{mwhere}.pbrMetallicRoughness: expected an object", doc.path)
    factor = _numbers(pbr.get("baseColorFactor"), 4, (1.0, 1.0, 1.0, 1.0),
                      f"{mwhere}.pbrMetallicRoughness.baseColorFactor", doc)
    texture = uv = None
    if pbr.get("baseColorTexture") is not None:
        found = _texture(doc, pbr["baseColorTexture"],
                         f"{mwhere}.pbrMetallicRoughness.baseColorTexture", loaders)
        if found is not None:
            key = f"TEXCOORD_{found[1]}"
            if key in attrs:  # no UV set: the texture cannot be placed (viewers skip it)
                texture, uv = found[0], _attribute(doc, attrs, key, n, where)
    mode = mat.get("alphaMode", "OPAQUE")
    if mode not in ("OPAQUE", "MASK", "BLEND"):
        raise ReadError(f"{mwhere}.alphaMode: expected OPAQUE, MASK or BLEND, got {mode!r}",
                        doc.path)
    cutoff = _numbers(mat.get("alphaCutoff"), 1, (0.5,), f"{mwhere}.alphaCutoff", doc)
    return PartLook(part.name, factor, uv, "point", colors, "point", texture, str(mode),
                    float(cutoff[0]), bool(mat.get("doubleSided", False))), True


def scenery(doc: Document, parents: np.ndarray, skip: Callable[[int], bool]) -> Scenery:
    """The mesh nodes of the default scene that are not parts, as a lazy :class:`Scenery`.

    Parameters
    ----------
    doc : Document
        The document the parts were read from (a source asset, or an analysis / sequence
        asset, whose still meshes are the source's, kept).
    parents : ndarray of int64, shape (n_nodes,)
        :func:`.skin.node_parents` of ``doc``.
    skip : callable
        ``skip(node)`` is True for a node left out: a part's node, or a node the read clips
        move although it is not a part (``mesh=`` chose another), which would otherwise be
        drawn at a pose it does not have in those frames.

    Returns
    -------
    Scenery
        Loads, on first use, every other mesh node at its rest pose in world space (node
        transforms, default morph weights, skins at the joints' rest transforms), with
        its authored normals when every such node has them, one Part and look per
        primitive (:func:`part_looks`).
    """
    from . import reading

    def load() -> StaticMeshes | None:
        nodes = [i for i in reading._scene_mesh_nodes(doc, parents) if not skip(i)]
        sources = reading._sources(doc, nodes)
        if not sources:
            return None
        n = sum(s.n_points for s in sources)
        doc.check_elements(n * 6, "static meshes")
        points = np.empty((1, n, 3), np.float32)
        with_normals = all(s.geo.normals is not None for s in sources)
        normals = np.empty_like(points) if with_normals else None
        with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
            reading._evaluate_all(doc, parents, sources, [(None, [], np.zeros(1))], "world",
                                  points, normals, np.float64, False)
        counts, indices, static_parts = reading._topology(doc, sources)
        return StaticMeshes(points[0], counts, indices,
                            None if normals is None else normals[0], static_parts,
                            part_looks(doc, static_parts))

    return Scenery(doc.path.name, load)

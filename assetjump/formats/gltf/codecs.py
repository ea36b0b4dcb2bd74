"""Compressed glTF geometry in: Draco primitives, meshopt buffer views, quantized accessors.

Decoding happens at the document level so that everything above :class:`.Document` (the
scene reader, skinning, ``read_analysis``) sees plain accessors:

- ``KHR_draco_mesh_compression``: :func:`decode_draco` decodes every compressed primitive
  once when the document is loaded (DracoPy, a binding of Google's Draco), stores the
  decoded arrays as the primitive's accessors and removes the extension from the in-memory
  JSON. Morph targets are never Draco-compressed (the extension leaves them as plain
  accessors in the decoded vertex order), so they need nothing here.
- ``EXT_meshopt_compression`` / ``KHR_meshopt_compression``: :func:`meshopt_view` decodes
  a buffer view on first use (the ``meshoptimizer`` package, a binding of
  meshoptimizer's C++ decoder): ATTRIBUTES, TRIANGLES and INDICES modes, the OCTAHEDRAL,
  QUATERNION and EXPONENTIAL filters.
- ``KHR_mesh_quantization``: the accessor reader already maps normalized integers to
  floats; :func:`check_attribute_types` refuses the component types the extension (or
  glTF core) does not allow for an attribute, a morph target or an animation output.

Native decoders are handed bytes only after the sizes, counts, strides and header bytes
they rely on were checked here, and their failures become one-line ``ReadError``s.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from ...errors import ReadError

if TYPE_CHECKING:
    from .accessors import Document

__all__ = ["DRACO", "MESHOPT", "check_attribute_types", "decode_draco", "meshopt_view"]

DRACO = "KHR_draco_mesh_compression"
#: the two names of the meshopt codec: EXT (vertex codec version 0) and KHR (0 or 1)
MESHOPT = ("EXT_meshopt_compression", "KHR_meshopt_compression")
QUANTIZATION = "KHR_mesh_quantization"

_F = (5126, False)
_B, _UB, _S, _US = 5120, 5121, 5122, 5123


def _both(*ctypes: int) -> set[tuple[int, bool]]:
    return {(c, n) for c in ctypes for n in (False, True)}


# (componentType, normalized) allowed per semantic: glTF core, then what
# KHR_mesh_quantization adds (its "Extending Mesh Attributes" / "Extending Morph Target
# Attributes" tables)
_CORE = {
    "POSITION": {_F}, "NORMAL": {_F}, "TANGENT": {_F},
    "TEXCOORD": {_F, (_UB, True), (_US, True)}, "COLOR": {_F, (_UB, True), (_US, True)},
    "JOINTS": {(_UB, False), (_US, False)}, "WEIGHTS": {_F, (_UB, True), (_US, True)},
}
_QUANTIZED = {
    "POSITION": _both(_B, _UB, _S, _US), "NORMAL": {(_B, True), (_S, True)},
    "TANGENT": {(_B, True), (_S, True)},
    "TEXCOORD": _both(_B, _S) | {(_UB, False), (_US, False)},
}
_CORE_TARGET = {"POSITION": {_F}, "NORMAL": {_F}, "TANGENT": {_F},
                "TEXCOORD": {_F, (_B, True), (_UB, True), (_S, True), (_US, True)},
                "COLOR": {_F, (_B, True), (_UB, True), (_S, True), (_US, True)}}
_QUANTIZED_TARGET = {"POSITION": _both(_B, _S), "NORMAL": {(_B, True), (_S, True)},
                     "TANGENT": {(_B, True), (_S, True)}, "TEXCOORD": _both(_B, _S)}
# animation sampler outputs by target path (glTF core, "Animations")
_OUTPUTS = {"translation": {_F}, "scale": {_F},
            "rotation": {_F, (_B, True), (_UB, True), (_S, True), (_US, True)},
            "weights": {_F, (_B, True), (_UB, True), (_S, True), (_US, True)}}
_CT_NAMES = {5120: "BYTE", 5121: "UNSIGNED_BYTE", 5122: "SHORT", 5123: "UNSIGNED_SHORT",
             5125: "UNSIGNED_INT", 5126: "FLOAT"}


def _type_name(ctype: Any, normalized: bool) -> str:
    name = _CT_NAMES.get(ctype, repr(ctype)) if isinstance(ctype, int) else repr(ctype)
    return name + (" normalized" if normalized else "")


def _semantic(name: str) -> str:
    return name.split("_", 1)[0] if name.split("_", 1)[0] in (
        "TEXCOORD", "COLOR", "JOINTS", "WEIGHTS") else name


def check_attribute_types(doc: Document) -> None:
    """Refuse attribute, morph-target and animation-output accessors of a disallowed type.

    Attributes not named by glTF (``_CUSTOM`` ones) are not checked. A quantized type in
    a file that does not declare ``KHR_mesh_quantization`` is read with a warning (the
    data is unambiguous); a type neither core glTF nor the extension allows is an error.

    Raises
    ------
    ReadError
        Naming the mesh, primitive, attribute and accessor.
    """
    used = doc.json.get("extensionsUsed", [])
    declared = isinstance(used, list) and QUANTIZATION in used
    warned = False
    accessors = doc.array("accessors")

    def check(index: Any, allowed_core: set[Any], allowed_ext: set[Any], where: str) -> bool:
        if isinstance(index, bool) or not isinstance(index, int) or not \
                0 <= index < len(accessors) or not isinstance(accessors[index], dict):
            return False  # the reader reports a bad index where it uses it
        acc = accessors[index]
        ctype = acc.get("componentType")
        if not isinstance(ctype, int) or ctype not in _CT_NAMES:
            return False  # not a glTF component type at all: the accessor reader says so
        key = (ctype, acc.get("normalized") is True)
        if key in allowed_core:
            return False
        if key in allowed_ext:
            return not declared
        raise ReadError(f"{where} (accessors[{index}]): {_type_name(*key)} is not allowed "
                        f"for this attribute, even with {QUANTIZATION}", doc.path)

    for mi, mesh in enumerate(doc.array("meshes")):
        prims = mesh.get("primitives") if isinstance(mesh, dict) else None
        for pi, prim in enumerate(prims if isinstance(prims, list) else []):
            if not isinstance(prim, dict):
                continue
            where = f"meshes[{mi}].primitives[{pi}]"
            attrs = prim.get("attributes")
            for name, index in (attrs.items() if isinstance(attrs, dict) else ()):
                sem = _semantic(name)
                if sem in _CORE:
                    warned |= check(index, _CORE[sem], _QUANTIZED.get(sem, set()),
                                    f"{where}.attributes.{name}")
            targets = prim.get("targets")
            for ti, tgt in enumerate(targets if isinstance(targets, list) else []):
                for name, index in (tgt.items() if isinstance(tgt, dict) else ()):
                    sem = _semantic(name)
                    if sem in _CORE_TARGET:
                        warned |= check(index, _CORE_TARGET[sem],
                                        _QUANTIZED_TARGET.get(sem, set()),
                                        f"{where}.targets[{ti}].{name}")
    for ai, anim in enumerate(doc.array("animations")):
        if not isinstance(anim, dict):
            continue
        samplers: list[Any] = anim["samplers"] if isinstance(anim.get("samplers"),
                                                              list) else []
        channels = anim.get("channels")
        for ci, ch in enumerate(channels if isinstance(channels, list) else []):
            tgt = ch.get("target") if isinstance(ch, dict) else None
            s = ch.get("sampler") if isinstance(ch, dict) else None
            path = tgt.get("path") if isinstance(tgt, dict) else None
            if isinstance(path, str) and path in _OUTPUTS and isinstance(s, int) and \
                    0 <= s < len(samplers) and \
                    isinstance(samplers[s], dict):
                check(samplers[s].get("output"), _OUTPUTS[path], set(),
                      f"animations[{ai}].channels[{ci}] {path} output")
    if warned:
        from .accessors import log

        log.warning("%s: quantized attributes but %s is not in extensionsUsed", doc.path,
                    QUANTIZATION)


# ======================================================================================
# meshopt
# ======================================================================================
_MODES = ("ATTRIBUTES", "TRIANGLES", "INDICES")
_FILTERS = ("NONE", "OCTAHEDRAL", "QUATERNION", "EXPONENTIAL")
# first byte of a stream: vertex codec 0xa0 | version, index codecs 0xe0 / 0xd0 | version
_HEADERS = {"ATTRIBUTES": 0xA0, "TRIANGLES": 0xE0, "INDICES": 0xD0}


def _meshopt_lib(path: Any) -> Any:
    try:
        import meshoptimizer
    except ImportError:  # pragma: no cover - a declared dependency
        raise ReadError("EXT_meshopt_compression needs the meshoptimizer package "
                        "(pip install meshoptimizer)", path) from None
    return meshoptimizer


def meshopt_extension(bv: dict[str, Any]) -> tuple[str, dict[str, Any]] | None:
    """(extension name, object) of a meshopt-compressed bufferView, else None."""
    ext = bv.get("extensions")
    if isinstance(ext, dict):
        for name in MESHOPT:
            if name in ext:
                return name, ext[name]
    return None


def meshopt_view(doc: Document, index: int, name: str, ext: Any, byte_length: int) -> bytes:
    """Decode meshopt-compressed bufferView ``index`` into its plain bytes.

    Parameters
    ----------
    doc : Document
    index : int
        The bufferView index (for messages).
    name : str
        ``"EXT_meshopt_compression"`` or ``"KHR_meshopt_compression"``.
    ext : dict
        The extension object (``buffer``, ``byteOffset``, ``byteLength``, ``byteStride``,
        ``count``, ``mode``, ``filter``).
    byte_length : int
        The bufferView's own ``byteLength``: the decoded size it must match.

    Returns
    -------
    bytes
        ``count * byteStride`` decoded bytes (indices are little-endian of ``byteStride``
        bytes each).
    """
    from .accessors import _int, _obj

    path = doc.path
    what = f"bufferViews[{index}].extensions.{name}"
    ext = _obj(ext, what, path)
    count = _int(ext.get("count"), f"{what}.count", path, minimum=1)
    stride = _int(ext.get("byteStride"), f"{what}.byteStride", path, minimum=1)
    mode = ext.get("mode")
    filt = ext.get("filter", "NONE")
    if mode not in _MODES:
        raise ReadError(f"{what}.mode {mode!r} is not one of {', '.join(_MODES)}", path)
    if filt not in _FILTERS:
        raise ReadError(f"{what}.filter {filt!r} is not one of {', '.join(_FILTERS)}", path)
    if mode == "ATTRIBUTES" and (stride % 4 or stride > 256):
        raise ReadError(f"{what}: byteStride {stride} of ATTRIBUTES data must be a multiple "
                        "of 4 up to 256", path)
    if mode != "ATTRIBUTES" and stride not in (2, 4):
        raise ReadError(f"{what}: byteStride {stride} of {mode} data must be 2 or 4", path)
    if mode == "TRIANGLES" and count % 3:
        raise ReadError(f"{what}: TRIANGLES count {count} is not a multiple of 3", path)
    if filt != "NONE" and mode != "ATTRIBUTES":
        raise ReadError(f"{what}: filter {filt} needs mode ATTRIBUTES, not {mode}", path)
    if (filt == "OCTAHEDRAL" and stride not in (4, 8)) or (
            filt == "QUATERNION" and stride != 8):
        raise ReadError(f"{what}: byteStride {stride} does not suit the {filt} filter "
                        f"({'4 or 8' if filt == 'OCTAHEDRAL' else '8'} bytes)", path)
    size = count * stride
    if size != byte_length:
        raise ReadError(f"{what}: count {count} x byteStride {stride} = {size} bytes, the "
                        f"bufferView's byteLength is {byte_length}", path)
    doc.check_elements(size, what)
    data = doc.buffer(_int(ext.get("buffer"), f"{what}.buffer", path))
    off = _int(ext.get("byteOffset", 0), f"{what}.byteOffset", path)
    length = _int(ext.get("byteLength"), f"{what}.byteLength", path, minimum=1)
    if off + length > len(data):
        raise ReadError(f"{what}: compressed bytes [{off}, {off + length}) exceed buffer "
                        f"{ext.get('buffer')} of {len(data)} bytes", path)
    src = bytes(data[off:off + length])
    version = src[0] & 0x0F
    max_version = 1 if mode != "ATTRIBUTES" or name.startswith("KHR") else 0
    if src[0] & 0xF0 != _HEADERS[mode] or version > max_version:
        raise ReadError(f"{what}: bad {mode} stream header byte 0x{src[0]:02x} (expected "
                        f"0x{_HEADERS[mode] | max_version:02x})", path)
    if mode != "ATTRIBUTES" and version != 1:
        raise ReadError(f"{what}: {mode} stream version 0 is not allowed by {name}", path)
    mo = _meshopt_lib(path)
    try:
        if mode == "ATTRIBUTES":
            out = mo.decode_vertex_buffer(count, stride, src).view(np.uint8).reshape(-1)
            if filt == "OCTAHEDRAL":
                out = mo.decode_filter_oct(out, count, stride)
            elif filt == "QUATERNION":
                out = mo.decode_filter_quat(out, count, stride)
            elif filt == "EXPONENTIAL":
                out = mo.decode_filter_exp(out, count, stride)
        else:
            fn = mo.decode_index_buffer if mode == "TRIANGLES" else mo.decode_index_sequence
            # the binding decodes into a uint32 array whatever the index size: the
            # first count * stride bytes are the stride-byte indices
            out = fn(count, stride, src).view(np.uint8)[:size]
    except (RuntimeError, ValueError) as exc:
        raise ReadError(f"{what}: the {mode} stream does not decode ({exc})", path) from None
    raw = bytes(np.ascontiguousarray(out).reshape(-1)[:size])
    if len(raw) != size:
        raise ReadError(f"{what}: decoded {len(raw)} bytes, expected {size}", path)
    return raw


# ======================================================================================
# Draco
# ======================================================================================
#: "DRACO", major/minor version, encoder type, method, flags (draco/compression/decode.cc)
_DRACO_HEADER = 11


def decode_draco(doc: Document) -> None:
    """Decode every Draco-compressed primitive into plain accessors, in place.

    The decoded indices and attributes are registered with the document as the arrays of
    the primitive's accessors (in the accessor's component type), and the extension is
    removed from the primitive in ``doc.json``.

    Raises
    ------
    ReadError
        Malformed extension objects, buffers too short, a stream that does not decode, or
        decoded counts and component counts that differ from the accessors.
    """
    from .accessors import _obj

    for mi, mesh in enumerate(doc.array("meshes")):
        prims = mesh.get("primitives") if isinstance(mesh, dict) else None
        for pi, prim in enumerate(prims if isinstance(prims, list) else []):
            ext = prim.get("extensions") if isinstance(prim, dict) else None
            if not isinstance(ext, dict) or DRACO not in ext:
                continue
            where = f"meshes[{mi}].primitives[{pi}]"
            _draco_primitive(doc, prim, _obj(ext[DRACO], f"{where}.extensions.{DRACO}",
                                             doc.path), where)
            del ext[DRACO]


def _draco_primitive(doc: Document, prim: dict[str, Any], ext: dict[str, Any],
                     where: str) -> None:
    from .accessors import COMPONENT_DTYPES, TYPE_SIZES, _int, _obj

    path = doc.path
    what = f"{where}.extensions.{DRACO}"
    if prim.get("mode", 4) not in (4, 5, 6):
        raise ReadError(f"{where}: Draco is decoded for triangle primitives only (mode "
                        f"{prim.get('mode')!r})", path)
    attrs = _obj(prim.get("attributes"), f"{where}.attributes", path)
    ids = _obj(ext.get("attributes"), f"{what}.attributes", path)
    if not ids:
        raise ReadError(f"{what}.attributes is empty", path)
    data, off, length, _ = doc._view(ext.get("bufferView"), f"{what}.bufferView")
    src = bytes(data[off:off + length])
    if len(src) < _DRACO_HEADER or src[:5] != b"DRACO":
        raise ReadError(f"{what}: bufferView {ext.get('bufferView')} does not hold a Draco "
                        f"stream (no DRACO header in its {len(src)} bytes)", path)
    counts: dict[int, tuple[dict[str, Any], int, int, np.dtype[Any]]] = {}
    n_points: int | None = None
    for sem, uid in ids.items():
        _int(uid, f"{what}.attributes.{sem}", path)
        if sem not in attrs:
            raise ReadError(f"{what}.attributes.{sem}: the primitive has no {sem} accessor",
                            path)
        acc = doc.item("accessors", attrs[sem])
        count = _int(acc.get("count"), f"accessors[{attrs[sem]}].count", path, minimum=1)
        ncomp = TYPE_SIZES.get(str(acc.get("type")), 0)
        ctype = acc.get("componentType")
        if ncomp == 0 or ctype not in COMPONENT_DTYPES:
            raise ReadError(f"accessors[{attrs[sem]}]: bad type or componentType", path)
        if n_points is not None and count != n_points:
            raise ReadError(f"{where}: Draco attribute accessors disagree on the vertex count "
                            f"({n_points} and {count})", path)
        n_points = count
        doc.check_elements(count * ncomp, f"accessors[{attrs[sem]}]")
        counts[attrs[sem]] = (acc, count, ncomp, COMPONENT_DTYPES[ctype])
    n_indices = 0
    if "indices" in prim:
        iacc = doc.item("accessors", prim["indices"])
        n_indices = _int(iacc.get("count"), f"accessors[{prim['indices']}].count", path,
                         minimum=1)
        if iacc.get("componentType") not in (5121, 5123, 5125) or iacc.get("type") != "SCALAR":
            raise ReadError(f"accessors[{prim['indices']}]: Draco indices must be unsigned "
                            "integer scalars", path)
        doc.check_elements(n_indices, f"accessors[{prim['indices']}]")
    try:
        import DracoPy
    except ImportError:  # pragma: no cover - a declared dependency
        raise ReadError(f"{DRACO} needs the DracoPy package (pip install DracoPy)",
                        path) from None
    try:
        mesh = DracoPy.decode(src)
    except Exception as exc:  # DracoPy raises its own classes and ValueError/RuntimeError
        text = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise ReadError(f"{what}: the Draco stream does not decode ({text[:160]})",
                        path) from None
    faces = getattr(mesh, "faces", None)
    if faces is None:
        raise ReadError(f"{what}: the Draco stream holds a point cloud, not a mesh", path)
    faces = np.asarray(faces)
    points = np.asarray(mesh.points)
    if points.shape[0] != n_points:
        raise ReadError(f"{what}: the stream decodes to {points.shape[0]} vertices, the "
                        f"accessors say {n_points}", path)
    if "indices" in prim:
        if faces.size != n_indices:
            raise ReadError(f"{what}: the stream decodes to {faces.size} indices, "
                            f"accessors[{prim['indices']}] says {n_indices}", path)
        idt = COMPONENT_DTYPES[doc.item("accessors", prim["indices"])["componentType"]]
        flat = faces.reshape(-1).astype(np.int64)
        if flat.size and (flat.min() < 0 or flat.max() >= n_points):
            raise ReadError(f"{what}: decoded index outside the {n_points} vertices", path)
        doc.decoded[prim["indices"]] = flat.astype(idt).reshape(-1, 1)
    by_id = {int(a["unique_id"]): a for a in mesh.attributes}
    for sem, uid in ids.items():
        index = attrs[sem]
        acc, count, ncomp, dtype = counts[index]
        att = by_id.get(uid)
        if att is None:
            raise ReadError(f"{what}.attributes.{sem}: no attribute with id {uid} in the "
                            "stream", path)
        values = np.asarray(att["data"])
        if values.ndim == 1:
            values = values.reshape(-1, 1)
        if values.shape != (count, ncomp):
            raise ReadError(f"{what}.attributes.{sem}: decodes to shape {values.shape}, "
                            f"accessors[{index}] is {count} x {acc['type']}", path)
        if values.dtype.kind != dtype.kind and not (dtype.kind == "f"):
            raise ReadError(f"{what}.attributes.{sem}: decodes to {values.dtype}, "
                            f"accessors[{index}] stores {dtype}", path)
        if dtype.kind in "iu" and values.size and (
                values.min() < np.iinfo(dtype).min or values.max() > np.iinfo(dtype).max):
            raise ReadError(f"{what}.attributes.{sem}: decoded values do not fit "
                            f"accessors[{index}]'s {dtype}", path)
        doc.decoded[index] = np.ascontiguousarray(values.astype(dtype))

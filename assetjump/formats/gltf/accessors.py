"""glTF 2.0 containers and accessors decoded with numpy, bounds-checked before allocation.

pygltflib decodes no accessors and mis-reads sparse accessors (``byteOffset`` defaults to 0
even without a bufferView), so the document is read as plain JSON and every accessor is
decoded here: all component types, normalized integers, ``byteStride``, matrix column
padding, sparse substitution and KHR_mesh_quantization (which only widens the allowed
component types; :func:`.codecs.check_attribute_types` checks them). Compressed geometry is
decoded here too, below the accessors (:mod:`.codecs`): Draco primitives when the document
is loaded, meshopt buffer views on first use. Every byte range is checked against the
buffer it lives in, and every allocation whose size comes from the file is checked against
a limit first.
"""

from __future__ import annotations

import base64
import itertools
import json
import logging
import re
import struct
import urllib.parse
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ...errors import ReadError
from .codecs import (
    DRACO,
    MESHOPT,
    check_attribute_types,
    decode_draco,
    meshopt_extension,
    meshopt_view,
)

__all__ = [
    "COMPONENT_DTYPES",
    "DEFAULT_MAX_BYTES",
    "DEFAULT_MAX_ELEMENTS",
    "TYPE_SIZES",
    "Document",
    "load_document",
]

log = logging.getLogger("assetjump.formats.gltf")

#: componentType -> little-endian numpy dtype
COMPONENT_DTYPES: dict[int, np.dtype[Any]] = {
    5120: np.dtype("<i1"),
    5121: np.dtype("<u1"),
    5122: np.dtype("<i2"),
    5123: np.dtype("<u2"),
    5125: np.dtype("<u4"),
    5126: np.dtype("<f4"),
}
#: accessor type -> number of components
TYPE_SIZES = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT2": 4, "MAT3": 9, "MAT4": 16}
_MATRIX_DIMS = {"MAT2": 2, "MAT3": 3, "MAT4": 4}
# normalized integer -> float (glTF 2.0 spec, "Animations" / KHR_mesh_quantization tables)
_NORM_DIVISORS = {5120: 127.0, 5121: 255.0, 5122: 32767.0, 5123: 65535.0, 5125: 4294967295.0}

#: Largest number of decoded scalar elements one accessor (or derived array) may need.
DEFAULT_MAX_ELEMENTS = 1 << 28
#: Largest buffer (external file or data URI) that is loaded.
DEFAULT_MAX_BYTES = 1 << 31

_GLB_MAGIC = 0x46546C67
_CHUNK_JSON = 0x4E4F534A
_CHUNK_BIN = 0x004E4942
_SCHEME = re.compile(r"^[A-Za-z][A-Za-z0-9+.\-]*:")


# required extensions that do not change vertex positions, or that the decoder implements
_GEOMETRY_NEUTRAL = frozenset({
    "KHR_mesh_quantization", "KHR_texture_transform", "KHR_materials_unlit",
    "KHR_materials_emissive_strength", "KHR_materials_ior", "KHR_materials_specular",
    "KHR_materials_transmission", "KHR_materials_volume", "KHR_materials_clearcoat",
    "KHR_materials_sheen", "KHR_materials_iridescence", "KHR_materials_anisotropy",
    "KHR_materials_dispersion", "KHR_texture_basisu", "EXT_texture_webp", "EXT_texture_avif",
    "KHR_lights_punctual", "KHR_materials_variants", DRACO, *MESHOPT,
})


def _int(value: Any, what: str, path: Path, *, minimum: int = 0, field: str | None = None
         ) -> int:
    """``value`` checked to be an integer >= ``minimum`` (not a bool); the error names
    ``what``, or ``what.field`` (joined only then: most files have no error, and the
    accessor decoder checks several fields per accessor)."""
    if type(value) is int and value >= minimum:
        return value
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        name = what if field is None else f"{what}.{field}"
        raise ReadError(f"{name}: expected an integer >= {minimum}, got {value!r}", path)
    return value


def _obj(value: Any, what: str, path: Path) -> dict[str, Any]:
    if not isinstance(value, dict):
        raise ReadError(f"{what}: expected a JSON object, got {type(value).__name__}", path)
    return value


@dataclass
class Document:
    """A parsed glTF document with lazily loaded, path-checked buffers.

    Attributes
    ----------
    path : Path
        The .gltf/.glb file.
    json : dict
        The glTF JSON.
    glb_bin : bytes or None
        The GLB binary chunk, when the file is a GLB with one.
    max_elements : int
        Allocation limit for decoded arrays, in scalar elements.
    max_bytes : int
        Size limit of one buffer.
    decoded : dict
        Accessor index -> its values, shape (count, n_components) in the accessor's
        component type, for accessors whose data was decoded from a compressed stream
        (Draco primitives) rather than read from a bufferView.
    dequantize : dict
        Accessor index -> (scale, offset (3,)) applied to its float values: quantized
        positions whose dequantization assetjump's writer put into the node transform
        (``node.extras.quantization``, taken out of the node again on load).
    """

    path: Path
    json: dict[str, Any]
    glb_bin: bytes | memoryview | None = None
    max_elements: int = DEFAULT_MAX_ELEMENTS
    max_bytes: int = DEFAULT_MAX_BYTES
    decoded: dict[int, np.ndarray] = field(default_factory=dict)
    dequantize: dict[int, tuple[float, np.ndarray]] = field(default_factory=dict)
    _buffers: dict[int, bytes | memoryview] = field(default_factory=dict)
    _views: dict[int, bytes] = field(default_factory=dict)

    # -- top-level arrays ---------------------------------------------------------------
    def array(self, key: str) -> list[Any]:
        """The top-level array ``key`` (``[]`` when absent), checked to be a list."""
        value = self.json.get(key, [])
        if not isinstance(value, list):
            raise ReadError(f"{key}: expected a JSON array", self.path)
        return value

    def item(self, key: str, index: Any) -> dict[str, Any]:
        """Element ``index`` of the top-level array ``key``, range-checked."""
        items = self.json.get(key)
        # the common case in one test: writers of many-part assets look up hundreds
        if type(items) is list and type(index) is int and 0 <= index < len(items):
            found = items[index]
            if type(found) is dict:
                return found
        items = self.array(key)
        i = _int(index, f"{key} index", self.path)
        if i >= len(items):
            raise ReadError(f"{key}[{i}] does not exist (there are {len(items)})", self.path)
        return _obj(items[i], f"{key}[{i}]", self.path)

    def check_elements(self, n: int, what: str) -> None:
        """Refuse an allocation of ``n`` scalar elements above :attr:`max_elements`."""
        if n > self.max_elements:
            raise ReadError(
                f"{what} needs {n} values, more than the limit {self.max_elements} "
                f"(raise max_elements= to read it)", self.path)

    # -- buffers ------------------------------------------------------------------------
    def buffer(self, index: int) -> bytes | memoryview:
        """Bytes of buffer ``index`` (GLB chunk, data URI or a file inside the folder)."""
        if index in self._buffers:
            return self._buffers[index]
        buf = self.item("buffers", index)
        length = _int(buf.get("byteLength"), f"buffers[{index}].byteLength", self.path,
                      minimum=1)
        uri = buf.get("uri")
        if uri is None:
            if index != 0 or self.glb_bin is None:
                raise ReadError(f"buffers[{index}] has no uri and there is no GLB binary chunk",
                                self.path)
            data = self.glb_bin
        else:
            if not isinstance(uri, str):
                raise ReadError(f"buffers[{index}].uri: expected a string", self.path)
            data = self._load_uri(uri, f"buffers[{index}]", length)
        if len(data) < length:
            raise ReadError(f"buffers[{index}]: byteLength {length} but only {len(data)} bytes "
                            "are present", self.path)
        self._buffers[index] = data
        return data

    def _load_uri(self, uri: str, what: str, length: int) -> bytes:
        if length > self.max_bytes:
            raise ReadError(f"{what}: byteLength {length} above the limit {self.max_bytes}",
                            self.path)
        if uri.startswith("data:"):
            head, sep, payload = uri.partition(",")
            if not sep:
                raise ReadError(f"{what}: malformed data URI", self.path)
            if len(payload) > 4 * (self.max_bytes // 3) + 4:
                raise ReadError(f"{what}: data URI above the size limit", self.path)
            try:
                if head.endswith(";base64"):
                    return base64.b64decode(payload, validate=True)
                return urllib.parse.unquote_to_bytes(payload)
            except ValueError as exc:
                raise ReadError(f"{what}: bad base64 in data URI ({exc})", self.path) from None
        file = resolve_uri(self.path, uri, what)
        with open(file, "rb") as fh:  # only the declared bytes: the file may be far larger
            return fh.read(length)

    # -- accessors ----------------------------------------------------------------------
    def _view(self, index: Any, what: str) -> tuple[bytes | memoryview, int, int, int | None]:
        """(buffer bytes, absolute offset, byteLength, byteStride) of a bufferView."""
        bv = self.item("bufferViews", index)
        length = _int(bv.get("byteLength"), what, self.path, minimum=1, field="byteLength")
        meshopt = meshopt_extension(bv) if "extensions" in bv else None
        if meshopt is not None:
            # the plain bytes replace the fallback buffer (which may hold nothing)
            if index not in self._views:
                self._views[index] = meshopt_view(self, index, *meshopt, length)
            data: bytes | memoryview = self._views[index]
            off = 0
        else:
            data = self.buffer(_int(bv.get("buffer"), what, self.path, field="buffer"))
            off = _int(bv.get("byteOffset", 0), what, self.path, field="byteOffset")
        if off + length > len(data):
            raise ReadError(f"{what}: bytes [{off}, {off + length}) exceed buffer "
                            f"{bv.get('buffer')} of {len(data)} bytes", self.path)
        stride = bv.get("byteStride")
        if stride is not None:
            stride = _int(stride, what, self.path, minimum=4, field="byteStride")
            if stride > 252 or stride % 4:
                raise ReadError(f"{what}.byteStride {stride} not a multiple of 4 in [4, 252]",
                                self.path)
        return data, off, length, stride

    def accessor_info(self, index: Any) -> tuple[dict[str, Any], int, int, np.dtype[Any]]:
        """(accessor JSON, count, components, dtype), validated."""
        acc, count, ncomp, dtype, _ = self._info(index)
        return acc, count, ncomp, dtype

    def _info(self, index: Any) -> tuple[dict[str, Any], int, int, np.dtype[Any],
                                         tuple[bytes | memoryview, int, int, int | None] | None]:
        """:meth:`accessor_info` plus the :meth:`_view` of its bufferView (None without
        one, or when decoded), which the check needed anyway: the decoder reuses it."""
        acc = self.item("accessors", index)
        what = f"accessors[{index}]"
        count = _int(acc.get("count"), what, self.path, minimum=1, field="count")
        ctype = acc.get("componentType")
        if not isinstance(ctype, int) or ctype not in COMPONENT_DTYPES:
            raise ReadError(f"{what}.componentType {ctype!r} is not a glTF component type",
                            self.path)
        atype = acc.get("type")
        if not isinstance(atype, str) or atype not in TYPE_SIZES:
            raise ReadError(f"{what}.type {atype!r} is not a glTF accessor type", self.path)
        ncomp = TYPE_SIZES[atype]
        self.check_elements(count * ncomp, what)
        dtype = COMPONENT_DTYPES[ctype]
        view = None
        if "bufferView" in acc and index not in self.decoded:
            # bound the count by the bytes behind it before any caller sizes arrays by it
            bv = acc["bufferView"]
            view = self._view(bv, f"bufferViews[{bv}]")
            if count * ncomp * dtype.itemsize > view[2]:
                raise ReadError(f"{what}: {count} elements need "
                                f"{count * ncomp * dtype.itemsize} bytes, bufferView {bv} has "
                                f"{view[2]}", self.path)
        return acc, count, ncomp, dtype, view

    def accessor(self, index: Any, *, as_float: bool = True, view: bool = False) -> np.ndarray:
        """Decode accessor ``index``.

        Parameters
        ----------
        index : int
        as_float : bool
            Convert to float32, applying the ``normalized`` integer mapping; otherwise
            keep the stored integer/float type (indices, joints).
        view : bool
            Allow returning a read-only strided view into the buffer instead of a copy
            (when no conversion or sparse substitution is needed), for callers that copy
            the values into an array of their own anyway.

        Returns
        -------
        ndarray, shape (count, n_components) or (count, n, n) for matrices
            Matrices are returned row-major (``m[i, row, col]``), converted from glTF's
            column-major storage. A fresh writable array.
        """
        acc, count, ncomp, dtype, view_info = self._info(index)
        what = f"accessors[{index}]"
        atype = acc["type"]
        dim = _MATRIX_DIMS.get(atype)
        item = dtype.itemsize
        if dim is not None:
            col_bytes = (dim * item + 3) // 4 * 4  # columns are 4-byte aligned
            elem = col_bytes * dim
        else:
            col_bytes = ncomp * item
            elem = ncomp * item
        if index in self.decoded:
            out = self.decoded[index].reshape(
                (count, dim, dim) if dim is not None else (count, -1)).copy()
        elif "bufferView" in acc:
            assert view_info is not None  # _info read it: not decoded, has a bufferView
            data, view_off, view_len, stride = view_info
            off = _int(acc.get("byteOffset", 0), what, self.path, field="byteOffset")
            if off % item:
                raise ReadError(f"{what}.byteOffset {off} not a multiple of the component "
                                f"size {item}", self.path)
            if stride is not None and stride < elem:
                raise ReadError(f"{what}: byteStride {stride} of bufferView "
                                f"{acc['bufferView']} is smaller than the {elem}-byte element",
                                self.path)
            step = stride or elem
            need = off + step * (count - 1) + elem
            if need > view_len:
                raise ReadError(f"{what}: {count} elements need {need} bytes, bufferView "
                                f"{acc['bufferView']} has {view_len}", self.path)
            if dim is not None:
                raw = np.ndarray((count, dim, dim), dtype, data, view_off + off,
                                 (step, col_bytes, item))
            else:
                raw = np.ndarray((count, ncomp), dtype, data, view_off + off, (step, item))
            if view and dim is None and "sparse" not in acc and (
                    not as_float or dtype == np.float32):
                return raw
            out = np.array(raw)  # owns its memory, C order
        else:
            out = np.zeros((count, dim, dim) if dim else (count, ncomp), dtype)
        if "sparse" in acc and index not in self.decoded:
            self._apply_sparse(acc["sparse"], out, count, ncomp, dtype, what)
        if dim is not None:
            out = np.ascontiguousarray(out.transpose(0, 2, 1))  # column-major -> row-major
        if not as_float:
            return out
        if acc.get("normalized") is True and acc["componentType"] in _NORM_DIVISORS:
            f = out.astype(np.float32) / np.float32(_NORM_DIVISORS[acc["componentType"]])
            f = np.maximum(f, np.float32(-1.0)) if dtype.kind == "i" else f
        else:
            f = out.astype(np.float32, copy=False)
        ext_q = acc.get("extras", {}).get("quantization") if isinstance(
            acc.get("extras"), dict) else None
        if isinstance(ext_q, dict) and isinstance(ext_q.get("scale"), (int, float)):
            # assetjump's own int16 data (velocity basis, normal mean): value * scale
            f = (f.astype(np.float64) * float(ext_q["scale"])).astype(np.float32)
        if index in self.dequantize:
            s, o = self.dequantize[index]
            f = (f.astype(np.float64) * s + o).astype(np.float32)
        return f

    def accessor_run(self, indices: list[Any]) -> np.ndarray | None:
        """Accessors ``indices`` as one read-only ``(k, count, n_components)`` float32 view
        of their bufferView, or None when they are not such a run.

        A run: plain float32 vectors (no sparse, normalised, quantization extras or
        dequantization), one bufferView, one count and type, byte offsets stepping by one
        positive constant (a writer's morph targets, back to back). The first and the
        last are checked as :meth:`accessor` checks them, which bounds every one between;
        one call instead of ``k`` (a part's targets cost ~6 us each to decode singly).
        """
        if len(indices) < 2:
            return None
        items = self.json.get("accessors")
        if type(items) is not list:
            return None
        first: dict[str, Any] | None = None
        first_key: tuple[Any, ...] = ()
        offsets = []
        for index in indices:
            if type(index) is not int or not 0 <= index < len(items) or \
                    index in self.decoded or index in self.dequantize:
                return None
            acc = items[index]
            if type(acc) is not dict or "sparse" in acc or acc.get("normalized") or \
                    "extras" in acc:
                return None
            # the fields :meth:`_info` checks, as the same JSON types (5126.0 == 5126)
            key = (acc.get("componentType"), acc.get("bufferView"), acc.get("count"),
                   acc.get("type"))
            if tuple(map(type, key)) != (int, int, int, str) or key[0] != 5126:
                return None
            if first is None:
                first, first_key = acc, key
            elif key != first_key:
                return None
            offsets.append(acc.get("byteOffset", 0))
        assert first is not None
        if not all(type(o) is int for o in offsets):
            return None
        step = offsets[1] - offsets[0]
        # a positive step of whole floats: every offset between the first and the last
        # (both checked below) is then in range and aligned
        if step <= 0 or step % 4 or any(b - a != step for a, b in itertools.pairwise(offsets)):
            return None
        if first.get("type") not in ("SCALAR", "VEC2", "VEC3", "VEC4"):
            return None
        head = self.accessor(indices[0], view=True)  # the checks of the first and last
        self.accessor(indices[-1], view=True)
        data, view_off, _, _ = self._view(first["bufferView"], "")
        # numpy refuses a view reaching past ``data``; the last accessor's checks keep it
        # inside its bufferView
        out = np.ndarray((len(indices), *head.shape), COMPONENT_DTYPES[5126], data,
                         view_off + offsets[0], (step, *head.strides))
        out.flags.writeable = False
        return out

    def _apply_sparse(self, sparse: Any, out: np.ndarray, count: int, ncomp: int,
                      dtype: np.dtype[Any], what: str) -> None:
        sp = _obj(sparse, f"{what}.sparse", self.path)
        n = _int(sp.get("count"), f"{what}.sparse.count", self.path, minimum=1)
        if n > count:
            raise ReadError(f"{what}.sparse.count {n} exceeds the accessor count {count}",
                            self.path)
        ind = _obj(sp.get("indices"), f"{what}.sparse.indices", self.path)
        val = _obj(sp.get("values"), f"{what}.sparse.values", self.path)
        ictype = ind.get("componentType")
        if ictype not in (5121, 5123, 5125):
            raise ReadError(f"{what}.sparse.indices.componentType {ictype!r} is not an "
                            "unsigned integer type", self.path)
        idt = COMPONENT_DTYPES[ictype]
        indices = self._sparse_part(ind, idt, n, 1, f"{what}.sparse.indices").ravel()
        values = self._sparse_part(val, dtype, n, ncomp, f"{what}.sparse.values")
        if indices.size and int(indices.max()) >= count:
            raise ReadError(f"{what}.sparse.indices: index {int(indices.max())} >= count "
                            f"{count}", self.path)
        if indices.size > 1 and not (np.diff(indices.astype(np.int64)) > 0).all():
            raise ReadError(f"{what}.sparse.indices: not strictly increasing", self.path)
        # matrices are still in storage (column-major) order here, like the packed values
        out.reshape(count, ncomp)[indices.astype(np.int64)] = values

    def _sparse_part(self, part: dict[str, Any], dtype: np.dtype[Any], n: int, ncomp: int,
                     what: str) -> np.ndarray:
        data, view_off, view_len, _ = self._view(part.get("bufferView"), f"{what}.bufferView")
        off = _int(part.get("byteOffset", 0), f"{what}.byteOffset", self.path)
        need = off + n * ncomp * dtype.itemsize
        if need > view_len:
            raise ReadError(f"{what}: needs {need} bytes, bufferView has {view_len}", self.path)
        return np.frombuffer(data, dtype, n * ncomp, view_off + off).reshape(n, ncomp)


def resolve_uri(path: Path, uri: str, what: str) -> Path:
    """Resolve a relative URI against the asset folder; refuse anything outside it.

    Refused: URL schemes (other than ``data:``, handled by the caller), absolute paths,
    and paths that leave the folder (``..`` or symlinks), checked after resolution.
    """
    if _SCHEME.match(uri) or uri.startswith(("/", "\\")) or "\\" in uri:
        raise ReadError(f"{what}: uri {uri!r} is not a relative path inside the asset folder",
                        path)
    rel = urllib.parse.unquote(uri)
    if "\x00" in rel or Path(rel).is_absolute():
        raise ReadError(f"{what}: uri {uri!r} is not a relative path inside the asset folder",
                        path)
    folder = path.parent.resolve()
    target = (folder / rel).resolve()
    if not target.is_relative_to(folder):
        raise ReadError(f"{what}: uri {uri!r} leaves the asset folder", path)
    if not target.is_file():
        raise ReadError(f"{what}: referenced file {uri!r} not found", path)
    return target


def check_image_uris(doc: Document) -> None:
    """Apply the buffer URI rules to image URIs (images are never opened)."""
    for i, img in enumerate(doc.array("images")):
        uri = img.get("uri") if isinstance(img, dict) else None
        if isinstance(uri, str) and not uri.startswith("data:"):
            if _SCHEME.match(uri) or uri.startswith(("/", "\\")) or "\\" in uri:
                raise ReadError(f"images[{i}]: uri {uri!r} is not a relative path inside the "
                                "asset folder", doc.path)
            folder = doc.path.parent.resolve()
            if not (folder / urllib.parse.unquote(uri)).resolve().is_relative_to(folder):
                raise ReadError(f"images[{i}]: uri {uri!r} leaves the asset folder", doc.path)


def load_document(path: Path, *, max_elements: int = DEFAULT_MAX_ELEMENTS,
                  max_bytes: int = DEFAULT_MAX_BYTES) -> Document:
    """Parse a .gltf or .glb file (buffers are loaded on first use).

    Draco-compressed primitives are decoded here (their accessors then read like any
    other); meshopt buffer views are decoded when first read.

    Raises
    ------
    ReadError
        Malformed container or JSON, unsupported version, compressed geometry that does
        not decode, attribute types that neither glTF nor KHR_mesh_quantization allow.
    """
    path = Path(path)
    size = path.stat().st_size
    if size > max_bytes:
        raise ReadError(f"file is {size} bytes, above the limit {max_bytes}", path)
    raw = path.read_bytes()
    glb_bin: memoryview | None = None
    if raw[:4] == b"glTF":
        text, glb_bin = _split_glb(raw, path)
    else:
        text = raw
    try:
        doc_json = json.loads(bytes(text).decode("utf-8"))  # glTF JSON is UTF-8 only
    except (UnicodeDecodeError, json.JSONDecodeError, RecursionError) as exc:
        raise ReadError(f"not glTF JSON ({type(exc).__name__}: {exc})", path) from None
    if not isinstance(doc_json, dict):
        raise ReadError("not glTF JSON (top level is not an object)", path)
    asset = doc_json.get("asset")
    version = asset.get("version") if isinstance(asset, dict) else None
    if not isinstance(version, str) or not version.startswith("2."):
        raise ReadError(f"unsupported glTF version {version!r} (need 2.x)", path)
    required = doc_json.get("extensionsRequired", [])
    if isinstance(required, list):
        for name in required:
            if name not in _GEOMETRY_NEUTRAL:
                log.warning("%s: required extension %s is not implemented; geometry may "
                            "differ from what a viewer supporting it shows", path, name)
    doc = Document(path, doc_json, glb_bin, max_elements=max_elements, max_bytes=max_bytes)
    check_image_uris(doc)
    check_attribute_types(doc)
    decode_draco(doc)
    _dequantized_nodes(doc)
    return doc


def _dequantized_nodes(doc: Document) -> None:
    """Move the position dequantization of assetjump's quantized files back into accessors.

    A node marked ``extras.quantization`` (written by :mod:`.compress`) has the transform
    ``node * translate(offset) * scale(scale)``; its mesh's positions (and, scaled only,
    its morph target positions) are given back in mesh space and the node its own
    transform, so every reader sees the geometry it would see in the uncompressed file.
    """
    from .compress import pop_dequantization

    nodes = doc.array("nodes")
    users: dict[Any, int] = {}
    for nd in nodes:
        if isinstance(nd, dict) and isinstance(nd.get("mesh"), int):
            users[nd["mesh"]] = users.get(nd["mesh"], 0) + 1
    for ni, nd in enumerate(nodes):
        if not isinstance(nd, dict) or not isinstance(nd.get("mesh"), int) or \
                users.get(nd["mesh"]) != 1:
            continue
        extras = nd.get("extras")
        if not isinstance(extras, dict) or "quantization" not in extras:
            continue
        mesh = doc.item("meshes", nd["mesh"])
        rec = pop_dequantization(nd)
        if rec is None:
            raise ReadError(f"nodes[{ni}].extras.quantization: expected a positive scale and "
                            "a 3-vector offset", doc.path)
        s, o = rec
        for prim in mesh.get("primitives", []) if isinstance(mesh.get("primitives"),
                                                             list) else []:
            if not isinstance(prim, dict):
                continue  # the scene reader refuses it
            attrs = prim.get("attributes")
            if isinstance(attrs, dict) and isinstance(attrs.get("POSITION"), int):
                doc.dequantize[attrs["POSITION"]] = (s, o)
            for tgt in prim.get("targets", []) if isinstance(prim.get("targets"), list) else []:
                if isinstance(tgt, dict) and isinstance(tgt.get("POSITION"), int):
                    doc.dequantize[tgt["POSITION"]] = (s, np.zeros(3))


def _split_glb(raw: bytes, path: Path) -> tuple[bytes, memoryview | None]:
    if len(raw) < 20:
        raise ReadError("truncated GLB header", path)
    magic, version, length = struct.unpack_from("<III", raw, 0)
    if magic != _GLB_MAGIC or version != 2:
        raise ReadError(f"unsupported GLB container version {version}", path)
    if length > len(raw) or length < 20:
        raise ReadError(f"GLB header claims {length} bytes, file has {len(raw)}", path)
    pos = 12
    text: bytes | None = None
    binary: memoryview | None = None
    while pos + 8 <= length:
        clen, ctype = struct.unpack_from("<II", raw, pos)
        start, end = pos + 8, pos + 8 + clen
        if end > length:
            raise ReadError(f"GLB chunk at byte {pos} claims {clen} bytes past the end", path)
        if text is None:
            if ctype != _CHUNK_JSON:
                raise ReadError("GLB: the first chunk is not JSON", path)
            text = raw[start:end]
        elif ctype == _CHUNK_BIN and binary is None:
            binary = memoryview(raw)[start:end]  # no copy of what may be most of the file
        pos = end + (-clen % 4)
    if text is None:
        raise ReadError("GLB has no JSON chunk", path)
    return text, binary

"""Deterministic glTF 2.0 writer: one buffer, 4-byte aligned views, GLB or embedded .gltf.

The JSON is written here rather than through pygltflib's dataclasses because pygltflib
drops empty values inside ``extras`` on save (an empty loop table would vanish), replaces
``asset`` unless told otherwise, and is very slow turning data URIs into GLB. Output is a
pure function of the input arrays and the document, so identical input gives identical
bytes.
"""

from __future__ import annotations

import base64
import json
import math
import os
import struct
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["ARRAY_BUFFER", "ELEMENT_ARRAY_BUFFER", "Builder", "Carrier", "f32_json", "f32_list",
           "unit_vectors"]

ARRAY_BUFFER = 34962
ELEMENT_ARRAY_BUFFER = 34963
_CTYPES = {np.dtype("<f4"): 5126, np.dtype("<u4"): 5125, np.dtype("<u2"): 5123,
           np.dtype("<u1"): 5121, np.dtype("<i2"): 5122, np.dtype("<i1"): 5120}
_TYPES = {1: "SCALAR", 2: "VEC2", 3: "VEC3", 4: "VEC4", 16: "MAT4"}


def f32_list(a: np.ndarray) -> list[float]:
    """Float32 values as the shortest decimal strings that round-trip (JSON-exact)."""
    return [float(repr_) for repr_ in np.asarray(a, np.float32).ravel().astype(str)]


def f32_json(a: np.ndarray) -> list[float]:
    """Float32 values as 9-significant-digit decimals, which round-trip to the same float32.

    Ten times faster than :func:`f32_list` (numpy's shortest float32 decimals take ~4 us a
    number) and shorter in JSON than the exact doubles; for the many accessor bounds of
    assets with many parts. Each value is exactly ``float(f"{v:.9g}")``: arrays of more
    than a few dozen values are rounded arithmetically (:func:`_round9`), the rest, and
    any value that arithmetic cannot decide, through the string.
    """
    v = np.asarray(a, np.float32).astype(np.float64).ravel()
    if v.size < _ROUND9_MIN:
        return [float(f"{x:.9g}") for x in v.tolist()]
    return _round9(v).tolist()


#: Below this many values the per-call numpy overhead of :func:`_round9` costs more than
#: formatting each value.
_ROUND9_MIN = 64
_POW10 = 10.0 ** np.arange(23)  # exact doubles


def _round9(v: np.ndarray) -> np.ndarray:
    """``float(f"{x:.9g}")`` of every x in float64 ``v`` (n,), vectorised.

    With ``e = floor(log10 |x|)`` and ``k = 8 - e``, the 9-digit decimal is
    ``m * 10**-k`` for the integer ``m = round(|x| * 10**k)`` in [1e8, 1e9]. For
    ``|k| <= 22`` the power of ten is an exact double, so ``m / 10**k`` (or
    ``m * 10**-k``) is one correctly rounded operation on exact operands: the double the
    decimal string parses to. The product ``|x| * 10**k`` is off by at most half an ulp
    (about 1e-7 at 1e9), so ``m`` is certain unless the product is within 1e-6 of a
    half; such values, a wrong ``e`` (``m`` outside [1e8, 1e9]) and values outside
    1e-14..1e30 go through the string. Zeros, infinities and NaN are kept.
    """
    out = v.copy()
    av = np.abs(v)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        k = 8 - np.floor(np.log10(av))
        ok = np.isfinite(k) & (np.abs(k) <= 22)
        kk = np.where(ok, k, 0).astype(np.int64)
        p = _POW10[np.abs(kk)]
        down = kk < 0
        r = np.where(down, av / p, av * p)
        m = np.rint(r)
        ok &= (m >= 1e8) & (m <= 1e9) & (np.abs(r - np.floor(r) - 0.5) > 1e-6)
        out[ok] = np.copysign(np.where(down, m * p, m / p), v)[ok]
    for i in np.flatnonzero(~ok & (v != 0) & np.isfinite(v)).tolist():
        out[i] = float(f"{out[i]:.9g}")
    out[np.isnan(v)] = np.nan  # the string path's NaN has no sign
    return out


def unit_vectors(v: np.ndarray, dtype: Any = np.float32) -> np.ndarray:
    """Rows of ``v`` (..., 3) scaled to unit length in ``dtype``; a zero row becomes
    (0, 0, 1) (glTF normals must be unit vectors)."""
    v = np.asarray(v, np.float64)
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    ok = n > 1e-12
    return np.where(ok, v / np.where(ok, n, 1.0), np.array([0.0, 0.0, 1.0])).astype(dtype)


class Builder:
    """Collects buffer views and accessors for one single-buffer document.

    Parameters
    ----------
    doc : dict
        The glTF JSON being built; ``bufferViews``, ``accessors`` and ``buffers`` are
        managed here.
    """

    def __init__(self, doc: dict[str, Any]) -> None:
        self.doc = doc
        self._chunks: list[bytes | memoryview] = []
        self._size = 0
        #: buffers after the one holding the data (meshopt's fallback buffer)
        self.extra_buffers: list[dict[str, Any]] = []
        doc.setdefault("bufferViews", [])
        doc.setdefault("accessors", [])

    def view(self, data: bytes | memoryview, target: int | None = None,
             stride: int | None = None) -> int:
        """Append ``data`` (bytes, or a byte memoryview kept as it is) as a new bufferView
        (4-byte aligned); returns its index."""
        pad = -self._size % 4
        if pad:
            self._chunks.append(b"\0" * pad)
            self._size += pad
        bv: dict[str, Any] = {"buffer": 0, "byteOffset": self._size, "byteLength": len(data)}
        if stride is not None:
            bv["byteStride"] = stride
        if target is not None:
            bv["target"] = target
        self._chunks.append(data)
        self._size += len(data)
        self.doc["bufferViews"].append(bv)
        return len(self.doc["bufferViews"]) - 1

    def accessor(self, array: np.ndarray, *, target: int | None = None, minmax: bool = False,
                 name: str | None = None,
                 bounds: tuple[list[Any], list[Any]] | None = None) -> int:
        """Store ``array`` (shape (count,) or (count, k); k in 1..4 or 16) as an accessor.

        ``minmax`` computes the accessor's min/max; ``bounds`` gives them precomputed (one
        reduction over many accessors is far cheaper than one per accessor).
        """
        a = np.ascontiguousarray(array)
        if a.dtype.byteorder == ">":
            a = a.astype(a.dtype.newbyteorder("<"))
        count = a.shape[0]
        k = 1 if a.ndim == 1 else math.prod(a.shape[1:])
        flat = a.reshape(count, k)
        bv = self.view(flat.tobytes(), target)
        acc: dict[str, Any] = {"bufferView": bv, "componentType": _CTYPES[a.dtype],
                               "count": int(count), "type": _TYPES[k]}
        if bounds is not None:
            acc["min"], acc["max"] = bounds
        elif minmax:
            acc["min"], acc["max"] = self.bounds(flat)
        if name:
            acc["name"] = name
        self.doc["accessors"].append(acc)
        return len(self.doc["accessors"]) - 1

    def vec3_block(self, block: np.ndarray,
                   bounds: Sequence[tuple[list[Any], list[Any]] | None]) -> list[int]:
        """Store float32 ``block`` (k, n, 3) as k VEC3 vertex accessors in one bufferView.

        One view (byteStride 12) for many attributes of the same vertices keeps the JSON
        of assets with many small parts short. ``bounds[i]``: min/max of accessor i, or
        None for none (missing trailing entries are None). A C-contiguous float32
        ``block`` is kept as the view's bytes, not copied: it must not change afterwards.
        """
        a = np.ascontiguousarray(block, dtype="<f4")
        k, n = a.shape[0], int(a.shape[1])
        bv = self.view(a.reshape(-1).data.cast("B"), ARRAY_BUFFER, stride=12)
        accessors = self.doc["accessors"]
        first = len(accessors)
        for i in range(k):
            acc: dict[str, Any] = {"bufferView": bv, "byteOffset": 12 * n * i,
                                   "componentType": 5126, "count": n, "type": "VEC3"}
            span = bounds[i] if i < len(bounds) else None
            if span is not None:
                acc["min"], acc["max"] = span
            accessors.append(acc)
        return list(range(first, first + k))

    @staticmethod
    def bounds(flat: np.ndarray) -> tuple[list[Any], list[Any]]:
        lo, hi = flat.min(axis=0), flat.max(axis=0)
        if flat.dtype.kind == "f":
            return f32_list(lo), f32_list(hi)
        return [int(x) for x in lo], [int(x) for x in hi]

    def sparse_accessor(self, count: int, k: int, indices: np.ndarray, values: np.ndarray,
                        *, minmax: bool = False) -> int:
        """A float32 accessor of zeros with ``values`` (n, k) substituted at ``indices``."""
        idx = np.ascontiguousarray(indices, dtype=np.uint32)
        vals = np.ascontiguousarray(values, dtype=np.float32).reshape(-1, k)
        acc: dict[str, Any] = {
            "componentType": 5126, "count": int(count), "type": _TYPES[k],
            "sparse": {"count": int(idx.size),
                       "indices": {"bufferView": self.view(idx.tobytes()), "componentType": 5125},
                       "values": {"bufferView": self.view(vals.tobytes())}},
        }
        if minmax:
            lo = np.minimum(vals.min(axis=0), 0) if idx.size < count else vals.min(axis=0)
            hi = np.maximum(vals.max(axis=0), 0) if idx.size < count else vals.max(axis=0)
            acc["min"], acc["max"] = f32_list(lo), f32_list(hi)
        self.doc["accessors"].append(acc)
        return len(self.doc["accessors"]) - 1

    def blob(self) -> bytes:
        """The buffer so far (its views and accessors are in :attr:`doc`), 4-byte padded."""
        pad = -self._size % 4
        return b"".join(self._chunks) + b"\0" * pad

    def write(self, path: Path, *, binary: bool) -> None:
        """Write a GLB (``binary``) or a .gltf with the buffer embedded as a data URI."""
        size = self._size + (-self._size % 4)  # the blob's length, 4-byte padded
        if size:
            buf: dict[str, Any] = {"byteLength": size}
            if not binary:
                buf["uri"] = "data:application/octet-stream;base64," + \
                    base64.b64encode(self.blob()).decode("ascii")
            self.doc["buffers"] = [buf, *self.extra_buffers]
        else:
            self.doc.pop("bufferViews", None)
            self.doc.pop("accessors", None)
        if not binary:
            text = json.dumps(self.doc, indent=1, allow_nan=False, ensure_ascii=False)
            path.write_text(text + "\n", encoding="utf-8")
            return
        js = json.dumps(self.doc, separators=(",", ":"), allow_nan=False,
                        ensure_ascii=False).encode("utf-8")
        js += b" " * (-len(js) % 4)
        total = 12 + 8 + len(js) + (8 + size if size else 0)
        with open(path, "wb") as fh:
            fh.write(struct.pack("<III", 0x46546C67, 2, total))
            fh.write(struct.pack("<II", len(js), 0x4E4F534A))
            fh.write(js)
            if size:
                fh.write(struct.pack("<II", size, 0x004E4942))
                # the chunks as they are: joining them first costs a copy of the whole
                # buffer in fresh pages (page faults), several ms on assets of many parts
                _write_all(fh, [*self._chunks, b"\0" * (size - self._size)])


def _write_all(fh: Any, chunks: list[bytes | memoryview]) -> None:
    """Write ``chunks`` to the binary file ``fh`` in order, few system calls for many.

    ``os.writev`` takes up to ``IOV_MAX`` chunks a call (one ``write`` a chunk costs
    about 15 us each on ext4, a millisecond on assets of many parts); it may write less
    than asked, so the rest is written again. Where there is no ``writev``, chunk by chunk.
    """
    if not hasattr(os, "writev"):
        for chunk in chunks:
            fh.write(chunk)
        return
    fh.flush()
    fd = fh.fileno()
    pending = [m for m in (memoryview(c).cast("B") for c in chunks) if m.nbytes]
    first = 0
    while first < len(pending):
        done = os.writev(fd, pending[first:first + _IOV_MAX])
        while first < len(pending) and done >= pending[first].nbytes:
            done -= pending[first].nbytes
            first += 1
        if done:
            pending[first] = pending[first][done:]


_IOV_MAX = os.sysconf("SC_IOV_MAX") if hasattr(os, "sysconf") and \
    "SC_IOV_MAX" in os.sysconf_names else 16


class Carrier:
    """Copies accessors and buffer views of a source document into a :class:`Builder`.

    Each source view or accessor is copied once (byte for byte, so quantized, sparse or
    strided data stay as they were); later requests return the first copy's index.

    Parameters
    ----------
    builder : Builder
        The document being written.
    source : Document
        The parsed source glTF (see :mod:`.accessors`).
    """

    def __init__(self, builder: Builder, source: Any) -> None:
        self.b = builder
        self.src = source
        self._views: dict[int, int] = {}
        self._accessors: dict[int, int] = {}

    def view(self, index: int) -> int:
        """New index of the source bufferView ``index`` (copied on first use)."""
        if index in self._views:
            return self._views[index]
        data, off, length, stride = self.src._view(index, f"bufferViews[{index}]")
        bv = self.src.item("bufferViews", index)
        new = self.b.view(bytes(data[off:off + length]), bv.get("target"), stride)
        for key in ("name", "extras"):
            if key in bv:
                self.b.doc["bufferViews"][new][key] = bv[key]
        self._views[index] = new
        return new

    def accessor(self, index: int) -> int:
        """New index of the source accessor ``index`` (copied on first use)."""
        if index in self._accessors:
            return self._accessors[index]
        if index in self.src.decoded or index in self.src.dequantize:
            new = self._store_decoded(index)
            self._accessors[index] = new
            return new
        # a shallow copy: only bufferView indices change (min/max lists are never mutated)
        acc = dict(self.src.item("accessors", index))
        if "bufferView" in acc:
            acc["bufferView"] = self.view(acc["bufferView"])
        sparse = acc.get("sparse")
        if isinstance(sparse, dict):
            acc["sparse"] = sparse = dict(sparse)
            for key in ("indices", "values"):
                if isinstance(sparse.get(key), dict) and "bufferView" in sparse[key]:
                    sparse[key] = {**sparse[key],
                                   "bufferView": self.view(sparse[key]["bufferView"])}
        self.b.doc["accessors"].append(acc)
        new = len(self.b.doc["accessors"]) - 1
        self._accessors[index] = new
        return new

    def _store_decoded(self, index: int) -> int:
        # loading rewrote what these bytes mean (Draco data decoded into memory; quantized
        # positions whose dequantization sat on a node transform that was taken off), so
        # the file's bytes would be wrong here: store the values the document now means
        src = self.src.item("accessors", index)
        indices = src.get("type") == "SCALAR"  # Draco's only scalar accessor
        values = self.src.accessor(index, as_float=False)
        as_float = index in self.src.dequantize or (
            not indices and values.dtype.itemsize * values.shape[1] % 4 != 0)
        if as_float:  # a vertex element must fill whole 4-byte words
            values = self.src.accessor(index)
        new = self.b.accessor(values, target=ELEMENT_ARRAY_BUFFER if indices else ARRAY_BUFFER,
                              minmax="min" in src or as_float, name=src.get("name"))
        if src.get("normalized") is True and not as_float:
            self.b.doc["accessors"][new]["normalized"] = True
        return new

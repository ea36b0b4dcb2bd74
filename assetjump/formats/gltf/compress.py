"""Compact glTF out: KHR_mesh_quantization and EXT_meshopt_compression as a document transform.

:func:`compress_builder` writes a document built by the writers (in memory, one write):

``"quantize"`` (KHR_mesh_quantization)
    - Base positions: normalized int16 around the bounding-box centre; the uniform
      dequantization scale ``S`` and offset ``o`` go into the mesh node's transform (so
      engines draw the same thing) and are recorded in ``node.extras.quantization`` so that
      :mod:`.accessors` hands readers the mesh-space floats again. Nodes that are skinned,
      have children, are TRS-animated or share their mesh keep float positions.
    - Morph target position deltas: normalized int16 with **per-target precision**: target
      ``k`` is stored as ``T_k / (S a_k)`` with ``a_k = max|T_k| / S`` (<= 1: ``S`` covers
      the largest target), so a small target uses the whole int16 range instead of being
      rounded away by a mesh-wide scale. ``a_k`` is folded into the target's weights
      (animation keys, ``mesh.weights``, ``node.weights`` and, for assetjump analyses and
      sequences, ``extras.assetjump.weightRemap.scale``).
    - Normals: normalized int8; normal deltas: normalized int8 of ``dN_k / a_k``, where
      ``a_k`` also covers ``max|dN_k|`` (it then exceeds 1: see :func:`_group_factor`);
      texture coordinates inside [0, 1]: normalized uint16. The shaded normals' angle
      error is measured on every key and reported (``maxNormalError``).
    - Weights animation keys inside [0, 1]: normalized uint16; beyond (``a_k > 1``):
      float32.
    - Integer positions, normals and their morph deltas are sparse accessors substituting
      every vertex (packed values, one shared 0..n-1 index view per vertex count): vertex
      rows would be padded to 4 bytes.
    - assetjump's own data: the velocity basis (and mean normals, when an analysis has no
      normal deltas to derive them from) as normalized int8, the normal delta scale as
      int16, each with a scale in ``accessor.extras.quantization``;
      the analysis arrays of :data:`.extras.BINARY` (weights, jump map, loop table) are
      never quantized.
``"meshopt"``
    The quantized document (dense vertex streams; those of one row format share a view)
    with every geometry and animation buffer view compressed by meshoptimizer's codecs
    (EXT_meshopt_compression): vertex streams in ATTRIBUTES mode (normals with the
    OCTAHEDRAL filter), triangle indices in TRIANGLES mode, animation and other data as
    ATTRIBUTES rows of whole elements (the analysis weights: one frame per row). The node
    scale is coarsened in half-bit steps as far as the error bound allows. Images stay as
    they are. The uncompressed bytes live in a fallback buffer with no data, so the
    extension is required.

The reconstruction error the quantization adds is measured on every weight key of every
quantized mesh (and bounded for any influences in [0, 1]) and reported; it must stay
within ``max_error`` (default 0.1 %) of the mesh's bounding-box diagonal.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from ...errors import WriteError
from .accessors import COMPONENT_DTYPES, TYPE_SIZES, Document
from .build import ARRAY_BUFFER, Builder, unit_vectors
from .extras import BINARY, analysis_node
from .skin import quat_to_matrix

__all__ = ["MODES", "compress_builder", "octahedral_encode"]

MODES = ("none", "quantize", "meshopt")
#: default bound on the added reconstruction error, as a fraction of the bbox diagonal
MAX_ERROR = 1e-3
_QUANT = "KHR_mesh_quantization"
_MESHOPT = "EXT_meshopt_compression"
_I16, _I8, _U16 = 32767.0, 127.0, 65535.0


def _q(values: np.ndarray, dtype: Any, scale: float, width: int) -> np.ndarray:
    """``values`` in [-1, 1] (or [0, 1]) as normalized integers of ``dtype``.

    Parameters
    ----------
    values : ndarray, shape (n, k), float
    dtype : numpy integer type
    scale : float
        The type's normalized maximum (127, 32767, 65535).
    width : int
        Row length >= k; the padding (4-byte aligned vertex rows) is zero.

    Returns
    -------
    ndarray, shape (n, width), ``dtype``
    """
    q = np.clip(np.rint(values * scale), -scale if np.dtype(dtype).kind == "i" else 0, scale)
    out = np.zeros((values.shape[0], width), dtype)
    out[:, :values.shape[1]] = q.astype(dtype)
    return out


class _Packer(Builder):
    """A Builder that can also append bytes that are not a bufferView (meshopt streams)."""

    def append(self, data: bytes) -> int:
        """Append ``data`` 4-byte aligned to the buffer; returns its byte offset."""
        pad = -self._size % 4
        if pad:
            self._chunks.append(b"\0" * pad)
            self._size += pad
        off = self._size
        self._chunks.append(data)
        self._size += len(data)
        return off


class _Stream:
    """A rewritten accessor: stored rows, accessor JSON fields, meshopt hints."""

    def __init__(self, rows: np.ndarray, ncomp: int, *, normalized: bool, target: int | None,
                 minmax: bool, filt: str = "NONE") -> None:
        self.rows = np.ascontiguousarray(rows)
        self.ncomp = ncomp
        self.normalized = normalized
        self.target = target
        self.minmax = minmax
        self.filter = filt
        self.sparse = False
        #: element sizes in bytes whose multiples of 4 are tried as meshopt row strides
        self.elems: tuple[int, ...] = (self.rows.dtype.itemsize * ncomp,)


_CTYPE = {np.dtype("<i1"): 5120, np.dtype("<u1"): 5121, np.dtype("<i2"): 5122,
          np.dtype("<u2"): 5123, np.dtype("<f4"): 5126}
_ATYPE = {1: "SCALAR", 2: "VEC2", 3: "VEC3", 4: "VEC4"}


def octahedral_encode(normals: np.ndarray) -> np.ndarray:
    """Unit vectors as meshopt's OCTAHEDRAL filter stores them in 8 bits.

    Parameters
    ----------
    normals : ndarray, shape (n, 3)

    Returns
    -------
    ndarray, shape (n, 4), int8
        ``(u, v, 127, 0)`` rows that ``meshopt_decodeFilterOct`` turns back into
        ``127 * normal``.
    """
    n = np.asarray(normals, np.float64)
    l1 = np.abs(n).sum(axis=1, keepdims=True)
    n = np.where(l1 > 0, n / np.where(l1 > 0, l1, 1.0), 0.0)
    x, y, z = n[:, 0], n[:, 1], n[:, 2]
    u = np.where(z >= 0, x, (1 - np.abs(y)) * np.where(x >= 0, 1.0, -1.0))
    v = np.where(z >= 0, y, (1 - np.abs(x)) * np.where(y >= 0, 1.0, -1.0))
    out = np.zeros((n.shape[0], 4), np.int8)
    out[:, 0] = np.rint(u * _I8).astype(np.int8)
    out[:, 1] = np.rint(v * _I8).astype(np.int8)
    out[:, 2] = 127
    return out


def _node_ok(doc: Document, ni: int, node: dict[str, Any], users: dict[int, int]) -> bool:
    """Whether node ``ni`` can take its mesh's dequantization transform."""
    if "skin" in node or node.get("children") or users.get(node["mesh"], 0) != 1:
        return False
    for anim in doc.array("animations"):
        for ch in anim.get("channels", []):
            tgt = ch.get("target", {})
            if tgt.get("node") == ni and tgt.get("path") in ("translation", "rotation",
                                                            "scale"):
                return False
    return True


def _quat_rotate(q: list[float], v: np.ndarray) -> np.ndarray:
    return np.asarray(quat_to_matrix(np.asarray(q, np.float64)) @ v)


def _push_dequantization(node: dict[str, Any], scale: float, offset: np.ndarray) -> None:
    """node transform := node transform * translate(offset) * scale(scale)."""
    if "matrix" in node:
        m = np.asarray(node["matrix"], np.float64).reshape(4, 4).T  # column-major
        d = np.diag([scale, scale, scale, 1.0])
        d[:3, 3] = offset
        node["matrix"] = [float(x) for x in (m @ d).T.ravel()]
    else:
        s = np.asarray(node.get("scale", [1.0, 1.0, 1.0]), np.float64)
        t = np.asarray(node.get("translation", [0.0, 0.0, 0.0]), np.float64)
        t = t + _quat_rotate(node.get("rotation", [0.0, 0.0, 0.0, 1.0]), s * offset)
        node["translation"] = [float(x) for x in t]
        node["scale"] = [float(x) for x in s * scale]
    extras = node.setdefault("extras", {})
    extras["quantization"] = {"scale": float(scale), "offset": [float(x) for x in offset]}


def pop_dequantization(node: dict[str, Any]) -> tuple[float, np.ndarray] | None:
    """Undo :func:`_push_dequantization` on a node read from a file; (S, o) or None.

    The marker is removed too, so a writer copying the node from this document (the
    whole-asset writer starts from its source) does not carry it onto float positions.
    """
    rec = node.get("extras", {}).get("quantization") if isinstance(
        node.get("extras"), dict) else None
    if not isinstance(rec, dict):
        return None
    s, o = rec.get("scale"), rec.get("offset")
    if not isinstance(s, (int, float)) or isinstance(s, bool) or not s > 0 or \
            not isinstance(o, list) or len(o) != 3 or \
            not all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in o):
        return None
    off = np.asarray(o, np.float64)
    del node["extras"]["quantization"]
    if not node["extras"]:
        del node["extras"]
    if "matrix" in node:
        m = np.asarray(node["matrix"], np.float64).reshape(4, 4).T
        d_inv = np.diag([1 / s, 1 / s, 1 / s, 1.0])
        d_inv[:3, 3] = -off / s
        node["matrix"] = [float(x) for x in (m @ d_inv).T.ravel()]
    else:
        sc = np.asarray(node.get("scale", [1.0, 1.0, 1.0]), np.float64) / s
        t = np.asarray(node.get("translation", [0.0, 0.0, 0.0]), np.float64)
        node["translation"] = [float(x) for x in t - _quat_rotate(
            node.get("rotation", [0.0, 0.0, 0.0, 1.0]), sc * off)]
        node["scale"] = [float(x) for x in sc]
    return float(s), off


def _weights_channels(doc: Document, ni: int) -> list[int]:
    """Output accessors of the samplers driving node ``ni``'s morph weights."""
    outs = []
    for anim in doc.array("animations"):
        for ch in anim.get("channels", []):
            tgt = ch.get("target", {})
            if tgt.get("node") == ni and tgt.get("path") == "weights":
                outs.append(anim["samplers"][ch["sampler"]]["output"])
    return outs


def _quantize(doc: Document, max_error: float, coarsen: tuple[float, ...] = (1.0,)
              ) -> tuple[dict[int, _Stream], dict[str, Any],
                         dict[int, tuple[np.ndarray, dict[str, Any]]]]:
    """Choose the quantized form of every accessor; edits ``doc.json``; (streams, report,
    per quantized mesh node its a_k and :func:`_mesh_stats`).

    Mesh nodes whose weights come from the same sampler outputs (the parts of one
    analysis) form a group sharing one ``a_k`` per target, since one weight drives target
    ``k`` of every part. ``coarsen``: node-scale multipliers tried in order (meshopt:
    coarser positions compress better); the first whose measured error is within 90 % of
    the bound on every node of the group is kept.
    """
    streams: dict[int, _Stream] = {}
    nodes = doc.array("nodes")
    users: dict[int, int] = {}
    for nd in nodes:
        if isinstance(nd, dict) and "mesh" in nd:
            users[nd["mesh"]] = users.get(nd["mesh"], 0) + 1
    mesh_nodes: list[int] = []
    seen: set[int] = set()
    for ni, nd in enumerate(nodes):
        if isinstance(nd, dict) and "mesh" in nd and nd["mesh"] not in seen:
            seen.add(nd["mesh"])
            mesh_nodes.append(ni)
    # groups: union of nodes sharing a weights output
    group = {ni: ni for ni in mesh_nodes}

    def root(i: int) -> int:
        while group[i] != i:
            i = group[i]
        return i

    owner: dict[int, int] = {}
    for ni in mesh_nodes:
        for out in _weights_channels(doc, ni):
            if out in owner:
                group[root(ni)] = root(owner[out])
            else:
                owner[out] = ni
    groups: dict[int, list[int]] = {}
    for ni in mesh_nodes:
        groups.setdefault(root(ni), []).append(ni)
    report: dict[str, Any] = {"meshes": []}
    factors: dict[int, tuple[np.ndarray, dict[str, Any]]] = {}
    for members in groups.values():
        info = {ni: _mesh_stats(doc, ni, _node_ok(doc, ni, nodes[ni], users))
                for ni in members}
        n_ts = {st["n_t"] for st in info.values() if st["n_t"]}
        if len(n_ts) > 1:  # parts driven by one sampler must agree; keep them as they are
            continue
        tries = coarsen if any(st["with_node"] for st in info.values()) else (1,)
        # every key is measured, so the bound may be used nearly fully (0.9: margin for
        # float32 rounding in the engines)
        for i, c in enumerate(tries):
            a = _group_factor(info, c)
            results = {ni: _quantize_mesh(doc, ni, info[ni], c, a) for ni in members}
            ok = all(e["bboxDiagonal"] == 0 or
                     e["maxError"] <= 0.9 * max_error * e["bboxDiagonal"]
                     for _, e, _ in results.values())
            if ok or i == len(tries) - 1:
                break
        for ni in members:
            local, entry, scale = results[ni]
            streams.update(local)
            factors[ni] = a, info[ni]
            node = nodes[ni]
            _fold_json(node, doc.item("meshes", node["mesh"]), a)
            if info[ni]["with_node"]:
                _push_dequantization(node, scale, info[ni]["offset"])
            report["meshes"].append(entry)
            diag, measured = entry["bboxDiagonal"], entry["maxError"]
            if diag > 0 and measured > max_error * diag:
                raise WriteError(f"meshes[{node['mesh']}]: quantization error {measured:.3g} "
                                 f"is {measured / diag:.3%} of the bounding-box diagonal, "
                                 f"above {max_error:.3%}; write with compression='none'")
    report["dataRelativeError"] = _quantize_extras_data(doc, streams)
    report["meshes"].sort(key=lambda e: e["node"])
    rel = [m["relativeError"] for m in report["meshes"]]
    report["maxRelativeError"] = max(rel, default=0.0)
    return streams, report, factors


def _mesh_stats(doc: Document, ni: int, with_node: bool) -> dict[str, Any]:
    """Decoded positions, targets and their ranges of node ``ni``'s mesh."""
    mesh = doc.item("meshes", doc.array("nodes")[ni]["mesh"])
    prims = mesh["primitives"]
    n_t = max((len(p.get("targets", [])) for p in prims), default=0)
    base = {id(p): doc.accessor(p["attributes"]["POSITION"]).astype(np.float64)
            for p in prims}
    tpos = {id(p): [doc.accessor(t["POSITION"]).astype(np.float64) if "POSITION" in t
                    else None for t in p.get("targets", [])] for p in prims}
    tnrm = {id(p): [doc.accessor(t["NORMAL"]).astype(np.float64) if "NORMAL" in t
                    else None for t in p.get("targets", [])] for p in prims}
    allp = np.concatenate(list(base.values()))
    lo, hi = allp.min(axis=0), allp.max(axis=0)
    m_k = np.zeros(n_t)
    n_k = np.zeros(n_t)
    for p in prims:
        for k, (t, nt) in enumerate(zip(tpos[id(p)], tnrm[id(p)])):
            if t is not None and t.size:
                m_k[k] = max(m_k[k], float(np.abs(t).max()))
            if nt is not None and nt.size:
                n_k[k] = max(n_k[k], float(np.abs(nt).max()))
    normals = {id(p): unit_vectors(doc.accessor(p["attributes"]["NORMAL"]), np.float64)
               for p in prims if "NORMAL" in p["attributes"]}
    # decoded once: every node-scale try of meshopt writes and measures them again
    keys = {out: doc.accessor(out).astype(np.float64).ravel()
            for out in _weights_channels(doc, ni)}
    return {"mesh": mesh, "prims": prims, "n_t": n_t, "base": base, "tpos": tpos, "keys": keys,
            "tnrm": tnrm, "normals": normals, "lo": lo, "hi": hi, "m_k": m_k, "n_k": n_k,
            "with_node": with_node, "offset": (lo + hi) / 2,
            "scale": max(float((hi - lo).max()) / 2, float(m_k.max(initial=0.0)), 1e-30)}


def _group_factor(info: dict[int, dict[str, Any]], coarsen: float) -> np.ndarray:
    """a_k for a group: the smallest factor keeping every part's target positions (int16
    parts) and normal deltas inside [-1, 1], so a small target still spans the int16
    range.

    Below 1 the weight keys stay inside [0, 1] (normalized uint16). Normal deltas are
    scaled by the base normal's ``1 / |a|`` (see ``writing._analysis_arrays``), which is
    large where a vertex's normal swings across the animation: there a_k exceeds 1 and the
    weight keys become float32. Clipping the deltas to [-1, 1] instead turned the Fox's
    normals up to 159 degrees at 45 % of its vertices (Matt: 42 %).
    """
    n_t = max(st["n_t"] for st in info.values())
    need = np.zeros(n_t)
    for st in info.values():
        if not st["n_t"]:
            continue
        need = np.maximum(need, st["n_k"])
        if st["with_node"]:
            need = np.maximum(need, st["m_k"] / (st["scale"] * coarsen))
        else:
            need = np.maximum(need, 1.0)  # float targets: nothing to gain from a_k
    return np.where(need > 0, np.maximum(need, 1e-6), 1.0)


def _quantize_mesh(doc: Document, ni: int, st: dict[str, Any], coarsen: float, a: np.ndarray
                   ) -> tuple[dict[int, _Stream], dict[str, Any], float]:
    """Streams of one mesh node; (streams, report entry, node scale S)."""
    streams: dict[int, _Stream] = {}
    prims, with_node = st["prims"], st["with_node"]
    scale, offset = st["scale"] * coarsen, st["offset"]
    m_k = st["m_k"]
    n_t = st["n_t"]
    err_base = 0.0
    err_t = np.zeros(n_t)
    decoded_base: dict[int, np.ndarray] = {}
    decoded_t: dict[int, list[np.ndarray | None]] = {}
    for p in prims:
        attrs = p["attributes"]
        b = st["base"][id(p)]
        if with_node:
            rows = _q((b - offset) / scale, np.int16, _I16, 4)
            back = rows[:, :3] / _I16 * scale + offset
            err_base = max(err_base, float(np.linalg.norm(back - b, axis=1).max()))
            streams[attrs["POSITION"]] = _Stream(rows, 3, normalized=True,
                                                 target=ARRAY_BUFFER, minmax=True)
            decoded_base[id(p)] = back
        else:
            decoded_base[id(p)] = b
        if "NORMAL" in attrs:
            streams[attrs["NORMAL"]] = _Stream(_q(st["normals"][id(p)], np.int8, _I8, 4), 3,
                                               normalized=True, target=ARRAY_BUFFER,
                                               minmax=False, filt="OCTAHEDRAL")
        for name, idx in attrs.items():
            if name.startswith("TEXCOORD_"):
                uv = doc.accessor(idx).astype(np.float64)
                # 1/65535 of the texture: exact enough for textures up to 32k texels
                if uv.size and uv.min() >= 0 and uv.max() <= 1:
                    streams[idx] = _Stream(_q(uv, np.uint16, _U16, 2), 2,
                                           normalized=True, target=ARRAY_BUFFER,
                                           minmax=False)
        dec: list[np.ndarray | None] = []
        for k, t in enumerate(p.get("targets", [])):
            tp = st["tpos"][id(p)][k]
            if tp is None:
                dec.append(None)
            elif with_node:
                unit = scale * a[k]
                rows = _q(tp / unit, np.int16, _I16, 4)
                back = rows[:, :3] / _I16 * unit
                err_t[k] = max(err_t[k], float(np.linalg.norm(back - tp, axis=1).max()))
                streams[t["POSITION"]] = _Stream(rows, 3, normalized=True,
                                                 target=ARRAY_BUFFER, minmax=True)
                dec.append(back / a[k])  # what the engine applies per unit of new weight
            else:
                dec.append(tp / a[k])
                if a[k] != 1.0:
                    streams[t["POSITION"]] = _Stream((tp / a[k]).astype(np.float32), 3,
                                                     normalized=False, target=ARRAY_BUFFER,
                                                     minmax=True)
            nt = st["tnrm"][id(p)][k]
            if nt is not None:
                streams[t["NORMAL"]] = _Stream(_q(nt / a[k], np.int8, _I8, 4), 3,
                                               normalized=True, target=ARRAY_BUFFER,
                                               minmax=False)
        decoded_t[id(p)] = dec
    if n_t:
        streams.update(_weight_streams(doc, st["keys"], a))
    measured = _measured_error(st["keys"], prims, st["base"], st["tpos"], decoded_base,
                               decoded_t, a, streams)
    bound = err_base + float(err_t.sum()) + float(
        (m_k / np.maximum(a, 1e-30)).sum() * 0.5 / _U16)
    diag = float(np.linalg.norm(st["hi"] - st["lo"]))
    entry = {"mesh": doc.array("nodes")[ni]["mesh"], "node": ni,
             "positions": "int16" if with_node else "float32", "bboxDiagonal": diag,
             "maxError": measured, "errorBound": bound,
             "relativeError": measured / diag if diag > 0 else 0.0}
    return streams, entry, scale


def _fold_json(node: dict[str, Any], mesh: dict[str, Any], a: np.ndarray) -> None:
    """Scale the JSON weights of target k by a_k (the keys are in the weight streams)."""
    if not a.size or np.all(a == 1.0):
        return
    for holder in (mesh, node):
        if isinstance(holder.get("weights"), list) and len(holder["weights"]) == a.size:
            holder["weights"] = [float(np.float32(w * ak)) for w, ak in
                                 zip(holder["weights"], a)]
    block = node.get("extras", {}).get("assetjump") if isinstance(node.get("extras"),
                                                                    dict) else None
    if isinstance(block, dict) and isinstance(block.get("weightRemap"), dict):
        first = int(block.get("targets", {}).get("first", 0))
        sc = block["weightRemap"].get("scale")
        if isinstance(sc, list):
            block["weightRemap"]["scale"] = [
                float(np.float32(s / a[first + k])) for k, s in enumerate(sc)]


def _weight_streams(doc: Document, keys: dict[int, np.ndarray], a: np.ndarray
                    ) -> dict[int, _Stream]:
    """Weight keys times a_k: uint16 when inside [0, 1], sparse ones stay sparse floats.

    ``keys``: the node's decoded weight keys by output accessor (:func:`_mesh_stats`).
    """
    streams: dict[int, _Stream] = {}
    for out, orig in keys.items():
        w = orig.reshape(-1, a.size) * a
        acc = doc.item("accessors", out)
        if "sparse" in acc:
            streams[out] = _Stream(w.reshape(-1, 1).astype(np.float32), 1, normalized=False,
                                   target=None, minmax=False)
            streams[out].sparse = True
        elif w.size and w.min() >= 0 and w.max() <= 1:
            streams[out] = _Stream(_q(w.reshape(-1, 1), np.uint16, _U16, 1), 1,
                                   normalized=True, target=None, minmax=False)
            streams[out].elems = (2, 2 * a.size)  # one key's weights per meshopt row
        elif not np.all(a == 1.0):
            streams[out] = _Stream(w.reshape(-1, 1).astype(np.float32), 1, normalized=False,
                                   target=None, minmax=False)
    return streams


#: the velocity basis (and mean normals, stored only without normal deltas) in compact
#: files: normalized int8 with one
#: scale per array, every value within 0.5 / 127 (0.4 %) of the array's largest magnitude
#: (mean normals: at most 0.23 degrees); a quarter of the float32 bytes (Matt's velocity
#: basis: 414 kB as float32, 103 kB as int8)
_COARSE = ("assetjump.velocity", "assetjump.normalMean")
#: meshopt's node-scale multipliers, coarsest first (half-bit steps: the error is about
#: linear in it, so the kept one uses 70-100 % of the bound)
_COARSEN = tuple(float(np.float32(2.0 ** (k / 2))) for k in range(12, -1, -1))


def _quantize_extras_data(doc: Document, streams: dict[int, _Stream]) -> float:
    """assetjump's own float data (``assetjump.*`` accessors): integers with a scale.

    Only assetjump reads these: the velocity basis and mean normals become normalized
    int8 (see :data:`_COARSE`), the normal delta scale int16; the scale goes into the
    accessor's ``extras.quantization``, which :mod:`.accessors` applies on read. Returns
    the largest error of a velocity or mean-normal value as a fraction of its array's
    largest magnitude.
    """
    worst = 0.0
    for i, acc in enumerate(doc.array("accessors")):
        name = acc.get("name") if isinstance(acc, dict) else None
        if not (isinstance(name, str) and name.startswith("assetjump.")) or i in streams \
                or name[len("assetjump."):] in BINARY \
                or acc.get("componentType") != 5126 or "sparse" in acc:
            continue
        v = doc.accessor(i).astype(np.float64)
        v = v.reshape(v.shape[0], -1)
        s = float(np.abs(v).max()) if v.size else 0.0
        if not s > 0 or v.shape[1] > 4:
            continue
        coarse = name.startswith(_COARSE)
        top = _I8 if coarse else _I16
        rows = _q(v / s, np.int8 if coarse else np.int16, top, v.shape[1])
        if coarse:
            worst = max(worst, float(np.abs(rows / top - v / s).max()))
        streams[i] = _Stream(rows, v.shape[1], normalized=True, target=None, minmax=False)
        # the reader's value: the normalized integer times this scale
        acc.setdefault("extras", {})["quantization"] = {"scale": s}
    return worst


def _keys(keys: dict[int, np.ndarray], a: np.ndarray, streams: dict[int, _Stream]
          ) -> tuple[np.ndarray, np.ndarray]:
    """Every weight key of a node and the rest pose: (original u, stored v), each
    (n_keys + 1, n_targets) float64; v is about ``u * a`` as the engine reads it.
    ``keys``: the node's decoded weight keys by output accessor (:func:`_mesh_stats`)."""
    olds = [np.zeros((1, a.size))]
    news = [np.zeros((1, a.size))]
    for out, flat in keys.items():
        orig = flat.reshape(-1, a.size)
        s = streams.get(out)
        olds.append(orig)
        news.append(s.rows[:, 0].astype(np.float64).reshape(-1, a.size) / _U16
                    if s is not None and s.normalized else orig * a)
    return np.concatenate(olds), np.concatenate(news)


def _stored_normals(s: _Stream, meshopt: bool) -> np.ndarray:
    """(n, 3) float64 values an engine reads from a normalized int8 normal stream; meshopt's
    OCTAHEDRAL filter decoded by meshoptimizer itself (as the reader does)."""
    rows = s.rows
    if meshopt and s.filter == "OCTAHEDRAL":
        import meshoptimizer as mo

        raw = np.ascontiguousarray(rows).view(np.uint8).reshape(-1)
        rows = np.asarray(mo.decode_filter_oct(raw, rows.shape[0], rows.shape[1]),
                          np.uint8).view(np.int8).reshape(rows.shape)
    return rows[:, :3].astype(np.float64) / _I8


def _normal_errors(doc: Document, factors: dict[int, tuple[np.ndarray, dict[str, Any]]],
                   streams: dict[int, _Stream], meshopt: bool) -> dict[int, float]:
    """Largest angle (degrees) between each node's shaded normal as written and as
    quantized, over every weight key and the rest pose (both normalised, as engines do).

    Vertices whose exact normal vanishes at a key are skipped there (no direction to
    miss). Nodes without morph normals are left out.
    """
    out: dict[int, float] = {}
    for ni, (a, st) in factors.items():
        keys: tuple[np.ndarray, np.ndarray] | None = None
        worst = 0.0
        for p in st["prims"]:
            attrs, targets = p["attributes"], p.get("targets", [])
            if "NORMAL" not in attrs or attrs["NORMAL"] not in streams or not targets or \
                    not all("NORMAL" in t and t["NORMAL"] in streams for t in targets):
                continue
            if keys is None:
                keys = _keys(st["keys"], a, streams)
            u_all, v_all = keys
            n0 = st["normals"][id(p)]
            d = np.stack(st["tnrm"][id(p)])
            q0 = _stored_normals(streams[attrs["NORMAL"]], meshopt)
            dq = np.stack([_stored_normals(streams[t["NORMAL"]], meshopt) for t in targets])
            exact_basis = np.concatenate([n0.reshape(1, -1), d.reshape(len(targets), -1)])
            shown_basis = np.concatenate([q0.reshape(1, -1), dq.reshape(len(targets), -1)])
            for u, v in _key_chunks(u_all, v_all, n0.size):
                one = np.ones((u.shape[0], 1))
                exact = (np.concatenate([one, u], axis=1) @ exact_basis).reshape(
                    u.shape[0], -1, 3)
                shown = (np.concatenate([one, v], axis=1) @ shown_basis).reshape(
                    u.shape[0], -1, 3)
                ne = np.sqrt(np.einsum("fvi,fvi->fv", exact, exact))
                ns = np.sqrt(np.einsum("fvi,fvi->fv", shown, shown))
                ok = (ne > 1e-6) & (ns > 1e-12)
                cos = np.einsum("fvi,fvi->fv", exact, shown)[ok] / (ne[ok] * ns[ok])
                if cos.size:
                    worst = max(worst, float(np.degrees(np.arccos(np.clip(cos.min(), -1, 1)))))
        if keys is not None:
            out[ni] = worst
    return out


def _measured_error(keys: dict[int, np.ndarray], prims: list[dict[str, Any]],
                    base: dict[int, np.ndarray], tpos: dict[int, list[Any]],
                    dbase: dict[int, np.ndarray], dtpos: dict[int, list[Any]],
                    a: np.ndarray, streams: dict[int, _Stream]) -> float:
    """Largest position error over every weight key of the node and the rest pose.

    ``dtpos`` holds each target as the engine applies it per unit of the *new* weight;
    the original keys ``u`` and the stored keys ``v`` (about ``u * a``) are compared. The
    error is affine in the weights, so its largest norm along a LINEAR segment is at a
    key: the keys bound the whole animation.
    """
    u_all, v_all = _keys(keys, a, streams)
    worst = 0.0
    for p in prims:
        b, db = base[id(p)], dbase[id(p)]
        ks = [k for k, t in enumerate(tpos[id(p)]) if t is not None]
        # err_f = (db - b) + sum_k v_fk dt_k - u_fk t_k: one matrix product per chunk of keys
        basis = np.concatenate([(db - b).reshape(1, -1)] +
                               [dtpos[id(p)][k].reshape(1, -1) for k in ks] +
                               [tpos[id(p)][k].reshape(1, -1) for k in ks])
        for u, v in _key_chunks(u_all[:, ks], v_all[:, ks], b.size):
            err = (np.concatenate([np.ones((u.shape[0], 1)), v, -u], axis=1) @ basis)
            err = err.reshape(u.shape[0], -1, 3)
            worst = max(worst, float(np.sqrt(np.einsum("fvi,fvi->fv", err, err).max())))
    return worst


def _key_chunks(u: np.ndarray, v: np.ndarray, width: int
                ) -> Iterator[tuple[np.ndarray, np.ndarray]]:
    """(u, v) rows in chunks of about 4 M values of a (keys, ``width``) product."""
    step = max(1, (1 << 22) // max(1, width))
    for i in range(0, u.shape[0], step):
        yield u[i:i + step], v[i:i + step]


# ======================================================================================
# layout: accessors re-stored, untouched buffer views copied, meshopt streams
# ======================================================================================
def _view_bytes(doc: Document, index: int) -> tuple[bytes, dict[str, Any]]:
    data, off, length, _ = doc._view(index, f"bufferViews[{index}]")
    return bytes(data[off:off + length]), doc.item("bufferViews", index)


def _meshopt_stream(packer: _Packer, raw: bytes, stride: int | None, mode: str, filt: str,
                    index_size: int = 0, elems: tuple[int, ...] = ()
                    ) -> tuple[bytes, dict[str, Any]]:
    """(fallback bytes, extension object) of one compressed view.

    Without a ``stride`` (data that is not a vertex stream), rows of the smallest multiple
    of 4 bytes holding whole elements are tried (the codec predicts each byte from the
    same byte of the previous row, so rows that line up with components compress better)
    and the smallest encoding is kept.
    """
    import math

    import meshoptimizer as mo

    if mode == "ATTRIBUTES":
        mo.encode_vertex_version(0)  # EXT_meshopt_compression decoders know version 0
        cands = [stride] if stride else sorted(
            {4} | {math.lcm(e, 4) for e in elems if 0 < e and math.lcm(e, 4) <= 256})
        best: tuple[bytes, bytes, int] | None = None
        for st in cands:
            padded = raw + b"\0" * (-len(raw) % st)
            data = np.frombuffer(padded, np.uint8).reshape(-1, st)
            e = mo.encode_vertex_buffer(data, data.shape[0], st)
            if best is None or len(e) < len(best[1]):
                best = (padded, e, st)
        assert best is not None
        raw, enc, stride = best
        count = len(raw) // stride
    else:
        idx = np.frombuffer(raw, np.uint16 if index_size == 2 else np.uint32)
        count = idx.size
        mo.encode_index_version(1)
        enc = (mo.encode_index_buffer(idx, count) if mode == "TRIANGLES"
               else mo.encode_index_sequence(idx, count))
        stride = index_size
    ext: dict[str, Any] = {"buffer": 0, "byteOffset": packer.append(enc),
                           "byteLength": len(enc), "byteStride": stride, "count": count,
                           "mode": mode}
    if filt != "NONE":
        ext["filter"] = filt
    return raw, ext


def _layout(doc: Document, streams: dict[int, _Stream], meshopt: bool
            ) -> tuple[_Packer, int]:
    """Re-store the accessors in ``streams``, copy every other view; (packer, fallback)."""
    js = doc.json
    accessors = js.get("accessors", [])
    # roles of the views kept as they are
    keep: dict[int, str] = {}
    index_size: dict[int, int] = {}
    tri_views: set[int] = set()
    for mesh in doc.array("meshes"):
        for p in mesh.get("primitives", []):
            if "indices" in p:
                acc = accessors[p["indices"]]
                if "bufferView" in acc and p["indices"] not in streams:
                    index_size[acc["bufferView"]] = 2 if acc["componentType"] == 5123 else (
                        1 if acc["componentType"] == 5121 else 4)
                    if p.get("mode", 4) == 4 and acc["count"] % 3 == 0:
                        tri_views.add(acc["bufferView"])
    for i, acc in enumerate(accessors):
        if i in streams:
            continue
        if "bufferView" in acc:
            keep[acc["bufferView"]] = "data"
        if "sparse" in acc:
            for part in ("indices", "values"):
                keep[acc["sparse"][part]["bufferView"]] = "data"
    for img in doc.array("images"):
        if isinstance(img, dict) and "bufferView" in img:
            keep[img["bufferView"]] = "image"
    packer = _Packer({})
    views: list[dict[str, Any]] = []
    fallback = 0

    def add_view(raw: bytes, src: dict[str, Any], role: str, stride: int | None,
                 target: int | None, filt: str = "NONE", isize: int = 0,
                 tris: bool = False, elems: tuple[int, ...] = ()) -> int:
        nonlocal fallback
        bv: dict[str, Any] = {}
        if stride is not None:
            bv["byteStride"] = stride
        if target is not None:
            bv["target"] = target
        for key in ("name", "extras"):
            if key in src:
                bv[key] = src[key]
        if meshopt and role != "image":
            if isize:
                mode = "TRIANGLES" if tris else "INDICES"
                plain, ext = _meshopt_stream(packer, raw, isize, mode, "NONE", isize)
            else:
                plain, ext = _meshopt_stream(packer, raw, stride, "ATTRIBUTES", filt,
                                             elems=elems)
            fallback += -fallback % 4
            bv.update({"buffer": 1, "byteOffset": fallback, "byteLength": len(plain),
                       "extensions": {_MESHOPT: ext}})
            fallback += len(plain)
        else:
            bv.update({"buffer": 0, "byteOffset": packer.append(raw), "byteLength": len(raw)})
        views.append({k: bv[k] for k in ("buffer", "byteOffset", "byteLength", "byteStride",
                                         "target", "name", "extensions", "extras") if k in bv})
        return len(views) - 1

    # element sizes per kept view (meshopt row strides to try)
    elem_hint: dict[int, set[int]] = {}
    for acc in accessors:
        if isinstance(acc, dict) and "bufferView" in acc and acc.get("type") in TYPE_SIZES \
                and acc.get("componentType") in COMPONENT_DTYPES:
            size = COMPONENT_DTYPES[acc["componentType"]].itemsize * TYPE_SIZES[acc["type"]]
            elem_hint.setdefault(acc["bufferView"], set()).add(size)
            if acc.get("name") == "assetjump.weights":  # one frame's weights per row
                elem_hint[acc["bufferView"]].add(size * _components(doc))
    remap: dict[int, int] = {}
    for vi in sorted(keep):
        raw, src = _view_bytes(doc, vi)
        stride = src.get("byteStride")
        isize = index_size.get(vi, 0)
        if isize == 1 and meshopt:  # the index codecs take 2- or 4-byte indices
            isize = 0
        remap[vi] = add_view(raw, src, keep[vi], stride, src.get("target"), "NONE", isize,
                             vi in tri_views and isize > 0,
                             tuple(sorted(elem_hint.get(vi, ()))))
    for i, acc in enumerate(accessors):
        if "bufferView" in acc and acc["bufferView"] in remap and i not in streams:
            acc["bufferView"] = remap[acc["bufferView"]]
        if "sparse" in acc and i not in streams:
            for part in ("indices", "values"):
                acc["sparse"][part]["bufferView"] = remap[acc["sparse"][part]["bufferView"]]
    for img in doc.array("images"):
        if isinstance(img, dict) and "bufferView" in img:
            img["bufferView"] = remap[img["bufferView"]]
    # quantized (not meshopt) positions, normals and their morph deltas: vertex attributes
    # need 4-byte aligned rows (8 bytes for 6 of int16, 4 for 3 of int8), sparse values do
    # not. So each is a sparse accessor substituting every vertex: its values packed, the
    # indices 0..n-1 one view shared by all (a quarter of their bytes saved; meshopt
    # compresses the padding away instead)
    packed: dict[tuple[Any, ...], list[int]] = {}
    for i in sorted(streams):
        s = streams[i]
        if not meshopt and s.target == ARRAY_BUFFER and s.rows.dtype.kind == "i" \
                and s.rows.shape[1] > s.ncomp and not s.sparse:
            packed.setdefault((s.rows.shape[0], s.rows.dtype.str, s.ncomp), []).append(i)
    index_views: dict[int, tuple[int, int]] = {}
    substituted: dict[int, dict[str, Any]] = {}
    for (count, _, ncomp), members in packed.items():
        if count not in index_views:
            small = count <= 65535  # largest index 65534: not the uint16 restart value
            index_views[count] = (add_view(np.arange(count, dtype=np.uint16 if small else
                                                     np.uint32).tobytes(), {}, "data", None,
                                           None), 5123 if small else 5125)
        values = [np.ascontiguousarray(streams[i].rows[:, :ncomp]) for i in members]
        view = add_view(b"".join(v.tobytes() for v in values), {}, "data", None, None)
        iv, ictype = index_views[count]
        for j, i in enumerate(members):
            vals: dict[str, Any] = {"bufferView": view}
            if j:
                vals["byteOffset"] = j * values[0].nbytes
            substituted[i] = {"count": count, "indices": {"bufferView": iv,
                                                          "componentType": ictype},
                              "values": vals}
    # vertex streams of the same vertex count, row size, type and filter share one view
    # (a mesh's targets, say): far fewer bufferViews in the JSON, longer meshopt streams
    shared: dict[tuple[Any, ...], list[int]] = {}
    for i in sorted(streams):
        s = streams[i]
        if s.target == ARRAY_BUFFER and not s.sparse and i not in substituted:
            shared.setdefault((s.rows.shape, s.rows.dtype.str, s.filter), []).append(i)
    placed: dict[int, tuple[int, int]] = {}
    for members in shared.values():
        first = streams[members[0]]
        row_bytes = first.rows.dtype.itemsize * first.rows.shape[1]
        view = add_view(b"".join(streams[i].rows.tobytes() for i in members), {}, "data",
                        row_bytes, ARRAY_BUFFER, first.filter, elems=first.elems)
        for j, i in enumerate(members):
            placed[i] = (view, j * first.rows.nbytes)
    for i in sorted(streams):
        s = streams[i]
        acc = accessors[i]
        row_bytes = s.rows.dtype.itemsize * s.rows.shape[1]
        if s.sparse:  # re-stored as the non-zeros of the scaled weights
            nz = np.flatnonzero(s.rows[:, 0])
            nz = nz if nz.size else np.zeros(1, np.int64)  # sparse.count must be >= 1
            acc["sparse"] = {
                "count": int(nz.size),
                "indices": {"bufferView": add_view(nz.astype(np.uint32).tobytes(), {}, "data",
                                                   None, None), "componentType": 5125},
                "values": {"bufferView": add_view(s.rows[nz, 0].astype(np.float32).tobytes(),
                                                  {}, "data", None, None)}}
            acc.pop("min", None)
            acc.pop("max", None)
            continue
        acc.pop("byteOffset", None)
        if i in substituted:
            acc.pop("bufferView", None)
            acc["sparse"] = substituted[i]
        elif i in placed:
            acc["bufferView"], offset = placed[i]
            if offset:
                acc["byteOffset"] = offset
        else:
            acc["bufferView"] = add_view(s.rows.tobytes(), {}, "data", None, s.target,
                                         s.filter, elems=s.elems)
        acc["componentType"] = _CTYPE[s.rows.dtype]
        acc["type"] = _ATYPE[s.ncomp]
        if s.normalized:
            acc["normalized"] = True
        else:
            acc.pop("normalized", None)
        if s.minmax:
            flat = s.rows[:, :s.ncomp]
            lo, hi = Builder.bounds(flat)
            acc["min"], acc["max"] = lo, hi
        else:
            acc.pop("min", None)
            acc.pop("max", None)
    js["bufferViews"] = views
    packer.doc = js
    return packer, fallback


def _components(doc: Document) -> int:
    """``nComponents`` of the document's analysis block (1 without one)."""
    found = analysis_node(doc)
    c = found[2].get("nComponents") if found is not None else None
    return c if isinstance(c, int) and not isinstance(c, bool) and c > 0 else 1


def _meshopt_normals(streams: dict[int, _Stream]) -> None:
    for s in streams.values():
        if s.filter == "OCTAHEDRAL":
            s.rows = octahedral_encode(s.rows[:, :3].astype(np.float64) / _I8)


def _declare(js: dict[str, Any], name: str) -> None:
    for key in ("extensionsUsed", "extensionsRequired"):
        lst = js.setdefault(key, [])
        if name not in lst:
            lst.append(name)


def compress_builder(builder: Builder, path: str | Path, mode: str, *,
                     max_error: float = MAX_ERROR) -> dict[str, Any]:
    """Write the document being built in ``builder`` to ``path``, quantized or compressed.

    The built document is transformed in memory and written once (``path`` is the
    caller's temporary file: :func:`assetjump.write` renames it into place).

    Parameters
    ----------
    builder : Builder
        A finished document (JSON plus its buffer chunks); consumed.
    path : path-like
        ``.glb`` writes binary glTF, anything else JSON with an embedded buffer.
    mode : {"none", "quantize", "meshopt"}
    max_error : float
        Largest added position error, as a fraction of each mesh's bbox diagonal.

    Returns
    -------
    dict
        ``{"compression": mode, "meshes": [{"mesh", "node", "positions", "bboxDiagonal",
        "maxError", "errorBound", "relativeError", "maxNormalError"}, ...],
        "maxRelativeError": float, "dataRelativeError": float, "maxNormalError": float,
        "bytes": int}``. ``maxError`` is measured on every
        weight key and the rest pose (the error is affine in the weights, so between
        LINEAR keys it is no larger); ``errorBound`` holds for any influences in [0, 1].
        ``dataRelativeError``: the largest error of a velocity-basis value as a fraction
        of its array's largest magnitude (at most 0.5 / 127). ``maxNormalError`` (per
        mesh and overall): the largest angle in degrees between a shaded normal as
        written and as quantized, over the same keys (engines normalise base + deltas).
    """
    p = Path(path)
    binary = p.suffix.lower() == ".glb"
    if mode not in MODES:
        raise WriteError(f"compression must be one of {', '.join(MODES)}, got {mode!r}", p)
    if mode == "none":
        builder.write(p, binary=binary)
        return {"compression": "none", "meshes": [], "maxRelativeError": 0.0,
                "bytes": p.stat().st_size}
    blob = builder.blob()
    js = builder.doc
    js["buffers"] = [{"byteLength": len(blob)}] if blob else []
    doc = Document(p, js, memoryview(blob) if blob else None)
    meshopt = mode == "meshopt"
    streams, report, factors = _quantize(doc, max_error, _COARSEN if meshopt else (1.0,))
    if mode == "meshopt":
        _meshopt_normals(streams)
    angles = _normal_errors(doc, factors, streams, meshopt)
    for entry in report["meshes"]:
        if entry["node"] in angles:
            entry["maxNormalError"] = angles[entry["node"]]
    report["maxNormalError"] = max(angles.values(), default=0.0)
    packer, fallback = _layout(doc, streams, mode == "meshopt")
    js = packer.doc
    if any(s.rows.dtype.kind in "iu" and s.target == ARRAY_BUFFER for s in streams.values()):
        _declare(js, _QUANT)
    if mode == "meshopt":
        _declare(js, _MESHOPT)
        packer.extra_buffers = [{"byteLength": fallback,
                                 "extensions": {_MESHOPT: {"fallback": True}}}]
    packer.write(p, binary=binary)
    report["compression"] = mode
    report["bytes"] = p.stat().st_size
    return report


#: ``compression=`` values the CLI and ``process`` accept: ``auto`` is quantize for GLB
CHOICES = ("auto", *MODES)


def write_options(path: str | Path, compression: str, *, strict: bool = False
                  ) -> dict[str, Any]:
    """Writer options for ``compression`` at ``path``: ``{}`` for formats other than glTF.

    ``"auto"`` is ``"quantize"`` for ``.glb`` (three.js, Babylon.js and Blender read it)
    and ``"none"`` for ``.gltf``. ``strict``: asking for quantize/meshopt for a file that
    is not glTF is an error (one output named on the command line) instead of a no-op (a
    pipeline writing several formats).
    """
    suffix = Path(path).suffix.lower()
    if compression not in CHOICES:
        raise WriteError(f"compression must be one of {', '.join(CHOICES)}, got "
                         f"{compression!r}", Path(path))
    if suffix not in (".glb", ".gltf"):
        if strict and compression in ("quantize", "meshopt"):
            raise WriteError(f"compression={compression!r} applies to glTF outputs "
                             "(.glb, .gltf) only", Path(path))
        return {}
    if compression == "auto":
        compression = "quantize" if suffix == ".glb" else "none"
    return {"compression": compression}

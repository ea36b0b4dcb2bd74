"""Writing analyses, sequences and animations as glTF documents (morph targets + weights).

Analyses and sequences read from a glTF file are written as that file changed only where
the animation lives (:func:`_asset_document`); anything else, or a source that is gone or
not glTF, gives a standalone document with one morph mesh (:func:`_standalone`).
"""

from __future__ import annotations

import base64
import copy
import dataclasses
import json
import logging
import os
import re
import shutil
import urllib.parse
from collections.abc import Callable
from contextlib import ExitStack
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..._fileio import atomic_path
from ...animation import Animation, Part, Topology, vertex_normals
from ...errors import ReadError, WriteError
from . import skin as sk
from .accessors import Document, load_document, resolve_uri
from .build import ARRAY_BUFFER, ELEMENT_ARRAY_BUFFER, Builder, Carrier, f32_json, unit_vectors
from .codecs import DRACO, MESHOPT
from .extras import (
    FORMAT_VERSION,
    GENERATOR,
    _analysis_block,
    _influences,
    _jsonable,
    _remap,
    _rle,
    _sequence_block,
    analysis_node,
    binary_arrays,
    per_frame_errors,
)

#: Largest frames x targets product for ``bake="points"`` (engines decode it densely).
MAX_POINT_BAKE_KEYS = 1 << 26

log = logging.getLogger("assetjump.formats.gltf")


def _doc(name: str) -> dict[str, Any]:
    return {"asset": {"version": "2.0", "generator": GENERATOR}, "scene": 0,
            "scenes": [{"name": name, "nodes": [0]}]}


def _indices(b: Builder, tris: np.ndarray, n_points: int) -> int:
    # 65535 is the primitive-restart value for uint16 indices, which the validator rejects
    dtype = np.uint16 if n_points <= 65535 else np.uint32
    return b.accessor(tris.reshape(-1).astype(dtype), target=ELEMENT_ARRAY_BUFFER)


def _morph_mesh(b: Builder, name: str, base: np.ndarray, base_n: np.ndarray | None,
                tpos: np.ndarray, tnrm: np.ndarray | None, tris: np.ndarray,
                target_names: list[str], initial: np.ndarray) -> None:
    attrs = {"POSITION": b.accessor(base.astype(np.float32), target=ARRAY_BUFFER, minmax=True)}
    if base_n is not None:
        attrs["NORMAL"] = b.accessor(base_n, target=ARRAY_BUFFER)
    targets = []
    for k in range(tpos.shape[0]):
        t = {"POSITION": b.accessor(tpos[k].astype(np.float32), target=ARRAY_BUFFER,
                                    minmax=True)}
        if tnrm is not None:
            t["NORMAL"] = b.accessor(tnrm[k].astype(np.float32), target=ARRAY_BUFFER)
        targets.append(t)
    prim: dict[str, Any] = {"attributes": attrs, "indices": _indices(b, tris, base.shape[0]),
                            "mode": 4}
    mesh: dict[str, Any] = {"name": name, "primitives": [prim]}
    if targets:
        prim["targets"] = targets
        mesh["weights"] = [float(x) for x in np.asarray(initial, np.float32)]
        mesh["extras"] = {"targetNames": target_names}
    b.doc["meshes"] = [mesh]


@dataclass
class _Morph:
    """The morph geometry every writer produces: base mesh plus targets, all parts."""

    name: str
    base: np.ndarray  # (V, 3) float32
    base_n: np.ndarray | None  # (V, 3) float32
    tpos: np.ndarray  # (T, V, 3) float32
    tnrm: np.ndarray | None  # (T, V, 3) float32
    topology: Topology
    target_names: list[str]
    initial: np.ndarray  # (T,) influences before any animation


@dataclass
class _Track:
    """One glTF animation of the morph weights (one LINEAR sampler)."""

    name: str
    times: np.ndarray  # (k,) key times from 0, float32
    output: Callable[[Builder], int]  # writes the (k * T) influences, returns the accessor
    source_animation: int | None = None  # source animation whose other channels join it


def _dense(influences: np.ndarray) -> Callable[[Builder], int]:
    return lambda b: b.accessor(np.ascontiguousarray(influences, np.float32).reshape(-1))


def _key_times(times: np.ndarray) -> np.ndarray:
    t = np.asarray(times, np.float64)
    return (t - t[0]).astype(np.float32)


def _animation(b: Builder, track: _Track, nodes: list[int]) -> dict[str, Any]:
    inp = b.accessor(track.times, minmax=True)
    out = track.output(b)
    # every part mesh has the same targets: one sampler drives them all
    return {"name": track.name,
            "samplers": [{"input": inp, "interpolation": "LINEAR", "output": out}],
            "channels": [{"sampler": 0, "target": {"node": n, "path": "weights"}}
                         for n in nodes]}


@dataclass
class _Built:
    """A document built in memory: the builder, and images to copy beside a .gltf."""

    builder: Builder
    copies: list[tuple[Path, str]]


def _emit(meta: Any, parts: tuple[Part, ...], path: Path, binary: bool, morph: _Morph,
          tracks: list[_Track], block: Callable[[dict[str, int | None]], dict[str, Any]],
          extra: Callable[[Builder], dict[str, int | None]] | None = None,
          doc_name: str | None = None) -> _Built:
    """Build ``morph`` driven by ``tracks`` into the source asset, or standalone."""
    source = _source_document(meta, path)
    if source is not None:
        layout = _layout(source, parts, morph, meta)
        if layout is not None:
            return _asset_document(source, layout, morph, tracks, block, extra, binary)
    doc = _doc(doc_name or morph.name)
    b = Builder(doc)
    _morph_mesh(b, morph.name, morph.base, morph.base_n, morph.tpos, morph.tnrm,
                morph.topology.triangles(), morph.target_names, morph.initial)
    acc = extra(b) if extra is not None else {}
    if tracks:
        doc["animations"] = [_animation(b, t, [0]) for t in tracks]
        _keep_data(doc, acc)
    doc["nodes"] = [{"name": doc_name or morph.name, "mesh": 0,
                     "extras": {"assetjump": block(acc)}}]
    return _Built(b, [])


def _keep_data(doc: dict[str, Any], acc: dict[str, int | None]) -> None:
    """Reference the analysis data accessors from samplers of the first animation.

    Tools such as gltf-transform prune accessors that only ``extras`` reference, and an
    animation needs at least one channel: so each data accessor becomes the output of a
    channel-less STEP sampler (with the animation's key times as input) in the first
    animation. Engines play channels only; gltf-transform keeps samplers, renumbering the
    accessors (the reader finds them by name).
    """
    anim = doc["animations"][0]
    keys = anim["samplers"][0]["input"]
    for index in sorted(i for i in acc.values() if i is not None):
        anim["samplers"].append({"input": keys, "interpolation": "STEP", "output": index})


def _analysis_arrays(an: Any, offset: np.ndarray, scale: np.ndarray
                     ) -> tuple[np.ndarray, np.ndarray | None, np.ndarray, np.ndarray | None]:
    eig = an.eigenframes.astype(np.float64)
    base = an.mean.astype(np.float64) + np.einsum("k,kvi->vi", offset, eig)
    tpos = eig * scale[:, None, None]
    if an.normal_mean is not None and an.normal_offsets is not None:
        no = an.normal_offsets.astype(np.float64)
        a = an.normal_mean.astype(np.float64) + np.einsum("k,kvi->vi", offset, no)
        # the base NORMAL must be unit length, and engines normalise base + sum u_k d_k:
        # scaling each vertex's deltas by the base's 1 / |a| keeps that sum parallel to the
        # analysed normal for every weight (unscaled, Matt's normals were 43 degrees off)
        inv = _normal_scale(a)
        base_n = unit_vectors(a)
        tnrm = (no * scale[:, None, None] * inv[None, :, None]).astype(np.float32)
    else:
        topo = an.topology
        base_n = vertex_normals(base.astype(np.float32), topo)
        base_n = unit_vectors(base_n)
        tnrm = None
    return base.astype(np.float32), base_n, tpos.astype(np.float32), tnrm


def _normal_scale(a: np.ndarray) -> np.ndarray:
    """Per-vertex ``1 / |a|`` of the (V, 3) base normals (1 where they vanish), float32."""
    n = np.linalg.norm(a, axis=-1)
    return np.where(n > 1e-12, 1.0 / np.where(n > 1e-12, n, 1.0), 1.0).astype(np.float32)


def _eigen_morph(an: Any, offset: np.ndarray, scale: np.ndarray, initial: np.ndarray
                 ) -> _Morph:
    base, base_n, tpos, tnrm = _analysis_arrays(an, offset, scale)
    return _Morph(an.name, base, base_n, tpos, tnrm, an.topology,
                  [f"eigenframe_{k + 1}" for k in range(an.n_components)],
                  np.asarray(initial, np.float32))


def _clip_animations(meta: Any) -> dict[str, int]:
    """Source animation index of each clip name (from the reader's ``clip_times``)."""
    out: dict[str, int] = {}
    for ct in (meta.get("clip_times") or []) if isinstance(meta, dict) else []:
        if isinstance(ct, dict) and isinstance(ct.get("animation"), int):
            out.setdefault(str(ct.get("name")), int(ct["animation"]))
    return out


def _write_analysis(an: Any, path: Path, binary: bool, compact: bool = False) -> _Built:
    """``compact`` (quantized outputs): leave out the mean normals when the mesh's NORMAL,
    its normal deltas and ``normalScale`` determine them (the reader derives them; stored
    as int8 they were 21 kB of Matt's 1,136 kB quantized file)."""
    offset, scale = _remap(an.weights)
    u = _influences(an.weights, offset, scale)
    morph = _eigen_morph(an, offset, scale, u[0] if u.size else np.zeros(0))

    def extra(b: Builder) -> dict[str, int | None]:
        acc: dict[str, int | None] = {}
        for key, values in binary_arrays(an).items():
            acc[key] = b.accessor(values, name=f"assetjump.{key}") if values.size else None
        for key, values in per_frame_errors(an).items():
            acc[key] = b.accessor(values, name=f"assetjump.{key}")
        if an.n_velocity_components:
            acc["velocityMean"] = b.accessor(an.velocity_mean.astype(np.float32),
                                             name="assetjump.velocityMean")
            acc["velocityEigenframes"] = b.accessor(
                an.velocity_eigenframes.astype(np.float32).reshape(-1, 3),
                name="assetjump.velocityEigenframes")
            acc["velocityWeights"] = b.accessor(
                an.velocity_weights.astype(np.float32).reshape(-1),
                name="assetjump.velocityWeights")
        derived = compact and an.normal_offsets is not None and an.n_components > 0
        if an.normal_mean is not None and not derived:
            acc["normalMean"] = b.accessor(an.normal_mean.astype(np.float32),
                                           name="assetjump.normalMean")
        if an.normal_mean is not None and an.normal_offsets is not None:
            a = an.normal_mean.astype(np.float64) + np.einsum(
                "k,kvi->vi", offset, an.normal_offsets.astype(np.float64))
            acc["normalScale"] = b.accessor(_normal_scale(a), name="assetjump.normalScale")
        return acc

    sources = _clip_animations(an.metadata)
    tracks = [_Track(c.name, _key_times(an.times[c.start:c.stop]), _dense(u[c.start:c.stop]),
                     sources.get(c.name))
              for c in an.clip_ranges()] if an.n_components else []
    return _emit(an.metadata, an.parts, path, binary, morph, tracks,
                 lambda acc: _analysis_block(an, offset, scale, acc), extra)


def _write_sequence(seq: Any, path: Path, binary: bool, bake: str) -> _Built:
    an = seq.analysis
    if bake == "points":
        pts = an.reconstruct_points(seq.weights)
        nrm = None
        if an.normal_mean is not None and an.normal_offsets is not None:
            c, n = an.n_components, an.n_points
            flat = np.asarray(seq.weights, np.float32) @ an.normal_offsets.reshape(c, n * 3)
            nrm = unit_vectors(flat.reshape(-1, n, 3) + an.normal_mean)
        anim = Animation(pts, an.topology.face_vertex_counts, an.topology.face_vertex_indices,
                         frame_rate=seq.frame_rate, normals=nrm, name=f"{an.name}_sequence",
                         metadata=dict(an.metadata), parts=an.parts)
        return _write_points(anim, path, binary,
                             extra=_sequence_block(seq, bake, None, None))
    offset, scale = _remap(an.weights, seq.weights)
    u = _influences(seq.weights, offset, scale)
    times = seq.times
    if seq.is_loop and seq.n_frames > 1:
        u = np.concatenate([u, u[:1]])  # closing key: engines loop without a jump
        times = np.append(times, seq.n_frames / seq.frame_rate)
    morph = _eigen_morph(an, offset, scale, u[0] if u.size else np.zeros(0))
    tracks = [_Track("sequence", _key_times(times), _dense(u))] if an.n_components else []
    return _emit(an.metadata, an.parts, path, binary, morph, tracks,
                 lambda acc: _sequence_block(seq, bake, offset, scale),
                 doc_name=f"{an.name}_sequence")


def _write_points(anim: Animation, path: Path, binary: bool,
                  extra: dict[str, Any] | None = None) -> _Built:
    n = anim.n_frames
    n_t = n - 1
    if n * n_t > MAX_POINT_BAKE_KEYS:
        raise WriteError(f"bake='points' of {n} frames needs {n * n_t} morph weights, above "
                         f"{MAX_POINT_BAKE_KEYS}; write an analysis or a weights sequence",
                         path)
    pts = anim.points
    nrm = anim.normals_or_computed()
    base = pts[0]
    base_n = unit_vectors(nrm[0])
    morph = _Morph(anim.name, base, base_n, pts[1:] - base,
                   (unit_vectors(nrm[1:]) - base_n).astype(np.float32) if n_t else None,
                   anim.topology, [f"frame_{i}" for i in range(1, n)], np.zeros(n_t))
    closing = bool(extra and extra.get("closingKey"))
    tracks = []
    for clip in anim.clip_ranges() if n_t else ():
        frames = np.arange(clip.start, clip.stop)
        times = anim.times[frames]
        if closing:
            frames = np.append(frames, frames[0])
            times = np.append(times, times[-1] + 1.0 / anim.frame_rate)
        keys = np.arange(frames.size)
        hot = frames > 0  # frame 0 is the base: all influences zero
        flat = keys[hot] * n_t + (frames[hot] - 1)

        def output(b: Builder, count: int = frames.size * n_t, idx: np.ndarray = flat) -> int:
            return b.sparse_accessor(count, 1, idx, np.ones(idx.size))

        tracks.append(_Track(clip.name, _key_times(times), output))
    block = extra or {
        "formatVersion": FORMAT_VERSION, "kind": "animation", "generator": GENERATOR,
        "bake": "points", "name": anim.name, "frameRate": anim.frame_rate, "nFrames": n,
        "clips": [c.to_json() for c in anim.clips], "metadata": _jsonable(anim.metadata),
    }
    block["topology"] = {"faceVertexCounts": _rle(anim.face_vertex_counts)}
    # an Animation is written standalone: it is the baked data, not the user's asset
    meta = anim.metadata if extra is not None else None
    return _emit(meta, anim.parts, path, binary, morph, tracks, lambda acc: block)


# -- the source asset -------------------------------------------------------------------
#: Primitive attributes replaced or dropped in a part mesh: the geometry is ours, skinning
#: is baked, and tangents of the source's rest pose do not fit the analysed mean.
_REPLACED = re.compile(r"^(POSITION|NORMAL|TANGENT|JOINTS_\d+|WEIGHTS_\d+)$")
_MIME = ((b"\x89PNG\r\n\x1a\n", "image/png"), (b"\xff\xd8\xff", "image/jpeg"),
         (b"\xabKTX 20\xbb", "image/ktx2"))


def _source_document(meta: Any, out: Path) -> Document | None:
    """The source glTF named by ``metadata["source"]``, or None to write standalone."""
    src = meta.get("source") if isinstance(meta, dict) else None
    if not isinstance(src, str) or not src:
        return None
    sp = Path(src)
    if sp.suffix.lower() not in (".gltf", ".glb"):
        return None
    if not sp.is_file():
        log.info("%s: source %s not found; writing a standalone document", out, sp)
        return None
    try:
        return load_document(sp)
    except ReadError as exc:  # e.g. an image URI leaving the source's folder
        raise WriteError(f"source asset: {exc.message}", sp) from None


@dataclass
class _Layout:
    """Where each part's points, faces and primitive are (validated against the source)."""

    parts: list[Part]
    groups: dict[int, list[int]]  # source node -> indices into parts (source order kept)
    triangles: list[np.ndarray]  # per part: (n, 3) int32 indices local to the part


def _prim_key(prim: dict[str, Any]) -> tuple[Any, ...]:
    # the reader's rule: primitives with the same vertex accessors share their vertices
    attrs = prim.get("attributes") or {}
    skin_keys = tuple(sorted((k, v) for k, v in attrs.items()
                             if k.startswith(("JOINTS_", "WEIGHTS_"))))
    return (attrs.get("POSITION"), attrs.get("NORMAL"), skin_keys,
            tuple(tuple(sorted(t.items())) for t in prim.get("targets") or []
                  if isinstance(t, dict)))


def _own_part_meshes(src: Document) -> list[tuple[int, int, int]] | None:
    """``partMeshes`` of a source that is itself an assetjump asset (re-written analyses)."""
    found = analysis_node(src)
    listed = found[2].get("partMeshes") if found is not None else None
    if not isinstance(listed, list) or not listed:
        return None
    try:
        return [(int(e["node"]), int(e["mesh"]), int(e["primitive"])) for e in listed]
    except (KeyError, TypeError, ValueError):
        return None


def _implied_parts(src: Document, meta: dict[str, Any], n_points: int) -> list[Part] | None:
    """Parts of an analysis without a part table: the part meshes of an assetjump asset,
    or one per primitive of the node it was read from."""
    addresses = _own_part_meshes(src)
    node = meta.get("node")
    if addresses is None:
        if isinstance(node, bool) or not isinstance(node, int):
            return None
        nodes = src.array("nodes")
        if not 0 <= node < len(nodes) or not isinstance(nodes[node].get("mesh"), int):
            return None
        m = nodes[node]["mesh"]
        addresses = [(node, m, pi) for pi in range(len(src.item("meshes", m).get(
            "primitives") or []))]
    seen: dict[tuple[Any, ...], tuple[int, int]] = {}
    out, total, faces = [], 0, 0
    for node, m, pi in addresses:
        prims = src.item("meshes", m).get("primitives") or []
        prim = prims[pi] if 0 <= pi < len(prims) else None
        if not isinstance(prim, dict) or prim.get("mode", 4) != 4:
            return None
        attrs = prim.get("attributes") or {}
        count = int(src.accessor_info(attrs["POSITION"])[1])
        key = (node, *_prim_key(prim))
        if key not in seen:
            seen[key] = (total, total + count)
            total += count
        n_idx = (int(src.accessor_info(prim["indices"])[1]) if "indices" in prim else count)
        p0, p1 = seen[key]
        name = str(src.item("nodes", node).get("name") or f"node{node}")
        out.append(Part(name if len(prims) == 1 else f"{name}/{pi}",
                        {"node": node, "mesh": m, "primitive": pi}, p0, p1,
                        faces, faces + n_idx // 3, prim.get("material")))
        faces += n_idx // 3
    return out if total == n_points else None


def _layout(src: Document, parts: tuple[Part, ...], morph: _Morph, meta: Any
            ) -> _Layout | None:
    """Check the parts against the source; None (standalone) when they cannot be placed."""
    topo = morph.topology
    n_points = morph.base.shape[0]
    explicit = bool(parts) and all(
        isinstance(p.source.get(k), int) for p in parts for k in ("node", "mesh", "primitive"))
    own = _own_part_meshes(src) if explicit else None
    if own is not None and len(own) == len(parts):
        # an analysis read back from an assetjump asset: its parts address the original
        # source, the asset holds them where partMeshes says
        plist = [dataclasses.replace(p, source={"node": n, "mesh": m, "primitive": pi})
                 for p, (n, m, pi) in zip(parts, own)]
    elif explicit:
        plist = list(parts)
    else:
        plist = _implied_parts(src, meta if isinstance(meta, dict) else {}, n_points) or []
        if not plist:
            log.info("%s: the animation's parts are not known; writing a standalone document",
                     src.path)
            return None
    counts = topo.face_vertex_counts.astype(np.int64)
    tri_start = np.concatenate([[0], np.cumsum(counts - 2)])
    tris = topo.triangles()
    if not explicit and int(tri_start[-1]) != plist[-1].face_stop:
        return None  # faces regrouped into polygons: the primitive boundaries are gone
    # each part's triangle rows, and whether its faces stay inside its point range: one
    # reduction for all parts (per-part numpy calls cost more than the data on many parts)
    faces = np.array([(p.face_start, p.face_stop) for p in plist], np.int64).reshape(-1, 2)
    if explicit:
        bad = np.flatnonzero(((faces < 0) | (faces > topo.n_faces)).any(axis=1))
        if bad.size:
            part = plist[int(bad[0])]
            raise WriteError(f"part {part.name!r}: faces [{part.face_start}, "
                             f"{part.face_stop}) outside the {topo.n_faces} faces", src.path)
        faces = tri_start[faces]
    rows = np.clip(faces, 0, len(tris))
    outside = _rows_outside(tris, rows, np.array([(p.point_start, p.point_stop)
                                                  for p in plist], np.int64).reshape(-1, 2))
    groups: dict[int, list[int]] = {}
    local = []
    for k, (part, (t0, t1)) in enumerate(zip(plist, rows.tolist())):
        node, m, pi = (int(part.source[key]) for key in ("node", "mesh", "primitive"))
        where = f"part {part.name!r} (nodes[{node}] mesh {m} primitive {pi})"
        try:
            nd = src.item("nodes", node)
            prims = src.item("meshes", m).get("primitives") or []
            prim = prims[pi] if 0 <= pi < len(prims) else None
            if nd.get("mesh") != m or not isinstance(prim, dict):
                raise WriteError(f"{where} is not in the source; did the source change since "
                                 "it was read?", src.path)
            count = int(src.accessor_info((prim.get("attributes") or {}).get("POSITION"))[1])
        except ReadError as exc:
            raise WriteError(f"{where}: {exc.message}", src.path) from None
        if count != part.n_points:
            raise WriteError(f"{where} has {count} vertices in the source, the analysis "
                             f"{part.n_points}; did the source change since it was read?",
                             src.path)
        if outside[k]:
            raise WriteError(f"{where}: its faces use points outside its range", src.path)
        local.append((tris[t0:t1] - part.point_start).astype(np.int32, copy=False))
        groups.setdefault(node, []).append(k)
    return _Layout(plist, groups, local)


def _rows_outside(tris: np.ndarray, rows: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Whether any of the triangles ``tris[r0:r1]`` of each range uses a point outside
    ``[p0, p1)``: ``rows`` and ``points`` are (n, 2) int64, the result (n,) bool.

    Ranges may be empty, overlap or repeat: ``reduceat`` over (start, stop) index pairs
    reduces each, and a spare last row keeps a stop at the end a valid index.
    """
    n = rows.shape[0]
    if not tris.size or not n:
        return np.zeros(n, bool)
    # columnwise: a reduction along a 3-long axis is 20 times slower
    lo = np.append(np.minimum(np.minimum(tris[:, 0], tris[:, 1]), tris[:, 2]), 0)
    hi = np.append(np.maximum(np.maximum(tris[:, 0], tris[:, 1]), tris[:, 2]), 0)
    pairs = rows.ravel()
    first = np.minimum.reduceat(lo, pairs)[::2]
    last = np.maximum.reduceat(hi, pairs)[::2]
    return (rows[:, 1] > rows[:, 0]) & ((first < points[:, 0]) | (last >= points[:, 1]))


def _baked_nodes(src: Document, parents: np.ndarray, part_nodes: set[int]) -> set[int]:
    """Nodes whose transforms were baked into the parts: the parts, ancestors, joints."""
    out: set[int] = set()
    for i in part_nodes:
        out.update(sk.ancestors(parents, i, stop=out))
        nd = src.item("nodes", i)
        if "skin" in nd:
            for j in src.item("skins", nd["skin"]).get("joints") or []:
                out.update(sk.ancestors(parents, int(j), stop=out))
    return out


def _mime(data: bytes, declared: Any) -> str | None:
    if isinstance(declared, str) and declared:
        return declared
    for magic, mime in _MIME:
        if data.startswith(magic):
            return mime
    if data[:4] == b"RIFF" and data[8:12] == b"WEBP":
        return "image/webp"
    return None


def _carry_images(src: Document, doc: dict[str, Any], carrier: Carrier, binary: bool
                  ) -> list[tuple[Path, str]]:
    """Images as they are: buffer views in a GLB; beside a .gltf under the same URIs.

    Returns the ``(source file, relative URI)`` pairs to copy beside a .gltf output.
    """
    copies = []
    for i, img in enumerate(doc.get("images") or []):
        if not isinstance(img, dict):
            continue
        what = f"images[{i}]"
        if "bufferView" in img:
            img["bufferView"] = carrier.view(img["bufferView"])
            continue
        uri = img.get("uri")
        if not isinstance(uri, str):
            continue
        if uri.startswith("data:"):
            if not binary:
                continue  # a data URI travels inside the JSON as it is
            head, _, payload = uri.partition(",")
            try:
                data = (base64.b64decode(payload, validate=True) if head.endswith(";base64")
                        else urllib.parse.unquote_to_bytes(payload))
            except ValueError:
                raise WriteError(f"{what}: bad base64 in its data URI", src.path) from None
            declared = img.get("mimeType") or head[5:].split(";")[0]
        else:
            try:
                file = resolve_uri(src.path, uri, what)
            except ReadError as exc:  # never followed: outside the folder, absolute, scheme
                raise WriteError(exc.message, src.path) from None
            if not binary:
                copies.append((file, urllib.parse.unquote(uri)))
                continue
            try:
                data = file.read_bytes()
            except OSError as exc:
                raise WriteError(f"{what}: cannot read {uri!r} ({exc.strerror or exc})",
                                 src.path) from None
            declared = img.get("mimeType")
        mime = _mime(data, declared)
        if mime is None:
            raise WriteError(f"{what}: {uri[:60]!r} is not a PNG, JPEG, WebP or KTX2 image",
                             src.path)
        img.pop("uri", None)
        img["bufferView"] = carrier.b.view(data)
        img["mimeType"] = mime
    return copies


def _copy_beside(out: Path, copies: list[tuple[Path, str]]) -> None:
    """Copy images beside a .gltf output, each atomically; the source is never touched."""
    folder = out.parent.resolve()
    with ExitStack() as stack:
        for file, rel in copies:
            target = (folder / rel).resolve()
            if not target.is_relative_to(folder):  # resolve_uri checked it; symlinks here
                raise WriteError(f"image {rel!r} would leave the output folder", out)
            if target.exists() and os.path.samefile(target, file):
                continue  # written beside its source: the image is already there
            target.parent.mkdir(parents=True, exist_ok=True)
            tmp = stack.enter_context(atomic_path(target))
            shutil.copyfile(file, tmp)


def _asset_document(src: Document, layout: _Layout, morph: _Morph, tracks: list[_Track],
                    block: Callable[[dict[str, int | None]], dict[str, Any]],
                    extra: Callable[[Builder], dict[str, int | None]] | None,
                    binary: bool) -> _Built:
    """The source document with each animated part replaced by its morph mesh.

    Everything else is carried over (materials, textures, images, samplers, other nodes
    and meshes, cameras, lights, extensions, the scene graph, ``asset.copyright``); skins
    and channels baked into the parts go, with the data only they used.
    """
    j = src.json
    parents = sk.node_parents(src)
    part_nodes = set(layout.groups)
    baked = _baked_nodes(src, parents, part_nodes)
    # a JSON round trip copies plain JSON several times faster than copy.deepcopy
    doc: dict[str, Any] = json.loads(json.dumps(
        {k: v for k, v in j.items()
         if k not in ("accessors", "bufferViews", "buffers", "animations")}))
    # the carrier copies decoded data (Draco primitives and meshopt views were decoded on
    # load): declaring those extensions would make engines without a decoder refuse a file
    # that does not use them (compression="meshopt" declares its own again)
    for key in ("extensionsUsed", "extensionsRequired"):
        if isinstance(doc.get(key), list):
            doc[key] = [e for e in doc[key] if e != DRACO and e not in MESHOPT]
            if not doc[key]:
                del doc[key]
    asset = doc.setdefault("asset", {"version": "2.0"})
    gen = asset.get("generator")
    asset["generator"] = f"{gen}; {GENERATOR}" if isinstance(gen, str) and gen else GENERATOR
    b = Builder(doc)
    carrier = Carrier(b, src)
    nodes: list[dict[str, Any]] = doc.get("nodes", [])
    meshes: list[dict[str, Any]] = doc.setdefault("meshes", [])
    for nd in nodes:  # one analysis block: the one written below
        if isinstance(nd.get("extras"), dict):
            nd["extras"].pop("assetjump", None)

    # images first: in a GLB they lead the buffer, as most exporters put them
    copies = _carry_images(src, doc, carrier, binary)

    # meshes the parts do not replace keep every accessor they reference
    users: dict[int, set[int]] = {}
    for i, nd in enumerate(nodes):
        if isinstance(nd.get("mesh"), int):
            users.setdefault(nd["mesh"], set()).add(i)
    replaced = {m for m, who in users.items() if who <= part_nodes}
    for m, kept in enumerate(meshes):
        if m in replaced:
            continue
        for kp in kept.get("primitives") or []:
            attrs = kp.get("attributes") or {}
            for key in attrs:
                attrs[key] = carrier.accessor(attrs[key])
            if "indices" in kp:
                kp["indices"] = carrier.accessor(kp["indices"])
            for t in kp.get("targets") or []:
                for key in t:
                    t[key] = carrier.accessor(t[key])
    for nd in nodes:  # EXT_mesh_gpu_instancing and the like reference accessors by node
        inst = (nd.get("extensions") or {}).get("EXT_mesh_gpu_instancing")
        if isinstance(inst, dict) and isinstance(inst.get("attributes"), dict):
            for key, a in inst["attributes"].items():
                inst["attributes"][key] = carrier.accessor(a)

    # the part meshes, on nodes whose world transform is the identity
    rest = _rest_worlds(src, parents, part_nodes)
    joints = {int(j) for skin in src.array("skins") for j in skin.get("joints") or []}
    shared: dict[tuple[int, int], dict[str, Any]] = {}
    bounds = _range_bounds(morph, [(p.point_start, p.point_stop) for p in layout.parts])
    initial = f32_json(morph.initial)
    mesh_nodes: list[int] = []
    out_parts: list[dict[str, int]] = [{} for _ in layout.parts]
    for node, members in layout.groups.items():
        first = layout.parts[members[0]]
        src_mesh = src.item("meshes", first.source["mesh"])
        prims = []
        for k in members:
            part = layout.parts[k]
            sprim = src_mesh["primitives"][part.source["primitive"]]
            rng = (part.point_start, part.point_stop)
            if rng not in shared:
                if rng not in bounds:
                    raise WriteError(f"part {part.name!r} has no points", src.path)
                shared[rng] = _part_vertices(b, morph, *rng, bounds[rng])
            prim: dict[str, Any] = {"attributes": dict(shared[rng]["attributes"])}
            for key, a in (sprim.get("attributes") or {}).items():
                if _REPLACED.match(key):
                    continue
                count = int(src.accessor_info(a)[1])
                if count != part.n_points:
                    raise WriteError(f"part {part.name!r}: attribute {key} has {count} values "
                                     f"for {part.n_points} vertices", src.path)
                prim["attributes"][key] = carrier.accessor(a)
            prim["indices"] = _indices(b, layout.triangles[k], part.n_points)
            prim["mode"] = 4
            if "material" in sprim:
                prim["material"] = sprim["material"]
            if shared[rng]["targets"]:
                prim["targets"] = shared[rng]["targets"]
            for key in ("extras",):
                if key in sprim:
                    prim[key] = copy.deepcopy(sprim[key])
            if sprim.get("extensions"):  # Draco's was removed when it was decoded
                prim["extensions"] = copy.deepcopy(sprim["extensions"])
            prims.append(prim)
        mesh: dict[str, Any] = {"primitives": prims}
        if src_mesh.get("name"):
            mesh["name"] = src_mesh["name"]
        extras = dict(src_mesh.get("extras") or {}) if isinstance(src_mesh.get("extras"),
                                                                   dict) else {}
        if morph.target_names:
            mesh["weights"] = initial
            extras["targetNames"] = morph.target_names
        else:
            extras.pop("targetNames", None)
        if extras:
            mesh["extras"] = extras
        m = first.source["mesh"]
        if m in replaced:
            replaced.discard(m)  # the first node using a replaced mesh takes its slot
            meshes[m] = mesh
        else:
            meshes.append(mesh)
            m = len(meshes) - 1
        nd = nodes[node]
        for key in ("skin", "weights"):
            nd.pop(key, None)
        if node not in rest or float(np.abs(rest[node][0] - np.eye(4)).max()) <= 1e-9:
            nd["mesh"] = m
            host = node
        elif not nd.get("children") and node not in joints:
            # the analysed points are world space: a leaf that is no joint (a prop on a
            # hand) moves to the scene root at the identity, keeping its index and name
            parent = int(parents[node])
            if parent != -1:
                root = sk.ancestors(parents, node)[-1]
                siblings = nodes[parent]["children"]
                siblings.remove(node)
                if not siblings:
                    del nodes[parent]["children"]
                for scene in doc.get("scenes") or []:
                    if root in (scene.get("nodes") or []):
                        scene["nodes"].append(node)
            for key in _TRS:
                nd.pop(key, None)
            nd["mesh"] = m
            host = node
        else:
            # a node with children or a joint role keeps its place and transform, the mesh
            # goes on a new root node (the two then share the name)
            nd.pop("mesh")
            nodes.append({"name": nd.get("name") or mesh.get("name") or f"part{node}",
                          "mesh": m})
            host = len(nodes) - 1
            root = sk.ancestors(parents, node)[-1]
            for scene in doc.get("scenes") or []:
                if root in (scene.get("nodes") or []):
                    scene["nodes"].append(host)
        mesh_nodes.append(host)
        for i, k in enumerate(members):
            out_parts[k] = {"node": host, "mesh": m, "primitive": i}
    for m in sorted(replaced, reverse=True):  # replaced but not reused (cannot happen often)
        meshes[m] = {"name": meshes[m].get("name", ""), "primitives": []}

    _drop_unused_skins(doc, nodes, carrier)
    acc = extra(b) if extra is not None else {}
    doc["animations"] = _animations(src, carrier, b, tracks, mesh_nodes, baked, part_nodes)
    if not doc["animations"]:
        del doc["animations"]
    else:
        _keep_data(doc, acc)
    blk = block(acc)
    blk["partMeshes"] = out_parts
    host_node = nodes[mesh_nodes[0]]
    host_node.setdefault("extras", {})
    if not isinstance(host_node["extras"], dict):
        host_node["extras"] = {}
    host_node["extras"]["assetjump"] = blk
    return _Built(b, copies)


def _range_bounds(morph: _Morph, ranges: list[tuple[int, int]]
                  ) -> dict[tuple[int, int], list[tuple[list[float], list[float]]]]:
    """Min/max of the base and of every target over each point range, as JSON floats:
    per range, one (min (3,), max (3,)) pair per accessor, the base's first.

    A fixed number of numpy calls for all ranges: per-accessor (or per-range) reductions
    cost more than the data they reduce on assets of many small parts.
    """
    ranges = [r for r in dict.fromkeys(ranges) if r[1] > r[0]]
    if not ranges:
        return {}
    order = sorted(ranges)
    # reduce over the pieces between consecutive boundaries (ranges may overlap or leave
    # gaps), then each range over its run of pieces
    cuts = sorted({c for r in order for c in r})
    at = {c: i for i, c in enumerate(cuts)}
    # each range's first piece and its end, as reduceat start pairs (a spare piece at the
    # end keeps the last end a valid index; the odd results are discarded)
    pairs = np.array([at[c] for r in order for c in r])
    lo_parts: list[np.ndarray] = []
    hi_parts: list[np.ndarray] = []
    for a in (morph.base[None], morph.tpos):  # (1 | T, V, 3)
        a = a[:, :cuts[-1]]
        for fn, out in ((np.minimum, lo_parts), (np.maximum, hi_parts)):
            pieces = fn.reduceat(a, cuts[:-1], axis=1)  # (1 | T, pieces, 3)
            pieces = np.concatenate([pieces, pieces[:, -1:]], axis=1)
            out.append(fn.reduceat(pieces, pairs, axis=1)[:, ::2])
    # (ranges, T + 1, 3)
    lo = np.concatenate(lo_parts).transpose(1, 0, 2)
    hi = np.concatenate(hi_parts).transpose(1, 0, 2)
    lo_l, hi_l = f32_json(lo), f32_json(hi)
    n = lo.shape[1]
    return {r: [(lo_l[j:j + 3], hi_l[j:j + 3]) for j in range(3 * n * i, 3 * n * (i + 1), 3)]
            for i, r in enumerate(order)}


_TRS = ("translation", "rotation", "scale", "matrix")


def _rest_worlds(src: Document, parents: np.ndarray, part_nodes: set[int]
                 ) -> dict[int, np.ndarray]:
    """Rest world matrices (1, 4, 4) of the part nodes that have a transform on their path
    to the root; nodes absent from the result are at the identity."""
    nodes = src.array("nodes")
    moved = [i for i in sorted(part_nodes)
             if any(k in nodes[a] for a in sk.ancestors(parents, i) for k in _TRS)]
    if not moved:
        return {}
    return sk.global_transforms(src, parents, moved, [], np.zeros(1))


def _part_vertices(b: Builder, morph: _Morph, p0: int, p1: int,
                   bounds: list[tuple[list[float], list[float]]]) -> dict[str, Any]:
    """POSITION, NORMAL and morph targets of points [p0, p1) (shared by primitives).

    ``bounds``: the range's (min, max) of the base then of each target. All of a part's
    vertex arrays share one bufferView, whose bytes are the one copy made here.
    """
    n_t = morph.tpos.shape[0]
    arrays = [morph.base[None, p0:p1], morph.tpos[:, p0:p1]]
    if morph.base_n is not None:
        arrays.append(morph.base_n[None, p0:p1])
    if morph.tnrm is not None:
        arrays.append(morph.tnrm[:, p0:p1])
    acc = b.vec3_block(np.concatenate(arrays, dtype=np.float32), bounds)
    attrs = {"POSITION": acc[0]}
    if morph.base_n is not None:
        attrs["NORMAL"] = acc[n_t + 1]
    if morph.tnrm is not None:
        first_n = n_t + 2 if morph.base_n is not None else n_t + 1
        targets = [{"POSITION": acc[1 + k], "NORMAL": acc[first_n + k]} for k in range(n_t)]
    else:
        targets = [{"POSITION": acc[1 + k]} for k in range(n_t)]
    return {"attributes": attrs, "targets": targets}


def _drop_unused_skins(doc: dict[str, Any], nodes: list[dict[str, Any]],
                       carrier: Carrier) -> None:
    skins = doc.get("skins") or []
    used = sorted({nd["skin"] for nd in nodes if isinstance(nd.get("skin"), int)})
    new_index = {old: new for new, old in enumerate(used)}
    kept = []
    for old in used:
        skin = skins[old]
        if "inverseBindMatrices" in skin:
            skin["inverseBindMatrices"] = carrier.accessor(skin["inverseBindMatrices"])
        kept.append(skin)
    for nd in nodes:
        if isinstance(nd.get("skin"), int):
            nd["skin"] = new_index[nd["skin"]]
    if kept:
        doc["skins"] = kept
    else:
        doc.pop("skins", None)


def _animations(src: Document, carrier: Carrier, b: Builder, tracks: list[_Track],
                mesh_nodes: list[int], baked: set[int], part_nodes: set[int]
                ) -> list[dict[str, Any]]:
    """Our weights animations plus the source's channels that were not baked.

    Channels on baked nodes (TRS of parts, their ancestors and joints; weights of parts)
    are dropped, so nothing moves twice. What remains of a source animation joins the
    track made from the same clip, or stays an animation of its own.
    """
    rest: dict[int, tuple[str, list[Any], list[Any]]] = {}
    for ai, anim in enumerate(src.array("animations")):
        samplers = anim.get("samplers") or []
        keep = []
        for ch in anim.get("channels") or []:
            tgt = ch.get("target") or {}
            n = tgt.get("node")
            if isinstance(n, int) and ((tgt.get("path") == "weights" and n in part_nodes)
                                       or (tgt.get("path") != "weights" and n in baked)):
                continue
            keep.append(ch)
        if keep:
            rest[ai] = (anim.get("name", ""), keep, samplers)

    def carry(out: dict[str, Any], ai: int) -> None:
        _, chans, samplers = rest.pop(ai)
        moved: dict[int, int] = {}
        for ch in chans:
            si = ch["sampler"]
            if si not in moved:
                smp = copy.deepcopy(samplers[si])
                smp["input"] = carrier.accessor(smp["input"])
                smp["output"] = carrier.accessor(smp["output"])
                out["samplers"].append(smp)
                moved[si] = len(out["samplers"]) - 1
            out["channels"].append({**copy.deepcopy(ch), "sampler": moved[si]})

    out = []
    for track in tracks:
        anim = _animation(b, track, mesh_nodes)
        if track.source_animation is not None and track.source_animation in rest:
            carry(anim, track.source_animation)
        out.append(anim)
    for ai in sorted(rest):
        anim = {"samplers": [], "channels": []}
        if rest[ai][0]:
            anim["name"] = rest[ai][0]
        carry(anim, ai)
        out.append(anim)
    return out


def write(obj: Any, path: str | os.PathLike[str], *, bake: str | None = None,
          compression: str = "none") -> dict[str, Any]:
    """Write an Animation, Analysis or Sequence as one self-contained .glb or .gltf.

    Parameters
    ----------
    obj : Animation, Analysis or Sequence
    path : path-like
        ``.glb`` writes binary glTF; ``.gltf`` writes JSON with the buffer embedded as a
        base64 data URI (no side files).
    bake : {"weights", "points"}, optional
        Sequences only: a weights animation over the eigenframe morph targets (default),
        or each frame baked as a morph target. Animations are always baked as points.
    compression : {"none", "quantize", "meshopt"}
        ``"quantize"``: KHR_mesh_quantization (int16 positions and per-target morph
        deltas, int8 normals, uint16 weight keys and texture coordinates);
        ``"meshopt"``: that plus EXT_meshopt_compression. See :mod:`.compress`.

    Returns
    -------
    dict
        What :func:`.compress.compress_builder` reports: the mode, the file size and per
        mesh the added reconstruction error (absolute and relative to the bbox diagonal).
    """
    from ...analysis.result import Analysis
    from ...synthesis.sequence import Sequence
    from .compress import MODES, compress_builder

    p = Path(path)
    binary = p.suffix.lower() == ".glb"
    if compression not in MODES:
        raise WriteError(f"compression must be one of {', '.join(MODES)}, got "
                         f"{compression!r}", p)
    if bake not in (None, "weights", "points"):
        raise WriteError(f"bake must be 'weights' or 'points', got {bake!r}", p)
    if isinstance(obj, Sequence):
        built = _write_sequence(obj, p, binary, bake or "weights")
    elif isinstance(obj, Analysis):
        built = _write_analysis(obj, p, binary, compact=compression != "none")
    elif isinstance(obj, Animation):
        if bake == "weights":
            raise WriteError("an Animation has no eigenframes to bake weights over; use "
                             "bake='points' or write an analysis", p)
        built = _write_points(obj, p, binary)
    else:
        raise WriteError(f"glTF cannot store {type(obj).__name__}", p)
    # compressed or not, the document is written once, from memory
    report = compress_builder(built.builder, p, compression)
    if built.copies:
        _copy_beside(p, built.copies)
    return report

"""glTF 2.0 (.gltf, .glb): morph and skinned animations in; analyses and sequences out.

Reading
    The selected mesh node's primitives are merged into one topology (vertex order:
    primitives in order, each primitive's vertices in accessor order; primitives sharing
    their vertex accessors share vertices). Morph weights come from ``weights`` channels,
    node transforms from TRS channels (LINEAR with quaternion slerp, STEP, CUBICSPLINE);
    skinned meshes are baked by linear blend skinning. Every glTF animation that moves the
    mesh becomes one :class:`~assetjump.Clip`. Frames are the keyframe times when all
    selected keys lie on one uniform grid, else samples at ``fps`` (default 30).
    Positions are in world space (the node's world transform, or the skeleton for skinned
    meshes, as a viewer shows them); ``space="local"`` keeps mesh space for unskinned meshes.

Writing (one self-contained file; GLB or .gltf with an embedded base64 buffer, by suffix)
    - Analysis: base = mean with each component's weights remapped to [0, 1] (DCC importers
      clamp morph weights: Blender to >= 0, Godot to [-1, 1]), one morph target per
      eigenframe (POSITION with min/max, NORMAL deltas), ``mesh.extras.targetNames``, one
      weights animation per clip reproducing the original frames, and the jump map, loop
      table, weight remap, per-frame weights and everything else in ``node.extras.assetjump``
      (JSON Schema: ``assetjump/schemas/gltf/assetjump-extras.schema.json``).
    - Sequence: the same morph targets, one weights animation (a loop gets a closing key
      equal to its first so engines loop seamlessly); ``bake="points"`` instead stores each
      frame as a morph target played by one-hot (sparse) weights.
    - Animation: baked per-frame positions as morph targets, one glTF animation per clip.

Weights in files: ``influence[k] = (w[k] - offset[k]) / scale[k]`` with ``weightRemap``
from the extras block; ``read_analysis`` undoes the remap.
"""

from __future__ import annotations

import json
import logging
import os
import shutil
import subprocess
from collections.abc import Sequence as SequenceABC
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .._json import jsonable
from .._version import __version__
from ..animation import Animation, Clip, Topology, vertex_normals
from ..errors import AssetJumpError, ReadError, WriteError
from . import _gltf_skin as sk
from ._gltf_accessors import DEFAULT_MAX_ELEMENTS, Document, load_document
from ._gltf_build import ARRAY_BUFFER, ELEMENT_ARRAY_BUFFER, Builder, f32_list

__all__ = ["FORMAT_VERSION", "SUFFIXES", "read", "read_analysis", "validate", "write"]

SUFFIXES = (".gltf", ".glb")
#: Version of the ``node.extras.assetjump`` block.
FORMAT_VERSION = 1
GENERATOR = f"assetjump {__version__}"
SCHEMA_NAME = "assetjump-extras.schema.json"
#: Largest frames x targets product for ``bake="points"`` (engines decode it densely).
MAX_POINT_BAKE_KEYS = 1 << 26

log = logging.getLogger("assetjump.formats.gltf")


# ======================================================================================
# reading
# ======================================================================================

@dataclass
class _Geometry:
    positions: np.ndarray  # (V, 3) float32
    normals: np.ndarray | None  # (V, 3)
    target_positions: np.ndarray  # (T, V, 3)
    target_normals: np.ndarray | None  # (T, V, 3)
    triangles: np.ndarray  # (n_tri, 3) int32
    joints: np.ndarray | None  # (V, K) int64
    weights: np.ndarray | None  # (V, K) float32
    position_block: np.ndarray  # (T + 1, V, 3): targets, then the base
    normal_block: np.ndarray | None  # (T + 1, V, 3) when there are normal targets


def _triangles_of(doc: Document, prim: dict[str, Any], n_verts: int, where: str
                  ) -> np.ndarray | None:
    mode = prim.get("mode", 4)
    if isinstance(mode, bool) or not isinstance(mode, int) or not 0 <= mode <= 6:
        raise ReadError(f"{where}.mode: expected a primitive mode 0..6, got {mode!r}", doc.path)
    if mode not in (4, 5, 6):
        log.warning("%s: %s has mode %r (points/lines), skipped", doc.path, where, mode)
        return None
    if "indices" in prim:
        idx = doc.accessor(prim["indices"], as_float=False).ravel().astype(np.int64)
        if idx.size and (idx.min() < 0 or idx.max() >= n_verts):
            raise ReadError(f"{where}: index {int(idx.max())} out of range for {n_verts} "
                            "vertices", doc.path)
    else:
        idx = np.arange(n_verts, dtype=np.int64)
    if mode == 4:
        n = idx.size // 3
        return idx[: n * 3].reshape(n, 3)
    if idx.size < 3:
        return np.zeros((0, 3), np.int64)
    i = np.arange(idx.size - 2)
    if mode == 5:  # strip: every other triangle flips to keep the winding
        odd = i % 2
        return np.stack([idx[i], idx[i + 1 + odd], idx[i + 2 - odd]], axis=1)
    return np.stack([idx[i + 1], idx[i + 2], np.full_like(i, idx[0])], axis=1)  # fan


def _geometry(doc: Document, mesh_index: int, skinned: bool) -> _Geometry:
    mesh = doc.item("meshes", mesh_index)
    prims = mesh.get("primitives")
    if not isinstance(prims, list) or not prims:
        raise ReadError(f"meshes[{mesh_index}] has no primitives", doc.path)
    parts: list[dict[str, Any]] = []
    seen: dict[tuple[Any, ...], int] = {}
    tris_all: list[np.ndarray] = []
    n_targets: int | None = None
    total = 0
    for pi, prim in enumerate(prims):
        where = f"meshes[{mesh_index}].primitives[{pi}]"
        if not isinstance(prim, dict) or not isinstance(prim.get("attributes"), dict):
            raise ReadError(f"{where}: malformed primitive", doc.path)
        ext = prim.get("extensions")
        if isinstance(ext, dict) and "KHR_draco_mesh_compression" in ext:
            from ._gltf_accessors import compression_message

            raise ReadError(compression_message("KHR_draco_mesh_compression"), doc.path)
        attrs = prim["attributes"]
        if "POSITION" not in attrs:
            raise ReadError(f"{where}: no POSITION attribute", doc.path)
        targets = prim.get("targets", [])
        if not isinstance(targets, list) or not all(isinstance(t, dict) for t in targets):
            raise ReadError(f"{where}.targets: expected an array of objects", doc.path)
        for name, value in [*attrs.items(), *(kv for t in targets for kv in t.items())]:
            if isinstance(value, bool) or not isinstance(value, int):
                raise ReadError(f"{where}: attribute {name!r} must be an accessor index, got "
                                f"{value!r}", doc.path)
        if n_targets is None:
            n_targets = len(targets)
        elif len(targets) != n_targets:
            raise ReadError(f"{where}: {len(targets)} morph targets, the mesh's first "
                            f"primitive has {n_targets}", doc.path)
        _, count, _, _ = doc.accessor_info(attrs["POSITION"])
        skin_keys = tuple(sorted((k, v) for k, v in attrs.items()
                                 if k.startswith(("JOINTS_", "WEIGHTS_"))))
        key = (attrs["POSITION"], attrs.get("NORMAL"), skin_keys,
               tuple(tuple(sorted(t.items())) for t in targets))
        if key in seen:
            offset = seen[key]  # same vertex buffers, another material: share the vertices
        else:
            offset = total
            seen[key] = offset
            parts.append({"attrs": attrs, "targets": targets, "count": count, "where": where})
            total += count
        tris = _triangles_of(doc, prim, count, where)
        if tris is not None:
            tris_all.append(tris + offset)
    if not tris_all:
        raise ReadError(f"meshes[{mesh_index}] has no triangle primitives", doc.path)
    t_count = n_targets or 0
    doc.check_elements(total * 3 * (t_count + 2), f"meshes[{mesh_index}] vertices")
    # targets and base share one (T + 1, V, 3) block, base last: evaluation is then a single
    # product [w, 1] @ block instead of a product plus a pass adding the base
    full = all("POSITION" in t for p in parts for t in p["targets"])
    pos_block = (np.empty if full else np.zeros)((t_count + 1, total, 3), np.float32)
    pos, tpos = pos_block[t_count], pos_block[:t_count]
    has_normals = all("NORMAL" in p["attrs"] for p in parts)
    has_tnrm = has_normals and any("NORMAL" in t for p in parts for t in p["targets"])
    nrm_block = np.zeros((t_count + 1, total, 3), np.float32) if has_tnrm else None
    if nrm_block is not None:
        nrm, tnrm = nrm_block[t_count], nrm_block[:t_count]
    else:
        nrm = np.empty((total, 3), np.float32) if has_normals else None
        tnrm = None
    sets = max((sum(1 for k in p["attrs"] if k.startswith("JOINTS_")) for p in parts),
               default=0) if skinned else 0
    joints = np.zeros((total, 4 * sets), np.int64) if sets else None
    weights = np.zeros((total, 4 * sets), np.float32) if sets else None
    off = 0
    for p in parts:
        n, attrs = p["count"], p["attrs"]
        sl = slice(off, off + n)
        pos[sl] = _vec3(doc, attrs["POSITION"], n, p["where"] + ".POSITION")
        if nrm is not None:
            nrm[sl] = _vec3(doc, attrs["NORMAL"], n, p["where"] + ".NORMAL")
        for ti, target in enumerate(p["targets"]):
            if "POSITION" in target:
                tpos[ti, sl] = _vec3(doc, target["POSITION"], n, f"{p['where']}.targets[{ti}]")
            if tnrm is not None and "NORMAL" in target:
                tnrm[ti, sl] = _vec3(doc, target["NORMAL"], n, f"{p['where']}.targets[{ti}]")
        if joints is not None and weights is not None:
            for s in range(sets):
                jk, wk = f"JOINTS_{s}", f"WEIGHTS_{s}"
                if jk in attrs and wk in attrs:
                    j = doc.accessor(attrs[jk], as_float=False)
                    w = doc.accessor(attrs[wk])
                    if j.shape != (n, 4) or w.shape != (n, 4) or j.dtype.kind not in "u":
                        raise ReadError(f"{p['where']}: {jk}/{wk} must be VEC4 of {n}",
                                        doc.path)
                    joints[sl, 4 * s: 4 * s + 4] = j
                    weights[sl, 4 * s: 4 * s + 4] = w
        off += n
    tris = np.concatenate(tris_all).astype(np.int32)
    return _Geometry(pos, nrm, tpos, tnrm, tris, joints, weights, pos_block, nrm_block)


def _vec3(doc: Document, index: Any, n: int, what: str) -> np.ndarray:
    a = doc.accessor(index, view=True)  # callers copy into their own arrays
    if a.shape != (n, 3):
        raise ReadError(f"{what}: expected {n} VEC3 values, got shape {a.shape}", doc.path)
    return a


def _clip_names(doc: Document) -> list[str]:
    names: list[str] = []
    for i, anim in enumerate(doc.array("animations")):
        name = anim.get("name") if isinstance(anim, dict) else None
        name = name if isinstance(name, str) and name else f"animation_{i}"
        names.append(name if name not in names else f"{name}_{i}")
    return names


def _channel_nodes(doc: Document, index: int) -> set[tuple[int, str]]:
    anim = doc.item("animations", index)
    out = set()
    for ch in anim.get("channels", []) if isinstance(anim.get("channels"), list) else []:
        tgt = ch.get("target") if isinstance(ch, dict) else None
        if isinstance(tgt, dict) and isinstance(tgt.get("node"), int):
            doc.item("nodes", tgt["node"])  # a channel on a missing node is a broken file
            out.add((int(tgt["node"]), str(tgt.get("path"))))
    return out


def _affecting(doc: Document, parents: np.ndarray, node: int) -> tuple[set[int], list[int]]:
    """Nodes whose TRS moves ``node``'s geometry, and the skin's joints ([] if unskinned)."""
    nd = doc.item("nodes", node)
    if "skin" in nd:
        skin = doc.item("skins", nd["skin"])
        joints = skin.get("joints")
        if not isinstance(joints, list) or not joints:
            raise ReadError(f"skins[{nd['skin']}] has no joints", doc.path)
        for j in joints:
            doc.item("nodes", j)
        moved: set[int] = set()
        for j in joints:  # stop at a node already seen: O(n) for long joint chains
            moved.update(sk.ancestors(parents, j, stop=moved))
        return moved, [int(j) for j in joints]
    return set(sk.ancestors(parents, node)), []


def _select_node(doc: Document, parents: np.ndarray, mesh: Any, anim_nodes: list[set[Any]]
                 ) -> int:
    nodes = doc.array("nodes")
    cands = [i for i, n in enumerate(nodes) if isinstance(n, dict) and "mesh" in n]
    if not cands:
        raise ReadError("no node with a mesh", doc.path)

    def animated(i: int) -> bool:
        moved, _ = _affecting(doc, parents, i)
        return any((i, "weights") in s or any((m, p) in s for m in moved
                                              for p in ("translation", "rotation", "scale"))
                   for s in anim_nodes)

    def describe(i: int) -> str:
        n = nodes[i]
        m = doc.item("meshes", n["mesh"])
        tags = ["skinned"] if "skin" in n else []
        tags += ["animated"] if animated(i) else []
        return (f"node {i} {n.get('name', '')!r} (mesh {n['mesh']} {m.get('name', '')!r}"
                f"{', ' + ', '.join(tags) if tags else ''})")

    if mesh is None:
        for i in cands:
            if animated(i):
                return i
        return cands[0]
    for i in cands:  # names first, so a node literally named "2" still wins
        n = nodes[i]
        m = doc.item("meshes", n["mesh"])
        if isinstance(mesh, str) and mesh in (n.get("name"), m.get("name")):
            return i
    # an int, or a digit string from the command line, is a mesh index
    index = int(mesh) if isinstance(mesh, str) and mesh.isdigit() else mesh
    for i in cands:
        if isinstance(index, int) and not isinstance(index, bool) and nodes[i]["mesh"] == index:
            return i
    raise ReadError(f"no mesh {mesh!r}; candidates: {'; '.join(describe(i) for i in cands)}",
                    doc.path)


def _select_clips(doc: Document, clip: Any, names: list[str], affecting: list[bool]
                  ) -> list[int]:
    if clip is None:
        return [i for i, a in enumerate(affecting) if a]
    wanted = [clip] if isinstance(clip, (str, int)) else list(clip)
    out = []
    for w in wanted:
        if w in names:
            out.append(names.index(w))
        elif isinstance(w, str) and w.isdigit() and int(w) < len(names):
            out.append(int(w))
        elif isinstance(w, int) and not isinstance(w, bool) and 0 <= w < len(names):
            out.append(w)
        else:
            raise ReadError(f"no animation {w!r}; available: {', '.join(names) or '(none)'}",
                            doc.path)
    return sorted(set(out))


def _uniform_rate(keys: np.ndarray) -> float | None:
    """Rate of the grid all ``keys`` lie on, or None (irregular, or one key)."""
    if keys.size < 2:
        return None
    step = float(np.min(np.diff(keys)))
    if step <= 0:
        return None
    k = (keys - keys[0]) / step
    if np.max(np.abs(k - np.round(k))) > 1e-3:
        return None
    rate = 1.0 / step
    # float32 key times give 23.99998 for 24 fps; snap to a whole rate when that close
    return float(round(rate)) if abs(rate - round(rate)) < 1e-4 * rate else rate


def read(path: str | os.PathLike[str], *, mesh: int | str | None = None,
         clip: str | int | SequenceABC[str | int] | None = None, fps: float | None = None,
         space: str = "world", max_elements: int = DEFAULT_MAX_ELEMENTS,
         **options: Any) -> Animation:
    """Read a morph and/or skinned glTF animation.

    Parameters
    ----------
    path : path-like
    mesh : int or str, optional
        Mesh index, or node/mesh name; default the first animated mesh node.
    clip : str, int or list of them, optional
        glTF animation names (or indices) to read; default every animation moving the mesh.
    fps : float, optional
        Sample rate; default the keyframe grid when uniform, else 30.
    space : {"world", "local"}
        World space (as viewers show it) or mesh space (unskinned meshes only).
    max_elements : int
        Refuse files whose decoded arrays would exceed this many values.

    Returns
    -------
    Animation
        ``points`` float32 (n_frames, n_points, 3); ``normals`` when every primitive has
        them; one clip per glTF animation; metadata ``source``, ``mesh``, ``node``,
        ``up_axis`` "Y", ``meters_per_unit`` 1.0, ``skinned``, ``clip_times``.
    """
    p = Path(path)
    if options:
        log.debug("gltf.read: ignoring options %s", sorted(options))
    if space not in ("world", "local"):
        raise ReadError(f"space must be 'world' or 'local', got {space!r}", p)
    if fps is not None and not (np.isfinite(fps) and fps > 0):
        raise ReadError(f"fps must be > 0, got {fps!r}", p)
    doc = load_document(p, max_elements=max_elements)
    parents = sk.node_parents(doc)
    names = _clip_names(doc)
    anim_nodes = [_channel_nodes(doc, i) for i in range(len(names))]
    node_index = _select_node(doc, parents, mesh, anim_nodes)
    node = doc.item("nodes", node_index)
    doc.item("meshes", node["mesh"])  # range- and type-checks the index
    mesh_index = int(node["mesh"])
    moved, joints = _affecting(doc, parents, node_index)
    skinned = bool(joints)
    relevant = moved | {node_index}
    affecting = [any(n in relevant for n, _ in s) for s in anim_nodes]
    clip_ids = _select_clips(doc, clip, names, affecting)
    geo = _geometry(doc, mesh_index, skinned)
    n_targets = geo.target_positions.shape[0]
    default_w = _default_weights(doc, node, mesh_index, n_targets)

    channels = [sk.animation_channels(doc, i, relevant) for i in clip_ids]
    spans = []
    for chs in channels:
        keys = np.unique(np.concatenate([c.times for c in chs])) if chs else np.zeros(1)
        spans.append(keys)
    rate = fps
    if rate is None:
        rates = [_uniform_rate(k) for k in spans]
        known = {r for r in rates if r is not None}
        uniform = len(known) == 1 and all(r is not None or k.size < 2
                                          for r, k in zip(rates, spans))
        rate = known.pop() if uniform else 30.0
        if not uniform and clip_ids:
            log.info("%s: key times are not on one uniform grid; sampling at 30 fps", p)
    frame_times = []
    for keys in spans:
        # float32 key times sit a hair off the grid: a frame within 1e-3 of a key counts
        n = int(np.floor((keys[-1] - keys[0]) * rate + 1e-3)) + 1
        doc.check_elements(n * geo.positions.shape[0] * 3, "sampled frames")
        frame_times.append(keys[0] + np.arange(n) / rate)
    total_frames = sum(t.size for t in frame_times)
    doc.check_elements(total_frames * geo.positions.shape[0] * 3 * 2, "sampled frames")

    pts_parts, nrm_parts, clips, clip_times = [], [], [], []
    start = 0
    plan: list[tuple[int | None, list[sk.Channel], np.ndarray]] = list(
        zip(clip_ids, channels, frame_times)) or [(None, [], np.zeros(1))]  # static mesh
    for ci, chs, t in plan:
        # overflowing or NaN transforms/weights propagate as Inf/NaN, which Animation's
        # finiteness check then reports as one ReadError naming the frame
        with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
            pts, nrm = _evaluate(doc, parents, node_index, geo, joints, chs, t, default_w,
                                 space, n_targets)
        pts_parts.append(pts)
        nrm_parts.append(nrm)
        if ci is not None:
            clips.append(Clip(names[ci], start, start + t.size))
            clip_times.append({"name": names[ci], "animation": ci,
                               "start": float(t[0]), "stop": float(t[-1])})
        start += t.size
    points = pts_parts[0] if len(pts_parts) == 1 else np.concatenate(pts_parts)
    normals = None
    if all(n is not None for n in nrm_parts):
        normals = nrm_parts[0] if len(nrm_parts) == 1 else np.concatenate(
            [n for n in nrm_parts if n is not None])
    times = np.arange(points.shape[0], dtype=np.float64) / rate
    tris = geo.triangles
    counts = np.full(tris.shape[0], 3, np.int32)
    indices = tris.reshape(-1)
    block = _extras_block(doc, node)
    if block is not None:
        counts, indices = _regroup(block, tris, counts, indices)
        if block.get("closingKey") and points.shape[0] > 1 and len(clips) <= 1:
            points, times = points[:-1], times[:-1]
            normals = None if normals is None else normals[:-1]
            clips = [Clip(c.name, c.start, min(c.stop, points.shape[0])) for c in clips]
    for a in (points, normals):
        if a is not None:
            a.setflags(write=False)
    mesh_name = doc.item("meshes", mesh_index).get("name")
    name = node.get("name") or mesh_name or p.stem
    meta = {"source": str(p), "format": "gltf", "mesh": mesh_index, "node": node_index,
            "mesh_name": mesh_name, "node_name": node.get("name"), "up_axis": "Y",
            "meters_per_unit": 1.0, "skinned": skinned, "space": "world" if skinned else space,
            "clip_times": clip_times, "morph_targets": n_targets}
    from ..errors import AnimationError

    try:
        return Animation(points, counts, indices, times=times, frame_rate=rate,
                         normals=normals, clips=tuple(clips), name=str(name), metadata=meta)
    except AnimationError as exc:
        raise ReadError(exc.message, p) from None


def _default_weights(doc: Document, node: dict[str, Any], mesh_index: int, n: int
                     ) -> np.ndarray:
    w = node.get("weights", doc.item("meshes", mesh_index).get("weights"))
    if w is None:
        return np.zeros(n)
    try:
        arr = np.asarray(w, dtype=np.float64) if isinstance(w, list) else None
    except (TypeError, ValueError):  # strings, objects or ragged lists in place of numbers
        arr = None
    if arr is None or arr.shape != (n,) or not np.isfinite(arr).all():
        raise ReadError(f"meshes[{mesh_index}].weights: expected {n} numbers", doc.path)
    return arr


def _evaluate(doc: Document, parents: np.ndarray, node_index: int, geo: _Geometry,
              joints: list[int], chs: list[sk.Channel], t: np.ndarray, default_w: np.ndarray,
              space: str, n_targets: int) -> tuple[np.ndarray, np.ndarray | None]:
    n_verts = geo.positions.shape[0]
    wch = [c for c in chs if c.path == "weights" and c.node == node_index]
    if n_targets:
        w = np.broadcast_to(default_w, (t.size, n_targets)).astype(np.float32)
        if wch:
            sampled = sk.sample(wch[-1], t)
            if sampled.shape[1] != n_targets:
                raise ReadError(f"weights channel drives {sampled.shape[1]} targets, the mesh "
                                f"has {n_targets}", doc.path)
            w = sampled.astype(np.float32)
        w1 = np.empty((t.size, n_targets + 1), np.float32)
        w1[:, :n_targets] = w
        w1[:, n_targets] = 1.0  # the base rides along as one more target
        pts = (w1 @ geo.position_block.reshape(n_targets + 1, n_verts * 3)).reshape(
            t.size, n_verts, 3)
        nrm = None
        if geo.normals is not None:
            if geo.normal_block is not None:
                nrm = (w1 @ geo.normal_block.reshape(n_targets + 1, -1)).reshape(
                    t.size, n_verts, 3)
            else:
                nrm = np.broadcast_to(geo.normals, (t.size, n_verts, 3)).copy()
    else:
        pts = np.broadcast_to(geo.positions, (t.size, n_verts, 3)).copy()
        nrm = None if geo.normals is None else np.broadcast_to(
            geo.normals, (t.size, n_verts, 3)).copy()
    if joints and geo.joints is not None and geo.weights is not None:
        if geo.joints.size and int(geo.joints.max()) >= len(joints):
            raise ReadError(f"JOINTS_0 index {int(geo.joints.max())} >= {len(joints)} joints",
                            doc.path)
        world = sk.global_transforms(doc, parents, joints, chs, t)
        skin = doc.item("skins", doc.item("nodes", node_index)["skin"])
        if "inverseBindMatrices" in skin:
            ibm = doc.accessor(skin["inverseBindMatrices"]).astype(np.float64)
            if ibm.shape != (len(joints), 4, 4):
                raise ReadError("skin inverseBindMatrices: expected one MAT4 per joint",
                                doc.path)
            finite = np.asarray(np.isfinite(ibm).all(axis=(1, 2)))
            # a zero (or NaN) inverse bind matrix collapses or poisons every vertex it moves
            det = np.linalg.det(np.where(finite[:, None, None], ibm, 0.0)[:, :3, :3])
            bad = np.flatnonzero(~finite | (np.abs(det) <= 1e-24))
            if bad.size:
                raise ReadError(f"skin inverseBindMatrices[{int(bad[0])}] is singular or not "
                                "finite", doc.path)
        else:
            ibm = np.broadcast_to(np.eye(4), (len(joints), 4, 4))
        mats = np.stack([world[j] @ ibm[k] for k, j in enumerate(joints)], axis=1)
        return sk.skin(pts, nrm, geo.joints, geo.weights, mats)
    if space == "world":
        node_world = sk.global_transforms(doc, parents, [node_index], chs, t)[node_index]
        if not np.allclose(node_world, np.eye(4), rtol=0, atol=1e-12):
            return sk.transform(pts, nrm, node_world)
    if nrm is not None:
        sk._normalise(nrm)
    return pts, nrm


def _extras_block(doc: Document, node: dict[str, Any]) -> dict[str, Any] | None:
    extras = node.get("extras")
    block = extras.get("assetjump") if isinstance(extras, dict) else None
    return block if isinstance(block, dict) else None


def analysis_node(doc: Document) -> tuple[int, dict[str, Any], dict[str, Any]] | None:
    """``(index, node, extras.assetjump)`` of the first mesh node holding an analysis."""
    for i, node in enumerate(doc.array("nodes")):
        block = _extras_block(doc, node) if isinstance(node, dict) else None
        if block is not None and block.get("kind") == "analysis" and "mesh" in node:
            return i, node, block
    return None


def _rle(counts: np.ndarray) -> list[list[int]]:
    if counts.size == 0:
        return []
    change = np.flatnonzero(np.diff(counts)) + 1
    starts = np.concatenate([[0], change])
    lengths = np.diff(np.concatenate([starts, [counts.size]]))
    return [[int(counts[s]), int(n)] for s, n in zip(starts, lengths)]


def _regroup(block: dict[str, Any], tris: np.ndarray, counts: np.ndarray,
             indices: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Undo the fan triangulation with the polygon sizes stored in the extras."""
    rle = (block.get("topology") or {}).get("faceVertexCounts") if isinstance(
        block.get("topology"), dict) else None
    try:
        sizes, runs = np.asarray(rle, dtype=np.int64).reshape(-1, 2).T
    except (TypeError, ValueError, OverflowError):
        return counts, indices
    # every face is at least one triangle: bound the runs before expanding them (a tiny
    # file claiming 10^8 faces allocated 1.6 GB here)
    if runs.size == 0 or runs.min() < 0 or int(runs.sum()) > tris.shape[0]:
        return counts, indices
    fvc = np.repeat(sizes, runs)
    if fvc.size == 0 or fvc.min() < 3 or int((fvc - 2).sum()) != tris.shape[0]:
        return counts, indices
    first_tri = np.concatenate([[0], np.cumsum(fvc - 2)[:-1]])
    # face f with corners c0..ck was stored as (c0, c1, c2), (c0, c2, c3), ...
    corner_face = np.repeat(np.arange(fvc.size), fvc)
    local = np.arange(corner_face.size) - np.repeat(np.cumsum(fvc) - fvc, fvc)
    tri = first_tri[corner_face] + np.maximum(local - 2, 0)
    col = np.minimum(local, 2)
    out = tris[tri, col]
    return fvc.astype(np.int32), out.astype(np.int32)


# ======================================================================================
# analysis read-back
# ======================================================================================

def read_analysis(path: str | os.PathLike[str], **options: Any) -> Any:
    """Read an :class:`~assetjump.Analysis` back from a file written by :func:`write`.

    Eigenframes and the mean are recovered from the remapped morph targets
    (``F_k = target_k / scale_k``, ``mean = base - sum_k offset_k F_k``), so they match the
    written analysis to float32 rounding; everything else is exact.
    """
    from scipy import sparse

    from ..analysis.result import Analysis, LoopTable

    p = Path(path)
    doc = load_document(p, max_elements=int(options.get("max_elements", DEFAULT_MAX_ELEMENTS)))
    found = analysis_node(doc)
    if found is None:
        raise ReadError("no node with an assetjump analysis in extras.assetjump", p)
    node_index, node, b = found
    try:
        version = int(b.get("formatVersion", 0))
        if version > FORMAT_VERSION or version < 1:
            raise ReadError(f"extras.assetjump formatVersion {version} not supported "
                            f"(this reader knows 1..{FORMAT_VERSION})", p)
        geo = _geometry(doc, int(node["mesh"]), skinned=False)
        c = int(b["nComponents"])
        l = int(b["nFrames"])
        first = int(b.get("targets", {}).get("first", 0))
        n_pts = geo.positions.shape[0]
        if geo.target_positions.shape[0] < first + c:
            raise ReadError(f"mesh has {geo.target_positions.shape[0]} morph targets, the "
                            f"analysis needs {first + c}", p)
        offset = np.asarray(b["weightRemap"]["offset"], np.float64)
        scale = np.asarray(b["weightRemap"]["scale"], np.float64)
        if offset.shape != (c,) or scale.shape != (c,) or np.any(scale == 0):
            raise ReadError("extras.assetjump.weightRemap: need c offsets and non-zero scales",
                            p)
        tp = geo.target_positions[first:first + c].astype(np.float64)
        eig = tp / scale[:, None, None]
        mean = geo.positions.astype(np.float64) - np.einsum("k,kvi->vi", offset, eig)
        with np.errstate(over="ignore", invalid="ignore"):
            weights = np.asarray(b["weights"], np.float64).reshape(l, c).astype(np.float32)
        times = np.asarray(b["times"], np.float64)
        rate = float(b["frameRate"])
        if not np.isfinite(weights).all():
            raise ReadError("extras.assetjump.weights: non-finite or out-of-range values", p)
        if times.shape != (l,) or not np.isfinite(times).all() or np.any(np.diff(times) <= 0):
            raise ReadError(f"extras.assetjump.times: expected {l} increasing finite values", p)
        if not (np.isfinite(rate) and rate > 0):
            raise ReadError(f"extras.assetjump.frameRate: must be > 0, got {rate!r}", p)
        acc = b.get("accessors", {})

        # tools such as gltf-transform prune and renumber accessors referenced only from
        # extras: find them by name. Files from writers before the names (no accessor named
        # "assetjump.*") keep their stored indices, which nothing has renumbered then.
        named = {a.get("name"): i for i, a in enumerate(doc.array("accessors"))
                 if isinstance(a, dict) and str(a.get("name", "")).startswith("assetjump.")}

        def data(key: str, shape: tuple[int, ...]) -> np.ndarray | None:
            index = named.get(f"assetjump.{key}") if named else acc.get(key)
            if index is None:
                return None
            if named and key in acc and acc[key] != index:
                log.info("%s: accessor %s moved from %s to %s", p, key, acc[key], index)
            a = doc.accessor(index)
            if a.size != int(np.prod(shape)):
                raise ReadError(f"extras.assetjump.accessors.{key}: expected {shape} values", p)
            return a.reshape(shape)

        cv = int(b.get("nVelocityComponents", 0))
        vmean = data("velocityMean", (n_pts, 3))
        veig = data("velocityEigenframes", (cv, n_pts, 3))
        vw = data("velocityWeights", (l, cv))
        if vmean is None or veig is None or vw is None:
            cv = 0
            vmean = np.zeros((n_pts, 3), np.float32)
            veig = np.zeros((0, n_pts, 3), np.float32)
            vw = np.zeros((l, 0), np.float32)
        normal_mean = data("normalMean", (n_pts, 3))
        normal_offsets = None
        if normal_mean is not None and geo.target_normals is not None:
            normal_offsets = (geo.target_normals[first:first + c].astype(np.float64)
                              / scale[:, None, None]).astype(np.float32)
        jm = b["jumpMap"]
        data_ = _list_array(jm["data"], np.float64, "jumpMap.data", p)
        cols = _list_array(jm["indices"], np.int64, "jumpMap.indices", p)
        indptr = _list_array(jm["indptr"], np.int64, "jumpMap.indptr", p)
        what = "extras.assetjump.jumpMap"
        if indptr.size != l + 1:
            raise ReadError(f"{what}: the jump map's index pointer has {indptr.size} entries, "
                            f"expected {l + 1}", p)
        if (indptr[0] != 0 or np.any(np.diff(indptr) < 0) or indptr[-1] != data_.size
                or cols.size != data_.size):
            raise ReadError(f"{what}: the jump map is not a valid {l} x {l} CSR matrix", p)
        if cols.size and (cols.min() < 0 or cols.max() >= l):
            raise ReadError(f"{what}: jump map column index outside [0, {l})", p)
        if not np.isfinite(data_).all() or np.any(data_ < 0):
            raise ReadError(f"{what}: jump map probabilities must be finite and >= 0", p)
        jump = sparse.csr_matrix((data_, cols.astype(np.int32), indptr.astype(np.int32)),
                                 shape=(l, l))
        lt = b["loopTable"]
        lengths = _list_array(lt["lengths"], np.int64, "loopTable.lengths", p)
        costs = _list_array(lt["costs"], np.float64, "loopTable.costs", p)
        offsets = _list_array(lt["jumpOffsets"], np.int64, "loopTable.jumpOffsets", p)
        raw = lt["jumps"]
        if not isinstance(raw, list) or not all(isinstance(j, list) and len(j) == 2
                                                for j in raw):
            raise ReadError("extras.assetjump.loopTable.jumps: expected [from, to] pairs", p)
        ljumps = _list_array([v for j in raw for v in j], np.int64, "loopTable.jumps",
                             p).reshape(-1, 2)
        if (costs.size != lengths.size or offsets.size != lengths.size + 1
                or ljumps.ndim != 2 or ljumps.shape[1] != 2 or offsets[0] != 0
                or np.any(np.diff(offsets) < 0) or offsets[-1] != ljumps.shape[0]
                or (ljumps.size and (ljumps.min() < 0 or ljumps.max() >= l))):
            raise ReadError("extras.assetjump.loopTable: the loop table's lengths, costs, "
                            "jumpOffsets and jumps do not fit together (or a jump leaves the "
                            "frames)", p)
        loops = LoopTable(lengths.astype(np.int32), costs, offsets.astype(np.int32),
                          ljumps.astype(np.int32), int(lt["maxLength"]))
        tris = geo.triangles
        counts, indices = _regroup(b, tris, np.full(tris.shape[0], 3, np.int32),
                                   tris.reshape(-1))
        return Analysis(
            mean=mean.astype(np.float32), eigenframes=eig.astype(np.float32), weights=weights,
            eigenvalues=np.asarray(b.get("eigenvalues", np.zeros(c)), np.float64),
            explained_variance=np.asarray(b.get("explainedVariance", np.zeros(c)), np.float64),
            velocity_mean=vmean, velocity_eigenframes=veig, velocity_weights=vw,
            normal_mean=normal_mean, normal_offsets=normal_offsets, jump_map=jump,
            loop_table=loops, errors=b.get("errors", {}),
            compression_ratio=float(b.get("compressionRatio", 0.0)),
            clips=tuple(Clip.from_json(x) for x in b.get("clips", [])),
            topology=Topology(counts, indices),
            times=times, frame_rate=rate,
            options=b.get("options", {}), diagnostics=b.get("diagnostics", {}),
            metadata={**b.get("metadata", {}), "source": str(p), "node": node_index},
            name=str(b.get("name", p.stem)),
        )
    except AssetJumpError as exc:
        if isinstance(exc, ReadError):
            raise
        raise ReadError(exc.message, p) from None
    except (KeyError, TypeError, ValueError, AttributeError, IndexError, OverflowError) as exc:
        raise ReadError(f"extras.assetjump: malformed analysis block ({type(exc).__name__}: "
                        f"{exc})", p) from None


def _list_array(value: Any, dtype: Any, what: str, path: Path) -> np.ndarray:
    """A 1-D array from a JSON list of numbers, or a ReadError naming the field."""
    if not isinstance(value, list) or not all(
            isinstance(v, (int, float)) and not isinstance(v, bool) for v in value):
        raise ReadError(f"extras.assetjump.{what}: expected an array of numbers", path)
    with np.errstate(over="ignore", invalid="ignore"):
        arr = np.asarray(value, dtype=np.float64)
    if np.dtype(dtype).kind in "iu":
        # int32 on the way in (CSR and loop-table indices): [-2^31, 2^31)
        if not np.isfinite(arr).all() or np.any(arr != np.round(arr)) or (
                arr.size and (arr.max() >= 2**31 or arr.min() < -(2**31))):
            raise ReadError(f"extras.assetjump.{what}: expected integers", path)
    return arr.astype(dtype)


# ======================================================================================
# writing
# ======================================================================================

def _jsonable(value: Any) -> Any:
    def finite(o: Any) -> Any:
        # glTF JSON has no NaN/Infinity: non-finite metrics become null
        if isinstance(o, float):
            return o if np.isfinite(o) else None
        if isinstance(o, dict):
            return {k: finite(v) for k, v in o.items()}
        if isinstance(o, list):
            return [finite(v) for v in o]
        return o

    return finite(jsonable(value))


def _remap(weights: np.ndarray, *extra: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-component ``(offset, scale)`` mapping the weights' range onto [0, 1]."""
    allw = np.concatenate([np.asarray(w, np.float64) for w in (weights, *extra)], axis=0)
    lo = allw.min(axis=0) if allw.shape[0] else np.zeros(allw.shape[1])
    hi = allw.max(axis=0) if allw.shape[0] else np.ones(allw.shape[1])
    scale = hi - lo
    scale[scale <= 0] = 1.0  # constant component: any scale works, keep the target as is
    # the float32 values stored in JSON are the ones the reader divides by
    return lo.astype(np.float32).astype(np.float64), scale.astype(np.float32).astype(np.float64)


def _influences(weights: np.ndarray, offset: np.ndarray, scale: np.ndarray) -> np.ndarray:
    u = (np.asarray(weights, np.float64) - offset) / scale
    return np.clip(u, 0.0, 1.0).astype(np.float32)


def _unit(v: np.ndarray) -> np.ndarray:
    v = np.asarray(v, np.float64)
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    out = np.where(n > 1e-12, v / np.where(n > 1e-12, n, 1.0), 0.0)
    bad = (n[..., 0] <= 1e-12)
    out[bad] = (0.0, 0.0, 1.0)
    return out.astype(np.float32)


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


def _weights_animation(b: Builder, name: str, times: np.ndarray, influences: np.ndarray
                       ) -> dict[str, Any]:
    t = np.asarray(times, np.float64)
    t = (t - t[0]).astype(np.float32)
    inp = b.accessor(t, minmax=True)
    out = b.accessor(np.ascontiguousarray(influences, np.float32).reshape(-1))
    return {"name": name, "samplers": [{"input": inp, "interpolation": "LINEAR", "output": out}],
            "channels": [{"sampler": 0, "target": {"node": 0, "path": "weights"}}]}


def _analysis_parts(an: Any, offset: np.ndarray, scale: np.ndarray
                    ) -> tuple[np.ndarray, np.ndarray | None, np.ndarray, np.ndarray | None]:
    eig = an.eigenframes.astype(np.float64)
    base = an.mean.astype(np.float64) + np.einsum("k,kvi->vi", offset, eig)
    tpos = eig * scale[:, None, None]
    if an.normal_mean is not None and an.normal_offsets is not None:
        no = an.normal_offsets.astype(np.float64)
        base_n = _unit(an.normal_mean.astype(np.float64) + np.einsum("k,kvi->vi", offset, no))
        tnrm = (no * scale[:, None, None]).astype(np.float32)
    else:
        topo = an.topology
        base_n = vertex_normals(base.astype(np.float32), topo)
        base_n = _unit(base_n)
        tnrm = None
    return base.astype(np.float32), base_n, tpos.astype(np.float32), tnrm


def _csr_json(jm: Any, costs: list[float] | None = None) -> dict[str, Any]:
    m = jm.tocsr()
    m.sort_indices()
    out = {"format": "csr", "shape": [int(m.shape[0]), int(m.shape[1])],
           "indptr": m.indptr.astype(np.int64).tolist(),
           "indices": m.indices.astype(np.int64).tolist(),
           "data": m.data.astype(np.float64).tolist()}
    if costs is not None:
        out["costs"] = costs
    return out


def _loops_json(lt: Any) -> dict[str, Any]:
    return {"maxLength": int(lt.max_length), "lengths": np.asarray(lt.lengths).tolist(),
            "costs": np.asarray(lt.costs, np.float64).tolist(),
            "jumpOffsets": np.asarray(lt.jump_offsets).tolist(),
            "jumps": np.asarray(lt.jumps).reshape(-1, 2).tolist()}


def _player_block(an: Any) -> dict[str, Any]:
    """What a browser needs besides the jump map to replay ``assetjump.generate``.

    The defaults of :func:`assetjump.generate` (blend, blend mode, max blend, rng), the
    history length it resolves from the analysis, the portable PCG32 stream and the walk's
    survival window. The exact procedure is the docstring of
    :mod:`assetjump.synthesis.walk`.
    """
    import inspect

    out: dict[str, Any] = {"spec": "assetjump.synthesis.walk"}
    try:
        from ..synthesis import generate
        from ..synthesis import steering as _steering
        from ..synthesis import walk as _walk
        from ..synthesis._rng import STREAM
    except ImportError as exc:  # synthesis engine absent: the block stays minimal
        log.debug("no synthesis engine for the player block: %s", exc)
        return out
    defaults = {}
    for name, par in inspect.signature(generate).parameters.items():
        if par.default is not inspect.Parameter.empty and (
                par.default is None or isinstance(par.default, (bool, int, float, str))):
            defaults[name] = par.default
    opts = dict(an.options or {})
    out.update({
        "generateDefaults": defaults,
        "history": int(opts.get("history", 3)),
        "window": int(getattr(_walk, "WINDOW", 32)),
        # steering's per-move time cost (steering.STEP): the web player's cost-to-go needs it
        "steerStep": float(getattr(_steering, "STEP", 0.0)),
        "rng": {"algorithm": "pcg32", "reference": "pcg_basic.c pcg32_srandom_r",
                "initstate": "seed mod 2**64", "initseq": int(STREAM),
                "uniform": "(out + 0.5) / 2**32"},
    })
    return _jsonable(out)


def _jump_costs(an: Any) -> list[float] | None:
    """Transition costs aligned with the CSR entries of the jump map (None if unknown)."""
    try:
        from ..synthesis.walk import transition_cost_matrix

        costs = transition_cost_matrix(an).tocsr()
    except Exception as exc:  # costs are a convenience for players, never fatal
        log.debug("no transition costs for %s: %s", an.name, exc)
        return None
    costs.sort_indices()
    jm = an.jump_map.tocsr()
    jm.sort_indices()
    if not (np.array_equal(costs.indptr, jm.indptr) and np.array_equal(costs.indices,
                                                                        jm.indices)):
        return None
    data = np.asarray(costs.data, np.float64)
    return data.tolist() if np.isfinite(data).all() else None


def _analysis_block(an: Any, offset: np.ndarray, scale: np.ndarray,
                    accessors: dict[str, int]) -> dict[str, Any]:
    return {
        "formatVersion": FORMAT_VERSION, "kind": "analysis", "generator": GENERATOR,
        "name": an.name, "frameRate": float(an.frame_rate), "nFrames": an.n_frames,
        "nPoints": an.n_points, "nComponents": an.n_components,
        "nVelocityComponents": an.n_velocity_components,
        "targets": {"first": 0, "count": an.n_components},
        "weightRemap": {"offset": f32_list(offset), "scale": f32_list(scale)},
        "weights": np.asarray(an.weights, np.float32).astype(str).astype(float).tolist()
        if an.weights.size else [[] for _ in range(an.n_frames)],
        "times": np.asarray(an.times, np.float64).tolist(),
        "clips": [c.to_json() for c in an.clips],
        "jumpMap": _csr_json(an.jump_map, _jump_costs(an)),
        "loopTable": _loops_json(an.loop_table),
        "eigenvalues": np.asarray(an.eigenvalues, np.float64).tolist(),
        "explainedVariance": np.asarray(an.explained_variance, np.float64).tolist(),
        "errors": _jsonable(an.errors), "compressionRatio": float(an.compression_ratio),
        "options": _jsonable(an.options), "diagnostics": _jsonable(an.diagnostics),
        "metadata": _jsonable(an.metadata), "player": _player_block(an),
        "topology": {"faceVertexCounts": _rle(an.topology.face_vertex_counts)},
        "accessors": accessors,
    }


def _write_analysis(an: Any, path: Path, binary: bool) -> None:
    offset, scale = _remap(an.weights)
    base, base_n, tpos, tnrm = _analysis_parts(an, offset, scale)
    doc = _doc(an.name)
    b = Builder(doc)
    tris = an.topology.triangles()
    names = [f"eigenframe_{k + 1}" for k in range(an.n_components)]
    u = _influences(an.weights, offset, scale)
    _morph_mesh(b, an.name, base, base_n, tpos, tnrm, tris, names, u[0] if u.size else [])
    acc: dict[str, int] = {}
    if an.n_velocity_components:
        acc["velocityMean"] = b.accessor(an.velocity_mean.astype(np.float32),
                                         name="assetjump.velocityMean")
        acc["velocityEigenframes"] = b.accessor(
            an.velocity_eigenframes.astype(np.float32).reshape(-1, 3),
            name="assetjump.velocityEigenframes")
        acc["velocityWeights"] = b.accessor(an.velocity_weights.astype(np.float32).reshape(-1),
                                            name="assetjump.velocityWeights")
    if an.normal_mean is not None:
        acc["normalMean"] = b.accessor(an.normal_mean.astype(np.float32),
                                       name="assetjump.normalMean")
    if an.n_components:
        doc["animations"] = [
            _weights_animation(b, c.name, an.times[c.start:c.stop], u[c.start:c.stop])
            for c in an.clip_ranges()]
    doc["nodes"] = [{"name": an.name, "mesh": 0,
                     "extras": {"assetjump": _analysis_block(an, offset, scale, acc)}}]
    b.write(path, binary=binary)


def _write_sequence(seq: Any, path: Path, binary: bool, bake: str) -> None:
    an = seq.analysis
    if bake == "points":
        pts = an.reconstruct_points(seq.weights)
        nrm = None
        if an.normal_mean is not None and an.normal_offsets is not None:
            c, n = an.n_components, an.n_points
            flat = np.asarray(seq.weights, np.float32) @ an.normal_offsets.reshape(c, n * 3)
            nrm = _unit(flat.reshape(-1, n, 3) + an.normal_mean)
        anim = Animation(pts, an.topology.face_vertex_counts, an.topology.face_vertex_indices,
                         frame_rate=seq.frame_rate, normals=nrm, name=f"{an.name}_sequence",
                         metadata=dict(an.metadata))
        _write_points(anim, path, binary, extra=_sequence_block(seq, bake, None, None))
        return
    offset, scale = _remap(an.weights, seq.weights)
    base, base_n, tpos, tnrm = _analysis_parts(an, offset, scale)
    doc = _doc(f"{an.name}_sequence")
    b = Builder(doc)
    names = [f"eigenframe_{k + 1}" for k in range(an.n_components)]
    u = _influences(seq.weights, offset, scale)
    times = seq.times
    if seq.is_loop and seq.n_frames > 1:
        u = np.concatenate([u, u[:1]])  # closing key: engines loop without a jump
        times = np.append(times, seq.n_frames / seq.frame_rate)
    _morph_mesh(b, an.name, base, base_n, tpos, tnrm, an.topology.triangles(), names,
                u[0] if u.size else [])
    if an.n_components:
        doc["animations"] = [_weights_animation(b, "sequence", times, u)]
    doc["nodes"] = [{"name": f"{an.name}_sequence", "mesh": 0,
                     "extras": {"assetjump": _sequence_block(seq, bake, offset, scale)}}]
    b.write(path, binary=binary)


def _sequence_block(seq: Any, bake: str, offset: np.ndarray | None,
                    scale: np.ndarray | None) -> dict[str, Any]:
    tr = seq.transitions
    block: dict[str, Any] = {
        "formatVersion": FORMAT_VERSION, "kind": "sequence", "generator": GENERATOR,
        "bake": bake, "frameRate": float(seq.frame_rate), "nFrames": seq.n_frames,
        "nComponents": seq.analysis.n_components, "isLoop": bool(seq.is_loop),
        "closingKey": bool(seq.is_loop and seq.n_frames > 1),
        "seed": None if seq.seed is None else int(seq.seed),
        "sourceFrames": np.asarray(seq.source_frames, np.int64).tolist(),
        "transitions": {k: np.asarray(tr[k]).tolist() for k in tr.dtype.names or ()},
        "options": _jsonable(seq.options),
        "analysis": {"name": seq.analysis.name, "nFrames": seq.analysis.n_frames,
                     "clips": [c.to_json() for c in seq.analysis.clips]},
    }
    if offset is not None and scale is not None:
        block["weightRemap"] = {"offset": f32_list(offset), "scale": f32_list(scale)}
    return block


def _write_points(anim: Animation, path: Path, binary: bool,
                  extra: dict[str, Any] | None = None) -> None:
    n = anim.n_frames
    n_t = n - 1
    if n * n_t > MAX_POINT_BAKE_KEYS:
        raise WriteError(f"bake='points' of {n} frames needs {n * n_t} morph weights, above "
                         f"{MAX_POINT_BAKE_KEYS}; write an analysis or a weights sequence",
                         path)
    pts = anim.points
    nrm = anim.normals_or_computed()
    base = pts[0]
    tpos = pts[1:] - base
    base_n = _unit(nrm[0])
    tnrm = (_unit(nrm[1:]) - base_n).astype(np.float32) if n_t else None
    doc = _doc(anim.name)
    b = Builder(doc)
    tris = anim.topology.triangles()
    _morph_mesh(b, anim.name, base, base_n, tpos, tnrm, tris,
                [f"frame_{i}" for i in range(1, n)], np.zeros(n_t))
    closing = bool(extra and extra.get("closingKey"))
    if n_t:
        anims = []
        for clip in anim.clip_ranges():
            frames = np.arange(clip.start, clip.stop)
            times = anim.times[frames]
            if closing:
                frames = np.append(frames, frames[0])
                times = np.append(times, times[-1] + 1.0 / anim.frame_rate)
            keys = np.arange(frames.size)
            hot = frames > 0  # frame 0 is the base: all influences zero
            flat = keys[hot] * n_t + (frames[hot] - 1)
            t = (times - times[0]).astype(np.float32)
            inp = b.accessor(t, minmax=True)
            out = b.sparse_accessor(frames.size * n_t, 1, flat, np.ones(flat.size))
            anims.append({"name": clip.name,
                          "samplers": [{"input": inp, "interpolation": "LINEAR", "output": out}],
                          "channels": [{"sampler": 0, "target": {"node": 0, "path": "weights"}}]})
        doc["animations"] = anims
    block = extra or {
        "formatVersion": FORMAT_VERSION, "kind": "animation", "generator": GENERATOR,
        "bake": "points", "name": anim.name, "frameRate": anim.frame_rate, "nFrames": n,
        "clips": [c.to_json() for c in anim.clips], "metadata": _jsonable(anim.metadata),
    }
    block["topology"] = {"faceVertexCounts": _rle(anim.face_vertex_counts)}
    doc["nodes"] = [{"name": anim.name, "mesh": 0, "extras": {"assetjump": block}}]
    b.write(path, binary=binary)


def write(obj: Any, path: str | os.PathLike[str], *, bake: str | None = None,
          **options: Any) -> None:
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
    """
    from ..analysis.result import Analysis
    from ..synthesis.sequence import Sequence

    p = Path(path)
    binary = p.suffix.lower() == ".glb"
    if options:
        log.debug("gltf.write: ignoring options %s", sorted(options))
    if bake not in (None, "weights", "points"):
        raise WriteError(f"bake must be 'weights' or 'points', got {bake!r}", p)
    if isinstance(obj, Sequence):
        _write_sequence(obj, p, binary, bake or "weights")
    elif isinstance(obj, Analysis):
        _write_analysis(obj, p, binary)
    elif isinstance(obj, Animation):
        if bake == "weights":
            raise WriteError("an Animation has no eigenframes to bake weights over; use "
                             "bake='points' or write an analysis", p)
        _write_points(obj, p, binary)
    else:
        raise WriteError(f"glTF cannot store {type(obj).__name__}", p)


# ======================================================================================
# validation
# ======================================================================================

def schema_path() -> Path:
    """The JSON Schema of the ``node.extras.assetjump`` block."""
    return Path(__file__).resolve().parents[1] / "schemas" / "gltf" / SCHEMA_NAME


def _tools_dir() -> Path | None:
    env = os.environ.get("ASSETJUMP_GLTF_TOOLS")
    cands = [Path(env)] if env else []
    cands.append(Path(__file__).resolve().parents[2] / "tests" / "js")
    for c in cands:
        if (c / "validate.mjs").is_file() and (c / "node_modules" / "gltf-validator").is_dir():
            return c
    return None


def khronos_validate(path: Path) -> list[dict[str, Any]] | None:
    """Messages of the Khronos validator (errors and warnings), or None when unavailable.

    Runs ``validate.mjs`` with node from ``$ASSETJUMP_GLTF_TOOLS`` or the source tree's
    ``tests/js`` (with ``npm ci`` done there).
    """
    out = khronos_validate_many([path])
    return None if out is None else out[0]


def khronos_validate_many(paths: SequenceABC[Path]) -> list[list[dict[str, Any]]] | None:
    """:func:`khronos_validate` for several files with one node process."""
    node = shutil.which("node")
    tools = _tools_dir()
    if node is None or tools is None:
        return None
    try:
        proc = subprocess.run([node, str(tools / "validate.mjs"), *map(str, paths)],
                              capture_output=True, text=True, timeout=300, check=False)
    except (OSError, subprocess.TimeoutExpired) as exc:
        return [[{"severity": "error", "code": "VALIDATOR_FAILED",
                  "message": f"could not run the Khronos validator: {exc}"}] for _ in paths]
    try:
        reports = json.loads(proc.stdout)
        if not isinstance(reports, list) or len(reports) != len(paths):
            raise ValueError("one report per file expected")
    except ValueError:
        return [[{"severity": "error", "code": "VALIDATOR_FAILED",
                  "message": f"Khronos validator failed: {proc.stderr.strip()[:500]}"}]
                for _ in paths]
    result = []
    for report in reports:
        out = []
        issues = report.get("issues", {}) if isinstance(report, dict) else {}
        for m in issues.get("messages", []):
            sev = {0: "error", 1: "warning"}.get(m.get("severity"))
            if sev is not None:
                where = f" at {m['pointer']}" if m.get("pointer") else ""
                out.append({"severity": sev, "code": str(m.get("code")),
                            "message": f"{m.get('message')}{where}"})
        result.append(out)
    return result


def extras_messages(path: Path) -> list[dict[str, Any]]:
    """Check every ``node.extras.assetjump`` block against the schema and the mesh."""
    out: list[dict[str, Any]] = []

    def err(code: str, msg: str) -> None:
        out.append({"severity": "error", "code": code, "message": msg})

    try:
        doc = load_document(path)
    except ReadError as exc:
        return [{"severity": "error", "code": "ASSETJUMP_UNREADABLE", "message": exc.message}]
    try:
        import jsonschema
    except ImportError:  # jsonschema is a test extra; the consistency checks still run
        jsonschema = None
        out.append({"severity": "warning", "code": "ASSETJUMP_SCHEMA_SKIPPED",
                    "message": "jsonschema is not installed; extras not checked against the "
                               "schema"})
    schema = json.loads(schema_path().read_text(encoding="utf-8"))
    for i, node in enumerate(doc.array("nodes")):
        block = _extras_block(doc, node) if isinstance(node, dict) else None
        if block is None:
            continue
        where = f"/nodes/{i}/extras/assetjump"
        if jsonschema is not None:
            validator = jsonschema.Draft202012Validator(schema)
            for e in sorted(validator.iter_errors(block), key=lambda e: list(e.path)):
                loc = "/".join(str(x) for x in e.path)
                err("ASSETJUMP_SCHEMA", f"{where}/{loc}: {e.message}")
        try:
            _consistency(doc, node, block, where, err)
        except (ReadError, KeyError, TypeError, ValueError) as exc:
            err("ASSETJUMP_INCONSISTENT", f"{where}: {exc}")
    return out


def _consistency(doc: Document, node: dict[str, Any], b: dict[str, Any], where: str,
                 err: Any) -> None:
    if "mesh" not in node:
        err("ASSETJUMP_NO_MESH", f"{where}: the node has no mesh")
        return
    mesh = doc.item("meshes", node["mesh"])
    prims = mesh.get("primitives", [])
    n_targets = len(prims[0].get("targets", [])) if prims else 0
    kind = b.get("kind")
    if kind == "analysis":
        l, c = int(b["nFrames"]), int(b["nComponents"])
        if n_targets < c:
            err("ASSETJUMP_TARGETS", f"{where}: {c} components but {n_targets} morph targets")
        if len(b["weights"]) != l or any(len(r) != c for r in b["weights"]):
            err("ASSETJUMP_WEIGHTS", f"{where}/weights: expected {l} rows of {c}")
        jm = b["jumpMap"]
        if jm["shape"] != [l, l] or len(jm["indptr"]) != l + 1 or \
                len(jm["indices"]) != len(jm["data"]) or jm["indptr"][-1] != len(jm["data"]):
            err("ASSETJUMP_JUMPMAP", f"{where}/jumpMap: not a {l}x{l} CSR matrix")
        elif jm["indices"] and (min(jm["indices"]) < 0 or max(jm["indices"]) >= l):
            err("ASSETJUMP_JUMPMAP", f"{where}/jumpMap: column index out of range")
        lt = b["loopTable"]
        if len(lt["jumpOffsets"]) != len(lt["lengths"]) + 1 or \
                lt["jumpOffsets"][-1] != len(lt["jumps"]):
            err("ASSETJUMP_LOOPS", f"{where}/loopTable: offsets do not match jumps")
        if len(b["times"]) != l:
            err("ASSETJUMP_TIMES", f"{where}/times: expected {l} values")
        for clip in b["clips"]:
            if not 0 <= clip["start"] < clip["stop"] <= l:
                err("ASSETJUMP_CLIPS", f"{where}/clips: {clip['name']!r} outside [0, {l})")
        from . import read_analysis as facade_read_analysis

        try:  # what synthesis needs (rows sum to 1, finite values, playable loops)
            facade_read_analysis(doc.path)
        except AssetJumpError as exc:
            err("ASSETJUMP_ANALYSIS", f"{where}: {exc.message}")
    if "weightRemap" in b:
        c = int(b.get("nComponents", 0))
        if len(b["weightRemap"]["offset"]) != c or len(b["weightRemap"]["scale"]) != c:
            err("ASSETJUMP_REMAP", f"{where}/weightRemap: expected {c} offsets and scales")
        elif any(s == 0 for s in b["weightRemap"]["scale"]):
            err("ASSETJUMP_REMAP", f"{where}/weightRemap: zero scale")
    for key, idx in (b.get("accessors") or {}).items():
        try:
            doc.accessor_info(idx)
        except ReadError as exc:
            err("ASSETJUMP_ACCESSOR", f"{where}/accessors/{key}: {exc.message}")


def validate(path: str | os.PathLike[str], **options: Any) -> list[dict[str, Any]]:
    """Validate a glTF file: Khronos validator (when available) plus the extras checks.

    Returns
    -------
    list of dict
        ``{"severity": "error" | "warning", "code", "message"}``. When node or the
        validator package is missing, one warning ``KHRONOS_VALIDATOR_UNAVAILABLE`` says so.
    """
    p = Path(path)
    out = khronos_validate(p)
    if out is None:
        out = [{"severity": "warning", "code": "KHRONOS_VALIDATOR_UNAVAILABLE",
                "message": "node or the npm package gltf-validator is not available "
                           "(run 'npm ci --prefix tests/js' or set ASSETJUMP_GLTF_TOOLS)"}]
    return out + extras_messages(p)

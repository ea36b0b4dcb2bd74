"""Reading glTF scenes: mesh parts, morph weights, node transforms and skins, sampled."""

from __future__ import annotations

import logging
import os
from collections.abc import Sequence as SequenceABC
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ...animation import Animation, Clip
from ...errors import ReadError
from . import skin as sk
from .accessors import DEFAULT_MAX_ELEMENTS, Document, load_document

log = logging.getLogger("assetjump.formats.gltf")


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
            from .accessors import compression_message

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
        World space (as viewers show it, default) or mesh space (unskinned meshes only);
        the same option name as USD's reader (``world_space=`` is refused).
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
    if "world_space" in options:
        raise ReadError("the option world_space= is space= (space='world' or space='local'), "
                        "the same name as for USD", p)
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
    from ...errors import AnimationError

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

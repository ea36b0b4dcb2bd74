"""Reading glTF scenes: mesh parts, morph weights, node transforms and skins, sampled."""

from __future__ import annotations

import logging
import os
from collections.abc import Sequence as SequenceABC
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from scipy import sparse

from ..._blas import single_threaded
from ...animation import Animation, Clip, Part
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
    # per primitive with triangles: (index, first vertex, vertex count, first triangle,
    # triangle count, material)
    primitives: list[tuple[int, int, int, int, int, int | None]]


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


def _geometry(doc: Document, mesh_index: int | list[int], n_joints: int = 0) -> _Geometry:
    """Merged vertices and triangles of a mesh, or of several meshes joined in the given
    order (an analysis asset's part meshes: one block, no second copy); skin attributes
    read when ``n_joints`` (the joint count they are checked against)."""
    skinned = n_joints > 0
    indices = mesh_index if isinstance(mesh_index, list) else [mesh_index]
    listed: list[tuple[int, int, Any]] = []
    for mi in indices:
        prims = doc.item("meshes", mi).get("primitives")
        if not isinstance(prims, list) or not prims:
            raise ReadError(f"meshes[{mi}] has no primitives", doc.path)
        listed.extend((mi, pi, prim) for pi, prim in enumerate(prims))
    parts: list[dict[str, Any]] = []
    seen: dict[tuple[Any, ...], int] = {}
    tris_all: list[np.ndarray] = []
    records: list[tuple[int, int, int, int, int, int | None]] = []
    with_triangles: set[int] = set()
    n_tris = 0
    n_targets: int | None = None
    total = 0
    for mi, pi, prim in listed:
        where = f"meshes[{mi}].primitives[{pi}]"
        if not isinstance(prim, dict) or not isinstance(prim.get("attributes"), dict):
            raise ReadError(f"{where}: malformed primitive", doc.path)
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
            first = "mesh's first primitive" if len(indices) == 1 else "first part mesh"
            raise ReadError(f"{where}: {len(targets)} morph targets, the {first} has "
                            f"{n_targets}", doc.path)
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
            with_triangles.add(mi)
            tris_all.append(tris + offset)
            material = prim.get("material")
            records.append((pi, offset, count, n_tris, tris.shape[0],
                            material if isinstance(material, int)
                            and not isinstance(material, bool) else None))
            n_tris += tris.shape[0]
    for mi in indices:
        if mi not in with_triangles:
            raise ReadError(f"meshes[{mi}] has no triangle primitives", doc.path)
    t_count = n_targets or 0
    doc.check_elements(total * 3 * (t_count + 2),
                       f"meshes[{', '.join(map(str, indices))}] vertices")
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
        for semantic, block in (("POSITION", tpos), ("NORMAL", tnrm)):
            if block is None:
                continue
            run = None
            if all(semantic in t for t in p["targets"]):
                # a writer's targets back to back: one view, one copy
                run = doc.accessor_run([t[semantic] for t in p["targets"]])
            if run is not None and run.shape[1:] == (n, 3):
                block[:, sl] = run
                continue
            for ti, target in enumerate(p["targets"]):
                if semantic in target:
                    block[ti, sl] = _vec3(doc, target[semantic], n,
                                          f"{p['where']}.targets[{ti}]")
        if joints is not None and weights is not None:
            for s in range(sets):
                jk, wk = f"JOINTS_{s}", f"WEIGHTS_{s}"
                if jk in attrs and wk in attrs:
                    j = doc.accessor(attrs[jk], as_float=False)
                    w = doc.accessor(attrs[wk])
                    if j.shape != (n, 4) or w.shape != (n, 4) or j.dtype.kind not in "u":
                        raise ReadError(f"{p['where']}: {jk}/{wk} must be VEC4 of {n}",
                                        doc.path)
                    _check_skin_attributes(doc, j, w, n_joints, p["where"], attrs, s)
                    joints[sl, 4 * s: 4 * s + 4] = j
                    weights[sl, 4 * s: 4 * s + 4] = w
        off += n
    tris = np.concatenate(tris_all).astype(np.int32)
    if joints is not None and weights is not None:
        joints[joints >= n_joints] = 0  # weightless slots may hold anything: point them at 0
        weights = _normalised_weights(weights)
    return _Geometry(pos, nrm, tpos, tnrm, tris, joints, weights, pos_block, nrm_block,
                     records)


def _check_skin_attributes(doc: Document, joints: np.ndarray, weights: np.ndarray,
                           n_joints: int, where: str, attrs: dict[str, Any], s: int) -> None:
    """Refuse NaN, infinite or negative weights and weighted joints outside the skin."""
    wk, jk = f"WEIGHTS_{s}", f"JOINTS_{s}"
    bad = ~np.isfinite(weights) | (weights < 0)
    if bad.any():
        v, c = (int(x) for x in np.argwhere(bad)[0])
        raise ReadError(f"{where}.attributes.{wk} (accessor {attrs[wk]}): weight "
                        f"{float(weights[v, c])!r} at vertex {v} (weights must be finite and "
                        ">= 0)", doc.path)
    out = (joints >= n_joints) & (weights > 0)
    if out.any():
        v, c = (int(x) for x in np.argwhere(out)[0])
        raise ReadError(f"{where}.attributes.{jk} (accessor {attrs[jk]}): joint "
                        f"{int(joints[v, c])} at vertex {v} is beyond the skin's {n_joints} "
                        "joints", doc.path)


def _normalised_weights(weights: np.ndarray) -> np.ndarray:
    """Weights divided by their sum per vertex, as three.js's ``normalizeSkinWeights``.

    A vertex whose weights are all zero is bound to its first joint slot (three.js does
    the same), so no vertex collapses to the origin.
    """
    total = weights.sum(axis=1, dtype=np.float64)
    zero = total <= 0
    out = (weights / np.where(zero, 1.0, total)[:, None]).astype(np.float32)
    out[zero, 0] = 1.0
    return out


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


_TRS = ("translation", "rotation", "scale")
MIN_KEY_RATE = 10.0
"""Key grids sparser than this (RiggedFigure: 2 keys 1.25 s apart) are sampled at 30 fps."""
DEFAULT_RATE = 30.0


def _moved_by(doc: Document, parents: np.ndarray, node: int, anim_nodes: list[set[Any]],
              n_targets: int) -> list[bool]:
    """Per animation: does it move ``node``'s world-space geometry?

    It does when a channel drives the node's morph weights (the mesh has targets), or the
    TRS of the node or an ancestor (unskinned), or of a skin joint or a joint's ancestor.
    """
    moved, _ = _affecting(doc, parents, node)
    return [any((n == node and p == "weights" and n_targets > 0) or (p in _TRS and n in moved)
                for n, p in s) for s in anim_nodes]


def _scene_mesh_nodes(doc: Document, parents: np.ndarray) -> list[int]:
    """Mesh nodes of the default scene, depth first (roots in scene order, then children).

    Without scenes, every root node in index order stands in for the scene.
    """
    nodes = doc.array("nodes")
    scenes = doc.array("scenes")
    if scenes:
        index = doc.json.get("scene", 0)
        roots = doc.item("scenes", index).get("nodes", [])
        if not isinstance(roots, list) or not all(
                isinstance(r, int) and not isinstance(r, bool) and 0 <= r < len(nodes)
                for r in roots):
            raise ReadError(f"scenes[{index}].nodes: expected node indices", doc.path)
    else:
        roots = [i for i in range(len(nodes)) if parents[i] == -1]
    out: list[int] = []
    seen: set[int] = set()
    stack = list(reversed(roots))
    while stack:
        i = int(stack.pop())
        if i in seen:
            continue
        seen.add(i)
        nd = nodes[i] if isinstance(nodes[i], dict) else {}
        if "mesh" in nd:
            out.append(i)
        stack.extend(reversed(nd.get("children", [])))
    return out


def _describe(doc: Document, i: int, animated: bool) -> str:
    n = doc.item("nodes", i)
    m = doc.item("meshes", n["mesh"])
    tags = ["skinned"] if "skin" in n else []
    tags += ["animated"] if animated else []
    return (f"node {i} {n.get('name', '')!r} (mesh {n['mesh']} {m.get('name', '')!r}"
            f"{', ' + ', '.join(tags) if tags else ''})")


def _select_node(doc: Document, mesh: Any, animated: dict[int, bool]) -> int:
    """The one mesh node ``mesh=`` names: node name, mesh name, or mesh index."""
    nodes = doc.array("nodes")
    cands = [i for i, n in enumerate(nodes) if isinstance(n, dict) and "mesh" in n]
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
    listed = "; ".join(_describe(doc, i, animated.get(i, False)) for i in cands)
    raise ReadError(f"no mesh {mesh!r}; candidates: {listed or '(none)'}", doc.path)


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


def _common_rate(spans: list[np.ndarray], log_path: Path) -> float:
    """The frame rate every clip is sampled at when ``fps`` is not given.

    The key grid, when every clip's keys lie on one uniform grid at least
    :data:`MIN_KEY_RATE` per second (then each frame is a key); otherwise 30 fps, with
    sparse or irregular keys interpolated between, as a player does.
    """
    rates = [_uniform_rate(k) for k in spans]
    known = {r for r in rates if r is not None}
    uniform = len(known) == 1 and all(r is not None or k.size < 2 for r, k in zip(rates, spans))
    if uniform and (rate := known.pop()) >= MIN_KEY_RATE:
        return rate
    if spans and any(k.size > 1 for k in spans):
        log.info("%s: key times are not on one grid of >= %g keys/s; sampling at %g fps",
                 log_path, MIN_KEY_RATE, DEFAULT_RATE)
    return DEFAULT_RATE


@dataclass
class _Source:
    """One mesh node read into the joint animation (one Part per primitive)."""

    node: int
    mesh: int
    name: str
    geo: _Geometry
    joints: list[int]  # the skin's joint nodes; [] unskinned
    ibm: np.ndarray | None  # (J, 4, 4) float64
    used: np.ndarray  # skin joint slots with weight somewhere, (Ju,)
    weights: Any  # scipy CSR (V, Ju) (a column of ones for rigid parts)
    default_w: np.ndarray  # (T,)
    point_start: int = 0
    blend: sk.LinearBlend | None = None

    @property
    def n_points(self) -> int:
        return int(self.geo.positions.shape[0])

    @property
    def n_targets(self) -> int:
        return int(self.geo.target_positions.shape[0])


def _part_error(doc: Document, node: int, exc: ReadError) -> ReadError:
    nd = doc.json["nodes"][node]
    name = nd.get("name") if isinstance(nd, dict) else None
    return ReadError(f"part {name or f'node {node}'!r} (node {node}): {exc.message}", doc.path)


def _source(doc: Document, node_index: int) -> _Source:
    node = doc.item("nodes", node_index)
    mesh_index = _int_field(doc, node, "mesh", f"nodes[{node_index}]")
    mesh = doc.item("meshes", mesh_index)
    name = node.get("name") or mesh.get("name") or f"node_{node_index}"
    joints: list[int] = []
    ibm = None
    if "skin" in node:
        skin_index = _int_field(doc, node, "skin", f"nodes[{node_index}]")
        skin = doc.item("skins", skin_index)
        joints = [int(j) for j in skin.get("joints", [])]
        ibm = _inverse_bind(doc, skin, skin_index, len(joints))
    geo = _geometry(doc, mesh_index, len(joints))
    n_verts = geo.positions.shape[0]
    if joints and geo.joints is not None and geo.weights is not None:
        w = sk.weight_matrix(geo.joints, geo.weights, len(joints))
        used = np.flatnonzero(np.diff(w.tocsc().indptr))  # skin slots some vertex uses
        weights = w[:, used].tocsr()
    else:
        if joints:  # a skin but no JOINTS_0/WEIGHTS_0: the mesh follows the skin root
            log.warning("%s: nodes[%d] has a skin but no JOINTS_0/WEIGHTS_0; read as a rigid "
                        "mesh", doc.path, node_index)
            joints, ibm = [], None
        used = np.zeros(1, np.int64)
        # every vertex fully on the one slot; built from its arrays (from a dense column
        # scipy takes a COO detour costing more than the part's geometry on small parts)
        weights = sparse.csr_matrix((np.ones(n_verts), np.zeros(n_verts, np.int32),
                                     np.arange(n_verts + 1, dtype=np.int32)),
                                    shape=(n_verts, 1))
    default_w = _default_weights(doc, node, mesh_index, geo.target_positions.shape[0])
    return _Source(node_index, mesh_index, str(name), geo, joints, ibm, used, weights,
                   default_w)


def _int_field(doc: Document, obj: dict[str, Any], key: str, where: str) -> int:
    value = obj.get(key)
    if isinstance(value, bool) or not isinstance(value, int) or value < 0:
        raise ReadError(f"{where}.{key}: expected an index, got {value!r}", doc.path)
    return value


def _inverse_bind(doc: Document, skin: dict[str, Any], skin_index: int, n_joints: int
                  ) -> np.ndarray:
    """The skin's inverse bind matrices, float64 ``(J, 4, 4)``; identity when absent (spec)."""
    where = f"skins[{skin_index}]"
    if n_joints == 0:
        raise ReadError(f"{where} has no joints", doc.path)
    if "inverseBindMatrices" not in skin:
        return np.broadcast_to(np.eye(4), (n_joints, 4, 4))
    index = skin["inverseBindMatrices"]
    acc, count, _, dtype = doc.accessor_info(index)
    what = f"{where}.inverseBindMatrices (accessor {index})"
    if acc.get("type") != "MAT4" or dtype != np.float32:
        raise ReadError(f"{what}: expected float MAT4, got {acc.get('type')!r} of {dtype}",
                        doc.path)
    if count != n_joints:
        raise ReadError(f"{what}: {count} matrices for {n_joints} joints", doc.path)
    ibm = doc.accessor(index).astype(np.float64).reshape(n_joints, 4, 4)
    finite = np.asarray(np.isfinite(ibm).all(axis=(1, 2)))
    # a zero (or NaN) inverse bind matrix collapses or poisons every vertex it moves
    det = np.linalg.det(np.where(finite[:, None, None], ibm, 0.0)[:, :3, :3])
    scale = np.abs(ibm[:, :3, :3]).max(axis=(1, 2), initial=0.0, where=finite[:, None, None])
    bad = np.flatnonzero(~finite | (np.abs(det) <= 1e-12 * np.maximum(scale, 1e-100) ** 3))
    if bad.size:
        raise ReadError(f"{what}: matrix {int(bad[0])} is singular or not finite", doc.path)
    return ibm


def _topology_changes(doc: Document, anim_index: int, sources: list[_Source]) -> None:
    """Refuse animations that would change a part's topology (visibility, mesh swaps)."""
    anim = doc.item("animations", anim_index)
    by_node = {s.node: s for s in sources}
    by_mesh = {s.mesh: s for s in sources}
    for ch in anim.get("channels", []) if isinstance(anim.get("channels"), list) else []:
        tgt = ch.get("target") if isinstance(ch, dict) else None
        ext = tgt.get("extensions") if isinstance(tgt, dict) else None
        pointer = ext.get("KHR_animation_pointer", {}).get("pointer") if isinstance(
            ext, dict) and isinstance(ext.get("KHR_animation_pointer"), dict) else None
        if not isinstance(pointer, str):
            continue
        bits = pointer.strip("/").split("/")
        src = None
        if len(bits) >= 3 and bits[0] == "nodes" and bits[1].isdigit() and (
                "KHR_node_visibility" in bits or bits[2] in ("mesh", "skin")):
            src = by_node.get(int(bits[1]))
        elif len(bits) >= 3 and bits[0] == "meshes" and bits[1].isdigit() and bits[2] != "weights":
            src = by_mesh.get(int(bits[1]))
        if src is not None:
            raise ReadError(f"part {src.name!r} (node {src.node}): animations[{anim_index}] "
                            f"animates {pointer}, which would change the part's topology",
                            doc.path)


def read(path: str | os.PathLike[str], *, mesh: int | str | None = None,
         clip: str | int | SequenceABC[str | int] | None = None, fps: float | None = None,
         space: str = "world", max_elements: int = DEFAULT_MAX_ELEMENTS,
         reference: bool = False, world_space: Any = None) -> Animation:
    """Read every animated mesh of a glTF asset (or one, with ``mesh=``) as one animation.

    Parts: every mesh node of the default scene whose world-space geometry changes under
    some animation (a channel on its morph weights, on the TRS of the node or an ancestor,
    or on a joint of its skin or a joint's ancestor) is read; nodes that never move are
    not. Point order: the parts' nodes in depth-first scene order (scene roots in order,
    children in order), each node's primitives in order (primitives sharing their vertex
    accessors share one point range); faces likewise, each node's indices offset by its
    first point. One :class:`~assetjump.Part` per (node, mesh, primitive). An asset where
    nothing moves reads its first mesh node as one static frame.

    Clips: every glTF animation that moves a part, each from its first to its last key,
    all sampled at one frame rate: the key grid when all clips share one of at least
    :data:`MIN_KEY_RATE` keys per second, else 30 fps (``fps=`` overrides); between keys
    the channels are interpolated as a player does (LINEAR with shortest-path slerp, STEP,
    CUBICSPLINE), before the first key / after the last they hold. Channels of a clip
    that leave a part alone keep the rest pose for it.

    Skins: linear blend skinning as in :class:`~.skin.LinearBlend` (float32 products; the
    float64 path when the result would not be within 1e-6 of the bounding box). Vertex
    weights are divided by their sum, as three.js's ``normalizeSkinWeights`` does (a vertex
    with all-zero weights follows its first joint slot); negative or non-finite weights,
    weighted joint indices beyond the skin and singular or malformed inverse bind
    matrices are refused naming the accessor. A skin without ``inverseBindMatrices`` uses
    identities (the spec's default).

    Parameters
    ----------
    path : path-like
    mesh : int or str, optional
        Read only this mesh node: node name, mesh name or mesh index.
    clip : str, int or list of them, optional
        glTF animation names (or indices) to read; default every animation moving a part.
    fps : float, optional
        Sample rate for every clip (see above for the default).
    space : {"world", "local"}
        World space (as viewers show it, default) or mesh space (node transforms of
        unskinned parts ignored); the same option name as USD's reader.
    world_space : None
        Refused: the option is ``space=`` (declared only to say so).
    max_elements : int
        Refuse files whose decoded arrays would exceed this many values.
    reference : bool
        Evaluate skins and node transforms with the slow float64 per-vertex path
        (:func:`~.skin.blend_reference`), for tests.

    Returns
    -------
    Animation
        ``points`` float32 (n_frames, n_points, 3); ``normals`` when every part has them;
        one clip per glTF animation; ``parts``; metadata ``source``, ``nodes``, ``meshes``
        (and ``node``, ``mesh``, ``node_name``, ``mesh_name`` for a one-node read),
        ``up_axis`` "Y", ``meters_per_unit`` 1.0, ``skinned``, ``space``, ``clip_times``
        (per clip: name, animation index, start and stop time in seconds),
        ``morph_targets``; ``looks`` from the parts' materials
        (:func:`.look.part_looks`; textures decoded when first drawn); ``scenery``, the
        default scene's other mesh nodes at rest (:func:`.look.scenery`; read when first
        drawn; None with ``space="local"``, and nodes the read clips move but ``mesh=``
        left out are not in it).
    """
    p = Path(path)
    if world_space is not None:
        raise ReadError("the option world_space= is space= (space='world' or space='local'), "
                        "the same name as for USD", p)
    if space not in ("world", "local"):
        raise ReadError(f"space must be 'world' or 'local', got {space!r}", p)
    if fps is not None and not (np.isfinite(fps) and fps > 0):
        raise ReadError(f"fps must be > 0, got {fps!r}", p)
    doc = load_document(p, max_elements=max_elements)
    parents = sk.node_parents(doc)
    names = _clip_names(doc)
    anim_nodes = [_channel_nodes(doc, i) for i in range(len(names))]
    nodes = doc.array("nodes")
    if not any(isinstance(n, dict) and "mesh" in n for n in nodes):
        raise ReadError("no node with a mesh", p)

    def targets_of(i: int) -> int:
        prims = doc.item("meshes", nodes[i]["mesh"]).get("primitives")
        first = prims[0] if isinstance(prims, list) and prims else {}
        t = first.get("targets", []) if isinstance(first, dict) else []
        return len(t) if isinstance(t, list) else 0

    moves: dict[int, list[bool]] = {}

    def moved(i: int) -> list[bool]:
        if i not in moves:
            moves[i] = _moved_by(doc, parents, i, anim_nodes, targets_of(i))
        return moves[i]

    if mesh is not None:
        cands = [i for i, n in enumerate(nodes) if isinstance(n, dict) and "mesh" in n]
        chosen = [_select_node(doc, mesh, {i: any(moved(i)) for i in cands})]
        clip_ids = _select_clips(doc, clip, names, moved(chosen[0]))
    else:
        scene_nodes = _scene_mesh_nodes(doc, parents)
        wanted = _select_clips(doc, clip, names, [True] * len(names)) if clip is not None \
            else list(range(len(names)))
        chosen = [i for i in scene_nodes if any(moved(i)[a] for a in wanted)]
        if not chosen:  # nothing moves: the first mesh node, one static frame
            chosen = (scene_nodes or [i for i, n in enumerate(nodes)
                                      if isinstance(n, dict) and "mesh" in n])[:1]
        clip_ids = [a for a in wanted if any(moved(i)[a] for i in chosen)]

    sources = _sources(doc, chosen)
    n_points = sum(s.n_points for s in sources)

    relevant: set[int] = set()
    for s in sources:
        relevant |= _affecting(doc, parents, s.node)[0] | {s.node}
    for anim_index in clip_ids:
        _topology_changes(doc, anim_index, sources)
    times_cache: dict[Any, np.ndarray] = {}
    channels = [sk.animation_channels(doc, i, relevant, times_cache) for i in clip_ids]
    spans = [np.unique(np.concatenate([c.times for c in chs])) if chs else np.zeros(1)
             for chs in channels]
    rate = float(fps) if fps is not None else _common_rate(spans, p)
    frame_times = []
    for keys in spans:
        # float32 key times sit a hair off the grid: a frame within 1e-3 of a key counts
        n = int(np.floor((keys[-1] - keys[0]) * rate + 1e-3)) + 1
        doc.check_elements(n * n_points * 3, "sampled frames")
        frame_times.append(keys[0] + np.arange(n) / rate)
    plan: list[tuple[int | None, list[sk.Channel], np.ndarray]] = list(
        zip(clip_ids, channels, frame_times)) or [(None, [], np.zeros(1))]  # static asset
    n_frames = sum(t.size for _, _, t in plan)
    doc.check_elements(n_frames * n_points * 3 * 2, "sampled frames")
    with_normals = all(s.geo.normals is not None for s in sources)

    for dtype in ((np.float64,) if reference else (np.float32, np.float64)):
        points = np.empty((n_frames, n_points, 3), np.float32)
        normals = np.empty_like(points) if with_normals else None
        # overflowing or NaN transforms propagate as Inf/NaN, which Animation's finiteness
        # check then reports as one ReadError naming the frame
        # hundreds of small products per file: OpenBLAS threads lose more to the hand-off
        # than they gain (Punk took 7 s instead of 1.8 s on a loaded 2-core machine)
        with np.errstate(over="ignore", invalid="ignore", divide="ignore"), single_threaded():
            lo, hi, big = _evaluate_all(doc, parents, sources, plan, space, points, normals,
                                        dtype, reference)
        # float32 products err by a few ulps of the largest coordinate: exact enough when
        # that stays within 1e-6 of the bounding box, else redo in float64
        if dtype == np.float64 or 4 * np.finfo(np.float32).eps * big <= 1e-6 * float(
                np.linalg.norm(hi - lo)) or not np.isfinite(big):
            break
        log.info("%s: coordinates far from the origin for their extent; skinning in float64", p)

    clips, clip_times = [], []
    start = 0
    for ci, _, t in plan:
        if ci is not None:
            clips.append(Clip(names[ci], start, start + t.size))
            clip_times.append({"name": names[ci], "animation": ci,
                               "start": float(t[0]), "stop": float(t[-1])})
        start += t.size
    times = np.arange(n_frames, dtype=np.float64) / rate
    counts, indices, parts = _topology(doc, sources)
    if len(sources) == 1:
        block = _extras_block(doc, doc.item("nodes", sources[0].node))
        if block is not None and block.get("closingKey") and n_frames > 1 and len(clips) <= 1:
            points, times = points[:-1], times[:-1]
            normals = None if normals is None else normals[:-1]
            clips = [Clip(c.name, c.start, min(c.stop, points.shape[0])) for c in clips]
    for a in (points, normals):
        if a is not None:
            a.setflags(write=False)
    meta: dict[str, Any] = {
        "source": str(p), "format": "gltf", "nodes": [s.node for s in sources],
        "meshes": [s.mesh for s in sources], "up_axis": "Y", "meters_per_unit": 1.0,
        "skinned": any(s.joints for s in sources),
        "space": space, "clip_times": clip_times,
        "morph_targets": sum(s.n_targets for s in sources)}
    if len(sources) == 1:
        s = sources[0]
        nd = doc.item("nodes", s.node)
        meta.update(mesh=s.mesh, node=s.node, mesh_name=doc.item("meshes", s.mesh).get("name"),
                    node_name=nd.get("name"))
        if s.joints:
            meta["space"] = "world"
        name = nd.get("name") or meta["mesh_name"] or p.stem
    else:
        name = p.stem
    from ...errors import AnimationError
    from .look import part_looks, scenery

    read_clips = [ci for ci, _, _ in plan if ci is not None]
    # world-space statics cannot sit beside local-space parts
    part_nodes = {s.node for s in sources}
    statics = scenery(doc, parents, lambda i: i in part_nodes
                      or any(moved(i)[a] for a in read_clips)) if space == "world" else None
    try:
        return Animation(points, counts, indices, times=times, frame_rate=rate,
                         normals=normals, clips=tuple(clips), name=str(name), metadata=meta,
                         parts=parts, looks=part_looks(doc, parts), scenery=statics)
    except AnimationError as exc:
        raise ReadError(exc.message, p) from None


def _sources(doc: Document, nodes: SequenceABC[int]) -> list[_Source]:
    """The mesh nodes ``nodes`` decoded, laid out one after another (``point_start``); an
    unreadable one raises the ReadError naming its node."""
    sources = []
    start = 0
    for i in nodes:
        try:
            s = _source(doc, i)
        except ReadError as exc:
            raise _part_error(doc, i, exc) from None
        s.point_start = start
        start += s.n_points
        sources.append(s)
    return sources


def _topology(doc: Document, sources: list[_Source]
              ) -> tuple[np.ndarray, np.ndarray, tuple[Part, ...]]:
    """Faces of all parts (each source's offset by its first point) and the Part table."""
    counts_all, indices_all, parts = [], [], []
    names: set[str] = set()
    face0 = 0
    for s in sources:
        tris = s.geo.triangles
        counts = np.full(tris.shape[0], 3, np.int32)
        indices = tris.reshape(-1)
        recs = s.geo.primitives
        block = _extras_block(doc, doc.item("nodes", s.node))
        if block is not None and len(recs) == 1:  # an assetjump file: its polygons back
            counts, indices = _regroup(block, tris, counts, indices)
            recs = [(recs[0][0], recs[0][1], recs[0][2], 0, counts.shape[0], recs[0][5])]
        for pi, v0, nv, f0, nf, material in recs:
            name = s.name if len(recs) == 1 else f"{s.name}/{pi}"
            if name in names:
                name = f"{name}#{s.node}"
            names.add(name)
            parts.append(Part(name, {"node": s.node, "mesh": s.mesh, "primitive": pi},
                              s.point_start + v0, s.point_start + v0 + nv,
                              face0 + f0, face0 + f0 + nf, material))
        counts_all.append(counts)
        indices_all.append(indices.astype(np.int64) + s.point_start)
        face0 += counts.shape[0]
    return (np.concatenate(counts_all), np.concatenate(indices_all).astype(np.int32),
            tuple(parts))


BLOCK_ELEMENTS = 1 << 22
"""Frames are evaluated in blocks of about this many scalars per part (bounds temporaries)."""


def _evaluate_all(doc: Document, parents: np.ndarray, sources: list[_Source],
                  plan: list[tuple[int | None, list[sk.Channel], np.ndarray]], space: str,
                  points: np.ndarray, normals: np.ndarray | None, dtype: type,
                  reference: bool) -> tuple[np.ndarray, np.ndarray, float]:
    """Fill ``points``/``normals`` (n_frames, n_points, 3) clip by clip, block by block.

    Parts that a clip leaves in place with an identity world transform (a morph-only mesh
    at the origin, ``space="local"``) take the morph product straight into the output, a
    whole clip per product; the others are deformed block by block.

    Returns the bounding box ``(lo, hi)`` of the deformed points and their largest
    absolute coordinate.
    """
    lo, hi = np.full(3, np.inf), np.full(3, -np.inf)
    step = max(1, BLOCK_ELEMENTS // (max(s.n_points for s in sources) * 12))
    rest_cache: dict[int, Any] = {}
    rest_world = sk.global_transforms(doc, parents, [s.node for s in sources], [],
                                      np.zeros(1), rest_cache)
    work = np.float64 if reference else np.float32
    fused: dict[tuple[int, ...], tuple[np.ndarray, np.ndarray | None]] = {}
    start = 0
    for ci, chs, t in plan:
        wch = {c.node: c for c in chs if c.path == "weights"}
        moving = {c.node for c in chs if c.path in _TRS}
        direct: list[_Source] = []
        deformed: list[_Source] = []
        for s in sources:
            still = not s.joints and (space != "world" or (
                not moving.intersection(sk.ancestors(parents, s.node))
                and np.abs(rest_world[s.node][0] - _EYE).max() <= 1e-12))
            (direct if still else deformed).append(s)
        for group, w1 in _runs(doc, direct, wch, t, ci, work):
            sl = slice(group[0].point_start, group[-1].point_start + group[-1].n_points)
            _morph_into(group, w1, fused, points[start:start + t.size, sl],
                        None if normals is None else normals[start:start + t.size, sl], work)
        need: set[int] = set()
        for s in deformed:
            need.update([s.joints[k] for k in s.used] if s.joints else [s.node])
        for a in range(0, t.size if deformed else 0, step):
            tb = t[a:a + step]
            world = sk.global_transforms(doc, parents, sorted(need), chs, tb, rest_cache)
            f0, f1 = start + a, start + a + tb.size
            for s in deformed:
                sl = slice(s.point_start, s.point_start + s.n_points)
                out_p = points[f0:f1, sl]
                out_n = None if normals is None else normals[f0:f1, sl]
                local_p, local_n = _morph(doc, s, wch.get(s.node), tb, ci, work)
                mats = _joint_matrices(s, world, space)
                blo, bhi = _deform(s, mats, local_p, local_n, out_p, out_n, dtype, reference)
                lo, hi = np.minimum(lo, blo), np.maximum(hi, bhi)
        start += t.size
    return lo, hi, float(np.max(np.abs(np.concatenate([lo, hi]))))


def _runs(doc: Document, direct: list[_Source], wch: dict[int, sk.Channel],
          t: np.ndarray, clip: int | None, dtype: type
          ) -> list[tuple[list[_Source], np.ndarray | None]]:
    """The parts left in place, as runs of neighbours (in point order) that one product
    can morph: the same ``(F, T + 1)`` weights (an analysis or sequence asset drives every
    part mesh with one channel) and the same kind of normals. Each run with its weights
    (None without targets).

    Twelve products of a part's width cost 1.4x one of their joint width (measured on
    the 12-part benchmark asset, 300 frames), most of a many-part read. The joint
    product's floats may differ from the parts' own products in the last bit (BLAS blocks
    a wider product differently): the parts read as they would as one mesh.
    """
    runs: list[tuple[list[_Source], np.ndarray | None]] = []
    for s in direct:
        ch = wch.get(s.node)
        prev = runs[-1][0][-1] if runs else None
        pch = None if prev is None else wch.get(prev.node)
        if (prev is not None and ch is not None and pch is not None
                and prev.n_targets == s.n_targets and ch.times is pch.times
                and ch.values is pch.values and ch.interpolation == pch.interpolation):
            w1 = runs[-1][1]  # one sampler (shared decoded arrays): the same weights
        else:
            w1 = _morph_weights(doc, s, ch, t, clip, dtype) if s.n_targets else None
        if prev is not None and w1 is not None and dtype == np.float32:
            lw = runs[-1][1]
            # (normals are read only when every part has them: their kind is the blocks')
            if (lw is not None and prev.point_start + prev.n_points == s.point_start
                    and (prev.geo.normal_block is None) == (s.geo.normal_block is None)
                    and (lw is w1 or np.array_equal(lw, w1))):
                runs[-1][0].append(s)
                continue
        runs.append(([s], w1))
    return runs


def _blocks(run: list[_Source], fused: dict[tuple[int, ...], tuple[np.ndarray, np.ndarray | None]]
            ) -> tuple[np.ndarray, np.ndarray | None]:
    """A run's joint ``(T + 1, V, 3)`` position and normal blocks (the part's own for a
    run of one; joined once per read for longer runs, which every clip reuses)."""
    if len(run) == 1:
        return run[0].geo.position_block, run[0].geo.normal_block
    key = tuple(id(s) for s in run)
    if key not in fused:
        pos = np.concatenate([s.geo.position_block for s in run], axis=1)
        nrm = None if run[0].geo.normal_block is None else np.concatenate(
            [s.geo.normal_block for s in run], axis=1)
        fused[key] = pos, nrm
    return fused[key]


def _morph_into(run: list[_Source], w1: np.ndarray | None,
                fused: dict[tuple[int, ...], tuple[np.ndarray, np.ndarray | None]],
                out_p: np.ndarray, out_n: np.ndarray | None, dtype: type) -> None:
    """Morphed positions/normals of a run of parts that stay in place (:func:`_runs`),
    written into the output ``(F, V, 3)``.

    One product per clip straight into ``out_p`` when the output is float32 (BLAS
    writes a part's rows at any stride); else per block through a temporary.
    """
    if w1 is None:
        geo = run[0].geo
        out_p[...] = geo.positions
        if out_n is not None and geo.normals is not None:
            out_n[...] = geo.normals
            sk._normalise(out_n)
        return
    pblock, nblock = _blocks(run, fused)
    n_t = w1.shape[1] - 1
    n_frames, n_points = out_p.shape[:2]
    rows = _row_view(out_p) if dtype == np.float32 else None
    step = n_frames if rows is not None else max(1, BLOCK_ELEMENTS // (n_points * 3))
    flat: np.ndarray = pblock.reshape(n_t + 1, -1).astype(dtype, copy=False)
    nflat: np.ndarray | None = None if nblock is None else nblock.reshape(n_t + 1, -1).astype(
        dtype, copy=False)
    units = []
    if out_n is not None and nflat is None:
        # the same normals every frame: normalised once, not once per frame
        for s in run:  # (normals are read only when every part has them)
            unit = np.array(s.geo.normals, dtype=out_n.dtype)
            sk._normalise(unit)
            units.append((s.point_start - run[0].point_start, unit))
    for a in range(0, n_frames, step):
        b = min(n_frames, a + step)
        if rows is not None:
            np.matmul(w1[a:b], flat, out=rows[a:b])
        else:
            out_p[a:b] = (w1[a:b] @ flat).reshape(b - a, -1, 3)
        if out_n is None:
            continue
        for at, unit in units:
            out_n[a:b, at:at + len(unit)] = unit
        if nflat is not None:
            block = out_n[a:b]
            if block.flags.c_contiguous and block.dtype == dtype:
                # the run is every point: the product and its normalisation in place
                np.matmul(w1[a:b], nflat, out=block.reshape(b - a, -1))
                sk._normalise(block)
            else:
                nn = (w1[a:b] @ nflat).reshape(b - a, -1, 3)
                # normalised while contiguous: in place in a part's (strided) slice of
                # the output it took 3x as long, most of a many-part read
                sk._normalise(nn)
                out_n[a:b] = nn


def _row_view(out: np.ndarray) -> np.ndarray | None:
    """``out`` (F, n, 3) as an (F, 3 n) view when each frame's values are contiguous,
    else None."""
    f, n, k = out.shape
    if out.strides[2] != out.itemsize or out.strides[1] != k * out.itemsize:
        return None
    return np.lib.stride_tricks.as_strided(out, (f, n * k), (out.strides[0], out.itemsize))


def _morph_weights(doc: Document, s: _Source, channel: sk.Channel | None, t: np.ndarray,
                   clip: int | None, dtype: type) -> np.ndarray:
    """``(F, T + 1)`` morph weights per frame, then a 1 for the base."""
    n_t = s.n_targets
    w = np.broadcast_to(s.default_w, (t.size, n_t))
    if channel is not None:
        w = sk.sample(channel, t)
        if w.shape[1] != n_t:
            raise ReadError(f"part {s.name!r} (node {s.node}): the weights channel of "
                            f"animations[{clip}] drives {w.shape[1]} targets, the mesh has "
                            f"{n_t}", doc.path)
    w1: np.ndarray = np.empty((t.size, n_t + 1), dtype)
    w1[:, :n_t] = w
    w1[:, n_t] = 1.0  # the base rides along as one more target
    return w1


def _morph(doc: Document, s: _Source, channel: sk.Channel | None, t: np.ndarray,
           clip: int | None, dtype: type) -> tuple[np.ndarray | None, np.ndarray | None]:
    """Morphed mesh-space positions and normals ``(F, V, 3)``; None without targets."""
    if not s.n_targets:
        return None, None
    w1 = _morph_weights(doc, s, channel, t, clip, dtype)
    geo = s.geo
    pts = (w1 @ geo.position_block.reshape(s.n_targets + 1, -1).astype(dtype, copy=False)
           ).reshape(t.size, -1, 3)
    nrm = None
    if geo.normal_block is not None:
        nrm = (w1 @ geo.normal_block.reshape(s.n_targets + 1, -1).astype(dtype, copy=False)
               ).reshape(t.size, -1, 3)
    return pts, nrm


_EYE = np.eye(4)


def _joint_matrices(s: _Source, world: dict[int, np.ndarray], space: str) -> np.ndarray | None:
    """``(F, J, 4, 4)`` float64 matrices deforming the source; None for the identity."""
    if s.joints:
        assert s.ibm is not None
        mats = np.stack([world[s.joints[k]] for k in s.used], axis=1)
        return np.asarray(mats @ s.ibm[s.used])
    if space != "world":
        return None
    m = world[s.node]
    if np.abs(m - _EYE).max() <= 1e-12:
        return None
    return m[:, None]


def _deform(s: _Source, mats: np.ndarray | None, local_p: np.ndarray | None,
            local_n: np.ndarray | None, out_p: np.ndarray, out_n: np.ndarray | None,
            dtype: type, reference: bool) -> tuple[np.ndarray, np.ndarray]:
    """Write the source's frames into ``out_p``/``out_n``; returns their bounding box."""
    geo = s.geo
    f = out_p.shape[0]
    if mats is None:
        src = geo.positions if local_p is None else local_p
        out_p[...] = src
        if out_n is not None:
            out_n[...] = geo.normals if local_n is None else local_n
            sk._normalise(out_n)
        # no product, no float32 rounding to bound: these points do not enter the check
        return np.full(3, np.inf), np.full(3, -np.inf)
    if reference:
        rest_p = geo.positions[None] if local_p is None else local_p
        rest_n = (None if geo.normals is None else geo.normals[None]) if local_n is None \
            else local_n
        pts, nrm = sk.blend_reference(rest_p, rest_n if out_n is not None else None,
                                      s.weights.toarray(), mats)
        out_p[...] = pts
        if out_n is not None and nrm is not None:
            out_n[...] = nrm
        return sk.bounds3(pts)
    if s.blend is None or s.blend.dtype != np.dtype(dtype):
        s.blend = sk.LinearBlend(s.weights, geo.positions, geo.normals, dtype=dtype,
                                 block_elements=BLOCK_ELEMENTS)
    normals = None
    if local_p is not None and geo.normals is not None:
        normals = local_n if local_n is not None else np.broadcast_to(
            geo.normals, (f, *geo.normals.shape))
    return s.blend.apply(mats, out_p, out_n, points=local_p, normals=normals)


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
    if (sizes == 3).all():
        # triangles only: the faces are the triangles the caller passed (the common case;
        # the general path took 4 ms of a 45,000-triangle read to find that)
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

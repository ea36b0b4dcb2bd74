"""glTF scene evaluation: node hierarchy, animation sampling, linear blend skinning.

Everything works on whole time arrays at once: channels sharing key times are sampled in
one vectorised call, all nodes' transforms are composed together as (n_nodes, n_frames, 4, 4)
stacks one hierarchy level at a time, and skinning (rigid parts are one-joint skins) is a
sparse x dense matrix product per block of frames (:class:`LinearBlend`), so memory stays
bounded by the block size. :func:`blend_reference` is the float64 per-vertex path the
tests hold the fast one against.
"""

from __future__ import annotations

from collections.abc import Container, Iterable
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy import sparse

from ...errors import ReadError
from .accessors import Document

__all__ = [
    "Channel",
    "LinearBlend",
    "animation_channels",
    "blend_reference",
    "cofactor",
    "global_transforms",
    "node_parents",
    "sample",
    "sample_many",
    "weight_matrix",
]

_PATH_WIDTH = {"translation": 3, "rotation": 4, "scale": 3}
_INTERPOLATIONS = ("LINEAR", "STEP", "CUBICSPLINE")


@dataclass(frozen=True)
class Channel:
    """One decoded animation channel.

    Attributes
    ----------
    node : int
    path : str
        "translation", "rotation", "scale" or "weights".
    times : ndarray of float64, shape (k,)
        Strictly increasing key times.
    values : ndarray of float64, shape (k, m) or (k, 3, m) for CUBICSPLINE
        ``(in-tangent, value, out-tangent)`` per key for CUBICSPLINE.
    interpolation : str
    """

    node: int
    path: str
    times: np.ndarray
    values: np.ndarray
    interpolation: str


def node_parents(doc: Document) -> np.ndarray:
    """Parent index of every node (-1 for roots); refuses cycles and shared children."""
    nodes = doc.array("nodes")
    parents = np.full(len(nodes), -1, np.int64)
    for i, node in enumerate(nodes):
        children = node.get("children", []) if isinstance(node, dict) else []
        if not isinstance(children, list):
            raise ReadError(f"nodes[{i}].children: expected an array", doc.path)
        for c in children:
            if isinstance(c, bool) or not isinstance(c, int) or not 0 <= c < len(nodes):
                raise ReadError(f"nodes[{i}].children: bad node index {c!r}", doc.path)
            if parents[c] != -1 or c == i:
                raise ReadError(f"nodes[{c}] has more than one parent", doc.path)
            parents[c] = i
    # every chain must reach a root; each node is walked once (O(n) even for deep chains,
    # where walking every chain to the root took minutes for a 20,000-node file)
    state = np.zeros(len(nodes), np.int8)  # 0 unseen, 1 on the chain being walked, 2 ok
    for i in range(len(nodes)):
        chain = []
        j = i
        while j != -1 and state[j] == 0:
            state[j] = 1
            chain.append(j)
            j = int(parents[j])
        if j != -1 and state[j] == 1:
            raise ReadError(f"nodes[{i}]: the node hierarchy has a cycle", doc.path)
        state[chain] = 2
    return parents


def ancestors(parents: np.ndarray, node: int, stop: Container[int] = ()) -> list[int]:
    """``node`` and its ancestors, the node first, up to (without) the first in ``stop``.

    Callers walking many chains pass what they have already seen as ``stop``: each node
    is then visited once, O(n) even for deep rigs.
    """
    out = []
    node = int(node)
    while node != -1 and node not in stop:
        out.append(node)
        node = int(parents[node])
    return out


def _vec(doc: Document, node: dict[str, object], key: str, default: list[float],
         i: int) -> np.ndarray:
    value = node.get(key, default)
    try:
        arr = np.asarray(value, dtype=np.float64) if isinstance(value, list) else None
    except (TypeError, ValueError):  # strings or nested lists in place of numbers
        arr = None
    if arr is None or arr.shape != (len(default),) or not np.isfinite(arr).all():
        raise ReadError(f"nodes[{i}].{key}: expected {len(default)} finite numbers", doc.path)
    return arr


def rest_matrix(doc: Document, i: int) -> tuple[np.ndarray | None, np.ndarray, np.ndarray,
                                                  np.ndarray]:
    """``(matrix or None, translation, rotation xyzw, scale)`` of node ``i`` at rest."""
    node = doc.item("nodes", i)
    t = _vec(doc, node, "translation", [0.0, 0.0, 0.0], i)
    r = _vec(doc, node, "rotation", [0.0, 0.0, 0.0, 1.0], i)
    s = _vec(doc, node, "scale", [1.0, 1.0, 1.0], i)
    m = None
    if "matrix" in node:
        m = _vec(doc, node, "matrix", [0.0] * 16, i).reshape(4, 4).T  # column-major
    return m, t, r, s


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrices of quaternions ``(..., 4)`` (x, y, z, w), normalised first."""
    q = q / np.maximum(np.linalg.norm(q, axis=-1, keepdims=True), 1e-300)
    x, y, z, w = (q[..., k] for k in range(4))
    m = np.empty((*q.shape[:-1], 3, 3))
    m[..., 0, 0] = 1 - 2 * (y * y + z * z)
    m[..., 0, 1] = 2 * (x * y - z * w)
    m[..., 0, 2] = 2 * (x * z + y * w)
    m[..., 1, 0] = 2 * (x * y + z * w)
    m[..., 1, 1] = 1 - 2 * (x * x + z * z)
    m[..., 1, 2] = 2 * (y * z - x * w)
    m[..., 2, 0] = 2 * (x * z - y * w)
    m[..., 2, 1] = 2 * (y * z + x * w)
    m[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return m


def trs_matrix(t: np.ndarray, r: np.ndarray, s: np.ndarray) -> np.ndarray:
    """``T @ R @ S`` for stacks ``t (..., 3)``, ``r (..., 4)``, ``s (..., 3)``."""
    shape = np.broadcast_shapes(t.shape[:-1], r.shape[:-1], s.shape[:-1])
    m = np.zeros((*shape, 4, 4))
    m[..., :3, :3] = quat_to_matrix(r) * s[..., None, :]
    m[..., :3, 3] = t
    m[..., 3, 3] = 1.0
    return m


def animation_channels(doc: Document, index: int, nodes: set[int] | None = None,
                       times_cache: dict[Any, np.ndarray] | None = None) -> list[Channel]:
    """Decode the channels of ``animations[index]`` (optionally only those on ``nodes``).

    ``times_cache`` (a dict the caller keeps across animations) decodes each key-time
    accessor once: exporters share one input accessor among a clip's hundred channels.
    Channels of one sampler and path share their decoded values (the same array objects:
    an analysis asset drives every part mesh with one weights sampler).
    """
    anim = doc.item("animations", index)
    what = f"animations[{index}]"
    samplers = anim.get("samplers", [])
    channels = anim.get("channels", [])
    if not isinstance(samplers, list) or not isinstance(channels, list):
        raise ReadError(f"{what}: samplers/channels must be arrays", doc.path)
    out = []
    shared: dict[tuple[int, str], Channel] = {}
    for ci, ch in enumerate(channels):
        if not isinstance(ch, dict) or not isinstance(ch.get("target"), dict):
            raise ReadError(f"{what}.channels[{ci}]: malformed channel", doc.path)
        target = ch["target"]
        node, path = target.get("node"), target.get("path")
        if node is None or path not in ("translation", "rotation", "scale", "weights"):
            continue  # KHR_animation_pointer and unknown paths do not move geometry
        doc.item("nodes", node)
        if nodes is not None and node not in nodes:
            continue
        si = ch.get("sampler")
        if isinstance(si, bool) or not isinstance(si, int) or not 0 <= si < len(samplers):
            raise ReadError(f"{what}.channels[{ci}].sampler: bad index {si!r}", doc.path)
        if (si, path) in shared:
            first = shared[si, path]
            out.append(Channel(int(node), path, first.times, first.values, first.interpolation))
            continue
        smp = samplers[si]
        if not isinstance(smp, dict):
            raise ReadError(f"{what}.samplers[{si}]: expected a JSON object", doc.path)
        interp = smp.get("interpolation", "LINEAR")
        if not isinstance(interp, str) or interp not in _INTERPOLATIONS:
            raise ReadError(f"{what}.samplers[{si}].interpolation {interp!r} unknown", doc.path)
        key = smp.get("input")
        times = None if times_cache is None or not isinstance(key, int) else times_cache.get(key)
        if times is None:
            times = doc.accessor(key).astype(np.float64).ravel()
            if not np.isfinite(times).all() or (
                    times.size > 1 and not (np.diff(times) > 0).all()):
                raise ReadError(f"{what}.samplers[{si}].input: key times must be finite and "
                                "strictly increasing", doc.path)
            if times_cache is not None and isinstance(key, int):
                times_cache[key] = times
        values = doc.accessor(smp.get("output")).astype(np.float64)
        if not np.isfinite(values).all():  # NaN keys would put NaN into every point
            raise ReadError(f"{what}.samplers[{si}].output (accessor {smp.get('output')}): "
                            "non-finite value", doc.path)
        k = times.size
        per_key = 3 if interp == "CUBICSPLINE" else 1
        if path == "weights":
            if values.size % (k * per_key):
                raise ReadError(f"{what}.samplers[{si}].output: {values.size} values are not "
                                f"a multiple of {k * per_key} keys", doc.path)
            width = values.size // (k * per_key)
        else:
            width = _PATH_WIDTH[path]
            if values.size != k * per_key * width:
                raise ReadError(f"{what}.samplers[{si}].output: expected {k * per_key} "
                                f"{path} values for {k} keys", doc.path)
        vals = values.reshape(k, per_key, width) if per_key == 3 else values.reshape(k, width)
        shared[si, path] = Channel(int(node), path, times, vals, interp)
        out.append(shared[si, path])
    return out


def _slerp(q0: np.ndarray, q1: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Shortest-path slerp of quaternion stacks ``(..., 4)`` at ``u`` (broadcast to ``(...,)``)."""
    d = np.sum(q0 * q1, axis=-1, keepdims=True)
    q1 = np.where(d < 0, -q1, q1)  # shortest path, as three.js and the spec's sample code
    d = np.abs(d)
    theta = np.arccos(np.clip(d, -1.0, 1.0))
    sin = np.sin(theta)
    small = sin < 1e-6
    safe = np.where(small, 1.0, sin)
    u = u[..., None]
    a = np.where(small, 1 - u, np.sin((1 - u) * theta) / safe)
    b = np.where(small, u, np.sin(u * theta) / safe)
    q = a * q0 + b * q1
    return q / np.maximum(np.linalg.norm(q, axis=-1, keepdims=True), 1e-300)


def _sample_values(times: np.ndarray, values: np.ndarray, interpolation: str, rotation: bool,
                   t: np.ndarray) -> np.ndarray:
    """Sample keys ``values (k, m)`` (``(k, 3, m)`` for CUBICSPLINE) at times ``t``.

    ``rotation`` marks ``m = 4 n`` quaternion columns: slerped (LINEAR) or normalised
    (CUBICSPLINE) per quaternion, as three.js's interpolants do. Returns float64 ``(len(t), m)``.
    """
    k = times.size
    cubic = interpolation == "CUBICSPLINE"
    vals = values[:, 1] if cubic else values
    m = vals.shape[1]
    if k == 1:
        return np.broadcast_to(vals[0], (t.size, m)).copy()
    if interpolation == "STEP":
        i = np.clip(np.searchsorted(times, t, side="right") - 1, 0, k - 1)
        return vals[i]
    i = np.clip(np.searchsorted(times, t, side="right") - 1, 0, k - 2)
    t0, t1 = times[i], times[i + 1]
    dt = (t1 - t0)[:, None]
    u = np.clip((t - t0)[:, None] / dt, 0.0, 1.0)  # before the first / after the last key: hold
    if cubic:
        p0, p1 = vals[i], vals[i + 1]
        m0 = values[i, 2] * dt  # out-tangent of key i, scaled to the interval
        m1 = values[i + 1, 0] * dt  # in-tangent of key i + 1
        u2, u3 = u * u, u * u * u
        out = ((2 * u3 - 3 * u2 + 1) * p0 + (u3 - 2 * u2 + u) * m0
               + (-2 * u3 + 3 * u2) * p1 + (u3 - u2) * m1)
        if rotation:
            q = out.reshape(t.size, -1, 4)
            q /= np.maximum(np.linalg.norm(q, axis=-1, keepdims=True), 1e-300)
        return np.asarray(out)
    if rotation:
        q0 = vals[i].reshape(t.size, -1, 4)
        q1 = vals[i + 1].reshape(t.size, -1, 4)
        return _slerp(q0, q1, np.broadcast_to(u, q0.shape[:2])).reshape(t.size, m)
    return np.asarray(vals[i] * (1 - u) + vals[i + 1] * u)


def sample(ch: Channel, t: np.ndarray) -> np.ndarray:
    """Values of a channel at times ``t``: float64 ``(len(t), m)``.

    Times before the first key hold the first value, after the last key the last value.
    LINEAR rotations slerp along the shortest path; CUBICSPLINE is the spec's Hermite
    spline (tangents scaled by the key interval), rotations normalised afterwards.
    """
    return _sample_values(ch.times, ch.values, ch.interpolation, ch.path == "rotation", t)


def sample_many(channels: list[Channel], t: np.ndarray) -> list[np.ndarray]:
    """:func:`sample` of every channel, channels sharing key times sampled in one call.

    An exported character has a hundred channels per clip on a handful of distinct key
    arrays; one vectorised call per (key times, interpolation, rotation) group instead of
    one per channel keeps sampling off the profile.
    """
    groups: dict[tuple[bytes, str, bool], list[int]] = {}
    for i, ch in enumerate(channels):
        groups.setdefault((ch.times.tobytes(), ch.interpolation, ch.path == "rotation"),
                          []).append(i)
    out: list[np.ndarray] = [np.empty(0)] * len(channels)
    for (_, interp, rotation), members in groups.items():
        chs = [channels[i] for i in members]
        widths = [c.values.shape[-1] for c in chs]
        values = chs[0].values if len(chs) == 1 else np.concatenate(
            [c.values for c in chs], axis=-1)
        res = _sample_values(chs[0].times, values, interp, rotation, t)
        for i, a, b in zip(members, np.cumsum([0, *widths[:-1]]), np.cumsum(widths)):
            out[i] = res[:, a:b]
    return out


def depth_order(parents: np.ndarray, nodes: Iterable[int]) -> tuple[list[int], np.ndarray]:
    """``nodes`` and all their ancestors sorted by depth (parents first), and the depths."""
    seen: set[int] = set()
    chains = []
    for i in nodes:
        chain = ancestors(parents, i, stop=seen)
        seen.update(chain)
        chains.append(chain)
    depth: dict[int, int] = {}
    for chain in chains:  # each chain ends below an already measured node, or at a root
        for n in reversed(chain):
            p = int(parents[n])
            depth[n] = 0 if p == -1 else depth[p] + 1
    order = sorted(depth, key=lambda n: (depth[n], n))
    return order, np.array([depth[n] for n in order], np.int64)


def global_transforms(doc: Document, parents: np.ndarray, nodes: Iterable[int],
                      channels: list[Channel], t: np.ndarray,
                      rest_cache: dict[int, Any] | None = None) -> dict[int, np.ndarray]:
    """World matrices of ``nodes`` (and their ancestors) at times ``t``.

    ``rest_cache`` (a dict the caller keeps across calls) holds each node's validated rest
    transform, so block after block does not re-read the JSON.

    All nodes are evaluated together: their local TRS stacks are filled with the rest
    values and the sampled channels, composed in one vectorised ``T R S``, and multiplied
    down the hierarchy one depth level at a time (one batched product per level).

    Returns
    -------
    dict int -> ndarray of float64, shape (len(t), 4, 4)
    """
    order, depth = depth_order(parents, nodes)
    pos = {n: k for k, n in enumerate(order)}
    n_nodes, n_t = len(order), t.size
    trs = {"translation": np.empty((n_nodes, n_t, 3)), "rotation": np.empty((n_nodes, n_t, 4)),
           "scale": np.empty((n_nodes, n_t, 3))}
    fixed: dict[int, np.ndarray] = {}
    for n in order:
        if rest_cache is None or n not in rest_cache:
            rest = rest_matrix(doc, n)
            if rest_cache is not None:
                rest_cache[n] = rest
        else:
            rest = rest_cache[n]
        m, tr, rot, sc = rest
        k = pos[n]
        trs["translation"][k], trs["rotation"][k], trs["scale"][k] = tr, rot, sc
        if m is not None:
            fixed[k] = m
    moving = [c for c in channels if c.path != "weights" and c.node in pos]
    for ch, value in zip(moving, sample_many(moving, t)):
        k = pos[ch.node]
        trs[ch.path][k] = value
        fixed.pop(k, None)  # an animated node uses TRS, as engines do
    world = trs_matrix(trs["translation"], trs["rotation"], trs["scale"])
    for k, m in fixed.items():
        world[k] = m
    # rows become world matrices level by level: a level's parents are all finished
    par = np.array([pos.get(int(parents[n]), -1) for n in order], np.int64)
    bounds = np.flatnonzero(np.diff(depth)) + 1
    for level in np.split(np.arange(n_nodes), bounds)[1:]:
        world[level] = np.matmul(world[par[level]], world[level])
    return {n: world[pos[n]] for n in order}


def cofactor(m: np.ndarray) -> np.ndarray:
    """Cofactor matrices ``det(M) M^-T`` of ``(..., 3, 3)`` stacks: the normal transform."""
    c0, c1, c2 = m[..., :, 0], m[..., :, 1], m[..., :, 2]
    return np.stack([np.cross(c1, c2), np.cross(c2, c0), np.cross(c0, c1)], axis=-1)


def _normalise(v: np.ndarray) -> None:
    """Scale the (..., 3) vectors of ``v`` to unit length in place (zero ones stay).

    Columnwise: the sum of squares in ``np.linalg.norm``'s order (so the same floats)
    but several times faster than its reduction over a trailing axis of 3, and a divisor
    of 1 where the length is 0 (or NaN) instead of a masked division.
    """
    x, y, z = v[..., 0], v[..., 1], v[..., 2]
    length = x * x
    length += y * y
    length += z * z
    np.sqrt(length, out=length)
    length[~(length > 0)] = 1
    np.divide(v, length[..., None], out=v)


def weight_matrix(joints: np.ndarray, weights: np.ndarray, n_joints: int) -> sparse.csr_matrix:
    """Sparse per-vertex joint weights: float64 ``(V, n_joints)`` CSR from ``(V, K)`` slots.

    Zero weights are dropped, a joint named twice in one vertex's slots gets the sum.
    """
    n_verts, k = joints.shape
    keep = weights.ravel() != 0
    rows = np.repeat(np.arange(n_verts), k)[keep]
    w = sparse.csr_matrix((weights.ravel()[keep].astype(np.float64),
                           (rows, joints.ravel()[keep])), shape=(n_verts, n_joints))
    w.sum_duplicates()
    return w


DENSE_JOINTS = 8
"""Up to this many joints per vertex set the product is dense BLAS, beyond it sparse."""


class LinearBlend:
    """Linear blend skinning of one vertex set as matrix products per block of frames.

    For rest positions ``p`` (homogeneous ``p~ = [p, 1]``) and joint matrices ``M_j``, a
    vertex lands at ``sum_j w_vj M_j p~_v``. With the fixed matrix
    ``X[v, 4 j + c] = w_vj p~_v[c]`` and the joint matrices of a block of F frames laid out
    as ``R[3 f + i, 4 j + c] = M_fj[i, c]``, the product ``R @ X.T`` is every frame of the
    block at once, already in frame-major ``(F, 3, V)`` order: one BLAS product per block,
    no per-vertex blended matrix stored. Past :data:`DENSE_JOINTS` joints (where the dense
    ``X`` is mostly zeros) ``X`` is sparse and the product ``X @ R.T`` is transposed after.
    Normals use the same product with each joint's cofactor ``det(M) M^-T``: exact under
    non-uniform scale for rigid parts and one-joint vertices, and for several joints the
    direction three.js's shaders give (``sum_j w_vj M_j n``) whenever the joints share one
    uniform scale. Morphed vertex sets (positions change per frame) blend the matrices
    first (``W @ M``, one product per block) and apply them per vertex.

    A rigid part is the one-joint case (``weights`` a column of ones, ``M`` the node's
    world matrix).

    Parameters
    ----------
    weights : scipy.sparse matrix of float, shape (V, J)
        Rows sum to 1 (see :func:`weight_matrix`).
    points : ndarray of float, shape (V, 3)
        Rest (mesh-space) positions, used when :meth:`apply` gets no per-frame positions.
    normals : ndarray of float, shape (V, 3), optional
    dtype : numpy dtype
        float32 (fast) or float64.
    block_elements : int
        Bound on the scalars of one block's temporaries: frames are processed in blocks of
        about ``block_elements / (V * 12)``.
    """

    def __init__(self, weights: sparse.spmatrix, points: np.ndarray,
                 normals: np.ndarray | None, *, dtype: type = np.float32,
                 block_elements: int = 1 << 22) -> None:
        self.dtype = np.dtype(dtype)
        self.n_verts, self.n_joints = weights.shape
        self.block_elements = int(block_elements)
        self.dense = self.n_joints <= DENSE_JOINTS
        w = sparse.csr_matrix(weights, dtype=np.float64)
        self.weights = w.astype(self.dtype)
        ph = np.concatenate([np.asarray(points, np.float64),
                             np.ones((self.n_verts, 1))], axis=1)
        self.x_points = self._expand(w, ph)
        self.x_normals = None if normals is None else self._expand(
            w, np.asarray(normals, np.float64))

    def _expand(self, w: sparse.csr_matrix, v: np.ndarray) -> Any:
        """``X`` for vertex data ``v (V, width)``: ``X[v, width j + c] = w_vj v[v, c]``.

        Stored transposed and dense ``(width J, V)`` for the BLAS product, else as CSR.
        """
        width = v.shape[1]
        coo = w.tocoo()
        rows = np.repeat(coo.row, width)
        cols = (coo.col[:, None] * width + np.arange(width)).ravel()
        data = (coo.data[:, None] * v[coo.row]).ravel()
        if self.dense:
            xt = np.zeros((self.n_joints * width, self.n_verts), self.dtype)
            np.add.at(xt, (cols, rows), data)  # each (row, col) once: add.at == assignment
            return xt
        return sparse.csr_matrix((data.astype(self.dtype), (rows, cols)),
                                 shape=(self.n_verts, self.n_joints * width))

    def frames_per_block(self) -> int:
        return max(1, self.block_elements // max(1, self.n_verts * 12))

    def apply(self, mats: np.ndarray, out_points: np.ndarray, out_normals: np.ndarray | None,
              points: np.ndarray | None = None, normals: np.ndarray | None = None
              ) -> tuple[np.ndarray, np.ndarray]:
        """Skin every frame of ``mats`` into ``out_points`` (and ``out_normals``).

        Parameters
        ----------
        mats : ndarray of float64, shape (F, J, 4, 4)
            Joint matrices ``world(joint) @ inverseBind(joint)`` per frame.
        out_points, out_normals : ndarray of float32, shape (F, V, 3)
            Destinations (views into the caller's arrays are fine); normals come out
            unit length.
        points, normals : ndarray of float32, shape (F, V, 3), optional
            Per-frame (morphed) mesh-space positions and normals; default the rest ones.

        Returns
        -------
        lo, hi : ndarray of float64, shape (3,)
            Bounding box of the points written.
        """
        n_frames = mats.shape[0]
        step = self.frames_per_block()
        lo, hi = np.full(3, np.inf), np.full(3, -np.inf)
        for a in range(0, n_frames, step):
            b = min(n_frames, a + step)
            m = mats[a:b]
            on = None if out_normals is None else out_normals[a:b]
            if points is None:
                blo, bhi = self._static_block(m, out_points[a:b], on)
            else:
                blo, bhi = self._morphed_block(
                    m, points[a:b], None if normals is None else normals[a:b],
                    out_points[a:b], on)
            lo, hi = np.minimum(lo, blo), np.maximum(hi, bhi)
        return lo, hi

    def _product(self, x: Any, m: np.ndarray, width: int) -> np.ndarray:
        """``(F, 3, V)``: rows ``3 f + i`` of ``R @ X.T`` for matrices ``m (F, J, 3, width)``."""
        f, j = m.shape[:2]
        if self.dense:
            r = np.ascontiguousarray(m.transpose(0, 2, 1, 3).reshape(3 * f, j * width),
                                     dtype=self.dtype)
            return (r @ x).reshape(f, 3, self.n_verts)
        # the sparse kernel wants the dense operand C-contiguous as (width J, 3 F)
        rt = np.ascontiguousarray(m.transpose(1, 3, 0, 2).reshape(j * width, 3 * f),
                                  dtype=self.dtype)
        return np.ascontiguousarray(np.asarray(x @ rt).T).reshape(f, 3, self.n_verts)

    def _static_block(self, m: np.ndarray, out_p: np.ndarray, out_n: np.ndarray | None
                      ) -> tuple[np.ndarray, np.ndarray]:
        res = self._product(self.x_points, m[:, :, :3, :], 4)
        _scatter(res, out_p)
        bounds = (res.min(axis=2).min(axis=0), res.max(axis=2).max(axis=0))
        if out_n is not None and self.x_normals is not None:
            nrm = self._product(self.x_normals, cofactor(m[:, :, :3, :3]), 3)
            length = np.sqrt(np.einsum("fiv,fiv->fv", nrm, nrm))[:, None]
            np.divide(nrm, length, out=nrm, where=length > 0)
            _scatter(nrm, out_n)
        return bounds

    def _morphed_block(self, m: np.ndarray, p: np.ndarray, n: np.ndarray | None,
                       out_p: np.ndarray, out_n: np.ndarray | None
                       ) -> tuple[np.ndarray, np.ndarray]:
        f, j = m.shape[:2]
        if j == 1:  # a rigid morphed part: one matrix per frame, a batched product
            return self._rigid_morphed_block(m[:, 0], p, n, out_p, out_n)
        lin = np.ascontiguousarray(m[:, :, :3, :].transpose(1, 0, 2, 3).reshape(j, f * 12),
                                   dtype=self.dtype)
        blend = np.asarray(self.weights @ lin).reshape(self.n_verts, f, 3, 4)
        pv = p.transpose(1, 0, 2).astype(self.dtype, copy=False)  # (V, F, 3)
        res = np.einsum("vfic,vfc->vfi", blend[..., :3], pv) + blend[..., 3]
        out_p[...] = res.transpose(1, 0, 2)
        if out_n is not None and n is not None:
            cof = cofactor(m[:, :, :3, :3])
            cl = np.ascontiguousarray(cof.transpose(1, 0, 2, 3).reshape(j, f * 9),
                                      dtype=self.dtype)
            cb = np.asarray(self.weights @ cl).reshape(self.n_verts, f, 3, 3)
            nv = n.transpose(1, 0, 2).astype(self.dtype, copy=False)
            nrm = np.einsum("vfic,vfc->vfi", cb, nv)
            _normalise(nrm)
            out_n[...] = nrm.transpose(1, 0, 2)
        return bounds3(res)

    def _rigid_morphed_block(self, m: np.ndarray, p: np.ndarray, n: np.ndarray | None,
                             out_p: np.ndarray, out_n: np.ndarray | None
                             ) -> tuple[np.ndarray, np.ndarray]:
        # (F, V, 3) @ (F, 3, 3) then the translation: the one-mesh reader's arithmetic, so
        # a morphed mesh under a node transform reads bit for bit as before
        lin = m[:, :3, :3].astype(self.dtype)
        res = np.matmul(p.astype(self.dtype, copy=False), lin.transpose(0, 2, 1))
        res += m[:, None, :3, 3].astype(self.dtype)
        out_p[...] = res
        if out_n is not None and n is not None:
            nrm = np.matmul(n.astype(self.dtype, copy=False),
                            cofactor(m[:, :3, :3]).astype(self.dtype).transpose(0, 2, 1))
            _normalise(nrm)
            out_n[...] = nrm
        return bounds3(res)


def bounds3(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-coordinate ``(min, max)`` of a C-contiguous ``(..., 3)`` array.

    Three strided 1-D reductions: ``reshape(-1, 3).min(axis=0)`` runs 3-element inner
    loops and took 20x longer on a (805, 6000, 3) block.
    """
    flat = np.ascontiguousarray(a).reshape(-1)
    return (np.array([flat[i::3].min() for i in range(3)], np.float64),
            np.array([flat[i::3].max() for i in range(3)], np.float64))


def _scatter(res: np.ndarray, out: np.ndarray) -> None:
    """``out[f, v, i] = res[f, i, v]``: one long strided copy per coordinate (fast), where a
    single transposed assignment iterates 3-element inner loops (6x slower)."""
    for i in range(3):
        out[:, :, i] = res[:, i]


def blend_reference(points: np.ndarray, normals: np.ndarray | None, weights: np.ndarray,
                    mats: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
    """Float64 reference of :class:`LinearBlend`: per frame, per vertex, no products.

    Parameters
    ----------
    points : ndarray, shape (F, V, 3) or (1, V, 3)
    normals : ndarray, same shape, optional
    weights : ndarray, shape (V, J)
        Dense weights.
    mats : ndarray of float64, shape (F, J, 4, 4)

    Returns
    -------
    points, normals : ndarray of float64, shape (F, V, 3)
    """
    w = np.asarray(weights, np.float64)
    n_frames, n_verts = mats.shape[0], w.shape[0]
    out = np.empty((n_frames, n_verts, 3))
    nout = None if normals is None else np.empty((n_frames, n_verts, 3))
    for f in range(n_frames):
        p = np.asarray(points[min(f, points.shape[0] - 1)], np.float64)
        blended = np.einsum("vj,jab->vab", w, mats[f])
        out[f] = np.einsum("vab,vb->va", blended[:, :3, :3], p) + blended[:, :3, 3]
        if normals is not None and nout is not None:
            nn = np.asarray(normals[min(f, normals.shape[0] - 1)], np.float64)
            cof = np.einsum("vj,jab->vab", w, cofactor(mats[f, :, :3, :3]))
            r = np.einsum("vab,vb->va", cof, nn)
            length = np.linalg.norm(r, axis=-1, keepdims=True)
            nout[f] = np.divide(r, length, out=np.zeros_like(r), where=length > 0)
    return out, nout

"""glTF scene evaluation: node hierarchy, animation sampling, linear blend skinning.

Everything works on whole time arrays at once: a channel is sampled at every frame time
in one vectorised call, node transforms are (n_frames, 4, 4) stacks, and skinning blends
joint matrices per vertex in frame chunks so memory stays bounded.
"""

from __future__ import annotations

from collections.abc import Container, Iterable
from dataclasses import dataclass

import numpy as np

from ...errors import ReadError
from .accessors import Document

__all__ = [
    "Channel",
    "animation_channels",
    "cofactor",
    "global_transforms",
    "node_parents",
    "sample",
    "skin",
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


def animation_channels(doc: Document, index: int, nodes: set[int] | None = None) -> list[Channel]:
    """Decode the channels of ``animations[index]`` (optionally only those on ``nodes``)."""
    anim = doc.item("animations", index)
    what = f"animations[{index}]"
    samplers = anim.get("samplers", [])
    channels = anim.get("channels", [])
    if not isinstance(samplers, list) or not isinstance(channels, list):
        raise ReadError(f"{what}: samplers/channels must be arrays", doc.path)
    out = []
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
        smp = samplers[si]
        if not isinstance(smp, dict):
            raise ReadError(f"{what}.samplers[{si}]: expected a JSON object", doc.path)
        interp = smp.get("interpolation", "LINEAR")
        if not isinstance(interp, str) or interp not in _INTERPOLATIONS:
            raise ReadError(f"{what}.samplers[{si}].interpolation {interp!r} unknown", doc.path)
        times = doc.accessor(smp.get("input")).astype(np.float64).ravel()
        if not np.isfinite(times).all() or (times.size > 1 and not (np.diff(times) > 0).all()):
            raise ReadError(f"{what}.samplers[{si}].input: key times must be finite and "
                            "strictly increasing", doc.path)
        values = doc.accessor(smp.get("output")).astype(np.float64)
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
        out.append(Channel(int(node), path, times, vals, interp))
    return out


def _slerp(q0: np.ndarray, q1: np.ndarray, u: np.ndarray) -> np.ndarray:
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


def sample(ch: Channel, t: np.ndarray) -> np.ndarray:
    """Values of a channel at times ``t``: float64 ``(len(t), m)``.

    Times before the first key hold the first value, after the last key the last value.
    """
    k = ch.times.size
    cubic = ch.interpolation == "CUBICSPLINE"
    vals = ch.values[:, 1] if cubic else ch.values
    if k == 1:
        return np.broadcast_to(vals[0], (t.size, vals.shape[1])).copy()
    if ch.interpolation == "STEP":
        i = np.clip(np.searchsorted(ch.times, t, side="right") - 1, 0, k - 1)
        return vals[i].copy()
    i = np.clip(np.searchsorted(ch.times, t, side="right") - 1, 0, k - 2)
    t0, t1 = ch.times[i], ch.times[i + 1]
    dt = t1 - t0
    u = np.clip((t - t0) / dt, 0.0, 1.0)
    if cubic:
        p0, p1 = vals[i], vals[i + 1]
        m0 = ch.values[i, 2] * dt[:, None]  # out-tangent of key i
        m1 = ch.values[i + 1, 0] * dt[:, None]  # in-tangent of key i + 1
        u2, u3 = u * u, u * u * u
        out = ((2 * u3 - 3 * u2 + 1)[:, None] * p0 + (u3 - 2 * u2 + u)[:, None] * m0
               + (-2 * u3 + 3 * u2)[:, None] * p1 + (u3 - u2)[:, None] * m1)
        if ch.path == "rotation":
            out /= np.maximum(np.linalg.norm(out, axis=-1, keepdims=True), 1e-300)
        return np.asarray(out)
    if ch.path == "rotation":
        return _slerp(vals[i], vals[i + 1], u)
    return np.asarray(vals[i] * (1 - u)[:, None] + vals[i + 1] * u[:, None])


def global_transforms(doc: Document, parents: np.ndarray, nodes: Iterable[int],
                      channels: list[Channel], t: np.ndarray) -> dict[int, np.ndarray]:
    """World matrices of ``nodes`` (and their ancestors) at times ``t``.

    Returns
    -------
    dict int -> ndarray of float64, shape (len(t), 4, 4)
    """
    by_node: dict[int, dict[str, Channel]] = {}
    for ch in channels:
        if ch.path != "weights":
            by_node.setdefault(ch.node, {})[ch.path] = ch
    cache: dict[int, np.ndarray] = {}

    def world(i: int) -> np.ndarray:
        if i in cache:
            return cache[i]
        m, tr, rot, sc = rest_matrix(doc, i)
        anim = by_node.get(i, {})
        if m is not None and not anim:
            local = np.broadcast_to(m, (t.size, 4, 4))
        else:
            tt = sample(anim["translation"], t) if "translation" in anim else tr[None]
            rr = sample(anim["rotation"], t) if "rotation" in anim else rot[None]
            ss = sample(anim["scale"], t) if "scale" in anim else sc[None]
            local = np.broadcast_to(trs_matrix(tt, rr, ss), (t.size, 4, 4))
        p = int(parents[i])
        out = local if p == -1 else world(p) @ local
        cache[i] = out
        return out

    for i in nodes:
        # iterative warm-up from the root keeps recursion shallow for deep rigs; stop at
        # the first cached ancestor so many joints on one deep chain stay O(n)
        for a in reversed(ancestors(parents, i, stop=cache)):
            world(a)
    return cache


def cofactor(m: np.ndarray) -> np.ndarray:
    """Cofactor matrices ``det(M) M^-T`` of ``(..., 3, 3)`` stacks: the normal transform."""
    c0, c1, c2 = m[..., :, 0], m[..., :, 1], m[..., :, 2]
    return np.stack([np.cross(c1, c2), np.cross(c2, c0), np.cross(c0, c1)], axis=-1)


def transform(points: np.ndarray, normals: np.ndarray | None, mats: np.ndarray
              ) -> tuple[np.ndarray, np.ndarray | None]:
    """Apply one matrix per frame: ``points (F, V, 3)``, ``mats (F, 4, 4)``."""
    lin = mats[:, :3, :3].astype(np.float32)
    pts = np.matmul(points, lin.transpose(0, 2, 1))
    pts += mats[:, None, :3, 3].astype(np.float32)
    nrm = None
    if normals is not None:
        nrm = np.matmul(normals, cofactor(mats[:, :3, :3]).astype(np.float32).transpose(0, 2, 1))
        _normalise(nrm)
    return pts, nrm


def _normalise(v: np.ndarray) -> None:
    length = np.linalg.norm(v, axis=-1, keepdims=True)
    np.divide(v, length, out=v, where=length > 0)


def skin(points: np.ndarray, normals: np.ndarray | None, joints: np.ndarray,
         weights: np.ndarray, joint_mats: np.ndarray, *, chunk_elements: int = 1 << 23
         ) -> tuple[np.ndarray, np.ndarray | None]:
    """Linear blend skinning.

    Parameters
    ----------
    points : ndarray of float32, shape (F, V, 3) or (1, V, 3)
        Morphed mesh-space positions (one frame broadcasts to all).
    normals : ndarray of float32, same shape as ``points``, optional
    joints : ndarray of int, shape (V, K)
        Indices into the skin's joint list.
    weights : ndarray of float32, shape (V, K)
    joint_mats : ndarray of float64, shape (F, J, 4, 4)
        ``world(joint) @ inverseBind(joint)`` per frame.

    Returns
    -------
    points, normals : ndarray of float32, shape (F, V, 3)
        Normals use the cofactor of the blended matrix, normalised.
    """
    n_frames = joint_mats.shape[0]
    n_verts = joints.shape[0]
    out = np.empty((n_frames, n_verts, 3), np.float32)
    nout = None if normals is None else np.empty((n_frames, n_verts, 3), np.float32)
    mats = joint_mats[:, :, :3, :].astype(np.float32)  # (F, J, 3, 4)
    step = max(1, chunk_elements // max(1, n_verts * 12 * joints.shape[1]))
    w = weights.astype(np.float32)
    for a in range(0, n_frames, step):
        b = min(n_frames, a + step)
        blend = np.einsum("vk,fvkij->fvij", w, mats[a:b][:, joints], optimize=True)
        p = points[a:b] if points.shape[0] > 1 else points[:1]
        pts = np.einsum("fvij,fvj->fvi", blend[..., :3], np.broadcast_to(p, (b - a, n_verts, 3)))
        out[a:b] = pts + blend[..., 3]
        if normals is not None and nout is not None:
            n = normals[a:b] if normals.shape[0] > 1 else normals[:1]
            nn = np.einsum("fvij,fvj->fvi", cofactor(blend[..., :3]),
                           np.broadcast_to(n, (b - a, n_verts, 3)))
            _normalise(nn)
            nout[a:b] = nn
    return out, nout

"""Writing analyses, sequences and animations as glTF documents (morph targets + weights)."""

from __future__ import annotations

import logging
import os
from pathlib import Path
from typing import Any

import numpy as np

from ...animation import Animation, vertex_normals
from ...errors import WriteError
from .build import ARRAY_BUFFER, ELEMENT_ARRAY_BUFFER, Builder
from .extras import (
    FORMAT_VERSION,
    GENERATOR,
    _analysis_block,
    _influences,
    _jsonable,
    _remap,
    _rle,
    _sequence_block,
)

#: Largest frames x targets product for ``bake="points"`` (engines decode it densely).
MAX_POINT_BAKE_KEYS = 1 << 26

log = logging.getLogger("assetjump.formats.gltf")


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
          compression: str = "none", **options: Any) -> dict[str, Any]:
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
        What :func:`.compress.compress_file` reports: the mode, the file size and per
        mesh the added reconstruction error (absolute and relative to the bbox diagonal).
    """
    from ...analysis.result import Analysis
    from ...synthesis.sequence import Sequence
    from .compress import MODES, compress_file

    p = Path(path)
    binary = p.suffix.lower() == ".glb"
    if options:
        log.debug("gltf.write: ignoring options %s", sorted(options))
    if compression not in MODES:
        raise WriteError(f"compression must be one of {', '.join(MODES)}, got "
                         f"{compression!r}", p)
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
    return compress_file(p, compression)

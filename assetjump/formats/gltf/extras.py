"""The ``extras.assetjump`` block: analysis and sequence metadata, and ``read_analysis``."""

from __future__ import annotations

import logging
import os
from pathlib import Path
from typing import Any

import numpy as np

from ..._json import jsonable
from ..._version import __version__
from ...animation import Clip, Topology
from ...errors import AssetJumpError, ReadError
from .accessors import DEFAULT_MAX_ELEMENTS, Document, load_document
from .build import f32_list
from .reading import _extras_block, _Geometry, _geometry, _regroup

#: Version of the ``node.extras.assetjump`` block. 2: ``jumpMap.costs`` is always written
#: and read back, ``parts`` holds the part table, the weight remap's scales are powers of
#: two; version-1 blocks read with the costs recomputed. 3: the arrays of :data:`BINARY`
#: are accessors in the buffer instead of JSON lists (versions 1 and 2 still read).
FORMAT_VERSION = 3

#: Arrays of an analysis stored as accessors named ``assetjump.<key>`` from format version
#: 3, with their dtype. They are stored exactly: ints as uint32 (``uint2``: (from, to)
#: pairs as VEC2, of uint16 below 65535), float32 as float32, and a float64 as two uint32
#: words (a VEC2 accessor holding the value's little-endian bytes), which meshopt
#: compresses losslessly and no quantizer touches. Every element is a multiple of 4
#: bytes: gltf-transform's meshopt pads smaller non-vertex elements to 4 bytes without
#: saying so in the accessor, which corrupts them. An empty array has no
#: accessor (glTF accessors hold at least one element): its ``accessors`` entry is null.
BINARY = {"weights": "float32", "times": "float64", "jumpMap.indptr": "uint",
          "jumpMap.indices": "uint", "jumpMap.data": "float64", "jumpMap.costs": "float64",
          "loopTable.lengths": "uint", "loopTable.costs": "float64",
          "loopTable.jumpOffsets": "uint", "loopTable.jumps": "uint2"}

#: The walk parameters a web player needs to replay ``assetjump.generate`` (the procedure
#: is the docstring of :mod:`assetjump.synthesis.walk`): written as data, so a changed
#: Python default cannot change the file format unnoticed (a test holds them against
#: synthesis).
PLAYER = {
    "spec": "assetjump.synthesis.walk",
    "generateDefaults": {"n_frames": None, "seconds": None, "loop_length": None, "seed": 0,
                         "start": None, "schedule": None, "blend": 3,
                         "blend_mode": "crossfade", "history": None, "rng": "portable",
                         "max_blend": 10},
    "window": 64,
    "steerStep": 0.5,
    "rng": {"algorithm": "pcg32", "reference": "pcg_basic.c pcg32_srandom_r",
            "initstate": "seed mod 2**64", "initseq": 54, "uniform": "(out + 0.5) / 2**32"},
}
GENERATOR = f"assetjump {__version__}"
SCHEMA_NAME = "assetjump-extras.schema.json"

log = logging.getLogger("assetjump.formats.gltf")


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


def read_analysis(path: str | os.PathLike[str], *,
                  max_elements: int = DEFAULT_MAX_ELEMENTS) -> Any:
    """Read an :class:`~assetjump.Analysis` back from a file written by :func:`write`.

    Eigenframes and the mean are recovered from the remapped morph targets
    (``F_k = target_k / scale_k``, ``mean = base - sum_k offset_k F_k``), so they match the
    written analysis to float32 rounding; everything else is exact.
    """

    from ...analysis.result import Analysis, LoopTable
    from ...analysis.schema import csr

    p = Path(path)
    doc = load_document(p, max_elements=int(max_elements))
    found = analysis_node(doc)
    if found is None:
        raise ReadError("no node with an assetjump analysis in extras.assetjump", p)
    node_index, node, b = found
    try:
        version = int(b.get("formatVersion", 0))
        if version > FORMAT_VERSION or version < 1:
            raise ReadError(f"extras.assetjump formatVersion {version} not supported "
                            f"(this reader knows 1..{FORMAT_VERSION})", p)
        geo = _analysis_geometry(doc, node, b)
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
        eig, shift = _unremapped(geo.target_positions[first:first + c], offset, scale)
        mean = geo.positions.astype(np.float64) - shift
        acc = b.get("accessors", {})
        if not isinstance(acc, dict):
            raise ReadError("extras.assetjump.accessors: expected an object", p)

        # tools such as gltf-transform prune and renumber accessors referenced only from
        # extras: find them by name. Files from writers before the names (no accessor named
        # "assetjump.*") keep their stored indices, which nothing has renumbered then.
        named = data_accessors(doc)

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

        def array(key: str, dtype: Any) -> np.ndarray:
            """Field ``key`` (``jumpMap.data``): a JSON list before version 3, else its
            accessor (see :data:`BINARY`)."""
            if version < 3:
                holder, _, leaf = key.rpartition(".")
                value = (b[holder] if holder else b).get(leaf)
                if key == "weights" and isinstance(value, list):
                    value = [v for row in value for v in (row if isinstance(row, list)
                                                          else [row])]
                elif key == "loopTable.jumps":
                    if not isinstance(value, list) or not all(
                            isinstance(j, list) and len(j) == 2 for j in value):
                        raise ReadError("extras.assetjump.loopTable.jumps: expected [from, to] "
                                        "pairs", p)
                    value = [v for j in value for v in j]
                return _list_array(value, dtype, key, p)
            if key == "times" and "timesStart" in b:  # regular_times
                start = float(b["timesStart"])
                return start + np.arange(l, dtype=np.float64) / float(b["frameRate"])
            if key in acc and acc[key] is None and f"assetjump.{key}" not in named:
                return np.zeros(0, dtype)
            index = stored_accessor(b, key, named)
            if index is None:
                raise ReadError(f"extras.assetjump.accessors.{key}: no accessor named "
                                f"assetjump.{key}", p)
            return _binary_array(doc, index, key, BINARY[key], p).astype(dtype)

        with np.errstate(over="ignore", invalid="ignore"):
            flat_w = array("weights", np.float64)
        if flat_w.size != l * c:
            raise ReadError(f"extras.assetjump.weights: expected {l} rows of {c} values", p)
        weights = flat_w.reshape(l, c).astype(np.float32)
        times = array("times", np.float64)
        rate = float(b["frameRate"])
        if not np.isfinite(weights).all():
            raise ReadError("extras.assetjump.weights: non-finite or out-of-range values", p)
        if times.shape != (l,) or not np.isfinite(times).all() or np.any(np.diff(times) <= 0):
            raise ReadError(f"extras.assetjump.times: expected {l} increasing finite values", p)
        if not (np.isfinite(rate) and rate > 0):
            raise ReadError(f"extras.assetjump.frameRate: must be > 0, got {rate!r}", p)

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
        inv = data("normalScale", (n_pts,))  # per-vertex delta scale of the writer
        normal_offsets = None
        if (normal_mean is not None or inv is not None) and geo.target_normals is not None:
            if inv is not None and not (np.isfinite(inv).all() and np.all(inv > 0)):
                raise ReadError("extras.assetjump.accessors.normalScale: expected "
                                "positive finite values", p)
            normal_offsets, nshift = _unremapped(geo.target_normals[first:first + c], offset,
                                                 scale, inv)
            if normal_mean is None:
                if geo.normals is None or inv is None:
                    raise ReadError("extras.assetjump: normal deltas without the mesh's "
                                    "NORMAL to derive the mean normals from", p)
                # compact files: the base NORMAL is unit(a) for a = mean + sum_k offset_k
                # n_k and normalScale is 1 / |a| (writing._analysis_arrays)
                a = geo.normals.astype(np.float64) / inv.astype(np.float64)[:, None]
                normal_mean = (a - nshift).astype(np.float32)
        jm = b["jumpMap"]
        data_ = array("jumpMap.data", np.float64)
        cols = array("jumpMap.indices", np.int64)
        indptr = array("jumpMap.indptr", np.int64)
        jump = csr(indptr, cols, data_, l)
        tcosts = None
        if version >= 2 or "costs" in jm:
            tcosts = csr(indptr, cols, array("jumpMap.costs", np.float64), l,
                         "transition_costs")
        lt = b["loopTable"]
        lengths = array("loopTable.lengths", np.int64)
        costs = array("loopTable.costs", np.float64)
        offsets = array("loopTable.jumpOffsets", np.int64)
        ljumps = array("loopTable.jumps", np.int64)
        if ljumps.size % 2:
            raise ReadError("extras.assetjump.loopTable.jumps: expected [from, to] pairs", p)
        ljumps = ljumps.reshape(-1, 2)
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
        parts = _parts(b.get("parts", []))
        from .look import part_looks, scenery
        from .skin import node_parents

        # the analysis parts are the part mesh nodes; the nodes the writer kept beside them
        # are the source's still meshes
        part_nodes = {node_index, *(int(q.source["node"]) for q in parts
                                    if isinstance(q.source.get("node"), int))}

        return Analysis(
            mean=mean.astype(np.float32), eigenframes=eig, weights=weights,
            eigenvalues=np.asarray(b.get("eigenvalues", np.zeros(c)), np.float64),
            explained_variance=np.asarray(b.get("explainedVariance", np.zeros(c)), np.float64),
            velocity_mean=vmean, velocity_eigenframes=veig, velocity_weights=vw,
            normal_mean=normal_mean, normal_offsets=normal_offsets, jump_map=jump,
            loop_table=loops, errors=_errors(doc, b, named, p),
            compression_ratio=float(b.get("compressionRatio", 0.0)),
            clips=tuple(Clip.from_json(x) for x in b.get("clips", [])),
            topology=Topology(counts, indices),
            times=times, frame_rate=rate,
            options=b.get("options", {}), diagnostics=b.get("diagnostics", {}),
            metadata={**b.get("metadata", {}), "source": str(p), "node": node_index},
            name=str(b.get("name", p.stem)),
            parts=parts,
            transition_costs=tcosts,
            looks=part_looks(doc, parts) if parts else (),
            scenery=scenery(doc, node_parents(doc), part_nodes.__contains__),
        )
    except AssetJumpError as exc:
        if isinstance(exc, ReadError):
            raise
        raise ReadError(exc.message, p) from None
    except (KeyError, TypeError, ValueError, AttributeError, IndexError, OverflowError) as exc:
        raise ReadError(f"extras.assetjump: malformed analysis block ({type(exc).__name__}: "
                        f"{exc})", p) from None


def _unremapped(targets: np.ndarray, offset: np.ndarray, scale: np.ndarray,
                inv: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Eigenframes from their remapped morph targets, and the shift the remap's offsets
    put into the base.

    Parameters
    ----------
    targets : ndarray of float32, shape (c, n, 3)
    offset, scale : ndarray of float64, shape (c,)
        ``extras.assetjump.weightRemap``.
    inv : ndarray, shape (n,), optional
        The per-vertex delta scale of normal targets (``normalScale``).

    Returns
    -------
    eigenframes : ndarray of float32, shape (c, n, 3)
        ``targets_k / scale_k (/ inv)`` computed in float64, rounded once.
    shift : ndarray of float64, shape (n, 3)
        ``sum_k offset_k F_k`` in float64, summed in k order (the floats of
        ``np.einsum("k,kvi->vi", offset, F)``).

    One eigenframe at a time: the float64 stack of all of them (7 MB for 24,000 points
    and 12 components) cost more in fresh pages than the arithmetic.
    """
    c, n = targets.shape[:2]
    out = np.empty((c, n, 3), np.float32)
    shift = np.zeros((n, 3))
    per_vertex = None if inv is None else inv.astype(np.float64)[:, None]
    for k in range(c):
        f = targets[k].astype(np.float64)
        f /= scale[k]
        if per_vertex is not None:
            f /= per_vertex
        out[k] = f
        f *= offset[k]
        shift += f
    return out, shift


def _analysis_geometry(doc: Document, node: dict[str, Any], block: dict[str, Any]
                       ) -> _Geometry:
    """The analysis mesh: the node's mesh, or every part mesh of a whole asset joined.

    A whole asset's writer lists each part's mesh in ``partMeshes`` (parts in point order,
    the primitives of one mesh consecutive); the meshes' vertices and faces are joined in
    that order.
    """
    listed = block.get("partMeshes")
    meshes: list[int] = []
    for entry in listed if isinstance(listed, list) else []:
        m = entry.get("mesh") if isinstance(entry, dict) else None
        if isinstance(m, bool) or not isinstance(m, int):
            raise ReadError("extras.assetjump.partMeshes: expected {node, mesh, primitive} "
                            "objects", doc.path)
        if m not in meshes:
            meshes.append(m)
    return _geometry(doc, meshes if meshes else int(node["mesh"]))


def _parts(raw: Any) -> tuple[Any, ...]:
    from ...animation import Part

    if not isinstance(raw, list):
        raise AssetJumpError("extras.assetjump.parts: expected an array of part records")
    return tuple(Part.from_json(x) if isinstance(x, dict) else Part.from_json({})
                 for x in raw)


def data_accessors(doc: Document) -> dict[str, int]:
    """Index of each accessor named ``assetjump.<key>`` (tools such as gltf-transform
    renumber accessors, so the writer names them)."""
    return {a["name"]: i for i, a in enumerate(doc.array("accessors"))
            if isinstance(a, dict) and isinstance(a.get("name"), str)
            and a["name"].startswith("assetjump.")}


def stored_accessor(block: dict[str, Any], key: str, named: dict[str, int]) -> int | None:
    """Index of the accessor holding ``key`` of a version-3 block: the one named
    ``assetjump.<key>`` in ``named`` (:func:`data_accessors`), else the stored index; None
    for an empty array."""
    if f"assetjump.{key}" in named:
        return named[f"assetjump.{key}"]
    index = (block.get("accessors") or {}).get(key)
    return None if index is None else int(index)


def _binary_array(doc: Document, index: int, key: str, kind: str, path: Path) -> np.ndarray:
    """The 1-D array a version-3 writer stored as accessor ``index`` (see :data:`BINARY`)."""
    what = f"extras.assetjump.accessors.{key}"
    acc, _, ncomp, dtype = doc.accessor_info(index)
    want = {"float32": (np.dtype("<f4"), 1), "uint": (np.dtype("<u4"), 1),
            "float64": (np.dtype("<u4"), 2), "uint2": (np.dtype("<u4"), 2)}[kind]
    if kind.startswith("uint") and dtype == np.dtype("<u2"):
        want = (dtype, want[1])
    if (dtype, ncomp) != want or acc.get("normalized") or "sparse" in acc:
        raise ReadError(f"{what}: expected {kind} values stored as "
                        f"{'VEC2' if want[1] == 2 else 'SCALAR'} {want[0].name}", path)
    raw = np.ascontiguousarray(doc.accessor(index, as_float=False), want[0])
    if kind == "float64":
        return raw.reshape(-1).view("<f8").astype(np.float64)
    if kind != "float32" and raw.size and int(raw.max()) >= 2**31:
        raise ReadError(f"{what}: expected integers below 2**31", path)
    return raw.reshape(-1)


def binary_arrays(an: Any) -> dict[str, np.ndarray]:
    """The :data:`BINARY` arrays of an analysis, as the accessors store them.

    Returns
    -------
    dict of str to ndarray
        Per key of :data:`BINARY`: float32 (n,), uint32 (n,), uint16 or uint32 (n, 2)
        pairs, or float64 values viewed as (n, 2) uint32 words.
    """
    m = an.jump_map.tocsr()
    m.sort_indices()
    lt = an.loop_table
    values = {"weights": np.asarray(an.weights, np.float32).reshape(-1),
              "times": an.times, "jumpMap.indptr": m.indptr, "jumpMap.indices": m.indices,
              "jumpMap.data": m.data, "jumpMap.costs": an.transition_costs.data,
              "loopTable.lengths": lt.lengths, "loopTable.costs": lt.costs,
              "loopTable.jumpOffsets": lt.jump_offsets,
              "loopTable.jumps": np.asarray(lt.jumps).reshape(-1, 2)}
    out: dict[str, np.ndarray] = {}
    for key, kind in BINARY.items():
        if key == "times" and regular_times(an) is not None:
            continue  # block["timesStart"]
        v = np.asarray(values[key])
        if kind == "float64":
            out[key] = np.ascontiguousarray(v, "<f8").reshape(-1).view("<u4").reshape(-1, 2)
        elif kind == "float32":
            out[key] = np.ascontiguousarray(v, "<f4").reshape(-1)
        elif kind == "uint2":  # uint16 pairs are 4-byte elements too (65535: restart value)
            small = not v.size or int(v.max()) < 65535
            out[key] = np.ascontiguousarray(v, "<u2" if small else "<u4").reshape(-1, 2)
        else:
            out[key] = np.ascontiguousarray(v, "<u4").reshape(-1)
    return out


def regular_times(an: Any) -> float | None:
    """``times[0]`` when every time is exactly ``times[0] + k / frame_rate`` (float64, the
    reader's formula), else None: such times are stored as that start alone."""
    t = np.asarray(an.times, np.float64)
    if not t.size:
        return None
    start = float(t[0])
    regular = start + np.arange(t.size, dtype=np.float64) / float(an.frame_rate)
    return start if np.array_equal(regular, t) else None


def per_frame_errors(an: Any) -> dict[str, np.ndarray]:
    """``errors["per_frame"]`` lists of numbers as float64 accessor data (format 3).

    Returns
    -------
    dict of str to ndarray
        ``errors.per_frame.<name>`` -> (n, 2) uint32 words of the float64 values.
    """
    pf = an.errors.get("per_frame") if isinstance(an.errors, dict) else None
    out: dict[str, np.ndarray] = {}
    for name, values in (pf.items() if isinstance(pf, dict) else ()):
        if isinstance(values, list) and values and all(
                isinstance(v, (int, float)) and not isinstance(v, bool) for v in values):
            out[f"errors.per_frame.{name}"] = np.ascontiguousarray(
                values, "<f8").view("<u4").reshape(-1, 2)
    return out


def _errors(doc: Document, block: dict[str, Any], named: dict[Any, int], path: Path
            ) -> dict[str, Any]:
    """``errors`` of a block, per-frame lists stored as accessors filled in (format 3)."""
    errors = block.get("errors", {})
    pf = errors.get("per_frame") if isinstance(errors, dict) else None
    if not isinstance(pf, dict):
        return errors
    filled = dict(pf)
    for name, value in pf.items():
        key = f"errors.per_frame.{name}"
        index = stored_accessor(block, key, named)
        if value is None and index is not None:
            filled[name] = _binary_array(doc, index, key, "float64", path).tolist()
    return {**errors, "per_frame": filled}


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
    """Per-component ``(offset, scale)`` mapping the weights' range onto [0, 1]: the
    formats' one exact power-of-two remap (the reader's ``target / scale`` is exact)."""
    from ...analysis.schema import power_of_two_scales

    lo, scale = power_of_two_scales(weights, *extra)
    return lo.astype(np.float64), scale.astype(np.float64)


def _influences(weights: np.ndarray, offset: np.ndarray, scale: np.ndarray) -> np.ndarray:
    from ...analysis.schema import unit_weights

    return unit_weights(weights, offset, scale)


def _player_block(an: Any) -> dict[str, Any]:
    """:data:`PLAYER` plus the history length the analysis records."""
    history = (an.options or {}).get("history", 3)
    return {**PLAYER, "history": int(history) if isinstance(history, int) else 3}


def _analysis_block(an: Any, offset: np.ndarray, scale: np.ndarray,
                    accessors: dict[str, int | None]) -> dict[str, Any]:
    return {
        "formatVersion": FORMAT_VERSION, "kind": "analysis", "generator": GENERATOR,
        "name": an.name, "frameRate": float(an.frame_rate), "nFrames": an.n_frames,
        "nPoints": an.n_points, "nComponents": an.n_components,
        "nVelocityComponents": an.n_velocity_components,
        "targets": {"first": 0, "count": an.n_components},
        "weightRemap": {"offset": f32_list(offset), "scale": f32_list(scale)},
        "clips": [c.to_json() for c in an.clips],
        **({} if regular_times(an) is None else {"timesStart": regular_times(an)}),
        "jumpMap": {"format": "csr", "shape": [an.n_frames, an.n_frames],
                    "nnz": int(an.jump_map.nnz)},
        "parts": [p.to_json() for p in an.parts],
        "loopTable": {"maxLength": int(an.loop_table.max_length),
                      "count": int(np.asarray(an.loop_table.lengths).size)},
        "eigenvalues": np.asarray(an.eigenvalues, np.float64).tolist(),
        "explainedVariance": np.asarray(an.explained_variance, np.float64).tolist(),
        "errors": _stored_errors(an, accessors),
        "compressionRatio": float(an.compression_ratio),
        "options": _jsonable(an.options), "diagnostics": _jsonable(an.diagnostics),
        "metadata": _jsonable(an.metadata), "player": _player_block(an),
        "topology": {"faceVertexCounts": _rle(an.topology.face_vertex_counts)},
        "accessors": accessors,
    }


def _stored_errors(an: Any, accessors: dict[str, int | None]) -> Any:
    """``errors`` as JSON, null where a per-frame list went into an accessor."""
    errors = _jsonable(an.errors)
    pf = errors.get("per_frame") if isinstance(errors, dict) else None
    if isinstance(pf, dict):
        errors["per_frame"] = {k: None if f"errors.per_frame.{k}" in accessors else v
                               for k, v in pf.items()}
    return errors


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

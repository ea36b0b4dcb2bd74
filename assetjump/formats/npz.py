"""NumPy archive: the lossless native form of Animation and Analysis (tests, caches).

Arrays are stored as they are; everything else as one JSON document in ``meta``. Loading
never unpickles (``allow_pickle=False``).
"""

from __future__ import annotations

import json
import zipfile
import zlib
from pathlib import Path
from typing import Any

import numpy as np

from .._json import jsonable
from ..animation import Animation, Clip, Part, Topology
from ..errors import ReadError, WriteError

SUFFIXES = (".npz",)
#: 2: analyses store their transition costs (``transition_costs``, aligned with the jump
#: map's entries) and part table; version 1 archives read with the costs recomputed.
FORMAT_VERSION = 2

_ANALYSIS_ARRAYS = (
    "mean", "eigenframes", "weights", "eigenvalues", "explained_variance", "velocity_mean",
    "velocity_eigenframes", "velocity_weights", "normal_mean", "normal_offsets", "times",
)


def _load(path: Path) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    try:
        _check_entry_sizes(path)
        # np.load leaks its file handle when the zip is corrupt; own the handle instead
        with open(path, "rb") as fh, np.load(fh, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
    except (OSError, ValueError, zipfile.BadZipFile, EOFError, NotImplementedError,
            zlib.error) as exc:  # unsupported or corrupt zip compression
        raise ReadError(f"not a readable .npz archive ({exc})", path) from None
    if "meta" not in arrays:
        raise ReadError("not an assetjump archive (no 'meta' entry)", path)
    try:
        meta = json.loads(bytes(arrays.pop("meta")).decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ReadError(f"corrupt 'meta' entry ({exc})", path) from None
    if not isinstance(meta, dict) or int(meta.get("version", 0)) > FORMAT_VERSION:
        raise ReadError(f"unsupported archive version {meta.get('version')!r}", path)
    return arrays, meta


#: an entry this large that compressed better than this ratio is refused (assetjump writes
#: uncompressed archives; real float data never deflates 50:1)
_BOMB_BYTES = 16 << 20
_BOMB_RATIO = 50


def _check_entry_sizes(path: Path) -> None:
    """Refuse an entry whose .npy header claims more bytes than the entry holds.

    ``np.load`` allocates the claimed shape before reading, so a 200-byte archive could
    otherwise ask for terabytes.
    """
    with zipfile.ZipFile(path) as zf:
        for info in zf.infolist():
            if not info.filename.endswith(".npy"):
                continue
            with zf.open(info) as fh:
                major, _ = np.lib.format.read_magic(fh)
                read_header = (np.lib.format.read_array_header_1_0 if major == 1
                               else np.lib.format.read_array_header_2_0)
                shape, _, dtype = read_header(fh)
            if dtype.hasobject:
                raise ReadError(f"entry {info.filename!r} holds Python objects (pickles are "
                                "never loaded)", path)
            claimed = int(np.prod(shape, dtype=object)) * dtype.itemsize
            if claimed > info.file_size:
                raise ReadError(f"entry {info.filename!r} claims {claimed} bytes but holds "
                                f"{info.file_size}", path)
            if info.file_size > _BOMB_BYTES and info.file_size > _BOMB_RATIO * max(
                    info.compress_size, 1):
                raise ReadError(f"entry {info.filename!r} expands {info.compress_size} bytes "
                                f"to {info.file_size} (a zip bomb?)", path)


def _need(arrays: dict[str, np.ndarray], key: str, path: Path) -> np.ndarray:
    if key not in arrays:
        raise ReadError(f"missing array {key!r}", path)
    return arrays[key]


def read(path: Path) -> Animation:
    """Read an Animation written by :func:`write` (or the animation part of an analysis)."""
    arrays, meta = _load(path)
    if meta.get("kind") != "animation":
        raise ReadError(f"archive holds {meta.get('kind')!r}, not an animation", path)
    from ..errors import AnimationError

    try:
        return Animation(
            points=_need(arrays, "points", path),
            face_vertex_counts=_need(arrays, "face_vertex_counts", path),
            face_vertex_indices=_need(arrays, "face_vertex_indices", path),
            times=_need(arrays, "times", path),
            normals=arrays.get("normals"),
            velocities=arrays.get("velocities"),
            frame_rate=meta["frame_rate"],
            clips=tuple(Clip.from_json(c) for c in meta.get("clips", [])),
            name=meta.get("name", path.stem),
            metadata={**meta.get("metadata", {}), "source": str(path)},
            parts=tuple(Part.from_json(x) for x in meta.get("parts", [])),
        )
    except AnimationError as exc:
        raise ReadError(str(exc), path) from None
    except (KeyError, TypeError, ValueError) as exc:
        raise ReadError(f"corrupt archive ({type(exc).__name__}: {exc})", path) from None


def read_analysis(path: Path) -> Any:
    """Read an Analysis written by :func:`write`."""
    from ..analysis.result import Analysis, LoopTable
    from ..analysis.schema import csr
    from ..errors import AssetJumpError

    arrays, meta = _load(path)
    if meta.get("kind") != "analysis":
        raise ReadError(f"archive holds {meta.get('kind')!r}, not an analysis", path)
    try:
        l = int(_need(arrays, "weights", path).shape[0])
        jm = csr(_need(arrays, "jump_indptr", path), _need(arrays, "jump_indices", path),
                 _need(arrays, "jump_data", path), l)
        loops = LoopTable(
            _need(arrays, "loop_lengths", path), _need(arrays, "loop_costs", path),
            _need(arrays, "loop_offsets", path), _need(arrays, "loop_jumps", path),
            int(meta["loop_max_length"]))
        fields: dict[str, Any] = {k: arrays.get(k) for k in _ANALYSIS_ARRAYS}
        costs = None
        if int(meta.get("version", 1)) >= 2:
            costs = csr(jm.indptr, jm.indices, _need(arrays, "transition_costs", path), l,
                        "transition_costs")
        return Analysis(
            **fields, jump_map=jm, loop_table=loops, errors=meta["errors"],
            transition_costs=costs,
            parts=tuple(Part.from_json(x) for x in meta.get("parts", [])),
            compression_ratio=float(meta["compression_ratio"]),
            clips=tuple(Clip.from_json(c) for c in meta["clips"]),
            topology=Topology(_need(arrays, "face_vertex_counts", path),
                              _need(arrays, "face_vertex_indices", path)),
            frame_rate=float(meta["frame_rate"]), options=meta["options"],
            diagnostics=meta["diagnostics"], metadata={**meta["metadata"], "source": str(path)},
            name=meta.get("name", path.stem),
        )
    except AssetJumpError as exc:
        raise ReadError(exc.message, path) from None
    except (KeyError, TypeError, ValueError, AttributeError) as exc:
        raise ReadError(f"corrupt analysis archive ({type(exc).__name__}: {exc})", path) from None


def _meta(d: dict[str, Any]) -> np.ndarray:
    return np.frombuffer(json.dumps(d, sort_keys=True).encode("utf-8"), dtype=np.uint8)


def write(obj: Any, path: Path) -> None:
    """Write an Animation or Analysis losslessly (uncompressed, deterministic)."""
    from ..analysis.result import Analysis

    if isinstance(obj, Animation):
        arrays = {"points": obj.points, "face_vertex_counts": obj.face_vertex_counts,
                  "face_vertex_indices": obj.face_vertex_indices, "times": obj.times}
        if obj.normals is not None:
            arrays["normals"] = obj.normals
        if obj.velocities is not None:
            arrays["velocities"] = obj.velocities
        meta = {"version": FORMAT_VERSION, "kind": "animation", "frame_rate": obj.frame_rate,
                "clips": [c.to_json() for c in obj.clips], "name": obj.name,
                "metadata": jsonable(obj.metadata), "parts": [p.to_json() for p in obj.parts]}
    elif isinstance(obj, Analysis):
        arrays = {k: getattr(obj, k) for k in _ANALYSIS_ARRAYS if getattr(obj, k) is not None}
        jm = obj.jump_map.tocsr()
        lt = obj.loop_table
        arrays.update(
            jump_data=jm.data, jump_indices=jm.indices, jump_indptr=jm.indptr,
            transition_costs=obj.transition_costs.data,
            loop_lengths=lt.lengths, loop_costs=lt.costs, loop_offsets=lt.jump_offsets,
            loop_jumps=lt.jumps, face_vertex_counts=obj.topology.face_vertex_counts,
            face_vertex_indices=obj.topology.face_vertex_indices)
        meta = {"version": FORMAT_VERSION, "kind": "analysis", "frame_rate": obj.frame_rate,
                "clips": [c.to_json() for c in obj.clips], "name": obj.name,
                "errors": jsonable(obj.errors), "options": jsonable(obj.options),
                "diagnostics": jsonable(obj.diagnostics), "metadata": jsonable(obj.metadata),
                "compression_ratio": obj.compression_ratio, "loop_max_length": lt.max_length,
                "parts": [p.to_json() for p in obj.parts]}
    else:
        raise WriteError(f"npz cannot store {type(obj).__name__}", path)
    arrays["meta"] = _meta(meta)
    # np.savez stamps the current time into each zip entry; fixed ZipInfo dates keep the
    # output byte-identical across runs
    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_STORED) as zf:
        for key in sorted(arrays):
            info = zipfile.ZipInfo(f"{key}.npy", date_time=(1980, 1, 1, 0, 0, 0))
            with zf.open(info, "w", force_zip64=True) as fh:
                np.lib.format.write_array(fh, np.asanyarray(arrays[key]), allow_pickle=False)

"""The one table of what an :class:`~.result.Analysis` stores, and its validation.

Every format (npz, glTF ``extras.assetjump``, USD ``AssetJumpAPI``) serialises the fields of
:data:`FIELDS` under the names given there; tests hold the glTF JSON Schema and the USD
schema against this table. :func:`check_analysis` validates every stored field of an
analysis against the others (shapes against ``n_frames``/``n_points``/``c``/``c*``, index
ranges, finiteness, monotonic offsets) and runs when an :class:`~.result.Analysis` is
constructed, so a tampered file fails at read time with one line naming the field, never
later with an ``IndexError`` in ``generate``.

Shape symbols: ``l`` frames, ``N`` points, ``c``/``cv`` position/velocity components,
``nnz`` jump-map entries, ``n_loops`` loops, ``n_jumps`` loop jumps, ``F`` faces, ``I``
face-vertex indices, ``P`` parts.

:func:`power_of_two_scales` is the one weight remap of the formats: per component the
offset ``lo_k`` (the float32 minimum) and the smallest power of two ``s_k >= range``, so
blend-shape offsets ``s_k F_k`` and back ``offset / s_k`` are exact in float32.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import AnalysisError

__all__ = ["FIELDS", "Field", "check_analysis", "csr", "power_of_two_scales",
           "unit_weights"]



@dataclass(frozen=True)
class Field:
    """One stored field.

    Attributes
    ----------
    name : str
        Attribute of :class:`~.result.Analysis` (``jump_map.indptr``: a component of it).
    dtype : str
        numpy dtype of the values in memory.
    shape : tuple of str
        Shape in the symbols of the module docstring ("3" is a literal).
    optional : bool
        May be absent (None).
    npz : str
        Entry of the npz archive (``meta`` for the JSON document's key).
    gltf : str
        Key of ``extras.assetjump`` (``accessor:X`` for an accessor named ``assetjump.X``,
        ``morph`` for data carried by the morph targets, ``mesh`` by the mesh).
    usd : str
        ``assetjump:`` attribute of the ``AssetJumpAPI`` (``blendShapes`` for data
        carried by them, ``mesh`` by the mesh).
    doc : str
    """

    name: str
    dtype: str
    shape: tuple[str, ...]
    optional: bool
    npz: str
    gltf: str
    usd: str
    doc: str


FIELDS: tuple[Field, ...] = (
    Field("mean", "float32", ("N", "3"), False, "mean", "morph", "mean",
          "Mean frame F0."),
    Field("eigenframes", "float32", ("c", "N", "3"), False, "eigenframes", "morph",
          "blendShapes", "Orthonormal position eigenframes."),
    Field("weights", "float32", ("l", "c"), False, "weights", "accessor:weights", "weights",
          "Position PCA weights."),
    Field("eigenvalues", "float64", ("c",), False, "eigenvalues", "eigenvalues",
          "eigenvalues", "Variance of every position component."),
    Field("explained_variance", "float64", ("c",), False, "explained_variance",
          "explainedVariance", "explainedVariance", "Variance fraction per component."),
    Field("velocity_mean", "float32", ("N", "3"), False, "velocity_mean",
          "accessor:velocityMean", "velocityMean", "Mean velocity frame."),
    Field("velocity_eigenframes", "float32", ("cv", "N", "3"), False, "velocity_eigenframes",
          "accessor:velocityEigenframes", "velocityEigenframes", "Velocity eigenframes."),
    Field("velocity_weights", "float32", ("l", "cv"), False, "velocity_weights",
          "accessor:velocityWeights", "velocityWeights", "Velocity PCA weights."),
    Field("normal_mean", "float32", ("N", "3"), True, "normal_mean", "accessor:normalMean",
          "normalMean", "Mean normals."),
    Field("normal_offsets", "float32", ("c", "N", "3"), True, "normal_offsets", "morph",
          "blendShapes", "Least-squares normal offsets per eigenframe."),
    Field("times", "float64", ("l",), False, "times", "accessor:times", "times",
          "Sample time of every frame, increasing."),
    Field("jump_map.indptr", "int32", ("l+1",), False, "jump_indptr", "accessor:jumpMap.indptr",
          "jumpMap:rowPointers", "CSR row pointers, from 0, non-decreasing, ending at nnz."),
    Field("jump_map.indices", "int32", ("nnz",), False, "jump_indices",
          "accessor:jumpMap.indices", "jumpMap:columnIndices", "CSR column indices in [0, l)."),
    Field("jump_map.data", "float64", ("nnz",), False, "jump_data", "accessor:jumpMap.data",
          "jumpMap:probabilities", "Transition probabilities, finite, >= 0."),
    Field("transition_costs.data", "float64", ("nnz",), False, "transition_costs",
          "accessor:jumpMap.costs", "jumpMap:costs",
          "Cost of every jump-map entry (its sparsity), finite, >= 0."),
    Field("loop_table.lengths", "int32", ("n_loops",), False, "loop_lengths",
          "accessor:loopTable.lengths", "loops:lengths", "Increasing loop lengths >= 2."),
    Field("loop_table.costs", "float64", ("n_loops",), False, "loop_costs",
          "accessor:loopTable.costs", "loops:costs", "Cost of each loop."),
    Field("loop_table.jump_offsets", "int32", ("n_loops+1",), False, "loop_offsets",
          "accessor:loopTable.jumpOffsets", "loops:jumpOffsets",
          "Loop i's jumps are jumps[offsets[i]:offsets[i+1]]; from 0, non-decreasing."),
    Field("loop_table.jumps", "int32", ("n_jumps", "2"), False, "loop_jumps",
          "accessor:loopTable.jumps", "loops:jumps",
          "(source, destination) frame pairs in [0, l)."),
    Field("loop_table.max_length", "int64", (), False, "meta", "loopTable.maxLength",
          "loops:maxLength", "Largest loop length searched."),
    Field("topology.face_vertex_counts", "int32", ("F",), False, "face_vertex_counts", "mesh",
          "mesh", "Vertices per face."),
    Field("topology.face_vertex_indices", "int32", ("I",), False, "face_vertex_indices",
          "mesh", "mesh", "Point index of every face corner."),
    Field("clips", "json", ("clips",), False, "meta", "clips", "clips:names",
          "Frame ranges [start, stop) inside [0, l)."),
    Field("parts", "json", ("P",), False, "meta", "parts", "parts",
          "Part records: name, source address, point and face ranges, material."),
    Field("frame_rate", "float64", (), False, "meta", "frameRate", "frameRate",
          "Frames per second, > 0."),
    Field("compression_ratio", "float64", (), False, "meta", "compressionRatio",
          "compressionRatio", "Raw animation bytes / stored analysis bytes."),
    Field("errors", "json", (), False, "meta", "errors", "errors", "Reconstruction errors."),
    Field("options", "json", (), False, "meta", "options", "options", "Options used."),
    Field("diagnostics", "json", (), False, "meta", "diagnostics", "diagnostics",
          "Analysis report."),
    Field("metadata", "json", (), False, "meta", "metadata", "metadata",
          "Source metadata."),
    Field("name", "str", (), False, "meta", "name", "name", "Name of the animation."),
)


def _fail(field: str, what: str) -> AnalysisError:
    return AnalysisError(f"{field}: {what}")


def _finite(field: str, a: np.ndarray) -> None:
    if a.size and not np.isfinite(a).all():
        raise _fail(field, "non-finite values")


def _monotonic(field: str, offsets: np.ndarray, n: int, end: int) -> None:
    """``offsets`` of ``n`` entries from 0, non-decreasing, ending at ``end``."""
    if offsets.shape != (n,):
        raise _fail(field, f"expected {n} offsets, got shape {offsets.shape}")
    if offsets[0] != 0 or offsets[-1] != end or np.any(np.diff(offsets) < 0):
        raise _fail(field, f"offsets must run from 0 to {end} without decreasing")


def _index_range(field: str, idx: np.ndarray, n: int) -> None:
    if idx.size and (int(idx.min()) < 0 or int(idx.max()) >= n):
        raise _fail(field, f"index outside [0, {n})")


def csr(indptr: Any, indices: Any, data: Any, n: int, what: str = "jump_map") -> Any:
    """An ``n x n`` CSR matrix from stored arrays, checked first (the formats' one CSR check).

    Parameters
    ----------
    indptr : array of int, shape (n + 1,)
        From 0, non-decreasing, ending at ``nnz``.
    indices : array of int, shape (nnz,)
        In ``[0, n)``.
    data : array of float, shape (nnz,)
        Finite, >= 0.
    n : int
    what : str
        Field name for the messages.

    Returns
    -------
    scipy.sparse.csr_matrix of float64, shape (n, n)
        int32 index arrays.

    Raises
    ------
    AnalysisError
        Naming ``what.indptr``, ``what.indices`` or ``what.data``.
    """
    from scipy import sparse

    ptr = np.asarray(indptr)
    idx = np.asarray(indices)
    val = np.asarray(data)
    for name, a in (("indptr", ptr), ("indices", idx)):
        if a.ndim != 1 or (a.size and a.dtype.kind not in "iu"):
            raise _fail(f"{what}.{name}", f"expected a 1-D integer array, got {a.dtype} "
                                          f"{a.shape}")
    if val.ndim != 1 or val.shape != idx.shape:
        raise _fail(f"{what}.data", f"expected {idx.size} values, got shape {val.shape}")
    _monotonic(f"{what}.indptr", ptr, n + 1, idx.size)
    _index_range(f"{what}.indices", idx, n)
    val = val.astype(np.float64)
    _finite(f"{what}.data", val)
    if val.size and float(val.min()) < 0:
        raise _fail(f"{what}.data", "values must be >= 0")
    return sparse.csr_matrix((val, idx.astype(np.int32), ptr.astype(np.int32)), shape=(n, n))


def check_analysis(an: Any) -> None:
    """Validate every stored field of an analysis against the others.

    Parameters
    ----------
    an : Analysis
        Its ``transition_costs`` may still be None (then only the other fields are
        checked; :meth:`~.result.Analysis.__post_init__` recomputes and checks them).

    Raises
    ------
    AnalysisError
        One line naming the first field that is wrong and how.
    """
    from scipy import sparse

    w = np.asarray(an.weights)
    if w.ndim != 2:
        raise _fail("weights", f"expected shape (l, c), got {w.shape}")
    l, c = w.shape
    mean = np.asarray(an.mean)
    if mean.ndim != 2 or mean.shape[1] != 3:
        raise _fail("mean", f"expected shape (N, 3), got {mean.shape}")
    n = mean.shape[0]
    vw = np.asarray(an.velocity_weights)
    if vw.ndim != 2 or vw.shape[0] != l:
        raise _fail("velocity_weights", f"expected shape ({l}, c*), got {vw.shape}")
    cv = vw.shape[1]
    sizes = {"l": l, "N": n, "c": c, "cv": cv, "3": 3, "2": 2}
    for name, shape, optional in (
            ("mean", ("N", "3"), False), ("eigenframes", ("c", "N", "3"), False),
            ("weights", ("l", "c"), False), ("eigenvalues", ("c",), False),
            ("explained_variance", ("c",), False), ("velocity_mean", ("N", "3"), False),
            ("velocity_eigenframes", ("cv", "N", "3"), False),
            ("velocity_weights", ("l", "cv"), False), ("normal_mean", ("N", "3"), True),
            ("normal_offsets", ("c", "N", "3"), True), ("times", ("l",), False)):
        value = getattr(an, name)
        if value is None:
            if not optional:
                raise _fail(name, "missing")
            continue
        a = np.asarray(value)
        want = tuple(sizes[s] for s in shape)
        if a.shape != want:
            raise _fail(name, f"expected shape {want}, got {a.shape}")
        _finite(name, a)
    if (an.normal_mean is None) != (an.normal_offsets is None):
        raise _fail("normal_offsets", "normal_mean and normal_offsets come together")
    times = np.asarray(an.times)
    if l > 1 and np.any(np.diff(times) <= 0):
        raise _fail("times", "must increase")
    if not (isinstance(an.frame_rate, (int, float)) and np.isfinite(an.frame_rate)
            and an.frame_rate > 0):
        raise _fail("frame_rate", f"must be finite and > 0, got {an.frame_rate!r}")

    jm = an.jump_map
    if not sparse.issparse(jm):
        raise _fail("jump_map", f"expected a sparse matrix, got {type(jm).__name__}")
    if jm.shape != (l, l):
        raise _fail("jump_map", f"expected shape {(l, l)}, got {jm.shape}")
    if sparse.isspmatrix_csr(jm) or getattr(jm, "format", "") == "csr":
        _monotonic("jump_map.indptr", np.asarray(jm.indptr), l + 1, int(jm.data.size))
        if np.asarray(jm.indices).size != jm.data.size:
            raise _fail("jump_map.indices", f"expected {jm.data.size} column indices")
        _index_range("jump_map.indices", np.asarray(jm.indices), l)
    data = np.asarray(jm.tocsr().data)
    _finite("jump_map.data", data)
    if data.size and float(data.min()) < 0:
        raise _fail("jump_map.data", "probabilities must be >= 0")

    lt = an.loop_table
    lengths = np.asarray(lt.lengths)
    k = lengths.size
    if lengths.ndim != 1 or np.asarray(lt.costs).shape != (k,):
        raise _fail("loop_table.costs", f"expected {k} costs for {k} lengths")
    _finite("loop_table.costs", np.asarray(lt.costs))
    if k and (int(lengths.min()) < 2 or np.any(np.diff(lengths) <= 0)):
        raise _fail("loop_table.lengths", "must increase from 2 on")
    jumps = np.asarray(lt.jumps)
    if jumps.ndim != 2 or jumps.shape[1] != 2:
        raise _fail("loop_table.jumps", f"expected shape (n_jumps, 2), got {jumps.shape}")
    _monotonic("loop_table.jump_offsets", np.asarray(lt.jump_offsets), k + 1, jumps.shape[0])
    if k and np.any(np.diff(np.asarray(lt.jump_offsets)) < 1):
        raise _fail("loop_table.jump_offsets", "every loop needs at least one jump")
    _index_range("loop_table.jumps", jumps, l)

    for clip in an.clips:
        if not (0 <= clip.start < clip.stop <= l):
            raise _fail("clips", f"{clip.name!r} [{clip.start}, {clip.stop}) outside "
                                 f"[0, {l}]")
    counts = np.asarray(an.topology.face_vertex_counts)
    idx = np.asarray(an.topology.face_vertex_indices)
    if counts.size and (int(counts.min()) < 1 or int(counts.sum()) != idx.size):
        raise _fail("topology.face_vertex_counts", f"counts must be >= 1 and sum to the "
                                                   f"{idx.size} face-vertex indices")
    _index_range("topology.face_vertex_indices", idx, n)


def power_of_two_scales(weights: np.ndarray, *extra: np.ndarray
                        ) -> tuple[np.ndarray, np.ndarray]:
    """Per-component ``(offset, scale)`` mapping weights into [0, 1] exactly.

    Parameters
    ----------
    weights : ndarray of float, shape (l, c)
    *extra : ndarray of float, shape (m, c)
        More weights the range must cover (for example a baked sequence's).

    Returns
    -------
    offset : ndarray of float32, shape (c,)
        The minimum over all rows (float32, so ``w - offset`` is what a reader computes).
    scale : ndarray of float32, shape (c,)
        The smallest power of two at least the range (1 for a constant component): a
        product or quotient with it only changes the float exponent, so eigenframes
        stored as ``scale * F`` come back bit-exact.
    """
    w = np.concatenate([np.asarray(x, np.float64) for x in (weights, *extra)], axis=0)
    if w.shape[0] == 0:
        c = w.shape[1]
        return np.zeros(c, np.float32), np.ones(c, np.float32)
    lo = w.min(axis=0).astype(np.float32)
    rng = w.max(axis=0) - lo.astype(np.float64)
    with np.errstate(divide="ignore"):
        exp = np.where(rng > 0, np.ceil(np.log2(np.where(rng > 0, rng, 1.0))), 0.0)
    scale = np.exp2(exp)
    scale = np.where(scale < rng, scale * 2, scale)  # log2 rounding must never shrink it
    scale = np.where((w - lo.astype(np.float64)).max(axis=0) > scale, scale * 2, scale)
    return lo, scale.astype(np.float32)


def unit_weights(weights: np.ndarray, offset: np.ndarray, scale: np.ndarray) -> np.ndarray:
    """Blend-shape weights ``(w - offset) / scale`` clipped to [0, 1], float32 (l, c)."""
    u = (np.asarray(weights, np.float64) - np.asarray(offset, np.float64)) / np.asarray(
        scale, np.float64)
    return np.clip(u, 0.0, 1.0).astype(np.float32)

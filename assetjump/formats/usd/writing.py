"""Writing USD: plain animations, analysis assets (UsdSkel blend shapes), baked sequences."""

from __future__ import annotations

import contextlib
import itertools
import json
import os
import re
import shutil
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

# pxr at module level: this module is imported only for USD work (which needs it
# anyway), and ``from pxr import X`` inside a function costs 4.4 us a call (measured,
# usd-core 26.11), paid by every per-part helper of a many-part asset
from pxr import Gf, Sdf, Tf, Usd, UsdGeom, Vt

from ..._json import jsonable
from ..._version import __version__
from ...analysis.schema import power_of_two_scales, unit_weights
from ...animation import Animation, Topology, vertex_normals
from ...errors import WriteError
from . import layering as _layering
from .common import diagnostics, log, tf_message, time_codes_for
from .schema import NAMESPACE, SCHEMA_NAME, TYPES

#: 2: analyses store ``jumpMap:costs`` and ``parts``; version-1 assets read with the costs
#: recomputed.
FORMAT_VERSION = 2
CHUNK = 64  # frames per reconstruction chunk; its buffers stay in cache (4x faster than 512)


# -- small helpers ----------------------------------------------------------------------

def _dumps(value: Any) -> str:
    return json.dumps(jsonable(value), sort_keys=True, separators=(",", ":"))


def _identifier(name: str, fallback: str) -> str:
    ident = Tf.MakeValidIdentifier(str(name)) if name else ""
    return ident if ident and ident.strip("_") else fallback


def _vt(value: Any, type_name: str) -> Any:
    """A Vt array of the right type from numpy (FromNumpy copies; that is fine here)."""
    base = type_name[:-2]

    def arr(dtype: Any) -> np.ndarray:
        # a fresh native array: fields of structured arrays export a '=d' buffer format
        # that FromNumpy rejects
        return np.array(value, dtype=np.dtype(dtype).newbyteorder("="), order="C")

    if base in ("point3f", "normal3f", "vector3f", "float3"):
        return Vt.Vec3fArray.FromNumpy(arr(np.float32).reshape(-1, 3))
    if base == "int2":
        return Vt.Vec2iArray.FromNumpy(arr(np.int32).reshape(-1, 2))
    if base == "float":
        return Vt.FloatArray.FromNumpy(arr(np.float32).ravel())
    if base == "double":
        return Vt.DoubleArray.FromNumpy(arr(np.float64).ravel())
    if base == "int":
        return Vt.IntArray.FromNumpy(arr(np.int32).ravel())
    if base == "int64":
        return Vt.Int64Array.FromNumpy(arr(np.int64).ravel())
    if base == "string":
        return Vt.StringArray([str(x) for x in value])
    raise ValueError(f"no Vt conversion for {type_name}")


def _set_aj(prim: Any, name: str, value: Any) -> None:
    """Author ``assetjump:<name>`` with the schema's exact type (uniform)."""
    full = f"{NAMESPACE}:{name}"
    type_name = TYPES[full]
    attr = prim.CreateAttribute(full, Sdf.ValueTypeNames.Find(type_name), False,
                                Sdf.VariabilityUniform)
    if type_name == "string[]":
        value = _vt(list(value), type_name)
    elif type_name.endswith("[]"):
        value = _vt(np.asarray(value), type_name)
    elif type_name == "double":
        value = float(value)
    elif type_name in ("int", "int64"):
        value = int(value)
    elif type_name == "bool":
        value = bool(value)
    else:
        value = str(value)
    attr.Set(value)


@contextlib.contextmanager
def _output_layer(path: Path) -> Iterator[tuple[Any, Path]]:
    """A new stage whose root layer ends up as ``path`` (a usdz package is built for .usdz).

    Yields ``(stage, layer_path)``; the caller saves nothing, this does.
    """
    from . import schema as _usd_schema

    _usd_schema.register()
    suffix = path.suffix.lower()
    tmpdir = None
    if suffix == ".usdz":
        tmpdir = Path(tempfile.mkdtemp(prefix="assetjump-usdz-"))
        layer_path = tmpdir / f"{_package_stem(path)}.usdc"
    else:
        layer_path = path
    try:
        with diagnostics(str(path)):
            # an anonymous layer exported at the end: no clash with a layer of the same
            # path that is open elsewhere in the process, nothing on disk until complete
            layer = Sdf.Layer.CreateAnonymous("assetjump" + layer_path.suffix.lower())
            if layer is None:
                raise WriteError("USD cannot create the layer", path)
            stage = Usd.Stage.Open(layer)
            yield stage, layer_path
            if not layer.Export(str(layer_path)):
                raise WriteError("USD could not write the layer", path)
            if tmpdir is not None:
                _package(path, layer_path)
    except Tf.ErrorException as exc:
        raise WriteError(f"USD error while writing: {tf_message(exc)}", path) from None
    finally:
        if tmpdir is not None:
            shutil.rmtree(tmpdir, ignore_errors=True)


def _package_stem(path: Path) -> str:
    """Name of the layer inside a usdz: the target's stem, even for the facade's temp name."""
    # the facade writes ".<stem>.<random>.tmp.usdz" and renames it; the package must not
    # contain the random part, or two runs would differ
    m = re.fullmatch(r"\.(?P<stem>.+)\.[A-Za-z0-9_]+\.tmp", path.stem)
    stem = m.group("stem") if m else path.stem
    return _identifier(stem.replace(".", "_"), "asset")


def _package(path: Path, layer_path: Path) -> None:
    _package_files(path, [(layer_path, layer_path.name)])


def _package_files(path: Path, files: list[tuple[Path, str]]) -> None:
    """A usdz of ``(file, name in the package)``, the root layer first, deterministic."""
    if path.exists():
        path.unlink()
    # the zip entry's date is the layer file's mtime in local time: pin it to local noon of
    # 1980-01-01 (the earliest zip date), the same entry in every time zone (a fixed epoch
    # second became 1979 west of UTC, which wraps to 2107)
    pinned = time.mktime((1980, 1, 1, 12, 0, 0, 0, 1, -1))
    writer = Sdf.ZipFileWriter.CreateNew(str(path))
    for file, name in files:
        os.utime(file, (pinned, pinned))
        writer.AddFile(str(file), name)
    if not writer.Save():
        raise WriteError("could not write the usdz package", path)


def _stage_setup(stage: Any, root_name: str, root_type: str, tc: np.ndarray, fps: float,
                 meta: dict[str, Any], layer_data: dict[str, Any]) -> Any:
    root = stage.DefinePrim(Sdf.Path.absoluteRootPath.AppendChild(root_name), root_type)
    stage.SetDefaultPrim(root)
    m = meta.get("local_to_world")
    if isinstance(m, (list, tuple)) and len(m) == 16:
        mat = np.asarray(m, np.float64)
        if np.isfinite(mat).all() and not np.array_equal(mat, np.eye(4).ravel()):
            # local-space points keep their source's placement (e.g. a Z-up group)
            UsdGeom.Xformable(root).AddTransformOp().Set(Gf.Matrix4d(*map(float, mat)))
    up = str(meta.get("up_axis", "Y")).upper()
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.z if up == "Z" else UsdGeom.Tokens.y)
    mpu = meta.get("meters_per_unit", 1.0)
    try:
        mpu = float(mpu)
    except (TypeError, ValueError):
        mpu = 1.0
    UsdGeom.SetStageMetersPerUnit(stage, mpu if np.isfinite(mpu) and mpu > 0 else 1.0)
    stage.SetTimeCodesPerSecond(float(fps))
    stage.SetFramesPerSecond(float(fps))
    stage.SetStartTimeCode(float(tc[0]))
    stage.SetEndTimeCode(float(tc[-1]))
    stage.GetRootLayer().customLayerData = {"assetjump": {
        "version": __version__, **{k: v for k, v in layer_data.items() if v is not None}}}
    return root


def _topology_attrs(mesh: Any, topology: Topology) -> None:
    mesh.CreateFaceVertexCountsAttr().Set(Vt.IntArray.FromNumpy(
        np.ascontiguousarray(topology.face_vertex_counts, np.int32)))
    mesh.CreateFaceVertexIndicesAttr().Set(Vt.IntArray.FromNumpy(
        np.ascontiguousarray(topology.face_vertex_indices, np.int32)))
    # the data is a polygon cage sampled from an animation, not a subdivision control cage
    mesh.CreateSubdivisionSchemeAttr().Set(UsdGeom.Tokens.none)


def _extent(lo: np.ndarray, hi: np.ndarray) -> Any:
    """An extent from float64 (3,) corners, rounded to float32 as ``Gf.Vec3f`` rounds: one
    FromNumpy (2 us) instead of two Gf vectors (7.5 us a part)."""
    return Vt.Vec3fArray.FromNumpy(np.array([lo, hi], np.float32))


def _clip_attrs(prim: Any, clips: Any) -> None:
    if clips:
        _set_aj(prim, "clips:names", [c.name for c in clips])
        _set_aj(prim, "clips:starts", np.array([c.start for c in clips], np.int32))
        _set_aj(prim, "clips:stops", np.array([c.stop for c in clips], np.int32))


# -- time-sampled meshes (Animation, or a Sequence baked to points) ----------------------

_Frames = Iterator[tuple[int, np.ndarray, np.ndarray | None, np.ndarray | None]]


def _time_sampled_mesh(stage: Any, mesh_path: Any, topology: Topology, tc: np.ndarray,
                       frames: _Frames) -> None:
    """A new mesh with points/normals/velocities/extent samples from ``frames`` chunks."""
    mesh = UsdGeom.Mesh.Define(stage, mesh_path)
    _topology_attrs(mesh, topology)
    _sample_meshes([(mesh, 0, None)], tc, frames)


def _sample_meshes(targets: list[tuple[Any, int, int | None]], tc: np.ndarray,
                   frames: _Frames) -> None:
    """Author points/normals/velocities/extent samples on meshes, each taking the point
    range ``[a, b)`` of every frame (``b`` None: to the end).

    The samples go straight into the edit layer (``Sdf.Layer.SetTimeSample``, 1.6 us a
    sample against 4 us for ``UsdAttribute.Set``, which also checks and maps each value):
    four per part mesh and frame, what an asset of many parts pays most.
    """
    if not targets:
        return
    layer = targets[0][0].GetPrim().GetStage().GetEditTarget().GetLayer()
    attrs = [(m, m.CreatePointsAttr().GetPath(), m.CreateExtentAttr().GetPath())
             for m, _, _ in targets]
    nrm_attrs: list[Any] = [None] * len(targets)
    vel_attrs: list[Any] = [None] * len(targets)
    from_numpy = Vt.Vec3fArray.FromNumpy
    compute_extent = UsdGeom.PointBased.ComputeExtent
    for start, pts, nrm, vel in frames:
        for i, (mesh, _, _) in enumerate(targets):
            if nrm is not None and nrm_attrs[i] is None:
                nrm_attrs[i] = mesh.CreateNormalsAttr().GetPath()
                mesh.SetNormalsInterpolation(UsdGeom.Tokens.vertex)
            if vel is not None and vel_attrs[i] is None:
                vel_attrs[i] = mesh.CreateVelocitiesAttr().GetPath()
        set_sample = layer.SetTimeSample
        with Sdf.ChangeBlock():
            for i, (_, a, b) in enumerate(targets):
                _, pts_attr, ext_attr = attrs[i]
                nrm_attr, vel_attr = nrm_attrs[i], vel_attrs[i]
                whole = a == 0 and b is None
                p = pts if whole else pts[:, a:b]
                nn = nrm if (whole or nrm is None) else nrm[:, a:b]
                vv = vel if (whole or vel is None) else vel[:, a:b]
                for j in range(p.shape[0]):
                    t = float(tc[start + j])
                    vp = from_numpy(p[j])
                    set_sample(pts_attr, t, vp)
                    # C++ per frame: a numpy min/max over (frames, N, 3) is a strided pass
                    set_sample(ext_attr, t, compute_extent(vp))
                    if nn is not None:
                        set_sample(nrm_attr, t, from_numpy(nn[j]))
                    if vv is not None:
                        set_sample(vel_attr, t, from_numpy(vv[j]))


def write_animation(anim: Animation, path: Path) -> None:
    meta = dict(anim.metadata)
    tc = time_codes_for(anim.times, anim.frame_rate)
    with _output_layer(path) as (stage, _):
        root = _stage_setup(stage, _identifier(anim.name, "animation"), "Xform", tc,
                            anim.frame_rate, meta, {"kind": "animation",
                                                    "source": meta.get("source")})
        root.AddAppliedSchema(SCHEMA_NAME)  # works with or without the plugin
        _set_aj(root, "formatVersion", FORMAT_VERSION)
        _set_aj(root, "kind", "animation")
        _set_aj(root, "name", anim.name)
        _set_aj(root, "frameRate", anim.frame_rate)
        _set_aj(root, "times", anim.times)
        _set_aj(root, "metadata", _dumps({k: v for k, v in meta.items() if k != "source"}))
        _clip_attrs(root, anim.clips)

        def frames() -> Iterator[tuple[int, np.ndarray, np.ndarray | None, np.ndarray | None]]:
            for a in range(0, anim.n_frames, CHUNK):
                b = min(a + CHUNK, anim.n_frames)
                yield a, anim.points[a:b], (None if anim.normals is None
                                            else anim.normals[a:b]), (
                    None if anim.velocities is None else anim.velocities[a:b])

        _time_sampled_mesh(stage, root.GetPath().AppendChild("Mesh"), anim.topology, tc,
                           frames())


# -- analysis assets ------------------------------------------------------------------------

def _analysis_attrs(root: Any, an: Any, lo: np.ndarray, scale: np.ndarray) -> None:
    jm = an.jump_map.tocsr()
    jm.sort_indices()
    lt = an.loop_table
    _set_aj(root, "formatVersion", FORMAT_VERSION)
    _set_aj(root, "name", an.name)
    _set_aj(root, "frameRate", an.frame_rate)
    _set_aj(root, "times", an.times)
    _set_aj(root, "nComponents", an.n_components)
    _set_aj(root, "nVelocityComponents", an.n_velocity_components)
    _set_aj(root, "mean", an.mean)
    if an.normal_mean is not None:
        _set_aj(root, "normalMean", an.normal_mean)
    _set_aj(root, "weights", an.weights)
    _set_aj(root, "weightOffsets", lo)
    _set_aj(root, "weightScales", scale)
    _set_aj(root, "eigenvalues", an.eigenvalues)
    _set_aj(root, "explainedVariance", an.explained_variance)
    _set_aj(root, "velocityMean", an.velocity_mean)
    _set_aj(root, "velocityEigenframes", an.velocity_eigenframes)
    _set_aj(root, "velocityWeights", an.velocity_weights)
    _set_aj(root, "jumpMap:rowPointers", jm.indptr)
    _set_aj(root, "jumpMap:columnIndices", jm.indices)
    _set_aj(root, "jumpMap:probabilities", jm.data)
    _set_aj(root, "jumpMap:costs", an.transition_costs.data)
    _set_aj(root, "loops:lengths", lt.lengths)
    _set_aj(root, "loops:costs", lt.costs)
    _set_aj(root, "loops:jumpOffsets", lt.jump_offsets)
    _set_aj(root, "loops:jumps", np.asarray(lt.jumps).reshape(-1, 2))
    _set_aj(root, "loops:maxLength", lt.max_length)
    _clip_attrs(root, an.clips)
    _set_aj(root, "compressionRatio", an.compression_ratio)
    _set_aj(root, "options", _dumps(an.options))
    _set_aj(root, "errors", _dumps(an.errors))
    _set_aj(root, "diagnostics", _dumps(an.diagnostics))
    _set_aj(root, "metadata", _dumps({k: v for k, v in an.metadata.items() if k != "source"}))
    _parts_attr(root, an.parts)


def _parts_attr(root: Any, parts: Any) -> None:
    _set_aj(root, "parts", _dumps([p.to_json() for p in parts]))


def _weight_remap_attrs(root: Any, an: Any, lo: np.ndarray, scale: np.ndarray) -> None:
    """What a sequence baked as weights needs to be read back: the component count, the
    mean and the [0, 1] remap of its weights."""
    _set_aj(root, "nComponents", an.n_components)
    _set_aj(root, "mean", an.mean)
    _set_aj(root, "weightOffsets", lo)
    _set_aj(root, "weightScales", scale)


def _point_bounds(rest: np.ndarray, offsets: np.ndarray,
                  wmax: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per point, the lowest and highest corner over every pose ``rest + sum_k u_k
    offsets_k`` with ``u_k in [0, wmax_k]``: float64 (N, 3) each, from ``rest`` float64
    (N, 3), ``offsets`` (C, N, 3) and ``wmax`` (C,). Point by point (the sum over the
    components runs in the same order for any slice of the points), so the bounds of a
    part are these rows' min and max, bit for bit."""
    d = offsets.astype(np.float64) * wmax.astype(np.float64)[:, None, None]
    return rest + np.minimum(d, 0).sum(axis=0), rest + np.maximum(d, 0).sum(axis=0)


def _conservative_bounds(rest: np.ndarray, offsets: np.ndarray,
                         wmax: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A box holding every pose ``rest + sum_k u_k offsets_k`` with ``u_k in [0, wmax_k]``."""
    lo, hi = _point_bounds(rest, offsets, wmax)
    return lo.min(axis=0), hi.max(axis=0)


class _Shapes:
    """The blend-shape form of an analysis: rest points (the mean plus the folded weight
    offsets ``lo``), offsets (eigenframes times the power-of-two scales, exact), and the
    same for normals; all (…, N, 3), sliced per part mesh."""

    def __init__(self, an: Any, lo: np.ndarray, scale: np.ndarray,
                 unit_weights: np.ndarray) -> None:
        eig = an.eigenframes.astype(np.float32)
        self.names = [f"eigenframe{k + 1:03d}" for k in range(an.n_components)]
        self.tokens = Vt.TokenArray(self.names)  # one for every part (values are shared)
        self.offsets = eig * scale[:, None, None]  # exact: power-of-two scales
        self.rest64 = an.mean.astype(np.float64) + np.tensordot(
            lo.astype(np.float64), eig.astype(np.float64), axes=1)
        self.rest = self.rest64.astype(np.float32)
        self.nrest = self.noffsets = None
        if an.normal_mean is not None and an.normal_offsets is not None:
            self.nrest = (an.normal_mean.astype(np.float64) + np.tensordot(
                lo.astype(np.float64), an.normal_offsets.astype(np.float64), axes=1)
            ).astype(np.float32)
            self.noffsets = (an.normal_offsets * scale[:, None, None]).astype(np.float32)
        self.wmax = (unit_weights.max(axis=0) if unit_weights.size
                     else np.zeros(an.n_components, np.float32))
        # once for all points: ~12 numpy calls a part mesh otherwise (25 us each)
        self.lo_points, self.hi_points = _point_bounds(self.rest64, self.offsets, self.wmax)
        self._bounds: dict[tuple[int, int], tuple[np.ndarray, np.ndarray]] = {}

    def prepare(self, ranges: list[tuple[int, int]]) -> None:
        """The extents of the part meshes ``[a, b)`` (consecutive, covering every point)
        in two numpy calls for all of them, not two a part (min and max are exact: the
        same bits)."""
        n = self.lo_points.shape[0]
        if not ranges or ranges[0][0] != 0 or ranges[-1][1] != n or any(
                b <= a for a, b in ranges) or any(
                x[1] != y[0] for x, y in itertools.pairwise(ranges)):
            return
        starts = [a for a, _ in ranges]
        lo = np.minimum.reduceat(self.lo_points, starts, axis=0)
        hi = np.maximum.reduceat(self.hi_points, starts, axis=0)
        self._bounds = {r: (lo[i], hi[i]) for i, r in enumerate(ranges)}

    def author(self, stage: Any, mesh: Any, a: int, b: int, prefix: str = "",
               later: list[Any] | None = None, targets_set: bool = False) -> None:
        """Points, normals, extent and blend shapes of points ``[a, b)`` on ``mesh``.

        Authored at the Sdf level (what the schema calls would author, in their order):
        the per-part cost of a many-part asset, 12 blend shapes a part. ``later``: the
        blend shape prims are left there as a function of the layer (see
        :class:`.layering.Written`) instead of created now; ``targets_set``: the mesh's
        ``skel:blendShapeTargets`` already name them (:attr:`.layering.Written.targets`).
        """
        names = Sdf.ValueTypeNames
        from_numpy = Vt.Vec3fArray.FromNumpy
        blo, bhi = self._bounds.get((a, b)) or (self.lo_points[a:b].min(axis=0),
                                                self.hi_points[a:b].max(axis=0))
        with Sdf.ChangeBlock():
            layer, path = stage.GetEditTarget().GetLayer(), mesh.GetPath()
            spec = _layering.prim_spec(layer, path)
            _layering.attr_spec(spec, "points", names.Point3fArray).default = from_numpy(
                np.ascontiguousarray(self.rest[a:b]))
            if self.nrest is not None:
                nrm = _layering.attr_spec(spec, "normals", names.Normal3fArray)
                nrm.default = from_numpy(np.ascontiguousarray(self.nrest[a:b]))
                nrm.SetInfo("interpolation", "vertex")
            _layering.attr_spec(spec, "extent", names.Float3Array).default = _extent(blo, bhi)
            _layering.apply_schema(spec, "SkelBindingAPI")
            _layering.attr_spec(spec, "skel:blendShapes", names.TokenArray,
                                uniform=True).default = self.tokens
            if later is not None and targets_set:
                # the relationship is the override's (made by _override_mesh, naming
                # them): its targets before the prims give the same bytes
                later.append(lambda layer: self._blend_shapes(layer, path, a, b, prefix))
                return
            self._blend_shapes(layer, path, a, b, prefix)
            if not targets_set:
                # a new relationship (a standalone asset) follows the prims, as before,
                # or a usdc stores it differently
                _layering.set_targets(spec, "skel:blendShapeTargets",
                                      [path.AppendChild(prefix + name) for name in self.names])

    def _blend_shapes(self, layer: Any, path: Any, a: int, b: int, prefix: str) -> None:
        """The blend shape prims of points ``[a, b)`` under the mesh spec at ``path``."""
        from_numpy = Vt.Vec3fArray.FromNumpy
        spec = layer.GetPrimAtPath(path)
        # attr_spec(new=True) inlined: the blend shapes are most of a part's specs
        just_create, get_attr = Sdf.JustCreatePrimAttributeInLayer, layer.GetAttributeAtPath
        vec3f, uniform = Sdf.ValueTypeNames.Vector3fArray, Sdf.VariabilityUniform
        with Sdf.ChangeBlock():
            for k, name in enumerate(self.names):
                bs_path = Sdf.PrimSpec(spec, prefix + name, Sdf.SpecifierDef,
                                       "BlendShape").path
                where = bs_path.AppendProperty("offsets")
                just_create(layer, where, vec3f, uniform, False)
                get_attr(where).default = from_numpy(np.ascontiguousarray(self.offsets[k, a:b]))
                if self.noffsets is not None:
                    where = bs_path.AppendProperty("normalOffsets")
                    just_create(layer, where, vec3f, uniform, False)
                    get_attr(where).default = from_numpy(
                        np.ascontiguousarray(self.noffsets[k, a:b]))


def _skel_asset(stage: Any, root: Any, an: Any, lo: np.ndarray, scale: np.ndarray,
                unit_weights: np.ndarray, tc: np.ndarray) -> None:
    """Skeleton (one identity joint), Mesh with blend shapes, SkelAnimation of weights."""
    shapes = _Shapes(an, lo, scale, unit_weights)
    skel = _layering.skeleton(stage, root.GetPath(), shapes.names, unit_weights, tc,
                              skel_name="Skeleton", anim_name="Animation", reset_xform=False)
    mesh = UsdGeom.Mesh.Define(stage, root.GetPath().AppendChild("Mesh"))
    _topology_attrs(mesh, an.topology)
    _layering.bind_rigidly(mesh.GetPrim(), skel)
    shapes.author(stage, mesh, 0, an.n_points)


def write_analysis(an: Any, path: Path, *, flatten: bool = False) -> None:
    if an.n_frames < 1:
        raise WriteError("analysis has no frames", path)
    lo, scale = power_of_two_scales(an.weights)
    tc = time_codes_for(an.times, an.frame_rate)
    meta = dict(an.metadata)
    unit = unit_weights(an.weights, lo, scale)
    layer_data = {"kind": "analysis", "source": meta.get("source"),
                  "options": _dumps(an.options)}
    src = _layering.find_source(meta, an.parts, path)
    if src is not None:
        shapes = _Shapes(an, lo, scale, unit)

        def author(w: _layering.Written) -> None:
            _set_aj(w.root, "kind", "analysis")
            _analysis_attrs(w.root, an, lo, scale)
            _author_parts(w, an.parts, shapes)

        _layering.layer_over(path, src, tc, an.frame_rate, layer_data, shapes.names, unit,
                             shapes.nrest is not None, True, author, flatten=flatten)
        return
    with _output_layer(path) as (stage, _):
        root = _stage_setup(stage, _identifier(an.name, "analysis"), "SkelRoot", tc,
                            an.frame_rate, meta, layer_data)
        root.AddAppliedSchema(SCHEMA_NAME)  # works with or without the plugin
        _set_aj(root, "kind", "analysis")
        _analysis_attrs(root, an, lo, scale)
        _set_aj(root, "partMeshes", [str(root.GetPath().AppendChild("Mesh"))])
        _skel_asset(stage, root, an, lo, scale, unit, tc)


def _author_parts(w: Any, parts: Any, shapes: _Shapes) -> None:
    """Each part's slice of the blend shapes on its own source mesh."""
    from .layering import PREFIX

    _set_aj(w.root, "partMeshes", [str(m.GetPath()) for m in w.meshes])
    shapes.prepare([(p.point_start, p.point_stop) for p in parts])
    for part, mesh in zip(parts, w.meshes):
        shapes.author(w.stage, mesh, part.point_start, part.point_stop, PREFIX, w.later,
                      w.targets)


# -- sequences --------------------------------------------------------------------------

def _sequence_attrs(root: Any, seq: Any, bake: str) -> None:
    tr = seq.transitions
    _set_aj(root, "formatVersion", FORMAT_VERSION)
    _set_aj(root, "kind", "sequence")
    _set_aj(root, "name", seq.analysis.name)
    _set_aj(root, "sequence:sourceFrames", seq.source_frames)
    _set_aj(root, "sequence:transitionFrom", tr["from"])
    _set_aj(root, "sequence:transitionTo", tr["to"])
    _set_aj(root, "sequence:transitionStart", tr["start"])
    _set_aj(root, "sequence:transitionBlend", tr["blend"])
    _set_aj(root, "sequence:transitionCost", tr["cost"])
    if seq.seed is not None:
        _set_aj(root, "sequence:seed", int(seq.seed))
    _set_aj(root, "sequence:isLoop", bool(seq.is_loop))
    _set_aj(root, "sequence:frameRate", seq.frame_rate)
    _set_aj(root, "sequence:bake", bake)
    _set_aj(root, "sequence:options", _dumps(seq.options))
    _set_aj(root, "metadata", _dumps({k: v for k, v in seq.analysis.metadata.items()
                                      if k != "source"}))


def _sequence_frames(seq: Any) -> Iterator[tuple[int, np.ndarray, np.ndarray | None,
                                                  np.ndarray]]:
    """Chunks of (start, points, normals, velocities) reconstructed from the weights.

    Views of buffers reused for the next chunk: the consumer copies them into Vt arrays.
    """
    from ...synthesis.reconstruct import reconstruct_chunks

    an = seq.analysis
    for ch in reconstruct_chunks(an, seq, CHUNK, normals=True, velocities=True, reuse=True):
        assert ch.velocities is not None
        nrm = (ch.normals if ch.normals is not None
               else vertex_normals(ch.points, an.topology))
        yield ch.start, ch.points, nrm, ch.velocities


def write_sequence(seq: Any, path: Path, *, bake: str = "weights",
                   flatten: bool = False) -> None:
    if bake not in ("weights", "points"):
        raise WriteError(f"bake must be 'weights' or 'points', got {bake!r}", path)
    if seq.n_frames < 1:
        raise WriteError("sequence has no frames", path)
    an = seq.analysis
    tc = time_codes_for(seq.times, seq.frame_rate)
    meta = dict(an.metadata)
    layer_data = {"kind": "sequence", "bake": bake, "source": meta.get("source"),
                  "options": _dumps(seq.options),
                  "seed": None if seq.seed is None else int(seq.seed),
                  "analysis_options": _dumps(an.options)}
    name = _identifier(an.name, "sequence")
    # the same remap as the analysis asset whenever the weights stay in its range
    lo, scale = power_of_two_scales(an.weights, seq.weights)
    src = _layering.find_source(meta, an.parts, path)
    if src is not None:
        if bake == "weights":
            unit = unit_weights(seq.weights, lo, scale)
            shapes = _Shapes(an, lo, scale, unit)

            def author(w: _layering.Written) -> None:
                _sequence_attrs(w.root, seq, bake)
                _weight_remap_attrs(w.root, an, lo, scale)
                _parts_attr(w.root, an.parts)
                _author_parts(w, an.parts, shapes)

            _layering.layer_over(path, src, tc, seq.frame_rate, layer_data, shapes.names,
                                 unit, shapes.nrest is not None, True, author,
                                 flatten=flatten)
        else:
            def author_points(w: _layering.Written) -> None:
                _sequence_attrs(w.root, seq, bake)
                _parts_attr(w.root, an.parts)
                _set_aj(w.root, "partMeshes", [str(m.GetPath()) for m in w.meshes])
                _sample_meshes([(m, p.point_start, p.point_stop)
                                for p, m in zip(an.parts, w.meshes)], tc,
                               _sequence_frames(seq))

            _layering.layer_over(path, src, tc, seq.frame_rate, layer_data, [], None, True,
                                 False, author_points, flatten=flatten)
        log.debug("wrote %d-frame sequence (%s) over %s to %s", seq.n_frames, bake,
                  src.path, path)
        return
    with _output_layer(path) as (stage, _):
        if bake == "weights":
            root = _stage_setup(stage, name, "SkelRoot", tc, seq.frame_rate, meta, layer_data)
            root.AddAppliedSchema(SCHEMA_NAME)  # works with or without the plugin
            _sequence_attrs(root, seq, bake)
            _weight_remap_attrs(root, an, lo, scale)
            _skel_asset(stage, root, an, lo, scale, unit_weights(seq.weights, lo, scale), tc)
        else:
            root = _stage_setup(stage, name, "Xform", tc, seq.frame_rate, meta, layer_data)
            root.AddAppliedSchema(SCHEMA_NAME)  # works with or without the plugin
            _sequence_attrs(root, seq, bake)
            _time_sampled_mesh(stage, root.GetPath().AppendChild("Mesh"), an.topology, tc,
                               _sequence_frames(seq))
    log.debug("wrote %d-frame sequence (%s) to %s", seq.n_frames, bake, path)

"""Reading USD: time-sampled and UsdSkel-skinned meshes into an Animation; analysis assets."""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ...animation import Animation, Clip, Part, Topology
from ...errors import AnimationError, AssetJumpError, ReadError
from .common import diagnostics, open_stage, stage_meta, tf_message

MIN_FRAMES = 3
_NS = "assetjump:"


# -- finding the animated mesh --------------------------------------------------------------

def _skinned_meshes(stage: Any) -> dict[str, Any]:
    """Mesh path -> its SkelRoot prim, for meshes UsdSkel deforms over time."""
    from pxr import Usd, UsdGeom, UsdSkel

    found: dict[str, Any] = {}
    cache = UsdSkel.Cache()
    for prim in stage.Traverse():
        if not prim.IsA(UsdSkel.Root):
            continue
        root = UsdSkel.Root(prim)
        cache.Populate(root, Usd.PrimDefaultPredicate)
        for binding in cache.ComputeSkelBindings(root, Usd.PrimDefaultPredicate):
            skel_query = cache.GetSkelQuery(binding.GetSkeleton())
            anim = skel_query.GetAnimQuery() if skel_query else None
            joints_move = shapes_move = False
            if anim:
                joints_move = len(anim.GetJointTransformTimeSamples()) > 1
                shapes_move = len(anim.GetBlendShapeWeightTimeSamples()) > 1
            for target in binding.GetSkinningTargets():
                tprim = target.GetPrim()
                if not tprim.IsA(UsdGeom.Mesh):
                    continue
                moves = (joints_move and target.HasJointInfluences()) or (
                    shapes_move and target.HasBlendShapes())
                if moves:
                    found.setdefault(str(tprim.GetPath()), prim)
    return found


def _candidates(stage: Any) -> tuple[list[str], dict[str, Any], dict[str, int]]:
    """Animated mesh paths in traversal order, their SkelRoots, and sample counts."""
    from pxr import Usd, UsdGeom

    skinned = _skinned_meshes(stage)
    animated: list[str] = []
    counts: dict[str, int] = {}
    # instance proxies too: a mesh inside an instanced prototype is still readable by path
    for prim in stage.Traverse(Usd.TraverseInstanceProxies(Usd.PrimDefaultPredicate)):
        if not prim.IsA(UsdGeom.Mesh):
            continue
        p = str(prim.GetPath())
        n = UsdGeom.Mesh(prim).GetPointsAttr().GetNumTimeSamples()
        counts[p] = n
        if p in skinned or n > 1:
            animated.append(p)
    return animated, skinned, counts


def _select(path: Path, stage: Any, mesh: str | None) -> tuple[Any, Any | None]:
    from pxr import Sdf, UsdGeom

    animated, skinned, counts = _candidates(stage)
    listing = ", ".join(animated) or "none"
    if mesh is not None:
        if not Sdf.Path.IsValidPathString(str(mesh)) or not str(mesh).startswith("/"):
            raise ReadError(f"mesh={mesh!r} is not an absolute prim path (animated meshes: "
                            f"{listing})", path)
        prim = stage.GetPrimAtPath(str(mesh))
        if not prim:
            raise ReadError(f"no prim {mesh} (animated meshes: {listing})", path)
        if not prim.IsA(UsdGeom.Mesh):
            raise ReadError(f"prim {mesh} is a {prim.GetTypeName() or 'typeless prim'}, not a "
                            f"Mesh (animated meshes: {listing})", path)
        if str(prim.GetPath()) not in animated:
            n = counts.get(str(prim.GetPath()), 0)
            raise ReadError(f"mesh {mesh} is not animated ({n} time sample(s) of points, no "
                            f"skinning); an analysis needs at least {MIN_FRAMES} frames "
                            f"(animated meshes: {listing})", path)
        p = str(prim.GetPath())
        return prim, skinned.get(p)
    if not animated:
        single = [p for p, n in counts.items() if n == 1]
        if single:
            raise ReadError(f"mesh {single[0]} has a single frame; an analysis needs at least "
                            f"{MIN_FRAMES} frames", path)
        if counts:
            raise ReadError(f"no animated mesh (meshes without time samples: "
                            f"{', '.join(counts)})", path)
        raise ReadError("no Mesh prim in the stage", path)
    if len(animated) > 1:
        raise ReadError(f"{len(animated)} animated meshes qualify: {listing}; choose one with "
                        f"mesh=PRIM_PATH (--mesh on the command line)", path)
    return stage.GetPrimAtPath(animated[0]), skinned.get(animated[0])


# -- baking and sampling ----------------------------------------------------------------

def _skel_time_codes(stage: Any, root: Any, mesh_path: str) -> np.ndarray:
    """Time codes of the joint and blend-shape animation that deforms ``mesh_path``."""
    from pxr import Usd, UsdSkel

    cache = UsdSkel.Cache()
    sroot = UsdSkel.Root(root)
    cache.Populate(sroot, Usd.PrimDefaultPredicate)
    times: set[float] = set()
    for binding in cache.ComputeSkelBindings(sroot, Usd.PrimDefaultPredicate):
        if not any(str(t.GetPrim().GetPath()) == mesh_path for t in binding.GetSkinningTargets()):
            continue
        q = cache.GetSkelQuery(binding.GetSkeleton())
        anim = q.GetAnimQuery() if q else None
        if anim:
            times.update(anim.GetJointTransformTimeSamples())
            times.update(anim.GetBlendShapeWeightTimeSamples())
    tc = np.array(sorted(times), dtype=np.float64)
    if stage.HasAuthoredTimeCodeRange() and tc.size:
        inside = (tc >= stage.GetStartTimeCode()) & (tc <= stage.GetEndTimeCode())
        tc = tc[inside] if inside.sum() >= MIN_FRAMES else tc
    return tc


def _normals_for_baking(mesh: Any) -> None:
    """Move authored ``primvars:normals`` to ``normals`` in the session layer.

    Measured: BakeSkinning skins the ``normals`` attribute but leaves ``primvars:normals``
    static (which would then be wrong on every moved frame). The primvar is blocked in the
    session layer so the baked attribute is the one read back.
    """
    from pxr import UsdGeom

    pv = UsdGeom.PrimvarsAPI(mesh).GetPrimvar("normals")
    if not pv or not pv.HasAuthoredValue() or pv.GetAttr().GetNumTimeSamples() > 1:
        return
    value = pv.ComputeFlattened()
    if value is None:
        return
    mesh.CreateNormalsAttr().Set(value)
    mesh.SetNormalsInterpolation(pv.GetInterpolation())
    pv.GetAttr().Block()
    if pv.GetIndicesAttr().HasAuthoredValue():
        pv.GetIndicesAttr().Block()


def _bake(path: Path, stage: Any, root: Any, tc: np.ndarray) -> None:
    """UsdSkel's own skinning at ``tc``, written into the session layer (file untouched)."""
    from pxr import Gf, Tf, UsdSkel

    session = stage.GetSessionLayer()
    stage.SetEditTarget(session)
    # measured (usd-core 26.11): BakeSkinning authors whole time codes of the edit layer,
    # and a session layer keeps its default 24 timeCodesPerSecond, so in a 30 fps stage
    # the samples land every 1.25 codes. With the session layer at the stage's rate they
    # land on the animation's (whole) time codes. It stays set: the stage is ours alone
    # and clearing it would rescale the baked samples again.
    session.timeCodesPerSecond = stage.GetTimeCodesPerSecond()
    try:
        with diagnostics(str(path)):
            ok = UsdSkel.BakeSkinning(UsdSkel.Root(root), Gf.Interval(tc[0], tc[-1]))
    except Tf.ErrorException as exc:
        raise ReadError(f"UsdSkel could not bake {root.GetPath()}: {tf_message(exc)}",
                        path) from None
    if not ok:
        raise ReadError(f"UsdSkel could not bake the skinning of {root.GetPath()}", path)


def _topology(path: Path, mesh: Any) -> tuple[np.ndarray, np.ndarray]:
    counts_attr, idx_attr = mesh.GetFaceVertexCountsAttr(), mesh.GetFaceVertexIndicesAttr()
    for attr in (counts_attr, idx_attr):
        samples = attr.GetTimeSamples()
        if len(samples) > 1:
            first = np.asarray(attr.Get(samples[0]))
            for t in samples[1:]:
                other = np.asarray(attr.Get(t))
                if other.shape != first.shape or not np.array_equal(other, first):
                    raise ReadError(
                        f"topology of {mesh.GetPath()} changes over time ({attr.GetName()} "
                        f"differs at time code {t:g}); assetjump needs constant topology", path)
    counts = counts_attr.Get(counts_attr.GetTimeSamples()[0] if counts_attr.GetNumTimeSamples()
                             else 0)
    indices = idx_attr.Get(idx_attr.GetTimeSamples()[0] if idx_attr.GetNumTimeSamples() else 0)
    if counts is None or indices is None:
        raise ReadError(f"mesh {mesh.GetPath()} has no faceVertexCounts/faceVertexIndices", path)
    return (np.array(counts, dtype=np.int32), np.array(indices, dtype=np.int32))


def _check_spacing(path: Path, prim_path: str, tc: np.ndarray) -> float:
    """Median spacing of the time codes; a gap means samples are missing."""
    d = np.diff(tc)
    step = float(np.median(d))
    if step <= 0:
        raise ReadError(f"points of {prim_path} have non-increasing time codes", path)
    big = np.flatnonzero(d > 1.5 * step)
    if big.size:
        i = int(big[0])
        raise ReadError(
            f"points of {prim_path} are missing samples: gap from time code {tc[i]:g} to "
            f"{tc[i + 1]:g} (regular spacing {step:g})", path)
    small = np.flatnonzero(d < step / 1.5)
    if small.size:
        i = int(small[0])
        raise ReadError(
            f"points of {prim_path} are irregularly sampled: time codes {tc[i]:g} and "
            f"{tc[i + 1]:g} (regular spacing {step:g})", path)
    return step


def _sample_points(path: Path, attr: Any, tc: np.ndarray, prim_path: str) -> np.ndarray:
    first = attr.Get(tc[0])
    if first is None:
        raise ReadError(f"{prim_path}.points has no value at time code {tc[0]:g}", path)
    n = len(first)
    out = np.empty((tc.size, n, 3), np.float32)
    for i, t in enumerate(tc):
        v = attr.Get(t)
        if v is None or len(v) != n:
            got = "no value" if v is None else f"{len(v)} points"
            raise ReadError(
                f"{prim_path}.points has {got} at time code {t:g} but {n} at {tc[0]:g} "
                f"(topology changes over time)", path)
        out[i] = np.asarray(v)
    return out


def _normals_source(mesh: Any) -> tuple[Any, str] | None:
    """The normals primvar (which wins, per UsdGeom) or the ``normals`` attribute."""
    from pxr import UsdGeom

    pv = UsdGeom.PrimvarsAPI(mesh).GetPrimvar("normals")
    if pv and pv.HasAuthoredValue():
        return pv, pv.GetInterpolation()
    attr = mesh.GetNormalsAttr()
    if attr and attr.HasAuthoredValue():
        return attr, mesh.GetNormalsInterpolation()
    return None


def _sample_normals(mesh: Any, tc: np.ndarray, n_points: int, indices: np.ndarray,
                    points_vary: bool) -> tuple[np.ndarray | None, str]:
    from pxr import UsdGeom

    src = _normals_source(mesh)
    if src is None:
        return None, "none"
    obj, interp = src
    attr = obj.GetAttr() if isinstance(obj, UsdGeom.Primvar) else obj
    if points_vary and attr.GetNumTimeSamples() < 2:
        # static normals on moving points would be wrong after the first frame
        return None, "static (ignored)"
    if interp not in (UsdGeom.Tokens.vertex, UsdGeom.Tokens.varying, UsdGeom.Tokens.faceVarying):
        return None, f"{interp} (ignored)"
    out = np.empty((tc.size, n_points, 3), np.float32)
    counts = np.bincount(indices, minlength=n_points).astype(np.float32)
    counts[counts == 0] = 1
    for i, t in enumerate(tc):
        if isinstance(obj, UsdGeom.Primvar):
            value = obj.ComputeFlattened(t)
        else:
            value = obj.Get(t)
        arr = np.asarray(value, dtype=np.float32) if value is not None else None
        if interp == UsdGeom.Tokens.faceVarying:
            if arr is None or arr.shape[0] != indices.size:
                return None, "faceVarying (wrong length, ignored)"
            acc = np.zeros((n_points, 3), np.float64)
            np.add.at(acc, indices, arr)
            arr = (acc / counts[:, None]).astype(np.float32)
        elif arr is None or arr.shape[0] != n_points:
            return None, f"{interp} (wrong length, ignored)"
        length = np.linalg.norm(arr, axis=1, keepdims=True)
        # unit normals pass unchanged (bit-exact round trips); others are normalised
        fix = (np.abs(length - 1) > 1e-6) & (length > 0)
        out[i] = np.where(fix, arr / np.where(fix, length, 1), arr)
    return out, str(interp)


def _world(stage: Any, prim: Any, tc: np.ndarray, points: np.ndarray,
           normals: np.ndarray | None) -> tuple[np.ndarray, np.ndarray | None]:
    from pxr import UsdGeom

    pts = np.empty_like(points)
    nrm = None if normals is None else np.empty_like(normals)
    for i, t in enumerate(tc):
        m = np.array(UsdGeom.XformCache(t).GetLocalToWorldTransform(prim), dtype=np.float64)
        # Gf matrices act on row vectors: p' = [p, 1] @ M
        pts[i] = (points[i].astype(np.float64) @ m[:3, :3] + m[3, :3]).astype(np.float32)
        if normals is not None and nrm is not None:
            nm = np.linalg.inv(m[:3, :3]).T
            v = normals[i].astype(np.float64) @ nm
            length = np.linalg.norm(v, axis=1, keepdims=True)
            nrm[i] = (v / np.where(length > 0, length, 1)).astype(np.float32)
    return pts, nrm


_PLACEMENT_KEYS = ("local_to_world", "local_to_world_varies")


def _placement(prim: Any, tc: np.ndarray) -> dict[str, Any]:
    """The mesh's local-to-world matrix at the first frame (when not the identity).

    Local-space points lose the asset's orientation (RiggedSimple's Z_UP group); writers
    author this matrix on the root prim so a written asset is placed like its source.
    """
    from pxr import UsdGeom

    cache = UsdGeom.XformCache(float(tc[0]))

    def at(t: float) -> np.ndarray:
        cache.SetTime(t)
        return np.array(cache.GetLocalToWorldTransform(prim), np.float64)

    m0 = at(float(tc[0]))
    if np.array_equal(m0, np.eye(4)):
        out: dict[str, Any] = {}
    else:
        out = {"local_to_world": [float(v) for v in m0.ravel()]}
    varies = any(not np.allclose(at(float(t)), m0) for t in (tc[tc.size // 2], tc[-1]))
    if varies:
        out["local_to_world_varies"] = True
    return out


def _root_of(prim: Any) -> Any:
    """The top-level ancestor (where assetjump authors its attributes)."""
    while prim.GetParent() and not prim.GetParent().IsPseudoRoot():
        prim = prim.GetParent()
    return prim


def _clips_of(prim: Any, n_frames: int) -> tuple[Clip, ...]:
    names = _get(prim, "clips:names")
    starts, stops = _get(prim, "clips:starts"), _get(prim, "clips:stops")
    if names is None or starts is None or stops is None:
        return ()
    clips = tuple(Clip(str(n), int(a), int(b)) for n, a, b in zip(names, starts, stops))
    if any(not (0 <= c.start < c.stop <= n_frames) for c in clips):
        return ()
    return clips


def _select_clips(path: Path, anim: Animation, clip: str | Sequence[str] | None) -> Animation:
    if clip is None:
        return anim
    wanted = [clip] if isinstance(clip, str) else list(clip)
    by_name = {c.name: c for c in anim.clips}
    missing = [w for w in wanted if w not in by_name]
    if missing:
        have = ", ".join(by_name) or "none"
        raise ReadError(f"no clip {missing[0]!r} (clips: {have})", path)
    chosen = sorted((by_name[w] for w in dict.fromkeys(wanted)), key=lambda c: c.start)
    frames = np.concatenate([np.arange(c.start, c.stop) for c in chosen])
    return anim.subset(frames)


def read(path: Path, *, mesh: str | None = None, clip: str | Sequence[str] | None = None,
         world_space: bool = False, fps: float | None = None, **opts: Any) -> Animation:
    """Read one animated mesh of a USD stage as an :class:`Animation`.

    See :func:`assetjump.formats.usd.read` for the parameters.
    """
    from pxr import Tf, UsdGeom

    if opts:
        raise ReadError(f"unknown USD reader option(s): {', '.join(sorted(opts))}", path)
    stage = open_stage(path)
    try:
        prim, skel_root = _select(path, stage, mesh)
        geom = UsdGeom.Mesh(prim)
        prim_path = str(prim.GetPath())
        attr = geom.GetPointsAttr()
        if skel_root is not None:
            tc = _skel_time_codes(stage, skel_root, prim_path)
        else:
            tc = np.array(attr.GetTimeSamples(), dtype=np.float64)
            if stage.HasAuthoredTimeCodeRange() and tc.size:
                inside = (tc >= stage.GetStartTimeCode()) & (tc <= stage.GetEndTimeCode())
                tc = tc[inside] if inside.sum() >= MIN_FRAMES else tc
        if tc.size < MIN_FRAMES:
            raise ReadError(f"mesh {prim_path} has {tc.size} frame(s); an analysis needs at "
                            f"least {MIN_FRAMES} frames", path)
        step = _check_spacing(path, prim_path, tc)
        if skel_root is not None:
            _normals_for_baking(geom)
            _bake(path, stage, skel_root, tc)
            baked = np.array(attr.GetTimeSamples(), dtype=np.float64)
            near = np.abs(baked[np.clip(np.searchsorted(baked, tc), 0, baked.size - 1)] - tc)
            if not baked.size or near.max() > 1e-6 * max(1.0, float(np.abs(tc).max())):
                raise ReadError(f"UsdSkel did not bake {prim_path} on the animation's time "
                                f"codes", path)
        counts, indices = _topology(path, geom)
        with diagnostics(str(path)):
            points = _sample_points(path, attr, tc, prim_path)
            normals, normals_kind = _sample_normals(geom, tc, points.shape[1], indices, True)
            if normals is not None and not np.isfinite(normals).all():
                normals, normals_kind = None, "non-finite (ignored)"
            if world_space:
                points, normals = _world(stage, prim, tc, points, normals)
                placement: dict[str, Any] = {}
            else:
                placement = _placement(prim, tc)
    except Tf.ErrorException as exc:
        raise ReadError(f"USD error while reading {mesh or 'the mesh'}: {tf_message(exc)}",
                        path) from None
    meta = stage_meta(stage)
    tcps = float(fps) if fps else meta["time_codes_per_second"]
    start = meta["start_time_code"] if stage.HasAuthoredTimeCodeRange() else float(tc[0])
    times = (tc - start) / tcps
    root = _root_of(prim)
    extra = _json(root, "metadata") or {}
    metadata = {
        **{k: v for k, v in extra.items() if k not in ("source", *_PLACEMENT_KEYS)},
        **placement,
        "source": str(path),
        "format": "usd",
        "prim_path": prim_path,
        "up_axis": meta["up_axis"],
        "meters_per_unit": meta["meters_per_unit"],
        "time_codes_per_second": tcps,
        "start_time_code": start,
        "time_codes": [float(tc[0]), float(tc[-1])],
        "skinned": skel_root is not None,
        "space": "world" if world_space else "local",
        "normals": normals_kind,
    }
    # read-only arrays are taken over by Animation without another copy
    points.setflags(write=False)
    if normals is not None:
        normals.setflags(write=False)
    try:
        anim = Animation(points, counts, indices, times=times, frame_rate=tcps / step,
                         normals=normals, clips=_clips_of(root, tc.size),
                         name=_get(root, "name") or prim.GetName(), metadata=metadata)
    except AnimationError as exc:
        # Animation checks finiteness anyway; only on failure find the time code
        bad = np.flatnonzero(~np.isfinite(points).all(axis=(1, 2)))
        if bad.size:
            raise ReadError(f"{prim_path}.points has NaN or Inf values at time code "
                            f"{tc[int(bad[0])]:g}", path) from None
        raise ReadError(f"{prim_path}: {exc.message}", path) from None
    return _select_clips(path, anim, clip)


# -- analysis assets ----------------------------------------------------------------------

def _get(prim: Any, name: str) -> Any:
    attr = prim.GetAttribute(_NS + name)
    if not attr or not attr.HasAuthoredValue():
        return None
    return attr.Get()


def _json(prim: Any, name: str) -> Any:
    text = _get(prim, name)
    if text is None:
        return None
    try:
        return json.loads(text)
    except json.JSONDecodeError:
        return None


def asset_root(path: Path, stage: Any, kind: str | None = None) -> Any:
    """The prim holding ``assetjump:kind`` (the default prim first)."""
    prims = [stage.GetDefaultPrim()] if stage.GetDefaultPrim() else []
    prims += [p for p in stage.GetPseudoRoot().GetChildren() if p not in prims]
    for prim in prims:
        k = _get(prim, "kind")
        if k is not None and (kind is None or k == kind):
            return prim
    found = [f"{p.GetPath()} ({_get(p, 'kind')})" for p in prims if _get(p, "kind")]
    what = f"assetjump {kind}" if kind else "assetjump data"
    raise ReadError(f"no {what} in this file (no root prim with assetjump:kind"
                    f"{' = ' + repr(kind) if kind else ''}; found: {', '.join(found) or 'none'})",
                    path)


def _need(path: Path, prim: Any, name: str, dtype: Any = None, shape: tuple[int, ...] | None
          = None) -> np.ndarray:
    value = _get(prim, name)
    if value is None:
        raise ReadError(f"{prim.GetPath()} has no {_NS}{name}", path)
    arr = np.array(value, dtype=dtype)
    if shape is not None:
        if arr.size != int(np.prod(shape)):
            raise ReadError(f"{prim.GetPath()}.{_NS}{name} has {arr.size} values, expected "
                            f"{int(np.prod(shape))} for shape {shape}", path)
        arr = arr.reshape(shape)
    return arr


def skel_mesh(path: Path, root: Any) -> tuple[Any, list[Any]]:
    """The mesh under ``root`` and its blend shape prims in ``skel:blendShapes`` order."""
    from pxr import Usd, UsdGeom, UsdSkel

    for prim in Usd.PrimRange(root):
        if prim.IsA(UsdGeom.Mesh):
            binding = UsdSkel.BindingAPI(prim)
            names = binding.GetBlendShapesAttr().Get() or []
            targets = binding.GetBlendShapeTargetsRel().GetTargets()
            if len(names) != len(targets):
                raise ReadError(f"{prim.GetPath()}: {len(names)} skel:blendShapes but "
                                f"{len(targets)} skel:blendShapeTargets", path)
            shapes = []
            for t in targets:
                sp = prim.GetStage().GetPrimAtPath(t)
                if not sp or not sp.IsA(UsdSkel.BlendShape):
                    raise ReadError(f"{prim.GetPath()}: blend shape target {t} is not a "
                                    f"BlendShape", path)
                shapes.append(sp)
            return prim, shapes
    raise ReadError(f"no Mesh under {root.GetPath()}", path)


def read_analysis(path: Path, **opts: Any) -> Any:
    """Read an Analysis from an asset written by :func:`assetjump.formats.usd.write`."""
    if opts:
        raise ReadError(f"unknown USD analysis reader option(s): {', '.join(sorted(opts))}",
                        path)
    return analysis_of_stage(path, open_stage(path))


def analysis_of_stage(path: Path, stage: Any) -> Any:
    """The Analysis stored in an open stage (``path`` names it in errors)."""
    from pxr import Tf, UsdGeom, UsdSkel

    from ...analysis.result import Analysis, LoopTable
    from ...analysis.schema import csr

    try:
        root = asset_root(path, stage, "analysis")
        from .writing import FORMAT_VERSION

        version = _get(root, "formatVersion")
        if version is not None and not 1 <= int(version) <= FORMAT_VERSION:
            raise ReadError(f"assetjump:formatVersion {int(version)} not supported (this "
                            f"reader knows 1..{FORMAT_VERSION})", path)
        c = int(_need(path, root, "nComponents"))
        cv = int(_need(path, root, "nVelocityComponents"))
        times = _need(path, root, "times", np.float64)
        l = times.size
        mean = _need(path, root, "mean", np.float32)
        n = mean.shape[0]
        mesh_prim, shapes = skel_mesh(path, root)
        if len(shapes) != c:
            raise ReadError(f"{mesh_prim.GetPath()} has {len(shapes)} blend shapes but "
                            f"assetjump:nComponents is {c}", path)
        scales = _need(path, root, "weightScales", np.float32, (c,))
        eig = np.empty((c, n, 3), np.float32)
        nrm_off: np.ndarray | None = np.empty((c, n, 3), np.float32)
        for k, sp in enumerate(shapes):
            bs = UsdSkel.BlendShape(sp)
            off = np.asarray(bs.GetOffsetsAttr().Get(), dtype=np.float32)
            if off.shape != (n, 3) or bs.GetPointIndicesAttr().HasAuthoredValue():
                raise ReadError(f"{sp.GetPath()}.offsets must hold {n} dense offsets", path)
            # the scales are powers of two, so this division is exact
            eig[k] = off / scales[k]
            no = bs.GetNormalOffsetsAttr().Get()
            if nrm_off is not None and no is not None and len(no) == n:
                nrm_off[k] = np.asarray(no, dtype=np.float32) / scales[k]
            else:
                nrm_off = None
        normal_mean = None
        if _get(root, "normalMean") is not None:
            normal_mean = _need(path, root, "normalMean", np.float32, (n, 3))
        else:
            nrm_off = None
        indptr = _need(path, root, "jumpMap:rowPointers", np.int32, (l + 1,))
        probs = _need(path, root, "jumpMap:probabilities", np.float64)
        cols = _need(path, root, "jumpMap:columnIndices", np.int32)
        jm = csr(indptr, cols, probs, l)
        costs = None
        if version is not None and int(version) >= 2:
            costs = csr(indptr, cols, _need(path, root, "jumpMap:costs", np.float64), l,
                        "transition_costs")
        parts_raw = _json(root, "parts") or []
        if not isinstance(parts_raw, list) or not all(isinstance(x, dict) for x in parts_raw):
            raise ReadError(f"{root.GetPath()}.{_NS}parts: expected a JSON array of part "
                            "records", path)
        lengths = _need(path, root, "loops:lengths", np.int32)
        jumps_raw = _get(root, "loops:jumps")
        jumps = (np.array(jumps_raw, dtype=np.int32).reshape(-1, 2) if jumps_raw is not None
                 else np.zeros((0, 2), np.int32))
        loops = LoopTable(lengths, _need(path, root, "loops:costs", np.float64, lengths.shape),
                          _need(path, root, "loops:jumpOffsets", np.int32, (lengths.size + 1,)),
                          jumps, int(_need(path, root, "loops:maxLength")))
        mesh = UsdGeom.Mesh(mesh_prim)
        counts = np.array(mesh.GetFaceVertexCountsAttr().Get(), dtype=np.int32)
        indices = np.array(mesh.GetFaceVertexIndicesAttr().Get(), dtype=np.int32)
        meta = {**(_json(root, "metadata") or {}), "source": str(path)}
        an = Analysis(
            mean=mean.reshape(n, 3),
            eigenframes=eig,
            weights=_need(path, root, "weights", np.float32, (l, c)),
            eigenvalues=_need(path, root, "eigenvalues", np.float64, (c,)),
            explained_variance=_need(path, root, "explainedVariance", np.float64, (c,)),
            velocity_mean=_need(path, root, "velocityMean", np.float32, (n, 3)),
            velocity_eigenframes=_need(path, root, "velocityEigenframes", np.float32,
                                       (cv, n, 3)),
            velocity_weights=_need(path, root, "velocityWeights", np.float32, (l, cv)),
            normal_mean=normal_mean,
            normal_offsets=nrm_off,
            jump_map=jm,
            loop_table=loops,
            errors=_json(root, "errors") or {},
            compression_ratio=float(_need(path, root, "compressionRatio")),
            clips=_clips_of(root, l),
            topology=Topology(counts, indices),
            times=times,
            frame_rate=float(_need(path, root, "frameRate")),
            options=_json(root, "options") or {},
            diagnostics=_json(root, "diagnostics") or {},
            metadata=meta,
            name=str(_get(root, "name") or root.GetName()),
            parts=tuple(Part.from_json(x) for x in parts_raw),
            transition_costs=costs,
        )
    except Tf.ErrorException as exc:
        raise ReadError(f"USD error while reading the analysis: {tf_message(exc)}",
                        path) from None
    except ReadError:
        raise
    except AssetJumpError as exc:
        raise ReadError(f"inconsistent analysis asset: {exc.message}", path) from None
    except (TypeError, ValueError) as exc:
        raise ReadError(f"corrupt analysis asset ({type(exc).__name__}: {exc})", path) from None
    return an

"""Reading USD: time-sampled and UsdSkel-skinned meshes into an Animation; analysis assets."""

from __future__ import annotations

import json
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

# pxr at module level: this module is imported only for USD work (which needs it
# anyway), and ``from pxr import X`` inside a function costs 4.4 us a call (measured,
# usd-core 26.11), paid by every per-part helper of a many-part asset
from pxr import Gf, Sdf, Tf, Usd, UsdGeom, UsdShade, UsdSkel, Vt

from ...animation import Animation, Clip, Part, Topology
from ...errors import AnimationError, AssetJumpError, ReadError
from .common import diagnostics, open_stage, stage_meta, tf_message

MIN_FRAMES = 3
_NS = "assetjump:"


# -- finding the animated meshes ------------------------------------------------------------

def _skinned_meshes(stage: Any) -> dict[str, Any]:
    """Mesh path -> its SkelRoot prim, for meshes UsdSkel deforms over time."""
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
                    # the innermost SkelRoot: nested roots bake their own subtree
                    found[str(tprim.GetPath())] = prim
    return found


def _xform_varies(prim: Any, seen: dict[Any, bool] | None = None) -> bool:
    """True when the local-to-world transform of ``prim`` may change over time.

    ``seen``: answers by ancestor path, shared across the meshes of one read (siblings
    would otherwise walk the same ancestors again).
    """
    p = prim
    walked = []
    varies = False
    while p and not p.IsPseudoRoot():
        key = p.GetPath()
        if seen is not None and key in seen:
            varies = seen[key]
            break
        walked.append(key)
        if p.IsA(UsdGeom.Xformable) and UsdGeom.Xformable(p).TransformMightBeTimeVarying():
            varies = True
            break
        p = p.GetParent()
    if seen is not None:
        for key in walked:
            seen[key] = varies
    return varies


def _scope(path: Path, stage: Any, root: str | None) -> Any:
    """The prim whose subtree is read: ``root=``, else the default prim, else everything."""
    if root is None:
        return stage.GetDefaultPrim() or stage.GetPseudoRoot()
    if not Sdf.Path.IsValidPathString(str(root)) or not str(root).startswith("/"):
        raise ReadError(f"root={root!r} is not an absolute prim path", path)
    prim = stage.GetPrimAtPath(str(root))
    if not prim:
        tops = ", ".join(str(p.GetPath()) for p in stage.GetPseudoRoot().GetChildren())
        raise ReadError(f"no prim {root} (root prims: {tops or 'none'})", path)
    return prim


def _candidates(stage: Any, scope: Any) -> tuple[list[str], dict[str, Any], dict[str, int]]:
    """Animated mesh paths under ``scope`` in traversal order, their SkelRoots, and the
    points sample count (0 or 1) of every mesh that does not move."""
    skinned = _skinned_meshes(stage)
    animated: list[str] = []
    counts: dict[str, int] = {}
    seen: dict[Any, bool] = {}
    # instance proxies too: a mesh inside an instanced prototype is still readable by path
    for prim in Usd.PrimRange(scope, Usd.TraverseInstanceProxies(Usd.PrimDefaultPredicate)):
        if not prim.IsA(UsdGeom.Mesh):
            continue
        p = str(prim.GetPath())
        points = UsdGeom.Mesh(prim).GetPointsAttr()
        # not GetNumTimeSamples: it lists every sample (measured 70 us for 300 samples in a
        # usdc, per part and call), where "more than one" is all that is asked
        if p in skinned or points.ValueMightBeTimeVarying() or _xform_varies(prim, seen):
            animated.append(p)
        else:
            counts[p] = points.GetNumTimeSamples()
    return animated, skinned, counts


def _select(path: Path, stage: Any, scope: Any, mesh: str | None
            ) -> list[tuple[Any, Any | None]]:
    """The parts to read: (mesh prim, its SkelRoot or None), in traversal order."""
    animated, skinned, counts = _candidates(stage, scope)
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
        p = str(prim.GetPath())
        n = UsdGeom.Mesh(prim).GetPointsAttr().GetNumTimeSamples()
        if not (p in skinned or n > 1 or _xform_varies(prim)):
            raise ReadError(f"mesh {mesh} is not animated ({n} time sample(s) of points, no "
                            f"skinning, no animated transform); an analysis needs at least "
                            f"{MIN_FRAMES} frames (animated meshes: {listing})", path)
        return [(prim, skinned.get(p))]
    if not animated:
        single = [p for p, n in counts.items() if n == 1]
        if single:
            raise ReadError(f"mesh {single[0]} has a single frame; an analysis needs at least "
                            f"{MIN_FRAMES} frames", path)
        if counts:
            raise ReadError(f"no animated mesh under {scope.GetPath()} (meshes without time "
                            f"samples or animated transforms: {', '.join(counts)})", path)
        raise ReadError(f"no Mesh prim under {scope.GetPath()}", path)
    return [(stage.GetPrimAtPath(p), skinned.get(p)) for p in animated]


# -- baking and sampling ----------------------------------------------------------------

def _authored_times(stage: Any, prim: Any, skel_root: Any | None) -> set[float]:
    """Every authored time code that moves ``prim``: points, skel animation, transforms."""
    times = set(UsdGeom.Mesh(prim).GetPointsAttr().GetTimeSamples())
    p = prim
    while p and not p.IsPseudoRoot():
        if p.IsA(UsdGeom.Xformable):
            times.update(UsdGeom.Xformable(p).GetTimeSamples())
        p = p.GetParent()
    if skel_root is not None:
        cache = UsdSkel.Cache()
        sroot = UsdSkel.Root(skel_root)
        cache.Populate(sroot, Usd.PrimDefaultPredicate)
        mesh_path = prim.GetPath()
        for binding in cache.ComputeSkelBindings(sroot, Usd.PrimDefaultPredicate):
            if not any(t.GetPrim().GetPath() == mesh_path for t in binding.GetSkinningTargets()):
                continue
            q = cache.GetSkelQuery(binding.GetSkeleton())
            anim = q.GetAnimQuery() if q else None
            if anim:
                times.update(anim.GetJointTransformTimeSamples())
                times.update(anim.GetBlendShapeWeightTimeSamples())
    return times


#: most values (frames x points x 3) a read may allocate: 8 GiB of float32
MAX_VALUES = 1 << 31


def _time_codes(path: Path, stage: Any, parts: list[tuple[Any, Any | None]]) -> np.ndarray:
    """Every time code usdview plays: the stage's range (or the authored samples' span)
    in steps of one code, not only the authored samples (keys get interpolated)."""
    times: set[float] = set()

    def authored() -> set[float]:
        if not times:
            for prim, skel_root in parts:
                times.update(_authored_times(stage, prim, skel_root))
        return times

    if stage.HasAuthoredTimeCodeRange():
        a, b = float(stage.GetStartTimeCode()), float(stage.GetEndTimeCode())
    else:
        if not authored():
            return np.zeros(0, np.float64)
        a, b = min(times), max(times)
    if not (np.isfinite(a) and np.isfinite(b)) or b < a:
        raise ReadError(f"time code range {a:g}..{b:g} is empty", path)
    n_frames = int(np.floor(b - a + 1e-9)) + 1
    n_points = sum(len(_points_at(prim, a)) for prim, _ in parts)
    if n_frames * max(n_points, 1) * 3 > MAX_VALUES:
        ts = np.array(sorted(authored()), np.float64)
        hint = ""
        if ts.size > 1:
            i = int(np.argmax(np.diff(ts)))
            hint = (f"; missing samples? the authored samples jump from time code "
                    f"{ts[i]:g} to {ts[i + 1]:g}")
        raise ReadError(f"time code range {a:g}..{b:g} is {n_frames} frames x {n_points} "
                        f"points, above the limit of {MAX_VALUES} values{hint}", path)
    return a + np.arange(n_frames, dtype=np.float64)


def _points_at(prim: Any, t: float) -> Any:
    return UsdGeom.Mesh(prim).GetPointsAttr().Get(t) or []


def _normals_for_baking(mesh: Any) -> None:
    """Move authored ``primvars:normals`` to ``normals`` in the session layer.

    Measured: BakeSkinning skins the ``normals`` attribute but leaves ``primvars:normals``
    static (which would then be wrong on every moved frame). The primvar is blocked in the
    session layer so the baked attribute is the one read back.
    """
    pv = UsdGeom.PrimvarsAPI(mesh).GetPrimvar("normals")
    if not pv or not pv.HasAuthoredValue() or pv.GetAttr().ValueMightBeTimeVarying():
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
    first_code = []
    for attr in (counts_attr, idx_attr):
        samples = attr.GetTimeSamples()
        first_code.append(samples[0] if samples else 0)
        if len(samples) > 1:
            first = np.asarray(attr.Get(samples[0]))
            for t in samples[1:]:
                other = np.asarray(attr.Get(t))
                if other.shape != first.shape or not np.array_equal(other, first):
                    raise ReadError(
                        f"topology of {mesh.GetPath()} changes over time ({attr.GetName()} "
                        f"differs at time code {t:g}); assetjump needs constant topology", path)
    counts, indices = counts_attr.Get(first_code[0]), idx_attr.Get(first_code[1])
    if counts is None or indices is None:
        raise ReadError(f"mesh {mesh.GetPath()} has no faceVertexCounts/faceVertexIndices", path)
    return (np.array(counts, dtype=np.int32), np.array(indices, dtype=np.int32))


def _points_count(path: Path, attr: Any, t: float, prim_path: str) -> int:
    first = attr.Get(t)
    if first is None:
        raise ReadError(f"{prim_path}.points has no value at time code {t:g}", path)
    return len(first)


#: bytes of point values gathered before a copy (interpolated and usda values are fresh
#: arrays, not views of the layer, so a whole read's would double the memory)
_BLOCK_BYTES = 64 << 20

#: bytes of whole time-sample maps (one ``GetInfo("timeSamples")`` per part) a read may
#: hold at once: views of a memory-mapped usdc layer, copies for other layers; parts past
#: it read their samples from the layer one by one
_MAP_BYTES = 256 << 20


def _has_clips(prim: Any, seen: dict[Any, bool]) -> bool:
    """True when value clips are authored on ``prim`` or an ancestor (they apply below).

    ``seen``: answers by prim path, shared by the parts of one read (siblings would walk
    the same ancestors again).
    """
    path = prim.GetPath()
    known = seen.get(path)
    if known is None:
        # a sibling asked already: the parent's answer without fetching the parent prim
        above = seen.get(path.GetParentPath())
        if above is None:
            parent = prim.GetParent()
            above = bool(parent and not parent.IsPseudoRoot() and _has_clips(parent, seen))
        known = seen[path] = above or prim.HasAuthoredMetadata("clips")
    return known


def layer_samples(attr: Any, times: set[float], seen: dict[Any, bool] | None = None,
                  first: float | None = None) -> tuple[Any, int] | None:
    """The one layer spec whose authored time samples *are* ``attr``'s values at ``times``.

    USD's value resolution (``UsdAttribute.Get``, ~1.6 us a call) is provably trivial
    when: the value's source is time samples, with no weaker opinion it composes over;
    the attribute has exactly one spec in its property stack (no stronger opinion, e.g.
    in the session layer, and nothing weaker); that spec's layer offset to the stage
    (sublayer, reference, timeCodesPerSecond scaling) and its node's are the identity;
    no value clips are authored on the prim or its ancestors; and every time code read is
    an authored sample (nothing is interpolated). Then the value at ``t`` is the layer's
    sample at ``t``, bit for bit, and all of them are one call.

    Parameters
    ----------
    attr : Usd.Attribute
        A ``points`` attribute.
    times : set of float
        The stage time codes to be read.
    seen : dict, optional
        Clip answers by prim path, shared by the parts of one read.
    first : float, optional
        ``min(times)``, computed once by a caller asking for many parts (6 us a part).

    Returns
    -------
    (Sdf.AttributeSpec, int) or None
        The spec and its number of authored samples, or None when USD's resolution must
        run (the caller then reads with ``Get``, which interpolates as usdview does).
    """
    t0 = Usd.TimeCode(min(times) if first is None else first)
    info = attr.GetResolveInfo(t0)
    if info.GetSource() != Usd.ResolveInfoSourceTimeSamples or info.HasNextWeakerInfo():
        return None
    stack = attr.GetPropertyStackWithLayerOffsets(t0)
    if len(stack) != 1:
        return None
    spec, offset = stack[0]
    if not offset.IsIdentity() or not info.GetNode().mapToRoot.timeOffset.IsIdentity():
        return None
    if _has_clips(attr.GetPrim(), {} if seen is None else seen):
        return None
    layer, where = spec.layer, spec.path
    count = layer.GetNumTimeSamplesForPath(where)
    # the cheap necessary condition first; the exact one where the samples are read
    if count < len(times):
        return None
    return spec, count


_Fetch = Callable[[list[float]], list[Any]]


def _usd_fetch(attr: Any) -> _Fetch:
    """Values by USD's resolution: ``UsdAttributeQuery`` resolves the value's source once
    (measured 25-45% less per-sample overhead than ``UsdAttribute.Get``)."""
    get = Usd.AttributeQuery(attr).Get
    return lambda block: [get(t) for t in block]


def _fetchers(parts: Sequence[tuple[Any, str]], tc: np.ndarray, sizes: list[int]
              ) -> list[tuple[_Fetch, bool]]:
    """Per part, (function of a list of time codes giving the values there, True when
    it reads the layer directly).

    Parts whose resolution is trivial (:func:`layer_samples`) read their layer: one map of
    all samples (while within ``_MAP_BYTES``), else ``Sdf.Layer.QueryTimeSample`` per code
    (0.8 us); the others USD's ``Get``. A map's function raises ``KeyError`` at a code the
    layer has no sample at (the caller hands that part to USD, which interpolates): the
    lookups are the check, not a comparison of every map's keys (12 us a part).
    """
    budget = _MAP_BYTES
    times = set(tc.tolist())
    first = float(tc.min())
    seen: dict[Any, bool] = {}
    out: list[tuple[_Fetch, bool]] = []
    for (attr, _), n in zip(parts, sizes):
        found = layer_samples(attr, times, seen, first)
        fetch: _Fetch | None = None
        if found is not None:
            spec, count = found
            if 12 * n * count <= budget:
                # charged before a lookup may miss (the part then goes to USD): past the
                # budget the later parts query the layer code by code, as exact, slower
                budget -= 12 * n * count
                get = spec.GetInfo("timeSamples").__getitem__
                fetch = lambda block, get=get: list(map(get, block))  # noqa: E731
            elif set(spec.layer.ListTimeSamplesForPath(spec.path)) >= times:
                query, where = spec.layer.QueryTimeSample, spec.path
                fetch = lambda block, q=query, w=where: [q(w, t) for t in block]  # noqa: E731
        out.append((fetch, True) if fetch is not None else (_usd_fetch(attr), False))
    return out


def _sample_points(path: Path, parts: Sequence[tuple[Any, str]], tc: np.ndarray,
                   out: np.ndarray, offsets: np.ndarray) -> None:
    """Points of every part at every time code into ``out`` float32 (n_frames, n, 3).

    ``parts``: (points attribute, prim path) in point order; part ``k`` fills
    ``out[:, offsets[k]:offsets[k + 1]]``. Where USD's resolution is trivial the values
    come straight from the layer (:func:`layer_samples`: a many-part asset of small
    meshes pays USD's per-call cost most), else from USD. The values of a block of frames
    are gathered first and copied by one ``np.concatenate`` in frame order: the joint
    array is written front to back once, and numpy loops over the chunks in C (a Python
    assignment per part and frame costs ~2 us, as much as copying 2,000 points).
    ``np.asarray`` first: handed the Vt arrays themselves, numpy's coercion raises and
    clears an AttributeError per array.
    """
    times = tc.tolist()
    sizes = np.diff(offsets).tolist()
    flat = out.reshape(-1, 3)
    n_points = out.shape[1]
    step = max(1, _BLOCK_BYTES // max(1, 12 * n_points))
    fetch = _fetchers(parts, tc, sizes)
    vec3f = {Vt.Vec3fArray}
    asarray = np.asarray
    for a in range(0, len(times), step):
        block = times[a:a + step]
        cols = []
        for k, (n, (attr, prim_path)) in enumerate(zip(sizes, parts)):
            get, direct = fetch[k]
            try:
                col = get(block)
                # not the type USD would return as it is (an array edit, a block, a
                # point3d sample): USD resolves this part from here on
                switch = direct and set(map(type, col)) != vec3f
            except KeyError:  # a code between the layer's samples: USD interpolates
                switch = True
            if switch:
                fetch[k] = get, _ = _usd_fetch(attr), False
                col = get(block)
            arrays = list(map(asarray, col))
            try:  # len of a numpy array: a third of a Vt array's through boost.python
                ok = set(map(len, arrays)) == {n}
            except TypeError:  # None: no value
                ok = False
            if not ok:
                t, v = next((t, v) for t, v in zip(block, col) if v is None or len(v) != n)
                got = "no value" if v is None else f"{len(v)} points"
                raise ReadError(f"{prim_path}.points has {got} at time code {t:g} but {n} "
                                f"at {times[0]:g} (topology changes over time)", path)
            cols.append(arrays)
        np.concatenate([v for row in zip(*cols) for v in row], axis=0,
                       out=flat[a * n_points:(a + len(block)) * n_points])


def _normals_source(mesh: Any) -> tuple[Any, str] | None:
    """The normals primvar (which wins, per UsdGeom) or the ``normals`` attribute."""
    pv = UsdGeom.PrimvarsAPI(mesh).GetPrimvar("normals")
    if pv and pv.HasAuthoredValue():
        return pv, pv.GetInterpolation()
    attr = mesh.GetNormalsAttr()
    if attr and attr.HasAuthoredValue():
        return attr, mesh.GetNormalsInterpolation()
    return None


def _sample_normals(mesh: Any, tc: np.ndarray, n_points: int, indices: np.ndarray,
                    points_vary: bool) -> tuple[np.ndarray | None, str]:
    src = _normals_source(mesh)
    if src is None:
        return None, "none"
    obj, interp = src
    attr = obj.GetAttr() if isinstance(obj, UsdGeom.Primvar) else obj
    if points_vary and not attr.ValueMightBeTimeVarying():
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


def _matrices(prim: Any, tc: np.ndarray, first: Any = None) -> np.ndarray:
    """Local-to-world matrices of ``prim`` at every time code, float64 (n_frames, 4, 4).

    ``first``: an ``UsdGeom.XformCache`` at ``tc[0]`` shared by the parts of one read, for
    a single time code (a cache of its own costs a part 13 us, and siblings share their
    ancestors' transforms).
    """
    if first is not None and tc.size == 1:
        return np.array(first.GetLocalToWorldTransform(prim), np.float64)[None]
    cache = UsdGeom.XformCache(float(tc[0]))
    out = np.empty((tc.size, 4, 4), np.float64)
    for i, t in enumerate(tc):
        cache.SetTime(float(t))
        out[i] = np.array(cache.GetLocalToWorldTransform(prim), np.float64)
    return out


def _world(mats: np.ndarray, points: np.ndarray, normals: np.ndarray | None
           ) -> tuple[np.ndarray, np.ndarray | None]:
    """Points (and normals, by the inverse transpose) through per-frame matrices.

    ``mats`` float64 (n_frames, 4, 4) act on row vectors like Gf: ``p' = [p, 1] @ M``.
    """
    pts = (np.einsum("fpi,fij->fpj", points.astype(np.float64), mats[:, :3, :3])
           + mats[:, None, 3, :3]).astype(np.float32)
    if normals is None:
        return pts, None
    nm = np.transpose(np.linalg.inv(mats[:, :3, :3]), (0, 2, 1))
    v = np.einsum("fpi,fij->fpj", normals.astype(np.float64), nm)
    length = np.linalg.norm(v, axis=2, keepdims=True)
    return pts, (v / np.where(length > 0, length, 1)).astype(np.float32)


_PLACEMENT_KEYS = ("local_to_world", "local_to_world_varies")


def _placement(m0: np.ndarray) -> dict[str, Any]:
    """The parts' shared, constant local-to-world matrix (when not the identity).

    Local-space points lose the asset's orientation (RiggedSimple's Z_UP group); writers
    author this matrix on the root prim so a written asset is placed like its source.
    """
    if np.array_equal(m0, np.eye(4)):
        return {}
    return {"local_to_world": [float(v) for v in m0.ravel()]}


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


class _PartData:
    """One mesh prim sampled at the animation's time codes (local space)."""

    def __init__(self, path: Path, prim: Any, skinned: bool, tc: np.ndarray,
                 out: np.ndarray, seen: dict[Any, bool], first: Any = None) -> None:
        geom = UsdGeom.Mesh(prim)
        self.prim = prim
        self.prim_path = str(prim.GetPath())
        self.skinned = skinned
        attr = geom.GetPointsAttr()
        if self.skinned:
            baked = np.array(attr.GetTimeSamples(), dtype=np.float64)
            near = np.abs(baked[np.clip(np.searchsorted(baked, tc), 0, baked.size - 1)] - tc
                          ) if baked.size else np.array([np.inf])
            if near.max() > 1e-6 * max(1.0, float(np.abs(tc).max())):
                raise ReadError(f"UsdSkel did not bake {self.prim_path} on the animation's "
                                f"time codes", path)
        self.counts, self.indices = _topology(path, geom)
        self.points_vary = self.skinned or attr.ValueMightBeTimeVarying()
        # USD diagnostics: the caller traps them (one trap for all parts)
        self.points = out  # filled by _sample_points, jointly for all parts
        n = self.points.shape[1]
        if self.indices.size and (self.indices.min() < 0 or self.indices.max() >= n):
            raise ReadError(f"mesh {self.prim_path}: face_vertex_indices "
                            f"(faceVertexIndices) outside its {n} points", path)
        self.normals, self.normals_kind = _sample_normals(geom, tc, n, self.indices,
                                                          self.points_vary)
        if self.normals is not None and not np.isfinite(self.normals).all():
            self.normals, self.normals_kind = None, "non-finite (ignored)"
        # "might vary" includes constant samples (UsdSkel bakes a rigid binding into xform
        # ops of the same value at every code): only real motion makes world space
        self.mats = _matrices(prim, tc if _xform_varies(prim, seen) else tc[:1], first)
        self.varies = bool(self.mats.shape[0] > 1 and not np.allclose(
            self.mats, self.mats[:1], rtol=0, atol=1e-9))
        if not self.varies:
            self.mats = self.mats[:1]


def _part_names(prims: list[Any]) -> list[str]:
    """Prim names, or prim paths where two parts share a name (part names are unique)."""
    names = [p.GetName() for p in prims]
    return [n if names.count(n) == 1 else str(p.GetPath()) for n, p in zip(names, prims)]


def _bound_materials(prims: list[Any]) -> list[str | None]:
    """The path of each prim's bound material (all purposes), or None: one call for all
    parts (UsdShade shares its binding caches across them)."""
    materials, _ = UsdShade.MaterialBindingAPI.ComputeBoundMaterials(prims)
    return [str(m.GetPath()) if m else None for m in materials]


def read(path: Path, *, mesh: str | None = None, root: str | None = None,
         clip: str | Sequence[str] | None = None, world_space: bool = False,
         fps: float | None = None) -> Animation:
    """Read every animated mesh under the default prim (or ``root``) as one Animation.

    See :func:`assetjump.formats.usd.read` for the parameters.
    """
    stage = open_stage(path)
    where = mesh or root or "the meshes"
    try:
        scope = _scope(path, stage, root)
        chosen = _select(path, stage, scope, mesh)
        tc = _time_codes(path, stage, chosen)
        if tc.size < MIN_FRAMES:
            what = chosen[0][0].GetPath() if len(chosen) == 1 else scope.GetPath()
            raise ReadError(f"{'mesh ' if len(chosen) == 1 else ''}{what} has {tc.size} "
                            f"frame(s); an analysis needs at least {MIN_FRAMES} frames", path)
        roots: list[Any] = []
        for prim, skel_root in chosen:
            if skel_root is not None:
                _normals_for_baking(UsdGeom.Mesh(prim))
                if skel_root.GetPath() not in roots:
                    roots.append(skel_root.GetPath())
        # outer roots first; a bake edits the stage, so prims are fetched again by path
        # (handles expire) and a root an outer bake already consumed is skipped
        for root_path in sorted(roots, key=lambda r: r.pathElementCount):
            skel_root = stage.GetPrimAtPath(root_path)
            if skel_root and skel_root.IsA(UsdSkel.Root):
                _bake(path, stage, skel_root, tc)
        prims = [(stage.GetPrimAtPath(prim.GetPath()), skel is not None)
                 for prim, skel in chosen]
        sizes = [_points_count(path, UsdGeom.Mesh(p).GetPointsAttr(), tc[0], str(p.GetPath()))
                 for p, _ in prims]
        offsets = np.cumsum([0] + sizes)
        points = np.empty((tc.size, int(offsets[-1]), 3), np.float32)
        seen: dict[Any, bool] = {}  # after the bakes: they may author xform ops
        first = UsdGeom.XformCache(float(tc[0]))
        with diagnostics(str(path)):
            data = [_PartData(path, p, skinned, tc, points[:, offsets[i]:offsets[i + 1]],
                              seen, first) for i, (p, skinned) in enumerate(prims)]
            _sample_points(path, [(UsdGeom.Mesh(p).GetPointsAttr(), d.prim_path)
                                  for (p, _), d in zip(prims, data)], tc, points, offsets)
            materials = _bound_materials([d.prim for d in data])
        m0 = data[0].mats[0]
        # one local space only when every part sits still under the same transform (one
        # comparison for all parts: np.allclose costs 25 us a call)
        world = bool(world_space) or any(d.varies for d in data) or not bool((np.abs(
            np.stack([d.mats[0] for d in data]) - m0) <= 1e-9).all())
        with diagnostics(str(path)):
            if world:
                for d in data:
                    mats = d.mats if d.varies else np.broadcast_to(d.mats[:1], (tc.size, 4, 4))
                    d.points[...], d.normals = _world(mats, d.points, d.normals)
    except Tf.ErrorException as exc:
        raise ReadError(f"USD error while reading {where}: {tf_message(exc)}", path) from None
    placement = {} if world else _placement(m0)
    meta = stage_meta(stage)
    tcps = float(fps) if fps else meta["time_codes_per_second"]
    times = (tc - tc[0]) / tcps  # tc[0] is the authored start when there is one
    first = data[0].prim
    aj_root = _root_of(first)
    extra = _json(aj_root, "metadata") or {}
    normals: np.ndarray | None
    if all(d.normals is not None for d in data):
        normals = (data[0].normals if len(data) == 1
                   else np.concatenate([d.normals for d in data], axis=1))
    else:
        normals = None
    kinds = list(dict.fromkeys(d.normals_kind for d in data))
    if normals is None and len(kinds) > 1:
        kinds = [k for k in kinds if k != "none" and "ignored" not in k] + [
            "partial (ignored)"]
    face_offsets = np.cumsum([0] + [d.counts.size for d in data])
    counts = np.concatenate([d.counts for d in data])
    indices = np.concatenate([d.indices + np.int32(o) for d, o in zip(data, offsets)])
    names = _part_names([d.prim for d in data])
    parts = tuple(Part(nm, {"prim": d.prim_path}, int(offsets[i]), int(offsets[i + 1]),
                       int(face_offsets[i]), int(face_offsets[i + 1]), materials[i])
                  for i, (nm, d) in enumerate(zip(names, data)))
    single = len(data) == 1
    metadata = {
        **{k: v for k, v in extra.items() if k not in ("source", *_PLACEMENT_KEYS)},
        **placement,
        "source": str(path),
        "format": "usd",
        "prim_path": data[0].prim_path if single else str(scope.GetPath()),
        "up_axis": meta["up_axis"],
        "meters_per_unit": meta["meters_per_unit"],
        "time_codes_per_second": tcps,
        "start_time_code": float(tc[0]),
        "time_codes": [float(tc[0]), float(tc[-1])],
        "skinned": any(d.skinned for d in data),
        "space": "world" if world else "local",
        "normals": kinds[0] if len(kinds) == 1 else ", ".join(kinds),
    }
    if mesh is None and root is not None:
        metadata["root"] = str(scope.GetPath())
    # read-only arrays are taken over by Animation without another copy
    points.setflags(write=False)
    if normals is not None:
        normals.setflags(write=False)
    name = _get(aj_root, "name") or (first.GetName() if single or scope.IsPseudoRoot()
                                     else scope.GetName())
    from .look import part_looks, scenery

    try:
        anim = Animation(points, counts, indices, times=times, frame_rate=tcps,
                         normals=normals, clips=_clips_of(aj_root, tc.size),
                         name=name, metadata=metadata, parts=parts,
                         looks=part_looks(path, stage, parts, counts,
                                          materials_resolved=True),
                         scenery=scenery(path, root, {d.prim_path for d in data},
                                         float(tc[0]), None if world else m0))
    except AnimationError as exc:
        # Animation checks finiteness anyway; only on failure find the part and time code
        for d in data:
            bad = np.flatnonzero(~np.isfinite(d.points).all(axis=(1, 2)))
            if bad.size:
                raise ReadError(f"{d.prim_path}.points has NaN or Inf values at time code "
                                f"{tc[int(bad[0])]:g}", path) from None
        raise ReadError(f"{where}: {exc.message}", path) from None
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


def _part_meshes(path: Path, root: Any) -> list[tuple[Any, list[Any]]]:
    """(mesh prim, blend shape prims) holding the eigenframes, in point order."""
    names = _get(root, "partMeshes")
    if names is None:  # assets written before parts: the one mesh under the root
        return [skel_mesh(path, root)]
    stage = root.GetStage()
    out = []
    for name in names:
        prim = stage.GetPrimAtPath(str(name)) if str(name).startswith("/") else None
        if not prim:
            raise ReadError(f"assetjump:partMeshes names {name}, which is not in the stage",
                            path)
        out.append(skel_mesh(path, prim))
    return out


def _parts_of(path: Path, root: Any) -> tuple[Any, ...]:
    data = _json(root, "parts")
    if data is None:
        return ()
    if not isinstance(data, list):
        raise ReadError("assetjump:parts is not a list of part records", path)
    try:
        return tuple(Part.from_json(d) for d in data)
    except AnimationError as exc:
        raise ReadError(f"assetjump:parts: {exc.message}", path) from None


def read_analysis(path: Path) -> Any:
    """Read an Analysis from an asset written by :func:`assetjump.formats.usd.write`."""
    return analysis_of_stage(path, open_stage(path))


def _analysis_scenery(path: Path, stage: Any, parts: Sequence[Part], meshes: Sequence[Any],
                      meta: dict[str, Any]) -> Any:
    """The source's still meshes the analysis layer keeps (:func:`.look.scenery`), in the
    analysis's space (its recorded ``local_to_world`` when local)."""
    from .look import scenery

    m = meta.get("local_to_world")
    try:
        l2w = (np.asarray(m, np.float64).reshape(4, 4)
               if meta.get("space") == "local" and m is not None else None)
    except (TypeError, ValueError):
        l2w = None
    if l2w is not None and (not np.isfinite(l2w).all() or abs(np.linalg.det(l2w)) < 1e-300):
        l2w = None
    skip = {*(str(p.source.get("prim", "")) for p in parts),
            *(str(p[0].GetPath()) for p in meshes if p[0])}
    return scenery(path, None, skip, stage.GetStartTimeCode(), l2w)


def analysis_of_stage(path: Path, stage: Any) -> Any:
    """The Analysis stored in an open stage (``path`` names it in errors)."""
    from ...analysis.result import Analysis, LoopTable
    from ...analysis.schema import csr
    from .look import part_looks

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
        meshes = _part_meshes(path, root)
        parts = _parts_of(path, root)
        eig = np.empty((c, n, 3), np.float32)
        nrm_off: np.ndarray | None = np.empty((c, n, 3), np.float32)
        scales = _need(path, root, "weightScales", np.float32, (c,))
        ranges = ([(p.point_start, p.point_stop) for p in parts]
                  if parts and len(parts) == len(meshes) else [(0, n)] * (len(meshes) == 1))
        if len(ranges) != len(meshes) or (ranges and ranges[-1][1] != n):
            raise ReadError(f"{len(meshes)} assetjump:partMeshes do not match the parts "
                            f"({len(parts)}) covering {n} points", path)
        counts_list, indices_list = [], []
        for (a, b), (mesh_prim, shapes) in zip(ranges, meshes):
            if len(shapes) != c:
                raise ReadError(f"{mesh_prim.GetPath()} has {len(shapes)} blend shapes but "
                                f"assetjump:nComponents is {c}", path)
            for k, sp in enumerate(shapes):
                bs = UsdSkel.BlendShape(sp)
                off = np.asarray(bs.GetOffsetsAttr().Get(), dtype=np.float32)
                if off.shape != (b - a, 3) or bs.GetPointIndicesAttr().HasAuthoredValue():
                    raise ReadError(f"{sp.GetPath()}.offsets must hold {b - a} dense "
                                    f"offsets", path)
                # the scales are powers of two, so this division is exact
                eig[k, a:b] = off / scales[k]
                no = bs.GetNormalOffsetsAttr().Get()
                if nrm_off is not None and no is not None and len(no) == b - a:
                    nrm_off[k, a:b] = np.asarray(no, dtype=np.float32) / scales[k]
                else:
                    nrm_off = None
            # as the reader takes it: a source's time-sampled (constant) topology has no
            # default value (Get() gave None: the analysis could not be read back)
            part_counts, part_indices = _topology(path, UsdGeom.Mesh(mesh_prim))
            counts_list.append(part_counts)
            indices_list.append(part_indices + np.int32(a))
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
        lengths = _need(path, root, "loops:lengths", np.int32)
        jumps_raw = _get(root, "loops:jumps")
        jumps = (np.array(jumps_raw, dtype=np.int32).reshape(-1, 2) if jumps_raw is not None
                 else np.zeros((0, 2), np.int32))
        loops = LoopTable(lengths, _need(path, root, "loops:costs", np.float64, lengths.shape),
                          _need(path, root, "loops:jumpOffsets", np.int32, (lengths.size + 1,)),
                          jumps, int(_need(path, root, "loops:maxLength")))
        counts = np.concatenate(counts_list)
        indices = np.concatenate(indices_list)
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
            parts=parts,
            transition_costs=costs,
            looks=part_looks(path, stage, parts, counts) if parts else (),
            scenery=_analysis_scenery(path, stage, parts, meshes, meta),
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

"""Writing over the source asset: a layer that sublayers the source and overrides its parts.

An analysis or sequence read from a USD asset keeps the asset: the written root layer
sublayers the source by a path relative to the output's folder and authors only overrides

- on every part mesh (``Part.source["prim"]``): the mean as ``points`` (plus the folded
  weight offsets), the part's slices of the eigenframes as ``UsdSkelBlendShape`` children,
  a rigid binding to assetjump's one-joint skeleton (replacing the source's skinning, so
  nothing moves twice), and ``!resetXformStack!`` when the analysis is in world space
  (the source's animated transforms are baked into the points);
- one ``Skeleton`` and one ``SkelAnimation`` of the remapped weights under the asset's root
  prim, which carries the ``AssetJumpAPI`` attributes;
- the stage metadata of the source (up axis, units, default prim, layer data) and the
  animation's time-code range.

Materials, bindings, UV and colour primvars and every other prim come from the source
unchanged, except a shader whose inputs the source mistyped (``token`` where its Sdr
definition says ``string``): over the sublayer it is authored again beside it as
``assetjump_<name>`` with the defined types, and the source's shader is deactivated in the
layer, so UsdValidation finds no error in the output. ``flatten=True`` writes one layer
without the reference (asset paths rewritten relative to the output's folder); ``.usdz`` is
always flattened and packages the layer with every asset it names (textures), so the file
is self-contained.
"""

from __future__ import annotations

import functools
import os
import shutil
import tempfile
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

# pxr at module level: this module is imported only for USD work (which needs it
# anyway), and ``from pxr import X`` inside a function costs 4.4 us a call (measured,
# usd-core 26.11), paid by every per-part helper of a many-part asset
from pxr import Gf, Sdf, Sdr, Tf, Usd, UsdGeom, UsdShade, UsdSkel, UsdUtils, Vt

from ..._version import __version__
from ...animation import Part
from ...errors import AssetJumpError, WriteError
from .common import diagnostics, log, open_stage, tf_message

#: prefix of every prim assetjump adds to the source's namespace
PREFIX = "assetjump_"
_SKELROOT_HOSTS = ("", "Xform", "Scope")
_TIMING_KEYS = ("timeCodesPerSecond", "framesPerSecond", "startTimeCode", "endTimeCode",
                "subLayers", "subLayerOffsets", "customLayerData")


@dataclass
class Source:
    """A USD source asset whose part meshes an output can override."""

    path: Path
    stage: Any
    root: Any            # Sdf.Path of the prim holding the assetjump attributes
    meshes: list[Any]    # Sdf.Path of each part mesh, in part order
    retype: list[Any]    # top-level prims that must become SkelRoots
    world: bool
    placement: np.ndarray | None  # (4, 4) float64 for local-space analyses


def find_source(meta: dict[str, Any], parts: tuple[Part, ...], out: Path) -> Source | None:
    """The USD source to write over, or None when the object has none (then the writer
    builds a standalone asset)."""
    from . import SUFFIXES

    src = meta.get("source")
    if not isinstance(src, str) or Path(src).suffix.lower() not in SUFFIXES or not parts:
        return None
    if not all(isinstance(p.source.get("prim"), str) for p in parts):
        return None
    path = Path(src)
    if not path.is_file():
        log.info("%s: source %s is gone; writing a standalone asset", out, src)
        return None
    try:
        stage = open_stage(path)
    except AssetJumpError as exc:
        log.info("%s: source %s unreadable (%s); writing a standalone asset", out, src,
                 exc.message)
        return None
    meshes = []
    for part in parts:
        prim = stage.GetPrimAtPath(str(part.source["prim"]))
        # the earliest sample, not the default: a time-sampled mesh has no default points
        # (it would be refused, and its asset written standalone)
        if not prim or not prim.IsA(UsdGeom.Mesh) or prim.IsInstanceProxy() or len(
                UsdGeom.Mesh(prim).GetPointsAttr().Get(Usd.TimeCode.EarliestTime()) or []
        ) != part.n_points:
            log.info("%s: part %s does not match %s in the source; writing a standalone "
                     "asset", out, part.name, part.source["prim"])
            return None
        meshes.append(prim.GetPath())
    default = stage.GetDefaultPrim()
    root = default.GetPath() if default else meshes[0].GetPrefixes()[0]
    if meshes[0].GetPrefixes()[0] == meshes[0]:
        return None  # a top-level mesh has no parent to hold the skeleton
    # every part and assetjump's skeleton must sit under a SkelRoot: the asset's root
    # becomes one unless it is inside one, and so does the top prim of any part that is not
    retype = []
    # by the path the walk up starts at (siblings share their parent's answer): the top
    # prim that must become a SkelRoot, or None when already inside one
    tops: dict[Any, Any] = {}
    for m in [root, *meshes]:
        start = m if m == root else m.GetParentPath()
        top = tops.get(start, False)
        if top is False:
            p = stage.GetPrimAtPath(start)
            while p and not p.IsPseudoRoot() and not p.IsA(UsdSkel.Root):
                p = p.GetParent()
            top = None if p and not p.IsPseudoRoot() else stage.GetPrimAtPath(
                m.GetPrefixes()[0])
            if start != Sdf.Path.absoluteRootPath:  # top-level meshes are their own tops
                tops[start] = top
        if top is None:
            continue
        if top.GetTypeName() not in _SKELROOT_HOSTS:
            log.info("%s: %s (%s) cannot become a SkelRoot; writing a standalone asset",
                     out, top.GetPath(), top.GetTypeName())
            return None
        if top.GetPath() not in retype:
            retype.append(top.GetPath())
    world = meta.get("space") == "world" or bool(meta.get("world_space"))  # 2nd: older files
    placement = None
    m = meta.get("local_to_world")
    if not world and isinstance(m, (list, tuple)) and len(m) == 16:
        placement = np.asarray(m, np.float64).reshape(4, 4)
    return Source(path, stage, root, meshes, retype, world, placement)


# -- the override layer -----------------------------------------------------------------

def _copy_stage_metadata(src_layer: Any, layer: Any, stage: Any, src: Source) -> None:
    # sorted: a usdc layer lists its keys in a different order in every process, and the
    # order they are authored in is the order a usdc output stores them
    for key in sorted(src_layer.pseudoRoot.ListInfoKeys()):
        if key not in _TIMING_KEYS:
            layer.pseudoRoot.SetInfo(key, src_layer.pseudoRoot.GetInfo(key))
    # the composed values, authored explicitly (a source without them fails validation)
    UsdGeom.SetStageUpAxis(stage, UsdGeom.GetStageUpAxis(src.stage))
    UsdGeom.SetStageMetersPerUnit(stage, UsdGeom.GetStageMetersPerUnit(src.stage))
    layer.defaultPrim = src.root.name


def skeleton(stage: Any, parent: Any, names: list[str], unit_weights: np.ndarray | None,
             tc: np.ndarray, *, skel_name: str = PREFIX + "skeleton",
             anim_name: str = PREFIX + "animation", placement: np.ndarray | None = None,
             reset_xform: bool = True) -> Any:
    """assetjump's one-joint skeleton under the prim path ``parent`` and, with
    ``unit_weights`` float32 (n_frames, n_components), the SkelAnimation playing them as
    the blend shapes ``names`` at the time codes ``tc``.

    Over a source the skeleton resets its transform stack (skinned points land in
    skeleton space: it sits where the points are expressed, the world or the parts'
    shared ``placement`` (4, 4), whatever its parents do); a standalone asset's skeleton
    sits in its root's space (``reset_xform=False``).
    """
    skel = UsdSkel.Skeleton.Define(stage, parent.AppendChild(skel_name))
    skel.CreateJointsAttr().Set(Vt.TokenArray(["root"]))
    skel.CreateBindTransformsAttr().Set(Vt.Matrix4dArray([Gf.Matrix4d(1)]))
    skel.CreateRestTransformsAttr().Set(Vt.Matrix4dArray([Gf.Matrix4d(1)]))
    if reset_xform:
        xf = UsdGeom.Xformable(skel)
        xf.SetResetXformStack(True)
        if placement is not None:
            xf.AddTransformOp().Set(Gf.Matrix4d(*map(float, placement.ravel())))
    if unit_weights is not None:
        anim = UsdSkel.Animation.Define(stage, parent.AppendChild(anim_name))
        anim.CreateBlendShapesAttr().Set(Vt.TokenArray(names))
        w_path = anim.CreateBlendShapeWeightsAttr().GetPath()
        from_numpy = Vt.FloatArray.FromNumpy
        set_sample = stage.GetEditTarget().GetLayer().SetTimeSample
        with Sdf.ChangeBlock():  # Sdf level: 1.6 us a sample against Usd Set's 4
            for i in range(unit_weights.shape[0]):
                set_sample(w_path, float(tc[i]), from_numpy(unit_weights[i]))
        UsdSkel.BindingAPI.Apply(skel.GetPrim()).CreateAnimationSourceRel().SetTargets(
            [anim.GetPath()])
    return skel


# -- Sdf-level authoring ------------------------------------------------------------------
#
# Per part mesh, USD's schema calls (``Define``, ``CreateXAttr().Set``, ``SetTargets``) cost
# 3.5-50 us each in change processing and value checks, which an asset of many small parts
# pays per part; these author the same specs with the same fields in the same order
# straight into the edit layer (outputs byte-identical), inside one ``Sdf.ChangeBlock``.

def attr_spec(prim_spec: Any, name: str, type_name: Any, *, uniform: bool = False,
              new: bool = False) -> Any:
    """The attribute spec ``name`` of ``prim_spec``, created as ``UsdPrim.CreateAttribute``
    creates a schema attribute (not custom) when the layer has none (``new``: the prim
    spec was just created, there is none)."""
    # the layer's lookup by path: 1.3 us less than the spec's ``attributes`` proxy
    path = prim_spec.path.AppendProperty(name)
    layer = prim_spec.layer
    spec = None if new else layer.GetAttributeAtPath(path)
    if spec is None:
        # half the cost of the Sdf.AttributeSpec constructor; the same spec
        Sdf.JustCreatePrimAttributeInLayer(
            layer, path, type_name,
            Sdf.VariabilityUniform if uniform else Sdf.VariabilityVarying, False)
        spec = layer.GetAttributeAtPath(path)
    return spec


def set_targets(prim_spec: Any, name: str, targets: list[Any], *, new: bool = False) -> None:
    """``UsdPrim.CreateRelationship(name).SetTargets(targets)`` at the Sdf level (``new``:
    the layer has no such relationship yet)."""
    spec = None if new else prim_spec.layer.GetRelationshipAtPath(
        prim_spec.path.AppendProperty(name))
    if spec is None:
        spec = Sdf.RelationshipSpec(prim_spec, name, False)
        if targets:
            # explicit items make a new spec's list op explicit: the same field as
            # clearing it first (5-8 us through the list editor); an empty list does not
            spec.targetPathList.explicitItems = targets
            return
    editor = spec.targetPathList
    if not (editor.isExplicit and targets):
        editor.ClearEditsAndMakeExplicit()
    editor.explicitItems = targets


def apply_schema(prim_spec: Any, schema: str) -> None:
    """``UsdPrim.ApplyAPI``: ``schema`` added to the spec's apiSchemas unless listed
    (appended to an explicit list, as USD does; prepended otherwise)."""
    if not prim_spec.HasInfo("apiSchemas"):
        prim_spec.SetInfo("apiSchemas", _prepended(schema))
        return
    op = prim_spec.GetInfo("apiSchemas")
    if schema in (*op.explicitItems, *op.prependedItems,
                                     *op.appendedItems, *op.addedItems):
        return
    if op.isExplicit:
        op.explicitItems = [*op.explicitItems, schema]
    else:
        op.prependedItems = [*op.prependedItems, schema]
    prim_spec.SetInfo("apiSchemas", op)


@functools.cache
def _prepended(schema: str) -> Any:
    """The apiSchemas list op prepending ``schema`` (built once; SetInfo copies it)."""
    op = Sdf.TokenListOp()
    op.prependedItems = [schema]
    return op


def bind_rigidly(prim: Any, skel: Any, *, new: bool = False) -> Any:
    """Bind a mesh prim to the one joint of :func:`skeleton` with weight 1 (a
    blend-shape-only mesh may draw wrongly in usdview without a skeleton binding).

    ``new``: the edit layer has no binding properties on the prim yet. Returns the prim's
    spec in the edit layer.
    """
    with Sdf.ChangeBlock():
        spec = prim_spec(prim.GetStage().GetEditTarget().GetLayer(), prim.GetPath())
        bind_spec(spec, skel.GetPath(), new=new)
    return spec


def prim_spec(layer: Any, path: Any) -> Any:
    """The prim spec at ``path`` in ``layer``, created (with its parents) if absent."""
    # the lookup first: CreatePrimInLayer costs 5 us where the spec exists
    return layer.GetPrimAtPath(path) or Sdf.CreatePrimInLayer(layer, path)


@functools.cache
def _rigid_binding() -> tuple[tuple[str, Any, Any], ...]:
    """(name, Sdf type, value) of the rigid binding's primvars, built once (Vt and Gf
    values cost 4-5 us each to build, and are shared, not copied, by every spec)."""
    names = Sdf.ValueTypeNames
    return (("primvars:skel:jointIndices", names.IntArray, Vt.IntArray([0])),
            ("primvars:skel:jointWeights", names.FloatArray, Vt.FloatArray([1.0])),
            ("primvars:skel:geomBindTransform", names.Matrix4d, Gf.Matrix4d(1)))


def bind_spec(spec: Any, skel_path: Any, *, new: bool = False) -> None:
    """:func:`bind_rigidly` on a prim spec of the edit layer (``new``: none of the
    binding's properties is in the layer yet)."""
    apply_schema(spec, "SkelBindingAPI")
    set_targets(spec, "skel:skeleton", [skel_path], new=new)
    *primvars, (gb, gb_type, gb_value) = _rigid_binding()
    for name, type_name, value in primvars:
        a = attr_spec(spec, name, type_name, new=new)
        a.SetInfo("interpolation", "constant")
        a.SetInfo("elementSize", 1)
        a.default = value
    attr_spec(spec, gb, gb_type, new=new).default = gb_value


def _mistyped_inputs(stage: Any) -> Iterator[tuple[Any, dict[str, Any]]]:
    """(shader prim, {input attribute name: Sdf type its Sdr definition declares}) for
    every shader whose inputs are authored as ``token`` where the definition says
    ``string`` or the reverse (usdzconvert's ``token inputs:varname``, a legacy habit of
    converters that UsdValidation's ShaderSdrCompliance rejects). Inputs with time samples
    are left alone."""
    registry = Sdr.Registry()
    pair = {Sdf.ValueTypeNames.Token, Sdf.ValueTypeNames.String}
    for prim in stage.Traverse():
        if not prim.IsA(UsdShade.Shader):
            continue
        shader = UsdShade.Shader(prim)
        ident = shader.GetIdAttr().Get()
        node = registry.GetShaderNodeByIdentifier(ident) if ident else None
        if not node:
            continue
        fixes = {}
        for inp in shader.GetInputs():
            definition = node.GetShaderInput(inp.GetBaseName())
            if definition is None:
                continue
            want = definition.GetTypeAsSdfType().GetSdfType()
            have = inp.GetTypeName()
            if (want != have and {want, have} == pair and not inp.GetAttr().GetNumTimeSamples()
                    and inp.Get() is not None):
                fixes[inp.GetAttr().GetName()] = want
        if fixes:
            yield prim, fixes


def _conform_shader_inputs(stage: Any, src: Source) -> None:
    """Mistyped shader inputs re-declared with the defined type, for flattened outputs:
    the value is the same text; flattening keeps only the (stronger) re-declaration."""
    for prim, fixes in _mistyped_inputs(src.stage):
        for name, want in fixes.items():
            attr = prim.GetAttribute(name)
            # Sdf level: Usd's CreateAttribute keeps the composed (source) type
            spec = Sdf.CreatePrimInLayer(stage.GetEditTarget().GetLayer(), prim.GetPath())
            Sdf.AttributeSpec(spec, name, want, attr.GetVariability()).default = str(
                attr.Get())


#: attribute metadata the copy of a shader authors through its own calls
_COPIED_BY_CALLS = {"typeName", "custom", "variability", "default", "timeSamples",
                    "connectionPaths"}


def _replace_mistyped_shaders(stage: Any, src: Source) -> None:
    """Mistyped shader inputs over the sublayered source: each such shader is replaced by
    a copy with the defined types (``assetjump_<name>`` beside it, connections repointed)
    and the source's shader deactivated in the layer.

    Measured (usd-core 26.11): an override composes the stronger ``typeName``, but
    UsdValidation's AttributeTypeMismatch then reports the source's weaker spec of the
    other type, so a layer can only be clean by not composing that shader at all. The
    source is never modified. A shader with children or asset-valued attributes (whose
    relative paths would resolve against this layer instead) keeps the error.
    """
    moved: dict[Any, Any] = {}
    for prim, fixes in _mistyped_inputs(src.stage):
        attrs = prim.GetAuthoredAttributes()
        if prim.GetChildren() or any(a.GetTypeName() in (Sdf.ValueTypeNames.Asset,
                                                         Sdf.ValueTypeNames.AssetArray)
                                     for a in attrs):
            log.info("%s: mistyped inputs %s kept (the shader cannot be copied)",
                     prim.GetPath(), ", ".join(fixes))
            continue
        new_path = prim.GetPath().GetParentPath().AppendChild(PREFIX + prim.GetName())
        if stage.GetPrimAtPath(new_path):
            log.info("%s: mistyped inputs %s kept (%s exists)", prim.GetPath(),
                     ", ".join(fixes), new_path)
            continue
        copy = UsdShade.Shader.Define(stage, new_path).GetPrim()
        for schema in prim.GetAppliedSchemas():
            copy.AddAppliedSchema(schema)
        for attr in attrs:
            name = attr.GetName()
            new = copy.CreateAttribute(name, fixes.get(name, attr.GetTypeName()),
                                       attr.IsCustom(), attr.GetVariability())
            for key, value in attr.GetAllAuthoredMetadata().items():
                if key not in _COPIED_BY_CALLS:
                    new.SetMetadata(key, value)
            if attr.HasAuthoredValue():
                value = attr.Get()
                new.Set(str(value) if name in fixes else value)
                for t in attr.GetTimeSamples():
                    new.Set(attr.Get(t), t)
            if attr.HasAuthoredConnections():
                new.SetConnections(attr.GetConnections())
        for rel in prim.GetAuthoredRelationships():
            copy.CreateRelationship(rel.GetName(), rel.IsCustom()).SetTargets(
                rel.GetTargets())
        moved[prim.GetPath()] = new_path
    if not moved:
        return
    for prim in stage.Traverse():
        for attr in prim.GetAttributes():
            targets = attr.GetConnections() if attr.HasAuthoredConnections() else []
            if any(t.GetPrimPath() in moved for t in targets):
                attr.SetConnections([
                    moved[t.GetPrimPath()].AppendProperty(t.name)
                    if t.GetPrimPath() in moved else t for t in targets])
    for old in moved:
        stage.GetPrimAtPath(old).SetActive(False)


def _block(prim: Any, name: str, authored: set[str]) -> None:
    """Block the source's value of ``name`` (``authored``: the prim's authored property
    names, asked once a part: most of the names are not there)."""
    attr = prim.GetAttribute(name) if name in authored else None
    if attr and attr.HasAuthoredValue():
        attr.Block()


def _override_mesh(stage: Any, src: Source, mesh_path: Any, skel: Any | None,
                   has_normals: bool, shapes: Sequence[str] = ()) -> Any:
    """The part mesh as an override: its own transform and skinning neutralised.

    ``shapes``: names of the blend shape children the caller gives the mesh (its
    ``skel:blendShapeTargets``, set once here rather than emptied here and set later).
    """
    prim = stage.OverridePrim(mesh_path)
    mesh = UsdGeom.Mesh(prim)
    authored = set(prim.GetAuthoredPropertyNames())
    if src.world:
        # the points carry the (animated) transforms of the mesh and its ancestors
        UsdGeom.Xformable(prim).SetXformOpOrder([], True)
    for name in ("velocities", "accelerations", "primvars:normals:indices"):
        _block(prim, name, authored)
    if has_normals:
        _block(prim, "primvars:normals", authored)
    else:
        _block(prim, "primvars:normals", authored)
        _block(prim, "normals", authored)
    if skel is not None:
        # the override was made just above: only blocks are in the layer, none of these
        spec = bind_rigidly(prim, skel, new=True)
        prim = stage.GetPrimAtPath(mesh_path)
        for name in ("skel:joints", "skel:skinningMethod", "skel:blendShapes"):
            _block(prim, name, authored)
        set_targets(spec, "skel:blendShapeTargets",
                    [mesh_path.AppendChild(name) for name in shapes], new=True)
    return mesh


def _layer_data(src: Source, data: dict[str, Any]) -> dict[str, Any]:
    base = dict(src.stage.GetRootLayer().customLayerData or {})
    base["assetjump"] = {"version": __version__,
                         **{k: v for k, v in data.items() if v is not None}}
    return base


def _rel(target: Path, start: Path) -> str:
    return Path(os.path.relpath(target, start)).as_posix()


@dataclass
class Written:
    """What :func:`layer_over` hands to the caller's ``author`` function.

    ``later``: where ``author`` may leave functions of the layer that create new prim
    specs (the part meshes' blend shapes), run once the stage is closed, so USD does not
    compose prims nothing reads again (measured ~19 us a new prim when the change block
    ends); None when the stage needs them (a flattened or packaged output), then
    ``author`` creates them at once.
    """

    stage: Any
    root: Any
    skeleton: Any | None
    meshes: list[Any]
    later: list[Callable[[Any], None]] | None = None
    #: the part meshes' ``skel:blendShapeTargets`` already name ``PREFIX + name`` for the
    #: blend shape ``names`` given to :func:`layer_over`
    targets: bool = False


def layer_over(path: Path, src: Source, tc: np.ndarray, fps: float,
               layer_data: dict[str, Any], names: list[str],
               unit_weights: np.ndarray | None, has_normals: bool, skinned: bool,
               author: Callable[[Written], None], *, flatten: bool) -> None:
    """Write the override layer (or its flattened form, or a usdz package) at ``path``.

    ``author`` fills in the part meshes (points, blend shapes) and the ``assetjump:``
    attributes of ``root``; everything else is done here.
    """
    from . import schema as _usd_schema
    from .schema import SCHEMA_NAME

    _usd_schema.register()
    check_assets(path, src)
    package = path.suffix.lower() == ".usdz"
    out_dir = path.resolve().parent
    try:
        with diagnostics(str(path)):
            layer = Sdf.Layer.CreateAnonymous("assetjump.usda")
            layer.subLayerPaths.append(str(src.path.resolve()))
            stage = Usd.Stage.Open(layer)
            _copy_stage_metadata(src.stage.GetRootLayer(), layer, stage, src)
            stage.SetTimeCodesPerSecond(float(fps))
            stage.SetFramesPerSecond(float(fps))
            stage.SetStartTimeCode(float(tc[0]))
            stage.SetEndTimeCode(float(tc[-1]))
            layer.customLayerData = _layer_data(src, layer_data)
            # blend shapes need every part bound; a points bake still has to replace the
            # source's skinning of the parts under a SkelRoot
            bind = [skinned or _under_skel_root(src.stage, m) for m in src.meshes]
            for top in src.retype if any(bind) else []:
                stage.GetPrimAtPath(top).SetTypeName("SkelRoot")
            root = stage.OverridePrim(src.root)
            root.AddAppliedSchema(SCHEMA_NAME)
            skel = skeleton(stage, src.root, names, unit_weights if skinned else None, tc,
                            placement=src.placement) if any(bind) else None
            # one change block for every part: USD's change processing after each part's
            # edits (a resync per mesh and its new children) is the per-part cost of a
            # many-part asset; inside it only properties are authored, and the stage is
            # read only where the source composes it (nothing new is defined)
            later: list[Callable[[Any], None]] | None = None if package or flatten else []
            shapes = [PREFIX + name for name in names] if skinned else []
            with Sdf.ChangeBlock():
                meshes = [_override_mesh(stage, src, m, skel if b else None, has_normals,
                                         shapes) for m, b in zip(src.meshes, bind)]
                author(Written(stage, root, skel, meshes, later, skinned))
            if package or flatten:
                # one spec per property after flattening, so a re-declared type is clean
                # (over a sublayer it would clash with the source's spec instead)
                _conform_shader_inputs(stage, src)
                _write_flat(path, stage, out_dir, package)
            else:
                _replace_mistyped_shaders(stage, src)
                # the stage goes first: a sublayer path changed under an open stage
                # recomposes it, resolving the relative path against the working directory
                # (measured: "Could not load sublayer" warnings and a recomposition per
                # write, or another file of that name loaded)
                del stage, root, skel, meshes
                # the same specs with the same fields in the same order (a part mesh's
                # children are the last of its fields either way): outputs byte-identical
                with Sdf.ChangeBlock():
                    for make in later or ():
                        make(layer)
                layer.subLayerPaths[0] = _rel(src.path.resolve(), out_dir)
                if not layer.Export(str(path)):
                    raise WriteError("USD could not write the layer", path)
    except Tf.ErrorException as exc:
        raise WriteError(f"USD error while writing: {tf_message(exc)}", path) from None


def _under_skel_root(stage: Any, mesh_path: Any) -> bool:
    p = stage.GetPrimAtPath(mesh_path).GetParent()
    while p and not p.IsPseudoRoot():
        if p.IsA(UsdSkel.Root):
            return True
        p = p.GetParent()
    return False


# -- assets (textures) --------------------------------------------------------------------

def _asset_attrs(stage: Any) -> Iterator[tuple[Any, Any]]:
    """(attribute, Sdf.AssetPath) of every asset value in the composed stage."""
    asset, asset_array = Sdf.ValueTypeNames.Asset, Sdf.ValueTypeNames.AssetArray
    for prim in stage.Traverse(Usd.PrimAllPrimsPredicate):
        # authored only: an attribute without an opinion has no asset value, and a mesh
        # has twice as many schema attributes as authored ones
        for attr in prim.GetAuthoredAttributes():
            tn = attr.GetTypeName()
            if tn not in (asset, asset_array) or not attr.HasAuthoredValue():
                continue
            times = attr.GetTimeSamples() or [Usd.TimeCode.Default()]
            for t in times:
                value = attr.Get(t)
                for v in ([value] if tn == asset else list(value or [])):
                    if v is not None and v.path:
                        yield attr, v


def check_assets(path: Path, src: Source) -> None:
    """Every texture or other asset the source names must resolve (nothing is written
    otherwise): one line naming the attribute and the path."""
    for attr, value in _asset_attrs(src.stage):
        if not value.resolvedPath:
            raise WriteError(f"{attr.GetPath()}: asset @{value.path}@ of the source "
                             f"{src.path} cannot be resolved", path)


def _read_asset(resolved: str) -> bytes:
    """Bytes of a resolved asset path (a file, or ``package.usdz[inner/file]``)."""
    if resolved.endswith("]") and "[" in resolved:
        pkg, inner = resolved[:-1].split("[", 1)
        zf = Sdf.ZipFile.Open(pkg)
        if zf is None or inner not in zf.GetFileNames():
            raise OSError(f"no {inner} in {pkg}")
        return bytes(zf.GetFile(inner))
    return Path(resolved).read_bytes()


def _write_flat(path: Path, stage: Any, out_dir: Path, package: bool) -> None:
    flat = stage.Flatten(False)  # no "generated by" comment naming a temp layer
    tmpdir = Path(tempfile.mkdtemp(prefix="assetjump-usd-")) if package else None
    try:
        files: dict[str, str] = {}  # resolved -> path inside the package
        errors: list[str] = []

        def modify(asset: str) -> str:
            if not asset:
                return asset
            resolved = asset  # Flatten anchors every asset path to what it resolves to
            if package:
                assert tmpdir is not None
                if resolved not in files:
                    name = resolved.rstrip("]").replace("[", "/").replace("\\", "/")
                    base = Path(name).name
                    inner = f"textures/{base}"
                    k = 1
                    while inner in files.values():
                        inner = f"textures/{Path(base).stem}_{k}{Path(base).suffix}"
                        k += 1
                    try:
                        data = _read_asset(resolved)
                    except OSError as exc:
                        errors.append(f"asset @{asset}@ cannot be read ({exc})")
                        return asset
                    target = tmpdir / inner
                    target.parent.mkdir(parents=True, exist_ok=True)
                    target.write_bytes(data)
                    files[resolved] = inner
                return files[resolved]
            if resolved.endswith("]") and "[" in resolved:
                pkg, inner = resolved[:-1].split("[", 1)
                return f"{_rel(Path(pkg), out_dir)}[{inner}]"
            if os.path.isabs(resolved):
                return _rel(Path(resolved), out_dir)
            return asset

        UsdUtils.ModifyAssetPaths(flat, modify)
        if errors:
            raise WriteError(errors[0], path)
        if not package:
            if not flat.Export(str(path)):
                raise WriteError("USD could not write the layer", path)
            return
        assert tmpdir is not None
        from .writing import _package_files, _package_stem

        layer_path = tmpdir / f"{_package_stem(path)}.usdc"
        if not flat.Export(str(layer_path)):
            raise WriteError("USD could not write the layer", path)
        _package_files(path, [(layer_path, layer_path.name)] + [
            (tmpdir / inner, inner) for inner in sorted(files.values())])
    finally:
        if tmpdir is not None:
            shutil.rmtree(tmpdir, ignore_errors=True)

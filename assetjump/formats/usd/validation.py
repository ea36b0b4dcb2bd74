"""Validation of USD files: every pxr.UsdValidation validator plus assetjump's own rules.

assetjump's rules are registered with the UsdValidation registry as ordinary stage
validators (names ``assetjump:*``), so they also run in any tool that loads all validators
in this process.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ...errors import AssetJumpError
from .common import diagnostics, log, open_stage, tf_message

_NS = "assetjump:"
ROW_SUM_TOLERANCE = 1e-6
_registered = False


def _get(prim: Any, name: str) -> Any:
    attr = prim.GetAttribute(_NS + name)
    return attr.Get() if attr and attr.HasAuthoredValue() else None


def _asset_roots(stage: Any) -> list[Any]:
    return [p for p in stage.GetPseudoRoot().GetChildren() if _get(p, "kind") is not None]


# -- the rules, as plain functions returning (code, message, prim path) ------------------

def jump_map_findings(root: Any) -> list[tuple[str, str, str]]:
    """Rows of the stored jump map must be probability distributions summing to 1."""
    out: list[tuple[str, str, str]] = []
    if _get(root, "kind") != "analysis":
        return out
    where = str(root.GetPath())
    indptr = _get(root, "jumpMap:rowPointers")
    cols = _get(root, "jumpMap:columnIndices")
    probs = _get(root, "jumpMap:probabilities")
    times = _get(root, "times")
    if indptr is None or cols is None or probs is None or times is None:
        return [("JumpMapMissing", "analysis has no complete assetjump:jumpMap:* / times",
                 where)]
    l = len(times)
    ptr, col, p = np.asarray(indptr, np.int64), np.asarray(cols, np.int64), np.asarray(probs)
    if ptr.size != l + 1 or ptr[0] != 0 or np.any(np.diff(ptr) < 0) or ptr[-1] != col.size \
            or col.size != p.size:
        return [("JumpMapMalformed", f"row pointers ({ptr.size}) / column indices "
                 f"({col.size}) / probabilities ({p.size}) do not form a {l} x {l} CSR matrix",
                 where)]
    if col.size and (col.min() < 0 or col.max() >= l):
        out.append(("JumpMapColumnRange", f"column indices outside [0, {l})", where))
    if p.size and (not np.isfinite(p).all() or p.min() < 0 or p.max() > 1):
        out.append(("JumpMapProbabilityRange", "probabilities outside [0, 1] or not finite",
                    where))
    sums = np.add.reduceat(p, ptr[:-1]) if p.size else np.zeros(l)
    sums = np.where(np.diff(ptr) > 0, sums, 0.0)
    bad = np.flatnonzero(np.abs(sums - 1.0) > ROW_SUM_TOLERANCE)
    if bad.size:
        i = int(bad[0])
        out.append(("JumpMapRowSum", f"{bad.size} jump map row(s) do not sum to 1 (row {i} "
                    f"sums to {sums[i]:.9g})", where))
    return out


def eigenframe_findings(root: Any) -> list[tuple[str, str, str]]:
    """Component counts must agree across attributes, blend shapes and the animation."""
    from pxr import UsdGeom, UsdSkel

    out: list[tuple[str, str, str]] = []
    kind = _get(root, "kind")
    where = str(root.GetPath())
    if kind not in ("analysis", "sequence") or not root.IsA(UsdSkel.Root) or (
            kind == "sequence" and _get(root, "sequence:bake") == "points"):
        return out
    c = _get(root, "nComponents")
    if c is None:
        return [("EigenframeCountMissing", "no assetjump:nComponents", where)]
    c = int(c)
    counts: dict[str, int] = {}
    for name in ("weightOffsets", "weightScales") + (
            ("eigenvalues", "explainedVariance") if kind == "analysis" else ()):
        v = _get(root, name)
        if v is not None:
            counts[f"assetjump:{name}"] = len(v)
    times = _get(root, "times")
    weights = _get(root, "weights")
    if kind == "analysis" and times is not None and weights is not None \
            and len(weights) != len(times) * c:
        out.append(("EigenframeWeightsShape", f"assetjump:weights has {len(weights)} values, "
                    f"expected frames x components = {len(times)} x {c}", where))
    cv = _get(root, "nVelocityComponents")
    mean = _get(root, "mean")
    if kind == "analysis" and cv is not None and mean is not None and times is not None:
        ve, vw = _get(root, "velocityEigenframes"), _get(root, "velocityWeights")
        if ve is not None and len(ve) != int(cv) * len(mean):
            out.append(("VelocityEigenframesShape", f"assetjump:velocityEigenframes has "
                        f"{len(ve)} vectors, expected {int(cv)} x {len(mean)}", where))
        if vw is not None and len(vw) != int(cv) * len(times):
            out.append(("VelocityWeightsShape", f"assetjump:velocityWeights has {len(vw)} "
                        f"values, expected {len(times)} x {int(cv)}", where))
    mesh_names = _get(root, "partMeshes")
    if mesh_names is not None:
        found = [root.GetStage().GetPrimAtPath(str(m)) if str(m).startswith("/") else None
                 for m in mesh_names]
        missing = [str(m) for m, p in zip(mesh_names, found) if not p]
        if missing:
            out.append(("PartMeshMissing", f"assetjump:partMeshes names {missing[0]}, which "
                        f"is not in the stage", where))
        meshes: list[Any] = [p for p in found if p]
    else:
        meshes = [p for p in root.GetChildren() if p.IsA(UsdGeom.Mesh)][:1]
    total = 0
    for mesh in meshes:
        binding = UsdSkel.BindingAPI(mesh)
        counts[f"{mesh.GetPath()}.skel:blendShapes"] = len(
            binding.GetBlendShapesAttr().Get() or [])
        counts[f"{mesh.GetPath()}.skel:blendShapeTargets"] = len(
            binding.GetBlendShapeTargetsRel().GetTargets())
        n = len(UsdGeom.Mesh(mesh).GetPointsAttr().Get() or [])
        total += n
        for t in binding.GetBlendShapeTargetsRel().GetTargets():
            bs = UsdSkel.BlendShape(root.GetStage().GetPrimAtPath(t))
            off = bs.GetOffsetsAttr().Get() if bs else None
            if off is None or len(off) != n:
                out.append(("BlendShapeOffsets", f"{t} does not hold {n} offsets", where))
    if meshes and mean is not None and len(mean) != total:
        out.append(("MeanShape", f"assetjump:mean has {len(mean)} points, the mesh(es) "
                    f"{total}", where))
    anim_prim = next((p for p in root.GetChildren() if p.IsA(UsdSkel.Animation)), None)
    if anim_prim is not None:
        anim = UsdSkel.Animation(anim_prim)
        counts["SkelAnimation.blendShapes"] = len(anim.GetBlendShapesAttr().Get() or [])
        attr = anim.GetBlendShapeWeightsAttr()
        samples = attr.GetTimeSamples()
        lengths = {len(attr.Get(t)) for t in samples}
        if lengths and lengths != {c}:
            out.append(("BlendShapeWeightsLength", f"blendShapeWeights samples have "
                        f"{sorted(lengths)} values, expected {c}", where))
        if kind == "analysis" and times is not None and len(samples) != len(times):
            out.append(("BlendShapeWeightsSamples", f"{len(samples)} blendShapeWeights "
                        f"samples for {len(times)} analysed frames", where))
        w = np.array([np.asarray(attr.Get(t)) for t in samples]) if samples else np.zeros(0)
        if w.size and (w.min() < 0 or w.max() > 1):
            out.append(("BlendShapeWeightsRange", "blend shape weights outside [0, 1] (DCC "
                        "importers clamp them)", where))
    for what, k in counts.items():
        if k != c:
            out.append(("EigenframeCount", f"{what} has {k} entries but assetjump:nComponents "
                        f"is {c}", where))
    return out


def loop_table_findings(root: Any) -> list[tuple[str, str, str]]:
    """Every stored loop must be a playable cycle of exactly its length."""
    from ...analysis.result import cycle_frames

    if _get(root, "kind") != "analysis":
        return []
    where = str(root.GetPath())
    lengths, offsets = _get(root, "loops:lengths"), _get(root, "loops:jumpOffsets")
    jumps = _get(root, "loops:jumps")
    if lengths is None or offsets is None:
        return [("LoopTableMissing", "no assetjump:loops:lengths / jumpOffsets", where)]
    off = np.asarray(offsets, np.int64)
    j = np.asarray(jumps if jumps is not None else [], np.int64).reshape(-1, 2)
    if off.size != len(lengths) + 1 or (off.size and (off[0] != 0 or off[-1] != j.shape[0])):
        return [("LoopTableMalformed", "loop jump offsets do not match the jumps", where)]
    for i, length in enumerate(lengths):
        try:
            frames = cycle_frames(j[off[i]:off[i + 1]])
        except AssetJumpError as exc:
            return [("LoopNotPlayable", f"loop {i} (length {length}): {exc}", where)]
        if frames.size != int(length):
            return [("LoopLength", f"loop {i} plays {frames.size} frames, stored length "
                     f"{int(length)}", where)]
    return []


def readable_findings(root: Any) -> list[tuple[str, str, str]]:
    """An analysis asset must load with :func:`assetjump.read_analysis` (version, arrays)."""
    from .. import _check_analysis
    from .reading import analysis_of_stage

    if _get(root, "kind") != "analysis":
        return []
    path = Path(root.GetStage().GetRootLayer().realPath)
    try:
        # the reader's own checks on the stage already open, not a second read of the file
        _check_analysis(analysis_of_stage(path, root.GetStage()), path)
    except AssetJumpError as exc:
        # the other rules run as validators of their own: asked again only for an asset
        # that fails, so a readable one pays for each rule once
        if any(fn(root) for fn, _ in RULES.values() if fn is not readable_findings):
            return []  # the specific rules already say what is wrong
        return [("AnalysisUnreadable", exc.message, str(root.GetPath()))]
    return []


RULES = {
    "AnalysisReadable": (readable_findings,
                         "An assetjump analysis loads with assetjump.read_analysis."),
    "JumpMapRowsSumToOne": (jump_map_findings,
                            "Jump map rows of an assetjump analysis sum to 1."),
    "EigenframeCountsConsistent": (eigenframe_findings,
                                   "Eigenframe counts agree across attributes, blend shapes "
                                   "and the SkelAnimation; weights stay in [0, 1]."),
    "LoopTablePlayable": (loop_table_findings,
                          "Every loop of the loop table plays as a cycle of its length."),
}


def register_validators() -> None:
    """Register assetjump's rules as UsdValidation stage validators (once per process)."""
    global _registered
    if _registered:
        return
    from pxr import Sdf, UsdValidation

    reg = UsdValidation.ValidationRegistry()
    for name, (fn, doc) in RULES.items():
        full = f"assetjump:{name}"
        if reg.HasValidator(full):
            continue

        def task(stage: Any, time_range: Any = None, _fn: Any = fn) -> list[Any]:
            errors = []
            for root in _asset_roots(stage):
                for code, message, where in _fn(root):
                    errors.append(UsdValidation.ValidationError(
                        code, UsdValidation.ValidationErrorType.Error,
                        [UsdValidation.ValidationErrorSite(stage, Sdf.Path(where))], message))
            return errors

        md = UsdValidation.ValidatorMetadata(name=full, doc=doc, keywords=["assetjump"])
        reg.RegisterStageValidator(md, task)
    _registered = True


_SEVERITY = {"Error": "error", "Warn": "warning", "Info": "warning"}


def validate(path: Path) -> list[dict[str, str]]:
    """Findings of every UsdValidation validator (ours included) on the file."""
    from pxr import Tf, UsdValidation

    try:
        stage = open_stage(path)
    except AssetJumpError as exc:
        return [{"severity": "error", "code": "assetjump:Open", "message": exc.message}]
    register_validators()
    findings: list[dict[str, str]] = []
    try:
        with diagnostics(str(path)):
            reg = UsdValidation.ValidationRegistry()
            ctx = UsdValidation.ValidationContext(validators=reg.GetOrLoadAllValidators())
            errors = ctx.Validate(stage)
    except Tf.ErrorException as exc:
        return [{"severity": "error", "code": "assetjump:ValidationFailed",
                 "message": tf_message(exc)}]
    for e in errors:
        if e.HasNoError():
            continue
        kind = str(e.GetType()).rsplit(".", 1)[-1]
        validator = e.GetValidator()
        vname = validator.GetMetadata().name if validator else "usdValidation"
        sites = [str(s.GetPrim().GetPath()) for s in e.GetSites() if s.IsPrim()]
        msg = e.GetMessage()
        if sites and sites[0] not in msg:
            msg = f"{sites[0]}: {msg}"
        findings.append({"severity": _SEVERITY.get(kind, "warning"),
                         "code": f"{vname}.{e.GetName()}", "message": msg})
    # the session layer is ours; findings about it are never the file's fault
    session = stage.GetSessionLayer().identifier
    findings = [f for f in findings if session not in f["message"]]
    findings.sort(key=lambda f: (f["severity"] != "error", f["code"], f["message"]))
    log.debug("%s: %d finding(s)", path, len(findings))
    return findings

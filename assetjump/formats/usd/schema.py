"""The ``AssetJumpAPI`` codeless schema: attribute table, plugin registration, generation.

``schemas/usd/schema.usda`` is the source; ``generatedSchema.usda`` is produced from it by
:func:`generate` (``python -m assetjump.formats.usd.schema`` rewrites it), the way
``usdGenSchema`` does for codeless schemas (usd-core ships no usdGenSchema). The writer
authors exactly the attributes of :data:`ATTRIBUTES` with exactly these value types, and a
test checks the table against both files, so UsdValidation's type checks stay clean.

The plugin must be registered before the first stage opens (a later registration is
silently ignored), so :func:`register` runs when :mod:`assetjump.formats.usd` is imported.
Files never depend on it: every attribute is an ordinary custom-less property readable by
name without the schema.
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

log = logging.getLogger("assetjump.formats.usd")

SCHEMA_NAME = "AssetJumpAPI"
PLUGIN_NAME = "assetJump"
SCHEMA_DIR = Path(__file__).resolve().parents[2] / "schemas" / "usd"
NAMESPACE = "assetjump"

#: (attribute name without namespace, Sdf value type name, doc). Every attribute is uniform.
ATTRIBUTES: tuple[tuple[str, str, str], ...] = (
    ("formatVersion", "int", "Version of the assetjump attribute layout."),
    ("kind", "token", "What the asset holds: 'analysis', 'sequence' or 'animation'."),
    ("name", "string", "Name of the analysed animation."),
    ("frameRate", "double", "Frames per second of the analysed animation."),
    ("times", "double[]", "Sample time in seconds of every analysed frame (l)."),
    ("nComponents", "int", "Number c of position eigenframes (blend shapes)."),
    ("nVelocityComponents", "int", "Number c* of velocity eigenframes."),
    ("mean", "point3f[]", "Mean frame F0 (N points), bit-exact."),
    ("normalMean", "normal3f[]", "Mean normals (N), when the analysis has normals."),
    ("weights", "float[]", "Position PCA weights, l x c row-major, bit-exact."),
    ("weightOffsets", "float[]",
     "Per component minimum lo_k of the weights; folded into the rest points (c)."),
    ("weightScales", "float[]",
     "Per component power-of-two scale s_k >= range; blend shape weight = (w - lo) / s (c)."),
    ("eigenvalues", "double[]", "Variance of every position component (c)."),
    ("explainedVariance", "double[]", "Fraction of the variance each component explains (c)."),
    ("velocityMean", "vector3f[]", "Mean velocity frame (N)."),
    ("velocityEigenframes", "vector3f[]", "Velocity eigenframes, c* x N row-major."),
    ("velocityWeights", "float[]", "Velocity PCA weights, l x c* row-major."),
    ("jumpMap:rowPointers", "int[]", "CSR row pointers of the jump map (l + 1)."),
    ("jumpMap:columnIndices", "int[]", "CSR column indices of the jump map (nnz)."),
    ("jumpMap:probabilities", "double[]", "Transition probabilities; every row sums to 1."),
    ("jumpMap:costs", "double[]",
     "Transition cost of every jump-map entry (nnz, the order of probabilities), >= 0."),
    ("loops:lengths", "int[]", "Loop lengths that have a loop (n_loops)."),
    ("loops:costs", "double[]", "Cost of each loop (n_loops)."),
    ("loops:jumpOffsets", "int[]", "Loop i's jumps are jumps[offsets[i]:offsets[i+1]]."),
    ("loops:jumps", "int2[]", "Ordered (source, destination) backward jumps of all loops."),
    ("loops:maxLength", "int", "Largest loop length searched."),
    ("clips:names", "string[]", "Clip names."),
    ("clips:starts", "int[]", "First frame of each clip."),
    ("clips:stops", "int[]", "One past the last frame of each clip."),
    ("compressionRatio", "double", "Raw float32 animation bytes / stored analysis bytes."),
    ("options", "string", "JSON: every option the analysis used."),
    ("errors", "string", "JSON: reconstruction errors E, E*, KG (formulas included)."),
    ("diagnostics", "string", "JSON: dead ends removed, dropped frames, reachability."),
    ("metadata", "string", "JSON: metadata of the source animation."),
    ("parts", "string", "JSON: part table (name, source, point and face ranges, material)."),
    ("sequence:sourceFrames", "int[]", "Input frame each generated frame shows; -1 in a blend."),
    ("sequence:transitionFrom", "int[]", "Source frame of every jump taken."),
    ("sequence:transitionTo", "int[]", "Destination frame of every jump taken."),
    ("sequence:transitionStart", "int64[]", "Output frame where each jump's blend starts."),
    ("sequence:transitionBlend", "int[]", "Blend length of each jump in frames (0: cut)."),
    ("sequence:transitionCost", "double[]", "Cost of each jump."),
    ("sequence:seed", "int64", "Random seed of the generator (absent when none)."),
    ("sequence:isLoop", "bool", "True when the last frame continues into the first."),
    ("sequence:frameRate", "double", "Frames per second of the generated sequence."),
    ("sequence:bake", "token", "How the sequence was baked: 'weights' or 'points'."),
    ("sequence:options", "string", "JSON: options of the generator."),
    ("partMeshes", "string[]",
     "Meshes whose blend shapes hold the eigenframes, one per part, in point order."),
)

TYPES: dict[str, str] = {f"{NAMESPACE}:{n}": t for n, t, _ in ATTRIBUTES}

_registered: bool | None = None


def register() -> bool:
    """Register the codeless schema plugin once (before any stage is opened).

    Returns
    -------
    bool
        True when the schema is known to the schema registry afterwards. A failure is
        logged, never raised: files stay readable without the schema.
    """
    global _registered
    if _registered is not None:
        return _registered
    from pxr import Plug, Usd

    try:
        Plug.Registry().RegisterPlugins(str(SCHEMA_DIR))
    except Exception as exc:  # registration problems must not break reading files
        log.warning("could not register the %s schema plugin: %s", SCHEMA_NAME, exc)
    _registered = Usd.SchemaRegistry().FindAppliedAPIPrimDefinition(SCHEMA_NAME) is not None
    if not _registered:
        log.warning("the %s schema is not available (a stage was opened before assetjump "
                    "registered it?); files are still written and read", SCHEMA_NAME)
    return _registered


# -- generation of generatedSchema.usda (what usdGenSchema does for codeless API schemas) --

def _fmt_value(value: Any) -> str:
    if isinstance(value, bool):
        return "1" if value else "0"
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    return repr(value)


def generate(schema_usda: Path | None = None) -> str:
    """Text of ``generatedSchema.usda`` built from ``schema.usda``.

    Keeps every class that is not ``GLOBAL``, drops ``inherits`` (the generated file is
    flattened), turns ``doc`` into ``customData.userDocBrief`` like usdGenSchema, and
    writes properties in source order with their fallbacks and ``allowedTokens``.
    """
    from pxr import Sdf

    src = Sdf.Layer.OpenAsAnonymous(str(schema_usda or SCHEMA_DIR / "schema.usda"))
    out = ["#usda 1.0", "(", '    "WARNING: THIS FILE IS GENERATED BY usdGenSchema.  '
           'DO NOT EDIT."', ")", ""]
    for prim in src.rootPrims:
        if prim.name == "GLOBAL":
            continue
        out.append(f'class "{prim.name}" (')
        out.append("    customData = {")
        out.append(f'        string userDocBrief = """{prim.documentation}"""')
        out.append("    }")
        out.append(")")
        out.append("{")
        for attr in prim.attributes:
            uni = "uniform " if attr.variability == Sdf.VariabilityUniform else ""
            default = ""
            if attr.HasDefaultValue():
                default = f" = {_fmt_value(attr.default)}"
            out.append(f"    {uni}{attr.typeName} {attr.name}{default} (")
            if attr.allowedTokens:
                toks = ", ".join(f'"{t}"' for t in attr.allowedTokens)
                out.append(f"        allowedTokens = [{toks}]")
            out.append("        customData = {")
            out.append(f'            string userDocBrief = """{attr.documentation}"""')
            out.append("        }")
            out.append("    )")
        out.append("}")
        out.append("")
    return "\n".join(out)


def render_source() -> str:
    """Text of ``schema.usda`` from :data:`ATTRIBUTES` (used once to author the source)."""
    lines = [
        "#usda 1.0",
        "(",
        '    """Codeless applied API schema of assetjump analysis and sequence assets."""',
        "    subLayers = [",
        "        @usd/schema.usda@",
        "    ]",
        ")",
        "",
        'over "GLOBAL" (',
        "    customData = {",
        f'        string libraryName = "{PLUGIN_NAME}"',
        '        string libraryPath = "."',
        "        bool skipCodeGeneration = 1",
        "        bool useLiteralIdentifier = 1",
        "    }",
        ")",
        "{",
        "}",
        "",
        f'class "{SCHEMA_NAME}" (',
        "    inherits = </APISchemaBase>",
        "    customData = {",
        '        token apiSchemaType = "singleApply"',
        "    }",
        '    doc = """Applied to the SkelRoot (or root Xform) of an assetjump asset: the jump',
        "    map, loop table, velocity basis, weight remapping, parameters, clip labels,",
        "    errors and compression ratio of the analysis (and the schedule of a generated",
        "    sequence). Eigenframes are the UsdSkelBlendShape prims of the mesh; the",
        '    SkelAnimation plays the (remapped) weights."""',
        ")",
        "{",
    ]
    for name, typ, doc in ATTRIBUTES:
        extra = ""
        if name == "kind":
            extra = '        allowedTokens = ["analysis", "sequence", "animation"]\n'
        elif name == "sequence:bake":
            extra = '        allowedTokens = ["weights", "points"]\n'
        lines.append(f"    uniform {typ} {NAMESPACE}:{name} (")
        if extra:
            lines.append(extra.rstrip("\n"))
        lines.append(f'        doc = """{doc}"""')
        lines.append("    )")
    lines += ["}", ""]
    return "\n".join(lines)


if __name__ == "__main__":  # regenerate the shipped files
    (SCHEMA_DIR / "generatedSchema.usda").write_text(generate(), encoding="utf-8")

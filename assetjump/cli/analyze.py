"""``assetjump analyze FILE -o ANALYSIS``: analyse an animation and write the analysis asset."""

from __future__ import annotations

import argparse
import importlib
from pathlib import Path
from typing import Any

from .inspect import reader_options

HELP = "analyse an animation (PCA, jump map, loop table) and write the analysis asset"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from ..analysis import STAGE_OPTIONS
    from ._options import _value, add_compression_option, add_dataclass_options, add_root_option

    parser.add_argument("file", help="animation file (USD, glTF, npz)")
    parser.add_argument("-o", "--output", required=True, metavar="ANALYSIS",
                        help="analysis asset: .usda .usdc .usdz .gltf .glb or .npz")
    add_compression_option(parser, "auto", "auto: quantize for .glb, none for .gltf")
    src = parser.add_argument_group("input")
    src.add_argument("--mesh", help="read only this mesh: prim path / glTF mesh or node "
                     "(default: every animated mesh)")
    add_root_option(src)
    src.add_argument("--clip", action="append", help="clip(s) to read (repeatable)")
    src.add_argument("--fps", type=float, help="sampling rate for non-uniform keyframes")
    parser.add_argument("--no-quality", dest="quality", action="store_false",
                        help="skip the motion-quality probe (random play of 10x the input "
                             "and one steering probe per clip pair)")
    src.add_argument("--components", dest="opt_n_components", type=_value,
                     default=argparse.SUPPRESS, metavar="N|auto",
                     help="position components c (default: 10)")
    src.add_argument("--velocity-components", dest="opt_n_velocity_components", type=_value,
                     default=argparse.SUPPRESS, metavar="N|auto",
                     help="velocity components c* (default: 5)")
    for stage, (mod, cls_name) in STAGE_OPTIONS.items():
        cls = getattr(importlib.import_module(f"assetjump.analysis.{mod}"), cls_name)
        add_dataclass_options(parser, cls, f"{stage.replace('_', ' ')} options",
                              skip=("n_components", "n_velocity_components"))


def summary_text(path: str, summary: dict[str, Any]) -> str:
    e = summary["errors"]

    def g(key: str) -> float:
        value = e.get(key)
        return float(value) if isinstance(value, (int, float)) else float("nan")

    loops = summary["loop_lengths"]
    d = summary["diagnostics"]
    dead = d.get("dead_ends", d)
    loop_text = (f"{loops['count']} lengths in {loops['min']}..{loops['max']}"
                 if loops["count"] else "none")
    lines = [
        f"{path}: {summary['frames']} frames x {summary['points']} points",
        f"  components  c={summary['components']} ({summary['explained_variance'] * 100:.3f}% "
        f"variance), c*={summary['velocity_components']}",
        f"  errors      E={g('E'):.4g} (per frame {g('E_mean'):.3g}), KG={g('KG'):.4g}; "
        f"E*={g('E_star'):.4g} per vertex (eq. 13), {g('E_star_ratio'):.4g} pooled",
        f"  compression 1:{summary['compression_ratio']:.1f}",
        f"  jump map    {summary['transitions']} transitions",
        f"  loops       {loop_text}",
        f"  dead ends   {_dead_end_text(dead)}",
    ]
    if "quality" in summary:
        from ..synthesis.quality import quality_text

        lines.append(quality_text(summary["quality"]))
    return "\n".join(lines)


def _dead_end_text(info: object) -> str:
    if not isinstance(info, dict):
        return str(info)
    keys = ("method", "removed_transitions", "dropped_frames", "bridges")
    parts = [f"{k}={info[k] if not isinstance(info[k], list) else len(info[k])}"
             for k in keys if k in info]
    return ", ".join(parts) or "-"


def run(args: argparse.Namespace) -> int:
    from .. import formats
    from ..analysis import analyze
    from ..formats.gltf.compress import write_options
    from ..pipeline import summarize
    from ._main import emit
    from ._options import collected
    from ._progress import Progress

    wopts = write_options(args.output, args.compression, strict=True)  # before the work
    opts = reader_options(args)
    if args.fps:
        opts["fps"] = args.fps
    bar = Progress(args)
    try:
        bar("read", 0, 3)
        anim = formats.read(args.file, **opts)
        bar(f"analyze {anim.n_frames} x {anim.n_points}", 1, 3)
        an = analyze(anim, **collected(args))
        bar(f"write {Path(args.output).name}", 2, 3)
        out = formats.write(an, args.output, **wopts)
    finally:
        bar.close()
    summary = summarize(an, quality=args.quality)
    report = {"input": args.file, "output": str(out), "bytes": out.stat().st_size,
              "compression": getattr(out, "report", {}),
              "analysis": summary, "errors": dict(an.errors), "options": dict(an.options)}
    emit(args, report, summary_text(str(out), summary))
    return 0

"""``assetjump process SOURCE -o OUT_DIR``: the whole pipeline for one asset (build systems)."""

from __future__ import annotations

import argparse
from typing import Any

HELP = "analyse SOURCE and write analysis assets, sequences, a contact sheet and figures"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("source", help="animation file (USD, glTF, npz)")
    parser.add_argument("-o", "--output", required=True, metavar="OUT_DIR",
                        help="output folder (created if missing)")
    parser.add_argument("--config", metavar="FILE",
                        help="TOML or JSON options (keys of assetjump.pipeline.DEFAULT_OPTIONS)")
    parser.add_argument("--seed", type=int, help="random seed (overrides the config)")
    from ._options import add_compression_option, add_root_option

    add_compression_option(parser, None, "of the GLB/glTF outputs, overrides the config's "
                           "compression; default auto: quantize for .glb")
    parser.add_argument("--mesh", help="read only this mesh (prim path / glTF mesh or node)")
    add_root_option(parser)


def overrides(args: argparse.Namespace) -> dict[str, Any]:
    out: dict[str, Any] = {"seed": args.seed} if args.seed is not None else {}
    if getattr(args, "compression", None) is not None:
        out["compression"] = args.compression
    read = {k: getattr(args, k) for k in ("mesh", "root") if getattr(args, k, None)}
    if read:
        out["read"] = read
    return out


def format_report(report: Any) -> str:
    """Human summary of a pipeline Report: what was written, with sizes and times."""
    a = report.analysis
    lines = [f"{report.source}: {a['frames']} frames, {a['points']} points -> "
             f"{a['components']} components ({a['explained_variance'] * 100:.2f}% variance), "
             f"compression 1:{a['compression_ratio']:.1f}"]
    for o in report.outputs:
        lines.append(f"  wrote {o['path']} ({o['bytes'] / 1024:.0f} KiB)")
    total = sum(report.timings.values())
    lines.append(f"  in {total:.2f} s (" + ", ".join(
        f"{k} {v:.2f}" for k, v in report.timings.items()) + ")")
    lines.extend(f"  warning: {w}" for w in report.warnings)
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    from ..pipeline import load_options, process
    from ._main import emit
    from ._progress import Progress

    opts = load_options(args.config, overrides(args))
    bar = Progress(args)
    try:
        report = process(args.source, args.output, opts, progress=bar)
    finally:
        bar.close()
    emit(args, report.to_json(), format_report(report))
    return 0

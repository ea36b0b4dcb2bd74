"""``assetjump demo [-o DIR]``: the whole pipeline on the bundled sample, no arguments."""

from __future__ import annotations

import argparse
from pathlib import Path

HELP = "run the whole pipeline on the bundled walking-figure sample and say how to look at it"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("-o", "--output", default="assetjump-demo", metavar="DIR",
                        help="output folder")
    parser.add_argument("--seed", type=int, default=0, help="random seed")


def run(args: argparse.Namespace) -> int:
    from .. import formats
    from ..pipeline import load_options, process
    from ..testing.walker import walker
    from ._main import emit
    from ._progress import Progress
    from .process import format_report

    out = Path(args.output)
    src_dir = out / "source"
    src_dir.mkdir(parents=True, exist_ok=True)
    anim = walker()
    sources = [formats.write(anim, src_dir / "walker.usdc"),
               formats.write(anim, src_dir / "walker.glb")]
    opts = load_options(None, {
        "seed": args.seed,
        "analysis_formats": ["usda", "glb"],
        "sequences": [{"name": "long", "seconds": 30.0}, {"name": "loop", "loop_length": "auto"}],
        "sequence_format": "glb",
    })
    bar = Progress(args)
    try:
        report = process(sources[0], out, opts, progress=bar)
    finally:
        bar.close()
    schema_dir = Path(__file__).resolve().parents[1] / "schemas" / "usd"
    usda = next((p for p in report.output("analysis") if p.suffix == ".usda"), None)
    glb = next((p for p in report.output("analysis") if p.suffix == ".glb"), None)
    pictures = report.output("sheet") + report.output("figure")
    text = "\n".join([
        f"sources: {', '.join(str(s) for s in sources)}",
        format_report(report),
        "",
        "look at it:",
        f"  usdview:  PXR_PLUGINPATH_NAME={schema_dir} usdview {usda}",
        f"  browser:  assetjump view {glb}   (or load it in any glTF viewer)",
        "  pictures: " + ", ".join(str(p) for p in pictures),
    ])
    payload = report.to_json()
    payload["sources"] = [str(s) for s in sources]
    emit(args, payload, text)
    return 0

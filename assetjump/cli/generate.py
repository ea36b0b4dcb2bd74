"""``assetjump generate ANALYSIS -o OUT``: a new sequence from an analysis asset."""

from __future__ import annotations

import argparse
import os

HELP = "generate a new sequence (random play, fixed-length loop or steered) from an analysis"


def _blend(text: str) -> int | str:
    return text if text == "auto" else int(text)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from ._options import add_compression_option

    parser.add_argument("analysis", help="analysis asset written by `assetjump analyze`")
    parser.add_argument("-o", "--output", required=True, metavar="OUT",
                        help="sequence: .glb .gltf .usda .usdc .usdz (format by suffix)")
    length = parser.add_mutually_exclusive_group()
    length.add_argument("--frames", type=int, metavar="N", help="random play of N frames")
    length.add_argument("--seconds", type=float, metavar="S", help="random play of S seconds")
    length.add_argument("--loop", type=int, metavar="N",
                        help="a loop of exactly N frames that closes on itself")
    parser.add_argument("--schedule", metavar="CLIP:N,...",
                        help="steer through clips or frame ranges, e.g. walk:200,run:100 "
                             "(its total length unless --frames/--seconds say otherwise)")
    parser.add_argument("--seed", type=int, default=0, help="random seed")
    parser.add_argument("--start", help="first frame (number) or clip name")
    parser.add_argument("--blend", type=_blend, default=3, metavar="N|auto",
                        help="blend frames at every jump (0: cut; auto: from the distance)")
    parser.add_argument("--blend-mode", choices=("crossfade", "freeze"), default="crossfade",
                        help="crossfade the two advancing streams, or the paper's freeze")
    parser.add_argument("--max-blend", type=int, default=10, help="upper clamp of auto blends")
    parser.add_argument("--history", type=int,
                        help="recent frames that are not jump targets (default: the analysis')")
    parser.add_argument("--rng", choices=("portable", "numpy"), default="portable",
                        help="portable PCG32 (same walk in JavaScript) or numpy's generator")
    parser.add_argument("--bake", choices=("weights", "points"), default="weights",
                        help="store blend-shape / morph weights (compact) or baked points")
    add_compression_option(parser, "none", "auto: quantize for .glb")


def run(args: argparse.Namespace) -> int:
    from .. import formats
    from ..formats.gltf.compress import write_options
    from ..synthesis import generate
    from ._main import UsageError, emit
    from ._progress import Progress

    out_name = os.path.basename(args.output)
    if args.frames is None and args.seconds is None and args.loop is None and not args.schedule:
        raise UsageError("give one of --frames, --seconds, --loop or --schedule")
    wopts = write_options(args.output, args.compression, strict=True)  # before the work
    bar = Progress(args)
    try:
        bar("read analysis", 0, 3)
        an = formats.read_analysis(args.analysis)
        start: int | str | None = args.start
        if isinstance(start, str) and start.lstrip("-").isdigit():
            start = int(start)
        bar("generate", 1, 3)
        seq = generate(an, n_frames=args.frames, seconds=args.seconds, loop_length=args.loop,
                       schedule=args.schedule, seed=args.seed, start=start, blend=args.blend,
                       blend_mode=args.blend_mode, history=args.history, rng=args.rng,
                       max_blend=args.max_blend)
        bar(f"write {out_name}", 2, 3)
        out = formats.write(seq, args.output, bake=args.bake, **wopts)
    finally:
        bar.close()
    blends = int((seq.source_frames < 0).sum())
    report = {"analysis": args.analysis, "output": str(out), "bytes": out.stat().st_size,
              "frames": seq.n_frames, "seconds": seq.n_frames / seq.frame_rate,
              "jumps": int(seq.transitions.shape[0]), "blend_frames": blends,
              "is_loop": bool(seq.is_loop), "seed": seq.seed, "bake": args.bake,
              "options": dict(seq.options)}
    text = (f"{out}: {seq.n_frames} frames ({seq.n_frames / seq.frame_rate:.1f} s), "
            f"{report['jumps']} jumps, {blends} blend frames"
            f"{', loops' if seq.is_loop else ''}, seed {seq.seed}")
    emit(args, report, text)
    return 0

"""``assetjump inspect FILE``: frames, points, faces, time range, clips, bounds."""

from __future__ import annotations

import argparse
from typing import Any

HELP = "summarise the animation in FILE (any readable format)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from ._options import add_root_option

    parser.add_argument("file", help="animation file (USD, glTF, npz, or a plugin format)")
    parser.add_argument("--mesh", help="mesh prim path / mesh or node name or index")
    add_root_option(parser)
    parser.add_argument("--clip", action="append", help="clip(s) to read (repeatable)")
    parser.add_argument("--format", help="format name, overriding the suffix")


def reader_options(args: argparse.Namespace) -> dict[str, Any]:
    """Reader keyword options shared by subcommands that read animations."""
    opts: dict[str, Any] = {}
    if getattr(args, "mesh", None):
        opts["mesh"] = args.mesh
    if getattr(args, "root", None):
        opts["root"] = args.root
    if getattr(args, "clip", None):
        opts["clip"] = args.clip
    return opts


def run(args: argparse.Namespace) -> int:
    from .. import formats
    from ._main import emit

    anim = formats.read(args.file, format=args.format, **reader_options(args))
    lo, hi = anim.bounds()
    report = {
        "file": args.file,
        "name": anim.name,
        "frames": anim.n_frames,
        "points": anim.n_points,
        "faces": anim.n_faces,
        "frame_rate": anim.frame_rate,
        "time_range": [float(anim.times[0]), float(anim.times[-1])],
        "has_normals": anim.normals is not None,
        "clips": [c.to_json() for c in anim.clips],
        "bounds": {"min": lo.tolist(), "max": hi.tolist()},
        "metadata": {k: v for k, v in anim.metadata.items()},
    }
    clips = ", ".join(f"{c.name}[{c.start}:{c.stop}]" for c in anim.clips) or "-"
    text = (
        f"{args.file}: {anim.name}\n"
        f"  frames {anim.n_frames} at {anim.frame_rate:g} fps "
        f"(t = {anim.times[0]:.4g}..{anim.times[-1]:.4g} s)\n"
        f"  points {anim.n_points}, faces {anim.n_faces}, normals "
        f"{'yes' if anim.normals is not None else 'no'}\n"
        f"  clips  {clips}\n"
        f"  bounds {', '.join(f'{v:.4g}' for v in lo)} .. {', '.join(f'{v:.4g}' for v in hi)}"
    )
    emit(args, report, text)
    return 0

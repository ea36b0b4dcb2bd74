"""``assetjump thumbnails FILE -o SHEET.png``: a contact sheet of any readable animation.

FILE may be a plain animation, an analysis asset (its weights animation reproduces the
input) or a generated sequence asset (cells are then labelled with the source frame each
output frame shows, as recorded in the asset).
"""

from __future__ import annotations

import argparse
from typing import Any

HELP = "render a labelled contact sheet of FILE (animation, analysis asset or sequence)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from ._options import add_root_option

    parser.add_argument("file", help="animation, analysis or sequence asset")
    parser.add_argument("-o", "--output", required=True,
                        help="output image (.png, .jpg, .exr, .tif)")
    parser.add_argument("--count", type=int, default=16, help="evenly spaced frames to show")
    parser.add_argument("--size", type=int, default=256, help="cell size in pixels")
    parser.add_argument("--columns", type=int, help="grid columns (default: about square)")
    parser.add_argument("--frames", help="explicit frames, e.g. 0,10,20 or 0-30:5")
    parser.add_argument("--wireframe", action="store_true", help="overlay polygon edges")
    parser.add_argument("--supersample", type=int, default=2, help="samples per pixel axis")
    parser.add_argument("--azimuth", type=float, default=30.0, help="camera azimuth, degrees")
    parser.add_argument("--elevation", type=float, default=20.0,
                        help="camera elevation, degrees")
    parser.add_argument("--mesh", help="mesh prim path / mesh or node name or index")
    add_root_option(parser)
    parser.add_argument("--clip", action="append", help="clip(s) to read (repeatable)")
    parser.add_argument("--format", help="format name, overriding the suffix")


def parse_frames(text: str) -> list[int]:
    """``"0,10,20"`` or ranges ``"0-30:5"`` (inclusive end, optional step) into frames."""
    from ._main import UsageError

    frames: list[int] = []
    for part in text.split(","):
        part = part.strip()
        if not part:
            continue
        try:
            if "-" in part:
                span, _, step = part.partition(":")
                a, b = span.split("-", 1)
                frames.extend(range(int(a), int(b) + 1, int(step or 1)))
            else:
                frames.append(int(part))
        except ValueError:
            raise UsageError(f"--frames: cannot parse {part!r} (use 0,10,20 or 0-30:5)") from None
    if not frames:
        raise UsageError("--frames: no frames given")
    return frames


def _load(args: argparse.Namespace) -> tuple[Any, dict[str, Any]]:
    """The object to render and extra sheet options (recorded source frames)."""
    from .. import formats
    from ..errors import ReadError
    from .inspect import reader_options
    from .plot import read_sequence_record

    try:
        anim = formats.read(args.file, format=args.format, **reader_options(args))
    except ReadError:
        # e.g. an .npz analysis archive holds no plain animation
        try:
            return formats.read_analysis(args.file, format=args.format), {}
        except ReadError:
            pass
        raise
    extra: dict[str, Any] = {}
    try:
        rec = read_sequence_record(args.file)
    except (ReadError, ImportError, OSError):
        rec = None
    if rec is not None and rec["source_frames"].shape == (anim.n_frames,):
        extra["source_frames"] = rec["source_frames"]
    return anim, extra


def run(args: argparse.Namespace) -> int:
    from .._fileio import check_not_input
    from ..render import contact_sheet, read_provenance
    from ._main import UsageError, emit

    if args.count < 1:
        raise UsageError("--count must be >= 1")
    if not 16 <= args.size <= 4096:
        raise UsageError("--size must lie in 16..4096")
    if args.columns is not None and args.columns < 1:
        raise UsageError("--columns must be >= 1")
    check_not_input(args.output, args.file)
    frames = parse_frames(args.frames) if args.frames else None
    obj, extra = _load(args)
    out = contact_sheet(obj, args.output, count=args.count, size=args.size, frames=frames,
                        columns=args.columns, wireframe=args.wireframe,
                        supersample=args.supersample, azimuth=args.azimuth,
                        elevation=args.elevation, **extra)
    prov = read_provenance(out)
    report = {"file": args.file, "output": str(out), "kind": prov.get("kind"),
              "frames": prov.get("frames"), "source_frames": prov.get("source_frames"),
              "size": args.size, "columns": prov.get("columns")}
    emit(args, report, f"wrote {out} ({len(prov.get('frames', []))} frames of {args.file})")
    return 0

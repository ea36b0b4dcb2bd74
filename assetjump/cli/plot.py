"""``assetjump plot ANALYSIS -o FIG.png [--sequence SEQ]``: the paper's Figures 2 and 3.

Without ``--sequence``: the jump-map figure of the analysis (D, P*, the final jump map,
the E(c)/E*(c) curves). With ``--sequence SEQ`` (a sequence asset written by
``assetjump generate``, glTF or USD): the used-frame plot of that sequence. With
``--generate N``: the used-frame plot of a sequence of N frames generated on the spot.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import numpy as np

HELP = "draw the jump-map figure of ANALYSIS, or the used-frame plot of a sequence"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("analysis", help="analysis asset (USD, glTF or .npz)")
    parser.add_argument("-o", "--output", required=True,
                        help="output image (.png, .jpg, .exr, .tif)")
    parser.add_argument("--sequence", metavar="SEQ",
                        help="generated sequence asset: plot its used frames instead")
    parser.add_argument("--generate", type=int, metavar="N",
                        help="plot the used frames of N frames of random play generated now")
    parser.add_argument("--seed", type=int, default=0, help="seed for --generate")
    parser.add_argument("--format", help="format name of ANALYSIS, overriding the suffix")


def read_sequence_record(path: str | Path) -> dict[str, Any]:
    """Source frames, transitions and flags recorded in a sequence asset.

    Reads the ``node.extras.assetjump`` block of a glTF/GLB (kind "sequence") or the
    ``assetjump:sequence:*`` attributes of a USD root prim, as the format writers store
    them.

    Returns
    -------
    dict
        ``source_frames`` int64 (n,), ``transitions`` TRANSITION_DTYPE (k,), ``seed``,
        ``is_loop``, ``frame_rate``, ``name``.

    Raises
    ------
    ReadError
        When the file holds no recorded sequence.
    """
    from ..errors import ReadError
    from ..synthesis.sequence import TRANSITION_DTYPE

    p = Path(path)
    if not p.is_file():
        raise ReadError("no such file", p)
    suffix = p.suffix.lower()
    fields: dict[str, Any]
    if suffix in (".gltf", ".glb"):
        block = _gltf_sequence_block(p)
        tr = block.get("transitions") or {}
        fields = {
            "source_frames": block.get("sourceFrames"),
            "from": tr.get("from", []), "to": tr.get("to", []), "start": tr.get("start", []),
            "blend": tr.get("blend", []), "cost": tr.get("cost", []),
            "seed": block.get("seed"), "is_loop": bool(block.get("isLoop", False)),
            "frame_rate": float(block.get("frameRate", 30.0)),
            "name": str((block.get("analysis") or {}).get("name", p.stem)),
        }
    elif suffix in (".usd", ".usda", ".usdc", ".usdz"):
        fields = _usd_sequence_attrs(p)
    else:
        raise ReadError("sequence records are read from glTF or USD sequence assets", p)
    if fields.get("source_frames") is None:
        raise ReadError("no recorded sequence (source frames) in this file", p)
    try:
        src = np.asarray(fields["source_frames"], np.int64).reshape(-1)
        n = len(fields["from"])
        trans = np.zeros(n, TRANSITION_DTYPE)
        for key in ("from", "to", "start", "blend", "cost"):
            values = np.asarray(fields[key]).reshape(-1)
            if values.size != n:
                raise ValueError(f"transition field {key!r} has {values.size} entries, "
                                 f"expected {n}")
            trans[key] = values
    except (TypeError, ValueError) as exc:
        raise ReadError(f"corrupt sequence record ({exc})", p) from None
    return {"source_frames": src, "transitions": trans, "seed": fields.get("seed"),
            "is_loop": bool(fields.get("is_loop")), "frame_rate": fields.get("frame_rate"),
            "name": fields.get("name", p.stem)}


def _gltf_sequence_block(path: Path) -> dict[str, Any]:
    import struct

    from ..errors import ReadError

    data = path.read_bytes()
    try:
        if data[:4] == b"glTF":
            length = struct.unpack_from("<I", data, 12)[0]
            if data[16:20] != b"JSON":
                raise ValueError("first GLB chunk is not JSON")
            doc = json.loads(data[20:20 + length].decode("utf-8"))
        else:
            doc = json.loads(data.decode("utf-8"))
    except (ValueError, UnicodeDecodeError, struct.error) as exc:
        raise ReadError(f"not a readable glTF ({exc})", path) from None
    for node in doc.get("nodes", []) if isinstance(doc, dict) else []:
        block = (node.get("extras") or {}).get("assetjump") if isinstance(node, dict) else None
        if isinstance(block, dict) and block.get("kind") == "sequence":
            return block
    raise ReadError("no node with an assetjump sequence in extras.assetjump", path)


def _usd_sequence_attrs(path: Path) -> dict[str, Any]:
    from pxr import Usd

    from ..errors import ReadError

    stage = Usd.Stage.Open(str(path))
    if stage is None:
        raise ReadError("not a readable USD stage", path)
    for prim in stage.GetPseudoRoot().GetChildren():
        kind = prim.GetAttribute("assetjump:kind")
        if not kind or kind.Get() != "sequence":
            continue

        def get(name: str, default: Any = None, prim: Any = prim) -> Any:
            attr = prim.GetAttribute(f"assetjump:sequence:{name}")
            value = attr.Get() if attr else None
            return default if value is None else value

        name_attr = prim.GetAttribute("assetjump:name")
        return {
            "source_frames": None if get("sourceFrames") is None else list(get("sourceFrames")),
            "from": list(get("transitionFrom", [])), "to": list(get("transitionTo", [])),
            "start": list(get("transitionStart", [])), "blend": list(get("transitionBlend", [])),
            "cost": list(get("transitionCost", [])), "seed": get("seed"),
            "is_loop": bool(get("isLoop", False)), "frame_rate": float(get("frameRate", 30.0)),
            "name": str(name_attr.Get()) if name_attr and name_attr.Get() else path.stem,
        }
    raise ReadError("no root prim with assetjump:kind = 'sequence'", path)


def run(args: argparse.Namespace) -> int:
    from .. import formats
    from .._fileio import check_not_input
    from ..render.figures import jump_map_figure, plot_used_frames, used_frames_figure
    from ._main import UsageError, emit

    if args.sequence and args.generate is not None:
        raise UsageError("--sequence and --generate are exclusive")
    check_not_input(args.output, args.analysis, args.sequence)
    analysis = formats.read_analysis(args.analysis, format=args.format)
    report: dict[str, Any] = {"analysis": args.analysis, "output": args.output}
    if args.sequence:
        rec = read_sequence_record(args.sequence)
        if rec["source_frames"].size and rec["source_frames"].max() >= analysis.n_frames:
            from ..errors import ReadError

            raise ReadError(f"sequence uses frame {int(rec['source_frames'].max())} but the "
                            f"analysis has {analysis.n_frames} frames", args.sequence)
        out = plot_used_frames(rec["source_frames"], rec["transitions"], args.output,
                               n_source=analysis.n_frames, clips=analysis.clip_ranges(),
                               name=analysis.name, seed=rec["seed"], is_loop=rec["is_loop"],
                               source=str(args.sequence))
        report.update(figure="used_frames", sequence=args.sequence,
                      frames=int(rec["source_frames"].size),
                      jumps=int(rec["transitions"].size))
    elif args.generate is not None:
        if args.generate < 1:
            raise UsageError("--generate needs a positive frame count")
        from ..synthesis import generate

        seq = generate(analysis, n_frames=int(args.generate), seed=int(args.seed))
        out = used_frames_figure(seq, args.output)
        report.update(figure="used_frames", frames=seq.n_frames, jumps=len(seq.transitions),
                      seed=seq.seed)
    else:
        out = jump_map_figure(analysis, args.output)
        report.update(figure="jump_map", frames=analysis.n_frames)
    emit(args, report, f"wrote {out} ({report['figure']} figure)")
    return 0

"""Motion quality of random play and steering on every shared real asset, each of its clips
and the synthetic failure cases of :mod:`assetjump.testing` (issue 19).

Run by hand: ``python3 benchmarks/quality.py [--json OUT.json] [--only NAME] [--no-clips]``.

For each input: ``aj.analyze`` with default options, then
:func:`assetjump.synthesis.quality.quality_report` with default walk options (random play of
10x the input length, seed 0; with two or more clips one steering probe per ordered clip
pair). Printed per input: frames, clips, the report's lines (targets marked ok / FAIL, every
target not met named) and the time of the quality probe. The last line counts inputs that
meet every target. Real assets come from ``../shared/data`` (one mesh per asset, as
``aj.read`` reads today); a file that does not read or analyse is listed with the reason.
The probe's time budget (600 frames, 14 clips, 2 s) is measured in
``benchmarks/synthesis.py``.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
import time
import warnings
from pathlib import Path
from typing import Any

import assetjump as aj
from assetjump.errors import AssetJumpError
from assetjump.synthesis.quality import quality_report, quality_text
from assetjump.testing import quality_cases

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"
#: shared real assets with animation (compressed variants hold the same motion)
REAL = (
    "gltf/AnimatedMorphCube/AnimatedMorphCube.gltf",
    "gltf/AnimatedMorphSphere/AnimatedMorphSphere.gltf",
    "gltf/SimpleMorph/SimpleMorph.gltf",
    "gltf/MorphStressTest/MorphStressTest.gltf",
    "gltf/Fox/Fox.glb",
    "gltf/RiggedSimple/RiggedSimple.glb",
    "gltf/RiggedFigure/RiggedFigure.glb",
    "gltf/BoxAnimated/BoxAnimated.glb",
    "gltf/CesiumMilkTruck/CesiumMilkTruck.glb",
    "gltf/InterpolationTest/InterpolationTest.glb",
    "gltf/Punk/Punk.glb",
    "gltf/Matt/Characters_Matt_SingleWeapon.glb",
    "usd/RiggedSimple.usdz",
    "usd/RiggedFigure.usdz",
    "usd/InterpolationTest.usdz",
    "usd/openusd/lbs.usda",
    "usd/openusd/blendshapesWithNormals.usda",
    "usd/openusd/blendshapes.usda",
)


def inputs(clips: bool):
    """(label, thunk returning an Animation) for every case."""
    for name, make in quality_cases().items():
        yield f"synthetic {name}", make
    for rel in REAL:
        path = DATA / rel
        if not path.is_file():
            yield rel, FileNotFoundError(f"{path} missing (needs ../shared/data)")
            continue
        if not clips:
            yield rel, (lambda p=path: aj.read(p))
            continue
        try:  # one read gives the whole asset and its clip names
            whole = aj.read(path)
        except AssetJumpError as exc:
            yield rel, exc
            continue
        yield rel, (lambda a=whole: a)
        names = [c.name for c in whole.clips]
        if len(names) > 1:
            for c in names:
                yield f"{rel} [{c}]", (lambda p=path, c=c: aj.read(p, clip=c))


def run_one(label: str, make: Any) -> dict[str, Any]:
    if isinstance(make, Exception):
        return {"input": label, "skipped": str(make)}
    try:
        anim = make()
        t0 = time.perf_counter()
        an = aj.analyze(anim)
        t1 = time.perf_counter()
        rep = quality_report(an)
        t2 = time.perf_counter()
    except AssetJumpError as exc:
        return {"input": label, "skipped": str(exc).splitlines()[0]}
    return {"input": label, "frames": an.n_frames, "points": an.n_points,
            "clips": len(an.clip_ranges()), "analyze_s": t1 - t0, "quality_s": t2 - t1,
            "report": rep}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", type=Path, help="write every report here")
    ap.add_argument("--only", help="inputs whose label contains this")
    ap.add_argument("--no-clips", action="store_true", help="skip the per-clip inputs")
    args = ap.parse_args(argv)
    logging.disable(logging.WARNING)
    warnings.simplefilter("ignore")
    results = []
    for label, make in inputs(not args.no_clips):
        if args.only and args.only not in label:
            continue
        res = run_one(label, make)
        results.append(res)
        if "skipped" in res:
            print(f"{label}: not measured: {res['skipped']}")
            continue
        print(f"{label}: {res['frames']} frames x {res['points']} points, {res['clips']} "
              f"clip(s); probe {res['quality_s']:.2f} s")
        print(quality_text(res["report"]))
        sys.stdout.flush()
    done = [r for r in results if "report" in r]
    ok = sum(r["report"]["ok"] for r in done)
    print(f"\n{ok}/{len(done)} inputs meet every target; "
          f"{len(results) - len(done)} not measured")
    if args.json:
        args.json.write_text(json.dumps(results, indent=1, default=float))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

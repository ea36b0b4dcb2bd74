"""Scaling benchmark: assets per minute of `batch` with 1 and 2 workers (ratio = scaling).

Run by hand (not in CI): ``python3 benchmarks/scale.py [--assets 8] [--dask]``.
Prints one table; the 2-worker rate divided by the 1-worker rate shows how well the batch
uses this 2-core machine. Peak memory of chunked (out-of-core) analysis is measured by
``benchmarks/scale_memory.py`` when present.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import assetjump as aj
from assetjump.batch import batch
from assetjump.testing import wave

OPTIONS = {"analysis_formats": ["usdc"], "sequence_format": "glb",
           "sequences": [{"name": "long", "seconds": 10.0}],
           "contact_sheet": {"count": 4, "size": 96}, "figure": False}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--assets", type=int, default=8)
    ap.add_argument("--frames", type=int, default=120)
    ap.add_argument("--points", type=int, default=4000)
    ap.add_argument("--dask", action="store_true", help="Dask LocalCluster instead of a pool")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        src = Path(tmp) / "in"
        src.mkdir()
        for i in range(args.assets):
            aj.write(wave(args.frames, args.points, seed=i), src / f"asset{i:03d}.npz")
        rows = []
        for workers in (1, 2):
            out = Path(tmp) / f"out{workers}"
            t0 = time.perf_counter()
            s = batch([src], out, OPTIONS, workers=workers, use_dask=args.dask)
            dt = time.perf_counter() - t0
            assert not s.failed, s.failed
            rows.append((workers, s.backend, dt, 60.0 * args.assets / dt))
    base = rows[0][3]
    print(f"{args.assets} assets of {args.frames} frames x {args.points} points")
    print(f"{'workers':>7} {'backend':>13} {'seconds':>8} {'assets/min':>10} {'ratio':>6}")
    for workers, backend, dt, rate in rows:
        print(f"{workers:>7} {backend:>13} {dt:8.2f} {rate:10.1f} {rate / base:6.2f}")


if __name__ == "__main__":
    main()

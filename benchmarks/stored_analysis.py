"""Benchmark: the first ``generate`` after ``read_analysis`` against the first on the analysis
in memory (ratios in the same process).

Run by hand (not by pytest)::

    python3 benchmarks/stored_analysis.py            # 600, 4,000 and 12,000 frames
    python3 benchmarks/stored_analysis.py --frames 600

Target (issue 20, item 2): within 1.3x for glb, usdc, usda, usdz and npz at 600, 4,000 and
12,000 frames, with the same path per seed. The analysis stores its transition costs, so a
read analysis has nothing left to recompute; reading itself is timed apart. Each "first"
generate runs on a fresh analysis object (read again, or analysed again for the in-memory
side), the minimum of ``--repeats`` runs; wall time and CPU time (``time.process_time``,
all threads: the steadier one on a shared machine) are both shown.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

FORMATS = ("glb", "usdc", "usda", "usdz", "npz")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, nargs="*", default=[600, 4000, 12000])
    ap.add_argument("--points", type=int, default=300)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--length", type=int, default=600, help="frames generated")
    args = ap.parse_args()

    import assetjump as aj
    from assetjump.testing import wave

    aj.generate(aj.analyze(wave(60, 40)), n_frames=10, seed=0)  # imports are not the walk
    rows: list[tuple[str, ...]] = []
    for l in args.frames:
        anim = wave(l, args.points, cycles=max(3.3, l / 120))
        t_mem = c_mem = np.inf
        ref = None
        for _ in range(args.repeats):
            an = aj.analyze(anim)  # a fresh object: nothing prepared for it yet
            t0, c0 = time.perf_counter(), time.process_time()
            seq = aj.generate(an, n_frames=args.length, seed=7)
            t_mem = min(t_mem, time.perf_counter() - t0)
            c_mem = min(c_mem, time.process_time() - c0)
            ref = seq.source_frames
        rows.append((str(l), "memory", f"{t_mem:.3f}", f"{c_mem:.3f}", "", "1.00", "1.00", ""))
        with tempfile.TemporaryDirectory() as tmp:
            for fmt in FORMATS:
                path = Path(tmp) / f"a.{fmt}"
                aj.write(an, path)
                t_read, t_gen, c_gen = np.inf, np.inf, np.inf
                same = True
                for _ in range(args.repeats):
                    t0 = time.perf_counter()
                    back = aj.read_analysis(path)
                    t_read = min(t_read, time.perf_counter() - t0)
                    t0, c0 = time.perf_counter(), time.process_time()
                    s2 = aj.generate(back, n_frames=args.length, seed=7)
                    t_gen = min(t_gen, time.perf_counter() - t0)
                    c_gen = min(c_gen, time.process_time() - c0)
                    same &= bool(np.array_equal(s2.source_frames, ref))
                rows.append((str(l), fmt, f"{t_gen:.3f}", f"{c_gen:.3f}", f"{t_read:.3f}",
                             f"{t_gen / t_mem:.2f}", f"{c_gen / c_mem:.2f}",
                             "yes" if same else "NO"))
    head = ("frames", "analysis", "first generate [s]", "CPU [s]", "read [s]",
            "/ memory (<= 1.3)", "CPU / memory", "same path")
    w = [max(len(r[i]) for r in [head, *rows]) for i in range(len(head))]
    print("  ".join(h.ljust(n) for h, n in zip(head, w)))
    print("  ".join("-" * n for n in w))
    for r in rows:
        print("  ".join(v.ljust(n) for v, n in zip(r, w)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

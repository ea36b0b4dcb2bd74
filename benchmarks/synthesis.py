"""Synthesis speed: a 1,000,000-frame path (budget 1 s) and batched reconstruction.

Run by hand: ``python3 benchmarks/synthesis.py [--frames 1000000] [--recon-frames 10000]``.

1. Frame path: ``generate(n_frames=1e6)`` with history 3 and blends (constant 3 and
   "auto", crossfade and freeze, and a steered multi-clip schedule), best of
   ``--repeat``; printed as seconds, ratio to the 1 s budget and speed-up over a plain
   per-frame Python walk measured in the same run (on 100,000 frames, scaled).
   How it gets there: Python runs once per *jump*, not per frame (the length of a run of
   natural successors is one uniform + one bisect into a precomputed survival table, the
   target one uniform + one bisect into the row's cumulative table, blends consume no
   draws); uniforms come from the vectorised PCG32 in blocks; paths, blends and the
   transition table are assembled with vectorised numpy per block. See
   ``assetjump/synthesis/walk.py``.
2. Quality probe (issue 19, budget 2 s): ``quality_report`` of the 600-frame, 14-clip
   ``testing.weak_clips`` analysis (random play of 6,000 frames plus all 182 steering
   pairs), cold (a fresh copy of the analysis each time, so walk and steering tables are
   built inside the timing) and warm (tables cached), best of ``--repeat``.
3. Reconstruction: 10,000 frames of a 20,948-vertex basis with 10 components (the paper's
   AVATAR size) as one float32 product into a preallocated output, against ``np.copyto``
   of an array the size of the output in the same run (the memory-bandwidth bound: a
   copy reads and writes every byte once; the product only writes). Ratio = copy time /
   product time; the target is >= 0.5. Also the whole ``reconstruct()`` call (allocation
   and Animation validation included) and the streaming ``reconstruct_chunks``. Copy and
   product alternate over ``--recon-repeat`` rounds (default 9; the machine is shared, and
   a lone copy varied 5x between runs): the ratio of the best times and the median of the
   per-round ratios are printed. ``--only-reconstruction`` skips 1 and 2.
"""

from __future__ import annotations

import argparse
import time
from bisect import bisect_right
from itertools import accumulate

import numpy as np

import assetjump as aj
from assetjump.synthesis import generate, reconstruct, reconstruct_chunks
from assetjump.synthesis.quality import quality_report
from assetjump.synthesis.reconstruct import points_into
from assetjump.synthesis.walk import base_for
from assetjump.testing import multi_clip, wave, weak_clips

BUDGET = 1.0
QUALITY_BUDGET = 2.0


def best(fn, repeat: int) -> tuple[float, object]:
    times, out = [], None
    for _ in range(repeat):
        t = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t)
    return min(times), out


def naive_walk(an, n: int, m: int = 3, seed: int = 0) -> list[int]:
    """Baseline: one Python iteration per output frame (random.random + bisect per row)."""
    import random

    rnd = random.Random(seed)
    base = base_for(an)
    rows = []
    for f in range(an.n_frames):
        tg, pr, _ = base.row(f)
        rows.append((tg.tolist(), list(accumulate(pr.tolist()))))
    f = int(base.kept_frames()[0])
    path = [f]
    while len(path) < n:
        tg, cum = rows[f]
        hist = path[-m:]
        while True:
            j = tg[min(bisect_right(cum, rnd.random() * cum[-1]), len(tg) - 1)]
            if j == f + 1 or j not in hist or all(t in hist for t in tg):
                break
        path.append(j)
        f = j
    return path


def bench_path(n: int, repeat: int) -> None:
    an = aj.analyze(wave(n_frames=115, n_points=2000, cycles=2.6))
    multi = aj.analyze(multi_clip(n_points=1500))
    generate(an, n_frames=1000)  # build the cached tables outside the timing
    n_base = min(n, 100_000)
    t_naive, _ = best(lambda: naive_walk(an, n_base), 1)
    t_naive *= n / n_base
    print(f"path of {n:,} frames (history 3), best of {repeat}; plain per-frame Python walk "
          f"(no blends): {t_naive:.3f} s (scaled from {n_base:,})")
    cases = [
        ("wave  crossfade blend=3   ", an, {"blend": 3}),
        ("wave  crossfade blend=auto", an, {"blend": "auto"}),
        ("wave  freeze    blend=3   ", an, {"blend": 3, "blend_mode": "freeze"}),
        ("wave  freeze    blend=auto", an, {"blend": "auto", "blend_mode": "freeze"}),
        ("multi crossfade blend=3   ", multi, {"blend": 3}),
        ("multi schedule  blend=3   ", multi,
         {"schedule": [("walk", 200), ("run", 100), ("idle", 100)] * (n // 400 + 1)}),
    ]
    for label, a, kw in cases:
        generate(a, n_frames=1000, **kw)
        t, seq = best(lambda a=a, kw=kw: generate(a, n_frames=n, seed=1, history=3, **kw),
                      repeat)
        jumps = len(seq.transitions)  # type: ignore[attr-defined]
        print(f"  {label}  {t:6.3f} s  ratio to {BUDGET:g} s budget {t / BUDGET:5.2f}  "
              f"speed-up vs per-frame loop {t_naive / t:5.1f}x  ({jumps:,} jumps, "
              f"{n / t / 1e6:.2f} M frames/s)")


def bench_quality(repeat: int) -> None:
    import dataclasses

    an = aj.analyze(weak_clips())
    t_cold, rep = best(lambda: quality_report(dataclasses.replace(an)), repeat)
    quality_report(an)
    t_warm, _ = best(lambda: quality_report(an), repeat)
    s = rep["steering"]  # type: ignore[index]
    print(f"quality probe, {an.n_frames} frames x {len(an.clip_ranges())} clips "
          f"({s['pairs']} steering pairs), best of {repeat}: cold {t_cold:.3f} s (ratio to "
          f"{QUALITY_BUDGET:g} s budget {t_cold / QUALITY_BUDGET:.2f}), warm {t_warm:.3f} s")


def basis_analysis(n_points: int, c: int, l: int = 115):
    """An Analysis with a random orthonormal c-component basis (values do not matter here)."""
    import dataclasses

    from scipy import sparse

    small = aj.analyze(wave(n_frames=l, n_points=400))
    rng = np.random.default_rng(0)
    q, _ = np.linalg.qr(rng.normal(size=(n_points * 3, c)))
    ef = q.T.reshape(c, n_points, 3).astype(np.float32)
    zeros = np.zeros((n_points, 3), np.float32)
    nm = np.zeros((n_points, 3), np.float32)
    nm[:, 2] = 1.0
    return dataclasses.replace(
        small, mean=zeros, eigenframes=ef, weights=rng.normal(size=(l, c)).astype(np.float32),
        eigenvalues=np.ones(c), explained_variance=np.full(c, 1.0 / c), velocity_mean=zeros,
        velocity_eigenframes=ef[:1], velocity_weights=np.zeros((l, 1), np.float32),
        normal_mean=nm, normal_offsets=0.1 * ef, jump_map=sparse.csr_matrix(small.jump_map))


def interleaved(fns, repeat: int) -> list[list[float]]:
    """Wall times of each function over ``repeat`` rounds, the functions alternating
    within a round so that load from other processes hits them alike."""
    times: list[list[float]] = [[] for _ in fns]
    for _ in range(repeat):
        for i, fn in enumerate(fns):
            t = time.perf_counter()
            fn()
            times[i].append(time.perf_counter() - t)
    return times


def _ratio_line(t_copy: list[float], t_prod: list[float]) -> str:
    pair = np.array(t_copy) / np.array(t_prod)
    return (f"ratio copy/product: of the best times {min(t_copy) / min(t_prod):.2f}, median "
            f"of the {pair.size} rounds {np.median(pair):.2f} (rounds {pair.min():.2f}-"
            f"{pair.max():.2f})")


def _copy_and_product(an, w: np.ndarray, repeat: int) -> tuple[list[float], list[float], float]:
    out = np.empty((w.shape[0], an.n_points, 3), np.float32)
    src = np.ones_like(out)
    out.fill(0.0)  # touch the pages so neither timing pays for first faults
    # interleaved rounds: measured on the shared 2-core machine, a copy alone varied 0.17-
    # 0.92 s between runs of one process, so separate best-of-N series compared neighbours
    t_copy, t_prod = interleaved([lambda: np.copyto(out, src),
                                  lambda: points_into(an, w, out)], repeat)
    out = None  # free it before the allocating pair
    # the same pair when both allocate their output (page faults included in both)
    t_copy_a, t_prod_a = interleaved([lambda: src.copy(),
                                      lambda: points_into(an, w, np.empty_like(src))], repeat)
    print(f"  allocating forms: copy {min(t_copy_a):6.3f} s, product {min(t_prod_a):6.3f} s, "
          f"{_ratio_line(t_copy_a, t_prod_a)}")
    return t_copy, t_prod, src.nbytes / 1e9


def bench_reconstruct(n: int, n_points: int, c: int, repeat: int, full: bool) -> None:
    rng = np.random.default_rng(0)
    an = basis_analysis(n_points, c)
    w = rng.normal(size=(n, an.n_components)).astype(np.float32)
    print(f"reconstruction: {n:,} frames x {an.n_points:,} vertices, {an.n_components} "
          f"components (output {n * an.n_points * 12 / 1e9:.2f} GB float32), {repeat} "
          f"interleaved rounds")
    copies, products, gb = _copy_and_product(an, w, repeat)
    t_copy, t_prod = min(copies), min(products)
    print(f"  numpy copy of the output size  {t_copy:6.3f} s  ({2 * gb / t_copy:5.1f} GB/s "
          f"read+write)")
    print(f"  batched product (points)       {t_prod:6.3f} s  ({gb / t_prod:5.1f} GB/s written, "
          f"{n / t_prod:,.0f} frames/s)")
    print(f"  {_ratio_line(copies, products)} (target >= 0.5)")
    seq_w = w[: min(n, 2000)]
    t_chunks, _ = best(lambda: sum(ch.points.shape[0] for ch in
                                   reconstruct_chunks(an, seq_w, chunk=256, normals=True)), 1)
    print(f"  reconstruct_chunks (points+normals, {seq_w.shape[0]} frames)  {t_chunks:6.3f} s "
          f"({seq_w.shape[0] / t_chunks:,.0f} frames/s)")
    if full:
        t_full, _ = best(lambda: reconstruct(an, w, normals=False), 1)
        print(f"  reconstruct() points only, incl. allocation + validation {t_full:6.3f} s")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--frames", type=int, default=1_000_000)
    parser.add_argument("--recon-frames", type=int, default=10_000)
    parser.add_argument("--points", type=int, default=20948)
    parser.add_argument("--components", type=int, default=10)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--recon-repeat", type=int, default=9,
                        help="interleaved copy/product rounds of the reconstruction")
    parser.add_argument("--only-reconstruction", action="store_true")
    parser.add_argument("--full", action="store_true", help="also time reconstruct() itself")
    args = parser.parse_args()
    if args.only_reconstruction:
        bench_reconstruct(args.recon_frames, args.points, args.components, args.recon_repeat,
                          args.full)
        return
    bench_path(args.frames, args.repeat)
    bench_quality(args.repeat)
    bench_reconstruct(args.recon_frames, args.points, args.components, args.recon_repeat,
                      args.full)


if __name__ == "__main__":
    main()

"""Benchmark of the analysis engine; ratios against baselines measured in the same process.

Run by hand (not by pytest)::

    python3 benchmarks/analysis.py            # all cases
    python3 benchmarks/analysis.py --quick    # fewer repeats

Cases (targets from the analysis issue):

* the paper's sizes (AVATAR 115 x 20,948, SKELETON 190 x 12,427; synthetic, normals given):
  ``analyze`` in total within 2x the float64 Gram product of the positions alone, and at
  least 10x faster than a scikit-learn style full-SVD PCA (centre + thin SVD, numpy);
* a 3,000-frame x 2,000-vertex clip analysed in under 5 s;
* the loop table for K = 40, L_max = 200 in under 50 ms;
* peak traced memory under 2x the input arrays plus O(frames^2);
* long clips (``--long``, each in a child process for its peak RSS): 12,000 x 2,000 in
  <= 10 s within 2.5 GB, 30,000 x 2,000 in <= 30 s within 6 GB (points only, normals
  computed), beside the floor of the tall path's Gram pass: the float64 factor of the
  frames relative to the first one, whose products the eigensolver streams.

The "floor" rows time the steps a float64 analysis in numpy/scipy cannot skip beyond the
Gram product, each alone and on the same thread pool as the sweep: reading points and
normals as float64 (eq. 13 cancels terms of 1e15 and needs float64, the normal-fit sums
keep their precision in it), the projection products at BLAS speed, and the first passes
of eq. 13 (differences, squares, per-vertex sums, 1/|v|^2). The rest of eq. 13, the
normal fit and the jump map stages come on top, so ``1 + floors / Gram`` bounds analyze /
Gram from below for such code, whose every step is a separate pass over memory.

Timings are the minimum of several repeats, analyze and its baseline interleaved (the
machine may be shared); the CPU-time ratio (``time.process_time``, all threads) is the
steadier one under load. Run with
``OPENBLAS_NUM_THREADS=1`` to compare single-threaded work.
"""

from __future__ import annotations

import argparse
import threading
import time
import tracemalloc
from collections.abc import Callable
from typing import Any

import numpy as np


def _best(fn: Callable[[], Any], repeats: int, clock: Callable[[], float] = time.perf_counter
          ) -> float:
    best = np.inf
    for _ in range(repeats):
        t = clock()
        fn()
        best = min(best, clock() - t)
    return best


def _gram(x: np.ndarray) -> np.ndarray:
    x64 = x.astype(np.float64)
    return x64 @ x64.T


def _svd_pca(x: np.ndarray) -> np.ndarray:
    x64 = x.astype(np.float64)
    x64 -= x64.mean(axis=0)
    _, _, vt = np.linalg.svd(x64, full_matrices=False)
    return vt


def _peak(fn: Callable[[], Any]) -> int:
    tracemalloc.start()
    tracemalloc.reset_peak()
    fn()
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    return peak


def _floors(anim: Any, c: int, cv: int, repeats: int) -> dict[str, float]:
    """Seconds of the unavoidable steps beside the Gram product (see the module docstring)."""
    from concurrent.futures import ThreadPoolExecutor

    from assetjump._blas import blas_threads, single_threaded
    from assetjump.analysis._sweep import chunk_columns

    l = anim.n_frames
    x = anim.points.reshape(l, -1)
    nrm = anim.normals.reshape(l, -1)
    n3 = x.shape[1]
    b = chunk_columns(l)
    rows = np.random.default_rng(0).standard_normal((c + cv + 2, l))
    local = threading.local()

    def bufs() -> dict[str, np.ndarray]:
        if not hasattr(local, "b"):
            local.b = {k: np.empty((l, b)) for k in ("y", "n", "v", "sq")}
            local.b["vn"] = np.empty((l, b // 3))
        return local.b

    def read(a: int) -> None:
        s = bufs()
        w = min(b, n3 - a)
        np.copyto(s["y"][:, :w], x[:, a : a + w])
        np.copyto(s["n"][:, :w], nrm[:, a : a + w])

    def project(a: int) -> None:
        s = bufs()
        rows @ s["y"]
        rows[: c + 1] @ s["n"]

    def velocity(a: int) -> None:
        s = bufs()
        y, v, sq, vn = s["y"], s["v"], s["sq"], s["vn"]
        np.subtract(y[2:], y[:-2], out=v[1:-1])
        np.multiply(v, v, out=sq)
        np.add(sq[:, 0::3], sq[:, 1::3], out=vn)
        vn += sq[:, 2::3]
        with np.errstate(divide="ignore"):  # per thread: still vertices give inf here
            np.divide(1.0, vn, out=vn)

    out = {}
    starts = range(0, n3, b)
    # as Sweep.run: the thread count is read before BLAS is held to one thread
    threads = blas_threads()
    with single_threaded(), ThreadPoolExecutor(threads) as pool:
        for name, fn in (("read points and normals as float64", read),
                         ("projection products", project),
                         ("eq. 13: differences, squares, 1/|v|^2", velocity)):
            out[name] = _best(lambda fn=fn: list(pool.map(fn, starts)), repeats)
    return out


def _memory_rows(row: Callable[..., None], case: str, anim: Any, peak: int) -> None:
    """Peak traced allocations beside the input (points + normals) and l^2 doubles."""
    inp = anim.points.nbytes + (anim.normals.nbytes if anim.normals is not None else 0)
    l2 = anim.n_frames**2 * 8
    row(case, "peak traced [MB]", f"{peak / 2**20:.0f}",
        f"input {inp / 2**20:.0f} MB, l^2 doubles {l2 / 2**20:.1f} MB")
    row(case, "peak / input", f"{peak / inp:.2f}", "")
    k = max(0.0, (peak - 2 * inp) / l2)
    row(case, "peak - 2 x input, in l^2 doubles", f"{k:.1f}", "O(l^2): a constant")


def _peak_rss_reset() -> None:
    # Linux: "5" resets the high-water mark VmHWM, so the peak is the analysis' alone
    with open("/proc/self/clear_refs", "w") as fh:
        fh.write("5")


def _peak_rss() -> int:
    with open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) * 1024
    return 0


def _long_child(l: int, n: int) -> dict[str, Any]:
    """One long-clip analysis in this (child) process: stage times, peak RSS, the floor."""
    import json
    import logging

    import assetjump as aj
    from assetjump.testing import wave

    anim = wave(l, n, normals=False)
    x = anim.points.reshape(l, -1)
    aj.analyze(wave(300, 50, normals=False))  # imports are not the analysis

    stages: dict[str, float] = {}

    class _Grab(logging.Handler):
        def emit(self, record: logging.LogRecord) -> None:
            msg = record.getMessage()
            if msg.endswith(" s") and ": " in msg:
                name, t = msg.rsplit(": ", 1)
                stages[name] = float(t[:-2])

    for name in ("assetjump.analysis", "assetjump.analysis.eigenframes"):
        lg = logging.getLogger(name)
        lg.setLevel(logging.DEBUG)
        lg.addHandler(_Grab())
    t_floor = np.inf
    for _ in range(2):
        t0 = time.perf_counter()
        f = np.empty(x.shape)
        f[:] = x
        f -= f[0].copy()
        t_floor = min(t_floor, time.perf_counter() - t0)
        del f
    _peak_rss_reset()
    base = _peak_rss()
    t0, c0 = time.perf_counter(), time.process_time()
    an = aj.analyze(anim)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    out = {"wall": wall, "cpu": cpu, "floor": t_floor, "rss": _peak_rss(), "rss_before": base,
           "input": anim.points.nbytes, "c": an.n_components, "cv": an.n_velocity_components,
           "stages": stages}
    print(json.dumps(out))
    return out


def _long_rows(row: Callable[..., None], cases: list[tuple[int, int, float, float]]) -> None:
    import json
    import subprocess
    import sys

    for l, n, t_max, gb_max in cases:
        case = f"clip {l}x{n}"
        run = subprocess.run([sys.executable, __file__, "--long-child", str(l), str(n)],
                             capture_output=True, text=True, check=True)
        r = json.loads(run.stdout.strip().splitlines()[-1])
        row(case, "analyze [s]", f"{r['wall']:.2f}", f"<= {t_max:g}")
        row(case, "analyze CPU time [s]", f"{r['cpu']:.2f}", "")
        row(case, "floor: float64 factor (Gram pass) [s]", f"{r['floor']:.2f}", "")
        row(case, "analyze / floor", f"{r['wall'] / r['floor']:.1f}", "")
        for name in ("gram pass", "position eigenpairs", "velocity gram",
                     "velocity eigenpairs", "sweep", "jump map (sparse candidates)",
                     "loop table"):
            if name in r["stages"]:
                row(case, f"stage: {name} [s]", f"{r['stages'][name]:.2f}", "")
        row(case, "peak RSS [GB]", f"{r['rss'] / 1e9:.2f}",
            f"<= {gb_max:g} (input {r['input'] / 1e9:.2f} GB resident before)")
        row(case, "components c, c*", f"{r['c']}, {r['cv']}", "")


def main() -> int:
    import sys

    if len(sys.argv) == 4 and sys.argv[1] == "--long-child":
        _long_child(int(sys.argv[2]), int(sys.argv[3]))
        return 0
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="one repeat per timing")
    ap.add_argument("--long", action="store_true",
                    help="only the long clips (12,000 and 30,000 frames x 2,000 points)")
    args = ap.parse_args()
    reps = 1 if args.quick else 3

    import assetjump as aj
    from assetjump.analysis import jumpmap, loops
    from assetjump.analysis._segments import Segments
    from assetjump.testing import paper_avatar, paper_skeleton, wave

    rows: list[tuple[str, str, str, str]] = []

    def row(case: str, what: str, value: str, target: str) -> None:
        rows.append((case, what, value, target))

    if args.long:
        _long_rows(row, [(12_000, 2_000, 10, 2.5), (30_000, 2_000, 30, 6)])
        _print(rows)
        return 0

    for anim in (paper_avatar(), paper_skeleton()):
        x = anim.points.reshape(anim.n_frames, -1)
        an = aj.analyze(anim)  # warm up imports and caches
        # interleaved, so a change in machine load hits both sides alike
        t_an, t_gram = np.inf, np.inf
        for _ in range(reps):
            t_gram = min(t_gram, _best(lambda x=x: _gram(x), 1))
            t_an = min(t_an, _best(lambda a=anim: aj.analyze(a), 1))
        t_svd = _best(lambda x=x: _svd_pca(x), 1 if args.quick else 2)
        case = f"{anim.name} {anim.n_frames}x{anim.n_points}"
        row(case, "analyze [s]", f"{t_an:.3f}", "")
        row(case, "float64 Gram [s]", f"{t_gram:.3f}", "")
        row(case, "full SVD PCA [s]", f"{t_svd:.3f}", "")
        row(case, "analyze / Gram", f"{t_an / t_gram:.2f}", "<= 2")
        row(case, "SVD / analyze", f"{t_svd / t_an:.1f}", ">= 10")
        # CPU seconds (all threads) are steadier than wall time on a shared machine
        c_an, c_gram = np.inf, np.inf
        for _ in range(reps):
            c_gram = min(c_gram, _best(lambda x=x: _gram(x), 1, time.process_time))
            c_an = min(c_an, _best(lambda a=anim: aj.analyze(a), 1, time.process_time))
        row(case, "analyze / Gram, CPU time", f"{c_an / c_gram:.2f}", "<= 2")
        floors = _floors(anim, an.n_components, an.n_velocity_components, reps)
        for name, t in floors.items():
            row(case, f"floor: {name} [s]", f"{t:.3f}", "")
        row(case, "floor: 1 + floors / Gram", f"{1 + sum(floors.values()) / t_gram:.2f}",
            "lower bound of analyze / Gram in numpy")
        _memory_rows(row, case, anim, _peak(lambda a=anim: aj.analyze(a)))

    big = wave(3000, 2000, normals=True)
    aj.analyze(wave(300, 200))
    t_big = _best(lambda: aj.analyze(big), 1)
    row("clip 3000x2000", "analyze [s]", f"{t_big:.2f}", "< 5")
    t_g = _best(lambda: _gram(big.points.reshape(3000, -1)), 1)
    row("clip 3000x2000", "Gram [s]", f"{t_g:.2f}", "")
    _memory_rows(row, "clip 3000x2000", big, _peak(lambda: aj.analyze(big)))

    # loop table, K = 40, L_max = 200: a real jump map and a dense random candidate set
    an = aj.analyze(wave(600, 300, cycles=20.0))
    costs = jumpmap.transition_costs(an)
    seg = Segments.from_clips(an.n_frames, an.clips)
    opts = loops.LoopOptions(loop_candidates=40, max_loop_length=200)
    t_lt = _best(lambda: loops.loop_table(an.jump_map, costs, seg, opts), reps)
    lt, _ = loops.loop_table(an.jump_map, costs, seg, opts)
    row("loop table wave 600", "K=40, L_max=200 [ms]", f"{1000 * t_lt:.1f}", "< 50")
    row("loop table wave 600", "lengths found", f"{len(lt)} / 199", "")
    rng = np.random.default_rng(0)
    d = rng.integers(0, 500, 40)
    s = d + rng.integers(1, 120, 40)
    cands = np.stack([s, d, rng.exponential(1.0, 40)], axis=1).astype(np.float64)

    def dp_and_schedule() -> int:
        table = loops.solve(cands, 200)
        for _, idx in table.values():
            loops.schedule(cands[idx, :2].astype(np.int64))
        return len(table)

    t_dp = _best(dp_and_schedule, reps)
    row("loop table random", "K=40, L_max=200 DP+schedule [ms]", f"{1000 * t_dp:.1f}", "< 50")
    row("loop table random", "lengths found", f"{dp_and_schedule()} / 199", "")

    _print(rows)
    return 0


def _print(rows: list[tuple[str, str, str, str]]) -> None:
    w = [max(len(r[i]) for r in rows) for i in range(4)]
    head = ("case", "measure", "value", "target")
    w = [max(a, len(b)) for a, b in zip(w, head)]
    print("  ".join(h.ljust(n) for h, n in zip(head, w)))
    print("  ".join("-" * n for n in w))
    for r in rows:
        print("  ".join(v.ljust(n) for v, n in zip(r, w)))


if __name__ == "__main__":
    raise SystemExit(main())

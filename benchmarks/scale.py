"""Scaling benchmark: assets per minute of `batch` with 1 and 2 workers (ratio = scaling).

Run by hand (not in CI): ``python3 benchmarks/scale.py [--assets 8] [--dask]``.
Prints one table; the 2-worker rate divided by the 1-worker rate shows how well the batch
uses this 2-core machine.

``--memory`` adds the out-of-core measurement: a synthetic ``--memory-frames`` x
``--memory-points`` animation (default 2,000 x 200,000, 4.8 GB of float32) is written
chunk-wise to a ``.npy`` file in ``--memory-dir`` (default the system temp dir; deleted
afterwards), memory-mapped, and analysed with ``aj.analyze(anim, chunk_size=...)`` in a
child process. Printed: the data size, the child's peak anonymous memory (sampled
``RssAnon``: allocations, not the page cache behind the memmap), its peak heap by
tracemalloc, its ``ru_maxrss`` (which also counts resident pages of the mapped file), and
each as a ratio to the data size. ``--no-batch`` skips the batch table.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np

import assetjump as aj
from assetjump.batch import batch
from assetjump.testing import wave

OPTIONS = {"analysis_formats": ["usdc"], "sequence_format": "glb",
           "sequences": [{"name": "long", "seconds": 10.0}],
           "contact_sheet": {"count": 4, "size": 96}, "figure": False}


def _write_synthetic(path: Path, n_frames: int, n_points: int) -> aj.Animation:
    """A travelling-wave sheet with a few independent modes, written 20 frames at a time."""
    from assetjump.analysis._chunked import write_npy
    from assetjump.testing import grid_topology

    rest, counts, indices = grid_topology(n_points)
    x, y = rest[:, 0].astype(np.float64), rest[:, 1].astype(np.float64)

    def blocks() -> Iterator[np.ndarray]:
        for f0 in range(0, n_frames, 20):
            t = np.arange(f0, min(n_frames, f0 + 20), dtype=np.float64)[:, None]
            blk = np.repeat(rest[None], t.shape[0], 0)
            z = (0.10 * np.sin(2 * np.pi * 1.5 * x[None] - 0.2 * t)
                 + 0.04 * np.sin(2 * np.pi * 2.5 * y[None] + 0.07 * t) * np.cos(0.013 * t)
                 + 0.02 * np.cos(2 * np.pi * (x + y)[None] - 0.05 * t))
            blk[..., 2] = z.astype(np.float32)
            blk[..., 0] += (0.01 * np.sin(0.11 * t)).astype(np.float32)
            yield blk

    pts = write_npy(blocks(), path, n_frames, n_points)
    return aj.Animation(pts, counts, indices, name="ooc")


def _child(path: str, chunk_size: int, normals: str) -> None:
    """Analyse the memmapped animation; print peaks as JSON (runs in a fresh process)."""
    import resource
    import threading
    import tracemalloc

    from assetjump.testing import grid_topology

    pts = np.load(path, mmap_mode="r")
    _, counts, indices = grid_topology(pts.shape[1])
    anim = aj.Animation(pts, counts, indices, name="ooc")
    assert np.shares_memory(anim.points, pts)
    aj.analyze(wave(20, 40), chunk_size=7)  # imports are not data
    peak = [0]
    stop = threading.Event()

    def sample() -> None:
        while not stop.is_set():
            with open("/proc/self/status") as fh:
                for line in fh:
                    if line.startswith("RssAnon:"):
                        peak[0] = max(peak[0], int(line.split()[1]) * 1024)
            stop.wait(0.05)

    th = threading.Thread(target=sample, daemon=True)
    th.start()
    time.sleep(0.2)
    before = peak[0]
    tracemalloc.start()
    t0 = time.perf_counter()
    an = aj.analyze(anim, chunk_size=chunk_size, normals=normals)
    dt = time.perf_counter() - t0
    heap = tracemalloc.get_traced_memory()[1]
    stop.set()
    th.join()
    print(json.dumps({"seconds": dt, "anon_peak": peak[0], "anon_before": before,
                      "heap_peak": heap,
                      "maxrss": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024,
                      "c": an.n_components, "c_star": an.n_velocity_components,
                      "E": an.errors["E"], "nnz": int(an.jump_map.nnz)}))


def memory(n_frames: int, n_points: int, chunk_size: int, where: str | None,
           normals: str) -> None:
    with tempfile.TemporaryDirectory(dir=where) as tmp:
        path = Path(tmp) / "ooc.npy"
        t0 = time.perf_counter()
        _write_synthetic(path, n_frames, n_points)
        t_write = time.perf_counter() - t0
        raw = n_frames * n_points * 12
        res = subprocess.run(
            [sys.executable, __file__, "--_child", str(path), "--chunk-size", str(chunk_size),
             "--normals", normals],
            capture_output=True, text=True, check=False, env=dict(os.environ))
        if res.returncode != 0:
            raise SystemExit(f"out-of-core child failed:\n{res.stderr}")
        out = json.loads(res.stdout.strip().splitlines()[-1])
    # the file is gone with the temporary directory
    print(f"out-of-core analysis: {n_frames} frames x {n_points} points on disk "
          f"({raw / 1e9:.2f} GB, written in {t_write:.0f} s), chunk_size={chunk_size}, "
          f"normals={normals}, c={out['c']}, c*={out['c_star']}, {out['seconds']:.0f} s")
    print(f"{'measure':>24} {'MB':>9} {'/ data':>7}")
    out["anon_growth"] = out["anon_peak"] - out["anon_before"]
    for name, key in (("RssAnon before analyze", "anon_before"), ("peak RssAnon", "anon_peak"),
                      ("peak RssAnon - before", "anon_growth"),
                      ("peak heap (tracemalloc)", "heap_peak"),
                      ("ru_maxrss (+file pages)", "maxrss")):
        print(f"{name:>24} {out[key] / 1e6:9.0f} {out[key] / raw:7.3f}")
    l2 = 8 * n_frames**2
    print(f"(one l x l float64 matrix: {l2 / 1e6:.0f} MB; float64 chunk: "
          f"{8 * n_frames * 3 * chunk_size / 1e6:.0f} MB)")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--assets", type=int, default=8)
    ap.add_argument("--frames", type=int, default=120)
    ap.add_argument("--points", type=int, default=4000)
    ap.add_argument("--dask", action="store_true", help="Dask LocalCluster instead of a pool")
    ap.add_argument("--no-batch", action="store_true", help="skip the batch table")
    ap.add_argument("--memory", action="store_true",
                    help="also measure out-of-core analysis of a large on-disk animation")
    ap.add_argument("--memory-frames", type=int, default=2000)
    ap.add_argument("--memory-points", type=int, default=200_000)
    ap.add_argument("--memory-dir", default=None, help="where the .npy goes (deleted after)")
    ap.add_argument("--chunk-size", type=int, default=2000, help="vertices per chunk")
    ap.add_argument("--normals", default="auto", help="normals option of the analysis")
    ap.add_argument("--_child", default=None, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args._child:
        _child(args._child, args.chunk_size, args.normals)
        return
    if not args.no_batch:
        batch_table(args)
    if args.memory:
        memory(args.memory_frames, args.memory_points, args.chunk_size, args.memory_dir,
               args.normals)


def batch_table(args: argparse.Namespace) -> None:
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

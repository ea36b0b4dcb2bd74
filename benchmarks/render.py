"""Contact-sheet speed: 16 frames of a 20,948-vertex mesh at 256 px per cell (budget 2 s).

Run by hand: ``python3 benchmarks/render.py [--repeat 5]``. Prints the best-of-N wall
time of ``aj.contact_sheet`` (render + labels + PNG write), its ratio to the 2 s budget,
the single-thread wall and CPU time and the thread speed-up, and the moderngl path when
installed (it is not a dependency; without it that line says so).
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

import assetjump as aj
from assetjump.render.camera import fit_camera
from assetjump.render.raster import Style, render_frames
from assetjump.testing.synthetic import paper_avatar

BUDGET = 2.0


def best(fn, repeat: int, clock=time.perf_counter) -> float:
    times = []
    for _ in range(repeat):
        t = clock()
        fn()
        times.append(clock() - t)
    return min(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()
    anim = paper_avatar()
    assert anim.n_points == 20948
    out = Path(tempfile.mkdtemp()) / "sheet.png"
    frames = np.round(np.linspace(0, anim.n_frames - 1, 16)).astype(int)

    sheet = best(lambda: aj.contact_sheet(anim, out, count=16, size=256), args.repeat)
    single = best(lambda: aj.contact_sheet(anim, out, count=16, size=256, threads=1),
                  args.repeat)
    two = best(lambda: aj.contact_sheet(anim, out, count=16, size=256, threads=2),
               args.repeat)
    lo, hi = anim.bounds()
    cam = fit_camera(lo, hi)
    tris = anim.topology.triangles()
    pts, nrm = anim.points[frames], anim.normals[frames]
    raster = best(lambda: render_frames(pts, tris, cam, 256, nrm, Style()), args.repeat)
    no_normals = anim.with_points(anim.points)  # normals computed from the topology
    computed = best(lambda: aj.contact_sheet(no_normals, out, count=16, size=256),
                    args.repeat)
    wire = best(lambda: aj.contact_sheet(anim, out, count=16, size=256, wireframe=True),
                args.repeat)

    import os

    print(f"load average before: {os.getloadavg()[0]:.2f} (wall times need an idle machine)")
    print(f"mesh: {anim.n_points} vertices, {tris.shape[0]} triangles; 16 cells of 256 px, "
          f"supersample {Style().supersample}x{Style().supersample}")
    cpu = best(lambda: aj.contact_sheet(anim, out, count=16, size=256, threads=1),
               args.repeat, time.process_time)
    rows = [
        ("contact_sheet (default: idle CPUs)", sheet, f"ratio to 2 s budget {sheet / BUDGET:.2f}"),
        ("contact_sheet (1 thread)", single, f"ratio to 2 s budget {single / BUDGET:.2f}"),
        ("contact_sheet (2 threads)", two, f"speed-up over 1 thread {single / two:.2f}x"),
        ("contact_sheet (1 thread), CPU time", cpu, "unaffected by other processes' load"),
        ("  rasterizing the 16 frames", raster, f"{raster / sheet:.0%} of the sheet"),
        ("contact_sheet, normals computed", computed, f"ratio to budget {computed / BUDGET:.2f}"),
        ("contact_sheet, wireframe", wire, f"ratio to budget {wire / BUDGET:.2f}"),
    ]
    for label, seconds, note in rows:
        print(f"{label:34s} {seconds:7.3f} s   {note}")
    try:
        import moderngl  # noqa: F401
    except ImportError:
        print("moderngl path: not available (moderngl is not installed; the numpy "
              "rasterizer is the only path)")
    else:
        print("moderngl path: moderngl is installed but assetjump has no moderngl renderer")


if __name__ == "__main__":
    main()

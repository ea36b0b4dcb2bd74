"""Contact-sheet speed: 16 frames of a 20,948-vertex mesh at 256 px per cell (budget 2 s).

Run by hand: ``python3 benchmarks/render.py [--repeat 5]``. Prints the best-of-N wall
time of ``aj.contact_sheet`` (render + labels + PNG write), its ratio to the 2 s budget,
the single-thread wall and CPU time and the thread speed-up, the cost of drawing the
asset's look (the same mesh with a 1024 px texture at per-point UVs, and the real Fox
from ``../shared/data`` textured against its plain grey sheet, as ratios in this run), the
cost of the still meshes (the CesiumMilkTruck's body beside its wheels, against
``scenery=False``) and of alpha blending (the avatar as one BLEND layer at alpha 0.5,
double-sided, so every layer behind a pixel is composited, against the opaque look), and
the moderngl path when installed (it is not a dependency; without it that line says so).
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

import assetjump as aj
from assetjump.look import PartLook, Texture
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


def textured_avatar(anim: aj.Animation) -> aj.Animation:
    """The benchmark mesh with a 1024 x 1024 8-bit texture at planar per-point UVs."""
    import dataclasses

    rest = anim.points[0]
    lo, hi = rest.min(axis=0), rest.max(axis=0)
    uv = (rest[:, :2] - lo[:2]) / (hi[:2] - lo[:2])
    # 16-texel checks in 64 colours: detail like a real atlas (white noise would make the
    # PNG encoder, not the renderer, the cost being measured)
    rng = np.random.default_rng(0)
    palette = rng.integers(0, 256, (64, 4), dtype=np.uint8)
    palette[:, 3] = 255
    cells = np.add.outer(np.arange(1024) // 16 * 7, np.arange(1024) // 16 * 3) % 64
    pixels = palette[cells]
    look = PartLook("avatar", np.array([1.0, 0.9, 0.8, 1.0]), uv=uv,
                    texture=Texture("noise", lambda: pixels))
    return dataclasses.replace(anim, looks=(look,))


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
    textured = textured_avatar(anim)
    tex = best(lambda: aj.contact_sheet(textured, out, count=16, size=256), args.repeat)
    cpu_clock = time.process_time
    # the look's cost as CPU time on one thread: wall times swing 1.4x-2.2x with the
    # other processes' load on a shared machine
    tex_cpu = best(lambda: aj.contact_sheet(textured, out, count=16, size=256, threads=1),
                   args.repeat, cpu_clock)
    plain_cpu = best(lambda: aj.contact_sheet(anim, out, count=16, size=256, threads=1),
                     args.repeat, cpu_clock)
    shared = Path(__file__).resolve().parents[1].parent / "shared"
    fox_path = shared / "data" / "gltf" / "Fox" / "Fox.glb"
    fox_rows = []
    if fox_path.is_file():
        fox = aj.read(fox_path)
        fox_tex = best(lambda: aj.contact_sheet(fox, out, count=16, size=256), args.repeat)
        fox_grey = best(lambda: aj.contact_sheet(fox, out, count=16, size=256, looks=()),
                        args.repeat)
        fox_tex_cpu = best(lambda: aj.contact_sheet(fox, out, count=16, size=256, threads=1),
                           args.repeat, cpu_clock)
        fox_grey_cpu = best(lambda: aj.contact_sheet(fox, out, count=16, size=256, threads=1,
                                                     looks=()), args.repeat, cpu_clock)
        fox_rows = [("Fox sheet, grey (looks=())", fox_grey, ""),
                    ("Fox sheet, textured", fox_tex,
                     f"ratio to grey {fox_tex / fox_grey:.2f}"),
                    ("Fox sheet, textured, CPU time", fox_tex_cpu,
                     f"ratio to grey CPU {fox_tex_cpu / fox_grey_cpu:.2f}")]

    truck_path = shared / "data" / "gltf" / "CesiumMilkTruck" / "CesiumMilkTruck.glb"
    if truck_path.is_file():
        truck = aj.read(truck_path)
        whole = best(lambda: aj.contact_sheet(truck, out, count=16, size=256, threads=1),
                     args.repeat, cpu_clock)
        wheels = best(lambda: aj.contact_sheet(truck, out, count=16, size=256, threads=1,
                                               scenery=False), args.repeat, cpu_clock)
        fox_rows += [("truck sheet, wheels only, CPU", wheels, "scenery=False"),
                     ("truck sheet, whole asset, CPU", whole,
                      f"ratio to wheels only {whole / wheels:.2f}")]
    import dataclasses

    opaque = textured.looks[0]
    glass = dataclasses.replace(textured, looks=(dataclasses.replace(
        opaque, base_color=np.array([1.0, 0.9, 0.8, 0.5]), alpha_mode="BLEND",
        double_sided=True),))
    blend_cpu = best(lambda: aj.contact_sheet(glass, out, count=16, size=256, threads=1),
                     args.repeat, cpu_clock)
    fox_rows.append(("contact_sheet, BLEND layers, CPU", blend_cpu,
                     f"ratio to the opaque textured CPU {blend_cpu / tex_cpu:.2f}"))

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
        ("contact_sheet, textured", tex, f"ratio to untextured {tex / sheet:.2f}"),
        ("contact_sheet, textured, CPU time", tex_cpu,
         f"ratio to untextured CPU {tex_cpu / plain_cpu:.2f}"),
        *fox_rows,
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

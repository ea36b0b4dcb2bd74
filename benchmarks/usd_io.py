"""USD I/O benchmarks: assetjump against bare pxr loops on the same data, in one process.

Run by hand (not by pytest)::

    python3 benchmarks/usd_io.py            # the sizes of the issue
    python3 benchmarks/usd_io.py --quick    # smaller, for a smoke test

Prints one line per benchmark: assetjump's time, the baseline's, their ratio and the
target. Times are the best of ``--repeat`` rounds (default 7), each round running both
sides one after the other so machine load hits both alike; the median of the per-round
ratios is printed beside the ratio of the best times. ``--cpu`` times with the process's
CPU time instead of the wall clock: on a loaded machine the wall time of both sides
includes waiting for a core, which pulls every ratio towards 1 (measured: the 10-part
import's 1.6 at load 1 read as 1.25 at load 5).

1. import: ``aj.read`` of a usdc with 300 frames x 20,000 time-sampled points, against a
   bare ``attr.Get(t)`` loop into a preallocated numpy stack (Stage.Open included in
   both). Target: ratio <= 1.25.
2. export, weights bake: ``aj.write(seq, "x.usdc", bake="weights")`` of 10,000 generated
   frames. Target: < 1 s.
3. export, points bake: ``aj.write(seq, "x.usdc", bake="points")`` of the same 10,000
   frames (reconstructs points, normals and velocities from the weights and writes them
   with per-frame extents), against bare ``Vt.Vec3fArray.FromNumpy`` + ``attr.Set`` of
   precomputed points, normals and velocities inside an ``Sdf.ChangeBlock``, plus Save.
   Target: ratio <= 1.5.
4. whole asset, import: ``aj.read`` of an asset whose 10 time-sampled meshes of 2,000
   points are read jointly (10 parts), against the same 300 frames x 20,000 points as one
   mesh (one part) in the same layout; and both against bare ``attr.Get`` loops over the
   same meshes, which shows USD's own cost of ten meshes (a ``Get`` per mesh and sample).
   Target: 10 parts cost no more than 1 part of the same points, ratio <= 1.2; assetjump's
   cost over the bare loops is printed for both. A third row times the floor of any
   reader that takes one Python object per mesh and time code from usd-core: one
   ``GetInfo("timeSamples")`` map per mesh, a dict lookup and ``np.asarray`` per sample,
   one ``np.concatenate`` into the joint array (no check of any kind); its ratio is what
   ten meshes cost before assetjump does anything, and assetjump's milliseconds over it
   are printed for 10 parts and for 1.
5. whole asset, export over the source: the analysis of each and a 2,000-frame sequence
   (``bake="points"`` and ``"weights"``) written as layers over their sources, 10 parts
   against 1 part. Target: ratio <= 1.2.
"""

from __future__ import annotations

import argparse
import gc
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

#: the clock of every timing: the wall clock, or the process's CPU time (``--cpu``)
clock: Callable[[], float] = time.perf_counter


def best_of(fn: Callable[[], object], repeat: int) -> float:
    times = []
    for _ in range(repeat):
        gc.collect()
        t0 = clock()
        fn()
        times.append(clock() - t0)
    return min(times)


#: per-round ratios of the last :func:`interleaved` call (the median is printed beside the
#: ratio of the best times: on the shared machine one slow round moves a mean, not these)
last_rounds: list[float] = []


def interleaved(a: Callable[[], object], b: Callable[[], object],
                repeat: int) -> tuple[float, float]:
    """Best times of ``a`` and ``b`` over ``repeat`` rounds that run both, alternating."""
    ta, tb = [], []
    for _ in range(repeat):
        tb.append(best_of(b, 1))
        ta.append(best_of(a, 1))
    last_rounds[:] = [x / y for x, y in zip(ta, tb)]
    return min(ta), min(tb)


def med() -> str:
    """The median per-round ratio of the last :func:`interleaved` call, for a report."""
    return f"median of {len(last_rounds)} rounds {float(np.median(last_rounds)):.2f}"


def make_time_sampled(path: Path, n_frames: int, n_points: int) -> None:
    """A plain time-sampled mesh written with bare pxr calls (the import fixture)."""
    from pxr import Sdf, Usd, UsdGeom, Vt

    from assetjump.testing.synthetic import grid_topology

    rest, counts, idx = grid_topology(n_points)
    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageUpAxis(stage, "Y")
    UsdGeom.SetStageMetersPerUnit(stage, 1.0)
    stage.SetTimeCodesPerSecond(30)
    stage.SetStartTimeCode(0)
    stage.SetEndTimeCode(n_frames - 1)
    mesh = UsdGeom.Mesh.Define(stage, "/Sheet")
    stage.SetDefaultPrim(mesh.GetPrim())
    mesh.CreateFaceVertexCountsAttr(Vt.IntArray.FromNumpy(counts))
    mesh.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(idx))
    attr = mesh.CreatePointsAttr()
    x = rest.astype(np.float32)
    with Sdf.ChangeBlock():
        for i in range(n_frames):
            p = x.copy()
            p[:, 2] = 0.1 * np.sin(6.0 * x[:, 0] + 0.2 * i)
            attr.Set(Vt.Vec3fArray.FromNumpy(p), float(i))
    stage.GetRootLayer().Save()


def make_parts(path: Path, n_frames: int, n_points: int, n_parts: int) -> None:
    """``n_parts`` time-sampled meshes under one Xform (the default prim), bare pxr."""
    from pxr import Sdf, Usd, UsdGeom, Vt

    from assetjump.testing.synthetic import grid_topology

    rest, counts, idx = grid_topology(n_points // n_parts)
    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageUpAxis(stage, "Y")
    UsdGeom.SetStageMetersPerUnit(stage, 1.0)
    stage.SetTimeCodesPerSecond(30)
    stage.SetStartTimeCode(0)
    stage.SetEndTimeCode(n_frames - 1)
    stage.SetDefaultPrim(UsdGeom.Xform.Define(stage, "/Asset").GetPrim())
    for k in range(n_parts):
        mesh = UsdGeom.Mesh.Define(stage, f"/Asset/Part{k:02d}")
        mesh.CreateFaceVertexCountsAttr(Vt.IntArray.FromNumpy(counts))
        mesh.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(idx))
        attr = mesh.CreatePointsAttr()
        x = rest.astype(np.float32) + np.float32(2 * k)
        with Sdf.ChangeBlock():
            for i in range(n_frames):
                p = x.copy()
                p[:, 2] = 0.1 * np.sin(6.0 * x[:, 0] + 0.2 * i + k)
                attr.Set(Vt.Vec3fArray.FromNumpy(p), float(i))
    stage.GetRootLayer().Save()


def bare_read_all(path: Path) -> np.ndarray:
    """Every mesh's points at every time code, concatenated: the bare multi-mesh loop."""
    from pxr import Usd, UsdGeom

    stage = Usd.Stage.Open(str(path))
    attrs = [UsdGeom.Mesh(p).GetPointsAttr() for p in stage.Traverse() if p.IsA(UsdGeom.Mesh)]
    sizes = [len(a.Get(a.GetTimeSamples()[0])) for a in attrs]
    times = attrs[0].GetTimeSamples()
    out = np.empty((len(times), sum(sizes), 3), np.float32)
    start = 0
    for a, n in zip(attrs, sizes):
        for i, t in enumerate(times):
            out[i, start:start + n] = np.asarray(a.Get(t))
        start += n
    return out


def floor_read_all(path: Path) -> np.ndarray:
    """The minimal multi-mesh read: every mesh's samples straight from its one layer spec
    (``GetInfo("timeSamples")``), ``np.asarray`` views concatenated once, frame-major."""
    from pxr import Usd, UsdGeom

    stage = Usd.Stage.Open(str(path))
    layer = stage.GetRootLayer()
    specs = [layer.GetAttributeAtPath(UsdGeom.Mesh(p).GetPointsAttr().GetPath())
             for p in stage.Traverse() if p.IsA(UsdGeom.Mesh)]
    times = [float(t) for t in range(int(stage.GetStartTimeCode()),
                                     int(stage.GetEndTimeCode()) + 1)]
    maps = [s.GetInfo("timeSamples") for s in specs]
    cols = [[np.asarray(m[t]) for t in times] for m in maps]
    out = np.empty((len(times), sum(c[0].shape[0] for c in cols), 3), np.float32)
    np.concatenate([v for row in zip(*cols) for v in row], axis=0, out=out.reshape(-1, 3))
    # the views of the layer's memory go before the stage: a usdc layer closed under
    # live zero-copy arrays copies them out first (measured ~100 ms for these 72 MB)
    del cols, maps
    return out


def bare_read(path: Path) -> np.ndarray:
    from pxr import Usd, UsdGeom

    stage = Usd.Stage.Open(str(path))
    attr = UsdGeom.Mesh(stage.GetPrimAtPath("/Sheet")).GetPointsAttr()
    times = attr.GetTimeSamples()
    first = attr.Get(times[0])
    out = np.empty((len(times), len(first), 3), np.float32)
    for i, t in enumerate(times):
        out[i] = np.asarray(attr.Get(t))
    return out


def bare_write(path: Path, topo: tuple[np.ndarray, np.ndarray], points: np.ndarray,
               normals: np.ndarray, velocities: np.ndarray) -> None:
    from pxr import Sdf, Usd, UsdGeom, Vt

    stage = Usd.Stage.CreateNew(str(path))
    mesh = UsdGeom.Mesh.Define(stage, "/Seq/Mesh")
    mesh.CreateFaceVertexCountsAttr(Vt.IntArray.FromNumpy(topo[0]))
    mesh.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(topo[1]))
    pa, na, va = mesh.CreatePointsAttr(), mesh.CreateNormalsAttr(), mesh.CreateVelocitiesAttr()
    f = Vt.Vec3fArray.FromNumpy
    with Sdf.ChangeBlock():
        for i in range(points.shape[0]):
            t = float(i)
            pa.Set(f(points[i]), t)
            na.Set(f(normals[i]), t)
            va.Set(f(velocities[i]), t)
    stage.GetRootLayer().Save()


def analysis_and_sequence(n_points: int, n_frames: int):  # type: ignore[no-untyped-def]
    import assetjump as aj
    from assetjump.testing.synthetic import wave

    an = aj.analyze(wave(120, n_points, seed=4), n_components=10, n_velocity_components=5)
    seq = aj.generate(an, n_frames=n_frames, seed=7)
    return an, seq


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="small sizes (smoke test)")
    ap.add_argument("--repeat", type=int, default=7)
    ap.add_argument("--cpu", action="store_true",
                    help="time with the process's CPU time (robust to other load)")
    args = ap.parse_args()
    global clock
    if args.cpu:
        clock = time.process_time
        print("(times are process CPU seconds)")
    import assetjump as aj
    from assetjump.formats import usd  # registers the schema before any stage opens

    frames, points = (60, 4000) if args.quick else (300, 20000)
    seq_frames, seq_points = (1000, 500) if args.quick else (10000, 2000)
    with tempfile.TemporaryDirectory(prefix="assetjump-bench-") as tmp:
        d = Path(tmp)
        src = d / "sheet.usdc"
        make_time_sampled(src, frames, points)
        ours, base = interleaved(lambda: aj.read(src), lambda: bare_read(src), args.repeat)
        check = aj.read(src).points
        assert np.array_equal(check, bare_read(src))
        print(f"import  {frames} frames x {points} points (usdc): assetjump {ours:.3f} s, "
              f"bare attr.Get loop {base:.3f} s, ratio {ours / base:.2f} ({med()}) "
              f"(target <= 1.25)")

        an, seq = analysis_and_sequence(seq_points, seq_frames)
        tw = best_of(lambda: aj.write(seq, d / "w.usdc", bake="weights"), args.repeat)
        print(f"export  {seq.n_frames} frames, weights bake ({an.n_components} blend shapes, "
              f"{an.n_points} points): assetjump {tw:.3f} s (target < 1 s)")

        rec = aj.reconstruct(an, seq, velocities=True)
        vel = np.asarray(rec.velocities)  # type: ignore[attr-defined]
        nrm = rec.normals if rec.normals is not None else rec.vertex_normals()
        topo = (an.topology.face_vertex_counts, an.topology.face_vertex_indices)
        ours, base = interleaved(
            lambda: aj.write(seq, d / "p.usdc", bake="points"),
            lambda: bare_write(d / "bare.usdc", topo, rec.points, nrm, vel), args.repeat)
        print(f"export  {seq.n_frames} frames x {an.n_points} points, points bake "
              f"(points+normals+velocities): assetjump {ours:.3f} s, bare FromNumpy+Set "
              f"{base:.3f} s, ratio {ours / base:.2f} ({med()}) (target <= 1.5)")

        multi, single = d / "parts10.usdc", d / "parts1.usdc"
        make_parts(multi, frames, points, 10)
        make_parts(single, frames, points, 1)
        tm, ts = interleaved(lambda: aj.read(multi), lambda: aj.read(single), args.repeat)
        rounds_import = med()
        am, a1 = aj.read(multi), aj.read(single)
        assert len(am.parts) == 10 and len(a1.parts) == 1 and am.n_points == a1.n_points
        print(f"whole asset import  {frames} frames x {am.n_points} points: 10 parts "
              f"{tm:.3f} s, 1 part {ts:.3f} s, ratio {tm / ts:.2f} ({rounds_import}) "
              f"(target <= 1.2)")
        tbm, tbs = interleaved(lambda: bare_read_all(multi), lambda: bare_read_all(single),
                               args.repeat)
        assert np.array_equal(bare_read_all(multi), am.points)
        print(f"whole asset import  the same with bare attr.Get loops: 10 meshes {tbm:.3f} s, "
              f"1 mesh {tbs:.3f} s, ratio {tbm / tbs:.2f} ({med()}; USD's own cost of ten "
              f"meshes); "
              f"assetjump over bare: 10 parts {tm / tbm:.2f}, 1 part {ts / tbs:.2f}, "
              f"ratio {(tm / tbm) / (ts / tbs):.2f}")
        tfm, tfs = interleaved(lambda: floor_read_all(multi), lambda: floor_read_all(single),
                               args.repeat)
        assert np.array_equal(floor_read_all(multi), am.points)
        print(f"whole asset import  the floor (a GetInfo('timeSamples') map a mesh, "
              f"np.asarray a sample, one concatenate, no checks): 10 meshes {tfm:.3f} s, "
              f"1 mesh {tfs:.3f} s, ratio {tfm / tfs:.2f} ({med()}); assetjump over the "
              f"floor: 10 parts +{(tm - tfm) * 1e3:.1f} ms, 1 part +{(ts - tfs) * 1e3:.1f} ms")
        an_m = aj.analyze(am.subset(np.arange(0, frames, 3)), n_components=10,
                          n_velocity_components=5)
        an_1 = aj.analyze(a1.subset(np.arange(0, frames, 3)), n_components=10,
                          n_velocity_components=5)
        n_seq = 400 if args.quick else 2000
        sq_m, sq_1 = (aj.generate(x, n_frames=n_seq, seed=7) for x in (an_m, an_1))
        for what, (om, o1) in {
                "analysis": (an_m, an_1),
                "sequence, points bake": (sq_m, sq_1),
                "sequence, weights bake": (sq_m, sq_1)}.items():
            bake = {"bake": "points"} if "points" in what else {}
            tm, ts = interleaved(lambda om=om, bake=bake: aj.write(om, d / "m.usdc", **bake),
                                 lambda o1=o1, bake=bake: aj.write(o1, d / "s.usdc", **bake),
                                 args.repeat)
            print(f"whole asset export over the source, {what} ({om.n_frames} frames x "
                  f"{am.n_points} points): 10 parts {tm:.3f} s, 1 part {ts:.3f} s, ratio "
                  f"{tm / ts:.2f} ({med()}) (target <= 1.2)")
        del usd


if __name__ == "__main__":
    main()

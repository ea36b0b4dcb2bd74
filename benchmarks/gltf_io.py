"""glTF import/export speed, as ratios against bare baselines measured in the same run.

Run by hand: ``python3 benchmarks/gltf_io.py [--repeat 9]`` (runs are interleaved, best of N).

Import: a 20,000-vertex, 100-target morph GLB with a 300-key LINEAR weights animation.
``aj.read`` must stay within 1.5x of a bare numpy baseline doing the same work:
``np.frombuffer`` of the accessors plus one batched product of weights and targets.

Export: a 10,000-frame weights sequence (2,000 vertices, 12 eigenframes) written as GLB
with ``aj.write``; budget 0.5 s. The baseline is writing the bare float32 weights bytes.

Sizes: the analysis GLB of the shared Fox and Matt (default component count) written with
``compression="none" | "quantize" | "meshopt"``, as ratios to the source GLB (targets:
quantize <= 1.3x, meshopt <= 1.0x), with the reconstruction error each mode reports.
"""

from __future__ import annotations

import argparse
import json
import struct
import tempfile
import time
from pathlib import Path

import numpy as np

import assetjump as aj
from assetjump.formats.gltf.build import ARRAY_BUFFER, Builder
from assetjump.synthesis.sequence import TRANSITION_DTYPE, Sequence

N_POINTS, N_TARGETS, N_KEYS = 20_000, 100, 300
EXPORT_FRAMES, EXPORT_BUDGET, IMPORT_BUDGET = 10_000, 0.5, 1.5


def best(fns, repeat: int) -> list[float]:
    """Best-of-``repeat`` wall time of each function, runs interleaved so that load from
    other processes hits baseline and candidate alike."""
    times: list[list[float]] = [[] for _ in fns]
    for _ in range(repeat):
        for i, fn in enumerate(fns):
            t = time.perf_counter()
            fn()
            times[i].append(time.perf_counter() - t)
    return [min(t) for t in times]


def make_morph_glb(path: Path) -> None:
    rng = np.random.default_rng(0)
    base = rng.standard_normal((N_POINTS, 3)).astype(np.float32)
    tris = np.arange(N_POINTS - N_POINTS % 3, dtype=np.uint32)
    doc = {"asset": {"version": "2.0"}, "scene": 0, "scenes": [{"nodes": [0]}]}
    b = Builder(doc)
    targets = [{"POSITION": b.accessor(0.01 * rng.standard_normal((N_POINTS, 3))
                                       .astype(np.float32), target=ARRAY_BUFFER, minmax=True)}
               for _ in range(N_TARGETS)]
    prim = {"attributes": {"POSITION": b.accessor(base, target=ARRAY_BUFFER, minmax=True)},
            "indices": b.accessor(tris), "targets": targets}
    doc["meshes"] = [{"primitives": [prim], "weights": [0.0] * N_TARGETS}]
    times = (np.arange(N_KEYS) / 30).astype(np.float32)
    weights = rng.uniform(0, 1, (N_KEYS, N_TARGETS)).astype(np.float32)
    doc["animations"] = [{"samplers": [{"input": b.accessor(times, minmax=True),
                                        "output": b.accessor(weights.ravel())}],
                          "channels": [{"sampler": 0, "target": {"node": 0,
                                                                 "path": "weights"}}]}]
    doc["nodes"] = [{"mesh": 0}]
    b.write(path, binary=True)


def baseline_import(path: Path) -> np.ndarray:
    raw = path.read_bytes()
    n = struct.unpack_from("<I", raw, 12)[0]
    doc = json.loads(raw[20:20 + n])
    blob = memoryview(raw)[20 + n + 8:]

    def acc(i: int) -> np.ndarray:
        a = doc["accessors"][i]
        bv = doc["bufferViews"][a["bufferView"]]
        k = {"SCALAR": 1, "VEC3": 3}[a["type"]]
        return np.frombuffer(blob, np.float32, a["count"] * k, bv["byteOffset"])

    prim = doc["meshes"][0]["primitives"][0]
    base = acc(prim["attributes"]["POSITION"])
    targets = np.stack([acc(t["POSITION"]) for t in prim["targets"]])
    smp = doc["animations"][0]["samplers"][0]
    w = acc(smp["output"]).reshape(-1, len(prim["targets"]))
    pts = w @ targets
    pts += base
    return pts.reshape(w.shape[0], -1, 3)


def make_sequence() -> Sequence:
    from scipy import sparse

    from assetjump.analysis.result import Analysis, LoopTable
    from assetjump.animation import Topology
    from assetjump.testing.synthetic import grid_topology

    rng = np.random.default_rng(1)
    n, c, l = 2000, 12, 200
    _, counts, idx = grid_topology(n)
    eig = np.linalg.qr(rng.standard_normal((3 * n, c)))[0].T.reshape(c, n, 3)
    w = rng.standard_normal((l, c)).astype(np.float32)
    jm = sparse.csr_matrix((np.ones(l), (np.arange(l), (np.arange(l) + 1) % l)), shape=(l, l))
    an = Analysis(
        mean=rng.standard_normal((n, 3)).astype(np.float32), eigenframes=eig.astype(np.float32),
        weights=w, eigenvalues=np.ones(c), explained_variance=np.full(c, 1 / c),
        velocity_mean=np.zeros((n, 3), np.float32),
        velocity_eigenframes=np.zeros((0, n, 3), np.float32),
        velocity_weights=np.zeros((l, 0), np.float32), normal_mean=None, normal_offsets=None,
        jump_map=jm, loop_table=LoopTable.empty(), errors={}, compression_ratio=1.0, clips=(),
        topology=Topology(counts, idx), times=np.arange(l) / 30.0, frame_rate=30.0)
    frames = (np.arange(EXPORT_FRAMES) % l).astype(np.int32)
    return Sequence(frames, w[frames], np.zeros(0, TRANSITION_DTYPE), an, seed=0,
                    frame_rate=30.0)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--repeat", type=int, default=9)
    args = parser.parse_args()
    folder = Path(tempfile.mkdtemp())
    glb = folder / "morph.glb"
    make_morph_glb(glb)
    ours = aj.read(glb)
    np.testing.assert_allclose(ours.points, baseline_import(glb), rtol=1e-5, atol=1e-5)
    t_base, t_read = best([lambda: baseline_import(glb), lambda: aj.read(glb)], args.repeat)
    ratio = t_read / t_base
    print(f"import {N_POINTS} vertices x {N_TARGETS} targets x {N_KEYS} keys "
          f"({glb.stat().st_size / 1e6:.1f} MB GLB):")
    print(f"  baseline (frombuffer + one matmul) {t_base * 1e3:8.1f} ms")
    print(f"  aj.read                            {t_read * 1e3:8.1f} ms   ratio {ratio:.2f} "
          f"(budget {IMPORT_BUDGET}x: {'ok' if ratio <= IMPORT_BUDGET else 'OVER'})")

    seq = make_sequence()
    out = folder / "seq.glb"
    raw = folder / "weights.bin"
    t_raw, t_write = best([lambda: raw.write_bytes(seq.weights.tobytes()),
                           lambda: aj.write(seq, out)], args.repeat)
    print(f"export {EXPORT_FRAMES} frames x {seq.analysis.n_components} weights, "
          f"{seq.analysis.n_points} vertices ({out.stat().st_size / 1e6:.2f} MB GLB):")
    print(f"  baseline (raw weights bytes)       {t_raw * 1e3:8.1f} ms")
    print(f"  aj.write                           {t_write * 1e3:8.1f} ms   ratio "
          f"{t_write / t_raw:.1f}; budget {EXPORT_BUDGET} s: "
          f"{'ok' if t_write <= EXPORT_BUDGET else 'OVER'} ({t_write / EXPORT_BUDGET:.2f} of it)")


SIZE_ASSETS = (("Fox", "Fox.glb"), ("Matt", "Characters_Matt_SingleWeapon.glb"))
SIZE_TARGETS = {"none": None, "quantize": 1.3, "meshopt": 1.0}


def sizes(folder: Path) -> None:
    data = Path(__file__).resolve().parents[1] / ".." / "shared" / "data" / "gltf"
    for name, file in SIZE_ASSETS:
        src = data / name / file
        if not src.is_file():
            print(f"sizes: {src} not available")
            continue
        an = aj.analyze(aj.read(src))
        print(f"analysis GLB of {file} ({src.stat().st_size / 1e3:.1f} kB, "
              f"c={an.n_components}, c*={an.n_velocity_components}):")
        for mode, target in SIZE_TARGETS.items():
            out = aj.write(an, folder / f"{name}.{mode}.glb", compression=mode)
            ratio = out.stat().st_size / src.stat().st_size
            verdict = "" if target is None else \
                f" (target {target}x: {'ok' if ratio <= target else 'OVER'})"
            print(f"  {mode:9s} {out.stat().st_size / 1e3:8.1f} kB   ratio {ratio:.2f}{verdict}"
                  f"   max error {out.report['maxRelativeError']:.2e} of the bbox diagonal")


if __name__ == "__main__":
    main()
    sizes(Path(tempfile.mkdtemp()))

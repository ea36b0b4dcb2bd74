"""glTF import/export speed, as ratios against bare baselines measured in the same run.

Run by hand: ``python3 benchmarks/gltf_io.py [--repeat 9]`` (runs are interleaved, best of N).

Import: a 20,000-vertex, 100-target morph GLB with a 300-key LINEAR weights animation.
``aj.read`` must stay within 1.5x of a bare numpy baseline doing the same work:
``np.frombuffer`` of the accessors plus one batched product of weights and targets.

Export: a 10,000-frame weights sequence (2,000 vertices, 12 eigenframes) written as GLB
with ``aj.write``; budget 0.5 s. The baseline is writing the bare float32 weights bytes.

Skinned import (the shared Punk.glb, all 4 skinned meshes x 805 frames, and Fox.glb):
``aj.read`` end to end (file, sampling, joint transforms, skinning with normals) against a
bare numpy GEMM skinning of the same decoded data, timed in the same run: per block of
frames one dense ``weights (V, J) @ joint matrices (J, 12 F)`` product, then the blended
matrices applied to the rest positions and normals (the joint matrices are given to it, not
timed). Budget: ratio <= 1.5; goal >= 15 M vertex-frames/s; all of Punk read in < 1 s.

Sizes: the analysis GLB of the shared Fox and Matt (default component count) written with
``compression="none" | "quantize" | "meshopt"``, as ratios to the source GLB (targets:
quantize <= 1.3x, meshopt <= 1.0x), with the reconstruction error each mode reports and
the bytes by kind (JSON, the stored bytes of each kind of data). ``--sizes-only``: just
these rows.

Whole assets: an analysis of 24,000 points written into its source asset, as 12 parts (12
textured mesh nodes of 2,000 points; 24 of 1,000 also shown) and as one mesh of the same
points; the time per point of the 12-part write must stay within 1.2x of the single mesh's.
The written assets are read back the same way (``aj.read``: all part meshes jointly;
``aj.read_analysis``), with the same budget.
"""

from __future__ import annotations

import argparse
import json
import struct
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

import assetjump as aj
from assetjump._blas import single_threaded
from assetjump.formats.gltf.build import ARRAY_BUFFER, Builder
from assetjump.synthesis.sequence import TRANSITION_DTYPE, Sequence

N_POINTS, N_TARGETS, N_KEYS = 20_000, 100, 300
EXPORT_FRAMES, EXPORT_BUDGET, IMPORT_BUDGET = 10_000, 0.5, 1.5
SKIN_BUDGET, SKIN_GOAL, PUNK_BUDGET = 1.5, 15e6, 1.0
DATA = Path(__file__).resolve().parents[1] / ".." / "shared" / "data" / "gltf"
SKINNED = {"Punk": DATA / "Punk" / "Punk.glb", "Fox": DATA / "Fox" / "Fox.glb"}
ASSET_POINTS, ASSET_PARTS, ASSET_BUDGET = 24_000, 12, 1.2


def best(fns, repeat: int, clock=time.perf_counter) -> list[float]:
    """Best-of-``repeat`` wall time (or ``clock``) of each function, runs interleaved so
    that load from other processes hits baseline and candidate alike."""
    times: list[list[float]] = [[] for _ in fns]
    for _ in range(repeat):
        for i, fn in enumerate(fns):
            t = clock()
            fn()
            times[i].append(clock() - t)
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


def skin_inputs(path: Path) -> tuple[list[dict[str, Any]], int, int]:
    """Decoded rest data and per-frame joint matrices of every skinned part the reader
    reads, for the bare baseline (untimed): ``(parts, n_frames, n_points)``."""
    from assetjump.formats.gltf import reading
    from assetjump.formats.gltf import skin as sk
    from assetjump.formats.gltf.accessors import load_document

    anim = aj.read(path)
    doc = load_document(path)
    parents = sk.node_parents(doc)
    parts = []
    start = 0
    for node in anim.metadata["nodes"]:
        src = reading._source(doc, node)
        assert src.joints, f"{path.name}: node {node} is not skinned"
        mats = []
        for info in anim.metadata["clip_times"]:
            chs = sk.animation_channels(doc, info["animation"])
            clip = next(c for c in anim.clips if c.name == info["name"])
            t = info["start"] + np.arange(len(clip)) / anim.frame_rate
            world = sk.global_transforms(doc, parents, src.joints, chs, t)
            joints = [src.joints[k] for k in src.used]
            mats.append(np.stack([world[j] for j in joints], axis=1) @ src.ibm[src.used])
        parts.append({"start": start, "weights": src.weights.toarray().astype(np.float32),
                      "points": src.geo.positions, "normals": src.geo.normals,
                      "mats": np.concatenate(mats)[:, :, :3, :].astype(np.float32)})
        start += src.n_points
    return parts, anim.n_frames, anim.n_points


def baseline_skin(parts: list[dict[str, Any]], n_frames: int, n_points: int
                  ) -> tuple[np.ndarray, np.ndarray | None]:
    """Bare numpy linear blend skinning: blend by one GEMM per block, apply per vertex
    (BLAS on one thread, as the reader runs its products: faster for both on a shared
    machine)."""
    with single_threaded():
        return _baseline_skin(parts, n_frames, n_points)


def _baseline_skin(parts: list[dict[str, Any]], n_frames: int, n_points: int
                   ) -> tuple[np.ndarray, np.ndarray | None]:
    out = np.empty((n_frames, n_points, 3), np.float32)
    nout = np.empty_like(out) if all(p["normals"] is not None for p in parts) else None
    for part in parts:
        w, p, n, m = part["weights"], part["points"], part["normals"], part["mats"]
        v, j = w.shape
        sl = slice(part["start"], part["start"] + v)
        step = max(1, (1 << 22) // (v * 12))
        for a in range(0, n_frames, step):
            b = min(n_frames, a + step)
            blend = (w @ m[a:b].transpose(1, 0, 2, 3).reshape(j, -1)).reshape(v, b - a, 3, 4)
            pts = np.einsum("vfic,vc->fvi", blend[..., :3], p)
            pts += blend[..., 3].transpose(1, 0, 2)
            out[a:b, sl] = pts
            if nout is not None:
                nn = np.einsum("vfic,vc->fvi", blend[..., :3], n)
                nn /= np.linalg.norm(nn, axis=-1, keepdims=True)
                nout[a:b, sl] = nn
    return out, nout


def skinned_rows(repeat: int) -> None:
    for name, path in SKINNED.items():
        if not path.is_file():
            print(f"skinned import {name}: {path} not found, row skipped")
            continue
        skinned_row(name, path, repeat)


def skinned_row(name: str, path: Path, repeat: int) -> None:
    parts, n_frames, n_points = skin_inputs(path)
    ours = aj.read(path)
    base_p, _ = baseline_skin(parts, n_frames, n_points)
    scale = float(np.linalg.norm(base_p.max(axis=(0, 1)) - base_p.min(axis=(0, 1))))
    np.testing.assert_allclose(ours.points, base_p, rtol=0, atol=1e-5 * scale)
    t_base, t_read = best([lambda: baseline_skin(parts, n_frames, n_points),
                           lambda: aj.read(path)], repeat)
    ratio = t_read / t_base
    rate = n_frames * n_points / t_read
    print(f"skinned import {name}: {len(parts)} skinned meshes, {n_points} vertices x "
          f"{n_frames} frames, normals {'yes' if ours.normals is not None else 'no'}:")
    print(f"  baseline (bare GEMM skinning)      {t_base * 1e3:8.1f} ms   "
          f"{n_frames * n_points / t_base / 1e6:6.1f} M vertex-frames/s")
    print(f"  aj.read (whole file)               {t_read * 1e3:8.1f} ms   "
          f"{rate / 1e6:6.1f} M vertex-frames/s   ratio {ratio:.2f} (budget "
          f"{SKIN_BUDGET}x: {'ok' if ratio <= SKIN_BUDGET else 'OVER'}; goal "
          f"{SKIN_GOAL / 1e6:.0f} M/s: {'ok' if rate >= SKIN_GOAL else 'UNDER'}"
          + (f"; all parts < {PUNK_BUDGET:.0f} s: "
             f"{'ok' if t_read < PUNK_BUDGET else 'OVER'}" if name == "Punk" else "")
          + ")")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--repeat", type=int, default=9)
    parser.add_argument("--sizes-only", action="store_true",
                        help="only the analysis GLB sizes (deterministic) and their write times")
    args = parser.parse_args()
    if args.sizes_only:
        sizes(Path(tempfile.mkdtemp()))
        return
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
    skinned_rows(args.repeat)
    whole_asset(folder, args.repeat)
    sizes(folder)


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
        seconds: dict[str, float] = {}
        for mode, target in SIZE_TARGETS.items():
            dest = folder / f"{name}.{mode}.glb"
            written: list = []
            (seconds[mode],) = best([lambda m=mode, d=dest, a=an, w=written: w.append(
                aj.write(a, d, compression=m))], repeat=3)
            out = written[-1]
            ratio = out.stat().st_size / src.stat().st_size
            verdict = "" if target is None else \
                f" (target {target}x: {'ok' if ratio <= target else 'OVER'})"
            print(f"  {mode:9s} {out.stat().st_size / 1e3:8.1f} kB   ratio {ratio:.4f}{verdict}"
                  f"   max error {out.report['maxRelativeError']:.2e} of the bbox diagonal, "
                  f"normals {out.report.get('maxNormalError', 0.0):.1f} deg; write "
                  f"{seconds[mode]:.3f} s ({seconds[mode] / seconds['none']:.1f}x none)")
            kinds = size_breakdown(out)
            print("            " + ", ".join(f"{k} {v / 1e3:.1f}" for k, v in sorted(
                kinds.items(), key=lambda kv: -kv[1]) if v >= 500) + " (kB)")


def size_breakdown(path: Path) -> dict[str, int]:
    """Bytes of a GLB by what they hold: the JSON (the extras block apart), and the
    stored (compressed) bytes of every buffer view, shared by its accessors' uses in
    proportion to their decoded sizes."""
    raw = path.read_bytes()
    n = struct.unpack_from("<I", raw, 12)[0]
    doc = json.loads(raw[20:20 + n])
    accessors = doc.get("accessors", [])
    sizes = {5120: 1, 5121: 1, 5122: 2, 5123: 2, 5125: 4, 5126: 4}
    comps = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT4": 16}
    uses: dict[int, dict[str, float]] = {}  # view -> use -> decoded bytes
    seen: set[int] = set()

    def mark(a: int, what: str) -> None:
        if a in seen:
            return
        seen.add(a)
        acc = accessors[a]
        size = acc["count"] * comps[acc["type"]] * sizes[acc["componentType"]]
        if "bufferView" in acc:
            uses.setdefault(acc["bufferView"], {}).setdefault(what, 0.0)
            uses[acc["bufferView"]][what] += size
        for part in ("indices", "values") if "sparse" in acc else ():
            view = acc["sparse"][part]["bufferView"]
            uses.setdefault(view, {}).setdefault(what, 0.0)
            uses[view][what] += size / acc["sparse"]["count"]  # shared index views

    for i, acc in enumerate(accessors):
        if str(acc.get("name", "")).startswith("assetjump."):
            mark(i, acc["name"].split(".")[1])
    for mesh in doc.get("meshes", []):
        for prim in mesh["primitives"]:
            for key, a in prim["attributes"].items():
                mark(a, key.split("_")[0].lower())
            if "indices" in prim:
                mark(prim["indices"], "indices")
            for tgt in prim.get("targets", []):
                for key, a in tgt.items():
                    mark(a, f"target {key.lower()}")
    for anim in doc.get("animations", []):
        for smp in anim["samplers"]:
            mark(smp["input"], "animation")
            mark(smp["output"], "animation")
    for i in range(len(accessors)):
        mark(i, "other")
    for img in doc.get("images", []):
        if "bufferView" in img:
            uses[img["bufferView"]] = {"images": 1.0}
    block = sum(len(json.dumps(nd["extras"]["assetjump"], separators=(",", ":")))
                for nd in doc.get("nodes", []) if "assetjump" in nd.get("extras", {}))
    out = {"json (extras)": float(block), "json (rest)": float(n - block)}
    for i, bv in enumerate(doc.get("bufferViews", [])):
        ext = (bv.get("extensions") or {}).get("EXT_meshopt_compression")
        stored = ext["byteLength"] if ext else bv["byteLength"]
        share = uses.get(i, {"other": 1.0})
        total = sum(share.values())
        for what, b in share.items():
            out[what] = out.get(what, 0.0) + stored * b / total
    return {k: round(v) for k, v in out.items()}


def asset_grids() -> tuple[np.ndarray, np.ndarray]:
    """24 grids side by side: points (n, 3) and triangles (t, 3), grid-major (the parts of
    every run are whole grids)."""
    from assetjump.animation import Topology
    from assetjump.testing.synthetic import grid_topology

    per = ASSET_POINTS // 24
    rest, counts, idx = grid_topology(per)
    tri = Topology(counts, idx).triangles()
    pts = np.concatenate([rest + np.float32([k, 0, 0]) for k in range(24)])
    tris = np.concatenate([tri + k * per for k in range(24)])
    return pts.astype(np.float32), tris.astype(np.int32)


def make_source(path: Path, n_parts: int) -> list:
    """The grids as a source asset of ``n_parts`` textured mesh nodes (1: one mesh holding
    them all), each with normals, UVs and a material; returns its Part table."""
    from assetjump.animation import Part

    pts, tris = asset_grids()
    doc: dict = {"asset": {"version": "2.0", "copyright": "benchmark"}, "scene": 0,
                 "scenes": [{"nodes": list(range(n_parts))}], "meshes": [], "nodes": [],
                 "materials": []}
    b = Builder(doc)
    per, per_t = len(pts) // n_parts, len(tris) // n_parts
    parts = []
    for k in range(n_parts):
        p = pts[k * per:(k + 1) * per]
        prim = {"attributes": {
            "POSITION": b.accessor(p, target=ARRAY_BUFFER, minmax=True),
            "NORMAL": b.accessor(np.tile(np.float32([0, 0, 1]), (per, 1)), target=ARRAY_BUFFER),
            "TEXCOORD_0": b.accessor(p[:, :2].copy(), target=ARRAY_BUFFER)},
            "indices": b.accessor((tris[k * per_t:(k + 1) * per_t] - k * per).astype(
                np.uint32).ravel()), "material": k}
        doc["materials"].append({"name": f"m{k}"})
        doc["meshes"].append({"primitives": [prim]})
        doc["nodes"].append({"name": f"part{k}", "mesh": k})
        parts.append(Part(f"part{k}", {"node": k, "mesh": k, "primitive": 0}, k * per,
                          (k + 1) * per, k * per_t, (k + 1) * per_t, k))
    b.write(path, binary=True)
    return parts


def asset_analysis(source: Path, parts: list) -> object:
    """A 12-component, 300-frame analysis of the grids, read from ``source`` as ``parts``."""
    from scipy import sparse

    from assetjump.analysis.result import Analysis, LoopTable
    from assetjump.animation import Topology

    rng = np.random.default_rng(2)
    pts, tris = asset_grids()
    n, c, l = len(pts), 12, 300
    jm = sparse.csr_matrix((np.ones(l), (np.arange(l), (np.arange(l) + 1) % l)), shape=(l, l))
    return Analysis(
        mean=pts, eigenframes=(0.01 * rng.standard_normal((c, n, 3))).astype(np.float32),
        weights=rng.standard_normal((l, c)).astype(np.float32), eigenvalues=np.ones(c),
        explained_variance=np.full(c, 1 / c), velocity_mean=np.zeros((n, 3), np.float32),
        velocity_eigenframes=np.zeros((0, n, 3), np.float32),
        velocity_weights=np.zeros((l, 0), np.float32), normal_mean=None, normal_offsets=None,
        jump_map=jm, loop_table=LoopTable.empty(), errors={}, compression_ratio=1.0, clips=(),
        topology=Topology(np.full(len(tris), 3, np.int32), tris.ravel()),
        times=np.arange(l) / 30.0, frame_rate=30.0, metadata={"source": str(source)},
        parts=tuple(parts))


def whole_asset(folder: Path, repeat: int) -> None:
    """Per-point cost of writing a multi-part asset against the single-mesh path.

    The budget applies to 12 parts of 2,000 points (Matt's parts average 2,300 points,
    Punk's 850); 24 parts of 1,000 are printed as the harder case.
    """
    import json as _json

    runs = []
    for n_parts in (1, 12, 24):
        src = folder / f"source{n_parts}.glb"
        an = asset_analysis(src, make_source(src, n_parts))
        out = folder / f"asset{n_parts}.glb"
        runs.append((n_parts, an, out))
    writes = [lambda r=r: aj.write(r[1], r[2]) for r in runs]
    wall = best(writes, repeat)
    # CPU time as well: on a shared machine the wall clock mostly measures the neighbours
    cpu = best(writes, repeat, time.process_time)
    for n_parts, _, out in runs:  # each really is its source asset, part by part
        raw = out.read_bytes()
        doc = _json.loads(raw[20:20 + struct.unpack_from("<I", raw, 12)[0]])
        assert len(doc["materials"]) == n_parts and doc["asset"]["copyright"] == "benchmark"
    print(f"whole asset: {ASSET_POINTS} points, 12 eigenframes, 300 frames, written into "
          "the source asset (wall / CPU time; the same points each time, so the per-point "
          "ratio is the time ratio):")
    _ratio_rows(runs, wall, cpu)
    whole_asset_read(runs, repeat)


def whole_asset_read(runs: list, repeat: int) -> None:
    """The reading side: the written assets read back, per point against the one mesh.

    ``aj.read`` reads every part mesh (12 or 24 morph meshes driven by one weights
    channel each, 300 frames) jointly, as a whole multi-part animated asset is read;
    ``aj.read_analysis`` restores the analysis and its part table.
    """
    for name, fn in (("aj.read", aj.read), ("aj.read_analysis", aj.read_analysis)):
        reads = [lambda r=r, fn=fn: fn(r[2]) for r in runs]
        wall = best(reads, repeat)
        cpu = best(reads, repeat, time.process_time)
        print(f"whole asset read back with {name} (wall / CPU time):")
        _ratio_rows(runs, wall, cpu)


def _ratio_rows(runs: list, wall: list[float], cpu: list[float]) -> None:
    """The one-mesh row, then each many-part row as a per-point ratio to it."""
    print(f"  1 mesh                             {wall[0] * 1e3:8.1f} / {cpu[0] * 1e3:.1f} ms")
    for (n_parts, _, _), t, c in zip(runs[1:], wall[1:], cpu[1:]):
        ratio, cpu_ratio = t / wall[0], c / cpu[0]
        verdict = ""
        if n_parts == ASSET_PARTS:
            ok = min(ratio, cpu_ratio) <= ASSET_BUDGET
            verdict = f" (budget {ASSET_BUDGET}x: {'ok' if ok else 'OVER'})"
        print(f"  {n_parts:2d} parts of {ASSET_POINTS // n_parts:5d} points         "
              f"{t * 1e3:8.1f} / {c * 1e3:.1f} ms   per-point ratio {ratio:.2f} / "
              f"{cpu_ratio:.2f}{verdict}")


if __name__ == "__main__":
    main()

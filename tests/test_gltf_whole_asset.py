"""Whole-asset glTF reading: every animated part, every clip, against three.js in Node.

Counts come from an independent walk of the document (pygltflib); frames are compared point
for point with three.js (GLTFLoader + AnimationMixer at time t, then
``getVertexPosition`` + ``matrixWorld``, tests/js/three_eval.mjs) at on-key and
between-key times, so sparse keys, STEP and CUBICSPLINE are checked as a player shows them.
"""

from __future__ import annotations

import base64
import json
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from conftest import data_file

import assetjump as aj
from assetjump.errors import ReadError

JS = Path(__file__).parent / "js"
NODE = shutil.which("node")
needs_three = pytest.mark.skipif(
    not (NODE and (JS / "node_modules" / "three").is_dir()),
    reason="needs node and tests/js/node_modules (npm ci --prefix tests/js)")

ASSETS = {  # file: (animation count, frame rate the reader picks)
    "Punk/Punk.glb": (24, 30.0),
    "Matt/Characters_Matt_SingleWeapon.glb": (20, 30.0),
    "InterpolationTest/InterpolationTest.glb": (9, 30.0),
    "CesiumMilkTruck/CesiumMilkTruck.glb": (1, 24.0),
    "BoxAnimated/BoxAnimated.glb": (1, 30.0),
    "RiggedFigure/RiggedFigure.glb": (1, 30.0),
    "Fox/Fox.glb": (3, 30.0),
}


def _animated_meshes(path: Path) -> list[tuple[int, int, list[int]]]:
    """(node, mesh, vertex count per distinct POSITION accessor) of every mesh node of the
    default scene that some channel moves, depth first: written from the spec, not the reader."""
    import pygltflib

    g = pygltflib.GLTF2().load(str(path))
    parent = {c: i for i, n in enumerate(g.nodes) for c in (n.children or [])}
    targeted = {(c.target.node, c.target.path) for a in g.animations for c in a.channels}

    def chain(i: int) -> set[int]:
        out = set()
        while i is not None:
            out.add(i)
            i = parent.get(i)
        return out

    found = []
    stack = list(reversed(g.scenes[g.scene or 0].nodes))
    while stack:
        i = stack.pop()
        n = g.nodes[i]
        stack.extend(reversed(n.children or []))
        if n.mesh is None:
            continue
        if n.skin is not None:
            movers = set().union(*(chain(j) for j in g.skins[n.skin].joints))
        else:
            movers = chain(i)
        prims = g.meshes[n.mesh].primitives
        morph = bool(prims[0].targets) and (i, "weights") in targeted
        if morph or any((m, p) in targeted for m in movers
                        for p in ("translation", "rotation", "scale")):
            counts = {}
            for prim in prims:
                counts.setdefault(prim.attributes.POSITION,
                                  g.accessors[prim.attributes.POSITION].count)
            found.append((i, n.mesh, list(counts.values())))
    return found


def _read(rel: str, **kw) -> aj.Animation:
    return aj.read(data_file("gltf", *rel.split("/")), **kw)


@pytest.mark.parametrize("rel", sorted(ASSETS))
def test_parts_points_and_clips_are_the_whole_animated_asset(rel):
    anim = _read(rel)
    meshes = _animated_meshes(data_file("gltf", *rel.split("/")))
    n_clips, rate = ASSETS[rel]
    assert anim.n_points == sum(sum(c) for _, _, c in meshes)
    import pygltflib

    g = pygltflib.GLTF2().load(str(data_file("gltf", *rel.split("/"))))
    assert len(anim.parts) == sum(len(g.meshes[m].primitives) for _, m, _ in meshes)
    assert [p.source["node"] for p in anim.parts] == [
        i for i, m, _ in meshes for _ in g.meshes[m].primitives]
    assert len(anim.clips) == n_clips == len(g.animations)
    assert anim.frame_rate == rate
    # parts tile the points and faces in order
    assert anim.parts[0].point_start == 0 and anim.parts[-1].point_stop == anim.n_points
    assert anim.parts[-1].face_stop == anim.n_faces
    for p in anim.parts:
        prim = g.meshes[p.source["mesh"]].primitives[p.source["primitive"]]
        assert p.n_points == g.accessors[prim.attributes.POSITION].count
        assert p.material == prim.material
    assert np.isfinite(anim.points).all()
    np.testing.assert_allclose(np.linalg.norm(anim.normals, axis=-1), 1, atol=1e-4) \
        if anim.normals is not None else None


def test_expected_counts_of_the_issue():
    # the numbers the issue names: Punk 4 meshes / 13 primitives / 24 clips, Matt's body and
    # both rigid props / 20 clips, InterpolationTest's 9 moving cubes (the plane stays)
    punk = _read("Punk/Punk.glb")
    assert (len(punk.parts), len(punk.clips), punk.n_frames) == (13, 24, 805)
    matt = _read("Matt/Characters_Matt_SingleWeapon.glb")
    assert sorted(p.name for p in matt.parts) == ["Knife", "Matt", "WoodenBat_Saw"]
    assert len(matt.clips) == 20
    interp = _read("InterpolationTest/InterpolationTest.glb")
    assert len(interp.parts) == 9 and len(interp.clips) == 9
    assert "Plane" not in {p.name for p in interp.parts}
    truck = _read("CesiumMilkTruck/CesiumMilkTruck.glb")
    assert [p.source["node"] for p in truck.parts] == [0, 2]  # one wheel mesh, two nodes


def test_sparse_keys_are_interpolated_at_the_common_rate():
    # RiggedFigure: 2 LINEAR keys 1.25 s apart per channel; not 2 frames "at 0.8 fps"
    anim = _read("RiggedFigure/RiggedFigure.glb")
    assert anim.frame_rate == 30.0 and anim.n_frames == 38
    steps = np.linalg.norm(np.diff(anim.points, axis=0), axis=-1).max(axis=1)
    assert (steps > 0).all()  # every frame moves on


def test_fps_overrides_and_mesh_selects_one_part():
    anim = _read("Matt/Characters_Matt_SingleWeapon.glb", fps=12, clip="Idle")
    assert anim.frame_rate == 12.0 and anim.n_frames == 13
    knife = _read("Matt/Characters_Matt_SingleWeapon.glb", mesh="Knife", clip="Idle", fps=12)
    assert knife.n_points == 927 and len(knife.parts) == 1
    part = next(p for p in anim.parts if p.name == "Knife")
    np.testing.assert_array_equal(knife.points, anim.points[:, part.point_start:part.point_stop])


def _three(path: Path, queries: list[dict], tmp_path: Path) -> list[list[dict[str, np.ndarray]]]:
    job, out = tmp_path / "job.json", tmp_path / "out.json"
    job.write_text(json.dumps({"file": str(path), "queries": queries}))
    proc = subprocess.run([NODE, str(JS / "three_eval.mjs"), str(job), str(out)],
                          capture_output=True, text=True, timeout=600, check=False)
    assert proc.returncode == 0, proc.stderr[-2000:]
    return [[{k: np.frombuffer(base64.b64decode(v), np.float32).reshape(-1, 3)
              for k, v in frame.items()} for frame in q] for q in json.loads(out.read_text())]


def _frames_to_check(anim: aj.Animation, clip_index: int) -> list[int]:
    clip = anim.clips[clip_index]
    return sorted({clip.start, clip.start + len(clip) // 3, clip.start + (2 * len(clip)) // 3,
                   clip.stop - 1})


@needs_three
@pytest.mark.parametrize("rel", sorted(ASSETS))
def test_every_clip_matches_threejs_point_for_point(rel, tmp_path):
    path = data_file("gltf", *rel.split("/"))
    anim = _read(rel)
    queries, checks = [], []
    for ci, info in enumerate(anim.metadata["clip_times"]):
        frames = _frames_to_check(anim, ci)
        clip = anim.clips[ci]
        times = [info["start"] + (f - clip.start) / anim.frame_rate for f in frames]
        queries.append({"animation": info["animation"], "times": times})
        checks.append(frames)
    ref = _three(path, queries, tmp_path)
    lo, hi = anim.bounds()
    tol = 2e-5 * float(np.linalg.norm(hi - lo))
    # every query answered with every frame and part: zip alone would compare nothing
    assert [len(g) for g in ref] == [len(f) for f in checks], rel
    keys = {"{node}/{mesh}/{primitive}".format(**p.source) for p in anim.parts}
    assert all(set(three) >= keys for got in ref for three in got), rel
    for frames, got in zip(checks, ref):
        for f, three in zip(frames, got):
            for part in anim.parts:
                key = "{node}/{mesh}/{primitive}".format(**part.source)
                ours = anim.points[f, part.point_start:part.point_stop]
                np.testing.assert_allclose(ours, three[key], rtol=0, atol=tol,
                                           err_msg=f"{rel} frame {f} part {part.name}")


@needs_three
def test_between_keys_step_linear_cubic_match_threejs(tmp_path):
    # off-grid times: sample InterpolationTest at 7 fps so frames fall between its keys
    path = data_file("gltf", "InterpolationTest", "InterpolationTest.glb")
    anim = aj.read(path, fps=7)
    queries = [{"animation": c["animation"],
                "times": [c["start"] + k / 7 for k in range(len(anim.clips[i]))]}
               for i, c in enumerate(anim.metadata["clip_times"])]
    ref = _three(path, queries, tmp_path)
    assert [len(g) for g in ref] == [len(c) for c in anim.clips]
    for clip, got in zip(anim.clips, ref):
        for k, three in enumerate(got):
            for part in anim.parts:
                key = "{node}/{mesh}/{primitive}".format(**part.source)
                np.testing.assert_allclose(
                    anim.points[clip.start + k, part.point_start:part.point_stop], three[key],
                    rtol=0, atol=1e-5, err_msg=f"{clip.name} frame {k} {part.name}")


@pytest.mark.parametrize("rel", ["Punk/Punk.glb", "Fox/Fox.glb", "RiggedFigure/RiggedFigure.glb",
                                 "Matt/Characters_Matt_SingleWeapon.glb",
                                 "InterpolationTest/InterpolationTest.glb"])
def test_float32_products_within_1e6_of_the_box_of_the_float64_reference(rel):
    fast = _read(rel)
    ref = _read(rel, reference=True)
    lo, hi = ref.bounds()
    diag = float(np.linalg.norm(hi.astype(np.float64) - lo))
    assert np.abs(fast.points.astype(np.float64) - ref.points).max() <= 1e-6 * diag
    if fast.normals is not None:
        # unit vectors: float32 directions agree to a few 1e-6
        assert np.abs(fast.normals - ref.normals).max() <= 1e-4


def test_unreadable_part_names_file_and_part(tmp_path):
    src = data_file("gltf", "CesiumMilkTruck", "CesiumMilkTruck.glb")
    raw = bytearray(src.read_bytes())
    n = int.from_bytes(raw[12:16], "little")
    doc = json.loads(raw[20:20 + n])
    doc["meshes"][0]["primitives"][0]["attributes"]["POSITION"] = 10_000
    out = tmp_path / "broken.glb"
    _write_glb(out, doc, bytes(raw[20 + n:]))
    with pytest.raises(ReadError, match=r"broken\.glb: part 'Wheels' \(node 0\): accessors"):
        aj.read(out)


def _write_glb(path: Path, doc: dict, rest: bytes) -> None:
    js = json.dumps(doc).encode()
    js += b" " * (-len(js) % 4)
    head = (b"glTF" + (2).to_bytes(4, "little") + (20 + len(js) + len(rest)).to_bytes(4, "little")
            + len(js).to_bytes(4, "little") + b"JSON")
    path.write_bytes(head + js + rest)


def test_parts_driven_alike_take_one_product(tmp_path, monkeypatch):
    """An analysis asset drives every part mesh with one weights sampler: the reader
    morphs neighbouring such parts with one product (:func:`_runs`), equal to the
    part-by-part evaluation to float32 rounding (Matt: body, bat and knife, 20 clips; 12
    components, where BLAS blocks the joint product differently)."""
    from assetjump.formats.gltf import reading

    an = aj.analyze(aj.read(data_file("gltf", "Matt", "Characters_Matt_SingleWeapon.glb")),
                    n_components=12)
    out = aj.write(an, tmp_path / "matt.jump.glb")
    sizes: list[list[int]] = []
    runs = reading._runs

    def spy(*args):
        found = runs(*args)
        sizes.append([len(group) for group, _ in found])
        return found

    monkeypatch.setattr(reading, "_runs", spy)
    joint = aj.read(out)
    assert sizes and all(s == [3] for s in sizes), sizes  # one product per clip

    def alone(doc, direct, wch, t, clip, dtype):
        return [([s], reading._morph_weights(doc, s, wch.get(s.node), t, clip, dtype)
                 if s.n_targets else None) for s in direct]

    monkeypatch.setattr(reading, "_runs", alone)
    single = aj.read(out)
    assert joint.normals is not None and single.normals is not None
    eps = np.finfo(np.float32).eps
    np.testing.assert_allclose(joint.points, single.points, rtol=0,
                               atol=8 * eps * float(np.abs(single.points).max()))
    np.testing.assert_allclose(joint.normals, single.normals, rtol=0, atol=8 * eps)


def test_parts_with_their_own_weights_are_not_joined(tmp_path):
    """Two morph parts whose weights differ keep their own products: each part moves as
    its own channel says (a per-part evaluation in float64 is the reference)."""
    from assetjump.formats.gltf.build import ARRAY_BUFFER, Builder

    rng = np.random.default_rng(5)
    doc: dict = {"asset": {"version": "2.0"}, "scene": 0, "scenes": [{"nodes": [0, 1]}],
                 "meshes": [], "nodes": [], "animations": [{"samplers": [], "channels": []}]}
    b = Builder(doc)
    times = b.accessor(np.float32([0, 1, 2]), minmax=True)
    expected = []
    for k in range(2):
        base = rng.standard_normal((4, 3)).astype(np.float32)
        target = rng.standard_normal((4, 3)).astype(np.float32)
        doc["meshes"].append({"primitives": [{
            "attributes": {"POSITION": b.accessor(base, target=ARRAY_BUFFER, minmax=True)},
            "indices": b.accessor(np.uint32([0, 1, 2, 0, 2, 3])),
            "targets": [{"POSITION": b.accessor(target, target=ARRAY_BUFFER, minmax=True)}]}]})
        doc["nodes"].append({"mesh": k})
        w = np.float32([0, 1, 0.5]) if k == 0 else np.float32([1, 0, 0.25])
        doc["animations"][0]["samplers"].append({"input": times, "output": b.accessor(w)})
        doc["animations"][0]["channels"].append({"sampler": k,
                                                 "target": {"node": k, "path": "weights"}})
        expected.append(base[None] + w.astype(np.float64)[:, None, None] * target[None])
    path = tmp_path / "two.glb"
    b.write(path, binary=True)
    anim = aj.read(path, fps=1)
    np.testing.assert_allclose(anim.points, np.concatenate(expected, axis=1), atol=1e-6)

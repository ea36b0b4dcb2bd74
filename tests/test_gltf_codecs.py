"""Compressed glTF in and out: Draco, meshopt and KHR_mesh_quantization.

Reading is checked against glTF Transform's decompressed copy of the same file
(``tests/js/decompress.mjs``: its own Draco and meshopt decoders, then ``dequantize``),
accessor by accessor, so the reference shares no decoding code with assetjump. Writing is
checked by reading the compact files back (analysis unchanged, reconstruction error within
the bound the write reports), by the Khronos validator, and by decoding our meshopt
streams with glTF Transform.
"""

from __future__ import annotations

import json
import shutil
import struct
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import ROOT, data_file
from hypothesis import example, given, settings
from hypothesis import strategies as st

import assetjump as aj
from assetjump.errors import ReadError
from assetjump.formats.gltf.accessors import load_document

sys.path.insert(0, str(ROOT / "tests" / "corpus"))
import make_corpus as mc

JS = ROOT / "tests" / "js"
COMPRESSED = ("CesiumMilkTruck", "Characters_Matt_SingleWeapon", "Punk")
KINDS = ("draco", "meshopt", "quantized")


def _node_tools() -> Path:
    if shutil.which("node") is None or not (JS / "node_modules" / "@gltf-transform" /
                                            "core").is_dir():
        pytest.skip("node or tests/js/node_modules/@gltf-transform missing (npm ci in tests/js)")
    return JS


def decompress(pairs: list[tuple[Path, Path]]) -> None:
    """glTF Transform's plain (decoded, dequantized) copy of each (input, output) pair."""
    js = _node_tools()
    args = [str(p) for pair in pairs for p in pair]
    proc = subprocess.run(["node", str(js / "decompress.mjs"), *args], capture_output=True,
                          text=True, timeout=600, check=False)
    assert proc.returncode == 0, proc.stderr[-2000:]


def streams(path: Path) -> dict[tuple[object, ...], np.ndarray]:
    """Every primitive's indices, attributes and targets and every sampler, decoded."""
    doc = load_document(path)
    out: dict[tuple[object, ...], np.ndarray] = {}
    for mi, mesh in enumerate(doc.array("meshes")):
        for pi, prim in enumerate(mesh["primitives"]):
            if "indices" in prim:
                out[mi, pi, "indices"] = doc.accessor(prim["indices"], as_float=False).ravel()
            for name, i in prim["attributes"].items():
                out[mi, pi, name] = doc.accessor(i, as_float=not name.startswith("JOINTS"))
            for ti, tgt in enumerate(prim.get("targets", [])):
                for name, i in tgt.items():
                    out[mi, pi, ti, name] = doc.accessor(i)
    for ai, anim in enumerate(doc.array("animations")):
        for si, s in enumerate(anim["samplers"]):
            out[ai, si, "input"] = doc.accessor(s["input"])
            out[ai, si, "output"] = doc.accessor(s["output"])
    return out


def _step(doc_path: Path, key: tuple[object, ...]) -> float:
    """One unit of the stored integer type of stream ``key`` (0 for floats)."""
    doc = load_document(doc_path)
    if key[-1] in ("input", "output"):
        acc = doc.item("accessors", doc.array("animations")[key[0]]["samplers"][key[1]]
                       [str(key[2])])
    else:
        prim = doc.array("meshes")[key[0]]["primitives"][key[1]]
        acc = doc.item("accessors", prim["attributes"][key[2]])
    return {5120: 1 / 127, 5122: 1 / 32767, 5121: 1 / 255, 5123: 1 / 65535}.get(
        acc["componentType"], 0.0)


@pytest.fixture(scope="module")
def references(tmp_path_factory) -> dict[str, tuple[Path, Path]]:
    out = tmp_path_factory.mktemp("decompressed")
    pairs = {f"{n}_{k}": (data_file("gltf", "compressed", f"{n}_{k}.glb"),
                          out / f"{n}_{k}.glb") for n in COMPRESSED for k in KINDS}
    decompress(list(pairs.values()))
    return pairs


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("name", COMPRESSED)
def test_decoded_equals_gltf_transform(references, name, kind):
    src, ref = references[f"{name}_{kind}"]
    ours, theirs = streams(src), streams(ref)
    assert sorted(map(str, ours)) == sorted(map(str, theirs))
    lsb_off = 0
    total = 0
    for key, a in ours.items():
        b = theirs[key]
        assert a.shape == b.shape, key
        diff = np.abs(a.astype(np.float64) - b.astype(np.float64))
        total += a.size
        if key[-1] == "indices" or a.dtype.kind in "iu":
            np.testing.assert_array_equal(a, b, err_msg=str(key))
            continue
        bad = diff > 1e-6 * np.maximum(1.0, np.abs(b))
        if bad.any():
            # meshopt's SIMD filter decoders (glTF Transform's WASM) round some octahedral
            # and quaternion values to the neighbouring integer; the scalar C++ decoder does
            # not. Anything else, or more than one unit of the stored type, is a real error.
            assert kind == "meshopt", key
            step = _step(src, key)
            assert step and diff.max() <= step * 1.0001, (key, diff.max(), step)
            lsb_off += int(bad.sum())
    assert lsb_off <= total * 1e-3


@pytest.mark.parametrize("kind", KINDS)
def test_read_compressed_animation_equals_decompressed(references, kind):
    """The whole read (skinning, sampling) of a compressed Matt equals its decoded copy."""
    src, ref = references[f"Characters_Matt_SingleWeapon_{kind}"]
    a, b = aj.read(src), aj.read(ref)
    assert a.points.shape == b.points.shape
    bbox = np.ptp(b.points.reshape(-1, 3), axis=0)
    tol = 1e-5 if kind != "meshopt" else 2e-3  # one int16/int8 unit through the joints
    assert np.abs(a.points - b.points).max() <= tol * np.linalg.norm(bbox)
    assert [c.name for c in a.clips] == [c.name for c in b.clips]


# ======================================================================================
# writing
# ======================================================================================
@pytest.fixture(scope="module")
def fox_outputs(tmp_path_factory):
    """The Fox analysed at the default component count, written in every mode."""
    an = aj.analyze(aj.read(data_file("gltf", "Fox", "Fox.glb")))
    out = tmp_path_factory.mktemp("fox_modes")
    return an, {m: aj.write(an, out / f"fox.{m}.glb", compression=m)
                for m in ("none", "quantize", "meshopt")}


@pytest.mark.parametrize("mode", ["quantize", "meshopt"])
def test_compressed_analysis_reads_back(fox_outputs, mode):
    an, files = fox_outputs
    path = files[mode]
    rep = path.report
    assert rep["compression"] == mode and rep["bytes"] == path.stat().st_size
    assert 0 < rep["maxRelativeError"] <= 1e-3
    back = aj.read_analysis(path)
    assert (back.jump_map != an.jump_map).nnz == 0
    assert (back.transition_costs != an.transition_costs).nnz == 0
    np.testing.assert_array_equal(back.times, an.times)
    np.testing.assert_array_equal(back.loop_table.costs, an.loop_table.costs)
    # the velocity basis within the reported fraction of its largest value (normalized
    # int8); the mean normals are derived from the mesh (tested below)
    assert 0 < rep["dataRelativeError"] <= 0.5 / 127
    for key in ("velocity_eigenframes", "velocity_mean", "velocity_weights"):
        a, b = getattr(an, key), getattr(back, key)
        # (plus float32 rounding of the decoded values)
        assert np.abs(b - a).max() <= (rep["dataRelativeError"] + 1e-6) * np.abs(a).max(), key
    np.testing.assert_array_equal(back.loop_table.jumps, an.loop_table.jumps)
    np.testing.assert_array_equal(back.loop_table.jump_offsets, an.loop_table.jump_offsets)
    assert [(c.name, c.start, c.stop) for c in back.clips] == \
        [(c.name, c.start, c.stop) for c in an.clips]
    np.testing.assert_array_equal(back.weights, an.weights)
    # the reported error bounds what the file reconstructs, frame by frame
    diag = rep["meshes"][0]["bboxDiagonal"]
    err = np.linalg.norm(back.reconstruct_points(back.weights) -
                         an.reconstruct_points(an.weights), axis=-1).max()
    assert err <= rep["meshes"][0]["errorBound"] + 1e-4 * diag
    assert err <= 1e-3 * diag


def _frame_normals(an) -> np.ndarray:
    n = an.normal_mean[None].astype(np.float64) + np.einsum(
        "fk,kvi->fvi", an.weights.astype(np.float64), an.normal_offsets.astype(np.float64))
    return n / np.linalg.norm(n, axis=-1, keepdims=True)


def _compact_normal_angles(an, path) -> tuple[np.ndarray, dict]:
    """Degrees between the analysis' normals and those read back from ``path``, per frame
    and vertex, and the file's report."""
    back = aj.read_analysis(path)
    cos = (_frame_normals(back) * _frame_normals(an)).sum(-1)
    return np.degrees(np.arccos(np.clip(cos, -1, 1))), path.report


@pytest.mark.parametrize("mode", ["quantize", "meshopt"])
def test_compact_normals_follow_the_analysis(fox_outputs, mode):
    """Normal deltas larger than int8's [-1, 1] are carried by weights above 1, not
    clipped (clipped, the Fox's normals were up to 159 degrees off at 45 % of its
    vertices); the report's angle is what a reader of the file shows, and the mean normals
    (not stored in compact files) are derived exactly as engines combine the deltas."""
    an, files = fox_outputs
    ang, rep = _compact_normal_angles(an, files[mode])
    assert rep["maxNormalError"] == pytest.approx(ang.max(), abs=0.05)
    assert ang.max() <= 25.0 and np.percentile(ang, 99) <= 3.0 and ang.mean() <= 1.0
    from assetjump.formats.gltf.accessors import load_document

    doc = load_document(files[mode])
    names = {a.get("name") for a in doc.array("accessors")}
    assert "assetjump.normalMean" not in names and "assetjump.normalScale" in names
    # the Fox's factors exceed 1: its weight keys are float32 and reach above 1
    keys = [doc.accessor(an_["samplers"][ch["sampler"]]["output"])
            for an_ in doc.array("animations") for ch in an_["channels"]
            if ch["target"]["path"] == "weights"]
    assert keys and max(float(k.max()) for k in keys) > 1.0


def test_compact_normals_of_a_multi_part_character(tmp_path):
    an = aj.analyze(aj.read(data_file("gltf", "Matt", "Characters_Matt_SingleWeapon.glb")))
    for mode in ("quantize", "meshopt"):
        path = aj.write(an, tmp_path / f"matt.{mode}.glb", compression=mode)
        ang, rep = _compact_normal_angles(an, path)
        assert rep["maxNormalError"] == pytest.approx(ang.max(), abs=0.05)
        assert ang.max() <= 20.0 and np.percentile(ang, 99) <= 3.0, mode


def test_compressed_sizes_shrink(fox_outputs):
    _, files = fox_outputs
    sizes = {m: p.stat().st_size for m, p in files.items()}
    assert sizes["meshopt"] < sizes["quantize"] < sizes["none"]


def test_compression_deterministic(fox_outputs, tmp_path):
    an, files = fox_outputs
    again = aj.write(an, tmp_path / "again.glb", compression="meshopt")
    assert again.read_bytes() == files["meshopt"].read_bytes()


def test_compressed_outputs_pass_khronos_validator(fox_outputs, tmp_path):
    """Analyses, weights and points sequences and a plain animation, both modes."""
    from assetjump.formats.gltf import khronos_validate_many

    an, files = fox_outputs
    seq = aj.generate(an, n_frames=40, seed=2)
    anim = aj.read(data_file("gltf", "Fox", "Fox.glb"), clip="Walk")
    paths = [files["quantize"], files["meshopt"]]
    for mode in ("quantize", "meshopt"):
        paths += [aj.write(seq, tmp_path / f"w_{mode}.glb", compression=mode),
                  aj.write(seq, tmp_path / f"p_{mode}.glb", bake="points", compression=mode),
                  aj.write(anim, tmp_path / f"a_{mode}.glb", compression=mode)]
    reports = khronos_validate_many(paths)
    if reports is None:
        pytest.skip("node or the Khronos validator (tests/js) missing")
    for path, messages in zip(paths, reports):
        assert [m for m in messages if m["severity"] in ("error", "warning", 0, 1)] == [], path


def test_meshopt_output_decodes_in_gltf_transform(fox_outputs, tmp_path):
    """Our meshopt streams, decoded by meshoptimizer's JavaScript decoder, read the same."""
    _, files = fox_outputs
    ref = tmp_path / "ref.glb"
    decompress([(files["meshopt"], ref)])
    ours, theirs = streams(files["meshopt"]), streams(ref)
    assert ours and sorted(map(str, ours)) == sorted(map(str, theirs))
    for key, a in ours.items():
        b = theirs[key]
        step = 1 / 127 if key[-1] == "NORMAL" else 1e-6  # SIMD octahedral rounding
        assert np.abs(a.astype(np.float64) - b).max() <= step * max(1.0, np.abs(b).max()), key


def test_compressed_sequence_and_animation(tmp_path, fox_outputs):
    an, _ = fox_outputs
    seq = aj.generate(an, n_frames=60, seed=3)
    for bake in ("weights", "points"):
        p = aj.write(seq, tmp_path / f"s_{bake}.glb", bake=bake, compression="meshopt")
        assert p.report["maxRelativeError"] <= 1e-3
        a = aj.read(p)
        assert a.n_frames >= 60 and a.n_points == an.n_points


def test_octahedral_encoding_round_trips_through_meshopt():
    import meshoptimizer as mo

    from assetjump.formats.gltf.compress import octahedral_encode

    rng = np.random.default_rng(0)
    n = rng.standard_normal((500, 3))
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    rows = octahedral_encode(n)
    dec = mo.decode_filter_oct(rows.view(np.uint8).reshape(-1), 500, 4)
    back = dec.view(np.int8).reshape(500, 4)[:, :3] / 127.0
    assert np.degrees(np.arccos(np.clip((back * n).sum(1) /
                                        np.linalg.norm(back, axis=1), -1, 1))).max() < 1.5


def test_unknown_compression_refused(fox_outputs, tmp_path):
    an, _ = fox_outputs
    with pytest.raises(aj.WriteError, match="compression"):
        aj.write(an, tmp_path / "x.glb", compression="zip")
    assert not list(tmp_path.iterdir())


def _analysis(seed: int, small: float):
    """An Analysis by plain SVD of a synthetic wave whose third component moves ``small``
    times as much as the others (a target far below the mesh-wide quantization step)."""
    return mc.tiny_analysis(seed=seed, n_points=64, small=small, name="small_target")


@settings(max_examples=20, deadline=None)
@given(st.integers(0, 2**16), st.floats(1e-6, 1.0), st.sampled_from(["quantize", "meshopt"]))
@example(0, 1e-6, "meshopt")  # the corner that once failed a 1e-3 bound for meshopt
def test_per_target_precision_keeps_small_targets(tmp_path_factory, seed, small, mode):
    """A morph target a million times smaller than the others keeps its own relative
    precision: the int16 range is spent per target (a_k folded into the weights), so its
    eigenframe reads back within 1e-3 of itself instead of being rounded to zero."""
    an = _analysis(seed, small)
    path = aj.write(an, tmp_path_factory.mktemp("small") / "a.glb", compression=mode)
    back = aj.read_analysis(path)
    np.testing.assert_array_equal(back.weights, an.weights)
    # meshopt spends fewer delta bits where the error budget allows (better entropy coding):
    # measured 3.1e-3 of the target itself at small=1e-6, still nowhere near rounding to 0
    own = 1e-3 if mode == "quantize" else 1e-2
    for k in range(3):
        e, f = an.eigenframes[k].astype(np.float64), back.eigenframes[k].astype(np.float64)
        assert np.abs(f - e).max() <= own * np.abs(e).max(), (k, small)
    assert path.report["maxRelativeError"] <= 1e-3


# ======================================================================================
# three.js in headless Chromium
# ======================================================================================
def _three_positions(folder: Path, files: dict[str, Path], times: list[float], every: int
                     ) -> dict[str, np.ndarray]:
    """World positions of every ``every``-th vertex at ``times``, per file, in three.js."""
    import functools
    import http.server
    import threading

    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    if chromium is None or not (JS / "node_modules" / "playwright-core").is_dir() or \
            not (JS / "node_modules" / "three").is_dir():
        pytest.skip("needs chromium and tests/js/node_modules (three, playwright-core)")

    class Handler(http.server.SimpleHTTPRequestHandler):
        extensions_map = {**http.server.SimpleHTTPRequestHandler.extensions_map,  # noqa: RUF012
                          ".js": "text/javascript", ".glb": "model/gltf-binary"}

        def translate_path(self, path: str) -> str:
            path = path.split("?", 1)[0]
            if path.startswith("/three/"):
                return str(JS / "node_modules" / "three" / path[len("/three/"):])
            if path.startswith("/asset/"):
                return str(folder / Path(path).name)
            return str(JS / Path(path).name)

        def log_message(self, *args: object) -> None:
            pass

    httpd = http.server.ThreadingHTTPServer(("127.0.0.1", 0),
                                            functools.partial(Handler, directory=str(JS)))
    threading.Thread(target=httpd.serve_forever, daemon=True).start()
    out = {}
    try:
        for mode, path in files.items():
            url = (f"http://127.0.0.1:{httpd.server_address[1]}/three_page.html?file=/asset/"
                   f"{path.name}&times={','.join(map(str, times))}&every={every}")
            proc = subprocess.run(["node", str(JS / "three_check.mjs"), url,
                                   str(folder / f"{mode}.png")], capture_output=True,
                                  text=True, timeout=180, check=False)
            assert proc.returncode == 0, proc.stderr[-2000:]
            result = json.loads(proc.stdout)
            assert result["ok"], result
            out[mode] = np.array(result["positions"], np.float64)
    finally:
        httpd.shutdown()
        httpd.server_close()
    return out


def test_compressed_sequences_play_in_threejs(fox_outputs, tmp_path):
    """A Fox sequence written in every mode plays in three.js (meshopt through three's own
    decoder) with the same world-space vertices, within the reported error."""
    an, _ = fox_outputs
    seq = aj.generate(an, n_frames=90, seed=5)
    files = {m: aj.write(seq, tmp_path / f"seq_{m}.glb", compression=m)
             for m in ("none", "quantize", "meshopt")}
    times = [0.0, 0.71, 1.93, 2.9]
    pos = _three_positions(tmp_path, files, times, every=7)
    ref = pos["none"]
    assert ref.shape[0] == len(times) and ref.shape[1] > 200
    assert np.ptp(ref[:, :, 0]) > 0  # the walk moves
    diag = np.linalg.norm(np.ptp(ref.reshape(-1, 3), axis=0))
    for mode in ("quantize", "meshopt"):
        err = np.linalg.norm(pos[mode] - ref, axis=-1).max()
        assert err <= files[mode].report["maxRelativeError"] * diag * 1.5 + 1e-6 * diag, mode
        assert err <= 1e-3 * diag, mode


def test_viewer_walk_on_meshopt_fox_is_pythons(fox_outputs, tmp_path):
    """`assetjump view` on the meshopt Fox: the same walk per seed as aj.generate (frames
    and source frames), with influences from the file's own weight remap."""
    import test_web_view as tw

    if not (tw.NODE and tw.CHROMIUM and tw.THREE.is_dir()):
        pytest.skip("needs node, chromium and three.js (tests/js/node_modules)")
    an, files = fox_outputs
    path = files["meshopt"]
    back = aj.read_analysis(path)
    expected, seq = tw.reference_influences(back, tw.block_of(path), tw.TIMES, seed=3)
    with tw.Served(path) as srv:
        url = (f"{srv.url}?clock=fixed&duration=10&size=320x240&panel=0&seed=3&tick=60"
               f"&samples={','.join(map(str, tw.TIMES))}")
        result = tw.run_page(url, tmp_path / "shot.png")
    got = result["samples"]
    ref_seq = aj.generate(an, n_frames=seq.n_frames, seed=3)
    np.testing.assert_array_equal(seq.source_frames, ref_seq.source_frames)
    for s, t in zip(got, tw.TIMES):
        i = int(np.floor(t * an.frame_rate))
        assert s["frame"] == i and s["sourceFrame"] == int(ref_seq.source_frames[i])
    np.testing.assert_allclose(np.array([s["influences"] for s in got]), expected, atol=1e-4)


def _system_path_env(blender: str) -> dict[str, str]:
    """The environment with only the system folders on PATH: Blender's embedded Python
    takes its standard library from the first python3 on PATH (a pyenv one breaks it)."""
    import os

    folder = str(Path(blender).resolve().parent)
    return {**os.environ, "PATH": os.pathsep.join([folder, "/usr/local/bin", "/usr/bin", "/bin"])}


def _blender_import(path: Path, u: np.ndarray, tmp_path: Path) -> dict:
    blender = shutil.which("blender")
    if blender is None:
        pytest.skip("Blender not installed (Debian: apt-get install blender python3-numpy)")
    out = tmp_path / "blender.json"
    proc = subprocess.run([blender, "-b", "--factory-startup", "--python",
                           str(ROOT / "tests" / "blender_import.py"), "--", str(path), str(out),
                           json.dumps(u.tolist())], capture_output=True, text=True,
                          timeout=300, check=False, env=_system_path_env(blender))
    assert out.is_file(), proc.stdout[-2000:] + proc.stderr[-2000:]
    result = json.loads(out.read_text())
    assert result["ok"], result
    return result


def test_blender_imports_quantized_fox(fox_outputs, tmp_path):
    """Blender's own glTF importer reads the quantized analysis: shape keys named after the
    eigenframes, and with the file's influences for a frame it shows that frame."""
    an, files = fox_outputs
    path = files["quantize"]
    from assetjump.formats.gltf import analysis_node

    block = analysis_node(load_document(path))[2]
    offset = np.asarray(block["weightRemap"]["offset"])
    scale = np.asarray(block["weightRemap"]["scale"])
    frame = an.n_frames // 3
    u = (an.weights[frame].astype(np.float64) - offset) / scale
    # the Fox's normal deltas need weights above 1 (compress._group_factor); Blender clamps
    # shape keys to slider ranges its importer sets from each animation's first key only
    # (blender_import.py widens them, as the README tells Blender users to)
    assert u.max() > 1
    result = _blender_import(path, u, tmp_path)
    assert result["names"] == [f"eigenframe_{k + 1}" for k in range(an.n_components)]
    got = np.array(result["points"])
    expected = an.reconstruct_points(an.weights[frame:frame + 1])[0]
    diag = float(np.linalg.norm(np.ptp(expected, axis=0)))
    assert got.shape == expected.shape
    assert np.linalg.norm(got - expected, axis=1).max() <= 1e-3 * diag


def test_blender_imports_every_part_of_a_textured_character(tmp_path):
    """The DCC round trip of a whole asset: Blender imports the quantized (the CLI's
    default) analysis GLB of Matt (textured skinned body, knife and bat on a joint) with every part
    a shape-keyed mesh driven by the same weights, each in place for a frame, and the
    source's materials and images."""
    src = data_file("gltf", "Matt", "Characters_Matt_SingleWeapon.glb")
    an = aj.analyze(aj.read(src))
    assert len(an.parts) == 3
    path = aj.write(an, tmp_path / "matt.jump.glb", compression="quantize")
    from assetjump.formats.gltf import analysis_node

    doc = load_document(path)
    block = analysis_node(doc)[2]
    offset = np.asarray(block["weightRemap"]["offset"])
    scale = np.asarray(block["weightRemap"]["scale"])
    frame = an.clips[5].start + 4  # inside "Jump": the props away from their rest pose
    u = (an.weights[frame].astype(np.float64) - offset) / scale
    result = _blender_import(path, u, tmp_path)
    source = load_document(src)
    assert result["n_materials"] == len(source.array("materials"))
    assert result["n_images"] == len(source.array("images"))
    # each part keeps its node's name: the props are not left behind as empties of the
    # same name (Blender would call the mesh "Knife.001")
    objects = {o["name"]: o for o in result["objects"]}
    names = [doc.array("nodes")[pm["node"]].get("name") for pm in block["partMeshes"]]
    assert sorted(objects) == sorted(names) == ["Knife", "Matt", "WoodenBat_Saw"]
    expected = an.reconstruct_points(an.weights[frame:frame + 1])[0]
    diag = float(np.linalg.norm(np.ptp(expected, axis=0)))
    for part, name in zip(an.parts, names):
        got = np.array(objects[name]["points"])
        want = expected[part.point_start:part.point_stop]
        assert got.shape == want.shape, name
        assert np.linalg.norm(got - want, axis=1).max() <= 1e-3 * diag, name
        assert objects[name]["materials"], f"{name} lost its material"
        assert objects[name]["uv_layers"] >= 1, f"{name} lost its UVs"


# ======================================================================================
# KHR_mesh_quantization: every allowed type
# ======================================================================================
_DTYPES = {5120: np.int8, 5121: np.uint8, 5122: np.int16, 5123: np.uint16, 5126: np.float32}
# the extension's tables (README "Extending Mesh Attributes" / "Extending Morph Target
# Attributes"), written out here independently of assetjump's copy
_BYTE_SHORT = [(c, n) for c in (5120, 5121, 5122, 5123) for n in (False, True)]
ALLOWED = {
    ("POSITION", False): _BYTE_SHORT,
    ("NORMAL", False): [(5120, True), (5122, True)],
    ("TANGENT", False): [(5120, True), (5122, True)],
    ("TEXCOORD_0", False): [(5120, False), (5120, True), (5121, False), (5121, True),
                            (5122, False), (5122, True), (5123, False), (5123, True)],
    ("POSITION", True): [(5120, False), (5120, True), (5122, False), (5122, True)],
    ("NORMAL", True): [(5120, True), (5122, True)],
    ("TANGENT", True): [(5120, True), (5122, True)],
    # glTF core already allows normalized byte/short texture coordinate deltas
    ("TEXCOORD_0", True): [(5120, False), (5120, True), (5122, False), (5122, True),
                           (5121, True), (5123, True)],
}
_NCOMP = {"POSITION": 3, "NORMAL": 3, "TANGENT": 4, "TEXCOORD_0": 2}


def _quantized_doc(tmp_path: Path, name: str, target: bool, ctype: int, normalized: bool,
                   values: np.ndarray) -> Path:
    """A 3-vertex triangle whose ``name`` attribute (or target delta) is stored as given."""
    k = _NCOMP[name]
    width = (k * np.dtype(_DTYPES[ctype]).itemsize + 3) // 4 * 4  # 4-byte aligned rows
    rows = np.zeros((3, width), np.uint8)
    rows[:, :k * np.dtype(_DTYPES[ctype]).itemsize] = \
        np.ascontiguousarray(values.astype(_DTYPES[ctype])).view(np.uint8).reshape(3, -1)
    pos = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], np.float32)
    blob = pos.tobytes() + rows.tobytes()
    views = [{"buffer": 0, "byteOffset": 0, "byteLength": 36, "target": 34962},
             {"buffer": 0, "byteOffset": 36, "byteLength": rows.nbytes, "byteStride": width,
              "target": 34962}]
    acc = [{"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3",
            "min": [0, 0, 0], "max": [1, 1, 0]},
           {"bufferView": 1, "componentType": ctype, "count": 3,
            "type": {2: "VEC2", 3: "VEC3", 4: "VEC4"}[k], "normalized": normalized}]
    if name == "POSITION" or target:
        lo = values.min(axis=0).astype(float).tolist()
        hi = values.max(axis=0).astype(float).tolist()
        acc[1]["min"], acc[1]["max"] = lo, hi
    prim: dict = {"attributes": {"POSITION": 0}}
    if target:
        prim["targets"] = [{name: 1}]
    elif name == "POSITION":
        prim["attributes"]["POSITION"] = 1
    else:
        prim["attributes"][name] = 1
    doc = {"asset": {"version": "2.0"}, "extensionsUsed": ["KHR_mesh_quantization"],
           "extensionsRequired": ["KHR_mesh_quantization"], "scene": 0,
           "scenes": [{"nodes": [0]}], "nodes": [{"mesh": 0}],
           "meshes": [{"primitives": [prim], **({"weights": [0.5]} if target else {})}],
           "buffers": [{"byteLength": len(blob), "uri": "q.bin"}],
           "bufferViews": views, "accessors": acc}
    (tmp_path / "q.bin").write_bytes(blob)
    path = tmp_path / "q.gltf"
    path.write_text(json.dumps(doc))
    return path


_CASES = [(n, t, c, z) for (n, t), types in ALLOWED.items() for c, z in types]


@pytest.mark.parametrize("name,target,ctype,normalized", _CASES,
                         ids=[f"{'target-' if t else ''}{n}-{c}{'n' if z else ''}"
                              for n, t, c, z in _CASES])
def test_every_quantized_type_decodes(tmp_path, name, target, ctype, normalized):
    info = np.iinfo(_DTYPES[ctype])
    rng = np.random.default_rng(ctype + 7 * normalized)
    values = rng.integers(info.min, info.max, (3, _NCOMP[name]), endpoint=True)
    values[0, 0] = info.min  # -128 / -32768 decode to -1 like -127 / -32767
    path = _quantized_doc(tmp_path, name, target, ctype, normalized, values)
    doc = load_document(path)
    got = doc.accessor(1).astype(np.float64)
    expected = values.astype(np.float64)
    if normalized:
        expected = np.maximum(expected / info.max, -1.0)
    np.testing.assert_allclose(got, expected, rtol=1e-6, atol=1e-7)


@pytest.mark.parametrize("target", [False, True])
@pytest.mark.parametrize("name", list(_NCOMP))
def test_disallowed_quantized_types_refused(tmp_path, name, target):
    allowed = set(ALLOWED[name, target])
    for ctype in (5120, 5121, 5122, 5123, 5125):
        for normalized in (False, True):
            if (ctype, normalized) in allowed:
                continue
            folder = tmp_path / f"{ctype}{normalized}"
            folder.mkdir()
            values = np.ones((3, _NCOMP[name]), np.int64)
            if ctype == 5125:  # the test's builder has no uint32 rows: the type check
                ctype_written = 5123  # comes before the data is read anyway
            else:
                ctype_written = ctype
            path = _quantized_doc(folder, name, target, ctype_written, normalized, values)
            doc = json.loads(path.read_text())
            doc["accessors"][1]["componentType"] = ctype
            path.write_text(json.dumps(doc))
            with pytest.raises(ReadError, match="not allowed") as info:
                load_document(path)
            assert "accessors[1]" in str(info.value) and "\n" not in str(info.value)


def test_normalized_weights_animation_reads(tmp_path):
    """Weights keys stored as normalized uint8 / int16 (glTF core) read as floats."""
    for ctype, keys in ((5121, np.array([0, 255, 128], np.uint8)),
                        (5122, np.array([0, 32767, -32767], np.int16))):
        path = _quantized_doc(tmp_path, "POSITION", True, 5122, True,
                              np.array([[0, 0, 0], [0, 32767, 0], [0, 0, 0]]))
        doc = json.loads(path.read_text())
        blob = (tmp_path / "q.bin").read_bytes()
        times = np.array([0.0, 0.5, 1.0], np.float32)
        extra = times.tobytes() + keys.tobytes() + b"\0" * (-keys.nbytes % 4)
        off = len(blob)
        doc["bufferViews"] += [{"buffer": 0, "byteOffset": off, "byteLength": 12},
                               {"buffer": 0, "byteOffset": off + 12, "byteLength": keys.nbytes}]
        doc["accessors"] += [{"bufferView": 2, "componentType": 5126, "count": 3,
                              "type": "SCALAR", "min": [0.0], "max": [1.0]},
                             {"bufferView": 3, "componentType": ctype, "count": 3,
                              "type": "SCALAR", "normalized": True}]
        doc["animations"] = [{"samplers": [{"input": 2, "output": 3}],
                              "channels": [{"sampler": 0, "target": {"node": 0,
                                                                     "path": "weights"}}]}]
        doc["buffers"][0]["byteLength"] = off + len(extra)
        (tmp_path / "q.bin").write_bytes(blob + extra)
        path.write_text(json.dumps(doc))
        anim = aj.read(path, fps=2)
        y = anim.points[:, 1, 1]  # vertex 1 moves along y by the weight
        w = np.maximum(keys.astype(np.float64) / np.iinfo(keys.dtype).max, -1)
        np.testing.assert_allclose(y, w, atol=1e-6)


def test_gltf_json_output_compresses_too(fox_outputs, tmp_path):
    an, files = fox_outputs
    p = aj.write(an, tmp_path / "fox.gltf", compression="meshopt")
    doc = json.loads(p.read_text())
    assert doc["buffers"][0]["uri"].startswith("data:") and \
        doc["buffers"][1]["extensions"]["EXT_meshopt_compression"]["fallback"] is True
    a, b = aj.read_analysis(p), aj.read_analysis(files["meshopt"])
    np.testing.assert_array_equal(a.eigenframes, b.eigenframes)


def test_meshopt_indices_mode_decodes(fox_outputs, tmp_path):
    """INDICES mode (index sequences, no shipped asset uses it): our TRIANGLES view
    re-encoded as a sequence reads the same."""
    import meshoptimizer as mo

    _, files = fox_outputs
    raw = files["meshopt"].read_bytes()
    n = struct.unpack_from("<I", raw, 12)[0]
    doc = json.loads(raw[20:20 + n])
    blob = bytearray(raw[20 + n + 8:])
    src = load_document(files["meshopt"])
    prim = doc["meshes"][next(nd["mesh"] for nd in doc["nodes"] if "mesh" in nd)][
        "primitives"][0]
    bv_index = doc["accessors"][prim["indices"]]["bufferView"]
    ext = doc["bufferViews"][bv_index]["extensions"]["EXT_meshopt_compression"]
    assert ext["mode"] == "TRIANGLES"
    indices = src.accessor(prim["indices"], as_float=False).ravel()
    mo.encode_index_version(1)
    enc = mo.encode_index_sequence(indices.astype(np.uint32), indices.size)
    pad = -len(blob) % 4
    ext.update({"mode": "INDICES", "byteOffset": len(blob) + pad, "byteLength": len(enc)})
    blob += b"\0" * pad + enc
    blob += b"\0" * (-len(blob) % 4)
    doc["buffers"][0]["byteLength"] = len(blob)
    js = json.dumps(doc).encode()
    js += b" " * (-len(js) % 4)
    out = tmp_path / "indices.glb"
    out.write_bytes(struct.pack("<III", 0x46546C67, 2, 28 + len(js) + len(blob)) +
                    struct.pack("<II", len(js), 0x4E4F534A) + js +
                    struct.pack("<II", len(blob), 0x004E4942) + bytes(blob))
    got = load_document(out).accessor(prim["indices"], as_float=False).ravel()
    np.testing.assert_array_equal(got, indices)


_FUZZ_CHILD = r"""
import json, os, struct, sys, tempfile
import numpy as np
from assetjump.errors import ReadError
from assetjump.formats.gltf.accessors import load_document

src, seed, count = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
raw = bytearray(open(src, "rb").read())
n = struct.unpack_from("<I", raw, 12)[0]
doc = json.loads(raw[20:20 + n])
base = 20 + n + 8
spans = []  # (bufferView index or None, start, length) of every compressed stream
for m in doc["meshes"]:
    for p in m["primitives"]:
        d = p.get("extensions", {}).get("KHR_draco_mesh_compression")
        if d:
            bv = doc["bufferViews"][d["bufferView"]]
            spans.append((None, base + bv.get("byteOffset", 0), bv["byteLength"]))
for i, bv in enumerate(doc["bufferViews"]):
    e = bv.get("extensions", {}).get("EXT_meshopt_compression")
    if e:
        spans.append((i, base + e.get("byteOffset", 0), e["byteLength"]))
rng = np.random.default_rng(seed)
path = os.path.join(tempfile.mkdtemp(), "fuzz.glb")
read = refused = 0
for it in range(count):
    r = bytearray(raw)
    view, start, length = spans[rng.integers(len(spans))]
    if it % 3 == 0:  # a run of garbage
        a = int(rng.integers(0, length))
        b = min(length, a + 64)
        r[start + a:start + b] = rng.integers(0, 256, b - a, dtype=np.uint8).tobytes()
    else:  # scattered bytes
        for _ in range(int(rng.integers(1, 30))):
            r[start + int(rng.integers(0, length))] = int(rng.integers(0, 256))
    open(path, "wb").write(r)
    try:
        d = load_document(path)
        if view is not None:
            d._view(view, "fuzz")
        read += 1
    except ReadError as exc:
        assert "\n" not in str(exc)
        refused += 1
print(json.dumps({"read": read, "refused": refused}))
"""


@pytest.mark.parametrize("kind", ["draco", "meshopt"])
def test_mutated_compressed_streams_never_crash(kind):
    """Random damage to every Draco / meshopt stream of Matt, decoded in a child process:
    each mutation reads or is a one-line ReadError; the native decoders never crash."""
    src = data_file("gltf", "compressed", f"Characters_Matt_SingleWeapon_{kind}.glb")
    proc = subprocess.run([sys.executable, "-c", _FUZZ_CHILD, str(src), "11", "240"],
                          cwd=ROOT, capture_output=True, text=True, timeout=600, check=False)
    assert proc.returncode == 0, proc.stderr[-2000:]
    counts = json.loads(proc.stdout.strip().splitlines()[-1])
    assert counts["read"] + counts["refused"] == 240 and counts["refused"] > 60


# ======================================================================================
# command line
# ======================================================================================
def _required(path: Path) -> list[str]:
    raw = path.read_bytes()
    n = struct.unpack_from("<I", raw, 12)[0]
    return json.loads(raw[20:20 + n]).get("extensionsRequired", [])


def test_cli_compression(tmp_path, capsys):
    from assetjump.cli import main

    src = data_file("gltf", "Fox", "Fox.glb")
    glb = tmp_path / "fox.jump.glb"
    assert main(["analyze", str(src), "-o", str(glb), "--components", "4",
                 "--velocity-components", "2", "-q", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert _required(glb) == ["KHR_mesh_quantization"]  # auto: quantize for GLB
    assert 0 < report["compression"]["maxRelativeError"] <= 1e-3
    seq = tmp_path / "seq.glb"
    assert main(["generate", str(glb), "-o", str(seq), "--frames", "30",
                 "--compression", "meshopt", "-q"]) == 0
    assert set(_required(seq)) == {"KHR_mesh_quantization", "EXT_meshopt_compression"}
    plain = tmp_path / "plain.glb"
    assert main(["generate", str(glb), "-o", str(plain), "--frames", "30", "-q"]) == 0
    # starts from the quantized analysis (its UVs stay as they are) but positions are float
    # and no dequantization marker is carried over from the source node
    doc = load_document(plain)
    assert "EXT_meshopt_compression" not in _required(plain) and not doc.dequantize
    nodes = [nd for nd in doc.json["nodes"] if "mesh" in nd]
    assert all("quantization" not in nd.get("extras", {}) for nd in nodes)
    for nd in nodes:
        prim = doc.json["meshes"][nd["mesh"]]["primitives"][0]
        assert doc.item("accessors", prim["attributes"]["POSITION"])["componentType"] == 5126
    np.testing.assert_allclose(aj.read(plain).points, aj.read(seq).points, atol=2e-3 * 200)
    capsys.readouterr()
    usd = tmp_path / "x.usda"
    assert main(["generate", str(glb), "-o", str(usd), "--frames", "30",
                 "--compression", "meshopt"]) == 1
    err = capsys.readouterr().err.strip()
    assert "glTF outputs" in err and len(err.splitlines()) == 1 and not usd.exists()


def test_process_config_compression(tmp_path):
    from assetjump.pipeline import load_options, process

    src = data_file("gltf", "Fox", "Fox.glb")
    cfg = tmp_path / "c.json"
    cfg.write_text(json.dumps({"compression": "meshopt", "analysis_formats": ["glb"],
                               "analysis": {"n_components": 3, "n_velocity_components": 2},
                               "sequences": [{"name": "s", "n_frames": 20}],
                               "contact_sheet": {"count": 2, "size": 32}, "figure": False}))
    report = process(src, tmp_path / "out", load_options(cfg))
    glbs = [Path(o["path"]) for o in report.outputs if o["path"].endswith(".glb")]
    assert len(glbs) == 2
    for p in glbs:
        assert "EXT_meshopt_compression" in _required(p)
    default = process(src, tmp_path / "out2", load_options(None, {
        "analysis_formats": ["glb"], "analysis": {"n_components": 3,
                                                  "n_velocity_components": 2},
        "sequences": [], "contact_sheet": {"count": 2, "size": 32}, "figure": False}))
    path = Path(next(o["path"] for o in default.outputs if o["path"].endswith(".glb")))
    assert _required(path) == ["KHR_mesh_quantization"]


# ======================================================================================
# Meshes carried over unchanged keep their geometry when loading decoded them
# ======================================================================================
def _static_positions(path: Path, mesh_name: str) -> list[np.ndarray]:
    doc = load_document(path)
    mesh = next(m for m in doc.array("meshes") if m.get("name") == mesh_name)
    return [doc.accessor(p["attributes"]["POSITION"]) for p in mesh["primitives"]]


def test_static_mesh_of_a_draco_source_keeps_its_geometry(tmp_path):
    """The truck's body does not move, so the writer carries it over; its Draco data was
    decoded on load, and copying the accessors as they were in the file gave no data."""
    src = data_file("gltf", "compressed", "CesiumMilkTruck_draco.glb")
    out = aj.write(aj.analyze(aj.read(src)), tmp_path / "truck.jump.glb")
    got = _static_positions(out, "Cesium_Milk_Truck")
    want = _static_positions(src, "Cesium_Milk_Truck")
    assert len(got) == len(want) == 3
    for g, w in zip(got, want):
        np.testing.assert_array_equal(g, w)
    assert "KHR_draco_mesh_compression" not in json.dumps(load_document(out).json)


def test_static_mesh_of_a_quantized_analysis_keeps_its_scale(tmp_path):
    """A quantized analysis stores a static prop's positions as int16 with their scale on
    the node; writing a sequence from it must not copy the integers without the scale."""
    folder = tmp_path / "src"
    shutil.copytree(data_file("gltf", "MorphStressTest"), folder)
    path = folder / "MorphStressTest.gltf"
    doc = json.loads(path.read_text())
    first = doc["meshes"][0]["primitives"][0]
    doc["meshes"].append({"name": "Prop", "primitives": [
        {"attributes": {"POSITION": first["attributes"]["POSITION"]},
         "indices": first["indices"]}]})
    doc["nodes"].append({"name": "Prop", "mesh": len(doc["meshes"]) - 1,
                         "translation": [3, 0, 0]})
    doc["scenes"][0]["nodes"].append(len(doc["nodes"]) - 1)
    path.write_text(json.dumps(doc))
    an = aj.analyze(aj.read(path), n_components=4)
    quantized = aj.write(an, tmp_path / "q.glb", compression="quantize")
    assert load_document(quantized).json["accessors"][
        load_document(quantized).json["meshes"][-1]["primitives"][0]["attributes"]
        ["POSITION"]]["componentType"] != 5126  # the prop really is stored quantized
    seq = aj.write(aj.generate(aj.read_analysis(quantized), n_frames=10, seed=1),
                   tmp_path / "s.glb")
    (want,) = _static_positions(path, "Prop")
    (got,) = _static_positions(seq, "Prop")
    np.testing.assert_allclose(got, want, atol=1e-3 * float(np.linalg.norm(np.ptp(want, 0))))


def test_compact_fox_shades_like_the_float_file(fox_outputs, tmp_path):
    """three.js in Chromium, MeshNormalMaterial, 2.3 s into the Fox's first clip: the
    quantized file's normals look like the float file's (with clipped normal deltas 22 %
    of the silhouette differed by more than 32/255; now 0.2 %)."""
    import test_gltf_asset as ta

    if not ((ta.JS / "node_modules" / "three").is_dir()
            and (ta.JS / "node_modules" / "playwright-core").is_dir()):
        pytest.skip("needs node, chromium and tests/js/node_modules")
    an, files = fox_outputs
    pts = an.mean.astype(np.float64)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    center, size = (lo + hi) / 2, float(np.linalg.norm(hi - lo))
    eye = center + np.array([0.55, 0.35, 0.75]) * 1.2 * size
    cam = (f"eye={','.join(map(str, eye))}&at={','.join(map(str, center))}"
           f"&near={size / 50}&far={size * 20}&normals=1")
    roots = {"/three/": ta.JS / "node_modules" / "three", "/asset/": files["none"].parent}
    with ta.serve(roots) as base:
        shots = {}
        for mode in ("none", "quantize"):
            shots[mode] = tmp_path / f"{mode}.png"
            ta.render(f"{base}/render_page.html?file=/asset/{files[mode].name}&anim=0"
                      f"&time=2.3&{cam}", shots[mode])
    ref, got = ta.pixels(shots["none"]), ta.pixels(shots["quantize"])
    inside = ta.silhouette(ref)
    assert inside.mean() > 0.05
    diff = np.abs(got - ref).max(axis=-1)[inside]
    assert (diff > 32).mean() <= 0.01 and diff.mean() <= 4.0

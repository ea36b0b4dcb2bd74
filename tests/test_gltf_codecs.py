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
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import assetjump as aj
from assetjump.errors import ReadError
from assetjump.formats.gltf.accessors import load_document

from conftest import ROOT, data_file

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

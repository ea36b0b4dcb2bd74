"""glTF with the real engines: Fox through analyze -> .glb -> read_analysis -> generate."""

from __future__ import annotations

import shutil

import numpy as np
import pytest

import assetjump as aj
from assetjump.formats import gltf
from assetjump.formats.gltf import validation

VALIDATOR = validation._tools_dir() is not None and shutil.which("node") is not None


@pytest.fixture
def fox_analysis(fox):
    return fox[0]  # conftest's Fox, analysed once per session (c = 8, c* = 4)


@pytest.fixture
def fox_file(fox):
    return fox[1]


def test_fox_analysis_round_trip_gives_same_walk(fox_analysis, fox_file):
    back = aj.read_analysis(fox_file)
    assert [c.name for c in back.clips] == ["Survey", "Walk", "Run"]
    for seed in (0, 7):
        a = aj.generate(fox_analysis, n_frames=2000, seed=seed)
        b = aj.generate(back, n_frames=2000, seed=seed)
        np.testing.assert_array_equal(a.source_frames, b.source_frames)
        np.testing.assert_allclose(a.weights, b.weights, atol=1e-6)
    sched = "Survey:60,Run:60"
    a = aj.generate(fox_analysis, n_frames=240, seed=3, schedule=sched)
    b = aj.generate(back, n_frames=240, seed=3, schedule=sched)
    np.testing.assert_array_equal(a.source_frames, b.source_frames)


def test_fox_extras_carry_the_walk(fox_analysis, fox_file):
    from assetjump.formats.gltf.accessors import load_document
    from assetjump.formats.gltf.extras import analysis_node

    doc = load_document(fox_file)
    block = analysis_node(doc)[2]

    def stored(key: str) -> np.ndarray:  # format 3: accessor "assetjump.<key>"
        i = next(i for i, a in enumerate(doc.json["accessors"])
                 if a.get("name") == f"assetjump.{key}")
        return doc.accessor(i, as_float=False)

    jm = fox_analysis.jump_map.tocsr()
    assert stored("jumpMap.indptr").ravel().tolist() == jm.indptr.tolist()
    assert stored("jumpMap.costs").view("<f8").ravel().tolist() == \
        fox_analysis.transition_costs.data.tolist()
    assert block["jumpMap"]["nnz"] == jm.nnz
    assert block["player"]["history"] == fox_analysis.options.get("history", 3)
    assert block["player"]["rng"]["algorithm"] == "pcg32"
    assert stored("weights").size == fox_analysis.weights.size


@pytest.mark.skipif(not VALIDATOR, reason="node or tests/js/node_modules/gltf-validator missing")
def test_fox_outputs_validate_clean(fox_analysis, fox_file, tmp_path):
    assert gltf.validate(fox_file) == []
    loop = aj.generate(fox_analysis, loop_length=40)
    assert loop.is_loop
    seq = aj.generate(fox_analysis, n_frames=300, seed=1)
    files = [aj.write(loop, tmp_path / "loop.glb"), aj.write(seq, tmp_path / "seq.gltf"),
             aj.write(loop, tmp_path / "loop_pts.glb", bake="points")]
    for f, msgs in zip(files, gltf.khronos_validate_many(files)):
        assert msgs == [] and gltf.extras_messages(f) == [], f.name
    back = aj.read(tmp_path / "loop.glb")
    np.testing.assert_allclose(back.points, aj.reconstruct(fox_analysis, loop).points,
                               atol=1e-3 * np.abs(back.points).max())

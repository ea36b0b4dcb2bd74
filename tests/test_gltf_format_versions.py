"""Stored-analysis layouts of earlier writers still read.

``tests/golden/analysis_v2.*`` were written by the format-version-2 writer (every array of
the analysis as JSON in ``extras.assetjump``), from ``aj.analyze`` of
``synthetic.multi_clip(n_points=150, frames=(24, 18, 14), seed=3)``, next to the same
analysis as npz (the lossless native form, whose layout did not change).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import assetjump as aj
from assetjump.formats.gltf.accessors import load_document
from assetjump.formats.gltf.extras import analysis_node

GOLDEN = Path(__file__).parent / "golden"


@pytest.fixture(scope="module")
def reference():
    return aj.read_analysis(GOLDEN / "analysis_v2.npz")


@pytest.mark.parametrize("mode", ["none", "quantize", "meshopt"])
def test_version_2_files_read(reference, mode):
    path = GOLDEN / f"analysis_v2.{mode}.glb"
    block = analysis_node(load_document(path))[2]
    assert block["formatVersion"] == 2 and isinstance(block["jumpMap"]["data"], list)
    back = aj.read_analysis(path)
    assert (back.jump_map != reference.jump_map).nnz == 0
    assert (back.transition_costs != reference.transition_costs).nnz == 0
    np.testing.assert_array_equal(back.weights, reference.weights)
    np.testing.assert_array_equal(back.times, reference.times)
    for key in ("lengths", "costs", "jump_offsets", "jumps"):
        np.testing.assert_array_equal(getattr(back.loop_table, key),
                                      getattr(reference.loop_table, key))
    assert back.loop_table.max_length == reference.loop_table.max_length
    assert [c.to_json() for c in back.clips] == [c.to_json() for c in reference.clips]
    diag = float(np.linalg.norm(np.ptp(reference.mean, axis=0)))
    tol = 0.0 if mode == "none" else 1e-3 * diag
    err = np.abs(back.reconstruct_points(back.weights) -
                 reference.reconstruct_points(reference.weights)).max()
    assert err <= tol + 1e-5 * diag
    for seed in (0, 7):
        a = aj.generate(back, n_frames=300, seed=seed)
        b = aj.generate(reference, n_frames=300, seed=seed)
        np.testing.assert_array_equal(a.source_frames, b.source_frames)


def test_stored_fields_are_named_accessors(reference, tmp_path):
    """Every field the schema table places in an accessor has one named assetjump.<key>
    in a written file (regular times: the block's timesStart instead)."""
    from assetjump.analysis.schema import FIELDS

    path = aj.write(reference, tmp_path / "a.glb")
    doc = load_document(path)
    block = analysis_node(doc)[2]
    assert block["formatVersion"] == 3
    names = {a.get("name") for a in doc.json["accessors"]}
    keys = [f.gltf.split(":", 1)[1] for f in FIELDS if f.gltf.startswith("accessor:")]
    assert "jumpMap.data" in keys and "weights" in keys
    for key in keys:
        if key == "times" and "timesStart" in block:
            continue
        assert f"assetjump.{key}" in names, key

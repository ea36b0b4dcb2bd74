"""The analysis on real public assets (skipped when ../shared/data is absent)."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import data_file
from scipy.sparse.csgraph import connected_components

import assetjump as aj
from assetjump.analysis import jumpmap


def _read(rel: str) -> aj.Animation:
    return aj.read(data_file(*rel.split("/")))


def _check(an: aj.Analysis) -> None:
    jm = an.jump_map
    np.testing.assert_allclose(np.asarray(jm.sum(axis=1)).ravel(), 1.0, atol=1e-12)
    assert jm.diagonal().max() == 0
    n, _ = connected_components(jm, directed=True, connection="strong")
    assert n == 1
    costs = jumpmap.transition_costs(an)
    for loop in an.loop_table:
        frames = loop.frames()
        assert frames.size == loop.length
        assert np.all(np.asarray(jm[frames, np.roll(frames, -1)]).ravel() > 0)
        assert loop.cost == pytest.approx(sum(costs[s, d] for s, d in loop.jumps), rel=1e-9)


def test_fox_three_clips():
    anim = _read("gltf/Fox/Fox.glb")
    an = aj.analyze(anim)
    _check(an)
    reach = an.diagnostics["clip_reachability"]
    assert reach["clips"] == ["Survey", "Walk", "Run"]
    assert all(all(r) for r in reach["reach"])
    assert an.n_components == 10 and 0 < an.errors["E"] < an.errors["curve"]["E"][0]
    # a clip's last frame is never followed for free by the next clip's first frame
    costs = jumpmap.transition_costs(an).toarray()
    for clip in anim.clips[:-1]:
        i = clip.stop - 1
        assert an.jump_map[i, i + 1] == 0 or costs[i, i + 1] > 0


def test_morph_cube_has_rank_two():
    anim = _read("gltf/AnimatedMorphCube/AnimatedMorphCube.gltf")
    an = aj.analyze(anim)
    _check(an)
    # two morph targets drive the cube: two components reconstruct it exactly
    assert an.n_components == 2
    assert "position_reduced" in an.diagnostics["pca"]
    rec = an.reconstruct_points(an.weights)
    np.testing.assert_allclose(rec, anim.points, atol=1e-4)

"""The motion-quality report (assetjump.synthesis.quality) and the defaults it judges."""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import data_file
from hypothesis import given, settings
from hypothesis import strategies as st

import assetjump as aj
from assetjump.cli import main
from assetjump.synthesis import quality
from assetjump.synthesis.quality import TARGETS, _gram, _longest_few, _rms, quality_report
from assetjump.testing import synthetic

#: the paper's skeleton: no skips or short-cycle removal in the jump map
PAPER = {"min_jump_gap": 0, "min_cycle_seconds": 0.0}


def _brute_longest_few(path, few=3):
    best, at = min(len(path), few), 0
    for a in range(len(path)):
        for b in range(a + 1, len(path) + 1):
            if len(set(path[a:b])) <= few and b - a > best:
                best, at = b - a, a
    return best, at


@settings(max_examples=200, deadline=None)
@given(st.lists(st.integers(0, 5), min_size=1, max_size=40))
def test_longest_window_of_few_frames_equals_brute_force(path):
    got = _longest_few(np.array(path, np.int64))
    want = _brute_longest_few(path)
    assert got[0] == want[0]
    assert len(set(path[got[1]:got[1] + got[0]])) <= 3


def test_weight_space_distance_is_the_geometric_rms():
    an = aj.analyze(synthetic.multi_clip(n_points=200, frames=(30, 25, 20)), n_components=6)
    w = an.weights.astype(np.float64)
    d = w[[3, 40, 60]] - w[[10, 5, 70]]
    pts = an.reconstruct_points(w[[3, 40, 60]]).astype(np.float64) \
        - an.reconstruct_points(w[[10, 5, 70]]).astype(np.float64)
    want = np.sqrt((pts ** 2).sum(axis=2).mean(axis=1))
    np.testing.assert_allclose(_rms(_gram(an), an.n_points, d), want, rtol=1e-4)


def test_report_is_json_and_names_every_target_not_met():
    an = aj.analyze(synthetic.long_performance(), **PAPER)
    rep = quality_report(an)
    json.dumps(rep, allow_nan=False)
    r = rep["random"]
    assert r["frames"] == 10 * an.n_frames and rep["steering"] is None
    assert 0 <= r["coverage"] <= 1 and r["stutter_frames"] >= 1
    for key, t in rep["targets"].items():
        named = any(line.startswith(f"{key} =") for line in rep["failures"])
        assert named == (not t["ok"])
    assert rep["ok"] == (not rep["failures"])
    # this long performance keeps part of itself unshown even with the defaults
    assert not rep["targets"]["coverage"]["ok"]
    assert "coverage" in quality.quality_text(rep)


def test_trap_reproduced_by_the_paper_and_gone_by_default():
    """A clip that only ever bends further: its last frame's only exit is one frame back."""
    anim = synthetic.non_cyclic()
    paper = quality_report(aj.analyze(anim, **PAPER))
    assert paper["random"]["stutter_s"] > 10  # measured 18.1 s of a 20 s probe
    assert any(line.startswith("stutter_s") for line in paper["failures"])
    now = quality_report(aj.analyze(anim))
    assert now["random"]["stutter_s"] <= TARGETS["stutter_s"]
    assert now["random"]["coverage"] >= TARGETS["coverage"]


def test_one_shot_leaves_without_pops_or_ghosts():
    rep = quality_report(aj.analyze(synthetic.one_shot()))
    t = rep["targets"]
    assert t["pops"]["ok"] and t["ghosting"]["ok"] and t["stutter_s"]["ok"], rep["failures"]
    assert rep["steering"]["reached"] == rep["steering"]["pairs"] == 2


def test_fourteen_clips_all_pairs_reached_fast():
    an = aj.analyze(synthetic.weak_clips())
    rep = quality_report(an)
    s = rep["steering"]
    assert s["pairs"] == 14 * 13 and s["reached"] == s["pairs"], s["missed"][:3]
    assert s["p90_excess_s"] <= TARGETS["steer_excess_s"]
    for pair in s["detail"]:
        assert pair["frames"] >= 1 and pair["shortest"] is not None


def test_steering_miss_is_named_with_its_reason():
    an = aj.analyze(synthetic.weak_clips(n_clips=3, n_frames=90))
    rep = quality_report(an, steer_seconds=1 / 30)  # one frame: too short for most pairs
    s = rep["steering"]
    assert s["missed"] and all("not reached within" in m["reason"] for m in s["missed"])
    lines = [f for f in rep["failures"] if f.startswith("steering ")]
    assert len(lines) == len(s["missed"])


def test_punk_death_trap_real():
    """The shared Punk "Death" clip ends in two identical frames: 267 s of ping-pong."""
    path = data_file("gltf", "Punk", "Punk.glb")
    anim = aj.read(path, clip="Death")
    paper = quality_report(aj.analyze(anim, **PAPER))
    assert paper["random"]["stutter_s"] > 5
    now = quality_report(aj.analyze(anim))
    assert now["random"]["stutter_s"] <= TARGETS["stutter_s"]


def test_matt_every_clip_pair_reached_real():
    """78 of Matt's 380 clip pairs were never reached when steering planned to the jump's
    target instead of where the blend lets the walk continue."""
    an = aj.analyze(aj.read(data_file("gltf", "Matt", "Characters_Matt_SingleWeapon.glb")))
    s = quality_report(an)["steering"]
    assert s["pairs"] == 380 and s["reached"] == 380, s["missed"][:3]
    assert s["p90_excess_s"] <= TARGETS["steer_excess_s"]


def test_cli_analyze_prints_the_report(tmp_path, capsys):
    src = tmp_path / "multi.npz"
    aj.write(synthetic.multi_clip(n_points=150, frames=(30, 25, 20)), src)
    out = tmp_path / "a.jump.glb"
    assert main(["analyze", str(src), "-o", str(out)]) == 0
    text = capsys.readouterr().out
    assert "quality     random play 750 frames" in text and "clip pairs reached" in text
    assert main(["analyze", str(src), "-o", str(out), "--json"]) == 0
    rep = json.loads(capsys.readouterr().out)
    q = rep["analysis"]["quality"]
    assert q["random"]["frames"] == 750 and q["steering"]["pairs"] == 6
    assert main(["analyze", str(src), "-o", str(out), "--json", "--no-quality"]) == 0
    assert "quality" not in json.loads(capsys.readouterr().out)["analysis"]


def test_report_of_a_read_back_analysis_is_the_same(tmp_path):
    an = aj.analyze(synthetic.multi_clip(n_points=150, frames=(30, 25, 20)))
    back = aj.read_analysis(aj.write(an, tmp_path / "a.jump.glb"))
    a, b = quality_report(an), quality_report(back)
    assert a["random"]["stutter_frames"] == b["random"]["stutter_frames"]
    assert a["random"]["coverage"] == b["random"]["coverage"]
    assert a["steering"]["detail"] == b["steering"]["detail"]


@pytest.mark.parametrize("name", ["ending_in_pose", "weak_clips", "one_shot", "non_cyclic",
                                  "long_performance"])
def test_quality_cases_are_deterministic_animations(name):
    make = synthetic.quality_cases()[name]
    a, b = make(), make()
    assert a.n_frames >= 60 and np.array_equal(a.points, b.points)

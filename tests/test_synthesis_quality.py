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

#: the paper's skeleton: none of issue 19's jump-map additions
PAPER = {"min_jump_gap": 0, "min_cycle_seconds": 0.0, "min_cycle_motion": 0.0,
         "min_run_seconds": 0.0}
#: the jump-map defaults of the session before the whole-asset trap was found
BEFORE_TRAP = {"min_cycle_motion": 0.0, "min_run_seconds": 0.0}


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


def _brute_trap(path, jump_at, window, gap, kept):
    n = len(path)
    bad = []
    for s in range(n - window + 1):
        k = sum(1 for p in jump_at if s <= p < s + window)
        d = len(set(path[s:s + window]))
        bad.append(k > window / gap and d <= window / 4 and 2 * d < kept)
    best, at, run = 0, 0, 0
    for s, b in enumerate(bad):
        run = run + 1 if b else 0
        if b and run - 1 + window > best:
            best, at = run - 1 + window, s - run + 1
    return best, at


@settings(max_examples=200, deadline=None)
@given(st.lists(st.integers(0, 6), min_size=2, max_size=60), st.data())
def test_trap_window_equals_brute_force(path, data):
    n = len(path)
    jump_at = sorted(set(data.draw(st.lists(st.integers(0, n - 1), max_size=n))))
    window = data.draw(st.integers(2, n))
    gap = data.draw(st.sampled_from([1.0, 1.5, 2.0, 3.0]))
    kept = data.draw(st.integers(1, 20))
    got = quality._trap(np.array(path, np.int64), np.array(jump_at, np.int64), window, gap,
                        kept)
    assert got == _brute_trap(path, jump_at, window, gap, kept)


def test_a_loop_is_no_trap_and_churn_among_few_frames_is():
    loop = np.tile(np.arange(30), 20)                 # a 30-frame cycle, one jump a cycle
    at = np.arange(0, loop.size, 30)
    assert quality._trap(loop, at, 120, 7.5, 600) == (0, 0)
    rng = np.random.default_rng(0)
    churn = rng.integers(0, 18, 600)                  # 18 frames, a jump every 5 frames
    at = np.arange(0, 600, 5)
    length, start = quality._trap(churn, at, 120, 7.5, 600)
    assert length >= 580 and start <= 20


def test_weight_space_distance_is_the_geometric_rms():
    an = aj.analyze(synthetic.multi_clip(n_points=200, frames=(30, 25, 20)), n_components=6)
    w = an.weights.astype(np.float64)
    d = w[[3, 40, 60]] - w[[10, 5, 70]]
    pts = an.reconstruct_points(w[[3, 40, 60]]).astype(np.float64) \
        - an.reconstruct_points(w[[10, 5, 70]]).astype(np.float64)
    want = np.sqrt((pts ** 2).sum(axis=2).mean(axis=1))
    np.testing.assert_allclose(_rms(_gram(an), an.n_points, d), want, rtol=1e-4)


def test_report_is_json_and_names_every_target_not_met():
    an = aj.analyze(synthetic.ending_in_pose(), **PAPER)
    rep = quality_report(an)
    json.dumps(rep, allow_nan=False)
    r = rep["random"]
    assert r["frames"] == 10 * an.n_frames and rep["steering"] is None
    assert 0 <= r["coverage"] <= 1 and r["stutter_frames"] >= 1
    for key, t in rep["targets"].items():
        named = any(line.startswith(f"{key} =") for line in rep["failures"])
        assert named == (not t["ok"])
    assert rep["ok"] == (not rep["failures"])
    assert not rep["ok"]  # the paper's rules fail this case (see the README's table)
    assert "coverage" in quality.quality_text(rep) and "trap" in quality.quality_text(rep)


def test_stutter_is_not_judged_on_a_three_frame_input():
    # OpenUSD's blendshapes.usda has 3 frames: any window shows at most 3 distinct frames
    src = data_file("usd", "openusd", "blendshapes.usda")
    an = aj.analyze(aj.read(src))
    assert an.n_frames == 3
    rep = quality_report(an)
    assert rep["random"]["stutter_s"] > TARGETS["stutter_s"]
    assert rep["targets"]["stutter_s"]["ok"] and not rep["failures"]


def test_trap_reproduced_by_the_paper_and_gone_by_default():
    """A clip that only ever bends further: its last frame's only exit is one frame back."""
    anim = synthetic.non_cyclic()
    paper = quality_report(aj.analyze(anim, **PAPER))
    assert paper["random"]["stutter_s"] > 10  # measured 18.1 s of a 20 s probe
    assert paper["random"]["trap_s"] > 10
    assert any(line.startswith("stutter_s") for line in paper["failures"])
    now = quality_report(aj.analyze(anim))
    assert now["ok"], now["failures"]  # before holds: ghosting 84% (a long crossfade back)


def test_ending_in_pose_trap_reproduced_by_the_paper_and_gone_by_default():
    """Waves, then decelerates into a pose it never had: the paper's jump map sends the
    held tail a few frames back again and again (the walk churns there)."""
    anim = synthetic.ending_in_pose()
    paper = quality_report(aj.analyze(anim, **PAPER))
    assert paper["random"]["trap_s"] > 10, paper["random"]  # measured 34.4 s of 40 s
    assert any(line.startswith("trap_s") for line in paper["failures"])
    now = quality_report(aj.analyze(anim))
    assert now["ok"], now["failures"]  # before holds: pops 1.45, coverage 71%, ghosting 1.2%


def test_holds_keep_one_shots_free_of_ghosts_and_pops():
    """Far jumps hold both poses and ease; crossfades never blend streams further apart than
    the largest natural step, and every output step stays within 1.25 of it."""
    from assetjump.synthesis import blending
    from assetjump.synthesis.walk import base_for

    for make in (synthetic.non_cyclic, synthetic.ending_in_pose, synthetic.one_shot):
        an = aj.analyze(make())
        rep = quality_report(an)
        r = rep["random"]
        assert r["ghost_frames"] == 0 and r["pops"] <= TARGETS["pops"], (make.__name__, r)
        seq = aj.generate(an, n_frames=600, seed=1)
        tr = seq.transitions
        base = base_for(an)
        hold = blending.holds(base.w64, base.navail, tr["from"], tr["to"], 3, "crossfade",
                              top=base.top, natural=base.natural)
        for t, h in zip(tr, hold):
            if h and t["start"] + t["blend"] < seq.n_frames:
                # the walk goes on at the target after a hold (no frames skipped)
                assert seq.source_frames[t["start"] + t["blend"]] == t["to"]
        # the one-bend clips leave their end only by holds (one_shot's idle rarely needs one)
        assert hold.any() or make is synthetic.one_shot, make.__name__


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
    """The shared Punk "Death" clip ends in two identical frames: 267 s of ping-pong on the
    body mesh alone; the whole character churns among its last frames (trap 10.4 s of an
    11 s probe) with the paper's rules."""
    path = data_file("gltf", "Punk", "Punk.glb")
    anim = aj.read(path, clip="Death")  # the whole character (4 meshes), as a user reads it
    paper = quality_report(aj.analyze(anim, **PAPER))
    assert paper["random"]["trap_s"] > 5, paper["random"]
    now = quality_report(aj.analyze(anim))
    assert now["ok"], now["failures"]  # before holds: ghosting 55-65%


@pytest.fixture(scope="module")
def matt():
    return aj.read(data_file("gltf", "Matt", "Characters_Matt_SingleWeapon.glb"))


def test_matt_whole_trap_real(matt):
    """Whole Matt (3 parts, 20 clips): random play stayed in the held pose of "Duck" (31
    distinct frames in 20 s, a jump every 1-12 frames); the trap measure sees it, the
    defaults remove it."""
    before = aj.analyze(matt, **BEFORE_TRAP)
    rep = quality_report(before, steering=False)
    assert rep["random"]["trap_s"] > 10, rep["random"]["trap_s"]  # measured 53.7 s
    assert any(line.startswith("trap_s") for line in rep["failures"])
    seq = aj.generate(before, seconds=20, seed=3)
    late = seq.source_frames[60:]
    assert len(set(late[late >= 0].tolist())) < 40
    an = aj.analyze(matt)
    for seed in (0, 1, 2, 3, 7):
        r = quality_report(an, seed=seed, steering=False)["random"]
        assert r["trap_s"] == 0, (seed, r["trap_s"])
    seq = aj.generate(an, seconds=20, seed=3)
    late = seq.source_frames[60:]
    assert len(set(late[late >= 0].tolist())) > 100  # measured 173


def test_matt_every_clip_pair_reached_real(matt):
    """78 of Matt's 380 clip pairs were never reached when steering planned to the jump's
    target instead of where the blend lets the walk continue; 190 when a bridge left from
    a clip's second frame (a blend frame the walk never stands on)."""
    rep = quality_report(aj.analyze(matt))
    s = rep["steering"]
    assert s["pairs"] == 380 and s["reached"] == 380, s["missed"][:3]
    assert s["p90_excess_s"] <= TARGETS["steer_excess_s"]
    assert rep["targets"]["pops"]["ok"] and rep["targets"]["trap_s"]["ok"], rep["failures"]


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

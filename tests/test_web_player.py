"""The web player's walk (assetjump/web/player.js, run in Node) equals ``aj.generate``.

Every comparison runs the Python engine in this process and the JavaScript module on the
analysis GLB written from the same analysis, so the tests follow the engine wherever it
goes (no copied numbers). Exact equality is required: source frames, blended weights
(float32 bits) and transitions.
"""

from __future__ import annotations

import base64
import json
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

import assetjump as aj
from assetjump.errors import SynthesisError
from assetjump.synthesis import PCG32
from assetjump.testing import synthetic

ROOT = Path(__file__).parents[1]
JS = Path(__file__).parent / "js"
NODE = shutil.which("node")
pytestmark = pytest.mark.skipif(NODE is None, reason="needs node (Node.js 18+)")

N = 10_000


def run_node(tmp_path: Path, job: dict) -> dict:
    job_path = tmp_path / f"job{len(list(tmp_path.glob('job*.json')))}.json"
    out_path = job_path.with_suffix(".out.json")
    job_path.write_text(json.dumps(job))
    proc = subprocess.run([NODE, str(JS / "simulate.mjs"), str(job_path), str(out_path)],
                          capture_output=True, text=True, timeout=300, check=False)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return json.loads(out_path.read_text())


def decode(case: dict, n: int) -> tuple[np.ndarray, np.ndarray]:
    assert "error" not in case, case
    sf = np.frombuffer(base64.b64decode(case["sourceFrames"]), np.int32)
    w = np.frombuffer(base64.b64decode(case["weights"]), np.float32)
    return sf, w.reshape(n, case["nComponents"])


def js_options(kw: dict) -> dict:
    """Python generate() keywords -> simulatePath options (same names, camelCase)."""
    names = {"n_frames": "nFrames", "blend_mode": "blendMode", "max_blend": "maxBlend",
             "loop_length": "loopLength"}
    out = {names.get(k, k): v for k, v in kw.items()}
    if isinstance(out.get("seed"), int) and abs(out["seed"]) > 2**53:
        out["seed"] = str(out["seed"])  # JSON numbers are doubles; JS takes big seeds as text
    if isinstance(out.get("schedule"), list):
        out["schedule"] = [[list(t) if isinstance(t, tuple) else t, n]
                           for t, n in out["schedule"]]
    return out


def assert_same(seq, case: dict, n: int) -> None:
    sf, w = decode(case, n)
    bad = np.flatnonzero(sf != seq.source_frames)
    assert bad.size == 0, f"paths differ first at output {bad[0]} ({bad.size} of {n})"
    # float32 bit equality of the blended weights
    np.testing.assert_array_equal(w.view(np.uint32), seq.weights.view(np.uint32))
    tr = seq.transitions
    got = case["transitions"]
    assert len(got) == len(tr)
    for key in ("from", "to", "start", "blend"):
        np.testing.assert_array_equal([t[key] for t in got], tr[key])
    np.testing.assert_allclose([t["cost"] for t in got], tr["cost"], rtol=0, atol=0)
    if "start" in seq.options:
        assert case["start"] == seq.options["start"]


# -- fixtures ---------------------------------------------------------------------------



@pytest.fixture(scope="module")
def multi(tmp_path_factory):
    an = aj.analyze(synthetic.multi_clip(n_points=300, seed=4), n_components=6,
                    n_velocity_components=3)
    return an, aj.write(an, tmp_path_factory.mktemp("multi") / "multi.jump.glb")


FOX_CASES = [
    {"seed": 0},
    {"seed": 1},
    {"seed": 7},
    {"seed": 2024},
    {"seed": 2**40 + 3},
    {"seed": 5, "blend": "auto"},
    {"seed": 5, "blend_mode": "freeze"},
    {"seed": 6, "blend": "auto", "blend_mode": "freeze", "max_blend": 6},
    {"seed": 8, "blend": 0},
    {"seed": 9, "history": 0},
    {"seed": 9, "history": 8},
    {"seed": 3, "start": "Run"},
    {"seed": 3, "start": 40},
    {"seed": 7, "schedule": "Survey:300,Run:300,Walk:200,Survey"},
    {"seed": 11, "schedule": "Walk:90,Run:45,Survey:120,Walk:60,Run", "blend": "auto"},
    {"seed": 12, "schedule": [("Run", 150), ((10, 60), 200), ("Walk", None)],
     "blend_mode": "freeze"},
]

MULTI_CASES = [
    {"seed": 0},
    {"seed": 3, "schedule": "walk:500,run:400,idle:300,walk"},
    {"seed": 11, "schedule": "idle:50,run:60,walk:70,idle:80,run:90,walk"},
    {"seed": 13, "schedule": [("run", 700), ((0, 40), 500), ("idle", None)], "blend": "auto"},
    {"seed": 17, "schedule": "walk:300,idle", "blend_mode": "freeze", "history": 5},
    {"seed": 2**63 + 12345, "blend": "auto", "blend_mode": "freeze"},
]


@pytest.fixture(scope="module")
def fox_results(fox, tmp_path_factory):
    _, path = fox
    cases = [js_options({"n_frames": N, **c}) for c in FOX_CASES]
    return run_node(tmp_path_factory.mktemp("foxjs"), {"file": str(path), "cases": cases})


@pytest.fixture(scope="module")
def multi_results(multi, tmp_path_factory):
    _, path = multi
    cases = [js_options({"n_frames": N, **c}) for c in MULTI_CASES]
    return run_node(tmp_path_factory.mktemp("multijs"), {"file": str(path), "cases": cases})


# -- the portable stream ----------------------------------------------------------------

def test_pcg32_js_equals_python_and_reference(tmp_path):
    rng = np.random.default_rng(1)
    seeds = [0, 1, 42, 2**32, 2**53 + 1, 2**63, 2**64 - 1,
             *(int(x) for x in rng.integers(0, 2**63, size=40, dtype=np.int64))]
    out = run_node(tmp_path, {"pcg": [{"seed": str(s), "n": 300} for s in seeds]})
    for s, got in zip(seeds, out["pcg"]):
        g = PCG32(s)
        assert got["raw"] == g.random_raw(300).tolist(), s
        assert got["uniform"] == PCG32(s).uniform(300).tolist(), s
    # O'Neill's pcg32-demo (initstate 42, initseq 54): an independent reference
    assert out["pcg"][2]["raw"][:6] == [0xA15C02B7, 0x7B47F409, 0xBA1D3330, 0x83D2F293,
                                        0xBFA4784B, 0xCBED606E]


# -- paths ------------------------------------------------------------------------------

@pytest.mark.parametrize("i", range(len(FOX_CASES)),
                         ids=[json.dumps(c, default=str)[:60] for c in FOX_CASES])
def test_fox_first_10000_frames_equal_generate(fox, fox_results, i):
    an, _ = fox
    seq = aj.generate(an, n_frames=N, **FOX_CASES[i])
    assert seq.options["rng"] == "portable"
    assert_same(seq, fox_results["cases"][i], N)


@pytest.mark.parametrize("i", range(len(MULTI_CASES)),
                         ids=[json.dumps(c, default=str)[:60] for c in MULTI_CASES])
def test_multi_clip_schedules_equal_generate(multi, multi_results, i):
    an, _ = multi
    seq = aj.generate(an, n_frames=N, **MULTI_CASES[i])
    assert_same(seq, multi_results["cases"][i], N)


def test_long_play_stays_equal(fox, tmp_path):
    """300,000 frames: past the engine's 65,536-frame blocks and many survival windows."""
    an, path = fox
    n = 300_000
    kw = {"seed": 99, "blend": "auto"}
    out = run_node(tmp_path, {"file": str(path), "cases": [js_options({"n_frames": n, **kw})]})
    assert_same(aj.generate(an, n_frames=n, **kw), out["cases"][0], n)


def test_paths_really_vary(fox_results, multi_results):
    """Guard against a vacuous equality: the cases jump a lot and differ from each other."""
    paths = [decode(c, N)[0] for c in fox_results["cases"]]
    blended = [i for i, c in enumerate(FOX_CASES) if c.get("blend", 3) != 0]
    assert all(int((paths[i] == -1).sum()) > 100 for i in blended)
    assert int((paths[FOX_CASES.index({"seed": 8, "blend": 0})] == -1).sum()) == 0
    assert len({p.tobytes() for p in paths}) == len(paths)
    assert all(len(c["transitions"]) > 100 for c in fox_results["cases"])
    sched = decode(multi_results["cases"][1], N)[0]
    assert {0, 1, 2} <= set(np.unique(np.searchsorted([80, 140], sched[sched >= 0],
                                                      side="right")).tolist())


BAD = [
    {"schedule": "nosuchclip:10"},
    {"schedule": "Run,Walk:20"},
    {"schedule": ""},
    {"schedule": "Run:0"},
    {"schedule": "150-170:5"},
    {"blend": -1},
    {"blend": "long"},
    {"blend_mode": "morph"},
    {"max_blend": 0},
    {"history": -2},
    {"start": 10_000},
    {"start": "nosuchclip"},
]


def test_bad_options_fail_in_both(fox, tmp_path):
    an, path = fox
    out = run_node(tmp_path, {"file": str(path),
                              "cases": [js_options({"n_frames": 10, **b}) for b in BAD]})
    for bad, case in zip(BAD, out["cases"]):
        with pytest.raises(SynthesisError):
            aj.generate(an, n_frames=10, **bad)
        assert case.get("name") == "AssetJumpPlayerError", (bad, case)


# -- the kept component -----------------------------------------------------------------

def _two_component_analysis():
    """Frames 0-1 form a 2-cycle, 4-5-6 a 3-cycle: the walk must keep the larger one."""
    from scipy import sparse

    from assetjump.analysis.result import Analysis, LoopTable
    from assetjump.animation import Topology

    l, c, n = 7, 2, 4
    p = np.zeros((l, l))
    for a, b in [(0, 1), (1, 0), (1, 2), (2, 3), (3, 4), (4, 5), (5, 6), (6, 4)]:
        p[a, b] = 1.0
    p /= p.sum(1, keepdims=True)
    ef = np.zeros((c, n, 3), np.float32)
    ef[0, 0, 0] = ef[1, 1, 1] = 1.0
    w = np.random.default_rng(0).normal(size=(l, c)).astype(np.float32)
    return Analysis(
        mean=np.zeros((n, 3), np.float32), eigenframes=ef, weights=w,
        eigenvalues=np.ones(c), explained_variance=np.full(c, 0.5),
        velocity_mean=np.zeros((n, 3), np.float32),
        velocity_eigenframes=np.zeros((1, n, 3), np.float32),
        velocity_weights=np.zeros((l, 1), np.float32), normal_mean=None, normal_offsets=None,
        jump_map=sparse.csr_matrix(p), loop_table=LoopTable.empty(), errors={},
        compression_ratio=1.0, clips=(),
        topology=Topology(np.array([3], np.int32), np.array([0, 1, 2], np.int32)),
        times=np.arange(l) / 30.0, frame_rate=30.0, options={}, name="two")


@pytest.fixture(scope="module")
def two(tmp_path_factory):
    an = _two_component_analysis()
    return an, aj.write(an, tmp_path_factory.mktemp("two") / "two.glb")


def test_js_keeps_the_largest_strong_component(two, tmp_path):
    _, path = two
    out = run_node(tmp_path, {"file": str(path), "cases": [{"seed": 1, "nFrames": 200}]})
    sf, _ = decode(out["cases"][0], 200)
    assert set(np.unique(sf).tolist()) <= {-1, 4, 5, 6} and sf[0] == 4


def test_python_keeps_the_largest_strong_component(two, tmp_path):
    an, path = two
    seq = aj.generate(an, n_frames=200, seed=1)
    out = run_node(tmp_path, {"file": str(path), "cases": [{"seed": 1, "nFrames": 200}]})
    assert_same(seq, out["cases"][0], 200)


# -- fixed-length loops -----------------------------------------------------------------

def _loop_cases(an) -> list[dict]:
    from assetjump.synthesis import achievable_lengths

    lengths = np.asarray(an.loop_table.lengths)
    pick = sorted({int(lengths[0]), int(lengths[len(lengths) // 3]),
                   int(lengths[len(lengths) // 2]), int(lengths[-1])})
    cases = [{"loop_length": n} for n in pick]
    cases += [{"loop_length": n, "blend": "auto"} for n in pick[1:3]]
    cases += [{"loop_length": pick[-1], "blend": 0}]
    freeze = sorted(achievable_lengths(an, blend="auto", blend_mode="freeze"))
    cases += [{"loop_length": n, "blend": "auto", "blend_mode": "freeze"}
              for n in (freeze[0], freeze[len(freeze) // 2], freeze[-1])]
    # rotations: a frame (and the clip of a frame) the loop shows past its middle
    sf = np.asarray(aj.generate(an, loop_length=pick[-1]).source_frames)
    frame = int(sf[sf.shape[0] // 2:][sf[sf.shape[0] // 2:] >= 0][-1])
    clip = next(c.name for c in an.clips if c.start <= frame < c.stop)
    cases += [{"loop_length": pick[-1], "start": frame},
              {"loop_length": pick[-1], "start": clip},
              {"loop_length": pick[1], "start": an.n_frames - 1}]  # maybe not shown: both refuse
    return cases


@pytest.mark.parametrize("which", ["fox", "multi"])
def test_loops_equal_generate(which, fox, multi, tmp_path):
    an, path = fox if which == "fox" else multi
    cases = _loop_cases(an)
    refs = []
    for kw in cases:
        try:
            refs.append(aj.generate(an, **kw))
        except SynthesisError as exc:  # e.g. the start frame is not in that loop
            refs.append(exc)
    bad = [{"loop_length": int(an.loop_table.max_length) + 5},
           {"loop_length": 1}, {"loop_length": 10, "schedule": "walk:5"}]
    out = run_node(tmp_path, {"file": str(path),
                              "cases": [js_options(c) for c in cases + bad]})
    played = 0
    for ref, case in zip(refs, out["cases"]):
        if isinstance(ref, SynthesisError):
            assert case.get("name") == "AssetJumpPlayerError", (str(ref), case)
            continue
        assert ref.is_loop and ref.n_frames == ref.options["loop_length"]
        assert_same(ref, case, ref.n_frames)
        played += 1
    assert played >= len(cases) - 2
    for b, case in zip(bad, out["cases"][len(cases):]):
        with pytest.raises(SynthesisError):
            aj.generate(an, **b)
        assert case.get("name") == "AssetJumpPlayerError", (b, case)


# -- random small graphs: every branch of the walk ---------------------------------------

def _random_analysis(rng: np.random.Generator, i: int):
    """A small analysis around a random sparse jump map: dead ends, several strong
    components, rows without jumps, clips, history conflicts (tiny graphs, long history)."""
    from scipy import sparse

    from assetjump.analysis.result import Analysis, LoopTable
    from assetjump.animation import Clip, Topology

    l = int(rng.integers(4, 40))
    c, n = int(rng.integers(1, 4)), 4
    cuts = sorted(set(rng.integers(1, l, size=int(rng.integers(0, 3))).tolist()))
    bounds = [0, *cuts, l]
    clips = tuple(Clip(f"c{k}", bounds[k], bounds[k + 1]) for k in range(len(bounds) - 1))
    p = np.zeros((l, l))
    for f in range(l):
        if f + 1 < l and rng.random() < 0.85:
            p[f, f + 1] = rng.uniform(0.2, 3.0)
        if rng.random() < 0.75:
            k = int(rng.integers(1, 5))
            p[f, rng.integers(0, l, size=k)] = rng.uniform(0.01, 1.0, size=k)
    if rng.random() < 0.3:
        p[int(rng.integers(0, l))] = 0.0  # a dead end
    p[np.arange(l), np.arange(l)] = 0.0
    sums = p.sum(1, keepdims=True)
    p = np.divide(p, sums, out=np.zeros_like(p), where=sums > 0)
    ef = np.zeros((c, n, 3), np.float32)
    for k in range(c):
        ef[k, k % n, k % 3] = 1.0
    w = rng.normal(size=(l, c)).astype(np.float32)
    return Analysis(
        mean=np.zeros((n, 3), np.float32), eigenframes=ef, weights=w,
        eigenvalues=np.ones(c), explained_variance=np.full(c, 1.0 / c),
        velocity_mean=np.zeros((n, 3), np.float32),
        velocity_eigenframes=np.zeros((1, n, 3), np.float32),
        velocity_weights=rng.normal(size=(l, 1)).astype(np.float32), normal_mean=None,
        normal_offsets=None, jump_map=sparse.csr_matrix(p), loop_table=LoopTable.empty(),
        errors={}, compression_ratio=1.0, clips=clips,
        topology=Topology(np.array([3], np.int32), np.array([0, 1, 2], np.int32)),
        times=np.arange(l) / 30.0, frame_rate=30.0, options={"history": int(rng.integers(0, 4))},
        name=f"random{i}")


def _random_options(rng: np.random.Generator, an) -> dict:
    kw: dict = {"seed": int(rng.integers(0, 2**31))}
    if rng.random() < 0.5:
        kw["history"] = int(rng.integers(0, 8))
    kw["blend"] = "auto" if rng.random() < 0.4 else int(rng.integers(0, 5))
    kw["blend_mode"] = "freeze" if rng.random() < 0.4 else "crossfade"
    kw["max_blend"] = int(rng.integers(1, 8))
    if rng.random() < 0.5:
        segs = []
        for _ in range(int(rng.integers(1, 4))):
            if rng.random() < 0.5:
                tgt = an.clips[int(rng.integers(0, len(an.clips)))].name
            else:
                a = int(rng.integers(0, an.n_frames - 1))
                tgt = (a, int(rng.integers(a + 1, an.n_frames + 1)))
            segs.append((tgt, int(rng.integers(5, 60))))
        kw["schedule"] = segs
    return kw


def test_random_graphs_equal_generate(tmp_path):
    """Property: for any jump map and options, JS and Python agree (or both refuse)."""
    rng = np.random.default_rng(20261214)
    n = 600
    jobs, expected = [], []
    for i in range(40):
        an = _random_analysis(rng, i)
        try:
            path = aj.write(an, tmp_path / f"r{i}.glb")
        except aj.AssetJumpError:
            continue
        cases, refs = [], []
        for _ in range(4):
            kw = _random_options(rng, an)
            try:
                refs.append(aj.generate(an, n_frames=n, **kw))
            except SynthesisError as exc:
                refs.append(exc)
            cases.append(js_options({"n_frames": n, **kw}))
        jobs.append({"file": str(path), "cases": cases})
        expected.append(refs)
    out = run_node(tmp_path, {"files": jobs})
    played = refused = 0
    for refs, got in zip(expected, out["files"]):
        for ref, case in zip(refs, got):
            if isinstance(ref, SynthesisError):
                assert case.get("name") == "AssetJumpPlayerError", (str(ref), case)
                refused += 1
            else:
                assert_same(ref, case, n)
                played += 1
    assert played >= 100 and refused >= 5, (played, refused)


# -- the motion-quality rules (issue 19) --------------------------------------------------

QUALITY_CASES = {
    "one_shot": (synthetic.one_shot, [
        {"seed": 0}, {"seed": 4, "schedule": "collapse:40,idle:60,collapse:80,idle"}]),
    "ending_in_pose": (synthetic.ending_in_pose, [{"seed": 1}, {"seed": 2, "blend": 5}]),
    "weak_clips": (synthetic.weak_clips, [
        {"seed": 3}, {"seed": 5, "schedule": "clip00:30,clip07:120,clip13:120,clip03:100,clip09"}]),
    # three clips: some frames reach a target only through a detour edge (steering.DETOUR),
    # analysed with bridge_lead=0 (QUALITY_ANALYSIS): a bridge from a clip's first frames
    "weak3": (lambda: synthetic.weak_clips(n_clips=3, n_frames=90), [
        {"seed": 6, "schedule": "clip00:40,clip02:40,clip01:40,clip02:40,clip00"}]),
}
QUALITY_ANALYSIS = {"weak3": {"bridge_lead": 0}}


def test_quality_rules_equal_generate(tmp_path):
    """Far-jump blends, old streams continued past their end and landing-aware steering:
    the same path, weights and transitions in JavaScript; the cases exercise every rule."""
    files, expected = [], []
    far = past = 0
    for name, (make, cases) in QUALITY_CASES.items():
        an = aj.analyze(make(), **QUALITY_ANALYSIS.get(name, {}))
        path = aj.write(an, tmp_path / f"{name}.jump.glb")
        seqs = [aj.generate(an, n_frames=3000, **c) for c in cases]
        files.append({"file": str(path),
                      "cases": [js_options({"n_frames": 3000, **c}) for c in cases]})
        expected.append(seqs)
        from assetjump.synthesis.walk import base_for

        navail = base_for(an).navail
        for s in seqs:
            tr = s.transitions
            far += int((tr["blend"] > s.options["blend"]).sum())
            past += int((navail[tr["from"]] < tr["blend"]).sum())
        if name == "weak3":
            from assetjump.synthesis import steering

            base = base_for(an)
            land, wt = steering.landings(base, (60, 90), 3, "crossfade", 10)
            togo = steering.cost_to_go(base, np.arange(60, 90), land, wt)
            assert (togo >= steering.DETOUR).any()  # clip02 needs a detour from some frames
    assert far > 0 and past > 0, (far, past)  # the new rules are on these paths
    out = run_node(tmp_path, {"files": files})
    for seqs, got in zip(expected, out["files"]):
        for seq, case in zip(seqs, got):
            assert_same(seq, case, seq.n_frames)


GLTF_TRANSFORM = JS / "node_modules" / ".bin" / "gltf-transform"


@pytest.mark.skipif(not GLTF_TRANSFORM.exists(), reason="needs @gltf-transform/cli (npm ci in "
                    "tests/js)")
def test_compressed_and_processed_files_walk_the_same(fox, tmp_path):
    """The path per seed (and the blended weights, bit for bit) is the in-memory
    analysis's in every compression mode and in gltf-transform's pruned, quantized and
    meshopt copies, read by Python (read_analysis) and by the JavaScript player."""
    an, plain = fox
    files = {m: aj.write(an, tmp_path / f"fox.{m}.glb", compression=m)
             for m in ("quantize", "meshopt")}
    for cmd in ("prune", "quantize", "meshopt"):
        out = tmp_path / f"fox.gt-{cmd}.glb"
        proc = subprocess.run([str(GLTF_TRANSFORM), cmd, str(plain), str(out)],
                              capture_output=True, text=True, timeout=300, check=False)
        assert proc.returncode == 0, proc.stderr[-2000:]
        files[f"gltf-transform {cmd}"] = out
    cases = [{"seed": 1}, {"seed": 5, "blend": "auto"},
             {"seed": 7, "schedule": "Survey:300,Run:300,Walk:200,Survey"}]
    n = 3000
    got = run_node(tmp_path, {"files": [{"file": str(p), "cases": [
        js_options({"n_frames": n, **c}) for c in cases]} for p in files.values()]})
    for (name, path), results in zip(files.items(), got["files"]):
        back = aj.read_analysis(path)
        assert (back.jump_map != an.jump_map).nnz == 0, name
        np.testing.assert_array_equal(back.weights, an.weights, err_msg=name)
        for c, case in zip(cases, results):
            seq = aj.generate(an, n_frames=n, **c)
            np.testing.assert_array_equal(aj.generate(back, n_frames=n, **c).source_frames,
                                          seq.source_frames, err_msg=name)
            assert_same(seq, case, n)

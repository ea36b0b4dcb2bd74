"""Random play: the walk against a literal per-step reference of its specification,
transition statistics, history, blending, determinism, endless form, options."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from scipy import sparse, stats
from scipy.sparse import csgraph

import assetjump as aj
from assetjump.analysis.result import Analysis, LoopTable
from assetjump.animation import Clip, Topology
from assetjump.errors import SynthesisError
from assetjump.synthesis import generate, generate_endless
from assetjump.testing import multi_clip, wave

W = 64


# -- fixtures -----------------------------------------------------------------------------

@pytest.fixture(scope="module")
def wave_an():
    return aj.analyze(wave(n_frames=100, n_points=400))


@pytest.fixture(scope="module")
def multi_an():
    return aj.analyze(multi_clip(n_points=300))


def hand_analysis(jump: np.ndarray, weights: np.ndarray | None = None,
                  clips: tuple[Clip, ...] = (), n_points: int = 4) -> Analysis:
    """An Analysis around a hand-made dense jump map (rows are normalised here)."""
    p = np.asarray(jump, np.float64)
    l = p.shape[0]
    sums = p.sum(1, keepdims=True)
    p = np.divide(p, sums, out=np.zeros_like(p), where=sums > 0)
    rng = np.random.default_rng(0)
    w = rng.normal(size=(l, 2)).astype(np.float32) if weights is None else weights
    c = w.shape[1]
    ef = np.zeros((c, n_points, 3), np.float32)
    for k in range(c):
        ef[k, k % n_points, k % 3] = 1.0
    return Analysis(
        mean=np.zeros((n_points, 3), np.float32), eigenframes=ef, weights=w,
        eigenvalues=np.ones(c), explained_variance=np.full(c, 1.0 / c),
        velocity_mean=np.zeros((n_points, 3), np.float32),
        velocity_eigenframes=np.zeros((1, n_points, 3), np.float32),
        velocity_weights=np.zeros((l, 1), np.float32), normal_mean=None, normal_offsets=None,
        jump_map=sparse.csr_matrix(p), loop_table=LoopTable.empty(), errors={},
        compression_ratio=1.0, clips=clips,
        topology=Topology(np.array([3], np.int32), np.array([0, 1, 2], np.int32)),
        times=np.arange(l) / 30.0, frame_rate=30.0, options={}, name="hand")


# -- an independent, literal implementation of the walk's specification ---------------

class _Pcg:
    def __init__(self, seed: int) -> None:
        m = (1 << 64) - 1
        self.m, self.inc, self.state = m, (54 << 1) | 1, 0
        self._adv()
        self.state = (self.state + (seed & m)) & m
        self._adv()

    def _adv(self) -> None:
        self.state = (self.state * 6364136223846793005 + self.inc) & self.m

    def u(self) -> float:
        old = self.state
        self._adv()
        xs = (((old >> 18) ^ old) >> 27) & 0xFFFFFFFF
        rot = old >> 59
        x = ((xs >> rot) | (xs << ((32 - rot) & 31))) & 0xFFFFFFFF
        return (x + 0.5) / 4294967296.0


def reference_walk(an, n, seed, m, blend, mode, max_blend=10, start=None):
    """Per-step walk written from the module docstring; returns (source, weights, jumps)."""
    jm = sparse.csr_matrix(an.jump_map, dtype=np.float64)
    jm.sort_indices()
    l = an.n_frames
    ncomp, lab = csgraph.connected_components(jm, directed=True, connection="strong")
    sizes = np.bincount(lab)
    first_of = {int(c): min(np.flatnonzero(lab == c)) for c in range(ncomp)}
    big = min((c for c in range(ncomp) if sizes[c] == sizes.max()), key=first_of.get)
    keep = lab == big
    clip_of = np.full(l, -1)
    for ci, c in enumerate(an.clip_ranges()):
        clip_of[c.start:c.stop] = ci
    rows = {}
    for f in range(l):
        if not keep[f]:
            continue
        ents = [(int(j), float(p)) for j, p in zip(jm.indices[jm.indptr[f]:jm.indptr[f + 1]],
                                                  jm.data[jm.indptr[f]:jm.indptr[f + 1]])
                if keep[j] and p > 0]
        rows[f] = ents
    nat_ok = {f: any(j == f + 1 for j, _ in e) and f + 1 < l and clip_of[f] == clip_of[f + 1]
              for f, e in rows.items()}
    navail = np.zeros(l, int)
    for f in range(l - 2, -1, -1):
        if nat_ok.get(f, False):
            navail[f] = navail[f + 1] + 1
    w64 = an.weights.astype(np.float64)

    def dist(x, y):
        acc = 0.0
        for k in range(w64.shape[1]):
            acc += (w64[x, k] - w64[y, k]) ** 2
        return acc ** 0.5

    nat_src = [f for f in range(l) if nat_ok.get(f, False)]
    s = 0.0
    for f in nat_src:
        s += dist(f + 1, f)
    s /= max(1, len(nat_src))
    top = max((dist(f + 1, f) for f in nat_src), default=0.0)

    def anchor_of(j):
        return j - 1 if j >= 1 and nat_ok.get(j - 1, False) else j

    # random play takes a far jump only when its row has nothing else (issue 19)
    for f, ents in rows.items():
        def smooth(j, f=f):
            if j == f + 1 and nat_ok[f]:
                return True
            return (dist(f + 1, j) if navail[f] >= 1 else dist(f, anchor_of(j))) <= top
        if any(smooth(j) for j, _ in ents):
            rows[f] = [(j, p) for j, p in ents if smooth(j)]
    a, jumps, pn = {}, {}, np.zeros(l + W + 1)
    for f, ents in rows.items():
        a[f] = sum(p for j, p in ents if j == f + 1 and nat_ok[f])
        jumps[f] = [(j, p) for j, p in ents if not (j == f + 1 and nat_ok[f])]
        t = 0.0
        for _, p in jumps[f]:
            t += p
        pn[f] = a[f] / (a[f] + t) if a[f] > 0 else 0.0

    def is_hold(e, j):  # far jumps and drifting crossfades hold and ease (issue 19)
        if mode != "crossfade" or blend == "auto" or blend <= 0 or top <= 0:
            return False
        d = dist(e + 1, j) if navail[e] >= 1 else dist(e, anchor_of(j))
        if d > top:
            return True
        b, n_e = min(blend, navail[j]), navail[e]
        anc = j + n_e - 1 if n_e >= 1 else anchor_of(j)
        for t in range(1, b + 1):
            g = dist(j + t - 1, e + t) if t <= n_e else dist(anc, e + n_e)
            if g * 4 > top * (b + 1):
                return True
        return False

    def blen(e, j):
        if blend == "auto":
            x = e if mode == "freeze" else e + min(1, navail[e])
            d = dist(x, j)
            if s > 0:
                b = min(max(int(np.ceil(d / s)), 1), max_blend)
            else:  # no natural motion at all: the documented degenerate rule
                b = max_blend if d > 0 else 1
        else:
            b = blend
        if mode == "crossfade":
            b = min(b, navail[j])
        if is_hold(e, j):
            cap = max(2 * int(np.floor(an.frame_rate + 0.5)), max_blend, blend)
            b = min(max(int(np.ceil(1.2 * dist(e, j) / top)) - 1, blend), cap)
        return b

    rng = _Pcg(seed)
    f = min(rows) if start is None else start
    path = [f]
    out = [(f, -1, 1.0, -1)]
    taken = []
    while len(out) < n:
        v = rng.u()
        k, surv = 0, 1.0
        for i in range(1, W + 1):
            surv *= pn[f + i - 1]
            if surv > v:
                k = i
            else:
                break
        for _ in range(k):
            f += 1
            path.append(f)
            out.append((f, -1, 1.0, -1))
        if k == W:
            continue
        hist = set(path[-m:]) if m else set()
        allowed = [(j, q) for j, q in jumps[f] if j not in hist]
        if allowed:
            cum, c = [], 0.0
            for _, q in allowed:
                c += q
                cum.append(c)
            x = rng.u() * cum[-1]
            j = allowed[next(i for i, cc in enumerate(cum) if cc > x)][0]
        elif a[f] > 0:
            f += 1
            path.append(f)
            out.append((f, -1, 1.0, -1))
            continue
        else:
            qs = [q for _, q in jumps[f]]
            j = jumps[f][qs.index(max(qs))][0]
        b = blen(f, j)
        taken.append((len(out), f, j, b))
        hold = is_hold(f, j)
        if mode == "crossfade" and not hold:
            n_e = navail[f]
            anc = j + n_e - 1 if n_e >= 1 else anchor_of(j)
            for t in range(1, b + 1):
                out.append((j + t - 1, f + min(t, n_e), t / (b + 1), anc if t > n_e else -1))
                path.append(j + t - 1)
            out.append((j + b, -1, 1.0, -1))
            path.append(j + b)
            f = j + b
        else:  # freeze, or a hold: inserted frames between two still poses
            for t in range(1, b + 1):
                x = t / (b + 1)
                out.append((j, f, x * x * (3 - 2 * x) if hold else x, -1))
            out.append((j, -1, 1.0, -1))
            path.append(j)
            f = j
    out = out[:n]
    src = np.array([nw if od < 0 else -1 for nw, od, _, _ in out])
    # an old stream past its end goes on with the new one's motion: w_old + w_new - w_anchor
    wts = np.array([w64[nw] if od < 0 else
                    (1 - al) * (w64[od] if an_ < 0 else (w64[od] + w64[nw]) - w64[an_])
                    + al * w64[nw] for nw, od, al, an_ in out]).astype(np.float32)
    return src, wts, [t for t in taken if t[0] < n]


@pytest.mark.parametrize(("seed", "history", "blend", "mode"), [
    (0, 3, 3, "crossfade"), (1, 0, 0, "crossfade"), (2, 4, "auto", "crossfade"),
    (3, 3, 3, "freeze"), (4, 2, "auto", "freeze"), (5, 1, 1, "crossfade"),
])
def test_walk_matches_literal_reference(wave_an, multi_an, seed, history, blend, mode):
    for an in (wave_an, multi_an):
        n = 3000
        seq = generate(an, n_frames=n, seed=seed, history=history, blend=blend, blend_mode=mode)
        src, wts, taken = reference_walk(an, n, seed, history, blend, mode)
        assert np.array_equal(seq.source_frames, src)
        assert np.array_equal(seq.weights, wts)
        got = [tuple(int(x) for x in (t["start"], t["from"], t["to"], t["blend"]))
               for t in seq.transitions]
        assert got == taken


def test_history_fallbacks_on_a_tiny_map():
    # 0->1->2->0 cycle plus jumps that the history forbids: exercises the fallbacks
    p = np.zeros((4, 4))
    p[0, 1], p[0, 2] = 0.5, 0.5
    p[1, 2], p[1, 0] = 0.2, 0.8
    p[2, 3], p[2, 0], p[2, 1] = 0.3, 0.4, 0.3
    p[3, 0], p[3, 1] = 0.6, 0.4
    an = hand_analysis(p)
    for seed in range(6):
        for m in (0, 2, 3, 4):
            seq = generate(an, n_frames=400, seed=seed, history=m, blend=0)
            src, _, _ = reference_walk(an, 400, seed, m, 0, "crossfade")
            assert np.array_equal(seq.source_frames, src), (seed, m)


# -- statistics ---------------------------------------------------------------------------

@pytest.mark.parametrize("rng", ["portable", "numpy"])
def test_transition_frequencies_match_jump_map(wave_an, rng):
    # no history, no blends: every step is a free draw from its row (chi-square per row) of
    # the jump map without the far jumps random play leaves out (walk.smooth_entries)
    from assetjump.synthesis.walk import base_for, smooth_entries

    seq = generate(wave_an, n_frames=300_000, seed=123, history=0, blend=0, rng=rng)
    s = seq.source_frames.astype(np.int64)
    base = base_for(wave_an)
    jm = sparse.csr_matrix((base.probs * smooth_entries(base), base.indices, base.indptr),
                           shape=(base.l, base.l))
    jm.eliminate_zeros()
    counts = sparse.csr_matrix((np.ones(s.size - 1), (s[:-1], s[1:])), shape=jm.shape)
    chi, dof, rows = 0.0, 0, 0
    for f in range(jm.shape[0]):
        a, b = jm.indptr[f], jm.indptr[f + 1]
        if b - a < 2:
            continue
        obs = np.asarray(counts[f, jm.indices[a:b]].todense()).ravel()
        assert obs.sum() == counts[f].sum()  # never a transition outside the map
        if obs.sum() < 500:
            continue
        exp = jm.data[a:b] / jm.data[a:b].sum() * obs.sum()
        chi += float(((obs - exp) ** 2 / exp).sum())
        dof += b - a - 1
        rows += 1
    assert rows > 50
    assert stats.chi2.sf(chi, dof) > 1e-3


def test_no_jump_target_inside_history(multi_an):
    m = 4
    seq = generate(multi_an, n_frames=50_000, seed=9, history=m, blend=3)
    jm = sparse.csr_matrix(multi_an.jump_map)
    path_new = _path_frames(seq)  # the path (new-stream frames) gives each jump's history
    violations = 0
    for t in seq.transitions:
        p, e, j = int(t["start"]), int(t["from"]), int(t["to"])
        hist = set(path_new[max(0, p - m):p].tolist())
        assert e in hist and path_new[p - 1] == e
        if j in hist:
            row = set(jm.indices[jm.indptr[e]:jm.indptr[e + 1]].tolist()) - {e + 1}
            assert row <= hist  # only the documented fallback may hit the history
            violations += 1
    assert violations <= len(seq.transitions) * 0.01


def _path_frames(seq):
    """New-stream (path) frame per output position of a crossfade sequence."""
    src = seq.source_frames.astype(np.int64).copy()
    for t in seq.transitions:
        p, j, b = int(t["start"]), int(t["to"]), int(t["blend"])
        src[p:p + b] = np.arange(j, j + b)[: max(0, min(b, src.size - p))]
    assert (src >= 0).all()
    return src


def test_blends_are_recorded_and_smooth(wave_an, multi_an):
    for an in (wave_an, multi_an):
        w = an.weights.astype(np.float64)
        ok = np.zeros(an.n_frames - 1, bool)
        for c in an.clip_ranges():
            ok[c.start:c.stop - 1] = True
        nat = np.flatnonzero(ok)
        in_max = np.linalg.norm(w[nat + 1] - w[nat], axis=1).max()
        for mode, factor in (("crossfade", 2.0), ("freeze", 1.0 + 1e-6)):
            for blend in (3, "auto"):
                seq = generate(an, n_frames=20_000, seed=1, blend=blend, blend_mode=mode)
                tr = seq.transitions
                lo = 1 if mode == "freeze" else 0  # crossfade caps by navail(j)
                assert (tr["blend"] >= lo).all() and (tr["blend"] <= 10).all()
                inside = seq.source_frames < 0
                assert inside.sum() == tr["blend"].sum() - _cut_tail(seq)
                step = np.linalg.norm(np.diff(seq.weights.astype(np.float64), axis=0), axis=1)
                near = inside[1:] | inside[:-1]
                assert step[near].max() <= factor * in_max
                assert np.isfinite(tr["cost"]).all() and (tr["cost"] >= 0).all()


def _cut_tail(seq):
    """Blend frames of the last jump that fall beyond the end of the sequence."""
    if not len(seq.transitions):
        return 0
    t = seq.transitions[-1]
    return max(0, int(t["start"]) + int(t["blend"]) - seq.n_frames)


def test_freeze_inserts_interpolated_frames(wave_an):
    seq = generate(wave_an, n_frames=2000, seed=2, blend=3, blend_mode="freeze")
    w = wave_an.weights.astype(np.float64)
    for t in seq.transitions[:-1]:
        p, e, j, b = int(t["start"]), int(t["from"]), int(t["to"]), int(t["blend"])
        assert seq.source_frames[p - 1] == e and seq.source_frames[p + b] == j
        assert (seq.source_frames[p:p + b] == -1).all()
        for k in range(b):
            a = (k + 1) / (b + 1)
            np.testing.assert_allclose(seq.weights[p + k], (1 - a) * w[e] + a * w[j],
                                       rtol=1e-6, atol=1e-6)


# -- determinism, endless form, options ---------------------------------------------------

def test_same_seed_same_output_different_seed_differs(multi_an):
    a = generate(multi_an, n_frames=5000, seed=7)
    b = generate(multi_an, n_frames=5000, seed=7)
    c = generate(multi_an, n_frames=5000, seed=8)
    assert np.array_equal(a.source_frames, b.source_frames)
    assert a.weights.tobytes() == b.weights.tobytes()
    assert a.transitions.tobytes() == b.transitions.tobytes()
    assert not np.array_equal(a.source_frames, c.source_frames)
    g1 = generate(multi_an, n_frames=500, rng=np.random.default_rng(3))
    g2 = generate(multi_an, n_frames=500, rng=np.random.default_rng(3))
    assert np.array_equal(g1.source_frames, g2.source_frames) and g1.seed is None


def test_prefix_property_and_endless(multi_an):
    long = generate(multi_an, n_frames=3000, seed=4, blend="auto")
    short = generate(multi_an, n_frames=1234, seed=4, blend="auto")
    assert np.array_equal(long.source_frames[:1234], short.source_frames)
    assert aj.generate_endless is generate_endless and aj.generate is generate
    it = generate_endless(multi_an, seed=4, blend="auto", block=100)
    frames = [next(it) for _ in range(3000)]
    assert [f.position for f in frames] == list(range(3000))
    assert np.array_equal([f.source_frame for f in frames], long.source_frames)
    assert np.array_equal(np.stack([f.weights for f in frames]), long.weights)


def test_seconds_start_and_errors(multi_an):
    seq = generate(multi_an, seconds=2.0, seed=0, start="run")
    assert seq.n_frames == 60 and seq.source_frames[0] == 80
    assert seq.frame_rate == multi_an.frame_rate and seq.options["start"] == 80
    assert generate(multi_an, n_frames=10, start=150).source_frames[0] == 150
    for bad, msg in [({"n_frames": 0}, "n_frames"), ({"seconds": -1}, "seconds"),
                     ({"n_frames": 5, "seconds": 1}, "not both"), ({}, "give n_frames"),
                     ({"n_frames": 5, "blend": -2}, "blend"),
                     ({"n_frames": 5, "blend_mode": "mix"}, "blend_mode"),
                     ({"n_frames": 5, "history": -1}, "history"),
                     ({"n_frames": 5, "start": "jog"}, "jog"),
                     ({"n_frames": 5, "start": 10_000}, "start"),
                     ({"n_frames": 5, "rng": "x"}, "rng"),
                     ({"n_frames": 5, "seed": "7"}, "seed"),
                     ({"n_frames": 5, "max_blend": "big"}, "max_blend"),
                     ({"n_frames": 5, "history": 1.5}, "history")]:
        with pytest.raises(SynthesisError, match=msg):
            generate(multi_an, **bad)


def cycle_with_tail() -> np.ndarray:
    """Jump map where frames 0..5 form a cycle and 6, 7 a dead-end tail entered from 3."""
    p = np.zeros((8, 8))
    for f in range(5):
        p[f, f + 1] = 1.0
    p[5, 0] = 1.0
    p[3, 6] = 0.5
    p[6, 7] = 1.0
    return p


def test_dead_end_frames_are_never_visited():
    an = hand_analysis(cycle_with_tail())
    seq = generate(an, n_frames=2000, seed=1, blend=0, history=0)
    assert set(seq.source_frames.tolist()) <= set(range(6))
    with pytest.raises(SynthesisError, match="kept component"):
        generate(an, n_frames=5, start=6)


def test_largest_component_is_kept():
    # frames 0-1 form a 2-cycle, 4-5-6 a 3-cycle (4 is not frame 0's component)
    p = np.zeros((7, 7))
    for a, b in [(0, 1), (1, 0), (1, 2), (2, 3), (3, 4), (4, 5), (5, 6), (6, 4)]:
        p[a, b] = 1.0
    an = hand_analysis(p)
    seq = generate(an, n_frames=100, seed=1, blend=0)
    assert seq.source_frames[0] == 4 and set(seq.source_frames.tolist()) == {4, 5, 6}
    # equal sizes: the component holding the lowest frame (here 3-5, not 0-2's twin 6-8)
    q = np.zeros((9, 9))
    for a, b in [(3, 4), (4, 5), (5, 3), (6, 7), (7, 8), (8, 6), (0, 3), (1, 6)]:
        q[a, b] = 1.0
    seq = generate(hand_analysis(q), n_frames=30, seed=0, blend=0)
    assert set(seq.source_frames.tolist()) == {3, 4, 5}


def test_clip_boundary_is_not_a_natural_step():
    # f -> f+1 across a clip boundary is a jump (blended), not natural play
    p = np.zeros((6, 6))
    p[0, 1] = p[1, 2] = p[3, 4] = p[4, 5] = 1.0
    p[2, 3] = 1.0
    p[5, 0] = 1.0
    an = hand_analysis(p, clips=(Clip("a", 0, 3), Clip("b", 3, 6)))
    seq = generate(an, n_frames=60, seed=0, blend=1, history=0)
    pairs = {(int(t["from"]), int(t["to"])) for t in seq.transitions}
    assert pairs == {(2, 3), (5, 0)}


def _golden_analysis():
    l = 12
    p = np.zeros((l, l))
    for f in range(l - 1):
        p[f, f + 1] = 3.0
    for f in range(l):
        p[f, (f * 5 + 3) % l] += 1.0
        p[f, (f * 7 + 1) % l] += 0.5
    np.fill_diagonal(p, 0)
    t = np.arange(l) * 0.7
    w = np.stack([np.cos(t), np.sin(t)], 1).astype(np.float32)
    return hand_analysis(p, weights=w, clips=(Clip("a", 0, 7), Clip("b", 7, 12)))


def test_golden_paths_of_the_portable_walk():
    # the contract with other implementations (web player): these change only with the
    # walk's specification (issue 19: random play takes a jump farther than the largest
    # natural step only when its row has nothing else, so here it circles 6 .. 11; such
    # far jumps hold and ease: 6 -> 7 inserts 2 frames and goes on at 7 instead of
    # crossfading into 9, and 11 -> 6, a cut before (6 ends its clip), eases over 3 frames)
    an = _golden_analysis()
    s0 = generate(an, n_frames=40, seed=0, blend=2, history=3)
    assert s0.source_frames.tolist() == [
        0, 1, 2, 3, 4, 5, 6, -1, -1, 7, 8, 9, 10, 11, -1, -1, -1, 6, -1, -1, 7, 8, 9, 10,
        11, -1, -1, -1, 6, -1, -1, 7, 8, 9, 10, 11, -1, -1, -1, 6]
    assert [(int(t["from"]), int(t["to"]), int(t["start"]), int(t["blend"]))
            for t in s0.transitions[:4]] == [(6, 7, 7, 2), (11, 6, 14, 3), (6, 7, 18, 2),
                                              (11, 6, 25, 3)]
    s5 = generate(an, n_frames=40, seed=5, blend="auto", blend_mode="freeze", history=2)
    assert s5.source_frames.tolist() == [
        0, 1, 2, 3, 4, 5, 6, -1, 7, 8, 9, 10, 11, -1, -1, -1, 6, -1, 7, 8, 9, 10, 11, -1,
        -1, -1, 6, -1, 7, 8, 9, 10, 11, -1, -1, -1, 6, -1, 7, 8]
    for seed, kw in ((0, {"blend": 2, "history": 3}),
                     (5, {"blend": "auto", "blend_mode": "freeze", "history": 2})):
        src, _, _ = reference_walk(an, 40, seed, kw["history"], kw["blend"],
                                   kw.get("blend_mode", "crossfade"))
        assert np.array_equal(generate(an, n_frames=40, seed=seed, **kw).source_frames, src)


def _drawn_analysis(data, min_frames: int, jumps: list[float], natural: list[float],
                    shortest_clip: int):
    """A hypothesis-drawn hand analysis of 2-D weights: a small dense jump map whose
    natural successor dominates (as in real maps), the last frame wrapping to the first,
    and two clips cut where both keep at least ``shortest_clip`` frames (or none)."""
    l = data.draw(st.integers(min_value=min_frames, max_value=14), label="frames")
    dense = data.draw(st.lists(st.lists(st.sampled_from(jumps), min_size=l, max_size=l),
                               min_size=l, max_size=l))
    p = np.array(dense)
    np.fill_diagonal(p, 0.0)
    for f in range(l - 1):
        p[f, f + 1] += data.draw(st.sampled_from(natural))
    p[l - 1, 0] += 1.0
    cut = data.draw(st.integers(min_value=0, max_value=l - shortest_clip))
    clips = (Clip("a", 0, cut), Clip("b", cut, l)) if cut >= shortest_clip else ()
    w = np.asarray(data.draw(st.lists(st.floats(-2, 2, width=32), min_size=2 * l,
                                      max_size=2 * l)), np.float32).reshape(l, 2)
    return hand_analysis(p, weights=w, clips=clips)


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_random_maps_match_reference(data):
    # arbitrary small jump maps, clips, weights and options: engine == literal reference
    an = _drawn_analysis(data, 3, [0.0, 0.0, 0.0, 0.1, 0.5, 1.0, 3.0],
                         [0.5, 2.0, 8.0, 50.0], shortest_clip=1)
    seed = data.draw(st.integers(min_value=0, max_value=2**64 - 1))
    m = data.draw(st.integers(min_value=0, max_value=4))
    mode = data.draw(st.sampled_from(["crossfade", "freeze"]))
    blend = data.draw(st.sampled_from([0, 1, 3, "auto"]))
    seq = generate(an, n_frames=300, seed=seed, history=m, blend=blend, blend_mode=mode,
                   max_blend=5)
    src, wts, taken = reference_walk(an, 300, seed, m, blend, mode, max_blend=5)
    assert np.array_equal(seq.source_frames, src)
    assert np.array_equal(seq.weights, wts)
    assert [tuple(int(t[k]) for k in ("start", "from", "to", "blend"))
            for t in seq.transitions] == taken


def test_walk_tables_do_not_keep_the_analysis_alive() -> None:
    """The per-analysis walk cache is keyed weakly; its value once held the analysis, so
    every analysis ever walked (and its tables) stayed in memory."""
    import gc
    import weakref

    import assetjump as aj
    from assetjump.synthesis import walk
    from assetjump.testing import wave

    an = aj.analyze(wave(n_frames=60, n_points=50), n_components=3, n_velocity_components=2)
    aj.generate(an, n_frames=100, seed=1)
    assert an in walk._bases
    ref = weakref.ref(an)
    del an
    gc.collect()
    assert ref() is None


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_every_blended_step_stays_within_a_quarter_of_the_largest_natural_step(data):
    """Issue 19's walk rules bound what a viewer sees: a crossfade passes only when its two
    streams stay within top (b + 1) / 4 of each other, so each of its steps is at most the
    natural one plus a quarter of top; a hold eases over enough frames for 1.25 top. Only
    cuts (a blend of 0 frames into a clip's last frame) and holds at their 2 s cap are
    exempt."""
    from assetjump.synthesis import blending
    from assetjump.synthesis.walk import base_for

    an = _drawn_analysis(data, 4, [0.0, 0.0, 0.1, 0.5, 1.0, 3.0], [0.5, 2.0, 8.0],
                         shortest_clip=2)
    blend = data.draw(st.sampled_from([1, 2, 3, 5]))
    max_blend = 5
    seq = generate(an, n_frames=300, seed=data.draw(st.integers(0, 2**32)), blend=blend,
                   history=data.draw(st.integers(0, 3)), max_blend=max_blend)
    base = base_for(an)
    assume(base.top > 0)  # no natural motion: nothing to bound (counted as discarded)
    out = seq.weights.astype(np.float64)
    steps = np.sqrt((np.diff(out, axis=0) ** 2).sum(axis=1))  # step into output i + 1
    exempt = np.zeros(steps.shape, bool)
    tr = seq.transitions
    hold = blending.holds(base.w64, base.navail, tr["from"], tr["to"], blend, "crossfade",
                          top=base.top, natural=base.natural)
    cap = max(blending.HOLD_SECONDS * base.far_cap, max_blend, blend)
    for t, h in zip(tr, hold):
        s, b = int(t["start"]), int(t["blend"])
        if (b == 0 and not h) or (h and b >= cap):
            exempt[max(s - 1, 0):s + b + 1] = True
    bad = ~exempt & (steps > 1.25 * base.top * (1 + 1e-4) + 1e-5)
    assert not bad.any(), (np.flatnonzero(bad)[:5], steps[bad][:5] / base.top)

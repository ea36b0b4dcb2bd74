"""The portable PRNG: PCG32 against O'Neill's reference outputs and a scalar reference."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from assetjump.errors import SynthesisError
from assetjump.synthesis._rng import BLOCK, PCG32, UniformStream, make_stream

M64 = (1 << 64) - 1


class ScalarPCG:
    """pcg_basic.c transcribed literally (independent of the vectorised code)."""

    def __init__(self, initstate: int, initseq: int) -> None:
        self.state = 0
        self.inc = ((initseq << 1) | 1) & M64
        self.next()
        self.state = (self.state + initstate) & M64
        self.next()

    def next(self) -> int:
        old = self.state
        self.state = (old * 6364136223846793005 + self.inc) & M64
        xorshifted = (((old >> 18) ^ old) >> 27) & 0xFFFFFFFF
        rot = old >> 59
        return ((xorshifted >> rot) | (xorshifted << ((32 - rot) & 31))) & 0xFFFFFFFF


def test_reference_demo_values():
    # pcg32-demo.c, pcg32_srandom_r(&rng, 42u, 54u): first round of 32-bit outputs
    expected = [0xA15C02B7, 0x7B47F409, 0xBA1D3330, 0x83D2F293, 0xBFA4784B, 0xCBED606E]
    assert PCG32(42, 54).random_raw(6).tolist() == expected
    r = PCG32(42)  # the portable mode's fixed stream is 54
    assert [r.next_uint32() for _ in range(6)] == expected


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(min_value=-(2**70), max_value=2**70),
       n=st.integers(min_value=0, max_value=3 * BLOCK + 7))
def test_vectorised_matches_scalar(seed, n):
    ref = ScalarPCG(seed & M64, 54)
    expect = [ref.next() for _ in range(n)]
    gen = PCG32(seed)
    got = gen.random_raw(n)
    assert got.dtype == np.uint32 and got.tolist() == expect
    assert gen.state == ref.state  # the state after the block continues the stream
    assert gen.next_uint32() == ref.next()


def test_split_calls_continue_stream():
    a, b = PCG32(9), PCG32(9)
    whole = a.random_raw(10_000)
    parts = np.concatenate([b.random_raw(k) for k in (1, 4095, 4096, 1, 1807)])
    assert np.array_equal(whole, parts)


@pytest.mark.parametrize("delta", [0, 1, 5, BLOCK, 123_457])
def test_advance_equals_skipping(delta):
    a, b = PCG32(3), PCG32(3)
    a.advance(delta)
    b.random_raw(delta)
    assert a.state == b.state


def test_uniform_definition_and_range():
    raw = PCG32(5).random_raw(1000).astype(np.float64)
    u = PCG32(5).uniform(1000)
    assert np.array_equal(u, (raw + 0.5) / 2**32)
    assert u.min() > 0 and u.max() < 1
    big = PCG32(11).uniform(200_000)
    assert abs(big.mean() - 0.5) < 0.005 and abs(big.var() - 1 / 12) < 0.002


def test_streams_and_modes():
    s1, name = make_stream("portable", 4)
    assert name == "portable"
    assert s1.next_block()[:5] == PCG32(4).uniform(5).tolist()
    g1 = UniformStream(np.random.default_rng(4), block=8).next_block()
    g2 = UniformStream(np.random.default_rng(4), block=8).next_block()
    assert g1 == g2 and all(0 < x < 1 for x in g1)
    _, name3 = make_stream(np.random.default_rng(1), None)
    assert name3 == "numpy-generator"
    assert make_stream("numpy", 4)[0].next_block()[:3] == \
        UniformStream(np.random.default_rng(4)).next_block()[:3]
    with pytest.raises(SynthesisError, match="rng"):
        make_stream("mersenne", 1)


def test_different_seeds_differ():
    assert not np.array_equal(PCG32(0).random_raw(64), PCG32(1).random_raw(64))

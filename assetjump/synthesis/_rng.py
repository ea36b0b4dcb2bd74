"""The portable random number generator: O'Neill's PCG32, vectorised with numpy.

The synthesis engine consumes one stream of 32-bit integers, each turned into a float in
(0, 1). The default ("portable") source is PCG32 exactly as in O'Neill's reference
``pcg_basic.c`` (``pcg32_random_r``, XSH RR output, 64-bit LCG state), so that other
implementations (the JavaScript web player) reproduce it bit for bit:

* multiplier ``MULT = 6364136223846793005``; all state arithmetic is modulo ``2**64``;
* seeding ``pcg32_srandom_r(initstate=seed mod 2**64, initseq=STREAM)`` with the fixed
  stream ``STREAM = 54``: ``inc = (STREAM << 1) | 1``, ``state = 0``, advance once,
  ``state += initstate``, advance once (advance: ``state = state * MULT + inc``);
* each output uses the state *before* advancing:
  ``xorshifted = uint32(((old >> 18) ^ old) >> 27)``, ``rot = old >> 59``,
  ``out = (xorshifted >> rot) | (xorshifted << ((-rot) & 31))`` (32-bit);
* a uniform float is ``u = (out + 0.5) / 2**32`` in float64: exact, never 0 or 1.

With ``initstate=42, initseq=54`` the first outputs are the reference demo's
``0xa15c02b7 0x7b47f409 0xba1d3330 ...`` (tested).

Vectorisation: ``k`` steps of the LCG are the affine map ``s -> A_k s + C_k`` with
``A_k = MULT**k`` and ``C_k = inc * (MULT**(k-1) + ... + 1)`` (mod ``2**64``). A cached
table of ``(A_k, C_k)`` for ``k < BLOCK`` gives a whole block of states with one uint64
multiply-add (numpy wraps uint64 arithmetic modulo ``2**64``), and block bases leapfrog by
``(A_BLOCK, C_BLOCK)``; millions of outputs take milliseconds.

A numpy :class:`numpy.random.Generator` can be used instead; its integers in
``[0, 2**32)`` go through the same float conversion. It is reproducible for one numpy
version but not portable to other languages.
"""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["BLOCK", "MULT", "PCG32", "STREAM", "UniformStream", "make_stream"]

MULT = 6364136223846793005
STREAM = 54
BLOCK = 4096
_MASK = (1 << 64) - 1

_tables: dict[int, tuple[np.ndarray, np.ndarray, int, int]] = {}


def _jump_table(inc: int) -> tuple[np.ndarray, np.ndarray, int, int]:
    """``A_k, C_k`` for ``k = 0 .. BLOCK-1`` as uint64 arrays, and ``A_BLOCK, C_BLOCK``."""
    got = _tables.get(inc)
    if got is None:
        a_list, c_list = [], []
        a, c = 1, 0
        for _ in range(BLOCK):
            a_list.append(a)
            c_list.append(c)
            a, c = (a * MULT) & _MASK, (c * MULT + inc) & _MASK
        got = (np.array(a_list, np.uint64), np.array(c_list, np.uint64), a, c)
        _tables[inc] = got
    return got


def _output(states: np.ndarray) -> np.ndarray:
    """PCG32 XSH RR output of uint64 states, uint32 array."""
    xs = (((states >> np.uint64(18)) ^ states) >> np.uint64(27)).astype(np.uint32)
    rot = (states >> np.uint64(59)).astype(np.uint32)
    return (xs >> rot) | (xs << ((np.uint32(32) - rot) & np.uint32(31)))


class PCG32:
    """O'Neill's pcg32 (XSH RR, 64-bit state) with vectorised bulk output.

    Parameters
    ----------
    seed : int
        ``initstate`` of ``pcg32_srandom_r`` (taken modulo ``2**64``).
    stream : int
        ``initseq`` (default :data:`STREAM` = 54, the fixed stream of the portable mode).
    """

    def __init__(self, seed: int = 0, stream: int = STREAM) -> None:
        self.inc = ((int(stream) << 1) | 1) & _MASK
        self.state = 0
        self._step()
        self.state = (self.state + (int(seed) & _MASK)) & _MASK
        self._step()

    def _step(self) -> None:
        self.state = (self.state * MULT + self.inc) & _MASK

    def advance(self, delta: int) -> None:
        """Skip ``delta >= 0`` outputs in O(log delta) (Brown's jump-ahead)."""
        acc_mult, acc_plus = 1, 0
        cur_mult, cur_plus = MULT, self.inc
        d = int(delta)
        while d > 0:
            if d & 1:
                acc_mult = (acc_mult * cur_mult) & _MASK
                acc_plus = (acc_plus * cur_mult + cur_plus) & _MASK
            cur_plus = ((cur_mult + 1) * cur_plus) & _MASK
            cur_mult = (cur_mult * cur_mult) & _MASK
            d >>= 1
        self.state = (acc_mult * self.state + acc_plus) & _MASK

    def next_uint32(self) -> int:
        """One output (scalar path, for reference and small uses)."""
        old = self.state
        self._step()
        xs = (((old >> 18) ^ old) >> 27) & 0xFFFFFFFF
        rot = old >> 59
        return ((xs >> rot) | (xs << ((-rot) & 31))) & 0xFFFFFFFF

    def random_raw(self, n: int) -> np.ndarray:
        """The next ``n`` outputs.

        Returns
        -------
        ndarray of uint32, shape (n,)
        """
        n = int(n)
        if n <= 0:
            return np.zeros(0, np.uint32)
        a_tab, c_tab, a_blk, c_blk = _jump_table(self.inc)
        n_blocks = -(-n // BLOCK)
        bases = []
        s = self.state
        for _ in range(n_blocks):
            bases.append(s)
            s = (a_blk * s + c_blk) & _MASK
        base = np.array(bases, np.uint64)[:, None]
        states = (a_tab[None, :] * base + c_tab[None, :]).reshape(-1)[:n]
        # the state after n outputs: n = (n_blocks-1)*BLOCK + r, r in 1..BLOCK
        r = n - (n_blocks - 1) * BLOCK
        last = bases[-1]
        if r == BLOCK:
            self.state = s
        else:
            self.state = (int(a_tab[r]) * last + int(c_tab[r])) & _MASK
        return _output(states)

    def uniform(self, n: int) -> np.ndarray:
        """The next ``n`` outputs as floats ``(x + 0.5) / 2**32``, float64 shape (n,)."""
        return (self.random_raw(n).astype(np.float64) + 0.5) * (1.0 / 4294967296.0)


class UniformStream:
    """Uniform floats in (0, 1) served in Python-list blocks (fast scalar access).

    Parameters
    ----------
    source : PCG32 or numpy.random.Generator
    block : int
        Floats fetched at a time; values do not depend on it.
    """

    def __init__(self, source: PCG32 | np.random.Generator, block: int = 65536) -> None:
        self.source = source
        self.block_size = int(block)
        self.consumed = 0

    def next_block(self) -> list[float]:
        """The next block of uniforms as a list of Python floats."""
        if isinstance(self.source, PCG32):
            u = self.source.uniform(self.block_size)
        else:
            raw = self.source.integers(0, 1 << 32, size=self.block_size, dtype=np.uint64)
            u = (raw.astype(np.float64) + 0.5) * (1.0 / 4294967296.0)
        return u.tolist()


def make_stream(rng: Any, seed: int | None) -> tuple[UniformStream, str]:
    """The uniform stream for ``rng`` ("portable", "numpy" or a Generator) and its name."""
    from ..errors import SynthesisError

    if isinstance(rng, np.random.Generator):
        return UniformStream(rng), "numpy-generator"
    if seed is not None and (isinstance(seed, bool) or not isinstance(seed, (int, np.integer))):
        raise SynthesisError(f"seed: expected an integer, got {seed!r}")
    if rng == "portable":
        return UniformStream(PCG32(0 if seed is None else int(seed))), "portable"
    if rng == "numpy":
        return UniformStream(np.random.default_rng(seed)), "numpy"
    raise SynthesisError(
        f"rng: expected 'portable', 'numpy' or a numpy.random.Generator, got {rng!r}"
    )

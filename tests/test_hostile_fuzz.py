"""Mutation fuzzing of valid GLB / glTF / USDA / npz bytes: nothing escapes but AssetJumpError.

Hypothesis mutates small valid files (raw byte edits, truncation, splices, and
structure-aware edits of the glTF JSON and the USDA text) and reads the result with the
public API. Every outcome must be an Animation / Analysis or an AssetJumpError subclass.

The number of cases is ``ASSETJUMP_FUZZ_EXAMPLES`` (default 2000, split over the
targets below); examples are derandomized so CI runs the same cases every time.
"""

from __future__ import annotations

import copy
import itertools
import json
import os
import re
import sys
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import assetjump as aj
from assetjump.errors import AssetJumpError

sys.path.insert(0, str(Path(__file__).resolve().parent / "corpus"))
import make_corpus as mc

TOTAL = int(os.environ.get("ASSETJUMP_FUZZ_EXAMPLES", "2000"))
#: share of the examples per target (sums to 1)
SHARES = {"glb_bytes": 0.2, "gltf_json": 0.22, "skin_json": 0.12, "usda_text": 0.18,
          "analysis_glb": 0.1, "written_glb": 0.08, "npz_bytes": 0.1}
#: small decode limit so a mutated key time cannot ask for a gigabyte of frames
GLTF_LIMIT = {"max_elements": 1 << 21}
_counter = itertools.count()
RUN: dict[str, int] = {k: 0 for k in SHARES}


def _settings(target: str) -> Any:
    return settings(max_examples=max(1, round(TOTAL * SHARES[target])), deadline=None,
                    derandomize=True, database=None, print_blob=True,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                           HealthCheck.function_scoped_fixture])


@pytest.fixture(scope="module")
def work(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("fuzz")


def _read(path: Path, fn: Any = None, **opts: Any) -> None:
    fn = fn or aj.read
    try:
        fn(path, **opts)
    except AssetJumpError as exc:
        assert str(exc) and "\n" not in str(exc)
        # the facade's safety net caught a bare exception: the reader lacks a check
        assert "did not anticipate" not in str(exc), repr(exc.__cause__)


def _file(work: Path, suffix: str, data: bytes) -> Path:
    # a fresh name per example: USD caches layers by path
    p = work / f"f{next(_counter)}{suffix}"
    p.write_bytes(data)
    return p


# -- raw byte mutations -------------------------------------------------------------------
def byte_mutations(base: bytes) -> st.SearchStrategy[bytes]:
    n = len(base)
    flip = st.lists(st.tuples(st.integers(0, n - 1), st.integers(0, 255)), min_size=1,
                    max_size=8).map(lambda edits: _apply(base, edits))
    cut = st.integers(0, n - 1).map(lambda k: base[:k])
    splice = st.tuples(st.integers(0, n), st.integers(0, n), st.binary(max_size=16)).map(
        lambda t: base[:min(t[0], t[1])] + t[2] + base[max(t[0], t[1]):])
    dup = st.tuples(st.integers(0, n - 1), st.integers(1, 64)).map(
        lambda t: base[:t[0] + t[1]] + base[t[0]:])
    # 32-bit fields are where GLB lengths, counts and offsets live
    word = st.tuples(st.integers(0, max(0, n // 4 - 1)),
                     st.sampled_from([0, 1, 3, 0x7FFFFFFF, 0xFFFFFFFF, 0x80000000, 12, 20])
                     ).map(lambda t: base[:4 * t[0]] + t[1].to_bytes(4, "little")
                           + base[4 * t[0] + 4:])
    return st.one_of(flip, cut, splice, dup, word)


def _apply(base: bytes, edits: list[tuple[int, int]]) -> bytes:
    b = bytearray(base)
    for pos, val in edits:
        b[pos] = val
    return bytes(b)


# -- structure-aware glTF JSON mutations --------------------------------------------------
WEIRD = st.one_of(
    st.none(), st.booleans(), st.sampled_from([-1, 0, 1, 2, 3, 4, 7, 255, 65535, 1 << 31,
                                               1 << 40, -(1 << 31), 5126, 5123, 34962]),
    st.integers(-(1 << 64), 1 << 64), st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from(["", "VEC3", "SCALAR", "MAT4", "LINEAR", "STEP", "CUBICSPLINE",
                     "weights", "rotation", "../x.bin", "/etc/passwd", "data:,", "http://x",
                     "data:application/octet-stream;base64,AAAA"]),
    st.text(max_size=6), st.lists(st.integers(-2, 9), max_size=5), st.dictionaries(
        st.sampled_from(["count", "bufferView", "byteOffset", "POSITION", "node"]),
        st.integers(-2, 40), max_size=3))


def _paths(obj: Any, prefix: tuple[Any, ...] = ()) -> list[tuple[Any, ...]]:
    out = [prefix]
    if isinstance(obj, dict):
        for k, v in obj.items():
            out += _paths(v, prefix + (k,))
    elif isinstance(obj, list) and len(obj) <= 64:
        for i, v in enumerate(obj):
            out += _paths(v, prefix + (i,))
    return out


def _replace(doc: Any, path: tuple[Any, ...], value: Any, mode: str) -> Any:
    if not path:
        return value
    d = copy.deepcopy(doc)
    parent = d
    for k in path[:-1]:
        parent = parent[k]
    if mode == "delete":
        del parent[path[-1]]
    else:
        parent[path[-1]] = value
    return d


def json_mutations(doc: dict[str, Any]) -> st.SearchStrategy[dict[str, Any]]:
    paths = [p for p in _paths(doc) if p and p[0] != "buffers"] + [("buffers", 0, "byteLength")]
    one = st.tuples(st.sampled_from(paths), WEIRD, st.sampled_from(["set", "set", "delete"]))

    def build(edits: list[tuple[tuple[Any, ...], Any, str]]) -> dict[str, Any]:
        d = doc
        for path, value, mode in edits:
            try:
                d = _replace(d, path, value, mode)
            except (KeyError, IndexError, TypeError):
                pass  # an earlier edit removed this path
        return d
    return st.lists(one, min_size=1, max_size=4).map(build)


# -- the fuzz targets ---------------------------------------------------------------------
MORPH_DOC, MORPH_BIN = mc.morph_base()
SKIN_DOC, SKIN_BIN = mc.skin_base()
MORPH_GLB = mc.glb_bytes(MORPH_DOC, MORPH_BIN)
USDA = mc.usda_mesh(mc._frames(4))


def test_bases_are_valid(work):
    assert aj.read(_file(work, ".glb", MORPH_GLB)).n_frames == 5
    assert aj.read(_file(work, ".glb", mc.glb_bytes(SKIN_DOC, SKIN_BIN))).n_frames == 5
    # samples at codes 0..3 in a 0..4 stage: every code of the range is a frame (held last)
    assert aj.read(_file(work, ".usda", USDA.encode())).n_frames == 5


@_settings("glb_bytes")
@given(data=byte_mutations(MORPH_GLB))
def test_fuzz_glb_bytes(work, data):
    RUN["glb_bytes"] += 1
    _read(_file(work, ".glb", data), **GLTF_LIMIT)


@_settings("gltf_json")
@given(doc=json_mutations(MORPH_DOC), embed=st.booleans())
def test_fuzz_gltf_json(work, doc, embed):
    RUN["gltf_json"] += 1
    if embed:
        d = copy.deepcopy(doc)
        if isinstance(d.get("buffers"), list) and d["buffers"] and isinstance(
                d["buffers"][0], dict):
            d["buffers"][0]["uri"] = mc.data_uri(MORPH_BIN)
        _read(_file(work, ".gltf", json.dumps(d).encode()), **GLTF_LIMIT)
    else:
        _read(_file(work, ".glb", mc.glb_bytes(doc, MORPH_BIN)), **GLTF_LIMIT)


@_settings("skin_json")
@given(doc=json_mutations(SKIN_DOC))
def test_fuzz_skin_json(work, doc):
    RUN["skin_json"] += 1
    _read(_file(work, ".glb", mc.glb_bytes(doc, SKIN_BIN)), **GLTF_LIMIT)


_NUMBER = re.compile(r"-?\d+(?:\.\d+)?(?:e-?\d+)?")
NUMBERS = [m.span() for m in _NUMBER.finditer(USDA)]
LINES = USDA.splitlines(keepends=True)


def usda_mutations() -> st.SearchStrategy[str]:
    num = st.lists(st.tuples(st.sampled_from(NUMBERS), st.sampled_from(
        ["-1", "0", "1e30", "nan", "inf", "-inf", "3", "99", "4294967296", "1.5", "", "("])),
        min_size=1, max_size=4).map(_sub_numbers)
    drop = st.integers(0, len(LINES) - 1).map(lambda i: "".join(LINES[:i] + LINES[i + 1:]))
    dup = st.integers(0, len(LINES) - 1).map(lambda i: "".join(LINES[:i + 1] + LINES[i:]))
    cut = st.integers(0, len(USDA) - 1).map(lambda k: USDA[:k])
    swap = st.tuples(st.integers(0, len(LINES) - 1), st.integers(0, len(LINES) - 1)).map(
        lambda t: "".join(_swap(LINES, *t)))
    return st.one_of(num, drop, dup, cut, swap)


def _sub_numbers(edits: list[tuple[tuple[int, int], str]]) -> str:
    text = USDA
    for (a, b), rep in sorted(set(edits), reverse=True):
        text = text[:a] + rep + text[b:]
    return text


def _swap(lines: list[str], i: int, j: int) -> list[str]:
    out = list(lines)
    out[i], out[j] = out[j], out[i]
    return out


@_settings("usda_text")
@given(text=usda_mutations())
def test_fuzz_usda_text(work, text):
    RUN["usda_text"] += 1
    _read(_file(work, ".usda", text.encode()))


@pytest.fixture(scope="module")
def analysis_doc(work: Path) -> tuple[dict[str, Any], bytes]:
    p = work / "analysis.glb"
    aj.write(mc.tiny_analysis(), p)
    return mc._split_glb(p.read_bytes())


def test_fuzz_analysis_glb(work, analysis_doc):
    """read_analysis on mutated analysis blocks (jump map, loops, remap, weights)."""
    doc, binary = analysis_doc
    node = next(i for i, n in enumerate(doc["nodes"]) if "assetjump" in n.get("extras", {}))
    block = doc["nodes"][node]["extras"]["assetjump"]
    small = {k: v for k, v in block.items() if k not in ("weights", "times")}

    @_settings("analysis_glb")
    @given(new=json_mutations(small))
    def run(new: dict[str, Any]) -> None:
        RUN["analysis_glb"] += 1
        d = copy.deepcopy(doc)
        d["nodes"][node]["extras"]["assetjump"] = {**block, **new} if isinstance(new, dict) \
            else new
        _read(_file(work, ".glb", mc.glb_bytes(d, binary)), aj.read_analysis)

    run()


def test_fuzz_written_glb(work):
    """aj.read on mutated files assetjump wrote (extras: topology runs, clips, closing key)."""
    from assetjump.testing import synthetic

    p = work / "written.glb"
    aj.write(synthetic.wave(n_frames=4, n_points=9, seed=2), p)
    doc, binary = mc._split_glb(p.read_bytes())

    @_settings("written_glb")
    @given(new=json_mutations(doc))
    def run(new: dict[str, Any]) -> None:
        RUN["written_glb"] += 1
        _read(_file(work, ".glb", mc.glb_bytes(new, binary)), **GLTF_LIMIT)

    run()


def test_fuzz_npz_bytes(work):
    """Byte mutations of an npz animation archive (zip and .npy headers)."""
    from assetjump.testing import synthetic

    p = work / "anim.npz"
    aj.write(synthetic.wave(n_frames=4, n_points=9, seed=3), p)
    base = p.read_bytes()

    @_settings("npz_bytes")
    @given(data=byte_mutations(base))
    def run(data: bytes) -> None:
        RUN["npz_bytes"] += 1
        _read(_file(work, ".npz", data))

    run()


def test_fuzz_ran_the_configured_cases():
    """Every target ran (at least a few examples each); total reported for the log."""
    ran = {k: v for k, v in RUN.items() if v}
    if len(ran) < len(RUN):
        pytest.skip("run the whole module to count fuzz cases")
    assert sum(ran.values()) >= 0.9 * TOTAL, RUN
    print(f"fuzz cases run: {sum(ran.values())} {RUN}")

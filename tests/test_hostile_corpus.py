"""Every case of the hostile-input corpus (tests/corpus) is refused cleanly.

For each case: the Python API raises the manifest's AssetJumpError subclass with the
manifest's message, within a memory bound relative to the file size; ``inspect`` and
``validate`` exit 1 without a traceback and name the file; ``process`` leaves no output;
the input and its folder are unchanged.
"""

from __future__ import annotations

import hashlib
import json
import sys
from pathlib import Path
from typing import Any

import pytest
from conftest import DATA, traced_peak

import assetjump as aj
from assetjump import errors
from assetjump.cli._main import COMMANDS, main

CORPUS_DIR = Path(__file__).resolve().parent / "corpus"
sys.path.insert(0, str(CORPUS_DIR))
import make_corpus  # noqa: E402

MANIFEST = json.loads((CORPUS_DIR / "manifest.json").read_text())
IDS = [c["name"] for c in MANIFEST]
#: animation cases (inputs of inspect, process, analyze) and analysis-asset cases (generate)
READ_IDS = [c["name"] for c in MANIFEST if c["api"] == "read"]
ANALYSIS_IDS = [c["name"] for c in MANIFEST if c["api"] == "read_analysis"]
#: every case but valid animations handed to read_analysis (validate rightly passes them)
BROKEN_IDS = [c["name"] for c in MANIFEST if "wrong_kind" not in c["tags"]]

#: every case may use this much traced memory plus a multiple of its file size ...
BASE_BYTES = 48 << 20
PER_BYTE = 64
#: ... and a case that claims far more data than it holds much less
HUGE_BASE_BYTES = 8 << 20
HUGE_PER_BYTE = 16


@pytest.fixture(scope="module")
def corpus(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, Any]]:
    out = tmp_path_factory.mktemp("corpus")
    cases = make_corpus.build(out)
    return out, {c.name: c for c in cases}


def _case(corpus: tuple[Path, dict[str, Any]], name: str) -> tuple[Path, Any]:
    out, cases = corpus
    if name not in cases:
        pytest.skip(f"case {name} needs ../shared/data, which is absent")
    return out / cases[name].file, cases[name]


def _sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _listing(folder: Path) -> list[str]:
    return sorted(str(p.relative_to(folder)) for p in folder.rglob("*"))


def test_manifest_matches_generator(corpus):
    _, cases = corpus
    built = make_corpus.manifest(list(cases.values()))
    expected = [c for c in MANIFEST if c["name"] in cases]
    assert built == expected, "run: python tests/corpus/make_corpus.py --manifest"
    if DATA.is_dir():  # with the real assets every case is built: none may go missing
        assert sorted(cases) == sorted(c["name"] for c in MANIFEST)
    assert len(MANIFEST) >= 60
    assert {c["error"] for c in MANIFEST} <= set(errors.__all__)


def test_valid_bases_read(corpus):
    """The files the cases are made from are valid, so each case breaks one thing."""
    out, _ = corpus
    bases = sorted(out.glob("valid_*"))
    assert len(bases) >= 10
    for p in bases:
        if "analysis" in p.name:
            an = aj.read_analysis(p)
            assert an.n_frames == 12
        else:
            anim = aj.read(p)
            assert anim.n_frames >= 5


@pytest.mark.parametrize("name", IDS)
def test_api_refuses(corpus, name):
    path, case = _case(corpus, name)
    folder_before = _listing(path.parent)
    digest = _sha(path)
    fn = aj.read if case.api == "read" else aj.read_analysis
    with traced_peak() as traced, pytest.raises(errors.AssetJumpError) as info:
        fn(path)
    peak = traced.peak
    exc = info.value
    assert type(exc).__name__ == case.error, f"{type(exc).__name__}: {exc}"
    assert case.match.lower() in str(exc).lower(), str(exc)
    assert "\n" not in str(exc)
    assert str(path) in str(exc)  # names the file
    size = path.stat().st_size
    if "huge" in case.tags:
        assert peak <= HUGE_BASE_BYTES + HUGE_PER_BYTE * size, f"peak {peak} for {size} B"
    else:
        assert peak <= BASE_BYTES + PER_BYTE * size, f"peak {peak} for {size} B"
    assert _sha(path) == digest
    assert _listing(path.parent) == folder_before


def _one_line_error(err: str, path: Path) -> str:
    lines = err.splitlines()
    assert len(lines) == 1, err
    assert "Traceback" not in err and "internal error" not in err, err
    assert str(path) in lines[0]
    return lines[0]


@pytest.mark.parametrize("name", READ_IDS)
def test_cli_inspect_one_line(corpus, name, capsys):
    path, case = _case(corpus, name)
    assert main(["inspect", str(path)]) == 1
    out, err = capsys.readouterr()
    assert out == ""
    line = _one_line_error(err, path)
    assert line.startswith("assetjump: error: ")
    assert case.match.lower() in line.lower()


@pytest.fixture
def no_khronos(monkeypatch):
    """The Khronos validator is a node subprocess per file; its own test runs a few."""
    from assetjump.formats import gltf

    monkeypatch.setattr(gltf.validation, "khronos_validate", lambda path: None)


@pytest.mark.parametrize("name", BROKEN_IDS)
def test_cli_validate_fails(corpus, name, capsys, no_khronos):
    path, _ = _case(corpus, name)
    assert main(["validate", str(path)]) == 1
    out, err = capsys.readouterr()
    assert "Traceback" not in out + err and "internal error" not in out + err
    assert len(err.splitlines()) <= 1, err
    lines = (out + err).splitlines()
    assert lines and all(str(path) in ln for ln in lines), out + err


def test_khronos_validator_on_hostile_files(corpus, capsys):
    """The real validator (node) on a few cases: findings, exit 1, no crash."""
    from assetjump.formats import gltf

    if gltf.khronos_validate(corpus[0] / "valid_morph.glb") is None:
        pytest.skip("node or tests/js/node_modules/gltf-validator not available")
    for name in ("glb_bin_chunk_cut", "accessor_past_buffer_end", "uri_dotdot",
                 "sparse_indices_not_increasing", "byte_stride_smaller_than_element",
                 "data_uri_gigabytes_claimed"):
        path, _ = _case(corpus, name)
        assert main(["validate", str(path)]) == 1
        out, err = capsys.readouterr()
        assert "Traceback" not in out + err
        assert len(err.splitlines()) <= 1


@pytest.mark.parametrize("name", READ_IDS)
def test_process_leaves_no_output(corpus, name, tmp_path, capsys):
    path, _ = _case(corpus, name)
    out_dir = tmp_path / "out"
    assert main(["process", str(path), "-o", str(out_dir)]) == 1
    _, err = capsys.readouterr()
    _one_line_error(err, path)
    assert not out_dir.exists() or not any(out_dir.iterdir())


@pytest.mark.skipif("analyze" not in COMMANDS, reason="no 'analyze' subcommand yet")
@pytest.mark.parametrize("name", READ_IDS)
def test_analyze_leaves_no_output(corpus, name, tmp_path, capsys):
    path, _ = _case(corpus, name)
    target = tmp_path / "x.jump.usda"
    assert main(["analyze", str(path), "-o", str(target)]) == 1
    _one_line_error(capsys.readouterr()[1], path)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.skipif("generate" not in COMMANDS, reason="no 'generate' subcommand yet")
@pytest.mark.parametrize("name", ANALYSIS_IDS)
def test_generate_leaves_no_output(corpus, name, tmp_path, capsys):
    path, _ = _case(corpus, name)
    target = tmp_path / "x.long.glb"
    assert main(["generate", str(path), "-o", str(target), "--frames", "20"]) == 1
    _one_line_error(capsys.readouterr()[1], path)
    assert list(tmp_path.iterdir()) == []


def test_huge_claims_bounded_rss(corpus, tmp_path):
    """Resident memory (C++ allocations included) stays small over every "huge" case."""
    out, cases = corpus
    files = [str(out / c.file) for c in cases.values() if "huge" in c.tags]
    script = (
        "import json, resource, sys\n"
        "import assetjump as aj\n"
        "from assetjump.errors import AssetJumpError\n"
        "aj.read(sys.argv[1])\n"  # warm: imports, USD plugins
        "base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss\n"
        "for f in json.loads(sys.argv[2]):\n"
        "    for fn in (aj.read, aj.read_analysis):\n"
        "        try:\n"
        "            fn(f)\n"
        "        except AssetJumpError:\n"
        "            pass\n"
        "print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - base)\n")
    import subprocess

    proc = subprocess.run([sys.executable, "-c", script, str(out / "valid_usd.usda"),
                           json.dumps(files)], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    grown_kib = int(proc.stdout.strip().splitlines()[-1])
    assert len(files) >= 8
    assert grown_kib < 64 * 1024, f"max RSS grew by {grown_kib} KiB over {len(files)} cases"


def _chain_doc(n: int) -> tuple[dict[str, Any], bytes]:
    """The morph quad under a chain of ``n`` nodes, each translating by (0, 0.001, 0)."""
    doc, binary = make_corpus.morph_base()
    mesh_node = dict(doc["nodes"][0])
    doc["nodes"] = [{"name": f"n{i}", "translation": [0.0, 0.001, 0.0],
                     "children": [i + 1]} for i in range(n)] + [mesh_node]
    doc["scenes"][0]["nodes"] = [0]
    doc["animations"][0]["channels"][0]["target"]["node"] = n
    return doc, binary


def test_deep_node_chain_reads_in_world_space(tmp_path):
    """20,000 nested nodes: no recursion error, world transform composed down the chain."""
    import numpy as np

    n = 20_000
    p = tmp_path / "deep.glb"
    p.write_bytes(make_corpus.glb_bytes(*_chain_doc(n)))
    flat = aj.read(p, space="local")
    anim = aj.read(p)
    np.testing.assert_allclose(anim.points - flat.points,
                               np.broadcast_to([0.0, n * 0.001, 0.0], anim.points.shape),
                               atol=1e-3)
    cyc_doc, binary = _chain_doc(n)
    cyc_doc["nodes"][n]["children"] = [0]  # the mesh node closes the chain into a cycle
    q = tmp_path / "cycle.glb"
    q.write_bytes(make_corpus.glb_bytes(cyc_doc, binary))
    with pytest.raises(errors.ReadError, match=r"cycle|more than one parent"):
        aj.read(q)


def test_huge_sidecar_reads_only_declared_bytes(tmp_path):
    """A 1 GiB (sparse) .bin behind a 200-byte buffer: only byteLength bytes are read."""
    doc, binary = make_corpus.morph_base()
    big = tmp_path / "quad.bin"
    with open(big, "wb") as fh:
        fh.write(binary)
        fh.truncate(1 << 30)
    doc["buffers"][0]["uri"] = "quad.bin"
    p = tmp_path / "quad.gltf"
    p.write_text(json.dumps(doc))
    with traced_peak() as traced:
        anim = aj.read(p)
    peak = traced.peak
    assert anim.n_frames == 5
    assert peak < 16 << 20


def test_memory_limit_env(corpus):
    """ASSETJUMP_MEMORY_LIMIT caps the CLI's address space; a bad value is a usage error."""
    import os
    import subprocess

    out, _ = corpus
    ok = out / "valid_usd.usda"
    for value, rc in (("8G", 0), ("8192m", 0), ("lots", 2)):
        proc = subprocess.run([sys.executable, "-m", "assetjump", "inspect", str(ok)],
                              capture_output=True, text=True, timeout=120,
                              env={**os.environ, "ASSETJUMP_MEMORY_LIMIT": value})
        assert proc.returncode == rc, proc.stderr
        assert "Traceback" not in proc.stderr
    code = ("import resource, sys; sys.argv = ['x', 'inspect', sys.argv[1]]\n"
            "from assetjump.cli._main import _limit_memory\n"
            "_limit_memory(); print(resource.getrlimit(resource.RLIMIT_AS)[0])\n")
    proc = subprocess.run([sys.executable, "-c", code, str(ok)], capture_output=True,
                          text=True, timeout=120,
                          env={**os.environ, "ASSETJUMP_MEMORY_LIMIT": "3G"})
    assert int(proc.stdout.strip()) == 3 << 30, proc.stderr


@pytest.mark.parametrize("rle", [[[4, 10**8]], [[4, 10**12]], [[4, 10**30]], [[4, -9]],
                                 [["a", 9]], "x"])
def test_bogus_polygon_sizes_fall_back_to_triangles(tmp_path, rle):
    """extras.assetjump polygon sizes that do not fit the triangles are ignored, cheaply."""
    from assetjump.testing import synthetic

    src = tmp_path / "w.glb"
    aj.write(synthetic.wave(n_frames=4, n_points=16, seed=1), src)
    doc, binary = make_corpus._split_glb(src.read_bytes())
    block = doc["nodes"][0]["extras"]["assetjump"]
    assert block["topology"]["faceVertexCounts"] == [[4, 9]]
    block["topology"]["faceVertexCounts"] = rle
    p = tmp_path / "bogus.glb"
    p.write_bytes(make_corpus.glb_bytes(doc, binary))
    with traced_peak() as traced:
        anim = aj.read(p)
    peak = traced.peak
    assert anim.n_faces == 18 and set(anim.face_vertex_counts.tolist()) == {3}
    assert peak < 8 << 20

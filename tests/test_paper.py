"""The paper reproduction (benchmarks/paper.py) cannot silently rot.

- The script's reduced setting, run here, stays within tolerance of the committed table
  ``docs/paper-reproduction.json`` (the same rows as the full run).
- The committed ``docs/paper-reproduction.md`` is exactly what the script renders from the
  committed table, and the figures it embeds exist.
- The committed E(c), E*(c), KG and compression numbers agree with an independent
  reference: a plain numpy SVD of the raw vertex positions and the byte formula.
"""

from __future__ import annotations

import copy
import importlib.util
import json
import re
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).parents[1]
DATA = ROOT / ".." / "shared" / "data"
DOCS = ROOT / "docs"
TABLE = DOCS / "paper-reproduction.json"
DOC = DOCS / "paper-reproduction.md"


def _load_script():
    spec = importlib.util.spec_from_file_location("paper_reproduction",
                                                  ROOT / "benchmarks" / "paper.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod
    spec.loader.exec_module(mod)
    return mod


paper = _load_script()


@pytest.fixture(scope="module")
def committed() -> dict:
    return json.loads(TABLE.read_text())


@pytest.fixture(scope="module")
def reduced() -> dict:
    if not (DATA / "gltf" / "Fox" / "Fox.glb").is_file():
        pytest.skip("real assets missing: ../shared/data is not next to the project")
    return paper.compute(reduced=True)


# ------------------------------------------------------------------- the committed files


def test_committed_table_is_a_full_run(committed):
    assert committed["reduced"] is False
    assert set(committed["table1"]) == {a["key"] for a in paper.ASSETS}
    assert set(committed["sweeps"]) == {k for k, *_ in paper.SWEEP_ASSETS}
    assert committed["timing"]["rows"], "the full run times every asset"
    for key, t in committed["table1"].items():
        assert [r["c"] for r in t["rows"]] == [c for c in paper.COMPONENTS
                                               if c <= t["frames"] - 1], key


def test_document_is_rendered_from_the_committed_table(committed):
    assert DOC.read_text() == paper.render_markdown(committed), (
        "docs/paper-reproduction.md is stale: rerun python3 benchmarks/paper.py")


def test_embedded_figures_exist_and_docs_stay_small(committed):
    text = DOC.read_text()
    images = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", text)
    assert len(images) >= 3
    for name in images:
        png = DOCS / name
        assert png.is_file(), name
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", name
    assert (DOCS / "demo-sheet.png").is_file()
    total = sum(p.stat().st_size for p in DOCS.iterdir() if p.is_file())
    assert total < 2 * 2**20, f"docs/ holds {total} bytes"


# ------------------------------------------------------------------- the reduced run


def test_reduced_run_matches_committed_table(reduced, committed):
    expected = {a["key"] for a in paper.ASSETS if a["reduced"]}
    assert set(reduced["table1"]) == expected, reduced.get("skipped")
    assert set(reduced["sweeps"]) == {k for k, _, _, ci in paper.SWEEP_ASSETS if ci}
    problems = paper.check(reduced, committed)
    assert not problems, "\n".join(problems[:20])
    assert len(paper.compared_values(reduced)) > 200


def test_check_detects_a_drifted_number(reduced, committed):
    bad = copy.deepcopy(reduced)
    bad["table1"]["fox_all"]["rows"][2]["E"] *= 1.01
    bad["sweeps"]["fox_survey"]["sigma"][0]["distinct_transitions"] += 50
    problems = paper.check(bad, committed)
    assert any("fox_all.c5.E:" in p for p in problems)
    assert any("distinct_transitions" in p for p in problems)


# ------------------------------------------------------------------- independent reference


def _reference_errors(points: np.ndarray, c: int) -> dict[str, float]:
    """E(c), both forms of E*(c) and KG, by explicit reconstruction of every vertex.

    A float64 PCA from ``numpy.linalg.eigh`` of the frames' Gram matrix (an eigh of the
    l x l matrix rather than an SVD of l x 3N, which OpenBLAS makes slow on a loaded
    machine), then the reconstructed frames and velocities themselves, not the norm
    identities the engine uses. Sums run over frames 1..l-2.
    """
    a = points.reshape(points.shape[0], -1).astype(np.float64)
    l, n = a.shape[0], points.shape[1]

    def rebuilt(x: np.ndarray) -> np.ndarray:
        m = x.mean(axis=0)
        xc = x - m
        vals, vecs = np.linalg.eigh(xc @ xc.T)
        u = vecs[:, np.argsort(vals)[::-1][:c]]
        return m + u @ (u.T @ xc)

    fr = np.arange(1, l - 1)
    rec = rebuilt(a)
    e = float(np.sum(np.sum((a - rec) ** 2, axis=1)[fr] / np.sum(a**2, axis=1)[fr]))
    # velocities: central differences inside, one-sided at the ends; their own PCA
    v = np.empty_like(a)
    v[1:-1] = (a[2:] - a[:-2]) / 2
    v[0], v[-1] = a[1] - a[0], a[-1] - a[-2]
    dv = ((v - rebuilt(v)) ** 2)[fr]
    den = np.sum(v**2, axis=1)[fr]
    ok = den > 0
    ratio = float(np.sum(np.sum(dv, axis=1)[ok] / den[ok]))
    pooled = float(dv.sum() / den.sum())
    dvv = dv.reshape(fr.size, n, 3).sum(axis=2)
    vv = (v[fr] ** 2).reshape(fr.size, n, 3).sum(axis=2)
    per_vertex = float(np.sum(np.divide(dvv, vv, out=np.zeros_like(vv), where=vv > 0)) / n)
    pts = points.astype(np.float64)
    centred = pts - pts.mean(axis=1, keepdims=True)
    kg = 100 * np.linalg.norm(a - rec) / np.linalg.norm(centred)
    return {"E": e, "E_star_ratio": ratio, "E_star_per_vertex": per_vertex,
            "E_star_pooled": pooled, "KG": float(kg)}


@pytest.mark.parametrize("key", ["fox_walk", "rigged_glb"])
def test_table1_against_numpy_svd(committed, key):
    asset = next(a for a in paper.ASSETS if a["key"] == key)
    try:
        anim = paper._load(asset)
    except FileNotFoundError as exc:
        pytest.skip(str(exc))
    t = committed["table1"][key]
    assert (t["frames"], t["points"]) == (anim.n_frames, anim.n_points)
    for row in t["rows"]:
        c = row["c_used"]
        if c >= t["rank"]:
            continue  # exact reconstruction: both sides are rounding noise
        ref = _reference_errors(np.asarray(anim.points), c)
        es = ref["E_star_per_vertex" if t["E_star_form"] == "per-vertex" else "E_star_ratio"]
        assert row["E"] == pytest.approx(ref["E"], rel=1e-3, abs=1e-9), (key, c)
        assert row["KG"] == pytest.approx(ref["KG"], rel=1e-3, abs=1e-6), (key, c)
        assert row["E_star"] == pytest.approx(es, rel=1e-3, abs=1e-7), (key, c)
        assert row["E_star_pooled"] == pytest.approx(ref["E_star_pooled"], rel=1e-3,
                                                     abs=1e-9), (key, c)
        assert row["E_mean"] == pytest.approx(row["E"] / t["E_terms"], rel=1e-9)


def test_compression_bytes_follow_the_formula(committed):
    for key, t in committed["table1"].items():
        cm = t["compression"]
        l, n3 = t["frames"], 3 * t["points"]
        stream = 4 * l * n3
        assert cm["positions"] == pytest.approx(stream / (4 * ((cm["c"] + 1) * n3 + l * cm["c"])))
        assert cm["velocities"] == pytest.approx(
            stream / (4 * ((cm["c_star"] + 1) * n3 + l * cm["c_star"])))
        assert cm["raw_bytes"] in (stream, 2 * stream), key
        assert cm["total"] == pytest.approx(cm["raw_bytes"] / cm["stored_bytes"])
        assert f"l={l}, N={t['points']}, c={cm['c']}, c*={cm['c_star']}" in cm["formula"]


def test_paper_table_is_quoted_verbatim(committed):
    paper_t = committed["paper"]["table1"]
    assert paper_t["avatar"]["E"] == [25.06, 4.96, 1.63, 0.99]
    assert paper_t["avatar"]["E_star"] == [188.55, 121.25, 48.49, 26.09]
    assert paper_t["skeleton"]["E"] == [31.79, 16.19, 8.042, 5.09]
    assert paper_t["skeleton"]["E_star"] == [172.14, 151.95, 92.76, 73.82]
    text = DOC.read_text()
    for v in ("25.06", "188.55", "31.79", "73.82", "1:15", "1:13"):
        assert v in text

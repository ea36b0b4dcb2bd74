"""Batch processing: Dask LocalCluster and process pool, failures isolated, resume."""

from __future__ import annotations

import json

import pytest

import assetjump as aj
from assetjump.batch import batch, expand_sources, task_key
from assetjump.cli import main
from assetjump.testing import wave

FAST = {"analysis": {"n_components": 4, "n_velocity_components": 2},
        "analysis_formats": ["npz"], "sequence_format": "usdc",
        "sequences": [{"name": "long", "n_frames": 40}],
        "contact_sheet": {"count": 4, "size": 48}, "figure": False}


@pytest.fixture
def folder(tmp_path):
    src = tmp_path / "in"
    (src / "sub").mkdir(parents=True)
    aj.write(wave(24, 120, seed=1), src / "a.npz")
    aj.write(wave(30, 150, seed=2), src / "sub" / "b.npz")
    (src / "broken.npz").write_bytes(b"not an archive")
    (src / "notes.txt").write_text("ignored: not an animation suffix")
    return src


def test_expand_sources(folder, tmp_path):
    files = expand_sources([folder])
    assert [f.name for f in files] == ["a.npz", "broken.npz", "b.npz"]
    listing = tmp_path / "list.txt"
    listing.write_text("in/a.npz\n# comment\n\nin/sub/b.npz\n")
    assert [f.name for f in expand_sources([f"@{listing}"])] == ["a.npz", "b.npz"]
    assert [f.name for f in expand_sources([str(folder / "**" / "b.npz")])] == ["b.npz"]


def test_key_changes_with_input_and_options(folder):
    a = folder / "a.npz"
    assert task_key(a, FAST) == task_key(a, dict(FAST))
    assert task_key(a, FAST) != task_key(a, {**FAST, "seed": 1})
    assert task_key(a, FAST) != task_key(folder / "sub" / "b.npz", FAST)


@pytest.mark.parametrize("use_dask", [True, False], ids=["dask-localcluster", "process-pool"])
def test_batch_isolates_failures_and_resumes(folder, tmp_path, use_dask):
    pytest.importorskip("distributed") if use_dask else None
    out = tmp_path / "out"
    s = batch([folder], out, FAST, workers=2, use_dask=use_dask)
    assert s.backend == ("dask" if use_dask else "process-pool")
    assert sorted(r["source"].rsplit("/", 1)[1] for r in s.succeeded) == ["a.npz", "b.npz"]
    assert len(s.failed) == 1 and "broken.npz" in s.failed[0]["error"]
    assert "\n" not in s.failed[0]["error"]
    report = json.loads((out / "a" / "report.json").read_text())
    assert report["key"] and any(o["kind"] == "sequence" for o in report["outputs"])
    summary = json.loads((out / "batch-summary.json").read_text())
    assert len(summary["succeeded"]) == 2 and len(summary["failed"]) == 1

    # resume: finished assets are skipped, the broken one is retried, a changed one redone
    aj.write(wave(26, 120, seed=9), folder / "a.npz")
    s2 = batch([folder], out, FAST, workers=2, use_dask=use_dask)
    assert [r["source"].rsplit("/", 1)[1] for r in s2.skipped] == ["b.npz"]
    assert [r["source"].rsplit("/", 1)[1] for r in s2.succeeded] == ["a.npz"]
    assert len(s2.failed) == 1


def test_cli_batch_exit_code_and_json(folder, tmp_path, capsys):
    cfg = tmp_path / "opts.json"
    cfg.write_text(json.dumps(FAST))
    code = main(["batch", str(folder / "a.npz"), str(folder / "broken.npz"), "-o",
                 str(tmp_path / "o"), "--no-dask", "--workers", "1", "--config", str(cfg),
                 "--json"])
    assert code == 1
    summary = json.loads(capsys.readouterr().out)
    assert summary["backend"] == "process-pool"
    assert len(summary["succeeded"]) == 1 and len(summary["failed"]) == 1

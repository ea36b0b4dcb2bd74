"""CLI frame: version, plugins, inspect, the error boundary and exit codes."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

import assetjump as aj
from assetjump.cli import main
from assetjump.testing import multi_clip


@pytest.fixture
def npz_file(tmp_path):
    p = tmp_path / "multi.npz"
    aj.write(multi_clip(n_points=64, frames=(6, 5, 4), normals=False), p)
    return p


def test_version(capsys):
    assert main(["--version"]) == 0
    assert capsys.readouterr().out.strip() == f"assetjump {aj.__version__}"


def test_no_command_is_usage_error(capsys):
    assert main([]) == 2


def test_bad_option_is_usage_error(capsys):
    assert main(["inspect"]) == 2
    assert "usage" in capsys.readouterr().err


def test_inspect_text_and_json(npz_file, capsys):
    assert main(["inspect", str(npz_file)]) == 0
    out = capsys.readouterr().out
    assert "frames 15" in out and "walk[0:6]" in out
    assert main(["inspect", str(npz_file), "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["frames"] == 15 and report["points"] == 64
    assert [c["name"] for c in report["clips"]] == ["walk", "run", "idle"]
    assert len(report["bounds"]["min"]) == 3


def test_bad_input_is_one_line_exit_1(tmp_path, capsys):
    bad = tmp_path / "bad.npz"
    bad.write_text("not a zip")
    assert main(["inspect", str(bad)]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and str(bad) in err and "Traceback" not in err


def test_installed_script_runs(npz_file):
    exe = [sys.executable, "-m", "assetjump"]
    r = subprocess.run([*exe, "inspect", str(npz_file), "--json"], capture_output=True,
                       text=True, check=False)
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["frames"] == 15
    r = subprocess.run([*exe, "inspect", str(npz_file) + ".missing"], capture_output=True,
                       text=True, check=False)
    assert r.returncode == 1 and "no such file" in r.stderr and "Traceback" not in r.stderr


def test_import_is_light():
    code = ("import sys, assetjump; heavy = [m for m in ('pxr', 'pygltflib', 'OpenImageIO', "
            "'scipy') if m in sys.modules]; print(','.join(heavy))")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert r.stdout.strip() == ""

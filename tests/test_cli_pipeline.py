"""The user's face: every subcommand end to end, process() reports, demo, exit codes."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import jsonschema
import pytest
from conftest import data_file

import assetjump as aj
from assetjump.cli import main
from assetjump.pipeline import DEFAULT_OPTIONS, load_options
from assetjump.testing import multi_clip

SCHEMA = json.loads((Path(aj.__file__).parent / "schemas" / "report.schema.json").read_text())
FAST = {"analysis": {"n_components": 6, "n_velocity_components": 3},
        "analysis_formats": ["usdc", "glb"],
        "sequences": [{"name": "long", "seconds": 3.0}, {"name": "loop", "loop_length": "auto"}],
        "contact_sheet": {"count": 4, "size": 64}}


@pytest.fixture(scope="module")
def multi_npz(tmp_path_factory):
    p = tmp_path_factory.mktemp("src") / "multi.npz"
    aj.write(multi_clip(n_points=200, frames=(40, 30, 30)), p)
    return p


def run_json(capsys, argv):
    code = main([*argv, "--json"])
    out = capsys.readouterr()
    assert code == 0, out.err
    return json.loads(out.out)


def test_process_report_matches_schema(multi_npz, tmp_path):
    report = aj.process(multi_npz, tmp_path / "out", FAST)
    data = report.to_json()
    jsonschema.validate(data, SCHEMA)
    kinds = sorted(o["kind"] for o in data["outputs"])
    assert kinds == ["analysis", "analysis", "figure", "figure", "sequence", "sequence", "sheet"]
    for o in data["outputs"]:
        assert Path(o["path"]).stat().st_size == o["bytes"] > 0
    assert data["sequences"][1]["is_loop"] is True
    assert set(data["timings"]) >= {"read", "analyze", "contact sheet"}
    assert data["versions"]["usd-core"] != "not installed"
    # the analysis asset it wrote reads back and generates again
    an = aj.read_analysis(report.output("analysis")[0])
    assert an.n_components == 6


def test_process_quality_probe_can_be_turned_off(multi_npz, tmp_path):
    fast = {**FAST, "analysis_formats": ["glb"], "sequences": [],
            "figure": False}
    on = aj.process(multi_npz, tmp_path / "on", fast).to_json()
    assert on["analysis"]["quality"]["steering"]["pairs"] == 6
    off = aj.process(multi_npz, tmp_path / "off", {**fast, "quality": False}).to_json()
    assert "quality" not in off["analysis"]
    jsonschema.validate(off, SCHEMA)
    with pytest.raises(aj.AssetJumpError, match="'quality' must be true or false"):
        aj.process(multi_npz, tmp_path / "bad", {**fast, "quality": "no"})
    assert not (tmp_path / "bad").exists()


def test_config_file_pins_options(tmp_path):
    cfg = tmp_path / "opts.toml"
    cfg.write_text('seed = 4\nsequence_format = "usdc"\n[analysis]\nn_components = 3\n'
                   '[contact_sheet]\ncount = 2\n')
    opts = load_options(cfg)
    assert opts["seed"] == 4 and opts["analysis"]["n_components"] == 3
    assert opts["analysis"]["n_velocity_components"] == 5
    assert opts["contact_sheet"] == {**DEFAULT_OPTIONS["contact_sheet"], "count": 2}
    bad = tmp_path / "bad.toml"
    bad.write_text("sead = 4\n")
    with pytest.raises(aj.AssetJumpError, match=r"bad\.toml: unknown option 'sead'"):
        load_options(bad)


def test_analyze_generate_inspect_validate_on_usd_and_gltf(multi_npz, tmp_path, capsys):
    for ext in ("usda", "glb"):
        an_path = tmp_path / f"m.jump.{ext}"
        rep = run_json(capsys, ["analyze", str(multi_npz), "-o", str(an_path),
                                "--components", "5", "--sigma", "0.2", "--no-local-maxima"])
        assert rep["analysis"]["components"] == 5
        assert rep["options"]["jump_map"]["local_maxima"] is False
        seq_path = tmp_path / f"m.seq.{'usdc' if ext == 'usda' else 'gltf'}"
        rep = run_json(capsys, ["generate", str(an_path), "-o", str(seq_path), "--frames", "90",
                                "--schedule", "walk:30,run:30,idle:30", "--seed", "3"])
        assert rep["frames"] == 90
        insp = run_json(capsys, ["inspect", str(seq_path)])
        assert insp["frames"] == 90 and insp["points"] == 200
        for f in (an_path, seq_path):
            assert main(["validate", str(f)]) == 0, capsys.readouterr().err
        capsys.readouterr()
        loop = tmp_path / f"m.loop.{ext}"
        lengths = aj.read_analysis(an_path).loop_table.lengths
        rep = run_json(capsys, ["generate", str(an_path), "-o", str(loop), "--loop",
                                str(int(lengths[len(lengths) // 2]))])
        assert rep["is_loop"] is True


def test_thumbnails_and_plot(multi_npz, tmp_path, capsys):
    an_path = tmp_path / "m.jump.usdc"
    assert main(["analyze", str(multi_npz), "-o", str(an_path), "-q"]) == 0
    sheet = tmp_path / "sheet.png"
    assert main(["thumbnails", str(multi_npz), "-o", str(sheet), "--count", "4",
                 "--size", "64"]) == 0
    fig = tmp_path / "fig.png"
    assert main(["plot", str(an_path), "-o", str(fig)]) == 0
    assert sheet.stat().st_size > 1000 and fig.stat().st_size > 1000


def test_bad_input_and_usage_exit_codes(tmp_path, capsys):
    bad = tmp_path / "bad.glb"
    bad.write_bytes(b"glTF\x02\x00\x00\x00\x08\x00\x00\x00")
    out = tmp_path / "x.jump.usda"
    assert main(["analyze", str(bad), "-o", str(out)]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "bad.glb" in err and "Traceback" not in err
    assert not out.exists() and sorted(p.name for p in tmp_path.iterdir()) == ["bad.glb"]
    assert main(["generate", str(bad), "-o", str(out)]) == 2
    assert main(["analyze", str(bad)]) == 2
    assert main(["nonsense"]) == 2


def test_analyze_real_fox_walk(tmp_path, capsys):
    fox = data_file("gltf", "Fox", "Fox.glb")
    rep = run_json(capsys, ["analyze", str(fox), "--clip", "Walk", "-o",
                            str(tmp_path / "fox.jump.glb")])
    assert rep["analysis"]["frames"] > 10 and rep["analysis"]["clips"][0]["name"] == "Walk"


def test_demo_writes_everything_it_lists(tmp_path, capsys):
    data = run_json(capsys, ["demo", "-o", str(tmp_path / "demo")])
    jsonschema.validate({k: v for k, v in data.items() if k != "sources"}, SCHEMA)
    listed = [Path(o["path"]) for o in data["outputs"]] + [Path(s) for s in data["sources"]]
    assert all(p.exists() and p.stat().st_size > 0 for p in listed)
    for p in listed:
        if p.suffix in (".usda", ".usdc", ".glb"):
            assert main(["validate", str(p)]) == 0, capsys.readouterr().err
    long = next(s for s in data["sequences"] if s["name"] == "long")
    assert long["frames"] == 30 * 24


def test_installed_console_script(multi_npz, tmp_path):
    import shutil

    exe = shutil.which("assetjump")
    if exe is None:
        pytest.skip("assetjump console script not on PATH (package not installed)")
    r = subprocess.run([exe, "analyze", str(multi_npz), "-o", str(tmp_path / "a.jump.glb"),
                        "--json"], capture_output=True, text=True, check=False)
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["analysis"]["frames"] == 100
    r = subprocess.run([sys.executable, "-m", "assetjump", "generate", str(tmp_path / "nope"),
                        "-o", str(tmp_path / "x.glb"), "--frames", "5"],
                       capture_output=True, text=True, check=False)
    assert r.returncode == 1 and r.stderr.count("\n") == 1

"""Validation: pxr.UsdValidation on every written file, assetjump's own rules, the CLI."""

from __future__ import annotations

import dataclasses
import json
import shutil
import types
from pathlib import Path

import numpy as np
import pytest
from test_usd_support import RIGGED_USDZ, need, random_sequence, svd_analysis

import assetjump as aj
import assetjump.formats.usd
from assetjump.cli._main import main
from assetjump.formats import usd
from assetjump.formats._registry import FormatSpec


@pytest.fixture(scope="module")
def analysis() -> aj.Analysis:
    from assetjump.testing.synthetic import multi_clip

    return svd_analysis(multi_clip(n_points=250, frames=(20, 16, 12)), c=5, cv=2)


@pytest.fixture(scope="module")
def written(tmp_path_factory: pytest.TempPathFactory, analysis: aj.Analysis) -> list[Path]:
    d = tmp_path_factory.mktemp("written")
    seq = random_sequence(analysis, n_frames=60)
    out = []
    for suffix in ("usda", "usdc", "usdz"):
        out.append(aj.write(analysis, d / f"a.jump.{suffix}"))
        out.append(aj.write(seq, d / f"s.w.{suffix}", bake="weights"))
        out.append(aj.write(seq, d / f"s.p.{suffix}", bake="points"))
        from assetjump.testing.synthetic import wave

        out.append(aj.write(wave(8, 64), d / f"anim.{suffix}"))
    return out


def _full_usd_validation(path: Path) -> list[str]:
    """Every registered pxr.UsdValidation validator, run directly (not through assetjump)."""
    from pxr import Usd, UsdValidation

    stage = Usd.Stage.Open(str(path))
    reg = UsdValidation.ValidationRegistry()
    ctx = UsdValidation.ValidationContext(validators=reg.GetOrLoadAllValidators())
    return [e.GetErrorAsString() for e in ctx.Validate(stage)
            if not e.HasNoError() and e.GetType() == UsdValidation.ValidationErrorType.Error]


def test_every_written_file_passes_full_usd_validation(written: list[Path]) -> None:
    from pxr import UsdValidation

    reg = UsdValidation.ValidationRegistry()
    names = {v.GetMetadata().name for v in reg.GetOrLoadAllValidators()}
    assert len(names) >= 30  # the full set of usd-core's validators, plus ours
    for f in written:
        assert _full_usd_validation(f) == [], f.name
        assert [x for x in usd.validate(f) if x["severity"] == "error"] == [], f.name


def test_own_validators_are_registered_with_usd_validation(written: list[Path]) -> None:
    from pxr import UsdValidation

    usd.validate(written[0])
    reg = UsdValidation.ValidationRegistry()
    for name in ("JumpMapRowsSumToOne", "EigenframeCountsConsistent", "LoopTablePlayable"):
        assert reg.HasValidator(f"assetjump:{name}")
        assert "assetjump" in reg.GetOrLoadValidatorByName(f"assetjump:{name}") \
            .GetMetadata().GetKeywords()


def _edit(src: Path, dst: Path, fn: object) -> Path:
    from pxr import Usd

    shutil.copy(src, dst)
    stage = Usd.Stage.Open(str(dst))
    fn(stage)  # type: ignore[operator]
    stage.GetRootLayer().Save()
    return dst


def test_jump_map_rows_must_sum_to_one(tmp_path: Path, written: list[Path]) -> None:
    from pxr import Vt

    def spoil(stage: object) -> None:
        attr = stage.GetDefaultPrim().GetAttribute("assetjump:jumpMap:probabilities")  # type: ignore[attr-defined]
        p = np.array(attr.Get())
        p[5] += 0.25
        attr.Set(Vt.DoubleArray.FromNumpy(p))

    bad = _edit(written[0], tmp_path / "bad.usda", spoil)
    codes = [f["code"] for f in usd.validate(bad) if f["severity"] == "error"]
    assert codes == ["assetjump:JumpMapRowsSumToOne.JumpMapRowSum"]
    # also visible to anyone who runs UsdValidation in a process that imported assetjump
    assert any("JumpMapRowSum" in e for e in _full_usd_validation(bad))


def test_eigenframe_counts_must_agree(tmp_path: Path, written: list[Path]) -> None:
    def spoil(stage: object) -> None:
        root = stage.GetDefaultPrim()  # type: ignore[attr-defined]
        root.GetAttribute("assetjump:nComponents").Set(7)

    bad = _edit(written[0], tmp_path / "bad.usda", spoil)
    errors = [f for f in usd.validate(bad) if f["severity"] == "error"]
    assert errors and all(f["code"].startswith("assetjump:EigenframeCountsConsistent.")
                          for f in errors)
    assert any("skel:blendShapes has 5 entries but assetjump:nComponents is 7" in f["message"]
               for f in errors)


def test_loops_must_be_playable(tmp_path: Path, written: list[Path]) -> None:
    from pxr import Vt

    def spoil(stage: object) -> None:
        attr = stage.GetDefaultPrim().GetAttribute("assetjump:loops:lengths")  # type: ignore[attr-defined]
        attr.Set(Vt.IntArray([3, 4]))

    bad = _edit(written[0], tmp_path / "bad.usda", spoil)
    codes = {f["code"] for f in usd.validate(bad) if f["severity"] == "error"}
    assert codes == {"assetjump:LoopTablePlayable.LoopLength"}


def test_unreadable_analysis_is_reported(tmp_path: Path, written: list[Path]) -> None:
    # no specific rule covers a format version from the future: the readability rule does
    def spoil(stage: object) -> None:
        stage.GetDefaultPrim().GetAttribute("assetjump:formatVersion").Set(99)  # type: ignore[attr-defined]

    bad = _edit(written[0], tmp_path / "bad.usda", spoil)
    errors = [f for f in usd.validate(bad) if f["severity"] == "error"]
    assert [f["code"] for f in errors] == ["assetjump:AnalysisReadable.AnalysisUnreadable"]
    assert "formatVersion 99 not supported" in errors[0]["message"]


def test_each_rule_runs_once_on_a_readable_analysis(tmp_path: Path, written: list[Path],
                                                   monkeypatch: pytest.MonkeyPatch) -> None:
    from pxr import Usd

    from assetjump.formats.usd import validation

    calls: list[str] = []
    for name, (fn, doc) in list(validation.RULES.items()):
        if fn is not validation.readable_findings:
            monkeypatch.setitem(validation.RULES, name, (
                lambda root, _fn=fn, _n=name: calls.append(_n) or _fn(root), doc))
    good = Usd.Stage.Open(str(written[0]))
    # readable: the other rules (validators of their own) are not asked again
    assert validation.readable_findings(good.GetDefaultPrim()) == [] and calls == []

    def spoil(stage: object) -> None:
        stage.GetDefaultPrim().GetAttribute("assetjump:formatVersion").Set(99)  # type: ignore[attr-defined]

    bad = Usd.Stage.Open(str(_edit(written[0], tmp_path / "bad.usda", spoil)))
    # unreadable: they are, so a finding they already report is not reported twice
    assert [c for c, _, _ in validation.readable_findings(bad.GetDefaultPrim())] == [
        "AnalysisUnreadable"]
    assert sorted(calls) == sorted(n for n, (fn, _) in validation.RULES.items()
                                   if n != "AnalysisReadable")


def test_usd_core_rules_are_reported(tmp_path: Path) -> None:
    from pxr import Usd, UsdGeom

    f = tmp_path / "plain.usda"
    stage = Usd.Stage.CreateNew(str(f))
    UsdGeom.Mesh.Define(stage, "/m")
    stage.GetRootLayer().Save()
    codes = {x["code"] for x in usd.validate(f)}
    assert "usdGeomValidators:StageMetadataChecker.MissingUpAxisMetadata" in codes
    assert "usdValidation:StageMetadataChecker.MissingDefaultPrim" in codes


def test_unopenable_file_is_one_error(tmp_path: Path) -> None:
    bad = tmp_path / "bad.usda"
    bad.write_text("#usda 1.0\ndef Mesh \"m\" {\n")
    (finding,) = usd.validate(bad)
    assert finding["severity"] == "error" and finding["code"] == "assetjump:Open"


def test_rigged_simple_source_has_no_validation_errors() -> None:
    errors = [f for f in usd.validate(need(RIGGED_USDZ)) if f["severity"] == "error"]
    assert errors == []


# -- the CLI -------------------------------------------------------------------------

def test_cli_validate_ok_and_json(written: list[Path], capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["validate", str(written[0])]) == 0
    out = capsys.readouterr().out
    assert out.strip().endswith("0 error(s), 0 warning(s) (usd)")
    assert main(["validate", "--json", str(written[1])]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["validated"] is True and report["errors"] == 0 and report["format"] == "usd"


def test_cli_validate_exit_1_on_errors(tmp_path: Path, written: list[Path],
                                       capsys: pytest.CaptureFixture[str]) -> None:
    def spoil(stage: object) -> None:
        stage.GetDefaultPrim().GetAttribute("assetjump:nComponents").Set(2)  # type: ignore[attr-defined]

    bad = _edit(written[0], tmp_path / "bad.usda", spoil)
    assert main(["validate", str(bad)]) == 1
    lines = capsys.readouterr().out.strip().splitlines()
    assert all(": error: assetjump:EigenframeCountsConsistent." in ln for ln in lines[:-1])
    assert lines[-1].endswith("(usd)") and "0 error(s)" not in lines[-1]


def test_cli_validate_dispatches_to_any_format(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    from assetjump.cli import validate as cli_validate

    f = tmp_path / "x.fake"
    f.write_text("x")
    seen = []

    def fake_validate(path: Path) -> list[dict[str, str]]:
        seen.append(path)
        return [{"severity": "warning", "code": "fake:W", "message": "meh"},
                {"severity": "error", "code": "fake:E", "message": "bad"}]

    with_validator = types.SimpleNamespace(validate=fake_validate)
    spec = FormatSpec("fake", (".fake",), "fake")
    monkeypatch.setattr("assetjump.formats._registry.find_format",
                        lambda *a, **k: (spec, with_validator))
    assert main(["validate", str(f)]) == 1
    out = capsys.readouterr().out
    assert f"{f}: error: fake:E: bad" in out and f"{f}: warning: fake:W: meh" in out
    assert seen == [f]
    monkeypatch.setattr("assetjump.formats._registry.find_format",
                        lambda *a, **k: (spec, types.SimpleNamespace()))
    assert main(["validate", "--json", str(f)]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["validated"] is False and report["message"] == "no validator for this format"
    assert cli_validate.HELP


def test_cli_validate_without_validator_in_text(tmp_path: Path,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    from assetjump.testing.synthetic import wave

    f = aj.write(wave(5, 16), tmp_path / "w.npz")
    assert main(["validate", str(f)]) == 0
    assert "no validator for this format" in capsys.readouterr().out


def test_cli_validate_missing_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["validate", str(tmp_path / "nope.usda")]) == 1
    assert "no such file" in capsys.readouterr().err


def test_written_analysis_is_still_valid_after_round_trip(tmp_path: Path,
                                                          analysis: aj.Analysis) -> None:
    f = aj.write(analysis, tmp_path / "a.usdc")
    again = aj.write(dataclasses.replace(aj.read_analysis(f), metadata={}), tmp_path / "b.usdc")
    assert [x for x in usd.validate(again) if x["severity"] == "error"] == []

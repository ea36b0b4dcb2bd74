"""``assetjump validate FILE``: the format's validator (UsdValidation, Khronos rules, ...).

Dispatches to the ``validate(path)`` function of whichever format module handles FILE;
each finding is ``{"severity": "error" | "warning", "code", "message"}``. Exit 1 when any
finding is an error.
"""

from __future__ import annotations

import argparse
from typing import Any

HELP = "validate FILE with its format's rules (UsdValidation, glTF validator, assetjump's own)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("file", help="asset to validate (USD, glTF, or a plugin format)")
    parser.add_argument("--format", help="format name, overriding the suffix")


def _normalise(finding: Any) -> dict[str, str]:
    """Tolerate validators that return extra keys or odd severities."""
    if not isinstance(finding, dict):
        return {"severity": "error", "code": "assetjump:BadFinding", "message": repr(finding)}
    sev = str(finding.get("severity", "error")).lower()
    sev = "warning" if sev in ("warn", "warning", "info", "hint") else "error"
    return {**{k: str(v) for k, v in finding.items()}, "severity": sev,
            "code": str(finding.get("code", "")), "message": str(finding.get("message", ""))}


def _readability(path: Any, fmt: str | None) -> list[dict[str, str]]:
    """One error finding when assetjump can load FILE neither as animation nor analysis.

    A format's own rules (or a format without a validator) can pass a file the reader
    refuses (NaN points, changing topology, a truncated archive); validate must not.
    """
    from .. import formats
    from ..errors import AssetJumpError, UnknownFormatError

    problems = []
    for kind, fn in (("animation", formats.read), ("analysis", formats.read_analysis)):
        try:
            fn(path, format=fmt)
            return []
        except UnknownFormatError:
            continue  # the format cannot hold this kind at all
        except AssetJumpError as exc:
            problems.append(f"as {kind}: {exc.message}")
    if not problems:
        return []
    return [{"severity": "error", "code": "assetjump:Unreadable",
             "message": "; ".join(problems)}]


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from ..errors import ReadError
    from ..formats._registry import find_format
    from ._main import emit

    path = Path(args.file)
    if not path.exists():
        raise ReadError("no such file", path)
    if path.is_dir():
        raise ReadError("is a folder, not a file", path)
    spec, module = find_format(path, args.format)
    validator = getattr(module, "validate", None)
    unreadable = _readability(path, args.format)
    if validator is None and not unreadable:
        report = {"file": str(path), "format": spec.name, "validated": False,
                  "findings": [], "errors": 0, "warnings": 0,
                  "message": "no validator for this format"}
        emit(args, report, f"{path}: no validator for this format ({spec.name})")
        return 0
    findings = [_normalise(f) for f in validator(path)] if validator is not None else []
    findings += unreadable
    n_err = sum(f["severity"] == "error" for f in findings)
    n_warn = len(findings) - n_err
    lines = [f"{path}: {f['severity']}: {f['code']}: {f['message']}" for f in findings]
    lines.append(f"{path}: {n_err} error(s), {n_warn} warning(s) ({spec.name})")
    report = {"file": str(path), "format": spec.name, "validated": True, "findings": findings,
              "errors": n_err, "warnings": n_warn}
    emit(args, report, "\n".join(lines))
    return 1 if n_err else 0

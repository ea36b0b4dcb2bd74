"""Shared USD plumbing: diagnostics into logging, opening stages, time codes."""

from __future__ import annotations

import contextlib
import logging
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from ...errors import ReadError

log = logging.getLogger("assetjump.formats.usd")


@contextlib.contextmanager
def diagnostics(where: str = "") -> Iterator[Any]:
    """Route USD warnings and status messages raised inside the block into logging.

    Tf errors surface in Python as ``Tf.ErrorException`` (callers turn them into
    :class:`~assetjump.errors.AssetJumpError`); warnings and statuses would otherwise go
    straight to stderr, which the library must never write to.
    """
    from pxr import Tf

    prefix = f"{where}: " if where else ""
    with Tf.DiagnosticTrap() as trap:
        try:
            yield trap  # callers may clear warnings they turn into an error themselves
        finally:
            for w in trap.GetWarnings():
                log.warning("%sUSD: %s", prefix, w.commentary)
            for s in trap.GetStatuses():
                log.info("%sUSD: %s", prefix, s.commentary)
            trap.ClearWarnings()
            trap.ClearStatuses()


def tf_message(exc: BaseException) -> str:
    """One line from a ``Tf.ErrorException`` (its text is a multi-line C++ report)."""
    text = str(exc)
    for line in text.splitlines():
        line = line.strip()
        if line.startswith("Error in") and ":" in line:
            # "Error in 'fn' at line N in file F : 'message'"
            msg = line.split(" : ", 1)[-1].strip().strip("'")
            if msg:
                return msg
    first = next((ln.strip() for ln in text.splitlines() if ln.strip()), "")
    return first or type(exc).__name__


def open_stage(path: Path) -> Any:
    """Open ``path`` read-only in spirit: all edits go to the session layer.

    Raises
    ------
    ReadError
        When USD cannot open the file (the message is USD's first line).
    """
    from pxr import Tf, Usd

    from . import schema as _usd_schema

    _usd_schema.register()
    try:
        with diagnostics(str(path)) as trap:
            stage = Usd.Stage.Open(str(path), Usd.Stage.LoadAll)
            # a missing reference, payload or sublayer leaves a silently incomplete stage
            unresolved = [" ".join(str(e).split())  # some span lines (cycles)
                          for e in stage.GetCompositionErrors()] if stage else []
            if unresolved:
                trap.ClearWarnings()  # reported once, by the error below
    except Tf.ErrorException as exc:
        raise ReadError(f"USD cannot open the file: {tf_message(exc)}", path) from None
    if stage is None:
        raise ReadError("USD cannot open the file", path)
    if unresolved:
        more = f" (and {len(unresolved) - 1} more)" if len(unresolved) > 1 else ""
        raise ReadError(f"unresolved composition: {unresolved[0]}{more}", path)
    # anything assetjump computes (BakeSkinning) lands in the session layer, never the file
    stage.SetEditTarget(stage.GetSessionLayer())
    return stage


def time_codes_for(times: np.ndarray, frame_rate: float) -> np.ndarray:
    """USD time codes for sample times in seconds, with ``timeCodesPerSecond = frame_rate``.

    Times that are whole frames up to float noise become exact integers, so a written
    file says ``0: ..., 1: ...`` rather than ``0.9999999999: ...``.
    """
    tc = (np.asarray(times, np.float64) - float(times[0])) * float(frame_rate)
    rounded = np.round(tc)
    return np.where(np.abs(tc - rounded) < 1e-6, rounded, tc)


def stage_meta(stage: Any) -> dict[str, Any]:
    """Up axis, meters per unit and time-code range of a stage, JSON-able."""
    from pxr import UsdGeom

    return {
        "up_axis": str(UsdGeom.GetStageUpAxis(stage)),
        "meters_per_unit": float(UsdGeom.GetStageMetersPerUnit(stage)),
        "time_codes_per_second": float(stage.GetTimeCodesPerSecond()),
        "start_time_code": float(stage.GetStartTimeCode()),
        "end_time_code": float(stage.GetEndTimeCode()),
    }

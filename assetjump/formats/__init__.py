"""The read/write facade over the format registry (meshio style)."""

from __future__ import annotations

import os
import struct
import zipfile
from pathlib import Path
from typing import TYPE_CHECKING, Any

from .._fileio import atomic_path, check_not_input
from ..errors import AssetJumpError, ReadError, WriteError
from ._registry import find_format

if TYPE_CHECKING:
    from ..analysis.result import Analysis
    from ..animation import Animation

__all__ = ["WriteResult", "kind_of", "read", "read_analysis", "write"]


class WriteResult(type(Path())):  # type: ignore[misc]
    """The written path; ``report`` holds what the format's writer returned (a dict).

    glTF writers report the compression and the reconstruction error it added, e.g.
    ``aj.write(an, "x.glb", compression="quantize").report["maxRelativeError"]``.
    """

    report: dict[str, Any]


def _check_readable(path: str | os.PathLike[str]) -> Path:
    p = Path(path)
    if not p.exists():
        raise ReadError("no such file", p)
    if p.is_dir():
        raise ReadError("is a folder, not a file", p)
    return p


#: what a format reader raises on malformed input it did not check for; the facade turns
#: them into ReadError so callers see one exception tree (tests flag these messages)
_UNANTICIPATED = (KeyError, IndexError, TypeError, ValueError, AttributeError, OverflowError,
                  RecursionError, struct.error, zipfile.BadZipFile, EOFError, UnicodeError)


def _check_options(fn: Any, options: dict[str, Any], path: Path, error: type[AssetJumpError],
                   what: str) -> None:
    """Refuse keyword options the format function does not declare.

    A misspelt option (``compresion="meshopt"``) used to be ignored silently; the function's
    own signature is the list of what it accepts. A third-party plugin whose function takes
    ``**options`` is passed everything (it checks for itself).
    """
    import inspect

    if not options:
        return
    try:
        params = inspect.signature(fn).parameters.values()
    except (TypeError, ValueError):  # a builtin or C function: nothing to check against
        return
    if any(p.kind is p.VAR_KEYWORD for p in params):
        return
    known = {p.name for p in params if p.kind in (p.KEYWORD_ONLY, p.POSITIONAL_OR_KEYWORD)}
    unknown = sorted(set(options) - known)
    if unknown:
        accepted = ", ".join(sorted(known - {"path", "obj"})) or "none"
        raise error(f"unknown {what} option(s) {', '.join(map(repr, unknown))} "
                    f"(accepted: {accepted})", path)


def _unanticipated(exc: BaseException, path: Path) -> ReadError:
    text = str(exc).splitlines()[0] if str(exc) else ""
    return ReadError(f"malformed input the reader did not anticipate ({type(exc).__name__}: "
                     f"{text[:200]})", path)


def read(path: str | os.PathLike[str], format: str | None = None, **options: Any) -> Animation:
    """Read an animation from any registered format.

    Parameters
    ----------
    path : path-like
    format : str, optional
        Format name; by default chosen by the longest matching suffix.
    **options
        Passed to the format's reader (``mesh=``, ``clip=``, ``fps=``, ...).

    Returns
    -------
    Animation
    """
    p = _check_readable(path)
    _, module = find_format(p, format, kind="animation", mode="read")
    return _call_reader(module.read, p, options)


def _call_reader(fn: Any, p: Path, options: dict[str, Any]) -> Any:
    """Run a format reader; anything but an AssetJumpError becomes one ReadError."""
    _check_options(fn, options, p, ReadError, f"{getattr(fn, '__name__', 'read')}")
    try:
        return fn(p, **options)
    except AssetJumpError:
        raise
    except (OSError, MemoryError) as exc:
        raise ReadError(f"{type(exc).__name__}: {exc}", p) from exc
    except _UNANTICIPATED as exc:
        raise _unanticipated(exc, p) from exc


def read_analysis(path: str | os.PathLike[str], format: str | None = None,
                  **options: Any) -> Analysis:
    """Read an analysis back from an analysis asset written by :func:`write`."""
    p = _check_readable(path)
    _, module = find_format(p, format, kind="analysis", mode="read")
    an = _call_reader(module.read_analysis, p, options)
    _check_analysis(an, p)
    return an


#: largest |row sum - 1| of a stored jump map (the USD validator uses the same bound)
_ROW_SUM_TOLERANCE = 1e-6


def _check_analysis(an: Analysis, path: Path) -> None:
    """Refuse a stored jump map whose rows do not sum to 1, whatever format it came from.

    Everything else a stored analysis must satisfy (CSR layout, index ranges, finite
    values, loop table offsets) is checked when the :class:`Analysis` is constructed
    (:func:`assetjump.analysis.schema.check_analysis`); this adds the row sums of a map
    read from a file.
    """
    import numpy as np

    jm = an.jump_map.tocsr()
    sums = np.asarray(jm.sum(axis=1), np.float64).ravel()
    bad = np.flatnonzero(np.abs(sums - 1.0) > _ROW_SUM_TOLERANCE)
    if bad.size:
        i = int(bad[0])
        raise ReadError(f"jump map: {bad.size} row(s) do not sum to 1 (row {i} sums to "
                        f"{sums[i]:.9g})", path)


def kind_of(obj: object) -> str:
    """``"animation"``, ``"analysis"`` or ``"sequence"`` for a writable object."""
    from ..analysis.result import Analysis
    from ..animation import Animation
    from ..synthesis.sequence import Sequence

    if isinstance(obj, Animation):
        return "animation"
    if isinstance(obj, Analysis):
        return "analysis"
    if isinstance(obj, Sequence):
        return "sequence"
    raise WriteError(f"cannot write objects of type {type(obj).__name__}")


def write(obj: object, path: str | os.PathLike[str], format: str | None = None,
          **options: Any) -> Path:
    """Write an Animation, Analysis or Sequence; the format is chosen by suffix.

    The file is written to a temporary name in the same folder and renamed into place, so
    a failure or interrupt leaves any existing file untouched and no partial output.
    Writing over the file the object was read from is refused.

    Returns
    -------
    WriteResult
        The written path (a :class:`pathlib.Path`) with the writer's ``report``.
    """
    target = Path(path)
    kind = kind_of(obj)
    _, module = find_format(target, format, kind=kind, mode="write")
    meta = getattr(obj, "metadata", None) or getattr(getattr(obj, "analysis", None), "metadata", {})
    check_not_input(target, meta.get("source") if isinstance(meta, dict) else None)
    _check_options(module.write, options, target, WriteError, "write")
    try:
        with atomic_path(target) as tmp:
            report = module.write(obj, tmp, **options)
    except AssetJumpError:
        raise
    except OSError as exc:
        raise WriteError(f"{type(exc).__name__}: {exc}", target) from exc
    result = WriteResult(target)
    result.report = report if isinstance(report, dict) else {}
    return result

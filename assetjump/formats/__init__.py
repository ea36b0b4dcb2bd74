"""The read/write facade over the format registry (meshio style)."""

from __future__ import annotations

import os
from pathlib import Path
from typing import TYPE_CHECKING, Any

from .._fileio import atomic_path, check_not_input
from ..errors import AssetJumpError, ReadError, WriteError
from ._registry import find_format

if TYPE_CHECKING:
    from ..analysis.result import Analysis
    from ..animation import Animation

__all__ = ["kind_of", "read", "read_analysis", "write"]


def _check_readable(path: str | os.PathLike[str]) -> Path:
    p = Path(path)
    if not p.exists():
        raise ReadError("no such file", p)
    if p.is_dir():
        raise ReadError("is a folder, not a file", p)
    return p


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
    try:
        return module.read(p, **options)
    except AssetJumpError:
        raise
    except (OSError, MemoryError) as exc:
        raise ReadError(f"{type(exc).__name__}: {exc}", p) from exc


def read_analysis(path: str | os.PathLike[str], format: str | None = None,
                  **options: Any) -> Analysis:
    """Read an analysis back from an analysis asset written by :func:`write`."""
    p = _check_readable(path)
    _, module = find_format(p, format, kind="analysis", mode="read")
    try:
        return module.read_analysis(p, **options)
    except AssetJumpError:
        raise
    except (OSError, MemoryError) as exc:
        raise ReadError(f"{type(exc).__name__}: {exc}", p) from exc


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
    pathlib.Path
        The written path.
    """
    target = Path(path)
    kind = kind_of(obj)
    _, module = find_format(target, format, kind=kind, mode="write")
    meta = getattr(obj, "metadata", None) or getattr(getattr(obj, "analysis", None), "metadata", {})
    check_not_input(target, meta.get("source") if isinstance(meta, dict) else None)
    try:
        with atomic_path(target) as tmp:
            module.write(obj, tmp, **options)
    except AssetJumpError:
        raise
    except OSError as exc:
        raise WriteError(f"{type(exc).__name__}: {exc}", target) from exc
    return target

"""Atomic output files: write to a temporary file beside the target, then rename."""

from __future__ import annotations

import contextlib
import os
import signal
import tempfile
from collections.abc import Iterator
from pathlib import Path

from .errors import WriteError

__all__ = ["atomic_path", "check_not_input"]


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike[str]) -> Iterator[Path]:
    """Yield a temporary path in the target's folder; rename it onto ``path`` on success.

    The temporary name keeps the target's suffix (USD picks its file format by suffix).
    On any exception, including KeyboardInterrupt, the temporary file is removed and an
    existing ``path`` is left untouched.
    """
    target = Path(path)
    folder = target.parent if str(target.parent) else Path(".")
    if not folder.is_dir():
        raise WriteError("output folder does not exist", target)
    # Ctrl-C between mkstemp creating the file and the try below would leak it: hold
    # SIGINT back until the name is known (measured: a SIGINT sent as the file appeared
    # left it behind)
    blocked = _block_sigint()
    tmp: Path | None = None
    try:
        fd, tmp_name = tempfile.mkstemp(
            prefix=f".{target.stem}.", suffix=f".tmp{target.suffix}", dir=folder
        )
        tmp = Path(tmp_name)
        os.close(fd)
        _restore_sigint(blocked)
        yield tmp
        if not tmp.exists() or tmp.stat().st_size == 0:
            raise WriteError("writer produced no data", target)
        # mkstemp creates 0600; give the file the permissions a plain open() would
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, target)
    except BaseException:
        _restore_sigint(blocked)
        if tmp is not None:
            with contextlib.suppress(OSError):
                tmp.unlink()
        raise


def _block_sigint() -> bool:
    """Block SIGINT for this thread; True when it was blocked here (restore it later)."""
    sigmask = getattr(signal, "pthread_sigmask", None)  # not on Windows
    if sigmask is None:
        return False
    return signal.SIGINT not in sigmask(signal.SIG_BLOCK, {signal.SIGINT})


def _restore_sigint(blocked: bool) -> None:
    """Unblock SIGINT if :func:`_block_sigint` blocked it (a pending one is raised now)."""
    if blocked:
        signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def check_not_input(output: str | os.PathLike[str], *inputs: str | os.PathLike[str] | None) -> None:
    """Refuse to write over one of the inputs (the tool never modifies what it reads)."""
    out = Path(output)
    if not out.exists():
        return
    for src in inputs:
        if src is None:
            continue
        with contextlib.suppress(OSError):
            if os.path.samefile(out, src):
                raise WriteError("refusing to overwrite the input file", out)

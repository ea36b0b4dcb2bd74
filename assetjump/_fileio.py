"""Atomic output files: write to a temporary file beside the target, then rename."""

from __future__ import annotations

import contextlib
import os
import secrets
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
    # the name is chosen before the file exists, so a KeyboardInterrupt at any point after
    # (between creating the file and learning its name, say) still finds what to remove:
    # blocking SIGINT around mkstemp did not do it, since the kernel hands a process
    # signal to any thread that does not block it (BLAS threads, say), and Python then
    # raises in the main thread at its next instruction (measured: a leaked file, rarely)
    tmp: Path | None = None
    try:
        for _ in range(16):
            tmp = folder / f".{target.stem}.{secrets.token_hex(8)}.tmp{target.suffix}"
            try:
                # 0o666 less the umask: the permissions a plain open() would give
                fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
            except FileExistsError:
                tmp = None  # somebody else's: never removed below
                continue
            os.close(fd)
            break
        if tmp is None:
            raise WriteError("cannot create a temporary file beside the output", target)
        yield tmp
        if not tmp.exists() or tmp.stat().st_size == 0:
            raise WriteError("writer produced no data", target)
        os.replace(tmp, target)
    except BaseException:
        if tmp is not None:
            with contextlib.suppress(OSError):
                tmp.unlink()
        raise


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

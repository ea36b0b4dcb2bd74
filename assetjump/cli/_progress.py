"""Progress bars on stderr: drawn only on a terminal and without ``-q``."""

from __future__ import annotations

import argparse
import sys
import time
from typing import TextIO


class Progress:
    """``progress(stage, done, total)`` callback drawing one updating line.

    Silent when the stream is not a terminal (build logs stay clean) or with ``-q``; it
    only starts drawing after ``delay`` seconds so quick commands print nothing.
    """

    def __init__(self, args: argparse.Namespace, stream: TextIO | None = None,
                 delay: float = 1.0) -> None:
        self.stream = stream or sys.stderr
        self.enabled = not getattr(args, "quiet", False) and self.stream.isatty()
        self.start = time.monotonic()
        self.delay = delay
        self.drawn = False

    def __call__(self, stage: str, done: int, total: int) -> None:
        if not self.enabled or time.monotonic() - self.start < self.delay:
            return
        width = 24
        fill = int(width * done / max(total, 1))
        line = f"\r[{'#' * fill}{'.' * (width - fill)}] {done}/{total} {stage[:40]:<40}"
        self.stream.write(line)
        self.stream.flush()
        self.drawn = True

    def close(self) -> None:
        if self.drawn:
            self.stream.write("\r" + " " * 80 + "\r")
            self.stream.flush()

"""Progress bars on stderr: drawn only on a terminal and without ``-q``."""

from __future__ import annotations

import argparse
import sys
import threading
import time
from typing import TextIO


class Progress:
    """``progress(stage, done, total)`` callback drawing one updating line.

    Silent when the stream is not a terminal (build logs stay clean) or with ``-q``. It
    only draws once work has run for ``delay`` seconds, so quick commands print nothing;
    a ticker redraws the current stage with its elapsed time, so one long stage (an
    analysis, a bake) still shows that it is alive.
    """

    def __init__(self, args: argparse.Namespace, stream: TextIO | None = None,
                 delay: float = 1.0) -> None:
        self.stream = stream or sys.stderr
        self.enabled = not getattr(args, "quiet", False) and self.stream.isatty()
        self.start = time.monotonic()
        self.delay = delay
        self.drawn = False
        self.state: tuple[str, int, int] = ("", 0, 1)
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._ticker: threading.Thread | None = None
        if self.enabled:
            self._ticker = threading.Thread(target=self._tick, daemon=True)
            self._ticker.start()

    def _tick(self) -> None:
        while not self._stop.wait(0.5):
            self._draw()

    def _draw(self) -> None:
        elapsed = time.monotonic() - self.start
        if not self.enabled or elapsed < self.delay:
            return
        stage, done, total = self.state
        width = 24
        fill = int(width * done / max(total, 1))
        line = (f"\r[{'#' * fill}{'.' * (width - fill)}] {done}/{total} "
                f"{stage[:40]:<40} {elapsed:5.1f} s")
        with self._lock:
            if not self._stop.is_set():
                self.stream.write(line)
                self.stream.flush()
                self.drawn = True

    def __call__(self, stage: str, done: int, total: int) -> None:
        self.state = (stage, done, total)
        self._draw()

    def close(self) -> None:
        with self._lock:
            self._stop.set()
            if self.drawn:
                self.stream.write("\r" + " " * 90 + "\r")
                self.stream.flush()
        if self._ticker is not None:
            self._ticker.join(timeout=1.0)

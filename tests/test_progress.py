"""Progress bars: drawn on a terminal after the delay, silent in logs and with -q."""

from __future__ import annotations

import argparse
import io
import time

from assetjump.cli._progress import Progress


class Tty(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_draws_on_a_terminal_and_ticks_during_a_long_stage():
    out = Tty()
    bar = Progress(argparse.Namespace(quiet=False), stream=out, delay=0.0)
    bar("analyze 100 x 2000", 1, 3)
    first = out.getvalue()
    assert "1/3 analyze 100 x 2000" in first
    time.sleep(1.2)  # the ticker redraws the same stage with its elapsed time
    assert out.getvalue().count("analyze 100 x 2000") > first.count("analyze 100 x 2000")
    bar.close()
    assert out.getvalue().endswith("\r")


def test_silent_when_not_a_terminal_or_quiet():
    log = io.StringIO()
    bar = Progress(argparse.Namespace(quiet=False), stream=log, delay=0.0)
    bar("read", 0, 3)
    bar.close()
    assert log.getvalue() == ""
    out = Tty()
    bar = Progress(argparse.Namespace(quiet=True), stream=out, delay=0.0)
    bar("read", 0, 3)
    bar.close()
    assert out.getvalue() == ""


def test_quick_work_prints_nothing():
    out = Tty()
    bar = Progress(argparse.Namespace(quiet=False), stream=out, delay=5.0)
    bar("read", 0, 3)
    bar.close()
    assert out.getvalue() == ""

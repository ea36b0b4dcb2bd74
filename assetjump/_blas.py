"""BLAS thread control (threadpoolctl), for the skinny products that threads slow down.

Products with a short inner or outer dimension (eigenvector rows times frames, a few
weights times blend shapes) are memory-bound; OpenBLAS still splits them over its threads
and, on a shared machine, loses more to the hand-off than it gains. Code that runs such
products in a loop holds BLAS to one thread meanwhile, and runs its own threads where the
work splits cleanly.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator
from functools import cache
from typing import Any

__all__ = ["blas_threads", "single_threaded"]


@cache
def _controller() -> Any:
    # it sees the BLAS libraries loaded when it is created: import scipy's first, so both
    # numpy's and scipy's OpenBLAS are held (the analysis calls scipy's dsyrk)
    import scipy.linalg  # noqa: F401
    from threadpoolctl import ThreadpoolController

    return ThreadpoolController()


def blas_threads() -> int:
    """Threads BLAS may use (it reflects ``OPENBLAS_NUM_THREADS`` and the batch runner's
    per-worker share), capped at the usable CPUs, at least one."""
    info = [lib.get("num_threads", 1) for lib in _controller().info()
            if lib.get("user_api") == "blas"]
    cpus = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    return max(1, min(max(info, default=1), cpus or 1))


@contextlib.contextmanager
def single_threaded() -> Iterator[None]:
    """BLAS on one thread inside the block (process-wide: threadpoolctl sets the library's
    global count and restores it on exit)."""
    with _controller().limit(limits=1, user_api="blas"):
        yield

"""Shared fixtures: paths to the real assets in ../shared/data (skipped when absent)."""

from __future__ import annotations

import contextlib
import tracemalloc
from collections.abc import Iterator
from pathlib import Path
from types import SimpleNamespace

import pytest

import assetjump as aj

ROOT = Path(__file__).resolve().parents[1]
DATA = (ROOT / ".." / "shared" / "data").resolve()


def data_file(*parts: str) -> Path:
    """Path of a shared real asset; skips the test when ../shared/data is absent."""
    p = DATA.joinpath(*parts)
    if not p.exists():
        pytest.skip(f"real asset {p} not available (needs ../shared/data beside the checkout)")
    return p


@contextlib.contextmanager
def traced_peak() -> Iterator[SimpleNamespace]:
    """Trace Python allocations in the block; ``.peak`` (bytes) is set when it ends."""
    box = SimpleNamespace(peak=0)
    tracemalloc.start()
    try:
        yield box
    finally:
        # also when the block raises: a peak left at 0 would pass any bound
        box.peak = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()


@pytest.fixture
def shared_data() -> Path:
    if not DATA.is_dir():
        pytest.skip("../shared/data not available beside the checkout")
    return DATA


@pytest.fixture(scope="session")
def fox(tmp_path_factory):
    """The Fox analysed once (c = 8, c* = 4) and written as an analysis GLB: (Analysis, path).

    Shared by the web-player tests, which compare Python and JavaScript on the same file.
    """
    path = data_file("gltf", "Fox", "Fox.glb")
    an = aj.analyze(aj.read(path), n_components=8, n_velocity_components=4)
    return an, aj.write(an, tmp_path_factory.mktemp("fox") / "fox.jump.glb")

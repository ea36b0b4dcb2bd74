"""Shared fixtures: paths to the real assets in ../shared/data (skipped when absent)."""

from __future__ import annotations

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DATA = (ROOT / ".." / "shared" / "data").resolve()


def data_file(*parts: str) -> Path:
    """Path of a shared real asset; skips the test when ../shared/data is absent."""
    p = DATA.joinpath(*parts)
    if not p.exists():
        pytest.skip(f"real asset {p} not available (needs ../shared/data beside the checkout)")
    return p


@pytest.fixture
def shared_data() -> Path:
    if not DATA.is_dir():
        pytest.skip("../shared/data not available beside the checkout")
    return DATA

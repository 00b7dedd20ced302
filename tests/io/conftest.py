"""Shared fixtures for the I/O tests."""

from __future__ import annotations

from pathlib import Path

import pytest

DATA_DIR = Path(__file__).resolve().parents[1] / "data" / "io"


@pytest.fixture
def data_dir() -> Path:
    """Folder of the committed golden files."""
    assert DATA_DIR.is_dir(), DATA_DIR
    return DATA_DIR

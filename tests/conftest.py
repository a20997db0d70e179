"""Shared fixtures: where the real recordings are (``../shared/data/real`` beside the repo)."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SHARED = Path(os.environ.get("GYROREF_SHARED", ROOT.parent / "shared"))
REAL = SHARED / "data" / "real"
TYREX = REAL / "tyrex-smartphone-attitude"
DATA = ROOT / "data"


@pytest.fixture(scope="session")
def real_dir() -> Path:
    if not REAL.exists():
        pytest.skip(f"real recordings not found at {REAL} (set GYROREF_SHARED)")
    return REAL


@pytest.fixture(scope="session")
def tyrex_dir() -> Path:
    if not TYREX.exists():
        pytest.skip(f"tyrex recordings not found at {TYREX} (set GYROREF_SHARED)")
    return TYREX

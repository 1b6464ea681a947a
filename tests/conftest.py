"""Shared test fixtures: where the real data lives, and a fixed Warp kernel cache."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parents[1]
#: Real replays and maps (never copied into the repository); absent in a user's clone.
REAL_DATA = Path(os.environ.get("ROBOSABER_REAL_DATA", REPO_ROOT.parent / "shared" / "data" / "real"))

# Warp compiles kernels on first launch; keep the cache in one known place so a CI run warms it once.
os.environ.setdefault("WARP_CACHE_PATH", str(REPO_ROOT / ".warp_cache"))


@pytest.fixture(scope="session")
def real_data() -> Path:
    """Path to ../shared/data/real; skips the test (with the reason) when it is absent."""
    if not REAL_DATA.is_dir():
        pytest.skip(f"real data folder {REAL_DATA} is absent (a user's clone has no shared/)")
    return REAL_DATA

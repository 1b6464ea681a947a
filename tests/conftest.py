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



class MuJoCoWarnings(list):
    """MuJoCo warning messages of one test; ``expected`` is set by a test that provokes them."""

    expected = False


@pytest.fixture(autouse=True)
def _mujoco_warnings_fail_the_test():
    """Any MuJoCo warning during a test ("Nan, Inf or huge value in QACC ... simulation is
    unstable" and the like) fails that test: an instability must never come back silently.
    Tests that provoke one on purpose take the ``mujoco_warnings`` fixture instead."""
    try:
        import mujoco
    except ImportError:  # the parts of the project that need no physics
        yield MuJoCoWarnings()
        return
    seen = MuJoCoWarnings()
    before = mujoco.get_mju_user_warning()
    mujoco.set_mju_user_warning(lambda msg: seen.append(str(msg)))
    try:
        yield seen
    finally:
        mujoco.set_mju_user_warning(before)
    if seen and not seen.expected:
        pytest.fail(f"MuJoCo warned during the test: {seen[:3]}")


@pytest.fixture
def mujoco_warnings(_mujoco_warnings_fail_the_test) -> MuJoCoWarnings:
    """This test's MuJoCo warnings, for a test that provokes them on purpose and checks them."""
    _mujoco_warnings_fail_the_test.expected = True
    return _mujoco_warnings_fail_the_test

"""Helpers every benchmark shares: the commit a table was measured at.

Benchmarks run as scripts (`python benchmarks/NAME.py`), so Python puts this folder first on
`sys.path` and `from _common import git_commit` works without a package.
"""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def git_commit(*dirty_paths: str) -> str:
    """The short HEAD commit, with "+dirty" when any of `dirty_paths` (relative to the repository
    root) has uncommitted changes, so a table says whether the code it measured was committed.

    Falls back to the GIT_COMMIT environment variable, then "unknown", where there is no git
    checkout (the device machine gets a copy of the working tree without `.git`).
    """
    try:
        head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                              check=True, cwd=REPO).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return os.environ.get("GIT_COMMIT", "unknown")
    if not dirty_paths:
        return head
    status = subprocess.run(["git", "status", "--porcelain", "--", *dirty_paths], capture_output=True,
                            text=True, cwd=REPO).stdout
    return head + ("+dirty" if status.strip() else "")

"""What every training or measuring run needs, whoever runs it (a pipeline stage, a benchmark, an
experiment on a GPU machine): the git commit it ran at, atomic file writes, and torch CPU threads
set for a scope and restored after.

Kept in the library (no pipeline, Ray or DuckDB) so GPU machines with only torch can use it.
"""

from __future__ import annotations

import os
import subprocess
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Iterator

#: The checkout the code runs from (the repository root in a development or CI checkout).
REPO_ROOT = Path(__file__).resolve().parents[1]


def git_commit(*dirty_paths: str) -> str | None:
    """The short HEAD commit of the checkout, with ``+dirty`` when any of ``dirty_paths`` (relative
    to the repository root) has uncommitted changes; the ``GIT_COMMIT`` environment variable where
    there is no git checkout (a copy of the tree on a GPU machine), else None."""
    try:
        out = subprocess.run(["git", "-C", str(REPO_ROOT), "rev-parse", "--short", "HEAD"], capture_output=True,
                             text=True, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return os.environ.get("GIT_COMMIT")
    head = out.stdout.strip() if out.returncode == 0 else ""
    if not head:
        return os.environ.get("GIT_COMMIT")
    if dirty_paths:
        status = subprocess.run(["git", "-C", str(REPO_ROOT), "status", "--porcelain", "--", *dirty_paths],
                                capture_output=True, text=True, timeout=10).stdout
        head += "+dirty" if status.strip() else ""
    return head


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> Path:
    """Write ``data`` to ``path`` through a temporary file in the same folder and a rename, so a
    reader (or a resumed run) sees the old file or the new one, never half of one."""
    dest = Path(path)
    dest.parent.mkdir(parents=True, exist_ok=True)
    tmp = dest.with_name(f".{dest.name}.{os.getpid()}.tmp")
    try:
        tmp.write_bytes(data)
        os.replace(tmp, dest)
    finally:
        tmp.unlink(missing_ok=True)
    return dest


def atomic_torch_save(obj: Any, path: str | os.PathLike) -> Path:
    """``torch.save`` through a temporary file and a rename (see :func:`atomic_write_bytes`)."""
    import torch

    dest = Path(path)
    dest.parent.mkdir(parents=True, exist_ok=True)
    tmp = dest.with_name(f".{dest.name}.{os.getpid()}.tmp")
    try:
        torch.save(obj, tmp)
        os.replace(tmp, dest)
    finally:
        tmp.unlink(missing_ok=True)
    return dest


def portable_args(args: dict[str, Any]) -> dict[str, Any]:
    """A run's arguments as they may be recorded in a model card or result file: absolute paths
    inside the checkout become relative to it, other absolute paths keep only their last two parts
    (``.../run/policy.pt``), so no record names a folder of the machine it ran on. Comma-separated
    path lists are handled element by element."""

    def one(text: str) -> str:
        p = Path(text)
        if not p.is_absolute():
            return text
        try:
            return str(p.resolve().relative_to(REPO_ROOT))
        except ValueError:
            return str(Path("...", *p.parts[-2:]))

    out: dict[str, Any] = {}
    for k, v in args.items():
        if isinstance(v, str) and "/" in v:
            out[k] = ",".join(one(x) for x in v.split(","))
        elif isinstance(v, Path):
            out[k] = one(str(v))
        else:
            out[k] = v
    return out


@contextmanager
def torch_threads(n: int | None) -> Iterator[None]:
    """Run the block with ``n`` torch CPU threads (at least 1; ``None`` leaves them), then restore.

    Pipeline tasks each hold one CPU; more intra-op threads only oversubscribe the cores."""
    import torch

    if n is None:
        yield
        return
    before = torch.get_num_threads()
    torch.set_num_threads(max(1, int(n)))
    try:
        yield
    finally:
        torch.set_num_threads(before)

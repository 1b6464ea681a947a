"""Removing what interrupted writers leave in a lake (``robosaber vacuum``, and the start of a run).

A writer killed half-way leaves only files nothing refers to: Parquet data files no commit lists
(:meth:`pipeline.lake.Lake.vacuum`), commit files that were never renamed into place
(``_log/.<id>.tmp``), catalog rebuilds that were never renamed (``catalog.duckdb.<pid>-<x>.tmp``) and
inbox copies that were never renamed (``raw/<kind>/.robosaber-partial-*``, see
:mod:`pipeline.inbox`). Call :func:`vacuum_lake` only while holding the lake's writer lock
(:mod:`pipeline.lock`): then no other writer's files can be in flight, and every such file is garbage.
"""

from __future__ import annotations

import os
import shutil
import time
from dataclasses import dataclass, field
from pathlib import Path

import pyarrow.fs as pafs

from pipeline.lake import Lake, LakeError
from pipeline.safecopy import PARTIAL_PREFIX


@dataclass
class VacuumReport:
    """What one vacuum removed, by kind (lake-relative paths, or inbox-relative for the inbox)."""

    parquet: list[str] = field(default_factory=list)
    commit_temps: list[str] = field(default_factory=list)
    catalog_temps: list[str] = field(default_factory=list)
    inbox_partials: list[str] = field(default_factory=list)

    @property
    def total(self) -> int:
        return len(self.parquet) + len(self.commit_temps) + len(self.catalog_temps) + len(self.inbox_partials)

    def summary(self) -> str:
        parts = [
            (len(self.parquet), "unreferenced Parquet file(s)"),
            (len(self.commit_temps), "unfinished commit file(s)"),
            (len(self.catalog_temps), "unfinished catalog file(s)"),
            (len(self.inbox_partials), "unfinished inbox cop(ies)"),
        ]
        return ", ".join(f"{n} {what}" for n, what in parts if n) or "nothing to remove"


def _old_enough(mtime: float, older_than_s: float, now: float) -> bool:
    return now - mtime >= older_than_s


def _commit_temps(lake: Lake, older_than_s: float, now: float) -> list[str]:
    removed = []
    sel = pafs.FileSelector(lake._p("_log"), allow_not_found=True)
    for info in lake.fs.get_file_info(sel):
        name = os.path.basename(info.path)
        if info.type == pafs.FileType.File and name.startswith(".") and name.endswith(".tmp"):
            mtime = info.mtime.timestamp() if info.mtime else now
            if _old_enough(mtime, older_than_s, now):
                lake.fs.delete_file(info.path)
                removed.append(f"_log/{name}")
    return removed


def _catalog_temps(lake: Lake, older_than_s: float, now: float) -> list[str]:
    catalog = Path(lake.catalog_path())
    removed = []
    for p in catalog.parent.glob(catalog.name + ".*.tmp*"):
        if p.is_file() and _old_enough(p.stat().st_mtime, older_than_s, now):
            p.unlink()
            removed.append(p.name)
    return removed


def _inbox_partials(lake: Lake, older_than_s: float, now: float) -> list[str]:
    try:
        raw = Path(lake.raw_dir)
    except LakeError:  # an object-store lake without an inbox has none to clean
        return []
    removed = []
    for kind_dir in (raw / d for d in ("maps", "replays", "truth", "boxrr")):
        if not kind_dir.is_dir():
            continue
        for p in sorted(kind_dir.rglob(PARTIAL_PREFIX + "*")):  # listed first: removing while walking
            if not (p.exists() or p.is_symlink()) or not _old_enough(p.lstat().st_mtime, older_than_s, now):
                continue
            if p.is_dir() and not p.is_symlink():
                shutil.rmtree(p)
            else:
                p.unlink()
            removed.append(str(p.relative_to(raw)))
    return removed


def vacuum_lake(lake: Lake, older_than_s: float = 0.0) -> VacuumReport:
    """Remove every leftover of interrupted writers at least ``older_than_s`` seconds old (see the
    module docstring); the caller holds the writer lock."""
    now = time.time()
    return VacuumReport(
        parquet=lake.vacuum(older_than_s=older_than_s),
        commit_temps=_commit_temps(lake, older_than_s, now),
        catalog_temps=_catalog_temps(lake, older_than_s, now),
        inbox_partials=_inbox_partials(lake, older_than_s, now),
    )

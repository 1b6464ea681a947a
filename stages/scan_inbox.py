"""Stage ``scan_inbox``: register what is in ``<lake>/raw`` (kind, size, content hash).

Cheap on every run: an entry whose path and size equal its last registered row is taken as unchanged
without re-hashing (``rehash: true`` hashes everything). Entries of no known kind, and symbolic links
(never followed), are quarantined.
"""

from __future__ import annotations

from datetime import datetime, timezone

import pyarrow as pa

from pipeline.config import StrictModel
from pipeline.inbox import content_hash, entry_size, list_inbox
from pipeline.stage import Stage, StageContext
from schemas.core import INBOX_FILES

#: Inbox entries that are never registered, with the quarantine reason.
BAD_KINDS = {
    "unknown": "not a map, BSOR, XROR, BOXRR-23 tar or metadata stream (content check)",
    "link": "a symbolic link: links in the inbox are never followed (put the file itself there, or use robosaber add)",
}


class ScanInboxConfig(StrictModel):
    rehash: bool = False


def _hash_entry(item: tuple[str, str]) -> tuple[str, str]:
    rel, abspath = item
    return rel, content_hash(abspath)


class ScanInbox(Stage):
    name = "scan_inbox"
    inputs = ("inbox_files",)
    outputs = ("inbox_files",)
    Config = ScanInboxConfig
    always_run = True
    summary = "register new raw inputs in the inbox"

    def run(self, ctx: StageContext) -> None:
        known: dict[str, dict] = {}
        for r in ctx.lake.read("inbox_files").to_pylist():
            known[r["path"]] = r
        seen_bad = {r["source"] for r in ctx.lake.read("quarantine").to_pylist() if r["stage"] == self.name}
        todo: list[tuple[str, str, str, int]] = []
        entries = list_inbox(ctx.lake.raw_dir)
        ctx.rows_in = len(entries)
        for rel, kind, path in entries:
            if kind in BAD_KINDS:
                if rel not in seen_bad:
                    ctx.quarantine(rel, BAD_KINDS[kind])
                continue
            size = entry_size(path)
            old = known.get(rel)
            if old is not None and old["size"] == size and old["kind"] == kind and not ctx.config.rehash:
                continue
            todo.append((rel, kind, str(path), size))
        hashes = dict(ctx.runtime.map(_hash_entry, [(t[0], t[2]) for t in todo], desc="hashing new inputs"))
        now = datetime.now(timezone.utc)
        rows = []
        for rel, kind, _, size in todo:
            old = known.get(rel)
            if old is not None and old["sha256"] == hashes[rel] and old["size"] == size:
                continue
            rows.append(
                {"path": rel, "kind": kind, "size": size, "sha256": hashes[rel], "found_at": now, "run_id": ctx.run_id}
            )
        if rows:
            ctx.write("inbox_files", pa.Table.from_pylist(rows, schema=INBOX_FILES.schema), mode="append")
            ctx.message = f"{len(rows)} new input(s)"
        else:
            ctx.message = "nothing new"

"""The data lake: Parquet tables under one root (a folder or any pyarrow filesystem URI), atomic commits.

Layout::

    <root>/raw/...                         the inbox: raw inputs by kind (maps/, replays/, boxrr/)
    <root>/tables/<name>/v<version>/...    Parquet files, hive-style ``col=value/`` folders where partitioned
    <root>/_log/<commit id>.json           one commit per stage run: every file it added, per table
    <root>/catalog.duckdb                  DuckDB views over the committed files (local lakes)

Atomicity: data files are written first under unique names; they are invisible until the single commit
file that lists them exists. A commit file is written to a temporary name and renamed (local
filesystems) or written in one PUT (object stores), so a run killed half-way leaves only unreferenced
files, which readers never see and :meth:`Lake.vacuum` removes. All tables a stage writes become visible
together, with the stage's ``runs`` row.

A table's state is the union of the files of its commits in commit order; an ``overwrite`` commit drops
everything committed to that table before it. A table's *version* is the id of its latest commit.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import posixpath
import time
import uuid
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Iterable, Literal

import pyarrow as pa
import pyarrow.fs as pafs
import pyarrow.parquet as pq

import schemas
from schemas.registry import TableSchema, validate


def new_run_id() -> str:
    """A sortable unique run id: UTC time + random suffix."""
    return datetime.now(timezone.utc).strftime("%Y%m%dT%H%M%S") + "-" + uuid.uuid4().hex[:8]


@dataclass
class TableCommit:
    """What one commit did to one table."""

    mode: Literal["append", "overwrite"]
    files: list[str]
    rows: int


@dataclass
class Commit:
    """One atomic commit: the run that made it and its per-table changes."""

    commit_id: str
    run_id: str
    stage: str
    created_at: str
    tables: dict[str, TableCommit] = field(default_factory=dict)

    def to_json(self) -> str:
        return json.dumps(
            {
                "commit_id": self.commit_id,
                "run_id": self.run_id,
                "stage": self.stage,
                "created_at": self.created_at,
                "tables": {k: {"mode": v.mode, "files": v.files, "rows": v.rows} for k, v in self.tables.items()},
            },
            indent=1,
        )

    @classmethod
    def from_json(cls, text: str) -> "Commit":
        d = json.loads(text)
        return cls(
            commit_id=d["commit_id"],
            run_id=d["run_id"],
            stage=d["stage"],
            created_at=d["created_at"],
            tables={k: TableCommit(v["mode"], list(v["files"]), int(v["rows"])) for k, v in d["tables"].items()},
        )


class LakeError(RuntimeError):
    """A lake that cannot be opened or written."""


class Lake:
    """A lake rooted at a local folder or a filesystem URI (``s3://bucket/prefix``, ``gs://...``).

    Tables live in the lake's filesystem. Raw inputs (the inbox: map folders and zips, recordings)
    are read with plain file I/O by the readers, so they live in a local or mounted folder: ``inbox``
    (or the ``ROBOSABER_INBOX`` environment variable, which Ray workers inherit), by default
    ``<lake>/raw`` for a local lake. An object-store lake without one has no inbox, and using it
    raises :class:`LakeError` rather than reading an empty local folder.
    """

    def __init__(self, root: str | os.PathLike, inbox: str | os.PathLike | None = None) -> None:
        root = str(root)
        inbox = inbox if inbox is not None else os.environ.get("ROBOSABER_INBOX") or None
        self._inbox = os.path.abspath(str(inbox)) if inbox is not None else None
        if "://" in root:
            self.fs, self.base = pafs.FileSystem.from_uri(root)
            self.local = isinstance(self.fs, pafs.LocalFileSystem)
            self.uri = root
        else:
            self.fs = pafs.LocalFileSystem()
            self.base = os.path.abspath(root)
            self.local = True
            self.uri = self.base
        self.fs.create_dir(self.base, recursive=True)
        for sub in ("tables", "_log") if not self.local else ("raw", "tables", "_log"):
            self.fs.create_dir(self._p(sub), recursive=True)
        if self._inbox is not None:
            os.makedirs(self._inbox, exist_ok=True)
        self._log_cache: dict[str, Commit] = {}

    # ----------------------------------------------------------------- paths
    def _p(self, *parts: str) -> str:
        return posixpath.join(self.base, *parts) if not self.local else os.path.join(self.base, *parts)

    @property
    def raw_dir(self) -> str:
        """The inbox folder (local or mounted path): ``inbox`` if given, else ``<lake>/raw``."""
        if self._inbox is not None:
            return self._inbox
        if not self.local:
            raise LakeError(f"lake {self.uri} is an object store: its raw inputs need a local or mounted folder; "
                            "set `inbox: /path` in the config (or --set inbox=/path, or ROBOSABER_INBOX)")
        return self._p("raw")

    def model_dir(self, kind: str) -> Path:
        """Local folder for trained models of ``kind`` (``generator``, ``tracker``):
        ``<lake>/models/<kind>`` for a local lake; for an object-store lake, a per-lake user cache
        (``~/.cache/robosaber/models/<hash of the lake URI>/<kind>``), since training writes
        checkpoints with plain file I/O."""
        if self.local:
            return Path(self.abspath("models")) / kind
        cache = Path(os.path.expanduser("~/.cache/robosaber/models"))
        return cache / hashlib.sha1(self.uri.encode()).hexdigest()[:12] / kind

    def abspath(self, rel: str) -> str:
        """Absolute path (or URI) of a lake-relative path, as DuckDB and pyarrow readers need."""
        p = self._p(rel)
        if self.local:
            return p
        scheme = self.uri.split("://", 1)[0]
        return f"{scheme}://{p}"

    def catalog_path(self) -> str:
        """Where the DuckDB catalog lives: in the lake for local lakes, in a user cache otherwise."""
        if self.local:
            return self._p("catalog.duckdb")
        cache = os.path.join(os.path.expanduser("~/.cache/robosaber"), "catalogs")
        os.makedirs(cache, exist_ok=True)
        return os.path.join(cache, hashlib.sha1(self.uri.encode()).hexdigest()[:12] + ".duckdb")

    # ----------------------------------------------------------------- commits
    def commits(self) -> list[Commit]:
        """Every commit in order (cached; the log only grows)."""
        sel = pafs.FileSelector(self._p("_log"), allow_not_found=True)
        names = sorted(
            posixpath.basename(i.path)
            for i in self.fs.get_file_info(sel)
            if i.type == pafs.FileType.File and i.path.endswith(".json")
        )
        out = []
        for name in names:
            c = self._log_cache.get(name)
            if c is None:
                with self.fs.open_input_stream(self._p("_log", name)) as f:
                    c = Commit.from_json(f.read().decode())
                self._log_cache[name] = c
            out.append(c)
        return out

    def table_files(self, name: str, all_versions: bool = False) -> list[str]:
        """Lake-relative paths of the visible files of table ``name`` at its registered schema
        version (``tables/<name>/v<version>/``); ``all_versions``: also those an older version of
        the schema wrote, which readers never see (their columns differ): the stage that writes the
        table rebuilds it (see :meth:`stale_files`)."""
        files: list[str] = []
        for c in self.commits():
            tc = c.tables.get(name)
            if tc is None:
                continue
            if tc.mode == "overwrite":
                files = []
            files.extend(tc.files)
        if all_versions:
            return files
        prefix = f"tables/{name}/v{schemas.get(name).version}/"
        return [f for f in files if f.startswith(prefix)]

    def stale_files(self, name: str) -> list[str]:
        """Visible files of ``name`` written under another schema version than the registered one
        (a schema bump since): invisible to readers, replaced when the owning stage rebuilds."""
        prefix = f"tables/{name}/v{schemas.get(name).version}/"
        return [f for f in self.table_files(name, all_versions=True) if not f.startswith(prefix)]

    def table_version(self, name: str) -> str | None:
        """Id of the latest commit that touched table ``name`` (None if never written)."""
        version = None
        for c in self.commits():
            if name in c.tables:
                version = c.commit_id
        return version

    def table_rows(self, name: str) -> int:
        rows = 0
        for c in self.commits():
            tc = c.tables.get(name)
            if tc is None:
                continue
            rows = tc.rows if tc.mode == "overwrite" else rows + tc.rows
        return rows

    def has_table(self, name: str) -> bool:
        return self.table_version(name) is not None

    # ----------------------------------------------------------------- read
    def read(
        self,
        name: str,
        columns: list[str] | None = None,
        partitions: dict[str, Iterable[str]] | None = None,
    ) -> pa.Table:
        """Read the committed rows of ``name`` (empty table with the schema if none).

        ``partitions`` prunes files by hive folder values, e.g. ``{"bucket": ["07"]}``.
        """
        spec = schemas.get(name)
        files = self.table_files(name)
        if partitions:
            wanted = {k: {str(v) for v in vs} for k, vs in partitions.items()}

            def keep(path: str) -> bool:
                parts = dict(p.split("=", 1) for p in path.split("/") if "=" in p)
                return all(parts.get(k) in vs for k, vs in wanted.items())

            files = [f for f in files if keep(f)]
        if not files:
            t = spec.empty()
            return t.select(columns) if columns else t
        tables = [pq.read_table(self._p(f), columns=columns, filesystem=self.fs) for f in files]
        return pa.concat_tables(tables).cast(spec.schema if columns is None else spec.schema.empty_table().select(columns).schema)

    # ----------------------------------------------------------------- write
    def transaction(self, run_id: str, stage: str) -> "Transaction":
        return Transaction(self, run_id, stage)

    def _commit(self, commit: Commit) -> None:
        body = commit.to_json().encode()
        final = self._p("_log", commit.commit_id + ".json")
        if self.local:
            tmp = self._p("_log", f".{commit.commit_id}.tmp")
            with open(tmp, "wb") as f:
                f.write(body)
                f.flush()
                os.fsync(f.fileno())
            os.replace(tmp, final)
        else:
            with self.fs.open_output_stream(final) as f:
                f.write(body)

    # ----------------------------------------------------------------- maintenance
    def vacuum(self, older_than_s: float = 3600.0) -> list[str]:
        """Delete data files no commit references (left by killed runs), older than ``older_than_s``."""
        referenced = {f for c in self.commits() for tc in c.tables.values() for f in tc.files}
        removed = []
        now = time.time()
        sel = pafs.FileSelector(self._p("tables"), recursive=True, allow_not_found=True)
        root = self._p("")
        for info in self.fs.get_file_info(sel):
            if info.type != pafs.FileType.File or not info.path.endswith(".parquet"):
                continue
            rel = os.path.relpath(info.path, root).replace(os.sep, "/")
            if rel in referenced or rel.endswith("_empty.parquet"):
                continue
            mtime = info.mtime.timestamp() if info.mtime else now
            if now - mtime >= older_than_s:
                self.fs.delete_file(info.path)
                removed.append(rel)
        return removed


class Transaction:
    """Buffered writes of one stage run; nothing is visible until :meth:`commit`."""

    def __init__(self, lake: Lake, run_id: str, stage: str) -> None:
        self.lake = lake
        self.run_id = run_id
        self.stage = stage
        self.tables: dict[str, TableCommit] = {}
        self._seq = 0
        self.committed = False

    def write(self, name: str, table: pa.Table, mode: Literal["append", "overwrite"] = "append") -> list[str]:
        """Validate ``table`` against the registered schema of ``name`` and write its files (invisible)."""
        spec: TableSchema = schemas.get(name)
        table = validate(table, spec)
        tc = self.tables.get(name)
        if tc is None:
            tc = self.tables[name] = TableCommit(mode=mode, files=[], rows=0)
        elif mode == "overwrite" and tc.mode != "overwrite":
            raise LakeError(f"table {name!r}: overwrite after append in the same transaction")
        if table.num_rows == 0:
            return []
        written = []
        for part_values, part in _split_partitions(table, spec.partition_by):
            self._seq += 1
            folder = f"tables/{name}/v{spec.version}"
            for col, val in part_values:
                folder += f"/{col}={_part_value(val)}"
            rel = f"{folder}/part-{self.run_id}-{self.stage}-{self._seq:05d}-{uuid.uuid4().hex[:8]}.parquet"
            self.lake.fs.create_dir(self.lake._p(folder), recursive=True)
            buf = io.BytesIO()
            pq.write_table(part, buf, compression="zstd")
            with self.lake.fs.open_output_stream(self.lake._p(rel)) as f:
                f.write(buf.getvalue())
            written.append(rel)
        tc.files.extend(written)
        tc.rows += table.num_rows
        return written

    def add_files(self, name: str, files: list[str], rows: int, mode: Literal["append", "overwrite"] = "append") -> None:
        """Adopt data files a worker wrote with :func:`write_part` (validated there) into this commit."""
        tc = self.tables.get(name)
        if tc is None:
            tc = self.tables[name] = TableCommit(mode=mode, files=[], rows=0)
        tc.files.extend(files)
        tc.rows += rows

    def commit(self) -> Commit:
        if self.committed:
            raise LakeError("transaction already committed")
        commit_id = f"{time.time_ns():020d}-{self.run_id}"
        c = Commit(
            commit_id=commit_id,
            run_id=self.run_id,
            stage=self.stage,
            created_at=datetime.now(timezone.utc).isoformat(),
            tables=self.tables,
        )
        self.lake._commit(c)
        self.committed = True
        return c

    @property
    def files(self) -> list[str]:
        return [f for tc in self.tables.values() for f in tc.files]


def _part_value(v: object) -> str:
    s = str(v)
    return "".join(ch if ch.isalnum() or ch in "-_." else "_" for ch in s) or "_"


def _split_partitions(table: pa.Table, cols: tuple[str, ...]):
    if not cols:
        yield (), table
        return
    import pyarrow.compute as pc

    keys = table.select(list(cols)).group_by(list(cols)).aggregate([])
    for row in keys.to_pylist():
        mask = None
        for c in cols:
            m = pc.is_null(table[c]) if row[c] is None else pc.equal(table[c], row[c])
            mask = m if mask is None else pc.and_(mask, m)
        yield tuple((c, row[c]) for c in cols), table.filter(mask)


def write_part(lake_root: str, name: str, table: pa.Table, run_id: str, stage: str, tag: str) -> tuple[list[str], int]:
    """Write one validated part of table ``name`` from a worker; returns (lake-relative files, rows).

    The files stay invisible until the driver adopts them with :meth:`Transaction.add_files` and
    commits, so parallel workers write their own data while the run stays atomic.
    """
    lake = Lake(lake_root)
    txn = Transaction(lake, run_id, f"{stage}-{tag}")
    files = txn.write(name, table)
    return files, table.num_rows

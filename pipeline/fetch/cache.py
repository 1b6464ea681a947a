"""The download cache: a re-fetch of the same URL downloads nothing.

Layout (``<root>``: ``--cache-dir``, else ``ROBOSABER_FETCH_CACHE``, else
``$XDG_CACHE_HOME/robosaber/fetch`` or ``~/.cache/robosaber/fetch``)::

    <root>/files/<k[:2]>/<k>        a finished download, <k> = sha256 of its URL
    <root>/files/<k[:2]>/<k>.json   what it is: URL, size (bytes), sha256, time, response headers
    <root>/partial/<k>.part         a download in progress (resumed by the next fetch)
    <root>/partial/<k>.lock         held while one fetch downloads <k> (others sharing the cache wait)
    <root>/api/<k[:2]>/<k>.json     an API record (score, map detail) by its full URL

A finished download only appears by renaming its complete partial file, and its sidecar is written
to a temporary name and renamed, so a reader never sees half of either. The inbox gets hard links
to these files where it shares their filesystem.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import uuid
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

try:
    import fcntl
except ImportError:  # not POSIX: downloads are not locked against a second fetch on the same cache
    fcntl = None  # type: ignore[assignment]


def default_cache_dir() -> Path:
    """``ROBOSABER_FETCH_CACHE``, else ``$XDG_CACHE_HOME/robosaber/fetch`` (``~/.cache`` by default)."""
    env = os.environ.get("ROBOSABER_FETCH_CACHE")
    if env:
        return Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "robosaber" / "fetch"


def _key(url: str) -> str:
    return hashlib.sha256(url.encode()).hexdigest()


def write_atomic(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` through a temporary name in the same folder and a rename."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{uuid.uuid4().hex[:8]}.tmp")
    with open(tmp, "wb") as f:
        f.write(data)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def file_sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


@dataclass
class CachedFile:
    """A finished download: the file, its URL, size (bytes), sha256, fetch time and the response
    headers on the way to it (redirects first, lower-case names)."""

    path: Path
    url: str
    size: int
    sha256: str
    fetched_at: str
    responses: list[dict[str, str]]
    #: What the source said about the file once it was checked (e.g. the checksum it matched).
    extra: dict[str, Any] = field(default_factory=dict)

    def header(self, name: str) -> str | None:
        name = name.lower()
        return next((h[name] for h in self.responses if name in h), None)


class FetchCache:
    """Finished downloads and API records under one root folder (see module docstring)."""

    def __init__(self, root: str | os.PathLike) -> None:
        self.root = Path(root)

    def _file(self, url: str) -> Path:
        k = _key(url)
        return self.root / "files" / k[:2] / k

    def part(self, url: str) -> Path:
        """Where the download of ``url`` in progress lives (created by the client)."""
        path = self.root / "partial" / f"{_key(url)}.part"
        path.parent.mkdir(parents=True, exist_ok=True)
        return path

    @contextmanager
    def lock(self, url: str) -> Iterator[None]:
        """Hold the download of ``url`` for this process: a second fetch sharing the cache waits,
        then finds the finished file instead of writing the same partial file at the same time."""
        path = self.root / "partial" / f"{_key(url)}.lock"
        path.parent.mkdir(parents=True, exist_ok=True)
        with open(path, "a") as f:
            if fcntl is not None:
                fcntl.flock(f, fcntl.LOCK_EX)
            try:
                yield
            finally:
                if fcntl is not None:
                    fcntl.flock(f, fcntl.LOCK_UN)

    def lookup(self, url: str) -> CachedFile | None:
        """The finished download of ``url``, or None (also when its file is gone or the wrong size)."""
        data = self._file(url)
        meta = data.with_name(data.name + ".json")
        try:
            m = json.loads(meta.read_text())
            if data.stat().st_size != m["size"]:
                return None
        except (OSError, ValueError, KeyError):
            return None
        return CachedFile(data, m["url"], m["size"], m["sha256"], m["fetched_at"], m.get("responses", []),
                          m.get("extra", {}))

    def store(self, url: str, part: Path, *, sha256: str, responses: list[dict[str, str]]) -> CachedFile:
        """Adopt the complete (and verified) partial file ``part`` as the download of ``url``."""
        data = self._file(url)
        data.parent.mkdir(parents=True, exist_ok=True)
        size = part.stat().st_size
        os.replace(part, data)
        when = datetime.now(UTC).isoformat()
        meta = {"url": url, "size": size, "sha256": sha256, "fetched_at": when, "responses": responses}
        write_atomic(data.with_name(data.name + ".json"), json.dumps(meta, indent=1).encode())
        return CachedFile(data, url, size, sha256, when, responses)

    def annotate(self, url: str, **extra: Any) -> None:
        """Remember facts about a finished download in its sidecar (e.g. the checksum it matched)."""
        data = self._file(url)
        meta = data.with_name(data.name + ".json")
        try:
            m = json.loads(meta.read_text())
        except (OSError, ValueError):
            return
        m["extra"] = {**m.get("extra", {}), **extra}
        write_atomic(meta, json.dumps(m, indent=1).encode())

    def discard(self, url: str) -> None:
        """Forget ``url``'s download, finished or partial (e.g. after a failed verification)."""
        data = self._file(url)
        part = self.part(url)
        for p in (data, data.with_name(data.name + ".json"), part, part.with_name(part.name + ".validator")):
            p.unlink(missing_ok=True)

    def get_json(self, url: str) -> Any | None:
        """The cached API record of ``url`` (its full URL, query included), or None."""
        k = _key(url)
        try:
            return json.loads((self.root / "api" / k[:2] / f"{k}.json").read_text())["body"]
        except (OSError, ValueError, KeyError):
            return None

    def put_json(self, url: str, body: Any) -> None:
        k = _key(url)
        record = {"url": url, "fetched_at": datetime.now(UTC).isoformat(), "body": body}
        write_atomic(self.root / "api" / k[:2] / f"{k}.json", json.dumps(record).encode())

    def clear(self) -> None:
        shutil.rmtree(self.root, ignore_errors=True)

"""BOXRR-23 user tars and the metadata stream into the inbox, from the Hub, a Hub mirror or a folder.

Where from (``--base``):

* an HTTP base serving the dataset's files as the Hugging Face Hub does,
  ``{base}/resolve/{revision}/{path}``; the default is ``{HF_ENDPOINT}/datasets/cschell/boxrr-23``
  (``HF_ENDPOINT`` defaults to ``https://huggingface.co``), so a Hub mirror named by
  ``HF_ENDPOINT``, as ``huggingface_hub`` uses it, serves the same paths;
* a local folder (or ``file://`` URL) holding the same layout: a mirror or a download of the dataset.

Layout: ``users/<first char>/<user UUID>.tar`` (as on the Hub) and ``metadata/replays.bson.gz``
(the stream :mod:`robosaber.formats.boxrr` reads; not confirmed on the Hub, hence
``metadata_path``). Files land in ``raw/boxrr/<shard>/`` under the same relative paths.

Listing (``--limit N`` without ``--user``): the Hub's tree API
``{endpoint}/api/datasets/{owner}/{name}/tree/{revision}/{path}`` (a JSON list of ``{type, path,
size, oid, lfs: {oid, size}}``, paged by a ``Link: <...>; rel="next"`` header), for a base ending in
``/datasets/<owner>/<name>``; a folder is listed directly. Users are taken in path order.

Checksums, in this order (``verified_by`` in the ``inputs`` table):

1. ``hub_sha256``: the tree listing's ``lfs.oid``, or the ``X-Linked-Etag`` header of the resolve
   response (the Hub sends it on the redirect to its CDN): the sha256 the Hub publishes of an LFS file;
2. ``hub_git_sha1``: for a file the Hub stores in git itself, its ``ETag`` (sent with
   ``X-Repo-Commit``) is the git blob id, sha1 of ``b"blob <size>\\0" + content``;
3. ``sha256sums``: a ``SHA256SUMS`` file at the dataset root in ``sha256sum`` format (``<64 hex>
   <path>`` per line). BOXRR-23 publishes no such list that could be confirmed; this is the format
   this project defines for mirrors and local copies to be verifiable.

With none of them the file is added unverified (``verified_by`` empty, its sha256 recorded). A
mismatch is an error and the file is not added (and forgotten by the cache). Downloads resume with
byte ranges (:mod:`pipeline.fetch.http`).

``huggingface_hub`` is not used: it speaks the same ``resolve`` URLs and ``HF_ENDPOINT`` (which the
default base honours), but keeps its own cache layout and HTTP stack, so its files could not share
this fetch's cache, hard links into the inbox, rate limits, retries and provenance.
"""

from __future__ import annotations

import hashlib
import os
import re
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from urllib.parse import quote, unquote, urlsplit, urlunsplit

from pipeline.fetch.cache import CachedFile, file_sha256
from pipeline.fetch.errors import FetchError
from pipeline.fetch.session import FetchedInput, FetchSession
from robosaber.formats.boxrr import METADATA_PATH, user_tar_path

SOURCE = "boxrr"
DEFAULT_REPO = "cschell/boxrr-23"
DEFAULT_SHARD = "boxrr-23"
SUMS_FILE = "SHA256SUMS"
_HEX64 = re.compile(r"^[0-9a-f]{64}$")
_HEX40 = re.compile(r"^[0-9a-f]{40}$")
_USER = re.compile(r"^[0-9A-Za-z][0-9A-Za-z._-]*$")


def default_base() -> str:
    """``{HF_ENDPOINT or https://huggingface.co}/datasets/cschell/boxrr-23``."""
    endpoint = os.environ.get("HF_ENDPOINT") or "https://huggingface.co"
    return f"{endpoint.rstrip('/')}/datasets/{DEFAULT_REPO}"


@dataclass
class RemoteFile:
    """A dataset file by its path, with the size (bytes) and sha256 its listing gave, if any."""

    path: str
    size: int | None = None
    sha256: str | None = None


def user_file(user_id: str) -> RemoteFile:
    if not _USER.match(user_id or ""):
        raise FetchError(f"BOXRR-23 user {user_id!r}: not a user id (a UUID)")
    return RemoteFile(user_tar_path("", user_id).as_posix())


def parse_sums(text: str) -> dict[str, str]:
    """``SHA256SUMS`` lines (``<hex>  <path>``, ``*`` binary marker allowed) -> path: sha256."""
    out = {}
    for line in text.splitlines():
        parts = line.strip().split(None, 1)
        if len(parts) == 2 and _HEX64.match(parts[0].lower()):
            name = parts[1].lstrip("*")
            out[name.removeprefix("./")] = parts[0].lower()
    return out


def git_blob_sha1(path: Path) -> str:
    h = hashlib.sha1(f"blob {path.stat().st_size}\0".encode())
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _unquote_etag(value: str | None) -> str:
    v = (value or "").strip()
    if v.startswith("W/"):
        return ""  # a weak tag says nothing about the bytes
    return v.strip('"').lower()


def check(local: Path, sha256: str, size: int, rf: RemoteFile, sums: Callable[[], dict[str, str]],
          responses: list[dict[str, str]], what: str) -> tuple[str | None, str | None]:
    """Verify a file against what its source publishes (module docstring's order); returns
    (verified_by, checksum), (None, None) when nothing is published.

    ``sums`` gives the ``SHA256SUMS`` entries; it is only asked when the Hub vouches for nothing,
    so a re-fetch of files the Hub publishes checksums of sends no request at all.
    """
    if rf.size is not None and size != rf.size:
        raise FetchError(f"{what}: {size} bytes, but the dataset lists {rf.size}; nothing was added")
    claims: list[tuple[str, str]] = []
    if rf.sha256:
        claims.append(("hub_sha256", rf.sha256.lower()))
    linked = next((_unquote_etag(h["x-linked-etag"]) for h in responses if "x-linked-etag" in h), "")
    if _HEX64.match(linked):
        claims.append(("hub_sha256", linked))
    for by, value in claims:
        if value != sha256:
            raise FetchError(f"{what}: sha256 {sha256} does not match the published {value} ({by}); nothing was added")
    if claims:
        return claims[0]
    hub = next((h for h in responses if "x-repo-commit" in h and "etag" in h), None)
    tag = _unquote_etag(hub["etag"]) if hub else ""
    if _HEX40.match(tag):
        got = git_blob_sha1(local)
        if got != tag:
            raise FetchError(f"{what}: git blob id {got} does not match the published {tag}; nothing was added")
        return "hub_git_sha1", tag
    listed = sums().get(rf.path)
    if listed is not None:
        if listed != sha256:
            raise FetchError(f"{what}: sha256 {sha256} does not match {listed} in {SUMS_FILE}; nothing was added")
        return "sha256sums", listed
    return None, None


class HubSource:
    """Files served as the Hub serves them, ``{base}/resolve/{revision}/{path}``."""

    def __init__(self, session: FetchSession, base: str, revision: str) -> None:
        self.session = session
        self.base = base.rstrip("/")
        self.revision = revision
        self._sums: dict[str, str] | None = None

    def url(self, path: str) -> str:
        return f"{self.base}/resolve/{quote(self.revision, safe='')}/{quote(path)}"

    def tree_url(self, path: str) -> str | None:
        """The Hub tree-API URL of a folder, or None when the base is not ``.../datasets/<o>/<n>``."""
        parts = urlsplit(self.base)
        m = re.match(r"^(.*)/datasets/([^/]+)/([^/]+)$", parts.path)
        if not m:
            return None
        api_path = f"{m[1]}/api/datasets/{m[2]}/{m[3]}/tree/{quote(self.revision, safe='')}/{quote(path)}"
        return urlunsplit((parts.scheme, parts.netloc, api_path, "", ""))

    def _entries(self, path: str) -> Iterator[dict]:
        url = self.tree_url(path)
        if url is None:
            raise FetchError(f"BOXRR-23 at {self.base}: cannot list its users (not a Hub dataset URL ending in "
                             "/datasets/<owner>/<name>); name them with --user ID")
        params: dict | None = {"recursive": "false", "expand": "false"}
        while url:
            resp = self.session.client.request(url, what=f"BOXRR-23 listing of {path}", params=params)
            try:
                body = resp.json()
            except ValueError:
                raise FetchError(f"BOXRR-23 listing of {path}: {resp.url} did not answer JSON") from None
            yield from body if isinstance(body, list) else []
            url, params = (resp.links.get("next") or {}).get("url"), None  # the next link carries its query

    def list_users(self, limit: int) -> list[RemoteFile]:
        dirs = sorted(e["path"] for e in self._entries("users") if e.get("type") == "directory")
        out: list[RemoteFile] = []
        for d in dirs:
            files = sorted((e for e in self._entries(d) if e.get("type") == "file" and e["path"].endswith(".tar")),
                           key=lambda e: e["path"])
            for e in files:
                out.append(RemoteFile(e["path"], e.get("size"), (e.get("lfs") or {}).get("oid")))
                if len(out) >= limit:
                    return out
        return out

    def sums(self) -> dict[str, str]:
        if self._sums is None:
            resp = self.session.client.request(self.url(SUMS_FILE), what=f"BOXRR-23 {SUMS_FILE}", accept=(200, 404))
            self._sums = parse_sums(resp.text) if resp.status_code == 200 else {}
        return self._sums

    def fetch(self, rf: RemoteFile, kind: str, shard: str) -> FetchedInput:
        url = self.url(rf.path)
        what = f"BOXRR-23 {rf.path}"
        cached: CachedFile
        cached, from_cache = self.session.download(url, what=what, label=rf.path)
        try:
            prior = cached.extra.get("verified")  # (by, value) this file matched when downloaded
            if prior and prior[0] and (rf.sha256 is None or rf.sha256.lower() == cached.sha256):
                by, value = prior
            else:
                by, value = check(cached.path, cached.sha256, cached.size, rf, self.sums, cached.responses, what)
                self.session.cache.annotate(url, verified=[by, value])
            rel, note = self.session.place(cached.path, kind=kind, what=what, boxrr=(shard, rf.path))
        except FetchError:
            self.session.forget(url)
            raise
        return FetchedInput(SOURCE, rf.path, kind, rel, url, cached.sha256, cached.size, cached.fetched_at,
                            from_cache, note, verified_by=by, checksum=value)


class MirrorSource:
    """A local folder with the dataset's layout (nothing is downloaded; files are linked or copied)."""

    def __init__(self, session: FetchSession, root: Path) -> None:
        self.session = session
        self.root = root
        self._sums: dict[str, str] | None = None

    def list_users(self, limit: int) -> list[RemoteFile]:
        paths = sorted(self.root.glob("users/*/*.tar"))[:limit]
        return [RemoteFile(p.relative_to(self.root).as_posix(), p.stat().st_size) for p in paths]

    def sums(self) -> dict[str, str]:
        if self._sums is None:
            f = self.root / SUMS_FILE
            self._sums = parse_sums(f.read_text()) if f.is_file() else {}
        return self._sums

    def fetch(self, rf: RemoteFile, kind: str, shard: str) -> FetchedInput:
        path = self.root / rf.path
        what = f"BOXRR-23 {rf.path}"
        if not path.is_file():
            raise FetchError(f"{what}: not found in the mirror {self.root}")
        sha = file_sha256(path)
        by, value = check(path, sha, path.stat().st_size, rf, self.sums, [], what)
        rel, note = self.session.place(path, kind=kind, what=what, boxrr=(shard, rf.path))
        return FetchedInput(SOURCE, rf.path, kind, rel, path.resolve().as_uri(), sha, path.stat().st_size,
                            datetime.now(UTC).isoformat(), False, note, verified_by=by, checksum=value)


def open_source(session: FetchSession, base: str, revision: str) -> HubSource | MirrorSource:
    """An HTTP(S) base is served Hub-style; a folder path or ``file://`` URL is a local mirror."""
    if base.startswith(("http://", "https://")):
        return HubSource(session, base, revision)
    folder = Path(unquote(urlsplit(base).path)) if base.startswith("file://") else Path(base)
    if not folder.is_dir():
        raise FetchError(f"BOXRR-23 base {base!r}: neither an http(s) URL nor an existing folder")
    return MirrorSource(session, folder)


def fetch_boxrr(session: FetchSession, base: str, *, users: list[str], limit: int | None,
                revision: str = "main", shard: str = DEFAULT_SHARD, metadata: bool = True,
                metadata_path: str = METADATA_PATH) -> None:
    """Fetch the named users' tars (or the first ``limit`` of the listing) and the metadata stream."""
    src = open_source(session, base, revision)
    if users:
        files = [user_file(u) for u in users][: limit or None]
    elif limit:
        files = src.list_users(limit)
    else:
        raise FetchError("fetch boxrr: name users with --user ID, or take the first N with --limit N")
    todo = [(rf, "boxrr_tar") for rf in files] + ([(RemoteFile(metadata_path), "boxrr_metadata")] if metadata else [])
    for rf, kind in todo:
        session.attempt(f"BOXRR-23 {rf.path}", lambda rf=rf, kind=kind: session.add(src.fetch(rf, kind, shard)))

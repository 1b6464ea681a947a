"""BeatSaver maps (``https://api.beatsaver.com``) into the inbox, checked against their version hash.

API shapes used (BeatSaver server ``beatmaps-io/beatsaver-main``, ``MapDetail``/``MapVersion``/
``MapDifficulty``/``SearchResponse``; a recorded sample of each is in ``tests/pipeline/fetch_samples``):

* ``GET /maps/id/{key}`` and ``GET /maps/hash/{hash}`` (one hash; lower case): a ``MapDetail``
  ``{id, name, metadata, uploader, uploaded, automapper, versions: [{hash, key, state, createdAt,
  diffs: [{characteristic, difficulty, nps, notes, ...}], downloadURL, coverURL, previewURL}], ...}``;
  404 when there is no such map;
* ``GET /maps/latest?pageSize=1..100&sort=FIRST_PUBLISHED&automapper=&before=<uploaded>``: the
  maintainers' endpoint for paging through many maps, ``{docs: [MapDetail]}``;
* ``GET /search/text/{page}?q=&minNps=&maxNps=&sortOrder=Relevance&pageSize=``: ``{docs: [...]}``.

A key names a map whose published version can change, so ``fetch beatsaver KEY`` takes the
published version (else the newest); a hash names one version. The zip from the version's
``downloadURL`` must hash (SHA-1 of Info.dat and the difficulty files, exactly as the lake computes
it when ingesting) to the version hash, or nothing enters the inbox.
"""

from __future__ import annotations

import re
from collections.abc import Iterator
from pathlib import Path

from pipeline.fetch.errors import FetchError
from pipeline.fetch.session import FetchedInput, FetchSession

DEFAULT_API = "https://api.beatsaver.com"
SOURCE = "beatsaver"
_HASH = re.compile(r"^[0-9a-fA-F]{40}$")
_KEY = re.compile(r"^[0-9a-fA-F]{1,8}$")  # keys are the map's id in hex: "25f", "1e6ff"
PAGE_SIZE = 100  # the API's largest page
MAX_PAGES = 50  # a listing stops after this many pages even if the filter kept too few maps


def is_hash(ident: str) -> bool:
    return bool(_HASH.match(ident))


def map_record_url(api: str, ident: str) -> str:
    """The API URL of a key or a version hash (FetchError when it is neither)."""
    ident = ident.strip()
    if is_hash(ident):
        return f"{api.rstrip('/')}/maps/hash/{ident.lower()}"
    if _KEY.match(ident):
        return f"{api.rstrip('/')}/maps/id/{ident.lower()}"
    raise FetchError(f"BeatSaver map {ident!r}: not a map key (hex, e.g. 1e6ff) or a 40-hex version hash")


def pick_version(detail: dict, want_hash: str | None = None) -> dict:
    """The version of ``want_hash``, else the published one, else the newest."""
    versions = detail.get("versions") or []
    if want_hash is not None:
        for v in versions:
            if str(v.get("hash", "")).lower() == want_hash.lower():
                return v
        raise FetchError(f"BeatSaver map {detail.get('id')}: no version with hash {want_hash.upper()}")
    published = [v for v in versions if v.get("state") == "Published"]
    pool = published or versions
    if not pool:
        raise FetchError(f"BeatSaver map {detail.get('id')}: the record lists no versions")
    return max(pool, key=lambda v: str(v.get("createdAt", "")))


def version_nps(version: dict) -> list[float]:
    """Notes per second of each difficulty of a version."""
    return [float(d["nps"]) for d in version.get("diffs") or [] if d.get("nps") is not None]


def nps_ok(version: dict, min_nps: float | None, max_nps: float | None) -> bool:
    """Whether some difficulty of ``version`` lies within [min_nps, max_nps] notes/s."""
    if min_nps is None and max_nps is None:
        return True
    lo = float("-inf") if min_nps is None else min_nps
    hi = float("inf") if max_nps is None else max_nps
    return any(lo <= n <= hi for n in version_nps(version))


def _compact(detail: dict, version: dict) -> dict:
    """The part of a map record worth keeping as provenance (stats and uploader avatars change)."""
    up = detail.get("uploader") or {}
    keep = ("id", "name", "metadata", "uploaded", "automapper", "ranked", "qualified", "tags")
    return {**{k: detail.get(k) for k in keep}, "uploader": {"id": up.get("id"), "name": up.get("name")},
            "version": version}


def verify_map_zip(path: Path, expected: str, what: str, url: str) -> str:
    """The map's BeatSaver hash as the lake computes it; FetchError unless it equals ``expected``."""
    from robosaber.errors import InputError
    from robosaber.formats.maps import read_map

    try:
        got = read_map(path).hash
    except InputError as exc:
        raise FetchError(f"{what}: the zip from {url} is not a readable map ({exc.problem}); nothing was added") from None
    if got != expected.upper():
        raise FetchError(f"{what}: the zip from {url} hashes to {got}, not to the version hash {expected.upper()}; "
                         "nothing was added")
    return got


def fetch_map(session: FetchSession, api: str, ident: str, *, detail: dict | None = None,
              version: dict | None = None) -> FetchedInput | None:
    """Fetch the map ``ident`` (key or version hash) into the inbox; None when the lake has it."""
    api_url = map_record_url(api, ident)
    what = f"BeatSaver map {ident}"
    if detail is None:
        detail = session.get_json(api_url, what=what)  # cached; --refresh asks again (a key's version may change)
    if version is None:
        version = pick_version(detail, ident if is_hash(ident) else None)
    vhash = str(version.get("hash", "")).upper()
    if not _HASH.match(vhash):
        raise FetchError(f"{what}: the record's version has no valid hash ({vhash!r})")
    key = str(detail.get("id") or ident)
    what = f"BeatSaver map {key} ({vhash[:8]})"
    if vhash in session.lake_map_hashes():
        session.skipped.append((what, "already in the lake"))
        return None
    url = version.get("downloadURL")
    if not url:
        raise FetchError(f"{what}: the version has no downloadURL")
    cached, from_cache = session.download(url, what=what, label=f"map {key}")
    try:
        verify_map_zip(cached.path, vhash, what, url)
    except FetchError:
        session.forget(url)  # the next fetch downloads it again rather than trusting this copy
        raise
    rel, note = session.place(cached.path, kind="map", what=what, name=f"beatsaver-{key}-{vhash[:8].lower()}.zip")
    item = FetchedInput(
        source=SOURCE, source_id=key, kind="map", inbox_path=rel, url=url, sha256=cached.sha256,
        size=cached.size, fetched_at=cached.fetched_at, from_cache=from_cache, note=note,
        api_url=api_url, verified_by="beatsaver_version_hash", checksum=vhash, map_hash=vhash,
        metadata=_compact(detail, version),
    )
    session.add(item)
    return item


def _pages_latest(session: FetchSession, api: str, automapper: bool) -> Iterator[list[dict]]:
    before = None
    for _ in range(MAX_PAGES):
        params = {"pageSize": PAGE_SIZE, "sort": "FIRST_PUBLISHED", "automapper": str(automapper).lower(),
                  "before": before}
        docs = session.get_json(f"{api.rstrip('/')}/maps/latest", what="BeatSaver latest maps", params=params,
                                cacheable=False).get("docs") or []
        if not docs:
            return
        yield docs
        before = docs[-1].get("uploaded") or docs[-1].get("createdAt")
        if not before:
            return


def _pages_search(session: FetchSession, api: str, text: str, min_nps: float | None,
                  max_nps: float | None) -> Iterator[list[dict]]:
    for page in range(MAX_PAGES):
        params = {"q": text, "sortOrder": "Relevance", "pageSize": PAGE_SIZE, "minNps": min_nps, "maxNps": max_nps}
        docs = session.get_json(f"{api.rstrip('/')}/search/text/{page}", what=f"BeatSaver search {text!r}",
                                params=params, cacheable=False).get("docs") or []
        if not docs:
            return
        yield docs


def pick_maps(session: FetchSession, api: str, n: int, *, latest: bool = False, text: str | None = None,
              min_nps: float | None = None, max_nps: float | None = None,
              automapper: bool = False) -> list[tuple[dict, dict]]:
    """Up to ``n`` (map record, version) pairs: the newest maps, or a text search's best matches,
    keeping those with a difficulty within the notes/s bounds."""
    pages = _pages_latest(session, api, automapper) if latest else _pages_search(session, api, text or "", min_nps, max_nps)
    out: list[tuple[dict, dict]] = []
    seen: set[str] = set()
    for docs in pages:
        fresh = [d for d in docs if d.get("id") not in seen]
        if not fresh:  # a page of maps already seen: the listing is not moving on
            break
        for d in fresh:
            seen.add(d.get("id"))
            try:
                v = pick_version(d)
            except FetchError:
                continue
            if nps_ok(v, min_nps, max_nps):
                out.append((d, v))
                if len(out) >= n:
                    return out
    return out


def fetch_many(session: FetchSession, api: str, picks: list[tuple[dict, dict]]) -> None:
    """Fetch picked maps, recording each failure and going on."""
    for detail, version in picks:
        session.attempt(f"BeatSaver map {detail.get('id')}",
                        lambda d=detail, v=version: fetch_map(session, api, str(v.get("hash")), detail=d, version=v))

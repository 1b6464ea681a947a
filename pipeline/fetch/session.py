"""One fetch command's state: HTTP client, download cache, inbox placement and provenance rows.

Sources call :meth:`FetchSession.get_json` for API records (cached by URL unless ``refresh``; lists
such as "latest maps" pass ``cacheable=False``), :meth:`FetchSession.download` for files (cached by
URL), then verify the bytes and :meth:`FetchSession.place` them in the inbox exactly as
``robosaber add`` would (kind from content, atomic, same names rules), and :meth:`FetchSession.add`
the provenance of what they placed. :meth:`FetchSession.commit` writes the ``inputs`` rows.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pipeline.fetch.cache import CachedFile, FetchCache, file_sha256
from pipeline.fetch.errors import FetchError
from pipeline.fetch.http import HttpClient, with_params
from pipeline.inbox import add_boxrr_file, add_input, detect_kind
from pipeline.lake import Lake, new_run_id

KIND_WORDS = {
    "map": "a map zip",
    "bsor": "a BSOR replay",
    "boxrr_tar": "a BOXRR-23 user tar",
    "boxrr_metadata": "a BOXRR-23 metadata stream",
}


@dataclass
class FetchedInput:
    """One file a fetch put (or found) in the inbox, with where it came from (an ``inputs`` row)."""

    source: str  # beatsaver | beatleader | boxrr
    source_id: str  # map key, score id, dataset path
    kind: str  # inbox kind
    inbox_path: str  # relative to the inbox root
    url: str  # the download URL (file:// for a local mirror)
    sha256: str
    size: int  # bytes
    fetched_at: str  # ISO time the bytes were downloaded (or copied from a mirror)
    from_cache: bool
    note: str = ""  # "already in the inbox", ...
    api_url: str | None = None
    verified_by: str | None = None
    checksum: str | None = None
    map_hash: str | None = None
    metadata: Any = None


class FetchSession:
    """Everything one ``robosaber fetch ...`` command touches (see module docstring)."""

    def __init__(self, lake: Lake, client: HttpClient, cache: FetchCache, *, refresh: bool = False) -> None:
        self.lake = lake
        self.client = client
        self.cache = cache
        self.refresh = refresh
        self.fetch_id = new_run_id()
        self.inputs: list[FetchedInput] = []
        #: (what, why) for items that needed nothing (e.g. the map is already in the lake).
        self.skipped: list[tuple[str, str]] = []
        self.errors: list[str] = []
        self._lake_maps: set[str] | None = None

    @property
    def raw_dir(self) -> Path:
        return Path(self.lake.raw_dir)

    # ------------------------------------------------------------------ network, through the cache
    def get_json(self, url: str, *, what: str, params: Mapping[str, Any] | None = None, cacheable: bool = True) -> Any:
        """An API record: from the cache when allowed and present, else fetched (and cached)."""
        full = with_params(url, params)
        if cacheable and not self.refresh:
            hit = self.cache.get_json(full)
            if hit is not None:
                return hit
        body = self.client.get_json(url, what=what, params=params)
        if cacheable:
            self.cache.put_json(full, body)
        return body

    def download(self, url: str, *, what: str, label: str | None = None) -> tuple[CachedFile, bool]:
        """The file at ``url`` from the cache, or downloaded into it; returns (file, from cache).

        The caller verifies it and calls :meth:`forget` when it fails, so a bad file is fetched
        again next time instead of being served from the cache.
        """
        hit = self.cache.lookup(url)
        if hit is not None:
            return hit, True
        with self.cache.lock(url):
            hit = self.cache.lookup(url)  # another fetch may have finished it while this one waited
            if hit is not None:
                return hit, True
            part = self.cache.part(url)
            dl = self.client.download(url, part, what=what, label=label)
            return self.cache.store(url, part, sha256=file_sha256(part), responses=dl.responses), False

    def forget(self, url: str) -> None:
        self.cache.discard(url)

    # ------------------------------------------------------------------ the inbox
    def place(self, path: Path, *, kind: str, what: str, name: str | None = None,
              boxrr: tuple[str, str] | None = None) -> tuple[str, str]:
        """Put a verified file into the inbox as ``add`` does; returns (inbox path, note).

        ``name`` is the inbox file name (maps, replays); ``boxrr`` = (shard, dataset path) keeps the
        dataset layout under ``raw/boxrr/<shard>/``. The file must be of ``kind`` by content.
        """
        found = detect_kind(path)
        if found != kind:
            raise FetchError(f"{what}: the downloaded file is not {KIND_WORDS.get(kind, kind)} "
                             f"(its content looks like {found or 'nothing the inbox takes'}); nothing was added")
        if boxrr is not None:
            added = add_boxrr_file(self.raw_dir, path, boxrr[0], boxrr[1], link=True)
        else:
            added = add_input(self.raw_dir, path, name=name, link=True)
        if added.kind is None or added.dest is None:
            raise FetchError(f"{what}: the inbox refused it ({added.note})")
        return added.dest, added.note

    def add(self, item: FetchedInput) -> None:
        self.inputs.append(item)

    def fail(self, message: str) -> None:
        self.errors.append(message)

    def attempt(self, what: str, fn: Callable[[], object]) -> bool:
        """Run one item's fetch; a FetchError, or an answer of a shape the code does not expect
        (a service changed its API), is recorded as that item's failure. Returns success."""
        try:
            fn()
        except FetchError as exc:
            self.fail(str(exc))
        except (KeyError, TypeError, AttributeError, ValueError) as exc:
            self.fail(f"{what}: unexpected answer from the service ({type(exc).__name__}: {exc})")
        else:
            return True
        return False

    def lake_map_hashes(self) -> set[str]:
        """BeatSaver hashes (upper case) of the maps already in the lake's ``maps`` table."""
        if self._lake_maps is None:
            t = self.lake.read("maps", columns=["map_hash"])
            self._lake_maps = {h.upper() for h in t.column("map_hash").to_pylist() if h}
        return self._lake_maps

    # ------------------------------------------------------------------ provenance
    def commit(self) -> int:
        """Write the ``inputs`` rows of everything placed that the lake has no row for; returns rows."""
        from pipeline.fetch.provenance import commit_inputs

        return commit_inputs(self.lake, self.inputs, self.fetch_id)

"""``robosaber fetch beatsaver|beatleader|boxrr``: real inputs into the lake's inbox.

Each command fills the inbox exactly as ``robosaber add`` does (``robosaber run`` then ingests it)
and records where every file came from in the ``inputs`` table. Failed items are reported one line
each, without a traceback, and make the command exit 1 after the others were fetched; a usage error
exits 2. Heavy imports wait until a command runs, so ``robosaber --help`` stays quick.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

if TYPE_CHECKING:
    from pipeline.fetch.session import FetchSession

fetch_app = typer.Typer(
    no_args_is_help=True,
    help="Fetch real inputs into the inbox: BeatSaver maps, BeatLeader replays, BOXRR-23 shards (then: robosaber run).",
)

CacheDir = Annotated[Path | None, typer.Option(
    "--cache-dir", envvar="ROBOSABER_FETCH_CACHE", help="download cache folder [default: ~/.cache/robosaber/fetch]")]
Retries = Annotated[int, typer.Option("--retries", min=0, help="extra attempts on 429, 5xx, timeouts, dropped connections")]
Backoff = Annotated[float, typer.Option(
    "--backoff", min=0.0, envvar="ROBOSABER_FETCH_BACKOFF", help="first backoff pause (s), doubled per attempt")]
Timeout = Annotated[float, typer.Option("--timeout", min=0.1, help="connect and read timeout (s)")]
Rate = Annotated[float | None, typer.Option(
    "--rate", min=0.01, help="requests per second per host [default: each service's published limit]")]
NoProgress = Annotated[bool, typer.Option("--no-progress", help="no progress bars")]
Refresh = Annotated[bool, typer.Option("--refresh", help="ask the API again for records already in the cache")]


@dataclass
class Common:
    """The options every fetch command takes."""

    cache_dir: Path | None
    retries: int
    backoff: float
    timeout: float
    rate: float | None
    progress: bool
    refresh: bool


@contextmanager
def _session(common: Common) -> Iterator[FetchSession]:
    """A :class:`~pipeline.fetch.session.FetchSession` on the CLI's lake; closes its client."""
    from pipeline import cli
    from pipeline.fetch.cache import FetchCache, default_cache_dir
    from pipeline.fetch.http import HttpClient, HttpSettings
    from pipeline.fetch.session import FetchSession
    from pipeline.lake import LakeError

    cfg = cli._config(None, [])
    try:
        lake = cli._lake(cfg)
        _ = lake.raw_dir  # an object-store lake without an inbox folder fails here, before any download
    except LakeError as exc:
        cli.console.print(f"[red]error:[/red] {cli.esc(exc)}")
        raise typer.Exit(2) from None
    settings = HttpSettings(connect_timeout_s=common.timeout, read_timeout_s=common.timeout, retries=common.retries,
                            backoff_s=common.backoff, progress=common.progress)
    if common.rate is not None:
        settings.rates, settings.default_rate = {}, common.rate
    client = HttpClient(settings, console=cli.console)
    try:
        # fetch writes the inbox and the inputs table: one writing command per lake at a time
        with cli._writing(cfg, lake, "fetch"):
            yield FetchSession(lake, client, FetchCache(common.cache_dir or default_cache_dir()), refresh=common.refresh)
    finally:
        client.close()


def _finish(session: FetchSession) -> None:
    """Record provenance, print what was fetched, skipped and failed; exit 1 on any failure."""
    from rich.markup import escape
    from rich.table import Table

    from pipeline import cli

    t = Table(title="fetched")
    for col in ("source", "id", "kind", "inbox path", "sha256", "verified by", "note"):
        t.add_column(col)
    for i in session.inputs:
        note = i.note or ("from the cache" if i.from_cache else "downloaded")
        t.add_row(i.source, i.source_id, i.kind, i.inbox_path, i.sha256[:12], i.verified_by or "-", note)
    if session.inputs:
        cli.out.print(t)
    for what, why in session.skipped:
        cli.console.print(f"[yellow]{escape(what)}: {escape(why)}[/yellow]", soft_wrap=True)
    rows = session.commit()
    if rows:
        cli.console.print(f"{rows} new row(s) in the inputs table; next: robosaber run")
    elif not session.inputs and not session.skipped and not session.errors:
        cli.console.print("nothing to fetch")
    for message in session.errors:  # one line each (log-friendly), brackets in URLs are not markup
        cli.console.print(f"[red]error:[/red] {escape(message)}", soft_wrap=True)
    if session.errors:
        raise typer.Exit(1)


def _usage(message: str) -> None:
    from rich.markup import escape

    from pipeline import cli

    cli.console.print(f"[red]error:[/red] {escape(message)}", soft_wrap=True)
    raise typer.Exit(2)


@fetch_app.command("beatsaver")
def fetch_beatsaver(
    ids: Annotated[list[str] | None, typer.Argument(help="map keys (e.g. 1e6ff) or version hashes")] = None,
    latest: Annotated[int | None, typer.Option("--latest", min=1, help="also the N newest maps")] = None,
    search: Annotated[str | None, typer.Option("--search", help="also the best matches of a text search")] = None,
    limit: Annotated[int, typer.Option("--limit", min=1, help="maps a --search takes")] = 20,
    min_nps: Annotated[float | None, typer.Option("--min-nps", help="keep maps with a difficulty of at least X notes/s")] = None,
    max_nps: Annotated[float | None, typer.Option("--max-nps", help="keep maps with a difficulty of at most X notes/s")] = None,
    automapper: Annotated[bool, typer.Option("--automapper", help="--latest includes auto-generated maps")] = False,
    api: Annotated[str, typer.Option("--api", envvar="ROBOSABER_BEATSAVER_API", help="BeatSaver API base URL")] = "https://api.beatsaver.com",
    cache_dir: CacheDir = None, retries: Retries = 4, backoff: Backoff = 1.0, timeout: Timeout = 30.0,
    rate: Rate = None, no_progress: NoProgress = False, refresh: Refresh = False,
) -> None:
    """Maps by BeatSaver key or version hash (zip checked against the version hash), or many at once."""
    from pipeline.fetch import beatsaver

    if not ids and latest is None and search is None:
        _usage("name map keys or hashes, or pick maps with --latest N or --search TEXT")
    with _session(Common(cache_dir, retries, backoff, timeout, rate, not no_progress, refresh)) as session:
        for ident in ids or []:
            session.attempt(f"BeatSaver map {ident}", lambda ident=ident: beatsaver.fetch_map(session, api, ident))
        bounds = {"min_nps": min_nps, "max_nps": max_nps}
        if latest is not None:
            _pick_and_fetch(session, api, "BeatSaver latest maps", n=latest, latest=True, automapper=automapper, **bounds)
        if search is not None:
            _pick_and_fetch(session, api, f"BeatSaver search {search!r}", n=limit, text=search, **bounds)
        _finish(session)


def _pick_and_fetch(session: FetchSession, api: str, what: str, **pick: object) -> None:
    from pipeline.fetch import beatsaver

    picks: list = []
    if session.attempt(what, lambda: picks.extend(beatsaver.pick_maps(session, api, **pick))) and not picks:
        session.skipped.append((what, "no map matched"))
    beatsaver.fetch_many(session, api, picks)


@fetch_app.command("beatleader")
def fetch_beatleader(
    ids: Annotated[list[str] | None, typer.Argument(help="BeatLeader score ids")] = None,
    player: Annotated[str | None, typer.Option("--player", help="also this player's most recent scores")] = None,
    limit: Annotated[int, typer.Option("--limit", min=1, help="scores --player takes")] = 10,
    no_map: Annotated[bool, typer.Option("--no-map", help="only the replays, not their maps from BeatSaver")] = False,
    api: Annotated[str, typer.Option("--api", envvar="ROBOSABER_BEATLEADER_API", help="BeatLeader API base URL")] = "https://api.beatleader.com",
    beatsaver_api: Annotated[str, typer.Option("--beatsaver-api", envvar="ROBOSABER_BEATSAVER_API",
                                               help="BeatSaver API base URL (for the maps)")] = "https://api.beatsaver.com",
    cache_dir: CacheDir = None, retries: Retries = 4, backoff: Backoff = 1.0, timeout: Timeout = 30.0,
    rate: Rate = None, no_progress: NoProgress = False, refresh: Refresh = False,
) -> None:
    """Scores' replays (and the maps they were played on) by BeatLeader score id, or a player's latest."""
    from pipeline.fetch import beatleader

    if not ids and player is None:
        _usage("name score ids, or a player with --player ID")
    with _session(Common(cache_dir, retries, backoff, timeout, rate, not no_progress, refresh)) as session:
        todo = [str(i) for i in ids or []]
        records: dict[str, dict] = {}
        if player is not None:
            def listed() -> None:
                for s in beatleader.player_scores(session, api, player, limit):
                    sid = str(s.get("id"))
                    if sid not in records and sid not in todo:
                        records[sid] = s
                        todo.append(sid)
            session.attempt(f"BeatLeader player {player}", listed)
        beatleader.fetch_scores(session, api, todo, beatsaver_api=beatsaver_api, with_map=not no_map, records=records)
        _finish(session)


@fetch_app.command("boxrr")
def fetch_boxrr(
    user: Annotated[list[str] | None, typer.Option("--user", help="a user id (UUID); repeatable")] = None,
    limit: Annotated[int | None, typer.Option("--limit", min=1, help="the first N users of the listing (or of --user)")] = None,
    base: Annotated[str | None, typer.Option("--base", help="dataset base URL ({base}/resolve/<rev>/<path>) or a local "
                                                "mirror folder [default: $HF_ENDPOINT/datasets/cschell/boxrr-23]")] = None,
    revision: Annotated[str, typer.Option("--revision", help="dataset revision (branch, tag or commit)")] = "main",
    shard: Annotated[str, typer.Option("--shard", help="inbox folder: raw/boxrr/<shard>/")] = "boxrr-23",
    metadata: Annotated[bool, typer.Option("--metadata/--no-metadata", help="also the metadata stream")] = True,
    metadata_path: Annotated[str, typer.Option("--metadata-path", help="the metadata stream's path in the dataset")] = "metadata/replays.bson.gz",
    cache_dir: CacheDir = None, retries: Retries = 4, backoff: Backoff = 1.0, timeout: Timeout = 30.0,
    rate: Rate = None, no_progress: NoProgress = False, refresh: Refresh = False,
) -> None:
    """BOXRR-23 user tars and the metadata stream, resumable and checked against published checksums."""
    from pipeline.fetch import boxrr

    if not user and limit is None:
        _usage("name users with --user ID, or take the first N with --limit N")
    if "/" in shard or shard.startswith("."):
        _usage(f"--shard {shard!r}: a plain folder name")
    with _session(Common(cache_dir, retries, backoff, timeout, rate, not no_progress, refresh)) as session:
        session.attempt("BOXRR-23", lambda: boxrr.fetch_boxrr(
            session, base or boxrr.default_base(), users=list(user or []), limit=limit, revision=revision,
            shard=shard, metadata=metadata, metadata_path=metadata_path))
        _finish(session)

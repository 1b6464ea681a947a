"""BeatLeader scores (``https://api.beatleader.com``): the replay, and the map it was played on.

API shapes used (BeatLeader server ``ScoreController``/``PlayerScoresController`` and the
``beatleader-server-models`` response classes; recorded samples in ``tests/pipeline/fetch_samples``):

* ``GET /score/{id}``: a ``ScoreResponseWithDifficulty`` ``{id, playerId, baseScore, modifiedScore,
  accuracy, pp, rank, replay: <BSOR URL>, modifiers, badCuts, missedNotes, timeset, timepost,
  leaderboardId, difficulty: {difficultyName, modeName, ...}, song: {id, hash (lower case), name,
  author, mapper, ...}, player: {...}}``; 404 when there is no such score;
* ``GET /player/{id}/scores?sortBy=date&order=desc&page=1..&count=1..100``: ``{metadata:
  {itemsPerPage, page, total}, data: [score with leaderboard: {id, song: {hash, ...}, difficulty}]}``.

The replay lands in the inbox as ``replays/beatleader-<score id>.bsor`` (so its recording id says
which score it is); the map comes from BeatSaver by the song's hash unless ``with_map`` is off, and
a recording whose map is missing is kept and linked by the run that brings the map.
"""

from __future__ import annotations

import re

from pipeline.fetch import beatsaver
from pipeline.fetch.errors import FetchError
from pipeline.fetch.session import FetchedInput, FetchSession

DEFAULT_API = "https://api.beatleader.com"
SOURCE = "beatleader"
PAGE_SIZE = 100  # the API's largest count
_SCORE_ID = re.compile(r"^\d{1,12}$")


def score_url(api: str, score_id: str) -> str:
    if not _SCORE_ID.match(str(score_id).strip()):
        raise FetchError(f"BeatLeader score {score_id!r}: a score id is a number")
    return f"{api.rstrip('/')}/score/{str(score_id).strip()}"


def song_hash(score: dict) -> str | None:
    """The BeatSaver hash (upper case) of the map a score was played on, from either shape."""
    song = score.get("song") or (score.get("leaderboard") or {}).get("song") or {}
    h = str(song.get("hash") or "")[:40]
    return h.upper() if beatsaver.is_hash(h) else None


def fetch_score(session: FetchSession, api: str, score_id: str, *, beatsaver_api: str,
                with_map: bool = True, record: dict | None = None) -> FetchedInput:
    """Fetch one score's replay (and its map) into the inbox; ``record`` skips the score request
    when the score came in a player's list. Map failures are recorded, the replay is kept."""
    sid = str(score_id).strip()
    api_url = score_url(api, sid)
    what = f"BeatLeader score {sid}"
    if record is None:
        record = session.get_json(api_url, what=what)
    replay_url = record.get("replay")
    if not replay_url:
        raise FetchError(f"{what}: the score has no replay")
    map_hash = song_hash(record)
    cached, from_cache = session.download(replay_url, what=f"replay of {what}", label=f"replay {sid}")
    try:
        rel, note = session.place(cached.path, kind="bsor", what=f"replay of {what}", name=f"beatleader-{sid}.bsor")
    except FetchError:
        session.forget(replay_url)
        raise
    item = FetchedInput(
        source=SOURCE, source_id=sid, kind="bsor", inbox_path=rel, url=replay_url, sha256=cached.sha256,
        size=cached.size, fetched_at=cached.fetched_at, from_cache=from_cache, note=note, api_url=api_url,
        map_hash=map_hash, metadata=record,
    )
    session.add(item)  # BeatLeader publishes no checksum of a replay: verified_by stays empty
    if with_map:
        if map_hash is None:
            session.fail(f"{what}: the score names no map hash, so its map was not fetched")
        else:
            try:
                beatsaver.fetch_map(session, beatsaver_api, map_hash)
            except FetchError as exc:
                session.fail(f"{exc} (map of {what}; its replay is in the inbox)")
    return item


def player_scores(session: FetchSession, api: str, player_id: str, limit: int) -> list[dict]:
    """A player's ``limit`` most recent scores (newest first), as the list endpoint returns them."""
    pid = str(player_id).strip()
    if not pid or "/" in pid:
        raise FetchError(f"BeatLeader player {player_id!r}: not a player id")
    out: list[dict] = []
    page = 1
    while len(out) < limit:
        params = {"sortBy": "date", "order": "desc", "page": page, "count": min(PAGE_SIZE, limit)}
        body = session.get_json(f"{api.rstrip('/')}/player/{pid}/scores", what=f"BeatLeader player {pid}'s scores",
                                params=params, cacheable=False)
        data = body.get("data") or []
        out.extend(data)
        total = (body.get("metadata") or {}).get("total")
        if not data or (isinstance(total, int) and page * params["count"] >= total):
            break
        page += 1
    return out[:limit]


def fetch_scores(session: FetchSession, api: str, ids: list[str], *, beatsaver_api: str, with_map: bool = True,
                 records: dict[str, dict] | None = None) -> None:
    """Fetch each score, recording failures and going on."""
    for sid in ids:
        session.attempt(f"BeatLeader score {sid}", lambda sid=sid: fetch_score(
            session, api, sid, beatsaver_api=beatsaver_api, with_map=with_map, record=(records or {}).get(sid)))

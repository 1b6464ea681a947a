"""End to end: a BeatLeader score fetched from a local server (score JSON, replay, the map from a fake
BeatSaver whose zip is a real map folder zipped here), ingested by `run`, the replay linked to the
fetched map; a second fetch downloads nothing; provenance answers SQL."""

from __future__ import annotations

import json

from cli_helpers import invoke as _cli
from fetch_fakes import fake_server, sample, zip_folder  # noqa: F401  (fixture)

from robosaber.formats.maps import read_map

FAST = ["--backoff", "0.01", "--rate", "200", "--no-progress"]


def test_beatleader_score_to_linked_replay(fake_server, real_data, tmp_path):  # noqa: F811
    demo = real_data / "metaguard-simsaber" / "naughty-little-demon"
    zip_bytes = zip_folder(demo / "map", tmp_path / "map.zip")
    h = read_map(tmp_path / "map.zip").hash  # the lake's hash of the zip the fake BeatSaver serves
    s = fake_server
    values = {"BASE": s.base, "HASH": h.lower(), "HASH_UPPER": h, "KEY": "2f0a1"}
    score = sample("beatleader_score.json", **values)
    s.add_json("/bl/score/1234567", score)
    replay_path = f"/replays/1234567-76561198000000001-Easy-Standard-{h}.bsor"
    s.add_file(replay_path, (demo / "replay.bsor").read_bytes())
    s.add_json(f"/bs/maps/hash/{h.lower()}", sample("beatsaver_map_detail.json", **values))
    s.add_file(f"/cdn/{h.lower()}.zip", zip_bytes)
    s.fail("/bl/score/1234567", 429, headers={"Retry-After": "0"})  # rate limited once, then served

    lake, cache = str(tmp_path / "lake"), str(tmp_path / "cache")
    fetch = ["--lake", lake, "fetch", "beatleader", "1234567", "--api", f"{s.base}/bl",
             "--beatsaver-api", f"{s.base}/bs", "--cache-dir", cache, *FAST]
    res = _cli(*fetch)
    assert res.exit_code == 0, res.output
    assert "beatleader-1234567.bsor" in res.output and "2 new row(s) in the inputs table" in res.output
    assert s.count("/bl/score/1234567") == 2  # the 429, then the answer
    hits = len(s.hits)

    res = _cli(*fetch)  # everything is cached or already in the inbox: nothing is downloaded
    assert res.exit_code == 0, res.output
    assert len(s.hits) == hits
    assert "inputs table" not in res.output  # no second provenance row for the same bytes

    res = _cli("--lake", lake, "run", "--until", "link_replays", "--set", "runtime.num_cpus=2")
    assert res.exit_code == 0, res.output
    def q(sql):
        return json.loads(_cli("--lake", lake, "sql", sql, "--format", "json").output)
    link = q("SELECT * FROM replay_links WHERE recording_id = 'beatleader-1234567'")
    assert len(link) == 1 and link[0]["map_in_lake"] and link[0]["usable"], link
    assert link[0]["map_hash"] == h
    rows = q("SELECT i.source, i.kind, i.url, i.verified_by, i.checksum, i.map_hash, f.kind AS inbox_kind "
             "FROM inputs i JOIN inbox_files f ON f.path = i.inbox_path AND f.sha256 = i.sha256 ORDER BY i.source")
    assert [(r["source"], r["kind"], r["inbox_kind"]) for r in rows] == [("beatleader", "bsor", "bsor"), ("beatsaver", "map", "map")]
    assert rows[0]["url"] == s.base + replay_path and rows[0]["map_hash"] == h and rows[0]["verified_by"] is None
    assert rows[1]["verified_by"] == "beatsaver_version_hash" and rows[1]["checksum"] == h
    meta = json.loads(q("SELECT metadata_json FROM inputs WHERE source = 'beatleader'")[0]["metadata_json"])
    assert meta["id"] == 1234567 and meta["song"]["hash"] == h.lower()
    # the README's provenance queries: where each ingested replay and map came from
    assert q("SELECT r.recording_id, i.source_id, l.usable FROM inputs i JOIN replays r ON r.source_path = i.inbox_path "
             "JOIN replay_links l USING (recording_id)") == [{"recording_id": "beatleader-1234567", "source_id": "1234567", "usable": True}]
    assert q("SELECT m.map_hash, i.source_id FROM inputs i JOIN maps m ON m.source = i.inbox_path") == [{"map_hash": h, "source_id": "2f0a1"}]

    res = _cli(*fetch)  # after the run the map is in the lake: not even the cache is needed
    assert res.exit_code == 0 and "already in the lake" in res.output, res.output
    assert len(s.hits) == hits

"""`robosaber fetch beatsaver|beatleader|boxrr` against a local server with the services' shapes:
what lands in the inbox, what the `inputs` table says, and how failures are reported."""

from __future__ import annotations

import json
import os
import tarfile
from pathlib import Path

import pytest
from fetch_fakes import fake_server, free_port, sample, zip_folder  # noqa: F401  (fixture)
from typer.testing import CliRunner

from pipeline.cli import app
from pipeline.inbox import INCOMING_DIR, list_inbox
from robosaber.formats.boxrr import write_metadata, write_user_tar
from robosaber.formats.maps import read_map

runner = CliRunner()
FAST = ["--backoff", "0.01", "--rate", "500", "--no-progress"]
DEMON_KEY = "2f0a1"


def _cli(*args: str):
    res = runner.invoke(app, list(args))
    assert res.exit_code in (0, 1, 2), (res.exit_code, res.output, res.exception)
    assert res.exception is None or isinstance(res.exception, SystemExit), res.exception  # never a traceback
    return res


def _inputs(lake: Path) -> list[dict]:
    res = _cli("--lake", str(lake), "sql", "SELECT * FROM inputs ORDER BY source, source_id", "--format", "json")
    return json.loads(res.output)


@pytest.fixture
def maps(real_data, tmp_path):
    """Two real map folders zipped as BeatSaver serves them: {name: (zip bytes, lake hash)}."""
    out = {}
    for name in ("naughty-little-demon", "as-it-was"):
        z = tmp_path / f"{name}.zip"
        data = zip_folder(real_data / "metaguard-simsaber" / name / "map", z)
        out[name] = (data, read_map(z).hash)
    return out


def _serve_demon(s, maps, key: str = DEMON_KEY, version_hash: str | None = None) -> str:
    data, h = maps["naughty-little-demon"]
    vh = (version_hash or h).lower()
    detail = sample("beatsaver_map_detail.json", BASE=s.base, HASH=vh, KEY=key)
    s.add_json(f"/bs/maps/id/{key}", detail)
    s.add_json(f"/bs/maps/hash/{vh}", detail)
    s.add_file(f"/cdn/{vh}.zip", data)
    return h


def test_beatsaver_by_key_and_hash_verified_and_cached(fake_server, maps, tmp_path):  # noqa: F811
    s, lake, cache = fake_server, tmp_path / "lake", tmp_path / "cache"
    h = _serve_demon(s, maps)
    common = ["--api", f"{s.base}/bs", "--cache-dir", str(cache), *FAST]
    res = _cli("--lake", str(lake), "fetch", "beatsaver", DEMON_KEY, *common)
    assert res.exit_code == 0, res.output
    name = f"maps/beatsaver-{DEMON_KEY}-{h[:8].lower()}.zip"
    assert [(rel, kind) for rel, kind, _ in list_inbox(lake / "raw")] == [(name, "map")]
    assert not any((lake / "raw" / INCOMING_DIR).iterdir())  # nothing left half-placed
    [row] = _inputs(lake)
    assert row["source"] == "beatsaver" and row["source_id"] == DEMON_KEY and row["inbox_path"] == name
    assert row["url"] == f"{s.base}/cdn/{h.lower()}.zip" and row["api_url"] == f"{s.base}/bs/maps/id/{DEMON_KEY}"
    assert row["verified_by"] == "beatsaver_version_hash" and row["checksum"] == row["map_hash"] == h
    assert row["size"] == len(maps["naughty-little-demon"][0]) and not row["from_cache"]
    assert json.loads(row["metadata_json"])["version"]["hash"] == h.lower()

    hits = len(s.hits)
    res = _cli("--lake", str(lake), "fetch", "beatsaver", DEMON_KEY, *common)  # re-fetch: no request
    assert res.exit_code == 0 and len(s.hits) == hits and "already in the inbox" in res.output, res.output
    res = _cli("--lake", str(lake), "fetch", "beatsaver", h, *common)  # by hash: one API call, zip cached
    assert res.exit_code == 0, res.output
    assert [x.path for x in s.hits[hits:]] == [f"/bs/maps/hash/{h.lower()}"]
    assert len(_inputs(lake)) == 1  # same bytes, same inbox path: no second provenance row
    hits = len(s.hits)
    res = _cli("--lake", str(lake), "fetch", "beatsaver", DEMON_KEY, "--refresh", *common)  # asks the API again
    assert res.exit_code == 0 and [x.path for x in s.hits[hits:]] == [f"/bs/maps/id/{DEMON_KEY}"], res.output


def test_beatsaver_zip_whose_hash_does_not_match_its_version(fake_server, maps, tmp_path):  # noqa: F811
    s, lake = fake_server, tmp_path / "lake"
    wrong = maps["as-it-was"][1]  # the record claims another map's hash for the demon's zip
    _serve_demon(s, maps, version_hash=wrong)
    args = ["--lake", str(lake), "fetch", "beatsaver", DEMON_KEY, "--api", f"{s.base}/bs",
            "--cache-dir", str(tmp_path / "cache"), *FAST]
    res = _cli(*args)
    assert res.exit_code == 1
    assert f"hashes to {maps['naughty-little-demon'][1]}, not to the version hash {wrong}" in res.output
    assert list_inbox(lake / "raw") == [] and _inputs(lake) == []
    _cli(*args)  # the bad zip was not kept in the cache: it is downloaded again
    assert s.count(f"/cdn/{wrong.lower()}.zip") == 2


def test_unknown_key_offline_and_usage_errors(fake_server, tmp_path):  # noqa: F811
    lake = str(tmp_path / "lake")
    common = ["--cache-dir", str(tmp_path / "cache"), *FAST]
    res = _cli("--lake", lake, "fetch", "beatsaver", "ffff1", "--api", f"{fake_server.base}/bs", *common)
    assert res.exit_code == 1 and "BeatSaver map ffff1: not found (HTTP 404" in res.output
    res = _cli("--lake", lake, "fetch", "beatleader", "99", "--api", f"{fake_server.base}/bl", *common)
    assert res.exit_code == 1 and "BeatLeader score 99: not found (HTTP 404" in res.output
    offline = f"http://127.0.0.1:{free_port()}"
    res = _cli("--lake", lake, "fetch", "beatsaver", "ffff1", "--api", offline, "--retries", "1", *common)
    assert res.exit_code == 1 and "connection refused" in res.output and "offline" in res.output
    assert _cli("--lake", lake, "fetch", "beatsaver").exit_code == 2
    assert _cli("--lake", lake, "fetch", "beatleader").exit_code == 2
    assert _cli("--lake", lake, "fetch", "boxrr").exit_code == 2
    res = _cli("--lake", lake, "fetch", "beatsaver", "not-a-key", *common)
    assert res.exit_code == 1 and "not a map key" in res.output


def test_beatsaver_latest_and_search_pick_maps(fake_server, maps, tmp_path):  # noqa: F811
    s, lake = fake_server, tmp_path / "lake"
    demon_hash = _serve_demon(s, maps)
    fast_zip, fast_hash = maps["as-it-was"]
    values = {"BASE": s.base, "HASH": demon_hash.lower(), "HASH_FAST": fast_hash.lower(), "KEY": DEMON_KEY}
    s.add_json("/bs/maps/latest", sample("beatsaver_latest.json", **values))
    s.add_json("/bs/search/text/0", sample("beatsaver_search.json", **values))
    s.add_json("/bs/search/text/1", {"docs": []})
    s.add_file(f"/cdn/{fast_hash.lower()}.zip", fast_zip)
    common = ["--api", f"{s.base}/bs", "--cache-dir", str(tmp_path / "cache"), *FAST]

    res = _cli("--lake", str(lake), "fetch", "beatsaver", "--latest", "5", "--min-nps", "5", *common)
    assert res.exit_code == 0, res.output
    assert [r["source_id"] for r in _inputs(lake)] == ["3a1f0"]  # only the map with a 9.5 notes/s difficulty
    latest = [h for h in s.hits if h.path == "/bs/maps/latest"]
    assert "pageSize=100" in latest[0].query and "sort=FIRST_PUBLISHED" in latest[0].query
    assert "before=2024-05-01T08" in latest[1].query  # the next page starts before the last map

    res = _cli("--lake", str(lake), "fetch", "beatsaver", "--search", "naughty demon", "--limit", "3", *common)
    assert res.exit_code == 0, res.output
    assert sorted(r["source_id"] for r in _inputs(lake)) == sorted(["3a1f0", DEMON_KEY])
    assert "q=naughty+demon" in next(h.query for h in s.hits if h.path == "/bs/search/text/0")


def test_beatleader_player_scores_without_maps(fake_server, real_data, tmp_path):  # noqa: F811
    s, lake = fake_server, tmp_path / "lake"
    h = "AE17294E266BF34F7B3D2A3F40329347F072AACC"
    s.add_json("/bl/player/76561198000000001/scores",
               sample("beatleader_player_scores.json", BASE=s.base, HASH=h.lower(), HASH_UPPER=h, KEY=DEMON_KEY))
    replay = real_data / "metaguard-simsaber" / "naughty-little-demon" / "replay.bsor"
    s.add_file(f"/replays/1234567-76561198000000001-Easy-Standard-{h}.bsor", replay.read_bytes())
    res = _cli("--lake", str(lake), "fetch", "beatleader", "--player", "76561198000000001", "--limit", "2",
               "--no-map", "--api", f"{s.base}/bl", "--cache-dir", str(tmp_path / "cache"), *FAST)
    assert res.exit_code == 1  # the second score's replay is gone: reported, the first one kept
    assert "replay of BeatLeader score 1234500: not found (HTTP 404" in res.output
    [row] = _inputs(lake)
    assert row["inbox_path"] == "replays/beatleader-1234567.bsor" and row["kind"] == "bsor" and row["map_hash"] == h
    query = s.hits[0].query
    assert "sortBy=date" in query and "order=desc" in query and "count=2" in query
    assert not any(x.path.startswith("/bs/") for x in s.hits)  # --no-map


def _boxrr_files(tmp_path: Path) -> tuple[Path, str]:
    """A synthetic BOXRR-23 shard (a user tar of random bytes and a metadata stream)."""
    root = tmp_path / "shard"
    user = "00009567-9cfd-4310-a43f-ecf0944f6bbd"
    write_user_tar(root, user, {"rec-1": os.urandom(200_000)})
    write_metadata(root, [{"_id": "rec-1", "user_id": user, "info": {}, "duration": 1.0, "num_frames": 60, "corrupt_user": 0}])
    return root, user


def test_boxrr_from_a_hub_style_server_resumes_and_verifies(fake_server, tmp_path):  # noqa: F811
    from pipeline.fetch.cache import file_sha256

    s, lake = fake_server, tmp_path / "lake"
    root, user = _boxrr_files(tmp_path)
    tar = root / "users" / "0" / f"{user}.tar"
    meta = root / "metadata" / "replays.bson.gz"
    ds = "/datasets/cschell/boxrr-23"
    s.add_json("/api/datasets/cschell/boxrr-23/tree/main/users", sample("hub_tree_users.json"))
    s.add_json("/api/datasets/cschell/boxrr-23/tree/main/users/0",
               sample("hub_tree_users_0.json", SIZE=tar.stat().st_size, SHA256=file_sha256(tar)))
    s.add_file(f"{ds}/resolve/main/users/0/{user}.tar", tar.read_bytes(), etag='"t1"')
    s.drop(f"{ds}/resolve/main/users/0/{user}.tar", after=70_000)  # cut half-way: resumed by range
    # the Hub redirects LFS files to its CDN and names their sha256 on the redirect
    s.redirect(f"{ds}/resolve/main/metadata/replays.bson.gz", f"{s.base}/cdn-lfs/meta",
               headers={"X-Linked-Etag": f'"{file_sha256(meta)}"', "X-Repo-Commit": "abc"})
    s.add_file("/cdn-lfs/meta", meta.read_bytes())
    args = ["--lake", str(lake), "fetch", "boxrr", "--limit", "1", "--base", s.base + ds,
            "--cache-dir", str(tmp_path / "cache"), *FAST]
    res = _cli(*args)
    assert res.exit_code == 0, res.output
    assert [(rel, kind) for rel, kind, _ in list_inbox(lake / "raw")] == [
        ("boxrr/boxrr-23/metadata/replays.bson.gz", "boxrr_metadata"),
        (f"boxrr/boxrr-23/users/0/{user}.tar", "boxrr_tar"),
    ]
    assert (lake / "raw" / f"boxrr/boxrr-23/users/0/{user}.tar").read_bytes() == tar.read_bytes()
    assert [h.headers.get("range") for h in s.hits if h.path.endswith(".tar")] == [None, "bytes=70000-"]
    rows = {r["kind"]: r for r in _inputs(lake)}
    assert rows["boxrr_tar"]["verified_by"] == "hub_sha256" and rows["boxrr_tar"]["checksum"] == file_sha256(tar)
    assert rows["boxrr_metadata"]["verified_by"] == "hub_sha256" and rows["boxrr_metadata"]["source_id"] == "metadata/replays.bson.gz"
    assert not any(h.path.endswith("SHA256SUMS") for h in s.hits)  # the Hub vouched: no list needed

    hits = len(s.hits)
    res = _cli("--lake", str(lake), "fetch", "boxrr", "--user", user, "--base", s.base + ds,
               "--cache-dir", str(tmp_path / "cache"), *FAST)
    assert res.exit_code == 0 and len(s.hits) == hits, (res.output, s.hits[hits:])  # nothing downloaded


def test_boxrr_checksum_mismatch_is_refused(fake_server, tmp_path):  # noqa: F811
    s, lake = fake_server, tmp_path / "lake"
    root, user = _boxrr_files(tmp_path)
    tar = root / "users" / "0" / f"{user}.tar"
    ds = "/datasets/cschell/boxrr-23"
    s.add_json("/api/datasets/cschell/boxrr-23/tree/main/users", sample("hub_tree_users.json"))
    s.add_json("/api/datasets/cschell/boxrr-23/tree/main/users/0",
               sample("hub_tree_users_0.json", SIZE=tar.stat().st_size, SHA256="0" * 64))
    s.add_file(f"{ds}/resolve/main/users/0/{user}.tar", tar.read_bytes())
    res = _cli("--lake", str(lake), "fetch", "boxrr", "--limit", "1", "--no-metadata", "--base", s.base + ds,
               "--cache-dir", str(tmp_path / "cache"), *FAST)
    assert res.exit_code == 1 and "does not match the published 000000" in res.output
    assert list_inbox(lake / "raw") == [] and _inputs(lake) == []


def test_boxrr_local_mirror_verified_by_sha256sums(tmp_path):
    from pipeline.fetch.cache import file_sha256

    root, user = _boxrr_files(tmp_path)
    tar_rel, meta_rel = f"users/0/{user}.tar", "metadata/replays.bson.gz"
    (root / "SHA256SUMS").write_text(f"{file_sha256(root / tar_rel)}  {tar_rel}\n{file_sha256(root / meta_rel)} *{meta_rel}\n")
    lake = tmp_path / "lake"
    res = _cli("--lake", str(lake), "fetch", "boxrr", "--limit", "10", "--base", str(root), "--shard", "mirror",
               "--cache-dir", str(tmp_path / "cache"), *FAST)
    assert res.exit_code == 0, res.output
    rows = _inputs(lake)
    assert {r["inbox_path"] for r in rows} == {f"boxrr/mirror/{tar_rel}", f"boxrr/mirror/{meta_rel}"}
    assert {r["verified_by"] for r in rows} == {"sha256sums"} and rows[0]["url"].startswith("file://")
    with tarfile.open(lake / "raw" / "boxrr" / "mirror" / tar_rel) as t:
        assert t.getnames() == [f"{user}/rec-1.xror"]

    (root / "SHA256SUMS").write_text(f"{'1' * 64}  {tar_rel}\n")
    res = _cli("--lake", str(tmp_path / "lake2"), "fetch", "boxrr", "--user", user, "--no-metadata",
               "--base", str(root), "--cache-dir", str(tmp_path / "cache"), *FAST)
    assert res.exit_code == 1 and "does not match" in res.output and "SHA256SUMS" in res.output


def test_boxrr_hub_listing_follows_pages(fake_server, tmp_path):  # noqa: F811
    from pipeline.fetch.boxrr import HubSource
    from pipeline.fetch.cache import FetchCache
    from pipeline.fetch.http import HttpClient, HttpSettings
    from pipeline.fetch.session import FetchSession
    from pipeline.lake import Lake

    s = fake_server
    api = "/api/datasets/cschell/boxrr-23/tree/main"
    def entry(p):
        return {"type": "file", "oid": "0" * 40, "size": 10, "path": p, "lfs": {"oid": "a" * 64, "size": 10, "pointerSize": 134}}
    s.add_json(f"{api}/users", sample("hub_tree_users.json"))
    s.add_json(f"{api}/users/0", [entry("users/0/0b.tar"), entry("users/0/0a.tar")],
               headers={"Link": f'<{s.base}{api}/users/0?cursor=p2>; rel="next"'})
    s.add_json(f"{api}/users/0?cursor=p2", [entry("users/0/0c.tar"), {"type": "file", "path": "users/0/notes.txt", "size": 1}])
    s.add_json(f"{api}/users/9", [entry("users/9/9a.tar")])
    session = FetchSession(Lake(tmp_path / "lake"), HttpClient(HttpSettings(rates={}, default_rate=1000.0, progress=False)),
                           FetchCache(tmp_path / "cache"))
    hub = HubSource(session, s.base + "/datasets/cschell/boxrr-23", "main")
    got = hub.list_users(3)
    assert [f.path for f in got] == ["users/0/0a.tar", "users/0/0b.tar", "users/0/0c.tar"]
    assert got[0].sha256 == "a" * 64 and got[0].size == 10
    assert [f.path for f in hub.list_users(10)][-1] == "users/9/9a.tar"
    assert hub.url("users/0/0a.tar") == s.base + "/datasets/cschell/boxrr-23/resolve/main/users/0/0a.tar"
    assert HubSource(session, s.base + "/some/mirror", "main").tree_url("users") is None

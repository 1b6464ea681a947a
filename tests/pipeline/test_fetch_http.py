"""The fetch HTTP client against a local server: retries, Retry-After, rate limits, timeouts, offline,
dropped connections and byte-range resume, the download cache."""

from __future__ import annotations

import io
import os
import time
from datetime import UTC, datetime, timedelta
from email.utils import format_datetime

import pytest
from fetch_fakes import fake_server, free_port  # noqa: F401  (fixture)

from pipeline.fetch.cache import FetchCache, file_sha256
from pipeline.fetch.errors import FetchError
from pipeline.fetch.http import HttpClient, HttpSettings, retry_after, user_agent
from pipeline.fetch.ratelimit import RateLimiter

BODY = os.urandom(300_000)


def _client(**kw) -> HttpClient:
    base = {"backoff_s": 0.01, "default_rate": 1000.0, "rates": {}, "progress": False, "retries": 3}
    return HttpClient(HttpSettings(**{**base, **kw}))


def test_user_agent_names_the_project_and_json_comes_back(fake_server):  # noqa: F811
    fake_server.add_json("/x", {"a": 1})
    assert _client().get_json(fake_server.base + "/x", what="x") == {"a": 1}
    ua = fake_server.hits[0].headers["user-agent"]
    assert ua == user_agent() and ua.startswith("robosaber/") and "(+https://" in ua


def test_429_waits_for_retry_after_then_succeeds(fake_server):  # noqa: F811
    fake_server.add_json("/x", {"ok": True})
    fake_server.fail("/x", 429, headers={"Retry-After": "1"})
    t0 = time.monotonic()
    assert _client().get_json(fake_server.base + "/x", what="x") == {"ok": True}
    assert time.monotonic() - t0 >= 0.95  # the server's pause, not the 0.01 s backoff
    assert fake_server.count("/x") == 2


def test_5xx_backs_off_and_gives_up_with_a_clear_error(fake_server):  # noqa: F811
    fake_server.add_json("/x", {})
    fake_server.fail("/x", 503, times=2)
    assert _client().get_json(fake_server.base + "/x", what="x") == {}
    fake_server.fail("/x", 502, times=10)
    with pytest.raises(FetchError, match=r"x: .*/x: HTTP 502 \(gave up after 3 attempts\)"):
        _client(retries=2).get_json(fake_server.base + "/x", what="x")


def test_a_retry_after_longer_than_the_limit_is_an_error_not_a_hang(fake_server):  # noqa: F811
    fake_server.add_json("/x", {})
    fake_server.fail("/x", 429, headers={"Retry-After": "3600"})
    t0 = time.monotonic()
    with pytest.raises(FetchError, match="asks to wait 3600 s"):
        _client(max_retry_after_s=60).get_json(fake_server.base + "/x", what="x")
    assert time.monotonic() - t0 < 5


def test_retry_after_as_http_date():
    now = datetime(2025, 1, 1, tzinfo=UTC)
    assert retry_after(format_datetime(now + timedelta(seconds=30), usegmt=True), now) == pytest.approx(30)
    assert retry_after("2.5") == 2.5 and retry_after(None) is None and retry_after("soon") is None


def test_404_names_what_and_where(fake_server):  # noqa: F811
    with pytest.raises(FetchError, match=r"BeatSaver map abc: not found \(HTTP 404 from http://127\.0\.0\.1:\d+/maps/id/abc\)"):
        _client().get_json(fake_server.base + "/maps/id/abc", what="BeatSaver map abc")
    assert fake_server.count("/maps/id/abc") == 1  # a 404 is not retried


def test_offline_is_a_clear_error():
    url = f"http://127.0.0.1:{free_port()}/x"
    with pytest.raises(FetchError, match="connection refused.*are you offline"):
        _client(retries=1).get_json(url, what="x")


def test_read_timeout(fake_server):  # noqa: F811
    fake_server.add_json("/slow", {}).delay_s = 1.0
    with pytest.raises(FetchError, match=r"no answer within 0\.2 s"):
        _client(read_timeout_s=0.2, retries=0).get_json(fake_server.base + "/slow", what="slow")


def test_rate_limit_spaces_requests_per_host(fake_server):  # noqa: F811
    fake_server.add_json("/x", {})
    c = HttpClient(HttpSettings(rates={"127.0.0.1": 10.0}, progress=False))
    t0 = time.monotonic()
    for _ in range(4):
        c.get_json(fake_server.base + "/x", what="x")
    assert time.monotonic() - t0 >= 0.29  # 4 requests at 10/s: 3 gaps of 0.1 s


def test_rate_limiter_defer_holds_a_host_back():
    now = [0.0]
    slept: list[float] = []

    def sleep(s: float) -> None:
        slept.append(s)
        now[0] += s

    rl = RateLimiter({"a": 2.0}, default_rate=0, clock=lambda: now[0], sleep=sleep)
    rl.wait("a")
    rl.wait("a")
    assert slept == [0.5]
    rl.defer("a", 10.0)
    rl.wait("a")
    assert slept[-1] == pytest.approx(10.0)
    assert rl.wait("other") == 0.0  # unlimited host


def test_dropped_download_resumes_with_a_byte_range(fake_server, tmp_path):  # noqa: F811
    fake_server.add_file("/f.tar", BODY, etag='"v1"')
    fake_server.drop("/f.tar", after=100_000)
    part = tmp_path / "f.part"
    dl = _client().download(fake_server.base + "/f.tar", part, what="f")
    assert part.read_bytes() == BODY and dl.size == len(BODY) and dl.resumed_from == 100_000
    ranges = [h.headers.get("range") for h in fake_server.hits]
    assert ranges == [None, "bytes=100000-"]
    assert fake_server.hits[1].headers["if-range"] == '"v1"'


def test_a_download_that_keeps_failing_is_resumed_by_the_next_fetch(fake_server, tmp_path):  # noqa: F811
    fake_server.add_file("/f.tar", BODY, etag='"v1"')
    fake_server.drop("/f.tar", after=50_000, times=2)
    part = tmp_path / "f.part"
    with pytest.raises(FetchError, match="failed 2 times.*100000 bytes are kept"):
        _client(retries=1).download(fake_server.base + "/f.tar", part, what="f")
    assert part.stat().st_size == 100_000  # 50 000 per attempt, the second resumed: kept for later
    dl = _client().download(fake_server.base + "/f.tar", part, what="f")  # "the next process"
    assert part.read_bytes() == BODY and dl.resumed_from == 100_000


def test_a_file_changed_on_the_server_restarts_from_zero(fake_server, tmp_path):  # noqa: F811
    fake_server.add_file("/f.tar", BODY, etag='"v1"')
    fake_server.drop("/f.tar", after=50_000, times=1)
    part = tmp_path / "f.part"
    with pytest.raises(FetchError):
        _client(retries=0).download(fake_server.base + "/f.tar", part, what="f")
    new = os.urandom(200_000)
    fake_server.add_file("/f.tar", new, etag='"v2"')  # If-Range "v1" no longer matches: full body
    dl = _client().download(fake_server.base + "/f.tar", part, what="f")
    assert part.read_bytes() == new and dl.resumed_from == 0


def test_cache_serves_a_second_fetch_and_forgets_on_discard(tmp_path):
    cache = FetchCache(tmp_path / "c")
    part = cache.part("http://x/f")
    part.write_bytes(b"abc")
    got = cache.store("http://x/f", part, sha256=file_sha256(part), responses=[{"etag": "1"}])
    hit = cache.lookup("http://x/f")
    assert hit is not None and hit.path.read_bytes() == b"abc" and hit.sha256 == got.sha256 and hit.header("ETag") == "1"
    assert not part.exists()
    hit.path.write_bytes(b"abcd")  # damaged (wrong size): not served
    assert cache.lookup("http://x/f") is None
    cache.put_json("http://x/api?a=1", {"k": [1]})
    assert cache.get_json("http://x/api?a=1") == {"k": [1]} and cache.get_json("http://x/api?a=2") is None
    cache.discard("http://x/f")
    assert cache.lookup("http://x/f") is None


def test_progress_bar_on_a_long_download(fake_server, tmp_path):  # noqa: F811
    from rich.console import Console

    fake_server.add_file("/big", BODY)
    buf = io.StringIO()
    c = HttpClient(HttpSettings(progress=True, progress_min_bytes=1000, rates={}, default_rate=1000.0),
                   console=Console(file=buf, force_terminal=True, width=100))
    c.download(fake_server.base + "/big", tmp_path / "big.part", what="big", label="users/0/x.tar")
    assert "users/0/x.tar" in buf.getvalue() and (tmp_path / "big.part").read_bytes() == BODY


def test_two_fetches_sharing_a_cache_download_once(fake_server, tmp_path):  # noqa: F811
    import threading

    from pipeline.fetch.session import FetchSession
    from pipeline.lake import Lake

    fake_server.add_file("/f", BODY).delay_s = 0.3
    lake = Lake(tmp_path / "lake")
    cache = FetchCache(tmp_path / "cache")
    got = []

    def one() -> None:
        s = FetchSession(lake, _client(), cache)
        got.append(s.download(fake_server.base + "/f", what="f"))

    threads = [threading.Thread(target=one) for _ in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert fake_server.count("/f") == 1 and sorted(from_cache for _, from_cache in got) == [False, True]
    assert all(f.path.read_bytes() == BODY for f, _ in got)

"""The HTTP client of ``robosaber fetch`` (on ``requests``): polite, patient, resumable.

* every request names the project (``User-Agent: robosaber/<version> (+<project url>)``) and has a
  connect and a read timeout (seconds without a byte, not a cap on a whole download);
* a connection failure, a timeout, HTTP 429 or 5xx is retried with exponential backoff (base
  :attr:`HttpSettings.backoff_s`, doubled per attempt, with jitter) or after the server's
  ``Retry-After`` (seconds or an HTTP date), which also holds back every later request to that host;
  a ``Retry-After`` longer than :attr:`HttpSettings.max_retry_after_s` is an error, not a hang;
* requests to each host are spaced at its published rate (:mod:`pipeline.fetch.ratelimit`);
* downloads stream into a partial file; a dropped connection is resumed with a byte-range request
  (``Range`` + ``If-Range``, so a file that changed on the server restarts from zero), and the
  partial file survives the process, so the next fetch resumes it too;
* long downloads show a rich progress bar on stderr;
* anything that cannot succeed (404, other 4xx, retries used up, offline) raises
  :class:`~pipeline.fetch.errors.FetchError` naming what was fetched, the URL and the problem.
"""

from __future__ import annotations

import email.utils
import os
import random
import time
from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any, Self
from urllib.parse import urlsplit

import requests
import urllib3

import robosaber
from pipeline.fetch.errors import FetchError
from pipeline.fetch.ratelimit import DEFAULT_RATE, RateLimiter

PROJECT_URL = "https://github.com/robosaber/robosaber"
#: Statuses worth another try: rate limited, or a server-side failure that may pass.
RETRY_STATUSES = frozenset({429, 500, 502, 503, 504})
CHUNK_BYTES = 1 << 16
#: Errors a body stream raises when the connection drops half-way.
_STREAM_ERRORS = (urllib3.exceptions.HTTPError, requests.exceptions.RequestException, OSError)


def user_agent() -> str:
    """``robosaber/<version> (+<project url>)``, as the services ask clients to identify."""
    return f"robosaber/{robosaber.__version__} (+{PROJECT_URL})"


@dataclass
class HttpSettings:
    """Timeouts (s), retries, backoff (s), rate limits (requests/s per host) and progress display."""

    connect_timeout_s: float = 10.0
    read_timeout_s: float = 60.0
    #: Extra attempts after the first, per request and per download.
    retries: int = 4
    #: First backoff pause; doubled per attempt up to ``backoff_max_s``.
    backoff_s: float = 1.0
    backoff_max_s: float = 60.0
    #: A server asking to wait longer than this is reported instead of waited for.
    max_retry_after_s: float = 600.0
    #: Host -> requests per second; None = the services' published limits.
    rates: Mapping[str, float] | None = None
    default_rate: float = DEFAULT_RATE
    progress: bool = True
    #: Downloads smaller than this get no progress bar.
    progress_min_bytes: int = 1 << 20
    user_agent: str = field(default_factory=user_agent)


@dataclass
class Download:
    """A finished download into a partial file: its size (bytes), the headers of every response
    on the way (redirects first, lower-case names), and the bytes it resumed from (0 = fresh)."""

    url: str
    size: int
    responses: list[dict[str, str]]
    resumed_from: int = 0

    def header(self, name: str) -> str | None:
        """The first response on the way (redirects included) that carries header ``name``."""
        name = name.lower()
        return next((h[name] for h in self.responses if name in h), None)


def retry_after(value: str | None, now: datetime | None = None) -> float | None:
    """Seconds a ``Retry-After`` header asks for (delta seconds or an HTTP date); None if absent."""
    if not value:
        return None
    try:
        return max(0.0, float(value))
    except ValueError:
        pass
    try:
        when = email.utils.parsedate_to_datetime(value)
    except (TypeError, ValueError):
        return None
    if when.tzinfo is None:
        when = when.replace(tzinfo=UTC)
    return max(0.0, (when - (now or datetime.now(UTC))).total_seconds())


def with_params(url: str, params: Mapping[str, Any] | None) -> str:
    """``url`` with its query parameters, as it is requested (for messages and cache keys)."""
    if not params:
        return url
    return requests.Request("GET", url, params={k: v for k, v in params.items() if v is not None}).prepare().url


def _connection_problem(exc: Exception, url: str) -> str:
    text = str(exc)
    host = urlsplit(url).netloc
    if "refused" in text.lower():
        return f"cannot connect to {host} (connection refused)"
    if "resolve" in text.lower() or "name or service not known" in text.lower() or "nodename" in text.lower():
        return f"cannot resolve {urlsplit(url).hostname}"
    return f"connection to {host} failed ({type(exc).__name__})"


class HttpClient:
    """One ``requests`` session with the project's retry, rate-limit and download rules."""

    def __init__(self, settings: HttpSettings | None = None, console: Any = None,
                 sleep: Callable[[float], None] = time.sleep) -> None:
        self.settings = settings or HttpSettings()
        self.limiter = RateLimiter(self.settings.rates, self.settings.default_rate, sleep=sleep)
        self.console = console
        self.session = requests.Session()
        self.session.headers["User-Agent"] = self.settings.user_agent
        #: Requests sent (every attempt counts), for summaries and tests.
        self.requests_sent = 0

    def close(self) -> None:
        self.session.close()

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _backoff(self, attempt: int) -> float:
        s = self.settings
        return min(s.backoff_max_s, s.backoff_s * 2**attempt) * random.uniform(0.5, 1.0)

    # ------------------------------------------------------------------ requests
    def request(self, url: str, *, what: str, params: Mapping[str, Any] | None = None,
                headers: Mapping[str, str] | None = None, stream: bool = False,
                accept: tuple[int, ...] = (200,)) -> requests.Response:
        """GET ``url`` until it answers a status in ``accept``; see the module docstring for retries."""
        s = self.settings
        full = with_params(url, params)
        host = urlsplit(full).hostname or ""
        attempts = s.retries + 1
        last = ""
        offline = False
        for attempt in range(attempts):
            self.limiter.wait(host)
            self.requests_sent += 1
            try:
                resp = self.session.get(full, headers=dict(headers or {}), stream=stream,
                                        timeout=(s.connect_timeout_s, s.read_timeout_s))
            except requests.exceptions.Timeout:
                last, offline = f"no answer within {s.read_timeout_s:g} s", False
            except requests.exceptions.ConnectionError as exc:
                last, offline = _connection_problem(exc, full), True
            except requests.exceptions.RequestException as exc:  # bad URL, bad scheme: no retry helps
                raise FetchError(f"{what}: cannot request {full}: {exc}") from None
            else:
                code = resp.status_code
                if code in accept:
                    return resp
                if code in RETRY_STATUSES:
                    wait = retry_after(resp.headers.get("Retry-After"))
                    resp.close()
                    last, offline = f"HTTP {code}", False
                    if wait is not None:
                        last += f" (Retry-After {wait:g} s)"
                        if wait > s.max_retry_after_s:
                            raise FetchError(f"{what}: {full} answered HTTP {code} and asks to wait {wait:g} s, "
                                             f"more than the {s.max_retry_after_s:g} s this fetch waits; try later")
                    if attempt + 1 < attempts:
                        self.limiter.defer(host, wait if wait is not None else self._backoff(attempt))
                    continue
                snippet = resp.text[:200].strip() if not stream else ""
                resp.close()
                if code == 404:
                    raise FetchError(f"{what}: not found (HTTP 404 from {full})")
                detail = f": {snippet}" if snippet else ""
                raise FetchError(f"{what}: HTTP {code} {resp.reason} from {full}{detail}")
            if attempt + 1 < attempts:
                self.limiter.defer(host, self._backoff(attempt))
        hint = "; are you offline, or is the URL wrong?" if offline else ""
        raise FetchError(f"{what}: {full}: {last} (gave up after {attempts} attempts){hint}")

    def get_json(self, url: str, *, what: str, params: Mapping[str, Any] | None = None) -> Any:
        """The parsed JSON body of a GET (retried as :meth:`request`)."""
        resp = self.request(url, what=what, params=params, headers={"Accept": "application/json"})
        try:
            return resp.json()
        except ValueError:
            kind = resp.headers.get("Content-Type", "no content type")
            raise FetchError(f"{what}: {resp.url} did not answer JSON ({kind})") from None

    # ------------------------------------------------------------------ downloads
    def download(self, url: str, part: Path, *, what: str, label: str | None = None) -> Download:
        """Stream ``url`` into the partial file ``part``, resuming it from its current size.

        Returns when ``part`` holds the whole body (as long as the server announced, when it did);
        the caller verifies and renames it. On failure ``part`` is kept for the next resume.
        """
        s = self.settings
        host = urlsplit(url).hostname or ""
        validator = part.with_name(part.name + ".validator")  # ETag / Last-Modified of part's bytes
        attempts = s.retries + 1
        last = ""
        for attempt in range(attempts):
            have = part.stat().st_size if part.exists() else 0
            headers = {"Accept-Encoding": "identity"}  # the bytes as stored, never re-encoded
            if have:
                headers["Range"] = f"bytes={have}-"
                if validator.exists():
                    headers["If-Range"] = validator.read_text()
            resp = self.request(url, what=what, headers=headers, stream=True, accept=(200, 206, 416))
            try:
                if resp.status_code == 416 or (resp.status_code == 206 and _range_start(resp) != have):
                    # the partial file is no prefix of what the server holds now: start over
                    _discard(part, validator)
                    last = f"HTTP {resp.status_code} for bytes {have}-"
                    continue
                start = have if resp.status_code == 206 else 0
                total = _total_size(resp, start)
                tag = resp.headers.get("ETag") or resp.headers.get("Last-Modified")
                if tag and not tag.startswith("W/"):
                    validator.write_text(tag)
                self._stream_body(resp, part, start, total, label or what)
            except _STREAM_ERRORS as exc:
                size = part.stat().st_size if part.exists() else 0
                last = f"connection dropped after {size} bytes ({type(exc).__name__})"
                if attempt + 1 < attempts:
                    self.limiter.defer(host, self._backoff(attempt))
                continue
            finally:
                resp.close()
            size = part.stat().st_size
            if total is not None and size < total:
                last = f"connection dropped after {size} of {total} bytes"
                if attempt + 1 < attempts:
                    self.limiter.defer(host, self._backoff(attempt))
                continue
            if total is not None and size > total:
                _discard(part, validator)
                raise FetchError(f"{what}: {url} sent {size} bytes, more than the {total} it announced")
            validator.unlink(missing_ok=True)
            hops = [*resp.history, resp]
            return Download(resp.url, size, [{k.lower(): v for k, v in r.headers.items()} for r in hops], start)
        kept = part.stat().st_size if part.exists() else 0
        raise FetchError(f"{what}: download of {url} failed {attempts} times ({last}); "
                         f"{kept} bytes are kept and the next fetch resumes from there")

    def _stream_body(self, resp: requests.Response, part: Path, start: int, total: int | None, label: str) -> None:
        show = self.settings.progress and (total is None or total - start >= self.settings.progress_min_bytes)
        with open(part, "ab" if start else "wb") as f, self._progress(label, total, start, show) as advance:
            for chunk in resp.raw.stream(CHUNK_BYTES, decode_content=False):
                try:
                    f.write(chunk)
                except OSError as exc:  # a full or read-only disk is no dropped connection: no retry
                    raise FetchError(f"{label}: cannot write {part}: {exc}") from None
                advance(len(chunk))
            f.flush()
            os.fsync(f.fileno())

    @contextmanager
    def _progress(self, label: str, total: int | None, start: int, show: bool) -> Iterator[Callable[[int], None]]:
        if not show:
            yield lambda n: None
            return
        from rich.console import Console
        from rich.progress import (
            BarColumn,
            DownloadColumn,
            Progress,
            TextColumn,
            TimeRemainingColumn,
            TransferSpeedColumn,
        )

        console = self.console or Console(stderr=True)
        columns = (TextColumn("{task.description}"), BarColumn(), DownloadColumn(), TransferSpeedColumn(),
                   TimeRemainingColumn())
        with Progress(*columns, console=console, transient=True) as progress:
            task = progress.add_task(label, total=total, completed=start)
            yield lambda n: progress.advance(task, n)


def _range_start(resp: requests.Response) -> int | None:
    """The first byte of a 206's ``Content-Range: bytes a-b/total``."""
    value = resp.headers.get("Content-Range", "")
    try:
        return int(value.split()[1].split("-")[0])
    except (IndexError, ValueError):
        return None


def _total_size(resp: requests.Response, start: int) -> int | None:
    """The whole file's size in bytes, from ``Content-Range`` or ``Content-Length`` (None if unknown)."""
    if resp.status_code == 206:
        total = resp.headers.get("Content-Range", "").rsplit("/", 1)[-1]
        if total.isdigit():
            return int(total)
    length = resp.headers.get("Content-Length")
    return start + int(length) if length and length.isdigit() else None


def _discard(*paths: Path) -> None:
    for p in paths:
        p.unlink(missing_ok=True)

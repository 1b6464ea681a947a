"""A local HTTP server on 127.0.0.1 standing in for BeatSaver, BeatLeader and the Hugging Face Hub.

Routes answer JSON or bytes with the real services' shapes (``fetch_samples/``); a route can first
fail a number of times (a status with headers, e.g. 429 + ``Retry-After``), drop the connection
half-way through a body, and serves byte ranges (``Range``/``If-Range``) like a CDN. Every request
is logged (path, query, headers) so tests can count what was downloaded.
"""

from __future__ import annotations

import json
import socket
import threading
import time
import zipfile
from dataclasses import dataclass, field
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from urllib.parse import urlsplit

import pytest

SAMPLES = Path(__file__).with_name("fetch_samples")


def sample(name: str, **values: object) -> object:
    """A recorded sample with its ``@NAME@`` placeholders filled in."""
    text = (SAMPLES / name).read_text()
    for k, v in values.items():
        text = text.replace(f"@{k}@", str(v))
    return json.loads(text)


def zip_folder(folder: Path, dest: Path) -> bytes:
    """Zip a map folder's files at the zip's root (as BeatSaver serves them); returns the bytes."""
    with zipfile.ZipFile(dest, "w", zipfile.ZIP_DEFLATED) as z:
        for f in sorted(folder.iterdir()):
            if f.is_file():
                z.write(f, f.name)
    return dest.read_bytes()


@dataclass
class Route:
    status: int = 200
    body: bytes = b""
    headers: dict[str, str] = field(default_factory=dict)
    content_type: str = "application/octet-stream"
    #: (status, headers) answered before the real response, one per request.
    failures: list[tuple[int, dict[str, str]]] = field(default_factory=list)
    #: Bytes of the body sent before the connection is dropped, one entry per request.
    drops: list[int] = field(default_factory=list)
    etag: str | None = None
    #: Seconds to wait before answering (for timeouts).
    delay_s: float = 0.0


@dataclass
class Hit:
    path: str
    query: str
    headers: dict[str, str]


class FakeServer:
    """The server and its routing table (``add_json``, ``add_file``, ``fail``, ``drop``)."""

    def __init__(self) -> None:
        self.routes: dict[str, Route] = {}
        self.hits: list[Hit] = []
        self._lock = threading.Lock()
        server = self

        class Handler(BaseHTTPRequestHandler):
            protocol_version = "HTTP/1.1"

            def log_message(self, *args: object) -> None:  # keep test output clean
                pass

            def do_GET(self) -> None:
                server._serve(self)

        self.httpd = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.httpd.daemon_threads = True
        self.thread = threading.Thread(target=self.httpd.serve_forever, kwargs={"poll_interval": 0.02}, daemon=True)
        self.thread.start()

    @property
    def base(self) -> str:
        return f"http://127.0.0.1:{self.httpd.server_address[1]}"

    def close(self) -> None:
        self.httpd.shutdown()
        self.httpd.server_close()

    # ------------------------------------------------------------------ routes
    def add_json(self, path: str, body: object, status: int = 200, headers: dict[str, str] | None = None) -> Route:
        r = Route(status, json.dumps(body).encode(), dict(headers or {}), "application/json")
        self.routes[path] = r
        return r

    def add_file(self, path: str, data: bytes, headers: dict[str, str] | None = None, etag: str | None = None) -> Route:
        r = Route(200, data, dict(headers or {}), etag=etag)
        self.routes[path] = r
        return r

    def redirect(self, path: str, to: str, headers: dict[str, str] | None = None) -> Route:
        """A 302 to ``to`` (as the Hub redirects LFS files to its CDN), with extra headers."""
        r = Route(302, b"", {"Location": to, **(headers or {})})
        self.routes[path] = r
        return r

    def fail(self, path: str, status: int, times: int = 1, headers: dict[str, str] | None = None) -> None:
        self.routes[path].failures.extend([(status, dict(headers or {}))] * times)

    def drop(self, path: str, after: int, times: int = 1) -> None:
        self.routes[path].drops.extend([after] * times)

    def count(self, path: str) -> int:
        return sum(1 for h in self.hits if h.path == path)

    # ------------------------------------------------------------------ serving
    def _serve(self, h: BaseHTTPRequestHandler) -> None:
        parts = urlsplit(h.path)
        with self._lock:
            self.hits.append(Hit(parts.path, parts.query, {k.lower(): v for k, v in h.headers.items()}))
            route = self.routes.get(f"{parts.path}?{parts.query}") or self.routes.get(parts.path)
            failure = route.failures.pop(0) if route and route.failures else None
            drop = route.drops.pop(0) if route and route.drops and failure is None else None
        if route is not None and route.delay_s:
            time.sleep(route.delay_s)
        if route is None:
            return self._send(h, 404, b'{"error": "not found"}', {"Content-Type": "application/json"})
        if failure is not None:
            status, headers = failure
            return self._send(h, status, b"{}", {"Content-Type": "application/json", **headers})
        body, status = route.body, route.status
        headers = {"Content-Type": route.content_type, "Accept-Ranges": "bytes", **route.headers}
        if route.etag:
            headers["ETag"] = route.etag
        rng = h.headers.get("Range")
        if_range = h.headers.get("If-Range")
        if rng and status == 200 and (if_range is None or if_range == route.etag):
            start = int(rng.split("=", 1)[1].split("-", 1)[0])
            if start >= len(body):
                return self._send(h, 416, b"", {"Content-Range": f"bytes */{len(body)}"})
            headers["Content-Range"] = f"bytes {start}-{len(body) - 1}/{len(body)}"
            body, status = body[start:], 206
        self._send(h, status, body, headers, drop)

    @staticmethod
    def _send(h: BaseHTTPRequestHandler, status: int, body: bytes, headers: dict[str, str], drop: int | None = None) -> None:
        try:
            FakeServer._write(h, status, body, headers, drop)
        except (BrokenPipeError, ConnectionResetError):  # the client gave up first (timeout tests)
            h.close_connection = True

    @staticmethod
    def _write(h: BaseHTTPRequestHandler, status: int, body: bytes, headers: dict[str, str], drop: int | None) -> None:
        h.send_response(status)
        for k, v in headers.items():
            h.send_header(k, v)
        h.send_header("Content-Length", str(len(body)))
        h.end_headers()
        if drop is None:
            h.wfile.write(body)
            return
        # announce the whole body, send part of it, then cut the connection
        h.wfile.write(body[:drop])
        h.wfile.flush()
        h.close_connection = True
        try:
            h.connection.shutdown(socket.SHUT_RDWR)
        except OSError:
            pass


@pytest.fixture
def fake_server():
    server = FakeServer()
    try:
        yield server
    finally:
        server.close()


def free_port() -> int:
    """A port nothing listens on (for the offline case)."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]

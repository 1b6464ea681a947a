"""Per-host request spacing, and pauses a server asks for (``Retry-After``).

Limits, in requests per second per host (the services publish them per client IP):

* ``api.beatleader.com`` / ``api.beatleader.xyz``: 50 requests per 10 s on every ``GET`` route
  (BeatLeader server, ``Startup.cs``: ``IpRateLimitOptions`` rule ``GET:/*``, period 10 s, limit 50),
  so 5 per second;
* ``api.beatsaver.com``: BeatSaver documents no number; its API asks scrapers to page
  ``/maps/latest`` rather than search, and 429s carry ``Retry-After``. 5 per second, the same as
  BeatLeader's, is an assumption;
* ``huggingface.co``: no number published for anonymous ``resolve`` downloads; 2 per second;
* any other host (CDNs, mirrors, test servers): :data:`DEFAULT_RATE`.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Mapping

#: Requests per second by host name (see module docstring for the sources).
SERVICE_RATES: dict[str, float] = {
    "api.beatleader.com": 5.0,
    "api.beatleader.xyz": 5.0,
    "api.beatsaver.com": 5.0,
    "huggingface.co": 2.0,
}
DEFAULT_RATE = 10.0


class RateLimiter:
    """Keeps requests to each host at least ``1 / rate`` seconds apart, and holds a host back for
    as long as it asked (:meth:`defer`, from a 429's or 503's ``Retry-After``)."""

    def __init__(
        self,
        rates: Mapping[str, float] | None = None,
        default_rate: float = DEFAULT_RATE,
        clock: Callable[[], float] = time.monotonic,
        sleep: Callable[[float], None] = time.sleep,
    ) -> None:
        self.rates = dict(SERVICE_RATES if rates is None else rates)
        self.default_rate = default_rate
        self._clock = clock
        self._sleep = sleep
        self._next: dict[str, float] = {}  # host -> earliest time (clock s) of its next request
        self._lock = threading.Lock()

    def interval(self, host: str) -> float:
        """Seconds between two requests to ``host`` (0 = unlimited)."""
        rate = self.rates.get(host, self.default_rate)
        return 1.0 / rate if rate and rate > 0 else 0.0

    def wait(self, host: str) -> float:
        """Sleep until ``host`` may get its next request, then book the slot; returns seconds slept."""
        with self._lock:
            now = self._clock()
            start = max(now, self._next.get(host, now))
            self._next[host] = start + self.interval(host)
        delay = start - now
        if delay > 0:
            self._sleep(delay)
        return max(delay, 0.0)

    def defer(self, host: str, seconds: float) -> None:
        """No request to ``host`` for ``seconds`` from now (a server-requested pause or a backoff)."""
        with self._lock:
            until = self._clock() + max(seconds, 0.0)
            self._next[host] = max(self._next.get(host, 0.0), until)

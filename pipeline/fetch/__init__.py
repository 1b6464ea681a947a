"""``robosaber fetch``: real inputs from BeatSaver, BeatLeader and BOXRR-23 into the lake's inbox.

One module per job:

* :mod:`pipeline.fetch.http`: the HTTP client every source uses (User-Agent naming the project,
  timeouts, retries with exponential backoff on 429/5xx and dropped connections, ``Retry-After``,
  resumable byte-range downloads, progress bars);
* :mod:`pipeline.fetch.ratelimit`: per-host request spacing at each service's published limit;
* :mod:`pipeline.fetch.cache`: the download cache (a re-fetch downloads nothing);
* :mod:`pipeline.fetch.session`: one fetch command's state: client, cache, inbox placement (atomic,
  exactly as ``robosaber add``) and the provenance rows;
* :mod:`pipeline.fetch.provenance`: the ``inputs`` table (source, URL, time, checksum);
* :mod:`pipeline.fetch.beatsaver`, :mod:`pipeline.fetch.beatleader`, :mod:`pipeline.fetch.boxrr`:
  the three sources.

Fetching only fills the inbox; ``robosaber run`` ingests what it finds there, as after ``add``.
"""

from pipeline.fetch.errors import FetchError

__all__ = ["FetchError"]

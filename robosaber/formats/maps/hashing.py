"""BeatSaver version hash of a map (docs/map-formats.md section 13).

Info v2: upper-case hex SHA-1 of the raw bytes of Info.dat followed by every difficulty file in Info
order (sets in order, beatmaps in order). Info v4 (provisional, SongCore's rule, not yet checked
against a real v4 upload): Info.dat, then the audio-data file, then per difficulty its beatmap file
and its lightshow file (a shared lightshow is hashed again each time it is referenced).
"""

from __future__ import annotations

import hashlib
import re
from typing import Iterable

_HEX40 = re.compile(r"[0-9A-Fa-f]{40}")


def beatsaver_hash(parts: Iterable[bytes]) -> str:
    """Upper-case SHA-1 of the concatenated file bytes, in the order given."""
    h = hashlib.sha1()
    for p in parts:
        h.update(p)
    return h.hexdigest().upper()


def normalise_hash(value: str) -> str | None:
    """The 40-hex BeatSaver hash at the start of a replay's hash field, upper case (or None).

    BSOR stores local levels with a suffix (``8D0EDFBE..._1677a (BrightKnight - Bang!)``); the
    BeatSaver API returns lower case.
    """
    m = _HEX40.match(value.strip()) if isinstance(value, str) else None
    return m.group(0).upper() if m else None

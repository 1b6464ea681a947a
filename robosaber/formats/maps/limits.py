"""Bounds on implausible map values, and the memory budget of reading a difficulty file.

Beat Saber itself documents no limits, so the bounds start from what BeatSaver, where public maps
come from, enforces at upload (``beatmaps-io/beatsaver-common-mp``: Info BPM between 10 and 1000,
``infoSchema2.kt`` / ``infoSchema4.kt``; every object within the song's audio length,
``mapValidation*.kt``) and are widened so that no playable map, however unusual, is refused:

* Info BPM: refused outside :data:`BPM_RANGE` (1-10,000, ten times BeatSaver's range on each
  side), a warning outside :data:`BEATSAVER_BPM_RANGE`. A BPM of 1e-300 or 1e300 is refused.
* BPM changes (v2 type-100 events, v3 ``bpmEvents``): refused outside :data:`BPM_EVENT_RANGE`
  (gimmick maps do use extreme tempo changes, so this range is wider still).
* Song length: every object, the Info v4 ``songDuration`` and the map's duration must lie within
  :data:`MAX_SONG_S` (24 hours; the longest maps on BeatSaver run a few hours). An object at
  2.4e304 s is refused, naming the file and the value.
* Objects: a difficulty may hold at most :data:`MAX_OBJECTS` notes, bombs, walls, arcs and chains
  (the densest human-played charts hold tens of thousands).
* Memory: before a difficulty file is parsed, its JSON objects are counted from the raw bytes (a
  fast ``{`` count, :func:`check_json_budget`); a file with more than :data:`MAX_JSON_OBJECTS`
  (lighting included) is refused before any Python object is built. ``json.loads`` costs about
  400 bytes per small JSON object, so the budget keeps one difficulty's parse below about 1 GB
  (the 8.6 MB zip of 3.27 million objects that took 1.3 GB is refused up front). The file-size caps
  of ``robosaber.formats.maps.archive`` bound the raw bytes.
"""

from __future__ import annotations

from robosaber.errors import InputError

BPM_RANGE = (1.0, 10_000.0)
BEATSAVER_BPM_RANGE = (10.0, 1000.0)
BPM_EVENT_RANGE = (0.01, 1_000_000.0)
#: Longest song (s) any object may sit at: 24 hours.
MAX_SONG_S = 24 * 3600.0
#: Notes, bombs, walls, arcs and chains of one difficulty, as written.
MAX_OBJECTS = 500_000
#: JSON objects (``{``) of one difficulty file, lighting included, counted before parsing.
MAX_JSON_OBJECTS = 2_500_000


def check_info_bpm(bpm: float, source: str, where: str) -> list[str]:
    """Refuse an Info BPM outside :data:`BPM_RANGE`; a warning outside BeatSaver's range."""
    lo, hi = BPM_RANGE
    if not lo <= bpm <= hi:
        raise InputError(source, f"{where}: BPM {bpm:g} is outside {lo:g}-{hi:g} (no playable map has it; BeatSaver allows 10-1000)")
    blo, bhi = BEATSAVER_BPM_RANGE
    if not blo <= bpm <= bhi:
        return [f"{source}: {where}: BPM {bpm:g} is outside BeatSaver's {blo:g}-{bhi:g}"]
    return []


def check_bpm_events(events: list[tuple[float, float]], source: str) -> None:
    """Refuse a BPM change outside :data:`BPM_EVENT_RANGE` (naming the event)."""
    lo, hi = BPM_EVENT_RANGE
    for k, (beat, bpm) in enumerate(events):
        if not lo <= bpm <= hi:
            raise InputError(source, f"BPM event {k} at beat {beat:g} sets BPM {bpm:g}, outside {lo:g}-{hi:g}")


def check_song_time(seconds: float, source: str, what: str) -> None:
    """Refuse a song time beyond :data:`MAX_SONG_S` (in either direction)."""
    if abs(seconds) > MAX_SONG_S:
        raise InputError(source, f"{what} at {seconds:.6g} s is beyond {MAX_SONG_S:g} s (24 h): tempo or beat data out of range")


def check_object_count(n: int, source: str) -> None:
    """Refuse a difficulty with more than :data:`MAX_OBJECTS` gameplay objects."""
    if n > MAX_OBJECTS:
        raise InputError(source, f"difficulty holds {n} notes, bombs, walls, arcs and chains (more than {MAX_OBJECTS})")


def check_json_budget(data: bytes, source: str, max_objects: int | None = None) -> None:
    """Refuse, before parsing, a file whose JSON objects would not fit the memory budget
    (``max_objects``, default :data:`MAX_JSON_OBJECTS`)."""
    max_objects = MAX_JSON_OBJECTS if max_objects is None else max_objects
    n = data.count(b"{")
    if n > max_objects:
        raise InputError(
            source,
            f"file holds about {n} JSON objects (more than {max_objects}); refused before parsing to keep memory "
            f"bounded (about 400 bytes per parsed object)",
        )

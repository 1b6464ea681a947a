"""BeatLeader Open Replay (BSOR v1) reader and writer (docs/replay-formats.md section 3).

Layout: little-endian, no padding; int32 magic ``0x442D3D69``, u8 version 1, then tagged sections
0 Info, 1 Frames, 2 Note events, 3 Walls, 4 Heights, 5 Pauses (all required, in that order), then
6 Saber offsets and 7 Custom data (each optional, in any order). Ints are **signed**.

Frames and cut details are in the Unity frame (left-handed, +x right, +y up, +z forward, metres,
quaternions ``(x, y, z, w)``), times in seconds of song time.

Quirks handled (all recorded in ``Recording.qc_flags``):

* String lengths: BeatLeader's C# PC writer stores ``string.Length`` (UTF-16 code units) but writes
  UTF-8 bytes, so the prefix is too short for non-ASCII text; the C++ Quest mod stores the byte
  count (seen in a real Quest replay with an emoji in the player name). For a non-ASCII string the
  reader considers both readings and keeps the one after which the next field is plausible (a
  string length in ``[0, 1000]``), trying the C# reading first. The writer picks the convention by
  platform so real files round-trip byte for byte.
* Quest mod 0.5.x ``saberSpeed`` written as int bits: repaired and flagged per row
  (:func:`~robosaber.formats.recording.repair_saber_speed`); the writer restores the stored value.
* Quest bad-cut blocks are garbage (platform ``oculus``, or flag bytes other than 0/1): flagged per
  row, cut details set to NaN, raw 72 bytes kept for the writer.
* Unknown bytes after the last known section: flagged (``bsor_trailing_bytes``), not an error.
* A file that ends after the note events (inside walls, heights, pauses, saber offsets or custom
  data): what was read is kept and flagged ``bsor_truncated:<section>``; the frames and notes are
  whole, so the recording plays and scores. A file cut inside the info, frames or notes is an error.
"""

from __future__ import annotations

import struct
from typing import Optional

import numpy as np

from robosaber.errors import InputError
from robosaber.formats.recording import (
    corrupt_saber_speed,
    normalise_difficulty,
    normalise_hash,
    parse_modifiers,
    recording_id_from_name,
    repair_saber_speed,
    split_versions,
)
from robosaber.game.recording import (
    EVENT_BAD,
    EVENT_GOOD,
    FLAG_BAD_TIMESTAMP,
    FLAG_GARBAGE_BAD_CUTS,
    FLAG_SABER_SPEED_REPAIRED,
    FLAG_STRING_LENGTH_QUIRK,
    FLAG_TRAILING_BYTES,
    FLAG_TRUNCATED,
    Heights,
    NoteEvents,
    Pauses,
    Recording,
    WallHits,
)

MAGIC = 0x442D3D69
VERSION = 1
CUT_BLOCK_BYTES = 72
_MAX_STRING = 1 << 20
_PLAUSIBLE_NEXT_LENGTH = 1000

FRAME_DTYPE = np.dtype([("t", "<f4"), ("fps", "<i4"), ("pose", "<f4", (21,))])
WALL_DTYPE = np.dtype([("wall_id", "<i4"), ("energy", "<f4"), ("time", "<f4"), ("spawn_time", "<f4")])
HEIGHT_DTYPE = np.dtype([("height", "<f4"), ("time", "<f4")])
PAUSE_DTYPE = np.dtype([("duration", "<i8"), ("time", "<f4")])
_NOTE_HEAD = struct.Struct("<iffi")
_CUT = struct.Struct("<4B4fi12f")


class _Reader:
    """A cursor over the file bytes that raises :class:`InputError` with the offset on overrun."""

    def __init__(self, data: bytes, source: str) -> None:
        self.data = data
        self.source = source
        self.pos = 0
        self.quirk = False
        #: bytes after the last known section (flagged, not an error)
        self.trailing = 0

    def fail(self, problem: str, offset: Optional[int] = None) -> InputError:
        at = self.pos if offset is None else offset
        return InputError(self.source, f"{problem} at byte offset {at}")

    def need(self, n: int, what: str) -> None:
        if n < 0 or self.pos + n > len(self.data):
            raise self.fail(f"truncated file: {what} needs {n} bytes, {len(self.data) - self.pos} left")

    def unpack(self, st: struct.Struct, what: str) -> tuple:
        self.need(st.size, what)
        out = st.unpack_from(self.data, self.pos)
        self.pos += st.size
        return out

    def u8(self, what: str) -> int:
        self.need(1, what)
        self.pos += 1
        return self.data[self.pos - 1]

    def i32(self, what: str) -> int:
        return self.unpack(_I32, what)[0]

    def f32(self, what: str) -> float:
        return self.unpack(_F32, what)[0]

    def array(self, dtype: np.dtype, count: int, what: str) -> np.ndarray:
        if count < 0:
            raise self.fail(f"negative {what} count {count}")
        self.need(dtype.itemsize * count, f"{count} {what}")
        out = np.frombuffer(self.data, dtype=dtype, count=count, offset=self.pos).copy()
        self.pos += dtype.itemsize * count
        return out

    def _peek_i32(self, at: int) -> Optional[int]:
        if at < 0 or at + 4 > len(self.data):
            return None
        return _I32.unpack_from(self.data, at)[0]

    def _plausible(self, end: int, skip: int) -> bool:
        """Whether a string length prefix plausibly starts at ``end + skip``."""
        if skip < 0:  # no check possible after this field
            return True
        n = self._peek_i32(end + skip)
        return n is not None and 0 <= n <= _PLAUSIBLE_NEXT_LENGTH

    def string(self, what: str, next_string_after: int = 0) -> str:
        """A length-prefixed UTF-8 string; ``next_string_after``: bytes between this string and the
        next string's length prefix (0 for a string field, 4 after an int, -1: no check)."""
        start = self.pos
        n = self.i32(f"{what} length")
        if n < 0 or n > _MAX_STRING:
            raise self.fail(f"bad {what} string length {n}", start)
        self.need(n, what)
        body = self.data[self.pos : self.pos + n]
        if body.isascii():
            self.pos += n
            return body.decode("ascii")
        by_units = _utf8_bytes_for_utf16_units(self.data, self.pos, n)
        candidates = []
        if by_units is not None and by_units != n:
            candidates.append(by_units)  # the C# writer's reading first
        candidates.append(n)
        for length in candidates:
            raw = self.data[self.pos : self.pos + length]
            try:
                text = raw.decode("utf-8")
            except UnicodeDecodeError:
                continue
            if self._plausible(self.pos + length, next_string_after):
                if length != n:
                    self.quirk = True
                self.pos += length
                return text
        raise self.fail(f"undecodable {what} string (length prefix {n})", start)


_I32 = struct.Struct("<i")
_F32 = struct.Struct("<f")


def _utf8_bytes_for_utf16_units(data: bytes, pos: int, units: int) -> Optional[int]:
    """Byte count of the UTF-8 text at ``pos`` that holds ``units`` UTF-16 code units, or None."""
    i, seen, end = pos, 0, len(data)
    while seen < units:
        if i >= end:
            return None
        b = data[i]
        if b < 0x80:
            step, u = 1, 1
        elif 0xC2 <= b <= 0xDF:
            step, u = 2, 1
        elif 0xE0 <= b <= 0xEF:
            step, u = 3, 1
        elif 0xF0 <= b <= 0xF4:
            step, u = 4, 2
        else:
            return None
        i += step
        seen += u
    return i - pos if i <= end else None


_INFO_FIELDS = (
    "mod_version", "game_version", "timestamp", "player_id", "player_name", "platform",
    "tracking_system", "hmd", "controller", "hash", "song_name", "mapper", "difficulty",
)  # fmt: skip


def _expect_tag(r: _Reader, tag: int) -> None:
    at = r.pos
    got = r.u8(f"section tag {tag}")
    if got != tag:
        raise r.fail(f"wrong section tag {got}, expected {tag}", at)


def _read_notes(r: _Reader, platform: str) -> NoteEvents:
    count = r.i32("note event count")
    if count < 0 or count * _NOTE_HEAD.size > len(r.data) - r.pos:
        raise r.fail(f"bad note event count {count}")
    ev = NoteEvents.empty(count)
    quest = platform == "oculus"
    head, cut = _NOTE_HEAD, _CUT
    data = r.data
    for i in range(count):
        note_id, ev_time, spawn, etype = r.unpack(head, "note event")
        if not 0 <= etype <= 3:
            raise r.fail(f"bad note event type {etype} in event {i}", r.pos - 4)
        ev.note_id[i], ev.event_time[i], ev.spawn_time[i], ev.event_type[i] = note_id, ev_time, spawn, etype
        if etype not in (EVENT_GOOD, EVENT_BAD):
            continue
        block_at = r.pos
        c = r.unpack(cut, "cut block")
        if etype == EVENT_BAD and (quest or max(c[0:4]) > 1):
            ev.garbage[i] = True
            ev.raw_blocks[i] = bytes(data[block_at : block_at + CUT_BLOCK_BYTES])
            continue
        ev.speed_ok[i], ev.direction_ok[i], ev.saber_type_ok[i], ev.was_cut_too_soon[i] = c[0:4]
        ev.saber_speed[i] = c[4]
        ev.saber_dir[i] = c[5:8]
        ev.saber_type[i] = c[8]
        ev.time_deviation[i], ev.cut_dir_deviation[i] = c[9], c[10]
        ev.cut_point[i] = c[11:14]
        ev.cut_normal[i] = c[14:17]
        ev.cut_distance_to_center[i], ev.cut_angle[i] = c[17], c[18]
        ev.before_cut_rating[i], ev.after_cut_rating[i] = c[19], c[20]
    cut_rows = np.isin(ev.event_type, (EVENT_GOOD, EVENT_BAD)) & ~ev.garbage
    ev.saber_speed, ev.saber_speed_repaired = repair_saber_speed(ev.saber_speed, cut_rows)
    return ev


def read_bsor(data: bytes, source: str = "<bytes>", recording_id: Optional[str] = None) -> Recording:
    """Parse a BSOR v1 file into a :class:`Recording` (raw frames, every section kept).

    ``recording_id`` defaults to the file name without extension. Raises :class:`InputError` on bad
    magic, truncation, a wrong section tag or an impossible count, naming the byte offset.
    """
    data = bytes(data)
    r = _Reader(data, source)
    if len(data) < 5:
        raise r.fail("truncated file: shorter than the 5-byte header")
    if r.i32("magic") & 0xFFFFFFFF != MAGIC:
        raise r.fail("bad magic, not a BSOR file", 0)
    version = r.u8("version")
    if version != VERSION:
        raise r.fail(f"unsupported BSOR version {version}", 4)
    _expect_tag(r, 0)
    info: dict[str, str] = {}
    for name in _INFO_FIELDS:
        info[name] = r.string(name, next_string_after=4 if name == "difficulty" else 0)
    score = r.i32("score")
    mode = r.string("mode")
    environment = r.string("environment")
    modifiers = r.string("modifiers", next_string_after=-1)
    jump_distance, left, height, start_time, fail_time, speed = r.unpack(
        struct.Struct("<fBffff"), "info floats"
    )
    flags: list[str] = []

    _expect_tag(r, 1)
    frames_raw = r.array(FRAME_DTYPE, r.i32("frame count"), "frames")
    frames = np.empty((len(frames_raw), 22), np.float32)
    frames[:, 0] = frames_raw["t"]
    frames[:, 1:] = frames_raw["pose"]

    _expect_tag(r, 2)
    notes = _read_notes(r, info["platform"])
    walls, heights, pauses, offsets, custom, cut = _read_tail(r)
    if cut:
        flags.append(f"{FLAG_TRUNCATED}:{cut}")
    if r.trailing:
        flags.append(f"{FLAG_TRAILING_BYTES}:{r.trailing}")

    if r.quirk:
        flags.append(FLAG_STRING_LENGTH_QUIRK)
    if notes.saber_speed_repaired.any():
        flags.append(FLAG_SABER_SPEED_REPAIRED)
    if notes.garbage.any():
        flags.append(FLAG_GARBAGE_BAD_CUTS)
    timestamp: Optional[int] = None
    try:
        timestamp = int(info["timestamp"])
    except ValueError:
        flags.append(FLAG_BAD_TIMESTAMP)
    difficulty, rank = normalise_difficulty(info["difficulty"])
    return Recording(
        recording_id=recording_id or recording_id_from_name(source),
        user_id=info["player_id"],
        source="bsor",
        frames=frames,
        notes=notes,
        app_version=info["game_version"],
        game_version=split_versions(info["game_version"]),
        mod_version=info["mod_version"],
        platform=info["platform"],
        tracking_system=info["tracking_system"],
        headset=info["hmd"],
        controller=info["controller"],
        player_name=info["player_name"],
        environment=environment,
        song_hash=info["hash"],
        map_hash=normalise_hash(info["hash"]),
        song_name=info["song_name"],
        mapper=info["mapper"],
        difficulty=difficulty,
        difficulty_rank=rank,
        mode=mode or "Standard",
        modifiers=parse_modifiers(modifiers),
        left_handed=bool(left),
        height=float(height),
        stored_score=int(score),
        jump_distance=float(jump_distance),
        start_time=float(start_time),
        fail_time=float(fail_time),
        speed=float(speed),
        timestamp=timestamp,
        frame_fps=frames_raw["fps"].astype(np.int32),
        walls=WallHits(walls["wall_id"], walls["energy"], walls["time"], walls["spawn_time"]),
        heights=Heights(heights["height"], heights["time"]),
        pauses=Pauses(pauses["duration"], pauses["time"]),
        saber_offsets=offsets,
        custom_data=custom,
        qc_flags=flags,
    )


class _Truncated(Exception):
    """The file ends inside an optional section (after the note events)."""

    def __init__(self, section: str) -> None:
        super().__init__(section)
        self.section = section


def _tail_array(r: _Reader, tag: int, dtype: np.dtype, what: str) -> np.ndarray:
    """A required-by-spec but non-essential section (walls, heights, pauses): its tag, count and
    items; a file that ends inside it raises :class:`_Truncated` after keeping nothing of it."""
    if r.pos >= len(r.data):
        raise _Truncated(what)
    _expect_tag(r, tag)
    if r.pos + 4 > len(r.data):
        raise _Truncated(what)
    count = r.i32(f"{what} count")
    if count < 0:
        raise r.fail(f"negative {what} count {count}")
    if r.pos + dtype.itemsize * count > len(r.data):
        raise _Truncated(what)
    return r.array(dtype, count, what)


def _read_tail(r: _Reader) -> tuple:
    """Sections 3-7 (walls, heights, pauses, then the optional saber offsets and custom data).

    Returns ``(walls, heights, pauses, offsets, custom, truncated_section)``. The frames and notes
    before them are what playing back and scoring need, so a file cut short in this tail keeps
    everything read before the cut (``truncated_section`` names where the file ends; later sections
    are empty) instead of being rejected; a wrong tag or an impossible count is still an error.
    Unknown bytes after the last known section are counted in ``r.trailing``.
    """
    empty = {"walls": np.zeros(0, WALL_DTYPE), "heights": np.zeros(0, HEIGHT_DTYPE), "pauses": np.zeros(0, PAUSE_DTYPE)}
    got = dict(empty)
    offsets: Optional[np.ndarray] = None
    custom: dict[str, bytes] = {}
    try:
        for tag, (name, dtype) in ((3, ("walls", WALL_DTYPE)), (4, ("heights", HEIGHT_DTYPE)), (5, ("pauses", PAUSE_DTYPE))):
            got[name] = _tail_array(r, tag, dtype, name)
        seen: set[int] = set()
        data = r.data
        while r.pos < len(data):
            at = r.pos
            tag = data[at]
            if tag not in (6, 7) or tag in seen:
                r.trailing = len(data) - at
                break
            seen.add(tag)
            r.pos += 1
            if tag == 6:
                if r.pos + 56 > len(data):
                    raise _Truncated("saber offsets")
                offsets = r.array(np.dtype("<f4"), 14, "saber offsets").reshape(2, 7)
            else:
                custom = _read_custom(r)
    except _Truncated as cut:
        return got["walls"], got["heights"], got["pauses"], offsets, custom, cut.section
    return got["walls"], got["heights"], got["pauses"], offsets, custom, ""


def _read_custom(r: _Reader) -> dict[str, bytes]:
    """Section 7: ``count`` x (key string, int32 length, bytes); a cut inside it keeps the entries
    read whole before it."""
    data = r.data
    out: dict[str, bytes] = {}
    if r.pos + 4 > len(data):
        raise _Truncated("custom data")
    n = r.i32("custom data count")
    if n < 0:
        raise r.fail(f"bad custom data count {n}")
    for _ in range(n):
        try:
            key = r.string("custom data key", next_string_after=-1)
            length = r.i32("custom data length")
        except InputError:
            raise _Truncated("custom data") from None
        if length < 0:
            raise r.fail(f"negative custom data length {length}")
        if r.pos + length > len(data):
            raise _Truncated("custom data")
        out[key] = bytes(data[r.pos : r.pos + length])
        r.pos += length
    return out


def _put_string(out: bytearray, text: str, utf16_lengths: bool) -> None:
    raw = text.encode("utf-8")
    out += _I32.pack(len(text.encode("utf-16-le")) // 2 if utf16_lengths else len(raw))
    out += raw


def write_bsor(rec: Recording, string_lengths: Optional[str] = None) -> bytes:
    """Serialise a :class:`Recording` as BSOR v1 (sections 0-5, then 6 and 7 when present).

    A recording read from a BSOR file is written back byte for byte. ``string_lengths``: ``"utf16"``
    writes UTF-16 code-unit counts as BeatLeader's C# PC plugin does, ``"utf8"`` byte counts as the
    C++ Quest mod does; the default picks by platform (``oculus`` -> utf8). Per-frame fps default to 0
    when unknown, a missing stored score and jump distance as 0; misses and bombs carry no cut block;
    garbage blocks are written from their raw bytes (zeros when unknown).
    """
    if string_lengths is None:
        string_lengths = "utf8" if rec.platform == "oculus" else "utf16"
    if string_lengths not in ("utf8", "utf16"):
        raise ValueError(f"string_lengths must be 'utf8' or 'utf16', got {string_lengths!r}")
    utf16 = string_lengths == "utf16"
    out = bytearray(_I32.pack(np.int32(np.uint32(MAGIC).view(np.int32))))
    out += bytes([VERSION, 0])
    timestamp = "" if rec.timestamp is None else str(int(rec.timestamp))
    for text in (
        rec.mod_version, rec.app_version, timestamp, rec.user_id, rec.player_name, rec.platform,
        rec.tracking_system, rec.headset, rec.controller, rec.song_hash or rec.map_hash, rec.song_name,
        rec.mapper, rec.difficulty,
    ):  # fmt: skip
        _put_string(out, text, utf16)
    out += _I32.pack(int(rec.stored_score or 0))
    for text in (rec.mode, rec.environment, ",".join(rec.modifiers)):
        _put_string(out, text, utf16)
    out += struct.pack(
        "<fBffff",
        rec.jump_distance or 0.0,
        1 if rec.left_handed else 0,
        rec.height,
        rec.start_time,
        rec.fail_time,
        rec.speed,
    )

    frames = np.zeros(rec.frame_count, FRAME_DTYPE)
    frames["t"] = rec.frames[:, 0]
    frames["pose"] = rec.frames[:, 1:]
    if rec.frame_fps is not None:
        frames["fps"] = rec.frame_fps
    out += b"\x01" + _I32.pack(len(frames)) + frames.tobytes()

    out += b"\x02"
    _put_notes(out, rec.notes)

    walls = np.zeros(len(rec.walls), WALL_DTYPE)
    for name in WALL_DTYPE.names:
        walls[name] = getattr(rec.walls, name)
    out += b"\x03" + _I32.pack(len(walls)) + walls.tobytes()
    heights = np.zeros(len(rec.heights), HEIGHT_DTYPE)
    heights["height"], heights["time"] = rec.heights.height, rec.heights.time
    out += b"\x04" + _I32.pack(len(heights)) + heights.tobytes()
    pauses = np.zeros(len(rec.pauses), PAUSE_DTYPE)
    pauses["duration"], pauses["time"] = rec.pauses.duration, rec.pauses.time
    out += b"\x05" + _I32.pack(len(pauses)) + pauses.tobytes()

    if rec.saber_offsets is not None:
        out += b"\x06" + np.asarray(rec.saber_offsets, "<f4").reshape(14).tobytes()
    if rec.custom_data:
        out += b"\x07" + _I32.pack(len(rec.custom_data))
        for key, value in rec.custom_data.items():
            _put_string(out, key, utf16)
            out += _I32.pack(len(value)) + bytes(value)
    return bytes(out)


def _put_notes(out: bytearray, ev: NoteEvents) -> None:
    out += _I32.pack(len(ev))
    speed = corrupt_saber_speed(ev.saber_speed, ev.saber_speed_repaired)
    for i in range(len(ev)):
        etype = int(ev.event_type[i])
        out += _NOTE_HEAD.pack(int(ev.note_id[i]), ev.event_time[i], ev.spawn_time[i], etype)
        if etype not in (EVENT_GOOD, EVENT_BAD):
            continue
        if ev.garbage[i]:
            out += ev.raw_blocks.get(i, bytes(CUT_BLOCK_BYTES))
            continue
        out += _CUT.pack(
            bool(ev.speed_ok[i]), bool(ev.direction_ok[i]), bool(ev.saber_type_ok[i]),
            bool(ev.was_cut_too_soon[i]), speed[i], *ev.saber_dir[i], int(ev.saber_type[i]),
            ev.time_deviation[i], ev.cut_dir_deviation[i], *ev.cut_point[i], *ev.cut_normal[i],
            ev.cut_distance_to_center[i], ev.cut_angle[i], ev.before_cut_rating[i],
            ev.after_cut_rating[i],
        )  # fmt: skip

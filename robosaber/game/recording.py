"""The common in-memory model of one Beat Saber play recording, whatever file it came from.

Both readers (:mod:`robosaber.formats.bsor`, :mod:`robosaber.formats.xror`) produce a
:class:`Recording`; both writers consume one. Everything is kept as the file stores it, so a read ->
write cycle reproduces the file (docs/replay-formats.md, sections 1 and 3):

* ``frames`` are the *raw* frames, ``(N, 22)`` float32
  ``[t, head xyz qxyzw, left xyz qxyzw, right xyz qxyzw]`` in the **Unity** frame (left-handed,
  +x right, +y up, +z forward, metres; quaternions ``(x, y, z, w)``), ``t`` in seconds of song time.
  The t = 0 placeholder rows and repeated timestamps are still there; :mod:`robosaber.motion` drops
  them when it builds a uniformly sampled :class:`~robosaber.motion.types.Motion3p`.
* Note events are column arrays (:class:`NoteEvents`) in the file's order (BSOR note order, which is
  event-time order).

Normalised metadata (``map_hash``, ``difficulty`` + ``difficulty_rank``, ``modifiers`` list,
``left_handed``) follows docs/replay-formats.md section 1.3; the raw hash string is kept in ``song_hash``.

Data-quality notes found while reading go to ``qc_flags`` (see the ``FLAG_*`` constants); they never
hide data: repaired values keep a per-row flag and the writers restore the original bytes.

This module holds only the types: reading files is :mod:`robosaber.formats.recording`, so the
lower rooms (``game``, ``motion``) can use recordings without importing the readers.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Optional

import numpy as np

BEAT_SABER_APP_ID = "620980"
EVENT_GOOD, EVENT_BAD, EVENT_MISS, EVENT_BOMB = 0, 1, 2, 3
EVENT_NAMES = {EVENT_GOOD: "good", EVENT_BAD: "bad", EVENT_MISS: "miss", EVENT_BOMB: "bomb"}
FRAME_COLUMNS = (
    "t",
    "hx", "hy", "hz", "hqx", "hqy", "hqz", "hqw",
    "lx", "ly", "lz", "lqx", "lqy", "lqz", "lqw",
    "rx", "ry", "rz", "rqx", "rqy", "rqz", "rqw",
)  # fmt: skip

# Reader qc flags (soft: the data is usable, something was unusual or repaired).
FLAG_SABER_SPEED_REPAIRED = "saber_speed_repaired"
FLAG_GARBAGE_BAD_CUTS = "garbage_bad_cut_blocks"
FLAG_STRING_LENGTH_QUIRK = "bsor_string_length_quirk"
FLAG_TRAILING_BYTES = "bsor_trailing_bytes"
FLAG_RUNTIME_API_SWAPPED = "xror_runtime_api_swapped"
FLAG_FPZIP_FALLBACK_ROWS = "xror_fpzip_fallback_rows"
FLAG_NO_STORED_SCORE = "no_stored_score"
FLAG_BAD_TIMESTAMP = "bad_timestamp"
#: ``bsor_truncated:<section>``: the file ends inside a section after the note events; what was
#: read before is kept (frames and notes are whole), the rest of the file is missing.
FLAG_TRUNCATED = "bsor_truncated"

def _f32(n: int, fill: float = np.nan, width: int = 0) -> np.ndarray:
    shape = (n, width) if width else (n,)
    return np.full(shape, fill, dtype=np.float32)


@dataclass
class NoteEvents:
    """Note events as columns (one row per event, file order).

    Times in seconds of song time: ``event_time`` when it happened, ``spawn_time`` the note's scheduled
    time. ``event_type``: 0 good cut, 1 bad cut, 2 miss, 3 bomb hit. Cut details (Unity frame, metres,
    m/s, degrees) exist for good and bad cuts; misses, bombs and garbage blocks hold NaN, ``False``
    and ``saber_type = -1``. ``saber_type``: 0 left/red, 1 right/blue. ``order`` is the index in the
    original BSOR note list. ``garbage`` marks Quest bad-cut blocks whose content is meaningless
    (their raw 72 bytes, when known, are in ``raw_blocks`` keyed by row); ``saber_speed_repaired``
    marks rows fixed by :func:`robosaber.formats.recording.repair_saber_speed`.
    """

    note_id: np.ndarray
    event_time: np.ndarray
    spawn_time: np.ndarray
    event_type: np.ndarray
    speed_ok: np.ndarray
    direction_ok: np.ndarray
    saber_type_ok: np.ndarray
    was_cut_too_soon: np.ndarray
    saber_speed: np.ndarray
    saber_dir: np.ndarray
    saber_type: np.ndarray
    time_deviation: np.ndarray
    cut_dir_deviation: np.ndarray
    cut_point: np.ndarray
    cut_normal: np.ndarray
    cut_distance_to_center: np.ndarray
    cut_angle: np.ndarray
    before_cut_rating: np.ndarray
    after_cut_rating: np.ndarray
    order: np.ndarray
    garbage: np.ndarray
    saber_speed_repaired: np.ndarray
    raw_blocks: dict[int, bytes] = field(default_factory=dict)

    #: Columns that hold one value per row (for reordering, comparing, tables).
    COLUMNS = (
        "note_id", "event_time", "spawn_time", "event_type", "speed_ok", "direction_ok",
        "saber_type_ok", "was_cut_too_soon", "saber_speed", "saber_dir", "saber_type",
        "time_deviation", "cut_dir_deviation", "cut_point", "cut_normal", "cut_distance_to_center",
        "cut_angle", "before_cut_rating", "after_cut_rating", "order", "garbage",
        "saber_speed_repaired",
    )  # fmt: skip
    #: Columns that carry cut details (meaningless for misses, bombs and garbage blocks).
    CUT_COLUMNS = COLUMNS[4:19]

    @classmethod
    def empty(cls, n: int = 0) -> "NoteEvents":
        """``n`` rows of defaults: miss-like rows with NaN cut details."""
        return cls(
            note_id=np.zeros(n, np.int32),
            event_time=_f32(n, 0.0),
            spawn_time=_f32(n, 0.0),
            event_type=np.full(n, EVENT_MISS, np.int8),
            speed_ok=np.zeros(n, bool),
            direction_ok=np.zeros(n, bool),
            saber_type_ok=np.zeros(n, bool),
            was_cut_too_soon=np.zeros(n, bool),
            saber_speed=_f32(n),
            saber_dir=_f32(n, width=3),
            saber_type=np.full(n, -1, np.int32),
            time_deviation=_f32(n),
            cut_dir_deviation=_f32(n),
            cut_point=_f32(n, width=3),
            cut_normal=_f32(n, width=3),
            cut_distance_to_center=_f32(n),
            cut_angle=_f32(n),
            before_cut_rating=_f32(n),
            after_cut_rating=_f32(n),
            order=np.arange(n, dtype=np.int32),
            garbage=np.zeros(n, bool),
            saber_speed_repaired=np.zeros(n, bool),
        )

    def __len__(self) -> int:
        return int(self.note_id.shape[0])

    @property
    def all_is_ok(self) -> np.ndarray:
        """``speedOK and directionOK and saberTypeOK and not wasCutTooSoon`` per row."""
        return self.speed_ok & self.direction_ok & self.saber_type_ok & ~self.was_cut_too_soon

    def take(self, index: np.ndarray) -> "NoteEvents":
        """Rows ``index`` (in that order); ``raw_blocks`` follow their rows."""
        index = np.asarray(index, dtype=np.int64)
        cols = {c: getattr(self, c)[index] for c in self.COLUMNS}
        raw: dict[int, bytes] = {}
        if self.raw_blocks:
            where = {int(old): new for new, old in enumerate(index)}
            raw = {where[k]: v for k, v in self.raw_blocks.items() if k in where}
        return NoteEvents(**cols, raw_blocks=raw)

    @classmethod
    def concat(cls, parts: list["NoteEvents"]) -> "NoteEvents":
        """Rows of ``parts`` one after the other."""
        if not parts:
            return cls.empty(0)
        cols = {c: np.concatenate([getattr(p, c) for p in parts]) for c in cls.COLUMNS}
        raw: dict[int, bytes] = {}
        base = 0
        for p in parts:
            raw.update({base + k: v for k, v in p.raw_blocks.items()})
            base += len(p)
        return cls(**cols, raw_blocks=raw)

    def count(self, event_type: int) -> int:
        return int(np.count_nonzero(self.event_type == event_type))


@dataclass
class WallHits:
    """Head-in-wall events: wall id (``lineIndex*100 + type*10 + width``), energy after the hit (0-1),
    hit time and the wall's scheduled time (s)."""

    wall_id: np.ndarray
    energy: np.ndarray
    time: np.ndarray
    spawn_time: np.ndarray

    @classmethod
    def empty(cls, n: int = 0) -> "WallHits":
        return cls(np.zeros(n, np.int32), _f32(n, 0.0), _f32(n, 0.0), _f32(n, 0.0))

    def __len__(self) -> int:
        return int(self.wall_id.shape[0])


@dataclass
class Heights:
    """Player-height changes (automatic height on Quest): height (m) at song time (s)."""

    height: np.ndarray
    time: np.ndarray

    @classmethod
    def empty(cls, n: int = 0) -> "Heights":
        return cls(_f32(n, 0.0), _f32(n, 0.0))

    def __len__(self) -> int:
        return int(self.height.shape[0])


@dataclass
class Pauses:
    """Pauses: duration (int64, seconds per the BSOR spec) starting at song time (s)."""

    duration: np.ndarray
    time: np.ndarray

    @classmethod
    def empty(cls, n: int = 0) -> "Pauses":
        return cls(np.zeros(n, np.int64), _f32(n, 0.0))

    def __len__(self) -> int:
        return int(self.duration.shape[0])


@dataclass
class Recording:
    """One play of one Beat Saber difficulty (see the module docstring for frames and units)."""

    recording_id: str
    user_id: str
    source: str  # 'bsor' | 'xror'
    frames: np.ndarray  # (N, 22) float32, Unity frame, raw
    notes: NoteEvents
    app_version: str = ""  # the game's version string as stored (may carry a build suffix)
    game_version: str = ""  # app_version without the "_<build>" suffix
    mod_version: str = ""  # BeatLeader mod version
    platform: str = ""  # steam, oculus, oculuspc, ...
    tracking_system: str = ""  # OpenVR, Oculus, OpenXR, ...
    headset: str = ""
    controller: str = ""  # right controller's name
    player_name: str = ""
    environment: str = ""
    song_hash: str = ""  # raw hash field (may carry a suffix or be lower case)
    map_hash: str = ""  # first 40 hex characters, upper case
    song_name: str = ""
    mapper: str = ""
    difficulty: str = ""
    difficulty_rank: int = 0
    mode: str = "Standard"
    modifiers: list[str] = field(default_factory=list)
    left_handed: bool = False
    height: float = 0.0  # metres; 0 = automatic
    stored_score: Optional[int] = None  # unmodified score; None when the file has none
    jump_distance: Optional[float] = None  # metres; None when unknown
    start_time: float = 0.0  # s
    fail_time: float = 0.0  # s; 0 = not failed
    speed: float = 0.0  # practice speed; 0 = not practice
    timestamp: Optional[int] = None  # Unix seconds (UTC) of the recording start
    frame_fps: Optional[np.ndarray] = None  # (N,) int32 instantaneous fps per raw frame, if stored
    walls: WallHits = field(default_factory=WallHits.empty)
    heights: Heights = field(default_factory=Heights.empty)
    pauses: Pauses = field(default_factory=Pauses.empty)
    saber_offsets: Optional[np.ndarray] = None  # (2, 7) float32 left/right local pos xyz + rot xyzw
    custom_data: dict[str, bytes] = field(default_factory=dict)
    qc_flags: list[str] = field(default_factory=list)
    synthetic: bool = False  # generated motion, not a real player

    def __post_init__(self) -> None:
        self.frames = np.ascontiguousarray(self.frames, dtype=np.float32)
        if self.frames.ndim != 2 or self.frames.shape[1] != 22:
            raise ValueError(f"frames must be (N, 22), got {self.frames.shape}")

    @property
    def frame_count(self) -> int:
        """Raw frame count (placeholders included), as the file stores it."""
        return int(self.frames.shape[0])

    def add_flag(self, flag: str) -> None:
        if flag not in self.qc_flags:
            self.qc_flags.append(flag)

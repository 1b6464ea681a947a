"""The common in-memory model of one Beat Saber play recording, whatever file it came from.

Both readers (:mod:`robosaber.formats.bsor`, :mod:`robosaber.formats.xror`) produce a
:class:`Recording`; both writers consume one. Everything is kept as the file stores it, so a read ->
write cycle reproduces the file (replay-formats.md sections 1 and 3):

* ``frames`` are the *raw* frames, ``(N, 22)`` float32
  ``[t, head xyz qxyzw, left xyz qxyzw, right xyz qxyzw]`` in the **Unity** frame (left-handed,
  +x right, +y up, +z forward, metres; quaternions ``(x, y, z, w)``), ``t`` in seconds of song time.
  The t = 0 placeholder rows and repeated timestamps are still there; :mod:`robosaber.motion` drops
  them when it builds a uniformly sampled :class:`~robosaber.motion.types.Motion3p`.
* Note events are column arrays (:class:`NoteEvents`) in the file's order (BSOR note order, which is
  event-time order).

Normalised metadata (``map_hash``, ``difficulty`` + ``difficulty_rank``, ``modifiers`` list,
``left_handed``) follows replay-formats.md section 1.3; the raw hash string is kept in ``song_hash``.

Data-quality notes found while reading go to ``qc_flags`` (see the ``FLAG_*`` constants); they never
hide data: repaired values keep a per-row flag and the writers restore the original bytes.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional, Union

import numpy as np
import pyarrow as pa

from robosaber.errors import InputError
from robosaber.game.objects import DIFFICULTY_RANKS, RANK_DIFFICULTIES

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

_HEX40 = re.compile(r"[0-9A-Fa-f]{40}")
# A float32 saber speed of 2**24 m/s or more can only be int bits written as a float (Quest 0.5.x).
_CORRUPT_SPEED_MIN = float(2**24)


def normalise_hash(raw: str) -> str:
    """First 40 hex characters, upper case (drops local-level suffixes like ``_1677a (Song)``).

    Returns ``""`` when the string does not start with 40 hex characters.
    """
    m = _HEX40.match(raw.strip())
    return m.group(0).upper() if m else ""


def normalise_difficulty(value: object) -> tuple[str, int]:
    """``(name, rank)`` from a difficulty name (``ExpertPlus``) or rank code (1/3/5/7/9).

    Unknown values give ``(str(value), 0)``.
    """
    if isinstance(value, (int, np.integer)) and not isinstance(value, bool):
        name = RANK_DIFFICULTIES.get(int(value), str(value))
        return name, DIFFICULTY_RANKS.get(name, 0)
    text = str(value).strip()
    if text.isdigit():
        return normalise_difficulty(int(text))
    return text, DIFFICULTY_RANKS.get(text, 0)


def parse_modifiers(text: str) -> list[str]:
    """Comma-separated modifier codes (``"DA,FS"``) -> ``["DA", "FS"]``; empty -> ``[]``."""
    return [m.strip() for m in str(text).split(",") if m.strip()]


def repair_saber_speed(speed: np.ndarray, eligible: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Undo the Quest mod 0.5.x corruption of ``saberSpeed`` (int bits written as a float).

    A corrupted value ``v`` (about 1.1e9) is ``float(bits)`` of the real float's bit pattern; the real
    speed is ``round(v)`` reinterpreted as float32 bits (the low mantissa bits are lost: about 3
    significant digits survive). Returns the repaired speeds (m/s) and the mask of repaired rows.
    The mapping is exactly invertible (:func:`corrupt_saber_speed`), which keeps writers byte-exact.
    """
    speed = np.asarray(speed, dtype=np.float32).copy()
    bad = np.asarray(eligible, dtype=bool) & np.isfinite(speed) & (speed >= _CORRUPT_SPEED_MIN)
    bad &= speed < float(2**31)
    if bad.any():
        bits = np.rint(speed[bad].astype(np.float64)).astype(np.int64).astype(np.int32)
        speed[bad] = bits.view(np.float32)
    return speed, bad


def corrupt_saber_speed(speed: np.ndarray, repaired: np.ndarray) -> np.ndarray:
    """Inverse of :func:`repair_saber_speed` on the repaired rows (what the file stored)."""
    out = np.asarray(speed, dtype=np.float32).copy()
    mask = np.asarray(repaired, dtype=bool)
    if mask.any():
        out[mask] = out[mask].view(np.int32).astype(np.float32)
    return out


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
    marks rows fixed by :func:`repair_saber_speed`.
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


def split_versions(app_version: str) -> str:
    """Game version without the Steam build suffix: ``"1.27.0_3631158313"`` -> ``"1.27.0"``."""
    return app_version.split("_", 1)[0]


def recording_id_from_name(name: str) -> str:
    """File or member name -> recording id (the name without folders and extension)."""
    return Path(str(name)).stem


def sniff_source(data: bytes) -> str:
    """``'bsor'`` for the BSOR magic, ``'xror'`` for a plausible BSON document; else ``''``."""
    if len(data) >= 4 and data[:4] == b"\x69\x3d\x2d\x44":
        return "bsor"
    if len(data) >= 5 and int.from_bytes(data[:4], "little") == len(data) and data[-1] == 0:
        return "xror"
    return ""


def read_recording(
    path_or_bytes: Union[str, Path, bytes, bytearray, memoryview],
    source_name: Optional[str] = None,
    recording_id: Optional[str] = None,
    user_id: Optional[str] = None,
) -> Recording:
    """Read a BSOR or XROR recording, dispatching on the content (BSOR magic vs BSON document).

    ``source_name`` names the input in errors (defaults to the path); the recording id defaults to
    ``$id`` (XROR) or the file name without extension. Raises :class:`InputError` (or
    :class:`~robosaber.errors.NotBeatSaberError`) for bad input.
    """
    if isinstance(path_or_bytes, (str, Path)):
        path = Path(path_or_bytes)
        source_name = source_name or str(path)
        try:
            data = path.read_bytes()
        except OSError as exc:
            raise InputError(source_name, f"cannot read file: {exc}") from exc
    else:
        data = bytes(path_or_bytes)
        source_name = source_name or "<bytes>"
    kind = sniff_source(data)
    if kind == "bsor":
        from robosaber.formats.bsor import read_bsor

        return read_bsor(data, source_name, recording_id=recording_id)
    if kind == "xror":
        from robosaber.formats.xror import read_xror

        return read_xror(data, source_name, recording_id=recording_id, user_id=user_id)
    raise InputError(source_name, "neither a BSOR file (magic 69 3D 2D 44) nor a BSON/XROR document")


def make_synthetic_recording(
    seed: int = 0,
    n_frames: int = 900,
    n_notes: int = 24,
    platform: str = "steam",
    recording_id: str = "synthetic-0",
    user_id: str = "synthetic-user",
) -> Recording:
    """A small, fully populated, self-consistent recording for tests, benchmarks and examples.

    90 Hz frames (3 leading t = 0 placeholders and one repeated timestamp, like real files), a player
    standing at the origin facing +z (Unity) swinging both hands; note events of every type, one wall
    hit, height changes and a pause. ``stored_score`` is the recomputed score. Marked ``synthetic``.
    """
    from robosaber.game.objects import note_id
    from robosaber.game.replay_score import recompute_score

    rng = np.random.default_rng(seed)
    n_frames = max(int(n_frames), 12)
    t = np.concatenate([np.zeros(3), 0.5 + np.arange(n_frames - 3) / 90.0])
    t[10] = t[9]  # a repeated timestamp
    frames = np.zeros((n_frames, 22), np.float64)
    frames[:, 0] = t
    phase = 2 * np.pi * 1.2 * t
    head = np.stack([0.02 * np.sin(0.3 * phase), 1.65 + 0.02 * np.cos(0.5 * phase), 0.05 * np.sin(0.2 * phase)], 1)
    left = np.stack([-0.3 + 0.25 * np.cos(phase), 1.1 + 0.3 * np.sin(phase), 0.4 + 0.05 * np.cos(phase)], 1)
    right = np.stack([0.3 - 0.25 * np.cos(phase), 1.1 - 0.3 * np.sin(phase), 0.4 + 0.05 * np.sin(phase)], 1)
    for k, pos in enumerate((head, left, right)):
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        angle = 0.6 * np.sin(phase + k)[:, None]
        quat = np.concatenate([axis * np.sin(angle / 2), np.cos(angle / 2)], axis=1)
        frames[:, 1 + 7 * k : 4 + 7 * k] = pos
        frames[:, 4 + 7 * k : 8 + 7 * k] = quat
    frames[:3, 1:] = 0.0  # placeholders

    t_end = float(t[-1])
    ev = NoteEvents.empty(n_notes)
    times = np.sort(rng.uniform(1.0, max(t_end - 0.5, 1.5), n_notes)).astype(np.float32)
    types = np.full(n_notes, EVENT_GOOD, np.int8)
    if n_notes >= 8:
        types[[3, 5, 7]] = [EVENT_BAD, EVENT_MISS, EVENT_BOMB]
    colour = rng.integers(0, 2, n_notes)
    for i in range(n_notes):
        lane, layer, direction = int(rng.integers(0, 4)), int(rng.integers(0, 3)), int(rng.integers(0, 9))
        if types[i] == EVENT_BOMB:
            ev.note_id[i] = 3 * 10000 + lane * 1000 + layer * 100 + 39
        else:
            ev.note_id[i] = note_id(3, lane, layer, int(colour[i]), direction)
    ev.event_type[:] = types
    ev.spawn_time[:] = times
    ev.event_time[:] = times + rng.normal(0, 0.01, n_notes).astype(np.float32)
    cut = np.isin(types, (EVENT_GOOD, EVENT_BAD))
    nc = int(cut.sum())
    ev.speed_ok[cut] = True
    ev.direction_ok[cut] = types[cut] == EVENT_GOOD
    ev.saber_type_ok[cut] = True
    ev.was_cut_too_soon[cut] = False
    ev.saber_speed[cut] = rng.uniform(5, 40, nc)
    d = rng.normal(size=(nc, 3))
    ev.saber_dir[cut] = d / np.linalg.norm(d, axis=1, keepdims=True)
    ev.saber_type[cut] = colour[cut]
    ev.time_deviation[cut] = rng.normal(0, 0.01, nc)
    ev.cut_dir_deviation[cut] = rng.normal(0, 10, nc)
    ev.cut_point[cut] = rng.normal([0, 1, 1.5], 0.3, (nc, 3))
    nrm = rng.normal(size=(nc, 3))
    ev.cut_normal[cut] = nrm / np.linalg.norm(nrm, axis=1, keepdims=True)
    ev.cut_distance_to_center[cut] = rng.uniform(0, 0.3, nc)
    ev.cut_angle[cut] = rng.uniform(-180, 180, nc)
    ev.before_cut_rating[cut] = rng.uniform(0.6, 1.4, nc)
    ev.after_cut_rating[cut] = rng.uniform(0.6, 1.2, nc)
    if platform == "oculus":  # the Quest mod's quirks: garbage bad-cut blocks, int-bit saber speeds
        bad = np.flatnonzero(types == EVENT_BAD)
        for col in NoteEvents.CUT_COLUMNS:
            arr = getattr(ev, col)
            arr[bad] = False if arr.dtype == bool else (-1 if arr.dtype.kind == "i" else np.nan)
        ev.garbage[bad] = True
        ev.raw_blocks = {int(i): bytes([0x20, 0xDE, 0x3F, 0xB8]) + rng.bytes(68) for i in bad}
        good = types == EVENT_GOOD
        quantised, _ = repair_saber_speed(corrupt_saber_speed(ev.saber_speed, good), good)
        ev.saber_speed[good] = quantised[good]
        ev.saber_speed_repaired[good] = True
    walls = WallHits(
        np.array([211], np.int32),
        np.array([0.42], np.float32),
        np.array([t_end / 2], np.float32),
        np.array([t_end / 2 - 0.1], np.float32),
    )
    heights = Heights(np.array([1.62, 1.64], np.float32), np.array([0.0, t_end / 3], np.float32))
    pauses = Pauses(np.array([3], np.int64), np.array([t_end / 4], np.float32))
    rec = Recording(
        recording_id=recording_id,
        user_id=user_id,
        source="bsor",
        frames=frames.astype(np.float32),
        notes=ev,
        app_version="1.29.1_4575554838",
        game_version="1.29.1",
        mod_version="0.7.1",
        platform=platform,
        tracking_system="OpenXR",
        headset="Synthetic HMD",
        controller="Synthetic Controller - Right",
        player_name="Synthetic Player",
        environment="The First",
        song_hash="0123456789ABCDEF0123456789ABCDEF01234567",
        map_hash="0123456789ABCDEF0123456789ABCDEF01234567",
        song_name="Synthetic Song",
        mapper="Nobody",
        difficulty="Expert",
        difficulty_rank=7,
        jump_distance=18.5,
        height=float(np.float32(1.7)),  # a float32 value, as files store it
        timestamp=1700000000 + seed,
        frame_fps=np.full(n_frames, 90, np.int32),
        walls=walls,
        heights=heights,
        pauses=pauses,
        synthetic=True,
    )
    rec.stored_score = recompute_score(rec)
    return rec


# ------------------------------------------------------------------------------- quality control

#: Robo-Saber keeps replays with at least this many raw frames (replay-formats.md section 2).
DEFAULT_MIN_FRAMES = 2048
QC_UNREADABLE = "unreadable"
QC_TOO_SHORT = "too_short"
QC_NAN = "nan_or_inf"
QC_NON_MONOTONIC = "non_monotonic_time"


@dataclass
class QCResult:
    """Quality-control verdict: ``quarantine`` reasons make a recording unusable; ``soft`` flags
    keep it but let filters decide (modifiers, non-Standard mode, reader repairs, missing score)."""

    quarantine: list[str] = field(default_factory=list)
    soft: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return not self.quarantine


def qc_check(rec: Recording, min_frames: int = DEFAULT_MIN_FRAMES) -> QCResult:
    """Quarantine reasons and soft flags of a recording that was read successfully.

    Quarantine: fewer than ``min_frames`` raw frames (``too_short:<n><<min>``), non-finite frame or
    note-event values (``nan_or_inf``), frame time going backwards, or a t = 0 frame after the
    leading placeholders (``non_monotonic_time``; runs of equal times are normal and not flagged).
    Soft: ``modifiers:<codes>``, ``mode:<name>``, ``score_mismatch``, and the reader's ``qc_flags``.
    """
    from robosaber.game.replay_score import recompute_score

    out = QCResult()
    if rec.frame_count < min_frames:
        out.quarantine.append(f"{QC_TOO_SHORT}:{rec.frame_count}<{min_frames}")
    ev = rec.notes
    if not np.isfinite(rec.frames).all() or not (
        np.isfinite(ev.event_time).all() and np.isfinite(ev.spawn_time).all()
    ):
        out.quarantine.append(QC_NAN)
    t = rec.frames[:, 0].astype(np.float64)
    t = t[np.isfinite(t)]
    first = int(np.argmax(t != 0)) if (t != 0).any() else len(t)
    body = t[first:]
    if len(body) > 1 and ((np.diff(body) < 0).any() or (body == 0).any()):
        out.quarantine.append(QC_NON_MONOTONIC)
    if rec.modifiers:
        out.soft.append("modifiers:" + ",".join(rec.modifiers))
    if rec.mode != "Standard":
        out.soft.append(f"mode:{rec.mode}")
    if rec.stored_score is not None and QC_NAN not in out.quarantine:
        if recompute_score(rec) != rec.stored_score:
            out.soft.append("score_mismatch")
    out.soft.extend(f for f in rec.qc_flags if f not in out.soft)
    return out


def qc_read(
    path_or_bytes: Union[str, Path, bytes],
    source_name: Optional[str] = None,
    min_frames: int = DEFAULT_MIN_FRAMES,
) -> tuple[Optional[Recording], QCResult]:
    """Read and check in one step: an unreadable input gives ``(None, quarantine=['unreadable: ...'])``
    (a non-Beat-Saber recording included) instead of raising."""
    try:
        rec = read_recording(path_or_bytes, source_name)
    except InputError as exc:
        return None, QCResult(quarantine=[f"{QC_UNREADABLE}: {exc.problem}"])
    return rec, qc_check(rec, min_frames=min_frames)


# ----------------------------------------------------------------------------------- arrow tables


def _schemas() -> tuple[pa.Schema, pa.Schema, pa.Schema]:
    replays = pa.schema(
        [
            ("recording_id", pa.string()), ("user_id", pa.string()), ("source", pa.string()),
            ("app_version", pa.string()), ("game_version", pa.string()), ("mod_version", pa.string()),
            ("platform", pa.string()), ("tracking_system", pa.string()), ("headset", pa.string()),
            ("controller", pa.string()), ("map_hash", pa.string()), ("difficulty", pa.string()),
            ("difficulty_rank", pa.int8()), ("mode", pa.string()), ("modifiers", pa.list_(pa.string())),
            ("left_handed", pa.bool_()), ("height", pa.float32()), ("stored_score", pa.int64()),
            ("recomputed_score", pa.int64()), ("frame_count", pa.int32()), ("duration_s", pa.float64()),
            ("fps", pa.float32()), ("n_good", pa.int32()), ("n_bad", pa.int32()), ("n_miss", pa.int32()),
            ("n_bombs", pa.int32()), ("n_wall_hits", pa.int32()), ("qc_flags", pa.list_(pa.string())),
            ("synthetic", pa.bool_()),
        ]  # fmt: skip
    )
    f32 = pa.float32()
    events = pa.schema(
        [
            ("recording_id", pa.string()), ("event_index", pa.int32()), ("order", pa.int32()),
            ("note_id", pa.int32()), ("event_time", f32), ("spawn_time", f32), ("event_type", pa.int8()),
            ("speed_ok", pa.bool_()), ("direction_ok", pa.bool_()), ("saber_type_ok", pa.bool_()),
            ("was_cut_too_soon", pa.bool_()), ("saber_speed", f32), ("saber_dir_x", f32),
            ("saber_dir_y", f32), ("saber_dir_z", f32), ("saber_type", pa.int32()),
            ("time_deviation", f32), ("cut_dir_deviation", f32), ("cut_point_x", f32),
            ("cut_point_y", f32), ("cut_point_z", f32), ("cut_normal_x", f32), ("cut_normal_y", f32),
            ("cut_normal_z", f32), ("cut_distance_to_center", f32), ("cut_angle", f32),
            ("before_cut_rating", f32), ("after_cut_rating", f32), ("cut_score", pa.int32()),
            ("garbage", pa.bool_()), ("saber_speed_repaired", pa.bool_()),
        ]  # fmt: skip
    )
    motion = pa.schema(
        [
            ("recording_id", pa.string()),
            ("frame", pa.int32()),
            ("t", pa.float64()),
            ("pose", pa.list_(pa.float32(), 27)),
        ]
    )
    return replays, events, motion


#: ``replays``: one row per recording. ``replay_events``: one row per note event.
#: ``replay_motion``: one row per resampled frame (see :func:`recording_tables`).
REPLAYS_SCHEMA, REPLAY_EVENTS_SCHEMA, REPLAY_MOTION_SCHEMA = _schemas()


def frame_rate_stats(rec: Recording) -> tuple[float, float]:
    """``(duration_s, fps)`` of the usable raw frames: last minus first kept time, 1 / median dt."""
    from robosaber.motion.resample import clean_times

    t = rec.frames[:, 0].astype(np.float64)
    t = t[clean_times(t)]
    if len(t) < 2:
        return 0.0, 0.0
    return float(t[-1] - t[0]), float(1.0 / np.median(np.diff(t)))


def recording_tables(
    rec: Recording,
    fps: float = 60.0,
    normalize_height: bool = False,
    recenter: bool = False,
) -> dict:
    """The lake rows of one recording as pyarrow tables: ``replays``, ``replay_events``, ``replay_motion``.

    ``replays``: one row (:data:`REPLAYS_SCHEMA`); ``recomputed_score`` from
    :func:`robosaber.game.replay_score.recompute_score`; ``frame_count`` raw frames; ``duration_s`` and
    ``fps`` of the usable raw frames. ``replay_events``: one row per note event in file order
    (:data:`REPLAY_EVENTS_SCHEMA`); cut details are null for misses, bombs and garbage blocks, vectors
    split into ``_x/_y/_z`` columns (Unity frame); ``cut_score`` is the points before the multiplier.
    ``replay_motion`` (:data:`REPLAY_MOTION_SCHEMA`): the uniformly resampled motion, one row per
    frame, ``t`` song time (s), ``pose`` a ``fixed_size_list<float32>[27]`` laid out as
    :meth:`Motion3p.to_pose27 <robosaber.motion.types.Motion3p.to_pose27>`: for head, left, right in
    turn, position xyz then the 6-D rotation (first two rotation-matrix columns), TorchSaber frame
    (+x forward, +y left, +z up, metres); empty when fewer than two usable frames exist.
    """
    from robosaber.game.replay_score import note_cut_scores, recompute_score
    from robosaber.motion.convert import recording_to_motion

    replays_schema, events_schema, motion_schema = REPLAYS_SCHEMA, REPLAY_EVENTS_SCHEMA, REPLAY_MOTION_SCHEMA
    ev = rec.notes
    duration, rate = frame_rate_stats(rec)
    row = {
        "recording_id": rec.recording_id, "user_id": rec.user_id, "source": rec.source,
        "app_version": rec.app_version, "game_version": rec.game_version,
        "mod_version": rec.mod_version, "platform": rec.platform,
        "tracking_system": rec.tracking_system, "headset": rec.headset,
        "controller": rec.controller, "map_hash": rec.map_hash, "difficulty": rec.difficulty,
        "difficulty_rank": rec.difficulty_rank, "mode": rec.mode, "modifiers": list(rec.modifiers),
        "left_handed": rec.left_handed, "height": rec.height, "stored_score": rec.stored_score,
        "recomputed_score": recompute_score(rec), "frame_count": rec.frame_count,
        "duration_s": duration, "fps": rate, "n_good": ev.count(EVENT_GOOD),
        "n_bad": ev.count(EVENT_BAD), "n_miss": ev.count(EVENT_MISS), "n_bombs": ev.count(EVENT_BOMB),
        "n_wall_hits": len(rec.walls), "qc_flags": list(rec.qc_flags), "synthetic": rec.synthetic,
    }  # fmt: skip
    replays = pa.Table.from_pylist([row], schema=replays_schema)

    n = len(ev)
    has_cut = np.isin(ev.event_type, (EVENT_GOOD, EVENT_BAD)) & ~ev.garbage
    no_cut = ~has_cut

    def cut_col(values: np.ndarray, typ):
        return pa.array(values, type=typ, mask=no_cut)

    cols = {
        "recording_id": pa.array([rec.recording_id] * n, pa.string()),
        "event_index": pa.array(np.arange(n, dtype=np.int32)),
        "order": pa.array(ev.order.astype(np.int32)),
        "note_id": pa.array(ev.note_id.astype(np.int32)),
        "event_time": pa.array(ev.event_time.astype(np.float32)),
        "spawn_time": pa.array(ev.spawn_time.astype(np.float32)),
        "event_type": pa.array(ev.event_type.astype(np.int8)),
    }
    for name in ("speed_ok", "direction_ok", "saber_type_ok", "was_cut_too_soon"):
        cols[name] = cut_col(getattr(ev, name), pa.bool_())
    cols["saber_speed"] = cut_col(ev.saber_speed, pa.float32())
    for k, axis in enumerate("xyz"):
        cols[f"saber_dir_{axis}"] = cut_col(ev.saber_dir[:, k], pa.float32())
    cols["saber_type"] = cut_col(ev.saber_type.astype(np.int32), pa.int32())
    for name in ("time_deviation", "cut_dir_deviation"):
        cols[name] = cut_col(getattr(ev, name), pa.float32())
    for vec in ("cut_point", "cut_normal"):
        for k, axis in enumerate("xyz"):
            cols[f"{vec}_{axis}"] = cut_col(getattr(ev, vec)[:, k], pa.float32())
    for name in ("cut_distance_to_center", "cut_angle", "before_cut_rating", "after_cut_rating"):
        cols[name] = cut_col(getattr(ev, name), pa.float32())
    cols["cut_score"] = pa.array(note_cut_scores(rec).astype(np.int32))
    cols["garbage"] = pa.array(ev.garbage)
    cols["saber_speed_repaired"] = pa.array(ev.saber_speed_repaired)
    events = pa.Table.from_pydict(cols, schema=events_schema)

    try:
        motion = recording_to_motion(rec, fps=fps, normalize_height=normalize_height, recenter=recenter)
    except InputError:
        motion_table = motion_schema.empty_table()
    else:
        m = len(motion)
        pose = motion.to_pose27().reshape(-1)
        motion_table = pa.Table.from_arrays(
            [
                pa.array([rec.recording_id] * m, pa.string()),
                pa.array(np.arange(m, dtype=np.int32)),
                pa.array(motion.times),
                pa.FixedSizeListArray.from_arrays(pa.array(pose, pa.float32()), 27),
            ],
            schema=motion_schema,
        )
    return {"replays": replays, "replay_events": events, "replay_motion": motion_table}

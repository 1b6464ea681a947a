"""XROR (Extended Reality Open Recording, schema v1.0.0) reader and writer for Beat Saber.

Container (replay-formats.md section 1): one BSON document ``{$schema, [$id], info, frames,
events}``; ``frames`` and every ``events[k].floatData`` are fpzip-compressed float32 matrices.
Frames are ``(N, 22)`` ``[t, head xyz ijk1, left ..., right ...]`` in the Unity frame (left-handed,
+x right, +y up, +z forward, metres; quaternion ``(x, y, z, w)``), ``t`` in seconds of song time.

Reader tolerances: rows with time -1 (the reference writer's fpzip fallback padding) are dropped;
``runtime``/``api`` are classified by value (an early format swapped them); difficulty as a name or
a rank code; lower-case hashes; ``leftHanded`` as bool or string; missing optional keys take the
defaults of section 1.3. Non-Beat-Saber apps (Tilt Brush, app id 327140) raise
:class:`~robosaber.errors.NotBeatSaberError`.

The writer reproduces the layout of the MetaGuard converter (key order, event order, value types),
so ``write_xror(read_bsor(x), ...)`` equals the public sample files byte for byte.
"""

from __future__ import annotations

import ctypes
import datetime as _dt
from typing import Any, Optional

import bson
import fpzip
import numpy as np

from robosaber.errors import InputError, NotBeatSaberError
from robosaber.formats.recording import (
    BEAT_SABER_APP_ID,
    EVENT_BAD,
    EVENT_BOMB,
    EVENT_GOOD,
    EVENT_MISS,
    FLAG_FPZIP_FALLBACK_ROWS,
    FLAG_GARBAGE_BAD_CUTS,
    FLAG_NO_STORED_SCORE,
    FLAG_RUNTIME_API_SWAPPED,
    FLAG_SABER_SPEED_REPAIRED,
    Heights,
    NoteEvents,
    Pauses,
    Recording,
    WallHits,
    corrupt_saber_speed,
    normalise_difficulty,
    normalise_hash,
    parse_modifiers,
    recording_id_from_name,
    repair_saber_speed,
    split_versions,
)

SCHEMA_URL = "https://metaguard.github.io/xror/schema/v1.0.0/schema.json"
TILT_BRUSH_APP_ID = "327140"
AXES = ["x", "y", "z", "i", "j", "k", "1"]

CUT_FLOATS = [
    "spawnTime", "saberSpeed", "saberDirX", "saberDirY", "saberDirZ", "timeDeviation",
    "cutDirDeviation", "cutPointX", "cutPointY", "cutPointZ", "cutNormalX", "cutNormalY",
    "cutNormalZ", "cutDistanceToCenter", "cutAngle",
]  # fmt: skip
GC_OTHER = ["beforeCutRating", "afterCutRating", "noteID", "saberType"]
BC_OTHER = [
    "beforeCutRating", "afterCutRating", "noteID", "speedOK", "directionOK", "saberTypeOK",
    "wasCutTooSoon", "saberType",
]  # fmt: skip
EVENT_TYPE_NAMES = {
    "gc": "Good Cut", "bc": "Bad Cut", "g": "Garbage", "m": "Miss", "b": "Bomb Cut",
    "wh": "Wall Hit", "h": "Height Change", "p": "Pause", "f": "FPS",
}  # fmt: skip

# Values seen in runtime (BSOR platform) and api (BSOR tracking system); used to undo the swap.
KNOWN_PLATFORMS = frozenset({"steam", "oculus", "oculuspc", "viveport", "pico", "psvr", "quest"})
KNOWN_TRACKING = frozenset({"OpenVR", "Oculus", "OpenXR", "Unknown"})


class _FPZ(ctypes.Structure):
    _fields_ = [(name, ctypes.c_int) for name in ("type", "prec", "nx", "ny", "nz", "nf")]


def _load_fpzip_c() -> Optional[ctypes.CDLL]:
    """The fpzip C API inside the ``fpzip`` extension module (its symbols are exported)."""
    try:
        lib = ctypes.CDLL(fpzip.__file__)
        lib.fpzip_read_from_buffer.restype = ctypes.POINTER(_FPZ)
        lib.fpzip_read_from_buffer.argtypes = [ctypes.c_void_p]
        lib.fpzip_read_header.restype = ctypes.c_int
        lib.fpzip_read_header.argtypes = [ctypes.POINTER(_FPZ)]
        lib.fpzip_read.restype = ctypes.c_size_t
        lib.fpzip_read.argtypes = [ctypes.POINTER(_FPZ), ctypes.c_void_p]
        lib.fpzip_read_close.restype = None
        lib.fpzip_read_close.argtypes = [ctypes.POINTER(_FPZ)]
    except (OSError, AttributeError):
        return None
    return lib


_FPZIP_C = _load_fpzip_c()
_HEADER_SLACK = 64
# fpzip decodes a float32 from at most one model symbol (<= 2 bytes) plus 32 raw bits: padding the
# stream with 8 zero bytes per value keeps a corrupt stream's reads inside our buffer.
_PAD_BYTES_PER_VALUE = 8
_MAX_VALUES = 1 << 28


def fpzip_decompress_checked(blob: bytes, source: str, what: str) -> np.ndarray:
    """Decompress an fpzip float32 stream to ``(nf, nz, ny, nx)`` without trusting it.

    ``fpzip.decompress`` reads past the end of a truncated or corrupt stream and can crash the
    process, so this drives the C API directly: it reads the header from a padded copy, bounds the
    array size, decodes from a buffer padded far enough that any decode stays inside it, and checks
    that the decoder consumed no more bytes than the stream holds. Bad streams raise
    :class:`InputError`.
    """
    if _FPZIP_C is None:  # pragma: no cover - only without the exported C symbols
        try:
            return np.asarray(fpzip.decompress(blob), dtype=np.float32)
        except Exception as exc:
            raise InputError(source, f"{what}: corrupt fpzip stream ({exc})") from exc
    lib = _FPZIP_C
    head = bytearray(blob[:_HEADER_SLACK]) + bytes(_HEADER_SLACK)
    buf = (ctypes.c_char * len(head)).from_buffer(head)
    fpz = lib.fpzip_read_from_buffer(ctypes.addressof(buf))
    if not fpz:
        raise InputError(source, f"{what}: cannot open fpzip stream")
    try:
        if not lib.fpzip_read_header(fpz):
            raise InputError(source, f"{what}: bad fpzip header")
        h = fpz.contents
        dims = (h.nf, h.nz, h.ny, h.nx)
        ftype, prec = h.type, h.prec
    finally:
        lib.fpzip_read_close(fpz)
    total = int(np.prod(np.asarray(dims, dtype=np.int64)))
    if ftype != 0 or not 0 <= prec <= 32 or min(dims) < 1 or total > _MAX_VALUES:
        raise InputError(source, f"{what}: implausible fpzip header (type {ftype}, prec {prec}, dims {dims})")
    # np.zeros maps fresh zero pages lazily: the padding costs nothing unless a bad stream reads it.
    data = np.zeros(len(blob) + _PAD_BYTES_PER_VALUE * total + 4096, np.uint8)
    data[: len(blob)] = np.frombuffer(blob, np.uint8)
    out = np.empty(total, np.float32)
    fpz = lib.fpzip_read_from_buffer(data.ctypes.data)
    try:
        if not fpz or not lib.fpzip_read_header(fpz):
            raise InputError(source, f"{what}: bad fpzip header")
        used = lib.fpzip_read(fpz, out.ctypes.data)
    finally:
        if fpz:
            lib.fpzip_read_close(fpz)
    if used == 0 or used > len(blob):
        raise InputError(
            source, f"{what}: corrupt or truncated fpzip stream (decoder needed {used} of {len(blob)} bytes)"
        )
    return out.reshape(dims)


def _decompress(blob: Any, source: str, what: str) -> np.ndarray:
    """fpzip stream -> 2-D float32 matrix (the ``[0][0]`` of the ``(1, 1, N, C)`` array)."""
    if not isinstance(blob, (bytes, bytearray)):
        raise InputError(source, f"{what} is {type(blob).__name__}, not fpzip binary data")
    if bytes(blob[:4]) != b"fpy)":
        raise InputError(source, f"{what} is not an fpzip stream (no 'fpy)' header)")
    arr = fpzip_decompress_checked(bytes(blob), source, what)
    if arr.shape[0] != 1 or arr.shape[1] != 1:
        raise InputError(source, f"{what}: fpzip array has shape {arr.shape}, expected (1, 1, N, C)")
    return np.ascontiguousarray(arr[0, 0])


def _classify_runtime_api(runtime: str, api: str) -> tuple[str, str, bool]:
    """``(platform, tracking_system, swapped)``; classified by value because an early format swapped
    the two keys (``runtime: "OpenVR", api: "steam"``)."""
    if runtime not in KNOWN_PLATFORMS and (api in KNOWN_PLATFORMS or runtime in KNOWN_TRACKING):
        if api in KNOWN_PLATFORMS or api.lower() == api:
            return api, runtime, True
    return runtime, api, False


class _EventTable:
    """One ``events[k]`` entry as named columns (time column included), -1 time rows dropped."""

    def __init__(self, ev: dict, source: str) -> None:
        self.id = str(ev.get("id", ""))
        attr = [str(a) for a in ev.get("attr", [])]
        self.attr = attr
        self.columns: dict[str, Any] = {}
        self.dropped = 0
        floats = None
        if "floatData" in ev:
            floats = _decompress(ev["floatData"], source, f"events[{self.id}].floatData")
        other = ev.get("otherData")
        if floats is None:
            self.n = 0
            return
        n_float = floats.shape[1] - 1
        if n_float < 0 or n_float > len(attr):
            raise InputError(source, f"events[{self.id}]: {floats.shape[1]} float columns for attr {attr}")
        keep = floats[:, 0] != -1
        self.dropped = int((~keep).sum())
        floats = floats[keep]
        self.n = int(floats.shape[0])
        self.columns["time"] = floats[:, 0]
        for j, name in enumerate(attr[:n_float]):
            self.columns[name] = floats[:, 1 + j]
        names = attr[n_float:]
        if names:
            if not isinstance(other, list):
                raise InputError(source, f"events[{self.id}]: attr {names} but no otherData")
            if len(other) == len(keep) and len(keep) != self.n:
                other = [row for row, k in zip(other, keep) if k]
            if len(other) != self.n:
                raise InputError(
                    source, f"events[{self.id}]: {len(other)} otherData rows for {self.n} floatData rows"
                )
            for k, name in enumerate(names):
                try:
                    self.columns[name] = [row[k] for row in other]
                except (IndexError, TypeError) as exc:
                    raise InputError(source, f"events[{self.id}]: short otherData row ({exc})") from exc

    def has(self, name: str) -> bool:
        return name in self.columns

    def f32(self, name: str) -> np.ndarray:
        return np.asarray(self.columns[name], dtype=np.float32)


def _notes_from_table(tab: _EventTable, etype: int, garbage_form: bool) -> NoteEvents:
    ev = NoteEvents.empty(tab.n)
    if tab.n == 0:
        return ev
    ev.event_type[:] = etype
    ev.event_time[:] = tab.f32("time")
    ev.spawn_time[:] = tab.f32("spawnTime")
    ev.note_id[:] = np.asarray(tab.columns["noteID"], dtype=np.int64).astype(np.int32)
    if tab.has("order"):
        ev.order[:] = np.asarray(tab.columns["order"], dtype=np.int64)
    else:
        ev.order[:] = -1
    if garbage_form:
        ev.garbage[:] = True
        return ev
    if etype in (EVENT_GOOD, EVENT_BAD) and tab.has("saberSpeed"):
        ev.saber_speed[:] = tab.f32("saberSpeed")
        ev.saber_dir[:] = np.stack([tab.f32(f"saberDir{a}") for a in "XYZ"], axis=1)
        ev.time_deviation[:] = tab.f32("timeDeviation")
        ev.cut_dir_deviation[:] = tab.f32("cutDirDeviation")
        ev.cut_point[:] = np.stack([tab.f32(f"cutPoint{a}") for a in "XYZ"], axis=1)
        ev.cut_normal[:] = np.stack([tab.f32(f"cutNormal{a}") for a in "XYZ"], axis=1)
        ev.cut_distance_to_center[:] = tab.f32("cutDistanceToCenter")
        ev.cut_angle[:] = tab.f32("cutAngle")
        ev.before_cut_rating[:] = tab.f32("beforeCutRating")
        ev.after_cut_rating[:] = tab.f32("afterCutRating")
        if tab.has("saberType"):
            ev.saber_type[:] = np.asarray(tab.columns["saberType"], dtype=np.int64)
        if etype == EVENT_GOOD:  # good cuts drop the OK flags: implicitly true
            ev.speed_ok[:] = ev.direction_ok[:] = ev.saber_type_ok[:] = True
        else:
            for col, key in (
                ("speed_ok", "speedOK"), ("direction_ok", "directionOK"),
                ("saber_type_ok", "saberTypeOK"), ("was_cut_too_soon", "wasCutTooSoon"),
            ):  # fmt: skip
                getattr(ev, col)[:] = np.asarray([bool(v) for v in tab.columns[key]])
    return ev


def _activity_score(value: Any) -> Optional[int]:
    if value is None or isinstance(value, bool):
        return None
    try:
        return int(value)
    except (TypeError, ValueError):
        return None


def _timestamp(value: Any) -> Optional[int]:
    if isinstance(value, _dt.datetime):
        if value.tzinfo is None:
            value = value.replace(tzinfo=_dt.timezone.utc)
        return int(value.timestamp())
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return int(value)
    if isinstance(value, str):
        try:
            return int(float(value))
        except ValueError:
            try:
                return _timestamp(_dt.datetime.fromisoformat(value.replace("Z", "+00:00")))
            except ValueError:
                return None
    return None


def decode_document(data: bytes, source: str) -> dict:
    """The BSON document of an XROR file; bad BSON raises :class:`InputError`."""
    try:
        doc = bson.decode(bytes(data))
    except Exception as exc:  # bson raises InvalidBSON, struct and index errors on garbage
        raise InputError(source, f"not a valid BSON document ({type(exc).__name__}: {exc})") from exc
    if not isinstance(doc.get("info"), dict):
        raise InputError(source, "XROR document has no 'info' object")
    return doc


def check_beat_saber(info: dict, source: str) -> None:
    """Raise :class:`NotBeatSaberError` unless ``info.software.app.id`` is Beat Saber's (620980)."""
    app = (info.get("software") or {}).get("app") or {}
    app_id = str(app.get("id", ""))
    if app_id != BEAT_SABER_APP_ID:
        name = app.get("name", "unknown app")
        raise NotBeatSaberError(
            source, f"not Beat Saber: app id {app_id or '(missing)'} ({name}), expected {BEAT_SABER_APP_ID}"
        )


def read_xror(
    data: bytes,
    source: str = "<bytes>",
    recording_id: Optional[str] = None,
    user_id: Optional[str] = None,
) -> Recording:
    """Parse a Beat Saber XROR file into a :class:`Recording` (raw frames, all events).

    ``recording_id`` defaults to ``$id``, else the file name without extension (BOXRR names files by
    recording UUID); ``user_id`` to ``info.user.id``.
    """
    doc = decode_document(data, source)
    info = doc["info"]
    check_beat_saber(info, source)
    flags: list[str] = []
    software = info.get("software") or {}
    app = software.get("app") or {}
    activity = software.get("activity") or {}
    user = info.get("user") or {}
    devices = (info.get("hardware") or {}).get("devices") or []

    if "frames" not in doc:
        raise InputError(source, "XROR document has no 'frames'")
    frames = _decompress(doc["frames"], source, "frames")
    if frames.shape[1] != 22:
        raise InputError(source, f"frames have {frames.shape[1]} columns, Beat Saber has 22")
    keep = frames[:, 0] != -1
    dropped = int((~keep).sum())
    frames = frames[keep]

    tables: dict[str, _EventTable] = {}
    for ev in doc.get("events") or []:
        if isinstance(ev, dict) and ev.get("id"):
            tab = _EventTable(ev, source)
            tables[tab.id] = tab
            dropped += tab.dropped
    if dropped:
        flags.append(FLAG_FPZIP_FALLBACK_ROWS)

    platform, tracking, swapped = _classify_runtime_api(
        str(software.get("runtime", "")), str(software.get("api", ""))
    )
    if swapped:
        flags.append(FLAG_RUNTIME_API_SWAPPED)

    parts: list[NoteEvents] = []
    for key, etype in (("gc", EVENT_GOOD), ("bc", EVENT_BAD), ("m", EVENT_MISS), ("b", EVENT_BOMB)):
        tab = tables.get(key)
        if tab is None:
            continue
        garbage_form = etype == EVENT_BAD and not tab.has("saberSpeed") and tab.n > 0
        part = _notes_from_table(tab, etype, garbage_form)
        if garbage_form and "g" in tables and tables["g"].n == part.__len__():
            part.raw_blocks = {i: bytes(b) for i, b in enumerate(tables["g"].columns["data"])}
        parts.append(part)
    notes = NoteEvents.concat(parts)
    if len(notes) and (notes.order >= 0).all():
        notes = notes.take(np.argsort(notes.order, kind="stable"))
    else:
        notes = notes.take(np.argsort(notes.event_time, kind="stable"))
        notes.order[:] = np.arange(len(notes), dtype=np.int32)
    cut_rows = np.isin(notes.event_type, (EVENT_GOOD, EVENT_BAD)) & ~notes.garbage
    notes.saber_speed, notes.saber_speed_repaired = repair_saber_speed(notes.saber_speed, cut_rows)
    if notes.saber_speed_repaired.any():
        flags.append(FLAG_SABER_SPEED_REPAIRED)
    if notes.garbage.any():
        flags.append(FLAG_GARBAGE_BAD_CUTS)

    walls = WallHits.empty()
    if "wh" in tables and tables["wh"].n:
        t = tables["wh"]
        walls = WallHits(
            np.rint(t.f32("wallID")).astype(np.int32), t.f32("energy"), t.f32("time"), t.f32("spawnTime")
        )
    heights = Heights.empty()
    if "h" in tables and tables["h"].n:
        heights = Heights(tables["h"].f32("height"), tables["h"].f32("time"))
    pauses = Pauses.empty()
    if "p" in tables and tables["p"].n:
        pauses = Pauses(np.asarray(tables["p"].columns["duration"], np.int64), tables["p"].f32("time"))
    frame_fps = None
    if "f" in tables and tables["f"].n == len(frames):
        frame_fps = np.rint(tables["f"].f32("fps")).astype(np.int32)

    score = _activity_score(activity.get("score"))
    if score is None:
        flags.append(FLAG_NO_STORED_SCORE)
    difficulty, rank = normalise_difficulty(activity.get("difficulty", ""))
    extensions = app.get("extensions") or [{}]
    app_version = str(app.get("version", ""))
    jump = activity.get("jumpDistance")
    song_hash = str(activity.get("songHash", ""))
    return Recording(
        recording_id=recording_id or str(doc.get("$id") or recording_id_from_name(source)),
        user_id=user_id or str(user.get("id", "")),
        source="xror",
        frames=frames,
        notes=notes,
        app_version=app_version,
        game_version=split_versions(app_version),
        mod_version=str(extensions[0].get("version", "")),
        platform=platform,
        tracking_system=tracking,
        headset=str(devices[0].get("name", "")) if len(devices) > 0 else "",
        controller=str(devices[2].get("name", "")) if len(devices) > 2 else "",
        player_name=str(user.get("name", "")),
        environment=str((software.get("environment") or {}).get("name", "")),
        song_hash=song_hash,
        map_hash=normalise_hash(song_hash),
        song_name=str(activity.get("name", "")),
        mapper=str(activity.get("mapper", "")),
        difficulty=difficulty,
        difficulty_rank=rank,
        mode=str(activity.get("mode") or "Standard"),
        modifiers=parse_modifiers(activity.get("modifiers", "")),
        left_handed=str(activity.get("leftHanded", False)).lower() == "true",
        height=float(activity.get("height", 0.0) or 0.0),
        stored_score=score,
        jump_distance=None if jump is None else float(jump),
        start_time=float(activity.get("startTime", 0.0) or 0.0),
        fail_time=float(activity.get("failTime", 0.0) or 0.0),
        speed=float(activity.get("speed", 0.0) or 0.0),
        timestamp=_timestamp(info.get("timestamp")),
        frame_fps=frame_fps,
        walls=walls,
        heights=heights,
        pauses=pauses,
        qc_flags=flags,
    )


# --------------------------------------------------------------------------------------------- writer


def _binary(matrix: np.ndarray) -> bson.Binary:
    return bson.Binary(fpzip.compress(np.ascontiguousarray(matrix, dtype=np.float32)))


def _event(eid: str, attr: list[str], floats: Optional[np.ndarray], other: Optional[list]) -> dict:
    ev: dict[str, Any] = {"id": eid, "name": EVENT_TYPE_NAMES[eid], "attr": attr}
    if floats is not None and len(floats):
        ev["floatData"] = _binary(floats)
        if other:
            ev["otherData"] = other
    return ev


def _f(x: Any) -> float:
    """A float32 value as the double BSON stores (exactly the float32 value)."""
    return float(np.float32(x))


def xror_info(rec: Recording) -> dict:
    """The XROR ``info`` object of a recording (as :func:`write_xror` stores it)."""
    info: dict[str, Any] = {}
    if rec.timestamp:
        info["timestamp"] = _dt.datetime.fromtimestamp(int(rec.timestamp), _dt.timezone.utc)
    left_name = rec.controller.replace("right", "left").replace("Right", "Left").replace("RIGHT", "LEFT")
    devices = []
    for name, kind, joint in (
        (rec.headset, "HMD", "HEAD"),
        (left_name, "CONTROLLER", "HAND_LEFT"),
        (rec.controller, "CONTROLLER", "HAND_RIGHT"),
    ):
        dev: dict[str, Any] = {}
        if name:
            dev["name"] = name
        dev.update({"type": kind, "joint": joint, "axes": list(AXES)})
        devices.append(dev)
    info["hardware"] = {"devices": devices}
    app: dict[str, Any] = {"id": BEAT_SABER_APP_ID, "name": "Beat Saber"}
    if rec.app_version:
        app["version"] = rec.app_version
    app["extensions"] = [{"name": "BeatLeader", **({"version": rec.mod_version} if rec.mod_version else {})}]
    activity: dict[str, Any] = {}
    values = {
        "name": rec.song_name,
        "songHash": rec.song_hash or rec.map_hash,
        "mapper": rec.mapper,
        "difficulty": rec.difficulty,
        "score": rec.stored_score,
        "mode": rec.mode,
        "modifiers": ",".join(rec.modifiers),
        "jumpDistance": None if rec.jump_distance is None else _f(rec.jump_distance),
        "leftHanded": bool(rec.left_handed),
        "height": _f(rec.height),
        "startTime": _f(rec.start_time),
        "failTime": _f(rec.fail_time),
        "speed": _f(rec.speed),
    }
    for key, value in values.items():
        if value:  # the converter writes an attribute only if it is truthy
            activity[key] = int(value) if key == "score" else value
    env = {"name": rec.environment} if rec.environment else {}
    info["software"] = {
        "app": app,
        "environment": env,
        "activity": activity,
        "runtime": rec.platform,
        "api": rec.tracking_system,
    }
    user: dict[str, Any] = {}
    if rec.user_id:
        user["id"] = rec.user_id
    if rec.player_name:
        user["name"] = rec.player_name
    info["user"] = user
    return info


def _cut_floats(ev: NoteEvents, rows: np.ndarray, speed: np.ndarray) -> np.ndarray:
    return np.column_stack(
        [
            ev.event_time[rows], ev.spawn_time[rows], speed[rows], ev.saber_dir[rows],
            ev.time_deviation[rows], ev.cut_dir_deviation[rows], ev.cut_point[rows],
            ev.cut_normal[rows], ev.cut_distance_to_center[rows], ev.cut_angle[rows],
        ]  # fmt: skip
    ).astype(np.float32)


def write_xror(
    rec: Recording,
    add_order: bool = True,
    add_fps: bool = True,
    add_garbage: bool = True,
    include_id: bool = False,
) -> bytes:
    """Serialise a :class:`Recording` as a Beat Saber XROR file (BSON + fpzip).

    Layout of the MetaGuard converter: event types ``gc, bc, [g], m, b, wh, h, p, [f]``; Quest
    (platform ``oculus``) bad cuts keep only ``spawnTime, noteID`` and, with ``add_garbage``, their raw
    cut blocks as ``g`` events. ``add_order`` stores each note's BSOR index, ``add_fps`` the
    per-frame fps (when known), ``include_id`` the recording id as ``$id`` (BOXRR files have none).
    """
    doc: dict[str, Any] = {"$schema": SCHEMA_URL}
    if include_id:
        doc["$id"] = rec.recording_id
    doc["info"] = xror_info(rec)
    doc["frames"] = _binary(rec.frames)

    ev = rec.notes
    idx = np.arange(len(ev))
    speed = corrupt_saber_speed(ev.saber_speed, ev.saber_speed_repaired)
    quest_bc = rec.platform == "oculus" or bool(ev.garbage[ev.event_type == EVENT_BAD].any())
    order_attr = ["order"] if add_order else []

    def rows_of(etype: int) -> np.ndarray:
        return idx[ev.event_type == etype]

    def extra(i: int) -> list:
        return [int(i)] if add_order else []

    events = []
    gc = rows_of(EVENT_GOOD)
    events.append(
        _event(
            "gc",
            CUT_FLOATS + GC_OTHER + order_attr,
            _cut_floats(ev, gc, speed),
            [
                [_f(ev.before_cut_rating[i]), _f(ev.after_cut_rating[i]), int(ev.note_id[i]),
                 int(ev.saber_type[i])] + extra(i)
                for i in gc
            ],  # fmt: skip
        )
    )
    bc = rows_of(EVENT_BAD)
    garbage_event = None
    if quest_bc:
        floats = np.column_stack([ev.event_time[bc], ev.spawn_time[bc]]).astype(np.float32)
        other = [[int(ev.note_id[i])] + extra(i) for i in bc]
        events.append(_event("bc", ["spawnTime", "noteID"] + order_attr, floats, other))
        if add_garbage:
            raw = [ev.raw_blocks.get(int(i), bytes(72)) for i in bc]
            garbage_event = _event("g", ["data"], ev.event_time[bc].reshape(-1, 1), [[b] for b in raw])
            events.append(garbage_event)
    else:
        other = [
            [_f(ev.before_cut_rating[i]), _f(ev.after_cut_rating[i]), int(ev.note_id[i]),
             bool(ev.speed_ok[i]), bool(ev.direction_ok[i]), bool(ev.saber_type_ok[i]),
             bool(ev.was_cut_too_soon[i]), int(ev.saber_type[i])] + extra(i)
            for i in bc
        ]  # fmt: skip
        events.append(_event("bc", CUT_FLOATS + BC_OTHER + order_attr, _cut_floats(ev, bc, speed), other))
    for key, etype in (("m", EVENT_MISS), ("b", EVENT_BOMB)):
        rows = rows_of(etype)
        floats = np.column_stack([ev.event_time[rows], ev.spawn_time[rows]]).astype(np.float32)
        other = [[int(ev.note_id[i])] + extra(i) for i in rows]
        events.append(_event(key, ["spawnTime", "noteID"] + order_attr, floats, other))
    w = rec.walls
    events.append(
        _event(
            "wh",
            ["energy", "spawnTime", "wallID"],
            np.column_stack([w.time, w.energy, w.spawn_time, w.wall_id.astype(np.float32)]),
            None,
        )
    )
    h = rec.heights
    events.append(_event("h", ["height"], np.column_stack([h.time, h.height]), None))
    p = rec.pauses
    events.append(
        _event("p", ["duration"], p.time.reshape(-1, 1), [[int(d)] for d in p.duration])
    )
    if add_fps and rec.frame_fps is not None:
        events.append(
            _event("f", ["fps"], np.column_stack([rec.frames[:, 0], rec.frame_fps.astype(np.float32)]), None)
        )
    doc["events"] = events
    return bson.encode(doc)

"""XROR (Extended Reality Open Recording, schema v1.0.0) reader and writer for Beat Saber.

Container (docs/replay-formats.md section 1): one BSON document ``{$schema, [$id], info, frames,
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
import faulthandler
import math
import mmap
import os
import signal
import time
from typing import Any, Optional

import bson
import fpzip
import numpy as np

from robosaber.errors import InputError, NotBeatSaberError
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



#: Extension entry that marks a recording of generated (synthetic) motion.
SYNTHETIC_EXTENSION = "Robo-Saber synthetic"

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
# Decoding from a zero-padded copy keeps a truncated stream's reads inside our buffer (fpzip's C
# API takes no length); a float32 costs the decoder at most a few bytes even on garbage.
_PAD_BYTES_PER_VALUE = 8
# Bounds on what a header may claim: 32 Mi values (a 30-minute 90 Hz recording has ~3.5 Mi), and
# no more than fpzip's best ratio on constant data (~15000x) allows for the stream's size.
_MAX_VALUES = 1 << 25
_MAX_RATIO = 16384
#: Decode in a forked child by default: fpzip's decoder can crash the process on a corrupt stream
#: body (a single flipped byte is enough), which no check before decoding can rule out.
ISOLATE_FPZIP = hasattr(os, "fork")


def _fpzip_header(blob: bytes, source: str, what: str) -> tuple[int, int, int, int]:
    """``(nf, nz, ny, nx)`` from a stream's header, bounded; bad headers raise InputError."""
    if not isinstance(blob, (bytes, bytearray)):
        raise InputError(source, f"{what} is {type(blob).__name__}, not fpzip binary data")
    if bytes(blob[:4]) != b"fpy)":
        raise InputError(source, f"{what} is not an fpzip stream (no 'fpy)' header)")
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
    total = math.prod(dims)  # Python ints: four 31-bit dims overflow int64
    too_big = total > _MAX_VALUES or 4 * total > _MAX_RATIO * len(blob) + 4096
    if ftype != 0 or not 0 <= prec <= 32 or min(dims) < 1 or too_big:
        raise InputError(source, f"{what}: implausible fpzip header (type {ftype}, prec {prec}, dims {dims})")
    return dims


def _decode_into(padded: np.ndarray, out_addr: int) -> int:
    """Run fpzip's decoder on a padded stream; returns the compressed bytes it consumed (0 = error)."""
    lib = _FPZIP_C
    fpz = lib.fpzip_read_from_buffer(padded.ctypes.data)
    if not fpz:
        return 0
    try:
        if not lib.fpzip_read_header(fpz):
            return 0
        return int(lib.fpzip_read(fpz, out_addr))
    finally:
        lib.fpzip_read_close(fpz)


def fpzip_decompress_many(
    blobs: list[tuple[str, bytes]], source: str, isolate: Optional[bool] = None
) -> list[np.ndarray]:
    """Decompress fpzip float32 streams ``[(what, blob), ...]`` to ``(nf, nz, ny, nx)`` arrays, safely.

    ``fpzip.decompress`` trusts its input: it reads past the end of a truncated stream and can crash
    the process on a corrupt one. This drives the C API directly: headers are read from padded
    copies and bounded, each stream is decoded from a zero-padded buffer, and a decoder that
    consumed more bytes than the stream holds means truncation. With ``isolate`` (default
    :data:`ISOLATE_FPZIP`) all streams of the call are decoded in one forked child writing to
    shared memory, so a crash becomes an :class:`InputError` instead of killing the caller.
    """
    if _FPZIP_C is None:  # pragma: no cover - only without the exported C symbols
        out = []
        for what, blob in blobs:
            try:
                out.append(np.asarray(fpzip.decompress(bytes(blob)), dtype=np.float32))
            except Exception as exc:
                raise InputError(source, f"{what}: corrupt fpzip stream ({exc})") from exc
        return out
    global _FORK_DEADLOCKED
    isolate = ISOLATE_FPZIP if isolate is None else isolate
    dims = [_fpzip_header(blob, source, what) for what, blob in blobs]
    totals = [math.prod(d) for d in dims]
    offsets = np.concatenate([[0], np.cumsum(totals)]).astype(np.int64)
    n_blobs = len(blobs)
    if isolate:
        shm = mmap.mmap(-1, 8 * n_blobs + 4 * int(offsets[-1]) + 8)
        results = np.frombuffer(shm, np.uint64, count=n_blobs)
        values = np.frombuffer(shm, np.float32, count=int(offsets[-1]), offset=8 * n_blobs)
    else:
        results = np.zeros(n_blobs, np.uint64)
        values = np.empty(int(offsets[-1]), np.float32)

    # Buffers are prepared before any fork so the child only calls into fpzip (no allocations).
    # np.zeros maps fresh zero pages lazily: the padding costs nothing unless it is read.
    padded = []
    for k, (_, blob) in enumerate(blobs):
        buf = np.zeros(len(blob) + _PAD_BYTES_PER_VALUE * totals[k] + 4096, np.uint8)
        buf[: len(blob)] = np.frombuffer(bytes(blob), np.uint8)
        padded.append(buf)
    targets = [values.ctypes.data + 4 * int(offsets[k]) for k in range(n_blobs)]
    limits = [len(blob) for _, blob in blobs]

    def run_all() -> None:
        for k in range(n_blobs):
            used = _decode_into(padded[k], targets[k])
            results[k] = used
            if used == 0 or used > limits[k]:
                return

    if isolate and _FORK_DEADLOCKED:
        return _decompress_in_subprocess(blobs, source)
    if isolate:
        pid = os.fork()
        if pid == 0:  # child: decode, report through shared memory, never return into Python code
            code = 0
            try:
                faulthandler.disable()  # an expected crash needs no traceback on stderr
                run_all()
            except BaseException:
                code = 1
            os._exit(code)
        status = _wait_child(pid, FORK_TIMEOUT_S)
        if status is None:
            # A forked child of a multi-threaded parent (Ray, torch) can block on a lock some other
            # thread held at fork time. Never hang: from now on this process decodes in a fresh
            # interpreter instead (slower, equally crash-safe).
            _FORK_DEADLOCKED = True
            return _decompress_in_subprocess(blobs, source)
        if os.WIFSIGNALED(status) or os.WEXITSTATUS(status) != 0:
            failed = next((k for k in range(n_blobs) if results[k] == 0), n_blobs - 1)
            why = f"signal {os.WTERMSIG(status)}" if os.WIFSIGNALED(status) else "an error"
            raise InputError(source, f"{blobs[failed][0]}: fpzip decoder died with {why} on a corrupt stream")
    else:
        run_all()
    out = []
    for k, (what, blob) in enumerate(blobs):
        used = int(results[k])
        if used == 0 or used > len(blob):
            raise InputError(
                source, f"{what}: corrupt or truncated fpzip stream (decoder needed {used} of {len(blob)} bytes)"
            )
        out.append(np.array(values[offsets[k] : offsets[k + 1]]).reshape(dims[k]))
    return out


#: Seconds a forked decoder may take before it is presumed deadlocked (a 30-minute recording takes < 1 s).
FORK_TIMEOUT_S = 10.0
_FORK_DEADLOCKED = False


def _wait_child(pid: int, timeout_s: float) -> Optional[int]:
    """``waitpid`` with a timeout: the exit status, or None after killing a child that did not finish."""
    deadline = time.monotonic() + timeout_s
    delay = 0.0005
    while True:
        done, status = os.waitpid(pid, os.WNOHANG)
        if done:
            return status
        if time.monotonic() > deadline:
            os.kill(pid, signal.SIGKILL)
            os.waitpid(pid, 0)
            return None
        time.sleep(delay)
        delay = min(delay * 2, 0.05)


_SUBPROCESS_DECODER = """
import pickle, sys
from robosaber.formats import xror
blobs, source = pickle.load(sys.stdin.buffer)
try:
    out = ("ok", xror.fpzip_decompress_many(blobs, source, isolate=False))
except xror.InputError as exc:
    out = ("bad", exc.problem)
pickle.dump(out, sys.stdout.buffer)
"""


def _decompress_in_subprocess(blobs: list[tuple[str, bytes]], source: str) -> list[np.ndarray]:
    """Decode in a new interpreter (no inherited locks); a crash there is an InputError here."""
    import pickle
    import subprocess
    import sys

    proc = subprocess.run(
        [sys.executable, "-c", _SUBPROCESS_DECODER],
        input=pickle.dumps(([(w, bytes(b)) for w, b in blobs], source)),
        capture_output=True,
        timeout=300,
    )
    if proc.returncode != 0:
        raise InputError(source, f"fpzip decoder process died with code {proc.returncode} on a corrupt stream")
    kind, payload = pickle.loads(proc.stdout)
    if kind == "bad":
        raise InputError(source, payload)
    return payload


def fpzip_decompress_checked(blob: bytes, source: str, what: str, isolate: Optional[bool] = None) -> np.ndarray:
    """One stream through :func:`fpzip_decompress_many`."""
    return fpzip_decompress_many([(what, blob)], source, isolate)[0]


def _as_matrix(arr: np.ndarray, source: str, what: str) -> np.ndarray:
    """The ``[0][0]`` of a ``(1, 1, N, C)`` array as a contiguous float32 matrix."""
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

    def __init__(self, ev: dict, source: str, floats: Optional[np.ndarray]) -> None:
        self.id = str(ev.get("id", ""))
        attr = [str(a) for a in ev.get("attr", [])]
        self.attr = attr
        self.columns: dict[str, Any] = {}
        self.dropped = 0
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


def _to_int32(values: np.ndarray) -> np.ndarray:
    """Integers stored as floats (fps, wall ids) back to int32; non-finite -> 0, clipped to range."""
    v = np.nan_to_num(np.asarray(values, np.float64), nan=0.0, posinf=0.0, neginf=0.0)
    return np.rint(np.clip(v, -(2**31), 2**31 - 1)).astype(np.int32)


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


def truncated_bson(data: bytes) -> str:
    """The reason a file that starts like a BSON document is cut short, or ``""``.

    A BSON document opens with its total length (int32, little endian) and its first element's type
    byte; an XROR file is one document. When that header is plausible but the file holds fewer bytes
    than it announces (or lacks the document's closing zero byte), the file was cut short."""
    n = len(data)
    if n < 5:
        return ""
    head = bytes(data[:5])
    size = int.from_bytes(head[:4], "little", signed=True)
    if size < 5 or head[4] not in _BSON_TYPES:
        return ""
    if size > n:
        return (f"truncated XROR (BSON) document: its header says {size} bytes, the file ends after "
                f"{n} bytes ({size - n} missing)")
    if size == n and data[n - 1] != 0:
        return f"truncated XROR (BSON) document: {size} bytes but no closing zero byte at byte offset {size - 1}"
    return ""


#: BSON element type bytes (the first element of a document starts with one of them).
_BSON_TYPES = frozenset([*range(0x01, 0x14), 0x7F, 0xFF])


def decode_document(data: bytes, source: str) -> dict:
    """The BSON document of an XROR file; bad BSON raises :class:`InputError` (a file shorter than
    its own length header says where it ends)."""
    short = truncated_bson(data)
    if short:
        raise InputError(source, short)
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
    isolate_fpzip: Optional[bool] = None,
) -> Recording:
    """Parse a Beat Saber XROR file into a :class:`Recording` (raw frames, all events).

    ``recording_id`` defaults to ``$id``, else the file name without extension (BOXRR names files by
    recording UUID); ``user_id`` to ``info.user.id``. ``isolate_fpzip`` (default
    :data:`ISOLATE_FPZIP`): decode the float tables in a forked child so a corrupt stream cannot
    crash the caller (about 4 ms per file); see :func:`fpzip_decompress_many`.
    """
    doc = decode_document(data, source)
    try:
        return _read_document(doc, source, recording_id, user_id, isolate_fpzip)
    except InputError:
        raise
    except (TypeError, ValueError, AttributeError, KeyError, IndexError) as exc:
        # A well-formed BSON document with the wrong shapes inside (a string where an object belongs).
        raise InputError(source, f"malformed XROR document ({type(exc).__name__}: {exc})") from exc


def _read_document(
    doc: dict, source: str, recording_id: Optional[str], user_id: Optional[str], isolate_fpzip: Optional[bool]
) -> Recording:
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
    events = [ev for ev in (doc.get("events") or []) if isinstance(ev, dict) and ev.get("id")]
    blobs = [("frames", doc["frames"])]
    blobs += [(f"events[{ev['id']}].floatData", ev["floatData"]) for ev in events if "floatData" in ev]
    decoded = iter(fpzip_decompress_many(blobs, source, isolate_fpzip))
    frames = _as_matrix(next(decoded), source, "frames")
    if frames.shape[1] != 22:
        raise InputError(source, f"frames have {frames.shape[1]} columns, Beat Saber has 22")
    keep = frames[:, 0] != -1
    dropped = int((~keep).sum())
    frames = frames[keep]

    tables: dict[str, _EventTable] = {}
    for ev in events:
        what = f"events[{ev['id']}].floatData"
        floats = _as_matrix(next(decoded), source, what) if "floatData" in ev else None
        tab = _EventTable(ev, source, floats)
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
            _to_int32(t.f32("wallID")), t.f32("energy"), t.f32("time"), t.f32("spawnTime")
        )
    heights = Heights.empty()
    if "h" in tables and tables["h"].n:
        heights = Heights(tables["h"].f32("height"), tables["h"].f32("time"))
    pauses = Pauses.empty()
    if "p" in tables and tables["p"].n:
        pauses = Pauses(np.asarray(tables["p"].columns["duration"], np.int64), tables["p"].f32("time"))
    frame_fps = None
    if "f" in tables and tables["f"].n == len(frames):
        frame_fps = _to_int32(tables["f"].f32("fps"))

    score = _activity_score(activity.get("score"))
    if score is None:
        flags.append(FLAG_NO_STORED_SCORE)
    difficulty, rank = normalise_difficulty(activity.get("difficulty", ""))
    extensions = app.get("extensions") or [{}]
    synthetic = any(isinstance(e, dict) and e.get("name") == SYNTHETIC_EXTENSION for e in extensions)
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
        synthetic=synthetic,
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
    if rec.synthetic:
        # generated motion (scripted players, generator, tracker) says so in the file itself
        app["extensions"].append({"name": SYNTHETIC_EXTENSION})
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

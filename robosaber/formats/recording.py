"""Reading Beat Saber recordings: one entry point (:func:`read_recording`) that dispatches on the
content (BSOR magic vs BSON/XROR document), and the helpers both readers share (hash, difficulty
and modifier normalisation, the Quest saber-speed repair).

The recording types are :mod:`robosaber.game.recording`; quality control of a read recording is
:mod:`robosaber.formats.qc`; synthetic recordings are :mod:`robosaber.synthetic.recording`.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Optional, Union

import numpy as np

from robosaber.errors import InputError
from robosaber.game.objects import DIFFICULTY_RANKS, RANK_DIFFICULTIES
from robosaber.game.recording import Recording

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
    from robosaber.formats.xror import truncated_bson

    short = truncated_bson(data)
    if short:
        raise InputError(source_name, short)
    raise InputError(source_name, "neither a BSOR file (magic 69 3D 2D 44) nor a BSON/XROR document")

"""The beat-level content of one difficulty file, common to v2, v3 and v4.

The version parsers (``v2``, ``v3``, ``v4``) fill a :class:`RawDifficulty`; ``normalise`` turns it
into a :class:`robosaber.game.objects.Difficulty` (seconds, scoring types, chain links).
``robosaber.formats.mapgen`` writes the same structure back to files, so a generated spec and a
parsed file compare field by field.

Positions are the raw integers of the file (lanes 0-3 and layers 0-2 on the grid, anything else off
it, Mapping Extensions' precise values of magnitude >= 1000 included; ``robosaber.formats.maps.grid``
decodes them); walls in the unified ``(x, y, w, h)`` form (docs/map-formats.md section 9).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from robosaber.errors import InputError


@dataclass(frozen=True, slots=True)
class RawNote:
    beat: float
    x: int
    y: int
    c: int
    d: int
    a: float = 0.0


@dataclass(frozen=True, slots=True)
class RawBomb:
    beat: float
    x: int
    y: int


@dataclass(frozen=True, slots=True)
class RawWall:
    beat: float
    duration: float
    x: int
    y: int
    w: int
    h: int


@dataclass(frozen=True, slots=True)
class RawArc:
    c: int
    beat: float
    x: int
    y: int
    d: int
    tail_beat: float
    tx: int
    ty: int
    td: int
    mid_anchor: int = 0
    mu: float = 1.0
    tmu: float = 1.0


@dataclass(frozen=True, slots=True)
class RawChain:
    c: int
    beat: float
    x: int
    y: int
    d: int
    tail_beat: float
    tx: int
    ty: int
    slices: int
    squish: float


@dataclass
class RawDifficulty:
    """Objects of one difficulty in beats, plus the file's own BPM events ``(beat, bpm)``.

    ``bpm_events`` is None for files that cannot carry tempo changes (v2 < 2.5, v4), and a list
    (possibly empty) otherwise. ``njs_events`` is filled by v4.1 files only.
    """

    version: str
    notes: list[RawNote] = field(default_factory=list)
    bombs: list[RawBomb] = field(default_factory=list)
    walls: list[RawWall] = field(default_factory=list)
    arcs: list[RawArc] = field(default_factory=list)
    chains: list[RawChain] = field(default_factory=list)
    bpm_events: list[tuple[float, float]] | None = None
    #: v4.1 NJS events ``(beat, relative NJS m/s, extend, easing code)`` in file order.
    njs_events: list[tuple[float, float, bool, int]] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)


# Object customData keys that move, fake or hide objects (Noodle Extensions, v2 and v3 names).
_NOODLE_OBJECT_KEYS = frozenset(
    {
        "_position", "_definitePosition", "_scale", "_rotation", "_localRotation", "_fake",
        "_interactable", "_cutDirection", "_flip", "_animation", "_noteJumpMovementSpeed",
        "_noteJumpStartBeatOffset",
        "coordinates", "worldRotation", "localRotation", "size", "uninteractable", "flip",
        "noteJumpMovementSpeed", "noteJumpStartBeatOffset", "animation",
    }
)
_NOODLE_TOP_KEYS = frozenset({"fakeColorNotes", "fakeBombNotes", "fakeObstacles", "fakeBurstSliders"})


def check_custom_data(obj: dict[str, Any], source: str, where: str, key: str) -> None:
    """Reject an object whose customData uses Noodle Extensions' positioning keys."""
    cd = obj.get(key)
    if isinstance(cd, dict):
        bad = _NOODLE_OBJECT_KEYS.intersection(cd)
        if bad:
            raise InputError(source, f"{where} uses Noodle Extensions customData {sorted(bad)} (out of scope)")


def check_top_custom_data(doc: dict[str, Any], source: str, key: str) -> None:
    """Reject a difficulty whose top-level customData holds fake objects or animation events."""
    cd = doc.get(key)
    if not isinstance(cd, dict):
        return
    for k in sorted(_NOODLE_TOP_KEYS.intersection(cd)):
        if cd[k]:
            raise InputError(source, f"customData.{k} holds fake objects (Noodle Extensions, out of scope)")

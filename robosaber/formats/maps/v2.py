"""Difficulty files v2.0.0-2.6.0 (docs/map-formats.md section 3): ``_notes``, ``_obstacles``, ``_sliders``, ``_events``.

Tempo: type-100 events (BPM in ``_floatValue``) count from 2.5.0 on; ``_customData._BPMChanges``
are editor-only grid aids and are ignored. Obstacle ``_type`` 1000-4005000 are Mapping Extensions'
precise walls (``robosaber.formats.maps.grid.v2_precise_wall``).
"""

from __future__ import annotations

from typing import Any

from robosaber.formats.maps.fields import Fields
from robosaber.formats.maps.grid import v2_precise_wall
from robosaber.formats.maps.raw import (
    RawArc,
    RawBomb,
    RawDifficulty,
    RawNote,
    RawWall,
    check_custom_data,
    check_top_custom_data,
)

SUPPORTED_MINORS = range(0, 7)
BPM_EVENT_TYPE = 100
#: v2 obstacle ``_type`` -> (layer, height) for the fixed kinds.
WALL_TYPES = {0: (0, 5), 1: (2, 3)}
MAPPING_EXTENSIONS_MIN = 1000


def parse_v2(doc: dict[str, Any], source: str, version: str, minor: int) -> RawDifficulty:
    """Parse a v2 difficulty document into beats-level objects."""
    f = Fields(source)
    check_top_custom_data(doc, source, "_customData")
    raw = RawDifficulty(version=version, bpm_events=[] if minor >= 5 else None)
    for k, o in enumerate(f.array(doc, "_notes")):
        where = f"_notes[{k}]"
        o = f.obj(o, where)
        check_custom_data(o, source, where, "_customData")
        b = f.num(o, "_time", where)
        x = f.int(o, "_lineIndex", where)
        y = f.int(o, "_lineLayer", where)
        t = f.int(o, "_type", where)
        if t == 3:
            raw.bombs.append(RawBomb(b, x, y))
        elif t in (0, 1):
            raw.notes.append(RawNote(b, x, y, t, f.int(o, "_cutDirection", where)))
        else:
            raise f.fail(f"{where} at beat {b:g} has _type {t} (expected 0 red, 1 blue or 3 bomb)")
    for k, o in enumerate(f.array(doc, "_obstacles")):
        where = f"_obstacles[{k}]"
        o = f.obj(o, where)
        check_custom_data(o, source, where, "_customData")
        b = f.num(o, "_time", where)
        t = f.int(o, "_type", where)
        precise = v2_precise_wall(t) if t >= MAPPING_EXTENSIONS_MIN else None
        if precise is not None:
            y, h = precise  # Mapping Extensions' precise height (and start) in its own encoding
        elif t in WALL_TYPES:
            y, h = WALL_TYPES[t]
        elif t == 2:
            y, h = f.int(o, "_lineLayer", where), f.int(o, "_height", where)
        else:
            raise f.fail(
                f"{where} at beat {b:g} has _type {t} (expected 0 full, 1 crouch, 2 free, "
                f"or 1000-4005000 Mapping Extensions precise walls)"
            )
        raw.walls.append(RawWall(b, f.num(o, "_duration", where), f.int(o, "_lineIndex", where), y, f.int(o, "_width", where), h))
    for k, o in enumerate(f.array(doc, "_sliders")):
        where = f"_sliders[{k}]"
        o = f.obj(o, where)
        check_custom_data(o, source, where, "_customData")
        raw.arcs.append(
            RawArc(
                c=f.int(o, "_colorType", where),
                beat=f.num(o, "_headTime", where),
                x=f.int(o, "_headLineIndex", where),
                y=f.int(o, "_headLineLayer", where),
                d=f.int(o, "_headCutDirection", where),
                tail_beat=f.num(o, "_tailTime", where),
                tx=f.int(o, "_tailLineIndex", where),
                ty=f.int(o, "_tailLineLayer", where),
                td=f.int(o, "_tailCutDirection", where),
                mid_anchor=f.int(o, "_sliderMidAnchorMode", where),
                mu=f.num(o, "_headControlPointLengthMultiplier", where),
                tmu=f.num(o, "_tailControlPointLengthMultiplier", where),
            )
        )
    n_ignored = 0
    for k, o in enumerate(f.array(doc, "_events")):
        where = f"_events[{k}]"
        o = f.obj(o, where)
        if o.get("_type") != BPM_EVENT_TYPE:
            continue
        if raw.bpm_events is None:
            n_ignored += 1
            continue
        raw.bpm_events.append((f.num(o, "_time", where), f.num(o, "_floatValue", where)))
    if n_ignored:
        raw.warnings.append(f"{source}: {n_ignored} type-100 BPM events ignored (file version {version} < 2.5.0)")
    cd = doc.get("_customData")
    editor = cd.get("_BPMChanges") or cd.get("_bpmChanges") if isinstance(cd, dict) else None
    if editor:
        n = len(editor) if isinstance(editor, list) else 1
        raw.warnings.append(f"{source}: {n} editor-only _BPMChanges ignored (the game does not apply them)")
    raw.warnings.extend(f.warnings("objects"))
    return raw

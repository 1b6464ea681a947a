"""Difficulty files v3.0.0-3.3.0 (docs/map-formats.md section 4): ``colorNotes``, ``bombNotes``, ``obstacles``,
``sliders`` (arcs), ``burstSliders`` (chains) and ``bpmEvents``. The minors differ in lighting only."""

from __future__ import annotations

from typing import Any

from robosaber.formats.maps.fields import Fields
from robosaber.formats.maps.raw import (
    RawArc,
    RawBomb,
    RawChain,
    RawDifficulty,
    RawNote,
    RawWall,
    check_custom_data,
    check_top_custom_data,
)

SUPPORTED_MINORS = range(0, 4)


def parse_v3(doc: dict[str, Any], source: str, version: str) -> RawDifficulty:
    """Parse a v3 difficulty document into beats-level objects."""
    f = Fields(source)
    check_top_custom_data(doc, source, "customData")
    raw = RawDifficulty(version=version, bpm_events=[])

    def each(key: str):
        for k, o in enumerate(f.array(doc, key)):
            where = f"{key}[{k}]"
            o = f.obj(o, where)
            check_custom_data(o, source, where, "customData")
            yield where, o

    for w, o in each("colorNotes"):
        raw.notes.append(RawNote(f.num(o, "b", w), f.int(o, "x", w), f.int(o, "y", w), f.int(o, "c", w), f.int(o, "d", w), f.num(o, "a", w)))
    for w, o in each("bombNotes"):
        raw.bombs.append(RawBomb(f.num(o, "b", w), f.int(o, "x", w), f.int(o, "y", w)))
    for w, o in each("obstacles"):
        raw.walls.append(RawWall(f.num(o, "b", w), f.num(o, "d", w), f.int(o, "x", w), f.int(o, "y", w), f.int(o, "w", w), f.int(o, "h", w)))
    for w, o in each("sliders"):
        raw.arcs.append(
            RawArc(
                c=f.int(o, "c", w), beat=f.num(o, "b", w), x=f.int(o, "x", w), y=f.int(o, "y", w), d=f.int(o, "d", w),
                tail_beat=f.num(o, "tb", w), tx=f.int(o, "tx", w), ty=f.int(o, "ty", w), td=f.int(o, "tc", w),
                mid_anchor=f.int(o, "m", w), mu=f.num(o, "mu", w), tmu=f.num(o, "tmu", w),
            )
        )
    for w, o in each("burstSliders"):
        raw.chains.append(
            RawChain(
                c=f.int(o, "c", w), beat=f.num(o, "b", w), x=f.int(o, "x", w), y=f.int(o, "y", w), d=f.int(o, "d", w),
                tail_beat=f.num(o, "tb", w), tx=f.int(o, "tx", w), ty=f.int(o, "ty", w),
                slices=f.int(o, "sc", w), squish=f.num(o, "s", w),
            )
        )
    for k, o in enumerate(f.array(doc, "bpmEvents")):
        w = f"bpmEvents[{k}]"
        o = f.obj(o, w)
        raw.bpm_events.append((f.num(o, "b", w), f.num(o, "m", w)))
    raw.warnings.extend(f.warnings("objects"))
    return raw

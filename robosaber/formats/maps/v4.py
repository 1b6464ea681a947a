"""Difficulty files v4.0.0-4.1.0 (map-formats.md s5): objects that point into de-duplicated ``*Data`` arrays.

Every object's geometry is looked up by its own index field (``i``, ``hi``/``ti``/``ai``, ``ci``),
never by the object's position in its array: many objects share one data row. v4 files carry no
tempo; timing comes from the AudioData file (``robosaber.formats.maps.audio``).
"""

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

SUPPORTED_MINORS = range(0, 2)


def parse_v4(doc: dict[str, Any], source: str, version: str) -> RawDifficulty:
    """Parse a v4 difficulty document into beats-level objects."""
    f = Fields(source)
    check_top_custom_data(doc, source, "customData")
    raw = RawDifficulty(version=version, bpm_events=None)

    def table(key: str) -> list[dict[str, Any]]:
        rows = f.array(doc, key)
        out = []
        for k, o in enumerate(rows):
            o = f.obj(o, f"{key}[{k}]")
            check_custom_data(o, source, f"{key}[{k}]", "customData")
            out.append(o)
        return out

    def row(rows: list[dict[str, Any]], key: str, o: dict[str, Any], ikey: str, where: str) -> dict[str, Any]:
        i = f.int(o, ikey, where)
        if not 0 <= i < len(rows):
            raise f.fail(f"{where}: {ikey} = {i} points outside {key} ({len(rows)} rows)")
        return rows[i]

    notes_data = table("colorNotesData")
    bombs_data = table("bombNotesData")
    walls_data = table("obstaclesData")
    arcs_data = table("arcsData")
    chains_data = table("chainsData")

    for k, o in enumerate(table("colorNotes")):
        w = f"colorNotes[{k}]"
        r = row(notes_data, "colorNotesData", o, "i", w)
        wr = f"colorNotesData[{o.get('i')}] (used by {w})"
        raw.notes.append(RawNote(f.num(o, "b", w), f.int(r, "x", wr), f.int(r, "y", wr), f.int(r, "c", wr), f.int(r, "d", wr), f.num(r, "a", wr)))
    for k, o in enumerate(table("bombNotes")):
        w = f"bombNotes[{k}]"
        r = row(bombs_data, "bombNotesData", o, "i", w)
        wr = f"bombNotesData[{o.get('i')}] (used by {w})"
        raw.bombs.append(RawBomb(f.num(o, "b", w), f.int(r, "x", wr), f.int(r, "y", wr)))
    for k, o in enumerate(table("obstacles")):
        w = f"obstacles[{k}]"
        r = row(walls_data, "obstaclesData", o, "i", w)
        wr = f"obstaclesData[{o.get('i')}] (used by {w})"
        raw.walls.append(RawWall(f.num(o, "b", w), f.num(r, "d", wr), f.int(r, "x", wr), f.int(r, "y", wr), f.int(r, "w", wr), f.int(r, "h", wr)))
    for k, o in enumerate(table("arcs")):
        w = f"arcs[{k}]"
        h = row(notes_data, "colorNotesData", o, "hi", w)
        t = row(notes_data, "colorNotesData", o, "ti", w)
        a = row(arcs_data, "arcsData", o, "ai", w)
        wh, wt, wa = f"colorNotesData[{o.get('hi')}] (head of {w})", f"colorNotesData[{o.get('ti')}] (tail of {w})", f"arcsData[{o.get('ai')}]"
        raw.arcs.append(
            RawArc(
                c=f.int(h, "c", wh), beat=f.num(o, "hb", w), x=f.int(h, "x", wh), y=f.int(h, "y", wh), d=f.int(h, "d", wh),
                tail_beat=f.num(o, "tb", w), tx=f.int(t, "x", wt), ty=f.int(t, "y", wt), td=f.int(t, "d", wt),
                mid_anchor=f.int(a, "a", wa), mu=f.num(a, "m", wa), tmu=f.num(a, "tm", wa),
            )
        )
    for k, o in enumerate(table("chains")):
        w = f"chains[{k}]"
        h = row(notes_data, "colorNotesData", o, "i", w)
        c = row(chains_data, "chainsData", o, "ci", w)
        wh, wc = f"colorNotesData[{o.get('i')}] (head of {w})", f"chainsData[{o.get('ci')}]"
        raw.chains.append(
            RawChain(
                c=f.int(h, "c", wh), beat=f.num(o, "hb", w), x=f.int(h, "x", wh), y=f.int(h, "y", wh), d=f.int(h, "d", wh),
                tail_beat=f.num(o, "tb", w), tx=f.int(c, "tx", wc), ty=f.int(c, "ty", wc),
                slices=f.int(c, "c", wc), squish=f.num(c, "s", wc),
            )
        )
    if f.array(doc, "njsEvents"):
        raw.warnings.append(f"{source}: njsEvents present; NJS changes over time are not applied (Info NJS used)")
    raw.warnings.extend(f.warnings("objects"))
    return raw

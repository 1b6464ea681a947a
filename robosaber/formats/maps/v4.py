"""Difficulty files v4.0.0-4.1.0 (docs/map-formats.md section 5): objects that point into de-duplicated ``*Data`` arrays.

Every object's geometry is looked up by its own index field (``i``, ``hi``/``ti``/``ai``, ``ci``),
never by the object's position in its array: many objects share one data row. v4 files carry no
tempo; timing comes from the AudioData file (``robosaber.formats.maps.audio``). v4.1 ``njsEvents``
are read into ``RawDifficulty.njs_events`` (applied in ``normalise``).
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
            if type(o) is not dict:
                f.obj(o, f"{key}[{k}]")  # raises with the position
            if "customData" in o:
                check_custom_data(o, source, f"{key}[{k}]", "customData")
            out.append(o)
        return out

    def row(rows: list[dict[str, Any]], key: str, o: dict[str, Any], ikey: str, where: str) -> tuple[int, dict[str, Any]]:
        i = f.int(o, ikey, where)
        if not 0 <= i < len(rows):
            raise f.fail(f"{where}: {ikey} = {i} points outside {key} ({len(rows)} rows)")
        return i, rows[i]

    notes_data = table("colorNotesData")
    bombs_data = table("bombNotesData")
    walls_data = table("obstaclesData")
    arcs_data = table("arcsData")
    chains_data = table("chainsData")

    # Each shared data row is decoded once, however many objects point at it.
    note_rows: dict[int, tuple[int, int, int, int, float]] = {}

    def note_row(o: dict[str, Any], ikey: str, where: str) -> tuple[int, int, int, int, float]:
        i, r = row(notes_data, "colorNotesData", o, ikey, where)
        if i not in note_rows:
            wr = f"colorNotesData[{i}] (used by {where})"
            note_rows[i] = (f.int(r, "x", wr), f.int(r, "y", wr), f.int(r, "c", wr), f.int(r, "d", wr), f.num(r, "a", wr))
        return note_rows[i]

    def cached(cache: dict[int, tuple], rows: list[dict[str, Any]], key: str, o: dict[str, Any], ikey: str, where: str, decode) -> tuple:
        i, r = row(rows, key, o, ikey, where)
        if i not in cache:
            cache[i] = decode(r, f"{key}[{i}] (used by {where})")
        return cache[i]

    bomb_rows: dict[int, tuple] = {}
    wall_rows: dict[int, tuple] = {}
    arc_rows: dict[int, tuple] = {}
    chain_rows: dict[int, tuple] = {}
    for k, o in enumerate(table("colorNotes")):
        w = f"colorNotes[{k}]"
        raw.notes.append(RawNote(f.num(o, "b", w), *note_row(o, "i", w)))
    for k, o in enumerate(table("bombNotes")):
        w = f"bombNotes[{k}]"
        x, y = cached(bomb_rows, bombs_data, "bombNotesData", o, "i", w, lambda r, wr: (f.int(r, "x", wr), f.int(r, "y", wr)))
        raw.bombs.append(RawBomb(f.num(o, "b", w), x, y))
    for k, o in enumerate(table("obstacles")):
        w = f"obstacles[{k}]"
        d, x, y, ww, h = cached(
            wall_rows, walls_data, "obstaclesData", o, "i", w,
            lambda r, wr: (f.num(r, "d", wr), f.int(r, "x", wr), f.int(r, "y", wr), f.int(r, "w", wr), f.int(r, "h", wr)),
        )
        raw.walls.append(RawWall(f.num(o, "b", w), d, x, y, ww, h))
    for k, o in enumerate(table("arcs")):
        w = f"arcs[{k}]"
        hx, hy, hc, hd, _ = note_row(o, "hi", f"head of {w}")
        tx, ty, _, td, _ = note_row(o, "ti", f"tail of {w}")
        mu, tmu, mid = cached(arc_rows, arcs_data, "arcsData", o, "ai", w, lambda r, wr: (f.num(r, "m", wr), f.num(r, "tm", wr), f.int(r, "a", wr)))
        raw.arcs.append(RawArc(hc, f.num(o, "hb", w), hx, hy, hd, f.num(o, "tb", w), tx, ty, td, mid, mu, tmu))
    for k, o in enumerate(table("chains")):
        w = f"chains[{k}]"
        hx, hy, hc, hd, _ = note_row(o, "i", f"head of {w}")
        tx, ty, sc, sq = cached(
            chain_rows, chains_data, "chainsData", o, "ci", w,
            lambda r, wr: (f.int(r, "tx", wr), f.int(r, "ty", wr), f.int(r, "c", wr), f.num(r, "s", wr)),
        )
        raw.chains.append(RawChain(hc, f.num(o, "hb", w), hx, hy, hd, f.num(o, "tb", w), tx, ty, sc, sq))
    raw.njs_events = _njs_events(f, table, row)
    raw.warnings.extend(f.warnings("objects"))
    return raw


def _njs_events(f: Fields, table, row) -> list[tuple[float, float, bool, int]]:
    """v4.1 ``njsEvents`` (``b``, ``i``) joined to ``njsEventData`` (``p`` extend, ``e`` easing, ``d``
    NJS change relative to Info, m/s), in file order."""
    data = table("njsEventData")
    out = []
    for k, o in enumerate(table("njsEvents")):
        w = f"njsEvents[{k}]"
        _, r = row(data, "njsEventData", o, "i", w)
        wr = f"njsEventData (used by {w})"
        out.append((f.num(o, "b", w), f.num(r, "d", wr), f.int(r, "p", wr) > 0, f.int(r, "e", wr)))
    return out

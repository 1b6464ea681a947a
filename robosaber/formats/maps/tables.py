"""``map_tables``: a :class:`BeatMap` as three pyarrow tables (maps, difficulties, map_objects).

The schemas are module constants so the lake can register them. Units: seconds, beats, metres, NJS
in m/s; lanes 0-3, layers 0-2; wall width in lanes and height in layers. Columns that do not apply
to a row's kind are null (e.g. ``colour`` of a wall, ``width`` of a note).
"""

from __future__ import annotations

import numpy as np
import pyarrow as pa

from robosaber.game.jump import jump_params
from robosaber.game.objects import BeatMap, Difficulty, NoteKind
from robosaber.game.scoring import max_score

MAPS_SCHEMA = pa.schema(
    [
        pa.field("map_hash", pa.string(), nullable=False),
        pa.field("song_name", pa.string()),
        pa.field("song_sub_name", pa.string()),
        pa.field("song_author", pa.string()),
        pa.field("mapper", pa.string()),
        pa.field("bpm", pa.float64()),
        pa.field("duration_s", pa.float64()),
        pa.field("info_version", pa.string()),
        pa.field("source", pa.string()),
        pa.field("synthetic", pa.bool_()),
        pa.field("n_difficulties", pa.int32()),
    ]
)

DIFFICULTIES_SCHEMA = pa.schema(
    [
        pa.field("map_hash", pa.string(), nullable=False),
        pa.field("characteristic", pa.string(), nullable=False),
        pa.field("difficulty", pa.string(), nullable=False),
        pa.field("rank", pa.int32()),
        pa.field("filename", pa.string()),
        pa.field("version", pa.string()),
        pa.field("njs", pa.float64()),
        pa.field("njs_offset", pa.float64()),
        pa.field("half_jump_beats", pa.float64()),
        pa.field("jump_distance_m", pa.float64()),
        pa.field("reaction_time_s", pa.float64()),
        pa.field("n_notes", pa.int32()),
        pa.field("n_bombs", pa.int32()),
        pa.field("n_walls", pa.int32()),
        pa.field("n_arcs", pa.int32()),
        pa.field("n_chains", pa.int32()),
        pa.field("nps", pa.float64()),
        pa.field("max_score", pa.int64()),
        pa.field("is_standard", pa.bool_()),
        pa.field("warnings", pa.list_(pa.string())),
    ]
)

MAP_OBJECTS_SCHEMA = pa.schema(
    [
        pa.field("map_hash", pa.string(), nullable=False),
        pa.field("characteristic", pa.string(), nullable=False),
        pa.field("difficulty", pa.string(), nullable=False),
        pa.field("kind", pa.string(), nullable=False),
        pa.field("time_s", pa.float64(), nullable=False),
        pa.field("beat", pa.float64(), nullable=False),
        pa.field("lane", pa.int8()),
        pa.field("layer", pa.int8()),
        pa.field("colour", pa.int8()),
        pa.field("direction", pa.int8()),
        pa.field("angle", pa.float32()),
        pa.field("duration_s", pa.float64()),
        pa.field("width", pa.int8()),
        pa.field("height", pa.int8()),
        pa.field("scoring_type", pa.int8()),
        pa.field("note_id", pa.int64()),
    ]
)


def difficulty_max_score(d: Difficulty) -> int:
    """Max score of a difficulty (colour notes, chain heads and links, arc-modified notes)."""
    return max_score(d.notes.time_s, d.notes.scoring_type)


def notes_per_second(d: Difficulty) -> float:
    """Colour notes (chain links excluded) per second between the first and last of them; 0 if < 2."""
    t = d.notes.time_s[d.notes.kind == NoteKind.NOTE]
    if len(t) < 2 or t[-1] <= t[0]:
        return 0.0
    return float(len(t) / (t[-1] - t[0]))


def map_tables(beatmap: BeatMap) -> dict[str, pa.Table]:
    """The map's rows for the ``maps``, ``difficulties`` and ``map_objects`` tables."""
    h = beatmap.hash
    maps = pa.Table.from_pylist(
        [
            {
                "map_hash": h,
                "song_name": beatmap.song_name,
                "song_sub_name": beatmap.song_sub_name,
                "song_author": beatmap.song_author,
                "mapper": beatmap.mapper,
                "bpm": beatmap.bpm,
                "duration_s": beatmap.duration_s,
                "info_version": beatmap.info_version,
                "source": beatmap.source,
                "synthetic": beatmap.synthetic,
                "n_difficulties": len(beatmap.difficulties),
            }
        ],
        schema=MAPS_SCHEMA,
    )
    rows = []
    for d in beatmap.difficulties:
        jp = jump_params(d.bpm, d.njs, d.njs_offset, d.difficulty, "game")
        rows.append(
            {
                "map_hash": h,
                "characteristic": d.characteristic,
                "difficulty": d.difficulty,
                "rank": d.rank,
                "filename": d.filename,
                "version": d.version,
                "njs": d.njs,
                "njs_offset": d.njs_offset,
                "half_jump_beats": jp.half_jump_beats,
                "jump_distance_m": jp.jump_distance_m,
                "reaction_time_s": jp.reaction_time_s,
                "n_notes": int(np.sum(d.notes.kind == NoteKind.NOTE)),
                "n_bombs": len(d.bombs),
                "n_walls": len(d.walls),
                "n_arcs": len(d.arcs),
                "n_chains": len(d.chains),
                "nps": notes_per_second(d),
                "max_score": difficulty_max_score(d),
                "is_standard": d.is_standard,
                "warnings": list(d.warnings),
            }
        )
    difficulties = pa.Table.from_pylist(rows, schema=DIFFICULTIES_SCHEMA)
    parts = [_objects(h, d) for d in beatmap.difficulties]
    objects = pa.concat_tables(parts) if parts else MAP_OBJECTS_SCHEMA.empty_table()
    return {"maps": maps, "difficulties": difficulties, "map_objects": objects}


def _col(values: np.ndarray, mask: np.ndarray, typ: pa.DataType) -> pa.Array:
    return pa.array(values, type=typ, mask=mask)


def _objects(h: str, d: Difficulty) -> pa.Table:
    n, b, w = d.notes, d.bombs, d.walls
    nn, nb, nw = len(n), len(b), len(w)
    total = nn + nb + nw
    kind_names = np.array(["note", "chain_link"])
    kinds = np.concatenate(
        [kind_names[(n.kind == NoteKind.CHAIN_LINK).astype(int)], np.full(nb, "bomb"), np.full(nw, "wall")]
    ).astype(object)
    time_s = np.concatenate([n.time_s, b.time_s, w.time_s])
    beat = np.concatenate([n.beat, b.beat, w.beat])
    lane = np.concatenate([n.lane, b.lane, w.lane])
    layer = np.concatenate([n.layer, b.layer, w.layer])
    z_i, z_f = np.zeros(nb + nw, dtype=np.int64), np.zeros(nb + nw)
    not_note = np.concatenate([np.zeros(nn, bool), np.ones(nb + nw, bool)])
    not_wall = np.concatenate([np.ones(nn + nb, bool), np.zeros(nw, bool)])
    order = np.argsort(time_s, kind="stable")

    def col(values: np.ndarray, mask: np.ndarray, typ: pa.DataType) -> pa.Array:
        return _col(np.asarray(values)[order], mask[order], typ)

    table = pa.table(
        {
            "map_hash": pa.array([h] * total, pa.string()),
            "characteristic": pa.array([d.characteristic] * total, pa.string()),
            "difficulty": pa.array([d.difficulty] * total, pa.string()),
            "kind": pa.array(kinds[order], pa.string()),
            "time_s": pa.array(time_s[order], pa.float64()),
            "beat": pa.array(beat[order], pa.float64()),
            "lane": pa.array(lane[order].astype(np.int8), pa.int8()),
            "layer": pa.array(layer[order].astype(np.int8), pa.int8()),
            "colour": col(np.concatenate([n.colour, z_i]).astype(np.int8), not_note, pa.int8()),
            "direction": col(np.concatenate([n.direction, z_i]).astype(np.int8), not_note, pa.int8()),
            "angle": col(np.concatenate([n.angle, z_f]).astype(np.float32), not_note, pa.float32()),
            "duration_s": col(np.concatenate([np.zeros(nn + nb), w.duration_s]), not_wall, pa.float64()),
            "width": col(np.concatenate([np.zeros(nn + nb, np.int8), w.width.astype(np.int8)]), not_wall, pa.int8()),
            "height": col(np.concatenate([np.zeros(nn + nb, np.int8), w.height.astype(np.int8)]), not_wall, pa.int8()),
            "scoring_type": col(np.concatenate([n.scoring_type, z_i]).astype(np.int8), not_note, pa.int8()),
            "note_id": col(np.concatenate([n.note_id, z_i]).astype(np.int64), not_note, pa.int64()),
        },
        schema=MAP_OBJECTS_SCHEMA,
    )
    return table

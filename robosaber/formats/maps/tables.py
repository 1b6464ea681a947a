"""``map_tables``: a :class:`BeatMap` as three pyarrow tables (maps, difficulties, map_objects).

The schemas are module constants so the lake can register them. Units: seconds, beats, metres, NJS
in m/s; lanes 0-3, layers 0-2 on the grid (any integer off it: ``lane`` / ``layer`` are whole cells,
``lane_pos`` / ``layer_pos`` exact positions, Mapping Extensions' precise ones included); wall width
in lanes and height in layers (``width`` / ``height`` whole, ``width_lanes`` / ``height_layers``
exact). ``njs`` and ``reaction_time_s`` of an object are its own (map v4.1 NJS events change them
through the song). Columns that do not apply to a row's kind are null (e.g. ``colour`` of a wall,
``width`` of a note).

Schema version 2 (map_objects and difficulties): objects off the grid, per-object NJS and
reaction time, and the per-difficulty counts ``n_out_of_grid`` and ``n_njs_events``.
"""

from __future__ import annotations

import numpy as np
import pyarrow as pa

from robosaber.game.jump import jump_params
from robosaber.game.njs_events import half_jump_s
from robosaber.game.objects import BeatMap, Difficulty, NoteKind, lane_positions, layer_positions, object_njs, wall_sizes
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
        pa.field("n_out_of_grid", pa.int32()),
        pa.field("n_njs_events", pa.int32()),
        pa.field("njs_min", pa.float64()),
        pa.field("njs_max", pa.float64()),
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
        pa.field("lane", pa.int32()),
        pa.field("layer", pa.int32()),
        pa.field("colour", pa.int8()),
        pa.field("direction", pa.int8()),
        pa.field("angle", pa.float32()),
        pa.field("duration_s", pa.float64()),
        pa.field("width", pa.int32()),
        pa.field("height", pa.int32()),
        pa.field("scoring_type", pa.int8()),
        pa.field("note_id", pa.int64()),
        pa.field("lane_pos", pa.float64()),
        pa.field("layer_pos", pa.float64()),
        pa.field("width_lanes", pa.float64()),
        pa.field("height_layers", pa.float64()),
        pa.field("njs", pa.float64()),
        pa.field("reaction_time_s", pa.float64()),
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
        njs_all = np.concatenate([object_njs(o, d.njs) for o in (d.notes, d.bombs, d.walls)])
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
                "n_out_of_grid": d.n_out_of_grid,
                "n_njs_events": len(d.njs_events),
                "njs_min": float(njs_all.min()) if len(njs_all) else d.njs,
                "njs_max": float(njs_all.max()) if len(njs_all) else d.njs,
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
    lane_pos = np.concatenate([lane_positions(o) for o in (n, b, w)])
    layer_pos = np.concatenate([layer_positions(o) for o in (n, b, w)])
    width_lanes, height_layers = wall_sizes(w)
    njs = np.concatenate([object_njs(o, d.njs) for o in (n, b, w)])
    base_rt = jump_params(d.bpm, d.njs, d.njs_offset, d.difficulty, "game").reaction_time_s
    z_i, z_f = np.zeros(nb + nw, dtype=np.int64), np.zeros(nb + nw)
    not_note = np.concatenate([np.zeros(nn, bool), np.ones(nb + nw, bool)])
    not_wall = np.concatenate([np.ones(nn + nb, bool), np.zeros(nw, bool)])
    order = np.argsort(time_s, kind="stable")

    def col(values: np.ndarray, mask: np.ndarray, typ: pa.DataType) -> pa.Array:
        return _col(np.asarray(values)[order], mask[order], typ)

    def wall_col(values: np.ndarray, typ: pa.DataType, dtype: type) -> pa.Array:
        return col(np.concatenate([np.zeros(nn + nb, dtype), np.asarray(values, dtype)]), not_wall, typ)

    table = pa.table(
        {
            "map_hash": pa.array([h] * total, pa.string()),
            "characteristic": pa.array([d.characteristic] * total, pa.string()),
            "difficulty": pa.array([d.difficulty] * total, pa.string()),
            "kind": pa.array(kinds[order], pa.string()),
            "time_s": pa.array(time_s[order], pa.float64()),
            "beat": pa.array(beat[order], pa.float64()),
            "lane": pa.array(lane[order].astype(np.int32), pa.int32()),
            "layer": pa.array(layer[order].astype(np.int32), pa.int32()),
            "colour": col(np.concatenate([n.colour, z_i]).astype(np.int8), not_note, pa.int8()),
            "direction": col(np.concatenate([n.direction, z_i]).astype(np.int8), not_note, pa.int8()),
            "angle": col(np.concatenate([n.angle, z_f]).astype(np.float32), not_note, pa.float32()),
            "duration_s": col(np.concatenate([np.zeros(nn + nb), w.duration_s]), not_wall, pa.float64()),
            "width": wall_col(w.width, pa.int32(), np.int32),
            "height": wall_col(w.height, pa.int32(), np.int32),
            "scoring_type": col(np.concatenate([n.scoring_type, z_i]).astype(np.int8), not_note, pa.int8()),
            "note_id": col(np.concatenate([n.note_id, z_i]).astype(np.int64), not_note, pa.int64()),
            "lane_pos": pa.array(lane_pos[order], pa.float64()),
            "layer_pos": pa.array(layer_pos[order], pa.float64()),
            "width_lanes": wall_col(width_lanes, pa.float64(), np.float64),
            "height_layers": wall_col(height_layers, pa.float64(), np.float64),
            "njs": pa.array(njs[order], pa.float64()),
            "reaction_time_s": pa.array(half_jump_s(base_rt, d.njs, njs)[order], pa.float64()),
        },
        schema=MAP_OBJECTS_SCHEMA,
    )
    return table

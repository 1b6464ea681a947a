"""Map tables: ``maps``, ``difficulties``, ``map_objects`` (columns from the map reader's schemas)."""

from __future__ import annotations

from robosaber.formats.maps import DIFFICULTIES_SCHEMA, MAP_OBJECTS_SCHEMA, MAPS_SCHEMA
from schemas.registry import TableSchema, register

MAPS = register(
    TableSchema(
        name="maps",
        version=1,
        schema=MAPS_SCHEMA,
        key=("map_hash",),
        description="One row per map (BeatSaver version hash): song, artist, mapper, BPM, duration, source.",
    )
)
DIFFICULTIES = register(
    TableSchema(
        name="difficulties",
        version=2,
        schema=DIFFICULTIES_SCHEMA,
        key=("map_hash", "characteristic", "difficulty"),
        description=(
            "One row per playable difficulty: NJS, jump timing, object counts, notes/s, max score, "
            "objects off the 4x3 grid and v4.1 NJS events (v2)."
        ),
    )
)
MAP_OBJECTS = register(
    TableSchema(
        name="map_objects",
        version=2,
        schema=MAP_OBJECTS_SCHEMA,
        key=("map_hash", "characteristic", "difficulty", "kind", "time_s"),
        description=(
            "Every note, chain link, bomb and wall of every difficulty, times in seconds and beats; exact "
            "positions off the grid, per-object NJS and reaction time (v2)."
        ),
    )
)

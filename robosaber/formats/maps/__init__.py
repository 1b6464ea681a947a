"""Beat Saber map reading (Info v2/v4, difficulty v2/v3/v4, audio data) into the normalised model.

Public API: :func:`read_map` (zip or folder -> :class:`robosaber.game.objects.BeatMap`),
:func:`map_tables` (BeatMap -> three pyarrow tables) and the arrow schemas ``MAPS_SCHEMA``,
``DIFFICULTIES_SCHEMA``, ``MAP_OBJECTS_SCHEMA``.
"""

from robosaber.formats.maps.hashing import beatsaver_hash, normalise_hash
from robosaber.formats.maps.reader import parse_difficulty, read_map
from robosaber.formats.maps.tables import (
    DIFFICULTIES_SCHEMA,
    MAP_OBJECTS_SCHEMA,
    MAPS_SCHEMA,
    difficulty_max_score,
    map_tables,
    notes_per_second,
)

__all__ = [
    "read_map",
    "parse_difficulty",
    "map_tables",
    "MAPS_SCHEMA",
    "DIFFICULTIES_SCHEMA",
    "MAP_OBJECTS_SCHEMA",
    "difficulty_max_score",
    "notes_per_second",
    "beatsaver_hash",
    "normalise_hash",
]

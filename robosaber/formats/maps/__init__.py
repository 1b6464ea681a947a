"""Beat Saber map reading (Info v2/v4, difficulty v2/v3/v4, audio data) into the normalised model.

Public API: :func:`read_map` (zip or folder -> :class:`robosaber.game.objects.BeatMap`),
:func:`map_tables` (BeatMap -> three pyarrow tables) and the arrow schemas ``MAPS_SCHEMA``,
``DIFFICULTIES_SCHEMA``, ``MAP_OBJECTS_SCHEMA``.

The table names load ``robosaber.formats.maps.tables`` (and pyarrow) on first use only, so reading
maps needs no pyarrow (GPU machines run the players and the generator with torch alone).
"""

from robosaber.formats.maps.hashing import beatsaver_hash, normalise_hash
from robosaber.formats.maps.reader import parse_difficulty, read_map

_TABLE_NAMES = ("DIFFICULTIES_SCHEMA", "MAP_OBJECTS_SCHEMA", "MAPS_SCHEMA", "difficulty_max_score", "map_tables",
                "notes_per_second")


def __getattr__(name: str):
    if name in _TABLE_NAMES:
        from robosaber.formats.maps import tables

        return getattr(tables, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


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

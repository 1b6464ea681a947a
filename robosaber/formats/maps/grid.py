"""Raw grid values of a map file -> positions in lane and layer units (docs/map-formats.md section 9).

Vanilla v2, v3 and v4 files store lanes (``x`` / ``_lineIndex``) and layers (``y`` /
``_lineLayer``) as plain integers, and the game draws an object wherever its integer says, also
outside the 4 x 3 grid (walls at lane -1 or 4 are common). Mapping Extensions' precise placement
uses values of magnitude 1000 and more, as its source (Kylemc1413/MappingExtensions,
``PrecisionPlacementPatches.cs`` and ``PreciseWallAdjustementsPatches.cs``) decodes them:

* lane: ``v >= 1000`` is lane ``v/1000 - 1``; ``v <= -1000`` is lane ``v/1000 + 1`` (1000 and
  -1000 are both the leftmost lane, 2000 is lane 1, -2000 lane -1);
* layer: ``|v| >= 1000`` is layer ``v/1000 - 1`` (the mod's height rule shifts negative layers the
  same way as positive ones, unlike lanes);
* wall width: ``v >= 1000`` is ``(v - 1000)/1000`` lanes, ``v <= -1000`` is ``(v + 1000)/1000``;
* wall height: ``v >= 1000`` is ``(v - 1000)/1000`` layers, ``v <= -1000`` is ``(v + 2000)/1000``;
* v2 wall ``_type`` 1000-4000 (precise height) and 4001-4005000 (precise height and start): see
  :func:`v2_precise_wall`, which returns the layer and height in the same encoding.

Positions are floats (lane 0 is the player's far left, layer 0 the bottom row); the cell of an
object is its position rounded to the nearest integer. An object is **out of grid** when it does
not sit exactly on the 4 x 3 grid (:func:`off_grid_cells`, :func:`off_grid_walls`).
"""

from __future__ import annotations

import numpy as np

#: Magnitude from which Mapping Extensions reads a value as precise (thousandths).
PRECISE = 1000
GRID_LANES = 4
GRID_LAYERS = 3
#: Tallest wall of the grid, in layers (a full-height wall).
GRID_WALL_LAYERS = 5
#: v2 wall ``_type`` ranges of Mapping Extensions' precise walls.
V2_PRECISE_HEIGHT = (1000, 4000)
V2_PRECISE_HEIGHT_START = (4001, 4_005_000)


def _arr(v: object) -> np.ndarray:
    return np.asarray(v, dtype=np.float64)


def lane_position(raw: object) -> np.ndarray:
    """Lane position (lane units, float) of raw lane values, Mapping Extensions precise ones decoded."""
    v = _arr(raw)
    return np.where(v >= PRECISE, v / 1000.0 - 1.0, np.where(v <= -PRECISE, v / 1000.0 + 1.0, v))


def layer_position(raw: object) -> np.ndarray:
    """Layer position (layer units, float) of raw layer values, precise ones decoded."""
    v = _arr(raw)
    return np.where(np.abs(v) >= PRECISE, v / 1000.0 - 1.0, v)


def wall_width(raw: object) -> np.ndarray:
    """Wall width in lanes (float) of raw widths, precise ones decoded."""
    v = _arr(raw)
    return np.where(v >= PRECISE, (v - 1000.0) / 1000.0, np.where(v <= -PRECISE, (v + 1000.0) / 1000.0, v))


def wall_height(raw: object) -> np.ndarray:
    """Wall height in layers (float) of raw heights, precise ones decoded."""
    v = _arr(raw)
    return np.where(v >= PRECISE, (v - 1000.0) / 1000.0, np.where(v <= -PRECISE, (v + 2000.0) / 1000.0, v))


def is_precise(raw: object) -> np.ndarray:
    """Which raw values are Mapping Extensions precise values (``|v| >= 1000``)."""
    return np.abs(_arr(raw)) >= PRECISE


def v2_precise_wall(wall_type: int) -> tuple[int, int] | None:
    """``(layer, height)`` raw values (precise encoding) of a v2 Mapping Extensions wall ``_type``, or
    None outside the mod's ranges.

    1000-4000: height ``type - 1000`` thousandths of 5 layers from the bottom; 4001-4005000:
    ``type - 4001 = height * 1000 + start``, height in thousandths of 5 layers, start in units of
    1/750 of 5 layers. The integer truncations are the mod's.
    """
    if V2_PRECISE_HEIGHT_START[0] <= wall_type <= V2_PRECISE_HEIGHT_START[1]:
        t = wall_type - V2_PRECISE_HEIGHT_START[0]
        height, start = t // 1000, t % 1000
    elif V2_PRECISE_HEIGHT[0] <= wall_type <= V2_PRECISE_HEIGHT[1]:
        height, start = wall_type - V2_PRECISE_HEIGHT[0], 0
    else:
        return None
    return int(start / 750.0 * 5 * 1000 + 1334), int(height / 1000.0 * 5 * 1000 + 1000)


def cells(pos: np.ndarray) -> np.ndarray:
    """Nearest integer cell (int32) of positions."""
    return np.rint(np.asarray(pos, dtype=np.float64)).astype(np.int32)


def _on_integer(p: np.ndarray) -> np.ndarray:
    return p == np.rint(p)


def off_grid_cells(lane_pos: np.ndarray, layer_pos: np.ndarray) -> np.ndarray:
    """Objects (notes, bombs, arc or chain ends) not exactly on one of the 12 cells."""
    x, y = _arr(lane_pos), _arr(layer_pos)
    on = _on_integer(x) & _on_integer(y) & (x >= 0) & (x <= GRID_LANES - 1) & (y >= 0) & (y <= GRID_LAYERS - 1)
    return ~on


def off_grid_walls(lane_pos: np.ndarray, layer_pos: np.ndarray, width: np.ndarray, height: np.ndarray) -> np.ndarray:
    """Walls whose footprint leaves lanes 0-3 (either edge), whose bottom layer is not 0-2, whose height
    is outside 0-5 layers, or that sit between cells (precise placement or size)."""
    x, y, w, h = _arr(lane_pos), _arr(layer_pos), _arr(width), _arr(height)
    whole = _on_integer(x) & _on_integer(y) & _on_integer(w) & _on_integer(h)
    left, right = np.minimum(x, x + w), np.maximum(x, x + w)
    inside = (left >= 0) & (right <= GRID_LANES) & (y >= 0) & (y <= GRID_LAYERS - 1) & (h >= 0) & (h <= GRID_WALL_LAYERS)
    return ~(whole & inside)

"""Where the scripted player expects objects to be (TorchSaber frame, metres, seconds).

The player plans for the ``game`` geometry of docs/beatsaber.md section 2 with its own height, which is
within a few centimetres of the ``torchsaber`` grid for a 1.5 m head height and inside the cut boxes
for any adult height:

* lane centre ``y = 0.6 * (1.5 - lane)`` (+y is the player's left),
* hit height ``(0.85, 1.40, 1.90)[layer] + jumpOffsetY(height)``,
  ``jumpOffsetY = clamp((height - 1.8) / 2, -0.2, 0.6)``,
* forward distance at the hit ``NOTE_FORWARD_M`` = 0.9 (SimSaber's game value and the torchsaber
  ``x_offset``); an object with time to arrival ``dt`` is at ``x = NOTE_FORWARD_M + dt * NJS``.

``height`` is the player-height setting of the game; the head (HMD) sits ``HEAD_TO_HEIGHT_M`` below it
(the game's automatic height adds 0.1 m to the HMD height).
"""

from __future__ import annotations

import numpy as np

from robosaber.game.objects import Difficulty, lane_positions, layer_positions, wall_sizes

NOTE_FORWARD_M = 0.9
LANE_WIDTH_M = 0.6
LAYER_HEIGHTS_M = (0.85, 1.40, 1.90)
FLOOR_HEIGHTS_M = (0.25, 0.85, 1.45)
HEAD_TO_HEIGHT_M = 0.1
#: Game fallback NJS (m/s) per difficulty rank when a map says 0 (docs/beatsaber.md section 4).
FALLBACK_NJS = {1: 10.0, 3: 10.0, 5: 10.0, 7: 12.0, 9: 16.0}

#: Cut direction code -> unit vector (y, z) in the TorchSaber frame; 8 (dot) -> (0, 0).
CUT_DIR_YZ = np.array(
    [
        [0.0, 1.0],
        [0.0, -1.0],
        [1.0, 0.0],
        [-1.0, 0.0],
        [0.7071067811865476, 0.7071067811865476],
        [-0.7071067811865476, 0.7071067811865476],
        [0.7071067811865476, -0.7071067811865476],
        [-0.7071067811865476, -0.7071067811865476],
        [0.0, 0.0],
    ]
)
DOT = 8


def jump_offset_y(height: float) -> float:
    """The game's ``jumpOffsetY`` (m) for a player height setting (m)."""
    return float(min(max((height - 1.8) * 0.5, -0.2), 0.6))


def head_height(height: float) -> float:
    """Neutral HMD height (m above the floor) of a player with this height setting."""
    return float(height) - HEAD_TO_HEIGHT_M


def lane_y(lane: np.ndarray) -> np.ndarray:
    """Lateral centre (m, +y left) of lanes (any real lane index)."""
    return LANE_WIDTH_M * (1.5 - np.asarray(lane, dtype=np.float64))


def layer_z(layer: np.ndarray, height: float) -> np.ndarray:
    """Hit height (m) of layer positions for a player height; off rows 0-2 they continue linearly
    from the upper two rows, as the game places extra and precise layers."""
    layer = np.asarray(layer, dtype=np.float64)
    h = np.asarray(LAYER_HEIGHTS_M)
    # the game's rule off rows 0-2 (extra layers and Mapping Extensions' precise ones): 1.40 + 0.5 (layer - 1)
    on_row = (layer == np.rint(layer)) & (layer >= 0) & (layer <= 2)
    z = np.where(on_row, h[np.clip(np.rint(layer), 0, 2).astype(np.int64)], h[1] + (layer - 1.0) * (h[2] - h[1]))
    return z + jump_offset_y(height)


def note_positions(lane: np.ndarray, layer: np.ndarray, height: float) -> np.ndarray:
    """``(N, 3)`` note centres at their hit times (TorchSaber frame, head at the origin laterally)."""
    lane = np.asarray(lane)
    out = np.empty((lane.shape[0], 3))
    out[:, 0] = NOTE_FORWARD_M
    out[:, 1] = lane_y(lane)
    out[:, 2] = layer_z(layer, height)
    return out


def cut_directions(direction: np.ndarray, angle_deg: np.ndarray | None = None) -> np.ndarray:
    """``(N, 3)`` unit cut directions (x = 0) for codes 0-7; dots (8) and unknown codes give zeros.

    ``angle_deg`` is the v3/v4 counter-clockwise angle offset as seen by the player; in the TorchSaber
    frame (y left, z up, viewed from behind the player) counter-clockwise is a rotation from +z toward
    +y, i.e. positive about +x.
    """
    code = np.asarray(direction, dtype=np.int64)
    ok = (code >= 0) & (code <= 7)
    yz = np.zeros((code.shape[0], 2))
    yz[ok] = CUT_DIR_YZ[code[ok]]
    if angle_deg is not None:
        a = np.deg2rad(np.asarray(angle_deg, dtype=np.float64))
        c, s = np.cos(a), np.sin(a)
        # Unity ccw rotation of (ux, uy) with ux = -y, uy = z (section 1) gives these two lines.
        y = c * yz[:, 0] + s * yz[:, 1]
        z = -s * yz[:, 0] + c * yz[:, 1]
        yz = np.stack([y, z], axis=1)
    out = np.zeros((code.shape[0], 3))
    out[:, 1:] = yz
    return out


def effective_njs(difficulty: Difficulty) -> float:
    """Note jump speed (m/s): the map's, or the game's fallback for its rank when 0 or missing."""
    if difficulty.njs and difficulty.njs > 0:
        return float(difficulty.njs)
    return FALLBACK_NJS.get(int(difficulty.rank), 16.0)


def wall_boxes(difficulty: Difficulty, height: float) -> np.ndarray:
    """``(W, 4)`` wall extents ``(y_min, y_max, z_min, z_max)`` (m), game rule set, this height.

    Lateral: from the left edge of lane ``lane`` (``y = 0.6 * (2 - lane)``) ``0.6 * width`` toward -y.
    Vertical: bottom ``floor(layer) - 0.15 + jumpOffsetY`` (>= 0.1), height ``min(0.6 h, 3.1 - bottom)``.
    Negative widths or heights (mapping extensions) are mirrored so the box is never inverted.
    """
    w = difficulty.walls
    lane = lane_positions(w)
    layer = layer_positions(w)
    width, hgt = wall_sizes(w)
    y_a = LANE_WIDTH_M * (2.0 - lane)
    y_b = y_a - width * LANE_WIDTH_M
    # off rows 0-2 (extra and precise layers) the floor heights continue linearly
    f = np.asarray(FLOOR_HEIGHTS_M)
    on_row = (layer == np.rint(layer)) & (layer >= 0) & (layer <= 2)
    floor = np.where(on_row, f[np.clip(np.rint(layer), 0, 2).astype(np.int64)], f[1] + (layer - 1.0) * (f[2] - f[1]))
    bottom = np.maximum(floor - 0.15 + jump_offset_y(height), 0.1)
    top = bottom + np.minimum(hgt * 0.6, 3.1 - bottom)
    return np.stack(
        [np.minimum(y_a, y_b), np.maximum(y_a, y_b), np.minimum(bottom, top), np.maximum(bottom, top)], axis=1
    )

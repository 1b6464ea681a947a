"""Object placement on the 4x3 grid and off it, jump arcs and wall boxes (docs/beatsaber.md sections 2-5).

Lanes and layers are positions in lane / layer units (floats): whole cells of the grid, lanes
below 0 or above 3 and layers outside 0-2, and Mapping Extensions' precise positions between cells
all have their real geometry (``robosaber.game.objects.lane_positions``).

TorchSaber frame: +x forward (toward the incoming notes), +y left, +z up, metres; times in seconds.
An object with time to arrival ``dt = t_object - t_frame`` sits at

* ``x = dt * njs + x_offset`` (plus the head's x when ``x_follows_head``),
* ``y = lane_width * (1.5 - lane) + y_offset`` (lane 0 is the player's left, ``+y``),
* ``z = z_hit - 0.5 * gravity * dt**2`` where ``z_hit`` is the layer's hit height and ``gravity`` is 0
  without a jump (``torchsaber``) or ``2 (z_hit - z_floor) / RT**2`` with one (``game``: the note
  reaches the top of its arc, its hit height, at its time; RT = half-jump duration).
"""

from __future__ import annotations

import math

import numpy as np

from robosaber.torchsaber.config import TorchSaberConfig

#: Rotation about +x (TorchSaber) taking local up (0, 0, 1) to the cut direction, per code 0-8.
CUT_ANGLE_TS_DEG = np.array([0.0, 180.0, -90.0, 90.0, -45.0, 45.0, -135.0, 135.0, 0.0])
DOT = 8

#: Game fallback NJS per difficulty rank when the map says 0 (JSMap FallbackNJS).
GAME_FALLBACK_NJS = {1: 10.0, 3: 10.0, 5: 10.0, 7: 12.0, 9: 16.0}


def jump_offset_y(player_height: float) -> float:
    """The game's ``jumpOffsetY`` (m): ``clamp((h - 1.8) * 0.5, -0.2, 0.6)``."""
    return float(min(max((player_height - 1.8) * 0.5, -0.2), 0.6))


def layer_base(cfg: TorchSaberConfig) -> float:
    """Height (m) added to every layer height (``cfg.layer_base``): ``h/2`` (``"half_height"``,
    torchsaber) or ``jumpOffsetY(h)`` (``"jump_offset"``, game)."""
    if cfg.layer_base == "jump_offset":
        return jump_offset_y(cfg.player_height)
    return 0.5 * cfg.player_height


def effective_njs(njs: float, bpm: float, rank: int, cfg: TorchSaberConfig) -> float:
    """NJS (m/s) with the rule set's fallback for 0 (``cfg.njs_fallback``): BPM/10 (``"bpm"``,
    torchsaber) or by difficulty rank (``"difficulty"``, game)."""
    if njs and njs > 0:
        return float(njs)
    if cfg.njs_fallback == "difficulty":
        return GAME_FALLBACK_NJS.get(int(rank), 16.0)
    return float(bpm) / 10.0


def half_jump_duration(bpm: float, njs: float, njs_offset: float) -> float:
    """Reaction time RT (s): half-jump beats ``hjd`` halved while ``NJS*oneBeat*hjd > 17.999``, plus the
    start-beat offset, at least 0.25 beats (docs/beatsaber.md section 4)."""
    one_beat = 60.0 / float(bpm)
    hjd = 4.0
    while njs * one_beat * hjd > 17.999:
        hjd /= 2.0
    hjd = max(hjd + float(njs_offset), 0.25)
    return hjd * one_beat


def lane_y(lane: np.ndarray, cfg: TorchSaberConfig) -> np.ndarray:
    """Lateral position (m, +y = player's left) of lane centres."""
    return cfg.lane_width * (1.5 - np.asarray(lane, dtype=np.float64)) + cfg.y_offset


def _row_heights(layer: np.ndarray, heights: tuple[float, float, float]) -> np.ndarray:
    """Height (m) of layer positions from the three row heights: the row's own height on rows 0-2, and
    off them (layers below 0 or above 2, or between rows) ``heights[1] + (layer - 1) *
    (heights[2] - heights[1])``, the game's rule for extra and precise layers (Mapping Extensions'
    ``HighestJumpPosYForLineLayer`` / ``LineYPosForLineLayer`` patches)."""
    layer = np.asarray(layer, dtype=np.float64)
    h = np.asarray(heights, dtype=np.float64)
    off = h[1] + (layer - 1.0) * (h[2] - h[1])
    on_row = (layer == np.rint(layer)) & (layer >= 0) & (layer <= 2)
    return np.where(on_row, h[np.clip(np.rint(layer), 0, 2).astype(np.int64)], off)


def layer_z(layer: np.ndarray, cfg: TorchSaberConfig) -> np.ndarray:
    """Hit height (m) of layer positions (rows 0-2 from ``cfg.layer_heights``; others by
    :func:`_row_heights`), plus the layer base and ``z_offset``."""
    return _row_heights(layer, cfg.layer_heights) + layer_base(cfg) + cfg.z_offset


def floor_z(layer: np.ndarray, cfg: TorchSaberConfig) -> np.ndarray:
    """Spawn ("floor") height (m) a game note jumps from: ``cfg.floor_heights`` by row (no jump offset),
    off the rows by :func:`_row_heights` (linear: 0.25 + 0.6 * layer for the game's values)."""
    return _row_heights(layer, cfg.floor_heights) + cfg.z_offset


def jump_gravity(layer: np.ndarray, rt: np.ndarray | float, cfg: TorchSaberConfig) -> np.ndarray:
    """Downward acceleration (m/s^2) of the jump arc so the note tops out at its hit height at dt = 0;
    ``rt`` is the half-jump duration (s), one for all or one per object."""
    rt = np.broadcast_to(np.asarray(rt, dtype=np.float64), np.shape(layer))
    if not cfg.jump:
        return np.zeros(np.shape(layer), dtype=np.float64)
    safe = np.where(rt > 0, rt, 1.0)
    g = np.maximum(2.0 * (layer_z(layer, cfg) - floor_z(layer, cfg)) / (safe * safe), 0.0)
    return np.where(rt > 0, g, 0.0)


def note_rotation_deg(direction: np.ndarray, angle_offset: np.ndarray, cfg: TorchSaberConfig) -> np.ndarray:
    """Rotation (degrees, about +x) of each note's frame: local up becomes the cut direction.

    The map's counter-clockwise angle offset (as seen by the player) is a negative rotation about +x
    and is used only when ``cfg.use_angle_offset`` (game). Codes outside 0-8 count as dots.
    """
    d = np.asarray(direction, dtype=np.int64)
    d = np.where((d < 0) | (d > 8), DOT, d)
    rot = CUT_ANGLE_TS_DEG[d].copy()
    if cfg.use_angle_offset:
        rot = rot - np.asarray(angle_offset, dtype=np.float64)
    return rot


def wall_box(
    lane: np.ndarray, layer: np.ndarray, width: np.ndarray, height: np.ndarray, cfg: TorchSaberConfig
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Lateral and vertical extents of walls: ``(y_min, y_max, z_min, z_max)`` in metres.

    Lateral: from the left edge of lane ``lane`` ``width*lane_width`` toward -y (both rule sets).
    Vertical (``cfg.wall_heights``), ``"layer_steps"`` (torchsaber): bottom ``0.525*layer + h/2 -
    0.2625``, height ``0.525*height``; ``"floor_heights"`` (game): bottom ``LineYPos(layer) - 0.15 +
    jumpOffsetY`` (at least 0.1; ``LineYPos`` off rows 0-2 by :func:`_row_heights`), height
    ``min(0.6*height, 3.1 - bottom)``. Negative widths or heights (Mapping Extensions) give boxes
    with ``min > max``; :mod:`robosaber.torchsaber.objects` orders them.
    """
    lane = np.asarray(lane, dtype=np.float64)
    layer = np.asarray(layer, dtype=np.float64)
    width = np.asarray(width, dtype=np.float64)
    height = np.asarray(height, dtype=np.float64)
    y_max = cfg.lane_width * (2.0 - lane) + cfg.y_offset
    y_min = y_max - width * cfg.lane_width
    if cfg.wall_heights == "floor_heights":
        floor = _row_heights(layer, cfg.floor_heights)
        bottom = np.maximum(floor - 0.15 + jump_offset_y(cfg.player_height), 0.1) + cfg.z_offset
        top = bottom + np.minimum(height * 0.6, 3.1 - bottom)
    else:
        step = (cfg.layer_heights[2] - cfg.layer_heights[0]) / 2.0
        bottom = step * layer + layer_base(cfg) - 0.5 * step + cfg.z_offset
        top = bottom + height * step
    return y_min, y_max, bottom, top


def wall_x(dt: np.ndarray, duration: np.ndarray, njs: float, cfg: TorchSaberConfig) -> tuple[np.ndarray, np.ndarray]:
    """Near and far forward faces (m) of a wall with time to arrival ``dt`` and ``duration`` (s).

    The far face carries ``cfg.wall_far_offsets`` times ``x_offset``: the released code adds it
    twice (``(dt + d)*NJS + 2*x_offset``); the game rule set once (a plain ``duration*NJS`` depth).
    """
    near = dt * njs + cfg.x_offset
    far = (dt + duration) * njs + cfg.wall_far_offsets * cfg.x_offset
    return near, far


def box_circumradius(full: tuple[float, float, float], shift: float = 0.0) -> float:
    """Radius (m) of the sphere about the object centre containing a (shifted) box."""
    return math.sqrt(sum((0.5 * s) ** 2 for s in full)) + abs(shift)

"""Automatic player height through a replay: per-object jump offsets from BSOR height events.

With the game's automatic height (BSOR ``info.height`` 0), the player height changes during play
and the replay records each change (BSOR heights section: height in m, song time in s). The game
adds ``jumpOffsetY(height)`` (docs/beatsaber.md section 2) to an object's hit height when the object
spawns, about ``1 s + RT`` before its time (the floor movement, then the half jump), so objects of
one map sit at different heights as the player height changes. :func:`with_height_events` moves
already placed objects (:func:`robosaber.torchsaber.objects.prepare_objects`, placed for one
``cfg.player_height``) to the jump offset of the height in force at their spawn time.

TorchSaber frame: +x forward, +y left, +z up; metres, seconds.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import torch

from robosaber.game.recording import Heights
from robosaber.torchsaber import geometry as geo
from robosaber.torchsaber import kernels as K
from robosaber.torchsaber.config import TorchSaberConfig
from robosaber.torchsaber.objects import SimObjects

#: Floor movement (s) before the jump of a spawned object (docs/beatsaber.md section 4).
MOVE_DURATION_S = 1.0


def height_at(heights: Heights, times: np.ndarray, default: float) -> np.ndarray:
    """Player height (m) in force at song times ``times``: the last height event at or before each
    time, the first event before any, ``default`` without events."""
    t = np.asarray(times, dtype=np.float64)
    if not len(heights):
        return np.full(t.shape, float(default))
    order = np.argsort(heights.time, kind="stable")
    ht, hv = np.asarray(heights.time, np.float64)[order], np.asarray(heights.height, np.float64)[order]
    idx = np.clip(np.searchsorted(ht, t, side="right") - 1, 0, len(ht) - 1)
    return hv[idx]


def _offset_delta(heights: Heights, spawn_s: np.ndarray, cfg: TorchSaberConfig) -> np.ndarray:
    """Change (m) of ``jumpOffsetY`` from ``cfg.player_height`` to the height at each spawn time."""
    base = geo.jump_offset_y(cfg.player_height)
    h = height_at(heights, spawn_s, cfg.player_height)
    return np.clip((h - 1.8) * 0.5, -0.2, 0.6) - base


def with_height_events(objs: SimObjects, heights: Heights, cfg: TorchSaberConfig) -> SimObjects:
    """``objs`` with notes, bombs and walls raised or lowered by the jump offset of the player height
    at their spawn times (``cfg.layer_base == "jump_offset"`` only; otherwise ``objs`` unchanged).

    A note's hit height moves by the offset change ``d`` and its jump gravity by ``2 d / RT^2`` (it
    still rises from the same floor height); a wall's bottom and top move by ``d``.
    """
    if cfg.layer_base != "jump_offset" or not len(heights):
        return objs

    def moved(f: torch.Tensor, times: np.ndarray) -> torch.Tensor:
        if f.shape[0] == 0:
            return f
        rt = f[:, K.F_RT].double().cpu().numpy()
        d = _offset_delta(heights, times - MOVE_DURATION_S - rt, cfg)
        out = f.clone()
        dz = torch.as_tensor(d, dtype=f.dtype, device=f.device)
        out[:, K.F_Z] += dz
        safe = np.where(rt > 0, rt, 1.0)
        dg = torch.as_tensor(np.where(rt > 0, 2.0 * d / (safe * safe), 0.0), dtype=f.dtype, device=f.device)
        out[:, K.F_G] = (out[:, K.F_G] + dg).clamp_min(0.0)
        return out

    note_f = moved(objs.note_f, objs.note_time)
    bomb_f = moved(objs.bomb_f, objs.bomb_time)
    wall_f = objs.wall_f
    if wall_f.shape[0]:
        # walls have no jump; they spawn about a move duration plus the difficulty's RT before their time
        d = _offset_delta(heights, objs.wall_time - MOVE_DURATION_S - objs.reaction_time, cfg)
        wall_f = wall_f.clone()
        dz = torch.as_tensor(d, dtype=wall_f.dtype, device=wall_f.device)
        wall_f[:, K.W_ZMIN] += dz
        wall_f[:, K.W_ZMAX] += dz
    return replace(objs, note_f=note_f, bomb_f=bomb_f, wall_f=wall_f)

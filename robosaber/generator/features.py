"""Game-object and pose features for the generator, from a :class:`Difficulty` and 3p poses.

Game objects (paper Sec. 4.1): for a query song time ``t`` (s), the first ``n`` colour notes and
bombs with time-to-arrival ``floor_s < tta < lookahead_s`` and the first ``n`` walls overlapping that
window, in order of appearance. ``tta = t_object - t`` (s, positive = still coming). Slots past the
purview are zero and masked (``mask`` True = present).

Per-token feature columns (the last column is always the tta used for the positional encoding):

* notes ``(…, n, 14)``: lane ``(lane - 1.5) / 1.5``, layer ``layer - 1``, colour one-hot (2),
  cut direction one-hot (9, BSMG codes 0-8), tta.
* bombs ``(…, n, 3)``: lane, layer (scaled as notes), tta.
* walls ``(…, n, 7)``: lane, layer (scaled), width (lanes), height (layers), duration (s), remaining
  duration ``t_end - t`` (s), tta clipped at 0 (a wall already around the player has tta 0).

Pose network space (``to_net`` / ``from_net``): the head position relative to the standing
reference ``(0, 0, player_height)`` and hand positions relative to the head, 6-D rotations as they
are. It is linear and exactly invertible; the networks see only this space.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from robosaber.errors import InputError
from robosaber.game.objects import Difficulty

NOTE_DIM = 14
BOMB_DIM = 3
WALL_DIM = 7
N_DIRECTIONS = 9


@dataclass
class GameFeatures:
    """Padded object tokens for a batch of query times (numpy, float32; masks bool)."""

    notes: np.ndarray
    notes_mask: np.ndarray
    bombs: np.ndarray
    bombs_mask: np.ndarray
    walls: np.ndarray
    walls_mask: np.ndarray
    #: index into ``difficulty.notes`` of every note slot (-1 where masked); for bookkeeping.
    note_index: np.ndarray


def _check_difficulty(d: Difficulty) -> None:
    src = d.filename or f"{d.characteristic}/{d.difficulty}"
    for kind, obj, fields in (
        ("notes", d.notes, ("time_s", "lane", "layer", "colour", "direction")),
        ("bombs", d.bombs, ("time_s", "lane", "layer")),
        ("walls", d.walls, ("time_s", "duration_s", "lane", "layer", "width", "height")),
    ):
        n = len(obj)
        for f in fields:
            if np.shape(getattr(obj, f)) != (n,):
                raise InputError(src, f"{kind}.{f} has shape {np.shape(getattr(obj, f))}, expected ({n},)")
        if n > 1 and np.any(np.diff(np.asarray(obj.time_s)) < 0):
            raise InputError(src, f"{kind} are not sorted by time_s")
    if len(d.notes) and (np.any(d.notes.direction < 0) or np.any(d.notes.direction >= N_DIRECTIONS)):
        raise InputError(src, "note cut direction outside 0-8 (Mapping Extensions angles are out of scope)")
    if len(d.notes) and (np.any(d.notes.colour < 0) or np.any(d.notes.colour > 1)):
        raise InputError(src, "note colour outside 0-1")


def _window_slots(time_s: np.ndarray, t: np.ndarray, n: int, floor_s: float, lookahead_s: float):
    """Indices ``(B, n)`` of the first ``n`` objects with ``floor < time - t < lookahead`` and a mask."""
    start = np.searchsorted(time_s, t + floor_s, side="right")
    idx = start[:, None] + np.arange(n)[None, :]
    inside = idx < len(time_s)
    safe = np.where(inside, idx, 0)
    if len(time_s):
        inside &= (time_s[safe] - t[:, None]) < lookahead_s
    return np.where(inside, idx, -1), inside


def game_features(
    difficulty: Difficulty,
    times_s: np.ndarray,
    *,
    n: int,
    lookahead_s: float,
    floor_s: float = -0.1,
) -> GameFeatures:
    """Object tokens at every query time in ``times_s`` (song time, s) -> arrays with leading dim B."""
    _check_difficulty(difficulty)
    t = np.atleast_1d(np.asarray(times_s, dtype=np.float64))
    b = t.shape[0]

    nt = difficulty.notes
    nidx, nmask = _window_slots(np.asarray(nt.time_s, np.float64), t, n, floor_s, lookahead_s)
    notes = np.zeros((b, n, NOTE_DIM), np.float32)
    if len(nt):
        s = np.where(nmask, nidx, 0)
        notes[..., 0] = (nt.lane[s] - 1.5) / 1.5
        notes[..., 1] = nt.layer[s] - 1.0
        notes[..., 2:4] = np.eye(2, dtype=np.float32)[nt.colour[s]]
        notes[..., 4:13] = np.eye(N_DIRECTIONS, dtype=np.float32)[nt.direction[s]]
        notes[..., 13] = nt.time_s[s] - t[:, None]
        notes[~nmask] = 0.0

    bm = difficulty.bombs
    bidx, bmask = _window_slots(np.asarray(bm.time_s, np.float64), t, n, floor_s, lookahead_s)
    bombs = np.zeros((b, n, BOMB_DIM), np.float32)
    if len(bm):
        s = np.where(bmask, bidx, 0)
        bombs[..., 0] = (bm.lane[s] - 1.5) / 1.5
        bombs[..., 1] = bm.layer[s] - 1.0
        bombs[..., 2] = bm.time_s[s] - t[:, None]
        bombs[~bmask] = 0.0

    wl = difficulty.walls
    walls = np.zeros((b, n, WALL_DIM), np.float32)
    wmask = np.zeros((b, n), bool)
    if len(wl):
        start = np.asarray(wl.time_s, np.float64)
        end = start + np.asarray(wl.duration_s, np.float64)
        # Walls overlapping (t + floor, t + lookahead): few per map, so a dense (B, W) test is cheap.
        ok = (end[None, :] - t[:, None] > floor_s) & (start[None, :] - t[:, None] < lookahead_s)
        rank = np.cumsum(ok, axis=1) - 1
        sel = ok & (rank < n)
        bi, wi = np.nonzero(sel)
        slot = rank[bi, wi]
        wmask[bi, slot] = True
        tt = t[bi]
        walls[bi, slot, 0] = (wl.lane[wi] - 1.5) / 1.5
        walls[bi, slot, 1] = wl.layer[wi] - 1.0
        walls[bi, slot, 2] = wl.width[wi]
        walls[bi, slot, 3] = wl.height[wi]
        walls[bi, slot, 4] = wl.duration_s[wi]
        walls[bi, slot, 5] = end[wi] - tt
        walls[bi, slot, 6] = np.maximum(start[wi] - tt, 0.0)

    return GameFeatures(notes, nmask, bombs, bmask, walls, wmask, nidx.astype(np.int64))


# --- pose network space ---


def _reference(pose: torch.Tensor, player_height_m: float) -> torch.Tensor:
    ref = torch.zeros(3, dtype=pose.dtype, device=pose.device)
    ref[2] = player_height_m
    return ref


def to_net(pose: torch.Tensor, player_height_m: float) -> torch.Tensor:
    """World poses ``(..., 27)`` -> network space (head about the reference, hands about the head)."""
    p = pose.unflatten(-1, (3, 9))
    head = p[..., 0, 0:3]
    pos = torch.stack(
        [head - _reference(pose, player_height_m), p[..., 1, 0:3] - head, p[..., 2, 0:3] - head], dim=-2
    )
    return torch.cat([pos, p[..., 3:9]], dim=-1).flatten(-2)


def from_net(x: torch.Tensor, player_height_m: float) -> torch.Tensor:
    """Inverse of :func:`to_net`."""
    p = x.unflatten(-1, (3, 9))
    head = p[..., 0, 0:3] + _reference(x, player_height_m)
    pos = torch.stack([head, p[..., 1, 0:3] + head, p[..., 2, 0:3] + head], dim=-2)
    return torch.cat([pos, p[..., 3:9]], dim=-1).flatten(-2)


def rest_pose(player_height_m: float) -> np.ndarray:
    """A neutral standing 3p pose ``(27,)`` in the TorchSaber frame: head at the reference height,
    hands 0.25 m to each side, 0.3 m forward and 0.5 m below the head, all devices facing +x."""
    eye6 = np.array([1, 0, 0, 0, 1, 0], np.float32)
    head = np.array([0.0, 0.0, player_height_m], np.float32)
    left = head + np.array([0.3, 0.25, -0.5], np.float32)
    right = head + np.array([0.3, -0.25, -0.5], np.float32)
    return np.concatenate([head, eye6, left, eye6, right, eye6]).astype(np.float32)

"""Synthetic maps and motions for the TorchSaber tests."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from robosaber.game.objects import Bombs, Difficulty, Notes, Walls, note_id


def make_difficulty(
    times=(), lanes=(), layers=(), colours=(), directions=(), scoring=None, kinds=None,
    bomb_times=(), bomb_lanes=(), bomb_layers=(),
    wall_times=(), wall_durations=(), wall_lanes=(), wall_layers=(), wall_widths=(), wall_heights=(),
    njs=10.0, bpm=120.0, njs_offset=0.0,
) -> Difficulty:
    n = len(times)
    st = np.full(n, 3, np.int32) if scoring is None else np.asarray(scoring, np.int32)
    kd = np.zeros(n, np.int32) if kinds is None else np.asarray(kinds, np.int32)
    lanes, layers, colours, directions = (np.asarray(a, np.int32) for a in (lanes, layers, colours, directions))
    notes = Notes(
        time_s=np.asarray(times, float), beat=np.asarray(times, float) * bpm / 60, lane=lanes, layer=layers,
        colour=colours, direction=directions, angle=np.zeros(n), scoring_type=st, kind=kd,
        note_id=np.array([note_id(int(s), int(a), int(b), int(c), int(d)) for s, a, b, c, d in zip(st, lanes, layers, colours, directions)], dtype=np.int64),
    )
    bombs = Bombs(time_s=np.asarray(bomb_times, float), beat=np.asarray(bomb_times, float) * bpm / 60,
                  lane=np.asarray(bomb_lanes, np.int32), layer=np.asarray(bomb_layers, np.int32))
    walls = Walls(time_s=np.asarray(wall_times, float), beat=np.asarray(wall_times, float) * bpm / 60,
                  duration_s=np.asarray(wall_durations, float), duration_beats=np.asarray(wall_durations, float) * bpm / 60,
                  lane=np.asarray(wall_lanes, np.int32), layer=np.asarray(wall_layers, np.int32),
                  width=np.asarray(wall_widths, np.int32), height=np.asarray(wall_heights, np.int32))
    return Difficulty("Standard", "Expert", 7, "ExpertStandard.dat", "2.0.0", njs, njs_offset, bpm, notes, bombs, walls)


def random_difficulty(seed: int, n_notes: int = 30, n_bombs: int = 8, n_walls: int = 4, t_max: float = 6.0) -> Difficulty:
    rng = np.random.default_rng(seed)
    t = np.sort(rng.uniform(0.3, t_max, n_notes))
    tb = np.sort(rng.uniform(0.3, t_max, n_bombs))
    tw = np.sort(rng.uniform(0.3, t_max, n_walls))
    return make_difficulty(
        t, rng.integers(0, 4, n_notes), rng.integers(0, 3, n_notes), rng.integers(0, 2, n_notes), rng.integers(0, 9, n_notes),
        bomb_times=tb, bomb_lanes=rng.integers(0, 4, n_bombs), bomb_layers=rng.integers(0, 3, n_bombs),
        wall_times=tw, wall_durations=rng.uniform(0.1, 1.5, n_walls), wall_lanes=rng.integers(0, 3, n_walls),
        wall_layers=rng.integers(0, 3, n_walls), wall_widths=rng.integers(1, 3, n_walls), wall_heights=rng.integers(1, 5, n_walls),
        njs=float(rng.uniform(8, 20)), bpm=float(rng.uniform(90, 200)),
    )


def random_motion(seed: int, B: int, F: int) -> tuple[torch.Tensor, torch.Tensor]:
    """Hands wandering in front of a head with random (non-unit) rotations."""
    g = torch.Generator().manual_seed(seed)
    base = torch.tensor([[0.0, 0.0, 1.5], [0.35, 0.3, 1.1], [0.35, -0.3, 1.1]])
    pos = base + torch.cumsum(torch.randn(B, F, 3, 3, generator=g) * 0.04, 1)
    quat = torch.randn(B, F, 3, 4, generator=g)
    quat = quat + 0.3 * torch.cumsum(torch.randn(B, F, 3, 4, generator=g) * 0.2, 1)
    return pos, quat


def swing_motion(
    t_note: float, saber: int, hilt: tuple[float, float, float], sign: float = 1.0, fps: float = 60.0,
    n_frames: int = 120, t0: float = None, rate_deg: float = 400.0,
) -> tuple[torch.Tensor, torch.Tensor, float]:
    """One saber swinging in the x-z plane through horizontal (blade forward) at ``t_note``.

    ``sign`` +1 swings downward (blade from up-back to down), -1 upward. The other saber rests far
    to the side pointing backward; the head sits at the origin at 1.5 m.
    """
    t0 = t_note - n_frames / (2 * fps) if t0 is None else t0
    t = t0 + torch.arange(n_frames, dtype=torch.float64) / fps
    phi = torch.deg2rad(sign * rate_deg * (t - t_note))  # blade angle below forward
    pos = torch.zeros(n_frames, 3, 3, dtype=torch.float64)
    pos[:, 0] = torch.tensor([0.0, 0.0, 1.5], dtype=torch.float64)
    pos[:, 1 + saber] = torch.tensor(hilt, dtype=torch.float64)
    other = 1 - saber
    pos[:, 1 + other] = torch.tensor([-0.5, 1.5 if other == 0 else -1.5, 0.5], dtype=torch.float64)
    quat = torch.zeros(n_frames, 3, 4, dtype=torch.float64)
    quat[:, 0, 3] = 1.0
    # rotation about +y by phi takes +x to (cos phi, 0, -sin phi): blade tilts down for phi > 0
    half = phi / 2
    quat[:, 1 + saber, 1] = torch.sin(half)
    quat[:, 1 + saber, 3] = torch.cos(half)
    quat[:, 1 + other] = torch.tensor([0.0, 0.0, 1.0, 0.0], dtype=torch.float64)  # pointing backward
    return pos[None].float(), quat[None].float(), float(t0)


@pytest.fixture
def helpers():
    class H:
        pass

    h = H()
    h.make_difficulty = make_difficulty
    h.random_difficulty = random_difficulty
    h.random_motion = random_motion
    h.swing_motion = swing_motion
    return h

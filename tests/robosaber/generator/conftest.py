"""Synthetic maps and swinging 3p motions for the generator tests (no real data needed)."""

from __future__ import annotations

import numpy as np
import pytest

from robosaber.game.objects import Bombs, Difficulty, Notes, Walls
from robosaber.motion.types import REFERENCE_HEIGHT_M, Motion3p


def make_difficulty(duration_s: float = 6.0, rate_hz: float = 2.0, seed: int = 0, bombs: bool = True) -> Difficulty:
    """A map with alternating-colour notes every ``1/rate_hz`` s, a few bombs and one wall."""
    rng = np.random.default_rng(seed)
    t = np.arange(0.5, duration_s, 1.0 / rate_hz)
    k = len(t)
    notes = Notes(
        time_s=t,
        beat=t * 2,
        lane=np.where(np.arange(k) % 2 == 0, 1, 2).astype(np.int32),
        layer=rng.integers(0, 3, k).astype(np.int32),
        colour=(np.arange(k) % 2).astype(np.int32),
        direction=rng.integers(0, 9, k).astype(np.int32),
        angle=np.zeros(k),
        scoring_type=np.full(k, 3, np.int32),
        kind=np.zeros(k, np.int32),
        note_id=np.zeros(k, np.int64),
    )
    bt = np.array([1.25, 2.75, 4.25]) if bombs else np.zeros(0)
    bombs_ = Bombs(time_s=bt, beat=bt * 2, lane=np.zeros(len(bt), np.int32), layer=np.zeros(len(bt), np.int32))
    walls = Walls(
        time_s=np.array([3.0]),
        beat=np.array([6.0]),
        duration_s=np.array([1.0]),
        duration_beats=np.array([2.0]),
        lane=np.array([3], np.int32),
        layer=np.array([0], np.int32),
        width=np.array([1], np.int32),
        height=np.array([5], np.int32),
    )
    return Difficulty(
        characteristic="Standard",
        difficulty="Expert",
        rank=7,
        filename="synthetic.dat",
        version="3.3.0",
        njs=16.0,
        njs_offset=0.0,
        bpm=120.0,
        notes=notes,
        bombs=bombs_,
        walls=walls,
    )


def make_motion(duration_s: float = 6.0, phase: float = 0.0, fps: float = 60.0) -> Motion3p:
    """Head swaying sideways; both hands swinging up and down with blades pitching with the swing."""
    n = int(duration_s * fps)
    t = np.arange(n) / fps
    pos = np.zeros((n, 3, 3))
    pos[:, 0] = np.stack([np.zeros(n), 0.1 * np.sin(t + phase), np.full(n, REFERENCE_HEIGHT_M)], -1)
    swing = np.sin(2 * np.pi * t + phase)
    for dev, side in ((1, 0.25), (2, -0.25)):
        pos[:, dev] = np.stack([np.full(n, 0.3), side + pos[:, 0, 1], 1.0 + 0.3 * swing], -1)
    theta = 0.8 * swing  # pitch about +y
    quat = np.zeros((n, 3, 4))
    quat[:, 0] = [0, 0, 0, 1]
    for dev in (1, 2):
        quat[:, dev] = np.stack([np.zeros(n), np.sin(theta / 2), np.zeros(n), np.cos(theta / 2)], -1)
    return Motion3p(pos=pos, quat=quat, t0=0.0, fps=fps)


@pytest.fixture
def difficulty() -> Difficulty:
    return make_difficulty()


@pytest.fixture
def pairs() -> list[tuple[Motion3p, Difficulty]]:
    return [(make_motion(6.0, phase=0.3 * i), make_difficulty(seed=i)) for i in range(4)]

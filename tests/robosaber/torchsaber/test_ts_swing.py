"""The game's before / after cut ratings (``swing.game_ratings``) on a hand-built blade sweep.

A blade pointing forward (+x) from a fixed hilt sweeps down 10 degrees a frame at 90 fps, then
back up; its plane normal is +-y, so the note plane (cut normal x forward) is horizontal through
the note centre. Rules checked (decompiled ``SaberSwingRatingCounter``, docs/beatsaber.md 6):
a crossing of the note plane in the cut frame's segment splits that segment between the ratings;
a counter whose tip crossed the plane before the cut frame sums every segment from the cut frame
on until the blade turns back (normal beyond 90 degrees), and a later crossing on the way back is
never seen.
"""

from __future__ import annotations

import math

import pytest
import torch

from robosaber.torchsaber.config import rule_set
from robosaber.torchsaber.swing import game_ratings

FPS = 90.0
HILT_Z = 1.0


def _sweep() -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """Blade angles (deg above horizontal) 60, 50, ..., -60 (frames 0-12), then -50 ... 60 (13-24)."""
    down = [60.0 - 10.0 * k for k in range(13)]
    theta = torch.tensor(down + [-60.0 + 10.0 * j for j in range(1, 13)], dtype=torch.float32)
    f = theta.numel()
    u = torch.zeros(1, f, 2, 3, dtype=torch.float32)
    r = torch.deg2rad(theta)
    u[0, :, 0, 0], u[0, :, 0, 2] = torch.cos(r), torch.sin(r)
    u[0, :, 1, 0] = 1.0  # the other saber is still
    hilt = torch.zeros(1, f, 2, 3, dtype=torch.float32)
    hilt[..., 2] = HILT_Z
    times = (torch.arange(f, dtype=torch.float32) / FPS)[None]
    return hilt, u, times, theta


def _ratings(plane_angle_deg: float, cut: int) -> tuple[float, float]:
    cfg = rule_set("game")
    hilt, u, times, _ = _sweep()
    z = HILT_Z + cfg.saber_length * math.sin(math.radians(plane_angle_deg))
    centre = torch.tensor([[[0.8, 0.0, z]]], dtype=torch.float32)
    before, after, _ = game_ratings(hilt, u, torch.tensor([[cut]]), torch.tensor([[0]]), centre, times, cfg)
    return float(before[0, 0]), float(after[0, 0])


def test_crossing_in_the_cut_segment_splits_it():
    # plane at 5 degrees: crossed between frame 5 (10 deg) and the cut frame 6 (0 deg)
    before, after = _ratings(5.0, cut=6)
    # before: ~5 deg of the split segment + frames 5..1 (50 deg), over 100 deg
    assert before == pytest.approx(0.55, abs=0.01)
    # after: ~5 deg + frames 7..12 (60 deg) until the blade turns back, over 60 deg
    assert after == pytest.approx(65.0 / 60.0, abs=0.01)


def test_tip_past_the_plane_before_the_cut_sums_from_the_cut_frame():
    # plane at 35 degrees: the tip crossed it between frames 2 and 3, the cut registers at frame 6;
    # on the way back up the tip crosses it again at frame 21-22 (0.17 s later, inside the window)
    before, after = _ratings(35.0, cut=6)
    assert before == pytest.approx(0.60, abs=1e-4)  # frames 6..1, 10 deg each, over 100 deg
    assert after == pytest.approx(70.0 / 60.0, abs=1e-4)  # frames 6..12, then the normal flips

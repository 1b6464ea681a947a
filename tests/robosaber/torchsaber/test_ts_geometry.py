"""Placement numbers against the tables of docs/beatsaber.md sections 2-4."""

from __future__ import annotations

import numpy as np
import pytest

from robosaber.torchsaber import TorchSaberConfig
from robosaber.torchsaber import geometry as geo
from robosaber.torchsaber.config import rule_set


def test_torchsaber_grid():
    cfg = TorchSaberConfig.torchsaber()
    np.testing.assert_allclose(geo.lane_y([0, 1, 2, 3], cfg), [0.9, 0.3, -0.3, -0.9])
    np.testing.assert_allclose(geo.layer_z([0, 1, 2], cfg), [0.752, 1.277, 1.802], atol=5e-4)


def test_game_grid_and_jump_offset():
    cfg = TorchSaberConfig.game()  # player height 1.5044
    assert geo.jump_offset_y(1.5044) == pytest.approx(-0.1478)
    assert geo.jump_offset_y(1.0) == pytest.approx(-0.2)
    assert geo.jump_offset_y(3.5) == pytest.approx(0.6)
    np.testing.assert_allclose(geo.layer_z([0, 1, 2], cfg), [0.702, 1.252, 1.752], atol=5e-4)


@pytest.mark.parametrize(
    "rules, layer, height, bottom, top",
    [
        ("torchsaber", 0, 5, 0.490, 3.115),
        ("torchsaber", 2, 3, 1.540, 3.115),
        ("game", 0, 5, 0.10, 3.10),
        ("game", 2, 3, 1.152, 2.952),
    ],
)
def test_wall_heights(rules, layer, height, bottom, top):
    cfg = rule_set(rules)
    y0, y1, z0, z1 = geo.wall_box(np.array([1]), np.array([layer]), np.array([2]), np.array([height]), cfg)
    assert z0[0] == pytest.approx(bottom, abs=2e-3)
    assert z1[0] == pytest.approx(top, abs=2e-3)
    assert (y1[0], y0[0]) == pytest.approx((0.6, -0.6))  # left edge of lane 1, two lanes toward -y


def test_wall_depth_quirk():
    ts = TorchSaberConfig.torchsaber()
    near, far = geo.wall_x(np.array([0.5]), np.array([1.0]), 10.0, ts)
    assert (near[0], far[0]) == pytest.approx((5.9, 16.8))  # far face: x_offset added twice
    near, far = geo.wall_x(np.array([0.5]), np.array([1.0]), 10.0, TorchSaberConfig.game())
    assert far[0] - near[0] == pytest.approx(10.0)


def test_reaction_time_example():
    assert geo.half_jump_duration(120.0, 18.0, 0.0) == pytest.approx(0.5)
    assert geo.half_jump_duration(120.0, 10.0, -10.0) == pytest.approx(0.125)  # clamp at 0.25 beats


def test_jump_arc_tops_out_at_hit_height():
    cfg = TorchSaberConfig.game()
    rt = 0.5
    g = geo.jump_gravity(np.array([0, 1, 2]), rt, cfg)
    z_hit = geo.layer_z(np.array([0, 1, 2]), cfg)
    # at the start of the jump (dt = RT) the note is back at its floor height
    np.testing.assert_allclose(z_hit - 0.5 * g * rt * rt, geo.floor_z(np.array([0, 1, 2]), cfg), atol=1e-9)
    assert not geo.jump_gravity(np.array([1]), rt, TorchSaberConfig.torchsaber()).any()


def test_cut_direction_rotation():
    cfg = TorchSaberConfig.torchsaber()
    rot = np.radians(geo.note_rotation_deg(np.arange(9), np.zeros(9), cfg))
    ts_dir = np.stack([-np.sin(rot), np.cos(rot)], -1)  # (y, z) of the rotated local up
    expect = np.array([[0, 1], [0, -1], [1, 0], [-1, 0], [0.7071, 0.7071], [-0.7071, 0.7071], [0.7071, -0.7071], [-0.7071, -0.7071], [0, 1]])
    np.testing.assert_allclose(ts_dir, expect, atol=1e-4)
    game = TorchSaberConfig.game()
    # a counter-clockwise angle offset (as seen by the player) turns "up" toward the player's left (+y)
    r = np.radians(geo.note_rotation_deg(np.array([0]), np.array([90.0]), game))
    assert (-np.sin(r[0]), np.cos(r[0])) == pytest.approx((1.0, 0.0), abs=1e-9)

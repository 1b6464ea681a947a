"""Game-object tokens and the pose network space."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from robosaber.errors import InputError
from robosaber.generator.features import BOMB_DIM, NOTE_DIM, WALL_DIM, from_net, game_features, rest_pose, to_net


def test_notes_in_purview_are_the_first_n_with_tta_in_the_window(difficulty):
    t = np.array([0.0, 1.0, 2.55])
    g = game_features(difficulty, t, n=3, lookahead_s=1.2, floor_s=-0.1)
    assert g.notes.shape == (3, 3, NOTE_DIM) and g.bombs.shape == (3, 3, BOMB_DIM) and g.walls.shape == (3, 3, WALL_DIM)
    times = difficulty.notes.time_s
    for b, tb in enumerate(t):
        expect = np.nonzero((times - tb > -0.1) & (times - tb < 1.2))[0][:3]
        got = g.note_index[b][g.notes_mask[b]]
        assert list(got) == list(expect)
        assert np.allclose(g.notes[b, : len(expect), -1], times[expect] - tb)
        assert np.all(g.notes[b][~g.notes_mask[b]] == 0)
    # a note 0.05 s in the past is still in purview; one 0.1 s past is not
    assert g.notes_mask[2, 0] and np.isclose(g.notes[2, 0, -1], -0.05)
    # colour and direction one-hots
    i = g.note_index[1, 0]
    assert g.notes[1, 0, 2 + difficulty.notes.colour[i]] == 1 and g.notes[1, 0, 4 + difficulty.notes.direction[i]] == 1


def test_lookahead_masks_objects_and_walls_overlapping_count(difficulty):
    g_short = game_features(difficulty, [2.5], n=10, lookahead_s=0.4)
    g_long = game_features(difficulty, [2.5], n=10, lookahead_s=2.0)
    assert g_short.notes_mask.sum() < g_long.notes_mask.sum()
    assert not g_short.walls_mask.any() and g_long.walls_mask.sum() == 1
    assert np.isclose(g_long.walls[0, 0, -1], 0.5)
    inside = game_features(difficulty, [3.5], n=10, lookahead_s=2.0)  # the wall runs 3.0 - 4.0
    assert inside.walls_mask[0, 0] and inside.walls[0, 0, -1] == 0 and np.isclose(inside.walls[0, 0, 5], 0.5)


def test_bad_direction_raises_input_error(difficulty):
    difficulty.notes.direction[0] = 1003
    with pytest.raises(InputError, match="synthetic.dat"):
        game_features(difficulty, [0.0], n=4, lookahead_s=2.0)


def test_net_space_is_an_exact_inverse():
    x = torch.randn(7, 27, dtype=torch.float64)
    assert torch.allclose(from_net(to_net(x, 1.5), 1.5), x)
    net = to_net(torch.as_tensor(rest_pose(1.5044)), 1.5044)
    assert torch.allclose(net[0:3], torch.zeros(3), atol=1e-7)
    assert torch.allclose(net[9:12], torch.tensor([0.3, 0.25, -0.5]), atol=1e-6)

"""Warp kernels against the plain torch reference on random inputs (both rule sets)."""

from __future__ import annotations

import pytest
import torch

from robosaber.torchsaber import TorchSaberConfig, prepare_objects, simulate
from robosaber.torchsaber import kernels as K
from robosaber.torchsaber.config import rule_set


@pytest.mark.parametrize("rules", ["torchsaber", "game"])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_kernel_matches_reference(helpers, rules, seed):
    cfg = rule_set(rules) if rules == "torchsaber" else rule_set(rules, player_height=1.6 + 0.1 * seed)
    diff = helpers.random_difficulty(seed, n_notes=40, n_bombs=10, n_walls=6)
    objs = prepare_objects(diff, cfg)
    pos, quat = helpers.random_motion(seed, B=6, F=240)
    t0 = torch.tensor([0.0, 0.5, 1.0, 1.5, 2.0, 2.5], dtype=torch.float64)
    dead = torch.rand(6, objs.n_notes, generator=torch.Generator().manual_seed(seed)) < 0.1
    a = simulate(pos, quat, t0, objs, cfg, dead=dead, backend="warp")
    b = simulate(pos, quat, t0, objs, cfg, dead=dead, backend="reference")
    # every bit of every (trajectory, note, frame): contacts, good/bad, direction and speed flags
    assert torch.equal(a.codes, b.codes)
    touched = (a.codes & (K.BIT_BIG0 | K.BIT_BIG1 | K.BIT_SMALL0 | K.BIT_SMALL1)) != 0
    assert touched.sum() > 20, "random inputs should produce contacts"
    assert torch.equal(a.outcome, b.outcome)
    assert torch.equal(a.hit_frame, b.hit_frame)
    assert torch.equal(a.bomb_hit, b.bomb_hit)
    assert torch.equal(a.wall_head_inside, b.wall_head_inside)
    torch.testing.assert_close(a.wall_distance, b.wall_distance, equal_nan=True)
    torch.testing.assert_close(a.r_obstacle, b.r_obstacle)
    torch.testing.assert_close(a.r_bomb, b.r_bomb)
    torch.testing.assert_close(a.reward, b.reward)
    torch.testing.assert_close(a.swing, b.swing)


def test_dead_notes_are_never_cut(helpers):
    cfg = TorchSaberConfig.torchsaber()
    objs = prepare_objects(helpers.random_difficulty(3), cfg)
    pos, quat = helpers.random_motion(3, B=4, F=300)
    free = simulate(pos, quat, 0.0, objs, cfg)
    assert free.cut.any()
    dead = free.cut.clone()
    again = simulate(pos, quat, 0.0, objs, cfg, dead=dead)
    assert not (again.cut & dead).any()
    assert (again.n_opportunities == free.n_opportunities - dead.sum(-1)).all()


def test_chunks_equal_whole_run(helpers):
    """A window of objects gives the same per-note decisions as the whole map."""
    cfg = TorchSaberConfig.torchsaber()
    objs = prepare_objects(helpers.random_difficulty(4, n_notes=60, t_max=10.0), cfg)
    pos, quat = helpers.random_motion(4, B=64, F=17)
    t0 = 3.0
    full = simulate(pos, quat, t0, objs, cfg)
    w = objs.window(t0, t0 + 16 / 60)
    assert 0 < w.n_notes < objs.n_notes
    part = simulate(pos, quat, t0, w, cfg)
    assert torch.equal(full.outcome[:, w.note_slice], part.outcome)
    torch.testing.assert_close(full.r_ts * 0 + full.swing.sum(-1), part.swing.sum(-1))


@pytest.mark.parametrize("n_frames", [17, 90])
def test_swing_dense_and_gathered_windows_agree(n_frames):
    from robosaber.torchsaber import swing as SW

    cfg = TorchSaberConfig.torchsaber()
    g = torch.Generator().manual_seed(n_frames)
    u = SW.blade_dirs(torch.randn(3, n_frames, 2, 4, generator=g))
    N = 7
    cut = torch.randint(-1, n_frames, (3, N), generator=g)
    colour = torch.randint(0, 2, (N,), generator=g)
    rot = torch.rand(N, generator=g) * 6.3
    cut_dir = SW.cut_axes(torch.cos(rot), torch.sin(rot))
    note_t = torch.rand(N, generator=g) * n_frames / 60
    times = (torch.arange(n_frames) / 60.0).expand(3, n_frames).contiguous()
    a = SW.torchsaber_swing(u, cut, colour, cut_dir, note_t, times, cfg, dense=True)
    b = SW.torchsaber_swing(u, cut, colour, cut_dir, note_t, times, cfg, dense=False)
    for x, y in zip(a, b):
        torch.testing.assert_close(x, y, equal_nan=True)
    assert (a[2] > 0).any()


@pytest.mark.parametrize("rules", ["torchsaber", "game"])
def test_frame_times_path_equals_uniform(helpers, rules):
    """Explicit uniform frame times give the same results as t0 + k / fps."""
    cfg = rule_set(rules)
    objs = prepare_objects(helpers.random_difficulty(7), cfg)
    pos, quat = helpers.random_motion(7, B=3, F=200)
    t0 = 0.25
    a = simulate(pos, quat, t0, objs, cfg)
    times = t0 + torch.arange(200, dtype=torch.float64) / cfg.fps
    b = simulate(pos, quat, None, objs, cfg, frame_times=times)
    assert torch.equal(a.outcome, b.outcome)
    assert torch.equal(a.hit_frame, b.hit_frame)
    torch.testing.assert_close(a.swing, b.swing)
    torch.testing.assert_close(a.pre_rating, b.pre_rating, equal_nan=True)
    torch.testing.assert_close(a.reward, b.reward)
    with pytest.raises(ValueError):
        simulate(pos, quat, None, objs, cfg, frame_times=times.flip(0))


def test_window_without_notes_accepts_an_empty_dead_mask(helpers):
    """A chunk between notes (only bombs or nothing in reach) scores with a (N,) = (0,) dead mask."""
    cfg = TorchSaberConfig.torchsaber()
    objs = prepare_objects(helpers.random_difficulty(5, n_notes=10, t_max=10.0), cfg)
    w = objs.window(30.0, 30.0 + 16 / 60)  # long after the last note
    assert w.n_notes == 0
    pos, quat = helpers.random_motion(5, B=1, F=17)
    res = simulate(pos, quat, 30.0, w, cfg, dead=torch.zeros(0, dtype=torch.bool))
    assert res.outcome.shape == (1, 0)

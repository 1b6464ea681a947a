"""GS-VAE, game encoder, matching losses and straight-through gradients."""

from __future__ import annotations

import math

import numpy as np
import torch

from robosaber.generator.config import GeneratorConfig, tiny
from robosaber.generator.features import game_features, rest_pose
from robosaber.generator.model import GameBatch, Generator, gumbel_onehot, jsd_match, mse_match


def game_batch(cfg, difficulty, times) -> GameBatch:
    g = game_features(difficulty, np.asarray(times), n=cfg.n_objects, lookahead_s=cfg.lookahead_s)
    hist = torch.as_tensor(rest_pose(cfg.player_height_m)).expand(len(times), cfg.history, 27).clone()
    t = {k: torch.from_numpy(getattr(g, k)) for k in ("notes", "notes_mask", "bombs", "bombs_mask", "walls", "walls_mask")}
    return GameBatch(history=hist, **t)


def test_default_config_is_table_1():
    c = GeneratorConfig()
    assert (c.chunk_frames, c.n_objects, c.lookahead_s, c.channels, c.categories, c.history) == (16, 40, 2.0, 128, 8, 2)
    assert (c.jsd_weight, c.lambda_bomb, c.lambda_obstacle, c.stride, c.lr) == (1e-4, 1.0, 1.0, 4, 5e-5)
    assert (c.samples_per_batch, c.segments_per_batch, c.game_layers, c.heads, c.activation) == (64, 512, 4, 4, "silu")


def test_shapes(difficulty):
    torch.manual_seed(0)
    cfg = tiny()
    m = Generator(cfg)
    keys = torch.randn(5, cfg.keyframes, 27)
    z = m.vae.encode(keys)
    assert z.shape == (5, cfg.channels, cfg.categories)
    assert m.vae.decode(torch.softmax(z, -1)).shape == (5, cfg.keyframes, 27)
    zg = m.game_logits(game_batch(cfg, difficulty, [0.0, 1.0, 2.0, 3.0, 9.0]))
    assert zg.shape == (5, cfg.channels, cfg.categories) and torch.isfinite(zg).all()
    assert m.sample_keys(zg, 6).shape == (5, 6, cfg.keyframes, 27)


def test_masked_slots_do_not_change_the_game_logits(difficulty):
    torch.manual_seed(0)
    cfg = tiny()
    m = Generator(cfg).eval()
    g = game_batch(cfg, difficulty, [1.0])
    ref = m.game_logits(g)
    g.notes[~g.notes_mask] = 123.0
    g.walls[~g.walls_mask] = -7.0
    assert torch.allclose(m.game_logits(g), ref, atol=1e-6)
    g.notes[g.notes_mask] += 0.5
    assert not torch.allclose(m.game_logits(g), ref, atol=1e-4)


def test_jsd_is_zero_for_equal_symmetric_positive_and_bounded():
    g = torch.Generator().manual_seed(0)
    a = torch.randn(3, 16, 8, generator=g)
    b = torch.randn(3, 16, 8, generator=g)
    assert jsd_match(a, a).abs() < 1e-6
    assert jsd_match(a, a + 3.0).abs() < 1e-6  # logits up to a constant are the same distribution
    assert torch.isclose(jsd_match(a, b), jsd_match(b, a))
    assert jsd_match(a, b) > 0
    far = torch.full((1, 16, 8), -50.0)
    far_b = far.clone()
    far[..., 0] = 50.0
    far_b[..., 1] = 50.0
    assert torch.isclose(jsd_match(far, far_b), torch.tensor(16 * 2 * math.log(2.0)), rtol=1e-4)


def test_straight_through_samples_are_one_hot_and_pass_gradients():
    logits = torch.randn(4, 16, 8, requires_grad=True)
    hard, soft = gumbel_onehot(logits, 1.0, torch.Generator().manual_seed(1))
    assert torch.all(hard.detach().sum(-1) == 1) and set(hard.detach().unique().tolist()) <= {0.0, 1.0}
    (hard * torch.arange(8.0)).sum().backward()
    assert logits.grad is not None and logits.grad.abs().sum() > 0


def test_reconstruction_gradient_reaches_the_encoder_through_the_sampled_code(difficulty):
    torch.manual_seed(0)
    for matching in ("jsd", "mse"):
        cfg = tiny(matching=matching)
        m = Generator(cfg)
        keys = torch.randn(4, cfg.keyframes, 27)
        loss, parts, _ = m.chunk_loss(keys, game_batch(cfg, difficulty, [0.0, 1.0, 2.0, 3.0]), torch.Generator().manual_seed(0))
        loss.backward()
        enc = next(m.vae.encoder.parameters()).grad
        game = next(m.game.parameters()).grad
        assert enc is not None and enc.abs().sum() > 0
        assert game is not None and game.abs().sum() > 0
        assert parts["recon"] > 0 and parts["match"] > 0


def test_mse_match_is_zero_for_identical_samples():
    x = torch.nn.functional.one_hot(torch.randint(0, 8, (2, 16)), 8).float()
    assert mse_match(x, x) == 0
    assert mse_match(x, x.roll(1, -1)) > 0


def test_argmax_sampling_is_deterministic_and_sampling_follows_the_noise(difficulty):
    torch.manual_seed(0)
    cfg = tiny()
    m = Generator(cfg).eval()
    zg = m.game_logits(game_batch(cfg, difficulty, [1.0]))
    a = m.sample_keys(zg, 3, argmax=True)
    assert torch.equal(a[:, 0], a[:, 1])
    s1 = m.sample_keys(zg, 3, torch.Generator().manual_seed(5))
    s2 = m.sample_keys(zg, 3, torch.Generator().manual_seed(5))
    s3 = m.sample_keys(zg, 3, torch.Generator().manual_seed(6))
    assert torch.equal(s1, s2) and not torch.equal(s1, s3)

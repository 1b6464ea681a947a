"""Window streaming, a tiny training run, checkpoints and identical resume."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch
from conftest import make_motion

from robosaber.errors import InputError
from robosaber.generator.config import GeneratorConfig, tiny
from robosaber.generator.dataset import WindowStream, collate, windows_from_pair
from robosaber.generator.train import load_generator, train


def test_windows_hold_the_recorded_keyframes_and_features(pairs):
    cfg = tiny()
    motion, diff = pairs[0]
    ws = windows_from_pair(motion, diff, cfg, np.random.default_rng(0), count=3)
    assert len(ws) == 3
    w = ws[0]
    assert w["keyframes"].shape == (cfg.history + cfg.rollout_chunks * cfg.keyframes, 27)
    assert w["notes"].shape == (cfg.rollout_chunks, cfg.n_objects, 14) and w["notes_mask"].dtype == bool
    pose = motion.to_pose27()
    # find the anchor: the keyframes are stride-spaced frames of the recording
    hits = [f for f in range(len(pose)) if np.allclose(pose[f], w["keyframes"][0])]
    f0 = hits[0] + (cfg.history - 1) * cfg.stride
    assert np.allclose(w["keyframes"], pose[hits[0] : f0 + cfg.rollout_chunks * cfg.chunk_frames + 1 : cfg.stride])
    assert windows_from_pair(make_motion(0.3), diff, cfg, np.random.default_rng(0)) == []


def test_stream_replays_identically_and_epochs_differ(pairs):
    cfg = tiny()
    s = WindowStream(pairs, cfg, seed=3)
    a = [w["keyframes"] for w in s]
    b = [w["keyframes"] for w in s]
    c = [w["keyframes"] for w in s.with_epoch(1)]
    assert len(a) == len(pairs) * cfg.windows_per_recording
    assert all(np.array_equal(x, y) for x, y in zip(a, b))
    assert not all(np.array_equal(x, y) for x, y in zip(a, c))
    batch = collate(list(s)[:5])
    assert batch["keyframes"].shape[0] == 5


def test_iter_from_skips_exactly_without_recomputing(pairs):
    cfg = tiny(shuffle_buffer=10)  # 4 windows per recording: blocks of 3 recordings (12 windows)
    s = WindowStream(pairs * 2, cfg, seed=2)
    full = [w["keyframes"] for w in s]
    assert len(full) == 32
    for k in (0, 3, 12, 13, 30, 32):
        rest = [w["keyframes"] for w in s.iter_from(k)]
        assert len(rest) == len(full) - k
        assert all(np.array_equal(a, b) for a, b in zip(rest, full[k:]))


def test_tiny_training_lowers_the_loss_and_calls_validation(pairs, tmp_path):
    cfg = tiny(scheduled_sampling=False, log_every=1, val_every=20, checkpoint_every=1000)
    calls = []

    def val_fn(model, step):
        calls.append(step)
        return {"score": 0.5}

    res = train(cfg, WindowStream(pairs, cfg, seed=0), val_fn=val_fn, checkpoint_dir=tmp_path, max_steps=40)
    first = np.mean([r["recon"] for r in res.metrics[:5]])
    last = np.mean([r["recon"] for r in res.metrics[-5:]])
    assert last < 0.5 * first
    assert calls == [20, 40] and res.last("val_score") == 0.5
    saved = GeneratorConfig.load(tmp_path / "config.json")
    assert saved == cfg
    assert json.loads((tmp_path / "metrics.json").read_text())[-1]["step"] == 40
    m = load_generator(tmp_path)
    for a, b in zip(m.state_dict().values(), res.model.state_dict().values()):
        assert torch.equal(a, b)


def test_resume_continues_identically(pairs, tmp_path):
    cfg = tiny(checkpoint_every=3, ss_start_step=0, ss_end_step=4, ss_max_prob=0.8)
    stream = WindowStream(pairs, cfg, seed=1)
    straight = train(cfg, stream, checkpoint_dir=tmp_path / "a", max_steps=6)
    train(cfg, stream, checkpoint_dir=tmp_path / "b", max_steps=3)
    resumed = train(cfg, stream, checkpoint_dir=tmp_path / "b", max_steps=6)
    assert resumed.step == 6
    for (k, a), b in zip(straight.model.state_dict().items(), resumed.model.state_dict().values()):
        assert torch.equal(a, b), k
    assert [r["loss"] for r in straight.metrics] == [r["loss"] for r in resumed.metrics]
    assert straight.metrics[-1]["ss_prob"] > 0
    # a different model shape must not silently resume from this directory
    with pytest.raises(InputError, match="channels"):
        train(cfg.replace(channels=8), stream, checkpoint_dir=tmp_path / "b", max_steps=7)


def test_resume_from_a_plain_window_list_is_identical(pairs, tmp_path):
    cfg = tiny(checkpoint_every=2, scheduled_sampling=False)
    windows = list(WindowStream(pairs[:2], cfg, seed=0))  # 16 windows: batches straddle epochs
    straight = train(cfg, windows, checkpoint_dir=tmp_path / "a", max_steps=5)
    train(cfg, windows, checkpoint_dir=tmp_path / "b", max_steps=3)
    resumed = train(cfg, windows, checkpoint_dir=tmp_path / "b", max_steps=5)
    for a, b in zip(straight.model.state_dict().values(), resumed.model.state_dict().values()):
        assert torch.equal(a, b)
    with pytest.raises(InputError, match="no windows"):
        train(cfg, [], max_steps=1)


def test_scheduled_sampling_schedule():
    cfg = tiny(ss_start_step=10, ss_end_step=20, ss_max_prob=0.5)
    assert cfg.ss_prob(5) == 0 and cfg.ss_prob(15) == pytest.approx(0.25) and cfg.ss_prob(99) == 0.5
    assert cfg.replace(scheduled_sampling=False).ss_prob(99) == 0

"""Tracking environment: observation layout, rewards, termination, resets."""

import numpy as np
import torch

from robosaber.motion.types import Motion3p
from robosaber.tracker.env import ACT_DIM, OBS_DIM, EnvConfig, TrackingEnv
from robosaber.tracker.motions import swing_motion, swing_motions


def test_observation_layout_and_baseline_reward():
    env = TrackingEnv(swing_motions(2, 2.0), 3, mode="train", seed=1)
    obs = env.observe()
    assert obs.shape == (3, OBS_DIM) and torch.isfinite(obs).all()
    # root height first; the right hand target sits right of the root in the heading frame
    assert torch.allclose(obs[:, 0], env.backend.state()["xpos"][:, 0, 2].float())
    task = obs[:, 358:].reshape(3, 3, 24)
    assert torch.all(task[:, 2, 16] < 0) and torch.all(task[:, 1, 16] > 0)  # target y rel. root
    r0 = [env.step(torch.zeros(3, ACT_DIM))[1].mean() for _ in range(5)]
    env2 = TrackingEnv(swing_motions(2, 2.0), 3, mode="train", seed=1)
    g = torch.Generator().manual_seed(0)
    r1 = [env2.step(torch.rand(3, ACT_DIM, generator=g) * 2 - 1)[1].mean() for _ in range(5)]
    assert np.mean(r0) > np.mean(r1) + 0.2  # random full-scale actions cost power and tracking


def test_termination_when_target_far():
    m = swing_motion(2.0, seed=0, intensity=0.0)
    pos = m.pos.copy()
    pos[30:, 2, 0] += 0.6  # right controller jumps 0.6 m forward after 0.5 s
    env = TrackingEnv([Motion3p(pos=pos, quat=m.quat)], 1, mode="track", cfg=EnvConfig(term_dist_m=0.25))
    hit = None
    for k in range(40):
        _, _, term, _, info = env.step(torch.zeros(1, ACT_DIM))
        if term.any():
            hit = k
            break
    assert hit is not None and 12 <= hit <= 17  # 30 Hz: the jump comes at control frame 15
    assert int(env.resets[0]) == 1 and int(env.falls[0]) == 0


def test_still_motion_baseline_tracks_closely():
    env = TrackingEnv([swing_motion(2.0, seed=0, intensity=0.0)], 1, mode="track")
    errs = []
    for _ in range(45):
        _, _, _, _, info = env.step(torch.zeros(1, ACT_DIM))
        errs.append(info["pos_err"].numpy())
    assert np.max(errs) < 0.1 and int(env.resets[0]) == 0


def test_track_mode_stops_at_motion_end():
    env = TrackingEnv([swing_motion(0.5, seed=0)], 1, mode="track")
    n = int(env.bank.lengths[0])
    for _ in range(n + 3):
        env.step(torch.zeros(1, ACT_DIM))
    assert bool(env.finished[0]) and int(env.frame[0]) == n - 1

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


def test_ik_references_are_cached_across_hand_mass_and_reused_exactly(monkeypatch):
    from robosaber.tracker import env as env_mod
    from robosaber.tracker.body import BodyParams
    from robosaber.tracker.retarget import reference_poses, resample

    cache = env_mod.REFERENCE_CACHE
    cache.clear()
    motions = swing_motions(2, 1.0, seed=3)
    light = BodyParams(height_m=1.6)
    heavy = light.with_(hand_mass_scale=20.0)
    first = env_mod._retarget_all(light, motions, 2, 1)
    assert (cache.hits, cache.misses) == (0, 2)
    again = env_mod._retarget_all(heavy, motions, 2, 1)  # masses do not change the IK
    assert (cache.hits, cache.misses) == (2, 2)
    for a, b in zip(first, again):
        assert all(x is y for x, y in zip(a, b))
    fresh = reference_poses(light, motions[0], 2)
    assert all(np.array_equal(x, y) for x, y in zip(first[0], fresh))
    # another height, motion or iteration count is a new solve
    env_mod._retarget_all(BodyParams(height_m=1.7), motions[:1], 2, 1)
    env_mod._retarget_all(light, [resample(motions[0], 30.0)], 2, 1)
    env_mod._retarget_all(light, motions[:1], 3, 1)
    assert cache.misses == 5
    # the bound evicts the oldest entries; 0 turns the cache off
    one = sum(a.nbytes for a in first[0])
    monkeypatch.setenv("ROBOSABER_IK_CACHE_MB", str(1.5 * one / 2**20))
    cache.clear()
    env_mod._retarget_all(light, motions, 2, 1)
    assert len(cache.items) == 1 and cache.nbytes == one
    env_mod._retarget_all(light, motions[1:], 2, 1)
    assert cache.hits == 1
    monkeypatch.setenv("ROBOSABER_IK_CACHE_MB", "0")
    cache.clear()
    env_mod._retarget_all(light, motions, 2, 1)
    env_mod._retarget_all(light, motions, 2, 1)
    assert cache.hits == 0 and not cache.items and cache.nbytes == 0
    cache.clear()


def _spinning(nv: int, speed: float) -> torch.Tensor:
    """Every hinge at ``speed`` rad/s with fixed random signs: a state C MuJoCo cannot integrate."""
    v = torch.zeros(1, nv, dtype=torch.float64)
    v[:, 6:] = speed * torch.tensor(np.random.default_rng(0).choice([-1.0, 1.0], nv - 6))
    return v


def test_unphysical_reference_speed_is_counted_not_silent(mujoco_warnings):
    """The backend counts the numerical failure (MuJoCo resets the world to its T-pose) that a
    100 rad/s state causes: the instability of issue 17, which printed only a warning."""
    env = TrackingEnv(swing_motions(1, 2.0), 1, mode="track")
    st = env.backend.state()
    env.backend.set_state(torch.tensor([0]), st["qpos"].clone(), _spinning(st["qvel"].shape[1], 100.0))
    for _ in range(3):
        env.backend.step(st["qpos"][:, 7:].float())
    assert env.backend.unstable.tolist() == [1]
    assert any("unstable" in w for w in mujoco_warnings)


def test_resets_from_jumping_ik_references_are_stable():
    """A reset takes the reference pose with its speeds clamped (the IK's finite differences reach
    100 rad/s where its solution jumps): no world blows up, with hands x1 or x20."""
    from robosaber.tracker.body import BodyParams
    from robosaber.tracker.env import RESET_MAX_HINGE_SPEED

    for scale in (1.0, 20.0):
        env = TrackingEnv(swing_motions(1, 2.0), 2, [BodyParams(hand_mass_scale=scale)] * 2, mode="track")
        env.bank.ref_qvel[:] = _spinning(env.bank.ref_qvel.shape[-1], 100.0).to(env.bank.ref_qvel.dtype)
        for frame in (0, 20, 40):
            env._reset_to(torch.arange(2), torch.full((2,), frame))
            assert float(env.backend.state()["qvel"][:, 6:].abs().max()) <= RESET_MAX_HINGE_SPEED + 1e-9
            for _ in range(3):
                env.step(torch.zeros(2, ACT_DIM))
        assert env.backend.unstable.tolist() == [0, 0]


def test_a_deep_duck_is_not_a_fall_but_a_collapse_is():
    """A head below ``fall_head_frac`` of standing height is a fall only when it is also well
    below its target: a body following a player's deep duck is not reset as fallen."""
    m = swing_motion(1.5, seed=0, intensity=0.0)
    pos = m.pos.copy()
    pos[15:, :, 2] -= 0.65  # from 0.25 s on, the whole player 0.65 m lower (head 1.5 -> 0.85 m)
    env = TrackingEnv([Motion3p(pos=pos, quat=m.quat)], 1, mode="track")
    frame = torch.tensor([20])
    env._reset_to(torch.tensor([0]), frame)
    head = float(env.backend.state()["site_pos"][0, 0, 2])
    assert head < env.cfg.fall_head_frac * float(env._head_h[0])  # below the old fall height
    _, _, term, _, info = env.step(torch.zeros(1, ACT_DIM))
    assert not bool(info["fell"][0]) and not bool(term[0])
    st = env.backend.state()
    q = st["qpos"].clone()
    q[:, 2] -= 0.6  # the body sunk 0.6 m further, far below its ducking target
    env.backend.set_state(torch.tensor([0]), q, torch.zeros_like(st["qvel"]))
    _, _, term, _, info = env.step(torch.zeros(1, ACT_DIM))
    assert bool(info["fell"][0]) and int(env.falls[0]) == 1

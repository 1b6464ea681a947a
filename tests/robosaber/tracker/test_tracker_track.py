"""Public track API and evaluation metrics."""

import numpy as np
import pytest

from robosaber.tracker.body import BodyParams
from robosaber.tracker.evaluate import evaluate
from robosaber.tracker.motions import swing_motion, swing_motions
from robosaber.tracker.track import track


def test_track_outputs_and_metrics():
    ms = swing_motions(2, 1.5) + [swing_motion(1.0, seed=7, intensity=0.0, height_m=1.7)]
    params = [BodyParams(), BodyParams(hand_mass_scale=20.0), BodyParams(height_m=1.7)]
    res = track(ms, params)
    for i, m in enumerate(ms):
        n = len(res.target[i])
        assert n == int(round(m.duration_s * 30)) or n == int(np.floor((len(m) - 1) * 0.5)) + 1
        assert res.qpos[i].shape == (n, 76)
        assert len(res.motion[i]) == n and res.motion[i].fps == 30.0
        assert res.pos_err[i].shape == (n, 3)
        np.testing.assert_allclose(res.pos_err[i][1:], np.linalg.norm(
            res.motion[i].pos[1:] - res.target[i].pos[1:], axis=-1), atol=1e-4)
    # the still motion is tracked closely by the IK baseline, with the taller body
    assert res.pos_err[2].max() < 0.1
    assert res.motion[2].pos[:, 0, 2].mean() == pytest.approx(1.7, abs=0.08)
    met = evaluate(res)
    pe = np.concatenate(res.pos_err)
    assert met.pos_mean_m["left"] == pytest.approx(pe[:, 1].mean())
    assert met.pos_p95_m["head"] == pytest.approx(np.percentile(pe[:, 0], 95))
    assert met.frames == pe.shape[0] and met.minutes == pytest.approx(pe.shape[0] / 30 / 60)
    assert met.resets == int(res.resets.sum()) and met.resets_per_min == pytest.approx(met.resets / met.minutes)
    assert "head" in met.table()


def test_track_accepts_pose27_batch():
    ms = swing_motions(2, 0.5)
    batch = np.stack([m.to_pose27() for m in ms])
    res = track(batch)
    ref = track(ms)
    assert len(res.qpos) == 2
    for a, b in zip(res.qpos, ref.qpos):
        np.testing.assert_allclose(a, b, atol=1e-4)  # pose27 round trip is float32-exact enough
    from robosaber.errors import InputError

    with pytest.raises(InputError):
        track(np.zeros((2, 10, 9)))


def test_the_policy_file_carries_its_environment_and_track_uses_it(tmp_path):
    """A policy trained with PD targets one frame ahead is tracked that way: the settings travel
    in policy.pt; an older file without them gets the defaults, and ``env=`` overrides either."""
    import torch

    from robosaber.tracker.env import EnvConfig
    from robosaber.tracker.policy import ActorCritic

    pol = ActorCritic()
    pol.env_cfg = EnvConfig(ref_lead_frames=1)
    pol.save(tmp_path / "lead.pt")
    assert ActorCritic.load(tmp_path / "lead.pt").env_cfg.ref_lead_frames == 1
    blob = torch.load(tmp_path / "lead.pt", weights_only=False)
    blob["env_cfg"]["a_setting_from_the_future"] = 3
    old = {k: v for k, v in blob.items() if k != "env_cfg"}
    torch.save(blob, tmp_path / "newer.pt")
    torch.save(old, tmp_path / "old.pt")
    assert ActorCritic.load(tmp_path / "newer.pt").env_cfg.ref_lead_frames == 1
    assert ActorCritic.load(tmp_path / "old.pt").env_cfg is None
    ms = swing_motions(1, 1.5, seed=3)
    lead, plain = track(ms, policy=tmp_path / "lead.pt"), track(ms, policy=tmp_path / "old.pt")
    forced = track(ms, policy=tmp_path / "old.pt", env=EnvConfig(ref_lead_frames=1))
    np.testing.assert_allclose(lead.qpos[0], forced.qpos[0], atol=1e-9)
    assert np.abs(lead.qpos[0] - plain.qpos[0]).max() > 1e-3
    assert lead.unstable.tolist() == [0] and lead.fall_frames[0].size == 0


def test_leading_the_reference_by_a_frame_cuts_the_lag_of_fast_swings():
    """The PD loop trails its target by about a control frame: with the targets one frame ahead the
    IK baseline's hands follow a fast swing (up to 4 m/s) more closely."""
    from robosaber.tracker.env import EnvConfig

    ms = swing_motions(2, 3.0, seed=11, intensity=1.0)
    lag = [evaluate(track(ms, policy=None, env=EnvConfig(ref_lead_frames=k))) for k in (0, 1)]
    hands = [(m.pos_mean_m["left"] + m.pos_mean_m["right"]) / 2 for m in lag]
    assert hands[1] < 0.9 * hands[0]


@pytest.fixture
def env_configs(monkeypatch) -> list:
    """The ``EnvConfig`` of every ``TrackingEnv`` that ``track`` builds, in order."""
    import robosaber.tracker.track as T

    seen = []
    real_env = T.TrackingEnv

    def spy(*args, cfg=None, **kw):
        seen.append(cfg)
        return real_env(*args, cfg=cfg, **kw)

    monkeypatch.setattr(T, "TrackingEnv", spy)
    return seen


def test_arm_ik_adds_the_online_arm_ik_to_the_policys_environment(env_configs):
    """``track(..., arm_ik=True)`` runs the environment saved with the policy with the online arm IK
    on top (``with_online_arm_ik``), whatever else it holds; without it, that environment as is."""
    from robosaber.errors import InputError
    from robosaber.tracker.env import EnvConfig, with_balance, with_online_arm_ik
    from robosaber.tracker.policy import IKBaseline

    pol = IKBaseline()
    pol.env_cfg = EnvConfig(ref_lead_frames=1)
    motion = swing_motion(0.5, seed=2)
    track(motion, policy=pol)
    track(motion, policy=pol, arm_ik=True)
    track(motion, policy=pol, arm_ik=True, balance=True)
    plain, armed, balanced = env_configs
    assert plain.arm_ik_iters == 0 and plain.ref_lead_frames == 1 and plain.balance_gain == 0
    assert armed == with_online_arm_ik(plain) and armed.arm_ik_iters == 3
    assert balanced == with_balance(armed) and balanced.balance_gain == 2.0 and balanced.balance_deadband_m == 0.05
    track(motion, policy=pol, balance={"balance_gain": 1.0, "balance_deadband_m": 0.0})
    assert env_configs[-1].balance_gain == 1.0 and env_configs[-1].balance_deadband_m == 0.0 and env_configs[-1].balance_lead_s == 0.3
    with pytest.raises(InputError, match="unknown balance settings"):
        with_balance(EnvConfig(), {"balance_gian": 1.0})


def test_arm_ik_and_balance_false_turn_off_what_the_policy_saved(env_configs):
    """A policy trained with the arm IK and the balance feedback saves them on: ``None`` keeps them,
    ``False`` turns them off (the CLI's ``--no-arm-ik`` / ``--no-balance``)."""
    from robosaber.tracker.env import EnvConfig, with_balance, with_online_arm_ik
    from robosaber.tracker.policy import IKBaseline

    pol = IKBaseline()
    pol.env_cfg = with_balance(with_online_arm_ik(EnvConfig(ref_lead_frames=1)))
    motion = swing_motion(0.5, seed=3)
    track(motion, policy=pol)
    track(motion, policy=pol, arm_ik=False)
    track(motion, policy=pol, balance=False)
    saved, no_arm, no_balance = env_configs
    assert saved.arm_ik_iters == 3 and saved.balance_gain == 2.0
    assert no_arm.arm_ik_iters == 0 and no_arm.balance_gain == 2.0
    assert no_balance.balance_gain == 0.0 and no_balance.arm_ik_iters == 3 and no_balance.ref_lead_frames == 1


def test_a_saber_far_off_is_left_to_the_physics_below_its_reset_distance():
    """A saber target that jumps 0.7 m away for 0.3 s: the head's 0.5 m would reset the body; the
    sabers' own distance (1 m by default) leaves the arm to follow by itself and counts the
    excursion instead; the shipped policy's arm is back on the target once the target is back."""
    from pathlib import Path

    from robosaber.motion.types import Motion3p

    policy = Path(__file__).resolve().parents[3] / "models" / "tracker" / "policy.pt"

    m = swing_motion(1.5, seed=3, intensity=0.0)
    pos = m.pos.copy()
    pos[30:48, 2] += [0.0, -0.7, 0.0]  # the right saber 0.7 m further out to the side
    m = Motion3p(pos, m.quat, m.t0, m.fps)
    strict = track(m, policy=policy, hand_reset_dist_m=None)
    assert strict.resets[0] >= 1 and strict.hand_excursions[0] == 0
    loose = track(m, policy=policy)
    assert loose.resets[0] == 0 and loose.hand_excursions[0] == 1
    k = int(loose.excursion_frames[0][0])
    assert loose.pos_err[0][k, 2] > 0.5 >= loose.pos_err[0][k - 1, 2] and k == pytest.approx(15, abs=1)
    assert loose.pos_err[0][-10:, 2].max() < 0.03  # back on its target by physics


def test_excursion_starts_counts_each_entry_once_and_not_at_resets():
    from robosaber.tracker.track import excursion_starts

    e = np.zeros((10, 3))
    e[2:4, 1] = 0.6  # one excursion of the left saber over two frames
    e[6, 2] = 0.7  # one of the right saber, at a frame that was reset
    e[8, 0] = 0.9  # the head does not count
    np.testing.assert_array_equal(excursion_starts(e, 0.5, np.array([6])), [2])
    np.testing.assert_array_equal(excursion_starts(e, 0.5, np.array([], dtype=int)), [2, 6])

"""Online arm IK: arm PD targets re-solved on the simulated (drifted) body."""

import numpy as np
import torch

from robosaber.motion.types import quat_to_matrix
from robosaber.tracker.body import BodyParams
from robosaber.tracker.env import ACT_DIM, EnvConfig, TrackingEnv
from robosaber.tracker.motions import swing_motion
from robosaber.tracker.online_ik import OnlineArmIK
from robosaber.tracker.retarget import Retargeter, resample


def test_arm_ik_compensates_a_drifted_pelvis():
    m = resample(swing_motion(1.0, seed=0), 30.0)
    rt = Retargeter(BodyParams())
    r = rt.solve(m)
    k = 10
    q_ref = r.qpos[k]
    q_sim = q_ref.copy()
    q_sim[:2] += [0.05, -0.04]  # the simulated pelvis 6.4 cm off the reference, arms as the reference
    before = np.linalg.norm(rt.site_poses(q_sim)[0][1:] - m.pos[k, 1:], axis=-1)
    s = OnlineArmIK(BodyParams(), iters=3)
    q = s.solve(q_sim, q_ref, m.pos[k], quat_to_matrix(m.quat[k]))
    after = np.linalg.norm(rt.site_poses(q)[0][1:] - m.pos[k, 1:], axis=-1)
    assert before.min() > 0.05 and after.max() < 0.01
    # only the arm joints moved, inside their ranges
    moved = np.nonzero(np.abs(q - q_sim) > 1e-12)[0]
    assert set(moved.tolist()) <= set((s.ctrl_index + 7).tolist())
    lo, hi = s.model.jnt_range[1:, 0], s.model.jnt_range[1:, 1]
    assert np.all(q[7:] >= lo - 1e-9) and np.all(q[7:] <= hi + 1e-9)


def test_the_re_solve_keeps_the_shoulders_off_their_gimbal_line():
    m = resample(swing_motion(1.0, seed=0), 30.0)
    rt = Retargeter(BodyParams())
    k = 10
    q_ref = rt.solve(m).qpos[k]
    free, bounded = OnlineArmIK(BodyParams(), iters=3), OnlineArmIK(BodyParams(), iters=3, shoulder_y_max_rad=0.2)
    ya = bounded._shoulder_y
    want = rt.site_poses(q_ref)[0][1:].copy()
    q_sim = q_ref.copy()
    q_sim[:2] += [0.12, 0.1]  # far enough off that the free re-solve turns the shoulders a lot
    pos, rot = m.pos[k].copy(), quat_to_matrix(m.quat[k])
    pos[1:] = want
    q_free = free.solve(q_sim, q_ref, pos, rot)
    q_b = bounded.solve(q_sim, q_ref, pos, rot)
    bound = np.maximum(np.abs(q_ref[ya]), 0.2)
    assert np.any(np.abs(q_free[ya]) > bound + 0.01)  # the bound binds here
    assert np.all(np.abs(q_b[ya]) <= bound + 1e-12)
    # a bound below the reference's angle keeps the reference's magnitude as the limit
    q_zero = OnlineArmIK(BodyParams(), iters=3, shoulder_y_max_rad=0.0).solve(q_sim, q_ref, pos, rot)
    assert np.all(np.abs(q_zero[ya]) <= np.abs(q_ref[ya]) + 1e-12)
    assert np.abs(q_zero[ya] - q_ref[ya]).max() < np.abs(q_free[ya] - q_ref[ya]).max()


def test_env_with_online_arm_ik_runs_and_is_off_by_default():
    m = swing_motion(1.0, seed=1)
    assert EnvConfig().arm_ik_iters == 0
    env = TrackingEnv([m], 1, mode="track", cfg=EnvConfig(ref_lead_frames=1, arm_ik_iters=2,
                                                          arm_ik_predict_s=1 / 15, arm_ik_max_dev_rad=0.3))
    for _ in range(10):
        obs, _, _, _, info = env.step(torch.zeros(1, ACT_DIM))
    assert torch.isfinite(obs).all() and float(info["pos_err"].max()) < 0.25


def test_dropping_the_residual_on_resolved_joints_ignores_the_policys_arm_actions():
    m = swing_motion(1.0, seed=2)
    cfg = EnvConfig(ref_lead_frames=1, arm_ik_iters=2, arm_ik_max_dev_rad=0.3, arm_ik_residual=False)
    envs = [TrackingEnv([m], 1, mode="track", cfg=cfg) for _ in range(3)]
    arm = torch.as_tensor(OnlineArmIK(BodyParams()).ctrl_index)
    noisy = torch.zeros(1, ACT_DIM)
    noisy[:, arm] = 0.8
    legs = torch.zeros(1, ACT_DIM)
    legs[:, 0] = 0.8  # a joint outside the arms still acts
    for _ in range(5):
        q0 = envs[0].step(torch.zeros(1, ACT_DIM))[4]["qpos"]
        q1 = envs[1].step(noisy)[4]["qpos"]
        q2 = envs[2].step(legs)[4]["qpos"]
    assert torch.allclose(q0, q1) and not torch.allclose(q0, q2)


def test_with_online_arm_ik_sets_the_measured_settings_and_keeps_the_rest():
    from robosaber.tracker.env import with_online_arm_ik

    cfg = with_online_arm_ik(EnvConfig(ref_lead_frames=1, action_scale=0.4))
    assert cfg.arm_ik_iters == 3 and cfg.arm_ik_max_dev_rad == 0.3 and not cfg.arm_ik_residual
    assert cfg.arm_ik_predict_s == 0.0667 and cfg.ref_lead_frames == 1 and cfg.action_scale == 0.4

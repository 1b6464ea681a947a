"""Batched torch arm IK against the one-world C MuJoCo reference (``online_ik``)."""

import mujoco
import numpy as np
import pytest
import torch

from robosaber.tracker.batched_ik import BatchedArmIK, rotation_vector
from robosaber.tracker.body import BodyParams
from robosaber.tracker.online_ik import OnlineArmIK, arm_targets
from robosaber.tracker.retarget import rotation_error

BODIES = [BodyParams(), BodyParams(height_m=1.6)]


def _poses(models, geo, rng):
    q = np.zeros((len(geo), models[0].nq))
    for w, g in enumerate(geo):
        m = models[g]
        q[w, :3] = [0.1, -0.2, 0.95]
        r = rng.normal(size=4)
        q[w, 3:7] = r / np.linalg.norm(r)
        q[w, 7:] = np.clip(rng.normal(scale=0.4, size=m.nq - 7), m.jnt_range[1:, 0], m.jnt_range[1:, 1])
    return q


def test_forward_kinematics_matches_mujoco():
    rng = np.random.default_rng(0)
    solvers = [OnlineArmIK(p) for p in BODIES]
    models = [s.model for s in solvers]
    geo = np.array([0, 1, 1, 0])
    ik = BatchedArmIK(models, geo)
    q = _poses(models, geo, rng)
    xpos, xrot, _ = ik.forward(torch.tensor(q))
    spos, srot = ik.sites(xpos, xrot)
    for w, g in enumerate(geo):
        d = mujoco.MjData(models[g])
        d.qpos[:] = q[w]
        mujoco.mj_kinematics(models[g], d)
        np.testing.assert_allclose(xpos[w].numpy(), d.xpos, atol=1e-12)
        np.testing.assert_allclose(xrot[w].numpy(), d.xmat.reshape(-1, 3, 3), atol=1e-12)
        np.testing.assert_allclose(spos[w].numpy(), d.site_xpos, atol=1e-12)
        np.testing.assert_allclose(srot[w].numpy(), d.site_xmat.reshape(-1, 3, 3), atol=1e-12)


def test_rotation_vector_matches_the_references_rotation_error():
    rng = np.random.default_rng(1)
    for angle in (0.0, 1e-6, 0.3, 2.0, 3.1):
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        r = np.empty(9)
        quat = np.concatenate([[np.cos(angle / 2)], np.sin(angle / 2) * axis])
        mujoco.mju_quat2Mat(r, quat)
        r = r.reshape(3, 3)
        got = rotation_vector(torch.tensor(r)).numpy()
        np.testing.assert_allclose(got, rotation_error(r, np.eye(3)), atol=1e-9)
        np.testing.assert_allclose(got, angle * axis, atol=1e-9)


@pytest.mark.parametrize("head", [False, True])
def test_batched_targets_match_the_reference_solver(head):
    rng = np.random.default_rng(2)
    solvers = [OnlineArmIK(p, iters=3, head=head, max_dev_rad=0.3) for p in BODIES]
    models = [s.model for s in solvers]
    geo = np.array([0, 1, 0, 1, 1])
    ik = BatchedArmIK(models, geo, iters=3, head=head, max_dev_rad=0.3)
    q = _poses(models, geo, rng)
    q_ref = q + rng.normal(scale=0.1, size=q.shape)
    q_ref[:, :7] = q[:, :7]
    spos, srot = ik.sites(*ik.forward(torch.tensor(q))[:2])
    pos = spos.numpy() + rng.normal(scale=0.05, size=(len(geo), 3, 3))  # a few cm off: work for the IK
    rot = srot.numpy()
    qvel = rng.normal(size=(len(geo), models[0].nv))
    ctrl = rng.normal(size=(len(geo), models[0].nu))
    want = arm_targets(solvers, geo, q, q_ref, pos, rot, ctrl, qvel, 0.0667)
    got = ik.targets(*(torch.tensor(x) for x in (q, q_ref, pos, rot, ctrl, qvel)), horizon_s=0.0667).numpy()
    np.testing.assert_allclose(got, want, atol=1e-10)
    assert np.abs(got - ctrl).max() > 1e-3  # the solve moved the arm targets
    np.testing.assert_array_equal(ik.ctrl_index.numpy(), solvers[0].ctrl_index)


def test_batched_targets_match_the_reference_solver_with_the_shoulder_bound():
    rng = np.random.default_rng(3)
    solvers = [OnlineArmIK(p, iters=3, max_dev_rad=0.3, shoulder_y_max_rad=1.42) for p in BODIES]
    models = [s.model for s in solvers]
    geo = np.array([0, 1, 0, 1])
    ik = BatchedArmIK(models, geo, iters=3, max_dev_rad=0.3, shoulder_y_max_rad=1.42)
    ya = solvers[0]._shoulder_y
    q = _poses(models, geo, rng)
    q[:, ya] = [[1.35, -1.38], [1.5, -1.3], [-1.4, 1.6], [1.2, -1.45]]  # near and past the gimbal line
    q_ref = q + rng.normal(scale=0.1, size=q.shape)
    q_ref[:, :7] = q[:, :7]
    spos, srot = ik.sites(*ik.forward(torch.tensor(q))[:2])
    pos = spos.numpy() + rng.normal(scale=0.08, size=(len(geo), 3, 3))
    rot = srot.numpy()
    ctrl = rng.normal(size=(len(geo), models[0].nu))
    want = arm_targets(solvers, geo, q, q_ref, pos, rot, ctrl)
    got = ik.targets(*(torch.tensor(x) for x in (q, q_ref, pos, rot, ctrl))).numpy()
    np.testing.assert_allclose(got, want, atol=1e-10)
    y = got[:, ya - 7]
    assert np.all(np.abs(y) <= np.maximum(np.abs(q_ref[:, ya]), 1.42) + 1e-12)


def test_integrate_matches_mj_integrate_pos():
    rng = np.random.default_rng(3)
    m = OnlineArmIK(BodyParams()).model
    q = _poses([m], np.zeros(3, dtype=int), rng)
    qvel = rng.normal(size=(3, m.nv))
    got = BatchedArmIK.integrate(torch.tensor(q), torch.tensor(qvel), 0.05).numpy()
    for w in range(3):
        want = q[w].copy()
        mujoco.mj_integratePos(m, want, qvel[w], 0.05)
        np.testing.assert_allclose(got[w], want, atol=1e-12)


def test_general_hinges_path_matches_the_coordinate_axis_path():
    rng = np.random.default_rng(4)
    m = OnlineArmIK(BodyParams()).model
    geo = np.zeros(3, dtype=int)
    fast = BatchedArmIK([m], geo)
    general = BatchedArmIK([m], geo)
    general._axis_index = {}  # Rodrigues and anchors for every hinge, as for a body of other joints
    q = torch.tensor(_poses([m], geo, rng))
    for a, b in zip(fast.forward(q)[:2], general.forward(q)[:2]):
        torch.testing.assert_close(a, b, atol=1e-12, rtol=0)
    spos, srot = fast.sites(*fast.forward(q)[:2])
    pos = spos + 0.03
    torch.testing.assert_close(fast.solve(q, q, pos, srot), general.solve(q, q, pos, srot), atol=1e-12, rtol=0)


def test_env_steps_the_same_with_the_batched_and_the_per_world_arm_ik(monkeypatch):
    from robosaber.tracker import env as env_mod
    from robosaber.tracker.env import ACT_DIM, EnvConfig, TrackingEnv
    from robosaber.tracker.motions import swing_motion

    ms = [swing_motion(1.0, seed=5), swing_motion(1.0, seed=6)]
    cfg = EnvConfig(ref_lead_frames=1, arm_ik_iters=3, arm_ik_predict_s=0.0667, arm_ik_max_dev_rad=0.3,
                    arm_ik_residual=False)
    per_world = TrackingEnv(ms, 2, mode="track", cfg=cfg)
    monkeypatch.setattr(env_mod, "BATCHED_ARM_IK_MIN_WORLDS", 0)
    batched = TrackingEnv(ms, 2, mode="track", cfg=cfg)
    assert per_world._arm_ik_batched is None and batched._arm_ik_batched is not None
    for _ in range(10):
        a = per_world.step(torch.zeros(2, ACT_DIM))[4]["qpos"]
        b = batched.step(torch.zeros(2, ACT_DIM))[4]["qpos"]
    torch.testing.assert_close(a, b, atol=1e-5, rtol=0)

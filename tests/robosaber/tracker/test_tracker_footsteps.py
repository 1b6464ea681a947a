"""Planted feet: a foot stands until the pelvis has moved or turned past a trigger, then steps."""

import mujoco
import numpy as np

from robosaber.motion.types import Motion3p
from robosaber.tracker.footsteps import STEP_LIFT_M, STEP_TRIGGER_M, nominal_feet, plan_footsteps
from robosaber.tracker.motions import swing_motion
from robosaber.tracker.retarget import Retargeter, resample

FPS = 30.0
REST = np.array([[-0.05, 0.1], [-0.05, -0.1]])  # left, right (m, pelvis frame: x ahead, y left)
FOOT_Z = 0.09


def _plan(pelvis_xy, yaw):
    return plan_footsteps(np.asarray(pelvis_xy, float), np.asarray(yaw, float), FPS, REST, FOOT_Z)


def test_still_or_swaying_pelvis_keeps_both_feet_planted():
    t = np.arange(0, 4.0, 1 / FPS)
    sway = 0.8 * STEP_TRIGGER_M * np.sin(2 * np.pi * 0.7 * t)
    plan = _plan(np.stack([0.5 * sway, sway], -1), 0.15 * np.sin(t))
    assert plan.steps == 0 and not plan.swing.any()
    start = nominal_feet(np.zeros((1, 2)), np.zeros(1), REST)[0]
    np.testing.assert_allclose(plan.pos[:, :, :2], np.broadcast_to(start, (len(t), 2, 2)), atol=1e-12)
    np.testing.assert_allclose(plan.pos[..., 2], FOOT_Z)


def test_sidestep_leads_with_the_foot_on_that_side_and_ends_under_the_pelvis():
    t = np.arange(0, 3.0, 1 / FPS)
    y = np.clip(t - 0.5, 0.0, 0.4)  # 0.4 m to the right (-y) over 0.4 s, then still
    plan = _plan(np.stack([np.zeros_like(t), -y], -1), np.zeros_like(t))
    assert plan.steps >= 2
    first = np.argmax(plan.swing.any(axis=1))
    assert plan.swing[first, 1] and not plan.swing[first, 0]  # the right foot leads a step to the right
    assert not plan.swing.all(axis=1).any()  # one foot at a time
    # the left foot never crosses over the right one
    assert (plan.pos[:, 0, 1] - plan.pos[:, 1, 1] > 0.05).all()
    assert plan.pos[..., 2].max() <= FOOT_Z + STEP_LIFT_M + 1e-9
    assert plan.pos[plan.swing][:, 2].max() > FOOT_Z + 0.5 * STEP_LIFT_M  # lifted while it swings
    end = nominal_feet(np.array([[0.0, -0.4]]), np.zeros(1), REST)[0]
    np.testing.assert_allclose(plan.pos[-1, :, :2], end, atol=STEP_TRIGGER_M)
    np.testing.assert_allclose(plan.pos[-1, :, 2], FOOT_Z)


def test_turn_on_the_spot_turns_the_feet():
    t = np.arange(0, 3.0, 1 / FPS)
    yaw = np.clip(t - 0.5, 0.0, 1.0) * (np.pi / 2)  # a quarter turn to the left in 1 s
    plan = _plan(np.zeros((len(t), 2)), yaw)
    assert plan.steps >= 2
    np.testing.assert_allclose(plan.yaw[-1], np.pi / 2, atol=0.5)


def test_planted_reference_keeps_its_feet_while_the_head_sways():
    base = resample(swing_motion(3.0, seed=2), FPS)
    t = np.arange(len(base)) / FPS
    pos = base.pos.copy()
    pos[:, :, 1] += (0.07 * np.sin(2 * np.pi * 0.5 * t))[:, None]  # the whole player sways 7 cm sideways
    motion = Motion3p(pos=pos, quat=base.quat, fps=FPS)
    rt = Retargeter()
    feet = {}
    for planted in (False, True):
        res = rt.solve(motion, planted_feet=planted)
        assert np.mean(res.err_pos) < 0.015  # the tracked points are reached either way (m)
        xs = []
        for q in res.qpos:
            rt.data.qpos[:] = q
            mujoco.mj_kinematics(rt.model, rt.data)
            xs.append([rt.data.body(f).xpos.copy() for f in ("L_Ankle", "R_Ankle")])
        feet[planted] = np.array(xs)
    travel = {k: np.ptp(v[..., 1], axis=0).max() for k, v in feet.items()}
    assert travel[False] > 0.1  # sliding feet follow the pelvis
    assert travel[True] < 0.02  # planted feet stay put

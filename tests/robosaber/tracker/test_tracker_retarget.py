"""IK retargeting reaches the 3p targets and keeps the body plausible."""

import mujoco
import numpy as np

from robosaber.motion.types import Motion3p
from robosaber.tracker.motions import swing_motion
from robosaber.tracker.retarget import Retargeter, resample


def test_reaches_targets_and_feet_on_floor():
    motion = resample(swing_motion(2.0, seed=3), 30.0)
    rt = Retargeter()
    res = rt.solve(motion)
    assert res.qpos.shape == (len(motion), 76)
    assert np.mean(res.err_pos) < 0.01 and np.max(res.err_pos[1:]) < 0.03  # metres
    assert np.max(res.err_rot[1:]) < 0.15  # radians
    d, m = rt.data, rt.model
    for q in res.qpos[::10]:
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        for foot in ("L_Ankle", "R_Ankle"):
            assert abs(d.body(foot).xpos[2] - rt._foot_z) < 0.02
        assert d.body("Pelvis").xpos[2] > 0.8  # standing, not crouched
        # elbows below the shoulders: no chicken wings
        assert d.body("L_Elbow").xpos[2] < d.body("L_Shoulder").xpos[2]
        assert d.body("R_Elbow").xpos[2] < d.body("R_Shoulder").xpos[2]
    assert np.all(res.qpos[:, 7:] >= m.jnt_range[1:, 0] - 1e-9)
    assert np.all(res.qpos[:, 7:] <= m.jnt_range[1:, 1] + 1e-9)


def test_resample_keeps_endpoints():
    motion = swing_motion(1.0, seed=0)
    r = resample(motion, 30.0)
    assert r.fps == 30.0 and len(r) == 30
    np.testing.assert_allclose(r.pos[0], motion.pos[0])
    np.testing.assert_allclose(r.pos[10], motion.pos[20], atol=1e-6)
    np.testing.assert_allclose(np.linalg.norm(r.quat, axis=-1), 1.0, atol=1e-5)


def test_unreachable_target_degrades_gracefully():
    motion = swing_motion(0.5, seed=1)
    pos = motion.pos.copy()
    pos[:, 1, 1] += 2.0  # left hand 2 m further left than any arm reaches
    far = Motion3p(pos=pos, quat=motion.quat)
    res = Retargeter().solve(resample(far, 30.0))
    assert np.all(np.isfinite(res.qpos))
    assert np.min(res.err_pos[:, 1]) > 1.0


def test_restart_escapes_limit_bound_minima(monkeypatch):
    """Fast expert swings wind the warm-started shoulder into its limits; the restart from the
    standing pose gets those frames back (seen: p95 error 0.21 m without, 0.02 m with)."""
    import robosaber.tracker.retarget as R
    from robosaber.tracker.data import player_motions

    motion = resample(player_motions(3, 8.0, seed=500)[2], 30.0)  # the expert play
    with_restart = Retargeter().solve(motion).err_pos
    monkeypatch.setattr(R, "RESTART_ERR_M", float("inf"))
    without = Retargeter().solve(motion).err_pos
    assert np.percentile(without, 95) > 0.1
    assert np.percentile(with_restart, 95) < 0.04 and with_restart.mean() < 0.01


def test_branch_switch_moved_to_the_closest_frame():
    """A restart that lands on another IK branch is a joint-space jump the PD loop would swing the
    arm through; continuing the new branch backward moves the switch to where the branches are
    closest: smaller jumps, the targets still reached."""
    from robosaber.tracker.data import player_motions

    motion = resample(player_motions(3, 8.0, seed=500)[2], 30.0)  # the expert play (restarts)
    moved = Retargeter().solve(motion, blend_s=0.0)
    kept = Retargeter().solve(motion, switch_window_s=0.0, blend_s=0.0)
    jump = lambda r: np.abs(np.diff(r.qpos[:, 7:], axis=0)).max(axis=1)  # noqa: E731
    assert jump(kept).max() > 1.0  # the restart's branch switch, as it was
    assert jump(moved).max() < jump(kept).max()
    assert (jump(moved) > 1.0).sum() < (jump(kept) > 1.0).sum()
    assert np.percentile(moved.err_pos, 95) < 0.04 and moved.err_pos.mean() < 0.01
    # the errors reported are those of the poses returned
    rt = Retargeter()
    for f in range(0, len(motion), 7):
        sp, _ = rt.site_poses(moved.qpos[f])
        np.testing.assert_allclose(np.linalg.norm(sp - motion.pos[f], axis=-1), moved.err_pos[f], atol=1e-9)


def test_blend_jumps_spreads_a_jump_and_leaves_calm_frames():
    from robosaber.tracker.retarget import blend_jumps

    q = np.zeros((30, 10))
    q[15:, 8] = 1.6  # one hinge switches branch between frames 14 and 15
    q[:, 9] = np.linspace(0.0, 0.5, 30)  # a calm hinge
    before = q.copy()
    changed = blend_jumps(q, 30.0, jump_rad=1.0, blend_s=0.2)
    assert changed == [12, 13, 14, 15, 16, 17]  # 3 frames each side of the switch
    assert np.abs(np.diff(q[:, 7:], axis=0)).max() < 1.6 / 6  # spread over 7 steps
    np.testing.assert_allclose(q[:, 9], before[:, 9])  # a linear hinge stays as it was
    np.testing.assert_array_equal(q[:12], before[:12])
    np.testing.assert_array_equal(q[18:], before[18:])
    np.testing.assert_array_equal(q[:, :7], before[:, :7])  # the root is never blended
    assert blend_jumps(q, 30.0, jump_rad=1.0, blend_s=0.2) == []  # nothing left to blend
    q2 = before.copy()
    assert blend_jumps(q2, 30.0, jump_rad=1.0, blend_s=0.0) == [] and np.array_equal(q2, before)


def test_blend_jumps_keeps_the_motion_inside_the_window():
    from robosaber.tracker.retarget import blend_jumps

    t = np.arange(30)
    q = np.zeros((30, 10))
    q[:, 8] = 0.05 * t + np.where(t >= 15, 1.6, 0.0)  # a swinging hinge that switches branch
    q[:, 9] = 0.3 * np.sin(t / 3.0)  # another hinge, curved, no jump
    before = q.copy()
    changed = blend_jumps(q, 30.0, jump_rad=1.0, blend_s=0.2)
    assert changed == [12, 13, 14, 15, 16, 17]
    # the other hinges' step at the switch (a restart re-solves the whole pose) is smoothed too,
    # by no more than their own motion
    assert np.abs(q[:, 9] - before[:, 9]).max() < 0.01
    np.testing.assert_allclose(q[[11, 18], 9], before[[11, 18], 9])
    steps = np.diff(q[11:19, 8])
    np.testing.assert_allclose(steps, 0.05 + 1.6 / 7)  # its pace kept, the jump spread evenly
    np.testing.assert_allclose(q[[11, 18], 8], before[[11, 18], 8])


def test_jump_thresholds_are_tighter_for_the_trunk_than_the_arms():
    from robosaber.tracker.retarget import BLEND_JUMP_RAD, TRUNK_JUMP_RAD, jump_thresholds

    rt = Retargeter()
    thr = jump_thresholds(rt.model)
    names = [mujoco.mj_id2name(rt.model, mujoco.mjtObj.mjOBJ_JOINT, j) for j in range(1, rt.model.njnt)]
    assert len(thr) == 69
    for n, t in zip(names, thr):
        trunk = any(b in n for b in ("Torso", "Spine", "Chest", "Neck", "Head", "Hip", "Knee", "Ankle", "Toe"))
        assert t == (TRUNK_JUMP_RAD if trunk else BLEND_JUMP_RAD), n
    assert TRUNK_JUMP_RAD < BLEND_JUMP_RAD


def test_blend_jumps_takes_a_threshold_per_hinge():
    from robosaber.tracker.retarget import blend_jumps

    q = np.zeros((30, 10))
    q[15:, 8] = 0.5  # a 0.5 rad step: a jump for a trunk hinge (0.3), not for an arm's (1.0)
    assert blend_jumps(q.copy(), 30.0, jump_rad=1.0, blend_s=0.2) == []
    thr = np.array([1.0, 0.3, 1.0])
    changed = blend_jumps(q, 30.0, jump_rad=thr, blend_s=0.2)
    assert changed == [12, 13, 14, 15, 16, 17]
    assert np.abs(np.diff(q[:, 8])).max() < 0.3
    q2 = np.zeros((30, 10))
    q2[15:, 9] = 0.5  # the same step on a hinge whose threshold is 1 rad stays
    assert blend_jumps(q2, 30.0, jump_rad=thr, blend_s=0.2) == []


def test_blended_frames_are_pulled_back_to_their_targets_without_a_new_jump():
    """A blend leaves a limb between two IK branches; the pull re-solves the blended frame toward
    its targets, and is not taken where it would bring a jump back."""
    rt = Retargeter()
    q0 = rt.qpos0.copy()
    elbow = mujoco.mj_name2id(rt.model, mujoco.mjtObj.mjOBJ_JOINT, "R_Elbow_z")
    q1 = q0.copy()
    q1[rt.model.jnt_qposadr[elbow]] -= 0.6  # the right elbow bent: the target frame
    pos, mats = rt.site_poses(q1)
    mid = 0.5 * (q0 + q1)
    qpos = np.stack([q1, mid, q1])
    before = np.linalg.norm(rt.site_poses(mid)[0] - pos, axis=-1)[2]
    rt._pull_blended(qpos, 1, pos, mats, iters=2)
    after = np.linalg.norm(rt.site_poses(qpos[1])[0] - pos, axis=-1)[2]
    assert before > 0.05 and after < 0.5 * before
    assert (np.abs(np.diff(qpos[:, 7:], axis=0)) <= rt.jump_rad).all()
    rt.jump_rad = np.full_like(rt.jump_rad, 0.01)  # now a pull by more than 0.01 rad is a jump
    qpos2 = np.stack([q1, mid, q1])
    rt._pull_blended(qpos2, 1, pos, mats, iters=2)
    assert np.abs(qpos2[1, 7:] - mid[7:]).max() > 0.0
    assert (np.abs(np.diff(qpos2[:, 7:], axis=0)) <= 0.3 + 1e-12).all()  # mid is 0.3 from both ends
    assert (np.abs(qpos2[1, 7:] - qpos2[0, 7:]) <= np.abs(mid[7:] - q1[7:]) + 0.01 + 1e-12).all()


def test_blended_reference_has_no_branch_jump():
    """The switches no moved switch softens (the expert play keeps some above 1 rad) are spread out;
    the targets are still reached outside the short blends, and the errors reported are those of
    the blended poses."""
    from robosaber.tracker.data import player_motions

    motion = resample(player_motions(3, 8.0, seed=500)[2], 30.0)
    rt0 = Retargeter()
    res = rt0.solve(motion)
    assert (np.abs(np.diff(res.qpos[:, 7:], axis=0)) <= rt0.jump_rad + 1e-9).all()  # 0.3 rad trunk, 1 rad arms
    assert np.median(res.err_pos) < 0.005 and np.percentile(res.err_pos, 90) < 0.04
    rt = Retargeter()
    for f in range(len(motion)):
        sp, _ = rt.site_poses(res.qpos[f])
        np.testing.assert_allclose(np.linalg.norm(sp - motion.pos[f], axis=-1), res.err_pos[f], atol=1e-9)


def test_saber_roll_about_the_blade_is_left_to_the_ik(monkeypatch):
    """The game sees a blade as a segment, so the IK tracks where the blade points, not its roll:
    controllers turned about their blades give the same hands and blades (and the followed roll
    comes back with ``W_BLADE_ROLL = 1``)."""
    import robosaber.tracker.retarget as R
    from robosaber.motion.types import matrix_to_quat, quat_to_matrix

    motion = resample(swing_motion(1.5, seed=4), 30.0)
    rm = quat_to_matrix(motion.quat)
    c, s = np.cos(1.0), np.sin(1.0)
    roll = np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])  # 1 rad about the site's x (blade)
    rm[:, 1:] = rm[:, 1:] @ roll
    rolled = Motion3p(pos=motion.pos, quat=matrix_to_quat(rm), t0=motion.t0, fps=motion.fps)
    rt = Retargeter()
    a, b = rt.solve(motion), rt.solve(rolled)
    assert np.mean(b.err_pos) < 0.01 and np.max(b.err_rot[1:, 1:]) < 0.15
    for f in range(0, len(motion), 5):
        pa, ma = rt.site_poses(a.qpos[f])
        pb, mb = rt.site_poses(b.qpos[f])
        np.testing.assert_allclose(pa, pb, atol=0.02)
        for k in (1, 2):  # the blades point the same way
            assert np.dot(ma[k][:, 0], mb[k][:, 0]) > np.cos(0.1)
    monkeypatch.setattr(R, "W_BLADE_ROLL", 1.0)
    followed, unrolled = Retargeter().solve(rolled), Retargeter().solve(motion)
    _, sm = rt.site_poses(followed.qpos[len(motion) // 2])
    _, sa = rt.site_poses(unrolled.qpos[len(motion) // 2])
    # the roll followed: the thumb axis turned about the blade by about the 1 rad asked for
    assert np.dot(sm[1][:, 2], sa[1][:, 2]) < np.cos(0.5)

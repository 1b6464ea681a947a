"""Kinematic retargeting: full-body humanoid poses from 3p frames by damped least-squares IK.

Targets per frame (TorchSaber frame, metres): the ``head_track`` site reaches the HMD pose and the
two saber sites reach the controller poses (position and orientation; a saber's roll about its own
blade is left to the IK, ``W_BLADE_ROLL``); soft priors keep the pelvis
under the head, the elbows low beside the body, both feet flat on the floor at a hip-wide stance under the pelvis, and the pose close
to the previous frame's solution (sequences are solved warm-started, frame after frame). Joint
limits are enforced by clipping after every iteration.

The result gives initial states and reference poses for the tracking environment and, PD-tracked
as is, the no-learning baseline policy (``robosaber.tracker.policy.IKBaseline``).
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from robosaber.errors import InputError
from robosaber.motion.types import Motion3p, quat_to_matrix
from robosaber.tracker.body import BodyParams, SimConfig, body_group, build_model, ids

#: Version of the reference this module makes from a 3p motion; physics agents carry it in their
#: definition (``robosaber.population.agents``), so a changed reference is a new agent whose old
#: results an incremental run does not reuse. 2: branch switches moved, saber roll left to the IK.
#: 3: hinge jumps that no moved switch softens are blended over 0.2 s (``blend_jumps``).
#: 4: trunk, leg, neck and head hinges count as jumps from 0.3 rad; blended frames pulled back to the targets.
REFERENCE_VERSION = 4

#: Weights of the IK residuals (position rows are metres, rotation rows radians).
W_TRACK_POS = 1.0
W_TRACK_ROT = 0.3
W_PELVIS_XY = 0.4
W_PELVIS_Z = 0.03  # weak: crouching and leaning reach low and far targets
W_FOOT_POS = 1.0
W_FOOT_ROT = 0.3
W_CHEST_ROT = 0.05  # the chest faces the head's heading unless the hands need a twist
W_ELBOW = 0.05  # elbows hang down beside the body unless the hands need otherwise
DAMPING = 1e-3  # Levenberg-Marquardt damping (also pulls toward the warm start)
#: A frame whose worst tracked point stays farther than this (m) is solved again from the standing pose.
RESTART_ERR_M = 0.05
#: A restart that changes some hinge by more than this (rad) between two frames is a switch to
#: another IK branch: the new branch is continued backward over up to ``SWITCH_WINDOW_S`` seconds
#: and the switch moved to the frame where the two branches are closest (see ``_move_switch``).
SWITCH_JUMP_RAD = 0.5
SWITCH_WINDOW_S = 3.0
#: A hinge change larger than this (rad) between two frames that no moved switch avoids is spread
#: over ``BLEND_S`` seconds around it (see :func:`blend_jumps`).
BLEND_JUMP_RAD = 1.0
BLEND_S = 0.2
#: The same for the hinges of the trunk, legs, neck and head (the bodies named here): no player bends
#: the spine or turns the head 0.3 rad in one 30 Hz control frame (9 rad/s), but the IK's restarts did,
#: 6-24 times in each of three real replays, and about half of the resets left on them came within a
#: second after such a frame (the trunk's PD torque throws the body; sample1 at 130.6 s: Chest_y 0.95
#: and Spine_y 0.8 rad in one frame, the head 0.5 m off 0.2 s later). Arm hinges legitimately turn faster.
TRUNK_JUMP_RAD = 0.3
TRUNK_BODIES: tuple[str, ...] = ("Torso", "Spine", "Chest", "Neck", "Head", "Hip", "Knee", "Ankle", "Toe")
#: IK iterations that pull each blended frame back toward its targets. A blend moves the limb between
#: two IK branches through poses that fit neither: sample1's left hand was 0.6 m off its target half
#: way through one, and the tracker was reset there. Warm-started from the blended pose, two
#: iterations find an in-between pose that reaches, its hinges kept within the jump thresholds of
#: the neighbouring frames (frames with a hand > 0.2 m off: sample1's reference 24 -> 3, a scripted
#: Expert+ play of Bang! 65 -> 17).
RESOLVE_BLENDED_ITERS = 2
#: Weight of a saber's roll about its own blade relative to the rest of its rotation error. The
#: game sees the blade as a segment: its roll changes no cut, but a scripted player's roll is not a
#: wrist's (followed, the IK held the hand hinges at their +-30 degree limits in 60 % of the frames of
#: an Expert+ play and its solution jumped between wrist configurations, 939 times by more than
#: 0.5 rad in 5164 frames). 0: the IK picks the roll, the blade's direction is still tracked.
W_BLADE_ROLL = 0.0


@dataclass
class RetargetResult:
    """``qpos`` ``(N, nq)`` and ``qvel`` ``(N, nv)`` (finite differences at ``fps``); ``err_pos``
    ``(N, 3)`` metres and ``err_rot`` ``(N, 3)`` radians: remaining error of head, left, right
    (for the sabers, of the rotation the IK tracks: see :func:`tracked_rotation_error`)."""

    qpos: np.ndarray
    qvel: np.ndarray
    err_pos: np.ndarray
    err_rot: np.ndarray
    fps: float


def rotation_error(r_target: np.ndarray, r_cur: np.ndarray) -> np.ndarray:
    """World-frame rotation vector taking ``r_cur`` to ``r_target``."""
    q = np.empty(4)
    mujoco.mju_mat2Quat(q, (r_target @ r_cur.T).reshape(-1))
    v = np.empty(3)
    mujoco.mju_quat2Vel(v, q, 1.0)
    return v


def blade_roll_projection(r_saber: np.ndarray) -> np.ndarray:
    """``(3, 3)`` weighting of a saber site's world-frame rotation residual (and its Jacobian rows):
    the component about the blade (the site's x axis, column 0 of ``r_saber``) scaled by
    ``W_BLADE_ROLL``, the rest kept."""
    b = r_saber[:, 0]
    return np.eye(3) - (1.0 - W_BLADE_ROLL) * np.outer(b, b)


def tracked_rotation_error(point: int, r_target: np.ndarray, r_cur: np.ndarray) -> float:
    """Angle (rad) of the rotation residual the IK minimises for tracked point ``point`` (0 head,
    1 left saber, 2 right saber): the whole rotation for the head, for a saber without the part
    about its blade that ``W_BLADE_ROLL`` discounts."""
    e = rotation_error(r_target, r_cur)
    return float(np.linalg.norm(blade_roll_projection(r_cur) @ e if point > 0 else e))


def _heading(r_head: np.ndarray) -> np.ndarray:
    """Unit forward direction in the floor plane of a head rotation (falls back to +x)."""
    f = r_head[:, 0].copy()
    f[2] = 0.0
    n = np.linalg.norm(f)
    return f / n if n > 1e-6 else np.array([1.0, 0.0, 0.0])


class Retargeter:
    """IK solver bound to one body; reuse it for many frames of the same body."""

    def __init__(self, params: BodyParams | None = None):
        self.params = params or BodyParams()
        self.model = build_model(self.params, SimConfig())
        self.data = mujoco.MjData(self.model)
        self.ids = ids(self.model)
        m, d = self.model, self.data
        mujoco.mj_forward(m, d)
        self.qpos0 = d.qpos.copy()
        pelvis = self.ids["bodies"][0]
        self._pelvis = pelvis
        self._head_above_pelvis = d.site_xpos[self.ids["track_sites"][0]] - d.xpos[pelvis]
        self._feet = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, n) for n in ("L_Ankle", "R_Ankle")]
        self._foot_rest = [d.xpos[b] - d.xpos[pelvis] for b in self._feet]
        bid = lambda n: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, n)  # noqa: E731
        self._chest = bid("Chest")
        # elbow targets in the chest frame: below the rest shoulder, a little out and back
        self._elbows = []
        for name, side in (("L", 1.0), ("R", -1.0)):
            sh = d.xpos[bid(f"{name}_Shoulder")] - d.xpos[self._chest]
            self._elbows.append((bid(f"{name}_Elbow"), sh + np.array([-0.03, 0.06 * side, -0.24]) * self.params.scale))
        jr = m.jnt_range[1:]
        self._lo, self._hi = jr[:, 0], jr[:, 1]
        self.jump_rad = jump_thresholds(m)

    def _clip(self, q: np.ndarray) -> None:
        q[7:] = np.clip(q[7:], self._lo, self._hi)

    def solve_frame(self, pos: np.ndarray, rot: np.ndarray, q_init: np.ndarray, iters: int = 8) -> np.ndarray:
        """One frame: ``pos`` ``(3, 3)`` and rotation matrices ``rot`` ``(3, 3, 3)`` of head, left,
        right; returns the pose ``qpos`` warm-started from ``q_init``."""
        m, d = self.model, self.data
        q = q_init.copy()
        fwd = _heading(rot[0])
        yaw = np.array([[fwd[0], -fwd[1], 0.0], [fwd[1], fwd[0], 0.0], [0.0, 0.0, 1.0]])
        pelvis_t = pos[0] - yaw @ self._head_above_pelvis
        pelvis_t[2] = min(pelvis_t[2], self.qpos0[2])
        foot_t = [yaw @ r for r in self._foot_rest]
        jacp, jacr = np.zeros((3, m.nv)), np.zeros((3, m.nv))
        for _ in range(iters):
            d.qpos[:] = q
            mujoco.mj_kinematics(m, d)
            mujoco.mj_comPos(m, d)
            rows, errs = [], []
            for k, sid in enumerate(self.ids["track_sites"]):
                mujoco.mj_jacSite(m, d, jacp, jacr, sid)
                r_cur = d.site_xmat[sid].reshape(3, 3)
                proj = blade_roll_projection(r_cur) if k > 0 else np.eye(3)
                rows += [W_TRACK_POS * jacp.copy(), W_TRACK_ROT * (proj @ jacr)]
                errs += [W_TRACK_POS * (pos[k] - d.site_xpos[sid]), W_TRACK_ROT * (proj @ rotation_error(rot[k], r_cur))]
            mujoco.mj_jacBody(m, d, jacp, jacr, self._pelvis)
            e = pelvis_t - d.xpos[self._pelvis]
            rows += [W_PELVIS_XY * jacp[:2].copy(), W_PELVIS_Z * jacp[2:3].copy()]
            errs += [W_PELVIS_XY * e[:2], W_PELVIS_Z * e[2:3]]
            pel_xy = np.array([d.xpos[self._pelvis][0], d.xpos[self._pelvis][1], 0.0])
            for b, rest in zip(self._feet, foot_t):
                mujoco.mj_jacBody(m, d, jacp, jacr, b)
                target = pel_xy + np.array([rest[0], rest[1], 0.0])
                target[2] = self._foot_z
                rows += [W_FOOT_POS * jacp.copy(), W_FOOT_ROT * jacr.copy()]
                errs += [W_FOOT_POS * (target - d.xpos[b]),
                         W_FOOT_ROT * rotation_error(yaw, d.xmat[b].reshape(3, 3))]
            chest_r = d.xmat[self._chest].reshape(3, 3)
            mujoco.mj_jacBody(m, d, jacp, jacr, self._chest)
            rows.append(W_CHEST_ROT * jacr.copy())
            errs.append(W_CHEST_ROT * rotation_error(yaw, chest_r))
            for eb, rel in self._elbows:
                # relative Jacobian (elbow minus the chest-fixed point under it): this prior bends
                # the arm only and never turns the trunk
                mujoco.mj_jacBody(m, d, jacp, jacr, eb)
                j_elbow = jacp.copy()
                mujoco.mj_jac(m, d, jacp, jacr, d.xpos[eb], self._chest)
                target = d.xpos[self._chest] + chest_r @ rel
                rows.append(W_ELBOW * (j_elbow - jacp))
                errs.append(W_ELBOW * (target - d.xpos[eb]))
            J = np.concatenate(rows, axis=0)
            err = np.concatenate(errs)
            A = J.T @ J
            A.flat[:: A.shape[0] + 1] += DAMPING
            g = J.T @ err
            dq = np.linalg.solve(A, g)
            mujoco.mj_integratePos(m, q, dq, 1.0)
            self._clip(q)
        return q

    def _pull_blended(self, qpos: np.ndarray, i: int, pos: np.ndarray, rot: np.ndarray, iters: int) -> None:
        """Blended frame ``i`` of ``qpos`` re-solved for its targets ``pos``/``rot`` from the blended
        pose, each hinge then kept within :attr:`jump_rad` of both neighbours (frames are visited in
        order, so ``i - 1`` is final and ``i + 1`` still blended, itself within those bounds of the
        blended frame): the pull goes as far toward the targets as it can without a new jump."""
        if iters <= 0 or i == 0:
            return
        q = self.solve_frame(pos, rot, qpos[i], iters=iters)
        lo, hi = qpos[i - 1, 7:] - self.jump_rad, qpos[i - 1, 7:] + self.jump_rad
        if i + 1 < len(qpos):
            lo = np.maximum(lo, qpos[i + 1, 7:] - self.jump_rad)
            hi = np.minimum(hi, qpos[i + 1, 7:] + self.jump_rad)
        q[7:] = np.clip(q[7:], lo, hi)
        qpos[i] = q

    @property
    def _foot_z(self) -> float:
        return float(self.qpos0[2] + self._foot_rest[0][2])

    def standing_pose(self, pos: np.ndarray, rot: np.ndarray) -> np.ndarray:
        """Initial guess for a first frame: the T-pose moved under the head, turned to its heading."""
        q = self.qpos0.copy()
        fwd = _heading(rot[0])
        yaw_angle = np.arctan2(fwd[1], fwd[0])
        q[3:7] = [np.cos(yaw_angle / 2), 0.0, 0.0, np.sin(yaw_angle / 2)]
        yaw = quat_to_matrix(np.array([0.0, 0.0, np.sin(yaw_angle / 2), np.cos(yaw_angle / 2)]))
        q[:2] = (pos[0] - yaw @ self._head_above_pelvis)[:2]
        # Arms down-forward is closer to any Beat Saber pose than the T-pose: start the IK there.
        for name, sgn in (("L_Shoulder", 1.0), ("R_Shoulder", -1.0)):
            j = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_JOINT, f"{name}_x")
            q[self.model.jnt_qposadr[j]] = -1.0 * sgn
            jz = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_JOINT, f"{name}_z")
            q[self.model.jnt_qposadr[jz]] = -0.6 * sgn
        return q

    def _move_switch(self, pos: np.ndarray, rot: np.ndarray, qpos: np.ndarray, err_p: np.ndarray,
                     err_r: np.ndarray, i: int, q_new: np.ndarray, iters: int, window: int) -> None:
        """Move a branch switch at frame ``i`` (``q_new``, the restart's pose) to where it costs least.

        Why: a restart lands on another IK branch (a three-hinge shoulder or wrist wound the other
        way), and the PD targets then jump by up to 3.4 rad in one control frame; the arm swings
        through at 100 rad/s and its momentum throws the simulated body (on three held-out real
        replays, 12 minutes, the policy tracking such a reference fell 28 times with resets only on
        falls). The new branch usually also fits the frames before ``i``: it is solved backward,
        warm-started frame to frame, while it stays within ``RESTART_ERR_M``, over at most
        ``window`` frames, and frames ``k..i-1`` take it, where ``k`` minimises the largest hinge
        change between frame ``k - 1`` (old branch) and ``k`` (new branch). ``qpos``, ``err_p`` and
        ``err_r`` (frames before ``i``) are updated in place."""
        best_k = i
        best_jump = float(np.abs(q_new[7:] - qpos[i - 1, 7:]).max())
        if best_jump < SWITCH_JUMP_RAD:
            return
        back: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
        qb = q_new
        for k in range(i - 1, max(-1, i - 1 - window), -1):
            qb = self.solve_frame(pos[k], rot[k], qb, iters=iters)
            e_p, e_r = self.frame_errors(qb, pos[k], rot[k])
            if e_p.max() > RESTART_ERR_M:
                break
            back[k] = (qb.copy(), e_p, e_r)
            jump = float(np.abs(qb[7:] - qpos[k - 1, 7:]).max()) if k > 0 else 0.0
            if jump < best_jump:
                best_k, best_jump = k, jump
        for k in range(best_k, i):
            qpos[k], err_p[k], err_r[k] = back[k]

    def frame_errors(self, q: np.ndarray, pos: np.ndarray, rot: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Position errors ``(3,)`` (m) and tracked rotation errors ``(3,)`` (rad) of pose ``q``
        against one frame's targets ``pos`` ``(3, 3)`` and ``rot`` ``(3, 3, 3)`` (head, left, right)."""
        sp, sr = self.site_poses(q)
        e_r = np.array([tracked_rotation_error(k, rot[k], sr[k]) for k in range(3)])
        return np.linalg.norm(sp - pos, axis=-1), e_r

    def site_poses(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Tracked-site positions ``(3, 3)`` and rotation matrices ``(3, 3, 3)`` of pose ``q``."""
        self.data.qpos[:] = q
        mujoco.mj_kinematics(self.model, self.data)
        s = self.ids["track_sites"]
        return self.data.site_xpos[s].copy(), self.data.site_xmat[s].reshape(-1, 3, 3).copy()

    def solve(self, motion: Motion3p, iters: int = 6, first_iters: int = 60,
              q_init: np.ndarray | None = None, restart_iters: int = 40,
              switch_window_s: float | None = None, blend_s: float | None = None,
              resolve_iters: int = RESOLVE_BLENDED_ITERS) -> RetargetResult:
        """Retarget every frame of ``motion`` (warm-started frame to frame; a frame left farther than
        ``RESTART_ERR_M`` off is re-solved from the standing pose with ``restart_iters`` iterations,
        and a restart that jumps to another IK branch has its switch moved back by up to
        ``switch_window_s`` seconds, default ``SWITCH_WINDOW_S``; 0 keeps the jump where it is).
        Jumps left are spread over ``blend_s`` seconds (:func:`blend_jumps`; default ``BLEND_S``,
        0 off), and each blended frame is pulled back toward its targets by ``resolve_iters`` IK
        iterations as far as that brings back no jump (:meth:`_pull_blended`); the errors returned are
        those of the final poses."""
        if len(motion) == 0:
            raise InputError("retarget", "motion has no frames")
        if not np.all(np.isfinite(motion.pos)) or not np.all(np.isfinite(motion.quat)):
            raise InputError("retarget", "motion holds non-finite positions or quaternions")
        pos = motion.pos.astype(np.float64)
        rot = quat_to_matrix(motion.quat)
        n = len(motion)
        qpos = np.empty((n, self.model.nq))
        q = self.standing_pose(pos[0], rot[0]) if q_init is None else q_init.copy()
        err_p, err_r = np.empty((n, 3)), np.empty((n, 3))
        window = SWITCH_WINDOW_S if switch_window_s is None else switch_window_s
        switch_frames = int(round(window * motion.fps))
        for i in range(n):
            q = self.solve_frame(pos[i], rot[i], q, iters=first_iters if (i == 0 and q_init is None) else iters)
            e_p, e_r = self.frame_errors(q, pos[i], rot[i])
            if e_p.max() > RESTART_ERR_M:
                # Warm starts can wind a three-hinge shoulder into a limit-bound local minimum (seen
                # on fast expert swings: 0.25 m left with the target in reach); a fresh solve from
                # the standing pose escapes it. Keep whichever fits better.
                q2 = self.solve_frame(pos[i], rot[i], self.standing_pose(pos[i], rot[i]), iters=restart_iters)
                e2_p, e2_r = self.frame_errors(q2, pos[i], rot[i])
                if e2_p.sum() < e_p.sum():
                    q, e_p, e_r = q2, e2_p, e2_r
                    if i > 0 and switch_frames > 0:
                        self._move_switch(pos, rot, qpos, err_p, err_r, i, q, iters, switch_frames)
            qpos[i], err_p[i], err_r[i] = q, e_p, e_r
        for i in blend_jumps(qpos, motion.fps, jump_rad=self.jump_rad, blend_s=blend_s):
            self._clip(qpos[i])
            self._pull_blended(qpos, i, pos[i], rot[i], resolve_iters)
            err_p[i], err_r[i] = self.frame_errors(qpos[i], pos[i], rot[i])
        qvel = np.zeros((n, self.model.nv))
        for i in range(1, n):
            mujoco.mj_differentiatePos(self.model, qvel[i], 1.0 / motion.fps, qpos[i - 1], qpos[i])
        if n > 1:
            qvel[0] = qvel[1]
        return RetargetResult(qpos=qpos, qvel=qvel, err_pos=err_p, err_rot=err_r, fps=motion.fps)


def jump_thresholds(model: mujoco.MjModel) -> np.ndarray:
    """Per hinge ``(njnt - 1,)`` (rad per control frame): ``TRUNK_JUMP_RAD`` for the hinges of
    ``TRUNK_BODIES``, ``BLEND_JUMP_RAD`` for the arms'."""
    names = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, j) for j in range(1, model.njnt)]
    trunk = [body_group(n.rsplit("_", 1)[0]) in TRUNK_BODIES for n in names]
    return np.where(trunk, TRUNK_JUMP_RAD, BLEND_JUMP_RAD)


def blend_jumps(qpos: np.ndarray, fps: float, jump_rad: float | np.ndarray | None = None,
                blend_s: float | None = None) -> list[int]:
    """Spread the hinge jumps left in a solved sequence ``qpos`` ``(N, nq)`` (in place): where some
    hinge changes by more than ``jump_rad`` (rad; one for all hinges or one per hinge, as
    :func:`jump_thresholds` gives) between two frames, that frame's change of every hinge
    (a restart re-solves the whole pose) less the hinge's own pace in the window is spread evenly
    over the ``blend_s`` seconds around it (the motion inside the window is kept, the root left as
    solved); ``blend_s`` 0 changes nothing. Returns the changed frames (the caller clips them to
    the joint limits).

    Why: a branch switch that no moved switch could soften (the new branch fits no earlier frame,
    e.g. a saber held behind the shoulder) still turned an arm hinge by 1.2-2.7 rad in one control
    frame, dozens of times in three real replays; the simulated arm swings through and its momentum
    throws the body off (sample1's one reset in its first minute). Blended, the reference arm
    leaves its target for a fraction of a second instead. Defaults: ``BLEND_JUMP_RAD``,
    ``BLEND_S``."""
    jump_rad = BLEND_JUMP_RAD if jump_rad is None else jump_rad
    blend_s = BLEND_S if blend_s is None else blend_s
    if blend_s <= 0:
        return []
    half = max(1, int(round(blend_s * fps / 2)))
    n = len(qpos)
    changed: list[int] = []
    i = 1
    while i < n:
        if (np.abs(qpos[i, 7:] - qpos[i - 1, 7:]) <= jump_rad).all():
            i += 1
            continue
        a, b = max(0, i - half - 1), min(n - 1, i + half)
        # a window whose far end sits inside a run of jumps grows to the run's end, so one blend
        # spans the whole run
        while b < n - 1 and (np.abs(qpos[b + 1, 7:] - qpos[b, 7:]) > jump_rad).any():
            b += 1
        # the step across the window less the motion's own pace there (the mean step of the
        # calm frames either side) is the branch offset; it is spread evenly over the window,
        # the motion inside it kept
        steps = np.diff(qpos[a:b + 1, 7:], axis=0)
        calm = (np.abs(steps) <= jump_rad).all(axis=1)
        pace = steps[calm].mean(axis=0) if calm.any() else np.zeros(steps.shape[1])
        excess = np.where(calm[:, None], 0.0, steps - pace)
        w = (np.arange(a + 1, b) - a) / (b - a)
        qpos[a + 1:b, 7:] += w[:, None] * excess.sum(axis=0) - np.cumsum(excess, axis=0)[:-1]
        changed += list(range(a + 1, b))
        i = b + 1
    return changed


def resample(motion: Motion3p, hz: float) -> Motion3p:
    """``motion`` resampled to ``hz`` frames per second (linear positions, normalised-lerp
    quaternions with sign alignment), same start time."""
    if hz <= 0:
        raise InputError("resample", f"rate must be positive, got {hz}")
    n_out = max(1, int(np.floor((len(motion) - 1) * hz / motion.fps)) + 1)
    t = np.arange(n_out) * motion.fps / hz
    i0 = np.clip(np.floor(t).astype(int), 0, len(motion) - 1)
    i1 = np.clip(i0 + 1, 0, len(motion) - 1)
    w = (t - i0)[:, None, None]
    pos = (1 - w) * motion.pos[i0] + w * motion.pos[i1]
    q0, q1 = motion.quat[i0].astype(np.float64), motion.quat[i1].astype(np.float64)
    q1 = np.where(np.sum(q0 * q1, axis=-1, keepdims=True) < 0, -q1, q1)
    q = (1 - w) * q0 + w * q1
    q /= np.linalg.norm(q, axis=-1, keepdims=True)
    return Motion3p(pos=pos, quat=q, t0=motion.t0, fps=hz)


def retarget(motion: Motion3p, params: BodyParams | None = None, iters: int = 6) -> RetargetResult:
    """Full-body poses for every frame of ``motion`` (see :class:`Retargeter`)."""
    return Retargeter(params).solve(motion, iters=iters)


def reference_poses(params: BodyParams, motion: Motion3p, iters: int = 6) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """IK reference of ``motion`` for the tracking environment: ``qpos`` ``(N, nq)``, ``qvel``
    ``(N, nv)`` and the 24 body positions ``(N, 24, 3)`` (metres, world frame) of each frame.
    Module-level and torch-free so worker processes can run it cheaply."""
    rt = Retargeter(params)
    r = rt.solve(motion, iters=iters)
    xpos = np.empty((len(r.qpos), 24, 3))
    b = rt.ids["bodies"]
    for i, q in enumerate(r.qpos):
        rt.data.qpos[:] = q
        mujoco.mj_kinematics(rt.model, rt.data)
        xpos[i] = rt.data.xpos[b]
    return r.qpos, r.qvel, xpos

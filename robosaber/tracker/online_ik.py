"""Online arm IK: PD targets of the arms re-solved on the *simulated* body at every control step.

Why: the IK reference (``robosaber.tracker.retarget``) puts the saber sites within a few mm of their
targets, but the simulated pelvis, which the body can move only through foot contact, drifts 5-6 cm
from the reference pelvis and carries the whole arm chain with it. Tracking the reference's arm
*angles* therefore reproduces the drift at the hands. Here the arm angles are re-solved so that the
saber sites reach the world targets from where the simulated shoulders actually are: the pelvis,
legs, trunk and neck keep their simulated values, the arm joints start from the reference's angles
and take a few damped-least-squares (Levenberg-Marquardt) steps, clipped to the joint ranges. No
external force is involved: only the PD targets of the arm actuators change.

Frames and units: MuJoCo world frame of the tracker (TorchSaber frame, metres, z up), radians.
"""

from __future__ import annotations

import mujoco
import numpy as np

from robosaber.tracker.body import BodyParams, SimConfig, build_model, ids
from robosaber.tracker.retarget import DAMPING, W_TRACK_POS, W_TRACK_ROT, blade_roll_projection, rotation_error

#: Bodies whose three hinges (x, y, z) form each arm chain re-solved here (the thorax/clavicle is
#: left to the reference: it sits between chest and shoulder and only adds redundancy).
ARM_BODIES: tuple[str, ...] = ("Shoulder", "Elbow", "Wrist", "Hand")
#: Neck and head hinges, for the optional head re-solve (the head site's position and orientation).
HEAD_BODIES: tuple[str, ...] = ("Neck", "Head")
# Residual weights (position rows in metres, rotation rows in radians) and the Levenberg-Marquardt
# damping are the retargeter's (W_TRACK_POS, W_TRACK_ROT, DAMPING): the damping keeps the few steps
# small near singular arm poses (a straight elbow), where an undamped step would swing the arm around.
#: Shoulders whose middle hinge (y) the re-solve keeps within ``shoulder_y_max_rad`` (see
#: :func:`shoulder_y_bounds`).
SHOULDER_Y_JOINTS: tuple[str, ...] = ("L_Shoulder_y", "R_Shoulder_y")


def shoulder_y_bounds(q_ref_y, bound: float):
    """Largest magnitude (rad) the re-solve may give each shoulder's middle hinge: ``bound``, or the
    reference's own magnitude ``|q_ref_y|`` where that is larger (the target window always holds
    the reference). Why: the shoulder is an x-y-z hinge chain, so at y = +-pi/2 its x and z axes
    line up (gimbal lock). A re-solve that pushed y across that line sent the simulated shoulder
    into x/z angles 0.5-1 rad off their targets, where the saturated x and z servos (450 N m)
    pull about one axis in opposite senses and cancel: the arm stayed locked for 0.4 s, then
    swung wide and the saber was reset (sample1 at 41.5 s, sample2 at 120 s). Works on numpy
    arrays and torch tensors alike."""
    return abs(q_ref_y).clip(min=bound)


def shoulder_y_addresses(model: mujoco.MjModel) -> list[int]:
    """qpos addresses of the :data:`SHOULDER_Y_JOINTS` in ``model``."""
    return [int(model.jnt_qposadr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, j)]) for j in SHOULDER_Y_JOINTS]


class OnlineArmIK:
    """Per-geometry kinematic copy of the humanoid that re-solves arm (and optionally head) angles.

    ``chains``: (site id, qpos addresses, dof addresses) per tracked point re-solved; the hinge
    joint ``j`` (1-based after the free root) has qpos address ``7 + j - 1``, dof address
    ``6 + j - 1`` and actuator ``j - 1``, so the actuator (ctrl) index is ``qpos address - 7``."""

    def __init__(self, params: BodyParams, iters: int = 3, head: bool = False, sim: SimConfig | None = None,
                 max_dev_rad: float = np.inf, shoulder_y_max_rad: float = np.inf):
        # Kinematics only (no dynamics): masses do not matter, so one model per body geometry.
        self.model = build_model(params.with_(hand_mass_scale=1.0), sim or SimConfig())
        self.data = mujoco.MjData(self.model)
        self.iters = int(iters)
        # The drift to compensate is a few cm at the end of a 0.64 m arm, i.e. about 0.1 rad; a
        # larger departure from the reference is a different IK branch (a wrist or shoulder flip at
        # the end of a fast swing), which the PD loop then chases across the workspace.
        self.max_dev = float(max_dev_rad)
        self.shoulder_y_max = float(shoulder_y_max_rad)
        m = self.model
        self._shoulder_y = np.array(shoulder_y_addresses(m))
        sites = ids(m)["track_sites"]  # head, left saber, right saber
        groups = [(1, [f"L_{b}" for b in ARM_BODIES]), (2, [f"R_{b}" for b in ARM_BODIES])]
        if head:
            groups.append((0, list(HEAD_BODIES)))
        self.chains: list[tuple[int, int, np.ndarray, np.ndarray]] = []
        for point, bodies in groups:
            jnts = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, f"{b}_{ax}") for b in bodies for ax in "xyz"]
            qadr = np.array([m.jnt_qposadr[j] for j in jnts])
            dadr = np.array([m.jnt_dofadr[j] for j in jnts])
            self.chains.append((point, int(sites[point]), qadr, dadr))
        self._lo = np.concatenate([[-np.inf] * 7, m.jnt_range[1:, 0]])
        self._hi = np.concatenate([[np.inf] * 7, m.jnt_range[1:, 1]])
        self._jacp, self._jacr = np.zeros((3, m.nv)), np.zeros((3, m.nv))
        #: Actuator indices of every re-solved joint (for masking the policy's residual on them);
        #: fixed by the chains, so built once rather than on every world's step.
        self.ctrl_index: np.ndarray = np.concatenate([q for _, _, q, _ in self.chains]) - 7

    def solve(self, q_sim: np.ndarray, q_ref: np.ndarray, pos: np.ndarray, rot: np.ndarray) -> np.ndarray:
        """Arm angles for one world.

        ``q_sim`` ``(nq,)``: the simulated pose now (root position m, quaternion w-first, hinges
        rad); ``q_ref`` ``(nq,)``: the reference pose of the frame the PD targets are for (its
        re-solved joints are the warm start); ``pos`` ``(3, 3)`` m and ``rot`` ``(3, 3, 3)``:
        world targets (head, left saber, right saber) of that frame. Each re-solved joint stays in
        its range, an arm joint within ``max_dev_rad`` of the reference, and a shoulder's middle
        hinge within :func:`shoulder_y_bounds` of ``shoulder_y_max_rad``. Returns ``q`` ``(nq,)``: the
        simulated pose with the re-solved joints replaced (only those entries are meant to be used).
        """
        m, d = self.model, self.data
        q = q_sim.copy()
        lo, hi = self._lo.copy(), self._hi.copy()
        for point, _, qadr, _ in self.chains:
            q[qadr] = q_ref[qadr]
            if point == 0:
                continue  # the neck/head has no such flips (two short hinge triples): ranges only
            lo[qadr] = np.maximum(lo[qadr], q_ref[qadr] - self.max_dev)
            hi[qadr] = np.minimum(hi[qadr], q_ref[qadr] + self.max_dev)
        ya = self._shoulder_y
        b = shoulder_y_bounds(q_ref[ya], self.shoulder_y_max)
        lo[ya], hi[ya] = np.maximum(lo[ya], -b), np.minimum(hi[ya], b)
        jacp, jacr = self._jacp, self._jacr
        for _ in range(self.iters):
            d.qpos[:] = q
            mujoco.mj_kinematics(m, d)
            mujoco.mj_comPos(m, d)  # cdof, which mj_jacSite needs
            for point, sid, qadr, dadr in self.chains:
                # The chains share no joint, and each site depends on its own chain only (the
                # trunk is fixed here), so each is one small independent least-squares problem.
                mujoco.mj_jacSite(m, d, jacp, jacr, sid)
                r_cur = d.site_xmat[sid].reshape(3, 3)
                # as in the retargeter: a saber's roll about its blade is the IK's choice
                proj = blade_roll_projection(r_cur) if point > 0 else np.eye(3)
                J = np.concatenate([W_TRACK_POS * jacp[:, dadr], W_TRACK_ROT * (proj @ jacr[:, dadr])])
                e = np.concatenate([W_TRACK_POS * (pos[point] - d.site_xpos[sid]),
                                    W_TRACK_ROT * (proj @ rotation_error(rot[point], r_cur))])
                A = J.T @ J
                A.flat[:: A.shape[0] + 1] += DAMPING
                # hinges only: the qpos step equals the dof step
                q[qadr] = np.clip(q[qadr] + np.linalg.solve(A, J.T @ e), lo[qadr], hi[qadr])
        return q


def arm_targets(solvers: list[OnlineArmIK], geo: np.ndarray, q_sim: np.ndarray, q_ref: np.ndarray,
                pos: np.ndarray, rot: np.ndarray, ctrl_ref: np.ndarray, qvel: np.ndarray | None = None,
                horizon_s: float = 0.0) -> np.ndarray:
    """PD targets ``(W, nu)`` rad: ``ctrl_ref`` (the reference hinges of the lead frame) with the
    arm (and head) joints of every world re-solved on its simulated pose.

    ``solvers[g]``: the solver of body geometry ``g``; ``geo`` ``(W,)``: each world's geometry;
    ``q_sim`` ``(W, nq)``, ``q_ref`` ``(W, nq)``, ``pos`` ``(W, 3, 3)`` m, ``rot`` ``(W, 3, 3, 3)``
    as in :meth:`OnlineArmIK.solve`. With ``horizon_s`` > 0 and ``qvel`` ``(W, nv)`` (m/s, rad/s),
    the simulated body is first extrapolated at its current velocity over ``horizon_s`` seconds:
    the trunk keeps moving while the arm travels to its target, and the hands should meet the
    target from where the shoulders will be, not where they are now."""
    out = ctrl_ref.copy()
    for w in range(len(q_sim)):
        s = solvers[int(geo[w])]
        q0 = q_sim[w]
        if horizon_s > 0.0 and qvel is not None:
            q0 = q0.copy()
            mujoco.mj_integratePos(s.model, q0, qvel[w], horizon_s)
        q = s.solve(q0, q_ref[w], pos[w], rot[w])
        idx = s.ctrl_index
        out[w, idx] = q[idx + 7]
    return out

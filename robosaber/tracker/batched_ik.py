"""Online arm IK for every world at once, in torch (CPU or CUDA): the solve of ``online_ik``, batched.

Why: :class:`robosaber.tracker.online_ik.OnlineArmIK` re-solves the arms of one world at a time
with C MuJoCo's kinematics (about 0.5 ms per world and control step with 3 iterations). That is
fine for the few worlds of a playtest on the CPU, but with thousands of MuJoCo Warp worlds on a
GPU it is a Python loop on the host that costs seconds per step, so the policy could never train
with the arm IK in its loop. Here the same damped-least-squares steps run as batched tensor
algebra: forward kinematics of the humanoid's tree (every body carries up to three hinges, the
root a free joint), the analytic hinge Jacobians of the tracked sites, and one small ``(12, 12)``
solve per chain and world. MuJoCo Warp offers kinematics but not this solve with its joint-limit
and departure clipping, and the tracker's worlds are torch tensors already, hence our own code.

Frames and units: MuJoCo world frame of the tracker (TorchSaber frame, metres, z up), radians;
quaternions w-first as in MuJoCo's ``qpos``. ``OnlineArmIK`` is the slow obvious reference this
module is tested against (``tests/robosaber/tracker/test_batched_ik.py``).
"""

from __future__ import annotations

import mujoco
import numpy as np
import torch

from robosaber.tracker.body import ids
from robosaber.tracker.online_ik import ARM_BODIES, HEAD_BODIES, shoulder_y_addresses, shoulder_y_bounds
from robosaber.tracker.retarget import DAMPING, W_BLADE_ROLL, W_TRACK_POS, W_TRACK_ROT


def quat_to_matrix_wxyz(q: torch.Tensor) -> torch.Tensor:
    """Rotation matrices ``(..., 3, 3)`` of quaternions ``(..., 4)`` (w, x, y, z; normalised here)."""
    q = q / q.norm(dim=-1, keepdim=True)
    w, x, y, z = q.unbind(-1)
    return torch.stack([
        torch.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
        torch.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
        torch.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1)], -2)


def axis_angle_matrix(axis: torch.Tensor, angle: torch.Tensor) -> torch.Tensor:
    """Rotation matrices ``(..., 3, 3)`` about unit ``axis`` ``(..., 3)`` by ``angle`` ``(...)`` rad (Rodrigues)."""
    x, y, z = axis.unbind(-1)
    c, s = torch.cos(angle), torch.sin(angle)
    t = 1.0 - c
    return torch.stack([
        torch.stack([c + x * x * t, x * y * t - z * s, x * z * t + y * s], -1),
        torch.stack([y * x * t + z * s, c + y * y * t, y * z * t - x * s], -1),
        torch.stack([z * x * t - y * s, z * y * t + x * s, c + z * z * t], -1)], -2)


def rotation_vector(r: torch.Tensor) -> torch.Tensor:
    """The rotation vector ``(..., 3)`` (axis times angle in [0, pi], rad) of rotation matrices ``r``.

    Through the quaternion of the best-conditioned pivot, as C MuJoCo's ``mju_mat2Quat`` and
    ``mju_quat2Vel`` (the ``retarget.rotation_error`` the reference uses) compute it."""
    m00, m11, m22 = r[..., 0, 0], r[..., 1, 1], r[..., 2, 2]
    piv = torch.stack([1 + m00 + m11 + m22, 1 + m00 - m11 - m22, 1 - m00 + m11 - m22, 1 - m00 - m11 + m22], -1)
    s = torch.sqrt(piv.clamp(min=1e-12))  # 2|w|, 2|x|, 2|y|, 2|z|
    a, b, c = r[..., 2, 1] - r[..., 1, 2], r[..., 0, 2] - r[..., 2, 0], r[..., 1, 0] - r[..., 0, 1]
    d, e, f = r[..., 1, 0] + r[..., 0, 1], r[..., 0, 2] + r[..., 2, 0], r[..., 2, 1] + r[..., 1, 2]
    cands = torch.stack([
        torch.stack([s[..., 0] ** 2, a, b, c], -1),
        torch.stack([a, s[..., 1] ** 2, d, e], -1),
        torch.stack([b, d, s[..., 2] ** 2, f], -1),
        torch.stack([c, e, f, s[..., 3] ** 2], -1)], -2) / (2 * s[..., :, None])
    best = piv.argmax(-1)
    q = torch.gather(cands, -2, best[..., None, None].expand(*best.shape, 1, 4)).squeeze(-2)
    q = torch.where(q[..., :1] < 0, -q, q)
    v = q[..., 1:]
    sin_half = v.norm(dim=-1, keepdim=True)
    angle = 2.0 * torch.atan2(sin_half, q[..., :1])
    # angle / sin(angle / 2) -> 2 at zero: the small-angle limit of the axis scaling
    scale = torch.where(sin_half > 1e-9, angle / sin_half.clamp(min=1e-12), torch.full_like(angle, 2.0))
    return v * scale


class BatchedArmIK:
    """Kinematic tree of the humanoid per world, and the arm (optionally head) re-solve of
    :class:`~robosaber.tracker.online_ik.OnlineArmIK` for all worlds in one batch.

    ``models``: one kinematic model per body geometry (masses do not matter); ``geo`` ``(W,)``:
    each world's geometry index; ``iters``, ``head``, ``max_dev_rad``, ``shoulder_y_max_rad``: as
    ``OnlineArmIK``.
    ``dtype``: float64 by default (the precision of the C MuJoCo reference)."""

    def __init__(self, models: list[mujoco.MjModel], geo: np.ndarray, iters: int = 3, head: bool = False,
                 max_dev_rad: float = np.inf, device: torch.device | str = "cpu", dtype: torch.dtype = torch.float64,
                 shoulder_y_max_rad: float = np.inf):
        m0 = models[0]
        self.device, self.dtype = torch.device(device), dtype
        self.iters, self.max_dev = int(iters), float(max_dev_rad)
        self.shoulder_y_max = float(shoulder_y_max_rad)
        self._shoulder_y = torch.tensor(shoulder_y_addresses(m0), device=self.device)
        kw = dict(device=self.device, dtype=dtype)
        g = torch.as_tensor(np.asarray(geo), device=self.device, dtype=torch.long)
        # bodies 1.. in model order (MuJoCo lists a parent before its children)
        self.parent = [int(p) for p in m0.body_parentid]
        self.body_pos = torch.tensor(np.stack([m.body_pos for m in models]), **kw)[g]  # (W, nb, 3)
        self.body_rot = quat_to_matrix_wxyz(torch.tensor(np.stack([m.body_quat for m in models]), **kw))[g]
        self.site_body = [int(b) for b in m0.site_bodyid]
        self.site_pos = torch.tensor(np.stack([m.site_pos for m in models]), **kw)[g]  # (W, ns, 3)
        self.site_rot = quat_to_matrix_wxyz(torch.tensor(np.stack([m.site_quat for m in models]), **kw))[g]
        # hinges per body: (qpos address, axis in the body frame, anchor in the body frame)
        self.hinges: list[list[tuple[int, torch.Tensor, torch.Tensor]]] = [[] for _ in range(m0.nbody)]
        for j in range(m0.njnt):
            if m0.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE:
                self.hinges[int(m0.jnt_bodyid[j])].append((int(m0.jnt_qposadr[j]), torch.tensor(m0.jnt_axis[j], **kw),
                                                           torch.tensor(m0.jnt_pos[j], **kw)))
        # the tracker's humanoid: every hinge about a coordinate axis of its body, through its origin,
        # which the kinematics below do with plain cos/sin rows instead of Rodrigues and anchors
        self._axis_index = {int(m0.jnt_qposadr[j]): int(np.argmax(np.abs(m0.jnt_axis[j])))
                            for j in range(m0.njnt) if m0.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE
                            and np.allclose(np.abs(m0.jnt_axis[j]), np.eye(3)[np.argmax(np.abs(m0.jnt_axis[j]))])
                            and m0.jnt_axis[j].max() > 0 and not np.any(m0.jnt_pos[j])}
        if m0.jnt_type[0] != mujoco.mjtJoint.mjJNT_FREE or m0.jnt_bodyid[0] != 1:
            raise ValueError("BatchedArmIK expects the tracker's humanoid: a free root joint on body 1")
        sites = ids(m0)["track_sites"]
        groups = [(1, [f"L_{b}" for b in ARM_BODIES]), (2, [f"R_{b}" for b in ARM_BODIES])]
        if head:
            groups.append((0, list(HEAD_BODIES)))
        self.chains: list[tuple[int, int, torch.Tensor]] = []
        self._chain_tables: list[dict] = []
        for point, bodies in groups:
            bids = [mujoco.mj_name2id(m0, mujoco.mjtObj.mjOBJ_BODY, b) for b in bodies]
            if any(self.parent[b] != a for a, b in zip(bids, bids[1:])) or self.site_body[sites[point]] != bids[-1]:
                raise ValueError(f"BatchedArmIK: {bodies} is not a chain ending at site {int(sites[point])}")
            qadr = torch.tensor([h[0] for b in bids for h in self.hinges[b]], device=self.device)
            self.chains.append((point, int(sites[point]), qadr))
            self._chain_tables.append({"root": self.parent[bids[0]], "bodies": bids})
        # the bodies the chains hang from, and theirs up to the root: solved once per call
        need: set[int] = set()
        for t in self._chain_tables:
            b = t["root"]
            while b > 0:
                need.add(b)
                b = self.parent[b]
        self._trunk = sorted(need)
        self.lo = torch.tensor(np.concatenate([[-np.inf] * 7, m0.jnt_range[1:, 0]]), **kw)
        self.hi = torch.tensor(np.concatenate([[np.inf] * 7, m0.jnt_range[1:, 1]]), **kw)
        #: Actuator indices of every re-solved joint (hinge qpos address minus the root's 7).
        self.ctrl_index = torch.cat([q for _, _, q in self.chains]) - 7

    def forward(self, q: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, dict[int, tuple[torch.Tensor, torch.Tensor]]]:
        """Body positions ``(W, nb, 3)`` and rotations ``(W, nb, 3, 3)`` of poses ``q`` ``(W, nq)``,
        and the world axis and anchor ``(W, 3)`` of every hinge, keyed by its qpos address."""
        W, nb = q.shape[0], len(self.parent)
        xpos = [torch.zeros(W, 3, device=q.device, dtype=q.dtype)] * nb
        xrot = [torch.eye(3, device=q.device, dtype=q.dtype).expand(W, 3, 3)] * nb
        axes: dict[int, tuple[torch.Tensor, torch.Tensor]] = {}
        xpos[1], xrot[1] = q[:, :3], quat_to_matrix_wxyz(q[:, 3:7])
        for b in range(2, nb):
            found: list = []
            xpos[b], xrot[b] = self._body_fk(b, xpos[self.parent[b]], xrot[self.parent[b]], q, found)
            for (adr, _, _), ax in zip(self.hinges[b], found):
                axes[adr] = ax
        return torch.stack(xpos, 1), torch.stack(xrot, 1), axes

    def sites(self, xpos: torch.Tensor, xrot: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Site positions ``(W, ns, 3)`` and rotations ``(W, ns, 3, 3)`` from the body poses."""
        b = self.site_body
        r = xrot[:, b] @ self.site_rot
        return xpos[:, b] + (xrot[:, b] @ self.site_pos[..., None])[..., 0], r

    @staticmethod
    def integrate(q: torch.Tensor, qvel: torch.Tensor, h: float) -> torch.Tensor:
        """``q`` moved ``h`` seconds at velocity ``qvel`` ``(W, nv)`` (as ``mj_integratePos``: the
        root's angular velocity in its own frame, hinges plus ``qvel * h``)."""
        out = q.clone()
        out[:, :3] = q[:, :3] + h * qvel[:, :3]
        w = qvel[:, 3:6] * h
        ang = w.norm(dim=-1)
        axis = w / ang.clamp(min=1e-12)[:, None]
        half = 0.5 * ang
        dq = torch.cat([torch.cos(half)[:, None], torch.sin(half)[:, None] * axis], -1)
        out[:, 3:7] = torch.where((ang > 1e-12)[:, None], _quat_mul(q[:, 3:7], dq), q[:, 3:7])
        out[:, 3:7] = out[:, 3:7] / out[:, 3:7].norm(dim=-1, keepdim=True)
        out[:, 7:] = q[:, 7:] + h * qvel[:, 6:]
        return out

    def _trunk_fk(self, q: torch.Tensor) -> dict[int, tuple[torch.Tensor, torch.Tensor]]:
        """World position and rotation of each body the chains hang from (``_trunk``, root first)."""
        out: dict[int, tuple[torch.Tensor, torch.Tensor]] = {1: (q[:, :3], quat_to_matrix_wxyz(q[:, 3:7]))}
        for b in self._trunk:
            if b > 1:
                out[b] = self._body_fk(b, *out[self.parent[b]], q)
        return out

    def _body_fk(self, b: int, xp: torch.Tensor, xr: torch.Tensor, q: torch.Tensor,
                 axes: list | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        """Pose of body ``b`` from its parent's (``xp``, ``xr``) and its hinges' angles in ``q``;
        appends each hinge's world axis and anchor to ``axes`` when given."""
        r = xr @ self.body_rot[:, b]
        x = xp + (xr @ self.body_pos[:, b, :, None])[..., 0]
        for adr, axis, anchor_local in self.hinges[b]:
            k = self._axis_index.get(adr)
            if k is not None:  # about body axis k through the origin: the anchor is x, the axis r's column k
                if axes is not None:
                    axes.append((r[..., :, k], x))
                r = r @ _coordinate_rotation(k, q[:, adr])
                continue
            anchor = x + (r @ anchor_local)
            if axes is not None:
                axes.append((r @ axis, anchor))
            r = r @ axis_angle_matrix(axis.expand(q.shape[0], 3), q[:, adr])
            x = anchor - (r @ anchor_local)
        return x, r

    def solve(self, q_sim: torch.Tensor, q_ref: torch.Tensor, pos: torch.Tensor, rot: torch.Tensor) -> torch.Tensor:
        """Arm angles for all worlds (``OnlineArmIK.solve`` batched): ``q_sim`` ``(W, nq)``, ``q_ref``
        ``(W, nq)``, targets ``pos`` ``(W, 3, 3)`` m and ``rot`` ``(W, 3, 3, 3)``; returns ``(W, nq)``.

        The trunk the chains hang from is solved once; each iteration moves only the chains."""
        q = q_sim.clone()
        lo = self.lo.expand_as(q).clone()
        hi = self.hi.expand_as(q).clone()
        for point, _, qadr in self.chains:
            q[:, qadr] = q_ref[:, qadr]
            if point == 0:
                continue
            lo[:, qadr] = torch.maximum(lo[:, qadr], q_ref[:, qadr] - self.max_dev)
            hi[:, qadr] = torch.minimum(hi[:, qadr], q_ref[:, qadr] + self.max_dev)
        ya = self._shoulder_y
        b = shoulder_y_bounds(q_ref[:, ya], self.shoulder_y_max)
        lo[:, ya], hi[:, ya] = torch.maximum(lo[:, ya], -b), torch.minimum(hi[:, ya], b)
        trunk = self._trunk_fk(q)
        eye3 = torch.eye(3, device=q.device, dtype=q.dtype)
        for _ in range(self.iters):
            steps = []
            for (point, sid, qadr), t in zip(self.chains, self._chain_tables):
                axes: list = []
                x, r = trunk[t["root"]]
                for b in t["bodies"]:
                    x, r = self._body_fk(b, x, r, q, axes)
                spos = x + (r @ self.site_pos[:, sid, :, None])[..., 0]
                r_cur = r @ self.site_rot[:, sid]
                a = torch.stack([ax for ax, _ in axes], -1)  # (W, 3, n) world hinge axes
                anc = torch.stack([an for _, an in axes], -1)
                jp = torch.linalg.cross(a, spos[..., None] - anc, dim=1)
                if point > 0:
                    blade = r_cur[..., :, 0]
                    proj = eye3 - (1.0 - W_BLADE_ROLL) * blade[..., :, None] * blade[..., None, :]
                else:
                    proj = eye3.expand(q.shape[0], 3, 3)
                J = torch.cat([W_TRACK_POS * jp, W_TRACK_ROT * (proj @ a)], 1)
                err_r = rotation_vector(rot[:, point] @ r_cur.transpose(-1, -2))
                e = torch.cat([W_TRACK_POS * (pos[:, point] - spos), W_TRACK_ROT * (proj @ err_r[..., None])[..., 0]], 1)
                A = J.transpose(1, 2) @ J + DAMPING * torch.eye(len(qadr), device=q.device, dtype=q.dtype)
                steps.append((qadr, torch.linalg.solve(A, (J.transpose(1, 2) @ e[..., None])[..., 0])))
            for qadr, dq in steps:  # chains share no joint: all from the same kinematics, as the reference
                q[:, qadr] = torch.minimum(torch.maximum(q[:, qadr] + dq, lo[:, qadr]), hi[:, qadr])
        return q

    def targets(self, q_sim: torch.Tensor, q_ref: torch.Tensor, pos: torch.Tensor, rot: torch.Tensor,
                ctrl_ref: torch.Tensor, qvel: torch.Tensor | None = None, horizon_s: float = 0.0) -> torch.Tensor:
        """PD targets ``(W, nu)``: ``ctrl_ref`` with the re-solved joints replaced (``online_ik.arm_targets``
        batched; the simulated body first extrapolated ``horizon_s`` at ``qvel`` when given)."""
        q0 = self.integrate(q_sim, qvel, horizon_s) if (horizon_s > 0.0 and qvel is not None) else q_sim
        q = self.solve(q0, q_ref, pos, rot)
        out = ctrl_ref.clone()
        out[:, self.ctrl_index] = q[:, self.ctrl_index + 7].to(out.dtype)
        return out


def _coordinate_rotation(k: int, angle: torch.Tensor) -> torch.Tensor:
    """Rotation matrices ``(W, 3, 3)`` about coordinate axis ``k`` (0 x, 1 y, 2 z) by ``angle`` ``(W,)`` rad."""
    c, s = torch.cos(angle), torch.sin(angle)
    o, z = torch.ones_like(c), torch.zeros_like(c)
    rows = {0: ((o, z, z), (z, c, -s), (z, s, c)), 1: ((c, z, s), (z, o, z), (-s, z, c)),
            2: ((c, -s, z), (s, c, z), (z, z, o))}[k]
    return torch.stack([torch.stack(r, -1) for r in rows], -2)


def _quat_mul(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Hamilton product of w-first quaternions ``(..., 4)``."""
    aw, ax, ay, az = a.unbind(-1)
    bw, bx, by, bz = b.unbind(-1)
    return torch.stack([aw * bw - ax * bx - ay * by - az * bz, aw * bx + ax * bw + ay * bz - az * by,
                        aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw], -1)

"""Balance feedback on the legs' PD targets: an ankle (and hip) strategy under the tracking policy.

Why it exists: the tracking policy keeps its balance through the residuals it learned on the IK
reference, whose feet slide along with the pelvis; on fast real play the simulated body, whose feet
stay where friction holds them, drifts until its centre of mass (COM) leaves the feet and it falls
(the shipped policy: 18 falls in 11.9 minutes of held-out replays with resets only on falls). A
human standing on the spot answers such a drift with the ankles first. This module does the same
with joint torques only (no force on the root, nothing that is not physics): each control step the
PD targets of both ankles' pitch hinges get an offset proportional to how far the COM, extrapolated
``lead_s`` ahead at its velocity (a capture point), is ahead of or behind the point above the feet
where the standing pose holds it, beyond a dead band (inside it the policy alone balances, as it was
trained to); behind that place the dead band and gain may differ (``back_deadband_m``,
``back_gain``): the heels sit much closer behind the ankles than the toes ahead, and every fall left
with the symmetric feedback was backward, the COM past the heels before the 5 cm dead band ended and
the ankle offsets saturated. The lateral error turns both ankles' roll hinges, and the hips'
roll hinges the other way, so the legs shift the pelvis sideways as a parallelogram. Offsets are
clipped to ``max_rad``.

Heading: a body that stands on one foot during a fast two-handed swing turns about that foot (the
scripted expert's Bang! Expert+ play: 95 degrees in 0.6 s while the reference kept its heading),
after which neither saber can reach its target. Where the pelvis heading is more than
``heading_deadband_rad`` off the reference's, both hips' yaw hinges get ``heading_gain`` times the
excess (clipped to ``heading_max_rad``), which turns the pelvis back over the feet. The offset fades
out as the pelvis drops: in full with the pelvis above ``heading_full_frac`` of its standing height,
none below ``heading_off_frac``. In a squat the thighs point forward, so a hip's yaw hinge turns the
thigh about its own length instead of the pelvis about the vertical; measured on two scripted
Expert+ plays with crouch walls (Naughty Little Demon every 8 s, Bang! every 10 s): 5 + 12 resets
with the feedback at every height, 4 + 10 with it off, 3 + 8 faded; without crouch walls the fade
never acts (the same plays to the digit).

Frames: world, metres, z up; "ahead" is the pelvis heading (its x axis on the floor). No library
offers a balance controller for a MuJoCo humanoid driven by a learned residual policy, hence this.
"""

from __future__ import annotations

import mujoco
import numpy as np
import torch

from robosaber.tracker.body import BODY_NAMES, ids


def _actuator(m: mujoco.MjModel, name: str) -> int:
    return mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, name)


def _body(m: mujoco.MjModel, name: str) -> int:
    return mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, name)


def standing_com_offset(m: mujoco.MjModel) -> float:
    """Metres the whole-body COM lies ahead of the ankles' midpoint in the model's standing pose.

    The COM is the mass-weighted mean of the body centres, as :meth:`BalanceFeedback.com` takes
    it: MuJoCo's ``subtree_com`` divides by ``body_subtreemass``, which a hand-mass rescale
    (``set_hand_mass_scale``) leaves at the unscaled total."""
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    pelvis = _body(m, "Pelvis")
    mid = 0.5 * (d.xpos[_body(m, "L_Ankle")] + d.xpos[_body(m, "R_Ankle")])
    ahead = d.xmat[pelvis].reshape(3, 3)[:, 0]
    com = (m.body_mass[:, None] * d.xipos).sum(0) / m.body_mass.sum()
    return float((com - mid) @ ahead)


class BalanceFeedback:
    """Per-world ankle/hip offsets ``(W, 69)`` (rad) for the PD targets, from the body state.

    ``models``: one MuJoCo model per world (masses may differ: hand-mass variants), all of the same
    body layout. ``gain``: rad of ankle target per metre of COM error; ``lead_s``: seconds of COM
    velocity added to its position; ``max_rad``: largest offset per hinge; ``control_hz``: rate of
    :meth:`offsets` calls (the COM velocity is a finite difference over one control step);
    ``deadband_m``: COM error (per axis) that gets no offset; ``back_deadband_m``, ``back_gain``: the
    same two for a COM behind its standing place (``None``: as forward); ``heading_gain`` (rad of
    hip yaw per rad of heading error; 0 off), ``heading_deadband_rad``, ``heading_max_rad``,
    ``heading_full_frac``, ``heading_off_frac`` (fractions of the standing pelvis height): the heading
    feedback (module docstring)."""

    def __init__(self, models: list[mujoco.MjModel], gain: float, lead_s: float, max_rad: float,
                 control_hz: float, device: torch.device, deadband_m: float = 0.0,
                 back_deadband_m: float | None = None, back_gain: float | None = None,
                 heading_gain: float = 0.0, heading_deadband_rad: float = 0.0, heading_max_rad: float = 0.4,
                 heading_full_frac: float = 0.0, heading_off_frac: float = 0.0):
        m0 = models[0]
        bodies = ids(m0)["bodies"]
        f32 = dict(device=device, dtype=torch.float32)
        self.mass = torch.tensor(np.stack([m.body_mass[bodies] for m in models]), **f32)
        self.ipos = torch.tensor(np.stack([m.body_ipos[bodies] for m in models]), **f32)
        # per distinct model (worlds share them: thousands of worlds, a few masses), then per world
        distinct = {id(m): m for m in models}
        rest = {k: standing_com_offset(m) for k, m in distinct.items()}
        pelvis_z = {k: _standing_pelvis_z(m) for k, m in distinct.items()}
        self.rest = torch.tensor([rest[id(m)] for m in models], **f32)
        self.pelvis_z0 = torch.tensor([pelvis_z[id(m)] for m in models], **f32)
        self.ankles = [BODY_NAMES.index("L_Ankle"), BODY_NAMES.index("R_Ankle")]
        self.pitch = [_actuator(m0, f"{s}_Ankle_y") for s in ("L", "R")]
        self.roll = [_actuator(m0, f"{s}_Ankle_x") for s in ("L", "R")]
        self.hip_roll = [_actuator(m0, f"{s}_Hip_x") for s in ("L", "R")]
        self.hip_yaw = [_actuator(m0, f"{s}_Hip_z") for s in ("L", "R")]
        self.heading_gain, self.heading_deadband = float(heading_gain), float(heading_deadband_rad)
        self.heading_max = float(heading_max_rad)
        if heading_full_frac < heading_off_frac:
            raise ValueError(f"heading_full_frac {heading_full_frac} below heading_off_frac {heading_off_frac}")
        self.heading_full, self.heading_off = float(heading_full_frac), float(heading_off_frac)
        self.gain, self.lead_s, self.max_rad = float(gain), float(lead_s), float(max_rad)
        self.deadband_m = float(deadband_m)
        self.back_deadband_m = self.deadband_m if back_deadband_m is None else float(back_deadband_m)
        self.back_gain = self.gain if back_gain is None else float(back_gain)
        self.dt = 1.0 / float(control_hz)
        self.nu = m0.nu
        self.prev_com = torch.zeros(len(models), 3, **f32)

    def com(self, xpos: torch.Tensor, xmat: torch.Tensor) -> torch.Tensor:
        """Whole-body COM ``(W, 3)`` from body origins ``(W, 24, 3)`` and rotations ``(W, 24, 3, 3)``."""
        centres = xpos + torch.einsum("wbij,wbj->wbi", xmat, self.ipos)
        return (self.mass[..., None] * centres).sum(1) / self.mass.sum(1, keepdim=True)

    def reset(self, worlds: torch.Tensor, xpos: torch.Tensor, xmat: torch.Tensor) -> None:
        """Forget the COM velocity of ``worlds`` (their state was just set)."""
        self.prev_com[worlds] = self.com(xpos, xmat)[worlds]

    def heading_weight(self, pelvis_z: torch.Tensor) -> torch.Tensor:
        """Share ``(W,)`` of the heading offset given at pelvis heights ``pelvis_z`` ``(W,)`` (m):
        1 above ``heading_full_frac`` of standing, 0 below ``heading_off_frac``, linear between."""
        frac = pelvis_z / self.pelvis_z0
        if self.heading_full <= self.heading_off:  # no fade band (the defaults 0, 0: always in full)
            return (frac >= self.heading_off).to(frac.dtype)
        return ((frac - self.heading_off) / (self.heading_full - self.heading_off)).clamp(0.0, 1.0)

    def _dead(self, e: torch.Tensor) -> torch.Tensor:
        return torch.sign(e) * (e.abs() - self.deadband_m).clamp(min=0.0)

    def offsets(self, xpos: torch.Tensor, xmat: torch.Tensor, ref_heading: torch.Tensor | None = None) -> torch.Tensor:
        """Target offsets ``(W, nu)`` for the current state; call once per control step.
        ``ref_heading`` ``(W,)``: the reference pelvis heading (rad about z, from the world x axis;
        :func:`heading_of_quat`) for the heading feedback, which is off without it."""
        com = self.com(xpos, xmat)
        vel = (com - self.prev_com) / self.dt
        self.prev_com = com
        ahead = xmat[:, 0, :, 0].clone()
        ahead[:, 2] = 0.0
        ahead = ahead / ahead.norm(dim=-1, keepdim=True).clamp(min=1e-6)
        left = torch.stack([-ahead[:, 1], ahead[:, 0], torch.zeros_like(ahead[:, 0])], -1)
        mid = 0.5 * (xpos[:, self.ankles[0]] + xpos[:, self.ankles[1]])
        err = com + self.lead_s * vel - mid
        # +pitch leans the shank back over a planted foot, +roll (hips the other way) moves it left
        e_fwd = (err * ahead).sum(-1) - self.rest
        side = self._dead((err * left).sum(-1))
        fwd = torch.where(e_fwd >= 0, self.gain * (e_fwd - self.deadband_m).clamp(min=0.0),
                          self.back_gain * (e_fwd + self.back_deadband_m).clamp(max=0.0))
        pitch = fwd.clamp(-self.max_rad, self.max_rad)
        roll = (-self.gain * side).clamp(-self.max_rad, self.max_rad)
        out = torch.zeros(xpos.shape[0], self.nu, device=xpos.device)
        out[:, self.pitch] = pitch[:, None]
        out[:, self.roll] = roll[:, None]
        out[:, self.hip_roll] = -roll[:, None]
        if self.heading_gain > 0 and ref_heading is not None:
            err = torch.atan2(ahead[:, 1], ahead[:, 0]) - ref_heading.to(ahead.dtype)
            err = torch.remainder(err + torch.pi, 2 * torch.pi) - torch.pi
            excess = torch.sign(err) * (err.abs() - self.heading_deadband).clamp(min=0.0)
            # +yaw of the thigh in the pelvis frame turns the pelvis back (-yaw) over a planted foot
            yaw = (self.heading_gain * excess).clamp(-self.heading_max, self.heading_max)
            out[:, self.hip_yaw] = (yaw * self.heading_weight(xpos[:, 0, 2]))[:, None]
        return out


def _standing_pelvis_z(m: mujoco.MjModel) -> float:
    """Height (m) of the pelvis origin in the model's standing pose."""
    d = mujoco.MjData(m)
    mujoco.mj_kinematics(m, d)
    return float(d.xpos[_body(m, "Pelvis")][2])


def heading_of_quat(q: torch.Tensor) -> torch.Tensor:
    """Heading (rad about z, from the world x axis) of the body x axis of quaternions ``(..., 4)``
    (w, x, y, z): the angle of that axis projected on the floor."""
    w, x, y, z = q.unbind(-1)
    return torch.atan2(2 * (x * y + w * z), 1 - 2 * (y * y + z * z))

"""Vectorised 3p tracking environment (PHC's 3p task on our MuJoCo humanoid), in torch.

Each of ``W`` worlds plays a 3p motion resampled to the control rate (30 Hz by default). At control
frame ``f`` the policy sees its body state and the targets of frame ``f + 1``, outputs 69 actions in
[-1, 1], and the PD targets become ``q_ref(f + 1 + lead) + action_scale * a`` (clipped to the
joint ranges; ``lead``: ``EnvConfig.ref_lead_frames``; with ``balance_gain``, plus the ankle and hip
offsets of ``robosaber.tracker.balance``), where ``q_ref`` is the IK-retargeted pose of the 3p frame (``robosaber.tracker.retarget``):
a residual on the kinematic retarget, so a zero action is the no-learning baseline and learning
starts from a body that already stands and reaches.

Observation (430 floats, PHC ``obs_v 6`` layout, everything in the root heading frame: yaw of the
pelvis, z up, metres, radians, per second):
  self 358 = root height 1, 23 body positions relative to the root 69, 24 body rotations as 6-D 144,
  24 linear 72 and 24 angular velocities 72 (finite differences over one control step);
  task 72 = per tracked point (head, left saber, right saber): position difference 3, rotation
  difference 6-D 6, velocity difference 3, angular-velocity difference 3, target position relative
  to the root 3, target rotation 6-D 6.

Reward per control step::

    w_track * [0.5 exp(-100 mean|dp|^2) + 0.3 exp(-10 mean dth^2) + 0.1 exp(-0.1 mean|dv|^2)
               + 0.1 exp(-0.1 mean|dw|^2)]            (the 3 tracked points)
    + w_prior * exp(-10 mean|x_body - x_ref|^2)        (24 bodies vs the retargeted body)
    - w_power * sum|tau * qdot| - w_action_rate * sum (a - a_prev)^2

Termination: the head farther than ``term_dist_m`` (0.25 m) from its target, a saber grip farther
than ``term_dist_hands_m`` (default the same), or a fall (head below ``fall_head_frac`` of standing
head height and more than ``fall_below_target_m`` below its target: a player ducking that low is
not a fall). Truncation at the end of the motion or
after ``max_episode_steps``. In ``mode='train'`` a finished world restarts at a random frame of a
random motion; in ``mode='track'`` it resets to the retargeted pose of its current frame and goes
on (``falls`` and ``resets`` count these), and stops at the motion's end.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, replace

import numpy as np
import torch

from robosaber.errors import InputError
from robosaber.motion.types import Motion3p, quat_to_matrix
from robosaber.tracker.backends import make_backend
from robosaber.tracker.balance import BalanceFeedback, heading_of_quat
from robosaber.tracker.batched_ik import BatchedArmIK
from robosaber.tracker.body import BodyParams, SimConfig, build_model, set_hand_mass_scale
from robosaber.tracker.online_ik import OnlineArmIK, arm_targets
from robosaber.tracker.retarget import reference_poses, resample

OBS_DIM = 430
#: From this many worlds (or on a GPU) the online arm IK runs batched in torch (see ``__init__``).
BATCHED_ARM_IK_MIN_WORLDS = 24
ACT_DIM = 69
#: Speed limits of a reset state (rad/s for hinges; m/s and rad/s for the root). The IK reference's
#: finite-difference speeds reach 100 rad/s where its solution jumps (a re-solve from the standing
#: pose, a wrist flipping through a limit); a world started at such a speed blew up within a few
#: physics steps ("Nan, Inf or huge value in QACC", 16 of 7000 frames of an Expert+ play), while
#: none did at 20 rad/s, which fast real play stays under (99th percentile 14-23 rad/s).
RESET_MAX_HINGE_SPEED = 20.0
RESET_MAX_ROOT_SPEED = 2.0
RESET_MAX_ROOT_SPIN = 5.0


@dataclass(frozen=True)
class EnvConfig:
    """Task settings (see the module docstring for the terms)."""

    action_scale: float = 0.5
    term_dist_m: float = 0.25
    #: Termination distance of the two saber grips (m); None: ``term_dist_m``.
    term_dist_hands_m: float | None = None
    fall_head_frac: float = 0.6
    #: A head below ``fall_head_frac`` of standing height is a fall only when it is also this far
    #: (m) below its target. Why: the scripted players duck as low as 0.85 m under walls and a real
    #: player may squat lower still; counted as falls, a body that followed such a duck was reset
    #: on every control frame (a 0.6 m duck of a 1.5 m player: 43 falls in 2 s). With a standing
    #: target (head at standing height) this adds nothing: 0.6 of standing height is already 0.4
    #: of it below the target.
    fall_below_target_m: float = 0.3
    max_episode_steps: int = 300
    w_track: float = 1.0
    w_prior: float = 0.2
    # PHC uses 0.0005 with PhysX gains; our gains are twice as stiff, so the same exploration noise
    # costs more power: 0.0002 keeps the penalty near 0.1 per step under the initial noise.
    w_power: float = 0.0002
    w_action_rate: float = 0.01
    ik_iters: int = 6
    #: The PD targets come from the reference this many control frames past the frame the step
    #: tracks: a PD loop with kd/kp = 50 ms lags its target by about one 30 Hz frame (the hands
    #: trailed the target by 33 ms on fast real play), so leading it by one cut the hand error by a
    #: fifth; 0 = the frame being tracked (the policies trained before this setting).
    ref_lead_frames: int = 0
    #: Online arm IK (``robosaber.tracker.online_ik``): damped-least-squares iterations per control
    #: step that re-solve the arm joints' PD targets (shoulder, elbow, wrist, hand of each side) on
    #: the simulated pose, so the saber sites reach the lead frame's targets from where the drifted
    #: body actually is; the policy's residual is added on top. 0 = off (the reference's angles).
    arm_ik_iters: int = 0
    #: With ``arm_ik_iters``: also re-solve the neck and head joints for the head target.
    head_ik: bool = False
    #: With ``arm_ik_iters``: seconds over which the simulated body is extrapolated at its current
    #: velocity before the arm re-solve (the trunk keeps moving while the arm follows its target).
    arm_ik_predict_s: float = 0.0
    #: With ``arm_ik_iters``: largest departure (rad) of a re-solved arm joint from the reference angle.
    arm_ik_max_dev_rad: float = float("inf")
    #: With ``arm_ik_iters``: a shoulder's middle hinge stays within this magnitude (rad; or the
    #: reference's, where larger), away from the gimbal lock of the shoulder's hinge chain at
    #: pi/2 (:func:`robosaber.tracker.online_ik.shoulder_y_bounds`). On by default: a setting
    #: saved before it existed gets it too.
    arm_ik_shoulder_y_max_rad: float = 1.42
    #: With ``arm_ik_iters``: keep the policy's residual on the re-solved joints. A policy trained on
    #: the reference's arm angles corrects those, not the re-solved ones: off, its residual acts on
    #: the trunk and legs only (the shipped policy: hands 4.7 / 5.2 cm on 6 real chunks, against
    #: 5.9 / 6.1 cm with it on).
    arm_ik_residual: bool = True
    #: Balance feedback (``robosaber.tracker.balance``): rad of ankle PD target per metre of the
    #: centre of mass's departure from above the feet; 0 = off (the policies were trained without).
    balance_gain: float = 0.0
    #: With ``balance_gain``: seconds of the centre of mass's velocity added to its position.
    balance_lead_s: float = 0.3
    #: With ``balance_gain``: largest offset (rad) per hinge.
    balance_max_rad: float = 0.3
    #: With ``balance_gain``: centre-of-mass error (m, per axis) left to the policy alone.
    balance_deadband_m: float = 0.0
    #: With ``balance_gain``: the dead band (m) and gain (rad per m) when the centre of mass is
    #: *behind* its standing place; ``None``: the same as forward. The feet are not symmetric about
    #: the ankles (heel 4.8 cm behind, toes 17 cm ahead; the standing COM 3.8 cm ahead), so a COM
    #: 9 cm back is already past the heels, where no ankle torque brings it back.
    balance_back_deadband_m: float | None = None
    balance_back_gain: float | None = None
    #: With ``balance_gain``: the heading feedback (``robosaber.tracker.balance``), rad of both hips'
    #: yaw targets per rad of the pelvis heading's departure from the reference's beyond
    #: ``balance_heading_deadband_rad``, clipped to ``balance_heading_max_rad``. On with the balance
    #: feedback by default: a setting saved before it existed gets it too; 0 turns it off.
    balance_heading_gain: float = 0.5
    balance_heading_deadband_rad: float = 0.2
    balance_heading_max_rad: float = 0.4
    #: With the heading feedback: it fades out as the pelvis drops, in full above
    #: ``balance_heading_full_frac`` of the standing pelvis height, off below
    #: ``balance_heading_off_frac`` (in a squat a hip's yaw turns the thigh, not the pelvis).
    balance_heading_full_frac: float = 0.9
    balance_heading_off_frac: float = 0.75

    def to_dict(self) -> dict:
        return asdict(self)


def with_online_arm_ik(cfg: EnvConfig) -> EnvConfig:
    """``cfg`` with online arm IK as measured in models/tracker/MODEL_CARD.md: 3 iterations, the
    body extrapolated 0.0667 s (about two control frames at 30 Hz; the value of the measurement),
    arm joints within 0.3 rad of the reference, the policy's residual on the trunk and legs only (it
    was trained without it)."""
    return replace(cfg, arm_ik_iters=3, arm_ik_predict_s=0.0667, arm_ik_max_dev_rad=0.3, arm_ik_residual=False)


#: The balance feedback's settings as measured in models/tracker/MODEL_CARD.md: 2 rad per metre beyond
#: a 5 cm dead band, the centre of mass extrapolated 0.3 s, offsets within 0.3 rad; behind its
#: standing place no dead band and 4 rad per metre (the falls left were backward, past the heels);
#: the hips' yaw 0.5 rad per rad of heading error beyond 0.2 rad, within 0.4 rad, fading out between
#: 0.9 and 0.75 of the standing pelvis height.
BALANCE_SETTINGS = {"balance_gain": 2.0, "balance_deadband_m": 0.05, "balance_lead_s": 0.3, "balance_max_rad": 0.3,
                    "balance_back_deadband_m": 0.0, "balance_back_gain": 4.0, "balance_heading_gain": 0.5,
                    "balance_heading_deadband_rad": 0.2, "balance_heading_max_rad": 0.4,
                    "balance_heading_full_frac": 0.9, "balance_heading_off_frac": 0.75}


def with_balance(cfg: EnvConfig, settings: dict | None = None) -> EnvConfig:
    """``cfg`` with the balance feedback on: the ``balance_*`` fields of :class:`EnvConfig` named in
    ``settings`` replaced (default :data:`BALANCE_SETTINGS`, all of them)."""
    settings = dict(BALANCE_SETTINGS if settings is None else settings)
    unknown = sorted(set(settings) - set(BALANCE_SETTINGS))
    if unknown:
        raise InputError("balance", f"unknown balance settings {unknown}; known: {sorted(BALANCE_SETTINGS)}")
    return replace(cfg, **settings)


def reset_velocity(qvel: torch.Tensor) -> torch.Tensor:
    """``qvel`` ``(W, nv)`` clamped to the reset speed limits (root linear 0:3, angular 3:6, hinges)."""
    return torch.cat([qvel[:, :3].clamp(-RESET_MAX_ROOT_SPEED, RESET_MAX_ROOT_SPEED),
                      qvel[:, 3:6].clamp(-RESET_MAX_ROOT_SPIN, RESET_MAX_ROOT_SPIN),
                      qvel[:, 6:].clamp(-RESET_MAX_HINGE_SPEED, RESET_MAX_HINGE_SPEED)], dim=-1)


def _heading_inv(root_mat: torch.Tensor) -> torch.Tensor:
    """``(W, 3, 3)`` rotation taking world vectors into the root heading frame (yaw only)."""
    fwd = root_mat[..., :, 0]
    yaw = torch.atan2(fwd[..., 1], fwd[..., 0])
    c, s = torch.cos(yaw), torch.sin(yaw)
    z, o = torch.zeros_like(c), torch.ones_like(c)
    return torch.stack([torch.stack([c, s, z], -1), torch.stack([-s, c, z], -1), torch.stack([z, z, o], -1)], -2)


def _sixd(m: torch.Tensor) -> torch.Tensor:
    return torch.cat([m[..., :, 0], m[..., :, 1]], dim=-1)


def _vee_small(dr: torch.Tensor) -> torch.Tensor:
    """Rotation vector of a small rotation matrix (``sin(th) ~ th``): angular velocity * dt."""
    return 0.5 * torch.stack([dr[..., 2, 1] - dr[..., 1, 2], dr[..., 0, 2] - dr[..., 2, 0],
                              dr[..., 1, 0] - dr[..., 0, 1]], dim=-1)


def _angle(dr: torch.Tensor) -> torch.Tensor:
    tr = dr[..., 0, 0] + dr[..., 1, 1] + dr[..., 2, 2]
    return torch.arccos(torch.clamp((tr - 1.0) * 0.5, -1.0 + 1e-7, 1.0 - 1e-7))


class MotionBank:
    """Motions at the control rate with their IK references, flattened into device tensors.

    Frames of all motions are concatenated (``start[i]``, ``length[i]``); references exist per body
    geometry (``geo`` index) because the IK depends on segment lengths, not on masses."""

    def __init__(self, motions: list[Motion3p], geometries: list[BodyParams], control_hz: float,
                 device: torch.device, ik_iters: int = 6, workers: int | None = None):
        if not motions:
            raise InputError("MotionBank", "no motions given")
        ms = [resample(m, control_hz) for m in motions]
        if any(len(m) < 3 for m in ms):
            raise InputError("MotionBank", "every motion needs at least 3 frames at the control rate")
        self.lengths = np.array([len(m) for m in ms])
        self.starts = np.concatenate([[0], np.cumsum(self.lengths)[:-1]])
        pos = np.concatenate([m.pos for m in ms]).astype(np.float64)
        mat = quat_to_matrix(np.concatenate([m.quat for m in ms]))
        dt = 1.0 / control_hz
        vel, ang = np.zeros_like(pos), np.zeros_like(pos)
        for s, n in zip(self.starts, self.lengths):
            sl = slice(s, s + n)
            vel[sl][1:] = np.diff(pos[sl], axis=0) / dt
            vel[sl][0] = vel[sl][1]
            dr = mat[sl][1:] @ np.swapaxes(mat[sl][:-1], -1, -2)
            w = 0.5 * np.stack([dr[..., 2, 1] - dr[..., 1, 2], dr[..., 0, 2] - dr[..., 2, 0],
                                dr[..., 1, 0] - dr[..., 0, 1]], -1) / dt
            ang[sl][1:] = w
            ang[sl][0] = w[0]
        f32 = dict(device=device, dtype=torch.float32)
        self.pos, self.mat = torch.tensor(pos, **f32), torch.tensor(mat, **f32)
        self.vel, self.ang = torch.tensor(vel, **f32), torch.tensor(ang, **f32)
        ref_q, ref_v, ref_x = [], [], []
        for g in geometries:
            refs = _retarget_all(g, ms, ik_iters, workers)
            ref_q.append(np.concatenate([r[0] for r in refs]))
            ref_v.append(np.concatenate([r[1] for r in refs]))
            ref_x.append(np.concatenate([r[2] for r in refs]))
        self.ref_qpos = torch.tensor(np.stack(ref_q), device=device, dtype=torch.float64)
        self.ref_qvel = torch.tensor(np.stack(ref_v), device=device, dtype=torch.float64)
        self.ref_xpos = torch.tensor(np.stack(ref_x), **f32)
        self.starts_t = torch.as_tensor(self.starts, device=device)
        self.lengths_t = torch.as_tensor(self.lengths, device=device)
        self.motions = ms


def ik_workers(n_motions: int, workers: int | None = None) -> int:
    """Processes for the IK references: ``workers`` if given, else ``ROBOSABER_IK_WORKERS``, else
    one per CPU core (at most 16) once there are 8 or more motions (below that the process start
    costs more than it saves)."""
    import os

    if workers is None:
        env = os.environ.get("ROBOSABER_IK_WORKERS")
        workers = int(env) if env else (min(os.cpu_count() or 1, 16) if n_motions >= 8 else 1)
    return max(1, min(int(workers), n_motions))


def _refs(args: tuple):
    return reference_poses(*args)


class _ReferenceCache:
    """Process-wide LRU of IK references, keyed by (body geometry, motion content, IK iterations).

    The references depend on segment lengths only, so the heavy-hands variant of a motion, or the
    IK baseline and the policy evaluated on the same motions, reuse one solve instead of repeating
    the CPU IK (about half the cost of a physics run). Bounded by ``ROBOSABER_IK_CACHE_MB``
    (default 512 MB; 0 turns it off)."""

    def __init__(self) -> None:
        from collections import OrderedDict

        self.items: "OrderedDict[tuple, tuple[np.ndarray, np.ndarray, np.ndarray]]" = OrderedDict()
        self.nbytes = 0
        self.hits = 0
        self.misses = 0

    @staticmethod
    def limit_bytes() -> int:
        import os

        return int(float(os.environ.get("ROBOSABER_IK_CACHE_MB", "512")) * 2**20)

    @staticmethod
    def key(geometry: BodyParams, motion: Motion3p, iters: int) -> tuple:
        import hashlib

        h = hashlib.blake2b(digest_size=16)
        for a in (motion.pos, motion.quat):
            a = np.ascontiguousarray(a)
            h.update(str((a.dtype.str, a.shape)).encode())
            h.update(a.tobytes())
        h.update(repr((float(motion.fps), float(motion.t0))).encode())
        return geometry.geometry_key(), h.hexdigest(), int(iters)

    def get(self, key: tuple):
        hit = self.items.get(key)
        if hit is None:
            self.misses += 1
            return None
        self.hits += 1
        self.items.move_to_end(key)
        return hit

    def put(self, key: tuple, refs: tuple) -> None:
        size = sum(int(a.nbytes) for a in refs)
        limit = self.limit_bytes()
        if size > limit or key in self.items:
            return
        self.items[key] = refs
        self.nbytes += size
        while self.nbytes > limit:
            _, old = self.items.popitem(last=False)
            self.nbytes -= sum(int(a.nbytes) for a in old)

    def clear(self) -> None:
        self.items.clear()
        self.nbytes = self.hits = self.misses = 0


#: The process's IK reference cache (see :class:`_ReferenceCache`).
REFERENCE_CACHE = _ReferenceCache()


def _retarget_all(geometry: BodyParams, motions: list[Motion3p], iters: int, workers: int | None):
    """IK references ``(qpos, qvel, body xpos)`` of every motion, in order: from
    :data:`REFERENCE_CACHE` where solved before, the rest on ``ik_workers`` processes."""
    keys = [REFERENCE_CACHE.key(geometry, m, iters) for m in motions]
    out = [REFERENCE_CACHE.get(k) for k in keys]
    todo = [i for i, r in enumerate(out) if r is None]
    if todo:
        solved = _solve_all(geometry, [motions[i] for i in todo], iters, workers)
        for i, r in zip(todo, solved):
            out[i] = r
            REFERENCE_CACHE.put(keys[i], r)
    return out


def _solve_all(geometry: BodyParams, motions: list[Motion3p], iters: int, workers: int | None):
    """IK references of every motion, in order, on ``ik_workers`` processes."""
    n = ik_workers(len(motions), workers)
    jobs = [(geometry, m, iters) for m in motions]
    if n == 1:
        return [_refs(j) for j in jobs]
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor
    from concurrent.futures.process import BrokenProcessPool

    # spawn, not fork: the caller may hold torch/Warp threads, and forking a threaded process can deadlock
    try:
        with ProcessPoolExecutor(n, mp_context=mp.get_context("spawn")) as pool:
            return list(pool.map(_refs, jobs, chunksize=max(1, len(jobs) // (4 * n))))
    except BrokenProcessPool:
        # a script without an ``if __name__ == "__main__"`` guard cannot spawn workers: solve here
        import warnings

        warnings.warn("IK worker processes could not start (main module without a __main__ guard?); "
                      "solving the references in this process", RuntimeWarning, stacklevel=2)
        return [_refs(j) for j in jobs]


class TrackingEnv:
    """``W`` worlds tracking 3p motions; see the module docstring.

    ``body_params``: one per world, or one for all. Worlds sharing a geometry (height, saber length)
    share IK references; hand-mass variants differ only in masses. ``backend``/``device`` as in
    :func:`robosaber.tracker.backends.make_backend`."""

    def __init__(self, motions: list[Motion3p], nworld: int, body_params: BodyParams | list[BodyParams] | None = None,
                 backend: str = "mujoco", device: str = "cpu", sim: SimConfig | None = None,
                 cfg: EnvConfig | None = None, mode: str = "train", seed: int = 0,
                 assignment: np.ndarray | None = None):
        if mode not in ("train", "track"):
            raise InputError("TrackingEnv", f"mode must be 'train' or 'track', got {mode!r}")
        self.sim, self.cfg, self.mode = sim or SimConfig(), cfg or EnvConfig(), mode
        self.nworld = int(nworld)
        params = body_params if isinstance(body_params, list) else [body_params or BodyParams()] * self.nworld
        if len(params) != self.nworld:
            raise InputError("TrackingEnv", f"need one BodyParams per world ({self.nworld}), got {len(params)}")
        self.params = params
        geo_keys = sorted({p.geometry_key() for p in params})
        if backend == "mujoco_warp" and len(geo_keys) > 1:
            raise InputError("TrackingEnv", "mujoco_warp worlds must share height and saber length; "
                             "split them into groups (robosaber.tracker.track does)")
        geo_params = [next(p for p in params if p.geometry_key() == k).with_(hand_mass_scale=1.0) for k in geo_keys]
        self.geo = np.array([geo_keys.index(p.geometry_key()) for p in params])
        models = []
        cache: dict = {}
        for p in params:
            key = (p.geometry_key(), p.hand_mass_scale)
            if key not in cache:
                g = geo_params[geo_keys.index(p.geometry_key())]
                m = build_model(g, self.sim)
                set_hand_mass_scale(m, g, p.hand_mass_scale)
                cache[key] = m
            models.append(cache[key])
        self.device = torch.device(device)
        self.backend = make_backend(models, self.sim.substeps, backend=backend, device=device)
        self.bank = MotionBank(motions, geo_params, self.sim.control_hz, self.device, self.cfg.ik_iters)
        self.dt = 1.0 / self.sim.control_hz
        c = self.cfg
        hands = c.term_dist_m if c.term_dist_hands_m is None else c.term_dist_hands_m
        self._term_dist = torch.tensor([c.term_dist_m, hands, hands], device=self.device)  # head, left, right
        m0 = models[0]
        self._head_h = torch.tensor([p.height_m for p in params], device=self.device)
        self._lo = torch.tensor(m0.jnt_range[1:, 0], device=self.device, dtype=torch.float32)
        self._hi = torch.tensor(m0.jnt_range[1:, 1], device=self.device, dtype=torch.float32)
        self._geo_t = torch.as_tensor(self.geo, device=self.device)
        # The arm re-solve: C MuJoCo one world at a time for a few CPU worlds (0.4 ms a world and
        # step), batched torch for more or on a GPU (10 ms for 1 to 16 worlds on one CPU thread,
        # 25 ms for 256); both solve the same problem (tests/robosaber/tracker/test_batched_ik.py).
        self._arm_ik: list[OnlineArmIK] | None = None
        self._arm_ik_batched: BatchedArmIK | None = None
        if self.cfg.arm_ik_iters > 0:
            if self.device.type == "cpu" and self.nworld < BATCHED_ARM_IK_MIN_WORLDS:
                self._arm_ik = [OnlineArmIK(g, c.arm_ik_iters, c.head_ik, self.sim, c.arm_ik_max_dev_rad,
                                            c.arm_ik_shoulder_y_max_rad) for g in geo_params]
                self._arm_ik_ctrl = torch.as_tensor(self._arm_ik[0].ctrl_index, device=self.device)
            else:
                self._arm_ik_batched = BatchedArmIK([build_model(g, self.sim) for g in geo_params], self.geo,
                                                    c.arm_ik_iters, c.head_ik, c.arm_ik_max_dev_rad, device=self.device,
                                                    shoulder_y_max_rad=c.arm_ik_shoulder_y_max_rad)
                self._arm_ik_ctrl = self._arm_ik_batched.ctrl_index  # on the env's device already
        else:
            self._arm_ik_ctrl = None
        self._balance = (BalanceFeedback(models, self.cfg.balance_gain, self.cfg.balance_lead_s,
                                         self.cfg.balance_max_rad, self.sim.control_hz, self.device,
                                         self.cfg.balance_deadband_m, self.cfg.balance_back_deadband_m,
                                         self.cfg.balance_back_gain, self.cfg.balance_heading_gain,
                                         self.cfg.balance_heading_deadband_rad, self.cfg.balance_heading_max_rad,
                                         self.cfg.balance_heading_full_frac, self.cfg.balance_heading_off_frac)
                         if self.cfg.balance_gain > 0 else None)
        self.gen = torch.Generator(device="cpu").manual_seed(seed)
        W = self.nworld
        z = lambda *s, dt=torch.float32: torch.zeros(*s, device=self.device, dtype=dt)  # noqa: E731
        self.motion_id = z(W, dt=torch.long)
        self.frame = z(W, dt=torch.long)  # frame index within the motion
        self.ep_steps = z(W, dt=torch.long)
        self.prev_action = z(W, ACT_DIM)
        self.falls, self.resets = z(W, dt=torch.long), z(W, dt=torch.long)
        self.finished = z(W, dt=torch.bool)
        self._prev_xpos, self._prev_xmat = z(W, 24, 3), z(W, 24, 3, 3)
        self._prev_spos, self._prev_smat = z(W, 3, 3), z(W, 3, 3, 3)
        all_w = torch.arange(W, device=self.device)
        if mode == "track":
            a = np.arange(W) % len(motions) if assignment is None else np.asarray(assignment)
            self.motion_id[:] = torch.as_tensor(a, device=self.device)
            self._reset_to(all_w, torch.zeros(W, dtype=torch.long, device=self.device))
        else:
            self._reset_random(all_w)

    # ----- indexing helpers
    def _flat(self, motion_id: torch.Tensor, frame: torch.Tensor) -> torch.Tensor:
        last = self.bank.lengths_t[motion_id] - 1
        return self.bank.starts_t[motion_id] + torch.minimum(frame, last)

    def _reset_to(self, worlds: torch.Tensor, frame: torch.Tensor) -> None:
        self.frame[worlds] = frame
        f = self._flat(self.motion_id[worlds], frame)
        g = self._geo_t[worlds]
        self.backend.set_state(worlds, self.bank.ref_qpos[g, f], reset_velocity(self.bank.ref_qvel[g, f]))
        self.ep_steps[worlds] = 0
        self.prev_action[worlds] = 0.0
        st = self.backend.state()
        self._prev_xpos[worlds] = st["xpos"][worlds].float()
        self._prev_xmat[worlds] = st["xmat"][worlds].float()
        self._prev_spos[worlds] = st["site_pos"][worlds].float()
        self._prev_smat[worlds] = st["site_mat"][worlds].float()
        if self._balance is not None:
            self._balance.reset(worlds, st["xpos"].float(), st["xmat"].float())

    def _reset_random(self, worlds: torch.Tensor) -> None:
        n = len(worlds)
        if n == 0:
            return
        mid = torch.randint(len(self.bank.lengths), (n,), generator=self.gen).to(self.device)
        self.motion_id[worlds] = mid
        span = (self.bank.lengths_t[mid] - 2).clamp(min=1).cpu()
        frame = (torch.rand(n, generator=self.gen) * span).long().to(self.device)
        self._reset_to(worlds, frame)

    # ----- observation and reward
    def _targets(self, frame: torch.Tensor):
        f = self._flat(self.motion_id, frame)
        b = self.bank
        return b.pos[f], b.mat[f], b.vel[f], b.ang[f], f

    def observe(self) -> torch.Tensor:
        """``(W, 430)`` observation for the current state and the targets of the next frame."""
        st = self.backend.state()
        xpos, xmat = st["xpos"].float(), st["xmat"].float()
        spos, smat = st["site_pos"].float(), st["site_mat"].float()
        hinv = _heading_inv(xmat[:, 0])
        root = xpos[:, 0]
        rel = torch.einsum("wij,wbj->wbi", hinv, xpos[:, 1:] - root[:, None])
        rot = _sixd(hinv[:, None] @ xmat).reshape(self.nworld, -1)
        lin = torch.einsum("wij,wbj->wbi", hinv, (xpos - self._prev_xpos) / self.dt)
        ang = torch.einsum("wij,wbj->wbi", hinv, _vee_small(xmat @ self._prev_xmat.transpose(-1, -2)) / self.dt)
        svel = (spos - self._prev_spos) / self.dt
        sang = _vee_small(smat @ self._prev_smat.transpose(-1, -2)) / self.dt
        tpos, tmat, tvel, tang, _ = self._targets(self.frame + 1)
        h = hinv[:, None]
        dpos = torch.einsum("wij,wbj->wbi", hinv, tpos - spos)
        drot = _sixd(h @ (tmat @ smat.transpose(-1, -2)) @ h.transpose(-1, -2))
        dvel = torch.einsum("wij,wbj->wbi", hinv, tvel - svel)
        dang = torch.einsum("wij,wbj->wbi", hinv, tang - sang)
        trel = torch.einsum("wij,wbj->wbi", hinv, tpos - root[:, None])
        trot = _sixd(h @ tmat)
        task = torch.cat([dpos, drot, dvel, dang, trel, trot], dim=-1).reshape(self.nworld, -1)
        obs = torch.cat([root[:, 2:3], rel.reshape(self.nworld, -1), rot,
                         lin.reshape(self.nworld, -1), ang.reshape(self.nworld, -1), task], dim=-1)
        return obs

    def tracking_errors(self) -> tuple[torch.Tensor, torch.Tensor]:
        """Position (m) and rotation (rad) errors ``(W, 3)`` of the tracked points at the current frame."""
        st = self.backend.state()
        tpos, tmat, _, _, _ = self._targets(self.frame)
        spos, smat = st["site_pos"].float(), st["site_mat"].float()
        return (tpos - spos).norm(dim=-1), _angle(tmat @ smat.transpose(-1, -2))

    def step(self, action: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor, dict]:
        """Apply ``action`` ``(W, 69)``; returns ``obs, reward, terminated, truncated, info``.

        ``info``: ``pos_err`` ``(W, 3)`` m and ``rot_err`` ``(W, 3)`` rad of the tracked points after
        the step (before any reset), ``fell`` ``(W,)``, ``active`` (worlds that were still playing),
        ``site_pos``/``site_mat`` (tracked points after the step), ``qpos``, reward terms, and in
        train mode ``terminal_obs`` (the observation before any reset)."""
        a = action.to(self.device, torch.float32).clamp(-1.0, 1.0)
        active = ~self.finished
        nxt = self.frame + 1
        f = self._flat(self.motion_id, nxt + self.cfg.ref_lead_frames)
        ref = self.bank.ref_qpos[self._geo_t, f, 7:].float()
        if self._arm_ik_ctrl is not None:
            ref = self._online_arm_targets(f, ref)
            if not self.cfg.arm_ik_residual:
                a = a.clone()
                a[:, self._arm_ik_ctrl] = 0.0
        ctrl = ref + self.cfg.action_scale * a
        st = self.backend.state()
        xpos0, xmat0 = st["xpos"].float(), st["xmat"].float()
        if self._balance is not None:
            # the heading the PD targets are for: the reference pelvis of the same (lead) frame
            ref_heading = (heading_of_quat(self.bank.ref_qpos[self._geo_t, f, 3:7].float())
                           if self._balance.heading_gain > 0 else None)
            ctrl = ctrl + self._balance.offsets(xpos0, xmat0, ref_heading)
        ctrl = torch.clamp(ctrl, self._lo, self._hi)
        prev = (xpos0.clone(), xmat0.clone(), st["site_pos"].float().clone(), st["site_mat"].float().clone())
        self.backend.step(ctrl)
        self._prev_xpos, self._prev_xmat, self._prev_spos, self._prev_smat = prev
        self.frame = torch.where(active, nxt, self.frame)
        self.ep_steps += 1
        st = self.backend.state()
        xpos, spos, smat = st["xpos"].float(), st["site_pos"].float(), st["site_mat"].float()
        tpos, tmat, tvel, tang, fl = self._targets(self.frame)
        dp = tpos - spos
        pos_err = dp.norm(dim=-1)
        dth = _angle(tmat @ smat.transpose(-1, -2))
        svel = (spos - self._prev_spos) / self.dt
        sang = _vee_small(smat @ self._prev_smat.transpose(-1, -2)) / self.dt
        c = self.cfg
        r_track = (0.5 * torch.exp(-100.0 * (pos_err ** 2).mean(-1)) + 0.3 * torch.exp(-10.0 * (dth ** 2).mean(-1))
                   + 0.1 * torch.exp(-0.1 * ((tvel - svel) ** 2).sum(-1).mean(-1))
                   + 0.1 * torch.exp(-0.1 * ((tang - sang) ** 2).sum(-1).mean(-1)))
        ref_x = self.bank.ref_xpos[self._geo_t, fl]
        r_prior = torch.exp(-10.0 * ((xpos - ref_x) ** 2).sum(-1).mean(-1))
        power = (st["actuator_force"].float() * st["qvel"][:, 6:].float()).abs().sum(-1)
        rate = ((a - self.prev_action) ** 2).sum(-1)
        reward = c.w_track * r_track + c.w_prior * r_prior - c.w_power * power - c.w_action_rate * rate
        self.prev_action = a
        fell = ((spos[:, 0, 2] < c.fall_head_frac * self._head_h)
                & (spos[:, 0, 2] < tpos[:, 0, 2] - c.fall_below_target_m))
        lost = (pos_err > self._term_dist).any(-1)
        terminated = (fell | lost) & active
        at_end = self.frame >= self.bank.lengths_t[self.motion_id] - 1
        truncated = (~terminated) & active & (at_end | (self.ep_steps >= c.max_episode_steps))
        info = {"pos_err": pos_err, "rot_err": dth, "fell": fell & active, "lost": lost & active,
                "active": active, "site_pos": spos.clone(), "site_mat": smat.clone(), "qpos": st["qpos"].clone(),
                "reward_track": r_track, "reward_prior": r_prior, "power": power}
        if self.mode == "train":  # for bootstrapping the value of truncated episodes
            info["terminal_obs"] = self.observe()
        self._after_step(terminated, truncated, fell & active, at_end & active)
        return self.observe(), reward, terminated, truncated, info

    def _online_arm_targets(self, f: torch.Tensor, ref: torch.Tensor) -> torch.Tensor:
        """``ref`` ``(W, 69)`` (rad, the reference hinges of flat frame ``f`` ``(W,)``, the lead
        frame) with the arm joints re-solved on each world's current simulated pose for the world
        targets (metres, z up) of that same frame; see :mod:`robosaber.tracker.online_ik`."""
        st = self.backend.state()
        if self._arm_ik_batched is not None:
            ik, dt = self._arm_ik_batched, self._arm_ik_batched.dtype
            out = ik.targets(st["qpos"].to(dt), self.bank.ref_qpos[self._geo_t, f].to(dt), self.bank.pos[f].to(dt),
                             self.bank.mat[f].to(dt), ref.to(dt), st["qvel"].to(dt), self.cfg.arm_ik_predict_s)
            return out.to(ref.dtype)
        q_sim = st["qpos"].detach().cpu().double().numpy()
        qvel = st["qvel"].detach().cpu().double().numpy()
        q_ref = self.bank.ref_qpos[self._geo_t, f].detach().cpu().double().numpy()
        pos = self.bank.pos[f].detach().cpu().double().numpy()
        rot = self.bank.mat[f].detach().cpu().double().numpy()
        out = arm_targets(self._arm_ik, self.geo, q_sim, q_ref, pos, rot, ref.detach().cpu().double().numpy(),
                          qvel, self.cfg.arm_ik_predict_s)
        return torch.as_tensor(out, device=self.device, dtype=torch.float32)

    def _after_step(self, terminated, truncated, fell, at_end) -> None:
        if self.mode == "train":
            done = torch.nonzero(terminated | truncated).flatten()
            self._reset_random(done)
            return
        self.finished |= at_end
        redo = torch.nonzero(terminated & ~at_end).flatten()
        if len(redo):
            self.resets[redo] += 1
            self.falls[redo] += fell[redo].long()
            self._reset_to(redo, self.frame[redo])
        self.ep_steps[self.ep_steps >= self.cfg.max_episode_steps] = 0

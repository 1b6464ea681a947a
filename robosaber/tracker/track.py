"""Public API: physically simulate a humanoid following 3p motions.

``track`` runs one world per motion in the tracking environment (``mode='track'``): the policy (or,
with ``policy=None``, the IK baseline) drives the body at the control rate; a world that falls, whose
head is more than ``reset_dist_m`` off its target, or whose saber grip is more than
``hand_reset_dist_m`` off, is reset to the retargeted pose of its current frame and counted. Outputs
are at the control rate (30 Hz by default) in the TorchSaber frame.

Why the sabers have their own, larger distance: a reset teleports the whole body, which is not
physics. A saber that trails a fast swing by 0.5-1 m comes back by itself within a few frames
(the arm servos pull it; the body is standing): tracked without saber resets under 1 m, the
scripted expert's King for a Day Expert+ play went from 10 resets to none (hands 0.056 -> 0.059 m),
and the As It Was, King for a Day and sample1 replays did not change. The cost: what a teleport
hid now costs notes (Bang! Expert+: a body turning on one foot lost 14 cuts instead of 5, 8 with
the heading feedback of :mod:`robosaber.tracker.balance`; see the tracker's model card). Such a
saber is still counted, as a *hand excursion* (``hand_excursions``), and its error is in the hand
errors.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import torch

from robosaber.errors import InputError
from robosaber.motion.types import Motion3p, matrix_to_quat
from robosaber.tracker.body import BodyParams, SimConfig
from robosaber.tracker.env import EnvConfig, TrackingEnv, with_balance, with_online_arm_ik
from robosaber.tracker.policy import ActorCritic, IKBaseline


@dataclass
class TrackResult:
    """Per input motion ``i`` (lists in input order), at the control rate ``fps``:

    ``qpos[i]`` ``(n_i, 76)`` simulated full-body state (MuJoCo layout, root quaternion w-first);
    ``motion[i]``: the simulated head and saber poses as a ``Motion3p`` (saber sites, so
    ``motion[i].blade(L)`` gives the simulated blades); ``target[i]``: the input resampled to
    ``fps``; ``pos_err[i]`` ``(n_i, 3)`` metres and ``rot_err[i]`` ``(n_i, 3)`` radians per tracked
    point (head, left, right); ``falls[i]``, ``resets[i]`` counts (every fall is also a reset);
    ``reset_frames[i]``: frames at which a reset happened, ``fall_frames[i]`` those of the falls
    among them; ``unstable[i]``: numerical failures of the physics (MuJoCo's bad-acceleration
    warnings, see :mod:`robosaber.tracker.backends`; 0 in a healthy run); ``hand_excursions[i]``:
    times a saber grip went more than the head's reset distance off its target and was left to the
    physics (no reset), ``excursion_frames[i]`` the frames each began."""

    qpos: list[np.ndarray]
    motion: list[Motion3p]
    target: list[Motion3p]
    pos_err: list[np.ndarray]
    rot_err: list[np.ndarray]
    falls: np.ndarray
    resets: np.ndarray
    reset_frames: list[np.ndarray]
    fps: float
    fall_frames: list[np.ndarray] | None = None
    unstable: np.ndarray | None = None
    hand_excursions: np.ndarray | None = None
    excursion_frames: list[np.ndarray] | None = None


#: Reset distance (m) of the head, and of the saber grips (see the module docstring).
RESET_DIST_M = 0.5
HAND_RESET_DIST_M = 1.0


def excursion_starts(pos_err: np.ndarray, dist_m: float, reset_frames: np.ndarray) -> np.ndarray:
    """Frames (of ``pos_err`` ``(n, 3)`` m, head / left / right) at which a saber grip went more than
    ``dist_m`` off its target without a reset at that frame: the start of each such excursion."""
    over = pos_err[:, 1:].max(axis=-1) > dist_m
    start = over & ~np.concatenate([[False], over[:-1]])
    start[np.asarray(reset_frames, dtype=int)] = False
    return np.nonzero(start)[0]


def _params_per_world(body_params, n: int) -> list[BodyParams]:
    if body_params is None:
        return [BodyParams()] * n
    if isinstance(body_params, BodyParams):
        return [body_params] * n
    ps = list(body_params)
    if len(ps) != n:
        raise InputError("track", f"body_params: need one per motion ({n}), got {len(ps)}")
    return ps


def _load_policy(policy, device):
    if policy is None:
        return IKBaseline()
    if isinstance(policy, (str, Path)):
        return ActorCritic.load(policy, device=device).eval()
    return policy.to(device)


def track(motions: list[Motion3p] | Motion3p | np.ndarray | torch.Tensor, body_params: BodyParams | list[BodyParams] | None = None,
          policy: ActorCritic | IKBaseline | str | Path | None = None, backend: str = "mujoco",
          device: str = "cpu", sim: SimConfig | None = None, reset_dist_m: float = RESET_DIST_M,
          env: EnvConfig | None = None, arm_ik: bool | None = None, balance: bool | dict | None = None,
          hand_reset_dist_m: float | None = HAND_RESET_DIST_M) -> TrackResult:
    """Simulate each motion (a ``Motion3p``, a list, or a ``(B, N, 27)`` pose27 batch at 60 fps)
    with its body (``body_params``: one for all or one per motion; worlds are
    grouped by geometry for mujoco_warp). ``policy``: an ``ActorCritic``, a path to ``policy.pt``,
    or ``None`` for the IK baseline. ``backend``: ``'mujoco'`` (CPU) or ``'mujoco_warp'``. ``env``:
    the environment settings (default: those saved with the policy, else ``EnvConfig()``); the
    reset distances and episode length are always ``reset_dist_m`` (the head; metres),
    ``hand_reset_dist_m`` (the saber grips; None: ``reset_dist_m``) and unbounded. ``arm_ik``: online
    arm IK on top of those settings (``True``: :func:`robosaber.tracker.env.with_online_arm_ik`, the
    default of ``robosaber track`` and of the playtest's physics agents; ``False``: off; ``None``: as
    those settings have it). ``balance``: the ankle/hip balance feedback likewise
    (:func:`robosaber.tracker.env.with_balance`; also their default): ``True`` at its default
    settings, a dict of them (what a physics agent's definition records), ``False`` off, ``None`` as
    the settings have it. The shipped policy was trained with both on and saves them so."""
    # A few worlds make tiny matmuls: torch's intra-op threads then only fight the physics threads
    # (measured 10x slower policy steps on 2 cores), so the CPU path runs torch single-threaded.
    from robosaber.run_support import torch_threads

    with torch_threads(1 if device == "cpu" else None):
        return _track(motions, body_params, policy, backend, device, sim, (reset_dist_m, hand_reset_dist_m), env,
                      arm_ik, balance)


def _as_motions(motions) -> list[Motion3p]:
    """Motion3p, a list of them, or a batch ``(B, N, 27)`` of 60 fps pose27 frames (array or tensor)."""
    if isinstance(motions, Motion3p):
        return [motions]
    if isinstance(motions, torch.Tensor):
        motions = motions.detach().cpu().numpy()
    if isinstance(motions, np.ndarray):
        if motions.ndim != 3 or motions.shape[-1] != 27:
            raise InputError("track", f"a motion batch must be (B, N, 27) pose27 frames, got {motions.shape}")
        return [Motion3p.from_pose27(x) for x in motions]
    return list(motions)


def _track(motions, body_params, policy, backend, device, sim, reset_dist, env_cfg=None, arm_ik=None,
           balance=None) -> TrackResult:
    ms = _as_motions(motions)
    if not ms:
        raise InputError("track", "no motions given")
    params = _params_per_world(body_params, len(ms))
    sim = sim or SimConfig()
    pol = _load_policy(policy, device)
    base = env_cfg or getattr(pol, "env_cfg", None) or EnvConfig()
    if arm_ik is not None:
        base = with_online_arm_ik(base) if arm_ik else replace(base, arm_ik_iters=0)
    if balance is not None:
        base = with_balance(base, None if balance is True else balance) if balance else replace(base, balance_gain=0.0)
    head_m, hands_m = reset_dist
    run_cfg = replace(base, term_dist_m=head_m, term_dist_hands_m=hands_m, max_episode_steps=10 ** 9)
    groups: dict = {}
    for i, p in enumerate(params):
        key = p.geometry_key() if backend == "mujoco_warp" else 0
        groups.setdefault(key, []).append(i)
    n = len(ms)
    out_q, out_m, out_t = [None] * n, [None] * n, [None] * n
    out_pe, out_re, out_rf, out_ff, out_xf = [None] * n, [None] * n, [None] * n, [None] * n, [None] * n
    falls, resets, unstable = np.zeros(n, dtype=int), np.zeros(n, dtype=int), np.zeros(n, dtype=int)
    for idx in groups.values():
        env = TrackingEnv([ms[i] for i in idx], len(idx), [params[i] for i in idx], backend=backend,
                          device=device, sim=sim, cfg=run_cfg,
                          mode="track", assignment=np.arange(len(idx)))
        lengths = env.bank.lengths
        L = int(lengths.max())
        W = len(idx)
        st = env.backend.state()
        q = np.zeros((L, W, st["qpos"].shape[1]))
        sp, sm = np.zeros((L, W, 3, 3)), np.zeros((L, W, 3, 3, 3))
        pe, re = np.zeros((L, W, 3)), np.zeros((L, W, 3))
        resets_at: list[list[int]] = [[] for _ in range(W)]
        falls_at: list[list[int]] = [[] for _ in range(W)]
        q[0], sp[0], sm[0] = st["qpos"].cpu().numpy(), st["site_pos"].cpu().numpy(), st["site_mat"].cpu().numpy()
        e_pos, e_rot = env.tracking_errors()
        pe[0], re[0] = e_pos.cpu().numpy(), e_rot.cpu().numpy()
        obs = env.observe()
        for k in range(1, L):
            before, fell_before = env.resets.clone(), env.falls.clone()
            obs, _, _, _, info = env.step(pol.act(obs))
            q[k] = info["qpos"].cpu().numpy()
            sp[k], sm[k] = info["site_pos"].cpu().numpy(), info["site_mat"].cpu().numpy()
            pe[k], re[k] = info["pos_err"].cpu().numpy(), info["rot_err"].cpu().numpy()
            for w in torch.nonzero(env.resets != before).flatten().tolist():
                resets_at[w].append(k)
            for w in torch.nonzero(env.falls != fell_before).flatten().tolist():
                falls_at[w].append(k)
            if bool(env.finished.all()):
                break
        for j, i in enumerate(idx):
            nf = int(lengths[j])
            out_q[i] = q[:nf, j]
            out_m[i] = Motion3p(pos=sp[:nf, j], quat=matrix_to_quat(sm[:nf, j]), t0=ms[i].t0, fps=sim.control_hz)
            out_t[i] = env.bank.motions[j]
            out_pe[i], out_re[i] = pe[:nf, j], re[:nf, j]
            out_rf[i] = np.array(resets_at[j], dtype=int)
            out_ff[i] = np.array(falls_at[j], dtype=int)
            out_xf[i] = excursion_starts(out_pe[i], head_m, out_rf[i])
            falls[i], resets[i] = int(env.falls[j]), int(env.resets[j])
        unstable[idx] = env.backend.unstable
        env.backend.close()
    return TrackResult(qpos=out_q, motion=out_m, target=out_t, pos_err=out_pe, rot_err=out_re,
                       falls=falls, resets=resets, reset_frames=out_rf, fps=sim.control_hz,
                       fall_frames=out_ff, unstable=unstable,
                       hand_excursions=np.array([len(x) for x in out_xf], dtype=int), excursion_frames=out_xf)

"""Wind-up, hit, follow-through and the motion between swings of one hand, as key poses.

TorchSaber frame, metres, seconds, angles in degrees unless a name ends in ``_rad``.

Each swing of a :class:`~robosaber.players.planner.HandPlan` becomes keys:

* a wind-up ``TAU_PRE_S`` before the first hit, at the angle ``-pre`` (TorchSaber angle in the cut
  plane), accelerating into the hit (angle ``-pre * (1 - f^p)`` at fraction ``f`` of the wind-up, ``p``
  the skill's ``swing_snap``), so the blade is fastest at the hit, and the hand travels ``reach`` along
  the cut direction with the same profile;
* the hits (blade through each element's aim point);
* a follow-through to ``+post`` ``TAU_POST_S`` after the last hit, easing out (``post * (1 - (1 - f)^p)``).

Between two swings of a hand (gap ``g``):

* ``g`` long: holds at the extremes, then a ready pose (blade up and forward) or, for the off hand or a
  long idle, a rest pose low at the side; the hand leaves it ``lookahead_s`` before the next hit;
* ``g`` short and the next cut roughly opposite (flow): the follow-through and the next wind-up are one
  key (the wind-up's angle), halfway in proportion;
* ``g`` short and not opposite (same direction twice): a reset through a via pose, with amplitudes cut
  so the blade's angular speed stays within the limit.

Phases shorter than 0.15 s use ``p = 2`` (close to a sinusoidal back-and-forth), full-length phases the
skill's snap, linearly in between. Amplitudes are capped by the time available: the peak angular speed of a phase of duration ``tau``
and amplitude ``A`` is ``p A / tau``, kept at most ``max_swing_rate_dps``; the peak hand speed of
the reach, at most half of ``max_hand_speed``. The hand follows the same profile (exponent at most
``HAND_SNAP_MAX``) from the wind-up pose through the hit to the follow-through pose; both extremes sit
``SWING_FORWARD_M`` behind the hit.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from robosaber.players.curves import pchip
from robosaber.players.planner import HandPlan, phi_for_theta, swing_rate
from robosaber.players.rot import align_signs, frame_from, matrix_to_quat, normalize, quat_angle, quat_mul, quat_z, slerp

TAU_PRE_S = 0.40
TAU_POST_S = 0.28
HOLD_S = 0.08
#: Wind-up fraction samples: keys at f = k / N_EASE, k = 0 .. N_EASE - 1 (f = 1 is the hit).
N_EASE = 8
#: Cut directions with a cosine below this are "opposite" (the flow continues).
FLOW_COS = -0.3
#: Rotation keys further apart than this (rad) get slerp keys in between.
MAX_KEY_ANGLE_RAD = np.deg2rad(40.0)
#: Ready pose: hand forward/side/down from the neutral head (m), blade direction (forward, side, up).
READY_OFFSET = (0.30, 0.26, -0.38)
READY_BLADE = (1.0, 0.25, 0.55)
#: Rest pose: hand low at the side (m from the neutral head), blade pointing down and forward.
REST_OFFSET = (0.08, 0.30, -0.80)
REST_BLADE = (0.45, 0.25, -0.85)
GO_REST_S = 0.5
#: The hand is this much further back (m) at the wind-up and follow-through extremes than at the hit
#: (the arm extends into the cut).
SWING_FORWARD_M = 0.05
#: Largest profile exponent of the hand's path (the blade uses the skill's snap).
HAND_SNAP_MAX = 3.0
LEAVE_REST_S = 0.45


@dataclass
class HandKeys:
    """Key poses of one hand: ``t`` (K,), ``pos`` (K, 3) and rotation keys ``rt`` (R,), ``rq`` (R, 4)."""

    t: np.ndarray
    pos: np.ndarray
    rt: np.ndarray
    rq: np.ndarray

    def sample(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Positions ``(N, 3)`` and unit quaternions ``(N, 4)`` at song times ``times`` (s)."""
        p = pchip(self.t, self.pos, times)
        q = pchip(self.rt, self.rq, times)
        return p, normalize(q)


def _pose_quat(blade: tuple[float, float, float], side: float) -> np.ndarray:
    b = np.array([blade[0], side * blade[1], blade[2]])
    return matrix_to_quat(frame_from(b[None], np.array([[0.0, 1.0, 0.0]])))[0]


@dataclass(frozen=True)
class HandStyle:
    """Per-hand, per-time amplitudes: callables of song time (s) returning arrays."""

    pre_deg: Callable[[np.ndarray], np.ndarray]
    post_deg: Callable[[np.ndarray], np.ndarray]
    reach_m: Callable[[np.ndarray], np.ndarray]
    max_rate_dps: float
    max_speed: float
    snap: float
    lookahead_s: float
    rest_after_s: float
    dominant: bool
    speed_accuracy: float = 0.0


class _KeyList:
    """Keys as rows: time, position, and a rotation spec (frame A, angle A, frame B, angle B, weight)."""

    def __init__(self) -> None:
        self.rows: list[tuple[float, float, float, float, int, float, int, float, float]] = []

    def add(self, t: float, p: np.ndarray, fa: int, aa: float, fb: int = -10, ab: float = 0.0, w: float = 0.0) -> None:
        self.rows.append((float(t), float(p[0]), float(p[1]), float(p[2]), fa, float(aa), fb, float(ab), float(w)))


def build_hand_keys(
    plan: HandPlan,
    style: HandStyle,
    torso_offset: Callable[[np.ndarray], np.ndarray],
    head_h: float,
    t_begin: float,
    t_finish: float,
) -> HandKeys:
    """Key poses for one hand from ``t_begin`` to ``t_finish`` (s); see the module doc for the rules."""
    side = 1.0 if plan.device == 1 else -1.0
    base = np.array([0.0, 0.0, head_h])
    ready_p = base + np.array([READY_OFFSET[0], side * READY_OFFSET[1], READY_OFFSET[2]])
    rest_p = base + np.array([REST_OFFSET[0], side * REST_OFFSET[1], REST_OFFSET[2]])
    # Frame table: the elements' hit frames, then the ready and rest poses.
    n_e = plan.e_t.shape[0]
    frames = np.concatenate([plan.e_quat.reshape(-1, 4), _pose_quat(READY_BLADE, side)[None], _pose_quat(REST_BLADE, side)[None]])
    signs = np.concatenate([plan.e_sign, [1.0, 1.0]])
    READY, REST = n_e, n_e + 1

    n_g = plan.n_swings
    keys = _KeyList()
    if n_g == 0:
        for t in (t_begin, max(t_finish, t_begin + 1.0)):
            keys.add(t, rest_p + torso_offset(np.array([t]))[0], REST, 0.0)
        return _finish(keys, frames, signs)

    t0, t1, d = plan.g_t0, plan.g_t1, plan.g_dir
    gap_next = np.append(t0[1:] - t1[:-1], np.inf)
    cos_next = np.append(np.sum(d[1:] * d[:-1], axis=1), -1.0)
    rate = style.max_rate_dps
    snap = style.snap
    # Faster runs get shorter swings (economy of motion), by half the speed-accuracy coefficient.
    shrink = 1.0 / (1.0 + 0.5 * style.speed_accuracy * swing_rate(t0))
    pre_t = style.pre_deg(t0) * shrink
    post_t = style.post_deg(t1) * shrink
    reach = style.reach_m(t0) * shrink

    # Transition after each swing and the phase durations it leaves.
    kind = np.where(gap_next >= TAU_PRE_S + TAU_POST_S, 0, np.where(cos_next < FLOW_COS, 1, 2))  # 0 sep, 1 merge, 2 reset
    tau_post = np.full(n_g, TAU_POST_S)
    tau_pre = np.full(n_g, TAU_PRE_S)  # of the next swing, indexed by this swing
    merge_ang = np.zeros(n_g)
    for g in range(n_g - 1):
        gp = gap_next[g]
        if kind[g] == 1:
            tau_post[g] = gp * TAU_POST_S / (TAU_POST_S + TAU_PRE_S)
            tau_pre[g] = gp - tau_post[g]
        elif kind[g] == 2:
            tau_post[g] = min(TAU_POST_S, 0.3 * gp)
            tau_pre[g] = min(TAU_PRE_S, 0.35 * gp)
    tau_pre_of = np.concatenate([[TAU_PRE_S], tau_pre[:-1]])  # wind-up duration of swing g
    # Short phases (fast flow) swing nearly sinusoidally: the snap falls to 2 below 0.15 s.
    p_pre = _phase_snap(snap, tau_pre_of, TAU_PRE_S)
    p_post = _phase_snap(snap, tau_post, TAU_POST_S)
    p_pre_next = np.append(p_pre[1:], snap)

    # Amplitude caps from the angular-speed limit.
    pre_a = np.minimum(pre_t, rate * tau_pre_of / p_pre)
    post_a = np.minimum(post_t, rate * tau_post / p_post)
    for g in range(n_g - 1):
        if kind[g] == 1:
            # One blade angle serves both: the next wind-up's target (the larger), within the limit.
            merge_ang[g] = min(max(pre_t[g + 1], post_t[g]), rate * tau_post[g] / p_post[g], rate * tau_pre[g] / p_pre_next[g])
            post_a[g] = merge_ang[g]
            pre_a[g + 1] = merge_ang[g]
        elif kind[g] == 2:
            free = gap_next[g] - tau_post[g] - tau_pre[g]
            need = (post_a[g] + pre_a[g + 1]) * 1.5 / max(free, 1e-3)
            if need > rate:
                s = rate / need
                post_a[g] *= s
                pre_a[g + 1] *= s
    pre_a = np.clip(pre_a, 0.0, 170.0)
    post_a = np.clip(post_a, 0.0, 170.0)
    reach_pre = np.minimum(reach, 0.5 * style.max_speed * tau_pre_of / np.minimum(p_pre, HAND_SNAP_MAX))
    reach_post = np.minimum(reach, 0.5 * style.max_speed * tau_post / np.minimum(p_post, HAND_SNAP_MAX))

    fe, le = plan.g_first, plan.g_last
    phi_pre = phi_for_theta(plan.e_b0[fe], plan.e_u[fe], d, -pre_a)  # negative
    phi_post = phi_for_theta(plan.e_b0[le], plan.e_u[le], d, post_a)  # positive
    phi_pre = np.minimum(phi_pre, 0.0)
    phi_post = np.maximum(phi_post, 0.0)
    anchor = plan.g_anchor

    back = np.array([SWING_FORWARD_M, 0.0, 0.0])

    def pre_pose(g: int) -> tuple[np.ndarray, int, float]:
        return anchor[g] - reach_pre[g] * d[g] - back, int(fe[g]), phi_pre[g] * signs[fe[g]]

    def post_pose(g: int) -> tuple[np.ndarray, int, float]:
        return anchor[g] + reach_post[g] * d[g] - back, int(le[g]), phi_post[g] * signs[le[g]]

    # Where each swing's wind-up starts and its follow-through ends (merged keys are shared), so the
    # eased hand path runs from one to the other without a jump at the merge.
    start_pos = np.array([pre_pose(g)[0] for g in range(n_g)])
    end_pos = np.array([post_pose(g)[0] for g in range(n_g)])
    for g in range(n_g - 1):
        if kind[g] == 1:
            mid = 0.5 * (end_pos[g] + start_pos[g + 1])
            end_pos[g] = mid
            start_pos[g + 1] = mid
    # The hand's path profile exponent (capped: the blade may snap harder than the arm).
    q_pre = np.minimum(p_pre, HAND_SNAP_MAX)
    q_post = np.minimum(p_post, HAND_SNAP_MAX)

    def idle(t_a: float, t_b: float, t_next_hit: float, long_idle_s: float) -> None:
        """Keys strictly inside (t_a, t_b): ready or rest, leaving ``lookahead`` before the next hit."""
        free = t_b - t_a
        if free < 0.3:
            return
        t_leave = min(t_b - 0.25, t_next_hit - style.lookahead_s)
        go_rest = free >= long_idle_s
        fid, p0 = (REST, rest_p) if go_rest else (READY, ready_p)
        t_in = t_a + (GO_REST_S if go_rest else min(0.3, 0.5 * free))
        t_leave = max(t_leave, t_in)
        if t_in >= t_b - 0.05:
            return
        keys.add(t_in, p0 + torso_offset(np.array([t_in]))[0], fid, 0.0)
        if t_leave - t_in > 0.1 and t_leave < t_b - 0.05:
            keys.add(t_leave, p0 + torso_offset(np.array([t_leave]))[0], fid, 0.0)

    # The off hand drops to the rest pose sooner than the dominant one.
    long_idle = style.rest_after_s * (4.0 if style.dominant else 1.0)

    # Start: rest, then the first wind-up.
    t_first_pre = t0[0] - tau_pre_of[0]
    t_start_rest = min(t_begin, t_first_pre - HOLD_S - 0.6)
    keys.add(t_start_rest, rest_p + torso_offset(np.array([t_start_rest]))[0], REST, 0.0)
    idle(t_start_rest, t_first_pre - HOLD_S, t0[0], 0.0)

    for g in range(n_g):
        # Wind-up side (the merged key of a flow transition was already added by the previous swing).
        prev_kind = kind[g - 1] if g > 0 else 0
        if prev_kind != 1:
            p, fa, aa = pre_pose(g)
            tp = t0[g] - tau_pre_of[g]
            if prev_kind == 0:
                gap_prev = gap_next[g - 1] if g > 0 else np.inf
                if gap_prev >= TAU_PRE_S + TAU_POST_S + 2 * HOLD_S:
                    keys.add(tp - HOLD_S, p, fa, aa)
            keys.add(tp, p, fa, aa)
        for k in range(1, N_EASE):
            f = k / N_EASE
            w = 1.0 - f ** p_pre[g]
            wp = 1.0 - f ** q_pre[g]
            tk = t0[g] - tau_pre_of[g] * (1.0 - f)
            keys.add(tk, anchor[g] + wp * (start_pos[g] - anchor[g]), int(fe[g]), phi_pre[g] * w * signs[fe[g]])
        # Hits.
        for e in range(fe[g], le[g] + 1):
            keys.add(plan.e_t[e], anchor[g], int(e), 0.0)
        # Follow-through.
        for k in range(1, N_EASE):
            f = k / N_EASE
            w = 1.0 - (1.0 - f) ** p_post[g]
            wp = 1.0 - (1.0 - f) ** q_post[g]
            tk = t1[g] + tau_post[g] * f
            keys.add(tk, anchor[g] + wp * (end_pos[g] - anchor[g]), int(le[g]), phi_post[g] * w * signs[le[g]])
        if g == n_g - 1:
            p, fa, aa = post_pose(g)
            tp = t1[g] + tau_post[g]
            keys.add(tp, p, fa, aa)
            keys.add(tp + HOLD_S, p, fa, aa)
            t_end = max(t_finish, tp + HOLD_S + GO_REST_S + 0.1)
            idle(tp + HOLD_S, t_end + 1.0, np.inf, 0.0)
            continue
        if kind[g] == 1:
            pa, fa, aa = post_pose(g)
            pb, fb, ab = pre_pose(g + 1)
            keys.add(t1[g] + tau_post[g], 0.5 * (pa + pb), fa, aa, fb, ab, 0.5)
        elif kind[g] == 2:
            pa, fa, aa = post_pose(g)
            pb, fb, ab = pre_pose(g + 1)
            ta = t1[g] + tau_post[g]
            tb = t0[g + 1] - tau_pre[g]
            keys.add(ta, pa, fa, aa)
            via = 0.5 * (pa + pb)
            via[0] -= 0.08
            keys.add(0.5 * (ta + tb), via, int(fe[g + 1]), 0.0)
        else:
            p, fa, aa = post_pose(g)
            tp = t1[g] + tau_post[g]
            keys.add(tp, p, fa, aa)
            t_b = t0[g + 1] - tau_pre[g]
            if gap_next[g] >= TAU_PRE_S + TAU_POST_S + 2 * HOLD_S:
                keys.add(tp + HOLD_S, p, fa, aa)
                idle(tp + HOLD_S, t_b - HOLD_S, t0[g + 1], long_idle)
    return _finish(keys, frames, signs)


def _phase_snap(snap: float, tau: np.ndarray, tau_full: float) -> np.ndarray:
    """Profile exponent per phase: ``snap`` for full-length phases, 2 (or ``snap`` if lower) below 0.15 s."""
    lo = min(2.0, snap)
    x = np.clip((tau - 0.15) / (tau_full - 0.15), 0.0, 1.0)
    return lo + (snap - lo) * x


def _finish(keys: _KeyList, frames: np.ndarray, signs: np.ndarray) -> HandKeys:
    """Resolve rotation specs, sort, drop coincident keys and densify large rotations."""
    a = np.array(keys.rows, dtype=np.float64)
    order = np.argsort(a[:, 0], kind="stable")
    a = a[order]
    keep = np.concatenate([[True], np.diff(a[:, 0]) > 1e-4])
    a = a[keep]
    t = a[:, 0]
    pos = a[:, 1:4]
    fa = a[:, 4].astype(np.int64)
    fb = a[:, 6].astype(np.int64)
    qa = quat_mul(frames[fa], quat_z(a[:, 5]))
    has_b = fb >= 0
    qb = quat_mul(frames[np.where(has_b, fb, 0)], quat_z(a[:, 7]))
    q = np.where(has_b[:, None], slerp(qa, qb, np.where(has_b, a[:, 8], 0.0)), qa)
    q = align_signs(q)
    ang = quat_angle(q[:-1], q[1:])
    n_ins = np.ceil(ang / MAX_KEY_ANGLE_RAD).astype(np.int64) - 1
    if np.any(n_ins > 0):
        rt, rq = [t[:1]], [q[:1]]
        for i in range(len(t) - 1):
            m = int(n_ins[i])
            if m > 0:
                w = np.arange(1, m + 1) / (m + 1)
                rt.append(t[i] + w * (t[i + 1] - t[i]))
                rq.append(slerp(np.repeat(q[i : i + 1], m, 0), np.repeat(q[i + 1 : i + 2], m, 0), w))
            rt.append(t[i + 1 : i + 2])
            rq.append(q[i + 1 : i + 2])
        rtt = np.concatenate(rt)
        rqq = align_signs(np.concatenate(rq))
    else:
        rtt, rqq = t, q
    return HandKeys(t=t, pos=pos, rt=rtt, rq=rqq)

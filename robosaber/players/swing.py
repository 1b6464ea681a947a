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

:func:`build_hand_keys` sizes the swings (``_swing_shape``: handovers, phase durations, amplitudes,
extremes) and then writes keys in time order: the lead-in, and per swing the wind-up, the hits,
the follow-through and the handover to the next swing (or the end).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from robosaber.players.curves import pchip
from robosaber.players.planner import HandPlan, phi_for_theta, swing_rate
from robosaber.players.rot import (
    align_signs,
    frame_from,
    matrix_to_quat,
    normalize,
    quat_angle,
    quat_mul,
    quat_z,
    slerp,
)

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
#: A gap (s) between two swings that fits a full follow-through and wind-up: they stay separate.
SEPARATE_GAP_S = TAU_PRE_S + TAU_POST_S
#: A separate gap (s) that also fits holds at both extremes.
HOLD_GAP_S = SEPARATE_GAP_S + 2 * HOLD_S

# How a swing hands over to the next one of the same hand (module doc: separate, flow merge, reset).
_SEPARATE, _MERGE, _RESET = 0, 1, 2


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


@dataclass(frozen=True)
class HandStyle:
    """How one hand swings.

    ``pre_deg`` / ``post_deg`` (deg, TorchSaber angle) and ``reach_m`` (m): target wind-up and
    follow-through amplitudes and hand travel, as callables of song time (s) returning arrays;
    ``max_rate_dps`` (deg/s) and ``max_speed`` (m/s): blade angular speed and hand speed limits;
    ``snap``: profile exponent of full-length phases; ``lookahead_s`` and ``rest_after_s`` (s): when
    the hand leaves an idle pose and when idling drops to rest; ``speed_accuracy`` (s): swings
    shrink by ``1 + speed_accuracy * swing_rate / 2``.
    """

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


#: A key pose: hand position (m), row of the frame table, rotation (rad) about that frame's local z.
_Pose = tuple[np.ndarray, int, float]


def _mirror(v: tuple[float, float, float], side: float) -> np.ndarray:
    """A vector given for the left hand (``+y`` left) for the hand on ``side`` (+1 left, -1 right)."""
    return np.array([v[0], side * v[1], v[2]])


def _pose_quat(blade: tuple[float, float, float], side: float) -> np.ndarray:
    """Unit quaternion of a still pose's blade frame, the blade along ``blade`` (given for the left hand)."""
    return matrix_to_quat(frame_from(_mirror(blade, side)[None], np.array([[0.0, 1.0, 0.0]])))[0]


@dataclass(frozen=True)
class _Poses:
    """The ready and rest poses of one hand and the frame table all keys refer to.

    ``frames`` ``(E + 2, 4)``: the elements' hit frames, then the ready (row ``ready``) and rest (row
    ``rest``) frames; ``signs``: the matching rotation signs. Positions in metres, TorchSaber frame.
    """

    ready_p: np.ndarray
    rest_p: np.ndarray
    frames: np.ndarray
    signs: np.ndarray
    ready: int
    rest: int


def _poses(plan: HandPlan, head_h: float) -> _Poses:
    """Ready and rest poses of ``plan``'s hand for a neutral head height ``head_h`` (m)."""
    side = 1.0 if plan.device == 1 else -1.0
    base = np.array([0.0, 0.0, head_h])
    n_e = plan.e_t.shape[0]
    return _Poses(
        ready_p=base + _mirror(READY_OFFSET, side),
        rest_p=base + _mirror(REST_OFFSET, side),
        frames=np.concatenate([plan.e_quat.reshape(-1, 4), _pose_quat(READY_BLADE, side)[None], _pose_quat(REST_BLADE, side)[None]]),
        signs=np.concatenate([plan.e_sign, [1.0, 1.0]]),
        ready=n_e,
        rest=n_e + 1,
    )


@dataclass
class _SwingShape:
    """Timing, amplitudes and extreme poses of one hand's ``G`` swings (m, s, rad; TorchSaber frame).

    * ``kind``: how swing ``g`` hands over to ``g + 1`` (``_SEPARATE`` for the last one);
      ``gap_next``: time (s) from its last hit to the next swing's first hit (inf for the last).
    * ``tau_pre`` / ``tau_post``: wind-up / follow-through durations (s).
    * ``p_pre`` / ``p_post``: the blade's profile exponents; ``q_pre`` / ``q_post``: the hand path's.
    * ``phi_pre`` (<= 0) / ``phi_post`` (>= 0): rotation (rad) about the swing axis at the wind-up /
      follow-through extreme, before the element's sign.
    * ``pre_p`` / ``post_p``: ``(G, 3)`` hand positions at the extremes; ``start_pos`` / ``end_pos``:
      where the eased hand path starts and ends (the same, except halfway at flow merges).
    """

    plan: HandPlan
    kind: np.ndarray
    gap_next: np.ndarray
    tau_pre: np.ndarray
    tau_post: np.ndarray
    p_pre: np.ndarray
    p_post: np.ndarray
    q_pre: np.ndarray
    q_post: np.ndarray
    phi_pre: np.ndarray
    phi_post: np.ndarray
    pre_p: np.ndarray
    post_p: np.ndarray
    start_pos: np.ndarray
    end_pos: np.ndarray

    def pre_start(self, g: int) -> float:
        """Time (s) the wind-up of swing ``g`` starts."""
        return self.plan.g_t0[g] - self.tau_pre[g]

    def post_end(self, g: int) -> float:
        """Time (s) the follow-through of swing ``g`` ends."""
        return self.plan.g_t1[g] + self.tau_post[g]

    def pre_pose(self, g: int) -> _Pose:
        """The wind-up extreme of swing ``g`` (on its first element's frame)."""
        fe = self.plan.g_first[g]
        return self.pre_p[g], int(fe), self.phi_pre[g] * self.plan.e_sign[fe]

    def post_pose(self, g: int) -> _Pose:
        """The follow-through extreme of swing ``g`` (on its last element's frame)."""
        le = self.plan.g_last[g]
        return self.post_p[g], int(le), self.phi_post[g] * self.plan.e_sign[le]


def _handovers(plan: HandPlan) -> tuple[np.ndarray, np.ndarray]:
    """Handover kind after each swing and the gap (s) to the next: separate if the gap fits a full
    follow-through and wind-up, else a flow merge if the next cut is roughly opposite, else a reset."""
    t0, t1, d = plan.g_t0, plan.g_t1, plan.g_dir
    gap_next = np.append(t0[1:] - t1[:-1], np.inf)
    cos_next = np.append(np.sum(d[1:] * d[:-1], axis=1), -1.0)
    kind = np.where(gap_next >= SEPARATE_GAP_S, _SEPARATE, np.where(cos_next < FLOW_COS, _MERGE, _RESET))
    return kind, gap_next


def _phase_durations(kind: np.ndarray, gap_next: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Wind-up and follow-through durations (s) of each swing.

    Full length around a separate gap; a flow merge splits the gap in proportion; a reset takes
    shortened fractions of it and leaves the rest for the via pose.
    """
    n_g = len(kind)
    tau_post = np.full(n_g, TAU_POST_S)
    # Set per handover, so the next swing's wind-up sits at the index of the swing before it.
    tau_pre_next = np.full(n_g, TAU_PRE_S)
    for g in range(n_g - 1):
        gp = gap_next[g]
        if kind[g] == _MERGE:
            tau_post[g] = gp * TAU_POST_S / (TAU_POST_S + TAU_PRE_S)
            tau_pre_next[g] = gp - tau_post[g]
        elif kind[g] == _RESET:
            tau_post[g] = min(TAU_POST_S, 0.3 * gp)
            tau_pre_next[g] = min(TAU_PRE_S, 0.35 * gp)
    return np.concatenate([[TAU_PRE_S], tau_pre_next[:-1]]), tau_post


def _amplitudes(
    plan: HandPlan,
    style: HandStyle,
    kind: np.ndarray,
    gap_next: np.ndarray,
    tau_pre: np.ndarray,
    tau_post: np.ndarray,
    p_pre: np.ndarray,
    p_post: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Wind-up and follow-through amplitudes (deg, TorchSaber angle, 0-170) and the hand's reach (m).

    The style's amplitudes, capped so the blade's peak angular speed ``p A / tau`` stays within
    ``max_rate_dps``; a flow merge uses one angle for both sides, and a reset scales both down
    until the move through the via pose fits the rate too.
    """
    t0, t1 = plan.g_t0, plan.g_t1
    rate = style.max_rate_dps
    # Faster runs get shorter swings (economy of motion), by half the speed-accuracy coefficient.
    shrink = 1.0 / (1.0 + 0.5 * style.speed_accuracy * swing_rate(t0))
    pre_t = style.pre_deg(t0) * shrink
    post_t = style.post_deg(t1) * shrink
    reach = style.reach_m(t0) * shrink
    pre_a = np.minimum(pre_t, rate * tau_pre / p_pre)
    post_a = np.minimum(post_t, rate * tau_post / p_post)
    for g in range(len(kind) - 1):
        if kind[g] == _MERGE:
            # One blade angle serves both: the next wind-up's target (the larger), within the limit.
            ang = min(max(pre_t[g + 1], post_t[g]), rate * tau_post[g] / p_post[g], rate * tau_pre[g + 1] / p_pre[g + 1])
            post_a[g] = ang
            pre_a[g + 1] = ang
        elif kind[g] == _RESET:
            free = gap_next[g] - tau_post[g] - tau_pre[g + 1]
            need = (post_a[g] + pre_a[g + 1]) * 1.5 / max(free, 1e-3)
            if need > rate:
                s = rate / need
                post_a[g] *= s
                pre_a[g + 1] *= s
    return np.clip(pre_a, 0.0, 170.0), np.clip(post_a, 0.0, 170.0), reach


def _eased_path_ends(kind: np.ndarray, pre_p: np.ndarray, post_p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Start and end ``(G, 3)`` (m) of each swing's eased hand path: its extremes, except that a flow
    merge's shared key sits halfway, so the path runs through it without a jump."""
    start_pos = pre_p.copy()
    end_pos = post_p.copy()
    for g in range(len(kind) - 1):
        if kind[g] == _MERGE:
            mid = 0.5 * (end_pos[g] + start_pos[g + 1])
            end_pos[g] = mid
            start_pos[g + 1] = mid
    return start_pos, end_pos


def _swing_shape(plan: HandPlan, style: HandStyle) -> _SwingShape:
    """Timing, amplitudes and extreme poses of every swing of ``plan`` (at least one)."""
    kind, gap_next = _handovers(plan)
    tau_pre, tau_post = _phase_durations(kind, gap_next)
    # Short phases (fast flow) swing nearly sinusoidally: the snap falls to 2 below 0.15 s.
    p_pre = _phase_snap(style.snap, tau_pre, TAU_PRE_S)
    p_post = _phase_snap(style.snap, tau_post, TAU_POST_S)
    # The hand's path profile exponent (capped: the blade may snap harder than the arm).
    q_pre = np.minimum(p_pre, HAND_SNAP_MAX)
    q_post = np.minimum(p_post, HAND_SNAP_MAX)
    pre_a, post_a, reach = _amplitudes(plan, style, kind, gap_next, tau_pre, tau_post, p_pre, p_post)
    # The reach's peak hand speed stays within half the hand speed limit.
    reach_pre = np.minimum(reach, 0.5 * style.max_speed * tau_pre / q_pre)
    reach_post = np.minimum(reach, 0.5 * style.max_speed * tau_post / q_post)
    fe, le, d = plan.g_first, plan.g_last, plan.g_dir
    phi_pre = np.minimum(phi_for_theta(plan.e_b0[fe], plan.e_u[fe], d, -pre_a), 0.0)
    phi_post = np.maximum(phi_for_theta(plan.e_b0[le], plan.e_u[le], d, post_a), 0.0)
    back = np.array([SWING_FORWARD_M, 0.0, 0.0])
    pre_p = plan.g_anchor - reach_pre[:, None] * d - back
    post_p = plan.g_anchor + reach_post[:, None] * d - back
    start_pos, end_pos = _eased_path_ends(kind, pre_p, post_p)
    return _SwingShape(
        plan, kind, gap_next, tau_pre, tau_post, p_pre, p_post, q_pre, q_post, phi_pre, phi_post, pre_p, post_p, start_pos, end_pos
    )


class _KeyWriter:
    """Adds one hand's keys. Order matters: of keys closer than 0.1 ms, :func:`_finish` keeps the first."""

    def __init__(self, poses: _Poses, torso_offset: Callable[[np.ndarray], np.ndarray], lookahead_s: float) -> None:
        self.keys = _KeyList()
        self.poses = poses
        self.torso_offset = torso_offset
        self.lookahead_s = lookahead_s

    def pose(self, t: float, pose: _Pose) -> None:
        p, frame, angle = pose
        self.keys.add(t, p, frame, angle)

    def still(self, t: float, rest: bool) -> None:
        """The rest (or ready) pose at time ``t`` (s), carried along with the upper body."""
        p0, fid = (self.poses.rest_p, self.poses.rest) if rest else (self.poses.ready_p, self.poses.ready)
        self.keys.add(t, p0 + self.torso_offset(np.array([t]))[0], fid, 0.0)

    def eased(self, t: list[float], x: list[float], p: float, q: float, anchor: np.ndarray, extreme: np.ndarray, pose: _Pose) -> None:
        """Keys at times ``t`` (s) between an extreme and the hit (``anchor``, m; angle 0).

        ``x`` is 0 at the extreme and 1 at the hit; the angle is ``(1 - x^p)`` of the ``pose``'s and the
        hand ``(1 - x^q)`` of the way from ``anchor`` to ``extreme``.
        """
        _, frame, angle = pose
        for tk, xk in zip(t, x):
            w = 1.0 - xk**p
            wp = 1.0 - xk**q
            self.keys.add(tk, anchor + wp * (extreme - anchor), frame, angle * w)

    def idle(self, t_a: float, t_b: float, t_next_hit: float, long_idle_s: float) -> None:
        """Keys strictly inside (t_a, t_b): ready or rest, leaving ``lookahead`` before the next hit."""
        free = t_b - t_a
        if free < 0.3:
            return
        t_leave = min(t_b - 0.25, t_next_hit - self.lookahead_s)
        go_rest = free >= long_idle_s
        t_in = t_a + (GO_REST_S if go_rest else min(0.3, 0.5 * free))
        t_leave = max(t_leave, t_in)
        if t_in >= t_b - 0.05:
            return
        self.still(t_in, go_rest)
        if t_leave - t_in > 0.1 and t_leave < t_b - 0.05:
            self.still(t_leave, go_rest)

    def finish(self) -> HandKeys:
        return _finish(self.keys, self.poses.frames, self.poses.signs)


#: Wind-up and follow-through fractions of the eased keys (f = 1 is the hit for the wind-up, 0 for
#: the follow-through).
_EASE_F = [k / N_EASE for k in range(1, N_EASE)]


def _lead_in_keys(w: _KeyWriter, s: _SwingShape, t_begin: float) -> None:
    """Rest from ``t_begin`` (s; earlier if the first wind-up comes sooner), then idle until it."""
    t_first_pre = s.pre_start(0)
    t_start_rest = min(t_begin, t_first_pre - HOLD_S - 0.6)
    w.still(t_start_rest, rest=True)
    w.idle(t_start_rest, t_first_pre - HOLD_S, s.plan.g_t0[0], 0.0)


def _wind_up_keys(w: _KeyWriter, s: _SwingShape, g: int) -> None:
    """The wind-up extreme (held after a separate gap; a flow merge has placed it already), then the
    approach, accelerating into the first hit."""
    prev_kind = s.kind[g - 1] if g > 0 else _SEPARATE
    if prev_kind != _MERGE:
        tp = s.pre_start(g)
        if prev_kind == _SEPARATE:
            gap_prev = s.gap_next[g - 1] if g > 0 else np.inf
            if gap_prev >= HOLD_GAP_S:
                w.pose(tp - HOLD_S, s.pre_pose(g))
        w.pose(tp, s.pre_pose(g))
    t0, tau = s.plan.g_t0[g], s.tau_pre[g]
    t = [t0 - tau * (1.0 - f) for f in _EASE_F]
    w.eased(t, _EASE_F, s.p_pre[g], s.q_pre[g], s.plan.g_anchor[g], s.start_pos[g], s.pre_pose(g))


def _hit_keys(w: _KeyWriter, s: _SwingShape, g: int) -> None:
    """The blade through each element's aim point at its hit time, the hand at the swing's anchor."""
    plan = s.plan
    for e in range(plan.g_first[g], plan.g_last[g] + 1):
        w.keys.add(plan.e_t[e], plan.g_anchor[g], int(e), 0.0)


def _follow_through_keys(w: _KeyWriter, s: _SwingShape, g: int) -> None:
    """The follow-through out of the last hit, easing out towards the extreme (placed by the handover)."""
    t1, tau = s.plan.g_t1[g], s.tau_post[g]
    t = [t1 + tau * f for f in _EASE_F]
    w.eased(t, [1.0 - f for f in _EASE_F], s.p_post[g], s.q_post[g], s.plan.g_anchor[g], s.end_pos[g], s.post_pose(g))


def _last_swing_end_keys(w: _KeyWriter, s: _SwingShape, g: int, t_finish: float) -> None:
    """Hold the last follow-through extreme, then idle to past ``t_finish`` (s)."""
    tp = s.post_end(g)
    w.pose(tp, s.post_pose(g))
    w.pose(tp + HOLD_S, s.post_pose(g))
    t_end = max(t_finish, tp + HOLD_S + GO_REST_S + 0.1)
    w.idle(tp + HOLD_S, t_end + 1.0, np.inf, 0.0)


def _handover_keys(w: _KeyWriter, s: _SwingShape, g: int, long_idle_s: float) -> None:
    """Keys between swing ``g``'s follow-through and swing ``g + 1``'s wind-up."""
    ta = s.post_end(g)
    if s.kind[g] == _MERGE:
        # The flow reverses here: one key ends this follow-through and starts the next wind-up, its
        # rotation halfway between, so the blade does not stop.
        _, fa, aa = s.post_pose(g)
        _, fb, ab = s.pre_pose(g + 1)
        w.keys.add(ta, s.end_pos[g], fa, aa, fb, ab, 0.5)
    elif s.kind[g] == _RESET:
        w.pose(ta, s.post_pose(g))
        tb = s.pre_start(g + 1)
        # Same direction twice: the blade has to get back to the wind-up side without cutting, so the
        # hand passes a via pose nearer the body with the blade neutral.
        via = 0.5 * (s.post_p[g] + s.pre_p[g + 1])
        via[0] -= 0.08
        w.keys.add(0.5 * (ta + tb), via, int(s.plan.g_first[g + 1]), 0.0)
    else:
        w.pose(ta, s.post_pose(g))
        if s.gap_next[g] >= HOLD_GAP_S:
            w.pose(ta + HOLD_S, s.post_pose(g))
            w.idle(ta + HOLD_S, s.pre_start(g + 1) - HOLD_S, s.plan.g_t0[g + 1], long_idle_s)


def build_hand_keys(
    plan: HandPlan,
    style: HandStyle,
    torso_offset: Callable[[np.ndarray], np.ndarray],
    head_h: float,
    t_begin: float,
    t_finish: float,
) -> HandKeys:
    """Key poses for one hand from ``t_begin`` to ``t_finish`` (s); see the module doc for the rules.

    ``torso_offset(t)`` gives ``(N, 3)`` upper-body displacements (m) that the ready and rest poses
    follow; ``head_h`` is the neutral head height (m).
    """
    w = _KeyWriter(_poses(plan, head_h), torso_offset, style.lookahead_s)
    if plan.n_swings == 0:
        for t in (t_begin, max(t_finish, t_begin + 1.0)):
            w.still(t, rest=True)
        return w.finish()
    s = _swing_shape(plan, style)
    # The off hand drops to the rest pose sooner than the dominant one.
    long_idle_s = style.rest_after_s * (4.0 if style.dominant else 1.0)
    _lead_in_keys(w, s, t_begin)
    for g in range(plan.n_swings):
        _wind_up_keys(w, s, g)
        _hit_keys(w, s, g)
        _follow_through_keys(w, s, g)
        if g == plan.n_swings - 1:
            _last_swing_end_keys(w, s, g, t_finish)
        else:
            _handover_keys(w, s, g, long_idle_s)
    return w.finish()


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

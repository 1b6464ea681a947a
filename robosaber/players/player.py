"""Public API: a scripted player that plays any normalised map.

``play(difficulty, skill, seed)`` returns a :class:`~robosaber.motion.types.Motion3p` (head, left,
right; TorchSaber frame +x forward, +y left, +z up; metres; blade along each controller's local +x)
sampled at ``fps`` from ``t_start`` to ``t_end`` (song seconds).

Pipeline (one pass, vectorised per hand):

0. the map is read (:mod:`~robosaber.players.reading`): notes the player cannot read in time are
   misread (swung at in the wrong place, :data:`~robosaber.players.planner.LOST_SHIFT_M` off the note
   across its cut direction, at the latest moment), the others are swung at late by their reading delay;
1. walls and bombs -> head lean/duck offsets (:mod:`~robosaber.players.head`); the upper body follows;
2. per hand: notes of its colour -> swings with hit targets (:mod:`~robosaber.players.planner`);
3. swings -> key poses with wind-up, follow-through, flow merges, resets, ready and rest poses
   (:mod:`~robosaber.players.swing`), interpolated with PCHIP at the frame times;
4. sabers pushed clear of bombs and of the other colour's notes (:mod:`~robosaber.players.avoid`), then speed/acceleration and
   angular-speed limited (:mod:`~robosaber.players.limits`).

Randomness (timing, aim, head sway) comes from ``numpy.random.SeedSequence(seed)`` split into one
stream per device, so a fixed seed gives bit-identical motion and the two hands are independent.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from robosaber.errors import InputError
from robosaber.game.objects import Difficulty, lane_positions, layer_positions
from robosaber.motion.types import Motion3p
from robosaber.players import geometry as geo
from robosaber.players.avoid import bomb_pushes, head_obstacles
from robosaber.players.head import HeadPlan, head_motion, plan_head_offsets
from robosaber.players.limits import HEAD_MAX_ACCEL, HEAD_MAX_SPEED, limit_rotation, limit_track
from robosaber.players.planner import HandPlan, plan_hand, pull_within, shoulder
from robosaber.players.reading import Reading, read_map
from robosaber.players.rot import rotate
from robosaber.players.skill import Skill
from robosaber.players.swing import HandStyle, build_hand_keys

#: Seconds of motion kept before the first and after the last object when no range is given.
LEAD_IN_S = 2.0
LEAD_OUT_S = 2.0
BOMB_PASSES = 3
#: Other-colour notes within this time (s) of one of the hand's own hits are not avoided.
OWN_HIT_GUARD_S = 0.12
#: Version of the motion :func:`play` makes from a map and a skill; scripted agents carry it in their
#: definition (``robosaber.population.variants``), so a changed player is a new agent whose old results
#: an incremental run does not reuse. 2: grips kept within ``MAX_REACH_FRAC`` of the shoulders.
PLAYER_VERSION = 2
#: The grip stays within this fraction of the neutral head height (m per m) of its shoulder (the
#: planner's neutral shoulder moved with the torso's lean and duck). The planner keeps each swing's
#: anchor within ``ARM_REACH_FRAC`` of it, but the swing's own travel, a bomb's push or a misread
#: note's shifted aim still took the hand up to 1.2 m from the head: 2-4 % of the frames of an
#: Expert+ play were out of a human arm's reach (0.42 x head height from the shoulder to the grip,
#: a little more with the chest's twist), where the tracker's IK reference was left 0.4-0.7 m off.
MAX_REACH_FRAC = 0.44


@dataclass
class Performance:
    """A planned play: the motion plus what the planner decided (for checks and debugging).

    ``hands[0]`` is the left hand (colour 0), ``hands[1]`` the right hand (colour 1).
    """

    motion: Motion3p
    hands: tuple[HandPlan, HandPlan]
    head: HeadPlan
    njs: float
    height_m: float
    reading: Reading | None = None


def _object_span(difficulty: Difficulty) -> tuple[float, float]:
    ts = [np.asarray(difficulty.notes.time_s), np.asarray(difficulty.bombs.time_s)]
    w = difficulty.walls
    if len(w):
        ts.append(np.asarray(w.time_s))
        ts.append(np.asarray(w.time_s) + np.maximum(np.asarray(w.duration_s), 0.0))
    allt = np.concatenate([t.ravel() for t in ts]) if ts else np.zeros(0)
    if allt.size == 0:
        return 0.0, 0.0
    if not np.all(np.isfinite(allt)):
        raise InputError(difficulty.filename or "difficulty", "object times must be finite")
    return float(allt.min()), float(allt.max())


def plan_play(
    difficulty: Difficulty,
    skill: Skill,
    seed: int,
    *,
    fps: float = 60.0,
    t_start: float | None = None,
    t_end: float | None = None,
) -> Performance:
    """Plan and sample a play; see :func:`play`."""
    if not fps > 0:
        raise InputError("play", f"fps must be > 0, got {fps}")
    first, last = _object_span(difficulty)
    d0 = min(0.0, first - LEAD_IN_S)
    d1 = last + LEAD_OUT_S
    t0 = d0 if t_start is None else float(t_start)
    t1 = d1 if t_end is None else float(t_end)
    if not (np.isfinite(t0) and np.isfinite(t1) and t1 > t0):
        raise InputError("play", f"t_end ({t1}) must be after t_start ({t0})")
    # Plan and filter on a grid covering the whole map with the phase of t0, then crop, so that any
    # range is an exact crop of the full play.
    k0 = int(np.ceil((t0 - d0) * fps - 1e-9)) if d0 < t0 else 0
    k1 = int(np.floor((max(t1, d1) - t0) * fps + 1e-9))
    times_full = t0 + np.arange(-k0, k1 + 1, dtype=np.float64) / fps
    n_keep = int(np.floor((t1 - t0) * fps + 1e-9)) + 1
    times = times_full
    n = times.shape[0]
    ss = np.random.SeedSequence(int(seed))
    rng_head, rng_left, rng_right = (np.random.default_rng(s) for s in ss.spawn(3))
    height = float(skill.height_m)
    head_h = geo.head_height(height)
    neutral = np.array([0.0, 0.0, head_h])
    njs = geo.effective_njs(difficulty)

    head_plan = plan_head_offsets(head_obstacles(difficulty, height, njs), neutral, fps)
    torso = head_plan.offset

    def wear(t: np.ndarray) -> np.ndarray:
        """Minutes of song played (fatigue clock)."""
        return np.maximum(np.asarray(t, dtype=np.float64), 0.0) / 60.0

    bombs = difficulty.bombs
    bomb_t = np.asarray(bombs.time_s, dtype=np.float64)
    bomb_yz = np.column_stack([geo.lane_y(lane_positions(bombs)), geo.layer_z(layer_positions(bombs), height)]) if len(bombs) else np.zeros((0, 2))

    reading = read_map(difficulty, lookahead_s=skill.lookahead_s, read_time_s=skill.read_time_s,
                       reaction_s=skill.reaction_s, late_limit_s=skill.late_limit_s, fatigue_per_min=skill.fatigue_per_min)
    late = np.where(reading.dropped, skill.late_limit_s, reading.late_s)

    pos = np.empty((n, 3, 3))
    quat = np.empty((n, 3, 4))
    plans = []
    for colour, rng in ((0, rng_left), (1, rng_right)):
        device = 1 + colour
        dominant = device == skill.dominant
        noise_mul = 1.0 if dominant else skill.off_hand_noise
        amp_mul = 1.0 / np.sqrt(noise_mul)
        f = skill.fatigue_per_min

        def amp(t: np.ndarray, amp_mul: float = amp_mul, f: float = f) -> np.ndarray:
            return amp_mul * np.maximum(0.5, 1.0 - f * wear(t))

        def noise(t: np.ndarray, noise_mul: float = noise_mul, f: float = f) -> np.ndarray:
            return noise_mul * (1.0 + f * wear(t))

        plan = plan_hand(
            difficulty.notes,
            colour,
            height,
            rng,
            timing_noise_s=lambda t, noise=noise: skill.timing_noise_s * noise(t),
            timing_bias_s=skill.timing_bias_s,
            aim_noise_m=lambda t, noise=noise: skill.aim_noise_m * noise(t),
            torso_offset=torso,
            max_hand_speed=skill.max_hand_speed,
            chains=difficulty.chains,
            speed_accuracy=skill.speed_accuracy,
            late_s=late,
            lost=reading.dropped,
        )
        style = HandStyle(
            pre_deg=lambda t, amp=amp: skill.pre_swing_deg * amp(t),
            post_deg=lambda t, amp=amp: skill.post_swing_deg * amp(t),
            reach_m=lambda t, amp=amp: skill.swing_reach_m * amp(t),
            max_rate_dps=skill.max_swing_rate_dps,
            max_speed=skill.max_hand_speed,
            snap=skill.swing_snap,
            lookahead_s=skill.lookahead_s,
            rest_after_s=skill.rest_after_s,
            dominant=dominant,
            speed_accuracy=skill.speed_accuracy,
        )
        keys = build_hand_keys(plan, style, torso, head_h, times[0], times[-1])
        p, q = keys.sample(times)
        blade = rotate(q, np.array([1.0, 0.0, 0.0]))
        # The other colour's notes are obstacles too (a touch is a bad cut), unless this hand is
        # cutting at about the same time (then both hands are busy on their own side).
        other = np.nonzero(difficulty.notes.colour != colour)[0]
        if other.size and plan.e_t.size:
            gap = np.abs(difficulty.notes.time_s[other][:, None] - plan.e_t[None, :]).min(axis=1)
            other = other[gap > OWN_HIT_GUARD_S]
        obs_t = np.concatenate([bomb_t, difficulty.notes.time_s[other]])
        obs_yz = np.concatenate(
            [bomb_yz, np.column_stack([geo.lane_y(lane_positions(difficulty.notes)[other]), geo.layer_z(layer_positions(difficulty.notes)[other], height)])]
        )
        for _ in range(BOMB_PASSES):
            push = bomb_pushes(p, blade, times, obs_t, obs_yz, njs)
            if not np.any(push):
                break
            p = p + push
        p = pull_within(p, shoulder(device, head_h)[None, :] + torso(times), MAX_REACH_FRAC * head_h)
        p = limit_track(p, fps, skill.max_hand_speed, skill.max_hand_accel)
        q = limit_rotation(q, fps, skill.max_swing_rate_dps)
        pos[:, device] = p
        quat[:, device] = q
        plans.append(plan)

    hp, hq = head_motion(head_plan, neutral, times, difficulty.bpm, rng_head)
    pos[:, 0] = limit_track(hp, fps, HEAD_MAX_SPEED, HEAD_MAX_ACCEL)
    quat[:, 0] = hq
    motion = Motion3p(pos=pos[k0 : k0 + n_keep], quat=quat[k0 : k0 + n_keep], t0=t0, fps=fps)
    return Performance(motion=motion, hands=(plans[0], plans[1]), head=head_plan, njs=njs, height_m=height, reading=reading)


def play(
    difficulty: Difficulty,
    skill: Skill,
    seed: int,
    *,
    fps: float = 60.0,
    t_start: float | None = None,
    t_end: float | None = None,
) -> Motion3p:
    """3p motion of a scripted player with ``skill`` playing ``difficulty``.

    ``t_start`` / ``t_end`` (song seconds) default to 2 s before the first and after the last object
    (and never later than 0 for the start). Frames are at ``t_start + k / fps``. The whole map is
    always planned and filtered, so a sub-range is an exact crop of the full play on the same frame
    grid with the same seed.
    """
    return plan_play(difficulty, skill, seed, fps=fps, t_start=t_start, t_end=t_end).motion

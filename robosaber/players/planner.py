"""Per-hand swing targets: which notes one cut takes, its direction, where the hand and blade are at the hit.

TorchSaber frame (+x forward, +y left, +z up), metres, seconds. A *swing* is one cut of one saber; it
may take several *elements* (notes hit at distinct times): a stack (notes at the same time, merged into
one element aimed at their centre), a slider (same-direction notes a few frames apart) or a chain (head
plus links), all swept by one motion.

At an element's hit time the hand is at the swing's *anchor* and the blade points from the anchor to
the (noisy) aim point, so the blade passes through the note centre at the hit. The blade's frame has
its local z along the swing axis (``blade x cut direction``, sign chosen so the wrist roll stays within
90 degrees between cut directions), and the cut is a rotation about that axis.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from robosaber.game.objects import Chain, NoteKind, Notes, lane_positions, layer_positions
from robosaber.players import geometry as geo
from robosaber.players.rot import frame_from, matrix_to_quat, normalize

#: Notes of one saber closer than this (s) are one element (a stack) aimed at their centre.
STACK_DT_S = 0.02
#: Same-direction notes of one saber closer than this (s) are swept by one swing (sliders, chains).
SLIDER_DT_S = 0.1
#: Least time (s) kept between consecutive swings of one hand after timing noise.
MIN_SWING_GAP_S = 0.05
#: Hand position at the hit, forward of the head (m).
HAND_FORWARD_M = 0.35
#: Shoulder offsets from the neutral head: lateral (m, toward the hand's side) and down (m).
SHOULDER_SIDE_M = 0.18
SHOULDER_DROP_M = 0.22
#: Fraction of the shoulder-to-note offset the hand covers along / across the cut direction.
REACH_ALONG = 0.8
REACH_ACROSS = 0.9
#: The note sits at most this far along the blade from the hilt (m) when time allows; fast runs may
#: leave the hand further back, up to the blade's reach.
MAX_NOTE_ON_BLADE_M = 0.8
MAX_NOTE_REACH_M = 0.8
#: Hand anchors stay within this fraction of the neutral head height (m per m) of the shoulder: a
#: human arm reaches about 0.42 x head height from the shoulder to the grip (the tracker's SMPL-like
#: body: 0.635 m at 1.5044 m), less the swing's own travel; beyond it the blade does the reaching.
ARM_REACH_FRAC = 0.40
#: Fraction of the hand speed limit the hand may use to travel between the anchors of two swings.
TRAVEL_SPEED_FRACTION = 0.5
#: Reference palm normal that fixes the sign of the swing axis (see module doc).
_Z_REF = normalize(np.array([0.0, 1.0, 0.5]))
#: A misread note (:mod:`robosaber.players.reading`) is swung at this far (m) from its centre, across
#: its cut direction: the hand goes to the wrong cell.
LOST_SHIFT_M = 0.5
#: A previous cut within this time (s) sets a dot's direction by flow.
FLOW_MEMORY_S = 1.2


@dataclass
class HandPlan:
    """Swings of one hand. ``G`` swings, ``E`` elements; element arrays are in time order.

    * ``device``: 1 left or 2 right (motion device order); ``colour`` 0 or 1.
    * ``g_t0`` / ``g_t1``: hit time (s, noise included) of the first / last element of each swing.
    * ``g_dir``: ``(G, 3)`` unit cut direction (x = 0); ``g_is_dot``: every note of the swing is a dot.
    * ``g_anchor``: ``(G, 3)`` hand position at the hits (m).
    * ``g_first`` / ``g_last``: element index of the first / last element.
    * ``e_group``, ``e_t`` (s), ``e_note`` ``(E, 3)`` true note centre, ``e_aim`` ``(E, 3)`` aim point.
    * ``e_quat``: ``(E, 4)`` blade frame at the hit; ``e_sign``: +-1, a rotation of ``sign * phi`` about
      local z moves the blade by ``phi`` along the cut direction; ``e_b0``/``e_u``: blade direction and
      in-plane swing direction at the hit (for the angle mapping of :func:`phi_for_theta`).
    * ``e_note_index``: for every element, the row of the first note it takes in the input ``Notes``.
    """

    device: int
    colour: int
    g_t0: np.ndarray
    g_t1: np.ndarray
    g_dir: np.ndarray
    g_is_dot: np.ndarray
    g_anchor: np.ndarray
    g_first: np.ndarray
    g_last: np.ndarray
    e_group: np.ndarray
    e_t: np.ndarray
    e_note: np.ndarray
    e_aim: np.ndarray
    e_quat: np.ndarray
    e_sign: np.ndarray
    e_b0: np.ndarray
    e_u: np.ndarray
    e_note_index: np.ndarray

    @property
    def n_swings(self) -> int:
        return int(self.g_t0.shape[0])


def shoulder(device: int, head_h: float) -> np.ndarray:
    """Neutral shoulder position (m) of a hand, for a neutral head height ``head_h`` (m)."""
    side = 1.0 if device == 1 else -1.0
    return np.array([0.0, side * SHOULDER_SIDE_M, head_h - SHOULDER_DROP_M])


def phi_for_theta(b0: np.ndarray, u: np.ndarray, d: np.ndarray, theta_deg: np.ndarray) -> np.ndarray:
    """Rotation (rad) about the swing axis that brings the TorchSaber angle to ``theta_deg``.

    The blade at rotation ``phi`` is ``cos(phi) b0 + sin(phi) u``; the angle is
    ``atan2(blade . d, blade . x)`` (docs/beatsaber.md section 9). Solved in closed form; of the two roots the
    one with the blade on the ``theta`` side is taken. ``theta`` must lie in (-180, 180).
    """
    th = np.deg2rad(np.asarray(theta_deg, dtype=np.float64))
    c, s = np.cos(th), np.sin(th)
    b0x, ux = b0[..., 0], u[..., 0]
    b0d = np.sum(b0 * d, axis=-1)
    ud = np.sum(u * d, axis=-1)
    a = b0d * c - b0x * s
    b = ud * c - ux * s
    phi = np.arctan2(-a, b)
    p = np.cos(phi) * b0x + np.sin(phi) * ux
    q = np.cos(phi) * b0d + np.sin(phi) * ud
    wrong = (p * c + q * s) < 0
    phi = np.where(wrong, phi + np.pi, phi)
    # Keep the root on the same side as theta (wind-ups negative, follow-throughs positive).
    phi = np.where((phi > np.pi), phi - 2 * np.pi, phi)
    phi = np.where((phi < -np.pi), phi + 2 * np.pi, phi)
    return phi


def swing_rate(t: np.ndarray, window_s: float = 1.0) -> np.ndarray:
    """Swings per second of one hand around each of its (sorted) swing times ``t`` (s), over +-``window_s``."""
    t = np.asarray(t, dtype=np.float64)
    if t.size == 0:
        return t.copy()
    lo = np.searchsorted(t, t - window_s, side="left")
    hi = np.searchsorted(t, t + window_s, side="right")
    return (hi - lo - 1) / (2.0 * window_s)


def pull_within(anchor: np.ndarray, target: np.ndarray, limit: float) -> np.ndarray:
    """Move anchors ``(N, 3)`` toward their targets ``(N, 3)`` until no target is further than
    ``limit`` (m): those beyond go radially onto the sphere of ``limit`` around their target, the
    others are returned unchanged."""
    to = target - anchor
    dist = np.linalg.norm(to, axis=1, keepdims=True)
    excess = np.maximum(dist - limit, 0.0)
    return anchor + to / np.maximum(dist, 1e-9) * excess


def _chain_link_positions(
    notes: Notes, rows: np.ndarray, pos: np.ndarray, colour: int, chains: Sequence[Chain], height: float
) -> np.ndarray:
    """Links at ``head + squish * frac * (tail - head)``, ``frac`` = the link's time fraction of the chain."""
    out = pos.copy()
    links = np.nonzero(notes.kind[rows] == NoteKind.CHAIN_LINK)[0]
    for c in chains:
        if int(c.colour) != colour or not c.tail_time_s > c.head_time_s:
            continue
        t = notes.time_s[rows[links]]
        sel = links[(t > c.head_time_s - 1e-6) & (t < c.tail_time_s + 1e-6)]
        if sel.size == 0:
            continue
        ends = geo.note_positions(np.array([c.head_lane, c.tail_lane]), np.array([c.head_layer, c.tail_layer]), height)
        frac = (notes.time_s[rows[sel]] - c.head_time_s) / (c.tail_time_s - c.head_time_s)
        squish = float(c.squish) if c.squish and c.squish > 0 else 1.0
        out[sel] = ends[0] + np.clip(frac * squish, 0.0, 1.0)[:, None] * (ends[1] - ends[0])
    return out


def _elements(notes: Notes, rows: np.ndarray) -> list[list[int]]:
    """Cluster rows (time-sorted) of one colour into stacks closer than :data:`STACK_DT_S`."""
    out: list[list[int]] = []
    t = notes.time_s
    for r in rows:
        if out and t[r] - t[out[-1][0]] < STACK_DT_S:
            out[-1].append(int(r))
        else:
            out.append([int(r)])
    return out


def _hand_rows(notes: Notes, colour: int) -> np.ndarray:
    """Rows of ``notes`` of one colour, in time order (stable: same-time rows keep file order)."""
    rows = np.nonzero(notes.colour == colour)[0]
    return rows[np.argsort(notes.time_s[rows], kind="stable")]


def _note_targets(
    notes: Notes, rows: np.ndarray, colour: int, height: float, chains: Sequence[Chain]
) -> tuple[dict[int, np.ndarray], dict[int, np.ndarray]]:
    """Note centre (m, TorchSaber frame, at the player's ``height``) and unit cut direction (x = 0;
    zero for dots) of every row, keyed by row."""
    pos_all = geo.note_positions(lane_positions(notes)[rows], layer_positions(notes)[rows], height) if len(rows) else np.zeros((0, 3))
    dir_all = geo.cut_directions(notes.direction[rows], notes.angle[rows]) if len(rows) else np.zeros((0, 3))
    if chains:
        pos_all = _chain_link_positions(notes, rows, pos_all, colour, chains, height)
    row_pos = {int(r): pos_all[i] for i, r in enumerate(rows)}
    row_dir = {int(r): dir_all[i] for i, r in enumerate(rows)}
    return row_pos, row_dir


def _element_directions(elems: list[list[int]], row_dir: dict[int, np.ndarray]) -> list[np.ndarray]:
    """Cut direction of each element: that of its first arrow; zero for all-dot stacks."""
    return [next((row_dir[r] for r in el if np.any(row_dir[r])), np.zeros(3)) for el in elems]


def _group_swings(notes: Notes, elems: list[list[int]], e_dir: list[np.ndarray]) -> tuple[list[list[int]], list[np.ndarray]]:
    """Group elements into swings: chain links join the running swing, and so does an element within
    :data:`SLIDER_DT_S` (s) of the swing's last one whose direction agrees (cosine above 0.5, or
    either is a dot).

    Returns the element indices of each swing and its cut direction (the first arrow's; zero if all dots).
    """
    groups: list[list[int]] = []
    g_dir: list[np.ndarray] = []
    for i, el in enumerate(elems):
        t = notes.time_s[el[0]]
        is_link = any(int(notes.kind[r]) == NoteKind.CHAIN_LINK for r in el)
        if groups:
            last = groups[-1][-1]
            dt = t - notes.time_s[elems[last][0]]
            gd = g_dir[-1]
            compatible = not np.any(gd) or not np.any(e_dir[i]) or float(np.dot(gd, e_dir[i])) > 0.5
            if is_link or (dt < SLIDER_DT_S and compatible):
                groups[-1].append(i)
                if not np.any(gd) and np.any(e_dir[i]):
                    g_dir[-1] = e_dir[i]
                continue
        groups.append([i])
        g_dir.append(e_dir[i].copy())
    return groups, g_dir


def _group_index(groups: list[list[int]], n_elems: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Swing of each element, and the first and last element of each swing (int64 indices)."""
    e_group = np.zeros(n_elems, dtype=np.int64)
    for gi, g in enumerate(groups):
        e_group[g] = gi
    g_first = np.array([g[0] for g in groups], dtype=np.int64)
    g_last = np.array([g[-1] for g in groups], dtype=np.int64)
    return e_group, g_first, g_last


def _flow_directions(
    g_dir: np.ndarray, g_is_dot: np.ndarray, t_first: np.ndarray, t_last: np.ndarray, z_first: np.ndarray, height: float
) -> np.ndarray:
    """Cut directions ``(G, 3)``, with every dot swing given one by the flow (``g_dir`` is updated in place).

    A dot swing cuts opposite to the previous cut of this hand if that ended within
    :data:`FLOW_MEMORY_S`, else opposite to the next arrow swing if that starts within it, else down
    from the middle and top layers and up from the bottom one (``z_first``: height (m) of the swing's
    first note). ``t_first`` / ``t_last``: true hit times (s) of each swing's first / last element.
    """
    n_g = len(g_dir)
    for gi in range(n_g):
        if not g_is_dot[gi]:
            continue
        t0 = t_first[gi]
        if gi > 0 and t0 - t_last[gi - 1] < FLOW_MEMORY_S:
            g_dir[gi] = -g_dir[gi - 1]
        elif gi + 1 < n_g and not g_is_dot[gi + 1] and t_first[gi + 1] - t0 < FLOW_MEMORY_S:
            g_dir[gi] = -g_dir[gi + 1]
        else:
            low = z_first[gi] < geo.layer_z(np.array([0.5]), height)[0]
            g_dir[gi] = np.array([0.0, 0.0, 1.0 if low else -1.0])
    return g_dir


def _noisy_hit_times(
    e_t_true: np.ndarray,
    e_group: np.ndarray,
    g_first: np.ndarray,
    g_last: np.ndarray,
    rng: np.random.Generator,
    timing_noise_s: Callable[[np.ndarray], np.ndarray],
    timing_bias_s: float,
    speed_accuracy: float,
    late_e: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Hit times (s) of the elements with one timing error per swing, and each swing's noise load.

    The load ``1 + speed_accuracy * swing_rate`` (speed-accuracy trade-off: faster runs are less
    precise) scales the timing noise here and the aim noise later. ``late_e`` (s, per element) adds
    the reading delay (:mod:`robosaber.players.reading`). Swings stay in order, at least
    :data:`MIN_SWING_GAP_S` apart.
    """
    n_g = len(g_first)
    t0_true = e_t_true[g_first] if n_g else np.zeros(0)
    load = 1.0 + speed_accuracy * swing_rate(t0_true)
    sd_t = timing_noise_s(t0_true) * load if n_g else np.zeros(0)
    dt_noise = timing_bias_s + rng.standard_normal(n_g) * sd_t
    e_t = e_t_true + dt_noise[e_group]
    if late_e is not None:
        e_t = e_t + late_e
    for gi in range(1, n_g):
        lo = e_t[g_last[gi - 1]] + MIN_SWING_GAP_S
        if e_t[g_first[gi]] < lo:
            e_t[e_group == gi] += lo - e_t[g_first[gi]]
    return e_t, load


def _aim_points(
    e_note: np.ndarray, e_t_true: np.ndarray, e_load: np.ndarray, rng: np.random.Generator, aim_noise_m: Callable[[np.ndarray], np.ndarray]
) -> np.ndarray:
    """Aim points ``(E, 3)`` (m): each element's note centre plus one 2-D error in the grid plane (y, z)."""
    n_e = len(e_note)
    sd_a = aim_noise_m(e_t_true) * e_load if n_e else np.zeros(0)
    aim = e_note.copy()
    aim[:, 1:] += rng.standard_normal((n_e, 2)) * sd_a[:, None]
    return aim


def _limit_travel(anchor: np.ndarray, g_centre: np.ndarray, allowed: np.ndarray) -> np.ndarray:
    """Pull consecutive anchors together (in place) where the hand would travel further than ``allowed``
    (m) between them, keeping each swing's note within the blade's reach."""
    for _ in range(4):
        step = anchor[1:] - anchor[:-1]
        dist = np.linalg.norm(step, axis=1)
        over = np.maximum(dist - allowed, 0.0) / np.maximum(dist, 1e-9)
        if not np.any(over > 1e-6):
            break
        move = 0.5 * over[:, None] * step
        anchor[:-1] += move
        anchor[1:] -= move
        anchor = pull_within(anchor, g_centre, MAX_NOTE_REACH_M)
    return anchor


def _anchors(
    g_centre: np.ndarray,
    g_dir: np.ndarray,
    sh: np.ndarray,
    g_t0: np.ndarray,
    g_t1: np.ndarray,
    head_h: float,
    max_hand_speed: float,
) -> np.ndarray:
    """Hand position ``(G, 3)`` (m) at each swing's hits.

    From the shoulder ``sh`` ``(G, 3)``, the hand reaches toward the swing's centre ``g_centre`` (m),
    mostly along the cut direction, and sits :data:`HAND_FORWARD_M` in front; the note stays within
    the inner part of the blade, the hand's travel between swings (``g_t1`` of one to ``g_t0`` of the
    next, s) within ``TRAVEL_SPEED_FRACTION * max_hand_speed`` (m/s), and the hand within the arm's reach.
    """
    q = g_centre - sh
    q[:, 0] = 0.0
    along = np.sum(q * g_dir, axis=1, keepdims=True)
    across = q - along * g_dir
    anchor = sh + REACH_ALONG * along * g_dir + REACH_ACROSS * across
    anchor[:, 0] = HAND_FORWARD_M + sh[:, 0]
    anchor = pull_within(anchor, g_centre, MAX_NOTE_ON_BLADE_M)
    if len(anchor) > 1 and np.isfinite(max_hand_speed):
        allowed = TRAVEL_SPEED_FRACTION * max_hand_speed * np.maximum(g_t0[1:] - g_t1[:-1], 1e-3)
        anchor = _limit_travel(anchor, g_centre, allowed)
    return pull_within(anchor, sh, ARM_REACH_FRAC * head_h)


def _blade_frames(aim: np.ndarray, anchor: np.ndarray, d: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Blade frame at each element's hit: the blade from the hand ``anchor`` to the ``aim`` point (m),
    local z along the swing axis ``blade x cut direction d`` (sign fixed by the reference palm normal).

    Returns the frames ``(E, 4)``, the signs (+-1), the blade directions and the in-plane swing
    directions ``(E, 3)``.
    """
    b0 = normalize(aim - anchor)
    axis = normalize(np.cross(b0, d))
    u = np.cross(axis, b0)
    sign = np.where(axis @ _Z_REF < -1e-9, -1.0, 1.0)
    quat = matrix_to_quat(frame_from(b0, axis * sign[:, None])) if len(aim) else np.zeros((0, 4))
    return quat, sign, b0, u


def plan_hand(
    notes: Notes,
    colour: int,
    height: float,
    rng: np.random.Generator,
    *,
    timing_noise_s: Callable[[np.ndarray], np.ndarray],
    timing_bias_s: float,
    aim_noise_m: Callable[[np.ndarray], np.ndarray],
    torso_offset: Callable[[np.ndarray], np.ndarray],
    max_hand_speed: float = np.inf,
    chains: Sequence[Chain] = (),
    speed_accuracy: float = 0.0,
    late_s: np.ndarray | None = None,
    lost: np.ndarray | None = None,
) -> HandPlan:
    """Plan the swings of the hand holding saber ``colour`` (0 left, 1 right).

    ``timing_noise_s(t)`` and ``aim_noise_m(t)`` give the noise standard deviations at song times ``t``
    (fatigue grows them); ``torso_offset(t)`` gives ``(N, 3)`` displacements of the upper body (leaning
    and ducking) that the shoulders follow. Anchors of consecutive swings are pulled together where the
    hand would need more than ``TRAVEL_SPEED_FRACTION * max_hand_speed`` (m/s) to move between them: in
    fast runs the hand stays near the middle and the blade's length does the reaching. ``chains``
    (the difficulty's :class:`Chain` list) place chain links on the head-to-tail line, as the game
    does, instead of at their rounded lanes and layers. ``speed_accuracy`` (s) scales both noises by
    ``1 + speed_accuracy * swing_rate`` (Fitts-like: faster runs are less precise). ``late_s`` (s, one
    per row of ``notes``) delays each element's hit by its first note's reading lateness; ``lost`` (bool,
    one per row) marks misread notes, whose element is aimed :data:`LOST_SHIFT_M` off the note across
    its cut direction.
    """
    device = 1 + int(colour)
    head_h = geo.head_height(height)
    rows = _hand_rows(notes, colour)
    row_pos, row_dir = _note_targets(notes, rows, colour, height, chains)
    elems = _elements(notes, rows)
    groups, g_dir = _group_swings(notes, elems, _element_directions(elems, row_dir))
    e_t_true = np.array([notes.time_s[el[0]] for el in elems], dtype=np.float64)
    e_note = np.array([np.mean([row_pos[r] for r in el], axis=0) for el in elems]).reshape(-1, 3)
    e_group, g_first, g_last = _group_index(groups, len(elems))
    g_is_dot = np.array([not np.any(d) for d in g_dir], dtype=bool)
    g_dir_arr = _flow_directions(
        np.array(g_dir).reshape(-1, 3), g_is_dot, e_t_true[g_first], e_t_true[g_last], e_note[g_first, 2], height
    )

    if lost is not None:
        lost_e = np.array([bool(lost[el[0]]) for el in elems], dtype=bool)
        if lost_e.any():
            d = g_dir_arr[e_group[lost_e]]
            across = np.stack([np.zeros(len(d)), -d[:, 2], d[:, 1]], axis=1)
            across[np.linalg.norm(across, axis=1) < 1e-9] = (0.0, 1.0, 0.0)  # dots: sideways
            e_note = e_note.copy()
            e_note[lost_e] += LOST_SHIFT_M * across / np.linalg.norm(across, axis=1, keepdims=True)
    # The random stream is drawn in this order: timing (one per swing), then aim (two per element).
    late_e = None if late_s is None else np.array([late_s[el[0]] for el in elems], dtype=np.float64)
    e_t, load = _noisy_hit_times(e_t_true, e_group, g_first, g_last, rng, timing_noise_s, timing_bias_s, speed_accuracy, late_e)
    aim = _aim_points(e_note, e_t_true, load[e_group], rng, aim_noise_m)

    g_t0, g_t1 = e_t[g_first], e_t[g_last]
    g_centre = np.array([e_note[g].mean(axis=0) for g in groups]).reshape(-1, 3)
    sh = shoulder(device, head_h)[None, :] + torso_offset(g_t0)
    anchor = _anchors(g_centre, g_dir_arr, sh, g_t0, g_t1, head_h, max_hand_speed)
    quat, sign, b0, u = _blade_frames(aim, anchor[e_group], g_dir_arr[e_group])

    return HandPlan(
        device=device,
        colour=int(colour),
        g_t0=g_t0,
        g_t1=g_t1,
        g_dir=g_dir_arr,
        g_is_dot=g_is_dot,
        g_anchor=anchor,
        g_first=g_first,
        g_last=g_last,
        e_group=e_group,
        e_t=e_t,
        e_note=e_note,
        e_aim=aim,
        e_quat=quat,
        e_sign=sign,
        e_b0=b0,
        e_u=u,
        e_note_index=np.array([el[0] for el in elems], dtype=np.int64),
    )

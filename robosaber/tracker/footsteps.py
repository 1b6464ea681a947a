"""Planted feet for the IK reference: where each foot stands, frame by frame, and when it steps.

Why: the reference used to put both feet at a fixed offset under the pelvis in every frame, so its
feet slid along the floor whenever the pelvis moved (a 16 cm lean in 0.27 s for a wall, a turn of
the whole body). The simulated feet cannot slide (friction holds them), so the legs' PD targets
asked for a pose the body could only reach by pivoting on one foot; on scripted Expert+ plays that
is where the resets left were (Bang!, King for a Day). Here a foot stays where it was put until
the pelvis has moved or turned too far from it, then it steps, one foot at a time, lifted and set
down where the pelvis will be when the step ends; the IK then bends the legs to keep the feet there.

The plan is a function of the pelvis targets alone (the head's position and heading), so it is
made once for a whole motion before the IK runs. No gait library plans steps from a pelvis path
for a standing player (they plan walking gaits), hence this small planner.

Frames: world, metres, z up; yaw in radians about +z.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: A planted foot steps once it lies this far (m, in the floor plane) from where it would stand
#: under the pelvis, or its yaw is this far (rad) off the pelvis heading.
STEP_TRIGGER_M = 0.12
STEP_TRIGGER_RAD = 0.5
#: Duration of one step (s) and the height the foot is lifted half way through it (m).
STEP_S = 0.3
STEP_LIFT_M = 0.05


@dataclass
class FootPlan:
    """Per frame and foot (0 left, 1 right): ``pos`` ``(N, 2, 3)`` target ankle positions (m,
    world; z includes the lift of a swinging foot), ``yaw`` ``(N, 2)`` (rad) and ``swing``
    ``(N, 2)`` (bool, the foot is in a step)."""

    pos: np.ndarray
    yaw: np.ndarray
    swing: np.ndarray

    @property
    def steps(self) -> int:
        """Number of steps in the plan (each swing run counts once)."""
        s = self.swing.astype(np.int8)
        return int((np.diff(s, axis=0, prepend=0) == 1).sum())


def _wrap(a: np.ndarray | float) -> np.ndarray | float:
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


def _leading_foot(anchor: np.ndarray, goal: np.ndarray, past: np.ndarray, cost: np.ndarray) -> int:
    """Which foot steps: with both past a trigger, the one on the side the pelvis moves to (a
    player sidesteps with the leading foot; the trailing one first would cross it); else the
    farther one."""
    if past.all():
        across = anchor[0] - anchor[1]  # from the right foot to the left, in the floor plane
        shift = 0.5 * ((goal[0] - anchor[0]) + (goal[1] - anchor[1])) @ across
        if abs(shift) > 1e-9:
            return 0 if shift > 0 else 1
    return int(np.argmax(np.where(past, cost, -1.0)))


def nominal_feet(pelvis_xy: np.ndarray, yaw: np.ndarray, rest_xy: np.ndarray) -> np.ndarray:
    """Where the feet stand under the pelvis: ``(N, 2, 2)`` floor positions (m) for pelvis
    positions ``(N, 2)``, headings ``(N,)`` (rad) and the feet's rest offsets ``(2, 2)`` from
    the pelvis in its own frame (x ahead, y left)."""
    c, s = np.cos(yaw)[:, None], np.sin(yaw)[:, None]
    rx, ry = rest_xy[:, 0][None, :], rest_xy[:, 1][None, :]
    return np.stack([pelvis_xy[:, None, 0] + c * rx - s * ry, pelvis_xy[:, None, 1] + s * rx + c * ry], axis=-1)


def plan_footsteps(pelvis_xy: np.ndarray, yaw: np.ndarray, fps: float, rest_xy: np.ndarray,
                   foot_z: float, trigger_m: float = STEP_TRIGGER_M,
                   trigger_rad: float = STEP_TRIGGER_RAD, step_s: float = STEP_S,
                   lift_m: float = STEP_LIFT_M) -> FootPlan:
    """Plan the feet for pelvis targets ``pelvis_xy`` ``(N, 2)`` (m) and headings ``yaw`` ``(N,)``
    (rad) sampled at ``fps``; ``rest_xy`` ``(2, 2)`` as in :func:`nominal_feet`, ``foot_z`` the
    ankles' height when standing (m).

    Both feet start at their nominal places. In each frame, while no foot is stepping, the foot
    farther from its nominal place (distance plus ``trigger_m / trigger_rad`` metres per radian of
    yaw) steps if it is past either trigger: over ``step_s`` seconds it moves (smoothstep in the
    floor plane, yaw along the shorter arc) to its nominal place at the frame the step ends, lifted
    by ``lift_m * sin(pi * phase)``. One foot steps at a time, as a standing player does."""
    pelvis_xy = np.asarray(pelvis_xy, dtype=np.float64)
    yaw = np.asarray(yaw, dtype=np.float64)
    n = len(pelvis_xy)
    nom = nominal_feet(pelvis_xy, yaw, np.asarray(rest_xy, dtype=np.float64))
    pos = np.empty((n, 2, 3))
    pos[..., 2] = foot_z
    fyaw = np.empty((n, 2))
    swing = np.zeros((n, 2), dtype=bool)
    anchor = nom[0].copy()
    anchor_yaw = np.array([yaw[0], yaw[0]])
    n_step = max(1, int(round(step_s * fps)))
    i = 0
    while i < n:
        d_pos = np.linalg.norm(anchor - nom[i], axis=-1)
        d_yaw = np.abs(_wrap(anchor_yaw - yaw[i]))
        past = (d_pos > trigger_m) | (d_yaw > trigger_rad)
        if not past.any():
            pos[i, :, :2], fyaw[i] = anchor, anchor_yaw
            i += 1
            continue
        end = min(n - 1, i + n_step)
        f = _leading_foot(anchor, nom[end], past, d_pos + d_yaw * trigger_m / trigger_rad)
        goal, goal_yaw = nom[end, f].copy(), yaw[end]
        start, start_yaw = anchor[f].copy(), anchor_yaw[f]
        turn = _wrap(goal_yaw - start_yaw)
        for k in range(i, end + 1):
            phase = (k - i + 1) / (end - i + 1)
            w = phase * phase * (3.0 - 2.0 * phase)
            anchor[f] = start + w * (goal - start)
            anchor_yaw[f] = start_yaw + w * turn
            pos[k, :, :2], fyaw[k] = anchor, anchor_yaw
            pos[k, f, 2] = foot_z + lift_m * np.sin(np.pi * phase)
            swing[k, f] = k < end
        anchor_yaw[f] = _wrap(anchor_yaw[f])
        i = end + 1
    return FootPlan(pos=pos, yaw=fyaw, swing=swing)

"""Human speed and acceleration limits: a tracking limiter and the measurements tests use.

Positions in metres, times in seconds, speeds from forward differences at the motion's frame rate.

The planner already sizes swings to the limits (see :mod:`robosaber.players.swing`); the limiter is
the guarantee. It follows the planned path frame by frame with a velocity that is (1) the path's own
velocity plus a correction toward it, braking early enough to stop within the acceleration limit,
(2) changed by at most ``a_max / fps`` per frame and (3) at most ``v_max`` long. Where the plan is
within the limits the output equals it (up to rounding); where not, it lags and catches up.

Numbers used by :func:`robosaber.players.player.play` (documented in the skill presets):

* hands: ``skill.max_hand_speed`` (expert 9.0, intermediate 6.5, novice 4.0 m/s) and
  ``skill.max_hand_accel`` (400, 200, 100 m/s^2), every frame;
* head: ``HEAD_MAX_SPEED`` 2.0 m/s, ``HEAD_MAX_ACCEL`` 20 m/s^2;
* controller angular speed: planned within ``skill.max_swing_rate_dps`` (3000, 1800, 1000 deg/s) by
  the swing amplitudes, then guaranteed by :func:`limit_rotation` (interpolation can overshoot the
  plan by a few tens of percent at flow reversals).

Calibration: the real ExpertPlus replay of ``king-for-a-day`` (91 % accuracy, 60 fps after
resampling) has hand speeds p95 7.4 / p99.9 11.3 m/s, hand accelerations p95 250 / p99.9 610 m/s^2
and controller angular speeds p95 2160 / p99.9 4040 deg/s; the expert preset stays below those
extremes, the other presets well below.
"""

from __future__ import annotations

import numpy as np

HEAD_MAX_SPEED = 2.0
HEAD_MAX_ACCEL = 20.0


def limit_track(path: np.ndarray, fps: float, v_max: float, a_max: float) -> np.ndarray:
    """Follow ``path`` ``(N, 3)`` within speed ``v_max`` (m/s) and acceleration ``a_max`` (m/s^2).

    Returns an array of the same shape whose first frame equals the path's. Only stretches that break
    a limit are filtered (a scalar loop from just before the first violation until the output has
    caught up with the path again), so a compliant path costs one vectorised check.
    """
    p = np.asarray(path, dtype=np.float64)
    n = p.shape[0]
    out = p.copy()
    if n < 3:
        return out
    dt = 1.0 / fps
    dv = a_max * dt
    vel = np.diff(p, axis=0) * fps  # vel[k]: frame k -> k + 1
    sp = np.linalg.norm(vel, axis=1)
    acc = np.linalg.norm(np.diff(vel, axis=0), axis=1) * fps
    bad = np.zeros(n, dtype=bool)
    bad[:-1] |= sp > v_max * (1 - 1e-9)
    bad[1:-1] |= acc > a_max * (1 - 1e-9)
    viol = np.nonzero(bad)[0]
    if viol.size == 0:
        return out
    pl = p.tolist()
    vl = vel.tolist()
    k = max(int(viol[0]) - 1, 0)
    x = list(pl[k])
    v = list(vl[k - 1]) if k >= 1 else [0.0, 0.0, 0.0]
    vi = 0
    while k < n - 1:
        # Step from frame k to k + 1.
        ex, ey, ez = pl[k][0] - x[0], pl[k][1] - x[1], pl[k][2] - x[2]
        e = (ex * ex + ey * ey + ez * ez) ** 0.5
        if e > 1e-12:
            cs = min(e * fps, (2.0 * a_max * e) ** 0.5) / e
        else:
            cs = 0.0
        w = vl[k]
        gx, gy, gz = w[0] + ex * cs - v[0], w[1] + ey * cs - v[1], w[2] + ez * cs - v[2]
        g = (gx * gx + gy * gy + gz * gz) ** 0.5
        if g > dv:
            f = dv / g
            gx, gy, gz = gx * f, gy * f, gz * f
        v = [v[0] + gx, v[1] + gy, v[2] + gz]
        s = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]) ** 0.5
        if s > v_max:
            f = v_max / s
            v = [v[0] * f, v[1] * f, v[2] * f]
        x = [x[0] + v[0] * dt, x[1] + v[1] * dt, x[2] + v[2] * dt]
        k += 1
        out[k] = x
        # Caught up and the path ahead is compliant for a while: jump to the next violation.
        lag = abs(pl[k][0] - x[0]) + abs(pl[k][1] - x[1]) + abs(pl[k][2] - x[2])
        dvel = abs(vl[min(k, n - 2)][0] - v[0]) + abs(vl[min(k, n - 2)][1] - v[1]) + abs(vl[min(k, n - 2)][2] - v[2])
        if lag < 1e-7 and dvel * fps < 1e-3 * a_max:
            while vi < viol.size and viol[vi] <= k + 1:
                vi += 1
            if vi >= viol.size:
                out[k + 1 :] = p[k + 1 :]
                break
            nk = max(int(viol[vi]) - 1, k)
            if nk > k:
                out[k + 1 : nk + 1] = p[k + 1 : nk + 1]
                k = nk
                x = list(pl[k])
                v = list(vl[k - 1])
    return out


def limit_rotation(quat: np.ndarray, fps: float, max_dps: float) -> np.ndarray:
    """Follow unit quaternions ``(N, 4)`` turning at most ``max_dps`` degrees per second.

    Frames where the path turns faster are replaced by a rotation toward the path's pose by the
    largest allowed step (a first-order tracker: it lags, then catches up at the limit speed).
    """
    from robosaber.players.rot import quat_angle, slerp

    q = np.asarray(quat, dtype=np.float64)
    out = q.copy()
    n = q.shape[0]
    if n < 2:
        return out
    step = np.deg2rad(max_dps) / fps
    ang = quat_angle(q[:-1], q[1:])
    viol = np.nonzero(ang > step * (1 - 1e-9))[0]
    if viol.size == 0:
        return out
    k = int(viol[0]) + 1
    vi = 0
    while k < n:
        a = float(quat_angle(out[k - 1], q[k]))
        if a > step:
            out[k] = slerp(out[k - 1][None], q[k][None], np.array([step / a]))[0]
            k += 1
            continue
        # Caught up: the path itself is followed until its next violation.
        while vi < viol.size and viol[vi] + 1 <= k:
            vi += 1
        if vi >= viol.size:
            break
        k = max(int(viol[vi]) + 1, k + 1)
    return out


def speeds(pos: np.ndarray, fps: float) -> np.ndarray:
    """Speed (m/s) between consecutive frames: ``(N - 1, ...)``."""
    return np.linalg.norm(np.diff(pos, axis=0), axis=-1) * fps


def accelerations(pos: np.ndarray, fps: float) -> np.ndarray:
    """Acceleration magnitude (m/s^2) from second differences: ``(N - 2, ...)``."""
    return np.linalg.norm(np.diff(pos, n=2, axis=0), axis=-1) * fps * fps


def angular_speeds_dps(blade: np.ndarray, fps: float) -> np.ndarray:
    """Angular speed (deg/s) of unit blade directions ``(N, ..., 3)`` between frames."""
    c = np.clip(np.sum(blade[1:] * blade[:-1], axis=-1), -1.0, 1.0)
    return np.rad2deg(np.arccos(c)) * fps

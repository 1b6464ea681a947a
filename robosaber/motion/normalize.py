"""Per-player normalisation of 3p motion in the TorchSaber frame (+x forward, +y left, +z up, m).

The paper's pipeline (docs/beatsaber.md section 1, ``beaty_common/bsmg_xror_utils.py``) shifts every
player so the median head height is that of the PHC SMPL character (1.5044 m) and removes the
player's median horizontal head offset. Both are pure translations applied to all three devices;
rotations are unchanged.
"""

from __future__ import annotations

import numpy as np

from robosaber.motion.types import HEAD, REFERENCE_HEIGHT_M, Motion3p


def normalize_height(motion: Motion3p, target_m: float = REFERENCE_HEIGHT_M) -> Motion3p:
    """Shift all devices along +z so the median head height equals ``target_m`` (metres)."""
    pos = motion.pos.astype(np.float64)
    pos[..., 2] += target_m - np.median(pos[:, HEAD, 2])
    return Motion3p(pos=pos, quat=motion.quat, t0=motion.t0, fps=motion.fps)


def recenter(motion: Motion3p) -> Motion3p:
    """Subtract the median head ``(x, y)`` (TorchSaber horizontal plane) from all devices."""
    pos = motion.pos.astype(np.float64)
    pos[..., 0:2] -= np.median(pos[:, HEAD, 0:2], axis=0)
    return Motion3p(pos=pos, quat=motion.quat, t0=motion.t0, fps=motion.fps)


def scale_to_height(motion: Motion3p, target_m: float = REFERENCE_HEIGHT_M) -> Motion3p:
    """Scale all device positions uniformly so the median head height equals ``target_m`` (metres).

    The scaling is about the floor point under the median head position (z = 0 stays the floor), so
    arm reach shrinks or grows with the player: this is the paper's "normalize the players' xyz
    coordinates to match the height of the character" and what a physics body of that height needs
    (a shift alone leaves a tall player's hands out of a shorter body's reach). Rotations unchanged.
    """
    body, centre, _ = to_body_frame(motion, target_m)
    return Motion3p(pos=body.pos + centre, quat=motion.quat, t0=motion.t0, fps=motion.fps)


def to_body_frame(motion: Motion3p, target_m: float = REFERENCE_HEIGHT_M) -> tuple[Motion3p, np.ndarray, float]:
    """Scale to ``target_m`` (:func:`scale_to_height`) and recentre on the median head ``(x, y)``
    in one step; returns ``(motion, centre, scale)`` with ``p_body = (p - centre) * scale``
    (``centre`` has z = 0), so :func:`from_body_frame` can map tracked motion back."""
    pos = motion.pos.astype(np.float64)
    head_z = float(np.median(pos[:, HEAD, 2]))
    if not np.isfinite(head_z) or head_z <= 0.0:
        raise ValueError(f"median head height {head_z} m is not positive: cannot scale to {target_m} m")
    centre = np.array([*np.median(pos[:, HEAD, 0:2], axis=0), 0.0])
    scale = target_m / head_z
    return Motion3p(pos=(pos - centre) * scale, quat=motion.quat, t0=motion.t0, fps=motion.fps), centre, scale


def from_body_frame(motion: Motion3p, centre: np.ndarray, scale: float) -> Motion3p:
    """Inverse of :func:`to_body_frame`: ``p = p_body / scale + centre``."""
    pos = motion.pos.astype(np.float64) / scale + np.asarray(centre, dtype=np.float64)
    return Motion3p(pos=pos, quat=motion.quat, t0=motion.t0, fps=motion.fps)

"""Per-player normalisation of 3p motion in the TorchSaber frame (+x forward, +y left, +z up, m).

The paper's pipeline (beatsaber.md section 1, ``beaty_common/bsmg_xror_utils.py``) shifts every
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

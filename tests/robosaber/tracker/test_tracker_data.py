"""Scripted-player training motions are sized to the tracker body."""

import numpy as np
import pytest

from robosaber.errors import InputError
from robosaber.motion.types import REFERENCE_HEIGHT_M
from robosaber.tracker.data import player_motions


def test_player_motions_sized_to_body():
    ms = player_motions(3, duration_s=3.0, seed=1)
    assert len(ms) == 3
    for m in ms:
        assert m.fps == 60.0 and len(m) > 3 * 60
        assert np.median(m.pos[:, 0, 2]) == pytest.approx(REFERENCE_HEIGHT_M, abs=0.05)
        assert np.all(np.isfinite(m.pos)) and np.allclose(np.linalg.norm(m.quat, axis=-1), 1.0, atol=1e-4)
    tall = player_motions(1, duration_s=3.0, seed=1, head_height_m=1.7)[0]
    assert np.median(tall.pos[:, 0, 2]) == pytest.approx(1.7, abs=0.05)
    with pytest.raises(InputError):
        player_motions(1, skills=("grandmaster",))

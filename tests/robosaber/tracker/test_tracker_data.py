"""Training motions (scripted players, real recording chunks) are sized to the tracker body."""

import numpy as np
import pytest

from robosaber.errors import InputError
from robosaber.motion.types import REFERENCE_HEIGHT_M
from robosaber.tracker.data import player_episodes, player_motions, recording_chunks
from robosaber.tracker.retarget import Retargeter, resample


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


def test_player_episodes_carry_maps_and_heights():
    eps = player_episodes(2, duration_s=3.0, seed=4, skills=("expert",))
    assert [e[3] for e in eps] == ["expert", "expert"]
    for motion, diff, height, _ in eps:
        assert len(diff.notes.time_s) > 0 and height == pytest.approx(REFERENCE_HEIGHT_M + 0.1)
        assert motion.duration_s > 3.0


def test_scripted_players_stay_within_the_bodys_reach():
    """The IK reaches every frame of every skill (hands no farther than an arm from the shoulder)."""
    rt = Retargeter()
    for motion in player_motions(3, duration_s=4.0, seed=500):
        err = rt.solve(resample(motion, 30.0)).err_pos
        assert np.percentile(err, 95) < 0.04 and err.mean() < 0.01  # metres


def test_recording_chunks_real(real_data):
    path = real_data / "metaguard-simsaber" / "king-for-a-day" / "replay.bsor"
    chunks = recording_chunks([path], chunk_s=10.0, skip_s=5.0, max_chunks=2)
    assert len(chunks) == 2
    for c in chunks:
        assert len(c) == 600 and c.fps == 60.0
        assert np.median(c.pos[:, 0, 2]) == pytest.approx(REFERENCE_HEIGHT_M, abs=0.03)
    assert chunks[1].t0 == pytest.approx(chunks[0].t0 + 10.0)
    # scaled, not shifted: the real player is taller than the body, so the IK reaches the hands
    err = Retargeter().solve(resample(chunks[0], 30.0)).err_pos
    assert err.mean() < 0.01
    with pytest.raises(InputError):
        recording_chunks([path], chunk_s=10_000.0)

"""The shipped policy (models/tracker/policy.pt) beats the IK baseline on held-out motions (CPU)."""

from pathlib import Path

import numpy as np
import pytest

from robosaber.motion.types import Motion3p
from robosaber.tracker.body import BodyParams
from robosaber.tracker.evaluate import evaluate
from robosaber.tracker.motions import swing_motions
from robosaber.tracker.track import track

MODEL = Path(__file__).resolve().parents[3] / "models" / "tracker" / "policy.pt"


@pytest.mark.skipif(not MODEL.exists(), reason="no trained tracker policy in models/tracker")
def test_shipped_policy_beats_ik_baseline():
    motions = swing_motions(2, duration_s=4.0, seed=30_000)
    params = [BodyParams(), BodyParams(hand_mass_scale=20.0)]
    base = evaluate(track(motions, params, policy=None))
    ppo = evaluate(track(motions, params, policy=MODEL))
    for k in ("head", "left", "right"):
        assert ppo.pos_mean_m[k] < 0.06
        assert ppo.pos_mean_m[k] < 0.7 * base.pos_mean_m[k]
    assert ppo.resets <= base.resets


def test_real_replay_chunk_runs(real_data):
    from robosaber.formats.bsor import read_bsor
    from robosaber.motion.convert import recording_to_motion

    path = real_data / "metaguard-simsaber" / "king-for-a-day" / "replay.bsor"
    rec = read_bsor(path.read_bytes(), source=str(path))
    m = recording_to_motion(rec, normalize_height=True, recenter=True)
    s = len(m) // 2
    chunk = Motion3p(pos=m.pos[s:s + 120], quat=m.quat[s:s + 120], t0=m.t0 + s / 60.0)
    res = track(chunk)
    assert res.qpos[0].shape == (60, 76) and np.all(np.isfinite(res.qpos[0]))
    assert np.all(np.isfinite(res.pos_err[0])) and res.motion[0].t0 == pytest.approx(chunk.t0)
    # every frame where the head was more than its reset distance off, or a saber more than its
    # own, triggered a reset there; a saber between the two began a counted excursion or was in one
    from robosaber.tracker.track import HAND_RESET_DIST_M, RESET_DIST_M

    e = res.pos_err[0][1:-1]
    lost = np.nonzero((e[:, 0] > RESET_DIST_M) | (e[:, 1:] > HAND_RESET_DIST_M).any(-1))[0] + 1
    assert set(lost.tolist()) <= set(res.reset_frames[0].tolist())
    assert int(res.resets[0]) == len(res.reset_frames[0])
    assert int(res.hand_excursions[0]) == len(res.excursion_frames[0])
    assert all(res.pos_err[0][k, 1:].max() > RESET_DIST_M for k in res.excursion_frames[0])


@pytest.mark.skipif(not MODEL.exists(), reason="no trained tracker policy in models/tracker")
def test_shipped_policy_on_fast_real_expert_plus_play(real_data):
    """Held-out fast Expert+ play (sample1, never trained on): the shipped policy follows the hands
    well within 10 cm, far better than the IK baseline, without numerical failures; heavy hands (x20)
    track measurably worse, as in the paper's Fig. 3."""
    from robosaber.tracker.data import recording_chunks

    chunk = recording_chunks([real_data / "metaguard-xror" / "sample1.bsor"], chunk_s=12.0, skip_s=30.0, max_chunks=1)
    res = [track(chunk, BodyParams(hand_mass_scale=s), policy=p) for s, p in ((1.0, MODEL), (20.0, MODEL), (1.0, None))]
    hands = [float(np.mean(r.pos_err[0][:, 1:])) for r in res]
    assert all(int(r.unstable[0]) == 0 and int(r.falls[0]) == 0 for r in res)
    assert hands[0] < 0.10 and hands[0] < 0.75 * hands[2] and hands[1] > 1.2 * hands[0], hands

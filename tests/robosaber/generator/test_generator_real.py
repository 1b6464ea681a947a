"""The proximity scorer on real human replays: real plays score high, time-shifted ones do not."""

from __future__ import annotations

import numpy as np
import torch

from robosaber.formats.maps.reader import read_map
from robosaber.formats.recording import read_recording
from robosaber.generator.config import tiny
from robosaber.generator.dataset import windows_from_pair
from robosaber.generator.scorer import CandidateBatch, ProximityScorer
from robosaber.motion.convert import recording_to_motion


def _chunked_play(motion, difficulty, shift_s: float = 0.0, frames: int = 2400):
    """Score the first ``frames`` of a recorded motion chunk by chunk, as the inference loop would.

    Returns the fraction of the notes due in that span that were cut, and the mean chunk reward.
    """
    pose = torch.as_tensor(motion.to_pose27()[:frames])
    sc = ProximityScorer()
    sc.prepare([difficulty], torch.device("cpu"))
    dead = torch.zeros(1, len(difficulty.notes), dtype=torch.bool)
    span = (difficulty.notes.time_s >= motion.t0 + 1 / 60) & (difficulty.notes.time_s < motion.t0 + (frames - 17) / 60)
    rewards = []
    for k in range(1, len(pose) - 16, 16):
        t0 = motion.t0 + k / 60 + shift_s
        out = sc(CandidateBatch(pose[k : k + 16][None, None], pose[k - 1 : k][None], torch.tensor([t0], dtype=torch.float64), 60.0, dead))
        due = ((sc.n_time[0] >= t0 - 0.5 / 60) & (sc.n_time[0] < t0 + 15.5 / 60)).any()
        if due:
            rewards.append(float(out.reward[0, 0]))
        dead |= out.hit[:, 0]
    return float(dead[0, torch.as_tensor(span)].float().mean()), float(np.mean(rewards))


def test_real_play_scores_high_and_a_time_shift_breaks_it(real_data):
    base = real_data / "metaguard-simsaber" / "as-it-was"
    rec = read_recording(base / "replay.bsor")
    motion = recording_to_motion(rec, normalize_height=True, recenter=True)
    difficulty = read_map(base / "map").difficulty(rec.difficulty)
    hit, reward = _chunked_play(motion, difficulty)
    assert hit > 0.9 and reward > 0.8  # the player cut 241 of 241 notes (stored score 209992)
    _, reward_shifted = _chunked_play(motion, difficulty, shift_s=0.4)
    assert reward_shifted < 0.4, reward_shifted
    # and the pair makes training windows
    ws = windows_from_pair(motion, difficulty, tiny(), np.random.default_rng(0), count=4)
    assert len(ws) == 4 and all(w["notes_mask"].any() for w in ws)

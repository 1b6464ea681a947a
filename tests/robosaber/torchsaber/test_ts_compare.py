"""Two plays of one map compared note by note (robosaber.torchsaber.compare)."""

from __future__ import annotations

import numpy as np
import pytest

from robosaber.errors import InputError
from robosaber.formats.maps import read_map
from robosaber.formats.recording import read_recording
from robosaber.motion.convert import recording_to_motion
from robosaber.motion.types import Motion3p
from robosaber.torchsaber import TorchSaberConfig
from robosaber.torchsaber.compare import blade_offset_s, compare_plays
from robosaber.torchsaber.validate import config_for


def _replay(real_data, name="naughty-little-demon"):
    folder = real_data / "metaguard-simsaber" / name
    rec = read_recording(folder / "replay.bsor")
    diff = read_map(folder / "map").difficulty(rec.difficulty, rec.mode)
    return recording_to_motion(rec, fps=60.0), diff, config_for(rec, TorchSaberConfig.game())


def _delayed(m: Motion3p, frames: int) -> Motion3p:
    """The same motion ``frames`` frames late (the first frame held)."""
    idx = np.clip(np.arange(len(m)) - frames, 0, None)
    return Motion3p(pos=m.pos[idx], quat=m.quat[idx], t0=m.t0, fps=m.fps)


def test_a_play_against_itself_keeps_every_cut(real_data):
    m, diff, cfg = _replay(real_data)
    r = compare_plays(m, m, diff, cfg)
    assert r.flips == {} and r.flipped_notes == []
    assert r.counts_a == r.counts_b and r.counts_a["good"] == 21  # the replay's 21 good cuts
    assert r.blade_error_deg < 1e-3 and abs(r.blade_offset_s) < 1e-4


def test_a_late_play_is_measured_late_and_loses_cuts(real_data):
    m, diff, cfg = _replay(real_data)
    late = _delayed(m, 6)  # 0.1 s late: past the notes' good boxes at this map's speed
    r = compare_plays(m, late, diff, cfg)
    assert r.blade_offset_s == pytest.approx(0.1, abs=0.01)
    assert r.blade_error_deg > 1.0 and r.blade_error_fast_deg > r.blade_error_deg
    lost = sum(v for k, v in r.flips.items() if k.startswith("good->"))
    assert lost == len(r.flipped_notes) > 0
    assert all(a == "good" and b != "good" for _, _, a, b in r.flipped_notes)
    assert sum(r.counts_b.values()) == sum(r.counts_a.values())  # same notes, other outcomes
    d = r.to_dict()
    assert d["flipped_notes"][0].keys() == {"note", "time_s", "a", "b"}


def test_blade_offset_refines_between_frames():
    t = np.arange(600) / 60.0
    ang = np.sin(2 * np.pi * 1.3 * t)[:, None]
    axes = lambda a: np.stack([np.cos(a), np.sin(a), 0 * a], -1).repeat(2, axis=1)  # noqa: E731
    a = axes(ang)
    b = axes(np.sin(2 * np.pi * 1.3 * (t - 0.025))[:, None])  # 25 ms late: 1.5 frames
    assert blade_offset_s(a, b, 60.0) == pytest.approx(0.025, abs=0.004)
    assert blade_offset_s(b, a, 60.0) == pytest.approx(-0.025, abs=0.004)


def test_mismatched_motions_are_refused(real_data):
    m, diff, cfg = _replay(real_data)
    shifted = Motion3p(pos=m.pos, quat=m.quat, t0=m.t0 + 0.5, fps=m.fps)
    with pytest.raises(InputError, match="start times differ"):
        compare_plays(m, shifted, diff, cfg)
    slow = Motion3p(pos=m.pos, quat=m.quat, t0=m.t0, fps=30.0)
    with pytest.raises(InputError, match="frame rates differ"):
        compare_plays(m, slow, diff, cfg)
    with pytest.raises(InputError, match="rules simulate 60.0 fps"):
        compare_plays(slow, slow, diff, cfg)

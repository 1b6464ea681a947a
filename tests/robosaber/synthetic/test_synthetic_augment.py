"""Crouch walls added to a difficulty equal the same walls written into the map file."""

import dataclasses
import json

import numpy as np
import pytest

from robosaber.errors import InputError
from robosaber.formats.mapgen import generate_map
from robosaber.formats.maps.reader import read_map
from robosaber.synthetic.augment import with_crouch_walls


def _write(tmp_path, files, name):
    d = tmp_path / name
    d.mkdir()
    for k, v in files.items():
        (d / k).write_bytes(v)
    return d


def test_added_crouch_walls_match_the_reader_of_written_ones(tmp_path):
    files = generate_map(3, difficulties=("Expert",), version="2", bpm=128.0, duration_s=30.0, bpm_change=False)
    plain = read_map(_write(tmp_path, files, "plain")).difficulty("Expert", "Standard")
    every, dur = 7.5, 0.9375  # 16 and 2 beats at 128 BPM
    d = json.loads(files["ExpertStandard.dat"])
    end = plain.notes.time_s.max()
    beats = [t * 128.0 / 60.0 for t in np.arange(every, end - dur, every)]
    d["_obstacles"] += [{"_time": b, "_lineIndex": 0, "_type": 1, "_duration": 2.0, "_width": 4} for b in beats]
    d["_obstacles"].sort(key=lambda o: o["_time"])
    written = read_map(_write(tmp_path, {**files, "ExpertStandard.dat": json.dumps(d).encode()}, "crouch"))
    want = written.difficulty("Expert", "Standard").walls
    got = with_crouch_walls(plain, every_s=every, duration_s=dur).walls
    assert len(got) == len(plain.walls) + len(beats) and len(beats) >= 3
    for f in dataclasses.fields(want):
        np.testing.assert_allclose(getattr(got, f.name), getattr(want, f.name), atol=1e-9, err_msg=f.name)
    # nothing else changed
    out = with_crouch_walls(plain, every_s=every, duration_s=dur)
    np.testing.assert_array_equal(out.notes.time_s, plain.notes.time_s)
    assert out.bombs is plain.bombs and len(plain.walls) < len(out.walls)


def test_beats_follow_bpm_changes(tmp_path):
    """Written at the beats the augmentation gives them, the walls come back at its times."""
    files = generate_map(4, difficulties=("Expert",), version="2", bpm=120.0, duration_s=40.0, bpm_change=True)
    plain = read_map(_write(tmp_path, files, "plain")).difficulty("Expert", "Standard")
    got = with_crouch_walls(plain, every_s=6.0, duration_s=1.0)
    new = got.walls.width == 4
    d = json.loads(files["ExpertStandard.dat"])
    d["_obstacles"] = [o for o in d["_obstacles"] if o["_width"] != 4] + [
        {"_time": float(b), "_lineIndex": 0, "_type": 1, "_duration": float(db), "_width": 4}
        for b, db in zip(got.walls.beat[new], got.walls.duration_beats[new])]
    back = read_map(_write(tmp_path, {**files, "ExpertStandard.dat": json.dumps(d).encode()}, "back"))
    w = back.difficulty("Expert", "Standard").walls
    np.testing.assert_allclose(w.time_s[w.width == 4], got.walls.time_s[new], atol=0.05)
    np.testing.assert_allclose(w.duration_s[w.width == 4], 1.0, atol=0.05)


def test_overlapping_or_empty_settings_are_refused(tmp_path):
    files = generate_map(1, difficulties=("Expert",), version="3", duration_s=20.0)
    diff = read_map(_write(tmp_path, files, "m")).difficulty("Expert", "Standard")
    with pytest.raises(InputError):
        with_crouch_walls(diff, every_s=1.0, duration_s=1.0)
    with pytest.raises(InputError):
        with_crouch_walls(diff, every_s=0.0)

"""Implausible values (BPM, song length, object counts) and the memory budget of large files."""

from __future__ import annotations

import json
import time
import tracemalloc
import zipfile

import pytest

from robosaber.errors import InputError
from robosaber.formats.maps import limits, read_map


def _info(bpm=120.0, fn="E.dat") -> dict:
    return {"_version": "2.0.0", "_songName": "S", "_beatsPerMinute": bpm,
            "_difficultyBeatmapSets": [{"_beatmapCharacteristicName": "Standard", "_difficultyBeatmaps": [
                {"_difficulty": "Expert", "_difficultyRank": 7, "_beatmapFilename": fn, "_noteJumpMovementSpeed": 16}]}]}


def _note(b: float) -> dict:
    return {"b": b, "x": 1, "y": 0, "c": 0, "d": 1}


def _folder(tmp_path, info: dict, diff: dict | bytes, name="m"):
    d = tmp_path / name
    d.mkdir()
    (d / "Info.dat").write_text(json.dumps(info))
    (d / "E.dat").write_bytes(diff if isinstance(diff, bytes) else json.dumps(diff).encode())
    return d


def _fails(path, *fragments):
    with pytest.raises(InputError) as ei:
        read_map(path)
    for f in fragments:
        assert f in str(ei.value), str(ei.value)
    return ei.value


@pytest.mark.parametrize("bpm", [1e-300, 1e300, 0.5, 20_000.0])
def test_info_bpm_outside_the_bounds_is_refused_naming_the_file_and_value(tmp_path, bpm):
    err = _fails(_folder(tmp_path, _info(bpm), {"version": "3.0.0", "colorNotes": [_note(1)]}), "Info.dat", f"BPM {bpm:g}", "outside 1-10000")
    assert err.source.endswith("Info.dat")


def test_bpm_beatsaver_would_refuse_is_read_with_a_warning(tmp_path):
    d = read_map(_folder(tmp_path, _info(5.0), {"version": "3.0.0", "colorNotes": [_note(1)]})).difficulty("Expert")
    assert any("BPM 5 is outside BeatSaver's 10-1000" in w for w in d.warnings)


def test_song_longer_than_a_day_is_refused(tmp_path):
    # 2 BPM (allowed) with an object at beat 3000: 25 hours into the song
    _fails(_folder(tmp_path, _info(2.0), {"version": "3.0.0", "colorNotes": [_note(3000)]}), "E.dat", "beyond 86400 s")
    v4 = {"version": "4.0.1", "song": {"title": "T"}, "audio": {"bpm": 120, "songDuration": 1e9},
          "difficultyBeatmaps": [{"characteristic": "Standard", "difficulty": "Expert", "beatmapDataFilename": "E.dat"}]}
    _fails(_folder(tmp_path, v4, {"version": "4.0.0"}, name="v4"), "songDuration", "beyond 86400 s")


def test_object_count_bound(tmp_path, monkeypatch):
    monkeypatch.setattr(limits, "MAX_OBJECTS", 100)
    ok = {"version": "3.0.0", "colorNotes": [_note(1 + k / 8) for k in range(60)], "bombNotes": [{"b": 20, "x": 0, "y": 0}] * 40}
    assert len(read_map(_folder(tmp_path, _info(), ok)).difficulty("Expert").notes) == 60
    over = dict(ok, obstacles=[{"b": 30, "d": 1, "x": 0, "y": 0, "w": 1, "h": 5}])
    _fails(_folder(tmp_path, _info(), over, name="over"), "E.dat", "101 notes, bombs, walls, arcs and chains (more than 100)")


def test_huge_difficulty_file_is_refused_before_parsing_within_a_memory_budget(tmp_path):
    """3.3 million tiny lighting events (26 MB raw, a few hundred kB zipped): refused up front."""
    n = 3_300_000
    body = b'{"version": "3.0.0", "colorNotes": [' + json.dumps(_note(1)).encode() + b'], "basicBeatmapEvents": ['
    body += b'{"b":1},' * (n - 1) + b'{"b":1}]}'
    z = tmp_path / "big.zip"
    with zipfile.ZipFile(z, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        zf.writestr("Info.dat", json.dumps(_info()))
        zf.writestr("E.dat", body)
    del body
    assert z.stat().st_size < 2_000_000
    tracemalloc.start()
    t0 = time.perf_counter()
    try:
        err = _fails(z, "E.dat", f"about {n + 2} JSON objects", "refused before parsing")
    finally:
        _, peak = tracemalloc.get_traced_memory()
        tracemalloc.stop()
    assert "memory" in err.problem
    assert time.perf_counter() - t0 < 30
    # the raw bytes (26 MB) and the zip buffers, never the ~1.3 GB a full parse would take
    assert peak < 150_000_000, peak

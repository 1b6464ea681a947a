"""Every class of bad map input raises InputError naming the file and the problem."""

from __future__ import annotations

import json
import struct
import zipfile

import pytest

from robosaber.errors import InputError
from robosaber.formats.maps import read_map


def _info(fn="E.dat", version="2.0.0", bpm=120, custom=None):
    bm = {"_difficulty": "Expert", "_difficultyRank": 7, "_beatmapFilename": fn, "_noteJumpMovementSpeed": 16}
    if custom is not None:
        bm["_customData"] = custom
    return {"_version": version, "_songName": "S", "_beatsPerMinute": bpm,
            "_difficultyBeatmapSets": [{"_beatmapCharacteristicName": "Standard", "_difficultyBeatmaps": [bm]}]}


NOTE = {"_time": 1, "_lineIndex": 0, "_lineLayer": 0, "_type": 0, "_cutDirection": 1}


def _v2(**over):
    return {"_version": "2.2.0", "_notes": [dict(NOTE, **over)]}


def _bytes(v) -> bytes:
    if isinstance(v, bytes):
        return v
    return (v if isinstance(v, str) else json.dumps(v)).encode()


def _folder(tmp_path, info, diff, extra=None, name="m"):
    d = tmp_path / name
    d.mkdir()
    (d / "Info.dat").write_bytes(_bytes(info))
    if diff is not None:
        (d / "E.dat").write_bytes(_bytes(diff))
    for k, v in (extra or {}).items():
        (d / k).write_bytes(_bytes(v))
    return d


def _fails(path, *fragments, **kw):
    with pytest.raises(InputError) as ei:
        read_map(path, **kw)
    msg = str(ei.value)
    for f in fragments:
        assert f in msg, msg
    return ei.value


@pytest.mark.parametrize(
    "diff, fragments",
    [
        (b'{"_version": "2.2.0", "_notes": [', ("E.dat", "malformed JSON")),
        (b'{"_version": "2.2.0", "_notes": [{"_time": NaN}]}', ("E.dat", "NaN")),
        (b'{"_version": "2.2.0", "_notes": [{"_time": Infinity}]}', ("E.dat", "Infinity")),
        (b'{"_version": "2.2.0", "_notes": [{"_time": 1e400, "_type": 0}]}', ("E.dat", "_time", "not a finite")),
        (b"[1, 2]", ("E.dat", "top level is a JSON list")),
        (b'{"_version": "2.2.0", "_notes": [{"_time": 1' + b"0" * 400 + b', "_type": 0}]}', ("_time", "not a finite number")),
        (b'{"_version": "2.2.0", "_notes": [{"_time": 1, "_type": 0, "_lineIndex": 1' + b"0" * 20 + b"}]}", ("out of range",)),
        (b"\xff\xfe\x00garbage", ("E.dat",)),
        (json.dumps({"_version": "2.9.0"}).encode(), ("E.dat", "unsupported difficulty version '2.9.0'")),
        (json.dumps({"version": "5.0.0"}).encode(), ("unsupported difficulty version '5.0.0'",)),
        (json.dumps({"_notes": []}).encode(), ("no _version",)),
        (json.dumps(_v2(_type=2)), ("_type 2",)),
        # off-grid positions are read (test_maps_offgrid.py); codes outside every known range are not
        (json.dumps(_v2(_cutDirection=9)), ("note 0 at beat 1 has cut direction 9, outside 0-8", "Mapping Extensions angle")),
        (json.dumps(_v2(_cutDirection=1500)), ("cut direction 1500",)),
        (json.dumps({"_version": "2.2.0", "_obstacles": [{"_time": 1, "_type": 5_000_000, "_lineIndex": 0, "_duration": 1, "_width": 1}]}),
         ("_obstacles[0]", "_type 5000000", "1000-4005000")),
        (json.dumps({"version": "3.0.0", "sliders": [{"c": 0, "b": 1, "x": 0, "y": 0, "d": 1, "tb": 2, "tx": 7, "ty": 0, "tc": 12, "m": 0}]}),
         ("arc 0", "tail cut direction 12")),
        (json.dumps({"version": "4.1.0", "njsEvents": [{"b": 1, "i": 2}], "njsEventData": [{"p": 0, "e": 0, "d": 2}]}),
         ("njsEvents[0]: i = 2 points outside njsEventData (1 rows)",)),
        (json.dumps({"version": "4.1.0", "njsEvents": [{"b": 1e300, "i": 0}], "njsEventData": [{"p": 0, "e": 0, "d": 2}]}),
         ("NJS event beat 1e+300 is beyond",)),
        (json.dumps(_v2(_lineIndex="1")), ("_lineIndex is '1', expected a number",)),
        (json.dumps(_v2(_lineIndex=1.5)), ("expected an integer",)),
        (json.dumps(_v2(_customData={"_position": [0, 0]})), ("Noodle Extensions",)),
        (json.dumps({"_version": "2.2.0", "_obstacles": [{"_time": 1, "_type": 7, "_lineIndex": 0, "_duration": 1, "_width": 1}]}),
         ("_type 7",)),
        (json.dumps({"version": "3.0.0", "colorNotes": [{"b": 1, "x": 0, "y": 0, "c": 0, "d": 1, "customData": {"coordinates": [0, 1]}}]}),
         ("Noodle Extensions",)),
        (json.dumps({"version": "3.0.0", "customData": {"fakeColorNotes": [{"b": 1}]}}), ("fakeColorNotes",)),
        (json.dumps({"version": "3.0.0", "colorNotes": [{"b": 1, "x": 0, "y": 0, "c": 2, "d": 1}]}), ("colour 2",)),
        (json.dumps({"version": "3.0.0", "burstSliders": [{"c": 0, "b": 1, "x": 0, "y": 0, "d": 1, "tb": 2, "tx": 0, "ty": 1, "sc": 3, "s": 0}]}),
         ("squish 0",)),
        (json.dumps({"version": "3.0.0", "colorNotes": {"b": 1}}), ("colorNotes is a dict, expected an array",)),
        (json.dumps({"version": "3.0.0", "colorNotes": [5]}), ("colorNotes[0] is a int, expected an object",)),
        (json.dumps({"version": "4.0.0", "colorNotes": [{"b": 1, "i": 3}], "colorNotesData": [{"x": 0, "y": 0, "c": 0, "d": 1}]}),
         ("colorNotes[0]: i = 3 points outside colorNotesData (1 rows)",)),
    ],
)
def test_bad_difficulty_files(tmp_path, diff, fragments):
    _fails(_folder(tmp_path, _info(), diff), *fragments)


@pytest.mark.parametrize(
    "info, fragments",
    [
        (b"{", ("Info.dat", "malformed JSON")),
        (_info(version="1.5.0"), ("unsupported Info version '1.5.0'",)),
        (_info(version="4.2.0"), ("unsupported Info version",)),
        (_info(bpm=0), ("_beatsPerMinute is 0.0, must be positive",)),
        (dict(_info(), _beatsPerMinute=None), ("_beatsPerMinute is missing",)),
        (_info(fn="Missing.dat"), ("Missing.dat", "is missing from the map")),
        (_info(fn="../E.dat"), ("not a plain file name",)),
        (_info(custom={"_requirements": ["Noodle Extensions"]}), ("requires Noodle Extensions",)),
        (dict(_info(), _difficultyBeatmapSets=[]), ("lists no difficulties",)),
        ({"_version": "2.0.0", "_beatsPerMinute": 120, "_difficultyBeatmapSets": [
            {"_beatmapCharacteristicName": "Standard", "_difficultyBeatmaps": [{"_difficulty": "Insane", "_beatmapFilename": "E.dat"}]}]},
         ("unknown difficulty 'Insane'",)),
    ],
)
def test_bad_info(tmp_path, info, fragments):
    _fails(_folder(tmp_path, info, _v2()), *fragments)


def test_missing_info_and_path(tmp_path):
    d = tmp_path / "empty"
    d.mkdir()
    _fails(d, "no Info.dat")
    _fails(tmp_path / "nope.zip", "no such map")


def test_v4_audio_problems(tmp_path):
    info = {"version": "4.0.0", "audio": {"bpm": 120, "audioDataFilename": "AudioData.dat"},
            "difficultyBeatmaps": [{"characteristic": "Standard", "difficulty": "Expert", "beatmapDataFilename": "E.dat"}]}
    diff = {"version": "4.0.0"}
    _fails(_folder(tmp_path, info, diff), "AudioData.dat", "missing")
    bad = {"version": "4.0.0", "songFrequency": 44100, "bpmData": [{"si": 0, "ei": 100, "sb": 4, "eb": 4}]}
    _fails(_folder(tmp_path, info, diff, {"AudioData.dat": bad}, name="b"), "AudioData.dat", "end beat 4 is not after start beat 4")


def _zip(path, members: dict[str, bytes]):
    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        for k, v in members.items():
            zf.writestr(k, v)
    return path


def test_zip_slip_rejected(tmp_path):
    ok = {"Info.dat": json.dumps(_info()).encode(), "E.dat": json.dumps(_v2()).encode()}
    for evil in ("../evil.dat", "/abs.dat", "a/../../b.dat", "C:/x.dat", "a\\..\\b.dat"):
        z = _zip(tmp_path / "slip.zip", {**ok, evil: b"x"})
        _fails(z, "unsafe zip member")


def test_zip_bomb_and_size_caps(tmp_path):
    big = json.dumps({"_version": "2.2.0", "_notes": [], "_pad": " " * 5_000_000}).encode()
    z = _zip(tmp_path / "bomb.zip", {"Info.dat": json.dumps(_info()).encode(), "E.dat": big})
    assert z.stat().st_size < 100_000  # highly compressible
    _fails(z, "E.dat", "limit 1000000", max_file_bytes=1_000_000)
    _fails(z, "exceed 2000000 bytes uncompressed in total", max_total_bytes=2_000_000)
    # a folder file over the limit
    _fails(_folder(tmp_path, _info(), big, name="big"), "larger than 1000000 bytes", max_file_bytes=1_000_000)
    assert read_map(z).difficulty("Expert").filename == "E.dat"


def test_zip_with_lying_size_header(tmp_path):
    """A central directory that under-states a member's size neither bypasses the cap nor escapes as a crash."""
    big = json.dumps({"_version": "2.2.0", "_notes": [], "_pad": " " * 3_000_000}).encode()
    z = _zip(tmp_path / "lie.zip", {"Info.dat": json.dumps(_info()).encode(), "E.dat": big})
    data = bytearray(z.read_bytes())
    cd = [i for i in range(len(data)) if data[i : i + 4] == b"PK\x01\x02"][1]  # E.dat's central entry
    struct.pack_into("<I", data, cd + 24, 1000)
    z.write_bytes(bytes(data))
    err = _fails(z, "E.dat", max_file_bytes=1_000_000)
    assert "cannot read" in err.problem or "malformed JSON" in err.problem


def test_not_a_zip_and_ambiguous_names(tmp_path):
    junk = tmp_path / "junk.zip"
    junk.write_bytes(b"PK\x03\x04 this is not a zip")
    _fails(junk, "not a readable zip")
    info = json.dumps(_info()).encode()
    z = _zip(tmp_path / "amb.zip", {"Info.dat": info, "E.dat": json.dumps(_v2()).encode(), "e.DAT": b"{}"})
    read_map(z)  # exact-case match wins
    z2 = _zip(tmp_path / "amb2.zip", {"Info.dat": json.dumps(_info(fn="e.dat")).encode(), "E.dat": b"{}", "E.DAT": b"{}"})
    _fails(z2, "ambiguous")


def test_corrupt_member_data(tmp_path):
    z = _zip(tmp_path / "c.zip", {"Info.dat": json.dumps(_info()).encode(), "E.dat": json.dumps(_v2()).encode() * 50})
    data = bytearray(z.read_bytes())
    i = data.index(b"E.dat") + 5  # local header name end: the compressed stream follows
    for k in range(i + 2, i + 40):
        data[k] ^= 0x5A
    z.write_bytes(bytes(data))
    _fails(z, "c.zip")


@pytest.mark.parametrize(
    "diff, fragment",
    [
        ({"_version": "2.2.0", "_notes": [dict(NOTE, _time=1e300)]}, "beyond"),
        ({"version": "3.0.0", "bpmEvents": [{"b": 0, "m": 1e-320}], "colorNotes": [{"b": 1e5, "x": 0, "y": 0, "c": 0, "d": 1}]},
         "BPM event 0 at beat 0 sets BPM"),
        ({"version": "3.0.0", "bpmEvents": [{"b": 0, "m": 1e-305}], "colorNotes": [{"b": 1e5, "x": 0, "y": 0, "c": 0, "d": 1}]},
         "outside 0.01-1e+06"),
        ({"version": "3.0.0", "bpmEvents": [{"b": 0, "m": 0.02}], "colorNotes": [{"b": 1e5, "x": 0, "y": 0, "c": 0, "d": 1}]},
         "is beyond 86400 s"),
    ],
)
def test_absurd_beats_and_tempo(tmp_path, diff, fragment):
    _fails(_folder(tmp_path, _info(), diff), "E.dat", fragment)


def test_chain_link_explosion_rejected(tmp_path):
    chain = {"c": 0, "b": 1, "x": 0, "y": 0, "d": 1, "tb": 2, "tx": 0, "ty": 1, "sc": 10_000, "s": 1}
    _fails(_folder(tmp_path, _info(), {"version": "3.0.0", "burstSliders": [chain] * 101}), "links (more than 1000000)")

"""BSOR v1 reader and writer: real replays, synthetic quirks, corrupt inputs."""

from __future__ import annotations

import struct

import numpy as np
import pytest

from robosaber.errors import InputError
from robosaber.formats.bsor import FRAME_DTYPE, read_bsor, write_bsor
from robosaber.game.recording import EVENT_BAD, EVENT_BOMB, EVENT_GOOD, EVENT_MISS, FLAG_STRING_LENGTH_QUIRK, NoteEvents
from robosaber.synthetic.recording import make_synthetic_recording

# (relative path, frames, good, bad, miss, bombs, heights, score, map hash, platform)
REAL = [
    ("metaguard-xror/sample1.bsor", 27931, 1641, 2, 2, 0, 0, 1406415,
     "91D7A2BD6068A7E647492195C5A2A074796EE801", "steam"),
    ("metaguard-xror/sample2.bsor", 26556, 2867, 5, 11, 0, 3892, 2375176,
     "657D3FB7D1D0BFDE96CAACFF43EBC4C7CE970DAD", "oculus"),
    ("metaguard-simsaber/naughty-little-demon/replay.bsor", None, 21, 0, 0, 0, 0, 11766,
     "AE17294E266BF34F7B3D2A3F40329347F072AACC", "steam"),
    ("metaguard-simsaber/as-it-was/replay.bsor", None, 241, 0, 0, 0, 0, 209992,
     "E200F38322473F9A777D38432D002338928B2598", "steam"),
    ("metaguard-simsaber/king-for-a-day/replay.bsor", None, 1317, 4, 9, 2, 0, 1107043,
     "67B7AE187626B78F5C6EEAAE0C78FA5B2C61D2CA", "oculus"),
    ("metaguard-simsaber/bang/replay.bsor", None, 406, 0, 0, 0, 0, 352363,
     "8D0EDFBE3A32BABADF699BDB1937A1C0CAE1DBDC", "steam"),
]  # fmt: skip


def _assert_notes_equal(a: NoteEvents, b: NoteEvents) -> None:
    assert len(a) == len(b)
    for col in NoteEvents.COLUMNS:
        np.testing.assert_array_equal(getattr(a, col), getattr(b, col), err_msg=col)
    assert a.raw_blocks == b.raw_blocks


@pytest.mark.parametrize("case", REAL, ids=[c[0] for c in REAL])
def test_real_replays_read_with_readme_facts(real_data, case):
    rel, frames, good, bad, miss, bombs, heights, score, map_hash, platform = case
    data = (real_data / rel).read_bytes()
    rec = read_bsor(data, rel)
    if frames is not None:
        assert rec.frame_count == frames
    counts = [rec.notes.count(k) for k in (EVENT_GOOD, EVENT_BAD, EVENT_MISS, EVENT_BOMB)]
    assert counts == [good, bad, miss, bombs]
    assert len(rec.heights) == heights
    assert rec.stored_score == score
    assert rec.map_hash == map_hash
    assert rec.platform == platform
    assert rec.source == "bsor"
    # Placeholders at t = 0 are kept raw; time never goes backwards after them.
    t = rec.frames[:, 0]
    assert t[0] == 0.0 and np.all(np.diff(t[t > 0]) >= 0)
    # Note events are in event-time order and cut details exist exactly for non-garbage cuts.
    assert np.all(np.diff(rec.notes.event_time) >= 0)
    cut = np.isin(rec.notes.event_type, (EVENT_GOOD, EVENT_BAD)) & ~rec.notes.garbage
    assert np.isfinite(rec.notes.cut_distance_to_center[cut]).all()
    assert np.isnan(rec.notes.cut_distance_to_center[~cut]).all()
    # saberType 0 = left: left-saber good cuts happen mostly left of centre (x < 0).
    good_rows = rec.notes.event_type == EVENT_GOOD
    left = good_rows & (rec.notes.saber_type == 0)
    assert np.median(rec.notes.cut_point[left, 0]) < np.median(rec.notes.cut_point[good_rows & ~left, 0])
    # read -> write reproduces the file byte for byte
    assert write_bsor(rec) == data


def test_hash_suffix_and_quest_quirks(real_data):
    bang = read_bsor((real_data / "metaguard-simsaber/bang/replay.bsor").read_bytes(), "bang")
    assert bang.song_hash.endswith("_1677a (BrightKnight - Bang!)")
    assert bang.map_hash == "8D0EDFBE3A32BABADF699BDB1937A1C0CAE1DBDC"
    quest = read_bsor((real_data / "metaguard-xror/sample2.bsor").read_bytes(), "sample2")
    good = quest.notes.event_type == EVENT_GOOD
    assert quest.notes.saber_speed_repaired[good].all()
    assert 0 < np.median(quest.notes.saber_speed[good]) < 100  # m/s after repair, not ~1.1e9
    bad = quest.notes.event_type == EVENT_BAD
    assert quest.notes.garbage[bad].all() and not quest.notes.garbage[~bad].any()
    assert all(len(b) == 72 for b in quest.notes.raw_blocks.values())
    assert len(quest.notes.raw_blocks) == int(bad.sum())
    assert "saber_speed_repaired" in quest.qc_flags and "garbage_bad_cut_blocks" in quest.qc_flags
    # a Quest player name with an emoji stores its UTF-8 byte length (C++ mod)
    kfad = read_bsor((real_data / "metaguard-simsaber/king-for-a-day/replay.bsor").read_bytes(), "k")
    assert kfad.player_name.startswith("NSGolova") and not kfad.player_name.isascii()
    assert kfad.platform == "oculus" and FLAG_STRING_LENGTH_QUIRK not in kfad.qc_flags


@pytest.mark.parametrize("platform", ["steam", "oculus"])
def test_synthetic_round_trip(platform):
    rec = make_synthetic_recording(seed=3, platform=platform)
    data = write_bsor(rec)
    back = read_bsor(data, "synthetic.bsor")
    np.testing.assert_array_equal(back.frames, rec.frames)
    np.testing.assert_array_equal(back.frame_fps, rec.frame_fps)
    _assert_notes_equal(back.notes, rec.notes)
    for name in ("wall_id", "energy", "time", "spawn_time"):
        np.testing.assert_array_equal(getattr(back.walls, name), getattr(rec.walls, name))
    np.testing.assert_array_equal(back.heights.height, rec.heights.height)
    np.testing.assert_array_equal(back.pauses.duration, rec.pauses.duration)
    for name in ("user_id", "song_name", "difficulty", "difficulty_rank", "mode", "modifiers",
                 "stored_score", "timestamp", "map_hash", "platform", "app_version", "game_version"):
        assert getattr(back, name) == getattr(rec, name), name
    assert back.recording_id == "synthetic"
    assert write_bsor(back) == data


def test_optional_sections_6_and_7_independent():
    base = make_synthetic_recording(seed=1)
    offsets = np.arange(14, dtype=np.float32).reshape(2, 7) / 10
    custom = {"reesabers:tricks-replay": b"\x00\x01\x02", "HeartBeatQuest": b"{\"bpm\": 120}"}
    for with_offsets, with_custom in [(True, False), (False, True), (True, True)]:
        base.saber_offsets = offsets if with_offsets else None
        base.custom_data = custom if with_custom else {}
        back = read_bsor(write_bsor(base), "s")
        if with_offsets:
            np.testing.assert_array_equal(back.saber_offsets, offsets)
        else:
            assert back.saber_offsets is None
        assert back.custom_data == (custom if with_custom else {})
    # custom data (7) before saber offsets (6) also parses
    base.saber_offsets, base.custom_data = None, custom
    data = write_bsor(base) + b"\x06" + offsets.tobytes()
    back = read_bsor(data, "s")
    np.testing.assert_array_equal(back.saber_offsets, offsets)
    assert back.custom_data == custom


def test_trailing_bytes_are_flagged_not_fatal():
    rec = make_synthetic_recording(seed=2)
    back = read_bsor(write_bsor(rec) + b"\x09\x00\x00", "s")
    assert any(f.startswith("bsor_trailing_bytes") for f in back.qc_flags)


def test_string_length_quirk_with_utf16_prefixes():
    """The C# writer's UTF-16 length prefixes under-count non-ASCII text; the reader recovers it."""
    rec = make_synthetic_recording(seed=4)
    rec.player_name = "Jürgen 日本 🤔"
    rec.song_name = "Déjà vu — ライブ"
    rec.mapper = "Ñandú"
    data = write_bsor(rec, string_lengths="utf16")
    # the prefix really is the UTF-16 length, shorter than the UTF-8 byte count
    raw = rec.player_name.encode("utf-8")
    at = data.index(raw)
    assert struct.unpack_from("<i", data, at - 4)[0] == len(rec.player_name.encode("utf-16-le")) // 2 < len(raw)
    back = read_bsor(data, "quirk.bsor")
    assert (back.player_name, back.song_name, back.mapper) == (rec.player_name, rec.song_name, rec.mapper)
    assert back.platform == rec.platform and back.difficulty == rec.difficulty
    assert FLAG_STRING_LENGTH_QUIRK in back.qc_flags
    # byte-length prefixes (a correct writer) read as well, without the flag
    good = read_bsor(write_bsor(rec, string_lengths="utf8"), "utf8.bsor")
    assert good.player_name == rec.player_name and FLAG_STRING_LENGTH_QUIRK not in good.qc_flags


def test_signed_ids_and_bomb_ids():
    rec = make_synthetic_recording(seed=5)
    bombs = rec.notes.event_type == EVENT_BOMB
    rec.notes.note_id[bombs] = -1
    back = read_bsor(write_bsor(rec), "s")
    assert (back.notes.note_id[bombs] == -1).all()


def test_corrupt_inputs_raise_input_error_with_offset():
    data = write_bsor(make_synthetic_recording(seed=6))
    with pytest.raises(InputError, match="bad magic"):
        read_bsor(b"\x00\x00\x00\x00" + data[4:], "m.bsor")
    with pytest.raises(InputError, match="truncated"):
        read_bsor(data[: len(data) // 2], "t.bsor")
    with pytest.raises(InputError, match="truncated"):
        read_bsor(data[:3], "t3.bsor")
    # corrupt the frames tag (first byte after the Info section)
    rec = read_bsor(data, "ok")
    info_end = data.index(b"\x01" + struct.pack("<i", rec.frame_count))
    broken = data[:info_end] + b"\x04" + data[info_end + 1 :]
    with pytest.raises(InputError, match=rf"wrong section tag 4, expected 1 at byte offset {info_end}"):
        read_bsor(broken, "tag.bsor")
    notes_at = info_end + 5 + FRAME_DTYPE.itemsize * rec.frame_count  # the note section's tag
    assert data[notes_at] == 2
    with pytest.raises(InputError) as err:
        read_bsor(data[: notes_at - 7], "cut.bsor")  # inside the frames
    assert err.value.source == "cut.bsor" and "offset" in err.value.problem


def test_mutated_files_raise_only_input_error():
    """Truncations and random byte changes give InputError or a recording, never another error; a
    file cut after the note events is a recording flagged ``bsor_truncated``, any earlier cut an error."""
    rec = make_synthetic_recording(seed=13, n_frames=60, n_notes=10)
    data = write_bsor(rec)
    notes_end = data.rindex(b"\x03" + struct.pack("<i", len(rec.walls)))
    rng = np.random.default_rng(0)
    cuts = sorted(set(rng.integers(0, len(data), 150).tolist()) | set(range(0, 400, 3)) | {notes_end, len(data) - 1})
    for cut in cuts:
        if cut < notes_end:
            with pytest.raises(InputError):
                read_bsor(data[:cut], "t")
        else:
            got = read_bsor(data[:cut], "t")
            assert any(f.startswith("bsor_truncated:") for f in got.qc_flags), cut
            assert len(got.notes) == len(rec.notes)
    for _ in range(300):
        buf = bytearray(data)
        for pos in rng.integers(0, len(buf), int(rng.integers(1, 6))):
            buf[pos] = int(rng.integers(0, 256))
        try:
            read_bsor(bytes(buf), "m")
        except InputError:
            pass


@pytest.mark.parametrize("cut_in", ["walls", "heights", "pauses", "saber offsets", "custom data"])
def test_a_file_cut_after_the_notes_keeps_what_was_read_with_a_flag(cut_in):
    """Frames and notes whole: the recording is kept, flagged ``bsor_truncated:<section>``, with the
    sections before the cut intact and the later ones empty."""
    rec = make_synthetic_recording(seed=21)
    rec.saber_offsets = np.arange(14, dtype=np.float32).reshape(2, 7)
    rec.custom_data = {"k": b"value"}
    data = write_bsor(rec)
    whole = read_bsor(data, "whole.bsor")
    assert not any(f.startswith("bsor_truncated") for f in whole.qc_flags)
    # where each tail section starts: its tag byte followed by its count (or, for offsets, its floats)
    tails = {"walls": data.rindex(b"\x03" + struct.pack("<i", len(rec.walls))),
             "heights": data.rindex(b"\x04" + struct.pack("<i", len(rec.heights))),
             "pauses": data.rindex(b"\x05" + struct.pack("<i", len(rec.pauses))),
             "saber offsets": data.rindex(b"\x06" + rec.saber_offsets.tobytes()[:8]),
             "custom data": data.rindex(b"\x07" + struct.pack("<i", 1))}
    cut = read_bsor(data[: tails[cut_in] + 3], "cut.bsor")
    assert f"bsor_truncated:{cut_in}" in cut.qc_flags
    np.testing.assert_array_equal(cut.frames, whole.frames)
    np.testing.assert_array_equal(cut.notes.note_id, whole.notes.note_id)
    order = ["walls", "heights", "pauses", "saber offsets", "custom data"]
    before = order[: order.index(cut_in)]
    assert (len(cut.walls) == len(whole.walls)) == ("walls" in before)
    assert (cut.saber_offsets is not None) == ("saber offsets" in before)
    assert cut.custom_data == {}  # custom data is the last section: a cut anywhere loses it


def test_a_file_cut_inside_the_notes_is_still_rejected():
    rec = make_synthetic_recording(seed=22)
    data = write_bsor(rec)
    walls_at = data.rindex(b"\x03" + struct.pack("<i", len(rec.walls)))
    with pytest.raises(InputError, match="truncated file"):
        read_bsor(data[: walls_at - 20], "notes-cut.bsor")

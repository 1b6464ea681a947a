"""XROR reader and writer: real samples, BSOR agreement, format drift, corrupt inputs."""

from __future__ import annotations

import datetime as dt

import bson
import fpzip
import numpy as np
import pytest

from robosaber.errors import InputError, NotBeatSaberError
from robosaber.formats.bsor import read_bsor, write_bsor
from robosaber.formats.xror import fpzip_decompress_checked, read_xror, write_xror
from robosaber.game.recording import (
    EVENT_BAD,
    EVENT_GOOD,
    FLAG_FPZIP_FALLBACK_ROWS,
    FLAG_NO_STORED_SCORE,
    FLAG_RUNTIME_API_SWAPPED,
    NoteEvents,
)
from robosaber.synthetic.recording import make_synthetic_recording


def _assert_same_play(a, b) -> None:
    np.testing.assert_array_equal(a.frames, b.frames)
    assert len(a.notes) == len(b.notes)
    for col in NoteEvents.COLUMNS:
        np.testing.assert_array_equal(getattr(a.notes, col), getattr(b.notes, col), err_msg=col)
    assert a.notes.raw_blocks == b.notes.raw_blocks
    np.testing.assert_array_equal(a.heights.height, b.heights.height)
    np.testing.assert_array_equal(a.heights.time, b.heights.time)
    for name in ("map_hash", "difficulty", "mode", "modifiers", "stored_score", "platform",
                 "tracking_system", "user_id", "timestamp", "jump_distance", "height", "left_handed"):
        assert getattr(a, name) == getattr(b, name), name


@pytest.mark.parametrize("name", ["sample1", "sample2"])
def test_xror_and_bsor_versions_agree(real_data, name):
    bsor_bytes = (real_data / f"metaguard-xror/{name}.bsor").read_bytes()
    xror_bytes = (real_data / f"metaguard-xror/{name}.xror").read_bytes()
    b = read_bsor(bsor_bytes, name)
    x = read_xror(xror_bytes, f"{name}.xror")
    assert x.source == "xror" and x.recording_id == name
    _assert_same_play(b, x)
    np.testing.assert_array_equal(b.frame_fps, x.frame_fps)
    # the reference layout: our writer reproduces the public files byte for byte ...
    assert write_xror(b, add_order=(name == "sample2")) == xror_bytes
    # ... and XROR -> BSOR gives back the original BSOR (fps, order and garbage present)
    assert write_bsor(x) == bsor_bytes


def test_sample_facts(real_data):
    x1 = read_xror((real_data / "metaguard-xror/sample1.xror").read_bytes(), "s1")
    assert x1.frame_count == 27931
    assert [x1.notes.count(k) for k in range(4)] == [1641, 2, 2, 0]
    assert x1.map_hash == "91D7A2BD6068A7E647492195C5A2A074796EE801" and x1.difficulty_rank == 9
    assert x1.game_version == "1.27.0" and x1.app_version == "1.27.0_3631158313"
    assert x1.mod_version == "0.5.4" and x1.headset == "VIVE Pro 2"
    x2 = read_xror((real_data / "metaguard-xror/sample2.xror").read_bytes(), "s2")
    assert len(x2.heights) == 3892 and len(x2.notes) == 2883
    assert x2.notes.garbage[x2.notes.event_type == EVENT_BAD].all()
    assert x2.jump_distance == 21.0 and x2.height == 0.0


def test_tilt_brush_rejected(real_data):
    data = (real_data / "metaguard-xror/tiltbrush-sample.xror").read_bytes()
    with pytest.raises(NotBeatSaberError, match="327140.*Tilt Brush"):
        read_xror(data, "tilt.xror")


def test_converted_bsor_round_trip():
    rec = make_synthetic_recording(seed=7, platform="oculus")
    back = read_xror(write_xror(rec), "synthetic-7.xror")
    _assert_same_play(rec, back)
    assert back.recording_id == "synthetic-7"
    assert write_bsor(back) == write_bsor(rec)
    # without order and fps the reader still recovers event order (by time) and frames
    plain = read_xror(write_xror(rec, add_order=False, add_fps=False, add_garbage=False), "p")
    assert plain.frame_fps is None
    np.testing.assert_array_equal(plain.notes.note_id, rec.notes.note_id)
    assert plain.notes.garbage[plain.notes.event_type == EVENT_BAD].all() and not plain.notes.raw_blocks
    assert write_xror(rec, include_id=True) != write_xror(rec)
    assert read_xror(write_xror(rec, include_id=True), "whatever.xror").recording_id == rec.recording_id


def _doc(rec) -> dict:
    return bson.decode(write_xror(rec))


def test_activity_field_variants():
    rec = make_synthetic_recording(seed=8)
    doc = _doc(rec)
    act = doc["info"]["software"]["activity"]
    act["difficulty"] = 9
    act["songHash"] = rec.map_hash.lower() + "_suffix"
    act["leftHanded"] = "True"
    act["modifiers"] = "DA,FS"
    del act["score"], act["mode"], act["jumpDistance"]
    doc["info"]["timestamp"] = "1700000123"
    back = read_xror(bson.encode(doc), "v.xror")
    assert (back.difficulty, back.difficulty_rank) == ("ExpertPlus", 9)
    assert back.map_hash == rec.map_hash
    assert back.left_handed is True
    assert back.modifiers == ["DA", "FS"]
    assert back.mode == "Standard" and back.stored_score is None and back.jump_distance is None
    assert FLAG_NO_STORED_SCORE in back.qc_flags
    assert back.timestamp == 1700000123
    act["leftHanded"] = False
    act["difficulty"] = "Hard"
    assert read_xror(bson.encode(doc), "v").left_handed is False
    assert read_xror(bson.encode(doc), "v").difficulty_rank == 5


def test_early_format_swapped_runtime_api_and_no_saber_type():
    rec = make_synthetic_recording(seed=9)
    doc = _doc(rec)
    sw = doc["info"]["software"]
    sw["runtime"], sw["api"] = "OpenVR", "steam"
    gc = next(e for e in doc["events"] if e["id"] == "gc")
    drop = gc["attr"].index("saberType") - 15  # position within the otherData rows
    gc["attr"].remove("saberType")
    for row in gc["otherData"]:
        del row[drop]
    back = read_xror(bson.encode(doc), "early.xror")
    assert (back.platform, back.tracking_system) == ("steam", "OpenVR")
    assert FLAG_RUNTIME_API_SWAPPED in back.qc_flags
    good = back.notes.event_type == EVENT_GOOD
    assert (back.notes.saber_type[good] == -1).all()
    np.testing.assert_array_equal(back.notes.before_cut_rating, rec.notes.before_cut_rating)


def test_minus_one_fallback_rows_dropped():
    rec = make_synthetic_recording(seed=10)
    doc = _doc(rec)
    pad = np.full(rec.frames.shape, -1, np.float32)
    doc["frames"] = bson.Binary(fpzip.compress(np.vstack([rec.frames, pad, pad])))
    m = next(e for e in doc["events"] if e["id"] == "m")
    floats = fpzip.decompress(m["floatData"])[0, 0]
    m["floatData"] = bson.Binary(fpzip.compress(np.vstack([floats, -np.ones_like(floats)])))
    back = read_xror(bson.encode(doc), "fallback.xror")
    np.testing.assert_array_equal(back.frames, rec.frames)
    np.testing.assert_array_equal(back.notes.note_id, rec.notes.note_id)
    assert FLAG_FPZIP_FALLBACK_ROWS in back.qc_flags


def test_timestamp_is_utc():
    rec = make_synthetic_recording(seed=11)
    doc = _doc(rec)
    assert doc["info"]["timestamp"] == dt.datetime.fromtimestamp(rec.timestamp, dt.timezone.utc).replace(tzinfo=None)


def test_corrupt_inputs():
    rec = make_synthetic_recording(seed=12)
    data = write_xror(rec)
    with pytest.raises(InputError, match="BSON"):
        read_xror(data[:-10], "trunc.xror")
    with pytest.raises(InputError, match="BSON"):
        read_xror(b"\x10\x00\x00\x00garbage-garbage!", "junk.xror")
    doc = bson.decode(data)
    blob = bytes(doc["frames"])
    for bad, why in [
        (blob[: len(blob) // 2], "truncated"),
        (blob[:-3], "truncated"),
        (b"fpy)" + bytes(64), "header"),
        (b"fpy)" + np.random.default_rng(0).bytes(500), "fpzip"),
        (b"nope" + blob[4:], "not an fpzip"),
    ]:
        doc["frames"] = bson.Binary(bad)
        with pytest.raises(InputError, match=why):
            read_xror(bson.encode(doc), "bad-fpzip.xror")
    doc["frames"] = bson.Binary(fpzip.compress(np.zeros((5, 9), np.float32)))
    with pytest.raises(InputError, match="22"):
        read_xror(bson.encode(doc), "cols.xror")


def test_checked_decompress_matches_fpzip():
    arr = np.random.default_rng(1).normal(size=(333, 22)).astype(np.float32)
    blob = fpzip.compress(arr)
    np.testing.assert_array_equal(fpzip_decompress_checked(blob, "x", "y")[0, 0], arr)


def test_mutated_documents_raise_only_input_error():
    """Random structural damage gives InputError or a recording, never another error or a crash."""
    rec = make_synthetic_recording(seed=14, n_frames=60, n_notes=10)
    rng = np.random.default_rng(1)
    base = bson.decode(write_xror(rec))
    junk = ["x", 7, None, [1], {"a": 1}, b"fpy)\x00", 2.5, True]
    paths = [("info",), ("info", "software"), ("info", "software", "app"), ("info", "software", "activity"),
             ("info", "hardware", "devices"), ("info", "user"), ("events",), ("frames",),
             ("info", "software", "activity", "difficulty"), ("info", "software", "activity", "score")]
    for path in paths:
        for value in junk:
            doc = bson.decode(bson.encode(base))
            node = doc
            for key in path[:-1]:
                node = node[key]
            node[path[-1]] = value
            try:
                read_xror(bson.encode(doc), "j")
            except InputError:
                pass
    for k in range(len(base["events"])):
        for field in ("attr", "floatData", "otherData"):
            for value in junk:
                doc = bson.decode(bson.encode(base))
                doc["events"][k][field] = value
                try:
                    read_xror(bson.encode(doc), "e")
                except InputError:
                    pass
    data = write_xror(rec)
    for _ in range(200):
        buf = bytearray(data)
        for pos in rng.integers(0, len(buf), int(rng.integers(1, 4))):
            buf[pos] = int(rng.integers(0, 256))
        try:
            read_xror(bytes(buf), "m")
        except InputError:
            pass


def test_decoder_crash_is_contained(monkeypatch):
    """A decoder that kills its process (fpzip does on some corrupt bodies) becomes an InputError."""
    import os
    import signal

    import robosaber.formats.xror as xror_mod

    if not xror_mod.ISOLATE_FPZIP:
        pytest.skip("no fork on this platform")
    blob = fpzip.compress(np.ones((10, 22), np.float32))
    monkeypatch.setattr(xror_mod, "_decode_into", lambda padded, out: os.kill(os.getpid(), signal.SIGSEGV))
    with pytest.raises(InputError, match="decoder died with signal 11"):
        xror_mod.fpzip_decompress_checked(blob, "crash.xror", "frames", isolate=True)
    monkeypatch.undo()
    out = xror_mod.fpzip_decompress_checked(blob, "ok.xror", "frames", isolate=True)
    np.testing.assert_array_equal(out[0, 0], np.ones((10, 22), np.float32))
    np.testing.assert_array_equal(xror_mod.fpzip_decompress_checked(blob, "ok", "f", isolate=False), out)


def test_a_truncated_xror_says_where_it_ends(real_data):
    """A cut XROR is named as a truncated BSON document with its announced and actual sizes, by the
    XROR reader and by the content-sniffing entry point (not 'neither a BSOR nor a BSON document')."""
    from robosaber.formats.recording import read_recording

    data = (real_data / "metaguard-xror" / "sample1.xror").read_bytes()
    for cut in (len(data) // 3, len(data) - 1):
        for reader in (read_xror, read_recording):
            with pytest.raises(InputError, match=rf"truncated XROR \(BSON\) document.*{len(data)} bytes.*ends after {cut} bytes"):
                reader(data[:cut], "cut.xror")
    with pytest.raises(InputError, match="neither a BSOR file"):
        read_recording(b"hello, this is not a recording at all", "junk.bin")

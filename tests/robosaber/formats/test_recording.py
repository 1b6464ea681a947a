"""The common Recording model: dispatch, normalisation helpers, quality control, arrow tables."""

from __future__ import annotations

import numpy as np
import pyarrow as pa
import pytest

from robosaber.errors import InputError, NotBeatSaberError
from robosaber.formats.bsor import write_bsor
from robosaber.formats.qc import qc_check, qc_read
from robosaber.formats.recording import (
    corrupt_saber_speed,
    normalise_difficulty,
    normalise_hash,
    parse_modifiers,
    read_recording,
    repair_saber_speed,
    sniff_source,
)
from robosaber.formats.xror import write_xror
from robosaber.game.recording import EVENT_BAD, EVENT_GOOD, EVENT_MISS, NoteEvents
from robosaber.motion.types import Motion3p
from robosaber.synthetic.recording import make_synthetic_recording
from schemas.replays import REPLAY_EVENTS_SCHEMA, REPLAY_MOTION_SCHEMA, REPLAYS_SCHEMA
from stages.ingest_replays import recording_tables


def test_dispatch_on_content(tmp_path):
    rec = make_synthetic_recording(seed=1)
    b, x = write_bsor(rec), write_xror(rec)
    assert sniff_source(b) == "bsor" and sniff_source(x) == "xror" and sniff_source(b"hello") == ""
    # the extension does not matter, the content does
    (tmp_path / "a.xror").write_bytes(b)
    (tmp_path / "b.bin").write_bytes(x)
    assert read_recording(tmp_path / "a.xror").source == "bsor"
    got = read_recording(tmp_path / "b.bin")
    assert got.source == "xror" and got.recording_id == "b"
    assert read_recording(x, "mem.xror", recording_id="r1").recording_id == "r1"
    with pytest.raises(InputError, match="neither"):
        read_recording(b"\x00" * 64, "zeros.bin")
    with pytest.raises(InputError, match="cannot read"):
        read_recording(tmp_path / "missing.bsor")


def test_normalisation_helpers():
    raw = "8d0edfbe3a32babadf699bdb1937a1c0cae1dbdc_1677a (X)"
    assert normalise_hash(raw) == "8D0EDFBE3A32BABADF699BDB1937A1C0CAE1DBDC"
    assert normalise_hash("custom_level_xyz") == ""
    assert normalise_difficulty(9) == ("ExpertPlus", 9)
    assert normalise_difficulty("7") == ("Expert", 7)
    assert normalise_difficulty("Hard") == ("Hard", 5)
    assert normalise_difficulty("Weird") == ("Weird", 0)
    assert parse_modifiers("DA,FS") == ["DA", "FS"] and parse_modifiers("") == []


def test_saber_speed_repair_is_invertible():
    real = np.array([40.0, 27.3, 12.5, 3.2], np.float32)
    stored = real.view(np.int32).astype(np.float32)  # the Quest bug: int bits written as float
    eligible = np.ones(4, bool)
    fixed, mask = repair_saber_speed(stored, eligible)
    assert mask.all()
    np.testing.assert_allclose(fixed, real, rtol=1e-4)
    np.testing.assert_array_equal(corrupt_saber_speed(fixed, mask), stored)
    ok, mask2 = repair_saber_speed(real, eligible)  # plausible speeds are left alone
    assert not mask2.any() and np.array_equal(ok, real)


def test_note_events_take_keeps_raw_blocks():
    ev = NoteEvents.empty(3)
    ev.raw_blocks = {2: b"x" * 72}
    assert ev.take(np.array([2, 0])).raw_blocks == {0: b"x" * 72}
    both = NoteEvents.concat([ev, ev])
    assert len(both) == 6 and both.raw_blocks == {2: b"x" * 72, 5: b"x" * 72}


def test_qc_check_quarantine_and_soft_flags():
    rec = make_synthetic_recording(seed=2, n_frames=3000)
    assert qc_check(rec).ok and qc_check(rec).soft == []
    short = make_synthetic_recording(seed=2, n_frames=500)
    assert qc_check(short).quarantine == ["too_short:500<2048"]
    assert qc_check(short, min_frames=100).ok
    bad = make_synthetic_recording(seed=2, n_frames=3000)
    bad.frames[100, 5] = np.nan
    assert "nan_or_inf" in qc_check(bad).quarantine
    back = make_synthetic_recording(seed=2, n_frames=3000)
    back.frames[200, 0] = back.frames[100, 0]
    assert "non_monotonic_time" in qc_check(back).quarantine
    zero = make_synthetic_recording(seed=2, n_frames=3000)
    zero.frames[200, 0] = 0.0
    assert "non_monotonic_time" in qc_check(zero).quarantine
    soft = make_synthetic_recording(seed=2, n_frames=3000)
    soft.modifiers, soft.mode = ["DA", "FS"], "OneSaber"
    soft.stored_score += 1
    result = qc_check(soft)
    assert result.ok and result.soft == ["modifiers:DA,FS", "mode:OneSaber", "score_mismatch"]


def test_qc_read(real_data):
    rec, res = qc_read(real_data / "metaguard-xror/tiltbrush-sample.xror")
    assert rec is None and res.quarantine[0].startswith("unreadable: not Beat Saber")
    rec, res = qc_read(real_data / "metaguard-xror/sample2.xror")
    assert rec is not None and res.ok
    assert "saber_speed_repaired" in res.soft and "garbage_bad_cut_blocks" in res.soft
    rec, res = qc_read(b"junk", "junk.bin")
    assert rec is None and res.quarantine[0].startswith("unreadable")
    with pytest.raises(NotBeatSaberError):
        read_recording(real_data / "metaguard-xror/tiltbrush-sample.xror")


def test_recording_tables_synthetic():
    rec = make_synthetic_recording(seed=3, n_frames=600)
    tables = recording_tables(rec)
    assert tables["replays"].schema == REPLAYS_SCHEMA
    assert tables["replay_events"].schema == REPLAY_EVENTS_SCHEMA
    assert tables["replay_motion"].schema == REPLAY_MOTION_SCHEMA
    row = tables["replays"].to_pylist()[0]
    assert row["recomputed_score"] == row["stored_score"] == rec.stored_score
    assert row["frame_count"] == 600 and row["synthetic"] is True
    assert row["fps"] == pytest.approx(90, rel=1e-3)
    assert (row["n_good"], row["n_bad"], row["n_miss"], row["n_bombs"], row["n_wall_hits"]) == (
        rec.notes.count(EVENT_GOOD), rec.notes.count(EVENT_BAD), rec.notes.count(EVENT_MISS), 1, 1,
    )
    ev = tables["replay_events"]
    assert ev.num_rows == len(rec.notes)
    types = ev.column("event_type").to_numpy()
    dist = ev.column("cut_distance_to_center")
    assert dist.null_count == int(np.isin(types, [2, 3]).sum())
    np.testing.assert_array_equal(ev.column("note_id").to_numpy(), rec.notes.note_id)
    mo = tables["replay_motion"]
    motion = Motion3p.from_pose27(np.stack(mo.column("pose").to_numpy(zero_copy_only=False)))
    assert mo.num_rows == len(motion) > 0
    t = mo.column("t").to_numpy()
    np.testing.assert_allclose(np.diff(t), 1 / 60, atol=1e-9)


def test_recording_tables_real(real_data):
    rec = read_recording(real_data / "metaguard-xror/sample1.xror")
    tables = recording_tables(rec, normalize_height=True, recenter=True)
    row = tables["replays"].to_pylist()[0]
    assert row["stored_score"] == row["recomputed_score"] == 1406415
    assert (row["n_good"], row["n_bad"], row["n_miss"]) == (1641, 2, 2)
    assert row["frame_count"] == 27931 and 80 < row["fps"] < 100
    pose = np.stack(tables["replay_motion"].column("pose").to_numpy(zero_copy_only=False))
    assert np.median(pose[:, 2]) == pytest.approx(1.5044, abs=1e-4)  # head z after normalisation
    assert isinstance(tables["replay_motion"].column("pose").type, pa.FixedSizeListType)
    bad = tables["replay_events"].filter(pa.compute.equal(tables["replay_events"].column("event_type"), EVENT_BAD))
    assert bad.num_rows == 2 and bad.column("direction_ok").null_count == 0

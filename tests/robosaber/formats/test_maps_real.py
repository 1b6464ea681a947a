"""The real v2 maps of MetaGuard/SimSaber: object counts, BeatSaver hashes, timing against the replays."""

from __future__ import annotations

import json
import struct
from pathlib import Path

import numpy as np
import pytest

from robosaber.formats.maps import map_tables, read_map
from robosaber.game.mirror import mirror_difficulty
from robosaber.game.objects import NoteKind

MAPS = ("naughty-little-demon", "as-it-was", "king-for-a-day", "bang")
HASH_PREFIXES = {
    "naughty-little-demon": "AE17294E",
    "as-it-was": "E200F383",
    "bang": "8D0EDFBE",
    "king-for-a-day": "67B7AE187626B78F5C6EEAAE0C78FA5B2C61D2CA",
}


def _replay_hash(bsor: Path) -> str:
    """The BSOR info hash field (10th string after magic, version and the info tag)."""
    data = bsor.read_bytes()
    assert data[:4] == b"\x69\x3d\x2d\x44" and data[5] == 0
    pos = 6
    for _k in range(10):
        (n,) = struct.unpack_from("<i", data, pos)
        s = data[pos + 4 : pos + 4 + n].decode("utf-8", "replace")
        pos += 4 + n
    return s[:40].upper()


@pytest.fixture(scope="module")
def maps(real_data: Path):
    root = real_data / "metaguard-simsaber"
    return {name: (root / name, read_map(root / name / "map")) for name in MAPS}


@pytest.mark.parametrize("name", MAPS)
def test_counts_equal_raw_json(maps, name):
    folder, m = maps[name]
    for d in m.difficulties:
        raw = json.loads((folder / "map" / d.filename).read_bytes())
        n_notes = sum(1 for o in raw["_notes"] if o["_type"] in (0, 1))
        n_bombs = sum(1 for o in raw["_notes"] if o["_type"] == 3)
        assert int(np.sum(d.notes.kind == NoteKind.NOTE)) == n_notes
        assert len(d.bombs) == n_bombs
        assert len(d.walls) == len(raw["_obstacles"])
        assert np.all(np.diff(d.notes.time_s) >= 0) and np.all(np.diff(d.walls.time_s) >= 0)
        assert d.is_standard
        assert d.n_out_of_grid == _independent_off_grid_v2(raw)
        # no NJS events in v2: every object keeps the difficulty's NJS
        assert np.all(d.notes.njs == d.njs) and np.all(d.walls.njs == d.njs)


def _independent_off_grid_v2(raw: dict) -> int:
    """Objects off the 4x3 grid counted in a v2 file's JSON (these maps use no Mapping Extensions values)."""
    n = sum(1 for o in raw["_notes"] if not (0 <= o["_lineIndex"] <= 3 and 0 <= o["_lineLayer"] <= 2))
    for o in raw["_obstacles"]:
        assert o["_type"] in (0, 1, 2) and abs(o["_lineIndex"]) < 1000 and abs(o["_width"]) < 1000
        layer, height = {0: (0, 5), 1: (2, 3)}.get(o["_type"], (o.get("_lineLayer", 0), o.get("_height", 0)))
        left, right = sorted((o["_lineIndex"], o["_lineIndex"] + o["_width"]))
        n += not (left >= 0 and right <= 4 and 0 <= layer <= 2 and 0 <= height <= 5)
    return n


@pytest.mark.parametrize("name", MAPS)
def test_hash_equals_replay(maps, name):
    folder, m = maps[name]
    replay = _replay_hash(folder / "replay.bsor")
    assert m.hash == replay
    assert m.hash.startswith(HASH_PREFIXES[name])


def test_editor_bpm_changes_ignored(maps):
    folder, m = maps["king-for-a-day"]
    assert m.bpm == 226
    for d in m.difficulties:
        np.testing.assert_allclose(d.notes.time_s, d.notes.beat * 60 / 226, rtol=0, atol=1e-12)
        assert any("_BPMChanges ignored" in w for w in d.warnings)


def test_metadata_and_jump(maps):
    _, m = maps["as-it-was"]
    assert m.song_name == "As It Was" and m.info_version == "2.0.0" and not m.synthetic
    # Negative NJS offsets are kept and applied.
    assert any(d.njs_offset < 0 for d in m.difficulties)
    t = map_tables(m)
    assert t["maps"].num_rows == 1 and t["difficulties"].num_rows == len(m.difficulties)
    rows = t["difficulties"].to_pylist()
    assert all(r["reaction_time_s"] > 0 and r["jump_distance_m"] > 0 for r in rows)


def test_map_tables_nulls_and_max_score(maps):
    _, m = maps["king-for-a-day"]
    t = map_tables(m)
    obj = t["map_objects"]
    walls = obj.filter(np.asarray(obj["kind"].to_pylist()) == "wall")
    notes = obj.filter(np.asarray(obj["kind"].to_pylist()) == "note")
    assert walls.num_rows == 26 and walls["colour"].null_count == walls.num_rows
    assert notes["width"].null_count == notes.num_rows and notes["note_id"].null_count == 0
    ep = [r for r in t["difficulties"].to_pylist() if r["difficulty"] == "ExpertPlus"][0]
    # 1330 plain notes: 920 N - 7245; the replay's stored 1,107,043 is 91.0 % of it.
    assert ep["max_score"] == 920 * 1330 - 7245
    assert round(1107043 / ep["max_score"], 3) == 0.910


def test_duration_is_last_object_end(maps):
    _, m = maps["as-it-was"]
    ends = []
    for d in m.difficulties:
        ends += [d.notes.time_s.max(), (d.walls.time_s + d.walls.duration_s).max()]
    assert m.duration_s == pytest.approx(max(ends))


def test_note_times_and_ids_equal_bsor(maps):
    """BSOR spawnTime of each note equals the map's t(b); the note-id multisets agree (docs/map-formats.md section 7.4)."""
    bsor = pytest.importorskip("robosaber.formats.bsor")
    for name in MAPS:
        folder, m = maps[name]
        rec = bsor.read_bsor((folder / "replay.bsor").read_bytes(), str(folder / "replay.bsor"))
        d = m.difficulty(rec.difficulty, rec.mode or "Standard")
        if rec.left_handed:
            d = mirror_difficulty(d)
        ev = rec.notes
        sel = ev.event_type != 3
        assert sorted(d.notes.note_id.tolist()) == sorted(ev.note_id[sel].tolist())
        ours = np.sort(d.notes.time_s.astype(np.float32))
        theirs = np.sort(ev.spawn_time[sel])
        # float32 in the replay: one ulp at ~200 s is 1.5e-5 s.
        np.testing.assert_allclose(ours, theirs, rtol=0, atol=3e-5)

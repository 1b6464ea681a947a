"""Hand-written fixtures for each format detail: v4 index lookup, combined scoring types, tempo sources,
file-name rules and the hash rules."""

from __future__ import annotations

import hashlib
import json
import zipfile

import numpy as np
import pytest

from robosaber.formats.maps import read_map
from robosaber.game.objects import NoteKind, ScoringType, note_id


def _dump(o) -> bytes:
    return json.dumps(o).encode()


def _info_v2(files: dict[str, str], bpm=120.0, version="2.0.0", **extra) -> bytes:
    return _dump(
        {
            "_version": version, "_songName": "S", "_songSubName": "", "_songAuthorName": "A", "_levelAuthorName": "M",
            "_beatsPerMinute": bpm, **extra,
            "_difficultyBeatmapSets": [
                {"_beatmapCharacteristicName": "Standard", "_difficultyBeatmaps": [
                    {"_difficulty": d, "_difficultyRank": r, "_beatmapFilename": f, "_noteJumpMovementSpeed": 16,
                     "_noteJumpStartBeatOffset": 0}
                    for (d, f), r in zip(files.items(), (1, 3, 5, 7, 9))]}
            ],
        }
    )


def _write(tmp_path, files: dict[str, bytes], name="map"):
    d = tmp_path / name
    d.mkdir()
    for k, v in files.items():
        (d / k).write_bytes(v)
    return d


def _info_v4(beatmaps: list[dict], bpm=120.0, audio_file="AudioData.dat") -> bytes:
    return _dump(
        {
            "version": "4.0.1",
            "song": {"title": "T", "subTitle": "ST", "author": "Au"},
            "audio": {"songFilename": "song.ogg", "songDuration": 30.0, "audioDataFilename": audio_file, "bpm": bpm},
            "difficultyBeatmaps": beatmaps,
        }
    )


def _bm(diff, fn, light="Lights.dat"):
    return {"characteristic": "Standard", "difficulty": diff, "beatmapAuthors": {"mappers": ["X", "Y"]},
            "noteJumpMovementSpeed": 18, "noteJumpStartBeatOffset": -0.5, "beatmapDataFilename": fn,
            "lightshowDataFilename": light}


V4_DIFF = {
    "version": "4.1.0",
    # Data rows deliberately NOT in object order: row 2 is used first, row 0 twice.
    "colorNotes": [{"b": 1, "r": 0, "i": 2}, {"b": 2, "r": 0, "i": 0}, {"b": 3, "r": 0, "i": 0}, {"b": 4, "r": 0, "i": 1}],
    "colorNotesData": [{"x": 1, "y": 0, "c": 0, "d": 1, "a": 0}, {"x": 2, "y": 2, "c": 1, "d": 0, "a": 15},
                       {"x": 3, "y": 1, "c": 1, "d": 8, "a": 0}],
    "bombNotes": [{"b": 5, "r": 0, "i": 1}, {"b": 6, "r": 0, "i": 1}],
    "bombNotesData": [{"x": 0, "y": 0}, {"x": 3, "y": 2}],
    "obstacles": [{"b": 7, "r": 0, "i": 0}],
    "obstaclesData": [{"d": 2, "x": 0, "y": 2, "w": 4, "h": 3}],
    # arc from the note at beat 2 (row 0) to beat 3 (row 0)
    "arcs": [{"hb": 2, "tb": 3, "hr": 0, "tr": 0, "hi": 0, "ti": 0, "ai": 0}],
    "arcsData": [{"m": 1, "tm": 1, "a": 2}],
    # chain from the note at beat 4 (row 1), 3 slices
    "chains": [{"hb": 4, "tb": 4.5, "hr": 0, "tr": 0, "i": 1, "ci": 0}],
    "chainsData": [{"tx": 2, "ty": 0, "c": 3, "s": 0.5}],
}
AUDIO = {"version": "4.0.0", "songChecksum": "", "songSampleCount": 1_323_000, "songFrequency": 44100,
         # 120 BPM for beats 0-4 (2 s), then 240 BPM
         "bpmData": [{"si": 0, "ei": 88200, "sb": 0, "eb": 4}, {"si": 88200, "ei": 705_600, "sb": 4, "eb": 60}],
         "lufsData": []}


def _v4_map(tmp_path):
    files = {
        "Info.dat": _info_v4([_bm("Expert", "E.dat"), _bm("ExpertPlus", "EP.dat")]),
        "E.dat": _dump(V4_DIFF),
        "EP.dat": _dump(V4_DIFF),
        "AudioData.dat": _dump(AUDIO),
        "Lights.dat": _dump({"version": "4.0.0"}),
    }
    return _write(tmp_path, files), files


def test_v4_index_lookup_and_regions(tmp_path):
    folder, files = _v4_map(tmp_path)
    m = read_map(folder)
    assert m.info_version == "4.0.1" and m.mapper == "X, Y" and m.duration_s == 30.0 and m.song_sub_name == "ST"
    d = m.difficulty("Expert")
    n = d.notes
    notes = n.kind == NoteKind.NOTE
    assert n.lane[notes].tolist() == [3, 1, 1, 2]
    assert n.direction[notes].tolist() == [8, 1, 1, 0]
    assert n.angle[notes].tolist() == [0, 0, 0, 15]
    assert d.bombs.lane.tolist() == [3, 3] and d.bombs.layer.tolist() == [2, 2]
    assert (d.walls.layer[0], d.walls.height[0], d.walls.width[0]) == (2, 3, 4)
    # regions: beats 0-4 at 120 BPM, then 240
    np.testing.assert_allclose(n.time_s[notes], [0.5, 1.0, 1.5, 2.0])
    assert d.walls.time_s[0] == pytest.approx(2 + 3 * 0.25)
    assert d.walls.duration_s[0] == pytest.approx(0.5)
    assert d.arcs[0].mid_anchor == 2 and d.chains[0].slice_count == 3 and d.chains[0].squish == 0.5
    assert (d.njs, d.njs_offset) == (18, -0.5)
    assert not any("disagree" in w for w in d.warnings)


def test_v4_hash_rule(tmp_path):
    folder, files = _v4_map(tmp_path)
    expect = hashlib.sha1(
        files["Info.dat"] + files["AudioData.dat"] + files["E.dat"] + files["Lights.dat"] + files["EP.dat"] + files["Lights.dat"]
    ).hexdigest().upper()
    assert read_map(folder).hash == expect


def test_v2_hash_rule_with_zip_in_single_folder_and_lowercase_info(tmp_path):
    diff = _dump({"_version": "2.2.0", "_notes": [{"_time": 1, "_lineIndex": 0, "_lineLayer": 0, "_type": 0, "_cutDirection": 1}]})
    info = _info_v2({"Expert": "Expert.dat"})
    zp = tmp_path / "m.zip"
    with zipfile.ZipFile(zp, "w") as zf:
        zf.writestr("Song Folder/info.dat", info)
        zf.writestr("Song Folder/EXPERT.DAT", diff)  # name differs in case from Info's
        zf.writestr("__MACOSX/Song Folder/._info.dat", b"\x00\x05")
    m = read_map(zp)
    assert m.hash == hashlib.sha1(info + diff).hexdigest().upper()
    assert len(m.difficulty("Expert").notes) == 1


def test_combined_scoring_types_v3(tmp_path):
    notes = [
        {"b": 1, "x": 1, "y": 0, "c": 0, "d": 1},   # arc A head + chain head -> ChainHeadArcHead
        {"b": 3, "x": 1, "y": 1, "c": 0, "d": 0},   # arc A tail + arc B head -> ArcHeadArcTail
        {"b": 5, "x": 1, "y": 0, "c": 0, "d": 1},   # arc B tail + chain head -> ChainHeadArcTail
        {"b": 6, "x": 3, "y": 2, "c": 1, "d": 0},   # arc C head -> ArcHead
        {"b": 7, "x": 2, "y": 0, "c": 1, "d": 1},   # arc C tail + arc D head + chain head -> ChainHeadArcHeadArcTail
        {"b": 9, "x": 2, "y": 2, "c": 1, "d": 0},   # arc D tail -> ArcTail
        {"b": 11, "x": 3, "y": 0, "c": 1, "d": 1},  # tail of the arc that starts on the last chain's tail
    ]
    def arc(b, x, y, tb, tx, ty, c):
        return {"c": c, "b": b, "x": x, "y": y, "d": 1, "tb": tb, "tx": tx, "ty": ty, "tc": 0, "m": 0}
    doc = {
        "version": "3.3.0",
        "colorNotes": notes,
        "sliders": [arc(1, 1, 0, 3, 1, 1, 0), arc(3, 1, 1, 5, 1, 0, 0), arc(6, 3, 2, 7, 2, 0, 1), arc(7, 2, 0, 9, 2, 2, 1)],
        "burstSliders": [
            {"c": 0, "b": 1, "x": 1, "y": 0, "d": 1, "tb": 1.5, "tx": 1, "ty": 1, "sc": 3, "s": 1},
            {"c": 0, "b": 5, "x": 1, "y": 0, "d": 1, "tb": 5.5, "tx": 0, "ty": 0, "sc": 2, "s": 1},
            {"c": 1, "b": 7, "x": 2, "y": 0, "d": 1, "tb": 7.5, "tx": 2, "ty": 1, "sc": 2, "s": 1},
            # a chain whose tail starts an arc: its last link is ChainLinkArcHead
            {"c": 1, "b": 10, "x": 0, "y": 0, "d": 1, "tb": 10.5, "tx": 3, "ty": 0, "sc": 3, "s": 1},
        ],
    }
    doc["sliders"].append(arc(10.5, 3, 0, 11, 3, 0, 1))
    doc["colorNotes"].append({"b": 10, "x": 0, "y": 0, "c": 1, "d": 1})
    folder = _write(tmp_path, {"Info.dat": _info_v2({"Expert": "E.dat"}, version="2.1.0"), "E.dat": _dump(doc)})
    d = read_map(folder).difficulty("Expert")
    n = d.notes
    by_beat = {float(b): int(s) for b, s, k in zip(n.beat, n.scoring_type, n.kind) if k == NoteKind.NOTE}
    assert by_beat == {
        1.0: ScoringType.CHAIN_HEAD_ARC_HEAD, 3.0: ScoringType.ARC_HEAD_ARC_TAIL, 5.0: ScoringType.CHAIN_HEAD_ARC_TAIL,
        7.0: ScoringType.CHAIN_HEAD_ARC_HEAD_ARC_TAIL, 9.0: ScoringType.ARC_TAIL, 11.0: ScoringType.ARC_TAIL,
        10.0: ScoringType.CHAIN_HEAD, 6.0: ScoringType.ARC_HEAD,
    }
    links = n.kind == NoteKind.CHAIN_LINK
    assert links.sum() == 2 + 1 + 1 + 2
    link_rows = sorted(zip(n.beat[links].tolist(), n.scoring_type[links].tolist(), n.note_id[links].tolist()))
    assert link_rows[0] == (1.25, ScoringType.CHAIN_LINK, note_id(7, 1, 0, 0, 8))
    # the last link sits at the chain's tail (lane 3), the others at its head (lane 0)
    assert link_rows[-1] == (10.5, ScoringType.CHAIN_LINK_ARC_HEAD, note_id(10, 3, 0, 1, 8))
    assert link_rows[-2] == (10.25, ScoringType.CHAIN_LINK, note_id(7, 0, 0, 1, 8))
    assert (1.5, ScoringType.CHAIN_LINK, note_id(7, 1, 1, 0, 8)) in link_rows
    assert all("match no colour note" not in w for w in d.warnings)
    assert d.difficulty == "Expert" and len(d.arcs) == 5 and len(d.chains) == 4


def test_v2_type100_events_only_from_2_5(tmp_path):
    notes = [{"_time": 8, "_lineIndex": 0, "_lineLayer": 0, "_type": 0, "_cutDirection": 1}]
    events = [{"_time": 4, "_type": 100, "_value": 0, "_floatValue": 240}]
    new = _dump({"_version": "2.5.0", "_notes": notes, "_events": events})
    old = _dump({"_version": "2.2.0", "_notes": notes, "_events": events})
    m = read_map(_write(tmp_path, {"Info.dat": _info_v2({"Hard": "new.dat", "Expert": "old.dat"}), "new.dat": new, "old.dat": old}))
    assert m.difficulty("Hard").notes.time_s[0] == pytest.approx(2 + 1)
    e = m.difficulty("Expert")
    assert e.notes.time_s[0] == pytest.approx(4)
    assert any("ignored" in w for w in e.warnings)


def test_v2_6_free_walls_arcs_and_wall_types(tmp_path):
    doc = {
        "_version": "2.6.0",
        "_notes": [{"_time": 1, "_lineIndex": 1, "_lineLayer": 0, "_type": 0, "_cutDirection": 1},
                   {"_time": 2, "_lineIndex": 1, "_lineLayer": 1, "_type": 0, "_cutDirection": 0}],
        "_obstacles": [
            {"_time": 0, "_lineIndex": 0, "_type": 0, "_duration": 1, "_width": 1},
            {"_time": 1, "_lineIndex": 0, "_type": 1, "_duration": 1, "_width": 4},
            {"_time": 2, "_lineIndex": 2, "_type": 2, "_duration": 1, "_width": 2, "_lineLayer": 1, "_height": 2},
        ],
        "_sliders": [{"_colorType": 0, "_headTime": 1, "_headLineIndex": 1, "_headLineLayer": 0, "_headCutDirection": 1,
                      "_tailTime": 2, "_tailLineIndex": 1, "_tailLineLayer": 1, "_tailCutDirection": 0,
                      "_sliderMidAnchorMode": 1}],
    }
    d = read_map(_write(tmp_path, {"Info.dat": _info_v2({"Expert": "E.dat"}), "E.dat": _dump(doc)})).difficulty("Expert")
    assert list(zip(d.walls.layer.tolist(), d.walls.height.tolist(), d.walls.width.tolist())) == [(0, 5, 1), (2, 3, 4), (1, 2, 2)]
    assert d.notes.scoring_type.tolist() == [ScoringType.ARC_HEAD, ScoringType.ARC_TAIL]
    assert d.arcs[0].mid_anchor == 1


def test_v3_bpm_events_and_bpminfo_disagreement(tmp_path):
    doc = {"version": "3.0.0", "bpmEvents": [{"b": 0, "m": 60}],
           "colorNotes": [{"b": 2, "x": 0, "y": 0, "c": 0, "d": 1, "a": 0}]}
    bpminfo = {"_version": "2.0.0", "_songSampleCount": 441000, "_songFrequency": 44100,
               "_regions": [{"_startSampleIndex": 0, "_endSampleIndex": 441000, "_startBeat": 0, "_endBeat": 20}]}
    m = read_map(_write(tmp_path, {"Info.dat": _info_v2({"Expert": "E.dat"}), "E.dat": _dump(doc), "BPMInfo.dat": _dump(bpminfo)}))
    d = m.difficulty("Expert")
    assert d.notes.time_s[0] == pytest.approx(2.0)  # the event at beat 0 overrides Info's 120
    assert any("disagree" in w for w in d.warnings)
    # BPMInfo is not part of the v2 hash
    assert m.hash == hashlib.sha1(_info_v2({"Expert": "E.dat"}) + _dump(doc)).hexdigest().upper()


def test_song_time_offset_recorded_not_applied(tmp_path):
    doc = _dump({"_version": "2.0.0", "_notes": [{"_time": 4, "_lineIndex": 0, "_lineLayer": 0, "_type": 0, "_cutDirection": 1}]})
    m = read_map(_write(tmp_path, {"Info.dat": _info_v2({"Expert": "E.dat"}, _songTimeOffset=0.5), "E.dat": doc}))
    assert m.song_time_offset == 0.5
    d = m.difficulty("Expert")
    assert d.notes.time_s[0] == pytest.approx(2.0)
    assert any("_songTimeOffset" in w for w in d.warnings)


def test_missing_fields_default_to_zero_with_warning(tmp_path):
    doc = _dump({"_version": "2.0.0", "_notes": [{"_time": 4, "_type": 1, "_cutDirection": 1}]})
    d = read_map(_write(tmp_path, {"Info.dat": _info_v2({"Expert": "E.dat"}), "E.dat": doc})).difficulty("Expert")
    assert (d.notes.lane[0], d.notes.layer[0]) == (0, 0)
    assert any("_lineIndex" in w for w in d.warnings)


def test_njs_fallback_and_non_standard(tmp_path):
    info = json.loads(_info_v2({"ExpertPlus": "E.dat"}))
    bm = info["_difficultyBeatmapSets"][0]
    bm["_beatmapCharacteristicName"] = "OneSaber"
    bm["_difficultyBeatmaps"][0].update(_difficulty="ExpertPlus", _noteJumpMovementSpeed=0)
    doc = _dump({"_version": "2.0.0", "_notes": []})
    m = read_map(_write(tmp_path, {"Info.dat": _dump(info), "E.dat": doc}))
    d = m.difficulty("ExpertPlus", "OneSaber")
    assert d.njs == 16 and not d.is_standard
    assert any("fallback" in w for w in d.warnings)


def test_folder_with_single_inner_folder_and_table_schemas(tmp_path):
    from robosaber.formats.maps import DIFFICULTIES_SCHEMA, MAP_OBJECTS_SCHEMA, MAPS_SCHEMA, map_tables

    diff = _dump({"_version": "2.2.0", "_notes": [{"_time": 1, "_lineIndex": 0, "_lineLayer": 0, "_type": 0, "_cutDirection": 1}],
                  "_obstacles": [{"_time": 2, "_lineIndex": 3, "_type": 0, "_duration": 1, "_width": 1}]})
    outer = tmp_path / "outer"
    _write(outer.parent, {}, name="outer")
    _write(outer, {"info.DAT": _info_v2({"Expert": "E.dat"}), "E.dat": diff}, name="Song (Mapper)")
    m = read_map(outer)
    t = map_tables(m)
    assert t["maps"].schema == MAPS_SCHEMA and t["difficulties"].schema == DIFFICULTIES_SCHEMA
    assert t["map_objects"].schema == MAP_OBJECTS_SCHEMA
    assert t["map_objects"]["kind"].to_pylist() == ["note", "wall"]

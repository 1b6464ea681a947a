"""Objects off the 4x3 grid, Mapping Extensions precise placement and v4.1 NJS events.

Every hand-written map here is counted twice: by the reader (``Difficulty.n_out_of_grid``, the lake's
``difficulties`` and ``map_objects`` rows) and independently, straight from the JSON written to disk
(``_independent_*`` below, which decode nothing through the project's code).
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from robosaber.formats.maps import map_tables, read_map
from robosaber.game.objects import NoteKind, lane_positions, layer_positions, wall_sizes


def _dump(o) -> bytes:
    return json.dumps(o).encode()


def _write(tmp_path, files: dict[str, bytes], name="map"):
    d = tmp_path / name
    d.mkdir()
    for k, v in files.items():
        (d / k).write_bytes(v)
    return d


def _info_v2(fn: str, njs=16.0, bpm=120.0, requirements=()) -> bytes:
    bm = {"_difficulty": "ExpertPlus", "_difficultyRank": 9, "_beatmapFilename": fn, "_noteJumpMovementSpeed": njs,
          "_noteJumpStartBeatOffset": 0, "_customData": {"_requirements": list(requirements)}}
    return _dump({"_version": "2.0.0", "_songName": "S", "_beatsPerMinute": bpm,
                  "_difficultyBeatmapSets": [{"_beatmapCharacteristicName": "Standard", "_difficultyBeatmaps": [bm]}]})


def _info_v4(njs: float, bpm=120.0) -> bytes:
    bms = [{"characteristic": "Standard", "difficulty": d, "beatmapAuthors": {"mappers": ["X"]}, "noteJumpMovementSpeed": njs,
            "noteJumpStartBeatOffset": 0, "beatmapDataFilename": f"{d}.dat", "lightshowDataFilename": "L.dat"}
           for d in ("Expert", "ExpertPlus")]
    return _dump({"version": "4.0.1", "song": {"title": "T"},
                  "audio": {"songFilename": "s.ogg", "songDuration": 60.0, "audioDataFilename": "AudioData.dat", "bpm": bpm},
                  "difficultyBeatmaps": bms})


AUDIO_120 = {"version": "4.0.0", "songFrequency": 44100, "bpmData": [{"si": 0, "ei": 44100 * 60, "sb": 0, "eb": 120}]}


# -- independent decoding of the raw JSON (Mapping Extensions README conventions), no project code --
def _lane(v):
    return v / 1000 - 1 if v >= 1000 else v / 1000 + 1 if v <= -1000 else v


def _layer(v):
    return v / 1000 - 1 if abs(v) >= 1000 else v


def _width(v):
    return (v - 1000) / 1000 if v >= 1000 else (v + 1000) / 1000 if v <= -1000 else v


def _height(v):
    return (v - 1000) / 1000 if v >= 1000 else (v + 2000) / 1000 if v <= -1000 else v


def _cell_off(x, y) -> bool:
    lx, ly = _lane(x), _layer(y)
    return not (lx in (0, 1, 2, 3) and ly in (0, 1, 2))


def _wall_off(x, y, w, h) -> bool:
    lx, ly, ww, hh = _lane(x), _layer(y), _width(w), _height(h)
    whole = all(float(v).is_integer() for v in (lx, ly, ww, hh))
    left, right = min(lx, lx + ww), max(lx, lx + ww)
    return not (whole and left >= 0 and right <= 4 and ly in (0, 1, 2) and 0 <= hh <= 5)


def _independent_v3(doc: dict) -> int:
    n = sum(_cell_off(o["x"], o["y"]) for o in doc.get("colorNotes", []) + doc.get("bombNotes", []))
    n += sum(_wall_off(o["x"], o["y"], o["w"], o["h"]) for o in doc.get("obstacles", []))
    n += sum(_cell_off(o["x"], o["y"]) or _cell_off(o["tx"], o["ty"]) for o in doc.get("sliders", []) + doc.get("burstSliders", []))
    return n


def _independent_v4(doc: dict) -> int:
    nd, bd, wd = doc["colorNotesData"], doc["bombNotesData"], doc["obstaclesData"]
    n = sum(_cell_off(nd[o["i"]]["x"], nd[o["i"]]["y"]) for o in doc["colorNotes"])
    n += sum(_cell_off(bd[o["i"]]["x"], bd[o["i"]]["y"]) for o in doc["bombNotes"])
    n += sum(_wall_off(*(wd[o["i"]][k] for k in "xywh")) for o in doc["obstacles"])
    return n


# -- v3: vanilla off-grid objects (editors put walls at lanes -1, 4 and further) --
V3_OFFGRID = {
    "version": "3.2.0",
    "colorNotes": [{"b": 1, "x": 0, "y": 0, "c": 0, "d": 1}, {"b": 2, "x": 4, "y": 1, "c": 1, "d": 0},
                   {"b": 3, "x": -1, "y": 3, "c": 0, "d": 8}],
    "bombNotes": [{"b": 4, "x": 1, "y": 1}, {"b": 5, "x": 1, "y": -1}],
    "obstacles": [{"b": 6, "d": 1, "x": 4, "y": 0, "w": 1, "h": 5}, {"b": 6, "d": 1, "x": -1, "y": 0, "w": 1, "h": 5},
                  {"b": 7, "d": 1, "x": 2, "y": 0, "w": 3, "h": 5}, {"b": 8, "d": 1, "x": 0, "y": 2, "w": 4, "h": 3},
                  {"b": 9, "d": 1, "x": 1, "y": 0, "w": 2, "h": 7}],
    "sliders": [{"c": 0, "b": 1, "x": 0, "y": 0, "d": 1, "tb": 3, "tx": -1, "ty": 3, "tc": 0, "m": 0}],
}


def test_v3_off_grid_objects_are_read_with_their_real_positions_and_counted(tmp_path):
    folder = _write(tmp_path, {"Info.dat": _info_v2("E.dat"), "E.dat": _dump(V3_OFFGRID)})
    d = read_map(folder).difficulty("ExpertPlus")
    assert d.n_out_of_grid == _independent_v3(V3_OFFGRID) == 8
    notes = d.notes
    assert notes.lane.tolist() == [0, 4, -1] and notes.layer.tolist() == [0, 1, 3]
    assert d.bombs.layer.tolist() == [1, -1]
    w = d.walls
    assert w.lane.tolist() == [4, -1, 2, 0, 1] and w.height.tolist() == [5, 5, 5, 3, 7]
    assert any("8 objects sit off the 4x3 grid" in x for x in d.warnings)
    t = map_tables(read_map(folder))
    assert t["difficulties"]["n_out_of_grid"].to_pylist() == [8]
    objs = t["map_objects"].to_pydict()
    walls = [i for i, k in enumerate(objs["kind"]) if k == "wall"]
    assert [objs["lane"][i] for i in walls] == [4, -1, 2, 0, 1]


# -- v2: negative lanes (vanilla walls), Mapping Extensions precise notes, walls and angles --
V2_ME = {
    "_version": "2.0.0",
    "_notes": [
        {"_time": 1, "_lineIndex": 1500, "_lineLayer": 2500, "_type": 0, "_cutDirection": 1},  # lane 0.5, layer 1.5
        {"_time": 2, "_lineIndex": -2000, "_lineLayer": 0, "_type": 1, "_cutDirection": 1090},  # lane -1, 90 deg clockwise
        {"_time": 3, "_lineIndex": 2, "_lineLayer": 1, "_type": 3, "_cutDirection": 0},  # a bomb on the grid
        {"_time": 4, "_lineIndex": 3, "_lineLayer": 0, "_type": 1, "_cutDirection": 2090},  # a dot turned 90
    ],
    "_obstacles": [
        {"_time": 5, "_lineIndex": -1, "_type": 0, "_duration": 1, "_width": 1},  # vanilla lane -1
        {"_time": 6, "_lineIndex": 1000, "_type": 1, "_duration": 1, "_width": 1500},  # precise lane 0, 0.5 lanes wide
        {"_time": 7, "_lineIndex": 0, "_type": 2000, "_duration": 1, "_width": 4},  # precise height: 5 layers
        {"_time": 8, "_lineIndex": 0, "_type": 4001 + 1000 * 1000 + 150, "_duration": 1, "_width": 2},  # height + start
    ],
}


def test_v2_mapping_extensions_precise_placement(tmp_path):
    folder = _write(tmp_path, {"Info.dat": _info_v2("E.dat", requirements=["Mapping Extensions"]), "E.dat": _dump(V2_ME)})
    d = read_map(folder).difficulty("ExpertPlus")
    n = d.notes
    assert lane_positions(n).tolist() == [0.5, -1.0, 3.0] and layer_positions(n).tolist() == [1.5, 0.0, 0.0]
    assert n.direction.tolist() == [1, 1, 8] and n.angle.tolist() == [0.0, -90.0, -90.0]
    # BSOR note ids keep the file's raw values (the game's noteData carries them)
    assert n.note_id[0] == 3 * 10_000_000 + 1500 * 1_000_000 + 2500 * 100_000 + 0 * 10 + 1
    w = d.walls
    width, height = wall_sizes(w)
    assert lane_positions(w).tolist() == [-1.0, 0.0, 0.0, 0.0]
    assert width.tolist() == [1.0, 0.5, 4.0, 2.0]
    # type 2000: 1000 thousandths of 5 layers = 5 layers from the mod's base start (layer 1334)
    assert height[2] == pytest.approx(5.0) and layer_positions(w)[2] == pytest.approx(0.334)
    # type 4001 + 1000*1000 + 150: height 5 layers, start 150/750 of 5 layers above the base
    assert height[3] == pytest.approx(5.0) and layer_positions(w)[3] == pytest.approx((int(150 / 750 * 5000 + 1334)) / 1000 - 1)
    # off grid: both coloured precise notes, the vanilla lane -1 wall and the three precise walls
    assert d.n_out_of_grid == 6


def test_precise_layers_and_lanes_in_torchsaber_geometry(tmp_path):
    from robosaber.torchsaber import TorchSaberConfig
    from robosaber.torchsaber import kernels as K
    from robosaber.torchsaber.objects import prepare_objects

    d = read_map(_write(tmp_path, {"Info.dat": _info_v2("E.dat"), "E.dat": _dump(V3_OFFGRID)})).difficulty("ExpertPlus")
    cfg = TorchSaberConfig.game(player_height=1.8)  # jumpOffsetY 0
    objs = prepare_objects(d, cfg)
    f = objs.note_f.numpy().astype(np.float64)
    np.testing.assert_allclose(f[:, K.F_Y], 0.6 * (1.5 - np.array([0.0, 4.0, -1.0])), atol=1e-6)
    # rows 0-2 keep the table; layer 3 is 1.40 + 2 * 0.5 (Mapping Extensions' extra-layer rule)
    np.testing.assert_allclose(f[:, K.F_Z], [0.85, 1.40, 2.40], atol=1e-6)
    wf = objs.wall_f.numpy()
    # the lane-4 wall stands right of the grid: y from 0.6*(2-4) - 0.6 to 0.6*(2-4)
    np.testing.assert_allclose(wf[0, [K.W_YMIN, K.W_YMAX]], [-1.8, -1.2], atol=1e-6)


# -- v4.1: NJS events --
def _v4_njs_doc(events: list[dict], data: list[dict]) -> dict:
    return {
        "version": "4.1.0",
        "colorNotes": [{"b": b, "i": 0} for b in (2, 4, 6, 8, 10, 12)],
        "colorNotesData": [{"x": 1, "y": 0, "c": 0, "d": 1, "a": 0}],
        "bombNotes": [], "bombNotesData": [],
        "obstacles": [{"b": 4, "i": 0}, {"b": 5, "i": 1}], "obstaclesData": [{"d": 1, "x": 4, "y": 0, "w": 1, "h": 5},
                                                               {"d": 1, "x": 0, "y": 0, "w": 1, "h": 5}],
        "njsEvents": events, "njsEventData": data,
    }


def _independent_njs(base: float, events: list[dict], data: list[dict], beat: float) -> float:
    """The viewer's rule (linear easing only), beats = seconds * 2 at 120 BPM, written out by hand."""
    ev = sorted(((e["b"], data[e["i"]]) for e in events), key=lambda p: p[0])
    past = [k for k, (b, _) in enumerate(ev) if b <= beat]
    if past:
        k = past[-1]
        cur_b = ev[k][0]
        prev = [d for _, d in ev[: k + 1] if not d.get("p")]
        cur = prev[-1]["d"] if prev else 0.0
    else:
        k, cur_b, cur = -1, 0.0, 0.0
    if k + 1 < len(ev) and not ev[k + 1][1].get("p"):
        nb, nd = ev[k + 1]
        frac = (beat - cur_b) / (nb - cur_b)
        if nd.get("e", 0) == 0:
            cur = cur + (nd["d"] - cur) * frac
        else:
            cur = nd["d"] if frac >= 1 else cur
    return max(base + cur, 0.01)


NJS_EVENTS = [{"b": 4, "i": 0}, {"b": 8, "i": 1}, {"b": 10, "i": 2}]
NJS_DATA = [{"p": 0, "e": -1, "d": 4.0}, {"p": 0, "e": 0, "d": -6.0}, {"p": 1, "e": 0, "d": 0.0}]


def test_v41_njs_events_per_note_and_in_the_lake(tmp_path):
    doc = _v4_njs_doc(NJS_EVENTS, NJS_DATA)
    files = {"Info.dat": _info_v4(16.0), "Expert.dat": _dump(doc), "ExpertPlus.dat": _dump(doc),
             "AudioData.dat": _dump(AUDIO_120), "L.dat": _dump({"version": "4.0.0"})}
    m = read_map(_write(tmp_path, files))
    d = m.difficulty("ExpertPlus")
    assert len(d.njs_events) == 3 and not any("not applied" in w for w in d.warnings)
    want = [_independent_njs(16.0, NJS_EVENTS, NJS_DATA, b) for b in (2, 4, 6, 8, 10, 12)]
    # beat 2: stepping (easing -1) toward +4 at beat 4, still 16; beat 4: 20; beat 6: halfway to 10;
    # beat 8: 10; beat 10 and on: an extend event holds 10
    assert want == [16.0, 20.0, 15.0, 10.0, 10.0, 10.0]
    np.testing.assert_allclose(d.notes.njs, want)
    assert d.walls.njs.tolist() == [20.0, _independent_njs(16.0, NJS_EVENTS, NJS_DATA, 5)]
    t = map_tables(m)
    diffs = t["difficulties"].to_pydict()
    assert diffs["n_njs_events"] == [3, 3] and diffs["njs_min"] == [10.0, 10.0] and diffs["njs_max"] == [20.0, 20.0]
    assert diffs["n_out_of_grid"] == [_independent_v4(doc)] * 2 == [1, 1]
    objs = t["map_objects"].to_pydict()
    notes = [i for i, k in enumerate(objs["kind"]) if k == "note" and objs["difficulty"][i] == "ExpertPlus"]
    np.testing.assert_allclose([objs["njs"][i] for i in notes], want)
    # reaction time: kept while the NJS is above the Info value, scaled so the jump distance is kept below
    base_rt = objs["reaction_time_s"][notes[0]]
    np.testing.assert_allclose([objs["reaction_time_s"][i] for i in notes], [base_rt * max(16.0 / v, 1.0) for v in want])


def test_njs_events_reach_torchsaber(tmp_path):
    from robosaber.torchsaber import TorchSaberConfig
    from robosaber.torchsaber import kernels as K
    from robosaber.torchsaber.objects import prepare_objects

    doc = _v4_njs_doc(NJS_EVENTS, NJS_DATA)
    files = {"Info.dat": _info_v4(16.0), "Expert.dat": _dump(doc), "ExpertPlus.dat": _dump(doc),
             "AudioData.dat": _dump(AUDIO_120), "L.dat": _dump({"version": "4.0.0"})}
    d = read_map(_write(tmp_path, files)).difficulty("ExpertPlus")
    cfg = TorchSaberConfig.game(jump_distance=16.0)  # the player's JD: RT = 0.5 s at the Info NJS
    o = prepare_objects(d, cfg)
    f = o.note_f.numpy().astype(np.float64)
    np.testing.assert_allclose(f[:, K.F_NJS], d.notes.njs, rtol=1e-6)
    np.testing.assert_allclose(f[:, K.F_RT], 0.5 * np.maximum(16.0 / d.notes.njs, 1.0), rtol=1e-6)
    assert o.wall_f.numpy()[:, K.W_NJS].tolist() == pytest.approx(d.walls.njs.tolist())
    # the torchsaber rule set keeps the same changes on its own NJS
    ts = prepare_objects(d, TorchSaberConfig.torchsaber()).note_f.numpy()
    np.testing.assert_allclose(ts[:, K.F_NJS], d.notes.njs, rtol=1e-6)


def test_chain_and_arc_ends_off_grid(tmp_path):
    doc = {"version": "3.0.0",
           "colorNotes": [{"b": 1, "x": 4, "y": 0, "c": 0, "d": 1}],
           "burstSliders": [{"c": 0, "b": 1, "x": 4, "y": 0, "d": 1, "tb": 2, "tx": 5, "ty": 0, "sc": 3, "s": 1}]}
    d = read_map(_write(tmp_path, {"Info.dat": _info_v2("E.dat"), "E.dat": _dump(doc)})).difficulty("ExpertPlus")
    links = d.notes.kind == NoteKind.CHAIN_LINK
    assert d.notes.lane[links].tolist() == [4, 5]
    assert d.n_out_of_grid == _independent_v3(doc) == 2

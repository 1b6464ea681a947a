"""Procedural demo maps: round trips for v2/v3/v4, tempo changes, arcs, chains, v4 index sharing, patterns."""

from __future__ import annotations

import json
from dataclasses import astuple, replace

import numpy as np
import pytest

from robosaber.formats import mapgen
from robosaber.formats.maps import map_tables, parse_difficulty, read_map
from robosaber.game.objects import NoteKind, ScoringType
from robosaber.game.timing import BeatTimer

DIFFS = ("Easy", "Hard", "ExpertPlus")
BPM, DURATION = 120.0, 60.0


@pytest.fixture(scope="module")
def generated(tmp_path_factory):
    out = {}
    for v in mapgen.VERSIONS:
        files = mapgen.generate_map(11, difficulties=DIFFS, version=v, bpm=BPM, duration_s=DURATION)
        specs = mapgen.generate_specs(11, difficulties=DIFFS, version=v, bpm=BPM, duration_s=DURATION)
        d = tmp_path_factory.mktemp(f"v{v}")
        folder = mapgen.write_map_folder(files, d / "folder")
        zp = mapgen.write_map_zip(files, d / "map.zip")
        out[v] = (files, specs, read_map(folder), read_map(zp))
    return out


def _sorted(objs):
    return sorted(astuple(o) for o in objs)


@pytest.mark.parametrize("version", mapgen.VERSIONS)
def test_round_trip_identical_objects(generated, version):
    files, specs, from_folder, from_zip = generated[version]
    assert from_folder.hash == from_zip.hash
    assert from_folder.synthetic and from_zip.synthetic
    for spec in specs:
        raw = parse_difficulty(files[spec.filename], spec.filename)
        for kind in ("notes", "bombs", "walls", "arcs", "chains"):
            assert _sorted(getattr(raw, kind)) == _sorted(getattr(spec.raw, kind)), kind
        if version != "4":
            assert raw.bpm_events == spec.raw.bpm_events
        d = from_zip.difficulty(spec.difficulty)
        assert d.njs == spec.njs and d.version == spec.raw.version
        assert int(np.sum(d.notes.kind == NoteKind.NOTE)) == len(spec.raw.notes)
        assert len(d.bombs) == len(spec.raw.bombs) and len(d.walls) == len(spec.raw.walls)
        assert not any("match no colour note" in w or "no colour note at their head" in w for w in d.warnings)


def test_bpm_change_applied_in_every_version(generated):
    (change_beat, new_bpm), = mapgen.tempo_events(BPM, DURATION)
    ref = BeatTimer.from_bpm_events(BPM, [(change_beat, new_bpm)])
    for v in mapgen.VERSIONS:
        d = generated[v][2].difficulty("ExpertPlus")
        notes = d.notes.kind == NoteKind.NOTE
        late = d.notes.beat[notes] > change_beat
        assert late.sum() > 10
        np.testing.assert_allclose(d.notes.time_s[notes], ref.seconds(d.notes.beat[notes]), rtol=0, atol=1e-9)
        # after the change, notes are earlier than the Info BPM alone would put them
        assert np.all(d.notes.time_s[notes][late] < d.notes.beat[notes][late] * 60 / BPM)
        np.testing.assert_allclose(d.walls.duration_s, ref.durations(d.walls.beat, d.walls.duration_beats), atol=1e-9)
    doc3 = json.loads(generated["3"][0]["ExpertPlusStandard.dat"])
    assert doc3["bpmEvents"] == [{"b": change_beat, "m": new_bpm}]
    audio = json.loads(generated["4"][0]["AudioData.dat"])
    assert len(audio["bpmData"]) == 2


def test_versions_agree(generated):
    for name in DIFFS:
        d2, d3, d4 = (generated[v][3].difficulty(name) for v in mapgen.VERSIONS)
        for f in ("time_s", "beat", "lane", "layer", "colour", "direction", "angle", "scoring_type", "kind", "note_id"):
            np.testing.assert_allclose(getattr(d3.notes, f), getattr(d4.notes, f), atol=1e-9, err_msg=f)
        for kind in ("bombs", "walls"):
            for f in ("time_s", "beat", "lane", "layer"):
                np.testing.assert_allclose(getattr(getattr(d2, kind), f), getattr(getattr(d3, kind), f), atol=1e-9)
        assert [pytest.approx(astuple(a)) for a in d3.arcs] == [astuple(a) for a in d4.arcs]
        assert [pytest.approx(astuple(c)) for c in d3.chains] == [astuple(c) for c in d4.chains]
        assert [pytest.approx(astuple(a)) for a in d2.arcs] == [astuple(a) for a in d3.arcs]
        # v2 cannot store chains or angles: the colour notes are otherwise the same.
        n2, n3 = d2.notes, d3.notes
        m3 = n3.kind == NoteKind.NOTE
        for f in ("beat", "lane", "layer", "colour", "direction"):
            np.testing.assert_array_equal(getattr(n2, f), getattr(n3, f)[m3])
        assert not d2.chains and np.all(n2.angle == 0)


def test_arcs_chains_and_scoring_types(generated):
    d = generated["3"][3].difficulty("ExpertPlus")
    assert d.arcs and d.chains
    st = d.notes.scoring_type
    links = d.notes.kind == NoteKind.CHAIN_LINK
    assert links.sum() == sum(c.slice_count - 1 for c in d.chains)
    assert set(st[links].tolist()) <= {ScoringType.CHAIN_LINK, ScoringType.CHAIN_LINK_ARC_HEAD}
    heads = st == ScoringType.CHAIN_HEAD
    assert heads.sum() == len(d.chains)
    arc_typed = np.isin(st, [ScoringType.ARC_HEAD, ScoringType.ARC_TAIL, ScoringType.ARC_HEAD_ARC_TAIL])
    assert arc_typed.sum() >= len(d.arcs)
    # link times interpolate head -> tail
    for c in d.chains:
        sel = links & (d.notes.colour == c.colour) & (d.notes.time_s > c.head_time_s - 1e-9) & (d.notes.time_s <= c.tail_time_s + 1e-9)
        expect = [c.head_time_s + (c.tail_time_s - c.head_time_s) * i / (c.slice_count - 1) for i in range(1, c.slice_count)]
        np.testing.assert_allclose(np.sort(d.notes.time_s[sel]), expect, atol=1e-9)
    row = [r for r in map_tables(generated["3"][3])["difficulties"].to_pylist() if r["difficulty"] == "ExpertPlus"][0]
    assert row["n_chains"] == len(d.chains) and row["n_arcs"] == len(d.arcs)
    assert row["max_score"] > 0


def test_v4_index_sharing(generated):
    files = generated["4"][0]
    doc = json.loads(files["ExpertPlusStandard.dat"])
    assert len(doc["colorNotesData"]) < len(doc["colorNotes"]) / 3
    assert len(doc["obstaclesData"]) < len(doc["obstacles"]) or len(doc["obstacles"]) <= 1
    assert doc["chains"] and doc["arcs"]
    info = json.loads(files["Info.dat"])
    assert info["version"] == "4.0.1" and info["audio"]["audioDataFilename"] == "AudioData.dat"


def test_deterministic_by_seed():
    a = mapgen.generate_map(3, difficulties=("Expert",), version="3", duration_s=30)
    b = mapgen.generate_map(3, difficulties=("Expert",), version="3", duration_s=30)
    c = mapgen.generate_map(4, difficulties=("Expert",), version="3", duration_s=30)
    assert a == b and a != c


@pytest.mark.parametrize("name", DIFFS)
def test_difficulty_set_by_nps_and_njs(generated, name):
    m = generated["3"][3]
    row = [r for r in map_tables(m)["difficulties"].to_pylist() if r["difficulty"] == name][0]
    assert row["njs"] == mapgen.DEFAULT_NJS[name]
    assert row["nps"] == pytest.approx(mapgen.DEFAULT_NPS[name], rel=0.25)


def test_custom_nps_and_njs():
    specs = mapgen.generate_specs(5, difficulties=("Normal", "Expert"), nps={"Normal": 1.0, "Expert": 6.0}, njs=20.0, duration_s=40)
    counts = [len(s.raw.notes) for s in specs]
    assert counts[1] > 3 * counts[0]
    assert all(s.njs == 20.0 for s in specs)
    with pytest.raises(ValueError):
        mapgen.generate_difficulty_spec(1, "Expert", version="5")


UP, DOWN = {0, 4, 5}, {1, 6, 7}


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_patterns_are_playable(seed):
    for spec in mapgen.generate_specs(seed, difficulties=("Hard", "ExpertPlus"), version="3", duration_s=90):
        raw = spec.raw
        for c in (0, 1):
            hand = sorted((n for n in raw.notes if n.c == c), key=lambda n: n.beat)
            dirs = [n.d for n in hand]
            # alternating swings: an up follows a down and vice versa (dots aside)
            for a, b in zip(dirs, dirs[1:]):
                if a != 8 and b != 8:
                    assert (a in UP) != (b in UP), (a, b)
            beats = [n.beat for n in hand]
            assert all(y - x > 0 for x, y in zip(beats, beats[1:]))
        # both hands are used together (jumps) and crossovers stay rare
        by_beat = {}
        for n in raw.notes:
            by_beat.setdefault(n.beat, set()).add(n.c)
        assert sum(1 for s in by_beat.values() if s == {0, 1}) > 5
        cross = sum(1 for n in raw.notes if (n.c == 0 and n.x >= 2) or (n.c == 1 and n.x <= 1))
        assert cross <= 0.05 * len(raw.notes)
        # bombs sit in an outer lane while that side's hand swings vertically in the inner lane
        for bomb in raw.bombs:
            side = 0 if bomb.x <= 1 else 1
            hand = [n for n in raw.notes if n.c == side]
            prev = max((n for n in hand if n.beat < bomb.beat), key=lambda n: n.beat)
            nxt = min((n for n in hand if n.beat > bomb.beat), key=lambda n: n.beat)
            assert bomb.x in (0, 3) and prev.x != bomb.x and nxt.x != bomb.x
            assert prev.d in (0, 1) and nxt.d in (0, 1)
        # walls leave a way out: crouch walls over the top two layers, side walls one outer lane wide
        for w in raw.walls:
            assert (w.x, w.y, w.w, w.h) in {(0, 2, 4, 3), (0, 0, 1, 5), (3, 0, 1, 5)}
            during = [n for n in raw.notes if w.beat - 0.5 <= n.beat <= w.beat + w.duration + 0.5]
            if w.y == 2:
                assert all(n.y == 0 for n in during)
            else:
                assert all(n.x != w.x for n in during)
        spans = sorted((w.beat, w.beat + w.duration) for w in raw.walls)
        assert all(b0 >= a1 for (_, a1), (b0, _) in zip(spans, spans[1:]))


@pytest.mark.parametrize("version", mapgen.VERSIONS)
def test_custom_tempo_round_trip(tmp_path, version):
    tempo = [(8.0, 90.0), (40.0, 180.0)]
    spec = mapgen.generate_difficulty_spec(2, "Hard", version=version, bpm=120.0, duration_s=30.0, tempo=tempo)
    files = mapgen.write_map_files([spec], version=version, bpm=120.0, duration_s=30.0)
    d = read_map(mapgen.write_map_folder(files, tmp_path / "m")).difficulty("Hard")
    ref = BeatTimer.from_bpm_events(120.0, tempo)
    # v4 regions are rounded to whole samples at 44.1 kHz
    np.testing.assert_allclose(d.notes.time_s, ref.seconds(d.notes.beat), rtol=0, atol=1 / 44_100)
    assert (d.notes.beat > 40).any() and (d.notes.beat < 8).any()
    if version == "4":
        assert len(json.loads(files["AudioData.dat"])["bpmData"]) == 3
    no_change = mapgen.generate_map(2, difficulties=("Hard",), version="4", duration_s=30.0, bpm_change=False)
    assert len(json.loads(no_change["AudioData.dat"])["bpmData"]) == 1


def test_a_drawn_style_puts_real_maps_share_on_the_top_layer_and_adds_overhead_walls():
    """Real Expert+ maps have 20-30 % top-layer notes and often many walls; the demo style ~10 %.
    Drawn styles reach that range, stay readable and playable-shaped, and the demo style is the
    default (same maps as before the style existed)."""
    assert mapgen.generate_difficulty_spec(3, "Expert").raw == mapgen.generate_difficulty_spec(3, "Expert", style=mapgen.DEMO_STYLE).raw
    tops, overhead = [], 0
    for s in range(12):
        st = mapgen.draw_style(np.random.default_rng(s))
        raw = mapgen.generate_difficulty_spec(s, "ExpertPlus", version="3", bpm=150, duration_s=60, style=st).raw
        tops.append(np.mean([n.y == 2 for n in raw.notes]))
        overhead += sum(w.y == 2 and w.w == 1 for w in raw.walls)
    demo = [np.mean([n.y == 2 for n in mapgen.generate_difficulty_spec(s, "ExpertPlus").raw.notes]) for s in range(12)]
    assert np.mean(demo) < 0.13 < np.mean(tops)
    assert max(tops) > 0.18
    assert overhead > 0
    with pytest.raises(ValueError, match="up_layer_p"):
        mapgen.MapStyle(up_layer_p=(0.5, 0.5, 0.5))


def test_drawn_styles_reach_across_the_centre_with_horizontal_and_inward_diagonal_arrows():
    """Real Expert+ maps put 17-34 % of the notes on the other hand's side, 1-10 % horizontal and
    30-45 % diagonal arrows, inward ones included; the demo style has none of the first two. Drawn
    styles cover them, and a jump never crosses the arms (red left of blue on one beat)."""
    cross, horizontal, inward, n = 0, 0, 0, 0
    for s in range(10):
        raw = mapgen.generate_difficulty_spec(s, "ExpertPlus", bpm=160, duration_s=60,
                                              style=mapgen.draw_style(np.random.default_rng(100 + s))).raw
        by_beat: dict[float, dict[int, int]] = {}
        for note in raw.notes:
            n += 1
            cross += (note.c == 0 and note.x >= 2) or (note.c == 1 and note.x <= 1)
            horizontal += note.d in (2, 3)
            inward += (note.c == 0 and note.d in (5, 7)) or (note.c == 1 and note.d in (4, 6))
            by_beat.setdefault(note.beat, {})[note.c] = note.x
        assert all(v[0] < v[1] for v in by_beat.values() if len(v) == 2), f"crossed arms on a jump (seed {s})"
    assert 0.08 < cross / n < 0.4 and 0.01 < horizontal / n < 0.12 and inward / n > 0.03
    demo = mapgen.generate_difficulty_spec(3, "ExpertPlus").raw.notes
    assert not any(note.d in (2, 3) for note in demo)


def test_drawn_styles_have_fast_one_handed_runs_and_the_demo_style_keeps_its_hand_gap():
    """Real Expert+ maps have one-handed runs with 0.13 s between one hand's swings (a quarter of King
    for a Day's same-hand gaps are 0.1-0.2 s); the demo maps keep every hand's swings 0.2 s apart."""
    timer = BeatTimer.from_bpm_events(200.0, [])

    def hand_gaps(raw) -> np.ndarray:
        return np.concatenate([np.diff(timer.seconds(np.array([n.beat for n in raw.notes if n.c == c]))) for c in (0, 1)])

    styled = np.concatenate([hand_gaps(mapgen.generate_difficulty_spec(
        s, "ExpertPlus", bpm=200, duration_s=60, tempo=[], style=mapgen.draw_style(np.random.default_rng(s))).raw)
        for s in range(8)])
    demo = np.concatenate([hand_gaps(mapgen.generate_difficulty_spec(s, "ExpertPlus", bpm=200, duration_s=60, tempo=[]).raw)
                           for s in range(8)])
    assert demo.min() >= mapgen.MIN_HAND_GAP_S - 1e-9
    assert styled.min() >= 0.12 - 1e-9 and (styled < mapgen.MIN_HAND_GAP_S - 1e-9).mean() > 0.05
    with pytest.raises(ValueError, match="min_hand_gap_s"):
        mapgen.MapStyle(min_hand_gap_s=0.01)


def test_windmills_swing_one_hand_to_and_fro_along_the_line_between_two_cells():
    """A windmill (King for a Day Expert+: lane 1 bottom down-left, lane 3 top up-right) repeats one
    hand's low and high cell with the arrows along the line between them."""
    rng = np.random.default_rng(0)
    for h in (0, 1):
        for _ in range(20):
            (la, ya, da), (lb, yb, db) = mapgen._windmill(rng, h)
            assert ya == 0 < yb and {la, lb} <= ({0, 1, 2} if h == 0 else {1, 2, 3})
            dx = int(np.sign(lb - la))
            assert db == mapgen._ARROW[(dx, 1)] and da == mapgen._ARROW[(-dx, -1)]
    style = mapgen.MapStyle(one_hand_p=1.0, windmill_p=1.0, stream_p=0.5, min_hand_gap_s=0.13)
    notes = mapgen.generate_difficulty_spec(4, "ExpertPlus", bpm=200, duration_s=40, style=style).raw.notes
    repeats = 0
    for c in (0, 1):
        hand = [(n.x, n.y, n.d) for n in notes if n.c == c]
        repeats += sum(hand[i] == hand[i + 2] and hand[i] != hand[i + 1] for i in range(len(hand) - 2))
    assert repeats > 20


def test_fast_streams_alternate_hands_on_eighth_beats_with_each_hand_at_least_0_12_s_apart():
    """King for a Day Expert+ has an alternating stream of a note every 0.068 s; a fast stream puts
    notes on eighth beats while one hand's swings stay ``min_hand_gap_s`` (at least 0.12 s) apart."""
    style = mapgen.MapStyle(fast_stream_p=1.0, stream_p=0.5, min_hand_gap_s=0.12)
    timer = BeatTimer.from_bpm_events(120.0, [])
    notes = mapgen.generate_difficulty_spec(2, "ExpertPlus", bpm=120, duration_s=40, tempo=[], style=style).raw.notes
    beats = np.array([n.beat for n in notes])
    assert (np.abs(beats * 8 - np.round(beats * 8)) < 1e-9).all() and (np.abs(beats * 4 - np.round(beats * 4)) > 1e-9).any()
    for c in (0, 1):
        assert np.diff(timer.seconds(np.array([n.beat for n in notes if n.c == c]))).min() >= 0.12 - 1e-9
    assert np.diff(timer.seconds(np.unique(beats))).min() < 0.1


def test_fast_streams_run_as_long_as_the_style_draws():
    """``fast_stream_notes`` sets a fast stream's length; :func:`draw_style` draws streams of up to
    48 notes (King for a Day Expert+ holds one for 88 notes)."""

    def longest_fast_run(style: mapgen.MapStyle) -> int:
        notes = mapgen.generate_difficulty_spec(3, "ExpertPlus", bpm=120, duration_s=60, tempo=[], style=style).raw.notes
        t = np.unique(BeatTimer.from_bpm_events(120.0, []).seconds(np.array([n.beat for n in notes])))
        fast = np.diff(t) < 0.07
        best = run = 0
        for f in fast:
            run = run + 1 if f else 0
            best = max(best, run)
        return best + 1

    short = mapgen.MapStyle(fast_stream_p=1.0, stream_p=0.5, min_hand_gap_s=0.12)
    long = replace(short, fast_stream_notes=(40, 48))
    assert longest_fast_run(short) <= 16 < 40 <= longest_fast_run(long)
    assert mapgen.draw_style(np.random.default_rng(0)).fast_stream_notes == (8, 48)
    with pytest.raises(ValueError, match="fast_stream_notes"):
        mapgen.MapStyle(fast_stream_notes=(5, 2))

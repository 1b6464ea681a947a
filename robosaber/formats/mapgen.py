"""Procedural demo maps: deterministic by seed, written as real v2, v3 or v4 map files.

The generator works in beats on a quarter-beat grid and models two hands:

* each hand alternates down and up swings (a downswing is followed by an upswing, and so on), with
  arrows mostly straight, sometimes the outward diagonal, rarely a dot;
* patterns: singles (alternating hands), jumps (both hands on one beat), streams (quick runs
  alternating hands), rare crossovers (a hand in the other hand's lanes, only when the other hand
  is idle nearby);
* drawn styles (:class:`MapStyle`, :func:`draw_style`; training data, not the demo maps) add what real
  Expert+ maps have: more top-layer notes, hands reaching into the other hand's centre lane,
  horizontal arrows, diagonals in every lane, one-handed runs down to 0.12 s a swing, overhead walls;
* bombs only in the outer lane of a side whose hand swings vertically in the inner lane before and
  after, so they sit off the swing path;
* wall sections: full-height side walls in lane 0 or 3 (that side's notes move to the inner lane, the
  head stays free in the centre) and crouch walls over the top two layers (notes drop to layer 0);
* from v2.6 on, arcs between consecutive notes of one hand; from v3 on, chains on vertical notes
  and small angle offsets; a BPM change halfway (v2.6 type-100 events, v3 ``bpmEvents``, v4
  AudioData ``bpmData`` regions); v4 files share rows of their ``*Data`` arrays between objects.

Difficulty is set by notes per second and NJS (defaults per difficulty name below). Info carries
``_robosaberSynthetic: true`` in its custom data; ``read_map`` reads it back as ``BeatMap.synthetic``.
Units: beats, seconds, BPM; lanes 0-3, layers 0-2.
"""

from __future__ import annotations

import json
import os
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable, Mapping

import numpy as np

from robosaber.formats.maps.info import SYNTHETIC_FLAG
from robosaber.formats.maps.raw import RawArc, RawBomb, RawChain, RawDifficulty, RawNote, RawWall
from robosaber.game.objects import DIFFICULTY_RANKS
from robosaber.game.timing import BeatTimer

DEFAULT_NPS = {"Easy": 1.3, "Normal": 2.0, "Hard": 3.0, "Expert": 4.2, "ExpertPlus": 5.5}
DEFAULT_NJS = {"Easy": 10.0, "Normal": 12.0, "Hard": 14.0, "Expert": 16.0, "ExpertPlus": 18.0}
VERSIONS = ("2", "3", "4")
SAMPLE_RATE = 44_100
GRID = 0.25  # beats
START_BEAT = 4.0
LEAD_OUT_S = 2.0
#: Minimum time (s) between two swings of one hand.
MIN_HAND_GAP_S = 0.2

_DOWN, _UP, _DOT = 1, 0, 8
_LEFT, _RIGHT = 2, 3
_DOWN_OUT = {0: 6, 1: 7}  # down-left for the left hand, down-right for the right
_UP_OUT = {0: 4, 1: 5}
_SIDE_WALL_LEFT, _SIDE_WALL_RIGHT, _CROUCH = "side_left", "side_right", "crouch"
#: Short one-lane walls over the top layers of the two centre lanes, one per beat (a duck; common in
#: real maps as flashing "ceiling" walls): notes drop to layer 0 as under a crouch wall.
_OVERHEAD = "overhead"


@dataclass(frozen=True)
class MapStyle:
    """How a procedural difficulty places its objects (the defaults are the demo maps' style).

    Real Expert+ maps put far more notes on the top layer (20-30 % against the default's ~10 %),
    use more diagonals and crossovers and often many walls; training data drawn with other styles
    covers them. Probabilities are per swing (layers, straight arrows, crossovers) or per wall
    block of ``wall_block_beats`` beats.
    """

    up_layer_p: tuple[float, float, float] = (0.7, 0.25, 0.05)
    down_layer_p: tuple[float, float, float] = (0.55, 0.3, 0.15)
    straight_p: float = 0.75
    crossover_p: float = 0.03
    wall_block_p: float = 0.5
    wall_block_beats: float = 16.0
    wall_kinds: tuple[str, ...] = (_SIDE_WALL_LEFT, _SIDE_WALL_RIGHT, _CROUCH)
    #: Per swing: the hand reaches into the centre lane of the other hand's side (real Expert+ maps:
    #: 17-34 % of notes on the other hand's side; the demo style: none).
    reach_p: float = 0.0
    #: Per swing: a horizontal arrow (left or right) instead of an up / down one (real maps: 1-10 %).
    horizontal_p: float = 0.0
    #: Diagonals in every lane and both ways (real maps: 30-45 % diagonals); off: outward diagonals
    #: from the outer lane only, as in the demo maps.
    any_diagonal: bool = False
    #: Least time (s) between two swings of one hand (real Expert+ maps: one-handed runs at 0.13 s).
    min_hand_gap_s: float = MIN_HAND_GAP_S
    #: Per stream: the whole run is one hand's (every swing ``min_hand_gap_s`` or more apart, lanes and
    #: layers drawn per swing: real maps' wide one-handed diagonal runs); off: streams alternate hands.
    one_hand_p: float = 0.0
    #: Per one-handed run: a windmill, the hand swinging to and fro between a low and a high cell
    #: with the arrows along the line between them (King for a Day Expert+: lane 1 bottom down-left,
    #: lane 3 top up-right, 0.13 s a swing).
    windmill_p: float = 0.0
    #: Per step: a stream (a quick run of 4-8 swings) starts, outside wall sections.
    stream_p: float = 0.12
    #: Per two-handed stream: a fast one, on eighth beats where a hand's swings stay at least
    #: ``min_hand_gap_s`` (and 0.12 s) apart, 8-16 notes (King for a Day Expert+: 14.7 notes/s, the
    #: hands crossing the centre lanes on every pair).
    fast_stream_p: float = 0.0
    #: Notes in a fast stream, drawn uniformly from this range (King for a Day Expert+: a 6 s
    #: stream of 88 notes; speed maps hold such streams for several seconds).
    fast_stream_notes: tuple[int, int] = (8, 16)

    def __post_init__(self) -> None:
        lo, hi = self.fast_stream_notes
        if not 1 <= lo <= hi:
            raise ValueError(f"MapStyle.fast_stream_notes must be 1 <= low <= high, got {self.fast_stream_notes}")
        for name in ("up_layer_p", "down_layer_p"):
            v = getattr(self, name)
            if len(v) != 3 or min(v) < 0 or abs(sum(v) - 1.0) > 1e-6:
                raise ValueError(f"MapStyle.{name} must be 3 probabilities summing to 1, got {v}")
        unknown = set(self.wall_kinds) - {_SIDE_WALL_LEFT, _SIDE_WALL_RIGHT, _CROUCH, _OVERHEAD}
        if unknown or not self.wall_kinds:
            raise ValueError(f"MapStyle.wall_kinds: unknown or empty {sorted(unknown)}")
        if not (self.wall_block_beats >= 8.0 and 0 <= self.wall_block_p <= 1):
            raise ValueError("MapStyle: wall_block_beats must be >= 8 and wall_block_p in [0, 1]")
        if not 0.05 <= self.min_hand_gap_s <= 1.0:
            raise ValueError(f"MapStyle.min_hand_gap_s must be in [0.05, 1] s, got {self.min_hand_gap_s}")
        for name in ("straight_p", "crossover_p", "reach_p", "horizontal_p", "one_hand_p", "windmill_p", "stream_p", "fast_stream_p"):
            if not 0 <= getattr(self, name) <= 1:
                raise ValueError(f"MapStyle.{name} must be in [0, 1], got {getattr(self, name)}")


DEMO_STYLE = MapStyle()
#: Version of what :func:`draw_style` draws (2: hands reaching across the centre, horizontal arrows,
#: diagonals everywhere; 3: one-handed runs, swings of one hand down to 0.12 s apart; 4: windmills;
#: 5: fast two-handed streams on eighth beats; 6: fast streams of up to 48 notes); recorded with
#: scripted training data.
STYLE_VERSION = 6


def draw_style(rng: np.random.Generator) -> MapStyle:
    """A random style spanning the default and real maps' (more top-layer notes, diagonals,
    crossovers, walls and overhead walls; hands reaching across the centre, horizontal arrows and
    diagonals everywhere)."""
    top_down = float(rng.uniform(0.15, 0.45))
    top_up = float(rng.uniform(0.05, 0.2))
    mid_down, mid_up = float(rng.uniform(0.2, 0.35)), float(rng.uniform(0.2, 0.35))
    kinds = [k for k in (_SIDE_WALL_LEFT, _SIDE_WALL_RIGHT, _CROUCH, _OVERHEAD) if rng.random() < 0.6] or [_OVERHEAD]
    return MapStyle(
        up_layer_p=(1.0 - top_up - mid_up, mid_up, top_up),
        down_layer_p=(1.0 - top_down - mid_down, mid_down, top_down),
        straight_p=float(rng.uniform(0.45, 0.8)),
        crossover_p=float(rng.uniform(0.0, 0.1)),
        wall_block_p=float(rng.uniform(0.2, 0.9)),
        wall_block_beats=float(rng.choice([8.0, 16.0])),
        wall_kinds=tuple(kinds),
        reach_p=float(rng.uniform(0.05, 0.4)),
        horizontal_p=float(rng.uniform(0.0, 0.12)),
        any_diagonal=bool(rng.random() < 0.8),
        min_hand_gap_s=float(rng.uniform(0.12, 0.2)),
        one_hand_p=float(rng.uniform(0.2, 0.6)),
        windmill_p=float(rng.uniform(0.3, 0.8)),
        stream_p=float(rng.uniform(0.12, 0.3)),
        fast_stream_p=float(rng.uniform(0.2, 0.6)),
        fast_stream_notes=(8, 48),
    )


@dataclass
class DifficultySpec:
    """One generated difficulty: Info fields plus its beats-level objects and tempo events."""

    difficulty: str
    characteristic: str
    njs: float
    njs_offset: float
    raw: RawDifficulty
    filename: str = ""
    #: BPM events ``(beat, bpm)`` of the tempo map (v4 writes them as AudioData regions).
    tempo: list[tuple[float, float]] = field(default_factory=list)


@dataclass
class _Hand:
    next_up: bool = False
    last_beat: float = -1e9
    last_note: RawNote | None = None


@dataclass
class _Plan:
    sections: list[tuple[float, float, str]] = field(default_factory=list)

    def at(self, beat: float, margin: float = 0.5) -> str | None:
        for s, e, kind in self.sections:
            if s - margin <= beat <= e + margin:
                return kind
        return None


def _q(beat: float) -> float:
    return round(beat / GRID) * GRID


def tempo_events(bpm: float, duration_s: float, change: bool = True) -> list[tuple[float, float]]:
    """The demo tempo map: one change to 1.25x the base BPM on the bar nearest half the song (or none)."""
    if not change:
        return []
    half_beats = duration_s / 2 * bpm / 60
    return [(max(4.0, round(half_beats / 4) * 4), bpm * 1.25)]


def generate_difficulty_spec(
    seed: int,
    difficulty: str = "Expert",
    *,
    version: str = "3",
    bpm: float = 120.0,
    duration_s: float = 60.0,
    nps: float | None = None,
    njs: float | None = None,
    tempo: list[tuple[float, float]] | None = None,
    characteristic: str = "Standard",
    style: MapStyle = DEMO_STYLE,
) -> DifficultySpec:
    """Generate one difficulty (deterministic in ``seed`` and the arguments).

    ``tempo`` is the list of BPM events ``(beat, bpm)`` (default :func:`tempo_events`); v2 output
    keeps it only as v2.6 type-100 events. Features the version cannot store are not generated
    (v2: no chains, no angle offsets).
    """
    if version not in VERSIONS:
        raise ValueError(f"version must be one of {VERSIONS}, got {version!r}")
    if difficulty not in DIFFICULTY_RANKS:
        raise ValueError(f"unknown difficulty {difficulty!r}")
    if not (bpm > 0 and duration_s > 0):
        raise ValueError("bpm and duration_s must be positive")
    tempo = tempo_events(bpm, duration_s) if tempo is None else list(tempo)
    rng = np.random.default_rng([int(seed), DIFFICULTY_RANKS[difficulty]])
    target_nps = float(nps if nps is not None else DEFAULT_NPS[difficulty])
    timer = BeatTimer.from_bpm_events(bpm, tempo)
    end_beat = _beat_at(timer, duration_s - LEAD_OUT_S)
    plan = _plan_walls(rng, end_beat, style)
    has_v3 = version in ("3", "4")

    hands = [_Hand(), _Hand()]
    notes: list[RawNote] = []
    b = START_BEAT
    while b < end_beat:
        spb = 60.0 / float(timer.bpm_at(b))
        section = plan.at(b)
        roll = rng.random()
        if roll < style.stream_p and section is None and target_nps >= 2.5:
            step = GRID if target_nps >= 4.5 else 2 * GRID
            run = int(rng.integers(4, 9))
            one, mill = -1, None  # a one-handed run's hand (styles only: nothing drawn in the demo style)
            if style.one_hand_p > 0 and rng.random() < style.one_hand_p:
                one = int(rng.integers(2))
                step = _grid_step(GRID, style.min_hand_gap_s, spb)
                if style.windmill_p > 0 and rng.random() < style.windmill_p:
                    mill = _windmill(rng, one)
                    run = int(rng.integers(6, 13))
            elif style.fast_stream_p > 0 and rng.random() < style.fast_stream_p:
                gap = max(style.min_hand_gap_s, 0.12)
                step = _grid_step(GRID / 2, gap / 2, spb)
                run = int(rng.integers(style.fast_stream_notes[0], style.fast_stream_notes[1] + 1))
            for _ in range(run):
                h = one if one >= 0 else (0 if hands[0].last_beat <= hands[1].last_beat else 1)
                _swing(rng, hands, h, b, notes, plan.at(b), spb, has_v3, False, style, mill)
                b += step
            gap_notes = 1.0
        elif roll < style.stream_p + 0.22 * min(1.0, target_nps / 3):
            for h in (0, 1):
                _swing(rng, hands, h, b, notes, section, spb, has_v3, False, style)
            gap_notes = 2.0
        else:
            h = 0 if hands[0].last_beat <= hands[1].last_beat else 1
            _swing(rng, hands, h, b, notes, section, spb, has_v3, section is None, style)
            gap_notes = 1.0
        gap_beats = gap_notes / target_nps / spb * float(rng.choice([0.5, 1.0, 1.0, 1.0, 1.5]))
        b = _q(b + max(GRID, _q(gap_beats)))

    notes.sort(key=lambda n: (n.beat, n.c))
    notes = _drop_collisions(notes)
    walls = [w for s, e, kind in plan.sections for w in _walls(s, e, kind)]
    bombs = _bombs(rng, notes, plan)
    arcs = _arcs(rng, notes, 0.05)
    chains = _chains(rng, notes, arcs, 0.05) if has_v3 else []
    file_version = {"2": "2.6.0", "3": "3.3.0", "4": "4.1.0"}[version]
    raw = RawDifficulty(
        version=file_version,
        notes=notes,
        bombs=bombs,
        walls=walls,
        arcs=arcs,
        chains=chains,
        bpm_events=None if version == "4" else list(tempo),
    )
    return DifficultySpec(
        difficulty=difficulty,
        characteristic=characteristic,
        njs=float(njs if njs is not None else DEFAULT_NJS[difficulty]),
        njs_offset=0.0,
        raw=raw,
        filename=f"{difficulty}{characteristic}.dat",
        tempo=list(tempo),
    )


def _beat_at(timer: BeatTimer, t: float) -> float:
    """Inverse of the timer for a monotone tempo map (bisection, beats)."""
    lo, hi = 0.0, 1.0
    while timer.second(hi) < t:
        hi *= 2
    for _ in range(60):
        mid = (lo + hi) / 2
        lo, hi = (mid, hi) if timer.second(mid) < t else (lo, mid)
    return lo


def _plan_walls(rng: np.random.Generator, end_beat: float, style: MapStyle = DEMO_STYLE) -> _Plan:
    plan = _Plan()
    block = style.wall_block_beats
    b = START_BEAT + 8.0
    while b + block < end_beat:
        if rng.random() < style.wall_block_p:
            start = b + 4.0 * int(rng.integers(0, 3 if block >= 16.0 else 1))
            length = float(rng.choice([2.0, 3.0, 4.0]))
            kind = str(rng.choice(list(style.wall_kinds)))
            plan.sections.append((start, start + length, kind))
        b += block
    return plan


def _walls(start: float, end: float, kind: str) -> list[RawWall]:
    """The walls of one section (beats): one long wall, or for ``_OVERHEAD`` short ceiling walls
    over both centre lanes on every beat."""
    if kind == _CROUCH:
        return [RawWall(start, end - start, 0, 2, 4, 3)]
    if kind == _OVERHEAD:
        return [RawWall(start + k, 0.125, lane, 2, 1, 3) for k in range(int(end - start)) for lane in (1, 2)]
    return [RawWall(start, end - start, 0 if kind == _SIDE_WALL_LEFT else 3, 0, 1, 5)]


def _swing(
    rng: np.random.Generator,
    hands: list[_Hand],
    h: int,
    beat: float,
    out: list[RawNote],
    section: str | None,
    spb: float,
    angles: bool,
    crossover_ok: bool,
    style: MapStyle = DEMO_STYLE,
    mill: tuple[tuple[int, int, int], tuple[int, int, int]] | None = None,
) -> None:
    """One swing of hand ``h`` at ``beat`` (appended to ``out``), or none when the hand swung too
    recently; ``mill``: the (low, high) ``(lane, layer, direction)`` cells of a windmill, the note
    is the one of the swing's way (down: low, up: high)."""
    hand = hands[h]
    if (beat - hand.last_beat) * spb < style.min_hand_gap_s - 1e-9:
        return
    other = hands[1 - h]
    up = hand.next_up
    home = (0, 1) if h == 0 else (2, 3)
    inner, outer = (1, 0) if h == 0 else (2, 3)
    lane = int(rng.choice(home, p=[0.4, 0.6] if h == 0 else [0.6, 0.4]))
    if crossover_ok and rng.random() < style.crossover_p and abs(beat - other.last_beat) * spb > 0.6:
        lane = 2 if h == 0 else 1
    # styles only: the demo maps' random stream must not change, so nothing is drawn when off
    if mill is not None:
        lane, layer, d = mill[1] if up else mill[0]
        _place(hand, RawNote(beat, lane, 0 if section in (_CROUCH, _OVERHEAD) else layer, h, d, 0.0), out)
        return
    if style.reach_p > 0 and rng.random() < style.reach_p:
        lane = 2 if h == 0 else 1  # the other side's centre lane; the jump guard below uncrosses the arms
    if (section == _SIDE_WALL_LEFT and h == 0) or (section == _SIDE_WALL_RIGHT and h == 1):
        lane = inner
    o = other.last_note
    if style.reach_p > 0 and other.last_beat == beat and o is not None and (o.x >= lane if h == 1 else o.x <= lane):
        lane = o.x + 1 if h == 1 else o.x - 1  # a jump keeps the arms uncrossed
        if not 0 <= lane <= 3 or lane == {_SIDE_WALL_LEFT: 0, _SIDE_WALL_RIGHT: 3}.get(section or "", -1):
            return
    if up:
        layer = int(rng.choice([0, 1, 2], p=list(style.up_layer_p)))
        d = _UP if rng.random() < style.straight_p else _UP_OUT[h]
    else:
        layer = int(rng.choice([0, 1, 2], p=list(style.down_layer_p)))
        d = _DOWN if rng.random() < style.straight_p else _DOWN_OUT[h]
    if style.any_diagonal and d not in (_UP, _DOWN) and rng.random() < 0.5:
        d = (_UP_OUT if up else _DOWN_OUT)[1 - h]  # the inward diagonal
    if style.horizontal_p > 0 and rng.random() < style.horizontal_p:
        d = _LEFT if rng.random() < 0.5 else _RIGHT
    if lane != outer and d not in (_UP, _DOWN, _LEFT, _RIGHT) and not style.any_diagonal:
        d = _UP if up else _DOWN  # outward diagonals only from the outer lane
    if rng.random() < 0.04:
        d = _DOT
    if section in (_CROUCH, _OVERHEAD):
        layer = 0
    # Draw the angle whatever the version, so v2 output differs from v3/v4 only by what v2 cannot store.
    tilt, tilt_roll = float(rng.choice([-15.0, 15.0])), rng.random()
    a = tilt if angles and d != _DOT and tilt_roll < 0.05 else 0.0
    _place(hand, RawNote(beat, lane, layer, h, d, a), out)


def _place(hand: _Hand, note: RawNote, out: list[RawNote]) -> None:
    """Append ``note`` and make it the hand's last swing (the next one goes the other way)."""
    out.append(note)
    hand.next_up = not hand.next_up
    hand.last_beat = note.beat
    hand.last_note = note


def _grid_step(unit: float, gap_s: float, spb: float) -> float:
    """The least whole number (at least 1) of ``unit`` beats lasting ``gap_s`` or more at ``spb`` s a beat."""
    return unit * max(1, int(np.ceil(gap_s / spb / unit - 1e-9)))


#: Arrow of a swing along (lane step, layer step) signs: (0, 1) up ... (1, -1) down-right.
_ARROW = {(0, 1): 0, (0, -1): 1, (-1, 0): 2, (1, 0): 3, (-1, 1): 4, (1, 1): 5, (-1, -1): 6, (1, -1): 7}


def _windmill(rng: np.random.Generator, h: int) -> tuple[tuple[int, int, int], tuple[int, int, int]]:
    """The low and high cells ``(lane, layer, direction)`` of a windmill of hand ``h``: lanes within
    the hand's side and the centre, the arrows along the line between the cells."""
    lanes = (0, 1, 2) if h == 0 else (1, 2, 3)
    lo_lane, hi_lane = (int(x) for x in rng.choice(lanes, size=2))
    lo_layer, hi_layer = 0, int(rng.choice([1, 2], p=[0.3, 0.7]))
    dx = int(np.sign(hi_lane - lo_lane))
    up = _ARROW[(dx, 1)]
    down = _ARROW[(-dx, -1)]
    return (lo_lane, lo_layer, down), (hi_lane, hi_layer, up)


def _drop_collisions(notes: list[RawNote]) -> list[RawNote]:
    """Keep one note per (beat, lane, layer) and never two of one colour on one beat."""
    seen: set[tuple[float, int, int]] = set()
    seen_c: set[tuple[float, int]] = set()
    out = []
    for n in notes:
        if (n.beat, n.x, n.y) in seen or (n.beat, n.c) in seen_c:
            continue
        seen.add((n.beat, n.x, n.y))
        seen_c.add((n.beat, n.c))
        out.append(n)
    return out


def _by_hand(notes: list[RawNote]) -> list[list[int]]:
    idx: list[list[int]] = [[], []]
    for i, n in enumerate(notes):
        idx[n.c].append(i)
    return idx


def _bombs(rng: np.random.Generator, notes: list[RawNote], plan: _Plan) -> list[RawBomb]:
    out = []
    for c, idx in enumerate(_by_hand(notes)):
        inner, outer = (1, 0) if c == 0 else (2, 3)
        for i, j in zip(idx, idx[1:]):
            a, b = notes[i], notes[j]
            if b.beat - a.beat < 1.0 or plan.at((a.beat + b.beat) / 2, margin=1.0) is not None:
                continue
            vertical = a.d in (_UP, _DOWN) and b.d in (_UP, _DOWN) and a.x == inner and b.x == inner
            if vertical and rng.random() < 0.3:
                mid = _q((a.beat + b.beat) / 2)
                out.append(RawBomb(mid, outer, int(rng.integers(0, 3))))
    # A bomb must not share a cell and beat with a note of the other hand.
    taken = {(n.beat, n.x, n.y) for n in notes}
    crossing = {n.beat for n in notes if (n.c == 0 and n.x >= 2) or (n.c == 1 and n.x <= 1)}
    out = [b for b in out if (b.beat, b.x, b.y) not in taken and not any(abs(b.beat - t) <= 1.0 for t in crossing)]
    return sorted(out, key=lambda b: (b.beat, b.x))


def _arcs(rng: np.random.Generator, notes: list[RawNote], p: float) -> list[RawArc]:
    out = []
    for idx in _by_hand(notes):
        for i, j in zip(idx, idx[1:]):
            a, b = notes[i], notes[j]
            if b.beat - a.beat >= 1.0 and a.d != _DOT and b.d != _DOT and rng.random() < p:
                out.append(RawArc(a.c, a.beat, a.x, a.y, a.d, b.beat, b.x, b.y, b.d, 0, 1.0, 1.0))
    return sorted(out, key=lambda r: (r.beat, r.c))


def _chains(rng: np.random.Generator, notes: list[RawNote], arcs: list[RawArc], p: float) -> list[RawChain]:
    on_arc = {(a.beat, a.c) for a in arcs} | {(a.tail_beat, a.c) for a in arcs}
    out = []
    for idx in _by_hand(notes):
        for i, j in zip(idx, idx[1:]):
            n, nxt = notes[i], notes[j]
            if (n.beat, n.c) in on_arc or n.a != 0.0 or nxt.beat - n.beat < 1.0:
                continue
            if n.d == _DOWN and n.y >= 1:
                ty = n.y - 1
            elif n.d == _UP and n.y <= 1:
                ty = n.y + 1
            else:
                continue
            if rng.random() < p:
                out.append(RawChain(n.c, n.beat, n.x, n.y, n.d, n.beat + 0.25, n.x, ty, int(rng.integers(3, 6)), 0.8))
    return sorted(out, key=lambda r: (r.beat, r.c))


# -- writers -------------------------------------------------------------------------------------

def _dump(doc: object) -> bytes:
    return json.dumps(doc, separators=(",", ":"), ensure_ascii=False).encode("utf-8")


def _difficulty_v2(raw: RawDifficulty) -> dict:
    notes = [{"_time": n.beat, "_lineIndex": n.x, "_lineLayer": n.y, "_type": n.c, "_cutDirection": n.d} for n in raw.notes]
    notes += [{"_time": b.beat, "_lineIndex": b.x, "_lineLayer": b.y, "_type": 3, "_cutDirection": 0} for b in raw.bombs]
    notes.sort(key=lambda o: o["_time"])
    walls = []
    for w in raw.walls:
        o = {"_time": w.beat, "_lineIndex": w.x, "_type": 0, "_duration": w.duration, "_width": w.w}
        if (w.y, w.h) == (2, 3):
            o["_type"] = 1
        elif (w.y, w.h) != (0, 5):
            o.update(_type=2, _lineLayer=w.y, _height=w.h)
        walls.append(o)
    sliders = [
        {
            "_colorType": a.c, "_headTime": a.beat, "_headLineIndex": a.x, "_headLineLayer": a.y,
            "_headCutDirection": a.d, "_headControlPointLengthMultiplier": a.mu, "_tailTime": a.tail_beat,
            "_tailLineIndex": a.tx, "_tailLineLayer": a.ty, "_tailCutDirection": a.td,
            "_tailControlPointLengthMultiplier": a.tmu, "_sliderMidAnchorMode": a.mid_anchor,
        }
        for a in raw.arcs
    ]
    events = [{"_time": b, "_type": 100, "_value": 0, "_floatValue": m} for b, m in (raw.bpm_events or [])]
    return {"_version": "2.6.0", "_notes": notes, "_sliders": sliders, "_obstacles": walls, "_events": events, "_waypoints": []}


def _difficulty_v3(raw: RawDifficulty) -> dict:
    return {
        "version": "3.3.0",
        "bpmEvents": [{"b": b, "m": m} for b, m in (raw.bpm_events or [])],
        "rotationEvents": [],
        "colorNotes": [{"b": n.beat, "x": n.x, "y": n.y, "c": n.c, "d": n.d, "a": n.a} for n in raw.notes],
        "bombNotes": [{"b": b.beat, "x": b.x, "y": b.y} for b in raw.bombs],
        "obstacles": [{"b": w.beat, "d": w.duration, "x": w.x, "y": w.y, "w": w.w, "h": w.h} for w in raw.walls],
        "sliders": [
            {"c": a.c, "b": a.beat, "x": a.x, "y": a.y, "d": a.d, "mu": a.mu, "tb": a.tail_beat, "tx": a.tx,
             "ty": a.ty, "tc": a.td, "tmu": a.tmu, "m": a.mid_anchor}
            for a in raw.arcs
        ],
        "burstSliders": [
            {"c": c.c, "b": c.beat, "x": c.x, "y": c.y, "d": c.d, "tb": c.tail_beat, "tx": c.tx, "ty": c.ty,
             "sc": c.slices, "s": c.squish}
            for c in raw.chains
        ],
        "waypoints": [],
        "basicBeatmapEvents": [],
        "colorBoostBeatmapEvents": [],
        "lightColorEventBoxGroups": [],
        "lightRotationEventBoxGroups": [],
        "lightTranslationEventBoxGroups": [],
        "basicEventTypesWithKeywords": {},
        "useNormalEventsAsCompatibleEvents": False,
    }


class _Rows:
    """De-duplicated data rows: the same geometry is written once and shared by index."""

    def __init__(self) -> None:
        self.rows: list[dict] = []
        self.index: dict[tuple, int] = {}

    def __call__(self, row: dict) -> int:
        key = tuple(sorted(row.items()))
        if key not in self.index:
            self.index[key] = len(self.rows)
            self.rows.append(row)
        return self.index[key]


def _difficulty_v4(raw: RawDifficulty) -> dict:
    nd, bd, od, ad, cd = _Rows(), _Rows(), _Rows(), _Rows(), _Rows()
    notes = [{"b": n.beat, "r": 0, "i": nd({"x": n.x, "y": n.y, "c": n.c, "d": n.d, "a": n.a})} for n in raw.notes]
    bombs = [{"b": b.beat, "r": 0, "i": bd({"x": b.x, "y": b.y})} for b in raw.bombs]
    walls = [{"b": w.beat, "r": 0, "i": od({"d": w.duration, "x": w.x, "y": w.y, "w": w.w, "h": w.h})} for w in raw.walls]
    arcs = [
        {
            "hb": a.beat, "tb": a.tail_beat, "hr": 0, "tr": 0,
            "hi": nd({"x": a.x, "y": a.y, "c": a.c, "d": a.d, "a": 0.0}),
            "ti": nd({"x": a.tx, "y": a.ty, "c": a.c, "d": a.td, "a": 0.0}),
            "ai": ad({"m": a.mu, "tm": a.tmu, "a": a.mid_anchor}),
        }
        for a in raw.arcs
    ]
    chains = [
        {
            "hb": c.beat, "tb": c.tail_beat, "hr": 0, "tr": 0,
            "i": nd({"x": c.x, "y": c.y, "c": c.c, "d": c.d, "a": 0.0}),
            "ci": cd({"tx": c.tx, "ty": c.ty, "c": c.slices, "s": c.squish}),
        }
        for c in raw.chains
    ]
    return {
        "version": "4.1.0",
        "colorNotes": notes, "colorNotesData": nd.rows,
        "bombNotes": bombs, "bombNotesData": bd.rows,
        "obstacles": walls, "obstaclesData": od.rows,
        "arcs": arcs, "arcsData": ad.rows,
        "chains": chains, "chainsData": cd.rows,
        "spawnRotations": [], "spawnRotationsData": [],
        "njsEvents": [], "njsEventData": [],
    }


def audio_regions(bpm: float, tempo: list[tuple[float, float]], end_beat: float, frequency: int = SAMPLE_RATE) -> list[dict]:
    """AudioData ``bpmData`` regions reproducing the tempo events up to ``end_beat`` (integer samples)."""
    timer = BeatTimer.from_bpm_events(bpm, tempo)
    cuts = sorted({0.0, *[b for b, _ in tempo if 0 < b < end_beat], end_beat})
    out = []
    for sb, eb in zip(cuts, cuts[1:]):
        out.append({"si": int(round(timer.second(sb) * frequency)), "ei": int(round(timer.second(eb) * frequency)), "sb": sb, "eb": eb})
    return out


def generate_map(
    seed: int,
    *,
    difficulties: Iterable[str] = ("Normal", "Expert"),
    version: str = "3",
    bpm: float = 120.0,
    duration_s: float = 60.0,
    nps: float | Mapping[str, float] | None = None,
    njs: float | Mapping[str, float] | None = None,
    bpm_change: bool = True,
    song_name: str | None = None,
) -> dict[str, bytes]:
    """A whole demo map as ``{file name: bytes}``: Info.dat, one file per difficulty (+ v4 audio/lightshow).

    ``nps``/``njs``: one value for every difficulty, a per-difficulty mapping, or None for the
    defaults (``DEFAULT_NPS``, ``DEFAULT_NJS``).
    """
    specs = generate_specs(seed, difficulties=difficulties, version=version, bpm=bpm, duration_s=duration_s, nps=nps, njs=njs, bpm_change=bpm_change)
    return write_map_files(specs, version=version, bpm=bpm, duration_s=duration_s, song_name=song_name or f"Robo-Saber demo {seed}")


def generate_specs(
    seed: int,
    *,
    difficulties: Iterable[str] = ("Normal", "Expert"),
    version: str = "3",
    bpm: float = 120.0,
    duration_s: float = 60.0,
    nps: float | Mapping[str, float] | None = None,
    njs: float | Mapping[str, float] | None = None,
    bpm_change: bool = True,
) -> list[DifficultySpec]:
    """The difficulty specs :func:`generate_map` writes (same arguments)."""
    tempo = tempo_events(bpm, duration_s, bpm_change)

    def pick(v: float | Mapping[str, float] | None, name: str) -> float | None:
        return v.get(name) if isinstance(v, Mapping) else v

    return [
        generate_difficulty_spec(seed, name, version=version, bpm=bpm, duration_s=duration_s, nps=pick(nps, name), njs=pick(njs, name), tempo=tempo)
        for name in difficulties
    ]


def write_map_files(
    specs: list[DifficultySpec], *, version: str, bpm: float, duration_s: float, song_name: str = "Robo-Saber demo"
) -> dict[str, bytes]:
    """Serialise difficulty specs and an Info.dat of the matching version into ``{file name: bytes}``.

    All specs share one tempo map (v4 stores it once, in AudioData.dat); ``bpm`` is the Info BPM.
    """
    if not specs:
        raise ValueError("a map needs at least one difficulty")
    tempo = specs[0].tempo
    if any(s.tempo != tempo for s in specs):
        raise ValueError("all difficulties of one map must share the tempo map")
    files: dict[str, bytes] = {}
    writer = {"2": _difficulty_v2, "3": _difficulty_v3, "4": _difficulty_v4}[version]
    for s in specs:
        files[s.filename] = _dump(writer(s.raw))
    if version == "4":
        end_beat = _beat_at(BeatTimer.from_bpm_events(bpm, tempo), duration_s)
        regions = audio_regions(bpm, tempo, end_beat)
        files["AudioData.dat"] = _dump(
            {"version": "4.0.0", "songChecksum": "", "songSampleCount": int(round(duration_s * SAMPLE_RATE)),
             "songFrequency": SAMPLE_RATE, "bpmData": regions, "lufsData": []}
        )
        files["Lightshow.dat"] = _dump({"version": "4.0.0", "basicEvents": [], "basicEventsData": []})
        info = {
            "version": "4.0.1",
            "song": {"title": song_name, "subTitle": "", "author": "Robo-Saber"},
            "audio": {"songFilename": "song.ogg", "songDuration": duration_s, "audioDataFilename": "AudioData.dat",
                      "bpm": bpm, "lufs": 0, "previewStartTime": 0, "previewDuration": 10},
            "songPreviewFilename": "song.ogg",
            "coverImageFilename": "cover.jpg",
            "environmentNames": ["DefaultEnvironment"],
            "colorSchemes": [],
            "difficultyBeatmaps": [
                {"characteristic": s.characteristic, "difficulty": s.difficulty,
                 "beatmapAuthors": {"mappers": ["robosaber.mapgen"], "lighters": []},
                 "environmentNameIdx": 0, "beatmapColorSchemeIdx": 0,
                 "noteJumpMovementSpeed": s.njs, "noteJumpStartBeatOffset": s.njs_offset,
                 "beatmapDataFilename": s.filename, "lightshowDataFilename": "Lightshow.dat", "customData": {}}
                for s in specs
            ],
            "customData": {SYNTHETIC_FLAG: True},
        }
    else:
        sets: dict[str, list[dict]] = {}
        for s in specs:
            sets.setdefault(s.characteristic, []).append(
                {"_difficulty": s.difficulty, "_difficultyRank": DIFFICULTY_RANKS[s.difficulty], "_beatmapFilename": s.filename,
                 "_noteJumpMovementSpeed": s.njs, "_noteJumpStartBeatOffset": s.njs_offset, "_customData": {}}
            )
        info = {
            "_version": "2.0.0" if version == "2" else "2.1.0",
            "_songName": song_name, "_songSubName": "", "_songAuthorName": "Robo-Saber", "_levelAuthorName": "robosaber.mapgen",
            "_beatsPerMinute": bpm, "_songTimeOffset": 0, "_shuffle": 0, "_shufflePeriod": 0.5,
            "_previewStartTime": 0, "_previewDuration": 10, "_songFilename": "song.egg", "_coverImageFilename": "cover.jpg",
            "_environmentName": "DefaultEnvironment", "_allDirectionsEnvironmentName": "GlassDesertEnvironment",
            "_customData": {SYNTHETIC_FLAG: True},
            "_difficultyBeatmapSets": [{"_beatmapCharacteristicName": k, "_difficultyBeatmaps": v} for k, v in sets.items()],
        }
    return {"Info.dat": _dump(info), **files}


def write_map_folder(files: Mapping[str, bytes], directory: str | os.PathLike[str]) -> Path:
    """Write ``{file name: bytes}`` into ``directory`` (created if needed); returns its path."""
    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    for name, data in files.items():
        (d / name).write_bytes(data)
    return d


def write_map_zip(files: Mapping[str, bytes], path: str | os.PathLike[str]) -> Path:
    """Write ``{file name: bytes}`` as a BeatSaver-style zip (files at the root, deflated, fixed dates)."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    with zipfile.ZipFile(p, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        for name, data in files.items():
            zf.writestr(zipfile.ZipInfo(name, date_time=(2020, 1, 1, 0, 0, 0)), data, compress_type=zipfile.ZIP_DEFLATED)
    return p

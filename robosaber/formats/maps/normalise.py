"""Beats-level objects -> the normalised :class:`Difficulty` (seconds, scoring types, chain links).

* Grid checks: lanes 0-3, layers 0-2, colours 0/1, cut directions 0-8; Mapping Extensions values
  (>= 1000) are named as such. Walls: left lane 0-3, bottom layer 0-2, width 0-4, height 0-5.
* Arcs and chains set the scoring type of the colour note at each end, matched on beat (within
  ``MATCH_BEATS``), lane, layer and colour (docs/beatsaber.md section 7, docs/map-formats.md section 10).
* Chains add ``slices - 1`` link rows (kind CHAIN_LINK) at times ``lerp(t_head, t_tail, i/(slices-1))``
  (interpolated in seconds, as the game does). Like the game's conversion into
  ``NoteData.CreateBurstSliderNoteData`` (decompiled ``BeatmapDataLoader``), the last link carries
  the tail's lane and layer, the others the head's, all with cut direction 8 (any): that is what
  their BSOR note ids encode. The links' drawn positions along the head->tail path follow from
  the :class:`Chain` kept in ``Difficulty.chains``.

One function per object kind converts it (``_colour_note_rows``, ``_chain_link_rows``, ``_bombs``,
``_walls``, ``_arcs``, ``_chains``); raw ``x``/``y`` become lane/layer columns in ``_grid_cells`` only,
and NJS is decided in ``_jump_params`` only.
"""

from __future__ import annotations

import bisect
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, fields

import numpy as np

from robosaber.errors import InputError
from robosaber.formats.maps.raw import RawDifficulty
from robosaber.game.jump import JumpParams, jump_params
from robosaber.game.objects import (
    Arc,
    Bombs,
    Chain,
    Difficulty,
    NoteKind,
    Notes,
    ScoringType,
    Walls,
    note_id,
)
from robosaber.game.timing import BeatTimer

#: Tolerance (beats) when matching an arc or chain end to a colour note.
MATCH_BEATS = 1e-3
#: No song is this many beats long (hours at any tempo); larger values are corrupt.
MAX_ABS_BEAT = 1e6
#: Upper bound on expanded chain links per difficulty (a guard against tiny files that explode).
MAX_CHAIN_LINKS = 1_000_000
ANY_DIRECTION = 8
#: The 4x3 grid every object must sit on: lanes 0-3 (left to right), layers 0-2 (bottom to top).
GRID_LANES = (0, 3)
GRID_LAYERS = (0, 2)


def _check_range(source: str, what: str, beats: list[float], values: list[int], field: str, lo: int, hi: int) -> None:
    for k, v in enumerate(values):
        if not lo <= v <= hi:
            extra = " (a Mapping Extensions value, out of scope)" if abs(v) >= 1000 else ""
            raise InputError(source, f"{what} {k} at beat {beats[k]:g} has {field} {v}, outside {lo}-{hi}{extra}")


def _check_cells(source: str, what: str, beats: list[float], lanes: list[int], layers: list[int], prefix: str = "") -> None:
    """Objects (or their ``prefix`` end, e.g. ``"tail "``) must sit on the 4x3 grid: lanes 0-3, layers 0-2."""
    _check_range(source, what, beats, lanes, f"{prefix}lane", *GRID_LANES)
    _check_range(source, what, beats, layers, f"{prefix}layer", *GRID_LAYERS)


def _check_beats(source: str, raw: RawDifficulty) -> None:
    groups = (
        ("note", [o.beat for o in raw.notes]),
        ("bomb", [o.beat for o in raw.bombs]),
        ("wall", [o.beat for o in raw.walls]),
        ("wall duration", [o.duration for o in raw.walls]),
        ("arc", [v for o in raw.arcs for v in (o.beat, o.tail_beat)]),
        ("chain", [v for o in raw.chains for v in (o.beat, o.tail_beat)]),
        ("BPM event", [b for b, _ in raw.bpm_events or []]),
    )
    for what, beats in groups:
        for v in beats:
            if abs(v) > MAX_ABS_BEAT:
                raise InputError(source, f"{what} beat {v:g} is beyond {MAX_ABS_BEAT:g} beats")


def _check_times(source: str, what: str, times: np.ndarray) -> None:
    if times.size and not np.all(np.isfinite(times)):
        raise InputError(source, f"{what} times are not finite after tempo conversion (BPM data out of range)")


def _validate_notes(raw: RawDifficulty, source: str) -> None:
    """Colour notes: on the grid, colour 0/1, cut direction 0-8."""
    n = raw.notes
    nb = [o.beat for o in n]
    _check_cells(source, "note", nb, [o.x for o in n], [o.y for o in n])
    _check_range(source, "note", nb, [o.c for o in n], "colour", 0, 1)
    _check_range(source, "note", nb, [o.d for o in n], "cut direction", 0, 8)


def _validate_bombs(raw: RawDifficulty, source: str) -> None:
    """Bombs: on the grid."""
    _check_cells(source, "bomb", [o.beat for o in raw.bombs], [o.x for o in raw.bombs], [o.y for o in raw.bombs])


def _validate_walls(raw: RawDifficulty, source: str) -> list[str]:
    """Walls: left lane and bottom layer on the grid, width 0-4 lanes, height 0-5 layers; warnings for
    walls without volume or reaching right of lane 3 (legal, so not errors)."""
    warnings: list[str] = []
    w = raw.walls
    wb = [o.beat for o in w]
    _check_cells(source, "wall", wb, [o.x for o in w], [o.y for o in w])
    _check_range(source, "wall", wb, [o.w for o in w], "width", 0, 4)
    _check_range(source, "wall", wb, [o.h for o in w], "height", 0, 5)
    empty = sum(1 for o in w if o.w == 0 or o.h == 0 or o.duration <= 0)
    if empty:
        warnings.append(f"{source}: {empty} walls have zero width, zero height or non-positive duration (no volume)")
    wide = sum(1 for o in w if o.x + o.w > 4)
    if wide:
        warnings.append(f"{source}: {wide} walls extend right of lane 3")
    return warnings


def _validate_arcs_chains(raw: RawDifficulty, source: str) -> None:
    """Arcs and chains: both ends on the grid, colour 0/1, codes in range; chains expand to a bounded
    number of links and have a non-zero squish."""
    for what, objs in (("arc", raw.arcs), ("chain", raw.chains)):
        ab = [o.beat for o in objs]
        _check_range(source, what, ab, [o.c for o in objs], "colour", 0, 1)
        _check_cells(source, what, ab, [o.x for o in objs], [o.y for o in objs], "head ")
        _check_range(source, what, ab, [o.d for o in objs], "head cut direction", 0, 8)
        _check_cells(source, what, ab, [o.tx for o in objs], [o.ty for o in objs], "tail ")
    ab = [o.beat for o in raw.arcs]
    _check_range(source, "arc", ab, [o.td for o in raw.arcs], "tail cut direction", 0, 8)
    _check_range(source, "arc", ab, [o.mid_anchor for o in raw.arcs], "mid-anchor mode", 0, 2)
    cb = [o.beat for o in raw.chains]
    _check_range(source, "chain", cb, [o.slices for o in raw.chains], "slice count", 1, 10_000)
    n_links = sum(ch.slices - 1 for ch in raw.chains)
    if n_links > MAX_CHAIN_LINKS:
        raise InputError(source, f"chains expand to {n_links} links (more than {MAX_CHAIN_LINKS})")
    for k, ch in enumerate(raw.chains):
        if ch.squish == 0:
            raise InputError(source, f"chain {k} at beat {ch.beat:g} has squish 0 (crashes the game)")


def _validate(raw: RawDifficulty, source: str) -> list[str]:
    """Raise :class:`InputError` on the first out-of-range value (checked kind by kind); warnings otherwise."""
    _check_beats(source, raw)
    _validate_notes(raw, source)
    _validate_bombs(raw, source)
    warnings = _validate_walls(raw, source)
    _validate_arcs_chains(raw, source)
    return warnings


class _NoteIndex:
    """Colour notes grouped by (lane, layer, colour), sorted by beat, for end-point matching."""

    def __init__(self, raw: RawDifficulty) -> None:
        groups: dict[tuple[int, int, int], list[tuple[float, int]]] = {}
        for i, o in enumerate(raw.notes):
            groups.setdefault((o.x, o.y, o.c), []).append((o.beat, i))
        self.groups = {k: (sorted(v)) for k, v in groups.items()}
        self.beats = {k: [b for b, _ in v] for k, v in self.groups.items()}

    def find(self, x: int, y: int, c: int, beat: float) -> int:
        """Index of the nearest colour note within MATCH_BEATS, or -1."""
        key = (x, y, c)
        if key not in self.groups:
            return -1
        bs = self.beats[key]
        j = bisect.bisect_left(bs, beat - MATCH_BEATS)
        best, best_d = -1, MATCH_BEATS
        while j < len(bs) and bs[j] <= beat + MATCH_BEATS:
            d = abs(bs[j] - beat)
            if d <= best_d:
                best, best_d = self.groups[key][j][1], d
            j += 1
        return best


class _EndBeats:
    """Beats of arc or chain ends by ``(lane, layer, colour)``, for ends that meet another slider's end."""

    def __init__(self, ends: Iterable[tuple[int, int, int, float]]) -> None:
        self.beats: dict[tuple[int, int, int], list[float]] = {}
        for x, y, c, beat in ends:
            self.beats.setdefault((x, y, c), []).append(beat)

    def has(self, x: int, y: int, c: int, beat: float) -> bool:
        """Whether an end sits at this lane, layer and colour within ``MATCH_BEATS`` of ``beat``."""
        return any(abs(b - beat) <= MATCH_BEATS for b in self.beats.get((x, y, c), []))


def _note_scoring_type(chain_head: bool, arc_head: bool, arc_tail: bool) -> int:
    if chain_head:
        if arc_head and arc_tail:
            return ScoringType.CHAIN_HEAD_ARC_HEAD_ARC_TAIL
        if arc_head:
            return ScoringType.CHAIN_HEAD_ARC_HEAD
        if arc_tail:
            return ScoringType.CHAIN_HEAD_ARC_TAIL
        return ScoringType.CHAIN_HEAD
    if arc_head and arc_tail:
        return ScoringType.ARC_HEAD_ARC_TAIL
    if arc_head:
        return ScoringType.ARC_HEAD
    if arc_tail:
        return ScoringType.ARC_TAIL
    return ScoringType.NORMAL


@dataclass
class _EndMatches:
    """Which colour notes (rows of ``RawDifficulty.notes``) are a chain head, an arc head or an arc tail."""

    chain_head: np.ndarray
    arc_head: np.ndarray
    arc_tail: np.ndarray
    #: Arc heads by cell, for the chain links an arc starts on (ChainLinkArcHead).
    arc_heads: _EndBeats
    unmatched_arc_ends: int
    headless_chains: int

    def scoring_types(self) -> list[int]:
        """Scoring type of every colour note, in file order."""
        return [int(_note_scoring_type(h, ah, at)) for h, ah, at in zip(self.chain_head, self.arc_head, self.arc_tail)]

    def warnings(self, source: str) -> list[str]:
        out = []
        if self.unmatched_arc_ends:
            out.append(f"{source}: {self.unmatched_arc_ends} arc ends match no colour note")
        if self.headless_chains:
            out.append(f"{source}: {self.headless_chains} chains have no colour note at their head")
        return out


def _match_ends(raw: RawDifficulty) -> _EndMatches:
    """Match arc heads and tails and chain heads to colour notes on beat (``MATCH_BEATS``), lane, layer, colour."""
    index = _NoteIndex(raw)
    n = len(raw.notes)
    chain_head = np.zeros(n, dtype=bool)
    arc_head = np.zeros(n, dtype=bool)
    arc_tail = np.zeros(n, dtype=bool)
    chain_tails = _EndBeats((ch.tx, ch.ty, ch.c, ch.tail_beat) for ch in raw.chains)
    unmatched = 0
    for a in raw.arcs:
        h = index.find(a.x, a.y, a.c, a.beat)
        t = index.find(a.tx, a.ty, a.c, a.tail_beat)
        if h >= 0:
            arc_head[h] = True
        elif not chain_tails.has(a.x, a.y, a.c, a.beat):
            unmatched += 1  # an arc may also start on a chain's last link (ChainLinkArcHead)
        if t >= 0:
            arc_tail[t] = True
        else:
            unmatched += 1
    headless = 0
    for ch in raw.chains:
        h = index.find(ch.x, ch.y, ch.c, ch.beat)
        if h >= 0:
            chain_head[h] = True
        else:
            headless += 1
    arc_heads = _EndBeats((a.x, a.y, a.c, a.beat) for a in raw.arcs)
    return _EndMatches(chain_head, arc_head, arc_tail, arc_heads, unmatched, headless)


def _jump_params(timer: BeatTimer, njs: float | None, njs_offset: float, difficulty: str, source: str) -> tuple[JumpParams, list[str]]:
    """Jump timing (NJS in m/s, start-beat offset in beats) with the game's fallback for a missing NJS.

    The one place NJS is decided; it holds for the whole difficulty (NJS events that change it
    through the song would be resolved here, per object).
    """
    jp = jump_params(timer.info_bpm, njs, njs_offset, difficulty, "game")
    warn = []
    if jp.njs_fallback_used:
        warn.append(f"{source}: NJS {njs} is missing or not positive; game fallback {jp.njs:g} used")
    return jp, warn


def _grid_cells(lanes: Sequence[int], layers: Sequence[int]) -> tuple[np.ndarray, np.ndarray]:
    """Normalised ``lane`` (0-3) and ``layer`` (0-2) columns, int32, of objects placed at raw ``x``/``y``.

    The one place every object kind's raw placement becomes the normalised one; :func:`_validate`
    keeps objects on the 4x3 grid, so this is a cast.
    """
    return np.asarray(lanes, dtype=np.int32), np.asarray(layers, dtype=np.int32)


@dataclass
class _NoteRows:
    """Rows of the ``Notes`` table from one source (colour notes or chain links), unsorted.

    Song times in seconds, beats, lanes 0-3, layers 0-2, colour 0/1, cut-direction codes 0-8,
    angles in degrees.
    """

    time_s: np.ndarray
    beat: np.ndarray
    lane: np.ndarray
    layer: np.ndarray
    colour: np.ndarray
    direction: np.ndarray
    angle: np.ndarray
    scoring_type: np.ndarray
    kind: np.ndarray


def _colour_note_rows(raw: RawDifficulty, timer: BeatTimer, ends: _EndMatches) -> _NoteRows:
    """Colour notes in file order, with the scoring types their arc and chain ends give them."""
    notes = raw.notes
    beat = np.asarray([o.beat for o in notes], dtype=np.float64)
    lane, layer = _grid_cells([o.x for o in notes], [o.y for o in notes])
    return _NoteRows(
        time_s=timer.seconds(beat),
        beat=beat,
        lane=lane,
        layer=layer,
        colour=np.asarray([o.c for o in notes], dtype=np.int32),
        direction=np.asarray([o.d for o in notes], dtype=np.int32),
        angle=np.asarray([o.a for o in notes], dtype=np.float64),
        scoring_type=np.asarray(ends.scoring_types(), dtype=np.int32),
        kind=np.full(len(notes), int(NoteKind.NOTE), dtype=np.int32),
    )


def _chain_link_rows(chains: list[Chain], arc_heads: _EndBeats) -> _NoteRows:
    """The ``slice_count - 1`` links of every chain (in the chains' order), cut direction any."""
    beats: list[float] = []
    times: list[float] = []
    lanes: list[int] = []
    layers: list[int] = []
    colours: list[int] = []
    stypes: list[int] = []
    for ch in chains:
        last = ch.slice_count - 1
        for i in range(1, ch.slice_count):
            u = i / last
            beats.append(ch.head_beat + (ch.tail_beat - ch.head_beat) * u)
            # The game interpolates link times in seconds between the converted head and tail.
            times.append(ch.head_time_s + (ch.tail_time_s - ch.head_time_s) * u)
            # As the game's BurstSlider conversion does: the last link sits at the tail, the others
            # carry the head's lane and layer (their drawn positions come from the Chain).
            lanes.append(ch.tail_lane if i == last else ch.head_lane)
            layers.append(ch.tail_layer if i == last else ch.head_layer)
            colours.append(ch.colour)
            on_arc = i == last and arc_heads.has(ch.tail_lane, ch.tail_layer, ch.colour, ch.tail_beat)
            stypes.append(int(ScoringType.CHAIN_LINK_ARC_HEAD if on_arc else ScoringType.CHAIN_LINK))
    n = len(beats)
    lane, layer = _grid_cells(lanes, layers)
    return _NoteRows(
        time_s=np.asarray(times, dtype=np.float64),
        beat=np.asarray(beats, dtype=np.float64),
        lane=lane,
        layer=layer,
        colour=np.asarray(colours, dtype=np.int32),
        direction=np.full(n, ANY_DIRECTION, dtype=np.int32),
        angle=np.zeros(n, dtype=np.float64),
        scoring_type=np.asarray(stypes, dtype=np.int32),
        kind=np.full(n, int(NoteKind.CHAIN_LINK), dtype=np.int32),
    )


def _sorted_notes(parts: Sequence[_NoteRows], source: str) -> Notes:
    """One ``Notes`` table from row sources, by one stable sort on time (ties keep source order), with note ids."""
    col = {f.name: np.concatenate([getattr(p, f.name) for p in parts]) for f in fields(_NoteRows)}
    _check_times(source, "note", col["time_s"])
    order = np.argsort(col["time_s"], kind="stable")
    col = {k: v[order] for k, v in col.items()}
    ids = np.array(
        [
            note_id(int(s), int(x), int(y), int(c), int(d))
            for s, x, y, c, d in zip(col["scoring_type"], col["lane"], col["layer"], col["colour"], col["direction"])
        ],
        dtype=np.int64,
    )
    return Notes(**col, note_id=ids)


def _bombs(raw: RawDifficulty, timer: BeatTimer, source: str) -> Bombs:
    """Bombs sorted by song time (s)."""
    beat = np.array([o.beat for o in raw.bombs], dtype=np.float64)
    time_s = timer.seconds(beat)
    _check_times(source, "bomb", time_s)
    order = np.argsort(time_s, kind="stable")
    lane, layer = _grid_cells([o.x for o in raw.bombs], [o.y for o in raw.bombs])
    return Bombs(time_s=time_s[order], beat=beat[order], lane=lane[order], layer=layer[order])


def _walls(raw: RawDifficulty, timer: BeatTimer, source: str) -> Walls:
    """Walls sorted by start time (s); durations convert both ends (beats -> seconds across tempo changes)."""
    w = raw.walls
    beat = np.array([o.beat for o in w], dtype=np.float64)
    dur = np.array([o.duration for o in w], dtype=np.float64)
    time_s = timer.seconds(beat)
    _check_times(source, "wall", np.concatenate([time_s, timer.seconds(beat + dur)]))
    order = np.argsort(time_s, kind="stable")
    lane, layer = _grid_cells([o.x for o in w], [o.y for o in w])
    return Walls(
        time_s=time_s[order],
        beat=beat[order],
        duration_s=timer.durations(beat, dur)[order],
        duration_beats=dur[order],
        lane=lane[order],
        layer=layer[order],
        width=np.array([o.w for o in w], dtype=np.int32)[order],
        height=np.array([o.h for o in w], dtype=np.int32)[order],
    )


def _arcs(raw: RawDifficulty, timer: BeatTimer) -> list[Arc]:
    """Arcs in file order, both ends converted to song time (s)."""
    head_t = timer.seconds([a.beat for a in raw.arcs]).tolist()
    tail_t = timer.seconds([a.tail_beat for a in raw.arcs]).tolist()
    return [
        Arc(a.c, a.beat, th, a.x, a.y, a.d, a.tail_beat, tt, a.tx, a.ty, a.td, a.mid_anchor)
        for a, th, tt in zip(raw.arcs, head_t, tail_t)
    ]


def _chains(raw: RawDifficulty, timer: BeatTimer) -> list[Chain]:
    """Chains in file order, both ends converted to song time (s)."""
    head_t = timer.seconds([ch.beat for ch in raw.chains]).tolist()
    tail_t = timer.seconds([ch.tail_beat for ch in raw.chains]).tolist()
    return [
        Chain(ch.c, ch.beat, th, ch.x, ch.y, ch.d, ch.tail_beat, tt, ch.tx, ch.ty, ch.slices, ch.squish)
        for ch, th, tt in zip(raw.chains, head_t, tail_t)
    ]


def build_difficulty(
    raw: RawDifficulty,
    timer: BeatTimer,
    *,
    source: str,
    characteristic: str,
    difficulty: str,
    rank: int,
    filename: str,
    njs: float | None,
    njs_offset: float,
    requirements: list[str] | None = None,
    warnings: list[str] | None = None,
) -> Difficulty:
    """Convert one parsed difficulty to the normalised model; ``timer`` maps its beats to seconds."""
    warn = list(raw.warnings) + list(warnings or []) + _validate(raw, source)
    jp, jump_warnings = _jump_params(timer, njs, njs_offset, difficulty, source)
    ends = _match_ends(raw)
    warn += jump_warnings + ends.warnings(source)
    arcs = _arcs(raw, timer)
    chains = _chains(raw, timer)
    # Links are expanded in file order, so links of different chains at one time keep that order.
    notes = _sorted_notes([_colour_note_rows(raw, timer, ends), _chain_link_rows(chains, ends.arc_heads)], source)
    bombs = _bombs(raw, timer, source)
    walls = _walls(raw, timer, source)
    _check_times(source, "arc and chain", np.array([t for o in [*arcs, *chains] for t in (o.head_time_s, o.tail_time_s)]))
    arcs.sort(key=lambda a: a.head_time_s)
    chains.sort(key=lambda c: c.head_time_s)

    return Difficulty(
        characteristic=characteristic,
        difficulty=difficulty,
        rank=rank,
        filename=filename,
        version=raw.version,
        njs=jp.njs,
        njs_offset=jp.offset_beats,
        bpm=timer.info_bpm,
        notes=notes,
        bombs=bombs,
        walls=walls,
        arcs=arcs,
        chains=chains,
        requirements=list(requirements or []),
        warnings=warn,
    )

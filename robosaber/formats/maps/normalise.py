"""Beats-level objects -> the normalised :class:`Difficulty` (seconds, scoring types, chain links).

* Checks: colours 0/1, cut directions 0-8 (Mapping Extensions' free angles 1000-1360 and dots
  2000-2360 are read as a down arrow or a dot turned by that angle), codes in range. Positions are
  **not** limited to the 4x3 grid: objects off it (lanes below 0 or above 3, layers outside 0-2,
  Mapping Extensions' precise values) keep their real positions (``robosaber.formats.maps.grid``)
  and are counted into ``Difficulty.n_out_of_grid``.
* Arcs and chains set the scoring type of the colour note at each end, matched on beat (within
  ``MATCH_BEATS``), lane, layer and colour (docs/beatsaber.md section 7, docs/map-formats.md section 10).
* Chains add ``slices - 1`` link rows (kind CHAIN_LINK) at times ``lerp(t_head, t_tail, i/(slices-1))``
  (interpolated in seconds, as the game does). Like the game's conversion into
  ``NoteData.CreateBurstSliderNoteData`` (decompiled ``BeatmapDataLoader``), the last link carries
  the tail's lane and layer, the others the head's, all with cut direction 8 (any): that is what
  their BSOR note ids encode. The links' drawn positions along the head->tail path follow from
  the :class:`Chain` kept in ``Difficulty.chains``.
* NJS: the Info value (with the game's fallback), changed through the song by v4.1 NJS events
  (``robosaber.game.njs_events``); every note, bomb and wall carries the NJS at its own time.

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
from robosaber.formats.maps import grid, limits
from robosaber.formats.maps.raw import RawDifficulty
from robosaber.game.easing import known as known_easing
from robosaber.game.jump import JumpParams, jump_params
from robosaber.game.njs_events import NjsEvent, njs_at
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
DOWN = 1
#: Mapping Extensions' free-angle cut directions: 1000-1360 (arrows, clockwise from down) and
#: 2000-2360 (dots), README of Kylemc1413/MappingExtensions ("360 Degree note Rotation").
ME_ANGLE_ARROW = (1000, 1360)
ME_ANGLE_DOT = (2000, 2360)


def _check_range(source: str, what: str, beats: list[float], values: list[int], field: str, lo: int, hi: int) -> None:
    for k, v in enumerate(values):
        if not lo <= v <= hi:
            raise InputError(source, f"{what} {k} at beat {beats[k]:g} has {field} {v}, outside {lo}-{hi}")


def _me_angle(d: int) -> bool:
    return ME_ANGLE_ARROW[0] <= d <= ME_ANGLE_ARROW[1] or ME_ANGLE_DOT[0] <= d <= ME_ANGLE_DOT[1]


def _check_directions(source: str, what: str, beats: list[float], values: list[int], field: str) -> None:
    for k, v in enumerate(values):
        if not (0 <= v <= ANY_DIRECTION or _me_angle(v)):
            raise InputError(
                source,
                f"{what} {k} at beat {beats[k]:g} has {field} {v}, outside 0-8 "
                f"(and not a Mapping Extensions angle 1000-1360 or 2000-2360)",
            )


def _check_beats(source: str, raw: RawDifficulty) -> None:
    groups = (
        ("note", [o.beat for o in raw.notes]),
        ("bomb", [o.beat for o in raw.bombs]),
        ("wall", [o.beat for o in raw.walls]),
        ("wall duration", [o.duration for o in raw.walls]),
        ("arc", [v for o in raw.arcs for v in (o.beat, o.tail_beat)]),
        ("chain", [v for o in raw.chains for v in (o.beat, o.tail_beat)]),
        ("BPM event", [b for b, _ in raw.bpm_events or []]),
        ("NJS event", [e[0] for e in raw.njs_events]),
    )
    for what, beats in groups:
        for v in beats:
            if abs(v) > MAX_ABS_BEAT:
                raise InputError(source, f"{what} beat {v:g} is beyond {MAX_ABS_BEAT:g} beats")


def _check_times(source: str, what: str, times: np.ndarray) -> None:
    if times.size and not np.all(np.isfinite(times)):
        raise InputError(source, f"{what} times are not finite after tempo conversion (BPM data out of range)")
    if times.size:
        limits.check_song_time(float(times[np.argmax(np.abs(times))]), source, f"a {what}")


def _validate_notes(raw: RawDifficulty, source: str) -> None:
    """Colour notes: colour 0/1, cut direction 0-8 or a Mapping Extensions angle (any position)."""
    n = raw.notes
    nb = [o.beat for o in n]
    _check_range(source, "note", nb, [o.c for o in n], "colour", 0, 1)
    _check_directions(source, "note", nb, [o.d for o in n], "cut direction")


def _validate_walls(raw: RawDifficulty, source: str) -> list[str]:
    """Walls may sit anywhere and have any size; warnings for walls without volume."""
    warnings: list[str] = []
    w = raw.walls
    empty = sum(1 for o in w if o.w == 0 or o.h == 0 or o.duration <= 0)
    if empty:
        warnings.append(f"{source}: {empty} walls have zero width, zero height or non-positive duration (no volume)")
    return warnings


def _validate_arcs_chains(raw: RawDifficulty, source: str) -> None:
    """Arcs and chains: colour 0/1, codes in range (any position); chains expand to a bounded
    number of links and have a non-zero squish."""
    for what, objs in (("arc", raw.arcs), ("chain", raw.chains)):
        ab = [o.beat for o in objs]
        _check_range(source, what, ab, [o.c for o in objs], "colour", 0, 1)
        _check_directions(source, what, ab, [o.d for o in objs], "head cut direction")
    ab = [o.beat for o in raw.arcs]
    _check_directions(source, "arc", ab, [o.td for o in raw.arcs], "tail cut direction")
    _check_range(source, "arc", ab, [o.mid_anchor for o in raw.arcs], "mid-anchor mode", 0, 2)
    cb = [o.beat for o in raw.chains]
    _check_range(source, "chain", cb, [o.slices for o in raw.chains], "slice count", 1, 10_000)
    n_links = sum(ch.slices - 1 for ch in raw.chains)
    if n_links > MAX_CHAIN_LINKS:
        raise InputError(source, f"chains expand to {n_links} links (more than {MAX_CHAIN_LINKS})")
    for k, ch in enumerate(raw.chains):
        if ch.squish == 0:
            raise InputError(source, f"chain {k} at beat {ch.beat:g} has squish 0 (crashes the game)")


def _validate_njs_events(raw: RawDifficulty, source: str) -> list[str]:
    """NJS events: finite beats (checked with the objects); unknown easings earn a warning (they step)."""
    bad = sorted({e for _, _, _, e in raw.njs_events if not known_easing(e)})
    if bad:
        return [f"{source}: NJS events use unknown easing codes {bad} (applied as steps)"]
    return []


def _validate(raw: RawDifficulty, source: str) -> list[str]:
    """Raise :class:`InputError` on the first out-of-range value (checked kind by kind); warnings otherwise."""
    limits.check_object_count(len(raw.notes) + len(raw.bombs) + len(raw.walls) + len(raw.arcs) + len(raw.chains), source)
    _check_beats(source, raw)
    _validate_notes(raw, source)
    warnings = _validate_walls(raw, source)
    _validate_arcs_chains(raw, source)
    return warnings + _validate_njs_events(raw, source)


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


@dataclass(frozen=True)
class _Jump:
    """Jump timing of a difficulty: the Info-based parameters and the NJS events that change the NJS."""

    params: JumpParams
    events: list[NjsEvent]
    event_times_s: np.ndarray

    def njs(self, times_s: np.ndarray) -> np.ndarray:
        """NJS (m/s) of objects at song times ``times_s``."""
        return njs_at(self.params.njs, self.events, self.event_times_s, np.asarray(times_s, dtype=np.float64))


def _jump_params(
    timer: BeatTimer, njs: float | None, njs_offset: float, difficulty: str, source: str, raw: RawDifficulty
) -> tuple[_Jump, list[str]]:
    """Jump timing (NJS in m/s, start-beat offset in beats) with the game's fallback for a missing NJS,
    and the file's v4.1 NJS events (relative to that NJS, sorted by beat).

    The one place NJS is decided: every object's NJS is :meth:`_Jump.njs` at its own time.
    """
    jp = jump_params(timer.info_bpm, njs, njs_offset, difficulty, "game")
    warn = []
    if jp.njs_fallback_used:
        warn.append(f"{source}: NJS {njs} is missing or not positive; game fallback {jp.njs:g} used")
    events = sorted((NjsEvent(b, d, p, e) for b, d, p, e in raw.njs_events), key=lambda e: e.beat)
    times = timer.seconds(np.array([e.beat for e in events], dtype=np.float64))
    _check_times(source, "NJS event", times)
    return _Jump(jp, events, times), warn


@dataclass(frozen=True)
class _Cells:
    """Lane and layer columns of objects: whole cells (int32), exact positions (float64, lane and
    layer units) and the raw file values (int64, for BSOR note ids)."""

    lane: np.ndarray
    layer: np.ndarray
    lane_pos: np.ndarray
    layer_pos: np.ndarray
    raw_lane: np.ndarray
    raw_layer: np.ndarray


def _grid_cells(lanes: Sequence[int], layers: Sequence[int]) -> _Cells:
    """Normalised lane and layer columns of objects placed at raw ``x``/``y``.

    The one place every object kind's raw placement becomes the normalised one: Mapping Extensions'
    precise values are decoded (``grid.lane_position``, ``grid.layer_position``), anything else is
    taken as it is, on the grid or off it; cells are the positions rounded to whole lanes and layers.
    """
    raw_lane = np.asarray(lanes, dtype=np.int64)
    raw_layer = np.asarray(layers, dtype=np.int64)
    lane_pos = grid.lane_position(raw_lane)
    layer_pos = grid.layer_position(raw_layer)
    return _Cells(grid.cells(lane_pos), grid.cells(layer_pos), lane_pos, layer_pos, raw_lane, raw_layer)


def _directions(codes: Sequence[int], angles: Sequence[float]) -> tuple[np.ndarray, np.ndarray]:
    """Cut-direction codes 0-8 and counter-clockwise angle offsets (degrees): Mapping Extensions'
    free angles (clockwise from down) become a down arrow (1000-1360) or a dot (2000-2360) turned the
    other way round, since the map's angle offset counts counter-clockwise."""
    d = np.asarray(codes, dtype=np.int64)
    a = np.asarray(angles, dtype=np.float64).copy()
    arrow = (d >= ME_ANGLE_ARROW[0]) & (d <= ME_ANGLE_ARROW[1])
    dot = (d >= ME_ANGLE_DOT[0]) & (d <= ME_ANGLE_DOT[1])
    a[arrow] -= d[arrow] - ME_ANGLE_ARROW[0]
    a[dot] -= d[dot] - ME_ANGLE_DOT[0]
    out = np.where(arrow, DOWN, np.where(dot, ANY_DIRECTION, d)).astype(np.int32)
    return out, a


@dataclass
class _NoteRows:
    """Rows of the ``Notes`` table from one source (colour notes or chain links), unsorted.

    Song times in seconds, beats, lanes and layers (cells and exact positions), colour 0/1,
    cut-direction codes 0-8, angles in degrees; ``raw_*`` are the file's values the BSOR note id
    is built from (dropped once the ids are made).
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
    lane_pos: np.ndarray
    layer_pos: np.ndarray
    raw_lane: np.ndarray
    raw_layer: np.ndarray
    raw_direction: np.ndarray


def _colour_note_rows(raw: RawDifficulty, timer: BeatTimer, ends: _EndMatches) -> _NoteRows:
    """Colour notes in file order, with the scoring types their arc and chain ends give them."""
    notes = raw.notes
    beat = np.asarray([o.beat for o in notes], dtype=np.float64)
    c = _grid_cells([o.x for o in notes], [o.y for o in notes])
    direction, angle = _directions([o.d for o in notes], [o.a for o in notes])
    return _NoteRows(
        time_s=timer.seconds(beat),
        beat=beat,
        lane=c.lane,
        layer=c.layer,
        colour=np.asarray([o.c for o in notes], dtype=np.int32),
        direction=direction,
        angle=angle,
        scoring_type=np.asarray(ends.scoring_types(), dtype=np.int32),
        kind=np.full(len(notes), int(NoteKind.NOTE), dtype=np.int32),
        lane_pos=c.lane_pos,
        layer_pos=c.layer_pos,
        raw_lane=c.raw_lane,
        raw_layer=c.raw_layer,
        raw_direction=np.asarray([o.d for o in notes], dtype=np.int64),
    )


def _end_pos(cell: tuple[int, int], pos: tuple[float, float] | None) -> tuple[float, float]:
    return (float(cell[0]), float(cell[1])) if pos is None else pos


def _chain_link_rows(chains: list[Chain], arc_heads: _EndBeats) -> _NoteRows:
    """The ``slice_count - 1`` links of every chain (in the chains' order), cut direction any."""
    beats: list[float] = []
    times: list[float] = []
    cells: list[tuple[int, int]] = []
    pos: list[tuple[float, float]] = []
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
            if i == last:
                cells.append((ch.tail_lane, ch.tail_layer))
                pos.append(_end_pos(cells[-1], ch.tail_pos))
            else:
                cells.append((ch.head_lane, ch.head_layer))
                pos.append(_end_pos(cells[-1], ch.head_pos))
            colours.append(ch.colour)
            on_arc = i == last and arc_heads.has(ch.tail_lane, ch.tail_layer, ch.colour, ch.tail_beat)
            stypes.append(int(ScoringType.CHAIN_LINK_ARC_HEAD if on_arc else ScoringType.CHAIN_LINK))
    n = len(beats)
    cell = np.asarray(cells, dtype=np.int32).reshape(n, 2)
    p = np.asarray(pos, dtype=np.float64).reshape(n, 2)
    return _NoteRows(
        time_s=np.asarray(times, dtype=np.float64),
        beat=np.asarray(beats, dtype=np.float64),
        lane=cell[:, 0].copy(),
        layer=cell[:, 1].copy(),
        colour=np.asarray(colours, dtype=np.int32),
        direction=np.full(n, ANY_DIRECTION, dtype=np.int32),
        angle=np.zeros(n, dtype=np.float64),
        scoring_type=np.asarray(stypes, dtype=np.int32),
        kind=np.full(n, int(NoteKind.CHAIN_LINK), dtype=np.int32),
        lane_pos=p[:, 0].copy(),
        layer_pos=p[:, 1].copy(),
        raw_lane=cell[:, 0].astype(np.int64),
        raw_layer=cell[:, 1].astype(np.int64),
        raw_direction=np.full(n, ANY_DIRECTION, dtype=np.int64),
    )


def _sorted_notes(parts: Sequence[_NoteRows], jump: _Jump, source: str) -> Notes:
    """One ``Notes`` table from row sources, by one stable sort on time (ties keep source order), with
    BSOR note ids (from the file's raw values) and each note's NJS."""
    col = {f.name: np.concatenate([getattr(p, f.name) for p in parts]) for f in fields(_NoteRows)}
    _check_times(source, "note", col["time_s"])
    order = np.argsort(col["time_s"], kind="stable")
    col = {k: v[order] for k, v in col.items()}
    ids = np.array(
        [
            note_id(int(s), int(x), int(y), int(c), int(d))
            for s, x, y, c, d in zip(col["scoring_type"], col.pop("raw_lane"), col.pop("raw_layer"), col["colour"], col.pop("raw_direction"))
        ],
        dtype=np.int64,
    )
    return Notes(**col, note_id=ids, njs=jump.njs(col["time_s"]))


def _bombs(raw: RawDifficulty, timer: BeatTimer, jump: _Jump, source: str) -> Bombs:
    """Bombs sorted by song time (s)."""
    beat = np.array([o.beat for o in raw.bombs], dtype=np.float64)
    time_s = timer.seconds(beat)
    _check_times(source, "bomb", time_s)
    order = np.argsort(time_s, kind="stable")
    c = _grid_cells([o.x for o in raw.bombs], [o.y for o in raw.bombs])
    return Bombs(
        time_s=time_s[order],
        beat=beat[order],
        lane=c.lane[order],
        layer=c.layer[order],
        lane_pos=c.lane_pos[order],
        layer_pos=c.layer_pos[order],
        njs=jump.njs(time_s[order]),
    )


def _walls(raw: RawDifficulty, timer: BeatTimer, jump: _Jump, source: str) -> Walls:
    """Walls sorted by start time (s); durations convert both ends (beats -> seconds across tempo changes)."""
    w = raw.walls
    beat = np.array([o.beat for o in w], dtype=np.float64)
    dur = np.array([o.duration for o in w], dtype=np.float64)
    time_s = timer.seconds(beat)
    _check_times(source, "wall", np.concatenate([time_s, timer.seconds(beat + dur)]))
    order = np.argsort(time_s, kind="stable")
    c = _grid_cells([o.x for o in w], [o.y for o in w])
    width = grid.wall_width([o.w for o in w])[order]
    height = grid.wall_height([o.h for o in w])[order]
    return Walls(
        time_s=time_s[order],
        beat=beat[order],
        duration_s=timer.durations(beat, dur)[order],
        duration_beats=dur[order],
        lane=c.lane[order],
        layer=c.layer[order],
        width=grid.cells(width),
        height=grid.cells(height),
        lane_pos=c.lane_pos[order],
        layer_pos=c.layer_pos[order],
        width_lanes=width,
        height_layers=height,
        njs=jump.njs(time_s[order]),
    )


def _exact_pos(x: int, y: int) -> tuple[tuple[int, int], tuple[float, float] | None]:
    """Cell and (when it differs from the cell) exact position of one raw arc or chain end."""
    c = _grid_cells([x], [y])
    cell = (int(c.lane[0]), int(c.layer[0]))
    exact = (float(c.lane_pos[0]), float(c.layer_pos[0]))
    return cell, (None if exact == (float(cell[0]), float(cell[1])) else exact)


def _arcs(raw: RawDifficulty, timer: BeatTimer) -> list[Arc]:
    """Arcs in file order, both ends converted to song time (s)."""
    head_t = timer.seconds([a.beat for a in raw.arcs]).tolist()
    tail_t = timer.seconds([a.tail_beat for a in raw.arcs]).tolist()
    out = []
    for a, th, tt in zip(raw.arcs, head_t, tail_t):
        (hx, hy), hp = _exact_pos(a.x, a.y)
        (tx, ty), tp = _exact_pos(a.tx, a.ty)
        hd, td = (int(v) for v in _directions([a.d, a.td], [0.0, 0.0])[0])
        out.append(Arc(a.c, a.beat, th, hx, hy, hd, a.tail_beat, tt, tx, ty, td, a.mid_anchor, hp, tp))
    return out


def _chains(raw: RawDifficulty, timer: BeatTimer) -> list[Chain]:
    """Chains in file order, both ends converted to song time (s)."""
    head_t = timer.seconds([ch.beat for ch in raw.chains]).tolist()
    tail_t = timer.seconds([ch.tail_beat for ch in raw.chains]).tolist()
    out = []
    for ch, th, tt in zip(raw.chains, head_t, tail_t):
        (hx, hy), hp = _exact_pos(ch.x, ch.y)
        (tx, ty), tp = _exact_pos(ch.tx, ch.ty)
        hd = int(_directions([ch.d], [0.0])[0][0])
        out.append(Chain(ch.c, ch.beat, th, hx, hy, hd, ch.tail_beat, tt, tx, ty, ch.slices, ch.squish, hp, tp))
    return out


def count_out_of_grid(raw: RawDifficulty) -> int:
    """Objects as written (colour notes, bombs, walls, arcs, chains) not on the 4x3 grid: a note or bomb
    off the 12 cells, an arc or chain with an end off them, a wall leaving lanes 0-3 or layers 0-2
    (``grid.off_grid_walls``)."""

    def cells_off(xs: list[int], ys: list[int]) -> np.ndarray:
        c = _grid_cells(xs, ys)
        return grid.off_grid_cells(c.lane_pos, c.layer_pos)

    n = int(cells_off([o.x for o in raw.notes], [o.y for o in raw.notes]).sum())
    n += int(cells_off([o.x for o in raw.bombs], [o.y for o in raw.bombs]).sum())
    for objs in (raw.arcs, raw.chains):
        n += int((cells_off([o.x for o in objs], [o.y for o in objs]) | cells_off([o.tx for o in objs], [o.ty for o in objs])).sum())
    w = raw.walls
    c = _grid_cells([o.x for o in w], [o.y for o in w])
    n += int(grid.off_grid_walls(c.lane_pos, c.layer_pos, grid.wall_width([o.w for o in w]), grid.wall_height([o.h for o in w])).sum())
    return n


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
    jump, jump_warnings = _jump_params(timer, njs, njs_offset, difficulty, source, raw)
    ends = _match_ends(raw)
    warn += jump_warnings + ends.warnings(source)
    n_off = count_out_of_grid(raw)
    if n_off:
        warn.append(f"{source}: {n_off} objects sit off the 4x3 grid (kept at their real positions)")
    arcs = _arcs(raw, timer)
    chains = _chains(raw, timer)
    # Links are expanded in file order, so links of different chains at one time keep that order.
    notes = _sorted_notes([_colour_note_rows(raw, timer, ends), _chain_link_rows(chains, ends.arc_heads)], jump, source)
    bombs = _bombs(raw, timer, jump, source)
    walls = _walls(raw, timer, jump, source)
    _check_times(source, "arc and chain", np.array([t for o in [*arcs, *chains] for t in (o.head_time_s, o.tail_time_s)]))
    arcs.sort(key=lambda a: a.head_time_s)
    chains.sort(key=lambda c: c.head_time_s)
    jp = jump.params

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
        n_out_of_grid=n_off,
        njs_events=list(jump.events),
    )

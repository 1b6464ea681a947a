"""Beats-level objects -> the normalised :class:`Difficulty` (seconds, scoring types, chain links).

* Grid checks: lanes 0-3, layers 0-2, colours 0/1, cut directions 0-8; Mapping Extensions values
  (>= 1000) are named as such. Walls: left lane 0-3, bottom layer 0-2, width 0-4, height 0-5.
* Arcs and chains set the scoring type of the colour note at each end, matched on beat (within
  ``MATCH_BEATS``), lane, layer and colour (beatsaber.md s7, map-formats.md s10).
* Chains add ``slices - 1`` link rows (kind CHAIN_LINK) at times ``lerp(t_head, t_tail, i/(slices-1))``
  (interpolated in seconds, as the game does). Like the game's conversion into
  ``NoteData.CreateBurstSliderNoteData`` (decompiled ``BeatmapDataLoader``), the last link carries
  the tail's lane and layer, the others the head's, all with cut direction 8 (any): that is what
  their BSOR note ids encode. The links' drawn positions along the head->tail path follow from
  the :class:`Chain` kept in ``Difficulty.chains``.
"""

from __future__ import annotations

import bisect

import numpy as np

from robosaber.errors import InputError
from robosaber.formats.maps.raw import RawDifficulty
from robosaber.game.jump import jump_params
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


def _check_range(source: str, what: str, beats: list[float], values: list[int], field: str, lo: int, hi: int) -> None:
    for k, v in enumerate(values):
        if not lo <= v <= hi:
            extra = " (a Mapping Extensions value, out of scope)" if abs(v) >= 1000 else ""
            raise InputError(source, f"{what} {k} at beat {beats[k]:g} has {field} {v}, outside {lo}-{hi}{extra}")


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


def _validate(raw: RawDifficulty, source: str) -> list[str]:
    warnings: list[str] = []
    _check_beats(source, raw)
    n = raw.notes
    nb = [o.beat for o in n]
    _check_range(source, "note", nb, [o.x for o in n], "lane", 0, 3)
    _check_range(source, "note", nb, [o.y for o in n], "layer", 0, 2)
    _check_range(source, "note", nb, [o.c for o in n], "colour", 0, 1)
    _check_range(source, "note", nb, [o.d for o in n], "cut direction", 0, 8)
    bb = [o.beat for o in raw.bombs]
    _check_range(source, "bomb", bb, [o.x for o in raw.bombs], "lane", 0, 3)
    _check_range(source, "bomb", bb, [o.y for o in raw.bombs], "layer", 0, 2)
    w = raw.walls
    wb = [o.beat for o in w]
    _check_range(source, "wall", wb, [o.x for o in w], "lane", 0, 3)
    _check_range(source, "wall", wb, [o.y for o in w], "layer", 0, 2)
    _check_range(source, "wall", wb, [o.w for o in w], "width", 0, 4)
    _check_range(source, "wall", wb, [o.h for o in w], "height", 0, 5)
    empty = sum(1 for o in w if o.w == 0 or o.h == 0 or o.duration <= 0)
    if empty:
        warnings.append(f"{source}: {empty} walls have zero width, zero height or non-positive duration (no volume)")
    wide = sum(1 for o in w if o.x + o.w > 4)
    if wide:
        warnings.append(f"{source}: {wide} walls extend right of lane 3")
    for what, objs in (("arc", raw.arcs), ("chain", raw.chains)):
        ab = [o.beat for o in objs]
        _check_range(source, what, ab, [o.c for o in objs], "colour", 0, 1)
        _check_range(source, what, ab, [o.x for o in objs], "head lane", 0, 3)
        _check_range(source, what, ab, [o.y for o in objs], "head layer", 0, 2)
        _check_range(source, what, ab, [o.d for o in objs], "head cut direction", 0, 8)
        _check_range(source, what, ab, [o.tx for o in objs], "tail lane", 0, 3)
        _check_range(source, what, ab, [o.ty for o in objs], "tail layer", 0, 2)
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
    jp = jump_params(timer.info_bpm, njs, njs_offset, difficulty, "game")
    if jp.njs_fallback_used:
        warn.append(f"{source}: NJS {njs} is missing or not positive; game fallback {jp.njs:g} used")

    index = _NoteIndex(raw)
    n = len(raw.notes)
    chain_head = np.zeros(n, dtype=bool)
    arc_head = np.zeros(n, dtype=bool)
    arc_tail = np.zeros(n, dtype=bool)
    chain_tails = {(ch.tx, ch.ty, ch.c): [] for ch in raw.chains}
    for ch in raw.chains:
        chain_tails[(ch.tx, ch.ty, ch.c)].append(ch.tail_beat)
    unmatched = 0
    for a in raw.arcs:
        h = index.find(a.x, a.y, a.c, a.beat)
        t = index.find(a.tx, a.ty, a.c, a.tail_beat)
        if h >= 0:
            arc_head[h] = True
        elif not any(abs(b - a.beat) <= MATCH_BEATS for b in chain_tails.get((a.x, a.y, a.c), [])):
            unmatched += 1  # an arc may also start on a chain's last link (ChainLinkArcHead)
        if t >= 0:
            arc_tail[t] = True
        else:
            unmatched += 1
    arc_heads = {(a.x, a.y, a.c): [] for a in raw.arcs}
    for a in raw.arcs:
        arc_heads[(a.x, a.y, a.c)].append(a.beat)
    headless = 0
    for ch in raw.chains:
        h = index.find(ch.x, ch.y, ch.c, ch.beat)
        if h >= 0:
            chain_head[h] = True
        else:
            headless += 1
    if unmatched:
        warn.append(f"{source}: {unmatched} arc ends match no colour note")
    if headless:
        warn.append(f"{source}: {headless} chains have no colour note at their head")

    # Colour notes, then chain links; one stable sort by time at the end.
    beats = [o.beat for o in raw.notes]
    lanes = [o.x for o in raw.notes]
    layers = [o.y for o in raw.notes]
    colours = [o.c for o in raw.notes]
    dirs = [o.d for o in raw.notes]
    angles = [o.a for o in raw.notes]
    stypes = [int(_note_scoring_type(chain_head[i], arc_head[i], arc_tail[i])) for i in range(n)]
    kinds = [int(NoteKind.NOTE)] * n
    link_times: list[float] = []

    chains: list[Chain] = []
    ch_head_t = timer.seconds([ch.beat for ch in raw.chains]).tolist()
    ch_tail_t = timer.seconds([ch.tail_beat for ch in raw.chains]).tolist()
    for ch, t_head, t_tail in zip(raw.chains, ch_head_t, ch_tail_t):
        chains.append(
            Chain(ch.c, ch.beat, t_head, ch.x, ch.y, ch.d, ch.tail_beat, t_tail, ch.tx, ch.ty, ch.slices, ch.squish)
        )
        for i in range(1, ch.slices):
            u = i / (ch.slices - 1)
            beat = ch.beat + (ch.tail_beat - ch.beat) * u
            last_on_arc = i == ch.slices - 1 and any(
                abs(b - ch.tail_beat) <= MATCH_BEATS for b in arc_heads.get((ch.tx, ch.ty, ch.c), [])
            )
            beats.append(beat)
            # As the game's BurstSlider conversion does: the last link sits at the tail, the others
            # carry the head's lane and layer (their drawn positions come from the Chain).
            lanes.append(ch.tx if i == ch.slices - 1 else ch.x)
            layers.append(ch.ty if i == ch.slices - 1 else ch.y)
            colours.append(ch.c)
            dirs.append(ANY_DIRECTION)
            angles.append(0.0)
            stypes.append(int(ScoringType.CHAIN_LINK_ARC_HEAD if last_on_arc else ScoringType.CHAIN_LINK))
            kinds.append(int(NoteKind.CHAIN_LINK))
            # The game interpolates link times in seconds between the converted head and tail.
            link_times.append(t_head + (t_tail - t_head) * u)

    beat_a = np.asarray(beats, dtype=np.float64)
    time_a = np.concatenate([timer.seconds(beat_a[:n]), np.asarray(link_times, dtype=np.float64)])
    _check_times(source, "note", time_a)
    order = np.argsort(time_a, kind="stable")
    lane_a = np.asarray(lanes, dtype=np.int32)[order]
    layer_a = np.asarray(layers, dtype=np.int32)[order]
    col_a = np.asarray(colours, dtype=np.int32)[order]
    dir_a = np.asarray(dirs, dtype=np.int32)[order]
    st_a = np.asarray(stypes, dtype=np.int32)[order]
    ids = np.array(
        [note_id(int(s), int(x), int(y), int(c), int(d)) for s, x, y, c, d in zip(st_a, lane_a, layer_a, col_a, dir_a)],
        dtype=np.int64,
    )
    notes = Notes(
        time_s=time_a[order],
        beat=beat_a[order],
        lane=lane_a,
        layer=layer_a,
        colour=col_a,
        direction=dir_a,
        angle=np.asarray(angles, dtype=np.float64)[order],
        scoring_type=st_a,
        kind=np.asarray(kinds, dtype=np.int32)[order],
        note_id=ids,
    )

    bb = np.array([o.beat for o in raw.bombs], dtype=np.float64)
    bt = timer.seconds(bb)
    _check_times(source, "bomb", bt)
    bo = np.argsort(bt, kind="stable")
    bombs = Bombs(
        time_s=bt[bo],
        beat=bb[bo],
        lane=np.array([o.x for o in raw.bombs], dtype=np.int32)[bo],
        layer=np.array([o.y for o in raw.bombs], dtype=np.int32)[bo],
    )

    wb = np.array([o.beat for o in raw.walls], dtype=np.float64)
    wd = np.array([o.duration for o in raw.walls], dtype=np.float64)
    wt = timer.seconds(wb)
    _check_times(source, "wall", np.concatenate([wt, timer.seconds(wb + wd)]))
    wo = np.argsort(wt, kind="stable")
    walls = Walls(
        time_s=wt[wo],
        beat=wb[wo],
        duration_s=timer.durations(wb, wd)[wo],
        duration_beats=wd[wo],
        lane=np.array([o.x for o in raw.walls], dtype=np.int32)[wo],
        layer=np.array([o.y for o in raw.walls], dtype=np.int32)[wo],
        width=np.array([o.w for o in raw.walls], dtype=np.int32)[wo],
        height=np.array([o.h for o in raw.walls], dtype=np.int32)[wo],
    )

    arc_head_t = timer.seconds([a.beat for a in raw.arcs]).tolist()
    arc_tail_t = timer.seconds([a.tail_beat for a in raw.arcs]).tolist()
    arcs = [
        Arc(a.c, a.beat, th, a.x, a.y, a.d, a.tail_beat, tt, a.tx, a.ty, a.td, a.mid_anchor)
        for a, th, tt in zip(raw.arcs, arc_head_t, arc_tail_t)
    ]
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

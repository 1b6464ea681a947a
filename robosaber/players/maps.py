"""Small hand-built difficulties for checks, tests and benchmarks (no files involved).

Times in seconds (beats at ``bpm``), lanes 0-3, layers 0-2, cut-direction codes 0-8.
"""

from __future__ import annotations

from typing import Iterable, Sequence

import numpy as np

from robosaber.game.objects import DIFFICULTY_RANKS, Bombs, Difficulty, NoteKind, Notes, ScoringType, Walls, note_id


def difficulty_from_rows(
    notes: Iterable[Sequence[float]] = (),
    *,
    bombs: Iterable[Sequence[float]] = (),
    walls: Iterable[Sequence[float]] = (),
    njs: float = 16.0,
    bpm: float = 120.0,
    name: str = "Expert",
    characteristic: str = "Standard",
) -> Difficulty:
    """A :class:`Difficulty` from rows.

    * notes: ``(time_s, lane, layer, colour, direction)`` or with a 6th ``kind`` (0 note, 1 chain link);
    * bombs: ``(time_s, lane, layer)``;
    * walls: ``(time_s, duration_s, lane, layer, width, height)``.
    """
    nr = sorted((tuple(r) for r in notes), key=lambda r: r[0])
    br = sorted((tuple(r) for r in bombs), key=lambda r: r[0])
    wr = sorted((tuple(r) for r in walls), key=lambda r: r[0])
    spb = 60.0 / bpm
    t = np.array([r[0] for r in nr], dtype=np.float64)
    kind = np.array([int(r[5]) if len(r) > 5 else 0 for r in nr], dtype=np.int32)
    st = np.where(kind == NoteKind.CHAIN_LINK, ScoringType.CHAIN_LINK, ScoringType.NORMAL).astype(np.int32)
    lane = np.array([int(r[1]) for r in nr], dtype=np.int32)
    layer = np.array([int(r[2]) for r in nr], dtype=np.int32)
    colour = np.array([int(r[3]) for r in nr], dtype=np.int32)
    direction = np.array([int(r[4]) for r in nr], dtype=np.int32)
    ids = np.array([note_id(int(s), int(a), int(b), int(c), int(d)) for s, a, b, c, d in zip(st, lane, layer, colour, direction)], dtype=np.int64)
    n = Notes(
        time_s=t,
        beat=t / spb,
        lane=lane,
        layer=layer,
        colour=colour,
        direction=direction,
        angle=np.zeros(len(nr)),
        scoring_type=st,
        kind=kind,
        note_id=ids,
    )
    bt = np.array([r[0] for r in br], dtype=np.float64)
    b = Bombs(time_s=bt, beat=bt / spb, lane=np.array([int(r[1]) for r in br], dtype=np.int32), layer=np.array([int(r[2]) for r in br], dtype=np.int32))
    wt = np.array([r[0] for r in wr], dtype=np.float64)
    wd = np.array([r[1] for r in wr], dtype=np.float64)
    w = Walls(
        time_s=wt,
        beat=wt / spb,
        duration_s=wd,
        duration_beats=wd / spb,
        lane=np.array([int(r[2]) for r in wr], dtype=np.int32),
        layer=np.array([int(r[3]) for r in wr], dtype=np.int32),
        width=np.array([int(r[4]) for r in wr], dtype=np.int32),
        height=np.array([int(r[5]) for r in wr], dtype=np.int32),
    )
    return Difficulty(
        characteristic=characteristic,
        difficulty=name,
        rank=DIFFICULTY_RANKS.get(name, 7),
        filename=f"{name}{characteristic}.dat",
        version="3.3.0",
        njs=njs,
        njs_offset=0.0,
        bpm=bpm,
        notes=n,
        bombs=b,
        walls=w,
    )


def alternating_map(nps: float, duration_s: float, seed: int, *, njs: float = 16.0, start_s: float = 2.0) -> Difficulty:
    """Notes alternating hands at ``nps`` notes per second; each hand alternates down and up cuts.

    Lanes: the left hand in lanes 0-1, the right in 2-3; layers follow the cut (down cuts from the
    middle or top, up cuts from the bottom or middle); one note in ten is a dot (cut with the flow).
    """
    rng = np.random.default_rng(seed)
    n = max(int(round(nps * duration_s)), 1)
    rows = []
    down = [True, True]
    for i in range(n):
        c = i % 2
        t = start_s + i / nps
        lane = int(rng.integers(0, 2)) + (2 if c == 1 else 0)
        d = 1 if down[c] else 0
        layer = int(rng.integers(1, 3)) if down[c] else int(rng.integers(0, 2))
        if rng.random() < 0.1:
            d = 8
        rows.append((t, lane, layer, c, d))
        down[c] = not down[c]
    return difficulty_from_rows(rows, njs=njs)

"""Left-handed mirroring of a difficulty (docs/map-formats.md section 11).

The game mirrors the map for a left-handed player, and such a replay lives in the mirrored world, so
a replay with ``leftHanded`` is compared against ``mirror_difficulty(d)``. Rules: lane ``3 - x``,
colour ``1 - c``, cut direction left<->right (2<->3, 4<->5, 6<->7), angle offset ``-a``, wall lane
``4 - x - w`` (keeps a wide wall inside the grid), arcs and chains mirrored end by end with the
colour swapped and arc mid-anchor 1<->2. Times, beats, scoring types and the characteristic stay;
note ids are recomputed from the mirrored fields. Exact positions of objects off the grid
(``lane_pos``, ``width_lanes``, arc and chain ``head_pos`` / ``tail_pos``) mirror by the same rules.
"""

from __future__ import annotations

import copy
from dataclasses import replace

import numpy as np

from robosaber.game.objects import Arc, Bombs, Chain, Difficulty, Notes, Walls, note_id

#: Cut direction -> mirrored cut direction (0 up, 1 down and 8 any are symmetric).
MIRROR_DIRECTION = np.array([0, 1, 3, 2, 5, 4, 7, 6, 8], dtype=np.int32)
MIRROR_MID_ANCHOR = (0, 2, 1)
LANES = 4


def mirror_lane(lane: np.ndarray | int) -> np.ndarray | int:
    return (LANES - 1) - lane


def mirror_direction(d: np.ndarray | int) -> np.ndarray | int:
    return MIRROR_DIRECTION[d]


def _mirror_pos(pos: tuple[float, float] | None) -> tuple[float, float] | None:
    return None if pos is None else (LANES - 1 - pos[0], pos[1])


def mirror_notes(n: Notes) -> Notes:
    lane = (LANES - 1 - n.lane).astype(np.int32)
    colour = (1 - n.colour).astype(np.int32)
    direction = MIRROR_DIRECTION[n.direction]
    ids = np.array(
        [note_id(int(s), int(x), int(y), int(c), int(d)) for s, x, y, c, d in zip(n.scoring_type, lane, n.layer, colour, direction)],
        dtype=np.int64,
    )
    lane_pos = (LANES - 1 - n.lane_pos) if len(n.lane_pos) else n.lane_pos
    return replace(n, lane=lane, colour=colour, direction=direction, angle=-n.angle, note_id=ids, lane_pos=lane_pos)


def mirror_bombs(b: Bombs) -> Bombs:
    lane_pos = (LANES - 1 - b.lane_pos) if len(b.lane_pos) else b.lane_pos
    return replace(b, lane=(LANES - 1 - b.lane).astype(np.int32), lane_pos=lane_pos)


def mirror_walls(w: Walls) -> Walls:
    lane_pos = w.lane_pos
    if len(w.lane_pos):
        lane_pos = LANES - w.lane_pos - (w.width_lanes if len(w.width_lanes) == len(w) else w.width)
    return replace(w, lane=(LANES - w.lane - w.width).astype(np.int32), lane_pos=lane_pos)


def mirror_arc(a: Arc) -> Arc:
    return replace(
        a,
        colour=1 - a.colour,
        head_lane=LANES - 1 - a.head_lane,
        head_direction=int(MIRROR_DIRECTION[a.head_direction]),
        tail_lane=LANES - 1 - a.tail_lane,
        tail_direction=int(MIRROR_DIRECTION[a.tail_direction]),
        mid_anchor=MIRROR_MID_ANCHOR[a.mid_anchor] if 0 <= a.mid_anchor <= 2 else a.mid_anchor,
        head_pos=_mirror_pos(a.head_pos),
        tail_pos=_mirror_pos(a.tail_pos),
    )


def mirror_chain(c: Chain) -> Chain:
    return replace(
        c,
        colour=1 - c.colour,
        head_lane=LANES - 1 - c.head_lane,
        head_direction=int(MIRROR_DIRECTION[c.head_direction]),
        tail_lane=LANES - 1 - c.tail_lane,
        head_pos=_mirror_pos(c.head_pos),
        tail_pos=_mirror_pos(c.tail_pos),
    )


def mirror_difficulty(d: Difficulty) -> Difficulty:
    """A new, left-handed-mirrored copy of ``d`` (no array is shared with ``d``)."""
    d = copy.deepcopy(d)
    return replace(
        d,
        notes=mirror_notes(d.notes),
        bombs=mirror_bombs(d.bombs),
        walls=mirror_walls(d.walls),
        arcs=[mirror_arc(a) for a in d.arcs],
        chains=[mirror_chain(c) for c in d.chains],
    )

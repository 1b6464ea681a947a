"""Reading the map: a scripted player's perception and planning limit, as a single-server queue.

Generative model (song seconds). Every object of a difficulty must be *read* (seen, recognised and
planned) before the player can act on it:

* object ``i`` (colour note, bomb or wall, in time order) arrives at its hit time ``t_i`` and can be
  read from ``v_i = t_i - lookahead_s`` on (the player's planning horizon: a shorter lookahead leaves
  less time to read ahead);
* reading takes ``w_i * read_time_s * (1 + fatigue_per_min * t_i / 60)`` seconds, one object at a
  time in time order (a queue with one server), with weight ``w_i``: 1 for a note, ``JUMP_WEIGHT``
  for a note that lands more than ``JUMP_CELLS`` grid cells from its saber's previous note (a jump),
  ``CROSS_WEIGHT`` for a note in the other hand's half (a crossover), ``BOMB_WEIGHT`` per bomb and
  ``WALL_WEIGHT`` per wall formation (walls starting within ``WALL_GROUP_S`` of the formation's end
  -- a corridor, or a row of short "ceiling" walls one per beat -- are read as one obstacle), and ``STACK_WEIGHT`` for a note within ``STACK_DT_S`` of the note before
  it (both notes of a jump or a stack are read as one pattern); chain links cost nothing and are
  never misread (the head's cut sweeps them); stamina (``fatigue_per_min``) slows reading over the song;
* the object must be read ``reaction_s`` before ``t_i`` (the motor reaction time). Reading finishes
  at ``f_i = max(v_i, f_{i-1}) + cost_i``; the note is *late* by ``max(0, f_i - (t_i - reaction_s))``;
* a note later than ``late_limit_s`` is *dropped*: the player lets it pass (a miss) and spends no
  reading time on it, so the queue recovers; a note less late is swung at late by that much (a worse
  cut, often a bad cut or a miss when the note has already passed the saber).

Dense sections (streams, jumps, bombs and walls close together) fill the queue, so weaker readers
(long ``read_time_s``, long ``reaction_s``) and short lookaheads lose the most there, while sparse
maps cost nobody anything: a map x skill interaction through the map's own content.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from robosaber.game.objects import Difficulty, NoteKind

STACK_DT_S = 0.02
STACK_WEIGHT = 0.5
JUMP_CELLS = 2.0
JUMP_WEIGHT = 1.5
CROSS_WEIGHT = 1.5
BOMB_WEIGHT = 0.5
WALL_WEIGHT = 1.0
WALL_GROUP_S = 0.5


@dataclass(frozen=True)
class Reading:
    """Per colour note of the difficulty (its ``notes`` order): lateness (s, >= 0) and dropped."""

    late_s: np.ndarray
    dropped: np.ndarray

    @property
    def n_dropped(self) -> int:
        return int(self.dropped.sum())


def note_weights(difficulty: Difficulty) -> np.ndarray:
    """Reading weight of every colour note (jumps and crossovers cost more; see the module doc)."""
    n = difficulty.notes
    w = np.ones(len(n))
    if not len(n):
        return w
    lane, layer, colour = np.asarray(n.lane, float), np.asarray(n.layer, float), np.asarray(n.colour)
    for c in (0, 1):
        idx = np.flatnonzero(colour == c)
        if idx.size > 1:
            dist = np.hypot(np.diff(lane[idx]), np.diff(layer[idx]))
            w[idx[1:][dist > JUMP_CELLS]] = JUMP_WEIGHT
    cross = ((colour == 0) & (lane >= 2)) | ((colour == 1) & (lane <= 1))
    w[cross] = np.maximum(w[cross], CROSS_WEIGHT)
    t = np.asarray(n.time_s, float)
    order = np.argsort(t, kind="stable")
    stacked = np.zeros(len(n), dtype=bool)
    stacked[order[1:]] = np.diff(t[order]) < STACK_DT_S
    w[stacked] *= STACK_WEIGHT
    w[np.asarray(n.kind) == NoteKind.CHAIN_LINK] = 0.0  # swept by the chain head's cut
    return w


def wall_weights(difficulty: Difficulty) -> np.ndarray:
    """Reading weight of every wall: ``WALL_WEIGHT`` for the first wall of a formation, 0 for walls
    that start within ``WALL_GROUP_S`` of the formation's end so far (real maps place hundreds of
    short walls in rows; a player reads the row, not each wall)."""
    walls = difficulty.walls
    w = np.zeros(len(walls))
    if not len(walls):
        return w
    start = np.asarray(walls.time_s, float)
    end = start + np.maximum(np.asarray(walls.duration_s, float), 0.0)
    formation_end = -np.inf
    for i in np.argsort(start, kind="stable").tolist():
        if start[i] > formation_end + WALL_GROUP_S:
            w[i] = WALL_WEIGHT
            formation_end = end[i]
        else:
            formation_end = max(formation_end, end[i])
    return w


def read_map(difficulty: Difficulty, *, lookahead_s: float, read_time_s: float, reaction_s: float,
             late_limit_s: float, fatigue_per_min: float = 0.0) -> Reading:
    """Run the reading queue over ``difficulty`` (see the module docstring for the model)."""
    notes = difficulty.notes
    n_notes = len(notes)
    t = [np.asarray(notes.time_s, float), np.asarray(difficulty.bombs.time_s, float), np.asarray(difficulty.walls.time_s, float)]
    w = [note_weights(difficulty), np.full(len(t[1]), BOMB_WEIGHT), wall_weights(difficulty)]
    times, weights = np.concatenate(t), np.concatenate(w)
    is_note = np.arange(len(times)) < n_notes
    order = np.argsort(times, kind="stable")
    late = np.zeros(n_notes)
    dropped = np.zeros(n_notes, dtype=bool)
    if read_time_s <= 0 or not len(times):
        return Reading(late, dropped)
    finish = -np.inf
    for i in order.tolist():
        ti = times[i]
        cost = weights[i] * read_time_s * (1.0 + fatigue_per_min * max(ti, 0.0) / 60.0)
        done = max(ti - lookahead_s, finish) + cost
        lateness = done - (ti - reaction_s)
        if is_note[i] and lateness > late_limit_s and weights[i] > 0:
            dropped[i] = True  # let it pass: no reading time spent
            continue
        finish = done
        if is_note[i]:
            late[i] = max(0.0, lateness)
    return Reading(late, dropped)

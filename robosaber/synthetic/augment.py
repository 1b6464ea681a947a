"""Map augmentations for training data and stress tests: crouch walls added to a real difficulty.

Why: real Expert+ maps often have crouch (top) walls, full-width walls the player ducks under, and
none of the maps the physics tracker was trained and measured on has one. A scripted player ducks
about 0.5 m under them (the wall's bottom is at 1.15 m), which the tracker had never seen (the
physics agent's score on Naughty Little Demon Expert+ with three crouch walls added: 0.74-0.80
against the kinematic 0.93, 3-4 resets, none without the walls; models/tracker/MODEL_CARD.md). Adding them to maps that exist keeps
the notes and their timing real while giving the tracker ducks to learn and to be measured on.

Units as in :mod:`robosaber.game.objects`: seconds of song time, beats as written, lanes and layers.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from robosaber.errors import InputError
from robosaber.game.objects import Difficulty, Walls, object_njs

#: The crouch wall of the map formats (docs/map-formats.md): full width, from layer 2 up, 3 layers high.
CROUCH_LANE, CROUCH_LAYER, CROUCH_WIDTH, CROUCH_HEIGHT = 0, 2, 4, 3


def _beats_at(diff: Difficulty, times_s: np.ndarray) -> np.ndarray:
    """Beats at song times ``times_s``, interpolated between the difficulty's own notes (which
    carry both), so BPM changes are followed; a map without notes uses its base BPM."""
    t, b = diff.notes.time_s, diff.notes.beat
    if len(t) >= 2 and np.ptp(t) > 0:
        slope = (b[-1] - b[0]) / (t[-1] - t[0])
        inside = np.interp(times_s, t, b)
        # outside the notes' span: extend at the mean pace
        return np.where(times_s < t[0], b[0] + (times_s - t[0]) * slope,
                        np.where(times_s > t[-1], b[-1] + (times_s - t[-1]) * slope, inside))
    return times_s * diff.bpm / 60.0


def with_crouch_walls(diff: Difficulty, every_s: float, duration_s: float = 1.0,
                      first_s: float | None = None) -> Difficulty:
    """A copy of ``diff`` with a crouch wall of ``duration_s`` seconds every ``every_s`` seconds,
    from ``first_s`` (default ``every_s``) to the last note. The difficulty's own walls are kept;
    every other object is unchanged."""
    if not (every_s > 0 and duration_s > 0):
        raise InputError("with_crouch_walls", f"need every_s > 0 and duration_s > 0, got {every_s}, {duration_s}")
    if duration_s >= every_s:
        raise InputError("with_crouch_walls", f"walls of {duration_s} s every {every_s} s would overlap")
    end = float(diff.notes.time_s.max()) if len(diff.notes) else 0.0
    start = every_s if first_s is None else float(first_s)
    times = np.arange(start, end - duration_s, every_s)
    if len(times) == 0:
        return dataclasses.replace(diff)
    w = diff.walls
    n = len(times)
    beats = _beats_at(diff, times)
    beat_ends = _beats_at(diff, times + duration_s)
    full = {"lane": CROUCH_LANE, "layer": CROUCH_LAYER, "width": CROUCH_WIDTH, "height": CROUCH_HEIGHT}
    add = {"time_s": times, "beat": beats, "duration_s": np.full(n, float(duration_s)),
           "duration_beats": beat_ends - beats, "njs": np.full(n, float(diff.njs))}
    cols: dict[str, np.ndarray] = {}
    for f in dataclasses.fields(Walls):
        old = getattr(w, f.name)
        if f.name in full:
            new = np.full(n, full[f.name], dtype=old.dtype)
        elif f.name in ("lane_pos", "layer_pos", "width_lanes", "height_layers"):
            key = {"lane_pos": "lane", "layer_pos": "layer", "width_lanes": "width", "height_layers": "height"}[f.name]
            new = np.full(n, float(full[key]))
            if len(old) != len(w):  # an empty exact column means "the whole-cell values": fill it
                old = getattr(w, key).astype(np.float64)
        elif f.name == "njs":
            new, old = add["njs"], object_njs(w, diff.njs)
        else:
            new = add[f.name].astype(old.dtype)
        cols[f.name] = np.concatenate([old, new])
    order = np.argsort(cols["time_s"], kind="stable")
    walls = Walls(**{k: v[order] for k, v in cols.items()})
    return dataclasses.replace(diff, walls=walls)

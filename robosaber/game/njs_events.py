"""Note jump speed that changes through the song: map v4.1 ``njsEvents`` (docs/beatsaber.md section 4).

Each event ``njsEvents[k] = {b, i}`` points at ``njsEventData[i] = {p, e, d}``: ``d`` is an NJS
change in m/s **relative** to the Info NJS, ``e`` the easing (``robosaber.game.easing`` codes) of
the transition *into* this event from the one before it, and ``p`` ("extend", 1) marks an event that
holds the previous non-extend event's value instead of bringing one of its own. The rule, as the
open replay viewer AllPoland/ArcViewer (``JumpManager.UpdateNjs``) rebuilds the game's
``VariableMovementDataProvider``:

* at song time ``t`` take the last event at or before ``t`` (none: offset 0, time 0 s); its offset
  is its ``d``, or for an extend event the ``d`` of the last non-extend event before it (0 if none);
* if the next event exists and is not an extend event, ease from that offset to the next event's
  ``d`` over the time between the two (the next event's easing);
* NJS = ``max(info_njs + offset, 0.01)``.

The half-jump duration follows the NJS so that a slower note keeps the jump **distance** and a
faster one keeps the reaction **time** (:func:`half_jump_s`).

The game changes the NJS of every note in flight on every frame. Robo-Saber gives each object the
NJS at its own time (the speed it has where it is cut or passes the player), a close match for
the part of the approach that decides cuts; the per-frame change over a whole jump is not
modelled.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from robosaber.game.easing import ease

#: The game's floor under an NJS lowered by events (m/s).
MIN_NJS = 0.01
#: Half-jump duration (s) used when an event brings the NJS to (almost) zero.
MAX_HALF_JUMP_S = 1000.0


@dataclass(frozen=True, slots=True)
class NjsEvent:
    """One v4.1 NJS event: its beat, NJS change relative to Info (m/s), extend flag and easing code."""

    beat: float
    delta: float
    extend: bool = False
    easing: int = 0


def njs_offsets(events: Sequence[NjsEvent], event_times_s: np.ndarray, times_s: np.ndarray) -> np.ndarray:
    """The NJS change (m/s, relative to Info) at song times ``times_s``.

    ``events`` are sorted by beat (stable) and ``event_times_s`` are their song times (s).
    """
    t = np.asarray(times_s, dtype=np.float64)
    if not len(events):
        return np.zeros_like(t)
    et = np.asarray(event_times_s, dtype=np.float64)
    delta = np.array([e.delta for e in events], dtype=np.float64)
    extend = np.array([e.extend for e in events], dtype=bool)
    # the offset each event holds: its own, or the last non-extend event's before it
    held = np.zeros(len(events))
    last = 0.0
    for k in range(len(events)):
        if not extend[k]:
            last = delta[k]
        held[k] = last
    idx = np.searchsorted(et, t, side="right") - 1  # last event at or before t (-1: none)
    cur_off = np.where(idx >= 0, held[np.clip(idx, 0, None)], 0.0)
    cur_t = np.where(idx >= 0, et[np.clip(idx, 0, None)], 0.0)
    nxt = idx + 1
    has_next = nxt < len(events)
    nxt_c = np.clip(nxt, 0, len(events) - 1)
    blend = has_next & ~extend[nxt_c]
    out = cur_off.copy()
    for k in np.unique(nxt_c[blend]):
        sel = blend & (nxt_c == k)
        span = et[k] - cur_t[sel]
        frac = np.where(span > 0, (t[sel] - cur_t[sel]) / np.where(span > 0, span, 1.0), 1.0)
        w = ease(frac, events[k].easing)
        out[sel] = cur_off[sel] + (delta[k] - cur_off[sel]) * w
    return out


def njs_at(base_njs: float, events: Sequence[NjsEvent], event_times_s: np.ndarray, times_s: np.ndarray) -> np.ndarray:
    """NJS (m/s) at song times ``times_s``: Info NJS plus the events' change, at least :data:`MIN_NJS`."""
    return np.maximum(base_njs + njs_offsets(events, event_times_s, times_s), MIN_NJS)


def half_jump_s(base_half_jump_s: float, base_njs: float, njs: np.ndarray) -> np.ndarray:
    """Half-jump duration (s) at NJS ``njs``: the base duration while the NJS is at or above the base
    (reaction time kept), scaled by ``base / njs`` below it (jump distance kept)."""
    njs = np.asarray(njs, dtype=np.float64)
    ratio = np.minimum(njs / base_njs, 1.0) if base_njs > 0 else np.ones_like(njs)
    with np.errstate(divide="ignore"):
        rt = np.where(ratio > 1e-9, base_half_jump_s / np.where(ratio > 1e-9, ratio, 1.0), MAX_HALF_JUMP_S)
    return np.minimum(rt, MAX_HALF_JUMP_S)

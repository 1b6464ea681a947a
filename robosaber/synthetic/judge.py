"""Turn a simulated play (3p motion + TorchSaber ``game`` result) into a judged :class:`Recording`.

The recording carries what the real game would have written: one note event per colour note and
chain link (good cut, bad cut or miss) with the simulated cut details the score depends on (swing
ratings, distance of the cut to the note centre, OK flags, saber), bomb-hit events, head-in-wall
events, and the stored score computed from those events with the game's multiplier rule, so the
stored score is reproducible from the events exactly as for a real recording.

Frames are written in the Unity frame (via ``robosaber.motion.convert.motion_to_frames``). A wall
hit is timed at the wall's scheduled time (when it reaches the player), an approximation of the
moment the head entered it; misses are timed 0.2 s after the note's time, when it has passed.
"""

from __future__ import annotations

import numpy as np

from robosaber.game.objects import DIFFICULTY_RANKS, Difficulty
from robosaber.game.recording import EVENT_BAD, EVENT_BOMB, EVENT_GOOD, EVENT_MISS, NoteEvents, Recording, WallHits
from robosaber.game.replay_score import recompute_score
from robosaber.motion.convert import motion_to_frames
from robosaber.motion.types import Motion3p

MISS_DELAY_S = 0.2


def _bomb_ids(difficulty: Difficulty) -> np.ndarray:
    """BSOR bomb ids in the colour-digit-3 form (NoScore, lane, layer, colour 3, direction 9)."""
    b = difficulty.bombs
    return (2 * 10000 + b.lane.astype(np.int64) * 1000 + b.layer.astype(np.int64) * 100 + 39).astype(np.int32)


def _wall_ids(difficulty: Difficulty) -> np.ndarray:
    w = difficulty.walls
    kind = np.where((w.layer == 0) & (w.height >= 5), 0, np.where((w.layer == 2) & (w.height == 3), 1, 2))
    return (w.lane.astype(np.int64) * 100 + kind * 10 + w.width).astype(np.int32)


def judged_events(
    difficulty: Difficulty, result: dict, motion: Motion3p
) -> tuple[NoteEvents, WallHits]:
    """Note events and wall hits from one trajectory's ``SimResult.to_numpy()`` (batch row 0).

    ``result`` must come from the ``game`` rule set on the whole ``difficulty`` (notes in the
    difficulty's order, as ``prepare_objects`` places them).
    """
    from robosaber.torchsaber import score as S

    notes = difficulty.notes
    outcome = np.asarray(result["outcome"])[0]
    n = len(notes)
    if outcome.shape[0] != n:
        raise ValueError(f"result has {outcome.shape[0]} notes, difficulty has {n}")
    hit_time = np.asarray(result["hit_time"])[0]
    saber = np.asarray(result["saber"])[0]
    rows: list[dict] = []
    for i in range(n):
        o = int(outcome[i])
        if o == S.NONE:
            continue  # never appeared in the simulated time span: not part of the play
        base = {"note_id": int(notes.note_id[i]), "spawn_time": float(notes.time_s[i])}
        if o in (S.GOOD, S.BAD):
            s = int(saber[i])
            rows.append(
                base
                | {
                    "event_time": float(hit_time[i]),
                    "event_type": EVENT_GOOD if o == S.GOOD else EVENT_BAD,
                    "speed_ok": bool(result["speed_ok"][0][i]),
                    "direction_ok": bool(result["direction_ok"][0][i]),
                    "saber_type_ok": s == int(notes.colour[i]),
                    "saber_type": s,
                    "before_cut_rating": float(result["pre_rating"][0][i]),
                    "after_cut_rating": float(result["post_rating"][0][i]),
                    "cut_distance_to_center": float(result["cut_distance"][0][i]),
                }
            )
        else:  # miss, or still pending at the end of the motion (the note was never cut)
            rows.append(base | {"event_time": float(notes.time_s[i]) + MISS_DELAY_S, "event_type": EVENT_MISS})
    bomb_hit = np.asarray(result["bomb_hit"])[0].astype(bool)
    bomb_frame = np.asarray(result["bomb_hit_frame"])[0]
    bomb_ids = _bomb_ids(difficulty)
    for j in np.flatnonzero(bomb_hit):
        rows.append(
            {
                "note_id": int(bomb_ids[j]),
                "spawn_time": float(difficulty.bombs.time_s[j]),
                "event_time": float(motion.t0 + bomb_frame[j] / motion.fps),
                "event_type": EVENT_BOMB,
            }
        )
    rows.sort(key=lambda r: r["event_time"])
    ev = NoteEvents.empty(len(rows))
    for k, r in enumerate(rows):
        for key, value in r.items():
            getattr(ev, key)[k] = value
    inside = np.asarray(result["wall_head_inside"])[0].astype(bool)
    idx = np.flatnonzero(inside)
    walls = WallHits.empty(len(idx))
    if len(idx):
        walls.wall_id[:] = _wall_ids(difficulty)[idx]
        walls.time[:] = difficulty.walls.time_s[idx]
        walls.spawn_time[:] = difficulty.walls.time_s[idx]
        # energy after each hit: not simulated per hit; the bar drains 1.3/s while inside
        walls.energy[:] = np.nan
    return ev, walls


def judged_recording(
    motion: Motion3p,
    difficulty: Difficulty,
    result: dict,
    *,
    map_hash: str,
    song_name: str,
    mapper: str,
    recording_id: str,
    user_id: str,
    height: float,
    left_handed: bool = False,
    timestamp: int | None = None,
) -> Recording:
    """A complete synthetic recording of one play, with its stored score recomputed from its events."""
    ev, walls = judged_events(difficulty, result, motion)
    rec = Recording(
        recording_id=recording_id,
        user_id=user_id,
        source="xror",
        frames=motion_to_frames(motion),
        notes=ev,
        app_version="1.29.1_robosaber",
        game_version="1.29.1",
        mod_version="robosaber-synthetic",
        platform="synthetic",
        tracking_system="synthetic",
        headset="Robo-Saber scripted player",
        controller="Robo-Saber scripted controller",
        song_hash=map_hash,
        map_hash=map_hash,
        song_name=song_name,
        mapper=mapper,
        difficulty=difficulty.difficulty,
        difficulty_rank=DIFFICULTY_RANKS.get(difficulty.difficulty, difficulty.rank),
        mode=difficulty.characteristic,
        left_handed=left_handed,
        height=float(height),
        timestamp=timestamp,
        frame_fps=np.full(len(motion), int(round(motion.fps)), np.int32),
        walls=walls,
        synthetic=True,
    )
    rec.stored_score = recompute_score(rec)
    return rec

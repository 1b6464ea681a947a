"""Small synthetic recordings for tests, benchmarks and examples (not the demo corpus, which is
:mod:`robosaber.synthetic.corpus`): one fully populated, self-consistent :class:`Recording` with
every kind of note event, a wall hit, height changes and a pause."""

from __future__ import annotations

import numpy as np

from robosaber.formats.recording import corrupt_saber_speed, repair_saber_speed
from robosaber.game.recording import (
    EVENT_BAD,
    EVENT_BOMB,
    EVENT_GOOD,
    EVENT_MISS,
    Heights,
    NoteEvents,
    Pauses,
    Recording,
    WallHits,
)


def make_synthetic_recording(
    seed: int = 0,
    n_frames: int = 900,
    n_notes: int = 24,
    platform: str = "steam",
    recording_id: str = "synthetic-0",
    user_id: str = "synthetic-user",
) -> Recording:
    """A small, fully populated, self-consistent recording for tests, benchmarks and examples.

    90 Hz frames (3 leading t = 0 placeholders and one repeated timestamp, like real files), a player
    standing at the origin facing +z (Unity) swinging both hands; note events of every type, one wall
    hit, height changes and a pause. ``stored_score`` is the recomputed score. Marked ``synthetic``.
    """
    from robosaber.game.objects import note_id
    from robosaber.game.replay_score import recompute_score

    rng = np.random.default_rng(seed)
    n_frames = max(int(n_frames), 12)
    t = np.concatenate([np.zeros(3), 0.5 + np.arange(n_frames - 3) / 90.0])
    t[10] = t[9]  # a repeated timestamp
    frames = np.zeros((n_frames, 22), np.float64)
    frames[:, 0] = t
    phase = 2 * np.pi * 1.2 * t
    head = np.stack([0.02 * np.sin(0.3 * phase), 1.65 + 0.02 * np.cos(0.5 * phase), 0.05 * np.sin(0.2 * phase)], 1)
    left = np.stack([-0.3 + 0.25 * np.cos(phase), 1.1 + 0.3 * np.sin(phase), 0.4 + 0.05 * np.cos(phase)], 1)
    right = np.stack([0.3 - 0.25 * np.cos(phase), 1.1 - 0.3 * np.sin(phase), 0.4 + 0.05 * np.sin(phase)], 1)
    for k, pos in enumerate((head, left, right)):
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        angle = 0.6 * np.sin(phase + k)[:, None]
        quat = np.concatenate([axis * np.sin(angle / 2), np.cos(angle / 2)], axis=1)
        frames[:, 1 + 7 * k : 4 + 7 * k] = pos
        frames[:, 4 + 7 * k : 8 + 7 * k] = quat
    frames[:3, 1:] = 0.0  # placeholders

    t_end = float(t[-1])
    ev = NoteEvents.empty(n_notes)
    times = np.sort(rng.uniform(1.0, max(t_end - 0.5, 1.5), n_notes)).astype(np.float32)
    types = np.full(n_notes, EVENT_GOOD, np.int8)
    if n_notes >= 8:
        types[[3, 5, 7]] = [EVENT_BAD, EVENT_MISS, EVENT_BOMB]
    colour = rng.integers(0, 2, n_notes)
    for i in range(n_notes):
        lane, layer, direction = int(rng.integers(0, 4)), int(rng.integers(0, 3)), int(rng.integers(0, 9))
        if types[i] == EVENT_BOMB:
            ev.note_id[i] = 3 * 10000 + lane * 1000 + layer * 100 + 39
        else:
            ev.note_id[i] = note_id(3, lane, layer, int(colour[i]), direction)
    ev.event_type[:] = types
    ev.spawn_time[:] = times
    ev.event_time[:] = times + rng.normal(0, 0.01, n_notes).astype(np.float32)
    cut = np.isin(types, (EVENT_GOOD, EVENT_BAD))
    nc = int(cut.sum())
    ev.speed_ok[cut] = True
    ev.direction_ok[cut] = types[cut] == EVENT_GOOD
    ev.saber_type_ok[cut] = True
    ev.was_cut_too_soon[cut] = False
    ev.saber_speed[cut] = rng.uniform(5, 40, nc)
    d = rng.normal(size=(nc, 3))
    ev.saber_dir[cut] = d / np.linalg.norm(d, axis=1, keepdims=True)
    ev.saber_type[cut] = colour[cut]
    ev.time_deviation[cut] = rng.normal(0, 0.01, nc)
    ev.cut_dir_deviation[cut] = rng.normal(0, 10, nc)
    ev.cut_point[cut] = rng.normal([0, 1, 1.5], 0.3, (nc, 3))
    nrm = rng.normal(size=(nc, 3))
    ev.cut_normal[cut] = nrm / np.linalg.norm(nrm, axis=1, keepdims=True)
    ev.cut_distance_to_center[cut] = rng.uniform(0, 0.3, nc)
    ev.cut_angle[cut] = rng.uniform(-180, 180, nc)
    ev.before_cut_rating[cut] = rng.uniform(0.6, 1.4, nc)
    ev.after_cut_rating[cut] = rng.uniform(0.6, 1.2, nc)
    if platform == "oculus":  # the Quest mod's quirks: garbage bad-cut blocks, int-bit saber speeds
        bad = np.flatnonzero(types == EVENT_BAD)
        for col in NoteEvents.CUT_COLUMNS:
            arr = getattr(ev, col)
            arr[bad] = False if arr.dtype == bool else (-1 if arr.dtype.kind == "i" else np.nan)
        ev.garbage[bad] = True
        ev.raw_blocks = {int(i): bytes([0x20, 0xDE, 0x3F, 0xB8]) + rng.bytes(68) for i in bad}
        good = types == EVENT_GOOD
        quantised, _ = repair_saber_speed(corrupt_saber_speed(ev.saber_speed, good), good)
        ev.saber_speed[good] = quantised[good]
        ev.saber_speed_repaired[good] = True
    walls = WallHits(
        np.array([211], np.int32),
        np.array([0.42], np.float32),
        np.array([t_end / 2], np.float32),
        np.array([t_end / 2 - 0.1], np.float32),
    )
    heights = Heights(np.array([1.62, 1.64], np.float32), np.array([0.0, t_end / 3], np.float32))
    pauses = Pauses(np.array([3], np.int64), np.array([t_end / 4], np.float32))
    rec = Recording(
        recording_id=recording_id,
        user_id=user_id,
        source="bsor",
        frames=frames.astype(np.float32),
        notes=ev,
        app_version="1.29.1_4575554838",
        game_version="1.29.1",
        mod_version="0.7.1",
        platform=platform,
        tracking_system="OpenXR",
        headset="Synthetic HMD",
        controller="Synthetic Controller - Right",
        player_name="Synthetic Player",
        environment="The First",
        song_hash="0123456789ABCDEF0123456789ABCDEF01234567",
        map_hash="0123456789ABCDEF0123456789ABCDEF01234567",
        song_name="Synthetic Song",
        mapper="Nobody",
        difficulty="Expert",
        difficulty_rank=7,
        jump_distance=18.5,
        height=float(np.float32(1.7)),  # a float32 value, as files store it
        timestamp=1700000000 + seed,
        frame_fps=np.full(n_frames, 90, np.int32),
        walls=walls,
        heights=heights,
        pauses=pauses,
        synthetic=True,
    )
    rec.stored_score = recompute_score(rec)
    return rec

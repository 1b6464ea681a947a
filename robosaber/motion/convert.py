"""Recording frames <-> :class:`~robosaber.motion.types.Motion3p`.

Forward (:func:`recording_to_motion`): raw Unity frames (``Recording.frames``, left-handed, +y up,
+z forward) -> drop the t = 0 placeholders and repeated or backward timestamps -> resample to a
uniform grid starting at the first kept frame (linear positions, slerp rotations, in the Unity frame)
-> convert to the TorchSaber frame (+x forward, +y left, +z up; :mod:`robosaber.motion.frames`) ->
optionally normalise the head height and re-centre (:mod:`robosaber.motion.normalize`).

Inverse (:func:`motion_to_frames`, :func:`motion_to_recording`): TorchSaber motion -> Unity frames
``(N, 22)`` with ``t = t0 + k / fps``, so generated motion can be written as XROR or BSOR.
Resampling happens before the frame change; both orders give the same result because the change is
linear for positions and a fixed conjugation for rotations.
"""

from __future__ import annotations

from typing import Optional

import numpy as np

from robosaber.errors import InputError
from robosaber.game.recording import NoteEvents, Recording
from robosaber.motion.frames import (
    join_frames,
    split_frames,
    ts_to_unity_pos,
    ts_to_unity_quat,
    unity_to_ts_pos,
    unity_to_ts_quat,
)
from robosaber.motion.normalize import normalize_height as _normalize_height
from robosaber.motion.normalize import recenter as _recenter
from robosaber.motion.resample import clean_times, resample_poses, uniform_grid
from robosaber.motion.types import DEFAULT_FPS, Motion3p


def frames_to_motion(frames: np.ndarray, fps: float = DEFAULT_FPS, source: str = "<frames>") -> Motion3p:
    """Raw ``(N, 22)`` Unity frames -> uniformly sampled TorchSaber :class:`Motion3p`.

    Raises :class:`InputError` when fewer than two usable frames remain.
    """
    t, pos, quat = split_frames(frames)
    keep = clean_times(t)
    if keep.sum() < 2:
        raise InputError(source, f"only {int(keep.sum())} usable frames (after dropping t = 0 and repeats)")
    t, pos, quat = t[keep].astype(np.float64), pos[keep], quat[keep]
    grid = uniform_grid(float(t[0]), float(t[-1]), fps)
    pos_u, quat_u = resample_poses(t, pos, quat, grid)
    return Motion3p(pos=unity_to_ts_pos(pos_u), quat=unity_to_ts_quat(quat_u), t0=float(grid[0]), fps=fps)


def recording_to_motion(
    rec: Recording,
    fps: float = DEFAULT_FPS,
    normalize_height: bool = False,
    recenter: bool = False,
) -> Motion3p:
    """A recording's head and hands as 60 fps (by default) TorchSaber-frame motion.

    ``normalize_height`` shifts the median head height to 1.5044 m; ``recenter`` removes the median
    horizontal head position (TorchSaber x, y). ``t0`` is the song time of the first usable frame.
    """
    motion = frames_to_motion(rec.frames, fps=fps, source=rec.recording_id)
    if normalize_height:
        motion = _normalize_height(motion)
    if recenter:
        motion = _recenter(motion)
    return motion


def motion_to_frames(motion: Motion3p) -> np.ndarray:
    """TorchSaber :class:`Motion3p` -> ``(N, 22)`` float32 Unity frames (``t = t0 + k / fps``)."""
    return join_frames(motion.times, ts_to_unity_pos(motion.pos), ts_to_unity_quat(motion.quat))


def motion_to_recording(
    motion: Motion3p,
    recording_id: str,
    template: Optional[Recording] = None,
    user_id: str = "",
) -> Recording:
    """A synthetic :class:`Recording` holding ``motion`` as frames, ready for ``write_xror``.

    Song, difficulty and device metadata come from ``template`` when given (its note events, walls
    and score do not: generated motion has not been judged). ``synthetic`` is set.
    """
    frames = motion_to_frames(motion)
    meta = {}
    if template is not None:
        keep = (
            "app_version", "game_version", "mod_version", "platform", "tracking_system", "headset",
            "controller", "environment", "song_hash", "map_hash", "song_name", "mapper", "difficulty",
            "difficulty_rank", "mode", "modifiers", "left_handed", "height", "jump_distance", "timestamp",
        )  # fmt: skip
        meta = {k: getattr(template, k) for k in keep}
        meta["modifiers"] = list(template.modifiers)
    return Recording(
        recording_id=recording_id,
        user_id=user_id or (template.user_id if template is not None else ""),
        source="xror",
        frames=frames,
        notes=NoteEvents.empty(0),
        frame_fps=np.full(len(frames), int(round(motion.fps)), np.int32),
        synthetic=True,
        **meta,
    )

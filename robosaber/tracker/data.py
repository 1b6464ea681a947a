"""Training and evaluation motions for the tracker: scripted players and real recordings.

``player_motions`` plays generated alternating-hand maps (``robosaber.players.maps.alternating_map``)
with the novice, intermediate and expert skill presets, sized to the tracker's body: the player's
height setting is the body's head height plus the 0.1 m the players put between the HMD and the
height setting, so the 3p targets stay within the humanoid's reach without any rescaling. Output:
60 fps ``Motion3p`` in the TorchSaber frame (metres, z up), one per (map, skill) pair, in the order
generated. ``player_episodes`` also returns each motion's map and the player's height setting, for
scoring the physical trajectories (the paper's Fig. 3).

``recording_chunks`` cuts real recordings (BSOR or XROR files, or already-read ``Recording``
objects) into chunks for training and evaluation, scaled so the median head height is the body's
(:func:`robosaber.motion.normalize.to_body_frame`: a tall player's reach shrinks with them, which
a shift alone would not do) and recentred.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from robosaber.errors import InputError
from robosaber.motion.types import REFERENCE_HEIGHT_M, Motion3p

SKILLS = ("novice", "intermediate", "expert")
#: The scripted players' HMD sits this far below their height setting (robosaber.players.skill).
HMD_BELOW_HEIGHT_M = 0.1


def player_episodes(count: int, duration_s: float = 8.0, seed: int = 0, nps_range: tuple[float, float] = (1.5, 6.0),
                    head_height_m: float = REFERENCE_HEIGHT_M, skills: tuple[str, ...] = SKILLS) -> list[tuple]:
    """``count`` scripted-player plays as ``(motion, difficulty, height_setting_m, skill_name)``:
    about ``duration_s`` seconds of play each (plus the players' lead-in and lead-out), notes per
    second drawn uniformly from ``nps_range``, skills cycled."""
    from robosaber.players.maps import alternating_map
    from robosaber.players.player import play
    from robosaber.players.skill import PRESETS

    if count < 1 or duration_s <= 0:
        raise InputError("player_motions", f"need count >= 1 and duration_s > 0, got {count}, {duration_s}")
    unknown = [s for s in skills if s not in PRESETS]
    if unknown:
        raise InputError("player_motions", f"unknown skill presets {unknown}; known: {sorted(PRESETS)}")
    rng = np.random.default_rng(seed)
    out = []
    for i in range(count):
        nps = float(rng.uniform(*nps_range))
        name = skills[i % len(skills)]
        skill = PRESETS[name](height_m=head_height_m + HMD_BELOW_HEIGHT_M)
        diff = alternating_map(nps, duration_s, seed=seed + i)
        out.append((play(diff, skill, seed=seed + i), diff, float(skill.height_m), name))
    return out


def player_motions(count: int, duration_s: float = 8.0, seed: int = 0, nps_range: tuple[float, float] = (1.5, 6.0),
                   head_height_m: float = REFERENCE_HEIGHT_M, skills: tuple[str, ...] = SKILLS) -> list[Motion3p]:
    """The motions of :func:`player_episodes` alone."""
    return [e[0] for e in player_episodes(count, duration_s, seed, nps_range, head_height_m, skills)]


def motion_chunks(motion: Motion3p, chunk_s: float = 20.0, skip_s: float = 5.0, max_chunks: int | None = None,
                  head_height_m: float = REFERENCE_HEIGHT_M) -> list[Motion3p]:
    """Consecutive ``chunk_s``-second chunks of ``motion`` (raw player coordinates) after dropping the
    first ``skip_s`` seconds (menus, calibration), scaled to ``head_height_m`` and recentred
    (:func:`robosaber.motion.normalize.to_body_frame` over the whole motion); at most ``max_chunks``.
    Chunk times keep the song clock (``t0``)."""
    from robosaber.motion.normalize import to_body_frame

    if chunk_s <= 0:
        raise InputError("motion_chunks", f"chunk_s must be positive, got {chunk_s}")
    m, _, _ = to_body_frame(motion, head_height_m)
    fps = m.fps
    n, start = int(round(chunk_s * fps)), int(round(skip_s * fps))
    out: list[Motion3p] = []
    while start + n <= len(m) and (max_chunks is None or len(out) < max_chunks):
        out.append(Motion3p(pos=m.pos[start:start + n], quat=m.quat[start:start + n], t0=m.t0 + start / fps, fps=fps))
        start += n
    return out


def recording_chunks(recordings: list, chunk_s: float = 20.0, skip_s: float = 5.0, max_chunks: int | None = None,
                     head_height_m: float = REFERENCE_HEIGHT_M, fps: float = 60.0) -> list[Motion3p]:
    """:func:`motion_chunks` of each recording (paths or ``Recording`` objects) resampled to ``fps``;
    at most ``max_chunks`` per recording. Raises when no recording yields a chunk."""
    from robosaber.formats.recording import read_recording
    from robosaber.motion.convert import recording_to_motion

    out: list[Motion3p] = []
    for rec in recordings:
        rec = read_recording(rec) if isinstance(rec, (str, Path)) else rec
        out += motion_chunks(recording_to_motion(rec, fps=fps), chunk_s, skip_s, max_chunks, head_height_m)
    if not out:
        raise InputError("recording_chunks", f"no recording was longer than {skip_s} + {chunk_s} s")
    return out


def sped_up(motion: Motion3p, factor: float, fps: float = 60.0) -> Motion3p:
    """``motion`` played ``factor`` times faster (same path, hands ``factor`` times quicker),
    resampled to ``fps``; song time starts at ``t0 / factor``. Fast play for training from slower
    recordings: a Normal-difficulty replay at 1.5x has Expert+ hand speeds (5-9 m/s)."""
    from robosaber.motion.resample import resample_motion

    if factor <= 0:
        raise InputError("sped_up", f"factor must be positive, got {factor}")
    fast = Motion3p(pos=motion.pos, quat=motion.quat, t0=motion.t0 / factor, fps=motion.fps * factor)
    return resample_motion(fast, fps)


def map_play_chunks(map_dirs: list, difficulty: str = "ExpertPlus", skills: tuple[str, ...] = ("expert", "intermediate"),
                    chunk_s: float = 10.0, seed: int = 0, head_height_m: float = REFERENCE_HEIGHT_M,
                    characteristic: str = "Standard", crouch_every_s: float | None = None) -> list[Motion3p]:
    """Scripted plays of real maps (``map_dirs``: folders or zips), ``difficulty`` of each, by each
    skill preset sized to the body (as :func:`player_episodes`), cut into ``chunk_s`` chunks
    (:func:`motion_chunks`, after the players' 2 s lead-in). Maps without that difficulty are skipped.
    With ``crouch_every_s``, each map is also played with a 1 s crouch wall every that many seconds
    (:func:`robosaber.synthetic.augment.with_crouch_walls`): the players duck under them."""
    from robosaber.formats.maps import read_map
    from robosaber.players.player import play
    from robosaber.players.skill import PRESETS
    from robosaber.synthetic.augment import with_crouch_walls

    players = [PRESETS[name](height_m=head_height_m + HMD_BELOW_HEIGHT_M) for name in skills]
    out: list[Motion3p] = []
    for k, path in enumerate(map_dirs):
        bm = read_map(Path(path))
        try:
            diff = bm.difficulty(difficulty, characteristic)
        except KeyError:
            continue
        variants = [diff] + ([with_crouch_walls(diff, crouch_every_s)] if crouch_every_s else [])
        for v, variant in enumerate(variants):
            for j, skill in enumerate(players):
                motion = play(variant, skill, seed=seed + 100 * k + j + 10 * v)
                out += motion_chunks(motion, chunk_s, skip_s=2.0, head_height_m=head_height_m)
    return out

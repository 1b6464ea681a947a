"""Compare TorchSaber with what the real game recorded in a replay (per note and in total).

:func:`compare_with_recording` runs the replay's own motion through the simulator and matches each
simulated note to the replay's note event with the same BSOR note id (nearest scheduled time).

Motion: the recording's raw Unity frames are cleaned (t = 0 placeholders and repeated times
dropped), converted to the TorchSaber frame and resampled to ``config.fps`` (linear positions,
slerp rotations) with :mod:`robosaber.motion`. The ``torchsaber`` rule set then normalises the player
as the paper's pipeline does (median head height 1.5044 m, median head x/y removed); the ``game``
rule set keeps the motion as recorded and takes the player height from BSOR ``info.height`` (or,
when it is 0 = automatic, the height events: the median for the config, and per object the height
in force when it spawned, :mod:`robosaber.torchsaber.heights`; 1.8 m, i.e. no jump offset, when
neither exists) and the half-jump time from BSOR ``info.jumpDistance`` (the player's own setting). A
left-handed replay is compared against the mirrored difficulty.

What else a BSOR records was checked against the game's recorder (BeatLeader/beatleader-mod,
``ReplayRecorder``): frames hold the *saber* transforms (``_saberManager.leftSaber.transform``
relative to the play-space origin), so the saber offsets section (tag 6: the saber handle relative
to the raw controller pose) describes offsets that are already in the frames and is not applied
again; the recorded ratings are the game's when below 1 and BeatLeader's unclamped ones otherwise
(``SwingRatingEnhancer.ChooseSwingRating``), which give the same points.

Free geometry (``x_offset``, ``z_offset``) of the ``game`` rule set is tuned only by the procedure
in ``benchmarks/torchsaber_validation.py --tune`` (a grid search maximising the three-way note
agreement summed over the four MetaGuard/SimSaber replays; see that script's docstring). The
defaults in :meth:`TorchSaberConfig.game` are the result.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
import torch

from robosaber.errors import InputError
from robosaber.game.mirror import mirror_difficulty
from robosaber.game.modifiers import njs_multiplier
from robosaber.game.objects import Difficulty
from robosaber.game.recording import EVENT_BAD, EVENT_GOOD, EVENT_MISS, NoteEvents, Recording
from robosaber.game.replay_score import recompute_score, scoring_type_of
from robosaber.game.scoring import score_def
from robosaber.motion.frames import split_frames, unity_to_ts_pos, unity_to_ts_quat
from robosaber.motion.normalize import normalize_height, recenter
from robosaber.motion.resample import clean_times, resample_poses
from robosaber.motion.types import Motion3p
from robosaber.torchsaber import score as S
from robosaber.torchsaber.config import TorchSaberConfig
from robosaber.torchsaber.heights import with_height_events
from robosaber.torchsaber.objects import prepare_objects
from robosaber.torchsaber.simulate import score_motion, simulate

RECORDED_NAMES = {EVENT_GOOD: "good", EVENT_BAD: "bad", EVENT_MISS: "miss"}


def raw_frames(rec: Recording) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The recording's cleaned raw frames in the TorchSaber frame: times (s), pos, quat."""
    t, pos_u, quat_u = split_frames(rec.frames)
    keep = clean_times(t)
    t, pos_u, quat_u = t[keep].astype(np.float64), pos_u[keep], quat_u[keep]
    if len(t) < 2:
        raise InputError(rec.recording_id, "fewer than 2 usable motion frames")
    return t, unity_to_ts_pos(pos_u).astype(np.float32), unity_to_ts_quat(quat_u).astype(np.float32)


def motion_from_recording(rec: Recording, fps: float, normalise: bool) -> Motion3p:
    """The recording's motion in the TorchSaber frame at ``fps`` (optionally paper-normalised)."""
    t, pos, quat = raw_frames(rec)
    n = int(np.floor((t[-1] - t[0]) * fps)) + 1
    grid = t[0] + np.arange(n) / fps
    p, q = resample_poses(t, pos, quat, grid)
    m = Motion3p(pos=p, quat=q, t0=float(grid[0]), fps=fps)
    if normalise:
        m = recenter(normalize_height(m))
    return m


def player_height(rec: Recording) -> float:
    """Player height (m) the game used: ``info.height``, else the median height event, else 1.8."""
    if rec.height and rec.height > 0:
        return float(rec.height)
    if len(rec.heights):
        return float(np.median(rec.heights.height))
    return 1.8


def config_for(rec: Recording, config: TorchSaberConfig) -> TorchSaberConfig:
    """The config with the recording's player height, jump distance and note-speed modifiers
    (``robosaber.game.modifiers``: BeatLeader's BFS / BSF) for the ``game`` rule set."""
    if config.is_game:
        jd = rec.jump_distance if rec.jump_distance and rec.jump_distance > 0 else config.jump_distance
        mult = njs_multiplier(rec.modifiers, rec.speed) * config.njs_multiplier
        return replace(config, player_height=player_height(rec), jump_distance=jd, njs_multiplier=mult)
    return config


def _match(map_ids: np.ndarray, map_t: np.ndarray, ev_ids: np.ndarray, ev_t: np.ndarray) -> np.ndarray:
    """For each event the index of the map note with the same id and nearest time (-1: none)."""
    out = np.full(len(ev_ids), -1, dtype=np.int64)
    by_id: dict[int, list[int]] = {}
    for i, nid in enumerate(map_ids):
        by_id.setdefault(int(nid), []).append(i)
    used = np.zeros(len(map_ids), dtype=bool)
    for e in np.argsort(ev_t, kind="stable"):
        cands = [i for i in by_id.get(int(ev_ids[e]), []) if not used[i]]
        if not cands:
            continue
        best = min(cands, key=lambda i: abs(map_t[i] - ev_t[e]))
        if abs(map_t[best] - ev_t[e]) < 0.05:
            out[e] = best
            used[best] = True
    return out


def _points(scoring: int, before: float, after: float, dist: float) -> tuple[int, int, int]:
    sd = score_def(scoring)
    pre = min(max(int(np.rint(70.0 * before)), sd.pre_min), sd.pre_max)
    post = min(max(int(np.rint(30.0 * after)), sd.post_min), sd.post_max)
    acc = int(np.rint(15.0 * (1.0 - min(max(dist / 0.3, 0.0), 1.0)))) if sd.acc else 0
    return pre, post, acc


def _corr(a: np.ndarray, b: np.ndarray) -> float | None:
    ok = np.isfinite(a) & np.isfinite(b)
    if ok.sum() < 3 or np.std(a[ok]) == 0 or np.std(b[ok]) == 0:
        return None
    return float(np.corrcoef(a[ok], b[ok])[0, 1])


def compare_with_recording(
    recording: Recording, difficulty: Difficulty, config: TorchSaberConfig, raw: bool | None = None
) -> dict[str, Any]:
    """Simulate the recording's motion and compare per note with the recorded events.

    ``raw`` (default: on for the ``game`` rule set) simulates the recording's own cleaned frames at
    their recorded times, as the game did; off, the motion is resampled to ``config.fps`` (and, for
    ``torchsaber``, normalised as the paper's pipeline does).

    Returns a JSON-ready dict: ``rules``, ``ts_score`` (r_TS of this run), ``r_bomb``, ``r_obstacle``,
    ``reward`` (eq. 8 with the config's lambdas), ``simulated_score`` (game
    score with the multiplier; ``None`` for ``torchsaber``), ``stored_score``, ``recomputed_score``
    (from the recorded events), ``note_agreement`` (fraction of recorded notes whose good/bad/miss
    outcome the simulator reproduces; a pending note counts as a miss), ``confusion``
    (recorded -> simulated counts), ``mistakes`` / ``mistakes_caught`` (recorded bad or miss notes the
    simulator also did not cut well), ``good_flagged`` (recorded good cuts simulated as bad/miss),
    ``cut_time_error_s`` (median and 95th percentile of |simulated - recorded| cut time over notes
    both cut), ``rating_corr_pre`` / ``rating_corr_post`` (Pearson r of simulated and recorded
    ratings; recorded ones clamped to [0, 1] for ``torchsaber``), ``points_exact`` (``game``: fraction
    of recorded good cuts whose pre, post and accuracy points the simulator reproduces, together and
    each), ``sim_seconds`` and ``notes`` (one dict per recorded note event).
    """
    t_start = time.perf_counter()
    cfg = config_for(recording, config)
    use_raw = cfg.is_game if raw is None else raw
    diff = mirror_difficulty(difficulty) if recording.left_handed else difficulty
    res, rows, sim_s = _simulate_recording(recording, diff, cfg, use_raw)
    tally = _Tally()
    notes = _compare_notes(recording, diff, res, rows, cfg, tally)
    out = _summary(recording, cfg, use_raw, res, tally)
    out.update(sim_seconds=sim_s, total_seconds=time.perf_counter() - t_start, notes=notes)
    return out


def _simulate_recording(
    recording: Recording, diff: Difficulty, cfg: TorchSaberConfig, use_raw: bool
) -> tuple[dict[str, Any], slice, float]:
    """The simulation of the recording's motion (``SimResult.to_numpy()``), the rows of the
    difficulty's notes it covers (its objects' window) and the seconds it took."""
    objs = prepare_objects(diff, cfg)
    if cfg.is_game and not (recording.height and recording.height > 0):
        # automatic height: each object at the jump offset of the height in force when it spawned
        objs = with_height_events(objs, recording.heights, cfg)
    t_sim = time.perf_counter()
    if use_raw:
        t, pos, quat = raw_frames(recording)
        w = objs.window(float(t[0]), float(t[-1]))
        res = simulate(torch.from_numpy(pos), torch.from_numpy(quat), None, w, cfg, frame_times=torch.from_numpy(t)).to_numpy()
    else:
        motion = motion_from_recording(recording, cfg.fps, normalise=not cfg.is_game)
        w = objs.window(motion.t0, motion.t0 + (len(motion) - 1) / motion.fps)
        res = score_motion(motion, diff, cfg, objects=objs).to_numpy()
    sim_s = time.perf_counter() - t_sim
    # the window's rows are a slice of the difficulty's notes
    first = w.note_slice.start or 0
    return res, slice(first, first + w.n_notes), sim_s


@dataclass
class _Tally:
    """What the per-note comparison collects for the summary."""

    recorded: list[str] = field(default_factory=list)
    simulated: list[str] = field(default_factory=list)
    cut_err: list[float] = field(default_factory=list)
    pre_sim: list[float] = field(default_factory=list)
    pre_rec: list[float] = field(default_factory=list)
    post_sim: list[float] = field(default_factory=list)
    post_rec: list[float] = field(default_factory=list)
    #: recorded good cuts, and those whose (all, pre, post, accuracy) points the simulation reproduces
    n_good: int = 0
    exact: list[int] = field(default_factory=lambda: [0, 0, 0, 0])


def _compare_notes(
    recording: Recording, diff: Difficulty, res: dict[str, Any], rows: slice, cfg: TorchSaberConfig, tally: _Tally
) -> list[dict[str, Any]]:
    """One dict per recorded note event (recorded and simulated outcome, cut time, ratings and
    points), matched to the difficulty's notes by BSOR note id; ``tally`` collects the summary's data."""
    ev = recording.notes
    ev_idx = np.flatnonzero(np.isin(ev.event_type, (EVENT_GOOD, EVENT_BAD, EVENT_MISS)))
    match = _match(diff.notes.note_id, diff.notes.time_s, ev.note_id[ev_idx], ev.spawn_time[ev_idx].astype(np.float64))
    notes: list[dict[str, Any]] = []
    for e, m in zip(ev_idx, match):
        rec_o = RECORDED_NAMES[int(ev.event_type[e])]
        j = m - rows.start
        row = j if m >= 0 and 0 <= j < rows.stop - rows.start else None
        sim_o = "unmatched" if row is None else S.PLAYER_OUTCOMES.get(int(res["outcome"][0, row]), "miss")
        d: dict[str, Any] = {"note_id": int(ev.note_id[e]), "time_s": float(ev.spawn_time[e]), "recorded": rec_o, "simulated": sim_o}
        tally.recorded.append(rec_o)
        tally.simulated.append(sim_o)
        if row is not None:
            ht = float(res["hit_time"][0, row])
            d["sim_hit_time_s"] = _f(ht)
            if rec_o != "miss" and sim_o in ("good", "bad"):
                d["cut_time_error_s"] = ht - float(ev.event_time[e])
                tally.cut_err.append(abs(d["cut_time_error_s"]))
            d["sim_pre_rating"] = _f(res["pre_rating"][0, row])
            d["sim_post_rating"] = _f(res["post_rating"][0, row])
            d["sim_saber"] = int(res["saber"][0, row])
        if rec_o != "miss":
            d["rec_pre_rating"] = float(ev.before_cut_rating[e])
            d["rec_post_rating"] = float(ev.after_cut_rating[e])
            d["rec_cut_distance"] = float(ev.cut_distance_to_center[e])
        if rec_o == "good":
            _compare_good_cut(d, ev, e, res, row, sim_o, cfg, tally)
        notes.append(d)
    return notes


def _compare_good_cut(
    d: dict[str, Any], ev: NoteEvents, e: int, res: dict[str, Any], row: int | None, sim_o: str, cfg: TorchSaberConfig, tally: _Tally
) -> None:
    """The recorded good cut ``e``'s points, and (when simulated good too) the rating pairs and,
    for the ``game`` rules, the simulated points; into ``d`` and ``tally``."""
    tally.n_good += 1
    rb, ra = float(ev.before_cut_rating[e]), float(ev.after_cut_rating[e])
    rp = _points(scoring_type_of(int(ev.note_id[e])), rb, ra, float(ev.cut_distance_to_center[e]))
    d["rec_points"] = list(rp)
    if row is None or sim_o != "good":
        return
    tally.pre_sim.append(d["sim_pre_rating"])
    tally.post_sim.append(d["sim_post_rating"])
    # torchsaber's pre / post terms are clipped to [0, 1]; the game's ratings are not
    tally.pre_rec.append(rb if cfg.is_game else min(max(rb, 0.0), 1.0))
    tally.post_rec.append(ra if cfg.is_game else min(max(ra, 0.0), 1.0))
    if cfg.is_game:
        sp = (int(res["pre_points"][0, row]), int(res["post_points"][0, row]), int(res["acc_points"][0, row]))
        d["sim_points"] = list(sp)
        d["sim_cut_distance"] = _f(res["cut_distance"][0, row])
        for i, same in enumerate((sp == rp, sp[0] == rp[0], sp[1] == rp[1], sp[2] == rp[2])):
            tally.exact[i] += same


def _summary(recording: Recording, cfg: TorchSaberConfig, use_raw: bool, res: dict[str, Any], tally: _Tally) -> dict[str, Any]:
    """The comparison's totals (the keys of :func:`compare_with_recording` before ``sim_seconds``)."""
    rec_a, sim_a = np.array(tally.recorded), np.array(tally.simulated)
    agree = float(np.mean(rec_a == sim_a)) if len(rec_a) else None
    mistakes = rec_a != "good"
    confusion = {r: {s: int(np.sum((rec_a == r) & (sim_a == s))) for s in ("good", "bad", "miss", "unmatched")} for r in ("good", "bad", "miss")}
    err = np.array(tally.cut_err)
    n_good = max(tally.n_good, 1)
    return {
        "recording_id": recording.recording_id,
        "map_hash": recording.map_hash,
        "difficulty": recording.difficulty,
        "rules": cfg.rules,
        "frames": "raw" if use_raw else f"{cfg.fps:g} fps",
        "player_height": cfg.player_height,
        "ts_score": float(res["r_ts"][0]),
        "r_bomb": float(res["r_bomb"][0]),
        "r_obstacle": float(res["r_obstacle"][0]),
        "reward": float(res["reward"][0]),
        "simulated_score": int(res["score"][0]) if cfg.is_game else None,
        "simulated_max_score": res["max_score"] if cfg.is_game else None,
        "stored_score": recording.stored_score,
        "recomputed_score": int(recompute_score(recording)),
        "n_notes": len(rec_a),
        "note_agreement": agree,
        "confusion": confusion,
        "mistakes": int(mistakes.sum()),
        "mistakes_caught": int(np.sum(mistakes & (sim_a != "good"))),
        "good_recorded": int(np.sum(rec_a == "good")),
        "good_flagged": int(np.sum((rec_a == "good") & (sim_a != "good"))),
        "cut_time_error_s": {"median": _f(np.median(err)) if len(err) else None, "p95": _f(np.percentile(err, 95)) if len(err) else None},
        "rating_corr_pre": _corr(np.array(tally.pre_sim, dtype=float), np.array(tally.pre_rec, dtype=float)),
        "rating_corr_post": _corr(np.array(tally.post_sim, dtype=float), np.array(tally.post_rec, dtype=float)),
        "points_exact": (
            {"all": tally.exact[0] / n_good, "pre": tally.exact[1] / n_good, "post": tally.exact[2] / n_good, "acc": tally.exact[3] / n_good}
            if cfg.is_game
            else None
        ),
    }


def _f(x: Any) -> float | None:
    x = float(x)
    return None if not np.isfinite(x) else x

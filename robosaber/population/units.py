"""One playtest *unit* is one (map difficulty, agent, seed) run: the agent's kinematic motion, for
a physics agent tracked by the humanoid, then scored by TorchSaber with the ``torchsaber`` rules
(``ts_score``) and the ``game`` rules (score, max score, good / bad / miss, bombs, per-note
outcomes).

:func:`play_units` plays a batch of units (one Ray task in the pipeline): each distinct kinematic
motion once (:func:`motion_key`; the hand-mass variants of one motion share it), then every physics
unit of the batch tracked together (one MuJoCo Warp batch per body geometry on CUDA), then scoring.
Errors of one unit (an unreadable map or difficulty) come back as strings and never stop the others.

A unit's result (:data:`RESULT_FIELDS`, the ``agent_scores`` row, plus ``notes``) says who played
(``kind`` kinematic or physics, hand-mass scale, lookahead, seed), how it went by the game's rules
(``score`` as a fraction of the max, ``failed`` / ``failed_at_s``, good / bad / miss, walls and bombs
hit) and, for physics, what the simulation did (mean hand and head error against the kinematic
target, resets, falls, numerical failures). A fall ends a physics run as failing ends a game: it is
scored up to the fall (:func:`score_play`).
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, replace
from functools import lru_cache
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from robosaber.population.agents import Agent
from robosaber.population.variants import MOTION_SOURCES

if TYPE_CHECKING:
    from robosaber.game.objects import Difficulty
    from robosaber.motion.types import Motion3p
    from robosaber.tracker.body import BodyParams


#: What a unit's result holds besides ``notes`` (the ``agent_scores`` row; see the module docstring).
RESULT_FIELDS = ("map_hash", "characteristic", "difficulty", "agent_id", "kind", "hand_mass_scale", "lookahead_s",
                 "seed", "ts_score", "game_score", "max_score", "score", "failed", "failed_at_s", "fail_reason", "n_good", "n_bad",
                 "n_miss", "walls_hit", "bombs_hit", "wall_time_s", "falls", "resets", "hand_excursions",
                 "sim_unstable", "mean_hand_error_m", "mean_head_error_m", "unit_id")


@dataclass(frozen=True, eq=False)
class Unit:
    """What one run needs: the map difficulty (read from ``map_path`` in the worker, or given as
    ``beatmap``), the agent's id and definition, the seed, the device and torch threads."""

    map_hash: str
    characteristic: str
    difficulty: str
    agent_id: str
    definition: dict[str, Any]
    seed: int
    map_path: str | None = None
    beatmap: "Difficulty | None" = None
    device: str = "cpu"
    torch_threads: int = 1

    @classmethod
    def of(cls, agent: Agent, seed: int, map_hash: str, characteristic: str, difficulty: str, **kw: Any) -> "Unit":
        return cls(map_hash=map_hash, characteristic=characteristic, difficulty=difficulty, agent_id=agent.agent_id,
                   definition=agent.definition, seed=int(seed), **kw)

    @property
    def physics(self) -> bool:
        return bool(self.definition["physics"])

    @property
    def id(self) -> str:
        return unit_id(self.map_hash, f"{self.characteristic}/{self.difficulty}", self.agent_id, self.seed)

    def load_difficulty(self) -> "Difficulty":
        if self.beatmap is not None:
            return self.beatmap
        if self.map_path is None:
            raise ValueError(f"unit {self.id} has neither a map path nor a difficulty")
        return _read_map(self.map_path).difficulty(self.difficulty, self.characteristic)


def unit_id(map_hash: str, difficulty: str, agent_id: str, seed: int) -> str:
    """``<map hash>|<characteristic>/<difficulty>|<agent id>|<seed>``."""
    return f"{map_hash}|{difficulty}|{agent_id}|{int(seed)}"


@lru_cache(maxsize=4)
def _read_map(path: str):
    from robosaber.formats.maps import read_map

    return read_map(Path(path))


def motion_key(unit: Unit) -> tuple:
    """What determines a unit's kinematic motion: motion source, lookahead, map difficulty, seed."""
    d = unit.definition
    return (json.dumps(d["motion"], sort_keys=True), float(d["lookahead_s"]), unit.map_hash,
            unit.characteristic, unit.difficulty, int(unit.seed))


def batch_order(unit: Unit) -> tuple:
    """Sort key for batched tasks: kinematic units first, then physics units grouped by the
    kinematic motion they track (:func:`motion_key`), so the hand-mass variants of one motion share
    a task: one kinematic play, one MuJoCo Warp batch (same body geometry, masses per world) and one
    IK solve (``robosaber.tracker.env.REFERENCE_CACHE``)."""
    d = unit.definition
    return (bool(d["physics"]), *motion_key(unit), float(d.get("hand_mass_scale", 1.0)), unit.agent_id)


def kinematic_motion(definition: dict[str, Any], diff: "Difficulty", seed: int, device: str) -> tuple["Motion3p", float]:
    """(motion, player height in metres) of the definition's motion source."""
    source = MOTION_SOURCES[definition["motion"]["source"]]
    return source.play(definition["motion"], float(definition["lookahead_s"]), diff, int(seed), device)


def body_for(definition: dict[str, Any], motion: "Motion3p", height_bin_m: float | None = None) -> "BodyParams":
    """The humanoid for a physics agent: the motion's median head height (clipped to 0.8-2.2 m,
    rounded to 1 cm, or to ``height_bin_m`` when given, so units share a body geometry, i.e. one
    MuJoCo Warp batch) and the agent's hand-mass scale."""
    from robosaber.tracker.body import BodyParams

    h = float(np.clip(np.median(motion.pos[:, 0, 2]), 0.8, 2.2))
    head_h = round(h, 2) if not height_bin_m else round(h / height_bin_m) * height_bin_m
    return BodyParams(height_m=head_h, hand_mass_scale=float(definition["hand_mass_scale"]))


@dataclass(frozen=True)
class Tracked:
    """A physics unit's tracked motion and what the simulation did.

    ``motion``: simulated head and saber poses back at the input's frame rate (TorchSaber frame);
    ``falls``, ``resets`` (teleports back onto the reference after a fall, the head more than
    0.5 m off or a saber more than 1 m off: not physics, so counted), ``hand_excursions`` (a saber
    more than 0.5 m off, left to the physics), ``unstable`` (numerical failures of the physics, 0 in a
    healthy run); ``fall_at_s``: song time (s) of the first fall, or None; ``mean_hand_error_m``
    and ``mean_head_error_m``: mean distance (m) of the simulated saber grips (both hands) and head
    from the kinematic targets over every control frame."""

    motion: "Motion3p"
    falls: int
    resets: int
    unstable: int
    hand_excursions: int
    fall_at_s: float | None
    mean_hand_error_m: float
    mean_head_error_m: float


def track_motions(definitions: list[dict[str, Any]], motions: list["Motion3p"], device: str,
                  height_bin_m: float | None = None) -> list[Tracked]:
    """The motions as the physics policy tracks them (:class:`Tracked`, in input order). Units
    sharing a policy and its online-arm-IK and balance settings are tracked in one ``track`` call
    (one batch of worlds per body geometry on MuJoCo Warp)."""
    from robosaber.motion.resample import resample_motion
    from robosaber.tracker.backends import backend_for
    from robosaber.tracker.track import track

    out: list[Tracked | None] = [None] * len(motions)
    by_policy: dict[tuple[str, bool, str], list[int]] = {}
    for i, d in enumerate(definitions):
        t = d["tracker"]
        # the balance settings the definition records (a dict; True in older definitions: the defaults)
        bal = json.dumps(t.get("balance", False), sort_keys=True)
        by_policy.setdefault((t["path"], bool(t.get("arm_ik", False)), bal), []).append(i)
    for (policy, arm_ik, bal), idx in by_policy.items():
        balance = json.loads(bal)
        res = track([motions[i] for i in idx], [body_for(definitions[i], motions[i], height_bin_m) for i in idx],
                    policy=policy, backend=backend_for(device), device=device, arm_ik=arm_ik,
                    balance=balance if isinstance(balance, dict) else bool(balance))
        for k, i in enumerate(idx):
            falls_at = res.fall_frames[k] if res.fall_frames is not None else []
            err = res.pos_err[k]
            out[i] = Tracked(
                motion=resample_motion(res.motion[k], motions[i].fps), falls=int(res.falls[k]),
                resets=int(res.resets[k]), unstable=int(res.unstable[k]) if res.unstable is not None else 0,
                hand_excursions=int(res.hand_excursions[k]),
                fall_at_s=float(res.motion[k].t0 + falls_at[0] / res.fps) if len(falls_at) else None,
                mean_hand_error_m=float(err[:, 1:].mean()), mean_head_error_m=float(err[:, 0].mean()))
    return out  # type: ignore[return-value]


def score_play(motion: "Motion3p", diff: "Difficulty", height_m: float, device: str = "cpu",
               fall_at_s: float | None = None) -> dict[str, Any]:
    """TorchSaber on one motion: torchsaber-rule r_TS, game-rule totals and per-note outcomes
    (``notes``: ``[(note index, note time s, 'good' | 'bad' | 'miss')]``).

    Game rules: ``score`` (fraction of the max score of the motion's notes), ``failed`` and
    ``failed_at_s`` (song time, s; None when not failed) as the game decides them (energy down to
    0: ``fail_reason`` 'energy'), ``walls_hit`` (walls the head entered), ``bombs_hit``.

    ``fall_at_s``: the physics body fell then. A fall ends the run as failing does in the game: the
    play is scored up to the fall, every later note is a miss (counted, without energy events),
    ``failed`` is True and ``failed_at_s`` the earlier of the fall and the game's own fail
    (``fail_reason`` 'fall' or 'energy'); r_TS counts the later notes as zero."""
    full = _score_motion(motion, diff, height_m, device)
    if fall_at_s is None or fall_at_s >= motion.t0 + (len(motion) - 1) / motion.fps:
        return full
    n = max(2, int(np.floor((fall_at_s - motion.t0) * motion.fps)) + 1)
    cut = _score_motion(type(motion)(pos=motion.pos[:n], quat=motion.quat[:n], t0=motion.t0, fps=motion.fps),
                        diff, height_m, device)
    played = {i: o for i, t, o in cut["notes"] if t <= fall_at_s}
    notes = [(i, t, played.get(i, "miss")) for i, t, _ in full["notes"]]
    n_opp_cut, n_opp = max(cut.pop("_n_opportunities"), 1), max(full["_n_opportunities"], 1)
    game_fail = cut["failed_at_s"] if cut["failed"] else None
    out = {**full, "notes": notes, "game_score": cut["game_score"],
           "ts_score": cut["ts_score"] * min(n_opp_cut, n_opp) / n_opp,
           "n_good": sum(o == "good" for _, _, o in notes), "n_bad": sum(o == "bad" for _, _, o in notes),
           "bombs_hit": cut["bombs_hit"], "walls_hit": cut["walls_hit"], "failed": True,
           "failed_at_s": float(min(fall_at_s, game_fail) if game_fail is not None else fall_at_s),
           "fail_reason": "energy" if game_fail is not None and game_fail < fall_at_s else "fall"}
    out["n_miss"] = len(notes) - out["n_good"] - out["n_bad"]
    out["score"] = out["game_score"] / max(out["max_score"], 1)
    return out


def _score_motion(motion: "Motion3p", diff: "Difficulty", height_m: float, device: str) -> dict[str, Any]:
    """:func:`score_play` without a fall, plus ``_n_opportunities`` (the notes r_TS averages over).
    Counts cover every note of the motion's window, also those after a game-rule fail."""
    from robosaber.torchsaber import TorchSaberConfig, prepare_objects, score_motion
    from robosaber.torchsaber.score import PLAYER_OUTCOMES

    game_cfg = replace(TorchSaberConfig.game(), player_height=height_m, device=device)
    ts_cfg = replace(TorchSaberConfig.torchsaber(), player_height=height_m, device=device)
    objs = prepare_objects(diff, game_cfg)
    t_end = motion.t0 + (len(motion) - 1) / motion.fps
    window = objs.window(motion.t0, t_end)
    g = score_motion(motion, diff, game_cfg, objects=objs).to_numpy()
    t = score_motion(motion, diff, ts_cfg).to_numpy()
    first = window.note_slice.start or 0
    outcome = np.asarray(g["outcome"])[0]
    times = np.asarray(diff.notes.time_s, dtype=np.float64)
    notes = [
        (first + j, float(times[first + j]), PLAYER_OUTCOMES[int(o)])
        for j, o in enumerate(outcome.tolist())
        if int(o) in PLAYER_OUTCOMES
    ]
    failed = bool(np.asarray(g["failed"])[0])
    game_score, max_score = int(np.asarray(g["score"])[0]), int(g["max_score"] or 0)
    return {
        "ts_score": float(np.asarray(t["r_ts"])[0]),
        "game_score": game_score,
        "max_score": max_score,
        "score": game_score / max(max_score, 1),
        "n_good": int(np.asarray(g["n_good"])[0]),
        "n_bad": int(np.asarray(g["n_bad"])[0]),
        "n_miss": int(np.asarray(g["n_miss"])[0]),
        "bombs_hit": int(np.asarray(g["bomb_hit"])[0].sum()),
        "walls_hit": int(np.asarray(g["wall_head_inside"])[0].sum()),
        "failed": failed,
        "failed_at_s": float(np.asarray(g["fail_time"])[0]) if failed else None,
        "fail_reason": "energy" if failed else None,
        "notes": notes,
        "_n_opportunities": int(np.asarray(t["n_opportunities"])[0]),
    }


def play_unit(unit: Unit) -> dict[str, Any] | str:
    """Play and score one unit: the ``agent_scores`` row plus ``notes``, or an error message."""
    return play_units([unit])[0]


def play_units(batch: list[Unit], height_bin_m: float | None = None, score_device: str = "cpu") -> list[dict[str, Any] | str]:
    """Play and score a batch of units (see the module docstring); one result per unit, in order.

    ``wall_time_s`` of a unit is an equal share of its motion's kinematic time among the units that
    share it, its own scoring time and, for a physics unit, an equal share of the batch's tracking
    time. ``height_bin_m``: body heights are rounded to this (default 1 cm), so more physics units
    share a MuJoCo Warp batch. ``score_device``: where TorchSaber scores (the pipeline scores on the CPU)."""
    from robosaber.run_support import torch_threads

    if not batch:
        return []
    with torch_threads(batch[0].torch_threads):
        return _play_units(batch, height_bin_m, score_device)


def _play_units(batch: list[Unit], height_bin_m: float | None, score_device: str) -> list[dict[str, Any] | str]:
    from robosaber.errors import InputError

    out: list[dict[str, Any] | str | None] = [None] * len(batch)
    ready: dict[int, tuple] = {}  # unit -> (difficulty, motion key)
    # units of one motion (e.g. the x1 and x20 hand-mass variants) play it once and share its time
    played: dict[tuple, tuple] = {}  # motion key -> (motion, height, kinematic seconds)
    sharers: dict[tuple, int] = {}
    for i, unit in enumerate(batch):
        t0 = time.perf_counter()
        try:
            diff = unit.load_difficulty()
        except (InputError, KeyError, OSError) as exc:
            out[i] = f"cannot read {unit.characteristic}/{unit.difficulty}: {exc}"
            continue
        key = motion_key(unit)
        if key not in played:
            played[key] = (*kinematic_motion(unit.definition, diff, unit.seed, unit.device), time.perf_counter() - t0)
        sharers[key] = sharers.get(key, 0) + 1
        ready[i] = (diff, key)
    phys = [i for i in ready if batch[i].physics]
    tracked: dict[int, tuple] = {}
    share = 0.0
    if phys:
        t0 = time.perf_counter()
        got = track_motions([batch[i].definition for i in phys], [played[ready[i][1]][0] for i in phys],
                            batch[phys[0]].device, height_bin_m)
        share = (time.perf_counter() - t0) / len(phys)
        tracked = dict(zip(phys, got))
    for i, (diff, key) in ready.items():
        unit = batch[i]
        motion, height, spent = played[key]
        spent /= sharers[key]
        t0 = time.perf_counter()
        tr: Tracked | None = tracked.get(i)
        scored = score_play(tr.motion if tr else motion, diff, height, score_device,
                            fall_at_s=tr.fall_at_s if tr else None)
        scored.pop("_n_opportunities", None)
        d = unit.definition
        out[i] = {
            "map_hash": unit.map_hash,
            "characteristic": unit.characteristic,
            "difficulty": unit.difficulty,
            "agent_id": unit.agent_id,
            "kind": "physics" if unit.physics else "kinematic",
            "hand_mass_scale": float(d.get("hand_mass_scale", 1.0)),
            "lookahead_s": float(d["lookahead_s"]),
            "seed": int(unit.seed),
            **scored,
            "wall_time_s": spent + (time.perf_counter() - t0) + (share if i in tracked else 0.0),
            # physics agents only (None for kinematic ones)
            "falls": tr.falls if tr else None,
            "resets": tr.resets if tr else None,
            "hand_excursions": tr.hand_excursions if tr else None,
            "sim_unstable": tr.unstable if tr else None,
            "mean_hand_error_m": tr.mean_hand_error_m if tr else None,
            "mean_head_error_m": tr.mean_head_error_m if tr else None,
            "unit_id": unit.id,
        }
    return out  # type: ignore[return-value]

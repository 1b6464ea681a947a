"""One playtest *unit* is one (map difficulty, agent, seed) run: the agent's kinematic motion, for
a physics agent tracked by the humanoid, then scored by TorchSaber with the ``torchsaber`` rules
(``ts_score``) and the ``game`` rules (score, max score, good / bad / miss, bombs, per-note
outcomes).

:func:`play_units` plays a batch of units (one Ray task in the pipeline): each distinct kinematic
motion once (:func:`motion_key`; the hand-mass variants of one motion share it), then every physics
unit of the batch tracked together (one MuJoCo Warp batch per body geometry on CUDA), then scoring.
Errors of one unit (an unreadable map or difficulty) come back as strings and never stop the others.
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


def track_motions(definitions: list[dict[str, Any]], motions: list["Motion3p"], device: str,
                  height_bin_m: float | None = None) -> list[tuple["Motion3p", int, int]]:
    """The motions as the physics policy tracks them, back at each input's frame rate:
    ``[(motion, falls, resets)]``. Units sharing a policy are tracked in one ``track`` call (one
    batch of worlds per body geometry on MuJoCo Warp)."""
    from robosaber.motion.resample import resample_motion
    from robosaber.tracker.backends import backend_for
    from robosaber.tracker.track import track

    out: list[tuple | None] = [None] * len(motions)
    by_policy: dict[str, list[int]] = {}
    for i, d in enumerate(definitions):
        by_policy.setdefault(d["tracker"]["path"], []).append(i)
    for policy, idx in by_policy.items():
        res = track([motions[i] for i in idx], [body_for(definitions[i], motions[i], height_bin_m) for i in idx],
                    policy=policy, backend=backend_for(device), device=device)
        for k, i in enumerate(idx):
            out[i] = (resample_motion(res.motion[k], motions[i].fps), int(res.falls[k]), int(res.resets[k]))
    return out  # type: ignore[return-value]


def score_play(motion: "Motion3p", diff: "Difficulty", height_m: float, device: str = "cpu") -> dict[str, Any]:
    """TorchSaber on one motion: torchsaber-rule r_TS, game-rule totals and per-note outcomes
    (``notes``: ``[(note index, note time s, 'good' | 'bad' | 'miss')]``)."""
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
    return {
        "ts_score": float(np.asarray(t["r_ts"])[0]),
        "game_score": int(np.asarray(g["score"])[0]),
        "max_score": int(g["max_score"] or 0),
        "n_good": int(np.asarray(g["n_good"])[0]),
        "n_bad": int(np.asarray(g["n_bad"])[0]),
        "n_miss": int(np.asarray(g["n_miss"])[0]),
        "bombs_hit": int(np.asarray(g["bomb_hit"])[0].sum()),
        "notes": notes,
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
        falls = resets = None
        if i in tracked:
            motion, falls, resets = tracked[i]
        scored = score_play(motion, diff, height, score_device)
        out[i] = {
            "map_hash": unit.map_hash,
            "characteristic": unit.characteristic,
            "difficulty": unit.difficulty,
            "agent_id": unit.agent_id,
            "seed": int(unit.seed),
            **scored,
            "wall_time_s": spent + (time.perf_counter() - t0) + (share if i in tracked else 0.0),
            "falls": falls,
            "resets": resets,
            "unit_id": unit.id,
        }
    return out  # type: ignore[return-value]

"""Stage ``playtest``: the Robo-Saber population plays every map difficulty of the lake.

The population is a grid of agent variants from the config: lookahead times x {kinematic, physics,
physics_heavy} x seeds (paper Sec. 6); the physics variants may run on a smaller sub-grid of their
own (lookaheads, seeds, and the hardest difficulties of each map; see :class:`PlaytestConfig`).
Kinematic motion comes from the trained generator when a model is shipped (``generator_model``,
default ``models/generator/``), otherwise from the scripted player (``robosaber.players``) with a
skill preset whose ``lookahead_s`` is the variant's; ``agents.kind`` and ``agents.model_version`` say
which. Physics variants track that motion with the physics policy
(``tracker_policy``, default ``models/tracker/policy.pt``); without a policy they are skipped and the
run's message says so -- never replaced by something else.

Every (map difficulty, agent, seed) *unit* is one Ray task: motion -> TorchSaber with the
``torchsaber`` rules (``ts_score``) and the ``game`` rules (score, max score, good / bad / miss,
bombs, per-note outcomes). Units already in ``agent_scores`` are not redone, so a scheduled run only
plays new maps; completed units are committed every ``checkpoint_every`` units (their own lake
commits), so a killed run resumes where it stopped and rows never duplicate. ``--force`` redoes
everything; a changed config keeps the units still in its grid (agent, seed, difficulty) and drops
the others in the same commit as its first new results.
"""

from __future__ import annotations

import hashlib
import json
import time
from dataclasses import replace
from functools import lru_cache
from pathlib import Path
from typing import Any, Literal

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc

from pydantic import Field

from pipeline.config import StrictModel, config_hash
from pipeline.stage import Stage, StageContext
from schemas.population import AGENT_NOTE_OUTCOMES, AGENT_SCORES, AGENTS

PROJECT_ROOT = Path(__file__).resolve().parents[1]

Variant = Literal["kinematic", "physics", "physics_heavy"]


class PlaytestConfig(StrictModel):
    """The population grid and how units run.

    The grid is ``variants x lookaheads x seeds`` on every difficulty, except that the physics
    variants (``physics``, ``physics_heavy``) may have their own lookaheads, seeds and difficulties
    (``physics_lookaheads``, ``physics_seeds``, ``physics_difficulties_per_map``; ``None`` = the same
    as the kinematic ones: the paper's full product). A physics run costs 30-60 kinematic runs (C
    MuJoCo on CPU: ~7 s for a 40-60 s map on one free core, ~10 s with two units per 2 cores), so the
    defaults keep the demo within about 4 minutes on 2 cores: kinematic agents at 2 lookaheads x 2
    seeds on every difficulty (4 runs each), the two physics agents at one lookahead and one seed on
    each map's hardest difficulty -- enough for every step of the psp_eval diversity ablation
    (lookahead, physics, hand mass, seeds) to have runs to measure.
    """

    #: Lookahead times (s) of the variants; the paper uses 2.0, 1.5, 1.0 and 0.5.
    lookaheads: list[float] = [2.0, 1.0]
    #: Motion variants; the paper uses all three.
    variants: list[Variant] = ["kinematic", "physics", "physics_heavy"]
    seeds: list[int] = [0, 1]
    #: Lookahead times (s) of the physics variants; ``None``: ``lookaheads``.
    physics_lookaheads: list[float] | None = [1.0]
    #: Seeds of the physics variants' runs; ``None``: ``seeds``.
    physics_seeds: list[int] | None = [0]
    #: The physics variants play only this many of each map's hardest difficulties (highest rank with
    #: notes, per characteristic); ``None``: every difficulty the kinematic agents play.
    physics_difficulties_per_map: int | None = Field(default=1, ge=1)
    #: Hand-mass multiplier of the ``physics_heavy`` variant (the paper's heavy hands use 20).
    heavy_hand_mass_scale: float = 20.0
    #: Difficulties to play (names such as ``Expert``); ``None`` plays every one.
    difficulties: list[str] | None = None
    characteristics: list[str] = ["Standard"]
    #: Skill preset of the scripted player used when no generator model is shipped.
    scripted_preset: Literal["expert", "intermediate", "novice"] = "expert"
    #: Generator weights (file, or folder with ``generator.pt`` / ``step_*.pt``), relative to the project
    #: root; used when set and present. Off by default: a play of the shipped generator takes about 2 s
    #: on one CPU core with 64 candidates against 0.06 s for a scripted player (and it scores 0.93 of
    #: the scripted expert, models/generator/MODEL_CARD.md), so the demo's kinematic agents are scripted.
    #: ``--set playtest.generator_model=models/generator`` turns it on.
    generator_model: str | None = None
    #: Physics tracking policy (``policy.pt``), relative to the project root; used when it exists.
    tracker_policy: str | None = "models/tracker/policy.pt"
    #: Candidates per chunk for the generator (paper: 64), and how they are ranked: TorchSaber's
    #: eq. 8 reward (the paper's loop, as ``robosaber play``) or the cheaper proximity scorer.
    n_candidates: int = 64
    generator_scorer: Literal["torchsaber", "proximity"] = "torchsaber"
    #: Store every note's outcome in ``agent_note_outcomes`` (for hardest sections).
    note_outcomes: bool = True
    #: Commit completed units every this many units (resume granularity).
    checkpoint_every: int = 50
    #: Torch device for the generator and the tracker (``cuda``: the tracker runs on MuJoCo Warp).
    device: str = "cpu"
    #: Units per Ray task; the physics units of a task are tracked in one batch (many MuJoCo Warp
    #: worlds on CUDA), so on a GPU use many (e.g. 64).
    units_per_task: int = Field(default=1, ge=1)
    #: GPU share of each task when ``device`` is ``cuda`` (0.25: four tasks share a card).
    gpus_per_task: float = Field(default=0.25, gt=0.0)
    #: Torch CPU threads per unit: each Ray task holds one CPU, and more threads only oversubscribe
    #: the cores (a generator unit ran 12x slower with 2 threads than with 1 on 2 busy cores).
    torch_threads: int = 1


# ---------------------------------------------------------------------------------------- agents
def resolve_model(path: str | None) -> Path | None:
    """The model file ``path`` names (absolute or relative to the project root), or None if absent.

    A folder means its ``generator.pt`` (the shipped / released weights), else its latest
    ``step_*.pt`` training checkpoint; a file is used as it is.
    """
    if not path:
        return None
    p = Path(path)
    p = p if p.is_absolute() else PROJECT_ROOT / p
    if p.is_file():
        return p
    if p.is_dir():
        if (p / "generator.pt").is_file():
            return p / "generator.pt"
        steps = sorted(f for f in p.glob("step_*.pt") if f.is_file())
        if steps:
            return steps[-1]
    return None


def model_fingerprint(path: Path) -> str:
    """Content hash of a model file: first 12 hex of its SHA-256."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()[:12]


def model_label(path: Path) -> str:
    """The model's released version (``generator.json`` beside ``generator.pt``) or its content hash."""
    meta = path.parent / "generator.json"
    if path.name == "generator.pt" and meta.is_file():
        try:
            version = json.loads(meta.read_text()).get("version")
        except (OSError, ValueError):
            version = None
        if version:
            return str(version)
    return model_fingerprint(path)


def _skill_preset(name: str, lookahead_s: float):
    from robosaber.players.skill import Skill

    return {"expert": Skill.expert, "intermediate": Skill.intermediate, "novice": Skill.novice}[name](lookahead_s=float(lookahead_s))


def agent_variants(cfg: PlaytestConfig) -> tuple[list[dict[str, Any]], list[str]]:
    """The agents of the grid (rows of ``agents`` plus a ``definition`` dict and the ``seeds`` the
    agent runs with) and skip messages.

    The ``agent_id`` is readable (``scripted-kin-la2``, ``generator-phys-la1-hm20``) plus 8 hex of the
    definition's hash, so a changed model, preset or policy is a different agent.
    """
    gen = resolve_model(cfg.generator_model)
    pol = resolve_model(cfg.tracker_policy)
    gen_version = model_fingerprint(gen) if gen else None
    pol_version = model_fingerprint(pol) if pol else None
    agents: list[dict[str, Any]] = []
    skipped: list[str] = []
    for variant in dict.fromkeys(cfg.variants):
        physics = variant != "kinematic"
        hand_mass = cfg.heavy_hand_mass_scale if variant == "physics_heavy" else 1.0
        if physics and pol is None:
            skipped.append(f"{variant} variants skipped: no tracker policy at {cfg.tracker_policy!r}")
            continue
        lookaheads = cfg.physics_lookaheads if physics and cfg.physics_lookaheads is not None else cfg.lookaheads
        seeds = cfg.physics_seeds if physics and cfg.physics_seeds is not None else cfg.seeds
        for la in dict.fromkeys(float(x) for x in lookaheads):
            if gen is not None:
                motion = {"source": "generator", "sha256": gen_version, "n_candidates": cfg.n_candidates,
                          "scorer": cfg.generator_scorer if cfg.n_candidates > 1 else "none"}
                version = f"generator:{model_label(gen)}"
            else:
                motion = {"source": "scripted", "preset": cfg.scripted_preset,
                          "skill": _skill_preset(cfg.scripted_preset, la).to_dict()}
                version = f"scripted:{cfg.scripted_preset}"
            definition: dict[str, Any] = {"motion": motion, "lookahead_s": la, "physics": physics,
                                          "hand_mass_scale": hand_mass, "scoring": ["torchsaber", "game"]}
            if physics:
                definition["tracker"] = {"sha256": pol_version, "body_height": "head height of the motion"}
                version += f"+tracker:{pol_version}"
            # the identity holds content hashes, not paths, so one agent has one id on every machine
            text = json.dumps(definition, sort_keys=True)
            if gen is not None:
                definition = {**definition, "motion": {**motion, "path": str(gen)}}
            if physics:
                definition = {**definition, "tracker": {**definition["tracker"], "path": str(pol)}}
            readable = f"{motion['source']}-{'phys' if physics else 'kin'}-la{la:g}" + (f"-hm{hand_mass:g}" if physics else "")
            agents.append({
                "agent_id": f"{readable}-{hashlib.sha1(text.encode()).hexdigest()[:8]}",
                "kind": f"{motion['source']}-{'physics' if physics else 'kinematic'}",
                "lookahead_s": la,
                "physics": physics,
                "hand_mass_scale": float(hand_mass),
                "model_version": version,
                "definition_json": text,
                "definition": definition,
                "seeds": [int(x) for x in dict.fromkeys(seeds)],
            })
    return agents, skipped


def agents_table(agents: list[dict[str, Any]]) -> pa.Table:
    return pa.Table.from_pylist([{k: a[k] for k in AGENTS.schema.names} for a in agents], schema=AGENTS.schema)


# ---------------------------------------------------------------------------------------- one unit
def unit_id(map_hash: str, difficulty: str, agent_id: str, seed: int) -> str:
    return f"{map_hash}|{difficulty}|{agent_id}|{int(seed)}"


@lru_cache(maxsize=4)
def _read_map(path: str):
    from robosaber.formats.maps import read_map

    return read_map(Path(path))


@lru_cache(maxsize=2)
def _generator(path: str, device: str):
    from robosaber.generator.train import load_generator

    return load_generator(path, device=device)


def _kinematic_motion(definition: dict, diff, seed: int, device: str):
    """(motion, player height in metres) of the definition's kinematic source."""
    m = definition["motion"]
    if m["source"] == "generator":
        from robosaber.generator.infer import play

        model = _generator(m["path"], device)
        scorer = None  # proximity (play's default); with one candidate nothing is selected anyway
        if m.get("scorer") == "torchsaber":
            from robosaber.generator.ts_scorer import TorchSaberScorer

            scorer = TorchSaberScorer.from_generator_config(model.cfg)
        res = play(model, diff, lookahead_s=float(definition["lookahead_s"]), n_candidates=int(m["n_candidates"]),
                   seed=int(seed), scorer=scorer)
        return res.motion, float(model.cfg.player_height_m)
    from robosaber.players.player import play
    from robosaber.players.skill import Skill

    skill = Skill(**m["skill"])
    return play(diff, skill, int(seed)), float(skill.height_m)


def _body_for(definition: dict, motion):
    from robosaber.tracker.body import BodyParams

    # rounded to 1 cm so units of one agent share a body geometry (one MuJoCo Warp batch)
    head_h = round(float(np.clip(np.median(motion.pos[:, 0, 2]), 0.8, 2.2)), 2)
    return BodyParams(height_m=head_h, hand_mass_scale=float(definition["hand_mass_scale"]))


def _motion_key(item: dict) -> tuple:
    """What determines a unit's kinematic motion: motion source, lookahead, map difficulty, seed."""
    d = item["definition"]
    return (json.dumps(d["motion"], sort_keys=True), float(d["lookahead_s"]), item["map_hash"],
            item["characteristic"], item["difficulty"], int(item["seed"]))


def _batch_order(item: dict) -> tuple:
    """Sort key for batched tasks: kinematic units first, then physics units grouped by the
    kinematic motion they track (:func:`_motion_key`), so the hand-mass variants of one motion share
    a task: one kinematic play, one MuJoCo Warp batch (same body geometry, masses per world) and one
    IK solve (``robosaber.tracker.env.REFERENCE_CACHE``)."""
    d = item["definition"]
    return (bool(d["physics"]), *_motion_key(item), float(d.get("hand_mass_scale", 1.0)), item["agent_id"])


def _physics_motions(definitions: list[dict], motions: list, device: str) -> list[tuple]:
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
        res = track([motions[i] for i in idx], [_body_for(definitions[i], motions[i]) for i in idx], policy=policy,
                    backend=backend_for(device), device=device)
        for k, i in enumerate(idx):
            out[i] = (resample_motion(res.motion[k], motions[i].fps), int(res.falls[k]), int(res.resets[k]))
    return out


def score_play(motion, diff, height_m: float) -> dict[str, Any]:
    """TorchSaber on one motion: torchsaber-rule r_TS, game-rule totals and per-note outcomes."""
    from robosaber.torchsaber import TorchSaberConfig, prepare_objects, score_motion
    from robosaber.torchsaber.score import PLAYER_OUTCOMES

    game_cfg = replace(TorchSaberConfig.game(), player_height=height_m)
    ts_cfg = replace(TorchSaberConfig.torchsaber(), player_height=height_m)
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


def play_unit(args: dict[str, Any]) -> dict[str, Any] | str:
    """Play and score one unit; returns the ``agent_scores`` row plus ``notes``, or an error message.

    ``args``: ``map_path`` (folder or zip), ``map_hash``, ``characteristic``, ``difficulty`` (name),
    ``agent_id``, ``definition`` (of :func:`agent_variants`), ``seed``, ``device``, ``torch_threads``.
    """
    return play_units([args])[0]


def play_units(batch: list[dict[str, Any]]) -> list[dict[str, Any] | str]:
    """Play and score a batch of units (one Ray task): each distinct kinematic motion once
    (:func:`_motion_key`), then every physics unit of the batch tracked together (one MuJoCo Warp
    batch on CUDA), then scoring.

    ``wall_time_s`` of a unit is an equal share of its motion's kinematic time among the units that
    share it, its own scoring time and, for a physics unit, an equal share of the batch's tracking time. Errors of one unit (unreadable map or difficulty) come back as strings
    and never stop the others."""
    import torch

    if not batch:
        return []
    threads = torch.get_num_threads()
    torch.set_num_threads(max(1, int(batch[0].get("torch_threads", 1))))
    try:
        return _play_units(batch)
    finally:
        torch.set_num_threads(threads)


def _play_units(batch: list[dict[str, Any]]) -> list[dict[str, Any] | str]:
    from robosaber.errors import InputError

    out: list[dict[str, Any] | str | None] = [None] * len(batch)
    ready: dict[int, tuple] = {}  # unit -> (difficulty, motion key)
    # units of one motion (e.g. the x1 and x20 hand-mass variants) play it once and share its time
    played: dict[tuple, tuple] = {}  # motion key -> (motion, height, kinematic seconds)
    sharers: dict[tuple, int] = {}
    for i, args in enumerate(batch):
        t0 = time.perf_counter()
        try:
            diff = _read_map(args["map_path"]).difficulty(args["difficulty"], args["characteristic"])
        except (InputError, KeyError, OSError) as exc:
            out[i] = f"cannot read {args['characteristic']}/{args['difficulty']}: {exc}"
            continue
        key = _motion_key(args)
        if key not in played:
            played[key] = (*_kinematic_motion(args["definition"], diff, args["seed"], args["device"]),
                           time.perf_counter() - t0)
        sharers[key] = sharers.get(key, 0) + 1
        ready[i] = (diff, key)
    phys = [i for i in ready if batch[i]["definition"]["physics"]]
    tracked: dict[int, tuple] = {}
    share = 0.0
    if phys:
        t0 = time.perf_counter()
        got = _physics_motions([batch[i]["definition"] for i in phys], [played[ready[i][1]][0] for i in phys], batch[phys[0]]["device"])
        share = (time.perf_counter() - t0) / len(phys)
        tracked = dict(zip(phys, got))
    for i, (diff, key) in ready.items():
        args = batch[i]
        motion, height, spent = played[key]
        spent /= sharers[key]
        t0 = time.perf_counter()
        falls = resets = None
        if i in tracked:
            motion, falls, resets = tracked[i]
        scored = score_play(motion, diff, height)
        diff_key = f"{args['characteristic']}/{args['difficulty']}"
        out[i] = {
            "map_hash": args["map_hash"],
            "characteristic": args["characteristic"],
            "difficulty": args["difficulty"],
            "agent_id": args["agent_id"],
            "seed": int(args["seed"]),
            **scored,
            "wall_time_s": spent + (time.perf_counter() - t0) + (share if i in tracked else 0.0),
            "falls": falls,
            "resets": resets,
            "unit_id": unit_id(args["map_hash"], diff_key, args["agent_id"], args["seed"]),
        }
    return out  # type: ignore[return-value]


def unit_tables(results: list[dict[str, Any]]) -> tuple[pa.Table, pa.Table]:
    """``agent_scores`` and ``agent_note_outcomes`` rows of finished units."""
    scores = pa.Table.from_pylist([{k: r[k] for k in AGENT_SCORES.schema.names} for r in results], schema=AGENT_SCORES.schema)
    notes = {k: [] for k in AGENT_NOTE_OUTCOMES.schema.names}
    for r in results:
        for idx, t, outcome in r["notes"]:
            for k in ("map_hash", "characteristic", "difficulty", "agent_id", "seed"):
                notes[k].append(r[k])
            notes["note_index"].append(idx)
            notes["time_s"].append(t)
            notes["outcome"].append(outcome)
    return scores, pa.table(notes, schema=AGENT_NOTE_OUTCOMES.schema)


# ---------------------------------------------------------------------------------------- stage
class _Sink:
    """Buffers finished units and commits them every ``every`` units in their own lake commit.

    The first write of a run overwrites when the run rebuilds; later ones append, so rows committed
    before a crash are kept and the next run skips their units.
    """

    def __init__(self, ctx: StageContext, every: int, mode: str, agents: pa.Table, keep_notes: bool,
                 carry: dict[str, pa.Table] | None = None) -> None:
        self.ctx, self.every, self.mode, self.keep_notes = ctx, max(1, every), mode, keep_notes
        self.agents: pa.Table | None = agents if agents.num_rows or mode == "overwrite" else None
        #: rows kept from before (a changed config), rewritten with the first overwrite commit
        self.carry = carry or {}
        self.buf: list[dict[str, Any]] = []
        self.committed_units = 0
        self.n_checkpoints = 0

    def add(self, result: dict[str, Any]) -> None:
        self.buf.append(result)
        if len(self.buf) >= self.every:
            self._commit(final=False)

    def _tables(self) -> dict[str, pa.Table]:
        scores, notes = unit_tables(self.buf)
        out: dict[str, pa.Table] = {"agent_scores": scores}
        if self.keep_notes:
            out["agent_note_outcomes"] = notes
        elif self.mode == "overwrite":  # a rebuild without outcomes must not leave old ones behind
            out["agent_note_outcomes"] = AGENT_NOTE_OUTCOMES.empty()
        for name, kept in self.carry.items():
            if name in out:
                out[name] = pa.concat_tables([kept, out[name]])
        if self.agents is not None:
            out["agents"] = self.agents
        return out

    def _commit(self, final: bool) -> None:
        tables = self._tables()
        if final:
            for name, t in tables.items():
                if t.num_rows or self.mode == "overwrite":
                    self.ctx.write(name, t, mode=self.mode)
        else:
            # a distinct tag per checkpoint: data file names are unique only within one transaction
            self.n_checkpoints += 1
            txn = self.ctx.lake.transaction(self.ctx.run_id, f"{self.ctx.stage}-ckpt{self.n_checkpoints:05d}")
            for name, t in tables.items():
                txn.write(name, t, self.mode)
                self.ctx.rows_out += t.num_rows
            txn.commit()
        self.committed_units += len(self.buf)
        self.buf, self.agents, self.mode, self.carry = [], None, "append", {}

    def close(self) -> None:
        if self.buf or self.agents is not None or self.mode == "overwrite":
            self._commit(final=True)


def grid_difficulties(cfg: PlaytestConfig, diffs: list[dict[str, Any]], maps: set[str]) -> tuple[list[dict[str, Any]], set[str]]:
    """(difficulty rows the kinematic agents play, sorted; ``<hash>|<characteristic>/<difficulty>`` keys
    the physics agents play).

    ``diffs``: rows of ``difficulties`` (``map_hash, characteristic, difficulty, n_notes, rank``);
    ``maps``: hashes of the maps whose files are in the lake.
    """
    rows = [d for d in sorted(diffs, key=lambda r: (r["map_hash"], r["characteristic"], r["difficulty"]))
            if d["map_hash"] in maps and d["characteristic"] in cfg.characteristics and d["n_notes"]
            and (cfg.difficulties is None or d["difficulty"] in cfg.difficulties)]
    by_map: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for d in rows:
        by_map.setdefault((d["map_hash"], d["characteristic"]), []).append(d)
    n = cfg.physics_difficulties_per_map
    physics = {
        f"{d['map_hash']}|{d['characteristic']}/{d['difficulty']}"
        for group in by_map.values()
        for d in sorted(group, key=lambda r: (-(r.get("rank") or 0), r["difficulty"]))[:n]
    }
    return rows, physics


def _in_grid(t: pa.Table, cfg: PlaytestConfig, agents: list[dict[str, Any]], physics_diffs: set[str]) -> pa.ChunkedArray:
    """Mask of the rows of ``t`` whose unit belongs to the configured grid (agent and its seeds,
    difficulty; a physics agent's difficulty among ``physics_diffs``)."""
    runs = sorted(f"{a['agent_id']}|{s}" for a in agents for s in a["seeds"])
    key = pc.binary_join_element_wise(t.column("agent_id"), pc.cast(t.column("seed"), pa.string()), "|")
    mask = pc.is_in(key, pa.array(runs, pa.string()))
    physics_ids = pa.array(sorted(a["agent_id"] for a in agents if a["physics"]), pa.string())
    diff_key = pc.binary_join_element_wise(t.column("map_hash"), pc.binary_join_element_wise(
        t.column("characteristic"), t.column("difficulty"), "/"), "|")
    mask = pc.and_(mask, pc.or_(pc.invert(pc.is_in(t.column("agent_id"), physics_ids)),
                                pc.is_in(diff_key, pa.array(sorted(physics_diffs), pa.string()))))
    mask = pc.and_(mask, pc.is_in(t.column("characteristic"), pa.array(cfg.characteristics, pa.string())))
    if cfg.difficulties is not None:
        mask = pc.and_(mask, pc.is_in(t.column("difficulty"), pa.array(cfg.difficulties, pa.string())))
    return mask


def _user_forced(ctx: StageContext) -> bool:
    """True when this rebuild was asked for with ``--force`` (not caused by a new config or a first run)."""
    if not ctx.force:
        return False
    runs = [r for r in ctx.lake.read("runs", columns=["stage", "status", "config_hash", "started_at"]).to_pylist()
            if r["stage"] == ctx.stage and r["status"] == "succeeded"]
    if not runs:
        return False
    last = max(runs, key=lambda r: r["started_at"])
    return last["config_hash"] == config_hash(ctx.config.model_dump(mode="json"))


class Playtest(Stage):
    name = "playtest"
    inputs = ("maps", "difficulties")
    outputs = ("agents", "agent_scores", "agent_note_outcomes")
    Config = PlaytestConfig
    summary = "the Robo-Saber population (lookaheads x kinematic/physics x seeds) plays every map difficulty"
    # Runs every time and decides itself what is new (units not yet in agent_scores); new maps do
    # not force a rebuild, only a changed config or --force does.
    always_run = True
    rebuild_on_input_change = False

    def run(self, ctx: StageContext) -> None:
        cfg: PlaytestConfig = ctx.config
        agents, skipped = agent_variants(cfg)
        agent_ids = {a["agent_id"] for a in agents}
        forced = _user_forced(ctx)
        maps = {r["map_hash"]: r["source"] for r in ctx.lake.read("maps", columns=["map_hash", "source"]).to_pylist()}
        diffs = ctx.lake.read("difficulties", columns=["map_hash", "characteristic", "difficulty", "n_notes", "rank"]).to_pylist()
        rows, physics_diffs = grid_difficulties(cfg, diffs, set(maps))
        scores = ctx.lake.read("agent_scores", columns=["unit_id", "map_hash", "agent_id", "seed", "characteristic", "difficulty"])
        prev_agents = set(ctx.lake.read("agents", columns=["agent_id"]).column("agent_id").to_pylist())
        carry: dict[str, pa.Table] = {}
        if forced:
            done: set[str] = set()
            mode = "overwrite"
        else:
            done = set(scores.filter(_in_grid(scores, cfg, agents, physics_diffs)).column("unit_id").to_pylist())
            mode = "append"
            if scores.num_rows > len(done) or prev_agents - agent_ids:
                # a changed config: drop the rows of units no longer in the grid, in the same commit
                # as the first new results (a failed run changes nothing)
                mode = "overwrite"
                for name in ("agent_scores", "agent_note_outcomes"):
                    t = ctx.lake.read(name)
                    carry[name] = t.filter(_in_grid(t, cfg, agents, physics_diffs))
        new_agents = agents_table([a for a in agents if mode == "overwrite" or a["agent_id"] not in prev_agents])

        items = []
        for d in rows:
            key = f"{d['characteristic']}/{d['difficulty']}"
            for a in agents:
                if a["physics"] and f"{d['map_hash']}|{key}" not in physics_diffs:
                    continue
                for seed in a["seeds"]:
                    if unit_id(d["map_hash"], key, a["agent_id"], seed) in done:
                        continue
                    items.append({
                        "map_path": str(Path(ctx.lake.raw_dir) / maps[d["map_hash"]]),
                        "map_hash": d["map_hash"], "characteristic": d["characteristic"], "difficulty": d["difficulty"],
                        "agent_id": a["agent_id"], "definition": a["definition"], "seed": int(seed), "device": cfg.device,
                        "torch_threads": cfg.torch_threads,
                    })
        ctx.rows_in = len(items)
        sink = _Sink(ctx, cfg.checkpoint_every, mode, new_agents, cfg.note_outcomes, carry)
        failed = 0
        if cfg.units_per_task > 1:
            items.sort(key=_batch_order)
        gpus = cfg.gpus_per_task if str(cfg.device).startswith("cuda") else 0.0
        for i, res in ctx.runtime.imap_unordered(play_units, items, desc="playtesting", chunk_size=cfg.units_per_task,
                                                 batched=True, num_gpus=gpus):
            if isinstance(res, str):
                failed += 1
                ctx.quarantine(f"{items[i]['map_path']}:{items[i]['characteristic']}/{items[i]['difficulty']}", res)
            else:
                sink.add(res)
        sink.close()
        parts = [f"{sink.committed_units} new unit(s), {len(done)} already done, {len(agents)} agent(s)"]
        if sink.committed_units == 0 and not failed:
            parts.insert(0, "nothing new")
        if agents:
            parts.append("kinds: " + ", ".join(sorted({a["kind"] for a in agents})))
        if failed:
            parts.append(f"{failed} unit(s) quarantined")
        ctx.message = "; ".join(parts + skipped)

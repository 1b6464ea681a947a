"""The embedded demo corpus: procedural maps and a population of synthetic users who play them.

Everything here is synthetic and says so (maps carry ``_robosaberSynthetic``, recordings
``synthetic=True``).

Generative model of the demo world (what makes a human's score depend on the map):

1. **Maps.** ``n_maps`` procedural maps (``robosaber.formats.mapgen``) cycling through map format
   v2, v3 and v4, each with two or three difficulties spanning Easy to ExpertPlus: notes per second
   ``NPS[difficulty] x U(0.85, 1.2)`` (per map), NJS rising with difficulty, BPM from 100-150 (fast
   streams at high BPM), and the generator's own random mix of singles, jumps, streams, crossovers,
   bombs and wall sections. Popularity follows a Zipf law; the last ``novel_fraction`` of the maps
   get no players at all.
2. **Users** (``robosaber.players.population``): latent ability ``a ~ N(0, 1)``; every skill trait
   between the novice and expert presets at ``0.5 + 0.3 (a + e_k)`` with a per-trait deviation
   ``e_k`` -- reading speed, reaction time, lookahead (planning horizon), timing and aim noise, the
   speed-accuracy trade-off, hand speed and acceleration limits, swing amplitudes, stamina; height,
   handedness, a comfort difficulty (nps) and a heavy-tailed activity.
3. **Choice.** Each user draws ``min(activity, plays_per_user)`` maps by popularity times a
   log-normal spread (SD 0.9 in log nps) around their comfort, up to 3.5x it: many play maps well
   above their level, and fail or score badly there.
4. **A play** is the scripted player (``robosaber.players.player``) meeting the map: it reads every
   object through a single-server queue (``robosaber.players.reading``: no earlier than its
   lookahead, ``read_time_s`` per object, jumps, crossovers, bombs and walls weigh more, slower with
   fatigue) and misreads notes it cannot read ``reaction_s`` before they arrive (swung at in the
   wrong cell: a miss or bad cut) or swings late; hand speed and acceleration limits cap reach on
   wide patterns; noise grows with swing rate (speed-accuracy) and with minutes played (stamina).
   So dense sections, jumps, crossovers, bombs and walls cost weaker players more -- a map x skill
   interaction, not only a difficulty offset. The motion is judged by TorchSaber's ``game`` rule set
   into a recording with note events and a stored score reproducible from them
   (``robosaber.synthetic.judge``).

The truth (each user's ability and skill vector) is returned separately and must never reach the
stages that predict.
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from robosaber.players.population import MapMeta, SyntheticUser, choose_maps
from robosaber.players.population import sample_users as population_users
from robosaber.players.skill import Skill

DIFFICULTY_LADDER = ("Easy", "Normal", "Hard", "Expert", "ExpertPlus")
NPS = {"Easy": 1.2, "Normal": 2.0, "Hard": 3.2, "Expert": 4.6, "ExpertPlus": 6.2}
NJS = {"Easy": 10.0, "Normal": 12.0, "Hard": 14.0, "Expert": 16.0, "ExpertPlus": 18.0}


@dataclass
class CorpusSpec:
    """Sizes and seeds of a demo corpus (see module docstring for the distributions)."""

    seed: int = 7
    n_maps: int = 14
    n_users: int = 40
    plays_per_user: int = 5
    min_duration_s: float = 40.0
    max_duration_s: float = 60.0
    novel_fraction: float = 0.3
    zipf_exponent: float = 1.1
    zip_fraction: float = 0.3


@dataclass
class DemoMap:
    name: str
    version: str
    files: dict[str, bytes]
    difficulties: tuple[str, ...]
    nps: dict[str, float]
    popularity: float
    as_zip: bool


@dataclass
class CorpusUser:
    """A synthetic user of ``robosaber.players.population`` and the (map index, difficulty) pairs played."""

    user: SyntheticUser
    plays: list[tuple[int, str]] = field(default_factory=list)

    @property
    def user_id(self) -> str:
        return self.user.user_id

    @property
    def ability(self) -> float:
        return self.user.ability

    @property
    def skill(self) -> Skill:
        return self.user.skill

    def truth_row(self) -> dict:
        u = self.user
        truth = {
            "skill": dataclasses.asdict(u.skill),
            "trait_positions": u.trait_positions,
            "comfort_nps": u.comfort_nps,
            "activity": u.activity,
        }
        return {"user_id": u.user_id, "ability": u.ability, "skill_json": json.dumps(truth, sort_keys=True), "n_plays": len(self.plays)}


def build_maps(spec: CorpusSpec) -> list[DemoMap]:
    """The corpus maps, deterministic by ``spec.seed``."""
    from robosaber.formats.mapgen import generate_map

    rng = np.random.default_rng(spec.seed)
    out = []
    for i in range(spec.n_maps):
        lo = int(rng.integers(0, 3))
        span = int(rng.integers(2, 4))
        diffs = DIFFICULTY_LADDER[lo : min(lo + span, len(DIFFICULTY_LADDER))]
        scale = float(rng.uniform(0.85, 1.2))
        nps = {d: round(NPS[d] * scale, 2) for d in diffs}
        version = "234"[i % 3]
        bpm = float(rng.choice([100.0, 120.0, 128.0, 140.0, 150.0]))
        files = generate_map(
            spec.seed * 1000 + i,
            difficulties=diffs,
            version=version,
            bpm=bpm,
            duration_s=float(rng.uniform(spec.min_duration_s, spec.max_duration_s)),
            nps=nps,
            njs={d: NJS[d] for d in diffs},
            song_name=f"Robo-Saber demo {i:02d}",
        )
        popularity = 1.0 / (i + 1) ** spec.zipf_exponent
        out.append(DemoMap(f"demo-{i:02d}-v{version}", version, files, tuple(diffs), nps, popularity, rng.random() < spec.zip_fraction))
    n_novel = int(round(spec.novel_fraction * spec.n_maps))
    for m in out[len(out) - n_novel :]:
        m.popularity = 0.0
    return out


def sample_users(spec: CorpusSpec, maps: list[DemoMap]) -> list[CorpusUser]:
    """Users (``robosaber.players.population``) and the plays they choose, deterministic by seed.

    Every difficulty of every map with players is offered to ``choose_maps`` with the map's
    popularity (scaled to plays, so popular maps draw many players); a user plays at most one
    difficulty of a map and at most ``plays_per_user`` maps. Novel maps are never offered.
    """
    offered = [(mi, d) for mi, m in enumerate(maps) if m.popularity > 0 for d in m.difficulties]
    meta = [MapMeta(f"{mi}:{d}", maps[mi].nps[d], 100.0 * maps[mi].popularity) for mi, d in offered]
    out = []
    for k, user in enumerate(population_users(spec.n_users, spec.seed + 1)):
        chosen, seen = [], set()
        for m in choose_maps(user, meta, seed=spec.seed * 7919 + k):
            mi, d = m.map_id.split(":", 1)
            if int(mi) not in seen:
                seen.add(int(mi))
                chosen.append((int(mi), d))
        out.append(CorpusUser(user, chosen[: spec.plays_per_user]))
    return out


def play_and_judge(map_dir: Path, difficulty: str, user: CorpusUser, recording_id: str, seed: int) -> bytes:
    """One play as XROR bytes: scripted motion, judged by the ``game`` rule set."""
    return judged_play(map_dir, difficulty, user, recording_id, seed)[0]


def judged_play(map_dir: Path, difficulty: str, user: CorpusUser, recording_id: str, seed: int) -> tuple[bytes, dict]:
    """One play as (XROR bytes, BOXRR-23 metadata document)."""
    from robosaber.formats.boxrr import metadata_doc
    from robosaber.formats.maps import read_map
    from robosaber.formats.xror import write_xror
    from robosaber.players.player import play
    from robosaber.synthetic.judge import judged_recording
    from robosaber.torchsaber import TorchSaberConfig, score_motion

    bm = read_map(map_dir)
    diff = bm.difficulty(difficulty)
    motion = play(diff, user.skill, seed)
    cfg = dataclasses.replace(TorchSaberConfig.game(), player_height=user.skill.height_m)
    res = score_motion(motion, diff, cfg).to_numpy()
    rec = judged_recording(
        motion,
        diff,
        res,
        map_hash=bm.hash,
        song_name=bm.song_name,
        mapper=bm.mapper,
        recording_id=recording_id,
        user_id=user.user_id,
        height=user.skill.height_m,
        timestamp=1_700_000_000 + seed,
    )
    return write_xror(rec), metadata_doc(rec)

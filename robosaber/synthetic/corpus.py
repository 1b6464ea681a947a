"""The embedded demo corpus: procedural maps and a population of synthetic users who play them.

Everything here is synthetic and says so (maps carry ``_robosaberSynthetic``, recordings
``synthetic=True``). The corpus has the shape the personalised score prediction needs:

* maps: ``n_maps`` procedural maps (``robosaber.formats.mapgen``) cycling through map format v2, v3
  and v4, each with two or three difficulties spanning Easy to ExpertPlus (notes per second and NJS
  rise with difficulty); map popularity follows a Zipf law, and the last ``novel_fraction`` of the
  maps get no players at all;
* users: each has a latent ability ``a ~ Beta(2.2, 2.0)`` in [0, 1]; every skill trait interpolates
  between the novice (a = 0) and expert (a = 1) presets of ``robosaber.players.skill.Skill``
  with its own log-normal jitter (10 %), a height ~ N(1.74, 0.08) m and 10 % left-handed dominance;
* choice: a user plays ``plays_per_user`` (map, difficulty) pairs drawn by popularity, keeping the
  difficulty whose notes per second is closest to what the user can pass (``1 + 7 a`` notes/s,
  noise 0.7), like real players who pick songs they can clear;
* a play: the scripted player's motion, judged by TorchSaber's ``game`` rule set into a recording
  with note events and a stored score reproducible from them (``robosaber.synthetic.judge``).

The truth (each user's ability and skill vector) is returned separately and must never reach the
stages that predict.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from robosaber.players.skill import Skill

DIFFICULTY_LADDER = ("Easy", "Normal", "Hard", "Expert", "ExpertPlus")
NPS = {"Easy": 1.2, "Normal": 2.0, "Hard": 3.2, "Expert": 4.6, "ExpertPlus": 6.2}
NJS = {"Easy": 10.0, "Normal": 12.0, "Hard": 14.0, "Expert": 16.0, "ExpertPlus": 18.0}


@dataclass
class CorpusSpec:
    """Sizes and seeds of a demo corpus (see module docstring for the distributions)."""

    seed: int = 7
    n_maps: int = 14
    n_users: int = 16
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
class SyntheticUser:
    user_id: str
    ability: float
    skill: Skill
    plays: list[tuple[int, str]] = field(default_factory=list)

    def truth_row(self) -> dict:
        return {
            "user_id": self.user_id,
            "ability": self.ability,
            "skill_json": json.dumps(dataclasses.asdict(self.skill), sort_keys=True),
            "n_plays": len(self.plays),
        }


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


def skill_for(ability: float, rng: np.random.Generator, height: float, handedness: str) -> Skill:
    """A skill vector between the novice and expert presets, each trait jittered."""
    lo, hi = Skill.novice(), Skill.expert()
    values = {}
    for f in dataclasses.fields(Skill):
        a, b = getattr(lo, f.name), getattr(hi, f.name)
        if isinstance(a, float) and isinstance(b, float):
            v = a + (b - a) * ability
            values[f.name] = float(v * np.exp(rng.normal(0.0, 0.10))) if v > 0 else float(v)
    values["height_m"] = height
    values["handedness"] = handedness
    return dataclasses.replace(lo, **values)


def sample_users(spec: CorpusSpec, maps: list[DemoMap]) -> list[SyntheticUser]:
    """Users with abilities, skills and the plays they choose (deterministic by seed)."""
    rng = np.random.default_rng(spec.seed + 1)
    weights = np.array([m.popularity for m in maps], dtype=np.float64)
    playable = np.flatnonzero(weights > 0)
    p = weights[playable] / weights[playable].sum()
    users = []
    for u in range(spec.n_users):
        ability = float(rng.beta(2.2, 2.0))
        height = float(np.clip(rng.normal(1.74, 0.08), 1.5, 2.0))
        hand = "left" if rng.random() < 0.1 else "right"
        uid = hashlib.sha1(f"demo-user-{spec.seed}-{u}".encode()).hexdigest()[:16]
        user = SyntheticUser(uid, ability, skill_for(ability, rng, height, hand))
        comfortable = 1.0 + 7.0 * ability + rng.normal(0.0, 0.7)
        n = min(spec.plays_per_user, len(playable))
        for mi in rng.choice(playable, size=n, replace=False, p=p):
            m = maps[int(mi)]
            d = min(m.difficulties, key=lambda name: abs(m.nps[name] - comfortable))
            user.plays.append((int(mi), d))
        users.append(user)
    return users


def play_and_judge(map_dir: Path, difficulty: str, user: SyntheticUser, recording_id: str, seed: int) -> bytes:
    """One play as XROR bytes: scripted motion, judged by the ``game`` rule set."""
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
    return write_xror(rec)

"""Unlimited training pairs for the generator: scripted players on procedural maps (issue 18).

The demo corpus has 58 recordings (49 minutes); the model needs far more judged play, on maps as
dense as real Expert+ ones. :func:`scripted_pairs` streams ``(Motion3p, Difficulty)`` pairs, the
input of :class:`robosaber.generator.WindowStream`: item ``i`` is a procedural map
(:func:`robosaber.formats.mapgen.generate_difficulty_spec`: singles, jumps, streams, crossovers,
bombs, side, crouch and overhead walls, arcs and chains, in the demo style or, for
``styled_share`` of the items, a drawn :class:`~robosaber.formats.mapgen.MapStyle` with real maps'
share of top-layer notes, diagonals and walls, written as a real v2/v3/v4 file and read back
through the map reader) of a difficulty drawn from :attr:`ScriptedDataSpec.difficulties`, with a
density up to ``max_nps`` notes per second, played by a scripted player of a drawn skill and height
(:func:`robosaber.players.player.play`). Every item is deterministic in ``(seed, i)``, so a stream
can be resumed at any index and described exactly by :func:`describe` (what a model card or the
lake records as the training data).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import tempfile
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from robosaber.game.objects import Difficulty
from robosaber.motion.types import Motion3p

#: Notes per second drawn per difficulty (uniform in the range); Expert+ reaches real Expert+
#: densities (7-9 notes/s) and beyond.
NPS_RANGES = {
    "Easy": (1.0, 2.0),
    "Normal": (1.5, 3.0),
    "Hard": (2.5, 4.5),
    "Expert": (4.0, 6.5),
    "ExpertPlus": (5.5, 9.5),
}
NJS_RANGES = {"Easy": (8, 12), "Normal": (10, 14), "Hard": (12, 16), "Expert": (14, 21), "ExpertPlus": (16, 25)}


@dataclass(frozen=True)
class ScriptedDataSpec:
    """What :func:`scripted_pairs` generates (all fields enter :func:`describe`)."""

    seed: int = 0
    difficulties: tuple[str, ...] = ("Easy", "Normal", "Hard", "Expert", "ExpertPlus")
    #: Relative frequency of each difficulty (same order); the hard ones are where the model fails.
    difficulty_weights: tuple[float, ...] = (0.1, 0.15, 0.2, 0.25, 0.3)
    #: Caps every difficulty's drawn density (notes/s).
    max_nps: float = 9.5
    bpm_range: tuple[float, float] = (90.0, 220.0)
    duration_s: float = 40.0
    versions: tuple[str, ...] = ("2", "3", "4")
    #: Scripted skill presets (``robosaber.players.skill.Skill``) and their frequencies.
    skills: tuple[str, ...] = ("expert", "intermediate", "novice")
    skill_weights: tuple[float, ...] = (0.7, 0.2, 0.1)
    #: Player heights (m). The generator has no height input and plays at its ``player_height_m``
    #: (1.5044 m), where the game places the notes for that height: train it there.
    height_range_m: tuple[float, float] = (1.5044, 1.5044)
    #: Share of items placed in a random :class:`~robosaber.formats.mapgen.MapStyle` (real maps'
    #: top-layer notes, diagonals, crossovers, dense and overhead walls) instead of the demo style.
    styled_share: float = 0.6

    def __post_init__(self) -> None:
        if len(self.difficulties) != len(self.difficulty_weights) or len(self.skills) != len(self.skill_weights):
            raise ValueError("ScriptedDataSpec: every choice needs a weight")
        unknown = set(self.difficulties) - set(NPS_RANGES)
        if unknown:
            raise ValueError(f"ScriptedDataSpec: unknown difficulties {sorted(unknown)}")


def describe(spec: ScriptedDataSpec) -> dict:
    """The spec as plain values plus its content hash ``id`` (for provenance)."""
    d = dataclasses.asdict(spec)
    d["nps_ranges"] = {k: NPS_RANGES[k] for k in spec.difficulties}
    d["njs_ranges"] = {k: NJS_RANGES[k] for k in spec.difficulties}
    from robosaber.formats.mapgen import STYLE_VERSION

    # the drawn styles are code, not spec fields: their version keeps two generations of maps apart
    d["style_version"] = STYLE_VERSION
    d["id"] = hashlib.sha1(json.dumps(d, sort_keys=True).encode()).hexdigest()[:16]
    return d


def item_params(spec: ScriptedDataSpec, index: int) -> dict:
    """The drawn parameters of item ``index`` (map seed, difficulty, density, tempo, player)."""
    rng = np.random.default_rng([spec.seed, index, 18])
    w = np.asarray(spec.difficulty_weights, dtype=float)
    name = spec.difficulties[int(rng.choice(len(w), p=w / w.sum()))]
    lo, hi = NPS_RANGES[name]
    sw = np.asarray(spec.skill_weights, dtype=float)
    return {
        "map_seed": int(rng.integers(1 << 31)),
        "difficulty": name,
        "nps": float(min(rng.uniform(lo, hi), spec.max_nps)),
        "njs": float(rng.uniform(*NJS_RANGES[name])),
        "bpm": float(rng.uniform(*spec.bpm_range)),
        "version": str(rng.choice(list(spec.versions))),
        "skill": spec.skills[int(rng.choice(len(sw), p=sw / sw.sum()))],
        "height_m": float(rng.uniform(*spec.height_range_m)),
        "play_seed": int(rng.integers(1 << 31)),
        "style": _item_style(spec, index),
    }


def _item_style(spec: ScriptedDataSpec, index: int) -> dict | None:
    """Item ``index``'s map style as plain values (``None``: the demo style), from its own random
    stream so that the other drawn parameters do not depend on ``styled_share``."""
    from robosaber.formats.mapgen import draw_style

    rng = np.random.default_rng([spec.seed, index, 19])
    if rng.random() >= spec.styled_share:
        return None
    return dataclasses.asdict(draw_style(rng))


def procedural_difficulty(p: dict, duration_s: float) -> Difficulty:
    """The procedural difficulty of :func:`item_params` ``p``, written as map files and read back."""
    from robosaber.formats.mapgen import DEMO_STYLE, MapStyle, generate_difficulty_spec, write_map_files, write_map_folder
    from robosaber.formats.maps import read_map

    st = p.get("style")
    style = DEMO_STYLE if st is None else MapStyle(**{k: tuple(v) if isinstance(v, list) else v for k, v in st.items()})
    spec = generate_difficulty_spec(p["map_seed"], p["difficulty"], version=p["version"], bpm=p["bpm"],
                                    duration_s=duration_s, nps=p["nps"], njs=p["njs"], style=style)
    files = write_map_files([spec], version=p["version"], bpm=p["bpm"], duration_s=duration_s)
    with tempfile.TemporaryDirectory() as tmp:
        folder = write_map_folder(files, Path(tmp) / "map")
        return read_map(folder).difficulty(p["difficulty"])


def held_out_difficulties(spec: ScriptedDataSpec, duration_s: float = 60.0, offset: int = 10_000) -> list[tuple[str, Difficulty]]:
    """One procedural difficulty per name of ``spec.difficulties``, drawn with seed ``spec.seed +
    offset`` (maps the stream of ``spec`` never yields): ``(label, difficulty)``."""
    out = []
    for name in spec.difficulties:
        # the demo style: the held-out set stays the one earlier models were measured on
        vs = dataclasses.replace(spec, seed=spec.seed + offset, difficulties=(name,), difficulty_weights=(1.0,), styled_share=0.0)
        p = item_params(vs, 0)
        out.append((f"procedural-{p['map_seed']}/Standard/{name}", procedural_difficulty(p, duration_s)))
    return out


def scripted_pair(spec: ScriptedDataSpec, index: int) -> tuple[Motion3p, Difficulty, dict]:
    """Item ``index``: ``(motion, difficulty, parameters)``."""
    from robosaber.players.player import play
    from robosaber.players.skill import Skill

    p = item_params(spec, index)
    d = procedural_difficulty(p, spec.duration_s)
    skill = getattr(Skill, p["skill"])(height_m=p["height_m"])
    return play(d, skill, p["play_seed"]), d, p


def scripted_pairs(spec: ScriptedDataSpec, start: int = 0, count: int | None = None) -> Iterator[tuple[Motion3p, Difficulty]]:
    """Pairs ``start, start + 1, ...`` (``count`` of them, or without end)."""
    i = start
    while count is None or i < start + count:
        motion, d, _ = scripted_pair(spec, i)
        yield motion, d
        i += 1


class ScriptedPairs:
    """Re-iterable ``count`` scripted pairs of ``spec`` (generated on the first pass, then kept in
    memory: 40 s plays are about 0.2 MB each), for :class:`robosaber.generator.WindowStream`."""

    def __init__(self, spec: ScriptedDataSpec, count: int) -> None:
        self.spec, self.count = spec, int(count)
        self._cache: list[tuple[Motion3p, Difficulty]] = []

    def __getstate__(self) -> dict:
        d = self.__dict__.copy()
        d["_cache"] = []  # a worker copy regenerates (deterministically)
        return d

    def __len__(self) -> int:
        return self.count

    def __iter__(self) -> Iterator[tuple[Motion3p, Difficulty]]:
        if len(self._cache) == self.count:
            yield from self._cache
            return
        self._cache = []
        for pair in scripted_pairs(self.spec, 0, self.count):
            self._cache.append(pair)
            yield pair


def interleave(a, na: int, b, nb: int) -> Iterator:
    """The ``na`` items of ``a`` and ``nb`` of ``b`` interleaved in proportion, so a shuffle block
    mixes both (``WindowStream`` shuffles within consecutive blocks only)."""
    ia, ib = iter(a), iter(b)
    done_a = done_b = 0
    while done_a < na or done_b < nb:
        if done_b >= nb or (done_a < na and done_a * nb <= done_b * na):
            yield next(ia)
            done_a += 1
        else:
            yield next(ib)
            done_b += 1

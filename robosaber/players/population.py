"""A synthetic population of players and the maps they choose to play.

Distributions (all drawn from ``numpy.random.default_rng``, deterministic in the seed):

* **Latent ability** ``a ~ Normal(0, 1)``.
* **Skill traits.** Each trait ``k`` of :class:`~robosaber.players.skill.Skill` sits at position
  ``s_k = clip(0.5 + 0.3 * (a + e_k), -0.15, 1.2)`` between the novice preset (``s = 0``) and the
  expert preset (``s = 1``), with an independent per-trait deviation ``e_k ~ Normal(0, 0.35)``
  (so ``a = 0`` is about the intermediate preset, ``a = +-1.67`` about expert / novice, and players
  are better at some things than others). Noise-like traits (timing and aim noise, fatigue,
  off-hand noise) interpolate in log space, the others linearly.
* **Height** setting ``Normal(1.74, 0.09)`` m clipped to 1.50-2.00; **handedness** left with
  probability 0.10.
* **Comfort difficulty** (notes per second a player likes and can pass):
  ``log(nps) = log(3.5) + 0.39 * a + Normal(0, 0.15)``, i.e. about 1.6 nps at ``a = -2``, 3.5 at 0,
  7.6 at +2.
* **Activity** (how many maps a player plays): ``1 + NegativeBinomial(r = 1.2, mean 7)``, a long tail.

Map choice (:func:`choose_maps`): a map is *eligible* when its nps is at most ``PASS_FACTOR`` (3.5)
times the player's comfort (players try maps well above their level too, and fail or score badly
on them; only far harder ones are never chosen). Eligible maps are
weighted ``w = (1 + popularity)^POPULARITY_POWER * exp(-(log nps - log comfort)^2 / (2 * 0.9^2))``
and ``min(activity, #eligible)`` of them are drawn without replacement (Gumbel top-k on ``log w``).
With a heavy-tailed popularity (e.g. BeatSaver plays or upvotes) some maps get many players, most
few, and hard or unpopular ones none.
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass, replace
from typing import Any, Mapping, Sequence

import numpy as np

from robosaber.errors import InputError
from robosaber.players.skill import Skill

ABILITY_SD = 1.0
TRAIT_SD = 0.35
TRAIT_SLOPE = 0.3
TRAIT_RANGE = (-0.15, 1.2)
HEIGHT_MEAN_M = 1.74
HEIGHT_SD_M = 0.09
HEIGHT_RANGE_M = (1.5, 2.0)
LEFT_HANDED_P = 0.10
COMFORT_NPS_AT_0 = 3.5
COMFORT_LOG_SLOPE = 0.39
COMFORT_LOG_SD = 0.15
ACTIVITY_MEAN = 8.0
ACTIVITY_R = 1.2
PASS_FACTOR = 3.5
DIFFICULTY_LOG_SD = 0.9
POPULARITY_POWER = 1.0

#: Traits drawn between the presets, and whether they interpolate in log space.
TRAITS: dict[str, bool] = {
    "lookahead_s": False,
    "timing_noise_s": True,
    "timing_bias_s": False,
    "aim_noise_m": True,
    "pre_swing_deg": False,
    "post_swing_deg": False,
    "swing_reach_m": False,
    "swing_snap": False,
    "speed_accuracy": True,
    "max_hand_speed": False,
    "max_hand_accel": False,
    "max_swing_rate_dps": False,
    "fatigue_per_min": True,
    "off_hand_noise": True,
    "rest_after_s": False,
    "read_time_s": True,
    "reaction_s": False,
}


@dataclass(frozen=True)
class SyntheticUser:
    """One synthetic player.

    ``ability``: latent ability (standard-normal units); ``trait_positions``: per trait, the position
    between the novice (0) and expert (1) presets; ``comfort_nps``: preferred map difficulty (notes per
    second); ``activity``: number of maps the player plays.
    """

    user_id: str
    ability: float
    skill: Skill
    trait_positions: dict[str, float]
    comfort_nps: float
    activity: int

    @property
    def height_m(self) -> float:
        return self.skill.height_m

    @property
    def handedness(self) -> str:
        return self.skill.handedness

    def skill_vector(self) -> np.ndarray:
        """The numeric skill traits in :data:`TRAITS` order, plus height (m): a float64 vector."""
        return np.array([getattr(self.skill, k) for k in TRAITS] + [self.skill.height_m], dtype=np.float64)


def skill_at(positions: Mapping[str, float], height_m: float, handedness: str) -> Skill:
    """A :class:`Skill` with each trait at ``positions[trait]`` between the novice (0) and expert (1) presets."""
    lo, hi = Skill.novice(), Skill.expert()
    values: dict[str, Any] = {}
    for name, log in TRAITS.items():
        s = float(positions.get(name, 0.5))
        a, b = float(getattr(lo, name)), float(getattr(hi, name))
        if log and a > 0 and b > 0:
            v = float(np.exp(np.log(a) + s * (np.log(b) - np.log(a))))
        else:
            v = a + s * (b - a)
        values[name] = v
    # Keep extrapolated values physical.
    for name in ("timing_noise_s", "aim_noise_m", "swing_reach_m", "fatigue_per_min", "read_time_s"):
        values[name] = max(values[name], 0.0)
    for name in ("lookahead_s", "max_hand_speed", "max_hand_accel", "max_swing_rate_dps", "rest_after_s", "reaction_s"):
        values[name] = max(values[name], 0.05)
    values["swing_snap"] = max(values["swing_snap"], 1.5)
    values["off_hand_noise"] = max(values["off_hand_noise"], 1.0)
    return replace(Skill(), height_m=float(height_m), handedness=handedness, **values)  # type: ignore[arg-type]


def sample_users(n: int, seed: int) -> list[SyntheticUser]:
    """``n`` synthetic users (see the module doc for the distributions); ids ``synth-<seed>-<i>``."""
    if n < 0:
        raise InputError("sample_users", f"n must be >= 0, got {n}")
    rng = np.random.default_rng(np.random.SeedSequence([int(seed) & 0xFFFFFFFF, 0x5EED]))
    names = list(TRAITS)
    ability = rng.normal(0.0, ABILITY_SD, n)
    dev = rng.normal(0.0, TRAIT_SD, (n, len(names)))
    pos = np.clip(0.5 + TRAIT_SLOPE * (ability[:, None] + dev), *TRAIT_RANGE)
    height = np.clip(rng.normal(HEIGHT_MEAN_M, HEIGHT_SD_M, n), *HEIGHT_RANGE_M)
    left = rng.random(n) < LEFT_HANDED_P
    comfort = COMFORT_NPS_AT_0 * np.exp(COMFORT_LOG_SLOPE * ability + rng.normal(0.0, COMFORT_LOG_SD, n))
    mean_extra = ACTIVITY_MEAN - 1.0
    activity = 1 + rng.negative_binomial(ACTIVITY_R, ACTIVITY_R / (ACTIVITY_R + mean_extra), n)
    users = []
    for i in range(n):
        positions = {k: float(pos[i, j]) for j, k in enumerate(names)}
        skill = skill_at(positions, float(height[i]), "left" if left[i] else "right")
        users.append(
            SyntheticUser(
                user_id=f"synth-{int(seed)}-{i:06d}",
                ability=float(ability[i]),
                skill=skill,
                trait_positions=positions,
                comfort_nps=float(comfort[i]),
                activity=int(activity[i]),
            )
        )
    return users


@dataclass(frozen=True)
class MapMeta:
    """What map choice needs to know about one playable difficulty.

    ``map_id``: any identifier (e.g. ``hash/characteristic/difficulty``); ``nps``: notes per second
    (> 0); ``popularity``: a non-negative count such as plays or upvotes.
    """

    map_id: str
    nps: float
    popularity: float = 0.0


def _meta(item: Any, i: int) -> tuple[float, float]:
    if isinstance(item, Mapping):
        nps, pop = item.get("nps"), item.get("popularity", 0.0)
    else:
        nps, pop = getattr(item, "nps", None), getattr(item, "popularity", 0.0)
    try:
        nps_f, pop_f = float(nps), float(pop)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise InputError("maps_meta", f"item {i} needs numeric 'nps' and 'popularity'") from None
    if not (np.isfinite(nps_f) and nps_f > 0):
        raise InputError("maps_meta", f"item {i}: nps must be > 0, got {nps}")
    if not (np.isfinite(pop_f) and pop_f >= 0):
        raise InputError("maps_meta", f"item {i}: popularity must be >= 0, got {pop}")
    return nps_f, pop_f


def choice_weights(user: SyntheticUser, maps_meta: Sequence[Any]) -> np.ndarray:
    """Unnormalised choice weight of every map for this user (0 for maps it would not pass)."""
    meta = np.array([_meta(m, i) for i, m in enumerate(maps_meta)], dtype=np.float64).reshape(-1, 2)
    nps, pop = meta[:, 0], meta[:, 1]
    eligible = nps <= PASS_FACTOR * user.comfort_nps
    z = (np.log(nps) - np.log(user.comfort_nps)) / DIFFICULTY_LOG_SD
    w = (1.0 + pop) ** POPULARITY_POWER * np.exp(-0.5 * z * z)
    return np.where(eligible, w, 0.0)


def choose_maps(user: SyntheticUser, maps_meta: Sequence[Any], seed: int) -> list[Any]:
    """The maps (items of ``maps_meta``: :class:`MapMeta` or mappings with ``nps`` and ``popularity``)
    this user plays, most wanted first; deterministic in ``seed`` and the user's id."""
    if len(maps_meta) == 0:
        return []
    w = choice_weights(user, maps_meta)
    ok = np.nonzero(w > 0)[0]
    if ok.size == 0:
        return []
    rng = np.random.default_rng([int(seed) & 0xFFFFFFFF, zlib.crc32(user.user_id.encode())])
    keys = np.log(w[ok]) + rng.gumbel(size=ok.size)
    k = min(user.activity, ok.size)
    top = ok[np.argsort(-keys, kind="stable")[:k]]
    return [maps_meta[int(i)] for i in top]


__all__ = ["MapMeta", "SyntheticUser", "TRAITS", "choice_weights", "choose_maps", "sample_users", "skill_at"]

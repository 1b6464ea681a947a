"""Synthetic score data with a known low-rank player x map structure.

For tests, benchmarks and the demo corpus (every report built from it carries a "synthetic data"
banner). The generative model, in a latent "performance" space:

``y[p, m] = skill[p] - difficulty[m] + <u[p], v[m]> + noise``,

with ``rank``-dimensional player and map factors ``u, v``. Map difficulty grows with the map's note
density (notes per second). Scores are ``sigmoid(1.5 + y)`` (a fraction of the maximum score, skewed
towards the top like real plays). Robo-Saber variants are players too: their skill depends on their
lookahead time, physics and hand mass, each variant gets its own latent factor, and each seed adds run
noise, so a larger, more varied population pins down more of each map's factor.
"""

from __future__ import annotations

from dataclasses import dataclass
from itertools import product

import numpy as np
import pyarrow as pa

from robosaber.psp.data import MapSplit


@dataclass(frozen=True)
class SyntheticPSP:
    """Synthetic study: tables in the layouts of :mod:`robosaber.psp.data`, plus ground truth.

    ``maps``: ``map_id, notes_per_second``; ``players``: ``player_id, skill``; ``agents``:
    ``agent_id, lookahead_s, physics, hand_mass_scale, seed`` (one row per run).
    """

    human_scores: pa.Table
    agent_scores: pa.Table
    agents: pa.Table
    maps: pa.Table
    players: pa.Table
    split: MapSplit


def _sigmoid(x: np.ndarray) -> np.ndarray:
    return 1.0 / (1.0 + np.exp(-x))


def synthetic_psp(
    n_players: int = 200,
    n_maps: int = 60,
    n_human_maps: int = 20,
    *,
    rank: int = 3,
    p_play_human_map: float = 0.5,
    p_play_novel_map: float = 0.15,
    noise: float = 0.3,
    seed_noise: float = 0.3,
    lookaheads: tuple[float, ...] = (2.0, 1.5, 1.0, 0.5),
    hand_mass_scales: tuple[float, ...] = (1.0, 20.0),
    n_seeds: int = 5,
    seed: int = 0,
) -> SyntheticPSP:
    """Draw a synthetic study (human maps are maps ``m0 .. m{n_human_maps-1}``)."""
    rng = np.random.default_rng(seed)
    nps = rng.uniform(1.0, 9.0, n_maps)
    difficulty = 0.5 * (nps - 5.0) + 0.4 * rng.standard_normal(n_maps)
    v = rng.standard_normal((n_maps, rank)) / np.sqrt(rank)
    skill = rng.standard_normal(n_players)
    u = 0.8 * rng.standard_normal((n_players, rank))
    map_ids = np.asarray([f"m{i}" for i in range(n_maps)])
    human = np.arange(n_maps) < n_human_maps

    p_play = np.where(human, p_play_human_map, p_play_novel_map)
    plays = rng.random((n_players, n_maps)) < p_play[None, :]
    pi, mi = np.nonzero(plays)
    y = skill[pi] - difficulty[mi] + np.einsum("nr,nr->n", u[pi], v[mi]) + noise * rng.standard_normal(pi.size)
    human_scores = pa.table(
        {
            "player_id": pa.array(pi.astype(np.int64)),
            "map_id": pa.array(map_ids[mi].tolist(), pa.string()),
            "score": pa.array(_sigmoid(1.5 + y)),
        }
    )

    variants = [(la, False, 1.0) for la in lookaheads] + [(la, True, hm) for hm, la in product(hand_mass_scales, lookaheads)]
    agent_rows: dict[str, list] = {"agent_id": [], "lookahead_s": [], "physics": [], "hand_mass_scale": [], "seed": []}
    score_rows: dict[str, list] = {"agent_id": [], "map_id": [], "seed": [], "score": []}
    for _k, (la, physics, hm) in enumerate(variants):
        agent_id = f"{'phys' if physics else 'kin'}-la{la:g}" + (f"-hm{hm:g}" if physics else "")
        a_skill = 1.5 + 0.4 * (la - 2.0) - (0.3 if physics else 0.0) - (0.4 * np.log10(hm) if physics else 0.0)
        a_u = 0.8 * rng.standard_normal(rank)
        for s in range(n_seeds):
            for col, val in zip(agent_rows, (agent_id, la, physics, hm, s)):
                agent_rows[col].append(val)
            ya = a_skill - difficulty + v @ a_u + seed_noise * rng.standard_normal(n_maps)
            score_rows["agent_id"] += [agent_id] * n_maps
            score_rows["map_id"] += map_ids.tolist()
            score_rows["seed"] += [s] * n_maps
            score_rows["score"] += _sigmoid(1.5 + ya).tolist()

    return SyntheticPSP(
        human_scores=human_scores,
        agent_scores=pa.table(score_rows),
        agents=pa.table(agent_rows),
        maps=pa.table({"map_id": map_ids.tolist(), "notes_per_second": nps}),
        players=pa.table({"player_id": np.arange(n_players, dtype=np.int64), "skill": skill}),
        split=MapSplit(human_maps=frozenset(map_ids[human].tolist()), novel_maps=frozenset(map_ids[~human].tolist())),
    )

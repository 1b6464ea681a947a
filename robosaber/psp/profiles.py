"""Predicted scores of player profiles on one map, for map designers.

A profile is a named group of players whose predictions are pooled: e.g. the ten skill deciles of
the human players (grouped by their mean normalised training score, :func:`skill_profiles`) or a
single named player (``{"alice": [human_key("alice-id")]}``).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
import pyarrow as pa

from robosaber.errors import InputError
from robosaber.psp.data import HUMAN
from robosaber.psp.fit import FittedPSP, pairs_table


def skill_profiles(model: FittedPSP, n_groups: int = 10) -> dict[str, list[str]]:
    """Human players split into ``n_groups`` equal-count skill groups, lowest first.

    Skill is a player's mean normalised score over their training rows. Names are
    ``"decile 1" .. "decile 10"`` for ten groups, ``"group i/n"`` otherwise.
    """
    if n_groups < 1:
        raise InputError("skill_profiles", f"n_groups must be >= 1, got {n_groups}")
    players = model.train_player.astype(str)
    human = np.char.startswith(players, HUMAN)
    if not human.any():
        raise InputError("skill_profiles", "the model was trained without human players")
    uniq, inv = np.unique(players[human], return_inverse=True)
    mean_z = np.bincount(inv, weights=model.train_z[human]) / np.bincount(inv)
    if len(uniq) < n_groups:
        raise InputError("skill_profiles", f"{len(uniq)} human players cannot form {n_groups} groups")
    order = np.lexsort((uniq, mean_z))
    groups = np.array_split(order, n_groups)
    name = (lambda i: f"decile {i + 1}") if n_groups == 10 else (lambda i: f"group {i + 1}/{n_groups}")
    return {name(i): uniq[g].tolist() for i, g in enumerate(groups)}


def predict_profiles(model: FittedPSP, map_id: str, profiles: Mapping[str, Sequence[str]]) -> pa.Table:
    """Predicted scores of each profile on ``map_id``.

    Returns ``profile, n_players, predicted_z, predicted_z_sd, predicted_score`` in profile order:
    the mean and sd of the members' normalised predictions and the mean of their predictions mapped
    back to score units (through the training score distribution). ``map_id`` must have been in
    the training rows: a designer's new map enters training through its Robo-Saber scores.
    """
    rows = []
    for name, players in profiles.items():
        players = [str(p) for p in players]
        if not players:
            raise InputError("predict_profiles", f"profile {name!r} has no players")
        pairs = pairs_table(players, [str(map_id)] * len(players))
        z = model.predict_normal(pairs)
        scores = model.normaliser.inverse(z)
        rows.append({"profile": str(name), "n_players": len(players), "predicted_z": float(z.mean()),
                     "predicted_z_sd": float(z.std()), "predicted_score": float(scores.mean())})
    return pa.Table.from_pylist(rows, schema=pa.schema([("profile", pa.string()), ("n_players", pa.int64()),
                                                       ("predicted_z", pa.float64()), ("predicted_z_sd", pa.float64()),
                                                       ("predicted_score", pa.float64())]))

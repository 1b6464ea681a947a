import numpy as np
import pyarrow as pa
import pytest

from robosaber.errors import InputError
from robosaber.psp.evaluate import pearson_r
from robosaber.psp.fit import FitConfig
from robosaber.psp.predictions import PREDICTION_SCHEMA, predict_unseen, skill_deciles
from robosaber.psp.synthetic import synthetic_psp

QUICK = FitConfig(epochs=60, lr=1e-2)


@pytest.fixture(scope="module")
def study():
    return synthetic_psp(n_players=40, n_maps=16, n_human_maps=6, n_seeds=2, seed=3)


def test_skill_deciles_rank_players_by_their_scores():
    scores = pa.table({"player_id": ["a", "a", "b", "c", "d", "e"], "score": [0.1, 0.3, 0.9, 0.5, 0.7, 0.2]})
    t = skill_deciles(scores, n_groups=5)
    assert t.column("player_id").to_pylist() == ["a", "e", "c", "d", "b"]  # weakest first
    assert t.column("skill_decile").to_pylist() == [1, 2, 3, 4, 5]
    assert t.column("n_scores").to_pylist() == [2, 1, 1, 1, 1]
    ten = skill_deciles(pa.table({"player_id": [str(i) for i in range(20)], "score": np.linspace(0, 1, 20)}))
    assert ten.column("skill_decile").to_pylist() == [k for k in range(1, 11) for _ in range(2)]
    sub = skill_deciles(scores, n_groups=2, players=["b", "a", "d"])
    assert sub.column("player_id").to_pylist() == ["a", "d", "b"] and sub.column("skill_decile").to_pylist() == [1, 1, 2]
    with pytest.raises(InputError):
        skill_deciles(scores, n_groups=0)
    with pytest.raises(InputError):
        skill_deciles(scores, players=["nobody"])


def test_predict_unseen_covers_every_untrained_pair_in_score_units(study):
    pred = predict_unseen(study.human_scores, study.agent_scores, study.split, QUICK, fit_seeds=(0, 1))
    assert pred.schema == PREDICTION_SCHEMA
    h = study.human_scores.to_pylist()
    trained = {(str(r["player_id"]), r["map_id"]) for r in h if r["map_id"] in study.split.human_maps}
    players = {p for p, _ in trained}
    maps = study.split.human_maps | study.split.novel_maps
    keys = list(zip(pred.column("player_id").to_pylist(), pred.column("map_id").to_pylist()))
    assert len(keys) == len(set(keys)) == len(players) * len(maps) - len(trained)
    assert not set(keys) & trained and {p for p, _ in keys} == players
    rows = pred.to_pylist()
    assert all((r["map_split"] == "human") == (r["map_id"] in study.split.human_maps) for r in rows)
    # de-normalised into the range of the training scores (fractions of the maximum)
    lo = min(study.agent_scores.column("score").to_pylist() + [r["score"] for r in h])
    assert all(lo - 1e-9 <= r["predicted_score"] <= 1.0 for r in rows)
    # monotone in z: the inverse map keeps the order of the normal-space predictions
    z, s = np.array(pred.column("predicted_z").to_pylist()), np.array(pred.column("predicted_score").to_pylist())
    assert np.all(np.diff(s[np.argsort(z)]) >= -1e-12)
    # held-out truth: observed only on novel maps the player played, and predictions follow it
    obs = {(str(r["player_id"]), r["map_id"]): r["score"] for r in h if r["map_id"] in study.split.novel_maps}
    assert {k for k, r in zip(keys, rows) if r["observed_score"] is not None} == set(obs) & set(keys)
    seen = [(r["predicted_score"], r["observed_score"]) for r in rows if r["observed_score"] is not None]
    assert pearson_r(*np.array(seen).T) > 0.3


def test_predict_unseen_needs_fit_seeds(study):
    with pytest.raises(InputError):
        predict_unseen(study.human_scores, study.agent_scores, study.split, QUICK, fit_seeds=())

import numpy as np
import pyarrow as pa
import pytest
import torch

from robosaber.errors import InputError
from robosaber.psp.baselines import global_mean, map_agent_mean, player_mean
from robosaber.psp.data import agent_key, human_key, split_maps, target_pairs, training_rows
from robosaber.psp.evaluate import evaluate, evaluate_rows, pearson_r, standard_error
from robosaber.psp.fit import FitConfig, fit, fit_predict
from robosaber.psp.synthetic import synthetic_psp

FAST = FitConfig(epochs=300, lr=1e-2)


@pytest.fixture(scope="module")
def study():
    return synthetic_psp(n_players=80, n_maps=30, n_human_maps=10, seed=1)


@pytest.fixture(scope="module")
def prepared(study):
    train = training_rows(study.human_scores, study.agent_scores, study.split)
    return train, target_pairs(study.human_scores, study.split, train)


def test_training_rows_follow_the_split(study, prepared):
    train, targets = prepared
    rows = train.to_pylist()
    humans = [r for r in rows if r["source"] == "human"]
    agents = [r for r in rows if r["source"] == "agent"]
    assert humans and agents
    assert {r["map"] for r in humans} <= study.split.human_maps
    assert all(r["player"].startswith("human:") for r in humans)
    # 12 variants x 30 maps, seeds averaged into one row each
    assert len(agents) == 12 * 30
    assert {r["map"] for r in agents} == study.split.human_maps | study.split.novel_maps
    assert set(targets.column("map").to_pylist()) <= study.split.novel_maps
    assert set(targets.column("player").to_pylist()) <= {r["player"] for r in humans}
    sep = training_rows(study.human_scores, study.agent_scores, study.split, seeds="separate")
    assert sep.num_rows == len(humans) + 12 * 30 * 5


def test_seed_average_is_the_mean_of_runs():
    human = {"player_id": [1, 2], "map_id": ["a", "a"], "score": [0.5, 0.7]}
    agent = {"agent_id": ["k", "k", "k"], "map_id": ["a", "a", "b"], "seed": [0, 1, 0], "score": [0.2, 0.4, 0.9]}
    split = split_maps(human, n_human_maps=1, all_maps=["a", "b"])
    assert split.human_maps == {"a"} and split.novel_maps == {"b"}
    rows = {(r["player"], r["map"]): r["score"] for r in training_rows(human, agent, split).to_pylist()}
    assert rows[(agent_key("k"), "a")] == pytest.approx(0.3)
    assert rows[(agent_key("k"), "b")] == pytest.approx(0.9)
    assert rows[(human_key(2), "a")] == pytest.approx(0.7)


def test_split_prefers_maps_with_many_players():
    human = {"player_id": [1, 2, 3, 1, 1], "map_id": [9, 9, 9, 8, 8], "score": [1.0] * 5}
    split = split_maps(human, n_human_maps=1)
    assert split.human_maps == {"9"} and split.novel_maps == {"8"}


def test_missing_columns_raise_input_error(study):
    with pytest.raises(InputError, match="human_scores.*missing"):
        training_rows({"player_id": [1], "score": [1.0]}, study.agent_scores, study.split)
    with pytest.raises(InputError, match="non-finite"):
        training_rows({"player_id": [1], "map_id": ["m0"], "score": [float("nan")]}, study.agent_scores, study.split)


def test_fit_is_seeded_and_leaves_global_rng_alone(prepared):
    train, targets = prepared
    torch.manual_seed(123)
    before = torch.rand(1)
    torch.manual_seed(123)
    a = fit_predict(train, targets, FitConfig(epochs=20, lr=1e-2), seed=3)
    assert torch.rand(1) == before
    b = fit_predict(train, targets, FitConfig(epochs=20, lr=1e-2), seed=3)
    c = fit_predict(train, targets, FitConfig(epochs=20, lr=1e-2), seed=4)
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a, c)


def test_model_beats_global_mean_on_held_out_pairs(prepared):
    train, targets = prepared
    ev, truth, _ = evaluate_rows(train, targets, FAST, fit_seeds=(0, 1))
    base = evaluate_rows(train, targets, FAST, fit_seeds=(0,), predictor=global_mean)[0]
    assert base.mse == pytest.approx(np.mean((truth - truth.mean()) ** 2), abs=0.1)
    assert ev.mse < 0.6 * base.mse
    assert ev.pearson_r > 0.6
    # the personalised model also beats both non-personalised baselines
    for predictor in (player_mean, map_agent_mean):
        assert ev.mse < evaluate_rows(train, targets, FAST, fit_seeds=(0,), predictor=predictor)[0].mse


def test_standard_errors_come_from_repeated_fits(study):
    ev = evaluate(study.human_scores, study.agent_scores, study.split, FitConfig(epochs=60, lr=1e-2), fit_seeds=(0, 1, 2))
    assert ev.n_fits == 3 and len(ev.per_fit_mse) == 3
    assert ev.mse == pytest.approx(np.mean(ev.per_fit_mse))
    assert ev.mse_se == pytest.approx(np.std(ev.per_fit_mse, ddof=1) / np.sqrt(3))
    assert ev.mse_se > 0
    assert ev.pearson_r_se == pytest.approx(standard_error(ev.per_fit_r))
    assert standard_error([0.5]) == 0.0


def test_predict_scores_map_back_to_score_units(prepared):
    train, targets = prepared
    model = fit(train, FitConfig(epochs=100, lr=1e-2), seed=0)
    scores = model.predict_scores(targets)
    lo, hi = pc_minmax(train)
    assert np.all((scores >= lo) & (scores <= hi))
    assert pearson_r(scores, model.predict_normal(targets)) > 0.95
    assert len(model.history) == 100 and model.history[-1] < model.history[0]


def pc_minmax(train):
    s = train.column("score").to_numpy()
    return s.min(), s.max()


def test_early_stopping_keeps_best_weights(prepared):
    train, _ = prepared
    model = fit(train, FitConfig(epochs=2000, lr=5e-2, early_stopping_patience=10), seed=0)
    assert len(model.history) < 2000
    assert model.best_epoch == len(model.history) - 1 - 10


def test_thread_setting_is_restored(prepared):
    train, targets = prepared
    before = torch.get_num_threads()
    fit_predict(train, targets, FitConfig(epochs=2, threads=1), seed=0)
    assert torch.get_num_threads() == before
    with pytest.raises(InputError):
        FitConfig(threads=0)


def test_unknown_players_raise(prepared):
    train, _ = prepared
    model = fit(train, FitConfig(epochs=5), seed=0)
    with pytest.raises(InputError, match="player unseen"):
        model.predict_normal(pa.table({"player": ["human:nobody"], "map": ["m0"]}))


def test_extra_categorical_field(prepared):
    train, targets = prepared
    kind = pa.array([p.split(":")[0] for p in train.column("player").to_pylist()])
    cfg = FitConfig(epochs=50, lr=1e-2, fields=("player", "map", "kind"))
    model = fit(train.append_column("kind", kind), cfg, seed=0)
    assert model.model.field_dims == (len(model.vocab["player"]), len(model.vocab["map"]), 2)
    pairs = targets.append_column("kind", pa.array(["human"] * targets.num_rows))
    assert model.predict_normal(pairs).shape == (targets.num_rows,)

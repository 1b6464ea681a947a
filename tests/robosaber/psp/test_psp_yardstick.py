"""The DeepFM's linear-yardstick offset: player mean + slope x agents' map effect + blended residual."""

import numpy as np
import pyarrow as pa
import pytest
import torch

from robosaber.psp import protocol as P
from robosaber.psp.baselines import player_mean, player_plus_agent_map
from robosaber.psp.data import agent_key, human_key, training_rows
from robosaber.psp.deepfm import DeepFM, fm_pairwise
from robosaber.psp.fit import FitConfig, _halve_by_map, agent_map_effect, cv_shrink, fit, ls_slope
from robosaber.psp.synthetic import synthetic_psp

QUICK = FitConfig(epochs=300, lr=1e-2, weight_decay=1e-4, early_stopping_patience=40, validation_fraction=0.3)


def _table(rows):
    return pa.table({k: [r[i] for r in rows] for i, k in enumerate(("player", "map", "score", "source"))})


def test_agent_map_effect_slope_and_shrinkage():
    maps = np.asarray(["a", "a", "b", "b", "a"], dtype=object)
    z = np.array([1.0, 3.0, -1.0, 0.0, 9.0])
    human = np.array([False, False, False, False, True])
    eff = agent_map_effect(maps, z, human)
    assert eff == pytest.approx({"a": 2.0 - 0.75, "b": -0.5 - 0.75})  # agent means minus their centre
    assert agent_map_effect(maps, z, np.ones(5, dtype=bool)) == {}
    e, r = np.array([1.0, -1.0, 2.0]), np.array([0.5, -0.5, 1.0])
    assert ls_slope(e, r) == pytest.approx(0.5) and ls_slope(np.zeros(3), r) == 0.0
    # one slope on every map: the other maps predict each map's residuals exactly, no shrinkage
    assert cv_shrink(e, r, np.asarray(["a", "b", "c"])) == pytest.approx(1.0)
    # the other maps' slope has the wrong sign everywhere: shrunk to nothing
    assert cv_shrink(np.array([1.0, 1.0, 1.0]), np.array([1.0, -1.0, 0.0]), np.asarray(["a", "b", "c"])) == 0.0
    assert cv_shrink(e, r, np.asarray(["a", "a", "a"])) == 0.0  # a single map cannot be cross-validated


def test_yardstick_predicts_the_agents_map_effect_on_a_novel_map():
    dev = {"a": -1.0, "b": 0.0, "c": 1.0, "d": 2.0}
    rows = [(human_key(p), m, skill + 0.05 * dev[m], "human") for p, skill in ((1, 0.3), (2, 0.6), (3, 0.5))
            for m in "abc"]
    rows += [(agent_key(k), m, 0.5 + 0.1 * d + 0.01 * k, "agent") for k in range(3) for m, d in dev.items()]
    train = _table(rows)
    model = fit(train, FitConfig(epochs=5, yardstick_shrink=False), seed=0)
    pairs = pa.table({"player": [human_key(1)] * 2, "map": ["a", "d"]})
    np.testing.assert_allclose(model.offset_of(pairs), player_plus_agent_map(train, pairs), atol=1e-9)
    lin = model.offset_of(pairs) - player_mean(train, pairs)
    assert lin[1] > 0 > lin[0]  # novel map d, the agents' easiest, is predicted above the player's mean
    assert model.yardstick.slope > 0 and agent_key(0) in model.yardstick.agents
    off = fit(train, FitConfig(epochs=5, yardstick=False), seed=0)
    np.testing.assert_allclose(off.offset_of(pairs), player_mean(train, pairs), atol=1e-9)


def test_blend_maps_are_disjoint_from_the_early_stopping_maps():
    maps = np.asarray(list("aabbccdd"), dtype=object)
    stop, blend = _halve_by_map(np.arange(8), maps, np.random.default_rng(0))
    assert set(stop) | set(blend) == set(range(8))
    assert not {maps[i] for i in stop} & {maps[i] for i in blend} and len({maps[i] for i in blend}) == 2
    one = np.array([0, 1])
    assert [a.tolist() for a in _halve_by_map(one, maps, np.random.default_rng(0))] == [[0, 1], [0, 1]]


@pytest.fixture(scope="module")
def world():
    """Agents that see the map effect (rank-1 factors, little seed noise), and the same agents with
    their map labels shuffled."""
    st = synthetic_psp(n_players=50, n_maps=20, n_human_maps=12, rank=1, noise=0.15, seed_noise=0.1, n_seeds=1,
                       p_play_human_map=0.5, p_play_novel_map=0.35, seed=8)
    cfg = P.ProtocolConfig(n_splits=2, fit_seeds=(0,), n_boot=300)
    splits = P.repeated_splits(st.human_scores, st.maps.column("map_id").to_pylist(), cfg)
    return st, splits, cfg


def test_fit_keeps_a_slope_and_blend_only_where_the_agents_see_the_maps(world):
    st, splits, _ = world
    real = fit(training_rows(st.human_scores, st.agent_scores, splits[0]), QUICK, seed=0)
    shuffled_scores = P.shuffle_agent_maps(st.agent_scores, seed=0)
    shuffled = fit(training_rows(st.human_scores, shuffled_scores, splits[0]), QUICK, seed=0)
    assert 0.0 <= real.blend <= 1.0 and 0.0 <= shuffled.blend <= 1.0
    assert real.yardstick.slope > 0.2 and real.yardstick.shrink > 0.5
    assert abs(shuffled.yardstick.slope) < 0.25 * real.yardstick.slope


def test_model_beats_the_player_mean_and_falls_back_to_it_when_shuffled(world):
    st, splits, cfg = world
    methods = [P.Method(P.REFERENCE, player_mean, deterministic=True), P.Method("DeepFM"),
               P.Method("shuffled", shuffle=True)]
    res = P.run_study(st.human_scores, st.agent_scores, splits, methods, QUICK, fit_seeds=cfg.fit_seeds)
    rows = {(r["configuration"], r["metric"]): r for r in P.summarise(res, "baselines", cfg).to_pylist()}
    assert rows[("DeepFM", "mse_ratio_to_reference")]["value"] < 0.9
    assert rows[("DeepFM", "mse_minus_reference")]["ci_high"] < 0
    assert 0.9 < rows[("shuffled", "mse_ratio_to_reference")]["value"] < 1.15
    assert rows[("shuffled", "mse_minus_reference")]["ci_high"] >= -1e-9  # no better than the player mean


def test_untrained_deep_part_is_zero():
    # the zero-initialised deep head: an untrained network is its FM term only (first order is zero too)
    model = DeepFM([6, 4], embed_dim=4).eval()
    x = torch.tensor([[0, 0], [5, 3], [2, 1]])
    with torch.no_grad():
        torch.testing.assert_close(model(x), fm_pairwise(model.field_embeddings(x)))

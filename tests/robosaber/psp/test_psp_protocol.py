from dataclasses import replace

import numpy as np
import pyarrow as pa
import pytest

from robosaber.psp import protocol as P
from robosaber.psp.baselines import BASELINES, player_mean, player_plus_agent_map, player_plus_true_map
from robosaber.psp.data import agent_key, human_key, training_rows
from robosaber.psp.evaluate import truth_scale
from robosaber.psp.fit import FitConfig, fit
from robosaber.psp.synthetic import synthetic_psp

QUICK = FitConfig(epochs=400, lr=1e-2, weight_decay=1e-4, early_stopping_patience=60)


def _human(rows):
    return pa.table({"player_id": [r[0] for r in rows], "map_id": [r[1] for r in rows], "score": [float(r[2]) for r in rows]})


def test_repeated_splits_hold_out_whole_songs_and_differ():
    rows = [(p, f"song{s}|Standard/{d}", 0.5) for p in range(4) for s in range(6) for d in ("Hard", "Expert")]
    cfg = P.ProtocolConfig(n_splits=5, held_out_fraction=0.34, seed=3)
    splits = P.repeated_splits(_human(rows), ["never|Standard/Easy"], cfg)
    assert len(splits) == 5
    for sp in splits:
        assert not sp.human_maps & sp.novel_maps
        held = {P.map_group(m) for m in sp.novel_maps} - {"never"}
        assert len(held) == 2  # round(0.34 * 6) songs, both difficulties of each
        assert all(f"{g}|Standard/{d}" in sp.novel_maps for g in held for d in ("Hard", "Expert"))
        assert "never|Standard/Easy" in sp.novel_maps
    assert len({sp.novel_maps for sp in splits}) > 1
    assert P.repeated_splits(_human(rows), [], cfg) == P.repeated_splits(_human(rows), [], cfg)


def test_shuffle_keeps_each_agents_scores_and_breaks_the_map_link():
    agent = pa.table({"agent_id": ["a"] * 4 + ["b"] * 4, "map_id": ["m0", "m1", "m2", "m3"] * 2, "seed": [0] * 8,
                      "score": [0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8]})
    out = P.shuffle_agent_maps(agent, seed=1)
    got = {(a, m): s for a, m, s in zip(*(out.column(c).to_pylist() for c in ("agent_id", "map_id", "score")))}
    assert sorted(got) == sorted(zip(agent.column("agent_id").to_pylist(), agent.column("map_id").to_pylist()))
    relabel = dict(zip(agent.column("map_id").to_pylist()[:4], out.column("map_id").to_pylist()[:4]))
    assert relabel != {m: m for m in relabel}
    # one permutation for every agent: agent b's scores move with agent a's
    assert out.column("map_id").to_pylist()[:4] == out.column("map_id").to_pylist()[4:]


def test_truth_scale_is_the_human_training_scores_whatever_the_agents():
    st = synthetic_psp(n_players=30, n_maps=12, n_human_maps=6, n_seeds=1, seed=4)
    few = st.agent_scores.filter(pa.compute.equal(st.agent_scores.column("agent_id"), "kin-la2"))
    a = truth_scale(training_rows(st.human_scores, st.agent_scores, st.split))
    b = truth_scale(training_rows(st.human_scores, few, st.split))
    probe = np.linspace(0.05, 0.95, 17)
    np.testing.assert_array_equal(a.transform(probe), b.transform(probe))
    humans = training_rows(st.human_scores, few, st.split).filter(pa.compute.equal(pa.compute.field("source"), "human"))
    np.testing.assert_allclose(np.sort(a.transform(humans.column("score").to_numpy())).mean(), 0.0, atol=1e-9)


def _result(se_by_method: dict[str, np.ndarray], players, maps) -> P.StudyResult:
    n = len(players)
    recs = {"split": [], "method": [], "player": [], "map": [], "truth_z": [], "pred_z": [], "sq_err": []}
    for name, se in se_by_method.items():
        recs["split"] += [0] * n
        recs["method"] += [name] * n
        recs["player"] += list(players)
        recs["map"] += list(maps)
        recs["truth_z"] += [0.0] * n
        recs["pred_z"] += np.sqrt(se).tolist()
        recs["sq_err"] += se.tolist()
    res = P.StudyResult(pa.table(recs), list(se_by_method), 1)
    res.fit_mse = {k: [float(v.mean())] for k, v in se_by_method.items()}
    res.fit_r = {k: [float("nan")] for k in se_by_method}
    return res


def test_paired_bootstrap_interval_of_a_difference():
    rng = np.random.default_rng(0)
    players = [f"p{i % 20}" for i in range(200)]
    maps = [f"m{i % 13}" for i in range(200)]
    ref = rng.exponential(1.0, 200)
    res = _result({P.REFERENCE: ref, "same": ref.copy(), "better": 0.6 * ref, "noisy": np.abs(ref + rng.normal(0, 0.5, 200))}, players, maps)
    rows = {(r["configuration"], r["metric"]): r for r in P.summarise(res, "t", P.ProtocolConfig(n_boot=400)).to_pylist()}
    same = rows[("same", "mse_minus_reference")]
    assert same["value"] == 0.0 and same["ci_low"] == 0.0 and same["ci_high"] == 0.0
    better = rows[("better", "mse_minus_reference")]
    assert better["value"] == pytest.approx(-0.4 * ref.mean()) and better["ci_high"] < 0
    assert rows[("better", "mse_ratio_to_reference")]["ci_low"] == pytest.approx(0.6)
    noisy = rows[("noisy", "mse_minus_reference")]
    assert noisy["ci_low"] < noisy["value"] < noisy["ci_high"]
    mse = rows[(P.REFERENCE, "mse")]
    assert mse["ci_low"] < ref.mean() < mse["ci_high"] and (P.REFERENCE, "mse_minus_reference") not in rows
    assert "beats" in P.verdict(P.summarise(_result({P.REFERENCE: ref, "DeepFM": 0.5 * ref}, players, maps), "t"))
    assert "does NOT beat" in P.verdict(P.summarise(_result({P.REFERENCE: ref, "DeepFM": 0.95 * ref}, players, maps), "t"))


def test_headroom_oracle_is_leave_one_out():
    train = pa.table({"player": [human_key(1), human_key(2), human_key(3)], "map": ["a", "a", "a"], "score": [0.2, 0.5, 0.8],
                      "source": ["human"] * 3})
    targets = pa.table({"player": [human_key(1), human_key(2), human_key(3)], "map": ["b", "b", "c"]})
    base = player_mean(train, targets)
    truth = base + np.array([1.0, 3.0, 5.0])
    got = player_plus_true_map(train, targets, truth)
    # player 1 gets player 2's residual on b and vice versa; alone on c, player 3 gets none
    np.testing.assert_allclose(got - base, [3.0, 1.0, 0.0])


def test_player_plus_agent_map_recovers_the_slope():
    rows = []
    dev = {"a": -1.0, "b": 0.0, "c": 1.0, "d": 2.0}
    for p, skill in ((1, 0.3), (2, 0.6)):
        for m in "abc":
            rows.append((human_key(p), m, skill + 0.05 * dev[m], "human"))
    for m, d in dev.items():
        rows.append((agent_key("k"), m, 0.5 + 0.1 * d, "agent"))
    train = pa.table({k: [r[i] for r in rows] for i, k in enumerate(("player", "map", "score", "source"))})
    pred = player_plus_agent_map(train, pa.table({"player": [human_key(1), human_key(1)], "map": ["a", "d"]}))
    base = player_mean(train, pa.table({"player": [human_key(1)], "map": ["a"]}))[0]
    assert pred[1] - base > 0 > pred[0] - base  # the map the agents found easiest is predicted best


def test_offset_model_with_heavy_decay_is_its_linear_part():
    st = synthetic_psp(n_players=30, n_maps=12, n_human_maps=6, n_seeds=1, seed=5)
    train = training_rows(st.human_scores, st.agent_scores, st.split)
    pairs = pa.table({"player": [human_key(i) for i in range(5)], "map": ["m8"] * 5})
    heavy = FitConfig(epochs=300, lr=1e-2, weight_decay=50.0, offset=True)
    plain = fit(train, replace(heavy, yardstick=False), seed=0)
    np.testing.assert_allclose(plain.predict_normal(pairs), player_mean(train, pairs), atol=0.05)
    # with the linear-yardstick offset (default) and no shrinkage it is the linear baseline
    yard = fit(train, replace(heavy, yardstick_shrink=False), seed=0)
    np.testing.assert_allclose(yard.predict_normal(pairs), player_plus_agent_map(train, pairs), atol=0.05)
    np.testing.assert_allclose(yard.offset_of(pairs), player_plus_agent_map(train, pairs), atol=1e-9)
    assert yard.yardstick.slope > 0  # the agents' map effect carries over to the humans


def test_validation_holds_out_human_maps_only():
    from robosaber.psp.fit import _validation_split

    maps = np.asarray(["a", "a", "b", "b", "c", "a", "b"], dtype=object)
    human = np.array([True, True, True, True, True, False, False])
    tr, va = _validation_split(FitConfig(validation_fraction=0.34), np.random.default_rng(0), 7, maps, human)
    assert set(tr) | set(va) == set(range(7)) and not set(tr) & set(va)
    assert human[va].all() and len({maps[i] for i in va}) == 1
    assert {5, 6} <= set(tr)  # agent rows on held-out maps stay in training


@pytest.fixture(scope="module")
def study_rows():
    """A study with a real map effect the agents see (rank-1 factors, little seed noise)."""
    st = synthetic_psp(n_players=60, n_maps=24, n_human_maps=12, rank=1, noise=0.15, seed_noise=0.1, n_seeds=1,
                       p_play_human_map=0.5, p_play_novel_map=0.35, seed=6)
    cfg = P.ProtocolConfig(n_splits=2, fit_seeds=(0,), n_boot=300)
    splits = P.repeated_splits(st.human_scores, st.maps.column("map_id").to_pylist(), cfg)
    res = P.run_study(st.human_scores, st.agent_scores, splits, P.baseline_methods(BASELINES), QUICK, fit_seeds=cfg.fit_seeds)
    return res, P.summarise(res, "baselines", cfg)


def test_study_beats_the_player_mean_only_with_the_true_map_link(study_rows):
    res, table = study_rows
    rows = {(r["configuration"], r["metric"]): r for r in table.to_pylist()}
    assert set(res.methods) >= {"DeepFM", P.REFERENCE, "global mean", "per-map agent mean"}
    deepfm = rows[("DeepFM", "mse_minus_reference")]
    shuffled = rows[("DeepFM, agent scores shuffled across maps", "mse_minus_reference")]
    headroom = rows[("headroom: player mean + true held-out map mean", "mse_minus_reference")]
    assert deepfm["ci_high"] < 0
    assert shuffled["value"] > deepfm["value"] and shuffled["ci_high"] > 0
    assert headroom["value"] < 0
    assert all(r["n_splits"] == 2 and r["n_pairs"] > 50 for r in table.to_pylist())
    sc = P.scatter_table(res)
    assert sc.num_rows == int(np.sum(np.asarray(res.pairs.column("split").to_pylist()) == 0)) // len(res.methods)


def test_select_methods_renames_and_keeps_fits(study_rows):
    res, _ = study_rows
    sub = P.select_methods(res, {P.REFERENCE: P.REFERENCE, "+ seeds": "DeepFM"})
    assert sub.methods == [P.REFERENCE, "+ seeds"] and sub.fit_mse["+ seeds"] == res.fit_mse["DeepFM"]
    assert set(sub.pairs.column("method").to_pylist()) == {P.REFERENCE, "+ seeds"}

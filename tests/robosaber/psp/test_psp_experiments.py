
import numpy as np
import pyarrow as pa
import pytest
from psp_tables import one_split_tables

from robosaber.errors import InputError
from robosaber.psp import protocol as P
from robosaber.psp.data import select_agent_runs, training_rows
from robosaber.psp.experiments import default_ablation_steps
from robosaber.psp.fit import FitConfig, fit
from robosaber.psp.plots import plot_ablation, plot_embedding_sweep, plot_scatter
from robosaber.psp.profiles import predict_profiles, skill_profiles
from robosaber.psp.synthetic import synthetic_psp

QUICK = FitConfig(epochs=40, lr=1e-2)
PNG = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def study():
    return synthetic_psp(n_players=60, n_maps=24, n_human_maps=8, n_seeds=2, seed=2)


def test_default_ablation_steps_select_the_paper_populations(study):
    steps = default_ablation_steps(study.agents)
    assert [s.name for s in steps] == ["1 kinematic", "+ lookahead", "+ physics", "+ hand mass", "+ seeds"]
    selected = [select_agent_runs(study.agents, s.predicate) for s in steps]
    variants = [len(set(t.column("agent_id").to_pylist())) for t in selected]
    assert variants == [1, 4, 8, 12, 12]  # 4 kinematic + 4 physics + 4 heavy-hand physics
    assert [t.num_rows for t in selected] == [1, 4, 8, 12, 24]  # first seed only until "+ seeds"
    assert selected[0].column("agent_id").to_pylist() == ["kin-la2"]


@pytest.fixture(scope="module")
def protocol_tables(study):
    """The Fig. 6 ablation, the Fig. 13 sweep and the baselines on one protocol split, with its scatter."""
    return one_split_tables(study, QUICK, (2, 8))


def test_ablation_rows(protocol_tables):
    ablation = protocol_tables[0]
    assert ablation.schema == P.METRICS_SCHEMA
    rows = {(r["configuration"], r["metric"]): r for r in ablation.to_pylist()}
    steps = ["1 kinematic", "+ lookahead", "+ physics", "+ hand mass", "+ seeds"]
    assert list(dict.fromkeys(c for c, _ in rows)) == [P.REFERENCE, *steps]
    for step in steps:  # every step on the reference's scale, with its paired difference
        mse, diff = rows[(step, "mse")], rows[(step, "mse_minus_reference")]
        assert mse["n_fits"] == 2 and mse["n_pairs"] > 0 and mse["n_splits"] == 1
        assert np.isfinite(mse["value"]) and mse["standard_error"] >= 0
        assert diff["value"] == pytest.approx(mse["value"] - rows[(P.REFERENCE, "mse")]["value"])


def test_sweep_baselines_scatter_and_plots(protocol_tables, tmp_path):
    ablation, sweep, base, scatter = protocol_tables
    assert sweep.column("configuration").to_pylist() == ["2", "2", "8", "8"]
    configs = list(dict.fromkeys(base.column("configuration").to_pylist()))
    assert configs == ["global mean", "per-player mean", "per-map agent mean", "player mean + agent map effect", "DeepFM",
                       "DeepFM, agent scores shuffled across maps"]
    gm = {r["metric"]: r for r in base.to_pylist() if r["configuration"] == "global mean"}
    assert gm["mse"]["standard_error"] == 0.0 and np.isnan(gm["pearson_r"]["value"])  # constant prediction: r undefined
    assert scatter.column_names == ["player", "map", "predicted", "truth"]
    assert scatter.num_rows == sweep.column("n_pairs")[0].as_py()
    r = float(scatter.schema.metadata[b"pearson_r"])
    assert -1 <= r <= 1
    for path in (plot_scatter(scatter, tmp_path / "fig5.png"), plot_ablation(ablation, tmp_path / "fig6.png"),
                 plot_embedding_sweep(sweep, tmp_path / "fig13.png")):
        data = path.read_bytes()
        assert data.startswith(PNG) and len(data) > 5000
    with pytest.raises(InputError, match="no rows with metric"):
        plot_ablation(ablation.filter(pa.compute.equal(ablation.column("metric"), "mse")), tmp_path / "x.png",
                      metric="pearson_r")


def test_profiles(study):
    train = training_rows(study.human_scores, study.agent_scores, study.split)
    model = fit(train, FitConfig(epochs=200, lr=1e-2), seed=0)
    deciles = skill_profiles(model)
    assert list(deciles) == [f"decile {i}" for i in range(1, 11)]
    members = [p for ps in deciles.values() for p in ps]
    assert len(members) == len(set(members)) == len({p for p in train.column("player").to_pylist() if p.startswith("human:")})
    novel = sorted(study.split.novel_maps)[0]
    table = predict_profiles(model, novel, {**deciles, "named": [deciles["decile 10"][0]]})
    rows = table.to_pylist()
    assert [r["profile"] for r in rows][-1] == "named" and rows[-1]["n_players"] == 1
    # more skilled groups are predicted to score higher on a novel map
    z = [r["predicted_z"] for r in rows[:10]]
    assert z[-1] > z[0]
    assert np.corrcoef(np.arange(10), z)[0, 1] > 0.8
    lo, hi = train.column("score").to_numpy().min(), train.column("score").to_numpy().max()
    assert all(lo <= r["predicted_score"] <= hi for r in rows)
    with pytest.raises(InputError):
        predict_profiles(model, novel, {"empty": []})

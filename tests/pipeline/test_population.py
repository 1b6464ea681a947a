"""Population stages on a tiny demo lake: report_corpus, playtest (units, resume after a killed run,
--force, skipped physics, physics on its own sub-grid), psp_eval (metrics, psp_predictions, report), and
`robosaber playtest` (writes index.html)."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest
from cli_helpers import invoke as _invoke
from cli_helpers import sql_rows as _json

import pipeline.commands  # noqa: F401  (registers the domain commands)
import pipeline.commands_playtest  # noqa: F401

BASE = ["--set", "runtime.use_ray=false", "--set", "ingest_replays.min_frames=600"]
#: One scripted kinematic lookahead x two seeds: 2 units per difficulty (the generator and physics paths
#: are tested per unit below).
KIN = ["--set", "playtest.variants=[kinematic]", "--set", "playtest.generator_model=null"]
POP = ["--set", "playtest.lookaheads=[2.0]", "--set", "playtest.seeds=[0,1]", "--set", "playtest.checkpoint_every=3",
       *KIN]  # fmt: skip
PSP = ["--set", "psp_eval.epochs=60", "--set", "psp_eval.fit_seeds=[0,1]", "--set", "psp_eval.sweep_sizes=[4,8]",
       "--set", "psp_eval.usable_only=false"]  # fmt: skip
INGEST = ["scan_inbox", "ingest_maps", "ingest_replays", "ingest_truth", "link_replays"]


def _run(lake: Path, *stages: str, extra: tuple[str, ...] = ()):
    args = ["--lake", str(lake), "run", *BASE, *POP, *PSP, *extra]
    for s in stages:
        args += ["--only", s]
    return _invoke(*args)


def _last(lake: Path, stage: str) -> dict:
    return _json(lake, f"SELECT status, message, error, rows_out FROM runs WHERE stage = '{stage}' ORDER BY started_at DESC LIMIT 1")[0]


def _expected_units(lake: Path) -> int:
    n = _json(lake, "SELECT count(*) AS n FROM difficulties WHERE characteristic = 'Standard' AND n_notes > 0")[0]["n"]
    return 2 * n


@pytest.fixture(scope="module")
def ingested(tmp_path_factory) -> Path:
    """A 4-map demo lake (8 synthetic users, 3 plays each), ingested and linked; no population yet."""
    from pipeline.demo import DemoConfig, write_demo_corpus
    from pipeline.lake import Lake

    root = tmp_path_factory.mktemp("poplake")
    cfg = DemoConfig(n_maps=4, n_users=8, plays_per_user=3, min_duration_s=20, max_duration_s=25, workers=2)
    write_demo_corpus(Lake(root).raw_dir, cfg)
    res = _run(root, *INGEST)
    assert res.exit_code == 0, res.output
    return root


@pytest.fixture(scope="module")
def played(ingested, tmp_path_factory) -> Path:
    """The ingested lake after report_corpus and playtest."""
    root = tmp_path_factory.mktemp("played") / "lake"
    shutil.copytree(ingested, root)
    res = _run(root, "report_corpus", "playtest")
    assert res.exit_code == 0, res.output
    return root


def test_report_corpus_renders_page_with_banner_and_row(played):
    run = _last(played, "report_corpus")
    assert run["status"] == "succeeded", run
    rows = _json(played, "SELECT name, path, synthetic FROM reports")
    assert rows == [{"name": "corpus", "path": "reports/corpus/index.html", "synthetic": True}]
    page = (played / "reports/corpus/index.html").read_text()
    assert "synthetic-banner" in page and "true ability" in run["message"]
    assert (played / "reports/corpus/figures/corpus_scores.png").stat().st_size > 1000


def test_playtest_scores_every_unit_once_and_a_rerun_adds_nothing(played):
    expected = _expected_units(played)
    stats = _json(played, "SELECT count(*) AS n, count(DISTINCT unit_id) AS u, min(game_score <= max_score) AS ok, "
                          "min(ts_score BETWEEN 0 AND 1) AS ts_ok, max(falls) AS falls FROM agent_scores")[0]
    assert stats == {"n": expected, "u": expected, "ok": True, "ts_ok": True, "falls": None}
    # who played and how it went, on every row (schema v2)
    facts = _json(played, "SELECT min(kind = 'kinematic') AS kin, min(hand_mass_scale) AS hm, max(lookahead_s) AS la, "
                          "max(abs(score - CAST(game_score AS DOUBLE) / max_score)) AS dscore, "
                          "min((failed_at_s IS NULL) = (NOT failed)) AS fail_ok, min(walls_hit) >= 0 AS walls, "
                          "max(mean_hand_error_m) AS err, max(resets) AS resets FROM agent_scores")[0]
    assert facts == {"kin": True, "hm": 1.0, "la": 2.0, "dscore": pytest.approx(0.0, abs=1e-12), "fail_ok": True,
                     "walls": True, "err": None, "resets": None}
    agents = _json(played, "SELECT agent_id, kind, physics, model_version FROM agents")
    assert len(agents) == 1 and agents[0]["physics"] is False
    assert agents[0]["kind"] == "scripted-kinematic" and agents[0]["model_version"] == "scripted:intermediate"
    # per-note outcomes add up to the unit totals
    tot = _json(played, "SELECT CAST(sum(n_good + n_bad + n_miss) AS BIGINT) AS n FROM agent_scores")[0]["n"]
    assert _json(played, "SELECT count(*) AS n FROM agent_note_outcomes")[0]["n"] == tot
    res = _run(played, "playtest")
    assert res.exit_code == 0, res.output
    run = _last(played, "playtest")
    assert run["status"] == "succeeded" and run["message"].startswith(f"nothing new; 0 new unit(s), {expected} already done")
    assert _json(played, "SELECT count(*) AS n FROM agent_scores")[0]["n"] == expected


def test_a_lake_of_the_old_agent_scores_schema_rebuilds_cleanly(played, tmp_path):
    """A lake whose agent_scores rows were written by schema v1 (before the per-agent facts): its
    readers never see the old files, and the next playtest run replays every unit and overwrites
    them, after which nothing is stale and a further run has nothing new."""
    import pyarrow.parquet as pq

    from pipeline.lake import Lake
    from schemas.population import AGENT_SCORES

    lake_dir = tmp_path / "lake"
    shutil.copytree(played, lake_dir)
    expected = _expected_units(lake_dir)
    cur = f"/v{AGENT_SCORES.version}/"
    v1 = ["map_hash", "characteristic", "difficulty", "agent_id", "seed", "ts_score", "game_score", "max_score",
          "n_good", "n_bad", "n_miss", "bombs_hit", "wall_time_s", "falls", "resets", "unit_id"]
    # rewrite the committed agent_scores files as v1 files (v1 columns, v1 folder), as an old lake has them
    for log in (lake_dir / "_log").glob("*.json"):
        text = log.read_text()
        if f"tables/agent_scores{cur}" not in text:
            continue
        for rel in json.loads(text)["tables"].get("agent_scores", {}).get("files", []):
            old = lake_dir / rel.replace(cur, "/v1/")
            old.parent.mkdir(parents=True, exist_ok=True)
            pq.write_table(pq.read_table(lake_dir / rel).select(v1), old)
            (lake_dir / rel).unlink()
        log.write_text(text.replace(f"tables/agent_scores{cur}", "tables/agent_scores/v1/"))
    lake = Lake(lake_dir)
    assert lake.stale_files("agent_scores") and lake.read("agent_scores").num_rows == 0
    res = _run(lake_dir, "playtest")
    assert res.exit_code == 0, res.output
    assert _last(lake_dir, "playtest")["message"].startswith(f"{expected} new unit(s), 0 already done")
    lake = Lake(lake_dir)
    assert not lake.stale_files("agent_scores") and lake.read("agent_scores").num_rows == expected
    assert _json(lake_dir, "SELECT count(DISTINCT unit_id) AS u, min(kind) AS k FROM agent_scores")[0] == {
        "u": expected, "k": "kinematic"}
    assert _json(lake_dir, "SELECT count(*) AS n FROM agent_note_outcomes")[0]["n"] == _json(
        lake_dir, "SELECT CAST(sum(n_good + n_bad + n_miss) AS BIGINT) AS n FROM agent_scores")[0]["n"]
    _run(lake_dir, "playtest")
    assert _last(lake_dir, "playtest")["message"].startswith("nothing new")


def test_killed_playtest_resumes_without_duplicates_and_force_redoes(ingested, tmp_path, monkeypatch):
    import stages.playtest as P

    lake = tmp_path / "lake"
    shutil.copytree(ingested, lake)
    expected = _expected_units(lake)
    real = P.play_units
    calls = {"n": 0}

    def dies_after_four(batch):
        calls["n"] += len(batch)
        if calls["n"] > 4:
            raise RuntimeError("worker killed")
        return real(batch)

    monkeypatch.setattr(P, "play_units", dies_after_four)
    _run(lake, "playtest")
    assert _last(lake, "playtest")["status"] == "failed"
    # the first checkpoint (3 units) was committed before the crash
    assert _json(lake, "SELECT count(*) AS n FROM agent_scores")[0]["n"] == 3
    monkeypatch.setattr(P, "play_units", real)
    res = _run(lake, "playtest")
    assert res.exit_code == 0, res.output
    assert _last(lake, "playtest")["message"].startswith(f"{expected - 3} new unit(s), 3 already done")
    q = "SELECT count(*) AS n, count(DISTINCT unit_id) AS u FROM agent_scores"
    assert _json(lake, q)[0] == {"n": expected, "u": expected}
    res = _run(lake, "playtest", extra=("--force",))
    assert res.exit_code == 0, res.output
    assert _last(lake, "playtest")["message"].startswith(f"{expected} new unit(s), 0 already done")
    assert _json(lake, q)[0] == {"n": expected, "u": expected}
    assert _json(lake, "SELECT count(*) AS n FROM agents")[0]["n"] == 1


@pytest.fixture(scope="module")
def evaluated(played, tmp_path_factory) -> Path:
    """The played lake after psp_eval."""
    lake = tmp_path_factory.mktemp("evaluated") / "lake"
    shutil.copytree(played, lake)
    res = _run(lake, "psp_eval")
    assert res.exit_code == 0, res.output
    return lake


def test_psp_eval_writes_metrics_and_report(evaluated):
    lake = evaluated
    run = _last(lake, "psp_eval")
    assert run["status"] == "succeeded", run
    # a kinematic-only grid cannot measure the physics steps of the ablation: the run says so
    for step in ("+ physics", "+ hand mass"):
        assert f"ablation step '{step}' skipped: no " in run["message"], run["message"]
    assert "ablation step '+ seeds' skipped" not in run["message"]
    rows = _json(lake, "SELECT experiment, configuration, metric, value FROM psp_metrics")
    experiments = {r["experiment"] for r in rows}
    assert {"diversity_ablation", "embedding_sweep", "baselines", "scatter", "synthetic_truth"} <= experiments, run
    mse = [r["value"] for r in rows if r["metric"] == "mse"]
    assert mse and all(v is None or v >= 0 for v in mse)
    assert {r["configuration"] for r in rows if r["experiment"] == "baselines"} >= {
        "DeepFM", "global mean", "per-player mean", "per-map agent mean", "DeepFM, agent scores shuffled across maps",
        "headroom: player mean + true held-out map mean"}
    # v2: paired intervals and the difference to the per-player mean; one agent_spread row set per agent
    diff = _json(lake, "SELECT value, ci_low, ci_high, n_splits FROM psp_metrics WHERE experiment = 'baselines' "
                       "AND configuration = 'DeepFM' AND metric = 'mse_minus_reference'")
    assert len(diff) == 1 and diff[0]["ci_low"] <= diff[0]["value"] <= diff[0]["ci_high"] and diff[0]["n_splits"] >= 1
    assert {r["configuration"] for r in rows if r["experiment"] == "agent_spread"} == {
        r["agent_id"] for r in _json(lake, "SELECT DISTINCT agent_id FROM agent_scores")}
    # the run says plainly whether the DeepFM beats the per-player mean, with the interval
    assert "vs per-player mean" in run["message"] and "95% interval" in run["message"]
    assert "beats per-player mean" in run["message"] or "NOT beat" in run["message"] or "WORSE" in run["message"]
    page = (lake / "reports/psp/index.html").read_text()
    assert "synthetic-banner" in page and (lake / "reports/psp/figures/fig6_ablation.png").exists()


def test_psp_predictions_cover_every_player_and_untrained_map_difficulty(evaluated):
    lake = evaluated
    rows = _json(lake, "SELECT * FROM psp_predictions")
    assert rows, _last(lake, "psp_eval")
    keys = [(r["player_id"], r["map_hash"], r["characteristic"], r["difficulty"]) for r in rows]
    assert len(keys) == len(set(keys))
    # every predicted player x every map difficulty the agents played, less the player's human-map scores
    diffs = {(r["map_hash"], r["characteristic"], r["difficulty"])
             for r in _json(lake, "SELECT DISTINCT map_hash, characteristic, difficulty FROM agent_scores")}
    human_maps = {k[1:] for k, r in zip(keys, rows) if r["map_split"] == "human"}
    played_by = {}
    for r in _json(lake, "SELECT user_id, map_hash, coalesce(mode, 'Standard') AS c, difficulty FROM replays"):
        played_by.setdefault(r["user_id"], set()).add((r["map_hash"], r["c"], r["difficulty"]))
    players = {k[0] for k in keys}
    assert players <= set(played_by) and len(players) >= 3
    for p in players:
        got = {k[1:] for k in keys if k[0] == p}
        assert got == diffs - (played_by[p] & human_maps), p
    # held-out scores only where the player played a novel map, and predictions in score-fraction units
    for r in rows:
        mine = (r["map_hash"], r["characteristic"], r["difficulty"]) in played_by[r["player_id"]]
        assert (r["observed_score"] is not None) == mine and (not mine or r["map_split"] == "novel")
        assert 0.0 <= r["predicted_score"] <= 1.0 and r["run_id"]
    conf = json.loads(rows[0]["configuration"])
    assert conf["population"].startswith("full") and conf["agents"] and len({r["configuration"] for r in rows}) == 1
    # deciles from the observed scores (best fraction of max per map difficulty, normal scores, mean per
    # player), 1 = weakest, ranked among the predicted players
    from robosaber.psp.quantile import quantile_normalise

    best = _json(lake, "SELECT r.user_id, max(CAST(r.stored_score AS DOUBLE) / d.max_score) AS s FROM replays r "
                       "JOIN difficulties d ON d.map_hash = r.map_hash AND d.difficulty = r.difficulty "
                       "AND d.characteristic = coalesce(r.mode, 'Standard') GROUP BY r.user_id, d.map_hash, d.characteristic, d.difficulty")
    z = quantile_normalise([b["s"] for b in best])
    skill = {}
    for b, zi in zip(best, z):
        skill.setdefault(b["user_id"], []).append(zi)
    dec = {r["player_id"]: r["skill_decile"] for r in rows}
    ranked = sorted(dec, key=lambda u: (sum(skill[u]) / len(skill[u]), u))
    assert dec == {u: 10 * k // len(ranked) + 1 for k, u in enumerate(ranked)}
    # the README's question: mean predicted score per difficulty for the weakest decile
    q = ("SELECT difficulty, avg(predicted_score) AS mean_predicted FROM psp_predictions "
         "WHERE skill_decile = 1 GROUP BY difficulty ORDER BY difficulty")
    answer = _json(lake, q)
    assert answer and {a["difficulty"] for a in answer} == {r["difficulty"] for r in rows if r["skill_decile"] == 1}
    for a in answer:
        vals = [r["predicted_score"] for r in rows if r["skill_decile"] == 1 and r["difficulty"] == a["difficulty"]]
        assert a["mean_predicted"] == pytest.approx(sum(vals) / len(vals))


def test_playtest_physics_variants_run_on_their_own_sub_grid():
    from robosaber.population import build_agents
    from stages.playtest import PlaytestConfig, grid_difficulties

    diffs = [{"map_hash": h, "characteristic": c, "difficulty": d, "n_notes": n, "rank": r}
             for h, c, d, n, r in [("A", "Standard", "Easy", 10, 1), ("A", "Standard", "Expert", 30, 7),
                                   ("A", "Standard", "Hard", 20, 5), ("A", "OneSaber", "Expert", 30, 7),
                                   ("B", "Standard", "Normal", 12, 3), ("B", "Standard", "ExpertPlus", 0, 9),
                                   ("C", "Standard", "Hard", 9, 5)]]
    rows, phys = grid_difficulties(PlaytestConfig(), diffs, {"A", "B"})
    assert [(r["map_hash"], r["difficulty"]) for r in rows] == [("A", "Easy"), ("A", "Expert"), ("A", "Hard"), ("B", "Normal")]
    assert phys == {"A|Standard/Expert", "B|Standard/Normal"}  # the hardest with notes, per map
    two = grid_difficulties(PlaytestConfig(physics_difficulties_per_map=2), diffs, {"A", "B"})[1]
    assert two == {"A|Standard/Expert", "A|Standard/Hard", "B|Standard/Normal"}
    assert len(grid_difficulties(PlaytestConfig(physics_difficulties_per_map=None), diffs, {"A", "B"})[1]) == 4

    cfg = PlaytestConfig(lookaheads=[2.0, 1.0], seeds=[0, 1], physics_lookaheads=[1.0], physics_seeds=[0],
                         generator_model=None)
    agents, skipped = build_agents(cfg)
    if skipped:
        pytest.skip(skipped[0])
    # rows kept on a config change: a physics agent's rows only on its seeds and difficulties
    import pyarrow as pa

    from stages.playtest import _in_grid

    kin = next(a.agent_id for a in agents if not a.physics)
    phys = next(a.agent_id for a in agents if a.physics)
    t = pa.table({"map_hash": ["A", "A", "A", "A", "B"], "characteristic": ["Standard"] * 5,
                  "difficulty": ["Easy", "Expert", "Expert", "Easy", "Easy"], "agent_id": [kin, phys, phys, phys, kin],
                  "seed": pa.array([1, 0, 1, 0, 2], pa.int64())})
    assert _in_grid(t, cfg, agents, {"A|Standard/Expert"}).to_pylist() == [True, True, False, False, False]


def test_playtest_command_writes_the_report_with_profile_predictions(played, tmp_path):
    maps = _json(played, "SELECT source FROM maps ORDER BY source LIMIT 1")
    out = tmp_path / "report"
    res = _invoke("--lake", str(played), "playtest", str(played / "raw" / maps[0]["source"]), "--out", str(out),
                  *POP, "--set", "psp_eval.epochs=60", "--set", "psp_eval.usable_only=false", "--profiles", "4", "--json")
    assert res.exit_code == 0, res.output
    summary = json.loads(res.output.strip().splitlines()[-1])
    assert summary["runs"] == 2 and len(summary["hardest_sections"]) >= 1
    from robosaber.reports.agents import ENTRY_KEYS

    assert [(e["kind"], e["seed"]) for e in summary["agents"]] == [("kinematic", 0), ("kinematic", 1)]
    for e in summary["agents"]:
        assert set(e) == set(ENTRY_KEYS) and 0.0 <= e["score"] <= 1.0 and isinstance(e["failed"], bool)
        assert e["good"] + e["bad"] + e["miss"] > 0 and e["mean_hand_error_m"] is None and e["resets"] is None
    assert [p["profile"] for p in summary["predictions"]] == [f"group {i}/4" for i in range(1, 5)]
    assert all(0.0 <= p["predicted_score"] <= 1.0 for p in summary["predictions"])
    page = (out / "index.html").read_text()
    assert "Hardest sections" in page and (out / "figures/profile_predictions.png").exists()
    assert 'class="agent-runs"' in page and page.count(summary["agents"][0]["agent_id"]) >= 2


def test_playtest_says_whether_the_lakes_deepfm_beats_the_player_mean(played, evaluated):
    from pipeline.commands_playtest import lake_verdict
    from pipeline.lake import Lake

    assert lake_verdict(Lake(str(played))).startswith("accuracy unknown: run psp_eval")
    said = lake_verdict(Lake(str(evaluated)))
    assert said.startswith("psp_eval on this lake: DeepFM") and "per-player mean" in said and "95% interval" in said


def test_playtest_command_renders_a_clip_of_the_physics_agent(played, tmp_path):
    maps = _json(played, "SELECT source FROM maps ORDER BY source LIMIT 1")
    out = tmp_path / "report"
    res = _invoke("--lake", str(tmp_path / "empty"), "playtest", str(played / "raw" / maps[0]["source"]), "--out", str(out),
                  "--set", "playtest.variants=[physics]", "--set", "playtest.generator_model=null",
                  "--set", "playtest.physics_lookaheads=[1.0]", "--set", "playtest.physics_seeds=[0]",
                  "--clip-seconds", "1.5", "--json")
    assert res.exit_code == 0, res.output
    summary = json.loads(res.output.strip().splitlines()[-1])
    if summary["clip"] is None and "offscreen rendering failed" in res.output:
        pytest.skip("no offscreen OpenGL here")
    assert summary["clip"] == str(out / "clip.gif") and (out / "clip.gif").stat().st_size > 1000
    (run,) = summary["agents"]
    assert run["kind"] == "physics" and run["hand_mass_scale"] == 1.0 and run["lookahead_s"] == 1.0
    assert 0.0 < run["mean_hand_error_m"] < 0.3 and run["sim_unstable"] == 0 and run["resets"] >= run["falls"] >= 0
    assert run["failed"] == (run["fail_reason"] is not None)
    page = (out / "index.html").read_text()
    assert "clip.gif" in page and "scripted-phys-la1" in page  # the clip's caption names the agent
    res = _invoke("--lake", str(tmp_path / "empty"), "playtest", str(played / "raw" / maps[0]["source"]), "--out",
                  str(tmp_path / "r2"), "--set", "playtest.lookaheads=[2.0]", "--set", "playtest.seeds=[0]", *KIN, "--json")
    assert res.exit_code == 0 and json.loads(res.output.strip().splitlines()[-1])["clip"] is None
    assert "no physics agent" in (tmp_path / "r2" / "index.html").read_text()


def test_playtest_command_without_lake_data_labels_measured_scores(played, tmp_path):
    maps = _json(played, "SELECT source FROM maps ORDER BY source LIMIT 1")
    out = tmp_path / "report"
    res = _invoke("--lake", str(tmp_path / "empty"), "playtest", str(played / "raw" / maps[0]["source"]), "--out", str(out),
                  "--set", "playtest.lookaheads=[2.0]", "--set", "playtest.seeds=[0]", *KIN, "--json")
    assert res.exit_code == 0, res.output
    summary = json.loads(res.output.strip().splitlines()[-1])
    assert summary["predictions"] == [] and "no predictions" in summary["predictions_note"]
    assert "measured: " in (out / "index.html").read_text()
    res = _invoke("--lake", str(tmp_path / "empty"), "playtest", str(tmp_path / "missing-map"))
    assert res.exit_code == 2 and "no such map" in res.output


def test_playtest_command_finds_a_lake_map_by_hash(played, tmp_path):
    m = _json(played, "SELECT map_hash FROM maps ORDER BY source LIMIT 1")[0]["map_hash"]
    out = tmp_path / "r"
    res = _invoke("--lake", str(played), "playtest", m.lower(), "--out", str(out), "--set", "playtest.lookaheads=[2.0]",
                  "--set", "playtest.seeds=[0]", *KIN, "--json")
    assert res.exit_code == 0, res.output
    summary = json.loads(res.output.strip().splitlines()[-1])
    assert summary["map_id"].startswith(m + "|Standard/") and (out / "index.html").is_file()


def test_config_change_prunes_units_no_longer_in_the_grid(played, tmp_path):
    # a changed grid (another lookahead) keeps the common agent's units and drops nothing else by mistake
    lake = tmp_path / "lake"
    shutil.copytree(played, lake)
    before = _json(lake, "SELECT count(*) AS n FROM agent_scores")[0]["n"]
    res = _run(lake, "playtest", extra=("--set", "playtest.lookaheads=[2.0,0.5]", "--set", "playtest.seeds=[0]"))
    assert res.exit_code == 0, res.output
    stats = _json(lake, "SELECT count(*) AS n, count(DISTINCT agent_id) AS a, max(seed) AS s FROM agent_scores")[0]
    assert stats == {"n": before, "a": 2, "s": 0}  # seed 1 dropped, the 0.5 s agent added
    assert _json(lake, "SELECT count(*) AS n FROM agents")[0]["n"] == 2
    assert _json(lake, "SELECT max(seed) AS s FROM agent_note_outcomes")[0]["s"] == 0

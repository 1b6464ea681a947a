"""train_generator stage (tiny config, tiny lake: training, metrics, held-out map, resume after a
failed run) and `robosaber play` (JSON keys, judged XROR output, model errors)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from cli_helpers import invoke as _invoke
from cli_helpers import last_run
from cli_helpers import sql_rows as _json

import pipeline.commands  # noqa: F401  (registers the domain commands)
import pipeline.commands_generator  # noqa: F401

TINY = [
    "--set", "runtime.use_ray=false", "--set", "ingest_replays.min_frames=600",
    "--set", "train_generator.log_every=2", "--set", "train_generator.checkpoint_every=2",
    "--set", "train_generator.val_difficulties=1", "--set", "train_generator.val_candidates=2",
    "--set", "train_generator.holdout_maps=1", "--set", "train_generator.min_map_dependence=0",
]  # fmt: skip


def _last_run(lake: Path, status: str | None = None) -> dict:
    return last_run(lake, "train_generator", status)


@pytest.fixture(scope="module")
def lake(tmp_path_factory) -> Path:
    """A 4-map, 6-recording demo lake with a 4-step tiny generator trained on it."""
    from pipeline.demo import DemoConfig, write_demo_corpus
    from pipeline.lake import Lake

    root = tmp_path_factory.mktemp("genlake")
    cfg = DemoConfig(n_maps=4, n_users=3, plays_per_user=2, min_duration_s=25, max_duration_s=30, workers=1)
    write_demo_corpus(Lake(root).raw_dir, cfg)
    res = _invoke("--lake", str(root), "run", "--until", "train_generator", *TINY, "--set", "train_generator.max_steps=4")
    assert res.exit_code == 0, res.output
    return root


def test_stage_trains_logs_metrics_and_names_its_weights(lake):
    from robosaber.generator import load_generator

    run = _last_run(lake)
    assert run["status"] == "succeeded", run
    weights = Path(run["message"].split("weights ")[1].strip())
    assert weights.is_file() and weights.parent.parent == lake / "models" / "generator"
    model = load_generator(weights)
    assert model.cfg.d_model == 32  # the tiny preset
    rows = _json(lake, "SELECT step, metric, value, run_id FROM generator_metrics ORDER BY step, metric")
    assert {r["step"] for r in rows if r["metric"] == "loss"} == {2, 4}
    val = [r for r in rows if r["metric"] == "val_ts"]
    assert [r["step"] for r in val] == [4] and 0.0 <= val[0]["value"] <= 1.0
    dep = [r for r in rows if r["metric"] == "val_map_dependence"]
    assert [r["step"] for r in dep] == [4] and dep[0]["value"] >= 0.0 and "map dependence" in run["message"]
    assert {r["run_id"] for r in rows} == {run["run_id"]}
    meta = json.loads((weights.parent / "generator.json").read_text())
    played = {r["map_hash"] for r in _json(lake, "SELECT DISTINCT map_hash FROM replay_links WHERE usable")}
    # the held-out map is one nobody played, so no training recording is lost
    assert len(meta["holdout_map_hashes"]) == 1 and meta["holdout_map_hashes"][0] not in played
    assert meta["train_recordings"] == 6 and meta["step"] == 4


def test_pairs_stream_from_the_lake_identically_with_or_without_the_cache(lake):
    import pickle

    import numpy as np

    from pipeline.lake import Lake
    from stages.train_generator import LakeRecordingPairs, select_data

    train_items, val_items, held = select_data(Lake(lake), holdout_maps=1, seed=0)
    assert len(train_items) == 6 and val_items and all(v[0] for v in val_items)
    assert [it[1] for it in train_items] == sorted(it[1] for it in train_items)  # bucket order
    uncached = LakeRecordingPairs(str(lake), train_items, cache_mb=0)
    cached = LakeRecordingPairs(str(lake), train_items, cache_mb=64)
    runs = [list(uncached), list(uncached), list(cached), list(cached)]
    assert uncached._cached_bytes == 0 and cached._cached_bytes > 0
    for other in runs[1:]:
        assert len(other) == 6
        for (m0, d0), (m1, d1) in zip(runs[0], other):
            assert np.array_equal(m0.pos, m1.pos) and m0.t0 == m1.t0 and d0.difficulty == d1.difficulty
    assert runs[0][0][0].fps == 60.0 and len(runs[0][0][0]) > 600
    assert pickle.loads(pickle.dumps(cached))._cached_bytes == 0  # a worker copy starts empty


def test_unchanged_config_skips_and_a_failed_run_is_resumed(lake, monkeypatch):
    import stages.train_generator as tg

    res = _invoke("--lake", str(lake), "run", "--only", "train_generator", *TINY, "--set", "train_generator.max_steps=4")
    assert res.exit_code == 0 and _json(lake, "SELECT status FROM runs ORDER BY started_at DESC LIMIT 1")[0]["status"] == "skipped"
    first = _last_run(lake, "succeeded")

    def killed(*args, **kwargs):
        raise RuntimeError("killed after training")

    # A run that dies after its checkpoints are on disk commits nothing to the lake ...
    monkeypatch.setattr(tg, "export_weights", killed)
    more = ["--set", "train_generator.max_steps=6", "--set", "train_generator.val_every=0"]
    res = _invoke("--lake", str(lake), "run", "--only", "train_generator", *TINY, *more)
    assert res.exit_code == 1
    assert _last_run(lake)["status"] == "failed"
    assert max(r["step"] for r in _json(lake, "SELECT step FROM generator_metrics")) == 4
    monkeypatch.undo()
    # ... and the next run continues from its last checkpoint (step 6) instead of starting over.
    res = _invoke("--lake", str(lake), "run", "--only", "train_generator", *TINY, *more)
    assert res.exit_code == 0, res.output
    run = _last_run(lake)
    assert "step 6; resumed from step 6" in run["message"], run
    rows = _json(lake, "SELECT step, run_id FROM generator_metrics WHERE metric = 'loss' ORDER BY step")
    assert [r["step"] for r in rows] == [2, 4, 6]
    assert [r["run_id"] for r in rows[:2]] == [first["run_id"]] * 2
    assert rows[2]["run_id"] == run["run_id"]  # the failed run's steps belong to the run that committed them


def test_disabled_stage_trains_nothing(lake):
    res = _invoke("--lake", str(lake), "run", "--only", "train_generator", *TINY, "--set", "train_generator.enabled=false")
    assert res.exit_code == 0
    assert _last_run(lake)["message"].startswith("disabled")


@pytest.fixture(scope="module")
def short_map(tmp_path_factory) -> Path:
    from robosaber.formats.mapgen import generate_map, write_map_folder

    files = generate_map(11, difficulties=("Normal",), duration_s=10.0, bpm_change=False)
    return write_map_folder(files, tmp_path_factory.mktemp("map") / "short")


def test_play_json_prints_scores_and_writes_a_judged_xror(lake, short_map, tmp_path):
    from robosaber.formats.recording import read_recording

    model_dir = next((lake / "models" / "generator").iterdir())
    out = tmp_path / "play.xror"
    res = _invoke("play", str(short_map), "--model", str(model_dir), "--candidates", "4", "--seed", "3", "--crossover", "3",
                  "--hand-rounds", "1", "--warp-frames", "1", "--aim-rounds", "1", "--json", "--out", str(out))
    assert res.exit_code == 0, res.output
    got = json.loads(res.output.strip().splitlines()[-1])
    for key in ("ts_score", "simulated_score", "good", "bad", "miss", "bombs_hit", "wall_time_s", "model_version"):
        assert key in got, key
    assert got["difficulty"] == "Normal" and got["candidates"] == 4 and got["crossover_top"] == 3 and got["hand_rounds"] == 1 and got["warp_frames"] == 1
    assert got["aim_rounds"] == 1
    assert got["good"] + got["bad"] + got["miss"] == got["n_notes"]
    rows = got["mistakes"]["rows"]  # where the misses happen, per row and time
    assert sum(r["notes"] for r in rows.values()) == got["n_notes"] and sum(r["miss"] for r in rows.values()) == got["miss"]
    assert len(got["mistakes"]["miss_times_s"]) == got["miss"] and got["scorer"] == "player"
    rec = read_recording(out)
    assert rec.user_id.startswith("robo-saber-generator-") and rec.map_hash == got["map_hash"] and rec.stored_score == got["stored_score"]
    assert len(rec.notes.event_type) >= got["n_notes"]  # one event per note (plus bombs hit)


def test_play_argmax_with_the_shipped_model(short_map):
    from pipeline.commands_generator import SHIPPED_MODEL

    if not (SHIPPED_MODEL / "generator.pt").is_file():
        pytest.skip("no shipped model in models/generator/")
    res = _invoke("play", str(short_map), "--argmax", "--json")
    assert res.exit_code == 0, res.output
    got = json.loads(res.output.strip().splitlines()[-1])
    meta = json.loads((SHIPPED_MODEL / "generator.json").read_text())
    assert got["model_version"] == meta["version"] and got["candidates"] == 1 and got["argmax"] is True


def test_play_refuses_a_missing_model_and_a_missing_map(short_map, tmp_path):
    res = _invoke("play", str(short_map), "--model", str(tmp_path))
    assert res.exit_code == 2 and "checkpoint" in res.output
    res = _invoke("play", str(tmp_path / "nope"))
    assert res.exit_code == 2
    res = _invoke("play", str(short_map), "--crossover", "1")
    assert res.exit_code == 2 and "--crossover" in res.output
    res = _invoke("play", str(short_map), "--hand-rounds", "-1")
    assert res.exit_code == 2 and "--hand-rounds" in res.output
    res = _invoke("play", str(short_map), "--aim-rounds", "-1")
    assert res.exit_code == 2 and "--aim-rounds" in res.output


def test_a_model_that_ignores_the_map_is_not_shipped(lake):
    """4 tiny steps leave the game encoder blind to the map: the run warns, writes no generator.pt
    and records why (quarantine, ``map_dependence``/``shipped`` metric rows)."""
    res = _invoke("--lake", str(lake), "run", "--only", "train_generator", *TINY, "--set", "train_generator.max_steps=4",
                  "--set", "train_generator.seed=1", "--set", "train_generator.min_map_dependence=0.01")
    assert res.exit_code == 0, res.output
    run = _last_run(lake)
    assert run["status"] == "succeeded" and "WARNING: not shipped" in run["message"], run
    mid = run["message"].split()[1]
    folder = lake / "models" / "generator" / mid
    assert not (folder / "generator.pt").exists() and (folder / "refused.json").is_file()
    rows = {r["metric"]: r["value"] for r in _json(lake, f"SELECT metric, value FROM generator_metrics WHERE model_id = '{mid}' AND step = 4")}
    assert rows["shipped"] == 0.0 and 0.0 <= rows["map_dependence"] < 0.01
    q = _json(lake, f"SELECT reason FROM quarantine WHERE source = 'generator:{mid}'")
    assert q and "map dependence" in q[0]["reason"]


def test_scripted_plays_join_the_training_data_and_are_recorded(lake):
    res = _invoke("--lake", str(lake), "run", "--only", "train_generator", *TINY, "--set", "train_generator.max_steps=2",
                  "--set", "train_generator.seed=2", "--set", "train_generator.scripted_plays=3",
                  "--set", "train_generator.scripted_duration_s=8", "--set", "train_generator.val_every=0")
    assert res.exit_code == 0, res.output
    run = _last_run(lake)
    assert "6 lake recordings + 3 scripted plays" in run["message"], run
    weights = Path(run["message"].split("weights ")[1].strip())
    meta = json.loads((weights.parent / "generator.json").read_text())
    assert meta["scripted_data"]["count"] == 3 and meta["scripted_data"]["duration_s"] == 8.0
    assert meta["train_recordings"] == 6 and meta["scripted_data"]["id"] in run["message"]

"""train_tracker stage and `robosaber track`. The stage: off by default; a tiny CPU run trains on lake recordings, logs metrics,
evaluates held-out recordings, names its weights, and a longer run resumes from the checkpoint."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from cli_helpers import invoke as _invoke
from cli_helpers import last_run
from cli_helpers import sql_rows as _json
from typer.testing import CliRunner

import pipeline.commands  # noqa: F401  (registers the domain commands)
from pipeline.cli import app

runner = CliRunner()

TINY = [
    "--set", "runtime.use_ray=false", "--set", "ingest_replays.min_frames=600",
    "--set", "train_tracker.enabled=true", "--set", "train_tracker.nworld=2",
    "--set", "train_tracker.scripted_plays=1", "--set", "train_tracker.swings=1",
    "--set", "train_tracker.play_duration_s=2", "--set", "train_tracker.chunk_s=5",
    "--set", "train_tracker.eval_chunk_s=4", "--set", "train_tracker.eval_chunks_per_recording=1",
    "--set", "train_tracker.max_recordings=2", "--set", "train_tracker.save_every=1",
    "--set", "train_tracker.hand_mass_scales=[1.0, 20.0]",
]  # fmt: skip


def _last_run(lake: Path) -> dict:
    return last_run(lake, "train_tracker")


@pytest.fixture(scope="module")
def lake(tmp_path_factory) -> Path:
    import os

    # a handful of short motions: worker processes for the IK would cost more than they save
    os.environ["ROBOSABER_IK_WORKERS"] = "1"
    from pipeline.demo import DemoConfig, write_demo_corpus
    from pipeline.lake import Lake

    root = tmp_path_factory.mktemp("trklake")
    cfg = DemoConfig(n_maps=3, n_users=2, plays_per_user=2, min_duration_s=20, max_duration_s=22, workers=1)
    write_demo_corpus(Lake(root).raw_dir, cfg)
    res = _invoke("--lake", str(root), "run", "--until", "link_replays", "--set", "runtime.use_ray=false",
                  "--set", "ingest_replays.min_frames=600")
    assert res.exit_code == 0, res.output
    yield root
    os.environ.pop("ROBOSABER_IK_WORKERS", None)


def test_disabled_by_default(lake):
    res = _invoke("--lake", str(lake), "run", "--only", "train_tracker", "--set", "runtime.use_ray=false")
    assert res.exit_code == 0, res.output
    run = _last_run(lake)
    assert run["status"] == "succeeded" and "disabled" in run["message"]


def test_trains_evaluates_and_resumes(lake):
    import torch

    from robosaber.tracker.policy import ActorCritic

    res = _invoke("--lake", str(lake), "run", "--only", "train_tracker", *TINY, "--set", "train_tracker.iterations=1")
    assert res.exit_code == 0, res.output
    run = _last_run(lake)
    assert run["status"] == "succeeded", run
    assert "iteration 1" in run["message"] and "held-out hand error" in run["message"]
    weights = Path(run["message"].split("weights ")[1].strip())
    assert weights.name == "policy.pt" and weights.exists()
    assert isinstance(ActorCritic.load(weights, device="cpu"), torch.nn.Module)
    train_rows = _json(lake, "SELECT iteration, metric, value, run_id FROM tracker_metrics WHERE split = 'train'")
    assert {r["iteration"] for r in train_rows} == {1}
    assert {"reward", "pos_err_left", "pos_err_right"} <= {r["metric"] for r in train_rows}
    splits = {r["split"] for r in _json(lake, "SELECT DISTINCT split FROM tracker_metrics")}
    assert splits == {"train", "heldout/ppo/hands_x1", "heldout/ppo/hands_x20",
                      "heldout/ik_baseline/hands_x1", "heldout/ik_baseline/hands_x20"}
    err = _json(lake, "SELECT value FROM tracker_metrics WHERE split = 'heldout/ppo/hands_x1' AND metric = 'pos_mean_left'")
    assert 0.0 < err[0]["value"] < 0.5  # metres: the body follows the held-out hand, not perfectly

    # more iterations: the same model id continues from its checkpoint; iteration 1 keeps its run id
    res = _invoke("--lake", str(lake), "run", "--only", "train_tracker", *TINY, "--set", "train_tracker.iterations=2")
    assert res.exit_code == 0, res.output
    run2 = _last_run(lake)
    assert run2["status"] == "succeeded" and "iteration 2" in run2["message"], run2
    assert Path(run2["message"].split("weights ")[1].strip()) == weights
    rows = _json(lake, "SELECT iteration, run_id FROM tracker_metrics WHERE split = 'train' AND metric = 'reward' ORDER BY iteration")
    assert [r["iteration"] for r in rows] == [1, 2]
    assert rows[0]["run_id"] == run["run_id"] and rows[1]["run_id"] == run2["run_id"]


def test_bad_init_path_fails_clearly(lake, tmp_path):
    missing = tmp_path / "nope.pt"
    res = runner.invoke(app, ["--lake", str(lake), "run", "--only", "train_tracker", *TINY,
                              "--set", f"train_tracker.init_from={missing}"])
    run = _last_run(lake)
    assert run["status"] == "failed" and str(missing) in (run["error"] or ""), run
    assert res.exit_code != 0


def test_track_command_file_and_lake_recording(lake, tmp_path, real_data):
    import numpy as np

    import pipeline.commands_track  # noqa: F401  (registers `track`)
    from robosaber.formats.bsor import read_bsor
    from robosaber.formats.xror import read_xror
    from robosaber.motion.convert import recording_to_motion

    bsor = real_data / "metaguard-simsaber" / "king-for-a-day" / "replay.bsor"
    out_file = tmp_path / "phys.xror"
    res = _invoke("track", str(bsor), "--seconds", "1.5", "--json", "--out", str(out_file))
    assert res.exit_code == 0, res.output
    got = json.loads(res.output.strip().splitlines()[-1])
    for key in ("mean_hand_error_m", "p95_hand_error_m", "mean_head_error_m", "falls", "resets", "scale"):
        assert key in got
    assert 0.0 < got["mean_hand_error_m"] < 0.5 and 0.7 < got["scale"] < 1.0  # a 1.74 m head, scaled down
    assert len(got["reset_times_s"]) == got["resets"] and len(got["fall_times_s"]) == got["falls"]
    assert len(got["hand_excursion_times_s"]) == got["hand_excursions"]
    # the physical motion comes back in the recording's own frame and size
    raw = recording_to_motion(read_bsor(bsor.read_bytes()), fps=60.0)
    phys = recording_to_motion(read_xror(out_file.read_bytes()), fps=60.0)
    assert np.median(phys.pos[:, 0, 2]) == pytest.approx(np.median(raw.pos[: len(phys), 0, 2]), abs=0.1)

    rid = _json(lake, "SELECT recording_id FROM replay_links WHERE usable LIMIT 1")[0]["recording_id"]
    res = _invoke("--lake", str(lake), "track", rid, "--seconds", "1", "--json")
    assert res.exit_code == 0, res.output
    got = json.loads(res.output.strip().splitlines()[-1])
    assert got["recording"] == rid and got["arm_ik"] is True and got["balance"] is True  # the defaults
    res = _invoke("--lake", str(lake), "track", rid, "--seconds", "1", "--json", "--no-arm-ik")
    assert res.exit_code == 0, res.output
    plain = json.loads(res.output.strip().splitlines()[-1])
    assert plain["arm_ik"] is False and plain["mean_hand_error_m"] != got["mean_hand_error_m"]
    res = _invoke("--lake", str(lake), "track", rid, "--seconds", "1", "--json", "--no-balance")
    assert res.exit_code == 0, res.output
    unbalanced = json.loads(res.output.strip().splitlines()[-1])
    # a second of play stays inside the feedback's dead band (its effect: test_tracker_balance.py)
    assert unbalanced["balance"] is False and unbalanced["falls"] == 0
    res = runner.invoke(app, ["--lake", str(lake), "track", "no-such-recording"])
    assert res.exit_code == 2 and "no-such-recording" in res.output


def test_track_command_compares_cuts_on_the_map(lake, real_data):
    import pipeline.commands_track  # noqa: F401  (registers `track`)

    folder = real_data / "metaguard-simsaber" / "naughty-little-demon"
    res = _invoke("track", str(folder / "replay.bsor"), "--seconds", "10", "--json", "--map", str(folder / "map"))
    assert res.exit_code == 0, res.output
    got = json.loads(res.output.strip().splitlines()[-1])
    assert got["cuts_notes"] == sum(got["cuts_recorded"].values()) == sum(got["cuts_tracked"].values()) > 0
    assert 0.0 <= got["cuts_kept_fraction"] <= 1.0 and got["cuts_lost"] >= 0 and 0.0 < got["mean_blade_error_deg"] < 45.0
    # the map lacks the recording's difficulty (King for a Day is Expert+; As It Was has up to Hard)
    kfad = real_data / "metaguard-simsaber" / "king-for-a-day" / "replay.bsor"
    res = runner.invoke(app, ["track", str(kfad), "--seconds", "1", "--map", str(real_data / "metaguard-simsaber" / "as-it-was" / "map")])
    assert res.exit_code == 2 and "ExpertPlus" in res.output and "--map" in res.output
    rid = _json(lake, "SELECT recording_id FROM replay_links WHERE usable LIMIT 1")[0]["recording_id"]
    res = runner.invoke(app, ["--lake", str(lake), "track", rid, "--seconds", "1", "--map", str(folder / "map")])
    assert res.exit_code == 2 and "needs a recording file" in res.output


def test_track_command_video(tmp_path, real_data):
    import pipeline.commands_track  # noqa: F401  (registers `track`)

    bsor = real_data / "metaguard-simsaber" / "as-it-was" / "replay.bsor"
    clip = tmp_path / "clip.gif"
    res = runner.invoke(app, ["track", str(bsor), "--seconds", "1", "--json", "--video", str(clip), "--video-seconds", "0.5"])
    if res.exit_code == 2 and "offscreen rendering failed" in res.output:
        pytest.skip(f"no offscreen OpenGL here: {res.output.strip()[-200:]}")
    assert res.exit_code == 0, res.output
    assert json.loads(res.output.strip().splitlines()[-1])["video"] == str(clip) and clip.stat().st_size > 1000
    mp4 = tmp_path / "clip.mp4"
    res = runner.invoke(app, ["track", str(bsor), "--seconds", "1", "--json", "--video", str(mp4), "--video-seconds", "0.5"])
    assert res.exit_code == 0, res.output
    assert mp4.read_bytes()[4:8] == b"ftyp"  # an MP4 container
    res = runner.invoke(app, ["track", str(bsor), "--seconds", "1", "--video", str(tmp_path / "clip.avi")])
    assert res.exit_code == 2 and ".mp4" in res.output

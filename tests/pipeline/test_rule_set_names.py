"""Rule sets are picked by name (robosaber.torchsaber.config.RULE_SETS) in the CLI and the stage config."""

from __future__ import annotations

import pytest
from typer.testing import CliRunner

import pipeline.commands  # noqa: F401  (registers the domain commands)
from pipeline.cli import app
from pipeline.graph import stage_config


def test_score_replays_config_takes_registry_names():
    cfg = stage_config("score_replays", {"score_replays": {"rules": ["torchsaber_paper", "game"]}})
    assert cfg.rules == ["torchsaber_paper", "game"]
    assert stage_config("score_replays", {}).rules == ["torchsaber", "game"]  # the default is unchanged
    with pytest.raises(ValueError, match="unknown rule set.*'arcade'.*known: torchsaber, torchsaber_paper, game"):
        stage_config("score_replays", {"score_replays": {"rules": ["game", "arcade"]}})


def test_score_command_rejects_an_unknown_rule_set(tmp_path):
    res = CliRunner().invoke(app, ["score", str(tmp_path / "none.bsor"), "--rules", "arcade"], catch_exceptions=False)
    assert res.exit_code == 2
    assert "unknown rule set 'arcade'" in res.output and "torchsaber_paper" in res.output


def test_score_command_runs_the_paper_rule_set(real_data):
    import json

    d = real_data / "metaguard-simsaber" / "naughty-little-demon"
    res = CliRunner().invoke(app, ["score", str(d / "replay.bsor"), "--map", str(d / "map"), "--rules", "torchsaber_paper", "--json"],
                             catch_exceptions=False)
    assert res.exit_code == 0, res.output
    out = json.loads(res.output)
    assert out["rules"] == "torchsaber" and out["simulated_score"] is None  # the paper's values, torchsaber scoring
    assert out["note_agreement"] == 1.0

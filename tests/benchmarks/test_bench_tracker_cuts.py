"""Smoke test of benchmarks/tracker_cuts.py on the first 10 s (6 notes) of the smallest replay."""

from __future__ import annotations

import json

from benchmarks import tracker_cuts


def test_tracker_cuts_runs_and_writes_its_rows(real_data, tmp_path, capsys):
    out = tmp_path / "cuts.json"
    assert tracker_cuts.main(["--real", str(real_data), "--replays", "naughty-little-demon", "--seconds", "10",
                              "--json", str(out)]) == 0
    data = json.loads(out.read_text())
    assert data["complete"] and data["benchmark"] == "tracker_cuts" and len(data["rows"]) == 1
    row = data["rows"][0]
    assert row["source"].startswith("naughty-little-demon Easy")
    assert sum(row["target"].values()) == sum(row["tracked"].values()) == row["notes"] > 0
    assert row["lost"] == sum(v for k, v in row["flips"].items() if k.startswith("good->"))
    assert 0.0 <= row["blade_error_deg"] < 45.0 and row["mean_hand_error_m"] < 0.2
    assert "naughty-little-demon Easy" in capsys.readouterr().out

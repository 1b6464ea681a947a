"""The training curve against wall time (experiments.tracker_curve) from runs' metrics.jsonl."""

import json

import pytest


def _metrics(path, first: int, n: int, err: float) -> None:
    rows = [{"iteration": first + i, "iter_s": 30.0, "rollout_s": 20.0, "steps_per_s": 409.6, "terminations": 60,
             "pos_err_head": err, "pos_err_left": 2 * err, "pos_err_right": 2 * err} for i in range(n)]
    path.write_text("".join(json.dumps(r) + "\n" for r in rows))


def test_resumed_runs_continue_the_wall_clock_and_the_table_sums_up(tmp_path):
    from experiments.tracker_curve import load, plot, table

    _metrics(tmp_path / "a.jsonl", 1, 4, 0.04)
    _metrics(tmp_path / "b.jsonl", 5, 4, 0.02)
    c = load([tmp_path / "a.jsonl", tmp_path / "b.jsonl"])
    assert c["wall_min"][-1] == pytest.approx(8 * 30 / 60) and list(c["iteration"]) == list(range(1, 9))
    # 8192 control steps at 30 Hz are 4.55 world-minutes: 60 terminations are 13.2 a world-minute
    assert c["term_per_min"][0] == pytest.approx(60 / (409.6 * 20 / 30 / 60))
    rows = table(c, 2).splitlines()
    assert rows[2].startswith("| 1-4 | 2 | 0.040 | 0.080 | 0.080 |") and rows[3].startswith("| 5-8 | 4 | 0.020 |")
    plot(c, tmp_path / "curve.png", 2, "test")
    assert (tmp_path / "curve.png").read_bytes()[:4] == b"\x89PNG"

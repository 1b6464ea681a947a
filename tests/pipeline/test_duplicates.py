"""Inputs are identified by content: copies under other names are counted duplicates, never new recordings."""

from __future__ import annotations

import json
from pathlib import Path

from cli_helpers import invoke as _invoke
from reliability_inputs import CHEAP_RUN, write_bsors

from pipeline.lake import Lake


def _last_run(lake: Lake, stage: str) -> dict:
    return [r for r in lake.read("runs").to_pylist() if r["stage"] == stage][-1]


def test_the_same_bytes_under_five_names_are_one_recording(tmp_path):
    src = write_bsors(tmp_path / "in", 2)
    copies = tmp_path / "copies"
    copies.mkdir()
    for name in ("a", "b", "c", "d"):
        (copies / f"{name}.bsor").write_bytes(src[0].read_bytes())
    lk = tmp_path / "lk"
    assert _invoke("--lake", str(lk), "add", *map(str, src), str(copies)).exit_code == 0
    res = _invoke("--lake", str(lk), *CHEAP_RUN)
    assert res.exit_code == 0, res.output
    assert "4 duplicate input(s) not ingested again" in res.output
    lake = Lake(lk)
    replays = lake.read("replays").to_pylist()
    # one recording per content: the first copy in inbox order (a.bsor) stands for rec0's bytes
    assert sorted(r["recording_id"] for r in replays) == ["a", "rec1"]
    run = _last_run(lake, "ingest_replays")
    # rows in = recordings kept + quarantined, and the duplicates are among the quarantined
    assert run["rows_in"] == 6 and run["rows_quarantined"] == 4
    assert run["rows_in"] == len(replays) + run["rows_quarantined"]
    ledger = {r["path"]: r["status"] for r in lake.read("ingested_inputs").to_pylist()}
    assert sorted(p for p, s in ledger.items() if s == "duplicate") == [f"replays/{n}.bsor" for n in ("b", "c", "d", "rec0")]
    reasons = [r["reason"] for r in lake.read("quarantine").to_pylist()]
    assert len(reasons) == 4 and all(r.startswith("duplicate: same content") and "replays/a.bsor" in r for r in reasons)
    motion_rows = lake.read("replay_motion").num_rows
    # nothing new: the next run redoes nothing and counts nothing twice
    res = _invoke("--lake", str(lk), *CHEAP_RUN)
    assert res.exit_code == 0 and lake.read("replay_motion").num_rows == motion_rows


def test_a_renamed_copy_added_later_is_a_duplicate_of_the_first(tmp_path):
    from robosaber.formats.xror import write_xror
    from robosaber.synthetic.recording import make_synthetic_recording

    xror = tmp_path / "in" / "take.xror"
    xror.parent.mkdir()
    xror.write_bytes(write_xror(make_synthetic_recording(seed=7, n_frames=3000)))  # no $id: the id is the name
    bsor = write_bsors(tmp_path / "in", 1)[0]
    lk = tmp_path / "lk"
    assert _invoke("--lake", str(lk), "add", str(xror), str(bsor)).exit_code == 0
    assert _invoke("--lake", str(lk), *CHEAP_RUN).exit_code == 0
    later = tmp_path / "later"
    later.mkdir()
    (later / "take-renamed.xror").write_bytes(xror.read_bytes())
    (later / "other-name.bsor").write_bytes(bsor.read_bytes())
    assert _invoke("--lake", str(lk), "add", str(later)).exit_code == 0
    res = _invoke("--lake", str(lk), *CHEAP_RUN)
    assert res.exit_code == 0, res.output
    lake = Lake(lk)
    assert sorted(r["recording_id"] for r in lake.read("replays").to_pylist()) == ["rec0", "take"]
    q = {r["source"]: r["reason"] for r in lake.read("quarantine").to_pylist()}
    assert "replays/take.xror" in q["replays/take-renamed.xror"]
    assert "replays/rec0.bsor" in q["replays/other-name.bsor"]
    run = _last_run(lake, "ingest_replays")
    assert (run["rows_in"], run["rows_quarantined"]) == (2, 2) and "2 duplicate" in run["message"]
    out = json.loads(_invoke("--lake", str(lk), "sql", "SELECT count(*) AS n FROM replays", "--format", "json").output)
    assert out[0]["n"] == 2


def test_a_full_rebuild_keeps_one_copy(tmp_path):
    src = write_bsors(tmp_path / "in", 1)[0]
    lk = tmp_path / "lk"
    raw = Path(Lake(lk).raw_dir) / "replays"
    raw.mkdir(parents=True)
    for name in ("x.bsor", "y.bsor"):
        (raw / name).write_bytes(src.read_bytes())  # dropped into the inbox by hand
    assert _invoke("--lake", str(lk), *CHEAP_RUN).exit_code == 0
    res = _invoke("--lake", str(lk), *CHEAP_RUN, "--force")
    assert res.exit_code == 0, res.output
    assert [r["recording_id"] for r in Lake(lk).read("replays").to_pylist()] == ["x"]

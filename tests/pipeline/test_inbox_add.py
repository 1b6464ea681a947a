"""`robosaber add` follows no links out of an input, reads no special files, bounds sizes, copies atomically."""

from __future__ import annotations

import os
import time
from pathlib import Path

import pytest
from cli_helpers import invoke as _invoke
from reliability_inputs import write_bsors

from pipeline import inbox
from pipeline.inbox import add_inputs, list_inbox
from pipeline.lake import Lake

SECRET = b"root:x:0:0:SECRET-CONTENT-THAT-MUST-STAY-OUT\n"


def _map_folder(folder: Path, seed: int = 0) -> Path:
    from robosaber.formats.mapgen import generate_map, write_map_folder

    return write_map_folder(generate_map(seed, difficulties=("Normal",), duration_s=8.0), folder)


def _lake_holds(root: Path, needle: bytes) -> list[Path]:
    hits = []
    for dirpath, _, files in os.walk(root):
        for f in files:
            p = Path(dirpath) / f
            if not p.is_symlink() and needle in p.read_bytes():
                hits.append(p)
    return hits


def test_links_inside_a_map_are_left_out_and_the_target_stays_out_of_the_lake(tmp_path):
    secret = tmp_path / "passwd"
    secret.write_bytes(SECRET)
    m = _map_folder(tmp_path / "evil-map")
    (m / "cover.jpg").symlink_to(secret)
    (m / "song.egg").symlink_to("/dev/urandom")  # reading it would never end
    (m / "extras").symlink_to(tmp_path, target_is_directory=True)
    lk = tmp_path / "lk"
    t0 = time.monotonic()
    res = _invoke("--lake", str(lk), "add", str(m))
    assert res.exit_code == 0, res.output
    assert time.monotonic() - t0 < 30
    assert "not followed" in res.output
    copied = lk / "raw" / "maps" / "evil-map"
    assert not any(p.is_symlink() for p in copied.rglob("*"))
    assert {p.name for p in copied.iterdir()} == {n for n in os.listdir(m) if not (m / n).is_symlink()}
    res = _invoke("--lake", str(lk), "run", "--until", "ingest_maps", "--set", "runtime.use_ray=false")
    assert res.exit_code == 0, res.output
    assert Lake(lk).read("maps").num_rows == 1
    assert _lake_holds(lk, b"SECRET-CONTENT") == []


def test_links_in_walked_folders_and_special_files_are_refused(tmp_path):
    outside = write_bsors(tmp_path / "outside", 1)[0]
    walked = tmp_path / "walked"
    walked.mkdir()
    write_bsors(walked, 1, start=5)
    (walked / "linked.bsor").symlink_to(outside)
    fifo = tmp_path / "fifo.bsor"
    os.mkfifo(fifo)  # opening it would block: it must be refused without being opened
    results = {Path(r.source).name: r for r in add_inputs(tmp_path / "raw", [walked, fifo, Path("/dev/zero")])}
    assert results["rec5.bsor"].kind == "bsor"
    assert results["linked.bsor"].kind is None and "not followed" in results["linked.bsor"].note
    assert results["fifo.bsor"].kind is None and "not a regular file" in results["fifo.bsor"].note
    assert results["zero"].kind is None
    assert sorted(p.name for p in (tmp_path / "raw" / "replays").iterdir()) == ["rec5.bsor"]


def test_a_link_dropped_into_the_inbox_is_quarantined_not_read(tmp_path):
    secret = tmp_path / "secret.bsor"
    secret.write_bytes(b"\x69\x3d\x2d\x44" + SECRET)
    lk = tmp_path / "lk"
    (lk / "raw" / "replays").mkdir(parents=True)
    (lk / "raw" / "replays" / "link.bsor").symlink_to(secret)
    res = _invoke("--lake", str(lk), "run", "--until", "ingest_replays", "--set", "runtime.use_ray=false")
    assert res.exit_code == 0, res.output
    q = {r["source"]: r["reason"] for r in Lake(lk).read("quarantine").to_pylist()}
    assert "symbolic link" in q["replays/link.bsor"]
    assert Lake(lk).read("inbox_files").num_rows == 0
    assert _lake_holds(lk, b"SECRET-CONTENT") == []


def test_sizes_are_bounded(tmp_path, monkeypatch):
    big = write_bsors(tmp_path / "in", 1)[0]
    monkeypatch.setitem(inbox.MAX_INPUT_BYTES, "bsor", 1000)
    (r,) = add_inputs(tmp_path / "raw", [big])
    assert r.kind is None and "over the 0 MiB limit" in r.note
    m = _map_folder(tmp_path / "map")
    monkeypatch.setattr(inbox, "MAP_TOTAL_BYTES", 200)
    (r,) = add_inputs(tmp_path / "raw", [m])
    assert r.kind is None and "more than" in r.note
    assert list((tmp_path / "raw").rglob("*.*")) == []  # nothing half-copied left behind


def test_an_interrupted_add_leaves_no_half_map(tmp_path, monkeypatch):
    from pipeline import safecopy

    m = _map_folder(tmp_path / "map")
    real = safecopy._copy_fd
    calls = []

    def dies_on_the_second_file(*a, **kw):
        calls.append(a[0])
        if len(calls) == 2:
            raise KeyboardInterrupt  # Ctrl-C half-way through the folder
        return real(*a, **kw)

    monkeypatch.setattr(safecopy, "_copy_fd", dies_on_the_second_file)
    with pytest.raises(KeyboardInterrupt):
        add_inputs(tmp_path / "raw", [m])
    assert list((tmp_path / "raw" / "maps").iterdir()) == []
    # a copy killed outright leaves a partial entry: never listed, and removed by vacuum
    partial = tmp_path / "lk" / "raw" / "maps" / f"{safecopy.PARTIAL_PREFIX}1234abcd-map"
    partial.mkdir(parents=True)
    (partial / "Info.dat").write_text("{}")
    assert list_inbox(tmp_path / "lk" / "raw") == []
    res = _invoke("--lake", str(tmp_path / "lk"), "vacuum")
    assert res.exit_code == 0 and "1 unfinished inbox cop" in res.output
    assert not partial.exists()

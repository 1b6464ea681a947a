"""BOXRR-23 shard streaming on a synthetic shard (users/<c>/<user>.tar + metadata/replays.bson.gz)."""

from __future__ import annotations

import gzip
import io
import tarfile

import bson
import numpy as np
import pytest

from robosaber.errors import InputError, NotBeatSaberError
from robosaber.formats.boxrr import (
    iter_metadata,
    iter_tar_recordings,
    iter_user_tars,
    metadata_doc,
    read_member,
    write_metadata,
    write_user_tar,
)
from robosaber.formats.xror import read_xror, write_xror
from robosaber.synthetic.recording import make_synthetic_recording

USERS = ["3f2a9c1e-0000-4000-8000-000000000001", "a7b0c2d4-0000-4000-8000-000000000002"]


def _tilt_brush_xror() -> bytes:
    doc = bson.decode(write_xror(make_synthetic_recording(seed=99)))
    doc["info"]["software"] = {"app": {"id": "327140", "name": "Tilt Brush"}}
    return bson.encode(doc)


@pytest.fixture()
def shard(tmp_path):
    recs = {}
    for u, user in enumerate(USERS):
        members = {}
        for k in range(2):
            rid = f"rec-{u}-{k}"
            rec = make_synthetic_recording(seed=10 * u + k, n_frames=300, recording_id=rid, user_id=user)
            recs[rid] = rec
            members[rid] = write_xror(rec)
        if u == 1:
            members["tilt"] = _tilt_brush_xror()
        write_user_tar(tmp_path, user, members)
    write_metadata(tmp_path, [metadata_doc(r) for r in recs.values()])
    return tmp_path, recs


def test_synthetic_shard_end_to_end(shard):
    root, recs = shard
    tars = list(iter_user_tars(root))
    assert [t.relative_to(root).as_posix() for t in tars] == [f"users/{u[0]}/{u}.tar" for u in USERS]
    seen, rejected = {}, []
    for tar in tars:
        for member in iter_tar_recordings(tar):
            assert member.error is None and member.key == f"{member.user_id}/{member.recording_id}"
            try:
                rec = read_member(member)
            except NotBeatSaberError as exc:
                rejected.append((member.recording_id, exc.problem))
                continue
            seen[rec.recording_id] = rec
            assert rec.user_id == tar.stem
    assert sorted(seen) == sorted(recs)
    assert rejected and rejected[0][0] == "tilt" and "Tilt Brush" in rejected[0][1]
    for rid, rec in seen.items():
        np.testing.assert_array_equal(rec.frames, recs[rid].frames)
        assert rec.stored_score == recs[rid].stored_score
    docs = list(iter_metadata(root / "metadata/replays.bson.gz"))
    assert [d["_id"] for d in docs] == list(recs)
    assert all(d["num_frames"] == 300 and d["corrupt_user"] == 0 for d in docs)
    assert docs[0]["info"]["software"]["app"]["id"] == "620980"
    assert isinstance(docs[0]["info"]["timestamp"], str)
    # a metadata info (string timestamp) is still an XROR info our reader understands
    x = bson.decode(write_xror(recs["rec-0-0"]))
    x["info"] = docs[0]["info"]
    assert read_xror(bson.encode(x), "m").timestamp == recs["rec-0-0"].timestamp


def test_tar_streams_from_unseekable_fileobj(shard):
    root, _ = shard
    raw = next(iter(iter_user_tars(root))).read_bytes()

    class OneWay(io.RawIOBase):
        def __init__(self, data):
            self._b = io.BytesIO(data)

        def readable(self):
            return True

        def readinto(self, buf):
            chunk = self._b.read(len(buf))
            buf[: len(chunk)] = chunk
            return len(chunk)

    names = [m.name for m in iter_tar_recordings(io.BufferedReader(OneWay(raw)))]
    assert names == [f"{USERS[0]}/rec-0-{k}.xror" for k in range(2)]
    gz = io.BytesIO(gzip.compress(raw))  # 'r|*' also sniffs compressed tars
    assert len(list(iter_tar_recordings(gz))) == 2


def test_per_member_errors_and_corrupt_tars(tmp_path):
    buf = io.BytesIO()
    with tarfile.open(fileobj=buf, mode="w") as tar:
        entries = [("flat.xror", b"x"), ("u/big.xror", b"y" * 100), ("u/ok.xror", b"z"), ("u/readme.txt", b"t")]
        for name, data in entries:
            info = tarfile.TarInfo(name)
            info.size = len(data)
            tar.addfile(info, io.BytesIO(data))
    raw = buf.getvalue()
    members = list(iter_tar_recordings(io.BytesIO(raw), max_member_bytes=50))
    assert [m.name for m in members] == ["flat.xror", "u/big.xror", "u/ok.xror"]
    assert "not <user>/<recording>.xror" in members[0].error.problem
    assert "exceeds" in members[1].error.problem and members[1].data is None
    assert members[2].error is None and members[2].data == b"z"
    with pytest.raises(InputError):
        read_member(members[1])
    with pytest.raises(InputError):
        read_member(members[2])  # not BSON
    with pytest.raises(InputError):
        list(iter_tar_recordings(io.BytesIO(raw[:700])))
    with pytest.raises(InputError):
        list(iter_tar_recordings(io.BytesIO(b"definitely not a tar file" * 40)))
    with pytest.raises(InputError):
        list(iter_tar_recordings(tmp_path / "missing.tar"))


def test_metadata_corruption(tmp_path):
    path = write_metadata(tmp_path, [{"_id": str(i), "n": i} for i in range(5)])
    assert [d["n"] for d in iter_metadata(path)] == list(range(5))
    body = gzip.decompress(path.read_bytes())
    for bad in (body[:-3], body + b"\x02\x00"):
        p = tmp_path / "bad.bson.gz"
        p.write_bytes(gzip.compress(bad))
        with pytest.raises(InputError):
            list(iter_metadata(p))
    p.write_bytes(path.read_bytes()[:-20])  # truncated gzip
    with pytest.raises(InputError):
        list(iter_metadata(p))
    assert list(iter_metadata(io.BytesIO(path.read_bytes())))[4]["n"] == 4

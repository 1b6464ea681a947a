"""The fpzip decoder never hangs: a presumed-deadlocked fork falls back to a fresh interpreter."""

from __future__ import annotations

import numpy as np
import pytest

from robosaber.errors import InputError
from robosaber.formats import xror


def test_subprocess_decoder_matches_in_process_and_rejects_garbage(real_data, monkeypatch):
    data = (real_data / "metaguard-xror" / "sample2.xror").read_bytes()
    direct = xror.read_xror(data, "sample2.xror", isolate_fpzip=False)
    monkeypatch.setattr(xror, "_FORK_DEADLOCKED", True)
    via_subprocess = xror.read_xror(data, "sample2.xror", isolate_fpzip=True)
    assert np.array_equal(direct.frames, via_subprocess.frames)
    assert np.array_equal(direct.notes.note_id, via_subprocess.notes.note_id)
    blob = bytearray(data)
    start = blob.index(b"fpy)")
    blob[start + 40 : start + 400] = bytes(360)  # corrupt a stream body
    with pytest.raises(InputError):
        xror.read_xror(bytes(blob), "corrupt.xror", isolate_fpzip=True)


def test_wait_child_kills_a_child_that_never_finishes():
    import os
    import time

    pid = os.fork()
    if pid == 0:
        time.sleep(60)
        os._exit(0)
    t0 = time.monotonic()
    assert xror._wait_child(pid, 0.3) is None
    assert time.monotonic() - t0 < 5

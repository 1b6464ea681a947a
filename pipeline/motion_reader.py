"""Read recordings' 3p motion from the lake's ``replay_motion`` table, one hive bucket at a time.

``replay_motion`` holds 27-float poses per frame (TorchSaber frame, metres, z up; raw player
coordinates, not height-normalised), partitioned by a hash bucket of the recording id, so reading a
few recordings touches a few small folders and never the whole table.
"""

from __future__ import annotations

from collections import defaultdict

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc

from robosaber.motion.types import Motion3p
from schemas.replays import motion_bucket


def read_motions(lake, recording_ids: list[str], fps: float | None = None) -> tuple[dict[str, Motion3p], dict[str, str]]:
    """``({recording_id: Motion3p}, {recording_id: reason})`` for ``recording_ids``.

    A recording lands in the second dict (with the reason) when it has fewer than 2 frames or, when
    ``fps`` is given, a frame rate other than ``fps`` (within 0.01 Hz); every id is in one of the two."""
    by_bucket: dict[str, list[str]] = defaultdict(list)
    for rid in dict.fromkeys(recording_ids):
        by_bucket[motion_bucket(rid)].append(rid)
    motions: dict[str, Motion3p] = {}
    skipped: dict[str, str] = {}
    for bucket in sorted(by_bucket):
        ids = by_bucket[bucket]
        t = lake.read("replay_motion", columns=["recording_id", "frame", "t", "pose"], partitions={"bucket": [bucket]})
        t = t.filter(pc.is_in(t.column("recording_id"), value_set=pa.array(ids, pa.string())))
        for rid in ids:
            r = t.filter(pc.equal(t.column("recording_id"), rid)).sort_by("frame")
            if r.num_rows < 2:
                skipped[rid] = "fewer than 2 motion frames in replay_motion"
                continue
            times = r.column("t").to_numpy()
            rate = 1.0 / float(np.median(np.diff(times)))
            if fps is not None and abs(rate - fps) > 0.01:
                skipped[rid] = f"motion at {rate:.3f} fps, {fps} needed"
                continue
            pose = r.column("pose").combine_chunks().flatten().to_numpy().reshape(-1, 27)
            motions[rid] = Motion3p.from_pose27(pose, t0=float(times[0]), fps=fps or round(rate, 6))
    return motions, skipped

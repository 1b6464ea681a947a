"""Stage ``ingest_replays``: stream recordings (.bsor, .xror, BOXRR-23 user tars, metadata streams).

Entries stream through Ray Data (``Runtime.stream``): each inbox entry is one block whose streaming
UDF reads a user tar member by member (never extracting it) and yields one row per recording, so a
worker holds one recording at a time and the driver writes each as it arrives; memory is bounded by
the rows in flight, not by the shard or the corpus.

Every recording ends in ``replays`` or in ``quarantine``: unreadable, too short, NaN or
non-monotonic recordings and non-Beat-Saber apps are quarantined with the reader's reason; a
recording id seen before (e.g. the XROR twin of an ingested BSOR) is quarantined as a duplicate.
Modifiers and non-Standard modes are kept with flags (``qc_flags``), and ``link_replays`` decides
usability. Motion is stored as raw 60 fps 3p poses in the TorchSaber frame (no height
normalisation: consumers normalise, so the stored motion stays the player's own).
"""

from __future__ import annotations

from typing import Any, Iterator

import numpy as np
import pyarrow as pa

from pipeline.config import StrictModel
from pipeline.stage import Stage, StageContext
from robosaber.errors import InputError
from robosaber.game.recording import EVENT_BAD, EVENT_BOMB, EVENT_GOOD, EVENT_MISS, Recording
from schemas.replays import REPLAY_EVENTS_SCHEMA, REPLAY_MOTION_SCHEMA, REPLAYS_SCHEMA, motion_bucket


class IngestReplaysConfig(StrictModel):
    #: Recordings with fewer raw frames are quarantined as too short (the paper keeps >= 2048).
    min_frames: int = 2048
    #: Motion sample rate stored in ``replay_motion`` (frames per second).
    fps: float = 60.0


def _one_recording(rec, source: str, cfg: tuple[int, float]) -> tuple[str, Any]:
    """One read recording -> ("ok", tables) or ("bad", (source, reason))."""
    from robosaber.formats.qc import qc_check

    min_frames, fps = cfg
    qc = qc_check(rec, min_frames=min_frames)
    if not qc.ok:
        return "bad", (source, "; ".join(qc.quarantine))
    tables = recording_tables(rec, fps=fps)
    replays = tables["replays"]
    flags = sorted(set(replays.column("qc_flags")[0].as_py() or []) | set(qc.soft))
    replays = replays.set_column(replays.schema.get_field_index("qc_flags"), "qc_flags", pa.array([flags], pa.list_(pa.string())))
    motion = tables["replay_motion"]
    return "ok", {
        "replays": replays.append_column("source_path", pa.array([source], pa.string())),
        "replay_events": tables["replay_events"],
        "replay_motion": motion.append_column(
            "bucket", pa.array([motion_bucket(rec.recording_id)] * motion.num_rows, pa.string())
        ),
    }


def frame_rate_stats(rec: Recording) -> tuple[float, float]:
    """``(duration_s, fps)`` of the usable raw frames: last minus first kept time, 1 / median dt."""
    from robosaber.motion.resample import clean_times

    t = rec.frames[:, 0].astype(np.float64)
    t = t[clean_times(t)]
    if len(t) < 2:
        return 0.0, 0.0
    return float(t[-1] - t[0]), float(1.0 / np.median(np.diff(t)))


def recording_tables(
    rec: Recording,
    fps: float = 60.0,
    normalize_height: bool = False,
    recenter: bool = False,
) -> dict:
    """The lake rows of one recording as pyarrow tables: ``replays``, ``replay_events``, ``replay_motion``.

    ``replays``: one row (:data:`REPLAYS_SCHEMA`); ``recomputed_score`` from
    :func:`robosaber.game.replay_score.recompute_score`; ``frame_count`` raw frames; ``duration_s`` and
    ``fps`` of the usable raw frames. ``replay_events``: one row per note event in file order
    (:data:`REPLAY_EVENTS_SCHEMA`); cut details are null for misses, bombs and garbage blocks, vectors
    split into ``_x/_y/_z`` columns (Unity frame); ``cut_score`` is the points before the multiplier.
    ``replay_motion`` (:data:`REPLAY_MOTION_SCHEMA`): the uniformly resampled motion, one row per
    frame, ``t`` song time (s), ``pose`` a ``fixed_size_list<float32>[27]`` laid out as
    :meth:`Motion3p.to_pose27 <robosaber.motion.types.Motion3p.to_pose27>`: for head, left, right in
    turn, position xyz then the 6-D rotation (first two rotation-matrix columns), TorchSaber frame
    (+x forward, +y left, +z up, metres); empty when fewer than two usable frames exist.
    """
    from robosaber.game.replay_score import note_cut_scores, recompute_score
    from robosaber.motion.convert import recording_to_motion

    replays_schema, events_schema, motion_schema = REPLAYS_SCHEMA, REPLAY_EVENTS_SCHEMA, REPLAY_MOTION_SCHEMA
    ev = rec.notes
    duration, rate = frame_rate_stats(rec)
    row = {
        "recording_id": rec.recording_id, "user_id": rec.user_id, "source": rec.source,
        "app_version": rec.app_version, "game_version": rec.game_version,
        "mod_version": rec.mod_version, "platform": rec.platform,
        "tracking_system": rec.tracking_system, "headset": rec.headset,
        "controller": rec.controller, "map_hash": rec.map_hash, "difficulty": rec.difficulty,
        "difficulty_rank": rec.difficulty_rank, "mode": rec.mode, "modifiers": list(rec.modifiers),
        "left_handed": rec.left_handed, "height": rec.height, "stored_score": rec.stored_score,
        "recomputed_score": recompute_score(rec), "frame_count": rec.frame_count,
        "duration_s": duration, "fps": rate, "n_good": ev.count(EVENT_GOOD),
        "n_bad": ev.count(EVENT_BAD), "n_miss": ev.count(EVENT_MISS), "n_bombs": ev.count(EVENT_BOMB),
        "n_wall_hits": len(rec.walls), "qc_flags": list(rec.qc_flags), "synthetic": rec.synthetic,
    }  # fmt: skip
    replays = pa.Table.from_pylist([row], schema=replays_schema)

    n = len(ev)
    has_cut = np.isin(ev.event_type, (EVENT_GOOD, EVENT_BAD)) & ~ev.garbage
    no_cut = ~has_cut

    def cut_col(values: np.ndarray, typ):
        return pa.array(values, type=typ, mask=no_cut)

    cols = {
        "recording_id": pa.array([rec.recording_id] * n, pa.string()),
        "event_index": pa.array(np.arange(n, dtype=np.int32)),
        "order": pa.array(ev.order.astype(np.int32)),
        "note_id": pa.array(ev.note_id.astype(np.int32)),
        "event_time": pa.array(ev.event_time.astype(np.float32)),
        "spawn_time": pa.array(ev.spawn_time.astype(np.float32)),
        "event_type": pa.array(ev.event_type.astype(np.int8)),
    }
    for name in ("speed_ok", "direction_ok", "saber_type_ok", "was_cut_too_soon"):
        cols[name] = cut_col(getattr(ev, name), pa.bool_())
    cols["saber_speed"] = cut_col(ev.saber_speed, pa.float32())
    for k, axis in enumerate("xyz"):
        cols[f"saber_dir_{axis}"] = cut_col(ev.saber_dir[:, k], pa.float32())
    cols["saber_type"] = cut_col(ev.saber_type.astype(np.int32), pa.int32())
    for name in ("time_deviation", "cut_dir_deviation"):
        cols[name] = cut_col(getattr(ev, name), pa.float32())
    for vec in ("cut_point", "cut_normal"):
        for k, axis in enumerate("xyz"):
            cols[f"{vec}_{axis}"] = cut_col(getattr(ev, vec)[:, k], pa.float32())
    for name in ("cut_distance_to_center", "cut_angle", "before_cut_rating", "after_cut_rating"):
        cols[name] = cut_col(getattr(ev, name), pa.float32())
    cols["cut_score"] = pa.array(note_cut_scores(rec).astype(np.int32))
    cols["garbage"] = pa.array(ev.garbage)
    cols["saber_speed_repaired"] = pa.array(ev.saber_speed_repaired)
    events = pa.Table.from_pydict(cols, schema=events_schema)

    try:
        motion = recording_to_motion(rec, fps=fps, normalize_height=normalize_height, recenter=recenter)
    except InputError:
        motion_table = motion_schema.empty_table()
    else:
        m = len(motion)
        pose = motion.to_pose27().reshape(-1)
        motion_table = pa.Table.from_arrays(
            [
                pa.array([rec.recording_id] * m, pa.string()),
                pa.array(np.arange(m, dtype=np.int32)),
                pa.array(motion.times),
                pa.FixedSizeListArray.from_arrays(pa.array(pose, pa.float32()), 27),
            ],
            schema=motion_schema,
        )
    return {"replays": replays, "replay_events": events, "replay_motion": motion_table}


METADATA_CHUNK = 50_000


def _entry_records(args: tuple[str, str, str, tuple[int, float]]) -> Iterator[tuple[str, Any]]:
    """Stream one inbox entry: yields ("ok", tables) per recording, ("bad", (source, reason)) per
    rejected item and ("meta", table) per chunk of metadata documents. Runs in a Ray Data worker."""
    path, rel, kind, cfg = args
    from robosaber.errors import InputError
    from robosaber.formats.recording import read_recording

    try:
        if kind in ("bsor", "xror"):
            try:
                rec = read_recording(path, rel)
            except InputError as exc:
                yield "bad", (rel, f"unreadable: {exc.problem}")
            else:
                yield _one_recording(rec, rel, cfg)
        elif kind == "boxrr_tar":
            from robosaber.formats.boxrr import iter_tar_recordings, read_member

            for member in iter_tar_recordings(path, source=rel):
                where = f"{rel}:{member.name}"
                try:
                    rec = read_member(member)
                except InputError as exc:
                    yield "bad", (where, f"unreadable: {exc.problem}")
                    continue
                yield _one_recording(rec, where, cfg)
        elif kind == "boxrr_metadata":
            from robosaber.formats.boxrr import iter_metadata

            rows = []
            for doc in iter_metadata(path):
                rows.append(_metadata_row(doc, rel))
                if len(rows) >= METADATA_CHUNK:
                    yield "meta", pa.Table.from_pylist(rows, schema=_metadata_schema())
                    rows = []
            if rows:
                yield "meta", pa.Table.from_pylist(rows, schema=_metadata_schema())
    except InputError as exc:  # a corrupt tar or metadata stream: the rest of it cannot be read
        yield "bad", (rel, f"unreadable after the items before it: {exc.problem}")


def _metadata_row(doc: dict, rel: str) -> dict:
    info = doc.get("info") or {}
    sw = info.get("software") or {}
    act = sw.get("activity") or {}
    return {
        "recording_id": str(doc.get("_id")),
        "user_id": None if doc.get("user_id") is None else str(doc.get("user_id")),
        "app_id": str((sw.get("app") or {}).get("id")) if sw.get("app") else None,
        "song_hash": (str(act.get("songHash"))[:40].upper() if act.get("songHash") else None),
        "difficulty": None if act.get("difficulty") is None else str(act.get("difficulty")),
        "duration_s": None if doc.get("duration") is None else float(doc["duration"]),
        "num_frames": None if doc.get("num_frames") is None else int(doc["num_frames"]),
        "corrupt_user": bool(doc.get("corrupt_user", 0)),
        "source_path": rel,
    }


def _metadata_schema() -> pa.Schema:
    from schemas.replays import BOXRR_METADATA

    return BOXRR_METADATA.schema


class IngestReplays(Stage):
    name = "ingest_replays"
    inputs = ("replays",)
    outputs = ("replays", "replay_events", "replay_motion", "boxrr_metadata")
    raw_kinds = ("bsor", "xror", "boxrr_tar", "boxrr_metadata")
    Config = IngestReplaysConfig
    summary = "stream BSOR/XROR/BOXRR-23 recordings into replays, replay_events, replay_motion"

    def run(self, ctx: StageContext) -> None:
        cfg = (ctx.config.min_frames, ctx.config.fps)
        entries = ctx.new_inputs
        seen: dict[str, str] = {}
        if not ctx.force:
            old = ctx.lake.read("replays", columns=["recording_id", "source_path"])
            seen = dict(zip(old.column("recording_id").to_pylist(), old.column("source_path").to_pylist()))
        counts = {i: [0, 0] for i in range(len(entries))}  # per entry: ok, quarantined
        items = [(str(e.abspath), e.path, e.kind, cfg) for e in entries]
        for i, (status, payload) in ctx.runtime.stream(_entry_records, items, desc="reading recordings"):
            entry = entries[i]
            if status == "bad":
                source, reason = payload
                ctx.quarantine(source, reason, entry.sha256)
                counts[i][1] += 1
            elif status == "meta":
                ctx.buffer("boxrr_metadata", payload)
                counts[i][0] += payload.num_rows
            else:
                rid = payload["replays"].column("recording_id")[0].as_py()
                src = payload["replays"].column("source_path")[0].as_py()
                if rid in seen:
                    ctx.quarantine(src, f"duplicate: recording {rid} already ingested from {seen[rid]}", entry.sha256)
                    counts[i][1] += 1
                    continue
                seen[rid] = src
                for name in ("replays", "replay_events", "replay_motion"):
                    ctx.buffer(name, payload[name])
                counts[i][0] += 1
        for i, entry in enumerate(entries):
            ctx.mark_ingested(entry, *counts[i])
        ctx.rows_in = sum(ok + bad for ok, bad in counts.values())
        ctx.message = f"{len(seen)} recording(s) in lake, {ctx.rows_quarantined} quarantined"

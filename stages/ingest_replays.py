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

import pyarrow as pa

from pipeline.config import StrictModel
from pipeline.stage import Stage, StageContext
from schemas.replays import motion_bucket


class IngestReplaysConfig(StrictModel):
    #: Recordings with fewer raw frames are quarantined as too short (the paper keeps >= 2048).
    min_frames: int = 2048
    #: Motion sample rate stored in ``replay_motion`` (frames per second).
    fps: float = 60.0


def _one_recording(rec, source: str, cfg: tuple[int, float]) -> tuple[str, Any]:
    """One read recording -> ("ok", tables) or ("bad", (source, reason))."""
    from robosaber.formats.recording import qc_check, recording_tables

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

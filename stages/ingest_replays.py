"""Stage ``ingest_replays``: stream recordings (.bsor, .xror, BOXRR-23 user tars, metadata streams).

Each inbox entry is one Ray task; a user tar is streamed member by member (never extracted), so a
worker holds one shard's rows at most, and the driver consumes results as they complete
(``Runtime.imap_unordered``), so memory stays bounded by the shards in flight, not by the corpus.

Every recording ends in ``replays`` or in ``quarantine``: unreadable, too short, NaN or
non-monotonic recordings and non-Beat-Saber apps are quarantined with the reader's reason; a
recording id seen before (e.g. the XROR twin of an ingested BSOR) is quarantined as a duplicate.
Modifiers and non-Standard modes are kept with flags (``qc_flags``), and ``link_replays`` decides
usability. Motion is stored as raw 60 fps 3p poses in the TorchSaber frame (no height
normalisation: consumers normalise, so the stored motion stays the player's own).
"""

from __future__ import annotations

from typing import Any

import pyarrow as pa

from pipeline.config import StrictModel
from pipeline.stage import Stage, StageContext
from schemas.replays import motion_bucket


class IngestReplaysConfig(StrictModel):
    #: Recordings with fewer raw frames are quarantined as too short (the paper keeps >= 2048).
    min_frames: int = 2048
    #: Motion sample rate stored in ``replay_motion`` (frames per second).
    fps: float = 60.0


def _one_recording(rec, source: str, cfg: tuple[int, float], out: dict[str, list], bad: list) -> None:
    from robosaber.formats.recording import qc_check, recording_tables

    min_frames, fps = cfg
    qc = qc_check(rec, min_frames=min_frames)
    if not qc.ok:
        bad.append((source, "; ".join(qc.quarantine), rec.recording_id))
        return
    tables = recording_tables(rec, fps=fps)
    replays = tables["replays"]
    flags = sorted(set(replays.column("qc_flags")[0].as_py() or []) | set(qc.soft))
    replays = replays.set_column(replays.schema.get_field_index("qc_flags"), "qc_flags", pa.array([flags], pa.list_(pa.string())))
    out["replays"].append(replays.append_column("source_path", pa.array([source], pa.string())))
    out["replay_events"].append(tables["replay_events"])
    motion = tables["replay_motion"]
    out["replay_motion"].append(
        motion.append_column("bucket", pa.array([motion_bucket(rec.recording_id)] * motion.num_rows, pa.string()))
    )


def _ingest_entry(args: tuple[str, str, str, tuple[int, float]]) -> dict[str, Any]:
    """Read one inbox entry in a worker: rows per table, quarantined items, recording ids."""
    path, rel, kind, cfg = args
    from robosaber.errors import InputError
    from robosaber.formats.recording import read_recording

    out: dict[str, list] = {"replays": [], "replay_events": [], "replay_motion": [], "boxrr_metadata": []}
    bad: list[tuple[str, str, str | None]] = []
    try:
        if kind in ("bsor", "xror"):
            try:
                rec = read_recording(path, rel)
            except InputError as exc:
                bad.append((rel, f"unreadable: {exc.problem}", None))
            else:
                _one_recording(rec, rel, cfg, out, bad)
        elif kind == "boxrr_tar":
            from robosaber.formats.boxrr import iter_tar_recordings, read_member

            for member in iter_tar_recordings(path, source=rel):
                where = f"{rel}:{member.name}"
                try:
                    rec = read_member(member)
                except InputError as exc:
                    bad.append((where, f"unreadable: {exc.problem}", member.recording_id or None))
                    continue
                _one_recording(rec, where, cfg, out, bad)
        elif kind == "boxrr_metadata":
            from robosaber.formats.boxrr import iter_metadata

            rows = []
            for doc in iter_metadata(path):
                info = doc.get("info") or {}
                sw = info.get("software") or {}
                act = sw.get("activity") or {}
                rows.append(
                    {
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
                )
            out["boxrr_metadata"].append(pa.Table.from_pylist(rows, schema=_metadata_schema()))
    except InputError as exc:  # a corrupt tar or metadata stream: the rest of it cannot be read
        bad.append((rel, f"unreadable: {exc.problem}", None))
    tables = {k: pa.concat_tables(v) for k, v in out.items() if v}
    return {"tables": tables, "bad": bad}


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
        n_recordings = 0
        items = [(str(e.abspath), e.path, e.kind, cfg) for e in entries]
        for i, res in ctx.runtime.imap_unordered(_ingest_entry, items, desc="reading recordings", max_in_flight=4):
            entry = entries[i]
            tables: dict[str, pa.Table] = res["tables"]
            for source, reason, _rid in res["bad"]:
                ctx.quarantine(source, reason, entry.sha256)
            n_bad = len(res["bad"])
            ok = 0
            if "replays" in tables:
                ids = tables["replays"].column("recording_id").to_pylist()
                keep = []
                for rid, src in zip(ids, tables["replays"].column("source_path").to_pylist()):
                    if rid in seen:
                        ctx.quarantine(src, f"duplicate: recording {rid} already ingested from {seen[rid]}", entry.sha256)
                        n_bad += 1
                        keep.append(False)
                    else:
                        seen[rid] = src
                        keep.append(True)
                ok = sum(keep)
                if ok:
                    keep_ids = pa.array([r for r, k in zip(ids, keep) if k], pa.string())
                    import pyarrow.compute as pc

                    for name in ("replays", "replay_events", "replay_motion"):
                        t = tables[name]
                        ctx.write(name, t.filter(pc.is_in(t.column("recording_id"), value_set=keep_ids)))
            if "boxrr_metadata" in tables:
                ctx.write("boxrr_metadata", tables["boxrr_metadata"])
                ok += tables["boxrr_metadata"].num_rows
            n_recordings += ok + n_bad if entry.kind != "boxrr_metadata" else 0
            ctx.mark_ingested(entry, ok, n_bad)
        ctx.rows_in = n_recordings + sum(1 for e in entries if e.kind == "boxrr_metadata")
        ctx.message = f"{len(seen)} recording(s) in lake, {ctx.rows_quarantined} quarantined"

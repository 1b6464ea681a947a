"""Stage ``ingest_maps``: read every new map in the inbox (zips and folders) in parallel on Ray.

Each map is parsed by ``robosaber.formats.maps.read_map`` in a Ray task; a bad map becomes a
quarantine row with the reader's precise reason and the stage goes on. A map whose BeatSaver hash is
already in the lake (the same version uploaded twice) is recorded in ``quarantine`` as a duplicate,
so every inbox entry ends up either in ``maps`` or in ``quarantine``.
"""

from __future__ import annotations

import pyarrow as pa

from pipeline.config import StrictModel
from pipeline.stage import Stage, StageContext


class IngestMapsConfig(StrictModel):
    #: Largest single file accepted inside a map (MiB).
    max_file_mb: float = 64.0
    #: Largest total uncompressed size of a map (MiB); guards against zip bombs.
    max_total_mb: float = 256.0


def _read_one(args: tuple[str, str, float, float]) -> tuple[str, object]:
    path, rel, max_file_mb, max_total_mb = args
    from robosaber.errors import InputError
    from robosaber.formats.maps import map_tables, read_map

    try:
        bm = read_map(path, max_file_bytes=int(max_file_mb * 2**20), max_total_bytes=int(max_total_mb * 2**20))
        bm.source = rel
        return "ok", (bm.hash, map_tables(bm))
    except InputError as exc:
        return "bad", str(exc)  # keeps the file inside the map that is at fault


class IngestMaps(Stage):
    name = "ingest_maps"
    inputs = ("maps",)
    outputs = ("maps", "difficulties", "map_objects")
    raw_kinds = ("map",)
    Config = IngestMapsConfig
    summary = "parse new maps (v2/v3/v4, zips and folders) into maps, difficulties, map_objects"

    def run(self, ctx: StageContext) -> None:
        cfg = ctx.config
        entries = ctx.new_inputs
        ctx.rows_in = len(entries)
        results = ctx.runtime.map(
            _read_one,
            [(str(e.abspath), e.path, cfg.max_file_mb, cfg.max_total_mb) for e in entries],
            desc="reading maps",
        )
        known = set() if ctx.force else set(ctx.lake.read("maps", columns=["map_hash"]).column("map_hash").to_pylist())
        out: dict[str, list[pa.Table]] = {"maps": [], "difficulties": [], "map_objects": []}
        for entry, (status, payload) in zip(entries, results):
            if status == "bad":
                ctx.quarantine(entry.path, str(payload), entry.sha256)
                ctx.mark_ingested(entry, 0, 1)
                continue
            h, tables = payload
            if h in known:
                ctx.quarantine(entry.path, f"duplicate: map {h} is already in the lake", entry.sha256)
                ctx.mark_ingested(entry, 0, 1)
                continue
            known.add(h)
            for name, t in tables.items():
                out[name].append(t)
            ctx.mark_ingested(entry, 1, 0)
        for name, parts in out.items():
            if parts:
                ctx.write(name, pa.concat_tables(parts))
            elif ctx.force:
                ctx.write(name, pa.Table.from_pylist([], schema=ctx.lake.read(name).schema))
        n_ok = len(out["maps"])
        ctx.message = f"{n_ok} map(s), {ctx.rows_quarantined} quarantined"

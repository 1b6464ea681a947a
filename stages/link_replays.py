"""Stage ``link_replays``: join every replay to its map difficulty and decide whether it is usable.

Recomputed whenever replays or difficulties change, so a recording ingested before its map arrived
is linked by the run that brings the map. Usable = the map is in the lake, Standard mode, no
modifiers, and a stored score (the paper's quality control).
"""

from __future__ import annotations

import pyarrow as pa

from pipeline.stage import Stage, StageContext
from schemas.replays import REPLAY_LINKS


class LinkReplays(Stage):
    name = "link_replays"
    inputs = ("replays", "difficulties")
    outputs = ("replay_links",)
    summary = "link replays to map difficulties in the lake; flag usable recordings"

    def run(self, ctx: StageContext) -> None:
        reps = ctx.lake.read("replays", columns=["recording_id", "map_hash", "difficulty", "mode", "modifiers", "stored_score"])
        diffs = ctx.lake.read("difficulties", columns=["map_hash", "characteristic", "difficulty"])
        have = {(h, c.lower(), d.lower()) for h, c, d in zip(*(diffs.column(n).to_pylist() for n in diffs.column_names))}
        rows = []
        for r in reps.to_pylist():
            mode = r["mode"] or "Standard"
            in_lake = (r["map_hash"], mode.lower(), (r["difficulty"] or "").lower()) in have
            std = mode == "Standard" and not r["modifiers"]
            has_score = r["stored_score"] is not None
            reasons = []
            if not in_lake:
                reasons.append("map not in lake")
            if mode != "Standard":
                reasons.append(f"mode {mode}")
            if r["modifiers"]:
                reasons.append("modifiers " + ",".join(r["modifiers"]))
            if not has_score:
                reasons.append("no stored score")
            rows.append(
                {
                    "recording_id": r["recording_id"],
                    "map_hash": r["map_hash"],
                    "difficulty": r["difficulty"],
                    "mode": mode,
                    "map_in_lake": in_lake,
                    "standard_unmodified": std,
                    "has_score": has_score,
                    "usable": in_lake and std and has_score,
                    "reason": "; ".join(reasons) or None,
                }
            )
        ctx.rows_in = reps.num_rows
        ctx.write("replay_links", pa.Table.from_pylist(rows, schema=REPLAY_LINKS.schema), mode="overwrite")
        ctx.message = f"{sum(r['usable'] for r in rows)} usable of {len(rows)}"

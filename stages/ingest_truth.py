"""Stage ``ingest_truth``: the demo corpus's truth (synthetic users' skills) into ``synthetic_users``.

Only evaluation reads this table (``psp_eval`` compares predictions with it); no predicting stage
does, so a prediction can never see the answer.
"""

from __future__ import annotations

import json

import pyarrow as pa

from pipeline.stage import Stage, StageContext
from schemas.scores import SYNTHETIC_USERS


class IngestTruth(Stage):
    name = "ingest_truth"
    inputs = ()
    outputs = ("synthetic_users",)
    raw_kinds = ("synthetic_truth",)
    summary = "load the demo corpus truth (synthetic users' skill vectors), for evaluation only"

    def run(self, ctx: StageContext) -> None:
        rows = []
        for entry in ctx.new_inputs:
            ok = 0
            try:
                lines = entry.abspath.read_text().splitlines()
                for line in lines[1:]:
                    if line.strip():
                        r = json.loads(line)
                        rows.append({**{k: r[k] for k in ("user_id", "ability", "skill_json", "n_plays")}, "source_path": entry.path})
                        ok += 1
            except (OSError, ValueError, KeyError) as exc:
                ctx.quarantine(entry.path, f"unreadable truth file: {exc}", entry.sha256)
                ctx.mark_ingested(entry, 0, 1)
                continue
            ctx.mark_ingested(entry, ok, 0)
        ctx.rows_in = len(ctx.new_inputs)
        ctx.write("synthetic_users", pa.Table.from_pylist(rows, schema=SYNTHETIC_USERS.schema))

"""Stage ``score_replays``: run every linked replay's own motion through TorchSaber (each rule set
of ``rules``, by name of :data:`robosaber.torchsaber.config.RULE_SETS`; default both families).

For each replay whose map is in the lake, the recording and its map are re-read from the inbox
(a BOXRR-23 tar is streamed up to the member) and compared per note with what the game recorded
(``robosaber.torchsaber.validate.compare_with_recording``). Rows go to ``replay_scores``.
"""

from __future__ import annotations

from pathlib import Path

import pyarrow as pa
from pydantic import field_validator

from pipeline.config import StrictModel
from pipeline.stage import Stage, StageContext
from schemas.scores import REPLAY_SCORES


class ScoreReplaysConfig(StrictModel):
    #: Rule sets by name (``torchsaber``, ``torchsaber_paper``, ``game``); one row per replay and name.
    rules: list[str] = ["torchsaber", "game"]
    #: Score only replays usable for training (Standard, no modifiers, score present).
    usable_only: bool = False

    @field_validator("rules")
    @classmethod
    def _known_rule_sets(cls, names: list[str]) -> list[str]:
        # imported here: the stage graph is built without importing TorchSaber (and warp)
        from robosaber.torchsaber.config import RULE_SETS

        unknown = [n for n in names if n not in RULE_SETS]
        if unknown:
            raise ValueError(f"unknown rule set(s) {', '.join(map(repr, unknown))}; known: {', '.join(RULE_SETS)}")
        return names


def load_raw_recording(raw_dir: str, source_path: str):
    """Re-read a recording from the inbox: a file path, or ``<tar path>:<member>`` for BOXRR tars."""
    from robosaber.formats.recording import read_recording

    raw = Path(raw_dir)
    if ":" in source_path:
        tar_rel, member_name = source_path.split(":", 1)
        from robosaber.formats.boxrr import iter_tar_recordings, read_member

        for member in iter_tar_recordings(raw / tar_rel, source=tar_rel):
            if member.name == member_name:
                return read_member(member)
        raise FileNotFoundError(f"{source_path}: member not found in the tar")
    return read_recording(raw / source_path, source_path)


def _score_one(args: tuple[str, str, str, str, str, list[str]]) -> list[dict] | str:
    raw_dir, rec_source, map_source, characteristic, difficulty, rules = args
    from robosaber.errors import InputError
    from robosaber.formats.maps import read_map
    from robosaber.torchsaber.config import rule_set
    from robosaber.torchsaber.validate import compare_with_recording

    try:
        rec = load_raw_recording(raw_dir, rec_source)
        diff = read_map(Path(raw_dir) / map_source).difficulty(difficulty, characteristic)
    except (InputError, FileNotFoundError, KeyError) as exc:
        return f"cannot score: {exc}"
    rows = []
    for rule in rules:
        out = compare_with_recording(rec, diff, rule_set(rule))
        pe = out.get("points_exact")
        rows.append(
            {
                "recording_id": rec.recording_id,
                "map_hash": rec.map_hash,
                "difficulty": rec.difficulty,
                "rules": rule,
                "ts_score": float(out["ts_score"]),
                "r_bomb": out.get("r_bomb"),
                "r_obstacle": out.get("r_obstacle"),
                "simulated_score": out["simulated_score"],
                "simulated_max_score": out.get("simulated_max_score"),
                "stored_score": out["stored_score"],
                "recomputed_score": out["recomputed_score"],
                "n_notes": int(out["n_notes"]),
                "note_agreement": out["note_agreement"],
                "mistakes": out["mistakes"],
                "mistakes_caught": out["mistakes_caught"],
                "good_flagged": out["good_flagged"],
                "points_exact": None if pe is None else float(pe["all"]),
                "sim_seconds": float(out["sim_seconds"]),
            }
        )
    return rows


class ScoreReplays(Stage):
    name = "score_replays"
    inputs = ("replays", "replay_links", "maps")
    outputs = ("replay_scores",)
    Config = ScoreReplaysConfig
    summary = "score each linked replay's motion with TorchSaber against its recorded events"

    def run(self, ctx: StageContext) -> None:
        links = {r["recording_id"]: r for r in ctx.lake.read("replay_links").to_pylist()}
        reps = ctx.lake.read("replays", columns=["recording_id", "source_path", "mode"]).to_pylist()
        maps = {r["map_hash"]: r["source"] for r in ctx.lake.read("maps", columns=["map_hash", "source"]).to_pylist()}
        items = []
        for r in reps:
            link = links.get(r["recording_id"])
            if link is None or not link["map_in_lake"] or (ctx.config.usable_only and not link["usable"]):
                continue
            items.append(
                (ctx.lake.raw_dir, r["source_path"], maps[link["map_hash"]], link["mode"], link["difficulty"], list(ctx.config.rules))
            )
        ctx.rows_in = len(items)
        rows: list[dict] = []
        for i, res in ctx.runtime.imap_unordered(_score_one, items, desc="scoring replays"):
            if isinstance(res, str):
                ctx.quarantine(items[i][1], res)
            else:
                rows.extend(res)
        ctx.write("replay_scores", pa.Table.from_pylist(rows, schema=REPLAY_SCORES.schema), mode="overwrite")
        agree = [r["note_agreement"] for r in rows if r["rules"] == "game" and r["note_agreement"] is not None]
        if agree:
            ctx.message = f"{len(items)} replay(s); game-rule note agreement {sum(agree) / len(agree):.4f}"

"""Stage ``report_corpus``: the corpus overview report (every play's score against its map's note density).

Each replay with a stored score is joined to its difficulty (``replays.stored_score /
difficulties.max_score``, a fraction of the perfect score) and coloured by its player's skill: the
synthetic users' true ability when the lake holds the demo truth (this is an evaluation report, so it
may read ``synthetic_users``), else the player's mean normalised score. The page
(:func:`robosaber.reports.render_corpus_report`) goes to ``<lake>/reports/corpus/`` with the
"synthetic data" banner when the replays are synthetic; a ``reports`` row records it.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path

import duckdb
import pyarrow as pa

from pipeline.config import StrictModel
from pipeline.lake import Lake
from pipeline.stage import Stage, StageContext
from schemas.population import REPORTS

REPORT_DIR = "reports/corpus"

CORPUS_SQL = """
WITH plays AS (
    SELECT r.user_id, r.map_hash, r.difficulty, d.nps,
           CAST(r.stored_score AS DOUBLE) / d.max_score AS score,
           coalesce(r.synthetic, false) OR coalesce(r.platform, '') = 'synthetic'
               OR coalesce(r.mod_version, '') LIKE 'robosaber-synthetic%' AS synthetic_play
    FROM replays r
    JOIN difficulties d
      ON d.map_hash = r.map_hash AND d.difficulty = r.difficulty
     AND d.characteristic = coalesce(r.mode, 'Standard')
    WHERE r.stored_score IS NOT NULL AND d.max_score > 0 AND r.user_id IS NOT NULL
      AND ($ALL_CHARACTERISTICS OR coalesce(r.mode, 'Standard') = 'Standard')
), player_mean AS (
    SELECT user_id, avg(score) AS mean_score FROM plays GROUP BY user_id
)
SELECT p.user_id AS player_id, p.map_hash || '/' || p.difficulty AS map_id, p.nps AS notes_per_second,
       p.score, m.mean_score, t.ability, p.synthetic_play
FROM plays p
JOIN player_mean m USING (user_id)
LEFT JOIN synthetic_users t ON t.user_id = p.user_id
ORDER BY p.map_hash, p.difficulty, p.user_id
"""


class ReportCorpusConfig(StrictModel):
    #: Also plot plays of non-Standard characteristics (One Saber, 360, ...).
    all_characteristics: bool = False
    title: str = "Corpus: scores against note density"


def publish_dir(lake: Lake, local_dir: Path, rel: str) -> None:
    """Copy a rendered report folder to ``<lake>/<rel>`` (replacing it); object stores via ``lake.fs``."""
    if lake.local:
        dest = Path(lake.abspath(rel))
        if dest.resolve() == local_dir.resolve():
            return
        shutil.rmtree(dest, ignore_errors=True)
        shutil.copytree(local_dir, dest)
        return
    for root, _, files in os.walk(local_dir):
        for name in files:
            src = Path(root) / name
            target = lake._p(rel, *src.relative_to(local_dir).parts)
            lake.fs.create_dir(os.path.dirname(target), recursive=True)
            with open(src, "rb") as f, lake.fs.open_output_stream(target) as out:
                out.write(f.read())


def corpus_plays(lake: Lake, all_characteristics: bool = False) -> pa.Table:
    """One row per scored play: ``player_id, map_id, notes_per_second, score, skill, skill_source, synthetic_play``.

    ``skill`` is the true ability when every player has a ``synthetic_users`` row (one scale for all),
    else the player's mean normalised score (``skill_source`` says which).
    """
    con = duckdb.connect()
    try:
        for name in ("replays", "difficulties", "synthetic_users"):
            con.register(name, lake.read(name))
        t = con.sql(CORPUS_SQL.replace("$ALL_CHARACTERISTICS", "TRUE" if all_characteristics else "FALSE")).to_arrow_table()
    finally:
        con.close()
    use_truth = t.num_rows > 0 and t.column("ability").null_count == 0
    skill = t.column("ability" if use_truth else "mean_score").cast(pa.float64())
    source = "true ability (synthetic_users)" if use_truth else "mean normalised score"
    t = t.drop_columns(["ability", "mean_score"]).append_column("skill", skill)
    return t.append_column("skill_source", pa.array([source] * t.num_rows, pa.string()))


class ReportCorpus(Stage):
    name = "report_corpus"
    inputs = ("replays", "difficulties", "synthetic_users")
    outputs = ("reports",)
    Config = ReportCorpusConfig
    summary = "render the corpus report (score vs notes per second by player skill) to <lake>/reports/corpus/"

    def run(self, ctx: StageContext) -> None:
        from robosaber.reports import render_corpus_report

        plays = corpus_plays(ctx.lake, ctx.config.all_characteristics)
        ctx.rows_in = plays.num_rows
        if plays.num_rows == 0:
            ctx.message = "no scored plays joined to a difficulty; no report"
            ctx.write("reports", REPORTS.empty(), mode="overwrite")
            return
        synthetic = bool(any(plays.column("synthetic_play").to_pylist()))
        with tempfile.TemporaryDirectory() as tmp:
            local = Path(ctx.lake.abspath(REPORT_DIR)) if ctx.lake.local else Path(tmp) / "corpus"
            if ctx.lake.local:
                shutil.rmtree(local, ignore_errors=True)
            render_corpus_report(local, plays, synthetic=synthetic, title=ctx.config.title)
            publish_dir(ctx.lake, local, REPORT_DIR)
        row = {"name": "corpus", "path": f"{REPORT_DIR}/index.html", "run_id": ctx.run_id, "synthetic": synthetic}
        ctx.write("reports", pa.Table.from_pylist([row], schema=REPORTS.schema), mode="overwrite")
        ctx.message = (
            f"{plays.num_rows} play(s); skill = {plays.column('skill_source')[0].as_py()}; "
            f"{ctx.lake.abspath(REPORT_DIR)}/index.html"
        )

"""Lake queries that more than one caller needs (a stage and a CLI command), in one place.

:func:`psp_inputs` is what the personalised score prediction trains on: a human's score on a map
difficulty is their best ``replays.stored_score / difficulties.max_score``; an agent's score is
``game_score / max_score`` of its run (or its TorchSaber ``ts_score``). A map difficulty is one
"map" of the model (``<hash>|<characteristic>/<difficulty>``). The ``psp_eval`` stage and
``robosaber playtest`` both read it.
"""

from __future__ import annotations

import duckdb
import pyarrow as pa

from pipeline.lake import Lake

HUMAN_SQL = """
SELECT r.user_id AS player_id,
       r.map_hash || '|' || d.characteristic || '/' || d.difficulty AS map_id,
       max(CAST(r.stored_score AS DOUBLE) / d.max_score) AS score,
       count(*) AS n_plays
FROM replays r
JOIN difficulties d
  ON d.map_hash = r.map_hash AND d.difficulty = r.difficulty AND d.characteristic = coalesce(r.mode, 'Standard')
LEFT JOIN replay_links l ON l.recording_id = r.recording_id
WHERE r.stored_score IS NOT NULL AND d.max_score > 0 AND r.user_id IS NOT NULL
  AND ($USABLE_ONLY = FALSE OR coalesce(l.usable, FALSE))
GROUP BY 1, 2
ORDER BY 2, 1
"""

AGENT_SQL = """
SELECT agent_id,
       map_hash || '|' || characteristic || '/' || difficulty AS map_id,
       seed,
       CASE WHEN $TS_SCORE THEN ts_score ELSE CAST(game_score AS DOUBLE) / max_score END AS score
FROM agent_scores
WHERE max_score > 0
ORDER BY 2, 1, 3
"""

RUNS_SQL = """
SELECT DISTINCT a.agent_id, a.lookahead_s, a.physics, a.hand_mass_scale, s.seed
FROM agents a JOIN agent_scores s ON s.agent_id = a.agent_id
ORDER BY 1, 5
"""

SYNTHETIC_SQL = """
SELECT coalesce(bool_or(coalesce(synthetic, false) OR coalesce(platform, '') = 'synthetic'
                        OR coalesce(mod_version, '') LIKE 'robosaber-synthetic%'), false)
FROM replays
"""

def _query(con: duckdb.DuckDBPyConnection, sql: str, **flags: bool) -> pa.Table:
    for k, v in flags.items():
        sql = sql.replace(f"${k.upper()}", "TRUE" if v else "FALSE")
    return con.sql(sql).to_arrow_table()


def psp_inputs(lake: Lake, usable_only: bool = True, agent_score: str = "game") -> dict[str, pa.Table]:
    """``human_scores`` (player_id, map_id, score, n_plays), ``agent_scores`` (agent_id, map_id, seed,
    score by ``agent_score``), ``agent_game_scores`` (the same with the game-rule score fraction,
    which ``psp_predictions`` needs whatever ``agent_score`` is) and ``agent_runs`` (agent_id,
    lookahead_s, physics, hand_mass_scale, seed) from the lake, plus ``synthetic`` (one bool), all
    from one read of the tables. Never reads ``synthetic_users``."""
    con = duckdb.connect()
    try:
        for name in ("replays", "difficulties", "replay_links", "agents", "agent_scores"):
            con.register(name, lake.read(name))
        agent = _query(con, AGENT_SQL, ts_score=agent_score == "torchsaber")
        return {
            "human_scores": _query(con, HUMAN_SQL, usable_only=usable_only),
            "agent_scores": agent,
            "agent_game_scores": agent if agent_score == "game" else _query(con, AGENT_SQL, ts_score=False),
            "agent_runs": _query(con, RUNS_SQL),
            "synthetic": bool(con.sql(SYNTHETIC_SQL).fetchall()[0][0]),
        }
    finally:
        con.close()

"""Population tables: Robo-Saber agents, their playtest scores and per-note outcomes, reports, PSP metrics.

* ``agents``: one row per agent variant (a kinematic generator or scripted player with a lookahead,
  optionally tracked by the physics policy with a hand-mass scale); ``definition_json`` is the full
  definition the ``agent_id`` is derived from, so an id always means the same player.
* ``agent_scores``: one row per playtest unit (map difficulty, agent, seed).
* ``agent_note_outcomes``: the outcome of every note of every unit (optional, for hardest sections).
* ``reports``: HTML reports the pipeline rendered into ``<lake>/reports/``.
* ``psp_metrics``: personalised-score-prediction experiment results (MSE / Pearson r with SEs).
* ``psp_predictions``: predicted scores of every human player on the map difficulties their scores did not train.
"""

from __future__ import annotations

import pyarrow as pa

from schemas.registry import TableSchema, register

AGENTS = register(
    TableSchema(
        name="agents",
        version=1,
        key=("agent_id",),
        description="Robo-Saber agent variants: kind (generator / scripted, kinematic / physics), lookahead, hand mass, model.",
        schema=pa.schema(
            [
                pa.field("agent_id", pa.string(), nullable=False),
                # e.g. "scripted-kinematic", "generator-kinematic", "generator-physics"
                pa.field("kind", pa.string(), nullable=False),
                pa.field("lookahead_s", pa.float64(), nullable=False),
                pa.field("physics", pa.bool_(), nullable=False),
                pa.field("hand_mass_scale", pa.float64(), nullable=False),
                # content hash of the model file(s) used, or "scripted:<preset>" for the scripted player
                pa.field("model_version", pa.string(), nullable=False),
                pa.field("definition_json", pa.string(), nullable=False),
            ]
        ),
    )
)

AGENT_SCORES = register(
    TableSchema(
        name="agent_scores",
        # v2: who played (kind, hand mass, lookahead), the game-rule outcome (score fraction, fail and
        # when, walls hit) and what the physics did (hand / head error, numerical failures); v1 rows
        # are not read, and the playtest stage replays them on its next run; v3: hand_excursions (and
        # the tracker's reset rule it comes with: sabers reset from 1 m, the head from 0.5 m)
        version=3,
        key=("map_hash", "characteristic", "difficulty", "agent_id", "seed"),
        description="One Robo-Saber playtest run per (map difficulty, agent, seed): who played, TorchSaber and "
                    "game-rule scores, fail, and for physics agents tracking error, resets and falls.",
        schema=pa.schema(
            [
                pa.field("map_hash", pa.string(), nullable=False),
                pa.field("characteristic", pa.string(), nullable=False),
                pa.field("difficulty", pa.string(), nullable=False),
                pa.field("agent_id", pa.string(), nullable=False),
                # "kinematic" (the motion scored as it is) or "physics" (tracked by the humanoid)
                pa.field("kind", pa.string(), nullable=False),
                pa.field("hand_mass_scale", pa.float64(), nullable=False),
                pa.field("lookahead_s", pa.float64(), nullable=False),
                pa.field("seed", pa.int64(), nullable=False),
                # r_TS of the torchsaber rule set (0..1)
                pa.field("ts_score", pa.float64(), nullable=False),
                # score with the game's rules and combo multiplier, and the perfect score of the same notes
                pa.field("game_score", pa.int64(), nullable=False),
                pa.field("max_score", pa.int64(), nullable=False),
                # game_score / max_score
                pa.field("score", pa.float64(), nullable=False),
                # the game's fail (energy down to 0) or, for physics, a fall; song time of it (s), null if none
                pa.field("failed", pa.bool_(), nullable=False),
                pa.field("failed_at_s", pa.float64()),
                # "energy" (the game's fail: misses, bad cuts, walls, bombs) or "fall" (physics); null if not failed
                pa.field("fail_reason", pa.string()),
                pa.field("n_good", pa.int64(), nullable=False),
                pa.field("n_bad", pa.int64(), nullable=False),
                pa.field("n_miss", pa.int64(), nullable=False),
                # walls the head entered, bombs cut
                pa.field("walls_hit", pa.int64(), nullable=False),
                pa.field("bombs_hit", pa.int64(), nullable=False),
                pa.field("wall_time_s", pa.float64(), nullable=False),
                # physics agents only (null for kinematic agents): falls, resets (teleports back onto the
                # reference), numerical failures of the simulation, mean hand and head error (m) against
                # the kinematic target
                pa.field("falls", pa.int64()),
                pa.field("resets", pa.int64()),
                # a saber more than 0.5 m off its target, left to the physics (no reset)
                pa.field("hand_excursions", pa.int64()),
                pa.field("sim_unstable", pa.int64()),
                pa.field("mean_hand_error_m", pa.float64()),
                pa.field("mean_head_error_m", pa.float64()),
                # "<map_hash>|<characteristic>/<difficulty>|<agent_id>|<seed>": the unit's identity, for resume checks
                pa.field("unit_id", pa.string(), nullable=False),
            ]
        ),
    )
)

AGENT_NOTE_OUTCOMES = register(
    TableSchema(
        name="agent_note_outcomes",
        version=1,
        key=("map_hash", "characteristic", "difficulty", "agent_id", "seed", "note_index"),
        description="Game-rule outcome of every note in every playtest run (good, bad, miss), for hardest sections.",
        schema=pa.schema(
            [
                pa.field("map_hash", pa.string(), nullable=False),
                pa.field("characteristic", pa.string(), nullable=False),
                pa.field("difficulty", pa.string(), nullable=False),
                pa.field("agent_id", pa.string(), nullable=False),
                pa.field("seed", pa.int64(), nullable=False),
                # index into the difficulty's notes in time order (colour notes and chain links)
                pa.field("note_index", pa.int64(), nullable=False),
                pa.field("time_s", pa.float64(), nullable=False),
                pa.field("outcome", pa.string(), nullable=False),
            ]
        ),
    )
)

REPORTS = register(
    TableSchema(
        name="reports",
        version=1,
        key=("name",),
        description="HTML reports rendered into <lake>/reports/ (lake-relative path of index.html).",
        schema=pa.schema(
            [
                pa.field("name", pa.string(), nullable=False),
                pa.field("path", pa.string(), nullable=False),
                pa.field("run_id", pa.string(), nullable=False),
                pa.field("synthetic", pa.bool_(), nullable=False),
            ]
        ),
    )
)

PSP_METRICS = register(
    TableSchema(
        name="psp_metrics",
        # v2: bootstrap intervals over players and maps (ci_low, ci_high) and the number of map splits;
        # new experiments/metrics beside v1's (agent_spread; mse_minus_reference, mse_ratio_to_reference);
        # v1 rows are not read, the next psp_eval run rewrites the table
        version=2,
        key=("experiment", "configuration", "metric"),
        description="Score-prediction experiments on novel maps (ablation, embedding sweep, baselines with controls, "
                    "agent spread, truth), with paired bootstrap intervals.",
        schema=pa.schema(
            [
                pa.field("experiment", pa.string(), nullable=False),
                pa.field("configuration", pa.string(), nullable=False),
                pa.field("metric", pa.string(), nullable=False),
                pa.field("value", pa.float64()),
                pa.field("standard_error", pa.float64()),
                pa.field("n_fits", pa.int64()),
                pa.field("n_pairs", pa.int64()),
                # 95% paired bootstrap interval over players and maps (null where not computed)
                pa.field("ci_low", pa.float64()),
                pa.field("ci_high", pa.float64()),
                pa.field("n_splits", pa.int64()),
                pa.field("run_id", pa.string(), nullable=False),
            ]
        ),
    )
)

PSP_PREDICTIONS = register(
    TableSchema(
        name="psp_predictions",
        version=1,
        key=("player_id", "map_hash", "characteristic", "difficulty"),
        description="DeepFM predicted score of every human player on every map difficulty none of their own scores trained.",
        schema=pa.schema(
            [
                # replays.user_id of the human player (synthetic demo users and real players alike)
                pa.field("player_id", pa.string(), nullable=False),
                pa.field("map_hash", pa.string(), nullable=False),
                pa.field("characteristic", pa.string(), nullable=False),
                pa.field("difficulty", pa.string(), nullable=False),
                # "human": a human map of the split the player did not play; "novel": a map whose human
                # scores never enter training
                pa.field("map_split", pa.string(), nullable=False),
                # predicted score as a fraction of the difficulty's maximum score (0..1), de-normalised from
                # predicted_z through the training-score distribution
                pa.field("predicted_score", pa.float64(), nullable=False),
                # the prediction in the quantile-normalised (standard-normal) training space, mean over fits
                pa.field("predicted_z", pa.float64(), nullable=False),
                # the player's own best score (fraction of max) there when they played it (held out), else null
                pa.field("observed_score", pa.float64()),
                # 1 = weakest .. 10 = strongest: rank, among the predicted players, of the player's mean normal
                # score over all their observed scores
                pa.field("skill_decile", pa.int64(), nullable=False),
                # the model configuration: population (agent runs), DeepFM settings and fits, as JSON
                pa.field("configuration", pa.string(), nullable=False),
                pa.field("run_id", pa.string(), nullable=False),
            ]
        ),
    )
)

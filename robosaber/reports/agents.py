"""Per-agent results of a playtest: one entry per run (agent, seed), for ``playtest --json`` and the
report's table, so a user sees which agent failed, when and why.

An entry (:func:`agent_entries`) names the agent (``agent_id``, ``kind`` kinematic or physics,
``hand_mass_scale``, ``lookahead_s``, ``seed``), its game-rule outcome (``score`` as a fraction of
the max score, ``failed``, ``failed_at_s`` in song seconds and ``fail_reason`` (``energy``: the game's
fail; ``fall``: the physics body fell), ``good``, ``bad``, ``miss``,
``walls_hit``, ``bombs_hit``), the TorchSaber score ``ts_score``, and for physics agents what the
simulation did: ``mean_hand_error_m`` / ``mean_head_error_m`` (metres from the kinematic target),
``resets`` (teleports back onto the reference: not physics), ``hand_excursions`` (a saber more than
0.5 m off its target, left to the physics), ``falls`` (a fall ends the run) and
``sim_unstable`` (numerical failures; 0 in a healthy run). Kinematic entries hold None there.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from robosaber.reports import html

#: Entry keys and the unit-result keys they come from.
_FROM_RESULT = (("agent_id", "agent_id"), ("kind", "kind"), ("hand_mass_scale", "hand_mass_scale"),
                ("lookahead_s", "lookahead_s"), ("seed", "seed"), ("score", "score"), ("failed", "failed"),
                ("failed_at_s", "failed_at_s"), ("fail_reason", "fail_reason"), ("good", "n_good"), ("bad", "n_bad"), ("miss", "n_miss"),
                ("walls_hit", "walls_hit"), ("bombs_hit", "bombs_hit"), ("ts_score", "ts_score"),
                ("mean_hand_error_m", "mean_hand_error_m"), ("mean_head_error_m", "mean_head_error_m"),
                ("resets", "resets"), ("hand_excursions", "hand_excursions"), ("falls", "falls"),
                ("sim_unstable", "sim_unstable"))
ENTRY_KEYS = tuple(k for k, _ in _FROM_RESULT)

_COLUMNS = (("agent_id", "agent"), ("kind", "kind"), ("hand_mass_scale", "hands x"), ("lookahead_s", "lookahead (s)"),
            ("seed", "seed"), ("score", "score (fraction of max)"), ("outcome", "outcome"), ("good", "good"),
            ("bad", "bad"), ("miss", "miss"), ("walls_hit", "walls hit"), ("bombs_hit", "bombs hit"),
            ("mean_hand_error_m", "hand error (m)"), ("resets", "resets"),
            ("hand_excursions", "saber excursions"), ("falls", "falls"),
            ("sim_unstable", "sim. failures"))


def agent_entries(results: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """One entry per unit result (rows of ``agent_scores`` or ``play_units`` results), sorted by
    kind (kinematic first), hand mass, lookahead, agent and seed."""
    out = [{k: r.get(src) for k, src in _FROM_RESULT} for r in results]
    return sorted(out, key=lambda e: (e["kind"] != "kinematic", e["hand_mass_scale"] or 0.0,
                                      -(e["lookahead_s"] or 0.0), e["agent_id"], e["seed"]))


def _outcome(e: Mapping[str, Any]) -> str:
    if not e.get("failed"):
        return "passed"
    why = {"fall": "FELL", "energy": "FAILED (energy)"}.get(str(e.get("fail_reason")), "FAILED")
    at = e.get("failed_at_s")
    return f"{why} at {at:.1f} s" if at is not None else why


def agents_table(entries: Sequence[Mapping[str, Any]]) -> str:
    """The report's per-agent table: one row per run, failed runs shaded and their outcome said."""
    # physics-only columns of a kinematic run read "-", not "None"
    rows = [{**{k: ("-" if v is None else v) for k, v in e.items()}, "outcome": _outcome(e),
             "hand_mass_scale": f"x{e['hand_mass_scale']:g}"} for e in entries]
    return html.table(rows, _COLUMNS, "agent-runs", row_class=lambda r: "failed" if r.get("failed") else "")

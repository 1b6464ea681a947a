"""The playtest population as a library: typed agent definitions built from a config, the registries
of motion sources and body variants, and the unit code that plays, tracks and scores each (map
difficulty, agent, seed) run, batching units that share a motion.

The pipeline's ``playtest`` stage adds only grid selection, resume and lake writing; the
``robosaber playtest`` command and ``benchmarks/population_cost.py`` call this package directly.
"""

from robosaber.population.agents import AGENT_COLUMNS, Agent, build_agents
from robosaber.population.config import PopulationConfig
from robosaber.population.models import PROJECT_ROOT, model_fingerprint, model_label, resolve_model
from robosaber.population.units import (
    Unit,
    batch_order,
    body_for,
    kinematic_motion,
    motion_key,
    play_unit,
    play_units,
    score_play,
    track_motions,
    unit_id,
)
from robosaber.population.variants import BODY_VARIANTS, MOTION_SOURCES, BodyVariant, MotionSource, register_body, register_source

__all__ = [
    "AGENT_COLUMNS", "Agent", "build_agents", "PopulationConfig", "PROJECT_ROOT", "model_fingerprint", "model_label",
    "resolve_model", "Unit", "batch_order", "body_for", "kinematic_motion", "motion_key", "play_unit", "play_units",
    "score_play", "track_motions", "unit_id", "BODY_VARIANTS", "MOTION_SOURCES", "BodyVariant", "MotionSource",
    "register_body", "register_source",
]

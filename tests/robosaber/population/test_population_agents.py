"""The population's agents: the variant registries, ids, sub-grids and skipped variants."""

from __future__ import annotations

import json

import pytest

from robosaber.population import (
    BODY_VARIANTS,
    BodyVariant,
    PopulationConfig,
    Unit,
    batch_order,
    build_agents,
    register_body,
)
from robosaber.population.models import PROJECT_ROOT


def test_physics_variants_are_skipped_without_a_policy_never_faked():
    cfg = PopulationConfig(variants=["kinematic", "physics", "physics_heavy"], lookaheads=[2.0, 0.5],
                           tracker_policy="no/such/policy.pt", generator_model="no/such/generator")
    agents, skipped = build_agents(cfg)
    assert [a.kind for a in agents] == ["scripted-kinematic"] * 2
    assert len(skipped) == 2 and all("no tracker policy" in s for s in skipped)
    assert len({a.agent_id for a in agents}) == 2
    assert {json.loads(a.definition_json)["motion"]["skill"]["lookahead_s"] for a in agents} == {2.0, 0.5}


def test_agent_ids_are_stable_and_content_addressed():
    """The ids hash the definition (no paths), so they are the same on every machine and release;
    this one is the id of the demo's scripted 2 s agent since the scripted player keeps its grips within
    an arm's reach (PLAYER_VERSION 2) -- a changed player is a new agent."""
    agents, _ = build_agents(PopulationConfig(variants=["kinematic"], lookaheads=[2.0], generator_model=None))
    assert agents[0].agent_id == "scripted-kin-la2-d07aa0ef"
    assert agents[0].row()["definition_json"] == agents[0].definition_json
    again, _ = build_agents(PopulationConfig(variants=["kinematic"], lookaheads=[2.0], generator_model=None))
    assert again[0].agent_id == agents[0].agent_id


def test_physics_sub_grid_and_full_product():
    cfg = PopulationConfig(lookaheads=[2.0, 1.0], seeds=[0, 1], physics_lookaheads=[1.0], physics_seeds=[0],
                           generator_model=None)
    agents, skipped = build_agents(cfg)
    if skipped:
        pytest.skip(skipped[0])
    grid = sorted((a.kind, a.hand_mass_scale, a.lookahead_s, a.seeds) for a in agents)
    assert grid == [("scripted-kinematic", 1.0, 1.0, (0, 1)), ("scripted-kinematic", 1.0, 2.0, (0, 1)),
                    ("scripted-physics", 1.0, 1.0, (0,)), ("scripted-physics", 20.0, 1.0, (0,))]
    full = build_agents(cfg.model_copy(update={"physics_lookaheads": None, "physics_seeds": None}))[0]
    assert sum(len(a.seeds) for a in full) == 3 * 2 * 2  # None: the full product


def test_unknown_variant_is_refused_with_the_known_ones():
    with pytest.raises(ValueError, match="unknown variant.*'physics_wobbly'.*kinematic"):
        PopulationConfig(variants=["physics_wobbly"])


def test_a_new_body_variant_is_one_registration(monkeypatch):
    """Registering a body variant is all it takes for the grid to build its agents."""
    monkeypatch.setitem(BODY_VARIANTS, "physics_light", BodyVariant("physics_light", True, lambda cfg: 0.5))
    if not (PROJECT_ROOT / "models/tracker/policy.pt").is_file():
        pytest.skip("no tracker policy shipped under models/tracker/")
    agents, _ = build_agents(PopulationConfig(variants=["physics_light"], lookaheads=[1.0], generator_model=None))
    assert agents[0].physics and agents[0].hand_mass_scale == 0.5 and agents[0].agent_id.startswith("scripted-phys-la1-hm0.5-")
    assert register_body is not None


def test_batch_order_puts_hand_mass_variants_of_one_motion_together():
    """With batched tasks, the x1 and x20 units of one (motion, lookahead, map difficulty, seed) are
    neighbours, so a task tracks them in one batch and solves their IK once; kinematic units come first."""
    agents, _ = build_agents(PopulationConfig(variants=["kinematic", "physics", "physics_heavy"], lookaheads=[2.0, 1.0],
                                              physics_seeds=None, generator_model=None))
    items = [Unit.of(a, s, h, "Standard", d) for h in ("B", "A") for d in ("Hard", "Expert") for a in agents for s in (1, 0)]
    items.sort(key=batch_order)
    n_kin = sum(not it.physics for it in items)
    assert n_kin and all(not it.physics for it in items[:n_kin])
    phys = items[n_kin:]
    assert len(phys) % 2 == 0
    for light, heavy in zip(phys[0::2], phys[1::2]):
        assert (light.map_hash, light.difficulty, light.seed) == (heavy.map_hash, heavy.difficulty, heavy.seed)
        assert light.definition["lookahead_s"] == heavy.definition["lookahead_s"]
        assert light.definition["motion"] == heavy.definition["motion"]
        assert (light.definition["hand_mass_scale"], heavy.definition["hand_mass_scale"]) == (1.0, 20.0)


def test_online_arm_ik_and_the_reference_version_are_part_of_a_physics_agent():
    """Physics agents with online arm IK are other agents (other ids), and the IK reference's version
    is in every physics definition, so a changed reference never reuses old results."""
    from robosaber.tracker.retarget import REFERENCE_VERSION

    cfg = PopulationConfig(variants=["kinematic", "physics"], lookaheads=[1.0], generator_model=None)
    assert cfg.tracker_arm_ik  # the default
    ik, skipped = build_agents(cfg)
    if skipped:
        pytest.skip(skipped[0])
    plain, _ = build_agents(cfg.model_copy(update={"tracker_arm_ik": False}))
    assert plain[0].agent_id == ik[0].agent_id  # kinematic: unchanged
    assert plain[1].agent_id != ik[1].agent_id
    assert ik[1].definition["tracker"]["arm_ik"] is True and "arm_ik" not in plain[1].definition["tracker"]
    assert cfg.tracker_balance  # the default, also part of the identity
    unbalanced, _ = build_agents(cfg.model_copy(update={"tracker_balance": False}))
    assert unbalanced[1].agent_id not in (ik[1].agent_id, plain[1].agent_id)
    from robosaber.tracker.env import BALANCE_SETTINGS

    assert ik[1].definition["tracker"]["balance"] == BALANCE_SETTINGS and "balance" not in unbalanced[1].definition["tracker"]
    assert json.loads(plain[1].definition_json)["tracker"]["reference"] == REFERENCE_VERSION
    from robosaber.tracker.track import HAND_RESET_DIST_M, RESET_DIST_M

    assert ik[1].definition["tracker"]["reset_m"] == {"head": RESET_DIST_M, "hands": HAND_RESET_DIST_M}
    assert ik[1].definition["tracker"]["arm_ik_shoulder_y_max_rad"] == 1.42
    assert ik[1].definition["tracker"]["fall"] == {"head_frac": 0.6, "below_target_m": 0.3}

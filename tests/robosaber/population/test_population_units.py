"""Playing, tracking and scoring units, alone and batched."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

import robosaber.population.units as U
from robosaber.population import PopulationConfig, Unit, build_agents, kinematic_motion, play_unit, play_units, score_play
from robosaber.population.models import PROJECT_ROOT
from robosaber.population.units import track_motions

needs_policy = pytest.mark.skipif(not (PROJECT_ROOT / "models/tracker/policy.pt").is_file(),
                                  reason="no tracker policy shipped under models/tracker/")


def _short_map(tmp_path: Path) -> Path:
    from robosaber.formats import mapgen

    files = mapgen.generate_map(3, difficulties=("Expert",), duration_s=6.0, nps=2.0, version="3")
    return mapgen.write_map_folder(files, tmp_path / "short-map")


@needs_policy
def test_physics_unit_tracks_the_motion_with_the_shipped_policy():
    from robosaber.players.maps import alternating_map

    agents, skipped = build_agents(PopulationConfig(variants=["physics_heavy"], lookaheads=[1.0], generator_model=None))
    assert not skipped and agents[0].kind == "scripted-physics" and agents[0].hand_mass_scale == 20.0
    assert "+tracker:" in agents[0].model_version
    diff = alternating_map(2.0, 3.0, seed=0)
    motion, height = kinematic_motion(agents[0].definition, diff, 0, "cpu")
    got = track_motions([agents[0].definition], [motion], "cpu")[0]
    tracked = got.motion
    assert tracked.fps == motion.fps and abs(tracked.t0 - motion.t0) < 1.0 / motion.fps
    assert got.falls >= 0 and got.resets >= got.falls and got.unstable == 0
    assert 0.0 < got.mean_hand_error_m < 0.3 and 0.0 < got.mean_head_error_m < 0.3
    kin, phys = score_play(motion, diff, height), score_play(tracked, diff, height)
    n = len(diff.notes)
    assert kin["n_good"] + kin["n_bad"] + kin["n_miss"] == n == phys["n_good"] + phys["n_bad"] + phys["n_miss"]
    assert kin["max_score"] == phys["max_score"] > 0


@needs_policy
def test_arm_ik_and_balance_agents_track_with_them(monkeypatch):
    """``tracker_arm_ik`` and ``tracker_balance`` agents are tracked in their own group with the
    online arm IK and the balance feedback on top of the policy's saved environment; the plain
    agents of the same batch without them."""
    import robosaber.tracker.track as T
    from robosaber.players.maps import alternating_map

    seen = []
    real_track = T.track

    def spy(motions, body_params=None, policy=None, backend="mujoco", device="cpu", sim=None, reset_dist_m=0.5, env=None,
            arm_ik=False, balance=False):
        seen.append((arm_ik, balance))
        return real_track(motions, body_params, policy, backend, device, sim, reset_dist_m, env, arm_ik, balance)

    monkeypatch.setattr(T, "track", spy)
    cfg = PopulationConfig(variants=["physics"], lookaheads=[1.0], generator_model=None)
    plain = build_agents(cfg.model_copy(update={"tracker_arm_ik": False, "tracker_balance": False}))[0][0]
    ik = build_agents(cfg)[0][0]
    diff = alternating_map(1.0, 2.0, seed=0)
    motion, _ = kinematic_motion(plain.definition, diff, 0, "cpu")
    got = track_motions([plain.definition, ik.definition], [motion, motion], "cpu")
    from robosaber.tracker.env import BALANCE_SETTINGS

    assert seen == [(False, False), (True, BALANCE_SETTINGS)]
    assert all(g.unstable == 0 and g.mean_hand_error_m < 0.3 for g in got)
    # the settings the definition records are the ones applied (not whatever the defaults are now)
    seen.clear()
    other = {**ik.definition, "tracker": {**ik.definition["tracker"], "balance": {**BALANCE_SETTINGS, "balance_gain": 1.0}}}
    track_motions([other], [motion], "cpu")
    assert seen == [(True, {**BALANCE_SETTINGS, "balance_gain": 1.0})]


@needs_policy
def test_batched_units_match_single_units_and_isolate_errors(tmp_path):
    """play_units tracks a batch's physics units together; each result equals the unit played alone
    (C MuJoCo worlds are independent), and a bad unit only fails itself."""
    agents, _ = build_agents(PopulationConfig(variants=["kinematic", "physics"], lookaheads=[1.0], physics_seeds=None,
                                              generator_model=None))
    kin = next(a for a in agents if not a.physics)
    phys = next(a for a in agents if a.physics)
    map_dir = str(_short_map(tmp_path))

    def unit(agent, seed, difficulty="Expert"):
        return Unit.of(agent, seed, "H", "Standard", difficulty, map_path=map_dir)

    batch = [unit(phys, 0), unit(kin, 0), unit(phys, 1), unit(kin, 0, difficulty="NoSuchDifficulty")]
    got = play_units(batch)
    assert isinstance(got[3], str) and "NoSuchDifficulty" in got[3]
    for i in (0, 1, 2):
        alone = play_unit(batch[i])
        assert got[i]["unit_id"] == alone["unit_id"] and got[i]["ts_score"] == pytest.approx(alone["ts_score"], abs=1e-9)
        assert (got[i]["falls"] is None) == (not batch[i].physics)
        assert set(got[i]) == set(U.RESULT_FIELDS) | {"notes"}
        assert got[i]["kind"] == ("physics" if batch[i].physics else "kinematic")
        assert got[i]["lookahead_s"] == 1.0 and got[i]["hand_mass_scale"] == 1.0
        assert got[i]["score"] == pytest.approx(got[i]["game_score"] / got[i]["max_score"])
        assert (got[i]["failed_at_s"] is None) == (not got[i]["failed"])
        assert (got[i]["mean_hand_error_m"] is None) == (not batch[i].physics)
        if batch[i].physics:
            assert got[i]["sim_unstable"] == 0
    assert got[0]["unit_id"] != got[2]["unit_id"]


@needs_policy
def test_units_of_one_motion_in_a_batch_play_it_once(tmp_path, monkeypatch):
    """The x1 and x20 units of one (motion, lookahead, difficulty, seed) share one kinematic play;
    their results equal each unit played alone."""
    agents, _ = build_agents(PopulationConfig(variants=["physics", "physics_heavy"], lookaheads=[1.0],
                                              physics_seeds=None, generator_model=None))
    map_dir = str(_short_map(tmp_path))
    batch = [Unit.of(a, 0, "H", "Standard", "Expert", map_path=map_dir) for a in agents]
    assert len(batch) == 2
    calls = []
    real = U.kinematic_motion
    monkeypatch.setattr(U, "kinematic_motion", lambda *a: calls.append(a) or real(*a))
    got = play_units(batch)
    assert len(calls) == 1
    for unit, res in zip(batch, got):
        alone = play_unit(unit)
        assert res["unit_id"] == alone["unit_id"] and res["ts_score"] == pytest.approx(alone["ts_score"], abs=1e-9)


def test_a_unit_can_carry_its_difficulty_instead_of_a_map_path():
    from robosaber.players.maps import alternating_map

    agents, _ = build_agents(PopulationConfig(variants=["kinematic"], lookaheads=[2.0], generator_model=None))
    diff = alternating_map(2.0, 3.0, seed=0)
    res = play_unit(Unit.of(agents[0], 0, "H", "Standard", diff.difficulty, beatmap=diff))
    assert res["n_good"] + res["n_bad"] + res["n_miss"] == len(diff.notes)
    with pytest.raises(ValueError, match="neither a map path nor a difficulty"):
        play_unit(Unit.of(agents[0], 0, "H", "Standard", "Expert"))


def test_generator_unit_with_the_shipped_model():
    from robosaber.players.maps import alternating_map

    if not (PROJECT_ROOT / "models/generator/generator.pt").is_file():
        pytest.skip("no generator shipped under models/generator/")
    agents, _ = build_agents(PopulationConfig(lookaheads=[2.0], variants=["kinematic"], n_candidates=4,
                                              generator_model="models/generator"))
    assert agents[0].kind == "generator-kinematic" and agents[0].model_version.startswith("generator:")
    assert "path" not in json.loads(agents[0].definition_json)["motion"]  # ids do not depend on the checkout
    diff = alternating_map(2.0, 3.0, seed=0)
    motion, height = kinematic_motion(agents[0].definition, diff, 0, "cpu")
    scored = score_play(motion, diff, height)
    assert scored["n_good"] + scored["n_bad"] + scored["n_miss"] == len(diff.notes)
    assert 0.0 <= scored["ts_score"] <= 1.0


def test_a_fall_ends_the_run_as_failing_does():
    """Scored with a fall at 2 s, the kinematic play of a map keeps the notes cut before it, misses
    every later one, and fails at 2 s; r_TS and the score drop with the notes it never played."""
    from robosaber.players.maps import alternating_map

    agents, _ = build_agents(PopulationConfig(variants=["kinematic"], lookaheads=[1.0], generator_model=None))
    diff = alternating_map(3.0, 6.0, seed=0)
    motion, height = kinematic_motion(agents[0].definition, diff, 0, "cpu")
    whole, fell = score_play(motion, diff, height), score_play(motion, diff, height, fall_at_s=2.0)
    assert not whole["failed"] and whole["failed_at_s"] is None and whole["n_good"] > 10
    assert fell["failed"] and fell["failed_at_s"] == pytest.approx(2.0)
    after = [o for _, t, o in fell["notes"] if t > 2.0]
    assert after and all(o == "miss" for o in after)
    before = {i: o for i, t, o in whole["notes"] if t <= 1.5}
    assert all(dict((i, o) for i, _, o in fell["notes"])[i] == o for i, o in before.items())
    assert fell["n_good"] + fell["n_bad"] + fell["n_miss"] == len(diff.notes) == len(fell["notes"])
    assert fell["max_score"] == whole["max_score"] and fell["score"] < 0.6 * whole["score"]
    assert fell["ts_score"] < 0.6 * whole["ts_score"]
    # a fall after the last frame changes nothing
    late = score_play(motion, diff, height, fall_at_s=motion.t0 + len(motion) / motion.fps + 1.0)
    assert late["failed"] is False and late["game_score"] == whole["game_score"]

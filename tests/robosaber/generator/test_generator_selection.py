"""Candidate selection that plays like a player (issue 18): the game-rule scorer, rescue draws,
two-chunk planning, the per-row mistake report, and the scripted-play training stream."""

from __future__ import annotations

import tempfile

import numpy as np
import pytest
import torch

pytest.importorskip("robosaber.torchsaber.simulate", reason="TorchSaber (robosaber.torchsaber) is not importable")

from conftest import make_difficulty  # noqa: E402
from test_generator_infer import _sweep  # noqa: E402

from robosaber.generator.config import tiny  # noqa: E402
from robosaber.generator.evaluate import mistake_report, slice_difficulty  # noqa: E402
from robosaber.generator.infer import Selection, play  # noqa: E402
from robosaber.generator.model import Generator  # noqa: E402
from robosaber.generator.scorer import CandidateBatch, CandidateScores, ProximityScorer  # noqa: E402
from robosaber.generator.ts_scorer import PlayerScorer  # noqa: E402


def _one_note_map():
    d = make_difficulty(duration_s=1.0, bombs=False)
    d.notes.time_s[:] = [0.5 + 7 / 60.0]  # inside the chunk starting at 0.5 s
    d.notes.lane[:], d.notes.layer[:], d.notes.colour[:], d.notes.direction[:] = 2, 1, 1, 1  # blue, down
    for f in ("beat", "angle", "scoring_type", "kind", "note_id"):
        setattr(d.notes, f, getattr(d.notes, f)[:1])
    d.walls.time_s[:] = [10.0]
    return d


def test_player_scorer_penalises_a_due_note_left_uncut():
    d = _one_note_map()
    z_note = 1.27
    down, up, far = _sweep(z_note + 0.45, z_note - 0.45), _sweep(z_note - 0.45, z_note + 0.45), _sweep(z_note + 1.5, z_note + 1.2)
    frames = torch.stack([down, up, far])[None].float()
    sc = PlayerScorer.from_generator_config(tiny(), backend="reference", prep_weight=0.0)
    sc.prepare([d], torch.device("cpu"))
    out = sc(CandidateBatch(frames=frames, context=frames[:, 0, :1], t0_s=torch.tensor([0.5], dtype=torch.float64),
                            fps=60.0, dead=torch.zeros(1, 1, dtype=torch.bool)))
    assert out.mistakes is not None and out.mistakes.shape == (1, 3)
    assert out.mistakes[0, 0] == 0 and bool(out.hit[0, 0, 0])  # the down swing cuts it well
    assert out.mistakes[0, 2] == 1 and not bool(out.hit[0, 2, 0])  # far above: a miss
    assert out.mistakes[0, 1] >= 1  # wrong direction: a bad cut under the game rules
    assert out.reward[0, 0] > out.reward[0, 1] and out.reward[0, 0] > out.reward[0, 2]
    # the note already cut is no longer due
    out = sc(CandidateBatch(frames=frames, context=frames[:, 0, :1], t0_s=torch.tensor([0.5], dtype=torch.float64),
                            fps=60.0, dead=torch.ones(1, 1, dtype=torch.bool)))
    assert (out.mistakes == 0).all()


class _Mistaken(ProximityScorer):
    """The proximity scorer reporting ``mistakes`` everywhere (``always``) or nowhere."""

    def __init__(self, always: bool) -> None:
        super().__init__()
        self.always = always
        self.calls = 0

    def __call__(self, batch: CandidateBatch) -> CandidateScores:
        self.calls += 1
        out = super().__call__(batch)
        out.mistakes = torch.full_like(out.reward, 1.0 if self.always else 0.0)
        return out


@pytest.fixture(scope="module")
def model() -> Generator:
    torch.manual_seed(0)
    return Generator(tiny()).eval()


def test_rescue_draws_only_while_the_best_candidate_makes_mistakes(model):
    d = make_difficulty(duration_s=2.0)
    never, always = _Mistaken(False), _Mistaken(True)
    calm = play(model, d, n_candidates=4, seed=1, scorer=never, selection=Selection(rescue_rounds=3))
    assert (calm.rescue_draws == 0).all() and never.calls == len(calm.chosen)
    busy = play(model, d, n_candidates=4, seed=1, scorer=always, selection=Selection(rescue_rounds=3))
    assert (busy.rescue_draws == 3).all() and always.calls == 4 * len(busy.chosen)
    assert busy.chosen.max() < 4 * 4  # indices count over all draws
    again = play(model, d, n_candidates=4, seed=1, scorer=_Mistaken(True), selection=Selection(rescue_rounds=3))
    assert np.array_equal(busy.motion.pos, again.motion.pos)  # deterministic by seed
    # without mistakes reported, the paper's loop is unchanged by the rescue option
    plain = play(model, d, n_candidates=4, seed=1, scorer=ProximityScorer())
    assert np.array_equal(plain.motion.pos, calm.motion.pos)


def test_planning_scores_each_top_candidate_with_a_continuation(model):
    d = make_difficulty(duration_s=2.0)
    sc = _Mistaken(False)
    res = play(model, d, n_candidates=6, seed=2, scorer=sc, selection=Selection(plan_top=3, plan_candidates=4))
    assert sc.calls == (1 + 3) * len(res.chosen)  # one draw + one continuation per top candidate
    assert (res.chosen < 6).all() and len(res.motion) == 1 + 16 * len(res.chosen)


class _HandsApart(ProximityScorer):
    """Rewards each hand for its own thing (left hilt high, right hilt low at the chunk's end) and
    reports a mistake unless both are met; counts its calls."""

    def __init__(self) -> None:
        super().__init__()
        self.calls = 0

    def __call__(self, batch: CandidateBatch) -> CandidateScores:
        self.calls += 1
        out = super().__call__(batch)
        left_z, right_z = batch.frames[:, :, -1, 11], batch.frames[:, :, -1, 20]
        reward = left_z - right_z
        return CandidateScores(reward=reward, hit=out.hit, mistakes=(reward < 10.0).float())


def test_crossover_pairs_the_best_left_hand_with_the_best_right_hand(model):
    from robosaber.generator.infer import RIGHT_HAND, _crossover

    frames = torch.arange(3, dtype=torch.float32).view(1, 3, 1, 1).expand(1, 3, 2, 27).clone()
    pairs = _crossover(frames, torch.tensor([[0.1, 0.9, 0.5]]), 2)  # the two best: 1, then 2
    assert pairs.shape == (1, 4, 2, 27)
    assert pairs[0, :, 0, 0].tolist() == [1, 1, 2, 2]  # head and left hand of i
    assert pairs[0, :, 0, 9].tolist() == [1, 1, 2, 2]
    assert pairs[0, :, 0, RIGHT_HAND.start].tolist() == [1, 2, 1, 2]  # right hand of j
    d = make_difficulty(duration_s=2.0)
    plain_sc, cross_sc = _HandsApart(), _HandsApart()
    plain = play(model, d, n_candidates=8, seed=3, scorer=plain_sc)
    cross = play(model, d, n_candidates=8, seed=3, scorer=cross_sc, selection=Selection(crossover_top=4))
    assert cross_sc.calls == 2 * len(cross.chosen)  # one pair batch a chunk: every chunk has a mistake
    # the first chunk starts from the same anchor in both: the pair is at least as good as the pick
    assert cross.reward[0] >= plain.reward[0] - 1e-6
    assert (cross.reward >= cross.reward_mean).all() and (cross.chosen >= 8).any()
    # after rescue draws the pairs come from every candidate drawn for the chunk: one call more
    pooled_sc = _HandsApart()
    pooled = play(model, d, n_candidates=8, seed=3, scorer=pooled_sc, selection=Selection(rescue_rounds=1, crossover_top=4))
    assert pooled_sc.calls == 3 * len(pooled.chosen) and (pooled.rescue_draws == 1).all()
    assert pooled.reward[0] >= plain.reward[0] - 1e-6  # never worse than the first draw's pick


def test_hand_search_takes_each_hand_from_the_whole_pool(model):
    from robosaber.generator.infer import HEAD_LEFT, RIGHT_HAND, _hand_swap

    pool = torch.arange(3, dtype=torch.float32).view(1, 3, 1, 1).expand(1, 3, 2, 27).clone()
    base = torch.full((1, 2, 27), 9.0)
    left = _hand_swap(base, pool, HEAD_LEFT)
    assert left.shape == (1, 3, 2, 27)
    assert left[0, :, 0, 0].tolist() == [0, 1, 2] and left[0, :, 0, RIGHT_HAND.start].tolist() == [9, 9, 9]
    right = _hand_swap(base, pool, RIGHT_HAND)
    assert right[0, :, 0, 0].tolist() == [9, 9, 9] and right[0, :, 0, RIGHT_HAND.start].tolist() == [0, 1, 2]
    d = make_difficulty(duration_s=2.0)
    plain_sc, hand_sc = _HandsApart(), _HandsApart()
    plain = play(model, d, n_candidates=8, seed=3, scorer=plain_sc)
    hands = play(model, d, n_candidates=8, seed=3, scorer=hand_sc, selection=Selection(hand_rounds=1))
    # every chunk keeps a mistake (reward < 10): one left and one right search call each
    assert hand_sc.calls == 3 * len(hands.chosen)
    # the first chunk starts from the same anchor in both; the highest left hand with the lowest right hand
    # of the 8 draws is at least as good as the pick and as the best crossover of the pick's pair
    assert hands.reward[0] >= plain.reward[0] - 1e-6 and (hands.chosen >= 8).any()
    cross = play(model, d, n_candidates=8, seed=3, scorer=_HandsApart(), selection=Selection(crossover_top=8))
    assert hands.reward[0] >= cross.reward[0] - 1e-6
    # two rounds: two more calls a chunk; none without a mistake to mend
    two_sc = _HandsApart()
    play(model, d, n_candidates=8, seed=3, scorer=two_sc, selection=Selection(hand_rounds=2))
    assert two_sc.calls == 5 * len(hands.chosen)
    clean_sc = _Mistaken(always=False)
    clean = play(model, d, n_candidates=8, seed=3, scorer=clean_sc, selection=Selection(hand_rounds=2))
    assert clean_sc.calls == len(clean.chosen)


def test_time_warp_replays_each_hand_faster_or_slower_from_the_anchor(model):
    from robosaber.generator.infer import RIGHT_HAND, _time_warp

    # a hand moving one unit a frame: a shift of s frames by the chunk's end adds s (t + 1) / T
    chosen = torch.arange(1, 17, dtype=torch.float32).view(1, 16, 1).expand(1, 16, 27).clone()
    out = _time_warp(chosen, torch.zeros(1, 27), torch.tensor([[0, 0], [2, -2]]))
    assert out.shape == (1, 2, 16, 27) and torch.equal(out[0, 0], chosen[0])
    t = torch.arange(1, 17, dtype=torch.float32)
    assert torch.allclose(out[0, 1, :, 0], t * (1 + 2 / 16))  # head and left hand: ahead, past the end at the last velocity
    assert torch.allclose(out[0, 1, :, RIGHT_HAND.start], t * (1 - 2 / 16))  # right hand: behind
    d = make_difficulty(duration_s=2.0)
    sc, plain_sc = _HandsApart(), _HandsApart()
    warped = play(model, d, n_candidates=8, seed=3, scorer=sc, selection=Selection(warp_frames=2))
    plain = play(model, d, n_candidates=8, seed=3, scorer=plain_sc)
    assert sc.calls == 2 * len(warped.chosen)  # one batch of 5 x 5 shift pairs a chunk with a mistake
    assert warped.reward[0] >= plain.reward[0] - 1e-6


def test_mistake_report_counts_rows_and_times():
    d = make_difficulty(duration_s=4.0)
    n = len(d.notes)
    outcome = np.full(n, 1, np.int8)
    outcome[[0, 3]] = 3  # misses
    outcome[5] = 4  # never cut
    outcome[6] = 2  # bad cut
    rep = mistake_report(d, {"outcome": outcome[None], "fail_time": np.array([np.nan])})
    assert sum(r["notes"] for r in rep["rows"].values()) == n
    assert sum(r["miss"] for r in rep["rows"].values()) == 3 and sum(r["bad"] for r in rep["rows"].values()) == 1
    assert rep["miss_times_s"] == sorted(round(float(d.notes.time_s[i]), 3) for i in (0, 3, 5))
    assert rep["bad_times_s"] == [round(float(d.notes.time_s[6]), 3)] and rep["fail_time_s"] is None
    layer0 = rep["rows"]["bottom"]
    assert layer0["notes"] == int((d.notes.layer == 0).sum())


def test_slice_difficulty_keeps_only_objects_in_range():
    d = make_difficulty(duration_s=6.0)
    s = slice_difficulty(d, 2.0, 4.0)
    assert len(s.notes) and ((s.notes.time_s >= 2.0) & (s.notes.time_s < 4.0)).all()
    assert len(s.notes.lane) == len(s.notes.time_s) == len(s.notes.direction)
    assert list(s.bombs.time_s) == [2.75] and len(s.walls) == 1


def test_scripted_stream_is_deterministic_and_reaches_expert_plus_densities():
    from robosaber.generator.scripted_data import ScriptedDataSpec, describe, item_params, scripted_pair

    spec = ScriptedDataSpec(seed=3, duration_s=12.0, difficulties=("ExpertPlus",), difficulty_weights=(1.0,),
                            skills=("expert",), skill_weights=(1.0,))
    m1, d1, p1 = scripted_pair(spec, 0)
    m2, d2, _ = scripted_pair(spec, 0)
    assert np.array_equal(m1.pos, m2.pos) and np.array_equal(d1.notes.time_s, d2.notes.time_s)
    assert item_params(spec, 1) != p1  # another item, another map
    assert p1["difficulty"] == "ExpertPlus" and 5.5 <= p1["nps"] <= 9.5
    span = d1.notes.time_s.max() - d1.notes.time_s.min()
    assert len(d1.notes) / span > 4.5  # dense: real Expert+ territory
    assert m1.t0 <= d1.notes.time_s.min() and m1.t0 + len(m1) / m1.fps >= d1.notes.time_s.max()
    assert describe(spec)["id"] != describe(ScriptedDataSpec(seed=4))["id"]


def test_interleave_mixes_two_streams_in_proportion():
    from robosaber.generator.scripted_data import interleave

    got = list(interleave(["a"] * 2, 2, ["b"] * 6, 6))
    assert sorted(got) == ["a"] * 2 + ["b"] * 6 and got.index("a") < 2 and got[4:].count("a") == 1
    assert list(interleave([], 0, [1, 2], 2)) == [1, 2]


def test_player_scorer_chunk_by_chunk_agrees_with_the_whole_motion():
    """A scripted player's play fed to the game-rule scorer one chunk at a time, the frames before
    each chunk as its context (as the inference loop does), cuts the same notes well as the whole
    motion under the same rules and counts no mistake it does not make: the notes' turn over their
    approach needs those frames (with the anchor frame alone, this play counts 2 mistakes)."""
    from robosaber.formats.mapgen import generate_map, write_map_folder
    from robosaber.formats.maps import read_map
    from robosaber.players.player import play as scripted_play
    from robosaber.players.skill import Skill
    from robosaber.torchsaber import score as ts_score
    from robosaber.torchsaber import score_motion

    with tempfile.TemporaryDirectory() as tmp:
        d = read_map(write_map_folder(generate_map(0, difficulties=("ExpertPlus",), duration_s=16.0), tmp)).difficulties[0]
    height = 1.75
    motion = scripted_play(d, Skill.intermediate(height_m=height), 0)
    cfg = tiny().replace(player_height_m=height)
    sc = PlayerScorer.from_generator_config(cfg)
    sc.prepare([d], torch.device("cpu"))
    whole = score_motion(motion, d, sc.game)
    pose = torch.as_tensor(motion.to_pose27(), dtype=torch.float32)
    t_len, ctx_len = cfg.chunk_frames, 90
    dead = torch.zeros(1, len(d.notes), dtype=torch.bool)
    mistakes = 0.0
    for f in range(1, len(pose) - t_len, t_len):
        batch = CandidateBatch(frames=pose[None, None, f:f + t_len], context=pose[None, max(0, f - ctx_len):f],
                               t0_s=torch.tensor([motion.t0 + f / motion.fps], dtype=torch.float64), fps=motion.fps, dead=dead)
        out = sc(batch)
        mistakes += float(out.mistakes[0, 0])
        dead = dead | out.hit[:, 0]
    good_whole = np.asarray(whole.outcome[0]) == ts_score.GOOD
    assert good_whole.sum() > 0.9 * len(d.notes)
    assert bool(dead[0].numpy()[good_whole].all()), "every note the whole motion cuts well, the chunks cut"
    assert mistakes == int((~good_whole).sum())


def test_aim_moves_the_notes_hand_onto_it_around_its_hit_time():
    from robosaber.generator.infer import AIM_SCALES, AIM_WIDTHS, _aim, _hand_speed

    chosen = _sweep(1.6, 0.8)[None].float()  # (1, 16, 27): the right blade along +x at y = -0.3, moving down
    f, fps, t0 = 8, 60.0, 0.5
    goal_y, goal_z = -0.3 + 0.25, float(chosen[0, f, 18 + 2])  # 0.25 m beside the blade at the note's frame
    targets = [(np.array([t0 + f / fps]), np.array([1]), np.array([goal_y]), np.array([goal_z]))]
    none = torch.zeros(1, 1, dtype=torch.bool)
    cand, found = _aim(chosen, none, none, torch.tensor([t0], dtype=torch.float64), fps, targets, 1.0)
    assert bool(found[0]) and cand.shape == (1, len(AIM_SCALES) * len(AIM_WIDTHS), 16, 27)
    one = AIM_SCALES.index(1.0)
    torch.testing.assert_close(cand[0, one, f, 19], torch.tensor(goal_y), atol=1e-5, rtol=0)  # right hand's y on the note
    torch.testing.assert_close(cand[0, one, f, 20], chosen[0, f, 20])  # already at the note's height
    torch.testing.assert_close(cand[0, :, :, :18], chosen[0, None, :, :18].expand_as(cand[0, :, :, :18]))  # head, left hand
    torch.testing.assert_close(cand[0, :, :, 21:], chosen[0, None, :, 21:].expand_as(cand[0, :, :, 21:]))  # rotations
    w = AIM_WIDTHS[0]
    assert torch.equal(cand[0, one, f + w:], chosen[0, f + w:]) and torch.equal(cand[0, one, : f - w + 1], chosen[0, : f - w + 1])
    # a note already cut is no target
    cand, found = _aim(chosen, torch.ones(1, 1, dtype=torch.bool), none, torch.tensor([t0], dtype=torch.float64), fps, targets, 1.0)
    assert not bool(found[0]) and torch.equal(cand[0, 0], chosen[0])
    # hand speed: 0.1 m a frame at 60 fps
    moving = chosen.clone()
    moving[0, :, 9] = torch.arange(16) * 0.1
    speed = _hand_speed(moving[:, None], moving[:, 0], fps)
    torch.testing.assert_close(speed, torch.tensor([[6.0]]), atol=1e-4, rtol=0)


def test_aim_rounds_make_a_pick_that_passes_beside_a_note_cut_it(monkeypatch):
    import robosaber.generator.infer as infer

    d = _one_note_map()
    sc = PlayerScorer.from_generator_config(tiny(), backend="reference")
    sc.prepare([d], torch.device("cpu"))
    times, _, ty, tz = sc.note_targets()[0]
    beside = _sweep(float(tz[0]) + 0.45, float(tz[0]) - 0.45).float()
    beside[:, 19] = float(ty[0]) - 0.7  # the right hand 0.7 m to the side of the note
    monkeypatch.setattr(infer, "_draw", lambda model, z, anchor, gens, n, argmax, temperature=1.0: beside.expand(z.shape[0], n, 16, 27).clone())
    model = Generator(tiny()).eval()
    args = (model, sc, torch.zeros(1, 1), beside[None, 0], beside[None, :1], torch.zeros(1, 1, dtype=torch.bool),
            torch.tensor([0.5], dtype=torch.float64), [torch.Generator().manual_seed(0)], 4, False)
    plain = infer._select(*args, Selection())
    aimed = infer._select(*args, Selection(aim_rounds=1))
    assert not bool(plain[1][0, 0]) and bool(aimed[1][0, 0]), "the aimed pick cuts the note the samples pass beside"
    assert float(infer._hand_speed(aimed[0][:, None], beside[None, 0], 60.0)) <= infer.AIM_MAX_HAND_SPEED

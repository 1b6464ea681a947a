"""The autoregressive candidate loop: dead notes, argmax, seeds, batching, and the proximity scorer."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from conftest import make_difficulty

from robosaber.generator.config import tiny
from robosaber.generator.features import rest_pose
from robosaber.generator.infer import TAIL_S, map_end_s, play, play_many
from robosaber.generator.model import Generator
from robosaber.generator.scorer import CandidateBatch, CandidateScores, ProximityScorer


@pytest.fixture(scope="module")
def model() -> Generator:
    torch.manual_seed(0)
    return Generator(tiny()).eval()


class ScriptedScorer:
    """Candidate 0 cuts every alive note due in the next second; the reward prefers ``prefer``."""

    def __init__(self, prefer: int) -> None:
        self.prefer = prefer
        self.dead_seen: list[torch.Tensor] = []
        self.hits: list[torch.Tensor] = []

    def prepare(self, difficulties, device):
        m = max(max(len(d.notes) for d in difficulties), 1)
        self.times = torch.full((len(difficulties), m), math.inf, dtype=torch.float64)
        for i, d in enumerate(difficulties):
            self.times[i, : len(d.notes)] = torch.as_tensor(d.notes.time_s)

    def __call__(self, batch: CandidateBatch) -> CandidateScores:
        b, n = batch.frames.shape[:2]
        self.dead_seen.append(batch.dead.clone())
        due = (self.times >= batch.t0_s[:, None]) & (self.times < batch.t0_s[:, None] + 1.0) & ~batch.dead
        hit = torch.zeros(b, n, due.shape[1], dtype=torch.bool)
        hit[:, 0] = due
        reward = torch.zeros(b, n)
        reward[:, self.prefer] = 1.0
        self.hits.append(hit[:, self.prefer].clone())
        return CandidateScores(reward=reward, hit=hit)


def test_motion_covers_the_map_in_whole_chunks(model):
    d = make_difficulty(duration_s=2.0)
    res = play(model, d, n_candidates=4, seed=0)
    cfg = model.cfg
    steps = math.ceil((map_end_s(d) + TAIL_S) * cfg.fps / cfg.chunk_frames)
    assert len(res.motion) == 1 + steps * cfg.chunk_frames and res.motion.t0 == 0.0
    assert res.chosen.shape == res.reward.shape == (steps,)
    assert np.allclose(res.motion.to_pose27()[0], rest_pose(cfg.player_height_m), atol=1e-6)
    assert np.allclose(np.linalg.norm(res.motion.quat, axis=-1), 1.0, atol=1e-5)
    assert np.allclose(res.chunk_t0_s, np.arange(steps) * cfg.chunk_frames / cfg.fps + 1 / cfg.fps)


def test_only_the_executed_candidate_kills_notes(model):
    d = make_difficulty(duration_s=2.0)
    s1 = ScriptedScorer(prefer=1)
    r1 = play(model, d, n_candidates=3, scorer=s1)
    assert not r1.note_dead.any() and not any(x.any() for x in s1.dead_seen)

    s0 = ScriptedScorer(prefer=0)
    r0 = play(model, d, n_candidates=3, scorer=s0)
    union = torch.zeros_like(s0.dead_seen[0])
    for dead, hit in zip(s0.dead_seen, s0.hits):
        assert torch.equal(dead, union)  # the loop passes exactly the notes cut so far
        assert not (hit & dead).any()
        union |= hit
    assert r0.note_dead.all() and r0.notes_hit.sum() == len(d.notes)


def test_argmax_ignores_the_seed_and_uses_one_candidate(model):
    d = make_difficulty(duration_s=1.5)
    a = play(model, d, argmax=True, seed=0)
    b = play(model, d, argmax=True, seed=7)
    assert a.n_candidates == 1 and np.all(a.chosen == 0)
    assert np.array_equal(a.motion.pos, b.motion.pos)


def test_sampling_is_deterministic_by_seed_and_independent_of_batching(model):
    d, d2 = make_difficulty(duration_s=1.5), make_difficulty(duration_s=2.5, seed=4)
    a = play(model, d, n_candidates=8, seed=3, end_s=1.5)
    b = play(model, d, n_candidates=8, seed=3, end_s=1.5)
    c = play(model, d, n_candidates=8, seed=4, end_s=1.5)
    assert np.array_equal(a.motion.pos, b.motion.pos) and np.array_equal(a.chosen, b.chosen)
    assert not np.allclose(a.motion.pos, c.motion.pos)
    both = play_many(model, [d, d2], [3, 5], n_candidates=8, end_s=[1.5, 2.5])
    alone = play(model, d2, n_candidates=8, seed=5, end_s=2.5)
    assert np.array_equal(both[0].chosen, a.chosen) and np.allclose(both[0].motion.pos, a.motion.pos, atol=1e-5)
    assert len(both[1].motion) == len(alone.motion) > len(both[0].motion)
    assert np.array_equal(both[1].chosen, alone.chosen)


def _pose_with_right_blade(hilt: np.ndarray, direction: np.ndarray) -> np.ndarray:
    """Rest pose with the right saber's hilt at ``hilt`` and its blade along ``direction``."""
    p = rest_pose(1.5044).copy()
    a = direction / np.linalg.norm(direction)
    helper = np.array([0.0, 0.0, 1.0]) if abs(a[2]) < 0.9 else np.array([0.0, 1.0, 0.0])
    b = helper - a * (a @ helper)
    p[18:21] = hilt
    p[21:27] = np.concatenate([a, b / np.linalg.norm(b)])
    p[9:12] = [0.0, 1.5, 0.0]  # left saber far out of the way (pointing forward from y = 1.5)
    return p


def _sweep(z_from: float, z_to: float, frames: int = 16) -> torch.Tensor:
    out = []
    for z in np.linspace(z_from, z_to, frames):
        out.append(_pose_with_right_blade(np.array([0.2, -0.3, z]), np.array([1.0, 0.0, 0.0])))
    return torch.as_tensor(np.stack(out))


def test_proximity_scorer_rewards_a_good_cut_only():
    d = make_difficulty(duration_s=1.0, bombs=False)
    # one blue (right, colour 1) down note in lane 2, layer 1 at t = 0.5 + 7/60
    d.notes.time_s[:] = [0.5 + 7 / 60.0]
    d.notes.lane[:], d.notes.layer[:], d.notes.colour[:], d.notes.direction[:] = 2, 1, 1, 1
    for f in ("beat", "angle", "scoring_type", "kind", "note_id"):
        setattr(d.notes, f, getattr(d.notes, f)[:1])
    z_note = 0.525 + 1.5044 / 2
    down = _sweep(z_note + 0.4, z_note - 0.4)
    up = _sweep(z_note - 0.4, z_note + 0.4)
    far = _sweep(z_note + 1.5, z_note + 1.2)
    frames = torch.stack([down, up, far])[None]  # (1, 3, 16, 27)
    sc = ProximityScorer()
    sc.prepare([d], torch.device("cpu"))
    batch = CandidateBatch(
        frames=frames.float(),
        context=frames[:, 0, :1].float(),
        t0_s=torch.tensor([0.5], dtype=torch.float64),
        fps=60.0,
        dead=torch.zeros(1, 1, dtype=torch.bool),
    )
    out = sc(batch)
    assert out.reward[0].tolist() == [1.0, 0.0, 0.0]
    assert out.hit[0, :, 0].tolist() == [True, True, False]
    batch.dead[:] = True
    out = sc(batch)
    assert out.reward[0].tolist() == [0.0, 0.0, 0.0] and not out.hit.any()


def test_play_metrics_average_the_rollouts(model):
    from robosaber.generator.evaluate import make_val_fn, play_metrics

    ds = [make_difficulty(duration_s=1.0), make_difficulty(duration_s=1.0, seed=2)]
    m = play_metrics(model, ds, n_candidates=4)
    singles = [play(model, d, n_candidates=4, seed=0) for d in ds]
    assert m["reward"] == pytest.approx(np.mean([r.reward.mean() for r in singles]), abs=1e-6)
    assert m["cut"] == pytest.approx(np.mean([r.note_dead.mean() for r in singles]))
    val = make_val_fn(ds, n_candidates=4)(model, 0)
    assert {k: v for k, v in val.items() if k != "map_dependence"} == m and val["map_dependence"] > 0.0


def test_map_dependence_flags_a_collapsed_game_encoder(model):
    import copy

    from robosaber.generator.evaluate import map_dependence

    ds = [make_difficulty(duration_s=2.0), make_difficulty(duration_s=2.0, seed=3)]
    assert map_dependence(model, ds) > 1e-3  # an untrained encoder still follows its inputs
    collapsed = copy.deepcopy(model)
    last = collapsed.game.head[-1]
    torch.nn.init.zeros_(last.weight)  # logits = bias: the same code distribution whatever the map
    torch.nn.init.normal_(last.bias)
    assert map_dependence(collapsed, ds) < 1e-6

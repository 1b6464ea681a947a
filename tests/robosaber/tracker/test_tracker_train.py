"""Tiny PPO smoke run on the CPU: it runs, records its config, checkpoints and resumes."""

import json

import torch

from robosaber.tracker.motions import swing_motions
from robosaber.tracker.policy import ActorCritic, PolicyConfig
from robosaber.tracker.train import PPOConfig, _gae, train


def test_gae_matches_hand_computation():
    rew = torch.tensor([[1.0], [1.0]])
    val = torch.tensor([[0.5], [0.5]])
    nxt = torch.tensor([[0.5], [2.0]])
    term = torch.tensor([[False], [True]])
    trunc = torch.tensor([[False], [False]])
    adv, ret = _gae(rew, val, nxt, term, trunc, gamma=0.9, lam=0.5)
    d1 = 1.0 - 0.5  # terminated: no bootstrap
    d0 = 1.0 + 0.9 * 0.5 - 0.5
    assert torch.allclose(adv[:, 0], torch.tensor([d0 + 0.45 * d1, d1]))
    assert torch.allclose(ret, adv + val)


def test_smoke_train_and_resume(tmp_path):
    motions = swing_motions(2, duration_s=2.0)
    cfg = PPOConfig(nworld=4, iterations=2, horizon=8, epochs=2, minibatches=2, save_every=1,
                    hand_mass_scales=(1.0, 20.0), policy=PolicyConfig(hidden=(32, 32)))
    res = train(motions, cfg, tmp_path, log=lambda s: None)
    assert res.iteration == 2 and len(res.history) == 2
    assert all(torch.isfinite(torch.tensor(h["loss"])) for h in res.history)
    conf = json.loads((tmp_path / "config.json").read_text())
    assert conf["nworld"] == 4 and conf["hand_mass_scales"] == [1.0, 20.0] and conf["resumed_at"] == 0
    w_before = res.policy.actor[0].weight.detach().clone()
    cfg.iterations = 3
    res2 = train(motions, cfg, tmp_path, log=lambda s: None)
    assert res2.iteration == 3 and len(res2.history) == 1
    assert json.loads((tmp_path / "config.json").read_text())["resumed_at"] == 2
    lines = (tmp_path / "metrics.jsonl").read_text().strip().splitlines()
    assert [json.loads(x)["iteration"] for x in lines] == [1, 2, 3]
    loaded = ActorCritic.load(tmp_path / "policy.pt")
    assert not torch.equal(loaded.actor[0].weight, w_before)  # the resumed run kept learning
    obs = torch.zeros(2, 430)
    assert loaded.act(obs).shape == (2, 69)


def test_init_from_policy(tmp_path):
    motions = swing_motions(1, duration_s=1.0)
    cfg = PPOConfig(nworld=2, iterations=1, horizon=4, epochs=1, minibatches=1, policy=PolicyConfig(hidden=(16,)))
    first = train(motions, cfg, tmp_path / "a", log=lambda s: None)
    cfg.iterations = 0  # no updates: the new run holds exactly the initial weights
    second = train(motions, cfg, tmp_path / "b", log=lambda s: None, init_from=tmp_path / "a" / "policy.pt")
    for (k, v), (k2, v2) in zip(first.policy.state_dict().items(), second.policy.state_dict().items()):
        assert k == k2 and torch.equal(v, v2), k
    assert json.loads((tmp_path / "b" / "config.json").read_text())["init_from"].endswith("policy.pt")

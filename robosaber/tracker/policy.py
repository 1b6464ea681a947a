"""Tracking policies: the PPO actor-critic and the no-learning IK baseline.

Both map the environment's 430-float observation (``robosaber.tracker.env``) to 69 actions in
[-1, 1] that offset the retargeted pose's PD targets. The actor's last layer starts near zero, so an
untrained policy behaves like :class:`IKBaseline` and PPO improves from there.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import torch
from torch import nn

from robosaber.tracker.env import ACT_DIM, OBS_DIM, EnvConfig


class RunningNorm(nn.Module):
    """Observation normaliser with running mean and variance (Chan et al. parallel update)."""

    def __init__(self, dim: int, clip: float = 5.0):
        super().__init__()
        self.register_buffer("mean", torch.zeros(dim))
        self.register_buffer("var", torch.ones(dim))
        self.register_buffer("count", torch.tensor(1e-4))
        self.clip = clip

    @torch.no_grad()
    def update(self, x: torch.Tensor) -> None:
        x = x.reshape(-1, x.shape[-1]).float()
        b_mean, b_var, n = x.mean(0), x.var(0, unbiased=False), x.shape[0]
        delta = b_mean - self.mean
        tot = self.count + n
        self.mean += delta * n / tot
        self.var = (self.var * self.count + b_var * n + delta ** 2 * self.count * n / tot) / tot
        self.count = tot

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.clamp((x - self.mean) / torch.sqrt(self.var + 1e-8), -self.clip, self.clip)


@dataclass(frozen=True)
class PolicyConfig:
    """Network sizes; ``init_log_std``: log of the Gaussian action noise at the start."""

    hidden: tuple[int, ...] = (512, 256, 128)
    init_log_std: float = -2.3  # sigma 0.1, i.e. 0.05 rad of PD-target noise
    obs_dim: int = OBS_DIM
    act_dim: int = ACT_DIM

    def to_dict(self) -> dict:
        return asdict(self)


def _mlp(sizes: list[int]) -> nn.Sequential:
    layers: list[nn.Module] = []
    for i in range(len(sizes) - 1):
        layers.append(nn.Linear(sizes[i], sizes[i + 1]))
        if i < len(sizes) - 2:
            layers.append(nn.SiLU())
    return nn.Sequential(*layers)


class ActorCritic(nn.Module):
    """Gaussian actor (state-independent, learned log std) and value critic on normalised obs."""

    def __init__(self, cfg: PolicyConfig | None = None):
        super().__init__()
        self.cfg = cfg or PolicyConfig()
        c = self.cfg
        self.norm = RunningNorm(c.obs_dim)
        self.actor = _mlp([c.obs_dim, *c.hidden, c.act_dim])
        self.critic = _mlp([c.obs_dim, *c.hidden, 1])
        self.log_std = nn.Parameter(torch.full((c.act_dim,), c.init_log_std))
        #: The environment settings the policy acts in (action scale, reference lead, feed-forward):
        #: saved with the weights so ``track`` runs the policy as it was trained; None: defaults.
        self.env_cfg: EnvConfig | None = None
        with torch.no_grad():
            self.actor[-1].weight.mul_(0.01)
            self.actor[-1].bias.zero_()

    def dist(self, obs: torch.Tensor) -> tuple[torch.distributions.Normal, torch.Tensor]:
        x = self.norm(obs)
        mu = self.actor(x)
        return torch.distributions.Normal(mu, self.log_std.exp().expand_as(mu)), self.critic(x).squeeze(-1)

    @torch.no_grad()
    def act(self, obs: torch.Tensor, deterministic: bool = True) -> torch.Tensor:
        """Actions ``(W, 69)`` for observations ``(W, 430)``."""
        mu = self.actor(self.norm(obs))
        a = mu if deterministic else mu + self.log_std.exp() * torch.randn_like(mu)
        return a.clamp(-1.0, 1.0)

    def save(self, path) -> None:
        blob = {"policy_cfg": self.cfg.to_dict(), "state_dict": self.state_dict()}
        if self.env_cfg is not None:
            blob["env_cfg"] = self.env_cfg.to_dict()
        torch.save(blob, path)

    @classmethod
    def load(cls, path, device: str | torch.device = "cpu") -> "ActorCritic":
        """Load from a file written by :meth:`save` or a training checkpoint (weights only: a
        crafted file raises :class:`~robosaber.weights.ModelFileError` and runs no code)."""
        from robosaber.weights import load_weights

        blob = load_weights(path, map_location=device)
        cfg = dict(blob["policy_cfg"])
        cfg["hidden"] = tuple(cfg["hidden"])
        pol = cls(PolicyConfig(**cfg))
        pol.load_state_dict(blob["state_dict"] if "state_dict" in blob else blob["policy"])
        if blob.get("env_cfg") is not None:
            pol.env_cfg = env_config_from(blob["env_cfg"])
        return pol.to(device)


def env_config_from(d: dict) -> EnvConfig:
    """An ``EnvConfig`` from a saved dict; keys this version does not know are dropped (a newer
    file) and missing ones take their defaults (an older file)."""
    from dataclasses import fields

    known = {f.name for f in fields(EnvConfig)}
    return EnvConfig(**{k: v for k, v in d.items() if k in known})


class IKBaseline:
    """No-learning baseline: zero actions, i.e. PD-track the IK-retargeted pose as is."""

    def act(self, obs: torch.Tensor, deterministic: bool = True) -> torch.Tensor:
        return torch.zeros(obs.shape[0], ACT_DIM, device=obs.device)

    def to(self, device):
        return self

"""PPO training of the 3p tracking policy, with checkpoints, resume and a recorded config.

Why a compact PPO and not ``rsl-rl-lib``: its current release (5.5.1) requires ``tensordict``
(a compiled extension pinned to matching torch builds), ``tensorboard``, ``onnx``, ``onnxscript`` and
``GitPython``; none is in the project's stack, ``tensordict`` would have to match both the CPU torch
2.13 here and the CUDA torch 2.11 on the GPU machine, and every wheel must travel to that machine
within the 64 MiB per-call limit. The algorithm needs ~150 lines of torch, so it lives here:
clipped surrogate, clipped value loss, GAE(lambda), advantage normalisation, minibatch epochs,
adaptive learning rate from the KL divergence (as rsl-rl does), value bootstrapping on truncation.

Every run writes into ``out_dir``: ``config.json`` (the resolved configuration of all parts),
``metrics.jsonl`` (one line per iteration), ``ckpt_latest.pt`` (policy, optimiser, normaliser,
iteration, RNG state; rewritten every ``save_every`` iterations and at the end) and ``policy.pt``
(the policy alone, for :func:`robosaber.tracker.track.track`). Calling :func:`train` again on the
same ``out_dir`` resumes from ``ckpt_latest.pt`` and continues to ``iterations`` in total.

GPU (one command; a CUDA torch plus warp-lang, mujoco and mujoco-warp, see the README's "GPU machines")::

    python -m robosaber.tracker.train --out runs/run --nworld 4096 --iterations 200 \\
        --backend mujoco_warp --device cuda --synthetic 32 --players 32
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import torch

from robosaber.errors import InputError
from robosaber.motion.types import Motion3p
from robosaber.tracker.body import BodyParams, SimConfig
from robosaber.tracker.env import EnvConfig, TrackingEnv
from robosaber.tracker.policy import ActorCritic, PolicyConfig
from robosaber.weights import load_weights


@dataclass
class PPOConfig:
    """PPO settings. ``horizon``: control steps per world per iteration."""

    nworld: int = 4096
    iterations: int = 200
    horizon: int = 32
    epochs: int = 5
    minibatches: int = 4
    lr: float = 3e-4
    gamma: float = 0.99
    lam: float = 0.95
    clip: float = 0.2
    value_coef: float = 1.0
    entropy_coef: float = 0.0
    max_grad_norm: float = 1.0
    desired_kl: float = 0.01
    save_every: int = 10
    seed: int = 0
    backend: str = "mujoco"
    device: str = "cpu"
    policy: PolicyConfig = field(default_factory=PolicyConfig)
    env: EnvConfig = field(default_factory=EnvConfig)
    sim: SimConfig = field(default_factory=SimConfig)
    body: BodyParams = field(default_factory=BodyParams)
    hand_mass_scales: tuple[float, ...] = (1.0,)

    def to_dict(self) -> dict:
        d = asdict(self)
        d["body"] = self.body.to_dict()
        return d


@dataclass
class TrainResult:
    """``history``: per-iteration metrics of this call; ``out_dir``: where the run lives."""

    policy: ActorCritic
    history: list[dict]
    out_dir: Path
    iteration: int


def _gae(rew, val, next_val, term, trunc_boot, gamma, lam):
    """Advantages and returns ``(T, W)``; ``next_val`` is V(s_{t+1}) before resets, zeroed on
    termination; ``trunc_boot`` marks steps after which the episode was cut (no carry-over)."""
    T = rew.shape[0]
    adv = torch.zeros_like(rew)
    last = torch.zeros_like(rew[0])
    for t in reversed(range(T)):
        nv = next_val[t] * (~term[t]).float()
        delta = rew[t] + gamma * nv - val[t]
        cont = (~(term[t] | trunc_boot[t])).float()
        last = delta + gamma * lam * cont * last
        adv[t] = last
    return adv, adv + val


def train(motions: list[Motion3p], cfg: PPOConfig | None = None, out_dir: str | Path = "runs/tracker",
          resume: bool = True, log=print, max_seconds: float | None = None,
          init_from: str | Path | None = None) -> TrainResult:
    """Train (or resume training) a tracking policy on ``motions`` (60 fps Motion3p, any length of
    at least 0.1 s) up to ``cfg.iterations`` in total; see the module docstring for the files
    written. ``max_seconds``: stop early (after a checkpoint) once this much wall time has passed.
    ``init_from``: a ``policy.pt`` whose weights (and observation normaliser) start a new run (used
    only when ``out_dir`` has no checkpoint to resume; its network sizes must match ``cfg.policy``)."""
    t_start = time.time()
    cfg = cfg or PPOConfig()
    if cfg.nworld < 1 or cfg.horizon < 1 or cfg.minibatches < 1:
        raise InputError("train", "nworld, horizon and minibatches must be positive")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    torch.manual_seed(cfg.seed)
    dev = torch.device(cfg.device)
    params = [cfg.body.with_(hand_mass_scale=cfg.hand_mass_scales[i % len(cfg.hand_mass_scales)])
              for i in range(cfg.nworld)]
    env = TrackingEnv(motions, cfg.nworld, params, backend=cfg.backend, device=cfg.device, sim=cfg.sim,
                      cfg=cfg.env, mode="train", seed=cfg.seed)
    pol = ActorCritic(cfg.policy).to(dev)
    pol.env_cfg = cfg.env  # saved with every policy.pt, so track() acts in the same environment
    opt = torch.optim.Adam(pol.parameters(), lr=cfg.lr)
    lr = cfg.lr
    start = 0
    ckpt = out / "ckpt_latest.pt"
    if resume and ckpt.exists():
        blob = load_weights(ckpt, map_location=dev)  # weights only: a crafted checkpoint runs no code
        pol.load_state_dict(blob["policy"])
        opt.load_state_dict(blob["optim"])
        start, lr = int(blob["iteration"]), float(blob["lr"])
        torch.set_rng_state(blob["torch_rng"].cpu())
        env.gen.set_state(blob["env_rng"].cpu())
        log(f"resumed from {ckpt} at iteration {start}")
    elif init_from is not None:
        pol.load_state_dict(ActorCritic.load(init_from, device=dev).state_dict())
        log(f"initialised from {init_from}")
    resolved = cfg.to_dict() | {"n_motions": len(motions), "motion_frames": int(sum(len(m) for m in motions)),
                                "resumed_at": start, "init_from": str(init_from) if init_from else None,
                                "torch": torch.__version__}
    with open(out / "config.json", "w") as f:
        json.dump(resolved, f, indent=2, default=str)
    W, T = cfg.nworld, cfg.horizon
    obs = env.observe()
    history: list[dict] = []
    it = start
    for it in range(start, cfg.iterations):
        t0 = time.time()
        buf = {k: [] for k in ("obs", "act", "logp", "val", "rew", "next_val", "term", "trunc")}
        ep_err, ep_term, ep_fell, rtrack = [], 0, 0, []
        pol.eval()
        for _ in range(T):
            with torch.no_grad():
                pol.norm.update(obs)
                d, v = pol.dist(obs)
                a = d.sample()
                logp = d.log_prob(a).sum(-1)
            nobs, rew, term, trunc, info = env.step(a)
            with torch.no_grad():
                _, nv = pol.dist(info["terminal_obs"])
            for k, x in (("obs", obs), ("act", a), ("logp", logp), ("val", v), ("rew", rew),
                         ("next_val", nv), ("term", term), ("trunc", trunc)):
                buf[k].append(x)
            ep_err.append(info["pos_err"].mean(0))
            rtrack.append(info["reward_track"].mean())
            ep_term += int(term.sum())
            ep_fell += int(info["fell"].sum())
            obs = nobs
        b = {k: torch.stack(v) for k, v in buf.items()}
        t_roll = time.time() - t0
        adv, ret = _gae(b["rew"], b["val"], b["next_val"], b["term"], b["trunc"], cfg.gamma, cfg.lam)
        flat = lambda x: x.reshape(T * W, *x.shape[2:])  # noqa: E731
        o, a_, lp, ad, rt, v_old = map(flat, (b["obs"], b["act"], b["logp"], adv, ret, b["val"]))
        ad = (ad - ad.mean()) / (ad.std() + 1e-8)
        pol.train()
        n = T * W
        mb = max(1, n // cfg.minibatches)
        kls, losses = [], []
        for _ in range(cfg.epochs):
            perm = torch.randperm(n, device=dev)
            for i in range(0, n, mb):
                idx = perm[i:i + mb]
                d, v = pol.dist(o[idx])
                logp = d.log_prob(a_[idx]).sum(-1)
                ratio = torch.exp(logp - lp[idx])
                s1, s2 = ratio * ad[idx], torch.clamp(ratio, 1 - cfg.clip, 1 + cfg.clip) * ad[idx]
                v_clip = v_old[idx] + (v - v_old[idx]).clamp(-cfg.clip, cfg.clip)
                v_loss = torch.max((v - rt[idx]) ** 2, (v_clip - rt[idx]) ** 2).mean()
                loss = -torch.min(s1, s2).mean() + cfg.value_coef * v_loss - cfg.entropy_coef * d.entropy().sum(-1).mean()
                opt.zero_grad()
                loss.backward()
                torch.nn.utils.clip_grad_norm_(pol.parameters(), cfg.max_grad_norm)
                opt.step()
                with torch.no_grad():
                    kl = (lp[idx] - logp).mean().item()
                kls.append(kl)
                losses.append(loss.item())
                if kl > 2 * cfg.desired_kl:
                    lr = max(1e-5, lr / 1.5)
                elif kl < cfg.desired_kl / 2:
                    lr = min(1e-2, lr * 1.5)
                for g in opt.param_groups:
                    g["lr"] = lr
        err = torch.stack(ep_err).mean(0).cpu().numpy()
        rec = {"iteration": it + 1, "reward": float(b["rew"].mean()), "reward_track": float(torch.stack(rtrack).mean()),
               "pos_err_head": float(err[0]), "pos_err_left": float(err[1]), "pos_err_right": float(err[2]),
               "terminations": ep_term, "falls": ep_fell, "loss": float(np.mean(losses)), "kl": float(np.mean(kls)),
               "lr": lr, "log_std": float(pol.log_std.detach().mean()), "rollout_s": t_roll, "iter_s": time.time() - t0,
               "steps_per_s": T * W / max(t_roll, 1e-9)}
        history.append(rec)
        with open(out / "metrics.jsonl", "a") as f:
            f.write(json.dumps(rec) + "\n")
        log(" ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}" for k, v in rec.items()))
        out_of_time = max_seconds is not None and time.time() - t_start > max_seconds
        if (it + 1) % cfg.save_every == 0 or it + 1 == cfg.iterations or out_of_time:
            _save(out, pol, opt, it + 1, lr, env)
        if out_of_time:
            log(f"stopping after {time.time() - t_start:.0f} s (max_seconds)")
            break
    it = history[-1]["iteration"] if history else start
    return TrainResult(policy=pol, history=history, out_dir=out, iteration=it)


def _save(out: Path, pol: ActorCritic, opt, iteration: int, lr: float, env: TrackingEnv) -> None:
    blob = {"policy": pol.state_dict(), "optim": opt.state_dict(), "iteration": iteration, "lr": lr,
            "policy_cfg": pol.cfg.to_dict(), "env_cfg": pol.env_cfg.to_dict() if pol.env_cfg else None, "torch_rng": torch.get_rng_state(), "env_rng": env.gen.get_state()}
    tmp = out / "ckpt_latest.pt.tmp"
    torch.save(blob, tmp)
    tmp.replace(out / "ckpt_latest.pt")
    pol.save(out / "policy.pt")


def main(argv: list[str] | None = None) -> None:
    """Command line: train on synthetic swing and scripted-player motions (lake motions go through
    :func:`train` directly)."""
    from robosaber.tracker.data import player_motions
    from robosaber.tracker.motions import swing_motions

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", required=True)
    ap.add_argument("--nworld", type=int, default=4096)
    ap.add_argument("--iterations", type=int, default=200)
    ap.add_argument("--horizon", type=int, default=32)
    ap.add_argument("--backend", default="mujoco")
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--synthetic", type=int, default=64, help="number of synthetic swing motions")
    ap.add_argument("--players", type=int, default=0, help="number of scripted-player motions")
    ap.add_argument("--duration", type=float, default=8.0)
    ap.add_argument("--hand-mass-scales", default="1.0", help="comma-separated, cycled over worlds")
    ap.add_argument("--save-every", type=int, default=10)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--hidden", default="512,256,128")
    ap.add_argument("--init", default=None, help="policy.pt to start from when --out has no checkpoint")
    ap.add_argument("--max-seconds", type=float, default=0.0, help="stop after this wall time (0: no limit)")
    a = ap.parse_args(argv)
    cfg = PPOConfig(nworld=a.nworld, iterations=a.iterations, horizon=a.horizon, backend=a.backend,
                    device=a.device, save_every=a.save_every, seed=a.seed,
                    hand_mass_scales=tuple(float(x) for x in a.hand_mass_scales.split(",")),
                    policy=PolicyConfig(hidden=tuple(int(x) for x in a.hidden.split(","))))
    motions = swing_motions(a.synthetic, duration_s=a.duration, seed=a.seed) if a.synthetic else []
    if a.players:
        motions += player_motions(a.players, duration_s=a.duration, seed=a.seed)
    train(motions, cfg, a.out, max_seconds=a.max_seconds or None, init_from=a.init)


if __name__ == "__main__":
    main()

"""Benchmark: how well the generator's chunk VAE reconstructs the motion it was trained on.

The generator can only play what its decoder can draw. This probe takes random training chunks
(``windows_from_pair`` on a corpus exported by ``generator_gpu_train.py export``), and for a trained
model reports, in metres (world frame, z up):

* hand-height percentiles (1st .. 99th) of the data, of the VAE reconstruction (encoder -> argmax
  code -> decoder) and of samples from the game encoder's prior (8 per chunk, true pose history);
* the mean hand position error of the reconstruction, of the best and the mean of the 8 prior
  samples, and of always predicting the mean pose (the floor a VAE that encodes nothing reaches).

``--train-vae STEPS`` instead trains a fresh chunk VAE alone (no game encoder, recon loss only, Adam,
``--batch`` chunks a step) with the given config, printing the held-out reconstruction error every
1000 steps: a quick test of whether a VAE size can represent the data at all.

    python -m experiments.generator_vae_probe --corpus .gpu/gen/corpus.pkl.gz --model models/generator
    python -m experiments.generator_vae_probe --corpus .gpu/gen/corpus.pkl.gz --train-vae 9000 \\
        --set channels=32 --set categories=8 --set d_model=64 --set ff_dim=128 --lr 1e-3

Results, 2-core VM (CPU, 1 thread, torch 2.13.0+cpu, commit 4b9e1ad), demo corpus (58 recordings;
probe: 2320 chunks, 40 per recording; --train-vae: 100 windows per recording, 2 chunks each, 10440
train / 1160 held-out chunks, seed 0)::

    model                                   data p1-p99 (m)  recon p1-p99 (m)  recon err  prior best/mean of 8  mean-pose err
    shipped tiny (16 x 4, d 32), 6000 steps   0.72 - 1.81      0.86 - 1.33       0.260      0.249 / 0.268         0.278
    32 x 8, d 64, 6000 steps (16 windows)     0.72 - 1.81      0.75 - 1.37       0.248      0.236 / 0.251         0.278

    --train-vae, held-out hand error (m), mean pose 0.285    step 1000  3000   5000   9000
    tiny (16 x 4, d 32), lr 3e-3                               0.263     0.259
    32 x 8, d 64, ff 128, lr 1e-3                              0.265     0.193  0.121  0.110

Prints one table with the machine, versions and commit; never part of the test run.
"""

from __future__ import annotations

import argparse
import gzip
import os
import pickle
import platform
import time
from pathlib import Path

import numpy as np
import torch

from benchmarks._common import git_commit

HAND_POS = [9, 10, 11, 18, 19, 20]  # pose27 layout: per point position (3) then 6-D rotation (6)
HAND_Z = [11, 20]
PCT = (1, 5, 25, 50, 75, 95, 99)


def hand_error(x: torch.Tensor, ref: torch.Tensor) -> torch.Tensor:
    """Mean over hands of the hand position error (m), per leading index."""
    d = (x - ref)[..., HAND_POS].unflatten(-1, (2, 3))
    return (d**2).sum(-1).sqrt().mean(-1)


def load_windows(corpus: str, cfg, per_recording: int, seed: int) -> list[dict]:
    from robosaber.generator.dataset import windows_from_pair

    with gzip.open(corpus, "rb") as f:
        c = pickle.load(f)
    rng = np.random.default_rng(seed)
    out: list[dict] = []
    for motion, diff in c["pairs"]:
        out += windows_from_pair(motion, diff, cfg, rng, count=per_recording)
    if not out:
        raise SystemExit(f"{corpus}: no training windows (recordings shorter than one window?)")
    return out


def probe_model(a) -> None:
    from robosaber.generator import load_generator
    from robosaber.generator.model import argmax_onehot
    from robosaber.generator.train import _game_batch

    p = Path(a.model)
    model = load_generator(p / "generator.pt" if p.is_dir() else p)
    cfg = model.cfg
    w = load_windows(a.corpus, cfg, a.per_recording, a.seed)
    keys = torch.tensor(np.stack([x["keyframes"] for x in w]))
    h, k = cfg.history, cfg.keyframes
    target = keys[:, h:h + k]  # the first chunk after the pose history
    feats = {n: torch.tensor(np.stack([x[n] for x in w])) for n in ("notes", "notes_mask", "bombs", "bombs_mask", "walls", "walls_mask")}
    with torch.no_grad():
        recon = model.vae.decode(argmax_onehot(model.vae.encode(target)))
        zg = model.game_logits(_game_batch(feats, 0, keys[:, :h]))
        prior = model.sample_keys(zg, 8, generator=torch.Generator().manual_seed(a.seed))
    mean_pose = target.mean((0, 1), keepdim=True).expand_as(target)
    e_prior = hand_error(prior, target[:, None]).mean(-1)  # (B, 8)
    print(f"model {p} (C x D {cfg.channels} x {cfg.categories}, d_model {cfg.d_model}); {len(w)} chunks")
    print(f"hand height percentiles {PCT} (m):")
    for name, x in (("data", target), ("recon", recon), ("prior", prior)):
        print(f"  {name:<6} " + " ".join(f"{v:6.3f}" for v in np.percentile(x[..., HAND_Z].reshape(-1).numpy(), PCT)))
    print(f"hand error (m): recon {hand_error(recon, target).mean():.3f}, prior best of 8 {e_prior.min(1).values.mean():.3f}, "
          f"prior mean {e_prior.mean():.3f}, mean pose {hand_error(mean_pose, target).mean():.3f}")


def train_vae(a) -> None:
    from experiments.generator_gpu_train import _config  # the same field=value parsing as the training script
    from robosaber.generator.model import ChunkVAE, argmax_onehot, gumbel_onehot

    cfg = _config("tiny", a.set or [], a.seed)
    torch.manual_seed(a.seed)
    w = load_windows(a.corpus, cfg, a.per_recording, a.seed)
    keys = torch.tensor(np.stack([x["keyframes"] for x in w]))
    h, k = cfg.history, cfg.keyframes
    chunks = torch.cat([keys[:, h + i * k:h + (i + 1) * k] for i in range(cfg.rollout_chunks)])
    chunks = chunks[torch.randperm(len(chunks), generator=torch.Generator().manual_seed(a.seed))]
    n_train = int(0.9 * len(chunks))
    train, val = chunks[:n_train], chunks[n_train:]
    vae = ChunkVAE(cfg)
    opt = torch.optim.Adam(vae.parameters(), lr=a.lr)
    print(f"VAE alone: C x D {cfg.channels} x {cfg.categories}, d_model {cfg.d_model}, {len(train)} train / {len(val)} "
          f"held-out chunks, batch {a.batch}, lr {a.lr}; mean-pose error {hand_error(train.mean(0, keepdim=True).expand_as(val), val).mean():.3f} m")
    g = torch.Generator().manual_seed(a.seed)
    t0 = time.time()
    for step in range(1, a.train_vae + 1):
        x = train[torch.randint(0, len(train), (a.batch,), generator=g)]
        hard, _ = gumbel_onehot(vae.encode(x), cfg.gumbel_tau, g)
        loss = ((vae.decode(hard) - x) ** 2).sum(-1).mean()
        opt.zero_grad()
        loss.backward()
        torch.nn.utils.clip_grad_norm_(vae.parameters(), cfg.grad_clip)
        opt.step()
        if step % 1000 == 0 or step == a.train_vae:
            with torch.no_grad():
                err = hand_error(vae.decode(argmax_onehot(vae.encode(val))), val).mean()
            print(f"step {step:6d} loss {loss.item():.4f} held-out hand error {err:.3f} m ({time.time() - t0:.0f} s)", flush=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--corpus", required=True, help="corpus.pkl.gz from generator_gpu_train.py export")
    ap.add_argument("--model", default="models/generator", help="weights file or folder to probe")
    ap.add_argument("--train-vae", type=int, default=0, help="train a fresh VAE alone for this many steps instead")
    ap.add_argument("--set", action="append", help="tiny() config field=value for --train-vae (repeatable)")
    ap.add_argument("--lr", type=float, default=1e-3)
    ap.add_argument("--batch", type=int, default=64)
    ap.add_argument("--per-recording", type=int, default=40, help="windows drawn per recording")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--threads", type=int, default=1)
    a = ap.parse_args()
    torch.set_num_threads(a.threads)
    print(f"machine: {platform.node()} {platform.machine()} {os.cpu_count()} cores, torch {torch.__version__}, "
          f"numpy {np.__version__}, python {platform.python_version()}, threads {a.threads}, commit {git_commit('robosaber/generator')}")
    if a.train_vae:
        train_vae(a)
    else:
        probe_model(a)


if __name__ == "__main__":
    main()

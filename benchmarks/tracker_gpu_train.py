"""Time-boxed PPO training of the 3p tracker on the GPU, then evaluation against the IK baseline.

Trains (or resumes, if ``--out`` holds ``ckpt_latest.pt``; or starts from ``--init policy.pt``) on
synthetic swing motions and, with ``--players N``, scripted-player motions (``robosaber.tracker.data``)
with MuJoCo Warp worlds, for at most ``--seconds`` of wall time, then tracks held-out motions (other
seeds) with the IK baseline and with the trained policy and prints/writes both metric tables.

GPU, one command (wheels staged per /work/shared/tools/gpu/README.md)::

    python benchmarks/tracker_gpu_train.py --out $OUT/run --seconds 300 --nworld 4096

Fine-tune the shipped policy on scripted players (carry a copy of the shipped checkpoint folder)::

    python benchmarks/tracker_gpu_train.py --out $OUT/run --seconds 300 --nworld 4096 \
        --motions 32 --players 64 --eval-motions 12 --eval-players 12

To resume on a fresh machine, carry the fetched run folder back and pass it as ``--out``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from robosaber.tracker.body import BodyParams  # noqa: E402
from robosaber.tracker.data import player_motions  # noqa: E402
from robosaber.tracker.evaluate import evaluate  # noqa: E402
from robosaber.tracker.motions import swing_motions  # noqa: E402
from robosaber.tracker.policy import PolicyConfig  # noqa: E402
from robosaber.tracker.track import track  # noqa: E402
from robosaber.tracker.train import PPOConfig, train  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", required=True)
    ap.add_argument("--seconds", type=float, default=300.0)
    ap.add_argument("--nworld", type=int, default=4096)
    ap.add_argument("--iterations", type=int, default=10000)
    ap.add_argument("--motions", type=int, default=32)
    ap.add_argument("--players", type=int, default=0, help="scripted-player motions added to the training set")
    ap.add_argument("--eval-players", type=int, default=0, help="held-out scripted-player motions to evaluate on")
    ap.add_argument("--duration", type=float, default=8.0)
    ap.add_argument("--eval-motions", type=int, default=64)
    ap.add_argument("--device", default="cuda")
    ap.add_argument("--backend", default="mujoco_warp")
    ap.add_argument("--hand-mass-scales", default="1.0,20.0")
    ap.add_argument("--save-every", type=int, default=20)
    ap.add_argument("--init", default=None, help="policy.pt to start from when --out has no checkpoint")
    a = ap.parse_args()
    t0 = time.time()
    cfg = PPOConfig(nworld=a.nworld, iterations=a.iterations, backend=a.backend, device=a.device,
                    save_every=a.save_every, lr=1e-4,
                    hand_mass_scales=tuple(float(x) for x in a.hand_mass_scales.split(",")),
                    policy=PolicyConfig())
    motions = swing_motions(a.motions, duration_s=a.duration, seed=0) if a.motions else []
    if a.players:
        motions += player_motions(a.players, duration_s=a.duration, seed=0)
    res = train(motions, cfg, a.out, max_seconds=a.seconds, log=lambda s: print(s, flush=True), init_from=a.init)
    print(f"trained to iteration {res.iteration} in {time.time() - t0:.0f} s", flush=True)
    held_out = swing_motions(a.eval_motions, duration_s=a.duration, seed=10_000) if a.eval_motions else []
    if a.eval_players:
        held_out += player_motions(a.eval_players, duration_s=a.duration, seed=10_000)
    scales = cfg.hand_mass_scales
    params = [BodyParams(hand_mass_scale=scales[i % len(scales)]) for i in range(len(held_out))]
    report = {"iteration": res.iteration, "train_s": time.time() - t0}
    for name, pol in (("ik_baseline", None), ("ppo", res.policy.eval())):
        t1 = time.time()
        met = evaluate(track(held_out, params, policy=pol, backend=a.backend, device=a.device))
        report[name] = met.to_dict() | {"track_s": time.time() - t1}
        print(f"== {name} ({len(held_out)} held-out motions of {a.duration} s, hand scales {scales})")
        print(met.table(), flush=True)
    report["gpu"] = torch.cuda.get_device_name(0) if torch.cuda.is_available() else "cpu"
    Path(a.out, "eval.json").write_text(json.dumps(report, indent=1))


if __name__ == "__main__":
    main()

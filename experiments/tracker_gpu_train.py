"""Time-boxed PPO training of the 3p tracker on the GPU, then evaluation against the IK baseline.

Trains (or resumes, if ``--out`` holds ``ckpt_latest.pt``; or starts from ``--init policy.pt``) on a
mixture of synthetic swings (``--motions``), scripted players (``--players``, all three skills) and
chunks of real recordings (``--real-train``, scaled to the body's height, see
``robosaber.tracker.data.recording_chunks``), with MuJoCo Warp worlds, for at most ``--seconds`` of
wall time. Then it tracks held-out motions of each kind (other seeds, other recordings) with the IK
baseline and the trained policy, with hands x1 and x``--heavy`` separately, prints a table per
(kind, hand mass) and scores the physical trajectories of the held-out scripted plays against
their maps with TorchSaber next to the kinematic input (the paper's Fig. 3).

GPU, one command (a CUDA torch plus warp-lang, mujoco and mujoco-warp; the README's "GPU machines")::

    python -m experiments.tracker_gpu_train --out runs/run --seconds 300 --nworld 4096 \\
        --init models/tracker/policy.pt --motions 32 --players 96 \\
        --real-train REAL_DATA/metaguard-simsaber/bang/replay.bsor,... \\
        --real-eval REAL_DATA/metaguard-simsaber/as-it-was/replay.bsor,...

``--seconds 0`` skips training and evaluates ``--init`` (or the checkpoint in ``--out``); with
``--ref-lead-frames K`` it evaluates those weights acting on PD targets ``K`` control frames ahead
of the reference and writes them so as ``--out/policy.pt``. To resume on a fresh machine, carry the
fetched run folder back and pass it as ``--out``.
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch

from robosaber.motion.resample import resample_motion
from robosaber.motion.types import Motion3p
from robosaber.run_support import git_commit, portable_args
from robosaber.torchsaber.simulate import play_scores
from robosaber.tracker.body import BodyParams
from robosaber.tracker.data import map_play_chunks, player_episodes, recording_chunks, sped_up
from robosaber.tracker.env import EnvConfig
from robosaber.tracker.evaluate import evaluate
from robosaber.tracker.motions import swing_motions
from robosaber.tracker.policy import ActorCritic, PolicyConfig
from robosaber.tracker.track import track
from robosaber.tracker.train import PPOConfig, train


def _paths(s: str) -> list[str]:
    return [p for p in s.split(",") if p] if s else []


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", required=True)
    ap.add_argument("--seconds", type=float, default=300.0)
    ap.add_argument("--nworld", type=int, default=4096)
    ap.add_argument("--iterations", type=int, default=100000)
    ap.add_argument("--motions", type=int, default=32, help="synthetic swing motions in the training set")
    ap.add_argument("--players", type=int, default=0, help="scripted-player motions in the training set")
    ap.add_argument("--real-train", default="", help="comma-separated BSOR/XROR files cut into training chunks")
    ap.add_argument("--chunk", type=float, default=10.0, help="seconds per real training chunk")
    ap.add_argument("--real-speeds", default="1.0",
                    help="comma-separated playback speeds of the real training chunks (1.2: 20%% faster hands)")
    ap.add_argument("--map-train-crouch-every-s", type=float, default=None,
                    help="also play each --map-train map with a 1 s crouch wall every this many seconds "
                         "(robosaber.synthetic.augment): the scripted players duck under them")
    ap.add_argument("--map-train", default="",
                    help="comma-separated map folders whose --map-difficulty the scripted expert and intermediate play")
    ap.add_argument("--map-difficulty", default="ExpertPlus")
    ap.add_argument("--duration", type=float, default=8.0)
    ap.add_argument("--eval-motions", type=int, default=8)
    ap.add_argument("--eval-players", type=int, default=12)
    ap.add_argument("--real-eval", default="", help="comma-separated held-out BSOR/XROR files")
    ap.add_argument("--eval-chunk", type=float, default=20.0)
    ap.add_argument("--eval-chunks-per-recording", type=int, default=3)
    ap.add_argument("--device", default="cuda")
    ap.add_argument("--backend", default="mujoco_warp")
    ap.add_argument("--hand-mass-scales", default="1.0",
                    help="hand-mass scales trained on (default hands only, as the paper: x20 is a test-time body)")
    ap.add_argument("--heavy", type=float, default=20.0, help="hand-mass scale of the heavy evaluation")
    ap.add_argument("--lr", type=float, default=1e-4)
    ap.add_argument("--ref-lead-frames", type=int, default=None,
                    help="PD targets from the reference this many control frames ahead (the PD loop lags about one); "
                         "training default 0; with --seconds 0 it re-targets the evaluated policy, saved as --out/policy.pt")
    ap.add_argument("--arm-ik-iters", type=int, default=None,
                    help="online arm IK iterations per control step (EnvConfig.arm_ik_iters; 0 off); like --ref-lead-frames, "
                         "with --seconds 0 it re-targets the evaluated policy")
    ap.add_argument("--arm-ik-predict-s", type=float, default=None, help="EnvConfig.arm_ik_predict_s (s)")
    ap.add_argument("--arm-ik-max-dev-rad", type=float, default=None, help="EnvConfig.arm_ik_max_dev_rad (rad)")
    ap.add_argument("--head-ik", action=argparse.BooleanOptionalAction, default=None, help="EnvConfig.head_ik")
    ap.add_argument("--arm-ik-residual", action=argparse.BooleanOptionalAction, default=None,
                    help="EnvConfig.arm_ik_residual: keep the policy's residual on the re-solved joints")
    ap.add_argument("--term-dist-m", type=float, default=None,
                    help="EnvConfig.term_dist_m: a training episode ends when a tracked point is this far off (m); "
                         "larger lets the policy learn to recover from what tracking would otherwise reset")
    ap.add_argument("--term-dist-hands-m", type=float, default=None,
                    help="EnvConfig.term_dist_hands_m: the same for the saber grips (m; default --term-dist-m); "
                         "robosaber track resets a saber only from 1 m")
    ap.add_argument("--balance-gain", type=float, default=None,
                    help="EnvConfig.balance_gain: ankle/hip balance feedback (rad per m of centre-of-mass error; 0 off)")
    ap.add_argument("--balance-deadband-m", type=float, default=None, help="EnvConfig.balance_deadband_m (m)")
    ap.add_argument("--balance-back-deadband-m", type=float, default=None, help="EnvConfig.balance_back_deadband_m (m)")
    ap.add_argument("--balance-back-gain", type=float, default=None, help="EnvConfig.balance_back_gain (rad per m)")
    ap.add_argument("--save-every", type=int, default=20)
    ap.add_argument("--init", default=None, help="policy.pt to start from when --out has no checkpoint")
    a = ap.parse_args()
    t0 = time.time()
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    env_set = {k: v for k, v in (("ref_lead_frames", a.ref_lead_frames), ("arm_ik_iters", a.arm_ik_iters),
                                 ("arm_ik_predict_s", a.arm_ik_predict_s), ("arm_ik_max_dev_rad", a.arm_ik_max_dev_rad),
                                 ("head_ik", a.head_ik), ("arm_ik_residual", a.arm_ik_residual),
                                 ("term_dist_m", a.term_dist_m), ("term_dist_hands_m", a.term_dist_hands_m),
                                 ("balance_gain", a.balance_gain),
                                 ("balance_deadband_m", a.balance_deadband_m),
                                 ("balance_back_deadband_m", a.balance_back_deadband_m),
                                 ("balance_back_gain", a.balance_back_gain)) if v is not None}
    cfg = PPOConfig(nworld=a.nworld, iterations=a.iterations, backend=a.backend, device=a.device,
                    save_every=a.save_every, lr=a.lr,
                    hand_mass_scales=tuple(float(x) for x in a.hand_mass_scales.split(",")),
                    policy=PolicyConfig(), env=EnvConfig(**env_set))
    report: dict = {"args": portable_args(vars(a))}
    if a.seconds > 0:
        motions = swing_motions(a.motions, duration_s=a.duration, seed=0) if a.motions else []
        if a.players:
            motions += [e[0] for e in player_episodes(a.players, duration_s=a.duration, seed=0)]
        n_real = n_maps = 0
        if a.real_train:
            real = recording_chunks(_paths(a.real_train), chunk_s=a.chunk)
            real = [m if f == 1.0 else sped_up(m, f) for f in (float(x) for x in a.real_speeds.split(",")) for m in real]
            n_real = len(real)
            motions += real
        if a.map_train:
            plays = map_play_chunks(_paths(a.map_train), a.map_difficulty, chunk_s=a.chunk,
                                    crouch_every_s=a.map_train_crouch_every_s)
            n_maps = len(plays)
            motions += plays
        report["train_motions"] = {"swings": a.motions, "players": a.players, "real_chunks": n_real,
                                   "real_speeds": a.real_speeds, "map_play_chunks": n_maps}
        print(f"training motions: {report['train_motions']} ({time.time() - t0:.0f} s to build)", flush=True)
        res = train(motions, cfg, out, max_seconds=a.seconds, log=lambda s: print(s, flush=True), init_from=a.init)
        policy = res.policy.eval()
        report["iteration"] = res.iteration
        print(f"trained to iteration {res.iteration} in {time.time() - t0:.0f} s", flush=True)
    else:
        src = out / "policy.pt" if (out / "policy.pt").exists() else a.init
        policy = ActorCritic.load(src, device=a.device).eval()
        if env_set:  # the same weights acting in a changed environment (PD targets further ahead, online arm IK)
            policy.env_cfg = replace(policy.env_cfg or EnvConfig(), **env_set)
            policy.save(out / "policy.pt")
            report["env_set"] = env_set
        report["evaluated"] = str(src)
    report["train_s"] = time.time() - t0

    groups: dict[str, list[Motion3p]] = {}
    if a.eval_motions:
        groups["synthetic"] = swing_motions(a.eval_motions, duration_s=a.duration, seed=10_000)
    episodes = player_episodes(a.eval_players, duration_s=a.duration, seed=10_000) if a.eval_players else []
    if episodes:
        groups["players"] = [e[0] for e in episodes]
    if a.real_eval:
        groups["real"] = recording_chunks(_paths(a.real_eval), chunk_s=a.eval_chunk,
                                          max_chunks=a.eval_chunks_per_recording)
    report["eval"] = {}
    tracked_players: dict[float, list[Motion3p]] = {}
    for gname, motions in groups.items():
        for scale in (1.0, a.heavy):
            params = BodyParams(hand_mass_scale=scale)
            for name, pol in (("ik_baseline", None), ("ppo", policy)):
                t1 = time.time()
                res = track(motions, params, policy=pol, backend=a.backend, device=a.device)
                met = evaluate(res)
                key = f"{gname}/hands_x{scale:g}/{name}"
                report["eval"][key] = met.to_dict() | {"track_s": time.time() - t1, "motions": len(motions)}
                print(f"== {key} ({len(motions)} held-out motions)\n{met.table()}", flush=True)
                if gname == "players" and name == "ppo":
                    tracked_players[scale] = res.motion
    if episodes:  # the paper's Fig. 3: kinematic vs physical vs physical with heavy hands
        fig3 = {"kinematic": [], "physics": [], f"physics_x{a.heavy:g}": []}
        for i, (motion, diff, height, skill) in enumerate(episodes):
            fig3["kinematic"].append(play_scores(motion, diff, height) + (skill,))
            fig3["physics"].append(play_scores(resample_motion(tracked_players[1.0][i], motion.fps), diff, height) + (skill,))
            fig3[f"physics_x{a.heavy:g}"].append(
                play_scores(resample_motion(tracked_players[a.heavy][i], motion.fps), diff, height) + (skill,))
        report["fig3"] = fig3
        print(f"== Fig. 3: held-out scripted plays ({len(episodes)}), mean over plays")
        print(f"{'input':<14} {'r_TS':>7} {'score frac':>11}")
        for k, rows in fig3.items():
            print(f"{k:<14} {np.mean([r[0] for r in rows]):>7.3f} {np.mean([r[1] for r in rows]):>11.3f}")
    report["gpu"] = torch.cuda.get_device_name(0) if torch.cuda.is_available() else "cpu"
    report["total_s"] = time.time() - t0
    # the code the numbers were measured with (the tracking controller lives in robosaber/tracker)
    report["commit"] = git_commit("robosaber", "experiments")
    (out / "eval.json").write_text(json.dumps(report, indent=1))


if __name__ == "__main__":
    main()

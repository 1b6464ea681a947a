"""Physics throughput of the Robo-Saber humanoid vs mujoco_warp's bundled humanoid.

Prints a table (machine, versions, git commit, numbers):

* ``ours/backend``: physics steps/s of our 24-body, 69-actuator humanoid through
  ``robosaber.tracker.backends`` (CUDA-graph-captured substeps + kinematics), PD targets held at the
  standing pose plus noise, for each world count;
* ``ours/env``: control steps/s of the full tracking environment (observation, reward, resets) on
  synthetic swing motions, zero actions;
* ``testspeed``: ``mujoco_warp.testspeed`` (its own loop, random controls) on the bundled
  ``test_data/humanoid/humanoid.xml`` and on our humanoid's MJCF, same GPU, same world counts.

GPU (a CUDA torch plus warp-lang, mujoco and mujoco-warp installed), writing the committed result::

    GIT_COMMIT=$(git rev-parse --short HEAD) python -m benchmarks.tracker_speed --device cuda \\
        --nworlds 1024,4096,8192,16384,32768 --json benchmarks/results/tracker_speed_cuda.json

CPU (C MuJoCo backend only)::

    python -m benchmarks.tracker_speed --device cpu --nworlds 2,8
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import torch

from benchmarks._common import ResultFile, machine_info
from robosaber.tracker.backends import make_backend
from robosaber.tracker.body import BodyParams, SimConfig, build_model, humanoid_xml


def _sync(device: str) -> None:
    if device.startswith("cuda"):
        torch.cuda.synchronize()


def bench_backend(nworld: int, device: str, steps: int, nconmax: int, njmax: int) -> dict:
    sim = SimConfig()
    m = build_model(BodyParams(), sim)
    backend = "mujoco" if device == "cpu" else "mujoco_warp"
    kw = {} if backend == "mujoco" else {"nconmax": nconmax, "njmax": njmax}
    t0 = time.time()
    b = make_backend([m] * nworld, sim.substeps, backend=backend, device=device, **kw)
    base = b.state()["qpos"][:, 7:].clone().float()
    g = torch.Generator(device="cpu").manual_seed(0)
    noise = [(0.05 * torch.randn(nworld, m.nu, generator=g)).to(b.device) for _ in range(8)]
    for k in range(2):  # compile + graph capture
        b.step(base + noise[k])
    _sync(device)
    t_setup = time.time() - t0
    t0 = time.time()
    for k in range(steps):
        b.step(base + noise[k % 8])
    _sync(device)
    dt = time.time() - t0
    out = {"case": "ours/backend", "nworld": nworld, "control_steps": steps,
           "physics_steps_per_s": nworld * steps * sim.substeps / dt,
           "control_steps_per_s": nworld * steps / dt, "setup_s": t_setup,
           "head_z_mean": float(b.state()["site_pos"][:, 0, 2].mean())}
    if backend == "mujoco_warp":
        d = b.d
        out["nacon_per_world"] = float(d.nacon.numpy()[0]) / nworld
        out["nefc_max"] = int(d.nefc.numpy().max())
    return out


def bench_env(nworld: int, device: str, steps: int) -> dict:
    from robosaber.tracker.env import TrackingEnv
    from robosaber.tracker.motions import swing_motions

    backend = "mujoco" if device == "cpu" else "mujoco_warp"
    t0 = time.time()
    env = TrackingEnv(swing_motions(16, duration_s=8.0), nworld, backend=backend, device=device, mode="train")
    a = torch.zeros(nworld, 69, device=env.device)
    for _ in range(2):
        env.step(a)
    _sync(device)
    t_setup = time.time() - t0
    t0 = time.time()
    for _ in range(steps):
        env.step(a)
    _sync(device)
    dt = time.time() - t0
    return {"case": "ours/env", "nworld": nworld, "control_steps": steps, "control_steps_per_s": nworld * steps / dt,
            "physics_steps_per_s": nworld * steps * SimConfig().substeps / dt, "setup_s": t_setup}


def run_testspeed(xml_path: str, nworld: int, nstep: int, extra: list[str]) -> dict:
    cmd = [sys.executable, "-m", "mujoco_warp.testspeed", xml_path, f"--nworld={nworld}", f"--nstep={nstep}",
           "--format=json", *extra]
    t0 = time.time()
    p = subprocess.run(cmd, capture_output=True, text=True)
    line = next((x for x in reversed(p.stdout.strip().splitlines()) if x.startswith("{")), None)
    if p.returncode != 0 or line is None:
        return {"case": f"testspeed/{Path(xml_path).stem}", "nworld": nworld, "error": (p.stderr or p.stdout)[-800:]}
    met = json.loads(line)
    keys = ("jit_duration", "converged_worlds", "ncon_mean", "nefc_p95", "solver_niter_mean")
    return {"case": f"testspeed/{Path(xml_path).stem}", "nworld": nworld, "physics_steps_per_s": met.get("steps_per_second"),
            "wall_s": time.time() - t0, "raw": {k: met.get(k) for k in keys}}


def _row(results: list[dict], nworld: int) -> dict:
    """One row of the committed result: our humanoid's physics steps/s and testspeed's at ``nworld``."""
    by = {r["case"]: r for r in results if r.get("nworld") == nworld}
    ours = by.get("ours/backend", {}).get("physics_steps_per_s")
    ts = by.get("testspeed/humanoid", {}).get("physics_steps_per_s")
    ts_ours = by.get("testspeed/robosaber_humanoid", {}).get("physics_steps_per_s")
    env = by.get("ours/env", {})
    return {"nworlds": nworld, "ours_steps_per_s": ours, "testspeed_steps_per_s": ts,
            "testspeed_ours_mjcf_steps_per_s": ts_ours,
            "ours_vs_testspeed": (ours / ts) if ours and ts else None,
            "env_control_steps_per_s": env.get("control_steps_per_s"),
            "errors": [r["error"] for r in by.values() if "error" in r] or None}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--device", default="cuda" if torch.cuda.is_available() else "cpu")
    ap.add_argument("--nworlds", default="1024,4096,8192,16384,32768")
    ap.add_argument("--steps", type=int, default=100, help="control steps per timing (8 physics steps each)")
    ap.add_argument("--env-nworlds", default="8192", help="world counts for the full tracking environment")
    ap.add_argument("--testspeed-nstep", type=int, default=1000)
    ap.add_argument("--no-testspeed", action="store_true")
    ap.add_argument("--nconmax", type=int, default=32)
    ap.add_argument("--njmax", type=int, default=160)
    ap.add_argument("--json", default="", help="write the result file here (rewritten after every row), "
                    "e.g. benchmarks/results/tracker_speed_cuda.json")
    a = ap.parse_args()
    worlds = [int(x) for x in a.nworlds.split(",") if x]
    env_worlds = {int(x) for x in a.env_nworlds.split(",") if x}
    info = machine_info(a.device, "robosaber/tracker")
    out = ResultFile(a.json, "tracker_speed", info, vars(a))
    print("machine:", json.dumps(info))
    bundled = ours_xml = None
    if a.device != "cpu" and not a.no_testspeed:
        import mujoco_warp

        bundled = str(Path(mujoco_warp.__file__).parent / "test_data" / "humanoid" / "humanoid.xml")
        ours_xml = Path(tempfile.mkdtemp()) / "robosaber_humanoid.xml"
        ours_xml.write_text(humanoid_xml())
    raw: list[dict] = []
    for n in worlds:
        raw.append(bench_backend(n, a.device, a.steps, a.nconmax, a.njmax))
        print(json.dumps(raw[-1]), flush=True)
        if n in env_worlds:
            raw.append(bench_env(n, a.device, max(a.steps // 2, 1)))
            print(json.dumps(raw[-1]), flush=True)
        if bundled:
            # the bundled humanoid under random controls overflows its line search in a few worlds;
            # testspeed aborts on that by default, so let it continue
            raw.append(run_testspeed(bundled, n, a.testspeed_nstep,
                                     ["--nconmax=24", "--njmax=64", "--overflow_behavior=continue"]))
            print(json.dumps(raw[-1]), flush=True)
            raw.append(run_testspeed(str(ours_xml), n, a.testspeed_nstep,
                                     [f"--nconmax={a.nconmax}", f"--njmax={a.njmax}", "--overflow_behavior=continue"]))
            print(json.dumps(raw[-1]), flush=True)
        out.set(raw=raw)
        out.add(_row(raw, n))
    out.finish()
    print(f"\n{'case':<32} {'worlds':>7} {'physics steps/s':>16} {'control steps/s':>16}")
    for r in raw:
        ps = r.get("physics_steps_per_s")
        cs = r.get("control_steps_per_s")
        ps_s = "" if ps is None else f"{ps:,.0f}"
        cs_s = "" if cs is None else f"{cs:,.0f}"
        print(f"{r['case']:<32} {r['nworld']:>7} {ps_s:>16} {cs_s:>16}" + ("  ERROR" if "error" in r else ""))
    print("\n| worlds | ours steps/s | testspeed steps/s | ours / testspeed | env control steps/s |")
    print("|---|---|---|---|---|")
    for r in out.data["rows"]:
        def f(v, k=",.0f"):
            return ("" if v is None else format(v, k))
        print(f"| {r['nworlds']} | {f(r['ours_steps_per_s'])} | {f(r['testspeed_steps_per_s'])} | "
              f"{f(r['ours_vs_testspeed'], '.2f')} | {f(r['env_control_steps_per_s'])} |")
    print("machine:", json.dumps(info))


if __name__ == "__main__":
    main()

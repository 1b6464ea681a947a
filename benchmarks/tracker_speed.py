"""Physics throughput of the Robo-Saber humanoid vs mujoco_warp's bundled humanoid.

Prints a table (machine, versions, git commit, numbers):

* ``ours/backend``: physics steps/s of our 24-body, 69-actuator humanoid through
  ``robosaber.tracker.backends`` (CUDA-graph-captured substeps + kinematics), PD targets held at the
  standing pose plus noise, for each world count;
* ``ours/env``: control steps/s of the full tracking environment (observation, reward, resets) on
  synthetic swing motions, zero actions;
* ``testspeed``: ``mujoco_warp.testspeed`` (its own loop, random controls) on the bundled
  ``test_data/humanoid/humanoid.xml`` and on our humanoid's MJCF, same GPU, same world counts.

GPU (after staging wheels per /work/shared/tools/gpu/README.md)::

    GIT_COMMIT=$(git rev-parse --short HEAD) python benchmarks/tracker_speed.py --device cuda \\
        --nworlds 1024,4096,8192,16384,32768

CPU (C MuJoCo backend only)::

    python benchmarks/tracker_speed.py --device cpu --nworlds 2,8
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from robosaber.tracker.backends import make_backend  # noqa: E402
from robosaber.tracker.body import BodyParams, SimConfig, build_model, humanoid_xml  # noqa: E402
from _common import git_commit  # noqa: E402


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


def machine() -> dict:
    import mujoco

    info = {"host": platform.node(), "python": platform.python_version(), "torch": torch.__version__,
            "mujoco": mujoco.__version__, "commit": git_commit('robosaber/tracker')}
    try:
        import mujoco_warp
        import warp

        info["warp"], info["mujoco_warp"] = warp.__version__, getattr(mujoco_warp, "__version__", "?")
    except ImportError:
        pass
    if torch.cuda.is_available():
        info["gpu"] = torch.cuda.get_device_name(0)
        try:
            info["driver"] = subprocess.run(["nvidia-smi", "--query-gpu=driver_version", "--format=csv,noheader"],
                                            capture_output=True, text=True).stdout.strip()
        except OSError:
            pass
        info["cuda"] = torch.version.cuda
    else:
        info["cpu"] = platform.processor() or platform.machine()
        info["cores"] = os.cpu_count()
    return info


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--device", default="cuda" if torch.cuda.is_available() else "cpu")
    ap.add_argument("--nworlds", default="1024,4096,8192,16384,32768")
    ap.add_argument("--steps", type=int, default=100, help="control steps per timing (8 physics steps each)")
    ap.add_argument("--env-nworld", type=int, default=8192)
    ap.add_argument("--testspeed-nstep", type=int, default=500)
    ap.add_argument("--no-testspeed", action="store_true")
    ap.add_argument("--nconmax", type=int, default=32)
    ap.add_argument("--njmax", type=int, default=160)
    ap.add_argument("--json", default="", help="also write all rows to this file")
    a = ap.parse_args()
    rows = []
    info = machine()
    print("machine:", json.dumps(info))
    for n in [int(x) for x in a.nworlds.split(",")]:
        rows.append(bench_backend(n, a.device, a.steps, a.nconmax, a.njmax))
        print(json.dumps(rows[-1]), flush=True)
    rows.append(bench_env(min(a.env_nworld, max(int(x) for x in a.nworlds.split(","))), a.device, a.steps // 2))
    print(json.dumps(rows[-1]), flush=True)
    if a.device != "cpu" and not a.no_testspeed:
        import mujoco_warp

        bundled = str(Path(mujoco_warp.__file__).parent / "test_data" / "humanoid" / "humanoid.xml")
        ours = Path(tempfile.mkdtemp()) / "robosaber_humanoid.xml"
        ours.write_text(humanoid_xml())
        for n in [int(x) for x in a.nworlds.split(",")]:
            # the bundled humanoid under random controls overflows its line search in a few worlds;
            # testspeed aborts on that by default (stack-notes.md), so let it continue
            rows.append(run_testspeed(bundled, n, a.testspeed_nstep,
                                      ["--nconmax=24", "--njmax=64", "--overflow_behavior=continue"]))
            print(json.dumps(rows[-1]), flush=True)
            rows.append(run_testspeed(str(ours), n, a.testspeed_nstep, [f"--nconmax={a.nconmax}", f"--njmax={a.njmax}",
                                                                        "--overflow_behavior=continue"]))
            print(json.dumps(rows[-1]), flush=True)
    print(f"\n{'case':<32} {'worlds':>7} {'physics steps/s':>16} {'control steps/s':>16}")
    for r in rows:
        ps = r.get("physics_steps_per_s")
        cs = r.get("control_steps_per_s")
        ps_s = "" if ps is None else f"{ps:,.0f}"
        cs_s = "" if cs is None else f"{cs:,.0f}"
        print(f"{r['case']:<32} {r['nworld']:>7} {ps_s:>16} {cs_s:>16}" + ("  ERROR" if "error" in r else ""))
    print("machine:", json.dumps(info))
    if a.json:
        Path(a.json).write_text(json.dumps({"machine": info, "rows": rows}, indent=1, default=str))


if __name__ == "__main__":
    main()

"""C MuJoCo and MuJoCo Warp (on CPU) give the same trajectories over a short rollout.

Tolerance: 1e-4 m / 1e-4 in rotation-matrix entries after 10 control steps (80 physics steps);
measured 6e-7 m (mujoco_warp computes in float32). One shared test: the first mujoco_warp step on
CPU compiles for ~45 s with a cold kernel cache (about 1 s warm)."""

import numpy as np
import pytest
import torch

from robosaber.tracker.backends import MuJoCoBackend, make_backend
from robosaber.tracker.body import BodyParams, SimConfig, build_model


def test_backends_agree_with_hand_mass_variants():
    pytest.importorskip("mujoco_warp")
    sim = SimConfig()
    models = [build_model(BodyParams(hand_mass_scale=s), sim) for s in (1.0, 20.0)]
    cb = MuJoCoBackend(models, sim.substeps)
    wb = make_backend(models, sim.substeps, backend="mujoco_warp", device="cpu")
    base = cb.state()["qpos"][:, 7:].clone()
    for k in range(10):
        ctrl = base + 0.3 * np.sin(0.5 * k)
        cb.step(ctrl)
        wb.step(ctrl)
    a, b = cb.state(), wb.state()
    for key in ("qpos", "site_pos", "xpos", "site_mat"):
        assert torch.allclose(a[key].double(), b[key].double().cpu(), atol=1e-4), key
    # the heavy-handed world moved differently: batching per-world masses is effective
    assert (a["site_pos"][0] - a["site_pos"][1]).abs().max() > 1e-3
    # resets write the state back on both
    w = torch.tensor([1])
    q0 = torch.as_tensor(models[1].qpos0)[None]
    cb.set_state(w, q0, torch.zeros(1, 75))
    wb.set_state(w, q0, torch.zeros(1, 75))
    assert torch.allclose(cb.state()["site_pos"][1].double(), wb.state()["site_pos"][1].double(), atol=1e-5)

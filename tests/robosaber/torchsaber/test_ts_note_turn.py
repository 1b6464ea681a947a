"""The game's note rotation recurrence (note_turn) and its use by the kernels."""

from __future__ import annotations

import importlib
import math

import torch

from robosaber.torchsaber import TorchSaberConfig, prepare_objects, simulate
from robosaber.torchsaber import kernels as K
from robosaber.torchsaber import note_turn as NT


def test_look_rotation_points_forward_and_keeps_up_in_plane():
    g = torch.Generator().manual_seed(0)
    fwd = torch.randn(50, 3, generator=g, dtype=torch.float64)
    up = torch.randn(50, 3, generator=g, dtype=torch.float64)
    q = NT._look_rotation(fwd, up)
    assert torch.allclose(q.norm(dim=-1), torch.ones(50, dtype=torch.float64))
    z = NT._rotate(q, torch.tensor([0.0, 0.0, 1.0], dtype=torch.float64).expand(50, 3))
    y = NT._rotate(q, torch.tensor([0.0, 1.0, 0.0], dtype=torch.float64).expand(50, 3))
    assert torch.allclose(z, fwd / fwd.norm(dim=-1, keepdim=True), atol=1e-9)
    # the new up lies in the plane of forward and the hint, on the hint's side
    n = torch.linalg.cross(fwd, up, dim=-1)
    assert torch.allclose((y * n).sum(-1), torch.zeros(50, dtype=torch.float64), atol=1e-9)
    assert ((y * up).sum(-1) > 0).all()


def test_euler_matches_unity_order():
    # Unity Euler(x, y, z) rotates about z first, then x, then y
    x, y, z = (torch.tensor([v], dtype=torch.float64) for v in (30.0, 40.0, 50.0))
    q = NT._euler(x, y, z)
    v = torch.tensor([[1.0, 0.0, 0.0]], dtype=torch.float64)
    step = NT._rotate(NT._axis_angle(y, 1), NT._rotate(NT._axis_angle(x, 0), NT._rotate(NT._axis_angle(z, 2), v)))
    assert torch.allclose(NT._rotate(q, v), step)


def test_down_note_ahead_of_a_still_head_is_cut_downward(helpers):
    """A centre-lane down note straight ahead: at the hit time its good-cut direction is close to -z
    (the random tilt's residual is a few degrees at most) and its forward axis points away from the head."""
    cfg = TorchSaberConfig.game(player_height=1.8)
    diff = helpers.make_difficulty([2.0], [1], [1], [0], [1], njs=16.0, bpm=120.0)
    objs = prepare_objects(diff, cfg)
    F = 200
    times = (torch.arange(F, dtype=torch.float32) / 90.0 + 0.5 - objs.t_ref)[None]
    head = torch.tensor([0.0, 0.0, 1.7]).expand(1, F, 3)
    rot, k0, n = NT.note_rotations(head, times, objs.note_f, torch.tensor(objs.note_time), cfg)
    assert int(n[0, 0]) > 10
    fwd, lat, cut = NT.note_axes(rot[0, 0, int(n[0, 0]) - 1])
    assert fwd[0] > 0.9  # from the head toward the note (+x forward)
    angle = math.degrees(math.acos(float(-cut[2]) / float(cut.norm())))
    assert angle < 8.0


def test_turned_kernel_matches_reference(helpers):
    cfg = TorchSaberConfig.game(player_height=1.7)
    diff = helpers.random_difficulty(5, n_notes=40, n_bombs=6, n_walls=2, t_max=6.0)
    objs = prepare_objects(diff, cfg)
    pos, quat = helpers.random_motion(5, B=3, F=420)
    t0 = torch.tensor([-1.0, -0.5, 0.0], dtype=torch.float64)
    _, _, n = NT.note_rotations(pos[:, :, 0], (t0.view(3, 1) + torch.arange(420) / 60 - objs.t_ref).float(), objs.note_f, torch.tensor(objs.note_time), cfg)
    assert (n > 0).sum() > 30, "most notes' approaches are inside the frames"
    a = simulate(pos, quat, t0, objs, cfg, backend="warp")
    b = simulate(pos, quat, t0, objs, cfg, backend="reference")
    assert torch.equal(a.codes, b.codes)
    assert ((a.codes & (K.BIT_BIG0 | K.BIT_BIG1)) != 0).sum() > 10
    assert torch.equal(a.outcome, b.outcome)
    torch.testing.assert_close(a.swing, b.swing)
    off = simulate(pos, quat, t0, objs, cfg.with_(note_turn=False))
    assert not torch.equal(a.codes, off.codes), "the turned axes change contacts"


def test_warp_recurrence_matches_torch(helpers):
    cfg = TorchSaberConfig.game(player_height=1.75)
    diff = helpers.random_difficulty(7, n_notes=30, t_max=5.0)
    objs = prepare_objects(diff, cfg)
    pos, _ = helpers.random_motion(7, B=2, F=400)
    times = (torch.tensor([-1.0, -0.6]).view(2, 1) + torch.arange(400) / 72.0 - objs.t_ref).float()
    nabs = torch.tensor(objs.note_time)
    rw, k0w, nw = NT.note_rotations(pos[:, :, 0], times, objs.note_f, nabs, cfg, impl="warp")
    rt, k0t, nt = NT.note_rotations(pos[:, :, 0], times, objs.note_f, nabs, cfg, impl="torch")
    assert torch.equal(nw, nt) and torch.equal(k0w, k0t) and int(nw.max()) > 20
    used = torch.arange(rw.shape[2]).view(1, 1, -1) < nw[..., None]
    # q and -q are the same rotation
    err = torch.minimum((rw - rt).abs().amax(-1), (rw + rt).abs().amax(-1))
    assert float(err[used].max()) < 1e-3


def test_without_warps_cpu_compiler_the_torch_reference_runs_with_one_warning(helpers, monkeypatch):
    """A CUDA-only Warp install has no CPU compiler: CPU tensors then take the reference tests and
    the torch note turn, with the kernels' results and a warning, instead of failing mid-run."""
    import pytest

    from robosaber.torchsaber import warp_setup

    cfg = TorchSaberConfig.game(player_height=1.7)
    diff = helpers.random_difficulty(7, n_notes=30, n_bombs=4, n_walls=2, t_max=6.0)
    objs = prepare_objects(diff, cfg)
    pos, quat = helpers.random_motion(7, B=2, F=400)
    t0 = torch.tensor([-1.0, 0.0], dtype=torch.float64)
    a = simulate(pos, quat, t0, objs, cfg)

    def no_kernels(*args, **kwargs):
        raise AssertionError("a Warp kernel was launched without a CPU compiler")

    warp_setup.cpu_compiler_available.cache_clear()
    monkeypatch.setattr(warp_setup.init_warp(), "is_cpu_available", lambda: False)
    for name in ("launch_object_hits", "launch_wall_tests", "launch_smoothed_speed", "launch_note_turn"):
        monkeypatch.setattr(K, name, no_kernels)
    try:
        with pytest.warns(RuntimeWarning, match="no CPU compiler"):
            b = simulate(pos, quat, t0, objs, cfg)
    finally:
        warp_setup.cpu_compiler_available.cache_clear()
    assert torch.equal(a.codes, b.codes)
    assert torch.equal(a.outcome, b.outcome)
    torch.testing.assert_close(a.swing, b.swing)


def test_note_axes_match_rotating_the_unit_vectors():
    q = torch.randn(40, 3, 4, generator=torch.Generator().manual_seed(3))
    q = q / q.norm(dim=-1, keepdim=True)
    e = torch.eye(3)

    def ts(v):  # Unity -> TorchSaber (z, -x, y)
        return torch.stack([v[..., 2], -v[..., 0], v[..., 1]], -1)

    fwd, lat, cut = NT.note_axes(q)
    torch.testing.assert_close(fwd, ts(NT._rotate(q, e[2].expand(40, 3, 3))), atol=1e-6, rtol=0)
    torch.testing.assert_close(lat, ts(NT._rotate(q, e[0].expand(40, 3, 3))), atol=1e-6, rtol=0)
    torch.testing.assert_close(cut, -ts(NT._rotate(q, e[1].expand(40, 3, 3))), atol=1e-6, rtol=0)


def test_a_window_with_its_approach_turns_notes_as_the_whole_motion(helpers):
    """A window of a motion, given the head of the frames before it (``approach_head``), turns every
    note hit inside it as the whole motion does; without them, notes whose jump began earlier fall
    back to the plain turn."""
    from robosaber.torchsaber import placement as P
    S = importlib.import_module("robosaber.torchsaber.simulate")  # the package exports the function under this name

    cfg = TorchSaberConfig.game(player_height=1.7)
    diff = helpers.random_difficulty(11, n_notes=40, t_max=6.0)
    objs = prepare_objects(diff, cfg)
    pos, quat = helpers.random_motion(11, B=2, F=420)
    t0 = torch.tensor([-1.0, -0.5], dtype=torch.float64)
    whole = S._note_turn(S._frames(pos, quat, t0, None, objs, cfg), objs, cfg)
    f0, width = 200, 40
    win = S._frames(pos[:, f0:f0 + width], quat[:, f0:f0 + width], t0 + f0 / cfg.fps, None, objs, cfg)
    with_approach = S._note_turn(win, objs, cfg, approach_head=pos[:, :f0, 0])
    alone = S._note_turn(win, objs, cfg)
    k = torch.arange(width).view(1, 1, width).expand(2, objs.n_notes, width)
    a, b = P.turned_axes(whole, k + f0), P.turned_axes(with_approach, k)
    hit = torch.searchsorted(win.times.double().contiguous(), objs.note_f[:, K.F_TIME].double().view(1, -1).expand(2, -1).contiguous())
    inside = (whole[2] > 0) & (whole[1] < f0) & (hit > 0) & (hit < width - 1)  # jump began before the window, hit inside
    assert int(inside.sum()) >= 3
    for x, y in zip(a[:3], b[:3]):
        torch.testing.assert_close(x[inside], y[inside], atol=1e-5, rtol=0)
    assert bool(b[3][inside].all()) and not bool(alone[2][inside].any())
    out = simulate(pos[:, f0:f0 + width], quat[:, f0:f0 + width], t0 + f0 / cfg.fps, objs, cfg, approach_head=pos[:, :f0, 0])
    assert out.outcome.shape == (2, objs.n_notes)

"""The placement and look-at rules: the kernels' wp.funcs against the torch definitions
(robosaber.torchsaber.placement) on the same random inputs; the typed kernel parameters."""

from __future__ import annotations

import dataclasses
import math

import pytest
import torch

from robosaber.torchsaber import kernels as K
from robosaber.torchsaber import placement as P
from robosaber.torchsaber.config import RULE_SETS, rule_set
from robosaber.torchsaber.params import HitParams, WallParams

wp = K.wp


@wp.kernel
def _placement_probe(
    obj_f: wp.array2d(dtype=wp.float32),
    dt: wp.array(dtype=wp.float32),
    head: wp.array2d(dtype=wp.float32),
    head_x: wp.array(dtype=wp.float32),
    turn_ax: wp.array4d(dtype=wp.float32),
    turn_k0: wp.array2d(dtype=wp.int32),
    turn_n: wp.array2d(dtype=wp.int32),
    k: wp.array(dtype=wp.int32),
    p: K.HitParamsWp,
    centre: wp.array2d(dtype=wp.float32),
    axes: wp.array3d(dtype=wp.float32),
):
    # note i of trajectory 0 on frame k[i]
    i = wp.tid()
    c = K.object_centre(obj_f, i, dt[i], p.x_offset, head_x[i])
    h = wp.vec3(head[i, 0], head[i, 1], head[i, 2])
    ax = K.note_axes(obj_f, i, dt[i], h, head_x[i], p, turn_ax, turn_k0, turn_n, 0, k[i])
    for a in range(3):
        centre[i, a] = c[a]
        axes[i, 0, a] = ax.fwd[a]
        axes[i, 1, a] = ax.lat[a]
        axes[i, 2, a] = ax.up[a]


def _inputs(n: int, seed: int):
    g = torch.Generator().manual_seed(seed)

    def u(lo, hi, *shape):
        return lo + (hi - lo) * torch.rand(*(shape or (n,)), generator=g)

    obj_f = torch.zeros(n, K.N_OBJ_F)
    jump = torch.rand(n, generator=g) < 0.7
    obj_f[:, K.F_NJS] = u(8.0, 22.0)
    obj_f[:, K.F_Y] = u(-0.9, 0.9)
    obj_f[:, K.F_Z] = u(0.5, 1.9)
    obj_f[:, K.F_G] = torch.where(jump, u(0.0, 20.0), 0.0)
    obj_f[:, K.F_RT] = torch.where(jump, u(0.3, 1.0), 0.0)
    rot = u(-math.pi, math.pi)
    obj_f[:, K.F_COS], obj_f[:, K.F_SIN] = torch.cos(rot), torch.sin(rot)
    dt = u(-0.6, 2.0)
    dt[:8] = torch.tensor([0.0, -0.0, -1e-4, 1e-4, -0.6, 0.5, 0.25, 2.0])  # edges: the hit, frozen turn
    head = torch.stack([u(-0.4, 0.4), u(-0.4, 0.4), u(1.2, 1.9)], -1)
    head_x = torch.where(torch.rand(n, generator=g) < 0.5, head[:, 0], 0.0)
    S = 5
    turn_ax = torch.randn(1, n, S, 9, generator=g)
    turn_k0 = torch.randint(0, 20, (1, n), generator=g, dtype=torch.int32)
    turn_n = torch.where(torch.rand(1, n, generator=g) < 0.5, torch.randint(1, S + 1, (1, n), generator=g), 0).to(torch.int32)
    k = torch.randint(0, 30, (n,), generator=g, dtype=torch.int32)
    return obj_f.contiguous(), dt, head.contiguous(), head_x, (turn_ax, turn_k0, turn_n), k


def _warp(obj_f, dt, head, head_x, turn, k, params):
    n = obj_f.shape[0]
    centre = torch.zeros(n, 3)
    axes = torch.zeros(n, 3, 3)
    wp.launch(
        _placement_probe,
        dim=n,
        inputs=[wp.from_torch(obj_f), wp.from_torch(dt), wp.from_torch(head), wp.from_torch(head_x),
                wp.from_torch(turn[0]), wp.from_torch(turn[1]), wp.from_torch(turn[2]), wp.from_torch(k),
                K.to_struct(params, K.HitParamsWp)],
        outputs=[wp.from_torch(centre), wp.from_torch(axes)],
        device="cpu",
    )
    return centre, axes


@pytest.mark.parametrize("look_at_head", [False, True])
@pytest.mark.parametrize("with_turn", [False, True])
def test_wp_funcs_match_torch_placement(look_at_head, with_turn):
    n = 4000
    obj_f, dt, head, head_x, turn, k = _inputs(n, seed=int(look_at_head) + 2 * int(with_turn))
    if not with_turn:
        turn = K.no_turn(1, n, torch.device("cpu"))
    params = HitParams.from_config(rule_set("game", look_at_head=look_at_head, x_offset=0.9))
    centre_w, axes_w = _warp(obj_f, dt, head, head_x, turn, k, params)

    place = P.NotePlacement.of(obj_f, n)
    centre_t = P.note_centre(place, dt, params.x_offset, head_x)
    # the centre is the same float32 operations in the same order: equal to the bit
    assert torch.equal(centre_w, centre_t)
    axes_t = P.note_axes(place, dt, head, params.x_offset, head_x, look_at_head, turn, k.view(1, n))
    axes_t = torch.stack([a.expand(1, n, 3)[0] for a in axes_t], 1)  # (n, 3 axes, 3)
    if with_turn and look_at_head:
        used = turn[2][0] > 0
        assert used.any() and (~used).any()
        # the recurrence axes are copied, not computed
        assert torch.equal(axes_w[used], axes_t[used])
    # normalised axes: the same rule, float rounding apart (torch norms vs wp.normalize)
    torch.testing.assert_close(axes_w, axes_t, rtol=0, atol=2e-6)
    if look_at_head:
        # turned toward the head: forward leaves the cut-direction frame's +x
        assert (axes_t[:, 0, 1].abs() > 1e-3).any()
        # frozen from the hit time on: a note past its hit is turned as at dt = 0
        late = (dt < 0) & (turn[2][0] == 0)
        at_hit = P.note_axes(place, torch.zeros_like(dt), head, params.x_offset, head_x, True)[0]
        torch.testing.assert_close(axes_t[late, 0], at_hit[late], rtol=0, atol=0)


def test_head_weight_rule():
    dt = torch.tensor([1.0, 0.5, 0.25, 0.0, -0.2, 0.3])
    rt = torch.tensor([0.5, 0.5, 0.5, 0.5, 0.5, 0.0])
    # weight 3t - 2t^2 of the jump fraction t = 0.5 - dt / (2 RT); 1 from the hit on and without a jump
    expect = torch.tensor([0.0, 0.0, 0.625, 1.0, 1.0, 1.0])
    torch.testing.assert_close(P.head_weight(dt, rt), expect)


@pytest.mark.parametrize("name", list(RULE_SETS))
def test_typed_params_mirror_the_structs(name):
    cfg = rule_set(name)
    for params, struct in ((HitParams.from_config(cfg), K.HitParamsWp), (WallParams.from_config(cfg), K.WallParamsWp)):
        names = [f.name for f in dataclasses.fields(params)]
        assert set(names) == set(struct.vars)
        s = K.to_struct(params, struct)
        for f in names:
            assert getattr(s, f) == getattr(params, f)
    w = WallParams.from_config(cfg)
    assert w.far_offset == (cfg.x_offset if name == "game" else 2.0 * cfg.x_offset)
    h = HitParams.from_config(cfg)
    assert (h.collide_lo, h.collide_hi) == (max(cfg.collide_dt[0], cfg.appear_dt[0]), min(cfg.collide_dt[1], cfg.appear_dt[1]))
    assert h.small_box_good == (name == "game")

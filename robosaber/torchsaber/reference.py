"""Plain torch reference of the Warp kernels (same inputs, outputs and rules, no Warp).

It evaluates every (trajectory, object, window frame, saber, keypoint) at once by broadcasting, so
it is memory-hungry: meant for tests (``kernel == reference`` on random inputs) and for the speed
comparison in ``benchmarks/torchsaber_speed.py``. Select it with ``simulate(..., backend="reference")``.
Its steps mirror the kernels' ``wp.func``s: note centres and axes from
:mod:`robosaber.torchsaber.placement`, then per saber the contacts (:func:`_rect_touch` /
:func:`_segment_touch`) and what they mean (:func:`_cut_bits`). Positions in the TorchSaber frame
(+x forward, +y left, +z up), metres, seconds.
"""

from __future__ import annotations

import torch

from robosaber.torchsaber import kernels as K
from robosaber.torchsaber.params import HitParams, WallParams
from robosaber.torchsaber.placement import NotePlacement, head_weight, note_axes, note_centre

__all__ = ["head_weight", "object_hits", "smoothed_speed", "wall_tests"]


def _blade(q: torch.Tensor) -> torch.Tensor:
    x, y, z, w = q.unbind(-1)
    s = 2.0 / (x * x + y * y + z * z + w * w)
    return torch.stack([1.0 - s * (y * y + z * z), s * (x * y + z * w), s * (x * z - y * w)], -1)


def _slab(p0: torch.Tensor, p1: torch.Tensor, h: torch.Tensor) -> torch.Tensor:
    """Closed box [-h, h] against segments p0->p1 (last dim 3), boolean."""
    d = p1 - p0
    flat = d.abs() < 1e-12
    safe = torch.where(flat, torch.ones_like(d), d)
    ta = (-h - p0) / safe
    tb = (h - p0) / safe
    lo = torch.minimum(ta, tb)
    hi = torch.maximum(ta, tb)
    inside_flat = (p0 >= -h) & (p0 <= h)
    lo = torch.where(flat, torch.where(inside_flat, -torch.inf, torch.inf), lo)
    hi = torch.where(flat, torch.where(inside_flat, torch.inf, -torch.inf), hi)
    t_in = torch.clamp(lo.amax(-1), min=0.0)
    t_out = torch.clamp(hi.amin(-1), max=1.0)
    return t_in <= t_out


def _sphere(p0: torch.Tensor, p1: torch.Tensor, r: torch.Tensor) -> torch.Tensor:
    d = p1 - p0
    dd = (d * d).sum(-1)
    t = torch.where(dd > 1e-20, (-(p0 * d).sum(-1) / dd.clamp_min(1e-20)).clamp(0.0, 1.0), torch.zeros_like(dd))
    q = p0 + t[..., None] * d
    return (q * q).sum(-1) <= r * r


def _sat_axes(e1: torch.Tensor, e2: torch.Tensor) -> list[torch.Tensor]:
    """The 10 candidate separating axes of a rectangle (edges e1, e2) and an axis-aligned box."""
    nr = torch.linalg.cross(e1, e2, dim=-1)
    ones = torch.ones_like(e1[..., 0])
    zeros = torch.zeros_like(ones)
    axes = [torch.stack([ones, zeros, zeros], -1), torch.stack([zeros, ones, zeros], -1), torch.stack([zeros, zeros, ones], -1), nr]
    for v in (e1, e2):
        axes += [
            torch.stack([zeros, -v[..., 2], v[..., 1]], -1),
            torch.stack([v[..., 2], zeros, -v[..., 0]], -1),
            torch.stack([-v[..., 1], v[..., 0], zeros], -1),
        ]
    return axes


def _rect_box(q0: torch.Tensor, e1: torch.Tensor, e2: torch.Tensor, h: torch.Tensor) -> torch.Tensor:
    """Rectangles q0 + s e1 + t e2 against boxes [-h, h] by separating axes, boolean."""
    hit = torch.ones(q0.shape[:-1], dtype=torch.bool, device=q0.device)
    for ax in _sat_axes(e1, e2):
        usable = (ax * ax).sum(-1) >= 1e-12
        p0 = (q0 * ax).sum(-1)
        p1 = p0 + (e1 * ax).sum(-1)
        p2 = p1 + (e2 * ax).sum(-1)
        p3 = p0 + (e2 * ax).sum(-1)
        lo = torch.minimum(torch.minimum(p0, p1), torch.minimum(p2, p3))
        hi = torch.maximum(torch.maximum(p0, p1), torch.maximum(p2, p3))
        r = (h * ax.abs()).sum(-1)
        hit = hit & ~(usable & ((lo > r) | (hi < -r)))
    return hit


def _rect_sphere(q0: torch.Tensor, e1: torch.Tensor, e2: torch.Tensor, r: torch.Tensor) -> torch.Tensor:
    l1 = (e1 * e1).sum(-1)
    l2 = (e2 * e2).sum(-1)
    s = torch.where(l1 > 1e-20, (-(q0 * e1).sum(-1) / l1.clamp_min(1e-20)).clamp(0.0, 1.0), torch.zeros_like(l1))
    t = torch.where(l2 > 1e-20, (-(q0 * e2).sum(-1) / l2.clamp_min(1e-20)).clamp(0.0, 1.0), torch.zeros_like(l2))
    q = q0 + s[..., None] * e1 + t[..., None] * e2
    return (q * q).sum(-1) <= r * r


def _columns(obj_f: torch.Tensor, first: int, last: int, N: int) -> torch.Tensor:
    """Object columns ``first..last`` as ``(1, N, 1, 1, last - first + 1)`` (per keypoint)."""
    return obj_f[:, first:last + 1].view(1, N, 1, 1, last - first + 1)


def _local(p: torch.Tensor, axes: tuple[torch.Tensor, torch.Tensor, torch.Tensor]) -> torch.Tensor:
    """Coordinates (forward, lateral, vertical) of points ``p`` (B, N, W, ..., 3) in the note frames
    ``axes`` (each (B, N, W, 3))."""
    extra = (1,) * (p.dim() - axes[0].dim())
    xb, lb, ub = (a.reshape(*a.shape[:-1], *extra, 3) for a in axes)
    return torch.stack([(p * xb).sum(-1), (p * lb).sum(-1), (p * ub).sum(-1)], -1)


def _rect_touch(h0, h1, u0, u1, c0, c1, axes, obj_f, is_note, params: HitParams) -> tuple[torch.Tensor, torch.Tensor]:
    """(big, small) contacts of the game's swept rectangle (:func:`robosaber.torchsaber.kernels.
    rect_touch`); inputs (B, N, W, 3), results (B, N, W) bool."""
    N = obj_f.shape[0]
    L = params.saber_length
    top = h1 + L * u1
    mid0 = h0 + 0.5 * L * u0
    up = torch.linalg.cross(h1 - mid0, top - mid0, dim=-1)
    valid = up.norm(dim=-1) > 1e-5
    left = torch.linalg.cross(u1, up / up.norm(dim=-1, keepdim=True).clamp_min(1e-30), dim=-1)
    a = (left * (mid0 - top)).sum(-1).abs()
    q0, e1, e2 = _local(h1 - c1, axes), _local(top - h1, axes), _local(-a[..., None] * left, axes)
    shift = torch.tensor([params.good_shift, 0.0, 0.0], device=h0.device)
    hg = _columns(obj_f, K.F_GX, K.F_GZ, N)[..., 0, :]
    hb = _columns(obj_f, K.F_BX, K.F_BZ, N)[..., 0, :]
    radius = obj_f[:, K.F_RADIUS].view(1, N, 1)
    big = _rect_box(q0 + shift, e1, e2, hg) & is_note & valid
    small = torch.where(radius > 0, _rect_sphere(q0, e1, e2, radius), _rect_box(q0, e1, e2, hb)) & valid
    return big, small


def _segment_touch(h0, h1, u0, u1, c0, c1, axes, obj_f, is_note, params: HitParams) -> tuple[torch.Tensor, torch.Tensor]:
    """(big, small) contacts of the blade keypoints' segments relative to the object
    (:func:`robosaber.torchsaber.kernels.segment_touch`); inputs (B, N, W, 3), results (B, N, W) bool."""
    N = obj_f.shape[0]
    n = params.n_keypoints
    frac = params.saber_length * torch.arange(n, device=h0.device, dtype=torch.float32) / (n - 1)
    p0 = _local(h0[..., None, :] + frac[:, None] * u0[..., None, :] - c0[..., None, :], axes)  # (B, N, W, nk, 3)
    p1 = _local(h1[..., None, :] + frac[:, None] * u1[..., None, :] - c1[..., None, :], axes)
    shift = torch.tensor([params.good_shift, 0.0, 0.0], device=h0.device)
    hg = _columns(obj_f, K.F_GX, K.F_GZ, N)
    hb = _columns(obj_f, K.F_BX, K.F_BZ, N)
    radius = obj_f[:, K.F_RADIUS].view(1, N, 1)
    big = _slab(p0 + shift, p1 + shift, hg).any(-1) & is_note
    small = torch.where(radius > 0, _sphere(p0, p1, radius[..., None]).any(-1), _slab(p0, p1, hb).any(-1))
    return big, small


def _cut_bits(s: int, big, small, v, blade_speed, axes, obj_i, params: HitParams) -> torch.Tensor:
    """Result bits (B, N, W) of saber ``s`` from its contacts, cut velocity ``v`` (B, N, W, 3) m/s
    and blade speed (B, N, W) m/s (:func:`robosaber.torchsaber.kernels.cut_bits`; bombs: a small
    contact is a hit)."""
    N = obj_i.shape[0]
    xb, lb, ub = axes
    is_bomb = obj_i[:, K.I_KIND].view(1, N, 1) == K.KIND_BOMB
    colour = obj_i[:, K.I_COLOUR].view(1, N, 1)
    anydir = obj_i[:, K.I_ANYDIR].view(1, N, 1) != 0
    va = (v * ub).sum(-1)
    vb = (v * lb).sum(-1)
    inplane = torch.sqrt(va * va + vb * vb)
    dir_ok = anydir | (va > params.cos_tol * inplane)
    if params.stab_ratio > 0:
        vf = (v * xb).sum(-1).abs()
        dir_ok = dir_ok & ~((vf > params.stab_ratio * va.abs()) & (vf > params.stab_ratio * vb.abs()))
    speed_ok = blade_speed > params.min_speed
    all_ok = dir_ok & speed_ok & (colour == s)
    good = ((big | small) if params.small_box_good else big) & all_ok
    bad = small & ~all_ok
    touched = (big | small) & ~is_bomb
    bits = torch.where(small & is_bomb, (K.BIT_BAD0 | K.BIT_SMALL0) << s, 0)
    bits = bits | torch.where(touched & big, K.BIT_BIG0 << s, 0) | torch.where(touched & small, K.BIT_SMALL0 << s, 0)
    bits = bits | torch.where(touched & good, K.BIT_GOOD0 << s, 0) | torch.where(touched & bad, K.BIT_BAD0 << s, 0)
    bits = bits | torch.where(touched & dir_ok, K.BIT_DIROK0 << s, 0) | torch.where(touched & speed_ok, K.BIT_SPEEDOK0 << s, 0)
    return bits


def object_hits(
    pos: torch.Tensor,
    quat: torch.Tensor,
    vel: torch.Tensor,
    speed: torch.Tensor,
    times: torch.Tensor,
    obj_f: torch.Tensor,
    obj_i: torch.Tensor,
    dead: torch.Tensor,
    kstart: torch.Tensor,
    width: int,
    params: HitParams,
    turn: tuple[torch.Tensor, torch.Tensor, torch.Tensor] | None = None,
) -> torch.Tensor:
    """Reference of :func:`robosaber.torchsaber.kernels.launch_object_hits`: every (trajectory,
    object, window frame) at once, shapes (B, N, W)."""
    B, F = pos.shape[:2]
    N = obj_f.shape[0]
    dev = pos.device
    codes = torch.zeros((B, N, width), dtype=torch.int32, device=dev)
    if B == 0 or N == 0 or width == 0:
        return codes
    k = kstart.long()[..., None] + torch.arange(width, device=dev)  # (B, N, W)
    in_range = (k >= 1) & (k < F)
    kc = k.clamp(1, F - 1)
    bidx = torch.arange(B, device=dev).view(B, 1, 1)
    t_obj = obj_f[:, K.F_TIME].view(1, N, 1)
    dt = t_obj - times[bidx, kc]
    appear = (dt > params.appear_lo) & (dt < params.appear_hi) & in_range
    test = appear & (dead.view(B, N, 1) == 0) & (dt >= params.collide_lo) & (dt <= params.collide_hi)

    P1, P0 = pos[bidx, kc], pos[bidx, kc - 1]  # (B, N, W, 3, 3)
    Q1, Q0 = quat[bidx, kc], quat[bidx, kc - 1]
    V = vel[bidx, kc]  # (B, N, W, 2, 3)
    SP = speed[bidx, kc]  # (B, N, W, 2)
    place = NotePlacement.of(obj_f, 1, N, 1)
    hx1 = P1[..., 0, 0] if params.follow_head else torch.zeros_like(dt)
    hx0 = P0[..., 0, 0] if params.follow_head else torch.zeros_like(dt)
    c1 = note_centre(place, dt, params.x_offset, hx1)
    c0 = note_centre(place, t_obj - times[bidx, kc - 1], params.x_offset, hx0) if params.moving_boxes else c1
    axes = note_axes(place, dt, P1[..., 0, :], params.x_offset, hx1, params.look_at_head, turn, k)

    is_note = obj_i[:, K.I_KIND].view(1, N, 1) == K.KIND_NOTE
    reach = obj_f[:, K.F_REACH].view(1, N, 1)
    touch = _rect_touch if params.rect_sweep else _segment_touch
    code = torch.where(appear, K.BIT_APPEAR, 0).to(torch.int32)
    for s in range(2):
        d = 1 + s
        h0, h1 = P0[..., d, :], P1[..., d, :]
        # the kernel's bounding-sphere test, as a mask
        near = (c1 - h1).norm(dim=-1) <= (h1 - h0).norm(dim=-1) + (c1 - c0).norm(dim=-1) + 1.5 * params.saber_length + reach
        big, small = touch(h0, h1, _blade(Q0[..., d, :]), _blade(Q1[..., d, :]), c0, c1, axes, obj_f, is_note, params)
        ok = test & near
        code = code | _cut_bits(s, big & ok, small & ok, V[..., s, :], SP[..., s], axes, obj_i, params)
    return torch.where(in_range, code, 0).to(torch.int32)


def smoothed_speed(tip: torch.Tensor, times: torch.Tensor, up: float, down: float, vmax: float) -> torch.Tensor:
    """Reference of :func:`robosaber.torchsaber.kernels.launch_smoothed_speed` (a loop over frames)."""
    B, F = tip.shape[:2]
    out = torch.zeros((B, F, 2), dtype=torch.float32, device=tip.device)
    sp = torch.zeros((B, 2), dtype=torch.float32, device=tip.device)
    for k in range(1, F):
        dt = (times[:, k] - times[:, k - 1]).view(B, 1)
        v = torch.minimum((tip[:, k] - tip[:, k - 1]).norm(dim=-1) / dt.clamp_min(1e-4), torch.tensor(vmax))
        if k == 1:
            new = v
        else:
            c = torch.where(v < sp, down, up)
            new = sp + (v - sp) * dt * c
        sp = torch.where(dt > 1e-4, new, sp)
        out[:, k] = sp
    return out


def wall_tests(
    pos: torch.Tensor, times: torch.Tensor, wall_f: torch.Tensor, kstart: torch.Tensor, width: int, params: WallParams
) -> tuple[torch.Tensor, torch.Tensor]:
    """Reference of :func:`robosaber.torchsaber.kernels.launch_wall_tests`."""
    B, F = pos.shape[:2]
    M = wall_f.shape[0]
    dev = pos.device
    k = kstart.long()[..., None] + torch.arange(width, device=dev)  # (B, M, W)
    ok = (k >= 1) & (k < F)
    kc = k.clamp(0, F - 1)
    bidx = torch.arange(B, device=dev).view(B, 1, 1)
    t = times[bidx, kc]
    dt = wall_f[:, K.W_TIME].view(1, M, 1) - t
    dur = wall_f[:, K.W_DUR].view(1, M, 1)
    rng = (dt < params.appear_hi) & (dt + dur > params.appear_lo) & ok
    head = pos[bidx, kc, 0, :]  # (B, M, W, 3)
    hx, hy, hz = head[..., 0], head[..., 1], head[..., 2]
    shift = hx if params.follow_head else torch.zeros_like(hx)
    njs = wall_f[:, K.W_NJS].view(1, M, 1)
    x0 = dt * njs + params.x_offset + shift
    x1 = (dt + dur) * njs + params.far_offset + shift
    y0, y1 = wall_f[:, K.W_YMIN].view(1, M, 1), wall_f[:, K.W_YMAX].view(1, M, 1)
    z0, z1 = wall_f[:, K.W_ZMIN].view(1, M, 1), wall_f[:, K.W_ZMAX].view(1, M, 1)
    ins = (hx > x0) & (hx < x1) & (hy > y0) & (hy < y1) & (hz > z0) & (hz < z1) & rng
    d = torch.maximum((hy - 0.5 * (y0 + y1)).abs(), (hz - 0.5 * (z0 + z1)).abs())
    d = torch.where(ins, 0.0, d)
    d = torch.where(rng, d, torch.nan)
    return d.to(torch.float32), ins.to(torch.uint8)

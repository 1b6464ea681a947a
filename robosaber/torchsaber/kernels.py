"""Warp kernels: saber-keypoint segments against note / bomb colliders, head against walls.

The same kernels run on CPU and CUDA; the device follows the input tensors (chosen by the caller's
config, never by editing code). Inputs and outputs are torch tensors shared with Warp through
``wp.from_torch`` (no copies). The rules come in as one typed struct per kernel (:class:`HitParamsWp`,
:class:`WallParamsWp`, mirrors of :mod:`robosaber.torchsaber.params`), a kernel argument, so
changing the config never recompiles. Frame ``k`` of trajectory ``b`` is at ``times[b, k]`` (s,
relative to the objects' ``t_ref``; uniform or not); collisions are tested on the segment from frame
``k - 1`` to frame ``k`` and attributed to frame ``k`` (``k >= 1``). Positions are in the TorchSaber
frame (+x forward, +y left, +z up), metres.

:func:`object_hits` is built from ``wp.func``s with one job each: where the object is
(:func:`note_centre`, the placement rule) and how it is turned (:func:`note_axes`, the look-at
rule), both twins of :mod:`robosaber.torchsaber.placement`; whether a saber touches it
(:func:`rect_touch` / :func:`segment_touch`); and what the touch means (:func:`cut_bits`).

Object layout (rows of ``obj_f`` float32, columns ``F_*``; ``obj_i`` int32 columns ``I_*``) is built by
:mod:`robosaber.torchsaber.objects`; the per-(trajectory, object, window frame) result is an int32 bit
set (``BIT_*``) that :mod:`robosaber.torchsaber.score` turns into outcomes.
"""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING

import torch

from robosaber.torchsaber.warp_setup import init_warp, warp_device

if TYPE_CHECKING:
    from robosaber.torchsaber.params import HitParams, WallParams

wp = init_warp()

# obj_f columns
F_TIME, F_Y, F_Z, F_G, F_COS, F_SIN = 0, 1, 2, 3, 4, 5
F_GX, F_GY, F_GZ, F_BX, F_BY, F_BZ, F_RADIUS, F_NJS, F_REACH = 6, 7, 8, 9, 10, 11, 12, 13, 14
F_RT = 15  # half-jump duration (s); 0 = no jump
N_OBJ_F = 16
# obj_i columns
I_KIND, I_COLOUR, I_ANYDIR = 0, 1, 2
N_OBJ_I = 3
KIND_NOTE, KIND_BOMB = 0, 1
# wall_f columns
W_TIME, W_DUR, W_YMIN, W_YMAX, W_ZMIN, W_ZMAX, W_NJS = 0, 1, 2, 3, 4, 5, 6
N_WALL_F = 7

# result bits
BIT_APPEAR = 1
BIT_GOOD0, BIT_GOOD1 = 2, 4
BIT_BAD0, BIT_BAD1 = 8, 16
BIT_DIROK0, BIT_DIROK1 = 32, 64
BIT_SPEEDOK0, BIT_SPEEDOK1 = 128, 256
BIT_BIG0, BIT_BIG1 = 512, 1024
BIT_SMALL0, BIT_SMALL1 = 2048, 4096

#: How far (fraction) the eye a note turns toward is pulled from the head's height to the note's
#: (game ``NoteJump``); :mod:`robosaber.torchsaber.placement` uses the same constant.
EYE_PULL = wp.constant(0.8)


@wp.func
def blade_dir(qx: float, qy: float, qz: float, qw: float) -> wp.vec3:
    """Unit blade direction R(q) @ (1, 0, 0) of a (not necessarily unit) quaternion (x, y, z, w)."""
    s = 2.0 / (qx * qx + qy * qy + qz * qz + qw * qw)
    return wp.vec3(1.0 - s * (qy * qy + qz * qz), s * (qx * qy + qz * qw), s * (qx * qz - qy * qw))


@wp.func
def head_weight(dt: float, rt: float) -> float:
    """Fraction of the head's forward offset a note carries ``dt`` s before its hit time.

    Game ``PlayerTransforms.MoveTowardsHead``: ``z = lerp(start + h*min(1, 2t), end + h, t)`` over the
    jump fraction ``t = 0.5 - dt / (2 rt)``, so the head offset ``h`` enters with weight
    ``3t - 2t^2`` before the hit (1 at ``t = 0.5``) and 1 after it.
    """
    if dt <= 0.0 or rt <= 0.0:
        return 1.0
    t = wp.max(0.5 - dt / (2.0 * rt), 0.0)
    return 3.0 * t - 2.0 * t * t


@wp.func
def seg_box(p0: wp.vec3, p1: wp.vec3, h: wp.vec3) -> int:
    """1 if the segment p0->p1 touches the closed box [-h, h] (slab method), else 0."""
    d = p1 - p0
    t_in = wp.float32(0.0)
    t_out = wp.float32(1.0)
    for a in range(3):
        s = p0[a]
        v = d[a]
        if wp.abs(v) < 1.0e-12:
            if s < -h[a] or s > h[a]:
                return 0
        else:
            ta = (-h[a] - s) / v
            tb = (h[a] - s) / v
            lo = wp.min(ta, tb)
            hi = wp.max(ta, tb)
            t_in = wp.max(t_in, lo)
            t_out = wp.min(t_out, hi)
            if t_in > t_out:
                return 0
    return 1


@wp.func
def seg_sphere(p0: wp.vec3, p1: wp.vec3, r: float) -> int:
    """1 if the segment p0->p1 comes within r of the origin, else 0."""
    d = p1 - p0
    dd = wp.dot(d, d)
    t = wp.float32(0.0)
    if dd > 1.0e-20:
        t = wp.clamp(-wp.dot(p0, d) / dd, 0.0, 1.0)
    q = p0 + t * d
    if wp.dot(q, q) <= r * r:
        return 1
    return 0


@wp.func
def sat_axis(i: int, e1: wp.vec3, e2: wp.vec3, nr: wp.vec3) -> wp.vec3:
    """Candidate separating axis i (0-9) of a rectangle (edges e1, e2, normal nr) and a box."""
    if i == 0:
        return wp.vec3(1.0, 0.0, 0.0)
    if i == 1:
        return wp.vec3(0.0, 1.0, 0.0)
    if i == 2:
        return wp.vec3(0.0, 0.0, 1.0)
    if i == 3:
        return nr
    v = e1
    if i >= 7:
        v = e2
    j = (i - 4) % 3
    if j == 0:
        return wp.vec3(0.0, -v[2], v[1])
    if j == 1:
        return wp.vec3(v[2], 0.0, -v[0])
    return wp.vec3(-v[1], v[0], 0.0)


@wp.func
def rect_box(q0: wp.vec3, e1: wp.vec3, e2: wp.vec3, h: wp.vec3) -> int:
    """1 if the rectangle q0 + s e1 + t e2 (s, t in [0, 1]) overlaps the box [-h, h] (separating axes)."""
    nr = wp.cross(e1, e2)
    for i in range(10):
        ax = sat_axis(i, e1, e2, nr)
        if wp.dot(ax, ax) < 1.0e-12:
            continue
        p0 = wp.dot(q0, ax)
        p1 = p0 + wp.dot(e1, ax)
        p2 = p1 + wp.dot(e2, ax)
        p3 = p0 + wp.dot(e2, ax)
        lo = wp.min(wp.min(p0, p1), wp.min(p2, p3))
        hi = wp.max(wp.max(p0, p1), wp.max(p2, p3))
        r = h[0] * wp.abs(ax[0]) + h[1] * wp.abs(ax[1]) + h[2] * wp.abs(ax[2])
        if lo > r or hi < -r:
            return 0
    return 1


@wp.func
def rect_sphere(q0: wp.vec3, e1: wp.vec3, e2: wp.vec3, r: float) -> int:
    """1 if the rectangle q0 + s e1 + t e2 (e1 perpendicular to e2) comes within r of the origin."""
    s = wp.float32(0.0)
    t = wp.float32(0.0)
    l1 = wp.dot(e1, e1)
    l2 = wp.dot(e2, e2)
    if l1 > 1.0e-20:
        s = wp.clamp(-wp.dot(q0, e1) / l1, 0.0, 1.0)
    if l2 > 1.0e-20:
        t = wp.clamp(-wp.dot(q0, e2) / l2, 0.0, 1.0)
    q = q0 + s * e1 + t * e2
    if wp.dot(q, q) <= r * r:
        return 1
    return 0


# ------------------------------------------------------------------------------- typed parameters
@wp.struct
class HitParamsWp:
    """Kernel mirror of :class:`robosaber.torchsaber.params.HitParams` (same fields, flags as 0/1)."""

    saber_length: float
    n_keypoints: int
    appear_lo: float
    appear_hi: float
    collide_lo: float
    collide_hi: float
    x_offset: float
    follow_head: int
    moving_boxes: int
    good_shift: float
    cos_tol: float
    stab_ratio: float
    min_speed: float
    small_box_good: int
    rect_sweep: int
    look_at_head: int


@wp.struct
class WallParamsWp:
    """Kernel mirror of :class:`robosaber.torchsaber.params.WallParams` (same fields, flags as 0/1)."""

    appear_lo: float
    appear_hi: float
    x_offset: float
    far_offset: float
    follow_head: int


def to_struct(params: HitParams | WallParams, struct):
    """The ``@wp.struct`` ``struct`` (:class:`HitParamsWp` or :class:`WallParamsWp`) holding the
    values of the dataclass ``params`` (bools as 0/1); the two must have the same field names."""
    names = [f.name for f in dataclasses.fields(params)]
    if set(names) != set(struct.vars):
        raise TypeError(f"{type(params).__name__} and its kernel mirror differ: {sorted(set(names) ^ set(struct.vars))}")
    s = struct()
    for name in names:
        v = getattr(params, name)
        setattr(s, name, int(v) if isinstance(v, bool) else v)
    return s


# ------------------------------------------------------------------ placement and look-at rules
# wp.func twins of robosaber.torchsaber.placement (see its docstring; test_ts_placement ties them)
@wp.struct
class NoteAxes:
    """A note's unit axes in the TorchSaber frame: forward (away from the player), lateral, and up
    (the good-cut motion direction)."""

    fwd: wp.vec3
    lat: wp.vec3
    up: wp.vec3


@wp.func
def note_centre(dt: float, njs: float, y: float, z_hit: float, gravity: float, rt: float, x_offset: float, head_x: float) -> wp.vec3:
    """Centre (m) of a note ``dt`` s before its hit time: ``(dt NJS + x_offset + head_x w(dt, RT),
    y, z_hit - gravity dt^2 / 2)`` (:func:`robosaber.torchsaber.placement.note_centre`)."""
    return wp.vec3(dt * njs + x_offset + head_x * head_weight(dt, rt), y, z_hit - 0.5 * gravity * dt * dt)


@wp.func
def object_centre(obj_f: wp.array2d(dtype=wp.float32), n: int, dt: float, x_offset: float, head_x: float) -> wp.vec3:
    """:func:`note_centre` of object row ``n``."""
    return note_centre(dt, obj_f[n, F_NJS], obj_f[n, F_Y], obj_f[n, F_Z], obj_f[n, F_G], obj_f[n, F_RT], x_offset, head_x)


@wp.func
def look_eye(head: wp.vec3, target: wp.vec3) -> wp.vec3:
    """The point a note at ``target`` turns toward: the head with its height pulled ``EYE_PULL``
    toward the note's (game ``NoteJump``; :func:`robosaber.torchsaber.placement.look_eye`)."""
    return wp.vec3(head[0], head[1], head[2] + EYE_PULL * (target[2] - head[2]))


@wp.func
def note_axes(
    obj_f: wp.array2d(dtype=wp.float32),
    n: int,
    dt: float,
    head: wp.vec3,
    head_x: float,
    p: HitParamsWp,
    turn_ax: wp.array4d(dtype=wp.float32),
    turn_k0: wp.array2d(dtype=wp.int32),
    turn_n: wp.array2d(dtype=wp.int32),
    b: int,
    k: int,
) -> NoteAxes:
    """Axes of object ``n`` on frame ``k`` of trajectory ``b`` (:func:`robosaber.torchsaber.
    placement.note_axes`): the cut-direction frame; with ``look_at_head`` the recurrence axes where
    they exist, else the frame turned toward the head (frozen from the hit time on)."""
    cs = obj_f[n, F_COS]
    sn = obj_f[n, F_SIN]
    cut = wp.vec3(0.0, -sn, cs)
    ax = NoteAxes()
    ax.fwd = wp.vec3(1.0, 0.0, 0.0)
    ax.lat = wp.vec3(0.0, cs, sn)
    ax.up = cut
    if p.look_at_head == 0:
        return ax
    ns = turn_n[b, n]
    if ns > 0:
        # the note's own axes on this frame from the game's rotation recurrence (note_turn)
        i = wp.clamp(k - turn_k0[b, n], 0, ns - 1)
        ax.fwd = wp.vec3(turn_ax[b, n, i, 0], turn_ax[b, n, i, 1], turn_ax[b, n, i, 2])
        ax.lat = wp.vec3(turn_ax[b, n, i, 3], turn_ax[b, n, i, 4], turn_ax[b, n, i, 5])
        ax.up = wp.vec3(turn_ax[b, n, i, 6], turn_ax[b, n, i, 7], turn_ax[b, n, i, 8])
        return ax
    # NoteJump turns notes only during the first half of the jump: from the hit time on the turn
    # is frozen, as seen from the current head with the note at its hit position (dt = 0)
    target = object_centre(obj_f, n, wp.max(dt, 0.0), p.x_offset, head_x)
    fwd = wp.normalize(target - look_eye(head, target))
    ax.fwd = fwd
    ax.up = wp.normalize(cut - wp.dot(cut, fwd) * fwd)
    ax.lat = wp.cross(ax.up, fwd)
    return ax


@wp.func
def to_local(p: wp.vec3, ax: NoteAxes) -> wp.vec3:
    """Coordinates (forward, lateral, vertical) of p in the note frame ``ax``."""
    return wp.vec3(wp.dot(p, ax.fwd), wp.dot(p, ax.lat), wp.dot(p, ax.up))


# ------------------------------------------------------------------------------ saber contacts
@wp.func
def out_of_reach(h0: wp.vec3, h1: wp.vec3, c0: wp.vec3, c1: wp.vec3, saber_length: float, reach: float) -> int:
    """1 if no part of the blade moving from hilt ``h0`` to ``h1`` can reach an object moving from
    ``c0`` to ``c1`` whose colliders fit in a sphere of radius ``reach`` (a cheap bound)."""
    if wp.length(c1 - h1) > wp.length(h1 - h0) + wp.length(c1 - c0) + 1.5 * saber_length + reach:
        return 1
    return 0


@wp.func
def rect_touch(
    h0: wp.vec3, h1: wp.vec3, u0: wp.vec3, u1: wp.vec3, c1: wp.vec3, ax: NoteAxes,
    shift: wp.vec3, hg: wp.vec3, hb: wp.vec3, radius: float, is_note: int, saber_length: float,
):
    """(big, small) contacts of the game's swept volume with the good box ``hg`` (shifted by
    ``shift``, notes only) and the small box ``hb`` or bomb sphere (``radius`` > 0).

    ``GeometryTools.ThreePointsToBox``: a flat rectangle along the current blade (hilt ``h1``,
    direction ``u1``), reaching back toward the previous blade midpoint by its distance; a blade
    that did not move (degenerate rectangle) touches nothing."""
    big = wp.int32(0)
    small = wp.int32(0)
    top = h1 + saber_length * u1
    mid0 = h0 + 0.5 * saber_length * u0
    up = wp.cross(h1 - mid0, top - mid0)
    if wp.length(up) > 1.0e-5:
        left = wp.cross(u1, wp.normalize(up))
        a = wp.abs(wp.dot(left, mid0 - top))
        q0 = to_local(h1 - c1, ax)
        e1 = to_local(top - h1, ax)
        e2 = to_local(-a * left, ax)
        if is_note != 0:
            big = rect_box(q0 + shift, e1, e2, hg)
        if radius > 0.0:
            small = rect_sphere(q0, e1, e2, radius)
        else:
            small = rect_box(q0, e1, e2, hb)
    return big, small


@wp.func
def segment_touch(
    h0: wp.vec3, h1: wp.vec3, u0: wp.vec3, u1: wp.vec3, c0: wp.vec3, c1: wp.vec3, ax: NoteAxes,
    shift: wp.vec3, hg: wp.vec3, hb: wp.vec3, radius: float, is_note: int, saber_length: float, n_keypoints: int,
):
    """(big, small) contacts as :func:`rect_touch`, from the segments each of ``n_keypoints``
    blade keypoints (hilt to tip) moves along relative to the object (centre ``c0`` then ``c1``)."""
    big = wp.int32(0)
    small = wp.int32(0)
    for i in range(n_keypoints):
        f = saber_length * float(i) / float(n_keypoints - 1)
        p0 = to_local(h0 + f * u0 - c0, ax)
        p1 = to_local(h1 + f * u1 - c1, ax)
        if is_note != 0 and big == 0:
            big = seg_box(p0 + shift, p1 + shift, hg)
        if small == 0:
            if radius > 0.0:
                small = seg_sphere(p0, p1, radius)
            else:
                small = seg_box(p0, p1, hb)
    return big, small


# -------------------------------------------------------------------------------- cut decision
@wp.func
def cut_bits(s: int, big: int, small: int, v: wp.vec3, blade_speed: float, anydir: int, colour: int, ax: NoteAxes, p: HitParamsWp) -> int:
    """Result bits of saber ``s`` touching a note (``big``: the good box, ``small``: the small box)
    with cut velocity ``v`` (m/s) and blade speed (m/s): contact, direction, speed, good, bad."""
    va = wp.dot(v, ax.up)
    vb = wp.dot(v, ax.lat)
    inplane = wp.sqrt(va * va + vb * vb)
    dir_ok = wp.int32(0)
    if anydir != 0 or va > p.cos_tol * inplane:
        dir_ok = 1
    if p.stab_ratio > 0.0:
        # a stab (mostly forward motion) has no cut direction
        vf = wp.abs(wp.dot(v, ax.fwd))
        if vf > p.stab_ratio * wp.abs(va) and vf > p.stab_ratio * wp.abs(vb):
            dir_ok = 0
    speed_ok = wp.int32(0)
    if blade_speed > p.min_speed:
        speed_ok = 1
    colour_ok = wp.int32(0)
    if colour == s:
        colour_ok = 1
    all_ok = dir_ok * speed_ok * colour_ok
    good = wp.int32(0)
    bad = wp.int32(0)
    if p.small_box_good != 0:
        if (big != 0 or small != 0) and all_ok != 0:
            good = 1
    elif big != 0 and all_ok != 0:
        good = 1
    if small != 0 and all_ok == 0:
        bad = 1
    bits = wp.int32(0)
    if big != 0:
        bits = bits | (BIT_BIG0 << s)
    if small != 0:
        bits = bits | (BIT_SMALL0 << s)
    if good != 0:
        bits = bits | (BIT_GOOD0 << s)
    if bad != 0:
        bits = bits | (BIT_BAD0 << s)
    if dir_ok != 0:
        bits = bits | (BIT_DIROK0 << s)
    if speed_ok != 0:
        bits = bits | (BIT_SPEEDOK0 << s)
    return bits


@wp.func
def saber_bits(
    pos: wp.array4d(dtype=wp.float32),
    quat: wp.array4d(dtype=wp.float32),
    vel: wp.array4d(dtype=wp.float32),
    speed: wp.array3d(dtype=wp.float32),
    obj_f: wp.array2d(dtype=wp.float32),
    obj_i: wp.array2d(dtype=wp.int32),
    b: int,
    n: int,
    k: int,
    s: int,
    c0: wp.vec3,
    c1: wp.vec3,
    ax: NoteAxes,
    p: HitParamsWp,
) -> int:
    """Result bits of saber ``s`` (0 left, 1 right) against object ``n`` on the segment from frame
    ``k - 1`` to ``k`` of trajectory ``b`` (object centre ``c0`` then ``c1``, axes ``ax``)."""
    d = 1 + s
    h0 = wp.vec3(pos[b, k - 1, d, 0], pos[b, k - 1, d, 1], pos[b, k - 1, d, 2])
    h1 = wp.vec3(pos[b, k, d, 0], pos[b, k, d, 1], pos[b, k, d, 2])
    if out_of_reach(h0, h1, c0, c1, p.saber_length, obj_f[n, F_REACH]) != 0:
        return 0
    u0 = blade_dir(quat[b, k - 1, d, 0], quat[b, k - 1, d, 1], quat[b, k - 1, d, 2], quat[b, k - 1, d, 3])
    u1 = blade_dir(quat[b, k, d, 0], quat[b, k, d, 1], quat[b, k, d, 2], quat[b, k, d, 3])
    is_note = wp.int32(0)
    if obj_i[n, I_KIND] == KIND_NOTE:
        is_note = 1
    shift = wp.vec3(p.good_shift, 0.0, 0.0)
    hg = wp.vec3(obj_f[n, F_GX], obj_f[n, F_GY], obj_f[n, F_GZ])
    hb = wp.vec3(obj_f[n, F_BX], obj_f[n, F_BY], obj_f[n, F_BZ])
    radius = obj_f[n, F_RADIUS]
    big = wp.int32(0)
    small = wp.int32(0)
    if p.rect_sweep != 0:
        big, small = rect_touch(h0, h1, u0, u1, c1, ax, shift, hg, hb, radius, is_note, p.saber_length)
    else:
        big, small = segment_touch(h0, h1, u0, u1, c0, c1, ax, shift, hg, hb, radius, is_note, p.saber_length, p.n_keypoints)
    if big == 0 and small == 0:
        return 0
    if is_note == 0:
        # a bomb is hit by its small collider only (it has no good box)
        if small != 0:
            return (BIT_BAD0 << s) | (BIT_SMALL0 << s)
        return 0
    v = wp.vec3(vel[b, k, s, 0], vel[b, k, s, 1], vel[b, k, s, 2])
    return cut_bits(s, big, small, v, speed[b, k, s], obj_i[n, I_ANYDIR], obj_i[n, I_COLOUR], ax, p)


@wp.kernel
def object_hits(
    pos: wp.array4d(dtype=wp.float32),
    quat: wp.array4d(dtype=wp.float32),
    vel: wp.array4d(dtype=wp.float32),
    speed: wp.array3d(dtype=wp.float32),
    times: wp.array2d(dtype=wp.float32),
    obj_f: wp.array2d(dtype=wp.float32),
    obj_i: wp.array2d(dtype=wp.int32),
    dead: wp.array2d(dtype=wp.uint8),
    kstart: wp.array2d(dtype=wp.int32),
    turn_ax: wp.array4d(dtype=wp.float32),
    turn_k0: wp.array2d(dtype=wp.int32),
    turn_n: wp.array2d(dtype=wp.int32),
    n_frames: int,
    p: HitParamsWp,
    codes: wp.array3d(dtype=wp.int32),
):
    """Result bits of object ``n`` on window frame ``j`` (frame ``kstart + j``) of trajectory ``b``:
    appeared, then (inside the collision window, not dead) each saber's contacts and cut flags."""
    b, n, j = wp.tid()
    k = kstart[b, n] + j
    if k < 1 or k >= n_frames:
        return
    dt = obj_f[n, F_TIME] - times[b, k]
    code = wp.int32(0)
    if dt > p.appear_lo and dt < p.appear_hi:
        code = BIT_APPEAR
    if code == 0 or dead[b, n] != wp.uint8(0) or dt < p.collide_lo or dt > p.collide_hi:
        codes[b, n, j] = code
        return
    head = wp.vec3(pos[b, k, 0, 0], pos[b, k, 0, 1], pos[b, k, 0, 2])
    hx1 = wp.float32(0.0)
    hx0 = wp.float32(0.0)
    if p.follow_head != 0:
        hx1 = pos[b, k, 0, 0]
        hx0 = pos[b, k - 1, 0, 0]
    c1 = object_centre(obj_f, n, dt, p.x_offset, hx1)
    c0 = c1
    if p.moving_boxes != 0:
        c0 = object_centre(obj_f, n, obj_f[n, F_TIME] - times[b, k - 1], p.x_offset, hx0)
    ax = note_axes(obj_f, n, dt, head, hx1, p, turn_ax, turn_k0, turn_n, b, k)
    for s in range(2):
        code = code | saber_bits(pos, quat, vel, speed, obj_f, obj_i, b, n, k, s, c0, c1, ax, p)
    codes[b, n, j] = code


@wp.func
def q_slerp(a: wp.quat, b: wp.quat, t: float) -> wp.quat:
    """Unity ``Quaternion.Slerp``: t clamped to [0, 1], the shorter way."""
    tc = wp.clamp(t, 0.0, 1.0)
    d = a[0] * b[0] + a[1] * b[1] + a[2] * b[2] + a[3] * b[3]
    sg = wp.float32(1.0)
    if d < 0.0:
        sg = -1.0
        d = -d
    d = wp.min(d, 1.0)
    th = wp.acos(d)
    sn = wp.sin(th)
    wa = 1.0 - tc
    wb = tc
    if sn >= 1.0e-6:
        wa = wp.sin((1.0 - tc) * th) / sn
        wb = wp.sin(tc * th) / sn
    wb = wb * sg
    return wp.normalize(wp.quat(wa * a[0] + wb * b[0], wa * a[1] + wb * b[1], wa * a[2] + wb * b[2], wa * a[3] + wb * b[3]))


@wp.func
def q_nlerp(a: wp.quat, b: wp.quat, t: float) -> wp.quat:
    """Unity ``Quaternion.Lerp``: t clamped to [0, 1], the shorter way, normalised."""
    tc = wp.clamp(t, 0.0, 1.0)
    d = a[0] * b[0] + a[1] * b[1] + a[2] * b[2] + a[3] * b[3]
    sg = wp.float32(1.0)
    if d < 0.0:
        sg = -1.0
    return wp.normalize(wp.quat(
        a[0] + (sg * b[0] - a[0]) * tc, a[1] + (sg * b[1] - a[1]) * tc, a[2] + (sg * b[2] - a[2]) * tc, a[3] + (sg * b[3] - a[3]) * tc
    ))


@wp.func
def q_rotate(q: wp.quat, v: wp.vec3) -> wp.vec3:
    qv = wp.vec3(q[0], q[1], q[2])
    t = 2.0 * wp.cross(qv, v)
    return v + q[3] * t + wp.cross(qv, t)


@wp.func
def q_look(f: wp.vec3, up: wp.vec3) -> wp.quat:
    """Unity ``Quaternion.LookRotation(forward, up)``."""
    z = wp.normalize(f)
    x = wp.normalize(wp.cross(up, z))
    y = wp.cross(z, x)
    tr = x[0] + y[1] + z[2]
    if tr > 0.0:
        s = wp.sqrt(tr + 1.0) * 2.0
        return wp.quat((y[2] - z[1]) / s, (z[0] - x[2]) / s, (x[1] - y[0]) / s, 0.25 * s)
    if x[0] > y[1] and x[0] > z[2]:
        s = wp.sqrt(wp.max(1.0 + x[0] - y[1] - z[2], 1.0e-12)) * 2.0
        return wp.quat(0.25 * s, (y[0] + x[1]) / s, (z[0] + x[2]) / s, (y[2] - z[1]) / s)
    if y[1] > z[2]:
        s = wp.sqrt(wp.max(1.0 + y[1] - x[0] - z[2], 1.0e-12)) * 2.0
        return wp.quat((y[0] + x[1]) / s, 0.25 * s, (z[1] + y[2]) / s, (z[0] - x[2]) / s)
    s = wp.sqrt(wp.max(1.0 + z[2] - x[0] - y[1], 1.0e-12)) * 2.0
    return wp.quat((z[0] + x[2]) / s, (z[1] + y[2]) / s, 0.25 * s, (x[1] - y[0]) / s)


@wp.kernel
def note_turn(
    head: wp.array3d(dtype=wp.float32),
    times: wp.array2d(dtype=wp.float32),
    obj_f: wp.array2d(dtype=wp.float32),
    q_mid: wp.array2d(dtype=wp.float32),
    q_end: wp.array2d(dtype=wp.float32),
    k0: wp.array2d(dtype=wp.int32),
    n: wp.array2d(dtype=wp.int32),
    x_offset: float,
    rot: wp.array4d(dtype=wp.float32),
):
    """The game's note rotation recurrence (see :mod:`robosaber.torchsaber.note_turn`), one thread
    per (trajectory, note), Unity quaternions out."""
    b, j = wp.tid()
    ns = n[b, j]
    if ns == 0:
        return
    t_note = obj_f[j, F_TIME]
    rt = obj_f[j, F_RT]
    njs = obj_f[j, F_NJS]
    cy = obj_f[j, F_Y]
    zh = obj_f[j, F_Z]
    g = obj_f[j, F_G]
    qs = wp.quat(0.0, 0.0, 0.0, 1.0)
    qm = wp.quat(q_mid[j, 0], q_mid[j, 1], q_mid[j, 2], q_mid[j, 3])
    qe = wp.quat(q_end[j, 0], q_end[j, 1], q_end[j, 2], q_end[j, 3])
    q = qs
    for s in range(ns):
        k = k0[b, j] + s
        frac = (times[b, k] - (t_note - rt)) / (2.0 * rt)
        a = q_slerp(qm, qe, wp.sin((frac - 0.125) * 2.0 * wp.pi))
        if frac < 0.25:
            a = q_slerp(qs, qm, wp.sin(frac * 4.0 * wp.pi))
        dt = t_note - times[b, k]
        h = wp.vec3(head[b, k, 0], head[b, k, 1], head[b, k, 2])
        # the recurrence always moves the note toward the head (MoveTowardsHead), as the game does
        c = note_centre(dt, njs, cy, zh, g, rt, x_offset, h[0])
        eye = look_eye(h, c)
        # TorchSaber (x, y, z) -> Unity (-y, z, x)
        fwd = wp.vec3(-(c[1] - eye[1]), c[2] - eye[2], c[0] - eye[0])
        bq = q_look(fwd, q_rotate(q, wp.vec3(0.0, 1.0, 0.0)))
        q = q_nlerp(a, bq, 2.0 * frac)
        rot[b, j, s, 0] = q[0]
        rot[b, j, s, 1] = q[1]
        rot[b, j, s, 2] = q[2]
        rot[b, j, s, 3] = q[3]


def launch_note_turn(
    head: torch.Tensor, times: torch.Tensor, obj_f: torch.Tensor, q_mid: torch.Tensor, q_end: torch.Tensor,
    k0: torch.Tensor, n: torch.Tensor, steps: int, x_offset: float,
) -> torch.Tensor:
    """Run :func:`note_turn`: rotations ``(B, N, steps, 4)`` float32 (identity where unused)."""
    B, N = int(times.shape[0]), int(obj_f.shape[0])
    rot = torch.zeros((B, N, max(steps, 1), 4), dtype=torch.float32, device=times.device)
    rot[..., 3] = 1.0
    if B == 0 or N == 0 or steps == 0:
        return rot
    wp.launch(
        note_turn,
        dim=(B, N),
        inputs=[
            wp.from_torch(head.contiguous()), wp.from_torch(times.contiguous()), wp.from_torch(obj_f.contiguous()),
            wp.from_torch(q_mid.contiguous()), wp.from_torch(q_end.contiguous()),
            wp.from_torch(k0.contiguous()), wp.from_torch(n.contiguous()), float(x_offset),
        ],
        outputs=[wp.from_torch(rot)],
        device=warp_device(times.device),
    )
    return rot


@wp.kernel
def smoothed_speed(
    tip: wp.array4d(dtype=wp.float32),
    times: wp.array2d(dtype=wp.float32),
    up: float,
    down: float,
    vmax: float,
    out: wp.array3d(dtype=wp.float32),
):
    """The game's blade speed per frame (``SaberMovementData.AddNewData``): the tip speed of the
    frame's segment, capped at ``vmax``, followed by a filter that rises at ``up``/s and falls at
    ``down``/s (coefficient x frame time). The first segment starts the filter (no history)."""
    b, s = wp.tid()
    n = tip.shape[1]
    sp = wp.float32(0.0)
    for k in range(1, n):
        dt = times[b, k] - times[b, k - 1]
        if dt > 1.0e-4:
            d = wp.vec3(tip[b, k, s, 0] - tip[b, k - 1, s, 0], tip[b, k, s, 1] - tip[b, k - 1, s, 1], tip[b, k, s, 2] - tip[b, k - 1, s, 2])
            v = wp.min(wp.length(d) / dt, vmax)
            if k == 1:
                sp = v
            else:
                c = up
                if v < sp:
                    c = down
                sp = sp + (v - sp) * dt * c
        out[b, k, s] = sp


def launch_smoothed_speed(tip: torch.Tensor, times: torch.Tensor, up: float, down: float, vmax: float) -> torch.Tensor:
    """Run :func:`smoothed_speed` on tips ``(B, F, 2, 3)`` and frame times ``(B, F)``: ``(B, F, 2)`` m/s."""
    B, F = int(tip.shape[0]), int(tip.shape[1])
    out = torch.zeros((B, F, 2), dtype=torch.float32, device=tip.device)
    if B == 0 or F < 2:
        return out
    wp.launch(
        smoothed_speed,
        dim=(B, 2),
        inputs=[wp.from_torch(tip.contiguous()), wp.from_torch(times.contiguous()), float(up), float(down), float(vmax)],
        outputs=[wp.from_torch(out)],
        device=warp_device(tip.device),
    )
    return out


@wp.kernel
def wall_tests(
    pos: wp.array4d(dtype=wp.float32),
    times: wp.array2d(dtype=wp.float32),
    wall_f: wp.array2d(dtype=wp.float32),
    kstart: wp.array2d(dtype=wp.int32),
    n_frames: int,
    p: WallParamsWp,
    dist: wp.array3d(dtype=wp.float32),
    inside: wp.array3d(dtype=wp.uint8),
):
    """Head of trajectory ``b`` against wall ``m`` on window frame ``j`` (frame ``kstart + j``):
    ``inside`` the box, else the distance (m) from the wall's centre line (lateral or vertical)."""
    b, m, j = wp.tid()
    k = kstart[b, m] + j
    if k < 1 or k >= n_frames:
        return
    dt = wall_f[m, W_TIME] - times[b, k]
    dur = wall_f[m, W_DUR]
    if not (dt < p.appear_hi and dt + dur > p.appear_lo):
        return
    njs = wall_f[m, W_NJS]
    hx = pos[b, k, 0, 0]
    hy = pos[b, k, 0, 1]
    hz = pos[b, k, 0, 2]
    shift = wp.float32(0.0)
    if p.follow_head != 0:
        shift = hx
    x0 = dt * njs + p.x_offset + shift
    x1 = (dt + dur) * njs + p.far_offset + shift
    y0 = wall_f[m, W_YMIN]
    y1 = wall_f[m, W_YMAX]
    z0 = wall_f[m, W_ZMIN]
    z1 = wall_f[m, W_ZMAX]
    if hx > x0 and hx < x1 and hy > y0 and hy < y1 and hz > z0 and hz < z1:
        inside[b, m, j] = wp.uint8(1)
        dist[b, m, j] = 0.0
    else:
        dist[b, m, j] = wp.max(wp.abs(hy - 0.5 * (y0 + y1)), wp.abs(hz - 0.5 * (z0 + z1)))


def load_module(device: torch.device | str = "cpu") -> None:
    """Compile or load this module's kernels for ``device`` (no-op when already loaded)."""
    wp.load_module(module=__name__, device=warp_device(device))


def no_turn(B: int, N: int, device: torch.device) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """The ``turn`` argument meaning "no recurrence rotations" (n = 0 everywhere)."""
    return (
        torch.zeros((B, N, 1, 9), dtype=torch.float32, device=device),
        torch.zeros((B, N), dtype=torch.int32, device=device),
        torch.zeros((B, N), dtype=torch.int32, device=device),
    )


def launch_object_hits(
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
    """Run :func:`object_hits` with the rules ``params``; returns the int32 bit sets ``(B, N, width)``
    (0 outside the window).

    ``turn``: ``(axes (B, N, S, 9) float32, k0 (B, N) int32, n (B, N) int32)``, the notes' own axes
    (forward, lateral, cut direction) on frames ``k0 + i`` (:func:`robosaber.torchsaber.note_turn.
    note_rotations`); rows with ``n = 0`` (and ``None``) use the plain turn toward the head."""
    B, N = int(pos.shape[0]), int(obj_f.shape[0])
    codes = torch.zeros((B, N, width), dtype=torch.int32, device=pos.device)
    if B == 0 or N == 0 or width == 0:
        return codes
    dev = warp_device(pos.device)
    if turn is None:
        turn = no_turn(B, N, pos.device)
    wp.launch(
        object_hits,
        dim=(B, N, width),
        inputs=[
            wp.from_torch(pos),
            wp.from_torch(quat),
            wp.from_torch(vel),
            wp.from_torch(speed),
            wp.from_torch(times),
            wp.from_torch(obj_f),
            wp.from_torch(obj_i),
            wp.from_torch(dead, dtype=wp.uint8),
            wp.from_torch(kstart),
            wp.from_torch(turn[0].contiguous()),
            wp.from_torch(turn[1].contiguous()),
            wp.from_torch(turn[2].contiguous()),
            int(pos.shape[1]),
            to_struct(params, HitParamsWp),
        ],
        outputs=[wp.from_torch(codes)],
        device=dev,
    )
    return codes


def launch_wall_tests(
    pos: torch.Tensor, times: torch.Tensor, wall_f: torch.Tensor, kstart: torch.Tensor, width: int, params: WallParams
) -> tuple[torch.Tensor, torch.Tensor]:
    """Run :func:`wall_tests` with the rules ``params`` on frames ``kstart + j``, ``j < width``;
    returns ``dist`` (B, M, width) float32 (NaN where the wall is out of range, 0 while the head is
    inside) and ``inside`` (B, M, width) uint8."""
    B, F, M = int(pos.shape[0]), int(pos.shape[1]), int(wall_f.shape[0])
    dist = torch.full((B, M, width), float("nan"), dtype=torch.float32, device=pos.device)
    inside = torch.zeros((B, M, width), dtype=torch.uint8, device=pos.device)
    if B == 0 or M == 0 or F == 0 or width == 0:
        return dist, inside
    wp.launch(
        wall_tests,
        dim=(B, M, width),
        inputs=[
            wp.from_torch(pos),
            wp.from_torch(times),
            wp.from_torch(wall_f),
            wp.from_torch(kstart),
            F,
            to_struct(params, WallParamsWp),
        ],
        outputs=[wp.from_torch(dist), wp.from_torch(inside, dtype=wp.uint8)],
        device=warp_device(pos.device),
    )
    return dist, inside

"""Warp kernels: saber-keypoint segments against note / bomb colliders, head against walls.

The same kernels run on CPU and CUDA; the device follows the input tensors (chosen by the caller's
config, never by editing code). Inputs and outputs are torch tensors shared with Warp through
``wp.from_torch`` (no copies). Every scalar is a kernel argument, so changing the config never
recompiles. Frame ``k`` of trajectory ``b`` is at ``times[b, k]`` (s, relative to the objects' ``t_ref``;
uniform or not); collisions are tested on the
segment from frame ``k - 1`` to frame ``k`` and attributed to frame ``k`` (``k >= 1``).

Object layout (rows of ``obj_f`` float32, columns ``F_*``; ``obj_i`` int32 columns ``I_*``) is built by
:mod:`robosaber.torchsaber.objects`; the per-(trajectory, object, window frame) result is an int32 bit
set (``BIT_*``) that :mod:`robosaber.torchsaber.score` turns into outcomes.
"""

from __future__ import annotations

import torch

from robosaber.torchsaber.warp_setup import init_warp, warp_device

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
def to_local(p: wp.vec3, xb: wp.vec3, lb: wp.vec3, ub: wp.vec3) -> wp.vec3:
    """Coordinates (forward, lateral, vertical) of p in the object frame with those unit axes."""
    return wp.vec3(wp.dot(p, xb), wp.dot(p, lb), wp.dot(p, ub))


@wp.func
def seg_box(p0: wp.vec3, p1: wp.vec3, h: wp.vec3) -> int:
    """1 if the segment p0->p1 touches the closed box [-h, h] (slab method), else 0."""
    d = p1 - p0
    t_in = float(0.0)
    t_out = float(1.0)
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
    t = float(0.0)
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
    s = float(0.0)
    t = float(0.0)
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
    saber_length: float,
    n_kp: int,
    appear_lo: float,
    appear_hi: float,
    coll_lo: float,
    coll_hi: float,
    x_offset: float,
    follow_head: int,
    moving: int,
    good_shift: float,
    cos_tol: float,
    stab_ratio: float,
    min_speed: float,
    small_good: int,
    rect: int,
    look: int,
    codes: wp.array3d(dtype=wp.int32),
):
    b, n, j = wp.tid()
    k = kstart[b, n] + j
    if k < 1 or k >= n_frames:
        return
    dt = obj_f[n, F_TIME] - times[b, k]
    code = int(0)
    if dt > appear_lo and dt < appear_hi:
        code = BIT_APPEAR
    if code == 0 or dead[b, n] != wp.uint8(0) or dt < coll_lo or dt > coll_hi:
        codes[b, n, j] = code
        return

    njs = obj_f[n, F_NJS]
    g = obj_f[n, F_G]
    cy = obj_f[n, F_Y]
    zh = obj_f[n, F_Z]
    cs = obj_f[n, F_COS]
    sn = obj_f[n, F_SIN]
    kind = obj_i[n, I_KIND]
    colour = obj_i[n, I_COLOUR]
    anydir = obj_i[n, I_ANYDIR]
    reach = obj_f[n, F_REACH]
    radius = obj_f[n, F_RADIUS]
    hg = wp.vec3(obj_f[n, F_GX], obj_f[n, F_GY], obj_f[n, F_GZ])
    hb = wp.vec3(obj_f[n, F_BX], obj_f[n, F_BY], obj_f[n, F_BZ])

    hx1 = float(0.0)
    hx0 = float(0.0)
    if follow_head != 0:
        hx1 = pos[b, k, 0, 0]
        hx0 = pos[b, k - 1, 0, 0]
    rt = obj_f[n, F_RT]
    c1 = wp.vec3(dt * njs + x_offset + hx1 * head_weight(dt, rt), cy, zh - 0.5 * g * dt * dt)
    c0 = c1
    if moving != 0:
        dtp = obj_f[n, F_TIME] - times[b, k - 1]
        c0 = wp.vec3(dtp * njs + x_offset + hx0 * head_weight(dtp, rt), cy, zh - 0.5 * g * dtp * dtp)

    a1 = wp.vec3(0.0, -sn, cs)
    a2 = wp.vec3(0.0, cs, sn)
    xb = wp.vec3(1.0, 0.0, 0.0)
    lb = a2
    ub = a1
    ns = turn_n[b, n]
    if look != 0 and ns > 0:
        # the note's own axes on this frame from the game's rotation recurrence (note_turn)
        i = wp.clamp(k - turn_k0[b, n], 0, ns - 1)
        xb = wp.vec3(turn_ax[b, n, i, 0], turn_ax[b, n, i, 1], turn_ax[b, n, i, 2])
        lb = wp.vec3(turn_ax[b, n, i, 3], turn_ax[b, n, i, 4], turn_ax[b, n, i, 5])
        ub = wp.vec3(turn_ax[b, n, i, 6], turn_ax[b, n, i, 7], turn_ax[b, n, i, 8])
    elif look != 0:
        # the game turns notes toward the head as they arrive (NoteJump): forward axis from the head
        # (height pulled 80 % toward the note's) to the note, the cut axis kept as up. NoteJump turns
        # them only during the first half of the jump: from the hit time on the turn is frozen (here:
        # as seen from the current head with the note at its hit position)
        cl = c1
        if dt < 0.0:
            cl = wp.vec3(x_offset + hx1, cy, zh)
        hz = pos[b, k, 0, 2] + 0.8 * (cl[2] - pos[b, k, 0, 2])
        xb = wp.normalize(cl - wp.vec3(pos[b, k, 0, 0], pos[b, k, 0, 1], hz))
        ub = wp.normalize(a1 - wp.dot(a1, xb) * xb)
        lb = wp.cross(ub, xb)
    shift = wp.vec3(good_shift, 0.0, 0.0)

    for s in range(2):
        d = 1 + s
        h0 = wp.vec3(pos[b, k - 1, d, 0], pos[b, k - 1, d, 1], pos[b, k - 1, d, 2])
        h1 = wp.vec3(pos[b, k, d, 0], pos[b, k, d, 1], pos[b, k, d, 2])
        if wp.length(c1 - h1) > wp.length(h1 - h0) + wp.length(c1 - c0) + 1.5 * saber_length + reach:
            continue
        u0 = blade_dir(quat[b, k - 1, d, 0], quat[b, k - 1, d, 1], quat[b, k - 1, d, 2], quat[b, k - 1, d, 3])
        u1 = blade_dir(quat[b, k, d, 0], quat[b, k, d, 1], quat[b, k, d, 2], quat[b, k, d, 3])
        big = int(0)
        small = int(0)
        if rect != 0:
            # the game's swept volume (GeometryTools.ThreePointsToBox): a flat rectangle along the
            # current blade, reaching back toward the previous blade midpoint by its distance
            top = h1 + saber_length * u1
            mid0 = h0 + 0.5 * saber_length * u0
            up = wp.cross(h1 - mid0, top - mid0)
            if wp.length(up) > 1.0e-5:
                left = wp.cross(u1, wp.normalize(up))
                a = wp.abs(wp.dot(left, mid0 - top))
                q0 = to_local(h1 - c1, xb, lb, ub)
                e1 = to_local(top - h1, xb, lb, ub)
                e2 = to_local(-a * left, xb, lb, ub)
                if kind == KIND_NOTE:
                    big = rect_box(q0 + shift, e1, e2, hg)
                if radius > 0.0:
                    small = rect_sphere(q0, e1, e2, radius)
                else:
                    small = rect_box(q0, e1, e2, hb)
        for i in range(n_kp * (1 - rect)):
            f = saber_length * float(i) / float(n_kp - 1)
            p0 = to_local(h0 + f * u0 - c0, xb, lb, ub)
            p1 = to_local(h1 + f * u1 - c1, xb, lb, ub)
            if kind == KIND_NOTE and big == 0:
                big = seg_box(p0 + shift, p1 + shift, hg)
            if small == 0:
                if radius > 0.0:
                    small = seg_sphere(p0, p1, radius)
                else:
                    small = seg_box(p0, p1, hb)
        if big == 0 and small == 0:
            continue
        if kind == KIND_BOMB:
            if small != 0:
                code = code | (BIT_BAD0 << s) | (BIT_SMALL0 << s)
            continue
        v = wp.vec3(vel[b, k, s, 0], vel[b, k, s, 1], vel[b, k, s, 2])
        va = wp.dot(v, ub)
        vb = wp.dot(v, lb)
        inplane = wp.sqrt(va * va + vb * vb)
        dir_ok = int(0)
        if anydir != 0 or va > cos_tol * inplane:
            dir_ok = 1
        if stab_ratio > 0.0:
            vf = wp.abs(wp.dot(v, xb))
            if vf > stab_ratio * wp.abs(va) and vf > stab_ratio * wp.abs(vb):
                dir_ok = 0
        speed_ok = int(0)
        if speed[b, k, s] > min_speed:
            speed_ok = 1
        colour_ok = int(0)
        if colour == s:
            colour_ok = 1
        all_ok = dir_ok * speed_ok * colour_ok
        good = int(0)
        bad = int(0)
        if small_good != 0:
            if (big != 0 or small != 0) and all_ok != 0:
                good = 1
            if small != 0 and all_ok == 0:
                bad = 1
        else:
            if big != 0 and all_ok != 0:
                good = 1
            if small != 0 and all_ok == 0:
                bad = 1
        if big != 0:
            code = code | (BIT_BIG0 << s)
        if small != 0:
            code = code | (BIT_SMALL0 << s)
        if good != 0:
            code = code | (BIT_GOOD0 << s)
        if bad != 0:
            code = code | (BIT_BAD0 << s)
        if dir_ok != 0:
            code = code | (BIT_DIROK0 << s)
        if speed_ok != 0:
            code = code | (BIT_SPEEDOK0 << s)
    codes[b, n, j] = code


@wp.func
def q_slerp(a: wp.quat, b: wp.quat, t: float) -> wp.quat:
    """Unity ``Quaternion.Slerp``: t clamped to [0, 1], the shorter way."""
    tc = wp.clamp(t, 0.0, 1.0)
    d = a[0] * b[0] + a[1] * b[1] + a[2] * b[2] + a[3] * b[3]
    sg = float(1.0)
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
    sg = float(1.0)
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
        jf = wp.max(0.5 - dt / (2.0 * rt), 0.0)
        hx = head[b, k, 0]
        hy = head[b, k, 1]
        hz = head[b, k, 2]
        cz = zh - 0.5 * g * dt * dt
        cx = dt * njs + x_offset + hx * (3.0 * jf - 2.0 * jf * jf)
        ez = hz + 0.8 * (cz - hz)
        # TorchSaber (x, y, z) -> Unity (-y, z, x)
        fwd = wp.vec3(-(cy - hy), cz - ez, cx - hx)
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
    sp = float(0.0)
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
    appear_lo: float,
    appear_hi: float,
    x_offset: float,
    far_offset: float,
    follow_head: int,
    dist: wp.array3d(dtype=wp.float32),
    inside: wp.array3d(dtype=wp.uint8),
):
    b, m, j = wp.tid()
    k = kstart[b, m] + j
    if k < 1 or k >= n_frames:
        return
    dt = wall_f[m, W_TIME] - times[b, k]
    dur = wall_f[m, W_DUR]
    if not (dt < appear_hi and dt + dur > appear_lo):
        return
    njs = wall_f[m, W_NJS]
    hx = pos[b, k, 0, 0]
    hy = pos[b, k, 0, 1]
    hz = pos[b, k, 0, 2]
    shift = float(0.0)
    if follow_head != 0:
        shift = hx
    x0 = dt * njs + x_offset + shift
    x1 = (dt + dur) * njs + far_offset + shift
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
    params: dict,
    turn: tuple[torch.Tensor, torch.Tensor, torch.Tensor] | None = None,
) -> torch.Tensor:
    """Run :func:`object_hits`; returns the int32 bit sets ``(B, N, width)`` (0 outside the window).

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
            float(params["saber_length"]),
            int(params["n_kp"]),
            float(params["appear_lo"]),
            float(params["appear_hi"]),
            float(params["coll_lo"]),
            float(params["coll_hi"]),
            float(params["x_offset"]),
            int(params["follow_head"]),
            int(params["moving"]),
            float(params["good_shift"]),
            float(params["cos_tol"]),
            float(params["stab_ratio"]),
            float(params["min_speed"]),
            int(params["small_good"]),
            int(params["rect"]),
            int(params["look"]),
        ],
        outputs=[wp.from_torch(codes)],
        device=dev,
    )
    return codes


def launch_wall_tests(
    pos: torch.Tensor, times: torch.Tensor, wall_f: torch.Tensor, kstart: torch.Tensor, width: int, params: dict
) -> tuple[torch.Tensor, torch.Tensor]:
    """Run :func:`wall_tests` on frames ``kstart + j``, ``j < width``; returns ``dist`` (B, M, width)
    float32 (NaN where the wall is out of range, 0 while the head is inside) and ``inside`` (B, M,
    width) uint8."""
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
            float(params["appear_lo"]),
            float(params["appear_hi"]),
            float(params["x_offset"]),
            float(params["far_offset"]),
            int(params["follow_head"]),
        ],
        outputs=[wp.from_torch(dist), wp.from_torch(inside, dtype=wp.uint8)],
        device=warp_device(pos.device),
    )
    return dist, inside

"""The game's note rotation over the first half of its jump (``game`` rule set, torch, any device).

Decompiled ``NoteJump.ManualUpdate`` (also ``MetaGuard/SimSaber``, ``noteMotion/noteMovement.py``): while
the jump fraction ``t = (time - jump start) / (2 RT)`` is below 0.5 the note's rotation is

* ``a = slerp(start, middle, sin(4 pi t))`` for ``t < 0.25``, else ``slerp(middle, end, sin(2 pi (t - 1/8)))``,
  with ``start`` the identity, ``end`` the cut direction (Unity ``Euler(0, 0, angle)``) and ``middle``
  ``end`` plus a pseudo-random tilt (``Euler(end + 20 * RANDOM_ROTATIONS[i])``,
  ``i = |round(10 time + 2 x_end + 2 y_end)| mod 10``);
* ``b = LookRotation(note - eye, previous up)``: forward from the head (height pulled 80 % toward the
  note's) to the note, up hint the note's own up of the previous frame;
* ``rotation = nlerp(a, b, 2 t)``; from ``t = 0.5`` (the hit time) on it stays frozen.

Because ``b`` keeps the previous frame's up, the cut axis at the hit time is not simply the cut
direction projected off the forward axis: it carries a twist from the whole approach (a few degrees
on outer lanes), and the blend with ``a`` tilts the colliders by a few more. The recurrence runs on the
frames of each note's approach
(:func:`note_rotations`); the kernel and the swing rating take the note's axes from it. Quaternions are (x, y, z, w)
in Unity's frame here (+x right, +y up, +z forward); results are in the TorchSaber frame.
"""

from __future__ import annotations

import math

import torch

from robosaber.torchsaber import kernels as K
from robosaber.torchsaber import placement as P
from robosaber.torchsaber.config import TorchSaberConfig

#: ``NoteJump._randomRotations`` (unit vectors; scaled by 20 degrees).
RANDOM_ROTATIONS = (
    (-0.9543871, -0.1183784, 0.2741019),
    (0.7680854, -0.08805521, 0.6342642),
    (-0.6780157, 0.306681, -0.6680131),
    (0.1255014, 0.9398643, 0.3176546),
    (0.365105, -0.3664974, -0.8557909),
    (-0.8790653, -0.06244748, -0.4725934),
    (0.01886305, -0.8065798, 0.5908241),
    (-0.1455435, 0.8901445, 0.4318099),
    (0.07651193, 0.9474725, -0.3105508),
    (0.1306983, -0.2508438, -0.9591639),
)


def _qmul(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    x1, y1, z1, w1 = a.unbind(-1)
    x2, y2, z2, w2 = b.unbind(-1)
    return torch.stack(
        [
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 + y1 * w2 + z1 * x2 - x1 * z2,
            w1 * z2 + z1 * w2 + x1 * y2 - y1 * x2,
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
        ],
        -1,
    )


def _axis_angle(deg: torch.Tensor, axis: int) -> torch.Tensor:
    h = torch.deg2rad(deg) / 2
    q = torch.zeros(*deg.shape, 4, dtype=deg.dtype, device=deg.device)
    q[..., axis] = torch.sin(h)
    q[..., 3] = torch.cos(h)
    return q


def _euler(x: torch.Tensor, y: torch.Tensor, z: torch.Tensor) -> torch.Tensor:
    """Unity ``Quaternion.Euler`` (degrees): rotate about z, then x, then y."""
    return _qmul(_axis_angle(y, 1), _qmul(_axis_angle(x, 0), _axis_angle(z, 2)))


def _rotate(q: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
    """``q * v`` for unit quaternions ``q`` (..., 4) and vectors ``v`` (..., 3)."""
    qv, w = q[..., :3], q[..., 3:]
    t = 2.0 * torch.linalg.cross(qv, v, dim=-1)
    return v + w * t + torch.linalg.cross(qv, t, dim=-1)


def _nlerp(a: torch.Tensor, b: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
    """Unity ``Quaternion.Lerp`` (t clamped to [0, 1], shortest way, normalised)."""
    b = torch.where(((a * b).sum(-1, keepdim=True) < 0), -b, b)
    q = a + (b - a) * t.clamp(0.0, 1.0)[..., None]
    return q / q.norm(dim=-1, keepdim=True).clamp_min(1e-12)


def _slerp(a: torch.Tensor, b: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
    """Unity ``Quaternion.Slerp`` (t clamped to [0, 1], shortest way)."""
    t = t.clamp(0.0, 1.0)[..., None]
    d = (a * b).sum(-1, keepdim=True)
    b = torch.where(d < 0, -b, b)
    d = d.abs().clamp(max=1.0)
    th = torch.acos(d)
    s = torch.sin(th)
    small = s < 1e-6
    wa = torch.where(small, 1.0 - t, torch.sin((1.0 - t) * th) / s.clamp_min(1e-12))
    wb = torch.where(small, t, torch.sin(t * th) / s.clamp_min(1e-12))
    q = wa * a + wb * b
    return q / q.norm(dim=-1, keepdim=True).clamp_min(1e-12)


def _look_rotation(fwd: torch.Tensor, up: torch.Tensor) -> torch.Tensor:
    """Unity ``Quaternion.LookRotation(forward, up)`` as (x, y, z, w)."""
    z = fwd / fwd.norm(dim=-1, keepdim=True).clamp_min(1e-12)
    x = torch.linalg.cross(up, z, dim=-1)
    x = x / x.norm(dim=-1, keepdim=True).clamp_min(1e-12)
    y = torch.linalg.cross(z, x, dim=-1)
    m00, m10, m20 = x.unbind(-1)
    m01, m11, m21 = y.unbind(-1)
    m02, m12, m22 = z.unbind(-1)
    tr = m00 + m11 + m22
    s0 = torch.sqrt((tr + 1.0).clamp_min(1e-12)) * 2
    q0 = torch.stack([(m21 - m12) / s0, (m02 - m20) / s0, (m10 - m01) / s0, 0.25 * s0], -1)
    s1 = torch.sqrt((1.0 + m00 - m11 - m22).clamp_min(1e-12)) * 2
    q1 = torch.stack([0.25 * s1, (m01 + m10) / s1, (m02 + m20) / s1, (m21 - m12) / s1], -1)
    s2 = torch.sqrt((1.0 + m11 - m00 - m22).clamp_min(1e-12)) * 2
    q2 = torch.stack([(m01 + m10) / s2, 0.25 * s2, (m12 + m21) / s2, (m02 - m20) / s2], -1)
    s3 = torch.sqrt((1.0 + m22 - m00 - m11).clamp_min(1e-12)) * 2
    q3 = torch.stack([(m02 + m20) / s3, (m12 + m21) / s3, 0.25 * s3, (m10 - m01) / s3], -1)
    q = torch.where((m11 > m22)[..., None], q2, q3)
    q = torch.where(((m00 > m11) & (m00 > m22))[..., None], q1, q)
    return torch.where((tr > 0)[..., None], q0, q)


def _ts_to_unity(v: torch.Tensor) -> torch.Tensor:
    return torch.stack([-v[..., 1], v[..., 2], v[..., 0]], -1)


def note_rotations(
    head: torch.Tensor,
    times: torch.Tensor,
    note_f: torch.Tensor,
    note_abs_time: torch.Tensor,
    cfg: TorchSaberConfig,
    impl: str = "warp",
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Each note's rotation on every frame of its approach, as the game turns it.

    ``head`` (B, F, 3) head positions and ``times`` (B, F) frame times (s, relative to the objects'
    ``t_ref``, increasing), ``note_f`` (N, ``N_OBJ_F``) the placed notes and ``note_abs_time`` (N,)
    their song times (s, for the random tilt index). Returns ``rot`` (B, N, S, 4) float32 Unity
    quaternions (x, y, z, w), ``k0`` (B, N) int32 and ``n`` (B, N) int32: frame ``k0 + i`` (``i < n``)
    of the note's jump has rotation ``rot[..., i, :]``; from frame ``k0 + n`` on (the hit time) it
    stays ``rot[..., n - 1, :]``. ``n = 0`` where the jump started before the first frame or the note
    has no jump: callers then use the plain turn toward the head. ``impl``: ``"warp"`` (one kernel
    thread per note, float32) or ``"torch"`` (the same recurrence vectorised over notes in float64,
    a loop over frames: the test reference; slow when torch's thread pool is contended).
    """
    B, F = times.shape
    N = note_f.shape[0]
    dev = times.device
    dt64 = torch.float64
    nf = note_f.to(dt64)
    t_note, rt = nf[:, K.F_TIME], nf[:, K.F_RT]
    tt = times.to(dt64).contiguous()
    t_start = (t_note - rt).view(1, N).expand(B, N).contiguous()
    k0 = torch.searchsorted(tt, t_start)  # first frame of the jump
    k1 = torch.searchsorted(tt, t_note.view(1, N).expand(B, N).contiguous())  # first frame at/after the hit
    ok = (rt.view(1, N) > 0) & (k0 > 0) & (k1 > k0) & (k1 <= F - 1)
    steps = int((k1 - k0)[ok].max()) if bool(ok.any()) else 0
    n = torch.where(ok, k1 - k0, 0).to(torch.int32)
    rot = torch.zeros((B, N, max(steps, 1), 4), dtype=torch.float32, device=dev)
    rot[..., 3] = 1.0
    if steps == 0:
        return rot, k0.to(torch.int32), n
    # end / middle rotations (Unity): end = Euler(0, 0, 180 - theta_ts); middle adds the random tilt
    theta = torch.rad2deg(torch.atan2(nf[:, K.F_SIN], nf[:, K.F_COS]))
    z_end = torch.remainder(180.0 - theta, 360.0)
    zero = torch.zeros_like(z_end)
    q_end = _euler(zero, zero, z_end).view(1, N, 4).expand(B, N, 4)
    floor_y = nf[:, K.F_Z] - 0.5 * nf[:, K.F_G] * rt * rt
    key = note_abs_time.to(dev, dt64) * 10.0 + 2.0 * (-nf[:, K.F_Y]) + 2.0 * floor_y
    # C# Mathf.RoundToInt rounds half to even, as torch.round does
    idx = torch.remainder(torch.round(key).abs().long(), len(RANDOM_ROTATIONS))
    rr = torch.tensor(RANDOM_ROTATIONS, dtype=dt64, device=dev)[idx] * 20.0
    q_mid = _euler(rr[:, 0], rr[:, 1], z_end + rr[:, 2]).view(1, N, 4).expand(B, N, 4)
    if impl == "warp":
        rot = K.launch_note_turn(
            head.to(torch.float32), times.to(torch.float32), note_f.to(torch.float32), q_mid[0].to(torch.float32),
            q_end[0].to(torch.float32), k0.to(torch.int32), n, steps, cfg.x_offset,
        )
        return rot, k0.to(torch.int32), n
    if impl != "torch":
        raise ValueError(f"impl must be 'warp' or 'torch', got {impl!r}")
    q_start = torch.zeros((B, N, 4), dtype=dt64, device=dev)
    q_start[..., 3] = 1.0
    q = q_start.clone()
    up_y = torch.tensor([0.0, 1.0, 0.0], dtype=dt64, device=dev).expand(B, N, 3)
    head64 = head.to(dt64)
    bidx = torch.arange(B, device=dev).view(B, 1)
    place = P.NotePlacement.of(nf, 1, N)
    rt2 = (2.0 * rt).view(1, N).clamp_min(1e-9)
    for s in range(steps):
        k = (k0 + s).clamp(max=F - 1)
        active = ok & (k0 + s < k1)
        t_k = tt[bidx, k]
        frac = (t_k - t_start) / rt2  # jump fraction, < 0.5 before the hit
        a_early = _slerp(q_start, q_mid, torch.sin(frac * 4.0 * math.pi))
        a_late = _slerp(q_mid, q_end, torch.sin((frac - 0.125) * 2.0 * math.pi))
        a = torch.where((frac < 0.25)[..., None], a_early, a_late)
        dt = t_note.view(1, N) - t_k
        h = head64[bidx, k]  # (B, N, 3) TorchSaber frame
        # the recurrence always moves the note toward the head (MoveTowardsHead), as the game does
        centre = P.note_centre(place, dt, cfg.x_offset, h[..., 0])
        b = _look_rotation(_ts_to_unity(centre - P.look_eye(h, centre)), _rotate(q, up_y))
        q = torch.where(active[..., None], _nlerp(a, b, 2.0 * frac), q)
        rot[:, :, s] = q.to(torch.float32)
    return rot, k0.to(torch.int32), n


def note_axes(rot: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """TorchSaber-frame axes of Unity note rotations ``rot`` (..., 4): forward (local +z, away from
    the player), lateral (local +x) and the good-cut motion direction (local -y).

    The columns of the rotation matrix of the unit quaternion, written out (rotating the three unit
    vectors with cross products cost most of a generator chunk's scoring on the CPU)."""
    x, y, z, w = rot.unbind(-1)
    xx, yy, zz = x * x, y * y, z * z
    xy, xz, yz, wx, wy, wz = x * y, x * z, y * z, w * x, w * y, w * z
    col_x = (1 - 2 * (yy + zz), 2 * (xy + wz), 2 * (xz - wy))  # R e_x (Unity)
    col_y = (2 * (xy - wz), 1 - 2 * (xx + zz), 2 * (yz + wx))  # R e_y
    col_z = (2 * (xz + wy), 2 * (yz - wx), 1 - 2 * (xx + yy))  # R e_z

    def ts(v: tuple[torch.Tensor, torch.Tensor, torch.Tensor], sign: float = 1.0) -> torch.Tensor:
        # Unity vector -> TorchSaber (z, -x, y)
        return torch.stack([sign * v[2], -sign * v[0], sign * v[1]], -1)

    return ts(col_z), ts(col_x), ts(col_y, -1.0)

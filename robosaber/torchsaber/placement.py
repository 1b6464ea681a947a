"""Where a note is and how it is turned on a frame: the placement and look-at rules (torch).

TorchSaber frame: +x forward (toward the incoming notes), +y left, +z up; metres, seconds. A note
with time to arrival ``dt = t_note - t_frame`` (s) has its centre at

    (dt * NJS + x_offset + head_x * head_weight(dt, RT),  y,  z_hit - 0.5 * gravity * dt**2)

(:func:`note_centre`): ``head_x`` is the head's forward position on that frame when notes follow
the head (game ``MoveTowardsHead``, 0 otherwise), ``gravity`` is 0 without a jump. Its axes
(:func:`note_axes`) are the cut-direction frame (forward +x, cut direction ``(0, -sin, cos)`` as
up), or, with ``look_at_head``, that frame turned toward the head (game ``NoteJump``): forward from
the head, its height pulled 80 % toward the note's, to the note, the cut direction kept as up; from
the hit time on the turn is frozen (the note seen at its hit position, ``dt = 0``). With the game's
rotation recurrence (:mod:`robosaber.torchsaber.note_turn`) the axes of each frame of the approach
come from it instead.

There are two implementations of these rules on purpose: this module (torch, any device, any
broadcastable shape), used by the plain torch reference (:mod:`robosaber.torchsaber.reference`)
and by :func:`robosaber.torchsaber.simulate.simulate` (the game rules' note centre and forward
axis at the cut frame, for accuracy and the swing ratings), and the ``wp.func`` twins
:func:`robosaber.torchsaber.kernels.note_centre`, :func:`~robosaber.torchsaber.kernels.look_eye`
and :func:`~robosaber.torchsaber.kernels.note_axes` used inside the Warp kernels, which cannot call
torch. ``tests/robosaber/torchsaber/test_ts_placement.py`` evaluates both on the same random inputs
and requires equality (exact for the centre, whose arithmetic is the same operation by operation;
to float tolerance for the normalised axes).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from robosaber.torchsaber import kernels as K

#: How far (fraction) the eye a note turns toward is pulled from the head's height to the note's.
EYE_PULL = K.EYE_PULL


@dataclass(frozen=True)
class NotePlacement:
    """Per-object placement columns, broadcastable against the frames they are evaluated on:
    ``njs`` (m/s), ``y`` lateral position (m), ``z_hit`` hit height (m), ``gravity`` (m/s^2, 0 without
    a jump), ``rt`` half-jump duration (s, 0 without a jump), ``cos`` / ``sin`` of the note's rotation
    about +x (its cut direction)."""

    njs: torch.Tensor
    y: torch.Tensor
    z_hit: torch.Tensor
    gravity: torch.Tensor
    rt: torch.Tensor
    cos: torch.Tensor
    sin: torch.Tensor

    @classmethod
    def of(cls, obj_f: torch.Tensor, *shape: int) -> NotePlacement:
        """The columns of object rows ``obj_f`` (N, ``N_OBJ_F``) viewed as ``shape`` (e.g. ``1, N, 1``)."""
        cols = (K.F_NJS, K.F_Y, K.F_Z, K.F_G, K.F_RT, K.F_COS, K.F_SIN)
        return cls(*(obj_f[:, c].view(*shape) for c in cols))


def head_weight(dt: torch.Tensor, rt: torch.Tensor) -> torch.Tensor:
    """Fraction of the head's forward offset a note carries ``dt`` s before its hit time (elementwise).

    Game ``PlayerTransforms.MoveTowardsHead``: weight ``3t - 2t^2`` of the jump fraction
    ``t = max(0.5 - dt / (2 RT), 0)`` before the hit, 1 from the hit on and without a jump (RT = 0).
    """
    t = (0.5 - dt / (2.0 * rt.clamp_min(1e-9))).clamp_min(0.0)
    return torch.where((dt <= 0) | (rt <= 0), torch.ones_like(dt), 3.0 * t - 2.0 * t * t)


def note_centre(p: NotePlacement, dt: torch.Tensor, x_offset: float, head_x: torch.Tensor) -> torch.Tensor:
    """Note centres ``(..., 3)`` (m) ``dt`` s (``(...)``) before their hit times, with the head's
    forward position ``head_x`` (m, broadcastable to ``dt``; zeros when notes do not follow the head)."""
    x = dt * p.njs + x_offset + head_x * head_weight(dt, p.rt)
    z = p.z_hit - 0.5 * p.gravity * dt * dt
    return torch.stack([x, p.y.expand_as(x), z], -1)


def look_eye(head: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """The point ``(..., 3)`` a note turns toward: the head ``(..., 3)`` with its height pulled
    :data:`EYE_PULL` of the way toward the height of the note at ``target`` (game ``NoteJump``)."""
    hz = head[..., 2] + EYE_PULL * (target[..., 2] - head[..., 2])
    return torch.stack([head[..., 0], head[..., 1], hz], -1)


def look_at_axes(target: torch.Tensor, head: torch.Tensor, cut: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Axes (forward, lateral, up) ``(..., 3)`` of a note at ``target`` turned toward the head:
    forward from :func:`look_eye` to the note, up the cut direction ``cut`` made perpendicular to it."""
    fwd = target - look_eye(head, target)
    # a note never sits at the eye; the floor only keeps a degenerate input finite
    fwd = fwd / fwd.norm(dim=-1, keepdim=True).clamp_min(1e-9)
    up = cut - (cut * fwd).sum(-1, keepdim=True) * fwd
    up = up / up.norm(dim=-1, keepdim=True)
    return fwd, torch.linalg.cross(up, fwd, dim=-1), up


def turned_axes(
    turn: tuple[torch.Tensor, torch.Tensor, torch.Tensor], k: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """The note's own axes on frames ``k`` (B, N, ...) from the game's rotation recurrence.

    ``turn`` = ``(axes (B, N, S, 9), k0 (B, N), n (B, N))`` as :func:`robosaber.torchsaber.note_turn.
    note_rotations` gives them (forward, lateral, cut direction on frames ``k0 + i``, ``i < n``,
    frozen after). Returns forward, lateral, up ``(B, N, ..., 3)`` and where they apply (``n > 0``,
    ``(B, N, ...)`` bool)."""
    ax, k0, n = turn
    B, N, S = ax.shape[:3]
    rest = k.shape[2:]
    per_note = (B, N) + (1,) * len(rest)
    i = (k - k0.long().view(per_note)).clamp(min=0)
    i = torch.minimum(i, (n.long().view(per_note) - 1).clamp(min=0)).clamp(max=S - 1)
    g = torch.gather(ax, 2, i.reshape(B, N, -1, 1).expand(-1, -1, -1, 9)).view(B, N, *rest, 9)
    return g[..., 0:3], g[..., 3:6], g[..., 6:9], (n > 0).view(per_note).expand(B, N, *rest)


def note_axes(
    p: NotePlacement,
    dt: torch.Tensor,
    head: torch.Tensor,
    x_offset: float,
    head_x: torch.Tensor,
    look_at_head: bool,
    turn: tuple[torch.Tensor, torch.Tensor, torch.Tensor] | None = None,
    k: torch.Tensor | None = None,
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Axes (forward, lateral, up = good-cut direction) ``(..., 3)`` of notes ``dt`` s (``(...)``)
    before their hit times, as the module docstring describes.

    ``head`` ``(..., 3)`` and ``head_x`` are the frame's head position and the forward offset the
    notes carry (see :func:`note_centre`); ``turn`` and its frames ``k`` (B, N, ...) the recurrence
    axes that replace the plain turn where they exist (only with ``look_at_head``)."""
    cos = p.cos.expand_as(dt)
    sin = p.sin.expand_as(dt)
    zero = torch.zeros_like(cos)
    cut = torch.stack([zero, -sin, cos], -1)
    if not look_at_head:
        fwd = torch.stack([torch.ones_like(cos), zero, zero], -1)
        return fwd, torch.stack([zero, cos, sin], -1), cut
    # from the hit time on the turn is frozen: the note as seen at its hit position (dt = 0)
    target = note_centre(p, dt.clamp_min(0.0), x_offset, head_x)
    fwd, lat, up = look_at_axes(target, head, cut)
    if turn is not None:
        t_fwd, t_lat, t_up, use = turned_axes(turn, k)
        use = use[..., None]
        fwd, lat, up = torch.where(use, t_fwd, fwd), torch.where(use, t_lat, lat), torch.where(use, t_up, up)
    return fwd, lat, up

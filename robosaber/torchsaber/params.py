"""Typed parameters of the collision tests, built once per ``simulate`` call from a config.

:class:`HitParams` (sabers against notes and bombs) and :class:`WallParams` (the head against walls)
are what the Warp kernels and the torch reference read instead of the whole
:class:`~robosaber.torchsaber.config.TorchSaberConfig`: the reference by attribute, the kernels as
one ``@wp.struct`` argument each (:class:`robosaber.torchsaber.kernels.HitParamsWp` /
``WallParamsWp``, the same field names, flags as 0/1 ints; :func:`robosaber.torchsaber.kernels.
to_struct` copies them). Being kernel arguments, changing a value never recompiles a kernel.

Times are in seconds of time to arrival ``dt = t_object - t_frame``, lengths in metres, speeds in
m/s; positions in the TorchSaber frame (+x forward, +y left, +z up).
"""

from __future__ import annotations

from dataclasses import dataclass

from robosaber.torchsaber.config import TorchSaberConfig
from robosaber.torchsaber.swing import cos_tolerance


@dataclass(frozen=True)
class HitParams:
    """Rules of the saber-object tests (see :class:`~robosaber.torchsaber.config.TorchSaberConfig`)."""

    #: Blade length (m) from hilt to tip.
    saber_length: float
    #: Keypoints from hilt to tip whose segments are tested (without ``rect_sweep``), at least 2.
    n_keypoints: int
    #: An object appears (its frames count) while ``appear_lo < dt < appear_hi``.
    appear_lo: float
    appear_hi: float
    #: Collisions are tested while ``collide_lo <= dt <= collide_hi`` (inside the appear window).
    collide_lo: float
    collide_hi: float
    #: Forward distance (m) of a note's centre from the origin at its hit time.
    x_offset: float
    #: Notes carry the head's forward position (``x_follows_head``).
    follow_head: bool
    #: Test each keypoint's motion relative to the moving note (``moving_boxes``).
    moving_boxes: bool
    #: Shift (m) of the good-cut box toward the player.
    good_shift: float
    #: Cosine of the direction tolerance: the in-plane cut velocity must be within it of the cut direction.
    cos_tol: float
    #: Stab rule: no good direction when the forward velocity exceeds this times both in-plane parts (0: off).
    stab_ratio: float
    #: Blade speed (m/s) a cut must exceed.
    min_speed: float
    #: A right cut that touches only the small (bad-cut) box is still good (``small_box_good``).
    small_box_good: bool
    #: The game's swept rectangle instead of keypoint segments (``rect_sweep``).
    rect_sweep: bool
    #: Notes turn toward the head (``look_at_head``).
    look_at_head: bool

    @classmethod
    def from_config(cls, cfg: TorchSaberConfig) -> HitParams:
        """The parameters of ``cfg``; the collision window is cut to the appear window."""
        return cls(
            saber_length=float(cfg.saber_length),
            n_keypoints=int(cfg.n_keypoints),
            appear_lo=float(cfg.appear_dt[0]),
            appear_hi=float(cfg.appear_dt[1]),
            collide_lo=float(max(cfg.collide_dt[0], cfg.appear_dt[0])),
            collide_hi=float(min(cfg.collide_dt[1], cfg.appear_dt[1])),
            x_offset=float(cfg.x_offset),
            follow_head=bool(cfg.x_follows_head),
            moving_boxes=bool(cfg.moving_boxes),
            good_shift=float(cfg.good_box_shift),
            cos_tol=float(cos_tolerance(cfg)),
            stab_ratio=float(cfg.stab_ratio),
            min_speed=float(cfg.min_speed),
            small_box_good=bool(cfg.small_box_good),
            rect_sweep=bool(cfg.rect_sweep),
            look_at_head=bool(cfg.look_at_head),
        )


@dataclass(frozen=True)
class WallParams:
    """Rules of the head-wall tests: a wall's near face is at ``dt * NJS + x_offset``, its far face
    at ``(dt + duration) * NJS + far_offset`` (plus the head's x with ``follow_head``)."""

    #: A wall is in range while ``dt < appear_hi`` and ``dt + duration > appear_lo``.
    appear_lo: float
    appear_hi: float
    #: Offsets (m) of the near and far faces.
    x_offset: float
    far_offset: float
    #: Walls carry the head's forward position (``x_follows_head``).
    follow_head: bool

    @classmethod
    def from_config(cls, cfg: TorchSaberConfig) -> WallParams:
        return cls(
            appear_lo=float(cfg.appear_dt[0]),
            appear_hi=float(cfg.appear_dt[1]),
            x_offset=float(cfg.x_offset),
            far_offset=float(cfg.wall_far_offsets * cfg.x_offset),
            follow_head=bool(cfg.x_follows_head),
        )

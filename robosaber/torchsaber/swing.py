"""Saber kinematics and swing ratings (torch, any device).

* :func:`blade_frames` hilt positions and unit blade directions of both sabers, ``(B, F, 2, 3)``.
* :func:`cut_velocity` the velocity (m/s) the direction and speed rules use (``velocity_rule``):
  ``"smoothed_gradient"`` (torchsaber) the released code's ``np.gradient(tip) * fps`` smoothed by a
  Gaussian (sigma 2 frames, 'nearest' edges); ``"backward_difference"`` (game) the tip's backward
  difference over the frame's segment (what the blade did as it crossed the note).
* :func:`torchsaber_swing` the released code's 0.7 pre + 0.3 post swing score from angles
  theta = sign(q) acos(p / sqrt(p^2 + q^2)), p = blade . forward, q = blade . cut direction.
* :func:`game_ratings` the game's before/after cut ratings from accumulated blade segment angles with
  the normal tolerance (docs/beatsaber.md section 6), plus the cut-plane distance for accuracy.

TorchSaber frame: +x forward, +y left, +z up; angles in degrees.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as Fn

from robosaber.torchsaber.config import TorchSaberConfig


def blade_dirs(quat: torch.Tensor) -> torch.Tensor:
    """Unit blade directions R(q) @ (1, 0, 0) for quaternions ``(..., 4)`` (x, y, z, w), any norm."""
    x, y, z, w = quat.unbind(-1)
    s = 2.0 / (x * x + y * y + z * z + w * w)
    return torch.stack([1.0 - s * (y * y + z * z), s * (x * y + z * w), s * (x * z - y * w)], dim=-1)


def blade_frames(pos: torch.Tensor, quat: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Hilts and unit blade directions of the left and right sabers: two ``(B, F, 2, 3)`` tensors."""
    return pos[:, :, 1:3], blade_dirs(quat[:, :, 1:3])


def gaussian_smooth(x: torch.Tensor, sigma: float, dim: int) -> torch.Tensor:
    """1-D Gaussian filter along ``dim`` with 'nearest' edges and radius ``int(4 sigma + 0.5)``
    (scipy.ndimage.gaussian_filter1d's defaults)."""
    if sigma <= 0:
        return x
    radius = int(4.0 * sigma + 0.5)
    k = torch.arange(-radius, radius + 1, dtype=torch.float64)
    w = torch.exp(-0.5 * (k / sigma) ** 2)
    w = (w / w.sum()).to(x.dtype).to(x.device)
    xt = x.movedim(dim, -1)
    shape = xt.shape
    flat = xt.reshape(-1, 1, shape[-1])
    flat = Fn.pad(flat, (radius, radius), mode="replicate")
    out = Fn.conv1d(flat, w.view(1, 1, -1))
    return out.reshape(shape).movedim(-1, dim)


def gradient(x: torch.Tensor, dim: int) -> torch.Tensor:
    """``np.gradient`` along ``dim`` (unit spacing, first-order edges); needs >= 2 samples."""
    xt = x.movedim(dim, 0)
    g = torch.empty_like(xt)
    g[0] = xt[1] - xt[0]
    g[-1] = xt[-1] - xt[-2]
    if xt.shape[0] > 2:
        g[1:-1] = 0.5 * (xt[2:] - xt[:-2])
    return g.movedim(0, dim)


def gradient_t(x: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
    """``np.gradient(x, t)`` along dim 1 for per-row sample times ``t`` (B, F) (first-order edges)."""
    tt = t.view(*t.shape, *([1] * (x.dim() - 2))).to(x.dtype)
    g = torch.empty_like(x)
    g[:, 0] = (x[:, 1] - x[:, 0]) / (tt[:, 1] - tt[:, 0])
    g[:, -1] = (x[:, -1] - x[:, -2]) / (tt[:, -1] - tt[:, -2])
    if x.shape[1] > 2:
        g[:, 1:-1] = (x[:, 2:] - x[:, :-2]) / (tt[:, 2:] - tt[:, :-2])
    return g


def cut_velocity(pos: torch.Tensor, quat: torch.Tensor, cfg: TorchSaberConfig, times: torch.Tensor | None = None) -> torch.Tensor:
    """Tip velocity (m/s) per frame and saber, ``(B, F, 2, 3)`` float32, used by the cut rules.

    ``times`` (B, F) frame times (s) for non-uniform frames; ``None`` means uniform at ``cfg.fps``.
    """
    hilt, u = blade_frames(pos, quat)
    tip = hilt + cfg.saber_length * u
    if cfg.velocity_rule == "backward_difference":
        v = torch.zeros_like(tip)
        if times is None:
            v[:, 1:] = (tip[:, 1:] - tip[:, :-1]) * cfg.fps
        else:
            v[:, 1:] = (tip[:, 1:] - tip[:, :-1]) / (times[:, 1:] - times[:, :-1]).clamp_min(1e-6).view(*times.shape[:1], -1, 1, 1)
        return v.contiguous()
    B, F = tip.shape[:2]
    if times is not None:
        return gaussian_smooth(gradient_t(tip, times), cfg.velocity_sigma_frames, dim=1).contiguous()
    if F > 256:
        v = gradient(tip, dim=1) * cfg.fps
        return gaussian_smooth(v, cfg.velocity_sigma_frames, dim=1).contiguous()
    op = _smoothed_gradient_operator(F, cfg.velocity_sigma_frames, cfg.fps, str(tip.device))
    return torch.einsum("fk,bkc->bfc", op, tip.reshape(B, F, 6)).reshape(B, F, 2, 3).contiguous()


_OPERATORS: dict[tuple[int, float, float, str], torch.Tensor] = {}


def _smoothed_gradient_operator(n: int, sigma: float, fps: float, device: str) -> torch.Tensor:
    """(n, n) float32 matrix of ``gaussian_smooth(gradient(x) * fps)`` along frames (both linear),
    cached per length so a candidate-loop call costs one small matmul."""
    key = (n, sigma, fps, device)
    op = _OPERATORS.get(key)
    if op is None:
        eye = torch.eye(n, dtype=torch.float64)
        op = gaussian_smooth(gradient(eye, dim=0) * fps, sigma, dim=0).to(torch.float32).to(device)
        if len(_OPERATORS) > 64:
            _OPERATORS.clear()
        _OPERATORS[key] = op
    return op


def cut_axes(cos: torch.Tensor, sin: torch.Tensor) -> torch.Tensor:
    """Cut direction (0, -sin, cos) of notes rotated by (cos, sin) about +x: ``(..., 3)``."""
    return torch.stack([torch.zeros_like(cos), -sin, cos], dim=-1)


def _gather_frames(x: torch.Tensor, frames: torch.Tensor) -> torch.Tensor:
    """``x`` (B, F, ...) gathered at integer frames (B, N, W) -> (B, N, W, ...)."""
    B, N, W = frames.shape
    idx = frames.reshape(B, N * W)
    out = torch.gather(x, 1, idx.view(B, N * W, *([1] * (x.dim() - 2))).expand(B, N * W, *x.shape[2:]))
    return out.view(B, N, W, *x.shape[2:])


def _gather_saber(x: torch.Tensor, frames: torch.Tensor, saber: torch.Tensor) -> torch.Tensor:
    """``x`` (B, F, 2, ...) at integer frames (B, N, W) of saber (B, N) -> (B, N, W, ...), one gather."""
    B, N, W = frames.shape
    F = x.shape[1]
    rest = x.shape[3:]
    flat = x.reshape(B, F * 2, *rest)
    idx = (frames.clamp(0, F - 1) * 2 + saber.clamp(0, 1).long().expand(B, N)[..., None]).reshape(B, N * W)
    out = torch.gather(flat, 1, idx.view(B, N * W, *([1] * len(rest))).expand(B, N * W, *rest))
    return out.view(B, N, W, *rest)


def torchsaber_angles(u: torch.Tensor, cut_dir: torch.Tensor, quantise: bool) -> torch.Tensor:
    """theta (deg) between blade ``u`` and the forward axis in the (forward, cut direction) plane.

    With ``quantise`` the released code's storage is reproduced: float16, then truncation toward zero
    to whole degrees, saturated to [-127, 127] (int8).
    """
    p = u[..., 0]
    q = (u * cut_dir).sum(-1)
    norm = torch.sqrt(p * p + q * q).clamp_min(1e-8)
    theta = torch.sign(q) * torch.rad2deg(torch.acos((p / norm).clamp(-1.0, 1.0)))
    if quantise:
        theta = torch.trunc(theta.to(torch.float16).to(torch.float32)).clamp(-127.0, 127.0)
    return theta


def torchsaber_swing(
    u: torch.Tensor,
    cut_frame: torch.Tensor,
    colour: torch.Tensor,
    cut_dir: torch.Tensor,
    note_t: torch.Tensor,
    times: torch.Tensor,
    cfg: TorchSaberConfig,
    dense: bool | None = None,
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Released-code pre and post terms and swing score per note.

    ``u`` (B, F, 2, 3) blade directions; ``cut_frame`` (B, N) frame of the good cut (-1: none);
    ``colour`` (N,) the note's colour = its saber; ``cut_dir`` (N, 3); ``note_t`` (N,) note times and
    ``times`` (B, F) frame times (s, same origin). The pre window is the ``pre_frames`` frames before the cut, the post
    window the cut frame and ``post_frames`` after, both clamped to frames 1..F-1 and restricted to
    frames where the note is in purview (``appear_dt``). A window with no such frame gives a NaN
    term and a swing of 0, as in the released code. Returns ``(pre, post, swing)`` (B, N) in [0, 1].
    ``dense`` picks the evaluation (all frames at once, or gathered windows per note); by default
    the smaller one for this length. Both give the same numbers.
    """
    B, F = u.shape[:2]
    N = cut_frame.shape[1]
    dev = u.device
    lo, hi = cfg.appear_dt
    c = cut_frame.clamp_min(1)[..., None]  # (B, N, 1)
    if dense if dense is not None else F <= cfg.pre_frames + cfg.post_frames + 1:
        # short chunks: angles of every frame once, windows as masks (smaller than gathering)
        frames = torch.arange(1, F, device=dev).view(1, 1, F - 1).expand(B, N, F - 1)
        sel = u[:, 1:, colour.long()]  # (B, F-1, N, 3): each note's own-colour saber
        theta = torchsaber_angles(sel, cut_dir.view(1, 1, N, 3), cfg.angle_quantise).transpose(1, 2)  # (B, N, F-1)
        is_pre = (frames >= c - cfg.pre_frames) & (frames <= (c - 1).clamp_min(1))
        is_post = (frames >= c) & (frames <= c + cfg.post_frames)
    else:
        offs = torch.arange(-cfg.pre_frames, cfg.post_frames + 1, device=dev)
        frames = (c + offs).clamp(1, F - 1)  # (B, N, W); clamped repeats are part of the window
        us = _gather_saber(u, frames, colour.long().view(1, N))  # (B, N, W, 3)
        theta = torchsaber_angles(us, cut_dir.view(1, N, 1, 3), cfg.angle_quantise)
        is_pre = (offs < 0).view(1, 1, -1)
        is_post = ~is_pre
    ft = torch.gather(times, 1, frames.reshape(B, -1)).view(frames.shape)
    dt = note_t.view(1, N, 1) - ft
    valid = (dt > lo) & (dt < hi)
    big = torch.tensor(float("inf"), device=dev)
    pre_min = torch.where(valid & is_pre, theta, big).amin(-1)
    post_max = torch.where(valid & is_post, theta, -big).amax(-1)
    pre = (pre_min.clamp(min=-cfg.pre_full_deg) / -cfg.pre_full_deg).clamp(0.0, 1.0)
    post = (post_max.clamp(max=cfg.post_full_deg) / cfg.post_full_deg).clamp(0.0, 1.0)
    # the released code marks frames out of purview with int8 max (127) before the min, so a window
    # whose every angle saturates at +127 also reads as empty
    empty_pre = torch.isinf(pre_min)
    if cfg.angle_quantise:
        empty_pre = empty_pre | (pre_min >= 127.0)
    pre = torch.where(empty_pre, torch.nan, pre)
    post = torch.where(torch.isinf(post_max), torch.nan, post)
    swing = (cfg.pre_weight * pre + cfg.post_weight * post).nan_to_num(0.0)
    has = cut_frame >= 0
    return torch.where(has, pre, torch.nan), torch.where(has, post, torch.nan), torch.where(has, swing, 0.0)


def segment_angles_normals(hilt: torch.Tensor, u: torch.Tensor, length: float) -> tuple[torch.Tensor, torch.Tensor]:
    """Per frame and saber: angle (deg) between this and the previous blade direction, and the unit
    blade-plane normal ``(tip - hilt) x (previous blade midpoint - hilt)``; frame 0 gets 0 / NaN."""
    tip = hilt + length * u
    ang = torch.zeros(u.shape[:-1], dtype=u.dtype, device=u.device)
    cosang = (u[:, 1:] * u[:, :-1]).sum(-1).clamp(-1.0, 1.0)
    ang[:, 1:] = torch.rad2deg(torch.acos(cosang))
    nrm = torch.full_like(u, float("nan"))
    mid_prev = 0.5 * (hilt[:, :-1] + tip[:, :-1])
    n = torch.linalg.cross(tip[:, 1:] - hilt[:, 1:], mid_prev - hilt[:, 1:], dim=-1)
    nrm[:, 1:] = n / n.norm(dim=-1, keepdim=True).clamp_min(1e-9)
    return ang, nrm


def _normal_weight(diff_deg: torch.Tensor, cfg: TorchSaberConfig) -> torch.Tensor:
    span = cfg.normal_stop_deg - cfg.normal_full_deg
    return (1.0 - (diff_deg - cfg.normal_full_deg) / span).clamp(0.0, 1.0)


def _angle_deg(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Angle (deg) between vectors ``a`` and ``b`` along the last axis (Unity ``Vector3.Angle``)."""
    cos = (a * b).sum(-1) / (a.norm(dim=-1) * b.norm(dim=-1)).clamp_min(1e-12)
    return torch.rad2deg(torch.acos(cos.clamp(-1.0, 1.0)))


class _SwingWalk:
    """The cutting saber's per-frame blade segments of one :func:`game_ratings` call: segment angles
    (deg) and plane normals (:func:`segment_angles_normals`), frame times (s), and the weighted
    angle sums the before / after cut ratings walk over (``SaberMovementData.ComputeSwingRating``)."""

    def __init__(self, hilt: torch.Tensor, u: torch.Tensor, saber: torch.Tensor, times: torch.Tensor, cfg: TorchSaberConfig) -> None:
        self.B, self.F = u.shape[:2]
        self.cfg = cfg
        self.times = times
        self.ang, self.nrm = segment_angles_normals(hilt, u, cfg.saber_length)  # (B, F, 2), (B, F, 2, 3)
        # most frames any swing window can span (one host sync; robust to jittery raw frame times)
        tc = times.contiguous()
        reach = torch.searchsorted(tc, tc + cfg.swing_window_s) - torch.arange(self.F, device=u.device)
        self.win = min(int(reach.max()) + 2, self.F)
        self.steps = torch.arange(0, self.win, device=u.device)
        self.s_idx = saber.clamp(0, 1).long()

    def pick(self, x: torch.Tensor, frames: torch.Tensor) -> torch.Tensor:
        """``x`` (B, F, 2, ...) of the cutting saber at frames (B, N, W)."""
        return _gather_saber(x, frames, self.s_idx)

    def tpick(self, frames: torch.Tensor) -> torch.Tensor:
        """Times (s) of frames (B, N, ...)."""
        return torch.gather(self.times, 1, frames.clamp(0, self.F - 1).reshape(self.B, -1)).view(frames.shape)

    def normal_diff(self, frames: torch.Tensor, ref_normal: torch.Tensor) -> torch.Tensor:
        """Angle (deg) of the segment normal at ``frames`` (B, N, W) from ``ref_normal`` (B, N, 3);
        NaN where the frame has no normal (frame 0)."""
        cosd = (self.pick(self.nrm, frames) * ref_normal[:, :, None]).sum(-1).clamp(-1.0, 1.0)
        return torch.rad2deg(torch.acos(cosd))

    def accumulate(self, frames: torch.Tensor, inside: torch.Tensor, ref_normal: torch.Tensor, first: torch.Tensor | None = None) -> torch.Tensor:
        """Weighted angle sum over ``frames`` (B, N, W) while ``inside`` and the segment normal stays
        within ``normal_stop_deg`` of ``ref_normal`` (B, N, 3); ``first`` (B, N) replaces step 0's
        angle (the split crossing segment, weight 1)."""
        cfg = self.cfg
        a = self.pick(self.ang, frames)
        diff = self.normal_diff(frames, ref_normal)
        ok = inside & (diff <= cfg.normal_stop_deg) & ~torch.isnan(diff)
        w = _normal_weight(diff.nan_to_num(180.0), cfg)
        if first is not None:
            a = torch.cat([first[..., None], a[..., 1:]], dim=-1)
            w = torch.cat([torch.ones_like(w[..., :1]), w[..., 1:]], dim=-1)
            ok = torch.cat([inside[..., :1], ok[..., 1:]], dim=-1)
        ok = torch.cumprod(ok.to(torch.int8), dim=-1).bool()
        return torch.where(ok, a * w, 0.0).sum(-1)

    def walk_back(self, r: torch.Tensor, first: torch.Tensor | None) -> torch.Tensor:
        """Before-cut rating walking back from rating frame ``r`` (B, N)."""
        back = r[..., None] - self.steps  # rating frame and earlier
        t_r = self.tpick(r[..., None])
        # frame j (walking back) is added while the previously added frame j + 1 is within the window
        prev_t = self.tpick((back + 1).clamp(max=self.F - 1))
        inside_b = (back >= 1) & ((self.steps == 0) | (t_r - prev_t < self.cfg.swing_window_s))
        return self.accumulate(back.clamp(min=0), inside_b, self.pick(self.nrm, r[..., None])[:, :, 0], first) / self.cfg.pre_full_deg

    def walk_forward(self, start: torch.Tensor, ref: torch.Tensor, ref_normal: torch.Tensor, first: torch.Tensor | None = None) -> torch.Tensor:
        """After-cut rating over frames ``start`` (B, N, W) up to ``swing_window_s`` after frame ``ref`` (B, N)."""
        inside = (start <= self.F - 1) & (self.tpick(start) - self.tpick(ref[..., None]) <= self.cfg.swing_window_s)
        return self.accumulate(start.clamp(max=self.F - 1), inside, ref_normal, first) / self.cfg.post_full_deg


def _crossing_ratings(
    walk: _SwingWalk, hilt: torch.Tensor, u: torch.Tensor, c: torch.Tensor, n_cut: torch.Tensor,
    note_centre: torch.Tensor, note_forward: torch.Tensor | None,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Before / after ratings around the frame whose tip segment crosses the note plane
    (``cfg.plane_crossing``, see :func:`game_ratings`); ``c`` (B, N) cut frames, ``n_cut`` their normals."""
    B, N = c.shape
    F, win, steps = walk.F, walk.win, walk.steps
    dev = u.device
    fwd_axis = note_forward if note_forward is not None else torch.tensor([1.0, 0.0, 0.0], device=dev).expand(B, N, 3)
    p_n = torch.linalg.cross(n_cut, fwd_axis, dim=-1)  # note plane normal
    frames = (c[..., None] - 1 + torch.arange(0, win + 1, device=dev)).clamp(max=F - 1)  # c-1 .. c+win-1
    top = walk.pick(hilt + walk.cfg.saber_length * u, frames)  # (B, N, W+1, 3)
    bot = walk.pick(hilt, frames)
    dist_t = ((top - note_centre[:, :, None]) * p_n[:, :, None]).sum(-1)
    d0, d1 = dist_t[..., :-1], dist_t[..., 1:]
    same = ((d0 > 0) & (d1 > 0)) | ((d0 <= 0) & (d1 <= 0))
    seg_end = frames[..., 1:]
    valid = (c[..., None] + steps <= F - 1) & (walk.tpick(seg_end) - walk.tpick(c[..., None]) <= walk.cfg.swing_window_s)
    cross = ~same & valid
    # the counter finishes at the first non-crossing segment whose normal is more than
    # normal_stop_deg from the cut normal (or past the window): a crossing after that is never seen
    nd = walk.normal_diff(seg_end, n_cut).nan_to_num(180.0)
    stop = ~cross & ((nd > walk.cfg.normal_stop_deg) | ~valid)
    alive = torch.cumprod(torch.cat([torch.ones_like(stop[..., :1]), ~stop[..., :-1]], dim=-1).to(torch.int8), dim=-1).bool()
    cross = cross & alive
    has_x = cross.any(-1)
    i = torch.where(cross, steps, win).amin(-1).clamp(max=win - 1)  # (B, N) step of the crossing
    f = (c + i).clamp(max=F - 1)
    gi = i[..., None, None].expand(B, N, 1, 3)
    tp0, tp1 = top[:, :, :-1].gather(2, gi)[:, :, 0], top[:, :, 1:].gather(2, gi)[:, :, 0]
    bt0, bt1 = bot[:, :, :-1].gather(2, gi)[:, :, 0], bot[:, :, 1:].gather(2, gi)[:, :, 0]
    e0, e1 = d0.gather(2, i[..., None])[..., 0], d1.gather(2, i[..., None])[..., 0]
    frac = (e0 / (e0 - e1).where((e0 - e1).abs() > 1e-12, torch.ones_like(e0))).clamp(0.0, 1.0)
    # the crossing blade: tip where the segment meets the plane, hilt at the segment's middle
    cut_blade = tp0 + frac[..., None] * (tp1 - tp0) - 0.5 * (bt0 + bt1)
    before = torch.where(has_x, walk.walk_back(f, _angle_deg(cut_blade, tp0 - bt0)), walk.walk_back(c, None))
    after = walk.walk_forward(f[..., None] + steps, f, n_cut, _angle_deg(cut_blade, tp1 - bt1))
    # no crossing: what the counter summed from the cut frame's own segment until it finished
    after_no_x = walk.walk_forward(c[..., None] + steps, c, n_cut)
    return before, torch.where(has_x, after, after_no_x)


def _segment_ratings(walk: _SwingWalk, c: torch.Tensor, n_cut: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """The older whole-segment approximation (without ``plane_crossing``, see :func:`game_ratings`)."""
    r = (c + 1).clamp(max=walk.F - 1) if walk.cfg.pre_through_next else c
    return walk.walk_back(r, None), walk.walk_forward(c[..., None] + 1 + walk.steps, c, n_cut)


def game_ratings(
    hilt: torch.Tensor,
    u: torch.Tensor,
    cut_frame: torch.Tensor,
    saber: torch.Tensor,
    note_centre: torch.Tensor,
    times: torch.Tensor,
    cfg: TorchSaberConfig,
    note_forward: torch.Tensor | None = None,
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """The game's unclamped before / after cut ratings and the cut distance to the note centre.

    ``times`` (B, F) frame times (s); ``note_centre`` (B, N, 3) the note centre at the cut frame;
    ``note_forward`` (B, N, 3) the note's forward axis at the cut frame (unit, from the head toward
    the note; ``None``: +x). Per frame, a blade segment has an angle (deg, between this and the
    previous blade direction) and a plane normal (:func:`segment_angles_normals`); the cut normal is
    the cut frame's.

    With ``cfg.plane_crossing`` (decompiled ``SaberSwingRatingCounter``): the note plane goes through
    the note centre with normal ``cut normal x note forward``; the crossing frame ``f`` is the first
    frame from the cut frame on (and within ``swing_window_s`` of it) whose tip segment crosses that
    plane. Before-cut rating (``SaberMovementData.ComputeSwingRating``): the angle from frame
    ``f - 1``'s blade to the crossing blade (tip where the segment meets the plane, hilt at the
    segment's middle), then walking back from ``f - 1`` adding each frame's angle x weight while the
    last added frame is less than ``swing_window_s`` before ``f``; the weight is 1 while the segment
    normal is within ``normal_full_deg`` of frame ``f``'s, falls linearly to 0 at ``normal_stop_deg``,
    beyond which the walk stops; divided by ``pre_full_deg`` (100). After-cut rating: the angle from
    the crossing blade to frame ``f``'s, then frames after ``f`` up to ``swing_window_s`` after it,
    weighted against the cut normal, stopping at ``normal_stop_deg``; divided by ``post_full_deg``
    (60). The counter finishes at the first segment (from the cut frame's on) that does not cross the
    plane and whose normal is more than ``normal_stop_deg`` from the cut normal, so a crossing after
    that (the blade coming back) is never seen. Without a seen crossing (the tip passed the plane
    before the cut frame) the before rating walks back from the cut frame and the after rating sums
    the cut frame's own segment and those after it, weighted and stopped the same way. Without
    ``plane_crossing`` the older whole-segment approximation is used (rating frame ``c``, or
    ``c + 1`` with ``pre_through_next``; after-cut frames from ``c + 1``).

    Distance (m): from ``note_centre`` to the cut plane through the hilt with the cut normal (BSOR
    ``cutDistanceToCenter``). NaN where there is no cut.
    """
    walk = _SwingWalk(hilt, u, saber, times, cfg)
    c = cut_frame.clamp(1, walk.F - 1)
    n_cut = walk.pick(walk.nrm, c[..., None])[:, :, 0]  # (B, N, 3)
    if cfg.plane_crossing:
        before, after = _crossing_ratings(walk, hilt, u, c, n_cut, note_centre, note_forward)
    else:
        before, after = _segment_ratings(walk, c, n_cut)
    h_cut = walk.pick(hilt, c[..., None])[:, :, 0]
    dist = ((note_centre - h_cut) * n_cut).sum(-1).abs()
    has = cut_frame >= 0
    nan = torch.tensor(float("nan"), device=u.device)
    return torch.where(has, before, nan), torch.where(has, after, nan), torch.where(has, dist, nan)


def cos_tolerance(cfg: TorchSaberConfig) -> float:
    """cos of the direction tolerance; exactly 0 for 90 degrees (the released ``dot > 0`` rule)."""
    if abs(cfg.direction_tolerance_deg - 90.0) < 1e-12:
        return 0.0
    return math.cos(math.radians(cfg.direction_tolerance_deg))

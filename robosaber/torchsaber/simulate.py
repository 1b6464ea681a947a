"""Public API: simulate a batch of 3p trajectories against a map window and score it.

Typical use::

    cfg = TorchSaberConfig.torchsaber(device="cuda")          # or TorchSaberConfig.game(...)
    objs = prepare_objects(difficulty, cfg)                    # once per map
    res = simulate(pos, quat, t0, objs.window(t_a, t_b), cfg, dead=dead[:, w.note_slice])
    res.reward                                                 # (B,) eq. 8 candidate score

``pos`` (B, F, 3, 3) metres and ``quat`` (B, F, 3, 4) (x, y, z, w) are head / left / right poses in
the TorchSaber frame (+x forward, +y left, +z up) at ``cfg.fps``; frame ``k`` of trajectory ``b`` is at
song time ``t0[b] + k / fps``. Frame 0 is history only: cuts happen on the segments ``k-1 -> k``,
``k >= 1`` (pass the last executed frame first when simulating a continuation). All outputs are torch
tensors on the input device; the ``torchsaber`` path never leaves the device. The ``game`` totals
(multiplier, energy) run on the host with one copy of the per-note results.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields

import numpy as np
import torch

from robosaber.game.objects import Difficulty
from robosaber.game.scoring import max_score
from robosaber.motion.types import Motion3p
from robosaber.torchsaber import kernels as K
from robosaber.torchsaber import note_turn as NT
from robosaber.torchsaber import reference as R
from robosaber.torchsaber import score as S
from robosaber.torchsaber import swing as SW
from robosaber.torchsaber.config import TorchSaberConfig
from robosaber.torchsaber.objects import SimObjects, prepare_objects
from robosaber.torchsaber.params import HitParams, WallParams


@dataclass
class SimResult:
    """Per-note, per-bomb, per-wall and per-trajectory results (torch tensors on the input device).

    Notes (B, N): ``outcome`` (int8, codes in :mod:`robosaber.torchsaber.score`), ``hit_frame`` (-1
    none), ``hit_time`` (s, NaN none), ``saber`` (0 left, 1 right, -1 none), ``direction_ok``,
    ``speed_ok``, ``pre_rating`` / ``post_rating`` (``torchsaber``: the clipped pre and post terms
    in [0, 1]; ``game``: the unclamped before / after cut ratings), ``swing`` (``torchsaber``: r_TS^i
    = I_i * swing score; ``game``: cut score / max cut score), and in ``game`` ``cut_distance`` (m),
    ``pre_points``, ``post_points``, ``acc_points``, ``cut_score`` (int64).
    Bombs (B, Nb): ``bomb_hit``, ``bomb_hit_frame``. Walls (B, M): ``wall_head_inside`` (any frame),
    ``wall_distance`` (mean head distance over frames in range, 0 inside, NaN never in range).
    Totals (B,): ``r_ts``, ``r_bomb``, ``r_obstacle``, ``reward``, ``n_opportunities``, ``n_good``,
    ``n_bad``, ``n_miss`` (miss + pending); ``game`` also ``score``, ``energy``, ``failed``,
    ``fail_time``, ``max_combo`` and ``max_score`` (perfect score of the simulated notes).
    """

    outcome: torch.Tensor
    hit_frame: torch.Tensor
    hit_time: torch.Tensor
    saber: torch.Tensor
    direction_ok: torch.Tensor
    speed_ok: torch.Tensor
    pre_rating: torch.Tensor
    post_rating: torch.Tensor
    swing: torch.Tensor
    bomb_hit: torch.Tensor
    bomb_hit_frame: torch.Tensor
    wall_head_inside: torch.Tensor
    wall_distance: torch.Tensor
    r_ts: torch.Tensor
    r_bomb: torch.Tensor
    r_obstacle: torch.Tensor
    reward: torch.Tensor
    n_opportunities: torch.Tensor
    n_good: torch.Tensor
    n_bad: torch.Tensor
    n_miss: torch.Tensor
    cut_distance: torch.Tensor | None = None
    pre_points: torch.Tensor | None = None
    post_points: torch.Tensor | None = None
    acc_points: torch.Tensor | None = None
    cut_score: torch.Tensor | None = None
    score: torch.Tensor | None = None
    energy: torch.Tensor | None = None
    failed: torch.Tensor | None = None
    fail_time: torch.Tensor | None = None
    max_combo: torch.Tensor | None = None
    max_score: int | None = None
    codes: torch.Tensor | None = field(default=None, repr=False)
    kstart: torch.Tensor | None = field(default=None, repr=False)

    @property
    def cut(self) -> torch.Tensor:
        """(B, N) notes cut (good or bad) in this call: OR it into the caller's dead mask."""
        return (self.outcome == S.GOOD) | (self.outcome == S.BAD)

    def to_numpy(self) -> dict[str, np.ndarray | int | None]:
        """Every field as numpy (host copy), for reports."""
        out: dict[str, np.ndarray | int | None] = {}
        for f in fields(self):
            v = getattr(self, f.name)
            out[f.name] = v.detach().cpu().numpy() if isinstance(v, torch.Tensor) else v
        return out


def _params(cfg: TorchSaberConfig) -> dict:
    return {
        "frame_dt": 1.0 / cfg.fps,
        "saber_length": cfg.saber_length,
        "n_kp": cfg.n_keypoints,
        "appear_lo": cfg.appear_dt[0],
        "appear_hi": cfg.appear_dt[1],
        "coll_lo": max(cfg.collide_dt[0], cfg.appear_dt[0]),
        "coll_hi": min(cfg.collide_dt[1], cfg.appear_dt[1]),
        "x_offset": cfg.x_offset,
        "far_offset": cfg.wall_far_offsets * cfg.x_offset,
        "follow_head": int(cfg.x_follows_head),
        "moving": int(cfg.moving_boxes),
        "good_shift": cfg.good_box_shift,
        "cos_tol": SW.cos_tolerance(cfg),
        "stab_ratio": cfg.stab_ratio,
        "min_speed": cfg.min_speed,
        "small_good": int(cfg.small_box_good),
        "rect": int(cfg.rect_sweep),
        "look": int(cfg.look_at_head),
    }


def window_start(obj_time: torch.Tensor, t0: torch.Tensor, cfg: TorchSaberConfig, n_frames: int) -> tuple[torch.Tensor, int]:
    """First frame (B, N) int32 and width W of each object's purview window (appear_dt), cut to the
    ``n_frames`` simulated frames (a 16-frame chunk needs 17 columns, not the 2.1 s window's 129).
    Uniform frames at ``cfg.fps`` from ``t0`` (B,)."""
    lo, hi = cfg.appear_dt
    width = int(math.ceil((hi - lo) * cfg.fps)) + 3
    k0 = torch.floor((obj_time.view(1, -1) - hi - t0.view(-1, 1)) * cfg.fps).to(torch.int32) - 1
    if width > n_frames:
        # frames kstart .. kstart + n_frames - 1 still cover every frame in [1, n_frames - 1]
        k0, width = k0.clamp(min=0), n_frames
    return k0.contiguous(), width


def window_start_times(obj_time: torch.Tensor, times: torch.Tensor, cfg: TorchSaberConfig) -> tuple[torch.Tensor, int]:
    """:func:`window_start` for arbitrary increasing frame times ``times`` (B, F) (one host sync)."""
    lo, hi = cfg.appear_dt
    B, F = times.shape
    q = obj_time.view(1, -1).expand(B, -1).contiguous()
    first = torch.searchsorted(times.contiguous(), q - hi) - 1
    last = torch.searchsorted(times.contiguous(), q - lo)
    width = int((last - first).max().item()) + 1 if q.numel() else 1
    return first.clamp(min=0).to(torch.int32).contiguous(), max(1, min(width, F))


def wall_windows(wall_f: torch.Tensor, times: torch.Tensor, cfg: TorchSaberConfig) -> tuple[torch.Tensor, int]:
    """First frame (B, M) int32 and width W of each wall's in-range frames (``appear_dt`` before its
    start to ``appear_dt`` after its end) for frame times ``times`` (B, F) (one host sync)."""
    lo, hi = cfg.appear_dt
    B, F = times.shape
    M = wall_f.shape[0]
    if M == 0:
        return torch.zeros((B, 0), dtype=torch.int32, device=times.device), 0
    t_w = wall_f[:, K.W_TIME].view(1, M).expand(B, M)
    end = t_w + wall_f[:, K.W_DUR].view(1, M)
    tc = times.contiguous()
    first = torch.searchsorted(tc, (t_w - hi).contiguous()) - 1
    last = torch.searchsorted(tc, (end - lo).contiguous())
    width = int((last - first).max().item()) + 1
    return first.clamp(min=0).to(torch.int32).contiguous(), max(1, min(width, F))


def _as_batch(pos: torch.Tensor, quat: torch.Tensor, device: torch.device) -> tuple[torch.Tensor, torch.Tensor]:
    pos = torch.as_tensor(pos).to(device=device, dtype=torch.float32)
    quat = torch.as_tensor(quat).to(device=device, dtype=torch.float32)
    if pos.dim() == 3:
        pos, quat = pos[None], quat[None]
    if pos.dim() != 4 or pos.shape[2:] != (3, 3) or quat.shape != pos.shape[:2] + (3, 4):
        raise ValueError(f"pos must be (B, F, 3, 3) and quat (B, F, 3, 4), got {tuple(pos.shape)}, {tuple(quat.shape)}")
    if pos.shape[1] < 2:
        raise ValueError("need at least 2 frames (one segment)")
    return pos.contiguous(), quat.contiguous()


def simulate(
    pos: torch.Tensor,
    quat: torch.Tensor,
    t0: float | torch.Tensor | None,
    objects: SimObjects,
    config: TorchSaberConfig | None = None,
    dead: torch.Tensor | None = None,
    backend: str = "warp",
    frame_times: torch.Tensor | None = None,
) -> SimResult:
    """Simulate B trajectories against ``objects`` and score them (see the module docstring).

    ``t0``: song time (s) of frame 0, a float shared by all or a (B,) tensor; frames are uniform at
    ``config.fps``. Alternatively ``frame_times`` (B, F) or (F,) float64 song times of every frame
    (strictly increasing; e.g. a replay's raw frames) and ``t0=None``: then every time-based rule
    (velocities, windows in seconds, the game's swing windows) uses them, while the ``torchsaber``
    swing windows stay counted in frames. ``dead``: (N,) or (B, N) bool, notes already cut earlier
    (never cut again, not counted as opportunities). ``config`` defaults to the one the objects were
    prepared with; geometry fields are baked into the objects, so pass a config that differs only in
    rule or window fields. ``backend``: ``"warp"`` (kernels) or ``"reference"`` (the plain torch
    implementation, for tests and benchmarks).
    """
    cfg = config or objects.config
    dev = objects.device
    pos, quat = _as_batch(pos, quat, dev)
    B, F = int(pos.shape[0]), int(pos.shape[1])
    N, Nb = objects.n_notes, objects.n_bombs
    uniform = frame_times is None
    if uniform:
        if t0 is None:
            raise ValueError("pass t0 (uniform frames) or frame_times")
        t0_abs = torch.as_tensor(t0, dtype=torch.float64).reshape(-1).to(dev).expand(B)
        times_abs = t0_abs.view(B, 1) + torch.arange(F, device=dev, dtype=torch.float64).view(1, F) / cfg.fps
    else:
        times_abs = torch.as_tensor(frame_times, dtype=torch.float64).to(dev)
        times_abs = times_abs.reshape(-1, F).expand(B, F)
        if F > 1 and not bool((times_abs[:, 1:] > times_abs[:, :-1]).all()):
            raise ValueError("frame_times must be strictly increasing")
        t0_abs = times_abs[:, 0]
    times = (times_abs - objects.t_ref).to(torch.float32).contiguous()
    t0_rel = times[:, 0].contiguous()
    if dead is None:
        dead_t = torch.zeros((B, N), dtype=torch.bool, device=dev)
    else:
        dead_t = torch.as_tensor(dead, device=dev).to(torch.bool)
        if N == 0:  # a window without notes: reshape(-1, 0) is ambiguous, and nothing can be dead
            dead_t = torch.zeros((B, 0), dtype=torch.bool, device=dev)
        elif dead_t.dim() == 1 or dead_t.shape[0] == 1:
            dead_t = dead_t.reshape(-1, N).expand(B, N)
        if dead_t.shape != (B, N):
            raise ValueError(f"dead must be (N,) or (B, N) = ({B}, {N}), got {tuple(dead_t.shape)}")
    dead_u8 = dead_t.to(torch.uint8).contiguous()
    params = HitParams.from_config(cfg)
    vel = SW.cut_velocity(pos, quat, cfg, None if uniform else times_abs)
    if cfg.speed_smoothing:
        hilt_s, u_s = SW.blade_frames(pos, quat)
        smooth = K.launch_smoothed_speed if backend == "warp" else R.smoothed_speed
        speed = smooth(hilt_s + cfg.saber_length * u_s, times, cfg.speed_up_rate, cfg.speed_down_rate, cfg.speed_cap)
    else:
        speed = vel.norm(dim=-1).contiguous()

    if uniform:
        kstart_n, width = window_start(objects.note_f[:, K.F_TIME], t0_rel, cfg, F)
        kstart_b, width_b = window_start(objects.bomb_f[:, K.F_TIME], t0_rel, cfg, F)
    else:
        kstart_n, width = window_start_times(objects.note_f[:, K.F_TIME], times, cfg)
        kstart_b, width_b = window_start_times(objects.bomb_f[:, K.F_TIME], times, cfg)
    no_dead_b = torch.zeros((B, Nb), dtype=torch.uint8, device=dev)
    if backend == "warp":
        hits = K.launch_object_hits
        walls = K.launch_wall_tests
    elif backend == "reference":
        hits = R.object_hits
        walls = R.wall_tests
    else:
        raise ValueError(f"backend must be 'warp' or 'reference', got {backend!r}")
    turn = None
    if cfg.is_game and cfg.look_at_head and cfg.note_turn and N:
        note_abs = torch.as_tensor(objects.note_time, dtype=torch.float64, device=dev)
        rot, t_k0, t_n = NT.note_rotations(pos[:, :, 0], times, objects.note_f, note_abs, cfg)
        turn = (torch.cat(NT.note_axes(rot), dim=-1).contiguous(), t_k0, t_n)
    codes = hits(pos, quat, vel, speed, times, objects.note_f, objects.note_i, dead_u8, kstart_n, width, params, turn)
    bcodes = hits(pos, quat, vel, speed, times, objects.bomb_f, objects.bomb_i, no_dead_b, kstart_b, width_b, params)
    kstart_w, width_w = wall_windows(objects.wall_f, times, cfg)
    wdist, winside = walls(pos, times, objects.wall_f, kstart_w, width_w, WallParams.from_config(cfg))

    note_t = objects.note_f[:, K.F_TIME]
    dt_last = note_t.view(1, N) - times[:, -1:].expand(B, 1)
    colour = objects.note_i[:, K.I_COLOUR]
    d = S.decide_notes(codes, kstart_n, dead_t, colour, dt_last, cfg)
    hit_frame = d["hit_frame"]
    good = d["outcome"] == S.GOOD
    hf = hit_frame.clamp(min=0)
    hit_time = torch.where(hit_frame >= 0, torch.gather(times_abs, 1, hf), torch.nan)

    hilt, u = SW.blade_frames(pos, quat)
    cut_dir = SW.cut_axes(objects.note_f[:, K.F_COS], objects.note_f[:, K.F_SIN])
    extra: dict = {}
    if cfg.is_game:
        # note centre at the cut frame (game placement: jump arc, x toward the head)
        dt_cut = note_t.view(1, N) - torch.gather(times, 1, hf)
        head_x = torch.gather(pos[:, :, 0, 0], 1, hf) if cfg.x_follows_head else torch.zeros_like(dt_cut)
        head_x = head_x * R.head_weight(dt_cut, objects.note_f[:, K.F_RT].view(1, N))
        cx = dt_cut * objects.note_f[:, K.F_NJS].view(1, N) + cfg.x_offset + head_x
        cz = objects.note_f[:, K.F_Z].view(1, N) - 0.5 * objects.note_f[:, K.F_G].view(1, N) * dt_cut * dt_cut
        cy = objects.note_f[:, K.F_Y].view(1, N).expand(B, N)
        centre = torch.stack([cx, cy, cz], dim=-1)
        fwd = None
        if cfg.look_at_head:
            # the note's forward axis as the kernel turns it: from the head (height pulled 80 % toward
            # the note's) to the note
            head = torch.gather(pos[:, :, 0], 1, hf[..., None].expand(B, N, 3))
            # frozen from the hit time on, as in the kernel
            late = (dt_cut < 0)[..., None]
            hit_pos = torch.stack([cfg.x_offset + torch.gather(pos[:, :, 0, 0], 1, hf), cy, objects.note_f[:, K.F_Z].view(1, N).expand(B, N)], dim=-1)
            look_at = torch.where(late, hit_pos, centre)
            eye = torch.stack([head[..., 0], head[..., 1], head[..., 2] + 0.8 * (look_at[..., 2] - head[..., 2])], dim=-1)
            fwd = look_at - eye
            fwd = fwd / fwd.norm(dim=-1, keepdim=True).clamp_min(1e-9)
            if turn is not None:
                ax, t_k0, t_n = turn
                i = torch.minimum((hf - t_k0.long()).clamp(min=0), (t_n.long() - 1).clamp(min=0)).clamp(max=ax.shape[2] - 1)
                fwd_turn = torch.gather(ax, 2, i[..., None, None].expand(B, N, 1, 9))[:, :, 0, 0:3]
                fwd = torch.where((t_n > 0)[..., None], fwd_turn, fwd)
        pre, post, dist = SW.game_ratings(hilt, u, hit_frame, d["saber"], centre, times, cfg, note_forward=fwd)
        pts = S.cut_points(objects.scoring_t, pre, post, dist, good, cfg)
        maxcut = S._table(dev)[objects.scoring_t.clamp(0, 12)].sum(-1).view(1, N)
        swing = torch.where(good & (maxcut > 0), pts["cut_score"].float() / maxcut.clamp(min=1).float(), 0.0)
        extra.update(cut_distance=dist, **pts)
    else:
        good_frame = torch.where(good, hit_frame, -1)
        pre, post, swing = SW.torchsaber_swing(u, good_frame, colour.clamp(0, 1), cut_dir, note_t, times, cfg)

    alive_appeared = d["appeared"] & ~dead_t
    n_opp = alive_appeared.sum(-1)
    r_ts = swing.sum(-1) / n_opp.clamp(min=1)

    # bombs: frame-weighted hit ratio, as the released code
    b_app = (bcodes & K.BIT_APPEAR) != 0
    b_hitf = (bcodes & (K.BIT_BAD0 | K.BIT_BAD1)) != 0
    r_bomb = b_hitf.sum((-1, -2)).float() / (b_app.sum((-1, -2)).float() + 1e-7)
    Wb = bcodes.shape[-1]
    first_b = torch.where(b_hitf, torch.arange(Wb, device=dev), Wb).amin(-1) if Wb else torch.zeros((B, Nb), device=dev, dtype=torch.long)
    bomb_hit = b_hitf.any(-1)
    bomb_hit_frame = torch.where(bomb_hit, kstart_b.long() + first_b, -1)

    # walls: mean over frames of the mean over in-range walls; default when no wall is in range.
    # The kernel covers each wall's own frames (B, M, W); per-frame sums are scattered back to (B, F).
    in_range = ~torch.isnan(wdist)
    wsum = torch.where(in_range, wdist, 0.0)
    M, Ww = wdist.shape[1], wdist.shape[2]
    kw = (kstart_w.long()[..., None] + torch.arange(Ww, device=dev)).clamp(0, F - 1).reshape(B, M * Ww)
    frame_sum = torch.zeros((B, F), dtype=wsum.dtype, device=dev).scatter_add_(1, kw, wsum.reshape(B, -1))
    frame_cnt = torch.zeros((B, F), dtype=torch.long, device=dev).scatter_add_(1, kw, in_range.reshape(B, -1).long())
    frame_inside = torch.zeros((B, F), dtype=torch.long, device=dev).scatter_add_(1, kw, winside.reshape(B, -1).long()) > 0
    has_wall = frame_cnt > 0
    per_frame = frame_sum / frame_cnt.clamp(min=1)
    r_obs = torch.where(has_wall, per_frame, 0.0).sum(1) / has_wall.sum(1).clamp(min=1)
    r_obs = torch.where(has_wall.any(1), r_obs, torch.full_like(r_obs, cfg.obstacle_default))
    wall_inside_any = winside.any(-1) if winside.numel() else torch.zeros(wdist.shape[:2], dtype=torch.bool, device=dev)
    n_frames_in = in_range.sum(-1)
    wall_distance = torch.where(n_frames_in > 0, wsum.sum(-1) / n_frames_in.clamp(min=1), torch.nan)

    reward = cfg.reward_constant + r_ts - cfg.lambda_bomb * r_bomb + cfg.lambda_obstacle * r_obs
    res = SimResult(
        outcome=d["outcome"],
        hit_frame=hit_frame,
        hit_time=hit_time,
        saber=d["saber"],
        direction_ok=d["direction_ok"],
        speed_ok=d["speed_ok"],
        pre_rating=pre,
        post_rating=post,
        swing=swing,
        bomb_hit=bomb_hit,
        bomb_hit_frame=bomb_hit_frame,
        wall_head_inside=wall_inside_any.bool(),
        wall_distance=wall_distance,
        r_ts=r_ts,
        r_bomb=r_bomb,
        r_obstacle=r_obs,
        reward=reward,
        n_opportunities=n_opp,
        n_good=good.sum(-1),
        n_bad=(d["outcome"] == S.BAD).sum(-1),
        n_miss=S.missed(d["outcome"]).sum(-1),
        codes=codes,
        kstart=kstart_n,
        **extra,
    )
    if cfg.is_game:
        bomb_t = torch.where(bomb_hit, torch.gather(times_abs, 1, bomb_hit_frame.clamp(min=0)), torch.nan)
        tot = S.game_totals(
            res.outcome.cpu().numpy(),
            hit_time.cpu().numpy(),
            objects.note_time,
            res.cut_score.cpu().numpy(),
            objects.note_kind == 1,
            bomb_t.cpu().numpy(),
            frame_inside.cpu().numpy(),
            times_abs.cpu().numpy(),
            cfg,
        )
        for k, v in tot.items():
            setattr(res, k, torch.as_tensor(v).to(dev))
        res.max_score = int(max_score(objects.note_time, objects.note_scoring)) if N else 0
    return res


def score_motion(
    motion: Motion3p,
    difficulty: Difficulty,
    config: TorchSaberConfig,
    objects: SimObjects | None = None,
    backend: str = "warp",
) -> SimResult:
    """Simulate one whole :class:`Motion3p` against a difficulty (B = 1).

    ``motion.fps`` must equal ``config.fps``. ``objects`` may be passed to reuse a placement.
    """
    if abs(motion.fps - config.fps) > 1e-9:
        raise ValueError(f"motion is at {motion.fps} fps but the config simulates {config.fps} fps")
    objs = objects or prepare_objects(difficulty, config)
    t_end = motion.t0 + (len(motion) - 1) / motion.fps
    objs = objs.window(motion.t0, t_end)
    return simulate(torch.from_numpy(motion.pos), torch.from_numpy(motion.quat), motion.t0, objs, config, backend=backend)


def play_scores(motion: Motion3p, difficulty: Difficulty, player_height_m: float) -> tuple[float, float]:
    """``(r_TS, score fraction)`` of one whole motion: TorchSaber's score under the ``torchsaber``
    rules, and the game rules' score divided by the difficulty's maximum (0 for a failed play, as
    the game scores it), both for a player of height setting ``player_height_m`` (metres)."""
    from dataclasses import replace

    from robosaber.torchsaber.config import TorchSaberConfig

    ts = score_motion(motion, difficulty, replace(TorchSaberConfig.torchsaber(), player_height=player_height_m)).to_numpy()
    g = score_motion(motion, difficulty, replace(TorchSaberConfig.game(), player_height=player_height_m)).to_numpy()
    return float(np.asarray(ts["r_ts"])[0]), float(np.asarray(g["score"])[0]) / max(int(g["max_score"] or 0), 1)

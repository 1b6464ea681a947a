"""Public API: simulate a batch of 3p trajectories against a map window and score it.

Typical use::

    cfg = rule_set("torchsaber", device="cuda")               # or "game", "torchsaber_paper"
    objs = prepare_objects(difficulty, cfg)                    # once per map
    res = simulate(pos, quat, t0, objs.window(t_a, t_b), cfg, dead=dead[:, w.note_slice])
    res.reward                                                 # (B,) eq. 8 candidate score

``pos`` (B, F, 3, 3) metres and ``quat`` (B, F, 3, 4) (x, y, z, w) are head / left / right poses in
the TorchSaber frame (+x forward, +y left, +z up) at ``cfg.fps``; frame ``k`` of trajectory ``b`` is at
song time ``t0[b] + k / fps``. Frame 0 is history only: cuts happen on the segments ``k-1 -> k``,
``k >= 1`` (pass the last executed frame first when simulating a continuation). All outputs are torch
tensors on the input device; the ``torchsaber`` path never leaves the device. The ``game`` totals
(multiplier, energy) run on the host with one copy of the per-note results.

:func:`simulate` is a list of steps: frame times and the dead mask, cut velocities and blade speeds,
the game's note turn, the note / bomb / wall collision tests (Warp kernels or the torch reference),
per-note decisions, swing scores by rule family (:data:`RULE_FAMILIES`), bomb and wall results,
eq. 8, and the family's totals.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field, fields

import numpy as np
import torch

from robosaber.game.objects import Difficulty
from robosaber.game.scoring import max_score
from robosaber.motion.types import Motion3p
from robosaber.torchsaber import kernels as K
from robosaber.torchsaber import note_turn as NT
from robosaber.torchsaber import placement as P
from robosaber.torchsaber import reference as R
from robosaber.torchsaber import score as S
from robosaber.torchsaber import swing as SW
from robosaber.torchsaber.config import TorchSaberConfig
from robosaber.torchsaber.objects import SimObjects, prepare_objects
from robosaber.torchsaber.params import HitParams, WallParams
from robosaber.torchsaber.warp_setup import cpu_compiler_available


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


def window_start(obj_time: torch.Tensor, t0: torch.Tensor, cfg: TorchSaberConfig, n_frames: int) -> tuple[torch.Tensor, int]:
    """First frame (B, N) int32 and width W of each object's purview window (appear_dt), cut to the
    ``n_frames`` simulated frames (a 16-frame chunk needs 17 columns, not the 2.1 s window's 129).
    Uniform frames at ``cfg.fps`` from ``t0`` (B,)."""
    lo, hi = cfg.appear_dt
    width = math.ceil((hi - lo) * cfg.fps) + 3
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
    approach_head: torch.Tensor | None = None,
) -> SimResult:
    """Simulate B trajectories against ``objects`` and score them (see the module docstring).

    ``t0``: song time (s) of frame 0, a float shared by all or a (B,) tensor; frames are uniform at
    ``config.fps``. Alternatively ``frame_times`` (B, F) or (F,) float64 song times of every frame
    (strictly increasing; e.g. a replay's raw frames) and ``t0=None``: then every time-based rule
    (velocities, windows in seconds, the game's swing windows) uses them, while the ``torchsaber``
    swing windows stay counted in frames. ``dead``: (N,) or (B, N) bool, notes already cut earlier
    (never cut again, not counted as opportunities). ``config`` defaults to the one the objects were
    prepared with; geometry fields are baked into the objects, so pass a config that differs only in
    rule or window fields. ``approach_head`` (H, 3) or (B, H, 3): head positions (m, TorchSaber
    frame) of the ``H`` uniform frames just before frame 0, used only by the game's note-turn
    recurrence (``look_at_head`` with ``note_turn``), which needs each note's whole approach: a
    window of a longer motion (one chunk after the frames already played) then turns its notes as
    the whole motion does; without it, a note whose jump began before frame 0 takes the plain turn.
    ``backend``: ``"warp"`` (kernels) or ``"reference"`` (the plain torch
    implementation, for tests and benchmarks). Warp kernels on CPU tensors need Warp's CPU compiler;
    a Warp build without it (some CUDA-only installs) runs the reference tests there instead, with
    one warning, rather than failing mid-run.
    """
    cfg = config or objects.config
    if backend == "warp" and not _warp_runs_on(objects.device):
        backend = "reference"
    tests = _backend(backend)
    fr = _frames(pos, quat, t0, frame_times, objects, cfg)
    dead_t = _dead_mask(dead, fr.B, objects.n_notes, objects.device)
    vel, speed = _cut_kinematics(fr, cfg, tests.smoothed_speed)
    turn = _note_turn(fr, objects, cfg, approach_head)
    hits = _collisions(fr, vel, speed, objects, dead_t, turn, cfg, tests)
    notes = _decide_notes(hits, fr, objects, dead_t, cfg)
    family = RULE_FAMILIES[cfg.rules]
    swing = family.swing(fr, objects, notes, turn, cfg)
    walls = _wall_results(hits, fr.F, cfg)
    res = _result(notes, swing, _bomb_results(hits), walls, dead_t, hits, cfg)  # eq. 8
    if family.totals is not None:  # the game's score, energy and fail state
        family.totals(res, fr, objects, walls["frame_inside"], cfg)
    return res


# ------------------------------------------------------------------------------------ the steps
@dataclass(frozen=True)
class _Backend:
    """The collision tests of one backend (kernels or the torch reference), same signatures."""

    object_hits: Callable[..., torch.Tensor]
    wall_tests: Callable[..., tuple[torch.Tensor, torch.Tensor]]
    smoothed_speed: Callable[..., torch.Tensor]


def _warp_runs_on(device: torch.device) -> bool:
    """Whether Warp kernels can launch on ``device`` (CPU ones need Warp's CPU compiler)."""
    return device.type != "cpu" or cpu_compiler_available()


def _backend(name: str) -> _Backend:
    # looked up on every call, not stored: benchmarks swap torch.compile'd reference functions in
    if name == "warp":
        return _Backend(K.launch_object_hits, K.launch_wall_tests, K.launch_smoothed_speed)
    if name == "reference":
        return _Backend(R.object_hits, R.wall_tests, R.smoothed_speed)
    raise ValueError(f"backend must be 'warp' or 'reference', got {name!r}")


@dataclass(frozen=True)
class _Frames:
    """One call's frames on the objects' device: poses (B, F, 3, 3) m / (B, F, 3, 4), song times
    ``times_abs`` (B, F) float64 s, the same relative to the objects' ``t_ref`` as ``times`` float32
    (what the kernels read), and whether they are uniform at ``cfg.fps``."""

    pos: torch.Tensor
    quat: torch.Tensor
    times_abs: torch.Tensor
    times: torch.Tensor
    uniform: bool

    @property
    def B(self) -> int:
        return int(self.pos.shape[0])

    @property
    def F(self) -> int:
        return int(self.pos.shape[1])


def _frames(
    pos: torch.Tensor, quat: torch.Tensor, t0: float | torch.Tensor | None, frame_times: torch.Tensor | None,
    objects: SimObjects, cfg: TorchSaberConfig,
) -> _Frames:
    """Poses as a batch and every frame's time, from ``t0`` (uniform frames) or ``frame_times``."""
    dev = objects.device
    pos, quat = _as_batch(pos, quat, dev)
    B, F = int(pos.shape[0]), int(pos.shape[1])
    if frame_times is None:
        if t0 is None:
            raise ValueError("pass t0 (uniform frames) or frame_times")
        t0_abs = torch.as_tensor(t0, dtype=torch.float64).reshape(-1).to(dev).expand(B)
        times_abs = t0_abs.view(B, 1) + torch.arange(F, device=dev, dtype=torch.float64).view(1, F) / cfg.fps
    else:
        times_abs = torch.as_tensor(frame_times, dtype=torch.float64).to(dev)
        times_abs = times_abs.reshape(-1, F).expand(B, F)
        if F > 1 and not bool((times_abs[:, 1:] > times_abs[:, :-1]).all()):
            raise ValueError("frame_times must be strictly increasing")
    times = (times_abs - objects.t_ref).to(torch.float32).contiguous()
    return _Frames(pos, quat, times_abs, times, frame_times is None)


def _dead_mask(dead: torch.Tensor | None, B: int, N: int, dev: torch.device) -> torch.Tensor:
    """The (B, N) bool mask of notes cut before this call, from (N,), (1, N) or (B, N)."""
    if dead is None:
        return torch.zeros((B, N), dtype=torch.bool, device=dev)
    dead_t = torch.as_tensor(dead, device=dev).to(torch.bool)
    if N == 0:  # a window without notes: reshape(-1, 0) is ambiguous, and nothing can be dead
        return torch.zeros((B, 0), dtype=torch.bool, device=dev)
    if dead_t.dim() == 1 or dead_t.shape[0] == 1:
        dead_t = dead_t.reshape(-1, N).expand(B, N)
    if dead_t.shape != (B, N):
        raise ValueError(f"dead must be (N,) or (B, N) = ({B}, {N}), got {tuple(dead_t.shape)}")
    return dead_t


def _cut_kinematics(fr: _Frames, cfg: TorchSaberConfig, smoothed_speed: Callable[..., torch.Tensor]) -> tuple[torch.Tensor, torch.Tensor]:
    """Cut velocity (B, F, 2, 3) m/s of both sabers' tips and the blade speed (B, F, 2) m/s the
    speed gate reads (the game's smoothed blade speed with ``speed_smoothing``, else the velocity's norm)."""
    vel = SW.cut_velocity(fr.pos, fr.quat, cfg, None if fr.uniform else fr.times_abs)
    if not cfg.speed_smoothing:
        return vel, vel.norm(dim=-1).contiguous()
    hilt, u = SW.blade_frames(fr.pos, fr.quat)
    return vel, smoothed_speed(hilt + cfg.saber_length * u, fr.times, cfg.speed_up_rate, cfg.speed_down_rate, cfg.speed_cap)


def _windows(obj_time: torch.Tensor, fr: _Frames, cfg: TorchSaberConfig) -> tuple[torch.Tensor, int]:
    """First frame (B, n) and width of each object's purview window on these frames."""
    if fr.uniform:
        return window_start(obj_time, fr.times[:, 0].contiguous(), cfg, fr.F)
    return window_start_times(obj_time, fr.times, cfg)


def _note_turn(
    fr: _Frames, objects: SimObjects, cfg: TorchSaberConfig, approach_head: torch.Tensor | None = None
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor] | None:
    """The notes' own axes over their approach from the game's rotation recurrence (``look_at_head``
    with ``note_turn``): ``(axes (B, N, S, 9), k0 (B, N), n (B, N))``, see :func:`robosaber.
    torchsaber.kernels.launch_object_hits`; ``None`` without it. With ``approach_head`` (see
    :func:`simulate`) the recurrence runs over those frames and then ``fr``'s; ``k0`` counts from
    ``fr``'s frame 0 (negative: the jump began in the approach frames)."""
    if not (cfg.look_at_head and cfg.note_turn and objects.n_notes):
        return None
    note_abs = torch.as_tensor(objects.note_time, dtype=torch.float64, device=objects.device)
    impl = "warp" if _warp_runs_on(objects.device) else "torch"
    head, times, h = fr.pos[:, :, 0], fr.times, 0
    if approach_head is not None and approach_head.shape[-2] > 0:
        if not fr.uniform:
            raise ValueError("approach_head needs uniform frames (t0, not frame_times)")
        ah = approach_head.to(device=head.device, dtype=head.dtype)
        ah = (ah if ah.dim() == 3 else ah[None]).expand(fr.B, -1, 3)
        h = int(ah.shape[1])
        back = torch.arange(-h, 0, device=head.device, dtype=torch.float64) / cfg.fps  # (H,) s before frame 0
        t_back = (fr.times_abs[:, :1] + back[None] - objects.t_ref).to(torch.float32)
        head, times = torch.cat([ah, head], dim=1), torch.cat([t_back, times], dim=1).contiguous()
    rot, k0, n = NT.note_rotations(head.contiguous(), times, objects.note_f, note_abs, cfg, impl=impl)
    if h:
        rot, k0, n = _turn_from_frame0(rot, k0.long() - h, n.long())
    return torch.cat(NT.note_axes(rot), dim=-1).contiguous(), k0, n


def _turn_from_frame0(rot: torch.Tensor, k0: torch.Tensor, n: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """The recurrence ``(rot (B, N, S, 4), k0 (B, N), n (B, N))`` from frame 0 on only: the steps
    on approach frames (``k0 < 0``) are never looked up (the collision tests and swing ratings read
    frames >= 0), and turning them into axes was most of a chunk's cost. Same lookups as before:
    frame ``k`` >= 0 reads step ``min(k - k0, n - 1)``."""
    skip = torch.where(n > 0, (-k0).clamp(min=0), 0)
    skip = torch.minimum(skip, (n - 1).clamp(min=0))  # a jump over before frame 0 keeps its last step
    n_new = torch.where(n > 0, n - skip, 0)
    s_new = max(int(n_new.max()), 1) if n_new.numel() else 1
    j = torch.arange(s_new, device=rot.device).view(1, 1, s_new)
    idx = torch.minimum(skip[..., None] + j, (n[..., None] - 1).clamp(min=0)).clamp(max=rot.shape[2] - 1)
    out = torch.gather(rot, 2, idx[..., None].expand(*idx.shape, 4))
    return out.contiguous(), (k0 + skip).to(torch.int32).contiguous(), n_new.to(torch.int32).contiguous()


@dataclass(frozen=True)
class _Hits:
    """The collision tests' raw results: per-(trajectory, object, window frame) bit sets of notes
    and bombs with their windows' first frames, and per-(trajectory, wall, window frame) head
    distances (m, NaN out of range) and inside flags."""

    codes: torch.Tensor
    kstart: torch.Tensor
    bomb_codes: torch.Tensor
    bomb_kstart: torch.Tensor
    wall_dist: torch.Tensor
    wall_inside: torch.Tensor
    wall_kstart: torch.Tensor


def _collisions(
    fr: _Frames, vel: torch.Tensor, speed: torch.Tensor, objects: SimObjects, dead: torch.Tensor,
    turn: tuple[torch.Tensor, torch.Tensor, torch.Tensor] | None, cfg: TorchSaberConfig, tests: _Backend,
) -> _Hits:
    """Run the note, bomb and wall tests of ``tests`` on the frames' windows."""
    params = HitParams.from_config(cfg)
    no_dead_b = torch.zeros((fr.B, objects.n_bombs), dtype=torch.uint8, device=objects.device)
    kstart_n, width_n = _windows(objects.note_f[:, K.F_TIME], fr, cfg)
    kstart_b, width_b = _windows(objects.bomb_f[:, K.F_TIME], fr, cfg)
    kstart_w, width_w = wall_windows(objects.wall_f, fr.times, cfg)
    dead_u8 = dead.to(torch.uint8).contiguous()
    args = (fr.pos, fr.quat, vel, speed, fr.times)
    codes = tests.object_hits(*args, objects.note_f, objects.note_i, dead_u8, kstart_n, width_n, params, turn)
    bcodes = tests.object_hits(*args, objects.bomb_f, objects.bomb_i, no_dead_b, kstart_b, width_b, params)
    wdist, winside = tests.wall_tests(fr.pos, fr.times, objects.wall_f, kstart_w, width_w, WallParams.from_config(cfg))
    return _Hits(codes, kstart_n, bcodes, kstart_b, wdist, winside, kstart_w)


def _decide_notes(hits: _Hits, fr: _Frames, objects: SimObjects, dead: torch.Tensor, cfg: TorchSaberConfig) -> dict[str, torch.Tensor]:
    """:func:`robosaber.torchsaber.score.decide_notes` plus ``hit_time`` (B, N) song seconds (NaN: none)."""
    N = objects.n_notes
    dt_last = objects.note_f[:, K.F_TIME].view(1, N) - fr.times[:, -1:].expand(fr.B, 1)
    d = S.decide_notes(hits.codes, hits.kstart, dead, objects.note_i[:, K.I_COLOUR], dt_last, cfg)
    hf = d["hit_frame"].clamp(min=0)
    d["hit_time"] = torch.where(d["hit_frame"] >= 0, torch.gather(fr.times_abs, 1, hf), torch.nan)
    return d


# ------------------------------------------------------------------- swing scores by rule family
@dataclass(frozen=True)
class _Swing:
    """Per-note swing results (B, N): the pre and post terms or ratings, the swing score, and the
    family's extra :class:`SimResult` fields."""

    pre: torch.Tensor
    post: torch.Tensor
    swing: torch.Tensor
    extra: dict[str, torch.Tensor]


def _swing_torchsaber(fr: _Frames, objects: SimObjects, notes: dict, turn, cfg: TorchSaberConfig) -> _Swing:
    """The released code's swing score of good cuts (:func:`robosaber.torchsaber.swing.torchsaber_swing`)."""
    _, u = SW.blade_frames(fr.pos, fr.quat)
    cut_dir = SW.cut_axes(objects.note_f[:, K.F_COS], objects.note_f[:, K.F_SIN])
    good_frame = torch.where(notes["outcome"] == S.GOOD, notes["hit_frame"], -1)
    colour = objects.note_i[:, K.I_COLOUR].clamp(0, 1)
    pre, post, swing = SW.torchsaber_swing(u, good_frame, colour, cut_dir, objects.note_f[:, K.F_TIME], fr.times, cfg)
    return _Swing(pre, post, swing, {})


def _note_at_cut(
    fr: _Frames, objects: SimObjects, hit_frame: torch.Tensor, turn, cfg: TorchSaberConfig
) -> tuple[torch.Tensor, torch.Tensor | None]:
    """Centre (B, N, 3) m and forward axis (B, N, 3, ``None`` without ``look_at_head``) of each
    note on its cut frame, by the kernels' placement and look-at rules (:mod:`.placement`)."""
    B, N = hit_frame.shape
    hf = hit_frame.clamp(min=0)
    dt_cut = objects.note_f[:, K.F_TIME].view(1, N) - torch.gather(fr.times, 1, hf)
    head = torch.gather(fr.pos[:, :, 0], 1, hf[..., None].expand(B, N, 3))
    head_x = head[..., 0] if cfg.x_follows_head else torch.zeros_like(dt_cut)
    place = P.NotePlacement.of(objects.note_f, 1, N)
    centre = P.note_centre(place, dt_cut, cfg.x_offset, head_x)
    if not cfg.look_at_head:
        return centre, None
    return centre, P.note_axes(place, dt_cut, head, cfg.x_offset, head_x, True, turn, hf)[0]


def _swing_game(fr: _Frames, objects: SimObjects, notes: dict, turn, cfg: TorchSaberConfig) -> _Swing:
    """The game's cut ratings, points and cut score of good cuts; swing = cut score / its maximum."""
    hilt, u = SW.blade_frames(fr.pos, fr.quat)
    centre, fwd = _note_at_cut(fr, objects, notes["hit_frame"], turn, cfg)
    pre, post, dist = SW.game_ratings(hilt, u, notes["hit_frame"], notes["saber"], centre, fr.times, cfg, note_forward=fwd)
    good = notes["outcome"] == S.GOOD
    pts = S.cut_points(objects.scoring_t, pre, post, dist, good, cfg)
    maxcut = S._table(objects.device)[objects.scoring_t.clamp(0, 12)].sum(-1).view(1, objects.n_notes)
    swing = torch.where(good & (maxcut > 0), pts["cut_score"].float() / maxcut.clamp(min=1).float(), 0.0)
    return _Swing(pre, post, swing, {"cut_distance": dist, **pts})


def _game_totals(res: SimResult, fr: _Frames, objects: SimObjects, frame_inside: torch.Tensor, cfg: TorchSaberConfig) -> None:
    """The game's score (combo multiplier), energy and fail state per trajectory, on the host
    (:func:`robosaber.torchsaber.score.game_totals`; ``frame_inside`` (B, F): the head inside any
    wall), written into ``res``."""
    dev = objects.device
    bomb_t = torch.where(res.bomb_hit, torch.gather(fr.times_abs, 1, res.bomb_hit_frame.clamp(min=0)), torch.nan)
    tot = S.game_totals(
        res.outcome.cpu().numpy(),
        res.hit_time.cpu().numpy(),
        objects.note_time,
        res.cut_score.cpu().numpy(),
        objects.note_kind == 1,
        bomb_t.cpu().numpy(),
        frame_inside.cpu().numpy(),
        fr.times_abs.cpu().numpy(),
        cfg,
    )
    for k, v in tot.items():
        setattr(res, k, torch.as_tensor(v).to(dev))
    res.max_score = int(max_score(objects.note_time, objects.note_scoring)) if objects.n_notes else 0


@dataclass(frozen=True)
class RuleFamily:
    """How a scoring family (``TorchSaberConfig.rules``) turns decided notes into scores: ``swing``
    per note, then optional ``totals`` per trajectory beyond eq. 8 (score, energy, fail)."""

    swing: Callable[[_Frames, SimObjects, dict, object, TorchSaberConfig], _Swing]
    totals: Callable[[SimResult, _Frames, SimObjects, torch.Tensor, TorchSaberConfig], None] | None


RULE_FAMILIES: dict[str, RuleFamily] = {
    "torchsaber": RuleFamily(_swing_torchsaber, None),
    "game": RuleFamily(_swing_game, _game_totals),
}


# ------------------------------------------------------------------------- bombs, walls, totals
def _bomb_results(hits: _Hits) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """``r_bomb`` (B,): the frame-weighted hit ratio, as the released code; ``bomb_hit`` (B, Nb) and
    the first hit frame (-1: none)."""
    bcodes = hits.bomb_codes
    B, Nb, Wb = bcodes.shape
    appeared = (bcodes & K.BIT_APPEAR) != 0
    hit_f = (bcodes & (K.BIT_BAD0 | K.BIT_BAD1)) != 0
    r_bomb = hit_f.sum((-1, -2)).float() / (appeared.sum((-1, -2)).float() + 1e-7)
    dev = bcodes.device
    first = torch.where(hit_f, torch.arange(Wb, device=dev), Wb).amin(-1) if Wb else torch.zeros((B, Nb), device=dev, dtype=torch.long)
    bomb_hit = hit_f.any(-1)
    return r_bomb, bomb_hit, torch.where(bomb_hit, hits.bomb_kstart.long() + first, -1)


def _wall_results(hits: _Hits, F: int, cfg: TorchSaberConfig) -> dict[str, torch.Tensor]:
    """``r_obstacle`` (B,): mean over frames of the mean head distance (m) over the walls in range
    (``obstacle_default`` when none ever is); per wall ``wall_head_inside`` (any frame) and the
    mean ``wall_distance`` (NaN never in range); per frame ``inside`` any wall (B, F)."""
    wdist, winside = hits.wall_dist, hits.wall_inside
    B, M, Ww = wdist.shape
    dev = wdist.device
    in_range = ~torch.isnan(wdist)
    wsum = torch.where(in_range, wdist, 0.0)
    # the kernel covers each wall's own frames (B, M, W); per-frame sums are scattered back to (B, F)
    kw = (hits.wall_kstart.long()[..., None] + torch.arange(Ww, device=dev)).clamp(0, F - 1).reshape(B, M * Ww)
    frame_sum = torch.zeros((B, F), dtype=wsum.dtype, device=dev).scatter_add_(1, kw, wsum.reshape(B, -1))
    frame_cnt = torch.zeros((B, F), dtype=torch.long, device=dev).scatter_add_(1, kw, in_range.reshape(B, -1).long())
    frame_inside = torch.zeros((B, F), dtype=torch.long, device=dev).scatter_add_(1, kw, winside.reshape(B, -1).long()) > 0
    has_wall = frame_cnt > 0
    per_frame = frame_sum / frame_cnt.clamp(min=1)
    r_obs = torch.where(has_wall, per_frame, 0.0).sum(1) / has_wall.sum(1).clamp(min=1)
    r_obs = torch.where(has_wall.any(1), r_obs, torch.full_like(r_obs, cfg.obstacle_default))
    inside_any = winside.any(-1) if winside.numel() else torch.zeros((B, M), dtype=torch.bool, device=dev)
    n_frames_in = in_range.sum(-1)
    distance = torch.where(n_frames_in > 0, wsum.sum(-1) / n_frames_in.clamp(min=1), torch.nan)
    return {"r_obstacle": r_obs, "inside_any": inside_any.bool(), "distance": distance, "frame_inside": frame_inside}


def _result(
    notes: dict, swing: _Swing, bombs: tuple[torch.Tensor, torch.Tensor, torch.Tensor], walls: dict[str, torch.Tensor],
    dead: torch.Tensor, hits: _Hits, cfg: TorchSaberConfig,
) -> SimResult:
    """The :class:`SimResult` with eq. 8: ``reward = c + r_TS - lambda_bomb r_bomb + lambda_obstacle
    r_obstacle``, ``r_TS`` the swing scores summed over the notes that appeared alive."""
    n_opp = (notes["appeared"] & ~dead).sum(-1)
    r_ts = swing.swing.sum(-1) / n_opp.clamp(min=1)
    r_bomb, bomb_hit, bomb_hit_frame = bombs
    reward = cfg.reward_constant + r_ts - cfg.lambda_bomb * r_bomb + cfg.lambda_obstacle * walls["r_obstacle"]
    return SimResult(
        outcome=notes["outcome"],
        hit_frame=notes["hit_frame"],
        hit_time=notes["hit_time"],
        saber=notes["saber"],
        direction_ok=notes["direction_ok"],
        speed_ok=notes["speed_ok"],
        pre_rating=swing.pre,
        post_rating=swing.post,
        swing=swing.swing,
        bomb_hit=bomb_hit,
        bomb_hit_frame=bomb_hit_frame,
        wall_head_inside=walls["inside_any"],
        wall_distance=walls["distance"],
        r_ts=r_ts,
        r_bomb=r_bomb,
        r_obstacle=walls["r_obstacle"],
        reward=reward,
        n_opportunities=n_opp,
        n_good=(notes["outcome"] == S.GOOD).sum(-1),
        n_bad=(notes["outcome"] == S.BAD).sum(-1),
        n_miss=S.missed(notes["outcome"]).sum(-1),
        codes=hits.codes,
        kstart=hits.kstart,
        **swing.extra,
    )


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

"""From per-frame collision bit sets to per-note outcomes, points and per-trajectory totals.

Outcome codes (``SimResult.outcome``): 0 not appeared, 1 good cut, 2 bad cut, 3 miss (the note left
its cuttable window uncut), 4 pending (appeared, uncut, still cuttable after the last frame), 5 dead
(cut in an earlier call, per the caller's mask). The released TorchSaber counts pending notes as
misses (``n_miss`` includes both).
"""

from __future__ import annotations

import numpy as np
import torch

from robosaber.game.scoring import SCORE_DEFS, ComboMultiplier
from robosaber.torchsaber import kernels as K
from robosaber.torchsaber.config import TorchSaberConfig

NONE, GOOD, BAD, MISS, PENDING, DEAD = 0, 1, 2, 3, 4, 5
OUTCOME_NAMES = ("none", "good", "bad", "miss", "pending", "dead")
#: A decided note as the player sees it: a pending (never cut) note is a miss, as the released
#: TorchSaber counts it; notes not appeared or dead have no label.
PLAYER_OUTCOMES = {GOOD: "good", BAD: "bad", MISS: "miss", PENDING: "miss"}


def missed(outcome):
    """Notes the player failed: a miss, or still pending (never cut) at the end; torch or numpy."""
    return (outcome == MISS) | (outcome == PENDING)


def decide_notes(
    codes: torch.Tensor,
    kstart: torch.Tensor,
    dead: torch.Tensor,
    colour: torch.Tensor,
    dt_last: torch.Tensor,
    cfg: TorchSaberConfig,
) -> dict[str, torch.Tensor]:
    """Per-note decisions from the kernel's bit sets.

    ``codes`` (B, N, W) int32 for frames ``kstart + j``; ``dead`` (B, N) bool; ``colour`` (N,);
    ``dt_last`` (B, N) time to arrival at the last frame (s). The first frame with a cut decides;
    in a frame with both a good and a bad cut the good one wins with ``cfg.good_wins_tie`` (game),
    otherwise the bad one (torchsaber: the first good frame counts only if no bad frame is at or
    before it).
    Returns ``outcome``, ``hit_frame`` (-1 none), ``saber`` (-1 none), ``direction_ok``,
    ``speed_ok``, ``appeared`` and ``hit`` (good or bad).
    """
    B, N, W = codes.shape
    dev = codes.device
    j = torch.arange(W, device=dev, dtype=torch.int32)
    appeared = ((codes & K.BIT_APPEAR) != 0).any(-1)
    good_f = (codes & (K.BIT_GOOD0 | K.BIT_GOOD1)) != 0
    bad_f = (codes & (K.BIT_BAD0 | K.BIT_BAD1)) != 0
    first_good = torch.where(good_f, j, W).amin(-1) if W else torch.full((B, N), W, device=dev)
    first_bad = torch.where(bad_f, j, W).amin(-1) if W else torch.full((B, N), W, device=dev)
    if cfg.good_wins_tie:
        is_good = (first_good < W) & (first_good <= first_bad)
    else:
        is_good = (first_good < W) & (first_good < first_bad)
    is_bad = (first_bad < W) & ~is_good
    alive = ~dead
    is_good = is_good & alive
    is_bad = is_bad & alive
    hit = is_good | is_bad
    hit_j = torch.where(is_good, first_good, first_bad).clamp(max=max(W - 1, 0)).long()
    at = torch.gather(codes, 2, hit_j[..., None])[..., 0] if W else torch.zeros((B, N), dtype=torch.int32, device=dev)
    col = colour.view(1, N).expand(B, N).long()
    bad_saber = torch.where((at & K.BIT_BAD0) != 0, 0, 1)
    saber = torch.where(is_good, col, torch.where(is_bad, bad_saber, -1))
    s = saber.clamp(min=0)
    dir_ok = ((at >> 5) >> s) & 1  # BIT_DIROK0 = 1 << 5
    spd_ok = ((at >> 7) >> s) & 1  # BIT_SPEEDOK0 = 1 << 7
    hit_frame = torch.where(hit, kstart.long() + hit_j, -1)
    cutoff = max(cfg.appear_dt[0], cfg.collide_dt[0])
    outcome = torch.full((B, N), NONE, dtype=torch.int8, device=dev)
    outcome = torch.where(appeared & alive, torch.where(dt_last > cutoff, PENDING, MISS), outcome)
    outcome = torch.where(is_bad, BAD, outcome)
    outcome = torch.where(is_good, GOOD, outcome)
    outcome = torch.where(dead & appeared, DEAD, outcome).to(torch.int8)
    return {
        "outcome": outcome,
        "hit_frame": hit_frame,
        "saber": saber,
        "direction_ok": (dir_ok != 0) & hit,
        "speed_ok": (spd_ok != 0) & hit,
        "appeared": appeared,
        "hit": hit,
    }


def _table(device: torch.device) -> torch.Tensor:
    """(13, 6) int64 rows (acc, pre_min, pre_max, post_min, post_max, fixed) by scoring type."""
    rows = [[0] * 6 for _ in range(13)]
    for k, d in SCORE_DEFS.items():
        rows[int(k)] = [d.acc, d.pre_min, d.pre_max, d.post_min, d.post_max, d.fixed]
    return torch.tensor(rows, dtype=torch.int64, device=device)


def cut_points(
    scoring: torch.Tensor, before: torch.Tensor, after: torch.Tensor, distance: torch.Tensor, good: torch.Tensor, cfg: TorchSaberConfig
) -> dict[str, torch.Tensor]:
    """Vectorised :func:`robosaber.game.scoring.cut_score`: pre, post, accuracy and total points
    (int64) per note; 0 where not a good cut. ``torch.round`` rounds ties to even, as C# does."""
    t = _table(before.device)[scoring.clamp(0, 12).long()]  # (N, 6)
    t = t.view(1, *t.shape).expand(*before.shape, 6)
    pre = torch.round(70.0 * before.nan_to_num(0.0)).long().clamp(min=0)
    pre = torch.minimum(torch.maximum(pre, t[..., 1]), t[..., 2])
    post = torch.round(30.0 * after.nan_to_num(0.0)).long().clamp(min=0)
    post = torch.minimum(torch.maximum(post, t[..., 3]), t[..., 4])
    frac = 1.0 - (distance.nan_to_num(1e9) / cfg.accuracy_full_distance).clamp(0.0, 1.0)
    acc = torch.where(t[..., 0] > 0, torch.round(15.0 * frac).long(), 0)
    zero = torch.zeros_like(pre)
    pre, post, acc = (torch.where(good, x, zero) for x in (pre, post, acc))
    total = torch.where(good, pre + post + acc + t[..., 5], zero)
    return {"pre_points": pre, "post_points": post, "acc_points": acc, "cut_score": total}


def game_totals(
    outcome: np.ndarray,
    hit_time: np.ndarray,
    note_time: np.ndarray,
    points: np.ndarray,
    is_link: np.ndarray,
    bomb_hit_time: np.ndarray,
    wall_inside: np.ndarray,
    frame_times: np.ndarray,
    cfg: TorchSaberConfig,
) -> dict[str, np.ndarray]:
    """Score with the combo multiplier, energy and fail state per trajectory (host, numpy).

    ``outcome``/``hit_time``/``points`` (B, N); ``note_time`` (N,) s; ``is_link`` (N,) chain links;
    ``bomb_hit_time`` (B, Nb) first hit time or NaN; ``wall_inside`` (B, F) head inside any wall;
    ``frame_times`` (B, F) s. Events are ordered by time: cuts at their frame, misses at the note
    time + ``miss_delay_s``, bomb hits, wall entries (negative) and per-frame wall drain
    (1.3/s, over each frame's duration). Energy starts at ``energy_start``, is clamped to [0, 1]; at 0 the player fails (unless
    ``no_fail``) and later events no longer score. Pending notes are not events.
    """
    B, N = outcome.shape
    score = np.zeros(B, dtype=np.int64)
    energy = np.zeros(B, dtype=np.float64)
    failed = np.zeros(B, dtype=bool)
    fail_time = np.full(B, np.nan)
    max_combo = np.zeros(B, dtype=np.int64)
    for b in range(B):
        ev: list[tuple[float, int, int, int, bool, float]] = []  # (time, order, kind, points, link, seconds)
        for n in range(N):
            o = outcome[b, n]
            link = bool(is_link[n])
            if o == GOOD:
                ev.append((float(hit_time[b, n]), 0, 1, int(points[b, n]), link, 0.0))
            elif o == BAD:
                ev.append((float(hit_time[b, n]), 0, 2, 0, link, 0.0))
            elif o == MISS:
                ev.append((float(note_time[n]) + cfg.miss_delay_s, 0, 3, 0, link, 0.0))
        for t in bomb_hit_time[b][~np.isnan(bomb_hit_time[b])]:
            ev.append((float(t), 0, 4, 0, False, 0.0))
        inside = wall_inside[b]
        prev = np.concatenate([[False], inside[:-1]])
        for k in np.nonzero(inside)[0]:
            if not prev[k]:
                ev.append((float(frame_times[b, k]), 0, 5, 0, False, 0.0))
            dt_k = float(frame_times[b, k] - frame_times[b, k - 1]) if k > 0 else 1.0 / cfg.fps
            ev.append((float(frame_times[b, k]), 1, 6, 0, False, dt_k))
        ev.sort(key=lambda x: (x[0], x[1]))
        combo = ComboMultiplier()
        e = cfg.energy_start
        total = 0
        streak = 0
        best = 0
        for t, _, kind, pts, link, dur in ev:
            if failed[b]:
                break
            if kind == 1:
                total += pts * combo.positive()
                e += 0.002 if link else 0.01
                streak += 1
                best = max(best, streak)
            elif kind == 6:
                e -= 1.3 * dur
            else:
                combo.negative()
                streak = 0
                if kind == 2:
                    e -= 0.025 if link else 0.10
                elif kind == 3:
                    e -= 0.03 if link else 0.15
                elif kind == 4:
                    e -= 0.15
            e = min(max(e, 0.0), 1.0)
            if e <= 0.0 and not cfg.no_fail:
                failed[b] = True
                fail_time[b] = t
        score[b] = total
        energy[b] = e
        max_combo[b] = best
    return {"score": score, "energy": energy, "failed": failed, "fail_time": fail_time, "max_combo": max_combo}

"""Autoregressive play of whole maps with candidate selection (paper Sec. 4.2; released loop).

Every ``T`` frames, for each rollout: game features at the anchor (the last executed frame) and the
last ``h`` executed keyframes -> ``z_game`` -> ``N`` codes sampled by Gumbel-Softmax (or the single
argmax code) -> decoded keyframes, expanded to ``T`` frames from the anchor -> scored by the
:class:`~robosaber.generator.scorer.Scorer` -> the best candidate is executed whole (no
re-planning inside a chunk) and the notes it cut are marked dead for later scoring.

Rollouts (maps x seeds) run batched on one device; each rollout draws its Gumbel noise from its own
CPU generator seeded by its seed, so a rollout's samples do not depend on what it is batched with.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch

from robosaber.errors import InputError
from robosaber.game.objects import Difficulty
from robosaber.generator.features import game_features, rest_pose
from robosaber.generator.keyframes import expand, matrix_to_quat, sixd_to_matrix, subsample
from robosaber.generator.model import GameBatch, Generator
from robosaber.generator.scorer import CandidateBatch, ProximityScorer, Scorer, blade, closest_on_segment
from robosaber.motion.types import Motion3p

#: Seconds played after the last object of a map.
TAIL_S = 1.0


@dataclass
class PlayResult:
    """One rollout: the executed motion and per-chunk information (arrays of length S chunks)."""

    motion: Motion3p
    chunk_t0_s: np.ndarray  # song time of each chunk's first frame (s)
    chosen: np.ndarray  # index of the executed candidate (first draw, rescue draws, crossover pairs, hand search, time warp, aim)
    reward: np.ndarray  # its reward
    reward_mean: np.ndarray  # mean reward over the candidates
    notes_hit: np.ndarray  # notes the executed candidate cut in this chunk
    note_dead: np.ndarray  # bool per note of difficulty.notes: cut by the executed motion
    rescue_draws: np.ndarray  # extra candidate batches drawn in this chunk (0 without rescue)
    seed: int
    lookahead_s: float
    n_candidates: int
    argmax: bool


def map_end_s(d: Difficulty) -> float:
    """Song time (s) of the last object's end in a difficulty (0 for an empty one)."""
    ends = [0.0]
    if len(d.notes):
        ends.append(float(np.max(d.notes.time_s)))
    if len(d.bombs):
        ends.append(float(np.max(d.bombs.time_s)))
    if len(d.walls):
        ends.append(float(np.max(np.asarray(d.walls.time_s) + np.asarray(d.walls.duration_s))))
    return max(ends)


def _stack_features(fs: list, device: torch.device) -> dict[str, torch.Tensor]:
    keys = ("notes", "notes_mask", "bombs", "bombs_mask", "walls", "walls_mask")
    return {k: torch.from_numpy(np.concatenate([getattr(f, k) for f in fs])).to(device) for k in keys}


def _motion_from_frames(frames: torch.Tensor, t0: float, fps: float) -> Motion3p:
    p = frames.unflatten(-1, (3, 9))
    quat = matrix_to_quat(sixd_to_matrix(p[..., 3:9].double()))
    return Motion3p(pos=p[..., 0:3].cpu().numpy(), quat=quat.float().cpu().numpy(), t0=t0, fps=fps)


def _draw(model: Generator, z: torch.Tensor, anchor: torch.Tensor, gens: list, n: int, argmax: bool,
          temperature: float = 1.0) -> torch.Tensor:
    """``n`` candidate chunks ``(B, n, T, 27)`` from logits ``z``, each rollout's noise from its generator."""
    cfg = model.cfg
    if argmax:
        keys = model.sample_keys(z, 1, argmax=True)
    else:
        shape = (n, cfg.channels, cfg.categories)
        u = torch.stack([torch.rand(shape, generator=g) for g in gens]).to(z.device)
        keys = model.sample_keys(z / temperature, n, uniform=u)
    return expand(anchor[:, None].expand(z.shape[0], keys.shape[1], 27), keys, cfg.stride)


def _reach(frames: torch.Tensor, gens: list, reach_m: float) -> torch.Tensor:
    """Candidates ``(B, N, T, 27)`` with each hand shifted by its own random offset (uniform in
    ``[-reach_m, reach_m]`` per axis y, z), ramped in linearly from 0 at the anchor to the full
    offset at the chunk's last frame: a perturbation of the model's samples, as sampling-based MPC
    does, for hands the decoder does not bring far enough."""
    b, n, t_len, _ = frames.shape
    off = torch.stack([torch.rand((n, 2, 2), generator=g) for g in gens]).to(frames) * 2 - 1  # (B, N, hand, yz)
    ramp = torch.arange(1, t_len + 1, dtype=frames.dtype, device=frames.device) / t_len
    out = frames.clone()
    for hand in (0, 1):
        c = 9 * (hand + 1)
        out[..., c + 1 : c + 3] += reach_m * off[:, :, None, hand, :] * ramp[None, None, :, None]
    return out


@dataclass(frozen=True)
class Selection:
    """How the loop picks a candidate beyond the paper's best-of-N (issue 18; defaults: the paper's).

    * ``rescue_rounds``: when the scorer reports ``mistakes`` and the best candidate still makes one,
      up to this many more batches of ``N`` candidates are drawn, from logits divided by
      ``rescue_temperature`` (wider); with ``reach_m`` > 0 their hands are also shifted by random
      offsets of up to ``reach_m`` (:func:`_reach`).
    * ``crossover_top`` >= 2: when the best candidate still makes a mistake after the rescue
      draws, the ``crossover_top`` best of all candidates drawn for the chunk are recombined hand by
      hand (head and left hand of one, right hand of another: ``crossover_top`` squared pairs, one
      more scorer call) and the best pair is executed if it beats the pick. All candidates start
      from the same anchor, so a pair is as continuous as its parts; in a two-handed stream each
      hand's notes are cut by its own saber, and the best left hand and the best right hand are
      seldom in the same sample.
    * ``hand_rounds`` > 0: when the pick still makes a mistake after the rescue draws (and the
      crossover), a per-hand coordinate search over every candidate drawn for the chunk: the pick's
      head and left hand are replaced by each candidate's (its right hand kept), the best is taken,
      then its right hand by each candidate's; ``hand_rounds`` such pairs of scorer calls. Unlike the
      crossover it looks at every candidate's hand, not only the ``crossover_top`` best pairs'.
    * ``warp_frames`` > 0: last, while the pick still makes a mistake, its head and left hand and its
      right hand are each replayed up to ``warp_frames`` frames faster or slower by the chunk's end
      (:func:`_time_warp`; every pair of shifts in ``-warp_frames .. warp_frames``, one scorer call):
      a cut a frame early or late (at 60 fps a note travels about 0.3 m a frame) is a timing slip
      of a swing whose path is right.
    * ``plan_top`` > 0: two-chunk planning. The ``plan_top`` best candidates are each continued by
      ``plan_candidates`` samples of the next chunk (the model conditioned on that candidate's
      keyframes), and the candidate with the best reward plus best continuation reward is executed
      (only its own chunk: receding horizon). A chunk alone cannot see that notes just after it are
      out of reach from where it leaves the hands.
    * ``aim_rounds`` > 0: last, while the pick still leaves a note of the chunk uncut (and the
      scorer gives note targets, :func:`_aim`), the hand of that note's colour is moved toward it
      around its hit time (the blade translated by the gap from the blade to the note's centre at
      that frame, times a few scales, with a raised-cosine ramp of a few widths; its rotation
      kept), and the best candidate is kept when it beats the pick; the earliest uncut note first,
      one note per round. A player who sees the saber will pass beside a note reaches for it.
    """

    rescue_rounds: int = 0
    rescue_temperature: float = 1.5
    reach_m: float = 0.0
    plan_top: int = 0
    plan_candidates: int = 16
    crossover_top: int = 0
    hand_rounds: int = 0
    warp_frames: int = 0
    aim_rounds: int = 0


#: Columns of the right controller in a 27-wide pose (head, left, right; 9 values each).
RIGHT_HAND = slice(18, 27)
#: Columns of the head and the left controller.
HEAD_LEFT = slice(0, 18)


def _crossover(frames: torch.Tensor, reward: torch.Tensor, k: int) -> torch.Tensor:
    """``(B, k*k, T, 27)``: head and left hand of candidate ``i`` with the right hand of candidate
    ``j`` for every pair of the ``k`` best candidates by ``reward`` (``i == j``: the candidate itself)."""
    b, n = reward.shape
    k = min(k, n)
    top = reward.topk(k, dim=-1).indices  # (B, k)
    src = frames[torch.arange(b, device=frames.device)[:, None], top]  # (B, k, T, 27)
    pairs = src[:, :, None].expand(b, k, k, *src.shape[2:]).clone()
    pairs[..., RIGHT_HAND] = src[:, None, :, :, RIGHT_HAND].expand(b, k, k, src.shape[2], 9)
    return pairs.reshape(b, k * k, *src.shape[2:])


def _hand_swap(base: torch.Tensor, pool: torch.Tensor, cols: slice) -> torch.Tensor:
    """``(B, P, T, 27)``: ``base`` ``(B, T, 27)`` with columns ``cols`` of each of the ``P`` ``pool`` candidates."""
    cand = base[:, None].expand(base.shape[0], pool.shape[1], *base.shape[1:]).clone()
    cand[..., cols] = pool[..., cols]
    return cand


def _time_warp(chosen: torch.Tensor, anchor: torch.Tensor, shifts: torch.Tensor) -> torch.Tensor:
    """``(B, K, T, 27)``: ``chosen`` ``(B, T, 27)`` replayed faster or slower, the head and left hand by
    ``shifts[k, 0]`` frames and the right hand by ``shifts[k, 1]`` by the chunk's end (a linear ramp
    from 0 at ``anchor`` ``(B, 27)``, the frame before the chunk): frame ``t`` shows the motion at
    ``t + 1 + s (t + 1) / T`` frames after the anchor, linearly interpolated, continued past the
    chunk's end at its last frame's velocity."""
    b, t_len, _ = chosen.shape
    k = shifts.shape[0]
    ext = max(1, int(shifts.abs().max().ceil()))
    tail = chosen[:, -1:] + (chosen[:, -1:] - chosen[:, -2:-1]) * torch.arange(1, ext + 1, device=chosen.device, dtype=chosen.dtype)[None, :, None]
    seq = torch.cat([anchor[:, None], chosen, tail], dim=1)  # (B, 1 + T + ext, 27): index = frames after the anchor
    step = torch.arange(1, t_len + 1, device=chosen.device, dtype=chosen.dtype)
    out = chosen[:, None].expand(b, k, t_len, 27).clone()
    for side, cols in enumerate((HEAD_LEFT, RIGHT_HAND)):
        u = (step[None, :] * (1 + shifts[:, side : side + 1].to(chosen) / t_len)).clamp(0, seq.shape[1] - 1)  # (K, T)
        lo = u.floor().long().clamp(max=seq.shape[1] - 2)
        w = (u - lo)[None, :, :, None]
        part = seq[..., cols]
        out[..., cols] = part[:, lo] * (1 - w) + part[:, lo + 1] * w
    return out


#: :func:`_aim`'s scales of the blade-to-note gap and ramp half-widths (frames).
AIM_SCALES = (0.6, 1.0, 1.4)
AIM_WIDTHS = (6, 10, 15)
#: Hand speed (m/s) no aimed candidate may exceed (unless the pick itself does): a real player's
#: controllers in King for a Day Expert+'s fastest stream stay under it on 99.9 % of frames
#: (10.3 m/s at the 99th percentile, 13.1 m/s at most); the shipped model's own motion peaks at 9.8.
AIM_MAX_HAND_SPEED = 11.0


def _hand_speed(frames: torch.Tensor, anchor: torch.Tensor, fps: float) -> torch.Tensor:
    """Peak speed (m/s) of either hand over candidates ``(B, K, T, 27)`` from ``anchor`` ``(B, 27)``: ``(B, K)``."""
    seq = torch.cat([anchor[:, None, None].expand(-1, frames.shape[1], 1, 27), frames], dim=2)
    hands = seq.unflatten(-1, (3, 9))[..., 1:3, 0:3]  # (B, K, 1 + T, 2, 3)
    return (hands.diff(dim=2).norm(dim=-1) * fps).amax(dim=(-1, -2))


def _aim(chosen: torch.Tensor, hit: torch.Tensor, dead: torch.Tensor, t0: torch.Tensor, fps: float,
         targets: list, saber_length_m: float) -> tuple[torch.Tensor, torch.Tensor]:
    """Candidates ``(B, K, T, 27)`` that move a hand of ``chosen`` ``(B, T, 27)`` toward the earliest
    note due in the chunk that neither it (``hit`` ``(B, M)``) nor earlier chunks (``dead``) cut,
    and whether a rollout has such a note ``(B,)`` (the others get ``chosen`` again).

    ``targets[b]`` = (song times (s), colours, y, z (m, TorchSaber frame, at the hit)) of rollout
    ``b``'s notes. At the note's frame the gap in the (y, z) plane from the saber's blade (hilt to
    tip, ``saber_length_m``) to the note's centre is added to that hand's position, times each of
    :data:`AIM_SCALES`, ramped in and out by a raised cosine of each half-width of
    :data:`AIM_WIDTHS` frames (cut off at the chunk's edges); rotations are kept. The loop keeps
    only candidates within :data:`AIM_MAX_HAND_SPEED`."""
    b_n, t_len, _ = chosen.shape
    k = len(AIM_SCALES) * len(AIM_WIDTHS)
    cand = chosen[:, None].expand(b_n, k, t_len, 27).clone()
    found = torch.zeros(b_n, dtype=torch.bool, device=chosen.device)
    hilt, tip = blade(chosen, saber_length_m)  # (B, T, 2, 3)
    frames = torch.arange(t_len, device=chosen.device, dtype=chosen.dtype)
    for b in range(b_n):
        times, colour, ty, tz = targets[b]
        start = float(t0[b])
        free = ~(hit[b, : len(times)] | dead[b, : len(times)]).cpu().numpy()
        due = np.nonzero(free & (times >= start - 0.5 / fps) & (times < start + (t_len - 0.5) / fps))[0]
        if not len(due):
            continue
        j = int(due[0])
        c = int(colour[j])
        f = int(np.clip(round((float(times[j]) - start) * fps), 0, t_len - 1))
        goal = torch.tensor([float(ty[j]), float(tz[j])], device=chosen.device, dtype=chosen.dtype)
        gap = goal - closest_on_segment(goal, hilt[b, f, c, 1:3], tip[b, f, c, 1:3])  # (2,) m, in (y, z)
        col = 9 * (c + 1)
        i = 0
        for width in AIM_WIDTHS:
            ramp = 0.5 * (1 + torch.cos(math.pi * ((frames - f) / width).clamp(-1.0, 1.0)))  # (T,)
            for scale in AIM_SCALES:
                cand[b, i, :, col + 1 : col + 3] += scale * ramp[:, None] * gap[None]
                i += 1
        found[b] = True
    return cand, found


def _plan(model, scorer, frames, sc, next_z, hist, context, dead, t0, gens, sel: Selection) -> torch.Tensor:
    """Index ``(B,)`` of the candidate with the best reward plus best next-chunk reward (see :class:`Selection`)."""
    cfg = model.cfg
    b, n = sc.reward.shape
    rows = torch.arange(b, device=frames.device)
    top = sc.reward.topk(min(sel.plan_top, n), dim=-1).indices  # (B, K)
    t1 = t0 + cfg.chunk_frames / cfg.fps
    value = torch.full((b, top.shape[1]), -torch.inf, device=frames.device)
    for k in range(top.shape[1]):
        cand = frames[rows, top[:, k]]  # (B, T, 27)
        h = torch.cat([hist, subsample(cand, cfg.stride)], dim=1)[:, -cfg.history :]
        nxt = _draw(model, next_z(h), cand[:, -1], gens, sel.plan_candidates, False)
        ctx = torch.cat([context, cand], dim=1)[:, -context.shape[1] :]
        sc2 = scorer(CandidateBatch(frames=nxt, context=ctx, t0_s=t1, fps=cfg.fps, dead=dead | sc.hit[rows, top[:, k]]))
        value[:, k] = sc.reward[rows, top[:, k]] + sc2.reward.max(-1).values
    return top[rows, value.argmax(-1)]


def _select(model, scorer, z, anchor, context, dead, t0, gens, n, argmax, sel: Selection, next_z=None, hist=None):
    """One chunk step: draw, score and pick per rollout, with planning, rescue draws, the crossover,
    the hand search, the time warp and the aim (:class:`Selection`).

    ``next_z(history)`` gives the logits of the next chunk (for planning). Returns the chosen frames
    ``(B, T, 27)``, the notes they hit ``(B, M)``, the chosen index, its reward, the mean reward of
    the first draw and the number of rescue draws per rollout.
    """
    b = z.shape[0]
    rows = torch.arange(b, device=z.device)

    def score(cand: torch.Tensor):
        """The scorer's verdict on candidates ``cand`` ``(B, K, T, 27)`` of this chunk."""
        return scorer(CandidateBatch(frames=cand, context=context, t0_s=t0, fps=model.cfg.fps, dead=dead))

    frames = _draw(model, z, anchor, gens, n, argmax)
    sc = score(frames)
    if sel.plan_top > 0 and not argmax and next_z is not None:
        best = _plan(model, scorer, frames, sc, next_z, hist, context, dead, t0, gens, sel)
    else:
        best = sc.reward.argmax(-1)
    chosen, hit, reward = frames[rows, best], sc.hit[rows, best], sc.reward[rows, best]
    mean = sc.reward.mean(-1)
    rescued = np.zeros(b, dtype=np.int64)
    if argmax or sc.mistakes is None:
        return chosen, hit, best, reward, mean, rescued
    mistakes = sc.mistakes[rows, best]
    pool_frames, pool_reward = [frames], [sc.reward]  # every candidate drawn for this chunk

    def adopt(cand: torch.Tensor, scores, need: torch.Tensor, offset: int) -> None:
        """Where ``need`` and the best of ``cand`` beats the pick, take it (index + ``offset``)."""
        nonlocal chosen, hit, mistakes, reward, best
        nb = scores.reward.argmax(-1)
        better = need & (scores.reward[rows, nb] > reward)
        chosen = torch.where(better[:, None, None], cand[rows, nb], chosen)
        hit = torch.where(better[:, None], scores.hit[rows, nb], hit)
        mistakes = torch.where(better, scores.mistakes[rows, nb], mistakes)
        reward = torch.where(better, scores.reward[rows, nb], reward)
        best = torch.where(better, nb + offset, best)

    for r in range(sel.rescue_rounds):
        need = mistakes > 0
        if not bool(need.any()):
            break
        idx = [i for i in range(b) if bool(need[i])]
        fresh = _draw(model, z[idx], anchor[idx], [gens[i] for i in idx], n, False, sel.rescue_temperature)
        if sel.reach_m > 0:
            fresh = _reach(fresh, [gens[i] for i in idx], sel.reach_m)
        cand = chosen[:, None].expand(b, n, *chosen.shape[1:]).clone()  # others: their pick, again
        cand[idx] = fresh
        sc = score(cand)
        adopt(cand, sc, need, n * (r + 1))
        rescued[need.cpu().numpy()] += 1
        pool_frames.append(cand)
        pool_reward.append(sc.reward)
    searching = n >= 2 and (sel.crossover_top >= 2 or sel.hand_rounds > 0) and bool((mistakes > 0).any())
    # the pool is joined only for a search (not on every chunk), and once for both searches
    pool = torch.cat(pool_frames, dim=1) if searching else frames
    if sel.crossover_top >= 2 and searching:
        pairs = _crossover(pool, torch.cat(pool_reward, dim=1), sel.crossover_top)
        xs = score(pairs)
        # a pair's index counts on after every candidate the rescue rounds could draw
        adopt(pairs, xs, mistakes > 0, n * (sel.rescue_rounds + 1))
    # indices count on after the rescue draws and the crossover's pairs
    offset = n * (sel.rescue_rounds + 1) + (min(sel.crossover_top, pool.shape[1]) ** 2 if sel.crossover_top >= 2 else 0)
    for step in range(2 * sel.hand_rounds if searching else 0):
        need = mistakes > 0
        if not bool(need.any()):
            break
        cand = _hand_swap(chosen, pool, HEAD_LEFT if step % 2 == 0 else RIGHT_HAND)
        adopt(cand, score(cand), need, offset + step * pool.shape[1])
    offset += 2 * sel.hand_rounds * pool.shape[1]  # then the time warp's shifts, then the aim's
    if sel.warp_frames > 0 and bool((mistakes > 0).any()):
        span = torch.arange(-sel.warp_frames, sel.warp_frames + 1, device=chosen.device)
        shifts = torch.cartesian_prod(span, span)
        cand = _time_warp(chosen, anchor, shifts)
        adopt(cand, score(cand), mistakes > 0, offset)
    offset += (2 * sel.warp_frames + 1) ** 2 if sel.warp_frames > 0 else 0
    targets = getattr(scorer, "note_targets", None)
    for r in range(sel.aim_rounds if targets is not None else 0):
        if not bool((mistakes > 0).any()):
            break
        cand, found = _aim(chosen, hit, dead, t0, model.cfg.fps, targets(), scorer.saber_length_m)
        if not bool(found.any()):
            break
        # a reach faster than a player's hands is no candidate: it falls back to the pick
        limit = _hand_speed(chosen[:, None], anchor, model.cfg.fps).clamp_min(AIM_MAX_HAND_SPEED)  # (B, 1)
        cand = torch.where((_hand_speed(cand, anchor, model.cfg.fps) <= limit)[..., None, None], cand, chosen[:, None])
        adopt(cand, score(cand), (mistakes > 0) & found, offset + r * cand.shape[1])
    return chosen, hit, best, reward, mean, rescued


@torch.no_grad()
def play_many(
    model: Generator,
    difficulties: Sequence[Difficulty],
    seeds: Sequence[int],
    *,
    lookahead_s: float = 2.0,
    n_candidates: int = 64,
    argmax: bool = False,
    scorer: Scorer | None = None,
    device: str | torch.device | None = None,
    start_s: float = 0.0,
    end_s: float | Sequence[float] | None = None,
    start_pose: np.ndarray | None = None,
    context_frames: int = 90,
    selection: Selection | None = None,
) -> list[PlayResult]:
    """Play ``difficulties[b]`` with seed ``seeds[b]`` for every ``b``, batched; see :func:`play`.

    ``end_s`` defaults to each map's last object end plus ``TAIL_S``; ``start_pose`` ``(27,)`` is the
    world pose held at ``start_s`` (default :func:`rest_pose`); ``context_frames`` executed frames are
    passed to the scorer (the last one is the anchor; the game-rule scorer turns notes over their
    approach with the head in them: 90 frames cover a half jump of 1.5 s). ``device`` defaults to the model's; a
    different one moves the model there (in place). ``scorer`` defaults to :class:`ProximityScorer`.
    ``selection`` (:class:`Selection`) adds two-chunk planning and rescue draws to the paper's
    best-of-N; the default is the paper's loop.
    """
    if len(difficulties) != len(seeds):
        raise InputError("play", f"{len(difficulties)} difficulties but {len(seeds)} seeds")
    if not difficulties:
        return []
    if n_candidates < 1:
        raise InputError("play", f"n_candidates must be >= 1, got {n_candidates}")
    cfg = model.cfg
    dev = torch.device(device) if device is not None else next(model.parameters()).device
    model = model.to(dev).eval()
    scorer = scorer if scorer is not None else ProximityScorer(cfg.player_height_m, lambda_bomb=cfg.lambda_bomb)
    scorer.prepare(difficulties, dev)

    b = len(difficulties)
    t_len, fps, h = cfg.chunk_frames, cfg.fps, cfg.history
    ends = [map_end_s(d) + TAIL_S for d in difficulties] if end_s is None else (
        [float(end_s)] * b if np.isscalar(end_s) else [float(e) for e in end_s]
    )
    n_steps = [max(1, math.ceil((e - start_s) * fps / t_len)) for e in ends]
    s_max = max(n_steps)
    n_cand = 1 if argmax else n_candidates
    m = max([len(d.notes) for d in difficulties] + [1])

    pose0 = torch.as_tensor(rest_pose(cfg.player_height_m) if start_pose is None else start_pose, dtype=torch.float32)
    if pose0.shape != (27,):
        raise InputError("play", f"start_pose must be (27,), got {tuple(pose0.shape)}")
    pose0 = pose0.to(dev)
    anchor = pose0.expand(b, 27).clone()
    hist = pose0.expand(b, h, 27).clone()
    context = pose0.expand(b, max(context_frames, 1), 27).clone()
    dead = torch.zeros(b, m, dtype=torch.bool, device=dev)
    gens = [torch.Generator().manual_seed(int(s)) for s in seeds]

    executed = [anchor[:, None]]
    info = {k: np.zeros((b, s_max)) for k in ("t0", "chosen", "reward", "mean", "hit", "rescued")}
    sel = selection or Selection()

    def logits_at(t_anchor: float):
        feats = _stack_features(
            [game_features(d, [t_anchor], n=cfg.n_objects, lookahead_s=lookahead_s, floor_s=cfg.floor_s) for d in difficulties],
            dev,
        )
        return lambda history: model.game_logits(GameBatch(history=history, **feats))

    for step in range(s_max):
        t_anchor = start_s + step * t_len / fps
        z = logits_at(t_anchor)(hist)
        t0 = torch.full((b,), t_anchor + 1.0 / fps, dtype=torch.float64, device=dev)
        next_z = logits_at(t_anchor + t_len / fps) if sel.plan_top > 0 else None
        chosen, hit, best, best_reward, mean_reward, rescued = _select(
            model, scorer, z, anchor, context, dead, t0, gens, n_cand, argmax, sel, next_z, hist
        )
        dead |= hit
        executed.append(chosen)
        anchor = chosen[:, -1]
        hist = torch.cat([hist, subsample(chosen, cfg.stride)], dim=1)[:, -h:]
        context = torch.cat([context, chosen], dim=1)[:, -context.shape[1] :]
        info["t0"][:, step] = t_anchor + 1.0 / fps
        info["chosen"][:, step] = best.cpu().numpy()
        info["reward"][:, step] = best_reward.cpu().numpy()
        info["mean"][:, step] = mean_reward.cpu().numpy()
        info["rescued"][:, step] = rescued
        info["hit"][:, step] = hit.sum(-1).cpu().numpy()

    allf = torch.cat(executed, dim=1)  # (B, 1 + S*T, 27)
    out = []
    for i, d in enumerate(difficulties):
        s = n_steps[i]
        out.append(
            PlayResult(
                motion=_motion_from_frames(allf[i, : 1 + s * t_len], start_s, fps),
                chunk_t0_s=info["t0"][i, :s].copy(),
                chosen=info["chosen"][i, :s].astype(np.int64),
                reward=info["reward"][i, :s].copy(),
                reward_mean=info["mean"][i, :s].copy(),
                notes_hit=info["hit"][i, :s].astype(np.int64),
                note_dead=dead[i, : len(d.notes)].cpu().numpy().copy(),
                rescue_draws=info["rescued"][i, :s].astype(np.int64),
                seed=int(seeds[i]),
                lookahead_s=lookahead_s,
                n_candidates=n_cand,
                argmax=argmax,
            )
        )
    return out


def play(
    model: Generator,
    difficulty: Difficulty,
    *,
    lookahead_s: float = 2.0,
    n_candidates: int = 64,
    seed: int = 0,
    argmax: bool = False,
    scorer: Scorer | None = None,
    device: str | torch.device | None = None,
    **kwargs,
) -> PlayResult:
    """Play one map: the motion (anchor frame at ``start_s`` then ``S`` chunks of ``T`` frames) and
    per-chunk info. Keyword arguments as :func:`play_many`."""
    return play_many(
        model,
        [difficulty],
        [seed],
        lookahead_s=lookahead_s,
        n_candidates=n_candidates,
        argmax=argmax,
        scorer=scorer,
        device=device,
        **kwargs,
    )[0]

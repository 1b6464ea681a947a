"""The candidate-scoring protocol of the inference loop, and a small geometric scorer.

The loop (``robosaber.generator.infer``) hands a :class:`Scorer` every step a
:class:`CandidateBatch`: ``N`` candidate chunks for each of ``B`` rollouts, the frames already
executed before them and which notes are dead. The scorer returns a reward per candidate (eq. 8:
higher is better) and which notes each candidate hits (good or bad), so that the chosen
candidate's notes can be marked dead.

:class:`ProximityScorer` is a simple, fully vectorised stand-in for TorchSaber, used by the tests
and as a fallback: a note counts as cut when the blade of either saber passes within ``radius_m``
of the note's centre in one of the frames ``hit - window_frames ... hit + 1`` around its hit frame
(real players cut a few frames early, at the front of the note); the cut is good when the closest
blade is the note's colour and its tip moves along the cut direction there (dots: any direction). Reward = good cuts / alive notes due in the
chunk, minus ``lambda_bomb`` x the fraction of bombs in the chunk the blades touch. It ignores walls
and swing angles. Geometry follows the ``torchsaber`` rule set at the hit moment (docs/beatsaber.md
section 2): note centre ``x = 0.9``, ``y = 0.6 (1.5 - lane)``, ``z = 0.525 layer + h/2``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np
import torch

from robosaber.game.objects import Difficulty
from robosaber.generator.keyframes import DEVICES

#: Cut-direction unit vectors in the TorchSaber (y, z) plane, codes 0-8 (8 = dot: zero vector).
CUT_DIR_YZ = np.array(
    [[0, 1], [0, -1], [1, 0], [-1, 0], [0.7071, 0.7071], [-0.7071, 0.7071], [0.7071, -0.7071], [-0.7071, -0.7071], [0, 0]],
    dtype=np.float32,
)


@dataclass
class CandidateBatch:
    """Candidate chunks to score, all on one torch device.

    ``frames`` ``(B, N, T, 27)`` world poses at ``fps`` (TorchSaber frame, metres, 6-D rotations);
    frame ``i`` is at song time ``t0_s[b] + i / fps``. ``context`` ``(B, P, 27)`` the last ``P >= 1``
    executed frames (the last one is the anchor, at ``t0_s - 1/fps``). ``dead`` ``(B, M)`` bool over
    the rollout's notes (``difficulty.notes`` order, padded to the longest map) already consumed.
    """

    frames: torch.Tensor
    context: torch.Tensor
    t0_s: torch.Tensor
    fps: float
    dead: torch.Tensor


@dataclass
class CandidateScores:
    """``reward`` ``(B, N)`` float; ``hit`` ``(B, N, M)`` bool: notes each candidate cuts (good or bad).

    ``mistakes`` ``(B, N)`` (optional): how many player mistakes a candidate makes in its chunk
    (notes due in it left uncut, bad cuts, bombs touched, walls entered). The inference loop redraws
    candidates (``rescue_rounds``) while the best one still makes a mistake.
    """

    reward: torch.Tensor
    hit: torch.Tensor
    mistakes: torch.Tensor | None = None


class Scorer(Protocol):
    """What the inference loop needs from a game simulator."""

    def prepare(self, difficulties: Sequence[Difficulty], device: torch.device) -> None:
        """Load the maps of the ``B`` rollouts (rollout ``b`` plays ``difficulties[b]``)."""

    def __call__(self, batch: CandidateBatch) -> CandidateScores:
        """Score ``N`` candidates per rollout."""


def _pad(arrays: list[np.ndarray], fill: float, dtype) -> np.ndarray:
    m = max([len(a) for a in arrays] + [1])
    out = np.full((len(arrays), m), fill, dtype=dtype)
    for i, a in enumerate(arrays):
        out[i, : len(a)] = a
    return out


def blade(frames: torch.Tensor, saber_length_m: float) -> tuple[torch.Tensor, torch.Tensor]:
    """Hilt and tip ``(..., 2, 3)`` of the left and right sabers from poses ``(..., 27)``.

    The blade runs along the controller's local +x: the first column of its rotation, which is the
    normalised first half of the 6-D rotation.
    """
    p = frames.unflatten(-1, (DEVICES, 9))[..., 1:3, :]
    hilt = p[..., 0:3]
    axis = torch.nn.functional.normalize(p[..., 3:6], dim=-1)
    return hilt, hilt + saber_length_m * axis


def closest_on_segment(point: torch.Tensor, a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """The point of each segment ``a``-``b`` nearest to ``point`` (broadcast over leading dimensions)."""
    ab = b - a
    t = ((point - a) * ab).sum(-1) / (ab * ab).sum(-1).clamp_min(1e-12)
    return a + t.clamp(0, 1)[..., None] * ab


def _segment_distance(point: torch.Tensor, a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    return torch.linalg.vector_norm(point - closest_on_segment(point, a, b), dim=-1)


class ProximityScorer:
    """Geometric stand-in for TorchSaber (see the module docstring)."""

    def __init__(
        self,
        player_height_m: float = 1.5044,
        radius_m: float = 0.35,
        bomb_radius_m: float = 0.2,
        saber_length_m: float = 1.0,
        lambda_bomb: float = 1.0,
        window_frames: int = 4,
    ) -> None:
        self.window = window_frames
        self.h = player_height_m
        self.radius = radius_m
        self.bomb_radius = bomb_radius_m
        self.saber_length = saber_length_m
        self.lambda_bomb = lambda_bomb

    def prepare(self, difficulties: Sequence[Difficulty], device: torch.device) -> None:
        def centre(lane: np.ndarray, layer: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            return 0.6 * (1.5 - lane.astype(np.float32)), 0.525 * layer.astype(np.float32) + self.h / 2

        dev = torch.device(device)
        nt = [d.notes for d in difficulties]
        ny, nz = zip(*(centre(n.lane, n.layer) for n in nt)) if nt else ((), ())
        self.n_time = torch.as_tensor(_pad([n.time_s for n in nt], np.inf, np.float64), device=dev)
        self.n_y = torch.as_tensor(_pad(list(ny), 0.0, np.float32), device=dev)
        self.n_z = torch.as_tensor(_pad(list(nz), 0.0, np.float32), device=dev)
        self.n_col = torch.as_tensor(_pad([n.colour for n in nt], 0, np.int64), device=dev)
        dirs = [CUT_DIR_YZ[n.direction] for n in nt]
        self.n_dir = torch.zeros(self.n_time.shape + (2,), device=dev)
        for i, d in enumerate(dirs):
            self.n_dir[i, : len(d)] = torch.as_tensor(d, device=dev)
        self.n_dot = torch.as_tensor(_pad([n.direction == 8 for n in nt], False, bool), device=dev)
        bm = [d.bombs for d in difficulties]
        by, bz = zip(*(centre(b.lane, b.layer) for b in bm)) if bm else ((), ())
        self.b_time = torch.as_tensor(_pad([b.time_s for b in bm], np.inf, np.float64), device=dev)
        self.b_y = torch.as_tensor(_pad(list(by), 0.0, np.float32), device=dev)
        self.b_z = torch.as_tensor(_pad(list(bz), 0.0, np.float32), device=dev)

    @staticmethod
    def _near(times: torch.Tensor, t0: torch.Tensor, fps: float, t_len: int) -> tuple[torch.Tensor, torch.Tensor]:
        """Indices ``(B, W)`` of the objects whose hit frame can fall in the chunk, and a validity mask.

        Only these are tested, so the cost does not grow with the map's length.
        """
        lo_t = (t0.double() - 1.0 / fps)[:, None].contiguous()
        hi_t = (t0.double() + t_len / fps)[:, None].contiguous()
        lo = torch.searchsorted(times, lo_t)
        hi = torch.searchsorted(times, hi_t)
        w = max(int((hi - lo).max()), 1)
        raw = lo + torch.arange(w, device=times.device)
        return raw.clamp(max=times.shape[1] - 1), raw < hi

    def _frame_of(self, times: torch.Tensor, t0: torch.Tensor, fps: float, t_len: int):
        fi = torch.round((times - t0[:, None].double()) * fps)
        inside = (fi >= 0) & (fi < t_len)
        return fi.clamp(0, t_len - 1).long(), inside

    def __call__(self, batch: CandidateBatch) -> CandidateScores:
        b, n, t_len, _ = batch.frames.shape
        seq = torch.cat([batch.context[:, None, -1:].expand(b, n, 1, -1), batch.frames], dim=2)
        hilt, tip = blade(seq, self.saber_length)  # (B, N, T+1, 2, 3); index 0 is the anchor
        offsets = torch.arange(-self.window, 2, device=seq.device)  # (O,)

        def at(x: torch.Tensor, fi: torch.Tensor) -> torch.Tensor:
            """``x`` (B, N, T+1, 2, 3) at chunk frames ``fi`` (B, M, O) -> (B, N, M, O, 2, 3)."""
            idx = (fi + 1).clamp(0, t_len)
            m, o = idx.shape[1], idx.shape[2]
            flat = idx.reshape(b, 1, m * o, 1, 1).expand(b, n, m * o, 2, 3)
            return torch.gather(x, 2, flat).reshape(b, n, m, o, 2, 3)

        # notes: closest approach of each blade within the window around the hit frame
        idx, valid = self._near(self.n_time, batch.t0_s, batch.fps, t_len)  # (B, W)
        n_y, n_z = self.n_y.gather(1, idx), self.n_z.gather(1, idx)
        n_col, n_dot = self.n_col.gather(1, idx), self.n_dot.gather(1, idx)
        n_dir = self.n_dir.gather(1, idx[..., None].expand(*idx.shape, 2))
        fi, due = self._frame_of(self.n_time.gather(1, idx), batch.t0_s, batch.fps, t_len)
        alive = due & valid & ~batch.dead.gather(1, idx)
        win = fi[..., None] + offsets  # (B, W, O)
        centre = torch.stack([torch.full_like(n_y, 0.9), n_y, n_z], dim=-1)  # (B, W, 3)
        dist = _segment_distance(centre[:, None, :, None, None, :], at(hilt, win), at(tip, win))  # (B,N,W,O,2)
        d_min, o_best = dist.min(dim=3)  # (B, N, W, 2)
        touch = d_min < self.radius
        pick = o_best[:, :, :, None, :, None].expand(b, n, idx.shape[1], 1, 2, 3)
        vel = (torch.gather(at(tip, win), 3, pick) - torch.gather(at(tip, win - 1), 3, pick)).squeeze(3)
        along = (vel[..., 1:3] * n_dir[:, None, :, None, :]).sum(-1) > 0  # (B, N, W, 2)
        ok_dir = along | n_dot[:, None, :, None]
        own = torch.nn.functional.one_hot(n_col, 2).bool()[:, None]  # (B, 1, W, 2)
        # the blade that comes closest decides the cut (a wrong-colour blade makes it a bad cut)
        closest = torch.nn.functional.one_hot(d_min.argmin(-1), 2).bool()
        good = (touch & closest & own & ok_dir).any(-1) & alive[:, None]
        hit_w = touch.any(-1) & alive[:, None]
        reward = good.sum(-1) / alive.sum(-1, keepdim=True).clamp_min(1)
        hit = torch.zeros(b, n, self.n_time.shape[1], dtype=torch.long, device=seq.device)
        hit.scatter_add_(2, idx[:, None].expand(b, n, idx.shape[1]), hit_w.long())

        # bombs: any blade within bomb_radius_m in the same window
        bidx, bvalid = self._near(self.b_time, batch.t0_s, batch.fps, t_len)
        bfi, bdue = self._frame_of(self.b_time.gather(1, bidx), batch.t0_s, batch.fps, t_len)
        bdue = bdue & bvalid
        bwin = bfi[..., None] + offsets
        bcentre = torch.stack([torch.full_like(bfi, 0.9, dtype=self.b_y.dtype), self.b_y.gather(1, bidx), self.b_z.gather(1, bidx)], dim=-1)
        bdist = _segment_distance(bcentre[:, None, :, None, None, :], at(hilt, bwin), at(tip, bwin))
        bhit = (bdist < self.bomb_radius).flatten(-2).any(-1) & bdue[:, None]
        r_bomb = bhit.sum(-1) / bdue.sum(-1, keepdim=True).clamp_min(1)
        return CandidateScores(reward=(reward - self.lambda_bomb * r_bomb).float(), hit=hit > 0)

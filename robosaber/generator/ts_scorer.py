"""Adapter from the generator's :class:`~robosaber.generator.scorer.Scorer` protocol to TorchSaber.

Every chunk step, each rollout's candidates are simulated against that rollout's map window with
``robosaber.torchsaber.simulate`` (the anchor frame first, as history only, then the ``T``
candidate frames), with the notes already cut passed as ``dead``. The candidate reward is
TorchSaber's eq. 8 ``reward`` with the lambdas of the generator config; a note counts as hit by a
candidate when its outcome is a good or a bad cut.

Importing this module imports TorchSaber (and warp-lang); the inference loop itself does not.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace

import numpy as np
import torch

from robosaber.game.objects import Difficulty
from robosaber.generator.config import GeneratorConfig
from robosaber.generator.keyframes import DEVICES, matrix_to_quat, sixd_to_matrix
from robosaber.generator.scorer import CandidateBatch, CandidateScores, _segment_distance, blade
from robosaber.torchsaber import kernels as K
from robosaber.torchsaber import score as ts_score
from robosaber.torchsaber.config import TorchSaberConfig, rule_set
from robosaber.torchsaber.objects import SimObjects, prepare_objects
from robosaber.torchsaber.simulate import simulate


def pose27_to_pos_quat(frames: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """``(..., 27)`` poses -> positions ``(..., 3, 3)`` and quaternions ``(..., 3, 4)`` (x, y, z, w)."""
    p = frames.unflatten(-1, (DEVICES, 9))
    return p[..., 0:3].contiguous(), matrix_to_quat(sixd_to_matrix(p[..., 3:9])).contiguous()


def _chunk_frames(batch: CandidateBatch) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, list[tuple[float, float]]]:
    """The candidates with the anchor frame first ``(B, N, T+1, 27)``, their positions and quaternions
    (:func:`pose27_to_pos_quat`) and each rollout's simulated window ``(first, last)`` frame time (s)."""
    b, n, t_len, _ = batch.frames.shape
    seq = torch.cat([batch.context[:, None, -1:].expand(b, n, 1, -1), batch.frames], dim=2)
    pos, quat = pose27_to_pos_quat(seq.float())  # (B, N, T+1, 3, 3|4)
    spans = []
    for i in range(b):
        t_first = float(batch.t0_s[i]) - 1.0 / batch.fps  # the anchor frame
        spans.append((t_first, t_first + t_len / batch.fps))
    return seq, pos, quat, spans


class TorchSaberScorer:
    """Scores candidate chunks with TorchSaber (see the module docstring).

    ``config``: the simulator's rule set; its ``device`` is replaced by the loop's device at
    :meth:`prepare`. ``backend`` is passed to ``simulate`` (``"warp"`` kernels or ``"reference"``).
    """

    def __init__(self, config: TorchSaberConfig | None = None, backend: str = "warp") -> None:
        self.config = config or TorchSaberConfig.torchsaber()
        self.backend = backend
        self.objects: list[SimObjects] = []

    @classmethod
    def from_generator_config(
        cls, cfg: GeneratorConfig, rules: str = "torchsaber", backend: str = "warp"
    ) -> TorchSaberScorer:
        """The rule set ``rules`` (a name of :data:`robosaber.torchsaber.config.RULE_SETS`) with the
        generator's frame rate, player height and eq. 8 lambdas (Table 1)."""
        ts = rule_set(
            rules,
            fps=cfg.fps,
            player_height=cfg.player_height_m,
            lambda_bomb=cfg.lambda_bomb,
            lambda_obstacle=cfg.lambda_obstacle,
        )
        return cls(ts, backend)

    def prepare(self, difficulties: Sequence[Difficulty], device: torch.device) -> None:
        self.config = replace(self.config, device=str(device))
        self.objects = [prepare_objects(d, self.config) for d in difficulties]

    def __call__(self, batch: CandidateBatch) -> CandidateScores:
        b, n = batch.frames.shape[:2]
        dev = batch.frames.device
        _, pos, quat, spans = _chunk_frames(batch)
        reward = torch.zeros(b, n, device=dev)
        hit = torch.zeros(b, n, batch.dead.shape[1], dtype=torch.bool, device=dev)
        for i, (t_first, t_last) in enumerate(spans):
            win = self.objects[i].window(t_first, t_last)
            sl = win.note_slice
            dead = batch.dead[i, sl][None].expand(n, -1)
            res = simulate(pos[i], quat[i], t_first, win, self.config, dead=dead, backend=self.backend)
            reward[i] = res.reward.float()
            hit[i, :, sl] = (res.outcome == ts_score.GOOD) | (res.outcome == ts_score.BAD)
        return CandidateScores(reward=reward, hit=hit)


class PlayerScorer:
    """Candidate selection that plays like a player under the game's rules (issue 18).

    Every candidate is simulated twice: with the generator's TorchSaber rules (eq. 8 ``reward``, the
    paper's selection) and with the game's hit rules (``TorchSaberConfig.game`` geometry, +-60 degree
    direction window and 2 m/s speed gate; the ``torchsaber`` swing family so no energy bar is kept
    per chunk). The selection reward is the TorchSaber reward plus ``game_weight`` x the game-rule
    r_TS of the chunk, minus ``miss_weight`` per note due in the chunk (hit time at most
    ``due_margin_frames`` before its end, not cut before) that the game rules do not count as a
    good cut by the chunk's end, ``bad_weight`` per bad cut, ``bomb_weight`` per bomb touched and
    ``wall_weight`` per wall the head enters. ``mistakes`` counts those events (the inference loop
    redraws while the best candidate still makes one). Notes the game rules count as cut (good or
    bad) are marked dead, since that is what consumes a note in the game.

    ``prep_weight`` > 0 also penalises sabers that end a chunk far from their colour's next note
    (:meth:`_prep_penalty`). Off by default: on King for a Day Expert+ (30-60 s, shipped model) it
    raised the misses from 21 to 26 at weight 1 (MODEL_CARD.md).
    """

    def __init__(
        self,
        ts: TorchSaberConfig,
        game: TorchSaberConfig,
        backend: str = "warp",
        *,
        game_weight: float = 1.0,
        miss_weight: float = 1.0,
        bad_weight: float = 1.0,
        bomb_weight: float = 1.0,
        wall_weight: float = 1.0,
        due_margin_frames: int = 2,
        prep_weight: float = 0.0,
        prep_s: float = 0.4,
        prep_slack_m: float = 0.15,
    ) -> None:
        self.ts, self.game, self.backend = ts, game, backend
        self.w = {"game": game_weight, "miss": miss_weight, "bad": bad_weight, "bomb": bomb_weight, "wall": wall_weight,
                  "prep": prep_weight}
        self.due_margin = due_margin_frames
        self.prep_s, self.prep_slack = prep_s, prep_slack_m
        self.ts_objects: list[SimObjects] = []
        self.game_objects: list[SimObjects] = []
        self._targets: list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = []

    @classmethod
    def from_generator_config(cls, cfg: GeneratorConfig, backend: str = "warp", **weights: float) -> PlayerScorer:
        """TorchSaber rules with the generator's fps, height and lambdas, and the game's hit rules."""
        common = {"fps": cfg.fps, "player_height": cfg.player_height_m}
        ts = rule_set("torchsaber", **common, lambda_bomb=cfg.lambda_bomb, lambda_obstacle=cfg.lambda_obstacle)
        game = TorchSaberConfig.game(rules="torchsaber", **common)
        return cls(ts, game, backend, **weights)

    def prepare(self, difficulties: Sequence[Difficulty], device: torch.device) -> None:
        self.ts, self.game = replace(self.ts, device=str(device)), replace(self.game, device=str(device))
        self.ts_objects = [prepare_objects(d, self.ts) for d in difficulties]
        self.game_objects = [prepare_objects(d, self.game) for d in difficulties]
        self._targets = [
            (o.note_time, o.note_colour, o.note_f[:, K.F_Y].cpu().numpy(), o.note_f[:, K.F_Z].cpu().numpy())
            for o in self.game_objects
        ]

    @property
    def saber_length_m(self) -> float:
        """The game rules' blade length (m)."""
        return float(self.game.saber_length)

    def note_targets(self) -> list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]]:
        """Per rollout, its notes (``difficulty.notes`` order): song times (s), colours and the
        centre's y, z at the hit (m, TorchSaber frame), for :attr:`~robosaber.generator.infer.
        Selection.aim_rounds`."""
        return self._targets

    def __call__(self, batch: CandidateBatch) -> CandidateScores:
        b, n = batch.frames.shape[:2]
        dev = batch.frames.device
        seq, pos, quat, spans = _chunk_frames(batch)
        reward = torch.zeros(b, n, device=dev)
        mistakes = torch.zeros(b, n, device=dev)
        hit = torch.zeros(b, n, batch.dead.shape[1], dtype=torch.bool, device=dev)
        for i, (t_first, t_last) in enumerate(spans):
            win = self.ts_objects[i].window(t_first, t_last)
            sl = win.note_slice
            res = simulate(pos[i], quat[i], t_first, win, self.ts, dead=batch.dead[i, sl][None].expand(n, -1), backend=self.backend)
            gwin = self.game_objects[i].window(t_first, t_last)
            gsl = gwin.note_slice
            gdead = batch.dead[i, gsl]
            # the executed frames before the anchor: the game turns each note over its whole approach
            g = simulate(pos[i], quat[i], t_first, gwin, self.game, dead=gdead[None].expand(n, -1), backend=self.backend,
                         approach_head=batch.context[i, :-1, 0:3].float())
            due = torch.as_tensor(gwin.note_time <= t_last - self.due_margin / batch.fps, device=dev) & ~gdead
            missed = (due[None] & (g.outcome != ts_score.GOOD)).sum(-1).float()
            bad = (g.outcome == ts_score.BAD).sum(-1).float()
            bombs = g.bomb_hit.sum(-1).float() if g.bomb_hit.numel() else torch.zeros(n, device=dev)
            walls = g.wall_head_inside.sum(-1).float() if g.wall_head_inside.numel() else torch.zeros(n, device=dev)
            w = self.w
            prep = self._prep_penalty(self.game_objects[i], seq[i, :, -1], batch.dead[i], t_last) if w["prep"] else 0.0
            reward[i] = (res.reward.float() + w["game"] * g.r_ts.float() - w["miss"] * missed - w["bad"] * bad
                         - w["bomb"] * bombs - w["wall"] * walls - w["prep"] * prep)
            mistakes[i] = missed + bad + bombs + walls
            hit[i, :, gsl] = g.cut
        return CandidateScores(reward=reward, hit=hit, mistakes=mistakes)

    def _prep_penalty(self, objs: SimObjects, last: torch.Tensor, dead: torch.Tensor, t_last: float) -> torch.Tensor:
        """``(N,)`` how far each candidate's sabers end from their colour's next note: for each colour,
        the first alive note due within ``prep_s`` after the chunk, the distance (m) in the hit plane
        (y, z) from the saber's blade at the chunk's last frame to the note, beyond ``prep_slack_m``,
        weighted by how soon the note comes (1 at the chunk's end, 0 at ``prep_s``). A chunk is
        otherwise blind to notes just after it, whose hands then cannot get there in time."""
        a, b = np.searchsorted(objs.note_time, [t_last, t_last + self.prep_s], side="right")
        out = torch.zeros(last.shape[0], device=last.device)
        if b <= a:
            return out
        hilt, tip = blade(last.float(), self.game.saber_length)  # (N, 2, 3)
        alive = ~dead[a:b].cpu().numpy() if dead.shape[0] >= b else np.ones(b - a, dtype=bool)
        for colour in (0, 1):
            js = np.nonzero((objs.note_colour[a:b] == colour) & alive)[0]
            if not len(js):
                continue
            j = a + int(js[0])
            target = objs.note_f[j, [K.F_Y, K.F_Z]].to(last.device)
            d = _segment_distance(target, hilt[:, colour, 1:3], tip[:, colour, 1:3])
            urgency = 1.0 - (float(objs.note_time[j]) - t_last) / self.prep_s
            out = out + urgency * (d - self.prep_slack).clamp_min(0)
        return out

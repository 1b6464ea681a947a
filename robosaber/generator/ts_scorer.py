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

import torch

from robosaber.game.objects import Difficulty
from robosaber.generator.config import GeneratorConfig
from robosaber.generator.keyframes import DEVICES, matrix_to_quat, sixd_to_matrix
from robosaber.generator.scorer import CandidateBatch, CandidateScores
from robosaber.torchsaber import score as ts_score
from robosaber.torchsaber.config import TorchSaberConfig, rule_set
from robosaber.torchsaber.objects import SimObjects, prepare_objects
from robosaber.torchsaber.simulate import simulate


def pose27_to_pos_quat(frames: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """``(..., 27)`` poses -> positions ``(..., 3, 3)`` and quaternions ``(..., 3, 4)`` (x, y, z, w)."""
    p = frames.unflatten(-1, (DEVICES, 9))
    return p[..., 0:3].contiguous(), matrix_to_quat(sixd_to_matrix(p[..., 3:9])).contiguous()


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
        b, n, t_len, _ = batch.frames.shape
        dev = batch.frames.device
        seq = torch.cat([batch.context[:, None, -1:].expand(b, n, 1, -1), batch.frames], dim=2)
        pos, quat = pose27_to_pos_quat(seq.float())  # (B, N, T+1, 3, 3|4)
        reward = torch.zeros(b, n, device=dev)
        hit = torch.zeros(b, n, batch.dead.shape[1], dtype=torch.bool, device=dev)
        for i in range(b):
            t_first = float(batch.t0_s[i]) - 1.0 / batch.fps  # the anchor frame
            t_last = t_first + t_len / batch.fps
            win = self.objects[i].window(t_first, t_last)
            sl = win.note_slice
            dead = batch.dead[i, sl][None].expand(n, -1)
            res = simulate(pos[i], quat[i], t_first, win, self.config, dead=dead, backend=self.backend)
            reward[i] = res.reward.float()
            hit[i, :, sl] = (res.outcome == ts_score.GOOD) | (res.outcome == ts_score.BAD)
        return CandidateScores(reward=reward, hit=hit)

"""Kinematic 3p generator: categorical codebook matching (Gumbel-Softmax VAE) + candidate selection.

Paper Sec. 3.3, 4.1, 4.2, Appendix C, Table 1. Public API:

* :class:`GeneratorConfig` (Table 1 defaults), :func:`tiny` (CPU tests)
* :class:`WindowStream` (training windows from any iterable of ``(Motion3p, Difficulty)`` pairs)
* :func:`train` -> :class:`TrainResult`, :func:`load_generator`
* :func:`play` / :func:`play_many` -> :class:`PlayResult`; scorers :class:`ProximityScorer` and
  ``robosaber.generator.ts_scorer.TorchSaberScorer`` (imports TorchSaber, so not re-exported here)
* :func:`play_metrics`, :func:`make_val_fn` (held-out evaluation for ``train``)
"""

from robosaber.generator.config import GeneratorConfig, tiny
from robosaber.generator.dataset import WindowStream, collate, windows_from_pair
from robosaber.generator.evaluate import make_val_fn, play_metrics
from robosaber.generator.infer import PlayResult, play, play_many
from robosaber.generator.model import GameBatch, Generator
from robosaber.generator.scorer import CandidateBatch, CandidateScores, ProximityScorer, Scorer
from robosaber.generator.train import TrainResult, load_generator, train

__all__ = [
    "CandidateBatch",
    "CandidateScores",
    "GameBatch",
    "Generator",
    "GeneratorConfig",
    "PlayResult",
    "ProximityScorer",
    "Scorer",
    "TrainResult",
    "WindowStream",
    "collate",
    "load_generator",
    "make_val_fn",
    "play",
    "play_many",
    "play_metrics",
    "tiny",
    "train",
    "windows_from_pair",
]

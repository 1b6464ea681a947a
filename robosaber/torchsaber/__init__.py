"""TorchSaber: a Warp-accelerated Beat Saber simulator and scorer with two rule sets.

Public API (see :mod:`robosaber.torchsaber.simulate` for the conventions)::

    from robosaber.torchsaber import TorchSaberConfig, prepare_objects, rule_set, simulate, score_motion

Rule sets by name: ``rule_set("torchsaber" | "torchsaber_paper" | "game", **overrides)`` (:data:`RULE_SETS`).
"""

from robosaber.torchsaber.config import RULE_SETS, TorchSaberConfig, rule_set
from robosaber.torchsaber.objects import SimObjects, prepare_objects
from robosaber.torchsaber.simulate import SimResult, score_motion, simulate
from robosaber.torchsaber.warp_setup import init_warp, warm_up

__all__ = [
    "RULE_SETS",
    "SimObjects",
    "SimResult",
    "TorchSaberConfig",
    "init_warp",
    "prepare_objects",
    "rule_set",
    "score_motion",
    "simulate",
    "warm_up",
]

"""TorchSaber: a Warp-accelerated Beat Saber simulator and scorer with two rule sets.

Public API (see :mod:`robosaber.torchsaber.simulate` for the conventions)::

    from robosaber.torchsaber import TorchSaberConfig, prepare_objects, simulate, score_motion
"""

from robosaber.torchsaber.config import TorchSaberConfig
from robosaber.torchsaber.objects import SimObjects, prepare_objects
from robosaber.torchsaber.simulate import SimResult, score_motion, simulate
from robosaber.torchsaber.warp_setup import init_warp, warm_up

__all__ = [
    "TorchSaberConfig",
    "SimObjects",
    "SimResult",
    "prepare_objects",
    "simulate",
    "score_motion",
    "init_warp",
    "warm_up",
]

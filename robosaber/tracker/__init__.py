"""Physics tracker: a full-body MuJoCo humanoid that follows 3p (head + two controller) targets.

Modules: ``body`` (MJCF from parameters), ``retarget`` (IK from 3p to the full body), ``backends``
(C MuJoCo on CPU, MuJoCo Warp on CUDA/CPU), ``env`` (vectorised tracking task), ``policy`` (PPO
actor-critic, IK baseline), ``train`` (PPO with checkpoints and resume), ``track`` (public API),
``evaluate`` (metrics), ``motions`` (synthetic swing motions).

Main entry points (imported lazily, so ``import robosaber.tracker.body`` stays light)::

    from robosaber.tracker import track, evaluate, BodyParams
    res = track(motions, BodyParams(hand_mass_scale=20.0), policy="models/tracker/policy.pt")
    print(evaluate(res).table())
"""

from __future__ import annotations

_EXPORTS = {
    "track": "robosaber.tracker.track", "TrackResult": "robosaber.tracker.track",
    "evaluate": "robosaber.tracker.evaluate", "TrackMetrics": "robosaber.tracker.evaluate",
    "BodyParams": "robosaber.tracker.body", "SimConfig": "robosaber.tracker.body",
    "train": "robosaber.tracker.train", "PPOConfig": "robosaber.tracker.train",
}


def __getattr__(name: str):
    if name in _EXPORTS:
        import importlib

        return getattr(importlib.import_module(_EXPORTS[name]), name)
    raise AttributeError(name)

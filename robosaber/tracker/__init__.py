"""Physics tracker: a full-body MuJoCo humanoid that follows 3p (head + two controller) targets.

Modules: ``body`` (MJCF from parameters), ``retarget`` (IK from 3p to the full body), ``backends``
(C MuJoCo on CPU, MuJoCo Warp on CUDA/CPU), ``env`` (vectorised tracking task), ``policy`` (PPO
actor-critic, IK baseline), ``train`` (PPO with checkpoints and resume), ``track`` (public API),
``evaluate`` (metrics), ``motions`` (synthetic swing motions).

Main entry points (the modules share their functions' names, so import from the modules)::

    from robosaber.tracker.body import BodyParams
    from robosaber.tracker.evaluate import evaluate
    from robosaber.tracker.track import track

    res = track(motions, BodyParams(hand_mass_scale=20.0), policy="models/tracker/policy.pt")
    print(evaluate(res).table())
"""

"""Held-out evaluation of a generator by playing maps, usable as ``train(..., val_fn=...)``.

:func:`play_metrics` plays every held-out difficulty (batched) and reports the mean executed
chunk reward, the fraction of notes the motion cut, and, when a TorchSaber config is given, the
whole-play TorchSaber score ``r_TS`` (paper eq. 13 over the entire generated motion, the held-out
metric of the paper's Fig. 12).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np
import torch

from robosaber.game.objects import Difficulty
from robosaber.generator.infer import PlayResult, play_many
from robosaber.generator.model import Generator
from robosaber.generator.scorer import Scorer


def whole_play_ts_score(results: Sequence[PlayResult], difficulties: Sequence[Difficulty], ts_config) -> list[float]:
    """TorchSaber ``r_TS`` of each played motion against its difficulty (imports TorchSaber)."""
    from robosaber.torchsaber.simulate import score_motion

    return [float(score_motion(r.motion, d, ts_config).r_ts.reshape(-1)[0]) for r, d in zip(results, difficulties)]


def slice_difficulty(difficulty: Difficulty, start_s: float, end_s: float | None) -> Difficulty:
    """The notes, bombs and walls of ``difficulty`` that start in ``[start_s, end_s)`` (arcs and chains
    dropped), for playing part of a map."""
    import dataclasses

    end = np.inf if end_s is None else float(end_s)

    def cut(objs):
        t = np.asarray(objs.time_s, dtype=float)
        keep = (t >= start_s) & (t < end)
        changes = {f.name: np.asarray(getattr(objs, f.name))[keep] for f in dataclasses.fields(objs)
                   if isinstance(getattr(objs, f.name), np.ndarray) and len(getattr(objs, f.name)) == len(t)}
        return dataclasses.replace(objs, **changes)

    return dataclasses.replace(difficulty, notes=cut(difficulty.notes), bombs=cut(difficulty.bombs), walls=cut(difficulty.walls),
                               arcs=[], chains=[])


#: Note rows by layer (0 bottom, 1 middle, 2 top).
ROWS = ("bottom", "middle", "top")


def mistake_report(difficulty: Difficulty, game: dict, max_times: int | None = None) -> dict:
    """Where a play went wrong under the game rules (``game``: ``SimResult.to_numpy()`` of one motion).

    Per row (``bottom``/``middle``/``top``): notes, misses (a miss or never cut) and bad cuts, and
    the miss fraction; ``miss_times_s`` / ``bad_times_s``: the notes' song times (the first
    ``max_times``, sorted); ``fail_time_s``: when the energy bar ran out (``None`` when it did not).
    """
    from robosaber.torchsaber import score as S

    outcome = np.asarray(game["outcome"]).reshape(-1, len(difficulty.notes))[0] if len(difficulty.notes) else np.zeros(0)
    layer = np.asarray(difficulty.notes.layer)
    times = np.asarray(difficulty.notes.time_s, dtype=float)
    missed, bad = S.missed(outcome), outcome == S.BAD
    rows = {}
    for k, name in enumerate(ROWS):
        on = layer == k
        n = int(on.sum())
        rows[name] = {"notes": n, "miss": int(missed[on].sum()), "bad": int(bad[on].sum()),
                      "miss_frac": float(missed[on].mean()) if n else None}
    ft = game.get("fail_time")
    ft = None if ft is None or not np.isfinite(np.asarray(ft, dtype=float).reshape(-1)[0]) else float(np.asarray(ft).reshape(-1)[0])
    cut = slice(None) if max_times is None else slice(0, max_times)
    return {
        "rows": rows,
        "miss_times_s": [round(float(t), 3) for t in np.sort(times[missed])[cut]],
        "bad_times_s": [round(float(t), 3) for t in np.sort(times[bad])[cut]],
        "fail_time_s": ft,
    }


def play_metrics(
    model: Generator,
    difficulties: Sequence[Difficulty],
    *,
    seeds: Sequence[int] | None = None,
    n_candidates: int = 64,
    lookahead_s: float = 2.0,
    argmax: bool = False,
    scorer: Scorer | None = None,
    device: str | torch.device | None = None,
    ts_config=None,
) -> dict[str, float]:
    """Play the difficulties (seed ``seeds[i]``, default 0) and average: ``reward`` (executed chunk
    reward), ``cut`` (fraction of notes cut) and, with ``ts_config``, ``ts`` (whole-play r_TS)."""
    seeds = [0] * len(difficulties) if seeds is None else list(seeds)
    res = play_many(
        model,
        difficulties,
        seeds,
        n_candidates=n_candidates,
        lookahead_s=lookahead_s,
        argmax=argmax,
        scorer=scorer,
        device=device,
    )
    out = {
        "reward": float(np.mean([r.reward.mean() for r in res])),
        "cut": float(np.mean([r.note_dead.mean() if len(r.note_dead) else 0.0 for r in res])),
    }
    if ts_config is not None:
        out["ts"] = float(np.mean(whole_play_ts_score(res, difficulties, ts_config)))
    return out


@torch.no_grad()
def map_dependence(model: Generator, difficulties: Sequence[Difficulty], step_s: float = 0.25,
                   lookahead_s: float = 2.0) -> float:
    """How much the game encoder's code distribution follows the map: the standard deviation over
    song time (anchors every ``step_s`` s, rest-pose history, so only the objects change) of
    softmax(z_game), averaged over channels and categories. About 0 means the encoder ignores the
    map (a collapsed model: its candidates are draws from one fixed distribution); trained models
    that use the map sit around 0.1-0.2 on the demo corpus."""
    from robosaber.generator.features import game_features, rest_pose
    from robosaber.generator.infer import map_end_s
    from robosaber.generator.model import GameBatch

    cfg = model.cfg
    dev = next(model.parameters()).device
    keys = ("notes", "notes_mask", "bombs", "bombs_mask", "walls", "walls_mask")
    stds = []
    for d in difficulties:
        ts = np.arange(0.0, map_end_s(d), step_s)
        if len(ts) < 2:
            continue
        hist = torch.from_numpy(np.tile(rest_pose(cfg.player_height_m), (len(ts), cfg.history, 1))).to(dev)
        f = game_features(d, ts, n=cfg.n_objects, lookahead_s=lookahead_s, floor_s=cfg.floor_s)
        z = model.game_logits(GameBatch(*(torch.from_numpy(getattr(f, k)).to(dev) for k in keys), hist))
        stds.append(float(z.softmax(-1).std(0).mean()))
    return float(np.mean(stds)) if stds else 0.0


def make_val_fn(
    difficulties: Sequence[Difficulty],
    scorer_factory: Callable[[], Scorer] | None = None,
    **kwargs,
) -> Callable[[Generator, int], dict[str, float]]:
    """A ``val_fn(model, step)`` for :func:`robosaber.generator.train.train` that calls
    :func:`play_metrics` (keyword arguments as there; a fresh scorer from ``scorer_factory`` each
    call, default the proximity scorer) and adds :func:`map_dependence` (logged as
    ``val_map_dependence``)."""

    def val_fn(model: Generator, step: int) -> dict[str, float]:
        scorer = scorer_factory() if scorer_factory is not None else None
        out = play_metrics(model, difficulties, scorer=scorer, **kwargs)
        out["map_dependence"] = map_dependence(model, difficulties, lookahead_s=kwargs.get("lookahead_s", 2.0))
        return out

    return val_fn

"""Training windows streamed from any iterable of ``(Motion3p, Difficulty)`` pairs.

A window is a short rollout of ``R = rollout_chunks`` consecutive chunks anchored at frame ``f0``
of one recording: the ``h`` history keyframes ending at ``f0`` (stride apart), then the ``R * K``
keyframes of the chunks, plus the game features at every chunk's anchor time
``t_k = t0 + (f0 + k * T) / fps``. Pairs are read one at a time and only a bounded shuffle buffer of
windows is held, so a lake table can be streamed through without being loaded.

Window arrays (numpy, float32 unless stated):

* ``keyframes`` ``(h + R*K, 27)`` world poses (TorchSaber frame, metres, 6-D rotations)
* ``notes`` ``(R, n, 14)``, ``bombs`` ``(R, n, 3)``, ``walls`` ``(R, n, 7)`` and their bool masks
  ``notes_mask`` etc. ``(R, n)`` (see :mod:`robosaber.generator.features`)
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator
from typing import Any

import numpy as np
import torch

from robosaber.errors import InputError
from robosaber.game.objects import Difficulty
from robosaber.generator.config import GeneratorConfig
from robosaber.generator.features import game_features
from robosaber.motion.types import Motion3p

Window = dict[str, np.ndarray]
Pair = tuple[Motion3p, Difficulty]

WINDOW_KEYS = ("keyframes", "notes", "notes_mask", "bombs", "bombs_mask", "walls", "walls_mask")


def window_count(n_frames: int, config: GeneratorConfig, count: int | None = None) -> int:
    """Windows :func:`windows_from_pair` makes from a recording of ``n_frames`` (0 when too short)."""
    count = config.windows_per_recording if count is None else count
    lo = (config.history - 1) * config.stride
    hi = n_frames - 1 - config.rollout_chunks * config.chunk_frames
    return max(count, 0) if hi >= lo else 0


def windows_from_pair(
    motion: Motion3p,
    difficulty: Difficulty,
    config: GeneratorConfig,
    rng: np.random.Generator,
    count: int | None = None,
) -> list[Window]:
    """Up to ``count`` (default ``config.windows_per_recording``) random windows of one recording.

    A recording shorter than one window gives no windows. Frame rates other than ``config.fps``
    raise :class:`InputError` (readers resample to 60 fps).
    """
    if abs(motion.fps - config.fps) > 1e-6:
        raise InputError(difficulty.filename or "motion", f"motion at {motion.fps} fps, generator expects {config.fps}")
    count = window_count(len(motion), config, count)
    h, s, t_, r = config.history, config.stride, config.chunk_frames, config.rollout_chunks
    lo = (h - 1) * s
    hi = len(motion) - 1 - r * t_
    if count == 0:
        return []
    pose = motion.to_pose27()
    anchors = rng.integers(lo, hi + 1, size=count)
    # One feature query for every chunk anchor of every window.
    times = motion.t0 + (anchors[:, None] + np.arange(r)[None, :] * t_) / motion.fps
    g = game_features(
        difficulty, times.reshape(-1), n=config.n_objects, lookahead_s=config.lookahead_s, floor_s=config.floor_s
    )

    def per_window(a: np.ndarray) -> np.ndarray:
        return a.reshape(count, r, *a.shape[1:])

    feats = {k: per_window(getattr(g, k)) for k in WINDOW_KEYS[1:]}
    out = []
    for i, f0 in enumerate(anchors):
        w = {"keyframes": pose[f0 - lo : f0 + r * t_ + 1 : s].astype(np.float32)}
        w.update({k: v[i] for k, v in feats.items()})
        out.append(w)
    return out


class WindowStream:
    """Re-iterable stream of shuffled training windows with cheap, exact restarts.

    ``pairs`` is a re-iterable of ``(Motion3p, Difficulty)`` (a list, or an object whose ``__iter__``
    restarts) or a zero-argument callable returning a fresh iterator. Windows of recording ``i`` in
    epoch ``e`` are drawn with ``numpy.random.default_rng([seed, e, i])``; consecutive recordings are
    grouped into blocks of at least ``config.shuffle_buffer`` windows, each block shuffled. So every
    ``iter()`` replays the same sequence, and :meth:`iter_from` skips whole blocks without computing
    their windows (what checkpoint resume uses). Shuffling never crosses a block: feed recordings in
    a random order (e.g. a shuffled lake scan) for batches mixing many sessions.
    """

    def __init__(
        self,
        pairs: Iterable[Pair] | Callable[[], Iterable[Pair]],
        config: GeneratorConfig,
        seed: int = 0,
        epoch: int = 0,
    ) -> None:
        self.pairs = pairs
        self.config = config
        self.seed = seed
        self.epoch = epoch

    def with_epoch(self, epoch: int) -> "WindowStream":
        return WindowStream(self.pairs, self.config, self.seed, epoch)

    def _pairs(self) -> Iterable[Pair]:
        return self.pairs() if callable(self.pairs) else self.pairs

    def __iter__(self) -> Iterator[Window]:
        return self.iter_from(0)

    def _flush(self, block: list[tuple[int, Pair]], block_index: int, drop: int) -> Iterator[Window]:
        ws: list[Window] = []
        for i, (motion, difficulty) in block:
            ws.extend(windows_from_pair(motion, difficulty, self.config, np.random.default_rng([self.seed, self.epoch, i])))
        order = np.random.default_rng([self.seed, self.epoch, block_index, 1]).permutation(len(ws))
        for j in order[drop:]:
            yield ws[j]

    def iter_from(self, skip: int) -> Iterator[Window]:
        """The stream without its first ``skip`` windows (blocks before them are not computed)."""
        cap = max(self.config.shuffle_buffer, 1)
        block: list[tuple[int, Pair]] = []
        n_block, b_index, seen = 0, 0, 0
        for i, pair in enumerate(self._pairs()):
            block.append((i, pair))
            n_block += window_count(len(pair[0]), self.config)
            if n_block < cap:
                continue
            if seen + n_block > skip:
                yield from self._flush(block, b_index, max(skip - seen, 0))
            seen += n_block
            block, n_block, b_index = [], 0, b_index + 1
        if block and seen + n_block > skip:
            yield from self._flush(block, b_index, max(skip - seen, 0))


def collate(windows: list[Window], device: torch.device | str = "cpu") -> dict[str, torch.Tensor]:
    """Stack windows into batch tensors ``(B, ...)`` on ``device``."""
    if not windows:
        raise InputError("windows", "cannot collate an empty list of windows")
    out: dict[str, Any] = {}
    for key in WINDOW_KEYS:
        try:
            arr = np.stack([w[key] for w in windows])
        except KeyError as e:
            raise InputError("windows", f"window lacks {key!r}") from e
        except ValueError as e:
            raise InputError("windows", f"windows disagree in {key!r} shape: {e}") from e
        out[key] = torch.from_numpy(arr).to(device)
    return out

"""Configuration of the kinematic 3p generator (Gumbel-Softmax VAE + game encoder).

Defaults are the paper's Table 1 where it gives a value; every other default is marked "ours" in
the field comment (the paper and the released code do not state it). ``tiny()`` is a small model for
CPU tests. Units: seconds, frames at ``fps``, metres.
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from robosaber.errors import InputError
from robosaber.motion.types import DEFAULT_FPS, REFERENCE_HEIGHT_M

MATCHING_CHOICES = ("jsd", "mse")


@dataclass(frozen=True)
class GeneratorConfig:
    """Hyper-parameters of the generator, its training and its candidate selection."""

    # --- chunks and history (Table 1) ---
    chunk_frames: int = 16  # T: frames per 3p chunk at fps
    stride: int = 4  # keyframe interval: 60 fps -> 15 fps keyframes
    history: int = 2  # h: keyframes of pose history fed to the game encoder
    fps: float = DEFAULT_FPS
    # --- game observation (Table 1; floor from the released loop) ---
    n_objects: int = 40  # n: token slots per object type (notes, bombs, walls)
    lookahead_s: float = 2.0  # s: default purview used in training
    floor_s: float = -0.1  # objects with time-to-arrival <= floor are out of purview
    # --- categorical code (Table 1) ---
    channels: int = 128  # C
    categories: int = 8  # D
    gumbel_tau: float = 1.0
    #: Code logits are layer-normalised over the D categories and scaled by this (0 = off). Without it
    #: the wide read-outs saturate the softmax within a few Adam steps, before the code depends on the
    #: input, and the straight-through gradient vanishes (the codebook collapses to one code).
    logit_norm_scale: float = 3.0
    # --- matching (Table 1: JSD weight; MSE weight is Starke et al.'s implicit 1) ---
    matching: str = "jsd"  # "jsd" (eq. 4) or "mse" (one-hot sample MSE, Starke et al. 2024)
    jsd_weight: float = 1e-4  # lambda_Match
    mse_weight: float = 1.0
    # --- candidate reward weights (Table 1, eq. 8) ---
    lambda_bomb: float = 1.0
    lambda_obstacle: float = 1.0
    # --- networks (Table 1: layers, heads, activation; widths are ours) ---
    game_layers: int = 4
    heads: int = 4
    activation: str = "silu"
    d_model: int = 256  # ours
    ff_dim: int = 1024  # ours
    vae_layers: int = 4  # ours (the auto-encoder's depth is not given)
    dropout: float = 0.0
    # --- training (Table 1: lr, batch composition) ---
    lr: float = 5e-5
    weight_decay: float = 0.0  # ours
    grad_clip: float = 1.0  # ours
    samples_per_batch: int = 64  # recordings contributing to one batch
    segments_per_batch: int = 512  # windows per batch
    rollout_chunks: int = 4  # ours: consecutive chunks per window (needed by scheduled sampling)
    shuffle_buffer: int = 4096  # ours: windows held for shuffling across recordings
    # --- scheduled sampling (ours: MVAE-style linear ramp of the probability) ---
    scheduled_sampling: bool = True
    ss_start_step: int = 5_000
    ss_end_step: int = 50_000
    ss_max_prob: float = 1.0
    # --- bookkeeping ---
    player_height_m: float = REFERENCE_HEIGHT_M
    seed: int = 0
    log_every: int = 50
    val_every: int = 1_000
    checkpoint_every: int = 1_000
    keep_checkpoints: int = 3

    def __post_init__(self) -> None:
        src = "GeneratorConfig"
        if self.chunk_frames % self.stride != 0:
            raise InputError(src, f"chunk_frames {self.chunk_frames} is not a multiple of stride {self.stride}")
        if self.matching not in MATCHING_CHOICES:
            raise InputError(src, f"matching must be one of {MATCHING_CHOICES}, got {self.matching!r}")
        if self.d_model % self.heads != 0 or self.d_model % 2 != 0:
            raise InputError(src, f"d_model {self.d_model} must be even and divisible by heads {self.heads}")
        if self.history < 1 or self.rollout_chunks < 1 or self.n_objects < 1:
            raise InputError(src, "history, rollout_chunks and n_objects must be >= 1")
        if self.segments_per_batch % self.samples_per_batch != 0:
            raise InputError(
                src,
                f"segments_per_batch {self.segments_per_batch} is not a multiple of samples_per_batch "
                f"{self.samples_per_batch}",
            )
        if self.activation not in ("silu", "gelu", "relu"):
            raise InputError(src, f"unknown activation {self.activation!r}")

    # --- derived quantities ---
    @property
    def keyframes(self) -> int:
        """K: keyframes per chunk (T / stride)."""
        return self.chunk_frames // self.stride

    @property
    def windows_per_recording(self) -> int:
        """Windows drawn from each (motion, difficulty) pair: segments / samples per batch."""
        return self.segments_per_batch // self.samples_per_batch

    @property
    def window_frames(self) -> int:
        """Frames a training window spans: history keyframes before the anchor + the rollout."""
        return (self.history - 1) * self.stride + 1 + self.rollout_chunks * self.chunk_frames

    def ss_prob(self, step: int) -> float:
        """Probability of feeding the model's own history at a training step (0 when disabled)."""
        if not self.scheduled_sampling or step < self.ss_start_step:
            return 0.0
        span = max(self.ss_end_step - self.ss_start_step, 1)
        return self.ss_max_prob * min(1.0, (step - self.ss_start_step) / span)

    # --- (de)serialisation ---
    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any], source: str = "config") -> "GeneratorConfig":
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(d) - names)
        if unknown:
            raise InputError(source, f"unknown generator config keys {unknown}")
        return cls(**d)

    def save(self, path: str | Path) -> None:
        Path(path).write_text(json.dumps(self.to_dict(), indent=2, sort_keys=True))

    @classmethod
    def load(cls, path: str | Path) -> "GeneratorConfig":
        try:
            d = json.loads(Path(path).read_text())
        except (OSError, json.JSONDecodeError) as e:
            raise InputError(str(path), f"cannot read generator config: {e}") from e
        return cls.from_dict(d, source=str(path))

    def replace(self, **changes: Any) -> "GeneratorConfig":
        return dataclasses.replace(self, **changes)


def tiny(**changes: Any) -> GeneratorConfig:
    """A small configuration for CPU tests (a few thousand parameters, batches of 8 windows)."""
    base = dict(
        n_objects=8,
        channels=16,
        categories=4,
        game_layers=1,
        vae_layers=1,
        heads=2,
        d_model=32,
        ff_dim=64,
        samples_per_batch=2,
        segments_per_batch=8,
        rollout_chunks=2,
        shuffle_buffer=32,
        lr=3e-3,
        ss_start_step=0,
        ss_end_step=10,
        ss_max_prob=0.5,
        log_every=1,
        val_every=5,
        checkpoint_every=5,
    )
    base.update(changes)
    return GeneratorConfig(**base)


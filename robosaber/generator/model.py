"""Categorical codebook matching (paper Sec. 4.1): a Gumbel-Softmax VAE over 3p chunks and a
transformer game encoder predicting the same categorical code from game objects and pose history.

* ``Generator.vae.encode``: keyframes ``(B, K, 27)`` -> logits ``z_3p`` ``(B, C, D)`` (transformer
  over K x 3 device tokens).
* ``Generator.vae.decode``: code ``(B, C, D)`` (one-hot or soft) -> keyframes ``(B, K, 27)``.
* ``Generator.game_logits``: objects + last ``h`` keyframes -> logits ``z_game`` ``(B, C, D)`` (transformer
  over ``3n + h`` tokens plus a read-out token; MLP embeddings, sinusoidal positions from the
  time-to-arrival (objects) or the history index, and a higher-frequency domain encoding).

Poses in and out are world poses (TorchSaber frame, metres, 6-D rotations); the networks work in
the space of :func:`robosaber.generator.features.to_net`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from torch import nn

from robosaber.generator.config import GeneratorConfig
from robosaber.generator.features import BOMB_DIM, NOTE_DIM, WALL_DIM, from_net, to_net
from robosaber.generator.keyframes import POSE_DIM

#: Positions on the sinusoidal scale are in frames (tta * fps), so one frame is resolvable.
_TIME_SCALE_BASE = 10_000.0


@dataclass
class GameBatch:
    """Game-encoder input on one device: object tokens, masks (True = present), world history."""

    notes: torch.Tensor  # (B, n, NOTE_DIM)
    notes_mask: torch.Tensor  # (B, n) bool
    bombs: torch.Tensor  # (B, n, BOMB_DIM)
    bombs_mask: torch.Tensor
    walls: torch.Tensor  # (B, n, WALL_DIM)
    walls_mask: torch.Tensor
    history: torch.Tensor  # (B, h, 27) world keyframes, oldest first

    def to(self, device: torch.device | str) -> "GameBatch":
        return GameBatch(*(getattr(self, f).to(device) for f in self.__dataclass_fields__))


def sinusoid(position: torch.Tensor, dim: int, base: float = _TIME_SCALE_BASE) -> torch.Tensor:
    """Standard sinusoidal encoding ``(..., dim)`` of real-valued positions ``(...)``."""
    half = dim // 2
    freq = torch.exp(-math.log(base) * torch.arange(half, device=position.device, dtype=torch.float32) / half)
    ang = position[..., None].float() * freq
    return torch.stack([torch.sin(ang), torch.cos(ang)], dim=-1).flatten(-2)


def domain_encoding(domain: int, dim: int, device: torch.device) -> torch.Tensor:
    """Higher-frequency sinusoid identifying a token domain (notes, bombs, walls, history)."""
    half = dim // 2
    freq = 2 * math.pi * torch.arange(half, device=device, dtype=torch.float32) / half
    ang = domain * freq
    return torch.stack([torch.sin(ang), torch.cos(ang)], dim=-1).flatten(-2)


def _act(name: str) -> nn.Module:
    return {"silu": nn.SiLU(), "gelu": nn.GELU(), "relu": nn.ReLU()}[name]


def _mlp(i: int, h: int, o: int, act: str) -> nn.Sequential:
    return nn.Sequential(nn.Linear(i, h), _act(act), nn.Linear(h, o))


def _transformer(cfg: GeneratorConfig, layers: int) -> nn.TransformerEncoder:
    layer = nn.TransformerEncoderLayer(
        d_model=cfg.d_model,
        nhead=cfg.heads,
        dim_feedforward=cfg.ff_dim,
        dropout=cfg.dropout,
        activation=_act(cfg.activation),
        batch_first=True,
        norm_first=True,
    )
    # Nested-tensor fast path changes numerics between padded and unpadded batches; keep it off.
    return nn.TransformerEncoder(layer, layers, enable_nested_tensor=False)


def gumbel_noise(
    like: torch.Tensor, generator: torch.Generator | None = None, uniform: torch.Tensor | None = None
) -> torch.Tensor:
    """Standard Gumbel noise shaped like ``like``, from ``uniform`` (same shape) or drawn with
    ``generator`` on ``like``'s device, so that sampling is reproducible."""
    if uniform is None:
        uniform = torch.rand(like.shape, generator=generator, device=like.device, dtype=like.dtype)
    u = uniform.to(device=like.device, dtype=like.dtype)
    e = (-torch.log(u.clamp_min(1e-20))).clamp_min(1e-20)  # Exp(1) noise
    return -torch.log(e)


def gumbel_onehot(
    logits: torch.Tensor,
    tau: float = 1.0,
    generator: torch.Generator | None = None,
    uniform: torch.Tensor | None = None,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Straight-through Gumbel-Softmax over the last dim: ``(hard one-hot with soft gradient, soft)``.

    Noise as :func:`gumbel_noise`.
    """
    soft = torch.softmax((logits + gumbel_noise(logits, generator, uniform)) / tau, dim=-1)
    hard = torch.nn.functional.one_hot(soft.argmax(-1), logits.shape[-1]).to(soft.dtype)
    return hard - soft.detach() + soft, soft


def argmax_onehot(logits: torch.Tensor) -> torch.Tensor:
    """The most likely code (one-hot per channel)."""
    return torch.nn.functional.one_hot(logits.argmax(-1), logits.shape[-1]).to(logits.dtype)


def jsd_match(logits_a: torch.Tensor, logits_b: torch.Tensor) -> torch.Tensor:
    """Eq. 4: ``KL(a || M) + KL(b || M)``, ``M = (a + b) / 2``, per channel over categories, summed over
    the C channels (the KL of the product distribution) and averaged over the batch. ``(B, C, D)``."""
    la = torch.log_softmax(logits_a, -1)
    lb = torch.log_softmax(logits_b, -1)
    lm = torch.logsumexp(torch.stack([la, lb]), dim=0) - math.log(2.0)
    kl_a = (la.exp() * (la - lm)).sum(-1)
    kl_b = (lb.exp() * (lb - lm)).sum(-1)
    return (kl_a + kl_b).sum(-1).mean()


def mse_match(hard_a: torch.Tensor, hard_b: torch.Tensor) -> torch.Tensor:
    """Starke et al. (2024): MSE between the two straight-through one-hot samples ``(B, C, D)``."""
    return ((hard_a - hard_b) ** 2).mean()


def normalise_logits(z: torch.Tensor, cfg: GeneratorConfig) -> torch.Tensor:
    """Layer-normalise ``(B, C, D)`` code logits over the categories and scale them (see config)."""
    if cfg.logit_norm_scale <= 0:
        return z
    return torch.nn.functional.layer_norm(z, (z.shape[-1],)) * cfg.logit_norm_scale


class ChunkVAE(nn.Module):
    """Gumbel-Softmax auto-encoder of keyframe chunks (transformer encoder and decoder)."""

    def __init__(self, cfg: GeneratorConfig) -> None:
        super().__init__()
        self.cfg = cfg
        k, d, cd = cfg.keyframes, cfg.d_model, cfg.channels * cfg.categories
        self.tokens = k * 3
        self.embed = _mlp(9, cfg.ff_dim, d, cfg.activation)
        self.encoder = _transformer(cfg, cfg.vae_layers)
        self.to_logits = _mlp(self.tokens * d, cfg.ff_dim, cd, cfg.activation)
        self.from_code = _mlp(cd, cfg.ff_dim, self.tokens * d, cfg.activation)
        self.decoder = _transformer(cfg, cfg.vae_layers)
        self.unembed = _mlp(d, cfg.ff_dim, 9, cfg.activation)
        self.register_buffer("pos", sinusoid(torch.arange(self.tokens), d, 10_000.0), persistent=False)

    def encode(self, keys: torch.Tensor) -> torch.Tensor:
        """World keyframes ``(B, K, 27)`` -> logits ``(B, C, D)``."""
        x = to_net(keys, self.cfg.player_height_m).unflatten(-1, (3, 9)).flatten(-3, -2)  # (B, 3K, 9)
        h = self.encoder(self.embed(x) + self.pos)
        return normalise_logits(self.to_logits(h.flatten(-2)).unflatten(-1, (self.cfg.channels, self.cfg.categories)), self.cfg)

    def decode(self, code: torch.Tensor) -> torch.Tensor:
        """Code ``(B, C, D)`` -> world keyframes ``(B, K, 27)`` (6-D rotations not yet orthonormal)."""
        h = self.from_code(code.flatten(-2)).unflatten(-1, (self.tokens, self.cfg.d_model))
        x = self.unembed(self.decoder(h + self.pos))  # (B, 3K, 9)
        x = x.unflatten(-2, (self.cfg.keyframes, 3)).flatten(-2)
        return from_net(x, self.cfg.player_height_m)


class GameEncoder(nn.Module):
    """Transformer over object tokens and the pose history -> code logits ``(B, C, D)``."""

    def __init__(self, cfg: GeneratorConfig) -> None:
        super().__init__()
        self.cfg = cfg
        d = cfg.d_model
        self.note_mlp = _mlp(NOTE_DIM, cfg.ff_dim, d, cfg.activation)
        self.bomb_mlp = _mlp(BOMB_DIM, cfg.ff_dim, d, cfg.activation)
        self.wall_mlp = _mlp(WALL_DIM, cfg.ff_dim, d, cfg.activation)
        self.hist_mlp = _mlp(POSE_DIM, cfg.ff_dim, d, cfg.activation)
        self.readout = nn.Parameter(torch.zeros(d))
        self.encoder = _transformer(cfg, cfg.game_layers)
        self.head = _mlp(d, cfg.ff_dim, cfg.channels * cfg.categories, cfg.activation)

    def _objects(self, x: torch.Tensor, mask: torch.Tensor, mlp: nn.Module, domain: int) -> torch.Tensor:
        tta = x[..., -1]
        e = mlp(x) + sinusoid(tta * self.cfg.fps, self.cfg.d_model)
        e = e + domain_encoding(domain, self.cfg.d_model, x.device)
        return e * mask[..., None]  # unused slots are zero vectors (and masked in attention)

    def forward(self, g: GameBatch) -> torch.Tensor:
        d = self.cfg.d_model
        b, h = g.history.shape[0], g.history.shape[1]
        hist = self.hist_mlp(to_net(g.history, self.cfg.player_height_m))
        hist = hist + sinusoid(torch.arange(h, device=hist.device), d) + domain_encoding(3, d, hist.device)
        tokens = torch.cat(
            [
                self._objects(g.notes, g.notes_mask, self.note_mlp, 0),
                self._objects(g.bombs, g.bombs_mask, self.bomb_mlp, 1),
                self._objects(g.walls, g.walls_mask, self.wall_mlp, 2),
                hist,
                self.readout.expand(b, 1, d),
            ],
            dim=1,
        )
        present = torch.cat(
            [g.notes_mask, g.bombs_mask, g.walls_mask, torch.ones(b, h + 1, dtype=torch.bool, device=hist.device)],
            dim=1,
        )
        out = self.encoder(tokens, src_key_padding_mask=~present)
        return normalise_logits(self.head(out[:, -1]).unflatten(-1, (self.cfg.channels, self.cfg.categories)), self.cfg)


class Generator(nn.Module):
    """The whole kinematic 3p generator: chunk VAE + game encoder, with the training loss."""

    def __init__(self, cfg: GeneratorConfig) -> None:
        super().__init__()
        self.cfg = cfg
        self.vae = ChunkVAE(cfg)
        self.game = GameEncoder(cfg)

    def game_logits(self, g: GameBatch) -> torch.Tensor:
        return self.game(g)

    def chunk_loss(
        self, keys: torch.Tensor, g: GameBatch, generator: torch.Generator | None = None
    ) -> tuple[torch.Tensor, dict[str, torch.Tensor], torch.Tensor]:
        """Loss of one chunk step: eq. 3 (on keyframes) + weighted matching (eq. 4 or MSE).

        Returns ``(loss, parts, z_game)``; ``parts`` holds detached ``recon`` and ``match``.
        """
        cfg = self.cfg
        z3p = self.vae.encode(keys)
        hard3p, _ = gumbel_onehot(z3p, cfg.gumbel_tau, generator)
        recon_keys = self.vae.decode(hard3p)
        # Eq. 3: squared error summed over the 27 features, averaged over keyframes and batch.
        recon = ((recon_keys - keys) ** 2).sum(-1).mean()
        zgame = self.game(g)
        if cfg.matching == "jsd":
            match = jsd_match(z3p, zgame)
            loss = recon + cfg.jsd_weight * match
        else:
            hardg, _ = gumbel_onehot(zgame, cfg.gumbel_tau, generator)
            match = mse_match(hard3p, hardg)
            loss = recon + cfg.mse_weight * match
        return loss, {"recon": recon.detach(), "match": match.detach()}, zgame

    @torch.no_grad()
    def sample_keys(
        self,
        zgame: torch.Tensor,
        n: int,
        generator: torch.Generator | None = None,
        argmax: bool = False,
        uniform: torch.Tensor | None = None,
    ) -> torch.Tensor:
        """Decode ``n`` sampled codes per row of ``zgame`` ``(B, C, D)`` -> keyframes ``(B, n, K, 27)``.

        ``uniform`` ``(B, n, C, D)`` fixes the Gumbel noise; ``argmax`` decodes the most likely code.
        """
        b = zgame.shape[0]
        if argmax:
            code = argmax_onehot(zgame)[:, None].expand(b, n, *zgame.shape[1:])
        else:
            # The hard sample is the argmax of logits + noise; no softmax needed without gradients.
            logits = zgame[:, None].expand(b, n, *zgame.shape[1:])
            pick = (logits + gumbel_noise(logits, generator, uniform)).argmax(-1)
            code = torch.nn.functional.one_hot(pick, zgame.shape[-1]).to(zgame.dtype)
        return self.vae.decode(code.flatten(0, 1)).unflatten(0, (b, n))

"""Deep factorization machine (DeepFM, Guo et al. IJCAI 2017) for personalised score prediction.

Why our own implementation: the paper used the reference ``rixwew/pytorch-fm`` (``torchfm``), which has
been unmaintained since 2020 and breaks on NumPy >= 1.24 (it uses the removed ``np.long``). The model
is small, so it is re-implemented here in plain PyTorch following the same structure
(docs/reference-systems.md section 5):

* every field (player, map, optionally more categorical fields) is one categorical index; all fields
  share one ``Embedding(sum(field_dims), k)``, field ``i`` offset by the sizes of fields ``< i``;
* first-order term: ``Embedding(sum(field_dims), 1)`` summed over fields, plus a bias;
* FM pairwise term: ``0.5 * sum_k[(sum_i v_ik)^2 - sum_i v_ik^2]`` (all field pairs in O(n k));
* deep part: flattened field embeddings -> (Linear -> BatchNorm -> ReLU -> Dropout) per hidden layer
  -> Linear(1), zero-initialised (the deep part starts at 0);
* output = first order + FM + deep part. Unlike pytorch-fm there is no sigmoid: the target is a
  quantile-normalised score (standard normal), trained with MSE.

Defaults are the paper's (Sec. 6): embedding 16, two hidden layers of 8, dropout 0.5.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import nn


def fm_pairwise(embeddings: torch.Tensor) -> torch.Tensor:
    """FM second-order term ``sum_{i<j} <v_i, v_j>`` for ``embeddings`` of shape (batch, fields, k)."""
    square_of_sum = embeddings.sum(dim=1).pow(2)
    sum_of_square = embeddings.pow(2).sum(dim=1)
    return 0.5 * (square_of_sum - sum_of_square).sum(dim=1)


class DeepFM(nn.Module):
    """DeepFM regressor over categorical fields.

    ``forward`` takes a LongTensor of shape (batch, n_fields) with per-field indices in
    ``[0, field_dims[i])`` and returns predictions of shape (batch,).
    """

    def __init__(
        self,
        field_dims: Sequence[int],
        embed_dim: int = 16,
        mlp_dims: Sequence[int] = (8, 8),
        dropout: float = 0.5,
    ) -> None:
        super().__init__()
        dims = [int(d) for d in field_dims]
        if not dims or min(dims) < 1:
            raise ValueError(f"field_dims must be positive, got {field_dims}")
        if embed_dim < 1:
            raise ValueError(f"embed_dim must be >= 1, got {embed_dim}")
        self.field_dims = tuple(dims)
        self.embed_dim = int(embed_dim)
        offsets = torch.zeros(len(dims), dtype=torch.long)
        offsets[1:] = torch.cumsum(torch.tensor(dims[:-1], dtype=torch.long), dim=0)
        self.register_buffer("offsets", offsets)
        total = sum(dims)
        self.embedding = nn.Embedding(total, self.embed_dim)
        nn.init.xavier_uniform_(self.embedding.weight)  # as pytorch-fm
        # Zero-initialised first order (pytorch-fm uses N(0, 1)): with unit-variance targets an N(0, 1)
        # start adds ~n_fields of output variance that a 1e-3 learning rate takes thousands of steps
        # to unlearn.
        self.linear = nn.Embedding(total, 1)
        nn.init.zeros_(self.linear.weight)
        self.bias = nn.Parameter(torch.zeros(1))
        layers: list[nn.Module] = []
        width = len(dims) * self.embed_dim
        for hidden in mlp_dims:
            layers += [nn.Linear(width, int(hidden)), nn.BatchNorm1d(int(hidden)), nn.ReLU(), nn.Dropout(dropout)]
            width = int(hidden)
        head = nn.Linear(width, 1)
        # Zero-initialised head: the deep part starts at 0 (as the first order), so an untrained
        # model outputs only the small FM term -- with a fitted offset, the model starts at the offset.
        nn.init.zeros_(head.weight)
        nn.init.zeros_(head.bias)
        layers.append(head)
        self.mlp = nn.Sequential(*layers)

    def field_embeddings(self, x: torch.Tensor) -> torch.Tensor:
        """Embeddings of shape (batch, n_fields, k) for field indices ``x`` of shape (batch, n_fields)."""
        return self.embedding(x + self.offsets)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if x.ndim != 2 or x.shape[1] != len(self.field_dims):
            raise ValueError(f"expected (batch, {len(self.field_dims)}) indices, got {tuple(x.shape)}")
        idx = x + self.offsets
        emb = self.embedding(idx)
        first = self.linear(idx).sum(dim=(1, 2)) + self.bias
        deep = self.mlp(emb.flatten(start_dim=1)).squeeze(1)
        return first + fm_pairwise(emb) + deep

"""Quantile normalisation of scores to a standard normal, and its inverse.

Scores are heavily skewed (most plays land near the top of the range), so the model is trained on
their normal scores instead (paper Sec. 6, after Bolstad et al. 2003): each score is replaced by the
standard-normal quantile of its mid-rank, ``z = Phi^-1((rank - 0.5) / n)`` with tied scores sharing
their average rank. A fitted :class:`QuantileNormaliser` keeps its reference distribution, so new
scores map into the same z space (by interpolating the empirical CDF) and predicted z values map back
to score space (by interpolating the reference quantile function).

The normal CDF and its inverse come from ``torch.special`` (torch is already a dependency; scipy is
not).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from robosaber.errors import InputError


def normal_ppf(p: np.ndarray) -> np.ndarray:
    """Standard-normal quantile function (inverse CDF), elementwise, float64."""
    return torch.special.ndtri(torch.as_tensor(np.asarray(p, dtype=np.float64))).numpy()


def normal_cdf(z: np.ndarray) -> np.ndarray:
    """Standard-normal CDF, elementwise, float64."""
    return torch.special.ndtr(torch.as_tensor(np.asarray(z, dtype=np.float64))).numpy()


def _finite_1d(scores: np.ndarray, source: str) -> np.ndarray:
    x = np.asarray(scores, dtype=np.float64)
    if x.ndim != 1 or x.size == 0:
        raise InputError(source, f"need a non-empty 1-D array of scores, got shape {x.shape}")
    if not np.all(np.isfinite(x)):
        raise InputError(source, "scores contain NaN or infinity")
    return x


def _mid_cdf(x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Unique sorted values, their mid-rank CDF ``(avg_rank - 0.5) / n`` and the inverse index."""
    values, inverse, counts = np.unique(x, return_inverse=True, return_counts=True)
    first_rank = np.cumsum(counts) - counts + 1
    avg_rank = first_rank + (counts - 1) / 2.0
    return values, (avg_rank - 0.5) / x.size, inverse


def quantile_normalise(scores: np.ndarray) -> np.ndarray:
    """Normal scores of ``scores``: ``Phi^-1((rank - 0.5) / n)``, ties averaged; mean 0, sd ~1."""
    x = _finite_1d(scores, "quantile_normalise")
    _, p, inverse = _mid_cdf(x)
    return normal_ppf(p)[inverse]


@dataclass(frozen=True)
class QuantileNormaliser:
    """Maps scores to and from standard-normal space through a reference score distribution.

    ``values`` are the reference's distinct scores (sorted), ``cdf`` their mid-rank CDF values.
    Scores outside the reference range map to the reference's extreme quantiles.
    """

    values: np.ndarray
    cdf: np.ndarray

    @classmethod
    def fit(cls, reference_scores: np.ndarray) -> QuantileNormaliser:
        """Fit on a reference distribution (e.g. all training scores)."""
        x = _finite_1d(reference_scores, "QuantileNormaliser.fit")
        values, p, _ = _mid_cdf(x)
        return cls(values=values, cdf=p)

    def transform(self, scores: np.ndarray) -> np.ndarray:
        """Scores -> z. On the reference scores this equals :func:`quantile_normalise`."""
        x = _finite_1d(scores, "QuantileNormaliser.transform")
        return normal_ppf(np.interp(x, self.values, self.cdf))

    def inverse(self, z: np.ndarray) -> np.ndarray:
        """z -> scores, by the reference's (interpolated) quantile function."""
        zz = _finite_1d(np.atleast_1d(z), "QuantileNormaliser.inverse")
        return np.interp(normal_cdf(zz), self.cdf, self.values)

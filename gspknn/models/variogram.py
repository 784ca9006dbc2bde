"""Empirical semivariogram over input-space lag bins (the kriging term of paper eq. 8).

For lag bin k holding the N_k sample pairs (i, j), i < j, whose input-space Euclidean distance
``||x_i - x_j||`` lies in ``[edge_k, edge_{k+1})``::

    gamma(h_k) = 1 / (2 N_k) * sum_{(i, j) in bin k} (z_i - z_j) ** 2

The pairs and their bins depend only on the training inputs, so :func:`lag_bins` computes them
once; :func:`semivariogram` then evaluates gamma for one target vector ``(n,)`` or for the
outputs of many networks at once ``(P, n)`` (one row per PSO particle) without any Python loop.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

__all__ = ["LagBins", "lag_bins", "semivariogram"]


@dataclass(frozen=True)
class LagBins:
    """Sample pairs grouped by input-space lag (only non-empty bins are kept).

    Attributes:
        i, j: ``(n_pairs,)`` int64 indices of each pair (i < j).
        bin_index: ``(n_pairs,)`` int64 bin of each pair, in ``[0, n_bins)``.
        counts: ``(n_bins,)`` N_k, all > 0.
        lower, upper: ``(n_bins,)`` lag interval of each kept bin.
        mean_distance: ``(n_bins,)`` mean pair distance in each bin (the lag h_k).
        n_samples: number of samples the indices refer to.
    """

    i: torch.Tensor
    j: torch.Tensor
    bin_index: torch.Tensor
    counts: torch.Tensor
    lower: torch.Tensor
    upper: torch.Tensor
    mean_distance: torch.Tensor
    n_samples: int

    @property
    def n_bins(self) -> int:
        """m of eq. 8: the number of non-empty lag bins."""
        return int(self.counts.numel())

    @property
    def n_pairs(self) -> int:
        return int(self.i.numel())


def lag_bins(
    X: np.ndarray | torch.Tensor,
    *,
    n_lags: int = 10,
    max_lag: float | None = None,
    edges: np.ndarray | None = None,
    max_pairs: int | None = None,
    random_state: int | None = None,
) -> LagBins:
    """Group all sample pairs of ``X`` (n, p) into lag bins by Euclidean distance.

    By default ``n_lags`` equal-width bins cover ``[0, max_lag]``, and ``max_lag`` is half the
    largest pairwise distance (the usual geostatistical rule: long-lag estimates rest on few
    pairs near the domain's edge). Explicit increasing ``edges`` override both. Pairs beyond
    the last edge are dropped; the last bin is closed on the right. Empty bins are removed.
    If ``max_pairs`` is set and there are more pairs, a uniform random subset of that size is
    kept (seeded by ``random_state``) to bound memory for large n.
    """
    x = np.asarray(X, dtype=np.float64)
    if x.ndim != 2:
        raise ValueError(f"X must be 2-D (n_samples, n_features), got shape {x.shape}")
    if not np.all(np.isfinite(x)):
        raise ValueError("X contains NaN or infinity")
    n = x.shape[0]
    if n < 2:
        raise ValueError(f"lag_bins needs at least 2 samples, got n_samples = {n}")
    iu, ju = np.triu_indices(n, k=1)
    if max_pairs is not None:
        if max_pairs < 1:
            raise ValueError(f"max_pairs must be >= 1, got {max_pairs}")
        if iu.size > max_pairs:
            rng = np.random.default_rng(random_state)
            keep = np.sort(rng.choice(iu.size, size=max_pairs, replace=False))
            iu, ju = iu[keep], ju[keep]
    d = np.sqrt(((x[iu] - x[ju]) ** 2).sum(axis=1))

    if edges is None:
        if n_lags < 1:
            raise ValueError(f"n_lags must be >= 1, got {n_lags}")
        if max_lag is None:
            max_lag = 0.5 * float(d.max())
        if not max_lag > 0:
            raise ValueError(f"max_lag must be > 0, got {max_lag} (are all inputs identical?)")
        e = np.linspace(0.0, float(max_lag), n_lags + 1)
    else:
        e = np.asarray(edges, dtype=np.float64)
        if e.ndim != 1 or e.size < 2 or not np.all(np.diff(e) > 0) or e[0] < 0:
            raise ValueError("edges must be a 1-D increasing array of >= 2 non-negative values")

    inside = (d >= e[0]) & (d <= e[-1])
    iu, ju, d = iu[inside], ju[inside], d[inside]
    b = np.clip(np.searchsorted(e, d, side="right") - 1, 0, e.size - 2)
    counts = np.bincount(b, minlength=e.size - 1)
    kept = np.flatnonzero(counts > 0)
    remap = np.full(e.size - 1, -1, dtype=np.int64)
    remap[kept] = np.arange(kept.size)
    b = remap[b]
    sums = np.bincount(b, weights=d, minlength=kept.size)
    c = counts[kept]
    return LagBins(
        i=torch.as_tensor(iu, dtype=torch.int64),
        j=torch.as_tensor(ju, dtype=torch.int64),
        bin_index=torch.as_tensor(b, dtype=torch.int64),
        counts=torch.as_tensor(c, dtype=torch.float64),
        lower=torch.as_tensor(e[kept], dtype=torch.float64),
        upper=torch.as_tensor(e[kept + 1], dtype=torch.float64),
        mean_distance=torch.as_tensor(sums / np.maximum(c, 1), dtype=torch.float64),
        n_samples=n,
    )


def semivariogram(z: torch.Tensor, bins: LagBins) -> torch.Tensor:
    """gamma(h_k) of ``z`` over ``bins``: ``(n,) -> (m,)`` or batched ``(P, n) -> (P, m)``.

    Differentiable in ``z`` (used inside the eq. 8 loss during gradient refinement).
    """
    z = torch.as_tensor(z)
    if z.shape[-1] != bins.n_samples or z.ndim not in (1, 2):
        raise ValueError(
            f"z must have shape (n,) or (P, n) with n = {bins.n_samples}, got {tuple(z.shape)}"
        )
    squeeze = z.ndim == 1
    # samples along rows, networks along columns: each pair gathers two contiguous rows
    zt = (z[:, None] if squeeze else z.T).contiguous()
    dev = zt.device
    diff = zt.index_select(0, bins.i.to(dev)) - zt.index_select(0, bins.j.to(dev))
    out = torch.zeros((bins.n_bins, zt.shape[1]), dtype=zt.dtype, device=dev)
    out = out.index_add(0, bins.bin_index.to(dev), diff * diff)
    out = out / (2.0 * bins.counts.to(dtype=zt.dtype, device=dev))[:, None]
    return out[:, 0] if squeeze else out.T

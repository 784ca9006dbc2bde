"""Empirical semivariogram (kriging term of eq. 8) against hand-computed values."""

import numpy as np
import pytest
import torch

from gspknn.models.variogram import lag_bins, semivariogram

torch.set_num_threads(1)

# four points on a line at x = 0, 1, 2, 4; pair distances:
# (0,1)=1 (1,2)=1 (0,2)=2 (2,3)=2 (1,3)=3 (0,3)=4
X_LINE = np.array([[0.0], [1.0], [2.0], [4.0]])
Z = torch.tensor([1.0, 3.0, 2.0, 6.0], dtype=torch.float64)


def test_hand_computed_gamma_with_explicit_edges():
    bins = lag_bins(X_LINE, edges=np.array([0.5, 1.5, 2.5, 4.0]))
    # bin [0.5,1.5): pairs (0,1),(1,2): (1-3)^2 + (3-2)^2 = 5 -> 5/(2*2) = 1.25
    # bin [1.5,2.5): pairs (0,2),(2,3): (1-2)^2 + (2-6)^2 = 17 -> 17/4 = 4.25
    # bin [2.5,4.0]: pairs (1,3),(0,3): (3-6)^2 + (1-6)^2 = 34 -> 34/4 = 8.5
    gamma = semivariogram(Z, bins)
    assert torch.allclose(gamma, torch.tensor([1.25, 4.25, 8.5], dtype=torch.float64))
    assert bins.counts.tolist() == [2.0, 2.0, 2.0]
    assert torch.allclose(bins.mean_distance, torch.tensor([1.0, 2.0, 3.5], dtype=torch.float64))
    assert bins.n_bins == 3 and bins.n_pairs == 6


def test_default_bins_half_max_distance_and_empty_bins_dropped():
    # max distance 4 -> max_lag 2; 4 bins of width 0.5: [0,.5) empty, [.5,1) empty,
    # [1,1.5): d=1 pairs, [1.5,2]: d=2 pairs (closed on the right); d=3,4 dropped
    bins = lag_bins(X_LINE, n_lags=4)
    assert bins.n_bins == 2 and bins.n_pairs == 4
    assert torch.allclose(bins.lower, torch.tensor([1.0, 1.5], dtype=torch.float64))
    assert torch.allclose(semivariogram(Z, bins), torch.tensor([1.25, 4.25], dtype=torch.float64))


def test_batched_rows_equal_single_evaluations():
    rng = np.random.default_rng(0)
    x = rng.uniform(size=(30, 3))
    bins = lag_bins(x, n_lags=6)
    zs = torch.as_tensor(rng.normal(size=(5, 30)))
    batched = semivariogram(zs, bins)
    assert batched.shape == (5, bins.n_bins)
    for p in range(5):
        assert torch.allclose(batched[p], semivariogram(zs[p], bins))


def test_brute_force_agreement_2d_inputs():
    rng = np.random.default_rng(1)
    x = rng.uniform(size=(25, 2))
    z = rng.normal(size=25)
    edges = np.array([0.0, 0.2, 0.4, 0.7])
    bins = lag_bins(x, edges=edges)
    got = semivariogram(torch.as_tensor(z), bins).numpy()
    want = []
    for lo, hi, last in zip(edges[:-1], edges[1:], [False, False, True], strict=True):
        s = n = 0
        for i in range(25):
            for j in range(i + 1, 25):
                d = np.linalg.norm(x[i] - x[j])
                if lo <= d < hi or (last and d == hi):
                    s, n = s + (z[i] - z[j]) ** 2, n + 1
        if n:
            want.append(s / (2 * n))
    np.testing.assert_allclose(got, want, rtol=1e-12)


def test_constant_field_has_zero_gamma_and_linear_trend_grows():
    x = np.linspace(0, 1, 20)[:, None]
    bins = lag_bins(x, n_lags=5)
    assert torch.all(semivariogram(torch.full((20,), 3.0, dtype=torch.float64), bins) == 0)
    g = semivariogram(torch.as_tensor(2.0 * x[:, 0]), bins)
    # z = 2x: gamma(h) = (2h)^2 / 2 = 2 h^2 averaged over the bin's pairs
    assert torch.all(g[1:] > g[:-1])
    assert torch.allclose(g, 2.0 * (bins.mean_distance**2), rtol=0.05)


def test_gradient_flows_and_max_pairs_subsamples():
    rng = np.random.default_rng(2)
    x = rng.uniform(size=(40, 2))
    bins = lag_bins(x, n_lags=4, max_pairs=100, random_state=0)
    assert bins.n_pairs <= 100
    z = torch.as_tensor(rng.normal(size=40), dtype=torch.float64).requires_grad_(True)
    semivariogram(z, bins).sum().backward()
    assert z.grad is not None and torch.all(torch.isfinite(z.grad)) and z.grad.abs().sum() > 0
    again = lag_bins(x, n_lags=4, max_pairs=100, random_state=0)
    assert torch.equal(bins.i, again.i) and torch.equal(bins.j, again.j)


def test_bad_inputs_raise():
    with pytest.raises(ValueError, match="at least 2 samples"):
        lag_bins(np.zeros((1, 2)))
    with pytest.raises(ValueError, match="2-D"):
        lag_bins(np.zeros(5))
    with pytest.raises(ValueError, match="NaN"):
        lag_bins(np.array([[0.0], [np.nan]]))
    with pytest.raises(ValueError, match="edges"):
        lag_bins(X_LINE, edges=np.array([1.0, 0.5]))
    with pytest.raises(ValueError, match="max_lag"):
        lag_bins(np.zeros((3, 2)))
    with pytest.raises(ValueError, match="n_lags"):
        lag_bins(X_LINE, n_lags=0)
    bins = lag_bins(X_LINE, n_lags=2)
    with pytest.raises(ValueError, match="z must have shape"):
        semivariogram(torch.zeros(5), bins)

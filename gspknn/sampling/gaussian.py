"""Gaussian sampling (GS) of soil parameters, paper section III-A, eqs. 2-5.

Per soil ID j the rasters' (c, phi) are fitted by a Gaussian with diagonal covariance
(eq. 5); each raster's parameters get the density of eq. 3 as a weight, normalised within the
soil so that the weights of soil j sum to one (eq. 2); rasters are then drawn with probability
proportional to that weight, without replacement, so likely soils are simulated and the
improbable tails are not.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
from numpy.typing import ArrayLike, NDArray

FIT_COLUMNS = ("soil_id", "n_rasters", "c_mean_kpa", "c_std_kpa", "phi_mean_deg", "phi_std_deg")


def fit_soil_gaussians(rasters: pd.DataFrame) -> pd.DataFrame:
    """Mean and standard deviation of c and phi per soil ID (eq. 5's diagonal covariance).

    The standard deviations are the unbiased sample estimates (ddof = 1). Soils with fewer
    than two rasters, or with no spread, have no Gaussian and are left out.
    """
    g = rasters.groupby("soil_id", sort=True)
    fit = pd.DataFrame(
        {
            "n_rasters": g.size(),
            "c_mean_kpa": g["c_kpa"].mean(),
            "c_std_kpa": g["c_kpa"].std(ddof=1),
            "phi_mean_deg": g["phi_deg"].mean(),
            "phi_std_deg": g["phi_deg"].std(ddof=1),
        }
    ).reset_index()
    ok = (fit["n_rasters"] >= 2) & (fit["c_std_kpa"] > 0) & (fit["phi_std_deg"] > 0)
    return fit.loc[ok, list(FIT_COLUMNS)].reset_index(drop=True)


def gaussian_density(
    c: ArrayLike,
    phi: ArrayLike,
    c_mean: ArrayLike,
    c_std: ArrayLike,
    phi_mean: ArrayLike,
    phi_std: ArrayLike,
) -> NDArray[np.float64]:
    """Eq. 3: f = exp(-u^2 / 2) / ((sqrt(2 pi))^2 sigma_c sigma_phi).

    With Gamma = [c - mu_c, phi - mu_phi] and Theta = diag(sigma_c^2, sigma_phi^2) (eq. 5),
    u^2 = Gamma Theta^-1 Gamma^T = ((c - mu_c) / sigma_c)^2 + ((phi - mu_phi) / sigma_phi)^2
    (eq. 4).
    """
    c, phi = np.asarray(c, dtype=float), np.asarray(phi, dtype=float)
    u2 = ((c - c_mean) / c_std) ** 2 + ((phi - phi_mean) / phi_std) ** 2
    return np.exp(-0.5 * u2) / (2.0 * np.pi * np.asarray(c_std) * np.asarray(phi_std))


def gs_weights(rasters: pd.DataFrame, fits: pd.DataFrame) -> NDArray[np.float64]:
    """Each raster's eq. 3 density under its soil's Gaussian, normalised within the soil (eq. 2).

    Rasters of a soil without a fit get weight 0.
    """
    f = rasters[["soil_id"]].merge(fits, on="soil_id", how="left")
    dens = gaussian_density(
        rasters["c_kpa"].to_numpy(),
        rasters["phi_deg"].to_numpy(),
        f["c_mean_kpa"].to_numpy(),
        f["c_std_kpa"].to_numpy(),
        f["phi_mean_deg"].to_numpy(),
        f["phi_std_deg"].to_numpy(),
    )
    dens = np.nan_to_num(dens, nan=0.0)
    totals = pd.Series(dens).groupby(rasters["soil_id"].to_numpy()).transform("sum").to_numpy()
    return np.divide(dens, totals, out=np.zeros_like(dens), where=totals > 0)


def weighted_order(weights: ArrayLike, rng: np.random.Generator) -> NDArray[np.int64]:
    """Indices in the order of a weighted draw without replacement (Efraimidis-Spirakis 2006).

    Each item gets the key log(U) / w with U ~ U(0, 1); sorting keys in descending order gives
    a sample whose every prefix of length k is a weighted sample without replacement of size
    k, so designs of growing size drawn this way are nested. Zero weights come last.
    """
    w = np.asarray(weights, dtype=float)
    if np.any(w < 0) or not np.all(np.isfinite(w)):
        raise ValueError("weights must be finite and non-negative")
    u = rng.random(w.shape[0])
    with np.errstate(divide="ignore"):
        keys = np.where(w > 0, np.log(u) / np.where(w > 0, w, 1.0), -np.inf)
    return np.lexsort((np.arange(w.shape[0]), -keys)).astype(np.int64)


def apportion(shares: ArrayLike, capacity: ArrayLike, n: int) -> NDArray[np.int64]:
    """A sequence of n group labels whose every prefix splits in proportion to ``shares``.

    At step k the group with the largest deficit shares_j (k + 1) - count_j is chosen (ties to
    the lower index), never beyond its capacity: proportional allocation that stays
    proportional for every design size.
    """
    s = np.asarray(shares, dtype=float)
    cap = np.asarray(capacity, dtype=np.int64)
    if n > int(cap.sum()):
        raise ValueError(f"cannot draw {n} samples from {int(cap.sum())} candidates")
    s = s / s.sum()
    counts = np.zeros(s.shape[0], dtype=np.int64)
    out = np.empty(n, dtype=np.int64)
    for k in range(n):
        deficit = np.where(counts < cap, s * (k + 1) - counts, -np.inf)
        j = int(np.argmax(deficit))
        out[k] = j
        counts[j] += 1
    return out


def weyl_slopes(n: int, lo: float, hi: float, rng: np.random.Generator) -> NDArray[np.float64]:
    """Nested systematic slopes: theta_k = lo + (hi - lo) frac(u + k / golden ratio).

    A systematic sample with a random start u that stays systematic under nesting: every
    prefix of length k splits [lo, hi) into gaps of at most three distinct lengths (the
    three-gap theorem), the largest under 2.62 (hi - lo) / k, so designs of 220, 440 and 660
    terrains each cover the slope range evenly while the larger contains the smaller.
    """
    inv_golden = (np.sqrt(5.0) - 1.0) / 2.0
    u = rng.random()
    return lo + (hi - lo) * np.mod(u + inv_golden * np.arange(n), 1.0)

"""Synthetic terrain: spectral-synthesis elevation, soil zones, spatially correlated (c, phi).

All functions are pure given a ``numpy.random.Generator``.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
from numpy.typing import NDArray
from scipy import ndimage, stats

from gspknn.terrain.slope import horn_gradient


def spectral_surface(
    rows: int, cols: int, beta: float, rng: np.random.Generator
) -> NDArray[np.float64]:
    """Fractal surface with power spectrum P(k) ~ k^-beta, zero mean and unit variance.

    White noise is filtered in Fourier space by |k|^(-beta/2) on a grid twice the size and
    cropped, so the result is not periodic.
    """
    big_r, big_c = 2 * rows, 2 * cols
    ky = np.fft.fftfreq(big_r)[:, None]
    kx = np.fft.fftfreq(big_c)[None, :]
    k = np.hypot(kx, ky)
    k[0, 0] = np.inf  # no mean component
    spectrum = np.fft.fft2(rng.standard_normal((big_r, big_c))) * k ** (-beta / 2.0)
    z = np.fft.ifft2(spectrum).real[:rows, :cols]
    return (z - z.mean()) / z.std()


def scale_relief(
    unit: NDArray[np.float64],
    dx: NDArray[np.float64],
    dy: NDArray[np.float64],
    quantile: float,
    slope_deg: float,
) -> float:
    """The factor s for which the ``quantile`` of slope(s * unit) equals ``slope_deg``.

    Horn's gradient is linear in elevation, so slope(s z) = atan(s |grad z|) and s follows
    in closed form: s = tan(slope_deg) / quantile(|grad z|).
    """
    gx, gy = horn_gradient(unit, dx, dy)
    g = np.quantile(np.hypot(gx, gy), quantile)
    if not g > 0:
        raise ValueError("the synthetic surface is flat; cannot scale its relief")
    return float(np.tan(np.radians(slope_deg)) / g)


def correlated_field(
    shape: tuple[int, int], length_cells: float, rng: np.random.Generator
) -> NDArray[np.float64]:
    """Gaussian random field with a Gaussian covariance of length ``length_cells``.

    White noise smoothed by a Gaussian kernel (sigma = length / sqrt(2) gives correlation
    exp(-r^2 / length^2)), then standardised to zero mean and unit variance over the grid.
    """
    pad = int(np.ceil(3 * length_cells))
    noise = rng.standard_normal((shape[0] + 2 * pad, shape[1] + 2 * pad))
    field = ndimage.gaussian_filter(noise, sigma=max(length_cells / np.sqrt(2.0), 1e-6))
    field = field[pad : pad + shape[0], pad : pad + shape[1]]
    return (field - field.mean()) / field.std()


def soil_zones(
    shape: tuple[int, int],
    soil_ids: NDArray[np.int64],
    length_cells: float,
    rng: np.random.Generator,
) -> NDArray[np.int64]:
    """Contiguous soil zones: each cell takes the soil whose smooth random field is largest."""
    fields = np.stack([correlated_field(shape, length_cells, rng) for _ in soil_ids])
    return np.asarray(soil_ids)[np.argmax(fields, axis=0)]


def draw_soil_parameters(
    soil: NDArray[np.int64],
    table: pd.DataFrame,
    z_c: NDArray[np.float64],
    z_phi: NDArray[np.float64],
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Per-cell c (kPa) and phi (deg) from standard-normal fields and each soil's distribution.

    A Gaussian copula: u = Phi(z) is mapped through the inverse CDF of the soil's normal
    distribution (Table I mean and standard deviation) truncated to the physical range
    (c >= 0, 0 < phi < 90), so the spatial correlation of z carries over and the marginals
    within a soil are the table's. Cells whose soil ID is not in the table stay NaN.
    """
    c = np.full(soil.shape, np.nan)
    phi = np.full(soil.shape, np.nan)
    u_c, u_phi = stats.norm.cdf(z_c), stats.norm.cdf(z_phi)
    for row in table.itertuples(index=False):
        m = soil == row.soil_id
        if not m.any():
            continue
        c_dist = stats.truncnorm(
            (0.0 - row.c_mean_kpa) / row.c_std_kpa, np.inf, row.c_mean_kpa, row.c_std_kpa
        )
        phi_dist = stats.truncnorm(
            (0.0 - row.phi_mean_deg) / row.phi_std_deg,
            (90.0 - row.phi_mean_deg) / row.phi_std_deg,
            row.phi_mean_deg,
            row.phi_std_deg,
        )
        c[m] = c_dist.ppf(u_c[m])
        phi[m] = phi_dist.ppf(u_phi[m])
    return c, phi

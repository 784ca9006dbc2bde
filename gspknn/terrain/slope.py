"""Slope from elevation by Horn's method (Horn 1981), as gdaldem and ArcGIS compute it.

For the 3 x 3 window ::

    a b c
    d e f
    g h i

with row 0 to the north,

    dz/dx = ((c + 2f + i) - (a + 2d + g)) / (8 dx)
    dz/dy = ((g + 2h + i) - (a + 2b + c)) / (8 dy)
    slope = atan(sqrt((dz/dx)^2 + (dz/dy)^2))

Cell sizes are metric. For a geographic (degree) grid they differ per row: one degree of
longitude spans N(lat) cos(lat) pi/180 metres and one degree of latitude M(lat) pi/180 metres,
with N and M the WGS84 prime-vertical and meridional radii of curvature (ArcGIS computes
geodesic cell sizes the same way; gdaldem needs a constant ``-s`` scale instead).

Neighbours outside the grid are filled by linear extrapolation (2 e_edge - e_inner), which
keeps planes exact up to the border. A nodata (NaN) neighbour inside the grid takes the centre
cell's value, the ArcGIS rule; a nodata centre gives a nodata slope.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

WGS84_A = 6378137.0
WGS84_F = 1.0 / 298.257223563
WGS84_E2 = WGS84_F * (2.0 - WGS84_F)


def metres_per_degree(lat_deg: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Metres per degree of (longitude, latitude) at geodetic latitude ``lat_deg`` (WGS84)."""
    phi = np.radians(np.asarray(lat_deg, dtype=float))
    w = np.sqrt(1.0 - WGS84_E2 * np.sin(phi) ** 2)
    n = WGS84_A / w  # prime-vertical radius of curvature
    m = WGS84_A * (1.0 - WGS84_E2) / w**3  # meridional radius of curvature
    return n * np.cos(phi) * np.pi / 180.0, m * np.pi / 180.0


def _pad_linear(z: NDArray[np.float64]) -> NDArray[np.float64]:
    rows, cols = z.shape
    p = np.empty((rows + 2, cols + 2))
    p[1:-1, 1:-1] = z
    if rows >= 2:
        p[0, 1:-1] = 2.0 * z[0] - z[1]
        p[-1, 1:-1] = 2.0 * z[-1] - z[-2]
    else:
        p[0, 1:-1] = p[-1, 1:-1] = z[0]
    if cols >= 2:
        p[:, 0] = 2.0 * p[:, 1] - p[:, 2]
        p[:, -1] = 2.0 * p[:, -2] - p[:, -3]
    else:
        p[:, 0] = p[:, -1] = p[:, 1]
    return p


def horn_gradient(
    z: ArrayLike, dx: ArrayLike, dy: ArrayLike
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """(dz/dx east, dz/dy north-to-south) by Horn's kernel; dx, dy scalars or one per row."""
    z = np.asarray(z, dtype=float)
    if z.ndim != 2:
        raise ValueError(f"elevation must be a 2-D array, got shape {z.shape}")
    rows, _ = z.shape
    dx_r = np.broadcast_to(np.asarray(dx, dtype=float), (rows,))[:, None]
    dy_r = np.broadcast_to(np.asarray(dy, dtype=float), (rows,))[:, None]
    if np.any(~(dx_r > 0)) or np.any(~(dy_r > 0)):
        raise ValueError("cell sizes dx and dy must be positive")
    p = _pad_linear(z)
    centre = p[1:-1, 1:-1]

    def nb(di: int, dj: int) -> NDArray[np.float64]:
        v = p[1 + di : p.shape[0] - 1 + di, 1 + dj : p.shape[1] - 1 + dj]
        return np.where(np.isnan(v), centre, v)

    a, b, c = nb(-1, -1), nb(-1, 0), nb(-1, 1)
    d, f = nb(0, -1), nb(0, 1)
    g, h, i = nb(1, -1), nb(1, 0), nb(1, 1)
    dzdx = ((c + 2 * f + i) - (a + 2 * d + g)) / (8.0 * dx_r)
    dzdy = ((g + 2 * h + i) - (a + 2 * b + c)) / (8.0 * dy_r)
    return dzdx, dzdy


def horn_slope_deg(z: ArrayLike, dx: ArrayLike, dy: ArrayLike) -> NDArray[np.float64]:
    """Slope in degrees by Horn's method; NaN where the elevation is NaN (nodata)."""
    dzdx, dzdy = horn_gradient(z, dx, dy)
    return np.degrees(np.arctan(np.hypot(dzdx, dzdy)))


def geographic_cell_sizes(
    lat_centres_deg: ArrayLike, dlon_deg: float, dlat_deg: float
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Metric (dx, dy) per row of a geographic grid with cell size (dlon, dlat) in degrees."""
    mx, my = metres_per_degree(lat_centres_deg)
    return abs(dlon_deg) * mx, abs(dlat_deg) * my

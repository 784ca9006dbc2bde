"""Horn's slope: planes of known slope, a hand-computed window, projected and geographic grids."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import quad

from gspknn.terrain.slope import (
    geographic_cell_sizes,
    horn_gradient,
    horn_slope_deg,
    metres_per_degree,
)


@pytest.mark.parametrize("slope_deg, aspect_deg", [(0.0, 0.0), (12.0, 30.0), (30.0, 200.0)])
def test_projected_plane_is_exact_everywhere(slope_deg: float, aspect_deg: float) -> None:
    rows, cols, dx, dy = 7, 9, 30.0, 20.0
    g = np.tan(np.radians(slope_deg))
    gx, gy = g * np.sin(np.radians(aspect_deg)), g * np.cos(np.radians(aspect_deg))
    x = np.arange(cols) * dx
    y = -np.arange(rows) * dy  # row 0 is north
    z = 100.0 + gx * x[None, :] + gy * y[:, None]
    s = horn_slope_deg(z, dx, dy)
    np.testing.assert_allclose(s, slope_deg, atol=1e-9)  # edges included


def test_hand_computed_window() -> None:
    # 3 x 3 window, cell size 5 m (the example of ArcGIS' "How Slope works"):
    #   50 45 50 / 30 30 30 / 8 10 10
    # dz/dx = ((50 + 2*30 + 10) - (50 + 2*30 + 8)) / (8*5) = 2/40 = 0.05
    # dz/dy = ((8 + 2*10 + 10) - (50 + 2*45 + 50)) / (8*5) = -152/40 = -3.8
    # slope = atan(sqrt(0.05^2 + 3.8^2)) = atan(3.800329) = 75.2577 deg (ArcGIS rounds to 75.25)
    z = np.array([[50.0, 45.0, 50.0], [30.0, 30.0, 30.0], [8.0, 10.0, 10.0]])
    dzdx, dzdy = horn_gradient(z, 5.0, 5.0)
    assert dzdx[1, 1] == pytest.approx(0.05)
    assert dzdy[1, 1] == pytest.approx(-3.8)
    assert horn_slope_deg(z, 5.0, 5.0)[1, 1] == pytest.approx(75.2577, abs=1e-4)


def test_nodata_neighbour_takes_centre_and_nodata_centre_stays_nodata() -> None:
    z = np.array([[50.0, 45.0, 50.0], [30.0, 30.0, np.nan], [8.0, 10.0, 10.0]])
    s = horn_slope_deg(z, 5.0, 5.0)
    assert np.isnan(s[1, 2])
    # f = NaN -> centre value 30, the same as the hand example above (f was 30 there)
    assert s[1, 1] == pytest.approx(75.2577, abs=1e-4)


def test_metres_per_degree_wgs84() -> None:
    mx, my = metres_per_degree([0.0, 45.0])
    # WGS84 reference values: 111319.49 / 110574.28 m at the equator, 78846.8 / 111131.7 at 45
    np.testing.assert_allclose(mx, [111319.49, 78846.81], rtol=1e-6)
    np.testing.assert_allclose(my, [110574.28, 111131.75], rtol=1e-6)


def _meridian_arc(lat0: float, lat: float) -> float:
    return quad(lambda p: metres_per_degree(p)[1], lat0, lat)[0]


def test_geographic_plane_north_facing() -> None:
    # 3 arc-second grid at 36.6 N; elevation rises with meridian arc length at tan(20 deg)
    d = 3.0 / 3600.0
    lat = 36.7 - (np.arange(8) + 0.5) * d
    g = np.tan(np.radians(20.0))
    z = np.array([[g * _meridian_arc(36.0, la)] * 6 for la in lat])
    dx, dy = geographic_cell_sizes(lat, d, d)
    np.testing.assert_allclose(horn_slope_deg(z, dx, dy), 20.0, atol=1e-6)


def test_geographic_plane_east_facing_at_60n_uses_metric_width() -> None:
    # at 60 N a degree of longitude is half a degree of latitude: a degree-agnostic method
    # would report atan(2 tan(25)) = 43 deg instead of 25 deg
    d = 1.0 / 3600.0
    lat = 60.0 - (np.arange(3) + 0.5) * d
    mx, _ = metres_per_degree(lat[1])
    g = np.tan(np.radians(25.0))
    z = np.tile(g * mx * d * np.arange(5), (3, 1))
    dx, dy = geographic_cell_sizes(lat, d, d)
    assert horn_slope_deg(z, dx, dy)[1, 2] == pytest.approx(25.0, abs=1e-3)
    assert dx[1] / dy[1] == pytest.approx(0.5, rel=0.01)

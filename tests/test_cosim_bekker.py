"""v_max on the Bekker-Wong terrain: falls with slope, rises with cohesion and friction angle."""

from __future__ import annotations

import math

import pytest

from gspknn.cosim import simulate_vmax

C_KPA = (3.0, 12.0)
PHI = (28.0, 34.0)
SLOPE = 8.0


@pytest.fixture(scope="module")
def grid():
    runs = {(c, phi, SLOPE): simulate_vmax(c, phi, SLOPE, "bekker") for c in C_KPA for phi in PHI}
    for s in (0.0, 16.0):
        runs[(C_KPA[1], PHI[1], s)] = simulate_vmax(C_KPA[1], PHI[1], s, "bekker")
    return runs


def test_all_grid_runs_reach_steady_state(grid):
    for key, rec in grid.items():
        assert rec.status == "ok", (key, rec.reason)
        assert math.isfinite(rec.v_max) and rec.v_max > 0
        assert 0.03 < rec.sinkage < 0.07  # ~5 cm on the representative clayey soil


def test_vmax_rises_with_cohesion_and_friction(grid):
    for phi in PHI:
        assert grid[(C_KPA[1], phi, SLOPE)].v_max > grid[(C_KPA[0], phi, SLOPE)].v_max
    for c in C_KPA:
        assert grid[(c, PHI[1], SLOPE)].v_max > grid[(c, PHI[0], SLOPE)].v_max
    # stronger soil, less slip at the same slope
    assert grid[(C_KPA[1], PHI[1], SLOPE)].mean_slip < grid[(C_KPA[0], PHI[0], SLOPE)].mean_slip


def test_vmax_falls_with_slope(grid):
    v = [grid[(C_KPA[1], PHI[1], s)].v_max for s in (0.0, SLOPE, 16.0)]
    assert v[0] > v[1] > v[2]


def test_weak_soil_on_steep_slope_is_immobilised():
    rec = simulate_vmax(2.0, 20.0, 20.0, "bekker")
    assert rec.status == "immobilised"
    assert rec.v_max == 0.0
    assert rec.reason.startswith(("slip -> 1", "speed -> 0"))
    assert rec.v_final < 0.1  # what it actually did: no speed gained (it slid back)

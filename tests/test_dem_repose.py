"""Angle of repose test: the heap's profile and fit, and the released column (quick setting,
CPU)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gspknn.dem import MicroParams
from gspknn.dem.repose import ReposeSettings, heap_profile, repose_test

BASE = MicroParams(kn=5.0e6, ks=2.5e6, bn=150.0, bs=50.0, mu=0.5, mu_r=0.0, cohesion=0.0)


def _cone(angle_deg: float, height: float, r: float, rng: np.random.Generator) -> np.ndarray:
    """Grains filling a cone of the given slope and height on the floor z = 0 (centres r
    below the surface, so that each grain's top touches it)."""
    base = height / math.tan(math.radians(angle_deg))
    pts = rng.uniform((-base, -base, 0.0), (base, base, height), size=(40000, 3))
    rho = np.hypot(pts[:, 0], pts[:, 1])
    surface = height - rho * math.tan(math.radians(angle_deg))
    pts = pts[(rho <= base) & (pts[:, 2] <= surface)]
    # lift each grain's top onto the surface: the ring maxima then trace the cone exactly
    rho = np.hypot(pts[:, 0], pts[:, 1])
    pts[:, 2] = np.minimum(pts[:, 2], height - rho * math.tan(math.radians(angle_deg)) - r)
    return pts


@pytest.mark.parametrize("angle", [15.0, 30.0, 40.0])
def test_heap_profile_recovers_a_cone_slope(angle: float) -> None:
    rng = np.random.default_rng(3)
    r = 0.01
    x = _cone(angle, 0.3, r, rng)
    prof = heap_profile(x, np.full(len(x), r), axis=(0.0, 0.0))
    assert prof.angle_deg == pytest.approx(angle, abs=1.0)
    assert prof.r2 > 0.98
    assert prof.height_m == pytest.approx(0.3, abs=0.01)
    # the flank band leaves out the summit and the toe
    assert prof.surface_m[prof.flank].max() <= 0.85 * prof.height_m + 1e-12
    assert prof.surface_m[prof.flank].min() >= 0.15 * prof.height_m - 1e-12


def test_heap_profile_refuses_a_flat_layer() -> None:
    g = np.arange(0.0, 1.0, 0.02)
    xx, yy = np.meshgrid(g, g)
    x = np.stack([xx.ravel(), yy.ravel(), np.full(xx.size, 0.01)], axis=1)
    with pytest.raises(ValueError, match="rings on its flank"):
        heap_profile(x, np.full(len(x), 0.01), axis=(0.5, 0.5))


@pytest.mark.parametrize(
    "changes, match",
    [
        ({"column": 0.05}, "column"),
        ({"floor": 0.5}, "floor"),
        ({"lift_speed": 0.0}, "lift_speed"),
        ({"band": (0.9, 0.1)}, "band"),
        ({"n_particles": 3}, "n_particles"),
    ],
)
def test_repose_settings_refuse_bad_values(changes: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        ReposeSettings.quick(**changes)


def test_repose_settings_round_trip() -> None:
    s = ReposeSettings.quick()
    assert ReposeSettings.from_dict(s.to_dict()) == s


@pytest.mark.slow
def test_rolling_resistance_makes_a_heap_where_spheres_roll_flat() -> None:
    """Spheres with sliding friction but no rolling resistance cannot stand in a heap on a
    flat floor (they roll away: Zhou et al. 2002); rolling resistance, the stand-in for angular
    grains, keeps a heap of a finite slope, at rest."""
    rolling = repose_test(BASE, ReposeSettings.quick(rest_max_time=1.0), seed=1, device="cpu")
    resisting = repose_test(BASE.replace(mu_r=0.3), ReposeSettings.quick(), seed=1, device="cpu")
    d = 2.0 * 0.02
    for res in (rolling, resisting):
        assert res.n_outside == 0  # the rim keeps every grain on the floor
        assert res.n_particles == 500
        assert res.column_height_m > 4.0 * d  # a column stood before the release
    assert rolling.heap.height_m < 2.5 * d  # spread into a layer a grain or two thick
    assert rolling.angle_deg < 5.0
    assert not rolling.at_rest  # rolling spheres on a flat floor do not stop
    assert resisting.at_rest
    assert 15.0 < resisting.angle_deg < 40.0
    assert resisting.heap.height_m > 0.5 * resisting.column_height_m
    assert resisting.heap.r2 > 0.8

"""Angle of repose test: the heap's profile and fit, and the released column (quick setting,
CPU)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gspknn.dem import MicroParams, SolverSettings
from gspknn.dem.repose import ReposeRig, ReposeSettings, heap_profile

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


def test_heap_profile_calls_a_flat_layer_a_layer_and_a_block_flankless() -> None:
    r = 0.01
    g = np.arange(0.0, 1.0, 2.0 * r)
    xx, yy = np.meshgrid(g, g)
    layer = np.stack([xx.ravel(), yy.ravel(), np.full(xx.size, r)], axis=1)
    prof = heap_profile(layer, np.full(len(layer), r), axis=(0.5, 0.5))
    assert (prof.status, prof.angle_deg) == ("layer", 0.0)
    # a square block 0.2 m tall (a column that stood): vertical faces, no flank
    gb = np.arange(0.4, 0.6, 2.0 * r)
    bx, by, bz = np.meshgrid(gb, gb, np.arange(r, 0.2, 2.0 * r))
    block = np.stack([bx.ravel(), by.ravel(), bz.ravel()], axis=1)
    prof = heap_profile(block, np.full(len(block), r), axis=(0.5, 0.5))
    assert prof.status == "no flank"
    assert np.isnan(prof.angle_deg)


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
    # the full critical step, as the calibration's shear phase takes it: half the cost
    quick = ReposeSettings.quick(n_particles=400, solver=SolverSettings(dt_fraction=1.0))
    rig = ReposeRig(BASE, quick, seed=1, device="cpu")
    rolling = rig.release(rest_max_time=0.3)  # long enough to spread, not to stop
    resisting = rig.release(BASE.replace(mu_r=0.3))  # the same column
    d = 2.0 * 0.02
    for res in (rolling, resisting):
        assert res.n_outside == 0  # the rim keeps every grain on the floor
        assert res.n_particles == 400
        assert res.column_height_m > 4.0 * d  # a column stood before the release
    assert rolling.status == "layer"  # spread into a layer a grain or two thick
    assert rolling.heap.height_m < 2.5 * d
    assert rolling.angle_deg == 0.0
    assert not rolling.at_rest  # rolling spheres on a flat floor do not stop
    assert resisting.at_rest
    assert resisting.status == "heap"
    assert 10.0 < resisting.angle_deg < 40.0  # 17.7 deg here; 27.6 deg at 2000 grains
    assert resisting.heap.height_m > 0.5 * resisting.column_height_m
    assert resisting.heap.r2 > 0.7

"""Plate sinkage test and Bekker's fit (quick setting, CPU)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from gspknn.cosim.terrains import BekkerSoil
from gspknn.dem import MicroParams
from gspknn.dem.plate import (
    PlateRig,
    PlateSettings,
    bearing_capacity,
    bearing_capacity_factors,
    bekker_fit,
)

SMOOTH = MicroParams(kn=5.0e6, ks=2.5e6, bn=150.0, bs=50.0, mu=0.05, mu_r=0.0, cohesion=0.0)
ROUGH = SMOOTH.replace(mu=0.5, mu_r=0.1)


def test_bekker_fit_recovers_wong_dry_sand_from_two_plates() -> None:
    soil = BekkerSoil()  # Wong's dry sand, Bekker's law
    z = np.linspace(0.005, 0.1, 20)
    curves = [(b, z, soil.k(b) * z**soil.n) for b in (0.15, 0.25)]
    fit = bekker_fit(curves)
    assert fit.n == pytest.approx(soil.n, rel=1e-9)
    assert fit.kc == pytest.approx(soil.kc, rel=1e-6)
    assert fit.kphi == pytest.approx(soil.kphi, rel=1e-9)
    assert fit.r2 == pytest.approx(1.0)
    np.testing.assert_allclose(fit.pressure(0.15, z), curves[0][2], rtol=1e-9)


def test_bekker_fit_one_plate_and_the_fit_range() -> None:
    z = np.linspace(0.002, 0.1, 30)
    p = 2.0e5 * z**0.8
    p_surface = np.where(z < 0.02, 50.0 * p, p)  # a jagged surface layer, left out by z_min
    fit = bekker_fit([(0.2, z, p_surface)], z_min=0.02)
    assert (fit.n, fit.kc) == (pytest.approx(0.8, rel=1e-9), 0.0)
    assert fit.kphi == pytest.approx(2.0e5, rel=1e-9)
    assert bekker_fit([(0.2, z, p_surface)]).r2 < 0.99
    with pytest.raises(ValueError, match="fewer than two points"):
        bekker_fit([(0.2, z, -p)])
    with pytest.raises(ValueError, match="plate width"):
        bekker_fit([(0.0, z, p)])
    with pytest.raises(ValueError, match="at least one curve"):
        bekker_fit([])


@pytest.mark.parametrize(
    ("phi", "factors"),
    # Vesic's table (1973; e.g. Das, Principles of Foundation Engineering, Table 3.3)
    [(0.0, (5.14, 1.00, 0.00)), (20.0, (14.83, 6.40, 5.39)), (30.0, (30.14, 18.40, 22.40))],
)
def test_bearing_capacity_factors_match_vesic_table(phi: float, factors: tuple) -> None:
    assert bearing_capacity_factors(phi) == pytest.approx(factors, abs=0.01)


def test_bearing_capacity_limits() -> None:
    # Prandtl's strip punch on an undrained clay: (pi + 2) c; a square one: x 1.2 (De Beer)
    assert bearing_capacity(10e3, 0.0, 0.2, 1e6, 18e3) == pytest.approx(51.4e3, rel=1e-3)
    assert bearing_capacity(10e3, 0.0, 0.2, 0.2, 18e3) == pytest.approx(
        1.19468 * 51.416e3, rel=1e-3
    )
    # cohesionless surface footing: linear in the width; the surcharge adds gamma D N_q s_q
    q1 = bearing_capacity(0.0, 35.0, 0.1, 0.1, 15e3)
    assert bearing_capacity(0.0, 35.0, 0.2, 0.2, 15e3) == pytest.approx(2.0 * q1)
    _, n_q, _ = bearing_capacity_factors(35.0)
    deep = bearing_capacity(0.0, 35.0, 0.1, 0.1, 15e3, depth=0.05)
    assert deep - q1 == pytest.approx(15e3 * 0.05 * n_q * (1.0 + 0.7002), rel=1e-3)
    with pytest.raises(ValueError, match="friction angle"):
        bearing_capacity_factors(90.0)
    with pytest.raises(ValueError, match="gamma"):
        bearing_capacity(1e3, 30.0, 0.0, 0.1, 15e3)


@pytest.mark.parametrize(
    ("change", "match"),
    [
        ({"plate_widths": (0.39,)}, "walls"),
        ({"plate_widths": (0.05,)}, "two grain diameters"),
        ({"plate_widths": ()}, "at least one width"),
        ({"speed": -0.1}, "speed must be positive"),
        ({"max_sinkage": float("nan")}, "max_sinkage must be positive"),
        ({"fit_from": 1.0}, "fit_from"),
        ({"n_records": 2}, "n_records"),
        ({"plate_friction": -0.1}, "plate_friction"),
    ],
)
def test_settings_reject_bad_values(change: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        PlateSettings.quick(**change)


def test_settings_json_roundtrip() -> None:
    s = PlateSettings.quick()
    assert PlateSettings.from_dict(json.loads(json.dumps(s.to_dict()))) == s


@pytest.fixture(scope="module")
def rig() -> PlateRig:
    return PlateRig(SMOOTH, PlateSettings.quick(), seed=1, device="cpu")


@pytest.fixture(scope="module")
def curves(rig: PlateRig) -> dict:
    b = rig.s.plate_widths[0]
    return {"smooth": rig.run(b), "rough": rig.run(b, micro=ROUGH)}


def test_plate_reaches_the_sinkage_and_the_bed_carries_it(rig: PlateRig, curves: dict) -> None:
    s = rig.s
    g = -float(s.solver.gravity[2])
    weight = float(rig.solver.masses.sum()) * g
    for res in curves.values():
        assert res.sinkage_m[-1] == pytest.approx(s.max_sinkage, abs=0.1 * s.radius)
        assert np.all(np.diff(res.sinkage_m) > 0.0)
        # quasi-static momentum balance of the grains: box + plate reactions = -(their weight);
        # the walls are frictionless, so the bottom carries the weight and the plate's push
        plate_force = res.pressure_pa * res.plate_width_m**2
        total = res.support_force_n + plate_force
        deep = res.sinkage_m > 0.5 * s.max_sinkage
        np.testing.assert_allclose(total[deep].mean(), -weight, rtol=0.05)
        # the bed's bulk unit weight: solid fraction ~0.6 (over the top-2 % surface) of rho g
        assert 0.5 < res.unit_weight_n_m3 / (s.density * g) < 0.65


def test_bearing_pressure_grows_with_sinkage_and_with_friction(curves: dict) -> None:
    smooth, rough = curves["smooth"], curves["rough"]
    z_max = smooth.sinkage_m[-1]
    shallow = smooth.mean_pressure(0.0, 0.25 * z_max)
    deep = smooth.mean_pressure(0.5 * z_max, z_max)
    assert deep > 2.0 * shallow > 0.0
    # bearing capacity rises steeply with the friction angle (Terzaghi's N_gamma: about 10x
    # from 25 to 40 degrees); the rough set's bed resists several times harder
    assert rough.mean_pressure(0.5 * z_max, z_max) > 4.0 * deep
    with pytest.raises(ValueError, match="no record"):
        smooth.mean_pressure(1.0, 2.0)
    with pytest.raises(ValueError, match="outside"):
        smooth.pressure_at(-1.0)


def test_run_rejects_a_plate_wider_than_the_rig(rig: PlateRig) -> None:
    with pytest.raises(ValueError, match="at most the rig's largest"):
        rig.run(0.3)

"""Direct shear test and Mohr-Coulomb fit (quick setting, CPU)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from gspknn.dem import MicroParams
from gspknn.dem.shear import (
    CampaignResult,
    ShearResult,
    ShearRig,
    ShearSettings,
    SplitBox,
    mohr_coulomb_fit,
    moving_average,
    shear_campaign,
    ultimate_strength,
)

BASE = MicroParams(kn=5.0e6, ks=2.5e6, bn=150.0, bs=50.0, mu=0.5, mu_r=0.1, cohesion=0.0)
PRESSURES = (25.0e3, 50.0e3, 100.0e3)


def test_mohr_coulomb_fit_recovers_a_line() -> None:
    sigma = np.array(PRESSURES)
    tau = 6.0e3 + sigma * math.tan(math.radians(31.0))
    c, phi, r2 = mohr_coulomb_fit(sigma, tau)
    assert c == pytest.approx(6.0e3, rel=1e-9)
    assert phi == pytest.approx(31.0, rel=1e-9)
    assert r2 == pytest.approx(1.0)
    _, _, r2_noisy = mohr_coulomb_fit(sigma, tau * np.array([1.0, 1.1, 1.0]))
    assert r2_noisy < 1.0
    with pytest.raises(ValueError):
        mohr_coulomb_fit([50e3, 50e3], [10e3, 12e3])
    with pytest.raises(ValueError):
        mohr_coulomb_fit([50e3], [10e3])


def test_moving_average_and_settings_json_roundtrip() -> None:
    np.testing.assert_allclose(moving_average(np.array([0.0, 3.0, 0.0, 3.0]), 3), [1.5, 1, 2, 1.5])
    s = ShearSettings.quick()
    back = ShearSettings.from_dict(json.loads(json.dumps(s.to_dict())))
    assert back == s
    assert ShearSettings().n_particles > s.n_particles
    with pytest.raises(ValueError):
        ShearSettings(radius=0.0)


def test_ultimate_strength_is_the_plateau_after_the_peak() -> None:
    # a dense sample's curve: a peak at 10 mm, softening to a plateau from 40 mm on
    d = np.linspace(0.6e-3, 60e-3, 100)
    tau = np.where(d < 10e-3, 45e3 * d / 10e-3, 30e3 + 15e3 * np.exp(-(d - 10e-3) / 6e-3))
    sigma = np.full_like(d, 50e3)
    t_u, s_u = ultimate_strength(d, tau, sigma, 0.2)
    assert t_u == pytest.approx(30e3, rel=2e-3) and s_u == 50e3
    assert ultimate_strength(d, tau, sigma, 1.0)[0] == pytest.approx(tau.mean())
    for bad in (0.0, 1.5):
        with pytest.raises(ValueError):
            ultimate_strength(d, tau, sigma, bad)
    with pytest.raises(ValueError, match="ultimate_fraction"):
        ShearSettings(ultimate_fraction=0.0)


def test_campaign_fits_the_ultimate_strengths() -> None:
    def result(sigma: float, tau_peak: float, tau_u: float) -> ShearResult:
        return ShearResult(sigma, tau_peak, sigma, 0.01, tau_u, sigma, 4e-3, 0.1, 0.6, 0.3,
                           2500, 1e-5, 1.0, {})  # fmt: skip

    tan_u = math.tan(math.radians(30.0))
    res = [result(p, 8e3 + p * 0.8, 2e3 + p * tan_u) for p in PRESSURES]
    c, phi, r2 = CampaignResult(8.0, 38.7, 1.0, res).ultimate()
    assert c == pytest.approx(2.0) and phi == pytest.approx(30.0) and r2 == pytest.approx(1.0)


def test_the_far_wall_becomes_a_ledge_where_grains_would_fall_out() -> None:
    # default and quick boxes: the travel opens less than a grain at the far wall, no ledge
    assert SplitBox(ShearSettings(), 0.1, 0.3, None).ledge == 0.0
    assert SplitBox(ShearSettings.quick(), 0.1, 0.3, None).ledge == 0.0
    big = ShearSettings(length=1.2, width=1.2)  # 0.12 m of travel against a 0.048 m wall
    box = SplitBox(big, 0.1, 0.3, None)
    assert box.ledge == pytest.approx(0.12)
    (x, _, _), (hx, _, _) = box.bodies[2].position, box.bodies[2].size  # lower_x1
    assert x - hx == pytest.approx(1.2) and x + hx == pytest.approx(1.2 + box.t + 0.12)


def test_a_long_travel_keeps_every_grain_in_the_box() -> None:
    # 0.45 of a 0.3 m box: 0.135 m of travel. Without the ledge the far wall's gap opens to
    # 0.087 m and grains fall out below the floor (5 of 500 at 50 kPa, seed 3, by hand)
    s = ShearSettings.quick(shear_strain=0.45, n_records=45)
    rig = ShearRig(BASE, s, seed=3, device="cpu")
    r = rig.run(50.0e3)
    x = rig.solver.positions()
    assert rig.box.ledge == pytest.approx(0.135)
    assert r.curve["displacement_m"][-1] == pytest.approx(0.135, rel=0.05)
    assert x[:, 2].min() > 0.0  # none fell below the box's floor
    assert 0.3 * r.tau_peak_pa < r.tau_ultimate_pa <= 1.02 * r.tau_peak_pa


@pytest.fixture(scope="module")
def rig() -> ShearRig:
    return ShearRig(BASE, ShearSettings.quick(), seed=3, device="cpu")


def fit(rig: ShearRig, micro: MicroParams) -> tuple[float, float]:
    res = [rig.run(p, micro) for p in PRESSURES]
    c, phi, _ = mohr_coulomb_fit([r.sigma_at_peak_pa for r in res], [r.tau_peak_pa for r in res])
    return c / 1e3, phi


def test_shear_curve_is_complete_and_quasi_static(rig: ShearRig) -> None:
    s = rig.s
    r = rig.run(50.0e3)
    curve = r.curve
    assert len(curve["displacement_m"]) == s.n_records
    assert np.all(np.diff(curve["displacement_m"]) > 0)
    assert curve["displacement_m"][-1] == pytest.approx(s.shear_strain * s.length, rel=0.05)
    # the platen holds the normal stress on the shear plane; the two frames agree
    assert np.median(curve["normal_stress_pa"]) == pytest.approx(50.0e3, rel=0.03)
    np.testing.assert_allclose(
        curve["tau_lower_pa"], curve["tau_upper_pa"], atol=0.1 * r.tau_peak_pa
    )
    assert r.inertial_number == pytest.approx(s.inertial_number, rel=0.1)
    assert 0.2 * 50e3 < r.tau_peak_pa < 1.5 * 50e3
    assert 0.55 < r.packing_fraction < 0.68
    # the dense sample softens past its peak: the end of the travel carries less, not nothing
    assert 0.5 * r.tau_peak_pa < r.tau_ultimate_pa <= 1.02 * r.tau_peak_pa
    assert r.sigma_ultimate_pa == pytest.approx(50.0e3, rel=0.05)
    frame = r.to_frame()
    assert {"displacement_m", "shear_stress_pa", "normal_stress_pa"} <= set(frame.columns)


def test_shear_phase_step_keeps_the_deposit_and_the_strength(rig: ShearRig) -> None:
    with pytest.raises(ValueError, match="shear_dt_fraction"):
        ShearSettings.quick(shear_dt_fraction=0.0)
    coarse = ShearRig(BASE, ShearSettings.quick(shear_dt_fraction=1.0), seed=3, device="cpu")
    # the same deposit (the solver's step), then consolidation and shear at twice the step
    np.testing.assert_array_equal(
        coarse.snapshot.arrays["x"].numpy(), rig.snapshot.arrays["x"].numpy()
    )
    assert coarse.solver.dt == pytest.approx(2.0 * rig.solver.dt)
    a, b = rig.run(50.0e3), coarse.run(50.0e3)
    assert b.dt_s == pytest.approx(2.0 * a.dt_s)
    # the shear phase is converged in the step (docs/dem_soil.md, "The time step"): same peak
    # within 10 %
    assert b.tau_peak_pa == pytest.approx(a.tau_peak_pa, rel=0.1)
    assert b.packing_fraction == pytest.approx(a.packing_fraction, abs=0.01)


def test_friction_angle_grows_with_mu(rig: ShearRig) -> None:
    _, phi_low = fit(rig, BASE.replace(mu=0.05))
    _, phi_high = fit(rig, BASE.replace(mu=0.8))
    assert phi_high > phi_low + 8.0


def test_cohesion_grows_with_the_cohesion_term(rig: ShearRig) -> None:
    c0, _ = fit(rig, BASE)
    c_kpa, phi, r2, results = shear_campaign(
        BASE.replace(cohesion=1.5e5), ShearSettings.quick(), PRESSURES, seed=3, device="cpu"
    )
    assert len(results) == 3 and 0.0 <= r2 <= 1.0 and 10.0 < phi < 70.0
    assert c_kpa > c0 + 10.0

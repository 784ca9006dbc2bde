"""Bekker-Wong single wheel against Bekker's closed form and the Wong-Reece integrals; Reece's
pressure-sinkage law for a terrain's (c, phi)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy.integrate import quad

from gspknn.cosim import (
    REPRESENTATIVE_PRESSURE_SINKAGE,
    BekkerSoil,
    BekkerWongTerrain,
    Terrain,
    WheelGeometry,
    WheelKinematics,
    bekker_normal,
    driven_torque,
    equivalent_shear_modulus,
    make_terrain,
    static_sinkage,
    wong_reece,
)
from gspknn.cosim.terrains import WONG_CLAYEY_SOIL, reece_moduli
from gspknn.vehicle import HMMWVParams

R, B = 0.467, 0.254  # HMMWV rigid tyre
# Wong, Theory of Ground Vehicles, Table 2.3, dry sand, converted to SI by hand
N, KC, KPHI = 1.1, 0.99e3, 1528.43e3
SAND = BekkerSoil(n=N, kc=KC, kphi=KPHI, cohesion=1.04e3, phi_deg=28.0, shear_modulus=0.0175)


def bekker_closed_form(w: float) -> tuple[float, float]:
    """Bekker: z0 = [3W / ((3 - n)(kc + b kphi) sqrt(D))]^(2/(2n+1)),
    Rc = b (kc/b + kphi) z0^(n+1) / (n+1)."""
    d = 2 * R
    z0 = (3 * w / ((3 - N) * (KC + B * KPHI) * math.sqrt(d))) ** (2 / (2 * N + 1))
    rc = B * (KC / B + KPHI) * z0 ** (N + 1) / (N + 1)
    return z0, rc


@pytest.mark.parametrize("load", [2500.0, 3000.0, 4000.0, 5000.0])
def test_static_sinkage_and_compaction_resistance_match_bekker(load):
    """Within 1 % where Bekker's shallow-sinkage closed form holds (z0/D <= 0.1)."""
    z0, rc0 = bekker_closed_form(load)
    assert z0 / (2 * R) < 0.1
    z = static_sinkage(load, R, B, SAND)
    w, rc = bekker_normal(z, R, B, SAND)
    assert w == pytest.approx(load, rel=1e-9)
    assert z == pytest.approx(z0, rel=0.01)
    assert rc == pytest.approx(rc0, rel=0.01)


@pytest.mark.parametrize("load", [1000.0, 6300.0])
def test_closed_form_error_grows_outside_its_range(load):
    """At a light load and at the HMMWV corner load (6.3 kN, z0/D = 0.11) the closed form's own
    approximations (parabolic arc, (3 - n)/3 series) cost up to ~2 % on Rc; sinkage stays <1 %."""
    z0, rc0 = bekker_closed_form(load)
    z = static_sinkage(load, R, B, SAND)
    _, rc = bekker_normal(z, R, B, SAND)
    assert z == pytest.approx(z0, rel=0.01)
    assert rc == pytest.approx(rc0, rel=0.02)


@pytest.mark.parametrize("soil", [SAND, BekkerSoil.from_c_phi(5.0, 25.0)])
def test_normal_integrals_are_the_exact_arc_integrals(soil):
    """W = r b int_0^t1 sigma cos, Rc = b int_0^z0 k z^n dz = b k z0^(n+1)/(n+1) (exact)."""
    z = 0.08
    k = soil.k(B)
    t1 = math.acos(1 - z / R)

    def sigma(t: float) -> float:
        return k * (R * (math.cos(t) - math.cos(t1))) ** soil.n

    w_exact = R * B * quad(lambda t: sigma(t) * math.cos(t), 0, t1)[0]
    w, rc = bekker_normal(z, R, B, soil)
    assert w == pytest.approx(w_exact, rel=1e-4)
    assert rc == pytest.approx(B * k * z ** (soil.n + 1) / (soil.n + 1), rel=1e-4)


def test_wong_reece_reduces_to_bekker_without_shear_and_stress_shift():
    bare = BekkerSoil(N, KC, KPHI, cohesion=0.0, phi_deg=0.0)
    z = np.array([0.03, 0.06, 0.1])
    out = wong_reece(z, np.array([0.3, 0.0, 0.9]), R, B, bare, c1=0.0, c2=0.0, nodes=24)
    for zi, wi, dpi, ti in zip(z, out["W"], out["DP"], out["T"], strict=True):
        w, rc = bekker_normal(zi, R, B, bare)
        assert wi == pytest.approx(w, rel=1e-12)
        assert dpi == pytest.approx(-rc, rel=1e-12)  # the towed wheel's motion resistance
        assert ti == 0.0


def test_full_slip_torque_reaches_mohr_coulomb_limit():
    """With K -> 0 and s = 1 the shear is fully mobilised: T = r^2 b int (c + sigma tan phi)."""
    soil = BekkerSoil(N, KC, KPHI, cohesion=5e3, phi_deg=30.0, shear_modulus=1e-7)
    z = 0.07
    out = wong_reece(np.array([z]), np.array([1.0]), R, B, soil, nodes=24)
    t1 = math.acos(1 - z / R)
    tm = 0.55 * t1  # (c1 + c2) theta_1
    k = soil.k(B)

    def sigma(t: float) -> float:
        eq = t if t >= tm else t1 - t / tm * (t1 - tm)
        return k * (R * (math.cos(eq) - math.cos(t1))) ** N

    t_exact = R**2 * B * quad(lambda t: 5e3 + sigma(t) * math.tan(math.radians(30)), 0, t1,
                              points=[tm])[0]  # fmt: skip
    assert out["T"][0] == pytest.approx(t_exact, rel=1e-3)


def test_traction_rises_with_slip_cohesion_and_friction():
    z, s = np.array([0.05]), np.array([0.2])

    def dp(c_kpa: float, phi: float, slip: np.ndarray = s) -> float:
        soil = BekkerSoil.from_c_phi(c_kpa, phi)
        return float(wong_reece(z, slip, R, B, soil)["DP"][0])

    assert dp(10, 30) > dp(5, 30) > dp(1, 30)
    assert dp(5, 35) > dp(5, 30) > dp(5, 20)
    assert dp(5, 30, np.array([0.3])) > dp(5, 30, np.array([0.1])) > dp(5, 30, np.array([0.0]))


def test_reece_law_by_hand():
    """p = (c k'c + gamma b k'phi)(z/b)^n (Reece 1965) with the terrain's own c."""
    soil = BekkerSoil.from_c_phi(7.6, 32.8)
    assert soil.reece and soil.cohesion == 7600.0 and soil.phi_deg == 32.8
    kc_r, kphi_r, gamma, n = soil.reece_kc, soil.reece_kphi, soil.unit_weight, soil.n
    for b, z in ((0.254, 0.03), (0.1, 0.05)):
        p = (7600.0 * kc_r + gamma * b * kphi_r) * (z / b) ** n
        assert soil.k(b) * z**n == pytest.approx(p, rel=1e-12)
    # dimensionless moduli of a plausible size, both terms present
    assert 10 < kc_r < 200 and 5 < kphi_r < 200 and n == 0.5


def test_reece_moduli_reproduce_wong_clayey_soil_at_the_tyre_width():
    """At the reference cohesion (4.14 kPa) the law is Wong's clayey soil (Table 2.3) at b = 0.254
    m in value and in slope dk/db; it departs from Bekker's 1/b form away from it."""
    ref = BekkerSoil(**{k: WONG_CLAYEY_SOIL[k] for k in ("n", "kc", "kphi", "shear_modulus")})
    soil = BekkerSoil.from_c_phi(4.14, 13.0)
    db = 1e-5
    assert soil.k(B) == pytest.approx(ref.k(B), rel=1e-12)
    slope, slope_ref = (soil.k(B + db) - soil.k(B - db)), (ref.k(B + db) - ref.k(B - db))
    assert slope == pytest.approx(slope_ref, rel=1e-6)
    assert abs(soil.k(0.05) / ref.k(0.05) - 1) > 0.05
    kc_r, kphi_r = reece_moduli(0.5, 13.19e3, 692.15e3, 4.14e3, B, soil.unit_weight)
    assert (kc_r, kphi_r) == (soil.reece_kc, soil.reece_kphi)
    assert REPRESENTATIVE_PRESSURE_SINKAGE["shear_modulus"] == 0.006


@pytest.mark.parametrize("load", [3000.0, 6300.0])
def test_stronger_soil_of_the_class_sinks_less(load):
    """Sinkage and compaction resistance fall as cohesion rises (friction angle: shear only);
    with n = 0.5, z ~ 1/k (Bekker's closed form), so k = A c + B gives the ratios."""
    z = [static_sinkage(load, R, B, BekkerSoil.from_c_phi(c, 30.0)) for c in (4.0, 8.0, 16.0)]
    assert z[0] > z[1] > z[2]
    k = [BekkerSoil.from_c_phi(c, 30.0).k(B) for c in (4.0, 8.0, 16.0)]
    assert z[0] / z[2] == pytest.approx(k[2] / k[0], rel=0.05)
    assert static_sinkage(load, R, B, BekkerSoil.from_c_phi(8.0, 15.0)) == pytest.approx(z[1])
    rc = [bekker_normal(zi, R, B, BekkerSoil.from_c_phi(c, 30.0))[1] for zi, c in
          zip(z, (4.0, 8.0, 16.0), strict=True)]  # fmt: skip
    assert rc[0] > rc[1] > rc[2]


def test_pressure_sinkage_overrides():
    bekker = BekkerSoil.from_c_phi(7.6, 32.8, kphi=1000e3)
    assert not bekker.reece and bekker.kc == 13.19e3 and bekker.kphi == 1000e3
    assert bekker.k(B) == pytest.approx(13.19e3 / B + 1000e3)
    assert BekkerSoil.from_c_phi(7.6, 32.8, n=0.7).n == 0.7
    assert BekkerSoil.from_c_phi(7.6, 32.8, reece_kc=80.0).k(B) > BekkerSoil.from_c_phi(
        7.6, 32.8
    ).k(B)
    with pytest.raises(ValueError):
        BekkerSoil.from_c_phi(7.6, 32.8, kc=1e3, reece_kc=50.0)
    with pytest.raises(ValueError):
        BekkerSoil.from_c_phi(7.6, 32.8, k_c=1e3)
    # the co-simulation's factory passes them through
    terr = make_terrain("bekker", WheelGeometry(R, B), 7.6, 32.8, pressure_sinkage={"kphi": 1e6})
    assert not terr.soil.reece and terr.soil.cohesion == 7600.0
    assert make_terrain("bekker", WheelGeometry(R, B), 7.6, 32.8).soil.reece


def _wheel_at(height: float, vx: float = 0.0, spin: float = 0.0) -> WheelKinematics:
    return WheelKinematics(
        position=np.array([[0.0, 0.0, height]]),
        rotation=np.eye(3)[None],
        velocity=np.array([[vx, 0.0, 0.0]]),
        angular_velocity=np.array([[0.0, spin, 0.0]]),
    )


def test_terrain_wrench_at_rest_height_carries_the_load():
    p = HMMWVParams()
    geom = WheelGeometry(p.tire_radius, p.tire_width)
    terr = BekkerWongTerrain(geom, BekkerSoil.from_c_phi(7.6, 32.8), n_wheels=1)
    assert isinstance(terr, Terrain)
    load = 6300.0
    h = terr.rest_height(load)
    wr = terr.contact(_wheel_at(h))
    assert wr.force[0, 2] == pytest.approx(load, rel=1e-6)
    assert wr.sinkage[0] == pytest.approx(p.tire_radius - h)
    # a driven wheel (slip relaxes to s = 1 - v/(w r)) is pushed forward and its spin resisted
    v, s = 3.0, 0.2
    for _ in range(1000):  # 2 s: relaxation rate (|v| + 0.5 m/s) / 0.25 m = 14 /s
        wr = terr.contact(_wheel_at(h, vx=v, spin=v / ((1 - s) * p.tire_radius)))
        terr.step(2e-3)
    assert terr.relax.s[0] == pytest.approx(s, rel=1e-6)
    ref = terr.loads(np.array([p.tire_radius - h]), np.array([s]))
    assert wr.force[0, 0] == pytest.approx(ref["DP"][0], rel=1e-5)
    assert wr.force[0, 0] > 0 and wr.torque[0, 1] == pytest.approx(-ref["T"][0], rel=1e-5)
    assert wr.slip[0] == pytest.approx(s, rel=1e-5)
    # out of contact: nothing
    wr = terr.contact(_wheel_at(p.tire_radius + 0.01))
    assert np.all(wr.force == 0) and np.all(wr.torque == 0)


def test_equivalent_shear_modulus_inverts_the_wong_reece_torque() -> None:
    """K_eq of the torque that Wong-Reece gives with K is K again, at any slip; a torque
    beyond the soil's strength has no K; the torque falls as K grows."""
    soil = BekkerSoil.from_c_phi(12.3, 44.3)
    load = 6000.0
    torques = []
    for k in (0.003, 0.0175, 0.04, 0.12):
        soil_k = dataclasses.replace(soil, shear_modulus=k)
        for slip in (0.1, 0.2, 0.5):
            t = driven_torque(load, slip, R, B, soil_k)
            assert equivalent_shear_modulus(t, load, slip, R, B, soil) == pytest.approx(k, rel=1e-3)
        torques.append(driven_torque(load, 0.2, R, B, soil_k))
    assert np.all(np.diff(torques) < 0.0)
    # the torque at K -> 0 carries the whole strength, (c + sigma tan phi) A r: none above it
    assert math.isnan(equivalent_shear_modulus(2.0 * load * R, load, 0.2, R, B, soil))
    assert math.isnan(equivalent_shear_modulus(100.0, load, 0.0, R, B, soil))

"""The DEM wheel-soil terrain (gspknn.cosim.dem_terrain): moving patch, loaded wheel, failures.

Small patches on CPU; the full-size terrain is exercised by benchmarks/bench_cosim.py.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from gspknn.cosim import CosimSettings
from gspknn.cosim.dem_terrain import DemTerrain, DemTerrainSettings, wheel_clearance
from gspknn.cosim.run import simulate
from gspknn.cosim.terrains import (
    BekkerSoil,
    DugIn,
    RolledBack,
    WheelGeometry,
    WheelKinematics,
    WheelWrench,
    static_sinkage,
)
from gspknn.dem import MicroParams
from gspknn.dem.solver import SimulationUnstable

# c = 12.3 kPa, phi = 44.3 deg in the default shear test (gspknn.dem.shear's table)
MICRO = MicroParams(kn=5.0e6, ks=2.5e6, bn=150.0, bs=50.0, mu=0.5, mu_r=0.1, cohesion=5.0e4)
SMALL = DemTerrainSettings(
    patch_length=0.9,
    margin=0.06,
    depth=0.14,
    shift=0.2,
    lead=0.35,
    behind=0.3,
    settle_time=0.6,
    relax_time=0.02,
    symmetric=False,
    device="cpu",
)
GEOM = WheelGeometry(0.3, 0.2)
R = np.eye(3)[None]


def _kin(x: float, z: float, vx: float, vz: float, spin: float) -> WheelKinematics:
    return WheelKinematics(
        np.array([[x, 0.1, z]]), R, np.array([[vx, 0.0, vz]]), np.array([[0.0, spin, 0.0]])
    )


def _drive(slip: float, seed: int = 5) -> tuple[DemTerrain, list[WheelWrench], float, int, float]:
    """A wheel pressed 2 cm into the bed, then driven 0.7 m forward at 2 m/s with ``slip``."""
    t = DemTerrain(GEOM, MICRO, 0.0, SMALL, dt=3e-3, n_wheels=1, seed=seed)
    t.contact(_kin(0.0, GEOM.radius, 0.0, 0.0, 0.0))
    n0, m0 = t.solver.n, t.solver.total_mass
    x, wrenches = 0.0, []
    z, vz = GEOM.radius, -0.2
    for _ in range(round(0.02 / (0.2 * 3e-3))):  # press the wheel 2 cm in at 0.2 m/s
        t.contact(_kin(x, z, 0.0, vz, 0.0))
        t.step(3e-3)
        z += vz * 3e-3
    z = GEOM.radius - 0.02
    v = 2.0
    spin = v / ((1.0 - slip) * GEOM.radius)
    while x < 0.7:
        wrenches.append(t.contact(_kin(x, z, v, 0.0, spin)))
        t.step(3e-3)
        x += v * 3e-3
    t.contact(_kin(x, z, v, 0.0, spin))
    return t, wrenches, x, n0, m0


@pytest.fixture(scope="module")
def driven() -> tuple[DemTerrain, list[WheelWrench], float, int, float]:
    return _drive(0.5)


def test_patch_follows_the_wheel_and_conserves_grains(driven) -> None:
    t, _, x, n0, m0 = driven
    s = t.solver
    assert t.stats.shifts >= 2 and t.stats.reseeded > 0
    assert s.n == n0  # every re-seeded grain is one of the patch's own
    assert abs(s.total_mass - m0) / m0 < 0.02  # re-seeded grains take the fresh slab's sizes
    p = t.patches[0]
    # the wheel stays in the patch's back half-to-front window, in the local frame
    local_x = x - p.offset[0]
    assert SMALL.behind - 0.05 < local_x <= SMALL.patch_length - SMALL.lead + 1e-9
    pos = s.positions()
    assert pos[:, 0].min() > -0.06 and pos[:, 0].max() < SMALL.patch_length + 0.06
    assert np.isfinite(pos).all()


def test_traction_grows_with_slip(driven) -> None:
    """The same wheel, depth and speed: spinning at 50 % slip, the soil pushes it forward more
    and brakes its spin harder than when it rolls without slip (0 %)."""

    def means(wrenches: list[WheelWrench]) -> tuple[float, float, float]:
        late = wrenches[len(wrenches) // 3 :]
        return tuple(float(np.mean([w.force[0, k] for w in late])) for k in (0, 2)) + (
            float(np.mean([w.torque[0, 1] for w in late])),
        )

    fx_slip, fz_slip, ty_slip = means(driven[1])
    fx_roll, fz_roll, ty_roll = means(_drive(0.0)[1])
    print(f"Fx {fx_roll:.0f} -> {fx_slip:.0f} N, Ty {ty_roll:.0f} -> {ty_slip:.0f} N m")
    assert fz_slip > 0.0 and fz_roll > 0.0  # the bed carries the pressed wheel
    assert fx_slip > fx_roll + 0.1 * fz_roll
    assert ty_slip < ty_roll  # torque about +y opposes the forward spin
    assert all(abs(w.slip[0] - 0.5) < 1e-9 for w in driven[1])
    assert all(abs(w.sinkage[0] - 0.02) < 1e-9 for w in driven[1])


def _hold(terrain: DemTerrain, load: float, mass: float, duration: float) -> tuple[float, float]:
    """A wheel of ``mass`` carrying ``load`` falls onto the bed and comes to rest (damped);
    returns its sinkage and the mean normal force over the last fifth."""
    dt = terrain.dt_exchange
    damp = 0.95 ** (dt / 3e-3)
    z, vz = GEOM.radius, 0.0
    fz = []
    for _ in range(round(duration / dt)):
        w = terrain.contact(_kin(0.0, z, 0.0, vz, 0.0))
        fz.append(w.force[0, 2])
        terrain.step(dt)
        vz = damp * (vz + dt * (w.force[0, 2] - load) / mass)
        z += dt * vz
    return GEOM.radius - z, float(np.mean(fz[-len(fz) // 5 :]))


def test_loaded_wheel_sinks_like_bekker_wong() -> None:
    """Static sinkage under 2 kN against the Bekker-Wong (Reece) closed form of the soil's
    calibrated (c, phi): the same order of magnitude, and the bed carries the load."""
    t = DemTerrain(GEOM, MICRO, 0.0, SMALL, dt=SMALL.exchange_dt, n_wheels=1, seed=2)
    load = 2000.0
    z_dem, fz = _hold(t, load, 100.0, 0.3)
    z_bw = static_sinkage(load, GEOM.radius, GEOM.width, BekkerSoil.from_c_phi(12.3, 44.3))
    ratio = z_dem / z_bw
    print(f"DEM sinkage {1e3 * z_dem:.1f} mm, Bekker-Wong {1e3 * z_bw:.1f} mm, ratio {ratio:.2f}")
    assert abs(fz - load) / load < 0.1
    assert 0.25 < ratio < 4.0


def _gap_to_wheel(x: np.ndarray, r: np.ndarray, centre: np.ndarray, g: WheelGeometry) -> float:
    """Smallest surface gap between the spheres and a solid cylinder (axis along y)."""
    d = x - centre
    rho = np.hypot(d[:, 0], d[:, 2])
    e = np.maximum(np.abs(d[:, 1]) - 0.5 * g.width, 0.0)
    dist = np.hypot(np.maximum(rho - g.radius, 0.0), e)  # to the solid cylinder
    return float((dist - r).min())


def test_wheel_clearance_of_single_spheres() -> None:
    """Closed forms: a sphere under the axis, one off to the side of the tyre, one beyond."""
    g = WheelGeometry(0.4, 0.2)
    one = np.array([0.02])
    under = wheel_clearance(np.array([[0.0, 0.0, -0.01]]), one, (0.0, 0.0), g)
    assert under == pytest.approx(-0.01 + 0.42)
    # ahead by dx: sqrt((R + r)^2 - dx^2) above the sphere
    ahead = wheel_clearance(np.array([[0.1, 0.0, 0.0]]), one, (0.0, 0.0), g)
    assert ahead == pytest.approx(math.sqrt(0.42**2 - 0.1**2))
    # 1 cm beyond the tyre's side: the rim edge reaches it within sqrt(r^2 - e^2)
    side = wheel_clearance(np.array([[0.0, 0.11, 0.0]]), one, (0.0, 0.0), g)
    assert side == pytest.approx(0.4 + math.sqrt(0.02**2 - 0.01**2))
    assert wheel_clearance(np.array([[0.0, 0.125, 0.0]]), one, (0.0, 0.0), g) == -math.inf


def test_the_wheel_is_set_down_touching_the_bed_not_in_it() -> None:
    """Grains of the settled bed stand out of its mean surface (z = 0) by up to a radius; the
    rest height lifts the wheel onto the highest one under the tyre, so that no grain starts
    inside it (a wheel set into a grain 13 mm deep flung it out at 70 m/s at the first step)."""
    fine = DemTerrainSettings(**{**SMALL.to_dict(), "radius": 0.015})
    t = DemTerrain(GEOM, MICRO, 0.0, fine, dt=fine.exchange_dt, n_wheels=1, seed=2)
    x, r, _ = t._settled_bed()
    bed_s = t.stats.settle_wall_s  # the deposition counts as build time wherever it happens
    assert bed_s > 0.0
    centre = np.array([fine.behind, 0.5 * t.width, GEOM.radius])
    assert _gap_to_wheel(x, r, centre, GEOM) < -1e-3  # at the radius the tyre cuts a grain
    z0 = t.rest_height(1000.0)
    assert z0 > GEOM.radius
    centre[2] = z0
    assert _gap_to_wheel(x, r, centre, GEOM) == pytest.approx(0.0, abs=1e-9)  # it touches one
    t.contact(_kin(fine.behind, z0, 0.0, 0.0, 0.0))  # the bed it was set on is the one built
    assert t.stats.settle_wall_s > bed_s  # and the solver's build and relaxation add to it
    np.testing.assert_array_equal(t._template_r, r[x[:, 0] >= fine.patch_length - fine.shift])


def test_symmetric_pair_mirrors_one_patch() -> None:
    """With left-right symmetry a pair of wheels rolls on one patch; the right wheel gets the
    mirror image of the left wheel's wrench (F_y, M_x, M_z reversed), so the pair exerts no net
    side force or yaw moment."""
    sym = DemTerrainSettings(**{**SMALL.to_dict(), "symmetric": True})
    t = DemTerrain(GEOM, MICRO, 0.0, sym, dt=3e-3, n_wheels=2, seed=4)

    def pair(z: float, vz: float) -> WheelKinematics:
        k = _kin(0.0, z, 0.3, vz, 1.0)
        pos = np.concatenate([k.position, k.position * np.array([1.0, -1.0, 1.0])])
        return WheelKinematics(pos, np.repeat(R, 2, 0), np.repeat(k.velocity, 2, 0),
                               np.repeat(k.angular_velocity, 2, 0))  # fmt: skip

    t.contact(pair(GEOM.radius, 0.0))
    assert len(t.patches) == 1 and t.solver.n == len(t.patches[0].idx)
    assert len(t._wheel_ids) == 1  # one wheel body for the pair
    z = GEOM.radius
    for _ in range(40):  # press 2.4 cm in at 0.2 m/s while rolling forward
        w = t.contact(pair(z, -0.2))
        t.step(3e-3)
        z -= 0.2 * 3e-3
    assert np.linalg.norm(w.force[0]) > 0.0
    np.testing.assert_array_equal(w.force[1], w.force[0] * [1.0, -1.0, 1.0])
    np.testing.assert_array_equal(w.torque[1], w.torque[0] * [-1.0, 1.0, -1.0])
    assert w.force[:, 1].sum() == 0.0 and w.torque[:, 2].sum() == 0.0
    with pytest.raises(ValueError, match="pairs"):
        DemTerrain(GEOM, MICRO, 0.0, sym, dt=3e-3, n_wheels=3)


def test_lugs_turn_with_the_wheel_and_sum_onto_it() -> None:
    """Tread bars: prescribed on the carcass at even angles, turning with the wheel's pose and
    moving with its twist; their reactions add to the wheel's force, their torques and levers
    to its moment about the centre."""
    lug = DemTerrainSettings(**{**SMALL.to_dict(), "lugs": 8, "lug_height": 0.03})
    t = DemTerrain(GEOM, MICRO, 0.0, lug, dt=3e-3, n_wheels=1, seed=4)
    t.contact(_kin(0.0, GEOM.radius, 0.0, 0.0, 0.0))
    s = t.solver
    assert s.nb == 5 + 1 + 8 and t._lug_ids.shape == (1, 8)
    assert s.bodies[t._wheel_ids[0]].size[0] == pytest.approx(GEOM.radius - 0.03)
    phi, spin, v = 0.3, 5.0, np.array([2.0, 0.0, -0.1])
    rot = np.array(
        [[[math.cos(phi), 0, math.sin(phi)], [0, 1, 0], [-math.sin(phi), 0, math.cos(phi)]]]
    )
    kin = WheelKinematics(np.array([[0.2, 0.1, 0.25]]), rot, v[None], np.array([[0.0, spin, 0.0]]))
    ids, pos, quat, vel, om = t._wheel_body_states(kin)
    assert len(ids) == 9
    lever = pos[1:] - pos[0]
    np.testing.assert_allclose(np.linalg.norm(lever, axis=1), GEOM.radius - 0.015, rtol=1e-12)
    ang = np.sort(np.mod(np.arctan2(lever[:, 0], lever[:, 2]) - phi + 1e-9, 2 * math.pi)) - 1e-9
    np.testing.assert_allclose(ang, 2 * math.pi * np.arange(8) / 8, atol=1e-12)
    np.testing.assert_allclose(vel[1:], v + np.cross([0.0, spin, 0.0], lever), rtol=1e-12)
    np.testing.assert_allclose(om, np.tile([0.0, spin, 0.0], (9, 1)))
    # synthetic reactions: equal and opposite tangential forces on two opposite bars
    f = np.zeros((s.nb, 3))
    tq = np.zeros((s.nb, 3))
    f[t._wheel_ids[0]] = (10.0, 0.0, 500.0)
    f[t._lug_ids[0, 0]] = (100.0, 0.0, 0.0)
    f[t._lug_ids[0, 4]] = (-100.0, 0.0, 0.0)
    tq[t._lug_ids[0, 1]] = (0.0, -7.0, 0.0)
    force, torque = t._wheel_wrenches(f, tq)
    np.testing.assert_allclose(force[0], (10.0, 0.0, 500.0), atol=1e-9)
    couple = np.cross(t._lever[0, 0], f[t._lug_ids[0, 0]]) * 2.0
    np.testing.assert_allclose(torque[0], couple + (0.0, -7.0, 0.0), atol=1e-9)
    with pytest.raises(ValueError, match="lugs"):
        DemTerrainSettings(lugs=-1)


def test_slope_rotates_gravity() -> None:
    t = DemTerrain(GEOM, MICRO, 20.0, SMALL, dt=3e-3, n_wheels=1, seed=1)
    t.contact(_kin(0.0, GEOM.radius, 0.0, 0.0, 0.0))
    g = np.asarray(t.solver.settings.gravity)
    assert math.isclose(np.linalg.norm(g), 9.81, rel_tol=1e-12)
    assert math.isclose(math.degrees(math.atan2(-g[0], -g[2])), 20.0, rel_tol=1e-9)


def test_settings_refuse_bad_values() -> None:
    with pytest.raises(ValueError, match="cosim.dem.radius"):
        DemTerrainSettings(radius=0.0)
    with pytest.raises(ValueError, match="patch_length"):
        DemTerrainSettings(patch_length=1.0, lead=0.5, behind=0.5, shift=0.3)
    with pytest.raises(TypeError, match="unknown cosim.dem"):
        DemTerrainSettings.from_dict({"radius": 0.02, "grain": 1})
    with pytest.raises(TypeError, match="MicroParams"):
        DemTerrain(GEOM, {"kn": 1.0}, 0.0, SMALL)


class _Exploding:
    """A terrain whose soil blows up after a few steps."""

    geometry = WheelGeometry(0.47, 0.32)
    failure_types = (SimulationUnstable,)

    def __init__(self) -> None:
        self.n = 0

    def rest_height(self, load: float) -> float:
        return 0.45

    def contact(self, wheels: WheelKinematics) -> WheelWrench:
        k = len(wheels.position)
        f = np.zeros((k, 3))
        f[:, 2] = 6000.0
        return WheelWrench(f, np.zeros((k, 3)), f[:, 2], np.zeros(k), np.zeros(k))

    def step(self, dt: float) -> None:
        self.n += 1
        if self.n > 5:
            raise SimulationUnstable("speed", "12 particles exceed 60 m/s")


def test_a_blown_up_terrain_is_a_failed_run_without_a_speed() -> None:
    rec = simulate(0.0, _Exploding(), settings=CosimSettings(t_max=1.0))
    assert rec.status == "failed"
    assert "60 m/s" in rec.reason
    assert math.isnan(rec.v_max)


class _SlidingBack(_Exploding):
    """A terrain that loses the vehicle off its rear after a few steps."""

    def step(self, dt: float) -> None:
        self.n += 1
        if self.n > 5:
            raise RolledBack("wheel 0 slid back off the rear of its soil patch")


def test_a_vehicle_sliding_off_the_rear_is_immobilised_at_once() -> None:
    rec = simulate(20.0, _SlidingBack(), settings=CosimSettings(t_max=1.0))
    assert rec.status == "immobilised" and rec.v_max == 0.0
    assert rec.reason.startswith("rolled back: wheel 0")
    assert rec.sim_time < 0.1  # before t_min: no steady-state window needed


def test_wheel_rolling_back_past_the_rear_wall_raises_rolled_back() -> None:
    """The patch only moves forward: a wheel whose centre passes its rear wall (SMALL puts it
    0.3 m in front of it) has no soil under it, and the terrain says so, instead of letting the
    wheel fall through."""
    t = DemTerrain(GEOM, MICRO, 25.0, SMALL, dt=3e-3, n_wheels=1, seed=2)
    x, z, v = 0.0, GEOM.radius - 0.01, -2.0
    with pytest.raises(RolledBack, match=r"slid back off the rear .* on the 25 deg slope"):
        for _ in range(200):  # 1.2 m at most: the wall is 0.3 m behind
            t.contact(_kin(x, z, v, 0.0, 0.0))
            t.step(3e-3)
            x += v * 3e-3
    assert -0.32 < x < -0.29  # raised at the first exchange step past the wall


def test_wheel_sunk_through_the_bed_floor_raises_dug_in() -> None:
    """The floor holds the grains but not the tyre: a wheel below the floor (here wholly, so
    that it overlaps no grain and the solver steps on undisturbed) has dug through the bed, and
    the terrain says so instead of letting it sink on."""
    t = DemTerrain(GEOM, MICRO, 12.0, SMALL, dt=3e-3, n_wheels=1, seed=2)
    t.contact(_kin(0.0, GEOM.radius, 0.0, 0.0, 0.0))
    t.step(3e-3)  # on the surface: no error
    z = -t.bed_depth - GEOM.radius - 0.01  # the tyre's top just under the floor
    t.contact(_kin(0.0, z, 0.0, 0.0, 5.0))
    with pytest.raises(DugIn, match=r"wheel 0 dug through the 0\.1\d\d m bed: .* 12 deg slope"):
        t.step(3e-3)


class _DiggingIn(_Exploding):
    """A terrain whose bed a wheel digs through after a few steps, at a given wheel slip."""

    def __init__(self, slip: float) -> None:
        super().__init__()
        self.slip = slip

    def contact(self, wheels: WheelKinematics) -> WheelWrench:
        w = super().contact(wheels)
        w.slip[:] = self.slip
        return w

    def step(self, dt: float) -> None:
        self.n += 1
        if self.n > 40:
            raise DugIn("wheel 0 dug through the 0.240 m bed")


def test_a_wheel_digging_through_the_bed_ends_the_run_by_its_slip() -> None:
    """Spinning in place (slip at the immobilised test's level over the last second) it is
    immobilised at once, no steady window needed; at a low slip the bed was too shallow to
    decide the run, which fails without a speed."""
    st = CosimSettings(t_max=1.0)
    rec = simulate(10.0, _DiggingIn(0.99), settings=st)
    assert rec.status == "immobilised" and rec.v_max == 0.0
    assert rec.reason.startswith("dug in: wheel 0 dug through") and "mean slip 0.990" in rec.reason
    assert rec.sim_time < 0.2
    rec = simulate(10.0, _DiggingIn(0.5), settings=st)
    assert rec.status == "failed" and math.isnan(rec.v_max)
    assert rec.reason.startswith("bed too shallow: wheel 0") and "0.500" in rec.reason
    at_limit = simulate(10.0, _DiggingIn(st.immobile_slip), settings=st)
    assert at_limit.status == "immobilised"


def test_quaternion_from_matrix_matches_scipy_and_half_turns() -> None:
    """The wheels' quaternions (scalar Shepperd code): the rotation scipy gives, with w >= 0,
    for random rotations and the half turns where the trace is -1."""
    from scipy.spatial.transform import Rotation

    from gspknn.cosim.dem_terrain import _quat_from_matrix

    half = np.pi * np.array([[1, 0, 0], [0, 1, 0], [0, 0, 1], [0.6, 0.8, 0], [0, 0, 0]])
    rot = Rotation.concatenate([Rotation.random(500, random_state=3), Rotation.from_rotvec(half)])
    q = _quat_from_matrix(rot.as_matrix())
    assert np.all(q[:, 3] >= 0.0)
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-14)
    np.testing.assert_allclose(Rotation.from_quat(q).as_matrix(), rot.as_matrix(), atol=1e-12)
    ref = rot.as_quat()
    same = np.minimum(np.abs(q - ref).max(axis=1), np.abs(q + ref).max(axis=1))
    assert same.max() < 1e-12

"""Rigid plane: compliant normal contact, saturating tyre force, rolling resistance, relaxation."""

from __future__ import annotations

import numpy as np
import pytest

from gspknn.cosim import RigidParams, RigidTerrain, Terrain, WheelGeometry, WheelKinematics
from gspknn.cosim.terrains import kinematic_slip, tyre_force, tyre_slip

GEOM = WheelGeometry(0.467, 0.254)
P = RigidParams()


def _wheel(height: float, vx: float = 0.0, spin: float = 0.0, vz: float = 0.0, vy: float = 0.0):
    return WheelKinematics(
        position=np.array([[1.0, 2.0, height]]),
        rotation=np.eye(3)[None],
        velocity=np.array([[vx, vy, vz]]),
        angular_velocity=np.array([[0.0, spin, 0.0]]),
    )


def _settle(terr: RigidTerrain, w: WheelKinematics, seconds: float = 2.0, dt: float = 2e-3):
    for _ in range(round(seconds / dt)):
        wr = terr.contact(w)
        terr.step(dt)
    return terr.contact(w), wr


def test_normal_contact_and_rest_height():
    terr = RigidTerrain(GEOM, n_wheels=1)
    assert isinstance(terr, Terrain)
    h = terr.rest_height(6000.0)
    assert h == pytest.approx(0.467 - 6000.0 / 580e3)
    wr = terr.contact(_wheel(h))
    assert wr.force[0] == pytest.approx([0.0, 0.0, 6000.0])
    assert np.allclose(wr.torque[0], 0.0, atol=1e-9)
    # damping on the approach speed, never pulling
    wr = terr.contact(_wheel(h, vz=-0.1))
    assert wr.normal_load[0] == pytest.approx(6000.0 + 75.0 * 0.1)
    assert terr.contact(_wheel(h + 0.011, vz=1.0)).normal_load[0] == 0.0
    assert terr.contact(_wheel(0.5)).normal_load[0] == 0.0


def test_tyre_force_law():
    n = np.array([5000.0])
    assert tyre_force(np.array([1e-6]), n, 193929.0, 0.9)[0] == pytest.approx(0.193929, rel=1e-6)
    assert tyre_force(np.array([1.0]), n, 193929.0, 0.9)[0] == pytest.approx(4500.0, rel=1e-6)
    f = 3000.0
    s = tyre_slip(f, 5000.0, 193929.0, 0.9)
    assert tyre_force(np.array([s]), n, 193929.0, 0.9)[0] == pytest.approx(f)


def test_kinematic_slip_definition():
    assert kinematic_slip(np.array([10.0]), 0.5, np.array([4.0]), 0.5)[0] == pytest.approx(0.2)
    assert kinematic_slip(np.array([10.0]), 0.5, np.array([0.0]), 0.5)[0] == pytest.approx(1.0)
    assert kinematic_slip(np.array([8.0]), 0.5, np.array([5.0]), 0.5)[0] == pytest.approx(-0.2)
    assert kinematic_slip(np.array([0.0]), 0.5, np.array([0.0]), 0.5)[0] == 0.0


def test_driven_wheel_force_torque_and_rolling_resistance():
    terr = RigidTerrain(GEOM, n_wheels=1)
    h = terr.rest_height(6000.0)
    v, s = 10.0, 0.01
    spin = v / ((1 - s) * h)  # loaded radius = centre height
    wr, _ = _settle(terr, _wheel(h, vx=v, spin=spin))
    fx = tyre_force(np.array([s]), np.array([6000.0]), P.slip_stiffness, P.friction)[0]
    assert wr.slip[0] == pytest.approx(s, rel=1e-9)
    assert wr.force[0, 0] == pytest.approx(fx, rel=1e-9)
    # torque about the axle: traction at the ground (-F r) + rolling resistance (-f N r)
    m_rr = -0.015 * 6000.0 * h * np.tanh(spin * h / P.rolling_speed)
    assert wr.torque[0, 1] == pytest.approx(-fx * h + m_rr, rel=1e-9)
    # the traction force acts at the ground point: its moment about x is zero for vx only
    assert wr.torque[0, 0] == pytest.approx(0.0, abs=1e-9)


def test_friction_limit_and_lateral_stabilisation():
    terr = RigidTerrain(GEOM, n_wheels=1)
    h = terr.rest_height(6000.0)
    # spinning at standstill: the slip relaxes at the floor rate 0.5 m/s / 0.25 m = 2 /s
    wr, _ = _settle(terr, _wheel(h, vx=0.0, spin=30.0), seconds=12.0)
    assert wr.slip[0] == pytest.approx(1.0)
    assert wr.force[0, 0] == pytest.approx(0.9 * 6000.0, rel=1e-6)
    wr, _ = _settle(terr, _wheel(h, vx=10.0, spin=10.0 / h, vy=1.0))  # side slip
    assert wr.force[0, 1] < 0  # opposes the lateral velocity
    assert np.hypot(wr.force[0, 0], wr.force[0, 1]) <= 0.9 * 6000.0 * (1 + 1e-12)


def test_slip_relaxation_converges_exponentially():
    terr = RigidTerrain(GEOM, n_wheels=1)
    h = terr.rest_height(6000.0)
    w = _wheel(h, vx=5.0, spin=5.0 / (0.9 * h))
    terr.contact(w)
    terr.step(0.01)
    rate = (5.0 + P.speed_floor) / P.relaxation_length
    assert terr.relax.s[0] == pytest.approx(0.1 * (1 - np.exp(-rate * 0.01)), rel=1e-9)

"""Pinocchio HMMWV model: structure, kinematics, free fall and Newton's law."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from gspknn.vehicle import (
    G0,
    HMMWVParams,
    build_model,
    centre_coupling,
    initial_configuration,
    step_dynamics,
    step_dynamics_clutched,
    suspension_forces,
    wheel_states,
    zero_forces,
)


@pytest.fixture(scope="module")
def vm():
    return build_model()


def _random_state(vm, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    m = vm.model
    q = pin.randomConfiguration(m, -np.ones(m.nq), np.ones(m.nq))
    q[:3] = rng.normal(size=3)
    return q, rng.normal(size=m.nv)


def test_structure_and_mass(vm):
    p = HMMWVParams()
    m = vm.model
    assert (m.nq, m.nv, m.njoints) == (15, 14, 10)  # free flyer + 4 x (PZ + RY), plus universe
    assert [m.names[j] for j in vm.wheels] == ["wheel_FL", "wheel_FR", "wheel_RL", "wheel_RR"]
    # Chrono HMMWV: chassis 2086.52 kg + 4 x (spindle, upright, arms 63.933 kg + wheel 56.4 kg)
    assert vm.mass == pytest.approx(2086.52 + 4 * (63.933 + 56.4), abs=1e-9)
    assert vm.mass == pytest.approx(p.total_mass)
    # wheelbase 3.378 m, track 1.819 m
    c = p.corner_positions()
    assert c[0, 0] - c[2, 0] == pytest.approx(3.37793)
    assert c[0, 1] - c[1, 1] == pytest.approx(1.81940, abs=1e-4)


def test_static_loads_carry_the_weight():
    p = HMMWVParams()
    loads = p.static_wheel_loads()
    assert loads.sum() == pytest.approx(p.total_mass * G0)
    # COM 0.056 m ahead of mid-wheelbase: the front axle carries a little more sprung weight
    front = p.spring_preload()[:2].sum() / p.spring_preload().sum()
    assert front == pytest.approx((0.056 + 1.688965) / 3.37793)


def test_wheel_states_match_forward_kinematics(vm):
    data = vm.model.createData()
    for seed in range(3):
        q, v = _random_state(vm, seed)
        pos, rot, lin, ang, rc = wheel_states(vm, q, v)
        pin.forwardKinematics(vm.model, data, q, v)
        assert np.allclose(rc, data.oMi[vm.chassis].rotation, atol=1e-12)
        for k, j in enumerate(vm.wheels):
            o = data.oMi[j]
            assert np.allclose(pos[k], o.translation, atol=1e-12)
            assert np.allclose(rot[k], o.rotation, atol=1e-12)
            assert np.allclose(lin[k], o.rotation @ data.v[j].linear, atol=1e-12)
            assert np.allclose(ang[k], o.rotation @ data.v[j].angular, atol=1e-12)


@pytest.mark.parametrize("slope", [0.0, 17.0])
def test_free_fall_follows_g_exactly(vm, slope):
    """No contact, no internal forces: every body accelerates at g (gravity rotated by the
    slope); with springs and drive torques acting, the centre of mass still falls at g."""
    vm.set_gravity(slope)
    try:
        data = vm.model.createData()
        g = vm.model.gravity.linear.copy()
        assert np.allclose(g, [-G0 * np.sin(np.radians(slope)), 0, -G0 * np.cos(np.radians(slope))])
        q, v = _random_state(vm)
        a = pin.aba(vm.model, data, q, np.zeros(vm.model.nv), np.zeros(vm.model.nv))
        rc = pin.Quaternion(q[3:7]).matrix()
        assert np.allclose(a[:3], rc.T @ g, atol=1e-12)  # chassis linear acc (local frame)
        assert np.allclose(a[3:], 0.0, atol=1e-12)
        # internal forces: springs, dampers, wheel torques; moving state
        tau = np.zeros(vm.model.nv)
        tau[vm.iv_susp] = suspension_forces(q[vm.iq_susp], v[vm.iv_susp], vm)
        tau[vm.iv_wheel] = [300.0, -120.0, 50.0, 800.0]
        a = pin.aba(vm.model, data, q, v, tau, zero_forces(vm.model))
        pin.centerOfMass(vm.model, data, q, v, a)
        assert np.allclose(data.acom[0], g, atol=1e-10)
        # the stepping integrates free fall: after n semi-implicit Euler steps from rest,
        # z_n = z_0 - g dt^2 n (n + 1) / 2 exactly
        q0 = initial_configuration(vm, np.full(4, 1.0))
        qk, vk, dt, n = q0.copy(), np.zeros(vm.model.nv), 1e-3, 500
        fext = zero_forces(vm.model)
        for _ in range(n):
            qk, vk, _ = step_dynamics(vm, data, qk, vk, np.zeros(vm.model.nv), fext, dt)
        expected = q0[:3] + g * dt**2 * n * (n + 1) / 2
        assert np.allclose(qk[:3], expected, atol=1e-12)
        assert np.allclose(vk[:3], g * n * dt, atol=1e-12)
    finally:
        vm.set_gravity(0.0)


@pytest.mark.parametrize("wheel", [0, 3])
def test_external_wheel_force_obeys_newton(vm, wheel):
    """A force F on one wheel joint (expressed in its local frame) accelerates the centre of
    mass at F / M, whatever its point of application; at rest in a level pose a horizontal push
    moves the chassis forward at close to F/M too (only pitch and suspension differ)."""
    model = vm.model
    model.gravity.linear = np.zeros(3)
    try:
        data = model.createData()
        q, v = _random_state(vm, 5)
        pin.forwardKinematics(model, data, q, v)
        j = vm.wheels[wheel]
        f_world = np.array([1200.0, -300.0, 450.0])
        r = data.oMi[j].rotation
        fext = zero_forces(model)
        fext[j] = pin.Force(r.T @ f_world, np.zeros(3))
        tau = np.zeros(model.nv)
        a = pin.aba(model, data, q, v, tau, fext)
        pin.centerOfMass(model, data, q, v, a)
        assert np.allclose(data.acom[0], f_world / vm.mass, atol=1e-10)
        # level chassis, at rest: forward force on every wheel centre -> chassis x acceleration
        q0 = initial_configuration(vm, np.full(4, 0.46))
        fext = zero_forces(model)
        for jj in vm.wheels:
            fext[jj] = pin.Force(np.array([1000.0, 0, 0]), np.zeros(3))
        a = pin.aba(model, data, q0, np.zeros(model.nv), tau, fext)
        pin.centerOfMass(model, data, q0, np.zeros(model.nv), a)
        assert data.acom[0][0] == pytest.approx(4000.0 / vm.mass, rel=1e-12)
        assert a[0] == pytest.approx(4000.0 / vm.mass, rel=0.05)
    finally:
        vm.set_gravity(0.0)


def test_suspension_force_law(vm):
    q = np.array([0.0, 0.02, -0.05, 0.13])
    qd = np.array([0.0, 0.1, 0.0, 0.0])
    tau = suspension_forces(q, qd, vm)
    p = HMMWVParams()
    k, c = p.corner_rates()
    f0 = p.spring_preload()
    assert tau[0] == pytest.approx(-f0[0])  # design height: the spring carries its preload
    assert tau[1] == pytest.approx(-(f0[1] + 167.1e3 * 0.02 + 22.46e3 * 0.1))
    assert tau[2] == pytest.approx(-(f0[2] - 369.2e3 * 0.05))
    # beyond the 0.12 m travel a bump stop 10x the spring rate adds on
    assert tau[3] == pytest.approx(-(f0[3] + k[3] * 0.13 + 10 * k[3] * 0.01))


def test_params_from_dict_overrides_and_rejects_unknown():
    p = HMMWVParams.from_dict({"drag_coefficient": 0.7, "powertrain": {"gear_ratios": [0.3, 0.6]}})
    assert p.drag_coefficient == 0.7
    assert p.powertrain.gear_ratios == (0.3, 0.6)
    assert p.powertrain.bevel_ratio == 0.2
    with pytest.raises(TypeError):
        HMMWVParams.from_dict({"chasis_mass": 1.0})


def test_centre_clutch_locks_the_propshafts_and_conserves_spin_momentum(vm):
    """In flight (no contact), the front wheels spun and the rear at rest: the centre clutch is
    an internal torque, so it leaves the total angular momentum and the chassis untouched and
    brings the propshafts to one speed. Locked rigidly it does so in one step, at the wheels'
    mean speed (equal wheel inertias); with a torque limit L it slips first, closing their
    relative speed by dt L m per step (m: the mobility) until it sticks."""
    b = vm.params.powertrain.bevel_ratio
    c = centre_coupling(vm)
    assert np.allclose(c[vm.iv_wheel], [2.5, 2.5, -2.5, -2.5]) and c @ c == pytest.approx(25.0)
    data = vm.model.createData()
    fext = zero_forces(vm.model)
    q = initial_configuration(vm, np.full(4, 1.0))
    v0 = np.zeros(vm.model.nv)
    v0[vm.iv_wheel] = [10.0, 10.0, 0.0, 0.0]  # rad/s
    tau, dt = np.zeros(vm.model.nv), 1e-3

    def momentum(q, v):
        return pin.computeCentroidalMomentum(vm.model, data, q, v).angular.copy()

    h0 = momentum(q, v0)
    q1, v1, _, t_c = step_dynamics_clutched(vm, data, q, v0, tau, fext, dt, c, np.inf)
    assert c @ v1 == pytest.approx(0.0, abs=1e-9)  # propshafts at one speed after one step
    assert np.allclose(v1[vm.iv_wheel], 5.0, rtol=1e-6)
    assert t_c < 0.0  # braking the faster front propshaft
    assert np.allclose(v1[3:6], 0.0, atol=1e-9)  # chassis not turned
    assert np.allclose(momentum(q1, v1), h0, atol=1e-6 * np.abs(h0).max())
    # a finite limit: linear closing at the limit, then sticking
    lim, s0 = 1000.0, c @ v0  # N m; rad/s (front propshaft 50 rad/s faster)
    qk, vk, rel = q.copy(), v0.copy(), [s0]
    a0 = pin.aba(vm.model, data, q, v0, tau, fext).copy()
    mob = c @ (pin.aba(vm.model, data, q, v0, tau + c, fext) - a0)
    assert mob == pytest.approx(c @ c / vm.params.wheel_inertia[1], rel=1e-6)  # 25 / J_spin
    for _ in range(40):
        qk, vk, _, t_c = step_dynamics_clutched(vm, data, qk, vk, tau, fext, dt, c, lim)
        assert abs(t_c) <= lim
        rel.append(c @ vk)
    rel = np.array(rel)
    n_slip = int(s0 // (dt * lim * mob))  # steps at the limit
    assert 3 < n_slip < 30
    assert np.allclose(np.diff(rel[: n_slip + 1]), -dt * lim * mob, rtol=1e-3)
    assert np.allclose(rel[n_slip + 1 :], 0.0, atol=1e-9)
    assert np.allclose(momentum(qk, vk), h0, atol=1e-6 * np.abs(h0).max())
    assert b == 0.2  # the coupling's 2.5 = 1 / (2 b)

"""Contact laws against closed-form results (CPU)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gspknn.dem import Body, DemSolver, MicroParams, SolverSettings
from gspknn.dem.contact import ADHESION_RANGE

R = 0.02
RHO = 2500.0
MASS = 4.0 / 3.0 * math.pi * R**3 * RHO
NO_G = SolverSettings(gravity=(0.0, 0.0, 0.0))


def pair(
    dx: float, micro: MicroParams, mode: str = "auto", v: float = 0.0, r: float = R
) -> DemSolver:
    x = np.array([[0.0, 0.0, 0.0], [dx, 0.0, 0.0]])
    s = DemSolver(
        x,
        np.full(2, r),
        RHO,
        micro,
        settings=SolverSettings(gravity=(0, 0, 0), neighbour_list=mode),
        device="cpu",
    )
    if v:
        s.set_velocities(np.array([[v, 0.0, 0.0], [0.0, 0.0, 0.0]]))
    return s


@pytest.mark.parametrize("mode", ["half", "full"])
@pytest.mark.parametrize("k", [17, 13, 10])
def test_two_spheres_normal_force_equals_kn_overlap(mode: str, k: int) -> None:
    """Dyadic radius and overlap (exact in float32): F = kn delta to float rounding."""
    r, overlap = 2.0**-6, 2.0**-k
    micro = MicroParams(kn=3.0e6, ks=1.0e6, bn=100.0, bs=10.0, mu=0.5, mu_r=0.2)
    s = pair(2 * r - overlap, micro, mode, r=r)
    f, t, _, _ = s.contact_forces()
    assert f[0, 0] == pytest.approx(-micro.kn * overlap, rel=1e-6)
    np.testing.assert_array_equal(f[1], -f[0])
    np.testing.assert_array_equal(f[:, 1:], 0.0)
    np.testing.assert_array_equal(t, 0.0)


def test_normal_dashpot_and_adhesion() -> None:
    kn, bn, coh = 2.0e6, 150.0, 4.0e4
    micro = MicroParams(kn=kn, bn=bn, cohesion=coh)
    r_eff = R / 2
    f_c = coh * math.pi * r_eff**2
    # approaching at 0.3 m/s with overlap: F = kn delta + bn v - f_c
    s = pair(2 * R - 1e-4, micro, v=0.3)
    delta = 2 * R - float(np.float32(2 * R - 1e-4))
    f = s.contact_forces().force
    assert -f[0, 0] == pytest.approx(kn * delta + bn * 0.3 - f_c, rel=1e-4)
    # inside the adhesive gap: pull f_c (1 + delta / g), then nothing beyond the gap
    g = ADHESION_RANGE * r_eff
    for sep, expected in ((0.4 * g, f_c * 0.6), (1.5 * g, 0.0)):
        s = pair(2 * R + sep, micro)
        d = 2 * R - float(np.float32(2 * R + sep))
        f = s.contact_forces().force
        assert f[0, 0] == pytest.approx(f_c * (1 + d / g) if expected else 0.0, rel=1e-3, abs=1e-9)


@pytest.mark.parametrize("cohesion", [0.0, 1.0e5])
def test_sliding_contact_is_capped_at_mu_fn_plus_cohesion(cohesion: float) -> None:
    """A fast tangential slip saturates |F_t| at mu kn delta + f_c (f_c = sigma_a pi R_eff^2)."""
    micro = MicroParams(kn=1.0e6, ks=5.0e5, bn=0.0, bs=1000.0, mu=0.3, cohesion=cohesion)
    s = pair(2 * R - 1e-4, micro)
    s.set_velocities(np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 0.0]]))
    delta = 2 * R - float(np.float32(2 * R - 1e-4))
    f_c = cohesion * math.pi * (R / 2) ** 2
    f = s.contact_forces().force
    assert -f[0, 0] == pytest.approx(micro.kn * delta - f_c, rel=1e-4)
    assert -f[0, 1] == pytest.approx(micro.mu * micro.kn * delta + f_c, rel=1e-4)


@pytest.mark.parametrize("bn", [30.0, 150.0, 350.0])
def test_restitution_on_plane_matches_linear_dashpot(bn: float) -> None:
    kn = 2.0e6
    micro = MicroParams(kn=kn, ks=1.0e6, bn=bn, bs=0.0, mu=0.0, mu_r=0.0)
    zeta = bn / (2.0 * math.sqrt(MASS * kn))
    e = math.exp(-math.pi * zeta / math.sqrt(1.0 - zeta**2))
    s = DemSolver(
        np.array([[0.0, 0.0, R + 1e-4]]),
        np.array([R]),
        RHO,
        micro,
        [Body("plane")],
        SolverSettings(gravity=(0, 0, 0), dt=5.0e-7, substeps=50),
        device="cpu",
    )
    s.set_velocities(np.array([[0.0, 0.0, -1.0]]))
    s.advance(3.0 * math.pi * math.sqrt(MASS / kn))  # well past the end of the contact
    v = s.velocities()[0]
    assert s.positions()[0, 2] > R  # left the plane
    assert v[2] == pytest.approx(e, rel=5e-3)
    assert abs(v[0]) + abs(v[1]) < 1e-9


def test_particle_normal_on_cylinder_and_box_edge() -> None:
    micro = MicroParams(kn=1.0e6)
    delta = 2e-4
    cyl = Body("cylinder", (0.0, 0.0, 0.0), (0.3, 0.1, 0.0))  # axis along y
    box = Body("box", (1.0, 0.0, 0.0), (0.1, 0.1, 0.1))
    d_edge = (R - delta) / math.sqrt(2.0)
    x = np.array(
        [
            [0.0, 0.0, 0.3 + R - delta],  # on the curved side
            [0.0, 0.1 + R - delta, 0.0],  # on the flat cap
            [1.1 + d_edge, 0.0, 0.1 + d_edge],  # on the box edge, normal along (1, 0, 1)/sqrt 2
        ]
    )
    s = DemSolver(x, np.full(3, R), RHO, micro, [cyl, box], NO_G, device="cpu")
    f = s.contact_forces().force
    for k, normal in enumerate([(0, 0, 1), (0, 1, 0), (1 / math.sqrt(2), 0, 1 / math.sqrt(2))]):
        assert np.linalg.norm(f[k]) == pytest.approx(micro.kn * delta, rel=2e-3), k
        np.testing.assert_allclose(f[k] / np.linalg.norm(f[k]), normal, atol=1e-4)


def test_body_reaction_force_and_torque() -> None:
    """The body feels -F at the contact point: T = (p_c - x_body) x (-F)."""
    micro = MicroParams(kn=1.0e6)
    delta = 1e-4
    plate = Body("box", (0.0, 0.0, -0.05), (0.3, 0.3, 0.05))
    x = np.array([[0.1, 0.05, R - delta]])
    s = DemSolver(x, np.array([R]), RHO, micro, [plate], NO_G, device="cpu")
    _, _, f, t = s.contact_forces()
    fz = -micro.kn * delta
    assert f[0, 2] == pytest.approx(fz, rel=1e-3)
    np.testing.assert_allclose(f[0, :2], 0.0, atol=1e-6)
    np.testing.assert_allclose(t[0], [0.05 * fz, -0.1 * fz, 0.0], rtol=1e-4, atol=1e-6)


def test_spinning_cylinder_drags_a_grain_and_feels_the_torque() -> None:
    """Surface speed w x r enters the contact: F_t = bs |v_s| (below the Coulomb cap), and the
    wheel feels the resisting torque -(R - delta / 2) F_t about its axis (the contact point is
    the middle of the overlap)."""
    micro = MicroParams(kn=1.0e6, ks=5.0e5, bn=0.0, bs=20.0, mu=0.5, mu_r=0.0)
    radius, omega, delta = 0.3, 2.0, 1e-4
    wheel = Body("cylinder", (0.0, 0.0, 0.0), (radius, 0.1, 0.0), angular_velocity=(0, omega, 0))
    x = np.array([[0.0, 0.0, radius + R - delta]])
    s = DemSolver(x, np.array([R]), RHO, micro, [wheel], NO_G, device="cpu")
    f, _, fb, tb = s.contact_forces()
    v_s = omega * (radius - 0.5 * delta)  # surface speed at the contact point, along +x
    assert f[0, 0] == pytest.approx(micro.bs * v_s, rel=1e-4)
    assert f[0, 2] == pytest.approx(micro.kn * delta, rel=1e-3)
    np.testing.assert_allclose(fb[0], -f[0], rtol=1e-6)
    assert tb[0, 1] == pytest.approx(-(radius - 0.5 * delta) * micro.bs * v_s, rel=1e-4)
    assert abs(tb[0, 0]) + abs(tb[0, 2]) < 1e-6


def test_block_sliding_on_plane_caps_friction_at_mu_n() -> None:
    """A confined block of grains dragged over a rough floor: |F_t| = mu_wall N."""
    mu_w = 0.3
    micro = MicroParams(kn=2.0e6, ks=1.0e6, bn=120.0, bs=40.0, mu=0.9, mu_r=0.3)
    n_side, gap = 4, 2.0 * R
    xs = (np.arange(n_side) + 0.5) * gap
    gx, gy, gz = np.meshgrid(xs, xs, R + np.arange(3) * gap, indexing="ij")
    x = np.stack([gx.ravel(), gy.ravel(), gz.ravel()], axis=1)
    L = n_side * gap
    t = 0.02
    lift = 0.5 * R  # the sled walls clear the floor
    h = 0.5 * (4 * gap)
    sled = [
        Body("box", (-0.5 * t, 0.5 * L, lift + h), (0.5 * t, 0.5 * L + t, h), mu=0.0, name="a"),
        Body("box", (L + 0.5 * t, 0.5 * L, lift + h), (0.5 * t, 0.5 * L + t, h), mu=0.0),
        Body("box", (0.5 * L, -0.5 * t, lift + h), (0.5 * L + t, 0.5 * t, h), mu=0.0),
        Body("box", (0.5 * L, L + 0.5 * t, lift + h), (0.5 * L + t, 0.5 * t, h), mu=0.0),
    ]
    floor = Body("plane", mu=mu_w, name="floor")
    s = DemSolver(x, np.full(len(x), R), RHO, micro, [floor, *sled], device="cpu")
    s.advance(0.15)  # settle
    for b in range(1, 5):
        s.set_body_velocity(b, velocity=(0.05, 0.0, 0.0))
    s.advance(0.1)
    s.reset_body_forces()
    s.advance(0.1)
    f, _ = s.body_forces()
    weight = s.masses.sum() * 9.81
    assert -f[0, 2] == pytest.approx(weight, rel=0.02)  # the floor carries the block
    assert f[0, 0] / -f[0, 2] == pytest.approx(mu_w, rel=0.01)  # dragged along +x


def test_rolling_resistance_decelerates_a_rolling_sphere() -> None:
    """Plastic rolling torque mu_r R N: a rolling sphere slows at a = mu_r g / (1 + I/(m R^2))."""
    out = {}
    for mu_r in (0.0, 0.05):
        micro = MicroParams(kn=2.0e6, ks=1.0e6, bn=200.0, bs=50.0, mu=0.8, mu_r=mu_r)
        delta0 = MASS * 9.81 / micro.kn
        s = DemSolver(
            np.array([[0.0, 0.0, R - delta0]]),
            np.array([R]),
            RHO,
            micro,
            [Body("plane")],
            device="cpu",
        )
        v0 = 0.5
        s.set_velocities(np.array([[v0, 0.0, 0.0]]), np.array([[0.0, v0 / R, 0.0]]))
        s.advance(0.02)
        v1, t1 = s.velocities()[0, 0], s.time
        s.advance(0.2)
        out[mu_r] = (s.velocities()[0, 0] - v1) / (s.time - t1)
    assert abs(out[0.0]) < 1e-3
    assert -out[0.05] == pytest.approx(0.05 * 9.81 / 1.4, rel=0.03)

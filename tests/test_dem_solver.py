"""Solver: conservation, packing, determinism, neighbour modes, guard and input validation."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from gspknn.dem import (
    Body,
    DemSolver,
    MicroParams,
    NeighbourCapacityError,
    ParticleSpec,
    SimulationUnstable,
    SolverSettings,
    critical_time_step,
    scale_to_radius,
)
from gspknn.dem.packing import bed_height, lattice_particles, open_box, packing_fraction, settle

SPEC = ParticleSpec(radius=0.02, spread=0.2, density=2500.0)
MICRO = MicroParams(kn=2.0e6, ks=1.0e6, bn=120.0, bs=40.0, mu=0.4, mu_r=0.05)


def bed(n: int, side: float, seed: int, **kw) -> DemSolver:
    rng = np.random.default_rng(seed)
    x, r = lattice_particles((0, 0, 0), (side, side, np.inf), SPEC, n, rng)
    top = float((x[:, 2] + r).max())
    return DemSolver(
        x,
        r,
        SPEC.density,
        kw.pop("micro", MICRO),
        open_box(side, side, top, 0.04),
        device="cpu",
        **kw,
    )


def closed_box(side: float, height: float, t: float) -> list[Body]:
    lid = Body(
        "box", (0.5 * side, 0.5 * side, height + 0.5 * t), (0.5 * side + t, 0.5 * side + t, 0.5 * t)
    )
    return [*open_box(side, side, height, t), lid]


def test_closed_box_conserves_particles_and_dissipates_energy() -> None:
    side, height = 0.24, 0.24
    rng = np.random.default_rng(3)
    x, r = lattice_particles((0, 0, 0), (side, side, height), SPEC, None, rng)
    n0, m0 = len(x), None
    s = DemSolver(x, r, SPEC.density, MICRO, closed_box(side, height, 0.04), device="cpu")
    m0 = s.masses.sum()
    s.set_velocities(rng.normal(0.0, 1.0, size=(n0, 3)))
    g = 9.81

    def energy() -> float:
        return s.kinetic_energy() + float((s.masses * g * s.positions()[:, 2]).sum())

    e0 = energy()
    e_prev = e0
    for _ in range(5):
        s.advance(0.04)
        e = energy()
        assert e <= e_prev + 1e-3 * e0  # damped contacts only remove energy
        e_prev = e
    x1 = s.positions()
    assert x1.shape == (n0, 3) and np.isfinite(x1).all()
    assert s.masses.sum() == m0
    # every centre still inside the box (no escape through walls, lid or corners)
    assert (x1 >= 0.0).all() and (x1[:, :2] <= side).all() and (x1[:, 2] <= height).all()
    assert e_prev < 0.5 * e0


def test_settled_bed_packing_fraction_and_floor_load() -> None:
    side = 0.32
    s = bed(700, side, seed=5, micro=MICRO.replace(mu=0.3, mu_r=0.0))
    settle(s, max_time=1.5, min_time=0.45, rms_speed_tol=1e-2)
    x = s.positions()
    h = bed_height(x, s.radii)
    m = 2.0 * 2 * SPEC.radius  # clear of walls, floor and surface layering
    phi = packing_fraction(x, s.radii, (m, m, m), (side - m, side - m, h - m))
    assert 0.55 <= phi <= 0.64
    s.reset_body_forces()
    s.advance(0.01)
    f, _ = s.body_forces()
    weight = s.masses.sum() * 9.81
    # frictional side walls carry part of the weight; floor plus walls carry all of it
    assert -f[:, 2].sum() == pytest.approx(weight, rel=0.01)
    assert -f[0, 2] > 0.6 * weight


def test_cpu_runs_are_deterministic() -> None:
    runs = []
    for _ in range(2):
        s = bed(300, 0.24, seed=11)
        s.advance(0.15)
        runs.append((s.positions(), s.velocities(), s.angular_velocities(), s.body_forces()[0]))
    for a, b in zip(runs[0], runs[1], strict=True):
        np.testing.assert_array_equal(a, b)
    other = bed(300, 0.24, seed=12)
    other.advance(0.15)
    assert not np.array_equal(other.positions(), runs[0][0])


def test_half_and_full_neighbour_lists_agree() -> None:
    micro = MICRO.replace(cohesion=2e4)
    s_half = bed(400, 0.24, seed=2, micro=micro, settings=SolverSettings(neighbour_list="half"))
    s_half.advance(0.3)
    x, v, w = s_half.positions(), s_half.velocities(), s_half.angular_velocities()
    f_h, t_h, _, _ = s_half.contact_forces()
    s_full = DemSolver(
        x,
        s_half.radii,
        SPEC.density,
        micro,
        s_half.bodies,
        device="cpu",
        settings=SolverSettings(neighbour_list="full"),
    )
    s_full.set_velocities(v, w)
    s_half2 = DemSolver(
        x,
        s_half.radii,
        SPEC.density,
        micro,
        s_half.bodies,
        device="cpu",
        settings=SolverSettings(neighbour_list="half"),
    )
    s_half2.set_velocities(v, w)
    f_f, t_f, bf_f, bt_f = s_full.contact_forces()
    f_h2, t_h2, bf_h2, bt_h2 = s_half2.contact_forces()  # fresh histories in both
    scale = np.abs(f_f).max()
    np.testing.assert_allclose(f_h2, f_f, atol=1e-5 * scale)
    np.testing.assert_allclose(t_h2, t_f, atol=1e-5 * scale * SPEC.radius)
    np.testing.assert_allclose(bf_h2, bf_f, atol=1e-5 * scale)
    np.testing.assert_allclose(bt_h2, bt_f, atol=1e-5 * scale)
    # the run's own histories (friction and rolling springs) add to the fresh-contact forces
    assert np.abs(f_h - f_f).max() > 1e-4 * scale and np.abs(t_h).max() > 0.0


@pytest.mark.parametrize("mode", ["full", "half"])
def test_a_thread_per_slot_gives_the_particle_kernels_forces_and_motion(mode: str) -> None:
    """The contact kernel with one thread per list slot (CUDA's default) against the one with
    a thread per particle (CPU's): the same forces on grains and walls to float rounding, and
    the same bed after 100 steps of a settling, cohesive, rolling-resistant bed (the atomic
    sums differ in their last bits only)."""
    micro = MICRO.replace(cohesion=2e4)
    first = bed(400, 0.24, seed=2, micro=micro, settings=SolverSettings(neighbour_list=mode))
    first.advance(0.2)
    x, v, w = first.positions(), first.velocities(), first.angular_velocities()
    runs = []
    for threads in ("particle", "slot"):
        s = DemSolver(
            x,
            first.radii,
            SPEC.density,
            micro,
            first.bodies,
            device="cpu",
            settings=SolverSettings(neighbour_list=mode, contact_threads=threads),
        )
        assert s.slot_threads == (threads == "slot")
        s.set_velocities(v, w)
        forces = s.contact_forces()
        s.step(10)  # 100 substeps
        runs.append((forces, s.positions(), s.velocities()))
    (fp, xp, vp), (fs, xs, vs) = runs
    scale = np.abs(fp.force).max()
    assert scale > 1.0  # a loaded bed
    np.testing.assert_allclose(fs.force, fp.force, atol=1e-5 * scale)
    np.testing.assert_allclose(fs.torque, fp.torque, atol=1e-5 * scale * SPEC.radius)
    np.testing.assert_allclose(fs.body_force, fp.body_force, rtol=1e-5, atol=1e-5 * scale)
    assert np.abs(xs - x).max() > 1e-5  # the bed moved
    np.testing.assert_allclose(xs, xp, atol=1e-6)
    np.testing.assert_allclose(vs, vp, atol=1e-4 * max(1e-3, np.abs(vp).max()))


def test_snapshot_restore_replays_exactly() -> None:
    s = bed(300, 0.24, seed=4)
    s.advance(0.05)
    snap = s.snapshot()
    s.advance(0.05)
    a = s.positions()
    s.restore(snap)
    s.advance(0.05)
    np.testing.assert_array_equal(s.positions(), a)


@pytest.mark.parametrize("graphs", [False, True])
def test_set_time_step_replays_a_solver_built_with_that_step(graphs: bool) -> None:
    fine = bed(300, 0.24, seed=4, settings=SolverSettings(dt_fraction=0.25, use_graphs=graphs))
    s = bed(300, 0.24, seed=4, settings=SolverSettings(use_graphs=graphs))
    s.advance(0.01)  # records (and on graphs captures) the launches at the default step
    s.restore(fine.snapshot())
    s.set_time_step(fine.dt)
    for solver in (fine, s):
        solver.advance(0.03)
    assert s.dt == fine.dt == pytest.approx(0.5 * fine.dt_crit * 0.5)
    np.testing.assert_array_equal(s.positions(), fine.positions())
    with pytest.raises(ValueError, match="stable limit"):
        s.set_time_step(1.01 * critical_time_step(MICRO, float(s.masses.min())))
    with pytest.raises(ValueError, match="positive"):
        s.set_time_step(float("nan"))


@pytest.mark.parametrize(
    ("corrupt", "cause"),
    [("speed", "speed"), ("nan", "non-finite"), ("energy", "kinetic energy")],
)
def test_guard_stops_a_blown_up_run(corrupt: str, cause: str) -> None:
    s = bed(200, 0.24, seed=1, settings=SolverSettings(max_speed=20.0, max_kinetic_energy=50.0))
    s.advance(0.01)
    v = s.velocities()
    if corrupt == "speed":
        v[7] = (0.0, 0.0, 500.0)
    elif corrupt == "nan":
        v[3] = np.nan
    else:
        v[:] = (0.0, 0.0, 8.0)  # below max_speed, but far above the energy budget
    s.set_velocities(v)
    with pytest.raises(SimulationUnstable) as err:
        s.step(1)
    assert err.value.cause == cause
    assert cause in str(err.value)
    if corrupt == "speed":  # the message says where the runaway grain is
        assert "the fastest, grain 7 " in str(err.value)


def test_time_step_criterion_and_refusal() -> None:
    m_min = 4.0 / 3.0 * math.pi * SPEC.r_min**3 * SPEC.density
    dt_crit = critical_time_step(MICRO, m_min)
    k_eff = max(MICRO.kn, 3.5 * MICRO.ks)
    zeta = max(
        MICRO.bn / (2 * math.sqrt(MICRO.kn * m_min / 2)),
        MICRO.bs / (2 * math.sqrt(MICRO.ks * m_min / 7)),
    )
    assert dt_crit == pytest.approx(
        0.5 * math.sqrt(m_min / k_eff) * (math.sqrt(1 + zeta**2) - zeta)
    )
    stiffer = MICRO.replace(kn=4 * MICRO.kn, ks=4 * MICRO.ks)
    assert critical_time_step(stiffer, m_min) < dt_crit
    x = np.array([[0.0, 0.0, 0.0], [0.1, 0.0, 0.0]])
    r = np.full(2, SPEC.r_min)
    ok = DemSolver(
        x, r, SPEC.density, MICRO, settings=SolverSettings(dt=0.99 * dt_crit), device="cpu"
    )
    assert ok.dt == pytest.approx(0.99 * dt_crit)
    with pytest.raises(ValueError, match="exceeds the stable limit"):
        DemSolver(
            x, r, SPEC.density, MICRO, settings=SolverSettings(dt=1.01 * dt_crit), device="cpu"
        )
    with pytest.raises(ValueError, match="stable limit"):
        ok.set_micro(MICRO.replace(kn=10 * MICRO.kn))  # the running step became unstable


@pytest.mark.parametrize(
    "kwargs",
    [
        {"kn": 0.0},
        {"kn": -1e6},
        {"ks": 0.0},
        {"mu": -0.1},
        {"bn": -1.0},
        {"mu_r": -0.01},
        {"cohesion": -5.0},
        {"kn": float("nan")},
    ],
)
def test_bad_micro_parameters_raise(kwargs: dict) -> None:
    with pytest.raises(ValueError):
        MicroParams(**kwargs)


def test_bad_particles_and_settings_raise() -> None:
    x = np.zeros((2, 3))
    x[1, 0] = 0.1
    with pytest.raises(ValueError, match="radius"):
        DemSolver(x, np.array([0.02, 0.0]), 2500.0, MICRO, device="cpu")
    with pytest.raises(ValueError, match="density"):
        DemSolver(x, np.array([0.02, 0.02]), -1.0, MICRO, device="cpu")
    with pytest.raises(ValueError, match="radius"):
        ParticleSpec(radius=-0.02)
    with pytest.raises(ValueError, match="density"):
        ParticleSpec(density=0.0)
    with pytest.raises(ValueError, match="time step"):
        SolverSettings(dt=-1e-5)
    with pytest.raises(ValueError, match="positions"):
        DemSolver(np.zeros((3, 3)), np.full(2, 0.02), 2500.0, MICRO, device="cpu")
    with pytest.raises(ValueError, match="mu"):
        Body("plane", mu=-0.2)


def test_similar_grains_keep_damping_and_scale_the_time_step():
    """scale_to_radius: at k = r_to / r_from the critical step (eq. in the solver's docstring)
    scales by k exactly (the damping ratios are kept, k_eff ~ k and m ~ k^3), the relative
    overlap under a stress-scaled force (F ~ sigma r^2) is kept, and k = 1 changes nothing."""
    from gspknn.dem.solver import particle_masses

    micro = MicroParams(kn=5.0e6, ks=2.5e6, bn=150.0, bs=50.0, mu=0.5, mu_r=0.1, cohesion=5e4)
    for r0, r1 in ((0.02, 0.015), (0.02, 0.04), (0.01, 0.02)):
        k = r1 / r0
        fine = scale_to_radius(micro, r0, r1)
        dt0 = critical_time_step(micro, float(particle_masses(np.array([r0]), 2500.0)[0]))
        dt1 = critical_time_step(fine, float(particle_masses(np.array([r1]), 2500.0)[0]))
        assert dt1 / dt0 == pytest.approx(k, rel=1e-12)
        sigma = 1.0e5
        assert (sigma * r1**2 / fine.kn) / r1 == pytest.approx((sigma * r0**2 / micro.kn) / r0)
        assert (fine.mu, fine.mu_r, fine.cohesion) == (micro.mu, micro.mu_r, micro.cohesion)
    assert scale_to_radius(micro, 0.02, 0.02) == micro
    for bad in ((0.0, 0.02), (0.02, -1.0), (float("nan"), 0.02)):
        with pytest.raises(ValueError, match="radius_"):
            scale_to_radius(micro, *bad)


def test_reading_the_guard_back_less_often_changes_nothing() -> None:
    """The rebuilds are scheduled on the device after every step, so a run read back every 7
    steps takes the same rebuilds at the same steps as one read back after every step."""
    runs = []
    for every, per_call in ((1, None), (7, None), (1, 13)):
        s = bed(300, 0.24, seed=5, settings=SolverSettings(substeps=30, check_interval=every))
        s.step(61, check_interval=per_call)  # 8 intervals of 7 and 5; 4 of 13 and 9
        runs.append((s.positions(), s.velocities(), s.n_rebuilds, s.n_steps))
    for other in runs[1:]:
        np.testing.assert_array_equal(runs[0][0], other[0])
        np.testing.assert_array_equal(runs[0][1], other[1])
        assert runs[0][2:] == other[2:]
    assert runs[0][3] == 61
    assert runs[0][2] > 2  # the falling grains needed rebuilds along the way
    with pytest.raises(ValueError, match="check_interval"):
        s.step(3, check_interval=0)


def test_captured_steps_replay_the_direct_launches_exactly() -> None:
    """The graph of the steps between two read-backs (rebuilds a conditional branch in it, the
    CUDA path) reproduces the direct launches bit for bit; here on Warp's CPU graphs."""
    runs = []
    for graphs in (False, True):
        settings = SolverSettings(substeps=30, check_interval=7, use_graphs=graphs)
        s = bed(300, 0.24, seed=5, settings=settings)
        s.step(61)
        assert (s.graphs is not None) == graphs
        runs.append((s.positions(), s.angular_velocities(), s.n_rebuilds))
    np.testing.assert_array_equal(runs[0][0], runs[1][0])
    np.testing.assert_array_equal(runs[0][1], runs[1][1])
    assert runs[0][2] == runs[1][2] > 2


@pytest.mark.parametrize("graphs", [False, True])
def test_a_body_jump_schedules_a_rebuild_before_the_next_step(graphs: bool) -> None:
    """A wall moved by ``set_body_states`` onto a resting grain is in its neighbour list at the
    very next step: the grain is pushed away at once (direct launches, and a replayed graph)."""
    x = np.array([[0.0, 0.0, 0.0]])
    r = np.array([0.02])
    wall = Body("box", (0.5, 0.0, 0.0), (0.01, 0.2, 0.2))
    settings = SolverSettings(gravity=(0, 0, 0), use_graphs=graphs)
    s = DemSolver(x, r, 2500.0, MICRO, [wall], settings, "cpu")
    s.step(1)
    assert np.abs(s.velocities()).max() == 0.0
    # the wall's face 0.3 mm into the grain: a jump of 0.47 m, far past the skin
    s.set_body_states([0], [[0.0297, 0.0, 0.0]], [[0.0, 0.0, 0.0, 1.0]], [[0, 0, 0]], [[0, 0, 0]])
    rebuilds = s.n_rebuilds
    s.step(1)
    assert s.n_rebuilds == rebuilds + 1
    assert s.velocities()[0, 0] < -0.1  # pushed in -x, away from the wall


def test_a_body_outrunning_its_skin_stops_the_run() -> None:
    """A prescribed body that moves more than its skin budget between two rebuilds within one
    check interval is flagged on the device and raised at the read-back."""
    x = np.array([[0.0, 0.0, 0.0]])
    r = np.array([0.02])
    s = DemSolver(
        x,
        r,
        2500.0,
        MICRO,
        [Body("box", (0.5, 0.0, 0.0), (0.01, 0.2, 0.2))],
        SolverSettings(gravity=(0, 0, 0), substeps=10, check_interval=5),
        "cpu",
    )
    s.step(1)
    speed = 2.0 * s.max_body_disp / (s.substeps * s.dt)  # twice the budget in one step
    s.set_body_velocity(0, (speed, 0.0, 0.0))
    with pytest.raises(SimulationUnstable, match="a body moved") as err:
        s.step(5)
    assert err.value.cause == "skin" and "the 5 steps up to" in str(err.value)


def test_a_grain_outrunning_its_skin_stops_the_run_and_is_named() -> None:
    """A free grain thrown fast enough to cross its whole skin budget in one step (under the
    speed limit) stops the run at the read-back; the error names it and its speed, so that a
    grain thrown fast can be told from a blow-up."""
    x = np.array([[0.0, 0.0, 0.0], [0.5, 0.0, 0.0]])
    r = np.array([0.02, 0.02])
    settings = SolverSettings(gravity=(0, 0, 0), max_kinetic_energy=1e3)
    s = DemSolver(x, r, 2500.0, MICRO, [], settings, "cpu")
    speed = 1.5 * s.max_disp / (s.substeps * s.dt)  # 1.5 budgets in one step
    assert speed < s.settings.max_speed
    s.set_velocities(np.array([[0.0, 0.0, 0.0], [0.0, speed, 0.0]]))
    with pytest.raises(SimulationUnstable, match="since the last neighbour rebuild") as err:
        s.step(1)
    assert err.value.cause == "skin"
    assert f"grain 1 (r = 0.02 m), at (0.5, {1.5 * s.max_disp:.4g}, 0) m" in str(err.value)
    assert f"moving at {speed:.3g} m/s" in str(err.value)


def test_a_grain_falling_fast_asks_for_its_rebuild_in_time() -> None:
    """A grain accelerating through half its skin budget per step (as one falling through a
    deposit): the guard asks for a rebuild where the grain will cross its share of the budget
    within the next step, not only once it has, so the run goes on until the grain crosses the
    whole budget in one step. (Asking only after the crossing, it stopped at 0.51 budgets per
    step, step 95 here.) It falls as g t^2 / 2."""
    g = 200.0
    settings = SolverSettings(gravity=(0, 0, -g), max_kinetic_energy=1e3)
    s = DemSolver(np.zeros((1, 3)), np.array([0.02]), 2500.0, MICRO, [], settings, "cpu")
    step = s.substeps * s.dt
    s.step(150)
    assert g * s.time * step / s.max_disp > 0.75  # budgets per step at the end
    assert s.n_rebuilds > 20
    np.testing.assert_allclose(s.positions()[0, 2], -0.5 * g * s.time**2, rtol=2e-3)


def test_half_list_holds_a_crowded_particle() -> None:
    """Particle 0 has 12 touching neighbours (FCC shell), all of higher index, and 6 walls
    through it: 18 entries of its half list, more than the 16 slots that once overflowed under
    a wheel at hifi."""
    d = 0.04
    shell = [(a, b, 0.0) for a in (-1, 1) for b in (-1, 1)]
    shell += [(a, 0.0, b) for a in (-1, 1) for b in (-1, 1)]
    shell += [(0.0, a, b) for a in (-1, 1) for b in (-1, 1)]
    x = np.vstack([[0.0, 0.0, 0.0], np.array(shell) * d / math.sqrt(2.0)])
    r = np.full(len(x), 0.5 * d)
    walls = [
        Body("plane", (0.0, 0.0, 0.0), rotation=q)
        for q in ((0, 0, 0, 1), (1, 0, 0, 0), (0.7071068, 0, 0, 0.7071068))
        + ((-0.7071068, 0, 0, 0.7071068), (0, 0.7071068, 0, 0.7071068))
        + ((0, -0.7071068, 0, 0.7071068),)
    ]
    settings = SolverSettings(neighbour_list="half", gravity=(0, 0, 0))
    s = DemSolver(x, r, 2500.0, MICRO, walls, settings, "cpu")
    s.contact_forces()
    s.check()  # a NeighbourCapacityError here if the list overflowed
    counts = s.contact_counts()
    assert counts[0] == 12 + 6 and s.capacity >= 18
    small = DemSolver(x, r, 2500.0, MICRO, walls, replace(settings, neighbour_capacity=16), "cpu")
    small.contact_forces()
    with pytest.raises(NeighbourCapacityError):
        small.check()


@pytest.mark.parametrize("where", ["capture", "first launch"])
def test_a_failed_capture_falls_back_to_direct_launches(
    monkeypatch: pytest.MonkeyPatch, where: str
) -> None:
    """A graph that fails to capture (a driver without conditional nodes, say) or to
    instantiate at its first launch (CUDA refusing what a conditional node holds, as an H100
    did with a memory node in it) warns and steps with direct launches, with the same result."""
    import gspknn.dem.solver as solver_module

    class Refused:
        def __init__(self, *args: object, **kwargs: object) -> None:
            raise RuntimeError("conditional graph nodes are not supported")

    def refused_launch(graph: object, *args: object, **kwargs: object) -> None:
        raise RuntimeError("Graph creation error: Warp CUDA error 1: invalid argument")

    ref = bed(300, 0.24, seed=5, settings=SolverSettings(substeps=30, check_interval=7))
    ref.step(20)
    s = bed(
        300, 0.24, seed=5, settings=SolverSettings(substeps=30, check_interval=7, use_graphs=True)
    )
    if where == "capture":
        monkeypatch.setattr(solver_module.wp, "ScopedCapture", Refused)
    else:
        monkeypatch.setattr(solver_module.wp, "capture_launch", refused_launch)
    with pytest.warns(RuntimeWarning, match="graph capture failed"):
        s.step(20)
    assert s.graphs is None
    np.testing.assert_array_equal(s.positions(), ref.positions())


def _lists(s: DemSolver) -> list[set[int]]:
    nbr, cnt = s.nbr.numpy(), s.count.numpy()
    return [set(nbr[: cnt[i], i].tolist()) for i in range(s.n)]


def _brute_force_lists(s: DemSolver, half: bool) -> list[set[int]]:
    x, r = s.positions().astype(np.float64), s.radii
    d = np.linalg.norm(x[:, None, :] - x[None, :, :], axis=2)
    near = d < r[:, None] + r[None, :] + s.skin
    np.fill_diagonal(near, False)
    if half:
        near &= np.arange(s.n)[None, :] > np.arange(s.n)[:, None]
    return [set(np.nonzero(row)[0].tolist()) for row in near]


@pytest.mark.parametrize("mode", ["half", "full"])
def test_the_cell_grid_finds_every_pair_within_the_skin(mode: str) -> None:
    """The Verlet list from the cell grid holds exactly the pairs within r_i + r_j + skin, for
    grains inside the initial extent and for grains moved far outside it (their cells wrap
    into buckets that other cells use; the distance test keeps the strangers out)."""
    settings = SolverSettings(gravity=(0, 0, 0), neighbour_list=mode)
    s = bed(300, 0.24, seed=2, settings=settings)
    x = s.positions().astype(np.float64)
    x[:40] += (3.7, -5.1, 11.3)  # a cluster far outside the extent, still touching each other
    x[40] += (-0.91, 0.0, 0.0)  # one straggler, alone
    s.relocate_particles(x)
    s._rebuild()
    bodies = set(range(s.n, s.n + s.nb))
    got = [nb - bodies for nb in _lists(s)]
    want = _brute_force_lists(s, half=mode == "half")
    assert got == want
    assert sum(len(w) for w in want[:40]) > 25  # the far cluster's pairs are in it
    assert not want[40]


def test_the_cell_grid_lists_do_not_depend_on_the_bucket_count() -> None:
    """Capping the buckets (distant cells then share them) leaves the lists, in order, as they
    were: the candidates of a query are filtered by distance, and a query spans at most three
    cells a side, which never share a bucket."""
    import gspknn.dem.solver as solver_module

    runs = []
    for per_particle in (1000, 0.02):  # the extent's own cells; 4-8 a side
        old = solver_module.CELLS_PER_PARTICLE
        solver_module.CELLS_PER_PARTICLE = per_particle
        try:
            s = bed(300, 0.24, seed=2, settings=SolverSettings(gravity=(0, 0, 0)))
        finally:
            solver_module.CELLS_PER_PARTICLE = old
        s._rebuild()
        runs.append((s.cell_count.shape[0], s.nbr.numpy().copy(), s.count.numpy().copy()))
    assert runs[1][0] <= 128 and 4 * runs[1][0] < runs[0][0]  # a few buckets, and many
    np.testing.assert_array_equal(runs[0][2], runs[1][2])
    np.testing.assert_array_equal(runs[0][1], runs[1][1])


def test_a_crowded_cell_stops_the_run() -> None:
    """More grains in one cell than its bucket holds (here 30 piled into one spot) cannot be
    listed, and the run stops instead of missing contacts."""
    settings = SolverSettings(gravity=(0, 0, 0), neighbour_capacity=64)
    s = bed(300, 0.24, seed=2, settings=settings)
    x = s.positions().astype(np.float64)
    x[:30] = x[0] + np.random.default_rng(0).uniform(0.0, 0.002, size=(30, 3))
    s.relocate_particles(x)
    with pytest.raises(NeighbourCapacityError, match="grid cell's 24 slots"):
        s.step(1)


def test_the_kernels_compile_for_cuda(tmp_path) -> None:
    """The DEM kernels generate CUDA code that NVRTC compiles (PTX for an H100, sm_90): the
    CUDA path's code, checked where no GPU is (Warp's wheel carries NVRTC)."""
    import warp as wp

    import gspknn.dem.contact as contact_module
    import gspknn.dem.solver as solver_module

    ptx = []
    for module in (solver_module, contact_module):
        (path,) = wp.compile_aot_module(module, arch=90, module_dir=tmp_path, use_ptx=True)
        ptx.append(path.read_bytes())
    for kernel in ("bin_particles", "sort_cells", "build_neighbours", "schedule_rebuild"):
        assert f".entry {kernel}_".encode() in ptx[0]
    assert b".entry contact_forces_" in ptx[1] and b".entry contact_forces_slots_" in ptx[1]

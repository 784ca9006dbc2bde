"""PSO of eq. 7: convergence on sphere and Rastrigin (10-D), mechanics, determinism, errors."""

import math

import pytest
import torch

from gspknn.models.pso import pso_minimize, uniform_swarm

torch.set_num_threads(1)

DIM, HALF = 10, 5.12


def sphere(p: torch.Tensor) -> torch.Tensor:
    return (p**2).sum(dim=1)


def rastrigin(p: torch.Tensor) -> torch.Tensor:
    return 10.0 * p.shape[1] + (p**2 - 10.0 * torch.cos(2.0 * math.pi * p)).sum(dim=1)


def swarm(n: int, seed: int) -> tuple[torch.Tensor, torch.Generator]:
    gen = torch.Generator().manual_seed(seed)
    return uniform_swarm(n, -HALF, HALF, dim=DIM, generator=gen), gen


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_sphere_10d_paper_settings(seed):
    # the paper's swarm (40 particles, s = 0.729, l1 = l2 = 1.495), 200 iterations
    x0, gen = swarm(40, seed)
    res = pso_minimize(sphere, x0, n_iter=200, bounds=(-HALF, HALF), generator=gen)
    assert res.best_fitness < 1e-8
    assert float(res.best_position.abs().max()) < 1e-4


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_rastrigin_10d_global_minimum(seed):
    # Rastrigin has ~10^10 local minima in the box; the paper's constant s = 0.729 with 40
    # particles stalls in one of them (f ~ 1-9). Stated settings that reach the global basin:
    # 500 particles, 2000 iterations, s decreasing 0.9 -> 0.4, l1 = l2 = 2.0, |v| <= 20 % of
    # the box width (30 of 30 seeds tried gave f < 1e-6).
    x0, gen = swarm(500, seed)
    res = pso_minimize(
        rastrigin,
        x0,
        n_iter=2000,
        inertia=(0.9, 0.4),
        cognitive=2.0,
        social=2.0,
        velocity_clamp=0.2 * 2 * HALF,
        bounds=(-HALF, HALF),
        generator=gen,
    )
    assert res.best_fitness < 1e-6
    assert float(res.best_position.abs().max()) < 1e-3


def test_history_monotone_and_counts():
    x0, gen = swarm(20, 0)
    calls = []

    def f(p):
        calls.append(p.shape)
        return rastrigin(p)

    res = pso_minimize(f, x0, n_iter=30, generator=gen)
    assert res.history.shape == (31,)
    assert torch.all(res.history[1:] <= res.history[:-1])
    assert res.best_fitness == pytest.approx(float(res.history[-1]))
    assert res.best_fitness == pytest.approx(float(rastrigin(res.best_position[None])[0]))
    # the whole swarm is evaluated at once: one call per iteration plus the initial one
    assert len(calls) == 31 and all(s == (20, DIM) for s in calls)
    assert res.n_iter == 30 and res.n_evaluations == 31 * 20


def test_seeded_generator_is_deterministic():
    runs = []
    for seed in (7, 7, 8):
        x0, gen = swarm(15, seed)
        runs.append(pso_minimize(rastrigin, x0, n_iter=25, generator=gen))
    assert torch.equal(runs[0].best_position, runs[1].best_position)
    assert torch.equal(runs[0].history, runs[1].history)
    assert not torch.equal(runs[0].best_position, runs[2].best_position)


def test_bounds_hold_and_constrained_optimum_on_the_wall():
    # sphere centred at 3 with the box [-1, 1]: the constrained optimum is x = 1 everywhere
    seen = []

    def f(p):
        seen.append(p.clone())
        return ((p - 3.0) ** 2).sum(dim=1)

    gen = torch.Generator().manual_seed(0)
    x0 = uniform_swarm(20, -1.0, 1.0, dim=4, generator=gen)
    res = pso_minimize(f, x0, n_iter=60, bounds=(-1.0, 1.0), generator=gen)
    allpos = torch.cat(seen)
    assert float(allpos.max()) <= 1.0 and float(allpos.min()) >= -1.0
    assert torch.allclose(res.best_position, torch.ones(4, dtype=torch.float64), atol=1e-6)


def test_velocity_clamp_limits_each_step():
    seen = []

    def f(p):
        seen.append(p.clone())
        return rastrigin(p)

    x0, gen = swarm(10, 3)
    pso_minimize(f, x0, n_iter=20, velocity_clamp=0.05, generator=gen)
    steps = torch.stack([b - a for a, b in zip(seen[:-1], seen[1:], strict=True)])
    assert float(steps.abs().max()) <= 0.05 + 1e-12
    assert float(steps.abs().max()) > 0.04  # the clamp is active, not a trivially idle swarm


def test_tol_stops_early():
    x0, gen = swarm(40, 0)
    res = pso_minimize(sphere, x0, n_iter=500, tol=1e-2, generator=gen)
    assert res.n_iter < 500 and res.best_fitness < 1e-2
    assert res.history.shape == (res.n_iter + 1,)


def test_non_finite_fitness_never_becomes_best():
    def f(p):
        out = sphere(p)
        return torch.where(p[:, 0] > 0, torch.full_like(out, float("nan")), out)

    x0, gen = swarm(30, 1)
    res = pso_minimize(f, x0, n_iter=40, generator=gen)
    assert math.isfinite(res.best_fitness)
    assert float(res.best_position[0]) <= 0


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"n_iter": -1}, "n_iter"),
        ({"inertia": -0.1}, "inertia"),
        ({"inertia": (0.9, 0.4, 0.1)}, "inertia"),
        ({"social": -1.0}, "social"),
        ({"velocity_clamp": 0.0}, "velocity_clamp"),
        ({"bounds": (1.0, -1.0)}, "bounds"),
        ({"init_velocities": torch.zeros(3, 3)}, "init_velocities"),
    ],
)
def test_bad_parameters_raise(kwargs, match):
    x0, _ = swarm(5, 0)
    with pytest.raises(ValueError, match=match):
        pso_minimize(sphere, x0, **kwargs)


def test_bad_fitness_shape_and_swarm_shape_raise():
    x0, _ = swarm(5, 0)
    with pytest.raises(ValueError, match="fitness must return shape"):
        pso_minimize(lambda p: p.sum(), x0, n_iter=1)
    with pytest.raises(ValueError, match="init_positions"):
        pso_minimize(sphere, torch.zeros(5), n_iter=1)
    with pytest.raises(ValueError, match="dim"):
        uniform_swarm(5, -1.0, 1.0)

"""Batched global-best particle swarm optimisation (paper eq. 7).

All particles are moved and evaluated together: the fitness callable receives the whole swarm
as one ``(n_particles, D)`` tensor and returns ``(n_particles,)`` values, so a neural-network
fitness can evaluate every particle's weights in a single batched forward pass.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import torch

__all__ = ["PSOResult", "pso_minimize", "uniform_swarm"]

Bound = float | torch.Tensor


@dataclass(frozen=True)
class PSOResult:
    """Outcome of :func:`pso_minimize`.

    ``history[k]`` is the global-best fitness after iteration ``k`` (``history[0]`` is the
    initial swarm), so it is non-increasing; ``n_iter`` counts the velocity updates done.
    """

    best_position: torch.Tensor
    best_fitness: float
    history: torch.Tensor
    n_iter: int
    n_evaluations: int


def uniform_swarm(
    n_particles: int,
    low: Bound,
    high: Bound,
    *,
    dim: int | None = None,
    generator: torch.Generator | None = None,
    dtype: torch.dtype = torch.float64,
) -> torch.Tensor:
    """Draw ``n_particles`` positions uniformly in the box ``[low, high]``.

    ``low`` and ``high`` are scalars (then ``dim`` is required) or ``(D,)`` tensors.
    """
    low_t = torch.as_tensor(low, dtype=dtype)
    high_t = torch.as_tensor(high, dtype=dtype)
    if low_t.ndim == 0 and high_t.ndim == 0:
        if dim is None or dim < 1:
            raise ValueError(f"dim must be a positive int when low/high are scalars, got {dim}")
        low_t, high_t = low_t.expand(dim), high_t.expand(dim)
    low_t, high_t = torch.broadcast_tensors(low_t, high_t)
    if n_particles < 1:
        raise ValueError(f"n_particles must be >= 1, got {n_particles}")
    if not bool(torch.all(high_t > low_t)):
        raise ValueError("high must be greater than low in every dimension")
    u = torch.rand((n_particles, low_t.numel()), generator=generator, dtype=dtype)
    return low_t + u * (high_t - low_t)


def _finite_or_inf(f: torch.Tensor) -> torch.Tensor:
    return torch.where(torch.isfinite(f), f, torch.full_like(f, float("inf")))


@torch.no_grad()
def pso_minimize(
    fitness: Callable[[torch.Tensor], torch.Tensor],
    init_positions: torch.Tensor,
    *,
    n_iter: int = 100,
    inertia: float | tuple[float, float] = 0.729,
    cognitive: float = 1.495,
    social: float = 1.495,
    init_velocities: torch.Tensor | None = None,
    velocity_clamp: Bound | None = None,
    bounds: tuple[Bound, Bound] | None = None,
    tol: float | None = None,
    generator: torch.Generator | None = None,
) -> PSOResult:
    """Minimise ``fitness`` with the global-best PSO of eq. 7.

    Each iteration, for particle i and dimension d (R1, R2 ~ U[0, 1) drawn per particle and
    dimension)::

        v <- s v + l1 R1 (pbest - p) + l2 R2 (gbest - p)
        p <- p + v

    with ``s = inertia``, ``l1 = cognitive``, ``l2 = social`` (defaults are the paper's
    s = 0.729, l1 = l2 = 1.495). ``inertia=(s_start, s_end)`` decreases s linearly over the
    iterations (Shi and Eberhart's schedule), an extension beyond the paper for multimodal
    functions. ``velocity_clamp`` (scalar or ``(D,)``) limits each velocity
    component to ``[-vmax, vmax]``; ``bounds = (low, high)`` keeps positions inside the box,
    and a component that hits a wall has its velocity set to zero. Non-finite fitness values
    count as ``+inf``. The paper's stopping rule "fitness below epsilon" is ``tol``: the run
    stops as soon as the global best falls below it.

    Args:
        fitness: maps a ``(n_particles, D)`` tensor to a ``(n_particles,)`` tensor.
        init_positions: ``(n_particles, D)`` starting swarm (see :func:`uniform_swarm`).
        generator: seeded ``torch.Generator``; the same seed gives the same run.
    """
    if init_positions.ndim != 2 or init_positions.shape[0] < 1 or init_positions.shape[1] < 1:
        raise ValueError(
            f"init_positions must have shape (n_particles, D), got {tuple(init_positions.shape)}"
        )
    if n_iter < 0:
        raise ValueError(f"n_iter must be >= 0, got {n_iter}")
    if isinstance(inertia, tuple):
        if len(inertia) != 2:
            raise ValueError(f"inertia must be a float or a (start, end) pair, got {inertia}")
        s_start, s_end = float(inertia[0]), float(inertia[1])
    else:
        s_start = s_end = float(inertia)
    for name, value in (
        ("inertia", s_start),
        ("inertia", s_end),
        ("cognitive", cognitive),
        ("social", social),
    ):
        if not value >= 0:
            raise ValueError(f"{name} must be >= 0, got {value}")
    if tol is not None and not tol == tol:  # NaN
        raise ValueError("tol must be a number or None")

    pos = init_positions.clone()
    dtype, device = pos.dtype, pos.device
    n_particles, dim = pos.shape

    low = high = None
    if bounds is not None:
        low = torch.as_tensor(bounds[0], dtype=dtype, device=device).expand(dim)
        high = torch.as_tensor(bounds[1], dtype=dtype, device=device).expand(dim)
        if not bool(torch.all(high > low)):
            raise ValueError("bounds: high must be greater than low in every dimension")
        pos = torch.minimum(torch.maximum(pos, low), high)
    vmax = None
    if velocity_clamp is not None:
        vmax = torch.as_tensor(velocity_clamp, dtype=dtype, device=device).expand(dim)
        if not bool(torch.all(vmax > 0)):
            raise ValueError("velocity_clamp must be positive")

    if init_velocities is None:
        vel = torch.zeros_like(pos)
    else:
        if init_velocities.shape != pos.shape:
            raise ValueError(
                f"init_velocities must have shape {tuple(pos.shape)}, "
                f"got {tuple(init_velocities.shape)}"
            )
        vel = init_velocities.to(dtype=dtype, device=device).clone()

    def evaluate(p: torch.Tensor) -> torch.Tensor:
        f = fitness(p)
        if f.shape != (n_particles,):
            raise ValueError(f"fitness must return shape ({n_particles},), got {tuple(f.shape)}")
        return _finite_or_inf(f.to(dtype))

    f = evaluate(pos)
    pbest, pbest_f = pos.clone(), f.clone()
    g = int(torch.argmin(pbest_f))
    gbest, gbest_f = pbest[g].clone(), pbest_f[g].clone()
    history = [float(gbest_f)]
    n_done = 0
    for k in range(n_iter):
        if tol is not None and float(gbest_f) < tol:
            break
        s = s_start + (s_end - s_start) * k / max(n_iter - 1, 1)
        r1 = torch.rand((n_particles, dim), generator=generator, dtype=dtype, device=device)
        r2 = torch.rand((n_particles, dim), generator=generator, dtype=dtype, device=device)
        vel = s * vel + cognitive * r1 * (pbest - pos) + social * r2 * (gbest - pos)
        if vmax is not None:
            vel = torch.minimum(torch.maximum(vel, -vmax), vmax)
        pos = pos + vel
        if low is not None and high is not None:
            clipped = torch.minimum(torch.maximum(pos, low), high)
            vel = torch.where(clipped != pos, torch.zeros_like(vel), vel)
            pos = clipped
        f = evaluate(pos)
        better = f < pbest_f
        pbest = torch.where(better[:, None], pos, pbest)
        pbest_f = torch.where(better, f, pbest_f)
        g = int(torch.argmin(pbest_f))
        if pbest_f[g] < gbest_f:
            gbest, gbest_f = pbest[g].clone(), pbest_f[g].clone()
        history.append(float(gbest_f))
        n_done += 1
    return PSOResult(
        best_position=gbest,
        best_fitness=float(gbest_f),
        history=torch.tensor(history, dtype=torch.float64),
        n_iter=n_done,
        n_evaluations=(n_done + 1) * n_particles,
    )

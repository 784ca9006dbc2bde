"""Particle generation (jittered lattice), containers and gravity settling."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from .params import ParticleSpec
from .solver import Body, DemSolver


def sphere_volumes(radii: np.ndarray) -> np.ndarray:
    """V = 4/3 pi r^3."""
    return 4.0 / 3.0 * math.pi * np.asarray(radii, dtype=np.float64) ** 3


def lattice_particles(
    lo: Sequence[float],
    hi: Sequence[float],
    spec: ParticleSpec,
    n: int | None,
    rng: np.random.Generator,
) -> tuple[np.ndarray, np.ndarray]:
    """Non-overlapping spheres on a jittered cubic lattice, filled layer by layer from ``lo``.

    The lattice spacing is 2.04 r_max; each centre is jittered by up to 90 % of its free play
    (spacing / 2 - r_i), so no two spheres touch. The footprint is [lo, hi] in x and y; layers
    stack upward in z until ``n`` spheres are placed (``n`` None: fill up to ``hi[2]``).
    Order is layer by layer (spatially coherent memory layout).
    """
    lo_a = np.asarray(lo, dtype=np.float64)
    hi_a = np.asarray(hi, dtype=np.float64)
    s = 2.04 * spec.r_max
    nx = int(math.floor((hi_a[0] - lo_a[0]) / s))
    ny = int(math.floor((hi_a[1] - lo_a[1]) / s))
    if nx < 1 or ny < 1:
        raise ValueError(
            f"footprint {hi_a[:2] - lo_a[:2]} m holds no sphere of radius {spec.r_max}"
        )
    per_layer = nx * ny
    if n is None:
        nz = int(math.floor((hi_a[2] - lo_a[2]) / s))
        n = per_layer * nz
    if n <= 0:
        raise ValueError(f"number of particles must be positive, got {n}")
    nz = math.ceil(n / per_layer)
    ox = lo_a[0] + 0.5 * (hi_a[0] - lo_a[0] - nx * s) + 0.5 * s
    oy = lo_a[1] + 0.5 * (hi_a[1] - lo_a[1] - ny * s) + 0.5 * s
    k, j, i = np.meshgrid(np.arange(nz), np.arange(ny), np.arange(nx), indexing="ij")
    centres = np.stack(
        [ox + i.ravel() * s, oy + j.ravel() * s, lo_a[2] + 0.5 * s + k.ravel() * s], axis=1
    )[:n]
    radii = spec.radius * (1.0 + spec.spread * rng.uniform(-1.0, 1.0, size=n))
    play = 0.9 * (0.5 * s - radii)
    centres = centres + rng.uniform(-1.0, 1.0, size=(n, 3)) * play[:, None]
    return centres, radii


def open_box(
    length: float, width: float, height: float, thickness: float, mu: float | None = None
) -> list[Body]:
    """A fixed box of plates with inner volume [0, L] x [0, W] x [0, H] and no lid."""
    t = thickness
    L, W, H = length, width, height
    hz = 0.5 * H
    return [
        Body(
            "box",
            (0.5 * L, 0.5 * W, -0.5 * t),
            (0.5 * L + t, 0.5 * W + t, 0.5 * t),
            mu=mu,
            name="bottom",
        ),
        Body("box", (-0.5 * t, 0.5 * W, hz), (0.5 * t, 0.5 * W + t, hz), mu=mu, name="x0"),
        Body("box", (L + 0.5 * t, 0.5 * W, hz), (0.5 * t, 0.5 * W + t, hz), mu=mu, name="x1"),
        Body("box", (0.5 * L, -0.5 * t, hz), (0.5 * L + t, 0.5 * t, hz), mu=mu, name="y0"),
        Body("box", (0.5 * L, W + 0.5 * t, hz), (0.5 * L + t, 0.5 * t, hz), mu=mu, name="y1"),
    ]


def packing_fraction(
    positions: np.ndarray,
    radii: np.ndarray,
    lo: Sequence[float],
    hi: Sequence[float],
    resolution: float | None = None,
) -> float:
    """Solid fraction of the box [lo, hi], sampled on a regular grid of points (spacing
    ``resolution``, default a quarter of the smallest radius): the share of points inside any
    sphere. Keep [lo, hi] a couple of diameters away from walls and free surfaces."""
    x = np.asarray(positions, dtype=np.float64)
    r = np.asarray(radii, dtype=np.float64)
    lo_a, hi_a = np.asarray(lo, dtype=np.float64), np.asarray(hi, dtype=np.float64)
    if np.any(hi_a <= lo_a):
        raise ValueError(f"empty region {lo_a} .. {hi_a}")
    h = 0.25 * float(r.min()) if resolution is None else float(resolution)
    n = np.maximum(1, np.round((hi_a - lo_a) / h).astype(int))
    axes = [lo_a[k] + (np.arange(n[k]) + 0.5) * (hi_a[k] - lo_a[k]) / n[k] for k in range(3)]
    solid = np.zeros(tuple(n), dtype=bool)
    step = (hi_a - lo_a) / n
    for c, rad in zip(x, r, strict=True):
        i0 = np.maximum(np.floor((c - rad - lo_a) / step).astype(int), 0)
        i1 = np.minimum(np.ceil((c + rad - lo_a) / step).astype(int), n)
        if np.any(i1 <= i0):
            continue
        dx = axes[0][i0[0] : i1[0]] - c[0]
        dy = axes[1][i0[1] : i1[1]] - c[1]
        dz = axes[2][i0[2] : i1[2]] - c[2]
        inside = dx[:, None, None] ** 2 + dy[None, :, None] ** 2 + dz[None, None, :] ** 2
        solid[i0[0] : i1[0], i0[1] : i1[1], i0[2] : i1[2]] |= inside <= rad * rad
    return float(solid.mean())


def bed_height(positions: np.ndarray, radii: np.ndarray, top_fraction: float = 0.02) -> float:
    """Height of a bed's free surface: mean top (z + r) of its highest ``top_fraction``."""
    top = np.asarray(positions)[:, 2] + np.asarray(radii)
    k = max(1, int(round(top_fraction * top.size)))
    return float(np.sort(top)[-k:].mean())


def settle(
    solver: DemSolver,
    max_time: float,
    min_time: float = 0.0,
    rms_speed_tol: float = 5.0e-3,
    check_time: float = 0.02,
) -> float:
    """Run until the rms particle speed falls below ``rms_speed_tol`` (after ``min_time``) or
    ``max_time`` has passed; returns the simulated time spent (s)."""
    t0 = solver.time
    while solver.time - t0 < max_time:
        solver.advance(check_time)
        if solver.time - t0 < min_time:
            continue
        v = solver.velocities()
        if math.sqrt(float((v * v).sum(1).mean())) < rms_speed_tol:
            break
    return solver.time - t0


def deposit(solver: DemSolver, top: float, max_time: float, rms_speed_tol: float) -> float:
    """Settle grains generated up to height ``top`` (m) under the solver's gravity: for at
    least the free-fall time from ``top``, then until ``settle``'s rms speed test passes or
    ``max_time`` has passed; returns the simulated time spent (s)."""
    g = max(-float(solver.settings.gravity[2]), 1e-3)
    return settle(solver, max_time, min_time=math.sqrt(2.0 * top / g), rms_speed_tol=rms_speed_tol)

"""DEM throughput: particle-steps per second and bytes per particle for a shear-box-like bed.

A bed of ``--base`` grains (r = 0.02 m +- 20 %, 2500 kg/m^3) is settled under gravity in an open
box (L = W = 2 H); larger sizes tile that settled block side by side in x and y (one box around
all tiles), so every size has the same local structure (about 10 diameters deep). Each size is
then timed in two regimes:

* ``static``: the bed at rest, neighbour list rebuilt only when the skin is used up (as in the
  consolidation and quasi-static shear phases);
* ``rebuild``: the Verlet list and cell grid rebuilt before every step of ``--substeps``
  substeps (a lower bound, for fast granular flow).

Throughput is given per wall second and, for CPU runs on shared machines, per CPU second of
this process (time.process_time).

Run:  python benchmarks/bench_dem.py --device cuda:0 --sizes 5000 50000 1000000
Only numpy and warp are needed.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402
import warp as wp  # noqa: E402
from reference_micro import MICRO  # noqa: E402

from gspknn.dem import DemSolver, ParticleSpec, SolverSettings  # noqa: E402
from gspknn.dem.packing import lattice_particles, open_box, settle  # noqa: E402
from gspknn.dem.solver import resolve_device  # noqa: E402

SPEC = ParticleSpec(radius=0.02, spread=0.2, density=2500.0)


def settled_block(n: int, settings: SolverSettings, device: str, seed: int) -> tuple:
    """A settled bed of n grains in an L x L box with L = 2 H (H from a solid fraction 0.6)."""
    v_mean = 4.0 / 3.0 * math.pi * SPEC.radius**3 * (1.0 + SPEC.spread**2)
    height = (n * v_mean / (0.6 * 4.0)) ** (1.0 / 3.0)
    side = 2.0 * height
    rng = np.random.default_rng(seed)
    x, r = lattice_particles((0.0, 0.0, 0.0), (side, side, np.inf), SPEC, n, rng)
    top = float((x[:, 2] + r).max())
    prep = MICRO.replace(mu=0.1, mu_r=0.0, cohesion=0.0)
    s = DemSolver(x, r, SPEC.density, prep, open_box(side, side, top, 0.05), settings, device)
    t0 = time.perf_counter()
    settle(s, max_time=2.0, min_time=math.sqrt(2.0 * top / 9.81), rms_speed_tol=0.01)
    return s.positions(), r, side, time.perf_counter() - t0


def tiled(x: np.ndarray, r: np.ndarray, side: float, n: int) -> tuple:
    """Tile a settled block in x and y until it holds at least n grains; keep the first n
    (whole tiles first)."""
    k = math.ceil(math.sqrt(math.ceil(n / len(x))))
    xs, rs = [], []
    for i in range(k):
        for j in range(k):
            xs.append(x + np.array([i * side, j * side, 0.0]))
            rs.append(r)
    return np.concatenate(xs)[:n], np.concatenate(rs)[:n], k * side


def time_steps(s: DemSolver, steps: int, rebuild: bool) -> tuple[float, float]:
    """Wall and process-CPU seconds per substep over ``steps`` steps (after a warm-up step).
    The CPU time matters on a shared machine, where the wall clock includes other jobs."""
    s.step(1)
    wp.synchronize_device(s.device)
    t0, c0 = time.perf_counter(), time.process_time()
    for _ in range(steps):
        if rebuild:
            s.request_rebuild()
        s.step(1)
    wp.synchronize_device(s.device)
    k = steps * s.substeps
    return (time.perf_counter() - t0) / k, (time.process_time() - c0) / k


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--device", default="auto", help="Warp device: auto, cpu, cuda:0, ...")
    p.add_argument("--sizes", type=int, nargs="+", default=[5000, 50000])
    p.add_argument("--base", type=int, default=5000, help="grains in the settled block")
    p.add_argument("--steps", type=int, default=None, help="timed steps (default by size)")
    p.add_argument("--substeps", type=int, default=10)
    p.add_argument("--neighbour-list", default="auto", choices=["auto", "full", "half"])
    p.add_argument("--seed", type=int, default=0)
    p.add_argument(
        "--settle", type=float, default=0.05, help="s simulated before timing (tile seams)"
    )
    args = p.parse_args(argv)

    wp.config.quiet = True
    wp.init()
    device = resolve_device(args.device)
    settings = SolverSettings(substeps=args.substeps, neighbour_list=args.neighbour_list)
    dev = wp.get_device(device)
    print(f"device: {device} ({dev.name}); warp {wp.__version__}; substeps {args.substeps}")
    x0, r0, side0, t_settle = settled_block(args.base, settings, device, args.seed)
    print(f"settled block: {len(x0)} grains, side {side0:.3f} m, {t_settle:.1f} s wall")
    print(
        "n_particles  list  graph  dt_s      nbrs/p  bytes/p  static_ps/s  rebuild_ps/s"
        "  static_ps/cpu_s  rebuild_ps/cpu_s  rebuilds/step"
    )
    for n in args.sizes:
        x, r, side = tiled(x0, r0, side0, n)
        top = float((x[:, 2] + r).max())
        s = DemSolver(
            x, r, SPEC.density, MICRO, open_box(side, side, top + 0.05, 0.05), settings, device
        )
        s.advance(args.settle)  # let the tile seams and the cohesion settle in
        steps = args.steps or max(5, min(200, int(2e8 / (n * args.substeps))))
        if not dev.is_cuda:
            steps = args.steps or max(3, min(100, int(2e7 / (n * args.substeps))))
        rb0, st0 = s.n_rebuilds, s.n_steps
        t_static, c_static = time_steps(s, steps, rebuild=False)
        per_step = (s.n_rebuilds - rb0) / (s.n_steps - st0)
        t_rebuild, c_rebuild = time_steps(s, steps, rebuild=True)
        nbrs = float(s.contact_counts().mean())
        mode = "half" if s.half else "full"
        graph = "yes" if s.graphs is not None else "no"
        print(
            f"{s.n:11d}  {mode:4s}  {graph:5s}  {s.dt:.2e}  {nbrs:6.2f}"
            f"  {s.bytes_per_particle():7.0f}  {s.n / t_static:11.3e}  {s.n / t_rebuild:12.3e}"
            f"  {s.n / c_static:15.3e}  {s.n / c_rebuild:16.3e}  {per_step:13.3f}",
            flush=True,
        )
        del s
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""Seconds per co-simulation on the DEM terrain (gspknn.cosim.dem_terrain): the HMMWV on four
moving particle patches, at the default fidelity or with ``--dem`` overrides (JSON).

A full v_max run needs tens of simulated seconds (t_min 3 s, a 2 s steady window, the launch);
this benchmark runs ``--t-max`` simulated seconds of the launch and prints the build (bed
generation and settling) and stepping times separately, wall seconds per simulated second, the
DEM particle-steps per second, and the projections to a 20 s run from rest (the median time
to a steady state on Bekker-Wong soil is about 15-20 s) and to a 4 s warm-started run (the
default: the vehicle continues its Bekker-Wong steady state, ``DemTerrainSettings.warm_start``).

    python benchmarks/bench_cosim_dem.py --device cuda:0 --t-max 2
    python benchmarks/bench_cosim_dem.py --device cpu --t-max 0.5

``--threads N`` runs N such co-simulations at once, each in a thread of this process with its
own DEM solver on its own CUDA stream (``gspknn.dem.solver``: separate processes only take
turns on a card), and prints each run's figures and the card's throughput in simulated
seconds per wall second over the span in which all of them were stepping (on an H100, 0.91 of
the run alone's with four threads, 0.65 with eight: no gain). (On CPU the threads' DEM steps
take turns: Warp's CPU kernels are not safe side by side in one process.)

``--profile N`` runs the co-simulation under cProfile and prints its N most expensive functions
by own time: on CUDA the kernels run asynchronously, so the host's share of an exchange step
(vehicle, coupling glue, launches) shows apart from the waits for the device (in the
read-backs, ``numpy``).
"""

from __future__ import annotations

import argparse
import cProfile
import json
import os
import pstats
import sys
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from reference_micro import MICRO_BONDED as MICRO  # noqa: E402

from gspknn.cosim.dem_terrain import DemTerrain, DemTerrainSettings  # noqa: E402
from gspknn.cosim.run import CosimSettings, simulate  # noqa: E402
from gspknn.cosim.terrains import WheelGeometry  # noqa: E402
from gspknn.vehicle import HMMWVParams  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--device", default="auto")
    p.add_argument("--t-max", type=float, default=1.0, help="simulated seconds")
    p.add_argument("--slope", type=float, default=0.0)
    p.add_argument("--dem", type=json.loads, default={}, help="DemTerrainSettings overrides")
    p.add_argument("--profile", type=int, default=0, help="print the N top functions (cProfile)")
    p.add_argument("--threads", type=int, default=1, help="co-simulations at once (threads)")
    args = p.parse_args(argv)
    if args.threads > 1:
        return _concurrent(args)

    veh, st, terr = _setup(args)
    prof = cProfile.Profile() if args.profile else None
    t0 = time.perf_counter()
    if prof is not None:
        prof.enable()
    rec = simulate(args.slope, terr, veh, st, terrain_kind="dem")
    wall = time.perf_counter() - t0
    if prof is not None:
        prof.disable()
        pstats.Stats(prof).sort_stats("tottime").print_stats(args.profile)
    build = terr.stats.settle_wall_s
    stepping = wall - build
    s = terr.stats
    per_sim_s = stepping / rec.sim_time
    print(
        f"device {terr.solver.device}; particles {s.particles}; dt_dem {s.dt_dem:.3e} s;"
        f" exchange dt {st.dt:.2e} s; DEM steps {s.dem_steps}; rebuilds {s.rebuilds};"
        f" shifts {s.shifts} (re-seeded {s.reseeded}, escaped {s.escaped})"
    )
    print(
        f"status {rec.status}: {rec.reason}; v at t_max {3.6 * rec.v_final:.1f} km/h;"
        f" sinkage {1e3 * rec.sinkage:.1f} mm; slip {rec.mean_slip:.3f}"
    )
    print(
        f"build {build:.1f} s; stepping {stepping:.1f} s for {rec.sim_time:.2f} simulated s"
        f" = {per_sim_s:.1f} wall s per simulated s;"
        f" {s.particles * s.dem_steps / stepping:.3e} particle-steps/s"
    )
    print(_waits(terr, stepping))
    print(
        f"projected co-simulation: {build + 20.0 * per_sim_s:.0f} s from rest (20 simulated s),"
        f" {build + 4.0 * per_sim_s:.0f} s continuing a Bekker-Wong steady state (4 s)"
    )
    return 0


def _waits(terr: DemTerrain, stepping: float) -> str:
    """What the stepping's host spent waiting (``DemSolver.waits`` less the build's): for the
    solver's stream is the device's work (CUDA; none on CPU, where the kernels run in the
    calling thread), for the lock other threads' calls (or on CPU their kernels)."""
    w, b = terr.solver.waits, terr.stats.extra.get("build_waits", {})
    stream, lock = w["stream"] - b.get("stream", 0.0), w["lock"] - b.get("lock", 0.0)
    return (
        f"host waits while stepping: for the stream {stream:.1f} s ({100 * stream / stepping:.0f} %"
        f" of it), for the lock {lock:.1f} s ({100 * lock / stepping:.0f} %)"
    )


def _setup(args: argparse.Namespace) -> tuple[HMMWVParams, CosimSettings, DemTerrain]:
    """The vehicle, the protocol's settings (the launch to ``--t-max``) and a fresh terrain."""
    veh = HMMWVParams()
    dem = DemTerrainSettings.from_dict({**args.dem, "device": args.device})
    st = CosimSettings(dt=dem.exchange_dt, t_max=args.t_max, t_min=args.t_max + 1.0)
    geometry = WheelGeometry(veh.tire_radius, veh.tire_width)
    return veh, st, DemTerrain(geometry, MICRO, args.slope, dem, dt=st.dt)


def _concurrent(args: argparse.Namespace) -> int:
    """``--threads N``: N co-simulations at once, one thread each (module docstring)."""
    from concurrent.futures import ThreadPoolExecutor

    def run(k: int) -> dict:
        veh, st, terr = _setup(args)
        t0 = time.perf_counter()
        rec = simulate(args.slope, terr, veh, st, terrain_kind="dem")
        end = time.perf_counter()
        start = t0 + terr.stats.settle_wall_s
        return {"rec": rec, "stats": terr.stats, "start": start, "end": end,
                "waits": _waits(terr, end - start)}  # fmt: skip

    t0 = time.perf_counter()
    with ThreadPoolExecutor(args.threads) as pool:  # a run's error is raised once all ended
        out = list(pool.map(run, range(args.threads)))
    print(f"{args.threads} co-simulations at once, one thread and CUDA stream each")
    for k, o in enumerate(out):
        rec, s = o["rec"], o["stats"]
        stepping = o["end"] - o["start"]
        print(
            f"  run {k}: {s.particles} particles, build {s.settle_wall_s:.1f} s, stepping"
            f" {stepping:.1f} s for {rec.sim_time:.2f} simulated s ="
            f" {stepping / rec.sim_time:.1f} wall s per simulated s; {rec.status};"
            f" v at t_max {3.6 * rec.v_final:.2f} km/h, slip {rec.mean_slip:.3f}"
        )
        print(f"    {o['waits']}")
    span = min(o["end"] for o in out) - max(o["start"] for o in out)
    if span > 0:
        # simulated time each run covered while all were stepping, from its own mean rate
        sim = sum(o["rec"].sim_time * span / (o["end"] - o["start"]) for o in out)
        print(
            f"all {args.threads} stepping for {span:.1f} s: {sim / span:.3f} simulated s per"
            f" wall s together; wall {time.perf_counter() - t0:.1f} s in all"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

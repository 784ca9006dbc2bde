"""Seconds per angle of repose test (a settled column of grains released onto a rough floor,
``gspknn.dem.repose``) on one Warp device, and each set's angle of repose.

    python benchmarks/bench_repose.py --device cpu
    python benchmarks/bench_repose.py --micro '{"mu": 0.15, "mu_r": 0.3}' --soil 8.1:36.3
    python benchmarks/bench_repose.py --model results/calibration/svm.joblib --soil 6.8:33.9

Without ``--micro`` or ``--model`` it runs four cohesionless sets of the default stiffness and
damping that bracket the physics (frictionless spheres, which should spread flat; sliding
friction 0.5 without and with rolling resistance 0.1 and 0.3, which should stand steeper in
that order). ``--micro`` runs one set (JSON over the sets' base: kn 5e6, ks 2.5e6, bn 150,
bs 50, mu 0.5, mu_r 0.1, cohesion 0); ``--model`` takes it from a calibration at ``--soil``
(c kPa : phi deg), and ``--soil`` alone labels the set with the friction angle its shear test
gave, printed beside the angle of repose.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import warp as wp  # noqa: E402

from gspknn.dem import MicroParams  # noqa: E402
from gspknn.dem.repose import ReposeRig, ReposeSettings  # noqa: E402
from gspknn.dem.solver import resolve_device  # noqa: E402

BASE = MicroParams(kn=5.0e6, ks=2.5e6, bn=150.0, bs=50.0, mu=0.5, mu_r=0.1, cohesion=0.0)
BRACKET = {
    "frictionless": {"mu": 0.0, "mu_r": 0.0},
    "mu 0.5": {"mu": 0.5, "mu_r": 0.0},
    "mu 0.5, mu_r 0.1": {"mu": 0.5, "mu_r": 0.1},
    "mu 0.5, mu_r 0.3": {"mu": 0.5, "mu_r": 0.3},
}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--device", default="auto")
    p.add_argument("--preset", default="default", choices=["default", "quick"])
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--lift-speed", type=float, default=None, help="m/s")
    p.add_argument("--micro", type=json.loads, default=None, help="MicroParams overrides (JSON)")
    p.add_argument("--model", type=Path, default=None, help="calibration (joblib) for --soil")
    p.add_argument("--soil", default=None, help="C:PHI, kPa:deg: the set's sheared soil")
    args = p.parse_args(argv)
    if args.model is not None and args.soil is None:
        p.error("--model needs --soil")
    if args.model is not None and args.micro is not None:
        p.error("--model and --micro are exclusive")
    soil = None
    if args.soil is not None:
        try:
            soil = tuple(float(v) for v in args.soil.split(":"))
            c_kpa, phi_deg = soil
        except ValueError:
            p.error(f"--soil: give c_kpa:phi_deg, got {args.soil!r}")
    if args.model is not None:
        from gspknn.calibration import load_calibration, predict_micro

        micro = MicroParams.from_array(predict_micro(load_calibration(args.model), *soil)[0])
        sets = {f"calibration at {args.soil}": micro}
    elif args.micro is not None:
        try:
            sets = {"--micro": BASE.replace(**args.micro)}
        except (TypeError, ValueError) as exc:
            p.error(f"--micro: {exc}")
    else:
        sets = {name: BASE.replace(**ch) for name, ch in BRACKET.items()}
    wp.config.quiet = True
    wp.init()
    device = resolve_device(args.device)
    s = ReposeSettings.quick() if args.preset == "quick" else ReposeSettings()
    if args.lift_speed is not None:
        s = dataclasses.replace(s, lift_speed=args.lift_speed)
    print(
        f"device {device} ({wp.get_device(device).name}); preset {args.preset}: "
        f"{s.n_particles} grains of r = {s.radius} m in a {s.column} m column on a {s.floor} m "
        f"floor, lifted at {s.lift_speed} m/s; seed {args.seed}"
    )
    if soil is not None:
        print(f"the set's shear test: c {soil[0]:g} kPa, phi {soil[1]:g} deg")
    print(
        "set                         mu   mu_r  coh_kPa |   status  angle_deg   r2  heap_m"
        "  column_m  at_rest  sim_s   steps  wall_s  particle_steps_s"
    )
    rig = None  # one column for the sets of one stiffness and damping
    for name, micro in sets.items():
        t0 = time.perf_counter()
        elastic = (micro.kn, micro.ks, micro.bn, micro.bs)
        if rig is None or (rig.micro.kn, rig.micro.ks, rig.micro.bn, rig.micro.bs) != elastic:
            rig = ReposeRig(micro, s, seed=args.seed, device=device)
            print(
                f"  column: {rig.settle_time:.2f} simulated s, {rig.settle_wall_time:.1f} wall s",
                flush=True,
            )
        res = rig.release(micro)
        wall = time.perf_counter() - t0
        rate = res.n_particles * res.steps * s.solver.substeps / res.wall_time_s
        h = res.heap
        print(
            f"{name:26} {micro.mu:4.2f} {micro.mu_r:6.3f} {micro.cohesion / 1e3:8.1f} |"
            f" {res.status:>8} {h.angle_deg:10.1f} {h.r2:4.2f} {h.height_m:7.3f}"
            f" {res.column_height_m:9.3f}"
            f"  {str(res.at_rest):>7} {res.sim_time_s:6.2f} {res.steps:7d} {wall:7.1f}"
            f"  {rate:.2e}",
            flush=True,
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

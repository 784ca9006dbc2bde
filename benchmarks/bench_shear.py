"""Seconds per direct-shear campaign (settle, then consolidate and shear at 25/50/100 kPa) on
one Warp device, with the fitted (c, phi), for the default and quick presets and for larger
boxes (``--scale k`` multiplies the box's length and width by k, the grain count by k^2).

    python benchmarks/bench_shear.py --device cuda:0 --preset default --scale 1 2 4
    python benchmarks/bench_shear.py --micro '{"cohesion": 5e4}' --inertial-number 2e-3 0.1 0.3

``--inertial-number`` repeats the campaign at each shear rate (I = gamma_dot d / sqrt(sigma /
rho_s), the default since 2026-12-15 is 4e-3), ``--pressures`` sets the normal stresses (kPa) and
``--micro`` overrides the micro-parameters: a study of the strength at a wheel's rate and
confinement rather than the calibration's.

``--dt-fraction`` repeats it at each DEM time step, as a fraction of the critical step
(``gspknn.dem.solver``; the default 0.5): a time-step convergence check of the strength. With
``--prep-dt-fraction F`` the sample is settled at F and consolidated and sheared at each
``--dt-fraction`` (``ShearSettings.shear_dt_fraction``), which separates the deposited
packing's part from the shear phase's. The table's solid fraction is the sample's after
consolidation at the largest pressure.

``c_ult`` and ``phi_ult`` fit the ultimate strength, the mean over the last fifth of the
travel (``ShearSettings.ultimate_fraction``); ``--shear-strain`` sets the travel as a fraction
of the box length (0.1 by default, records as dense as the preset's).

``--radius`` shears finer (or coarser) grains in the same box (the grain count scaled by the
cube of the size ratio, as ``config/hifi.yaml`` does); with ``--similar`` the micro-parameters
are scaled with the size (``gspknn.dem.scale_to_radius``), a test of whether a calibration
carries over to another grain size:

    python benchmarks/bench_shear.py --device cpu --radius 0.015 --similar

``--model svm.joblib --soil C:PHI`` takes the micro-parameters the calibration gives for the
soil (c kPa, phi deg) instead of the fixed set (``--micro`` still overrides): with ``--radius
--similar``, the check of ``gspknn.calibration.similar_calibration`` at that soil.
"""

from __future__ import annotations

import argparse
import dataclasses
import itertools
import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import warp as wp  # noqa: E402
from reference_micro import MICRO, calibrated_micro, soil_c_phi  # noqa: E402

from gspknn.dem import scale_to_radius  # noqa: E402
from gspknn.dem.shear import ShearSettings, shear_campaign  # noqa: E402
from gspknn.dem.solver import resolve_device  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--device", default="auto")
    p.add_argument("--preset", default="default", choices=["default", "quick"])
    p.add_argument("--scale", type=float, nargs="+", default=[1.0])
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--inertial-number", type=float, nargs="+", default=None)
    p.add_argument(
        "--dt-fraction", type=float, nargs="+", default=None, help="DEM steps / critical step"
    )
    p.add_argument(
        "--prep-dt-fraction",
        type=float,
        default=None,
        help="settle at this step, consolidate and shear at --dt-fraction's",
    )
    p.add_argument("--pressures", type=float, nargs="+", default=[25.0, 50.0, 100.0], help="kPa")
    p.add_argument(
        "--shear-strain", type=float, default=None, help="travel / box length (default 0.1)"
    )
    p.add_argument("--micro", type=json.loads, default={}, help="MicroParams overrides (JSON)")
    p.add_argument("--radius", type=float, default=None, help="m, grain radius (same box)")
    p.add_argument("--similar", action="store_true", help="scale the micro-parameters too")
    p.add_argument("--model", type=Path, default=None, help="calibration (joblib) for --soil")
    p.add_argument(
        "--soil",
        type=soil_c_phi,
        default=None,
        help="C:PHI, kPa:deg, the soil --model is asked for",
    )
    args = p.parse_args(argv)
    micro = MICRO
    if (args.model is None) != (args.soil is None):
        p.error("--model and --soil go together")
    if args.model is not None:
        micro = calibrated_micro(args.model, *args.soil)
    micro = micro.replace(**args.micro)
    wp.config.quiet = True
    wp.init()
    device = resolve_device(args.device)
    base = ShearSettings.quick() if args.preset == "quick" else ShearSettings()
    if args.shear_strain is not None:  # records as dense along the travel as the preset's
        n = round(base.n_records * args.shear_strain / base.shear_strain)
        base = dataclasses.replace(base, shear_strain=args.shear_strain, n_records=n)
    if args.radius is not None:
        ratio = args.radius / base.radius
        if args.similar:
            micro = scale_to_radius(micro, base.radius, args.radius)
        base = dataclasses.replace(
            base, radius=args.radius, n_particles=round(base.n_particles / ratio**3)
        )
    print(f"device {device} ({wp.get_device(device).name}); preset {args.preset}; micro {micro}")
    print(f"pressures {args.pressures} kPa")
    print(
        "scale  inertial_no  dt_frac  n_particles  c_kpa   phi_deg  r2      c_ult   phi_ult"
        "  wall_s  dt_s      solid_fraction  per_pressure_s"
    )
    rates = args.inertial_number or [base.inertial_number]
    fractions = args.dt_fraction or [base.solver.dt_fraction]
    pressures = [1e3 * v for v in args.pressures]
    for k, inertial, frac in itertools.product(args.scale, rates, fractions):
        s = dataclasses.replace(
            base,
            length=base.length * k,
            width=base.width * k,
            n_particles=round(base.n_particles * k * k),
            inertial_number=inertial,
            solver=dataclasses.replace(base.solver, dt_fraction=frac),
        )
        if args.prep_dt_fraction is not None:  # deposit at one step, shear at the other
            prep = dataclasses.replace(s.solver, dt_fraction=args.prep_dt_fraction)
            s = dataclasses.replace(s, solver=prep, shear_dt_fraction=frac)
        t0 = time.perf_counter()
        res = shear_campaign(micro, s, pressures, seed=args.seed, device=device)
        wall = time.perf_counter() - t0
        c, phi, r2, results = res
        c_u, phi_u, _ = res.ultimate()
        per = [r.wall_time_s for r in results]
        print(
            f"{k:5.2f}  {inertial:11.3g}  {frac:7.3g}  {results[0].n_particles:11d}"
            f"  {c:6.2f}  {phi:7.2f}  {r2:.4f}  {c_u:6.2f}  {phi_u:7.2f}  {wall:6.1f}"
            f"  {results[0].dt_s:.2e}  {results[-1].packing_fraction:14.4f}"
            f"  {' '.join(f'{t:.1f}' for t in per)}",
            flush=True,
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""Seconds per plate sinkage campaign (settle a bed, drive square plates into it) on one Warp
device, the pressure-sinkage curve's summary and Bekker's fit; with ``--soil`` the pressure that
the ``bekker`` terrain's law (Reece's, ``BekkerSoil.from_c_phi``) gives over the same sinkage.

    python benchmarks/bench_plate.py --device cpu
    python benchmarks/bench_plate.py --micro '{"mu": 0.15, "mu_r": 0.3}' --soil 8.1:36.3
    python benchmarks/bench_plate.py --model results/calibration/svm.joblib --soil 6.8:33.9

``--micro`` overrides the micro-parameters (the default set: kn 5e6, ks 2.5e6, bn 150, bs 50,
mu 0.5, mu_r 0.1, cohesion 2e4 Pa); ``--model`` takes them from a calibration at ``--soil``
(c kPa : phi deg) first. ``--widths`` sets the plates (m), ``--seed`` the packing, ``--curves``
writes every record (CSV). The table gives, per plate, the mean pressure over the deeper half of
the travel (``z_max / 2`` to ``z_max``) and, with ``--soil``, Reece's over the same records and
their ratio DEM / Reece (below 1: the DEM bed is softer than the law the Bekker-Wong vehicle
drives on), and Vesic's ultimate bearing pressure of a square footing at the soil's (c, phi),
the bed's unit weight and the records' mean depth (``gspknn.dem.plate.bearing_capacity``), and
DEM / Vesic.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402
import warp as wp  # noqa: E402
from reference_micro import MICRO, calibrated_micro, soil_c_phi  # noqa: E402

from gspknn.dem.plate import (  # noqa: E402
    PlateSettings,
    bearing_capacity,
    plate_sinkage_campaign,
)
from gspknn.dem.solver import resolve_device  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--device", default="auto")
    p.add_argument("--preset", default="default", choices=["default", "quick"])
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--widths", type=float, nargs="+", default=None, help="m, square plates")
    p.add_argument("--speed", type=float, default=None, help="m/s")
    p.add_argument("--micro", type=json.loads, default={}, help="MicroParams overrides (JSON)")
    p.add_argument("--model", type=Path, default=None, help="calibration (joblib) for --soil")
    p.add_argument(
        "--soil", type=soil_c_phi, default=None, help="C:PHI, kPa:deg: Reece's law to compare with"
    )
    p.add_argument("--curves", type=Path, default=None, help="CSV of every record")
    args = p.parse_args(argv)
    if args.model is not None and args.soil is None:
        p.error("--model needs --soil")
    micro, soil = MICRO, None
    if args.soil is not None:
        from gspknn.cosim.terrains import BekkerSoil

        c, phi = args.soil
        soil = BekkerSoil.from_c_phi(c, phi)
        if args.model is not None:
            micro = calibrated_micro(args.model, c, phi)
    micro = micro.replace(**args.micro)
    wp.config.quiet = True
    wp.init()
    device = resolve_device(args.device)
    s = PlateSettings.quick() if args.preset == "quick" else PlateSettings()
    changes: dict = {}
    if args.widths:
        changes["plate_widths"] = tuple(args.widths)
    if args.speed is not None:
        changes["speed"] = args.speed
    s = dataclasses.replace(s, **changes)
    print(f"device {device} ({wp.get_device(device).name}); preset {args.preset}; micro {micro}")
    if soil is not None:
        print(
            f"Reece's law of the bekker terrain: n {soil.n}, k'c {soil.reece_kc:.1f}, "
            f"k'phi {soil.reece_kphi:.1f}, c {soil.cohesion / 1e3:.2f} kPa"
        )
    t0 = time.perf_counter()
    camp = plate_sinkage_campaign(micro, s, seed=args.seed, device=device)
    wall = time.perf_counter() - t0
    print(
        f"bed: {camp.results[0].n_particles} grains, settled in {camp.settle_time_s:.2f} "
        f"simulated s, {camp.settle_wall_time_s:.1f} wall s; speed {s.speed} m/s, "
        f"z_max {s.max_sinkage} m"
    )
    print(
        "width_m  p_deep_kpa  reece_kpa  ratio   vesic_kpa  ratio   p(z_max/2)  steps   wall_s"
        "  particle_steps_s"
    )
    rows = []
    for res in camp.results:
        b = res.plate_width_m
        z_max = float(res.sinkage_m[-1])
        deep = res.sinkage_m >= 0.5 * z_max
        p_dem = res.mean_pressure(0.5 * z_max, z_max)
        if soil is not None:
            p_law = float((soil.k(b) * res.sinkage_m[deep] ** soil.n).mean())
            q_ult = bearing_capacity(
                soil.cohesion,
                soil.phi_deg,
                b,
                b,
                res.unit_weight_n_m3,
                float(res.sinkage_m[deep].mean()),
            )
            law = f"{p_law / 1e3:9.1f}  {p_dem / p_law:6.3f}"
            law += f"  {q_ult / 1e3:9.1f}  {p_dem / q_ult:6.3f}"
        else:
            law = f"{'-':>9}  {'-':>6}  {'-':>9}  {'-':>6}"
        rate = res.n_particles * res.steps * s.solver.substeps / res.wall_time_s
        print(
            f"{b:7.3f}  {p_dem / 1e3:10.1f}  {law}  {res.pressure_at(0.5 * z_max) / 1e3:10.1f}"
            f"  {res.steps:6d}  {res.wall_time_s:7.1f}  {rate:.2e}"
        )
        for z, pr, fb in zip(res.sinkage_m, res.pressure_pa, res.support_force_n, strict=True):
            rows.append((b, z, pr, fb))
    fit = camp.fit
    print(
        f"Bekker fit over z >= {s.fit_from * s.max_sinkage:.3f} m: n {fit.n:.3f}, "
        f"kc {fit.kc:.4g} N/m^(n+1), kphi {fit.kphi:.4g} N/m^(n+2), R^2 {fit.r2:.3f}"
    )
    print(f"campaign wall {wall:.1f} s")
    if args.curves is not None:
        tmp = args.curves.with_suffix(args.curves.suffix + ".tmp")
        np.savetxt(
            tmp,
            np.asarray(rows),
            delimiter=",",
            header="plate_width_m,sinkage_m,pressure_pa,support_force_n",
            comments="",
        )
        tmp.replace(args.curves)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

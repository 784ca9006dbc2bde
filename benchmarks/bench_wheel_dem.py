"""Single-wheel test on the DEM terrain against the Wong-Reece model of the same (c, phi): the
HMMWV wheel under a constant load, towed at a constant speed with a prescribed slip, free to
sink; prints the sinkage, the drawbar-pull coefficient DP/W, the driving torque and its split
into gross traction T / (R W) and motion resistance T / (R W) - DP/W over the second half of
the run, beside Wong-Reece's at the sinkage where it carries the same load, and the wall time.
``K_eq`` is the Janosi-Hanamoto shear modulus with which Wong-Reece would give the DEM wheel's
driving torque at that slip (the soil's own is 6 mm): how fast the grains mobilise their
strength under the wheel, in Wong-Reece's terms.

    python benchmarks/bench_wheel_dem.py --slips 0 0.2 0.5
    python benchmarks/bench_wheel_dem.py --slips 0.2 --speed 2 5 10
    python benchmarks/bench_wheel_dem.py --slips 0.2 --dem '{"lugs": 20, "lug_height": 0.03}'
    python benchmarks/bench_wheel_dem.py --device cuda:0 --dem '{"radius": 0.015}'
    python benchmarks/bench_wheel_dem.py --slips 0.2 --speed 10 --gravity 39.24 \
        --dem '{"density": 625}'      # inertia / 4 at the same weight stresses

``--micro`` takes one set of overrides or a list of them (one set after the other), and
``--soil shear`` shears each set in the default box first (seed 1) and compares against the
(c, phi) of its fit:

    python benchmarks/bench_wheel_dem.py --slips 0.2 --soil shear \
        --micro '[{"mu": 0.05, "mu_r": 0.5, "cohesion": 2e4}, {"mu": 0.25, "mu_r": 0.05}]'

The last form of the first block is a similarity experiment: grains 4 x lighter under 4 x the
gravity keep every stress of self-weight and of the wheel load, the contact laws' forces at a
given velocity and the Coulomb limits, and divide the grains' inertial stresses (rho v^2) by
4, as at half the speed. If the resistance then falls to its value at half the speed, it is
inertial; if it stays, it comes from the rate terms (the dashpots) or the kinematics.

The soil is the default shear table's (c = 12.3 kPa, phi = 44.3 deg for these micro-parameters,
r = 0.02 m grains); other grain sizes keep the micro-parameters (trends only), or with
``--similar`` get them scaled with the size (``gspknn.dem.scale_to_radius``: the same
quasi-static soil in finer grains, at a lower inertial number), a test of the default's
coarse grains:

    python benchmarks/bench_wheel_dem.py --slips 0.2 --similar \
        --dem '{"radius": 0.015, "lugs": 20, "lug_height": 0.03}'
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402
from reference_micro import MICRO_BONDED as MICRO  # noqa: E402
from reference_micro import soil_c_phi  # noqa: E402

from gspknn.cosim import dem_terrain  # noqa: E402
from gspknn.cosim.dem_terrain import DemTerrain, DemTerrainSettings  # noqa: E402
from gspknn.cosim.terrains import (  # noqa: E402
    BekkerSoil,
    WheelGeometry,
    WheelKinematics,
    equivalent_shear_modulus,
    wong_reece_at_load,
)
from gspknn.dem import MicroParams, scale_to_radius, shear_campaign  # noqa: E402
from gspknn.vehicle import HMMWVParams  # noqa: E402

MICRO_RADIUS = 0.02  # m, the grains these micro-parameters were sheared with
C_KPA, PHI_DEG = 12.3, 44.3


def _rot_y(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]]])


def run(
    slip: float, speed: float, load: float, mass: float, distance: float, dem: dict,
    micro: MicroParams = MICRO, soil_c_phi: tuple[float, float] = (C_KPA, PHI_DEG),
) -> dict:  # fmt: skip
    """One towed-wheel run: settle under the load for 0.15 s, then tow ``distance`` metres."""
    veh = HMMWVParams()
    geom = WheelGeometry(veh.tire_radius, veh.tire_width)
    st = DemTerrainSettings.from_dict({"symmetric": False, **dem})
    terr = DemTerrain(geom, micro, 0.0, st, dt=st.exchange_dt, n_wheels=1, seed=3)
    dt = st.exchange_dt
    spin = speed / ((1.0 - slip) * geom.radius)
    t0 = time.perf_counter()  # the bed's settling included, as before the set-down below
    # set down touching the highest grain under the tyre (a wheel cutting into a grain would
    # throw it out of the bed at the first step)
    x, z, vz, ang = 0.0, terr.rest_height(load), 0.0, 0.0
    n_settle = round(0.15 / dt)
    rows = []
    for k in range(n_settle + round(distance / speed / dt)):
        moving = k >= n_settle
        vx, om = (speed, spin) if moving else (0.0, 0.0)
        kin = WheelKinematics(
            np.array([[x, 0.0, z]]), _rot_y(ang), np.array([[vx, 0.0, vz]]),
            np.array([[0.0, om, 0.0]]),
        )  # fmt: skip
        w = terr.contact(kin)
        terr.step(dt)
        vz += dt * (w.force[0, 2] - load) / mass
        if not moving:  # damped settling
            vz *= 0.97 ** (dt / 3e-3)
        z, x, ang = z + dt * vz, x + dt * vx, ang + dt * om
        if moving:
            rows.append((geom.radius - z, w.force[0, 0], w.force[0, 2], w.torque[0, 1]))
    wall = time.perf_counter() - t0
    late = np.array(rows[len(rows) // 2 :])
    soil = BekkerSoil.from_c_phi(*soil_c_phi)
    z_wr, wr = wong_reece_at_load(load, slip, geom.radius, geom.width, soil)
    torque = -late[:, 3].mean()
    s = terr.stats
    return {
        "slip": slip,
        "sinkage_mm": 1e3 * late[:, 0].mean(),
        "dp_w": late[:, 1].mean() / load,
        "fz_w": late[:, 2].mean() / load,
        "torque": torque,
        "k_eq_mm": 1e3
        * equivalent_shear_modulus(torque, load, slip, geom.radius, geom.width, soil),
        "wr_sinkage_mm": 1e3 * z_wr,
        "wr_dp_w": wr["DP"][0] / load,
        "wr_torque": wr["T"][0],
        "grains": s.particles,
        "wall_s": wall,
        "psteps": s.particles * s.dem_steps / max(wall - s.settle_wall_s, 1e-9),
        "device": terr.solver.device,
    }


def _soil_or_shear(spec: str) -> tuple[float, float] | None:
    """``--soil``: ``C:PHI`` (kPa:deg), or ``shear`` (None: each set's own shear test)."""
    return None if spec == "shear" else soil_c_phi(spec)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--slips", type=float, nargs="+", default=[0.0, 0.2, 0.5])
    p.add_argument("--speed", type=float, nargs="+", default=[2.0], help="m/s, one run each")
    p.add_argument("--load", type=float, default=6000.0, help="N on the wheel")
    p.add_argument("--mass", type=float, default=80.0, help="kg, the wheel's vertical inertia")
    p.add_argument("--distance", type=float, default=1.2, help="m towed")
    p.add_argument("--device", default="cpu")
    p.add_argument("--dem", type=json.loads, default={}, help="DemTerrainSettings overrides")
    p.add_argument(
        "--micro", type=json.loads, default={},
        help="MicroParams overrides (JSON object), or a list of them: one set after the other",
    )  # fmt: skip
    p.add_argument("--gravity", type=float, default=9.81, help="m/s^2 on the grains")
    p.add_argument("--similar", action="store_true", help="scale the micro-parameters with r")
    p.add_argument(
        "--soil", type=_soil_or_shear, default=(C_KPA, PHI_DEG),
        help="C:PHI, kPa:deg, the soil of these micro-parameters (from their shear test) that "
        "Wong-Reece and K_eq use; 'shear': shear each set first (default box, seed 1, "
        "gspknn.dem.shear_campaign) and use its fit",
    )  # fmt: skip
    args = p.parse_args(argv)
    sets = args.micro if isinstance(args.micro, list) else [args.micro]
    if not all(isinstance(d, dict) for d in sets):
        p.error("--micro: expected a JSON object or a list of JSON objects")
    # the bed settles under 9.81 either way (a packing without cohesion, about the same);
    # the run's gravity is the module's constant, set here for this process only
    dem_terrain._G = args.gravity
    dem = {**args.dem, "device": args.device}
    grain_radius = DemTerrainSettings.from_dict(args.dem).radius
    for overrides in sets:
        micro = MICRO.replace(**overrides)
        if args.similar:
            micro = scale_to_radius(micro, MICRO_RADIUS, grain_radius)
        soil = args.soil
        if soil is None:
            t0 = time.perf_counter()
            res = shear_campaign(micro, seed=1, device=args.device)
            soil = (res.c_kpa, res.phi_deg)
            pack = ", ".join(f"{r.packing_fraction:.3f}" for r in res.results)
            print(
                f"shear test: c = {res.c_kpa:.2f} kPa, phi = {res.phi_deg:.2f} deg, R^2 = "
                f"{res.r2:.3f}, packing fractions {pack}, {time.perf_counter() - t0:.1f} s"
            )
        _tow(args, micro, soil, dem)
    return 0


def _tow(
    args: argparse.Namespace, micro: MicroParams, soil: tuple[float, float], dem: dict
) -> None:
    """The runs of one micro-parameter set at every speed and slip, one line each."""
    c_kpa, phi_deg = soil
    print(f"soil c = {c_kpa} kPa, phi = {phi_deg} deg; load {args.load:.0f} N; dem {dem}")
    print(f"micro {micro}; gravity on the grains {args.gravity} m/s^2")
    print("speed slip  sinkage_mm  DP/W    torque_Nm  T/RW   MR/W | WR: sinkage_mm  DP/W", end="")
    print("    torque_Nm  T/RW   MR/W | K_eq_mm | grains  wall_s")
    radius = HMMWVParams().tire_radius
    for speed in args.speed:
        for slip in args.slips:
            r = run(slip, speed, args.load, args.mass, args.distance, dem, micro, soil)
            gross, gross_wr = (
                r["torque"] / (radius * args.load),
                r["wr_torque"] / (radius * args.load),
            )
            print(
                f"{speed:5.1f} {slip:4.2f}  {r['sinkage_mm']:10.1f}  {r['dp_w']:+.3f}"
                f"  {r['torque']:9.0f}  {gross:+.2f}  {gross - r['dp_w']:+.2f} |"
                f"     {r['wr_sinkage_mm']:10.1f}  {r['wr_dp_w']:+.3f}  {r['wr_torque']:9.0f}"
                f"  {gross_wr:+.2f}  {gross_wr - r['wr_dp_w']:+.2f} |"
                f" {r['k_eq_mm']:7.1f} |"
                f" {r['grains']:6d}  {r['wall_s']:6.1f}  ({r['psteps']:.2e} particle-steps/s,"
                f" {r['device']})",
                flush=True,
            )


if __name__ == "__main__":
    raise SystemExit(main())

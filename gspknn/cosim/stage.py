"""Co-simulation stage: one terrain's run record, a design's dataset, a trajectory plot.

The workflow's side of eq. 1, v = J(H, x_soil, theta): it turns the validated ``cosim`` config
section into the vehicle and protocol settings of :func:`gspknn.cosim.run.simulate_vmax`, keeps a
simulation that fails as a record with its status and reason (never as a number), and joins
a design's manifest with the records of its terrains.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

from gspknn.config import ConfigError

if TYPE_CHECKING:  # pandas is imported where it is used: a co-simulation job never needs it
    import pandas as pd

MS_TO_KMH = 3.6
USABLE = ("ok", "immobilised")  # statuses whose speed is a real outcome (0 when immobilised)


def cosimulate(
    c_kpa: float,
    phi_deg: float,
    slope_deg: float,
    params: dict[str, Any],
    trajectory: bool = False,
    calibration: Any = None,
    progress: Any = None,
    micro: Any = None,
) -> tuple[dict[str, Any], pd.DataFrame | None]:
    """Run one co-simulation; returns the flat run record and, if asked, the trajectory.

    The record carries ``v_kmh`` (the maximum attainable speed in km/h, 0 for an immobilised
    vehicle, NaN for a run that failed or timed out) beside the simulator's own fields. The
    ``dem`` terrain needs ``calibration`` (the SVM of section III-B): its micro-parameters for
    the terrain's (c, phi) are recorded with the run. A fixed set of micro-parameters
    (``micro``, a ``gspknn.dem.MicroParams``) replaces the calibration's pick, as benchmarks
    do; the terrain's c and phi then only label the run.
    """
    from gspknn.cosim.run import CosimSettings, simulate_vmax
    from gspknn.vehicle.hmmwv import HMMWVParams

    for name, value in (("c", c_kpa), ("phi", phi_deg), ("slope", slope_deg)):
        if not math.isfinite(value):
            raise ConfigError(f"--{name}: must be a finite number, got {value}")
    if c_kpa < 0 or not 0 <= phi_deg < 90 or not 0 <= slope_deg < 90:
        raise ConfigError(
            f"terrain out of range: need c >= 0 kPa, 0 <= phi < 90 deg, 0 <= slope < 90 deg; "
            f"got c={c_kpa}, phi={phi_deg}, slope={slope_deg}"
        )
    try:
        settings = CosimSettings.from_dict({**params.get("settings", {}), "trajectory": trajectory})
        vehicle = HMMWVParams.from_dict(params.get("vehicle", {}))
        if params["terrain"] == "dem":
            from gspknn.cosim.dem_terrain import DemTerrainSettings

            DemTerrainSettings.from_dict(params.get("dem", {}))
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"cosim: {exc}") from exc
    micro_fields: dict[str, float] = {}
    if params["terrain"] == "dem":
        from gspknn.calibration.svm import predict_micro
        from gspknn.dem import MicroParams
        from gspknn.dem.params import MICRO_NAMES

        if calibration is None and micro is None:
            raise ConfigError("cosim.terrain dem: the calibration model (--model) is required")
        if calibration is not None and micro is not None:
            raise ConfigError(
                "cosim.terrain dem: give the calibration or fixed micro-parameters, not both"
            )
        if micro is None:
            values = predict_micro(calibration, c_kpa, phi_deg)[0].tolist()
            try:
                micro = MicroParams.from_dict(dict(zip(MICRO_NAMES, values, strict=True)))
            except ValueError as exc:
                raise ConfigError(f"calibration model: predicted micro-parameters: {exc}") from exc
        micro_fields = {f"micro_{k}": float(getattr(micro, k)) for k in MICRO_NAMES}
    elif micro is not None:
        raise ConfigError(f"cosim.terrain {params['terrain']}: micro-parameters are for dem only")
    record = simulate_vmax(
        c_kpa,
        phi_deg,
        slope_deg,
        terrain=params["terrain"],
        settings=settings,
        vehicle=vehicle,
        micro=micro,
        dem=params.get("dem", {}),
        progress=progress,
    )
    out = {**record.to_dict(), **micro_fields}
    out["v_kmh"] = out["v_max"] * MS_TO_KMH if out["status"] in USABLE else float("nan")
    return out, record.trajectory


def collect_dataset(manifest: pd.DataFrame, runs: list[pd.DataFrame]) -> pd.DataFrame:
    """A design's dataset: its manifest rows, in rank order, joined with their run records.

    Every terrain of the manifest must have exactly one record; failed runs stay in the table
    with their status and reason (``v_kmh`` NaN) for the models to leave out and count.
    """
    import pandas as pd

    if not runs:
        raise ConfigError("collect: no co-simulation records given")
    rec = pd.concat(runs, ignore_index=True)
    if rec["terrain_id"].duplicated().any():
        dup = rec.loc[rec["terrain_id"].duplicated(), "terrain_id"].tolist()
        raise ConfigError(f"collect: more than one record for terrains {dup}")
    missing = sorted(set(manifest["terrain_id"]) - set(rec["terrain_id"]))
    if missing:
        raise ConfigError(f"collect: no co-simulation record for terrains {missing[:5]} ...")
    keep = [c for c in rec.columns if c not in manifest.columns or c == "terrain_id"]
    out = manifest.merge(rec[keep], on="terrain_id", how="left", validate="one_to_one")
    return out.sort_values("rank").reset_index(drop=True)


def plot_trajectory(
    traj: pd.DataFrame, record: dict[str, Any], tire_radius: float | None = None
) -> Any:
    """Speed, slip and sinkage against time, with the steady window and v_max marked; with
    ``tire_radius`` (m) and the trajectory's wheel spins, the front and rear axles' rim speeds
    beside the vehicle's speed (one axle spinning while the other stalls shows there), and with
    its wheels' sinkage the front and rear axles' beside the mean."""
    from matplotlib.figure import Figure

    from gspknn.cosim.run import SINKAGE_COLUMNS, SPIN_COLUMNS  # FL, FR, RL, RR

    fig = Figure(figsize=(8, 6.5), layout="constrained")
    axes = fig.subplots(3, 1, sharex=True)
    t = traj["t"]
    axes[0].plot(t, traj["v"] * MS_TO_KMH, lw=1.2, label="vehicle")
    if tire_radius is not None and all(c in traj for c in SPIN_COLUMNS):
        for axle, cols in (("front", SPIN_COLUMNS[:2]), ("rear", SPIN_COLUMNS[2:])):
            rim = traj[list(cols)].mean(axis=1) * tire_radius * MS_TO_KMH
            axes[0].plot(t, rim, lw=0.8, ls=":", label=f"{axle} rims")
    if record["status"] in USABLE:
        axes[0].axhline(record["v_kmh"], color="k", ls="--", lw=0.8, label="v_max")
    if len(axes[0].get_lines()) > 1:
        axes[0].legend(loc="lower right")
    if math.isfinite(record.get("time_to_steady", float("nan"))):
        for ax in axes:
            ax.axvspan(record["time_to_steady"], float(t.iloc[-1]), color="0.9", zorder=0)
    axes[0].set_ylabel("speed (km/h)")
    if "slip" in traj:
        axes[1].plot(t, traj["slip"], lw=1.0)
    axes[1].set_ylabel("mean slip")
    if "sinkage" in traj:
        axes[2].plot(t, traj["sinkage"] * 100.0, lw=1.0, label="mean")
    if all(c in traj for c in SINKAGE_COLUMNS):
        for axle, cols in (("front", SINKAGE_COLUMNS[:2]), ("rear", SINKAGE_COLUMNS[2:])):
            axes[2].plot(t, traj[list(cols)].mean(axis=1) * 100.0, lw=0.8, ls=":", label=axle)
        axes[2].legend(loc="lower right")
    axes[2].set_ylabel("sinkage (cm)")
    axes[2].set_xlabel("time (s)")
    fig.suptitle(
        f"{record['terrain']}: c={record['c_kpa']:.2f} kPa, phi={record['phi_deg']:.1f} deg, "
        f"slope={record['slope_deg']:.1f} deg -> {record['status']}"
    )
    return fig

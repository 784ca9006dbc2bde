"""The calibration campaign of section III-B: micro-parameter design, shear records, the SVM
fit with its test error, the round trip, and Fig. 3.

Pure functions over DataFrames; the CLI reads and writes the files.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
import pandas as pd
from joblib import Parallel, delayed
from scipy.stats import qmc
from scipy.stats import t as student_t

from gspknn.calibration.plate import PlateTarget, plate_settings
from gspknn.calibration.svm import (
    fit_calibration,
    normalised_mae,
    predict_micro,
    with_query_correction,
)
from gspknn.dem import MicroParams
from gspknn.dem.params import MICRO_NAMES
from gspknn.dem.shear import ShearSettings, shear_campaign
from gspknn.dem.solver import DemError

_STREAM_DESIGN, _STREAM_SHEAR, _STREAM_ROUNDTRIP, _STREAM_REFINE = 31, 32, 33, 34
#: the round trip's goal (issue 3): |dc| <= 1 kPa and |dphi| <= 1.5 degrees
ROUNDTRIP_DC_KPA, ROUNDTRIP_DPHI_DEG = 1.0, 1.5
#: stiffness-like parameters sampled over a wide range: log10 before normalising for the SVM
LOG_COLUMNS = ("kn", "ks")


def micro_design(ranges: dict[str, list[float]], n: int, seed: int) -> pd.DataFrame:
    """``n`` micro-parameter sets by Latin hypercube (scipy.stats.qmc) over ``ranges``.

    A range of zero width ([v, v]) fixes its parameter at v in every set: the hypercube spans
    the others, and the SVM keeps the fixed one as it is (``SVMCalibration.fixed``).
    """
    names = [k for k in MICRO_NAMES if k in ranges]
    missing = sorted(set(MICRO_NAMES) - set(names))
    if missing:
        raise ValueError(f"calibration.ranges: missing {missing}")
    free = [k for k in names if ranges[k][0] != ranges[k][1]]
    if not free:
        raise ValueError("calibration.ranges: every range has zero width, nothing to sample")
    lo = np.array([ranges[k][0] for k in free], dtype=float)
    hi = np.array([ranges[k][1] for k in free], dtype=float)
    u = qmc.LatinHypercube(d=len(free), rng=np.random.default_rng([seed, _STREAM_DESIGN])).random(n)
    df = pd.DataFrame(qmc.scale(u, lo, hi), columns=free)
    for k in names:
        if k not in free:
            df[k] = float(ranges[k][0])
    df = df[names]
    df.insert(0, "set", np.arange(n, dtype=np.int64))
    return df


def shear_settings(params: dict[str, Any]) -> ShearSettings:
    """The ShearSettings of a ``calibration.shear`` section: a preset plus overrides."""
    base = ShearSettings.quick() if params.get("preset") == "quick" else ShearSettings()
    d = base.to_dict()
    d.update(params.get("overrides", {}))
    try:
        return ShearSettings.from_dict(d)
    except TypeError as exc:
        raise ValueError(f"calibration.shear.overrides: {exc}") from exc


def shear_record(
    micro: dict[str, float], params: dict[str, Any], seed: int, device: str
) -> tuple[dict[str, Any], pd.DataFrame]:
    """Shear tests at the configured pressures and their Mohr-Coulomb fit, as one record.

    A simulation that blows up or overflows its neighbour lists is recorded with status
    ``failed`` and the reason, and no (c, phi).
    """
    mp = MicroParams.from_dict(micro)
    settings = shear_settings(params["shear"])
    pressures = [1e3 * p for p in params["pressures_kpa"]]
    record: dict[str, Any] = {**mp.to_dict(), "seed": seed}
    try:
        campaign = shear_campaign(mp, settings, pressures, seed=seed, device=device)
    except DemError as exc:
        nan = float("nan")
        record |= {"c_kpa": nan, "phi_deg": nan, "r2": nan, "status": "failed", "reason": str(exc)}
        record |= {"c_ultimate_kpa": nan, "phi_ultimate_deg": nan}
        return record, pd.DataFrame()
    c, phi, r2, results = campaign
    record |= {"c_kpa": c, "phi_deg": phi, "r2": r2, "status": "ok", "reason": ""}  # c in kPa
    c_u, phi_u, _ = campaign.ultimate()
    record |= {"c_ultimate_kpa": c_u, "phi_ultimate_deg": phi_u}
    for p, r in zip(params["pressures_kpa"], results, strict=True):
        record[f"tau_peak_kpa_{p:g}"] = r.tau_peak_pa / 1e3
        record[f"sigma_peak_kpa_{p:g}"] = r.sigma_at_peak_pa / 1e3
    record["inertial_number"] = max(r.inertial_number for r in results)
    record["packing_fraction"] = float(np.mean([r.packing_fraction for r in results]))
    record["wall_time_s"] = float(sum(r.wall_time_s for r in results))
    curves = pd.concat([r.to_frame() for r in results], ignore_index=True)
    return record, curves


def plate_enabled(params: dict[str, Any]) -> bool:
    """Whether a ``calibration`` config takes the plate pressure as a third target."""
    return bool(params.get("plate", {}).get("enabled", False))


def plate_record(
    micro: dict[str, float], params: dict[str, Any], seed: int, device: str
) -> dict[str, Any]:
    """One plate sinkage test (``calibration.plate``) of a micro-parameter set, as a record:
    ``plate_kpa``, the mean pressure over the target's sinkage window.

    A simulation that blows up or overflows is recorded with ``plate_status`` ``failed`` and
    the reason, and no pressure.
    """
    from gspknn.dem.plate import PlateRig

    mp = MicroParams.from_dict(micro)
    settings = plate_settings(params["plate"])
    target = PlateTarget.from_params(params["plate"])
    record: dict[str, Any] = {"plate_seed": seed, "plate_width_m": target.width}
    try:
        rig = PlateRig(mp, settings, seed=seed, device=device)
        result = rig.run(target.width)
    except DemError as exc:
        return record | {
            "plate_kpa": float("nan"),
            "plate_status": "failed",
            "plate_reason": str(exc),
        }
    record["plate_kpa"] = result.mean_pressure(*target.sinkage) / 1e3
    record["plate_status"], record["plate_reason"] = "ok", ""
    record["plate_surface_m"] = result.surface_m
    record["plate_wall_time_s"] = rig.settle_wall_time + result.wall_time_s
    return record


def merge_plates(table: pd.DataFrame, plates: pd.DataFrame) -> pd.DataFrame:
    """The shear records joined with the plate records on ``set``: a set whose plate test
    failed is ``failed`` as a whole (with the plate's reason), and a set without a plate
    record is an error."""
    missing = sorted(set(table["set"]) - set(plates["set"]))
    if missing:
        raise ValueError(f"calibration: no plate record for sets {missing}")
    out = table.merge(plates, on="set", how="left", validate="one_to_one")
    bad = (out["plate_status"] != "ok") & (out["status"] == "ok")
    out.loc[bad, "status"] = "failed"
    out.loc[bad, "reason"] = "plate test: " + out.loc[bad, "plate_reason"].astype(str)
    return out


def split_sets(table: pd.DataFrame, n_train: int) -> tuple[pd.DataFrame, pd.DataFrame]:
    """The usable sets in set order: the first ``n_train`` train the SVM, the rest test it."""
    ok = table[table["status"] == "ok"].sort_values("set")
    if len(ok) < n_train + 1:
        raise ValueError(
            f"calibration: {len(ok)} usable shear sets, need more than n_train = {n_train}"
        )
    return ok.iloc[:n_train], ok.iloc[n_train:]


def fit_on(
    train: pd.DataFrame,
    test: pd.DataFrame,
    svm: dict[str, Any],
    seed: int,
    plate_target: PlateTarget | None = None,
) -> tuple[Any, dict[str, Any]]:
    """Fit the (c, phi) -> micro SVM on ``train`` and measure it on ``train`` and ``test``;
    with ``plate_target`` the (c, phi, plate_kpa) -> micro SVM.

    The metrics hold the normalised MAE (all parameters scaled to [0, 1] by the training
    sets, the paper's 0.013) on both.
    """
    names = list(MICRO_NAMES)
    macro = ["c_kpa", "phi_deg"] + (["plate_kpa"] if plate_target is not None else [])
    missing = [k for k in macro if k not in train]
    if missing:
        raise ValueError(f"calibration table: no column {missing} (the plate records missing?)")
    log_cols = tuple(names.index(k) for k in LOG_COLUMNS)
    cal = fit_calibration(
        train[macro].to_numpy(),
        train[names].to_numpy(),
        random_state=seed,
        n_iter=svm["n_iter"],
        cv=min(svm["cv"], len(train) // 2),
        log_columns=log_cols,
        plate_target=plate_target,
    )
    metrics = {
        "n_train": len(train),
        "n_test": len(test),
        "inputs": macro,
        "nmae_train": normalised_mae(cal, train[macro], train[names]),
        "nmae_test": normalised_mae(cal, test[macro], test[names]),
        "best_params": cal.best_params,
    }
    return cal, metrics


def plate_target_of(params: dict[str, Any]) -> PlateTarget | None:
    """The plate target of a ``calibration`` config, None unless ``plate.enabled``."""
    return PlateTarget.from_params(params["plate"]) if plate_enabled(params) else None


def fit_svm(
    table: pd.DataFrame,
    n_train: int,
    svm: dict[str, Any],
    seed: int,
    plate_target: PlateTarget | None = None,
) -> tuple[Any, dict[str, Any]]:
    """Fit the (c, phi) -> micro SVM on the first ``n_train`` usable sets, test on the rest;
    with ``plate_target`` the (c, phi, plate_kpa) -> micro SVM (the table then holds the
    plate records, :func:`merge_plates`)."""
    train, test = split_sets(table, n_train)
    cal, metrics = fit_on(train, test, svm, seed, plate_target)
    return cal, {**metrics, "n_failed": int((table["status"] != "ok").sum())}


def _shear_soils(
    cal: Any,
    soils: pd.DataFrame,
    params: dict[str, Any],
    seeds: list[list[int]],
    device: str,
    n_jobs: int,
    shear: Callable[..., tuple[dict[str, Any], pd.DataFrame]],
    plate: Callable[..., dict[str, Any]] | None = None,
) -> pd.DataFrame:
    """Predict each soil's micro-parameters, shear them, and tabulate target against result.

    Soil i is sheared once per seed in ``seeds[i]`` (replicate samples, each its own packing),
    and its (c, phi) is the mean over the replicates that did not fail, with their standard
    deviation (NaN for one) and count; it fails only if every replicate does. With a plate
    target (``calibration.plate.enabled``) each replicate also takes a plate test (``plate``,
    :func:`plate_record` by default), a replicate whose plate fails is a failed one, and the
    rows hold the plate pressure against the target's as well.
    """
    target = getattr(cal, "plate_target", None)
    if (target is not None) != plate_enabled(params):
        raise ValueError(
            "calibration.plate.enabled does not match the calibration model "
            f"({'with' if target is not None else 'without'} a plate target)"
        )
    plate = plate or plate_record
    micros = predict_micro(cal, soils["c_mean_kpa"].to_numpy(), soils["phi_mean_deg"].to_numpy())
    micro_dicts = [dict(zip(MICRO_NAMES, m.tolist(), strict=True)) for m in micros]
    jobs = [
        delayed(shear)(m, params, seed=sd, device=device)
        for m, soil_seeds in zip(micro_dicts, seeds, strict=True)
        for sd in soil_seeds
    ]
    if target is not None:
        jobs += [
            delayed(plate)(m, params, seed=sd, device=device)
            for m, soil_seeds in zip(micro_dicts, seeds, strict=True)
            for sd in soil_seeds
        ]
    results = Parallel(n_jobs=n_jobs)(jobs)
    n_shears = sum(len(sd) for sd in seeds)
    records = iter([r[0] for r in results[:n_shears]])
    plates = iter(results[n_shears:])
    nan = float("nan")
    rows = []
    for soil, micro, soil_seeds in zip(soils.itertuples(index=False), micros, seeds, strict=True):
        reps = [next(records) for _ in soil_seeds]
        if target is not None:
            for r in reps:
                r |= next(plates)
                if r["status"] == "ok" and r["plate_status"] != "ok":
                    r["status"], r["reason"] = "failed", f"plate test: {r['plate_reason']}"
        ok = [r for r in reps if r["status"] == "ok"]
        c = np.array([r["c_kpa"] for r in ok])
        phi = np.array([r["phi_deg"] for r in ok])
        # injected shear functions (the tests') may give records without the ultimate fit
        phi_u = np.array([r.get("phi_ultimate_deg", nan) for r in ok])
        c_mean = float(c.mean()) if ok else nan
        phi_mean = float(phi.mean()) if ok else nan
        row = {
            "soil_id": int(soil.soil_id),
            "c_target_kpa": float(soil.c_mean_kpa),
            "phi_target_deg": float(soil.phi_mean_deg),
            "c_kpa": c_mean,
            "phi_deg": phi_mean,
            "dc_kpa": c_mean - soil.c_mean_kpa,
            "dphi_deg": phi_mean - soil.phi_mean_deg,
            "c_sd_kpa": float(c.std(ddof=1)) if len(ok) > 1 else nan,
            "phi_sd_deg": float(phi.std(ddof=1)) if len(ok) > 1 else nan,
            "phi_ultimate_deg": float(phi_u.mean()) if ok else nan,
        }
        if target is not None:
            p = np.array([r["plate_kpa"] for r in ok])
            p_target = float(target.pressure_kpa(soil.c_mean_kpa, soil.phi_mean_deg)[0])
            p_mean = float(p.mean()) if ok else nan
            row |= {
                "plate_target_kpa": p_target,
                "plate_kpa": p_mean,
                "dplate_kpa": p_mean - p_target,
                "plate_sd_kpa": float(p.std(ddof=1)) if len(ok) > 1 else nan,
                "plate_ratio": p_mean / p_target,
            }
        rows.append(
            row
            | {
                "n_replicates": len(ok),
                "r2": min((r["r2"] for r in ok), default=nan),
                "status": "ok" if ok else "failed",
                "reason": "; ".join(r.get("reason", "") for r in reps if r["status"] != "ok"),
                **{k: float(v) for k, v in zip(MICRO_NAMES, micro, strict=True)},
            }
        )
    out = pd.DataFrame(rows)
    out["within_goal"] = (out["dc_kpa"].abs() <= ROUNDTRIP_DC_KPA) & (
        out["dphi_deg"].abs() <= ROUNDTRIP_DPHI_DEG
    )
    n = out["n_replicates"].to_numpy()
    out["dc_ci95_kpa"] = ci95_half_width(out["c_sd_kpa"].to_numpy(), n)
    out["dphi_ci95_deg"] = ci95_half_width(out["phi_sd_deg"].to_numpy(), n)
    out["goal_verdict"] = [
        goal_verdict(r.dc_kpa, r.dc_ci95_kpa, r.dphi_deg, r.dphi_ci95_deg) for r in out.itertuples()
    ]
    if target is not None:
        out["dplate_ci95_kpa"] = ci95_half_width(out["plate_sd_kpa"].to_numpy(), n)
    return out


def ci95_half_width(sd: np.ndarray, n: np.ndarray) -> np.ndarray:
    """Half width of the 95 % confidence interval of a mean of n replicates with sample
    standard deviation sd (Student's t with n - 1 degrees of freedom); NaN below two."""
    sd, n = np.asarray(sd, float), np.asarray(n, float)
    with np.errstate(invalid="ignore", divide="ignore"):
        hw = student_t.ppf(0.975, n - 1) * sd / np.sqrt(n)
    return np.where(n >= 2, hw, np.nan)


def goal_verdict(dc: float, hw_c: float, dphi: float, hw_phi: float) -> str:
    """Whether a soil's round trip meets the goal (|dc| <= 1 kPa, |dphi| <= 1.5 deg) beyond
    the replicates' noise: ``met`` if both 95 % intervals lie inside the goal, ``missed`` if
    either lies wholly outside it, else ``undecided`` (also with fewer than two replicates,
    or for a soil whose shears all failed)."""
    if not (math.isfinite(dc) and math.isfinite(dphi)):
        return "undecided"
    hw_c = hw_c if math.isfinite(hw_c) else math.inf
    hw_phi = hw_phi if math.isfinite(hw_phi) else math.inf
    if abs(dc) - hw_c > ROUNDTRIP_DC_KPA or abs(dphi) - hw_phi > ROUNDTRIP_DPHI_DEG:
        return "missed"
    if abs(dc) + hw_c <= ROUNDTRIP_DC_KPA and abs(dphi) + hw_phi <= ROUNDTRIP_DPHI_DEG:
        return "met"
    return "undecided"


def _replicate_seeds(seed: int, stream: int, n_soils: int, replicates: int, *key: int) -> list:
    """Seeds of each soil's replicate shear campaigns, one independent stream per soil."""
    return [
        [
            int(np.random.default_rng([seed, stream, *key, i, k]).integers(2**31))
            for k in range(replicates)
        ]
        for i in range(n_soils)
    ]


def refine_calibration(
    table: pd.DataFrame,
    soils: pd.DataFrame,
    params: dict[str, Any],
    seed: int,
    device: str,
    n_jobs: int = 1,
    shear: Callable[..., tuple[dict[str, Any], pd.DataFrame]] | None = None,
    plate: Callable[..., dict[str, Any]] | None = None,
) -> tuple[Any, pd.DataFrame, dict[str, Any]]:
    """Fit the SVM on the Latin-hypercube sets, then refine it at the soils' means.

    The inverse (c, phi) -> seven micro-parameters is far from unique and the SVM returns a
    typical set (E[micro | macro]), which need not shear to the (c, phi) it was asked for.
    Each of ``refine_rounds`` rounds shears the calibration's pick for every soil
    (``replicates`` samples, their mean) and moves that soil's query by what the shear
    missed (a damped fixed-point iteration on the query, q <- q + a (target - obtained) with
    a = ``refine_step``); a soil whose shears all fail keeps its query. The step is damped
    because the SVM's picks respond about twice as strongly as the query moves (measured on
    the default campaign: a query 5 degrees lower gave a phi 9-11 degrees lower). The final
    calibration carries the queries as a correction (:func:`with_query_correction`), so
    terrains drawn around a soil get its correction and distant ones none. The SVRs are not
    refitted: the test sets' error is the Latin-hypercube fit's.

    With ``calibration.plate.enabled`` the SVM maps (c, phi, plate pressure) and the query is
    moved in all three, the plate pressure's towards the target's (:class:`PlateTarget`).

    ``shear`` stands in for :func:`shear_record` and ``plate`` for :func:`plate_record` (same
    signatures and records). Returns the calibration, every round's rows (the round-trip
    columns plus ``round`` and the query used) and the metrics per round.
    """
    shear = shear or shear_record
    train, test = split_sets(table, params["n_train"])
    target = plate_target_of(params)
    cal0, metrics = fit_on(train, test, params["svm"], seed, target)
    targets = soils[["c_mean_kpa", "phi_mean_deg"]].to_numpy(dtype=float)
    misses = ["dc_kpa", "dphi_deg"]
    if target is not None:
        targets = np.column_stack([targets, target.pressure_kpa(targets[:, 0], targets[:, 1])])
        misses.append("dplate_kpa")
    offsets = np.zeros_like(targets)
    history = [{"round": 0, **metrics}]
    rounds = []
    cal = cal0
    for k in range(1, params["refine_rounds"] + 1):
        seeds = _replicate_seeds(seed, _STREAM_REFINE, len(soils), params["replicates"], k)
        rows = _shear_soils(cal, soils, params, seeds, device, n_jobs, shear, plate)
        rows = rows.assign(round=k, c_query_kpa=targets[:, 0] + offsets[:, 0])
        rows = rows.assign(phi_query_deg=targets[:, 1] + offsets[:, 1])
        if target is not None:
            rows = rows.assign(plate_query_kpa=targets[:, 2] + offsets[:, 2])
        rounds.append(rows)
        ok = (rows["status"] == "ok").to_numpy()
        offsets[ok] -= params["refine_step"] * rows.loc[ok, misses].to_numpy()
        cal = with_query_correction(cal0, targets, offsets)
        entry = {
            "round": k,
            "max_abs_dc_kpa": float(rows["dc_kpa"].abs().max()),
            "max_abs_dphi_deg": float(rows["dphi_deg"].abs().max()),
            "n_within_goal": int(rows["within_goal"].sum()),
            "n_failed": int((~ok).sum()),
        }
        if target is not None:
            entry["max_abs_dplate_kpa"] = float(rows["dplate_kpa"].abs().max())
        history.append(entry)
    refined = pd.concat(rounds, ignore_index=True) if rounds else pd.DataFrame()
    return cal, refined, {**metrics, "rounds": history}


def roundtrip(
    cal: Any,
    soils: pd.DataFrame,
    params: dict[str, Any],
    seed: int,
    device: str,
    n_jobs: int = 1,
) -> pd.DataFrame:
    """For each soil's mean (c, phi): predict micro-parameters, shear them, compare.

    Each soil is sheared ``replicates`` times (mean and standard deviation reported), and with
    a plate target also takes as many plate tests (their mean against the target). The soils
    and replicates are independent shear campaigns, each with its own seed stream (not the
    refinement's), so ``n_jobs`` worker processes (joblib) give the same table as one.
    """
    seeds = _replicate_seeds(seed, _STREAM_ROUNDTRIP, len(soils), params["replicates"])
    return _shear_soils(cal, soils, params, seeds, device, n_jobs, shear_record)


def fig3(table: pd.DataFrame, highlight: int | None = None) -> Any:
    """Fig. 3: the band of all fitted Mohr-Coulomb lines, one set's points and line shown."""
    from matplotlib.figure import Figure

    ok = table[table["status"] == "ok"]
    sig = np.linspace(0.0, 110.0, 50)
    lines = np.array([r.c_kpa + sig * math.tan(math.radians(r.phi_deg)) for r in ok.itertuples()])
    fig = Figure(figsize=(6.5, 4.8), layout="constrained")
    ax = fig.subplots()
    if len(lines):
        ax.fill_between(
            sig,
            lines.min(axis=0),
            lines.max(axis=0),
            color="0.8",
            label=f"all {len(lines)} fitted lines",
        )
        row = ok.iloc[len(ok) // 2] if highlight is None else ok[ok["set"] == highlight].iloc[0]
        cols = sorted(c for c in ok.columns if c.startswith("tau_peak_kpa_"))
        s = [row[c.replace("tau_peak", "sigma_peak")] for c in cols]
        ax.plot(s, [row[c] for c in cols], "o", color="C3")
        ax.plot(
            sig,
            row.c_kpa + sig * math.tan(math.radians(row.phi_deg)),
            color="C3",
            label=f"set {int(row.set)}: c = {row.c_kpa:.1f} kPa, phi = {row.phi_deg:.1f} deg",
        )
    ax.set_xlabel("normal stress (kPa)")
    ax.set_ylabel("peak shear stress (kPa)")
    ax.set_xlim(0, 110)
    ax.legend(loc="upper left")
    ax.set_title("Direct shear: Mohr-Coulomb fits of the calibration sets")
    return fig

"""Calibration stage: the micro-parameter design, the SVM fit and test error, bad inputs."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from gspknn.calibration.campaign import (
    _shear_soils,
    ci95_half_width,
    fit_svm,
    goal_verdict,
    micro_design,
    refine_calibration,
    shear_settings,
)
from gspknn.calibration.svm import predict_micro
from gspknn.cli import EXIT_BAD_INPUT, main
from gspknn.config import ConfigError, validate_section
from gspknn.dem.params import MICRO_NAMES
from tests.conftest import REPO, load_config


def test_micro_design_is_a_latin_hypercube_over_the_ranges() -> None:
    ranges = load_config()["calibration"]["ranges"]
    d = micro_design(ranges, 80, seed=1)
    assert d["set"].tolist() == list(range(80))
    for k in MICRO_NAMES:
        lo, hi = ranges[k]
        strata = np.floor((d[k] - lo) / (hi - lo) * 80).astype(int)
        assert sorted(strata) == list(range(80))  # one set in each of 80 strata
    pd.testing.assert_frame_equal(d, micro_design(ranges, 80, seed=1))


def test_micro_design_fixes_a_zero_width_range() -> None:
    ranges = dict(load_config()["calibration"]["ranges"], mu_r=[0.3, 0.3])
    d = micro_design(ranges, 40, seed=1)
    assert list(d.columns) == ["set", *MICRO_NAMES]
    assert np.all(d["mu_r"] == 0.3)
    for k in set(MICRO_NAMES) - {"mu_r"}:  # the hypercube spans the other six
        lo, hi = ranges[k]
        assert sorted(np.floor((d[k] - lo) / (hi - lo) * 40).astype(int)) == list(range(40))
    with pytest.raises(ValueError, match="every range has zero width"):
        micro_design({k: [1.0, 1.0] for k in MICRO_NAMES}, 4, seed=1)


def test_shear_presets_and_overrides() -> None:
    assert shear_settings({"preset": "quick"}).n_particles == 500
    assert (
        shear_settings({"preset": "default", "overrides": {"n_particles": 3000}}).n_particles
        == 3000
    )
    with pytest.raises(ValueError, match="calibration.shear.overrides"):
        shear_settings({"preset": "default", "overrides": {"grains": 1}})


def _synthetic_table(n: int, rng: np.random.Generator) -> pd.DataFrame:
    """A smooth invertible micro -> macro map: phi from friction, c from cohesion."""
    d = micro_design(load_config()["calibration"]["ranges"], n, seed=3)
    d["phi_deg"] = 15 + 50 * d["mu"] + 60 * d["mu_r"] + rng.normal(0, 0.2, n)
    d["c_kpa"] = 0.2e-3 * d["cohesion"] + 5 * d["mu"] + rng.normal(0, 0.1, n)
    d["status"] = "ok"
    return d


def test_svm_recovers_the_identifiable_parameters() -> None:
    table = _synthetic_table(40, np.random.default_rng(0))
    table.loc[3, ["status", "c_kpa", "phi_deg"]] = ["failed", np.nan, np.nan]
    cal, m = fit_svm(table, 30, {"n_iter": 8, "cv": 3}, seed=0)
    assert m["n_train"] == 30 and m["n_test"] == 9 and m["n_failed"] == 1
    # kn, ks, bn, bs do not enter (c, phi) here: only mu, mu_r, cohesion are identifiable, so
    # the test error sits between the identifiable floor and a random guess (about 0.33)
    assert m["nmae_test"] < 0.3
    with pytest.raises(ValueError, match="usable shear sets"):
        fit_svm(table, 39, {"n_iter": 2, "cv": 2}, seed=0)


def _saturating_macro(micro: dict[str, float], seed: int) -> tuple[float, float]:
    """A micro -> macro map with a friction angle that saturates in mu, as frictional grains
    do: a global fit is biased near the soils, which is what the refinement must mend."""
    noise = np.random.default_rng(seed).normal(0.0, [0.05, 0.1])
    phi = 12 + 30 * (1 - np.exp(-6 * micro["mu"])) + 50 * micro["mu_r"] + noise[1]
    c = 0.2e-3 * micro["cohesion"] + 5 * micro["mu"] + noise[0]
    return float(c), float(phi)


def _fake_shear(micro, params, seed, device):
    """Stands in for shear_record (same signature and record); the sixth call fails."""
    _fake_shear.calls += 1
    if _fake_shear.calls == 6:
        return {**micro, "c_kpa": np.nan, "phi_deg": np.nan, "r2": np.nan, "status": "failed"}, None
    c, phi = _saturating_macro(micro, seed)
    return {**micro, "c_kpa": c, "phi_deg": phi, "r2": 1.0, "status": "ok"}, None


def test_refinement_mends_the_fit_near_the_soils() -> None:
    rng = np.random.default_rng(4)
    table = micro_design(load_config()["calibration"]["ranges"], 40, seed=3)
    macro = [_saturating_macro(r, int(rng.integers(2**31))) for r in table.to_dict("records")]
    table[["c_kpa", "phi_deg"]] = macro
    table["status"] = "ok"
    soils = pd.DataFrame(
        {
            "soil_id": [1, 2, 3, 4],
            "c_mean_kpa": [6.8, 11.2, 9.0, 14.0],
            "phi_mean_deg": [33.9, 31.0, 26.0, 38.0],
        }
    )
    params = {"n_train": 30, "svm": {"n_iter": 8, "cv": 3}, "refine_rounds": 3, "replicates": 1}
    params["refine_step"] = 1.0
    _fake_shear.calls = 0
    cal, sets, metrics = refine_calibration(table, soils, params, 0, "cpu", shear=_fake_shear)
    assert _fake_shear.calls == 12 and sets["round"].tolist() == [1] * 4 + [2] * 4 + [3] * 4
    # the SVRs are the Latin-hypercube fit's: the test sets never trained them
    assert metrics["n_train"] == 30 and metrics["n_test"] == 10
    assert [r["n_failed"] for r in metrics["rounds"][1:]] == [0, 1, 0]
    err = sets.assign(e=sets["dphi_deg"].abs() / 1.5 + sets["dc_kpa"].abs())
    first, last = err[err["round"] == 1], err[err["round"] == 3]
    # round 1 shears the plain fit's picks; two corrections later they are closer
    assert last["e"].mean() < 0.5 * first["e"].mean()
    assert last["within_goal"].sum() > first["within_goal"].sum()
    # the correction is the last queries' offset at the soils, and fades away from them
    q = sets[sets["round"] == 3][["c_query_kpa", "phi_query_deg"]].to_numpy()
    offsets = q - soils[["c_mean_kpa", "phi_mean_deg"]].to_numpy()
    plain, _, m0 = refine_calibration(table, soils, {**params, "refine_rounds": 0}, 0, "cpu")
    assert m0["rounds"] == [{"round": 0, **{k: m0[k] for k in m0 if k != "rounds"}}]
    far = (40.0, 45.0)
    np.testing.assert_allclose(predict_micro(cal, *far), predict_micro(plain, *far), rtol=1e-6)
    assert not np.allclose(predict_micro(cal, 9.0, 26.0), predict_micro(plain, 9.0, 26.0))
    assert np.abs(offsets).max() > 0
    # replicates: each soil sheared twice per round, its (c, phi) their mean and spread
    _fake_shear.calls = -100
    two = {**params, "refine_rounds": 1, "replicates": 2}
    _, sets2, _ = refine_calibration(table, soils, two, 0, "cpu", shear=_fake_shear)
    assert _fake_shear.calls == -100 + 8 and sets2["n_replicates"].eq(2).all()
    assert sets2["phi_sd_deg"].between(0.0, 1.0).all() and sets2["c_sd_kpa"].gt(0).all()


def test_refine_calibration_cli_writes_its_three_outputs(tmp_path, monkeypatch) -> None:
    import gspknn.calibration.campaign as campaign

    rng = np.random.default_rng(5)
    table = micro_design(load_config()["calibration"]["ranges"], 30, seed=2)
    table[["c_kpa", "phi_deg"]] = [
        _saturating_macro(r, int(rng.integers(2**31))) for r in table.to_dict("records")
    ]
    table["status"] = "ok"
    table.to_parquet(tmp_path / "table.parquet")
    _fake_shear.calls = -100  # no failure
    monkeypatch.setattr(campaign, "shear_record", _fake_shear)
    cfg = {"n_sets": 30, "n_train": 24, "svm": {"n_iter": 3, "cv": 2}, "refine_rounds": 1}
    cfg |= {"replicates": 1, "refine_step": 0.5}
    args = ["refine-calibration", "--table", str(tmp_path / "table.parquet")]
    args += ["--soil-table", str(REPO / "config" / "soils_table1.csv")]
    args += ["--params", json.dumps(cfg), "--seed", "3"]
    for k, name in (("model", "svm.joblib"), ("sets", "sets.parquet"), ("metrics", "m.json")):
        args += [f"--out-{k}", str(tmp_path / name)]
    assert main(args) == 0
    sets = pd.read_parquet(tmp_path / "sets.parquet")
    assert sets["soil_id"].tolist() == [1, 2, 3, 4, 5] and sets["round"].eq(1).all()
    metrics = json.loads((tmp_path / "m.json").read_text())
    assert metrics["n_test"] == 6 and len(metrics["rounds"]) == 2
    from gspknn.calibration import load_calibration

    assert load_calibration(tmp_path / "svm.joblib").query_correction is not None


def test_config_checks_and_missing_model(tmp_path, capsys) -> None:
    cfg = load_config()["calibration"]
    with pytest.raises(ConfigError, match="calibration.n_train"):
        validate_section("calibration", {**cfg, "n_train": 80})
    # a rule's subset of the section (the keys it reads) is checked against its own keys only
    assert validate_section("calibration", {"n_sets": 6})["n_sets"] == 6
    with pytest.raises(ConfigError, match="calibration.n_train"):
        validate_section("calibration", {"n_sets": 6, "n_train": 6})
    with pytest.raises(ConfigError, match="calibration.ranges.mu"):
        validate_section("calibration", {**cfg, "ranges": {**cfg["ranges"], "mu": [0.6, 0.1]}})
    args = [
        "roundtrip",
        "--model",
        str(tmp_path / "svm.joblib"),
        "--soil-table",
        str(REPO / "config" / "soils_table1.csv"),
        "--params",
        json.dumps(cfg),
        "--seed",
        "1",
        "--out",
        str(tmp_path / "roundtrip.csv"),
    ]
    assert main(args) == EXIT_BAD_INPUT
    assert "calibration model" in capsys.readouterr().err
    assert not (tmp_path / "roundtrip.csv").exists()
    # the refinement: a campaign table that is not there, and a job count below one
    out = [f"--out-{k}" for k in ("model", "sets", "metrics")]
    out = [a for k in out for a in (k, str(tmp_path / k))]
    common = ["--soil-table", str(REPO / "config" / "soils_table1.csv")]
    common += ["--params", json.dumps(cfg), "--seed", "1", *out]
    missing = str(tmp_path / "table.parquet")
    assert main(["refine-calibration", "--table", missing, *common]) == EXIT_BAD_INPUT
    assert "table.parquet" in capsys.readouterr().err
    assert (
        main(["refine-calibration", "--table", missing, "--jobs", "0", *common]) == EXIT_BAD_INPUT
    )
    assert "--jobs must be at least 1" in capsys.readouterr().err
    assert not any(tmp_path.glob("--out-*"))


def test_shear_record_units_match_its_own_peaks() -> None:
    from gspknn.calibration.campaign import shear_record
    from gspknn.dem.shear import mohr_coulomb_fit

    params = {"shear": {"preset": "quick"}, "pressures_kpa": [25.0, 50.0, 100.0]}
    micro = {
        "kn": 5e6,
        "ks": 2e6,
        "bn": 150.0,
        "bs": 40.0,
        "mu": 0.4,
        "mu_r": 0.05,
        "cohesion": 6e4,
    }
    rec, curves = shear_record(micro, params, seed=2, device="cpu")
    assert rec["status"] == "ok" and not curves.empty
    sig = [rec[f"sigma_peak_kpa_{p:g}"] for p in (25, 50, 100)]
    tau = [rec[f"tau_peak_kpa_{p:g}"] for p in (25, 50, 100)]
    c, phi, _ = mohr_coulomb_fit(sig, tau)  # kPa in, kPa out
    assert rec["c_kpa"] == pytest.approx(c, abs=1e-9) and rec["phi_deg"] == pytest.approx(phi)
    assert rec["c_kpa"] > 3.0  # a 60 kPa bond pressure gives several kPa of cohesion


def test_goal_verdict_weighs_the_replicates_noise() -> None:
    # three replicates of c: 7, 8, 9 kPa -> sd 1, t(0.975, 2) = 4.303, half width 2.484 kPa
    hw = ci95_half_width(np.array([1.0, 1.0, np.nan]), np.array([3, 30, 1]))
    np.testing.assert_allclose(hw[:2], [4.302653 / np.sqrt(3), 2.045230 / np.sqrt(30)], rtol=1e-5)
    assert np.isnan(hw[2])  # one replicate: no interval
    assert goal_verdict(0.2, 0.3, -0.5, 0.5) == "met"
    assert goal_verdict(0.2, 0.9, -0.5, 0.5) == "undecided"  # the interval crosses 1 kPa
    assert goal_verdict(1.9, 0.5, 0.0, 0.1) == "missed"  # wholly beyond 1 kPa
    assert goal_verdict(0.0, 0.1, -2.2, 0.6) == "missed"  # wholly beyond 1.5 deg
    assert goal_verdict(0.2, np.nan, 0.1, np.nan) == "undecided"  # a single replicate
    assert goal_verdict(1.8, np.nan, 0.1, np.nan) == "undecided"
    assert goal_verdict(np.nan, 0.1, 0.1, 0.1) == "undecided"  # every shear failed


def test_roundtrip_rows_carry_intervals_and_verdicts() -> None:
    table = _synthetic_table(40, np.random.default_rng(0))
    cal, _ = fit_svm(table, 30, {"n_iter": 4, "cv": 2}, seed=0)
    soils = pd.DataFrame(
        {"soil_id": [1, 2], "c_mean_kpa": [8.0, 8.0], "phi_mean_deg": [30.0, 30.0]}
    )
    # soil 1's replicates read 7.9, 8.0, 8.1 kPa (tight); soil 2's 6, 8, 10 kPa (wide)
    spread = {(0, 0): -0.1, (0, 1): 0.0, (0, 2): 0.1, (1, 0): -2.0, (1, 1): 0.0, (1, 2): 2.0}

    def shear(micro, params, seed, device):
        soil, rep = divmod(seed, 10)
        rec = {"c_kpa": 8.0 + spread[(soil, rep)], "phi_deg": 30.0, "r2": 1.0, "status": "ok"}
        return {**micro, **rec}, None

    seeds = [[0, 1, 2], [10, 11, 12]]
    rows = _shear_soils(cal, soils, {}, seeds, "cpu", 1, shear)
    assert rows["dc_kpa"].abs().max() < 1e-12 and rows["within_goal"].all()
    np.testing.assert_allclose(rows["dc_ci95_kpa"], 4.302653 * np.array([0.1, 2.0]) / np.sqrt(3))
    assert rows["goal_verdict"].tolist() == ["met", "undecided"]  # phi sd 0: hw 0
    assert rows["dphi_ci95_deg"].eq(0.0).all()

"""Calibration stage: the micro-parameter design, the SVM fit and test error, bad inputs."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from gspknn.calibration.campaign import fit_svm, micro_design, shear_settings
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


def test_config_checks_and_missing_model(tmp_path, capsys) -> None:
    cfg = load_config()["calibration"]
    with pytest.raises(ConfigError, match="calibration.n_train"):
        validate_section("calibration", {**cfg, "n_train": 80})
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

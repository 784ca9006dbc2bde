"""The plate pressure as a third calibration target: Reece's target law, the three-input SVM,
the refinement of the plate pressure, the plate record and its CLI, the workflow's wiring."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest
from scipy.integrate import quad

from gspknn.calibration.campaign import (
    _shear_soils,
    fit_svm,
    merge_plates,
    micro_design,
    plate_record,
    refine_calibration,
)
from gspknn.calibration.plate import PlateTarget, plate_settings
from gspknn.calibration.svm import fit_calibration, predict_micro
from gspknn.cli import EXIT_BAD_INPUT, main
from gspknn.config import validate_section
from gspknn.cosim.terrains import REECE_MATCH_WIDTH, WONG_CLAYEY_SOIL, BekkerSoil
from gspknn.dem.params import MICRO_NAMES
from tests.conftest import load_config

PLATE = validate_section("calibration", {"plate": {"enabled": True}})["plate"]


def test_target_is_reece_law_averaged_over_the_window() -> None:
    t = PlateTarget(0.15, (0.05, 0.10))
    c, phi = np.array([4.0, 6.8, 11.2]), np.array([30.0, 33.9, 30.0])
    got = t.pressure_kpa(c, phi)
    for ci, pi, g in zip(c, phi, got, strict=True):
        soil = BekkerSoil.from_c_phi(ci, pi)
        mean, _ = quad(lambda z, s=soil: s.k(0.15) * z**s.n, 0.05, 0.10)
        assert g == pytest.approx(mean / 0.05 / 1e3, rel=1e-9)
    # at Wong's clayey soil (c 4.14 kPa) and the width its Reece moduli were matched at, the
    # target is that soil's own Bekker law, p = (kc / b + kphi) z^n, averaged over the window
    w = WONG_CLAYEY_SOIL
    b, n = REECE_MATCH_WIDTH, w["n"]
    bekker = (w["kc"] / b + w["kphi"]) * (0.1 ** (n + 1) - 0.05 ** (n + 1)) / ((n + 1) * 0.05)
    clay = PlateTarget(b, (0.05, 0.10)).pressure_kpa(4.14, 13.0)[0]
    assert clay == pytest.approx(bekker / 1e3, rel=1e-9)
    # Reece's law: stronger with c, and phi acts through shear only
    assert np.all(np.diff(t.pressure_kpa([5.0, 8.0, 12.0], [30.0, 30.0, 30.0])) > 0)
    assert t.pressure_kpa(8.0, 25.0)[0] == pytest.approx(t.pressure_kpa(8.0, 40.0)[0])
    # bench_plate's Reece column for soil 1 (a mean over the 0.15 m plate's records, 314 kPa)
    assert t.pressure_kpa(6.8, 33.9)[0] == pytest.approx(314.0, rel=0.01)


def test_plate_settings_and_bad_values() -> None:
    s = plate_settings(PLATE)
    assert s.plate_widths == (0.15,) and s.n_particles == 4500
    q = plate_settings({**PLATE, "preset": "quick", "width": 0.1, "sinkage_m": [0.02, 0.05]})
    assert q.plate_widths == (0.1,) and q.n_particles == 900
    with pytest.raises(ValueError, match="beyond the plate's max_sinkage"):
        plate_settings({**PLATE, "sinkage_m": [0.05, 0.2]})
    with pytest.raises(ValueError, match="calibration.plate"):
        plate_settings({**PLATE, "overrides": {"grains": 3}})
    with pytest.raises(ValueError, match="sinkage_m"):
        PlateTarget(0.15, (0.1, 0.05))
    with pytest.raises(ValueError, match="width"):
        PlateTarget(0.0)


def _three_macro(micro: dict[str, float], seed: int) -> tuple[float, float, float]:
    """A micro -> macro map in which only the plate pressure sees the rolling resistance, as
    the DEM's shear box barely does (docs/dem_soil.md): phi from friction, c from the bond."""
    noise = np.random.default_rng(seed).normal(0.0, [0.05, 0.1, 3.0])
    phi = 15 + 40 * micro["mu"] + noise[1]
    c = 0.1e-3 * micro["cohesion"] + noise[0]
    p = 150 + 2000 * micro["mu_r"] + 30 * micro["mu"] + noise[2]
    return float(c), float(phi), float(p)


def _table(n: int, seed: int) -> pd.DataFrame:
    ranges = {**load_config()["calibration"]["ranges"], "mu_r": [0.0, 0.15]}
    d = micro_design(ranges, n, seed=seed)
    rng = np.random.default_rng(seed)
    d[["c_kpa", "phi_deg", "plate_kpa"]] = [
        _three_macro(r, int(rng.integers(2**31))) for r in d.to_dict("records")
    ]
    d["status"] = "ok"
    return d


def test_the_plate_input_identifies_what_the_shear_leaves_free() -> None:
    table = _table(50, seed=3)
    target = PlateTarget.from_params(PLATE)
    cal2, m2 = fit_svm(table, 40, {"n_iter": 8, "cv": 3}, seed=0)
    cal3, m3 = fit_svm(table, 40, {"n_iter": 8, "cv": 3}, seed=0, plate_target=target)
    assert m2["inputs"] == ["c_kpa", "phi_deg"] and cal2.n_inputs == 2
    assert m3["inputs"] == ["c_kpa", "phi_deg", "plate_kpa"] and cal3.n_inputs == 3
    test = table.iloc[40:]
    j = MICRO_NAMES.index("mu_r")

    def mu_r_error(cal, cols: list[str]) -> float:
        xn = cal.x_scaler.transform(test[cols].to_numpy())
        pred = cal.y_scaler.inverse_transform(cal.model.predict(xn))[:, j]
        return float(np.mean(np.abs(pred - test["mu_r"].to_numpy())))

    e2 = mu_r_error(cal2, ["c_kpa", "phi_deg"])
    e3 = mu_r_error(cal3, ["c_kpa", "phi_deg", "plate_kpa"])
    # without the plate mu_r is a guess (uniform over 0.15: mean error about 0.04)
    assert e2 > 0.025 and e3 < 0.4 * e2
    # a query asks for the target's pressure at (c, phi)
    p = target.pressure_kpa(8.0, 33.0)[0]
    xn = cal3.x_scaler.transform([[8.0, 33.0, p]])
    manual = cal3.y_scaler.inverse_transform(np.clip(cal3.model.predict(xn), 0, 1))
    for k in ("kn", "ks"):
        col = MICRO_NAMES.index(k)
        manual[:, col] = 10.0 ** manual[:, col]
    np.testing.assert_allclose(predict_micro(cal3, 8.0, 33.0), manual, rtol=1e-9)
    with pytest.raises(ValueError, match=r"no column \['plate_kpa'\]"):
        fit_svm(table.drop(columns="plate_kpa"), 40, {"n_iter": 2, "cv": 2}, 0, target)
    with pytest.raises(ValueError, match="needs a plate_target"):
        fit_calibration(table[["c_kpa", "phi_deg", "plate_kpa"]], table[list(MICRO_NAMES)])


def _fake_shear(micro, params, seed, device):
    c, phi, _ = _three_macro(micro, seed)
    return {**micro, "c_kpa": c, "phi_deg": phi, "r2": 1.0, "status": "ok"}, None


def _fake_plate(micro, params, seed, device):
    """Stands in for plate_record; reads 40 kPa over the table's map (a bias the fit cannot
    know, which the refinement must mend); the second call fails."""
    _fake_plate.calls += 1
    if _fake_plate.calls == 2:
        return {"plate_kpa": np.nan, "plate_status": "failed", "plate_reason": "blew up"}
    p = _three_macro(micro, seed)[2] + 40.0
    return {"plate_kpa": p, "plate_status": "ok", "plate_reason": ""}


def test_refinement_moves_the_plate_pressure_towards_the_target() -> None:
    table = _table(50, seed=5)
    soils = pd.DataFrame(
        {"soil_id": [1, 2, 3], "c_mean_kpa": [6.8, 9.0, 7.6], "phi_mean_deg": [33.9, 31.0, 32.8]}
    )
    params = {"n_train": 40, "svm": {"n_iter": 8, "cv": 3}, "refine_rounds": 3, "replicates": 1}
    params |= {"refine_step": 1.0, "plate": PLATE}
    _fake_plate.calls = 0
    cal, sets, metrics = refine_calibration(
        table, soils, params, 0, "cpu", shear=_fake_shear, plate=_fake_plate
    )
    assert _fake_plate.calls == 9 and cal.plate_target == PlateTarget.from_params(PLATE)
    # the second plate test failed: its soil is failed in round 1, and keeps its query
    r1 = sets[sets["round"] == 1]
    assert r1["status"].tolist() == ["ok", "failed", "ok"]
    assert r1["reason"].iloc[1] == "plate test: blew up"
    np.testing.assert_allclose(
        sets["plate_target_kpa"],
        PlateTarget().pressure_kpa(sets["c_target_kpa"], sets["phi_target_deg"]),
    )
    assert "max_abs_dplate_kpa" in metrics["rounds"][1]
    first = r1["dplate_kpa"].abs().to_numpy()[[0, 2]]
    last = sets[sets["round"] == 3]["dplate_kpa"].abs().to_numpy()[[0, 2]]
    assert np.all(first > 25.0) and np.all(last < 0.3 * first)
    moved = (
        sets[sets["round"] == 3]["plate_query_kpa"] - sets[sets["round"] == 3]["plate_target_kpa"]
    )
    assert moved.abs().max() > 1.0
    # a model and a config that disagree on the plate are an error
    with pytest.raises(ValueError, match="does not match the calibration model"):
        _shear_soils(
            cal, soils, {"plate": {**PLATE, "enabled": False}}, [[1]] * 3, "cpu", 1, _fake_shear
        )


def test_merge_plates_fails_a_set_whose_plate_failed() -> None:
    shears = pd.DataFrame({"set": [0, 1, 2], "status": ["ok", "ok", "failed"], "reason": ""})
    plates = pd.DataFrame(
        {
            "set": [2, 1, 0],
            "plate_kpa": [1.0, np.nan, 3.0],
            "plate_status": ["ok", "failed", "ok"],
            "plate_reason": ["", "overflow", ""],
        }
    )
    out = merge_plates(shears, plates)
    assert out["status"].tolist() == ["ok", "failed", "failed"]
    assert out["reason"].tolist() == ["", "plate test: overflow", ""]
    assert out["plate_kpa"].iloc[0] == 3.0
    with pytest.raises(ValueError, match=r"no plate record for sets \[2\]"):
        merge_plates(shears, plates.iloc[1:])


QUICK_PLATE = {
    "enabled": True,
    "preset": "quick",
    "overrides": {"radius": 0.04, "length": 0.8, "width": 0.8, "n_particles": 500},
    "width": 0.2,
    "sinkage_m": [0.03, 0.06],
}
MICRO = {"kn": 5e6, "ks": 2.5e6, "bn": 150.0, "bs": 50.0, "mu": 0.3, "mu_r": 0.1, "cohesion": 2e4}


def test_plate_record_on_the_quick_bed_and_its_cli(tmp_path, capsys, monkeypatch) -> None:
    params = validate_section("calibration", {"plate": QUICK_PLATE})
    rec = plate_record(MICRO, params, seed=1, device="cpu")
    assert rec["plate_status"] == "ok" and rec["plate_width_m"] == 0.2
    # at 3-6 cm under a 0.2 m plate a dense bed of 2500 kg/m^3 grains carries far more than
    # the overburden (gamma z about 1 kPa) and less than Vesic's q_ult (~ MPa at 40 deg)
    assert 20.0 < rec["plate_kpa"] < 2000.0
    assert rec["plate_wall_time_s"] > 0 and 0.3 < rec["plate_surface_m"] < 0.6
    # the CLI writes the same record for a design row
    design = pd.DataFrame([{"set": 0, **MICRO}])
    design.to_parquet(tmp_path / "d.parquet")
    args = ["plate", "--design", str(tmp_path / "d.parquet"), "--set", "0", "--seed", "7"]
    args += ["--params", json.dumps({"plate": QUICK_PLATE}), "--device", "cpu"]
    assert main([*args, "--out", str(tmp_path / "p.parquet")]) == 0
    out = pd.read_parquet(tmp_path / "p.parquet")
    assert out["set"].tolist() == [0] and out["plate_status"].tolist() == ["ok"]
    # a set the design does not hold, and bad settings, end before any simulation, with
    # nothing written
    missing = [*args, "--out", str(tmp_path / "none.parquet")]
    missing[missing.index("--set") + 1] = "5"
    assert main(missing) == EXIT_BAD_INPUT
    assert "no micro-parameter set 5" in capsys.readouterr().err
    assert not (tmp_path / "none.parquet").exists()
    bad = {**QUICK_PLATE, "sinkage_m": [0.05, 0.2]}
    args[args.index("--params") + 1] = json.dumps({"plate": bad})
    assert main([*args, "--out", str(tmp_path / "bad.parquet")]) == EXIT_BAD_INPUT
    assert "max_sinkage" in capsys.readouterr().err and not (tmp_path / "bad.parquet").exists()
    # a plate that blows up is recorded as failed, with no pressure
    import gspknn.dem.plate as plate_mod
    from gspknn.dem.solver import DemError

    def boom(self, width, micro=None):
        raise DemError("particle speed 1e9 m/s")

    monkeypatch.setattr(plate_mod.PlateRig, "run", boom)
    failed = plate_record(MICRO, params, seed=1, device="cpu")
    assert failed["plate_status"] == "failed" and np.isnan(failed["plate_kpa"])
    assert "particle speed" in failed["plate_reason"]


def test_calibrate_cli_needs_plates_exactly_when_enabled(tmp_path, capsys) -> None:
    table = _table(20, seed=2)
    records, plates = [], []
    for i, row in table.iterrows():
        rec = row.drop("plate_kpa").to_frame().T.astype({"set": "int64"})
        rec.to_parquet(tmp_path / f"s{i}.parquet")
        records.append(str(tmp_path / f"s{i}.parquet"))
        pl = pd.DataFrame([{"set": int(row["set"]), "plate_kpa": row["plate_kpa"]}])
        pl = pl.assign(plate_status="ok", plate_reason="")
        pl.to_parquet(tmp_path / f"p{i}.parquet")
        plates.append(str(tmp_path / f"p{i}.parquet"))
    cfg = {"n_sets": 20, "n_train": 14, "svm": {"n_iter": 2, "cv": 2}, "plate": PLATE}
    outs = ["--out-table", str(tmp_path / "t.parquet"), "--out-model", str(tmp_path / "m.joblib")]
    outs += ["--out-metrics", str(tmp_path / "m.json"), "--out-figure", str(tmp_path / "f.png")]
    base = ["calibrate", "--records", *records, "--seed", "0", *outs]
    assert main([*base, "--params", json.dumps(cfg)]) == EXIT_BAD_INPUT
    assert "--plates" in capsys.readouterr().err and not (tmp_path / "m.joblib").exists()
    assert main([*base, "--plates", *plates, "--params", json.dumps(cfg)]) == 0
    metrics = json.loads((tmp_path / "m.json").read_text())
    assert metrics["inputs"] == ["c_kpa", "phi_deg", "plate_kpa"]
    assert "plate_kpa" in pd.read_parquet(tmp_path / "t.parquet")
    from gspknn.calibration import load_calibration

    assert load_calibration(tmp_path / "m.joblib").plate_target == PlateTarget()

"""Experiments of paper section V (Fig. 6, Tables II-V, Fig. 7 map, time accounting).

Data: a synthetic smooth v(c, phi, theta) in km/h with noise; weak, steep terrains are
immobilised (v = 0). PSO and networks are tiny so the whole file runs in seconds.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
import rasterio
from affine import Affine

from gspknn.evaluation.experiments import (
    features,
    fig6_protocol,
    fit_final,
    fit_predict,
    predict_map,
    score,
    speed_class_edges,
    table2,
    table3,
    table4,
    table5,
    time_accounting,
    usable_runs,
    wilson_interval,
)
from gspknn.evaluation.maps import CLASS_NODATA, SPEED_NODATA, write_map_geotiffs
from gspknn.evaluation.metrics import cone_index
from gspknn.terrain.raster import GridGeometry

TINY_PKNN = {"hidden_layer_sizes": (16, 16), "n_particles": 8, "pso_iter": 4, "max_iter": 150}
TINY_BPNN = {"hidden_layer_sizes": (16, 16), "max_iter": 150}
TIMING = ["fit_seconds", "predict_seconds"]


def synthetic_speed(c, phi, theta):
    """Smooth v_max (km/h): falls with slope, rises with friction and cohesion; 0 if stuck."""
    raw = 100 * (1 - theta / 35) * (0.5 + 0.5 * np.tanh((phi - 15) / 10))
    return raw * (0.7 + 0.3 * np.tanh((c - 6) / 4)) - 8


def synthetic_sequence(method: str, n: int, seed: int, noise: float = 1.5) -> pd.DataFrame:
    """n terrains: Gaussian soils for ``gaussian``, a uniform box otherwise; slopes 0-30 deg."""
    rng = np.random.default_rng([seed, len(method)])
    if method == "gaussian":
        c = np.clip(rng.normal(10, 2.5, n), 3, 17)
        phi = np.clip(rng.normal(30, 6, n), 10, 50)
    else:
        c, phi = rng.uniform(3, 17, n), rng.uniform(10, 50, n)
    theta = rng.uniform(0, 30, n)
    v = np.maximum(synthetic_speed(c, phi, theta) + rng.normal(0, noise, n), 0.0)
    return pd.DataFrame({"c_kpa": c, "phi_deg": phi, "slope_deg": theta, "v_kmh": v})


def synthetic_design(
    name: str, seq: pd.DataFrame, n: int, failed: tuple[int, ...] = (), prefix: str = "t"
) -> pd.DataFrame:
    """The co-simulation dataset of a design: the first n terrains of ``seq``."""
    method = {"gs": "gaussian", "val": "validation"}.get(name.split("_")[0], name.split("_")[0])
    df = seq.iloc[:n].reset_index(drop=True).copy()
    df.insert(0, "terrain_id", [f"{prefix}{method[:3]}{i:05d}" for i in range(n)])
    df.insert(1, "design", name)
    df.insert(2, "method", method)
    df.insert(3, "rank", np.arange(n))
    df["soil_id"] = pd.array([pd.NA] * n, dtype="Int64")
    df["raster_id"] = pd.array([pd.NA] * n, dtype="Int64")
    df["status"] = np.where(df["v_kmh"] == 0, "immobilised", "ok")
    for i in failed:
        df.loc[i, ["status", "v_kmh"]] = ["failed", np.nan]
    return df


@pytest.fixture(scope="module")
def designs() -> dict[str, pd.DataFrame]:
    out = {}
    for prefix, method in (("gs", "gaussian"), ("random", "random"), ("lhs", "lhs")):
        seq = synthetic_sequence(method, 120, 0)
        for n in (60, 120):
            out[f"{prefix}_{n}"] = synthetic_design(f"{prefix}_{n}", seq, n, failed=(7,))
    val = synthetic_sequence("random", 220, 9)
    out["val_20"] = synthetic_design("val_20", val.iloc[:20], 20, prefix="a")
    out["val_200"] = synthetic_design("val_200", val.iloc[20:], 200, failed=(3,), prefix="b")
    return out


# --------------------------------------------------------------------------------------------
def test_usable_runs_keeps_immobilised_drops_failed():
    df = pd.DataFrame(
        {
            "terrain_id": ["d", "c", "b", "a", "e"],
            "rank": [3, 2, 1, 0, 4],
            "c_kpa": 10.0,
            "phi_deg": 30.0,
            "slope_deg": 5.0,
            "v_kmh": [20.0, 0.0, np.nan, 15.0, np.nan],
            "status": ["ok", "immobilised", "failed", "ok", "timeout"],
        }
    )
    used, n_excluded = usable_runs(df)
    assert n_excluded == 2
    assert used["terrain_id"].tolist() == ["a", "c", "d"]  # by rank, immobilised kept
    assert used["v_kmh"].tolist() == [15.0, 0.0, 20.0]
    bad = df.assign(v_kmh=[20.0, 3.0, np.nan, 15.0, np.nan])
    with pytest.raises(ValueError, match="immobilised"):
        usable_runs(bad)
    with pytest.raises(ValueError, match="lacks column"):
        usable_runs(df.drop(columns="status"))


def test_features_both_input_sets():
    df = pd.DataFrame({"c_kpa": [5.0, 12.0], "phi_deg": [20.0, 35.0], "slope_deg": [3.0, 9.0]})
    np.testing.assert_array_equal(features(df), [[5, 20, 3], [12, 35, 9]])
    ci = features(df, "ci_theta")
    np.testing.assert_allclose(ci[:, 0], cone_index([5.0, 12.0], [20.0, 35.0]))
    np.testing.assert_array_equal(ci[:, 1], [3.0, 9.0])
    with pytest.raises(ValueError, match="unknown inputs"):
        features(df, "c_only")


def test_score_hand_values_and_mape_exclusion():
    edges = speed_class_edges((0, 100), (2, 5))
    s = score(np.array([0.0, 10.0, 20.0, 60.0]), np.array([1.0, 11.0, 18.0, 45.0]), edges)
    assert s["mape_excluded"] == 1
    assert s["MAPE_pct"] == pytest.approx(100 * (0.1 + 0.1 + 0.25) / 3)
    assert s["MSE"] == pytest.approx((1 + 1 + 4 + 225) / 4)
    # 2 classes (edge 50): true 0 0 0 1, predicted 0 0 0 0; 5 classes (edges 20, 40, ...):
    # true 0 0 1 3, predicted 0 0 0 2
    assert s["P_2"] == pytest.approx(0.75)
    assert s["P_5"] == pytest.approx(0.5)
    assert np.isnan(score(np.zeros(3), np.ones(3), edges)["MAPE_pct"])
    assert np.isnan(score(np.array([1.0, 2.0]), np.array([3.0, 3.0]), edges)["R"])


# --------------------------------------------------------------------------------------------
def test_fig6_protocol_shapes_and_determinism(designs):
    data = {k: designs[k] for k in ("gs_60", "gs_120")}
    models = {"pknn": TINY_PKNN, "knn": {}}
    kw = {"class_counts": (2, 5, 7), "speed_range": (0, 110), "repeats": 2}
    a = fig6_protocol(data, models, seed=3, **kw)
    assert len(a.runs) == 2 * 2 * 2 * 3
    assert not a.runs.duplicated(["design", "model", "repeat", "n_classes"]).any()
    assert len(a.table) == 2 * 2 * 3
    assert (a.table["repeats"] == 2).all()
    for d, n_used in (("gs_60", 59), ("gs_120", 119)):  # one failed run each
        r = a.runs[a.runs["design"] == d]
        assert (r["n_used"] == n_used).all() and (r["n_excluded"] == 1).all()
        assert (r["n_train"] == round(0.7 * n_used)).all()
        assert (r["n_train"] + r["n_test"] == n_used).all()
    assert a.runs["accuracy"].between(0, 1).all()
    # all models see the same test terrains in a repeat (paired comparison)
    p = a.predictions
    for (_, _), g in p.groupby(["design", "split"]):
        sets = [frozenset(x["terrain_id"]) for _, x in g.groupby("model")]
        assert len(sets) == 2 and sets[0] == sets[1]
    seen = []
    b = fig6_protocol(data, models, seed=3, on_fit=lambda rec, m: seen.append(rec), **kw)
    assert len(seen) == 2 * 2 * 2  # one record per fit, not per class count
    assert {(r.design, r.model_name, r.split) for r in seen} == set(
        zip(a.runs["design"], a.runs["model"], a.runs["split"], strict=True)
    )
    pd.testing.assert_frame_equal(a.table, b.table)
    pd.testing.assert_frame_equal(a.runs.drop(columns=TIMING), b.runs.drop(columns=TIMING))
    pd.testing.assert_frame_equal(a.predictions, b.predictions)
    # seeds are keyed by design and model names: one design alone gives the same runs
    alone = fig6_protocol({"gs_60": data["gs_60"]}, {"knn": {}}, seed=3, **kw).runs
    sub = a.runs[(a.runs["design"] == "gs_60") & (a.runs["model"] == "knn")]
    pd.testing.assert_frame_equal(
        alone.drop(columns=TIMING), sub.drop(columns=TIMING).reset_index(drop=True)
    )
    c = fig6_protocol(data, models, seed=4, **kw)
    assert not np.array_equal(a.predictions["terrain_id"], c.predictions["terrain_id"])


def test_pknn_beats_constant_predictor(designs):
    seq = synthetic_sequence("gaussian", 300, 5)
    X, y = features(seq), seq["v_kmh"].to_numpy()
    params = {"hidden_layer_sizes": (16, 16), "n_particles": 8, "pso_iter": 8, "max_iter": 250}
    res = fit_predict("pknn", params, X[:200], y[:200], X[200:], seed=0)
    y_test = y[200:]
    constant_mse = np.mean((y_test - y[:200].mean()) ** 2)
    assert np.mean((y_test - res.y_pred) ** 2) < 0.1 * constant_mse
    edges = speed_class_edges((0, 110), (7,))[7]
    assert (
        score(y_test, res.y_pred, {7: edges})["P_7"]
        > score(y_test, np.full(100, y[:200].mean()), {7: edges})["P_7"]
    )
    assert res.fit_seconds > 0


def test_accuracy_decreases_with_more_classes():
    seq = synthetic_sequence("gaussian", 240, 11)
    data = {"gs_240": synthetic_design("gs_240", seq, 240)}
    exp = fig6_protocol(data, {"knn": {}, "svm": {}}, repeats=4, seed=0)
    by_k = exp.runs.groupby("n_classes")["accuracy"].mean()
    assert list(by_k.index) == [2, 5, 7]
    assert by_k[2] > by_k[5] > by_k[7]


def test_table2_is_the_fig6_mean(designs):
    data = {"gs_120": designs["gs_120"]}
    exp = fig6_protocol(data, {"bpnn": TINY_BPNN, "knn": {}}, repeats=3, seed=1)
    t = table2(exp.runs, design="gs_120", models=("bpnn", "knn"), p_classes=5)
    assert t["row"].tolist() == ["BPNN", "Weighted k-NN"]
    r = exp.runs[(exp.runs["model"] == "knn") & (exp.runs["n_classes"] == 5)]
    row = t.set_index("model").loc["knn"]
    assert row["P"] == pytest.approx(r["accuracy"].mean())
    assert row["P_std"] == pytest.approx(r["accuracy"].std(ddof=1))
    assert row["R"] == pytest.approx(r["R"].mean())
    assert row["MSE"] == pytest.approx(r["MSE"].mean())
    assert row["n_splits"] == 3 and row["n_excluded"] == 1
    with pytest.raises(ValueError, match="p_classes"):
        table2(exp.runs, design="gs_120", p_classes=4)


def test_table3_pairs_the_input_sets_on_the_same_folds(designs):
    exp = table3(designs["gs_120"], TINY_PKNN, design="gs_120", cv_folds=4, seed=2)
    assert exp.table["row"].tolist() == ["{CI,theta}", "{c,phi,theta}"]
    assert (exp.table["n_splits"] == 4).all()
    p = exp.predictions
    for _, g in p.groupby("split"):
        a, b = (frozenset(x["terrain_id"]) for _, x in g.groupby("inputs"))
        assert a == b
    for _, g in p.groupby("inputs"):  # k-fold: every usable terrain tested exactly once
        assert g["terrain_id"].is_unique and len(g) == 119


def test_table4_holdout_scores_exactly_val_200(designs):
    names = ("random_120", "lhs_120", "gs_120")
    exp = table4(designs, TINY_PKNN, designs=names, cv_folds=3, seed=0)
    t = exp.table
    assert len(t) == 6
    assert t["row"].tolist()[:3] == ["Random sampling", "LHS", "Gaussian sampling"]
    val_ids = set(usable_runs(designs["val_200"])[0]["terrain_id"])
    assert len(val_ids) == 199
    held = exp.predictions[exp.predictions["evaluation"] == "holdout"]
    for d in names:
        ids = held.loc[held["design"] == d, "terrain_id"]
        assert set(ids) == val_ids and len(ids) == 199
        cv = exp.predictions[
            (exp.predictions["evaluation"] == "cv") & (exp.predictions["design"] == d)
        ]
        assert set(cv["terrain_id"]) == set(usable_runs(designs[d])[0]["terrain_id"])
    ho = t[t["evaluation"] == "holdout"]
    assert (ho["test_design"] == "val_200").all() and (ho["n_test"] == 199).all()
    assert (t.loc[t["evaluation"] == "cv", "n_splits"] == 3).all()


def _hand_design(name: str, v: list[float], prefix: str) -> pd.DataFrame:
    n = len(v)
    return pd.DataFrame(
        {
            "terrain_id": [f"{prefix}{i}" for i in range(n)],
            "design": name,
            "rank": np.arange(n),
            "c_kpa": [5.0, 8.0, 11.0, 14.0, 14.0][:n],
            "phi_deg": [20.0, 25.0, 30.0, 35.0, 35.0][:n],
            "slope_deg": [0.0, 5.0, 10.0, 15.0, 15.0][:n],
            "v_kmh": v,
            "status": ["failed" if np.isnan(x) else "immobilised" if x == 0 else "ok" for x in v],
        }
    )


def test_table5_counts_by_hand():
    # 1-nearest-neighbour: a validation terrain at a training terrain's inputs gets its speed
    data = {
        "gs_4": _hand_design("gs_4", [5.0, 25.0, 45.0, 65.0], "t"),
        "val_a": _hand_design("val_a", [5.0, 35.0, 45.0, 100.0], "a"),
        "val_b": _hand_design("val_b", [0.0, 25.0, 45.0, 65.0, np.nan], "b"),
    }
    exp = table5(
        data,
        {"knn": {"n_neighbors": 1}},
        train_design="gs_4",
        val_designs=("val_a", "val_b"),
        speed_range=(0, 100),
    )
    t = exp.table.set_index(["test_design", "classes"])
    # val_a, predicted 5 25 45 65 against true 5 35 45 100:
    # 2 classes (edge 50): 0 0 0 1 vs 0 0 0 1 -> 0 wrong
    # 5 classes (width 20): 0 1 2 3 vs 0 1 2 4 -> 1 wrong
    # 7 classes (width 14.29): 0 1 3 4 vs 0 2 3 6 -> 2 wrong
    assert [t.loc[("val_a", k), "incorrect"] for k in (2, 5, 7)] == [0, 1, 2]
    assert t.loc[("val_a", 7), "error_pct"] == pytest.approx(50.0)
    lo, hi = wilson_interval(2, 4)
    assert t.loc[("val_a", 7), "ci_low_pct"] == pytest.approx(100 * lo)
    assert t.loc[("val_a", 7), "ci_high_pct"] == pytest.approx(100 * hi)
    # val_b: the immobilised terrain (v = 0) is predicted 5 km/h: class 0 either way;
    # the failed run is left out and counted
    assert [t.loc[("val_b", k), "incorrect"] for k in (2, 5, 7)] == [0, 0, 0]
    assert t.loc[("val_b", 2), "n_test"] == 4 and t.loc[("val_b", 2), "n_excluded"] == 1


def test_final_model_is_the_one_tables_iv_and_v_score(designs):
    exp5 = table5(designs, {"pknn": TINY_PKNN}, train_design="gs_120", seed=7)
    exp4 = table4(designs, TINY_PKNN, designs=("gs_120",), cv_folds=2, seed=7)
    fin = fit_final(designs["gs_120"], "pknn", TINY_PKNN, design="gs_120", seed=7)
    val = usable_runs(designs["val_200"])[0]
    p5 = exp5.predictions.query("test_design == 'val_200'")["v_pred"].to_numpy()
    p4 = exp4.predictions.query("evaluation == 'holdout'")["v_pred"].to_numpy()
    np.testing.assert_allclose(fin.model.predict(features(val)), p5)
    np.testing.assert_allclose(p4, p5)


# --------------------------------------------------------------------------------------------
def test_wilson_interval_hand_values():
    # 10 of 100: the textbook Wilson interval (0.0552, 0.1744)
    lo, hi = wilson_interval(10, 100)
    assert lo == pytest.approx(0.05523, abs=5e-5) and hi == pytest.approx(0.17437, abs=5e-5)
    # 0 of 20: lower 0, upper z^2 / (n + z^2) = 3.8415 / 23.8415
    lo, hi = wilson_interval(0, 20)
    assert lo == 0.0 and hi == pytest.approx(3.841459 / 23.841459, rel=1e-6)
    assert wilson_interval(20, 20)[1] == 1.0
    with pytest.raises(ValueError):
        wilson_interval(3, 2)


def test_time_accounting_hand_numbers():
    t = time_accounting(
        pd.Series([10.0, 20.0, 30.0, np.nan]),
        100,
        surrogate_seconds=40.0,
        others={"lhs": pd.Series([40.0, 40.0])},
    )
    assert t["n_runs"] == 3 and t["n_missing"] == 1
    assert t["campaign_seconds"] == 60.0 and t["mean_seconds_per_run"] == 20.0
    assert t["full_traversal_seconds"] == 2000.0
    assert t["ratio_pct"] == pytest.approx(3.0)
    assert t["ratio_with_surrogate_pct"] == pytest.approx(5.0)
    assert t["saving_vs_lhs_pct"] == pytest.approx(25.0)
    # the paper's 12 %: 660 equal runs against 5490 rasters
    assert time_accounting(pd.Series(np.full(660, 900.0)), 5490)["ratio_pct"] == pytest.approx(
        100 * 660 / 5490
    )
    with pytest.raises(ValueError):
        time_accounting(pd.Series([np.nan]), 10)


def test_predict_map_covers_valid_rasters_and_geotiff_nodata(tmp_path, designs):
    rows, cols = 9, 12
    geom = GridGeometry(rows, cols, Affine(50.0, 0, 4.0e5, 0, -50.0, 3.3e6), "EPSG:32649")
    valid = np.random.default_rng(0).random((rows, cols)) > 0.25
    r, c = np.nonzero(valid)
    rasters = pd.DataFrame(
        {
            "id": r * cols + c,
            "row": r,
            "col": c,
            "x": 0.0,
            "y": 0.0,
            "elevation": 100.0,
            "slope_deg": 2.5 * c,
            "soil_id": 1,
            "c_kpa": 4.0 + r,
            "phi_deg": 15.0 + 3.0 * r,
        }
    )
    fin = fit_final(designs["gs_120"], "knn", {}, design="gs_120")
    edges = speed_class_edges((0, 110), (7,))[7]
    pred, seconds = predict_map(fin.model, rasters, edges=edges)
    assert len(pred) == valid.sum() and seconds >= 0
    assert np.isfinite(pred["v_pred_kmh"]).all() and pred["speed_class"].between(0, 6).all()
    write_map_geotiffs(pred, geom, tmp_path / "cls.tif", tmp_path / "v.tif")
    with rasterio.open(tmp_path / "cls.tif") as src:
        band, nodata = src.read(1), src.nodata
        assert src.crs.to_string() == "EPSG:32649" and src.transform == geom.transform
    assert nodata == CLASS_NODATA
    assert (band[~valid] == CLASS_NODATA).all()
    np.testing.assert_array_equal(band[r, c], pred["speed_class"].to_numpy())
    with rasterio.open(tmp_path / "v.tif") as src:
        speed, nodata = src.read(1), src.nodata
    assert nodata == SPEED_NODATA and (speed[~valid] == SPEED_NODATA).all()
    np.testing.assert_allclose(speed[r, c], pred["v_pred_kmh"], rtol=1e-6)
    # a raster whose inputs are not finite is not predicted and becomes nodata
    broken = rasters.copy()
    broken.loc[0, "c_kpa"] = np.nan
    pred2, _ = predict_map(fin.model, broken, edges=edges)
    assert pred2.loc[0, "speed_class"] == -1 and np.isnan(pred2.loc[0, "v_pred_kmh"])
    write_map_geotiffs(pred2, geom, tmp_path / "cls2.tif", tmp_path / "v2.tif")
    with rasterio.open(tmp_path / "cls2.tif") as src:
        assert src.read(1)[r[0], c[0]] == CLASS_NODATA

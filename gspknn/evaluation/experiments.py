"""The experiments of paper section V: Fig. 6, Tables II-V, the Fig. 7 map and the time accounting.

Pure functions of DataFrames: nothing here reads config or files (the CLI does). Inputs:

* a *design dataset* per design name (``gs_660``, ``random_660``, ``val_200``, ...), the
  co-simulation stage's table with columns ``terrain_id, design, method, rank, c_kpa, phi_deg,
  slope_deg, soil_id, raster_id, v_kmh, status``. Rows with status ``ok`` or ``immobilised``
  (v = 0, a real outcome that stays in training and testing) are used; every other status
  (``failed``, ``timeout``) or a non-finite v is left out and counted (``n_excluded``);
* ``models``: ``{name: constructor params}`` for :func:`gspknn.models.make_model`.

Targets and metrics (section V): every model regresses v (km/h); speed classes come from
binning v into equal-width classes over one configured ``speed_range`` shared by every model
(:func:`gspknn.evaluation.metrics.class_edges`; speeds outside go to the end classes). R is
Pearson's correlation, MSE is in (km/h)^2, MAPE (%) is taken over the test terrains with a
non-zero true speed (immobilised terrains make it undefined; the share left out is reported as
``mape_excluded_pct``), and P, which the paper does not define, is the class accuracy at
``p_classes`` classes (7 by default: Table III says its data are those of Fig. 5(c), the
7-class case).

Seeds: every random choice (split, fold, model initialisation) draws from
``numpy.random.SeedSequence`` keyed by the master seed and by names (design, model, repeat),
never by Python's salted ``hash``; so results depend only on the seed and the data, and all
models of one design see the same splits (paired comparisons). A model's final fit on a whole
design uses the same seed in Table IV's held-out scoring, Table V and the Fig. 7 map
(:func:`fit_final`), so those three report on one and the same network.
"""

from __future__ import annotations

import logging
import math
import re
import tempfile
import time
import zlib
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pandas as pd

from gspknn.evaluation.metrics import (
    class_accuracy,
    class_edges,
    cone_index,
    mape,
    mse,
    n_incorrect,
    pearson_r,
    speed_classes,
)

if TYPE_CHECKING:
    from sklearn.base import BaseEstimator

log = logging.getLogger(__name__)

__all__ = [
    "INPUT_COLUMNS",
    "INPUT_LABELS",
    "METHOD_LABELS",
    "MODEL_LABELS",
    "Experiment",
    "FitRecord",
    "FitResult",
    "dataset_summary",
    "design_size",
    "features",
    "fig6_protocol",
    "fig6_summary",
    "fit_final",
    "fit_predict",
    "mlflow_fit_logger",
    "predict_map",
    "score",
    "speed_class_edges",
    "table2",
    "table3",
    "table4",
    "table5",
    "time_accounting",
    "usable_runs",
    "wilson_interval",
]

USABLE_STATUS = ("ok", "immobilised")
REQUIRED_COLUMNS = ("terrain_id", "c_kpa", "phi_deg", "slope_deg", "v_kmh", "status")
#: Input sets: the paper's {c, phi, theta} and Table III's alternative {CI, theta}.
INPUT_COLUMNS: dict[str, tuple[str, ...]] = {
    "c_phi_theta": ("c_kpa", "phi_deg", "slope_deg"),
    "ci_theta": ("ci_kpa", "slope_deg"),
}
#: Row labels as the paper prints them (Tables II-V), so comparisons join on them.
INPUT_LABELS = {"c_phi_theta": "{c,phi,theta}", "ci_theta": "{CI,theta}"}
MODEL_LABELS = {
    "pknn": "PKNN",
    "bpnn": "BPNN",
    "boosted_trees": "Boosted trees",
    "knn": "Weighted k-NN",
    "svm": "SVM",
}
METHOD_LABELS = {"random": "Random sampling", "lhs": "LHS", "gaussian": "Gaussian sampling"}
_METRICS = ("R", "MAPE_pct", "MSE", "P")

OnFit = Callable[["FitRecord", "BaseEstimator"], None]


# --------------------------------------------------------------------------------------------
# results
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Experiment:
    """What an experiment yields.

    Attributes:
        table: the summary the paper prints (one row per table row).
        runs: one row per fit (split, fold or final fit) and, for Fig. 6, per class count.
        predictions: one row per test terrain and fit: ``terrain_id, v_true, v_pred`` and keys.
    """

    table: pd.DataFrame
    runs: pd.DataFrame
    predictions: pd.DataFrame


@dataclass(frozen=True)
class FitResult:
    """A fitted model, its predictions on the test inputs and the wall times (s)."""

    model: BaseEstimator
    y_pred: np.ndarray
    fit_seconds: float
    predict_seconds: float


@dataclass(frozen=True)
class FitRecord:
    """One training run, as passed to an ``on_fit`` callback (e.g. :func:`mlflow_fit_logger`)."""

    experiment: str
    design: str
    model_name: str
    params: dict[str, Any]
    split: str
    seed: int
    inputs: str
    n_train: int
    n_test: int
    fit_seconds: float
    metrics: dict[str, float] = field(default_factory=dict)


# --------------------------------------------------------------------------------------------
# data, features, seeds, metrics
# --------------------------------------------------------------------------------------------
def usable_runs(dataset: pd.DataFrame) -> tuple[pd.DataFrame, int]:
    """Rows usable for training and testing, in a canonical order, and the number left out.

    Kept: status ``ok`` or ``immobilised`` with a finite v (immobilised: v = 0). Left out and
    counted: any other status or a NaN v. Rows are sorted by ``rank`` (when present) and then
    ``terrain_id``, so results do not depend on the order the rows arrive in.
    """
    missing = [c for c in REQUIRED_COLUMNS if c not in dataset.columns]
    if missing:
        raise ValueError(f"design dataset lacks column(s) {missing}")
    v = pd.to_numeric(dataset["v_kmh"], errors="coerce").to_numpy(dtype=np.float64)
    keep = dataset["status"].isin(USABLE_STATUS).to_numpy() & np.isfinite(v)
    bad = dataset["status"].eq("immobilised").to_numpy() & keep & (v != 0)
    if bad.any():
        raise ValueError(f"{int(bad.sum())} immobilised row(s) have v_kmh != 0")
    out = dataset.loc[keep]
    keys = [k for k in ("rank", "terrain_id") if k in out.columns]
    out = out.sort_values(keys, kind="stable").reset_index(drop=True)
    return out, int((~keep).sum())


def features(
    df: pd.DataFrame, inputs: str = "c_phi_theta", cone_index_params: Mapping | None = None
) -> np.ndarray:
    """Model inputs X of each row: ``[c_kpa, phi_deg, slope_deg]``, or ``[CI, slope_deg]``.

    ``inputs="ci_theta"`` is Table III's alternative, with the cone index from (c, phi) by
    :func:`gspknn.evaluation.metrics.cone_index` (Terzaghi/Vesic bearing capacity of the cone
    tip; ``cone_index_params`` go to it).
    """
    if inputs == "c_phi_theta":
        cols = [df[c].to_numpy(dtype=np.float64) for c in INPUT_COLUMNS[inputs]]
    elif inputs == "ci_theta":
        ci = cone_index(
            df["c_kpa"].to_numpy(dtype=np.float64),
            df["phi_deg"].to_numpy(dtype=np.float64),
            **dict(cone_index_params or {}),
        )
        cols = [ci, df["slope_deg"].to_numpy(dtype=np.float64)]
    else:
        raise ValueError(f"unknown inputs {inputs!r}; expected one of {list(INPUT_COLUMNS)}")
    return np.column_stack(cols)


def speed_class_edges(
    speed_range: Sequence[float], class_counts: Sequence[int]
) -> dict[int, np.ndarray]:
    """Equal-width class edges over ``speed_range`` for every class count, shared by all models."""
    lo, hi = (float(v) for v in speed_range)
    return {int(k): class_edges(lo, hi, int(k)) for k in class_counts}


def design_size(name: str) -> int | None:
    """The nominal size in a design name (``gs_660`` -> 660), None if it has none."""
    m = re.search(r"(\d+)$", name)
    return int(m.group(1)) if m else None


def _design_method(name: str, df: pd.DataFrame) -> str:
    if "method" in df.columns and df["method"].notna().any():
        return str(df["method"].dropna().iloc[0])
    prefix = name.split("_", 1)[0]
    return {"gs": "gaussian", "val": "validation"}.get(prefix, prefix)


def _subseed(seed: int, *keys: object) -> int:
    """A 31-bit seed derived from the master seed and names (stable across processes)."""
    entropy = [int(seed) & 0xFFFFFFFF, *(zlib.crc32(str(k).encode()) for k in keys)]
    return int(np.random.SeedSequence(entropy).generate_state(1)[0] >> 1)


def _final_seed_base(seed: int, design: str) -> int:
    """Split seed of a fit on a whole design; :func:`_run_splits` derives the model's from it."""
    return _subseed(seed, "final", design)


def _final_seed(seed: int, design: str, model_name: str) -> int:
    """Model seed of a fit on a whole design: the same in Table IV, Table V and fit_final."""
    return _subseed(_final_seed_base(seed, design), model_name)


def score(
    v_true: np.ndarray, v_pred: np.ndarray, edges: Mapping[int, np.ndarray]
) -> dict[str, float]:
    """R, MAPE (%), MSE and the class accuracy ``P_<k>`` for each class count k (Tables II-IV).

    MAPE is over the non-zero true speeds (``mape_excluded`` counts the zeros; NaN if all are
    zero); R is NaN when either vector is constant (undefined).
    """
    a = np.asarray(v_true, dtype=np.float64)
    b = np.asarray(v_pred, dtype=np.float64)
    zero = int((a == 0).sum())
    try:
        r = pearson_r(a, b)
    except ValueError:
        r = math.nan
    out: dict[str, float] = {
        "R": r,
        "MAPE_pct": mape(a, b, skip_zero=True) if zero < a.size else math.nan,
        "MSE": mse(a, b),
        "mape_excluded": zero,
    }
    for k, e in edges.items():
        out[f"P_{k}"] = class_accuracy(a, b, e)
    return out


def fit_predict(
    model_name: str,
    model_params: Mapping[str, Any],
    X_train: np.ndarray,
    y_train: np.ndarray,
    X_test: np.ndarray,
    seed: int,
) -> FitResult:
    """Fit ``make_model(model_name, random_state=seed, **model_params)`` and predict ``X_test``."""
    from gspknn.models import make_model  # sklearn and torch: only the jobs that fit load them

    model = make_model(model_name, random_state=seed, **dict(model_params))
    # writable float64 copies: pandas' copy-on-write arrays are read-only, which torch warns on
    X_train, y_train = np.array(X_train, dtype=np.float64), np.array(y_train, dtype=np.float64)
    t0 = time.perf_counter()
    model.fit(X_train, y_train)
    t1 = time.perf_counter()
    y_pred = np.asarray(model.predict(X_test), dtype=np.float64) if len(X_test) else np.empty(0)
    t2 = time.perf_counter()
    if not np.all(np.isfinite(y_pred)):
        raise FloatingPointError(f"model {model_name!r} predicted NaN or infinity")
    return FitResult(model, y_pred, t1 - t0, t2 - t1)


# --------------------------------------------------------------------------------------------
# the shared evaluation loop
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class _Split:
    label: str  # "repeat 3", "fold 2", "all"
    index: int
    train: pd.DataFrame
    test: pd.DataFrame
    seed: int


def _run_splits(
    experiment: str,
    design: str,
    splits: Sequence[_Split],
    models: Mapping[str, Mapping[str, Any]],
    edges: Mapping[int, np.ndarray],
    inputs: str,
    cone_index_params: Mapping | None,
    on_fit: OnFit | None,
) -> tuple[list[dict], list[pd.DataFrame]]:
    """Fit every model on every split; return per-fit metric rows and prediction frames."""
    rows, preds = [], []
    for sp in splits:
        X_tr = features(sp.train, inputs, cone_index_params)
        y_tr = sp.train["v_kmh"].to_numpy(dtype=np.float64)
        X_te = features(sp.test, inputs, cone_index_params)
        y_te = sp.test["v_kmh"].to_numpy(dtype=np.float64)
        for name, params in models.items():
            seed = _subseed(sp.seed, name)
            try:
                res = fit_predict(name, params, X_tr, y_tr, X_te, seed)
            except (ValueError, FloatingPointError) as err:
                raise type(err)(f"{experiment} {design} {name} {sp.label}: {err}") from err
            metrics = score(y_te, res.y_pred, edges)
            row = {
                "design": design,
                "model": name,
                "inputs": inputs,
                "split": sp.label,
                "split_index": sp.index,
                "seed": seed,
                "n_train": len(y_tr),
                "n_test": len(y_te),
                **metrics,
                "fit_seconds": res.fit_seconds,
                "predict_seconds": res.predict_seconds,
            }
            rows.append(row)
            preds.append(
                pd.DataFrame(
                    {
                        "design": design,
                        "model": name,
                        "inputs": inputs,
                        "split": sp.label,
                        "terrain_id": sp.test["terrain_id"].to_numpy(),
                        "v_true": y_te,
                        "v_pred": res.y_pred,
                    }
                )
            )
            log.info(
                "%s %s %s %s: R=%.3f fit %.2f s",
                experiment,
                design,
                name,
                sp.label,
                metrics["R"],
                res.fit_seconds,
            )
            if on_fit is not None:
                on_fit(
                    FitRecord(
                        experiment=experiment,
                        design=design,
                        model_name=name,
                        params=dict(params),
                        split=sp.label,
                        seed=seed,
                        inputs=inputs,
                        n_train=len(y_tr),
                        n_test=len(y_te),
                        fit_seconds=res.fit_seconds,
                        metrics={k: float(v) for k, v in metrics.items()},
                    ),
                    res.model,
                )
    return rows, preds


def _summarise(runs: pd.DataFrame, keys: list[str], p_classes: int) -> pd.DataFrame:
    """Mean and standard deviation (ddof = 1) of R, MAPE, MSE and P over the runs of each key.

    Wall times stay in the runs: a summary depends only on the data and the seed.
    """
    df = runs.assign(P=runs[f"P_{p_classes}"])
    g = df.groupby(keys, sort=False, dropna=False)
    out = g.agg(
        n_splits=("split", "size"),
        n_train=("n_train", "mean"),
        n_test=("n_test", "mean"),
        mape_excluded=("mape_excluded", "sum"),
        n_test_total=("n_test", "sum"),
    )
    for m in _METRICS:
        out[m] = g[m].mean()
        out[f"{m}_std"] = g[m].std(ddof=1)
    out["mape_excluded_pct"] = 100.0 * out["mape_excluded"] / out["n_test_total"]
    out["P_classes"] = int(p_classes)
    out = out.drop(columns=["mape_excluded", "n_test_total"]).reset_index()
    ordered = [*keys, *(x for m in _METRICS for x in (m, f"{m}_std"))]
    return out[ordered + [c for c in out.columns if c not in ordered]]


def _holdout_split(train: pd.DataFrame, test: pd.DataFrame, seed: int, design: str) -> _Split:
    return _Split("all", 0, train, test, _final_seed_base(seed, design))


# --------------------------------------------------------------------------------------------
# Fig. 6 and Table II
# --------------------------------------------------------------------------------------------
def fig6_protocol(
    datasets: Mapping[str, pd.DataFrame],
    models: Mapping[str, Mapping[str, Any]],
    *,
    class_counts: Sequence[int] = (2, 5, 7),
    speed_range: Sequence[float] = (0.0, 110.0),
    train_fraction: float = 0.7,
    repeats: int = 10,
    seed: int = 0,
    inputs: str = "c_phi_theta",
    cone_index_params: Mapping | None = None,
    on_fit: OnFit | None = None,
) -> Experiment:
    """Fig. 6: repeated random train/test splits of every design, every model, every class count.

    For each design and repeat r, one random split (``round(train_fraction * n)`` training
    terrains, the rest for testing) is shared by all models. ``runs`` has one row per design x
    model x repeat x class count with ``accuracy`` (the class accuracy P at ``n_classes``), R,
    MAPE_pct, MSE (the last three do not depend on the class count), sizes and
    ``fit_seconds``; ``table`` is :func:`fig6_summary` of it.
    """
    if not 0 < train_fraction < 1:
        raise ValueError(f"train_fraction must lie in (0, 1), got {train_fraction}")
    if repeats < 1:
        raise ValueError(f"repeats must be >= 1, got {repeats}")
    edges = speed_class_edges(speed_range, class_counts)
    rows, preds = [], []
    for design, raw in datasets.items():
        df, n_excluded = usable_runs(raw)
        n = len(df)
        n_train = int(round(train_fraction * n))
        if n_train < 2 or n - n_train < 1:
            raise ValueError(f"design {design}: {n} usable terrains are too few to split")
        splits = []
        for r in range(repeats):
            s = _subseed(seed, "fig6", design, r)
            perm = np.random.default_rng(s).permutation(n)
            splits.append(
                _Split(f"repeat {r}", r, df.iloc[perm[:n_train]], df.iloc[perm[n_train:]], s)
            )
        r_rows, r_preds = _run_splits(
            "fig6", design, splits, models, edges, inputs, cone_index_params, on_fit
        )
        extra = {
            "method": _design_method(design, df),
            "size": design_size(design) or n,
            "n_used": n,
            "n_excluded": n_excluded,
        }
        rows += [{**row, **extra} for row in r_rows]
        preds += r_preds
    wide = pd.DataFrame(rows)
    long = wide.melt(
        id_vars=[c for c in wide.columns if not c.startswith("P_")],
        value_vars=[f"P_{k}" for k in edges],
        var_name="n_classes",
        value_name="accuracy",
    )
    long["n_classes"] = long["n_classes"].str.removeprefix("P_").astype(int)
    long = long.rename(columns={"split_index": "repeat"})
    lead = ["design", "method", "size", "model", "repeat", "n_classes", "accuracy"]
    long = long[lead + [c for c in long.columns if c not in lead]]
    order = {**{d: i for i, d in enumerate(datasets)}, **{m: i for i, m in enumerate(models)}}
    long = long.sort_values(
        ["size", "design", "model", "repeat", "n_classes"],
        key=lambda s: s.map(order) if s.name in ("design", "model") else s,
        kind="stable",
    )
    runs = long.reset_index(drop=True)
    return Experiment(fig6_summary(runs), runs, pd.concat(preds, ignore_index=True))


def fig6_summary(runs: pd.DataFrame) -> pd.DataFrame:
    """Mean and standard deviation (ddof = 1) of the accuracy per design, model and class count.

    Also the mean R, MAPE and MSE; wall times stay in the runs (a summary is deterministic).
    """
    g = runs.groupby(["design", "method", "size", "model", "n_classes"], sort=False)
    out = g.agg(
        accuracy_mean=("accuracy", "mean"),
        accuracy_std=("accuracy", lambda s: s.std(ddof=1)),
        R_mean=("R", "mean"),
        MAPE_pct_mean=("MAPE_pct", "mean"),
        MSE_mean=("MSE", "mean"),
        repeats=("repeat", "nunique"),
        n_used=("n_used", "first"),
        n_excluded=("n_excluded", "first"),
    ).reset_index()
    return out  # in the order of the runs (sorted by fig6_protocol)


def table2(
    runs: pd.DataFrame,
    *,
    design: str = "gs_660",
    models: Sequence[str] = ("bpnn", "pknn"),
    p_classes: int = 7,
) -> pd.DataFrame:
    """Table II: PKNN against BPNN on the 660-terrain GS design, from :func:`fig6_protocol` runs.

    The paper's Table II rests on the same protocol as Fig. 6 (70/30 splits); here it is the
    mean (and standard deviation) over the Fig. 6 repeats of ``design``, so no model is fitted
    twice. P is the class accuracy at ``p_classes`` classes.
    """
    sel = runs[(runs["design"] == design) & runs["model"].isin(models)]
    if sel.empty:
        raise ValueError(f"table2: no Fig. 6 runs for design {design!r} and models {list(models)}")
    present = set(sel["n_classes"])
    if p_classes not in present:
        raise ValueError(f"table2: p_classes={p_classes} not among the runs' {sorted(present)}")
    wide = sel[sel["n_classes"] == p_classes].rename(columns={"accuracy": f"P_{p_classes}"})
    out = _summarise(wide, ["design", "model"], p_classes)
    out.insert(0, "row", out["model"].map(lambda m: MODEL_LABELS.get(m, m)))
    out["n_excluded"] = sel.groupby("model")["n_excluded"].first().reindex(out["model"]).values
    order = {m: i for i, m in enumerate(models)}
    return out.sort_values("model", key=lambda s: s.map(order)).reset_index(drop=True)


# --------------------------------------------------------------------------------------------
# Tables III and IV: k-fold cross-validation, and held-out scoring
# --------------------------------------------------------------------------------------------
def _cv_splits(df: pd.DataFrame, folds: int, seed: int, design: str) -> list[_Split]:
    from sklearn.model_selection import KFold

    if len(df) < folds:
        raise ValueError(f"design {design}: {len(df)} usable terrains for {folds}-fold CV")
    s = _subseed(seed, "cv", design)
    kf = KFold(n_splits=folds, shuffle=True, random_state=s)
    return [
        _Split(f"fold {i}", i, df.iloc[tr], df.iloc[te], _subseed(s, i))
        for i, (tr, te) in enumerate(kf.split(np.arange(len(df))))
    ]


def table3(
    dataset: pd.DataFrame,
    model_params: Mapping[str, Any],
    *,
    design: str = "gs_660",
    model_name: str = "pknn",
    speed_range: Sequence[float] = (0.0, 110.0),
    p_classes: int = 7,
    cv_folds: int = 10,
    seed: int = 0,
    cone_index_params: Mapping | None = None,
    on_fit: OnFit | None = None,
) -> Experiment:
    """Table III: inputs {CI, theta} against {c, phi, theta}, ``cv_folds``-fold CV with PKNN.

    Both input sets use the same folds (a paired comparison); the table holds the mean and
    standard deviation over folds. CI is :func:`gspknn.evaluation.metrics.cone_index`.
    """
    df, n_excluded = usable_runs(dataset)
    edges = speed_class_edges(speed_range, [p_classes])
    splits = _cv_splits(df, cv_folds, seed, design)
    rows, preds = [], []
    for inputs in ("ci_theta", "c_phi_theta"):
        r, p = _run_splits(
            "table3",
            design,
            splits,
            {model_name: model_params},
            edges,
            inputs,
            cone_index_params,
            on_fit,
        )
        rows += r
        preds += p
    runs = pd.DataFrame(rows)
    table = _summarise(runs, ["design", "model", "inputs"], p_classes)
    table.insert(0, "row", table["inputs"].map(INPUT_LABELS))
    table["n_excluded"] = n_excluded
    return Experiment(table, runs, pd.concat(preds, ignore_index=True))


def table4(
    datasets: Mapping[str, pd.DataFrame],
    model_params: Mapping[str, Any],
    *,
    designs: Sequence[str] = ("random_660", "lhs_660", "gs_660"),
    val_design: str = "val_200",
    model_name: str = "pknn",
    speed_range: Sequence[float] = (0.0, 110.0),
    p_classes: int = 7,
    cv_folds: int = 10,
    seed: int = 0,
    inputs: str = "c_phi_theta",
    cone_index_params: Mapping | None = None,
    on_fit: OnFit | None = None,
) -> Experiment:
    """Table IV: random, LHS and GS designs of equal size; CV inside each, and held-out scoring.

    ``evaluation == "cv"`` rows are the paper's: ``cv_folds``-fold cross-validation inside each
    design. ``evaluation == "holdout"`` rows go beyond the paper: the model fitted on the whole
    design (:func:`fit_final`'s seed) scores the *same* held-out terrains ``val_design`` for
    every design. Cross-validation inside a design concentrated on likely soils flatters
    Gaussian sampling; the shared held-out set is the honest comparison.
    """
    missing = [d for d in (*designs, val_design) if d not in datasets]
    if missing:
        raise ValueError(f"table4: missing design dataset(s) {missing}")
    edges = speed_class_edges(speed_range, [p_classes])
    val, val_excluded = usable_runs(datasets[val_design])
    models = {model_name: model_params}
    tables, runs_all, preds = [], [], []
    for design in designs:
        df, n_excluded = usable_runs(datasets[design])
        method = _design_method(design, df)
        for evaluation, splits in (
            ("cv", _cv_splits(df, cv_folds, seed, design)),
            ("holdout", [_holdout_split(df, val, seed, design)]),
        ):
            r, p = _run_splits(
                "table4", design, splits, models, edges, inputs, cone_index_params, on_fit
            )
            runs = pd.DataFrame(r).assign(evaluation=evaluation, method=method)
            runs["test_design"] = design if evaluation == "cv" else val_design
            summary = _summarise(
                runs, ["design", "method", "model", "evaluation", "test_design"], p_classes
            )
            summary["n_excluded"] = n_excluded + (val_excluded if evaluation == "holdout" else 0)
            tables.append(summary)
            runs_all.append(runs)
            preds += [x.assign(evaluation=evaluation) for x in p]
    table = pd.concat(tables, ignore_index=True)
    table.insert(0, "row", table["method"].map(lambda m: METHOD_LABELS.get(m, m)))
    table = table.sort_values("evaluation", kind="stable").reset_index(drop=True)
    return Experiment(
        table, pd.concat(runs_all, ignore_index=True), pd.concat(preds, ignore_index=True)
    )


# --------------------------------------------------------------------------------------------
# Table V
# --------------------------------------------------------------------------------------------
def wilson_interval(k: int, n: int, confidence: float = 0.95) -> tuple[float, float]:
    """Wilson score interval (Wilson 1927) of a binomial proportion k / n.

    ``(p + z^2/2n -+ z sqrt(p (1 - p)/n + z^2/4n^2)) / (1 + z^2/n)``, z the two-sided normal
    quantile; unlike the Wald interval it stays inside [0, 1] and is not empty at k = 0.
    """
    if n < 1 or not 0 <= k <= n:
        raise ValueError(f"need 0 <= k <= n and n >= 1, got k={k}, n={n}")
    if not 0 < confidence < 1:
        raise ValueError(f"confidence must lie in (0, 1), got {confidence}")
    from scipy.stats import norm

    z = float(norm.ppf(0.5 + confidence / 2))
    p = k / n
    denom = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return max(0.0, centre - half), min(1.0, centre + half)


def table5(
    datasets: Mapping[str, pd.DataFrame],
    models: Mapping[str, Mapping[str, Any]],
    *,
    train_design: str = "gs_660",
    val_designs: Sequence[str] = ("val_20", "val_200"),
    class_counts: Sequence[int] = (2, 5, 7),
    speed_range: Sequence[float] = (0.0, 110.0),
    confidence: float = 0.95,
    seed: int = 0,
    inputs: str = "c_phi_theta",
    cone_index_params: Mapping | None = None,
    on_fit: OnFit | None = None,
) -> Experiment:
    """Table V: train on the whole ``train_design``, count incorrect classes on held-out terrains.

    One row per model x validation design x class count: ``incorrect`` (terrains whose
    predicted class differs from the simulated one), ``n_test``, the validation error
    ``error_pct = 100 incorrect / n_test`` and its Wilson ``confidence`` interval (the paper
    gives none; with 20 terrains it is wide, hence the larger set). Each model is fitted once
    (:func:`fit_final`'s seed) and predicts every validation design.
    """
    missing = [d for d in (train_design, *val_designs) if d not in datasets]
    if missing:
        raise ValueError(f"table5: missing design dataset(s) {missing}")
    edges = speed_class_edges(speed_range, class_counts)
    train, _ = usable_runs(datasets[train_design])
    X_tr = features(train, inputs, cone_index_params)
    y_tr = train["v_kmh"].to_numpy(dtype=np.float64)
    vals = {d: usable_runs(datasets[d]) for d in val_designs}
    rows, runs, preds = [], [], []
    for name, params in models.items():
        seed_m = _final_seed(seed, train_design, name)
        fitted = fit_predict(name, params, X_tr, y_tr, X_tr[:0], seed_m)
        model, fit_s = fitted.model, fitted.fit_seconds
        for vd, (val, n_exc) in vals.items():
            y_te = val["v_kmh"].to_numpy(dtype=np.float64)
            y_hat = np.asarray(model.predict(features(val, inputs, cone_index_params)), float)
            metrics = score(y_te, y_hat, edges)
            runs.append(
                {
                    "design": train_design,
                    "model": name,
                    "test_design": vd,
                    "seed": seed_m,
                    "n_train": len(y_tr),
                    "n_test": len(y_te),
                    "n_excluded": n_exc,
                    **metrics,
                    "fit_seconds": fit_s,
                }
            )
            preds.append(
                pd.DataFrame(
                    {
                        "design": train_design,
                        "model": name,
                        "test_design": vd,
                        "terrain_id": val["terrain_id"].to_numpy(),
                        "v_true": y_te,
                        "v_pred": y_hat,
                    }
                )
            )
            for k, e in edges.items():
                wrong = n_incorrect(y_te, y_hat, e)
                lo, hi = wilson_interval(wrong, len(y_te), confidence)
                rows.append(
                    {
                        "row": MODEL_LABELS.get(name, name),
                        "model": name,
                        "classes": k,
                        "test_design": vd,
                        "n_test": len(y_te),
                        "n_excluded": n_exc,
                        "incorrect": wrong,
                        "error_pct": 100.0 * wrong / len(y_te),
                        "ci_low_pct": 100.0 * lo,
                        "ci_high_pct": 100.0 * hi,
                        "confidence": confidence,
                    }
                )
        if on_fit is not None:
            on_fit(
                FitRecord(
                    "table5",
                    train_design,
                    name,
                    dict(params),
                    "all",
                    seed_m,
                    inputs,
                    len(y_tr),
                    sum(len(v[0]) for v in vals.values()),
                    fit_s,
                    {
                        f"{r['test_design']}_incorrect_{r['classes']}": float(r["incorrect"])
                        for r in rows
                        if r["model"] == name
                    },
                ),
                model,
            )
    return Experiment(pd.DataFrame(rows), pd.DataFrame(runs), pd.concat(preds, ignore_index=True))


# --------------------------------------------------------------------------------------------
# Fig. 7: the final model, the map prediction and the time accounting
# --------------------------------------------------------------------------------------------
def fit_final(
    dataset: pd.DataFrame,
    model_name: str,
    model_params: Mapping[str, Any],
    *,
    design: str = "gs_660",
    seed: int = 0,
    inputs: str = "c_phi_theta",
    cone_index_params: Mapping | None = None,
) -> FitResult:
    """Fit a model on every usable terrain of a design (the Fig. 7 mobility-map model).

    The seed is the one Table IV's held-out rows and Table V use for the same design and model,
    so the map comes from the network those tables score. ``y_pred`` is empty.
    """
    df, _ = usable_runs(dataset)
    X = features(df, inputs, cone_index_params)
    return fit_predict(
        model_name,
        model_params,
        X,
        df["v_kmh"].to_numpy(dtype=np.float64),
        X[:0],
        _final_seed(seed, design, model_name),
    )


def predict_map(
    model: BaseEstimator,
    rasters: pd.DataFrame,
    *,
    edges: np.ndarray,
    inputs: str = "c_phi_theta",
    cone_index_params: Mapping | None = None,
) -> tuple[pd.DataFrame, float]:
    """Fig. 7: speed and class of every raster of the map table; returns (frame, seconds).

    ``rasters`` is the ``rasters.parquet`` table (``id, row, col, x, y, ..., slope_deg, c_kpa,
    phi_deg``). The frame has ``id, row, col, x, y, v_pred_kmh, speed_class``; a raster whose
    inputs are not all finite gets ``v_pred_kmh = NaN`` and ``speed_class = -1`` (a warning is
    logged; the map writer makes them nodata). ``seconds`` times feature construction,
    prediction and binning (the paper's "less than 2 minutes").
    """
    t0 = time.perf_counter()
    X = features(rasters, inputs, cone_index_params) if len(rasters) else np.empty((0, 3))
    ok = np.all(np.isfinite(X), axis=1)
    v = np.full(len(rasters), np.nan)
    cls = np.full(len(rasters), -1, dtype=np.int64)
    if ok.any():
        v[ok] = np.asarray(model.predict(X[ok]), dtype=np.float64)
        cls[ok] = speed_classes(v[ok], edges)
    seconds = time.perf_counter() - t0
    if not ok.all():
        log.warning("predict_map: %d raster(s) with non-finite inputs left out", int((~ok).sum()))
    keep = [c for c in ("id", "row", "col", "x", "y") if c in rasters.columns]
    out = rasters[keep].reset_index(drop=True).copy()
    out["v_pred_kmh"] = v
    out["speed_class"] = cls
    return out, seconds


def time_accounting(
    cosim_wall_seconds: pd.Series,
    n_rasters: int,
    *,
    surrogate_seconds: float = 0.0,
    others: Mapping[str, pd.Series] | None = None,
) -> dict[str, float]:
    """Simulation time of the campaign against simulating every raster (section V-C; paper 12 %).

    ``cosim_wall_seconds``: the wall time of each distinct co-simulation run of the campaign
    being costed (the paper's: the 660 GS terrains; 660 / 5490 = 12 %); NaN entries are dropped
    and counted. The estimate of a full traversal is (mean seconds per run) x ``n_rasters``;
    ``ratio_pct`` = 100 campaign / full. ``surrogate_seconds`` (training plus map prediction)
    is added in ``ratio_with_surrogate_pct``. ``others`` (e.g. ``{"lhs": series}``) adds
    ``<name>_seconds`` and ``saving_vs_<name>_pct`` = 100 (1 - campaign / other).
    """
    s = pd.to_numeric(pd.Series(cosim_wall_seconds), errors="coerce")
    finite = s[np.isfinite(s)]
    if finite.empty:
        raise ValueError("time_accounting: no finite co-simulation wall time")
    if (finite < 0).any():
        raise ValueError("time_accounting: negative wall times")
    if n_rasters < 1:
        raise ValueError(f"n_rasters must be >= 1, got {n_rasters}")
    campaign = float(finite.sum())
    mean = float(finite.mean())
    full = mean * n_rasters
    out = {
        "n_runs": int(finite.size),
        "n_missing": int(s.size - finite.size),
        "campaign_seconds": campaign,
        "campaign_hours": campaign / 3600.0,
        "mean_seconds_per_run": mean,
        "n_rasters": int(n_rasters),
        "full_traversal_seconds": full,
        "full_traversal_hours": full / 3600.0,
        "ratio_pct": 100.0 * campaign / full,
        "saved_hours": (full - campaign) / 3600.0,
        "surrogate_seconds": float(surrogate_seconds),
        "ratio_with_surrogate_pct": 100.0 * (campaign + surrogate_seconds) / full,
    }
    for name, series in (others or {}).items():
        other = pd.to_numeric(pd.Series(series), errors="coerce")
        total = float(other[np.isfinite(other)].sum())
        out[f"{name}_seconds"] = total
        out[f"saving_vs_{name}_pct"] = 100.0 * (1.0 - campaign / total) if total else math.nan
    return out


# --------------------------------------------------------------------------------------------
# MLflow
# --------------------------------------------------------------------------------------------
def mlflow_fit_logger(
    tracking: Mapping[str, Any],
    *,
    dataset_ids: Mapping[str, str] | None = None,
    log_model: bool = True,
) -> OnFit:
    """An ``on_fit`` callback that logs each training run to MLflow via :func:`tracked_run`.

    Per fit: params (model params, experiment, design, split, seed, inputs, sizes), metrics,
    the design's dataset content id (``dataset_ids[design]``), the git commit (tracked_run),
    and, with ``log_model``, the fitted model as a joblib artifact. With tracking disabled
    every call is a no-op.
    """
    from gspknn.tracking import tracked_run

    ids = dict(dataset_ids or {})

    def on_fit(rec: FitRecord, model: BaseEstimator) -> None:
        params = {
            "model": rec.model_name,
            "experiment": rec.experiment,
            "design": rec.design,
            "split": rec.split,
            "seed": rec.seed,
            "inputs": rec.inputs,
            "n_train": rec.n_train,
            "n_test": rec.n_test,
            "model_params": rec.params,
        }
        name = f"{rec.experiment} {rec.design} {rec.model_name} {rec.split}"
        with tracked_run(tracking, name, params=params, dataset_id=ids.get(rec.design)) as run:
            if not run.active:
                return
            finite = {k: v for k, v in rec.metrics.items() if math.isfinite(v)}
            run.log_metrics({**finite, "fit_seconds": rec.fit_seconds})
            if log_model:
                import joblib

                with tempfile.TemporaryDirectory() as tmp:
                    path = Path(tmp) / f"{rec.model_name}.joblib"
                    joblib.dump(model, path)
                    run.log_artifact(path)

    return on_fit


def dataset_summary(datasets: Mapping[str, pd.DataFrame]) -> pd.DataFrame:
    """Per design: rows, usable runs, runs left out (failed, timeout), immobilised, v range."""
    rows = []
    for name, raw in datasets.items():
        df, n_excluded = usable_runs(raw)
        v = df["v_kmh"].to_numpy(dtype=np.float64)
        rows.append(
            {
                "design": name,
                "method": _design_method(name, raw),
                "n_rows": len(raw),
                "n_used": len(df),
                "n_excluded": n_excluded,
                "n_immobilised": int((v == 0).sum()),
                "v_min_kmh": float(v.min()) if v.size else math.nan,
                "v_mean_kmh": float(v.mean()) if v.size else math.nan,
                "v_max_kmh": float(v.max()) if v.size else math.nan,
            }
        )
    return pd.DataFrame(rows)

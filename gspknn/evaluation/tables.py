"""Tables II-V (and the Fig. 6 numbers) as CSV and Markdown, with the paper's numbers beside ours.

The paper's numbers are the project's copy in ``gspknn/evaluation/data/`` of
``../shared/reference/paper_tables.csv`` (Tables II-IV: R, MAPE %, MSE, P) and
``paper_table5.csv`` (Table V: incorrect of 20, validation error %). Our tables come from
:mod:`gspknn.evaluation.experiments`; :func:`comparison` adds ``<metric>_paper`` columns to
them, :func:`markdown` renders one for people, :func:`write_table` writes both files
atomically.

Kinds: ``"II"``, ``"III"``, ``"IV"``, ``"V"`` and ``"fig6"`` (mean +- std accuracy per model,
class count and design size; the paper prints only a figure, so no paper column).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from functools import cache
from pathlib import Path

import numpy as np
import pandas as pd

from gspknn.evaluation.experiments import MODEL_LABELS
from gspknn.io import write_text

__all__ = [
    "KINDS",
    "PAPER_SOURCE",
    "comparison",
    "markdown",
    "markdown_table",
    "paper_table5",
    "paper_tables",
    "table_notes",
    "write_table",
]

DATA = Path(__file__).parent / "data"
PAPER_SOURCE = "../shared/reference/paper_tables.csv and paper_table5.csv"
KINDS = ("II", "III", "IV", "V", "fig6")
TITLES = {
    "II": "Table II. Prediction accuracy of BPNN and PKNN (GS design)",
    "III": "Table III. Prediction accuracy for different input parameters (PKNN, GS design)",
    "IV": "Table IV. Prediction accuracy for different sampling methods (PKNN)",
    "V": "Table V. Validation error vs algorithm and class number",
    "fig6": "Fig. 6. Mean prediction accuracy (%) +- standard deviation on the 30 % test split",
}
_METRICS = ("R", "MAPE_pct", "MSE", "P")
_HEAD = {"R": "R", "MAPE_pct": "MAPE (%)", "MSE": "MSE", "P": "P"}
_DIGITS = {"R": 3, "MAPE_pct": 2, "MSE": 2, "P": 3}


@cache
def _read(name: str) -> pd.DataFrame:
    return pd.read_csv(DATA / name)


def paper_tables() -> pd.DataFrame:
    """The paper's Tables II-IV: columns ``table, row, R, MAPE_pct, MSE, P``."""
    return _read("paper_tables.csv").copy()


def paper_table5() -> pd.DataFrame:
    """The paper's Table V: ``algorithm, classes, incorrect_of_20, validation_error_pct``."""
    return _read("paper_table5.csv").copy()


def comparison(kind: str, ours: pd.DataFrame) -> pd.DataFrame:
    """Our table with the paper's numbers beside it (``<metric>_paper`` columns).

    II-IV join on the row label (``row``: "PKNN", "{c,phi,theta}", "LHS", ...); in Table IV
    only the cross-validation rows have a paper counterpart (the held-out rows are ours).
    Table V joins on algorithm and class count, for the 20-terrain validation set only.
    """
    if kind not in KINDS:
        raise ValueError(f"unknown table kind {kind!r}; expected one of {list(KINDS)}")
    out = ours.copy()
    if kind == "fig6":
        return out
    if kind == "V":
        ref = paper_table5().set_index(["algorithm", "classes"])
        key = pd.MultiIndex.from_arrays([out["row"], out["classes"].astype(int)])
        is20 = out["test_design"].eq("val_20").to_numpy()
        for src, dst in (
            ("incorrect_of_20", "incorrect_paper"),
            ("validation_error_pct", "error_pct_paper"),
        ):
            vals = ref[src].reindex(key).to_numpy(dtype=float)
            out[dst] = np.where(is20, vals, np.nan)
        return out
    ref = paper_tables()
    ref = ref[ref["table"] == kind].set_index("row")
    has = np.ones(len(out), dtype=bool)
    if kind == "IV" and "evaluation" in out.columns:
        has = out["evaluation"].eq("cv").to_numpy()
    for m in _METRICS:
        out[f"{m}_paper"] = np.where(has, out["row"].map(ref[m]).to_numpy(dtype=float), np.nan)
    return out


def _fmt(x: float, digits: int) -> str:
    return "" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{x:.{digits}f}"


def _pm(mean: float, std: float, digits: int) -> str:
    s = _fmt(mean, digits)
    if s and std is not None and not (isinstance(std, float) and math.isnan(std)):
        s += f" ± {std:.{digits}f}"
    return s


def markdown_table(df: pd.DataFrame) -> str:
    """A GitHub-flavoured Markdown table of ``df``'s string cells (no index)."""
    cols = [str(c) for c in df.columns]
    cells = [["" if pd.isna(v) else str(v) for v in row] for row in df.itertuples(index=False)]
    lines = ["| " + " | ".join(cols) + " |", "|" + "|".join("---" for _ in cols) + "|"]
    lines += ["| " + " | ".join(c.replace("|", "\\|") for c in row) + " |" for row in cells]
    return "\n".join(lines) + "\n"


def _display(kind: str, comp: pd.DataFrame) -> pd.DataFrame:
    """The human-readable cells of a comparison table."""
    if kind == "fig6":
        d = comp.assign(
            cell=[
                _pm(100 * m, 100 * s, 1)
                for m, s in zip(comp["accuracy_mean"], comp["accuracy_std"], strict=True)
            ],
            col=[
                f"{k} classes, n = {n}"
                for k, n in zip(comp["n_classes"], comp["size"], strict=True)
            ],
            Model=comp["model"].map(lambda m: MODEL_LABELS.get(m, m)),
        )
        cols = list(
            dict.fromkeys(
                f"{k} classes, n = {n}"
                for k, n in sorted(zip(comp["n_classes"], comp["size"], strict=True))
            )
        )
        wide = d.pivot_table(
            index="Model", columns="col", values="cell", aggfunc="first", sort=False
        )
        return wide.reindex(columns=cols).reset_index()
    if kind == "V":
        return pd.DataFrame(
            {
                "Algorithm": comp["row"],
                "Classes": comp["classes"],
                "Validation set": comp["test_design"],
                "n": comp["n_test"],
                "Incorrect": comp["incorrect"],
                "Error (%)": [_fmt(x, 1) for x in comp["error_pct"]],
                f"{int(round(100 * comp['confidence'].iloc[0]))} % CI (%)": [
                    f"{lo:.1f}-{hi:.1f}"
                    for lo, hi in zip(comp["ci_low_pct"], comp["ci_high_pct"], strict=True)
                ],
                "Paper incorrect (of 20)": [_fmt(x, 0) for x in comp["incorrect_paper"]],
                "Paper error (%)": [_fmt(x, 0) for x in comp["error_pct_paper"]],
            }
        )
    d = {"Row": comp["row"]}
    if "evaluation" in comp.columns:
        cv = comp["evaluation"] == "cv"
        folds = int(comp.loc[cv, "n_splits"].iloc[0]) if cv.any() else 0
        names = {"cv": f"{folds}-fold CV", "holdout": "held-out"}
        d["Evaluation"] = comp["evaluation"].map(lambda e: names.get(e, e))
        d["Test set"] = comp["test_design"]
    for m in _METRICS:
        d[_HEAD[m]] = [
            _pm(a, b, _DIGITS[m]) for a, b in zip(comp[m], comp[f"{m}_std"], strict=True)
        ]
        d[f"paper {_HEAD[m]}"] = [_fmt(x, _DIGITS[m]) for x in comp[f"{m}_paper"]]
    d["n test"] = [f"{x:.0f}" for x in comp["n_test"]]
    return pd.DataFrame(d)


def table_notes(kind: str, comp: pd.DataFrame) -> list[str]:
    """Notes the numbers need: what P is, what MAPE left out, how many runs failed."""
    notes: list[str] = []
    if kind in ("II", "III", "IV"):
        k = int(comp["P_classes"].iloc[0])
        many = sorted({int(x) for x in comp["n_splits"] if x > 1})
        spread = (
            f"Mean ± standard deviation over {', '.join(map(str, many))} train/test splits"
            if many
            else "One train/test split"
        )
        if (comp["n_splits"] == 1).any() and many:
            spread += " (held-out rows: one fit on the whole design)"
        notes.append(
            f"{spread}. P is the class accuracy with {k} equal-width speed classes; MSE in "
            "(km/h)^2; R is Pearson's correlation."
        )
        excl = comp["mape_excluded_pct"].to_numpy(dtype=float)
        if np.any(excl > 0):
            notes.append(
                "MAPE is taken over test terrains with a non-zero simulated speed; terrains "
                f"where the vehicle is immobilised (v = 0) are left out of MAPE only: "
                f"{np.nanmin(excl):.1f}-{np.nanmax(excl):.1f} % of the test terrains."
            )
        else:
            notes.append("MAPE: no test terrain had v = 0, none was left out.")
    if kind == "IV" and "evaluation" in comp.columns and (comp["evaluation"] == "holdout").any():
        test = ", ".join(sorted(set(comp.loc[comp["evaluation"] == "holdout", "test_design"])))
        notes.append(
            f"Held-out rows (beyond the paper): each design's model, fitted on the whole "
            f"design, scored on the same independent random terrains ({test})."
        )
    if kind == "V":
        notes.append(
            "Incorrect: terrains whose predicted speed class differs from the simulated one. "
            "CI: Wilson score interval of the error rate. Paper numbers exist for the "
            "20-terrain set only."
        )
    if "n_excluded" in comp.columns and comp["n_excluded"].fillna(0).to_numpy().sum() > 0:
        n = int(comp["n_excluded"].max())
        notes.append(
            f"Failed co-simulation runs left out (no v_max): up to {n} per table row, "
            "training and test terrains together."
        )
    if kind in ("II", "III", "IV", "V"):
        notes.append(f"Paper numbers: {PAPER_SOURCE} (project copy in gspknn/evaluation/data/).")
    return notes


def markdown(
    kind: str, comp: pd.DataFrame, *, notes: Sequence[str] = (), title: str | None = None
) -> str:
    """A titled Markdown table with its notes (automatic ones first, then ``notes``)."""
    body = markdown_table(_display(kind, comp))
    lines = [f"**{title or TITLES[kind]}**", "", body]
    all_notes = [*table_notes(kind, comp), *notes]
    if all_notes:
        lines += [*(f"- {n}" for n in all_notes), ""]
    return "\n".join(lines)


def write_table(
    kind: str,
    ours: pd.DataFrame,
    csv_path: str | Path,
    md_path: str | Path,
    *,
    notes: Sequence[str] = (),
) -> pd.DataFrame:
    """Write :func:`comparison` of ``ours`` as CSV and Markdown (atomically); return it."""
    comp = comparison(kind, ours)
    write_text(comp.to_csv(index=False, float_format="%.6g", lineterminator="\n"), csv_path)
    write_text(markdown(kind, comp, notes=notes), md_path)
    return comp

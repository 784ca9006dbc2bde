"""``results/report.md``: our Tables II-V and Fig. 6 numbers beside the paper's, with the time
accounting of section V-C, for a reader who knows terramechanics but not this code.

:func:`build_report` only formats what it is given (comparison tables from
:func:`gspknn.evaluation.tables.comparison`, the time accounting dict, settings); every
sentence that states a result is computed from those inputs. The paper's numbers come from
the project's copy of ``../shared/reference/paper_tables.csv`` and ``paper_table5.csv``
(tables) and, for the few quoted from the paper's text, from :data:`PAPER_TEXT`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from gspknn.evaluation.experiments import MODEL_LABELS, wilson_interval
from gspknn.evaluation.tables import PAPER_SOURCE, markdown, markdown_table
from gspknn.io import write_text

__all__ = ["PAPER_TEXT", "build_report", "write_report"]

#: Numbers the paper states in its text (section V), not in a table.
PAPER_TEXT: dict[str, float] = {
    "fig6_pknn_7class_660_accuracy_pct": 96.0,  # V-A: "average prediction accuracy of 96 %"
    "fig6_pknn_7class_660_std_pct_below": 2.0,  # V-A: "standard deviation less than 2 %"
    "campaign_days": 7.0,  # V-C: "approximately 7 days of simulation time"
    "ratio_pct": 12.0,  # V-C: "only 12 % of the simulation time"
    "n_rasters": 5490.0,  # V-C: "all 5490 terrain rasters"
    "map_prediction_s_max": 120.0,  # V-C: "less than 2 minutes"
    "saving_vs_lhs_pct": 11.0,  # V-C: "compared to the LHS-based method ... reduced by 11 %"
}


def _f(x: Any, digits: int = 2) -> str:
    try:
        xf = float(x)
    except (TypeError, ValueError):
        return str(x)
    return "n/a" if math.isnan(xf) else f"{xf:.{digits}f}"


def _signed(x: float, digits: int) -> str:
    return "n/a" if x is None or math.isnan(x) else f"{x:+.{digits}f}"


def _row(comp: pd.DataFrame, label: str, **eq: str) -> pd.Series | None:
    sel = comp["row"] == label
    for k, v in eq.items():
        if k in comp.columns:
            sel &= comp[k] == v
    return None if not sel.any() else comp[sel].iloc[0]


def _difference(comp: pd.DataFrame, better: str, worse: str, what: str, **eq: str) -> str | None:
    """One sentence: metric differences ``better - worse``, ours and the paper's."""
    a, b = _row(comp, better, **eq), _row(comp, worse, **eq)
    if a is None or b is None:
        return None
    parts = []
    for m, name, d in (("R", "R", 3), ("MAPE_pct", "MAPE", 2), ("MSE", "MSE", 2), ("P", "P", 3)):
        ours = float(a[m]) - float(b[m])
        paper = float(a.get(f"{m}_paper", math.nan)) - float(b.get(f"{m}_paper", math.nan))
        unit = " points" if m == "MAPE_pct" else ""
        parts.append(f"{name} {_signed(ours, d)}{unit} (paper {_signed(paper, d)})")
    return f"{what} ({better} minus {worse}): " + ", ".join(parts) + "."


def _ranking(comp: pd.DataFrame, evaluation: str, metric: str = "P") -> str | None:
    d = comp[comp["evaluation"] == evaluation] if "evaluation" in comp.columns else comp
    if d.empty:
        return None
    d = d.sort_values(metric, ascending=False)
    return " > ".join(f"{r} ({_f(v, 3)})" for r, v in zip(d["row"], d[metric], strict=True))


def _section_table(kind: str, comp: pd.DataFrame) -> list[str]:
    lines = [markdown(kind, comp)]
    if kind == "II":
        s = _difference(comp, "PKNN", "BPNN", "Differences")
        if s:
            lines.append(s + "\n")
    elif kind == "III":
        s = _difference(comp, "{c,phi,theta}", "{CI,theta}", "Differences")
        if s:
            lines.append(s + "\n")
    elif kind == "IV":
        paper = comp[comp["evaluation"] == "cv"].sort_values("P_paper", ascending=False)
        cv = _ranking(comp, "cv")
        if cv:
            order = " > ".join(paper["row"]) if paper["P_paper"].notna().any() else "n/a"
            lines.append(
                f"Ranking by P, cross-validation inside each design: {cv}; the paper's: {order}.\n"
            )
        ho = _ranking(comp, "holdout")
        if ho:
            test = ", ".join(sorted(set(comp.loc[comp["evaluation"] == "holdout", "test_design"])))
            lines.append(
                f"Ranking by P on the shared held-out terrains ({test}): {ho}. "
                "Cross-validation scores a design on terrains drawn like its own "
                "training terrains; only the held-out rows compare the designs on "
                "one set of terrains.\n"
            )
    elif kind == "V":
        sentences = []
        for (model, k), g in comp.groupby(["row", "classes"], sort=False):
            p20 = g[g["test_design"] == "val_20"]
            other = g[g["test_design"] != "val_20"]
            if p20.empty or other.empty or math.isnan(float(p20["incorrect_paper"].iloc[0])):
                continue
            wrong, n20 = int(p20["incorrect_paper"].iloc[0]), 20
            conf = float(p20["confidence"].iloc[0])
            plo, phi = wilson_interval(wrong, n20, conf)
            o = other.iloc[0]
            overlap = o["ci_low_pct"] <= 100 * phi and 100 * plo <= o["ci_high_pct"]
            sentences.append(
                f"{model}, {k} classes: paper {wrong} of {n20} ({100 * wrong / n20:.0f} %, "
                f"CI {100 * plo:.1f}-{100 * phi:.1f} %); ours {int(o['incorrect'])} of "
                f"{int(o['n_test'])} on {o['test_design']} ({o['error_pct']:.1f} %, CI "
                f"{o['ci_low_pct']:.1f}-{o['ci_high_pct']:.1f} %): the intervals "
                f"{'overlap' if overlap else 'do not overlap'}"
            )
        if sentences:
            lines.append(
                "Validation error against the paper (Wilson intervals; 20 terrains leave the "
                "paper's error rates uncertain too):\n"
            )
            lines += [f"- {s}." for s in sentences]
            lines.append("")
    return lines


def _fig6_lines(comp: pd.DataFrame) -> list[str]:
    lines = [markdown("fig6", comp)]
    largest = comp["size"].max()
    top_k = comp["n_classes"].max()
    pk = comp[(comp["model"] == "pknn") & (comp["size"] == largest) & (comp["n_classes"] == top_k)]
    if not pk.empty:
        r = pk.iloc[0]
        lines.append(
            f"PKNN, {top_k} classes, {largest} terrains: {100 * r['accuracy_mean']:.1f} % ± "
            f"{100 * r['accuracy_std']:.1f} % (paper, section V-A: "
            f"{PAPER_TEXT['fig6_pknn_7class_660_accuracy_pct']:.0f} %, standard deviation below "
            f"{PAPER_TEXT['fig6_pknn_7class_660_std_pct_below']:.0f} %).\n"
        )
    # the two trends the paper reports
    piv = comp.pivot_table(index=["model", "size"], columns="n_classes", values="accuracy_mean")
    ks = sorted(piv.columns)
    if len(ks) > 1:
        dec = (np.diff(piv[ks].to_numpy(), axis=1) < 0).all(axis=1)
        lines.append(
            f"Accuracy falls as the class count rises ({' -> '.join(map(str, ks))}) for "
            f"{int(dec.sum())} of {dec.size} model x design-size cases (paper: a general "
            "decrease).\n"
        )
    piv = comp.pivot_table(index=["model", "n_classes"], columns="size", values="accuracy_mean")
    ns = sorted(piv.columns)
    if len(ns) > 1:
        inc = piv[ns[-1]] > piv[ns[0]]
        lines.append(
            f"Accuracy at {ns[-1]} terrains exceeds that at {ns[0]} for {int(inc.sum())} of "
            f"{inc.size} model x class-count cases (paper: accuracy generally improves with "
            "data volume).\n"
        )
    return lines


def _time_lines(
    t: Mapping[str, float] | None, map_seconds: float | None, n_map: int | None
) -> list[str]:
    lines = ["## Time accounting (section V-C)", ""]
    if t:
        rows = [
            ("co-simulation runs in the campaign", f"{int(t['n_runs'])}", "660 (GS design)"),
            (
                "campaign simulation time",
                f"{_f(t['campaign_hours'])} h",
                f"about {PAPER_TEXT['campaign_days']:.0f} days",
            ),
            ("mean wall time per run", f"{_f(t['mean_seconds_per_run'], 1)} s", "n/a"),
            ("rasters in the map", f"{int(t['n_rasters'])}", f"{PAPER_TEXT['n_rasters']:.0f}"),
            (
                "estimated time to simulate every raster",
                f"{_f(t['full_traversal_hours'])} h",
                "n/a",
            ),
            (
                "campaign / full traversal",
                f"{_f(t['ratio_pct'], 1)} %",
                f"{PAPER_TEXT['ratio_pct']:.0f} %",
            ),
            ("simulation time saved", f"{_f(t['saved_hours'])} h", "thousands of hours"),
        ]
        if t.get("surrogate_seconds"):
            rows.append(
                (
                    "... including training and map prediction",
                    f"{_f(t['ratio_with_surrogate_pct'], 1)} %",
                    "n/a",
                )
            )
        for key, value in t.items():
            if key.startswith("saving_vs_"):
                name = key.removeprefix("saving_vs_").removesuffix("_pct")
                paper = f"{PAPER_TEXT['saving_vs_lhs_pct']:.0f} %" if name == "lhs" else "n/a"
                rows.append((f"time saved against the {name} campaign", f"{_f(value, 1)} %", paper))
        lines.append(markdown_table(pd.DataFrame(rows, columns=["", "ours", "paper"])))
        lines.append(
            "The full traversal is estimated as the mean wall time per run times the number "
            "of rasters; the ratio is therefore close to runs / rasters unless run times "
            "differ between the sampled terrains and the rest.\n"
        )
        if t.get("n_missing"):
            lines.append(
                f"{int(t['n_missing'])} runs without a recorded wall time were left "
                "out of the sums.\n"
            )
    else:
        lines.append("No co-simulation wall times were given.\n")
    if map_seconds is not None:
        where = f" for {n_map} rasters" if n_map is not None else ""
        lines.append(
            f"Map prediction{where} (Fig. 7): {map_seconds:.3f} s (paper: under "
            f"{PAPER_TEXT['map_prediction_s_max'] / 60:.0f} minutes).\n"
        )
    return lines


def build_report(
    *,
    comparisons: Mapping[str, pd.DataFrame],
    settings: Mapping[str, Any],
    time: Mapping[str, float] | None = None,
    map_seconds: float | None = None,
    n_map_rasters: int | None = None,
    figures: Mapping[str, str] | None = None,
    datasets: pd.DataFrame | None = None,
    notes: Sequence[str] = (),
) -> str:
    """The report's Markdown text.

    Args:
        comparisons: ``{"II": ..., "III": ..., "IV": ..., "V": ..., "fig6": ...}`` from
            :func:`gspknn.evaluation.tables.comparison` (any subset; missing ones are named).
        settings: the evaluation settings used (``speed_range_kmh``, ``class_counts``,
            ``p_classes``, ``train_fraction``, ``repeats``, ``cv_folds``, ``seed``, ...).
        time: :func:`gspknn.evaluation.experiments.time_accounting`'s dict.
        map_seconds, n_map_rasters: the Fig. 7 prediction time and raster count.
        figures: ``{"fig5": "figures/fig5.png", ...}``, paths relative to the report.
        datasets: :func:`gspknn.evaluation.experiments.dataset_summary` of the designs used.
        notes: extra lines for the end (e.g. which simulator produced the data).
    """
    lo, hi = settings.get("speed_range_kmh", (math.nan, math.nan))
    ks = list(settings.get("class_counts", ()))
    out = [
        "# GS-PKNN: our results beside the paper's",
        "",
        "Reproduction of the experiments of section V (Tables II-V, Figs. 5-7). Target: the "
        "maximum attainable speed v_max (km/h) of the vehicle on a terrain of cohesion c (kPa), "
        "friction angle phi (deg) and slope theta (deg), simulated by the co-simulation stage. "
        "Every model regresses v_max; speed classes are equal-width bins of v_max over "
        f"[{_f(lo, 0)}, {_f(hi, 0)}] km/h shared by every model ({', '.join(map(str, ks))} "
        "classes; speeds outside go to the end classes).",
        "",
        "Metrics: R = Pearson correlation of predicted and simulated v_max; MAPE = mean "
        "absolute percentage error over terrains with v_max > 0 (immobilised terrains, "
        "v_max = 0, make it undefined and are left out of MAPE only); MSE in (km/h)^2 (the "
        "paper gives no unit); P = class accuracy, which the paper does not define, here "
        f"with {settings.get('p_classes', 7)} classes. The paper's table numbers are "
        f"{PAPER_SOURCE}.",
        "",
    ]
    if settings:
        out += ["Settings: " + "; ".join(f"{k} = {v}" for k, v in settings.items()) + ".", ""]
    if datasets is not None and not datasets.empty:
        d = datasets.copy()
        for c in ("v_min_kmh", "v_mean_kmh", "v_max_kmh"):
            if c in d.columns:
                d[c] = [_f(x, 1) for x in d[c]]
        out += ["## Data", "", markdown_table(d)]
        if d["n_excluded"].sum() > 0:
            out.append(
                "Runs that failed (or timed out) have no v_max and are left out of "
                "training and testing; immobilised runs (v_max = 0) are kept.\n"
            )
    sections = (
        (
            "fig6",
            "## Fig. 6: accuracy against design size",
            "70/30 train/test splits of each Gaussian-sampling design, repeated; class accuracy.",
        ),
        (
            "II",
            "## Table II: PKNN against BPNN",
            "The Fig. 6 splits of the largest GS design, P and regression metrics.",
        ),
        (
            "III",
            "## Table III: input parameters",
            "{CI, theta} against {c, phi, theta}, PKNN, k-fold cross-validation on the same folds. "
            "CI is the cone index from (c, phi) by the bearing capacity of the cone tip "
            "(Terzaghi's equation with Vesic's factors; gspknn.evaluation.metrics.cone_index).",
        ),
        (
            "IV",
            "## Table IV: sampling methods",
            "Random sampling, LHS and Gaussian sampling of equal size, PKNN.",
        ),
        (
            "V",
            "## Table V: extra validation terrains",
            "Trained on the whole GS design; incorrect class predictions on the 20 extra random "
            "terrains of the paper and on a larger held-out set.",
        ),
    )
    for kind, head, intro in sections:
        out += [head, "", intro, ""]
        if kind not in comparisons:
            out += ["(not computed in this run)", ""]
            continue
        comp = comparisons[kind]
        out += _fig6_lines(comp) if kind == "fig6" else _section_table(kind, comp)
    out += _time_lines(time, map_seconds, n_map_rasters)
    if figures:
        out += ["## Figures", ""]
        captions = {
            "fig5": "Fig. 5: simulated v_max of the GS design by speed class",
            "fig6": "Fig. 6: accuracy against design size",
            "fig7": "Fig. 7: predicted mobility map",
        }
        for key, path in figures.items():
            out += [f"![{captions.get(key, key)}]({path})", ""]
    if notes:
        out += ["## Notes", "", *(f"- {n}" for n in notes), ""]
    labels = ", ".join(f"{k} = {v}" for k, v in MODEL_LABELS.items())
    out += [f"Model names: {labels}.", ""]
    return "\n".join(out)


def write_report(path: str | Path, **kwargs: Any) -> str:
    """Write :func:`build_report` ``(**kwargs)`` to ``path`` atomically; return the text."""
    text = build_report(**kwargs)
    write_text(text, path)
    return text

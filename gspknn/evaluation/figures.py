"""Figures of paper section V as matplotlib :class:`~matplotlib.figure.Figure` objects.

* :func:`fig5`: distribution of the simulated v_max over 2, 5 and 7 speed classes (Fig. 5).
* :func:`fig6`: mean class accuracy against design size with standard-deviation bands, one
  panel per class count, one curve per algorithm (Fig. 6).
* :func:`fig7`: the predicted 7-class mobility map on the raster grid, north up (Fig. 7).

No pyplot state: each function builds its own Figure; save it with :func:`gspknn.io.save_figure`.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pandas as pd
from matplotlib import colormaps
from matplotlib.colors import BoundaryNorm, ListedColormap
from matplotlib.figure import Figure

from gspknn.evaluation.experiments import MODEL_LABELS, speed_class_edges, usable_runs
from gspknn.evaluation.maps import CLASS_NODATA, map_grids
from gspknn.evaluation.metrics import speed_classes
from gspknn.terrain.raster import GridGeometry

__all__ = ["class_colors", "class_labels", "fig5", "fig6", "fig7"]

_CLASS_CMAP = "RdYlGn"  # slowest class red, fastest green


def class_colors(n_classes: int) -> list[tuple[float, float, float, float]]:
    """One colour per speed class, slowest first (red to green)."""
    cmap = colormaps[_CLASS_CMAP]
    return [cmap(x) for x in np.linspace(0.05, 0.95, n_classes)]


def class_labels(edges: np.ndarray) -> list[str]:
    """``"0-15.7"`` style labels (km/h) of the classes between consecutive edges."""
    fmt = "{:.0f}" if np.allclose(edges, np.round(edges)) else "{:.1f}"
    return [f"{fmt.format(a)}-{fmt.format(b)}" for a, b in zip(edges[:-1], edges[1:], strict=True)]


def fig5(
    dataset: pd.DataFrame,
    *,
    class_counts: Sequence[int] = (2, 5, 7),
    speed_range: Sequence[float] = (0.0, 110.0),
    bars: int = 40,
    title: str | None = None,
) -> Figure:
    """Fig. 5: histogram of v_max (usable runs) coloured by class, one panel per class count.

    About ``bars`` bars span the speed range, each class split into whole bars so that bars
    align with the class edges; the number of terrains per class is printed above it. Speeds
    outside ``speed_range`` count in the end classes (as in every metric) and are drawn at the
    range's edge.
    """
    df, n_excluded = usable_runs(dataset)
    v = df["v_kmh"].to_numpy(dtype=np.float64)
    edges_by_k = speed_class_edges(speed_range, class_counts)
    lo, hi = float(speed_range[0]), float(speed_range[1])
    fig = Figure(figsize=(4.6 * len(class_counts), 4.0), layout="constrained")
    axes = np.atleast_1d(fig.subplots(1, len(class_counts), sharey=True))
    v_clip = np.clip(v, lo, hi)
    top = 0.0
    for ax, (k, edges) in zip(axes, edges_by_k.items(), strict=True):
        colors = class_colors(k)
        cls = speed_classes(v, edges)
        sub = max(1, round(bars / k))
        for j in range(k):
            fine = np.linspace(edges[j], edges[j + 1], sub + 1)
            counts, _ = np.histogram(v_clip[cls == j], bins=fine)
            ax.bar(
                fine[:-1],
                counts,
                width=np.diff(fine),
                align="edge",
                color=colors[j],
                edgecolor="white",
                linewidth=0.4,
            )
            top = max(top, float(counts.max(initial=0)))
            ax.annotate(
                f"{int((cls == j).sum())}",
                ((edges[j] + edges[j + 1]) / 2, 0.98),
                xycoords=("data", "axes fraction"),
                ha="center",
                va="top",
                fontsize=9,
            )
        for e in edges[1:-1]:
            ax.axvline(e, color="0.3", linestyle="--", linewidth=0.8)
        ax.set_xlim(lo, hi)
        ax.set_title(f"{k} classes (terrains per class above)")
        ax.set_xlabel("maximum attainable speed v_max (km/h)")
    axes[0].set_ylim(0, top * 1.15 + 1)  # shared by every panel
    axes[0].set_ylabel("number of terrains")
    n_zero = int((v == 0).sum())
    note = f"{len(v)} runs ({n_zero} immobilised, v = 0)"
    if n_excluded:
        note += f"; {n_excluded} failed run{'s' if n_excluded > 1 else ''} left out"
    fig.suptitle(title or f"Simulated mobility by speed class: {note}")
    return fig


def fig6(summary: pd.DataFrame, *, method: str | None = None) -> Figure:
    """Fig. 6: mean accuracy vs design size, +- one standard deviation shaded, per class count.

    ``summary`` is :func:`gspknn.evaluation.experiments.fig6_summary` (or ``Experiment.table``
    of :func:`~gspknn.evaluation.experiments.fig6_protocol`); with several sampling methods in
    it, ``method`` selects one.
    """
    df = summary if method is None else summary[summary["method"] == method]
    if df.empty:
        raise ValueError(f"fig6: no rows (method={method!r})")
    if df["method"].nunique() > 1:
        raise ValueError(f"fig6: several methods {sorted(df['method'].unique())}; pass method=")
    ks = sorted(df["n_classes"].unique())
    models = list(dict.fromkeys(df["model"]))
    fig = Figure(figsize=(4.4 * len(ks), 3.9), layout="constrained")
    axes = np.atleast_1d(fig.subplots(1, len(ks), sharey=True))
    palette = colormaps["tab10"]
    for ax, k, tag in zip(axes, ks, "abcdefghij", strict=False):
        for i, m in enumerate(models):
            d = df[(df["n_classes"] == k) & (df["model"] == m)].sort_values("size")
            x = d["size"].to_numpy(dtype=float)
            mu = d["accuracy_mean"].to_numpy(dtype=float)
            sd = np.nan_to_num(d["accuracy_std"].to_numpy(dtype=float))
            color = palette(i % 10)
            ax.plot(x, 100 * mu, marker="o", color=color, label=MODEL_LABELS.get(m, m))
            ax.fill_between(
                x,
                100 * (mu - sd),
                100 * np.minimum(mu + sd, 1.0),
                color=color,
                alpha=0.18,
                linewidth=0,
            )
        ax.set_title(f"({tag}) {k}-class")
        ax.set_xlabel("number of simulated terrains")
        ax.set_xticks(sorted(df["size"].unique()))
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("mean prediction accuracy (%)")
    axes[-1].legend(loc="lower right", fontsize=8)
    reps = int(df["repeats"].max())
    fig.suptitle(f"Accuracy on the 30 % test split, mean +- std over {reps} repeats")
    return fig


def fig7(
    predictions: pd.DataFrame,
    geometry: GridGeometry,
    *,
    edges: np.ndarray,
    title: str | None = None,
) -> Figure:
    """Fig. 7: the predicted speed-class map on the raster grid, north up; nodata in grey.

    ``predictions`` is :func:`gspknn.evaluation.experiments.predict_map`'s frame and ``edges``
    the class edges it was binned with.
    """
    classes, _ = map_grids(predictions, geometry)
    n = len(edges) - 1
    t = geometry.transform
    if t.b != 0 or t.d != 0:
        raise ValueError("fig7: rotated raster transforms are not supported")
    grid = classes.astype(float)
    grid[classes == CLASS_NODATA] = np.nan
    if t.e > 0:  # row 0 is the southern edge: flip so that north is up
        grid = grid[::-1]
    if t.a < 0:
        grid = grid[:, ::-1]
    xs = sorted((t.c, t.c + t.a * geometry.cols))
    ys = sorted((t.f, t.f + t.e * geometry.rows))
    cmap = ListedColormap(class_colors(n)).with_extremes(bad="0.85")
    aspect = "equal"
    if geometry.geographic:  # degrees: stretch x by cos(latitude) so the map is not distorted
        aspect = 1.0 / max(np.cos(np.deg2rad(np.mean(ys))), 1e-6)
    fig = Figure(figsize=(9.0, 6.0), layout="constrained")
    ax = fig.subplots()
    im = ax.imshow(
        np.ma.masked_invalid(grid),
        extent=(xs[0], xs[1], ys[0], ys[1]),
        origin="upper",
        cmap=cmap,
        norm=BoundaryNorm(np.arange(-0.5, n + 0.5), n),
        interpolation="nearest",
        aspect=aspect,
    )
    cb = fig.colorbar(im, ax=ax, ticks=np.arange(n), shrink=0.85)
    cb.ax.set_yticklabels(class_labels(np.asarray(edges, dtype=float)))
    cb.set_label("predicted v_max class (km/h)")
    unit = "deg" if geometry.geographic else "m"
    ax.set_xlabel(f"x ({unit})")
    ax.set_ylabel(f"y ({unit})")
    valid = int((classes != CLASS_NODATA).sum())
    ax.set_title(title or f"Mobility map, {n} classes: {valid} rasters predicted (north up)")
    ax.annotate(
        "N", (0.97, 0.95), xycoords="axes fraction", ha="center", fontsize=12, fontweight="bold"
    )
    ax.annotate(
        "",
        (0.97, 0.94),
        (0.97, 0.86),
        xycoords="axes fraction",
        arrowprops={"arrowstyle": "-|>", "color": "black"},
    )
    return fig

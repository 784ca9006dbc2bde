"""Preview figure of a terrain map: shaded elevation, slope and soil zones."""

from __future__ import annotations

import numpy as np
from matplotlib import colormaps
from matplotlib.colors import LightSource, ListedColormap
from matplotlib.figure import Figure

from gspknn.terrain import TerrainMap


def plot_terrain(tmap: TerrainMap) -> Figure:
    """Three panels on the map grid (north up): elevation with hillshade, slope, soil ID."""
    g = tmap.geometry
    t = g.transform
    extent = (t.c, t.c + t.a * g.cols, t.f + t.e * g.rows, t.f)
    unit = "deg" if g.geographic else "m"
    fig = Figure(figsize=(15, 4.6), layout="constrained")
    axes = fig.subplots(1, 3, sharex=True, sharey=True)
    elev = np.where(tmap.valid, tmap.elevation, np.nan)
    dx, dy = g.cell_sizes_m()
    shade = LightSource(azdeg=315, altdeg=45).hillshade(
        np.nan_to_num(elev, nan=float(np.nanmean(elev))), dx=float(dx.mean()), dy=float(dy.mean())
    )
    im = axes[0].imshow(elev, extent=extent, cmap="terrain")
    axes[0].imshow(shade, extent=extent, cmap="gray", alpha=0.35)
    fig.colorbar(im, ax=axes[0], label="elevation (m)", shrink=0.8)
    slope = np.where(tmap.valid, tmap.slope_deg, np.nan)
    im = axes[1].imshow(
        slope, extent=extent, cmap="magma_r", vmin=0, vmax=max(35.0, np.nanmax(slope))
    )
    axes[1].contour(
        slope, levels=[30.0], colors="cyan", linewidths=0.6, extent=extent, origin="upper"
    )
    fig.colorbar(im, ax=axes[1], label="slope (deg); cyan: 30 deg", shrink=0.8)
    ids = np.unique(tmap.soil_id[tmap.valid])
    soil = np.where(tmap.valid, np.searchsorted(ids, tmap.soil_id), np.nan)
    base = colormaps["tab10" if len(ids) <= 10 else "tab20"]
    cmap = ListedColormap([base(i % base.N) for i in range(len(ids))])
    im = axes[2].imshow(
        soil, extent=extent, cmap=cmap, vmin=-0.5, vmax=len(ids) - 0.5, interpolation="nearest"
    )
    cb = fig.colorbar(im, ax=axes[2], ticks=np.arange(len(ids)), shrink=0.8, label="soil ID")
    cb.ax.set_yticklabels([str(i) for i in ids])
    for ax, title in zip(axes, ("elevation", "slope (Horn)", "soil zones"), strict=True):
        ax.set_title(title)
        ax.set_xlabel(f"x ({unit})")
    axes[0].set_ylabel(f"y ({unit})")
    n = int(tmap.valid.sum())
    fig.suptitle(f"{tmap.source} terrain: {g.rows} x {g.cols} rasters ({n} valid)")
    return fig

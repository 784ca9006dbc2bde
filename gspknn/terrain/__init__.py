"""Terrain stage (paper section II, Fig. 1a): the raster map M_x with slope, soil ID, c and phi.

``build_terrain`` turns a validated ``terrain`` config section into a :class:`TerrainMap`;
``rasters_frame`` flattens it into one row per valid raster, the table every later stage reads.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd
from affine import Affine
from numpy.typing import NDArray

from gspknn.io import InputError
from gspknn.terrain.raster import (
    SOIL_NODATA,
    GridGeometry,
    load_jacksboro,
    read_geotiff_pair,
)
from gspknn.terrain.slope import horn_slope_deg

log = logging.getLogger(__name__)

# independent random streams of the terrain stage, derived from the master seed
_STREAM_ELEVATION, _STREAM_ZONES, _STREAM_C, _STREAM_PHI = 11, 12, 13, 14

RASTER_COLUMNS = (
    "id",
    "row",
    "col",
    "x",
    "y",
    "elevation",
    "slope_deg",
    "soil_id",
    "c_kpa",
    "phi_deg",
)


@dataclass(frozen=True)
class TerrainMap:
    """Gridded attributes of every raster; NaN (or SOIL_NODATA) marks nodata cells."""

    geometry: GridGeometry
    elevation: NDArray[np.float64]
    slope_deg: NDArray[np.float64]
    soil_id: NDArray[np.int64]
    c_kpa: NDArray[np.float64]
    phi_deg: NDArray[np.float64]
    source: str

    @property
    def valid(self) -> NDArray[np.bool_]:
        return ~np.isnan(self.elevation) & (self.soil_id != SOIL_NODATA)


def _rng(seed: int, stream: int) -> np.random.Generator:
    return np.random.default_rng([seed, stream])


def _synthetic_grid(p: dict[str, Any], seed: int) -> tuple[NDArray, GridGeometry]:
    # scipy.stats and ndimage load here, not with the package (jobs that read a map skip them)
    from gspknn.terrain.synthetic import scale_relief, spectral_surface

    rows, cols, h = p["rows"], p["cols"], p["cell_size_m"]
    x0, y0 = p["origin_xy"]
    geom = GridGeometry(rows, cols, Affine(h, 0.0, x0, 0.0, -h, y0), p["crs"])
    unit = spectral_surface(rows, cols, p["spectral_exponent"], _rng(seed, _STREAM_ELEVATION))
    dx, dy = geom.cell_sizes_m()
    s = scale_relief(unit, dx, dy, p["slope_quantile"], p["slope_at_quantile_deg"])
    return p["base_elevation_m"] + s * (unit - unit.min()), geom


def build_terrain(params: dict[str, Any], soil_table: pd.DataFrame, seed: int) -> TerrainMap:
    """Build the map for ``params`` (the validated ``terrain`` config section)."""
    from gspknn.terrain.synthetic import correlated_field, draw_soil_parameters, soil_zones

    source = params["source"]
    table_ids = soil_table["soil_id"].to_numpy()
    if source == "synthetic":
        elevation, geom = _synthetic_grid(params["synthetic"], seed)
        soil = None
    elif source == "jacksboro":
        elevation, geom = load_jacksboro(params["jacksboro"]["block"])
        soil = None
    elif source == "geotiff":
        g = params["geotiff"]
        elevation, soil, geom = read_geotiff_pair(g["elevation"], g["soil_id"])
    else:  # the schema's enum stops this earlier
        raise InputError(f"terrain.source: unknown source {source!r}")

    shape = (geom.rows, geom.cols)
    cell = geom.mean_cell_size_m()
    if soil is None:
        soil = soil_zones(
            shape, table_ids, params["soil_correlation_m"] / cell, _rng(seed, _STREAM_ZONES)
        )
    else:
        present = set(np.unique(soil[soil != SOIL_NODATA]).tolist())
        unknown = sorted(present - set(table_ids.tolist()))
        if unknown:
            raise InputError(
                f"soil-ID raster {params['geotiff']['soil_id']}: soil ID(s) {unknown} are not "
                f"in the soil table {params['soil_table']} (which has {sorted(table_ids)})"
            )

    length = params["parameter_correlation_m"] / cell
    z_c = correlated_field(shape, length, _rng(seed, _STREAM_C))
    z_phi = correlated_field(shape, length, _rng(seed, _STREAM_PHI))
    c, phi = draw_soil_parameters(soil, soil_table, z_c, z_phi)

    dx, dy = geom.cell_sizes_m()
    slope = horn_slope_deg(elevation, dx, dy)
    tmap = TerrainMap(geom, elevation, slope, soil, c, phi, source)
    n_invalid = int((~tmap.valid).sum())
    log.info(
        "terrain %s: %d x %d rasters, %d valid, %d nodata (excluded); mean cell %.1f m",
        source,
        geom.rows,
        geom.cols,
        int(tmap.valid.sum()),
        n_invalid,
        cell,
    )
    if not tmap.valid.any():
        raise InputError("terrain: no raster has both elevation and soil ID")
    return tmap


def rasters_frame(tmap: TerrainMap) -> pd.DataFrame:
    """One row per valid raster, columns ``RASTER_COLUMNS``; ``id`` = row * cols + col."""
    rows, cols = np.nonzero(tmap.valid)
    x, y = tmap.geometry.centres()
    return pd.DataFrame(
        {
            "id": (rows * tmap.geometry.cols + cols).astype(np.int64),
            "row": rows.astype(np.int32),
            "col": cols.astype(np.int32),
            "x": x[rows, cols],
            "y": y[rows, cols],
            "elevation": tmap.elevation[rows, cols],
            "slope_deg": tmap.slope_deg[rows, cols],
            "soil_id": tmap.soil_id[rows, cols].astype(np.int64),
            "c_kpa": tmap.c_kpa[rows, cols],
            "phi_deg": tmap.phi_deg[rows, cols],
        },
        columns=list(RASTER_COLUMNS),
    )


def terrain_from_frame(df: pd.DataFrame, meta: dict[str, str]) -> TerrainMap:
    """Rebuild the gridded map from :func:`rasters_frame`'s table and :func:`grid_metadata`."""
    try:
        rows, cols = int(meta["gspknn.rows"]), int(meta["gspknn.cols"])
        transform = Affine(*(float(v) for v in meta["gspknn.transform"].split(",")))
        geom = GridGeometry(rows, cols, transform, meta["gspknn.crs"])
        source = meta["gspknn.source"]
    except (KeyError, ValueError) as exc:
        raise InputError(f"raster table lacks its grid metadata ({exc})") from exc
    r, c = df["row"].to_numpy(), df["col"].to_numpy()

    def grid(col: str, fill: float | int, dtype: type) -> NDArray:
        out = np.full((rows, cols), fill, dtype=dtype)
        out[r, c] = df[col].to_numpy()
        return out

    return TerrainMap(
        geom,
        grid("elevation", np.nan, float),
        grid("slope_deg", np.nan, float),
        grid("soil_id", SOIL_NODATA, np.int64),
        grid("c_kpa", np.nan, float),
        grid("phi_deg", np.nan, float),
        source,
    )


def grid_metadata(tmap: TerrainMap) -> dict[str, str]:
    """Geometry stored with the raster table so later stages can map values back to the grid."""
    g = tmap.geometry
    return {
        "gspknn.source": tmap.source,
        "gspknn.rows": str(g.rows),
        "gspknn.cols": str(g.cols),
        "gspknn.transform": ",".join(repr(v) for v in tuple(g.transform)[:6]),
        "gspknn.crs": g.crs,
    }

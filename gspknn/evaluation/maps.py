"""The global mobility map of paper Fig. 7 as rasters: speed class and speed per map cell.

:func:`map_grids` places :func:`gspknn.evaluation.experiments.predict_map`'s per-raster rows
back on the map grid; :func:`write_map_geotiffs` writes the class-index and speed bands as
GeoTIFFs with the map's CRS and transform. Cells that are not valid rasters, and rasters that
could not be predicted, are nodata.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from gspknn.terrain.raster import GridGeometry, write_geotiff

__all__ = ["CLASS_NODATA", "SPEED_NODATA", "map_grids", "write_map_geotiffs"]

CLASS_NODATA = 255  # uint8 class index: 0 .. n_classes - 1, slowest class first
SPEED_NODATA = -9999.0  # float32 km/h


def map_grids(
    predictions: pd.DataFrame, geometry: GridGeometry
) -> tuple[NDArray[np.uint8], NDArray[np.float32]]:
    """Class-index (uint8) and speed (float32, km/h) grids of shape ``(rows, cols)``.

    ``predictions`` needs ``row, col, v_pred_kmh, speed_class``; cells without a row, with a
    NaN speed or a negative class hold :data:`CLASS_NODATA` / :data:`SPEED_NODATA`.
    """
    r = predictions["row"].to_numpy(dtype=np.int64)
    c = predictions["col"].to_numpy(dtype=np.int64)
    if r.size and (
        r.min() < 0 or c.min() < 0 or r.max() >= geometry.rows or c.max() >= geometry.cols
    ):
        raise ValueError(
            f"prediction rows/cols fall outside the {geometry.rows} x {geometry.cols} grid"
        )
    if pd.Index(r * geometry.cols + c).has_duplicates:
        raise ValueError("predictions hold more than one row for a map cell")
    v = predictions["v_pred_kmh"].to_numpy(dtype=np.float64)
    k = predictions["speed_class"].to_numpy(dtype=np.int64)
    if np.any(k >= CLASS_NODATA):
        raise ValueError(f"speed classes must be < {CLASS_NODATA}")
    ok = np.isfinite(v) & (k >= 0)
    classes = np.full((geometry.rows, geometry.cols), CLASS_NODATA, dtype=np.uint8)
    speed = np.full((geometry.rows, geometry.cols), SPEED_NODATA, dtype=np.float32)
    classes[r[ok], c[ok]] = k[ok].astype(np.uint8)
    speed[r[ok], c[ok]] = v[ok].astype(np.float32)
    return classes, speed


def write_map_geotiffs(
    predictions: pd.DataFrame,
    geometry: GridGeometry,
    class_path: str | Path,
    speed_path: str | Path,
) -> None:
    """Write the Fig. 7 map: class index (uint8, nodata 255) and speed (float32, nodata -9999)."""
    classes, speed = map_grids(predictions, geometry)
    write_geotiff(class_path, classes, geometry, CLASS_NODATA)
    write_geotiff(speed_path, speed, geometry, SPEED_NODATA)

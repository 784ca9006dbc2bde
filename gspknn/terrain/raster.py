"""Raster grids: the map's geometry, GeoTIFF reading and writing (rasterio), the Jacksboro DEM."""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import rasterio
from affine import Affine
from numpy.typing import NDArray
from rasterio.crs import CRS

from gspknn.io import InputError, atomic_path
from gspknn.terrain.slope import geographic_cell_sizes

log = logging.getLogger(__name__)

SOIL_NODATA = -9999


@dataclass(frozen=True)
class GridGeometry:
    """Shape, affine transform (upper-left origin) and CRS of a raster map."""

    rows: int
    cols: int
    transform: Affine
    crs: str

    @property
    def geographic(self) -> bool:
        return bool(CRS.from_user_input(self.crs).is_geographic)

    def centres(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """x and y of every cell centre, each of shape (rows, cols), in the grid's CRS."""
        cols, rows = np.meshgrid(np.arange(self.cols) + 0.5, np.arange(self.rows) + 0.5)
        t = self.transform
        return t.a * cols + t.b * rows + t.c, t.d * cols + t.e * rows + t.f

    def cell_sizes_m(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Metric cell sizes (dx, dy), one per row (they vary with latitude on degree grids)."""
        t = self.transform
        if t.b != 0 or t.d != 0:
            raise InputError("rotated raster transforms are not supported")
        if self.geographic:
            _, y = self.centres()
            return geographic_cell_sizes(y[:, 0], t.a, t.e)
        return np.full(self.rows, abs(t.a)), np.full(self.rows, abs(t.e))

    def mean_cell_size_m(self) -> float:
        dx, dy = self.cell_sizes_m()
        return float(np.sqrt(np.mean(dx) * np.mean(dy)))


def read_band(path: str | Path, what: str) -> tuple[NDArray[np.float64], GridGeometry, int]:
    """Read band 1 of a GeoTIFF as float with NaN for nodata; returns (data, geometry, n_nodata).

    Cells equal to the declared nodata value are nodata. NaN cells in a raster whose nodata
    value is not NaN are an error: they would silently pass for data.
    """
    p = Path(path)
    if not p.is_file():
        raise InputError(f"{what} raster {p}: file not found")
    try:
        with rasterio.open(p) as src:
            if src.crs is None:
                raise InputError(f"{what} raster {p}: GeoTIFF has no CRS (assign one first)")
            band = src.read(1).astype(float)
            nodata = src.nodata
            geom = GridGeometry(src.height, src.width, src.transform, src.crs.to_string())
    except rasterio.errors.RasterioIOError as exc:
        raise InputError(f"{what} raster {p}: not a readable GeoTIFF ({exc})") from exc
    mask = np.zeros(band.shape, dtype=bool)
    if nodata is not None:
        mask = np.isnan(band) if np.isnan(nodata) else band == nodata
    stray_nan = np.isnan(band) & ~mask
    if stray_nan.any():
        raise InputError(
            f"{what} raster {p}: {int(stray_nan.sum())} NaN cells but the nodata value is "
            f"{nodata}; declare nodata=nan or fill them"
        )
    band[mask] = np.nan
    n_nodata = int(mask.sum())
    if n_nodata == band.size:
        raise InputError(f"{what} raster {p}: every cell is nodata")
    return band, geom, n_nodata


def read_geotiff_pair(
    elevation_path: str | Path, soil_path: str | Path
) -> tuple[NDArray[np.float64], NDArray[np.int64], GridGeometry]:
    """Read elevation and soil-ID GeoTIFFs that must share shape, transform and CRS."""
    elev, geom, n_elev = read_band(elevation_path, "elevation")
    soil_f, geom_s, n_soil = read_band(soil_path, "soil-ID")
    if (geom.rows, geom.cols) != (geom_s.rows, geom_s.cols):
        raise InputError(
            f"elevation raster {elevation_path} has shape {(geom.rows, geom.cols)} but soil-ID "
            f"raster {soil_path} has {(geom_s.rows, geom_s.cols)}: they must share one grid"
        )
    if not geom.transform.almost_equals(geom_s.transform, precision=1e-9):
        raise InputError(
            f"elevation raster {elevation_path} and soil-ID raster {soil_path} have different "
            f"transforms ({tuple(geom.transform)[:6]} vs {tuple(geom_s.transform)[:6]})"
        )
    if CRS.from_user_input(geom.crs) != CRS.from_user_input(geom_s.crs):
        raise InputError(
            f"elevation raster {elevation_path} ({geom.crs}) and soil-ID raster {soil_path} "
            f"({geom_s.crs}) have different CRSs"
        )
    valid = ~np.isnan(soil_f)
    if np.any(soil_f[valid] != np.round(soil_f[valid])):
        raise InputError(f"soil-ID raster {soil_path}: soil IDs must be integers")
    soil = np.where(valid, np.nan_to_num(soil_f, nan=SOIL_NODATA), SOIL_NODATA).astype(np.int64)
    log.info("nodata cells: %d in elevation, %d in soil ID", n_elev, n_soil)
    return elev, soil, geom


def load_jacksboro(block: int) -> tuple[NDArray[np.float64], GridGeometry]:
    """The USGS 3 arc-second DEM of the Jacksboro fault (Tennessee) that matplotlib ships.

    Source cells are aggregated ``block`` x ``block`` by their mean elevation (a remainder of
    rows or columns is dropped). Row 0 is the northern edge; the grid is WGS84 degrees.
    """
    from matplotlib import cbook

    dem = cbook.get_sample_data("jacksboro_fault_dem.npz")
    z = np.asarray(dem["elevation"], dtype=float)
    dx, dy = float(dem["dx"]), float(dem["dy"])
    west = float(dem["xmin"])
    north = max(float(dem["ymin"]), float(dem["ymax"]))  # the file labels its north edge ymin
    rows, cols = (z.shape[0] // block), (z.shape[1] // block)
    if rows < 3 or cols < 3:
        raise InputError(f"terrain.jacksboro.block={block} leaves fewer than 3 x 3 rasters")
    z = z[: rows * block, : cols * block].reshape(rows, block, cols, block).mean(axis=(1, 3))
    transform = Affine(dx * block, 0.0, west, 0.0, -dy * block, north)
    return z, GridGeometry(rows, cols, transform, "EPSG:4326")


def write_geotiff(path: str | Path, data: NDArray, geom: GridGeometry, nodata: float | int) -> None:
    """Write one band with the grid's CRS and transform, atomically (DEFLATE-compressed)."""
    with atomic_path(path) as tmp:
        profile = {
            "driver": "GTiff",
            "height": geom.rows,
            "width": geom.cols,
            "count": 1,
            "dtype": data.dtype.name,
            "crs": CRS.from_user_input(geom.crs),
            "transform": geom.transform,
            "nodata": nodata,
            "compress": "deflate",
        }
        with rasterio.open(tmp, "w", **profile) as dst:
            dst.write(data, 1)

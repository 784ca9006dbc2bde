"""Terrain sources: synthetic map statistics, the Jacksboro DEM, and the user's GeoTIFFs."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
import rasterio
from affine import Affine

from gspknn.config import validate_section
from gspknn.io import InputError
from gspknn.terrain import build_terrain, rasters_frame, terrain_from_frame
from gspknn.terrain.soils import read_soil_table
from tests.conftest import REPO, load_config

TABLE = REPO / "config" / "soils_table1.csv"


@pytest.fixture(scope="module")
def synthetic():
    cfg = load_config()
    return build_terrain(cfg["terrain"], read_soil_table(TABLE), cfg["seed"])


def test_synthetic_map_matches_the_paper(synthetic) -> None:
    df = rasters_frame(synthetic)
    assert len(df) == 5490
    assert df["id"].is_unique
    area = 5490 * 234.0**2 / 1e6
    assert area == pytest.approx(300.6, abs=0.1)
    # slopes span 0-30 degrees and beyond
    assert df["slope_deg"].min() < 1.0
    assert df["slope_deg"].quantile(0.9) == pytest.approx(24.0, abs=0.01)
    assert (df["slope_deg"] > 30).sum() > 20
    # five soil zones, each with the Table I statistics
    table = read_soil_table(TABLE).set_index("soil_id")
    assert sorted(df["soil_id"].unique()) == [1, 2, 3, 4, 5]
    for sid, g in df.groupby("soil_id"):
        assert len(g) > 300
        row = table.loc[sid]
        # spatially correlated fields have fewer effective samples: a loose but real bound
        assert g["c_kpa"].mean() == pytest.approx(row.c_mean_kpa, abs=0.5 * row.c_std_kpa)
        assert g["phi_deg"].mean() == pytest.approx(row.phi_mean_deg, abs=0.5 * row.phi_std_deg)
        assert g["c_kpa"].std() == pytest.approx(row.c_std_kpa, rel=0.4)
    assert (df["c_kpa"] >= 0).all() and df["phi_deg"].between(0, 90).all()


def test_synthetic_fields_are_spatially_correlated(synthetic) -> None:
    c = synthetic.c_kpa
    same = synthetic.soil_id[:, 1:] == synthetic.soil_id[:, :-1]
    a, b = c[:, 1:][same], c[:, :-1][same]
    assert np.corrcoef(a, b)[0, 1] > 0.6  # neighbours 234 m apart, correlation length 800 m
    soil = synthetic.soil_id
    assert (soil[:, 1:] == soil[:, :-1]).mean() > 0.85  # zones are contiguous


def test_seed_changes_the_map_and_same_seed_repeats_it(synthetic) -> None:
    cfg = load_config()
    again = build_terrain(cfg["terrain"], read_soil_table(TABLE), cfg["seed"])
    np.testing.assert_array_equal(again.elevation, synthetic.elevation)
    np.testing.assert_array_equal(again.c_kpa, synthetic.c_kpa)
    other = build_terrain(cfg["terrain"], read_soil_table(TABLE), cfg["seed"] + 1)
    assert not np.allclose(other.elevation, synthetic.elevation)


def test_frame_round_trip(synthetic) -> None:
    from gspknn.terrain import grid_metadata

    back = terrain_from_frame(rasters_frame(synthetic), grid_metadata(synthetic))
    np.testing.assert_array_equal(back.slope_deg, synthetic.slope_deg)
    np.testing.assert_array_equal(back.soil_id, synthetic.soil_id)
    assert back.geometry == synthetic.geometry


def test_jacksboro_is_geographic_with_metric_slopes() -> None:
    params = validate_section("terrain", {"source": "jacksboro", "soil_table": str(TABLE)})
    tmap = build_terrain(params, read_soil_table(TABLE), 1)
    g = tmap.geometry
    assert g.geographic and (g.rows, g.cols) == (114, 134)
    dx, dy = g.cell_sizes_m()
    # 9 arc-seconds at 36.6 N: about 223 m east-west and 278 m north-south
    assert dx.mean() == pytest.approx(223.5, rel=0.01)
    assert dy.mean() == pytest.approx(277.5, rel=0.01)
    s = rasters_frame(tmap)["slope_deg"]
    assert 0.0 <= s.min() < 2.0 and 15.0 < s.max() < 50.0  # Appalachian ridges


# --- GeoTIFF source and its bad inputs ----------------------------------------------------


def _write(path, data, transform, crs="EPSG:32617", nodata=None):
    profile = {
        "driver": "GTiff",
        "height": data.shape[0],
        "width": data.shape[1],
        "count": 1,
        "dtype": data.dtype.name,
        "transform": transform,
        "nodata": nodata,
    }
    if crs:
        profile["crs"] = crs
    with rasterio.open(path, "w", **profile) as dst:
        dst.write(data, 1)
    return path


T = Affine(30.0, 0.0, 400000.0, 0.0, -30.0, 4000000.0)


def _params(elev, soil):
    return validate_section(
        "terrain",
        {
            "source": "geotiff",
            "soil_table": str(TABLE),
            "geotiff": {"elevation": str(elev), "soil_id": str(soil)},
        },
    )


def _plane(rows=6, cols=8):
    x = np.arange(cols) * 30.0
    return np.tile(100.0 + np.tan(np.radians(10.0)) * x, (rows, 1)).astype(np.float32)


def test_geotiff_source_respects_nodata(tmp_path) -> None:
    elev = _plane()
    elev[2, 3] = -9999.0
    soil = np.full(elev.shape, 2, dtype=np.int16)
    soil[0, 0] = 0
    e = _write(tmp_path / "e.tif", elev, T, nodata=-9999.0)
    s = _write(tmp_path / "s.tif", soil, T, nodata=0)
    tmap = build_terrain(_params(e, s), read_soil_table(TABLE), 3)
    df = rasters_frame(tmap)
    assert len(df) == 48 - 2
    assert not ((df["row"] == 2) & (df["col"] == 3)).any()
    # interior cells away from the hole keep the plane's 10 degrees
    inner = df[(df["row"] == 4) & (df["col"].between(1, 6))]
    np.testing.assert_allclose(inner["slope_deg"], 10.0, atol=1e-4)
    assert set(df["soil_id"]) == {2}


def test_geotiff_unknown_soil_id(tmp_path) -> None:
    soil = np.full((6, 8), 2, dtype=np.int16)
    soil[1, 1] = 9
    e = _write(tmp_path / "e.tif", _plane(), T)
    s = _write(tmp_path / "s.tif", soil, T)
    with pytest.raises(InputError, match=r"soil ID\(s\) \[9\] are not in the soil table"):
        build_terrain(_params(e, s), read_soil_table(TABLE), 3)


@pytest.mark.parametrize(
    "case, match",
    [
        ("all_nodata", "every cell is nodata"),
        ("nan_cells", "NaN cells but the nodata value"),
        ("no_crs", "has no CRS"),
        ("shape", "must share one grid"),
        ("transform", "different transforms"),
        ("crs_mismatch", "different CRSs"),
        ("missing", "file not found"),
    ],
)
def test_geotiff_bad_inputs(tmp_path, case, match) -> None:
    elev, soil = _plane(), np.full((6, 8), 1, dtype=np.int16)
    e_kw: dict = {}
    s_kw: dict = {}
    s_data = soil
    if case == "all_nodata":
        elev[:] = -1.0
        e_kw["nodata"] = -1.0
    elif case == "nan_cells":
        elev[0, 0] = np.nan
        e_kw["nodata"] = -9999.0
    elif case == "no_crs":
        e_kw["crs"] = None
    elif case == "shape":
        s_data = np.ones((5, 8), dtype=np.int16)
    elif case == "transform":
        s_kw["transform"] = Affine(30.0, 0.0, 400030.0, 0.0, -30.0, 4000000.0)
    elif case == "crs_mismatch":
        s_kw["crs"] = "EPSG:32618"
    e = _write(tmp_path / "e.tif", elev, e_kw.pop("transform", T), **e_kw)
    s = _write(tmp_path / "s.tif", s_data, s_kw.pop("transform", T), **s_kw)
    if case == "missing":
        e = tmp_path / "absent.tif"
    with pytest.raises(InputError, match=match) as err:
        build_terrain(_params(e, s), read_soil_table(TABLE), 3)
    assert str(tmp_path) in str(err.value)  # names the file


@pytest.mark.parametrize(
    "edit, match",
    [
        (lambda df: df.assign(c_std_kpa=[-1.2, 2.1, 1.5, 2.0, 1.9]), "c_std_kpa must be > 0"),
        (lambda df: df.drop(columns="phi_std_deg"), "missing column"),
        (lambda df: pd.concat([df, df.iloc[[0]]]), "duplicate soil_id"),
        (lambda df: df.assign(phi_mean_deg=["x", 31, 32.8, 20, 18.4]), "line 2: column phi_mean"),
    ],
)
def test_bad_soil_table(tmp_path, edit, match) -> None:
    bad = tmp_path / "soils.csv"
    edit(pd.read_csv(TABLE)).to_csv(bad, index=False)
    with pytest.raises(InputError, match=match) as err:
        read_soil_table(bad)
    assert str(bad) in str(err.value)

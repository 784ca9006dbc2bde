"""Gaussian sampling (eqs. 2-5), nested designs, LHS stratification, validation disjointness."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from gspknn.sampling import design_names, gaussian_density, gs_weights, sample_designs
from gspknn.sampling.designs import sliced_lhs, terrain_id
from gspknn.sampling.gaussian import apportion, fit_soil_gaussians, weighted_order, weyl_slopes
from gspknn.terrain import build_terrain, rasters_frame
from gspknn.terrain.soils import read_soil_table
from tests.conftest import REPO, load_config


@pytest.fixture(scope="module")
def rasters() -> pd.DataFrame:
    cfg = load_config()
    tmap = build_terrain(
        cfg["terrain"], read_soil_table(REPO / cfg["terrain"]["soil_table"]), cfg["seed"]
    )
    return rasters_frame(tmap)


@pytest.fixture(scope="module")
def designs(rasters) -> dict[str, pd.DataFrame]:
    cfg = load_config()
    return sample_designs(rasters, cfg["sampling"], cfg["cosim"], cfg["seed"])


def test_density_is_eq3_by_hand() -> None:
    # soil 1 of Table I: mu_c 6.8, sigma_c 1.2, mu_phi 33.9, sigma_phi 5.2; at c 8.0, phi 30.0
    # u^2 = (1.2 / 1.2)^2 + (-3.9 / 5.2)^2 = 1 + 0.5625 = 1.5625
    # f = exp(-0.78125) / (2 pi * 1.2 * 5.2) = 0.4578334 / 39.207076 = 0.01167731
    f = gaussian_density(8.0, 30.0, 6.8, 1.2, 33.9, 5.2)
    assert f == pytest.approx(0.01167731, rel=1e-6)


def test_weights_normalised_within_soil_by_hand() -> None:
    df = pd.DataFrame(
        {
            "id": [0, 1, 2, 3, 4],
            "soil_id": [1, 1, 1, 2, 2],
            "c_kpa": [1.0, 2.0, 3.0, 10.0, 12.0],
            "phi_deg": [30.0, 30.0, 30.0, 20.0, 20.0],
        }
    )
    fits = fit_soil_gaussians(df)
    # soil 1: mean c 2, std 1 (ddof 1); phi has no spread -> no Gaussian for soil 1
    assert fits["soil_id"].tolist() == []
    df.loc[[0, 1, 2], "phi_deg"] = [29.0, 30.0, 31.0]
    df.loc[[3, 4], "phi_deg"] = [19.0, 21.0]
    fits = fit_soil_gaussians(df).set_index("soil_id")
    assert fits.loc[1, "c_std_kpa"] == pytest.approx(1.0)
    assert fits.loc[2, "c_std_kpa"] == pytest.approx(math.sqrt(2.0))
    w = gs_weights(df, fits.reset_index())
    # soil 1: u^2 = 2, 0, 2 -> densities proportional to e^-1, 1, e^-1
    e = math.exp(-1.0)
    np.testing.assert_allclose(w[:3], [e / (1 + 2 * e), 1 / (1 + 2 * e), e / (1 + 2 * e)])
    # soil 2: symmetric about its mean -> equal weights
    np.testing.assert_allclose(w[3:], [0.5, 0.5])


def test_weighted_order_first_draw_follows_weights() -> None:
    w = np.array([0.1, 0.2, 0.7, 0.0])
    rng = np.random.default_rng(3)
    firsts = np.array([weighted_order(w, rng)[0] for _ in range(20000)])
    freq = np.bincount(firsts, minlength=4) / firsts.size
    np.testing.assert_allclose(freq, w, atol=0.015)
    assert weighted_order(w, rng)[-1] == 3  # zero weight comes last


def test_apportion_every_prefix_is_proportional() -> None:
    shares = np.array([0.4, 0.3, 0.2, 0.1])
    labels = apportion(shares, [1000] * 4, 500)
    for k in range(1, 501):
        counts = np.bincount(labels[:k], minlength=4)
        assert np.all(np.abs(counts - shares * k) < 1.0 + 1e-9)


def test_weyl_slopes_cover_range_evenly_for_every_size() -> None:
    s = weyl_slopes(660, 0.0, 30.0, np.random.default_rng(0))
    for n in (220, 440, 660):
        pts = np.sort(s[:n])
        gaps = np.diff(np.concatenate([pts, [pts[0] + 30.0]]))
        assert pts.min() >= 0.0 and pts.max() < 30.0
        assert gaps.max() < 2.62 * 30.0 / n
        assert len(np.unique(np.round(gaps, 9))) <= 3  # three-gap theorem


def test_design_names() -> None:
    names = design_names(
        {"methods": ["gaussian", "lhs"], "sizes": [10, 20], "validation_sizes": [5]}
    )
    assert names == ["gs_10", "gs_20", "lhs_10", "lhs_20", "val_5"]


@pytest.mark.parametrize("prefix", ["gs", "random", "lhs", "val"])
def test_designs_are_nested(designs, prefix) -> None:
    sizes = sorted(int(k.split("_")[1]) for k in designs if k.startswith(prefix + "_"))
    for small, large in zip(sizes, sizes[1:], strict=False):
        a = designs[f"{prefix}_{small}"]["terrain_id"].tolist()
        b = designs[f"{prefix}_{large}"]["terrain_id"].tolist()
        assert b[:small] == a


def test_lhs_stratification(designs) -> None:
    lo = np.array([3.0, 10.0, 0.0])
    hi = np.array([17.0, 50.0, 30.0])
    for n in (220, 660):  # the slice size and the full sliced design are exact LHS
        x = designs[f"lhs_{n}"][["c_kpa", "phi_deg", "slope_deg"]].to_numpy()
        strata = np.floor((x - lo) / (hi - lo) * n).astype(int)
        for d in range(3):
            assert sorted(strata[:, d]) == list(range(n))
    x = designs["lhs_440"][["c_kpa", "phi_deg", "slope_deg"]].to_numpy()
    coarse = np.floor((x - lo) / (hi - lo) * 220).astype(int)
    for d in range(3):  # two points in each of the 220 coarse strata
        assert np.all(np.bincount(coarse[:, d], minlength=220) == 2)


def test_sliced_lhs_generic_sizes() -> None:
    u = sliced_lhs([6, 9], 2, np.random.default_rng(1))  # gcd 3, three slices
    assert u.shape == (9, 2)
    for d in range(2):
        assert sorted(np.floor(u[:, d] * 9).astype(int)) == list(range(9))
        assert sorted(np.floor(u[:3, d] * 3).astype(int)) == [0, 1, 2]


def test_gaussian_sampling_prefers_probable_soils(designs, rasters) -> None:
    fits = fit_soil_gaussians(rasters).set_index("soil_id")
    f = fits.loc[rasters["soil_id"]]
    u2_all = (
        (rasters["c_kpa"].to_numpy() - f["c_mean_kpa"].to_numpy()) / f["c_std_kpa"].to_numpy()
    ) ** 2 + (
        (rasters["phi_deg"].to_numpy() - f["phi_mean_deg"].to_numpy()) / f["phi_std_deg"].to_numpy()
    ) ** 2
    gs = designs["gs_660"]
    chosen = rasters.set_index("id").loc[gs["raster_id"].astype(int)]
    u2_gs = u2_all[chosen.index.to_numpy()]
    # E[u^2] is 2 for the map (chi-square, 2 dof); density weighting halves it (E = 1)
    assert u2_all.mean() == pytest.approx(2.0, rel=0.15)
    assert u2_gs.mean() < 0.7 * u2_all.mean()
    # soils in proportion to their share of the map
    share = rasters["soil_id"].value_counts(normalize=True)
    got = gs["soil_id"].value_counts(normalize=True)
    for sid in share.index:
        assert abs(got[sid] - share[sid]) < 2.0 / 660
    # the soil parameters are the rasters' own
    np.testing.assert_allclose(gs["c_kpa"].to_numpy(), chosen["c_kpa"].to_numpy())
    assert gs["slope_deg"].between(0.0, 30.0).all()


def test_validation_disjoint_from_training(designs) -> None:
    train = pd.concat([d for k, d in designs.items() if not k.startswith("val_")])
    val = designs["val_200"]
    assert not set(val["terrain_id"]) & set(train["terrain_id"])
    assert not set(val["raster_id"].dropna()) & set(train["raster_id"].dropna())
    assert designs["val_20"]["terrain_id"].tolist() == val["terrain_id"].tolist()[:20]
    assert val["slope_deg"].between(0.0, 30.0).all()


def test_terrain_id_is_content_addressed() -> None:
    sim = {"terrain": "dem", "settings": {}}
    a = terrain_id(7.6, 32.8, 12.0, sim)
    assert a == terrain_id(7.6, 32.8, 12.0 * (1 + 1e-14), sim)  # float noise
    assert a != terrain_id(7.6, 32.8, 12.001, sim)
    assert a != terrain_id(7.6, 32.8, 12.0, {"terrain": "bekker", "settings": {}})
    assert a.startswith("t") and len(a) == 17


def test_ids_shared_across_designs_and_method_columns(designs) -> None:
    gs = designs["gs_660"]
    assert list(gs.columns) == [
        "terrain_id",
        "design",
        "method",
        "rank",
        "c_kpa",
        "phi_deg",
        "slope_deg",
        "soil_id",
        "raster_id",
    ]
    assert (gs["method"] == "gaussian").all() and gs["rank"].tolist() == list(range(660))
    assert designs["lhs_660"]["soil_id"].isna().all()


def test_validation_pool_too_small_is_a_clear_error(rasters) -> None:
    cfg = load_config()
    cfg["sampling"]["validation_sizes"] = [len(rasters)]
    with pytest.raises(ValueError, match="sampling.validation_sizes"):
        sample_designs(rasters, cfg["sampling"], cfg["cosim"], cfg["seed"])


def test_validation_picks_stay_put_when_the_pool_changes(rasters) -> None:
    from gspknn.sampling.designs import validation_sequence

    cfg = load_config()["sampling"]
    first = validation_sequence(rasters, 20, set(), cfg, 5)["raster_id"].tolist()
    second = validation_sequence(rasters, 20, {first[3]}, cfg, 5)["raster_id"].tolist()
    assert second[:19] == [r for r in first if r != first[3]]
    assert second[19] not in first


def test_terrain_id_changes_with_the_simulator_version(monkeypatch) -> None:
    import gspknn.sampling.ids as ids_module

    sim = {"terrain": "bekker", "settings": {}}
    before = terrain_id(7.6, 32.8, 12.0, sim)
    monkeypatch.setattr(ids_module, "SIMULATOR_VERSION", "next")
    assert terrain_id(7.6, 32.8, 12.0, sim) != before


def test_the_dem_terrain_version_reruns_dem_runs_only(monkeypatch) -> None:
    import gspknn.sampling.ids as ids_module

    dem = {"terrain": "dem", "settings": {}, "dem": {}}
    bekker = {"terrain": "bekker", "settings": {}, "dem": {}}
    a, b = terrain_id(7.6, 32.8, 12.0, dem), terrain_id(7.6, 32.8, 12.0, bekker)
    monkeypatch.setattr(ids_module, "DEM_TERRAIN_VERSION", "next")
    assert terrain_id(7.6, 32.8, 12.0, dem) != a
    assert terrain_id(7.6, 32.8, 12.0, bekker) == b


def test_dem_ids_follow_the_dem_defaults_and_bekker_ids_do_not(monkeypatch) -> None:
    """A DEM run's id covers its DEM settings with their defaults resolved: writing out a
    default keeps the id, and a changed default (a protocol change) gives new DEM ids, while
    the ids of Bekker-Wong runs ignore the DEM section altogether."""
    import dataclasses

    import gspknn.cosim.dem_terrain as dem_terrain

    dem = {"terrain": "dem", "settings": {}, "dem": {}}
    bekker = {"terrain": "bekker", "settings": {}, "dem": {}}
    a, b = terrain_id(7.6, 32.8, 12.0, dem), terrain_id(7.6, 32.8, 12.0, bekker)
    explicit = {**dem, "dem": {"warm_start_cap": 3.0}}
    assert terrain_id(7.6, 32.8, 12.0, explicit) == a
    assert terrain_id(7.6, 32.8, 12.0, {**dem, "dem": {"warm_start_cap": 5.0}}) != a
    new_default = dataclasses.make_dataclass(
        "DemTerrainSettings",
        [("warm_start_cap", float | None, dataclasses.field(default=None))],
        bases=(dem_terrain.DemTerrainSettings,),
        frozen=True,
    )
    monkeypatch.setattr(dem_terrain, "DemTerrainSettings", new_default)
    assert terrain_id(7.6, 32.8, 12.0, dem) != a
    assert terrain_id(7.6, 32.8, 12.0, bekker) == b


def test_dem_terrain_ids_do_not_load_the_simulators():
    """The Snakefile computes DEM terrain ids when it is parsed (a dry run included): that must
    not load Pinocchio or Warp, the co-simulation jobs' own imports."""
    import subprocess
    import sys

    code = (
        "import sys\n"
        "from gspknn.sampling.designs import terrain_id\n"
        "import gspknn.cosim\n"
        "a = terrain_id(7.6, 32.8, 12.0, {'terrain': 'dem', 'dem': {}})\n"
        "b = terrain_id(7.6, 32.8, 12.0, {'terrain': 'dem', 'dem': {'radius': 0.02}})\n"
        "assert a == b, (a, b)\n"
        "print(sorted(m for m in ('pinocchio', 'warp', 'torch') if m in sys.modules))\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, check=True
    )
    assert out.stdout.strip() == "[]", out.stdout + out.stderr

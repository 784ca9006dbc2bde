"""Config validation: both shipped configs pass; bad values fail naming the field."""

from __future__ import annotations

import copy

import pytest

from gspknn.config import ConfigError, canonical_json, validate_config, validate_section
from tests.conftest import load_config


def test_shipped_configs_validate(default_config, quick_config) -> None:
    assert default_config["sampling"]["sizes"] == [220, 440, 660]
    assert quick_config["sampling"]["sizes"] == [4, 8]
    s = default_config["terrain"]["synthetic"]
    assert s["rows"] * s["cols"] == 5490
    assert s["rows"] * s["cols"] * s["cell_size_m"] ** 2 / 1e6 == pytest.approx(300.6, abs=0.1)


@pytest.mark.parametrize(
    "path, value, field",
    [
        (("sampling", "sizes"), [0, 440], "sampling.sizes[0]"),
        (("sampling", "slope_deg"), [30.0, 0.0], "sampling.slope_deg"),
        (("sampling", "domain", "c_kpa"), [17.0, 3.0], "sampling.domain.c_kpa"),
        (("sampling", "domain", "phi_deg"), [10.0, 95.0], "sampling.domain.phi_deg[1]"),
        (("terrain", "synthetic", "rows"), "many", "terrain.synthetic.rows"),
        (("terrain", "synthetic", "cell_size_m"), -5.0, "terrain.synthetic.cell_size_m"),
        (("terrain", "source"), "lidar", "terrain.source"),
        (("terrain", "parameter_correlation_m"), 0, "terrain.parameter_correlation_m"),
        (("seed",), -1, "seed"),
        (("tracking", "enabled"), "yes", "tracking.enabled"),
        (("cosim", "dem"), {"radius": -0.02}, "cosim.dem.radius"),
        (("cosim", "dem"), {"warm_start_cap": -1.0}, "cosim.dem.warm_start_cap"),
        (("evaluation", "speed_range_kmh"), [80.0, 0.0], "evaluation.speed_range_kmh"),
    ],
)
def test_bad_value_names_the_field(path, value, field) -> None:
    cfg = copy.deepcopy(load_config())
    node = cfg
    for key in path[:-1]:
        node = node[key]
    node[path[-1]] = value
    with pytest.raises(ConfigError) as err:
        validate_config(cfg)
    assert field in str(err.value)


def test_infinite_and_nan_settings_are_refused_by_name() -> None:
    """JSON (the rules' params, the ids' hash) has no infinity: the config says so by field,
    with the finite form of a rigid centre lock, instead of failing in the hash."""
    cfg = copy.deepcopy(load_config())
    cfg["cosim"]["vehicle"] = {"powertrain": {"centre_lock_torque": float("inf")}}
    cfg["sampling"]["slope_deg"] = [0.0, float("nan")]
    with pytest.raises(ConfigError) as err:
        validate_config(cfg)
    msg = str(err.value)
    assert "cosim.vehicle.powertrain.centre_lock_torque: must be a finite number" in msg
    assert "e.g. 1.0e+9" in msg and "sampling.slope_deg[1]" in msg
    lock = {"terrain": "bekker", "vehicle": {"powertrain": {"centre_lock_torque": float("inf")}}}
    with pytest.raises(ConfigError, match="cosim.vehicle.powertrain.centre_lock_torque"):
        validate_section("cosim", lock)
    lock["vehicle"]["powertrain"]["centre_lock_torque"] = 1e9  # the finite rigid lock passes
    assert validate_section("cosim", lock)["vehicle"]["powertrain"]["centre_lock_torque"] == 1e9


def test_unknown_key_and_geotiff_without_paths() -> None:
    cfg = load_config()
    cfg["sampling"]["sizez"] = [1]
    with pytest.raises(ConfigError, match="sizez"):
        validate_config(cfg)
    with pytest.raises(ConfigError, match="terrain.geotiff.elevation"):
        validate_section("terrain", {"source": "geotiff", "soil_table": "x.csv"})


def test_section_defaults_are_filled_and_json_is_canonical() -> None:
    node = validate_section("terrain", {"source": "synthetic", "soil_table": "x.csv"})
    assert node["synthetic"]["rows"] == 61
    assert canonical_json({"b": 1, "a": [1.5]}) == '{"a":[1.5],"b":1}'


def test_dem_grains_must_match_the_calibration() -> None:
    cfg = copy.deepcopy(load_config())
    cfg["cosim"]["terrain"] = "dem"
    cfg["cosim"]["dem"] = {"radius": 0.015}
    with pytest.raises(ConfigError, match=r"cosim.dem.radius: 0.015 differs"):
        validate_config(cfg)
    cfg["calibration"]["shear"] = {"preset": "default", "overrides": {"radius": 0.015}}
    validate_config(cfg)  # the hifi pairing
    cfg["cosim"]["terrain"] = "bekker"
    cfg["calibration"]["shear"] = {"preset": "default"}
    validate_config(cfg)  # not checked off the DEM terrain

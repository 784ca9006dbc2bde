"""The gspknn CLI: stages run, and bad input exits non-zero with nothing written."""

from __future__ import annotations

import json

import pandas as pd
import pytest

from gspknn.cli import EXIT_BAD_INPUT, main
from gspknn.io import parquet_metadata
from tests.conftest import REPO, load_config

TABLE = str(REPO / "config" / "soils_table1.csv")


def _terrain_args(cfg: dict, out) -> list[str]:
    return [
        "terrain",
        "--params",
        json.dumps(cfg["terrain"]),
        "--seed",
        str(cfg["seed"]),
        "--soil-table",
        TABLE,
        "--out-table",
        str(out / "r.parquet"),
        "--out-slope",
        str(out / "s.tif"),
        "--out-soil",
        str(out / "soil.tif"),
    ]


def _sample_args(cfg: dict, rasters, out) -> list[str]:
    names = ["gs_4", "gs_8", "random_4", "random_8", "lhs_4", "lhs_8", "val_2", "val_4"]
    return [
        "sample",
        "--rasters",
        str(rasters),
        "--params",
        json.dumps(cfg["sampling"]),
        "--simulator",
        json.dumps(cfg["cosim"]),
        "--seed",
        str(cfg["seed"]),
        "--manifests",
        *[str(out / f"{n}.parquet") for n in names],
        "--fits",
        str(out / "fits.csv"),
    ]


def test_terrain_plot_and_sample_stages(tmp_path) -> None:
    cfg = load_config("quick.yaml")
    assert main(_terrain_args(cfg, tmp_path)) == 0
    meta = parquet_metadata(tmp_path / "r.parquet")
    assert meta["gspknn.rows"] == "24" and meta["gspknn.source"] == "synthetic"
    assert (
        main(
            [
                "plot-terrain",
                "--rasters",
                str(tmp_path / "r.parquet"),
                "--out",
                str(tmp_path / "p.png"),
            ]
        )
        == 0
    )
    assert (tmp_path / "p.png").read_bytes()[:4] == b"\x89PNG"
    assert main(_sample_args(cfg, tmp_path / "r.parquet", tmp_path)) == 0
    gs = pd.read_parquet(tmp_path / "gs_8.parquet")
    assert len(gs) == 8 and gs["terrain_id"].is_unique
    fits = pd.read_csv(tmp_path / "fits.csv")
    assert set(fits.columns) >= {"soil_id", "c_mean_kpa", "phi_std_deg"}


@pytest.mark.parametrize(
    "mutate, message",
    [
        (lambda c: c["terrain"]["synthetic"].update(rows=0), "terrain.synthetic.rows"),
        (lambda c: c["terrain"].update(source="geotiff"), "terrain.geotiff.elevation"),
    ],
)
def test_terrain_bad_config_writes_nothing(tmp_path, capsys, mutate, message) -> None:
    cfg = load_config("quick.yaml")
    mutate(cfg)
    assert main(_terrain_args(cfg, tmp_path)) == EXIT_BAD_INPUT
    assert message in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


def test_sample_bad_inputs_write_nothing(tmp_path, capsys) -> None:
    cfg = load_config("quick.yaml")
    assert main(_terrain_args(cfg, tmp_path)) == 0
    before = set(tmp_path.iterdir())
    bad = load_config("quick.yaml")
    bad["sampling"]["slope_deg"] = [30.0, 0.0]
    assert main(_sample_args(bad, tmp_path / "r.parquet", tmp_path)) == EXIT_BAD_INPUT
    assert "sampling.slope_deg" in capsys.readouterr().err
    truncated = tmp_path / "broken.parquet"
    truncated.write_bytes((tmp_path / "r.parquet").read_bytes()[:200])
    assert main(_sample_args(cfg, truncated, tmp_path)) == EXIT_BAD_INPUT
    assert "not a readable Parquet file" in capsys.readouterr().err
    assert set(tmp_path.iterdir()) == before | {truncated}


def test_bad_json_argument_is_a_usage_error(capsys) -> None:
    with pytest.raises(SystemExit) as exc:
        main(
            [
                "terrain",
                "--params",
                "{not json",
                "--seed",
                "1",
                "--soil-table",
                TABLE,
                "--out-table",
                "a",
                "--out-slope",
                "b",
                "--out-soil",
                "c",
            ]
        )
    assert exc.value.code == 2
    assert "not valid JSON" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("model", "message"),
    [
        (None, "the workflow's results/calibration/svm.joblib is not here"),
        ("missing.joblib", "file not found (run the calibration)"),
        ("garbage.joblib", "unreadable"),
        ("workflow", "calibration model results/calibration/svm.joblib: unreadable"),
    ],
)
def test_dem_cosim_without_a_usable_calibration_model(
    tmp_path, capsys, monkeypatch, model, message
) -> None:
    """Without --model the run takes the workflow's own calibration model from the working
    directory (here an unreadable one, so that it stops before the DEM run), or says where
    the model would come from."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "garbage.joblib").write_bytes(b"\x80\x04 not a pickle")
    if model == "workflow":
        (tmp_path / "results" / "calibration").mkdir(parents=True)
        (tmp_path / "results" / "calibration" / "svm.joblib").write_bytes(b"\x80\x04 nope")
    out = tmp_path / "run.parquet"
    args = ["cosim", "--c", "7.6", "--phi", "32.8", "--slope", "12", "--terrain", "dem"]
    args += ["--out", str(out)]
    if model not in (None, "workflow"):
        args += ["--model", str(tmp_path / model)]
    assert main(args) == EXIT_BAD_INPUT
    assert message in capsys.readouterr().err
    assert not out.exists()


def test_cosim_without_a_terrain_model_names_the_flag(tmp_path, capsys) -> None:
    """The wheel-terrain model has no default (the config chooses it): a run that names none
    stops before simulating, says which flag is missing and writes nothing."""
    out = tmp_path / "run.parquet"
    args = ["cosim", "--c", "7.6", "--phi", "32.8", "--slope", "12", "--out", str(out)]
    assert main(args) == EXIT_BAD_INPUT
    assert "--terrain: give the wheel-terrain model" in capsys.readouterr().err
    assert not out.exists()
    assert main([*args, "--params", '{"terrain": "bekker", "settings": {"t_max": 0.2}}']) == 0
    assert pd.read_parquet(out)["terrain"].item() == "bekker"

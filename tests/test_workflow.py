"""The Snakemake DAG: dry runs on both configs, a real quick run, byte-identical reruns."""

from __future__ import annotations

import hashlib
from pathlib import Path

import pytest

from tests.conftest import copy_workflow, run_snakemake


def _digests(root: Path, pattern: str) -> dict[str, str]:
    return {
        str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(root.glob(pattern))
    }


@pytest.mark.parametrize("extra", [[], ["--configfile", "config/quick.yaml"]])
def test_dry_run(tmp_path, extra) -> None:
    wd = copy_workflow(tmp_path)
    res = run_snakemake(wd, "-n", "-j2", *extra)
    assert res.returncode == 0, res.stderr + res.stdout
    out = res.stdout + res.stderr
    for rule in ("terrain", "plot_terrain", "sample"):
        assert rule in out
    assert "default campaign" not in out  # no stray output from the CLI at parse time


def test_lint_is_clean(tmp_path) -> None:
    wd = copy_workflow(tmp_path)
    res = run_snakemake(wd, "--lint")
    assert res.returncode == 0, res.stdout + res.stderr
    assert "Congratulations, your workflow is in a good condition!" in res.stdout + res.stderr


def test_bad_config_stops_before_any_job(tmp_path) -> None:
    wd = copy_workflow(tmp_path)
    (wd / "config" / "bad.yaml").write_text("sampling:\n  sizes: [0, 10]\n")
    res = run_snakemake(wd, "-j1", "samples", "--configfile", "config/bad.yaml")
    assert res.returncode != 0
    assert "instance['sampling']['sizes'][0]" in res.stdout + res.stderr
    assert not (wd / "results").exists()


def test_quick_samples_run_for_real_and_repeat_byte_for_byte(tmp_path) -> None:
    runs = []
    for name in ("a", "b"):
        wd = copy_workflow(tmp_path / name)
        res = run_snakemake(wd, "-j2", "samples", "--configfile", "config/quick.yaml")
        assert res.returncode == 0, res.stdout + res.stderr
        runs.append(wd)
    a, b = runs
    for f in (
        "terrain/rasters.parquet",
        "terrain/preview.png",
        "samples/gs_12.parquet",
        "samples/val_6.parquet",
        "samples/soil_gaussians.csv",
    ):
        assert (a / "results" / f).is_file()
    assert (a / "results" / "mlflow.db").is_file()
    da, db = _digests(a / "results", "**/*.parquet"), _digests(b / "results", "**/*.parquet")
    assert len(da) == 1 + 8 and da == db
    # a second invocation has nothing to do
    res = run_snakemake(a, "-n", "-j2", "samples", "--configfile", "config/quick.yaml")
    assert "Nothing to be done" in res.stdout + res.stderr


def test_params_trigger_reruns_only_what_changed(tmp_path) -> None:
    wd = copy_workflow(tmp_path)
    quick = ["--configfile", "config/quick.yaml"]
    assert run_snakemake(wd, "-j2", "samples", *quick).returncode == 0
    (wd / "config" / "dpi.yaml").write_text("preview:\n  dpi: 60\n")
    res = run_snakemake(wd, "-n", "-j2", "samples", *quick, "config/dpi.yaml")
    out = res.stdout + res.stderr
    assert "plot_terrain" in out and "rule sample:" not in out and "rule terrain:" not in out
    (wd / "config" / "size.yaml").write_text("sampling:\n  validation_sizes: [3, 7]\n")
    res = run_snakemake(wd, "-n", "-j2", "samples", *quick, "config/size.yaml")
    out = res.stdout + res.stderr
    assert "sample" in out and "rule terrain:" not in out


def test_quick_campaign_end_to_end(tmp_path) -> None:
    import pandas as pd

    wd = copy_workflow(tmp_path)
    res = run_snakemake(wd, "-j2", "--configfile", "config/quick.yaml")
    assert res.returncode == 0, res.stdout + res.stderr
    assert "gspknn campaign: 42 co-simulations (0 done, 42 to run)" in res.stdout + res.stderr
    names = ["gs_6", "gs_12", "random_6", "random_12", "lhs_6", "lhs_12", "val_3", "val_6"]
    data = {n: pd.read_parquet(wd / "results" / "datasets" / f"{n}.parquet") for n in names}
    ids = set().union(*(set(d["terrain_id"]) for d in data.values()))
    records = list((wd / "results" / "cosim").glob("t*.parquet"))
    assert len(records) == len(ids) == 12 * 3 + 6  # nested designs share their simulations
    for name, d in data.items():
        assert len(d) == int(name.split("_")[1])
        assert set(d["status"]) <= {"ok", "immobilised", "timeout", "failed"}
        usable = d["status"].isin(["ok", "immobilised"])
        assert d.loc[usable, "v_kmh"].ge(0).all() and d.loc[~usable, "v_kmh"].isna().all()
    assert data["gs_12"]["terrain_id"].tolist()[:6] == data["gs_6"]["terrain_id"].tolist()
    res = run_snakemake(wd, "-n", "-j2", "--configfile", "config/quick.yaml")
    assert "Nothing to be done" in res.stdout + res.stderr

"""The quick campaign, run once for the module: end to end, byte-identical reruns in fresh
directories, and partial reruns after config changes (the DAG without a campaign:
test_workflow_dag.py)."""

from __future__ import annotations

import hashlib
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from tests.conftest import copy_workflow, run_snakemake


def _digests(root: Path, pattern: str) -> dict[str, str]:
    return {
        str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(root.glob(pattern))
    }


_COMPARED = ("gs_8", "val_4", "val_2")  # the datasets the determinism test rebuilds


@pytest.fixture(scope="module")
def quick_campaign(tmp_path_factory) -> tuple[Path, object, dict]:
    """The whole quick campaign, run once for this module: (directory, Snakemake's result,
    what the determinism test compares, read right after the run, since the end-to-end test
    goes on to change the config in the same directory)."""
    wd = copy_workflow(tmp_path_factory.mktemp("quick_campaign"))
    # about 3 min on an idle 2-core machine; pytest-xdist runs the other test files beside it
    res = run_snakemake(wd, "-j2", "--configfile", "config/quick.yaml", timeout=1500)
    results = wd / "results"
    snapshot: dict = {}
    if res.returncode == 0:
        snapshot["digests"] = {
            **_digests(results, "terrain/*.parquet"),
            **_digests(results, "samples/*.parquet"),
        }
        snapshot["datasets"] = {
            n: pd.read_parquet(results / "datasets" / f"{n}.parquet") for n in _COMPARED
        }
        snapshot["table5"] = (results / "tables" / "table5.csv").read_bytes()
    return wd, res, snapshot


def test_quick_runs_repeat_byte_for_byte_in_fresh_directories(tmp_path, quick_campaign) -> None:
    """A fresh directory that builds only the samples, then two datasets and Table V, gets
    the same bytes as the whole campaign (run elsewhere, with other jobs in between)."""
    _, a_res, snapshot = quick_campaign
    assert a_res.returncode == 0, a_res.stdout + a_res.stderr
    wd = copy_workflow(tmp_path / "b")
    res = run_snakemake(wd, "-j2", "samples", "--configfile", "config/quick.yaml")
    assert res.returncode == 0, res.stdout + res.stderr
    for f in (
        "terrain/rasters.parquet",
        "terrain/preview.png",
        "samples/gs_8.parquet",
        "samples/val_4.parquet",
        "samples/soil_gaussians.csv",
    ):
        assert (wd / "results" / f).is_file()
    assert (wd / "results" / "mlflow.db").is_file()
    db = {**_digests(wd / "results", "terrain/*.parquet")}
    db.update(_digests(wd / "results", "samples/*.parquet"))
    assert len(db) == 1 + 8 and db == snapshot["digests"]
    # a second invocation has nothing to do
    res = run_snakemake(wd, "-n", "-j2", "samples", "--configfile", "config/quick.yaml")
    assert "Nothing to be done" in res.stdout + res.stderr
    # on to datasets and a table: identical to the whole campaign's but for the wall clock
    targets = ["results/datasets/gs_8.parquet", "results/datasets/val_4.parquet"]
    targets.append("results/tables/table5.csv")
    res = run_snakemake(wd, "-j2", *targets, "--configfile", "config/quick.yaml")
    assert res.returncode == 0, res.stdout + res.stderr
    for name in _COMPARED:
        fa = snapshot["datasets"][name]
        fb = pd.read_parquet(wd / "results" / "datasets" / f"{name}.parquet")
        clock = [c for c in fa.columns if "wall" in c]
        assert clock, "the record keeps its wall time"
        pd.testing.assert_frame_equal(fa.drop(columns=clock), fb.drop(columns=clock))
    assert (wd / "results" / "tables" / "table5.csv").read_bytes() == snapshot["table5"]


def test_quick_campaign_end_to_end(quick_campaign) -> None:
    wd, res, _ = quick_campaign
    assert res.returncode == 0, res.stdout + res.stderr
    assert "gspknn campaign: 28 co-simulations (0 done, 28 to run)" in res.stdout + res.stderr
    names = ["gs_4", "gs_8", "random_4", "random_8", "lhs_4", "lhs_8", "val_2", "val_4"]
    data = {n: pd.read_parquet(wd / "results" / "datasets" / f"{n}.parquet") for n in names}
    ids = set().union(*(set(d["terrain_id"]) for d in data.values()))
    records = list((wd / "results" / "cosim").glob("t*.parquet"))
    assert len(records) == len(ids) == 8 * 3 + 4  # nested designs share their simulations
    for name, d in data.items():
        assert len(d) == int(name.split("_")[1])
        assert set(d["status"]) <= {"ok", "immobilised", "timeout", "failed"}
        usable = d["status"].isin(["ok", "immobilised"])
        assert d.loc[usable, "v_kmh"].ge(0).all() and d.loc[~usable, "v_kmh"].isna().all()
    assert data["gs_8"]["terrain_id"].tolist()[:4] == data["gs_4"]["terrain_id"].tolist()
    results = wd / "results"
    for table in ("table2", "table3", "table4", "table5", "fig6"):
        assert (results / "tables" / f"{table}.csv").is_file()
        assert (results / "tables" / f"{table}.md").read_text().startswith("**")
    for fig in ("fig5", "fig6", "fig7"):
        assert (results / "figures" / f"{fig}.png").read_bytes()[:4] == b"\x89PNG"
    assert (results / "map" / "mobility_class.tif").is_file()
    report = (results / "report.md").read_text()
    assert "Table II" in report and "Table V" in report
    rt = pd.read_csv(results / "calibration" / "roundtrip.csv")
    assert rt["soil_id"].tolist() == [1, 2, 3, 4, 5] and rt["status"].eq("ok").all()
    assert (results / "calibration" / "fig3.png").is_file()
    assert len(list((results / "calibration" / "shear").glob("set_*.parquet"))) == 6
    # every set also carries the end-of-travel strength, which in a dense sample stays at or
    # below the peak (compared at 50 kPa)
    table = pd.read_parquet(results / "calibration" / "table.parquet")
    ok = table[table["status"] == "ok"]
    peak = ok["c_kpa"] + 50.0 * np.tan(np.radians(ok["phi_deg"]))
    ult = ok["c_ultimate_kpa"] + 50.0 * np.tan(np.radians(ok["phi_ultimate_deg"]))
    assert len(ok) >= 5 and np.isfinite(ult).all() and (ult <= 1.02 * peak).all()
    assert np.isfinite(rt["phi_ultimate_deg"]).all()
    refined = pd.read_parquet(results / "calibration" / "refine_sets.parquet")
    assert refined["round"].tolist() == [1] * 5  # quick: one round over the five soils
    assert refined["soil_id"].tolist() == [1, 2, 3, 4, 5]
    t5 = pd.read_csv(results / "tables" / "table5.csv")
    assert set(t5["test_design"]) == {"val_2", "val_4"}
    res = run_snakemake(wd, "-n", "-j2", "--configfile", "config/quick.yaml")
    assert "Nothing to be done" in res.stdout + res.stderr
    res = run_snakemake(wd, "--configfile", "config/quick.yaml", "--report", "results/r.html")
    assert res.returncode == 0, res.stdout + res.stderr
    assert (results / "r.html").stat().st_size > 10_000
    # a PSO setting reruns training, tables, figures drawn from them and the report only
    (wd / "config" / "pso.yaml").write_text("models:\n  pknn:\n    pso_iter: 11\n")
    res = run_snakemake(wd, "-n", "-j2", "--configfile", "config/quick.yaml", "config/pso.yaml")
    jobs = _job_counts(res.stdout + res.stderr)
    assert not {"run_cosim", "sample", "terrain", "shear_test", "calibrate_svm"} & set(jobs)
    assert not {"refine_svm", "roundtrip"} & set(jobs)
    assert {"fig6_experiment", "table_experiment", "mobility_map", "write_report"} <= set(jobs)
    # an SVM setting refits the SVM and refines it again, without a single new shear job
    (wd / "config" / "svm.yaml").write_text("calibration:\n  svm: {n_iter: 5}\n")
    res = run_snakemake(wd, "-n", "-j2", "--configfile", "config/quick.yaml", "config/svm.yaml")
    jobs = _job_counts(res.stdout + res.stderr)
    assert {"calibrate_svm", "refine_svm", "roundtrip"} <= set(jobs)
    assert not {"shear_test", "calibration_design", "run_cosim"} & set(jobs)
    # a plotting setting redraws the figures only
    (wd / "config" / "dpi.yaml").write_text("figures:\n  dpi: 90\n")
    res = run_snakemake(wd, "-n", "-j2", "--configfile", "config/quick.yaml", "config/dpi.yaml")
    jobs = _job_counts(res.stdout + res.stderr)
    assert set(jobs) - {"all"} == {"plot_fig5", "plot_fig6", "plot_fig7"}
    # a DEM fidelity setting leaves Bekker-Wong terrain ids, hence their runs, alone
    (wd / "config" / "demfid.yaml").write_text("cosim:\n  dem:\n    patch_length: 2.0\n")
    res = run_snakemake(wd, "-n", "-j2", "--configfile", "config/quick.yaml", "config/demfid.yaml")
    assert "Nothing to be done" in res.stdout + res.stderr
    # on the DEM terrain every co-simulation is new and takes the calibration SVM as input;
    # the calibration itself does not rerun
    (wd / "config" / "dem.yaml").write_text("cosim:\n  terrain: dem\n")
    res = run_snakemake(
        wd, "-j2", "samples", "--configfile", "config/quick.yaml", "config/dem.yaml"
    )
    assert res.returncode == 0, res.stdout + res.stderr
    new, ids = _new_terrains(results)
    assert new == ids  # the DEM terrain gives every terrain a new id
    res = run_snakemake(wd, "-n", "-j2", "--configfile", "config/quick.yaml", "config/dem.yaml")
    jobs = _job_counts(res.stdout + res.stderr)
    n_terrains = len(ids)
    assert jobs["run_cosim"] == n_terrains
    assert not {"shear_test", "calibrate_svm", "terrain", "sample"} & set(jobs)
    assert "--model results/calibration/svm.joblib" in res.stdout + res.stderr
    # a DEM contact setting (a calibration range) reruns the calibration, and the DEM runs
    # after it
    (wd / "config" / "contact.yaml").write_text("calibration:\n  ranges:\n    mu: [0.05, 0.6]\n")
    res = run_snakemake(
        wd,
        "-n",
        "-j2",
        "--configfile",
        "config/quick.yaml",
        "config/dem.yaml",
        "config/contact.yaml",
    )
    jobs = _job_counts(res.stdout + res.stderr)
    assert jobs["shear_test"] == 6 and jobs["calibrate_svm"] == 1
    assert jobs["run_cosim"] == n_terrains
    # designs grow (as 660 -> 880): only the new terrains are co-simulated
    (wd / "config" / "grow.yaml").write_text("sampling:\n  sizes: [4, 8, 12]\n")
    new = _assert_only_new_cosims(wd, "config/quick.yaml", "config/grow.yaml")
    gs12 = pd.read_parquet(results / "samples" / "gs_12.parquet")["terrain_id"]
    assert set(gs12[8:]) <= new and not set(gs12[:8]) & new  # the GS prefix is kept
    # one soil's row of the soil table: terrain and sampling rerun, and only the terrains
    # whose parameters changed are co-simulated again
    table = pd.read_csv(wd / "config" / "soils_table1.csv")
    table.loc[table["soil_id"] == 5, "c_mean_kpa"] += 1.0
    table.to_csv(wd / "config" / "soils_mod.csv", index=False)
    (wd / "config" / "soil.yaml").write_text("terrain:\n  soil_table: config/soils_mod.csv\n")
    res = run_snakemake(wd, "-n", "-j2", "--configfile", "config/quick.yaml", "config/soil.yaml")
    assert {"terrain", "sample"} <= set(_job_counts(res.stdout + res.stderr))
    new = _assert_only_new_cosims(wd, "config/quick.yaml", "config/soil.yaml")
    soils = set()
    for m in (results / "samples").glob("*.parquet"):
        d = pd.read_parquet(m)
        soils |= set(d.loc[d["terrain_id"].isin(new), "soil_id"])
    assert 5 in soils
    # DEM co-simulations for real, through to an aggregated dataset: the two terrains of val_2
    # on the coarse quick grains, each continuing its Bekker-Wong steady state, with a short
    # steady test (about half a minute for both); the calibration of the first run serves
    (wd / "config" / "demrun.yaml").write_text(
        "cosim:\n  terrain: dem\n  settings: {t_min: 0.6, steady_window: 0.3, t_max: 1.5}\n"
    )
    target = "results/datasets/val_2.parquet"
    res = run_snakemake(
        wd, "-j2", target, "--configfile", "config/quick.yaml", "config/demrun.yaml"
    )  # fmt: skip
    assert res.returncode == 0, res.stdout + res.stderr
    out = res.stdout + res.stderr
    assert out.count("rule run_cosim:") == 2  # the DAG grows past the sampling checkpoint
    assert "rule shear_test:" not in out and "rule refine_svm:" not in out
    d = pd.read_parquet(wd / target)
    print(d[["terrain_id", "slope_deg", "status", "v_kmh", "initial_speed", "wall_time"]])
    assert len(d) == 2 and d["terrain"].eq("dem").all()
    assert d["particles"].gt(0).all() and d["micro_mu"].notna().all()
    assert d["initial_speed"].between(0.0, 3.0).all() and d["sim_time"].le(1.5 + 1e-6).all()
    usable = d["status"].isin(["ok", "immobilised"])
    assert d.loc[usable, "v_kmh"].ge(0).all() and d.loc[~usable, "v_kmh"].isna().all()


def _new_terrains(results: Path, since: float = 0.0) -> tuple[set[str], set[str]]:
    """(terrain ids in the manifests without a co-simulation record, all manifest ids), over
    the manifests written after ``since`` (a time.time(); older ones belong to other configs)."""
    ids: set[str] = set()
    for m in (results / "samples").glob("*.parquet"):
        if m.stat().st_mtime < since:
            continue
        ids |= set(pd.read_parquet(m, columns=["terrain_id"])["terrain_id"])
    done = {p.stem for p in (results / "cosim").glob("t*.parquet")}
    return ids - done, ids


def _assert_only_new_cosims(wd: Path, *configs: str) -> set[str]:
    """Resample for real under ``configs``; a dry run must then list exactly one co-simulation
    per new terrain id."""
    t0 = time.time() - 1.0
    res = run_snakemake(wd, "-j2", "samples", "--configfile", *configs)
    assert res.returncode == 0, res.stdout + res.stderr
    new, ids = _new_terrains(wd / "results", since=t0)
    res = run_snakemake(wd, "-n", "-j2", "--configfile", *configs)
    jobs = _job_counts(res.stdout + res.stderr)
    assert 0 < len(new) < len(ids)
    assert jobs["run_cosim"] == len(new)
    return new


def _job_counts(dry_run_output: str) -> dict[str, int]:
    """Rule -> job count from the 'Job stats' table of a dry run."""
    lines = dry_run_output.split("Job stats:")[-1].splitlines()
    out = {}
    for line in lines[3:]:
        parts = line.split()
        if len(parts) != 2 or not parts[1].isdigit():
            break
        if parts[0] != "total":
            out[parts[0]] = int(parts[1])
    return out

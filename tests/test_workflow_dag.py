"""The Snakemake DAG without a whole campaign: dry runs on the three configs, the lint, a bad
config, the params rerun trigger, and a campaign killed with SIGKILL and resumed. (Apart from
test_workflow.py, whose quick campaign takes one pytest-xdist worker for minutes.)"""

from __future__ import annotations

import pytest

from tests.conftest import copy_workflow, run_snakemake, snakemake_env


@pytest.mark.parametrize(
    "extra", [[], ["--configfile", "config/quick.yaml"], ["--configfile", "config/hifi.yaml"]]
)
def test_dry_run(tmp_path, extra) -> None:
    wd = copy_workflow(tmp_path)
    res = run_snakemake(wd, "-n", "-j2", *extra)
    assert res.returncode == 0, res.stderr + res.stdout
    out = res.stdout + res.stderr
    for rule in ("terrain", "plot_terrain", "sample"):
        assert rule in out
    assert "default campaign" not in out  # no stray output from the CLI at parse time
    # the experiments wait for the other jobs (priority 0), Table IV first (campaign.py)
    table4 = out.index("wildcards: kind=table4")
    assert out[table4 : table4 + 200].split("priority: ")[1].startswith("-0.95")


def test_plate_overlay_adds_a_plate_job_per_set(tmp_path) -> None:
    wd = copy_workflow(tmp_path)
    quick = ["--configfile", "config/quick.yaml"]
    res = run_snakemake(wd, "-n", "-j2", "calibration", *quick, "config/plate.yaml")
    out = res.stdout + res.stderr
    assert res.returncode == 0, out
    assert out.count("rule plate_test:") == 6  # one per Latin-hypercube set of quick.yaml
    calibrate = out[out.index("gspknn calibrate") :].split("\n")[0]
    plates = " ".join(f"results/calibration/plate/set_{i}.parquet" for i in range(6))
    assert f"--plates {plates} " in calibrate
    # the start-up estimate (a real run: onstart) counts them beside the shear tests (6 sets,
    # then 5 soils x 1 replicate in the refinement and the round trip)
    res = run_snakemake(
        wd, "-j1", "results/calibration/micro_sets.parquet", *quick, "config/plate.yaml"
    )
    assert res.returncode == 0, res.stdout + res.stderr
    assert "plate tests: 16 (0 done, 16 to run) at 6 s each" in res.stdout + res.stderr
    res = run_snakemake(wd, "-n", "-j2", "calibration", *quick)
    out = res.stdout + res.stderr
    assert res.returncode == 0 and "plate_test" not in out and "--plates" not in out
    assert "plate tests" not in out


def test_largebox_overlay_shears_in_the_large_box(tmp_path) -> None:
    wd = copy_workflow(tmp_path)
    large = ["--configfile", "config/largebox.yaml"]
    res = run_snakemake(wd, "-n", "-j2", "calibration", *large)
    out = res.stdout + res.stderr
    assert res.returncode == 0, out
    shear = out[out.index("gspknn shear") :].split("\n")[0]
    # merged over config.yaml's overrides, which stay
    for field in ('"length":1.2', '"width":1.2', '"n_particles":10000', '"shear_dt_fraction":1.0'):
        assert field in shear, shear
    res = run_snakemake(wd, "-j1", "results/calibration/micro_sets.parquet", *large)
    out = res.stdout + res.stderr
    assert res.returncode == 0, out
    assert "at dt_fraction 0.5, sheared at 1, in a 1.2 m box of 10000 grains" in out


def test_rolling_overlay_fixes_the_rolling_resistance(tmp_path) -> None:
    import pandas as pd

    wd = copy_workflow(tmp_path)
    cfg = ["--configfile", "config/quick.yaml", "config/rolling.yaml"]
    res = run_snakemake(wd, "-j1", "results/calibration/micro_sets.parquet", *cfg)
    assert res.returncode == 0, res.stdout + res.stderr
    design = pd.read_parquet(wd / "results" / "calibration" / "micro_sets.parquet")
    assert (design["mu_r"] == 0.3).all() and design["mu"].nunique() == len(design)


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


def test_params_trigger_reruns_only_what_changed(tmp_path) -> None:
    wd = copy_workflow(tmp_path)
    quick = ["--configfile", "config/quick.yaml"]
    res = run_snakemake(wd, "-j2", "samples", *quick)
    assert res.returncode == 0, res.stderr
    # the start-up estimate, its experiment jobs named by the rules (common.smk, onstart)
    assert "experiments: 6 to run (at the default config's times)" in res.stdout + res.stderr
    (wd / "config" / "dpi.yaml").write_text("preview:\n  dpi: 60\n")
    res = run_snakemake(wd, "-n", "-j2", "samples", *quick, "config/dpi.yaml")
    out = res.stdout + res.stderr
    assert "plot_terrain" in out and "rule sample:" not in out and "rule terrain:" not in out
    (wd / "config" / "size.yaml").write_text("sampling:\n  validation_sizes: [2, 5]\n")
    res = run_snakemake(wd, "-n", "-j2", "samples", *quick, "config/size.yaml")
    out = res.stdout + res.stderr
    assert "sample" in out and "rule terrain:" not in out


def test_sigkill_mid_campaign_then_resume(tmp_path) -> None:
    """Kill the campaign with SIGKILL during the co-simulations; after Snakemake's own
    `--unlock` (a killed process cannot release its lock) the rerun completes it, repeats no
    finished co-simulation and leaves every Parquet readable."""
    import os
    import signal
    import subprocess
    import sys
    import time

    import pyarrow.parquet as pq

    wd = copy_workflow(tmp_path)
    (wd / "config" / "tiny.yaml").write_text(
        "sampling:\n  sizes: [2, 4]\n  validation_sizes: [2, 3]\ntracking:\n  enabled: false\n"
    )
    args = ["-j2", "datasets", "--configfile", "config/quick.yaml", "config/tiny.yaml"]
    proc = subprocess.Popen(
        [sys.executable, "-m", "snakemake", *args],
        cwd=wd,
        env=snakemake_env(),
        start_new_session=True,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    cosim = wd / "results" / "cosim"
    deadline = time.time() + 300
    while time.time() < deadline and len(list(cosim.glob("t*.parquet"))) < 4:
        time.sleep(0.2)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    before = {p.name: p.stat().st_mtime_ns for p in cosim.glob("t*.parquet")}
    assert 4 <= len(before) < 3 * 4 + 3, "the kill should land in the middle of the campaign"
    assert run_snakemake(wd, "--unlock", *args[1:]).returncode == 0
    res = run_snakemake(wd, *args)
    assert res.returncode == 0, res.stdout + res.stderr
    after = {p.name: p.stat().st_mtime_ns for p in cosim.glob("t*.parquet")}
    assert len(after) == 3 * 4 + 3
    assert all(after[name] == mtime for name, mtime in before.items())  # none repeated
    for path in (wd / "results").rglob("*.parquet"):
        pq.read_table(path)  # every Parquet is whole

"""The campaign estimate printed at start: run counts and the duration arithmetic."""

from __future__ import annotations

import pytest

from gspknn.campaign import (
    DEFAULT_SECONDS_PER_EXPERIMENT,
    DEFAULT_SECONDS_PER_RUN,
    DEFAULT_SECONDS_PER_SHEAR,
    DEPOSIT_SHARE,
    PRESET_BOX,
    SOLVER_DT_FRACTION,
    default_seconds_per_shear,
    estimate,
    experiment_priority,
    experiments_to_run,
    planned_runs,
    planned_shears,
    records_done,
    shears_done,
    timed_seconds,
)

SAMPLING = {
    "methods": ["gaussian", "random", "lhs"],
    "sizes": [220, 440, 660],
    "validation_sizes": [20, 200],
}


def test_planned_runs_counts_each_nested_sequence_once() -> None:
    assert planned_runs(SAMPLING) == 3 * 660 + 200


def test_estimate_from_timings_and_default(tmp_path) -> None:
    (tmp_path / "a.tsv").write_text("s\th:m:s\n2.0\t0:00:02\n")
    (tmp_path / "b.tsv").write_text("s\th:m:s\n4.0\t0:00:04\n")
    (tmp_path / "c.tsv").write_text("s\th:m:s\n3.0\t0:00:03\n")
    (tmp_path / "broken.tsv").write_text("nonsense")
    timings = timed_seconds(sorted(tmp_path.glob("*.tsv")))
    assert timings == [2.0, 4.0, 3.0]
    line = estimate(SAMPLING, "bekker", cores=2, done=180, timings=timings)
    # 2000 runs to do x 3.0 s / 2 cores = 3000 s = 50 min
    assert "2180 co-simulations (180 done, 2000 to run)" in line and "about 50 min" in line
    # a total is the count times the mean: skewed timings (a few slow jobs) count in full
    line = estimate(SAMPLING, "bekker", cores=2, done=180, timings=[1.0, 1.0, 10.0])
    assert "at 4.0 s each (mean of 3 timed runs)" in line and "about 67 min" in line
    line = estimate(SAMPLING, "rigid", cores=4)
    minutes = round(2180 * DEFAULT_SECONDS_PER_RUN["rigid"] / 4 / 60)
    assert f"about {minutes} min" in line and "default for rigid" in line


CALIBRATION = {"n_sets": 80, "replicates": 3, "refine_rounds": 1, "shear": {"preset": "default"}}


def test_calibration_shears_are_planned_counted_and_estimated(tmp_path) -> None:
    # 80 sets, then the five soils x 3 replicates in one refinement round and the round trip
    assert planned_shears(CALIBRATION, n_soils=5) == 80 + 15 + 15
    cal = tmp_path / "calibration"
    (cal / "shear").mkdir(parents=True)
    for i in range(30):
        (cal / "shear" / f"set_{i}.parquet").write_bytes(b"")
    assert shears_done(tmp_path, CALIBRATION, 5) == 30
    (cal / "refine_sets.parquet").write_bytes(b"")
    assert shears_done(tmp_path, CALIBRATION, 5) == 45
    line = estimate(
        SAMPLING, "bekker", cores=2, timings=[3.0] * 3,
        calibration=CALIBRATION, n_soils=5, shears_done=45, shear_timings=[100.0, 120.0, 140.0],
    )  # fmt: skip
    # co-simulations 2180 x 3 s / 2 = 54.5 min; shears (110 - 45) x 120 s / 2 = 65 min
    assert "calibration: 110 shear tests (45 done, 65 to run) at 120 s each" in line
    assert "about 65 min; in all about 120 min" in line
    line = estimate(SAMPLING, "dem", cores=2, calibration=CALIBRATION, n_soils=5)
    assert "default for dem terrain" in line
    assert "default for the default preset at dt_fraction 0.5" in line
    per_shear = default_seconds_per_shear(CALIBRATION)
    per = DEFAULT_SECONDS_PER_RUN["dem"] * 2180 + per_shear * 110
    assert f"in all about {per / 2 / 60:.0f} min" in line


def test_default_shear_time_scales_with_the_dem_step() -> None:
    from gspknn.dem import SolverSettings

    assert SolverSettings().dt_fraction == SOLVER_DT_FRACTION
    seconds, measured_at = DEFAULT_SECONDS_PER_SHEAR["default"]
    at = {}
    for frac in (0.25, 0.5, 1.0):
        cal = {"shear": {"preset": "default", "overrides": {"solver": {"dt_fraction": frac}}}}
        at[frac] = default_seconds_per_shear(cal)
    assert at[measured_at] == seconds
    assert at[0.25] == pytest.approx(2.0 * at[0.5]) and at[0.5] == pytest.approx(2.0 * at[1.0])
    assert default_seconds_per_shear({"shear": {"preset": "default"}}) == at[SOLVER_DT_FRACTION]
    # deposited at 0.5 and sheared at 1.0: between 1.0 and 0.5 throughout, the deposit's share
    # of the time at 0.5 kept
    split = {"preset": "default", "overrides": {"shear_dt_fraction": 1.0}}
    t_split = default_seconds_per_shear({"shear": split})
    assert at[1.0] < t_split < at[0.5]
    assert t_split == pytest.approx(seconds * (DEPOSIT_SHARE + (1.0 - DEPOSIT_SHARE) / 2.0))
    assert 0.0 < DEPOSIT_SHARE < 0.5
    line = estimate(SAMPLING, "bekker", cores=2, calibration={**CALIBRATION, "shear": split})
    assert "default for the default preset at dt_fraction 0.5, sheared at 1" in line


def test_default_shear_time_scales_with_the_box() -> None:
    from gspknn.dem import ShearSettings

    for preset, settings in (("default", ShearSettings()), ("quick", ShearSettings.quick())):
        assert PRESET_BOX[preset] == (settings.length, settings.n_particles)
    base = {"preset": "default", "overrides": {"shear_dt_fraction": 1.0}}
    t0 = default_seconds_per_shear({"shear": base})
    big = {"preset": "default", "overrides": {"shear_dt_fraction": 1.0, "length": 1.2,
                                               "width": 1.2, "n_particles": 10000}}  # fmt: skip
    t_big = default_seconds_per_shear({"shear": big})
    # the deposit (DEPOSIT_SHARE of the time at 0.5) x 4 grains, the rest x 4 grains x 2 travel
    share = DEPOSIT_SHARE / (DEPOSIT_SHARE + (1.0 - DEPOSIT_SHARE) / 2.0)
    assert t_big / t0 == pytest.approx(4.0 * share + 8.0 * (1.0 - share))
    assert t_big / t0 == pytest.approx(7.5, rel=0.25)  # measured (bench_shear.py --scale 1 2)
    more_grains = {"preset": "default", "overrides": {"n_particles": 5000}}
    assert default_seconds_per_shear({"shear": more_grains}) == pytest.approx(
        2.0 * default_seconds_per_shear({"shear": {"preset": "default"}})
    )
    line = estimate(SAMPLING, "bekker", cores=2, calibration={**CALIBRATION, "shear": big})
    assert "in a 1.2 m box of 10000 grains" in line


def test_records_done_counts_the_sampled_terrains_only(tmp_path) -> None:
    import pandas as pd

    (tmp_path / "cosim").mkdir()
    for tid in ("t01", "t02", "t99"):  # t99: a record of another config
        (tmp_path / "cosim" / f"{tid}.parquet").write_bytes(b"")
    assert records_done(tmp_path) == 3  # no manifests yet: every record
    (tmp_path / "samples").mkdir()
    samples = tmp_path / "samples"
    pd.DataFrame({"terrain_id": ["t01", "t02", "t03"]}).to_parquet(samples / "a.parquet")
    pd.DataFrame({"terrain_id": ["t02", "t04"]}).to_parquet(samples / "b.parquet")
    (tmp_path / "samples" / "broken.parquet").write_bytes(b"not parquet")
    assert records_done(tmp_path) == 2


def _experiment_jobs(results) -> dict:
    """The workflow's experiment outputs and benchmarks (common.smk's experiment_jobs)."""
    jobs = {
        f"fig6 {d}": (
            results / "experiments" / "fig6" / f"{d}.parquet",
            results / "benchmarks" / "fig6_experiment" / f"{d}.tsv",
        )
        for d in ["gs_220", "gs_440", "gs_660"]
    }
    for kind in ("table3", "table4", "table5"):
        jobs[kind] = (
            results / "experiments" / f"{kind}.parquet",
            results / "benchmarks" / "table_experiment" / f"{kind}.tsv",
        )
    jobs["map"] = (results / "map" / "predictions.parquet", results / "benchmarks" / "map.tsv")
    return jobs


def test_experiments_still_to_run_are_timed_and_estimated(tmp_path) -> None:
    fresh = experiments_to_run(_experiment_jobs(tmp_path))
    assert sorted(fresh) == ["fig6 gs_220", "fig6 gs_440", "fig6 gs_660", "map"] + [
        "table3",
        "table4",
        "table5",
    ]
    assert set(fresh.values()) == {None}
    # all seven at the default times, two cores: the work (20 min) over the cores beats the
    # longest job (Table IV, 8 min)
    work = sum(DEFAULT_SECONDS_PER_EXPERIMENT[k.split()[0]] for k in fresh)
    line = estimate(SAMPLING, "bekker", cores=2, done=2180, experiments=fresh)
    assert f"{work / 60:.0f} min of work" in line and f"about {work / 2 / 60:.0f} min" in line
    assert "7 to run (at the default config's times)" in line
    assert line.endswith(f"in all about {work / 2 / 60:.0f} min")
    # on many cores the longest job bounds the experiments
    longest = DEFAULT_SECONDS_PER_EXPERIMENT["table4"]
    line = estimate(SAMPLING, "bekker", cores=16, done=2180, experiments=fresh)
    assert line.endswith(f"in all about {longest / 60:.0f} min")
    # a finished experiment drops out; an earlier timing replaces the default
    (tmp_path / "experiments" / "fig6").mkdir(parents=True)
    (tmp_path / "experiments" / "fig6" / "gs_220.parquet").write_bytes(b"")
    (tmp_path / "benchmarks" / "table_experiment").mkdir(parents=True)
    (tmp_path / "benchmarks" / "table_experiment" / "table4.tsv").write_text(
        "s\th:m:s\n1200.0\t0:20:00\n"
    )
    left = experiments_to_run(_experiment_jobs(tmp_path))
    assert "fig6 gs_220" not in left and left["table4"] == 1200.0 and left["table3"] is None
    line = estimate(SAMPLING, "bekker", cores=2, done=2180, experiments=left)
    assert "6 to run (1 as timed before" in line and line.endswith("in all about 20 min")
    # nothing left: no time
    assert "about 0 min" in estimate(SAMPLING, "bekker", cores=2, done=2180, experiments={})


def test_experiments_run_after_everything_else_longest_first() -> None:
    """Snakemake priorities: every experiment below the other jobs' 0, Table IV (ready last,
    the longest) first of them, then in falling order of the default times."""
    prio = {k: experiment_priority(k) for k in DEFAULT_SECONDS_PER_EXPERIMENT}
    assert all(-1.0 < p < 0.0 for p in prio.values())
    by_time = sorted(prio, key=DEFAULT_SECONDS_PER_EXPERIMENT.__getitem__, reverse=True)
    assert sorted(prio, key=prio.__getitem__, reverse=True) == by_time
    assert by_time[:2] == ["table4", "table3"]
    with pytest.raises(KeyError):
        experiment_priority("table9")


def test_plate_tests_are_planned_counted_and_estimated(tmp_path) -> None:
    from gspknn.campaign import planned_plates, plates_done

    plate = {"enabled": True, "preset": "default"}
    assert planned_plates(CALIBRATION, 5) == 0  # off by default: no plate line
    assert "plate tests" not in estimate(SAMPLING, "bekker", cores=2, calibration=CALIBRATION)
    with_plate = {**CALIBRATION, "plate": plate}
    assert planned_plates(with_plate, 5) == 80 + 15 + 15  # beside every shear test
    cal = tmp_path / "calibration"
    (cal / "plate").mkdir(parents=True)
    for i in range(20):
        (cal / "plate" / f"set_{i}.parquet").write_bytes(b"")
    assert plates_done(tmp_path, with_plate, 5) == 20 and plates_done(tmp_path, CALIBRATION, 5) == 0
    (cal / "roundtrip.csv").write_bytes(b"")
    assert plates_done(tmp_path, with_plate, 5) == 35
    line = estimate(
        SAMPLING, "bekker", cores=2, timings=[3.0] * 3, calibration=with_plate, n_soils=5,
        shear_timings=[120.0] * 3, plates_done=35, plate_timings=[150.0, 150.0, 150.0],
    )  # fmt: skip
    # co-simulations 54.5 min; shears 110 x 120 s / 2 = 110 min; plates 75 x 150 s / 2 = 93.75
    assert (
        "plate tests: 110 (35 done, 75 to run) at 150 s each (mean of 3 timed plate jobs)" in line
    )
    assert "in all about 258 min" in line
    quick = {**with_plate, "plate": {"enabled": True, "preset": "quick"}}
    assert "at 6 s each (default for the quick preset)" in estimate(
        SAMPLING, "bekker", cores=2, calibration=quick
    )

"""The campaign estimate printed at start: run counts and the duration arithmetic."""

from __future__ import annotations

from gspknn.campaign import DEFAULT_SECONDS_PER_RUN, estimate, planned_runs, timed_seconds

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
    line = estimate(SAMPLING, "rigid", cores=4)
    minutes = round(2180 * DEFAULT_SECONDS_PER_RUN["rigid"] / 4 / 60)
    assert f"about {minutes} min" in line and "default for rigid" in line

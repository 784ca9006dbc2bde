"""The campaign's size and an estimate of its duration, printed when the workflow starts."""

from __future__ import annotations

import csv
import statistics
from collections.abc import Iterable
from pathlib import Path
from typing import Any

# Seconds per co-simulation job (process start included) when no earlier run has been timed:
# measured on the project's 2-core CPU machine under load (README, Performance).
DEFAULT_SECONDS_PER_RUN = {"rigid": 3.5, "bekker": 3.3}


def planned_runs(sampling: dict[str, Any]) -> int:
    """Co-simulations a sampling config asks for: one per distinct terrain.

    Designs of one method are nested, so each method contributes its largest size, and the
    validation sets contribute theirs.
    """
    return len(sampling["methods"]) * max(sampling["sizes"]) + max(sampling["validation_sizes"])


def timed_seconds(benchmark_files: Iterable[Path]) -> list[float]:
    """Wall seconds of earlier co-simulation jobs, from Snakemake's benchmark TSV files."""
    out = []
    for path in benchmark_files:
        try:
            with open(path, newline="") as fh:
                rows = list(csv.DictReader(fh, delimiter="\t"))
            out += [float(r["s"]) for r in rows]
        except (OSError, KeyError, ValueError):
            continue
    return out


def estimate(
    sampling: dict[str, Any],
    terrain: str,
    cores: int,
    done: int = 0,
    timings: list[float] | None = None,
) -> str:
    """One line: runs to do, seconds per run (measured or default), wall-time estimate."""
    total = planned_runs(sampling)
    todo = max(total - done, 0)
    if timings and len(timings) >= 3:
        per_run = statistics.median(timings)
        source = f"median of {len(timings)} timed runs"
    else:
        per_run = DEFAULT_SECONDS_PER_RUN[terrain]
        source = f"default for {terrain} terrain"
    seconds = todo * per_run / max(cores, 1)
    return (
        f"gspknn campaign: {total} co-simulations ({done} done, {todo} to run) at "
        f"{per_run:.1f} s each ({source}) on {cores} core(s): about {seconds / 60:.0f} min"
    )

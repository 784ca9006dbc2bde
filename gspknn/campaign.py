"""The campaign's size and an estimate of its duration, printed when the workflow starts."""

from __future__ import annotations

import csv
import statistics
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

# Seconds per co-simulation job (process start included) when no earlier run has been timed:
# the mean of the 2180 Bekker-Wong jobs of the default campaign (`snakemake -j2` on the
# project's 2-core CPU machine, 2026-12-18, code of 364e3f8: no SciPy or pandas in a job,
# Snakemake's own scheduling beside; the median was 1.78 s); rigid: one job measured under load
# before those imports went (2026-12-14, 67d5808; not remeasured); dem: the mean of the two
# default-fidelity protocol runs under the DEM overlays' 4 s steady window on that machine
# (0.4 m beds, 13 936 grains, the 80-set mu_r-fixed campaign's picks for soils 1 and 4 on level
# ground, to their steady states: 2271 s for 6.3 simulated s beside the test suite, 2200 s
# for 5.6 s; 2026-12-24, docs/performance_history.md). It replaces a projection of 1960 s
# (the median of six runs under the 2 s window, 1570 s, times 1.25 for the longer window).
DEFAULT_SECONDS_PER_RUN = {"rigid": 3.5, "bekker": 2.05, "dem": 2240.0}
# Seconds per direct shear test (three pressures) when none has been timed, and the DEM step
# (fraction of the critical step) they were measured at; a test's time is inversely
# proportional to the step (the 80 sets at 1.0 took 0.51 of their time at 0.5, 2026-12-17).
# default: the mean of the default campaign's first 39 jobs (inertial number 4e-3, beside the
# co-simulations; 69 s median two at a time with nothing else, 130 s at 2e-3); quick: set on
# 2026-12-15 (be20340) against the quick preset's 7.1 s campaign in ``bench_shear.py``
# (docs/performance_history.md), which leaves out a job's process start.
DEFAULT_SECONDS_PER_SHEAR = {"default": (110.0, 0.5), "quick": (8.0, 0.5)}
# Seconds per plate sinkage job (``calibration.plate``: settle a bed, drive one plate) when
# none has been timed, per preset: `gspknn plate` jobs on the project's 2-core CPU machine,
# 2026-12-18 (4bd8800), one at a time: default 98 and 127 s (4500 grains, a 0.15 m plate to
# 0.1 m), quick 5-6 s (quick.yaml's 500 coarse grains, 6.1 s with the process start).
DEFAULT_SECONDS_PER_PLATE = {"default": 115.0, "quick": 6.0}
# The part of a test's job time (at one step throughout) that scales with the solver's step,
# the bed's deposit (and the few seconds of process start and bed generation, which do not
# scale); the rest, consolidation and shear, runs at ``shear_dt_fraction`` where one is set.
# Sets 3 and 50 deposited at 0.5 and sheared at 1.0 took 61.7 and 54.9 s against 90.6 and
# 82.1 s at 0.5 throughout (two jobs at a time, this machine otherwise idle, 2026-12-18):
# 0.67 = share + (1 - share) / 2. (cProfile of set 3: 28 s of deposit, 3 s of imports.)
DEPOSIT_SHARE = 0.33
# Seconds per experiment job of section V when none has been timed: the default config's jobs
# run two at a time on the 2-core machine (2026-12-18; Fig. 6 took 80/122/173 s at 220/440/660
# terrains, their mean here). Keys are the first word of the labels of ``experiments_to_run``.
DEFAULT_SECONDS_PER_EXPERIMENT = {
    "fig6": 125.0,
    "table3": 321.0,
    "table4": 473.0,
    "table5": 24.0,
    "map": 25.0,
}
# SolverSettings' default dt_fraction (gspknn.dem.solver; not imported here, which would load
# Warp when the workflow starts; tests/test_campaign.py checks that the two agree)
SOLVER_DT_FRACTION = 0.5
# Each shear preset's box length (m) and grain count (ShearSettings and ShearSettings.quick;
# the same check). A bigger box (``overrides`` length, n_particles) costs grains x steps: the
# deposit scales with the grains, the consolidation and shear with the grains and the travel
# (``shear_strain`` x length at the same shear speed). A 1.2 m box of 10 000 grains, deposited
# at 0.5 and sheared at 1.0: 0.5 x 4 + 0.5 x 8 = 6.0 times the 0.6 m box, against 7.5 measured
# (168 s against 22.5 s, bench_shear.py --scale 1 2, 2026-12-24) and 6.4-7.2 on 2026-12-18.
PRESET_BOX = {"default": (0.6, 2500), "quick": (0.3, 500)}


def solver_dt_fraction(calibration: dict[str, Any]) -> float:
    """The DEM step (fraction of the critical step) of a ``calibration`` config's shear tests:
    the solver's, at which the bed is deposited."""
    solver = calibration["shear"].get("overrides", {}).get("solver", {})
    return float(solver.get("dt_fraction", SOLVER_DT_FRACTION))


def shear_phase_dt_fraction(calibration: dict[str, Any]) -> float:
    """The step of the consolidation and shear phases: ``shear_dt_fraction`` where the config
    sets one, else the solver's."""
    f = calibration["shear"].get("overrides", {}).get("shear_dt_fraction")
    return solver_dt_fraction(calibration) if f is None else float(f)


def shear_box(calibration: dict[str, Any]) -> tuple[float, int, float, int]:
    """The box length (m) and grain count of a ``calibration`` config's shear tests, then its
    preset's (``PRESET_BOX``): ``overrides`` may change the first two."""
    length0, grains0 = PRESET_BOX[calibration["shear"]["preset"]]
    overrides = calibration["shear"].get("overrides", {})
    return overrides.get("length", length0), overrides.get("n_particles", grains0), length0, grains0


def default_seconds_per_shear(calibration: dict[str, Any]) -> float:
    """Seconds per shear test of a ``calibration`` config when none has been timed: the
    preset's measured time scaled to its steps, the deposit (``DEPOSIT_SHARE`` of the time at
    the measured step) to the solver's, the rest to the shear phases', and both to the box's
    size where the overrides change it (``PRESET_BOX``)."""
    seconds, measured_at = DEFAULT_SECONDS_PER_SHEAR[calibration["shear"]["preset"]]
    length, n_grains, length0, grains0 = shear_box(calibration)
    grains, travel = float(n_grains) / grains0, float(length) / length0
    deposit = DEPOSIT_SHARE * grains * measured_at / solver_dt_fraction(calibration)
    shear = (1.0 - DEPOSIT_SHARE) * grains * travel * measured_at
    return seconds * (deposit + shear / shear_phase_dt_fraction(calibration))


def _shear_label(calibration: dict[str, Any]) -> str:
    """The DEM steps of the default shear time, and the box where the overrides change it."""
    dep, shear = solver_dt_fraction(calibration), shear_phase_dt_fraction(calibration)
    label = f"dt_fraction {dep:g}" if dep == shear else f"dt_fraction {dep:g}, sheared at {shear:g}"
    length, grains, length0, grains0 = shear_box(calibration)
    if (length, grains) != (length0, grains0):
        label += f", in a {length:g} m box of {grains} grains"
    return label


def planned_runs(sampling: dict[str, Any]) -> int:
    """Co-simulations a sampling config asks for: one per distinct terrain.

    Designs of one method are nested, so each method contributes its largest size, and the
    validation sets contribute theirs.
    """
    return len(sampling["methods"]) * max(sampling["sizes"]) + max(sampling["validation_sizes"])


def _soil_pass(calibration: dict[str, Any], n_soils: int) -> int:
    """Shear tests of one pass over the soils (a refinement round or the round trip)."""
    return n_soils * calibration["replicates"]


def planned_shears(calibration: dict[str, Any], n_soils: int) -> int:
    """Direct shear tests a calibration config asks for: one per Latin-hypercube set, and
    ``replicates`` per soil in each refinement round and in the round trip."""
    passes = calibration["refine_rounds"] + 1
    return calibration["n_sets"] + _soil_pass(calibration, n_soils) * passes


def shears_done(results: Path, calibration: dict[str, Any], n_soils: int) -> int:
    """Shear tests behind the calibration outputs already under ``results``: the set records,
    and a whole refinement or round trip once its table exists."""
    return _tests_done(results, "shear", calibration, n_soils)


def _tests_done(results: Path, kind: str, calibration: dict[str, Any], n_soils: int) -> int:
    cal = results / "calibration"
    n = min(len(list((cal / kind).glob("set_*.parquet"))), calibration["n_sets"])
    per_pass = _soil_pass(calibration, n_soils)
    if (cal / "refine_sets.parquet").is_file():
        n += per_pass * calibration["refine_rounds"]
    if (cal / "roundtrip.csv").is_file():
        n += per_pass
    return n


def planned_plates(calibration: dict[str, Any], n_soils: int) -> int:
    """Plate sinkage tests a calibration config asks for: none unless ``plate.enabled``, else
    as many as shear tests (one per set, and beside each soil's replicate shears)."""
    if not calibration.get("plate", {}).get("enabled", False):
        return 0
    return planned_shears(calibration, n_soils)


def plates_done(results: Path, calibration: dict[str, Any], n_soils: int) -> int:
    """Plate tests behind the calibration outputs already under ``results``, as
    :func:`shears_done` counts them (none unless ``plate.enabled``)."""
    if not planned_plates(calibration, n_soils):
        return 0
    return _tests_done(results, "plate", calibration, n_soils)


def records_done(results: Path) -> int:
    """Co-simulations already on disk for the designs sampled under ``results``: the terrain
    ids of the sample manifests that have a record in ``results/cosim`` (records of other
    configs, e.g. another terrain kind, do not count). Without manifests, every record."""
    records = {p.stem for p in (results / "cosim").glob("t*.parquet")}
    manifests = sorted((results / "samples").glob("*.parquet"))
    if not manifests:
        return len(records)
    import pyarrow.parquet as pq

    ids: set[str] = set()
    for path in manifests:
        try:
            ids |= set(pq.read_table(path, columns=["terrain_id"]).column(0).to_pylist())
        except (OSError, KeyError, ValueError):
            continue
    return len(ids & records)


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


def experiments_to_run(
    jobs: Mapping[str, tuple[str | Path, str | Path]],
) -> dict[str, float | None]:
    """The experiment jobs whose output is not there yet: label -> the wall seconds of its last
    timed run (Snakemake's benchmark TSV), None if never timed. ``jobs`` maps each label (its
    first word a key of :data:`DEFAULT_SECONDS_PER_EXPERIMENT`, e.g. ``fig6 gs_220``) to the
    job's output and benchmark paths, as the workflow's rules name them
    (``workflow/rules/common.smk``, onstart)."""
    out: dict[str, float | None] = {}
    for label, (output, tsv) in jobs.items():
        if not Path(output).is_file():
            timed = timed_seconds([Path(tsv)])
            out[label] = timed[-1] if timed else None
    return out


def experiment_priority(kind: str) -> float:
    """Snakemake ``priority`` of an experiment job (``kind`` a key of
    :data:`DEFAULT_SECONDS_PER_EXPERIMENT`): below every other job's 0, so that the experiments
    wait until no co-simulation, shear test or calibration job is ready, and then start longest
    first (Table IV, Table III, Fig. 6, the map, Table V on the default timings). Table IV reads
    every design, so it is ready last; any experiment started before it would leave one core
    idle at the end while Table IV runs alone (about 5 min of the 2026-12-18 campaign)."""
    seconds = DEFAULT_SECONDS_PER_EXPERIMENT[kind]
    if not 0.0 < seconds < 1e4:
        raise ValueError(f"experiment {kind}: {seconds} s is outside (0, 1e4) s")
    return round(seconds / 1e4 - 1.0, 4)


def _experiments(experiments: dict[str, float | None], cores: int) -> tuple[float, str]:
    """Wall seconds and a phrase for the experiment jobs still to run: they follow the
    co-simulations, so their time is the larger of their work over the cores and the longest."""
    seconds = {
        label: DEFAULT_SECONDS_PER_EXPERIMENT[label.split()[0]] if t is None else t
        for label, t in experiments.items()
    }
    n_timed = sum(t is not None for t in experiments.values())
    work, longest = sum(seconds.values()), max(seconds.values(), default=0.0)
    wall = max(longest, work / cores)
    if n_timed == len(seconds):
        source = "as timed before"
    elif n_timed == 0:
        source = "at the default config's times"
    else:
        source = f"{n_timed} as timed before, the rest at the default config's times"
    return wall, (
        f"experiments: {len(seconds)} to run ({source}), {work / 60:.0f} min of work, "
        f"the longest {longest / 60:.0f} min: about {wall / 60:.0f} min"
    )


def _per_job(
    timings: list[float] | None, default: float, default_source: str, what: str
) -> tuple[float, str]:
    """Seconds per job and where they come from: the mean of three or more timings (the jobs'
    total is their count times the mean; their times are skewed, the median falls short of
    it), else the default."""
    if timings and len(timings) >= 3:
        return statistics.fmean(timings), f"mean of {len(timings)} timed {what}"
    return default, default_source


def estimate(
    sampling: dict[str, Any],
    terrain: str,
    cores: int,
    done: int = 0,
    timings: list[float] | None = None,
    calibration: dict[str, Any] | None = None,
    n_soils: int = 5,
    shears_done: int = 0,
    shear_timings: list[float] | None = None,
    experiments: dict[str, float | None] | None = None,
    plates_done: int = 0,
    plate_timings: list[float] | None = None,
) -> str:
    """Runs to do, seconds per run (measured or default) and a wall-time estimate; with
    ``calibration`` (its config section) the shear tests still to do as well (and the plate
    tests, with ``plate.enabled``), with ``experiments`` (``experiments_to_run``) the
    experiment jobs, and the total.

    ``timings`` should be those of the same terrain kind; ``shears_done`` (``plates_done``)
    counts the shear (plate) tests already behind the outputs on disk (sets, refinement,
    round trip).
    """
    cores = max(cores, 1)
    total = planned_runs(sampling)
    todo = max(total - done, 0)
    per_run, source = _per_job(
        timings, DEFAULT_SECONDS_PER_RUN[terrain], f"default for {terrain} terrain", "runs"
    )
    seconds = todo * per_run / cores
    line = (
        f"gspknn campaign: {total} co-simulations ({done} done, {todo} to run) at "
        f"{per_run:.1f} s each ({source}) on {cores} core(s): about {seconds / 60:.0f} min"
    )
    parts, wall = [line], seconds
    if calibration is not None:
        shear_seconds, shear_line = _shears(calibration, n_soils, shears_done, shear_timings, cores)
        parts.append(shear_line)
        wall += shear_seconds
        if planned_plates(calibration, n_soils):
            plate_seconds, plate_line = _plates(
                calibration, n_soils, plates_done, plate_timings, cores
            )
            parts.append(plate_line)
            wall += plate_seconds
    if experiments is not None:
        exp_seconds, exp_line = _experiments(experiments, cores)
        parts.append(exp_line)
        wall += exp_seconds
    if len(parts) == 1:
        return line
    return "; ".join(parts) + f"; in all about {wall / 60:.0f} min"


def _shears(
    calibration: dict[str, Any],
    n_soils: int,
    shears_done: int,
    shear_timings: list[float] | None,
    cores: int,
) -> tuple[float, str]:
    n_shear = planned_shears(calibration, n_soils)
    todo = max(n_shear - shears_done, 0)
    preset = calibration["shear"]["preset"]
    per_shear, src = _per_job(
        shear_timings,
        default_seconds_per_shear(calibration),
        f"default for the {preset} preset at {_shear_label(calibration)}",
        "shear jobs",
    )
    seconds = todo * per_shear / cores
    return seconds, (
        f"calibration: {n_shear} shear tests ({shears_done} done, {todo} to run) "
        f"at {per_shear:.0f} s each ({src}): about {seconds / 60:.0f} min"
    )


def _plates(
    calibration: dict[str, Any],
    n_soils: int,
    plates_done: int,
    plate_timings: list[float] | None,
    cores: int,
) -> tuple[float, str]:
    n_plate = planned_plates(calibration, n_soils)
    todo = max(n_plate - plates_done, 0)
    preset = calibration["plate"]["preset"]
    per_plate, src = _per_job(
        plate_timings,
        DEFAULT_SECONDS_PER_PLATE[preset],
        f"default for the {preset} preset",
        "plate jobs",
    )
    seconds = todo * per_plate / cores
    return seconds, (
        f"plate tests: {n_plate} ({plates_done} done, {todo} to run) at {per_plate:.0f} s "
        f"each ({src}): about {seconds / 60:.0f} min"
    )

# Config validation first, then the helpers every rule file uses.
import json
from pathlib import Path

import pandas as pd

from snakemake.utils import validate

from gspknn.campaign import experiment_priority
from gspknn.config import canonical_json, check_consistency
from gspknn.evaluation.stage import design_roles
from gspknn.sampling import design_names
from gspknn.sampling.designs import simulator_key

# JSON Schema 2020-12 (fills defaults, names the field at fault), then the range-order and
# conditional checks a schema cannot express.
validate(config, "../../gspknn/schemas/config.schema.yaml")
check_consistency(config)

DESIGNS = design_names(config["sampling"])
ROLES = design_roles(config["sampling"])
# Snakemake's per-job timings (benchmark:); the campaign estimate at start reads them back
BENCHMARKS = "results/benchmarks"
# the experiments of rule table_experiment (one per table of section V that is not Fig. 6's)
TABLE_EXPERIMENTS = ("table3", "table4", "table5")
# table file name -> the kind `gspknn table` writes
TABLE_KINDS = {
    "fig6": "fig6",
    "table2": "II",
    "table3": "III",
    "table4": "IV",
    "table5": "V",
}


def simulator_json():
    """The cosim settings that enter terrain ids and co-simulation results (the DEM fidelity
    only on the DEM terrain), for `params:` of the rules that use them."""
    return canonical_json(simulator_key(config["cosim"]))


def cfg_json(*keys):
    """A config subtree as canonical JSON, for `params:` (so the params trigger sees it)."""
    node = config
    for key in keys:
        node = node[key]
    return canonical_json(node)


def cfg_json_keys(section, *keys):
    """Some keys of one config section as canonical JSON: a rule that reads only these is
    not rerun by the params trigger when the section's other keys change."""
    return canonical_json({key: config[section][key] for key in keys})


def cfg_json_many(*sections):
    """Several top-level config sections as one canonical JSON object."""
    return canonical_json({key: config[key] for key in sections})


def _dataset(design):
    return f"results/datasets/{design}.parquet"


def _dataset_args(designs):
    return " ".join(f"--dataset {d}={_dataset(d)}" for d in designs)


def experiment_designs(kind):
    """Designs an experiment of section V reads (see gspknn.evaluation.stage)."""
    if kind == "table3":
        return [ROLES["main"]]
    if kind == "table4":
        return ROLES["table4"] + [ROLES["holdout"]]
    return [ROLES["main"]] + ROLES["validation"]


def table_inputs(wildcards):
    """Experiment outputs behind one table: Fig. 6 runs for fig6 and Table II."""
    if wildcards.table in ("fig6", "table2"):
        return expand("results/experiments/fig6/{design}.parquet", design=ROLES["fig6"])
    return f"results/experiments/{wildcards.table}.parquet"


def get_final_output():
    """Targets of the default rule, all: everything the implemented stages produce."""
    return [
        rules.plot_terrain.output.preview,
        rules.sample.output.fits,
        *expand(rules.collect_dataset.output.dataset, design=DESIGNS),
        *expand("results/tables/{table}.csv", table=TABLE_KINDS),
        rules.plot_fig5.output.png,
        rules.plot_fig6.output.png,
        rules.plot_fig7.output.png,
        rules.mobility_map.output.classes,
        rules.write_report.output.md,
        rules.calibrate_svm.output.figure,
        rules.roundtrip.output.csv,
    ]


def terrain_inputs(wildcards):
    """The soil table, and the user's GeoTIFFs when the source is geotiff."""
    inputs = {"soil_table": config["terrain"]["soil_table"]}
    if config["terrain"]["source"] == "geotiff":
        inputs["elevation"] = config["terrain"]["geotiff"]["elevation"]
        inputs["soil_id"] = config["terrain"]["geotiff"]["soil_id"]
    return inputs


def _manifests():
    """The sampling checkpoint's manifests (raises until the checkpoint has run)."""
    return checkpoints.sample.get().output.manifests


def design_runs(wildcards):
    """Co-simulation records of one design's terrains, from its manifest."""
    manifest = next(m for m in _manifests() if Path(m).stem == wildcards.design)
    ids = pd.read_parquet(manifest, columns=["terrain_id"])["terrain_id"]
    return expand("results/cosim/{terrain_id}.parquet", terrain_id=ids)


_TERRAINS = {}


def cosim_inputs(wildcards):
    """The calibration SVM is an input of every DEM co-simulation (its micro-parameters)."""
    if config["cosim"]["terrain"] == "dem":
        return {"model": "results/calibration/svm.joblib"}
    return {}


def terrain_parameters(terrain_id):
    """(c, phi, slope) of a terrain id, looked up in the manifests (not an input of the job:
    a rewritten manifest must not rerun simulations whose terrain did not change). Read by
    path, not through the checkpoint: a job run on a cluster node builds its own DAG, which
    holds no sampling checkpoint, so checkpoints.sample.get() would fail there."""
    key = tuple((m, Path(m).stat().st_mtime_ns) for m in rules.sample.output.manifests)
    if key not in _TERRAINS:
        cols = ["terrain_id", "c_kpa", "phi_deg", "slope_deg"]
        table = pd.concat([pd.read_parquet(m, columns=cols) for m, _ in key])
        _TERRAINS.clear()
        _TERRAINS[key] = table.drop_duplicates("terrain_id").set_index("terrain_id")
    row = _TERRAINS[key].loc[terrain_id]
    return {k: repr(float(row[k])) for k in ("c_kpa", "phi_deg", "slope_deg")}


def experiment_jobs():
    """label -> (output, benchmark TSV) of each experiment job, from the rules themselves."""

    def paths(rule, output, **wildcards):
        return expand(output, **wildcards)[0], expand(rule.benchmark, **wildcards)[0]

    fig6, table = rules.fig6_experiment, rules.table_experiment
    return {
        **{f"fig6 {d}": paths(fig6, fig6.output.runs, design=d) for d in ROLES["fig6"]},
        **{k: paths(table, table.output.table, kind=k) for k in TABLE_EXPERIMENTS},
        "map": paths(rules.mobility_map, rules.mobility_map.output.predictions),
    }


onstart:
    from gspknn.campaign import (
        estimate,
        experiments_to_run,
        plates_done,
        records_done,
        shears_done,
        timed_seconds,
    )

    terrain = config["cosim"]["terrain"]
    n_soils = len(pd.read_csv(config["terrain"]["soil_table"]))
    print(
        estimate(
            config["sampling"],
            terrain,
            workflow.cores,
            records_done(Path("results")),
            timed_seconds(Path(BENCHMARKS, "run_cosim", terrain).glob("*.tsv")),
            calibration=config["calibration"],
            n_soils=n_soils,
            shears_done=shears_done(
                Path("results"), config["calibration"], n_soils
            ),
            shear_timings=timed_seconds(
                Path(BENCHMARKS, "shear_test").glob("*.tsv")
            ),
            experiments=experiments_to_run(experiment_jobs()),
            plates_done=plates_done(
                Path("results"), config["calibration"], n_soils
            ),
            plate_timings=timed_seconds(
                Path(BENCHMARKS, "plate_test").glob("*.tsv")
            ),
        )
    )

# DEM micro-parameter calibration (paper section III-B): Latin-hypercube sets of the contact
# parameters, one direct-shear job per set (its three pressures inside; with
# calibration.plate.enabled a plate-sinkage job per set as well), the SVM that maps (c, phi)
# (and the plate pressure) back to the micro-parameters, its refinement near the Table I
# soils, and the round trip on them. Each rule gets only the calibration keys it reads, so
# that a change to the SVM or the refinement does not rerun the 80 shear jobs.


rule calibration_design:
    output:
        design="results/calibration/micro_sets.parquet",
    log:
        "logs/calibration_design.log",
    conda:
        "../../envs/gspknn.yaml"
    params:
        calibration=cfg_json_keys("calibration", "n_sets", "ranges"),
        seed=config["seed"],
    shell:
        "gspknn calibration-design --params {params.calibration:q} --seed {params.seed}"
        " --out {output.design} > {log} 2>&1"


rule shear_test:
    input:
        design=rules.calibration_design.output.design,
    output:
        record="results/calibration/shear/set_{i}.parquet",
        curves="results/calibration/curves/set_{i}.parquet",
    log:
        "logs/shear_test/set_{i}.log",
    benchmark:
        f"{BENCHMARKS}/shear_test/set_{{i}}.tsv"
    wildcard_constraints:
        i="[0-9]+",
    conda:
        "../../envs/gspknn.yaml"
    threads: 1
    resources:
        mem_mb=2000,
        runtime=30,
    params:
        calibration=cfg_json_keys("calibration", "pressures_kpa", "shear", "device"),
        seed=config["seed"],
    shell:
        "gspknn shear --design {input.design} --set {wildcards.i}"
        " --params {params.calibration:q} --seed {params.seed}"
        " --out {output.record} --curves {output.curves} > {log} 2>&1"


rule plate_test:
    input:
        design=rules.calibration_design.output.design,
    output:
        record="results/calibration/plate/set_{i}.parquet",
    log:
        "logs/plate_test/set_{i}.log",
    benchmark:
        f"{BENCHMARKS}/plate_test/set_{{i}}.tsv"
    wildcard_constraints:
        i="[0-9]+",
    conda:
        "../../envs/gspknn.yaml"
    threads: 1
    resources:
        mem_mb=2000,
        runtime=30,
    params:
        calibration=cfg_json_keys("calibration", "plate", "device"),
        seed=config["seed"],
    shell:
        "gspknn plate --design {input.design} --set {wildcards.i}"
        " --params {params.calibration:q} --seed {params.seed}"
        " --out {output.record} > {log} 2>&1"


rule calibrate_svm:
    input:
        records=expand(
            "results/calibration/shear/set_{i}.parquet",
            i=range(config["calibration"]["n_sets"]),
        ),
        plates=(
            expand(
                "results/calibration/plate/set_{i}.parquet",
                i=range(config["calibration"]["n_sets"]),
            )
            if config["calibration"]["plate"]["enabled"]
            else []
        ),
    output:
        table="results/calibration/table.parquet",
        model="results/calibration/svm_lhs.joblib",
        metrics="results/calibration/metrics.json",
        figure=report("results/calibration/fig3.png", category="Calibration"),
    log:
        "logs/calibrate_svm.log",
    conda:
        "../../envs/gspknn.yaml"
    params:
        calibration=cfg_json_keys("calibration", "n_sets", "n_train", "svm", "plate"),
        seed=config["seed"],
        plates=lambda wildcards, input: (
            f"--plates {' '.join(input.plates)}" if input.plates else ""
        ),
    shell:
        "gspknn calibrate --records {input.records} {params.plates}"
        " --params {params.calibration:q}"
        " --seed {params.seed} --out-table {output.table} --out-model {output.model}"
        " --out-metrics {output.metrics} --out-figure {output.figure} > {log} 2>&1"


rule refine_svm:
    input:
        table=rules.calibrate_svm.output.table,
        soil_table=config["terrain"]["soil_table"],
    output:
        model="results/calibration/svm.joblib",
        sets="results/calibration/refine_sets.parquet",
        metrics="results/calibration/refine_metrics.json",
    log:
        "logs/refine_svm.log",
    conda:
        "../../envs/gspknn.yaml"
    threads: 15  # one process per soil and replicate, capped by --cores
    params:
        calibration=cfg_json_keys(
            "calibration",
            "n_sets",
            "n_train",
            "svm",
            "refine_rounds",
            "refine_step",
            "replicates",
            "pressures_kpa",
            "shear",
            "plate",
            "device",
        ),
        seed=config["seed"],
    shell:
        "gspknn refine-calibration --table {input.table} --soil-table {input.soil_table}"
        " --params {params.calibration:q} --seed {params.seed} --jobs {threads}"
        " --out-model {output.model} --out-sets {output.sets}"
        " --out-metrics {output.metrics} > {log} 2>&1"


rule roundtrip:
    input:
        model=rules.refine_svm.output.model,
        soil_table=config["terrain"]["soil_table"],
    output:
        csv=report("results/calibration/roundtrip.csv", category="Calibration"),
    log:
        "logs/roundtrip.log",
    conda:
        "../../envs/gspknn.yaml"
    threads: 15  # one process per soil and replicate, capped by --cores
    params:
        calibration=cfg_json_keys(
            "calibration", "replicates", "pressures_kpa", "shear", "plate", "device"
        ),
        seed=config["seed"],
    shell:
        "gspknn roundtrip --model {input.model} --soil-table {input.soil_table}"
        " --params {params.calibration:q} --seed {params.seed} --jobs {threads}"
        " --out {output.csv} > {log} 2>&1"


rule calibration:
    """Target: the calibration alone (`snakemake -j2 calibration`)."""
    input:
        rules.calibrate_svm.output.metrics,
        rules.refine_svm.output.metrics,
        rules.roundtrip.output.csv,

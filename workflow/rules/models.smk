# PKNN and the baselines (paper sections IV-V): the experiments behind Fig. 6 and Tables II-V,
# and the model that draws the global mobility map (Fig. 7). Training settings reach the jobs
# through params, so a PKNN or PSO change reruns these rules and what reads them only.


rule fig6_experiment:
    input:
        dataset="results/datasets/{design}.parquet",
    output:
        runs="results/experiments/fig6/{design}.parquet",
    log:
        "logs/fig6_experiment/{design}.log",
    benchmark:
        f"{BENCHMARKS}/fig6_experiment/{{design}}.tsv"
    priority: experiment_priority("fig6")
    conda:
        "../../envs/gspknn.yaml"
    threads: 1
    resources:
        mem_mb=3000,
    params:
        evaluation=cfg_json_many("evaluation", "models"),
        tracking=cfg_json("tracking"),
        seed=config["seed"],
    shell:
        "gspknn experiment --kind fig6 --dataset {wildcards.design}={input.dataset}"
        " --params {params.evaluation:q} --seed {params.seed} --tracking {params.tracking:q}"
        " --out {output.runs} > {log} 2>&1"


rule table_experiment:
    input:
        datasets=lambda w: [_dataset(d) for d in experiment_designs(w.kind)],
    output:
        table="results/experiments/{kind}.parquet",
        runs="results/experiments/{kind}_runs.parquet",
    log:
        "logs/table_experiment/{kind}.log",
    benchmark:
        f"{BENCHMARKS}/table_experiment/{{kind}}.tsv"
    wildcard_constraints:
        kind="|".join(TABLE_EXPERIMENTS),
    priority: lambda w: experiment_priority(w.kind)
    conda:
        "../../envs/gspknn.yaml"
    threads: 1
    resources:
        mem_mb=3000,
    params:
        datasets=lambda w: _dataset_args(experiment_designs(w.kind)),
        evaluation=cfg_json_many("evaluation", "models"),
        tracking=cfg_json("tracking"),
        seed=config["seed"],
    shell:
        "gspknn experiment --kind {wildcards.kind} {params.datasets}"
        " --params {params.evaluation:q} --seed {params.seed} --tracking {params.tracking:q}"
        " --out {output.table} --runs {output.runs} > {log} 2>&1"


rule mobility_map:
    input:
        dataset=_dataset(ROLES["main"]),
        rasters=rules.terrain.output.table,
    output:
        model="results/models/map_model.joblib",
        predictions="results/map/predictions.parquet",
        classes="results/map/mobility_class.tif",
        speed="results/map/mobility_speed.tif",
        timing="results/map/timing.json",
    log:
        "logs/mobility_map.log",
    benchmark:
        f"{BENCHMARKS}/mobility_map.tsv"
    priority: experiment_priority("map")
    conda:
        "../../envs/gspknn.yaml"
    threads: 1
    resources:
        mem_mb=3000,
    params:
        design=ROLES["main"],
        evaluation=cfg_json_many("evaluation", "models"),
        tracking=cfg_json("tracking"),
        seed=config["seed"],
    shell:
        "gspknn mobility-map --dataset {params.design}={input.dataset} --rasters {input.rasters}"
        " --params {params.evaluation:q} --seed {params.seed} --tracking {params.tracking:q}"
        " --out-model {output.model} --out-predictions {output.predictions}"
        " --out-class {output.classes} --out-speed {output.speed}"
        " --out-timing {output.timing} > {log} 2>&1"

# Co-simulation stage (paper section III-C): one job per sampled terrain, keyed by its content
# id, then one dataset per design. A terrain shared by several designs is simulated once.


wildcard_constraints:
    terrain_id="t[0-9a-f]{16}",
    design="[a-z]+_[0-9]+",


rule run_cosim:
    input:
        unpack(cosim_inputs),
    output:
        record="results/cosim/{terrain_id}.parquet",
    log:
        "logs/run_cosim/{terrain_id}.log",
    benchmark:
        f"{BENCHMARKS}/run_cosim/{config['cosim']['terrain']}/{{terrain_id}}.tsv"
    conda:
        "../../envs/gspknn.yaml"
    threads: 1
    resources:
        mem_mb=1500,
        runtime=30,
    params:
        c=lambda w: terrain_parameters(w.terrain_id)["c_kpa"],
        phi=lambda w: terrain_parameters(w.terrain_id)["phi_deg"],
        slope=lambda w: terrain_parameters(w.terrain_id)["slope_deg"],
        cosim=simulator_json(),
        model=lambda w, input: (
            f"--model {input.model}" if "model" in input.keys() else ""
        ),
    shell:
        "gspknn cosim --terrain-id {wildcards.terrain_id} --c {params.c} --phi {params.phi}"
        " --slope {params.slope} --params {params.cosim:q} {params.model}"
        " --out {output.record} > {log} 2>&1"


rule collect_dataset:
    input:
        manifest="results/samples/{design}.parquet",
        runs=design_runs,
    output:
        dataset="results/datasets/{design}.parquet",
    log:
        "logs/collect_dataset/{design}.log",
    conda:
        "../../envs/gspknn.yaml"
    shell:
        "gspknn collect --manifest {input.manifest} --runs {input.runs}"
        " --out {output.dataset} > {log} 2>&1"


rule datasets:
    """Target: every design simulated and collected (`snakemake -j2 datasets`)."""
    input:
        expand(rules.collect_dataset.output.dataset, design=DESIGNS),

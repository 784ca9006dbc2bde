# Tables II-V beside the paper's numbers, Figs. 5-7 and the report. Plot settings reach only
# the figure rules, so changing one redraws that figure and nothing else.


rule table:
    input:
        experiment=table_inputs,
    output:
        csv=report("results/tables/{table}.csv", category="Tables"),
        md="results/tables/{table}.md",
    log:
        "logs/table/{table}.log",
    wildcard_constraints:
        table="table2|table3|table4|table5|fig6",
    conda:
        "../../envs/gspknn.yaml"
    params:
        kind=lambda w: TABLE_KINDS[w.table],
        evaluation=cfg_json_many("evaluation", "models"),
        seed=config["seed"],
    shell:
        "gspknn table --kind {params.kind} --input {input.experiment}"
        " --params {params.evaluation:q} --seed {params.seed}"
        " --csv {output.csv} --md {output.md} > {log} 2>&1"


rule plot_fig5:
    input:
        dataset=f"results/datasets/{ROLES['main']}.parquet",
    output:
        png=report("results/figures/fig5.png", category="Figures"),
    log:
        "logs/plot_fig5.log",
    conda:
        "../../envs/gspknn.yaml"
    params:
        evaluation=cfg_json_many("evaluation", "models"),
        seed=config["seed"],
        dpi=config["figures"]["dpi"],
    shell:
        "gspknn plot --figure fig5 --input {input.dataset} --params {params.evaluation:q}"
        " --seed {params.seed} --dpi {params.dpi} --out {output.png} > {log} 2>&1"


rule plot_fig6:
    input:
        table="results/tables/fig6.csv",
    output:
        png=report("results/figures/fig6.png", category="Figures"),
    log:
        "logs/plot_fig6.log",
    conda:
        "../../envs/gspknn.yaml"
    params:
        evaluation=cfg_json_many("evaluation", "models"),
        seed=config["seed"],
        dpi=config["figures"]["dpi"],
    shell:
        "gspknn plot --figure fig6 --input {input.table} --params {params.evaluation:q}"
        " --seed {params.seed} --dpi {params.dpi} --out {output.png} > {log} 2>&1"


rule plot_fig7:
    input:
        predictions=rules.mobility_map.output.predictions,
        timing=rules.mobility_map.output.timing,
        rasters=rules.terrain.output.table,
    output:
        png=report("results/figures/fig7.png", category="Figures"),
    log:
        "logs/plot_fig7.log",
    conda:
        "../../envs/gspknn.yaml"
    params:
        evaluation=cfg_json_many("evaluation", "models"),
        seed=config["seed"],
        dpi=config["figures"]["dpi"],
    shell:
        "gspknn plot --figure fig7 --input {input.predictions} --rasters {input.rasters}"
        " --timing {input.timing} --params {params.evaluation:q} --seed {params.seed}"
        " --dpi {params.dpi} --out {output.png} > {log} 2>&1"


rule write_report:
    input:
        tables=expand("results/tables/{table}.csv", table=TABLE_KINDS),
        datasets=expand("results/datasets/{design}.parquet", design=DESIGNS),
        rasters=rules.terrain.output.table,
        timing=rules.mobility_map.output.timing,
    output:
        md=report("results/report.md", category="Report"),
    log:
        "logs/write_report.log",
    conda:
        "../../envs/gspknn.yaml"
    params:
        tables=" ".join(
            f"--table {TABLE_KINDS[t]}=results/tables/{t}.csv" for t in TABLE_KINDS
        ),
        datasets=_dataset_args(DESIGNS),
        figures=" ".join(
            f"--figure fig{i}=results/figures/fig{i}.png" for i in (5, 6, 7)
        ),
        evaluation=cfg_json_many("evaluation", "models"),
        simulator=simulator_json(),
        seed=config["seed"],
    shell:
        "gspknn report {params.tables} {params.datasets} {params.figures}"
        " --rasters {input.rasters} --timing {input.timing} --params {params.evaluation:q}"
        " --simulator {params.simulator:q} --seed {params.seed} --out {output.md} > {log} 2>&1"

# Sampling stage (paper section III-A): GS, random and LHS designs and the validation terrains.
# A checkpoint: the co-simulation jobs fan out over the terrain ids these manifests hold.


checkpoint sample:
    input:
        rasters=rules.terrain.output.table,
    output:
        manifests=expand("results/samples/{design}.parquet", design=DESIGNS),
        fits="results/samples/soil_gaussians.csv",
    log:
        "logs/sample.log",
    benchmark:
        f"{BENCHMARKS}/sample.tsv"
    conda:
        "../../envs/gspknn.yaml"
    params:
        sampling=cfg_json("sampling"),
        simulator=simulator_json(),
        tracking=cfg_json("tracking"),
        seed=config["seed"],
    shell:
        "gspknn sample --rasters {input.rasters} --params {params.sampling:q}"
        " --simulator {params.simulator:q} --tracking {params.tracking:q}"
        " --seed {params.seed} --manifests {output.manifests} --fits {output.fits}"
        " > {log} 2>&1"


rule samples:
    """Target: stop after sampling (`snakemake -j2 samples`)."""
    input:
        rules.plot_terrain.output.preview,
        rules.sample.output.manifests,
        rules.sample.output.fits,

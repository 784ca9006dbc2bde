# Terrain stage (paper section II): the raster map with slope, soil ID, c and phi.


rule terrain:
    input:
        unpack(terrain_inputs),
    output:
        table="results/terrain/rasters.parquet",
        slope="results/terrain/slope.tif",
        soil="results/terrain/soil_id.tif",
    log:
        "logs/terrain.log",
    benchmark:
        f"{BENCHMARKS}/terrain.tsv"
    conda:
        "../../envs/gspknn.yaml"
    params:
        terrain=cfg_json("terrain"),
        seed=config["seed"],
    shell:
        "gspknn terrain --params {params.terrain:q} --seed {params.seed}"
        " --soil-table {input.soil_table} --out-table {output.table}"
        " --out-slope {output.slope} --out-soil {output.soil} > {log} 2>&1"


rule plot_terrain:
    input:
        table=rules.terrain.output.table,
    output:
        preview="results/terrain/preview.png",
    log:
        "logs/plot_terrain.log",
    conda:
        "../../envs/gspknn.yaml"
    params:
        dpi=config["preview"]["dpi"],
    shell:
        "gspknn plot-terrain --rasters {input.table} --dpi {params.dpi}"
        " --out {output.preview} > {log} 2>&1"

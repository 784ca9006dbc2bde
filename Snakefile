# GS-PKNN: ground-vehicle mobility maps for large off-road terrains.
#   snakemake -j2                                   # the default campaign (config/config.yaml)
#   snakemake -j2 --configfile config/quick.yaml    # a tiny run
#   snakemake -j2 samples                           # stop after sampling
from snakemake.utils import min_version

min_version("9.0")


configfile: "config/config.yaml"


include: "workflow/rules/common.smk"
include: "workflow/rules/terrain.smk"
include: "workflow/rules/sampling.smk"
include: "workflow/rules/calibration.smk"
include: "workflow/rules/cosim.smk"
include: "workflow/rules/models.smk"
include: "workflow/rules/evaluation.smk"


rule all:
    default_target: True
    input:
        get_final_output(),

# Config validation first, then the helpers every rule file uses.
import json

from snakemake.utils import validate

from gspknn.config import canonical_json, check_consistency
from gspknn.sampling import design_names

# JSON Schema 2020-12 (fills defaults, names the field at fault), then the range-order and
# conditional checks a schema cannot express.
validate(config, "../../gspknn/schemas/config.schema.yaml")
check_consistency(config)

DESIGNS = design_names(config["sampling"])


def cfg_json(*keys):
    """A config subtree as canonical JSON, for `params:` (so the params trigger sees it)."""
    node = config
    for key in keys:
        node = node[key]
    return canonical_json(node)


def get_final_output():
    """Targets of the default rule, all: everything the implemented stages produce."""
    return [
        rules.plot_terrain.output.preview,
        *rules.sample.output.manifests,
        rules.sample.output.fits,
    ]


def terrain_inputs(wildcards):
    """The soil table, and the user's GeoTIFFs when the source is geotiff."""
    inputs = {"soil_table": config["terrain"]["soil_table"]}
    if config["terrain"]["source"] == "geotiff":
        inputs["elevation"] = config["terrain"]["geotiff"]["elevation"]
        inputs["soil_id"] = config["terrain"]["geotiff"]["soil_id"]
    return inputs

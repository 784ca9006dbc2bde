"""Configuration: the JSON schema, readable validation errors, and canonical JSON.

The same schema validates the merged Snakemake config (``workflow/rules/common.smk``) and the
subtree each CLI stage receives through ``--params``, so a bad value is caught with the same
message whichever way a stage is started. Errors name the field by its dotted path.
"""

from __future__ import annotations

import copy
import hashlib
import json
import math
from functools import cache
from importlib import resources
from typing import Any

import yaml
from jsonschema import Draft202012Validator, validators

SCHEMA_RESOURCE = "schemas/config.schema.yaml"

#: Version of the co-simulation models (vehicle, powertrain, terrains, protocol). It enters every
#: terrain's content id, so results cached under results/cosim/ are not reused after a change
#: that alters them: bump it with any such change.
SIMULATOR_VERSION = "2026.12-2"

#: Version of the DEM terrain model (grains, patches, how a wheel is set down). It enters only
#: the ids of DEM runs, so a change to the DEM terrain alone reruns the DEM co-simulations and
#: keeps the rigid and Bekker-Wong ones. 2026.12-1: the wheel is set down touching the highest
#: grain under its tyre (before: at one radius above the bed's mean surface, often in a grain).
#: 2026.12-2: a tyre below the bed's floor ends the run (``DugIn``;
#: before, the wheel sank on through the floor until the chassis tipped or the grains blew up).
DEM_TERRAIN_VERSION = "2026.12-2"


class ConfigError(ValueError):
    """A configuration value of the wrong type, out of range, or inconsistent with another."""


@cache
def _schema() -> dict[str, Any]:
    text = resources.files("gspknn").joinpath(SCHEMA_RESOURCE).read_text()
    # libyaml's loader where PyYAML has it: every workflow job validates its config section,
    # and the pure-Python loader takes about 0.1 s over the schema
    return yaml.load(text, Loader=getattr(yaml, "CSafeLoader", yaml.SafeLoader))


def load_schema() -> dict[str, Any]:
    """The config JSON schema (a fresh copy)."""
    return copy.deepcopy(_schema())


def _with_defaults(validator_class: type) -> type:
    """Extend a validator so that it fills in ``default`` values, as snakemake.utils does."""
    validate_properties = validator_class.VALIDATORS["properties"]

    def set_defaults(validator, properties, instance, schema):  # type: ignore[no-untyped-def]
        if isinstance(instance, dict):
            for name, sub in properties.items():
                if "default" in sub and name not in instance:
                    instance[name] = copy.deepcopy(sub["default"])
        yield from validate_properties(validator, properties, instance, schema)

    return validators.extend(validator_class, {"properties": set_defaults})


_Filling = _with_defaults(Draft202012Validator)


def _path(prefix: str, error_path: Any) -> str:
    out = prefix
    for part in error_path:
        out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else str(part))
    return out or "<config>"


def _schema_errors(instance: Any, schema: dict[str, Any], prefix: str) -> list[str]:
    validator = _Filling(schema)
    errors = sorted(validator.iter_errors(instance), key=lambda e: list(map(str, e.path)))
    return [f"{_path(prefix, e.path)}: {e.message}" for e in errors]


def _ordered_pair(errors: list[str], value: Any, where: str) -> None:
    if isinstance(value, list) and len(value) == 2 and not value[0] < value[1]:
        errors.append(f"{where}: range must be [min, max] with min < max, got {value}")


def _semantic_errors(section: str, node: Any, given: set[str] | None = None) -> list[str]:
    """Checks a JSON schema cannot express (ordered ranges, conditional requirements).

    ``given``: the keys the caller supplied before the schema filled in defaults (None: all);
    a check between two keys runs only when both were given, so that a rule may pass a
    section's subset (the keys it reads) without tripping over a default of another.
    """
    errors: list[str] = []
    if not isinstance(node, dict):
        return errors
    if section == "sampling":
        _ordered_pair(errors, node.get("slope_deg"), "sampling.slope_deg")
        domain = node.get("domain", {})
        for key in ("c_kpa", "phi_deg"):
            _ordered_pair(errors, domain.get(key), f"sampling.domain.{key}")
    if section == "calibration":
        for key, pair in node.get("ranges", {}).items():
            if isinstance(pair, list) and len(pair) == 2 and not pair[0] <= pair[1]:
                errors.append(f"calibration.ranges.{key}: range must be [min, max], got {pair}")
        both = given is None or {"n_train", "n_sets"} <= given
        if both and node.get("n_train", 0) >= node.get("n_sets", 1):
            errors.append("calibration.n_train: must be smaller than calibration.n_sets")
    if section == "evaluation":
        _ordered_pair(errors, node.get("speed_range_kmh"), "evaluation.speed_range_kmh")
    if section == "terrain" and node.get("source") == "geotiff":
        for key in ("elevation", "soil_id"):
            if not node.get("geotiff", {}).get(key):
                errors.append(f"terrain.geotiff.{key}: required when terrain.source is geotiff")
    return errors


def _raise(errors: list[str], what: str) -> None:
    if errors:
        lines = "\n".join(f"  - {e}" for e in errors)
        raise ConfigError(f"invalid {what} ({len(errors)} error(s)):\n{lines}")


def check_consistency(config: dict[str, Any]) -> dict[str, Any]:
    """What a JSON schema cannot say: ordered ranges and conditional requirements.

    Run after the schema check (``snakemake.utils.validate`` in the workflow, or
    :func:`validate_config`); raises :class:`ConfigError` naming each field at fault.
    """
    errors = _non_finite_errors(config, "")
    for section, node in config.items():
        errors += _semantic_errors(section, node)
    errors += _dem_grain_errors(config)
    _raise(errors, "config")
    return config


def _non_finite_errors(node: Any, prefix: str) -> list[str]:
    """Every infinite or NaN number in ``node``: settings travel as JSON (the rules' params,
    the content ids' hash), and JSON has neither."""
    if isinstance(node, dict | list | tuple):
        items = node.items() if isinstance(node, dict) else enumerate(node)
        return [e for k, v in items for e in _non_finite_errors(v, _path(prefix, [k]))]
    if not (isinstance(node, float) and not math.isfinite(node)):
        return []
    # e.g. a rigid centre lock: any torque the driveline never reaches
    hint = " (for no limit, a limit never reached, e.g. 1.0e+9)" if math.isinf(node) else ""
    return [f"{prefix}: must be a finite number, got {node}: settings travel as JSON, which"
            f" has no infinity or NaN{hint}"]  # fmt: skip


def _dem_grain_errors(config: dict[str, Any]) -> list[str]:
    """On the DEM terrain the grains must be those the calibration sheared: the SVM's
    micro-parameters belong to one grain radius and density."""
    cosim, cal = config.get("cosim", {}), config.get("calibration", {})
    if not isinstance(cosim, dict) or cosim.get("terrain") != "dem" or not isinstance(cal, dict):
        return []
    from gspknn.cosim.dem_terrain import DemTerrainSettings
    from gspknn.dem.shear import ShearSettings

    shear = cal.get("shear", {})
    base = ShearSettings.quick() if shear.get("preset") == "quick" else ShearSettings()
    dem = DemTerrainSettings()
    errors = []
    for key, cal_key in (("radius", "radius"), ("density", "density")):
        want = float(shear.get("overrides", {}).get(cal_key, getattr(base, cal_key)))
        got = float(cosim.get("dem", {}).get(key, getattr(dem, key)))
        if abs(got - want) > 1e-12 * max(abs(want), 1.0):
            errors.append(
                f"cosim.dem.{key}: {got} differs from the calibration's grains "
                f"(calibration.shear {cal_key} = {want}); the SVM's micro-parameters belong "
                "to the grains it was calibrated with"
            )
    return errors


def validate_config(config: dict[str, Any]) -> dict[str, Any]:
    """Validate a whole config in place (defaults filled in) and return it.

    Raises :class:`ConfigError` listing every problem with its dotted field path.
    """
    _raise(_schema_errors(config, load_schema(), ""), "config")
    return check_consistency(config)


def validate_section(section: str, node: Any) -> Any:
    """Validate one top-level config subtree (as passed to a CLI stage) in place."""
    schema = load_schema()
    if section not in schema["properties"]:
        raise ConfigError(f"unknown config section {section!r}")
    given = set(node) if isinstance(node, dict) else None
    errors = _schema_errors(node, schema["properties"][section], section)
    errors += _non_finite_errors(node, section)
    if not errors:
        errors = _semantic_errors(section, node, given)
    _raise(errors, f"config section {section!r}")
    return node


def canonical_json(obj: Any) -> str:
    """Deterministic JSON (sorted keys, no spaces): the form that rules pass and ids hash."""
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), allow_nan=False)


def content_hash(obj: Any, length: int = 16) -> str:
    """A stable hexadecimal digest of ``obj``'s canonical JSON."""
    return hashlib.sha256(canonical_json(obj).encode()).hexdigest()[:length]

"""Sampling stage (paper section III-A): GS, random and LHS designs, validation terrains.

The names below are loaded on first use (PEP 562), so that a co-simulation job, which needs
only :func:`terrain_id` (:mod:`gspknn.sampling.ids`), does not load pandas with the samplers."""

from __future__ import annotations

import importlib
from typing import Any

_HOME = {
    "design_names": "gspknn.sampling.designs",
    "sample_designs": "gspknn.sampling.designs",
    "terrain_id": "gspknn.sampling.ids",
    "fit_soil_gaussians": "gspknn.sampling.gaussian",
    "gaussian_density": "gspknn.sampling.gaussian",
    "gs_weights": "gspknn.sampling.gaussian",
}

__all__ = sorted(_HOME)


def __getattr__(name: str) -> Any:
    home = _HOME.get(name)
    if home is None:
        raise AttributeError(f"module 'gspknn.sampling' has no attribute {name!r}")
    value = getattr(importlib.import_module(home), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *__all__})

"""Sampling stage (paper section III-A): GS, random and LHS designs, validation terrains.

The names below are loaded on first use (PEP 562), so that a co-simulation job, which needs
only :func:`terrain_id` (:mod:`gspknn.sampling.ids`), does not load pandas with the samplers."""

from __future__ import annotations

from gspknn._lazy import lazy_names

_HOME = {
    "design_names": "gspknn.sampling.designs",
    "sample_designs": "gspknn.sampling.designs",
    "terrain_id": "gspknn.sampling.ids",
    "fit_soil_gaussians": "gspknn.sampling.gaussian",
    "gaussian_density": "gspknn.sampling.gaussian",
    "gs_weights": "gspknn.sampling.gaussian",
}

__all__ = sorted(_HOME)


__getattr__, __dir__ = lazy_names(globals(), _HOME)

"""Sampling stage (paper section III-A): GS, random and LHS designs, validation terrains."""

from gspknn.sampling.designs import design_names, sample_designs, terrain_id
from gspknn.sampling.gaussian import fit_soil_gaussians, gaussian_density, gs_weights

__all__ = [
    "design_names",
    "fit_soil_gaussians",
    "gaussian_density",
    "gs_weights",
    "sample_designs",
    "terrain_id",
]

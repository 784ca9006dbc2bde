"""Mobility surrogates (paper section IV): PSO, semivariogram, PKNN/BPNN and the baselines.

Workflow-free: nothing here reads config or files. ``make_model(name, **params)`` builds any of
``MODEL_NAMES`` ("pknn", "bpnn", "boosted_trees", "knn", "svm") as a scikit-learn regressor.
"""

from gspknn.models.baselines import MODEL_NAMES, WeightedKNNRegressor, make_model
from gspknn.models.pknn import BPNNRegressor, PKNNRegressor, eq8_loss, eq8_terms
from gspknn.models.pso import PSOResult, pso_minimize, uniform_swarm
from gspknn.models.variogram import LagBins, lag_bins, semivariogram

__all__ = [
    "MODEL_NAMES",
    "BPNNRegressor",
    "LagBins",
    "PKNNRegressor",
    "PSOResult",
    "WeightedKNNRegressor",
    "eq8_loss",
    "eq8_terms",
    "lag_bins",
    "make_model",
    "pso_minimize",
    "semivariogram",
    "uniform_swarm",
]

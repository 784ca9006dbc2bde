"""Evaluation of the mobility surrogates (paper section V): metrics, experiments, tables."""

from gspknn.evaluation.metrics import (
    class_accuracy,
    class_edges,
    cone_index,
    mape,
    mse,
    n_incorrect,
    pearson_r,
    regression_report,
    speed_classes,
)

__all__ = [
    "class_accuracy",
    "class_edges",
    "cone_index",
    "mape",
    "mse",
    "n_incorrect",
    "pearson_r",
    "regression_report",
    "speed_classes",
]

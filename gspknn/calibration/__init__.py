"""Calibration of DEM micro-parameters from soil macro-parameters (paper section III-B)."""

from gspknn.calibration.svm import (
    SVMCalibration,
    fit_calibration,
    load_calibration,
    normalised_mae,
    predict_micro,
    save_calibration,
    similar_calibration,
)

__all__ = [
    "SVMCalibration",
    "fit_calibration",
    "load_calibration",
    "normalised_mae",
    "predict_micro",
    "save_calibration",
    "similar_calibration",
]

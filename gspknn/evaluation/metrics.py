"""Reliability indices of paper Tables II-V, speed classes, and the cone index of Table III.

* R: Pearson correlation of predicted and true v.
* MAPE: mean absolute percentage error, in percent.
* MSE: mean squared error in the unit of v squared.
* P: the paper does not define it. Here P is the class accuracy: the fraction of samples whose
  predicted speed falls in the same speed class as the true speed, both binned with the same
  edges (:func:`class_edges`), so that every model is scored against one shared set of bins.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = [
    "bearing_capacity_factors",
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


def _pair(y_true, y_pred) -> tuple[np.ndarray, np.ndarray]:
    a = np.asarray(y_true, dtype=np.float64).ravel()
    b = np.asarray(y_pred, dtype=np.float64).ravel()
    if a.shape != b.shape:
        raise ValueError(f"y_true and y_pred differ in length: {a.size} != {b.size}")
    if a.size == 0:
        raise ValueError("y_true is empty")
    if not (np.all(np.isfinite(a)) and np.all(np.isfinite(b))):
        raise ValueError("y_true or y_pred contains NaN or infinity")
    return a, b


def pearson_r(y_true, y_pred) -> float:
    """Pearson correlation coefficient R; ValueError if either input is constant."""
    a, b = _pair(y_true, y_pred)
    da, db = a - a.mean(), b - b.mean()
    denom = math.sqrt(float((da * da).sum()) * float((db * db).sum()))
    if denom == 0:
        raise ValueError("pearson_r is undefined for a constant y_true or y_pred")
    return float((da * db).sum() / denom)


def mape(y_true, y_pred, *, skip_zero: bool = False) -> float:
    """Mean absolute percentage error ``100/n sum |v - v_hat| / |v|`` (in percent).

    A zero true speed makes it undefined: ValueError, unless ``skip_zero`` drops those samples.
    """
    a, b = _pair(y_true, y_pred)
    zero = a == 0
    if zero.any():
        if not skip_zero:
            raise ValueError(
                f"mape is undefined for y_true == 0 ({int(zero.sum())} samples); "
                "pass skip_zero=True to drop them"
            )
        if zero.all():
            raise ValueError("mape: every y_true is zero")
        a, b = a[~zero], b[~zero]
    return float(100.0 * np.mean(np.abs(a - b) / np.abs(a)))


def mse(y_true, y_pred) -> float:
    """Mean squared error."""
    a, b = _pair(y_true, y_pred)
    return float(np.mean((a - b) ** 2))


def class_edges(v_min: float, v_max: float, n_classes: int) -> np.ndarray:
    """``n_classes + 1`` equal-width speed-class edges from ``v_min`` to ``v_max``."""
    if isinstance(n_classes, bool) or int(n_classes) != n_classes or n_classes < 1:
        raise ValueError(f"n_classes must be a positive integer, got {n_classes}")
    if not (math.isfinite(v_min) and math.isfinite(v_max)) or not v_max > v_min:
        raise ValueError(f"need finite v_min < v_max, got v_min={v_min}, v_max={v_max}")
    return np.linspace(float(v_min), float(v_max), int(n_classes) + 1)


def _check_edges(edges) -> np.ndarray:
    e = np.asarray(edges, dtype=np.float64)
    if e.ndim != 1 or e.size < 2 or not np.all(np.diff(e) > 0) or not np.all(np.isfinite(e)):
        raise ValueError("edges must be a finite, strictly increasing 1-D array of >= 2 values")
    return e


def speed_classes(v, edges) -> np.ndarray:
    """Class index in ``0 .. len(edges) - 2`` of each speed.

    Class k holds ``edges[k] <= v < edges[k + 1]``; the last class also holds
    ``v == edges[-1]``. Speeds below ``edges[0]`` go to class 0 and above ``edges[-1]`` to the
    last class, so a prediction outside the design range still gets the nearest class.
    """
    e = _check_edges(edges)
    x = np.asarray(v, dtype=np.float64)
    if not np.all(np.isfinite(x)):
        raise ValueError("v contains NaN or infinity")
    return np.searchsorted(e[1:-1], x, side="right").astype(np.int64)


def class_accuracy(y_true, y_pred, edges) -> float:
    """P: fraction of samples whose predicted and true speeds fall in the same class."""
    a, b = _pair(y_true, y_pred)
    return float(np.mean(speed_classes(a, edges) == speed_classes(b, edges)))


def n_incorrect(y_true, y_pred, edges) -> int:
    """Number of samples whose predicted class differs from the true class (Table V)."""
    a, b = _pair(y_true, y_pred)
    return int(np.sum(speed_classes(a, edges) != speed_classes(b, edges)))


def regression_report(y_true, y_pred, edges, *, skip_zero: bool = False) -> dict[str, float]:
    """The row of Tables II-IV: ``{"R", "MAPE_pct", "MSE", "P"}``."""
    return {
        "R": pearson_r(y_true, y_pred),
        "MAPE_pct": mape(y_true, y_pred, skip_zero=skip_zero),
        "MSE": mse(y_true, y_pred),
        "P": class_accuracy(y_true, y_pred, edges),
    }


def bearing_capacity_factors(phi_deg) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Bearing-capacity factors ``(N_c, N_q, N_gamma)`` of the friction angle (degrees).

    ``N_q = exp(pi tan phi) tan^2(45 deg + phi/2)`` (Prandtl 1921, Reissner 1924),
    ``N_c = (N_q - 1) cot phi`` (-> 2 + pi as phi -> 0), ``N_gamma = 2 (N_q + 1) tan phi``
    (Vesic 1973).
    """
    phi = np.deg2rad(np.asarray(phi_deg, dtype=np.float64))
    if np.any(phi < 0) or np.any(phi >= np.pi / 2) or not np.all(np.isfinite(phi)):
        raise ValueError("phi_deg must lie in [0, 90) degrees")
    t = np.tan(phi)
    nq = np.exp(np.pi * t) * np.tan(np.pi / 4 + phi / 2) ** 2
    with np.errstate(divide="ignore", invalid="ignore"):
        nc = np.where(t > 1e-8, (nq - 1.0) / np.where(t > 1e-8, t, 1.0), 2.0 + np.pi)
    return nc, nq, 2.0 * (nq + 1.0) * t


def cone_index(
    c_kpa,
    phi_deg,
    *,
    unit_weight_kn_m3: float = 16.0,
    depth_m: float = 0.075,
    cone_diameter_m: float = 0.0203,
) -> np.ndarray:
    """Cone index CI (kPa) from cohesion c (kPa) and friction angle phi (degrees), Table III.

    Relation: the cone tip is treated as a circular footing of the cone's base diameter at
    depth ``depth_m``, and CI as its ultimate bearing pressure by the general bearing-capacity
    equation of Terzaghi (1943) with Vesic's factors and De Beer's circular shape factors
    (Vesic, A. S., "Analysis of ultimate loads of shallow foundations", J. Soil Mech. Found.
    Div. ASCE 99(SM1), 1973)::

        CI = c N_c s_c + q N_q s_q + 0.5 gamma B N_gamma s_gamma
        q = gamma * depth, s_c = 1 + N_q / N_c, s_q = 1 + tan phi, s_gamma = 0.6

    Defaults: the WES/ASAE cone (30 deg, 3.23 cm^2 base, B = 2.03 cm) read at the middle of
    the 0-15 cm layer NRMM uses, soil unit weight 16 kN/m^3. This is a physically based
    estimate that increases with c and phi, not the empirical CI of a particular soil: the
    NRMM-lineage correlation of Rohani and Baladi (1981, WES Misc. Paper SL-81-4) uses
    cavity-expansion theory and needs the soil's density and stiffness, which the paper does
    not give. What Table III needs is a one-number soil strength computed from (c, phi) by
    a published relation; this is it.
    """
    c = np.asarray(c_kpa, dtype=np.float64)
    if np.any(c < 0) or not np.all(np.isfinite(c)):
        raise ValueError("c_kpa must be finite and >= 0")
    for name, value in (
        ("unit_weight_kn_m3", unit_weight_kn_m3),
        ("depth_m", depth_m),
        ("cone_diameter_m", cone_diameter_m),
    ):
        if not (math.isfinite(value) and value > 0):
            raise ValueError(f"{name} must be finite and > 0, got {value}")
    nc, nq, ng = bearing_capacity_factors(phi_deg)
    t = np.tan(np.deg2rad(np.asarray(phi_deg, dtype=np.float64)))
    q = unit_weight_kn_m3 * depth_m
    return (
        c * nc * (1.0 + nq / nc)
        + q * nq * (1.0 + t)
        + 0.5 * unit_weight_kn_m3 * cone_diameter_m * ng * 0.6
    )

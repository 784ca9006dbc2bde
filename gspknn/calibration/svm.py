"""SVM map from soil macro-parameters (c, phi) to DEM micro-parameters (paper section III-B).

Inputs (c, phi) and outputs (the DEM micro-parameter vector, five or more columns) are
MinMax-normalised to [0, 1] on the training set, as in the paper. Each output gets its own
support vector regression with the hybrid kernel::

    K(x, x') = w * exp(-gamma ||x - x'||^2) + (1 - w) * (x . x' + r) ** d

(:func:`hybrid_kernel`), inside a ``MultiOutputRegressor``; the kernel and SVR
hyper-parameters (w, gamma, r, d, C, epsilon) are tuned per output by randomised
cross-validation on the training set, not copied from the paper.

Reading of the paper's "delta = 1.366, eta = 0.934, r = 0.152, d = 2.231, h = 0.446": a weighted
sum of an RBF and a polynomial kernel has exactly these kinds of constants, so we read delta as
the RBF width (gamma = 1 / (2 delta^2) = 0.268), eta as the RBF weight w, r as the polynomial
offset, d as a (non-integer) polynomial degree, and h as the SVR epsilon-tube width or penalty;
the paper does not say. A non-integer degree does not give a positive semi-definite kernel in
general, so the default search draws integer degrees; a real ``degree`` is accepted.

The map is a regression E[micro | macro]: five micro-parameters map to two macro-parameters,
so many micro-parameter sets share one (c, phi), and the SVM returns a typical one. A typical
set need not shear to the (c, phi) it was asked for; :func:`with_query_correction` adds the
remedy that the refinement rounds measure (gspknn.calibration.campaign.refine_calibration).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from numbers import Integral, Real
from pathlib import Path
from typing import TYPE_CHECKING

import joblib
import numpy as np
from scipy.stats import loguniform, uniform
from sklearn.base import BaseEstimator, RegressorMixin, _fit_context
from sklearn.gaussian_process import GaussianProcessRegressor
from sklearn.gaussian_process.kernels import RBF
from sklearn.model_selection import KFold, RandomizedSearchCV
from sklearn.multioutput import MultiOutputRegressor
from sklearn.preprocessing import MinMaxScaler
from sklearn.svm import SVR
from sklearn.utils._param_validation import Interval
from sklearn.utils.validation import check_is_fitted, validate_data

if TYPE_CHECKING:
    from gspknn.calibration.plate import PlateTarget

__all__ = [
    "HybridKernel",
    "HybridKernelSVR",
    "SVMCalibration",
    "default_search_space",
    "fit_calibration",
    "hybrid_kernel",
    "load_calibration",
    "normalised_mae",
    "predict_micro",
    "save_calibration",
    "with_query_correction",
]

#: reach of a query correction in normalised (c, phi) units: about the spread of one soil's
#: Gaussian samples (a Table I standard deviation is 0.05-0.1 of the calibrated range)
CORRECTION_LENGTH = 0.15


def hybrid_kernel(
    X: np.ndarray,
    Y: np.ndarray | None = None,
    *,
    weight: float = 0.5,
    gamma: float = 1.0,
    degree: float = 2.0,
    coef0: float = 1.0,
) -> np.ndarray:
    """Gram matrix ``w * RBF(gamma) + (1 - w) * (x . y + coef0) ** degree``, shape (n_X, n_Y).

    For a non-integer degree the polynomial base must be non-negative: this holds for inputs in
    [0, 1] (MinMax-normalised) and ``coef0 >= 0``; a negative base raises ValueError.
    """
    X = np.asarray(X, dtype=np.float64)
    Y = X if Y is None else np.asarray(Y, dtype=np.float64)
    if X.ndim != 2 or Y.ndim != 2 or X.shape[1] != Y.shape[1]:
        raise ValueError(f"X and Y must be 2-D with equal columns, got {X.shape}, {Y.shape}")
    if not 0.0 <= weight <= 1.0:
        raise ValueError(f"weight must lie in [0, 1], got {weight}")
    if not gamma > 0:
        raise ValueError(f"gamma must be > 0, got {gamma}")
    if not degree > 0:
        raise ValueError(f"degree must be > 0, got {degree}")
    dot = X @ Y.T
    sq = (X * X).sum(axis=1)[:, None] + (Y * Y).sum(axis=1)[None, :] - 2.0 * dot
    rbf = np.exp(-gamma * np.maximum(sq, 0.0))
    base = dot + coef0
    if float(degree) != int(degree) and np.any(base < 0):
        raise ValueError("a non-integer degree needs x . y + coef0 >= 0 for all pairs")
    return weight * rbf + (1.0 - weight) * base ** float(degree)


@dataclass(frozen=True)
class HybridKernel:
    """Picklable callable form of :func:`hybrid_kernel`, usable as ``SVR(kernel=...)``."""

    weight: float = 0.5
    gamma: float = 1.0
    degree: float = 2.0
    coef0: float = 1.0

    def __call__(self, X: np.ndarray, Y: np.ndarray) -> np.ndarray:
        return hybrid_kernel(
            X, Y, weight=self.weight, gamma=self.gamma, degree=self.degree, coef0=self.coef0
        )


class HybridKernelSVR(RegressorMixin, BaseEstimator):
    """Epsilon-SVR with the hybrid kernel, through a precomputed Gram matrix.

    The kernel constants are ordinary estimator parameters, so ``RandomizedSearchCV`` and
    ``MultiOutputRegressor`` tune and clone it like any sklearn regressor.
    """

    _parameter_constraints: dict = {
        "weight": [Interval(Real, 0, 1, closed="both")],
        "gamma": [Interval(Real, 0, None, closed="neither")],
        "degree": [Interval(Real, 0, None, closed="neither")],
        "coef0": [Interval(Real, 0, None, closed="left")],
        "C": [Interval(Real, 0, None, closed="neither")],
        "epsilon": [Interval(Real, 0, None, closed="left")],
        "max_iter": [Interval(Integral, -1, None, closed="left")],
    }

    def __init__(
        self,
        weight: float = 0.5,
        gamma: float = 1.0,
        degree: float = 2.0,
        coef0: float = 1.0,
        C: float = 10.0,
        epsilon: float = 0.01,
        max_iter: int = -1,
    ):
        self.weight = weight
        self.gamma = gamma
        self.degree = degree
        self.coef0 = coef0
        self.C = C
        self.epsilon = epsilon
        self.max_iter = max_iter

    def _gram(self, X: np.ndarray, Y: np.ndarray) -> np.ndarray:
        return hybrid_kernel(
            X, Y, weight=self.weight, gamma=self.gamma, degree=self.degree, coef0=self.coef0
        )

    @_fit_context(prefer_skip_nested_validation=True)
    def fit(self, X, y):
        """Fit one SVR on the Gram matrix of ``X``; returns ``self``."""
        X, y = validate_data(self, X, y, y_numeric=True)
        self.X_fit_ = X.astype(np.float64)
        self.svr_ = SVR(
            kernel="precomputed", C=self.C, epsilon=self.epsilon, max_iter=self.max_iter
        )
        self.svr_.fit(self._gram(self.X_fit_, self.X_fit_), y)
        self.n_iter_ = int(np.max(self.svr_.n_iter_))
        return self

    def predict(self, X) -> np.ndarray:
        """SVR prediction, shape (n_samples,)."""
        check_is_fitted(self)
        X = validate_data(self, X, reset=False)
        return self.svr_.predict(self._gram(X.astype(np.float64), self.X_fit_))


def default_search_space() -> dict:
    """Distributions for ``RandomizedSearchCV`` over :class:`HybridKernelSVR` parameters."""
    return {
        "weight": uniform(0.0, 1.0),
        "gamma": loguniform(0.1, 30.0),
        "degree": [1, 2, 3],
        "coef0": loguniform(0.01, 3.0),
        "C": loguniform(0.1, 1000.0),
        "epsilon": loguniform(1e-4, 0.05),
    }


@dataclass
class SVMCalibration:
    """A fitted calibration map: scalers, one tuned SVR per micro-parameter, CV summary.

    ``log_columns`` lists the micro-parameter columns that were log10-transformed before
    normalisation (for stiffness-like parameters sampled over decades). ``query_correction``,
    when set, shifts each normalised query (c, phi) before the SVRs see it
    (:func:`with_query_correction`). ``similarity``, when set to (r_from, r_to), rescales the
    predictions from the grains the shear sets were run with to similar grains
    (:func:`similar_calibration`). ``fixed`` maps the index of each micro-parameter that held
    one value over all the training sets (a range of zero width in the design, e.g. the
    rolling resistance set as a shape parameter) to that value: it is not fitted, the SVRs,
    ``y_scaler`` and the normalised MAE cover the other columns, and every prediction returns
    it.
    """

    x_scaler: MinMaxScaler
    y_scaler: MinMaxScaler
    model: MultiOutputRegressor
    log_columns: tuple[int, ...] = ()
    best_params: list[dict] = field(default_factory=list)
    cv_nmae: list[float] = field(default_factory=list)
    query_correction: GaussianProcessRegressor | None = None
    similarity: tuple[float, float] | None = None
    plate_target: PlateTarget | None = None
    fixed: dict[int, float] = field(default_factory=dict)

    @property
    def n_outputs(self) -> int:
        return len(self.model.estimators_) + len(_fixed(self))

    @property
    def n_inputs(self) -> int:
        """2 for (c, phi); 3 with the plate pressure (``plate_target`` set)."""
        return int(self.x_scaler.n_features_in_)


def _fixed(cal: SVMCalibration) -> dict[int, float]:
    return getattr(cal, "fixed", {})  # absent from calibrations saved before it


def _free_columns(cal: SVMCalibration) -> list[int]:
    fixed = _fixed(cal)
    return [j for j in range(cal.n_outputs) if j not in fixed]


def _as_macro(macro, n_inputs: int | None = None) -> np.ndarray:
    a = np.asarray(macro, dtype=np.float64)
    if n_inputs is None and (a.ndim != 2 or a.shape[1] not in (2, 3)):
        raise ValueError(
            f"macro must have shape (n, 2) holding (c, phi), or (n, 3) holding (c, phi, plate "
            f"pressure), got {a.shape}"
        )
    if n_inputs is not None and (a.ndim != 2 or a.shape[1] != n_inputs):
        raise ValueError(
            f"macro must have shape (n, {n_inputs}) for this calibration, got {a.shape}"
        )
    if not np.all(np.isfinite(a)):
        raise ValueError("macro contains NaN or infinity")
    return a


def _as_micro(micro, n: int) -> np.ndarray:
    a = np.asarray(micro, dtype=np.float64)
    if a.ndim != 2 or a.shape[0] != n or a.shape[1] < 1:
        raise ValueError(f"micro must have shape ({n}, k) with k >= 1, got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError("micro contains NaN or infinity")
    return a


def _forward_micro(micro: np.ndarray, log_columns: tuple[int, ...]) -> np.ndarray:
    out = micro.copy()
    for j in log_columns:
        if np.any(out[:, j] <= 0):
            raise ValueError(f"micro column {j} is in log_columns but has values <= 0")
        out[:, j] = np.log10(out[:, j])
    return out


def fit_calibration(
    macro,
    micro,
    random_state: int | None = None,
    *,
    n_iter: int = 40,
    cv: int = 5,
    log_columns: tuple[int, ...] = (),
    search_space: dict | None = None,
    n_jobs: int | None = None,
    plate_target: PlateTarget | None = None,
) -> SVMCalibration:
    """Fit the (c, phi) -> micro map: ``macro`` (n, 2) in (kPa, degrees), ``micro`` (n, k).

    With ``plate_target`` the map is (c, phi, p) -> micro: ``macro`` (n, 3) holds each set's
    plate pressure p (kPa) as well, and :func:`predict_micro` asks for the target's pressure
    at the queried (c, phi).

    Per output column: ``RandomizedSearchCV`` with ``n_iter`` draws from ``search_space``
    (default :func:`default_search_space`), ``cv``-fold shuffled K-fold, scored by the mean
    absolute error in normalised units. A column that holds one value in every row is not
    fitted but kept as that value (``SVMCalibration.fixed``); its ``best_params`` entry is
    ``{"fixed": value}`` and its ``cv_nmae`` NaN.
    """
    x = _as_macro(macro)
    y = _as_micro(micro, x.shape[0])
    if (plate_target is not None) != (x.shape[1] == 3):
        raise ValueError("a third macro column (the plate pressure) needs a plate_target, and back")
    if isinstance(cv, bool) or not isinstance(cv, Integral) or cv < 2:
        raise ValueError(f"cv must be an integer >= 2, got {cv}")
    if x.shape[0] < 2 * cv:
        raise ValueError(f"need at least {2 * cv} samples for cv={cv}, got n = {x.shape[0]}")
    if isinstance(n_iter, bool) or not isinstance(n_iter, Integral) or n_iter < 1:
        raise ValueError(f"n_iter must be a positive integer, got {n_iter}")
    log_columns = tuple(int(j) for j in log_columns)
    if any(j < 0 or j >= y.shape[1] for j in log_columns):
        raise ValueError(f"log_columns {log_columns} out of range for k = {y.shape[1]}")
    if np.any(np.ptp(x, axis=0) == 0):
        raise ValueError("macro has a constant column: c, phi (and the plate pressure) must vary")

    constant = np.ptp(y, axis=0) == 0
    if np.all(constant):
        raise ValueError("micro has no varying column: every micro-parameter is fixed")
    fixed = {int(j): float(y[0, j]) for j in np.flatnonzero(constant)}
    free = np.flatnonzero(~constant)

    x_scaler = MinMaxScaler().fit(x)
    y_t = _forward_micro(y, log_columns)[:, free]
    y_scaler = MinMaxScaler().fit(y_t)
    xn, yn = x_scaler.transform(x), y_scaler.transform(y_t)
    search = RandomizedSearchCV(
        HybridKernelSVR(),
        search_space or default_search_space(),
        n_iter=n_iter,
        cv=KFold(n_splits=cv, shuffle=True, random_state=random_state),
        scoring="neg_mean_absolute_error",
        random_state=random_state,
        n_jobs=n_jobs,
        error_score="raise",
    )
    model = MultiOutputRegressor(search).fit(xn, yn)
    fitted = dict(zip(free.tolist(), model.estimators_, strict=True))
    return SVMCalibration(
        x_scaler=x_scaler,
        y_scaler=y_scaler,
        model=model,
        log_columns=log_columns,
        best_params=[
            {"fixed": fixed[j]} if j in fixed else dict(fitted[j].best_params_)
            for j in range(y.shape[1])
        ],
        cv_nmae=[
            float("nan") if j in fixed else float(-fitted[j].best_score_) for j in range(y.shape[1])
        ],
        plate_target=plate_target,
        fixed=fixed,
    )


def with_query_correction(cal: SVMCalibration, targets, offsets) -> SVMCalibration:
    """The calibration with a query correction: asked for ``targets`` (m, 2) in (kPa, deg),
    its SVRs are queried at ``targets + offsets`` (the same units) instead. With a plate
    target both are (m, 3): (c, phi, plate pressure in kPa).

    Between and around the targets the offset is the zero-mean Gaussian-process interpolant
    (scikit-learn, RBF kernel of length :data:`CORRECTION_LENGTH` in normalised units, not
    optimised), so it equals each measured offset at its target and fades to no correction
    away from all of them. Replaces any correction ``cal`` had.
    """
    t = _as_macro(targets, cal.n_inputs)
    o = np.asarray(offsets, dtype=np.float64)
    if o.shape != t.shape or not np.all(np.isfinite(o)):
        raise ValueError(f"offsets must be finite with the targets' shape {t.shape}, got {o.shape}")
    gp = GaussianProcessRegressor(RBF(CORRECTION_LENGTH), alpha=1e-8, optimizer=None)
    gp.fit(cal.x_scaler.transform(t), o * cal.x_scaler.scale_)
    return replace(cal, query_correction=gp)


def similar_calibration(
    cal: SVMCalibration, radius_from: float, radius_to: float
) -> SVMCalibration:
    """The calibration for geometrically similar grains: its micro-parameters, fitted on shear
    samples of grains of radius ``radius_from`` (m), scaled to grains of ``radius_to`` by
    ``gspknn.dem.scale_to_radius``'s law (kn, ks ~ r; bn, bs ~ r^2; the rest kept).

    A stand-in for shearing the finer grains themselves: it keeps (c, phi) up to the size
    effect of a sample of more grains (``benchmarks/bench_shear.py --radius R --similar``
    measures it). The columns must be the DEM's ``MICRO_NAMES``, as the campaign fits them.
    Replaces any similarity ``cal`` had.
    """
    from gspknn.dem.params import MICRO_NAMES, similarity_factors

    if cal.n_outputs != len(MICRO_NAMES):
        raise ValueError(
            f"similar_calibration: the calibration has {cal.n_outputs} outputs,"
            f" not the {len(MICRO_NAMES)} micro-parameters {MICRO_NAMES}"
        )
    similarity_factors(radius_from, radius_to)  # validates the radii
    return replace(cal, similarity=(float(radius_from), float(radius_to)))


def _predict_normalised(cal: SVMCalibration, macro: np.ndarray, clip: bool) -> np.ndarray:
    check_is_fitted(cal.model)
    xn = cal.x_scaler.transform(macro)
    if cal.query_correction is not None:
        xn = xn + cal.query_correction.predict(xn).reshape(xn.shape)
    yn = cal.model.predict(xn)
    return np.clip(yn, 0.0, 1.0) if clip else yn


def predict_micro(cal: SVMCalibration, c_kpa, phi_deg, *, clip: bool = True) -> np.ndarray:
    """Micro-parameters (n, k), in the training units, for cohesion c (kPa) and phi (degrees).

    ``c_kpa`` and ``phi_deg`` are scalars or equal-length 1-D arrays. With ``clip`` the
    normalised predictions are clipped to [0, 1], i.e. to the range of the training sets
    (e.g. no negative stiffness from extrapolation). A calibration with a plate target is
    queried at (c, phi, its target pressure at (c, phi)).
    """
    c = np.atleast_1d(np.asarray(c_kpa, dtype=np.float64))
    phi = np.atleast_1d(np.asarray(phi_deg, dtype=np.float64))
    if c.ndim != 1 or phi.ndim != 1 or c.shape != phi.shape:
        raise ValueError(
            f"c_kpa and phi_deg must be scalars or equal-length 1-D, got {c.shape}, {phi.shape}"
        )
    target = getattr(cal, "plate_target", None)  # absent from calibrations saved before it
    columns = [c, phi] if target is None else [c, phi, target.pressure_kpa(c, phi)]
    macro = _as_macro(np.column_stack(columns), cal.n_inputs)
    out = np.empty((macro.shape[0], cal.n_outputs))
    out[:, _free_columns(cal)] = cal.y_scaler.inverse_transform(
        _predict_normalised(cal, macro, clip)
    )
    for j, value in _fixed(cal).items():
        out[:, j] = value
    for j in set(cal.log_columns) - set(_fixed(cal)):
        out[:, j] = 10.0 ** out[:, j]
    similarity = getattr(cal, "similarity", None)  # absent from calibrations saved before it
    if similarity is not None:
        from gspknn.dem.params import MICRO_NAMES, similarity_factors

        for name, factor in similarity_factors(*similarity).items():
            out[:, MICRO_NAMES.index(name)] *= factor
    return out


def normalised_mae(cal: SVMCalibration, macro, micro) -> float:
    """Mean absolute error over samples and outputs in the [0, 1]-normalised micro units.

    This is the paper's MAE of 0.013: all parameters normalised to [0, 1] with the training
    set's MinMax scaling (log10 first for ``log_columns``); predictions are not clipped. The
    ``fixed`` columns, which have no range to normalise by, are left out.
    """
    x = _as_macro(macro, cal.n_inputs)
    y = _as_micro(micro, x.shape[0])
    if y.shape[1] != cal.n_outputs:
        raise ValueError(f"micro has {y.shape[1]} columns, the calibration {cal.n_outputs}")
    yn = cal.y_scaler.transform(_forward_micro(y, cal.log_columns)[:, _free_columns(cal)])
    return float(np.mean(np.abs(_predict_normalised(cal, x, clip=False) - yn)))


def save_calibration(cal: SVMCalibration, path: str | Path) -> Path:
    """Write the fitted calibration with joblib; returns the path."""
    path = Path(path)
    joblib.dump(cal, path)
    return path


def load_calibration(path: str | Path) -> SVMCalibration:
    """Read a calibration written by :func:`save_calibration` (trusted files only: pickle)."""
    obj = joblib.load(Path(path))
    if not isinstance(obj, SVMCalibration):
        raise ValueError(f"{path} does not hold an SVMCalibration, got {type(obj).__name__}")
    return obj

"""Baselines of paper Fig. 6 and the single model registry used by every experiment.

The paper compares PKNN with boosted trees, weighted k-NN, SVM and BPNN; its names match the
presets of MATLAB's Regression Learner (boosted trees, "weighted KNN": 10 neighbours with
squared-inverse-distance weights, SVM), which the defaults here follow where they are known.
All models are scikit-learn regressors of v; classes are obtained afterwards by binning the
predictions (``gspknn.evaluation.metrics.speed_classes``), so every model goes through one
evaluation path: ``make_model(name, **params).fit(X, v).predict(X_new)``.
"""

from __future__ import annotations

from collections.abc import Callable
from numbers import Integral, Real

import numpy as np
from scipy.spatial import cKDTree
from sklearn.base import BaseEstimator, RegressorMixin, _fit_context
from sklearn.compose import TransformedTargetRegressor
from sklearn.ensemble import GradientBoostingRegressor
from sklearn.pipeline import Pipeline
from sklearn.preprocessing import StandardScaler
from sklearn.svm import SVR
from sklearn.utils._param_validation import Interval
from sklearn.utils.validation import check_is_fitted, validate_data

from gspknn.models.pknn import BPNNRegressor, PKNNRegressor

__all__ = [
    "MODEL_NAMES",
    "WeightedKNNRegressor",
    "make_boosted_trees",
    "make_knn",
    "make_model",
    "make_svm",
]


class WeightedKNNRegressor(RegressorMixin, BaseEstimator):
    """k-NN regression with inverse-distance weights ``w = 1 / d ** power``.

    Defaults (10 neighbours, power 2) are MATLAB's "Weighted KNN" preset. A query that
    coincides with training points (d = 0) gets the mean of those points' targets. When
    ``n_neighbors`` exceeds the training size, all training points are used
    (``n_neighbors_`` holds the number actually used).
    """

    _parameter_constraints: dict = {
        "n_neighbors": [Interval(Integral, 1, None, closed="left")],
        "power": [Interval(Real, 0, None, closed="neither")],
    }

    def __init__(self, n_neighbors: int = 10, *, power: float = 2.0):
        self.n_neighbors, self.power = n_neighbors, power

    @_fit_context(prefer_skip_nested_validation=True)
    def fit(self, X, y):
        """Store the training set in a k-d tree; returns ``self``."""
        X, y = validate_data(self, X, y, y_numeric=True)
        self.tree_, self.y_ = cKDTree(X), np.asarray(y, dtype=np.float64)
        self.n_neighbors_ = min(self.n_neighbors, X.shape[0])
        return self

    def predict(self, X) -> np.ndarray:
        """Inverse-distance-weighted mean of the ``n_neighbors_`` nearest targets."""
        check_is_fitted(self)
        X = validate_data(self, X, reset=False)
        d, idx = self.tree_.query(X, k=self.n_neighbors_)
        d, idx = d.reshape(len(X), -1), idx.reshape(len(X), -1)
        exact = d == 0
        with np.errstate(divide="ignore"):
            w = np.where(exact.any(axis=1, keepdims=True), exact.astype(float), d**-self.power)
        return (w * self.y_[idx]).sum(axis=1) / w.sum(axis=1)


def make_knn(*, n_neighbors: int = 10, power: float = 2.0) -> Pipeline:
    """Standardised inputs, then :class:`WeightedKNNRegressor`."""
    return Pipeline(
        [
            ("scale", StandardScaler()),
            ("knn", WeightedKNNRegressor(n_neighbors=n_neighbors, power=power)),
        ]
    )


def make_svm(
    *, C: float = 10.0, epsilon: float = 0.05, gamma: float | str = "scale", kernel: str = "rbf"
) -> Pipeline:
    """RBF support vector regression on standardised inputs and standardised targets.

    The target is standardised (``TransformedTargetRegressor``) so that ``epsilon`` and ``C``
    do not depend on the speed unit.
    """
    svr = SVR(kernel=kernel, C=C, epsilon=epsilon, gamma=gamma)
    return Pipeline(
        [
            ("scale", StandardScaler()),
            ("svr", TransformedTargetRegressor(regressor=svr, transformer=StandardScaler())),
        ]
    )


def make_boosted_trees(
    *,
    n_estimators: int = 300,
    learning_rate: float = 0.05,
    max_depth: int = 3,
    min_samples_leaf: int = 8,
    subsample: float = 1.0,
    random_state=None,
) -> GradientBoostingRegressor:
    """Least-squares gradient-boosted regression trees (minimum leaf size 8 as in MATLAB)."""
    return GradientBoostingRegressor(
        n_estimators=n_estimators,
        learning_rate=learning_rate,
        max_depth=max_depth,
        min_samples_leaf=min_samples_leaf,
        subsample=subsample,
        random_state=random_state,
    )


def _make_pknn(**params) -> PKNNRegressor:
    return PKNNRegressor(**params)


def _make_bpnn(**params) -> BPNNRegressor:
    return BPNNRegressor(**params)


_REGISTRY: dict[str, Callable[..., BaseEstimator]] = {
    "pknn": _make_pknn,
    "bpnn": _make_bpnn,
    "boosted_trees": make_boosted_trees,
    "knn": make_knn,
    "svm": make_svm,
}
_RANDOMISED = {"pknn", "bpnn", "boosted_trees"}
MODEL_NAMES: tuple[str, ...] = tuple(_REGISTRY)


def make_model(name: str, *, random_state=None, **params) -> BaseEstimator:
    """A fresh, unfitted regressor by registry name (one of :data:`MODEL_NAMES`).

    ``params`` go to the model's constructor or factory; ``random_state`` is passed to the
    models that use randomness (pknn, bpnn, boosted_trees) and ignored by knn and svm, which
    are deterministic.
    """
    if name not in _REGISTRY:
        raise ValueError(f"unknown model name {name!r}; expected one of {list(MODEL_NAMES)}")
    if name in _RANDOMISED:
        params = {**params, "random_state": random_state}
    try:
        return _REGISTRY[name](**params)
    except TypeError as err:
        raise ValueError(f"invalid parameters for model {name!r}: {err}") from None

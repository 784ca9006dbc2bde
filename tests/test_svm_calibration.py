"""SVM calibration (paper section III-B): hybrid kernel, fit on a synthetic map, I/O, errors."""

import joblib
import numpy as np
import pytest
from sklearn.metrics.pairwise import polynomial_kernel, rbf_kernel
from sklearn.svm import SVR
from sklearn.utils.estimator_checks import parametrize_with_checks

from gspknn.calibration.svm import (
    HybridKernel,
    HybridKernelSVR,
    fit_calibration,
    hybrid_kernel,
    load_calibration,
    normalised_mae,
    predict_micro,
    save_calibration,
    similar_calibration,
)


def synthetic_micro(n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """A smooth invertible (c, phi) -> (kn, ks, bn, bs, mu) map over Table I's soil ranges."""
    rng = np.random.default_rng(seed)
    c, phi = rng.uniform(4, 16, n), rng.uniform(15, 45, n)
    u, w = (c - 4) / 12, (phi - 15) / 30
    kn = 1e6 * 10 ** (u + 0.3 * w)
    micro = np.column_stack(
        [
            kn,
            0.6 * kn * (1 + 0.2 * w),
            50 + 40 * np.sin(1.2 * u + 0.5 * w),
            30 + 20 * u * w,
            0.2 + 0.6 * w**1.2 + 0.05 * u,
        ]
    )
    return np.column_stack([c, phi]), micro


@pytest.fixture(scope="module")
def data():
    return synthetic_micro(60, 0), synthetic_micro(20, 1)  # the paper's 60 train / 20 test


@pytest.fixture(scope="module")
def cal(data):
    (x, y), _ = data
    return fit_calibration(x, y, 0, n_iter=10)


def test_hybrid_kernel_hand_values():
    X = np.array([[0.0, 0.0], [1.0, 0.0]])
    K = hybrid_kernel(X, weight=0.25, gamma=0.5, degree=2, coef0=1.0)
    want = [[0.25 + 0.75, 0.25 * np.exp(-0.5) + 0.75], [0.25 * np.exp(-0.5) + 0.75, 0.25 + 3.0]]
    np.testing.assert_allclose(K, want)
    rng = np.random.default_rng(0)
    A, B = rng.uniform(size=(6, 2)), rng.uniform(size=(4, 2))
    np.testing.assert_allclose(
        hybrid_kernel(A, B, weight=1.0, gamma=2.0), rbf_kernel(A, B, gamma=2.0)
    )
    np.testing.assert_allclose(
        hybrid_kernel(A, B, weight=0.0, degree=3, coef0=0.5),
        polynomial_kernel(A, B, degree=3, gamma=1.0, coef0=0.5),
    )
    # the paper's real-valued degree is accepted on [0, 1] inputs
    assert np.all(np.isfinite(hybrid_kernel(A, B, weight=0.934, degree=2.231, coef0=0.152)))
    with pytest.raises(ValueError, match="non-integer degree"):
        hybrid_kernel(-A, B, degree=2.5, coef0=0.0)
    with pytest.raises(ValueError, match="weight"):
        hybrid_kernel(A, B, weight=1.5)


def test_callable_kernel_matches_precomputed_estimator():
    rng = np.random.default_rng(1)
    X, y = rng.uniform(size=(30, 2)), rng.uniform(size=30)
    p = dict(weight=0.6, gamma=3.0, degree=2, coef0=0.2)
    a = SVR(kernel=HybridKernel(**p), C=5.0, epsilon=0.01).fit(X, y).predict(X[:7])
    b = HybridKernelSVR(**p, C=5.0, epsilon=0.01).fit(X, y).predict(X[:7])
    np.testing.assert_allclose(a, b, rtol=1e-8, atol=1e-10)


def test_calibration_recovers_synthetic_map(cal, data):
    (x, y), (xt, yt) = data
    assert cal.n_outputs == 5 and len(cal.best_params) == 5 and len(cal.cv_nmae) == 5
    test_nmae = normalised_mae(cal, xt, yt)
    assert test_nmae < 0.01  # paper reports 0.013 on its DEM data
    # a constant (training-mean) prediction is far worse
    yn = cal.y_scaler.transform(yt)
    assert np.mean(np.abs(yn - cal.y_scaler.transform(y).mean(axis=0))) > 10 * test_nmae
    pred = predict_micro(cal, xt[:, 0], xt[:, 1])
    assert pred.shape == (20, 5)
    np.testing.assert_allclose(pred[:, 4], yt[:, 4], atol=0.02)  # friction coefficient mu


def test_fixed_column_is_kept_not_fitted(cal, data):
    """A micro-parameter held at one value over the design (a zero-width range, e.g. the
    rolling resistance set as a shape parameter) comes back exactly, the other columns are
    fitted as if it were not there, and the normalised MAE leaves it out."""
    (x, y), (xt, yt) = data
    insert = lambda a, v: np.insert(a, 2, v, axis=1)  # noqa: E731
    calf = fit_calibration(x, insert(y, 0.3), 0, n_iter=10, log_columns=(0,))
    ref = fit_calibration(x, y, 0, n_iter=10, log_columns=(0,))
    assert calf.n_outputs == 6 and calf.fixed == {2: 0.3}
    assert calf.best_params[2] == {"fixed": 0.3} and np.isnan(calf.cv_nmae[2])
    pred, want = predict_micro(calf, xt[:, 0], xt[:, 1]), predict_micro(ref, xt[:, 0], xt[:, 1])
    assert np.all(pred[:, 2] == 0.3)
    np.testing.assert_allclose(np.delete(pred, 2, axis=1), want, rtol=1e-12)
    assert normalised_mae(calf, xt, insert(yt, 0.3)) == pytest.approx(normalised_mae(ref, xt, yt))
    # a test set off the fixed value does not enter the MAE (no range to normalise by)
    assert normalised_mae(calf, xt, insert(yt, 0.5)) == pytest.approx(normalised_mae(ref, xt, yt))
    with pytest.raises(ValueError, match="no varying column"):
        fit_calibration(x, np.ones((len(x), 3)), 0, n_iter=2)


def test_predict_micro_shapes_and_clip(cal, data):
    (x, y), _ = data
    assert predict_micro(cal, 8.0, 30.0).shape == (1, 5)
    assert predict_micro(cal, [5.0, 8.0, 12.0], [20.0, 30.0, 40.0]).shape == (3, 5)
    far = predict_micro(cal, 100.0, 89.0)  # extrapolation: clipped to the training range
    assert np.all(far >= y.min(axis=0) - 1e-9) and np.all(far <= y.max(axis=0) + 1e-9)


def test_log_columns_and_save_load_round_trip(tmp_path, data):
    (x, y), (xt, yt) = data
    cal = fit_calibration(x, y, random_state=1, n_iter=4, log_columns=(0, 1))
    assert normalised_mae(cal, xt, yt) < 0.02
    path = save_calibration(cal, tmp_path / "svm.joblib")
    again = load_calibration(path)
    np.testing.assert_array_equal(
        predict_micro(cal, xt[:, 0], xt[:, 1]), predict_micro(again, xt[:, 0], xt[:, 1])
    )
    bogus = tmp_path / "bogus.joblib"
    joblib.dump({"not": "a calibration"}, bogus)
    with pytest.raises(ValueError, match="SVMCalibration"):
        load_calibration(bogus)


def test_similar_calibration_scales_by_the_similarity_law(tmp_path, data):
    """kn, ks scale with r and bn, bs with r^2 (scale_to_radius's law, exactly), mu, mu_r and
    the adhesion stay; the similarity survives save/load, and a calibration saved before the
    field existed predicts as before."""
    from gspknn.dem import MicroParams, scale_to_radius
    from gspknn.dem.params import MICRO_NAMES

    (x, y), (xt, _) = data
    seven = np.column_stack([y[:, :4], y[:, 4], 0.1 + 0.5 * y[:, 4], 1e3 * x[:, :1]])
    plain = fit_calibration(x, seven, 0, n_iter=3, log_columns=(0, 1))
    fine = similar_calibration(plain, 0.02, 0.015)
    a, b = predict_micro(plain, xt[:, 0], xt[:, 1]), predict_micro(fine, xt[:, 0], xt[:, 1])
    factor = np.array([0.75, 0.75, 0.5625, 0.5625, 1.0, 1.0, 1.0])
    np.testing.assert_allclose(b, a * factor, rtol=1e-12)
    row = MicroParams.from_dict(dict(zip(MICRO_NAMES, a[0].tolist(), strict=True)))
    np.testing.assert_allclose(b[0], scale_to_radius(row, 0.02, 0.015).to_array(), rtol=1e-12)
    again = load_calibration(save_calibration(fine, tmp_path / "fine.joblib"))
    np.testing.assert_array_equal(predict_micro(again, xt[:, 0], xt[:, 1]), b)
    del again.__dict__["similarity"]  # as unpickled from a file written before the field
    np.testing.assert_array_equal(predict_micro(again, xt[:, 0], xt[:, 1]), a)
    with pytest.raises(ValueError, match="radius_to must be positive"):
        similar_calibration(plain, 0.02, 0.0)
    with pytest.raises(ValueError, match="5 outputs"):
        similar_calibration(fit_calibration(x, y, 0, n_iter=2), 0.02, 0.015)


def test_same_seed_same_fit(data):
    (x, y), (xt, _) = data
    a = fit_calibration(x, y, 3, n_iter=3)
    b = fit_calibration(x, y, 3, n_iter=3)
    assert a.best_params == b.best_params
    np.testing.assert_array_equal(
        predict_micro(a, xt[:, 0], xt[:, 1]), predict_micro(b, xt[:, 0], xt[:, 1])
    )


def test_bad_inputs_raise(cal, data):
    (x, y), _ = data
    with pytest.raises(ValueError, match="macro must have shape"):
        fit_calibration(np.column_stack([x, x]), y)
    with pytest.raises(ValueError, match="needs a plate_target"):  # (c, phi, p) needs its target
        fit_calibration(np.column_stack([x, x[:, :1]]), y)
    with pytest.raises(ValueError, match=r"shape \(n, 2\) for this calibration"):
        normalised_mae(cal, np.column_stack([x, x[:, :1]]), y)
    with pytest.raises(ValueError, match="micro must have shape"):
        fit_calibration(x, y[:-1])
    bad = y.copy()
    bad[3, 2] = np.nan
    with pytest.raises(ValueError, match="micro contains NaN"):
        fit_calibration(x, bad)
    with pytest.raises(ValueError, match="cv"):
        fit_calibration(x[:8], y[:8], cv=5)
    with pytest.raises(ValueError, match="log_columns"):
        fit_calibration(x, y - 1e9, log_columns=(0,))
    with pytest.raises(ValueError, match="constant column"):
        fit_calibration(np.column_stack([x[:, 0], np.full(60, 30.0)]), y)
    with pytest.raises(ValueError, match="equal-length"):
        predict_micro(cal, [5.0, 6.0], [30.0])
    with pytest.raises(ValueError, match="columns"):
        normalised_mae(cal, x, y[:, :3])


@parametrize_with_checks([HybridKernelSVR()])
def test_sklearn_compatible(estimator, check):
    check(estimator)

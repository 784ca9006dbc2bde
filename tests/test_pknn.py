"""PKNN / BPNN (paper section IV): eq. 8 terms, batched network, fitting, sklearn API, registry."""

import numpy as np
import pytest
import torch
from sklearn.dummy import DummyRegressor
from sklearn.metrics import mean_squared_error, r2_score
from sklearn.utils.estimator_checks import parametrize_with_checks

from gspknn.models.baselines import MODEL_NAMES, WeightedKNNRegressor, make_model
from gspknn.models.pknn import (
    BPNNRegressor,
    MLPLayout,
    PKNNRegressor,
    batched_mlp_forward,
    bound_penalties,
    eq8_loss,
    eq8_terms,
)
from gspknn.models.variogram import lag_bins

torch.set_num_threads(1)

F64 = torch.float64

# ---- eq. 8 against hand values ------------------------------------------------------------
X_LINE = np.array([[0.0], [1.0], [2.0], [4.0]])
BINS = lag_bins(X_LINE, edges=np.array([0.5, 1.5, 2.5, 4.0]))
V_TRUE = torch.tensor([1.0, 3.0, 2.0, 6.0], dtype=F64)  # gamma = [1.25, 4.25, 8.5]
V_PRED = torch.tensor([[2.0, 3.0, 2.0, 5.0], [0.0, 1.0, 2.0, 7.0]], dtype=F64)


def test_eq8_terms_hand_values():
    t = eq8_terms(V_PRED, V_TRUE, BINS, v_min=1.5, v_max=4.5)
    v_bar, g_bar, span = 3.0, 14.0 / 3.0, 3.0
    # row 0: errors (-1, 0, 0, 1); gamma* = [(1+1)/4, (0+9)/4, (4+9)/4] = [0.5, 2.25, 3.25]
    data0 = (1 + 0 + 0 + 1) / v_bar**2 / 4
    krig0 = ((1.25 - 0.5) ** 2 + (4.25 - 2.25) ** 2 + (8.5 - 3.25) ** 2) / g_bar**2 / 3
    up0 = ((5.0 - 4.5) / span) ** 2 / 1  # one output above v_max
    # row 1: errors (1, 2, 0, -1); gamma* = [(1+1)/4, (4+25)/4, (36+49)/4]
    data1 = (1 + 4 + 0 + 1) / v_bar**2 / 4
    krig1 = ((1.25 - 0.5) ** 2 + (4.25 - 7.25) ** 2 + (8.5 - 21.25) ** 2) / g_bar**2 / 3
    up1 = ((7.0 - 4.5) / span) ** 2 / 1
    lo1 = (((1.5 - 0.0) / span) ** 2 + ((1.5 - 1.0) / span) ** 2) / 2  # two below v_min
    want = {
        "data": [data0, data1],
        "kriging": [krig0, krig1],
        "upper": [up0, up1],
        "lower": [0.0, lo1],
    }
    for name, values in want.items():
        assert torch.allclose(getattr(t, name), torch.tensor(values, dtype=F64)), name
    total = [0.5 * (data0 + krig0) + 0.5 * up0, 0.5 * (data1 + krig1) + 0.5 * (up1 + lo1)]
    assert torch.allclose(t.total, torch.tensor(total, dtype=F64))
    # batched rows equal single evaluations, and eq8_loss is the total
    for p in range(2):
        single = eq8_loss(V_PRED[p], V_TRUE, BINS, v_min=1.5, v_max=4.5)
        assert torch.allclose(single, t.total[p])


def test_eq8_perfect_prediction_is_zero_and_no_bounds_means_no_penalty():
    t = eq8_terms(V_TRUE, V_TRUE, BINS, v_min=1.0, v_max=6.0)
    assert float(t.total) == 0.0
    t2 = eq8_terms(V_PRED, V_TRUE, BINS)
    assert torch.all(t2.upper == 0) and torch.all(t2.lower == 0)
    with pytest.raises(ValueError, match="both v_min and v_max"):
        eq8_terms(V_PRED, V_TRUE, BINS, v_min=0.0)


def test_bound_penalty_zero_inside_and_quadratic_outside():
    v_min, v_max = 2.0, 10.0
    inside = torch.linspace(v_min, v_max, 50, dtype=F64)
    up, lo = bound_penalties(inside, v_min, v_max)
    assert float(up) == 0.0 and float(lo) == 0.0  # the printed max() terms would be > 0 here
    deltas = [0.1, 0.2, 0.4, 1.0]
    ups = [
        float(bound_penalties(torch.tensor([5.0, v_max + d], dtype=F64), v_min, v_max)[0])
        for d in deltas
    ]
    los = [
        float(bound_penalties(torch.tensor([v_min - d, 5.0], dtype=F64), v_min, v_max)[1])
        for d in deltas
    ]
    for seq in (ups, los):
        assert all(b > a for a, b in zip(seq[:-1], seq[1:], strict=True))
        assert seq[1] == pytest.approx(4 * seq[0]) and seq[0] == pytest.approx((0.1 / 8.0) ** 2)
    # divided by the number of violating outputs: two equal violations cost as much as one
    two = bound_penalties(torch.tensor([11.0, 11.0, 5.0], dtype=F64), v_min, v_max)[0]
    one = bound_penalties(torch.tensor([11.0, 5.0, 5.0], dtype=F64), v_min, v_max)[0]
    assert float(two) == pytest.approx(float(one))
    with pytest.raises(ValueError, match="v_max must be greater than v_min"):
        bound_penalties(inside, 3.0, 3.0)


def test_eq8_degenerate_normalisers_raise():
    with pytest.raises(ValueError, match="v_bar"):
        eq8_terms(V_PRED, V_TRUE, BINS, v_bar=0.0)
    with pytest.raises(ValueError, match="gamma_bar"):
        eq8_terms(V_PRED, torch.ones(4, dtype=F64), BINS)


# ---- batched network --------------------------------------------------------------------
def test_layout_size_and_batched_forward_matches_per_network_loop():
    layout = MLPLayout((3, 40, 40, 40, 1))
    assert layout.n_params == 3 * 40 + 40 + 2 * (40 * 40 + 40) + 40 + 1
    gen = torch.Generator().manual_seed(0)
    theta = layout.init(5, gen, dtype=F64)
    x = torch.randn(17, 3, generator=gen, dtype=F64)
    out = batched_mlp_forward(theta, x, layout)
    assert out.shape == (5, 17)
    for p in range(5):
        h, off = x, 0
        for k, (a, b) in enumerate(zip(layout.sizes[:-1], layout.sizes[1:], strict=True)):
            w = theta[p, off : off + a * b].reshape(a, b)
            off += a * b
            h = h @ w + theta[p, off : off + b]
            off += b
            if k < len(layout.sizes) - 2:
                h = torch.tanh(h)
        assert torch.allclose(out[p], h[:, 0])
    lim = layout.init_limits()
    assert torch.all(theta.abs() <= lim) and lim[0] == pytest.approx(np.sqrt(6 / 43))
    with pytest.raises(ValueError, match="theta must have shape"):
        batched_mlp_forward(theta[:, :-1], x, layout)


# ---- fitting a smooth known function of three inputs --------------------------------------
def smooth_speed(n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """v(c, phi, theta) on the paper's input ranges, smooth and non-linear, v in ~[0.5, 21]."""
    rng = np.random.default_rng(seed)
    c, phi, th = rng.uniform(4, 16, n), rng.uniform(15, 45, n), rng.uniform(0, 30, n)
    v = (
        12
        + 4 * np.tanh((c - 10) / 4)
        + 6 * np.sin(2 * np.deg2rad(phi))
        - 0.015 * th**2 * (1.2 - np.sin(np.deg2rad(phi)))
    )
    return np.column_stack([c, phi, th]), v


@pytest.fixture(scope="module")
def speed_data():
    X, y = smooth_speed(300, 0)
    Xt, yt = smooth_speed(1000, 1)
    return X, y, Xt, yt


@pytest.fixture(scope="module")
def fitted_pknn(speed_data):
    X, y, _, _ = speed_data
    # paper settings: 3 x 40 tanh, PSO 40 particles x 100 iterations; 1000 refinement steps
    return PKNNRegressor(max_iter=1000, random_state=0).fit(X, y)


def test_pknn_fits_smooth_function_and_beats_constant(fitted_pknn, speed_data):
    X, y, Xt, yt = speed_data
    pred = fitted_pknn.predict(Xt)
    assert r2_score(yt, pred) > 0.99
    const = DummyRegressor().fit(X, y).predict(Xt)
    assert mean_squared_error(yt, pred) < mean_squared_error(yt, const) / 50


def test_pknn_training_record(fitted_pknn, speed_data):
    m, y = fitted_pknn, speed_data[1]
    assert m.pso_history_.shape == (101,)
    assert np.all(np.diff(m.pso_history_) <= 0) and m.pso_history_[-1] < m.pso_history_[0]
    assert m.loss_ < m.pso_loss_  # refinement improves on the swarm's best
    assert m.loss_ == pytest.approx(
        0.5 * (m.loss_terms_["data"] + m.loss_terms_["kriging"])
        + 0.5 * (m.loss_terms_["upper"] + m.loss_terms_["lower"]),
        rel=1e-5,
    )
    assert m.loss_terms_["kriging"] < 0.01  # output semivariogram close to the targets'
    assert [w.shape for w in m.coefs_] == [(3, 40), (40, 40), (40, 40), (40, 1)]
    assert (m.v_min_, m.v_max_) == (y.min(), y.max()) and m.v_bar_ == pytest.approx(y.mean())
    assert m.gamma_train_.shape == m.lag_distances_.shape and m.n_iter_ == len(m.loss_curve_)


def test_bpnn_fits_smooth_function(speed_data):
    X, y, Xt, yt = speed_data
    m = BPNNRegressor(max_iter=1000, random_state=0).fit(X, y)
    assert r2_score(yt, m.predict(Xt)) > 0.99
    assert m.loss_ == pytest.approx(mean_squared_error(y, m.predict(X)), rel=1e-3)


def test_fixed_random_state_is_deterministic(speed_data):
    X, y, Xt, _ = speed_data
    kw = dict(hidden_layer_sizes=(16, 16), n_particles=10, pso_iter=10, max_iter=100)
    a = PKNNRegressor(random_state=3, **kw).fit(X, y).predict(Xt)
    b = PKNNRegressor(random_state=3, **kw).fit(X, y).predict(Xt)
    c = PKNNRegressor(random_state=4, **kw).fit(X, y).predict(Xt)
    assert np.array_equal(a, b)
    assert not np.allclose(a, c)


def test_pure_pso_reading_and_lbfgs_solver(speed_data):
    X, y, _, _ = speed_data
    kw = dict(hidden_layer_sizes=(10,), n_particles=10, pso_iter=20, random_state=0)
    pure = PKNNRegressor(max_iter=0, **kw).fit(X, y)
    assert pure.n_iter_ == 0 and pure.loss_ == pytest.approx(pure.pso_loss_, rel=1e-4)
    lbfgs = PKNNRegressor(solver="lbfgs", max_iter=50, **kw).fit(X, y)
    assert lbfgs.loss_ < pure.loss_


def test_invalid_parameters_raise(speed_data):
    X, y, _, _ = speed_data
    for est, match in [
        (PKNNRegressor(hidden_layer_sizes=(0, 5)), "hidden_layer_sizes"),
        (PKNNRegressor(n_particles=0), "n_particles"),
        (PKNNRegressor(solver="sgd"), "solver"),
        (PKNNRegressor(v_min=5.0, v_max=1.0, pso_iter=0, max_iter=0), "v_max"),
        (BPNNRegressor(learning_rate=-1.0), "learning_rate"),
    ]:
        with pytest.raises(ValueError, match=match):
            est.fit(X, y)
    with pytest.raises(ValueError, match="n_samples"):
        PKNNRegressor().fit(X[:1], y[:1])


# ---- scikit-learn API -------------------------------------------------------------------
# Small networks and short runs so the ~40 checks per estimator stay fast; no check is
# expected to fail, so expected_failed_checks is not needed.
@parametrize_with_checks(
    [
        PKNNRegressor(
            hidden_layer_sizes=(8,), n_particles=6, pso_iter=5, max_iter=200, learning_rate=0.01
        ),
        BPNNRegressor(hidden_layer_sizes=(8,), max_iter=200, learning_rate=0.01),
        WeightedKNNRegressor(),
    ]
)
def test_sklearn_compatible(estimator, check):
    check(estimator)


# ---- baselines and the registry -----------------------------------------------------------
def test_weighted_knn_hand_values():
    X = np.array([[0.0], [1.0], [3.0]])
    y = np.array([0.0, 10.0, 30.0])
    m = WeightedKNNRegressor(n_neighbors=2, power=2.0).fit(X, y)
    # query 0.5: neighbours 0 and 1 at d = 0.5 each -> equal weights -> 5
    # query 2.0: neighbours 1 and 3 at d = 1 -> 20; query 1.0: exact match -> 10
    # query 0.25: d = 0.25, 0.75 -> weights 16, 16/9 -> (0*16 + 10*16/9) / (16 + 16/9) = 1.0
    np.testing.assert_allclose(m.predict([[0.5], [2.0], [1.0], [0.25]]), [5.0, 20.0, 10.0, 1.0])
    assert WeightedKNNRegressor(n_neighbors=10).fit(X, y).n_neighbors_ == 3


@pytest.mark.parametrize("name", MODEL_NAMES)
def test_make_model_every_name_fits_through_one_path(name, speed_data):
    X, y, Xt, yt = speed_data
    fast = {"pknn": dict(pso_iter=5, max_iter=300), "bpnn": dict(max_iter=300)}
    model = make_model(name, random_state=0, **fast.get(name, {}))
    pred = model.fit(X, y).predict(Xt)
    assert pred.shape == yt.shape
    assert r2_score(yt, pred) > 0.95


def test_make_model_errors():
    with pytest.raises(ValueError, match="unknown model name"):
        make_model("random_forest")
    with pytest.raises(ValueError, match="invalid parameters for model 'knn'"):
        make_model("knn", n_estimators=3)

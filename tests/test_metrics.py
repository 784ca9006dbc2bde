"""Metrics of Tables II-V, speed classes and the cone index, against hand values."""

import numpy as np
import pytest

from gspknn.evaluation.metrics import (
    bearing_capacity_factors,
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

Y = [1.0, 2.0, 3.0, 4.0]
YHAT = [1.1, 1.9, 3.3, 3.6]


def test_mse_mape_hand_values():
    assert mse(Y, YHAT) == pytest.approx((0.01 + 0.01 + 0.09 + 0.16) / 4)
    assert mape(Y, YHAT) == pytest.approx(100 * (0.1 / 1 + 0.1 / 2 + 0.3 / 3 + 0.4 / 4) / 4)
    assert mape([0.0, 2.0], [1.0, 1.0], skip_zero=True) == pytest.approx(50.0)
    with pytest.raises(ValueError, match="y_true == 0"):
        mape([0.0, 2.0], [1.0, 1.0])


def test_pearson_hand_values():
    assert pearson_r([1, 2, 3], [2, 4, 6]) == pytest.approx(1.0)
    assert pearson_r([1, 2, 3], [3, 2, 1]) == pytest.approx(-1.0)
    # deviations (-1.5, -.5, .5, 1.5) and (-1.5, .5, -.5, 1.5): 4 / sqrt(5 * 5)
    assert pearson_r(Y, [1, 3, 2, 4]) == pytest.approx(0.8)
    with pytest.raises(ValueError, match="constant"):
        pearson_r(Y, [2, 2, 2, 2])


def test_class_edges_and_speed_classes():
    np.testing.assert_allclose(class_edges(0, 30, 3), [0, 10, 20, 30])
    np.testing.assert_allclose(class_edges(0, 14, 7), np.arange(0, 15, 2))
    v = [-1.0, 0.0, 9.99, 10.0, 25.0, 30.0, 31.0]
    assert speed_classes(v, [0, 10, 20, 30]).tolist() == [0, 0, 0, 1, 2, 2, 2]
    assert speed_classes([5.0, 15.0], [0, 10, 20]).tolist() == [0, 1]
    assert speed_classes([3.0], [0, 10]).tolist() == [0]  # one class


def test_class_accuracy_and_incorrect_counts():
    edges = [0, 10, 20, 30]
    true, pred = [1, 12, 25, 29], [2, 9, 21, 31]  # classes (0,1,2,2) vs (0,0,2,2)
    assert class_accuracy(true, pred, edges) == pytest.approx(0.75)
    assert n_incorrect(true, pred, edges) == 1
    rep = regression_report(true, pred, edges)
    assert set(rep) == {"R", "MAPE_pct", "MSE", "P"} and rep["P"] == pytest.approx(0.75)
    assert rep["MSE"] == pytest.approx((1 + 9 + 16 + 4) / 4)


@pytest.mark.parametrize(
    "bad",
    [
        lambda: class_edges(5, 5, 3),
        lambda: class_edges(0, 1, 0),
        lambda: class_edges(0, 1, 2.5),
        lambda: speed_classes([1.0], [0, 0, 1]),
        lambda: speed_classes([np.nan], [0, 1]),
        lambda: mse([1, 2], [1]),
        lambda: mse([], []),
        lambda: mse([1.0, np.inf], [1.0, 2.0]),
    ],
)
def test_bad_inputs_raise(bad):
    with pytest.raises(ValueError):
        bad()


def test_bearing_capacity_factors_match_published_table():
    # Vesic (1973) / Das, Principles of Foundation Engineering, table of N_c, N_q, N_gamma
    table = {
        0: (5.14, 1.00, 0.00),
        20: (14.83, 6.40, 5.39),
        30: (30.14, 18.40, 22.40),
        40: (75.31, 64.20, 109.41),
    }
    for phi, want in table.items():
        got = [float(f) for f in bearing_capacity_factors(phi)]
        np.testing.assert_allclose(got, want, rtol=2e-3, atol=5e-3)


def test_cone_index_hand_value_and_monotone():
    nc, nq, ng, t = 30.14, 18.40, 22.40, np.tan(np.deg2rad(30.0))
    q = 16.0 * 0.075
    want = 8.0 * nc * (1 + nq / nc) + q * nq * (1 + t) + 0.5 * 16.0 * 0.0203 * ng * 0.6
    assert float(cone_index(8.0, 30.0)) == pytest.approx(want, rel=2e-3)
    ci = cone_index(np.array([4.0, 8.0, 16.0, 8.0, 8.0]), np.array([30, 30, 30, 15, 45]))
    assert ci[0] < ci[1] < ci[2] and ci[3] < ci[1] < ci[4]
    with pytest.raises(ValueError, match="phi_deg"):
        cone_index(8.0, 95.0)
    with pytest.raises(ValueError, match="c_kpa"):
        cone_index(-1.0, 30.0)
    with pytest.raises(ValueError, match="depth_m"):
        cone_index(8.0, 30.0, depth_m=0.0)

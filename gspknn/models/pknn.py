"""PSO-kriging neural network (PKNN) and its backpropagation twin (BPNN), paper section IV.

* :func:`eq8_terms` / :func:`eq8_loss`: the loss of eq. 8, each term separate.
* :class:`MLPLayout` and :func:`batched_mlp_forward`: the tanh MLP of eq. 6 with the weights of
  P networks (one per PSO particle) stored as rows of a ``(P, D)`` tensor and evaluated together
  with batched matrix products (no Python loop over particles).
* :class:`PKNNRegressor`: PSO over all weights and biases with fitness = eq. 8, then gradient
  refinement from the swarm's best on the same loss.
* :class:`BPNNRegressor`: the same network trained by backpropagation on squared error only.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from numbers import Integral, Real

import numpy as np
import torch
from sklearn.base import BaseEstimator, RegressorMixin, _fit_context
from sklearn.utils import check_random_state
from sklearn.utils._param_validation import Interval, StrOptions
from sklearn.utils.validation import check_is_fitted, validate_data

from gspknn.models.pso import pso_minimize
from gspknn.models.variogram import LagBins, lag_bins, semivariogram

__all__ = [
    "BPNNRegressor",
    "Eq8Terms",
    "MLPLayout",
    "PKNNRegressor",
    "batched_mlp_forward",
    "bound_penalties",
    "data_term",
    "eq8_loss",
    "eq8_terms",
    "kriging_term",
]

_DTYPE = torch.float32


# --------------------------------------------------------------------------------------------
# eq. 8
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Eq8Terms:
    """The terms of eq. 8, each of shape ``()`` or ``(P,)`` (one value per network).

    ``total = 0.5 * (data + kriging) + 0.5 * (upper + lower)``.
    """

    data: torch.Tensor
    kriging: torch.Tensor
    upper: torch.Tensor
    lower: torch.Tensor

    @property
    def total(self) -> torch.Tensor:
        return 0.5 * (self.data + self.kriging) + 0.5 * (self.upper + self.lower)


def data_term(v_pred: torch.Tensor, v_true: torch.Tensor, v_bar: float) -> torch.Tensor:
    """First term of eq. 8: ``(1/n) sum_i ((v_i - v_hat_i) / v_bar) ** 2`` over the last axis."""
    if v_bar == 0:
        raise ValueError("v_bar must be non-zero: eq. 8 divides the error by the mean speed")
    return (((v_true - v_pred) / v_bar) ** 2).mean(dim=-1)


def kriging_term(
    v_pred: torch.Tensor, gamma_true: torch.Tensor, bins: LagBins, gamma_bar: float
) -> torch.Tensor:
    """Second term of eq. 8: ``(1/m) sum_k ((gamma(h_k) - gamma*(h_k)) / gamma_bar) ** 2``.

    ``gamma_true`` is gamma(h_k) of the training targets, gamma* is computed from ``v_pred``
    on the same pairs and bins. With no lag bin (m = 0) the term is zero.
    """
    if bins.n_bins == 0:
        return torch.zeros(v_pred.shape[:-1], dtype=v_pred.dtype, device=v_pred.device)
    if gamma_bar == 0:
        raise ValueError("gamma_bar must be non-zero: the training semivariogram is all zero")
    gamma_pred = semivariogram(v_pred, bins)
    return (((gamma_true.to(v_pred.dtype) - gamma_pred) / gamma_bar) ** 2).mean(dim=-1)


def bound_penalties(
    v_pred: torch.Tensor, v_min: float, v_max: float
) -> tuple[torch.Tensor, torch.Tensor]:
    """Third and fourth terms of eq. 8: penalties for outputs above v_max and below v_min.

    The printed eq. 8 has ``max((v_max - v_hat)/(v_max - v_min), 0)`` and
    ``max((v_hat - v_min)/(v_max - v_min), 0)``, which are positive *inside* the bounds and
    would push every prediction out of them; the intended penalties are implemented::

        upper = (1/n1) sum_i max((v_hat_i - v_max) / (v_max - v_min), 0) ** 2
        lower = (1/n2) sum_i max((v_min - v_hat_i) / (v_max - v_min), 0) ** 2

    with n1 (n2) the number of outputs above v_max (below v_min), as the paper defines them;
    a term is 0 when no output violates its bound. Both are zero inside ``[v_min, v_max]`` and
    grow quadratically outside.
    """
    if not v_max > v_min:
        raise ValueError(f"v_max must be greater than v_min, got v_min={v_min}, v_max={v_max}")
    span = v_max - v_min
    over = torch.clamp((v_pred - v_max) / span, min=0.0)
    under = torch.clamp((v_min - v_pred) / span, min=0.0)
    n1 = (v_pred > v_max).sum(dim=-1).clamp(min=1).to(v_pred.dtype)
    n2 = (v_pred < v_min).sum(dim=-1).clamp(min=1).to(v_pred.dtype)
    return (over**2).sum(dim=-1) / n1, (under**2).sum(dim=-1) / n2


def eq8_terms(
    v_pred: torch.Tensor,
    v_true: torch.Tensor,
    bins: LagBins,
    *,
    v_min: float | None = None,
    v_max: float | None = None,
    v_bar: float | None = None,
    gamma_true: torch.Tensor | None = None,
    gamma_bar: float | None = None,
) -> Eq8Terms:
    """All terms of eq. 8 for predictions ``v_pred`` of shape ``(n,)`` or ``(P, n)``.

    Defaults follow the paper: ``v_bar`` = mean of ``v_true``, ``gamma_true`` = gamma(h_k) of
    ``v_true`` on ``bins``, ``gamma_bar`` = its mean over the m bins. With ``v_min`` and
    ``v_max`` both None the bound penalties are zero (both or neither must be given).
    See :func:`data_term`, :func:`kriging_term`, :func:`bound_penalties`.
    """
    v_true = torch.as_tensor(v_true, dtype=v_pred.dtype, device=v_pred.device)
    if v_true.ndim != 1 or v_pred.shape[-1] != v_true.shape[0]:
        raise ValueError(
            f"v_pred must have shape (n,) or (P, n) with n = len(v_true) = {v_true.shape[0]}, "
            f"got {tuple(v_pred.shape)}"
        )
    if v_bar is None:
        v_bar = float(v_true.mean())
    if gamma_true is None:
        gamma_true = semivariogram(v_true, bins)
    if gamma_bar is None and bins.n_bins > 0:
        gamma_bar = float(gamma_true.mean())
    zero = torch.zeros(v_pred.shape[:-1], dtype=v_pred.dtype, device=v_pred.device)
    if (v_min is None) != (v_max is None):
        raise ValueError("give both v_min and v_max, or neither")
    if v_min is None or v_max is None:
        upper = lower = zero
    else:
        upper, lower = bound_penalties(v_pred, v_min, v_max)
    return Eq8Terms(
        data=data_term(v_pred, v_true, v_bar),
        kriging=kriging_term(v_pred, gamma_true, bins, gamma_bar if gamma_bar else 0.0),
        upper=upper,
        lower=lower,
    )


def eq8_loss(v_pred: torch.Tensor, v_true: torch.Tensor, bins: LagBins, **kwargs) -> torch.Tensor:
    """The scalar (or per-network) loss L of eq. 8; keyword arguments as in :func:`eq8_terms`."""
    return eq8_terms(v_pred, v_true, bins, **kwargs).total


# --------------------------------------------------------------------------------------------
# batched tanh MLP (eq. 6)
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class MLPLayout:
    """Flat parameter layout of a tanh MLP with layer widths ``sizes = (n_in, h1, ..., 1)``.

    A parameter vector holds, layer by layer, the weight matrix ``W`` (n_in_l x n_out_l,
    row-major) and then the bias ``b`` (n_out_l). Eq. 6 writes the net input as
    ``sum W U - B``; the sign of the bias is immaterial and ``+ b`` is used.
    """

    sizes: tuple[int, ...]

    def __post_init__(self) -> None:
        if len(self.sizes) < 2 or any(int(s) < 1 for s in self.sizes):
            raise ValueError(f"sizes must hold >= 2 positive widths, got {self.sizes}")

    @property
    def n_params(self) -> int:
        return sum(a * b + b for a, b in zip(self.sizes[:-1], self.sizes[1:], strict=True))

    def unpack(self, theta: torch.Tensor) -> list[tuple[torch.Tensor, torch.Tensor]]:
        """Views ``[(W (P, in, out), b (P, out)), ...]`` of a ``(P, D)`` parameter tensor."""
        if theta.ndim != 2 or theta.shape[1] != self.n_params:
            raise ValueError(
                f"theta must have shape (P, {self.n_params}), got {tuple(theta.shape)}"
            )
        out, off, p = [], 0, theta.shape[0]
        for a, b in zip(self.sizes[:-1], self.sizes[1:], strict=True):
            w = theta[:, off : off + a * b].reshape(p, a, b)
            off += a * b
            out.append((w, theta[:, off : off + b]))
            off += b
        return out

    def init_limits(self) -> torch.Tensor:
        """Per-parameter half-width of the initial uniform draw, shape ``(D,)``.

        Weights: Glorot's ``sqrt(6 / (fan_in + fan_out))``; biases: ``1 / sqrt(fan_in)``.
        """
        parts = []
        for a, b in zip(self.sizes[:-1], self.sizes[1:], strict=True):
            parts.append(torch.full((a * b,), math.sqrt(6.0 / (a + b)), dtype=torch.float64))
            parts.append(torch.full((b,), 1.0 / math.sqrt(a), dtype=torch.float64))
        return torch.cat(parts)

    def init(self, n: int, generator: torch.Generator, dtype: torch.dtype = _DTYPE) -> torch.Tensor:
        """``n`` independent random networks, shape ``(n, D)``, drawn within :meth:`init_limits`."""
        lim = self.init_limits().to(dtype)
        u = torch.rand((n, self.n_params), generator=generator, dtype=dtype)
        return (2.0 * u - 1.0) * lim


def batched_mlp_forward(theta: torch.Tensor, X: torch.Tensor, layout: MLPLayout) -> torch.Tensor:
    """Outputs of P networks on the same inputs: ``theta (P, D)``, ``X (n, n_in)`` -> ``(P, n)``.

    Hidden layers use tanh (eq. 6), the output layer is linear. The first layer broadcasts
    ``X`` against every particle's weights, the others use ``torch.baddbmm``.
    """
    layers = layout.unpack(theta)
    if X.ndim != 2 or X.shape[1] != layout.sizes[0]:
        raise ValueError(f"X must have shape (n, {layout.sizes[0]}), got {tuple(X.shape)}")
    w0, b0 = layers[0]
    h = torch.matmul(X, w0) + b0[:, None, :]
    for w, b in layers[1:]:
        h = torch.baddbmm(b[:, None, :], torch.tanh(h), w)
    return h[..., 0]


# --------------------------------------------------------------------------------------------
# estimators
# --------------------------------------------------------------------------------------------
def _standardise(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    mean = a.mean(axis=0)
    scale = a.std(axis=0)
    scale = np.where(scale > 10 * np.finfo(np.float64).eps * np.maximum(np.abs(mean), 1), scale, 1)
    return mean, scale


class _BaseMLPRegressor(RegressorMixin, BaseEstimator):
    """Shared network, standardisation, gradient training and prediction of PKNN and BPNN."""

    _parameter_constraints: dict = {
        "hidden_layer_sizes": ["array-like", Interval(Integral, 1, None, closed="left")],
        "solver": [StrOptions({"adam", "lbfgs"})],
        "learning_rate": [Interval(Real, 0, None, closed="neither")],
        "max_iter": [Interval(Integral, 0, None, closed="left")],
        "tol": [Interval(Real, 0, None, closed="left")],
        "n_iter_no_change": [Interval(Integral, 1, None, closed="left")],
        "random_state": ["random_state"],
    }

    # ---- pieces used by fit ----------------------------------------------------------------
    def _layout(self, n_features: int) -> MLPLayout:
        hidden = np.atleast_1d(np.asarray(self.hidden_layer_sizes))
        if hidden.ndim != 1 or hidden.size == 0 or not np.all(hidden >= 1):
            raise ValueError(
                f"hidden_layer_sizes must be positive integers, got {self.hidden_layer_sizes}"
            )
        if not np.all(hidden == np.round(hidden)):
            raise ValueError(f"hidden_layer_sizes must be integers, got {self.hidden_layer_sizes}")
        return MLPLayout((n_features, *(int(h) for h in hidden), 1))

    def _prepare(self, X, y) -> tuple[torch.Tensor, np.ndarray, torch.Generator]:
        X, y = validate_data(self, X, y, y_numeric=True)
        y = np.asarray(y, dtype=np.float64)
        if X.shape[0] < 2:
            raise ValueError(f"{type(self).__name__} needs n_samples >= 2, got n_samples = 1")
        self.x_mean_, self.x_scale_ = _standardise(X.astype(np.float64))
        y_mean, y_scale = _standardise(y[:, None])
        self.y_mean_, self.y_scale_ = float(y_mean[0]), float(y_scale[0])
        self.layout_ = self._layout(X.shape[1])
        rng = check_random_state(self.random_state)
        gen = torch.Generator().manual_seed(int(rng.randint(np.iinfo(np.int32).max)))
        xs = torch.as_tensor((X - self.x_mean_) / self.x_scale_, dtype=_DTYPE)
        return xs, y, gen

    def _refine(self, theta0: torch.Tensor, loss_fn) -> tuple[torch.Tensor, list[float]]:
        """Minimise ``loss_fn(theta (1, D)) -> (1,)`` from ``theta0`` by Adam or L-BFGS.

        Adam: full-batch steps with learning rate ``learning_rate``; stops early when the best
        loss has not improved by more than ``tol`` (relative) for ``n_iter_no_change`` steps,
        and returns the best parameters seen. L-BFGS: strong-Wolfe line search, up to
        ``max_iter`` iterations.
        """
        theta = theta0.detach().clone().reshape(1, -1).requires_grad_(True)
        curve: list[float] = []
        if self.max_iter == 0:
            return theta.detach(), curve
        if self.solver == "lbfgs":
            opt = torch.optim.LBFGS(
                [theta],
                lr=1.0,
                max_iter=self.max_iter,
                max_eval=int(self.max_iter * 1.25) + 1,
                tolerance_change=float(self.tol),
                tolerance_grad=1e-9,
                history_size=20,
                line_search_fn="strong_wolfe",
            )

            def closure() -> torch.Tensor:
                opt.zero_grad()
                loss = loss_fn(theta)[0]
                loss.backward()
                curve.append(float(loss.detach()))
                return loss

            opt.step(closure)
            return theta.detach().clone(), curve

        opt = torch.optim.Adam([theta], lr=self.learning_rate)
        best, best_loss, stall = theta.detach().clone(), math.inf, 0
        for _ in range(self.max_iter):
            opt.zero_grad()
            loss = loss_fn(theta)[0]
            value = float(loss.detach())
            if not math.isfinite(value):
                break
            curve.append(value)
            improved = value < best_loss - self.tol * abs(best_loss)
            stall = 0 if improved or not math.isfinite(best_loss) else stall + 1
            if value < best_loss:
                best, best_loss = theta.detach().clone(), value
            if stall >= self.n_iter_no_change:
                break
            loss.backward()
            opt.step()
        return best, curve

    def _store(self, theta: torch.Tensor) -> None:
        self.coefs_, self.intercepts_ = [], []
        for w, b in self.layout_.unpack(theta.reshape(1, -1).detach()):
            self.coefs_.append(w[0].numpy().astype(np.float64))
            self.intercepts_.append(b[0].numpy().astype(np.float64))
        self.theta_ = theta.reshape(1, -1).detach().numpy().copy()

    def _net_output(self, xs: torch.Tensor, theta: torch.Tensor) -> torch.Tensor:
        """Predictions in target units for ``theta (P, D)``: shape ``(P, n)``."""
        return self.y_mean_ + self.y_scale_ * batched_mlp_forward(theta, xs, self.layout_)

    def predict(self, X) -> np.ndarray:
        """Predicted targets, shape ``(n_samples,)``."""
        check_is_fitted(self)
        X = validate_data(self, X, reset=False)
        # float64 here (training runs in float32): row results then do not depend on the batch
        xs = torch.as_tensor((X - self.x_mean_) / self.x_scale_, dtype=torch.float64)
        with torch.no_grad():
            out = self._net_output(xs, torch.as_tensor(self.theta_, dtype=torch.float64))[0]
        return out.numpy()


class PKNNRegressor(_BaseMLPRegressor):
    """PSO-kriging neural network (paper section IV): PSO then gradient refinement on eq. 8.

    The network is a tanh MLP (eq. 6; ``hidden_layer_sizes=(40, 40, 40)``) on standardised
    inputs, whose linear output is de-standardised to target units. Training:

    1. PSO (eq. 7; ``n_particles=40``, ``pso_iter=100``, ``inertia=0.729``,
       ``cognitive=social=1.495``) over all weights and biases; particle i is one network,
       its fitness the eq. 8 loss on the training set, all particles evaluated at once.
       Particles start as independent Glorot-uniform networks with zero velocity; each
       velocity component is clamped to ``velocity_clamp`` times its parameter's initial
       half-width.
    2. Gradient refinement (``solver="adam"`` or ``"lbfgs"``, ``max_iter`` steps) of the
       swarm's best network on the same eq. 8 loss.

    Reading of the paper: section IV-A builds PKNN on a BPNN whose weights and biases are the
    PSO particles, and says that when the fitness falls below epsilon the global best "is
    outputted to obtain the weights and biases of the neural network". It does not say
    whether backpropagation follows. Here the swarm's best is taken as the initial weights of
    the BPNN, which is then trained by gradients on eq. 8 (the common PSO-BP hybrid).
    ``max_iter=0`` gives the pure-PSO reading. On the 660-sample synthetic set of
    ``benchmarks/bench_pknn.py`` (3 % noise), PSO alone reaches a held-out R^2 of about 0.96
    and PSO + refinement about 0.99 (the noise ceiling).

    Eq. 8 details (see :func:`eq8_terms`): lag bins are built on the *standardised* inputs
    (c, phi and theta have different units), ``n_lags`` equal-width bins up to half the
    largest pair distance, at most ``max_pairs`` random pairs. ``v_min``/``v_max`` default to
    the training targets' range. v_bar is the mean target when all targets are >= 0 (speeds);
    for signed targets, whose mean may be zero, the root-mean-square target is used, and 1
    if all targets are zero. If the training semivariogram is all zero, gamma_bar = 1.

    Fitted attributes: ``coefs_``, ``intercepts_`` (per layer, (in, out) and (out,)),
    ``x_mean_``, ``x_scale_``, ``y_mean_``, ``y_scale_``, ``v_min_``, ``v_max_``, ``v_bar_``,
    ``gamma_train_``, ``lag_distances_``, ``pso_history_`` (global-best eq. 8 loss per PSO
    iteration), ``pso_loss_``, ``loss_curve_`` (refinement), ``loss_`` and ``loss_terms_``
    (final eq. 8 total and terms), ``n_iter_`` (refinement loss evaluations: Adam steps or
    L-BFGS function evaluations), ``n_features_in_``. Torch's thread count is left as it is;
    a fixed ``random_state`` and thread count give identical fits.
    """

    _parameter_constraints: dict = {
        **_BaseMLPRegressor._parameter_constraints,
        "n_particles": [Interval(Integral, 1, None, closed="left")],
        "pso_iter": [Interval(Integral, 0, None, closed="left")],
        "inertia": [Interval(Real, 0, None, closed="left")],
        "cognitive": [Interval(Real, 0, None, closed="left")],
        "social": [Interval(Real, 0, None, closed="left")],
        "velocity_clamp": [Interval(Real, 0, None, closed="neither"), None],
        "n_lags": [Interval(Integral, 1, None, closed="left")],
        "max_pairs": [Interval(Integral, 1, None, closed="left"), None],
        "v_min": [Real, None],
        "v_max": [Real, None],
    }

    def __init__(
        self,
        hidden_layer_sizes=(40, 40, 40),
        *,
        n_particles: int = 40,
        pso_iter: int = 100,
        inertia: float = 0.729,
        cognitive: float = 1.495,
        social: float = 1.495,
        velocity_clamp: float | None = 0.5,
        n_lags: int = 10,
        max_pairs: int | None = 100_000,
        v_min: float | None = None,
        v_max: float | None = None,
        solver: str = "adam",
        learning_rate: float = 3e-3,
        max_iter: int = 2000,
        tol: float = 1e-6,
        n_iter_no_change: int = 200,
        random_state=None,
    ):
        self.hidden_layer_sizes = hidden_layer_sizes
        self.n_particles = n_particles
        self.pso_iter = pso_iter
        self.inertia = inertia
        self.cognitive = cognitive
        self.social = social
        self.velocity_clamp = velocity_clamp
        self.n_lags = n_lags
        self.max_pairs = max_pairs
        self.v_min = v_min
        self.v_max = v_max
        self.solver = solver
        self.learning_rate = learning_rate
        self.max_iter = max_iter
        self.tol = tol
        self.n_iter_no_change = n_iter_no_change
        self.random_state = random_state

    def _bounds(self, y: np.ndarray) -> tuple[float | None, float | None]:
        lo = float(y.min()) if self.v_min is None else float(self.v_min)
        hi = float(y.max()) if self.v_max is None else float(self.v_max)
        if hi > lo:
            return lo, hi
        if self.v_min is not None and self.v_max is not None:
            raise ValueError(f"v_max must be greater than v_min, got {self.v_min}, {self.v_max}")
        if self.v_min is None and self.v_max is None:
            return None, None  # constant targets: no range to penalise against
        raise ValueError(
            f"the bound range is empty: v_min={lo}, v_max={hi} (one bound from the data)"
        )

    @_fit_context(prefer_skip_nested_validation=True)
    def fit(self, X, y):
        """Fit by PSO on eq. 8 followed by gradient refinement; returns ``self``."""
        xs, y, gen = self._prepare(X, y)
        self.v_min_, self.v_max_ = self._bounds(y)
        if np.all(y >= 0) and y.mean() > 0:
            self.v_bar_ = float(y.mean())
        else:
            rms = float(np.sqrt(np.mean(y**2)))
            self.v_bar_ = rms if rms > 0 else 1.0
        seed = int(torch.randint(0, 2**31 - 1, (1,), generator=gen))
        bins = lag_bins(xs.numpy(), n_lags=self.n_lags, max_pairs=self.max_pairs, random_state=seed)
        vt = torch.as_tensor(y, dtype=_DTYPE)
        gamma = semivariogram(torch.as_tensor(y, dtype=torch.float64), bins)
        gamma_bar = float(gamma.mean()) if bins.n_bins else 1.0
        gamma_bar = gamma_bar if gamma_bar > 0 else 1.0
        self.gamma_train_ = gamma.numpy()
        self.lag_distances_ = bins.mean_distance.numpy()
        gamma_t = gamma.to(_DTYPE)

        def terms(theta: torch.Tensor) -> Eq8Terms:
            return eq8_terms(
                self._net_output(xs, theta),
                vt,
                bins,
                v_min=self.v_min_,
                v_max=self.v_max_,
                v_bar=self.v_bar_,
                gamma_true=gamma_t,
                gamma_bar=gamma_bar,
            )

        def loss(theta: torch.Tensor) -> torch.Tensor:
            return terms(theta).total

        swarm = self.layout_.init(self.n_particles, gen)
        clamp = None
        if self.velocity_clamp is not None:
            clamp = (self.velocity_clamp * self.layout_.init_limits()).to(_DTYPE)
        result = pso_minimize(
            loss,
            swarm,
            n_iter=self.pso_iter,
            inertia=self.inertia,
            cognitive=self.cognitive,
            social=self.social,
            velocity_clamp=clamp,
            generator=gen,
        )
        self.pso_history_ = result.history.numpy()
        self.pso_loss_ = result.best_fitness
        theta, curve = self._refine(result.best_position, loss)
        self.loss_curve_ = curve
        self.n_iter_ = len(curve)
        self._store(theta)
        with torch.no_grad():
            final = terms(torch.as_tensor(self.theta_))
        self.loss_terms_ = {
            k: float(getattr(final, k)[0]) for k in ("data", "kriging", "upper", "lower")
        }
        self.loss_ = float(final.total[0])
        return self


class BPNNRegressor(_BaseMLPRegressor):
    """The PKNN network trained by backpropagation on squared error only (paper's BPNN).

    Same tanh MLP, input and target standardisation, Glorot-uniform initialisation and
    gradient solver as :class:`PKNNRegressor`, but one randomly initialised network, no PSO,
    and the loss is the mean squared error on standardised targets (no kriging term, no bound
    penalties). Fitted attributes: ``coefs_``, ``intercepts_``, ``x_mean_``, ``x_scale_``,
    ``y_mean_``, ``y_scale_``, ``loss_curve_``, ``loss_`` (final MSE in target units squared),
    ``n_iter_``, ``n_features_in_``.
    """

    def __init__(
        self,
        hidden_layer_sizes=(40, 40, 40),
        *,
        solver: str = "adam",
        learning_rate: float = 3e-3,
        max_iter: int = 2000,
        tol: float = 1e-6,
        n_iter_no_change: int = 200,
        random_state=None,
    ):
        self.hidden_layer_sizes = hidden_layer_sizes
        self.solver = solver
        self.learning_rate = learning_rate
        self.max_iter = max_iter
        self.tol = tol
        self.n_iter_no_change = n_iter_no_change
        self.random_state = random_state

    @_fit_context(prefer_skip_nested_validation=True)
    def fit(self, X, y):
        """Fit by gradient descent on the mean squared error; returns ``self``."""
        xs, y, gen = self._prepare(X, y)
        ys = torch.as_tensor((y - self.y_mean_) / self.y_scale_, dtype=_DTYPE)

        def loss(theta: torch.Tensor) -> torch.Tensor:
            return ((batched_mlp_forward(theta, xs, self.layout_) - ys) ** 2).mean(dim=-1)

        theta, curve = self._refine(self.layout_.init(1, gen)[0], loss)
        self.loss_curve_ = curve
        self.n_iter_ = len(curve)
        self._store(theta)
        with torch.no_grad():
            self.loss_ = float(loss(torch.as_tensor(self.theta_))[0]) * self.y_scale_**2
        return self

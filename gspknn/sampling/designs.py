"""Training designs (GS, random, LHS), held-out validation terrains, and terrain content ids.

Every method draws one sequence of the largest size; a design of size n is its first n
terrains, so designs of one method are nested and a terrain simulated for the 220-design is
reused by the 440- and 660-designs. A terrain's id is a hash of its physical parameters and of
the simulator settings, so co-simulation outputs keyed by it are shared by every design that
contains it and recomputed only when the physics or the simulator changes.
"""

from __future__ import annotations

import logging
import math
from functools import reduce
from typing import Any

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from gspknn.sampling.gaussian import (
    apportion,
    fit_soil_gaussians,
    gs_weights,
    weighted_order,
    weyl_slopes,
)
from gspknn.sampling.ids import simulator_key, terrain_id  # noqa: F401 (re-exported here)

log = logging.getLogger(__name__)

METHOD_PREFIX = {"gaussian": "gs", "random": "random", "lhs": "lhs"}
VALIDATION_PREFIX = "val"
MANIFEST_COLUMNS = (
    "terrain_id",
    "design",
    "method",
    "rank",
    "c_kpa",
    "phi_deg",
    "slope_deg",
    "soil_id",
    "raster_id",
)
# independent random streams of the sampling stage, derived from the master seed
_STREAM = {"gaussian": 21, "gaussian_slope": 22, "random": 23, "lhs": 24, "validation": 25}


def design_names(sampling: dict[str, Any]) -> list[str]:
    """Names of every design a sampling config produces, e.g. ``gs_220`` or ``val_20``."""
    names = [f"{METHOD_PREFIX[m]}_{n}" for m in sampling["methods"] for n in sampling["sizes"]]
    return names + [f"{VALIDATION_PREFIX}_{n}" for n in sampling["validation_sizes"]]


def _rng(seed: int, stream: str) -> np.random.Generator:
    return np.random.default_rng([seed, _STREAM[stream]])


def gaussian_sequence(
    rasters: pd.DataFrame, n: int, slope_range: tuple[float, float], seed: int
) -> pd.DataFrame:
    """GS (section III-A): n terrains of weighted raster soil parameters and systematic slopes.

    Soils are visited in proportion to their share of the map (:func:`apportion`); within a
    soil, rasters come in the order of a weighted draw without replacement by their eq. 3
    density (:func:`weighted_order`); the k-th terrain takes the k-th slope of the nested
    systematic sequence (:func:`weyl_slopes`).
    """
    fits = fit_soil_gaussians(rasters)
    if fits.empty:
        raise ValueError("Gaussian sampling: no soil has two or more rasters with spread")
    weights = gs_weights(rasters, fits)
    rng = _rng(seed, "gaussian")
    soil_ids = fits["soil_id"].to_numpy()
    orders = []
    for sid in soil_ids:
        idx = np.flatnonzero(rasters["soil_id"].to_numpy() == sid)
        orders.append(idx[weighted_order(weights[idx], rng)])
    shares = fits["n_rasters"].to_numpy(dtype=float)
    labels = apportion(shares, [len(o) for o in orders], n)
    taken = np.zeros(len(orders), dtype=np.int64)
    picks = np.empty(n, dtype=np.int64)
    for k, j in enumerate(labels):
        picks[k] = orders[j][taken[j]]
        taken[j] += 1
    chosen = rasters.iloc[picks]
    return pd.DataFrame(
        {
            "c_kpa": chosen["c_kpa"].to_numpy(),
            "phi_deg": chosen["phi_deg"].to_numpy(),
            "slope_deg": weyl_slopes(n, *slope_range, _rng(seed, "gaussian_slope")),
            "soil_id": chosen["soil_id"].to_numpy(),
            "raster_id": chosen["id"].to_numpy(),
        }
    )


def sliced_lhs(
    sizes: list[int], d: int, rng: np.random.Generator, optimization: str | None = None
) -> NDArray[np.float64]:
    """A sliced Latin hypercube (Qian 2012) in [0, 1)^d whose prefixes are the nested designs.

    With m = gcd(sizes) and t = max(sizes) / m, t slices of m points are each a Latin
    hypercube drawn by scipy.stats.qmc.LatinHypercube; within each of the m coarse strata of
    every dimension the t slices take distinct fine strata (a random permutation), so the
    union of all slices is a Latin hypercube of m t points and each smaller design, a union
    of whole slices, has exactly one point in every coarse stratum per slice. The smallest
    design is itself an exact Latin hypercube when it equals m.
    """
    from scipy.stats import qmc  # imported here (0.5 s): every co-simulation job imports
    # this module, for terrain_id

    m = reduce(math.gcd, sizes)
    t = max(sizes) // m
    if m < min(sizes):
        log.warning("LHS: design sizes share the slice size %d < %d", m, min(sizes))
    engines = [qmc.LatinHypercube(d=d, optimization=optimization, rng=rng) for _ in range(t)]
    base = np.stack([e.random(m) for e in engines])  # (t, m, d)
    coarse = np.minimum(np.floor(base * m), m - 1).astype(np.int64)
    within = base * m - coarse
    fine = np.stack([rng.permuted(np.tile(np.arange(t), (m, 1)), axis=1) for _ in range(d)])
    # fine[dim, coarse_stratum, slice] -> fine stratum of that slice within the coarse one
    f = fine[np.arange(d)[None, None, :], coarse, np.arange(t)[:, None, None]]
    u = (coarse * t + f + within) / (m * t)
    return u.reshape(t * m, d)


def _scale(u: NDArray[np.float64], sampling: dict[str, Any]) -> pd.DataFrame:
    dom = sampling["domain"]
    lo = np.array([dom["c_kpa"][0], dom["phi_deg"][0], sampling["slope_deg"][0]])
    hi = np.array([dom["c_kpa"][1], dom["phi_deg"][1], sampling["slope_deg"][1]])
    from scipy.stats import qmc

    x = qmc.scale(u, lo, hi)
    return pd.DataFrame({"c_kpa": x[:, 0], "phi_deg": x[:, 1], "slope_deg": x[:, 2]})


def method_sequence(
    method: str, rasters: pd.DataFrame, sampling: dict[str, Any], seed: int
) -> pd.DataFrame:
    """The full (largest-size) sequence of one sampling method, in draw order."""
    n = max(sampling["sizes"])
    if method == "gaussian":
        return gaussian_sequence(rasters, n, tuple(sampling["slope_deg"]), seed)
    if method == "random":
        seq = _scale(_rng(seed, "random").random((n, 3)), sampling)
    elif method == "lhs":
        u = sliced_lhs(sampling["sizes"], 3, _rng(seed, "lhs"), sampling.get("lhs_optimization"))
        seq = _scale(u, sampling)
    else:
        raise ValueError(f"sampling.methods: unknown method {method!r}")
    seq["soil_id"] = pd.array([pd.NA] * n, dtype="Int64")
    seq["raster_id"] = pd.array([pd.NA] * n, dtype="Int64")
    return seq


def validation_sequence(
    rasters: pd.DataFrame,
    n: int,
    exclude_raster_ids: set[int],
    sampling: dict[str, Any],
    seed: int,
) -> pd.DataFrame:
    """Held-out terrains: map rasters drawn uniformly at random, each with its own slope.

    Candidates are the rasters whose slope lies in the sampled slope range (the surrogate is
    trained there) and whose soil parameters no training design used. Every raster of the map
    gets a uniform random key, fixed by its position in the table, and the candidates with the
    smallest keys are taken: a uniform draw without replacement whose picks stay put when the
    candidate pool changes elsewhere (an edit to one soil moves only that soil's picks).
    """
    lo, hi = sampling["slope_deg"]
    ok = rasters["slope_deg"].between(lo, hi) & ~rasters["id"].isin(exclude_raster_ids)
    if int(ok.sum()) < n:
        raise ValueError(
            f"sampling.validation_sizes: {n} validation terrains requested but only "
            f"{int(ok.sum())} rasters are eligible (slope in [{lo}, {hi}], unused by training)"
        )
    keys = _rng(seed, "validation").random(len(rasters))
    order = np.lexsort((np.arange(len(rasters)), keys))
    chosen = rasters.iloc[order[ok.to_numpy()[order]][:n]]
    return pd.DataFrame(
        {
            "c_kpa": chosen["c_kpa"].to_numpy(),
            "phi_deg": chosen["phi_deg"].to_numpy(),
            "slope_deg": chosen["slope_deg"].to_numpy(),
            "soil_id": pd.array(chosen["soil_id"].to_numpy(), dtype="Int64"),
            "raster_id": pd.array(chosen["id"].to_numpy(), dtype="Int64"),
        }
    )


def _manifest(seq: pd.DataFrame, n: int, design: str, method: str, sim: dict) -> pd.DataFrame:
    df = seq.iloc[:n].reset_index(drop=True).copy()
    df.insert(0, "rank", np.arange(n, dtype=np.int64))
    df.insert(0, "method", method)
    df.insert(0, "design", design)
    ids = [terrain_id(*row, sim) for row in df[["c_kpa", "phi_deg", "slope_deg"]].to_numpy()]
    df.insert(0, "terrain_id", ids)
    df["soil_id"] = df["soil_id"].astype("Int64")
    df["raster_id"] = df["raster_id"].astype("Int64")
    return df[list(MANIFEST_COLUMNS)]


def sample_designs(
    rasters: pd.DataFrame, sampling: dict[str, Any], simulator: dict[str, Any], seed: int
) -> dict[str, pd.DataFrame]:
    """Every design manifest of a (validated) sampling config, keyed by design name."""
    out: dict[str, pd.DataFrame] = {}
    used_rasters: set[int] = set()
    for method in sampling["methods"]:
        seq = method_sequence(method, rasters, sampling, seed)
        for n in sampling["sizes"]:
            out[f"{METHOD_PREFIX[method]}_{n}"] = _manifest(
                seq, n, f"{METHOD_PREFIX[method]}_{n}", method, simulator
            )
        used_rasters |= set(seq["raster_id"].dropna().astype(int).tolist())
    training_ids = set().union(*(set(df["terrain_id"]) for df in out.values()))
    val = validation_sequence(
        rasters, max(sampling["validation_sizes"]), used_rasters, sampling, seed
    )
    for n in sampling["validation_sizes"]:
        name = f"{VALIDATION_PREFIX}_{n}"
        out[name] = _manifest(val, n, name, "validation", simulator)
    val_ids = set(out[f"{VALIDATION_PREFIX}_{max(sampling['validation_sizes'])}"]["terrain_id"])
    clash = training_ids & val_ids
    if clash:  # equal physics would be a leak between training and validation
        raise RuntimeError(f"validation terrains coincide with training terrains: {sorted(clash)}")
    for name, df in out.items():
        dup = df["terrain_id"][df["terrain_id"].duplicated()].tolist()
        if dup:
            raise RuntimeError(f"design {name}: duplicate terrains {dup}")
    return out

"""gspknn.roots.brentq against SciPy's: the same iterates, so the same roots to the bit, and
SciPy's errors; and the reason it exists, a co-simulation job that imports neither SciPy nor
pandas (with gspknn.io.write_records)."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest
from scipy import optimize

from gspknn.roots import brentq
from tests.conftest import REPO

CASES = [
    (lambda x: x**2 - 2.0, 0.0, 2.0),
    (lambda x: math.cos(x) - x, -1.0, 3.0),
    (lambda x: math.exp(x) - 1e6, 0.0, 30.0),
    (lambda x: (x - 0.3) ** 3, -1.0, 1.0),  # triple root: many bisections
    (lambda x: math.tanh(50.0 * (x - 0.7)), 0.0, 1.0),  # steep: secant steps rejected
    (lambda x: 1e-12 * (x - 5.0), 0.0, 10.0),  # tiny values
    (lambda x: x - 1.0, 1.0, 4.0),  # root on the bracket's end
    (lambda x: math.atan(x) - 0.5, 10.0, -10.0),  # reversed bracket
]


@pytest.mark.parametrize("case", range(len(CASES)))
@pytest.mark.parametrize("xtol", [2e-12, 1e-6, 1e-10])
def test_same_root_and_evaluations_as_scipy(case: int, xtol: float) -> None:
    f, a, b = CASES[case]
    calls: list[list[float]] = [[], []]

    def counted(k: int):
        def g(x: float) -> float:
            calls[k].append(x)
            return f(x)

        return g

    try:
        theirs = optimize.brentq(counted(1), a, b, xtol=xtol)
    except RuntimeError:  # the triple root at tight tolerances: SciPy gives up after 100
        with pytest.raises(RuntimeError, match="converge after 100"):
            brentq(counted(0), a, b, xtol=xtol)
        assert calls[0] == calls[1]
        return
    ours = brentq(counted(0), a, b, xtol=xtol)
    assert ours == theirs  # to the bit
    assert calls[0] == calls[1]  # every iterate the same
    assert abs(f(ours)) <= abs(f(ours + 2 * xtol)) or abs(f(ours)) <= abs(f(ours - 2 * xtol))


def test_random_polynomials_match_scipy() -> None:
    rng = np.random.default_rng(4)
    for _ in range(200):
        coef = rng.normal(size=rng.integers(2, 7))
        lo, hi = sorted(rng.uniform(-3, 3, size=2))
        f = np.polynomial.Polynomial(coef)
        if f(lo) * f(hi) >= 0:
            continue
        assert brentq(lambda x, f=f: float(f(x)), lo, hi) == optimize.brentq(f, lo, hi)


def test_errors_as_scipy() -> None:
    with pytest.raises(ValueError, match="different signs"):
        brentq(lambda x: x * x + 1.0, -1.0, 1.0)
    with pytest.raises(ValueError, match="xtol"):
        brentq(lambda x: x, -1.0, 1.0, xtol=0.0)
    with pytest.raises(ValueError, match="rtol"):
        brentq(lambda x: x, -1.0, 1.0, rtol=1e-17)
    with pytest.raises(ValueError, match="NaN"):
        brentq(lambda x: math.nan if x > 0.1 else x - 0.5, -1.0, 1.0)
    with pytest.raises(RuntimeError, match="converge after 3"):
        brentq(lambda x: (x - 0.3) ** 3, -1.0, 1.0, maxiter=3)
    with pytest.raises(RuntimeError):  # and so does SciPy's, for the same cap
        optimize.brentq(lambda x: (x - 0.3) ** 3, -1.0, 1.0, maxiter=3)


def test_bekker_cosim_job_imports_neither_scipy_nor_pandas(tmp_path) -> None:
    """The workflow's run_cosim job, as the rule calls it, on the Bekker-Wong terrain: SciPy
    (0.4-0.7 s to import with scipy.optimize) and pandas (0.3-0.5 s) stay out of the process."""
    from gspknn.config import validate_section
    from gspknn.sampling import terrain_id

    params = validate_section("cosim", {"terrain": "bekker"})
    tid = terrain_id(7.6, 32.8, 12.0, params)
    code = (
        "import sys\n"
        "from gspknn.cli import main\n"
        f"rc = main({['cosim', '--terrain-id', tid, '--c', '7.6', '--phi', '32.8', '--slope', '12', '--params', json.dumps(params), '--out', str(tmp_path / 'r.parquet')]!r})\n"  # noqa: E501
        "assert rc in (0, None), rc\n"
        "print(sorted({m.split('.')[0] for m in sys.modules} & {'scipy', 'sklearn', 'torch',"
        " 'warp', 'matplotlib', 'mlflow', 'pandas'}))\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, check=True
    )
    assert out.stdout.strip().splitlines()[-1] == "[]", out.stdout + out.stderr
    assert (tmp_path / "r.parquet").is_file()

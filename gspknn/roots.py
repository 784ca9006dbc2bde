"""Brent's bracketing root finder, as ``scipy.optimize.brentq`` computes it, without SciPy.

Why not SciPy's own: every co-simulation is one Snakemake job, a fresh Python process, and
``import scipy.optimize`` (which loads scipy.sparse, scipy.linalg and the rest of the package)
cost 0.4-0.7 s of a 2.6-3.4 s Bekker-Wong job on the 2-core campaign machine, for the half a dozen
one-dimensional roots a run needs (the wheels' rest heights, the powertrain's shift points and
torque-converter balance). Over the 2180 jobs of the default campaign that is 7-12 min of two
cores. This is a line-by-line port of SciPy's C implementation
(``scipy/optimize/Zeros/brentq.c``, after Brent 1973, ch. 4), with its defaults and its
errors, so that the iterates, and the roots, are the same to the last bit; ``tests/test_roots.py``
checks that against SciPy.
"""

from __future__ import annotations

import math
from collections.abc import Callable

_EPS = 2.220446049250313e-16  # float64 machine epsilon
XTOL = 2e-12  # scipy.optimize.brentq's defaults
RTOL = 4 * _EPS
MAXITER = 100


def brentq(
    f: Callable[[float], float],
    a: float,
    b: float,
    xtol: float = XTOL,
    rtol: float = RTOL,
    maxiter: int = MAXITER,
) -> float:
    """A root of ``f`` in the bracket [a, b] (f(a) and f(b) of opposite signs), to within
    ``xtol + rtol * |x|``: Brent's method of inverse quadratic interpolation, secant steps and
    bisection. Raises ``ValueError`` for a bad bracket, bad tolerances or a NaN value of ``f``,
    and ``RuntimeError`` when ``maxiter`` iterations do not converge (as SciPy does)."""
    if xtol <= 0:
        raise ValueError(f"xtol too small ({xtol:g} <= 0)")
    if rtol < RTOL:
        raise ValueError(f"rtol too small ({rtol:g} < {RTOL:g})")
    if maxiter < 0:
        raise ValueError("maxiter must be greater than or equal to zero")

    def value(x: float) -> float:
        fx = float(f(x))
        if math.isnan(fx):
            raise ValueError(f"the function value at x={x} is NaN; solver cannot continue")
        return fx

    xpre, xcur = float(a), float(b)
    xblk = fblk = spre = scur = 0.0
    fpre, fcur = value(xpre), value(xcur)
    if fpre == 0.0:
        return xpre
    if fcur == 0.0:
        return xcur
    if math.copysign(1.0, fpre) == math.copysign(1.0, fcur):
        raise ValueError("f(a) and f(b) must have different signs")
    for _ in range(maxiter):
        if fpre != 0.0 and fcur != 0.0 and math.copysign(1.0, fpre) != math.copysign(1.0, fcur):
            xblk, fblk = xpre, fpre
            spre = scur = xcur - xpre
        if abs(fblk) < abs(fcur):  # keep xcur the best estimate
            xpre, xcur, xblk = xcur, xblk, xcur
            fpre, fcur, fblk = fcur, fblk, fcur
        delta = (xtol + rtol * abs(xcur)) / 2.0
        sbis = (xblk - xcur) / 2.0
        if fcur == 0.0 or abs(sbis) < delta:
            return xcur
        if abs(spre) > delta and abs(fcur) < abs(fpre):
            if xpre == xblk:  # secant (interpolate)
                stry = -fcur * (xcur - xpre) / (fcur - fpre)
            else:  # inverse quadratic (extrapolate)
                dpre = (fpre - fcur) / (xpre - xcur)
                dblk = (fblk - fcur) / (xblk - xcur)
                stry = -fcur * (fblk * dblk - fpre * dpre) / (dblk * dpre * (fblk - fpre))
            if 2.0 * abs(stry) < min(abs(spre), 3.0 * abs(sbis) - delta):  # a good short step
                spre, scur = scur, stry
            else:
                spre = scur = sbis
        else:
            spre = scur = sbis
        xpre, fpre = xcur, fcur
        xcur += scur if abs(scur) > delta else (delta if sbis > 0 else -delta)
        fcur = value(xcur)
    raise RuntimeError(f"brentq: failed to converge after {maxiter} iterations, value is {xcur}")

"""Small statistics the Monte-Carlo needs, in numpy alone: Student's t tails (exact for integer
degrees of freedom), Šidák bounds for a family of tests, and the moments of a histogram."""
from __future__ import annotations

import math

import numpy as np


def t_central(t: float, dof: int) -> float:
    """``P(|T| <= t)`` for Student's t with ``dof`` (integer >= 1) degrees of freedom
    (Abramowitz and Stegun 26.7.3, 26.7.4)."""
    if t <= 0:
        return 0.0
    theta = math.atan(t / math.sqrt(dof))
    s, c = math.sin(theta), math.cos(theta)
    if dof % 2:
        term, total = c, 0.0
        if dof > 1:
            total = c
            for k in range(3, dof - 1, 2):
                term *= c * c * (k - 1) / k
                total += term
        return (2.0 / math.pi) * (theta + s * total)
    term, total = 1.0, 1.0
    for k in range(2, dof - 1, 2):
        term *= c * c * (k - 1) / k
        total += term
    return s * total


def t_quantile(central: float, dof: int) -> float:
    """The t with ``P(|T| <= t) = central`` (bisection, relative accuracy 1e-12)."""
    lo, hi = 0.0, 1.0
    while t_central(hi, dof) < central:
        hi *= 2.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if t_central(mid, dof) < central:
            lo = mid
        else:
            hi = mid
        if hi - lo <= 1e-12 * hi:
            break
    return 0.5 * (lo + hi)


def sidak_bound(tests: int, dof: int, alpha: float = 1e-3) -> float:
    """The bound k on |t| such that ``tests`` independent t statistics with ``dof`` degrees of
    freedom all stay within it with probability ``1 − alpha`` (the family-wise false alarm
    rate)."""
    per_test = 1.0 - (1.0 - alpha) ** (1.0 / max(tests, 1))
    return t_quantile(1.0 - per_test, dof)


def histogram_moments(values: np.ndarray, counts: np.ndarray) -> np.ndarray:
    """Mean, variance, skewness and excess kurtosis of the values ``values`` (bins,) with
    weights ``counts`` (bins,); NaN where undefined."""
    n = float(counts.sum())
    if n == 0:
        return np.full(4, np.nan)
    mean = float((values * counts).sum() / n)
    d = values - mean
    var = float((d ** 2 * counts).sum() / n)
    if var <= 0:
        return np.array([mean, var, np.nan, np.nan])
    skew = float((d ** 3 * counts).sum() / n) / var ** 1.5
    kurt = float((d ** 4 * counts).sum() / n) / var ** 2 - 3.0
    return np.array([mean, var, skew, kurt])
